//! Materials with BRDFs given by functions or data (`m_brdf.c`): plasfunc,
//! metfunc, transfunc, plasdata, metdata, transdata (`m_brdf2`) and the
//! general BRTDfunc (`m_brdf`). The BRDF is used for the direct component;
//! functions see the extra variables NxP NyP NzP (perturbed normal), RdotP
//! (perturbed dot product) and CrP CgP CbP (material colour with patterns).

use crate::color::{bright, intens, Color, BLACK};
use crate::func::{ModFunc, RayEnv};
use crate::modifiers::Data;
use crate::ray::*;
use crate::trace::Tls;
use crate::Renderer;
use candela_cal::{Env, Expr};
use candela_scene::Xform;
use glam::DVec3;
use std::f64::consts::PI;

/// plasfunc, metfunc, transfunc and their *data counterparts.
#[derive(Clone, Debug)]
pub struct Brdf2Mat {
    /// Material colour.
    pub color: Color,
    /// Specular reflectance.
    pub spec: f64,
    /// transfunc/transdata: (transmissivity, transmitted specular fraction).
    pub trans: Option<(f64, f64)>,
    /// metfunc/metdata: the reflected BRDF is modified by the material colour.
    pub metal: bool,
    /// The BRDF function (4 arguments: light direction and solid angle; 5 for
    /// the data types: the interpolated value first).
    pub func: Expr,
    /// *data types: the data array and its coordinate functions (4 arguments each).
    pub data: Option<(Data, Vec<Expr>)>,
    /// Transform and real arguments (no expressions).
    pub f: ModFunc,
}

/// BRTDfunc.
#[derive(Clone, Debug)]
pub struct BrtdMat {
    /// Diffuse reflectance, front and back.
    pub rdf: [Color; 2],
    /// Diffuse transmittance.
    pub tdf: Color,
    /// Six expressions: specular reflection rgb, specular transmission rgb.
    pub f: ModFunc,
    /// Directional functions per channel (`None` = the constant "0"); `same[i] = j`
    /// means channel `i` repeats channel `j`'s function.
    pub brtd: [Option<Expr>; 3],
    /// See `brtd`.
    pub same: [usize; 3],
    /// The red function is not "0..." (Radiance then always computes direct light).
    pub direct_always: bool,
    /// Radiance's `istransp`: a transmission expression is not "0".
    pub transp: bool,
}

/// Channel values frozen at the hit (so they can be read while the ray is
/// being modified), plus the BRDF variables.
struct FrozenEnv<'a> {
    chans: [f64; 37],
    args: &'a [f64],
}

impl Env for FrozenEnv<'_> {
    fn channel(&self, n: usize) -> f64 { if (1..=37).contains(&n) { self.chans[n - 1] } else { 0.0 } }
    fn arg(&self, n: usize) -> f64 { if n == 0 { self.args.len() as f64 } else { self.args.get(n - 1).copied().unwrap_or(0.0) } }
    fn nargs(&self) -> usize { self.args.len() }
}

fn xv(xf: &Xform, v: DVec3, j: usize) -> f64 {
    (v.x * xf.m[0][j] + v.y * xf.m[1][j] + v.z * xf.m[2][j]) / xf.sca
}

/// Set up the function environment (`setbrdfunc`): channels of `r` plus
/// NxP.. (perturbed normal in function space), RdotP, CrP...
fn brdf_env<'a>(f: &'a ModFunc, r: &Ray, pnorm: DVec3, pdot: f64, mcolor: Color) -> (FrozenEnv<'a>, Xform) {
    let re = RayEnv::new(f, r);
    let mut chans = [0.0; 37];
    for (i, c) in chans.iter_mut().enumerate().take(27) { *c = re.channel(i + 1); }
    for j in 0..3 { chans[27 + j] = xv(&re.xf, pnorm, j); }
    chans[30] = pdot;
    chans[31] = mcolor.x;
    chans[32] = mcolor.y;
    chans[33] = mcolor.z;
    let xf = re.xf;
    (FrozenEnv { chans, args: &f.fargs }, xf)
}

/// What `dirbrdf` needs.
struct BrdfDat<'a> {
    env: FrozenEnv<'a>,
    xf: Xform,
    mcolor: Color,
    rdiff: Color,
    tdiff: Color,
    rspec: f64,
    trans: f64,
    tspec: f64,
    pnorm: DVec3,
}

enum Which<'a> {
    Func(&'a Brdf2Mat),
    Brtd(&'a BrtdMat),
}

fn dirbrdf(rd: &Renderer, np: &BrdfDat, which: &Which, ldir: DVec3, omega: f64, errs: &mut u64) -> Color {
    let ldot = np.pnorm.dot(ldir);
    if (-FTINY..=FTINY).contains(&ldot) { return BLACK; }
    if if ldot < 0.0 { np.trans <= FTINY } else { np.trans >= 1.0 - FTINY } { return BLACK; }
    let mut c = if ldot > 0.0 { np.rdiff * (ldot * omega / PI) } else { np.tdiff * (-ldot * omega / PI) };
    if if ldot > 0.0 { np.rspec <= FTINY } else { np.tspec <= FTINY } { return c; }
    let l = [xv(&np.xf, ldir, 0), xv(&np.xf, ldir, 1), xv(&np.xf, ldir, 2), omega];
    let cal = &rd.cal;
    let res: Result<(Color, f64), ()> = (|| {
        match which {
            Which::Brtd(b) => {
                let mut v = [0.0; 3];
                for i in 0..3 {
                    v[i] = if b.same[i] != i { v[b.same[i]] } else {
                        match &b.brtd[i] {
                            None => 0.0,
                            Some(e) => cal.eval_fn(e, &np.env, &l).map_err(|_| ())?,
                        }
                    };
                }
                let ct = DVec3::from_array(v);
                Ok((ct, bright(ct)))
            }
            Which::Func(m) => {
                let d = match &m.data {
                    None => cal.eval_fn(&m.func, &np.env, &l).map_err(|_| ())?,
                    Some((dp, coords)) => {
                        let mut pt = [0.0; 8];
                        for (i, e) in coords.iter().enumerate().take(8) {
                            pt[i] = cal.eval_fn(e, &np.env, &l).map_err(|_| ())?;
                        }
                        let v = dp.eval(&pt[..coords.len().min(8)]);
                        cal.eval_fn(&m.func, &np.env, &[v, l[0], l[1], l[2], l[3]]).map_err(|_| ())?
                    }
                };
                Ok((DVec3::splat(d), d))
            }
        }
    })();
    let (mut ct, d) = match res {
        Ok(x) if x.1.is_finite() && x.0.is_finite() => x,
        _ => { *errs += 1; return c; }
    };
    if d <= FTINY { return c; }
    if ldot > 0.0 {
        if let Which::Func(m) = which { if m.metal { ct *= np.mcolor; } }
        c += ct * (ldot * omega * np.rspec);
    } else {
        if let Which::Func(m) = which { if m.trans.is_some() { ct *= np.mcolor; } }
        c += ct * (-ldot * omega * np.tspec);
    }
    c
}

/// Shade plasfunc, metfunc, transfunc, plasdata, metdata, transdata (`m_brdf2`).
pub fn m_brdf2(rd: &Renderer, omod: u32, m: &Brdf2Mat, r: &mut Ray, t: &mut Tls) -> bool {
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
    let rspec = m.spec;
    let (trans, tspec, tdiff) = match m.trans {
        Some((tr, ts)) => {
            let trans = tr * (1.0 - rspec);
            let tspec = trans * ts;
            (trans, tspec, trans - tspec)
        }
        None => (0.0, 0.0, 0.0),
    };
    let rdiff = 1.0 - trans - rspec;
    let (pnorm, pdot) = r.normal();
    let mcolor = m.color * r.pcol;
    let (env, xf) = brdf_env(&m.f, r, pnorm, pdot, mcolor);
    let nd = BrdfDat { env, xf, mcolor, rdiff: mcolor * rdiff, tdiff: mcolor * tdiff, rspec, trans, tspec, pnorm };
    if trans < 1.0 - FTINY {
        let a = rd.multambient(mcolor * (1.0 - trans), r, pnorm, t);
        r.rcol += a;
    }
    if trans > FTINY {
        let a = rd.multambient(mcolor * trans, r, -pnorm, t);
        r.rcol += a;
    }
    let which = Which::Func(m);
    let mut errs = 0u64;
    rd.direct(r, &mut |ldir, omega| dirbrdf(rd, &nd, &which, ldir, omega, &mut errs), t);
    t.errors += errs;
    true
}

/// Shade BRTDfunc (`m_brdf`).
pub fn m_brtd(rd: &Renderer, omod: u32, m: &BrtdMat, r: &mut Ray, t: &mut Tls) -> bool {
    let mut rdiff = if r.rod > 0.0 { m.rdf[0] } else { m.rdf[1] };
    let mut tdiff = m.tdf;
    rd.raytexture(r, omod, t);
    let hastexture = r.pert.dot(r.pert) > FTINY * FTINY;
    let (mut pnorm, mut pdot) = if hastexture { r.normal() } else { (r.ron, r.rod) };
    if r.rod < 0.0 {
        pdot = -pdot;
        pnorm = -pnorm;
        r.pert = -r.pert;
    }
    let mcolor = r.pcol;
    rdiff *= mcolor;
    tdiff *= mcolor;
    let hasrefl = intens(rdiff) > FTINY;
    let hastrans = intens(tdiff) > FTINY;
    let (env, xf) = brdf_env(&m.f, r, pnorm, pdot, mcolor);
    let cal = &rd.cal;
    // transmitted ray
    let mut v = [0.0; 3];
    match cal.eval_many(&m.f.exprs[3..6], &env, &mut v) {
        Ok(()) if v.iter().all(|x| x.is_finite()) => {
            if let Some(mut sr) = rd.child(r, TRANS, Some(DVec3::from_array(v)), t) {
                if hastexture && r.crtype & (SHADOW | AMBIENT) == 0 && !crate::m_aniso::uses_phong(rd, r) {
                    let d = r.dir - r.pert;
                    let l = d.length();
                    if l == 0.0 { t.errors += 1; sr.dir = r.dir; } else { sr.dir = d / l; }
                } else {
                    sr.dir = r.dir;
                }
                rd.rayvalue(&mut sr, t);
                r.rcol += sr.rcol * sr.coef;
                if (!hastexture || r.crtype & (SHADOW | AMBIENT) != 0) && 1.0 > bright(tdiff) + bright(rdiff) {
                    r.rxt = r.rot + sr.distance();
                }
            }
        }
        _ => t.errors += 1,
    }
    if r.crtype & SHADOW != 0 { return true; }
    // reflected ray
    match cal.eval_many(&m.f.exprs[0..3], &env, &mut v) {
        Ok(()) if v.iter().all(|x| x.is_finite()) => {
            if let Some(mut sr) = rd.child(r, REFLECTED, Some(DVec3::from_array(v)), t) {
                sr.dir = (r.dir + pnorm * (2.0 * pdot)).normalize();
                rd.rayvalue(&mut sr, t);
                let c = sr.rcol * sr.coef;
                r.mcol = c;
                r.rcol += c;
                r.rmt = r.rot;
                if crate::m_aniso::hit_flat(r) && (!hastexture || r.crtype & AMBIENT != 0) { r.rmt += sr.distance(); }
            }
        }
        _ => t.errors += 1,
    }
    if hasrefl {
        let a = rd.multambient(rdiff, r, pnorm, t);
        r.rcol += a;
    }
    if hastrans {
        let a = rd.multambient(tdiff, r, -pnorm, t);
        r.rcol += a;
    }
    if hasrefl || hastrans || m.direct_always {
        let nd = BrdfDat { env, xf, mcolor, rdiff, tdiff, rspec: 1.0, trans: 0.5, tspec: 1.0, pnorm };
        let which = Which::Brtd(m);
        let mut errs = 0u64;
        rd.direct(r, &mut |ldir, omega| dirbrdf(rd, &nd, &which, ldir, omega, &mut errs), t);
        t.errors += errs;
    }
    true
}
