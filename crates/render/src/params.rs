//! Rendering parameters shared by rtrace and rpict (Radiance's `renderopts.c`
//! options: `-d* -s* -a* -m* -l* -i -u -bv` ...). The command line fills this;
//! every backend reads it. Defaults differ per program: see [`RenderParams::rtrace`]
//! and [`RenderParams::rpict`].

/// Output colour space for values (`-pRGB`, `-pXYZ`, `-pY`, `-pS`, `-pM`, `-pA`, `-pc`).
#[derive(Clone, Debug, PartialEq)]
pub enum ColorSpace { Rgb, Xyz, Y, S, M, A, Custom([f64; 8]) }

/// All shared rendering settings, with Radiance's meaning and units.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderParams {
    /// `-dt` direct threshold.
    pub dt: f64,
    /// `-dc` direct certainty.
    pub dc: f64,
    /// `-dj` source jitter.
    pub dj: f64,
    /// `-ds` source subdivision.
    pub ds: f64,
    /// `-dr` virtual source relays.
    pub dr: i32,
    /// `-dp` virtual source pretest density.
    pub dp: i32,
    /// `-dv` sources visible.
    pub dv: bool,
    /// `-ss` specular sampling.
    pub ss: f64,
    /// `-st` specular threshold.
    pub st: f64,
    /// `-av` ambient value.
    pub av: [f64; 3],
    /// `-aw` ambient value weight.
    pub aw: i32,
    /// `-ab` ambient bounces.
    pub ab: i32,
    /// `-aa` ambient accuracy.
    pub aa: f64,
    /// `-ar` ambient resolution.
    pub ar: i32,
    /// `-ad` ambient divisions.
    pub ad: i32,
    /// `-as` ambient super-samples.
    pub as_: i32,
    /// `-af` ambient file.
    pub af: Option<String>,
    /// `-ae`/`-ai` modifier names, `-aE`/`-aI` files expanded into names; `ambincl` true for include lists.
    pub amb_list: Vec<String>,
    /// True when `amb_list` is an include list (`-ai`/`-aI`), false for exclude.
    pub amb_include: bool,
    /// `-me` mist extinction.
    pub me: [f64; 3],
    /// `-ma` mist albedo.
    pub ma: [f64; 3],
    /// `-mg` Henyey-Greenstein eccentricity.
    pub mg: f64,
    /// `-ms` mist sampling distance.
    pub ms: f64,
    /// `-lr` reflection limit (<=0: Russian roulette).
    pub lr: i32,
    /// `-lw` minimum weight.
    pub lw: f64,
    /// `-i` irradiance at first surface.
    pub irradiance: bool,
    /// `-u` uncorrelated sampling.
    pub uncorrelated: bool,
    /// `-bv` back faces visible.
    pub backvis: bool,
    /// `-pRGB` etc. output colour space.
    pub color_space: ColorSpace,
    /// `-e expr` and `-f file` in command-line order: `(is_file, text)`.
    pub cal_defs: Vec<(bool, String)>,
    /// `-w` warnings on.
    pub warnings: bool,
    /// `-n` / worker threads (0 = all cores).
    pub nproc: usize,
    /// Backend choice: `Some(true)` = `-g+`, `Some(false)` = `-g-`, `None` = automatic.
    pub gpu: Option<bool>,
    /// Random seed (derived from the clock with `-u+`, 0 with `-u-`).
    pub seed: u64,
    /// The primary rays' effective lengths are wanted (rtrace `-ol`, rpict `-z`): the GPU
    /// computes them only then (the CPU always does).
    pub eff_dist: bool,
}

impl RenderParams {
    /// Radiance 6.0a rtrace defaults.
    pub fn rtrace() -> Self {
        RenderParams {
            dt: 0.03, dc: 0.75, dj: 0.0, ds: 0.2, dr: 2, dp: 512, dv: true, ss: 1.0, st: 0.15,
            av: [0.0; 3], aw: 0, ab: 0, aa: 0.1, ar: 256, ad: 1024, as_: 512, af: None,
            amb_list: Vec::new(), amb_include: false, me: [0.0; 3], ma: [0.0; 3], mg: 0.0,
            ms: 0.0, lr: -10, lw: 1e-4, irradiance: false, uncorrelated: true, backvis: true,
            color_space: ColorSpace::Rgb, cal_defs: Vec::new(), warnings: true, nproc: 1,
            gpu: None, seed: 0, eff_dist: false,
        }
    }
    /// Radiance 6.0a rpict defaults.
    pub fn rpict() -> Self {
        RenderParams {
            dt: 0.05, dc: 0.5, ds: 0.25, dr: 1, aa: 0.2, ar: 64, ad: 512, as_: 128, lr: 7,
            uncorrelated: false, ..Self::rtrace()
        }
    }
}
