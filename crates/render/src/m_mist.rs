//! mist (`m_mist.c`): the boundary of a participating-medium volume. A ray
//! entering adds the mist's extinction to the medium it carries, takes the
//! mist's albedo and eccentricity and the sources that scatter into it; a ray
//! leaving takes them away again, never below the global medium (`-me`,
//! `-ma`, `-mg`). The medium itself is applied along every ray segment by
//! `rayparticipate` (trace.rs) with the source in-scattering of
//! [`Renderer::srcscatter`].

use crate::color::Color;
use crate::ray::*;
use crate::trace::Tls;
use crate::Renderer;
use glam::DVec3;
use std::f64::consts::PI;
use std::sync::Arc;

/// Radiance's MAXSLIST: most sources a ray path may scatter.
pub const MAXSLIST: usize = 32;
/// Radiance's MAXSSAMP: most in-scattering samples per ray segment.
pub const MAXSSAMP: usize = 16;
/// Relay delimiter in a mist's source names (`mirror>lamp`).
const RELAYDELIM: char = '>';

/// A compiled mist.
#[derive(Clone, Debug)]
pub struct MistMat {
    /// Extinction added inside (3 or more real arguments).
    pub ext: Option<Color>,
    /// Scattering albedo inside (6 or more).
    pub albedo: Option<Color>,
    /// Henyey-Greenstein eccentricity inside (7).
    pub gecc: Option<f64>,
    /// The string arguments: names of the sources that scatter in it.
    pub names: Vec<String>,
    /// Those sources' indices in the source list (set once the sources are known).
    pub slist: Vec<i32>,
}

/// Does source `sn` match mist source id `id` (`srcmatch`)? Relayed sources
/// are named `relay>source` (any depth).
fn srcmatch(rd: &crate::source::Sources, objects: &[candela_scene::Object], mut sn: usize, mut id: &str) -> bool {
    while let Some(k) = id.find(RELAYDELIM) {
        let s = &rd.list[sn];
        if !s.is_virtual() || s.vnext < 0 { return false; }
        if objects[s.obj as usize].name != id[..k] { return false; }
        id = &id[k + 1..];
        sn = s.vnext as usize;
    }
    let s = &rd.list[sn];
    !s.is_virtual() && objects[s.obj as usize].name == id
}

/// Resolve every mist's source names against the source list (Radiance does it
/// at the mist's first hit; the last source of a name is the one used).
/// Unknown and duplicate names give warnings.
pub fn resolve_sources(mods: &mut crate::modifiers::Modifiers, sources: &crate::source::Sources,
    objects: &[candela_scene::Object], warnings: &mut Vec<String>) {
    for (id, m) in mods.mods.iter_mut().enumerate() {
        let Some(m) = m else { continue };
        let crate::modifiers::ModKind::Mist(mm) = &mut m.kind else { continue };
        let o = &objects[id];
        let mut list = Vec::new();
        for name in &mm.names {
            match (0..sources.list.len()).rev().find(|&i| srcmatch(sources, objects, i, name)) {
                None => warnings.push(format!("{}: {}: unknown source \"{name}\"", o.loc, o.describe())),
                Some(i) if list.contains(&(i as i32)) => warnings.push(format!("{}: {}: duplicate source \"{name}\"", o.loc, o.describe())),
                Some(i) => list.push(i as i32),
            }
        }
        mm.slist = list;
    }
}

/// Add the sources of `sl` missing from a ray's scattering list (`add2slist`).
fn add2slist(slights: &mut Option<Arc<Vec<i32>>>, sl: &[i32]) {
    if sl.is_empty() { return; }
    let mut v: Vec<i32> = slights.as_deref().cloned().unwrap_or_default();
    for &s in sl.iter().rev() {
        if !v.contains(&s) && v.len() < MAXSLIST { v.push(s); }
    }
    *slights = Some(Arc::new(v));
}

/// Shade a ray crossing a mist boundary (`m_mist`): continue it with the
/// medium changed. `omod` is the mist's own modifier (a pattern scaling the
/// extinction).
pub fn m_mist(rd: &Renderer, omod: u32, mm: &MistMat, r: &mut Ray, t: &mut Tls) -> bool {
    let mext = match mm.ext {
        Some(e) => {
            rd.raytexture(r, omod, t);
            e * r.pcol
        }
        None => DVec3::ZERO,
    };
    let Some(mut p) = rd.child(r, TRANS, None, t) else { return true };
    p.dir = r.dir;
    if r.rod > 0.0 {
        // entering
        p.cext += mext;
        if let Some(a) = mm.albedo { p.albedo = a; }
        if let Some(g) = mm.gecc { p.gecc = g; }
        add2slist(&mut p.slights, &mm.slist);
    } else {
        // leaving
        if !mm.slist.is_empty() {
            let mut list: Vec<i32> = p.slights.as_deref().cloned().unwrap_or_default();
            let before = list.len();
            list.retain(|s| !mm.slist.contains(s));
            if before - list.len() < mm.slist.len() {
                // left a mist it was not known to be in (the ray started inside):
                // this ray segment was in it all along
                r.cext += mext;
                if let Some(a) = mm.albedo { r.albedo = a; }
                if let Some(g) = mm.gecc { r.gecc = g; }
                add2slist(&mut r.slights, &mm.slist);
            }
            p.slights = Some(Arc::new(list));
        }
        let global = DVec3::from_array(rd.params.me);
        p.cext = (r.cext - mext).max(global);
        if mm.albedo.is_some() { p.albedo = DVec3::from_array(rd.params.ma); }
        if mm.gecc.is_some() { p.gecc = rd.params.mg; }
    }
    rd.rayvalue(&mut p, t);
    r.rcol = p.rcol;
    r.mcol = p.mcol;
    r.rmt = r.rot + p.rmt;
    r.rxt = r.rot + p.rxt;
    true
}

/// Henyey-Greenstein phase factor as Radiance writes it (without 1/4π) for
/// eccentricity `g` and cosine `c` between the ray and the source direction.
pub fn hg_phase(g: f64, c: f64) -> f64 {
    if g <= FTINY { return 1.0; }
    let d = 1.0 + g * g - 2.0 * g * c;
    (1.0 - g * g) / (d * d.sqrt())
}

impl Renderer {
    /// Light of the ray's scattering sources scattered into it along its
    /// length (`srcscatter`): `-ms` spaced stratified samples (at most
    /// [`MAXSSAMP`], one when `-ms` is 0), a shadow ray from each to each source.
    pub fn srcscatter(&self, r: &mut Ray, t: &mut Tls) {
        if r.rot >= FHUGE * 0.99 || r.gecc >= 1.0 - FTINY { return; }
        let Some(sl) = r.slights.clone() else { return };
        if sl.is_empty() { return; }
        let ms = self.params.ms;
        let nsamps = if ms <= FTINY { 1 } else {
            let n = r.rot / ms + 0.5;
            if n < 1.0 { 1 } else if n > MAXSSAMP as f64 { MAXSSAMP } else { n as usize }
        };
        let whole = crate::source::Part::WHOLE;
        for &sn in sl.iter().rev() {
            if sn < 0 { continue; }
            let sn = sn as usize;
            for j in 0..nsamps {
                let tt = r.rot * (j as f64 + t.rand()) / nsamps as f64;
                let e = r.cext * tt;
                let cvext = DVec3::new(ex(e.x), ex(e.y), ex(e.z));
                if crate::color::intens(cvext) <= FTINY * FTINY { break; }
                let org = r.org + r.dir * tt;
                if self.srcskip(sn, org) { continue; }
                let Some((dir, dom)) = self.srcray_sample(sn, &whole, org, 1, t) else { continue };
                let mut sr = Ray::primary(org, dir, r.cext, r.albedo, r.gecc);
                sr.rtype = SHADOW;
                sr.crtype = SHADOW;
                sr.rsrc = sn as i32;
                sr.slights = r.slights.clone();
                self.rayvalue(&mut sr, t);
                if crate::color::bright(sr.rcol) <= FTINY { continue; }
                let d = hg_phase(r.gecc, r.dir.dot(sr.dir)) * dom * r.rot / (4.0 * PI * nsamps as f64);
                r.rcol += sr.rcol * d * r.cext * r.albedo * cvext;
            }
        }
    }
}

#[inline]
fn ex(x: f64) -> f64 { if x > 92.0 { 0.0 } else { (-x).exp() } }

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hg_isotropic_and_forward() {
        assert_eq!(hg_phase(0.0, 0.3), 1.0);
        // normalised over the sphere with 1/4π: ∫ p dω / 4π = 1
        for g in [0.2, 0.5, 0.8] {
            let n = 20000;
            let mut s = 0.0;
            for i in 0..n {
                let c = -1.0 + 2.0 * (i as f64 + 0.5) / n as f64;
                s += hg_phase(g, c) * 2.0 / n as f64 * 2.0 * PI;
            }
            assert!((s / (4.0 * PI) - 1.0).abs() < 1e-3, "g {g}: {s}");
            assert!(hg_phase(g, 1.0) > hg_phase(g, -1.0));
        }
    }

    #[test]
    fn add2slist_appends_missing_in_reverse() {
        let mut l = Some(Arc::new(vec![3]));
        add2slist(&mut l, &[1, 3, 5]);
        assert_eq!(l.as_deref().unwrap(), &vec![3, 5, 1]);
        let mut n = None;
        add2slist(&mut n, &[]);
        assert!(n.is_none());
    }
}
