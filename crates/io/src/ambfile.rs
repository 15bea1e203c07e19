//! Radiance's ambient file format (`-af`; `ambio.c`, `ambient.c`'s
//! `initambfile`, `portio.c`, `dircode.c`): a Radiance header ending in
//! `FORMAT=Radiance_ambval`, the 2-byte magic number 561, then fixed-size
//! portable records of 64 + NCOMP bytes (67 for RGB):
//!
//! | bytes | field |
//! |---|---|
//! | 1 | level (low byte) |
//! | 5 | weight (portable float) |
//! | 3×5 | position |
//! | 4 | surface normal, 32-bit direction code |
//! | 4 | u direction, 32-bit direction code |
//! | 2×5 | radii (rad[0] <= rad[1]) |
//! | 2×5 | position gradient (u, v) |
//! | 2×5 | direction gradient (u, v) |
//! | 4 | corral (leak direction flags) |
//! | NCOMP+1 | value, common-exponent colour (RGBE for 3 components) |
//!
//! Integers are big-endian. A portable float is a 4-byte signed mantissa
//! (`frexp` fraction × 0x7fffffff, truncated) and a 1-byte signed exponent.
//! This module only encodes and decodes; opening files and feeding the cache
//! is `candela_render::ambstore`.

use crate::picture::{colr_color, frexp, setcolr};

/// The magic number after the header (`AMBMAGIC`).
pub const AMBMAGIC: u16 = 561;
/// The header's `FORMAT=` value (`AMBFMT`).
pub const AMBFMT: &str = "Radiance_ambval";
/// Colour components of the records candela reads and writes.
pub const NCOMP: usize = 3;
/// Bytes in one record with [`NCOMP`] components (`AMBVALSIZ`).
pub const RECORD_SIZE: usize = 64 + NCOMP;
/// Records Radiance buffers before it writes them out (`AMBFLUSH` = BUFSIZ/AMBVALSIZ).
pub const AMBFLUSH: usize = 8192 / RECORD_SIZE;
/// Radiance's default wavelength splits for RGB (`WLPART`), nm.
pub const WLPART: [f64; 4] = [780.0, 588.0, 480.0, 380.0];

const FHUGE: f64 = 1e10;
const FTINY: f64 = 1e-6;

/// One record as Radiance holds it in memory (`AMBVAL`: floats, encoded directions).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AmbVal {
    pub lvl: u8,
    pub weight: f32,
    pub pos: [f32; 3],
    /// Surface normal as a direction code ([`encode_dir`]).
    pub ndir: i32,
    /// u direction as a direction code.
    pub udir: i32,
    pub rad: [f32; 2],
    pub gpos: [f32; 2],
    pub gdir: [f32; 2],
    pub corral: u32,
    pub val: [f32; 3],
}

// ---------------------------------------------------------------------------
// Portable numbers

/// Append a portable float (`putflt`): overflow saturates the mantissa with
/// exponent 127, underflow (exponent < -128) writes zero.
pub fn put_flt(f: f64, out: &mut Vec<u8>) {
    let (fr, e) = frexp(f);
    let mut m = (fr * 2147483647.0) as i64;
    let mut e = e;
    if !f.is_finite() {
        m = if f > 0.0 { 0x7fffffff } else if f < 0.0 { -0x7fffffff } else { 0 };
        e = if f.is_nan() { 0 } else { 127 };
    } else if e > 127 {
        m = if m > 0 { 0x7fffffff } else { -0x7fffffff };
        e = 127;
    } else if e < -128 {
        m = 0;
        e = 0;
    }
    out.extend_from_slice(&(m as i32).to_be_bytes());
    out.push(e as i8 as u8);
}

/// Read a portable float (`getflt`) from 5 bytes.
pub fn get_flt(b: &[u8]) -> f64 {
    let l = i32::from_be_bytes([b[0], b[1], b[2], b[3]]) as f64;
    if l == 0.0 { return 0.0; }
    let d = (l + 0.5 - if l < 0.0 { 1.0 } else { 0.0 }) * (1.0 / 2147483647.0);
    d * 2f64.powi(b[4] as i8 as i32)
}

// ---------------------------------------------------------------------------
// Direction codes (dircode.c): sign bits, which component is largest, and the
// two smaller components in 13 bits each, scaled by (2^13 - 0.5)·√2.

const DCSCALE: f64 = 11584.5;
const FXNEG: i32 = 0o1;
const F1X: i32 = 0o10;
const F2Z: i32 = 0o20;
const F1SFT: i32 = 5;
const F2SFT: i32 = 18;
const FMASK: i32 = 0x1fff;

/// The 32-bit code of a normalised direction (`encodedir`); 0 for a zero vector.
pub fn encode_dir(v: [f64; 3]) -> i32 {
    let mut dc = 0i32;
    let mut cd = [0i32; 3];
    for i in 0..3 {
        if v[i] < 0.0 {
            cd[i] = (v[i] * -DCSCALE + 0.5) as i32;
            dc |= FXNEG << i;
        } else {
            cd[i] = (v[i] * DCSCALE + 0.5) as i32;
        }
    }
    if cd[0] | cd[1] | cd[2] == 0 { return 0; }
    let cm = if cd[0] <= cd[1] {
        dc |= F1X | cd[0] << F1SFT;
        cd[1]
    } else {
        dc |= cd[1] << F1SFT;
        cd[0]
    };
    if cd[2] <= cm { dc |= F2Z | cd[2] << F2SFT; } else { dc |= cm << F2SFT; }
    if dc == 0 { dc = F1X; }
    dc
}

/// The direction of a code (`decodedir`); zero for code 0.
pub fn decode_dir(dc: i32) -> [f64; 3] {
    if dc == 0 { return [0.0; 3]; }
    // which slots get the two stored components and the derived one
    const ITAB: [[usize; 3]; 4] = [[1, 0, 2], [0, 1, 2], [1, 2, 0], [0, 2, 1]];
    let ndx = (usize::from(dc & F2Z != 0) << 1) | usize::from(dc & F1X != 0);
    let d1 = ((dc >> F1SFT) & FMASK) as f64 * (1.0 / DCSCALE);
    let d2 = ((dc >> F2SFT) & FMASK) as f64 * (1.0 / DCSCALE);
    let der = (1.0 - d1 * d1 - d2 * d2).sqrt();
    let mut v = [0.0; 3];
    v[ITAB[ndx][0]] = d1;
    v[ITAB[ndx][1]] = d2;
    v[ITAB[ndx][2]] = der;
    for (i, x) in v.iter_mut().enumerate() {
        if dc & (FXNEG << i) != 0 { *x = -*x; }
    }
    v
}

// ---------------------------------------------------------------------------
// Records

impl AmbVal {
    /// The portable bytes of this record (`writambval`).
    pub fn encode(&self) -> [u8; RECORD_SIZE] {
        let mut b = Vec::with_capacity(RECORD_SIZE);
        b.push(self.lvl);
        put_flt(self.weight as f64, &mut b);
        for x in self.pos { put_flt(x as f64, &mut b); }
        b.extend_from_slice(&self.ndir.to_be_bytes());
        b.extend_from_slice(&self.udir.to_be_bytes());
        for x in self.rad.iter().chain(&self.gpos).chain(&self.gdir) { put_flt(*x as f64, &mut b); }
        b.extend_from_slice(&self.corral.to_be_bytes());
        b.extend_from_slice(&setcolr(self.val[0] as f64, self.val[1] as f64, self.val[2] as f64));
        b.try_into().expect("record size")
    }

    /// A record from its portable bytes (`readambval`, without the validity test).
    pub fn decode(b: &[u8; RECORD_SIZE]) -> AmbVal {
        let f = |o: usize| get_flt(&b[o..o + 5]) as f32;
        let i = |o: usize| i32::from_be_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
        AmbVal {
            lvl: b[0],
            weight: f(1),
            pos: [f(6), f(11), f(16)],
            ndir: i(21),
            udir: i(25),
            rad: [f(29), f(34)],
            gpos: [f(39), f(44)],
            gdir: [f(49), f(54)],
            corral: i(59) as u32,
            val: colr_color([b[63], b[64], b[65], b[66]]),
        }
    }

    /// Radiance's consistency test of a record read (`ambvalOK`).
    pub fn is_ok(&self) -> bool {
        let bad = |x: f32| { let x = x as f64; !(-FHUGE..=FHUGE).contains(&x) };
        if self.pos.iter().any(|&x| bad(x)) { return false; }
        if self.ndir == 0 || self.udir == 0 { return false; }
        let w = self.weight as f64;
        if !(w > 0.0 && w <= 1.0) { return false; }
        let (r0, r1) = (self.rad[0] as f64, self.rad[1] as f64);
        if !(r0 > 0.0 && r0 < FHUGE && r1 > 0.0 && r1 < FHUGE) { return false; }
        if r0 > r1 + FTINY { return false; }
        if self.gpos.iter().chain(&self.gdir).any(|&x| bad(x)) { return false; }
        self.val.iter().all(|&v| { let v = v as f64; (0.0..FHUGE).contains(&v) })
    }
}

// ---------------------------------------------------------------------------
// Header

/// What the header of an ambient file must satisfy (`amb_headline`).
#[derive(Clone, Debug, PartialEq)]
pub struct HeaderCheck {
    /// Colour components (`NCOMP=`; 3 when absent).
    pub ncomp: usize,
    /// `WAVELENGTH_SPLITS=` when present.
    pub wlsplit: Option<[f64; 4]>,
}

/// Check header lines as Radiance's `amb_headline` does: a `FORMAT=` other
/// than [`AMBFMT`], a bad `NCOMP=` (< 3 or > 24) or a bad
/// `WAVELENGTH_SPLITS=` line makes the file incompatible (`Err`).
pub fn check_header(lines: &[String]) -> Result<HeaderCheck, String> {
    let mut hc = HeaderCheck { ncomp: NCOMP, wlsplit: None };
    for l in lines {
        if let Some(v) = l.strip_prefix("FORMAT=") {
            let v = v.trim();
            if !v.is_empty() && v != AMBFMT { return Err(format!("format {v}")); }
        } else if let Some(v) = l.strip_prefix("NCOMP=") {
            let n: i64 = v.trim().parse().unwrap_or(0);
            if !(3..=24).contains(&n) { return Err(format!("NCOMP={n}")); }
            hc.ncomp = n as usize;
        } else if let Some(v) = l.strip_prefix("WAVELENGTH_SPLITS=") {
            let w: Vec<f64> = v.split_whitespace().filter_map(|x| x.parse().ok()).collect();
            if w.len() != 4 || !(w[0] > w[1] && w[1] > w[2] && w[2] > w[3]) { return Err("bad wavelength splits".into()); }
            hc.wlsplit = Some([w[0], w[1], w[2], w[3]]);
        }
    }
    Ok(hc)
}

/// The header of a new ambient file (`initambfile(1)`), magic number included:
/// `#?RADIANCE`, the `command` line (program and ambient options, as Radiance
/// writes them), `SOFTWARE=`, `CAPDATE=`/`GMT=` for Unix time `t`,
/// `WAVELENGTH_SPLITS=`, `NCOMP=3`, `FORMAT=Radiance_ambval`, the empty line.
pub fn header_bytes(command: &str, software: &str, t: i64) -> Vec<u8> {
    let g = |x: f64| crate::header::fmt_g(x, 6);
    let mut s = String::from("#?RADIANCE\n");
    s.push_str(command);
    s.push('\n');
    s.push_str(&format!("SOFTWARE= {software}\n"));
    s.push_str(&crate::header::date_lines(t));
    s.push_str(&format!("WAVELENGTH_SPLITS= {} {} {} {}\n", g(WLPART[0]), g(WLPART[1]), g(WLPART[2]), g(WLPART[3])));
    s.push_str(&format!("NCOMP={NCOMP}\nFORMAT={AMBFMT}\n\n"));
    let mut b = s.into_bytes();
    b.extend_from_slice(&AMBMAGIC.to_be_bytes());
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn portable_floats_round_trip() {
        for &x in &[0.0, 1.0, -1.0, 0.5, 0.2000042, -0.44032657, 3.0e-7, 123456.789, -9.9e9, 1e-30] {
            let mut b = Vec::new();
            put_flt(x, &mut b);
            assert_eq!(b.len(), 5);
            let y = get_flt(&b);
            assert!((y - x).abs() <= x.abs() * 1e-9, "{x} -> {y}");
        }
        // known bytes: 0.5 = 0.5·2^0 -> mantissa 0x3fffffff, exponent 0 (Radiance's file, weight 0.5)
        let mut b = Vec::new();
        put_flt(0.5, &mut b);
        assert_eq!(b, [0x3f, 0xff, 0xff, 0xff, 0x00]);
        // -0.5 and 1.0 (exponent 1)
        b.clear();
        put_flt(1.0, &mut b);
        assert_eq!(b, [0x3f, 0xff, 0xff, 0xff, 0x01]);
        b.clear();
        put_flt(-0.5, &mut b);
        assert_eq!(b, [0xc0, 0x00, 0x00, 0x01, 0x00]);
        // overflow saturates, underflow is zero
        b.clear();
        put_flt(1e300, &mut b);
        assert_eq!(&b[..], &[0x7f, 0xff, 0xff, 0xff, 127]);
        b.clear();
        put_flt(1e-300, &mut b);
        assert_eq!(get_flt(&b), 0.0);
    }

    #[test]
    fn direction_codes_round_trip() {
        let mut worst: f64 = 0.0;
        let mut s = 12345u64;
        let mut rnd = || { s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407); ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0 };
        for k in 0..20000 {
            let v = if k < 6 {
                let mut v = [0.0; 3];
                v[k % 3] = if k < 3 { 1.0 } else { -1.0 };
                v
            } else {
                let v = [rnd(), rnd(), rnd()];
                let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
                if l < 1e-3 { continue; }
                [v[0] / l, v[1] / l, v[2] / l]
            };
            let c = encode_dir(v);
            assert_ne!(c, 0);
            let d = decode_dir(c);
            let dot = v[0] * d[0] + v[1] * d[1] + v[2] * d[2];
            let ang = dot.clamp(-1.0, 1.0).acos().to_degrees();
            worst = worst.max(ang);
            // signs survive
            for i in 0..3 { if v[i].abs() > 1e-3 { assert_eq!(v[i] < 0.0, d[i] < 0.0, "{v:?} {d:?}"); } }
        }
        // dircode.c: maximum error 0.0058 degrees
        assert!(worst < 0.0062, "worst {worst} degrees");
        assert_eq!(encode_dir([0.0; 3]), 0);
        assert_eq!(decode_dir(0), [0.0; 3]);
        // codes from a Radiance file: +Y normal, and a udir in the xz plane
        let y = decode_dir(encode_dir([0.0, 1.0, 0.0]));
        assert!((y[1] - 1.0).abs() < 1e-12 && y[0] == 0.0 && y[2] == 0.0);
    }

    fn sample() -> AmbVal {
        AmbVal {
            lvl: 1, weight: 0.5, pos: [-0.371254, -0.5, -0.440327],
            ndir: encode_dir([0.0, 1.0, 0.0]), udir: encode_dir([-0.214165, 0.0, 0.976797]),
            rad: [0.200004, 0.200004], gpos: [0.633448, 1.273363], gdir: [-0.073843, -0.251648],
            corral: 0x8000_0101, val: [0.4150391, 0.4150391, 0.4736328],
        }
    }

    #[test]
    fn records_round_trip() {
        let a = sample();
        let b = a.encode();
        assert_eq!(b.len(), 67);
        let c = AmbVal::decode(&b);
        assert_eq!(c.lvl, a.lvl);
        assert_eq!((c.ndir, c.udir, c.corral), (a.ndir, a.udir, a.corral));
        let close = |x: f32, y: f32| (x - y).abs() <= y.abs() * 1e-6;
        for (x, y) in c.pos.iter().chain(&c.rad).chain(&c.gpos).chain(&c.gdir).zip(a.pos.iter().chain(&a.rad).chain(&a.gpos).chain(&a.gdir)) {
            assert!(close(*x, *y), "{x} vs {y}");
        }
        assert!(close(c.weight, a.weight));
        // RGBE: within one mantissa step of 256
        for i in 0..3 { assert!((c.val[i] - a.val[i]).abs() <= a.val[i] / 128.0, "{:?} {:?}", c.val, a.val); }
        assert!(c.is_ok());
        // re-encoding a decoded record gives the same bytes
        assert_eq!(c.encode(), b);
    }

    /// The first record of a file written by Radiance 6.0a rtrace on the
    /// Cornell box, byte for byte, and what `lookamb -d` printed for it.
    #[test]
    fn decodes_radiance_bytes() {
        let b: [u8; 67] = [
            0x01, 0x3f, 0xff, 0xff, 0xff, 0x00, 0xa0, 0xf5, 0x83, 0x01, 0xff, 0xc0, 0x00, 0x00, 0x01, 0x00,
            0x8f, 0x46, 0xb2, 0x81, 0xff, 0x00, 0x00, 0x00, 0x18, 0x26, 0xc4, 0x00, 0x01, 0x66, 0x66, 0xec,
            0x7f, 0xfe, 0x66, 0x66, 0xec, 0x7f, 0xfe, 0x51, 0x14, 0xcf, 0xff, 0x00, 0x51, 0x7e, 0xc7, 0x7f,
            0x01, 0xb4, 0x62, 0x76, 0x81, 0xfd, 0xbf, 0x94, 0x01, 0x81, 0xff, 0x00, 0x00, 0x00, 0x00, 0xd4,
            0xd4, 0xf2, 0x7f,
        ];
        let a = AmbVal::decode(&b);
        let want_pos = [-0.371254, -0.500000, -0.440327];
        for i in 0..3 { assert!((a.pos[i] as f64 - want_pos[i]).abs() < 1e-6, "{:?}", a.pos); }
        let n = decode_dir(a.ndir);
        assert!((n[1] - 1.0).abs() < 1e-6, "{n:?}");
        let u = decode_dir(a.udir);
        assert!((u[0] + 0.214165).abs() < 1e-5 && (u[2] - 0.976797).abs() < 1e-5, "{u:?}");
        assert_eq!(a.lvl, 1);
        assert!((a.weight - 0.5).abs() < 1e-7);
        assert!((a.rad[0] - 0.200004).abs() < 1e-6 && (a.rad[1] - 0.200004).abs() < 1e-6);
        assert!((a.val[0] - 4.150391e-01).abs() < 1e-6 && (a.val[2] - 4.736328e-01).abs() < 1e-6, "{:?}", a.val);
        assert!((a.gpos[0] - 0.633448).abs() < 1e-6 && (a.gdir[1] + 0.251648).abs() < 1e-6);
        assert_eq!(a.corral, 0);
        assert!(a.is_ok());
        assert_eq!(a.encode(), b, "re-encoding gives Radiance's bytes");
    }

    #[test]
    fn validity_test() {
        let good = sample();
        assert!(good.is_ok());
        let mut a = good; a.ndir = 0; assert!(!a.is_ok());
        let mut a = good; a.weight = 0.0; assert!(!a.is_ok());
        let mut a = good; a.weight = 1.5; assert!(!a.is_ok());
        let mut a = good; a.rad = [0.3, 0.2]; assert!(!a.is_ok());
        let mut a = good; a.rad = [0.0, 0.2]; assert!(!a.is_ok());
        let mut a = good; a.pos[1] = 2e10; assert!(!a.is_ok());
        let mut a = good; a.val[2] = -1.0; assert!(!a.is_ok());
        let mut a = good; a.gdir[0] = f32::NAN; assert!(!a.is_ok());
    }

    #[test]
    fn header_written_and_checked() {
        let h = header_bytes("rtrace -av 0 0 0 -aw 0 -ab 2 -aa 0.1 c.oct", "RADIANCE 6.0a", 0);
        let n = h.len();
        assert_eq!(&h[n - 2..], &[0x02, 0x31]);
        let text = std::str::from_utf8(&h[..n - 2]).unwrap();
        assert!(text.starts_with("#?RADIANCE\nrtrace -av 0 0 0 -aw 0 -ab 2 -aa 0.1 c.oct\nSOFTWARE= RADIANCE 6.0a\n"));
        assert!(text.ends_with("WAVELENGTH_SPLITS= 780 588 480 380\nNCOMP=3\nFORMAT=Radiance_ambval\n\n"), "{text}");
        let mut r = std::io::Cursor::new(&h[..]);
        let hd = crate::header::read_header(&mut r).unwrap();
        assert_eq!(check_header(&hd.lines).unwrap(), HeaderCheck { ncomp: 3, wlsplit: Some(WLPART) });
        assert_eq!(r.position() as usize, n - 2);
        assert!(check_header(&["FORMAT=32-bit_rle_rgbe".to_string()]).is_err());
        assert!(check_header(&["NCOMP=2".to_string()]).is_err());
        assert!(check_header(&[]).is_ok());
    }
}
