//! Shared helpers for the GPU tests: corpus cases, rays, statistics.
#![allow(dead_code)]

use candela_render::{Backend, PrimaryRay, Renderer, RenderParams, TraceMode, Traced};
use candela_scene::RayPath;
use glam::DVec3;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// Scene loading changes the working directory: one at a time.
pub static CWD: Mutex<()> = Mutex::new(());

/// The corpus directory (`CANDELA_CORPUS`, default /work/shared/corpus).
pub fn corpus() -> PathBuf {
    PathBuf::from(std::env::var("CANDELA_CORPUS").unwrap_or_else(|_| "/work/shared/corpus".into()))
}

/// `[scene] files` of a case.toml.
pub fn scene_files(case: &str) -> Option<Vec<String>> {
    let text = std::fs::read_to_string(corpus().join(case).join("case.toml")).ok()?;
    let sec = text.split("[scene]").nth(1)?;
    let line = sec.lines().find(|l| l.trim_start().starts_with("files"))?;
    let inner = line.split('[').nth(1)?.split(']').next()?;
    Some(inner.split(',').map(|s| s.trim().trim_matches('"').to_string()).filter(|s| !s.is_empty()).collect())
}

/// Make Radiance's helper programs (xform, gensky) findable if pyradiance is installed.
fn setup_path() {
    if let Ok(env) = std::fs::read_to_string("/work/radenv.sh") {
        for part in env.split_whitespace() {
            if let Some(p) = part.strip_prefix("PATH=") {
                let first = p.split(':').next().unwrap_or("");
                let cur = std::env::var("PATH").unwrap_or_default();
                if !cur.contains(first) { unsafe { std::env::set_var("PATH", format!("{first}:{cur}")); } }
            }
        }
    }
}

/// Load a case into a renderer with `params` (None if the case is unavailable).
pub fn load(case: &str, params: RenderParams) -> Option<Renderer> {
    let _g = CWD.lock().unwrap_or_else(|e| e.into_inner());
    let files = scene_files(case)?;
    let dir = corpus().join(case);
    if !dir.is_dir() { return None; }
    setup_path();
    let old = std::env::current_dir().ok()?;
    std::env::set_current_dir(&dir).ok()?;
    let raypath = RayPath::parse(&format!(".:{}", corpus().join("radlib").display()));
    let res = (|| {
        let s = candela_scene::load_scene(&files).map_err(|e| e.to_string())?;
        let w = candela_geom::World::build(s, &raypath).map_err(|e| e.to_string())?;
        Renderer::new(w, params, &raypath).map_err(|e| e.to_string())
    })();
    let _ = std::env::set_current_dir(old);
    match res {
        Ok(r) => Some(r),
        Err(e) => { eprintln!("{case}: cannot load: {e}"); None }
    }
}

/// Rays of a 6-column file (`x y z dx dy dz`).
pub fn read_rays(case: &str, file: &str) -> Vec<(DVec3, DVec3)> {
    let text = std::fs::read_to_string(corpus().join(case).join(file)).unwrap_or_default();
    text.lines().filter_map(|l| {
        let v: Vec<f64> = l.split_whitespace().filter_map(|x| x.parse().ok()).collect();
        if v.len() < 6 { return None; }
        let d = DVec3::new(v[3], v[4], v[5]);
        if d.length() == 0.0 { return None; }
        Some((DVec3::new(v[0], v[1], v[2]), d.normalize()))
    }).collect()
}

/// Primary rays numbered from 0.
pub fn primaries(rays: &[(DVec3, DVec3)]) -> Vec<PrimaryRay> {
    rays.iter().enumerate().map(|(i, &(o, d))| PrimaryRay { org: o, dir: d, rmax: 0.0, index: i as u64 }).collect()
}

/// Random unit vector.
pub fn rand_dir(r: &mut candela_render::rng::Rng) -> DVec3 {
    loop {
        let v = DVec3::new(2.0 * r.f64() - 1.0, 2.0 * r.f64() - 1.0, 2.0 * r.f64() - 1.0);
        let l = v.length();
        if l > 0.05 && l <= 1.0 { return v / l; }
    }
}

/// Is there a GPU (lavapipe allowed)? Checked once per process; if not, the
/// tests print why and pass (CI machines without Vulkan).
pub fn gpu_ok() -> bool {
    static OK: std::sync::OnceLock<Result<String, String>> = std::sync::OnceLock::new();
    match OK.get_or_init(|| candela_gpu::GpuContext::open(candela_gpu::AdapterPolicy::AllowSoftware).map(|c| c.describe()).map_err(|e| e.to_string())) {
        Ok(d) => { eprintln!("GPU: {d}"); true }
        Err(e) => { eprintln!("skipped (no GPU): {e}"); println!("skipped (no GPU): {e}"); false }
    }
}

/// `CANDELA_FULL_GPU=1` (set by `.ci/run`): also run the expensive GPU cases, every
/// corpus scene (the whole crate takes ~15 min on lavapipe with Mesa's shader cache
/// empty). Without it they print why they did not run.
pub fn full() -> bool { std::env::var("CANDELA_FULL_GPU").is_ok_and(|v| v == "1") }

/// True if `test` may run; otherwise prints the "not run in CI" line.
pub fn gate(test: &str, expensive: bool) -> bool {
    if !expensive || full() { return true; }
    eprintln!("{test}: not run: set CANDELA_FULL_GPU=1 (expensive lavapipe kernel compile; CI sets it)");
    println!("{test}: not run: set CANDELA_FULL_GPU=1");
    false
}

/// Nearest hits from the GPU, for [`hit_check`].
pub type HitFn<'a> = &'a dyn Fn(&[PrimaryRay]) -> Result<Vec<Option<candela_gpu::backend::GpuHit>>, candela_gpu::GpuError>;

/// GPU nearest hits vs `World::intersect` on the view rays, the sensors and
/// `nrand` random directions from their origins: distances within 1e-4
/// relative on at least 99.9% of the rays.
pub fn hit_check(case: &str, world: &candela_geom::World, gpu: HitFn, describe: &str, nrand: usize) {
    let mut rays = read_rays(case, "rays_view.txt");
    let sensors = read_rays(case, "sensors_irr.pts");
    rays.extend(sensors.iter().copied());
    let mut rng = candela_render::rng::Rng::for_ray(99, 1);
    let origins: Vec<_> = rays.iter().map(|r| r.0).collect();
    for k in 0..nrand {
        let o = origins[k % origins.len()];
        rays.push((o, rand_dir(&mut rng)));
    }
    let prim = primaries(&rays);
    let t0 = std::time::Instant::now();
    let hits = gpu(&prim).expect("gpu intersect");
    let dt = t0.elapsed();
    let (mut agree, mut failed) = (0usize, 0usize);
    let mut worst = Vec::new();
    for (r, g) in rays.iter().zip(hits.iter()) {
        let c = world.intersect(r.0, r.1, 1e10);
        let ok = match (c, g) {
            (None, None) => true,
            (Some(c), Some(g)) => { if g.failed { failed += 1; } (g.t - c.t).abs() <= 1e-4 * c.t.max(1e-3) }
            _ => false,
        };
        if ok { agree += 1; } else if worst.len() < 5 { worst.push((r, c.map(|h| (h.t, h.obj)), g.map(|h| (h.t, h.obj)))); }
    }
    let frac = agree as f64 / rays.len() as f64;
    eprintln!("{case}: {} rays, {:.4}% agree, {failed} failed, GPU {:.3}s ({describe}), mismatches: {:?}", rays.len(), 100.0 * frac, dt.as_secs_f64(), worst);
    assert!(frac >= 0.999, "{case}: only {:.4}% of hit distances agree", 100.0 * frac);
}

/// Trace `rays` with backend `b`.
pub fn run(b: &dyn Backend, rays: &[PrimaryRay], mode: TraceMode) -> Vec<Traced> {
    let mut out = vec![Traced::default(); rays.len()];
    b.trace_batch(rays, mode, &mut out);
    out
}

/// Primary rays from (origin, direction) pairs, numbered in order.
pub fn prim(rays: &[(DVec3, DVec3)]) -> Vec<PrimaryRay> {
    rays.iter().enumerate().map(|(i, &(o, d))| PrimaryRay { org: o, dir: d.normalize(), rmax: 0.0, index: i as u64 }).collect()
}

/// Photopic luminance (lux or cd/m2) of a Radiance RGB value.
pub fn lum(v: DVec3) -> f64 { 179.0 * (0.265 * v.x + 0.670 * v.y + 0.065 * v.z) }

/// GPU vs CPU Monte Carlo on irradiance sensors (see [`mc_compare`]).
pub struct McStats {
    pub n: usize,
    pub reps: usize,
    pub mean_gpu: f64,
    pub mean_cpu: f64,
    /// Mean z over the sensors and the largest |z| (value, sensor).
    pub zbar: f64,
    pub zmax: (f64, usize),
    /// Sensors with |z| > 4.
    pub bad: usize,
    /// GPU rays marked failed.
    pub failed: usize,
    /// Sum over the sensors of the GPU's variance over the repeats, over the CPU's.
    pub var_ratio: f64,
    /// Standard error of `mean_gpu - mean_cpu` (from the per-sensor variances).
    pub mean_se: f64,
}

/// Each sensor traced `reps` times by each backend, every repeat with its own random
/// stream (distinct ray indices; the GPU and CPU streams disjoint, so the two samples are
/// independent); per sensor i, with means m and sample variances s² over the repeats,
/// the Welch statistic `z_i = (m_gpu - m_cpu) / sqrt((s²_gpu + s²_cpu) / R)`.
pub fn mc_compare(gpu: &dyn Backend, cpu: &dyn Backend, sens: &[(DVec3, DVec3)], reps: usize) -> McStats {
    mc_compare_mode(gpu, cpu, sens, reps, TraceMode::IrradianceAtOrigin)
}

/// [`mc_compare`] with rays traced in `mode` (`TraceMode::Value`: radiance rays).
pub fn mc_compare_mode(gpu: &dyn Backend, cpu: &dyn Backend, sens: &[(DVec3, DVec3)], reps: usize, mode: TraceMode) -> McStats {
    let mut rays = Vec::new();
    for k in 0..reps { for (i, &(o, d)) in sens.iter().enumerate() { rays.push(PrimaryRay { org: o, dir: d.normalize(), rmax: 0.0, index: (k * 100_000 + i) as u64 }); } }
    let g = run(gpu, &rays, mode);
    let rays_c: Vec<PrimaryRay> = rays.iter().map(|r| PrimaryRay { index: r.index + 50_000, ..*r }).collect();
    let c = run(cpu, &rays_c, mode);
    let n = sens.len();
    let (mut zsum, mut bad, mut mg, mut mc, mut vg, mut vc) = (0.0, 0, 0.0, 0.0, 0.0, 0.0);
    let mut zmax = (0.0f64, 0usize);
    let m = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let var = |v: &[f64]| { let mm = m(v); v.iter().map(|x| (x - mm).powi(2)).sum::<f64>() / (v.len() - 1) as f64 };
    for i in 0..n {
        let a: Vec<f64> = (0..reps).map(|k| lum(g[k * n + i].value)).collect();
        let b: Vec<f64> = (0..reps).map(|k| lum(c[k * n + i].value)).collect();
        let se = ((var(&a) + var(&b)) / reps as f64).sqrt().max(1e-9 * m(&b).abs()).max(1e-12);
        let z = (m(&a) - m(&b)) / se;
        vg += var(&a);
        vc += var(&b);
        zsum += z;
        if z.abs() > 4.0 { bad += 1; }
        if z.abs() > zmax.0.abs() { zmax = (z, i); }
        mg += m(&a); mc += m(&b);
    }
    McStats { n, reps, mean_gpu: mg / n as f64, mean_cpu: mc / n as f64, zbar: zsum / n as f64, zmax, bad,
        failed: g.iter().filter(|t| t.failed).count(), var_ratio: vg / vc.max(1e-300),
        mean_se: ((vg + vc) / reps as f64).sqrt() / n as f64 }
}

impl McStats {
    /// Print the figures and assert: no GPU ray failed; bias: `|mean z| * sqrt(N) < 4`
    /// and the overall means within 2% or, in a scene noisier than that at this sample
    /// count (room_jugs), within 4 standard errors of their difference; scatter: at most
    /// 5% + 1 of the sensors with |z| > 4.
    /// `fails`: the GPU backend's failure summary, for the messages.
    pub fn check(&self, what: &str, fails: &str) {
        let n = self.n;
        let rel = (self.mean_gpu - self.mean_cpu) / self.mean_cpu;
        let zbar = self.zbar;
        eprintln!("{what}: {n} sensors x {}: mean lux GPU {:.3} CPU {:.3} ({:+.2}%), mean z {zbar:.3} (x sqrt(N) = {:.2}), \
            max |z| {:.2} at sensor {}, |z|>4: {}, variance GPU/CPU {:.2}, failed {} ({fails}); mean difference {:.2} standard errors",
            self.reps, self.mean_gpu, self.mean_cpu, 100.0 * rel, zbar * (n as f64).sqrt(), self.zmax.0, self.zmax.1, self.bad, self.var_ratio, self.failed,
            (self.mean_gpu - self.mean_cpu) / self.mean_se.max(1e-300));
        assert_eq!(self.failed, 0, "{what}: {} GPU rays failed ({fails})", self.failed);
        let dm = self.mean_gpu - self.mean_cpu;
        assert!(rel.abs() < 0.02 || dm.abs() < 4.0 * self.mean_se,
            "{what}: mean differs by {:.2}% ({:.1} standard errors)", 100.0 * rel, dm / self.mean_se.max(1e-300));
        assert!(zbar.abs() * (n as f64).sqrt() < 4.0, "{what}: bias: mean z {zbar:.3} over {n} sensors");
        assert!(self.bad as f64 <= 0.05 * n as f64 + 1.0, "{what}: {} sensors off by more than 4 sigma", self.bad);
    }
}

/// A fresh temporary folder for the written scene of test `name` (`tag` tells its
/// variants apart), with the auxiliary files (`.cal`, data, text) it reads.
pub fn scene_dir(name: &str, tag: &str, files: &[(&str, &str)]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("candela-{name}-{}-{tag}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (f, text) in files { std::fs::write(dir.join(f), text).unwrap(); }
    dir
}

/// The settings of the written-scene tests: `-ab ab -ad 64 -as 0 -aa 0 -lw 1e-4`, `seed`,
/// 2 threads, and `-dt 0`: the CPU then shadow-tests every source sample, as the GPU does
/// (with -dt > 0 it skips weak ones at points that see more than 2 samples, docs/gpu.md).
pub fn scene_params(ab: i32, seed: u64) -> RenderParams {
    let mut p = RenderParams::rtrace();
    p.ab = ab; p.ad = 64; p.as_ = 0; p.aa = 0.0; p.lw = 1e-4; p.seed = seed; p.nproc = 2;
    p.dt = 0.0;
    p
}

/// `scene` written to `dir`/scene.rad and loaded with `p` (RAYPATH: `dir`, then the
/// corpus's radlib).
pub fn scene_renderer(dir: &Path, scene: &str, p: RenderParams) -> Renderer {
    let file = dir.join("scene.rad");
    std::fs::write(&file, scene).unwrap();
    let raypath = RayPath::parse(&format!("{}:{}", dir.display(), corpus().join("radlib").display()));
    let s = candela_scene::load_scene(&[file.display().to_string()]).expect("scene");
    let w = candela_geom::World::build(s, &raypath).expect("world");
    Renderer::new(w, p, &raypath).expect("renderer")
}

/// GPU vs CPU ray by ray: no GPU ray failed and every value within 1e-4 relative (of the
/// larger channel, with a floor of 1e-6 of the largest value); returns the worst.
pub fn compare_rays(what: &str, g: &[Traced], c: &[Traced]) -> f64 {
    assert_eq!(g.len(), c.len());
    let scale = c.iter().map(|t| t.value.abs().max_element()).fold(0.0, f64::max).max(1e-30);
    let mut worst = (0f64, 0usize);
    let mut bad = Vec::new();
    for (i, (g, c)) in g.iter().zip(c).enumerate() {
        assert!(!g.failed, "{what} ray {i}: GPU ray failed");
        let d = (g.value - c.value).abs().max_element();
        let r = d / c.value.abs().max_element().max(1e-6 * scale);
        if r > worst.0 { worst = (r, i); }
        if r > 1e-4 { bad.push(format!("ray {i}: GPU {:?} vs CPU {:?} (rel {r:.2e})", g.value, c.value)); }
    }
    eprintln!("{what}: {} rays, worst relative difference {:.2e} (ray {}), {} above 1e-4", g.len(), worst.0, worst.1, bad.len());
    assert!(bad.is_empty(), "{what}: {} of {} rays differ:\n{}", bad.len(), g.len(), bad.join("\n"));
    worst.0
}
