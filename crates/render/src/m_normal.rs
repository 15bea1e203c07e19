//! plastic, metal and trans (`normal.c`): Radiance's isotropic Gaussian model
//! with Fresnel approximation, pure specular rays, sampled glossy rays, the
//! ambient calculation and direct lighting through `dirnorm`.

use crate::color::{intens, Color, BLACK};
use crate::modifiers::NormalMat;
use crate::ray::*;
use crate::trace::Tls;
use crate::Renderer;
use glam::DVec3;
use std::f64::consts::PI;

const FRESTHRESH: f64 = 0.017999;
const MAXITER: usize = 10;

#[inline]
fn fresne(ci: f64) -> f64 { (-5.85 * ci).exp() - 0.00287989916 }

pub const SP_REFL: u32 = 1;
pub const SP_TRAN: u32 = 2;
pub const SP_PURE: u32 = 4;
pub const SP_FLAT: u32 = 8;
pub const SP_RBLT: u32 = 16;
pub const SP_TBLT: u32 = 32;

/// Shading data shared with `dirnorm` (Radiance's NORMDAT).
pub struct NormDat {
    pub mcolor: Color,
    pub scolor: Color,
    pub specfl: u32,
    pub alpha2: f64,
    pub rdiff: f64,
    pub rspec: f64,
    pub trans: f64,
    pub tdiff: f64,
    pub tspec: f64,
    pub pnorm: DVec3,
    pub pdot: f64,
    pub prdir: DVec3,
    pub rdir: DVec3,
}

/// Direct-light coefficient for source direction `ldir` of solid angle `omega`.
pub fn dirnorm(np: &NormDat, ldir: DVec3, omega: f64, dj: f64) -> Color {
    let mut cval = BLACK;
    let ldot = np.pnorm.dot(ldir);
    if if ldot < 0.0 { np.trans <= FTINY } else { np.trans >= 1.0 - FTINY } { return cval; }
    let mut lrdiff = np.rdiff;
    let mut ltdiff = np.tdiff;
    if np.specfl & SP_PURE != 0 && np.rspec >= FRESTHRESH && (lrdiff > FTINY || ltdiff > FTINY) {
        let d = 1.0 - fresne(ldot.abs());
        lrdiff *= d;
        ltdiff *= d;
    }
    if ldot > FTINY && lrdiff > FTINY {
        cval += np.mcolor * (ldot * omega * lrdiff / PI);
    }
    if ldot < -FTINY && ltdiff > FTINY {
        cval += np.mcolor * (-ldot * omega * ltdiff / PI);
    }
    if ldot > FTINY && (np.specfl & (SP_REFL | SP_PURE)) == SP_REFL {
        let mut dtmp = np.alpha2;
        if np.specfl & SP_FLAT != 0 { dtmp += (1.0 - dj) * omega * (0.25 / PI); }
        let v = ldir - np.rdir;
        let mut d2 = v.dot(np.pnorm);
        d2 *= d2;
        let d3 = v.dot(v);
        let d4 = (d3 - d2) / d2;
        let d = (-d4 / dtmp).exp() * d3 / (PI * d2 * d2 * dtmp);
        if d > FTINY { cval += np.scolor * (d * ldot * omega); }
    }
    if ldot < -FTINY && (np.specfl & (SP_TRAN | SP_PURE)) == SP_TRAN {
        let dtmp = np.alpha2 + omega / PI;
        let d = ((2.0 * np.prdir.dot(ldir) - 2.0) / dtmp).exp() / (PI * dtmp);
        if d > FTINY { cval += np.mcolor * (d * np.tspec * omega * (-ldot / np.pdot).sqrt()); }
    }
    cval
}

/// Material entry point. `omod` is the material's own modifier chain (patterns).
pub fn m_normal(rd: &Renderer, omod: u32, m: &NormalMat, r: &mut Ray, t: &mut Tls) -> bool {
    let is_trans = m.trans.is_some();
    if r.crtype & SHADOW != 0 && !is_trans { return true; }
    if r.rod < 0.0 {
        if !rd.params.backvis {
            rd.raytrans(r, t);
            return true;
        }
        rd.raytexture(r, omod, t);
        r.flip();
    } else {
        rd.raytexture(r, omod, t);
    }
    shade_normal(rd, m.color, m.spec, m.rough, m.metal, m.trans, r, t);
    true
}

/// The Lambertian stand-in for `-i`/`-I` (plastic of reflectance π, no pattern).
pub fn lambertian(rd: &Renderer, r: &mut Ray, t: &mut Tls) {
    if r.crtype & SHADOW != 0 { return; }
    if r.rod < 0.0 { r.flip(); }
    shade_normal(rd, DVec3::splat(PI), 0.0, 0.0, false, None, r, t);
}

#[allow(clippy::too_many_arguments)]
fn shade_normal(rd: &Renderer, color: Color, spec: f64, rough: f64, metal: bool, trans: Option<(f64, f64)>,
    r: &mut Ray, t: &mut Tls) {
    let mut nd = NormDat { mcolor: color, scolor: BLACK, specfl: 0, alpha2: rough * rough, rdiff: 0.0,
        rspec: spec, trans: 0.0, tdiff: 0.0, tspec: 0.0, pnorm: r.ron, pdot: r.rod, prdir: r.dir, rdir: r.dir };
    if nd.alpha2 <= FTINY { nd.specfl |= SP_PURE; }
    let hastexture = r.pert.dot(r.pert) > FTINY * FTINY;
    if hastexture {
        let (n, d) = r.normal();
        nd.pnorm = n;
        nd.pdot = d;
    }
    let smoothed = r.hit.as_ref().map(|h| h.smooth_normal.is_some()).unwrap_or(false);
    let flat = r.hit.as_ref().map(|h| matches!(h.kind, candela_geom::SurfKind::Polygon | candela_geom::SurfKind::Ring)).unwrap_or(false);
    if !hastexture && flat { nd.specfl |= SP_FLAT; }
    if nd.pdot < 0.001 { nd.pdot = 0.001; }
    nd.mcolor *= r.pcol;
    let mut fest = 0.0;
    if nd.specfl & SP_PURE != 0 && nd.rspec >= FRESTHRESH {
        fest = fresne(nd.pdot);
        nd.rspec += fest * (1.0 - nd.rspec);
    }
    if let Some((tr, ts)) = trans {
        nd.trans = tr * (1.0 - nd.rspec);
        nd.tspec = nd.trans * ts;
        nd.tdiff = nd.trans - nd.tspec;
        if nd.tspec > FTINY {
            nd.specfl |= SP_TRAN;
            if nd.specfl & SP_PURE == 0 && rd.params.st >= nd.tspec - FTINY { nd.specfl |= SP_TBLT; }
            if !hastexture || r.crtype & (SHADOW | AMBIENT) != 0 || smoothed {
                nd.prdir = r.dir;
            } else {
                let p = r.dir - r.pert;
                nd.prdir = if p.dot(r.ron) < -FTINY { p.normalize() } else { r.dir };
            }
        }
    }
    nd.rdiff = 1.0 - nd.trans - nd.rspec;
    // pure specular transmission
    if (nd.specfl & (SP_TRAN | SP_PURE | SP_TBLT)) == (SP_TRAN | SP_PURE) {
        let coef = nd.mcolor * nd.tspec;
        if let Some(mut lr) = rd.child(r, TRANS, Some(coef), t) {
            lr.dir = nd.prdir;
            rd.rayvalue(&mut lr, t);
            r.rcol += lr.rcol * lr.coef;
            if nd.tspec >= 1.0 - FTINY {
                r.mcol = lr.mcol * lr.coef;
                r.rmt = r.rot + lr.rmt;
                r.rxt = r.rot + lr.rxt;
            } else if nd.tspec > nd.tdiff + nd.rdiff {
                r.rxt = r.rot + lr.distance();
            }
        }
    }
    if r.crtype & SHADOW != 0 { return; }
    if nd.rspec > FTINY {
        nd.specfl |= SP_REFL;
        if !metal {
            nd.scolor = DVec3::splat(nd.rspec);
        } else if fest > FTINY {
            let d = spec * (1.0 - fest);
            nd.scolor = DVec3::splat(fest) + nd.mcolor * d;
        } else {
            nd.scolor = nd.mcolor * nd.rspec;
        }
        if nd.specfl & SP_PURE == 0 && rd.params.st >= nd.rspec - FTINY { nd.specfl |= SP_RBLT; }
    }
    // pure specular reflection
    if (nd.specfl & (SP_REFL | SP_PURE | SP_RBLT)) == (SP_REFL | SP_PURE) {
        if let Some(mut lr) = rd.child(r, REFLECTED, Some(nd.scolor), t) {
            let mut d = r.dir + nd.pnorm * (2.0 * nd.pdot);
            if hastexture && d.dot(r.ron) <= FTINY { d = r.dir + r.ron * (2.0 * r.rod); }
            lr.dir = d.normalize();
            rd.rayvalue(&mut lr, t);
            let c = lr.rcol * lr.coef;
            r.mcol = c;
            r.rcol += c;
            r.rmt = r.rot;
            if nd.specfl & SP_FLAT != 0 && r.crtype & AMBIENT != 0 { r.rmt += lr.distance(); }
        }
    }
    if nd.specfl & SP_PURE != 0 && nd.rdiff <= FTINY && nd.tdiff <= FTINY { return; }
    if nd.specfl & SP_PURE == 0 { gaussamp(rd, &nd, r, t); }
    if nd.rdiff > FTINY {
        let mut a = nd.mcolor * nd.rdiff;
        if nd.specfl & SP_RBLT != 0 { a += nd.scolor; }
        let a = rd.multambient(a, r, nd.pnorm, t);
        r.rcol += a;
    }
    if nd.tdiff > FTINY {
        let a = if nd.specfl & SP_TBLT != 0 { nd.mcolor * nd.trans } else { nd.mcolor * nd.tdiff };
        let a = rd.multambient(a, r, -nd.pnorm, t);
        r.rcol += a;
    }
    let dj = rd.params.dj;
    rd.direct(r, &mut |ldir, omega| dirnorm(&nd, ldir, omega, dj), t);
}

/// A unit vector perpendicular to unit `v`, randomly oriented (`getperpendicular`).
pub fn perpendicular(v: DVec3, t: &mut Tls) -> DVec3 {
    let mut v1 = DVec3::new(0.5 - t.rand(), 0.5 - t.rand(), 0.5 - t.rand());
    let ord: [usize; 3] = match t.rng.below(6) { 0 => [0, 1, 2], 1 => [0, 2, 1], 2 => [1, 0, 2], 3 => [1, 2, 0], 4 => [2, 0, 1], _ => [2, 1, 0] };
    let mut i = 3;
    while i > 0 {
        i -= 1;
        if v[ord[i]] > -0.6 && v[ord[i]] < 0.6 {
            v1[ord[i]] = 1.0;
            let p = v1.cross(v);
            let l = p.length();
            return if l > 0.0 { p / l } else { v.any_orthonormal_vector() };
        }
    }
    v.any_orthonormal_vector()
}

/// Sample the Gaussian specular lobes (`gaussamp`).
fn gaussamp(rd: &Renderer, np: &NormDat, r: &mut Ray, t: &mut Tls) {
    let refl = (np.specfl & (SP_REFL | SP_RBLT)) == SP_REFL;
    let tran = (np.specfl & (SP_TRAN | SP_TBLT)) == SP_TRAN;
    if !refl && !tran { return; }
    let u = perpendicular(np.pnorm, t);
    let v = np.pnorm.cross(u);
    let ss = rd.params.ss;
    let lw = rd.params.lw;
    if refl {
        if let Some(mut sr) = rd.child(r, RSPECULAR, Some(np.scolor), t) {
            let mut nstarget = 1usize;
            if ss > 1.5 {
                nstarget = (ss * r.weight + 0.5) as usize;
                if sr.weight <= lw * nstarget as f64 { nstarget = (sr.weight / lw) as usize; }
                if nstarget > 1 {
                    let d = 1.0 / nstarget as f64;
                    sr.coef *= d;
                    sr.weight *= d;
                } else { nstarget = 1; }
            }
            let mut scol = BLACK;
            let maxiter = MAXITER * nstarget;
            let (mut nstaken, mut ntrials) = (0, 0);
            while nstaken < nstarget && ntrials < maxiter {
                ntrials += 1;
                let phi = 2.0 * PI * t.rand();
                let (sinp, cosp) = phi.sin_cos();
                let mut rv1 = t.rand();
                if (0.0..1.0).contains(&ss) { rv1 = 1.0 - ss * rv1; }
                let d = if rv1 <= FTINY { 1.0 } else { (np.alpha2 * -rv1.ln()).sqrt() };
                let h = np.pnorm + (u * cosp + v * sinp) * d;
                let dd = -2.0 * h.dot(r.dir) / (1.0 + d * d);
                let dir = r.dir + h * dd;
                let dn = dir.dot(r.ron);
                if dn <= FTINY { continue; }
                sr.dir = dir.normalize();
                if nstarget > 1 {
                    if nstaken > 0 { sr.clear(); }
                    rd.rayvalue(&mut sr, t);
                    let w = 2.0 / (1.0 + r.rod / dn);
                    scol += sr.rcol * w;
                } else {
                    rd.rayvalue(&mut sr, t);
                    r.rcol += sr.rcol * sr.coef;
                }
                nstaken += 1;
            }
            if nstarget > 1 {
                r.rcol += scol * sr.coef * (nstarget as f64 / ntrials as f64);
            }
        }
    }
    if tran {
        let coef = np.mcolor * np.tspec;
        if let Some(mut sr) = rd.child(r, TSPECULAR, Some(coef), t) {
            let mut nstarget = 1usize;
            if ss > 1.5 {
                nstarget = (ss * r.weight + 0.5) as usize;
                if sr.weight <= lw * nstarget as f64 { nstarget = (sr.weight / lw) as usize; }
                if nstarget > 1 {
                    let d = 1.0 / nstarget as f64;
                    sr.coef *= d;
                    sr.weight *= d;
                } else { nstarget = 1; }
            }
            let maxiter = MAXITER * nstarget;
            let (mut nstaken, mut ntrials) = (0, 0);
            while nstaken < nstarget && ntrials < maxiter {
                ntrials += 1;
                let phi = 2.0 * PI * t.rand();
                let (sinp, cosp) = phi.sin_cos();
                let mut rv1 = t.rand();
                if (0.0..1.0).contains(&ss) { rv1 = 1.0 - ss * rv1; }
                let d = if rv1 <= FTINY { 1.0 } else { (np.alpha2 * -rv1.ln()).sqrt() };
                let dir = np.prdir + (u * cosp + v * sinp) * d;
                if dir.dot(r.ron) >= -FTINY { continue; }
                sr.dir = dir.normalize();
                if nstaken > 0 { sr.clear(); }
                rd.rayvalue(&mut sr, t);
                r.rcol += sr.rcol * sr.coef;
                nstaken += 1;
            }
        }
    }
    let _ = intens;
}
