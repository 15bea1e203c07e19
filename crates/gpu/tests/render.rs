//! GPU path tracer vs the CPU renderer on corpus cases (lavapipe-sized runs).
//!
//! One fixture per scene and process (`fixture`, a `OnceLock`): the scene is
//! loaded and the render kernel compiled once (about a minute on lavapipe) and
//! shared by the hit-distance, direct-only and Monte Carlo checks of that scene.
//! The default set (CI) is cornell_box; tutorial_room, room_jugs, manhattan, rt_inst,
//! rt_mesh, rt_trans, office_classic, rt_mirror and house_pool (kernel compiles of minutes, 712 s for manhattan) run only with
//! `CANDELA_FULL_GPU=1` and otherwise print "not run in CI".
//!
//! * hit distances: GPU `cast` kernel vs `World::intersect` (see common::hit_check);
//! * direct only (-ab 0), same seed, same random streams: values agree to 1e-4 relative
//!   on at least 95% of the rays;
//! * Monte Carlo (-ab 3 -ad 64 -as 0 -aa 0 -lw 1e-4): see [`monte_carlo`] for the criterion.

mod common;
use candela_gpu::{AdapterPolicy, GpuBackend};
use candela_render::{CpuBackend, RenderParams, Renderer, TraceMode, Traced};
use common::*;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};
use glam::DVec3;

fn params(ab: i32, ad: i32, seed: u64) -> RenderParams {
    let mut p = RenderParams::rtrace();
    p.ab = ab; p.ad = ad; p.as_ = 0; p.aa = 0.0; p.lw = 1e-4; p.seed = seed; p.nproc = 2;
    p
}

/// One scene on the GPU and the CPU, with direct-only and Monte Carlo settings.
struct Fixture {
    direct: Renderer,
    mc: Renderer,
    gpu_direct: GpuBackend,
    gpu_mc: GpuBackend,
}

type Cell = Arc<OnceLock<Option<Fixture>>>;

/// The fixture of `case`, built on first use (other tests of the same case
/// wait for it; different cases build in parallel). None: no GPU or no case.
fn fixture(case: &'static str) -> Option<&'static Fixture> {
    static ALL: OnceLock<Mutex<HashMap<&'static str, &'static Cell>>> = OnceLock::new();
    let cell: &'static Cell = {
        let mut m = ALL.get_or_init(Default::default).lock().unwrap_or_else(|e| e.into_inner());
        m.entry(case).or_insert_with(|| Box::leak(Box::new(Cell::default())))
    };
    cell.get_or_init(|| {
        if !gpu_ok() { return None; }
        // -dt 0 for the ray-by-ray direct comparison: both then shadow-test every source
        // sample (with -dt > 0 both skip weak ones, weighted by statistics that the CPU
        // updates ray by ray and the GPU per dispatch: equal in the mean, `dt_skipping`)
        let mut pd = params(0, 64, 7);
        pd.dt = 0.0;
        let direct = load(case, pd)?;
        let mc = load(case, params(3, 64, 11))?;
        let t0 = std::time::Instant::now();
        let gpu_direct = GpuBackend::new(&direct, AdapterPolicy::AllowSoftware).unwrap_or_else(|e| panic!("{case}: GPU backend refused: {e}"));
        eprintln!("{case}: render kernel ready in {:.1}s", t0.elapsed().as_secs_f64());
        let gpu_mc = gpu_direct.with_params(&mc);
        Some(Fixture { direct, mc, gpu_direct, gpu_mc })
    }).as_ref()
}

fn hits(case: &'static str, expensive: bool) {
    if !gate(&format!("hits {case}"), expensive) { return; }
    let Some(f) = fixture(case) else { return };
    hit_check(case, &f.direct.world, &|r| f.gpu_direct.intersect(r), &f.gpu_direct.device(), 20000);
}

fn direct_only(case: &'static str, expensive: bool) {
    if !gate(&format!("direct {case}"), expensive) { return; }
    let Some(f) = fixture(case) else { return };
    let cpu = CpuBackend::new(&f.direct);
    for (file, mode) in [("sensors_irr.pts", TraceMode::IrradianceAtOrigin), ("rays_view.txt", TraceMode::Value)] {
        let rays = primaries(&read_rays(case, file));
        let t0 = std::time::Instant::now();
        let g = run(&f.gpu_direct, &rays, mode);
        let tg = t0.elapsed().as_secs_f64();
        let t0 = std::time::Instant::now();
        let c = run(&cpu, &rays, mode);
        let tc = t0.elapsed().as_secs_f64();
        let (mut ok, mut worst) = (0, (0.0f64, 0usize));
        let scale = c.iter().map(|t| lum(t.value)).fold(0.0f64, f64::max).max(1e-30);
        for (i, (a, b)) in g.iter().zip(c.iter()).enumerate() {
            let d = (lum(a.value) - lum(b.value)).abs();
            let rel = d / lum(b.value).abs().max(1e-6 * scale);
            if rel <= 1e-4 && !a.failed { ok += 1; }
            if rel > worst.0 { worst = (rel, i); }
        }
        let frac = ok as f64 / rays.len() as f64;
        eprintln!("{case} {file}: {ok}/{} within 1e-4, worst {:.2e} at {} (gpu {:.4} cpu {:.4}); GPU {tg:.2}s CPU {tc:.2}s",
            rays.len(), worst.0, worst.1, lum(g[worst.1].value), lum(c[worst.1].value));
        assert!(frac >= 0.95, "{case} {file}: only {:.1}% agree to 1e-4", 100.0 * frac);
    }
}

/// Monte Carlo agreement, `-ab 3 -ad 64 -as 0 -aa 0 -lw 1e-4` on the irradiance sensors.
///
/// Each of the N sensors is traced R = 8 times by each backend, every repeat
/// with its own random stream (distinct ray indices; the GPU and CPU streams
/// are disjoint, so the two samples are independent). Per sensor i, with
/// means m and sample variances s² over the repeats, the Welch statistic
/// `z_i = (m_gpu - m_cpu) / sqrt((s²_gpu + s²_cpu) / R)` is ~ Student t (about
/// 14 degrees of freedom) if both estimate the same expectation. Criterion
/// (radcheck-like: a bias test and a scatter test):
/// * no GPU ray failed;
/// * bias: `|mean z| * sqrt(N) < 4` (the mean of N independent z's has sd ~1/sqrt(N))
///   and the overall means differ by less than 2%;
/// * scatter: at most 5% + 1 of the sensors have `|z_i| > 4` (expected ~0.1%);
/// * noise: the GPU's variance over the repeats, summed over the sensors, is
///   within 0.6-1.6x the CPU's (the same estimator: with ~N·(R-1) degrees of
///   freedom the ratio is known to ~10%). The z tests alone cannot see a noisier
///   estimator of the right mean: hemisphere frames drawn per thread of a split
///   ray lost the hemisphere's stratification and raised the variance 2x at
///   split 7 (12x at split 16)
///   while every z test passed.
///
/// `split`: threads per primary ray on the GPU (None: the backend's choice,
/// 1 on lavapipe); Some(k > 1) checks that sharing the first hemispheres out
/// among k threads keeps the expectation.
fn monte_carlo(case: &'static str, expensive: bool, split: Option<u32>) {
    if !gate(&format!("mc {case}"), expensive) { return; }
    let Some(f) = fixture(case) else { return };
    let mut shared = f.gpu_mc.with_params(&f.mc);
    let gpu = if split.is_some() { shared.set_split(split); &shared } else { &f.gpu_mc };
    let cpu = CpuBackend::new(&f.mc);
    let sens = read_rays(case, "sensors_irr.pts");
    let t0 = std::time::Instant::now();
    let s = mc_compare(gpu, &cpu, &sens, 8);
    eprintln!("{case} mc (split {}): GPU in {} dispatches, both backends {:.2}s",
        gpu.split_for(8 * sens.len()), gpu.last_passes(), t0.elapsed().as_secs_f64());
    s.check(&format!("{case} mc"), &gpu.fail_summary());
    let vr = s.var_ratio;
    assert!((0.6..=1.6).contains(&vr), "{case}: GPU variance {vr:.2}x the CPU's over the repeats");
}

/// -dt's adaptive shadow testing in the kernel (`direct`), -ab 0, fixed seed, on the
/// irradiance sensors, traced twice by one backend (the first batch teaches the run's
/// statistics: a source's samples are all tested until it has `MATURE` tests): on the
/// second, at `-dt .5 -dc .25` the GPU shadow-tests fewer source samples than at a -dt
/// that skips none (`GpuBackend::source_stats` counts every test), and its answer stays
/// what Radiance's skipping gives: within 3% overall of the answer with every sample
/// tested, and of the CPU's at the same -dt; the first batch equals the CPU's with every
/// sample tested.
/// The CPU weighs its untested samples by statistics that change from ray to ray, the
/// GPU by a snapshot per dispatch, so the two agree in the mean, not ray by ray.
fn dt_skipping(case: &'static str, expensive: bool) {
    if !gate(&format!("dt {case}"), expensive) { return; }
    let Some(f) = fixture(case) else { return };
    let rays = primaries(&read_rays(case, "sensors_irr.pts"));
    let mut res = Vec::new();
    for dt in [1e-9, 0.5] {
        let mut p = params(0, 64, 7);
        p.dt = dt;
        p.dc = 0.25;
        let rd = load(case, p).expect("scene");
        let g = f.gpu_direct.with_params(&rd);
        let first = run(&g, &rays, TraceMode::IrradianceAtOrigin);
        let before: u64 = g.source_stats().expect("stats").iter().map(|s| s.1 as u64).sum();
        let gv = run(&g, &rays, TraceMode::IrradianceAtOrigin);
        let tests = g.source_stats().expect("stats").iter().map(|s| s.1 as u64).sum::<u64>() - before;
        assert!(gv.iter().all(|t| !t.failed), "{case} -dt {dt}: {}", g.fail_summary());
        let cv = run(&CpuBackend::new(&rd), &rays, TraceMode::IrradianceAtOrigin);
        let mean = |v: &[Traced]| v.iter().map(|t| lum(t.value)).sum::<f64>() / v.len() as f64;
        eprintln!("{case} -dt {dt}: GPU {:.4} ({tests} shadow tests; first batch {:.4}), CPU {:.4}", mean(&gv), mean(&first), mean(&cv));
        res.push((mean(&gv), mean(&cv), tests, mean(&first)));
    }
    let (all, skip) = (res[0], res[1]);
    assert!(all.2 > 0, "{case}: no shadow test counted");
    assert!((skip.2 as f64) < 0.9 * all.2 as f64, "{case}: -dt .5 tested {} samples, -dt 1e-9 {}", skip.2, all.2);
    assert!((skip.0 / all.0 - 1.0).abs() < 0.03, "{case}: GPU -dt .5 {:.4} against every sample tested {:.4}", skip.0, all.0);
    assert!((skip.0 / skip.1 - 1.0).abs() < 0.03, "{case}: GPU -dt .5 {:.4} against the CPU's {:.4}", skip.0, skip.1);
    assert!((all.0 / all.1 - 1.0).abs() < 1e-3, "{case}: GPU {:.4} and CPU {:.4} with every sample tested", all.0, all.1);
    assert!((skip.3 / all.1 - 1.0).abs() < 1e-3, "{case}: GPU's first batch at -dt .5 {:.4} (fresh statistics: all tested) against {:.4}", skip.3, all.1);
}

// default set (CI): one scene, one kernel compile
#[test]
fn hits_cornell_box() { hits("cornell_box", false); }
#[test]
fn direct_cornell_box() { direct_only("cornell_box", false); }
#[test]
fn mc_cornell_box() { monte_carlo("cornell_box", false, None); }
#[test]
fn mc_split_cornell_box() { monte_carlo("cornell_box", false, Some(7)); }
#[test]
fn dt_skipping_cornell_box() { dt_skipping("cornell_box", false); }

/// `-i` (irradiance at the first surface: rayshade's hack of a white Lambertian, light
/// sources kept, transparent materials passed through) on cornell_box's view rays and
/// rays onto its two transparent spheres, `-ab 1`, GPU vs CPU (the Welch test of
/// mc_compare on radiance rays); the values must differ from ordinary shading.
#[test]
fn irradiance_switch_cornell_box() {
    let Some(f) = fixture("cornell_box") else { return };
    let mut p = params(1, 64, 13);
    p.irradiance = true;
    let Some(rd) = load("cornell_box", p) else { return };
    let gpu = f.gpu_direct.with_params(&rd);
    let cpu = CpuBackend::new(&rd);
    let mut rays = read_rays("cornell_box", "rays_view.txt");
    let eye = DVec3::new(0.49, 0.0, 0.0);
    rays.push((eye, DVec3::new(-0.2, 0.1, -0.3) - eye));   // the dielectric sphere
    rays.push((eye, DVec3::new(0.0, -0.2, -0.3) - eye));
    let s = mc_compare_mode(&gpu, &cpu, &rays, 8, TraceMode::Value);
    s.check("cornell_box -i", &gpu.fail_summary());
    // ordinary shading of the same rays (one pass each) is a different picture
    let plain = CpuBackend::new(&f.mc);
    let pr = prim(&rays);
    let (a, b) = (run(&cpu, &pr, TraceMode::Value), run(&plain, &pr, TraceMode::Value));
    let differ = a.iter().zip(&b).filter(|(x, y)| (lum(x.value) - lum(y.value)).abs() > 0.2 * lum(y.value).abs()).count();
    eprintln!("cornell_box -i: {differ} of {} rays differ by >20% from ordinary shading", rays.len());
    assert!(differ * 2 > rays.len(), "-i changed only {differ} of {} rays", rays.len());
}

// CANDELA_FULL_GPU=1
#[test]
fn direct_tutorial_room() { direct_only("tutorial_room", true); }
#[test]
fn direct_room_jugs() { direct_only("room_jugs", true); }
#[test]
fn direct_manhattan() { direct_only("manhattan", true); }
#[test]
fn mc_tutorial_room() { monte_carlo("tutorial_room", true, None); }
#[test]
fn mc_room_jugs() { monte_carlo("room_jugs", true, None); }
#[test]
fn mc_manhattan() { monte_carlo("manhattan", true, None); }
// spotlights, ashik2, brightdata, mixfunc and texfunc (porsche of tmesh.cal) in instances
#[test]
fn direct_rt_inst() { direct_only("rt_inst", true); }
#[test]
fn mc_rt_inst() { monte_carlo("rt_inst", true, None); }
// brightdata light on mesh instances
#[test]
fn direct_rt_mesh() { direct_only("rt_mesh", true); }
#[test]
fn mc_rt_mesh() { monte_carlo("rt_mesh", true, None); }
// plasfunc/metfunc (aniso.cal), mixtext labels with void parts (helvet.fnt), plastic2/metal2,
// spotlights, a brightdata fixture, gensky sky, trans window
#[test]
fn direct_rt_trans() { direct_only("rt_trans", true); }
#[test]
fn mc_rt_trans() { monte_carlo("rt_trans", true, None); }
// the modifier chain (texfunc Phong + brightfunc zgrain, ...), brighttext, colorpict,
// weave.cal's recursive f_weave (patterns.wgsl)
#[test]
fn direct_office_classic() { direct_only("office_classic", true); }
#[test]
fn mc_office_classic() { monte_carlo("office_classic", true, None); }
// antimatter portal, mirror with virtual sources (-dr 2), glass, dielectric and interface
#[test]
fn direct_rt_mirror() { direct_only("rt_mirror", true); }
#[test]
fn mc_rt_mirror() { monte_carlo("rt_mirror", true, None); }
// dielectric water lit by underwater brightdata luminaires and the sky (shadow rays from
// surfaces under water carry the water's extinction), an aquarium of dielectric glass
// cut by antimatter fish that shade with the glass, texfunc/brightfunc chains
#[test]
fn direct_house_pool() { direct_only("house_pool", true); }
// (ignored in the sixth session: 1 of 320 rays failed with FAIL_SHADOW; none since the
// edge-tolerance and quadratic fixes, 0 of 320 on lavapipe in the seventh)
#[test]
fn mc_house_pool() { monte_carlo("house_pool", true, None); }
