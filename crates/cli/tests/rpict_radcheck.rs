//! `radcheck.py rpict`: candela's picture of a corpus case against Radiance's
//! reference image (both reduced to 128×128, radcompare limits).
//!
//! Default set: `tutorial_room` (a few CPU seconds). `cornell_box` (about a
//! minute of CPU at the accurate set) and the other cases that render on the
//! CPU path run with `CANDELA_FULL_CORPUS=1` (or `cargo test -- --ignored`).
//! `room_jugs`, `house_pool` and `rt_trans` are left out of the pass/fail check: their
//! references are too noisy for radcheck's limits (Radiance itself with another seed,
//! `-u+`, fails them at rel RMS 0.34, 0.21 and 0.184; candela's CPU gives 0.18 on
//! rt_trans). So are `rt_inst` and `rt_mirror` (measured 2026-12-14: Radiance `-u+`
//! fails them at rel RMS 0.142 and at max rel 1.785 over the 1.5 limit; candela's CPU
//! 0.127 and 1.823, its GPU on the H100 0.139 and 1.825); for those two the full run
//! compares candela's noise with Radiance's own (`seed_noise`) instead.
//!
//! Environment as for `corpus_rtrace.rs`: `CANDELA_SHARED`, `CANDELA_RADIANCE_BIN`.

mod common;
use common::{radiance_dir, shared_dir};
use std::process::Command;
use std::sync::Mutex;

/// Each run uses every core: one at a time.
static SERIAL: Mutex<()> = Mutex::new(());



/// Run radcheck on `case` with candela; `None` when it cannot run here (skipped).
fn radcheck(case: &str) -> Option<(bool, String)> { radcheck_with(case, None) }

/// Run radcheck on `case` with candela, or with Radiance's own `rpict` when
/// `radiance` (it reads the case's octree): Radiance with a new seed against
/// its reference is the noise floor candela is measured against.
fn radcheck_with(case: &str, radiance: Option<()>) -> Option<(bool, String)> {
    let Some(shared) = shared_dir() else {
        eprintln!("radcheck rpict {case}: SKIPPED (shared/corpus not found; set CANDELA_SHARED)");
        return None;
    };
    let rad = radiance_dir(&["rpict"]);
    if rad.is_none() {
        eprintln!("radcheck rpict {case}: SKIPPED (Radiance not found; set CANDELA_RADIANCE_BIN or install pyradiance)");
        return None;
    }
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let path = format!("{}:{}", rad.as_ref().unwrap().join("bin").display(), std::env::var("PATH").unwrap_or_default());
    let (bin, extra): (String, &[&str]) = match radiance {
        None => (format!("{} rpict", env!("CARGO_BIN_EXE_candela")), &["--opts=-g-"]),
        // -u+ spelled out: this rpict build otherwise repeats the reference run exactly
        Some(()) => (rad.as_ref().unwrap().join("bin/rpict").display().to_string(), &["--scene", "oct", "--opts=-u+"]),
    };
    let t0 = std::time::Instant::now();
    let o = Command::new("python3")
        .arg(shared.join("tools/radcheck.py"))
        .args(["rpict", &shared.join("corpus").join(case).to_string_lossy(), "--bin", &bin])
        .args(extra)
        .env("PATH", path)
        .output()
        .expect("python3");
    let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    let who = if radiance.is_some() { "Radiance rpict, new seed" } else { "candela" };
    eprintln!("radcheck rpict {case}, {who} ({:.1}s): {}", t0.elapsed().as_secs_f64(), text.trim_end());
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
        eprintln!("radcheck rpict cornell_box, rt_mesh, manhattan, office_classic: SKIPPED (set CANDELA_FULL_CORPUS=1)");
        return;
    }
    for case in ["cornell_box", "rt_mesh", "manhattan", "office_classic"] {
        check(case);
    }
}

/// The `rel RMS` figure of a radcheck rpict line.
fn rel_rms(text: &str) -> Option<f64> {
    let t = text.split("rel RMS ").nth(1)?;
    t.split_whitespace().next()?.parse().ok()
}

/// Candela's rel RMS against the reference next to Radiance's own with a new
/// seed (`-u+`), the ratio reported (goal: no more than 1.2); the test fails if
/// candela is more than 1.5x Radiance's own noise or fails radcheck where
/// Radiance passes.
fn seed_noise(case: &str) {
    let Some((rok, rtext)) = radcheck_with(case, Some(())) else { return };
    let Some((ok, text)) = radcheck(case) else { return };
    let (Some(r), Some(c)) = (rel_rms(&rtext), rel_rms(&text)) else { panic!("no rel RMS in radcheck output:\n{rtext}\n{text}") };
    let ratio = c / r.max(1e-9);
    eprintln!("rpict {case}: rel RMS against Radiance's reference: candela {c:.4}, Radiance with a new seed {r:.4}, ratio {ratio:.2} (goal <= 1.2)");
    assert!(ok || !rok, "candela fails radcheck where Radiance with a new seed passes:\n{text}");
    assert!(ratio <= 1.5, "rpict {case}: candela's rel RMS {c:.4} is {ratio:.2}x Radiance's own {r:.4}");
}

#[test]
fn seed_noise_tutorial_room() {
    seed_noise("tutorial_room");
}

#[test]
fn seed_noise_full_corpus_when_asked() {
    if !full() {
        eprintln!("rpict seed noise cornell_box, rt_mesh, manhattan, rt_inst, rt_mirror: SKIPPED (set CANDELA_FULL_CORPUS=1)");
        return;
    }
    for case in ["cornell_box", "rt_mesh", "manhattan", "rt_inst", "rt_mirror"] {
        seed_noise(case);
    }
}
