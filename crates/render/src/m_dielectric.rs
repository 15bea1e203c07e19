//! dielectric and interface (`dielectric.c`): Fresnel reflection and
//! refraction, with the absorption of the medium applied over the path length.

use crate::color::Color;
use crate::ray::*;
use crate::trace::Tls;
use crate::Renderer;
use glam::DVec3;

fn mylog(x: f64) -> f64 { if x < 1e-40 { -100.0 } else if x >= 1.0 { 0.0 } else { x.ln() } }

fn extinction(c: Color, pcol: Color) -> Color {
    DVec3::new(-mylog(c.x * pcol.x), -mylog(c.y * pcol.y), -mylog(c.z * pcol.z))
}

/// Shade a dielectric (`iface = None`) or interface (`iface = Some((colour2, n2))`).
pub fn m_dielectric(rd: &Renderer, omod: u32, c1: Color, n1: f64, iface: Option<(Color, f64)>, r: &mut Ray, t: &mut Tls) -> bool {
    rd.raytexture(r, omod, t);
    let hastex = r.pert.dot(r.pert) > FTINY * FTINY;
    let mut htex: f64 = if hastex { 1.0 } else { 0.0 };
    let (mut dnorm, mut cos1) = if hastex { r.normal() } else { (r.ron, r.rod) };
    let flat = r.hit.as_ref().map(|h| matches!(h.kind, candela_geom::SurfKind::Polygon | candela_geom::SurfKind::Ring)).unwrap_or(false)
        && (!hastex || r.crtype & AMBIENT != 0);
    let mut nratio = match iface { None => n1, Some((_, n2)) => n1 / n2 };
    let pcol = r.pcol;
    let global_ext = DVec3::from_array(rd.params.me);
    let global_alb = DVec3::from_array(rd.params.ma);
    let (ctrans, talb);
    if cos1 < 0.0 {
        htex = -htex;
        cos1 = -cos1;
        dnorm = -dnorm;
        r.cext = extinction(c1, pcol);
        r.albedo = DVec3::ZERO;
        r.gecc = 0.0;
        match iface {
            Some((c2, _)) => { ctrans = extinction(c2, pcol); talb = DVec3::ZERO; }
            None => { ctrans = global_ext; talb = global_alb; }
        }
    } else {
        nratio = 1.0 / nratio;
        ctrans = extinction(c1, pcol);
        talb = DVec3::ZERO;
        if let Some((c2, _)) = iface {
            r.cext = extinction(c2, pcol);
            r.albedo = DVec3::ZERO;
            r.gecc = 0.0;
        }
    }
    let d2 = 1.0 - nratio * nratio * (1.0 - cos1 * cos1);
    let refl;
    if d2 < FTINY {
        refl = 1.0;
    } else {
        let cos2 = d2.sqrt();
        let a = (cos1 - nratio * cos2) / (cos1 + nratio * cos2);
        let b = (1.0 / cos1 - nratio / cos2) / (1.0 / cos1 + nratio / cos2);
        refl = 0.5 * (a * a + b * b);
        let trans = (1.0 - refl) * nratio * nratio;
        if let Some(mut p) = rd.child(r, REFRACTED, Some(DVec3::splat(trans)), t) {
            let d1 = nratio * cos1 - cos2;
            let mut dir = r.dir * nratio + dnorm * d1;
            if htex != 0.0 && dir.dot(r.ron) * htex >= -FTINY {
                dir = r.dir * nratio + r.ron * (d1 * htex);
            }
            p.dir = dir.normalize();
            p.cext = ctrans;
            p.albedo = talb;
            rd.rayvalue(&mut p, t);
            r.rcol += p.rcol * p.coef;
            if flat || ((1.0 - FTINY..=1.0 + FTINY).contains(&nratio)) { r.rxt = r.rot + p.distance(); }
        }
    }
    if r.crtype & SHADOW == 0 {
        if let Some(mut p) = rd.child(r, REFLECTED, Some(DVec3::splat(refl)), t) {
            let mut dir = r.dir + dnorm * (2.0 * cos1);
            if htex != 0.0 && dir.dot(r.ron) * htex <= FTINY { dir = r.dir + r.ron * (2.0 * r.rod); }
            p.dir = dir.normalize();
            rd.rayvalue(&mut p, t);
            let c = p.rcol * p.coef;
            r.mcol = c;
            r.rcol += c;
            r.rmt = r.rot;
            if flat { r.rmt += p.distance(); }
        }
    }
    true
}
