//! Picture patterns and mixtures (`p_data.c` `p_pdata`, `mx_data.c`
//! `mx_pdata`, `data.c` `getpict`): a Radiance picture as three 2-D data
//! arrays (red, green, blue), indexed (y, x) with the picture's smaller
//! dimension spanning 0..1 (pixel aspect ratio applied).

use crate::func::ModFunc;
use candela_cal::data::{DataArray, Dim};
use candela_cal::Expr;
use std::path::Path;
use std::sync::Arc;

/// A picture loaded as data: one array per channel.
#[derive(Clone, Debug)]
pub struct PictData {
    pub chans: [DataArray; 3],
}

impl PictData {
    /// Load a picture file (`getpict`). Errors are Radiance's wording.
    pub fn read(path: &Path) -> Result<PictData, String> {
        let ps = path.display().to_string();
        let pic = candela_io::picture::read_picture_file(&ps).map_err(|_| format!("bad picture file \"{ps}\""))?;
        let aspect = pic.header.pixaspect();
        if aspect.is_nan() || aspect <= 1e-7 || pic.width == 0 || pic.height == 0 {
            return Err(format!("bad picture file \"{ps}\""));
        }
        let (xr, yr) = (pic.width, pic.height);
        let (ysiz, xsiz) = if (xr as f64) <= yr as f64 * aspect {
            (aspect * yr as f64 / xr as f64, 1.0)
        } else {
            (1.0, xr as f64 / yr as f64 / aspect)
        };
        let mut data: [Vec<f32>; 3] = [vec![0.0; xr * yr], vec![0.0; xr * yr], vec![0.0; xr * yr]];
        // standard order: top row first; data rows from the bottom
        for y in 0..yr {
            let src = (yr - 1 - y) * xr;
            for x in 0..xr {
                let c = candela_io::picture::colr_color(pic.colrs[src + x]);
                for ch in 0..3 { data[ch][y * xr + x] = c[ch]; }
            }
        }
        let dims = vec![
            Dim { p: None, org: 0.0, siz: ysiz as f32, ne: yr },
            Dim { p: None, org: 0.0, siz: xsiz as f32, ne: xr },
        ];
        let [r, g, b] = data;
        Ok(PictData { chans: [
            DataArray { dims: dims.clone(), data: r },
            DataArray { dims: dims.clone(), data: g },
            DataArray { dims, data: b },
        ] })
    }

    /// Interpolated colour at picture coordinates (x, y).
    pub fn value(&self, x: f64, y: f64) -> [f64; 3] {
        let pt = [y, x];
        [self.chans[0].eval(&pt), self.chans[1].eval(&pt), self.chans[2].eval(&pt)]
    }
}

/// colorpict: three filter functions, the picture, coordinate expressions.
#[derive(Clone, Debug)]
pub struct PictPat {
    pub pict: Arc<PictData>,
    /// Coordinate expressions (x, y) with transform and real arguments.
    pub f: ModFunc,
    /// Red, green, blue functions; `one_arg[i]`: called with the channel's
    /// value alone (green and blue functions defined with fewer than 3 arguments).
    pub funcs: [Expr; 3],
    pub one_arg: [bool; 3],
}

/// mixpict: foreground/background modifiers and a 3-argument function of the pixel.
#[derive(Clone, Debug)]
pub struct MixPict {
    pub fore: u32,
    pub back: u32,
    pub pict: Arc<PictData>,
    pub f: ModFunc,
    pub func: Expr,
}

use crate::func::{self, RayEnv};
use crate::ray::Ray;
use crate::trace::Tls;
use crate::Renderer;
use glam::DVec3;

impl Renderer {
    /// colorpict (`p_pdata`): multiply the pattern colour by the filtered pixel.
    pub(crate) fn p_pict(&self, p: &PictPat, r: &mut Ray, t: &mut Tls) -> bool {
        let mut xy = [0.0; 2];
        if !func::eval_all(&self.cal, &p.f, r, &mut xy) { t.errors += 1; return false; }
        let col = p.pict.value(xy[0], xy[1]);
        let env = RayEnv::new(&p.f, r);
        let mut c = [0.0; 3];
        for i in 0..3 {
            let v = if p.one_arg[i] { self.cal.eval_fn(&p.funcs[i], &env, &col[i..i + 1]) } else { self.cal.eval_fn(&p.funcs[i], &env, &col) };
            match v {
                Ok(x) if x.is_finite() => c[i] = x,
                _ => { t.errors += 1; return false; }
            }
        }
        r.pcol *= DVec3::from_array(c);
        false
    }

    /// mixpict (`mx_pdata`): blend two modifiers by a function of the pixel.
    pub(crate) fn p_mixpict(&self, p: &MixPict, r: &mut Ray, t: &mut Tls) -> bool {
        let mut xy = [0.0; 2];
        if !func::eval_all(&self.cal, &p.f, r, &mut xy) { t.errors += 1; return false; }
        let col = p.pict.value(xy[0], xy[1]);
        let coef = {
            let env = RayEnv::new(&p.f, r);
            match self.cal.eval_fn(&p.func, &env, &col) {
                Ok(x) if x.is_finite() => x,
                _ => { t.errors += 1; return false; }
            }
        };
        self.raymixture(r, p.fore, p.back, coef, t)
    }
}

/// Number of parameters of function `name` as defined in cal source `text`
/// (Radiance's `fundefined`), `None` if `text` does not define it.
/// Context-qualified definitions (`name`ctx`) are not distinguished.
pub fn def_arity(text: &str, name: &str) -> Option<usize> {
    // strip {comments} (they nest)
    let mut clean = String::with_capacity(text.len());
    let mut depth = 0usize;
    for c in text.chars() {
        match c {
            '{' => depth += 1,
            '}' if depth > 0 => depth -= 1,
            _ if depth == 0 => clean.push(c),
            _ => {}
        }
    }
    let mut found = None;
    for stmt in clean.split(';') {
        let s = stmt.trim_start();
        let id_len = s.find(|c: char| !(c.is_ascii_alphanumeric() || c == '_' || c == '.' || c == '`')).unwrap_or(s.len());
        if id_len == 0 { continue; }
        let id = &s[..id_len];
        let base = id.split('`').next().unwrap_or(id);
        if base != name { continue; }
        let rest = s[id_len..].trim_start();
        if let Some(r) = rest.strip_prefix('(') {
            let Some(close) = r.find(')') else { continue };
            let params = &r[..close];
            let after = r[close + 1..].trim_start();
            if !(after.starts_with(':') || after.starts_with('=')) { continue; }
            let n = if params.trim().is_empty() { 0 } else { params.split(',').count() };
            found = Some(n);
        } else if rest.starts_with(':') || rest.starts_with('=') {
            found = Some(0);
        }
    }
    found
}
