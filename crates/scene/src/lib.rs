//! candela-scene: reading Radiance scene descriptions.
//!
//! `.rad` files (with `!command` lines), `oconv` octrees (frozen or not) and
//! `obj2mesh` meshes become one numbered list of [`Object`]s, exactly as Radiance
//! numbers them. Nothing here knows about rendering.

pub mod cube;
pub mod error;
pub mod mesh;
pub mod object;
pub mod octree;
pub mod parse;
pub mod raypath;
pub mod types;
pub mod xform;

pub use error::{Result, SceneError};
pub use object::{Loc, ObjId, Object};
pub use octree::{Cube, Octree};
pub use raypath::RayPath;
pub use types::{ObjType, TypeClass};
pub use xform::Xform;

use std::path::{Path, PathBuf};

/// A loaded scene: every object in Radiance's numbering, plus what the octree said.
#[derive(Clone, Debug, Default)]
pub struct Scene {
    pub objects: Vec<Object>,
    /// Octree header lines (without `#?RADIANCE` and `FORMAT=`), empty for `.rad` input.
    pub header: Vec<String>,
    /// The octree's cube, `None` when read from `.rad` files (the caller computes oconv's).
    pub cube: Option<Cube>,
    /// Folder that relative file names in the scene (instances, meshes) are relative to.
    pub base_dir: PathBuf,
}

impl Scene {
    /// Follow an alias chain to the object that carries the type and arguments.
    pub fn resolve_alias(&self, mut id: ObjId) -> ObjId {
        let mut guard = 0;
        while let Some(t) = self.objects[id].alias_of {
            id = t;
            guard += 1;
            if guard > 1000 { break; }
        }
        id
    }
    /// Find the most recent modifier named `name` (any object that is not geometry).
    pub fn find_modifier(&self, name: &str) -> Option<ObjId> {
        self.objects.iter().rposition(|o| o.name == name && !o.otype.is_geometry())
    }
}

/// Load a scene the way rtrace/rpict get it on the command line: a single octree
/// file, or one or more `.rad` files (use `-` for standard input).
pub fn load_scene(args: &[String]) -> Result<Scene> {
    if args.len() == 1 && !args[0].starts_with('!') && octree::is_octree(Path::new(&args[0])) {
        let oct = octree::read_octree(Path::new(&args[0]))?;
        let mut scene = match oct.objects {
            Some(objs) => Scene { objects: objs, ..Default::default() },
            None => {
                let mut p = parse::Parser::new(Path::new("."));
                for f in &oct.files {
                    if let Some(cmd) = f.strip_prefix('!') {
                        p.parse_command(cmd, Path::new("."))?;
                    } else {
                        p.parse_file(Path::new(f))?;
                    }
                }
                let s = p.finish();
                if s.objects.len() != oct.nobjects {
                    return Err(SceneError::Other(format!(
                        "{}: octree stale? ({} objects in octree, {} in scene files)",
                        args[0], oct.nobjects, s.objects.len())));
                }
                s
            }
        };
        scene.header = oct.header;
        scene.cube = Some(oct.cube);
        scene.base_dir = PathBuf::from(".");
        return Ok(scene);
    }
    let mut p = parse::Parser::new(Path::new("."));
    for a in args {
        if a == "-" {
            p.parse_reader(std::io::stdin().lock(), "<stdin>", Path::new("."))?;
        } else if let Some(cmd) = a.strip_prefix('!') {
            p.parse_command(cmd, Path::new("."))?;
        } else {
            p.parse_file(Path::new(a))?;
        }
    }
    Ok(p.finish())
}
