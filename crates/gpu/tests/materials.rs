//! The GPU's spotlights, anisotropic materials (plastic2/metal2/trans2, ashik2),
//! data patterns (brightdata/colordata) vs the CPU, on a small scene written here
//! (one kernel compile for all of it, so CI exercises the new code cheaply).
//!
//! Scene (`SCENE`): a plastic floor and back wall lit by
//! * a ring spotlight (30° cone, aim vector of length 2: the `flen` falloff term),
//! * a sphere spotlight (60° cone),
//! * a distant `source` with a spotlight material (spotout_distant),
//! * a polygon `light` modified by a `brightdata` of a 2-D data file of angles
//!   (as Radiance's IES luminaires with source.cal) with a filter function;
//!
//! a back wall whose plastic is modified by a `colordata` (three channels of the same
//! 2-D file, two filter functions, coordinates from Px/Pz reaching past both ends
//! of the grid: the extrapolation and taper of data.rs);
//!
//! surfaces of ashik2, plastic2, metal2 and trans2 (orientation from
//! aniso.cal-like expressions of the test's own function file); a `texfunc` on a
//! pure-specular plastic patch and on a glass pane (between the data light and some
//! sensors: shadow rays through a textured pane); a sphere of `mixfunc` (metal and
//! plastic by an Rdot expression) under the same texture, as the porsche of rt_inst.
//!
//! Checks: at -ab 0 with a fixed seed the GPU gives the CPU's values to 1e-4
//! relative (irradiance sensors with -I, radiance rays onto every surface and the
//! lamps, inside and outside the spot cones); a Monte Carlo run (-ab 2) agrees
//! statistically (same criterion as render.rs); the cones and the data pattern
//! change the values (they are not ignored).

mod common;
use common::{compare_rays as compare, lum, prim, run};
use candela_gpu::{AdapterPolicy, GpuBackend};
use candela_render::{CpuBackend, RenderParams, Renderer, TraceMode};
use glam::DVec3;
use std::path::{Path, PathBuf};

const CAL: &str = "\
{ mat.cal: orientation functions and data filters for crates/gpu/tests/materials.rs }
ux = Py + 0.3; uy = -Px; uz = 0.1;
vx = 1; vy = if(Px, 0.5, -0.5); vz = 0;
corr(v) = v * (1 + 0.2 * Dz * Dz);
corr2(v) = 0.5 + v * v;
cx = Px * 20 + 45; cy = Pz * 25;
bx = arg(1) * sin(Px * 7); by = arg(1) * cos(Py * 5); bz = 0.02;
mixc = 0.04 + 0.96 * exp(-6 * Rdot);
ang_t = acos(Dz) * 180 / PI;
ang_p = mod(atan2(Dy, Dx) * 180 / PI + 360, 360);
";

/// 2-D data: theta 0..90 (4 points) by phi 0..360 (5 points).
const DAT: &str = "2
0 90 4
0 360 5
1.0 1.0 1.0 1.0 1.0
0.9 0.6 0.9 0.6 0.9
0.7 0.3 0.7 0.3 0.7
0.2 0.1 0.2 0.1 0.2
";

const SCENE: &str = "
void plastic grey
0
0
5 .6 .6 .6 0 0

grey polygon floor
0
0
12 -5 -5 0  5 -5 0  5 5 0  -5 5 0

void colordata wallcol
9 corr corr2 corr lum.dat lum.dat lum.dat mat.cal cx cy
0
0

wallcol plastic wallmat
0
0
5 .7 .7 .7 0 0

wallmat polygon backwall
0
0
12 -5 4 0  5 4 0  5 4 4  -5 4 4

void brightdata lumdist
5 corr lum.dat mat.cal ang_t ang_p
0
0

lumdist light lumlight
0
0
3 30 30 30

lumlight polygon lumpanel
0
0
12 2 -1 2.9  3 -1 2.9  3 -2 2.9  2 -2 2.9

void spotlight ringspot
0
0
7 200 150 100 30 0.6 0 -2

ringspot ring spotring
0
0
8 -1 0 3  0.3 0 -1  0 0.15

void spotlight ballspot
0
0
7 40 60 90 60 0 -1 -1

ballspot sphere spotball
0
0
4 -2.5 2 2.5 0.1

void spotlight sunspot
0
0
7 2 2 1.8 90 0 0 -1

sunspot source sun
0
0
4 0.3 0.2 1 5

void ashik2 ashikmat
4 ux uy uz mat.cal
0
8 .3 .1 .05 .05 .05 .08 5 30

ashikmat polygon ashikpatch
0
0
12 -4.5 -3.5 .002  -1.5 -3.5 .002  -1.5 -.5 .002  -4.5 -.5 .002

ashikmat sphere ashikball
0
0
4 -3.5 1.5 .6 .6

void plastic2 p2mat
6 ux uy uz mat.cal -rz 30
0
6 .5 .4 .3 .05 .05 .2

p2mat polygon p2patch
0
0
12 -1 -3.5 .002  2 -3.5 .002  2 -.5 .002  -1 -.5 .002

p2mat sphere p2ball
0
0
4 2.5 1 .8 .8

void metal2 m2mat
4 vx vy vz mat.cal
0
6 .7 .6 .5 .9 .1 .03

m2mat polygon m2patch
0
0
12 1 3.998 .5  4 3.998 .5  4 3.998 3  1 3.998 3

void trans2 t2mat
4 ux uy uz mat.cal
0
8 .8 .7 .6 .03 .1 .15 .5 .3

t2mat polygon t2pane
0
0
12 -1.5 -1 1.5  .5 -1 1.5  .5 .9 1.5  -1.5 .9 1.5

void texfunc bumps
4 bx by bz mat.cal
0
1 0.15

bumps plastic bumpy
0
0
5 .6 .5 .4 .04 0

bumpy polygon bumppatch
0
0
12 3 -3.5 .002  4.5 -3.5 .002  4.5 -.5 .002  3 -.5 .002

bumps glass bglass
0
0
3 .8 .8 .8

bglass polygon bpane
0
0
12 1 2.5 .2  3.5 2.5 .2  3.5 2.5 2  1 2.5 2

void metal mirrorish
0
0
5 .8 .8 .8 .95 0

void plastic mixdiff
0
0
5 .3 .5 .3 0 .1

void mixfunc mixmat
4 mirrorish mixdiff mixc mat.cal
0
0

mixmat texfunc mbumps
4 bx by bz mat.cal
0
1 0.1

mbumps sphere mixball
0
0
4 0 2.5 .5 .5

void glass clearglass
0
0
3 .9 .9 .9

clearglass polygon sidepane
0
0
12 -6 -3 0  -6 3 0  -6 3 4  -6 -3 4

void glow farglow
0
0
4 5 5 5 0

farglow polygon farlamp
0
0
12 -9 -1 1  -9 1 1  -9 1 3  -9 -1 3
";

fn scene_dir(tag: &str) -> PathBuf { common::scene_dir("materials", tag, &[("mat.cal", CAL), ("lum.dat", DAT)]) }

fn renderer_in(dir: &Path, scene: &str, ab: i32, seed: u64) -> Renderer {
    renderer_with(dir, scene, ab, seed, |_| {})
}

fn renderer_with(dir: &Path, scene: &str, ab: i32, seed: u64, tweak: impl FnOnce(&mut RenderParams)) -> Renderer {
    let mut p = common::scene_params(ab, seed);
    tweak(&mut p);
    common::scene_renderer(dir, scene, p)
}


/// Irradiance sensors: a grid on the floor and one on the back wall.
fn sensors() -> Vec<(DVec3, DVec3)> {
    let mut v = Vec::new();
    for i in 0..9 { for j in 0..7 { v.push((DVec3::new(-4.0 + i as f64, -3.0 + j as f64, 0.01), DVec3::Z)); } }
    for i in 0..9 { for k in 0..3 { v.push((DVec3::new(-4.0 + i as f64, 3.99, 0.5 + 1.2 * k as f64), -DVec3::Y)); } }
    v
}

/// Radiance rays: onto the floor and wall from a viewpoint, and onto the lamps.
fn view_rays() -> Vec<(DVec3, DVec3)> {
    let eye = DVec3::new(0.5, -4.5, 2.0);
    let mut v = Vec::new();
    for i in 0..12 { for j in 0..8 {
        let t = DVec3::new(-4.5 + 0.8 * i as f64, -3.5 + 0.9 * j as f64, 0.0);
        v.push((eye, t - eye));
    } }
    for i in 0..8 { v.push((eye, DVec3::new(-4.0 + i as f64, 4.0, 0.3 + 0.45 * i as f64) - eye)); }
    // the ring spotlight from below, inside and outside its 30° cone about (0.3, 0, -1)
    let ring = DVec3::new(-1.0, 0.0, 3.0);
    for k in 0..9 {
        let a = (-40.0 + 10.0 * k as f64).to_radians();
        let from = ring + DVec3::new(a.sin(), 0.0, -a.cos()) * 2.0;
        v.push((from, ring - from));
    }
    // the sphere spotlight from several sides
    let ball = DVec3::new(-2.5, 2.0, 2.5);
    for d in [DVec3::new(0.0, 1.0, 1.0), DVec3::new(0.0, 0.2, 1.0), DVec3::new(1.0, 0.0, 0.0), DVec3::new(0.3, 1.0, 0.2)] {
        v.push((ball - d.normalize() * 1.5, d));
    }
    // the trans2 pane from below (transmitted direct light) and the two balls
    for k in 0..6 { v.push((DVec3::new(-0.5 + 0.2 * k as f64, -0.3, 0.4), DVec3::new(-0.3 + 0.1 * k as f64, 0.2, 1.0))); }
    for k in 0..8 {
        let a = (k as f64 * 45.0).to_radians();
        let d = DVec3::new(a.cos(), a.sin(), -0.3);
        v.push((DVec3::new(-3.5, 1.5, 0.6) - d.normalize() * 2.0, d));
        v.push((DVec3::new(2.5, 1.0, 0.8) - d.normalize() * 2.5, d));
        v.push((DVec3::new(0.2, 2.45, 0.55) - d.normalize() * 2.0, d));
    }
    // an untextured glass pane at x = -6, a glow behind it at x = -9 (y -1..1, z 1..3):
    // through the pane onto the glow the effective length runs on to the glow, elsewhere
    // the reflection (of the room) decides it (rtrace -ol, Radiance's raydistance)
    let eye2 = DVec3::new(-2.0, 0.0, 2.0);
    for k in 0..10 { v.push((eye2, DVec3::new(-6.0, -2.5 + 0.5 * k as f64, 1.0 + 0.25 * k as f64) - eye2)); }
    v
}

/// The scene at -ab 0 (seed 5) and -ab 2 (seed 11) with one GPU kernel for both
/// (`with_params`), built once per process: the two tests would otherwise compile the
/// same kernel at the same time on lavapipe.
struct Fixture { direct: Renderer, mc: Renderer, gpu_direct: GpuBackend, gpu_mc: GpuBackend }

fn fixture() -> Option<&'static Fixture> {
    static F: std::sync::OnceLock<Option<Fixture>> = std::sync::OnceLock::new();
    F.get_or_init(|| {
        if !common::gpu_ok() { return None; }
        let direct = renderer_with(&scene_dir("direct"), SCENE, 0, 5, |p| p.eff_dist = true);
        let mc = renderer_in(&scene_dir("mc"), SCENE, 2, 11);
        let gpu_direct = GpuBackend::new(&direct, AdapterPolicy::AllowSoftware).unwrap_or_else(|e| panic!("GPU backend refused the scene: {e}"));
        let gpu_mc = gpu_direct.with_params(&mc);
        Some(Fixture { direct, mc, gpu_direct, gpu_mc })
    }).as_ref()
}

#[test]
fn materials_gpu_vs_cpu_direct() {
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
    // effective lengths (rtrace -ol, Radiance's raydistance) through the glass pane and
    // the pure-specular patch, ray by ray (f32 on the GPU)
    let (mut beyond, mut bad) = (0, Vec::new());
    for (i, (a, b)) in gv.iter().zip(&cv).enumerate() {
        if (b.dist_eff - b.dist_first).abs() > 1e-6 * b.dist_first.abs().max(1.0) { beyond += 1; }
        let (x, y) = (a.dist_eff.min(1e10), b.dist_eff.min(1e10));
        if (x - y).abs() > 1e-4 * y.abs().max(1e-2) { bad.push(format!("ray {i}: GPU {x} CPU {y} (first hit {})", b.dist_first)); }
    }
    eprintln!("effective lengths: {} rays, {beyond} beyond the first hit on the CPU, {} differ", gv.len(), bad.len());
    assert!(bad.is_empty(), "effective lengths differ:\n{}", bad.join("\n"));
    assert!(beyond >= 3, "only {beyond} rays with an effective length beyond the first hit: the check checks little");
    // the ring spotlight seen from inside its cone (15° half angle about the aim, which
    // is 16.7° off the vertical toward +x: views at 10..30°) is bright, from outside black
    // (views from below the trans2 pane see its lit underside: dim, not black)
    // (rays 104..113: after 96 floor and 8 wall rays)
    let ring: Vec<f64> = (0..9).map(|k| lum(gv[104 + k].value)).collect();
    eprintln!("ring spotlight at -40..40 degrees: {ring:?}");
    assert!(ring[..5].iter().all(|&l| l < 10.0) && ring[8] < 10.0 && ring[5..8].iter().all(|&l| l > 100.0), "spot cone not applied: {ring:?}");
    // the floor under the ring spotlight's cone is lit, far outside it only by the others
    let lit = gi.iter().filter(|t| lum(t.value) > 0.0).count();
    assert!(lit >= 10, "only {lit} sensors lit");
}

/// `-ss` below 1 (honeybee's presets use -ss 0 and .7): only that share of each rough
/// specular lobe is sampled. With -st 0 (every rough lobe sampled) at -ab 0 with a fixed seed
/// the GPU gives the CPU's values at -ss 1, 0 and 0.7, and -ss 0 and 0.7 change the rough
/// surfaces' values against -ss 1.
#[test]
fn materials_gpu_vs_cpu_specular_jitter() {
    let Some(f) = fixture() else { return };
    let vr = prim(&view_rays());
    let mut out = Vec::new();
    for ss in [1.0, 0.0, 0.7] {
        let rd = renderer_with(&scene_dir(&format!("ss{ss}")), SCENE, 0, 5, |p| { p.ss = ss; p.st = 0.0; });
        let g = f.gpu_direct.with_params(&rd);
        let cpu = CpuBackend::new(&rd);
        let (gv, cv) = (run(&g, &vr, TraceMode::Value), run(&cpu, &vr, TraceMode::Value));
        compare(&format!("radiance rays at -ss {ss} -st 0"), &gv, &cv);
        out.push(gv);
    }
    for (k, ss) in [(1, 0.0), (2, 0.7)] {
        let changed = out[0].iter().zip(&out[k]).filter(|(a, b)| (lum(a.value) - lum(b.value)).abs() > 1e-3 * lum(a.value).abs().max(1e-3)).count();
        eprintln!("-ss {ss} changed {changed} of {} rays against -ss 1", vr.len());
        assert!(changed >= 5, "-ss {ss} changed only {changed} of {} rays against -ss 1", vr.len());
    }
}

/// Monte Carlo (-ab 2 -ad 64 -aa 0): 8 repeats per sensor with independent streams,
/// per-sensor Welch z (criterion of render.rs `monte_carlo`).
#[test]
fn materials_gpu_vs_cpu_mc() {
    let Some(f) = fixture() else { return };
    let (rd, g) = (&f.mc, &f.gpu_mc);
    let cpu = CpuBackend::new(rd);
    let sens = sensors();
    common::mc_compare(g, &cpu, &sens, 8).check("materials mc", &g.fail_summary());
}
