//! GPU nearest hits agree with `World::intersect` (priority 1 check):
//! distances within 1e-4 relative on at least 99.9% of rays from the view and
//! the sensors, in random directions too.

mod common;
use candela_gpu::{AdapterPolicy, GpuIntersector};
use candela_render::RenderParams;
use common::*;

fn check(case: &str, nrand: usize) {
    if !gpu_ok() { return; }
    let Some(rd) = load(case, RenderParams::rtrace()) else { eprintln!("{case}: skipped (not available)"); return };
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
    let gi = GpuIntersector::new(&rd.world, AdapterPolicy::AllowSoftware).expect("gpu intersector");
    let t0 = std::time::Instant::now();
    let hits = gi.intersect(&prim).expect("gpu intersect");
    let dt = t0.elapsed();
    let (mut agree, mut failed) = (0usize, 0usize);
    let mut worst = Vec::new();
    for (r, g) in rays.iter().zip(hits.iter()) {
        let c = rd.world.intersect(r.0, r.1, 1e10);
        let ok = match (c, g) {
            (None, None) => true,
            (Some(c), Some(g)) => { if g.failed { failed += 1; } (g.t - c.t).abs() <= 1e-4 * c.t.max(1e-3) }
            _ => false,
        };
        if ok { agree += 1; } else if worst.len() < 5 { worst.push((r, c.map(|h| (h.t, h.obj)), g.map(|h| (h.t, h.obj)))); }
    }
    let frac = agree as f64 / rays.len() as f64;
    eprintln!("{case}: {} rays, {:.4}% agree, {failed} failed, GPU {:.3}s ({}), mismatches: {:?}", rays.len(), 100.0 * frac, dt.as_secs_f64(), gi.describe(), worst);
    assert!(frac >= 0.999, "{case}: only {:.4}% of hit distances agree", 100.0 * frac);
}

#[test]
fn cornell_box() { check("cornell_box", 20000); }
#[test]
fn tutorial_room() { check("tutorial_room", 20000); }
#[test]
fn room_jugs() { check("room_jugs", 20000); }
#[test]
fn manhattan() { check("manhattan", 20000); }
#[test]
fn rt_inst() { check("rt_inst", 20000); }
#[test]
fn rt_mesh() { check("rt_mesh", 20000); }
