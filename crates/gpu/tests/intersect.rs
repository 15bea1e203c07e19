//! GPU nearest hits agree with `World::intersect` (priority 1 check):
//! distances within 1e-4 relative on at least 99.9% of rays from the view and
//! the sensors, in random directions too. Cast-only kernels (cheap to compile).
//! cornell_box is checked in render.rs with the render fixture's kernel; the
//! large scenes run only with CANDELA_FULL_GPU=1.

mod common;
use candela_gpu::{AdapterPolicy, GpuIntersector};
use candela_render::RenderParams;
use common::*;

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
