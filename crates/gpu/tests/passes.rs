//! The irradiance cache built in passes (candela_render::amb_passes): the GPU
//! stages and their CPU twin against the CPU's serial (Radiance) cache and the
//! pure Monte Carlo answer, on corpus cornell_box (lavapipe in CI).
mod common;

use candela_gpu::{AdapterPolicy, GpuBackend};
use candela_render::amb_passes::{CpuPassTracer, PassBackend};
use candela_render::{Backend, CpuBackend, PrimaryRay, RenderParams, TraceMode, Traced};
use common::*;

fn lum(v: glam::DVec3) -> f64 { 179.0 * (0.265 * v.x + 0.670 * v.y + 0.065 * v.z) }

fn params(aa: f64, ar: i32, ab: i32, ad: i32) -> RenderParams {
    let mut p = RenderParams::rtrace();
    p.ab = ab; p.ad = ad; p.as_ = ad / 4; p.aa = aa; p.ar = ar; p.lw = 1e-3; p.seed = 5; p.nproc = 2;
    p
}

fn run(b: &dyn Backend, rays: &[PrimaryRay]) -> Vec<f64> {
    let mut out = vec![Traced::default(); rays.len()];
    b.trace_batch(rays, TraceMode::IrradianceAtOrigin, &mut out);
    assert!(out.iter().all(|t| !t.failed), "{}: failed rays", b.describe());
    out.iter().map(|t| lum(t.value)).collect()
}

fn mean(v: &[f64]) -> f64 { v.iter().sum::<f64>() / v.len() as f64 }

/// Radiance's default cache settings (scaled down for lavapipe): the GPU's
/// passes and the CPU twin agree with the serial cache on the mean (3%), and
/// with thin coverage (`-ar 8 -aa 0.05 -ab 4`) no sensor is black or more than
/// 10x off the `-aa 0` Monte Carlo reference.
#[test]
fn passes_cornell_box() {
    if !gpu_ok() { eprintln!("skipped: no GPU adapter"); return; }
    let sens = read_rays("cornell_box", "sensors_irr.pts");
    let rays: Vec<PrimaryRay> = sens.iter().enumerate().map(|(i, &(o, d))| PrimaryRay { org: o, dir: d, rmax: 0.0, index: i as u64 }).collect();
    for (name, aa, ar, ab) in [("default", 0.15, 32, 2), ("thin", 0.05, 8, 4)] {
        let Some(rd) = load("cornell_box", params(aa, ar, ab, 64)) else { return };
        let Some(mc) = load("cornell_box", params(0.0, ar, ab, 64)) else { return };
        let serial = run(&CpuBackend::new(&rd), &rays);
        let rd2 = load("cornell_box", params(aa, ar, ab, 64)).expect("scene");
        let twin = PassBackend::new(&rd2, CpuPassTracer::new(&rd2));
        let cpu_passes = run(&twin, &rays);
        let rd3 = load("cornell_box", params(aa, ar, ab, 64)).expect("scene");
        let g = GpuBackend::new(&rd3, AdapterPolicy::AllowSoftware).unwrap_or_else(|e| panic!("GPU backend refused: {e}"));
        let gp = PassBackend::new(&rd3, g);
        let gpu_passes = run(&gp, &rays);
        // the same with the lookups (and their leak tests) on the device, as on hardware
        let rd4 = load("cornell_box", params(aa, ar, ab, 64)).expect("scene");
        let mut g4 = GpuBackend::new(&rd4, AdapterPolicy::AllowSoftware).unwrap_or_else(|e| panic!("GPU backend refused: {e}"));
        g4.gpu_lookup = true;
        let gpl = PassBackend::new(&rd4, g4);
        let gpu_lookups = run(&gpl, &rays);
        let refmc = run(&CpuBackend::new(&mc), &rays);
        let recs = |b: &std::sync::atomic::AtomicU64| b.load(std::sync::atomic::Ordering::Relaxed);
        eprintln!("{name}: mean lux serial {:.1}, CPU passes {:.1} ({} records), GPU passes {:.1} ({} records, {} sample rays), \
            GPU passes with device lookups {:.1} ({} records, {} left to the host), MC {:.1}",
            mean(&serial), mean(&cpu_passes), recs(&twin.records),
            mean(&gpu_passes), recs(&gp.records), recs(&gp.sample_rays),
            mean(&gpu_lookups), recs(&gpl.records), recs(&gpl.host_lookups), mean(&refmc));
        // device lookups decide coverage as the host does: the same number of records
        let (a, b) = (recs(&gp.records) as f64, recs(&gpl.records) as f64);
        assert!((a - b).abs() <= 0.03 * a + 5.0, "{name}: {b} records with device lookups, {a} with host lookups");
        for (what, v) in [("CPU passes", &cpu_passes), ("GPU passes", &gpu_passes), ("GPU passes, device lookups", &gpu_lookups)] {
            let rel = mean(v) / mean(&serial) - 1.0;
            assert!(rel.abs() < 0.03, "{name}: {what} mean differs from the serial cache by {:.2}%", 100.0 * rel);
            for (i, (&a, &m)) in v.iter().zip(&refmc).enumerate() {
                assert!(a > 0.0, "{name}: {what}: sensor {i} black");
                assert!(a < 10.0 * m && a > 0.1 * m, "{name}: {what}: sensor {i} {a:.1} vs Monte Carlo {m:.1}");
            }
        }
    }
}

/// The device's cache lookups (amblook.wgsl) against the host's `sumambient`
/// on the same cache: a cornell_box cache from the serial CPU renderer, queried
/// at the ambient evaluations of primary rays through a grid of view rays and
/// sensors; acceptance and values agree (f32 on the device, f64 on the host).
#[test]
fn gpu_lookups_match_host() {
    // cornell_box: few records with corral flags; rt_mesh (the furniture of a diorama):
    // many, so the device's leak tests are exercised (48-136 of them, as threads fill the cache)
    lookups_match_host("cornell_box", glam::DVec3::ZERO, 0);
    lookups_match_host("rt_mesh", glam::DVec3::new(-0.2, 3.07, 2.78), 30);
}

/// The same at honeybee-medium's cache settings (`-aa .2 -ar 64`, three levels) on rt_mesh,
/// where the device's leak tests meet many corral flags (a diagnostic: slow on lavapipe).
#[test]
#[ignore = "diagnostic, minutes on lavapipe: cargo test --release -p candela-gpu --test passes -- --ignored"]
fn gpu_lookups_match_host_honeybee() {
    lookups_match_host_with("rt_mesh", glam::DVec3::new(-0.2, 3.07, 2.78), 30, params(0.2, 64, 3, 128), &[0, 1, 2]);
}

fn lookups_match_host(case: &'static str, centre: glam::DVec3, min_leak_tests: u64) {
    lookups_match_host_with(case, centre, min_leak_tests, params(0.15, 32, 2, 64), &[0, 1]);
}

/// The same with a cache built in passes (its level-0 records carry their serial
/// position, `AmbRecord::seq`) and each query limited to the records made before it in
/// serial order (`PassTracer::lookup`'s `order`), as the passes look level 0 up.
#[test]
fn gpu_lookups_match_host_in_serial_order() {
    lookups_match_host_ordered("cornell_box", glam::DVec3::ZERO, 0, params(0.15, 32, 2, 64), &[0], true);
}

fn lookups_match_host_with(case: &'static str, centre: glam::DVec3, min_leak_tests: u64, p: RenderParams, levels: &[i32]) {
    lookups_match_host_ordered(case, centre, min_leak_tests, p, levels, false);
}

fn lookups_match_host_ordered(case: &'static str, centre: glam::DVec3, min_leak_tests: u64, p: RenderParams, levels: &[i32], ordered: bool) {
    use candela_render::amb_passes::PassTracer;
    if !gpu_ok() { eprintln!("skipped: no GPU adapter"); return; }
    let Some(rd) = load(case, p) else { return };
    // radiance rays fanned out from near the box's centre: the serial renderer fills the
    // cache with the first fan, the queries are the ambient evaluations of a second one
    let fan = |o: glam::DVec3, m: usize| -> Vec<PrimaryRay> {
        let mut v = Vec::new();
        for i in 0..m { for j in 0..m {
            let (th, ph) = (std::f64::consts::PI * (i as f64 + 0.5) / m as f64, 2.0 * std::f64::consts::PI * (j as f64 + 0.5) / m as f64);
            let d = glam::DVec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
            v.push(PrimaryRay { org: o, dir: d, rmax: 0.0, index: (i * m + j) as u64 });
        }}
        v
    };
    let mut first = fan(centre, 24);
    if ordered {
        // the first fan in reverse, so that records near a query of the second come late in
        // serial order and the limit hides them from the early queries
        first.reverse();
        for (i, r) in first.iter_mut().enumerate() { r.index = i as u64; }
    }
    let mut o1 = vec![Traced::default(); first.len()];
    if ordered {
        PassBackend::new(&rd, CpuPassTracer::new(&rd)).trace_batch(&first, TraceMode::Value, &mut o1);
    } else {
        CpuBackend::new(&rd).trace_batch(&first, TraceMode::Value, &mut o1);
    }
    assert!(rd.ambcache.len() > 50, "cache has {} records", rd.ambcache.len());
    let prim = fan(centre + glam::DVec3::new(0.01, 0.02, 0.03), 40);
    let twin = CpuPassTracer::new(&rd);
    let mut out = vec![Traced::default(); prim.len()];
    let qs = twin.defer(&prim, TraceMode::Value, &mut out);
    assert!(qs.len() > 1000, "{} queries", qs.len());
    let mut g = GpuBackend::new(&rd, AdapterPolicy::AllowSoftware).unwrap_or_else(|e| panic!("GPU backend refused: {e}"));
    g.gpu_lookup = true;
    let idx: Vec<usize> = (0..qs.len()).collect();
    // ordered: query k sees the records of the first k level-0 queries of the first fan
    let order = ordered.then_some(0u64);
    let mut limited = 0;
    for &level in levels {
        let dev = g.lookup(&rd, &qs, &idx, level, order).expect("device lookups");
        let mut t = candela_render::trace::Tls::new(rd.sources.list.len());
        let (mut n, mut host, mut cover_diff, mut val_diff, mut covered) = (0, 0, 0, 0, 0);
        for (k, (q, d)) in qs.iter().zip(&dev).enumerate() {
            let (hc, hw) = rd.sumambient_upto(&q.ray(), q.nrm, level, order.map_or(u64::MAX, |b| b + k as u64), &mut t);
            if ordered && (rd.sumambient(&q.ray(), q.nrm, level, &mut t).1 - hw).abs() > 1e-6 { limited += 1; }
            let Some((dc, dw)) = *d else { host += 1; continue };
            n += 1;
            let (hcov, dcov) = (hw > 1e-6, dw > 1e-6);
            if hcov != dcov { cover_diff += 1; continue; }
            if !hcov { continue; }
            covered += 1;
            let (hv, dv) = (hc / hw, dc / dw);
            let rel = (hv - dv).abs().max_element() / hv.max_element().max(1e-9);
            if rel > 1e-3 { val_diff += 1; }
        }
        eprintln!("{case} level {level}: {} queries, {host} left to the host, {covered} covered, {cover_diff} differ in coverage, {val_diff} in value > 1e-3; {} leak tests so far", qs.len(), g.leak_tests());
        // leak tests run on the device: only an octree deeper than the walk's stack is left
        assert!(host * 1000 <= qs.len(), "{case} level {level}: {host} of {} left to the host", qs.len());
        assert!(covered * 4 > n, "{case} level {level}: only {covered} of {n} covered: the test checks little");
        assert!(cover_diff * 100 <= n, "{case} level {level}: coverage differs for {cover_diff} of {n}");
        assert!(val_diff * 100 <= covered, "{case} level {level}: values differ for {val_diff} of {covered}");
    }
    assert!(g.leak_tests() >= min_leak_tests, "{case}: only {} leak tests: the test checks little of plugaleak", g.leak_tests());
    if ordered {
        eprintln!("{case}: the serial-order limit changed {limited} of {} host lookups", qs.len());
        assert!(limited * 20 >= qs.len(), "{case}: the serial-order limit changed only {limited} lookups: the test checks little");
    }
}

/// The record sample rays the passes hand to a backend (`PassTracer::samples`,
/// no deeper ambient): the GPU's values and first-hit distances against the CPU
/// twin's for the same rays and random streams, on corpus tutorial_room
/// (direct light through a window, sky): the distances feed the records'
/// gradients and radii, so they must agree ray by ray.
#[test]
fn gpu_samples_match_cpu() {
    use candela_render::amb_passes::{PassTracer, SampleRay};
    if !gpu_ok() { eprintln!("skipped: no GPU adapter"); return; }
    let mut p = params(0.2, 64, 1, 256);
    p.dj = 0.0;
    let Some(rd) = load("tutorial_room", p) else { return };
    let sens = read_rays("tutorial_room", "sensors_irr.pts");
    let mut rng = candela_render::rng::Rng::for_ray(9, 1);
    let mut rays = Vec::new();
    for (k, &(o, n)) in sens.iter().enumerate().take(40) {
        for j in 0..64 {
            let mut d = rand_dir(&mut rng);
            if d.dot(n) < 0.0 { d = -d; }
            rays.push(SampleRay { org: o, dir: d, weight: 0.5, rlvl: 1, rtype: candela_render::ray::RAMBIENT, crtype: candela_render::ray::RAMBIENT | candela_render::ray::PRIMARY, cext: glam::DVec3::ZERO,
                skip: u32::MAX, skip_inst: u32::MAX, index: (k * 64 + j) as u64, level: 1 });
        }
    }
    let cpu = CpuPassTracer::new(&rd);
    let g = GpuBackend::new(&rd, AdapterPolicy::AllowSoftware).unwrap_or_else(|e| panic!("GPU backend refused: {e}"));
    let (c, _) = cpu.samples(&rays, false);
    let (o, _) = g.samples(&rays, false);
    let (mut bad_d, mut bad_v, mut n) = (0, 0, 0);
    for (i, (a, b)) in c.iter().zip(&o).enumerate() {
        assert_eq!(a.ok, b.ok, "ray {i}: ok {} on the CPU, {} on the GPU", a.ok, b.ok);
        if !a.ok { continue; }
        n += 1;
        let dd = (a.dist - b.dist).abs() / a.dist.abs().max(1e-3);
        if dd > 1e-3 && (a.dist < 1e9 || b.dist < 1e9) {
            if bad_d < 8 { eprintln!("ray {i}: dist CPU {} GPU {} (dir {:?})", a.dist, b.dist, rays[i].dir); }
            bad_d += 1;
        }
        let (la, lb) = (lum(a.value), lum(b.value));
        if (la - lb).abs() > 1e-3 * la.abs().max(1e-2) {
            if bad_v < 8 { eprintln!("ray {i}: value CPU {la} GPU {lb}"); }
            bad_v += 1;
        }
    }
    eprintln!("{n} sample rays: {bad_d} distances and {bad_v} values differ");
    assert!(bad_d * 200 <= n, "{bad_d} of {n} sample distances differ");
    assert!(bad_v * 50 <= n, "{bad_v} of {n} sample values differ");
}
