//! Radiance information headers (`src/common/header.c`, `fixargv0.c`,
//! `fputword.c`): writing (`#?RADIANCE`, command line, `SOFTWARE=`, `VIEW=`,
//! `PIXASPECT=`, `CAPDATE=`/`GMT=`, `PRIMARIES=`, `FORMAT=` with Radiance's
//! alignment padding) and reading (lines up to the empty line, with lookups of
//! `FORMAT=`, `VIEW=`, `EXPOSURE=`, `PIXASPECT=`, `PRIMARIES=`).
//!
//! Also holds [`fmt_g`], a C `printf("%.Ng")` formatter used for all the
//! Radiance-compatible number text in this crate.

use std::io::{BufRead, Write};

/// The header magic line written first (`#?RADIANCE`).
pub const MAGIC: &str = "#?RADIANCE";
/// Picture format of RGBE pictures.
pub const FMT_RGBE: &str = "32-bit_rle_rgbe";
/// Picture format of XYZE pictures.
pub const FMT_XYZE: &str = "32-bit_rle_xyze";
/// Radiance's standard RGB primaries and white point (`STDPRIMS`):
/// red x,y, green x,y, blue x,y, white x,y.
pub const STD_PRIMARIES: [f64; 8] = [0.640, 0.330, 0.290, 0.600, 0.150, 0.060, 1.0 / 3.0, 1.0 / 3.0];
/// Upper bound on the bytes of a header we are willing to read (garbage guard).
const MAX_HEADER_BYTES: usize = 64 << 20;

// ---------------------------------------------------------------------------
// Number formatting

/// Format `x` as C's `printf("%.{prec}g", x)` does (glibc): `prec` significant
/// digits (0 counts as 1), `%e` style when the exponent is < -4 or >= prec,
/// trailing zeros and a trailing decimal point removed; `inf`, `-inf`, `nan`.
pub fn fmt_g(x: f64, prec: usize) -> String {
    if x.is_nan() {
        return if x.is_sign_negative() { "-nan".into() } else { "nan".into() };
    }
    if x.is_infinite() {
        return if x < 0.0 { "-inf".into() } else { "inf".into() };
    }
    let p = prec.max(1);
    // Exponent after rounding to p significant digits.
    let e_str = format!("{:.*e}", p - 1, x);
    let epos = match e_str.find('e') {
        Some(i) => i,
        None => return e_str,
    };
    let exp: i32 = e_str[epos + 1..].parse().unwrap_or(0);
    if exp < -4 || exp >= p as i32 {
        let mant = strip_zeros(&e_str[..epos]);
        let sign = if exp < 0 { '-' } else { '+' };
        format!("{}e{}{:02}", mant, sign, exp.abs())
    } else {
        let decimals = (p as i32 - 1 - exp).max(0) as usize;
        strip_zeros(&format!("{:.*}", decimals, x)).to_string()
    }
}

fn strip_zeros(s: &str) -> &str {
    if s.contains('.') {
        let t = s.trim_end_matches('0');
        t.strip_suffix('.').unwrap_or(t)
    } else {
        s
    }
}

/// Format `x` as C's `printf("%f")` (6 decimals).
pub fn fmt_f(x: f64) -> String {
    if x.is_nan() {
        return "nan".into();
    }
    if x.is_infinite() {
        return if x < 0.0 { "-inf".into() } else { "inf".into() };
    }
    format!("{:.6}", x)
}

// ---------------------------------------------------------------------------
// Command-line text (printargs / fputword)

fn c_isspace(c: char) -> bool {
    matches!(c, ' ' | '\t' | '\n' | '\x0b' | '\x0c' | '\r')
}

/// Quote one word as Radiance's `fputword` does: words that are empty or hold
/// white space are put in double quotes; a word holding an inner `"` (not first
/// nor last) is put in single quotes, one holding an inner `'` in double quotes
/// (the last such character decides).
pub fn quote_word(s: &str) -> String {
    let chars: Vec<char> = s.chars().collect();
    let mut hasspace = false;
    let mut quote: Option<char> = None;
    for (i, &c) in chars.iter().enumerate() {
        let has_next = i + 1 < chars.len();
        if c_isspace(c) {
            hasspace = true;
        } else if i > 0 && c == '"' && has_next {
            quote = Some('\'');
        } else if i > 0 && c == '\'' && has_next {
            quote = Some('"');
        }
    }
    if s.is_empty() || hasspace || quote.is_some() {
        let q = quote.unwrap_or('"');
        format!("{q}{s}{q}")
    } else {
        s.to_string()
    }
}

/// The command line as Radiance's `printargs` writes it (no newline): the
/// program name (`args[0]` without its directory), then each further word
/// quoted by [`quote_word`], separated by single spaces.
pub fn command_line(args: &[String]) -> String {
    let mut out = String::new();
    for (i, a) in args.iter().enumerate() {
        if i == 0 {
            let base = a.rsplit('/').next().unwrap_or(a);
            out.push_str(&quote_word(base));
        } else {
            out.push(' ');
            out.push_str(&quote_word(a));
        }
    }
    out
}

// ---------------------------------------------------------------------------
// Dates

/// Broken-down calendar time (year, month 1-12, day, hour, minute, second).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DateTime {
    pub year: i32,
    pub month: u32,
    pub day: u32,
    pub hour: u32,
    pub min: u32,
    pub sec: u32,
}

impl DateTime {
    /// `YYYY:MM:DD HH:MM:SS` as in `CAPDATE=` and `GMT=` lines.
    pub fn radiance_text(&self) -> String {
        format!("{:04}:{:02}:{:02} {:02}:{:02}:{:02}", self.year, self.month, self.day, self.hour, self.min, self.sec)
    }
}

fn broken_down(t: i64, local: bool) -> Option<DateTime> {
    let tt = t as libc::time_t;
    // SAFETY: tm is plain old data; localtime_r/gmtime_r write into it and are thread-safe.
    let mut tm: libc::tm = unsafe { std::mem::zeroed() };
    let r = unsafe {
        if local {
            libc::localtime_r(&tt, &mut tm)
        } else {
            libc::gmtime_r(&tt, &mut tm)
        }
    };
    if r.is_null() {
        return None;
    }
    Some(DateTime {
        year: tm.tm_year + 1900,
        month: (tm.tm_mon + 1) as u32,
        day: tm.tm_mday as u32,
        hour: tm.tm_hour as u32,
        min: tm.tm_min as u32,
        sec: tm.tm_sec as u32,
    })
}

/// Local time of the Unix time `t` (seconds), via `localtime_r`.
pub fn local_time(t: i64) -> Option<DateTime> {
    broken_down(t, true)
}

/// UTC of the Unix time `t` (seconds), via `gmtime_r`.
pub fn gmt_time(t: i64) -> Option<DateTime> {
    broken_down(t, false)
}

/// Current Unix time in seconds.
pub fn now_secs() -> i64 {
    match std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH) {
        Ok(d) => d.as_secs() as i64,
        Err(_) => 0,
    }
}

/// The two lines Radiance's `fputdate` writes for time `t`:
/// `CAPDATE= YYYY:MM:DD HH:MM:SS\n` (local) and `GMT= ...\n` (UTC).
pub fn date_lines(t: i64) -> String {
    let mut s = String::new();
    if let Some(d) = local_time(t) {
        s.push_str(&format!("CAPDATE= {}\n", d.radiance_text()));
    }
    if let Some(d) = gmt_time(t) {
        s.push_str(&format!("GMT= {}\n", d.radiance_text()));
    }
    s
}

// ---------------------------------------------------------------------------
// FORMAT line

/// Radiance's `globmatch` (`?`, `*`, `[set]`, `\` escapes).
pub fn globmatch(p: &str, s: &str) -> bool {
    fn gm(p: &[u8], s: &[u8]) -> bool {
        let (mut pi, mut si) = (0usize, 0usize);
        loop {
            let pc = p.get(pi).copied().unwrap_or(0);
            let sc = s.get(si).copied().unwrap_or(0);
            match pc {
                b'?' => {
                    if sc == 0 {
                        return false;
                    }
                    si += 1;
                }
                b'*' => {
                    while p.get(pi + 1) == Some(&b'*') {
                        pi += 1;
                    }
                    let next = p.get(pi + 1).copied().unwrap_or(0);
                    loop {
                        let c = s.get(si).copied().unwrap_or(0);
                        if (next == b'?' || next == c) && gm(&p[pi + 1..], &s[si..]) {
                            return true;
                        }
                        if c == 0 {
                            return false;
                        }
                        si += 1;
                    }
                }
                b'[' => {
                    pi += 1;
                    let mut setmatch = p.get(pi).copied().unwrap_or(0) == sc;
                    if pi >= p.len() {
                        return false;
                    }
                    loop {
                        pi += 1;
                        let c = match p.get(pi) {
                            None => return false,
                            Some(&c) => c,
                        };
                        if c == b']' {
                            break;
                        }
                        if c == b'-' {
                            let lo = p[pi - 1];
                            let hi = p.get(pi + 1).copied().unwrap_or(0);
                            setmatch |= lo <= sc && sc <= hi;
                            pi += 1;
                            if pi >= p.len() {
                                break;
                            }
                        } else {
                            setmatch |= c == sc;
                        }
                    }
                    if !setmatch {
                        return false;
                    }
                    si += 1;
                }
                b'\\' => {
                    pi += 1;
                    let c = match p.get(pi) {
                        None => return false,
                        Some(&c) => c,
                    };
                    if c != sc {
                        return false;
                    }
                    si += 1;
                }
                _ => {
                    if pc != sc {
                        return false;
                    }
                    if pc == 0 {
                        return true;
                    }
                    si += 1;
                }
            }
            if pc == 0 {
                return true;
            }
            pi += 1;
        }
    }
    gm(p.as_bytes(), s.as_bytes())
}

/// Spaces `fputformat` adds after `FORMAT=fmt` so that binary data begins at
/// a multiple of its element size. `end_pos` is the file position just after
/// `FORMAT=fmt` (before the newline); `None` (a pipe) means no padding.
/// Pictures (`32-bit_rle_???e`) are never padded.
pub fn format_padding(fmt: &str, end_pos: Option<u64>) -> usize {
    let align: u64 = if globmatch("32-bit_rle_???e", fmt) {
        0
    } else if fmt.starts_with("float") {
        4
    } else if fmt.starts_with("double") {
        8
    } else if fmt.starts_with("16-bit") {
        2
    } else if fmt.starts_with("32-bit") {
        4
    } else if fmt.starts_with("64-bit") {
        8
    } else {
        0
    };
    match (align, end_pos) {
        (0, _) | (_, None) => 0,
        (a, Some(pos)) => {
            let r = (pos + 2) % a;
            if r == 0 {
                0
            } else {
                (a - r) as usize
            }
        }
    }
}

/// The `FORMAT=` line (with newline) as `fputformat` writes it when the line
/// starts at file position `line_pos` (`None` for a pipe or other unseekable
/// output: no padding).
pub fn format_line(fmt: &str, line_pos: Option<u64>) -> String {
    let end = line_pos.map(|p| p + 7 + fmt.len() as u64);
    let pad = format_padding(fmt, end);
    format!("FORMAT={}{}\n", fmt, " ".repeat(pad))
}

/// Current file offset of file descriptor `fd` (`lseek(fd, 0, SEEK_CUR)`),
/// `None` when it is not seekable (pipe, terminal). Use it to decide on the
/// `FORMAT=` padding for standard output (fd 1).
pub fn fd_offset(fd: i32) -> Option<u64> {
    // SAFETY: lseek with SEEK_CUR does not change the file position.
    let r = unsafe { libc::lseek(fd, 0, libc::SEEK_CUR) };
    if r < 0 {
        None
    } else {
        Some(r as u64)
    }
}

// ---------------------------------------------------------------------------
// Header builder

/// Builds header text in Radiance's conventions. Start with [`HeaderBuilder::new`]
/// (which writes `#?RADIANCE`), add lines in the order the tool prints them,
/// then [`HeaderBuilder::format`] and [`HeaderBuilder::finish`] (empty line).
///
/// rpict order: octree header lines, command line, `SOFTWARE=`, (`FRAME=`),
/// `VIEW=`, (`PIXASPECT=`), `CAPDATE=`, `GMT=`, (`PRIMARIES=`), `FORMAT=`.
#[derive(Clone, Debug, Default)]
pub struct HeaderBuilder {
    text: String,
    /// File offset where this header begins, `None` when not seekable.
    start: Option<u64>,
}

impl HeaderBuilder {
    /// New header beginning with `#?RADIANCE`, to be written at file offset
    /// `start` (`Some(0)` for a fresh file; `None` for a pipe: no `FORMAT=` padding).
    pub fn new(start: Option<u64>) -> Self {
        HeaderBuilder { text: format!("{MAGIC}\n"), start }
    }
    /// Append one line (a newline is added unless `s` ends with one).
    pub fn line(&mut self, s: &str) -> &mut Self {
        self.text.push_str(s);
        if !s.ends_with('\n') {
            self.text.push('\n');
        }
        self
    }
    /// Append lines copied from another header (e.g. an octree's), dropping
    /// its `#?` magic and `FORMAT=` lines as `checkheader` does.
    pub fn copy_lines(&mut self, lines: &[String]) -> &mut Self {
        for l in lines {
            if l.starts_with("#?") || is_format_line(l) {
                continue;
            }
            self.line(l);
        }
        self
    }
    /// Append the command line (see [`command_line`]).
    pub fn command(&mut self, args: &[String]) -> &mut Self {
        let c = command_line(args);
        self.line(&c)
    }
    /// `SOFTWARE= <s>`.
    pub fn software(&mut self, s: &str) -> &mut Self {
        let l = format!("SOFTWARE= {s}");
        self.line(&l)
    }
    /// `VIEW=` followed by [`crate::view::View::format`].
    pub fn view(&mut self, v: &crate::view::View) -> &mut Self {
        let l = format!("VIEW={}", v.format());
        self.line(&l)
    }
    /// `PIXASPECT=%f`.
    pub fn pixaspect(&mut self, pa: f64) -> &mut Self {
        let l = format!("PIXASPECT={}", fmt_f(pa));
        self.line(&l)
    }
    /// `PIXASPECT=` only where `pa` is outside [0.995, 1.005] (rpict's rule).
    pub fn pixaspect_if_needed(&mut self, pa: f64) -> &mut Self {
        if (pa - 1.0).abs() > 0.005 {
            self.pixaspect(pa);
        }
        self
    }
    /// `CAPDATE=` (local) and `GMT=` lines for Unix time `t`.
    pub fn dates(&mut self, t: i64) -> &mut Self {
        self.text.push_str(&date_lines(t));
        self
    }
    /// `CAPDATE=`/`GMT=` for now.
    pub fn dates_now(&mut self) -> &mut Self {
        self.dates(now_secs())
    }
    /// `PRIMARIES= %.4f ×8`.
    pub fn primaries(&mut self, p: &[f64; 8]) -> &mut Self {
        let mut l = String::from("PRIMARIES=");
        for v in p {
            l.push_str(&format!(" {:.4}", v));
        }
        self.line(&l)
    }
    /// `EXPOSURE=%e`.
    pub fn exposure(&mut self, e: f64) -> &mut Self {
        let l = format!("EXPOSURE={}", fmt_e(e, 6));
        self.line(&l)
    }
    /// `FORMAT=fmt` with `fputformat`'s alignment padding for binary formats.
    pub fn format(&mut self, fmt: &str) -> &mut Self {
        let pos = self.start.map(|s| s + self.text.len() as u64);
        let l = format_line(fmt, pos);
        self.text.push_str(&l);
        self
    }
    /// The text so far (no closing empty line).
    pub fn as_str(&self) -> &str {
        &self.text
    }
    /// The header text with its closing empty line.
    pub fn finish(&self) -> String {
        let mut s = self.text.clone();
        s.push('\n');
        s
    }
    /// Write the finished header (with its empty line) to `w`.
    pub fn write_to<W: Write>(&self, w: &mut W) -> std::io::Result<()> {
        w.write_all(self.text.as_bytes())?;
        w.write_all(b"\n")
    }
}

/// C `%.{prec}e` (exponent with at least two digits).
pub fn fmt_e(x: f64, prec: usize) -> String {
    if !x.is_finite() {
        return fmt_g(x, prec);
    }
    let s = format!("{:.*e}", prec, x);
    match s.find('e') {
        Some(i) => {
            let exp: i32 = s[i + 1..].parse().unwrap_or(0);
            format!("{}e{}{:02}", &s[..i], if exp < 0 { '-' } else { '+' }, exp.abs())
        }
        None => s,
    }
}

// ---------------------------------------------------------------------------
// Reading

/// A header as read: every line (without its newline; `#?...` magic included
/// as the first line when present), in order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Header {
    pub lines: Vec<String>,
}

fn is_format_line(l: &str) -> bool {
    l.starts_with("FORMAT=")
}

impl Header {
    /// The magic identifier after `#?` (e.g. `RADIANCE`), if the first line has one.
    pub fn magic(&self) -> Option<&str> {
        let first = self.lines.first()?;
        let rest = first.strip_prefix("#?")?;
        Some(rest.split(|c: char| c_isspace(c)).next().unwrap_or(""))
    }
    /// The value of the last `FORMAT=` line (`formatval`: leading blanks and
    /// trailing white space removed).
    pub fn format(&self) -> Option<String> {
        let mut f = None;
        for l in &self.lines {
            if let Some(v) = l.strip_prefix("FORMAT=") {
                let v = v.trim_matches(|c: char| c_isspace(c));
                if !v.is_empty() {
                    f = Some(v.to_string());
                }
            }
        }
        f
    }
    /// Lines other than the magic and `FORMAT=` lines (what a tool copies
    /// into its own output header).
    pub fn copy_lines(&self) -> Vec<String> {
        self.lines.iter().filter(|l| !l.starts_with("#?") && !is_format_line(l)).cloned().collect()
    }
    /// All lines that Radiance's `isview` would take as views
    /// (see [`crate::view::is_view_line`]).
    pub fn view_lines(&self) -> Vec<&str> {
        self.lines.iter().map(|s| s.as_str()).filter(|l| crate::view::is_view_line(l, &[])).collect()
    }
    /// Product of all `EXPOSURE=` values (1 if none), as `exposval` collects them.
    pub fn exposure(&self) -> f64 {
        self.product_of("EXPOSURE=")
    }
    /// Product of all `PIXASPECT=` values (1 if none).
    pub fn pixaspect(&self) -> f64 {
        self.product_of("PIXASPECT=")
    }
    fn product_of(&self, key: &str) -> f64 {
        let mut p = 1.0;
        for l in &self.lines {
            if let Some(v) = l.strip_prefix(key) {
                if let Some(x) = v.split_whitespace().next().and_then(|w| w.parse::<f64>().ok()) {
                    p *= x;
                }
            }
        }
        p
    }
    /// The last `PRIMARIES=` line's eight values, if any.
    pub fn primaries(&self) -> Option<[f64; 8]> {
        let mut out = None;
        for l in &self.lines {
            if let Some(v) = l.strip_prefix("PRIMARIES=") {
                let vals: Vec<f64> = v.split_whitespace().filter_map(|w| w.parse().ok()).collect();
                if vals.len() >= 8 {
                    let mut p = [0.0; 8];
                    p.copy_from_slice(&vals[..8]);
                    out = Some(p);
                }
            }
        }
        out
    }
    /// The header text as it would be written again (lines + empty line).
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        for l in &self.lines {
            s.push_str(l);
            s.push('\n');
        }
        s.push('\n');
        s
    }
}

fn c_isprint(b: u8) -> bool {
    (0x20..0x7f).contains(&b)
}

/// Read one `\n`-terminated line as raw bytes (newline kept). Returns the
/// number of bytes read (0 at EOF).
pub(crate) fn read_line_bytes<R: BufRead + ?Sized>(r: &mut R, buf: &mut Vec<u8>, limit: usize) -> Result<usize, String> {
    buf.clear();
    loop {
        let avail = match r.fill_buf() {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(format!("read error: {e}")),
        };
        if avail.is_empty() {
            return Ok(buf.len());
        }
        let (take, done) = match avail.iter().position(|&b| b == b'\n') {
            Some(i) => (i + 1, true),
            None => (avail.len(), false),
        };
        if buf.len() + take > limit {
            return Err("header line too long".into());
        }
        buf.extend_from_slice(&avail[..take]);
        r.consume(take);
        if done {
            return Ok(buf.len());
        }
    }
}

/// Read a header like Radiance's `getheader`: the first byte must be
/// printable; lines up to the first empty line (`\n` or `\r\n`), which is
/// consumed. EOF before the empty line is an error ("unexpected end of
/// header"); so is a non-printable first byte ("bad header").
pub fn read_header<R: BufRead + ?Sized>(r: &mut R) -> Result<Header, String> {
    let (h, complete) = read_header_lenient(r)?;
    if !complete {
        return Err("unexpected end of header".into());
    }
    Ok(h)
}

/// As [`read_header`] but a header ending at EOF without its empty line is
/// returned too, with `false` (view files are often such). Radiance's
/// `getheader` also passes those lines to its callback before failing.
pub fn read_header_lenient<R: BufRead + ?Sized>(r: &mut R) -> Result<(Header, bool), String> {
    let first = loop {
        match r.fill_buf() {
            Ok(b) => break b.first().copied(),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(format!("read error: {e}")),
        }
    };
    match first {
        None => return Err("empty file: missing header".into()),
        Some(b) if !c_isprint(b) => return Err("bad header (not a Radiance file?)".into()),
        _ => {}
    }
    let mut h = Header::default();
    let mut buf = Vec::new();
    let mut total = 0usize;
    loop {
        let n = read_line_bytes(r, &mut buf, MAX_HEADER_BYTES)?;
        if n == 0 {
            return Ok((h, false));
        }
        total += n;
        if total > MAX_HEADER_BYTES {
            return Err("header too long".into());
        }
        let idx = usize::from(buf[0] == b'\r');
        if buf.get(idx) == Some(&b'\n') {
            return Ok((h, true));
        }
        let mut line = buf.as_slice();
        if let Some(s) = line.strip_suffix(b"\n") {
            line = s;
        }
        h.lines.push(String::from_utf8_lossy(line).into_owned());
        if buf.last() != Some(&b'\n') {
            return Ok((h, false));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn g_format() {
        assert_eq!(fmt_g(0.0, 5), "0");
        assert_eq!(fmt_g(45.0, 5), "45");
        assert_eq!(fmt_g(0.49, 7), "0.49");
        assert_eq!(fmt_g(-1.0, 7), "-1");
        assert_eq!(fmt_g(69.50643247818803, 5), "69.506");
        assert_eq!(fmt_g(123456789.0, 7), "1.234568e+08");
        assert_eq!(fmt_g(0.0001, 5), "0.0001");
        assert_eq!(fmt_g(0.00001234, 5), "1.234e-05");
        assert_eq!(fmt_g(99999.5, 5), "1e+05");
        assert_eq!(fmt_g(-0.0, 5), "-0");
        assert_eq!(fmt_e(1e-4, 2), "1.00e-04");
    }

    #[test]
    fn quoting() {
        assert_eq!(quote_word("abc"), "abc");
        assert_eq!(quote_word(""), "\"\"");
        assert_eq!(quote_word("a b"), "\"a b\"");
        assert_eq!(quote_word("a\"b"), "'a\"b'");
        assert_eq!(quote_word("a'b"), "\"a'b\"");
        assert_eq!(quote_word("\"ab\""), "\"ab\"");
        let args: Vec<String> = ["/usr/bin/rpict", "-vf", "my view.vf"].iter().map(|s| s.to_string()).collect();
        assert_eq!(command_line(&args), "rpict -vf \"my view.vf\"");
    }

    #[test]
    fn format_pad() {
        assert_eq!(format_line("32-bit_rle_rgbe", Some(3)), "FORMAT=32-bit_rle_rgbe\n");
        assert_eq!(format_line("float", None), "FORMAT=float\n");
        // "FORMAT=float" ends at 12, +2 = 14 -> pad 2 to reach 16
        assert_eq!(format_line("float", Some(0)), "FORMAT=float  \n");
        assert_eq!(format_line("double", Some(1)), "FORMAT=double\n"); // 1+13+2=16
        assert!(globmatch("32-bit_rle_???e", "32-bit_rle_xyze"));
        assert!(!globmatch("32-bit_rle_???e", "32-bit_rle_xyz"));
        assert!(globmatch("a*c", "abbbc"));
        assert!(globmatch("[a-c]x", "bx"));
    }

    #[test]
    fn read_hdr() {
        let data = b"#?RADIANCE\nEXPOSURE=2\nFORMAT=32-bit_rle_rgbe  \nEXPOSURE=1.5\n\n-Y 2 +X 2\n";
        let mut r: &[u8] = data;
        let h = read_header(&mut r).unwrap();
        assert_eq!(h.magic(), Some("RADIANCE"));
        assert_eq!(h.format().as_deref(), Some("32-bit_rle_rgbe"));
        assert_eq!(h.exposure(), 3.0);
        assert_eq!(r, b"-Y 2 +X 2\n");
        let mut bad: &[u8] = b"\x01\x02";
        assert!(read_header(&mut bad).is_err());
        let mut trunc: &[u8] = b"#?RADIANCE\nabc";
        assert!(read_header(&mut trunc).is_err());
    }
}
