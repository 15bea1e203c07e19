//! `radcheck.py rpict`: candela's picture of a corpus case against Radiance's
//! reference image (both reduced to 128×128, radcompare limits).
//!
//! Default set: `tutorial_room` (a few CPU seconds). `cornell_box` (about a
//! minute of CPU at the accurate set) and the other cases that render on the
//! CPU path run with `CANDELA_FULL_CORPUS=1` (or `cargo test -- --ignored`).
//! `room_jugs` and `house_pool` are left out: their references are too noisy
//! for radcheck's limits (Radiance itself with another seed, `-u+`, fails them
//! at rel RMS 0.34 and 0.21).
//!
//! Environment as for `corpus_rtrace.rs`: `CANDELA_SHARED`, `CANDELA_RADIANCE_BIN`.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

/// Each run uses every core: one at a time.
static SERIAL: Mutex<()> = Mutex::new(());

fn shared_dir() -> Option<PathBuf> {
    if let Ok(d) = std::env::var("CANDELA_SHARED") {
        return Some(PathBuf::from(d));
    }
    let m = Path::new(env!("CARGO_MANIFEST_DIR"));
    [m.join("../../../shared"), m.join("../../shared"), PathBuf::from("/work/shared")].into_iter().find(|c| c.join("corpus").is_dir())
}

fn radiance_dir() -> Option<PathBuf> {
    if let Ok(d) = std::env::var("CANDELA_RADIANCE_BIN") {
        return Some(d.into());
    }
    let out = Command::new("python3")
        .args(["-c", "import pyradiance,os;print(os.path.dirname(pyradiance.__file__))"])
        .output()
        .ok()?;
    let d = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim());
    if out.status.success() && d.join("bin/rpict").exists() { Some(d) } else { None }
}

/// Run radcheck on `case`; `None` when it cannot run here (skipped).
fn radcheck(case: &str) -> Option<(bool, String)> {
    let Some(shared) = shared_dir() else {
        eprintln!("radcheck rpict {case}: SKIPPED (shared/corpus not found; set CANDELA_SHARED)");
        return None;
    };
    let rad = radiance_dir();
    if rad.is_none() {
        eprintln!("radcheck rpict {case}: SKIPPED (Radiance not found; set CANDELA_RADIANCE_BIN or install pyradiance)");
        return None;
    }
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let path = format!("{}:{}", rad.as_ref().unwrap().join("bin").display(), std::env::var("PATH").unwrap_or_default());
    let bin = format!("{} rpict", env!("CARGO_BIN_EXE_candela"));
    let t0 = std::time::Instant::now();
    let o = Command::new("python3")
        .arg(shared.join("tools/radcheck.py"))
        .args(["rpict", &shared.join("corpus").join(case).to_string_lossy(), "--bin", &bin, "--opts=-g-"])
        .env("PATH", path)
        .output()
        .expect("python3");
    let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    eprintln!("radcheck rpict {case} ({:.1}s): {}", t0.elapsed().as_secs_f64(), text.trim_end());
    Some((o.status.success(), text))
}

fn check(case: &str) {
    if let Some((ok, text)) = radcheck(case) {
        assert!(ok, "radcheck rpict {case} failed:\n{text}");
    }
}

fn full() -> bool {
    std::env::var("CANDELA_FULL_CORPUS").is_ok_and(|v| v == "1")
}

#[test]
fn radcheck_tutorial_room() {
    check("tutorial_room");
}

#[test]
#[ignore = "about a minute of CPU; CANDELA_FULL_CORPUS=1 or --ignored"]
fn radcheck_cornell_box() {
    check("cornell_box");
}

#[test]
fn radcheck_full_corpus_when_asked() {
    if !full() {
        eprintln!("radcheck rpict cornell_box, rt_mesh, manhattan: SKIPPED (set CANDELA_FULL_CORPUS=1)");
        return;
    }
    for case in ["cornell_box", "rt_mesh", "manhattan"] {
        check(case);
    }
}
