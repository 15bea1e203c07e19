//! Thin glass (`glass.c`): double-interface pane with multiple reflections,
//! no refraction offset; shadow rays pass with the transmission.

use crate::color::{intens, Color};
use crate::ray::*;
use crate::trace::Tls;
use crate::Renderer;
use glam::DVec3;

/// Shade a ray hitting glass with transmissivity `color` and index `rindex`.
pub fn m_glass(rd: &Renderer, omod: u32, color: Color, rindex: f64, r: &mut Ray, t: &mut Tls) -> bool {
    if !rd.params.backvis && r.rod <= 0.0 {
        rd.raytrans(r, t);
        return true;
    }
    let mut mcolor = color;
    let hastrans = intens(mcolor) > 1e-15;
    if hastrans {
        mcolor = mcolor.max(DVec3::splat(1e-15));
    } else if r.crtype & SHADOW != 0 {
        return true;
    }
    rd.raytexture(r, omod, t);
    if r.rod < 0.0 { r.flip(); }
    let hastexture = r.pert.dot(r.pert) > FTINY * FTINY;
    let (pnorm, pdot) = if hastexture { r.normal() } else { (r.ron, r.rod) };
    let n2 = rindex * rindex;
    let cos2 = ((1.0 - 1.0 / n2) + pdot * pdot / n2).sqrt();
    if hastrans { mcolor = DVec3::new(mcolor.x.powf(1.0 / cos2), mcolor.y.powf(1.0 / cos2), mcolor.z.powf(1.0 / cos2)); }
    let r1e = ((pdot - rindex * cos2) / (pdot + rindex * cos2)).powi(2);
    let r1m = ((1.0 / pdot - rindex / cos2) / (1.0 / pdot + rindex / cos2)).powi(2);
    if hastrans {
        let tc = |d: f64| 0.5 * (1.0 - r1e) * (1.0 - r1e) * d / (1.0 - r1e * r1e * d * d)
            + 0.5 * (1.0 - r1m) * (1.0 - r1m) * d / (1.0 - r1m * r1m * d * d);
        let coef = DVec3::new(tc(mcolor.x), tc(mcolor.y), tc(mcolor.z)) * r.pcol;
        let smoothed = r.hit.as_ref().map(|h| h.smooth_normal.is_some()).unwrap_or(false);
        if let Some(mut p) = rd.child(r, TRANS, Some(coef), t) {
            if hastexture && r.crtype & (SHADOW | AMBIENT) == 0 && !smoothed {
                let d = r.dir + r.pert * (2.0 * (1.0 - rindex));
                p.dir = if d.length() > 0.0 { d.normalize() } else { r.dir };
            } else {
                p.dir = r.dir;
            }
            rd.rayvalue(&mut p, t);
            r.rcol += p.rcol * p.coef;
            if !hastexture || r.crtype & (SHADOW | AMBIENT) != 0 { r.rxt = r.rot + p.distance(); }
        }
    }
    if r.crtype & SHADOW != 0 { return true; }
    let rc = |d: f64| {
        let d = d * d;
        0.5 * r1e * (1.0 + (1.0 - 2.0 * r1e) * d) / (1.0 - r1e * r1e * d) + 0.5 * r1m * (1.0 + (1.0 - 2.0 * r1m) * d) / (1.0 - r1m * r1m * d)
    };
    let coef = DVec3::new(rc(mcolor.x), rc(mcolor.y), rc(mcolor.z));
    if let Some(mut p) = rd.child(r, REFLECTED, Some(coef), t) {
        p.dir = (r.dir + pnorm * (2.0 * pdot)).normalize();
        rd.rayvalue(&mut p, t);
        let c = p.rcol * p.coef;
        r.mcol = c;
        r.rcol += c;
        r.rmt = r.rot;
        let flat = r.hit.as_ref().map(|h| matches!(h.kind, candela_geom::SurfKind::Polygon | candela_geom::SurfKind::Ring)).unwrap_or(false);
        if flat && (!hastexture || r.crtype & AMBIENT != 0) { r.rmt += p.distance(); }
    }
    true
}
