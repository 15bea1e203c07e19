//! The flattened world: one global object table (top scene, then every
//! instanced octree and mesh, modifiers renumbered into the global space),
//! one [`Geometry`] per distinct octree/mesh (stored once however often it is
//! instanced), and nearest-hit queries with Radiance's tie rules.

use crate::bvh::{Aabb, Bvh};
use crate::bvh4::{hit4, Ray4, EMPTY};
use crate::surface::*;
use candela_scene::{mesh, octree, Cube, ObjType, Object, RayPath, Scene, SceneError, Xform};
use glam::DVec3;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// An instance of another geometry, with its transforms.
#[derive(Clone, Copy, Debug)]
pub struct InstRec {
    /// Index into [`World::geoms`].
    pub geom: u32,
    /// Local-to-world.
    pub fwd: Xform,
    /// World-to-local.
    pub inv: Xform,
    /// Modifier replacing all of the instance's materials, `NONE` to keep them.
    pub modifier: u32,
}

/// The surfaces of one scene (the top one, an instanced octree or a mesh) and their BVH.
#[derive(Clone, Debug, Default)]
pub struct Geometry {
    pub surfaces: Vec<Surface>,
    pub verts: Vec<[f64; 3]>,
    pub polys: Vec<PolyRec>,
    pub spheres: Vec<SphereRec>,
    pub cones: Vec<ConeRec>,
    pub rings: Vec<RingRec>,
    pub instances: Vec<InstRec>,
    pub mesh_tris: Vec<MeshTriRec>,
    pub mesh_verts: Vec<MeshVertRec>,
    pub bvh: Bvh,
    /// True if this geometry is a mesh with smoothing normals or uv.
    pub smooth: bool,
}

/// A nearest hit, in world space.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    pub t: f64,
    pub point: DVec3,
    /// Geometric normal, as the surface is oriented (not flipped toward the ray).
    pub normal: DVec3,
    /// `-dir · normal` (positive = front side).
    pub rod: f64,
    /// Global object number of the surface hit.
    pub obj: u32,
    /// Global modifier number after instance overrides (`NONE` = void).
    pub modifier: u32,
    /// Surface kind.
    pub kind: SurfKind,
    /// Mesh (u,v), else 0.
    pub uv: [f64; 2],
    /// Smoothed mesh normal (world), if any.
    pub smooth_normal: Option<DVec3>,
    /// Local-to-world transform of the instance(s) the surface is in, if any.
    pub xf: Option<Xform>,
}

/// Per-modifier flags the renderer provides for tie-breaking.
pub const FLAG_MATERIAL: u8 = 1;
/// The modifier's material is transparent (trans, glass, dielectric, ...).
pub const FLAG_TRANSPARENT: u8 = 2;

/// Everything the renderers need from the scene's geometry.
#[derive(Clone, Debug)]
pub struct World {
    /// Global object table; modifiers index this table.
    pub objects: Vec<Object>,
    /// Geometries; `geoms[0]` is the top-level scene.
    pub geoms: Vec<Geometry>,
    pub cube: Cube,
    /// Octree header lines (empty for .rad input).
    pub header: Vec<String>,
    /// `source` objects (distant), global numbers, in scene order.
    pub distant: Vec<u32>,
    /// Per global object: FLAG_* bits, filled by the renderer (`set_flags`).
    pub flags: Vec<u8>,
    /// Warnings found while flattening.
    pub warnings: Vec<String>,
}

fn err(o: &Object, msg: impl std::fmt::Display) -> SceneError {
    SceneError::at(&o.loc, format!("{}: {}", o.describe(), msg))
}

struct Builder {
    objects: Vec<Object>,
    geoms: Vec<Geometry>,
    cache: HashMap<PathBuf, (u32, u32)>, // path -> (geom, object offset)
    raypath: RayPath,
    warnings: Vec<String>,
    distant: Vec<u32>,
    depth: usize,
}

impl World {
    /// Flatten a scene. Instances and meshes are read along `raypath`.
    pub fn build(scene: Scene, raypath: &RayPath) -> Result<World, SceneError> {
        let mut b = Builder { objects: Vec::new(), geoms: vec![Geometry::default()], cache: HashMap::new(),
            raypath: raypath.clone(), warnings: Vec::new(), distant: Vec::new(), depth: 0 };
        let n = scene.objects.len();
        b.objects.extend(scene.objects);
        let g = b.flatten_range(0, n, true)?;
        b.geoms[0] = g;
        let bounds = b.geoms[0].bvh.bounds();
        let cube = match scene.cube {
            Some(c) => c,
            None => {
                if b.geoms[0].surfaces.is_empty() {
                    Cube { org: [-0.5; 3], size: 1.0 }
                } else {
                    candela_scene::cube::oconv_cube(bounds.min.to_array(), bounds.max.to_array())
                }
            }
        };
        let nobj = b.objects.len();
        Ok(World { objects: b.objects, geoms: b.geoms, cube, header: scene.header, distant: b.distant,
            flags: vec![0; nobj], warnings: b.warnings })
    }

    /// Nearest hit along a ray (unit `dir`) closer than `tmax`.
    pub fn intersect(&self, org: DVec3, dir: DVec3, tmax: f64) -> Option<Hit> {
        let mut hit = None;
        let mut best = Best { t: tmax, hit: &mut hit, found: false };
        self.intersect_geom(0, org, dir, None, NONE, &mut best);
        hit
    }

    /// Like [`World::intersect`], writing the hit into `out` (avoids copying a
    /// large `Hit` around); returns true on a hit.
    pub fn intersect_into(&self, org: DVec3, dir: DVec3, tmax: f64, out: &mut Option<Hit>) -> bool {
        // the slot keeps its old hit until a new one overwrites it in place (no new
        // Hit built and moved in: rays are reused, so the slot is usually full)
        let mut best = Best { t: tmax, hit: out, found: false };
        self.intersect_geom(0, org, dir, None, NONE, &mut best);
        if !best.found { *best.hit = None; }
        best.found
    }

    fn rank(&self, modifier: u32) -> u8 {
        if modifier == NONE { 0 } else {
            let f = self.flags.get(modifier as usize).copied().unwrap_or(FLAG_MATERIAL);
            if f & FLAG_MATERIAL == 0 { 0 } else if f & FLAG_TRANSPARENT != 0 { 1 } else { 2 }
        }
    }

    /// Should a new hit at `t` replace the current best (Radiance's `rayreject`, inverted)?
    fn better(&self, best: &Best, t: f64, rod: f64, modifier: u32) -> bool {
        if t <= FTINY || t > best.t + FTINY { return false; }
        let Some(h) = best.hit.as_ref().filter(|_| best.found) else { return true };
        if t < best.t - FTINY { return true; }
        let (rn, ro) = (self.rank(modifier), self.rank(h.modifier));
        if rn != ro { return rn > ro; }
        if (rod > 0.0) != (h.rod > 0.0) { return rod > 0.0; }
        let mo = if h.modifier == NONE { -1i64 } else { h.modifier as i64 };
        let mn = if modifier == NONE { -1i64 } else { modifier as i64 };
        mn > mo
    }

    fn intersect_geom(&self, gi: u32, org: DVec3, dir: DVec3, xf: Option<(&Xform, f64)>, override_mod: u32, best: &mut Best) {
        // `best.t` is in this geometry's local units when xf is Some: callers convert
        let g = &self.geoms[gi as usize];
        let wide = &g.bvh.wide;
        if wide.is_empty() { return; }
        let ray = Ray4::new(org.to_array(), dir.to_array());
        // the farthest a box may begin, in f32 and a little beyond (never nearer than f64's)
        // (below 1e30, which keeps empty slots unmet)
        let far = |t: f64| ((t + FTINY) * (1.0 + 1e-6)).min(1e29) as f32;
        // traversal stack, left uninitialised: zeroing it per call was a tenth of its time
        let mut stack = NodeStack::new();
        stack.push((0, 0.0));
        while let Some((code, tnear)) = stack.pop() {
            if tnear > far(best.t) { continue; }
            if code & LEAF != 0 {
                let n = &wide[((code & !LEAF) >> 2) as usize];
                let s = (code & 3) as usize;
                let prims = &g.bvh.wide_prims[n.child[s] as usize..(n.child[s] + n.count[s]) as usize];
                self.intersect_leaf(g, prims, org, dir, xf, override_mod, best);
                continue;
            }
            let n = &wide[code as usize];
            let (t, mut mask) = hit4(n, &ray, far(best.t));
            // the children met, farthest first on the stack (the nearest is popped next)
            let mut met = [(0.0f32, 0u32); 4];
            let mut k = 0;
            while mask != 0 {
                let s = mask.trailing_zeros() as usize;
                mask &= mask - 1;
                debug_assert!(n.child[s] != EMPTY);
                let c = if n.count[s] > 0 { LEAF | (code << 2) | s as u32 } else { n.child[s] };
                let mut j = k;
                while j > 0 && met[j - 1].0 < t[s] { met[j] = met[j - 1]; j -= 1; }
                met[j] = (t[s], c);
                k += 1;
            }
            for &(tc, c) in &met[..k] { stack.push((c, tc)); }
        }
    }

    /// The surfaces of one leaf against the ray, keeping the nearest in `best`.
    #[allow(clippy::too_many_arguments)]
    fn intersect_leaf(&self, g: &Geometry, prims: &[u32], org: DVec3, dir: DVec3, xf: Option<(&Xform, f64)>, override_mod: u32, best: &mut Best) {
        for &pi in prims {
            let s = &g.surfaces[pi as usize];
            let kind = s.kind();
            let modifier = if override_mod != NONE { override_mod } else { s.modifier };
            if kind == SurfKind::Instance {
                let inst = &g.instances[s.index as usize];
                let lo = inst.inv.point(org.to_array());
                let ld = DVec3::from_array(inst.inv.vector(dir.to_array()));
                let len = ld.length();
                if len == 0.0 { continue; }
                let ld = ld / len;
                // local distance = world distance * len
                let mut sub_hit = None;
                let mut sub = Best { t: best.t * len, hit: &mut sub_hit, found: false };
                let fwd = match xf { Some((outer, _)) => inst.fwd.then(outer), None => inst.fwd };
                let om = if override_mod != NONE { override_mod } else { inst.modifier };
                self.intersect_geom(inst.geom, DVec3::from_array(lo), ld, Some((&fwd, len)), om, &mut sub);
                if let Some(mut h) = sub_hit {
                    let tw = h.t / len;
                    // transform the hit to this geometry's space
                    h.point = DVec3::from_array(inst.fwd.point(h.point.to_array()));
                    h.normal = DVec3::from_array(inst.fwd.vector(h.normal.to_array())).normalize();
                    if let Some(sn) = h.smooth_normal {
                        h.smooth_normal = Some(DVec3::from_array(inst.fwd.vector(sn.to_array())).normalize());
                    }
                    h.t = tw;
                    h.rod = -dir.dot(h.normal);
                    // the full transform from this geometry to world space (outer instances included)
                    h.xf = Some(fwd);
                    if self.better(best, tw, h.rod, h.modifier) {
                        best.t = tw;
                        *best.hit = Some(h);
                        best.found = true;
                    }
                }
                continue;
            }
            let lh = match kind {
                SurfKind::Polygon => hit_polygon(&g.polys[s.index as usize], &g.verts, org, dir, best.t),
                SurfKind::Sphere | SurfKind::Bubble => hit_sphere(&g.spheres[s.index as usize], kind == SurfKind::Bubble, org, dir, best.t),
                SurfKind::Cone | SurfKind::Cup | SurfKind::Cylinder | SurfKind::Tube => hit_cone(&g.cones[s.index as usize], kind, org, dir, best.t),
                SurfKind::Ring => hit_ring(&g.rings[s.index as usize], org, dir, best.t),
                SurfKind::MeshTri => hit_meshtri(&g.mesh_tris[s.index as usize], &g.mesh_verts, org, dir, best.t),
                SurfKind::Instance => None,
            };
            let Some(lh) = lh else { continue };
            let rod = -dir.dot(lh.normal);
            if !self.better(best, lh.t, rod, modifier) { continue; }
            let mut uv = [0.0; 2];
            let mut smooth = None;
            if kind == SurfKind::MeshTri {
                let tri = &g.mesh_tris[s.index as usize];
                let [b1, b2] = lh.bary;
                let b0 = 1.0 - b1 - b2;
                let mv = |i: usize| &g.mesh_verts[tri.v[i] as usize];
                let (n0, n1, n2) = (v3(mv(0).n), v3(mv(1).n), v3(mv(2).n));
                if n0 != DVec3::ZERO && n1 != DVec3::ZERO && n2 != DVec3::ZERO {
                    let n = (n0 * b0 + n1 * b1 + n2 * b2).normalize_or_zero();
                    if n != DVec3::ZERO { smooth = Some(n); }
                }
                for k in 0..2 { uv[k] = mv(0).uv[k] * b0 + mv(1).uv[k] * b1 + mv(2).uv[k] * b2; }
            }
            best.t = lh.t;
            best.found = true;
            let point = org + dir * lh.t;
            match best.hit {
                // update in place: a Hit is large, and candidates are frequent
                Some(h) => {
                    h.t = lh.t; h.point = point; h.normal = lh.normal; h.rod = rod; h.obj = s.obj;
                    h.modifier = modifier; h.kind = kind; h.uv = uv; h.smooth_normal = smooth;
                    match (xf, &mut h.xf) {
                        (None, hx) => { if hx.is_some() { *hx = None; } }
                        (Some((x, _)), hx) => *hx = Some(*x),
                    }
                }
                None => *best.hit = Some(Hit { t: lh.t, point, normal: lh.normal, rod, obj: s.obj,
                    modifier, kind, uv, smooth_normal: smooth, xf: xf.map(|(x, _)| *x) }),
            }
        }
    }

    /// Intersect one top-level surface only (for aiming at light sources).
    pub fn intersect_surface(&self, surf: usize, org: DVec3, dir: DVec3) -> Option<Hit> {
        let g = &self.geoms[0];
        let s = g.surfaces.get(surf)?;
        let kind = s.kind();
        let lh = match kind {
            SurfKind::Polygon => hit_polygon(&g.polys[s.index as usize], &g.verts, org, dir, FHUGE_T),
            SurfKind::Sphere | SurfKind::Bubble => hit_sphere(&g.spheres[s.index as usize], kind == SurfKind::Bubble, org, dir, FHUGE_T),
            SurfKind::Cone | SurfKind::Cup | SurfKind::Cylinder | SurfKind::Tube => hit_cone(&g.cones[s.index as usize], kind, org, dir, FHUGE_T),
            SurfKind::Ring => hit_ring(&g.rings[s.index as usize], org, dir, FHUGE_T),
            _ => None,
        }?;
        let rod = -dir.dot(lh.normal);
        Some(Hit { t: lh.t, point: org + dir * lh.t, normal: lh.normal, rod, obj: s.obj, modifier: s.modifier,
            kind, uv: [0.0; 2], smooth_normal: None, xf: None })
    }

    /// Index of the top-level surface made from global object `obj`, if any.
    pub fn surface_of_object(&self, obj: u32) -> Option<usize> {
        self.geoms[0].surfaces.iter().position(|s| s.obj == obj && s.kind() != SurfKind::Instance)
    }

    /// Bounding box of the top-level geometry.
    pub fn bounds(&self) -> Aabb { self.geoms[0].bvh.bounds() }

    /// Set tie-breaking flags for a modifier (global object number).
    pub fn set_flags(&mut self, obj: usize, flags: u8) { if obj < self.flags.len() { self.flags[obj] = flags; } }

    /// Count of surfaces by kind over the whole world (instances counted once).
    pub fn surface_count(&self) -> usize { self.geoms.iter().map(|g| g.surfaces.len()).sum() }
}

const FHUGE_T: f64 = 1e10;

/// A wide-BVH stack entry's leaf mark: the rest is (wide node << 2 | slot).
const LEAF: u32 = 1 << 31;

/// The BVH traversal stack: (node or leaf code, entry distance); past [`NodeStack::CAP`]
/// entries it spills to the heap (a deep tree is slower, never wrong).
struct NodeStack {
    items: [std::mem::MaybeUninit<(u32, f32)>; NodeStack::CAP],
    len: usize,
    spill: Vec<(u32, f32)>,
}

impl NodeStack {
    const CAP: usize = 96;
    #[inline]
    fn new() -> NodeStack {
        // SAFETY: an array of MaybeUninit needs no initialisation (written as one uninit
        // value: the element-wise form was compiled to a 760-byte memset per call)
        let items = unsafe { std::mem::MaybeUninit::<[std::mem::MaybeUninit<(u32, f32)>; NodeStack::CAP]>::uninit().assume_init() };
        NodeStack { items, len: 0, spill: Vec::new() }
    }
    #[inline]
    fn push(&mut self, v: (u32, f32)) {
        if self.len < Self::CAP { self.items[self.len] = std::mem::MaybeUninit::new(v); self.len += 1; } else { self.spill.push(v); }
    }
    #[inline]
    fn pop(&mut self) -> Option<(u32, f32)> {
        if let Some(v) = self.spill.pop() { return Some(v); }
        if self.len == 0 { return None; }
        self.len -= 1;
        // SAFETY: every slot below `len` was written by `push`
        Some(unsafe { self.items[self.len].assume_init() })
    }
}

struct Best<'a> {
    t: f64,
    /// The caller's slot, updated in place (a `Hit` is large: no copies per candidate);
    /// it may hold an earlier ray's hit until `found`.
    hit: &'a mut Option<Hit>,
    /// A hit of this search is in `hit`.
    found: bool,
}

impl Builder {
    /// Flatten objects `[start, end)` of the global table into a geometry.
    fn flatten_range(&mut self, start: usize, end: usize, top: bool) -> Result<Geometry, SceneError> {
        let mut g = Geometry::default();
        let mut boxes = Vec::new();
        for id in start..end {
            let o = self.objects[id].clone();
            let modifier = o.modifier.map(|m| m as u32).unwrap_or(NONE);
            let obj = id as u32;
            match o.otype {
                ObjType::Source if top => { self.distant.push(obj); }
                ObjType::Polygon => {
                    let nv0 = o.fargs.len() / 3;
                    let mut vs: Vec<[f64; 3]> = (0..nv0).map(|i| [o.fargs[3 * i], o.fargs[3 * i + 1], o.fargs[3 * i + 2]]).collect();
                    if vs.len() > 3 && (v3(vs[0]) - v3(vs[vs.len() - 1])).length_squared() <= FTINY * FTINY { vs.pop(); }
                    let v0 = v3(vs[0]);
                    let mut n = DVec3::ZERO;
                    let mut e1 = v3(vs[1]) - v0;
                    for v in &vs[2..] {
                        let e2 = v3(*v) - v0;
                        n += e1.cross(e2);
                        e1 = e2;
                    }
                    let area2 = n.length();
                    if area2 == 0.0 {
                        self.warnings.push(format!("{}: {} has zero area", o.loc, o.describe()));
                        continue;
                    }
                    n /= area2;
                    let offset = vs.iter().map(|v| n.dot(v3(*v))).sum::<f64>() / vs.len() as f64;
                    let axis = if n.z.abs() > n.x.abs().max(n.y.abs()) { 2 } else if n.y.abs() > n.x.abs() { 1 } else { 0 };
                    let mut bb = Aabb::EMPTY;
                    for v in &vs { bb.add_point(v3(*v)); }
                    let first = g.verts.len() as u32;
                    let nv = vs.len() as u32;
                    g.verts.extend(vs);
                    let pi = g.polys.len() as u32;
                    g.polys.push(PolyRec { normal: n.to_array(), offset, area: 0.5 * area2, first, nv, axis, _pad: 0 });
                    g.surfaces.push(Surface { kind: SurfKind::Polygon as u32, index: pi, obj, modifier });
                    boxes.push(bb);
                }
                ObjType::Sphere | ObjType::Bubble => {
                    let a = &o.fargs;
                    let mut kind = if o.otype == ObjType::Sphere { SurfKind::Sphere } else { SurfKind::Bubble };
                    let mut r = a[3];
                    if r < -FTINY {
                        self.warnings.push(format!("{}: {} has negative radius", o.loc, o.describe()));
                        kind = if kind == SurfKind::Sphere { SurfKind::Bubble } else { SurfKind::Sphere };
                        r = -r;
                        self.objects[id].otype = if kind == SurfKind::Sphere { ObjType::Sphere } else { ObjType::Bubble };
                        self.objects[id].fargs[3] = r;
                    } else if r <= FTINY {
                        return Err(err(&o, "zero radius"));
                    }
                    let c = DVec3::new(a[0], a[1], a[2]);
                    let si = g.spheres.len() as u32;
                    g.spheres.push(SphereRec { c: c.to_array(), r });
                    g.surfaces.push(Surface { kind: kind as u32, index: si, obj, modifier });
                    boxes.push(Aabb { min: c - r, max: c + r });
                }
                ObjType::Cone | ObjType::Cup | ObjType::Cylinder | ObjType::Tube => {
                    let Some((rec, kind)) = self.make_cone(id)? else { continue };
                    let p0 = v3(rec.p0);
                    let p1 = p0 + v3(rec.axis) * rec.len;
                    let rm = rec.r0.max(rec.r1);
                    let mut bb = Aabb::EMPTY;
                    bb.add_point(p0 - rm);
                    bb.add_point(p0 + rm);
                    bb.add_point(p1 - rm);
                    bb.add_point(p1 + rm);
                    let ci = g.cones.len() as u32;
                    g.cones.push(rec);
                    g.surfaces.push(Surface { kind: kind as u32, index: ci, obj, modifier });
                    boxes.push(bb);
                }
                ObjType::Ring => {
                    let a = &o.fargs;
                    let (mut r0, mut r1) = (a[6], a[7]);
                    if r0 < -FTINY || r1 < -FTINY { return Err(err(&o, "illegal radii")); }
                    if r0 > r1 { std::mem::swap(&mut r0, &mut r1); }
                    if r1 - r0 <= FTINY { return Err(err(&o, "illegal radii")); }
                    let n = DVec3::new(a[3], a[4], a[5]);
                    if n.length() == 0.0 { self.warnings.push(format!("{}: {} has unknown orientation", o.loc, o.describe())); continue; }
                    let n = n.normalize();
                    let c = DVec3::new(a[0], a[1], a[2]);
                    let ri = g.rings.len() as u32;
                    g.rings.push(RingRec { c: c.to_array(), n: n.to_array(), r0: r0.max(0.0), r1 });
                    g.surfaces.push(Surface { kind: SurfKind::Ring as u32, index: ri, obj, modifier });
                    // extent in the plane along each axis: r1*sqrt(1-n_i^2)
                    let e = DVec3::new((1.0 - n.x * n.x).max(0.0).sqrt(), (1.0 - n.y * n.y).max(0.0).sqrt(), (1.0 - n.z * n.z).max(0.0).sqrt()) * r1;
                    boxes.push(Aabb { min: c - e, max: c + e });
                }
                ObjType::Instance | ObjType::Mesh => {
                    let (child, bb_local) = self.load_child(&o)?;
                    let (xf, used) = {
                        let words: Vec<&str> = o.sargs[1..].iter().map(|s| s.as_str()).collect();
                        Xform::parse(&words).map_err(|e| err(&o, format!("bad transform: {e}")))?
                    };
                    if used + 1 != o.sargs.len() { return Err(err(&o, "bad transform arguments")); }
                    let inv = xf.inverse();
                    let mut bb = Aabb::EMPTY;
                    for c in 0..8 {
                        let p = [if c & 1 == 0 { bb_local.min.x } else { bb_local.max.x },
                            if c & 2 == 0 { bb_local.min.y } else { bb_local.max.y },
                            if c & 4 == 0 { bb_local.min.z } else { bb_local.max.z }];
                        bb.add_point(DVec3::from_array(xf.point(p)));
                    }
                    let ii = g.instances.len() as u32;
                    g.instances.push(InstRec { geom: child, fwd: xf, inv, modifier });
                    g.surfaces.push(Surface { kind: SurfKind::Instance as u32, index: ii, obj, modifier });
                    boxes.push(bb);
                }
                _ => {}
            }
        }
        g.bvh = Bvh::build(&boxes);
        Ok(g)
    }

    fn make_cone(&mut self, id: usize) -> Result<Option<(ConeRec, SurfKind)>, SceneError> {
        let o = self.objects[id].clone();
        let a = &o.fargs;
        let mut p0 = DVec3::new(a[0], a[1], a[2]);
        let mut p1 = DVec3::new(a[3], a[4], a[5]);
        let mut kind = match o.otype { ObjType::Cone => SurfKind::Cone, ObjType::Cup => SurfKind::Cup,
            ObjType::Cylinder => SurfKind::Cylinder, _ => SurfKind::Tube };
        let (r0, r1);
        if matches!(kind, SurfKind::Cylinder | SurfKind::Tube) {
            let mut r = a[6];
            if r < -FTINY {
                self.warnings.push(format!("{}: {} has negative radius", o.loc, o.describe()));
                kind = if kind == SurfKind::Cylinder { SurfKind::Tube } else { SurfKind::Cylinder };
                r = -r;
            } else if r <= FTINY {
                return Err(err(&o, "illegal radii"));
            }
            r0 = r; r1 = r;
        } else {
            let sg = |x: f64| if x < -FTINY { -1 } else if x > FTINY { 1 } else { 0 };
            let (s0, s1) = (sg(a[6]), sg(a[7]));
            if s0 + s1 == 0 { return Err(err(&o, "illegal radii")); }
            if s0 < 0 || s1 < 0 {
                self.warnings.push(format!("{}: {} has negative radii", o.loc, o.describe()));
                kind = if kind == SurfKind::Cone { SurfKind::Cup } else { SurfKind::Cone };
            }
            let (mut a6, mut a7) = (a[6] * s0 as f64, a[7] * s1 as f64);
            if a7 - a6 > FTINY {
            } else if a6 - a7 > FTINY {
                std::mem::swap(&mut p0, &mut p1);
                std::mem::swap(&mut a6, &mut a7);
            } else {
                kind = if kind == SurfKind::Cone { SurfKind::Cylinder } else { SurfKind::Tube };
            }
            r0 = a6; r1 = a7;
        }
        let ad = p1 - p0;
        let len = ad.length();
        if len == 0.0 {
            self.warnings.push(format!("{}: {} has unknown orientation", o.loc, o.describe()));
            return Ok(None);
        }
        let slant = if matches!(kind, SurfKind::Cone | SurfKind::Cup) { ((r1 - r0).powi(2) + len * len).sqrt() } else { len };
        Ok(Some((ConeRec { p0: p0.to_array(), axis: (ad / len).to_array(), len, r0, r1, slant }, kind)))
    }

    /// Load (once) the octree or mesh an instance/mesh object names; returns
    /// the geometry index and its local bounds.
    fn load_child(&mut self, o: &Object) -> Result<(u32, Aabb), SceneError> {
        let name = &o.sargs[0];
        let path = self.raypath.find(name).ok_or_else(|| err(o, format!("cannot find {} file \"{}\"", o.otype.name(), name)))?;
        if let Some(&(gi, _)) = self.cache.get(&path) {
            return Ok((gi, self.geoms[gi as usize].bvh.bounds()));
        }
        if self.depth > 16 { return Err(err(o, "instances nested too deeply")); }
        let offset = self.objects.len();
        let gi = self.geoms.len() as u32;
        self.geoms.push(Geometry::default());
        self.depth += 1;
        let g = if o.otype == ObjType::Instance {
            let scene = load_octree_scene(&path).map_err(|e| err(o, e))?;
            let n = scene.objects.len();
            for mut ob in scene.objects {
                ob.modifier = ob.modifier.map(|m| m + offset);
                ob.alias_of = ob.alias_of.map(|m| m + offset);
                self.objects.push(ob);
            }
            self.flatten_range(offset, offset + n, false)?
        } else {
            let m = mesh::read_mesh(&path).map_err(|e| err(o, e))?;
            self.flatten_mesh(m, offset)
        };
        self.depth -= 1;
        let bb = g.bvh.bounds();
        self.geoms[gi as usize] = g;
        self.cache.insert(path, (gi, offset as u32));
        Ok((gi, bb))
    }

    fn flatten_mesh(&mut self, m: mesh::Mesh, offset: usize) -> Geometry {
        let nmat = m.materials.len();
        for mut ob in m.materials {
            ob.modifier = ob.modifier.map(|x| x + offset);
            ob.alias_of = ob.alias_of.map(|x| x + offset);
            self.objects.push(ob);
        }
        let _ = nmat;
        let mut g = Geometry::default();
        g.mesh_verts = m.vertices.iter().map(|v| MeshVertRec { p: v.p, n: v.n.unwrap_or([0.0; 3]), uv: v.uv.unwrap_or([0.0; 2]) }).collect();
        g.smooth = m.vertices.iter().any(|v| v.n.is_some() || v.uv.is_some());
        let mut boxes = Vec::with_capacity(m.triangles.len());
        for t in &m.triangles {
            let p: Vec<DVec3> = t.v.iter().map(|&i| v3(g.mesh_verts[i as usize].p)).collect();
            let n = (p[1] - p[0]).cross(p[2] - p[0]);
            let l = n.length();
            if l == 0.0 { continue; }
            let n = n / l;
            let offset_d = n.dot(p[0]);
            let ti = g.mesh_tris.len() as u32;
            g.mesh_tris.push(MeshTriRec { v: t.v, _pad: 0, normal: n.to_array(), offset: offset_d });
            let modifier = t.mat.map(|mi| (offset + mi as usize) as u32).unwrap_or(NONE);
            // Radiance names a mesh triangle's object as the mesh's own; we store the material
            g.surfaces.push(Surface { kind: SurfKind::MeshTri as u32, index: ti, obj: modifier, modifier });
            let mut bb = Aabb::EMPTY;
            for q in &p { bb.add_point(*q); }
            boxes.push(bb);
        }
        g.bvh = Bvh::build(&boxes);
        g
    }
}

/// Read an instanced octree's scene (frozen or re-read from its file list).
pub fn load_octree_scene(path: &Path) -> Result<Scene, SceneError> {
    let oct = octree::read_octree(path)?;
    match oct.objects {
        Some(objects) => Ok(Scene { objects, header: oct.header, cube: Some(oct.cube), base_dir: PathBuf::from(".") }),
        None => {
            let args: Vec<String> = oct.files.clone();
            let mut s = candela_scene::load_scene(&args)?;
            s.cube = Some(oct.cube);
            Ok(s)
        }
    }
}
