//! Scene objects as Radiance numbers them: every primitive, modifier and alias
//! gets the next object number in read order across all files.

use crate::types::ObjType;
use std::sync::Arc;

/// Index of an object in [`Scene::objects`](crate::Scene::objects).
pub type ObjId = usize;

/// Where an object was read from, for error messages.
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct Loc {
    /// File name as given (or `"<octree>"`, `"!command"`, ...).
    pub file: Arc<str>,
    /// 1-based line number of the object's first word (0 if unknown).
    pub line: u32,
}

impl std::fmt::Display for Loc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.line > 0 { write!(f, "{}:{}", self.file, self.line) } else { write!(f, "{}", self.file) }
    }
}

/// One Radiance primitive: `modifier type identifier` and its argument lists.
#[derive(Clone, Debug, PartialEq)]
pub struct Object {
    pub otype: ObjType,
    pub name: String,
    /// The modifier, resolved to the most recent earlier definition; `None` = `void`.
    pub modifier: Option<ObjId>,
    pub sargs: Vec<String>,
    pub fargs: Vec<f64>,
    /// For `alias` objects: the referenced object (already followed through aliases
    /// is *not* done here; see [`Scene::resolve_alias`](crate::Scene::resolve_alias)).
    pub alias_of: Option<ObjId>,
    pub loc: Loc,
}

impl Object {
    /// `"type name"` for messages, e.g. `plastic red_wall`.
    pub fn describe(&self) -> String { format!("{} \"{}\"", self.otype.name(), self.name) }
}
