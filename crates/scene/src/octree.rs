//! Reader for `oconv` octree files: header, cube, scene file list, and the
//! frozen binary scene (`readoct.c`, `portio.c`, `sceneio.c`).
//! OWNER: scene-formats helper (stub signatures; implementation pending).

use crate::{Object, Result};
use std::path::Path;

/// The scene cube an octree encloses (origin corner and edge length).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cube {
    pub org: [f64; 3],
    pub size: f64,
}

/// What an octree file holds.
#[derive(Clone, Debug)]
pub struct Octree {
    /// Header lines other than `#?RADIANCE` and `FORMAT=` (copied into renderers' headers).
    pub header: Vec<String>,
    pub cube: Cube,
    /// Scene file names to re-read (non-frozen octree); empty when frozen.
    pub files: Vec<String>,
    /// Object count stored in the octree.
    pub nobjects: usize,
    /// The objects of a frozen octree (`oconv -f`), `None` otherwise.
    pub objects: Option<Vec<Object>>,
}

/// True if the file starts like a Radiance octree.
pub fn is_octree(path: &Path) -> bool {
    use std::io::Read;
    let mut buf = [0u8; 512];
    let Ok(mut f) = std::fs::File::open(path) else { return false };
    let n = f.read(&mut buf).unwrap_or(0);
    let s = String::from_utf8_lossy(&buf[..n]);
    s.starts_with("#?RADIANCE") && s.contains("FORMAT=Radiance_octree")
}

/// Read an octree file (the tree itself is skipped; only the cube and scene matter).
pub fn read_octree(_path: &Path) -> Result<Octree> { todo!("read_octree") }
