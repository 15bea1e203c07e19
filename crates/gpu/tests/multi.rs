//! MultiBackend over 2 logical devices on one adapter (lavapipe here) vs a
//! single GpuBackend on cornell_box: with a fixed seed the results must not
//! depend on which device traced a chunk, so they are compared exactly
//! (values, distances, objects), direct-only (-ab 0) and Monte Carlo
//! (-ab 2 -aa 0), with a fixed round-robin assignment (both devices
//! certainly used, small chunks) and with the dynamic schedule.

mod common;
use candela_gpu::multi::Schedule;
use candela_gpu::pack::pack_render;
use candela_gpu::shader::KernelOpts;
use candela_gpu::{AdapterPolicy, GpuBackend, GpuContext, MultiBackend};
use candela_render::{Backend, RenderParams, TraceMode, Traced};
use common::*;
use std::sync::atomic::Ordering;

fn params(ab: i32, ad: i32, seed: u64) -> RenderParams {
    let mut p = RenderParams::rtrace();
    p.ab = ab; p.ad = ad; p.as_ = 0; p.aa = 0.0; p.lw = 1e-4; p.seed = seed; p.nproc = 2;
    p
}

/// Same records bit for bit (value, first distance, point, object, modifier, failed).
fn same(what: &str, a: &[Traced], b: &[Traced]) {
    assert_eq!(a.len(), b.len());
    let mut worst = 0.0f64;
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert_eq!(x.failed, y.failed, "{what}: ray {i} failed differs");
        assert_eq!((x.obj, x.modifier), (y.obj, y.modifier), "{what}: ray {i} hit differs");
        assert_eq!(x.dist_first.to_bits(), y.dist_first.to_bits(), "{what}: ray {i} distance differs");
        assert_eq!(x.point, y.point, "{what}: ray {i} point differs");
        let d = (x.value - y.value).abs().max_element() / y.value.abs().max_element().max(1e-30);
        worst = worst.max(d);
        assert_eq!(x.value, y.value, "{what}: ray {i} value {} vs single device {}", x.value, y.value);
    }
    eprintln!("{what}: {} rays identical (worst relative difference {worst:e})", a.len());
}

#[test]
fn two_logical_devices_match_one() {
    if !gpu_ok() { return; }
    let case = "cornell_box";
    let Some(direct) = load(case, params(0, 64, 7)) else { eprintln!("{case}: not available"); return };
    let Some(mc) = load(case, params(2, 64, 11)) else { return };
    let t0 = std::time::Instant::now();
    let ctxs = GpuContext::open_logical(AdapterPolicy::AllowSoftware, 2).expect("2 logical devices");
    assert_eq!(ctxs.len(), 2);
    assert_eq!(ctxs[1].ordinal, 1);
    let pk = pack_render(&direct).expect("pack");
    let mut rr = MultiBackend::from_contexts(&direct, ctxs, &pk, KernelOpts::default()).expect("multi backend");
    assert_eq!(rr.len(), 2, "both logical devices set up");
    eprintln!("kernels ready in {:.1}s; {}", t0.elapsed().as_secs_f64(), rr.describe());
    rr.set_schedule(Schedule::RoundRobin);
    rr.set_chunk(Some(5));
    let mut dynamic = rr.with_params(&direct);
    dynamic.set_schedule(Schedule::Dynamic);
    dynamic.set_chunk(None);
    // the single-device reference: the plain GpuBackend of logical device 0, traced on its own
    // (an extra GpuBackend::new would cost a third kernel compile, ~23 s on lavapipe with a cold cache)
    let single: &GpuBackend = &rr.shards()[0];

    let sensors = primaries(&read_rays(case, "sensors_irr.pts"));
    let view = primaries(&read_rays(case, "rays_view.txt"));
    assert!(sensors.len() >= 81 && !view.is_empty());

    // direct only
    for (file, rays, mode) in [("sensors_irr.pts", &sensors, TraceMode::IrradianceAtOrigin), ("rays_view.txt", &view, TraceMode::Value)] {
        let want = run(single, rays, mode);
        assert!(want.iter().all(|t| !t.failed));
        same(&format!("-ab 0 {file}, round robin, chunks of 5"), &run(&rr, rays, mode), &want);
        same(&format!("-ab 0 {file}, dynamic, {:?}", dynamic.plan(rays.len())), &run(&dynamic, rays, mode), &want);
    }
    for (d, s) in rr.stats().iter().enumerate() {
        assert!(s.chunks.load(Ordering::Relaxed) > 0, "device {d} traced nothing");
    }
    eprintln!("round robin: {}", rr.report().join(" | "));

    // Monte Carlo -ab 2 -aa 0: the same streams per ray index, so identical too
    let single_mc = single.with_params(&mc);
    let rr_mc = { let mut m = rr.with_params(&mc); m.set_schedule(Schedule::RoundRobin); m.set_chunk(Some(7)); m };
    let dyn_mc = { let mut m = rr.with_params(&mc); m.set_schedule(Schedule::Dynamic); m.set_chunk(Some(9)); m };
    let direct_sensors = run(single, &sensors, TraceMode::IrradianceAtOrigin);
    let t0 = std::time::Instant::now();
    let want = run(&single_mc, &sensors, TraceMode::IrradianceAtOrigin);
    let mean = |v: &[Traced]| v.iter().map(|t| t.value.y).sum::<f64>() / v.len() as f64;
    assert!(mean(&want) > 1.05 * mean(&direct_sensors), "-ab 2 adds indirect light: {} vs direct {}", mean(&want), mean(&direct_sensors));
    let t1 = t0.elapsed().as_secs_f64();
    let got = run(&rr_mc, &sensors, TraceMode::IrradianceAtOrigin);
    let t2 = t0.elapsed().as_secs_f64() - t1;
    eprintln!("mc: single device {t1:.2}s, 2 logical devices {t2:.2}s (lavapipe: both share the same CPU cores)");
    assert_eq!(single_mc.failures.load(Ordering::Relaxed), 0, "{}", single_mc.fail_summary());
    same("-ab 2 -aa 0 sensors, round robin, chunks of 7", &got, &want);
    same("-ab 2 -aa 0 sensors, dynamic, chunks of 9", &run(&dyn_mc, &sensors, TraceMode::IrradianceAtOrigin), &want);
    for m in [&rr, &dynamic, &rr_mc, &dyn_mc] {
        assert_eq!(m.failures(), 0, "{}", m.fail_summary());
        assert_eq!(m.fail_summary(), "");
    }
    eprintln!("mc round robin: {}", rr_mc.report().join(" | "));
}
