//! candela-render: the CPU renderer (Radiance's ray tree, materials, sources,
//! ambient calculation) and the [`Backend`] trait every renderer implements.
//!
//! Data flows one way: a [`candela_geom::World`] (flat scene) plus compiled
//! [`modifiers::Modifiers`] and [`source::Sources`] make a [`Renderer`]; a
//! backend traces batches of [`PrimaryRay`]s into [`Traced`] records that the
//! writers turn into rtrace records or picture pixels.

pub mod amb_passes;
pub mod ambient;
pub mod ambstore;
pub mod color;
pub mod func;
pub mod m_aniso;
pub mod m_ashik;
pub mod m_brdf;
pub mod m_dielectric;
pub mod m_direct;
pub mod m_glass;
pub mod m_light;
pub mod m_mirror;
pub mod m_mist;
pub mod m_normal;
pub mod m_wgmd;
pub mod modifiers;
pub mod p_mxdata;
pub mod p_pict;
pub mod p_text;
pub mod params;
pub mod ray;
pub mod rng;
pub mod source;
pub mod trace;

pub use color::Color;
pub use params::{ColorSpace, RenderParams};

use candela_cal::CalLibrary;
use candela_geom::World;
use candela_scene::{RayPath, SceneError};
use glam::DVec3;
use std::sync::atomic::{AtomicU64, Ordering};

/// One ray to trace from the outside (rtrace input or an rpict pixel).
#[derive(Clone, Copy, Debug)]
pub struct PrimaryRay {
    pub org: DVec3,
    /// Unit direction; zero = no ray (output a black/empty record).
    pub dir: DVec3,
    /// Maximum distance (0 = none): `-ld`, aft clipping.
    pub rmax: f64,
    /// Sample index: selects the random stream.
    pub index: u64,
}

/// What to compute for each primary ray.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TraceMode {
    /// Radiance (or, with `-i`, irradiance at the first surface).
    Value,
    /// `-I`: irradiance at the ray origin facing the ray direction.
    IrradianceAtOrigin,
    /// Only intersect (outputs like `-oodLNpsmM`): no shading.
    CastOnly,
}

/// The result of one primary ray, with everything rtrace's `-o` letters need.
#[derive(Clone, Copy, Debug, Default)]
pub struct Traced {
    pub value: DVec3,
    /// Mirrored part of the value (`-or`).
    pub mirrored: DVec3,
    /// First intersection distance (FHUGE if none).
    pub dist_first: f64,
    /// Effective distance (`-ol`).
    pub dist_eff: f64,
    pub dist_mirrored: f64,
    pub dist_unmirrored: f64,
    pub point: DVec3,
    pub normal: DVec3,
    pub normal_pert: DVec3,
    pub uv: [f64; 2],
    /// Global object hit (u32::MAX = none).
    pub obj: u32,
    /// Its modifier (u32::MAX = void/none).
    pub modifier: u32,
    /// True if the computation failed (non-finite result); value is then zero.
    pub failed: bool,
}

impl Traced {
    /// The record of a ray whose computation failed (nothing hit, value zero).
    pub fn failure() -> Traced {
        Traced { failed: true, dist_first: ray::FHUGE, dist_eff: ray::FHUGE, dist_mirrored: ray::FHUGE, dist_unmirrored: ray::FHUGE,
            obj: u32::MAX, modifier: u32::MAX, ..Default::default() }
    }
}

/// A rendering backend: traces batches of primary rays. CPU and GPU implement it.
pub trait Backend: Sync {
    /// Trace `rays` into `out` (same length, same order).
    fn trace_batch(&self, rays: &[PrimaryRay], mode: TraceMode, out: &mut [Traced]);
    /// Human-readable device description.
    fn describe(&self) -> String;
    /// The smallest batch worth sending: a device that needs many rays in
    /// flight (a GPU) asks for big batches, so callers that could trace a
    /// few rays at a time (rpict's adaptive sampling) trace likely needs
    /// ahead instead of paying one round trip per few rays. 0: no preference.
    fn batch_hint(&self) -> usize { 0 }
}

/// The CPU renderer: the scene, its compiled modifiers and sources, settings,
/// function library and the shared irradiance cache.
pub struct Renderer {
    pub world: World,
    pub mods: modifiers::Modifiers,
    pub sources: source::Sources,
    pub params: RenderParams,
    pub cal: CalLibrary,
    pub ambcache: ambient::AmbCache,
    pub minarad: f64,
    pub maxarad: f64,
    /// Modifiers listed by `-ae/-ai` (global numbers).
    pub amb_set: Option<Vec<u32>>,
    pub has_antimatter: bool,
    /// Warnings gathered while setting up.
    pub warnings: Vec<String>,
    /// Count of failed computations.
    pub failures: AtomicU64,
    /// Worker threads.
    pub threads: usize,
    /// Follow every shadow ray through the scene, even when it reaches its
    /// source directly (rtrace `-o...T`, Radiance's SFOLLOW on all sources).
    pub follow_sources: bool,
}

/// Types whose arguments name a function file (Radiance calls `getfunc` for them, which
/// loads rayinit.cal first).
fn uses_functions(t: candela_scene::ObjType) -> bool {
    use candela_scene::ObjType::*;
    matches!(t, Texfunc | Brightfunc | Colorfunc | Brightdata | Colordata | Texdata | Colorpict
        | Mixfunc | Mixdata | Mixpict | Plasfunc | Metfunc | Transfunc | BRTDfunc | Plasdata
        | Metdata | Transdata | Prism1 | Prism2 | WGMDfunc)
}

/// Load the function library: rayinit.cal along RAYPATH, then `-f`/`-e` definitions.
pub fn load_cal(params: &RenderParams, raypath: &RayPath) -> Result<CalLibrary, SceneError> {
    let mut cal = CalLibrary::new();
    // rayinit.cal is only needed by scenes with function files; without it those
    // fail when their expressions are compiled (undefined A1, PI, ...).
    if let Some(p) = raypath.find("rayinit.cal") {
        cal.load_file(&p).map_err(|e| SceneError::Other(format!("rayinit.cal: {e}")))?;
    }
    for (is_file, text) in &params.cal_defs {
        if *is_file {
            let p = raypath.find(text).ok_or_else(|| SceneError::Other(format!("cannot find function file \"{text}\"")))?;
            cal.load_file(&p).map_err(|e| SceneError::Other(e.to_string()))?;
        } else {
            cal.define(text, "-e").map_err(|e| SceneError::Other(e.to_string()))?;
        }
    }
    Ok(cal)
}

impl Renderer {
    /// Set up a renderer for a flattened world.
    pub fn new(mut world: World, params: RenderParams, raypath: &RayPath) -> Result<Renderer, SceneError> {
        // Radiance loads rayinit.cal at the first function file a primitive names and stops
        // when it is missing; without it the functions would compile or evaluate wrongly
        // (undefined A1, PI, ...) or only warn (prism projections)
        if raypath.find("rayinit.cal").is_none() {
            if let Some(o) = world.objects.iter().find(|o| uses_functions(o.otype)) {
                return Err(SceneError::at(&o.loc, format!("{}: cannot find function file \"rayinit.cal\" (RAYPATH should include Radiance's lib folder)", o.describe())));
            }
        }
        let mut cal = load_cal(&params, raypath)?;
        let mut mods = modifiers::Modifiers::compile(&mut world, &mut cal, raypath)?;
        let mut warnings = std::mem::take(&mut world.warnings);
        let sources = source::Sources::build(&world, &mods, &cal, params.ab, params.dr, &mut warnings)?;
        m_mist::resolve_sources(&mut mods, &sources, &world.objects, &mut warnings);
        let cusize = world.cube.size;
        let (mut minarad, mut maxarad);
        if params.ar <= 0 {
            minarad = 0.0;
            maxarad = cusize * 0.2;
        } else {
            minarad = cusize / params.ar as f64;
            maxarad = 64.0 * minarad;
            if maxarad > cusize * 0.2 { maxarad = cusize * 0.2; }
        }
        if minarad <= ray::FTINY { minarad = 10.0 * ray::FTINY; }
        if maxarad <= minarad { maxarad = 64.0 * minarad; }
        let amb_set = if params.amb_list.is_empty() { None } else {
            let mut v = Vec::new();
            for name in &params.amb_list {
                match world.objects.iter().rposition(|o| &o.name == name && !o.otype.is_geometry()) {
                    Some(i) => v.push(i as u32),
                    None => warnings.push(format!("unknown ambient modifier \"{name}\"")),
                }
            }
            Some(v)
        };
        let has_antimatter = mods.mods.iter().flatten().any(|m| m.otype == candela_scene::ObjType::Antimatter);
        let threads = if params.nproc == 0 { rayon::current_num_threads() } else { params.nproc };
        Ok(Renderer { world, mods, sources, params, cal, ambcache: Default::default(), minarad, maxarad,
            amb_set, has_antimatter, warnings, failures: AtomicU64::new(0), threads, follow_sources: false })
    }

    /// Trace one primary ray with per-thread state `t`.
    pub fn trace_primary(&self, pr: &PrimaryRay, mode: TraceMode, t: &mut trace::Tls) -> Traced {
        let mut out = Traced { dist_first: ray::FHUGE, dist_eff: ray::FHUGE, obj: u32::MAX, modifier: u32::MAX, point: pr.org, ..Default::default() };
        if pr.dir == DVec3::ZERO { return out; }
        t.rng = rng::Rng::for_ray(self.params.seed, pr.index);
        let me = DVec3::from_array(self.params.me);
        let ma = DVec3::from_array(self.params.ma);
        let mut r;
        match mode {
            TraceMode::IrradianceAtOrigin => {
                r = ray::Ray::primary(pr.org + pr.dir * 1.1e-4, -pr.dir, me, ma, self.params.mg);
                r.rot = 1e-5;
                r.rxt = 1e-5;
                r.rop = r.org + r.dir * r.rot;
                r.ron = -r.dir;
                r.rod = 1.0;
                m_normal::lambertian(self, &mut r, t);
            }
            TraceMode::Value => {
                r = ray::Ray::primary(pr.org, pr.dir, me, ma, self.params.mg);
                r.rmax = pr.rmax;
                self.rayvalue(&mut r, t);
            }
            TraceMode::CastOnly => {
                r = ray::Ray::primary(pr.org, pr.dir, me, ma, self.params.mg);
                r.rmax = pr.rmax;
                r.ron = -r.dir;
                if !self.localhit(&mut r) {
                    self.sources.sourcehit(self, &mut r);
                }
            }
        }
        let v = r.rcol;
        if !(v.x.is_finite() && v.y.is_finite() && v.z.is_finite()) {
            out.failed = true;
            self.failures.fetch_add(1, Ordering::Relaxed);
        } else {
            out.value = v;
            out.mirrored = r.mcol;
        }
        out.dist_first = r.rot;
        out.dist_eff = r.distance();
        out.dist_mirrored = r.rmt;
        out.dist_unmirrored = r.rxt;
        out.point = r.rop;
        // materials may have flipped the surface toward the ray; -oN wants it as defined
        let flip = if r.rflips & 1 == 1 { -1.0 } else { 1.0 };
        out.normal = r.ron * flip;
        out.normal_pert = (if r.pert == DVec3::ZERO { r.ron } else { r.normal().0 }) * flip;
        out.uv = r.uv;
        out.obj = r.robj;
        out.modifier = r.rmod;
        out
    }
}

/// The multithreaded CPU backend.
pub struct CpuBackend<'a> {
    pub renderer: &'a Renderer,
    pool: rayon::ThreadPool,
}

impl<'a> CpuBackend<'a> {
    /// A backend using `renderer.threads` worker threads.
    pub fn new(renderer: &'a Renderer) -> Self {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(renderer.threads.max(1)).build().expect("thread pool");
        CpuBackend { renderer, pool }
    }
}

/// Rays a CPU worker takes at a time (see [`CpuBackend`]'s `trace_batch`).
const CPU_CHUNK: usize = 4;

impl<'a> Backend for CpuBackend<'a> {
    /// The workers take the batch's rays in order, a few at a time, so that
    /// all of them advance together along it (as one thread would) rather
    /// than each from its own part of it: the irradiance cache is filled in
    /// about the order Radiance fills it (measured on the cornell_box
    /// picture: with the batch cut in halves, the half traced from an empty
    /// cache came out 0.2% darker than the other, a visible seam, and the
    /// picture's distance to Radiance's grew from 0.0074 to 0.0090). Each
    /// worker keeps one [`trace::Tls`] for the whole batch.
    ///
    /// With the irradiance cache on, a batch that starts with a small cache
    /// is traced in stages of doubling size (1, 2, 4, ... rays, each stage in
    /// parallel): the first records go where one thread would put them. With
    /// coarse caches (`-ar 16`: two or three records cover a room) the first
    /// sensors' records decide the answer, and two threads starting two
    /// records at once gave tutorial_room's low preset a mean 24% below
    /// Radiance's one-process answer (bimodal over runs), where one thread
    /// matched it.
    fn trace_batch(&self, rays: &[PrimaryRay], mode: TraceMode, out: &mut [Traced]) {
        let n = rays.len().min(out.len());
        let rd = self.renderer;
        let cached = rd.params.ab > 0 && rd.params.aa > ray::FTINY && rd.params.ad > 0;
        let mut at = 0;
        if cached && rd.threads > 1 && rd.ambcache.len() < WARM_RECORDS {
            let mut size = 1;
            while at < n && size < WARM_STAGE_MAX {
                let end = (at + size).min(n);
                self.trace_ordered(&rays[at..end], mode, &mut out[at..end]);
                at = end;
                size *= 2;
            }
        }
        if at < n { self.trace_ordered(&rays[at..n], mode, &mut out[at..n]); }
    }
    fn describe(&self) -> String { format!("CPU, {} threads", self.renderer.threads) }
}

/// Records below which a batch starts with doubling stages ([`CpuBackend`]'s `trace_batch`).
const WARM_RECORDS: usize = 64;
/// Stage size from which the rest of the batch is traced in one go.
const WARM_STAGE_MAX: usize = 256;

impl<'a> CpuBackend<'a> {
    /// Trace `rays` with the workers taking them in order, [`CPU_CHUNK`] at a time.
    fn trace_ordered(&self, rays: &[PrimaryRay], mode: TraceMode, out: &mut [Traced]) {
        let rd = self.renderer;
        let ns = rd.sources.list.len();
        let n = rays.len().min(out.len());
        let workers = self.renderer.threads.max(1).min(n.div_ceil(CPU_CHUNK));
        if workers <= 1 {
            let mut t = trace::Tls::new(ns);
            for (o, r) in out.iter_mut().zip(rays) { *o = rd.trace_primary(r, mode, &mut t); }
            return;
        }
        let slots: Vec<parking_lot::Mutex<&mut [Traced]>> = out[..n].chunks_mut(CPU_CHUNK).map(parking_lot::Mutex::new).collect();
        let next = std::sync::atomic::AtomicUsize::new(0);
        self.pool.scope(|s| {
            for _ in 0..workers {
                s.spawn(|_| {
                    loop {
                        let mut t = trace::Tls::new(ns);
                        let c = next.fetch_add(1, Ordering::Relaxed);
                        let Some(slot) = slots.get(c) else { break };
                        let mut o = slot.lock();
                        for (k, o) in o.iter_mut().enumerate() { *o = rd.trace_primary(&rays[c * CPU_CHUNK + k], mode, &mut t); }
                    }
                });
            }
        });
    }
}
