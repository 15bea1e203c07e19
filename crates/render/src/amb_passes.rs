//! The irradiance cache built in passes, for backends that trace many rays
//! at once (the GPU, and its CPU twin [`CpuPassTracer`]).
//!
//! Radiance's cache is serial: a ray that finds no record computes one at once,
//! and the next ray may use it. A GPU traces thousands of ray trees together,
//! so here a batch goes through stages instead:
//!
//! 1. **defer**: the backend traces the batch with every level-0 ambient
//!    evaluation (the indirect light seen by primary rays and their
//!    specular/transmitted continuations) *noted* instead of computed: an
//!    [`AmbQuery`] with the point, normals, ray weight and the coefficient that
//!    carries its light to the primary ray.
//! 2. **passes, coarse to fine**: queries that the cache covers (Radiance's own
//!    acceptance test, `sumambient`) take their value from it. Of the rest, one
//!    per grid cell of size `maxarad·aa` becomes a record site; all sites'
//!    hemisphere samples (Radiance's stratified samples, then its `-as`
//!    super-samples where the first ones differ most) are traced as one batch
//!    by the backend; records get Radiance 5's Hessian radii, gradients and
//!    corral flags (`amb_result`, `amb_store`, shared with the serial cache).
//!    Then the cell size halves (down to `minarad·aa`, the smallest area a
//!    record covers) and the uncovered queries are looked up again, until
//!    none is left. So every query ends with a value: interpolated, or its own record,
//!    or (a hemisphere without usable samples) `-av`: never black by omission.
//! 3. **complete**: the backend adds each query's value times its coefficient
//!    (the GPU keeps the coefficient; the CPU twin replays the ray tree with the
//!    same random numbers and the values filled in).
//!
//! Deeper levels work the same way, recursively: a record's sample rays are
//! traced with *their* first ambient evaluations (level L+1) noted, those
//! queries are resolved by passes at level L+1 (records with Radiance's
//! weight `AVGREFL^L` and its lookup rules per level), and the samples are
//! completed before the level-L records are made. At level `-ab` the
//! constant `-av` applies, as in Radiance. The difference from Radiance is
//! the order in which records are made (per pass instead of per ray).
//!
//! At level 0 the passes follow Radiance's serial order more closely: the
//! queries are resolved in groups in ray order, each query sees only the records
//! made at queries before it (`AmbRecord::seq`), and one that took its value
//! before a nearby earlier record existed looks it up again (`relook`).
//!
//! No user-visible knob: the cell sizes come from `-ar`/`-aa` through
//! `minarad`/`maxarad` and the records made, the samples from `-ad`/`-as`.

use crate::ambient::{getambdiffs, Hemi, AVGREFL, MINADIV};
use crate::color::{Color, BLACK};
use crate::ray::{Ray, FTINY};
use crate::trace::Tls;
use crate::{Backend, PrimaryRay, Renderer, TraceMode, Traced};
use glam::DVec3;
use rayon::prelude::*;
use std::collections::{HashMap, HashSet};
use std::sync::atomic::{AtomicU64, Ordering};

/// An ambient evaluation noted while tracing.
#[derive(Clone, Copy, Debug, Default)]
pub struct AmbQuery {
    /// Index of the ray (primary or sample) in its batch.
    pub ray: u32,
    /// Hit point, surface normal (as the ray tree holds it: `Ray::ron`) and shading normal.
    pub pos: DVec3,
    pub ron: DVec3,
    pub nrm: DVec3,
    /// What the value is multiplied by on its way to the batch's ray (GPU:
    /// coefficient product times the material's diffuse colour).
    pub coef: Color,
    pub weight: f64,
    pub rlvl: i32,
    pub crtype: u32,
    pub cext: Color,
    /// Surface (and instance) the sample rays must not hit again (GPU: planar self-intersection).
    pub skip: u32,
    pub skip_inst: u32,
}

impl AmbQuery {
    /// The query for CPU ray `r` with shading normal `nrm` and diffuse colour `aval`.
    pub fn from_ray(r: &Ray, nrm: DVec3, aval: Color) -> AmbQuery {
        AmbQuery { ray: 0, pos: r.rop, ron: r.ron, nrm, coef: aval, weight: r.weight, rlvl: r.rlvl, crtype: r.crtype,
            cext: r.cext, skip: u32::MAX, skip_inst: u32::MAX }
    }
    /// The ray at the query point, as the cache's lookups and records read it.
    pub fn ray(&self) -> Ray {
        let mut r = Ray::blank();
        r.org = self.pos;
        r.rop = self.pos;
        r.ron = self.ron;
        r.rot = 0.0;
        r.weight = self.weight;
        r.rlvl = self.rlvl;
        r.crtype = self.crtype;
        r.cext = self.cext;
        r
    }
}

/// What the CPU renderer does at an ambient evaluation of level
/// [`Tls::defer_level`] when [`Tls::defer`] is set.
pub enum Defer {
    /// Note the query and return black.
    Collect(Vec<AmbQuery>),
    /// Return the `next` value (times the diffuse colour); `bad` if there is none.
    Replay { vals: Vec<Color>, next: usize, bad: bool },
}

/// One hemisphere sample ray of a record.
#[derive(Clone, Copy, Debug, Default)]
pub struct SampleRay {
    pub org: DVec3,
    pub dir: DVec3,
    pub weight: f64,
    pub rlvl: i32,
    pub rtype: u32,
    pub crtype: u32,
    pub cext: Color,
    pub skip: u32,
    pub skip_inst: u32,
    /// Random stream index (unique per sample in a run).
    pub index: u64,
    /// Ambient level the ray's tree starts at (the record's level + 1).
    pub level: i32,
}

/// A traced sample: radiance (coefficient 1) and distance to the first hit.
#[derive(Clone, Copy, Debug, Default)]
pub struct SampleOut {
    pub value: Color,
    pub dist: f64,
    pub ok: bool,
}

/// A backend that can run the stages.
pub trait PassTracer: Sync {
    /// Trace `rays` with level-0 ambient noted; `out` gets everything else.
    fn defer(&self, rays: &[PrimaryRay], mode: TraceMode, out: &mut [Traced]) -> Vec<AmbQuery>;
    /// Add the queries' values `amb[k]` (irradiance factors) to `out`.
    fn complete(&self, rays: &[PrimaryRay], mode: TraceMode, out: &mut [Traced], queries: &[AmbQuery], amb: &[Color]);
    /// Trace record sample rays; with `defer`, their ambient at their own
    /// level is noted (the queries' `ray` = sample index), else computed as
    /// the level allows (at `-ab`: `-av`).
    fn samples(&self, s: &[SampleRay], defer: bool) -> (Vec<SampleOut>, Vec<AmbQuery>);
    /// Add the sample queries' values to `outs`.
    fn complete_samples(&self, s: &[SampleRay], outs: &mut [SampleOut], queries: &[AmbQuery], amb: &[Color]);
    /// Device description.
    fn describe(&self) -> String;
    /// See [`Backend::batch_hint`].
    fn batch_hint(&self) -> usize { 0 }
    /// Cache lookups of queries `idx` at `level` done by the device, if it
    /// does them (`None`: the host looks all of them up): per query the
    /// weighted value sum and weight sum of `sumambient`, or `None` where the
    /// host must look that one up (a record needing a leak test). With `order`, query
    /// `idx[n]` sees only records whose `seq` is at most `order + idx[n]` (`AmbRecord::seq`).
    fn lookup(&self, _rd: &Renderer, _qs: &[AmbQuery], _idx: &[usize], _level: i32, _order: Option<u64>) -> Option<Vec<Option<(Color, f64)>>> { None }
}

/// A [`Backend`] that runs a [`PassTracer`] with the cache built in passes
/// (for `-ab` > 0 with `-aa` > 0; with other settings `defer` notes nothing).
pub struct PassBackend<'a, T: PassTracer> {
    pub rd: &'a Renderer,
    pub tracer: T,
    /// Next random stream index of record construction.
    counter: AtomicU64,
    /// Record sites (records made, or hemispheres without usable samples) and sample rays traced (diagnostics).
    pub records: AtomicU64,
    pub sample_rays: AtomicU64,
    /// Sample-ray batches traced per record level (diagnostics: each is a round trip on a GPU).
    pub rounds: [AtomicU64; 8],
    /// Nanoseconds spent in: lookups, site set-up, tracing (backend), adding samples, making
    /// records, and the device's part of the lookups.
    pub nanos: [AtomicU64; 6],
    /// Queries, and lookups made (a query is looked up once per pass until covered).
    pub queries: AtomicU64,
    pub lookups: AtomicU64,
    /// Lookups the device left to the host (an octree deeper than its walk's stack).
    pub host_lookups: AtomicU64,
    /// `CANDELA_AMB_STATS`: 0 quiet, 1 totals when dropped, 2 also a line per sample batch.
    verbose: u32,
    /// Level-0 queries resolved so far (the group schedule, [`PassBackend::group_size`]).
    primary_done: AtomicU64,
    /// `CANDELA_AMB_GROUP`: `all` (one group per batch), a number (fixed size), else doubling.
    group: GroupRule,
    /// [`TAIL_SITES`], or `CANDELA_AMB_TAIL` (diagnostics).
    tail_sites: usize,
}

/// How the level-0 queries of a batch are split into groups resolved one after another.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GroupRule {
    /// The whole batch at once.
    All,
    /// Groups of this many queries.
    Fixed(usize),
    /// A group as large as all queries resolved before it (1, 1, 2, 4, 8, ...).
    Doubling,
}

/// Adds the time `f` takes to `acc` (diagnostics).
fn timed<R>(acc: &AtomicU64, f: impl FnOnce() -> R) -> R {
    let t = std::time::Instant::now();
    let r = f();
    acc.fetch_add(t.elapsed().as_nanos() as u64, Ordering::Relaxed);
    r
}

/// Uncovered queries few enough to become sites all at once (see `resolve`).
const TAIL_SITES: usize = 16;

const SITE_SALT: u64 = 0xA5B1_0C0D_E5EE_D001;

/// A record being built: its hemisphere, settings, random stream and the
/// sample rays planned but not yet traced (cell i, j, sample number k,
/// value factor, ray).
struct Site {
    hp: Hemi,
    wt: f64,
    weight: f64,
    sgn: f64,
    r: Ray,
    t: Tls,
    skip: (u32, u32),
    plan: Vec<(usize, usize, usize, Color, SampleRay)>,
}

impl<'a, T: PassTracer> PassBackend<'a, T> {
    pub fn new(rd: &'a Renderer, tracer: T) -> Self {
        PassBackend { rd, tracer, counter: AtomicU64::new(1 << 40), records: AtomicU64::new(0), sample_rays: AtomicU64::new(0), rounds: Default::default(), nanos: Default::default(), queries: AtomicU64::new(0), lookups: AtomicU64::new(0), host_lookups: AtomicU64::new(0),
            verbose: std::env::var("CANDELA_AMB_STATS").ok().map(|v| v.parse().unwrap_or(1)).unwrap_or(0),
            primary_done: AtomicU64::new(0),
            tail_sites: std::env::var("CANDELA_AMB_TAIL").ok().and_then(|v| v.parse().ok()).unwrap_or(TAIL_SITES),
            group: match std::env::var("CANDELA_AMB_GROUP").as_deref() {
                Ok("all") => GroupRule::All,
                Ok(v) => v.parse::<usize>().map(|n| GroupRule::Fixed(n.max(1))).unwrap_or(GroupRule::Doubling),
                Err(_) => GroupRule::Doubling,
            } }
    }

    /// Cache values of queries `idx` at `level` (None: not covered): on the
    /// device where the tracer looks records up, else (and for the queries it
    /// leaves to the host) with `sumambient`.
    fn lookup(&self, qs: &[AmbQuery], idx: &[usize], level: i32, order: Option<u64>) -> Vec<Option<Color>> {
        let rd = self.rd;
        let ns = rd.sources.list.len();
        self.lookups.fetch_add(idx.len() as u64, Ordering::Relaxed);
        let t0 = std::time::Instant::now();
        let host0 = self.host_lookups.load(Ordering::Relaxed);
        timed(&self.nanos[0], || {
            let dev = if rd.ambcache.is_empty() { None } else { timed(&self.nanos[5], || self.tracer.lookup(rd, qs, idx, level, order)) };
            let t_dev = t0.elapsed().as_secs_f64();
            let found: Vec<Option<Color>> = idx.par_iter().enumerate().map_init(|| Tls::new(ns), |t, (n, &k)| {
                let (acol, w) = match dev.as_ref().and_then(|d| d[n]) {
                    Some(v) => v,
                    None => {
                        if dev.is_some() { self.host_lookups.fetch_add(1, Ordering::Relaxed); }
                        let q = &qs[k];
                        rd.sumambient_upto(&q.ray(), q.nrm, level, order.map_or(u64::MAX, |b| b + k as u64), t)
                    }
                };
                (w > FTINY).then(|| acol / w)
            }).collect();
            if self.verbose >= 2 {
                eprintln!("amb lookup: level {level}, {} queries, {} records, device {:.4} s, {} left to the host, total {:.4} s",
                    idx.len(), rd.ambcache.len(), t_dev, self.host_lookups.load(Ordering::Relaxed) - host0, t0.elapsed().as_secs_f64());
            }
            found
        })
    }

    /// Size of the next group of level-0 queries after `done` of them.
    fn group_size(&self, done: u64) -> usize {
        match self.group {
            GroupRule::All => usize::MAX,
            GroupRule::Fixed(n) => n,
            GroupRule::Doubling => (done as usize).max(1),
        }
    }

    /// Values of level-`level` queries, building records where the cache has none.
    /// `order`: for level-0 queries, the serial position of `qs[0]` (see `AmbRecord::seq`).
    pub fn resolve(&self, qs: &[AmbQuery], level: i32, order: Option<u64>) -> Vec<Color> {
        let rd = self.rd;
        let aa = rd.params.aa;
        self.queries.fetch_add(qs.len() as u64, Ordering::Relaxed);
        let mut amb = vec![BLACK; qs.len()];
        // 1: value from a lookup, 2: a site (its own record's value)
        let mut state = vec![0u8; qs.len()];
        let mut pending: Vec<usize> = (0..qs.len()).collect();
        // level 0 follows Radiance's serial order (see `order`): its first pass spaces the
        // sites as far apart as the level's records reach (`aa` times their typical radius,
        // Radiance's acceptance distance; a site closer to another would be covered by that
        // one's record in serial order, a wider spacing leaves out queries that the serial
        // order makes records at: tutorial_room honeybee-medium, cells of maxarad·aa = 16,
        // 8, 4, 2 m chose other sites than Radiance's records 1.36 m apart), and each query
        // sees only the records of queries before it (`AmbRecord::seq`, `relook`). Deeper
        // levels have no serial order to follow (their queries come from many records'
        // hemispheres at once) and keep maxarad·aa, halved per pass: the typical radius
        // there too measured worse (the twin's scatter on that case 10.5% against 6.8%).
        let finest = rd.minarad * aa;
        let mut cell = rd.maxarad * aa;
        if level == 0 { if let Some(r) = rd.ambcache.typical_radius(level) { cell = (r * aa).clamp(finest, cell); } }
        for pass in 0.. {
            if pending.is_empty() { break; }
            let found = self.lookup(qs, &pending, level, order);
            let mut left = Vec::new();
            for (&k, v) in pending.iter().zip(found) {
                match v { Some(c) => { amb[k] = c; state[k] = 1; } None => left.push(k) }
            }
            if left.is_empty() { break; }
            // at the finest cell, passes go on until every query is covered
            // (a record covers at least minarad·aa around itself); the last
            // resort, after many passes, makes every query left a site, as does a
            // tail of a few queries (another round trip for them costs more on a
            // GPU than the records they might share)
            // (not at level 0: there the tail is a few sensors or pixels, often close enough
            // to reuse each other's records as Radiance's serial cache does, and making each
            // its own record moved coarse presets' answers off Radiance's: tutorial_room
            // honeybee-medium scatter 11-13% against Radiance's mean, 4-6% without)
            let last = pass >= 24 || (level > 0 && left.len() <= self.tail_sites);
            let sites: Vec<usize> = if last { left.clone() } else { spaced_sites(qs, &left, cell) };
            let vals = self.build(qs, &sites, level, order);
            for (&k, &(v, _)) in sites.iter().zip(&vals) { amb[k] = v; state[k] = 2; }
            // level 0, Radiance's serial visibility: a query after a new site in serial order
            // that took its value from the cache before the site's record existed takes it
            // again with that record (as Radiance's lookup there would have), if in its reach
            let again = if order.is_some() { relook(qs, &state, &sites, &vals, aa) } else { Vec::new() };
            if last {
                if !again.is_empty() {
                    for (&k, v) in again.iter().zip(self.lookup(qs, &again, level, order)) { if let Some(c) = v { amb[k] = c; } }
                }
                break;
            }
            let done: HashSet<usize> = sites.into_iter().collect();
            pending = left.into_iter().filter(|k| !done.contains(k)).chain(again).collect();
            cell = (cell * 0.5).max(finest);
        }
        amb
    }

    /// Build level-`level` records at `sites` (query indices); returns each site's value and
    /// its record's larger radius (0 without a record).
    fn build(&self, qs: &[AmbQuery], sites: &[usize], level: i32, order: Option<u64>) -> Vec<(Color, f64)> {
        let rd = self.rd;
        let p = &rd.params;
        let ns = rd.sources.list.len();
        let base = self.counter.fetch_add(sites.len() as u64, Ordering::Relaxed);
        // hemisphere set-up and the first n x n sample rays (`makeambient`, `samp_hemi`)
        let mut st: Vec<Option<Site>> = timed(&self.nanos[1], || sites.par_iter().enumerate().map(|(si, &k)| {
            let q = &qs[k];
            let r = q.ray();
            let mut t = Tls::new(ns);
            t.rng = crate::rng::Rng::for_ray(p.seed ^ SITE_SALT, base + si as u64);
            let sgn = if r.ron.dot(q.nrm) < 0.0 { -1.0 } else { 1.0 };
            let mut weight = AVGREFL.powi(level);
            if r.weight < 0.1 * weight { weight = 1.25 * r.weight; }
            let (hp, wt) = rd.hemi_new(Color::splat(AVGREFL), &r, weight * sgn, true, p.ad, &mut t)?;
            let mut site = Site { hp, wt, weight, sgn, r, t, skip: (q.skip, q.skip_inst), plan: Vec::new() };
            for i in (0..site.hp.ns).rev() {
                for j in (0..site.hp.ns).rev() {
                    if let Some((c, sr)) = self.sample_of(&mut site, i, j, level) { site.plan.push((i, j, 0, c, sr)); }
                }
            }
            Some(site)
        }).collect());
        self.trace_plans(&mut st, level);
        // super-samples where the first ones differ most (`ambsupersamp`)
        let any = st.par_iter_mut().map(|s| {
            let Some(s) = s.as_mut() else { return false };
            let n = s.hp.ns;
            if s.hp.samp_ok <= 0 || (s.hp.samp_ok as usize) < n * n || s.hp.samp_ok as usize <= MINADIV * MINADIV { return false; }
            let mut cnt = (p.as_ as f64 * s.wt + 0.5) as i64;
            if cnt < 4 * n as i64 { return false; }
            let earr = getambdiffs(&s.hp);
            let mut e2rem: f64 = earr[..n * n].iter().map(|&x| x as f64).sum();
            'cells: for i in 0..n {
                for j in 0..n {
                    if e2rem <= FTINY { break 'cells; }
                    let e = earr[i * n + j] as f64;
                    let nss = (e / e2rem * cnt as f64 + s.t.rand()) as i64;
                    for k in 1..=nss.max(0) as usize {
                        match self.sample_of(s, i, j, level) {
                            Some((c, sr)) => s.plan.push((i, j, k, c, sr)),
                            None => break,
                        }
                        cnt -= 1;
                        if cnt == 0 { break 'cells; }
                    }
                    e2rem -= e;
                }
            }
            !s.plan.is_empty()
        }).reduce(|| false, |a, b| a || b);
        if any { self.trace_plans(&mut st, level); }
        // records (`doambient`'s end, `makeambient`)
        // (radii and gradients in parallel, then stored in site order so that the cache does not depend on threads)
        let vals: Vec<(Color, f64)> = timed(&self.nanos[4], || {
            let made: Vec<Result<(Ray, f64, f64, crate::ambient::AmbResult), Color>> = st.into_par_iter().map(|s| {
                let Some(Site { mut hp, r, wt, weight, sgn, .. }) = s else { return Err(rd.dumbamb(Color::ONE)) };
                if hp.samp_ok == 0 { return Err(rd.dumbamb(Color::ONE)); }
                let n = hp.ns;
                if hp.samp_ok > 0 && (hp.samp_ok as usize) < n * n { hp.samp_ok = -hp.samp_ok; }
                let res = rd.amb_result(&mut hp, r.rop, wt, true, true);
                Ok((r, weight, sgn, res))
            }).collect();
            made.into_iter().zip(sites.iter()).map(|(m, &k)| match m {
                Ok((r, weight, sgn, res)) => {
                    let reach = res.reach();
                    (rd.amb_store(&r, qs[k].nrm, level, weight, sgn, res, order.map_or(0, |b| b + k as u64 + 1)), reach)
                }
                Err(c) => (c, 0.0),
            }).collect()
        });
        self.records.fetch_add(sites.len() as u64, Ordering::Relaxed);
        vals
    }

    /// Sample (i, j) of a site's hemisphere: the child ray as `ambsample`
    /// makes it, with the factor its value gets (`None`: weight or roulette ended it).
    fn sample_of(&self, s: &mut Site, i: usize, j: usize, level: i32) -> Option<(Color, SampleRay)> {
        let p = &self.rd.params;
        let rng = &mut s.t.rng;
        let c = s.r.child(s.hp.atyp, Some(Color::splat(AVGREFL)), p.lr, p.lw, &mut || rng.f64())?;
        let dir = crate::ambient::hemi_dir(&s.hp, i, j, &mut s.t);
        let scale = c.coef * s.hp.acoef / AVGREFL;
        let sr = SampleRay { org: s.r.rop, dir, weight: c.weight, rlvl: c.rlvl, rtype: c.rtype, crtype: c.crtype,
            cext: c.cext, skip: s.skip.0, skip_inst: s.skip.1, index: 0, level: level + 1 };
        Some((scale, sr))
    }

    /// Trace every site's planned samples as one batch (their own ambient
    /// resolved at the next level) and add them to the hemispheres.
    fn trace_plans(&self, st: &mut [Option<Site>], level: i32) {
        let mut rays = Vec::new();
        for s in st.iter().flatten() { for pl in &s.plan { rays.push(pl.4); } }
        if rays.is_empty() { return; }
        let base = self.counter.fetch_add(rays.len() as u64, Ordering::Relaxed);
        for (k, r) in rays.iter_mut().enumerate() { r.index = base + k as u64; }
        let deeper = level + 1 < self.rd.params.ab;
        self.rounds[(level as usize).min(7)].fetch_add(1, Ordering::Relaxed);
        let t0 = std::time::Instant::now();
        let (mut outs, sub) = timed(&self.nanos[2], || self.tracer.samples(&rays, deeper));
        if self.verbose >= 2 {
            eprintln!("amb batch: level {level}, {} rays, {:.4} s, {} queries", rays.len(), t0.elapsed().as_secs_f64(), sub.len());
        }
        if !sub.is_empty() {
            let v = self.resolve(&sub, level + 1, None);
            timed(&self.nanos[2], || self.tracer.complete_samples(&rays, &mut outs, &sub, &v));
        }
        self.sample_rays.fetch_add(rays.len() as u64, Ordering::Relaxed);
        let mut starts = Vec::with_capacity(st.len());
        let mut at = 0;
        for s in st.iter() { starts.push(at); if let Some(s) = s { at += s.plan.len(); } }
        timed(&self.nanos[3], || st.par_iter_mut().zip(starts).for_each(|(s, mut at)| {
            let Some(s) = s.as_mut() else { return };
            let plan = std::mem::take(&mut s.plan);
            let mut dead: Option<(usize, usize)> = None;
            for (i, j, k, c, sr) in plan {
                let o = outs[at];
                at += 1;
                if k > 0 && dead == Some((i, j)) { continue; }
                let ok = o.ok && self.rd.hemi_add(&mut s.hp, i, j, k, sr.org, sr.dir, o.value * c, o.dist);
                if k == 0 { if ok { s.hp.samp_ok += 1; } } else if !ok { dead = Some((i, j)); }
            }
        }));
    }
}

/// Queries to look up again after records were made at `sites` (with radii `vals.1`):
/// those that took a value from the cache (`state` 1) and come after a site in `qs`'s
/// (serial) order, within `aa` times that site's radius of it.
fn relook(qs: &[AmbQuery], state: &[u8], sites: &[usize], vals: &[(Color, f64)], aa: f64) -> Vec<usize> {
    let made: Vec<(usize, f64)> = sites.iter().zip(vals).filter(|(_, v)| v.1 > 0.0).map(|(&k, v)| (k, v.1 * aa)).collect();
    let Some(&(first, _)) = made.iter().min_by_key(|m| m.0) else { return Vec::new() };
    let reach = made.iter().map(|m| m.1).fold(0.0, f64::max);
    let mut grid: HashMap<(i64, i64, i64), Vec<(usize, f64)>> = HashMap::new();
    let key = |p: DVec3| { let g = (p / reach).floor(); (g.x as i64, g.y as i64, g.z as i64) };
    for &(k, r) in &made { grid.entry(key(qs[k].pos)).or_default().push((k, r)); }
    (first + 1..qs.len()).filter(|&k| state[k] == 1).filter(|&k| {
        let (gx, gy, gz) = key(qs[k].pos);
        for dx in -1..=1 { for dy in -1..=1 { for dz in -1..=1 {
            if let Some(v) = grid.get(&(gx + dx, gy + dy, gz + dz)) {
                if v.iter().any(|&(s, r)| s < k && qs[s].pos.distance_squared(qs[k].pos) < r * r) { return true; }
            }
        }}}
        false
    }).collect()
}

/// Record sites for one pass: queries of `left` (in order) kept only if no
/// site already kept lies within `cell` of them with a similar normal, so that
/// the records of one pass do not overlap much (a grid with one site per cell
/// puts sites of neighbouring cells arbitrarily close).
fn spaced_sites(qs: &[AmbQuery], left: &[usize], cell: f64) -> Vec<usize> {
    let mut grid: HashMap<(i64, i64, i64), Vec<usize>> = HashMap::new();
    let key = |p: DVec3| { let g = (p / cell).floor(); (g.x as i64, g.y as i64, g.z as i64) };
    let mut sites = Vec::new();
    'q: for &k in left {
        let q = &qs[k];
        let (gx, gy, gz) = key(q.pos);
        for dx in -1..=1 { for dy in -1..=1 { for dz in -1..=1 {
            if let Some(v) = grid.get(&(gx + dx, gy + dy, gz + dz)) {
                for &o in v {
                    let p = &qs[o];
                    if p.pos.distance_squared(q.pos) < cell * cell && p.ron.dot(q.ron) > 0.9 { continue 'q; }
                }
            }
        }}}
        grid.entry((gx, gy, gz)).or_default().push(k);
        sites.push(k);
    }
    sites
}

impl<'a, T: PassTracer> Drop for PassBackend<'a, T> {
    /// `CANDELA_AMB_STATS=1`: records, sample rays and rounds per level on stderr.
    fn drop(&mut self) {
        if self.verbose == 0 { return; }
        let r: Vec<u64> = self.rounds.iter().map(|a| a.load(Ordering::Relaxed)).collect();
        let t: Vec<String> = self.nanos.iter().map(|a| format!("{:.2}", a.load(Ordering::Relaxed) as f64 * 1e-9)).collect();
        eprintln!("amb passes: {} record sites, {} sample rays, sample batches per level {:?}; seconds lookup/setup/trace/add/record/device-lookup {:?}; {} queries, {} lookups ({} of them left to the host by the device)",
            self.records.load(Ordering::Relaxed), self.sample_rays.load(Ordering::Relaxed), r, t, self.queries.load(Ordering::Relaxed), self.lookups.load(Ordering::Relaxed), self.host_lookups.load(Ordering::Relaxed));
    }
}

impl<'a, T: PassTracer> Backend for PassBackend<'a, T> {
    fn trace_batch(&self, rays: &[PrimaryRay], mode: TraceMode, out: &mut [Traced]) {
        let qs = self.tracer.defer(rays, mode, out);
        if qs.is_empty() { return; }
        // the level-0 queries in groups, in ray order, each group resolved with the records
        // of the groups before it (see `group_size`)
        let mut amb = Vec::with_capacity(qs.len());
        while amb.len() < qs.len() {
            let done = self.primary_done.load(Ordering::Relaxed);
            let g = self.group_size(done).min(qs.len() - amb.len());
            let a = amb.len();
            amb.extend(self.resolve(&qs[a..a + g], 0, Some(done)));
            self.primary_done.fetch_add(g as u64, Ordering::Relaxed);
        }
        self.tracer.complete(rays, mode, out, &qs, &amb);
    }
    fn describe(&self) -> String { format!("{}, irradiance cache in passes", self.tracer.describe()) }
    fn batch_hint(&self) -> usize { self.tracer.batch_hint() }
}

/// The CPU twin of the GPU's pass stages: the CPU renderer with ambient
/// evaluations noted (`Tls::defer`), and completion by replaying each ray
/// tree with its random stream and the values filled in.
pub struct CpuPassTracer<'a> {
    pub rd: &'a Renderer,
    pool: rayon::ThreadPool,
    /// Per source (hits, tests) over the run, as Radiance keeps them per process: `-dt`
    /// skipping weighs the sources it does not test by them. Each trace call starts its
    /// rays from a snapshot and adds what they learn; a replay (`complete`,
    /// `complete_samples`) takes a fresh snapshot, which by then holds what the ray's own
    /// ambient subtree taught, as Radiance's direct() at a point runs after that point's
    /// hemisphere (office_classic honeybee-low, -dt .5: the twin's scatter against 6
    /// Radiance runs 3.6-3.8% with the defer pass's statistics or Radiance's initial (1, 2)
    /// per ray, 1.17% with the replay's; Radiance's own 1.51%; sensor 35 +9% before). The
    /// replay's shadow-test choices may then differ from the defer pass's; they draw no
    /// random numbers and note no queries, and a replay that used its values otherwise
    /// fails the ray (`replayed`), never silently.
    stats: Vec<(AtomicU64, AtomicU64)>,
}

const SAMPLE_SALT: u64 = 0x5EED_0F5A_3B1E_0001;

impl<'a> CpuPassTracer<'a> {
    pub fn new(rd: &'a Renderer) -> Self {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(rd.threads.max(1)).build().expect("thread pool");
        let ns = rd.sources.list.len();
        CpuPassTracer { rd, pool, stats: (0..ns).map(|_| (AtomicU64::new(1), AtomicU64::new(2))).collect() }
    }

    /// The run's source statistics now.
    fn snapshot(&self) -> Vec<(u32, u32)> {
        self.stats.iter().map(|(h, n)| {
            let (mut h, mut n) = (h.load(Ordering::Relaxed), n.load(Ordering::Relaxed));
            while n > 0xffff_fff0 { h >>= 1; n >>= 1; }
            (h as u32, n as u32)
        }).collect()
    }

    /// Add what a ray's tests changed from `snap` to the run's statistics.
    fn learn(&self, snap: &[(u32, u32)], t: &Tls) {
        for ((a, b), (h, n)) in t.src_stats.iter().zip(snap).zip(&self.stats) {
            if a.1 > b.1 { n.fetch_add((a.1 - b.1) as u64, Ordering::Relaxed); }
            if a.0 > b.0 { h.fetch_add((a.0 - b.0) as u64, Ordering::Relaxed); }
        }
    }

    /// Trace a primary ray with `defer` at level 0, its shadow statistics from `snap`
    /// (see [`CpuPassTracer::stats`]).
    fn primary_one(&self, r: &PrimaryRay, mode: TraceMode, defer: Defer, snap: &[(u32, u32)], t: &mut Tls) -> (Traced, Option<Defer>) {
        t.src_stats.copy_from_slice(snap);
        t.defer_level = 0;
        t.defer = Some(defer);
        let o = self.rd.trace_primary(r, mode, t);
        (o, t.defer.take())
    }

    /// Trace one record sample ray from its level, with `defer` at that level.
    fn sample_one(&self, sr: &SampleRay, defer: Option<Defer>, snap: &[(u32, u32)], t: &mut Tls) -> (SampleOut, Option<Defer>) {
        let rd = self.rd;
        let mut r = Ray::blank();
        r.org = sr.org;
        r.dir = sr.dir;
        r.rtype = sr.rtype;
        r.crtype = sr.crtype;
        r.rlvl = sr.rlvl;
        r.weight = sr.weight;
        r.cext = sr.cext;
        r.clear();
        t.rng = crate::rng::Rng::for_ray(rd.params.seed ^ SAMPLE_SALT, sr.index);
        t.src_stats.copy_from_slice(snap);
        t.amb_depth = sr.level;
        t.defer_level = sr.level;
        t.defer = defer;
        rd.rayvalue(&mut r, t);
        t.amb_depth = 0;
        t.defer_level = 0;
        let d = t.defer.take();
        let v = r.rcol;
        let ok = v.is_finite();
        (SampleOut { value: if ok { v } else { BLACK }, dist: r.distance(), ok }, d)
    }
}

/// Values per batch ray, in the order the ray's tree met them.
fn per_ray(n: usize, queries: &[AmbQuery], amb: &[Color]) -> Vec<Vec<Color>> {
    let mut per: Vec<Vec<Color>> = vec![Vec::new(); n];
    for (q, a) in queries.iter().zip(amb) { per[q.ray as usize].push(*a); }
    per
}

/// True if a replay used exactly the `n` values it was given.
fn replayed(d: &Option<Defer>, n: usize) -> bool {
    matches!(d, Some(Defer::Replay { next, bad: false, .. }) if *next == n)
}

impl<'a> PassTracer for CpuPassTracer<'a> {
    fn defer(&self, rays: &[PrimaryRay], mode: TraceMode, out: &mut [Traced]) -> Vec<AmbQuery> {
        let ns = self.rd.sources.list.len();
        let snap = self.snapshot();
        let per: Vec<Vec<AmbQuery>> = self.pool.install(|| out.par_iter_mut().zip(rays.par_iter()).enumerate().map_init(
            || Tls::new(ns),
            |t, (i, (o, r))| {
                let (res, d) = self.primary_one(r, mode, Defer::Collect(Vec::new()), &snap, t);
                self.learn(&snap, t);
                *o = res;
                let Some(Defer::Collect(mut v)) = d else { return Vec::new() };
                for q in v.iter_mut() { q.ray = i as u32; }
                v
            }).collect());
        per.into_iter().flatten().collect()
    }

    fn complete(&self, rays: &[PrimaryRay], mode: TraceMode, out: &mut [Traced], queries: &[AmbQuery], amb: &[Color]) {
        let rd = self.rd;
        let ns = rd.sources.list.len();
        let per = per_ray(rays.len(), queries, amb);
        let snap = self.snapshot();
        self.pool.install(|| out.par_iter_mut().zip(rays.par_iter()).zip(per.into_par_iter()).for_each_init(
            || Tls::new(ns),
            |t, ((o, r), vals)| {
                if vals.is_empty() { return; }
                let n = vals.len();
                let (res, d) = self.primary_one(r, mode, Defer::Replay { vals, next: 0, bad: false }, &snap, t);
                if replayed(&d, n) { *o = res; } else { o.failed = true; rd.failures.fetch_add(1, Ordering::Relaxed); }
            }));
    }

    fn samples(&self, s: &[SampleRay], defer: bool) -> (Vec<SampleOut>, Vec<AmbQuery>) {
        let ns = self.rd.sources.list.len();
        let snap = self.snapshot();
        let res: Vec<(SampleOut, Vec<AmbQuery>)> = self.pool.install(|| s.par_iter().enumerate().map_init(|| Tls::new(ns), |t, (i, sr)| {
            let (o, d) = self.sample_one(sr, if defer { Some(Defer::Collect(Vec::new())) } else { None }, &snap, t);
            self.learn(&snap, t);
            let mut qs = match d { Some(Defer::Collect(v)) => v, _ => Vec::new() };
            for q in qs.iter_mut() { q.ray = i as u32; }
            (o, qs)
        }).collect());
        let mut outs = Vec::with_capacity(res.len());
        let mut all = Vec::new();
        for (o, q) in res { outs.push(o); all.extend(q); }
        (outs, all)
    }

    fn complete_samples(&self, s: &[SampleRay], outs: &mut [SampleOut], queries: &[AmbQuery], amb: &[Color]) {
        let ns = self.rd.sources.list.len();
        let per = per_ray(s.len(), queries, amb);
        let snap = self.snapshot();
        self.pool.install(|| outs.par_iter_mut().zip(s.par_iter()).zip(per.into_par_iter()).for_each_init(|| Tls::new(ns), |t, ((o, sr), vals)| {
            if vals.is_empty() { return; }
            let n = vals.len();
            let (res, d) = self.sample_one(sr, Some(Defer::Replay { vals, next: 0, bad: false }), &snap, t);
            if replayed(&d, n) { *o = res; } else { o.ok = false; }
        }));
    }

    fn describe(&self) -> String { format!("CPU, {} threads", self.rd.threads) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn q(x: f64) -> AmbQuery {
        AmbQuery { pos: DVec3::new(x, 0.0, 0.0), ron: DVec3::Z, nrm: DVec3::Z, weight: 1.0, ..Default::default() }
    }

    /// Serial visibility at level 0: after records at sites 2 and 6 (reach `aa` x radius =
    /// 0.5 x 2 = 1), the queries looked up before them that come later in serial order and
    /// lie within their reach are looked up again; earlier queries, sites, unresolved ones
    /// and those out of reach are not.
    #[test]
    fn relook_takes_later_queries_in_reach() {
        let qs: Vec<AmbQuery> = [0.0, 0.5, 1.0, 1.5, 2.5, 5.0, 6.0, 6.5, 9.0].iter().map(|&x| q(x)).collect();
        // 0: unresolved, 1: looked up, 2: site
        let state = [1u8, 1, 2, 1, 0, 1, 2, 1, 1];
        let sites = [2usize, 6];
        let vals = [(Color::ONE, 2.0), (Color::ONE, 2.0)];
        let again = relook(&qs, &state, &sites, &vals, 0.5);
        // query 3 (x 1.5, after site 2, 0.5 away): yes; 4 unresolved; 5 (x 5.0): 4.0 from site 2
        // and before site 6; 7 (x 6.5): after site 6, 0.5 away; 8 (x 9.0): out of reach
        assert_eq!(again, vec![3, 7]);
        // a site without a record (radius 0) makes no query look again
        assert!(relook(&qs, &state, &sites, &[(Color::ONE, 0.0), (Color::ONE, 0.0)], 0.5).is_empty());
    }

    /// Sites of one pass are at least `cell` apart (with similar normals), in query order.
    #[test]
    fn spaced_sites_keep_their_distance() {
        let qs: Vec<AmbQuery> = [0.0, 0.6, 1.2, 1.3, 2.6].iter().map(|&x| q(x)).collect();
        assert_eq!(spaced_sites(&qs, &[0, 1, 2, 3, 4], 1.25), vec![0, 3, 4]);
        assert_eq!(spaced_sites(&qs, &[1, 2, 3, 4], 1.25), vec![1, 4]);
    }
}
