//! Radiance transforms (`xf.c`): `-t -rx -ry -rz -s -mx -my -mz -i`, row-vector
//! convention `p' = p·M`, with the overall scale tracked for distances.
//!
//! Parsing follows `xf()`: words are consumed left to right while they are
//! transform options with well-formed arguments; the first word that is not
//! (or an option whose arguments are missing or malformed, or `-s 0`) stops
//! parsing, and the number of words used is returned. `-i N` repeats the
//! transforms that follow it, up to the next `-i` or the end, `N` times; the
//! transforms before the first `-i` are applied once.

/// A transform: 4x4 matrix (row-vector convention, translation in row 3) and its scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Xform {
    /// The matrix; a point transforms as `p' = [p 1]·m`.
    pub m: [[f64; 4]; 4],
    /// Overall scale factor (product of `-s` factors and mirror signs); distances
    /// scale by `sca.abs()`.
    pub sca: f64,
}

type Mat4 = [[f64; 4]; 4];

const IDENT: Mat4 = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]];

/// `a·b` (row-vector convention: apply `a` first, then `b`).
fn mul(a: &Mat4, b: &Mat4) -> Mat4 {
    let mut r = [[0.0; 4]; 4];
    for (i, row) in r.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j] + a[i][3] * b[3][j];
        }
    }
    r
}

/// Skip an integer as Radiance's `iskip` does; returns the index after it.
fn iskip(b: &[u8], mut i: usize) -> Option<usize> {
    while i < b.len() && b[i].is_ascii_whitespace() { i += 1; }
    if i < b.len() && (b[i] == b'-' || b[i] == b'+') { i += 1; }
    if i >= b.len() || !b[i].is_ascii_digit() { return None; }
    while i < b.len() && b[i].is_ascii_digit() { i += 1; }
    Some(i)
}

/// Skip a real as Radiance's `fskip` does; returns the index after it.
fn fskip(b: &[u8], mut i: usize) -> Option<usize> {
    while i < b.len() && b[i].is_ascii_whitespace() { i += 1; }
    if i < b.len() && (b[i] == b'-' || b[i] == b'+') { i += 1; }
    let mut c = i;
    let mut nd = 0;
    while c < b.len() && b[c].is_ascii_digit() { c += 1; nd += 1; }
    if c < b.len() && b[c] == b'.' {
        c += 1;
        while c < b.len() && b[c].is_ascii_digit() { c += 1; nd += 1; }
    }
    if nd == 0 { return None; }
    if c < b.len() && (b[c] == b'e' || b[c] == b'E') {
        c += 1;
        if c >= b.len() || b[c].is_ascii_whitespace() { return None; }
        return iskip(b, c);
    }
    Some(c)
}

/// The word ends (end of string or whitespace) at `i` (`isfltd`/`isintd` with " \t\r\n").
fn ends_ok(b: &[u8], i: usize) -> bool {
    i >= b.len() || matches!(b[i], b' ' | b'\t' | b'\r' | b'\n')
}

/// True if `s` is a real as `badarg(.., "f")` accepts it.
fn is_fltd(s: &str) -> bool { fskip(s.as_bytes(), 0).is_some_and(|i| ends_ok(s.as_bytes(), i)) }
/// True if `s` is an integer as `badarg(.., "i")` accepts it.
fn is_intd(s: &str) -> bool { iskip(s.as_bytes(), 0).is_some_and(|i| ends_ok(s.as_bytes(), i)) }

/// C `atof` on a word already checked by [`is_fltd`]: the leading number.
fn atof(s: &str) -> f64 {
    let b = s.as_bytes();
    let st = b.iter().position(|c| !c.is_ascii_whitespace()).unwrap_or(b.len());
    match fskip(b, st) {
        Some(e) => s[st..e].parse().unwrap_or(0.0),
        None => 0.0,
    }
}

/// C `atoi` on a word already checked by [`is_intd`] (saturating).
fn atoi(s: &str) -> i64 {
    let b = s.as_bytes();
    let st = b.iter().position(|c| !c.is_ascii_whitespace()).unwrap_or(b.len());
    match iskip(b, st) {
        Some(e) => {
            let t = &s[st..e];
            t.parse::<i64>().unwrap_or(if t.starts_with('-') { i64::MIN } else { i64::MAX })
        }
        None => 0,
    }
}

/// One parsed transform word group.
enum Step {
    /// A matrix (and its scale contribution).
    M(Mat4, f64),
    /// `-i N`.
    Iter(i64),
}

/// Parse the next option at `av[i]`; returns the step and how many words it used,
/// or `None` where `xf()` would stop.
fn next_step(av: &[&str], i: usize, inverse: bool) -> Option<(Step, usize)> {
    let w = av.get(i)?.as_bytes();
    if w.first() != Some(&b'-') || w.len() < 2 { return None; }
    let rest = av.get(i + 1..).unwrap_or(&[]);
    // `checkarg(a, l)`: the option word is exactly `a` chars, and `l` arguments follow.
    let check = |optlen: usize, kinds: &str| -> bool {
        if w.len() != optlen { return false; }
        kinds.chars().enumerate().all(|(k, c)| match rest.get(k) {
            None => false,
            Some(s) => if c == 'f' { is_fltd(s) } else { is_intd(s) },
        })
    };
    let sgn = if inverse { -1.0 } else { 1.0 };
    let mut m = IDENT;
    match w[1] {
        b't' => {
            if !check(2, "fff") { return None; }
            for k in 0..3 { m[3][k] = sgn * atof(rest[k]); }
            Some((Step::M(m, 1.0), 4))
        }
        b'r' => {
            let ax = *w.get(2)?;
            if !(b'x'..=b'z').contains(&ax) || !check(3, "f") { return None; }
            let a = sgn * atof(rest[0]).to_radians();
            let (s, c) = a.sin_cos();
            let (p, q) = match ax { b'x' => (1, 2), b'y' => (2, 0), _ => (0, 1) };
            // rotation in the (p,q) plane, right-handed about the third axis
            m[p][p] = c;
            m[q][q] = c;
            m[p][q] = s;
            m[q][p] = -s;
            Some((Step::M(m, 1.0), 2))
        }
        b's' => {
            if !check(2, "f") { return None; }
            let f = atof(rest[0]);
            if f == 0.0 { return None; }
            let f = if inverse { 1.0 / f } else { f };
            for (k, row) in m.iter_mut().enumerate().take(3) { row[k] = f; }
            Some((Step::M(m, f), 2))
        }
        b'm' => {
            let ax = *w.get(2)?;
            if !(b'x'..=b'z').contains(&ax) || !check(3, "") { return None; }
            let k = (ax - b'x') as usize;
            m[k][k] = -1.0;
            Some((Step::M(m, -1.0), 1))
        }
        b'i' => {
            if !check(2, "i") { return None; }
            Some((Step::Iter(atoi(rest[0])), 2))
        }
        _ => None,
    }
}

/// Repeat counts beyond this are clamped (Radiance would loop for ever; the
/// result of so many repeats is meaningless anyway).
const MAX_ITER: i64 = 1 << 20;

/// `m^n` by repeated squaring, with `n` clamped to `0..=MAX_ITER`.
fn pow(m: &Mat4, s: f64, n: i64) -> (Mat4, f64) {
    let mut n = n.clamp(0, MAX_ITER) as u64;
    let (mut r, mut rs) = (IDENT, 1.0);
    let (mut b, mut bs) = (*m, s);
    while n > 0 {
        if n & 1 == 1 { r = mul(&r, &b); rs *= bs; }
        b = mul(&b, &b);
        bs *= bs;
        n >>= 1;
    }
    (r, rs)
}

fn parse_impl(av: &[&str], inverse: bool) -> (Xform, usize) {
    let mut ret = IDENT;
    let mut rsca = 1.0;
    let mut icnt: i64 = 1;
    let mut cur = IDENT;
    let mut csca = 1.0;
    let mut i = 0;
    let flush = |ret: &mut Mat4, rsca: &mut f64, cur: &Mat4, csca: f64, n: i64| {
        if n <= 1024 {
            // the same order of multiplications as Radiance
            for _ in 0..n.max(0) {
                *ret = if inverse { mul(cur, ret) } else { mul(ret, cur) };
                *rsca *= csca;
            }
        } else {
            let (p, ps) = pow(cur, csca, n);
            *ret = if inverse { mul(&p, ret) } else { mul(ret, &p) };
            *rsca *= ps;
        }
    };
    while let Some((step, used)) = next_step(av, i, inverse) {
        match step {
            Step::M(m, s) => {
                cur = if inverse { mul(&m, &cur) } else { mul(&cur, &m) };
                csca *= s;
            }
            Step::Iter(n) => {
                flush(&mut ret, &mut rsca, &cur, csca, icnt);
                icnt = n;
                cur = IDENT;
                csca = 1.0;
            }
        }
        i += used;
    }
    flush(&mut ret, &mut rsca, &cur, csca, icnt);
    (Xform { m: ret, sca: rsca }, i)
}

impl Xform {
    /// The identity.
    pub fn identity() -> Self {
        Xform { m: IDENT, sca: 1.0 }
    }
    /// Parse transform words (`-t 1 2 3 -rz 90 ...`) as Radiance's `xf()` does.
    /// Returns the transform and the number of words used (parsing stops at the
    /// first word that is not a transform option).
    ///
    /// Never fails for well-formed words; `Err` only if the resulting matrix
    /// is not finite (e.g. `-i 1000 -s 1e10`).
    pub fn parse(args: &[&str]) -> Result<(Xform, usize), String> {
        let (x, n) = parse_impl(args, false);
        if x.m.iter().flatten().all(|v| v.is_finite()) && x.sca.is_finite() {
            Ok((x, n))
        } else {
            Err(format!("transform \"{}\" overflows", args[..n].join(" ")))
        }
    }
    /// Parse transform words that must all be transform options (as instance and
    /// mesh primitives require: Radiance's "bad transform").
    pub fn parse_all(args: &[&str]) -> Result<Xform, String> {
        let (x, n) = Xform::parse(args)?;
        if n != args.len() {
            return Err(format!("bad transform at \"{}\"", args[n]));
        }
        Ok(x)
    }
    /// The inverse transform computed directly from the words, as Radiance's
    /// `invxf()` does (exactly the same words are used as by [`Xform::parse`]).
    pub fn parse_inverse(args: &[&str]) -> (Xform, usize) {
        parse_impl(args, true)
    }
    /// The inverse transform (Radiance's `invxf`), by inverting the matrix;
    /// the scale becomes `1/sca`. A singular matrix (never produced by
    /// [`Xform::parse`]) gives non-finite entries.
    pub fn inverse(&self) -> Xform {
        Xform { m: invert4(&self.m).unwrap_or([[f64::NAN; 4]; 4]), sca: 1.0 / self.sca }
    }
    /// `self` followed by `then`.
    pub fn then(&self, then: &Xform) -> Xform {
        Xform { m: mul(&self.m, &then.m), sca: self.sca * then.sca }
    }
    /// True for the identity matrix with scale 1.
    pub fn is_identity(&self) -> bool { self.m == IDENT && self.sca == 1.0 }
    /// Transform a point.
    pub fn point(&self, p: [f64; 3]) -> [f64; 3] {
        let m = &self.m;
        [0, 1, 2].map(|j| p[0] * m[0][j] + p[1] * m[1][j] + p[2] * m[2][j] + m[3][j])
    }
    /// Transform a direction (no translation; length scales by `sca`).
    pub fn vector(&self, v: [f64; 3]) -> [f64; 3] {
        let m = &self.m;
        [0, 1, 2].map(|j| v[0] * m[0][j] + v[1] * m[1][j] + v[2] * m[2][j])
    }
    /// Transform a distance (multiplied by `|sca|`).
    pub fn distance(&self, d: f64) -> f64 { d * self.sca.abs() }
}

impl Default for Xform {
    fn default() -> Self { Xform::identity() }
}

/// General 4x4 inverse by Gauss-Jordan elimination with partial pivoting.
fn invert4(a: &Mat4) -> Option<Mat4> {
    let mut m = *a;
    let mut r = IDENT;
    for c in 0..4 {
        let p = (c..4).max_by(|&x, &y| m[x][c].abs().total_cmp(&m[y][c].abs()))?;
        if m[p][c] == 0.0 || !m[p][c].is_finite() { return None; }
        m.swap(c, p);
        r.swap(c, p);
        let d = 1.0 / m[c][c];
        for k in 0..4 { m[c][k] *= d; r[c][k] *= d; }
        for row in 0..4 {
            if row != c {
                let f = m[row][c];
                if f != 0.0 {
                    for k in 0..4 { m[row][k] -= f * m[c][k]; r[row][k] -= f * r[c][k]; }
                }
            }
        }
    }
    Some(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f64; 3], b: [f64; 3]) -> bool { (0..3).all(|k| (a[k] - b[k]).abs() < 1e-9) }

    #[test]
    fn basic_ops() {
        let (x, n) = Xform::parse(&["-rz", "90", "-t", "1", "2", "3", "foo"]).unwrap();
        assert_eq!(n, 6);
        assert!(close(x.point([1.0, 0.0, 0.0]), [1.0, 3.0, 3.0]));
        let (x, _) = Xform::parse(&["-rx", "90"]).unwrap();
        assert!(close(x.point([0.0, 1.0, 0.0]), [0.0, 0.0, 1.0]));
        let (x, _) = Xform::parse(&["-ry", "90"]).unwrap();
        assert!(close(x.point([0.0, 0.0, 1.0]), [1.0, 0.0, 0.0]));
        let (x, _) = Xform::parse(&["-s", "2", "-mx"]).unwrap();
        assert_eq!(x.sca, -2.0);
        assert!(close(x.point([1.0, 1.0, 1.0]), [-2.0, 2.0, 2.0]));
    }

    #[test]
    fn stops_where_xf_stops() {
        assert_eq!(Xform::parse(&["-t", "1", "2"]).unwrap().1, 0);
        assert_eq!(Xform::parse(&["-t", "1", "2", "x"]).unwrap().1, 0);
        assert_eq!(Xform::parse(&["-s", "0"]).unwrap().1, 0);
        assert_eq!(Xform::parse(&["-rw", "3"]).unwrap().1, 0);
        assert_eq!(Xform::parse(&["-rzz", "3"]).unwrap().1, 0);
        assert_eq!(Xform::parse(&["-", "3"]).unwrap().1, 0);
        assert_eq!(Xform::parse(&["-mx", "-s", "1e"]).unwrap().1, 1);
        assert_eq!(Xform::parse(&["-i", "2.5"]).unwrap().1, 0);
        assert_eq!(Xform::parse(&[]).unwrap().1, 0);
        assert!(Xform::parse_all(&["-t", "1", "2", "3", "q"]).is_err());
    }

    #[test]
    fn iterate() {
        let (x, n) = Xform::parse(&["-t", "1", "0", "0", "-i", "3", "-rz", "90", "-t", "1", "0", "0", "-i", "2", "-s", "3"]).unwrap();
        assert_eq!(n, 16);
        assert_eq!(x.sca, 9.0);
        // (1,0,0)+t -> (2,0,0); 3x (rz90, +x): (2,0,0)->(1,2,0)->(-1,1,0)->(0,-1,0); then *9
        assert!(close(x.point([1.0, 0.0, 0.0]), [0.0, -9.0, 0.0]));
    }

    #[test]
    fn inverse_and_compose() {
        let w = ["-rz", "30", "-t", "1", "2", "3", "-s", "2", "-i", "3", "-ry", "11", "-my"];
        let (x, n) = Xform::parse(&w).unwrap();
        let (xi, ni) = Xform::parse_inverse(&w);
        assert_eq!(n, ni);
        let xi2 = x.inverse();
        let p = [0.3, -1.7, 2.2];
        assert!(close(xi.point(x.point(p)), p));
        assert!(close(xi2.point(x.point(p)), p));
        assert!((xi.sca * x.sca - 1.0).abs() < 1e-12 && (xi2.sca - xi.sca).abs() < 1e-12);
        let c = x.then(&xi);
        assert!(close(c.point(p), p));
    }
}
