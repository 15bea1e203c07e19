//! The command-line option table of `rtrace` and `rpict` (Radiance 6.0a
//! `rtmain.c`, `rpmain.c`, `renderopts.c`, `pmapopt.c`, `expandarg.c`).
//!
//! Every option is declared once in [`OPTIONS`]: how it is recognised, what it
//! sets, and how its `-defaults` line is printed. Parsing walks the words left
//! to right the way Radiance does: `@file` and `$VAR` words are expanded in
//! place, the shared rendering options are tried first, then (rpict) the view
//! options, then the program's own; an option that does not fit (wrong suffix,
//! missing or malformed value) is a command-line error. The first word that
//! does not start with `-` starts the scene.
//!
//! Entry points: [`parse_rtrace`] and [`parse_rpict`].

use candela_io::rayio::{self, Format, OutputColor, OutputSpec, SpecContext};
use candela_io::view::{parse_view_arg, View, ViewType};
use candela_render::{ColorSpace, RenderParams};

/// What the command line asks for.
#[derive(Clone, Debug, PartialEq)]
pub enum Parsed<T> {
    /// Render with these settings.
    Run(T),
    /// `-defaults` / `-help`: print this text to stdout exactly and exit 0.
    Defaults(String),
    /// `-version`: print this text (`RADIANCE 6.0a\n`) to stdout and exit 0.
    Version(String),
    /// `-features [feat..]` as the first option: print `stdout` to stdout; then,
    /// if `error` is `Some`, print it (one line, newline included) to stderr
    /// and exit 1, else exit 0.
    Features {
        /// Text for stdout.
        stdout: String,
        /// `"<prog>: missing feature - X\n"` when a requested feature is absent.
        error: Option<String>,
    },
}

/// What Radiance prints for `-version` and in `SOFTWARE=`.
pub const VERSION_ID: &str = "RADIANCE 6.0a";

/// Features shared by rtrace and rpict, one per entry, in Radiance's order.
/// Edit to match what the renderer supports. (Radiance also lists
/// `Hyperspectral`, `Persist` and `ParallelPersist`; we reject `-cs` > 3 and
/// `-P`/`-PP`, so they are left out.)
pub const COMMON_FEATURES: &[&str] = &[
    "VirtualSources",
    "SecondarySources",
    "SourceSubsampling",
    "SourceVisibility",
    "AmbientModifierSelection",
    "PathTracing",
    "RussianRoulette",
    "LowDiscrepancySeq",
    "SpecularSampling",
    "MaterialMixtures",
    "Antimatter",
    "BackFaceVisibility",
    "ScatteringModels=WGMD,Ashikhmin-Shirley",
    "TabulatedBSDFs=DataFile,KlemsXML,TensorTreeXML,+ViewPeakExtraction",
    "Instancing=Octree,TriangleMesh",
    "Aliases",
    "ShadowCache",
];

/// rtrace's own features (after [`COMMON_FEATURES`]); no spectral output.
pub const RTRACE_FEATURES: &[&str] = &[
    "Multiprocessing",
    "IrradianceCalc",
    "ImmediateIrradiance",
    "DistanceLimiting",
    "ParticipatingMedia=Mist",
    "HessianAmbientCache",
    "AmbientAveraging",
    "AmbientValueSharing",
    "AdaptiveShadowTesting",
    "InputFormats=a,f,d",
    "OutputFormats=a,f,d,c",
    "Outputs=o,d,v,V,w,W,l,L,c,p,n,N,s,m,M,r,x,R,X,~",
    "OutputCS=RGB,XYZ,Y,S,M,prims",
];

/// rpict's own features (after [`COMMON_FEATURES`]).
pub const RPICT_FEATURES: &[&str] = &[
    "ParticipatingMedia=Mist",
    "Recovery",
    "IrradianceCalc",
    "ViewTypes=v,l,a,h,s,c",
    "HessianAmbientCache",
    "AmbientAveraging",
    "AmbientValueSharing",
    "PixelJitter",
    "PixelSampling",
    "PixelMotion",
    "PixelDepthOfField",
    "SmallSourceDrawing",
    "ViewSequence",
    "ProgressReporting",
    "AdaptiveShadowTesting",
    "Outputs=v,l",
    "OutputCS=RGB,XYZ,prims",
];

/// Settings of one rtrace run.
#[derive(Clone, Debug, PartialEq)]
pub struct RtraceArgs {
    /// Shared rendering settings (rtrace defaults, then the options).
    pub params: RenderParams,
    /// Input ray format (`-f<i>?`): Ascii, Float or Double.
    pub in_fmt: Format,
    /// Output format (`-f?<o>`): Ascii, Float, Double or Color.
    pub out_fmt: Format,
    /// The `-o` letters as given (default `v`).
    pub out_spec: String,
    /// The parsed, validated output specification.
    pub output: OutputSpec,
    /// Output colour space for the value writer (from `-p*`).
    pub out_color: OutputColor,
    /// `-I`: irradiance at the input point/direction.
    pub irr_input: bool,
    /// `-x`: flush interval / x resolution.
    pub xres: i64,
    /// `-y`: y resolution.
    pub yres: i64,
    /// `-ld`: limit ray length to the input direction's magnitude.
    pub limit_dist: bool,
    /// `-h`: write the header.
    pub header: bool,
    /// `-ti/-te/-tI/-tE` modifier names (files expanded into names).
    pub trace_list: Vec<String>,
    /// True if `trace_list` is an include list, false if an exclude list
    /// (meaningless when `trace_list` is empty and no list option was given).
    pub trace_include: bool,
    /// True if a `-t?` list option was given at all (Radiance `traincl != -1`).
    pub trace_list_given: bool,
    /// `-e file`: append errors to this file (with a `*** PID` banner).
    pub error_file: Option<String>,
    /// The scene words: one octree (or `!command`), or one or more `.rad` files.
    pub scene: Vec<String>,
    /// `argv` (after `@`/`$` expansion) up to, not including, the scene: for
    /// the header's command line (see [`candela_io::rayio::command_line_text`]).
    pub command_line: Vec<String>,
    /// Warnings to print (full text with program prefix and newline) when
    /// `params.warnings` is on.
    pub warnings: Vec<String>,
}

impl RtraceArgs {
    /// The writer for value records (`-f?o` format, `-p*` colour space).
    pub fn writer(&self) -> rayio::ValueWriter {
        rayio::ValueWriter::new(self.out_fmt, self.out_color.clone())
    }

    /// Rays between flushes of the output (rtrace's `nextflush` rule): `-x N`
    /// when `-y` is 0 or `-x` ≤ 1, else 0 = flush only at the end (and on a
    /// flush request). `-x 1` flushes after every ray.
    pub fn flush_interval(&self) -> u64 {
        if self.yres == 0 || self.xres <= 1 {
            self.xres.max(0) as u64
        } else {
            0
        }
    }

    /// Number of input rays after which rtrace stops (`vcount`): `x·y` if
    /// `x > 1`, else `y`; 0 = until end of input (then no "unexpected EOF"
    /// warning is due).
    pub fn ray_limit(&self) -> u64 {
        if self.xres > 1 {
            (self.xres as u64).saturating_mul(self.yres.max(0) as u64)
        } else {
            self.yres.max(0) as u64
        }
    }

    /// True when the `-Y %8d +X %8d` resolution line follows the header
    /// (both `-x` and `-y` positive).
    pub fn resolution_line(&self) -> Option<String> {
        if self.xres > 0 && self.yres > 0 {
            Some(rayio::resolution_line(self.xres, self.yres))
        } else {
            None
        }
    }

    /// The banner Radiance appends to the `-e` error file before any message:
    /// `**************\n*** PID %5d: <whole command line>\n`.
    pub fn error_banner(&self, pid: u32) -> String {
        error_banner(pid, &self.command_line, &self.scene)
    }

    /// The header for this run, given the octree's header lines (without the
    /// `#?RADIANCE` and `FORMAT=` lines) and the time in seconds since the epoch.
    pub fn header_info(&self, octree_lines: Vec<String>, time: i64) -> rayio::RtraceHeader {
        rayio::RtraceHeader {
            octree_lines,
            command_line: self.command_line.clone(),
            software: VERSION_ID.to_string(),
            time,
            ncomp: self.output.ncomp,
            primaries: self.out_color.header_primaries(),
            format: self.out_fmt,
            xyz: self.out_color.is_xyz(),
        }
    }
}

/// Settings of one rpict run.
#[derive(Clone, Debug, PartialEq)]
pub struct RpictArgs {
    /// Shared rendering settings (rpict defaults, then the options).
    pub params: RenderParams,
    /// The view as given (`-v*` options, `-vf` files); not yet `setup()`.
    pub view: View,
    /// `-x` maximum x resolution (default 512).
    pub xres: i64,
    /// `-y` maximum y resolution (default 512).
    pub yres: i64,
    /// `-pa` pixel aspect ratio (default 1).
    pub pa: f64,
    /// `-pj` pixel jitter (default 0.67).
    pub pj: f64,
    /// `-pm` pixel motion blur (default 0).
    pub pm: f64,
    /// `-pd` depth-of-field aperture (default 0).
    pub pd: f64,
    /// `-ps` sample spacing (default 4; clamping to 1..16 is rpict's job).
    pub ps: i32,
    /// `-pt` interpolation threshold (default 0.05).
    pub pt: f64,
    /// `-t` seconds between progress reports (integer; 0 = none).
    pub report_secs: i64,
    /// `-S n` with n > 0: sequence mode, frames numbered from n.
    pub sequence_start: Option<i64>,
    /// `-o fspec` (also set by `-ro`).
    pub out_spec: Option<String>,
    /// `-r file` / `-ro file`: recover from this partial picture.
    pub recover: Option<String>,
    /// True for `-ro` (write back to the recover file).
    pub recover_overwrite: bool,
    /// `-z fspec`: depth output.
    pub depth_out: Option<String>,
    /// `-e file`: error file.
    pub error_file: Option<String>,
    /// The scene words; empty = octree on stdin.
    pub scene: Vec<String>,
    /// `argv` (after expansion) up to, not including, the scene.
    pub command_line: Vec<String>,
    /// Warnings to print (full text with prefix and newline) when warnings are on.
    pub warnings: Vec<String>,
}

impl RpictArgs {
    /// The banner for the `-e` error file (see [`RtraceArgs::error_banner`]).
    pub fn error_banner(&self, pid: u32) -> String {
        error_banner(pid, &self.command_line, &self.scene)
    }
}

fn error_banner(pid: u32, cmd: &[String], scene: &[String]) -> String {
    let mut all = cmd.to_vec();
    all.extend(scene.iter().cloned());
    format!("**************\n*** PID {pid:5}: {}\n", rayio::command_line_text(&all))
}

/// Parse rtrace's command line. `argv[0]` is the program name (its basename
/// is used in messages and the header: pass `rtrace`). Errors are the full
/// message, e.g. `rtrace: fatal - command line error at '-dvT'` (no newline);
/// print it to stderr and exit 1.
pub fn parse_rtrace(argv: &[String]) -> Result<Parsed<RtraceArgs>, String> {
    let (st, scene, cmd) = match run_parser(Prog::Rtrace, argv)? {
        Ok(x) => x,
        Err(done) => return Ok(convert(done)),
    };
    let fatal = |m: &str| format!("{}: fatal - {}", st.name, m);
    if scene.is_empty() {
        return Err(fatal("missing octree argument"));
    }
    check_scene(&st, &scene)?;
    let out_color = st.out_color();
    let ctx = SpecContext {
        out_format: st.out_fmt,
        ncolor: out_color.ncolor(),
        irradiance: st.p.irradiance,
        imm_irradiance: st.imm_irrad,
        ambounce: st.p.ab,
        ambacc: st.p.aa,
        ambssamp: st.p.as_,
    };
    let (output, warns) = OutputSpec::parse(&st.out_spec, &ctx).map_err(|e| fatal(&e))?;
    let mut warnings = st.warnings.clone();
    for w in warns {
        warnings.push(format!("{}: warning - {}\n", st.name, w));
    }
    let mut params = st.p.clone();
    params.color_space = color_space_of(&out_color);
    finish_params(&mut params);
    Ok(Parsed::Run(RtraceArgs {
        params,
        in_fmt: st.in_fmt,
        out_fmt: st.out_fmt,
        out_spec: st.out_spec.clone(),
        output,
        out_color,
        irr_input: st.imm_irrad,
        xres: st.xres,
        yres: st.yres,
        limit_dist: st.lim_dist,
        header: st.header,
        trace_list: st.trace_list.clone(),
        trace_include: st.trace_state == 1,
        trace_list_given: st.trace_state != -1,
        error_file: st.error_file.clone(),
        scene,
        command_line: cmd,
        warnings,
    }))
}

/// Parse rpict's command line (see [`parse_rtrace`] for conventions). View
/// options go through [`candela_io::view::parse_view_arg`].
pub fn parse_rpict(argv: &[String]) -> Result<Parsed<RpictArgs>, String> {
    let (st, scene, cmd) = match run_parser(Prog::Rpict, argv)? {
        Ok(x) => x,
        Err(done) => return Ok(convert(done)),
    };
    let fatal = |m: &str| format!("{}: fatal - {}", st.name, m);
    if st.seq > 0 && scene.is_empty() {
        return Err(fatal("missing octree argument"));
    }
    check_scene(&st, &scene)?;
    let mut params = st.p.clone();
    params.color_space = color_space_of(&st.out_color());
    finish_params(&mut params);
    Ok(Parsed::Run(RpictArgs {
        params,
        view: st.view.clone(),
        xres: st.xres,
        yres: st.yres,
        pa: st.pa,
        pj: st.pj,
        pm: st.pm,
        pd: st.pd,
        ps: st.ps,
        pt: st.pt,
        report_secs: st.report,
        sequence_start: if st.seq > 0 { Some(st.seq) } else { None },
        out_spec: st.out.clone(),
        recover: st.recover.clone(),
        recover_overwrite: st.recover_ow,
        depth_out: st.zfile.clone(),
        error_file: st.error_file.clone(),
        scene,
        command_line: cmd,
        warnings: st.warnings.clone(),
    }))
}

/// The `-defaults` text of rtrace with no options (as Radiance 6.0a prints it).
pub fn rtrace_defaults() -> String {
    defaults_text(&St::new(Prog::Rtrace, "rtrace"))
}

/// The `-defaults` text of rpict with no options.
pub fn rpict_defaults() -> String {
    defaults_text(&St::new(Prog::Rpict, "rpict"))
}

/// One-line descriptions of every option of a program (`rtrace` or `rpict`),
/// generated from [`OPTIONS`], for documentation.
pub fn option_summary(prog: &str) -> String {
    let mask = if prog == "rpict" { RP } else { RT };
    let mut s = String::new();
    for o in OPTIONS.iter().filter(|o| o.progs & mask != 0) {
        s.push_str(&format!("{:<16} {}\n", o.syntax, o.help));
    }
    s
}

// ---------------------------------------------------------------------------
// Parser state

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Prog {
    Rtrace,
    Rpict,
}

/// Output primaries (`out_prims` in Radiance; `None` there = spectral).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Prims {
    Std,
    Xyz,
    Custom([f64; 8]),
}

/// Single-channel response (`sens_curve`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Sens {
    Photopic,
    Scotopic,
    Melanopic,
    Mean,
}

#[derive(Clone, Debug)]
struct St {
    prog: Prog,
    name: String,
    p: RenderParams,
    warnings: Vec<String>,
    amb_state: i8,
    am: f64,
    cw: [f64; 2],
    prims: Option<Prims>,
    sens: Option<Sens>,
    // rtrace
    imm_irrad: bool,
    xres: i64,
    yres: i64,
    lim_dist: bool,
    header: bool,
    in_fmt: Format,
    out_fmt: Format,
    out_spec: String,
    trace_list: Vec<String>,
    trace_state: i8,
    error_file: Option<String>,
    // rpict
    view: View,
    pa: f64,
    pj: f64,
    pm: f64,
    pd: f64,
    ps: i32,
    pt: f64,
    report: i64,
    seq: i64,
    out: Option<String>,
    recover: Option<String>,
    recover_ow: bool,
    zfile: Option<String>,
}

impl St {
    fn new(prog: Prog, name: &str) -> St {
        St {
            prog,
            name: name.to_string(),
            p: if prog == Prog::Rtrace { RenderParams::rtrace() } else { RenderParams::rpict() },
            warnings: Vec::new(),
            amb_state: -1,
            am: 0.0,
            cw: [380.0, 780.0],
            prims: Some(Prims::Std),
            sens: None,
            imm_irrad: false,
            xres: if prog == Prog::Rtrace { 0 } else { 512 },
            yres: if prog == Prog::Rtrace { 0 } else { 512 },
            lim_dist: false,
            header: true,
            in_fmt: Format::Ascii,
            out_fmt: Format::Ascii,
            out_spec: "v".to_string(),
            trace_list: Vec::new(),
            trace_state: -1,
            error_file: None,
            view: View::default(),
            pa: 1.0,
            pj: 0.67,
            pm: 0.0,
            pd: 0.0,
            ps: 4,
            pt: 0.05,
            report: 0,
            seq: 0,
            out: None,
            recover: None,
            recover_ow: false,
            zfile: None,
        }
    }

    fn fatal(&self, m: &str) -> String {
        format!("{}: fatal - {}", self.name, m)
    }

    fn system(&self, m: &str) -> String {
        format!("{}: system - {}", self.name, m)
    }

    fn warn(&mut self, m: &str) {
        let w = format!("{}: warning - {}\n", self.name, m);
        self.warnings.push(w);
    }

    /// The colour space actually used for output (Radiance's post-parse rule:
    /// a response curve wins; spectral output with 3 samples is RGB).
    fn out_color(&self) -> OutputColor {
        match self.sens {
            Some(Sens::Photopic) => OutputColor::Photopic,
            Some(Sens::Scotopic) => OutputColor::Scotopic,
            Some(Sens::Melanopic) => OutputColor::Melanopic,
            Some(Sens::Mean) => OutputColor::Average,
            None => match self.prims {
                Some(Prims::Xyz) => OutputColor::Xyz,
                Some(Prims::Custom(p)) => OutputColor::Primaries(p),
                Some(Prims::Std) | None => OutputColor::Rgb,
            },
        }
    }
}

fn color_space_of(c: &OutputColor) -> ColorSpace {
    match c {
        OutputColor::Rgb => ColorSpace::Rgb,
        OutputColor::Xyz => ColorSpace::Xyz,
        OutputColor::Photopic => ColorSpace::Y,
        OutputColor::Scotopic => ColorSpace::S,
        OutputColor::Melanopic => ColorSpace::M,
        OutputColor::Average => ColorSpace::A,
        OutputColor::Primaries(p) => ColorSpace::Custom(*p),
    }
}

/// Seed: from the clock with `-u+`, 0 with `-u-`.
fn finish_params(p: &mut RenderParams) {
    p.seed = if p.uncorrelated {
        match std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH) {
            Ok(d) => d.as_secs() ^ ((d.subsec_nanos() as u64) << 20),
            Err(_) => 1,
        }
    } else {
        0
    };
}

/// One octree (or `!command`), or one or more scene files (our extension:
/// scene files need not end in `.rad`; `basic.mat`, `desk` are common). An
/// option word after the scene is still a command-line error.
fn check_scene(st: &St, scene: &[String]) -> Result<(), String> {
    if scene.len() > 1 {
        if let Some(w) = scene.iter().find(|w| w.starts_with('-') && w.len() > 1) {
            return Err(st.fatal(&format!("command line error at '{w}'")));
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------
// The option table

const RT: u8 = 1;
const RP: u8 = 2;
const BOTH: u8 = 3;

type Apply = fn(&mut St, &[String]) -> Result<(), String>;
type Custom = fn(&mut St, &[String]) -> Result<Option<usize>, String>;
type Show = fn(&St) -> Option<String>;

/// How an option word is recognised.
#[derive(Clone, Copy)]
enum Kind {
    /// `-<name>` exactly, followed by value words matching the pattern
    /// (`i` integer, `f` real, `s` string, one letter per word); the apply
    /// function receives the value words. No match (unknown word) otherwise.
    Values(&'static str, &'static str, Apply),
    /// `-<name>` with an optional suffix: none toggles, `+`/`1` on, `-`/`0` off.
    Bool(&'static str, fn(&St) -> bool, fn(&mut St, bool)),
    /// Anything else: returns the words used (option included), `None` if the
    /// word is not this option.
    Custom(Custom),
}

/// Which option list an entry belongs to (tried in this order, as Radiance
/// tries `getrenderopt`, then `getviewopt`, then the program's switch).
#[derive(Clone, Copy, PartialEq, Eq)]
enum Group {
    Render,
    View,
    Program,
}

/// One option: recognition, effect, `-defaults` line, documentation.
#[derive(Clone, Copy)]
struct Opt {
    /// Key for the `-defaults` order lists.
    key: &'static str,
    /// Programs that accept it (`RT`, `RP`, `BOTH`).
    progs: u8,
    group: Group,
    kind: Kind,
    /// Its `-defaults` line(s), if it prints any.
    show: Option<Show>,
    /// Syntax for documentation.
    syntax: &'static str,
    /// Meaning.
    help: &'static str,
}

fn f6(x: f64) -> String {
    format!("{x:.6}")
}

fn e2(x: f64) -> String {
    let mut v = Vec::new();
    rayio::push_c_e_prec(&mut v, x, 2);
    String::from_utf8(v).unwrap_or_default()
}

fn onoff(on: bool, flag: &str, on_text: &str, off_text: &str) -> String {
    if on {
        format!("{flag}+\t\t\t\t# {on_text}\n")
    } else {
        format!("{flag}-\t\t\t\t# {off_text}\n")
    }
}

fn af(a: &[String], i: usize) -> f64 {
    rayio::atof(&a[i])
}

fn ai(a: &[String], i: usize) -> i32 {
    rayio::atoi(&a[i]).clamp(i32::MIN as i64, i32::MAX as i64) as i32
}

/// Radiance `badarg` word checks.
fn values_ok(words: &[String], pat: &str) -> bool {
    if words.len() < pat.len() {
        return false;
    }
    pat.chars().zip(words).all(|(c, w)| match c {
        'i' => rayio::is_int_word(w),
        'f' => rayio::is_float_word(w),
        's' => is_string_word(w),
        _ => false,
    })
}

/// Radiance's `s` check: after leading white space a printable character,
/// then only printable characters or white space.
fn is_string_word(w: &str) -> bool {
    let b = w.as_bytes();
    let mut i = 0;
    while i < b.len() && b[i].is_ascii_whitespace() {
        i += 1;
    }
    if i >= b.len() || !(0x20..0x7f).contains(&b[i]) {
        return false;
    }
    b[i..].iter().all(|&c| (0x20..0x7f).contains(&c) || c.is_ascii_whitespace())
}

/// Read whitespace-separated words from a file, looked up like Radiance's
/// `getpath(name, RAYPATH)`.
fn word_file(name: &str) -> Option<Vec<String>> {
    let text = read_lib_file(name)?;
    Some(text.split_ascii_whitespace().map(|s| s.to_string()).collect())
}

fn read_lib_file(name: &str) -> Option<String> {
    let direct = std::fs::read(name).ok();
    let bytes = match direct {
        Some(b) => Some(b),
        None if !name.starts_with('/') && !name.starts_with("./") && !name.starts_with("../") => {
            let rp = std::env::var("RAYPATH").unwrap_or_else(|_| ".:/usr/local/lib/ray".to_string());
            rp.split(':')
                .filter(|d| !d.is_empty())
                .find_map(|d| std::fs::read(std::path::Path::new(d).join(name)).ok())
        }
        None => None,
    }?;
    Some(String::from_utf8_lossy(&bytes).into_owned())
}

fn cust_modlist(st: &mut St, a: &[String], ambient: bool) -> Result<Option<usize>, String> {
    let w = a[0].as_bytes();
    if w.len() != 3 || !values_ok(&a[1..], "s") {
        return Ok(None);
    }
    let c = w[2];
    let include = c == b'i' || c == b'I';
    let state = if ambient { &mut st.amb_state } else { &mut st.trace_state };
    let want: i8 = if include { 1 } else { 0 };
    let reset = *state != want;
    *state = want;
    let list: Vec<String> = if c == b'I' || c == b'E' {
        match word_file(&a[1]) {
            Some(v) => v,
            None => {
                let what = if ambient { "ambient" } else { "trace" };
                let kind = if include { "include" } else { "exclude" };
                return Err(st.system(&format!(
                    "cannot open {what} {kind} file \"{}\": No such file or directory",
                    a[1]
                )));
            }
        }
    } else {
        vec![a[1].clone()]
    };
    if ambient {
        if reset {
            st.p.amb_list.clear();
        }
        st.p.amb_include = include;
        st.p.amb_list.extend(list);
    } else {
        if reset {
            st.trace_list.clear();
        }
        st.trace_list.extend(list);
    }
    Ok(Some(2))
}

fn prims_line(st: &St) -> Option<String> {
    match st.prims {
        Some(Prims::Std) => Some("-pRGB\t\t\t\t# standard RGB color output\n".to_string()),
        Some(Prims::Xyz) => Some("-pXYZ\t\t\t\t# CIE XYZ color output\n".to_string()),
        Some(Prims::Custom(p)) => Some(format!(
            "-pc {:.4} {:.4} {:.4} {:.4} {:.4} {:.4} {:.4} {:.4}\t# output color primaries and white point\n",
            p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7]
        )),
        None => None,
    }
}

fn show_color(st: &St) -> Option<String> {
    if st.prog == Prog::Rtrace {
        match st.sens {
            Some(Sens::Photopic) => return Some("-pY\t\t\t\t# photopic output\n".to_string()),
            Some(Sens::Scotopic) => return Some("-pS\t\t\t\t# scotopic output\n".to_string()),
            Some(Sens::Melanopic) => return Some("-pM\t\t\t\t# melanopic output\n".to_string()),
            _ => {}
        }
    }
    prims_line(st)
}

fn out_letters_comment(spec: &str) -> String {
    let mut s = String::new();
    for c in spec.chars() {
        let w = match c {
            't' | 'T' => "trace",
            'o' => "origin",
            'd' => "direction",
            'r' => "reflect_contrib",
            'R' => "reflect_length",
            'x' => "unreflect_contrib",
            'X' => "unreflect_length",
            'v' => "value",
            'V' => "contribution",
            'l' => "length",
            'L' => "first_length",
            'p' => "point",
            'n' => "normal",
            'N' => "unperturbed_normal",
            's' => "surface",
            'w' => "weight",
            'W' => "coefficient",
            'm' => "modifier",
            'M' => "material",
            '~' => "tilde",
            _ => continue,
        };
        s.push(' ');
        s.push_str(w);
    }
    s
}

fn format_name(st: &St, f: Format) -> &'static str {
    if f == Format::Color && st.prims.is_none() {
        return "Radiance_spectra";
    }
    f.name(st.prims == Some(Prims::Xyz))
}

fn pc_values(st: &mut St, a: &[String]) -> Result<(), String> {
    let mut p = [0.0f64; 8];
    let mut differs = false;
    for (j, v) in p.iter_mut().enumerate() {
        *v = af(a, j);
        differs |= (*v - rayio::STD_PRIMARIES[j]).abs() > 0.001;
    }
    st.prims = if differs {
        if !rayio::primaries_ok(&p) {
            return Err(st.fatal("illegal primary chromaticities"));
        }
        Some(Prims::Custom(p))
    } else {
        Some(Prims::Std)
    };
    Ok(())
}

fn view_type_line(v: &View) -> String {
    let (c, name) = match v.vtype {
        ViewType::Perspective => ('v', "perspective"),
        ViewType::Parallel => ('l', "parallel"),
        ViewType::Hemispherical => ('h', "hemispherical"),
        ViewType::Angular => ('a', "angular"),
        ViewType::Cylindrical => ('c', "cylindrical"),
        ViewType::Planisphere => ('s', "planisphere"),
    };
    format!("-vt{c}\t\t\t\t# view type {name}\n")
}

/// Every option of rtrace and rpict. Order matters only within a group:
/// the first entry that accepts a word wins.
static OPTIONS: &[Opt] = &[
    // ---- shared rendering options (renderopts.c) ----
    Opt { key: "u", progs: BOTH, group: Group::Render,
        kind: Kind::Bool("u", |s| s.p.uncorrelated, |s, v| s.p.uncorrelated = v),
        show: Some(|s| Some(if s.p.uncorrelated { "-u+\t\t\t\t# uncorrelated Monte Carlo sampling\n".into() } else { "-u-\t\t\t\t# correlated quasi-Monte Carlo sampling\n".into() })),
        syntax: "-u[+-]", help: "uncorrelated Monte Carlo sampling" },
    Opt { key: "bv", progs: BOTH, group: Group::Render,
        kind: Kind::Bool("bv", |s| s.p.backvis, |s, v| s.p.backvis = v),
        show: Some(|s| Some(onoff(s.p.backvis, "-bv", "back face visibility on", "back face visibility off"))),
        syntax: "-bv[+-]", help: "back face visibility" },
    Opt { key: "dt", progs: BOTH, group: Group::Render,
        kind: Kind::Values("dt", "f", |s, a| { s.p.dt = af(a, 0); Ok(()) }),
        show: Some(|s| Some(format!("-dt {}\t\t\t# direct threshold\n", f6(s.p.dt)))),
        syntax: "-dt frac", help: "direct threshold" },
    Opt { key: "dc", progs: BOTH, group: Group::Render,
        kind: Kind::Values("dc", "f", |s, a| { s.p.dc = af(a, 0); Ok(()) }),
        show: Some(|s| Some(format!("-dc {}\t\t\t# direct certainty\n", f6(s.p.dc)))),
        syntax: "-dc frac", help: "direct certainty" },
    Opt { key: "dj", progs: BOTH, group: Group::Render,
        kind: Kind::Values("dj", "f", |s, a| { s.p.dj = af(a, 0); Ok(()) }),
        show: Some(|s| Some(format!("-dj {}\t\t\t# direct jitter\n", f6(s.p.dj)))),
        syntax: "-dj frac", help: "source jitter" },
    Opt { key: "dr", progs: BOTH, group: Group::Render,
        kind: Kind::Values("dr", "i", |s, a| { s.p.dr = ai(a, 0); Ok(()) }),
        show: Some(|s| Some(format!("-dr {:<9}\t\t\t# direct relays\n", s.p.dr))),
        syntax: "-dr N", help: "virtual source relays" },
    Opt { key: "dp", progs: BOTH, group: Group::Render,
        kind: Kind::Values("dp", "i", |s, a| { s.p.dp = ai(a, 0); Ok(()) }),
        show: Some(|s| Some(format!("-dp {:<9}\t\t\t# direct pretest density\n", s.p.dp))),
        syntax: "-dp N", help: "virtual source pretest density" },
    Opt { key: "dv", progs: BOTH, group: Group::Render,
        kind: Kind::Bool("dv", |s| s.p.dv, |s, v| s.p.dv = v),
        show: Some(|s| Some(onoff(s.p.dv, "-dv", "direct visibility on", "direct visibility off"))),
        syntax: "-dv[+-]", help: "light sources visible" },
    Opt { key: "ds", progs: BOTH, group: Group::Render,
        kind: Kind::Values("ds", "f", |s, a| { s.p.ds = af(a, 0); Ok(()) }),
        show: Some(|s| Some(format!("-ds {}\t\t\t# direct sampling\n", f6(s.p.ds)))),
        syntax: "-ds frac", help: "source subdivision size ratio" },
    Opt { key: "st", progs: BOTH, group: Group::Render,
        kind: Kind::Values("st", "f", |s, a| { s.p.st = af(a, 0); Ok(()) }),
        show: Some(|s| Some(format!("-st {}\t\t\t# specular threshold\n", f6(s.p.st)))),
        syntax: "-st frac", help: "specular sampling threshold" },
    Opt { key: "ss", progs: BOTH, group: Group::Render,
        kind: Kind::Values("ss", "f", |s, a| { s.p.ss = af(a, 0); Ok(()) }),
        show: Some(|s| Some(format!("-ss {}\t\t\t# specular sampling\n", f6(s.p.ss)))),
        syntax: "-ss samp", help: "specular sampling" },
    Opt { key: "lr", progs: BOTH, group: Group::Render,
        kind: Kind::Values("lr", "i", |s, a| { s.p.lr = ai(a, 0); Ok(()) }),
        show: Some(|s| Some(format!("-lr {:<9}\t\t\t# limit reflection{}\n", s.p.lr, if s.p.lr <= 0 { " (Russian roulette)" } else { "" }))),
        syntax: "-lr N", help: "reflection limit (<=0: Russian roulette)" },
    Opt { key: "lw", progs: BOTH, group: Group::Render,
        kind: Kind::Values("lw", "f", |s, a| { s.p.lw = af(a, 0); Ok(()) }),
        show: Some(|s| Some(format!("-lw {}\t\t\t# limit weight\n", e2(s.p.lw)))),
        syntax: "-lw frac", help: "minimum ray weight" },
    Opt { key: "i", progs: BOTH, group: Group::Render,
        kind: Kind::Bool("i", |s| s.p.irradiance, |s, v| s.p.irradiance = v),
        show: Some(|s| Some(onoff(s.p.irradiance, "-i", "irradiance calculation on", "irradiance calculation off"))),
        syntax: "-i[+-]", help: "irradiance at the first surface" },
    Opt { key: "av", progs: BOTH, group: Group::Render,
        kind: Kind::Values("av", "fff", |s, a| { s.p.av = [af(a, 0), af(a, 1), af(a, 2)]; Ok(()) }),
        show: Some(|s| Some(format!("-av {} {} {}\t# ambient value\n", f6(s.p.av[0]), f6(s.p.av[1]), f6(s.p.av[2])))),
        syntax: "-av r g b", help: "ambient value" },
    Opt { key: "aw", progs: BOTH, group: Group::Render,
        kind: Kind::Values("aw", "i", |s, a| { s.p.aw = ai(a, 0); Ok(()) }),
        show: Some(|s| Some(format!("-aw {:<9}\t\t\t# ambient value weight\n", s.p.aw))),
        syntax: "-aw N", help: "ambient value weight" },
    Opt { key: "aa", progs: BOTH, group: Group::Render,
        kind: Kind::Values("aa", "f", |s, a| { s.p.aa = af(a, 0); Ok(()) }),
        show: Some(|s| Some(format!("-aa {}\t\t\t# ambient accuracy\n", f6(s.p.aa)))),
        syntax: "-aa frac", help: "ambient accuracy" },
    Opt { key: "ar", progs: BOTH, group: Group::Render,
        kind: Kind::Values("ar", "i", |s, a| { s.p.ar = ai(a, 0); Ok(()) }),
        show: Some(|s| Some(format!("-ar {:<9}\t\t\t# ambient resolution\n", s.p.ar))),
        syntax: "-ar N", help: "ambient resolution" },
    Opt { key: "ad", progs: BOTH, group: Group::Render,
        kind: Kind::Values("ad", "i", |s, a| { s.p.ad = ai(a, 0); Ok(()) }),
        show: Some(|s| Some(format!("-ad {:<9}\t\t\t# ambient divisions\n", s.p.ad))),
        syntax: "-ad N", help: "ambient divisions" },
    Opt { key: "as", progs: BOTH, group: Group::Render,
        kind: Kind::Values("as", "i", |s, a| { s.p.as_ = ai(a, 0); Ok(()) }),
        show: Some(|s| Some(format!("-as {:<9}\t\t\t# ambient super-samples\n", s.p.as_))),
        syntax: "-as N", help: "ambient super-samples" },
    Opt { key: "ab", progs: BOTH, group: Group::Render,
        kind: Kind::Values("ab", "i", |s, a| { s.p.ab = ai(a, 0); Ok(()) }),
        show: Some(|s| Some(format!("-ab {:<9}\t\t\t# ambient bounces\n", s.p.ab))),
        syntax: "-ab N", help: "ambient bounces" },
    Opt { key: "amblist", progs: BOTH, group: Group::Render,
        kind: Kind::Custom(|s, a| {
            if matches!(a[0].as_str(), "-ai" | "-ae" | "-aI" | "-aE") { cust_modlist(s, a, true) } else { Ok(None) }
        }),
        show: None,
        syntax: "-ai/-ae mod, -aI/-aE file", help: "ambient include/exclude modifier list" },
    Opt { key: "af", progs: BOTH, group: Group::Render,
        kind: Kind::Values("af", "s", |s, a| { s.p.af = Some(a[0].clone()); Ok(()) }),
        show: None,
        syntax: "-af file", help: "ambient cache file" },
    Opt { key: "me", progs: BOTH, group: Group::Render,
        kind: Kind::Values("me", "fff", |s, a| { s.p.me = [af(a, 0), af(a, 1), af(a, 2)]; Ok(()) }),
        show: Some(|s| Some(format!("-me {} {} {}\t# mist extinction coefficient\n", e2(s.p.me[0]), e2(s.p.me[1]), e2(s.p.me[2])))),
        syntax: "-me r g b", help: "mist extinction coefficient" },
    Opt { key: "ma", progs: BOTH, group: Group::Render,
        kind: Kind::Values("ma", "fff", |s, a| { s.p.ma = [af(a, 0), af(a, 1), af(a, 2)]; Ok(()) }),
        show: Some(|s| Some(format!("-ma {} {} {}\t# mist scattering albedo\n", f6(s.p.ma[0]), f6(s.p.ma[1]), f6(s.p.ma[2])))),
        syntax: "-ma r g b", help: "mist scattering albedo" },
    Opt { key: "mg", progs: BOTH, group: Group::Render,
        kind: Kind::Values("mg", "f", |s, a| { s.p.mg = af(a, 0); Ok(()) }),
        show: Some(|s| Some(format!("-mg {}\t\t\t# mist scattering eccentricity\n", f6(s.p.mg)))),
        syntax: "-mg g", help: "mist scattering eccentricity" },
    Opt { key: "ms", progs: BOTH, group: Group::Render,
        kind: Kind::Values("ms", "f", |s, a| { s.p.ms = af(a, 0); Ok(()) }),
        show: Some(|s| Some(format!("-ms {}\t\t\t# mist sampling distance\n", f6(s.p.ms)))),
        syntax: "-ms dist", help: "mist sampling distance" },
    Opt { key: "calfile", progs: BOTH, group: Group::Render,
        kind: Kind::Values("f", "s", |s, a| { s.p.cal_defs.push((true, a[0].clone())); Ok(()) }),
        show: None,
        syntax: "-f file.cal", help: "load function file" },
    Opt { key: "calexpr", progs: BOTH, group: Group::Render,
        kind: Kind::Custom(|s, a| {
            if a[0] != "-e" || !values_ok(&a[1..], "s") || !(a[1].contains('=') || a[1].contains(':')) {
                return Ok(None);
            }
            s.p.cal_defs.push((false, a[1].clone()));
            Ok(Some(2))
        }),
        show: None,
        syntax: "-e expr", help: "add function definitions (expr has '=' or ':')" },
    Opt { key: "cs", progs: BOTH, group: Group::Render,
        kind: Kind::Custom(|s, a| {
            if a[0] != "-cs" || !values_ok(&a[1..], "i") {
                return Ok(None);
            }
            let n = rayio::atoi(&a[1]);
            if n > 3 {
                return Err(s.fatal(&format!("spectral sampling (-cs {n}) is not supported: only 3 colour samples")));
            }
            if n < 3 {
                return Err(s.fatal("unsupported spectral sampling"));
            }
            Ok(Some(2))
        }),
        show: None,
        syntax: "-cs N", help: "colour samples (only 3 supported)" },
    Opt { key: "cw", progs: BOTH, group: Group::Render,
        kind: Kind::Values("cw", "ff", |s, a| { s.cw = [af(a, 0), af(a, 1)]; Ok(()) }),
        show: None,
        syntax: "-cw wmin wmax", help: "spectral range (nm; no effect with 3 samples)" },
    Opt { key: "am", progs: BOTH, group: Group::Render,
        kind: Kind::Custom(|s, a| {
            if a[0] != "-am" {
                return Ok(None);
            }
            if !values_ok(&a[1..], "f") || rayio::atof(&a[1]) <= 0.0 {
                return Err(s.fatal("invalid max photon search radius"));
            }
            s.am = rayio::atof(&a[1]);
            Ok(Some(2))
        }),
        show: Some(|s| Some(format!("-am {:.1}\t\t\t\t# max photon search radius\n", s.am))),
        syntax: "-am dist", help: "max photon search radius (photon maps are not supported)" },
    Opt { key: "pmap", progs: BOTH, group: Group::Render,
        kind: Kind::Custom(|s, a| {
            if matches!(a[0].as_str(), "-ap" | "-apD" | "-apC" | "-apP" | "-ac" | "-aC") {
                return Err(s.fatal(&format!("photon mapping option '{}' is not supported", a[0])));
            }
            Ok(None)
        }),
        show: None,
        syntax: "-ap file [N]", help: "photon map (not supported: rejected)" },
    // ---- view options (rpict) ----
    Opt { key: "view", progs: RP, group: Group::View,
        kind: Kind::Custom(|s, a| {
            if !a[0].starts_with("-v") {
                return Ok(None);
            }
            match parse_view_arg(&mut s.view, a) {
                Ok(0) => Ok(None),
                Ok(n) => Ok(Some(n)),
                Err(e) if e.starts_with("cannot open") => Err(s.system(&format!("{e}: No such file or directory"))),
                Err(e) => Err(s.fatal(&e)),
            }
        }),
        show: Some(|s| {
            let v = &s.view;
            Some(format!(
                "{}-vp {} {} {}\t# view point\n-vd {} {} {}\t# view direction\n-vu {} {} {}\t# view up\n-vh {}\t\t\t# view horizontal size\n-vv {}\t\t\t# view vertical size\n-vo {}\t\t\t# view fore clipping plane\n-va {}\t\t\t# view aft clipping plane\n-vs {}\t\t\t# view shift\n-vl {}\t\t\t# view lift\n",
                view_type_line(v),
                f6(v.vp[0]), f6(v.vp[1]), f6(v.vp[2]),
                f6(v.vdir[0]), f6(v.vdir[1]), f6(v.vdir[2]),
                f6(v.vup[0]), f6(v.vup[1]), f6(v.vup[2]),
                f6(v.horiz), f6(v.vert), f6(v.vfore), f6(v.vaft), f6(v.hoff), f6(v.voff)
            ))
        }),
        syntax: "-vt? -vp -vd -vu -vh -vv -vo -va -vs -vl -vf", help: "view (see view.rs)" },
    // ---- program options ----
    Opt { key: "w", progs: BOTH, group: Group::Program,
        kind: Kind::Bool("w", |s| s.p.warnings, |s, v| s.p.warnings = v),
        show: Some(|s| Some(onoff(s.p.warnings, "-w", "warning messages on", "warning messages off"))),
        syntax: "-w[+-]", help: "warning messages" },
    Opt { key: "I", progs: RT, group: Group::Program,
        kind: Kind::Bool("I", |s| s.imm_irrad, |s, v| s.imm_irrad = v),
        show: Some(|s| if s.imm_irrad { Some("-I+\t\t\t\t# immediate irradiance on\n".into()) } else { None }),
        syntax: "-I[+-]", help: "irradiance at the input point and direction" },
    Opt { key: "n", progs: BOTH, group: Group::Program,
        kind: Kind::Values("n", "i", |s, a| {
            let n = rayio::atoi(&a[0]);
            if n <= 0 {
                return Err(s.fatal("bad number of processes"));
            }
            s.p.nproc = n as usize;
            Ok(())
        }),
        show: Some(|s| if s.prog == Prog::Rtrace { Some(format!("-n {:<2}\t\t\t\t# number of rendering processes\n", s.p.nproc)) } else { None }),
        syntax: "-n N", help: "worker threads" },
    Opt { key: "x", progs: BOTH, group: Group::Program,
        kind: Kind::Values("x", "i", |s, a| { s.xres = rayio::atoi(&a[0]); Ok(()) }),
        show: Some(|s| Some(if s.prog == Prog::Rtrace {
            format!("-x {:<9}\t\t\t# {}\n", s.xres, if s.xres != 0 && s.yres != 0 { "x resolution" } else { "flush interval" })
        } else {
            format!("-x  {:<9}\t\t\t# x resolution\n", s.xres)
        })),
        syntax: "-x N", help: "x resolution (rtrace: flush interval)" },
    Opt { key: "y", progs: BOTH, group: Group::Program,
        kind: Kind::Values("y", "i", |s, a| { s.yres = rayio::atoi(&a[0]); Ok(()) }),
        show: Some(|s| Some(if s.prog == Prog::Rtrace {
            format!("-y {:<9}\t\t\t# y resolution\n", s.yres)
        } else {
            format!("-y  {:<9}\t\t\t# y resolution\n", s.yres)
        })),
        syntax: "-y N", help: "y resolution" },
    Opt { key: "ld", progs: RT, group: Group::Program,
        kind: Kind::Bool("ld", |s| s.lim_dist, |s, v| s.lim_dist = v),
        show: Some(|s| Some(onoff(s.lim_dist, "-ld", "limit distance on", "limit distance off"))),
        syntax: "-ld[+-]", help: "limit ray length to the direction's magnitude" },
    Opt { key: "h", progs: RT, group: Group::Program,
        kind: Kind::Bool("h", |s| s.header, |s, v| s.header = v),
        show: Some(|s| Some(if s.header { "-h+\t\t\t\t# output header\n".into() } else { "-h-\t\t\t\t# no header\n".into() })),
        syntax: "-h[+-]", help: "output header" },
    Opt { key: "fmt", progs: RT, group: Group::Program,
        kind: Kind::Custom(|s, a| {
            let w: Vec<char> = a[0].chars().collect();
            if w.len() < 3 || w.len() > 4 || w[1] != 'f' {
                return Ok(None);
            }
            let inf = match w[2] {
                'a' | 'f' | 'd' => Format::from_char(w[2]),
                _ => None,
            };
            let Some(inf) = inf else { return Ok(None) };
            let outf = if w.len() == 4 {
                match Format::from_char(w[3]) {
                    Some(f) => f,
                    None => return Ok(None),
                }
            } else {
                inf
            };
            s.in_fmt = inf;
            s.out_fmt = outf;
            Ok(Some(1))
        }),
        show: Some(|s| Some(format!(
            "-f{}{}\t\t\t\t# format input/output = {}/{}\n",
            s.in_fmt.as_char(), s.out_fmt.as_char(), format_name(s, s.in_fmt), format_name(s, s.out_fmt)
        ))),
        syntax: "-f{a,f,d}[a,f,d,c]", help: "input/output format" },
    Opt { key: "o", progs: RT, group: Group::Program,
        kind: Kind::Custom(|s, a| {
            match a[0].strip_prefix("-o") {
                Some(spec) => { s.out_spec = spec.to_string(); Ok(Some(1)) }
                None => Ok(None),
            }
        }),
        show: Some(|s| Some(format!("-o{:<9}\t\t\t# output{}\n", s.out_spec, out_letters_comment(&s.out_spec)))),
        syntax: "-o<spec>", help: "output values (o d v V w W l L c p n N s m M r x R X ~ t T)" },
    Opt { key: "color", progs: BOTH, group: Group::Program,
        kind: Kind::Custom(|s, a| {
            let rt = s.prog == Prog::Rtrace;
            match a[0].as_str() {
                "-pRGB" => { s.prims = Some(Prims::Std); s.sens = None; Ok(Some(1)) }
                "-pXYZ" => { s.prims = Some(Prims::Xyz); s.sens = None; Ok(Some(1)) }
                "-pc" if values_ok(&a[1..], "ffffffff") => {
                    pc_values(s, &a[1..9])?;
                    s.sens = None;
                    Ok(Some(9))
                }
                "-pY" if rt => { s.sens = Some(Sens::Photopic); Ok(Some(1)) }
                "-pS" if rt => { s.sens = Some(Sens::Scotopic); Ok(Some(1)) }
                "-pM" if rt => { s.sens = Some(Sens::Melanopic); Ok(Some(1)) }
                "-pA" if rt => { s.sens = Some(Sens::Mean); Ok(Some(1)) }
                _ => Ok(None),
            }
        }),
        show: Some(show_color),
        syntax: "-pRGB -pXYZ -pY -pS -pM -pA -pc x y ×4", help: "output colour space (rpict: RGB, XYZ, c)" },
    Opt { key: "co", progs: RT, group: Group::Program,
        kind: Kind::Bool("co", |s| s.prims.is_none() && s.sens.is_none(), |s, v| {
            if v {
                s.prims = None;
                s.sens = None;
            } else if s.prims.is_none() {
                s.prims = Some(Prims::Std);
            }
        }),
        show: None,
        syntax: "-co[+-]", help: "spectral output (no effect with 3 samples)" },
    Opt { key: "tracelist", progs: RT, group: Group::Program,
        kind: Kind::Custom(|s, a| {
            if matches!(a[0].as_str(), "-ti" | "-te" | "-tI" | "-tE") { cust_modlist(s, a, false) } else { Ok(None) }
        }),
        show: None,
        syntax: "-ti/-te mod, -tI/-tE file", help: "trace include/exclude modifier list" },
    Opt { key: "pa", progs: RP, group: Group::Program,
        kind: Kind::Values("pa", "f", |s, a| { s.pa = af(a, 0); Ok(()) }),
        show: Some(|s| Some(format!("-pa {}\t\t\t# pixel aspect ratio\n", f6(s.pa)))),
        syntax: "-pa aspect", help: "pixel aspect ratio (0: keep both resolutions)" },
    Opt { key: "pj", progs: RP, group: Group::Program,
        kind: Kind::Values("pj", "f", |s, a| { s.pj = af(a, 0); Ok(()) }),
        show: Some(|s| Some(format!("-pj {}\t\t\t# pixel jitter\n", f6(s.pj)))),
        syntax: "-pj frac", help: "pixel jitter" },
    Opt { key: "pm", progs: RP, group: Group::Program,
        kind: Kind::Values("pm", "f", |s, a| { s.pm = af(a, 0); Ok(()) }),
        show: Some(|s| Some(format!("-pm {}\t\t\t# pixel motion\n", f6(s.pm)))),
        syntax: "-pm frac", help: "pixel motion blur" },
    Opt { key: "pd", progs: RP, group: Group::Program,
        kind: Kind::Values("pd", "f", |s, a| { s.pd = af(a, 0); Ok(()) }),
        show: Some(|s| Some(format!("-pd {}\t\t\t# pixel depth-of-field\n", f6(s.pd)))),
        syntax: "-pd dia", help: "depth-of-field aperture diameter" },
    Opt { key: "ps", progs: RP, group: Group::Program,
        kind: Kind::Values("ps", "i", |s, a| { s.ps = ai(a, 0); Ok(()) }),
        show: Some(|s| Some(format!("-ps {:<9}\t\t\t# pixel sample\n", s.ps))),
        syntax: "-ps N", help: "pixel sample spacing" },
    Opt { key: "pt", progs: RP, group: Group::Program,
        kind: Kind::Values("pt", "f", |s, a| { s.pt = af(a, 0); Ok(()) }),
        show: Some(|s| Some(format!("-pt {}\t\t\t# pixel threshold\n", f6(s.pt)))),
        syntax: "-pt frac", help: "pixel interpolation threshold" },
    Opt { key: "t", progs: RP, group: Group::Program,
        kind: Kind::Values("t", "i", |s, a| { s.report = rayio::atoi(&a[0]); Ok(()) }),
        show: Some(|s| Some(format!("-t  {:<9}\t\t\t# time between reports\n", s.report))),
        syntax: "-t sec", help: "seconds between progress reports" },
    Opt { key: "S", progs: RP, group: Group::Program,
        kind: Kind::Values("S", "i", |s, a| { s.seq = rayio::atoi(&a[0]); Ok(()) }),
        show: None,
        syntax: "-S n", help: "view sequence from stdin, frames numbered from n" },
    Opt { key: "out", progs: RP, group: Group::Program,
        kind: Kind::Values("o", "s", |s, a| { s.out = Some(a[0].clone()); Ok(()) }),
        show: None,
        syntax: "-o fspec", help: "output file (printf %d with -S)" },
    Opt { key: "z", progs: RP, group: Group::Program,
        kind: Kind::Values("z", "s", |s, a| { s.zfile = Some(a[0].clone()); Ok(()) }),
        show: None,
        syntax: "-z fspec", help: "depth output file" },
    Opt { key: "r", progs: RP, group: Group::Program,
        kind: Kind::Values("r", "s", |s, a| { s.recover = Some(a[0].clone()); s.recover_ow = false; Ok(()) }),
        show: None,
        syntax: "-r file", help: "recover from a partial picture" },
    Opt { key: "ro", progs: RP, group: Group::Program,
        kind: Kind::Values("ro", "s", |s, a| {
            s.recover = Some(a[0].clone());
            s.out = Some(a[0].clone());
            s.recover_ow = true;
            Ok(())
        }),
        show: None,
        syntax: "-ro file", help: "recover and write back to the same file" },
    Opt { key: "errfile", progs: BOTH, group: Group::Program,
        kind: Kind::Values("e", "s", |s, a| { s.error_file = Some(a[0].clone()); Ok(()) }),
        show: None,
        syntax: "-e file", help: "error output file (appended)" },
    Opt { key: "persist", progs: BOTH, group: Group::Program,
        kind: Kind::Custom(|s, a| {
            if a[0] == "-P" || a[0] == "-PP" {
                return Err(s.fatal(&format!("persistent mode ({}) is not supported", a[0])));
            }
            Ok(None)
        }),
        show: None,
        syntax: "-P file, -PP file", help: "persistent mode (not supported: rejected)" },
    Opt { key: "g", progs: BOTH, group: Group::Program,
        kind: Kind::Bool("g", |s| s.p.gpu == Some(true), |s, v| s.p.gpu = Some(v)),
        show: None,
        syntax: "-g[+-]", help: "GPU backend on/off (default: automatic; bare -g toggles, from automatic = on)" },
];

/// `-defaults` line order for rtrace (keys into [`OPTIONS`]).
const RTRACE_DEFAULTS_ORDER: &[&str] = &["w", "I", "n", "x", "y", "ld", "h", "fmt", "o", "color"];
/// `-defaults` line order for rpict.
const RPICT_DEFAULTS_ORDER: &[&str] =
    &["view", "x", "y", "color", "pa", "pj", "pm", "pd", "ps", "pt", "t", "w"];
/// The shared rendering options' lines (`print_rdefaults`), after the above.
const RENDER_DEFAULTS_ORDER: &[&str] = &[
    "i", "u", "bv", "dt", "dc", "dj", "ds", "dr", "dp", "dv", "ss", "st", "av", "aw", "ab", "aa", "ar", "ad", "as",
    "me", "ma", "mg", "ms", "lr", "lw", "am",
];

fn defaults_text(st: &St) -> String {
    let first = if st.prog == Prog::Rtrace { RTRACE_DEFAULTS_ORDER } else { RPICT_DEFAULTS_ORDER };
    let mut s = String::new();
    for key in first.iter().chain(RENDER_DEFAULTS_ORDER) {
        if let Some(o) = OPTIONS.iter().find(|o| o.key == *key) {
            if let Some(show) = o.show {
                if let Some(line) = show(st) {
                    s.push_str(&line);
                }
            }
        }
    }
    s
}

fn features(prog: Prog, name: &str, args: &[String]) -> Parsed<()> {
    let own = if prog == Prog::Rtrace { RTRACE_FEATURES } else { RPICT_FEATURES };
    let list: Vec<&str> = COMMON_FEATURES.iter().chain(own).copied().collect();
    let mut out = String::new();
    if args.is_empty() {
        for f in &list {
            out.push_str(f);
            out.push('\n');
        }
    }
    let find = |feat: &str| -> Option<&str> {
        let key = feat.split('=').next().unwrap_or("");
        if key.is_empty() {
            return None;
        }
        list.iter().copied().find(|f| f.split('=').next() == Some(key))
    };
    for a in args {
        if a.is_empty() {
            continue;
        }
        let ok = if let Some((_, req)) = a.split_once('=') {
            match find(a).and_then(|f| f.split_once('=').map(|(_, subs)| subs)) {
                Some(subs) => {
                    let have: Vec<&str> = subs.split(',').collect();
                    req.split(',').filter(|r| !r.is_empty()).all(|r| have.contains(&r))
                }
                None => false,
            }
        } else {
            match find(a) {
                Some(f) => {
                    if f.contains('=') {
                        out.push_str(f);
                        out.push('\n');
                    }
                    true
                }
                None => false,
            }
        };
        if !ok {
            return Parsed::Features { stdout: out, error: Some(format!("{name}: missing feature - {a}\n")) };
        }
    }
    Parsed::Features { stdout: out, error: None }
}

fn prog_name(argv: &[String], prog: Prog) -> String {
    let default = if prog == Prog::Rtrace { "rtrace" } else { "rpict" };
    match argv.first() {
        Some(a) if !a.is_empty() => a.rsplit('/').next().unwrap_or(default).to_string(),
        _ => default.to_string(),
    }
}

/// Expand `@file` / `$VAR` at `av[i]` in place (Radiance `expandarg`).
/// Returns Ok(true) if something was expanded.
fn expand_at(av: &mut Vec<String>, i: usize, name: &str) -> Result<bool, String> {
    let w = &av[i];
    let words: Vec<String> = if let Some(f) = w.strip_prefix('@') {
        match std::fs::read(f) {
            Ok(b) if !f.is_empty() => String::from_utf8_lossy(&b).split_ascii_whitespace().map(|s| s.to_string()).collect(),
            _ => return Err(format!("{name}: system - cannot expand '{w}': No such file or directory")),
        }
    } else if let Some(v) = w.strip_prefix('$') {
        match std::env::var(v) {
            Ok(val) => val.split_ascii_whitespace().map(|s| s.to_string()).collect(),
            Err(_) => return Err(format!("{name}: system - cannot expand '{w}': No such file or directory")),
        }
    } else {
        return Ok(false);
    };
    av.splice(i..i + 1, words);
    Ok(true)
}

type ParseOut = (St, Vec<String>, Vec<String>);

/// The shared option loop. `Ok(Ok(..))`: state, scene words, command line;
/// `Ok(Err(p))`: an early answer (-defaults, -version, -features).
fn run_parser(prog: Prog, argv: &[String]) -> Result<Result<ParseOut, Parsed<()>>, String> {
    let name = prog_name(argv, prog);
    let mut av: Vec<String> = argv.to_vec();
    if av.is_empty() {
        av.push(name.clone());
    }
    if av.len() > 1 && av[1] == "-features" {
        return Ok(Err(features(prog, &name, &av[2..])));
    }
    let mut st = St::new(prog, &name);
    let mask = if prog == Prog::Rtrace { RT } else { RP };
    let mut i = 1;
    let mut expansions = 0usize;
    while i < av.len() {
        while expand_at(&mut av, i, &name)? {
            expansions += 1;
            if expansions > 4096 {
                return Err(format!("{name}: system - cannot expand '{}': too many expansions", argv.get(i).map(String::as_str).unwrap_or("")));
            }
            if i >= av.len() {
                break;
            }
        }
        if i >= av.len() || !av[i].starts_with('-') {
            break;
        }
        let w = av[i].as_str();
        if w == "-version" {
            return Ok(Err(Parsed::Version(format!("{VERSION_ID}\n"))));
        }
        if w == "-defaults" || w == "-help" {
            return Ok(Err(Parsed::Defaults(defaults_text(&st))));
        }
        let mut used = None;
        for group in [Group::Render, Group::View, Group::Program] {
            for o in OPTIONS.iter().filter(|o| o.group == group && o.progs & mask != 0) {
                used = try_option(o, &mut st, &av[i..])?;
                if used.is_some() {
                    break;
                }
            }
            if used.is_some() {
                break;
            }
        }
        match used {
            Some(n) => i += n.max(1),
            None => return Err(st.fatal(&format!("command line error at '{}'", av[i]))),
        }
    }
    // The scene words (expanded too, as an extension for multiple .rad files).
    let mut j = i;
    while j < av.len() {
        if !expand_at(&mut av, j, &name)? {
            j += 1;
        }
        expansions += 1;
        if expansions > 8192 {
            break;
        }
    }
    let cmd = av[..i.min(av.len())].to_vec();
    let scene = av[i.min(av.len())..].to_vec();
    Ok(Ok((st, scene, cmd)))
}

/// Re-type an early answer of [`run_parser`] (never `Run`).
fn convert<T>(p: Parsed<()>) -> Parsed<T> {
    match p {
        Parsed::Run(()) => Parsed::Defaults(String::new()),
        Parsed::Defaults(s) => Parsed::Defaults(s),
        Parsed::Version(s) => Parsed::Version(s),
        Parsed::Features { stdout, error } => Parsed::Features { stdout, error },
    }
}

fn try_option(o: &Opt, st: &mut St, a: &[String]) -> Result<Option<usize>, String> {
    match o.kind {
        Kind::Values(name, pat, apply) => {
            if a[0].len() != name.len() + 1 || &a[0][1..] != name || !values_ok(&a[1..], pat) {
                return Ok(None);
            }
            apply(st, &a[1..1 + pat.len()])?;
            Ok(Some(1 + pat.len()))
        }
        Kind::Bool(name, get, set) => {
            let Some(rest) = a[0].strip_prefix('-').and_then(|w| w.strip_prefix(name)) else {
                return Ok(None);
            };
            let v = match rest {
                "" => !get(st),
                "+" | "1" => true,
                "-" | "0" => false,
                _ => return Ok(None),
            };
            set(st, v);
            Ok(Some(1))
        }
        Kind::Custom(f) => f(st, a),
    }
}

#[cfg(test)]
mod tests;
