//! Drawing small light sources after the fact (Radiance `srcdraw.c`).
//!
//! With `-ps` > 1 a source smaller than the sample spacing may fall between
//! samples and vanish. Before rendering, every source (not `illum`) whose
//! image polygon is thinner than `-ps` pixels is listed; for each pixel it
//! covers, a shadow ray aimed at the centre of the covered part gives the
//! source's value there. Once a bar of scanlines is filled, the pixel is
//! blended with that value by the covered fraction `w` (if the pixel already
//! holds about that value, within 7%, it is scaled by `w` instead; with `-z`
//! a nearer source also replaces the depth).
//!
//! The shadow rays depend only on geometry, so they are all traced up front
//! (in parallel); the blending is applied inside the sampling walk, bar by
//! bar, exactly where Radiance applies it, since the modified base line also
//! feeds the next bar's interpolation.

use super::sampler::{bigdiff, Samp};
use candela_io::view::{vl, View, ViewType};
use candela_render::ray::{Ray, FTINY, SHADOW};
use candela_render::source::{SDISTANT, SFLAT, SSPOT};
use candela_render::Renderer;
use glam::DVec3;

type P2 = [f64; 2];

#[derive(Clone, Copy, PartialEq)]
enum Clip {
    Above,
    Below,
    Right,
    Left,
}

fn inregion(p: &P2, cv: f64, crit: Clip) -> bool {
    match crit {
        Clip::Above => p[1] < cv,
        Clip::Below => p[1] >= cv,
        Clip::Right => p[0] < cv,
        Clip::Left => p[0] >= cv,
    }
}

fn clipregion(a: &P2, b: &P2, cv: f64, crit: Clip) -> P2 {
    match crit {
        Clip::Above | Clip::Below => [a[0] + (cv - a[1]) / (b[1] - a[1]) * (b[0] - a[0]), cv],
        Clip::Right | Clip::Left => [cv, a[1] + (cv - a[0]) / (b[0] - a[0]) * (b[1] - a[1])],
    }
}

/// Clip a polygon to a half plane (Sutherland–Hodgman step).
fn hp_clip_poly(vl: &[P2], cv: f64, crit: Clip) -> Vec<P2> {
    let mut out = Vec::with_capacity(vl.len() + 2);
    let Some(mut s) = vl.last().copied() else { return out };
    for p in vl {
        if inregion(p, cv, crit) {
            if !inregion(&s, cv, crit) {
                out.push(clipregion(&s, p, cv, crit));
            }
            out.push(*p);
        } else if inregion(&s, cv, crit) {
            out.push(clipregion(&s, p, cv, crit));
        }
        s = *p;
    }
    out
}

/// Clip a polygon to the box `[xl,xr) × [yb,ya)`.
fn box_clip_poly(vl: &[P2], xl: f64, xr: f64, yb: f64, ya: f64) -> Vec<P2> {
    let t = hp_clip_poly(vl, yb, Clip::Below);
    let t = hp_clip_poly(&t, ya, Clip::Above);
    let t = hp_clip_poly(&t, xl, Clip::Left);
    hp_clip_poly(&t, xr, Clip::Right)
}

/// Square of the polygon's minimum width (`minw2`), y scaled by `ar2`.
fn minw2(vl: &[P2], ar2: f64) -> f64 {
    let nv = vl.len();
    let mut w2min = candela_render::ray::FHUGE;
    let mut p0 = vl[nv - 1];
    for i in 0..nv {
        let p1 = vl[i];
        let d2 = (p1[0] - p0[0]) * (p1[0] - p0[0]) + (p1[1] - p0[1]) * (p1[1] - p0[1]) * ar2;
        let mut w2max: f64 = 0.0;
        for j in 1..nv.saturating_sub(1) {
            let p2 = vl[(i + j) % nv];
            let w = (p1[0] - p0[0]) * (p2[1] - p0[1]) - (p1[1] - p0[1]) * (p2[0] - p0[0]);
            let w2 = w * w * ar2 / d2;
            if w2 > w2max {
                w2max = w2;
            }
        }
        if w2max < w2min {
            w2min = w2max;
        }
        p0 = p1;
    }
    w2min
}

fn convex_center(vl: &[P2]) -> P2 {
    let n = vl.len() as f64;
    let (mut x, mut y) = (0.0, 0.0);
    for p in vl {
        x += p[0];
        y += p[1];
    }
    [x / n, y / n]
}

fn poly_area(vl: &[P2]) -> f64 {
    if vl.len() < 3 {
        return 0.0;
    }
    let mut a = 0.0;
    let mut v0 = [vl[1][0] - vl[0][0], vl[1][1] - vl[0][1]];
    for p in &vl[2..] {
        let v1 = [p[0] - vl[0][0], p[1] - vl[0][1]];
        a += v0[0] * v1[1] - v0[1] * v1[0];
        v0 = v1;
    }
    a * if a >= 0.0 { 0.5 } else { -0.5 }
}

/// Drop vertices whose removal does not shrink the area (`convex_hull`).
fn convex_hull(vl: &[P2]) -> Vec<P2> {
    let mut vlo = vl.to_vec();
    let mut voa = poly_area(&vlo);
    let mut i = 0;
    while i < vlo.len() {
        let mut vlt = vlo.clone();
        vlt.remove(i);
        let vta = poly_area(&vlt);
        if vta >= voa {
            voa = vta;
            vlo = vlt;
            // re-examine the vertex now at i (Radiance's i--)
            continue;
        }
        i += 1;
    }
    vlo
}

const CUBEORD: [[u8; 6]; 8] = [
    [1, 3, 2, 6, 4, 5],
    [0, 4, 5, 7, 3, 2],
    [0, 1, 3, 7, 6, 4],
    [0, 1, 5, 7, 6, 2],
    [0, 2, 6, 7, 5, 1],
    [0, 4, 6, 7, 3, 1],
    [0, 2, 3, 7, 5, 4],
    [1, 5, 4, 6, 2, 3],
];

fn image_point(view: &View, p: DVec3) -> Option<P2> {
    match view.loc(&p.to_array()) {
        Some((ip, f)) if f == vl::GOOD => Some([ip[0], ip[1]]),
        _ => None,
    }
}

/// The image polygon of source `sn` (`sourcepoly`), `None` if it has none.
fn sourcepoly(rd: &Renderer, view: &View, sn: usize) -> Option<Vec<P2>> {
    let s = &rd.sources.list[sn];
    let vp = DVec3::from_array(view.vp);
    let [su, sv, sw] = s.ss;
    if s.flags & (SDISTANT | SFLAT) != 0 {
        if s.flags & SDISTANT != 0
            && (view.vtype == ViewType::Parallel || s.srad >= 0.05) {
                return None;
            }
        if s.flags & SFLAT != 0 && (s.sloc - vp).dot(s.snorm) >= 0.0 {
            return None;
        }
        let mut out = Vec::with_capacity(4);
        for j in 0..4 {
            let mut ap = s.sloc;
            ap += if j == 1 || j == 2 { su } else { -su };
            ap += if j == 2 || j == 3 { sv } else { -sv };
            if s.flags & SDISTANT != 0 {
                ap = ap * (1.0 + view.vfore) + vp;
            }
            out.push(image_point(view, ap)?);
        }
        return Some(out);
    }
    let ap = s.sloc - vp;
    let dir = (ap.dot(su) > 0.0) as usize | ((ap.dot(sv) > 0.0) as usize) << 1 | ((ap.dot(sw) > 0.0) as usize) << 2;
    let mut pt = Vec::with_capacity(6);
    for &c in &CUBEORD[dir] {
        let mut ap = s.sloc;
        ap += if c & 1 != 0 { su } else { -su };
        ap += if c & 2 != 0 { sv } else { -sv };
        ap += if c & 4 != 0 { sw } else { -sw };
        pt.push(image_point(view, ap)?);
    }
    Some(convex_hull(&pt))
}

/// One pixel a small source covers, with the traced source value.
#[derive(Clone, Copy, Debug)]
pub struct Cover {
    /// Source number (application order).
    pub sn: usize,
    /// Pixel column.
    pub x: i32,
    /// Covered fraction of the pixel.
    pub w: f64,
    /// Source value in the output primaries.
    pub col: [f32; 3],
    /// Unmirrored distance of the shadow ray (`rxt`), for `-z`.
    pub rxt: f64,
}

/// The covered pixels of all small sources, by image row.
pub struct SourceDraw {
    /// `rows[y]`: covers in row `y`, ordered by source then column.
    pub rows: Vec<Vec<Cover>>,
    /// Shadow rays traced.
    pub nrays: u64,
}

impl SourceDraw {
    /// `init_drawsources` plus all the shadow rays `drawsources` would trace.
    /// `conv` converts a traced RGB value to the output primaries.
    pub fn prepare(rd: &Renderer, view: &View, hres: usize, vres: usize, psample: i32, conv: &(dyn Fn(DVec3) -> [f32; 3] + Sync)) -> SourceDraw {
        let mut polys: Vec<(usize, Vec<P2>)> = Vec::new();
        for sn in 0..rd.sources.list.len() {
            let s = &rd.sources.list[sn];
            if matches!(rd.mods.get(s.mat).map(|m| m.otype), Some(candela_scene::ObjType::Illum)) {
                continue;
            }
            let Some(sp) = sourcepoly(rd, view, sn) else { continue };
            let sp = box_clip_poly(&sp, 0.0, 1.0, 0.0, 1.0);
            if sp.len() < 3 {
                continue;
            }
            if minw2(&sp, view.vn2 / view.hn2) > (psample as f64 * psample as f64) / hres as f64 / hres as f64 {
                continue;
            }
            polys.push((sn, sp));
        }
        // pixel jobs: (sn, x, y, w, cxy)
        let mut jobs: Vec<(usize, i32, i32, f64, P2)> = Vec::new();
        let (hf, vf) = (hres as f64, vres as f64);
        for (sn, sp) in &polys {
            let (mut xmin, mut xmax, mut ymin, mut ymax) = (hres as i32, 0i32, vres as i32, 0i32);
            for p in sp {
                if xmin as f64 / hf > p[0] {
                    xmin = (p[0] * hf + FTINY) as i32;
                }
                if (xmax as f64) / hf < p[0] {
                    xmax = (p[0] * hf - FTINY) as i32;
                }
                if ymin as f64 / vf > p[1] {
                    ymin = (p[1] * vf + FTINY) as i32;
                }
                if (ymax as f64) / vf < p[1] {
                    ymax = (p[1] * vf - FTINY) as i32;
                }
            }
            for y in ymin.max(0)..=ymax.min(vres as i32 - 1) {
                for x in xmin.max(0)..=xmax.min(hres as i32 - 1) {
                    let pp = box_clip_poly(sp, x as f64 / hf, (x as f64 + 1.0) / hf, y as f64 / vf, (y as f64 + 1.0) / vf);
                    if pp.is_empty() {
                        continue;
                    }
                    let w = poly_area(&pp) * hf * vf;
                    if w <= 0.0 {
                        continue; // degenerate touch along a pixel border
                    }
                    jobs.push((*sn, x, y, w, convex_center(&pp)));
                }
            }
        }
        let nrays = jobs.len() as u64;
        let results = trace_jobs(rd, view, &jobs, conv);
        let mut rows: Vec<Vec<Cover>> = vec![Vec::new(); vres];
        for (j, r) in jobs.iter().zip(results) {
            if let Some((col, rxt)) = r {
                rows[j.2 as usize].push(Cover { sn: j.0, x: j.1, w: j.3, col, rxt });
            }
        }
        for r in rows.iter_mut() {
            r.sort_by_key(|c| (c.sn, c.x));
        }
        SourceDraw { rows, nrays }
    }

    /// True if no source needs drawing.
    pub fn is_empty(&self) -> bool {
        self.rows.iter().all(|r| r.is_empty())
    }

    /// `drawsources` on a finished bar: rows `y0..y0+ysiz` (bar index 0 = `y0`).
    pub fn apply(&self, bar: &mut [Vec<Samp>], y0: i32, ysiz: i32, use_z: bool) {
        for y in y0..y0 + ysiz {
            let Some(covers) = self.rows.get(y as usize) else { continue };
            let row = &mut bar[(y - y0) as usize];
            for c in covers {
                let Some(pp) = row.get_mut(c.x as usize) else { continue };
                if use_z && c.rxt < 0.99 * pp.z as f64 {
                    pp.z = c.rxt as f32;
                } else if !bigdiff(&c.col, &pp.c, 0.07) {
                    for k in 0..3 {
                        pp.c[k] = (pp.c[k] as f64 * c.w) as f32;
                    }
                    continue;
                }
                for k in 0..3 {
                    let a = (c.col[k] as f64 * c.w) as f32;
                    let b = (pp.c[k] as f64 * (1.0 - c.w)) as f32;
                    pp.c[k] = b + a;
                }
            }
        }
    }
}

/// Trace the shadow rays of `jobs` on `rd.threads` threads.
fn trace_jobs(rd: &Renderer, view: &View, jobs: &[(usize, i32, i32, f64, P2)], conv: &(dyn Fn(DVec3) -> [f32; 3] + Sync)) -> Vec<Option<([f32; 3], f64)>> {
    let mut out = vec![None; jobs.len()];
    if jobs.is_empty() {
        return out;
    }
    let nt = rd.threads.clamp(1, 64).min(jobs.len());
    let per = jobs.len().div_ceil(nt);
    std::thread::scope(|s| {
        for (jc, oc) in jobs.chunks(per).zip(out.chunks_mut(per)) {
            s.spawn(move || {
                let mut t = candela_render::trace::Tls::new(rd.sources.list.len());
                for (j, o) in jc.iter().zip(oc.iter_mut()) {
                    *o = shadow_value(rd, view, j, &mut t, conv);
                }
            });
        }
    });
    out
}

fn shadow_value(rd: &Renderer, view: &View, j: &(usize, i32, i32, f64, P2), t: &mut candela_render::trace::Tls, conv: &(dyn Fn(DVec3) -> [f32; 3] + Sync)) -> Option<([f32; 3], f64)> {
    let (sn, x, y, _, cxy) = *j;
    let (org, dir, rmax) = view.ray(cxy[0], cxy[1])?;
    let (org, dir) = (DVec3::from_array(org), DVec3::from_array(dir));
    let s = &rd.sources.list[sn];
    if s.flags & SSPOT != 0 {
        if let Some(sp) = &s.spot {
            let out = if s.flags & SDISTANT != 0 {
                let vd = sp.aim - org;
                let d = dir.dot(vd);
                std::f64::consts::PI * (vd.dot(vd) - d * d) > sp.siz
            } else {
                sp.siz < 2.0 * std::f64::consts::PI * (1.0 + sp.aim.dot(dir))
            };
            if out {
                return None;
            }
        }
    }
    let p = &rd.params;
    let mut r = Ray::primary(org, dir, DVec3::from_array(p.me), DVec3::from_array(p.ma), p.mg);
    r.rtype = SHADOW;
    r.crtype = SHADOW;
    r.rsrc = sn as i32;
    r.rmax = rmax;
    t.rng = candela_render::rng::Rng::for_ray(p.seed ^ 0x5bd1_e995_1234_5678, ((y as u64) << 32) | x as u64 | (1 << 63));
    rd.rayvalue(&mut r, t);
    let v = r.rcol;
    if !(v.x.is_finite() && v.y.is_finite() && v.z.is_finite()) || v.max_element() <= FTINY {
        return None;
    }
    Some((conv(v), r.rxt))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clip_and_area() {
        let sq = vec![[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]];
        let c = box_clip_poly(&sq, 0.5, 1.0, 0.5, 1.5);
        assert!((poly_area(&c) - 0.5).abs() < 1e-12);
        assert!((minw2(&sq, 1.0) - 4.0).abs() < 1e-12);
        let cc = convex_center(&sq);
        assert_eq!(cc, [1.0, 1.0]);
    }

    #[test]
    fn hull_drops_inner_points() {
        let p = vec![[0.0, 0.0], [1.0, 0.0], [0.5, 0.1], [1.0, 1.0], [0.0, 1.0]];
        let h = convex_hull(&p);
        assert_eq!(h.len(), 4);
        assert!((poly_area(&h) - 1.0).abs() < 1e-12);
    }
}
