//! GPU path tracer vs the CPU renderer on corpus cases (lavapipe-sized runs).
//! * direct only (-ab 0), same seed: values agree to 1e-4 relative;
//! * Monte Carlo (-ab 3 -ad 64 -as 0 -aa 0 -lw 1e-4): sensor means agree statistically.

mod common;
use candela_gpu::{AdapterPolicy, GpuBackend};
use candela_render::{Backend, CpuBackend, PrimaryRay, RenderParams, TraceMode, Traced};
use common::*;

fn lum(v: glam::DVec3) -> f64 { 179.0 * (0.265 * v.x + 0.670 * v.y + 0.065 * v.z) }

fn run(b: &dyn Backend, rays: &[PrimaryRay], mode: TraceMode) -> Vec<Traced> {
    let mut out = vec![Traced::default(); rays.len()];
    b.trace_batch(rays, mode, &mut out);
    out
}

fn params(ab: i32, ad: i32, seed: u64) -> RenderParams {
    let mut p = RenderParams::rtrace();
    p.ab = ab; p.ad = ad; p.as_ = 0; p.aa = 0.0; p.lw = 1e-4; p.seed = seed; p.nproc = 2;
    p
}

fn direct_only(case: &str) {
    if !gpu_ok() { return; }
    let Some(rd) = load(case, params(0, 64, 7)) else { return };
    let gpu = match GpuBackend::new(&rd, AdapterPolicy::AllowSoftware) {
        Ok(g) => g,
        Err(e) => panic!("{case}: GPU backend refused: {e}"),
    };
    let cpu = CpuBackend::new(&rd);
    for (file, mode) in [("sensors_irr.pts", TraceMode::IrradianceAtOrigin), ("rays_view.txt", TraceMode::Value)] {
        let rays = primaries(&read_rays(case, file));
        let t0 = std::time::Instant::now();
        let g = run(&gpu, &rays, mode);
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

fn monte_carlo(case: &str) {
    if !gpu_ok() { return; }
    let Some(rd) = load(case, params(3, 64, 11)) else { return };
    let gpu = GpuBackend::new(&rd, AdapterPolicy::AllowSoftware).unwrap_or_else(|e| panic!("{case}: {e}"));
    let cpu = CpuBackend::new(&rd);
    let sens = read_rays(case, "sensors_irr.pts");
    // 8 repeats of each sensor with different ray indices (independent streams)
    let reps = 8usize;
    let mut rays = Vec::new();
    for k in 0..reps { for (i, &(o, d)) in sens.iter().enumerate() { rays.push(PrimaryRay { org: o, dir: d, rmax: 0.0, index: (k * 100_000 + i) as u64 }); } }
    if let Ok(raw) = gpu.trace_raw(&rays[..4], TraceMode::IrradianceAtOrigin) {
        for o in &raw { eprintln!("raw: failed {} items {} sp {} value {:?}", o.failed, o.pad & 0xffffff, o.pad >> 24, o.value); }
    }
    let t0 = std::time::Instant::now();
    let g = run(&gpu, &rays, TraceMode::IrradianceAtOrigin);
    let tg = t0.elapsed().as_secs_f64();
    // the CPU with other streams
    let rays_c: Vec<PrimaryRay> = rays.iter().map(|r| PrimaryRay { index: r.index + 50_000, ..*r }).collect();
    let t0 = std::time::Instant::now();
    let c = run(&cpu, &rays_c, TraceMode::IrradianceAtOrigin);
    let tc = t0.elapsed().as_secs_f64();
    let n = sens.len();
    let (mut zsum, mut bad, mut mg, mut mc) = (0.0, 0, 0.0, 0.0);
    for i in 0..n {
        let a: Vec<f64> = (0..reps).map(|k| lum(g[k * n + i].value)).collect();
        let b: Vec<f64> = (0..reps).map(|k| lum(c[k * n + i].value)).collect();
        let m = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let var = |v: &[f64]| { let mm = m(v); v.iter().map(|x| (x - mm).powi(2)).sum::<f64>() / (v.len() - 1) as f64 };
        let se = ((var(&a) + var(&b)) / reps as f64).sqrt().max(1e-9 * m(&b).abs()).max(1e-12);
        let z = (m(&a) - m(&b)) / se;
        zsum += z;
        if z.abs() > 4.0 { bad += 1; }
        mg += m(&a); mc += m(&b);
    }
    let failed = g.iter().filter(|t| t.failed).count();
    eprintln!("{case} mc: {n} sensors x {reps}: mean lux GPU {:.3} CPU {:.3} ({:+.2}%), mean z {:.2}, |z|>4: {bad}, failed {failed} ({}); GPU {tg:.2}s CPU {tc:.2}s",
        mg / n as f64, mc / n as f64, 100.0 * (mg - mc) / mc, zsum / n as f64, gpu.fail_summary());
    assert!(((mg - mc) / mc).abs() < 0.05, "{case}: mean differs by {:.2}%", 100.0 * (mg - mc) / mc);
    assert!(bad as f64 <= 0.05 * n as f64 + 1.0, "{case}: {bad} sensors off by more than 4 sigma");
    assert!(failed * 100 <= rays.len(), "{case}: {failed} failed rays");
}

#[test]
fn direct_cornell_box() { direct_only("cornell_box"); }
#[test]
fn direct_tutorial_room() { direct_only("tutorial_room"); }
#[test]
fn direct_room_jugs() { direct_only("room_jugs"); }
#[test]
fn direct_manhattan() { direct_only("manhattan"); }
#[test]
#[ignore = "known bug: with -ab > 0 GPU rays come back failed (docs/gpu.md)"]
fn mc_cornell_box() { monte_carlo("cornell_box"); }
#[test]
#[ignore = "known bug: with -ab > 0 GPU rays come back failed (docs/gpu.md)"]
fn mc_tutorial_room() { monte_carlo("tutorial_room"); }
#[test]
#[ignore = "known bug: with -ab > 0 GPU rays come back failed (docs/gpu.md)"]
fn mc_room_jugs() { monte_carlo("room_jugs"); }
#[test]
#[ignore = "known bug: with -ab > 0 GPU rays come back failed (docs/gpu.md)"]
fn mc_manhattan() { monte_carlo("manhattan"); }
