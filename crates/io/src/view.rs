//! Views (`image.c`): the `-v*` options, view files, `setview` checks, `viewray`
//! ray generation, `viewloc`, `normaspect`, `jitteraperture`, and the `VIEW=` text.
//!
//! Typical use (rpict):
//! ```
//! use candela_io::view::{View, parse_view_arg, normaspect};
//! let args: Vec<String> = ["-vp", "0", "-6", "2", "-vh", "60"].iter().map(|s| s.to_string()).collect();
//! let mut v = View::default();
//! let mut i = 0;
//! while i < args.len() {
//!     let n = parse_view_arg(&mut v, &args[i..]).unwrap();
//!     assert!(n > 0);
//!     i += n;
//! }
//! v.setup().unwrap();
//! let (pa, x, y) = normaspect(v.aspect(), 1.0, 512, 512);
//! assert_eq!((x, y), (512, 367));
//! let (org, dir, maxdist) = v.ray(0.5, 0.5).unwrap();
//! assert_eq!(org, [0.0, -6.0, 2.0]);
//! assert!((dir[1] - 1.0).abs() < 1e-12 && maxdist == 0.0 && pa == 1.0);
//! ```

use crate::header::fmt_g;
use std::io::BufRead;

/// Radiance's `FTINY` for doubles.
pub const FTINY: f64 = 1e-6;
const PI: f64 = std::f64::consts::PI;

/// View projection type (`-vtv -vtl -vta -vth -vts -vtc`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ViewType { Perspective, Parallel, Angular, Hemispherical, Planisphere, Cylindrical }

impl ViewType {
    /// The option letter (`v l a h s c`).
    pub fn to_char(self) -> char {
        match self {
            ViewType::Perspective => 'v',
            ViewType::Parallel => 'l',
            ViewType::Angular => 'a',
            ViewType::Hemispherical => 'h',
            ViewType::Planisphere => 's',
            ViewType::Cylindrical => 'c',
        }
    }
    /// The type for an option letter, `None` for an unknown one.
    pub fn from_char(c: char) -> Option<ViewType> {
        Some(match c {
            'v' => ViewType::Perspective,
            'l' => ViewType::Parallel,
            'a' => ViewType::Angular,
            'h' => ViewType::Hemispherical,
            's' => ViewType::Planisphere,
            'c' => ViewType::Cylindrical,
            _ => return None,
        })
    }
    /// The word rpict's `-defaults` prints after `# view type`.
    pub fn name(self) -> &'static str {
        match self {
            ViewType::Perspective => "perspective",
            ViewType::Parallel => "parallel",
            ViewType::Angular => "angular",
            ViewType::Hemispherical => "hemispherical",
            ViewType::Planisphere => "planisphere",
            ViewType::Cylindrical => "cylindrical",
        }
    }
}

/// A Radiance view, as given (before [`View::setup`] derives the image-plane vectors).
#[derive(Clone, Debug, PartialEq)]
pub struct View {
    pub vtype: ViewType,
    pub vp: [f64; 3],
    pub vdir: [f64; 3],
    pub vup: [f64; 3],
    pub horiz: f64,
    pub vert: f64,
    pub hoff: f64,
    pub voff: f64,
    pub vfore: f64,
    pub vaft: f64,
    /// Derived by `setup`: focal distance |vd|, unit vdir, scaled h and v vectors, hn2, vn2.
    pub vdist: f64,
    pub hvec: [f64; 3],
    pub vvec: [f64; 3],
    pub hn2: f64,
    pub vn2: f64,
}

impl Default for View {
    /// Radiance's default view (`-vtv -vp 0 0 0 -vd 0 1 0 -vu 0 0 1 -vh 45 -vv 45`).
    fn default() -> Self {
        View { vtype: ViewType::Perspective, vp: [0.0; 3], vdir: [0.0, 1.0, 0.0], vup: [0.0, 0.0, 1.0],
            horiz: 45.0, vert: 45.0, hoff: 0.0, voff: 0.0, vfore: 0.0, vaft: 0.0,
            vdist: 1.0, hvec: [0.0; 3], vvec: [0.0; 3], hn2: 0.0, vn2: 0.0 }
    }
}

// --- small vector helpers (Radiance fvect.c semantics) ---

fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// Radiance's `normalize`: returns the old length (0 for a zero vector, left
/// unchanged), using its first-order shortcut when |v|² is within FTINY of 1.
pub fn normalize(v: &mut [f64; 3]) -> f64 {
    let mut d = dot(v, v);
    if d == 0.0 {
        return 0.0;
    }
    let len;
    if (1.0 - FTINY..=1.0 + FTINY).contains(&d) {
        len = 0.5 + 0.5 * d;
        d = 2.0 - len;
    } else {
        len = d.sqrt();
        d = 1.0 / len;
    }
    v[0] *= d;
    v[1] *= d;
    v[2] *= d;
    len
}

// --- C-like number syntax checks (words.c) ---

fn c_isspace(c: char) -> bool {
    matches!(c, ' ' | '\t' | '\n' | '\x0b' | '\x0c' | '\r')
}

/// Skip an integer (`iskip`): returns the rest after it, `None` if none.
fn iskip(s: &str) -> Option<&str> {
    let s = s.trim_start_matches(c_isspace);
    let b = s.as_bytes();
    let mut i = usize::from(!b.is_empty() && (b[0] == b'-' || b[0] == b'+'));
    if i >= b.len() || !b[i].is_ascii_digit() {
        return None;
    }
    while i < b.len() && b[i].is_ascii_digit() {
        i += 1;
    }
    Some(&s[i..])
}

/// Skip a float (`fskip`): returns the rest after it, `None` if none.
fn fskip(s: &str) -> Option<&str> {
    let s = s.trim_start_matches(c_isspace);
    let b = s.as_bytes();
    let mut start = usize::from(!b.is_empty() && (b[0] == b'-' || b[0] == b'+'));
    let mut cp = start;
    while cp < b.len() && b[cp].is_ascii_digit() {
        cp += 1;
    }
    if cp < b.len() && b[cp] == b'.' {
        cp += 1;
        start += 1;
        while cp < b.len() && b[cp].is_ascii_digit() {
            cp += 1;
        }
    }
    if cp == start {
        return None;
    }
    if cp < b.len() && (b[cp] == b'e' || b[cp] == b'E') {
        cp += 1;
        if cp < b.len() && c_isspace(b[cp] as char) {
            return None;
        }
        return iskip(&s[cp..]);
    }
    Some(&s[cp..])
}

/// Is `s` a float followed by end or white space (`isfltd(s, " \t\r\n")`)?
pub fn is_float_word(s: &str) -> bool {
    match fskip(s) {
        Some(rest) => rest.is_empty() || matches!(rest.as_bytes()[0], b' ' | b'\t' | b'\r' | b'\n'),
        None => false,
    }
}

/// Is `s` an integer followed by end or white space (`isintd(s, " \t\r\n")`)?
pub fn is_int_word(s: &str) -> bool {
    match iskip(s) {
        Some(rest) => rest.is_empty() || matches!(rest.as_bytes()[0], b' ' | b'\t' | b'\r' | b'\n'),
        None => false,
    }
}

/// C `atof` on a word that passed [`is_float_word`] (leading float prefix).
pub fn atof(s: &str) -> f64 {
    let t = s.trim_start_matches(c_isspace);
    let end = match fskip(t) {
        Some(rest) => t.len() - rest.len(),
        None => return 0.0,
    };
    let num = &t[..end];
    if let Ok(v) = num.parse::<f64>() {
        return v;
    }
    // Rust rejects forms like "1.e5" or "-.5"-style variants C accepts.
    let fixed = num.replace(".e", ".0e").replace(".E", ".0E");
    let fixed = if fixed.ends_with('.') { format!("{fixed}0") } else { fixed };
    fixed.parse::<f64>().unwrap_or(0.0)
}

/// `badarg(ac, av, "s")` for one word: printable text.
fn is_string_word(s: &str) -> bool {
    let t = s.trim_start_matches(c_isspace);
    match t.chars().next() {
        Some(c) if (' '..='~').contains(&c) => {}
        _ => return false,
    }
    t.chars().all(|c| (' '..='~').contains(&c) || c_isspace(c))
}

/// Radiance's `getviewopt` on already split words: `Ok(Some(n))` with `n`
/// argument words used after the option word, `Ok(None)` if `av[0]` is not
/// a (well-formed) view option. An unknown `-vt` letter is an error
/// ("unknown view type", which Radiance reports later from `setview`).
pub fn get_view_opt(v: &mut View, av: &[&str]) -> Result<Option<usize>, String> {
    let w0 = match av.first() {
        Some(w) => w.as_bytes(),
        None => return Ok(None),
    };
    if w0.len() < 3 || w0[0] != b'-' || w0[1] != b'v' {
        return Ok(None);
    }
    let nfloats = |n: usize| av.len() > n && av[1..=n].iter().all(|w| is_float_word(w));
    let f = |i: usize| atof(av[i]);
    match w0[2] {
        b't' => {
            if w0.len() != 4 {
                return Ok(None);
            }
            match ViewType::from_char(w0[3] as char) {
                Some(t) => v.vtype = t,
                None => return Err("unknown view type".into()),
            }
            Ok(Some(0))
        }
        c @ (b'p' | b'd' | b'u') => {
            if w0.len() != 3 || !nfloats(3) {
                return Ok(None);
            }
            let p = [f(1), f(2), f(3)];
            match c {
                b'p' => v.vp = p,
                b'd' => {
                    v.vdir = p;
                    v.vdist = 1.0;
                }
                _ => v.vup = p,
            }
            Ok(Some(3))
        }
        c @ (b'h' | b'v' | b'o' | b'a' | b's' | b'l') => {
            if w0.len() != 3 || !nfloats(1) {
                return Ok(None);
            }
            let x = f(1);
            match c {
                b'h' => v.horiz = x,
                b'v' => v.vert = x,
                b'o' => v.vfore = x,
                b'a' => v.vaft = x,
                b's' => v.hoff = x,
                _ => v.voff = x,
            }
            Ok(Some(1))
        }
        _ => Ok(None),
    }
}

/// Parse one view option at `args[0]` (`-vf file`, `-vtv`, `-vp x y z`, ...) into `view`.
/// Returns the number of words used, `Ok(0)` if `args[0]` is not a view option
/// or is malformed (missing or non-numeric values: the caller reports its
/// "bad option" error, as rpict does).
///
/// `-vf file` (`-` = standard input) reads the view file with
/// [`read_view_file`]; errors are Radiance's messages:
/// `cannot open view file "F"` (a system error in rpict) and
/// `bad view file "F"` (no view in it).
pub fn parse_view_arg(view: &mut View, args: &[String]) -> Result<usize, String> {
    let av: Vec<&str> = args.iter().take(4).map(|s| s.as_str()).collect();
    if av.is_empty() {
        return Ok(0);
    }
    if let Some(n) = get_view_opt(view, &av)? {
        return Ok(n + 1);
    }
    if av[0] == "-vf" && av.len() >= 2 && is_string_word(av[1]) {
        let name = av[1];
        let n = if name == "-" {
            read_view_from(view, &mut std::io::stdin().lock())?
        } else {
            let f = std::fs::File::open(name).map_err(|_| format!("cannot open view file \"{name}\""))?;
            read_view_from(view, &mut std::io::BufReader::new(f))?
        };
        if n == 0 {
            Err(format!("bad view file \"{name}\""))
        } else {
            Ok(2)
        }
    } else {
        Ok(0)
    }
}

/// Radiance's `sscanview`: apply every view option found in the string
/// (other words are skipped), returning how many were applied.
pub fn scan_view(v: &mut View, s: &str) -> Result<usize, String> {
    let words: Vec<&str> = s.split(c_isspace).filter(|w| !w.is_empty()).collect();
    let mut nvopts = 0;
    let mut i = 0;
    while i < words.len() {
        let mut av: Vec<usize> = Vec::with_capacity(4);
        loop {
            if !av.is_empty() || words[i].starts_with('-') {
                av.push(i);
            }
            i += 1;
            if i >= words.len() || av.len() >= 4 {
                break;
            }
        }
        let avw: Vec<&str> = av.iter().map(|&k| words[k]).collect();
        match get_view_opt(v, &avw)? {
            Some(na) => {
                if na + 1 < av.len() {
                    i = av[na + 1];
                }
                nvopts += 1;
            }
            None => {
                if av.len() > 1 {
                    i = av[1];
                }
            }
        }
    }
    Ok(nvopts)
}

/// Program names whose command lines in a header or view file are taken as
/// views (besides `VIEW=`): Radiance's list plus `vwrays` and `candela`.
pub const VIEW_PROGRAMS: [&str; 9] = ["VIEW=", "rpict", "rvu", "rpiece", "rxpiece", "pinterp", "rview", "vwrays", "candela"];

/// Radiance's `isview`: the first word of `line`, without any leading
/// directory, begins with `VIEW=`, one of [`VIEW_PROGRAMS`] or one of `extra`.
pub fn is_view_line(line: &str, extra: &[&str]) -> bool {
    let first = line.trim_start_matches(c_isspace);
    let first = if line.starts_with(c_isspace) { "" } else { first };
    let word = first.split(c_isspace).next().unwrap_or("");
    let base = word.rsplit('/').next().unwrap_or(word);
    VIEW_PROGRAMS.iter().chain(extra.iter()).any(|n| base.starts_with(n))
}

/// Apply the views in a header or view file read from `r` (`viewfile`):
/// every header line for which [`is_view_line`] holds is scanned with
/// [`scan_view`]; returns the number of such lines holding at least one
/// view option. Reading stops at the header's empty line or EOF.
pub fn read_view_from<R: BufRead + ?Sized>(v: &mut View, r: &mut R) -> Result<usize, String> {
    let h = match crate::header::read_header_lenient(r) {
        Ok((h, _)) => h,
        Err(_) => return Ok(0),
    };
    view_from_lines(v, &h.lines)
}

/// Apply the view lines among `lines` (see [`read_view_from`]).
pub fn view_from_lines(v: &mut View, lines: &[String]) -> Result<usize, String> {
    let mut ok = 0;
    for l in lines {
        if is_view_line(l, &[]) && scan_view(v, l)? > 0 {
            ok += 1;
        }
    }
    Ok(ok)
}

/// Read a view file or picture header (`-` = standard input) into `v`
/// (`viewfile`). `Err` only when the file cannot be opened; `Ok(0)` when it
/// holds no view.
pub fn read_view_file(v: &mut View, path: &str) -> Result<usize, String> {
    if path == "-" {
        let stdin = std::io::stdin();
        let mut lock = stdin.lock();
        return read_view_from(v, &mut lock);
    }
    let f = std::fs::File::open(path).map_err(|e| format!("cannot open view file \"{path}\": {e}"))?;
    let mut r = std::io::BufReader::new(f);
    read_view_from(v, &mut r)
}

/// Radiance's `normaspect`: given view aspect `va` (height/width), pixel
/// aspect `pa` and maximum resolution `x`×`y`, returns `(pa, x, y)`: if
/// `pa <= FTINY` the resolution is kept and `pa = va·x/y`; otherwise the
/// x or y resolution is reduced (rounded) to honour `pa`.
pub fn normaspect(va: f64, pa: f64, x: usize, y: usize) -> (f64, usize, usize) {
    if pa <= FTINY {
        (va * x as f64 / y as f64, x, y)
    } else if va * x as f64 > pa * y as f64 {
        ((pa), (y as f64 / va * pa + 0.5) as usize, y)
    } else {
        (pa, x, (x as f64 * va / pa + 0.5) as usize)
    }
}

/// Flags returned by [`View::loc`] (Radiance's `VL_*`).
pub mod vl {
    /// Point is in front of the view and inside the image.
    pub const GOOD: u32 = 0x0;
    /// Image location is outside [0,1)².
    pub const OUTSIDE: u32 = 0x1;
    /// Point is behind the view (or before the fore clipping plane).
    pub const BEHIND: u32 = 0x2;
    /// Point is beyond the aft clipping plane.
    pub const BEYOND: u32 = 0x4;
}

impl View {
    /// Radiance's `setview`: check the view and derive `vdist`, unit `vdir`
    /// and `vup`, `hvec`, `vvec`, `hn2`, `vn2`. Errors are Radiance's exact
    /// messages ("illegal fore/aft clipping plane", "illegal view distance",
    /// "zero view direction", "zero view up vector", "view up parallel to
    /// view direction", "illegal horizontal view size", "illegal vertical
    /// view size"). Calling it again on a set-up view gives the same result.
    #[allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x > FTINY)` also rejects NaN
    pub fn setup(&mut self) -> Result<(), String> {
        let ill_horiz = "illegal horizontal view size";
        let ill_vert = "illegal vertical view size";
        if self.vfore < -FTINY || self.vaft < -FTINY || (self.vaft > FTINY && self.vaft <= self.vfore) {
            return Err("illegal fore/aft clipping plane".into());
        }
        if !(self.vdist > FTINY) {
            return Err("illegal view distance".into());
        }
        self.vdist *= normalize(&mut self.vdir);
        if self.vdist == 0.0 {
            return Err("zero view direction".into());
        }
        if normalize(&mut self.vup) == 0.0 {
            return Err("zero view up vector".into());
        }
        self.hvec = cross(&self.vdir, &self.vup);
        if normalize(&mut self.hvec) == 0.0 {
            return Err("view up parallel to view direction".into());
        }
        self.vvec = cross(&self.hvec, &self.vdir);
        if !(self.horiz > FTINY) {
            return Err(ill_horiz.into());
        }
        if !(self.vert > FTINY) {
            return Err(ill_vert.into());
        }
        let (h, v) = (self.horiz, self.vert);
        let (hn, vn) = match self.vtype {
            ViewType::Parallel => (h, v),
            ViewType::Perspective => {
                if h >= 180.0 - FTINY {
                    return Err(ill_horiz.into());
                }
                if v >= 180.0 - FTINY {
                    return Err(ill_vert.into());
                }
                (2.0 * (h * (PI / 360.0)).tan(), 2.0 * (v * (PI / 360.0)).tan())
            }
            ViewType::Cylindrical => {
                if h > 360.0 + FTINY {
                    return Err(ill_horiz.into());
                }
                if v >= 180.0 - FTINY {
                    return Err(ill_vert.into());
                }
                (h * (PI / 180.0), 2.0 * (v * (PI / 360.0)).tan())
            }
            ViewType::Angular => {
                if h > 360.0 + FTINY {
                    return Err(ill_horiz.into());
                }
                if v > 360.0 + FTINY {
                    return Err(ill_vert.into());
                }
                (h * (PI / 180.0), v * (PI / 180.0))
            }
            ViewType::Hemispherical => {
                if h > 180.0 + FTINY {
                    return Err(ill_horiz.into());
                }
                if v > 180.0 + FTINY {
                    return Err(ill_vert.into());
                }
                (2.0 * (h * (PI / 360.0)).sin(), 2.0 * (v * (PI / 360.0)).sin())
            }
            ViewType::Planisphere => {
                if h >= 360.0 - FTINY {
                    return Err(ill_horiz.into());
                }
                if v >= 360.0 - FTINY {
                    return Err(ill_vert.into());
                }
                (
                    2.0 * (h * (PI / 360.0)).sin() / (1.0 + (h * (PI / 360.0)).cos()),
                    2.0 * (v * (PI / 360.0)).sin() / (1.0 + (v * (PI / 360.0)).cos()),
                )
            }
        };
        if self.vtype != ViewType::Angular && self.vtype != ViewType::Planisphere {
            if self.vtype != ViewType::Cylindrical {
                for k in 0..3 {
                    self.hvec[k] *= hn;
                }
            }
            for k in 0..3 {
                self.vvec[k] *= vn;
            }
        }
        self.hn2 = hn * hn;
        self.vn2 = vn * vn;
        Ok(())
    }

    /// View aspect ratio (image-plane height/width), `sqrt(vn2/hn2)`
    /// (`viewaspect`); valid after [`View::setup`].
    pub fn aspect(&self) -> f64 {
        (self.vn2 / self.hn2).sqrt()
    }

    /// Radiance's `viewray` for image coordinates `x`, `y` in [0,1] (x to the
    /// right, y up; pixel centres of an `xres`×`yres` image at
    /// `((px+.5)/xres, (py+.5)/yres)` with `py = 0` the bottom row).
    /// Returns `(origin, unit direction, maximum distance)`, the distance
    /// being 0 when there is no aft clipping; `None` where the view has no
    /// ray (outside a fisheye's circle). Valid after [`View::setup`].
    pub fn ray(&self, x: f64, y: f64) -> Option<([f64; 3], [f64; 3], f64)> {
        let x = x + self.hoff - 0.5;
        let y = y + self.voff - 0.5;
        let (vd, hv, vv) = (&self.vdir, &self.hvec, &self.vvec);
        let comb = |z: f64, x: f64, y: f64| -> [f64; 3] {
            [z * vd[0] + x * hv[0] + y * vv[0], z * vd[1] + x * hv[1] + y * vv[1], z * vd[2] + x * hv[2] + y * vv[2]]
        };
        let vsum = |d: &[f64; 3], f: f64| -> [f64; 3] {
            [self.vp[0] + d[0] * f, self.vp[1] + d[1] * f, self.vp[2] + d[2] * f]
        };
        let aft = self.vaft > FTINY;
        match self.vtype {
            ViewType::Parallel => {
                let o = [
                    self.vp[0] + self.vfore * vd[0] + x * hv[0] + y * vv[0],
                    self.vp[1] + self.vfore * vd[1] + x * hv[1] + y * vv[1],
                    self.vp[2] + self.vfore * vd[2] + x * hv[2] + y * vv[2],
                ];
                Some((o, *vd, if aft { self.vaft - self.vfore } else { 0.0 }))
            }
            ViewType::Perspective => {
                let mut d = comb(1.0, x, y);
                let o = vsum(&d, self.vfore);
                let len = normalize(&mut d);
                Some((o, d, if aft { (self.vaft - self.vfore) * len } else { 0.0 }))
            }
            ViewType::Hemispherical => {
                let z = 1.0 - x * x * self.hn2 - y * y * self.vn2;
                if z < 0.0 {
                    return None;
                }
                let d = comb(z.sqrt(), x, y);
                let o = vsum(&d, self.vfore);
                Some((o, d, if aft { self.vaft - self.vfore } else { 0.0 }))
            }
            ViewType::Cylindrical => {
                let a = x * self.horiz * (PI / 180.0);
                let mut d = comb(a.cos(), a.sin(), y);
                let o = vsum(&d, self.vfore);
                let len = normalize(&mut d);
                Some((o, d, if aft { (self.vaft - self.vfore) * len } else { 0.0 }))
            }
            ViewType::Angular => {
                let mut x = x * (1.0 / 180.0) * self.horiz;
                let mut y = y * (1.0 / 180.0) * self.vert;
                let r2 = x * x + y * y;
                if r2 > 1.0 {
                    return None;
                }
                let r = r2.sqrt();
                let z = (PI * r).cos();
                let s = if r <= FTINY { PI } else { (1.0 - z * z).sqrt() / r };
                x *= s;
                y *= s;
                let d = comb(z, x, y);
                let o = vsum(&d, self.vfore);
                Some((o, d, if aft { self.vaft - self.vfore } else { 0.0 }))
            }
            ViewType::Planisphere => {
                let mut x = x * self.hn2.sqrt();
                let mut y = y * self.vn2.sqrt();
                let dd = x * x + y * y;
                let z = (1.0 - dd) / (1.0 + dd);
                x *= 1.0 + z;
                y *= 1.0 + z;
                let d = comb(z, x, y);
                let o = vsum(&d, self.vfore);
                Some((o, d, if aft { self.vaft - self.vfore } else { 0.0 }))
            }
        }
    }

    /// Radiance's `viewloc`: image location `[x, y, distance]` of world point
    /// `p` and its [`vl`] flags, `None` where it has no location (`VL_BAD`).
    pub fn loc(&self, p: &[f64; 3]) -> Option<([f64; 3], u32)> {
        let mut flags = vl::GOOD;
        let mut disp = [p[0] - self.vp[0], p[1] - self.vp[1], p[2] - self.vp[2]];
        let mut ip = [0.0f64; 3];
        let aft = self.vaft > FTINY;
        let generic_xy;
        match self.vtype {
            ViewType::Parallel => {
                ip[2] = dot(&disp, &self.vdir) - self.vfore;
                generic_xy = true;
            }
            ViewType::Perspective => {
                let mut d = dot(&disp, &self.vdir);
                if aft && d >= self.vaft {
                    flags |= vl::BEYOND;
                }
                ip[2] = dot(&disp, &disp).sqrt();
                if d < -FTINY {
                    ip[2] = -ip[2];
                    d = -d;
                } else if d <= FTINY {
                    return None;
                }
                d = 1.0 / d;
                for c in disp.iter_mut() {
                    *c *= d;
                }
                if ip[2] < 0.0 {
                    d = -d;
                }
                ip[2] *= 1.0 - self.vfore * d;
                generic_xy = true;
            }
            ViewType::Hemispherical => {
                let d = normalize(&mut disp);
                ip[2] = if dot(&disp, &self.vdir) < 0.0 { -d } else { d };
                ip[2] -= self.vfore;
                generic_xy = true;
            }
            ViewType::Cylindrical => {
                let d = dot(&disp, &self.hvec);
                let d2 = dot(&disp, &self.vdir);
                ip[0] = 180.0 / PI * d.atan2(d2) / self.horiz + 0.5 - self.hoff;
                let r2 = d * d + d2 * d2;
                if r2 <= FTINY * FTINY {
                    return None;
                }
                if aft && r2 >= self.vaft * self.vaft {
                    flags |= vl::BEYOND;
                }
                let inv = 1.0 / r2.sqrt();
                ip[1] = dot(&disp, &self.vvec) * inv / self.vn2 + 0.5 - self.voff;
                ip[2] = dot(&disp, &disp).sqrt();
                ip[2] *= 1.0 - self.vfore * inv;
                generic_xy = false;
            }
            ViewType::Angular => {
                ip[0] = 0.5 - self.hoff;
                ip[1] = 0.5 - self.voff;
                ip[2] = normalize(&mut disp) - self.vfore;
                let d = dot(&disp, &self.vdir);
                if d >= 1.0 - FTINY {
                } else if d <= -(1.0 - FTINY) {
                    ip[0] += 180.0 / self.horiz;
                } else {
                    let f = (180.0 / PI) * d.acos() / (1.0 - d * d).sqrt();
                    ip[0] += dot(&disp, &self.hvec) * f / self.horiz;
                    ip[1] += dot(&disp, &self.vvec) * f / self.vert;
                }
                generic_xy = false;
            }
            ViewType::Planisphere => {
                ip[0] = 0.5 - self.hoff;
                ip[1] = 0.5 - self.voff;
                ip[2] = normalize(&mut disp) - self.vfore;
                let d = dot(&disp, &self.vdir);
                if d >= 1.0 - FTINY {
                } else if d <= -(1.0 - FTINY) {
                    return None;
                } else {
                    ip[0] += dot(&disp, &self.hvec) / ((1.0 + d) * self.hn2.sqrt());
                    ip[1] += dot(&disp, &self.vvec) / ((1.0 + d) * self.vn2.sqrt());
                }
                generic_xy = false;
            }
        }
        if generic_xy {
            ip[0] = dot(&disp, &self.hvec) / self.hn2 + 0.5 - self.hoff;
            ip[1] = dot(&disp, &self.vvec) / self.vn2 + 0.5 - self.voff;
        }
        if ip[2] <= 0.0 {
            flags |= vl::BEHIND;
        } else if self.vtype != ViewType::Perspective && self.vtype != ViewType::Cylindrical && aft && ip[2] >= self.vaft - self.vfore {
            flags |= vl::BEYOND;
        }
        if 0.0 >= ip[0] || ip[0] >= 1.0 || 0.0 >= ip[1] || ip[1] >= 1.0 {
            flags |= vl::OUTSIDE;
        }
        Some((ip, flags))
    }

    /// Radiance's `jitteraperture` for depth of field: moves a ray from
    /// [`View::ray`] to a random point of an aperture of diameter `dia` and
    /// re-aims it at the focal distance. `rand` holds the uniform [0,1)
    /// numbers it draws, in Radiance's order (two for the disk point; the
    /// third only for fisheye and cylindrical views). Returns false if the
    /// ray degenerates (Radiance then gives no ray).
    pub fn jitter_aperture(&self, org: &mut [f64; 3], dir: &mut [f64; 3], dia: f64, rand: [f64; 3]) -> bool {
        if dia <= FTINY {
            return true;
        }
        let mut df = square2disk(rand[0], rand[1]);
        df[0] *= 0.5 * dia;
        df[1] *= 0.5 * dia;
        if matches!(self.vtype, ViewType::Perspective | ViewType::Parallel) {
            let mut adj = 1.0;
            if self.vtype == ViewType::Perspective {
                adj /= dot(dir, &self.vdir);
            }
            df[0] /= self.hn2.sqrt();
            df[1] /= self.vn2.sqrt();
            for i in (0..3).rev() {
                org[i] = self.vp[i] + df[0] * self.hvec[i] + df[1] * self.vvec[i];
                dir[i] = self.vp[i] + adj * self.vdist * dir[i] - org[i];
            }
        } else {
            let adj = PI / 4.0 * dia * (0.5 - rand[2]);
            if self.vtype != ViewType::Angular && self.vtype != ViewType::Planisphere {
                if self.vtype != ViewType::Cylindrical {
                    df[0] /= self.hn2.sqrt();
                }
                df[1] /= self.vn2.sqrt();
            }
            for i in (0..3).rev() {
                org[i] = self.vp[i] + df[0] * self.hvec[i] + df[1] * self.vvec[i] + adj * self.vdir[i];
                dir[i] = self.vp[i] + self.vdist * dir[i] - org[i];
            }
        }
        if normalize(dir) == 0.0 {
            return false;
        }
        let mut adj = self.vfore;
        if adj <= FTINY {
            return true;
        }
        if self.vtype == ViewType::Perspective {
            adj /= dot(dir, &self.vdir);
        }
        for i in 0..3 {
            org[i] += dir[i] * adj;
        }
        true
    }

    /// The view text of `fprintview` (with its leading space), e.g.
    /// ` -vtv -vp 0 -6 2 -vd 0 1 -0.3 -vu 0 0 1 -vh 45 -vv 45 -vo 0 -va 0 -vs 0 -vl 0`:
    /// `%.7g` for `-vp` and `-vd` (vdir × vdist), `%.5g` for the rest.
    /// A header line is `"VIEW=" + format()`.
    pub fn format(&self) -> String {
        let g7 = |x: f64| fmt_g(x, 7);
        let g5 = |x: f64| fmt_g(x, 5);
        format!(
            " -vt{} -vp {} {} {} -vd {} {} {} -vu {} {} {} -vh {} -vv {} -vo {} -va {} -vs {} -vl {}",
            self.vtype.to_char(),
            g7(self.vp[0]),
            g7(self.vp[1]),
            g7(self.vp[2]),
            g7(self.vdir[0] * self.vdist),
            g7(self.vdir[1] * self.vdist),
            g7(self.vdir[2] * self.vdist),
            g5(self.vup[0]),
            g5(self.vup[1]),
            g5(self.vup[2]),
            g5(self.horiz),
            g5(self.vert),
            g5(self.vfore),
            g5(self.vaft),
            g5(self.hoff),
            g5(self.voff)
        )
    }

    /// The rpict `-defaults` lines for the view options (`-vtv ... -vl`).
    pub fn defaults_text(&self) -> String {
        use crate::header::fmt_f;
        let f = fmt_f;
        format!(
            "-vt{}\t\t\t\t# view type {}\n-vp {} {} {}\t# view point\n-vd {} {} {}\t# view direction\n-vu {} {} {}\t# view up\n-vh {}\t\t\t# view horizontal size\n-vv {}\t\t\t# view vertical size\n-vo {}\t\t\t# view fore clipping plane\n-va {}\t\t\t# view aft clipping plane\n-vs {}\t\t\t# view shift\n-vl {}\t\t\t# view lift\n",
            self.vtype.to_char(), self.vtype.name(),
            f(self.vp[0]), f(self.vp[1]), f(self.vp[2]),
            f(self.vdir[0]), f(self.vdir[1]), f(self.vdir[2]),
            f(self.vup[0]), f(self.vup[1]), f(self.vup[2]),
            f(self.horiz), f(self.vert), f(self.vfore), f(self.vaft), f(self.hoff), f(self.voff)
        )
    }
}

/// Shirley–Chiu square-to-disk map (`square2disk`), as in Radiance.
pub fn square2disk(seedx: f64, seedy: f64) -> [f64; 2] {
    let a = 2.0 * seedx - 1.0;
    let b = 2.0 * seedy - 1.0;
    let (mut r, phi);
    if a > -b {
        if a > b {
            r = a;
            phi = (PI / 4.0) * (b / a);
        } else {
            r = b;
            phi = (PI / 4.0) * (2.0 - a / b);
        }
    } else if a < b {
        r = -a;
        phi = (PI / 4.0) * (4.0 + b / a);
    } else {
        r = -b;
        phi = if b != 0.0 { (PI / 4.0) * (6.0 - a / b) } else { 0.0 };
    }
    r *= 0.9999999999999;
    [r * phi.cos(), r * phi.sin()]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(v: &[&str]) -> Vec<String> {
        v.iter().map(|x| x.to_string()).collect()
    }

    #[test]
    fn options() {
        let mut v = View::default();
        assert_eq!(parse_view_arg(&mut v, &s(&["-vth"])).unwrap(), 1);
        assert_eq!(v.vtype, ViewType::Hemispherical);
        assert_eq!(parse_view_arg(&mut v, &s(&["-vp", "1", "2", "3e1", "x"])).unwrap(), 4);
        assert_eq!(v.vp, [1.0, 2.0, 30.0]);
        assert_eq!(parse_view_arg(&mut v, &s(&["-vp", "1", "2"])).unwrap(), 0);
        assert_eq!(parse_view_arg(&mut v, &s(&["-vp", "1", "2", "x"])).unwrap(), 0);
        assert_eq!(parse_view_arg(&mut v, &s(&["-vhx", "1"])).unwrap(), 0);
        assert_eq!(parse_view_arg(&mut v, &s(&["-vt"])).unwrap(), 0);
        assert_eq!(parse_view_arg(&mut v, &s(&["-x", "1"])).unwrap(), 0);
        assert!(parse_view_arg(&mut v, &s(&["-vtq"])).is_err());
        assert_eq!(parse_view_arg(&mut v, &s(&["-vs", ".5"])).unwrap(), 2);
        assert_eq!(v.hoff, 0.5);
        assert!(parse_view_arg(&mut v, &s(&["-vf", "/nonexistent/file.vf"])).unwrap_err().starts_with("cannot open view file"));
    }

    #[test]
    fn scan() {
        let mut v = View::default();
        let n = scan_view(&mut v, "rvu -vtv -vp 1 2 3 -vd 0 -1 0 junk -vh 60 -vv -vx 3 -vu 0 0 1\n").unwrap();
        assert_eq!(n, 5);
        assert_eq!(v.vp, [1.0, 2.0, 3.0]);
        assert_eq!(v.horiz, 60.0);
        assert!(is_view_line("VIEW= -vtv", &[]));
        assert!(is_view_line("/usr/bin/rpict -vp 1 1 1", &[]));
        assert!(!is_view_line("oconv x.rad", &[]));
        assert!(!is_view_line(" rpict -vp 1 1 1", &[]));
    }

    #[test]
    fn setup_errors() {
        let mut v = View { horiz: 180.0, ..View::default() };
        assert_eq!(v.setup().unwrap_err(), "illegal horizontal view size");
        let mut v = View { vup: [0.0, 1.0, 0.0], ..View::default() };
        assert_eq!(v.setup().unwrap_err(), "view up parallel to view direction");
        let mut v = View { vaft: 1.0, vfore: 2.0, ..View::default() };
        assert_eq!(v.setup().unwrap_err(), "illegal fore/aft clipping plane");
        let mut v = View { vdir: [0.0; 3], ..View::default() };
        assert_eq!(v.setup().unwrap_err(), "zero view direction");
        let mut v = View::default();
        v.setup().unwrap();
        assert_eq!(v.format(), " -vtv -vp 0 0 0 -vd 0 1 0 -vu 0 0 1 -vh 45 -vv 45 -vo 0 -va 0 -vs 0 -vl 0");
    }

    #[test]
    fn aspect_rule() {
        // spec examples
        let mut v = View::default();
        v.setup().unwrap();
        assert_eq!(normaspect(v.aspect(), 1.0, 64, 48), (1.0, 48, 48));
        let (pa, x, y) = normaspect(v.aspect(), 0.0, 64, 48);
        assert_eq!((x, y), (64, 48));
        assert!((pa - 64.0 / 48.0).abs() < 1e-12);
        assert_eq!(normaspect(v.aspect(), 1.5, 64, 64), (1.5, 64, 43));
        let mut v = View { horiz: 60.0, vert: 40.0, ..View::default() };
        v.setup().unwrap();
        assert_eq!(normaspect(v.aspect(), 1.0, 100, 100), (1.0, 100, 63));
        let mut v = View { vtype: ViewType::Hemispherical, horiz: 180.0, vert: 180.0, ..View::default() };
        v.setup().unwrap();
        assert_eq!(normaspect(v.aspect(), 1.0, 100, 80), (1.0, 80, 80));
    }

    #[test]
    fn loc_inverts_ray() {
        for t in ['v', 'l', 'a', 'h', 's', 'c'] {
            let mut v = View { vtype: ViewType::from_char(t).unwrap(), vp: [1.0, 2.0, 3.0], vdir: [0.3, 1.0, -0.2], ..View::default() };
            if t == 'l' {
                v.horiz = 4.0;
                v.vert = 3.0;
            }
            v.setup().unwrap();
            let (o, d, _) = v.ray(0.3, 0.6).unwrap();
            let p = [o[0] + 5.0 * d[0], o[1] + 5.0 * d[1], o[2] + 5.0 * d[2]];
            let (ip, fl) = v.loc(&p).unwrap();
            assert_eq!(fl, vl::GOOD, "{t}");
            assert!((ip[0] - 0.3).abs() < 1e-6 && (ip[1] - 0.6).abs() < 1e-6, "{t} {ip:?}");
        }
    }
}
