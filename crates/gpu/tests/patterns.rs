//! The modifier chain on the GPU (patterns.wgsl `pat_chain`), brighttext/colortext,
//! colorpict and recursive pattern functions vs the CPU, on a small scene written
//! here (one kernel compile for all of it).
//!
//! Scene (`SCENE`, z up): a room lit by a light sphere whose light is modified by a
//! brightfunc and a colorfunc (the `srcvalue` site), with
//! * floor F1: two patterns after the material (a colorfunc of bands over a brightfunc
//!   checker; weave.cal's `f_weave`, 12 KB of inlined WGSL, is left to office_classic,
//!   to keep this kernel's compile short);
//! * floor F2: a colorfunc and a texfunc before a plastic, a brightfunc after it
//!   (`rayshade`'s walk, then `raytexture`'s);
//! * floor F3: a colorpict of a picture written by the test (picture.cal, clip_r/g/b)
//!   under `-s 3`;
//! * the back wall: a brighttext of two lines from a text file (helvet.fnt) under a
//!   colorfunc;
//! * the side wall: a colorpict with the test's own filters (three-argument red and
//!   blue, a one-argument green) over a colortext with spacing;
//! * a glass pane (colorfunc and brightfunc after the glass) above some floor sensors
//!   (the shadow chain's patterns);
//! * a patch whose brightfunc recurses 60 calls deep on half of it (past the levels the
//!   cal compiler inlines plus the `pack::PAT_RECURSION` levels of generated calls), at
//!   most 3 on the other half.
//!
//! Checks: at -ab 0 with a fixed seed the GPU gives the CPU's values to 1e-4 relative
//! (irradiance sensors, radiance rays onto every surface and the lamp); on the CPU the
//! same rays differ from a scene with every pattern replaced by a neutral one (so the
//! patterns are applied, not ignored); rays onto the deep half of the patch fail with
//! `FAIL_RECURSION` (code 8), the other half matches the CPU.

mod common;
use common::{compare_rays as compare, prim, run};
use candela_gpu::{AdapterPolicy, GpuBackend};
use candela_render::{CpuBackend, Renderer, TraceMode, Traced};
use glam::DVec3;
use std::path::{Path, PathBuf};

const CAL: &str = "\
{ pat.cal: patterns for crates/gpu/tests/patterns.rs }
one = 1; zero = 0;
cband = floor(Px * 1.3);
cr = 0.6 + 0.3 * sin(cband); cg = 0.7; cb = 0.5 + 0.4 * cos(Py * 2);
grain = 0.7 + 0.3 * sin(Px * 9 + Py * 3);
checker = if(frac(Px / arg(1)) - 0.5, if(frac(Py / arg(1)) - 0.5, 1, 0.4), if(frac(Py / arg(1)) - 0.5, 0.4, 1));
bx = arg(1) * sin(Px * 6); by = arg(1) * cos(Py * 4); bz = 0;
tintr = 1; tintg = 0.8 + 0.2 * Nz; tintb = 0.6 + 0.1 * Px;
lampb = 0.6 + 0.4 * Dz * Dz;
lampr = 1; lampg = 0.9; lampb2 = 0.7 + 0.3 * if(Dx, 1, 0);
rec(n) = if(n - 0.5, 0.9 * rec(n - 1) + 0.1, 1);
deep = rec(if(Py - 0.5, 60, floor(Py * 2 + 3)));
picu2 = Py; picv2 = Pz;
rfilt(r, g, b) = 0.7 * r + 0.3 * b;
gfilt(g) = 0.9 * g;
bfilt(r, g, b) = 0.5 * g + 0.5 * b;
";

const TEXT: &str = "GPU Text\nline two 42\n";

/// Pattern definitions (name, definition); `plain` replaces each by a neutral one.
const PATS: &[(&str, &str)] = &[
    ("cstripes", "void colorfunc cstripes\n4 cr cg cb pat.cal\n0\n0\n"),
    ("weaved", "cstripes brightfunc weaved\n2 checker pat.cal\n0\n1 0.5\n"),
    ("grain", "void brightfunc grain\n2 grain pat.cal\n0\n0\n"),
    ("bump", "woodmat texfunc bump\n4 bx by bz pat.cal\n0\n1 0.15\n"),
    ("tint", "bump colorfunc tint\n4 tintr tintg tintb pat.cal\n0\n0\n"),
    ("pic", "void colorpict pic\n9 clip_r clip_g clip_b test.hdr picture.cal pic_u pic_v -s 3\n0\n0\n"),
    ("label", "void brighttext label\n2 helvet.fnt label.txt\n0\n11 -3.5 3 2.5  0.4 0 0  0 0 -0.6  1 0.2\n"),
    ("wallc", "label colorfunc wallc\n4 cr cg cb pat.cal\n0\n0\n"),
    ("ctext", "void colortext ctext\n5 helvet.fnt . Hello GPU 7\n0\n16 -4 -2 2.2  0 0.35 0  0 0 -0.5  1 .3 .3  .2 .2 .9  0.1\n"),
    ("pic2", "ctext colorpict pic2\n13 rfilt gfilt bfilt test.hdr pat.cal picu2 picv2 -s 3 -t 0 -2.5 0.5\n0\n0\n"),
    ("gtint", "void colorfunc gtint\n4 tintr tintg tintb pat.cal\n0\n0\n"),
    ("gb", "gtint brightfunc gb\n2 grain pat.cal\n0\n0\n"),
    ("lampbr", "void brightfunc lampbr\n2 lampb pat.cal\n0\n0\n"),
    ("lampc", "lampbr colorfunc lampc\n4 lampr lampg lampb2 pat.cal\n0\n0\n"),
];

const SCENE: &str = "
{cstripes}
{weaved}
weaved plastic floormat
0
0
5 .8 .8 .8 0 0

floormat polygon f1
0
0
12 -4 -3 0  0 -3 0  0 3 0  -4 3 0

{grain}
grain plastic woodmat
0
0
5 .6 .4 .3 .04 .05

{bump}
{tint}
tint polygon f2
0
0
12 0 -3 0  4 -3 0  4 0 0  0 0 0

{pic}
pic plastic picmat
0
0
5 .9 .9 .9 0 0

picmat polygon f3
0
0
12 0 0 0  4 0 0  4 3 0  0 3 0

{label}
{wallc}
wallc plastic wallmat
0
0
5 .8 .8 .8 0 0

wallmat polygon backwall
0
0
12 -4 3 0  4 3 0  4 3 3  -4 3 3

{ctext}
{pic2}
pic2 plastic sidemat
0
0
5 .8 .8 .8 0 0

sidemat polygon sidewall
0
0
12 -4 -3 0  -4 3 0  -4 3 3  -4 -3 3

{gtint}
{gb}
gb glass panemat
0
0
3 .8 .9 .8

panemat polygon pane
0
0
12 -3 -2 2  -1 -2 2  -1 0 2  -3 0 2

void brightfunc deep
2 deep pat.cal
0
0

deep plastic deepmat
0
0
5 .5 .5 .5 0 0

deepmat polygon deepwall
0
0
12 3.9 -1 0.5  3.9 1 0.5  3.9 1 1.5  3.9 -1 1.5

{lampbr}
{lampc}
lampc light lampmat
0
0
3 20 20 20

lampmat sphere lamp
0
0
4 0.5 0 2.7 0.3
";

/// The scene with its patterns, or (`plain`) with each replaced by a neutral one
/// of the same name and modifier (brightfunc `one`; texfunc `zero zero zero`).
fn scene(plain: bool) -> String {
    let mut s = SCENE.to_string();
    for (name, def) in PATS {
        let d = if plain {
            let m = def.split_whitespace().next().unwrap();
            if def.contains(" texfunc ") { format!("{m} texfunc {name}\n4 zero zero zero pat.cal\n0\n0\n") }
            else { format!("{m} brightfunc {name}\n2 one pat.cal\n0\n0\n") }
        } else {
            def.to_string()
        };
        s = s.replace(&format!("{{{name}}}"), &d);
    }
    assert!(!s.contains('{'), "placeholder left");
    s
}

/// An 8 x 6 picture with smoothly varying colours (top row first).
fn picture(path: &Path) {
    let (w, h) = (8usize, 6usize);
    let mut px = Vec::new();
    for y in 0..h { for x in 0..w {
        let (xf, yf) = (x as f32, (h - 1 - y) as f32);
        px.push([0.2 + 0.1 * xf, 0.3 + 0.12 * yf, 0.5 + 0.05 * ((x * y) % 5) as f32]);
    } }
    let f = std::fs::File::create(path).unwrap();
    candela_io::picture::write_picture(f, &[], w, h, &px, false).unwrap();
}

fn scene_dir(tag: &str) -> PathBuf {
    let dir = common::scene_dir("patterns", tag, &[("pat.cal", CAL), ("label.txt", TEXT)]);
    picture(&dir.join("test.hdr"));
    dir
}

fn renderer_in(dir: &Path, scene: &str) -> Renderer { common::scene_renderer(dir, scene, common::scene_params(0, 5)) }


/// How many rays of `a` differ from `b` by more than 1% (the patterns change them).
fn changed(a: &[Traced], b: &[Traced]) -> usize {
    a.iter().zip(b).filter(|(a, b)| (a.value - b.value).abs().max_element() > 0.01 * b.value.abs().max_element().max(1e-9)).count()
}

/// Irradiance sensors: the floor (under the pane too), the back and the side wall.
fn sensors() -> Vec<(DVec3, DVec3)> {
    let mut v = Vec::new();
    for i in 0..8 { for j in 0..6 { v.push((DVec3::new(-3.7 + i as f64, -2.6 + j as f64, 0.01), DVec3::Z)); } }
    for i in 0..8 { v.push((DVec3::new(-3.7 + i as f64, 2.99, 1.2), -DVec3::Y)); }
    for j in 0..6 { v.push((DVec3::new(-3.99, -2.5 + j as f64, 1.5), DVec3::X)); }
    v
}

/// Radiance rays, in groups (name, rays).
fn view_rays() -> Vec<(&'static str, Vec<(DVec3, DVec3)>)> {
    let eye = DVec3::new(0.3, -2.7, 2.6);
    let mid = DVec3::new(0.2, -0.4, 1.4);
    let to = |e: DVec3, t: DVec3| (e, t - e);
    let mut g = Vec::new();
    let mut f1 = Vec::new();
    let mut f2 = Vec::new();
    let mut f3 = Vec::new();
    for i in 0..20 { for j in 0..14 {
        let t = DVec3::new(-3.93 + 0.41 * i as f64, -2.93 + 0.42 * j as f64, 0.0);
        let r = to(eye, t);
        if t.x < 0.0 { f1.push(r) } else if t.y < 0.0 { f2.push(r) } else { f3.push(r) }
    } }
    g.push(("floor F1 (colorfunc, brightfunc)", f1));
    g.push(("floor F2 (colorfunc, texfunc, brightfunc)", f2));
    g.push(("floor F3 (colorpict)", f3));
    let mut wall = Vec::new();
    for i in 0..36 { for k in 0..10 { wall.push(to(mid, DVec3::new(-3.6 + 0.115 * i as f64, 3.0, 2.55 - 0.13 * k as f64))); } }
    g.push(("back wall (brighttext, colorfunc)", wall));
    let mut side = Vec::new();
    for j in 0..30 { for k in 0..6 { side.push(to(mid, DVec3::new(-4.0, -2.1 + 0.09 * j as f64, 2.25 - 0.19 * k as f64))); } }
    g.push(("side wall (colorpict, colortext)", side));
    let mut pane = Vec::new();
    for i in 0..6 { for j in 0..5 { pane.push(to(DVec3::new(-1.5, -2.5, 3.0), DVec3::new(-2.9 + 0.35 * i as f64, -1.9 + 0.35 * j as f64, 2.0))); } }
    for i in 0..4 { pane.push(to(DVec3::new(-2.0 + 0.2 * i as f64, -1.0, 0.2), DVec3::new(0.5, 0.0, 2.7))); }
    g.push(("glass pane (brightfunc, colorfunc)", pane));
    let lamp = DVec3::new(0.5, 0.0, 2.7);
    let mut l = Vec::new();
    for k in 0..8 {
        let a = (k as f64 * 45.0).to_radians();
        let d = DVec3::new(a.cos(), a.sin(), -0.2 - 0.1 * k as f64);
        l.push((lamp - d.normalize() * 1.5, d));
    }
    g.push(("lamp (brightfunc, colorfunc)", l));
    g
}

/// Rays onto the deep patch at y (past the unrolled depth where y > 0.5).
fn deep_rays() -> Vec<(f64, (DVec3, DVec3))> {
    let e = DVec3::new(1.0, 0.0, 1.0);
    [-0.9, -0.7, -0.4, -0.1, 0.2, 0.4, 0.6, 0.75, 0.9].iter().map(|&y| (y, (e, DVec3::new(3.9, y, 1.0) - e))).collect()
}

#[test]
fn patterns_gpu_vs_cpu_direct() {
    let t0 = std::time::Instant::now();
    if !common::gpu_ok() { return; }
    let rd = renderer_in(&scene_dir("pat"), &scene(false));
    let plain = renderer_in(&scene_dir("plain"), &scene(true));
    let g = GpuBackend::new(&rd, AdapterPolicy::AllowSoftware).unwrap_or_else(|e| panic!("GPU backend refused the scene: {e}"));
    let cpu = CpuBackend::new(&rd);
    let cpu_plain = CpuBackend::new(&plain);
    let sr = prim(&sensors());
    let gi = run(&g, &sr, TraceMode::IrradianceAtOrigin);
    eprintln!("kernel compile + first batch {:.1}s", t0.elapsed().as_secs_f64());
    let ci = run(&cpu, &sr, TraceMode::IrradianceAtOrigin);
    compare("irradiance sensors", &gi, &ci);
    let pi = run(&cpu_plain, &sr, TraceMode::IrradianceAtOrigin);
    let ch = changed(&ci, &pi);
    eprintln!("irradiance sensors changed by the patterns (lamp, pane): {ch} of {}", ci.len());
    assert!(ch >= 20, "the lamp's and the pane's patterns change only {ch} sensors");
    for (name, rays) in view_rays() {
        let pr = prim(&rays);
        let (gv, cv) = (run(&g, &pr, TraceMode::Value), run(&cpu, &pr, TraceMode::Value));
        compare(name, &gv, &cv);
        let pv = run(&cpu_plain, &pr, TraceMode::Value);
        let ch = changed(&cv, &pv);
        eprintln!("{name}: {ch} of {} rays changed by the patterns", cv.len());
        assert!(ch * 2 >= cv.len(), "{name}: the patterns change only {ch} of {} rays", cv.len());
        if name.starts_with("back wall") || name.starts_with("side wall") {
            // the text: both foreground and background seen (values by a factor of 1/0.2 or
            // the colortext's colours apart at neighbouring points)
            let lum: Vec<f64> = cv.iter().map(|t| t.value.element_sum()).collect();
            let lo = lum.iter().cloned().fold(f64::MAX, f64::min);
            let hi = lum.iter().cloned().fold(0.0, f64::max);
            eprintln!("{name}: value sums {lo:.4} .. {hi:.4}");
            assert!(hi > 2.0 * lo, "{name}: no text contrast ({lo} .. {hi})");
        }
    }
    // past the unrolled recursion depth the ray fails (code 8); before it, the CPU's value
    let dr = deep_rays();
    let pr = prim(&dr.iter().map(|x| x.1).collect::<Vec<_>>());
    let before = g.fail_counts()[8];
    let (gv, cv) = (run(&g, &pr, TraceMode::Value), run(&cpu, &pr, TraceMode::Value));
    for (k, &(y, _)) in dr.iter().enumerate() {
        if y > 0.5 {
            assert!(gv[k].failed, "deep patch at y {y}: recursion past the GPU's depth did not fail the ray");
        } else {
            assert!(!gv[k].failed, "deep patch at y {y}: ray failed");
            let r = (gv[k].value - cv[k].value).abs().max_element() / cv[k].value.abs().max_element();
            assert!(r <= 1e-4, "deep patch at y {y}: GPU {:?} vs CPU {:?}", gv[k].value, cv[k].value);
        }
    }
    let nfail = g.fail_counts()[8] - before;
    eprintln!("deep patch: {nfail} rays failed with FAIL_RECURSION ({})", g.fail_summary());
    assert_eq!(nfail as usize, dr.iter().filter(|x| x.0 > 0.5).count());
    eprintln!("patterns_gpu_vs_cpu_direct: {:.1}s", t0.elapsed().as_secs_f64());
}
