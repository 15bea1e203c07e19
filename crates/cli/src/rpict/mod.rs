//! `candela rpict`: Radiance's rpict driver (`rpmain.c`, `rpict.c`):
//! views, picture size, adaptive pixel sampling, small-source drawing,
//! RGBE/XYZE output with Radiance's header, depth files, recovery and view
//! sequences. See `docs/rpict.md` for the choices made where Radiance's
//! behaviour could not (or should not) be copied.
//!
//! Flow of one run: parse (options.rs), set up the command-line view (bad
//! views fail here, before anything is written), load the scene once, write
//! the common header (stdout) and render the frame or, with `-S`, one frame
//! per view line read from standard input. Each frame is sampled band by band
//! ([`sampler`]): a band's pixels are traced in large parallel batches, then
//! its scanlines are written top to bottom.
//!
//! Random numbers: a pixel's primary ray uses the random stream numbered by
//! its Hilbert index ([`util::pixnumber`], Radiance's `samplendx`), the same
//! in every frame (as in Radiance); its jitter (`-pj`), motion (`-pm`) and
//! aperture (`-pd`) numbers come from a second stream keyed by the pixel and
//! the frame, so jitter changes from frame to frame. With `-u-` (the
//! default, seed 0) a picture is repeatable (up to the irradiance cache, whose
//! contents depend on thread timing).
//!
//! Failed pixels (non-finite results) are written as magenta
//! ([`FAIL_COLOR`]), counted and reported at the end; sampling decisions use
//! black for them.

mod sampler;
mod srcdraw;
mod util;

use crate::load;
use crate::options::{self, Parsed, RpictArgs};
use candela_io::header::{HeaderBuilder, FMT_RGBE, FMT_XYZE, MAGIC, STD_PRIMARIES};
use candela_io::picture::{PictureReader, PictureWriter};
use candela_io::rayio::OutputColor;
use candela_io::view::{self, View, FTINY};
use candela_render::{Backend, ColorSpace, PrimaryRay, Renderer, TraceMode, Traced};
use glam::DVec3;
use sampler::{Memo, Params, Samp, WalkState};
use std::io::{BufRead, IsTerminal, Seek, SeekFrom, Write};
use std::time::Instant;
use util::emsg;

/// Output value of a pixel whose computation failed (output units).
pub const FAIL_COLOR: [f32; 3] = [1000.0, 0.0, 1000.0];

/// Largest `-ps` (`MAXDIV`).
const MAXDIV: i32 = 16;

/// Pixels per sampling band (about): bigger bands give bigger batches.
const BAND_PIXELS: usize = 1 << 16;

/// Smallest batch per worker thread: when fewer pixels are certainly needed,
/// likely ones are traced as well.
const BATCH_PER_THREAD: usize = 64;

/// A fatal error: message (full text, no newline) and exit code.
struct Fail {
    msg: String,
    code: i32,
}

fn fatal(m: impl AsRef<str>) -> Fail {
    Fail { msg: format!("rpict: fatal - {}", m.as_ref()), code: 1 }
}

fn system(m: impl AsRef<str>) -> Fail {
    Fail { msg: format!("rpict: system - {}", m.as_ref()), code: 2 }
}

fn warn(on: bool, m: impl AsRef<str>) {
    if on {
        emsg(&format!("rpict: warning - {}\n", m.as_ref()));
    }
}

/// Entry point; `argv[0]` is the program name (`rpict`).
pub fn main(argv: &[String]) -> i32 {
    let t0 = Instant::now();
    let parsed = match options::parse_rpict(argv) {
        Ok(p) => p,
        Err(e) => {
            let code = if e.contains(": system - ") { 2 } else { 1 };
            emsg(&format!("{e}\n"));
            emsg(&util::report_line(0, 0.0, 0));
            return code;
        }
    };
    match parsed {
        Parsed::Defaults(s) | Parsed::Version(s) => {
            print!("{s}");
            0
        }
        Parsed::Features { stdout, error } => {
            print!("{stdout}");
            match error {
                Some(e) => {
                    eprint!("{e}");
                    1
                }
                None => 0,
            }
        }
        Parsed::Run(a) => {
            let mut run = Run { nrays: 0, pct: 0.0, t0, ..Run::default() };
            match run.run(a, argv) {
                Ok(()) => 0,
                Err(f) => {
                    run.clear_progress();
                    if f.msg.is_empty() {
                        return f.code; // -e file could not be opened (Radiance quits silently)
                    }
                    emsg(&format!("{}\n", f.msg));
                    emsg(&util::report_line(run.nrays, run.pct, t0.elapsed().as_secs()));
                    f.code
                }
            }
        }
    }
}

/// How traced RGB becomes output values (`scolor_out`).
#[derive(Clone, Copy)]
enum Conv {
    Rgb,
    Xyz,
}

impl Conv {
    fn apply(self, v: DVec3) -> [f32; 3] {
        match self {
            Conv::Rgb => [v.x as f32, v.y as f32, v.z as f32],
            Conv::Xyz => {
                let (c, _) = OutputColor::Xyz.convert(v.to_array(), true);
                [c[0] as f32, c[1] as f32, c[2] as f32]
            }
        }
    }
}

/// Run-wide state.
struct Run {
    /// Rays traced (primary and source-drawing rays).
    nrays: u64,
    /// Percentage done of the current frame.
    pct: f64,
    t0: Instant,
    /// Seconds (since start) of the last `-t` report.
    last_report: u64,
    report_secs: u64,
    /// `fillscanline`'s call counter, which Radiance keeps across frames.
    nc: u64,
    /// Frames started (keys the jitter streams).
    frame_counter: u64,
    /// Failed pixels written.
    failed: u64,
    warnings: bool,
    tty: bool,
    progress_shown: bool,
    stats: bool,
    psample: i32,
    conv: Option<Conv>,
}

impl Default for Run {
    fn default() -> Self {
        Run {
            nrays: 0,
            pct: 0.0,
            t0: Instant::now(),
            last_report: 0,
            report_secs: 0,
            nc: 0,
            frame_counter: 0,
            failed: 0,
            warnings: true,
            tty: false,
            progress_shown: false,
            stats: false,
            psample: 4,
            conv: None,
        }
    }
}

/// One frame's settings.
struct Frame<'v> {
    view: &'v View,
    /// The previous view, for `-pm` (Radiance's `lastview`), if any.
    last: Option<&'v View>,
    hres: usize,
    vres: usize,
    pj: f64,
    pm: f64,
    pd: f64,
    pt: f64,
    use_z: bool,
    srcdraw: bool,
}

impl Run {
    fn run(&mut self, mut a: RpictArgs, argv: &[String]) -> Result<(), Fail> {
        self.warnings = a.params.warnings;
        self.report_secs = a.report_secs.max(0) as u64;
        self.stats = std::env::var_os("CANDELA_RPICT_STATS").is_some();
        if self.warnings {
            for w in &a.warnings {
                emsg(w);
            }
        }
        // the command-line view must be good before anything else happens
        a.view.setup().map_err(fatal)?;
        if let Some(ef) = &a.error_file {
            match std::fs::OpenOptions::new().append(true).create(true).open(ef) {
                Ok(mut f) => {
                    let _ = f.write_all(a.error_banner(std::process::id()).as_bytes());
                    util::set_error_file(f);
                }
                Err(_) => return Err(Fail { msg: String::new(), code: 2 }),
            }
        }
        self.tty = std::io::stderr().is_terminal() && self.report_secs == 0 && a.error_file.is_none();
        // pixel sampling limits
        self.psample = a.ps;
        if self.psample < 1 {
            self.psample = 1;
        } else if self.psample > MAXDIV {
            warn(self.warnings, format!("pixel sampling reduced from {} to {}", self.psample, MAXDIV));
            self.psample = MAXDIV;
        }
        let (conv, prims, xyz) = match &a.params.color_space {
            ColorSpace::Xyz => (Conv::Xyz, None, true),
            ColorSpace::Custom(p) => (Conv::Rgb, Some(*p), false),
            _ => (Conv::Rgb, Some(STD_PRIMARIES), false),
        };
        self.conv = Some(conv);
        a.params.seed = load::seed(a.params.uncorrelated);
        a.params.nproc = load::threads(argv, a.params.nproc);
        a.params.eff_dist = a.depth_out.is_some();
        let rd = load::renderer("rpict", &a.scene, a.params.clone()).map_err(|e| Fail { code: load::exit_code(&e), msg: e })?;
        let backend_box = load::backend("rpict", &rd, a.params.gpu).map_err(|e| Fail { msg: e, code: 1 })?;
        let backend: &dyn Backend = backend_box.as_ref();
        // the header common to all frames
        let mut hb = HeaderBuilder::new(None);
        hb.copy_lines(&rd.world.header).command(&a.command_line).software(options::VERSION_ID);
        let common = hb.as_str().to_string();
        let stdout = std::io::stdout();
        let mut so = std::io::BufWriter::with_capacity(1 << 16, stdout.lock());
        let pout = a.out_spec.clone();
        if pout.is_none() {
            so.write_all(common.as_bytes()).map_err(|e| system(format!("write error: {}", util::strerror(&e))))?;
        }
        let zout = a.depth_out.clone();
        let mut view = a.view.clone();
        let mut lastview: Option<View> = None;
        let mut seq = a.sequence_start.unwrap_or(0).max(0);
        let mut prvr = a.recover.clone();
        let stdin = std::io::stdin();
        let mut input = stdin.lock();
        if seq > 0 {
            if let Some(r) = prvr.clone().filter(|r| candela_io::view::is_int_word(r)) {
                let rn = candela_io::rayio::atoi(&r);
                if rn < seq {
                    return Err(fatal("recover frame less than start frame"));
                }
                let Some(po) = &pout else { return Err(fatal("missing output file specification")) };
                while seq < rn {
                    if next_view(&mut input, &mut view, &mut lastview)?.is_none() {
                        return Err(fatal("unexpected EOF on view input"));
                    }
                    seq += 1;
                }
                let _ = view.setup();
                prvr = Some(util::format_frame(po, seq));
            }
        }
        if let (Some(po), Some(pr)) = (&pout, prvr.clone()) {
            let fbuf = util::format_frame(po, seq);
            if pr == fbuf {
                let tmp = temp_name(&fbuf);
                match std::fs::rename(&fbuf, &tmp) {
                    Ok(()) => prvr = Some(tmp),
                    Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                        warn(self.warnings, format!("new output file \"{fbuf}\""));
                        prvr = None;
                    }
                    Err(e) => return Err(system(format!("cannot rename \"{fbuf}\" to \"{tmp}\": {}", util::strerror(&e)))),
                }
            }
        }
        let mut npicts = 0;
        loop {
            if seq > 0 && next_view(&mut input, &mut view, &mut lastview)?.is_none() {
                break;
            }
            let last_ok = seq > 1 && lastview.is_some();
            self.pct = 0.0;
            // output file (exclusive create; an existing frame is skipped)
            let mut file_out: Option<(std::fs::File, String)> = None;
            if let Some(po) = &pout {
                let fbuf = util::format_frame(po, seq);
                match std::fs::OpenOptions::new().write(true).create_new(true).open(&fbuf) {
                    Ok(f) => file_out = Some((f, fbuf)),
                    Err(e) => {
                        if e.kind() != std::io::ErrorKind::AlreadyExists || prvr.is_some() || fbuf == *po {
                            return Err(system(format!("cannot open output file \"{fbuf}\": {}", util::strerror(&e))));
                        }
                        let _ = view.setup();
                        if seq == 0 {
                            break;
                        }
                        seq += 1;
                        continue;
                    }
                }
            }
            let res = self.frame(&a, &rd, backend, &mut view, if last_ok { lastview.as_ref() } else { None }, seq, &common,
                prims, xyz, &mut so, file_out.as_mut().map(|(f, _)| f), zout.as_deref(), prvr.as_deref());
            if let Err(e) = res {
                if let Some((f, name)) = file_out {
                    drop(f);
                    if e.1 {
                        let _ = std::fs::remove_file(&name);
                    }
                }
                return Err(e.0);
            }
            prvr = None;
            npicts += 1;
            if seq == 0 {
                break;
            }
            seq += 1;
        }
        so.flush().map_err(|e| system(format!("write error in render: {}", util::strerror(&e))))?;
        rd.ambcache.sync().map_err(|e| Fail { msg: e.message("rpict"), code: e.exit_code() })?;
        for w in rd.ambcache.take_warnings() { warn(self.warnings, w); }
        if npicts == 0 {
            warn(self.warnings, "no output produced");
        }
        if self.failed > 0 {
            warn(self.warnings, format!("{} pixel(s) failed (non-finite value); written as magenta ({} {} {})", self.failed, FAIL_COLOR[0], FAIL_COLOR[1], FAIL_COLOR[2]));
        }
        Ok(())
    }

    /// Set up and render one frame. The error's flag says whether the output
    /// file should be removed (nothing useful written yet).
    #[allow(clippy::too_many_arguments)]
    fn frame(&mut self, a: &RpictArgs, rd: &Renderer, backend: &dyn Backend, view: &mut View, last: Option<&View>, seq: i64,
        common: &str, prims: Option<[f64; 8]>, xyz: bool, so: &mut dyn Write, file: Option<&mut std::fs::File>,
        zout: Option<&str>, prvr: Option<&str>) -> Result<(), (Fail, bool)> {
        let mut hres = a.xres.max(0) as usize;
        let mut vres = a.yres.max(0) as usize;
        let mut pa = a.pa;
        if let Some(pr) = prvr {
            match recover_view(pr, view) {
                Some((w, h)) => {
                    pa = 0.0;
                    hres = w;
                    vres = h;
                }
                None => warn(self.warnings, format!("cannot recover view parameters from \"{pr}\"")),
            }
        }
        view.setup().map_err(|e| (fatal(e), true))?;
        let (p2, h2, v2) = if hres > 0 && vres > 0 { view::normaspect(view.aspect(), pa, hres, vres) } else { (pa, hres, vres) };
        let (pa, hres, vres) = (p2, h2, v2);
        if seq > 0 && self.report_secs > 0 {
            emsg(&format!("FRAME {seq}:{}\n", view.format()));
        }
        // the frame's header
        let mut hb = HeaderBuilder::new(None);
        if seq > 0 {
            hb.line(&format!("FRAME={seq}"));
        }
        hb.view(view).pixaspect_if_needed(pa).dates_now();
        match prims {
            Some(p) if !xyz => {
                hb.primaries(&p).format(FMT_RGBE);
            }
            _ => {
                hb.format(FMT_XYZE);
            }
        }
        let ftext = hb.finish();
        let ftext = ftext.strip_prefix(&format!("{MAGIC}\n")).unwrap_or(&ftext).to_string();
        let to_file = file.is_some();
        let header = if to_file { format!("{common}{ftext}") } else { ftext };
        let mut fw;
        let out: &mut dyn Write = match file {
            Some(f) => {
                fw = std::io::BufWriter::with_capacity(1 << 16, f);
                &mut fw
            }
            None => so,
        };
        self.frame_counter += 1;
        let fr = Frame {
            view: &*view,
            last,
            hres,
            vres,
            pj: a.pj,
            pm: a.pm,
            pd: a.pd,
            pt: a.pt,
            use_z: zout.is_some(),
            srcdraw: rd.params.dv && a.pd <= FTINY && (a.pm <= FTINY || last.is_none()),
        };
        let zfile = zout.map(|z| util::format_frame(z, seq));
        self.render(rd, backend, &fr, &header, out, zfile.as_deref(), prvr).map_err(|e| (e, false))
    }

    /// `render`: write the resolution line, salvage a recover file, sample
    /// and write the picture (and depth file).
    #[allow(clippy::too_many_arguments)]
    fn render(&mut self, rd: &Renderer, backend: &dyn Backend, fr: &Frame, header: &str, out: &mut dyn Write, zfile: Option<&str>, prvr: Option<&str>) -> Result<(), Fail> {
        let werr = |e: String| system(format!("write error in render: {e}"));
        let (hres, vres) = (fr.hres, fr.vres);
        if hres == 0 || vres == 0 {
            warn(self.warnings, "empty output picture");
            let pw = PictureWriter::new(&mut *out, header, 0, 0).map_err(werr)?;
            pw.finish().map_err(werr)?;
            return Ok(());
        }
        let mut zf = match zfile {
            Some(z) => match std::fs::OpenOptions::new().write(true).create(true).truncate(false).open(z) {
                Ok(f) => Some(std::io::BufWriter::with_capacity(1 << 16, f)),
                Err(e) => return Err(system(format!("cannot open z-file \"{z}\": {}", util::strerror(&e)))),
            },
            None => None,
        };
        let mut pw = PictureWriter::new(&mut *out, header, hres, vres).map_err(werr)?;
        let done = self.salvage(prvr, &mut pw, hres, vres)?;
        pw.flush().map_err(werr)?;
        if done >= vres {
            pw.finish().map_err(werr)?;
            if let Some(z) = zf.as_mut() {
                z.flush().map_err(|e| werr(util::strerror(&e)))?;
            }
            self.pct = 100.0;
            if self.report_secs > 0 {
                self.report();
            }
            return Ok(());
        }
        if let Some(z) = zf.as_mut() {
            if done > 0 {
                z.seek(SeekFrom::Start((done * hres * 4) as u64)).map_err(|_| system("z-file seek error in render"))?;
            }
        }
        self.pct = 100.0 * done as f64 / vres as f64;
        if self.report_secs > 0 {
            self.report();
        }
        let conv = self.conv.unwrap_or(Conv::Rgb);
        let sdraw = if fr.srcdraw && self.psample > 1 {
            let conv_fn = move |v: DVec3| conv.apply(v);
            let s = srcdraw::SourceDraw::prepare(rd, fr.view, hres, vres, self.psample, &conv_fn);
            self.nrays += s.nrays;
            if s.is_empty() { None } else { Some(s) }
        } else {
            None
        };
        let use_z = fr.use_z;
        let hook_fn = |bar: &mut [Vec<Samp>], y0: i32, ysiz: i32| {
            if let Some(s) = &sdraw {
                s.apply(bar, y0, ysiz, use_z);
            }
        };
        let hook: Option<sampler::BarHook> = if sdraw.is_some() { Some(&hook_fn) } else { None };
        let p = Params { maxdiff: fr.pt, use_z: fr.use_z };
        let mut st = WalkState::new(hres, (vres - 1 - done) as i32, self.psample, self.nc);
        let nbars = (BAND_PIXELS / hres / st.ystep.max(1) as usize).max(1);
        let batch_min = std::env::var("CANDELA_RPICT_BATCH").ok().and_then(|v| v.parse().ok()).unwrap_or((BATCH_PER_THREAD * rd.threads.max(1)).max(256).max(backend.batch_hint()));
        // a device that wants big batches gets the whole band in one round
        let whole_band = match std::env::var("CANDELA_RPICT_WHOLE").ok().as_deref() {
            Some("0") => false,
            Some(_) => true,
            None => backend.batch_hint() > 0,
        };
        let (mut rounds_total, mut traced_total, mut chunks, mut used_total) = (0usize, 0usize, 0usize, 0usize);
        let mut zbuf: Vec<u8> = Vec::with_capacity(hres * 4);
        let mut scan: Vec<[f32; 3]> = vec![[0.0; 3]; hres];
        let mut failed: std::collections::HashSet<(i32, i32)> = Default::default();
        while !st.done {
            let (ylo, yhi) = st.row_span(nbars);
            let mut memo = Memo::new(hres, ylo, yhi);
            // the base line from the last band is final: it is in st.top
            let out_chunk = loop {
                memo.new_round();
                let o = sampler::walk(&st, nbars, &mut memo, p, hook);
                rounds_total += 1;
                if memo.requests.is_empty() {
                    break o;
                }
                // what is needed, topped up with likely needs (guesses) to
                // keep a batch big enough for all threads
                let mut req = std::mem::take(&mut memo.requests);
                let nreq = req.len();
                if req.len() < batch_min {
                    let want = batch_min - req.len();
                    req.extend(memo.guesses.iter().filter(|&&(x, y)| !memo.is_known(x, y)).take(want));
                    if whole_band && req.len() < batch_min {
                        req.extend(memo.unknown().take(batch_min - req.len()));
                    }
                    // first occurrence kept, walk order otherwise: the order
                    // rays reach the irradiance cache decides where its
                    // records go (as in Radiance, the order pixels are traced)
                    let mut seen = std::collections::HashSet::with_capacity(req.len());
                    req.retain(|p| seen.insert(*p));
                }
                traced_total += req.len();
                self.trace_pixels(backend, fr, &req, &mut memo, conv);
                req.truncate(0);
                let _ = nreq;
                memo.requests = req;
            };
            chunks += 1;
            used_total += memo.uses;
            // failed pixels used by the walk (a band's last base line is
            // output with the next band, so marks carry over)
            failed.extend(memo.failed_used.iter().copied());
            for (y, row) in &out_chunk.rows {
                for (x, s) in row.iter().enumerate() {
                    scan[x] = s.c;
                    if !failed.is_empty() && failed.remove(&(x as i32, *y)) {
                        scan[x] = FAIL_COLOR;
                        self.failed += 1;
                    }
                }
                if let Some(z) = zf.as_mut() {
                    zbuf.clear();
                    for s in row {
                        zbuf.extend_from_slice(&s.z.to_ne_bytes());
                    }
                    z.write_all(&zbuf).map_err(|e| werr(util::strerror(&e)))?;
                }
                pw.write_scanline(&scan).map_err(werr)?;
            }
            pw.flush().map_err(werr)?;
            st = out_chunk.state;
            self.pct = 100.0 * (vres as i32 - 1 - st.ypos) as f64 / vres as f64;
            if st.done {
                self.pct = 100.0;
            }
            self.progress();
        }
        self.nc = st.nc;
        pw.finish().map_err(werr)?;
        if let Some(z) = zf.as_mut() {
            z.flush().map_err(|e| werr(util::strerror(&e)))?;
        }
        self.clear_progress();
        self.pct = 100.0;
        if self.report_secs > 0 {
            self.report();
        }
        if self.stats {
            eprintln!("rpict: stats: {hres}x{vres}, {chunks} bands, {rounds_total} rounds, {traced_total} pixels traced ({:.1}%), {used_total} used",
                100.0 * traced_total as f64 / (hres * vres) as f64);
        }
        Ok(())
    }

    /// Trace the requested pixels in one batch and store them in `memo`.
    fn trace_pixels(&mut self, backend: &dyn Backend, fr: &Frame, req: &[(i32, i32)], memo: &mut Memo, conv: Conv) {
        let mut rays: Vec<PrimaryRay> = Vec::with_capacity(req.len());
        let mut which: Vec<usize> = Vec::with_capacity(req.len());
        for (k, &(x, y)) in req.iter().enumerate() {
            match self.pixel_ray(fr, x, y) {
                Some(r) => {
                    rays.push(r);
                    which.push(k);
                }
                None => memo.set(x, y, Samp::default(), false),
            }
        }
        let mut res = vec![Traced::default(); rays.len()];
        backend.trace_batch(&rays, TraceMode::Value, &mut res);
        self.nrays += rays.len() as u64;
        for (t, &k) in res.iter().zip(&which) {
            let (x, y) = req[k];
            let s = Samp { c: if t.failed { [0.0; 3] } else { conv.apply(t.value) }, z: t.dist_eff as f32, ph: false, tent: false };
            memo.set(x, y, s, t.failed);
        }
    }

    /// `pixvalue`'s ray for pixel `(x, y)` (`y = 0` at the bottom): jitter,
    /// view ray, motion blur and depth of field. `None` = no ray (black, depth 0).
    fn pixel_ray(&self, fr: &Frame, x: i32, y: i32) -> Option<PrimaryRay> {
        let idx = util::pixnumber(x, y, fr.hres, fr.vres);
        let mut rng = candela_render::rng::Rng::for_ray(
            0x9E37_79B9_7F4A_7C15 ^ candela_render::rng::mix64(self.frame_counter ^ 0xA076_1D64_78BD_642F),
            idx,
        );
        let jx = 0.5 + fr.pj * (0.5 - rng.f64());
        let jy = 0.5 + fr.pj * (0.5 - rng.f64());
        let hpos = (x as f64 + jx) / fr.hres as f64;
        let vpos = (y as f64 + jy) / fr.vres as f64;
        let (mut org, mut dir, mut rmax) = fr.view.ray(hpos, vpos)?;
        if let Some(lv) = fr.last {
            if fr.pm > FTINY {
                if let Some((lo, ld, lmax)) = lv.ray(hpos, vpos) {
                    let d = fr.pm * (0.5 - rng.f64());
                    rmax = (1.0 - d) * rmax + d * lmax;
                    for i in 0..3 {
                        org[i] = (1.0 - d) * org[i] + d * lo[i];
                        dir[i] = (1.0 - d) * dir[i] + d * ld[i];
                    }
                    if view::normalize(&mut dir) == 0.0 {
                        return None;
                    }
                }
            }
        }
        let ap = [rng.f64(), rng.f64(), rng.f64()];
        if !fr.view.jitter_aperture(&mut org, &mut dir, fr.pd, ap) {
            return None;
        }
        Some(PrimaryRay { org: DVec3::from_array(org), dir: DVec3::from_array(dir), rmax, index: idx })
    }

    /// `salvage`: copy the complete scanlines of a recover file; returns how many.
    fn salvage<W: Write>(&mut self, prvr: Option<&str>, pw: &mut PictureWriter<W>, hres: usize, vres: usize) -> Result<usize, Fail> {
        let Some(old) = prvr else { return Ok(0) };
        let f = match std::fs::File::open(old) {
            Ok(f) => f,
            Err(_) => {
                warn(self.warnings, format!("cannot open recover file \"{old}\""));
                return Ok(0);
            }
        };
        let mut rdr = match PictureReader::new(std::io::BufReader::new(f)) {
            Ok(r) => r,
            Err(_) => {
                warn(self.warnings, format!("bad recover file \"{old}\" - not removed"));
                return Ok(0);
            }
        };
        if rdr.res.scanlen() != hres || rdr.res.numscans() != vres {
            return Err(fatal(format!("resolution mismatch in recover file \"{old}\"")));
        }
        let mut scan = vec![[0u8; 4]; hres];
        let mut y = 0;
        while y < vres {
            if rdr.read_scanline(&mut scan).is_err() {
                break;
            }
            pw.write_colrs(&scan).map_err(|_| system(format!("write error during recovery of \"{old}\"")))?;
            y += 1;
        }
        pw.flush().map_err(|_| system(format!("write error during recovery of \"{old}\"")))?;
        let _ = std::fs::remove_file(old);
        Ok(y)
    }

    fn report(&mut self) {
        let el = self.t0.elapsed().as_secs();
        self.last_report = el;
        emsg(&util::report_line(self.nrays, self.pct, el));
    }

    /// Per-band progress: a `-t` report when due, else a progress line on a terminal.
    fn progress(&mut self) {
        if self.report_secs > 0 {
            if self.t0.elapsed().as_secs() >= self.last_report + self.report_secs {
                self.report();
            }
        } else if self.tty {
            let mut e = std::io::stderr().lock();
            let _ = write!(e, "\rrpict: {:5.1}% ({} rays, {:.1}s)", self.pct, self.nrays, self.t0.elapsed().as_secs_f64());
            let _ = e.flush();
            self.progress_shown = true;
        }
    }

    fn clear_progress(&mut self) {
        if self.progress_shown {
            let mut e = std::io::stderr().lock();
            let _ = write!(e, "\r\x1b[K");
            let _ = e.flush();
            self.progress_shown = false;
        }
    }
}

/// `nextview`: remember the current view as the last one, then apply the
/// next view line from `input` (lines that are not views are skipped).
/// `Ok(None)` at end of input.
fn next_view(input: &mut dyn BufRead, view: &mut View, last: &mut Option<View>) -> Result<Option<()>, Fail> {
    *last = Some(view.clone());
    let mut buf = Vec::new();
    loop {
        buf.clear();
        match input.read_until(b'\n', &mut buf) {
            Ok(0) => return Ok(None),
            Ok(_) => {}
            Err(e) => return Err(system(format!("read error on view input: {}", util::strerror(&e)))),
        }
        let line = String::from_utf8_lossy(&buf);
        if view::is_view_line(&line, &[]) {
            match view::scan_view(view, &line) {
                Ok(n) if n > 0 => return Ok(Some(())),
                Ok(_) => {}
                Err(e) => return Err(fatal(e)),
            }
        }
    }
}

/// `viewfile` on a recover file: apply its view, return its size.
fn recover_view(path: &str, view: &mut View) -> Option<(usize, usize)> {
    let f = std::fs::File::open(path).ok()?;
    let rdr = PictureReader::new(std::io::BufReader::new(f)).ok()?;
    let mut v = view.clone();
    let n = view::view_from_lines(&mut v, &rdr.header.lines).ok()?;
    if n == 0 {
        return None;
    }
    *view = v;
    Some((rdr.res.scanlen(), rdr.res.numscans()))
}

/// A fresh name `rfXXXXXX` in the directory of `path` (`mktemp`).
fn temp_name(path: &str) -> String {
    let dir = match path.rfind('/') {
        Some(i) => &path[..=i],
        None => "",
    };
    let mut seed = std::process::id() as u64 ^ std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0);
    const CH: &[u8] = b"abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789";
    loop {
        seed = candela_render::rng::mix64(seed);
        let mut s = String::from("rf");
        let mut v = seed;
        for _ in 0..6 {
            s.push(CH[(v % CH.len() as u64) as usize] as char);
            v /= CH.len() as u64;
        }
        let cand = format!("{dir}{s}");
        if !std::path::Path::new(&cand).exists() {
            return cand;
        }
    }
}
