//! Helpers shared by the tests that run candela next to Radiance's programs.
#![allow(dead_code)]

use std::io::Write;
use std::process::{Command, Stdio};

/// True if `cmd` runs (Radiance's programs answer `-version`).
pub fn have(cmd: &str) -> bool {
    Command::new(cmd).arg("-version").stdout(Stdio::null()).stderr(Stdio::null()).status().is_ok()
}

/// Run `cmd` with `input` on its standard input; its standard output (it must succeed).
pub fn run(cmd: &mut Command, input: &str) -> String {
    let mut ch = cmd.stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("spawn");
    // write from a thread: with many rays the output fills its pipe before the input is in
    let mut stdin = ch.stdin.take().unwrap();
    let input = input.to_string();
    let writer = std::thread::spawn(move || stdin.write_all(input.as_bytes()));
    let out = ch.wait_with_output().unwrap();
    writer.join().unwrap().unwrap();
    assert!(out.status.success(), "{:?} failed: {}", cmd, String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

/// The numbers of a program's output.
pub fn values(s: &str) -> Vec<f64> { s.split_whitespace().map(|w| w.parse().unwrap()).collect() }

/// The candela binary Cargo built for these tests.
pub fn candela() -> &'static str {
    env!("CARGO_BIN_EXE_candela")
}

/// Write past the test harness' output capture, so the tables show in a plain `cargo test`.
pub fn say(text: &str) {
    let mut e = std::io::stderr().lock();
    let _ = e.write_all(text.as_bytes());
    let _ = e.flush();
}

/// An environment flag set to 1, true or yes.
pub fn flag(name: &str) -> bool {
    matches!(std::env::var(name).as_deref(), Ok("1") | Ok("true") | Ok("yes"))
}

/// A TOML line without its `#` comment (not inside a string).
pub fn strip_comment(line: &str) -> &str {
    let mut in_str = false;
    for (i, c) in line.char_indices() {
        match c {
            '"' => in_str = !in_str,
            '#' if !in_str => return &line[..i],
            _ => {}
        }
    }
    line
}

/// `key = "value"` or `key = ["a", "b"]` from a section of a case.toml (single-line values).
pub fn case_field(text: &str, section: &str, key: &str) -> Option<String> {
    let mut cur = String::new();
    for raw in text.lines() {
        let line = strip_comment(raw).trim();
        if let Some(h) = line.strip_prefix('[') {
            cur = h.trim_end_matches(']').trim().to_string();
            continue;
        }
        if cur == section {
            if let Some((k, v)) = line.split_once('=') {
                if k.trim() == key {
                    return Some(v.trim().to_string());
                }
            }
        }
    }
    None
}

/// The `shared/` folder (corpus, tools): `$CANDELA_SHARED`, else beside the checkout.
pub fn shared_dir() -> Option<std::path::PathBuf> {
    use std::path::{Path, PathBuf};
    if let Ok(d) = std::env::var("CANDELA_SHARED") {
        return Some(PathBuf::from(d));
    }
    let m = Path::new(env!("CARGO_MANIFEST_DIR"));
    [m.join("../../../shared"), m.join("../../shared"), PathBuf::from("/work/shared")]
        .into_iter()
        .find(|c| c.join("corpus").is_dir())
        .map(|c| c.canonicalize().unwrap_or(c))
}

/// Radiance 6's folder (its `bin/` holding every program in `needs`): `$CANDELA_RADIANCE_BIN`,
/// else the pyradiance package's.
pub fn radiance_dir(needs: &[&str]) -> Option<std::path::PathBuf> {
    use std::path::PathBuf;
    let has = |d: &PathBuf| needs.iter().all(|p| d.join("bin").join(p).exists());
    if let Ok(d) = std::env::var("CANDELA_RADIANCE_BIN") {
        let d = PathBuf::from(d);
        return has(&d).then_some(d);
    }
    let out = Command::new("python3").args(["-c", "import pyradiance,os;print(os.path.dirname(pyradiance.__file__))"]).output().ok()?;
    let d = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim());
    (out.status.success() && has(&d)).then_some(d)
}
