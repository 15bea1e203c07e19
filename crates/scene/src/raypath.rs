//! File search along `RAYPATH` (`getpath.c`): absolute names and names starting
//! with `.` or `~` are not searched; the first readable match wins.

use std::path::{Path, PathBuf};

/// The list of folders searched for library files.
#[derive(Clone, Debug)]
pub struct RayPath {
    pub dirs: Vec<PathBuf>,
}

impl RayPath {
    /// From the `RAYPATH` environment variable (default `:/usr/local/lib/ray`).
    pub fn from_env() -> Self {
        let s = std::env::var("RAYPATH").unwrap_or_else(|_| ":/usr/local/lib/ray".into());
        Self::parse(&s)
    }
    /// From a colon-separated list; an empty entry is the current directory.
    pub fn parse(s: &str) -> Self {
        RayPath { dirs: s.split(':').map(|d| if d.is_empty() { PathBuf::from(".") } else { PathBuf::from(d) }).collect() }
    }
    /// Find a file by name.
    pub fn find(&self, name: &str) -> Option<PathBuf> {
        let p = Path::new(name);
        if p.is_absolute() || name.starts_with('.') {
            return p.is_file().then(|| p.to_path_buf());
        }
        if let Some(rest) = name.strip_prefix('~') {
            let home = std::env::var("HOME").ok()?;
            let q = PathBuf::from(format!("{home}{rest}"));
            return q.is_file().then_some(q);
        }
        self.dirs.iter().map(|d| d.join(name)).find(|q| q.is_file())
    }
}
