//! A 4-wide copy of the binary BVH for the CPU's traversal: each node holds its four
//! children's boxes in f32, one array per axis and side, so one ray meets four boxes in a
//! few vector instructions (the binary tree in f64 stays for the GPU's buffers and for
//! bounds). Boxes are widened outward so that a box test in f32 never rejects a box the
//! ray meets in f64; the surfaces themselves are still met in f64 ([`crate::surface`]).

use crate::bvh::BvhNode;

/// A child slot that holds nothing.
pub const EMPTY: u32 = u32::MAX;

/// Four children: their boxes (`lo[axis][slot]`, `hi[axis][slot]`) and, per slot,
/// either an inner node (`count == 0`, `child` = index into the wide nodes), a leaf
/// (`count` primitives from `child` in [`crate::Bvh::wide_prims`]) or nothing (`child == EMPTY`,
/// a box no ray meets).
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
pub struct Node4 {
    pub lo: [[f32; 4]; 3],
    pub hi: [[f32; 4]; 3],
    pub child: [u32; 4],
    pub count: [u32; 4],
}

/// Where an empty slot's box lies: farther than any ray reaches (rays stop at 1e10).
const FAR: f32 = 3.0e38;

impl Node4 {
    const NONE: Node4 = Node4 { lo: [[FAR; 4]; 3], hi: [[FAR; 4]; 3], child: [EMPTY; 4], count: [0; 4] };
}

/// Relative widening of a box (f32 keeps 6e-8): covers the box's own rounding.
const WIDEN: f64 = 1e-6;

fn area(n: &BvhNode) -> f64 {
    let d = [n.max[0] - n.min[0], n.max[1] - n.min[1], n.max[2] - n.min[2]];
    if d[0] < 0.0 { 0.0 } else { d[0] * d[1] + d[1] * d[2] + d[2] * d[0] }
}

/// Round toward minus infinity (`down`) or plus infinity when casting to f32.
fn to_f32(x: f64, down: bool) -> f32 {
    let f = x as f32;
    if down && f as f64 > x { f.next_down() } else if !down && (f as f64) < x { f.next_up() } else { f }
}

/// The wide tree of a binary tree (root at 0); empty for an empty tree.
pub fn collapse(nodes: &[BvhNode]) -> Vec<Node4> {
    let Some(root) = nodes.first() else { return Vec::new() };
    if root.count == 0 && root.min[0] > root.max[0] { return Vec::new(); }
    let mut out = vec![Node4::NONE];
    // (binary node whose children fill wide node `wi`)
    let mut todo = vec![(0usize, 0usize)];
    while let Some((bi, wi)) = todo.pop() {
        // the children: start from the binary node's two (or itself, a leaf root) and open
        // the largest inner child until there are four
        let mut kids: Vec<usize> = if nodes[bi].count == 0 {
            let l = nodes[bi].index as usize;
            vec![l, l + 1]
        } else {
            vec![bi]
        };
        while kids.len() < 4 {
            let open = kids.iter().enumerate().filter(|(_, &k)| nodes[k].count == 0)
                .max_by(|a, b| area(&nodes[*a.1]).total_cmp(&area(&nodes[*b.1])));
            let Some((i, &k)) = open else { break };
            let l = nodes[k].index as usize;
            kids[i] = l;
            kids.push(l + 1);
        }
        let mut w = Node4::NONE;
        for (s, &k) in kids.iter().enumerate() {
            let n = &nodes[k];
            let mag = (0..3).map(|a| n.min[a].abs().max(n.max[a].abs())).fold(0.0, f64::max);
            let m = WIDEN * mag + 1e-30;
            for a in 0..3 {
                w.lo[a][s] = to_f32(n.min[a] - m, true);
                w.hi[a][s] = to_f32(n.max[a] + m, false);
            }
            if n.count > 0 {
                w.child[s] = n.index;
                w.count[s] = n.count;
            } else {
                let ci = out.len();
                out.push(Node4::NONE);
                w.child[s] = ci as u32;
                todo.push((k, ci));
            }
        }
        out[wi] = w;
    }
    out
}

/// One ray in the form the box test wants: origin widened by its own rounding, and the
/// inverse direction (finite: a zero component gives 1e30 of its sign).
#[derive(Clone, Copy, Debug)]
pub struct Ray4 {
    /// Origin plus and minus its slack, per axis (the near side of a slab uses the one
    /// that makes the box larger).
    o_lo: [f32; 3],
    o_hi: [f32; 3],
    inv: [f32; 3],
}

impl Ray4 {
    /// `org`, `dir` in f64 (dir need not be unit).
    #[inline]
    pub fn new(org: [f64; 3], dir: [f64; 3]) -> Ray4 {
        let mag = org[0].abs().max(org[1].abs()).max(org[2].abs());
        // the slack is 16x f32's rounding of the origin: nearest rounding below is covered
        let s = WIDEN * mag + 1e-30;
        let mut r = Ray4 { o_lo: [0.0; 3], o_hi: [0.0; 3], inv: [0.0; 3] };
        for a in 0..3 {
            // lo side: lo - (o + s), hi side: hi - (o - s)
            r.o_lo[a] = (org[a] + s) as f32;
            r.o_hi[a] = (org[a] - s) as f32;
            let d = dir[a] as f32;
            let inv = 1.0 / d;
            r.inv[a] = if inv.abs() < 1e30 { inv } else { 1e30f32.copysign(d) };
        }
        r
    }

    /// Per axis: the near and far planes' arrays of a node and the origin each is met from.
    #[inline]
    fn planes<'n>(&self, n: &'n Node4, a: usize) -> (&'n [f32; 4], &'n [f32; 4], f32, f32) {
        // a negative inverse direction swaps which plane is met first
        if self.inv[a] >= 0.0 { (&n.lo[a], &n.hi[a], self.o_lo[a], self.o_hi[a]) } else { (&n.hi[a], &n.lo[a], self.o_hi[a], self.o_lo[a]) }
    }
}

/// f32 products are off by a few ulps: the far side gets that much more.
const FAR_SLACK: f32 = 1.0 + 4e-7;

/// Entry distances of the ray into the node's four boxes, and a mask of the boxes met
/// (bit per slot; a miss is beyond `tmax`, behind, or an empty slot: `tmax` must be
/// below 1e30). SSE on x86-64.
#[cfg(target_arch = "x86_64")]
#[inline]
pub fn hit4(n: &Node4, r: &Ray4, tmax: f32) -> ([f32; 4], u32) {
    use std::arch::x86_64::*;
    // SAFETY: SSE is part of x86-64; the loads and the store are of [f32; 4] arrays
    unsafe {
        let mut tn = _mm_setzero_ps();
        let mut tf = _mm_set1_ps(tmax);
        for a in 0..3 {
            let (nb, fb, on, of) = r.planes(n, a);
            let inv = _mm_set1_ps(r.inv[a]);
            let t0 = _mm_mul_ps(_mm_sub_ps(_mm_loadu_ps(nb.as_ptr()), _mm_set1_ps(on)), inv);
            let t1 = _mm_mul_ps(_mm_sub_ps(_mm_loadu_ps(fb.as_ptr()), _mm_set1_ps(of)), inv);
            tn = _mm_max_ps(tn, t0);
            tf = _mm_min_ps(tf, t1);
        }
        let ok = _mm_cmple_ps(tn, _mm_mul_ps(tf, _mm_set1_ps(FAR_SLACK)));
        let mut out = [0.0f32; 4];
        _mm_storeu_ps(out.as_mut_ptr(), tn);
        (out, _mm_movemask_ps(ok) as u32)
    }
}

/// Entry distances of the ray into the node's four boxes (the portable form).
#[cfg(not(target_arch = "x86_64"))]
#[inline]
pub fn hit4(n: &Node4, r: &Ray4, tmax: f32) -> ([f32; 4], u32) {
    let mut tn = [0.0f32; 4];
    let mut tf = [tmax; 4];
    for a in 0..3 {
        let (nb, fb, on, of) = r.planes(n, a);
        for s in 0..4 {
            tn[s] = tn[s].max((nb[s] - on) * r.inv[a]);
            tf[s] = tf[s].min((fb[s] - of) * r.inv[a]);
        }
    }
    let mask = (0..4).filter(|&s| tn[s] <= tf[s] * FAR_SLACK).fold(0, |m, s| m | 1 << s);
    (tn, mask)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bvh::{Aabb, Bvh};
    use glam::DVec3;

    fn lcg(s: &mut u64) -> f64 {
        *s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (*s >> 11) as f64 / (1u64 << 53) as f64
    }

    fn random_tree(seed: u64, n: usize, scale: f64, off: f64) -> Bvh {
        let mut s = seed;
        let boxes: Vec<Aabb> = (0..n).map(|_| {
            let c = DVec3::new(lcg(&mut s), lcg(&mut s), lcg(&mut s)) * scale + off;
            let e = DVec3::new(lcg(&mut s), lcg(&mut s), lcg(&mut s)) * scale * 0.02;
            Aabb { min: c - e, max: c + e }
        }).collect();
        Bvh::build(&boxes)
    }

    #[test]
    fn every_primitive_in_one_leaf() {
        let b = random_tree(1, 3000, 10.0, 0.0);
        let mut seen = vec![0; b.wide_prims.len()];
        let mut stack = vec![0usize];
        while let Some(w) = stack.pop() {
            let n = &b.wide[w];
            for s in 0..4 {
                if n.child[s] == EMPTY { continue; }
                if n.count[s] > 0 {
                    for p in n.child[s]..n.child[s] + n.count[s] { seen[b.wide_prims[p as usize] as usize] += 1; }
                } else {
                    stack.push(n.child[s] as usize);
                }
            }
        }
        assert!(seen.iter().all(|&c| c == 1), "every primitive in exactly one leaf");
    }

    /// The f32 test never misses a box that the f64 slab test meets, far from the origin too.
    #[test]
    fn conservative_against_f64() {
        for (seed, scale, off) in [(2u64, 1.0, 0.0), (3, 100.0, 5000.0), (4, 0.01, -300.0)] {
            let mut s = seed;
            for _ in 0..20000 {
                let lo = DVec3::new(lcg(&mut s), lcg(&mut s), lcg(&mut s)) * scale + off;
                let e = DVec3::new(lcg(&mut s), lcg(&mut s), lcg(&mut s)) * scale * 0.1;
                let bn = BvhNode { min: lo.to_array(), max: (lo + e).to_array(), index: 0, count: 1 };
                let org = DVec3::new(lcg(&mut s), lcg(&mut s), lcg(&mut s)) * scale * 3.0 + off - scale;
                // aim near the box's corner or edge, or axis-parallel
                let target = lo + e * DVec3::new(lcg(&mut s).round(), lcg(&mut s), lcg(&mut s).round());
                let mut dir = (target - org).normalize();
                if lcg(&mut s) < 0.2 { dir = DVec3::new(0.0, 0.0, dir.z.signum()); }
                let inv = DVec3::ONE / dir;
                let t0 = (lo - org) * inv;
                let t1 = (lo + e - org) * inv;
                let tn = t0.min(t1).max_element().max(0.0);
                let tf = t0.max(t1).min_element();
                if !(tn <= tf) { continue; }
                let w = collapse(&[bn]);
                let r = Ray4::new(org.to_array(), dir.to_array());
                let (t, mask) = hit4(&w[0], &r, 1e10);
                assert!(mask & 1 == 1 && t[0] <= tn as f32 * (1.0 + 1e-5) + 1e-30, "missed: org {org} dir {dir} box {lo}+{e} f64 {tn} f32 {}", t[0]);
                assert_eq!(mask, 1, "empty slots never met");
            }
        }
    }
}
