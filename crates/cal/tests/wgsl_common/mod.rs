//! Shared helpers of the WGSL tests: the corpus functions and random inputs.
#![allow(dead_code)]

use candela_cal::{CalLibrary, Expr};
use std::path::{Path, PathBuf};

pub struct Rng(u64);
impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed ^ 0x9e37_79b9_7f4a_7c15)
    }
    pub fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn u(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.next()
    }
    pub fn unit(&mut self) -> [f64; 3] {
        loop {
            let v = [self.u(-1., 1.), self.u(-1., 1.), self.u(-1., 1.)];
            let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            if l > 0.1 && l <= 1.0 {
                return [v[0] / l, v[1] / l, v[2] / l];
            }
        }
    }
}

/// Argument generators.
#[derive(Clone, Copy)]
pub enum Args {
    None,
    Sky,
    Perez,
    Source,
    One(f64, f64),
    Brick,
    Four,
    Nine,
    Aniso,
}

impl Args {
    pub fn gen(self, r: &mut Rng) -> Vec<f64> {
        match self {
            Args::None => vec![],
            Args::Sky => {
                let s = r.unit();
                vec![(r.u(1., 5.)).floor(), r.u(0.5, 10.), r.u(0.05, 1.), r.u(0.5, 5.), s[0], s[1], s[2].abs()]
            }
            Args::Perez => {
                let s = r.unit();
                vec![
                    r.u(1., 10.),
                    r.u(0.05, 1.),
                    r.u(-1.5, -0.5),
                    r.u(-0.6, -0.1),
                    r.u(1., 10.),
                    r.u(-3., -1.),
                    r.u(0., 0.5),
                    s[0],
                    s[1],
                    s[2].abs(),
                ]
            }
            Args::Source => vec![r.u(0.5, 2.), r.u(0.1, 2.), r.u(0.1, 2.), r.u(0.1, 2.)],
            Args::One(a, b) => vec![r.u(a, b)],
            Args::Brick => vec![r.u(0.005, 0.02), r.u(0.05, 0.2), r.u(0.2, 0.4), r.u(0.05, 0.2), r.next(), r.next()],
            Args::Four => (0..4).map(|_| r.u(-1., 1.)).collect(),
            Args::Nine => (0..9).map(|_| r.u(-1., 1.)).collect(),
            Args::Aniso => {
                let up = r.unit();
                vec![r.next(), r.next(), r.next(), r.u(0.05, 0.5), r.u(0.05, 0.5), up[0], up[1], up[2]]
            }
        }
    }
}

/// A function to test: file (None = expression only), expression, WGSL name,
/// number of call arguments (compile_function), argument generator.
pub struct Item {
    pub file: Option<&'static str>,
    pub expr: &'static str,
    pub wname: String,
    pub nfn: usize,
    pub args: Args,
}

fn it(file: &'static str, expr: &'static str, args: Args) -> Item {
    Item { file: Some(file), expr, wname: format!("{}_{}", file.trim_end_matches(".cal"), expr), nfn: 0, args }
}
fn fun(file: &'static str, expr: &'static str, n: usize, args: Args) -> Item {
    Item { file: Some(file), expr, wname: format!("{}_{}", file.trim_end_matches(".cal"), expr), nfn: n, args }
}
fn ex(wname: &str, expr: &'static str, args: Args) -> Item {
    Item { file: None, expr, wname: wname.to_string(), nfn: 0, args }
}

/// The corpus scenes' functions plus library-function probes.
pub fn items() -> Vec<Item> {
    let mut v = vec![
        it("skybright.cal", "skybr", Args::Sky),
        it("perezlum.cal", "skybright", Args::Perez),
        fun("source.cal", "corr", 1, Args::Source),
        fun("source.cal", "flatcorr", 1, Args::Source),
        fun("source.cal", "boxcorr", 1, Args::Source),
        fun("source.cal", "cylcorr", 1, Args::Source),
        it("source.cal", "src_theta", Args::Source),
        it("source.cal", "src_phi", Args::Source),
        it("source.cal", "src_phi2", Args::Source),
        it("source.cal", "src_phi4", Args::Source),
        it("source.cal", "srcB_vert", Args::Source),
        it("source.cal", "srcB_horiz", Args::Source),
        it("dirt.cal", "dirt", Args::One(0., 1.)),
        it("brick.cal", "brick_x", Args::Brick),
        it("brick.cal", "brick_y", Args::Brick),
        it("brick.cal", "brick_xy", Args::Brick),
        it("woodpat.cal", "xgrain", Args::One(0.1, 0.9)),
        it("woodpat.cal", "ygrain", Args::One(0.1, 0.9)),
        it("woodpat.cal", "zgrain", Args::One(0.1, 0.9)),
        it("woodtex.cal", "xgrain_dy", Args::One(0., 1.)),
        it("woodtex.cal", "ygrain_dx", Args::One(0., 1.)),
        it("woodtex.cal", "zgrain_dx", Args::One(0., 1.)),
        it("woodtex.cal", "zgrain_dy", Args::One(0., 1.)),
        it("adobe.cal", "dx", Args::One(0., 1.)),
        it("adobe.cal", "dy", Args::One(0., 1.)),
        it("adobe.cal", "dz", Args::One(0., 1.)),
        it("pucker.cal", "puck_dx", Args::One(0., 1.)),
        it("pucker.cal", "puck_dy", Args::One(0., 1.)),
        it("pucker.cal", "puck_dz", Args::One(0., 1.)),
        it("rev.cal", "rev_dx", Args::Four),
        it("rev.cal", "rev_dy", Args::Four),
        it("rev.cal", "rev_dz", Args::Four),
        it("weave.cal", "weave", Args::One(0.05, 1.)),
        it("picture.cal", "pic_u", Args::One(0.5, 2.)),
        it("picture.cal", "pic_v", Args::One(0.5, 2.)),
        it("picture.cal", "tile_u", Args::One(0.5, 2.)),
        it("picture.cal", "match_v", Args::One(0.5, 2.)),
        it("winxmit.cal", "winxmit", Args::None),
        it("illum.cal", "il_alt", Args::Nine),
        it("illum.cal", "il_azi", Args::Nine),
        it("illum.cal", "il_alth", Args::Nine),
        it("illum.cal", "il_azih", Args::Nine),
        fun("aniso.cal", "absdf", 3, Args::Aniso),
    ];
    let probes: &[(&str, &'static str)] = &[
        ("e_sin", "sin(Px)"),
        ("e_cos", "cos(Px)"),
        ("e_cos3", "cos(3*Px)"),
        ("e_tan", "tan(Py)"),
        ("e_asin", "asin(Nx)"),
        ("e_acos", "acos(Ny)"),
        ("e_atan", "atan(Px)"),
        ("e_atan2", "atan2(Py, Px)"),
        ("e_exp", "exp(Px)"),
        ("e_log", "log(abs(Px) + 1e-3)"),
        ("e_log10", "log10(T)"),
        ("e_sqrt", "sqrt(T)"),
        ("e_erf", "erf(Px/5)"),
        ("e_erfc", "erfc(Px/5)"),
        ("e_pow", "abs(Px)^1.7"),
        ("e_powi", "Px^3 + Py^-2"),
        ("e_pown", "Nx^Ny"),
        ("e_floor", "floor(Px) + ceil(Py)"),
        ("e_rand", "rand(floor(Px*10))"),
        ("e_randc", "rand(Px)"),
        ("e_noise3", "noise3(Px, Py, Pz)"),
        ("e_noise3x", "noise3x(Px, Py, Pz)"),
        ("e_noise3y", "noise3y(Px, Py, Pz)"),
        ("e_noise3z", "noise3z(Px, Py, Pz)"),
        ("e_fnoise3", "fnoise3(Px, Py, Pz)"),
        ("e_select", "select(floor(Lu*5) + .5, 1, 2, Px, 4)"),
        ("e_max", "max(Px, Py, Pz, Dx)"),
        ("e_min", "min(Px, Py, Pz)"),
        ("e_if", "if(Px, 1/Py, sqrt(Pz))"),
        ("e_div0", "1/floor(Lu*3)"),
        ("e_sqrtneg", "sqrt(Px)"),
        ("e_logneg", "log(Px) + sqrt(4)"),
        ("e_errreset", "sqrt(-Lu) + sqrt(4)"),
        ("e_argn", "arg(floor(Lu*4))"),
        ("e_turb", "turbulence(Px, Py, Pz, 4)"),
        ("e_fact", "fact(floor(Lu*6))"),
    ];
    for (n, e) in probes {
        v.push(ex(n, e, Args::Four));
    }
    v
}

pub fn radlib() -> PathBuf {
    PathBuf::from("/work/shared/corpus/radlib")
}

/// Library with rayinit.cal loaded and RAYPATH set to the corpus library,
/// pyradiance's library and the corpus scene folders. None if the corpus is absent.
pub fn library() -> Option<CalLibrary> {
    if !radlib().join("rayinit.cal").is_file() {
        return None;
    }
    let mut dirs = vec![radlib().to_string_lossy().to_string()];
    if let Ok(o) = std::process::Command::new("python3")
        .args(["-c", "import pyradiance,os;print(os.path.dirname(pyradiance.__file__))"])
        .output()
    {
        let p = String::from_utf8_lossy(&o.stdout).trim().to_string();
        if !p.is_empty() {
            dirs.push(format!("{p}/lib"));
        }
    }
    dirs.push("/work/shared/corpus/rt_trans".into());
    dirs.push("/work/shared/corpus/house_pool".into());
    let mut lib = CalLibrary::new();
    lib.set_raypath(dirs);
    lib.load_file(Path::new("rayinit.cal")).ok()?;
    lib.define("fact(n) = if(n - 1.5, n*fact(n-1), 1);", "test").ok()?;
    Some(lib)
}

pub fn compile(lib: &mut CalLibrary, it: &Item) -> Expr {
    let f = it.file.map(Path::new);
    let r = if it.nfn > 0 { lib.compile_function(it.expr, it.nfn, f) } else { lib.compile(it.expr, f) };
    r.unwrap_or_else(|e| panic!("{}: {e}", it.expr))
}

/// Random channels ($1..$37), plausible for rays.
pub fn channels(r: &mut Rng) -> Vec<f64> {
    let d = r.unit();
    let n = r.unit();
    let mut c = vec![0.0; 37];
    c[0..3].copy_from_slice(&d);
    c[3..6].copy_from_slice(&n);
    for i in 6..9 {
        c[i] = r.u(-20., 20.);
    }
    c[9] = r.u(0.1, 100.);
    c[10] = r.u(0.05, 1.);
    c[11] = r.u(0.5, 2.);
    for i in 12..24 {
        c[i] = r.u(-1., 1.);
    }
    c[24] = r.u(0.1, 10.);
    c[25] = r.next();
    c[26] = r.next();
    for x in c.iter_mut().skip(27) {
        *x = r.u(-1., 1.);
    }
    c
}

/// Round to f32 (the GPU sees exactly these values).
pub fn f32s(v: &[f64]) -> Vec<f64> {
    v.iter().map(|&x| x as f32 as f64).collect()
}
