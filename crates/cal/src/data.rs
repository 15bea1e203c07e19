//! Data files for the `*data` primitive types (Radiance `src/common/data.c`):
//! `N`, then per dimension `beg end m` (or `0 0 m x1..xm` for explicit,
//! monotonic coordinates), then the values, last dimension varying fastest;
//! `#` starts a comment. Values and coordinates are kept in single precision
//! like Radiance. Interpolation is multilinear; outside the domain it
//! extrapolates linearly up to one cell, then tapers harmonically to zero.

use crate::CalError;
use std::path::Path;

/// Maximum number of dimensions (Radiance's `MAXDDIM`).
pub const MAX_DIMS: usize = 6;
const FTINY: f64 = 1e-7;

/// One dimension of a data array.
#[derive(Clone, Debug)]
pub struct Dim {
    /// Explicit coordinates (uneven spacing), if given.
    pub p: Option<Vec<f32>>,
    /// First coordinate.
    pub org: f32,
    /// Coordinate span (last - first).
    pub siz: f32,
    /// Number of points.
    pub ne: usize,
}

/// An n-dimensional data array read from a Radiance data file.
#[derive(Clone, Debug)]
pub struct DataArray {
    /// Dimensions, first = slowest varying.
    pub dims: Vec<Dim>,
    /// Values.
    pub data: Vec<f32>,
}

fn is_int(w: &str) -> bool {
    let w = w.strip_prefix(['+', '-']).unwrap_or(w);
    !w.is_empty() && w.bytes().all(|c| c.is_ascii_digit())
}

fn is_flt(w: &str) -> bool {
    let b = w.as_bytes();
    let mut i = 0;
    if i < b.len() && (b[i] == b'+' || b[i] == b'-') {
        i += 1;
    }
    let mut nd = 0;
    while i < b.len() && b[i].is_ascii_digit() {
        i += 1;
        nd += 1;
    }
    if i < b.len() && b[i] == b'.' {
        i += 1;
        while i < b.len() && b[i].is_ascii_digit() {
            i += 1;
            nd += 1;
        }
    }
    if nd == 0 {
        return false;
    }
    if i < b.len() && (b[i] == b'e' || b[i] == b'E') {
        i += 1;
        if i < b.len() && (b[i] == b'+' || b[i] == b'-') {
            i += 1;
        }
        let st = i;
        while i < b.len() && b[i].is_ascii_digit() {
            i += 1;
        }
        if i == st {
            return false;
        }
    }
    i == b.len()
}

struct Words<'a> {
    it: std::iter::Peekable<std::str::Lines<'a>>,
    cur: Vec<&'a str>,
    pos: usize,
}

impl<'a> Words<'a> {
    fn next(&mut self) -> Option<&'a str> {
        loop {
            if self.pos < self.cur.len() {
                self.pos += 1;
                return Some(self.cur[self.pos - 1]);
            }
            let line = self.it.next()?;
            let line = line.split('#').next().unwrap_or("");
            self.cur = line.split_ascii_whitespace().collect();
            self.pos = 0;
        }
    }
}

impl DataArray {
    /// Read a data file.
    pub fn read(path: &Path) -> Result<DataArray, CalError> {
        let text = std::fs::read(path).map_err(|e| CalError(format!("cannot open data file \"{}\": {e}", path.display())))?;
        let text = String::from_utf8_lossy(&text);
        Self::parse(&text).map_err(|m| CalError(format!("{m} in data file \"{}\"", path.display())))
    }

    /// Parse data file text.
    pub fn parse(text: &str) -> Result<DataArray, String> {
        let mut w = Words { it: text.lines().peekable(), cur: Vec::new(), pos: 0 };
        let int = |w: &mut Words| -> Result<i64, String> {
            let s = w.next().ok_or("unexpected EOF")?;
            if s.len() >= 64 || !is_int(s) {
                return Err("bad format".into());
            }
            s.parse::<i64>().map_err(|_| "bad format".to_string())
        };
        let flt = |w: &mut Words| -> Result<f32, String> {
            let s = w.next().ok_or("unexpected EOF")?;
            if s.len() >= 64 || !is_flt(s) {
                return Err("bad format".into());
            }
            Ok(crate::rcalc::atof(s) as f32)
        };
        let nd = int(&mut w)?;
        if nd <= 0 || nd as usize > MAX_DIMS {
            return Err("bad number of dimensions".into());
        }
        let mut dims = Vec::new();
        let mut asize: usize = 1;
        for _ in 0..nd {
            let org = flt(&mut w)?;
            let end = flt(&mut w)?;
            let ne = int(&mut w)?;
            if !(2..=100_000_000).contains(&ne) {
                return Err("bad format".into());
            }
            let ne = ne as usize;
            asize = asize.checked_mul(ne).filter(|&a| a <= 200_000_000).ok_or("data array too large")?;
            let siz = end - org;
            if siz == 0.0 {
                let mut p = Vec::with_capacity(ne);
                for _ in 0..ne {
                    p.push(flt(&mut w)?);
                }
                for j in 1..ne - 1 {
                    if (p[j - 1] < p[j]) != (p[j] < p[j + 1]) {
                        return Err("bad format".into());
                    }
                }
                let org = p[0];
                let siz = p[ne - 1] - p[0];
                dims.push(Dim { p: Some(p), org, siz, ne });
            } else {
                dims.push(Dim { p: None, org, siz, ne });
            }
        }
        let mut data = Vec::with_capacity(asize.min(1 << 24));
        for _ in 0..asize {
            data.push(flt(&mut w)?);
        }
        Ok(DataArray { dims, data })
    }

    /// Number of dimensions.
    pub fn ndims(&self) -> usize {
        self.dims.len()
    }

    /// Interpolated value at `coords` (one per dimension; missing ones read as 0).
    pub fn eval(&self, coords: &[f64]) -> f64 {
        let mut pt = [0.0f64; MAX_DIMS];
        for (i, c) in coords.iter().take(MAX_DIMS).enumerate() {
            pt[i] = *c;
        }
        self.interp(0, 0, &pt, 1.0)
    }

    fn interp(&self, d: usize, offset: usize, pt: &[f64; MAX_DIMS], coef: f64) -> f64 {
        if (-FTINY..=FTINY).contains(&coef) {
            return 0.0;
        }
        let dim = &self.dims[d];
        let stride: usize = self.dims[d + 1..].iter().map(|x| x.ne).product();
        let ne = dim.ne;
        let (x, i) = match &dim.p {
            None => {
                let mut x = (pt[d] - dim.org as f64) / dim.siz as f64;
                x *= (ne - 1) as f64;
                let mut i = x as i64; // C truncation (saturating here)
                if i < 0 {
                    i = 0;
                } else if i > ne as i64 - 2 {
                    i = ne as i64 - 2;
                }
                (x, i as usize)
            }
            Some(p) => {
                let (mut lower, mut upper) = if dim.siz > 0.0 { (0usize, ne) } else { (ne, 0usize) };
                let mut i;
                loop {
                    i = (lower + upper) >> 1;
                    if pt[d] >= p[i.min(ne - 1)] as f64 {
                        lower = i;
                    } else {
                        upper = i;
                    }
                    if i == (lower + upper) >> 1 {
                        break;
                    }
                }
                if i > ne - 2 {
                    i = ne - 2;
                }
                let x = i as f64 + (pt[d] - p[i] as f64) / (p[i + 1] as f64 - p[i] as f64);
                (x, i)
            }
        };
        let fi = i as f64;
        let (mut c0, mut c1);
        if x > fi + 2.0 {
            c0 = 1.0 / (fi - 1.0 - x);
            c1 = -2.0 * c0;
        } else if x < fi - 1.0 {
            c1 = 1.0 / (x - fi);
            c0 = -2.0 * c1;
        } else {
            c0 = fi + 1.0 - x;
            c1 = x - fi;
        }
        c0 *= coef;
        c1 *= coef;
        if d + 1 < self.dims.len() {
            let y0 = self.interp(d + 1, offset + i * stride, pt, c0);
            let y1 = self.interp(d + 1, offset + (i + 1) * stride, pt, c1);
            y0 + y1
        } else {
            let y0 = self.data.get(offset + i).copied().unwrap_or(0.0) as f64 * c0;
            let y1 = self.data.get(offset + i + 1).copied().unwrap_or(0.0) as f64 * c1;
            y0 + y1
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_d_even_and_extrapolation() {
        let d = DataArray::parse("1\n0 1 3\n# comment\n0 10 20\n").unwrap();
        assert!((d.eval(&[0.25]) - 5.0).abs() < 1e-9);
        assert!((d.eval(&[1.0]) - 20.0).abs() < 1e-9);
        // linear extrapolation up to one cell
        assert!((d.eval(&[1.25]) - 25.0).abs() < 1e-9);
        // far outside tapers toward zero
        assert!(d.eval(&[100.0]).abs() < 1.0);
    }

    #[test]
    fn two_d_uneven() {
        let d = DataArray::parse("2\n0 0 3 0 1 4\n0 1 2\n1 2 3 4 5 6").unwrap();
        assert!((d.eval(&[0.0, 0.0]) - 1.0).abs() < 1e-9);
        assert!((d.eval(&[0.5, 1.0]) - 3.0).abs() < 1e-9);
        assert!((d.eval(&[2.5, 0.5]) - 4.5).abs() < 1e-9);
        assert!(DataArray::parse("2\n0 1").is_err());
        assert!(DataArray::parse("0").is_err());
    }
}
