//! Flat, analytic surface records (one per Radiance geometry type) and their
//! ray intersection, following Radiance's `o_face.c`, `sphere.c`, `o_cone.c`.
//! All records are plain `#[repr(C)]` data in double precision.

use bytemuck::{Pod, Zeroable};
use glam::DVec3;

/// Radiance's FTINY.
pub const FTINY: f64 = 1e-7;

/// Kind of a flat surface.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum SurfKind {
    Polygon = 0,
    Sphere = 1,
    Bubble = 2,
    Cone = 3,
    Cup = 4,
    Cylinder = 5,
    Tube = 6,
    Ring = 7,
    Instance = 8,
    MeshTri = 9,
}

impl SurfKind {
    fn from_u32(k: u32) -> SurfKind {
        match k {
            0 => SurfKind::Polygon, 1 => SurfKind::Sphere, 2 => SurfKind::Bubble, 3 => SurfKind::Cone,
            4 => SurfKind::Cup, 5 => SurfKind::Cylinder, 6 => SurfKind::Tube, 7 => SurfKind::Ring,
            8 => SurfKind::Instance, _ => SurfKind::MeshTri,
        }
    }
}

/// One surface in a geometry: kind, index into the kind's record array, and
/// the global object number and modifier it came from.
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
#[repr(C)]
pub struct Surface {
    pub kind: u32,
    pub index: u32,
    /// Global object number (for names in output, and the object's own identity).
    pub obj: u32,
    /// Global modifier object number, `NONE` for void.
    pub modifier: u32,
}

/// Marker for "no object / void".
pub const NONE: u32 = u32::MAX;

impl Surface {
    /// The kind as an enum.
    pub fn kind(&self) -> SurfKind { SurfKind::from_u32(self.kind) }
}

/// A polygon: plane and vertex range (vertices in `Geometry::verts`).
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
#[repr(C)]
pub struct PolyRec {
    pub normal: [f64; 3],
    pub offset: f64,
    pub area: f64,
    pub first: u32,
    pub nv: u32,
    /// Dominant normal axis (0,1,2).
    pub axis: u32,
    pub _pad: u32,
}

/// A sphere or bubble.
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
#[repr(C)]
pub struct SphereRec {
    pub c: [f64; 3],
    pub r: f64,
}

/// A cone, cup, cylinder or tube: base point `p0` (the smaller radius end for
/// cones), unit axis, axis length, radii at p0 and p1, and slant length.
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
#[repr(C)]
pub struct ConeRec {
    pub p0: [f64; 3],
    pub axis: [f64; 3],
    pub len: f64,
    pub r0: f64,
    pub r1: f64,
    pub slant: f64,
}

/// A ring (annulus): centre, unit normal, inner and outer radius.
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
#[repr(C)]
pub struct RingRec {
    pub c: [f64; 3],
    pub n: [f64; 3],
    pub r0: f64,
    pub r1: f64,
}

/// A mesh triangle: three vertex indices into `Geometry::mesh_verts`.
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
#[repr(C)]
pub struct MeshTriRec {
    pub v: [u32; 3],
    pub _pad: u32,
    pub normal: [f64; 3],
    pub offset: f64,
}

/// A mesh vertex (position, smoothing normal or zero, uv).
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
#[repr(C)]
pub struct MeshVertRec {
    pub p: [f64; 3],
    pub n: [f64; 3],
    pub uv: [f64; 2],
}

/// Result of intersecting one surface: distance and front/back hint.
#[derive(Clone, Copy, Debug)]
pub struct LocalHit {
    pub t: f64,
    /// Geometric normal (surface orientation) at the hit.
    pub normal: DVec3,
    /// Barycentric/uv data for mesh triangles: (b1, b2).
    pub bary: [f64; 2],
}

#[inline]
pub fn v3(a: [f64; 3]) -> DVec3 { DVec3::from_array(a) }

/// Real roots of `a t² + b t + c`, ascending (Radiance's `quadratic`).
pub fn quadratic(a: f64, b: f64, c: f64) -> ([f64; 2], usize) {
    let first;
    if a < -FTINY { first = 1; } else if a > FTINY { first = 0; } else if b.abs() > FTINY {
        return ([-c / b, 0.0], 1);
    } else {
        return ([0.0; 2], 0);
    }
    let b = 0.5 * b;
    let disc = b * b - a * c;
    if disc < -FTINY * FTINY { return ([0.0; 2], 0); }
    if disc <= FTINY * FTINY { return ([-b / a, 0.0], 1); }
    let d = disc.sqrt();
    let mut r = [0.0; 2];
    r[first] = (-b - d) / a;
    r[1 - first] = (-b + d) / a;
    (r, 2)
}

/// Point-in-polygon crossing test in the plane of the dominant axis (`inface`).
pub fn inface(p: DVec3, verts: &[[f64; 3]], axis: usize) -> bool {
    let xi = (axis + 1) % 3;
    let yi = (xi + 1) % 3;
    let (x, y) = (p[xi], p[yi]);
    let n = verts.len();
    let eq = |a: f64, b: f64| (a - b).abs() <= FTINY;
    let mut ncross = 0u32;
    let mut p0 = verts[n - 1];
    for &p1 in verts {
        if eq(p0[yi], y) && eq(p1[yi], y) && ((p0[xi] > x) ^ (p1[xi] > x)) {
            return true;
        }
        if (p0[yi] > y) ^ (p1[yi] > y) {
            let tst = (p0[xi] > x) as u32 + (p1[xi] > x) as u32;
            if tst == 2 {
                ncross += 1;
            } else if tst == 1 {
                let pa = (p0[yi] - y) * (p1[xi] - x);
                let pb = (p0[xi] - x) * (p1[yi] - y);
                if eq(pa, pb) { return true; }
                ncross += ((p1[yi] > p0[yi]) ^ (pa > pb)) as u32;
            } else if eq(p0[xi], x) && eq(p1[xi], x) {
                return true;
            }
        }
        p0 = p1;
    }
    ncross & 1 == 1
}

/// Polygon intersection (`o_face`). `tmax` is the current best distance.
pub fn hit_polygon(f: &PolyRec, verts: &[[f64; 3]], org: DVec3, dir: DVec3, tmax: f64) -> Option<LocalHit> {
    let n = v3(f.normal);
    let rdot = -dir.dot(n);
    if rdot.abs() <= FTINY { return None; }
    let t = (org.dot(n) - f.offset) / rdot;
    if t <= FTINY || t > tmax + FTINY { return None; }
    let p = org + dir * t;
    let vs = &verts[f.first as usize..(f.first + f.nv) as usize];
    if !inface(p, vs, f.axis as usize) { return None; }
    Some(LocalHit { t, normal: n, bary: [0.0; 2] })
}

/// Sphere or bubble intersection (`o_sphere`).
pub fn hit_sphere(s: &SphereRec, inward: bool, org: DVec3, dir: DVec3, tmax: f64) -> Option<LocalHit> {
    let c = v3(s.c);
    let oc = org - c;
    let (roots, nr) = quadratic(dir.dot(dir), 2.0 * dir.dot(oc), oc.dot(oc) - s.r * s.r);
    let t = roots[..nr].iter().copied().find(|&t| t > FTINY)?;
    if t > tmax + FTINY { return None; }
    let a = if inward { -s.r } else { s.r };
    let p = org + dir * t;
    Some(LocalHit { t, normal: (p - c) / a, bary: [0.0; 2] })
}

/// Cone, cup, cylinder or tube intersection (`o_cone`), in world space.
pub fn hit_cone(co: &ConeRec, kind: SurfKind, org: DVec3, dir: DVec3, tmax: f64) -> Option<LocalHit> {
    let ax = v3(co.axis);
    let p0 = v3(co.p0);
    let w = org - p0;
    let dh = dir.dot(ax);
    let wh = w.dot(ax);
    let dp = dir - ax * dh;
    let wp = w - ax * wh;
    let is_cone = matches!(kind, SurfKind::Cone | SurfKind::Cup);
    let k = if is_cone { (co.r1 - co.r0) / co.len } else { 0.0 };
    let rr = co.r0 + k * wh;
    let a = dp.dot(dp) - k * k * dh * dh;
    let b = 2.0 * (wp.dot(dp) - k * dh * rr);
    let c = wp.dot(wp) - rr * rr;
    let (roots, nr) = quadratic(a, b, c);
    let inward = matches!(kind, SurfKind::Cup | SurfKind::Tube);
    for &t in &roots[..nr] {
        if t <= FTINY { continue; }
        if t > tmax + FTINY { break; }
        let p = org + dir * t;
        let rel = p - p0;
        let h = rel.dot(ax);
        if h < 0.0 || h > co.len { continue; }
        let radial = rel - ax * h;
        let mut n;
        if is_cone {
            let rad = co.r0 + h * (co.r1 - co.r0) / co.len;
            if rad <= 0.0 { continue; }
            n = (radial / rad * co.len - ax * (co.r1 - co.r0)) / co.slant;
        } else {
            n = radial / co.r0;
        }
        if inward { n = -n; }
        let l2 = n.dot(n);
        if !(1.0 - FTINY..=1.0 + FTINY).contains(&l2) { n *= 1.0 / (0.5 + 0.5 * l2); }
        return Some(LocalHit { t, normal: n, bary: [0.0; 2] });
    }
    None
}

/// Ring intersection.
pub fn hit_ring(r: &RingRec, org: DVec3, dir: DVec3, tmax: f64) -> Option<LocalHit> {
    let n = v3(r.n);
    let dn = dir.dot(n);
    if dn.abs() <= FTINY { return None; }
    let t = (v3(r.c) - org).dot(n) / dn;
    if t <= FTINY || t > tmax + FTINY { return None; }
    let p = org + dir * t - v3(r.c);
    let d2 = p.dot(p) - p.dot(n).powi(2);
    if d2 > r.r1 * r.r1 || d2 < r.r0 * r.r0 { return None; }
    Some(LocalHit { t, normal: n, bary: [0.0; 2] })
}

/// Mesh triangle intersection (plane + barycentric inside test, edges inclusive).
pub fn hit_meshtri(tri: &MeshTriRec, mv: &[MeshVertRec], org: DVec3, dir: DVec3, tmax: f64) -> Option<LocalHit> {
    let n = v3(tri.normal);
    let rdot = -dir.dot(n);
    if rdot.abs() <= FTINY { return None; }
    let t = (org.dot(n) - tri.offset) / rdot;
    if t <= FTINY || t > tmax + FTINY { return None; }
    let p = org + dir * t;
    let a = v3(mv[tri.v[0] as usize].p);
    let b = v3(mv[tri.v[1] as usize].p);
    let c = v3(mv[tri.v[2] as usize].p);
    let e1 = b - a;
    let e2 = c - a;
    let q = p - a;
    let d00 = e1.dot(e1);
    let d01 = e1.dot(e2);
    let d11 = e2.dot(e2);
    let d20 = q.dot(e1);
    let d21 = q.dot(e2);
    let den = d00 * d11 - d01 * d01;
    if den.abs() < 1e-300 { return None; }
    let b1 = (d11 * d20 - d01 * d21) / den;
    let b2 = (d00 * d21 - d01 * d20) / den;
    let eps = 1e-9;
    if b1 < -eps || b2 < -eps || b1 + b2 > 1.0 + eps { return None; }
    Some(LocalHit { t, normal: n, bary: [b1, b2] })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn square_polygon_and_edges() {
        let verts = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]];
        let f = PolyRec { normal: [0.0, 0.0, 1.0], offset: 0.0, area: 1.0, first: 0, nv: 4, axis: 2, _pad: 0 };
        let h = hit_polygon(&f, &verts, DVec3::new(0.5, 0.5, 1.0), DVec3::new(0.0, 0.0, -1.0), 1e10).unwrap();
        assert!((h.t - 1.0).abs() < 1e-12);
        assert!(hit_polygon(&f, &verts, DVec3::new(1.5, 0.5, 1.0), DVec3::new(0.0, 0.0, -1.0), 1e10).is_none());
        // concave L shape
        let l = [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [2.0, 1.0, 0.0], [1.0, 1.0, 0.0], [1.0, 2.0, 0.0], [0.0, 2.0, 0.0]];
        assert!(inface(DVec3::new(0.5, 1.5, 0.0), &l, 2));
        assert!(!inface(DVec3::new(1.5, 1.5, 0.0), &l, 2));
    }

    #[test]
    fn sphere_inside_and_out() {
        let s = SphereRec { c: [0.0; 3], r: 1.0 };
        let h = hit_sphere(&s, false, DVec3::new(0.0, 0.0, 5.0), DVec3::new(0.0, 0.0, -1.0), 1e10).unwrap();
        assert!((h.t - 4.0).abs() < 1e-12 && h.normal.z > 0.99);
        let h = hit_sphere(&s, false, DVec3::ZERO, DVec3::X, 1e10).unwrap();
        assert!((h.t - 1.0).abs() < 1e-12 && h.normal.x > 0.99);
        let h = hit_sphere(&s, true, DVec3::ZERO, DVec3::X, 1e10).unwrap();
        assert!(h.normal.x < -0.99);
    }

    #[test]
    fn cylinder_and_cone() {
        let cy = ConeRec { p0: [0.0; 3], axis: [0.0, 0.0, 1.0], len: 2.0, r0: 1.0, r1: 1.0, slant: 2.0 };
        let h = hit_cone(&cy, SurfKind::Cylinder, DVec3::new(5.0, 0.0, 1.0), -DVec3::X, 1e10).unwrap();
        assert!((h.t - 4.0).abs() < 1e-9 && (h.normal.x - 1.0).abs() < 1e-9);
        assert!(hit_cone(&cy, SurfKind::Cylinder, DVec3::new(5.0, 0.0, 3.0), -DVec3::X, 1e10).is_none());
        let sl = (1.0f64 + 4.0).sqrt();
        let co = ConeRec { p0: [0.0; 3], axis: [0.0, 0.0, 1.0], len: 2.0, r0: 0.0, r1: 1.0, slant: sl };
        let h = hit_cone(&co, SurfKind::Cone, DVec3::new(5.0, 0.0, 1.0), -DVec3::X, 1e10).unwrap();
        assert!((h.t - 4.5).abs() < 1e-9, "{}", h.t);
        assert!((h.normal.length() - 1.0).abs() < 1e-9 && h.normal.z < 0.0);
    }

    #[test]
    fn ring_hit() {
        let r = RingRec { c: [0.0; 3], n: [0.0, 0.0, 1.0], r0: 0.5, r1: 1.0 };
        assert!(hit_ring(&r, DVec3::new(0.75, 0.0, 1.0), -DVec3::Z, 1e10).is_some());
        assert!(hit_ring(&r, DVec3::new(0.25, 0.0, 1.0), -DVec3::Z, 1e10).is_none());
    }
}
