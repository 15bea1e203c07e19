//! mirror (`m_mirror.c`): planar specular reflector with optional alternate
//! material for rays that would double-count sources.

use crate::color::Color;
use crate::modifiers::Alt;
use crate::ray::*;
use crate::trace::Tls;
use crate::Renderer;

/// Shade a mirror (modifier `m`, own chain `omod`).
pub fn m_mirror(rd: &Renderer, _m: u32, omod: u32, color: Color, alt: Alt, r: &mut Ray, t: &mut Tls) -> bool {
    let aimed_here = r.rsrc >= 0 && rd.sources.list[r.rsrc as usize].obj == r.robj;
    if alt != Alt::None && !aimed_here {
        let pass_ok = r.rod < 0.0 || r.crtype & (AMBIENT | SPECULAR) == 0;
        match alt {
            Alt::Mod(am) => {
                if pass_ok { return rd.rayshade(r, am, t); }
                match rd.mods.find_material(am) {
                    None => return false,
                    Some(mat) => {
                        if rd.mods.get(mat).map(|m| m.is_transparent()).unwrap_or(false) { return rd.rayshade(r, am, t); }
                    }
                }
            }
            Alt::Void => { if pass_ok { rd.raytrans(r, t); return true; } }
            Alt::None => {}
        }
    }
    if r.rsrc >= 0 && !aimed_here { return true; }
    if r.rod < 0.0 {
        if !rd.params.backvis { rd.raytrans(r, t); }
        return true;
    }
    rd.raytexture(r, omod, t);
    let mcolor = color * r.pcol;
    let Some(mut nr) = rd.child(r, REFLECTED, Some(mcolor), t) else { return true };
    let mut rpure = true;
    let mut dir = r.dir + r.ron * (2.0 * r.rod);
    if r.rsrc >= 0 {
        // relayed light source: aim at the next source in the chain, ignore textures
        nr.rsrc = rd.sources.list[r.rsrc as usize].vnext;
    } else if r.crtype & AMBIENT == 0 && r.pert.dot(r.pert) > FTINY * FTINY {
        let (pn, pd) = r.normal();
        dir = r.dir + pn * (2.0 * pd);
        rpure = false;
        if dir.dot(r.ron) <= FTINY { dir = r.dir + r.ron * (2.0 * r.rod); }
    }
    nr.dir = dir.normalize();
    rd.rayvalue(&mut nr, t);
    let c = nr.rcol * nr.coef;
    r.mcol = c;
    r.rcol += c;
    r.rmt = r.rot;
    let flat = r.hit.as_ref().map(|h| matches!(h.kind, candela_geom::SurfKind::Polygon | candela_geom::SurfKind::Ring)).unwrap_or(false);
    if rpure && flat { r.rmt += nr.distance(); }
    true
}
