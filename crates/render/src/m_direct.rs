//! prism1 and prism2 (`m_direct.c`): light-redirecting surfaces. A function
//! file gives one (prism1) or two (prism2) redirected directions with their
//! coefficients; a ray hitting the surface continues along each direction,
//! scaled by its coefficient. With `-dr` > 0 the surface also relays light
//! sources as virtual sources (the shear projection is [`prism_proj`], used
//! by source.rs); a shadow ray aimed at such a virtual source evaluates the
//! function with `DxA DyA DzA` set toward the source it relays, and only the
//! projection that made the virtual source is followed.

use crate::func::{ModFunc, RayEnv};
use crate::ray::*;
use crate::trace::Tls;
use crate::Renderer;
use candela_cal::CalLibrary;
use candela_geom::SurfKind;
use glam::DVec3;

/// A compiled prism1/prism2: `f.exprs` holds coef, dx, dy, dz for each
/// projection (4 or 8 expressions).
#[derive(Clone, Debug)]
pub struct PrismMat {
    pub f: ModFunc,
    /// Number of redirections (1 for prism1, 2 for prism2).
    pub nproj: usize,
}

/// Index of `DxA` among [`RayEnv::extra`] (channel 35 = extra 7).
const DXA: usize = 7;

/// Evaluate projection `n` of `p` in environment `env`: the coefficient and
/// the direction in world space (not normalized; the function's forward
/// transform applied, the instance transform not). `None` on a compute error.
fn eval_proj(cal: &CalLibrary, p: &PrismMat, n: usize, env: &RayEnv) -> Option<(f64, DVec3)> {
    let ev = |i: usize| cal.eval(&p.f.exprs[4 * n + i], env).ok().filter(|v| v.is_finite());
    let coef = ev(0)?;
    let mut d = DVec3::new(ev(1)?, ev(2)?, ev(3)?);
    if let Some(fx) = &p.f.fxp { d = DVec3::from_array(fx.vector(d.to_array())); }
    Some((coef, d))
}

/// Shade a prism (`m_direct`).
pub fn m_direct(rd: &Renderer, p: &PrismMat, r: &mut Ray, t: &mut Tls) -> bool {
    let pn = if r.rsrc >= 0 {
        let s = &rd.sources.list[r.rsrc as usize];
        if s.obj != r.robj { return true; } // aimed at another source: blocked
        Some(s.pn as usize)
    } else { None };
    for n in 0..p.nproj {
        // a relayed source ray follows only the projection that made its source
        if p.nproj == 1 || pn.is_none() || pn == Some(n) { redirect(rd, p, n, r, t); }
    }
    true
}

/// The `n`th redirection of ray `r` (`redirect`).
fn redirect(rd: &Renderer, p: &PrismMat, n: usize, r: &mut Ray, t: &mut Tls) {
    let mut env = RayEnv::new(&p.f, r);
    if r.rsrc >= 0 {
        let sp = &rd.sources.list[rd.sources.list[r.rsrc as usize].vnext as usize];
        let nsdir = if sp.is_distant() { sp.sloc } else { (sp.sloc - r.rop).normalize_or_zero() };
        let xf = env.xf;
        for j in 0..3 {
            env.extra[DXA + j] = (nsdir.x * xf.m[0][j] + nsdir.y * xf.m[1][j] + nsdir.z * xf.m[2][j]) / xf.sca;
        }
    }
    let Some((coef, mut dir)) = eval_proj(&rd.cal, p, n, &env) else { t.errors += 1; return };
    let hit_xf = r.hit.as_ref().and_then(|h| h.xf);
    let flat = r.hit.as_ref().map(|h| matches!(h.kind, SurfKind::Polygon | SurfKind::Ring)).unwrap_or(false);
    let Some(mut nr) = rd.child(r, TRANS, Some(DVec3::splat(coef)), t) else { return };
    if let Some(xf) = hit_xf { dir = DVec3::from_array(xf.vector(dir.to_array())); }
    let l = dir.length();
    if l == 0.0 || !l.is_finite() { t.errors += 1; return; }
    nr.dir = dir / l;
    if r.rsrc >= 0 { nr.rsrc = rd.sources.list[r.rsrc as usize].vnext; }
    rd.rayvalue(&mut nr, t);
    r.rcol += nr.rcol * nr.coef;
    if flat { r.rxt = r.rot + nr.distance(); }
}

/// The virtual-source projection of a prism (`dir_proj`), projection `n`, for a
/// source at `sloc` (a direction if `distant`) relayed by the plane `nv`·x =
/// `od` whose disk centre is `cent`. `hit` intersects the relay surface only
/// (origin, direction) and returns the hit ray. `Ok(None)`: no projection;
/// `Err(())`: a compute error (Radiance warns "projection compute error").
#[allow(clippy::too_many_arguments)]
pub(crate) fn prism_proj(cal: &CalLibrary, p: &PrismMat, n: usize, sloc: DVec3, distant: bool, cent: DVec3, nv: DVec3, od: f64,
                         hit: &dyn Fn(DVec3, DVec3) -> Option<Ray>) -> Result<Option<[[f64; 4]; 4]>, ()> {
    let (org, dir) = if distant {
        (cent + sloc, -sloc)
    } else {
        let d = cent - sloc;
        let l = d.length();
        if l == 0.0 { return Ok(None); }
        (sloc, d / l)
    };
    let olddot = dir.dot(nv);
    if olddot.abs() <= FTINY { return Ok(None); }
    let Some(tr) = hit(org, dir) else { return Ok(None) };
    let env = RayEnv::new(&p.f, &tr); // DxA DyA DzA are 0
    let Some((coef, newdir)) = eval_proj(cal, p, n, &env) else { return Err(()) };
    if coef <= FTINY { return Ok(None); }
    let newdot = newdir.dot(nv);
    if newdot.abs() <= FTINY { return Ok(None); }
    // shear taking the old direction to the new one across the plane
    let h = newdir / newdot - dir / olddot;
    let mut pm = [[0.0; 4]; 4];
    for (i, row) in pm.iter_mut().enumerate() { row[i] = 1.0; }
    for j in 0..3 {
        for i in 0..3 { pm[i][j] += nv[i] * h[j]; }
        pm[3][j] = -od * h[j];
    }
    if (newdot > 0.0) ^ (olddot > 0.0) {
        // the new direction is on the incident side: mirror as well
        for j in 0..3 {
            for i in 0..3 { pm[i][j] -= 2.0 * nv[i] * nv[j]; }
            pm[3][j] += 2.0 * od * nv[j];
        }
    }
    Ok(Some(pm))
}
