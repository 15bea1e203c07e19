//! GPU nearest hits agree with `World::intersect` (priority 1 check):
//! distances within 1e-4 relative on at least 99.9% of rays from the view and
//! the sensors, in random directions too. Cast-only kernels (cheap to compile).
//! cornell_box is checked in render.rs with the render fixture's kernel; the
//! large scenes run only with CANDELA_FULL_GPU=1.

mod common;
use candela_gpu::{AdapterPolicy, GpuIntersector};
use candela_render::RenderParams;
use common::*;
use glam::DVec3;

fn check(case: &str, nrand: usize, expensive: bool) {
    if !gate(&format!("intersect {case}"), expensive) || !gpu_ok() { return; }
    let Some(rd) = load(case, RenderParams::rtrace()) else { eprintln!("{case}: skipped (not available)"); return };
    let t0 = std::time::Instant::now();
    let gi = GpuIntersector::new(&rd.world, AdapterPolicy::AllowSoftware).expect("gpu intersector");
    eprintln!("{case}: cast kernel ready in {:.1}s", t0.elapsed().as_secs_f64());
    hit_check(case, &rd.world, &|r| gi.intersect(r), &gi.describe(), nrand);
}

#[test]
fn cornell_box() { check("cornell_box", 20000, true); }
#[test]
fn tutorial_room() { check("tutorial_room", 20000, true); }
#[test]
fn room_jugs() { check("room_jugs", 20000, true); }
#[test]
fn manhattan() { check("manhattan", 20000, true); }
#[test]
fn rt_inst() { check("rt_inst", 20000, false); }
#[test]
fn rt_mesh() { check("rt_mesh", 20000, false); }

/// The traversal benchmark kernel (`GpuIntersector::bench`): in primary mode
/// with zero jitter every thread traces its input ray `per_thread` times, so
/// the hit count and the distance checksum must equal `World::intersect`'s for
/// the same rays (random directions from the sensors and view origins, random
/// `rmax` so that about half miss; rays whose nearest hit lies within 0.1% of
/// `rmax` or very close to the origin are left out as ambiguous in f32).
/// Diffuse mode must run and hit something. Cheap: cast-sized kernel, few rays.
#[test]
fn bench_kernel() {
    let case = "cornell_box";
    if !gpu_ok() { return; }
    let Some(rd) = load(case, RenderParams::rtrace()) else { eprintln!("{case}: skipped (not available)"); return };
    let w = &rd.world;
    let gi = GpuIntersector::new(w, AdapterPolicy::AllowSoftware).expect("gpu intersector");
    let mut origins: Vec<_> = read_rays(case, "sensors_irr.pts").iter().map(|r| r.0).collect();
    origins.extend(read_rays(case, "rays_view.txt").iter().map(|r| r.0));
    assert!(!origins.is_empty());
    let size = w.cube.size;
    let mut rng = candela_render::rng::Rng::for_ray(5, 3);
    let (mut rays, mut cpu_hits, mut cpu_t) = (Vec::new(), 0u64, 0f64);
    while rays.len() < 500 {
        let o = origins[rays.len() % origins.len()];
        let d = rand_dir(&mut rng);
        let rmax = size * (0.02 + 0.5 * rng.f64());
        let ambiguous = match w.intersect(o, d, 1e10) {
            Some(h) => (h.t - rmax).abs() <= 1e-3 * rmax || h.t < 1e-3 * size,
            None => false,
        };
        if ambiguous { continue; }
        if let Some(h) = w.intersect(o, d, rmax) { cpu_hits += 1; cpu_t += h.t; }
        rays.push(candela_render::PrimaryRay { org: o, dir: d, rmax, index: rays.len() as u64 });
    }
    let per = 3u32;
    let r = gi.bench(&rays, candela_gpu::BenchMode::Primary { jitter: 0.0 }, per, 2).expect("bench primary");
    eprintln!("bench primary: {r:?}; CPU hits {cpu_hits} of {}", rays.len());
    assert_eq!(r.threads, rays.len());
    assert_eq!(r.rays, per as u64 * rays.len() as u64);
    assert_eq!(r.failed, 0);
    assert!(cpu_hits > 50 && cpu_hits < rays.len() as u64 - 50, "rays should both hit and miss: {cpu_hits}");
    assert_eq!(r.hits, per as u64 * cpu_hits, "bench hit count vs World::intersect");
    let want = per as f64 * cpu_t;
    assert!((r.tsum - want).abs() <= 1e-4 * want, "distance checksum {} vs CPU {want}", r.tsum);
    assert!(r.gpu_s > 0.0 && r.gpu_s.is_finite(), "{r:?}");
    // jittered and diffuse modes run
    let view = primaries(&read_rays(case, "rays_view.txt"));
    let j = gi.bench(&view, candela_gpu::BenchMode::Primary { jitter: 1e-3 }, 4, 1).expect("bench jittered");
    assert_eq!((j.rays, j.failed), (4 * view.len() as u64, 0));
    let d = gi.bench(&view, candela_gpu::BenchMode::Diffuse, 8, 1).expect("bench diffuse");
    eprintln!("bench jittered: {j:?}\nbench diffuse: {d:?}");
    assert!(d.threads > 0 && d.threads <= view.len());
    assert_eq!((d.rays, d.failed), (8 * d.threads as u64, 0));
    assert!(d.hits > d.rays / 2, "diffuse rays inside the box should mostly hit: {d:?}");
}

/// Rays aimed exactly at the edges and corners where cornell_box's walls meet (its
/// view rays include two): the f32 hit point can round outside both polygons that
/// share the edge, so the GPU's polygon test takes points within a rounding error of
/// an edge as inside. Every such ray must hit, at the CPU's distance.
#[test]
fn shared_edges_hit() {
    if !gpu_ok() { return; }
    let Some(rd) = load("cornell_box", RenderParams::rtrace()) else { eprintln!("cornell_box: skipped (not available)"); return };
    let gi = GpuIntersector::new(&rd.world, AdapterPolicy::AllowSoftware).expect("gpu intersector");
    let origins = [DVec3::new(0.49, 0.0, 0.0), DVec3::new(0.0, 0.0, 0.0), DVec3::new(-0.13, 0.21, -0.07), DVec3::new(0.3, -0.2, 0.1)];
    let mut rays = Vec::new();
    for o in origins {
        // the box's 12 edges at 9 points each, and its 8 corners
        for axis in 0..3 {
            for (a, b) in [(-0.5, -0.5), (-0.5, 0.5), (0.5, -0.5), (0.5, 0.5)] {
                for k in 1..10 {
                    let s = -0.5 + 0.1 * k as f64;
                    let p = match axis { 0 => DVec3::new(s, a, b), 1 => DVec3::new(a, s, b), _ => DVec3::new(a, b, s) };
                    rays.push((o, (p - o).normalize()));
                }
            }
        }
        for c in 0..8 {
            let p = DVec3::new(if c & 1 == 0 { -0.5 } else { 0.5 }, if c & 2 == 0 { -0.5 } else { 0.5 }, if c & 4 == 0 { -0.5 } else { 0.5 });
            rays.push((o, (p - o).normalize()));
        }
    }
    let hits = gi.intersect(&primaries(&rays)).expect("gpu intersect");
    let (mut bad, mut extra) = (Vec::new(), 0);
    for (r, g) in rays.iter().zip(&hits) {
        let c = rd.world.intersect(r.0, r.1, 1e10);
        let ok = match (c, g) {
            (Some(c), Some(g)) => (g.t - c.t).abs() <= 1e-4 * c.t,
            // the CPU, like Radiance (checked with rtrace: the same rays escape), has
            // cracks of its own at a few exact corners; the GPU hitting there is fine
            (None, Some(_)) => { extra += 1; true }
            _ => false,
        };
        if !ok { bad.push((r.0, r.1, c.map(|h| h.t), g.map(|h| h.t))); }
    }
    eprintln!("{} rays at shared edges and corners: {} missed or off on the GPU, {extra} hit where the CPU (and Radiance) miss ({})",
        rays.len(), bad.len(), gi.describe());
    assert!(bad.is_empty(), "rays at shared edges missed on the GPU (origin, direction, CPU t, GPU t): {:?}", &bad[..bad.len().min(5)]);
}
