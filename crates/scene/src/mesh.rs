//! Reader for `obj2mesh` compiled meshes (`.rtm`: `readmesh.c`, `mesh.c`, `dircode.c`).
//! OWNER: scene-formats helper (stub signatures; implementation pending).

use crate::{Object, Result};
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
    pub uv_limits: [[f64; 2]; 2],
    pub vertices: Vec<MeshVertex>,
    pub triangles: Vec<MeshTri>,
    /// Material (modifier) objects stored in the mesh; their `modifier` fields index this list.
    pub materials: Vec<Object>,
}

/// Read a `.rtm` file.
pub fn read_mesh(_path: &Path) -> Result<Mesh> { todo!("read_mesh") }
