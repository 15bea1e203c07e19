//! Text patterns and mixtures (`text.c`, `font.c`): brighttext, colortext and
//! mixtext. A polygonal font (`.fnt`: glyph number, vertex count, x y pairs
//! in 0..255) lays out lines of text on a plane given by an anchor point and
//! right/down motion vectors; a point is foreground when it falls inside a
//! glyph polygon (odd crossing count).

use crate::color::Color;
use glam::DVec3;
use std::path::Path;
use std::sync::Arc;

/// One glyph: its extent and outline (vertex list, coordinates 0..255).
#[derive(Clone, Debug, Default)]
pub struct Glyph {
    pub left: u8,
    pub right: u8,
    pub top: u8,
    pub bottom: u8,
    pub verts: Vec<[u8; 2]>,
}

/// A loaded font (`FONT`).
#[derive(Clone, Debug)]
pub struct Font {
    /// Glyphs by character code (index 0 is never defined).
    pub glyphs: Vec<Option<Glyph>>,
    /// Mean glyph width and height of the glyphs with an extent.
    pub mwidth: i32,
    pub mheight: i32,
}

fn is_int(w: &str) -> bool {
    let w = w.strip_prefix(['+', '-']).unwrap_or(w);
    !w.is_empty() && w.bytes().all(|c| c.is_ascii_digit())
}

/// C `atoi` for a word already checked by `is_int` (wrapping like a 32-bit int).
fn atoi(w: &str) -> i64 {
    let (neg, d) = match w.as_bytes().first() {
        Some(b'-') => (true, &w[1..]),
        Some(b'+') => (false, &w[1..]),
        _ => (false, w),
    };
    let mut v: i64 = 0;
    for c in d.bytes() {
        v = v.wrapping_mul(10).wrapping_add((c - b'0') as i64);
        if v > 1 << 40 { v = 1 << 40; }
    }
    if neg { -v } else { v }
}

impl Font {
    /// Parse a font file's text (`getfont`); the error text is Radiance's.
    pub fn parse(text: &[u8], path: &str) -> Result<Font, String> {
        // words separated by white space, '#' to end of line is a comment
        let mut words: Vec<&[u8]> = Vec::new();
        for line in text.split(|&c| c == b'\n') {
            let line = match line.iter().position(|&c| c == b'#') { Some(i) => &line[..i], None => line };
            words.extend(line.split(|c| c.is_ascii_whitespace()).filter(|w| !w.is_empty()));
        }
        let mut it = words.into_iter();
        // Ok(None) = EOF, Err(()) = not an integer
        let mut next = || -> Result<Option<i64>, ()> {
            match it.next() {
                None => Ok(None),
                Some(w) => {
                    let s = std::str::from_utf8(w).map_err(|_| ())?;
                    if s.len() >= 64 || !is_int(s) { return Err(()); }
                    Ok(Some(atoi(s)))
                }
            }
        };
        let mut glyphs: Vec<Option<Glyph>> = vec![None; 256];
        let (mut wsum, mut hsum, mut ngly) = (0u32, 0u32, 0u32);
        loop {
            let gn = match next() {
                Ok(None) => break,
                Ok(Some(g)) => g,
                Err(()) => return Err(format!("non-integer in font file \"{path}\"")),
            };
            if !(1..=255).contains(&gn) { return Err(format!("illegal character ({gn}) in font file \"{path}\"")); }
            let gi = gn as usize;
            if glyphs[gi].is_some() { return Err(format!("duplicate character ({gn}) in font file \"{path}\"")); }
            let ngv = match next() {
                Ok(Some(n)) if (0..=32000).contains(&n) => n as usize,
                _ => return Err(format!("bad # vertices for character ({gn}) in font file \"{path}\"")),
            };
            let mut g = Glyph { left: 128, right: 128, top: 128, bottom: 128, verts: Vec::with_capacity(ngv) };
            for _ in 0..ngv {
                let mut xy = [0u8; 2];
                for (k, c) in xy.iter_mut().enumerate() {
                    let v = match next() {
                        Ok(Some(v)) if (0..=255).contains(&v) => v as u8,
                        _ => return Err(format!("bad vertex for character ({gn}) in font file \"{path}\"")),
                    };
                    *c = v;
                    if k == 0 {
                        if v < g.left { g.left = v; } else if v > g.right { g.right = v; }
                    } else if v < g.bottom { g.bottom = v; } else if v > g.top { g.top = v; }
                }
                g.verts.push(xy);
            }
            if g.right != g.left && g.top != g.bottom {
                ngly += 1;
                wsum += (g.right - g.left) as u32;
                hsum += (g.top - g.bottom) as u32;
            }
            glyphs[gi] = Some(g);
        }
        let mwidth = wsum.checked_div(ngly).unwrap_or(0) as i32;
        let mheight = hsum.checked_div(ngly).unwrap_or(0) as i32;
        Ok(Font { glyphs, mwidth, mheight })
    }

    /// Read a font file.
    pub fn read(path: &Path) -> Result<Font, String> {
        let text = std::fs::read(path).map_err(|_| format!("cannot open font file \"{}\"", path.display()))?;
        Font::parse(&text, &path.display().to_string())
    }

    #[inline]
    fn glyph(&self, c: u8) -> Option<&Glyph> { self.glyphs.get(c as usize).and_then(|g| g.as_ref()) }

    /// Uniform spacing (`uniftext`): `sp` gets len+1 entries; returns the line width.
    pub fn uniftext(&self, sp: &mut Vec<i32>, s: &[u8]) -> i32 {
        sp.clear();
        sp.push(0);
        let mut len = 0;
        for &c in s {
            let w = if self.glyph(c).is_none() { 0 } else { 255 };
            sp.push(w);
            len += w;
        }
        len
    }

    /// Squeezed spacing (`squeeztext`) with intercharacter spacing `cis`.
    pub fn squeeztext(&self, sp: &mut Vec<i32>, s: &[u8], cis: i32) -> i32 {
        sp.clear();
        sp.resize(s.len() + 1, 0);
        let mut si = 0usize;
        let mut ti = 0usize;
        let mut len = 0;
        let mut gp: Option<&Glyph> = None;
        while ti < s.len() {
            gp = self.glyph(s[ti]);
            ti += 1;
            if gp.is_some() { break; }
            sp[si] = 0;
            si += 1;
        }
        let cis = cis / 2;
        sp[si] = cis;
        while let Some(g) = gp {
            if !g.verts.is_empty() {
                sp[si] += cis - g.left as i32;
                len += sp[si];
                si += 1;
                sp[si] = g.right as i32 + cis;
            } else {
                len += sp[si];
                si += 1;
                sp[si] = self.mwidth;
            }
            gp = None;
            while ti < s.len() {
                gp = self.glyph(s[ti]);
                ti += 1;
                if gp.is_some() { break; }
                len += sp[si];
                si += 1;
                sp[si] = 0;
            }
        }
        sp[si] += cis;
        len += sp[si];
        len
    }

    /// Proportional spacing (`proptext`) with target spacing `cis`, words
    /// separated by more than `nsi` spaces keep their position.
    pub fn proptext(&self, sp: &mut Vec<i32>, s: &[u8], cis: i32, nsi: usize) -> i32 {
        self.squeeztext(sp, s, cis);
        let at = |i: usize| -> u8 { s.get(i).copied().unwrap_or(0) };
        let mut si = 0usize;
        let mut width = sp[si];
        si += 1;
        let mut tp = 0usize;
        while at(tp) != 0 {
            let (mut len, mut alen) = (0i32, 0i32);
            let mut nsp = si;
            let mut end = tp;
            let mut tab = tp;
            while at(end) != 0 {
                tab = end + 1;
                alen += sp.get(nsp).copied().unwrap_or(0);
                nsp += 1;
                if self.glyph(at(end)).is_some() {
                    while let Some(g) = self.glyph(at(tab)) {
                        if !g.verts.is_empty() { break; }
                        alen += sp.get(nsp).copied().unwrap_or(0);
                        nsp += 1;
                        tab += 1;
                    }
                    len += (tab - end) as i32;
                }
                if nsi > 0 && tab - end > nsi { break; }
                end = tab;
            }
            len *= self.mwidth + cis;
            width += len;
            len -= alen;
            while si < nsp {
                let a = len / (nsp - si) as i32;
                if let Some(x) = sp.get_mut(si) { *x += a; }
                si += 1;
                len -= a;
            }
            tp = tab;
        }
        width
    }
}

/// Is (x, y) (glyph coordinates, 0..255) inside glyph `g` (`inglyph`)?
fn inglyph(x: f64, y: f64, g: Option<&Glyph>) -> bool {
    let Some(g) = g else { return false };
    let xlb = x as i32;
    let ylb = y as i32;
    if (g.left as i32) > xlb || (g.right as i32) <= xlb || (g.bottom as i32) > ylb || (g.top as i32) <= ylb {
        return false;
    }
    let xlb = (xlb << 1) | 1;
    let ylb = (ylb << 1) | 1;
    let n = g.verts.len();
    if n == 0 { return false; }
    let mut ncross = 0u32;
    let mut p0 = g.verts[n - 1];
    for &p1 in &g.verts {
        let (x0, y0, x1, y1) = (p0[0] as i32, p0[1] as i32, p1[0] as i32, p1[1] as i32);
        if ((y0 << 1) > ylb) ^ ((y1 << 1) > ylb) {
            let tv = ((x0 << 1) > xlb) as u32 | ((((x1 << 1) > xlb) as u32) << 1);
            if tv == 3 {
                ncross += 1;
            } else if tv != 0 {
                let a = (y1 > y0) as u32;
                let b = ((y0 as f64 - y) * (x1 as f64 - x) > (x0 as f64 - x) * (y1 as f64 - y)) as u32;
                ncross += a ^ b;
            }
        }
        p0 = p1;
    }
    ncross & 1 == 1
}

/// One line of text with its character spacing.
#[derive(Clone, Debug)]
pub struct TextLine {
    pub text: Vec<u8>,
    pub spc: Vec<i32>,
    pub width: i32,
}

/// A laid-out text (`TEXT`): anchor, dual motion vectors, font, lines.
#[derive(Clone, Debug)]
pub struct Text {
    pub anchor: DVec3,
    pub right: DVec3,
    pub down: DVec3,
    pub font: Arc<Font>,
    pub lines: Vec<TextLine>,
    /// Spacing argument, if given.
    pub spacing: Option<f64>,
}

/// What a text modifier does with foreground/background.
#[derive(Clone, Debug)]
pub enum TextKind {
    /// brighttext: scale the pattern colour.
    Bright { fg: f64, bg: f64 },
    /// colortext: multiply the pattern colour.
    Color { fg: Color, bg: Color },
    /// mixtext: shade with one modifier or the other (global numbers, NONE = void).
    Mix { fore: u32, back: u32 },
}

/// A compiled text pattern or mixture.
#[derive(Clone, Debug)]
pub struct TextPat {
    pub kind: TextKind,
    pub text: Arc<Text>,
}

/// Split a text file into lines as `fgets` with a 512-byte buffer does
/// (long lines continue as further lines; the newline is removed).
pub fn text_file_lines(data: &[u8]) -> Vec<Vec<u8>> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < data.len() {
        let mut j = i;
        while j < data.len() && j - i < 511 {
            j += 1;
            if data[j - 1] == b'\n' { break; }
        }
        let mut l = data[i..j].to_vec();
        if l.last() == Some(&b'\n') { l.pop(); }
        out.push(l);
        i = j;
    }
    out
}

impl Text {
    /// Lay out `lines` (`gettext`): `fa` are the real arguments (anchor,
    /// right, down, ...) and `sndx` the index of the optional spacing argument.
    pub fn new(fa: &[f64], sndx: usize, font: Arc<Font>, lines: Vec<Vec<u8>>) -> Result<Text, String> {
        if fa.len() < 9 { return Err("bad # arguments".into()); }
        let anchor = DVec3::new(fa[0], fa[1], fa[2]);
        let r = DVec3::new(fa[3], fa[4], fa[5]);
        let d = DVec3::new(fa[6], fa[7], fa[8]);
        let dxr = d.cross(r);
        let mut right = dxr.cross(d);
        let l2 = right.dot(right);
        if l2 <= FTINY4 { return Err("illegal motion vector".into()); }
        right *= d.dot(d) / l2;
        let mut down = r.cross(dxr);
        down *= r.dot(r) / down.dot(down);
        let spacing = fa.get(sndx).copied();
        let i = (spacing.unwrap_or(0.0) * 255.0) as i32;
        let mut tl = Vec::with_capacity(lines.len());
        for text in lines {
            let mut spc = Vec::new();
            let width = if i < 0 { font.squeeztext(&mut spc, &text, -i) }
                else if i > 0 { font.proptext(&mut spc, &text, i, 3) }
                else { font.uniftext(&mut spc, &text) };
            tl.push(TextLine { text, spc, width });
        }
        Ok(Text { anchor, right, down, font, lines: tl, spacing })
    }

    /// Is point `p` (in the pattern's coordinates) on a glyph (`intext`)?
    pub fn inside(&self, p: DVec3) -> bool {
        let v = p - self.anchor;
        let mut x = v.dot(self.right);
        match self.spacing {
            Some(s) => x *= self.font.mwidth as f64 + 255.0 * s.abs(),
            None => x *= 255.0,
        }
        let y = v.dot(self.down);
        if !(x >= 0.0 && y >= 0.0) || !x.is_finite() || !y.is_finite() { return false; }
        let h0 = x as i64;
        let li = y as i64;
        let xf = x - h0 as f64;
        let yg = ((li + 1) as f64 - y) * 255.0;
        let Some(tl) = usize::try_from(li).ok().and_then(|i| self.lines.get(i)) else { return false };
        if h0 >= tl.width as i64 { return false; }
        let mut h = h0;
        for (i, &s) in tl.spc.iter().enumerate() {
            h -= s as i64;
            if h < 0 { break; }
            if h < 255 {
                let c = tl.text.get(i).copied().unwrap_or(0);
                if inglyph(h as f64 + xf, yg, self.font.glyph(c)) { return true; }
            }
        }
        false
    }
}

const FTINY4: f64 = 1e-28;

use crate::ray::Ray;
use crate::trace::Tls;
use crate::Renderer;

impl Renderer {
    /// brighttext, colortext, mixtext (`do_text`). `omod` is the text's own modifier.
    pub(crate) fn p_text(&self, p: &TextPat, omod: u32, r: &mut Ray, t: &mut Tls) -> bool {
        let pt = match r.hit.as_ref().and_then(|h| h.xf) {
            Some(xf) => DVec3::from_array(xf.inverse().point(r.rop.to_array())),
            None => r.rop,
        };
        let fg = p.text.inside(pt);
        match &p.kind {
            TextKind::Mix { fore, back } => {
                let m = if fg { *fore } else { *back };
                if self.rayshade(r, m, t) {
                    if omod != candela_geom::NONE { t.errors += 1; }
                    return true;
                }
            }
            TextKind::Bright { fg: f, bg: b } => r.pcol *= if fg { *f } else { *b },
            TextKind::Color { fg: f, bg: b } => r.pcol *= if fg { *f } else { *b },
        }
        false
    }
}
