//! The GPU's BRDF-function materials (plasfunc, metfunc, transfunc, plasdata:
//! m_brdf.rs `m_brdf2`) and mixtext (p_text.rs) vs the CPU, on a small scene written
//! here (one kernel compile for both tests).
//!
//! Scene (`SCENE`): a plastic floor lit by a polygon light, a sphere light and a
//! distant source; a plasfunc sphere (aniso.cal's `absdf`: Idx/Ldx of rayinit.cal,
//! arg(AC-..)), a plasfunc wall whose function reads CrP, RdotP, NxP, the solid angle
//! and a real argument, a metfunc sphere with `absdf` under `-rz 30`, a transfunc pane
//! (the transmitted direct light seen from below), a plasdata wall (a 2-D data file
//! with coordinate functions of the light direction and a function of the value);
//! a mixtext label over the floor whose letters are void (shadow rays pass through
//! them: the sensors under it see the letters' light) and a mixtext panel of a plastic
//! and a plasfunc with squeezed spacing (radlib's helvet.fnt).
//!
//! Checks: at -ab 0 with a fixed seed the GPU gives the CPU's values to 1e-4 relative
//! (irradiance sensors with -I, radiance rays onto every surface); the letters change
//! the sensors under the label; a Monte Carlo run (-ab 2) agrees statistically (the
//! criterion of render.rs `monte_carlo`).

mod common;
use common::{compare_rays as compare, lum, prim, run};
use candela_gpu::{AdapterPolicy, GpuBackend};
use candela_render::{CpuBackend, Renderer, TraceMode};
use glam::DVec3;
use std::path::{Path, PathBuf};

const CAL: &str = "\
{ brdf.cal: BRDF functions for crates/gpu/tests/brdffunc.rs; absdf is aniso.cal's (rt_trans) }
ax = arg(AC-4);
ay = arg(AC-3);
arefl(hx,hy,hz) = Exp(-(hx*hx/(ax*ax) + hy*hy/(ay*ay))/(hz*hz)) *
			(hx*hx + hy*hy + hz*hz) /
			(PI*ax*ay*hz*hz*hz*hz);
axmit(hx,hy,hz) = Exp(-(hx*hx/(ax*ax) + hy*hy/(ay*ay))/(hz*hz)) /
			(4*PI*ax*ay);
dobsdf(sdx,sdy,sdz) = if(sdz, arefl(Idx+sdx, Idy+sdy, Idz+sdz),
			axmit(Idx+sdx, Idy+sdy, Idz-sdz) / sqrt(-sdz*Idz) );
absdf(ox,oy,oz) = dobsdf(Ldx(ox,oy,oz), Ldy(ox,oy,oz), Ldz(ox,oy,oz));
f2(x,y,z,om) = arg(5) * (CrP + 0.5*CgP + CbP*CbP) * (1 + RdotP) * (1.2 + x*NxP + y*NyP + z*NzP) * (1 + 10*om) + 0.1*Px*Px;
pdx(x,y,z,om) = 0.5 + 0.5*x;
pdy(x,y,z,om) = 0.5 + 0.5*y + 0.2*Dz;
dfun(v,x,y,z,om) = v * (1.5 + z) * 0.4;
";

/// 2-D data for plasdata: 3 x 4 points over [0, 1] x [0, 1].
const DAT: &str = "2
0 1 3
0 1 4
1.0 0.8 0.5 0.3
0.6 1.2 0.9 0.2
0.3 0.5 1.5 2.0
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

void light panel_light
0
0
3 20 20 18

panel_light polygon lamp
0
0
12 -1 -1 3.8  -1 1 3.8  1 1 3.8  1 -1 3.8

void light ball_light
0
0
3 150 120 100

ball_light sphere bulb
0
0
4 3 -3 3 0.2

void light sunlight
0
0
3 4e4 4e4 3.8e4

sunlight source sun
0
0
4 0.3 -0.2 1 1

void plasfunc pf_aniso
2 absdf brdf.cal
0
9 .7 .2 .8 .08 .2 .08 0 0 1

pf_aniso sphere pf_ball
0
0
4 -3 2 1 .6

void plasfunc pf_wall
2 f2 brdf.cal
0
5 .4 .5 .6 .1 .7

pf_wall polygon pfwall
0
0
12 -4 4.998 0  -1 4.998 0  -1 4.998 3  -4 4.998 3

void metfunc mf_aniso
4 absdf brdf.cal -rz 30
0
9 .8 .6 .5 .9 .1 .05 1 0 0

mf_aniso sphere mf_ball
0
0
4 0 2.5 .8 .6

void transfunc tf_aniso
2 absdf brdf.cal
0
11 .8 .7 .6 .05 .6 .5 .15 .1 0 1 0

tf_aniso polygon tf_pane
0
0
12 1.5 -1 1.5  3.5 -1 1.5  3.5 1 1.5  1.5 1 1.5

void plasdata pd_wall
5 dfun pd.dat brdf.cal pdx pdy
0
4 .5 .6 .4 .15

pd_wall polygon pdwall
0
0
12 -4.998 -3 0  -4.998 0 0  -4.998 0 2.5  -4.998 -3 2.5

void plastic white
0
0
5 .9 .9 .9 0 0

void plastic black
0
0
5 .05 .05 .05 0 0

void mixtext holes
5 void white helvet.fnt . HOLES
0
9 -2.5 0 2.5  0.6 0 0  0 -1.2 0

holes polygon label
0
0
12 -2.5 0 2.5  0.5 0 2.5  0.5 -1.2 2.5  -2.5 -1.2 2.5

void mixtext sign
5 pf_wall black helvet.fnt . AbC
0
10 4.998 1 2  0 -0.8 0  0 0 -1.2  -0.2

sign polygon signpanel
0
0
12 4.998 1.2 0.7  4.998 -2 0.7  4.998 -2 2.1  4.998 1.2 2.1
";

fn scene_dir(tag: &str) -> PathBuf { common::scene_dir("brdffunc", tag, &[("brdf.cal", CAL), ("pd.dat", DAT)]) }

fn renderer_in(dir: &Path, scene: &str, ab: i32, seed: u64) -> Renderer { common::scene_renderer(dir, scene, common::scene_params(ab, seed)) }


/// Irradiance sensors: a fine grid under the label, a coarse one over the floor.
fn sensors() -> Vec<(DVec3, DVec3)> {
    let mut v = Vec::new();
    for i in 0..17 { for j in 0..8 { v.push((DVec3::new(-2.1 + 0.2 * i as f64, -1.5 + 0.2 * j as f64, 0.01), DVec3::Z)); } }
    for i in 0..9 { for j in 0..7 { v.push((DVec3::new(-4.0 + i as f64, -3.0 + j as f64, 0.01), DVec3::Z)); } }
    v
}

/// Radiance rays onto every BRDF surface and both texts.
fn view_rays() -> Vec<(DVec3, DVec3)> {
    let mut v = Vec::new();
    // the spheres from all around
    for (c, r) in [(DVec3::new(-3.0, 2.0, 1.0), 0.6), (DVec3::new(0.0, 2.5, 0.8), 0.6)] {
        for k in 0..12 {
            let a = (k as f64 * 30.0).to_radians();
            let d = DVec3::new(a.cos(), a.sin(), -0.35 + 0.06 * k as f64);
            let off = DVec3::new(-a.sin(), a.cos(), 0.0) * (r * 0.1 * (k % 5) as f64);
            v.push((c - d.normalize() * 3.0 + off, d));
        }
    }
    // the plasfunc wall, the plasdata wall and the sign from the room
    let eye = DVec3::new(0.5, -2.0, 1.6);
    for i in 0..6 { for k in 0..3 { v.push((eye, DVec3::new(-3.8 + 0.5 * i as f64, 5.0, 0.3 + 1.0 * k as f64) - eye)); } }
    for i in 0..6 { for k in 0..3 { v.push((eye, DVec3::new(-5.0, -2.8 + 0.5 * i as f64, 0.3 + 0.8 * k as f64) - eye)); } }
    // (targets off the glyph grid: a point exactly on a grid line of the font, as z = 1.6 is
    // here, may fall on either side in f32)
    for i in 0..16 { for k in 0..4 { v.push((eye, DVec3::new(5.0, 1.1 - 0.19 * i as f64 + 0.0137, 0.8 + 0.4 * k as f64 + 0.0071) - eye)); } }
    // the transfunc pane from below (transmitted direct light) and above
    for k in 0..8 { v.push((DVec3::new(1.7 + 0.2 * k as f64, -0.6, 0.3), DVec3::new(0.1 * k as f64 - 0.3, 0.2, 1.0))); }
    for k in 0..4 { v.push((DVec3::new(2.0 + 0.3 * k as f64, -2.5, 3.0), DVec3::new(0.0, 1.0, -0.8))); }
    // the label from below, through letters and on the white part
    for i in 0..30 { v.push((DVec3::new(-1.0, -0.6, 0.5), DVec3::new(-2.4 + 0.1 * i as f64 + 0.0137, -0.6 + 0.5 * ((i % 3) as f64 - 1.0) + 0.0071, 2.5) - DVec3::new(-1.0, -0.6, 0.5))); }
    v
}

struct Fixture { direct: Renderer, mc: Renderer, gpu_direct: GpuBackend, gpu_mc: GpuBackend }

fn fixture() -> Option<&'static Fixture> {
    static F: std::sync::OnceLock<Option<Fixture>> = std::sync::OnceLock::new();
    F.get_or_init(|| {
        if !common::gpu_ok() { return None; }
        let direct = renderer_in(&scene_dir("direct"), SCENE, 0, 5);
        let mc = renderer_in(&scene_dir("mc"), SCENE, 2, 11);
        let gpu_direct = GpuBackend::new(&direct, AdapterPolicy::AllowSoftware).unwrap_or_else(|e| panic!("GPU backend refused the scene: {e}"));
        let gpu_mc = gpu_direct.with_params(&mc);
        Some(Fixture { direct, mc, gpu_direct, gpu_mc })
    }).as_ref()
}

#[test]
fn brdffunc_gpu_vs_cpu_direct() {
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
    // under the label: the sun reaches some sensors through the letters, not others
    let under: Vec<f64> = (0..136).map(|i| lum(ci[i].value)).collect();
    let (lo, hi) = under.iter().fold((f64::MAX, 0f64), |(a, b), &x| (a.min(x), b.max(x)));
    eprintln!("sensors under the label: {lo:.0} .. {hi:.0} lux");
    assert!(hi > 3.0 * lo.max(1.0), "the letters do not change the light under the label ({lo} .. {hi})");
    // the BRDF surfaces are lit (the functions are used, not zero)
    for (k, what) in [(0usize, "plasfunc sphere"), (12, "metfunc sphere"), (24, "plasfunc wall"), (42, "plasdata wall")] {
        let m = (k..k + 12).map(|i| lum(cv[i].value)).fold(0.0, f64::max);
        assert!(m > 0.0, "{what}: black");
    }
}

/// Monte Carlo (-ab 2 -ad 64 -aa 0): 8 repeats per sensor with independent streams,
/// per-sensor Welch z (criterion of render.rs `monte_carlo`).
#[test]
fn brdffunc_gpu_vs_cpu_mc() {
    let Some(f) = fixture() else { return };
    let (rd, g) = (&f.mc, &f.gpu_mc);
    let cpu = CpuBackend::new(rd);
    let sens: Vec<(DVec3, DVec3)> = sensors().into_iter().skip(136).chain(sensors().into_iter().step_by(7).take(20)).collect();
    common::mc_compare(g, &cpu, &sens, 8).check("brdffunc mc", &g.fail_summary());
}
