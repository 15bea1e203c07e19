//! The indirect (ambient) calculation (`ambient.c`, `ambcomp.c`): stratified
//! hemisphere sampling with super-sampling, Hessian-based record radii and
//! gradients, and Radiance's irradiance cache with its acceptance tests.
//! With `-aa 0` it is pure Monte Carlo path tracing.

use crate::color::{bright, intens, mean, Color, BLACK};
use crate::ray::*;
use crate::trace::Tls;
use crate::Renderer;
use glam::DVec3;
use parking_lot::RwLock;
use std::f64::consts::PI;

pub(crate) const AVGREFL: f64 = 0.5;

pub(crate) const MINADIV: usize = 7;
const OCTSCALE: f64 = 1.0;

/// One cached irradiance record.
#[derive(Clone, Debug)]
pub struct AmbRecord {
    pub pos: DVec3,
    pub ndir: DVec3,
    pub udir: DVec3,
    pub val: Color,
    pub rad: [f64; 2],
    pub gpos: [f64; 2],
    pub gdir: [f64; 2],
    pub lvl: i32,
    pub weight: f64,
    pub corral: u32,
    /// For the cache built in passes (amb_passes.rs): 1 + the serial position of the level-0
    /// query the record was made at, so that a query sees only the records Radiance's serial
    /// order would have made before it; 0 (every other record): seen by every lookup.
    pub seq: u64,
}

/// The part of a record the lookup tests first, kept contiguous in its node.
#[derive(Clone, Copy)]
struct Key {
    ndir: [f32; 3],
    weight: f32,
    lvl: i32,
    idx: u32,
    /// The record's position (f32) and the square of a distance beyond which no query can
    /// accept it (`aa` times its larger radius, with room for the f32 rounding): most
    /// records a lookup meets fail on position, and this rejects them without reading the
    /// record itself.
    pos: [f32; 3],
    reach2: f32,
}

#[derive(Default)]
struct Node {
    kids: Option<usize>,
    list: Vec<Key>,
    /// Records in this node and below (empty subtrees are skipped by lookups).
    nrec: u32,
    /// Bit i: child i holds records (so a lookup skips empty children without reading them).
    kid_mask: u8,
}

/// The box of the reach spheres of the records in a node and below (f32, a little larger):
/// a lookup outside it would reject every one of them on position, so it skips the subtree,
/// with the same sum (Radiance walks it: most nodes a lookup met were such). Kept apart from
/// the nodes (`Tree::reach`, same index) so that eight siblings' boxes share few cache lines.
#[derive(Clone, Copy)]
struct Reach {
    lo: [f32; 3],
    hi: [f32; 3],
}

impl Reach {
    const EMPTY: Reach = Reach { lo: [f32::INFINITY; 3], hi: [f32::NEG_INFINITY; 3] };
    /// Grow by one record's box.
    fn add(&mut self, lo: [f32; 3], hi: [f32; 3]) {
        for j in 0..3 { self.lo[j] = self.lo[j].min(lo[j]); self.hi[j] = self.hi[j].max(hi[j]); }
    }
    /// True if `p` lies outside (no record below can accept it).
    #[inline]
    fn excludes(&self, p: [f32; 3]) -> bool {
        p[0] < self.lo[0] || p[0] > self.hi[0] || p[1] < self.lo[1] || p[1] > self.hi[1] || p[2] < self.lo[2] || p[2] > self.hi[2]
    }
}

/// Per-lookup constants of `sumambient`.
struct Look<'a> {
    r: &'a Ray,
    rn: DVec3,
    al: i32,
    sgn: f64,
    ron: glam::Vec3,
    wlim: f32,
    aa: f64,
    minarad: f64,
    seq_lim: u64,
    /// The query point in f32 (the keys' and reach boxes' precision).
    rop32: [f32; 3],
    reach_skip: bool,
    /// Radiance's initial limit (10 degrees plus `aa` radians) and the same widened for the
    /// ray's weight (`pow(weight, 0.13)`, asked once per lookup, not per node).
    maxangle0: f64,
    maxangle_w: f64,
}

/// The irradiance cache: records in an octree over the scene cube.
pub struct AmbCache {
    inner: RwLock<Tree>,
    /// The `-af` file new records are appended to (`ambstore`).
    pub(crate) sink: parking_lot::Mutex<Option<crate::ambstore::AmbSink>>,
    /// True while `sink` holds a file (checked without locking).
    pub(crate) saving: std::sync::atomic::AtomicBool,
    /// Records loaded from the `-af` file.
    pub(crate) loaded: std::sync::atomic::AtomicUsize,
    /// Lookups skip subtrees out of their records' reach (`Reach`); off with
    /// `CANDELA_AMB_NOREACH=1`, which walks the tree as Radiance does (same sums, slower:
    /// the test `reach_skip_changes_nothing` compares the two).
    reach_skip: bool,
}

struct Tree {
    nodes: Vec<Node>,
    /// Per node (same index): its records' reach.
    reach: Vec<Reach>,
    recs: Vec<AmbRecord>,
    /// Sum of log brightness of stored values, and their count (for `-aw`).
    avsum: f64,
    navsum: u32,
    /// Per level (0..7, deeper ones with 7): sum of ln sqrt(rad0 rad1) of the records, and their count.
    lograd: [(f64, u32); 8],
}

impl Default for AmbCache {
    fn default() -> Self {
        AmbCache { inner: RwLock::new(Tree { nodes: vec![Node::default()], reach: vec![Reach::EMPTY], recs: Vec::new(), avsum: 0.0, navsum: 0, lograd: [(0.0, 0); 8] }),
            sink: parking_lot::Mutex::new(None), saving: Default::default(), loaded: Default::default(),
            reach_skip: std::env::var_os("CANDELA_AMB_NOREACH").is_none_or(|v| v == "0") }
    }
}

impl AmbCache {
    /// Number of stored records.
    pub fn len(&self) -> usize { self.inner.read().recs.len() }
    /// Geometric mean of the records' radii (sqrt(rad0 rad1)) at ambient level `lvl`, if it has
    /// any: how far apart the records of that level typically are (`aa` times it).
    pub fn typical_radius(&self, lvl: i32) -> Option<f64> {
        let (s, n) = self.inner.read().lograd[lvl.clamp(0, 7) as usize];
        (n > 0).then(|| (s / n as f64).exp())
    }
    /// Records as text lines (pos normal udir lvl weight rad0 rad1 val gpos gdir corral), like `lookamb -d`.
    pub fn dump(&self) -> String {
        let tr = self.inner.read();
        let mut out = String::new();
        for a in &tr.recs {
            out.push_str(&format!("{} {} {} {} {} {} {} {} {} {} {} {} {} {} {} {} {} {} {} {} {}\n",
                a.pos.x, a.pos.y, a.pos.z, a.ndir.x, a.ndir.y, a.ndir.z, a.udir.x, a.udir.y, a.udir.z, a.lvl, a.weight,
                a.rad[0], a.rad[1], a.val.x, a.val.y, a.val.z, a.gpos[0], a.gpos[1], a.gdir[0], a.gdir[1], a.corral));
        }
        out
    }
    /// True if empty.
    pub fn is_empty(&self) -> bool { self.len() == 0 }
}

/// The irradiance cache as flat arrays, for a device that looks records up
/// itself (the GPU's `amb_lookup`): the same octree and lists as [`AmbCache`],
/// positions relative to `centre`, in `f32`.
#[derive(Clone, Debug, Default)]
pub struct AmbFlat {
    /// Per node: first child (8 consecutive; `u32::MAX` none), list start, list length, records in and below.
    pub nodes: Vec<[u32; 4]>,
    /// Node lists (record indices), sorted by level, then decreasing weight, as the lookup reads them.
    pub keys: Vec<u32>,
    /// Per record ([`AmbFlat::REC_WORDS`] words): pos xyz, ndir xyz, udir xyz, val rgb, rad0 rad1,
    /// gpos0 gpos1, gdir0 gdir1, lvl (i32 bits), weight, corral (u32 bits), seq (u32 bits,
    /// saturated: [`AmbRecord::seq`]), 2 unused.
    pub recs: Vec<f32>,
    /// The octree cube's corner (relative to `centre`) and size.
    pub cube_org: [f32; 3],
    pub cube_size: f32,
}

impl AmbFlat {
    pub const REC_WORDS: usize = 24;
}

impl AmbCache {
    /// The cache as flat arrays for a device ([`AmbFlat`]), positions relative to `centre`.
    pub fn flat(&self, cube_org: DVec3, cube_size: f64, centre: DVec3) -> AmbFlat {
        let tr = self.inner.read();
        let mut f = AmbFlat { cube_org: (cube_org - centre).as_vec3().to_array(), cube_size: cube_size as f32, ..Default::default() };
        f.nodes.reserve(tr.nodes.len());
        for n in &tr.nodes {
            let start = f.keys.len() as u32;
            f.keys.extend(n.list.iter().map(|k| k.idx));
            f.nodes.push([n.kids.map(|k| k as u32).unwrap_or(u32::MAX), start, n.list.len() as u32, n.nrec]);
        }
        f.recs.reserve(tr.recs.len() * AmbFlat::REC_WORDS);
        for a in &tr.recs {
            let p = (a.pos - centre).as_vec3();
            let v = |x: DVec3| x.as_vec3().to_array();
            f.recs.extend_from_slice(&p.to_array());
            f.recs.extend_from_slice(&v(a.ndir));
            f.recs.extend_from_slice(&v(a.udir));
            f.recs.extend_from_slice(&[a.val.x as f32, a.val.y as f32, a.val.z as f32]);
            f.recs.extend_from_slice(&[a.rad[0] as f32, a.rad[1] as f32, a.gpos[0] as f32, a.gpos[1] as f32, a.gdir[0] as f32, a.gdir[1] as f32]);
            f.recs.extend_from_slice(&[f32::from_bits(a.lvl as u32), a.weight as f32, f32::from_bits(a.corral), f32::from_bits(a.seq.min(u32::MAX as u64 - 1) as u32), 0.0, 0.0]);
        }
        f
    }
}

#[derive(Clone, Copy, Default)]
pub(crate) struct Samp {
    p: DVec3,
    d: f64,
    v: Color,
}

pub(crate) struct Hemi {
    pub(crate) ns: usize,
    sa: Vec<Samp>,
    pub(crate) acoef: Color,
    acol: Color,
    onrm: DVec3,
    ux: DVec3,
    uy: DVec3,
    pub(crate) atyp: u32,
    pub(crate) samp_ok: i64,
    /// Reused sample ray (filled in place for each sample).
    ar: Option<Box<Ray>>,
}

/// Give a finished hemisphere's sample buffer and sample ray back to the thread's pool.
pub(crate) fn hemi_recycle(hp: Hemi, t: &mut Tls) {
    if let Some(ar) = hp.ar {
        if t.hemi_pool.len() < 64 { t.hemi_pool.push((hp.sa, ar)); }
    }
}

/// The jittered direction of cell (i, j) (two random numbers).
pub(crate) fn hemi_dir(hp: &Hemi, i: usize, j: usize, t: &mut Tls) -> DVec3 {
    let ns = hp.ns as f64;
    let (s0, s1) = (t.rand(), t.rand());
    let (x, y) = square2disk((j as f64 + s1) / ns, (i as f64 + s0) / ns);
    let zd = (1.0 - x * x - y * y).max(0.0).sqrt();
    (hp.ux * x + hp.uy * y + hp.onrm * zd).normalize()
}

fn square2disk(sx: f64, sy: f64) -> (f64, f64) {
    let a = 2.0 * sx - 1.0;
    let b = 2.0 * sy - 1.0;
    let (r, phi);
    if a > -b {
        if a > b { r = a; phi = (PI / 4.0) * (b / a); } else { r = b; phi = (PI / 4.0) * (2.0 - a / b); }
    } else if a < b {
        r = -a; phi = (PI / 4.0) * (4.0 + b / a);
    } else {
        r = -b;
        phi = if b != 0.0 { (PI / 4.0) * (6.0 - a / b) } else { 0.0 };
    }
    let r = r * 0.9999999999999;
    (r * phi.cos(), r * phi.sin())
}

impl Renderer {
    /// Multiply `aval` by the ambient (indirect) irradiance/π at `r`'s hit point
    /// with shading normal `nrm` (`multambient`).
    /// The constant ambient value (`-av`), averaged with the computed values
    /// when `-aw` > 0 (Radiance's log average, each value counted with the
    /// assumed absorption AVGREFL).
    pub(crate) fn dumbamb(&self, aval: Color) -> Color {
        let p = &self.params;
        let av = DVec3::from_array(p.av);
        if p.aw <= 0 { return aval * av; }
        let (avsum, navsum) = { let tr = self.ambcache.inner.read(); (tr.avsum, tr.navsum) };
        if navsum == 0 { return aval * av; }
        let log_absorp = (1.0 - AVGREFL).ln();
        let l = bright(av);
        if l > FTINY {
            let d = (l.ln() * p.aw as f64 + avsum + log_absorp * navsum as f64) / (p.aw as f64 + navsum as f64);
            aval * (d.exp() / l) * av
        } else {
            aval * (avsum / navsum as f64 + log_absorp).exp()
        }
    }

    pub fn multambient(&self, aval: Color, r: &mut Ray, nrm: DVec3, t: &mut Tls) -> Color {
        let p = &self.params;
        if p.ad <= 0 || t.amb_depth >= p.ab { return self.dumbamb(aval); }
        if let Some(set) = &self.amb_set {
            let inset = set.contains(&r.rmod);
            if inset != p.amb_include { return self.dumbamb(aval); }
        }
        if p.aa <= FTINY {
            let rdot = nrm.dot(r.ron);
            let sgn = if rdot < 0.0 { -1.0 } else { 1.0 };
            let want_dg = sgn * rdot < 0.9999;
            t.amb_depth += 1;
            let res = self.doambient(aval, r, r.weight * sgn, want_dg, false, t);
            t.amb_depth -= 1;
            let Some(res) = res else { return self.dumbamb(aval) };
            let mut acol = res.col;
            if res.full && want_dg {
                let v1 = r.ron.cross(nrm);
                let mut d = 1.0;
                let g = res.uv[0] * res.dg[0] + res.uv[1] * res.dg[1];
                d += sgn * v1.dot(g);
                if d >= 0.05 { acol *= d; }
            }
            return acol;
        }
        // irradiance cache
        if t.amb_depth == t.defer_level {
            if let Some(d) = t.defer.as_mut() {
                // built in passes (amb_passes.rs): note the point, or give its value
                return match d {
                    crate::amb_passes::Defer::Collect(v) => { v.push(crate::amb_passes::AmbQuery::from_ray(r, nrm, aval)); BLACK }
                    crate::amb_passes::Defer::Replay { vals, next, bad } => {
                        let c = vals.get(*next).copied();
                        *next += 1;
                        match c { Some(c) => aval * c, None => { *bad = true; BLACK } }
                    }
                };
            }
        }
        let (acol, w) = self.sumambient(r, nrm, t.amb_depth, t);
        if w > FTINY { return aval * (acol / w); }
        t.amb_depth += 1;
        let ok = self.makeambient(r, nrm, t.amb_depth - 1, t);
        t.amb_depth -= 1;
        match ok {
            Some(c) => aval * c,
            None => self.dumbamb(aval),
        }
    }

    fn makeambient(&self, r: &mut Ray, rn: DVec3, al: i32, t: &mut Tls) -> Option<Color> {
        let sgn = if r.ron.dot(rn) < 0.0 { -1.0 } else { 1.0 };
        let mut weight = AVGREFL.powi(al);
        if r.weight < 0.1 * weight { weight = 1.25 * r.weight; }
        let res = self.doambient(DVec3::splat(AVGREFL), r, weight * sgn, true, true, t)?;
        Some(self.amb_store(r, rn, al, weight, sgn, res, 0))
    }

    /// A new record from a hemisphere sampled for `r` (the end of
    /// `makeambient`): stored in the cache if complete; returns the value at
    /// `r` for shading normal `rn`.
    pub(crate) fn amb_store(&self, r: &Ray, rn: DVec3, al: i32, weight: f64, sgn: f64, res: AmbResult, seq: u64) -> Color {
        let acol = res.col / AVGREFL;
        if res.reach() <= 0.0 { return acol; }
        let n = r.ron * sgn;
        let rec = AmbRecord { pos: r.rop, ndir: n, udir: res.uv[0], val: acol, rad: res.ra, gpos: res.pg, gdir: res.dg,
            lvl: al, weight, corral: res.corral, seq };
        let mut out = acol;
        if n.dot(rn) < 0.9999 {
            if let Some(c) = extambient(&rec, r.rop, rn) { out = c; }
        }
        self.avinsert(rec, true);
        out
    }

    /// Insert a record in the cache's octree (and in the `-af` file if
    /// `save` and one is open: the records computed by this run).
    pub(crate) fn avinsert(&self, rec: AmbRecord, save: bool) {
        let bytes = (save && self.ambcache.saving.load(std::sync::atomic::Ordering::Relaxed))
            .then(|| crate::ambstore::to_file(&rec).encode());
        let aa = self.params.aa;
        let slack = 2e-6 * (rec.pos.abs().max_element() + 1.0);
        let reach = aa * rec.rad[0].max(rec.rad[1]) * 1.001 + slack;
        // the reach box, a little larger than the key's test (f32 rounding of both)
        let rb = reach * 1.0001 + slack;
        let (rlo, rhi) = ((rec.pos - rb).as_vec3().to_array(), (rec.pos + rb).as_vec3().to_array());
        let mut tr = self.ambcache.inner.write();
        let ri = tr.recs.len();
        let mut ck0 = DVec3::from_array(self.world.cube.org);
        let mut s = self.world.cube.size;
        let mut at = 0usize;
        while s * (OCTSCALE / 2.0) > rec.rad[1] * aa {
            tr.nodes[at].nrec += 1;
            tr.reach[at].add(rlo, rhi);
            if tr.nodes[at].kids.is_none() {
                let k = tr.nodes.len();
                for _ in 0..8 { tr.nodes.push(Node::default()); tr.reach.push(Reach::EMPTY); }
                tr.nodes[at].kids = Some(k);
            }
            s *= 0.5;
            let mut branch = 0;
            for i in 0..3 {
                if rec.pos[i] > ck0[i] + s { ck0[i] += s; branch |= 1 << i; }
            }
            tr.nodes[at].kid_mask |= 1 << branch;
            at = tr.nodes[at].kids.unwrap() + branch;
        }
        // keep list sorted by increasing level, then decreasing weight
        let pos = {
            let list = &tr.nodes[at].list;
            let w = rec.weight as f32;
            list.iter().position(|o| o.lvl > rec.lvl || (o.lvl == rec.lvl && o.weight <= w)).unwrap_or(list.len())
        };
        let b = bright(rec.val);
        if b > FTINY { tr.avsum += b.ln(); tr.navsum += 1; }
        let g = (rec.rad[0] * rec.rad[1]).sqrt();
        if g > 0.0 && g.is_finite() { let e = &mut tr.lograd[rec.lvl.clamp(0, 7) as usize]; e.0 += g.ln(); e.1 += 1; }
        let key = Key { ndir: rec.ndir.as_vec3().to_array(), weight: rec.weight as f32, lvl: rec.lvl, idx: ri as u32,
            pos: rec.pos.as_vec3().to_array(), reach2: (reach * reach) as f32 };
        tr.recs.push(rec);
        tr.nodes[at].list.insert(pos, key);
        tr.nodes[at].nrec += 1;
        tr.reach[at].add(rlo, rhi);
        drop(tr);
        if let Some(b) = bytes {
            // records other processes added to the file come back from the sync
            let others = self.ambcache.sink.lock().as_mut().map(|s| s.push(&b)).unwrap_or_default();
            for v in &others { self.avinsert(crate::ambstore::from_file(v), false); }
        }
    }

    /// The cache's weighted sum of record values and the sum of weights at `r` with shading normal `rn`, level `al` (`sumambient`).
    pub fn sumambient(&self, r: &Ray, rn: DVec3, al: i32, t: &mut Tls) -> (Color, f64) {
        self.sumambient_upto(r, rn, al, u64::MAX, t)
    }

    /// [`Renderer::sumambient`] with only the records whose `seq` is at most `seq_lim`.
    pub fn sumambient_upto(&self, r: &Ray, rn: DVec3, al: i32, seq_lim: u64, t: &mut Tls) -> (Color, f64) {
        let tr = self.ambcache.inner.read();
        if tr.recs.is_empty() { return (BLACK, 0.0); }
        let mut acol = BLACK;
        let sgn = if r.ron.dot(rn) < 0.0 { -1.0 } else { 1.0 };
        let maxangle0 = 10.0 * PI / 180.0 + self.params.aa;
        let lk = Look { r, rn, al, sgn, ron: r.ron.as_vec3() * sgn as f32, wlim: (0.9 * r.weight) as f32,
            aa: self.params.aa, minarad: self.minarad, seq_lim, rop32: r.rop.as_vec3().to_array(),
            reach_skip: self.ambcache.reach_skip, maxangle0,
            maxangle_w: if r.weight < 0.6 { (maxangle0 - PI / 2.0) * wpow(r.weight) + PI / 2.0 } else { maxangle0 } };
        let w = self.sumamb_node(&tr, 0, &lk, DVec3::from_array(self.world.cube.org), self.world.cube.size, &mut acol, t);
        (acol, w)
    }

    fn sumamb_node(&self, tr: &Tree, node: usize, lk: &Look, c0: DVec3, s: f64, acol: &mut Color, t: &mut Tls) -> f64 {
        let r = lk.r;
        let aa = lk.aa;
        let mut wsum = 0.0;
        let nd = &tr.nodes[node];
        if lk.reach_skip && tr.reach[node].excludes(lk.rop32) { return 0.0; }
        if let Some(k) = nd.kids {
            let s2 = s * 0.5;
            for i in 0..8 {
                if nd.kid_mask & (1 << i) == 0 { continue; }
                // out of every record's reach below: nothing to add (no call)
                if lk.reach_skip && tr.reach[k + i].excludes(lk.rop32) { continue; }
                let mut ck0 = c0;
                let mut ok = true;
                for j in 0..3 {
                    if i & (1 << j) != 0 { ck0[j] += s2; }
                    if r.rop[j] < ck0[j] - OCTSCALE * s2 || r.rop[j] > ck0[j] + (1.0 + OCTSCALE) * s2 { ok = false; break; }
                }
                if ok { wsum += self.sumamb_node(tr, k + i, lk, ck0, s2, acol, t); }
            }
            if wsum >= 0.05 && s2 * aa > lk.minarad { return wsum; }
        }
        let Some(first) = nd.list.first() else { return wsum };
        let maxangle = if first.lvl <= lk.al && r.weight < 0.6 { lk.maxangle_w } else { lk.maxangle0 };
        let ron = lk.ron;
        let rop32 = lk.rop32;
        let sgn = lk.sgn;
        let maxa2 = maxangle * maxangle;
        let pre = (maxa2 * 1.0001) as f32;
        for k in &nd.list {
            if k.lvl > lk.al || (k.lvl == lk.al && k.weight < lk.wlim) { break; }
            let dk = k.ndir[0] * ron.x + k.ndir[1] * ron.y + k.ndir[2] * ron.z;
            if dk <= 0.0 || (2.0 - 2.0 * dk) >= pre { continue; }
            // delta_t2 >= |rop - pos|^2 / max(rad)^2 (the frame is orthonormal): too far, rejected
            let (dx, dy, dz) = (rop32[0] - k.pos[0], rop32[1] - k.pos[1], rop32[2] - k.pos[2]);
            if dx * dx + dy * dy + dz * dz > k.reach2 { continue; }
            let av = &tr.recs[k.idx as usize];
            if av.seq > lk.seq_lim { continue; }
            let d = sgn * av.ndir.dot(r.ron);
            if d <= 0.0 { continue; }
            let delta_r2 = (2.0 - 2.0 * d).max(0.0);
            if delta_r2 >= maxa2 { continue; }
            let ck0 = r.rop - av.pos;
            let d = ck0.dot(av.ndir);
            if d < -lk.minarad * aa { continue; }
            let d = d / av.rad[0];
            let mut delta_t2 = d * d;
            if delta_t2 >= aa * aa { continue; }
            let vdir = av.ndir.cross(av.udir);
            let u = ck0.dot(av.udir);
            let v = ck0.dot(vdir);
            delta_t2 += (u / av.rad[0]).powi(2) + (v / av.rad[1]).powi(2);
            if delta_t2 >= aa * aa { continue; }
            if av.corral != 0 && self.plugaleak(r, av, v.atan2(u), t) { continue; }
            let Some(sct) = extambient(av, r.rop, lk.rn) else { continue };
            let w = (1.0 - delta_r2.sqrt() / maxangle) * (1.0 - delta_t2.sqrt() / aa);
            *acol += sct * w;
            wsum += w;
        }
        wsum
    }

    fn plugaleak(&self, r: &Ray, ap: &AmbRecord, ang: f64, _t: &mut Tls) -> bool {
        let ang = if ang < 0.0 { ang + 2.0 * PI } else { ang };
        if (ap.corral >> ((ang * (16.0 / PI)) as u32).min(31)) & 1 == 0 { return false; }
        let cost70sq = 0.1169778;
        let vdif = ap.pos - r.rop;
        let normdot = ap.ndir.dot(r.ron);
        let ndotd = vdif.dot(r.ron);
        let nadotd = vdif.dot(ap.ndir);
        let a = normdot * normdot - cost70sq;
        let b = 2.0 * (normdot * ndotd - nadotd * cost70sq);
        let c = ndotd * ndotd - vdif.dot(vdif) * cost70sq;
        let (roots, n) = candela_geom::surface::quadratic(a, b, c);
        if n != 2 { return true; }
        if roots[1] <= FTINY { return false; }
        let dir = vdif + ap.ndir * roots[1];
        let mut rmax = dir.length();
        if rmax == 0.0 { return false; }
        let dir = dir / rmax;
        let mut org = r.rop;
        let mut guard = 0;
        while guard < 100 {
            guard += 1;
            let Some(h) = self.world.intersect(org, dir, rmax) else { return false };
            let m = self.mods.find_material(h.modifier);
            let clipped = r.clipset.as_ref().map(|c| c.contains(&h.modifier)).unwrap_or(false);
            if let Some(m) = m {
                if !self.mods.get(m).unwrap().is_transparent() && !clipped { return true; }
            }
            org = h.point;
            rmax -= h.t;
            if rmax <= FTINY { return false; }
        }
        false
    }

    /// Hemisphere sampling (`samp_hemi` + `doambient`). Returns the sum of
    /// sample values times `rcol/n²`; with `want_grad`, also the direction
    /// gradient, and with `want_radii` the Hessian radii, position gradient and corral flags.
    fn doambient(&self, rcol: Color, r: &mut Ray, wt: f64, want_grad: bool, want_radii: bool, t: &mut Tls) -> Option<AmbResult> {
        let mut hp = self.samp_hemi(rcol, r, wt, t)?;
        let res = self.amb_result(&mut hp, r.rop, wt, want_grad, want_radii);
        hemi_recycle(hp, t);
        Some(res)
    }

    /// The sampled hemisphere's value, with gradients and radii when wanted
    /// (the part of `doambient` after sampling; no rays are traced).
    pub(crate) fn amb_result(&self, hp: &mut Hemi, rop: DVec3, wt: f64, want_grad: bool, want_radii: bool) -> AmbResult {
        let mut res = AmbResult { col: hp.acol, full: false, uv: [hp.ux, hp.uy], ra: [0.0; 2], pg: [0.0; 2], dg: [0.0; 2], corral: 0 };
        if (!want_grad && !want_radii) || hp.samp_ok < 0 || hp.ns < MINADIV { return res; }
        let m = mean(res.col);
        let (d, k, mut want_pg, mut want_dg, mut want_cr);
        if m > FTINY {
            d = 0.99 * (hp.ns * hp.ns) as f64 / m;
            k = 0.01;
            want_pg = want_radii; want_dg = want_grad; want_cr = want_radii;
        } else {
            d = 0.0; k = 1.0;
            want_pg = false; want_dg = false; want_cr = false;
        }
        if !want_radii { want_pg = false; want_cr = false; }
        let _ = &mut want_dg;
        for s in hp.sa.iter_mut() { s.v.x = mean(s.v) * d + k; }
        let mut uv = [hp.ux, hp.uy];
        let (mut ra, pg) = amb_hessian(hp, rop, &mut uv, want_radii, want_pg);
        res.uv = uv;
        if want_dg { res.dg = ambdirgrad(hp, rop, &uv); }
        if want_radii {
            let mut pg = pg;
            if want_pg {
                let d0 = pg[0].abs();
                if ra[0] * d0 > 1.0 { ra[0] = 1.0 / d0; }
                let d1 = pg[1].abs();
                if ra[1] * d1 > 1.0 { ra[1] = 1.0 / d1; }
                if ra[0] > ra[1] { ra[0] = ra[1]; }
            }
            if ra[0] < self.minarad {
                ra[0] = self.minarad;
                if ra[1] < self.minarad { ra[1] = self.minarad; }
            }
            let dd = 1.0 / wt.abs().sqrt();
            ra[0] *= dd;
            ra[1] *= dd;
            if ra[1] > 2.0 * ra[0] { ra[1] = 2.0 * ra[0]; }
            if ra[1] > self.maxarad {
                ra[1] = self.maxarad;
                if ra[0] > self.maxarad { ra[0] = self.maxarad; }
            }
            if want_cr { res.corral = self.ambcorral(hp, rop, &uv, ra[0] * self.params.aa, ra[1] * self.params.aa); }
            if want_pg {
                let dd = pg[0] * pg[0] * ra[0] * ra[0] + pg[1] * pg[1] * ra[1] * ra[1];
                if dd > 1.0 { let s = 1.0 / dd.sqrt(); pg[0] *= s; pg[1] *= s; }
                res.pg = pg;
            }
            res.ra = ra;
        }
        res.full = true;
        hp.sa.clear();
        res
    }

    /// A hemisphere over `r`'s hit point, not yet sampled (the set-up part of
    /// `samp_hemi`): divisions, frame. Returns it and the effective weight.
    pub(crate) fn hemi_new(&self, rcol: Color, r: &Ray, wt: f64, cache: bool, ad: i32, t: &mut Tls) -> Option<(Hemi, f64)> {
        let p = &self.params;
        let mut d = intens(rcol);
        if d <= FTINY { return None; }
        let backside = wt < 0.0;
        let mut wt = wt.abs();
        if !cache {
            d *= 0.8 * r.weight / (p.ad as f64 * p.lw + 1e-20);
            if wt > d { wt = d; }
        }
        let mut n = ((ad as f64 * wt).sqrt() + 0.5) as usize;
        let nmin = if cache { MINADIV } else { 1 };
        if n < nmin { n = nmin; }
        let (atyp, onrm) = if backside { (TAMBIENT, -r.ron) } else { (RAMBIENT, r.ron) };
        let ux = crate::m_normal::perpendicular(onrm, t);
        let uy = onrm.cross(ux);
        // buffers from the thread's pool (see `hemi_recycle`): no allocation per hemisphere
        let (mut sa, ar) = t.hemi_pool.pop().unwrap_or_else(|| (Vec::new(), Box::new(Ray::blank())));
        sa.clear();
        sa.resize(n * n, Samp::default());
        Some((Hemi { ns: n, sa, acoef: rcol / (n * n) as f64, acol: BLACK, onrm, ux, uy, atyp, samp_ok: 0, ar: Some(ar) }, wt))
    }

    fn samp_hemi(&self, rcol: Color, r: &mut Ray, wt: f64, t: &mut Tls) -> Option<Hemi> {
        let p = &self.params;
        let (mut hp, wt) = self.hemi_new(rcol, r, wt, p.aa > FTINY, p.ad, t)?;
        let n = hp.ns;
        for i in (0..n).rev() {
            for j in (0..n).rev() {
                if self.ambsample(&mut hp, r, i, j, 0, t) { hp.samp_ok += 1; }
            }
        }
        if hp.samp_ok == 0 { hemi_recycle(hp, t); return None; }
        if (hp.samp_ok as usize) < n * n { hp.samp_ok = -hp.samp_ok; return Some(hp); }
        if hp.samp_ok as usize <= MINADIV * MINADIV { return Some(hp); }
        let cnt = (p.as_ as f64 * wt + 0.5) as i64;
        if cnt >= 4 * n as i64 { self.ambsupersamp(&mut hp, r, cnt, t); }
        Some(hp)
    }

    fn ambsample(&self, hp: &mut Hemi, r: &mut Ray, i: usize, j: usize, n: usize, t: &mut Tls) -> bool {
        let aa = self.params.aa;
        let rc = if aa > FTINY { DVec3::splat(AVGREFL) } else { hp.acoef };
        let mut arb = hp.ar.take().unwrap_or_else(|| Box::new(Ray::blank()));
        let ok = self.child_into(r, &mut arb, hp.atyp, Some(rc), t);
        let res = if ok { self.ambsample_ray(hp, r, &mut arb, i, j, n, t) } else { false };
        hp.ar = Some(arb);
        res
    }

    #[allow(clippy::too_many_arguments)]
    fn ambsample_ray(&self, hp: &mut Hemi, _r: &mut Ray, ar: &mut Ray, i: usize, j: usize, n: usize, t: &mut Tls) -> bool {
        let aa = self.params.aa;
        if aa > FTINY { ar.coef = ar.coef * hp.acoef / AVGREFL; }
        ar.dir = hemi_dir(hp, i, j, t);
        self.rayvalue(ar, t);
        let val = ar.rcol * ar.coef;
        self.hemi_add(hp, i, j, n, ar.org, ar.dir, val, ar.distance())
    }

    /// Add sample `n` (0: the first) of cell (i, j): value `val` (coefficient
    /// applied), leaving `org` along `dir`, first hit at `zd` (the end of `ambsample`).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn hemi_add(&self, hp: &mut Hemi, i: usize, j: usize, n: usize, org: DVec3, dir: DVec3, val: Color, zd: f64) -> bool {
        let mut zd = zd;
        if zd <= FTINY { return false; }
        let idx = i * hp.ns + j;
        let ap = &mut hp.sa[idx];
        if zd * ap.d < 1.0 { ap.d = 1.0 / zd; }
        if n == 0 {
            let lim = 10.0 * self.world.cube.size + 1000.0;
            if zd > lim { zd = lim; }
            ap.p = org + dir * zd;
            ap.v = val;
        } else {
            hp.acol -= ap.v;
            let f = 1.0 / (n + 1) as f64;
            ap.v = ap.v * (n as f64 * f) + val * f;
        }
        hp.acol += ap.v;
        true
    }

    fn ambsupersamp(&self, hp: &mut Hemi, r: &mut Ray, mut cnt: i64, t: &mut Tls) {
        let earr = getambdiffs(hp);
        let ns = hp.ns;
        let mut e2rem: f64 = earr[..ns * ns].iter().map(|&x| x as f64).sum();
        for i in 0..ns {
            for j in 0..ns {
                if e2rem <= FTINY { return; }
                let e = earr[i * ns + j] as f64;
                let nss = (e / e2rem * cnt as f64 + t.rand()) as i64;
                let mut k = 1;
                while k <= nss {
                    if !self.ambsample(hp, r, i, j, k as usize, t) { break; }
                    cnt -= 1;
                    if cnt == 0 { return; }
                    k += 1;
                }
                e2rem -= e;
            }
        }
    }

    fn ambcorral(&self, hp: &Hemi, rop: DVec3, uv: &[DVec3; 2], r0: f64, r1: f64) -> u32 {
        let ns = hp.ns;
        let max_d = 1.0 / (self.minarad * self.params.aa + 0.001);
        let ang_res = 0.5 * PI / ns as f64;
        let ang_step = ang_res / (((16.0 / PI * ang_res) as i32) as f64 + 1.01);
        if ns < 8 { return 0; }
        let mut avg_d = 0.0;
        let lo = ns >> 2;
        let hi = ns * 3 / 4;
        for i in lo..hi { for j in lo..hi { avg_d += hp.sa[i * ns + j].d; } }
        avg_d *= 4.0 / (ns * ns) as f64;
        if avg_d * r0 >= 1.0 || avg_d >= max_d { return 0; }
        let mut flgs = 0u32;
        for i in 0..ns {
            let step = if i == 0 || i == ns - 1 { 1 } else { ns - 1 };
            let mut j = 0;
            while j < ns {
                let ap = &hp.sa[i * ns + j];
                j += step;
                if ap.d <= FTINY || ap.d >= max_d { continue; }
                let vec = ap.p - rop;
                let u = vec.dot(uv[0]);
                let v = vec.dot(uv[1]);
                if (r0 * r0 * u * u + r1 * r1 * v * v) * ap.d * ap.d <= u * u + v * v { continue; }
                let ang = v.atan2(u);
                let mut a1 = ang - ang_res;
                while a1 <= ang + ang_res {
                    let aa = a1 + if a1 < 0.0 { 2.0 * PI } else { 0.0 };
                    let bit = ((16.0 / PI * aa) as i32).clamp(0, 31);
                    flgs |= 1u32 << bit;
                    a1 += ang_step;
                }
            }
        }
        flgs
    }
}

/// Result of a hemisphere sampling.
pub(crate) struct AmbResult {
    col: Color,
    /// True if Hessian/gradient information was computed.
    full: bool,
    uv: [DVec3; 2],
    ra: [f64; 2],
    pg: [f64; 2],
    dg: [f64; 2],
    corral: u32,
}

impl AmbResult {
    /// The larger radius of the record this result makes (`amb_store`), 0 if it makes none.
    pub(crate) fn reach(&self) -> f64 { if self.full && self.ra[0] > FTINY { self.ra[0].max(self.ra[1]) } else { 0.0 } }
}

/// `w^0.13`, memoised for the last weight (lookups repeat the same ray weight).
fn wpow(w: f64) -> f64 {
    thread_local!(static LAST: std::cell::Cell<(f64, f64)> = const { std::cell::Cell::new((-1.0, 0.0)) });
    LAST.with(|c| {
        let (lw, lv) = c.get();
        if lw == w { return lv; }
        let v = w.powf(0.13);
        c.set((w, v));
        v
    })
}

fn extambient(ap: &AmbRecord, pv: DVec3, nv: DVec3) -> Option<Color> {
    let vdir = ap.ndir.cross(ap.udir);
    let mut d = 1.0;
    d += (pv - ap.pos).dot(ap.udir * ap.gpos[0] + vdir * ap.gpos[1]);
    let v1 = ap.ndir.cross(nv);
    d += v1.dot(ap.udir * ap.gdir[0] + vdir * ap.gdir[1]);
    let min_d = 0.05;
    let max_d = 20.0;
    let d = d.clamp(min_d, max_d);
    if d > min_d { Some(ap.val * d) } else { None }
}

pub(crate) fn getambdiffs(hp: &Hemi) -> Vec<f32> {
    let ns = hp.ns;
    let normf = 1.0 / (bright(hp.acoef) + FTINY);
    let mut earr = vec![0.0f32; 2 * ns * ns];
    let (e0, e1) = earr.split_at_mut(ns * ns);
    let b = |i: usize, j: usize| bright(hp.sa[i * ns + j].v);
    for i in 0..ns {
        for j in 0..ns {
            let bb = b(i, j);
            let idx = i * ns + j;
            if i > 0 {
                let b1 = b(i - 1, j);
                let d2 = (bb - b1) * (bb - b1) * normf / (bb + b1 + FTINY);
                e1[idx] += d2 as f32;
                e1[idx - ns] += d2 as f32;
            }
            if j == 0 { continue; }
            let b1 = b(i, j - 1);
            let d2 = (bb - b1) * (bb - b1) * normf / (bb + b1 + FTINY);
            e1[idx] += d2 as f32;
            e1[idx - 1] += d2 as f32;
            if i == 0 { continue; }
            let b1 = b(i - 1, j - 1);
            let d2 = (bb - b1) * (bb - b1) * normf / (bb + b1 + FTINY);
            e1[idx] += d2 as f32;
            e1[idx - ns - 1] += d2 as f32;
        }
    }
    let c = 6.0f32 / 3.0;
    e1[0] *= c;
    e1[ns - 1] *= c;
    e1[(ns - 1) * ns] *= c;
    e1[(ns - 1) * ns + ns - 1] *= c;
    let c5 = 6.0f32 / 5.0;
    for i in 1..ns.saturating_sub(1) {
        e1[i * ns] *= c5;
        e1[i * ns + ns - 1] *= c5;
    }
    for j in 1..ns.saturating_sub(1) {
        e1[j] *= c5;
        e1[(ns - 1) * ns + j] *= c5;
    }
    for i in 0..ns.saturating_sub(1) {
        for j in 0..ns - 1 {
            let k = i * ns + j;
            let v = e1[k];
            e0[k] += 0.5 * v + 0.125 * (e1[k + 1] + e1[k + ns]);
            e0[k + 1] += 0.125 * v;
            e0[k + ns] += 0.125 * v;
        }
    }
    earr.truncate(ns * ns);
    earr
}

struct FfTri {
    r_i: DVec3,
    r_i1: DVec3,
    e_i: DVec3,
    rcp: DVec3,
    ri2_ej2: DVec3,
    i1: f64,
    i2: f64,
}

fn comp_fftri(hp: &Hemi, rop: DVec3, n0: usize, n1: usize) -> FfTri {
    let r_i = hp.sa[n0].p - rop;
    let r_i1 = hp.sa[n1].p - rop;
    let e_i = hp.sa[n1].p - hp.sa[n0].p;
    let rcp = r_i.cross(r_i1);
    let rdot_cp = 1.0 / rcp.dot(rcp);
    let dot_e = e_i.dot(e_i);
    let dot_er = e_i.dot(r_i);
    let rdot_r = 1.0 / r_i.dot(r_i);
    let rdot_r1 = 1.0 / r_i1.dot(r_i1);
    let i1 = (r_i.dot(r_i1) * (rdot_r * rdot_r1).sqrt()).clamp(-1.0, 1.0).acos() * rdot_cp.sqrt();
    let i2 = (e_i.dot(r_i1) * rdot_r1 - dot_er * rdot_r + dot_e * i1) * 0.5 * rdot_cp;
    let j2 = (0.5 * (rdot_r - rdot_r1) - dot_er * i2) / dot_e;
    FfTri { r_i, r_i1, e_i, rcp, ri2_ej2: r_i * i2 + e_i * j2, i1, i2 }
}

type M3 = [[f64; 3]; 3];

fn compose(va: DVec3, vb: DVec3) -> M3 {
    let mut m = [[0.0; 3]; 3];
    m[0][0] = 2.0 * va.x * vb.x;
    m[1][1] = 2.0 * va.y * vb.y;
    m[2][2] = 2.0 * va.z * vb.z;
    m[0][1] = va.x * vb.y + va.y * vb.x; m[1][0] = m[0][1];
    m[0][2] = va.x * vb.z + va.z * vb.x; m[2][0] = m[0][2];
    m[1][2] = va.y * vb.z + va.z * vb.y; m[2][1] = m[1][2];
    m
}

fn comp_hessian(f: &FfTri, nrm: DVec3) -> M3 {
    let d1 = 1.0 / f.r_i.dot(f.r_i);
    let d2 = 1.0 / f.r_i1.dot(f.r_i1);
    let d3 = 1.0 / f.e_i.dot(f.e_i);
    let d4 = f.e_i.dot(f.r_i);
    let i3 = (f.e_i.dot(f.r_i1) * d2 * d2 - d4 * d1 * d1 + 3.0 / d3 * f.i2) / (4.0 * f.rcp.dot(f.rcp));
    let j3 = 0.25 * d3 * (d1 * d1 - d2 * d2) - d4 * d3 * i3;
    let k3 = d3 * (f.i2 - i3 / d1 - 2.0 * d4 * j3);
    let ncp = nrm.cross(f.e_i);
    let m1 = compose(ncp, f.ri2_ej2);
    let m2 = compose(f.r_i, f.r_i);
    let m3 = compose(f.e_i, f.e_i);
    let m4 = compose(f.r_i, f.e_i);
    let dd1 = nrm.dot(f.rcp);
    let dd2 = -dd1 * f.i2;
    let dd1 = 2.0 * dd1;
    let mut h = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let mut v = m1[i][j] + dd1 * (i3 * m2[i][j] + k3 * m3[i][j] + 2.0 * j3 * m4[i][j]);
            if i == j { v += dd2; }
            h[i][j] = v * (-1.0 / PI);
        }
    }
    h
}

fn comp_gradient(f: &FfTri, nrm: DVec3) -> DVec3 {
    let f1 = 2.0 * nrm.dot(f.rcp);
    let ncp = nrm.cross(f.e_i);
    (ncp * f.i1 + f.ri2_ej2 * f1) * (0.5 / PI)
}

fn neg(m: &mut M3) { for r in m.iter_mut() { for x in r.iter_mut() { *x = -*x; } } }

fn back_ambval(hp: &Hemi, n1: usize, n2: usize, n3: usize) -> f64 {
    let s = &hp.sa;
    if s[n1].d <= s[n2].d {
        if s[n1].d <= s[n3].d { s[n1].v.x } else { s[n3].v.x }
    } else if s[n2].d <= s[n3].d { s[n2].v.x } else { s[n3].v.x }
}

/// Hessian radii (and eigen-directions into `uv`) and position gradient.
fn amb_hessian(hp: &Hemi, rop: DVec3, uv: &mut [DVec3; 2], want_ra: bool, want_pg: bool) -> ([f64; 2], [f64; 2]) {
    let ns = hp.ns;
    let ai = |i: usize, j: usize| i * ns + j;
    let nrm = hp.onrm;
    let mut hessian = [[0.0; 3]; 3];
    let mut gradient = DVec3::ZERO;
    let mut hessrow: Vec<M3> = vec![[[0.0; 3]; 3]; ns - 1];
    let mut gradrow: Vec<DVec3> = vec![DVec3::ZERO; ns - 1];
    let add_h = |h: &mut M3, a: &M3, b: &M3, c: &M3, v: f64| {
        for i in 0..3 { for j in 0..3 { h[i][j] += v * (a[i][j] + b[i][j] + c[i][j]); } }
    };
    for j in 0..ns - 1 {
        let f = comp_fftri(hp, rop, ai(0, j), ai(0, j + 1));
        if want_ra { hessrow[j] = comp_hessian(&f, nrm); }
        if want_pg { gradrow[j] = comp_gradient(&f, nrm); }
    }
    for i in 0..ns - 1 {
        let f = comp_fftri(hp, rop, ai(i, 0), ai(i + 1, 0));
        let mut hesscol = if want_ra { comp_hessian(&f, nrm) } else { [[0.0; 3]; 3] };
        let mut gradcol = if want_pg { comp_gradient(&f, nrm) } else { DVec3::ZERO };
        for j in 0..ns - 1 {
            let backg = back_ambval(hp, ai(i, j), ai(i, j + 1), ai(i + 1, j));
            let f = comp_fftri(hp, rop, ai(i, j + 1), ai(i + 1, j));
            let mut hessdia = [[0.0; 3]; 3];
            let mut graddia = DVec3::ZERO;
            if want_ra {
                hessdia = comp_hessian(&f, nrm);
                neg(&mut hesscol);
                add_h(&mut hessian, &hessrow[j], &hessdia, &hesscol, backg);
            }
            if want_pg {
                graddia = comp_gradient(&f, nrm);
                gradcol = -gradcol;
                gradient += (gradrow[j] + graddia + gradcol) * backg;
            }
            let f = comp_fftri(hp, rop, ai(i + 1, j + 1), ai(i + 1, j));
            if want_ra { hessrow[j] = comp_hessian(&f, nrm); }
            if want_pg { gradrow[j] = comp_gradient(&f, nrm); }
            let backg = back_ambval(hp, ai(i + 1, j + 1), ai(i + 1, j), ai(i, j + 1));
            let f = comp_fftri(hp, rop, ai(i, j + 1), ai(i + 1, j + 1));
            if want_ra {
                hesscol = comp_hessian(&f, nrm);
                neg(&mut hessdia);
                add_h(&mut hessian, &hessrow[j], &hessdia, &hesscol, backg);
                if i < ns - 2 { neg(&mut hessrow[j]); }
            }
            if want_pg {
                gradcol = comp_gradient(&f, nrm);
                graddia = -graddia;
                gradient += (gradrow[j] + graddia + gradcol) * backg;
                if i < ns - 2 { gradrow[j] = -gradrow[j]; }
            }
        }
    }
    let mut ra = [0.0; 2];
    if want_ra { ra = eigenvectors(uv, &hessian); }
    let mut pg = [0.0; 2];
    if want_pg { pg = [gradient.dot(uv[0]), gradient.dot(uv[1])]; }
    (ra, pg)
}

fn eigenvectors(uv: &mut [DVec3; 2], h: &M3) -> [f64; 2] {
    let mv = |v: DVec3| DVec3::new(h[0][0] * v.x + h[0][1] * v.y + h[0][2] * v.z, h[1][0] * v.x + h[1][1] * v.y + h[1][2] * v.z, h[2][0] * v.x + h[2][1] * v.y + h[2][2] * v.z);
    let a = mv(uv[0]);
    let b = mv(uv[1]);
    let h2 = [[uv[0].dot(a), uv[0].dot(b)], [uv[1].dot(a), uv[1].dot(b)]];
    let (ev, n) = candela_geom::surface::quadratic(1.0, -h2[0][0] - h2[1][1], h2[0][0] * h2[1][1] - h2[0][1] * h2[1][0]);
    let mut ev = ev;
    if n == 1 { ev[1] = ev[0]; }
    // maxarad sentinel: caller clamps
    if n == 0 { return [f64::INFINITY; 2]; }
    ev[0] = ev[0].abs();
    ev[1] = ev[1].abs();
    if ev[0] <= FTINY * FTINY || ev[1] <= FTINY * FTINY { return [f64::INFINITY; 2]; }
    let (ra, slope1);
    if ev[0] > ev[1] {
        ra = [(4.0 / ev[0]).sqrt().sqrt(), (4.0 / ev[1]).sqrt().sqrt()];
        slope1 = ev[1];
    } else {
        ra = [(4.0 / ev[1]).sqrt().sqrt(), (4.0 / ev[0]).sqrt().sqrt()];
        slope1 = ev[0];
    }
    if h2[0][1].abs() <= FTINY { return ra; }
    let slope1 = (slope1 - h2[0][0]) / h2[0][1];
    let xmag1 = (1.0 / (1.0 + slope1 * slope1)).sqrt();
    let bb = uv[0] * xmag1 + uv[1] * (slope1 * xmag1);
    let aa = uv[0] * (slope1 * xmag1) - uv[1] * xmag1;
    uv[0] = aa;
    uv[1] = bb;
    ra
}

fn ambdirgrad(hp: &Hemi, rop: DVec3, uv: &[DVec3; 2]) -> [f64; 2] {
    let mut s = [0.0; 2];
    for ap in &hp.sa {
        let vd = ap.p - rop;
        let g = ap.v.x / hp.onrm.dot(vd);
        s[0] -= uv[1].dot(vd) * g;
        s[1] += uv[0].dot(vd) * g;
    }
    let n2 = (hp.ns * hp.ns) as f64;
    [s[0] / n2, s[1] / n2]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The stratified square→disk→hemisphere map is cosine-weighted: with
    /// z = cos θ, z² is uniform on [0,1). Chi-square over 20 bins.
    #[test]
    fn hemisphere_samples_are_cosine_weighted() {
        let mut rng = crate::rng::Rng::for_ray(7, 3);
        let ns = 16;
        let mut bins = [0u32; 20];
        let mut n = 0;
        for _ in 0..200 {
            for i in 0..ns {
                for j in 0..ns {
                    let (x, y) = square2disk((j as f64 + rng.f64()) / ns as f64, (i as f64 + rng.f64()) / ns as f64);
                    let z2 = 1.0 - x * x - y * y;
                    bins[((z2 * 20.0) as usize).min(19)] += 1;
                    n += 1;
                }
            }
        }
        let e = n as f64 / 20.0;
        let chi: f64 = bins.iter().map(|&b| (b as f64 - e).powi(2) / e).sum();
        // 19 degrees of freedom: 99.9% quantile 43.8
        assert!(chi < 43.8, "chi2 = {chi}, bins {bins:?}");
    }

    /// Azimuth is uniform too.
    #[test]
    fn hemisphere_azimuth_uniform() {
        let mut rng = crate::rng::Rng::for_ray(9, 1);
        let mut bins = [0u32; 16];
        let n = 64_000;
        for _ in 0..n {
            let (x, y) = square2disk(rng.f64(), rng.f64());
            let a = y.atan2(x) + PI;
            bins[((a / (2.0 * PI) * 16.0) as usize).min(15)] += 1;
        }
        let e = n as f64 / 16.0;
        let chi: f64 = bins.iter().map(|&b| (b as f64 - e).powi(2) / e).sum();
        // 15 dof: 99.9% quantile 37.7
        assert!(chi < 37.7, "chi2 = {chi}");
    }
}
