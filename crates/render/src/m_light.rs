//! light, illum, glow and spotlight (`source.c` `m_light`): emitters, with the
//! rules that keep ambient and glossy rays from counting sources twice.

use crate::modifiers::{Alt, ModKind, Modifier};
use crate::ray::*;
use crate::trace::Tls;
use crate::Renderer;
use glam::DVec3;

/// True for glows farther than their radius (they act as ordinary emitters then).
fn distglow(md: &Modifier, d: f64) -> bool {
    matches!(md.kind, ModKind::Glow { maxrad, .. } if maxrad >= -FTINY && d > maxrad)
}

/// Shade a ray that hit a light-emitting material `m`.
pub fn m_light(rd: &Renderer, m: u32, md: &Modifier, r: &mut Ray, t: &mut Tls) -> bool {
    // (a) ambient/specular rays must not see sources counted by direct()
    if r.crtype & (AMBIENT | SPECULAR) != 0 && !(r.crtype & SHADOW != 0 || r.rod < 0.0 || distglow(md, r.rot)) {
        r.coef = DVec3::ZERO;
        return true;
    }
    let is_illum = matches!(md.kind, ModKind::Illum { .. });
    // (b) wrong source for an aimed shadow ray
    if r.rsrc >= 0 {
        let src = &rd.sources.list[r.rsrc as usize];
        if src.obj != r.robj {
            let illumblock = !src.is_virtual() && r.rod > 0.0 && rd.sources.weak_source_material(rd, r.rsrc as usize);
            if !is_illum || illumblock {
                r.coef = DVec3::ZERO;
                return true;
            }
        }
    }
    // (c) illum not hit on purpose
    if let ModKind::Illum { alt, .. } = md.kind {
        let on_purpose = r.rsrc >= 0 && {
            let src = &rd.sources.list[r.rsrc as usize];
            src.obj == r.robj && !src.is_virtual()
        };
        if !on_purpose {
            match alt {
                Alt::Mod(a) => return rd.rayshade(r, a, t),
                _ => { rd.raytrans(r, t); return true; }
            }
        }
    }
    // (d) -dv-
    if !(rd.params.dv || r.crtype & SHADOW != 0 || distglow(md, r.dist_before + r.rot)) {
        r.coef = DVec3::ZERO;
        return true;
    }
    if r.rod < 0.0 {
        if !rd.params.backvis { rd.raytrans(r, t); }
        return true;
    }
    if let ModKind::Spot { siz, aim, .. } = md.kind {
        if siz < 2.0 * std::f64::consts::PI * (1.0 + aim.dot(r.dir)) { return true; }
    }
    rd.raytexture(r, md.omod, t);
    let color = match md.kind {
        ModKind::Light { color } | ModKind::Illum { color, .. } | ModKind::Glow { color, .. } | ModKind::Spot { color, .. } => color,
        _ => DVec3::ZERO,
    };
    let _ = m;
    r.rcol = color * r.pcol;
    true
}
