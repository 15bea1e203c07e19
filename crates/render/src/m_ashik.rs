//! ashik2 (`ashikhmin.c`): the Ashikhmin-Shirley anisotropic Phong model
//! with Schlick's Fresnel approximation, oriented like plastic2.

use crate::color::{bright, intens, Color, BLACK};
use crate::func::ModFunc;
use crate::m_aniso::{hit_flat, n_spec_samples, orient_frame};
use crate::ray::*;
use crate::trace::Tls;
use crate::Renderer;
use glam::DVec3;
use std::f64::consts::PI;

const MAXITER: usize = 10;
const SPA_REFL: u32 = 1;
const SPA_FLAT: u32 = 2;
const SPA_RBLT: u32 = 8;

/// Compiled ashik2 arguments.
#[derive(Clone, Debug)]
pub struct AshikMat {
    /// Diffuse colour.
    pub color: Color,
    /// Specular colour.
    pub scolor: Color,
    /// Phong exponent along the orientation vector.
    pub upow: f64,
    /// Phong exponent across it.
    pub vpow: f64,
    /// Orientation expressions (ux uy uz).
    pub f: ModFunc,
}

#[inline]
fn schlick(d: f64) -> f64 {
    let p = 1.0 - d;
    p * p * p * p * p
}

struct AshikDat {
    specfl: u32,
    mcolor: Color,
    scolor: Color,
    u: DVec3,
    v: DVec3,
    up: f64,
    vp: f64,
    pnorm: DVec3,
    pdot: f64,
    rdir: DVec3,
}

fn dirashik(np: &AshikDat, ldir: DVec3, omega: f64) -> Color {
    let ldot = np.pnorm.dot(ldir);
    if ldot <= FTINY { return BLACK; }
    let mut c = np.mcolor * (ldot * omega * (1.0 / PI) * (1.0 - schlick(ldot)));
    if np.specfl & SPA_REFL == 0 { return c; }
    let h = ldir - np.rdir;
    let l = h.length();
    let h = if l > 0.0 { h / l } else { h };
    let d1 = np.u.dot(h);
    let d1 = d1 * d1 * np.up;
    let d2 = np.v.dot(h);
    let d2 = d2 * d2 * np.vp;
    let dn = np.pnorm.dot(h);
    let mut d = dn.powf((d1 + d2) / (1.0 - dn * dn));
    d *= ((np.up + 1.0) * (np.vp + 1.0)).sqrt();
    d /= 8.0 * PI * ldir.dot(h) * ldot.max(np.pdot);
    if d > FTINY { c += np.scolor * (d * ldot * omega); }
    c
}

/// Shade a ray hitting ashik2 (`m_ashikhmin`).
pub fn m_ashik(rd: &Renderer, omod: u32, m: &AshikMat, r: &mut Ray, t: &mut Tls) -> bool {
    if r.crtype & SHADOW != 0 { return true; }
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
    let (pnorm, mut pdot) = r.normal();
    if pdot < 0.001 { pdot = 0.001; }
    let mut nd = AshikDat { specfl: 0, mcolor: m.color * r.pcol, scolor: m.scolor, u: DVec3::ZERO, v: DVec3::ZERO,
        up: m.upow, vp: m.vpow, pnorm, pdot, rdir: r.dir };
    if intens(nd.scolor) > FTINY {
        nd.specfl |= SPA_REFL;
        if rd.params.st >= bright(nd.scolor) - FTINY { nd.specfl |= SPA_RBLT; }
        let fres = schlick(nd.pdot);
        nd.scolor += (DVec3::ONE - nd.scolor) * fres;
    }
    if hit_flat(r) { nd.specfl |= SPA_FLAT; }
    let (u, v, punted) = orient_frame(rd, &m.f, r, nd.pnorm, true);
    nd.u = u;
    nd.v = v;
    if punted {
        if (nd.up - nd.vp).abs() > 0.1 { t.errors += 1; }
        let p = 2.0 / (1.0 / (nd.up + 1e-5) + 1.0 / (nd.vp + 1e-5));
        nd.up = p;
        nd.vp = p;
    }
    if nd.specfl & (SPA_REFL | SPA_RBLT) == SPA_REFL { ashiksamp(rd, &nd, r, t); }
    if intens(nd.mcolor) > FTINY {
        let mut a = nd.mcolor;
        if nd.specfl & SPA_RBLT != 0 { a += nd.scolor; }
        let a = rd.multambient(a, r, nd.pnorm, t);
        r.rcol += a;
    }
    rd.direct(r, &mut |ldir, omega| dirashik(&nd, ldir, omega), t);
    true
}

fn ashiksamp(rd: &Renderer, np: &AshikDat, r: &mut Ray, t: &mut Tls) {
    let Some(mut sr) = rd.child(r, RSPECULAR, Some(np.scolor), t) else { return };
    let nstarget = n_spec_samples(rd, r, &mut sr);
    let maxiter = MAXITER * nstarget;
    let (mut nstaken, mut ntrials) = (0usize, 0usize);
    while nstaken < nstarget && ntrials < maxiter {
        ntrials += 1;
        let phi = 2.0 * PI * t.rand();
        let rv1 = t.rand();
        let mut cosph = (np.vp + 1.0).sqrt() * phi.cos();
        let mut sinph = (np.up + 1.0).sqrt() * phi.sin();
        let d = 1.0 / (cosph * cosph + sinph * sinph).sqrt();
        cosph *= d;
        sinph *= d;
        let costh = rv1.powf(1.0 / (np.up * cosph * cosph + np.vp * sinph * sinph + 1.0));
        if costh <= FTINY { continue; }
        let sinth = (1.0 - costh * costh).sqrt();
        let h = np.u * (cosph * sinth) + np.v * (sinph * sinth) + np.pnorm * costh;
        if nstaken > 0 { sr.clear(); }
        let dd = -2.0 * h.dot(r.dir);
        let dir = r.dir + h * dd;
        if dir.dot(r.ron) <= FTINY { continue; }
        sr.dir = dir.normalize();
        rd.rayvalue(&mut sr, t);
        r.rcol += sr.rcol * sr.coef;
        nstaken += 1;
    }
}
