//! A binned-SAH bounding volume hierarchy over surface bounding boxes, stored
//! flat (`#[repr(C)]` nodes, children adjacent) so the GPU can read the same array.

use bytemuck::{Pod, Zeroable};
use glam::DVec3;

use crate::bvh4::{collapse, Node4};

/// An axis-aligned box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    pub min: DVec3,
    pub max: DVec3,
}

impl Aabb {
    /// The empty box.
    pub const EMPTY: Aabb = Aabb { min: DVec3::splat(f64::INFINITY), max: DVec3::splat(f64::NEG_INFINITY) };
    /// Grow to include a point.
    pub fn add_point(&mut self, p: DVec3) { self.min = self.min.min(p); self.max = self.max.max(p); }
    /// Grow to include a box.
    pub fn add(&mut self, b: &Aabb) { self.min = self.min.min(b.min); self.max = self.max.max(b.max); }
    /// Surface area (0 for empty).
    pub fn area(&self) -> f64 {
        let d = self.max - self.min;
        if d.x < 0.0 { 0.0 } else { 2.0 * (d.x * d.y + d.y * d.z + d.z * d.x) }
    }
    /// Centre.
    pub fn center(&self) -> DVec3 { 0.5 * (self.min + self.max) }
    /// True if nothing was added.
    pub fn is_empty(&self) -> bool { self.min.x > self.max.x }
}

/// A BVH node: bounds, and either two children (`count == 0`, left child at
/// `index`, right at `index + 1`) or a leaf of `count` primitives starting at
/// `index` in [`Bvh::prims`].
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
#[repr(C)]
pub struct BvhNode {
    pub min: [f64; 3],
    pub max: [f64; 3],
    pub index: u32,
    pub count: u32,
}

/// The hierarchy: nodes (root at 0) and the primitive order of leaves (up to 4 a leaf:
/// the GPU's tree), and for the CPU's traversal a tree of four children to a node, over
/// leaves of one primitive where the boxes allow (empty for an empty tree), with its own
/// primitive order. On the CPU the finer tree was 12-20% faster on the corpus (2026-12-25).
#[derive(Clone, Debug, Default)]
pub struct Bvh {
    pub nodes: Vec<BvhNode>,
    pub prims: Vec<u32>,
    pub wide: Vec<Node4>,
    pub wide_prims: Vec<u32>,
}

const BINS: usize = 16;

/// Largest leaf of the GPU's binary tree.
const GPU_LEAF: usize = 4;

impl Bvh {
    /// Build over primitive boxes: both trees.
    pub fn build(boxes: &[Aabb]) -> Bvh {
        // the two builds side by side (scene loading is on the critical path of short runs)
        let ((nodes, prims), (fine, wide_prims)) = if boxes.len() > 1000 {
            rayon::join(|| binary(boxes, GPU_LEAF), || binary(boxes, 1))
        } else {
            (binary(boxes, GPU_LEAF), binary(boxes, 1))
        };
        Bvh { nodes, prims, wide: collapse(&fine), wide_prims }
    }

    /// Bounds of the whole tree.
    pub fn bounds(&self) -> Aabb {
        let n = &self.nodes[0];
        Aabb { min: DVec3::from_array(n.min), max: DVec3::from_array(n.max) }
    }
}

/// A binary tree by binned SAH, leaves of at most `max_leaf` primitives unless more are
/// cheaper by the SAH (or share one centre): nodes and the primitive order of leaves.
fn binary(boxes: &[Aabb], max_leaf: usize) -> (Vec<BvhNode>, Vec<u32>) {
    let mut prims: Vec<u32> = (0..boxes.len() as u32).collect();
    let centers: Vec<DVec3> = boxes.iter().map(|b| b.center()).collect();
    let mut nodes = Vec::with_capacity(2 * boxes.len().max(1));
    nodes.push(BvhNode::zeroed());
    if boxes.is_empty() {
        nodes[0] = BvhNode { min: [0.0; 3], max: [-1.0; 3], index: 0, count: 0 };
        // an empty leaf: count 0 with min>max never hits
        return (nodes, prims);
    }
    let mut stack = vec![(0usize, 0usize, boxes.len())];
    while let Some((ni, start, end)) = stack.pop() {
        let mut bb = Aabb::EMPTY;
        let mut cb = Aabb::EMPTY;
        for &p in &prims[start..end] {
            bb.add(&boxes[p as usize]);
            cb.add_point(centers[p as usize]);
        }
        let n = end - start;
        let leaf = |nodes: &mut Vec<BvhNode>| {
            nodes[ni] = BvhNode { min: bb.min.to_array(), max: bb.max.to_array(), index: start as u32, count: n as u32 };
        };
        if n <= max_leaf { leaf(&mut nodes); continue; }
        // find best split by binned SAH
        let ext = cb.max - cb.min;
        let mut best = (f64::INFINITY, 0usize, 0usize);
        for axis in 0..3 {
            if ext[axis] <= 0.0 { continue; }
            let mut bins = [(Aabb::EMPTY, 0usize); BINS];
            let scale = BINS as f64 / ext[axis];
            for &p in &prims[start..end] {
                let b = (((centers[p as usize][axis] - cb.min[axis]) * scale) as usize).min(BINS - 1);
                bins[b].0.add(&boxes[p as usize]);
                bins[b].1 += 1;
            }
            let mut right_area = [0.0; BINS];
            let mut acc = Aabb::EMPTY;
            let mut cnt = 0;
            let mut right_cnt = [0usize; BINS];
            for i in (1..BINS).rev() {
                acc.add(&bins[i].0);
                cnt += bins[i].1;
                right_area[i] = acc.area();
                right_cnt[i] = cnt;
            }
            let mut acc = Aabb::EMPTY;
            let mut cnt = 0;
            for i in 0..BINS - 1 {
                acc.add(&bins[i].0);
                cnt += bins[i].1;
                if cnt == 0 || right_cnt[i + 1] == 0 { continue; }
                let cost = acc.area() * cnt as f64 + right_area[i + 1] * right_cnt[i + 1] as f64;
                if cost < best.0 { best = (cost, axis, i); }
            }
        }
        let leaf_cost = bb.area() * n as f64;
        let mid;
        if best.0.is_finite() && (best.0 < leaf_cost || n > 16) {
            let (axis, bin) = (best.1, best.2);
            let scale = BINS as f64 / ext[axis];
            let slice = &mut prims[start..end];
            let mut i = 0;
            let mut j = slice.len();
            while i < j {
                let b = (((centers[slice[i] as usize][axis] - cb.min[axis]) * scale) as usize).min(BINS - 1);
                if b <= bin { i += 1; } else { j -= 1; slice.swap(i, j); }
            }
            mid = start + i;
        } else if n > 16 || !best.0.is_finite() && n > max_leaf {
            // degenerate centres: split in the middle of the list
            if ext.max_element() <= 0.0 && n <= 64 { leaf(&mut nodes); continue; }
            mid = start + n / 2;
        } else {
            leaf(&mut nodes);
            continue;
        }
        if mid == start || mid == end { leaf(&mut nodes); continue; }
        let li = nodes.len();
        nodes.push(BvhNode::zeroed());
        nodes.push(BvhNode::zeroed());
        nodes[ni] = BvhNode { min: bb.min.to_array(), max: bb.max.to_array(), index: li as u32, count: 0 };
        stack.push((li, start, mid));
        stack.push((li + 1, mid, end));
    }
    (nodes, prims)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn build_covers_all_prims_once() {
        let mut boxes = Vec::new();
        for i in 0..1000 {
            let p = DVec3::new((i % 10) as f64, ((i / 10) % 10) as f64, (i / 100) as f64);
            boxes.push(Aabb { min: p, max: p + 0.5 });
        }
        let b = Bvh::build(&boxes);
        let mut seen = vec![0; 1000];
        for n in &b.nodes {
            if n.count > 0 {
                for &p in &b.prims[n.index as usize..(n.index + n.count) as usize] { seen[p as usize] += 1; }
            }
        }
        assert!(seen.iter().all(|&c| c == 1));
    }
}
