//! Function-file patterns on the GPU (generated WGSL, candela_cal::wgsl) vs the CPU.
//!
//! A small scene written here with its own `stripes.cal`:
//! * a floor of plastic modified by a `colorfunc` of stripes in Px with a
//!   `floor`/`select` band index and an `if` on Py, under a `-rz 20 -s 1.5` transform;
//! * a glass pane with the same colorfunc between the lamp and some sensors (shadow rays
//!   through a patterned material);
//! * a spherical `light` modified by a `brightfunc` of Dx/Dy/Dz and arg(1..3);
//! * a sky: `glow` + `source` modified by a `brightfunc` of Dx/Dz under `-rz 30`
//!   (the miss path and distant-source potentials).
//!
//! At -ab 0 with a fixed seed the GPU must give the CPU's values to 1e-4 relative
//! (irradiance sensors with -I and radiance rays onto the floor, the lamp and the sky),
//! the values must follow the patterns (lamp and sky radiance equal the
//! functions' values computed here in f64; floor colours change across the stripes),
//! and a function the generator refuses (recursion) must be refused by the GPU
//! backend with a message naming the modifier, the function and the file.

mod common;
use common::{prim, run};
use candela_gpu::{AdapterPolicy, GpuBackend};
use candela_render::{CpuBackend, RenderParams, Renderer, TraceMode, Traced};
use candela_scene::RayPath;
use glam::DVec3;
use std::path::PathBuf;

const CAL: &str = "\
{ stripes.cal: test patterns for crates/gpu/tests/calpat.rs }
band = floor(Px / arg(1));
m3(b) = b - 3 * floor(b / 3);
sel = m3(band) + 1;
red = select(sel, 0.9, 0.2, 0.5);
grn = select(sel, 0.3, 0.8, 0.5);
blu = if(Py - arg(2), 0.7, 0.1);
dirbr = arg(1) + arg(2) * Dz * Dz + arg(3) * if(Dx, Dx, -Dy);
skybr2 = arg(1) + arg(2) * if(Dx, Dx, 0) + if(Dz, Dz, 0);
fact(n) = if(n - 1, n * fact(n - 1), 1);
recpat = fact(floor(Px) + 3) / 6;
chk = 1 + 0.01*T + 0.2*Nz + 0.05*Rdot + 0.1*S + 0.01*Tx + 0.02*Ty + 0.03*Tz + 0.1*Ix + 0.05*Jy + 0.07*Kz
    + 0.04*Iy + 0.03*Kx + 0.01*Ts + 0.02*Dx + 0.01*Py;
";

const SCENE: &str = "
void colorfunc stripes
8 red grn blu stripes.cal -rz 20 -s 1.5
0
2 0.5 1.0

stripes plastic floormat
0
0
5 0.8 0.8 0.8 0 0

floormat polygon floor
0
0
12 -5 -5 0  5 -5 0  5 5 0  -5 5 0

stripes glass panemat
0
0
3 0.9 0.9 0.9

panemat polygon pane
0
0
12 0.5 -3 1  3.5 -3 1  3.5 -0.8 1  0.5 -0.8 1

void brightfunc lampbr
2 dirbr stripes.cal
0
3 0.6 0.8 0.3

lampbr light lamp
0
0
3 10 10 10

lamp sphere bulb
0
0
4 0.3 -0.2 3 0.25

void brightfunc skyf
4 skybr2 stripes.cal -rz 30
0
2 1 2

skyf glow skyglow
0
0
4 0.5 0.6 0.8 0

skyglow source sky
0
0
4 0 0 1 180
";

const RECURSIVE: &str = "
void brightfunc recb
2 recpat stripes.cal
0
0

recb plastic recmat
0
0
5 0.5 0.5 0.5 0 0

recmat polygon recfloor
0
0
12 -1 -1 0  1 -1 0  1 1 0  -1 1 0

void light sun
0
0
3 1 1 1

sun source sunsrc
0
0
4 0 0 1 1
";

/// The instanced octree of [`INSTANCED`] (`oconv -f`): a floor whose plastic is
/// modified by `chk` (every channel) under `-rx 20 -s 0.7 -t 0.1 0.2 0.3`.
const INNER: &str = "
void brightfunc chb
10 chk stripes.cal -rx 20 -s 0.7 -t 0.1 0.2 0.3
0
0

chb plastic floormat
0
0
5 0.8 0.8 0.8 0 0

floormat polygon floor
0
0
12 -5 -5 0  5 -5 0  5 5 0  -5 5 0
";

/// The floor of [`INNER`] instanced under `-rz 30 -s 1.2 -t 1 0.5 0.2`, a lamp modified by
/// `chk` under `-rz 50` (source potentials), a plain wall.
const INSTANCED: &str = "
void instance inst
9 inner.oct -rz 30 -s 1.2 -t 1 0.5 0.2
0
0

void brightfunc lchk
4 chk stripes.cal -rz 50
0
0

lchk light lamp
0
0
3 10 10 10

lamp sphere bulb
0
0
4 0.3 -0.2 3 0.25

void plastic grey
0
0
5 .5 .5 .5 0 0

grey polygon wall
0
0
12 -5 4 0  5 4 0  5 4 4  -5 4 4
";

fn scene_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("candela-calpat-{}-{tag}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("stripes.cal"), CAL).unwrap();
    dir
}

/// Write the scene and stripes.cal into a fresh directory; a renderer for it.
fn renderer(tag: &str, scene: &str) -> Renderer { renderer_in(&scene_dir(tag), scene) }

/// A renderer for `scene` written into `dir`.
fn renderer_in(dir: &std::path::Path, scene: &str) -> Renderer {
    let file = dir.join("scene.rad");
    std::fs::write(&file, scene).unwrap();
    let radlib = common::corpus().join("radlib");
    let raypath = RayPath::parse(&format!("{}:{}", dir.display(), radlib.display()));
    let s = candela_scene::load_scene(&[file.display().to_string()]).expect("scene");
    let w = candela_geom::World::build(s, &raypath).expect("world");
    let mut p = RenderParams::rtrace();
    p.ab = 0; p.aa = 0.0; p.seed = 5; p.nproc = 1;
    Renderer::new(w, p, &raypath).expect("renderer")
}

/// Stripe function-space coordinates of a floor point (the inverse of `-rz 20 -s 1.5`).
fn stripe_space(x: f64, y: f64) -> (f64, f64) {
    let (s, c) = 20f64.to_radians().sin_cos();
    ((x * c + y * s) / 1.5, (-x * s + y * c) / 1.5)
}

/// Floor points well inside a stripe (band edges and the Py = 1 edge avoided: f32 vs f64).
fn floor_points() -> Vec<(f64, f64, usize)> {
    let mut v = Vec::new();
    for &y in &[0.3, 2.4] {
        for k in 0..40 {
            let x = -3.0 + 0.15 * k as f64;
            let (fx, fy) = stripe_space(x, y);
            let t = fx / 0.5;
            let fr = t - t.floor();
            // (x = 0.3: below the lamp's centre, where dirbr's if(Dx, ..) jumps)
            if !(0.2..=0.8).contains(&fr) || (fy - 1.0).abs() < 0.1 || (x - 0.3).abs() < 0.05 { continue; }
            let b = t.floor();
            let sel = (b - 3.0 * (b / 3.0).floor()) as usize + 1;
            v.push((x, y, sel));
        }
    }
    v
}

fn rel(a: DVec3, b: DVec3) -> f64 {
    let d = (a - b).abs().max_element();
    d / b.abs().max_element().max(1e-9)
}

fn compare(what: &str, g: &[Traced], c: &[Traced]) {
    assert_eq!(g.len(), c.len());
    let mut worst = 0f64;
    for (i, (g, c)) in g.iter().zip(c).enumerate() {
        assert!(!g.failed, "{what} ray {i}: GPU ray failed");
        let r = rel(g.value, c.value);
        worst = worst.max(r);
        assert!(r <= 1e-4, "{what} ray {i}: GPU {:?} vs CPU {:?} (rel {r:.2e})", g.value, c.value);
    }
    eprintln!("{what}: {} rays, worst relative difference {worst:.2e}", g.len());
}

fn gpu(rd: &Renderer) -> Option<GpuBackend> {
    if !common::gpu_ok() { return None; }
    Some(GpuBackend::new(rd, AdapterPolicy::AllowSoftware).unwrap_or_else(|e| panic!("GPU backend refused the pattern scene: {e}")))
}

#[test]
fn calpat_gpu_vs_cpu() {
    let rd = renderer("main", SCENE);
    let Some(g) = gpu(&rd) else { return };
    let cpu = CpuBackend::new(&rd);

    // irradiance sensors on the floor (-I): the lamp's brightfunc (sensors kept off x = 0.3,
    // below the lamp's centre, where Dx = 0 and dirbr's if() jumps)
    let sensors: Vec<(DVec3, DVec3)> = (0..12).map(|k| (DVec3::new(-2.65 + 0.5 * k as f64, 0.3 - 0.2 * k as f64, 0.01), DVec3::Z)).collect();
    let sr = prim(&sensors);
    let (gi, ci) = (run(&g, &sr, TraceMode::IrradianceAtOrigin), run(&cpu, &sr, TraceMode::IrradianceAtOrigin));
    compare("irradiance sensors", &gi, &ci);
    assert!(ci.iter().all(|t| t.value.x > 0.0), "sensors see no light");
    // the lamp is grey: colour comes only through the striped glass pane
    let tinted = gi.iter().filter(|t| (t.value.x / t.value.y - 1.0).abs() > 0.05).count();
    assert!(tinted >= 2, "only {tinted} sensors see the lamp through the striped pane");

    // radiance of the floor seen from above: the colorfunc
    let pts = floor_points();
    assert!(pts.iter().any(|p| p.2 == 1) && pts.iter().any(|p| p.2 == 2) && pts.iter().any(|p| p.2 == 3));
    let fr = prim(&pts.iter().map(|&(x, y, _)| (DVec3::new(x, y, 2.5), -DVec3::Z)).collect::<Vec<_>>());
    let (gf, cf) = (run(&g, &fr, TraceMode::Value), run(&cpu, &fr, TraceMode::Value));
    compare("floor radiance", &gf, &cf);
    // the stripes matter: plastic with spec 0 and -ab 0 gives L = 0.8 * pcol * E / pi,
    // E from a -I sensor at the same point: the colour of every stripe comes back
    let er = prim(&pts.iter().map(|&(x, y, _)| (DVec3::new(x, y, 1e-4), DVec3::Z)).collect::<Vec<_>>());
    let (ge, ce) = (run(&g, &er, TraceMode::IrradianceAtOrigin), run(&cpu, &er, TraceMode::IrradianceAtOrigin));
    compare("floor irradiance", &ge, &ce);
    let (reds, grns) = ([0.9, 0.2, 0.5], [0.3, 0.8, 0.5]);
    let mut seen = std::collections::HashSet::new();
    for ((&(x, y, sel), l), e) in pts.iter().zip(&gf).zip(&ge) {
        let blu = if stripe_space(x, y).1 > 1.0 { 0.7 } else { 0.1 };
        let pc = DVec3::new(reds[sel - 1], grns[sel - 1], blu);
        let got = l.value / e.value * std::f64::consts::PI / 0.8;
        assert!(rel(got, pc) < 2e-3, "floor at ({x}, {y}), stripe {sel}: pattern colour {got:?}, want {pc:?}");
        seen.insert((sel, (blu * 10.0) as i32));
    }
    assert!(seen.len() >= 5, "too few distinct stripe colours sampled: {seen:?}");
    eprintln!("floor: {} points, {} distinct pattern colours, each within 2e-3", pts.len(), seen.len());

    // the lamp seen from several directions: 10 * dirbr(D)
    let lamp = DVec3::new(0.3, -0.2, 3.0);
    // (away from Dx = 0, where dirbr's if() jumps)
    let dirs = [DVec3::new(-1.0, 0.0, 0.0), DVec3::new(-0.1, 1.0, 0.0), DVec3::new(0.6, -0.8, 0.0), DVec3::new(-0.1, -1.0, 0.1),
        DVec3::new(1.0, 0.2, -0.7), DVec3::new(-0.3, 0.4, -1.0)];
    let lr = prim(&dirs.iter().map(|&d| (lamp - d.normalize() * 2.0, d)).collect::<Vec<_>>());
    let (gl, cl) = (run(&g, &lr, TraceMode::Value), run(&cpu, &lr, TraceMode::Value));
    compare("lamp radiance", &gl, &cl);
    for (d, t) in dirs.iter().zip(&gl) {
        let d = d.normalize();
        let want = 10.0 * (0.6 + 0.8 * d.z * d.z + 0.3 * if d.x > 0.0 { d.x } else { -d.y });
        assert!((t.value.x / want - 1.0).abs() < 1e-4, "lamp in direction {d:?}: {} want {want}", t.value.x);
    }

    // the sky (miss path): glow colour * skybr2 of D rotated by -30 degrees about z
    let sdirs = [DVec3::new(0.0, 0.0, 1.0), DVec3::new(0.8, 0.1, 0.5), DVec3::new(-0.7, 0.3, 0.4), DVec3::new(0.2, 0.9, 0.3),
        DVec3::new(0.5, -0.8, 0.2), DVec3::new(-0.2, -0.9, 0.6)];
    let orgs: Vec<(DVec3, DVec3)> = sdirs.iter().map(|&d| (DVec3::new(-3.5, 3.5, 1.0), d)).collect();
    let kr = prim(&orgs);
    let (gk, ck) = (run(&g, &kr, TraceMode::Value), run(&cpu, &kr, TraceMode::Value));
    compare("sky radiance", &gk, &ck);
    let (s, c) = 30f64.to_radians().sin_cos();
    for (d, t) in sdirs.iter().zip(&gk) {
        let d = d.normalize();
        let fx = d.x * c + d.y * s;
        let want = 0.5 * (1.0 + 2.0 * fx.max(0.0) + d.z.max(0.0));
        assert!(t.dist_first > 1e9, "sky ray {d:?} hit something");
        assert!((t.value.x / want - 1.0).abs() < 1e-4, "sky in direction {d:?}: {} want {want}", t.value.x);
    }
}

#[test]
fn calpat_recursion_unrolled() {
    let rd = renderer("rec", RECURSIVE);
    // recursion the cal compiler cannot unroll is unrolled to pack::PAT_RECURSION levels;
    // a deeper call marks the ray failed (FAIL_RECURSION) instead of giving a value the
    // CPU would not compute (checked on the GPU in tests/patterns.rs)
    let pk = candela_gpu::pack::pack_render(&rd).expect("a recursive pattern function is packed");
    assert!(pk.calpat.contains("CAL_EDEPTH: recursion deeper"), "no depth check in the generated code");
    let src = candela_gpu::shader::generate(&pk, &candela_gpu::shader::KernelOpts::default());
    assert!(src.contains("set_fail(FAIL_RECURSION)"), "the kernel does not fail rays past the depth");
}

/// Radiance's oconv (PATH, or the pyradiance install named in /work/radenv.sh).
fn oconv() -> Option<PathBuf> {
    let mut dirs: Vec<PathBuf> = std::env::var("PATH").unwrap_or_default().split(':').map(PathBuf::from).collect();
    if let Ok(env) = std::fs::read_to_string("/work/radenv.sh") {
        for part in env.split_whitespace() {
            if let Some(p) = part.strip_prefix("PATH=") { dirs.extend(p.split(':').map(PathBuf::from)); }
        }
    }
    dirs.into_iter().map(|d| d.join("oconv")).find(|p| p.is_file())
}

/// Patterns inside an instance (the instance's inverse transform, then the
/// pattern's) and on a light source, with every channel of func.rs: GPU vs CPU
/// at -ab 0 within 1e-4, and the pattern changes the values.
#[test]
fn calpat_instance_all_channels() {
    // ~105 s of lavapipe kernel compile with a cold shader cache: not in the default set
    if !common::gate("calpat_instance_all_channels", true) { return; }
    let Some(oc) = oconv() else { eprintln!("skipped: no oconv"); println!("skipped: no oconv"); return; };
    if !common::gpu_ok() { return; }
    let build = |tag: &str, chk_one: bool| {
        let dir = scene_dir(tag);
        if chk_one {
            std::fs::write(dir.join("stripes.cal"), CAL.replace("chk = 1 + 0.01*T", "chk = 1 + 0*T")).unwrap();
        }
        std::fs::write(dir.join("inner.rad"), INNER).unwrap();
        let oct = std::process::Command::new(&oc).arg("-f").arg("inner.rad").current_dir(&dir).output().expect("oconv");
        assert!(oct.status.success(), "oconv: {}", String::from_utf8_lossy(&oct.stderr));
        std::fs::write(dir.join("inner.oct"), oct.stdout).unwrap();
        renderer_in(&dir, INSTANCED)
    };
    let rd = build("inst", false);
    let g = gpu(&rd).unwrap();
    let cpu = CpuBackend::new(&rd);
    let mut rng = candela_render::rng::Rng::for_ray(3, 0);
    let mut rays = Vec::new();
    for _ in 0..30 { rays.push((DVec3::new(6.0 * rng.f64() - 3.0, 6.0 * rng.f64() - 3.0, 2.5), -DVec3::Z)); }
    for _ in 0..10 { rays.push((DVec3::new(6.0 * rng.f64() - 3.0, 0.0, 1.5), DVec3::new(0.0, 1.0, 0.1))); }
    let pr = prim(&rays);
    let (gv, cv) = (run(&g, &pr, TraceMode::Value), run(&cpu, &pr, TraceMode::Value));
    compare("instance + lamp, all channels", &gv, &cv);
    // the same scene with the channel terms multiplied by 0 (chk = 1 + 0*T + ... is not 1:
    // only the T term goes; enough to see that the pattern's value reaches the result)
    let rd1 = build("inst1", true);
    let c1 = run(&CpuBackend::new(&rd1), &pr, TraceMode::Value);
    let moved = cv.iter().zip(&c1).filter(|(a, b)| rel(a.value, b.value) > 1e-3).count();
    assert!(moved >= 30, "the T term changed only {moved} of {} values", cv.len());
}
