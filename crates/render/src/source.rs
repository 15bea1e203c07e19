//! Light sources (`source.c`, `srcsupp.c`, `srcsamp.c`): the source list,
//! sample generation with `-ds` subdivision and `-dj` jitter, distant-source
//! hits, and `direct()` with Radiance's adaptive shadow testing.

use crate::color::{bright, intens, mean, Color};
use crate::modifiers::{ModKind, Modifiers};
use crate::ray::*;
use crate::trace::Tls;
use crate::Renderer;
use candela_geom::{SurfKind, World, NONE};
use candela_scene::{ObjType, SceneError};
use candela_cal::CalLibrary;
use glam::DVec3;
use std::f64::consts::PI;

pub const SDISTANT: u32 = 1;
pub const SFLAT: u32 = 2;
pub const SCIR: u32 = 4;
pub const SCYL: u32 = 8;
pub const SSPOT: u32 = 16;
pub const SPROX: u32 = 32;
pub const SSKIP: u32 = 64;
pub const SVIRTUAL: u32 = 128;
pub const SFOLLOW: u32 = 256;

const MAXSPART: i32 = 64;
const MINSHADCNT: usize = 2;

/// Spotlight cone.
#[derive(Clone, Copy, Debug)]
pub struct Spot {
    pub siz: f64,
    pub aim: DVec3,
    pub flen: f64,
}

/// One light source.
#[derive(Clone, Debug)]
pub struct Source {
    /// Global object number of the emitting surface.
    pub obj: u32,
    /// Top-level surface index (for aiming), usize::MAX for distant sources.
    pub surf: usize,
    pub flags: u32,
    pub sloc: DVec3,
    pub snorm: DVec3,
    pub ss: [DVec3; 3],
    pub ss2: f64,
    pub srad: f64,
    pub prox: f64,
    pub spot: Option<Spot>,
    /// Material (global modifier number).
    pub mat: u32,
    /// For virtual sources: the source this one relays (Radiance's `sa.sv.sn`), else -1.
    pub vnext: i32,
    /// For virtual sources: which projection of the relay made it (Radiance's
    /// `sa.sv.pn`; 0 or 1 for prism2, else 0).
    pub pn: u8,
}

impl Source {
    pub fn is_distant(&self) -> bool { self.flags & SDISTANT != 0 }
    pub fn is_virtual(&self) -> bool { self.flags & SVIRTUAL != 0 }
}

/// The source list.
#[derive(Clone, Debug, Default)]
pub struct Sources {
    pub list: Vec<Source>,
    /// Number of sources that take part in direct calculation.
    pub ndirect: usize,
}

/// A random perpendicular (Radiance's `getperpendicular` with randomize, using a fixed stream).
fn perp_fixed(v: DVec3, seed: &mut crate::rng::Rng) -> DVec3 {
    let mut v1 = DVec3::new(0.5 - seed.f64(), 0.5 - seed.f64(), 0.5 - seed.f64());
    let ord: [usize; 3] = match seed.below(6) { 0 => [0, 1, 2], 1 => [0, 2, 1], 2 => [1, 0, 2], 3 => [1, 2, 0], 4 => [2, 0, 1], _ => [2, 1, 0] };
    for i in (0..3).rev() {
        if v[ord[i]] > -0.6 && v[ord[i]] < 0.6 {
            v1[ord[i]] = 1.0;
            return v1.cross(v).normalize();
        }
    }
    v.any_orthonormal_vector()
}

fn dist2line(p: DVec3, a: DVec3, b: DVec3) -> f64 {
    let d = b - a;
    let x = p - a;
    let t = x.dot(d);
    x.dot(x) - t * t / d.dot(d)
}

impl Sources {
    /// Find and set up every source (`marksources` + `distantsources`).
    pub fn build(world: &World, mods: &Modifiers, cal: &CalLibrary, ab: i32, dr: i32, warnings: &mut Vec<String>) -> Result<Sources, SceneError> {
        let mut list = Vec::new();
        let mut rng = crate::rng::Rng::for_ray(12345, 0);
        let mut indirect = 0;
        let ntop = world.geoms[0].surfaces.len();
        // local sources in object order, then distant ones interleaved as in object order
        let mut cands: Vec<(u32, usize)> = world.geoms[0].surfaces.iter().enumerate()
            .filter(|(_, s)| s.kind() != SurfKind::Instance).map(|(i, s)| (s.obj, i)).collect();
        for &d in &world.distant { cands.push((d, usize::MAX)); }
        cands.sort_by_key(|c| c.0);
        let _ = ntop;
        for (obj, surf) in cands {
            let o = &world.objects[obj as usize];
            let Some(m0) = o.modifier else { continue };
            let Some(mat) = mods.find_material(m0 as u32) else { continue };
            let md = mods.get(mat).unwrap();
            if md.otype == ObjType::Antimatter || !md.otype.is_light() { continue; }
            let (color, glow_rad, spot) = match &md.kind {
                ModKind::Light { color } | ModKind::Illum { color, .. } => (*color, None, None),
                ModKind::Glow { color, maxrad } => (*color, Some(*maxrad), None),
                ModKind::Spot { color, siz, aim, flen } => (*color, None, Some(Spot { siz: *siz, aim: *aim, flen: *flen })),
                _ => continue,
            };
            if color.x <= FTINY && color.y <= FTINY && color.z <= FTINY { continue; }
            let is_source_obj = o.otype == ObjType::Source;
            if let Some(mr) = glow_rad {
                if !is_source_obj && mr <= FTINY {
                    if ab > 0 { indirect += 1; }
                    continue;
                }
            }
            let a = &o.fargs;
            let oerr = |msg: &str| SceneError::at(&o.loc, format!("{}: {}", o.describe(), msg));
            let mut s = Source { obj, surf, flags: 0, sloc: DVec3::ZERO, snorm: DVec3::ZERO, ss: [DVec3::ZERO; 3],
                ss2: 0.0, srad: 0.0, prox: 0.0, spot: None, mat, vnext: -1, pn: 0 };
            match o.otype {
                ObjType::Source => {
                    s.flags |= SDISTANT | SCIR;
                    let d = DVec3::new(a[0], a[1], a[2]);
                    if d.length() == 0.0 { return Err(oerr("zero direction")); }
                    s.sloc = d.normalize();
                    // Radiance 6.0a computes this angle in single precision: a 180°
                    // source then reaches 4e-8 below its horizon (the escaping rays of
                    // horizontal surfaces depend on it)
                    let theta = (PI / 180.0 / 2.0 * a[3]) as f32 as f64;
                    if theta <= FTINY { return Err(oerr("zero size")); }
                    s.ss2 = 2.0 * PI * (1.0 - theta.cos());
                    s.srad = (s.ss2 / PI).sqrt();
                    s.snorm = s.sloc;
                    setflatss(&mut s, &mut rng);
                }
                ObjType::Polygon => {
                    let g = &world.geoms[0];
                    let sf = &g.surfaces[surf];
                    let f = &g.polys[sf.index as usize];
                    let vs: Vec<DVec3> = g.verts[f.first as usize..(f.first + f.nv) as usize].iter().map(|v| DVec3::from_array(*v)).collect();
                    let c = vs.iter().copied().sum::<DVec3>() / vs.len() as f64;
                    if !candela_geom::surface::inface(c, &g.verts[f.first as usize..(f.first + f.nv) as usize], f.axis as usize) {
                        return Err(oerr("cannot hit source center"));
                    }
                    s.flags |= SFLAT;
                    s.sloc = c;
                    s.snorm = DVec3::from_array(f.normal);
                    s.ss2 = f.area;
                    s.srad = vs.iter().map(|v| (*v - c).length_squared()).fold(0.0, f64::max).sqrt();
                    if vs.len() == 4 {
                        s.ss[0] = (vs[1] - vs[0]) * 0.5;
                        s.ss[1] = (vs[3] - vs[0]) * 0.5;
                    } else if vs.len() == 3 {
                        let mut near0 = 2;
                        let mut dmin = dist2line(c, vs[2], vs[0]);
                        for i in 0..2 {
                            let d2 = dist2line(c, vs[i], vs[i + 1]);
                            if d2 < dmin { near0 = i; dmin = d2; }
                        }
                        let i = (near0 + 1) % 3;
                        s.ss[0] = (vs[i] - vs[near0]).normalize() * dmin.sqrt();
                        s.ss[1] = s.snorm.cross(s.ss[0]);
                    } else {
                        setflatss(&mut s, &mut rng);
                    }
                }
                ObjType::Ring => {
                    let g = &world.geoms[0];
                    let rr = &g.rings[g.surfaces[surf].index as usize];
                    if rr.r0 > 0.0 { return Err(oerr("cannot hit source center")); }
                    s.flags |= SFLAT | SCIR;
                    s.sloc = DVec3::from_array(rr.c);
                    s.snorm = DVec3::from_array(rr.n);
                    s.srad = rr.r1;
                    s.ss2 = PI * rr.r1 * rr.r1;
                    setflatss(&mut s, &mut rng);
                }
                ObjType::Sphere => {
                    let g = &world.geoms[0];
                    let sp = &g.spheres[g.surfaces[surf].index as usize];
                    s.flags |= SCIR;
                    s.sloc = DVec3::from_array(sp.c);
                    s.srad = sp.r;
                    s.ss2 = PI * sp.r * sp.r;
                    for i in 0..3 { let mut v = DVec3::ZERO; v[i] = 0.7236 * sp.r; s.ss[i] = v; }
                }
                ObjType::Cylinder => {
                    let g = &world.geoms[0];
                    let co = &g.cones[g.surfaces[surf].index as usize];
                    let ad = DVec3::from_array(co.axis);
                    let p0 = DVec3::from_array(co.p0);
                    s.flags |= SCYL;
                    s.sloc = p0 + ad * (0.5 * co.len);
                    s.srad = 0.5 * co.len;
                    s.ss2 = 2.0 * co.r0 * co.len;
                    s.ss[0] = ad * (0.5 * co.len);
                    s.ss[2] = perp_fixed(ad, &mut rng) * (0.8559 * co.r0);
                    s.ss[1] = s.ss[2].cross(ad);
                    if co.r0 > 0.2 * co.len { warnings.push(format!("{}: {}: source aspect too small", o.loc, o.describe())); }
                }
                _ => return Err(oerr(&format!("illegal material {} for a {} light source", md.otype.name(), o.otype.name()))),
            }
            if let Some(mr) = glow_rad {
                s.flags |= SPROX;
                s.prox = mr;
                if s.flags & SDISTANT != 0 {
                    s.flags |= SSKIP;
                    if ab > 0 { indirect += 1; }
                }
            } else if let Some(sp) = spot {
                s.flags |= SSPOT;
                s.spot = Some(sp);
                if s.flags & SFLAT != 0 && sp.aim.dot(s.snorm) <= FTINY {
                    warnings.push(format!("{}: {}: invalid spotlight direction", o.loc, o.describe()));
                    s.flags |= SSKIP;
                }
            }
            list.push(s);
        }
        let ndirect = list.iter().filter(|s| s.flags & SSKIP == 0).count();
        if ndirect == 0 && indirect == 0 { warnings.push("no light sources found".into()); }
        if ndirect > 0 && dr > 0 {
            let relays = find_relays(world, mods);
            if !relays.is_empty() {
                let vx = VCtx { world, mods, cal, relays: &relays };
                for sn in (0..list.len()).rev() {
                    add_virtuals(&vx, &mut list, sn, dr, warnings);
                }
            }
        }
        let ndirect = list.iter().filter(|s| s.flags & SSKIP == 0).count();
        Ok(Sources { list, ndirect })
    }

    /// A ray that escaped: does it hit a distant source? (`sourcehit`)
    pub fn sourcehit(&self, rd: &Renderer, r: &mut Ray) -> bool {
        let (first, last) = if r.rsrc >= 0 { (r.rsrc as usize, r.rsrc as usize) } else { (0, self.list.len().wrapping_sub(1)) };
        if self.list.is_empty() { return false; }
        let mut glowsrc = None;
        let mut transrc = None;
        let mut found = None;
        for i in first..=last.min(self.list.len() - 1) {
            let s = &self.list[i];
            if s.flags & (SDISTANT | SVIRTUAL) != SDISTANT { continue; }
            if 2.0 * PI * (1.0 - s.sloc.dot(r.dir)) > s.ss2 { continue; }
            if i as i32 == r.rsrc { found = Some(i); break; }
            if s.flags & SSKIP != 0 { if glowsrc.is_none() { glowsrc = Some(i); } continue; }
            if self.transillum(rd, i) { if transrc.is_none() { transrc = Some(i); } continue; }
            found = Some(i);
            break;
        }
        let i = match found {
            Some(i) => i,
            None => {
                if transrc.is_some() && r.crtype & (AMBIENT | SPECULAR) != 0 { return false; }
                match glowsrc { Some(g) => g, None => return false }
            }
        };
        let s = &self.list[i];
        r.robj = s.obj;
        r.rmod = rd.world.objects[s.obj as usize].modifier.map(|m| m as u32).unwrap_or(NONE);
        r.ron = -r.dir;
        r.rod = 1.0;
        true
    }

    fn transillum(&self, rd: &Renderer, i: usize) -> bool {
        let m = self.list[i].mat;
        match rd.mods.get(m).map(|m| &m.kind) {
            Some(ModKind::Illum { alt, .. }) => !matches!(alt, crate::modifiers::Alt::Mod(_)),
            Some(_) => false,
            None => true,
        }
    }

    /// Is source `i`'s material an illum or glow (`weaksrcmat`)?
    pub fn weak_source_material(&self, rd: &Renderer, i: usize) -> bool {
        matches!(rd.mods.get(self.list[i].mat).map(|m| m.otype), Some(ObjType::Illum) | Some(ObjType::Glow))
    }

    /// Intersect only source `sn`'s own surface (for `srcvalue`).
    pub fn hit_source_object(&self, rd: &Renderer, sn: usize, r: &mut Ray) -> bool {
        let s = &self.list[sn];
        match rd.world.intersect_surface(s.surf, r.org, r.dir) {
            Some(h) => {
                r.rot = h.t;
                r.rop = h.point;
                r.ron = h.normal;
                r.rod = h.rod;
                r.robj = h.obj;
                r.rmod = h.modifier;
                r.hit = Some(h);
                true
            }
            None => false,
        }
    }
}

/// A planar surface whose material relays sources (mirror, prism1, prism2):
/// its top-level surface index, object, material, plane and bounding disk.
struct Relay {
    surf: usize,
    obj: u32,
    /// The relaying material (Radiance's `vsmaterial`).
    mat: u32,
    /// Number of projections (mirror and prism1: 1, prism2: 2).
    nproj: usize,
    normal: DVec3,
    offset: f64,
    center: DVec3,
    rad2: f64,
}

/// Mirrors and prisms among the top-level polygons and rings (`markvirtuals`).
fn find_relays(world: &World, mods: &Modifiers) -> Vec<Relay> {
    let g = &world.geoms[0];
    let mut out = Vec::new();
    for (si, sf) in g.surfaces.iter().enumerate() {
        if sf.modifier == NONE { continue; }
        let Some(m) = mods.find_material(sf.modifier) else { continue };
        let md = mods.get(m).unwrap();
        // vsmaterial: an illum's alternate material counts
        let vm = match &md.kind {
            ModKind::Illum { alt: crate::modifiers::Alt::Mod(a), .. } => *a,
            _ => m,
        };
        let Some(vmd) = mods.get(vm) else { continue };
        let nproj = match &vmd.kind {
            ModKind::Mirror { .. } => 1,
            ModKind::Prism(p) => p.nproj,
            _ => continue,
        };
        match sf.kind() {
            SurfKind::Polygon => {
                let f = &g.polys[sf.index as usize];
                let n = DVec3::from_array(f.normal);
                let vs: Vec<DVec3> = g.verts[f.first as usize..(f.first + f.nv) as usize].iter().map(|v| DVec3::from_array(*v)).collect();
                let mut c = vs.iter().copied().sum::<DVec3>() / vs.len() as f64;
                c += n * (f.offset - c.dot(n));
                let rad2 = vs.iter().map(|v| v.distance_squared(c)).fold(0.0, f64::max);
                out.push(Relay { surf: si, obj: sf.obj, mat: vm, nproj, normal: n, offset: f.offset, center: c, rad2 });
            }
            SurfKind::Ring => {
                let r = &g.rings[sf.index as usize];
                let n = DVec3::from_array(r.n);
                let c = DVec3::from_array(r.c);
                out.push(Relay { surf: si, obj: sf.obj, mat: vm, nproj, normal: n, offset: n.dot(c), center: c, rad2: r.r1 * r.r1 });
            }
            _ => {}
        }
    }
    out
}

type M4 = [[f64; 4]; 4];

fn multp3(p: DVec3, m: &M4) -> DVec3 {
    DVec3::new(
        p.x * m[0][0] + p.y * m[1][0] + p.z * m[2][0] + m[3][0],
        p.x * m[0][1] + p.y * m[1][1] + p.z * m[2][1] + m[3][1],
        p.x * m[0][2] + p.y * m[1][2] + p.z * m[2][2] + m[3][2],
    )
}

fn multv3(v: DVec3, m: &M4) -> DVec3 {
    DVec3::new(
        v.x * m[0][0] + v.y * m[1][0] + v.z * m[2][0],
        v.x * m[0][1] + v.y * m[1][1] + v.z * m[2][1],
        v.x * m[0][2] + v.y * m[1][2] + v.z * m[2][2],
    )
}

/// The mirror projection of source `s` in relay `o`, if the source is in front (`mir_proj`).
#[allow(clippy::approx_constant)] // Radiance's literal 1.12837917, kept as written
fn mir_proj(o: &Relay, s: &Source) -> Option<M4> {
    let od = o.offset;
    let offs = if s.flags & SDISTANT != 0 { 0.0 } else { od };
    let corr = if s.flags & SCIR != 0 {
        if s.flags & (SFLAT | SDISTANT) != 0 { 1.12837917 } else { 1.0 / 0.7236 }
    } else { 1.0 };
    let mut sc = s.sloc;
    let top = if s.flags & SFLAT != 0 { 1 } else { 2 };
    for i in (0..=top).rev() {
        if o.normal.dot(s.ss[i]) > offs { sc += s.ss[i] * corr; } else { sc -= s.ss[i] * corr; }
    }
    if sc.dot(o.normal) <= offs + FTINY { return None; }
    let nv = o.normal;
    let mut m = [[0.0; 4]; 4];
    for i in 0..4 { m[i][i] = 1.0; }
    for j in 0..3 {
        for i in 0..3 { m[i][j] -= 2.0 * nv[i] * nv[j]; }
        m[3][j] = 2.0 * od * nv[j];
    }
    Some(m)
}

/// Radiance's `getdisk` for relay `o` seen by source `sn`.
fn relay_disk(list: &[Source], relays: &[Relay], o: &Relay, sn: usize) -> f64 {
    let s = &list[sn];
    if s.flags & SVIRTUAL == 0 { return o.rad2; }
    let Some(prev) = relays.iter().find(|r| r.obj == s.obj) else { return o.rad2 };
    let rnrm = prev.normal;
    let roffs = prev.offset;
    let mut rd = rnrm.dot(s.sloc);
    if s.flags & SDISTANT == 0 { rd -= roffs; }
    let d = rnrm.dot(o.center) - roffs;
    if (d > 0.0) ^ (rd > 0.0) { return o.rad2; }
    if d * d >= o.rad2 { return 0.0; }
    let rdoto = rnrm.dot(o.normal);
    if d * d >= o.rad2 * (1.0 - rdoto * rdoto) { return 0.0; }
    o.rad2
}

/// What building virtual sources needs.
struct VCtx<'a> {
    world: &'a World,
    mods: &'a Modifiers,
    cal: &'a CalLibrary,
    relays: &'a [Relay],
}

/// The projection `n` of source `s` by relay `o` (the material's `vproj`).
fn relay_proj(vx: &VCtx, o: &Relay, s: &Source, n: usize, warnings: &mut Vec<String>) -> Option<M4> {
    match vx.mods.get(o.mat).map(|m| &m.kind) {
        Some(ModKind::Prism(p)) => {
            let hit = |org: DVec3, dir: DVec3| -> Option<Ray> {
                let h = vx.world.intersect_surface(o.surf, org, dir)?;
                let mut tr = Ray::primary(org, dir, DVec3::ZERO, DVec3::ZERO, 0.0);
                tr.rot = h.t;
                tr.rop = h.point;
                tr.ron = h.normal;
                tr.rod = h.rod;
                tr.uv = h.uv;
                tr.robj = h.obj;
                tr.rmod = h.modifier;
                tr.hit = Some(h);
                Some(tr)
            };
            match crate::m_direct::prism_proj(vx.cal, p, n, s.sloc, s.is_distant(), o.center, o.normal, o.offset, &hit) {
                Ok(pm) => pm,
                Err(()) => {
                    let ob = &vx.world.objects[o.mat as usize];
                    warnings.push(format!("{}: {}: projection compute error", ob.loc, ob.describe()));
                    None
                }
            }
        }
        _ => mir_proj(o, s),
    }
}

/// Add the virtual sources of source `sn` up to `nr` relays deep (`addvirtuals`).
/// Radiance's visibility pretest (`-dp`, `vstestvis()`) is not done: every
/// virtual source is kept and shadow-tested along its whole path, which is
/// Radiance's answer with `-dp 0`. The pretest is not only a cost: its random
/// samples over the relay (seeded from the clock under rtrace's default `-u+`)
/// can all miss a small occluder beyond it, and Radiance then clears SFOLLOW and
/// gives shadow rays that reach the relay the source's unoccluded value
/// (tests/prism_vs_radiance.rs, `prism2_local_source_and_mirror`).
fn add_virtuals(vx: &VCtx, list: &mut Vec<Source>, sn: usize, nr: i32, warnings: &mut Vec<String>) {
    if nr <= 0 || list[sn].flags & SSKIP != 0 { return; }
    for o in vx.relays {
        if o.obj == list[sn].obj { continue; }
        for n in 0..o.nproj {
            let Some(pm) = relay_proj(vx, o, &list[sn], n, warnings) else { continue };
            if is_ident4(&pm) {
                // Radiance's makevsrc() returns source 0 for a no-op projection,
                // and vproject() then relays source 0 again, one level deeper
                add_virtuals(vx, list, 0, nr - 1, warnings);
                continue;
            }
            if let Some(ns) = make_vsrc(vx.relays, list, o, sn, &pm, warnings) {
                list[ns].pn = n as u8;
                add_virtuals(vx, list, ns, nr - 1, warnings);
            }
        }
    }
}

fn is_ident4(m: &M4) -> bool {
    (0..4).all(|i| (0..4).all(|j| (m[i][j] - if i == j { 1.0 } else { 0.0 }).abs() <= FTINY))
}

fn make_vsrc(relays: &[Relay], list: &mut Vec<Source>, o: &Relay, sn: usize, pm: &M4, warnings: &mut Vec<String>) -> Option<usize> {
    let src = list[sn].clone();
    let mut nsflags = src.flags | SVIRTUAL | SSPOT | SFOLLOW;
    let maxrad2 = relay_disk(list, relays, o, sn);
    if maxrad2 <= FTINY { return None; }
    if src.spot.is_some() && src.flags & SVIRTUAL == 0 {
        warnings.push("virtual sources of spotlights are not supported yet; skipped".into());
        return None;
    }
    let nsloc;
    let mut nsnorm = DVec3::ZERO;
    let ourspot;
    if src.flags & SDISTANT != 0 {
        if src.flags & SPROX != 0 { return None; }
        nsloc = multv3(src.sloc, pm).normalize();
        ourspot = Spot { aim: o.center, siz: PI * maxrad2, flen: -1.0 };
        if src.spot.is_some() { return None; }
    } else {
        nsloc = multp3(src.sloc, pm);
        let mut aim = o.center - nsloc;
        let d = aim.length();
        if d == 0.0 { return None; }
        aim /= d;
        if src.flags & SPROX != 0 && d > src.prox { return None; }
        let dd = (maxrad2.sqrt() + src.srad) / d;
        let mut siz = 0.0;
        if dd < 1.0 - FTINY { siz = 2.0 * PI * (1.0 - (1.0 - dd * dd).sqrt()); } else { nsflags &= !SSPOT; }
        if src.spot.is_some() { return None; }
        ourspot = Spot { aim, siz, flen: 0.0 };
        if src.flags & SFLAT != 0 {
            nsnorm = multv3(src.snorm, pm).normalize();
            if nsflags & SSPOT != 0 {
                let dn = ourspot.aim.dot(nsnorm);
                let ok = dn > FTINY || { let d1 = 1.0 - ourspot.siz / (2.0 * PI); 1.0 - FTINY - dn * dn < d1 * d1 };
                if !ok { return None; }
            }
        }
    }
    let mut ss = [DVec3::ZERO; 3];
    ss[0] = multv3(src.ss[0], pm);
    ss[1] = multv3(src.ss[1], pm);
    if nsflags & SFLAT == 0 { ss[2] = multv3(src.ss[2], pm); }
    let v = Source {
        obj: o.obj, surf: o.surf, flags: nsflags, sloc: nsloc,
        snorm: if nsflags & SFLAT != 0 { nsnorm } else { src.snorm },
        ss, ss2: src.ss2, srad: src.srad, prox: src.prox,
        spot: if nsflags & SSPOT != 0 { Some(ourspot) } else { None },
        mat: o.mat, vnext: sn as i32, pn: 0,
    };
    list.push(v);
    Some(list.len() - 1)
}

fn setflatss(s: &mut Source, rng: &mut crate::rng::Rng) {
    let u = perp_fixed(s.snorm, rng);
    let mult = 0.5 * s.ss2.sqrt();
    s.ss[0] = u * mult;
    s.ss[1] = s.snorm.cross(s.ss[0]);
}

/// One source partition: centre and size in units of MAXSPART.
#[derive(Clone, Copy)]
pub(crate) struct Part {
    ct: [i32; 3],
    sz: [i32; 3],
}

impl Part {
    /// The whole source (Radiance's `nopart`).
    pub(crate) const WHOLE: Part = Part { ct: [0; 3], sz: [MAXSPART; 3] };
}

fn flt_partit(ro: DVec3, out: &mut Vec<Part>, mp: i32, cent: DVec3, u: DVec3, v: DVec3, du2: f64, dv2: f64, p: Part) {
    let d2 = ro.distance_squared(cent);
    if mp < 2 || (d2 >= du2 && d2 >= dv2) {
        out.push(p);
        return;
    }
    let (ax, nu, nv, ndu2, ndv2, half) = if du2 > dv2 {
        (0, u * 0.5, v, du2 * 0.25, dv2, u * 0.5)
    } else {
        (1, u, v * 0.5, du2, dv2 * 0.25, v * 0.5)
    };
    let mut lo = p;
    lo.sz[ax] >>= 1;
    lo.ct[ax] -= lo.sz[ax];
    let mut hi = p;
    hi.sz[ax] >>= 1;
    hi.ct[ax] += hi.sz[ax];
    flt_partit(ro, out, mp / 2, cent - half, nu, nv, ndu2, ndv2, lo);
    flt_partit(ro, out, mp / 2, cent + half, nu, nv, ndu2, ndv2, hi);
}

fn cyl_partit(ro: DVec3, out: &mut Vec<Part>, mp: i32, cent: DVec3, axis: DVec3, d2: f64, p: Part) {
    if mp < 2 || ro.distance_squared(cent) >= d2 {
        out.push(p);
        return;
    }
    let half = axis * 0.5;
    let mut lo = p;
    lo.sz[0] >>= 1;
    lo.ct[0] -= lo.sz[0];
    let mut hi = p;
    hi.sz[0] >>= 1;
    hi.ct[0] += hi.sz[0];
    cyl_partit(ro, out, mp / 2, cent - half, half, d2 * 0.25, lo);
    cyl_partit(ro, out, mp / 2, cent + half, half, d2 * 0.25, hi);
}

/// The buffers `direct` fills per call, kept in the thread's [`Tls`].
#[derive(Default)]
pub(crate) struct DirectBufs {
    cnts: Vec<Contrib>,
    parts: Vec<Part>,
    tail: Vec<f64>,
    /// The shadow ray, reused (a `Ray` is large: building one per call copied it).
    sr: Option<Box<Ray>>,
}

pub(crate) struct Contrib {
    sno: usize,
    coef: Color,
    val: Color,
    dir: DVec3,
    brt: f64,
}

impl Renderer {
    pub(crate) fn srcskip(&self, sn: usize, org: DVec3) -> bool {
        let s = &self.sources.list[sn];
        if s.flags & SSKIP != 0 { return true; }
        if s.flags & (SPROX | SDISTANT) == SPROX {
            return org.distance_squared(s.sloc) > (s.prox + s.srad).powi(2);
        }
        false
    }

    /// Partitions of source `sn` seen from `org` by a ray of weight `w`.
    fn partitions(&self, sn: usize, org: DVec3, w: f64, out: &mut Vec<Part>) {
        out.clear();
        let whole = Part::WHOLE;
        let s = &self.sources.list[sn];
        let ds = self.params.ds;
        if ds <= FTINY { out.push(whole); return; }
        if s.flags & SFLAT != 0 && s.flags & SDISTANT == 0 {
            if (org - s.sloc).dot(s.snorm) <= 0.0 { return; }
            let mut dv2 = 2.0 * w / ds;
            dv2 *= dv2;
            let du2 = dv2 * s.ss[0].dot(s.ss[0]);
            let dv2 = dv2 * s.ss[1].dot(s.ss[1]);
            flt_partit(org, out, MAXSPART, s.sloc, s.ss[0], s.ss[1], du2, dv2, whole);
        } else if s.flags & SCYL != 0 {
            let rad2 = 1.365 * s.ss[1].dot(s.ss[1]);
            let v = org - s.sloc;
            let mut dist2 = v.dot(s.ss[0]);
            let mut safedist2 = s.ss[0].dot(s.ss[0]);
            dist2 *= dist2 / safedist2;
            let dist2cent = v.dot(v);
            let dist2 = dist2cent - dist2;
            if dist2 <= rad2 { return; }
            safedist2 *= 4.0 * w * w / (ds * ds);
            if dist2 <= 4.0 * rad2 || dist2cent >= safedist2 { out.push(whole); return; }
            cyl_partit(org, out, MAXSPART, s.sloc, s.ss[0], safedist2, whole);
        } else {
            out.push(whole);
        }
    }

    /// Direction and solid angle of a sample on partition `p` of source `sn`,
    /// from `org`. Returns `None` for a rejected sample.
    #[allow(clippy::approx_constant)] // Radiance's literal 1.12837917 (correcting setflatss()), kept as written
    fn sample_dir(&self, sn: usize, p: &Part, org: DVec3, nparts: usize, t: &mut Tls) -> Option<(DVec3, f64, f64)> {
        let s = &self.sources.list[sn];
        let dj = self.params.dj;
        let mut vpos = [0.0f64; 3];
        if dj > FTINY {
            let n = if s.flags & SFLAT != 0 { 2 } else { 3 };
            for i in 0..n { vpos[i] = dj * (1.0 - 2.0 * t.rand()) * p.sz[i] as f64 / MAXSPART as f64; }
            // flat sources: Radiance puts the w coordinate at the middle (0.5), i.e. no offset
            if s.flags & SFLAT != 0 { vpos[2] = 0.0; }
        }
        for i in 0..3 { vpos[i] += p.ct[i] as f64 / MAXSPART as f64; }
        if s.flags & SCIR != 0 && (nparts > 1 || dj > 0.7) {
            let mut trim = [0.0; 3];
            if s.flags & (SFLAT | SDISTANT) != 0 {
                let d = 1.12837917;
                trim[0] = d * (1.0 - 0.5 * vpos[1] * vpos[1]).sqrt();
                trim[1] = d * (1.0 - 0.5 * vpos[0] * vpos[0]).sqrt();
            } else {
                let (a, b, c) = (vpos[0] * vpos[0], vpos[1] * vpos[1], vpos[2] * vpos[2]);
                let mx = a.max(b).max(c);
                let sum = a + b + c;
                let tv = if sum > FTINY * FTINY { (1.0 / 0.7236) * (mx / sum).sqrt() } else { 0.0 };
                trim = [tv; 3];
            }
            for i in 0..3 { vpos[i] *= trim[i]; }
        }
        let mut dir = s.sloc + s.ss[0] * vpos[0] + s.ss[1] * vpos[1] + s.ss[2] * vpos[2];
        if s.flags & SDISTANT == 0 { dir -= org; }
        let d = dir.length();
        if d == 0.0 { return None; }
        dir /= d;
        let mut dom;
        if s.flags & SFLAT != 0 {
            dom = -s.snorm.dot(dir) * (p.sz[0] * p.sz[1]) as f64 / (MAXSPART * MAXSPART) as f64;
        } else if s.flags & SCYL != 0 {
            let dv = s.ss[0];
            let x = dir.dot(dv);
            dom = (1.0 - x * x / dv.dot(dv)).max(0.0).sqrt() * p.sz[0] as f64 / MAXSPART as f64;
        } else {
            dom = (p.sz[0] * p.sz[1]) as f64 * p.sz[2] as f64 / (MAXSPART as f64).powi(3);
        }
        if s.flags & SDISTANT != 0 {
            dom *= s.ss2;
            return Some((dir, dom, FHUGE));
        }
        if dom <= 1e-4 { return None; }
        dom *= s.ss2 / (d * d);
        Some((dir, dom, d))
    }

    /// A sample direction and solid angle on partition `p` of source `sn` from
    /// `org`, with `srcray`'s spotlight and proximity checks; `None` if rejected.
    pub(crate) fn srcray_sample(&self, sn: usize, p: &Part, org: DVec3, nparts: usize, t: &mut Tls) -> Option<(DVec3, f64)> {
        let (dir, mut dom, d) = self.sample_dir(sn, p, org, nparts, t)?;
        let s = &self.sources.list[sn];
        if s.flags & SDISTANT != 0 {
            if let Some(sp) = &s.spot { if spotout_distant(sp, org, dir) { return None; } }
        } else {
            if s.flags & SPROX != 0 && d > s.prox { return None; }
            if let Some(sp) = &s.spot {
                if sp.siz < 2.0 * PI * (1.0 + sp.aim.dot(dir)) { return None; }
                dom *= d * d;
                let dd = d + sp.flen;
                dom /= dd * dd;
            }
        }
        Some((dir, dom))
    }

    /// Add the direct contribution of all sources to `r.rcol` (`direct`).
    /// `f(ldir, omega)` is the material's coefficient function.
    pub fn direct(&self, r: &mut Ray, f: &mut dyn FnMut(DVec3, f64) -> Color, t: &mut Tls) {
        if self.sources.ndirect == 0 { return; }
        let mut bufs = t.direct_pool.pop().unwrap_or_default();
        self.direct_in(r, f, t, &mut bufs);
        t.direct_pool.push(bufs);
    }

    fn direct_in(&self, r: &mut Ray, f: &mut dyn FnMut(DVec3, f64) -> Color, t: &mut Tls, bufs: &mut DirectBufs) {
        let DirectBufs { cnts, parts, tail, sr } = bufs;
        cnts.clear();
        let org = r.rop;
        let sr: &mut Ray = sr.get_or_insert_with(|| Box::new(Ray::blank()));
        for sn in 0..self.sources.list.len() {
            if self.srcskip(sn, org) { continue; }
            self.partitions(sn, org, r.weight, parts);
            let np = parts.len();
            for pi in 0..np {
                let p = parts[pi];
                let Some((dir, dom)) = self.srcray_sample(sn, &p, org, np, t) else { continue };
                let coef = f(dir, dom);
                if intens(coef) <= 0.0 { continue; }
                // potential: shade the source alone
                if !self.child_into(r, sr, SHADOW_SRC, None, t) { continue; }
                sr.rtype = RSHADOW;
                sr.crtype = r.crtype | RSHADOW;
                sr.dir = dir;
                sr.rsrc = sn as i32;
                sr.coef = coef;
                sr.eval = Eval::SrcValue;
                self.rayvalue(sr, t);
                let val = sr.rcol * coef;
                let brt = bright(val);
                cnts.push(Contrib { sno: sn, coef, val, dir, brt });
            }
        }
        cnts.retain(|c| c.brt > 0.0);
        let ncnts = cnts.len();
        if ncnts == 0 { return; }
        cnts.sort_by(|a, b| b.brt.partial_cmp(&a.brt).unwrap_or(std::cmp::Ordering::Equal));
        // tail sums
        tail.clear();
        tail.resize(ncnts + 1, 0.0);
        for i in (0..ncnts).rev() { tail[i] = tail[i + 1] + cnts[i].brt; }
        let nshadcheck = ((ncnts as f64).powf(self.params.dc) + 0.5) as usize;
        let ourthresh = self.params.dt / r.weight;
        let mut nhits = 0u32;
        let mut hwt = 0.0;
        let mut sn = 0;
        while sn < ncnts {
            if sn >= MINSHADCNT {
                let rem = if sn + nshadcheck >= ncnts { tail[sn] } else { tail[sn] - tail[sn + nshadcheck] };
                if rem < ourthresh * bright(r.rcol) { break; }
            }
            let c = &cnts[sn];
            let rt = if r.thrudir(c.dir) { TSHADOW } else { RSHADOW };
            let st = &mut t.src_stats[c.sno];
            st.1 += 1;
            if st.1 > 0xffff_fff0 { st.1 >>= 1; st.0 >>= 1; }
            let mut blocked = false;
            let mut val = c.val;
            if self.child_into(r, sr, rt, None, t) {
                sr.coef = c.coef;
                sr.dir = c.dir;
                sr.rsrc = c.sno as i32;
                sr.eval = Eval::Trace;
                sr.ron = -sr.dir;
                let src = &self.sources.list[c.sno];
                let hit = self.localhit(sr);
                if hit && (sr.robj != src.obj || src.flags & SFOLLOW != 0 || self.follow_sources) {
                    t.depth += 1;
                    self.raycont(sr, t);
                    t.depth -= 1;
                    if t.trace_out.is_some() { self.trace_record(&sr, t.depth, t); }
                    if mean(sr.rcol) <= FTINY {
                        blocked = true;
                    } else {
                        self.rayparticipate(sr, t);
                        val = sr.rcol * sr.coef;
                    }
                } else if !hit && self.follow_sources && src.is_distant() && t.trace_out.is_some()
                    && self.sources.sourcehit(self, sr) {
                    // -o...T: show the unobstructed shadow ray reaching its distant source
                    let m = sr.rmod;
                    t.depth += 1;
                    let shaded = self.rayshade(sr, m, t);
                    t.depth -= 1;
                    if shaded { self.trace_record(&sr, t.depth, t); }
                }
            }
            let sno = c.sno;
            if !blocked {
                r.rcol += val;
                cnts[sn].val = val;
                nhits += 1;
                t.src_stats[sno].0 += 1;
            }
            let st = t.src_stats[sno];
            hwt += st.0 as f64 / st.1 as f64;
            sn += 1;
        }
        let hwt = if hwt > FTINY { nhits as f64 / hwt } else { 0.5 };
        for c in &cnts[sn..] {
            let st = t.src_stats[c.sno];
            let prob = hwt * st.0 as f64 / st.1 as f64;
            r.rcol += if prob < 1.0 { c.val * prob } else { c.val };
        }
    }
}

/// Shadow ray type used for potentials (an RSHADOW that counts as a shadow ray).
const SHADOW_SRC: u32 = RSHADOW;

fn spotout_distant(sp: &Spot, org: DVec3, dir: DVec3) -> bool {
    let vd = sp.aim - org;
    let d = dir.dot(vd);
    let d = vd.dot(vd) - d * d;
    PI * d > sp.siz
}

#[allow(dead_code)]
fn _u(_: Color) -> f64 { mean(DVec3::ZERO) }
