//! Helpers shared by the integration tests: where the corpus and the Radiance
//! binaries are, the corpus cases, temporary folders.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;

/// The corpus folder: `$CANDELA_CORPUS`, else `shared/corpus` beside or inside the checkout.
pub fn corpus_dir() -> Option<PathBuf> {
    if let Ok(p) = std::env::var("CANDELA_CORPUS") {
        return Some(PathBuf::from(p));
    }
    let m = Path::new(env!("CARGO_MANIFEST_DIR"));
    [m.join("../../shared/corpus"), m.join("../../../shared/corpus"), PathBuf::from("/work/shared/corpus")]
        .into_iter()
        .find(|p| p.join("README.md").is_file())
}

fn on_path(exe: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path).find(|d| d.join(exe).is_file())
}

/// Folder holding the Radiance binaries (`oconv`, `xform`, ...): from `PATH`, else
/// pyradiance's `bin`. Also prepends it to this process's `PATH` (once, before any
/// command runs) so that scene `!commands` find `xform`, `gensky`, ...
pub fn radiance_bin() -> Option<PathBuf> {
    static BIN: OnceLock<Option<PathBuf>> = OnceLock::new();
    BIN.get_or_init(|| {
        let dir = on_path("oconv").or_else(|| {
            let out = Command::new("python3")
                .args(["-c", "import pyradiance,os;print(os.path.dirname(pyradiance.__file__))"])
                .stderr(Stdio::null()).output().ok()?;
            let d = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim()).join("bin");
            d.join("oconv").is_file().then_some(d)
        })?;
        let old = std::env::var_os("PATH").unwrap_or_default();
        let mut paths = vec![dir.clone()];
        paths.extend(std::env::split_paths(&old));
        // Set once, inside OnceLock::get_or_init, before any test spawns a command.
        std::env::set_var("PATH", std::env::join_paths(paths).unwrap());
        Some(dir)
    }).clone()
}

/// Both the corpus and the Radiance binaries, or a printed reason to skip.
pub fn setup(test: &str) -> Option<(PathBuf, PathBuf)> {
    let Some(c) = corpus_dir() else {
        eprintln!("{test}: SKIPPED (corpus not found; set CANDELA_CORPUS)");
        return None;
    };
    let Some(b) = radiance_bin() else {
        eprintln!("{test}: SKIPPED (oconv not on PATH and no pyradiance)");
        return None;
    };
    Some((c, b))
}

/// One corpus case: its folder, oconv options and scene files (case.toml `[scene]`).
#[derive(Debug)]
pub struct Case {
    pub name: String,
    pub dir: PathBuf,
    pub options: Vec<String>,
    pub files: Vec<String>,
}

fn toml_strings(v: &str) -> Vec<String> {
    // ["a", "b"] or "a b"
    let mut out = Vec::new();
    let mut rest = v;
    while let Some(i) = rest.find('"') {
        let r = &rest[i + 1..];
        let Some(j) = r.find('"') else { break };
        out.push(r[..j].to_string());
        rest = &r[j + 1..];
    }
    out
}

/// Every corpus case with a case.toml, sorted by name.
pub fn cases(corpus: &Path) -> Vec<Case> {
    let mut v = Vec::new();
    let Ok(rd) = std::fs::read_dir(corpus) else { return v };
    for e in rd.flatten() {
        let toml = e.path().join("case.toml");
        let Ok(text) = std::fs::read_to_string(&toml) else { continue };
        let mut section = String::new();
        let (mut options, mut files) = (Vec::new(), Vec::new());
        for line in text.lines() {
            let l = line.trim();
            if l.starts_with('[') {
                section = l.trim_matches(|c| c == '[' || c == ']').to_string();
            } else if section == "scene" {
                let val = l.split_once('=').map(|(_, v)| v.split('#').next().unwrap_or("").trim());
                if l.starts_with("oconv_options") {
                    let s = toml_strings(val.unwrap_or(""));
                    options = s.first().map(|s| s.split_whitespace().map(String::from).collect()).unwrap_or_default();
                } else if l.starts_with("files") {
                    files = toml_strings(val.unwrap_or(""));
                }
            }
        }
        if !files.is_empty() {
            v.push(Case { name: e.file_name().to_string_lossy().into_owned(), dir: e.path(), options, files });
        }
    }
    v.sort_by(|a, b| a.name.cmp(&b.name));
    v
}

/// A fresh temporary folder for one test.
pub fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("candela-scene-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Run a Radiance program in `dir` with `RAYPATH=.:<corpus>/radlib`; its stdout to `out`.
pub fn run_to_file(bin: &Path, prog: &str, args: &[String], dir: &Path, corpus: &Path, out: &Path) -> bool {
    let f = std::fs::File::create(out).unwrap();
    Command::new(bin.join(prog)).args(args).current_dir(dir)
        .env("RAYPATH", format!(".:{}", corpus.join("radlib").display()))
        .stdout(f).stderr(Stdio::null()).status().map(|s| s.success()).unwrap_or(false)
}

/// Run a Radiance program in `dir`; its stdout as text.
pub fn run_text(bin: &Path, prog: &str, args: &[String], dir: &Path, corpus: &Path) -> Option<String> {
    let out = Command::new(bin.join(prog)).args(args).current_dir(dir)
        .env("RAYPATH", format!(".:{}", corpus.join("radlib").display()))
        .stderr(Stdio::null()).output().ok()?;
    out.status.success().then(|| String::from_utf8_lossy(&out.stdout).into_owned())
}
