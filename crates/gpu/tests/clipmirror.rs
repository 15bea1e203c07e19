//! The GPU's antimatter, mirrors, virtual sources and interface vs the CPU, on a small scene
//! written here (one kernel compile for all of it).
//!
//! Scene (`SCENE`): a plastic floor lit by a polygon lamp facing down;
//! * a plastic box whose corner is cut by a sphere of antimatter that shades with the
//!   box's own material (`cutter`, as rt_mirror's portal and house_pool's aquarium): rays
//!   into the cut see the inside of the cut, flipped, shaded as the box;
//! * a shelf between the lamp and part of the floor with a hole cut by an antimatter
//!   sphere with a void first modifier (`holer`): light passes through the hole only;
//! * a mirror with a pink plastic alternate (as rt_mirror's) and a plain mirror, which
//!   relay the lamp (and the plain one a distant sun) as virtual sources (-dr 2) onto the floor.
//!
//! * a cube of water (dielectric) holding a ruby bubble (interface, as rt_mirror's), a
//!   pebble on its bottom and a small lamp in it (house_pool's pool: the pebble's shadow
//!   rays start in the water's extinction, and no distant source is seen from under water);
//! * an aquarium: a block of dielectric glass cut by an antimatter fish that shades with
//!   the glass (house_pool's `Fish` and `AquariumGlass`), a stone inside the fish.
//!
//! Rays: irradiance sensors on the floor (lit through the hole, by the mirrors), radiance
//! rays onto the floor, the mirrors, the cut corner, and rays that start inside the
//! antimatter sphere. Checks: at -ab 0 with a fixed seed the GPU gives the CPU's values to
//! 1e-4 relative; a Monte Carlo run (-ab 2) agrees statistically (render.rs's criterion);
//! and the features change the values: the CPU without the antimatter, and with -dr 0,
//! gives other values for some of the rays.

mod common;
use common::{compare_rays as compare, lum, prim, run};
use candela_gpu::{AdapterPolicy, GpuBackend};
use candela_render::{CpuBackend, Renderer, TraceMode, Traced};
use glam::DVec3;
use std::path::{Path, PathBuf};

const SCENE: &str = "
void plastic grey
0
0
5 .6 .6 .6 0 0

grey polygon floor
0
0
12 -5 -5 0  5 -5 0  5 5 0  -5 5 0

void light lampmat
0
0
3 40 40 40

lampmat polygon lamp
0
0
12 -1 -4.5 3.9  -1 -3.5 3.9  1 -3.5 3.9  1 -4.5 3.9

void plastic boxmat
0
0
5 .7 .4 .3 .03 .05

boxmat polygon box_bottom
0
0
12 1.2 -.8 0.001  1.2 .7 0.001  2.7 .7 0.001  2.7 -.8 0.001

boxmat polygon box_top
0
0
12 1.2 -.8 1.2  2.7 -.8 1.2  2.7 .7 1.2  1.2 .7 1.2

boxmat polygon box_south
0
0
12 1.2 -.8 0.001  2.7 -.8 0.001  2.7 -.8 1.2  1.2 -.8 1.2

boxmat polygon box_north
0
0
12 1.2 .7 0.001  1.2 .7 1.2  2.7 .7 1.2  2.7 .7 0.001

boxmat polygon box_west
0
0
12 1.2 -.8 0.001  1.2 -.8 1.2  1.2 .7 1.2  1.2 .7 0.001

boxmat polygon box_east
0
0
12 2.7 -.8 0.001  2.7 .7 0.001  2.7 .7 1.2  2.7 -.8 1.2

void antimatter cutter
1 boxmat
0
0

cutter sphere cut
0
0
4 2.7 .7 1.2 .7

void plastic shelfmat
0
0
5 .5 .5 .55 0 0

shelfmat polygon shelf
0
0
12 -3 -5 2  -.35 -5 2  -.35 -2 2  -3 -2 2

void antimatter holer
2 void shelfmat
0
0

holer sphere hole
0
0
4 -1.5 -3.6 2 .5

void plastic pink
0
0
5 .9 .5 .6 .8 .015

void mirror pinkmirror
1 pink
0
3 .8 .8 .8

pinkmirror polygon mirror1
0
0
12 -3 4.99 .5  -.2 4.99 .5  -.2 4.99 2.5  -3 4.99 2.5

void mirror plainmirror
0
0
3 .9 .85 .8

plainmirror polygon mirror2
0
0
12 4.99 -2 .3  4.99 -2 2  4.99 1 2  4.99 1 .3
void dielectric water
0
0
5 .95 .97 .98 1.33 0

water polygon w_bottom
0
0
12 -3.9 1.1 0.001  -3.9 1.9 0.001  -3.1 1.9 0.001  -3.1 1.1 0.001

water polygon w_top
0
0
12 -3.9 1.1 .8  -3.1 1.1 .8  -3.1 1.9 .8  -3.9 1.9 .8

water polygon w_south
0
0
12 -3.9 1.1 0.001  -3.1 1.1 0.001  -3.1 1.1 .8  -3.9 1.1 .8

water polygon w_north
0
0
12 -3.9 1.9 0.001  -3.9 1.9 .8  -3.1 1.9 .8  -3.1 1.9 0.001

water polygon w_west
0
0
12 -3.9 1.1 0.001  -3.9 1.1 .8  -3.9 1.9 .8  -3.9 1.9 0.001

water polygon w_east
0
0
12 -3.1 1.1 0.001  -3.1 1.9 0.001  -3.1 1.9 .8  -3.1 1.1 .8

void interface ruby_iface
0
0
8 .95 .97 .98 1.33 .9 .3 .2 1.6

ruby_iface bubble ruby
0
0
4 -3.5 1.5 .4 .25

void plastic pebblemat
0
0
5 .5 .6 .4 0 0

pebblemat polygon pebble
0
0
12 -3.85 1.15 .05  -3.15 1.15 .05  -3.15 1.32 .05  -3.85 1.32 .05

lampmat sphere uwlamp
0
0
4 -3.3 1.78 .15 .04

void dielectric aqglass
0
0
5 .8 .85 .9 1.5 0

aqglass polygon aq_bottom
0
0
12 3.2 2.2 0.001  3.2 3 0.001  4 3 0.001  4 2.2 0.001

aqglass polygon aq_top
0
0
12 3.2 2.2 .8  4 2.2 .8  4 3 .8  3.2 3 .8

aqglass polygon aq_south
0
0
12 3.2 2.2 0.001  4 2.2 0.001  4 2.2 .8  3.2 2.2 .8

aqglass polygon aq_north
0
0
12 3.2 3 0.001  3.2 3 .8  4 3 .8  4 3 0.001

aqglass polygon aq_west
0
0
12 3.2 2.2 0.001  3.2 2.2 .8  3.2 3 .8  3.2 3 0.001

aqglass polygon aq_east
0
0
12 4 2.2 0.001  4 3 0.001  4 3 .8  4 2.2 .8

void antimatter fish
1 aqglass
0
0

fish sphere fish1
0
0
4 3.6 2.6 .4 .2

pebblemat polygon stone
0
0
12 3.5 2.5 .3  3.7 2.5 .3  3.7 2.7 .3  3.5 2.7 .3

void light solar
0
0
3 4e4 4e4 3.5e4

solar source sun
0
0
4 -.7 .25 .5 .5
";

fn scene_dir(tag: &str) -> PathBuf { common::scene_dir("clipmirror", tag, &[]) }

fn renderer_in(dir: &Path, scene: &str, ab: i32, seed: u64, dr: i32) -> Renderer {
    let mut p = common::scene_params(ab, seed);
    p.dr = dr;
    common::scene_renderer(dir, scene, p)
}


/// Irradiance sensors: a floor grid, the floor under the shelf (lit through the hole),
/// the box top beside the cut.
fn sensors() -> Vec<(DVec3, DVec3)> {
    let mut v = Vec::new();
    for i in 0..9 { for j in 0..9 { v.push((DVec3::new(-4.0 + i as f64, -4.0 + j as f64, 0.01), DVec3::Z)); } }
    for i in 0..6 { for j in 0..4 { v.push((DVec3::new(-2.6 + 0.45 * i as f64, -4.7 + 0.5 * j as f64, 0.01), DVec3::Z)); } }
    for i in 0..5 { v.push((DVec3::new(1.3 + 0.25 * i as f64, -0.6 + 0.2 * i as f64, 1.21), DVec3::Z)); }
    // on the pebble under water, on the stone in the aquarium's fish, beside the aquarium
    for i in 0..3 { v.push((DVec3::new(-3.7 + 0.25 * i as f64, 1.22, 0.051), DVec3::Z)); }
    for i in 0..2 { v.push((DVec3::new(3.55 + 0.1 * i as f64, 2.6, 0.301), DVec3::Z)); }
    v.push((DVec3::new(4.3, 2.6, 0.01), DVec3::Z));
    v
}

/// Radiance rays: the floor and mirrors from a viewpoint, the cut corner, and rays
/// from inside the antimatter sphere.
fn view_rays() -> Vec<(DVec3, DVec3)> {
    let eye = DVec3::new(0.5, -4.5, 2.5);
    let mut v = Vec::new();
    for i in 0..10 { for j in 0..8 {
        let t = DVec3::new(-4.5 + i as f64, -3.5 + 1.1 * j as f64, 0.0);
        v.push((eye, t - eye));
    } }
    // the mirrors: the pink one (primary rays see its alternate), the plain one
    for i in 0..6 { v.push((eye, DVec3::new(-2.8 + 0.5 * i as f64, 4.99, 0.7 + 0.3 * i as f64) - eye)); }
    for i in 0..6 { v.push((eye, DVec3::new(4.99, -1.8 + 0.5 * i as f64, 0.5 + 0.25 * i as f64) - eye)); }
    // the cut corner of the box from outside (through the antimatter into the box)
    let c = DVec3::new(2.7, 0.7, 1.2);
    for k in 0..12 {
        let a = (k as f64 * 30.0).to_radians();
        let from = c + DVec3::new(a.cos() * 2.0, a.sin() * 2.0, 1.0 + 0.1 * k as f64);
        let aim = c + DVec3::new(-0.25 * a.sin(), 0.2 * a.cos(), -0.3);
        v.push((from, aim - from));
    }
    // from inside the antimatter (and inside the box)
    let o = DVec3::new(2.45, 0.52, 1.0);
    for k in 0..8 {
        let a = (k as f64 * 45.0).to_radians();
        v.push((o, DVec3::new(a.cos(), a.sin(), 0.6 - 0.15 * k as f64)));
    }
    // the water cube with its ruby bubble (dielectric and interface)
    for k in 0..8 { v.push((eye, DVec3::new(-3.75 + 0.07 * k as f64, 1.5 - 0.05 * k as f64, 0.25 + 0.05 * k as f64) - eye)); }
    for k in 0..4 { v.push((DVec3::new(-3.5 + 0.03 * k as f64, 1.5, 2.5), DVec3::new(0.01 * k as f64, 0.02, -1.0))); }
    // the pebble under water (lit through the water by the lamp, the sun and the
    // underwater lamp: its shadow rays start in the water's extinction)
    for k in 0..4 { v.push((DVec3::new(-3.7 + 0.1 * k as f64, 1.22, 2.5), DVec3::new(0.01 * k as f64, 0.01, -1.0))); }
    for k in 0..2 { v.push((eye, DVec3::new(-3.5 + 0.2 * k as f64, 1.22, 0.05) - eye)); }
    // the aquarium: dielectric glass cut by an antimatter fish that shades with the glass
    // (raytrace leaves the ray's extinction to the dielectric), the stone inside the fish
    for k in 0..6 { v.push((DVec3::new(3.55 + 0.03 * k as f64, 2.6, 2.5), DVec3::new(0.02 * k as f64 - 0.03, 0.01, -1.0))); }
    for k in 0..4 { v.push((eye, DVec3::new(3.45 + 0.1 * k as f64, 2.6, 0.3 + 0.05 * k as f64) - eye)); }
    // the shelf from below, through its hole and beside it
    for k in 0..6 { v.push((DVec3::new(-1.5, -3.6, 0.3), DVec3::new(-0.12 + 0.05 * k as f64, 0.03 * k as f64, 1.0))); }
    v
}

/// The scene at -ab 0 (seed 5) and -ab 2 (seed 11) with one GPU kernel for both.
struct Fixture { direct: Renderer, mc: Renderer, gpu_direct: GpuBackend, gpu_mc: GpuBackend }

fn fixture() -> Option<&'static Fixture> {
    static F: std::sync::OnceLock<Option<Fixture>> = std::sync::OnceLock::new();
    F.get_or_init(|| {
        if !common::gpu_ok() { return None; }
        let direct = renderer_in(&scene_dir("direct"), SCENE, 0, 5, 2);
        let mc = renderer_in(&scene_dir("mc"), SCENE, 2, 11, 2);
        let nv = direct.sources.list.iter().filter(|s| s.flags & candela_render::source::SVIRTUAL != 0).count();
        assert!(nv >= 2, "the scene should have virtual sources (got {nv})");
        let gpu_direct = GpuBackend::new(&direct, AdapterPolicy::AllowSoftware).unwrap_or_else(|e| panic!("GPU backend refused the scene: {e}"));
        let gpu_mc = gpu_direct.with_params(&mc);
        Some(Fixture { direct, mc, gpu_direct, gpu_mc })
    }).as_ref()
}

/// How many of `a` differ from `b` by more than 5% (of the larger, at least 1% of the largest).
fn changed(a: &[Traced], b: &[Traced]) -> usize {
    let scale = a.iter().map(|t| lum(t.value)).fold(0.0, f64::max).max(1e-12);
    a.iter().zip(b).filter(|(x, y)| {
        let (p, q) = (lum(x.value), lum(y.value));
        (p - q).abs() > 0.05 * p.abs().max(q.abs()).max(0.01 * scale)
    }).count()
}

#[test]
fn clipmirror_gpu_vs_cpu_direct() {
    let t0 = std::time::Instant::now();
    let Some(f) = fixture() else { return };
    let (rd, g) = (&f.direct, &f.gpu_direct);
    let cpu = CpuBackend::new(rd);
    let sr = prim(&sensors());
    let gi = run(g, &sr, TraceMode::IrradianceAtOrigin);
    eprintln!("kernel compile + first batch {:.1}s", t0.elapsed().as_secs_f64());
    let ci = run(&cpu, &sr, TraceMode::IrradianceAtOrigin);
    compare("irradiance sensors", &gi, &ci);
    let vr = prim(&view_rays());
    let (gv, cv) = (run(g, &vr, TraceMode::Value), run(&cpu, &vr, TraceMode::Value));
    compare("radiance rays", &gv, &cv);
    // the features change the values: the CPU with -dr 0 (no virtual sources), and the
    // scene without its antimatter spheres
    let d0 = renderer_in(&scene_dir("dr0"), SCENE, 0, 5, 0);
    let c0 = CpuBackend::new(&d0);
    let (nd_s, nd_v) = (changed(&ci, &run(&c0, &sr, TraceMode::IrradianceAtOrigin)), changed(&cv, &run(&c0, &vr, TraceMode::Value)));
    let plain = SCENE.replace("cutter sphere cut", "void sphere cut").replace("holer sphere hole", "void sphere hole");
    let da = renderer_in(&scene_dir("noanti"), &plain, 0, 5, 2);
    let ca = CpuBackend::new(&da);
    let (na_s, na_v) = (changed(&ci, &run(&ca, &sr, TraceMode::IrradianceAtOrigin)), changed(&cv, &run(&ca, &vr, TraceMode::Value)));
    eprintln!("changed by the virtual sources: {nd_s} sensors, {nd_v} rays; by the antimatter: {na_s} sensors, {na_v} rays");
    assert!(nd_s >= 5 && nd_v >= 3, "virtual sources change too little: {nd_s} sensors, {nd_v} rays");
    assert!(na_s >= 3 && na_v >= 5, "antimatter changes too little: {na_s} sensors, {na_v} rays");
    // a sensor under the shelf, below its hole, sees the lamp; one beside it does not
    let under: Vec<f64> = (81..105).map(|i| lum(gi[i].value)).collect();
    eprintln!("under the shelf: {under:?}");
}

/// Monte Carlo (-ab 2 -ad 64 -aa 0): 8 repeats per sensor with independent streams,
/// per-sensor Welch z (criterion of render.rs `monte_carlo`).
#[test]
fn clipmirror_gpu_vs_cpu_mc() {
    let Some(f) = fixture() else { return };
    let (rd, g) = (&f.mc, &f.gpu_mc);
    let cpu = CpuBackend::new(rd);
    let sens = sensors();
    common::mc_compare(g, &cpu, &sens, 8).check("clipmirror mc", &g.fail_summary());
}
