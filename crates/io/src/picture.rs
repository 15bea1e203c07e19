//! Radiance pictures (`color.c`, `resolu.c`): RGBE/XYZE pixels (`setcolr`,
//! `colr_color`), the new-style run-length scanline encoding of `fwritecolrs`
//! (byte-identical), scanline reading of flat, new RLE and old RLE data
//! (`freadcolrs`), resolution strings in all eight orientations, a streaming
//! [`PictureWriter`] and readers for whole or partial (recoverable) pictures.
//!
//! Writing a picture like rpict:
//! ```
//! use candela_io::header::{HeaderBuilder, FMT_RGBE, STD_PRIMARIES};
//! use candela_io::picture::{PictureWriter, read_picture};
//! let mut hb = HeaderBuilder::new(None);
//! hb.line("rpict -x 2 -y 1").software("candela").primaries(&STD_PRIMARIES).format(FMT_RGBE);
//! let mut out = Vec::new();
//! let mut w = PictureWriter::new(&mut out, &hb.finish(), 2, 1).unwrap();
//! w.write_scanline(&[[1.0, 0.5, 0.25], [0.0, 0.0, 0.0]]).unwrap();
//! w.finish().unwrap();
//! let p = read_picture(&mut &out[..]).unwrap();
//! assert_eq!((p.width, p.height), (2, 1));
//! assert_eq!(p.rgb()[0], [1.0 + 1.0 / 256.0, 0.5 + 1.0 / 256.0, 0.25 + 1.0 / 256.0]);
//! ```

use crate::header::{read_header, Header};
use std::io::{BufRead, Read, Write};

/// One encoded pixel: mantissas (r, g, b) and shared exponent (+128).
pub type Colr = [u8; 4];

/// Minimum and maximum scanline lengths that are run-length encoded.
pub const MINELEN: usize = 17;
/// See [`MINELEN`].
pub const MAXELEN: usize = 0x7fff;
const MINRUN: usize = 4;

/// `frexp`: `x = m·2^e` with 0.5 <= |m| < 1, for finite non-zero `x`.
pub fn frexp(x: f64) -> (f64, i32) {
    if x == 0.0 || !x.is_finite() {
        return (x, 0);
    }
    let bits = x.to_bits();
    let exp = ((bits >> 52) & 0x7ff) as i32;
    if exp == 0 {
        // subnormal: scale up first
        let (m, e) = frexp(x * f64::powi(2.0, 54));
        return (m, e - 54);
    }
    let e = exp - 1022;
    let m = f64::from_bits((bits & !(0x7ffu64 << 52)) | (1022u64 << 52));
    (m, e)
}

/// Radiance's `setcolr`: encode a colour. `m = max(r,g,b)`; `m <= 1e-32`
/// gives (0,0,0,0); else each mantissa is `int(c·frexp(m).0·256/m)` (0 for
/// c <= 0) and the exponent byte `e+128`. Pass `f32` values widened to `f64`
/// to match Radiance, whose colours are floats. Values at or above 2^127
/// (and infinities) saturate to the largest code; NaN counts as 0.
pub fn setcolr(r: f64, g: f64, b: f64) -> Colr {
    let fix = |c: f64| if c.is_nan() { 0.0 } else { c };
    let (r, g, b) = (fix(r), fix(g), fix(b));
    let mut d = if r > g { r } else { g };
    if b > d {
        d = b;
    }
    if d <= 1e-32 {
        return [0, 0, 0, 0];
    }
    let (m, e) = frexp(d);
    if !d.is_finite() || e + 128 > 255 {
        let sat = |c: f64| if c >= d { 255u8 } else if c > 0.0 && c.is_finite() { (c / f64::powi(2.0, 127) * 256.0).min(255.0) as u8 } else { 0 };
        return [sat(r), sat(g), sat(b), 255];
    }
    let s = m * 256.0 / d;
    let q = |c: f64| if c > 0.0 { ((c * s) as i64).clamp(0, 255) as u8 } else { 0 };
    [q(r), q(g), q(b), (e + 128) as u8]
}

/// Encode an `f32` colour exactly as Radiance does.
pub fn colr_from_rgb(c: [f32; 3]) -> Colr {
    setcolr(c[0] as f64, c[1] as f64, c[2] as f64)
}

/// Radiance's `colr_color`: decode to `(m + 0.5)·2^(E−136)` per channel
/// (all 0 when E = 0), in `f32` as Radiance computes it.
pub fn colr_color(c: Colr) -> [f32; 3] {
    if c[3] == 0 {
        return [0.0; 3];
    }
    let f = f64::powi(2.0, c[3] as i32 - 136) as f32;
    [(c[0] as f32 + 0.5) * f, (c[1] as f32 + 0.5) * f, (c[2] as f32 + 0.5) * f]
}

/// Append one scanline encoded exactly as Radiance's `fwritecolrs`: flat
/// 4 bytes a pixel unless 17 <= len <= 32767, else `2 2 hi lo` and each
/// component as runs (`128+n, v`, n <= 127, n >= 4 or a short run of 2-3
/// starting a literal stretch) and literals (`n, v1..vn`, n <= 128).
pub fn encode_scanline(scan: &[Colr], out: &mut Vec<u8>) {
    let len = scan.len();
    if !(MINELEN..=MAXELEN).contains(&len) {
        for c in scan {
            out.extend_from_slice(c);
        }
        return;
    }
    out.extend_from_slice(&[2, 2, (len >> 8) as u8, (len & 0xff) as u8]);
    #[allow(clippy::needless_range_loop)]
    for i in 0..4 {
        let mut j = 0usize;
        let mut cnt = 1usize;
        while j < len {
            // find next run
            let mut beg = j;
            while beg < len {
                cnt = 1;
                while cnt < 127 && beg + cnt < len && scan[beg + cnt][i] == scan[beg][i] {
                    cnt += 1;
                }
                if cnt >= MINRUN {
                    break;
                }
                beg += cnt;
            }
            if beg - j > 1 && beg - j < MINRUN {
                let mut c2 = j + 1;
                loop {
                    let same = scan[c2][i] == scan[j][i];
                    c2 += 1;
                    if !same {
                        break;
                    }
                    if c2 == beg {
                        // short run
                        out.push((128 + beg - j) as u8);
                        out.push(scan[j][i]);
                        j = beg;
                        break;
                    }
                }
            }
            while j < beg {
                let n = (beg - j).min(128);
                out.push(n as u8);
                for k in 0..n {
                    out.push(scan[j + k][i]);
                }
                j += n;
            }
            if cnt >= MINRUN {
                out.push((128 + cnt) as u8);
                out.push(scan[beg][i]);
            } else {
                cnt = 0;
            }
            j += cnt;
        }
    }
}

fn get_byte<R: Read + ?Sized>(r: &mut R) -> Result<u8, String> {
    let mut b = [0u8; 1];
    loop {
        match r.read(&mut b) {
            Ok(0) => return Err("unexpected end of picture data".into()),
            Ok(_) => return Ok(b[0]),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(format!("read error: {e}")),
        }
    }
}

/// Read one scanline of `scan.len()` pixels as Radiance's `freadcolrs`:
/// new-style RLE (`2 2 hi lo` with matching length), else old-style data
/// (flat pixels, with `1 1 1 n` repeating the previous pixel n << shift
/// times). Errors on EOF, length mismatch or overrun; never panics.
pub fn read_scanline<R: Read + ?Sized>(r: &mut R, scan: &mut [Colr]) -> Result<(), String> {
    let len = scan.len();
    if len == 0 {
        return Ok(());
    }
    let mut first = [0u8; 4];
    for b in first.iter_mut() {
        *b = get_byte(r)?;
    }
    if first[0] != 2 || first[1] != 2 || first[2] & 0x80 != 0 {
        scan[0] = first;
        return read_old_scanline(r, scan, 1);
    }
    if ((first[2] as usize) << 8 | first[3] as usize) != len {
        return Err("scanline length mismatch".into());
    }
    for i in 0..4 {
        let mut j = 0usize;
        while j < len {
            let code = get_byte(r)? as usize;
            if code > 128 {
                let n = code & 127;
                let val = get_byte(r)?;
                if j + n > len {
                    return Err("scanline overrun".into());
                }
                for p in &mut scan[j..j + n] {
                    p[i] = val;
                }
                j += n;
            } else {
                if j + code > len {
                    return Err("scanline overrun".into());
                }
                for k in 0..code {
                    scan[j + k][i] = get_byte(r)?;
                }
                j += code;
            }
        }
    }
    Ok(())
}

fn read_old_scanline<R: Read + ?Sized>(r: &mut R, scan: &mut [Colr], start: usize) -> Result<(), String> {
    let len = scan.len();
    let mut pos = start;
    let mut rshift = 0u32;
    while pos < len {
        let mut c = [0u8; 4];
        for b in c.iter_mut() {
            *b = get_byte(r)?;
        }
        if c[0] == 1 && c[1] == 1 && c[2] == 1 {
            if pos == 0 {
                return Err("bad old-style run at scanline start".into());
            }
            let count = if rshift >= 32 { usize::MAX } else { ((c[3] as u64) << rshift).min(usize::MAX as u64) as usize };
            let prev = scan[pos - 1];
            let n = count.min(len - pos);
            for p in &mut scan[pos..pos + n] {
                *p = prev;
            }
            pos += n;
            rshift += 8;
        } else {
            scan[pos] = c;
            pos += 1;
            rshift = 0;
        }
    }
    Ok(())
}

/// Picture orientation and size, as in a resolution string.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Resolution {
    /// Bit flags: [`Resolution::XDECR`], [`Resolution::YDECR`], [`Resolution::YMAJOR`].
    pub rt: u8,
    /// Size along the image x axis (image width).
    pub xr: usize,
    /// Size along the image y axis (image height).
    pub yr: usize,
}

impl Resolution {
    /// x decreases along a scanline or scanline sequence.
    pub const XDECR: u8 = 1;
    /// y decreases.
    pub const YDECR: u8 = 2;
    /// Scanlines run along x (y is the major axis).
    pub const YMAJOR: u8 = 4;
    /// Radiance's standard `-Y N +X M` orientation.
    pub const STANDARD: u8 = 6;

    /// Standard orientation, `width`×`height`.
    pub fn standard(width: usize, height: usize) -> Self {
        Resolution { rt: Self::STANDARD, xr: width, yr: height }
    }
    /// Pixels per scanline.
    pub fn scanlen(&self) -> usize {
        if self.rt & Self::YMAJOR != 0 { self.xr } else { self.yr }
    }
    /// Number of scanlines.
    pub fn numscans(&self) -> usize {
        if self.rt & Self::YMAJOR != 0 { self.yr } else { self.xr }
    }
    /// The resolution line (`resolu2str`), e.g. `-Y       48 +X       64\n`.
    pub fn to_line(&self) -> String {
        let sx = if self.rt & Self::XDECR != 0 { '-' } else { '+' };
        let sy = if self.rt & Self::YDECR != 0 { '-' } else { '+' };
        if self.rt & Self::YMAJOR != 0 {
            format!("{}Y {:8} {}X {:8}\n", sy, self.yr, sx, self.xr)
        } else {
            format!("{}X {:8} {}Y {:8}\n", sx, self.xr, sy, self.yr)
        }
    }
    /// Parse a resolution line (`str2resolu`): the last `X` and `Y` in the
    /// line decide; each must be preceded by its sign and followed by a
    /// positive integer. `None` if malformed.
    pub fn parse(line: &str) -> Option<Self> {
        let b = line.as_bytes();
        let xi = b.iter().rposition(|&c| c == b'X')?;
        let yi = b.iter().rposition(|&c| c == b'Y')?;
        if xi == 0 || yi == 0 {
            return None;
        }
        let mut rt = 0u8;
        if xi > yi {
            rt |= Self::YMAJOR;
        }
        if b[xi - 1] == b'-' {
            rt |= Self::XDECR;
        }
        if b[yi - 1] == b'-' {
            rt |= Self::YDECR;
        }
        let num = |i: usize| -> Option<usize> {
            let v = c_atoi(&line[i + 1..]);
            if v <= 0 { None } else { Some(v as usize) }
        };
        let xr = num(xi)?;
        let yr = num(yi)?;
        Some(Resolution { rt, xr, yr })
    }
    /// Image position (x from the left, y from the bottom) of pixel `si` of
    /// scanline `sc` in file order (`pix2loc` without the 0.5 offsets).
    pub fn file_to_image(&self, si: usize, sc: usize) -> (usize, usize) {
        let (mut x, mut y) = if self.rt & Self::YMAJOR != 0 { (si, sc) } else { (sc, si) };
        if self.rt & Self::XDECR != 0 {
            x = self.xr - 1 - x;
        }
        if self.rt & Self::YDECR != 0 {
            y = self.yr - 1 - y;
        }
        (x, y)
    }
}

fn c_atoi(s: &str) -> i64 {
    let t = s.trim_start_matches([' ', '\t', '\n', '\r', '\x0b', '\x0c']);
    let b = t.as_bytes();
    let mut i = 0;
    let neg = !b.is_empty() && b[0] == b'-';
    if !b.is_empty() && (b[0] == b'-' || b[0] == b'+') {
        i = 1;
    }
    let mut v: i64 = 0;
    while i < b.len() && b[i].is_ascii_digit() {
        v = v.saturating_mul(10).saturating_add((b[i] - b'0') as i64);
        if v > i32::MAX as i64 {
            return if neg { -1 } else { i32::MAX as i64 };
        }
        i += 1;
    }
    if neg { -v } else { v }
}

/// Streaming picture writer: header and resolution line on creation, then
/// scanlines top to bottom (standard orientation), each written at once so
/// partial files can be recovered.
pub struct PictureWriter<W: Write> {
    w: W,
    width: usize,
    height: usize,
    written: usize,
    buf: Vec<u8>,
    colrs: Vec<Colr>,
}

impl<W: Write> PictureWriter<W> {
    /// Write `header` (complete text from `#?RADIANCE` through the empty
    /// line, e.g. [`crate::header::HeaderBuilder::finish`]) and the standard
    /// resolution line `-Y height +X width`.
    pub fn new(mut w: W, header: &str, width: usize, height: usize) -> Result<Self, String> {
        let res = Resolution::standard(width, height).to_line();
        w.write_all(header.as_bytes()).and_then(|_| w.write_all(res.as_bytes())).map_err(|e| format!("write error: {e}"))?;
        Ok(PictureWriter { w, width, height, written: 0, buf: Vec::new(), colrs: Vec::new() })
    }
    /// Continue a picture whose header and first `done` scanlines are already
    /// in `w` (recovery).
    pub fn resume(w: W, width: usize, height: usize, done: usize) -> Self {
        PictureWriter { w, width, height, written: done, buf: Vec::new(), colrs: Vec::new() }
    }
    /// Encode and write the next scanline (`width` colours, left to right).
    pub fn write_scanline(&mut self, scan: &[[f32; 3]]) -> Result<(), String> {
        let mut colrs = std::mem::take(&mut self.colrs);
        colrs.clear();
        colrs.extend(scan.iter().map(|&c| colr_from_rgb(c)));
        let r = self.write_colrs(&colrs);
        self.colrs = colrs;
        r
    }
    /// Write the next scanline of already encoded pixels.
    pub fn write_colrs(&mut self, scan: &[Colr]) -> Result<(), String> {
        if scan.len() != self.width {
            return Err(format!("scanline has {} pixels, picture width is {}", scan.len(), self.width));
        }
        if self.written >= self.height {
            return Err("too many scanlines for picture".into());
        }
        self.buf.clear();
        encode_scanline(scan, &mut self.buf);
        self.w.write_all(&self.buf).map_err(|e| format!("write error: {e}"))?;
        self.written += 1;
        Ok(())
    }
    /// Scanlines written so far.
    pub fn scanlines_written(&self) -> usize {
        self.written
    }
    /// Flush the output.
    pub fn flush(&mut self) -> Result<(), String> {
        self.w.flush().map_err(|e| format!("write error: {e}"))
    }
    /// Flush and return the writer; an error if scanlines are missing.
    pub fn finish(mut self) -> Result<W, String> {
        self.flush()?;
        if self.written != self.height {
            return Err(format!("picture incomplete: {} of {} scanlines", self.written, self.height));
        }
        Ok(self.w)
    }
}

/// Write a whole picture: `#?RADIANCE`, `header_lines` (one per entry, no
/// newlines), `FORMAT=32-bit_rle_rgbe` (`xyze` if `xyz`), the empty line,
/// `-Y height +X width` and the pixels (`width·height`, top row first).
pub fn write_picture<W: Write>(w: W, header_lines: &[String], width: usize, height: usize, pixels: &[[f32; 3]], xyz: bool) -> Result<(), String> {
    if pixels.len() != width * height {
        return Err(format!("{} pixels for a {}x{} picture", pixels.len(), width, height));
    }
    let mut hb = crate::header::HeaderBuilder::new(None);
    for l in header_lines {
        hb.line(l);
    }
    hb.format(if xyz { crate::header::FMT_XYZE } else { crate::header::FMT_RGBE });
    let mut pw = PictureWriter::new(std::io::BufWriter::new(w), &hb.finish(), width, height)?;
    for row in pixels.chunks(width.max(1)).take(height) {
        pw.write_scanline(row)?;
    }
    pw.finish()?;
    Ok(())
}

/// A picture as read.
#[derive(Clone, Debug, PartialEq)]
pub struct Picture {
    /// Its header.
    pub header: Header,
    /// Orientation and size from the resolution line.
    pub res: Resolution,
    /// Image width and height (standard orientation).
    pub width: usize,
    /// See `width`.
    pub height: usize,
    /// Encoded pixels, standard order: top row first, left to right.
    pub colrs: Vec<Colr>,
}

impl Picture {
    /// Decoded colours (as stored: no `EXPOSURE=` correction), standard order.
    pub fn rgb(&self) -> Vec<[f32; 3]> {
        self.colrs.iter().map(|&c| colr_color(c)).collect()
    }
    /// Whether the header says XYZE.
    pub fn is_xyz(&self) -> bool {
        self.header.format().as_deref() == Some(crate::header::FMT_XYZE)
    }
}

/// Reads a picture scanline by scanline (file order).
pub struct PictureReader<R: BufRead> {
    r: R,
    /// The header.
    pub header: Header,
    /// The resolution line.
    pub res: Resolution,
    scans_read: usize,
}

impl<R: BufRead> PictureReader<R> {
    /// Read header and resolution line. The format must be absent or
    /// `32-bit_rle_rgbe`/`32-bit_rle_xyze`.
    pub fn new(mut r: R) -> Result<Self, String> {
        let header = read_header(&mut r)?;
        if let Some(f) = header.format() {
            if !crate::header::globmatch("32-bit_rle_???e", &f) {
                return Err(format!("not a Radiance picture (FORMAT={f})"));
            }
        }
        let mut line = Vec::new();
        crate::header::read_line_bytes(&mut r, &mut line, 256)?;
        let text = String::from_utf8_lossy(&line);
        let res = Resolution::parse(&text).ok_or_else(|| "bad picture resolution string".to_string())?;
        if res.xr.checked_mul(res.yr).is_none_or(|n| n > (1 << 31)) {
            return Err("picture too large".into());
        }
        Ok(PictureReader { r, header, res, scans_read: 0 })
    }
    /// Read the next scanline (`res.scanlen()` pixels) in file order.
    pub fn read_scanline(&mut self, scan: &mut [Colr]) -> Result<(), String> {
        if self.scans_read >= self.res.numscans() {
            return Err("no more scanlines".into());
        }
        if scan.len() != self.res.scanlen() {
            return Err("scanline buffer size mismatch".into());
        }
        read_scanline(&mut self.r, scan)?;
        self.scans_read += 1;
        Ok(())
    }
    /// Scanlines read so far.
    pub fn scanlines_read(&self) -> usize {
        self.scans_read
    }
    /// Read all remaining scanlines (or, with `partial`, as many complete ones
    /// as there are) into a [`Picture`] in standard order; pixels never read
    /// are zero. Returns the picture and the number of complete scanlines.
    pub fn read_rest(mut self, partial: bool) -> Result<(Picture, usize), String> {
        let res = self.res;
        let (w, h) = (res.xr, res.yr);
        let mut colrs = vec![[0u8; 4]; w * h];
        let mut scan = vec![[0u8; 4]; res.scanlen()];
        let mut done = self.scans_read;
        while done < res.numscans() {
            match self.read_scanline(&mut scan) {
                Ok(()) => {}
                Err(e) => {
                    if partial {
                        break;
                    }
                    return Err(e);
                }
            }
            let sc = done;
            for (si, c) in scan.iter().enumerate() {
                let (x, y) = res.file_to_image(si, sc);
                colrs[(h - 1 - y) * w + x] = *c;
            }
            done += 1;
        }
        Ok((Picture { header: self.header, res, width: w, height: h, colrs }, done))
    }
}

/// Read a complete picture from `r`.
pub fn read_picture<R: BufRead>(r: R) -> Result<Picture, String> {
    Ok(PictureReader::new(r)?.read_rest(false)?.0)
}

/// Read a picture file.
pub fn read_picture_file(path: &str) -> Result<Picture, String> {
    let f = std::fs::File::open(path).map_err(|e| format!("cannot open picture \"{path}\": {e}"))?;
    read_picture(std::io::BufReader::new(f))
}

/// Read a possibly truncated picture (rpict `-r`): returns the picture
/// (missing pixels zero) and how many complete scanlines, in file order,
/// it holds. Header or resolution errors are still errors.
pub fn read_partial_picture<R: BufRead>(r: R) -> Result<(Picture, usize), String> {
    PictureReader::new(r)?.read_rest(true)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colr_basics() {
        assert_eq!(setcolr(0.0, 0.0, 0.0), [0, 0, 0, 0]);
        assert_eq!(setcolr(1.0, 0.5, 0.25), [128, 64, 32, 129]);
        assert_eq!(setcolr(-1.0, 0.5, 0.0), [0, 128, 0, 128]);
        assert_eq!(colr_color([128, 64, 32, 129]), [1.003_906_3, 0.50390625, 0.25390625]);
        assert_eq!(colr_color([5, 5, 5, 0]), [0.0; 3]);
        assert_eq!(frexp(1.0), (0.5, 1));
        assert_eq!(frexp(0.75), (0.75, 0));
        assert_eq!(frexp(f64::MIN_POSITIVE / 4.0), (0.5, -1023));
        let big = setcolr(f64::INFINITY, 1.0, f64::NAN);
        assert_eq!(big[3], 255);
        assert_eq!(setcolr(1e300, 0.0, 0.0)[3], 255);
    }

    #[test]
    fn rle_roundtrip() {
        let mut scan: Vec<Colr> = Vec::new();
        for i in 0..300u32 {
            let v = if i % 50 < 20 { 7 } else { (i * 37 % 251) as u8 };
            scan.push([v, (i / 3) as u8, if i % 2 == 0 { 1 } else { 2 }, 130]);
        }
        for len in [1usize, 16, 17, 18, 100, 300] {
            let mut out = Vec::new();
            encode_scanline(&scan[..len], &mut out);
            let mut back = vec![[0u8; 4]; len];
            read_scanline(&mut &out[..], &mut back).unwrap();
            assert_eq!(&back[..], &scan[..len]);
            // truncated data must fail cleanly
            for cut in 0..out.len() {
                let mut b2 = vec![[0u8; 4]; len];
                assert!(read_scanline(&mut &out[..cut], &mut b2).is_err());
            }
        }
    }

    #[test]
    fn old_rle() {
        // pixel, then repeat 3 times, then run of 1<<8 capped at len
        let data = [10u8, 20, 30, 130, 1, 1, 1, 3, 5, 5, 5, 129];
        let mut s = vec![[0u8; 4]; 5];
        read_scanline(&mut &data[..], &mut s).unwrap();
        assert_eq!(s, vec![[10, 20, 30, 130]; 4].into_iter().chain([[5, 5, 5, 129]]).collect::<Vec<_>>());
    }

    #[test]
    fn resolution_lines() {
        let r = Resolution::standard(64, 48);
        assert_eq!(r.to_line(), "-Y       48 +X       64\n");
        assert_eq!(Resolution::parse(&r.to_line()), Some(r));
        let r2 = Resolution::parse("+X 10 -Y 5\n").unwrap();
        assert_eq!((r2.rt, r2.xr, r2.yr, r2.scanlen(), r2.numscans()), (Resolution::YDECR, 10, 5, 5, 10));
        assert!(Resolution::parse("-Y 0 +X 5").is_none());
        assert!(Resolution::parse("garbage").is_none());
        assert!(Resolution::parse("X").is_none());
    }
}
