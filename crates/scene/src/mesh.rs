//! Reader for `obj2mesh` compiled meshes (`.rtm`: `readmesh.c`, `mesh.c`, `dircode.c`).
//!
//! The patch structure is flattened: vertices of patch `p` get consecutive
//! global indices (patches in file order), and triangles come per patch in
//! Radiance's order (local triangles, then single joiners, then double
//! joiners), so triangle `k` is the `k`-th triangle that `nextmeshtri` visits.
//! The consistency checks of Radiance's `checkmesh` are applied.

use crate::octree::{Bin, MAXOBJSIZ};
use crate::{Object, Result, SceneError};
use std::path::Path;

/// One mesh vertex.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeshVertex {
    pub p: [f64; 3],
    /// Decoded smoothing normal, if the mesh has one at this vertex.
    pub n: Option<[f64; 3]>,
    /// Local (u,v), if present.
    pub uv: Option<[f64; 2]>,
}

/// One triangle: three vertex indices and its material (index into `Mesh::materials`,
/// `None` = the mesh instance's own modifier / void).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeshTri {
    pub v: [u32; 3],
    pub mat: Option<u32>,
}

/// A whole compiled mesh, flattened.
#[derive(Clone, Debug)]
pub struct Mesh {
    pub header: Vec<String>,
    pub cube: crate::Cube,
    /// `[[umin, vmin], [umax, vmax]]` (Radiance's `uvlim`).
    pub uv_limits: [[f64; 2]; 2],
    pub vertices: Vec<MeshVertex>,
    pub triangles: Vec<MeshTri>,
    /// Material (modifier) objects stored in the mesh; their `modifier` fields index this list.
    pub materials: Vec<Object>,
}

/// Radiance's `MESHMAGIC`: the 2-byte format number is this plus the object size.
pub const MESHMAGIC: i64 = 319;

const MT_V: i64 = 1;
const MT_N: i64 = 2;
const MT_UV: i64 = 4;

/// Decode a 4-byte direction code (`decodedir`); 0 is the zero vector.
pub fn decode_dir(dc: i32) -> [f64; 3] {
    const DCSCALE: f64 = 11584.5;
    const FMASK: i32 = 0x1fff;
    if dc == 0 { return [0.0; 3]; }
    let f1x = dc & 0o10 != 0;
    let f2z = dc & 0o20 != 0;
    let d1 = f64::from(dc >> 5 & FMASK) * (1.0 / DCSCALE);
    let d2 = f64::from(dc >> 18 & FMASK) * (1.0 / DCSCALE);
    // garbage codes can give a negative radicand; clamp instead of NaN
    let der = (1.0 - d1 * d1 - d2 * d2).max(0.0).sqrt();
    let (i1, i2, i3) = match (f2z, f1x) {
        (false, false) => (1, 0, 2),
        (false, true) => (0, 1, 2),
        (true, false) => (1, 2, 0),
        (true, true) => (0, 2, 1),
    };
    let mut v = [0.0; 3];
    v[i1] = d1;
    v[i2] = d2;
    v[i3] = der;
    for (k, x) in v.iter_mut().enumerate() {
        if dc & (1 << k) != 0 { *x = -*x; }
    }
    v
}

/// Encode a unit direction (`encodedir`), for tests and writers.
pub fn encode_dir(dv: [f64; 3]) -> i32 {
    const DCSCALE: f64 = 11584.5;
    let mut dc: i32 = 0;
    let mut cd = [0i32; 3];
    for i in 0..3 {
        if dv[i] < 0.0 {
            cd[i] = (dv[i] * -DCSCALE + 0.5) as i32;
            dc |= 1 << i;
        } else {
            cd[i] = (dv[i] * DCSCALE + 0.5) as i32;
        }
    }
    if cd == [0, 0, 0] { return 0; }
    let cm = if cd[0] <= cd[1] {
        dc |= 0o10 | cd[0] << 5;
        cd[1]
    } else {
        dc |= cd[1] << 5;
        cd[0]
    };
    if cd[2] <= cm { dc |= 0o20 | cd[2] << 18; } else { dc |= cm << 18; }
    if dc == 0 { 0o10 } else { dc }
}

/// Read a `.rtm` file.
pub fn read_mesh(path: &Path) -> Result<Mesh> {
    let name = path.display().to_string();
    let data = std::fs::read(path).map_err(|e| SceneError::Open {
        what: "mesh file", path: name.clone(), reason: e.to_string() })?;
    read_mesh_bytes(&data, &name)
}

/// Triangle whose vertices are still patch-relative ids (`patch << 8 | vertex`).
struct RawTri {
    v: [i64; 3],
    mat: i64,
    what: &'static str,
}

/// Read a compiled mesh from memory; `name` is used in error messages.
pub fn read_mesh_bytes(data: &[u8], name: &str) -> Result<Mesh> {
    let mut r = Bin::new(data, name, "truncated mesh file");
    let header = r.header("Radiance_tmesh", "not a Radiance mesh")?;
    let objsize = r.int(2)? - MESHMAGIC;
    if objsize <= 0 || objsize > MAXOBJSIZ {
        return Err(r.err("incompatible mesh format"));
    }
    let objsize = objsize as usize;
    let cube = r.cube()?;
    // stored as umin, umax, vmin, vmax
    let (umin, umax, vmin, vmax) = (r.flt()?, r.flt()?, r.flt()?, r.flt()?);
    let uvlim = [[umin, vmin], [umax, vmax]];
    if cube.size <= 1e-6 {
        return Err(r.err("illegal octree bounds in mesh"));
    }
    let nouvbounds = uvlim[1][0] - uvlim[0][0] <= 1e-6 || uvlim[1][1] - uvlim[0][1] <= 1e-6;
    r.skip_tree(objsize, "mesh octree")?;
    let materials = r.scene(objsize, Some(1 << 15))?;
    if let Some(o) = materials.iter().find(|o| o.otype.is_geometry()) {
        return Err(r.err(format!("non-modifier in mesh ({})", o.describe())));
    }
    let nmats = materials.len() as i64;
    let np = r.int(4)?;
    // a patch takes at least 23 bytes
    let np = usize::try_from(np).ok().filter(|&n| n <= r.remaining() / 23)
        .ok_or_else(|| r.err(format!("bad patch count {np}")))?;
    // global index of each patch's vertex 0, and each patch's vertex count
    let mut base: Vec<(u32, u32)> = Vec::with_capacity(np);
    let mut vertices: Vec<MeshVertex> = Vec::new();
    let mut raw: Vec<RawTri> = Vec::new();
    let vres = cube.size / 4294967296.0;
    let uvres = 1.0 / 4294967296.0;
    for pn in 0..np {
        let pid = (pn as i64) << 8;
        let flags = r.int(1)?;
        if flags & MT_V == 0 || flags & !(MT_V | MT_N | MT_UV) != 0 {
            return Err(r.err(format!("bad patch flags in patch {pn}")));
        }
        let nv = r.int(2)?;
        if !(1..=256).contains(&nv) {
            return Err(r.err(format!("bad number of patch vertices in patch {pn}")));
        }
        if flags & MT_UV != 0 && nouvbounds {
            return Err(r.err("unreferenced uv coordinates"));
        }
        let nv = nv as usize;
        base.push((vertices.len() as u32, nv as u32));
        let v0 = vertices.len();
        for _ in 0..nv {
            let mut p = [0.0; 3];
            for (k, x) in p.iter_mut().enumerate() {
                *x = cube.org[k] + (f64::from(r.u32()?) + 0.5) * vres;
            }
            vertices.push(MeshVertex { p, n: None, uv: None });
        }
        if flags & MT_N != 0 {
            for v in &mut vertices[v0..] {
                let dc = r.int(4)? as i32;
                if dc != 0 { v.n = Some(decode_dir(dc)); }
            }
        }
        if flags & MT_UV != 0 {
            for v in &mut vertices[v0..] {
                let q = [r.u32()?, r.u32()?];
                if q[0] != 0 {
                    v.uv = Some([0, 1].map(|i| uvlim[0][i] + (uvlim[1][i] - uvlim[0][i]) * (f64::from(q[i]) + 0.5) * uvres));
                }
            }
        }
        let nt = r.int(2)?;
        if !(0..=512).contains(&nt) {
            return Err(r.err(format!("bad number of local triangles in patch {pn}")));
        }
        let t0 = raw.len();
        for _ in 0..nt {
            let v = [r.byte()?, r.byte()?, r.byte()?];
            if v.iter().any(|&x| usize::from(x) >= nv) {
                return Err(r.err(format!("bad local triangle index in patch {pn}")));
            }
            raw.push(RawTri { v: v.map(|x| pid | i64::from(x)), mat: -1, what: "local triangle" });
        }
        if r.int(2)? > 1 {
            for t in &mut raw[t0..] { t.mat = r.int(2)?; }
        } else {
            let m = r.int(2)?;
            for t in &mut raw[t0..] { t.mat = m; }
        }
        let nj1 = r.int(2)?;
        if !(0..=256).contains(&nj1) {
            return Err(r.err(format!("bad number of joiner triangles in patch {pn}")));
        }
        for _ in 0..nj1 {
            let v1 = r.int(4)?;
            let (v2, v3) = (r.byte()?, r.byte()?);
            let mat = r.int(2)?;
            if usize::from(v2) >= nv || usize::from(v3) >= nv {
                return Err(r.err(format!("bad j1 triangle local index in patch {pn}")));
            }
            raw.push(RawTri { v: [v1, pid | i64::from(v2), pid | i64::from(v3)], mat, what: "j1 triangle" });
        }
        let nj2 = r.int(2)?;
        if !(0..=256).contains(&nj2) {
            return Err(r.err(format!("bad number of double joiner triangles in patch {pn}")));
        }
        for _ in 0..nj2 {
            let v1 = r.int(4)?;
            let v2 = r.int(4)?;
            let v3 = r.byte()?;
            let mat = r.int(2)?;
            if usize::from(v3) >= nv {
                return Err(r.err(format!("bad j2 triangle local index in patch {pn}")));
            }
            raw.push(RawTri { v: [v1, v2, pid | i64::from(v3)], mat, what: "j2 triangle" });
        }
    }
    let mut triangles = Vec::with_capacity(raw.len());
    for t in &raw {
        let mut v = [0u32; 3];
        for (vk, &id) in v.iter_mut().zip(&t.v) {
            let pn = usize::try_from(id >> 8).ok();
            let lv = (id & 0xff) as u32;
            match pn.and_then(|p| base.get(p)) {
                Some(&(b, n)) if id >= 0 && lv < n => *vk = b + lv,
                _ => return Err(r.err(format!("bad {} joiner vertex {id}", t.what))),
            }
        }
        let mat = if nmats <= 0 {
            None
        } else if (0..nmats).contains(&t.mat) {
            Some(t.mat as u32)
        } else {
            return Err(r.err(format!("bad {} material {}", t.what, t.mat)));
        };
        triangles.push(MeshTri { v, mat });
    }
    Ok(Mesh { header, cube, uv_limits: uvlim, vertices, triangles, materials })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dircode_round_trip() {
        let dirs = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [0.6, -0.8, 0.0], [-0.48, 0.6, -0.64], [0.3, 0.3, 0.9055385138137417]];
        for d in dirs {
            let dc = encode_dir(d);
            assert_ne!(dc, 0);
            let e = decode_dir(dc);
            let dot: f64 = (0..3).map(|k| d[k] * e[k]).sum();
            assert!(dot > 1.0 - 1e-7, "{d:?} -> {e:?}");
        }
        assert_eq!(decode_dir(0), [0.0; 3]);
        for dc in [-1, i32::MIN, i32::MAX, 0x7ff_ffff] {
            assert!(decode_dir(dc).iter().all(|x| x.is_finite()));
        }
    }
}
