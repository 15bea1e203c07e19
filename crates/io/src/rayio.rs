//! rtrace ray input and value output formats (Radiance `src/rt/rtrace.c`:
//! `getvec`/`nextray`, `setrtoutput`, `printvals`, the `oput*` functions,
//! `puta`/`putf`/`putd`, `putscolor`; `src/rt/rtmain.c` header output;
//! `src/common/header.c` `fputformat`).
//!
//! * [`RayReader`] reads `ox oy oz dx dy dz` rays in `-fa`, `-ff` or `-fd` form.
//! * [`OutputSpec`] is the parsed `-o<letters>` specification, validated the way
//!   rtrace validates it, with the `NCOMP=` count and the cast-only flag.
//! * [`ValueWriter`] writes one [`RayRecord`] in `a`/`f`/`d`/`c` output form.
//! * [`OutputColor`] converts the renderer's RGB into the `-p*` output space.
//! * [`RtraceHeader`] writes rtrace's information header.
//!
//! Nothing here depends on the renderer: the renderer fills a [`RayRecord`] for
//! each ray it reports.

use std::io::{self, Read, Write};

// ---------------------------------------------------------------------------
// Formats

/// Number format of ray input or value output (`-f<in><out>`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// `a`: ASCII words.
    Ascii,
    /// `f`: native-endian 32-bit floats.
    Float,
    /// `d`: native-endian 64-bit doubles.
    Double,
    /// `c`: one 4-byte RGBE (or XYZE) per ray; output only.
    Color,
}

impl Format {
    /// The format for an option letter (`a f d c`), `None` for anything else.
    pub fn from_char(c: char) -> Option<Format> {
        match c {
            'a' => Some(Format::Ascii),
            'f' => Some(Format::Float),
            'd' => Some(Format::Double),
            'c' => Some(Format::Color),
            _ => None,
        }
    }

    /// The option letter of this format.
    pub fn as_char(self) -> char {
        match self {
            Format::Ascii => 'a',
            Format::Float => 'f',
            Format::Double => 'd',
            Format::Color => 'c',
        }
    }

    /// The name used in `FORMAT=` and in `-defaults` (`formstr`): `ascii`,
    /// `float`, `double`, or `32-bit_rle_rgbe` / `32-bit_rle_xyze` (with `xyz`).
    pub fn name(self, xyz: bool) -> &'static str {
        match self {
            Format::Ascii => "ascii",
            Format::Float => "float",
            Format::Double => "double",
            Format::Color if xyz => "32-bit_rle_xyze",
            Format::Color => "32-bit_rle_rgbe",
        }
    }

    /// Size in bytes of one binary real (0 for ASCII, 4 for the colour format).
    pub fn real_size(self) -> usize {
        match self {
            Format::Ascii => 0,
            Format::Float | Format::Color => 4,
            Format::Double => 8,
        }
    }
}

// ---------------------------------------------------------------------------
// Number syntax (Radiance `words.c` `iskip`/`fskip`)

fn skip_int(s: &[u8]) -> Option<usize> {
    let mut i = 0;
    while i < s.len() && is_c_space(s[i]) {
        i += 1;
    }
    if i < s.len() && (s[i] == b'-' || s[i] == b'+') {
        i += 1;
    }
    if i >= s.len() || !s[i].is_ascii_digit() {
        return None;
    }
    while i < s.len() && s[i].is_ascii_digit() {
        i += 1;
    }
    Some(i)
}

fn skip_float(s: &[u8]) -> Option<usize> {
    let mut i = 0;
    while i < s.len() && is_c_space(s[i]) {
        i += 1;
    }
    if i < s.len() && (s[i] == b'-' || s[i] == b'+') {
        i += 1;
    }
    let mut mark = i; // like fskip's `s`, advanced past a '.'
    while i < s.len() && s[i].is_ascii_digit() {
        i += 1;
    }
    if i < s.len() && s[i] == b'.' {
        i += 1;
        mark += 1;
        while i < s.len() && s[i].is_ascii_digit() {
            i += 1;
        }
    }
    if i == mark {
        return None;
    }
    if i < s.len() && (s[i] == b'e' || s[i] == b'E') {
        i += 1;
        if i < s.len() && is_c_space(s[i]) {
            return None;
        }
        return skip_int(&s[i..]).map(|n| i + n);
    }
    Some(i)
}

/// C `isspace` in the "C" locale.
fn is_c_space(c: u8) -> bool {
    matches!(c, b' ' | b'\t' | b'\n' | b'\r' | 0x0b | 0x0c)
}

/// True if `s` is an integer the way Radiance's `isintd(s, " \t\r\n")` checks
/// option values: optional spaces and sign, digits, then the end or a space.
pub fn is_int_word(s: &str) -> bool {
    let b = s.as_bytes();
    match skip_int(b) {
        Some(n) => n == b.len() || matches!(b[n], b' ' | b'\t' | b'\r' | b'\n'),
        None => false,
    }
}

/// True if `s` is a real number the way Radiance's `isfltd(s, " \t\r\n")`
/// checks option values (`[sign]digits[.digits][e[sign]digits]`, no `inf`/`nan`).
pub fn is_float_word(s: &str) -> bool {
    let b = s.as_bytes();
    match skip_float(b) {
        Some(n) => n == b.len() || matches!(b[n], b' ' | b'\t' | b'\r' | b'\n'),
        None => false,
    }
}

/// True if the whole of `s` is a real number (Radiance `isflt`).
pub fn is_float_exact(s: &str) -> bool {
    let b = s.as_bytes();
    skip_float(b) == Some(b.len())
}

/// C `atof`: the longest leading real number of `s`, 0 if none.
pub fn atof(s: &str) -> f64 {
    let b = s.as_bytes();
    let mut i = 0;
    while i < b.len() && is_c_space(b[i]) {
        i += 1;
    }
    let t = &s[i..];
    // Also accept C's inf/nan spellings as atof does.
    let lower: String = t.chars().take(8).collect::<String>().to_ascii_lowercase();
    let (neg, body) = match lower.as_bytes().first() {
        Some(b'-') => (true, &lower[1..]),
        Some(b'+') => (false, &lower[1..]),
        _ => (false, &lower[..]),
    };
    if body.starts_with("inf") {
        return if neg { f64::NEG_INFINITY } else { f64::INFINITY };
    }
    if body.starts_with("nan") {
        return f64::NAN;
    }
    match skip_float(t.as_bytes()) {
        Some(n) => parse_c_float(&t[..n]),
        None => 0.0,
    }
}

/// C `atoi`: the leading integer of `s` (saturating), 0 if none.
pub fn atoi(s: &str) -> i64 {
    let b = s.as_bytes();
    match skip_int(b) {
        Some(n) => {
            let t = s[..n].trim_start_matches(|c: char| c.is_ascii_whitespace());
            let (neg, digits) = match t.as_bytes()[0] {
                b'-' => (true, &t[1..]),
                b'+' => (false, &t[1..]),
                _ => (false, t),
            };
            let mut v: i64 = 0;
            for d in digits.bytes() {
                v = v.saturating_mul(10).saturating_add((d - b'0') as i64);
            }
            if neg {
                -v
            } else {
                v
            }
        }
        None => 0,
    }
}

/// Parse text already checked by `skip_float` (forms like `5.`, `.5`, `1.e3`).
fn parse_c_float(t: &str) -> f64 {
    let t = t.trim_start_matches(|c: char| c.is_ascii_whitespace());
    if let Ok(v) = t.parse::<f64>() {
        return v;
    }
    // Normalise "1.e5" / "5." style mantissas that Rust may refuse.
    let (mant, exp) = match t.find(['e', 'E']) {
        Some(p) => (&t[..p], &t[p..]),
        None => (t, ""),
    };
    let mut m = mant.to_string();
    if m.ends_with('.') {
        m.push('0');
    }
    if let Some(p) = m.find('.') {
        if p == 0 || !m.as_bytes()[p - 1].is_ascii_digit() {
            m.insert(p, '0');
        }
    }
    format!("{m}{exp}").parse::<f64>().unwrap_or(0.0)
}

// ---------------------------------------------------------------------------
// Ray input

/// Reader of rtrace input rays (`-fa`, `-ff`, `-fd`).
///
/// ASCII input is whitespace-separated words (quotes group words as in
/// Radiance's `fgetword`, and a word is cut at 31 characters); any word that is
/// not a real number, or the end of input, ends the input, and a partial
/// trailing ray is ignored. Binary input is native-endian `f32`/`f64`; a
/// truncated record ends the input.
pub struct RayReader<R: Read> {
    inner: R,
    fmt: Format,
    buf: Vec<u8>,
    pos: usize,
    end: usize,
    eof: bool,
    done: bool,
}

impl<R: Read> RayReader<R> {
    /// A reader of rays in `fmt` (`Ascii`, `Float` or `Double`; `Color` is
    /// not an input format and gives an error).
    pub fn new(inner: R, fmt: Format) -> Result<Self, String> {
        if fmt == Format::Color {
            return Err("bad input format 'c'".to_string());
        }
        Ok(RayReader { inner, fmt, buf: vec![0; 8192], pos: 0, end: 0, eof: false, done: false })
    }

    /// The input format.
    pub fn format(&self) -> Format {
        self.fmt
    }

    fn fill(&mut self) -> io::Result<bool> {
        if self.pos < self.end {
            return Ok(true);
        }
        if self.eof {
            return Ok(false);
        }
        loop {
            match self.inner.read(&mut self.buf) {
                Ok(0) => {
                    self.eof = true;
                    return Ok(false);
                }
                Ok(n) => {
                    self.pos = 0;
                    self.end = n;
                    return Ok(true);
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(e),
            }
        }
    }

    fn getc(&mut self) -> io::Result<Option<u8>> {
        if !self.fill()? {
            return Ok(None);
        }
        let c = self.buf[self.pos];
        self.pos += 1;
        Ok(Some(c))
    }

    /// Radiance `fgetword(buf, 32, fp)`: `None` at end of input.
    fn get_word(&mut self) -> io::Result<Option<Vec<u8>>> {
        let mut c = self.getc()?;
        while matches!(c, Some(ch) if is_c_space(ch)) {
            c = self.getc()?;
        }
        let mut quote: Option<u8> = None;
        if let Some(ch @ (b'"' | b'\'')) = c {
            quote = Some(ch);
            c = self.getc()?;
        }
        let mut word = Vec::new();
        let mut room: i32 = 32;
        while let Some(ch) = c {
            if Some(ch) == quote {
                quote = None;
            } else if quote.is_none() && (ch == b'"' || ch == b'\'') {
                quote = Some(ch);
            } else {
                if quote.is_none() && is_c_space(ch) {
                    break;
                }
                room -= 1;
                if room <= 0 {
                    break;
                }
                word.push(ch);
            }
            c = self.getc()?;
        }
        if c.is_none() && word.is_empty() {
            return Ok(None);
        }
        Ok(Some(word))
    }

    fn get_real_ascii(&mut self) -> io::Result<Option<f64>> {
        match self.get_word()? {
            None => Ok(None),
            Some(w) => {
                let s = String::from_utf8_lossy(&w);
                if is_float_exact(&s) {
                    Ok(Some(parse_c_float(&s)))
                } else {
                    Ok(None)
                }
            }
        }
    }

    fn read_exact_or_end(&mut self, out: &mut [u8]) -> io::Result<bool> {
        let mut got = 0;
        while got < out.len() {
            if !self.fill()? {
                return Ok(false);
            }
            let n = (self.end - self.pos).min(out.len() - got);
            out[got..got + n].copy_from_slice(&self.buf[self.pos..self.pos + n]);
            self.pos += n;
            got += n;
        }
        Ok(true)
    }

    /// The next ray `[ox, oy, oz, dx, dy, dz]` as given (direction not
    /// normalised), or `None` at the end of input. Once `None` is returned,
    /// every later call returns `None`.
    pub fn next_ray(&mut self) -> io::Result<Option<[f64; 6]>> {
        if self.done {
            return Ok(None);
        }
        let mut ray = [0.0f64; 6];
        match self.fmt {
            Format::Ascii => {
                for v in ray.iter_mut() {
                    match self.get_real_ascii()? {
                        Some(x) => *v = x,
                        None => {
                            self.done = true;
                            return Ok(None);
                        }
                    }
                }
            }
            Format::Float => {
                let mut b = [0u8; 24];
                if !self.read_exact_or_end(&mut b)? {
                    self.done = true;
                    return Ok(None);
                }
                for (i, v) in ray.iter_mut().enumerate() {
                    *v = f32::from_ne_bytes([b[4 * i], b[4 * i + 1], b[4 * i + 2], b[4 * i + 3]]) as f64;
                }
            }
            Format::Double => {
                let mut b = [0u8; 48];
                if !self.read_exact_or_end(&mut b)? {
                    self.done = true;
                    return Ok(None);
                }
                for (i, v) in ray.iter_mut().enumerate() {
                    let mut e = [0u8; 8];
                    e.copy_from_slice(&b[8 * i..8 * i + 8]);
                    *v = f64::from_ne_bytes(e);
                }
            }
            Format::Color => {
                self.done = true;
                return Ok(None);
            }
        }
        Ok(Some(ray))
    }
}

/// True if a ray's direction is exactly (0,0,0): rtrace's flush request.
pub fn is_flush_request(ray: &[f64; 6]) -> bool {
    ray[3] == 0.0 && ray[4] == 0.0 && ray[5] == 0.0
}

/// Normalise a direction in place, returning its original length, exactly as
/// Radiance's `normalize` does (a first-order approximation when |d|² is
/// within 1e-6 of 1, else multiplication by 1/|d|; 0 for a zero vector, which
/// is left unchanged).
pub fn normalize(d: &mut [f64; 3]) -> f64 {
    let mut k = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    if k == 0.0 {
        return 0.0;
    }
    let len;
    if (1.0 - 1e-6..=1.0 + 1e-6).contains(&k) {
        len = 0.5 + 0.5 * k;
        k = 2.0 - len;
    } else {
        len = k.sqrt();
        k = 1.0 / len;
    }
    for c in d.iter_mut() {
        *c *= k;
    }
    len
}

// ---------------------------------------------------------------------------
// Output specification

/// One output field letter of `-o<spec>`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Field {
    /// `o`: ray origin (3).
    Origin,
    /// `d`: normalised ray direction (3).
    Direction,
    /// `v`: value (colour).
    Value,
    /// `V`: contribution to the primary = value × coefficient (colour).
    Contribution,
    /// `w`: ray weight (1).
    Weight,
    /// `W`: cumulative coefficient to the primary (colour, unscaled).
    Coefficient,
    /// `l`: effective length (1).
    LengthEff,
    /// `L`: first intersection distance (1).
    LengthFirst,
    /// `c`: local (u,v) coordinates (2).
    LocalUv,
    /// `p`: intersection point (3).
    Point,
    /// `n`: perturbed normal (3).
    Normal,
    /// `N`: unperturbed, un-flipped normal (3).
    NormalUnperturbed,
    /// `s`: surface name (1 word).
    Surface,
    /// `m`: modifier name (1 word).
    Modifier,
    /// `M`: material name (1 word).
    Material,
    /// `r`: mirrored contribution (colour).
    Mirrored,
    /// `x`: unmirrored contribution = value − mirrored (colour).
    Unmirrored,
    /// `R`: mirrored ray length (1).
    MirroredLen,
    /// `X`: unmirrored ray length (1).
    UnmirroredLen,
    /// `~`: a literal `~` word.
    Tilde,
}

impl Field {
    /// The field for an output letter.
    pub fn from_char(c: char) -> Option<Field> {
        Some(match c {
            'o' => Field::Origin,
            'd' => Field::Direction,
            'v' => Field::Value,
            'V' => Field::Contribution,
            'w' => Field::Weight,
            'W' => Field::Coefficient,
            'l' => Field::LengthEff,
            'L' => Field::LengthFirst,
            'c' => Field::LocalUv,
            'p' => Field::Point,
            'n' => Field::Normal,
            'N' => Field::NormalUnperturbed,
            's' => Field::Surface,
            'm' => Field::Modifier,
            'M' => Field::Material,
            'r' => Field::Mirrored,
            'x' => Field::Unmirrored,
            'R' => Field::MirroredLen,
            'X' => Field::UnmirroredLen,
            '~' => Field::Tilde,
            _ => return None,
        })
    }

    /// The output letter of this field.
    pub fn as_char(self) -> char {
        match self {
            Field::Origin => 'o',
            Field::Direction => 'd',
            Field::Value => 'v',
            Field::Contribution => 'V',
            Field::Weight => 'w',
            Field::Coefficient => 'W',
            Field::LengthEff => 'l',
            Field::LengthFirst => 'L',
            Field::LocalUv => 'c',
            Field::Point => 'p',
            Field::Normal => 'n',
            Field::NormalUnperturbed => 'N',
            Field::Surface => 's',
            Field::Modifier => 'm',
            Field::Material => 'M',
            Field::Mirrored => 'r',
            Field::Unmirrored => 'x',
            Field::MirroredLen => 'R',
            Field::UnmirroredLen => 'X',
            Field::Tilde => '~',
        }
    }

    /// Number of output components (`ncolor` for colour fields; names 1; `~` 0).
    pub fn ncomp(self, ncolor: usize) -> usize {
        match self {
            Field::Origin | Field::Direction | Field::Point | Field::Normal | Field::NormalUnperturbed => 3,
            Field::Value | Field::Contribution | Field::Coefficient | Field::Mirrored | Field::Unmirrored => ncolor,
            Field::LocalUv => 2,
            Field::Weight | Field::LengthEff | Field::LengthFirst | Field::MirroredLen | Field::UnmirroredLen => 1,
            Field::Surface | Field::Modifier | Field::Material => 1,
            Field::Tilde => 0,
        }
    }

    /// True if the field needs shading (not only a ray cast): `v V W l n r x R X`.
    pub fn needs_shading(self) -> bool {
        matches!(
            self,
            Field::Value
                | Field::Contribution
                | Field::Coefficient
                | Field::LengthEff
                | Field::Normal
                | Field::Mirrored
                | Field::Unmirrored
                | Field::MirroredLen
                | Field::UnmirroredLen
        )
    }
}

/// What [`OutputSpec::parse`] needs to know about the other options.
#[derive(Clone, Debug, PartialEq)]
pub struct SpecContext {
    /// Output format (`-f?o`).
    pub out_format: Format,
    /// Components per colour: 3, or 1 with `-pY/-pS/-pM/-pA`.
    pub ncolor: usize,
    /// `-i+` given.
    pub irradiance: bool,
    /// `-I+` given.
    pub imm_irradiance: bool,
    /// `-ab` value (for the `-otV`/`-otW` accuracy warnings).
    pub ambounce: i32,
    /// `-aa` value.
    pub ambacc: f64,
    /// `-as` value.
    pub ambssamp: i32,
}

/// A parsed and validated `-o<letters>` output specification.
#[derive(Clone, Debug, PartialEq)]
pub struct OutputSpec {
    /// The letters as given.
    pub text: String,
    /// Fields printed once per primary ray (letters before any `t`/`T`).
    pub fields: Vec<Field>,
    /// Fields printed for every ray of the tree (letters after `t`/`T`);
    /// empty when not in trace mode.
    pub trace_fields: Vec<Field>,
    /// `T` seen: trace shadow rays to light sources too.
    pub trace_sources: bool,
    /// Only ray casting is needed (no shading, only distant sources marked).
    pub cast_only: bool,
    /// Components per colour value.
    pub ncolor: usize,
    /// Value count for the `NCOMP=` header line: 0 in trace mode (and then no
    /// `NCOMP=` line is written, nor when the count is 0).
    pub ncomp: usize,
}

impl OutputSpec {
    /// Parse and check `spec` (the letters after `-o`) as rtrace does.
    /// Returns the spec and the warning texts (without program prefix), or the
    /// fatal error text (without prefix), e.g. `empty output specification`,
    /// `unrecognized output option 'q'`, `color format only with -ov, -or, -ox`.
    pub fn parse(spec: &str, ctx: &SpecContext) -> Result<(OutputSpec, Vec<String>), String> {
        let chars: Vec<char> = spec.chars().collect();
        if chars.is_empty() {
            return Err("empty output specification".to_string());
        }
        if ctx.out_format == Format::Color {
            if chars.len() > 1 || !matches!(chars[0], 'v' | 'r' | 'x') {
                return Err("color format only with -ov, -or, -ox".to_string());
            }
            if ctx.ncolor < 3 {
                return Err("color format incompatible with -pY, -pS, -pM".to_string());
            }
        }
        let mut warnings = Vec::new();
        let mut fields = Vec::new();
        let mut trace_fields = Vec::new();
        let mut in_trace = false;
        let mut trace_sources = false;
        let mut cast_only = true;
        let mut ncomp = 0usize;
        for (i, &c) in chars.iter().enumerate() {
            if c == 't' || c == 'T' {
                if c == 'T' {
                    trace_sources = true;
                }
                if i + 1 < chars.len() {
                    // A later t restarts the per-ray list, as in rtrace.
                    trace_fields.clear();
                    in_trace = true;
                    cast_only = false;
                }
                continue;
            }
            let f = match Field::from_char(c) {
                Some(f) => f,
                None => return Err(format!("unrecognized output option '{c}'")),
            };
            ncomp += f.ncomp(ctx.ncolor);
            if f.needs_shading() {
                cast_only = false;
            }
            if (f == Field::Contribution || f == Field::Coefficient)
                && ctx.ambounce > 0
                && (ctx.ambacc > 1e-7 || ctx.ambssamp > 0)
            {
                warnings.push(format!("-ot{c} accuracy depends on -aa 0 -as 0"));
            }
            if in_trace {
                trace_fields.push(f);
            } else {
                fields.push(f);
            }
        }
        if !trace_fields.is_empty() {
            ncomp = 0;
        }
        if (ctx.irradiance || ctx.imm_irradiance) && cast_only {
            return Err("-I+ and -i+ options require some value output".to_string());
        }
        for f in &fields {
            if matches!(f, Field::Contribution | Field::Coefficient) {
                warnings.push("-oVW options require trace mode".to_string());
            }
            if (ctx.irradiance || ctx.imm_irradiance)
                && matches!(f, Field::Mirrored | Field::MirroredLen | Field::Unmirrored | Field::UnmirroredLen)
            {
                warnings.push("-orRxX options incompatible with -I+ and -i+".to_string());
            }
        }
        Ok((
            OutputSpec {
                text: spec.to_string(),
                fields,
                trace_fields,
                trace_sources,
                cast_only,
                ncolor: ctx.ncolor,
                ncomp,
            },
            warnings,
        ))
    }

    /// True if fields are printed for every ray of the tree (`t`/`T` mode).
    pub fn trace_mode(&self) -> bool {
        !self.trace_fields.is_empty()
    }
}

// ---------------------------------------------------------------------------
// Colour output

/// Radiance `WHTEFFICACY`: luminous efficacy of equal-energy white (lm/W).
pub const WHTEFFICACY: f64 = 179.0;
/// Radiance `WHTSCOTOPIC`.
pub const WHTSCOTOPIC: f64 = 412.0;
/// Radiance `WHTMELANOPIC`.
pub const WHTMELANOPIC: f64 = 179.0;

/// Radiance's standard RGB primaries and white point (`STDPRIMS`):
/// `rx ry gx gy bx by wx wy`.
pub const STD_PRIMARIES: [f64; 8] = [0.640, 0.330, 0.290, 0.600, 0.150, 0.060, 1.0 / 3.0, 1.0 / 3.0];
/// CIE XYZ "primaries" as written in `PRIMARIES=` for `-pXYZ`.
pub const XYZ_PRIMARIES: [f64; 8] = [1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0 / 3.0, 1.0 / 3.0];

// Single-channel responses to unit R, G, B as computed by Radiance 6.0a with
// the default three-band sampling (values already multiplied by the white
// efficacy factor; measured with `rtrace -fad -pY/-pS/-pM`).
const PHOTOPIC_RGB: [f64; 3] = [47.45394179894179, 119.94894179894176, 11.597116402116402];
const SCOTOPIC_RGB: [f64; 3] = [4.652170595864805, 292.0745860990311, 115.27324330510415];
const MELANOPIC_RGB: [f64; 3] = [0.32776379034103914, 107.45189593347067, 71.2203402761883];

/// Output colour space of value fields (`-pRGB`, `-pXYZ`, `-pY`, `-pS`,
/// `-pM`, `-pA`, `-pc`).
#[derive(Clone, Debug, PartialEq)]
pub enum OutputColor {
    /// `-pRGB`: the renderer's RGB as is.
    Rgb,
    /// `-pXYZ`: CIE XYZ × 179 (Y in cd/m²).
    Xyz,
    /// `-pY`: photopic luminance × 179 (1 component).
    Photopic,
    /// `-pS`: scotopic × 412 (1 component).
    Scotopic,
    /// `-pM`: melanopic × 179 (1 component).
    Melanopic,
    /// `-pA`: mean of the channels (1 component).
    Average,
    /// `-pc`: custom primaries `rx ry gx gy bx by wx wy` (white-balanced, gamut-clipped).
    Primaries([f64; 8]),
}

impl OutputColor {
    /// Components per colour: 1 for the single-channel responses, else 3.
    pub fn ncolor(&self) -> usize {
        match self {
            OutputColor::Photopic | OutputColor::Scotopic | OutputColor::Melanopic | OutputColor::Average => 1,
            _ => 3,
        }
    }

    /// `PRIMARIES=` values for the header: `Some` for XYZ and custom primaries only.
    pub fn header_primaries(&self) -> Option<[f64; 8]> {
        match self {
            OutputColor::Xyz => Some(XYZ_PRIMARIES),
            OutputColor::Primaries(p) => Some(*p),
            _ => None,
        }
    }

    /// True for `-pXYZ` (the colour format is then `32-bit_rle_xyze`).
    pub fn is_xyz(&self) -> bool {
        matches!(self, OutputColor::Xyz)
    }

    /// Convert an RGB colour to this space. `scaled` applies the efficacy
    /// factor (true for `v V r x`, false for the coefficient `W`). Returns the
    /// values and their count (1 or 3).
    pub fn convert(&self, rgb: [f64; 3], scaled: bool) -> ([f64; 3], usize) {
        let dot = |k: &[f64; 3]| k[0] * rgb[0] + k[1] * rgb[1] + k[2] * rgb[2];
        match self {
            OutputColor::Rgb => (rgb, 3),
            OutputColor::Xyz => {
                let m = rgb_to_xyz_matrix(&STD_PRIMARIES);
                let mut x = mat_mul(&m, rgb);
                if scaled {
                    for c in x.iter_mut() {
                        *c *= WHTEFFICACY;
                    }
                }
                (x, 3)
            }
            OutputColor::Photopic => {
                let v = dot(&PHOTOPIC_RGB);
                ([if scaled { v } else { v / WHTEFFICACY }, 0.0, 0.0], 1)
            }
            OutputColor::Scotopic => {
                let v = dot(&SCOTOPIC_RGB);
                ([if scaled { v } else { v / WHTSCOTOPIC }, 0.0, 0.0], 1)
            }
            OutputColor::Melanopic => {
                let v = dot(&MELANOPIC_RGB);
                ([if scaled { v } else { v / WHTMELANOPIC }, 0.0, 0.0], 1)
            }
            OutputColor::Average => ([(rgb[0] + rgb[1] + rgb[2]) / 3.0, 0.0, 0.0], 1),
            OutputColor::Primaries(p) => {
                let to_xyz = rgb_to_xyz_matrix(&STD_PRIMARIES);
                let xyz = mat_mul(&to_xyz, rgb);
                let m = xyz_to_rgb_wb_matrix(p).unwrap_or([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
                let mut c = mat_mul(&m, xyz);
                clip_gamut_lower(&mut c, xyz[1]);
                (c, 3)
            }
        }
    }
}

type Mat3 = [[f64; 3]; 3];

fn mat_mul(m: &Mat3, v: [f64; 3]) -> [f64; 3] {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

fn mat_mat(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    r
}

fn cdiag(p: &[f64; 8]) -> (f64, f64, f64) {
    let (rx, ry, gx, gy, bx, by, wx, wy) = (p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7]);
    let crd = (1.0 / wy) * (wx * (gy - by) - wy * (gx - bx) + gx * by - bx * gy);
    let cgd = (1.0 / wy) * (wx * (by - ry) - wy * (bx - rx) - rx * by + bx * ry);
    let cbd = (1.0 / wy) * (wx * (ry - gy) - wy * (rx - gx) + rx * gy - gx * ry);
    (crd, cgd, cbd)
}

/// RGB→XYZ matrix for primaries `p` (Radiance `comprgb2xyzmat`, no white balance).
pub fn rgb_to_xyz_matrix(p: &[f64; 8]) -> [[f64; 3]; 3] {
    let (rx, ry, gx, gy, bx, by) = (p[0], p[1], p[2], p[3], p[4], p[5]);
    let (crd, cgd, cbd) = cdiag(p);
    let d = rx * (gy - by) + gx * (by - ry) + bx * (ry - gy);
    [
        [rx * crd / d, gx * cgd / d, bx * cbd / d],
        [ry * crd / d, gy * cgd / d, by * cbd / d],
        [(1.0 - rx - ry) * crd / d, (1.0 - gx - gy) * cgd / d, (1.0 - bx - by) * cbd / d],
    ]
}

fn xyz_to_rgb_matrix(p: &[f64; 8]) -> Option<Mat3> {
    let (rx, ry, gx, gy, bx, by) = (p[0], p[1], p[2], p[3], p[4], p[5]);
    let (crd, cgd, cbd) = cdiag(p);
    if crd.abs() <= 1e-4 || cgd.abs() <= 1e-4 || cbd.abs() <= 1e-4 {
        return None;
    }
    Some([
        [(gy - by - bx * gy + by * gx) / crd, (bx - gx - bx * gy + gx * by) / crd, (gx * by - bx * gy) / crd],
        [(by - ry - by * rx + ry * bx) / cgd, (rx - bx - rx * by + bx * ry) / cgd, (bx * ry - rx * by) / cgd],
        [(ry - gy - ry * gx + gy * rx) / cbd, (gx - rx - gx * ry + rx * gy) / cbd, (rx * gy - gx * ry) / cbd],
    ])
}

const VKMAT: Mat3 = [[1.2694, -0.0988, -0.1706], [-0.8364, 1.8006, 0.0357], [0.0297, -0.0315, 1.0018]];
const IVKMAT: Mat3 = [[0.8156, 0.0472, 0.1372], [0.3791, 0.5769, 0.0440], [-0.0123, 0.0167, 0.9955]];

/// XYZ→RGB for primaries `p` with a von Kries white balance from equal-energy
/// white to `p`'s white (Radiance `compxyz2rgbWBmat`).
fn xyz_to_rgb_wb_matrix(p: &[f64; 8]) -> Option<Mat3> {
    let m = xyz_to_rgb_matrix(p)?;
    let ceq = |a: f64, b: f64| (a - b).abs() <= 1e-4;
    let neu = 1.0 / 3.0;
    if ceq(p[6], neu) && ceq(p[7], neu) {
        return Some(m);
    }
    let w = |x: f64, y: f64| mat_mul(&VKMAT, [x / y, 1.0, (1.0 - x - y) / y]);
    let cw1 = w(neu, neu);
    let cw2 = w(p[6], p[7]);
    let diag = [[cw2[0] / cw1[0], 0.0, 0.0], [0.0, cw2[1] / cw1[1], 0.0], [0.0, 0.0, cw2[2] / cw1[2]]];
    // Radiance's multcolormat(m3, m2, m1) sets m3 = m1·m2, so its white balance
    // is ivk·diag·vk, and the result xyz2rgb·wb (wb applied to XYZ first).
    let wb = mat_mat(&mat_mat(&IVKMAT, &diag), &VKMAT);
    Some(mat_mat(&m, &wb))
}

/// Radiance `clipgamut(col, brt, CGAMUT_LOWER, black, white)`.
fn clip_gamut_lower(col: &mut [f64; 3], brt: f64) {
    if brt < 0.0 {
        *col = [0.0; 3];
        return;
    }
    let v = brt; // (brt - 0) / (1 - 0)
    let gry = [v, v, v];
    let mut vv = 1.0f64;
    let mut any = false;
    for i in 0..3 {
        if col[i] < 0.0 {
            let t = (0.0 - gry[i]) / (col[i] - gry[i]);
            if t < vv {
                vv = t;
            }
            any = true;
        }
    }
    if any {
        for i in 0..3 {
            col[i] = vv * col[i] + (1.0 - vv) * gry[i];
        }
    }
}

/// Check `-pc` primaries as Radiance's `colorprimsOK` does: `false` for an
/// unreasonable set (rtrace then fails with "illegal primary chromaticities").
pub fn primaries_ok(p: &[f64; 8]) -> bool {
    const CEPS: f64 = 1e-4;
    let ceq = |a: f64, b: f64| a <= b + CEPS && b <= a + CEPS;
    if p[6] <= CEPS || p[6] >= 1.0 - CEPS || p[7] <= CEPS || p[7] >= 1.0 - CEPS {
        return false;
    }
    let xyzlike = (0..3).all(|i| ceq(p[2 * i], (i == 0) as i32 as f64) && ceq(p[2 * i + 1], (i == 1) as i32 as f64));
    if xyzlike {
        return true;
    }
    for i in 0..3 {
        let (x, y) = (p[2 * i], p[2 * i + 1]);
        if x <= -2.0 || y <= -2.0 || x >= 3.0 || y >= 3.0 || x + y <= -2.0 || x + y >= 3.0 {
            return false;
        }
    }
    for i in 0..4 {
        for j in i + 1..4 {
            if ceq(p[2 * i], p[2 * j]) && ceq(p[2 * i + 1], p[2 * j + 1]) {
                return false;
            }
        }
    }
    true
}

// ---------------------------------------------------------------------------
// Number formatting

/// Append `x` formatted like C `printf("%e")` (6 decimals, exponent of at
/// least two digits; `inf`, `-inf`, `nan`, `-nan` for the special values).
pub fn push_c_e(out: &mut Vec<u8>, x: f64) {
    push_c_e_prec(out, x, 6);
}

/// Append `x` formatted like C `printf("%.<prec>e")`.
pub fn push_c_e_prec(out: &mut Vec<u8>, x: f64, prec: usize) {
    if x.is_nan() {
        out.extend_from_slice(if x.is_sign_negative() { b"-nan" } else { b"nan" });
        return;
    }
    if x.is_infinite() {
        out.extend_from_slice(if x < 0.0 { b"-inf" } else { b"inf" });
        return;
    }
    let s = format!("{:.*e}", prec, x);
    let (mant, exp) = match s.split_once('e') {
        Some(t) => t,
        None => (s.as_str(), "0"),
    };
    out.extend_from_slice(mant.as_bytes());
    out.push(b'e');
    let (sign, digits) = match exp.strip_prefix('-') {
        Some(d) => (b'-', d),
        None => (b'+', exp),
    };
    out.push(sign);
    if digits.len() < 2 {
        out.push(b'0');
    }
    out.extend_from_slice(digits.as_bytes());
}

/// `x` formatted like C `printf("%e")`.
pub fn c_e(x: f64) -> String {
    let mut v = Vec::new();
    push_c_e(&mut v, x);
    String::from_utf8(v).unwrap_or_default()
}

/// C `frexp`: `x = m · 2^e` with `0.5 <= |m| < 1` (m = 0, e = 0 for 0; the
/// value itself for non-finite input).
pub fn frexp(x: f64) -> (f64, i32) {
    if x == 0.0 || !x.is_finite() {
        return (x, 0);
    }
    let bits = x.to_bits();
    let exp = ((bits >> 52) & 0x7ff) as i32;
    if exp == 0 {
        // subnormal: scale up first
        let (m, e) = frexp(x * f64::from_bits(0x4350_0000_0000_0000)); // 2^54
        return (m, e - 54);
    }
    let e = exp - 1022;
    let m = f64::from_bits((bits & !(0x7ffu64 << 52)) | (1022u64 << 52));
    (m, e)
}

/// Radiance `setcolr`: RGB (or XYZ) to 4-byte RGBE. `m = max(r,g,b)`; if
/// `m <= 1e-32` all bytes are 0; else each byte is `int(c · mant·256/m)`
/// (0 for negative components) and the exponent byte is `e + 128`.
pub fn rgbe_encode(c: [f64; 3]) -> [u8; 4] {
    let m = c[0].max(c[1]).max(c[2]);
    if m.is_nan() || m <= 1e-32 {
        return [0; 4];
    }
    let (mant, e) = frexp(m);
    let d = mant * 256.0 / m;
    let byte = |v: f64| -> u8 {
        if v > 0.0 {
            let t = v * d;
            if t >= 255.0 {
                255
            } else {
                t as u8
            }
        } else {
            0
        }
    };
    let ex = (e + 128).clamp(0, 255) as u8;
    [byte(c[0]), byte(c[1]), byte(c[2]), ex]
}

// ---------------------------------------------------------------------------
// Ray records and value output

/// What the renderer reports for one ray, in world units. Each field is
/// written by the output letter named in brackets.
#[derive(Clone, Debug, PartialEq)]
pub struct RayRecord<'a> {
    /// \[o] ray origin as given (for `-I`, the input point).
    pub org: [f64; 3],
    /// \[d] normalised ray direction.
    pub dir: [f64; 3],
    /// \[v] ray value: radiance (irradiance with `-i`/`-I`), RGB.
    pub value: [f64; 3],
    /// \[w] ray weight (1 for the primary).
    pub weight: f64,
    /// \[W] cumulative coefficient to the primary ray, RGB. \[V] is written as
    /// `value × coef`.
    pub coef: [f64; 3],
    /// \[l] effective length: mirrored length if the mirrored part is more than
    /// half of the value (by brightness), else the unmirrored length.
    pub length_eff: f64,
    /// \[L] distance to the first intersection (1e10 if none).
    pub length_first: f64,
    /// \[c] local (u,v) surface coordinates (meshes), else 0 0.
    pub uv: [f64; 2],
    /// \[p] intersection point (the origin if no hit or a distant source).
    pub point: [f64; 3],
    /// \[n] perturbed surface normal (0 0 0 when no object was hit).
    pub normal_pert: [f64; 3],
    /// \[N] unperturbed, un-flipped surface normal (0 0 0 when no object was
    /// hit; −dir for a distant source).
    pub normal: [f64; 3],
    /// \[s] name of the object hit; `None` (written `*`) when nothing was hit.
    pub surface: Option<&'a str>,
    /// \[m] its modifier's name (`void` for a void modifier); `None` = `*`.
    pub modifier: Option<&'a str>,
    /// \[M] its material's name (`void` if none); `None` = `*`.
    pub material: Option<&'a str>,
    /// \[r] mirrored (specular) contribution, RGB; \[x] is `value − mirrored`.
    pub mirrored: [f64; 3],
    /// \[R] mirrored ray length.
    pub mirrored_len: f64,
    /// \[X] unmirrored ray length.
    pub unmirrored_len: f64,
}

impl<'a> RayRecord<'a> {
    /// rtrace's "bogus" record for a flush request or an empty result: value 0,
    /// weight 1, coefficient 1, lengths 1e10, names `*`, normals 0; origin and
    /// direction as given (rtrace repeats the previous ray's).
    pub fn bogus(org: [f64; 3], dir: [f64; 3]) -> RayRecord<'static> {
        RayRecord {
            org,
            dir,
            value: [0.0; 3],
            weight: 1.0,
            coef: [1.0; 3],
            length_eff: 1e10,
            length_first: 1e10,
            uv: [0.0; 2],
            point: org,
            normal_pert: [0.0; 3],
            normal: [0.0; 3],
            surface: None,
            modifier: None,
            material: None,
            mirrored: [0.0; 3],
            mirrored_len: 1e10,
            unmirrored_len: 1e10,
        }
    }
}

/// Writer of value records in one output format and colour space.
#[derive(Clone, Debug, PartialEq)]
pub struct ValueWriter {
    /// Output number format.
    pub format: Format,
    /// Output colour space.
    pub color: OutputColor,
}

impl ValueWriter {
    /// A writer for `format` and `color`.
    pub fn new(format: Format, color: OutputColor) -> Self {
        ValueWriter { format, color }
    }

    fn put_reals(&self, out: &mut Vec<u8>, v: &[f64]) {
        match self.format {
            Format::Ascii => {
                for &x in v {
                    push_c_e(out, x);
                    out.push(b'\t');
                }
            }
            Format::Float | Format::Color => {
                for &x in v {
                    out.extend_from_slice(&(x as f32).to_ne_bytes());
                }
            }
            Format::Double => {
                for &x in v {
                    out.extend_from_slice(&x.to_ne_bytes());
                }
            }
        }
    }

    fn put_color(&self, out: &mut Vec<u8>, rgb: [f64; 3], scaled: bool) {
        let (c, n) = self.color.convert(rgb, scaled);
        if self.format == Format::Color && n == 3 {
            out.extend_from_slice(&rgbe_encode(c));
        } else {
            self.put_reals(out, &c[..n]);
        }
    }

    fn put_name(out: &mut Vec<u8>, name: Option<&str>) {
        out.extend_from_slice(name.unwrap_or("*").as_bytes());
        out.push(b'\t');
    }

    /// Append `fields` of `rec`, without indentation or record terminator.
    pub fn write_fields(&self, out: &mut Vec<u8>, fields: &[Field], rec: &RayRecord) {
        for f in fields {
            match f {
                Field::Origin => self.put_reals(out, &rec.org),
                Field::Direction => self.put_reals(out, &rec.dir),
                Field::Value => self.put_color(out, rec.value, true),
                Field::Contribution => {
                    let c = [rec.value[0] * rec.coef[0], rec.value[1] * rec.coef[1], rec.value[2] * rec.coef[2]];
                    self.put_color(out, c, true)
                }
                Field::Weight => self.put_reals(out, &[rec.weight]),
                Field::Coefficient => self.put_color(out, rec.coef, false),
                Field::LengthEff => self.put_reals(out, &[rec.length_eff]),
                Field::LengthFirst => self.put_reals(out, &[rec.length_first]),
                Field::LocalUv => self.put_reals(out, &rec.uv),
                Field::Point => self.put_reals(out, &rec.point),
                Field::Normal => self.put_reals(out, &rec.normal_pert),
                Field::NormalUnperturbed => self.put_reals(out, &rec.normal),
                Field::Surface => Self::put_name(out, rec.surface),
                Field::Modifier => Self::put_name(out, rec.modifier),
                Field::Material => Self::put_name(out, rec.material),
                Field::Mirrored => self.put_color(out, rec.mirrored, true),
                Field::Unmirrored => {
                    let c = [
                        rec.value[0] - rec.mirrored[0],
                        rec.value[1] - rec.mirrored[1],
                        rec.value[2] - rec.mirrored[2],
                    ];
                    self.put_color(out, c, true)
                }
                Field::MirroredLen => self.put_reals(out, &[rec.mirrored_len]),
                Field::UnmirroredLen => self.put_reals(out, &[rec.unmirrored_len]),
                Field::Tilde => out.extend_from_slice(b"~\t"),
            }
        }
    }

    /// Append one whole record: `depth` TABs (trace-mode indentation; written
    /// in every format, as rtrace does), the fields, and `\n` for ASCII output.
    /// Writes nothing when `fields` is empty (rtrace prints no record then).
    pub fn write_record(&self, out: &mut Vec<u8>, fields: &[Field], rec: &RayRecord, depth: usize) {
        if fields.is_empty() {
            return;
        }
        out.extend(std::iter::repeat_n(b'\t', depth));
        self.write_fields(out, fields, rec);
        if self.format == Format::Ascii {
            out.push(b'\n');
        }
    }
}

// ---------------------------------------------------------------------------
// Header

pub use crate::header::{format_line, now_secs, quote_word, DateTime};

/// The command line as Radiance's `printargs` writes it (see [`crate::header::command_line`]).
pub fn command_line_text(argv: &[String]) -> String {
    crate::header::command_line(argv)
}

/// Everything in rtrace's information header (`rtmain.c`, rtrace.md §6).
#[derive(Clone, Debug, PartialEq)]
pub struct RtraceHeader {
    /// Header lines of the octree (or scene) without the `#?RADIANCE` line
    /// and without `FORMAT=` lines, each without its newline.
    pub octree_lines: Vec<String>,
    /// `argv` up to (not including) the octree, argv\[0] first.
    pub command_line: Vec<String>,
    /// `SOFTWARE=` value, e.g. `RADIANCE 6.0a`.
    pub software: String,
    /// Seconds since the epoch for `CAPDATE=` (local) and `GMT=` (UTC).
    pub time: i64,
    /// `NCOMP=` value; the line is written only when > 0.
    pub ncomp: usize,
    /// `PRIMARIES=` values, written only when `Some` (XYZ or custom primaries).
    pub primaries: Option<[f64; 8]>,
    /// Output format (for `BigEndian=0` and `FORMAT=`).
    pub format: Format,
    /// XYZ colour output (the `c` format is then `32-bit_rle_xyze`).
    pub xyz: bool,
}

impl RtraceHeader {
    /// The header text including its terminating blank line. `start` is the
    /// output offset where the header begins when writing to a seekable file
    /// (for `FORMAT=` padding), `None` on a pipe.
    pub fn text(&self, start: Option<u64>) -> String {
        let mut s = String::from("#?RADIANCE\n");
        for l in &self.octree_lines {
            s.push_str(l);
            s.push('\n');
        }
        s.push_str(&command_line_text(&self.command_line));
        s.push('\n');
        s.push_str(&format!("SOFTWARE= {}\n", self.software));
        let gmt = crate::header::gmt_time(self.time).map(|d| d.radiance_text()).unwrap_or_default();
        let local = crate::header::local_time(self.time).map(|d| d.radiance_text()).unwrap_or_else(|| gmt.clone());
        s.push_str(&format!("CAPDATE= {local}\n"));
        s.push_str(&format!("GMT= {gmt}\n"));
        if self.ncomp > 0 {
            s.push_str(&format!("NCOMP={}\n", self.ncomp));
        }
        if let Some(p) = self.primaries {
            s.push_str(&format!(
                "PRIMARIES= {:.4} {:.4} {:.4} {:.4} {:.4} {:.4} {:.4} {:.4}\n",
                p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7]
            ));
        }
        if matches!(self.format, Format::Float | Format::Double) {
            s.push_str(&format!("BigEndian={}\n", if cfg!(target_endian = "big") { 1 } else { 0 }));
        }
        let pos = start.map(|p| p + s.len() as u64);
        s.push_str(&format_line(self.format.name(self.xyz), pos));
        s.push('\n');
        s
    }

    /// Write the header to `w` (see [`RtraceHeader::text`]).
    pub fn write<W: Write>(&self, w: &mut W, start: Option<u64>) -> io::Result<()> {
        w.write_all(self.text(start).as_bytes())
    }
}

/// rtrace's resolution line when both `-x` and `-y` are positive:
/// `-Y %8d +X %8d\n`.
pub fn resolution_line(xres: i64, yres: i64) -> String {
    format!("-Y {yres:8} +X {xres:8}\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn e_format() {
        assert_eq!(c_e(1.09375), "1.093750e+00");
        assert_eq!(c_e(0.0), "0.000000e+00");
        assert_eq!(c_e(-0.0), "-0.000000e+00");
        assert_eq!(c_e(1e10), "1.000000e+10");
        assert_eq!(c_e(1.5e-300), "1.500000e-300");
        assert_eq!(c_e(123456789.0), "1.234568e+08");
        assert_eq!(c_e(f64::INFINITY), "inf");
    }

    #[test]
    fn float_words() {
        for s in ["1", "-1", "+.5", "5.", "1.e5", "1e-5", "1E+05", ".5e3"] {
            assert!(is_float_exact(s), "{s}");
        }
        for s in ["", ".", "e5", "1e", "inf", "nan", "0x10", "1e 5", "-", "1.5x"] {
            assert!(!is_float_exact(s), "{s}");
        }
        assert_eq!(parse_c_float("5."), 5.0);
        assert_eq!(parse_c_float("1.e2"), 100.0);
        assert_eq!(parse_c_float("+.5"), 0.5);
        assert!(is_int_word("12") && is_int_word("-3") && !is_int_word("1.5") && !is_int_word("x"));
        assert!(is_float_word("2 ") && !is_float_word("2x"));
        assert_eq!(atoi("42abc"), 42);
        assert_eq!(atof("2.5xyz"), 2.5);
    }

    #[test]
    fn frexp_works() {
        assert_eq!(frexp(1.0), (0.5, 1));
        assert_eq!(frexp(0.75), (0.75, 0));
        assert_eq!(frexp(8.0), (0.5, 4));
        let (m, e) = frexp(1e-310);
        assert!((0.5..1.0).contains(&m));
        assert!(((m * 2f64.powi(e + 100)) / (1e-310 * 2f64.powi(100)) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn rgbe() {
        assert_eq!(rgbe_encode([1.0, 1.0, 1.0]), [128, 128, 128, 129]);
        assert_eq!(rgbe_encode([0.0, 0.0, 0.0]), [0, 0, 0, 0]);
        assert_eq!(rgbe_encode([1.0, 0.5, -1.0]), [128, 64, 0, 129]);
    }
}
