//! Rays of Radiance's ray tree (`ray.h`, `rayorigin`): types, weights,
//! coefficients, clip sets, media, and the values a traced ray returns.

use crate::color::{bright, intens, Color, BLACK, WHITE};
use candela_geom::Hit;
use glam::DVec3;
use std::sync::Arc;

/// Radiance's FHUGE.
pub const FHUGE: f64 = 1e10;
pub use candela_geom::FTINY;

pub const PRIMARY: u32 = 0o1;
pub const RSHADOW: u32 = 0o2;
pub const REFLECTED: u32 = 0o4;
pub const REFRACTED: u32 = 0o10;
pub const TRANS: u32 = 0o20;
pub const RAMBIENT: u32 = 0o40;
pub const RSPECULAR: u32 = 0o100;
pub const TSHADOW: u32 = 0o200;
pub const TAMBIENT: u32 = 0o400;
pub const TSPECULAR: u32 = 0o1000;
pub const SHADOW: u32 = RSHADOW | TSHADOW;
pub const AMBIENT: u32 = RAMBIENT | TAMBIENT;
pub const SPECULAR: u32 = RSPECULAR | TSPECULAR;
/// Types that increase the reflection level.
pub const RAYREFL: u32 = RSHADOW | REFLECTED | RAMBIENT | RSPECULAR;

/// How a ray's value is computed (Radiance's `revf`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Eval {
    /// Normal tracing.
    Trace,
    /// Computing a source's potential: intersect only the aimed source.
    SrcValue,
}

/// One ray and, after tracing, its results.
#[derive(Clone, Debug)]
pub struct Ray {
    // --- input ---
    pub org: DVec3,
    pub dir: DVec3,
    /// Maximum distance (0 = none).
    pub rmax: f64,
    pub rtype: u32,
    /// OR of all ray types from the primary to this ray.
    pub crtype: u32,
    pub rlvl: i32,
    pub weight: f64,
    pub coef: Color,
    /// Source this ray is aimed at (-1 = none).
    pub rsrc: i32,
    /// Antimatter clip set: modifiers to ignore.
    pub clipset: Option<Arc<Vec<u32>>>,
    /// Clip set for children (set by antimatter).
    pub newcset: Option<Arc<Vec<u32>>>,
    pub cext: Color,
    pub albedo: Color,
    pub gecc: f64,
    pub eval: Eval,
    /// Sum of ancestors' distances (for `T`).
    pub dist_before: f64,
    /// Sum of ancestors' distances along shadow ancestry (for `Ts`).
    pub shadow_dist_before: f64,
    /// Ray number in this path (for function caches).
    pub rno: u64,
    /// Hits (modifier, front side) of the ancestors reached by transmission only,
    /// kept when the scene has antimatter (for its penetration test).
    pub trans_hits: Option<Arc<Vec<(u32, bool)>>>,
    /// Sources that scatter into this ray in a mist (Radiance's `slights`):
    /// indices into the source list, shared along the ray path, replaced (not
    /// modified) when a mist boundary changes it.
    pub slights: Option<Arc<Vec<i32>>>,
    // --- results ---
    pub hit: Option<Hit>,
    /// Object hit (global object number; a `source` object for distant hits), or u32::MAX.
    pub robj: u32,
    pub rot: f64,
    pub rop: DVec3,
    pub ron: DVec3,
    pub rod: f64,
    pub pert: DVec3,
    pub pcol: Color,
    pub rcol: Color,
    pub mcol: Color,
    pub rmt: f64,
    pub rxt: f64,
    pub uv: [f64; 2],
    /// Modifier of the hit surface (global), u32::MAX if void/none.
    pub rmod: u32,
    /// Number of surface flips done (for rayreorient).
    pub rflips: u32,
}

impl Ray {
    /// A primary ray.
    pub fn primary(org: DVec3, dir: DVec3, cext: Color, albedo: Color, gecc: f64) -> Ray {
        let mut r = Ray {
            org, dir, rmax: 0.0, rtype: PRIMARY, crtype: PRIMARY, rlvl: 0, weight: 1.0, coef: WHITE,
            rsrc: -1, clipset: None, newcset: None, cext, albedo, gecc, eval: Eval::Trace,
            dist_before: 0.0, shadow_dist_before: 0.0, rno: 0, trans_hits: None, slights: None,
            hit: None, robj: u32::MAX, rot: FHUGE, rop: org, ron: -dir, rod: 1.0, pert: DVec3::ZERO,
            pcol: WHITE, rcol: BLACK, mcol: BLACK, rmt: FHUGE, rxt: FHUGE, uv: [0.0; 2], rmod: u32::MAX, rflips: 0,
        };
        r.clear();
        r
    }

    /// Reset results for (re)evaluation (`rayclear`).
    pub fn clear(&mut self) {
        self.newcset = self.clipset.clone();
        self.hit = None;
        self.robj = u32::MAX;
        self.rmod = u32::MAX;
        self.rot = FHUGE;
        self.rmt = FHUGE;
        self.rxt = FHUGE;
        self.rop = self.org;
        self.ron = -self.dir;
        self.rod = 1.0;
        self.pert = DVec3::ZERO;
        self.rflips = 0;
        self.uv = [0.0; 2];
        self.pcol = WHITE;
        self.mcol = BLACK;
        self.rcol = BLACK;
    }

    /// Start a child ray of type `rt` from this ray's hit point (`rayorigin`).
    /// Returns `None` if the ray should not be traced (expired weight, depth
    /// limit, roulette). `rc` is the coefficient (`None` = 1). `lr`, `lw` are
    /// `-lr` and `-lw`; `u` is a uniform random number for roulette.
    pub fn child(&self, rt: u32, rc: Option<Color>, lr: i32, lw: f64, u: &mut dyn FnMut() -> f64) -> Option<Ray> {
        let mut r = Ray::blank();
        if self.child_into(&mut r, rt, rc, lr, lw, u) { Some(r) } else { None }
    }

    /// An empty ray (to be filled by [`Ray::child_into`]).
    pub fn blank() -> Ray {
        Ray::primary(DVec3::ZERO, DVec3::ZERO, BLACK, BLACK, 0.0)
    }

    /// Like [`Ray::child`], but fills `r` in place (no large moves); returns
    /// false if the child should not be traced (then `r` is unspecified).
    pub fn child_into(&self, r: &mut Ray, rt: u32, rc: Option<Color>, lr: i32, lw: f64, u: &mut dyn FnMut() -> f64) -> bool {
        let (rw, coef) = match rc { None => (1.0, WHITE), Some(c) => (intens(c).min(1.0), c) };
        if self.rot >= FHUGE * 0.99 { return false; }
        r.org = self.rop;
        r.dir = DVec3::ZERO;
        r.rtype = rt;
        r.crtype = self.crtype | rt;
        r.rlvl = self.rlvl;
        r.weight = self.weight * rw;
        r.coef = coef;
        r.rsrc = self.rsrc;
        r.cext = self.cext;
        r.albedo = self.albedo;
        r.gecc = self.gecc;
        r.eval = self.eval;
        r.dist_before = self.dist_before + self.rot;
        r.shadow_dist_before = if self.crtype & SHADOW != 0 { self.shadow_dist_before + self.rot } else { 0.0 };
        r.rno = self.rno + 1;
        r.trans_hits = None;
        r.slights = self.slights.clone();
        if rt & RAYREFL != 0 {
            r.rlvl += 1;
            if r.rsrc >= 0 { r.rsrc = -1; }
            r.clipset = self.clipset.clone();
            r.rmax = 0.0;
        } else {
            r.clipset = self.newcset.clone();
            r.rmax = if self.rmax > FTINY { self.rmax - self.rot } else { 0.0 };
        }
        let re = self.cext.min_element() * self.rot;
        if re > 0.1 {
            if re > 92.0 { r.weight = 0.0; } else { r.weight *= (-re).exp(); }
        }
        r.clear();
        if r.weight <= 0.0 { return false; }
        if r.crtype & SHADOW != 0 { return true; }
        if lr <= 0 && rc.is_some() {
            if lr < 0 && r.rlvl > -lr { return false; }
            if r.weight >= lw { return true; }
            if u() > r.weight / lw { return false; }
            let f = lw / r.weight;
            r.coef *= f;
            r.weight = lw;
            return true;
        }
        r.weight >= lw && r.rlvl <= lr.abs()
    }

    /// Effective distance: mirrored length if the mirrored part dominates (`raydistance`).
    pub fn distance(&self) -> f64 {
        if bright(self.mcol) > 0.5 * bright(self.rcol) { self.rmt } else { self.rxt }
    }

    /// Reverse the surface orientation (`flipsurface`).
    pub fn flip(&mut self) {
        self.rod = -self.rod;
        self.ron = -self.ron;
        self.pert = -self.pert;
        self.rflips += 1;
    }

    /// Perturbed normal and its dot with the ray (`raynormal`).
    pub fn normal(&self) -> (DVec3, f64) {
        let n = self.ron + self.pert;
        let l = n.length();
        if l == 0.0 { return (self.ron, self.rod); }
        let mut n = n / l;
        let mut nd = -n.dot(self.dir);
        if (nd > 0.0) != (self.rod > 0.0) {
            n += self.dir * (2.0 * nd);
            nd = -nd;
        }
        (n, nd)
    }

    /// True if direction `v` goes to the other side of the surface (`thrudir`).
    pub fn thrudir(&self, v: DVec3) -> bool { (self.rod > 0.0) ^ (self.ron.dot(v) > 0.0) }
}
