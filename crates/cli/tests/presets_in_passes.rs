//! The irradiance cache in passes (the GPU's algorithm, here through its CPU twin
//! `CANDELA_AMB=passes`) at a coarse preset, honeybee-medium on tutorial_room, against Radiance's
//! own cached results: `scripts/presets-check.py` (Radiance `-n 1` four times with new seeds,
//! radcheck's criterion), judged strictly: candela must pass outright on one of five tries.
//! Before level 0 kept Radiance's reuse between nearby sensors (amb_passes.rs, the tail rule)
//! candela passed 0 of 6 tries (scatter 11-13% against Radiance's 4-6%); after, 4 of 4. The
//! same runs on the GPU (lavapipe in CI). Skipped (with a message) without Radiance (pyradiance) or the corpus.

mod common;

use common::{candela, radiance_dir, say, shared_dir};
use std::path::Path;
use std::process::Command;



/// Tries, passing on the first outright PASS. The criterion, judged on 4 Radiance runs, is
/// noisy: measured at session 9 (8 tries each) the twin passes outright 5 of 8 (the commit
/// before that session's cache changes 3 of 8), the GPU on lavapipe 6 of 8, office_classic low
/// 4 of 8 (see its test); five tries then fail by chance ~1 time in 100 (medium) to ~1 in 30
/// (office low), while the old tail rule (0 of 6) and the old twin at office low still fail.
const TRIES: usize = 5;

/// One try of `presets-check.py` on `case` at `preset` with candela `opts`:
/// (candela passed outright, the script's output).
fn preset_try(shared: &Path, rad: &Path, case: &str, preset: &str, opts: &str) -> (bool, String) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts/presets-check.py");
    let path = format!("{}:{}", rad.join("bin").display(), std::env::var("PATH").unwrap_or_default());
    let out = Command::new("python3")
        .arg(&script)
        .arg(shared.join("corpus").join(case))
        .args([preset, "--runs", "4", "--bin", &format!("{} rtrace", candela()), &format!("--opts={opts}")])
        .env("CANDELA_AMB", "passes")
        .env("RADCHECK", shared.join("tools/radcheck.py"))
        .env("PATH", &path)
        .output()
        .expect("python3");
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    // strict: candela's own verdict (not "FAIL as Radiance"), which the old tail rule
    // never reached (0 of 6 tries)
    let pass = out.status.success() && text.lines().any(|l| l.contains(&format!("{opts}: PASS")));
    (pass, text)
}

/// Up to [`TRIES`] tries of `case` at `preset` with candela `opts`; passes on the first outright
/// PASS, panics if none. Without Radiance or the corpus, or (`-g+`) without a GPU adapter, says
/// so and checks nothing.
fn gate(case: &str, preset: &str, opts: &str) {
    let what = format!("presets in passes, {case} {preset} {opts}");
    let (Some(shared), Some(rad)) = (shared_dir(), radiance_dir(&["rtrace", "oconv"])) else {
        say(&format!("{what}: SKIPPED (shared/corpus or Radiance not found)\n"));
        return;
    };
    let mut last = String::new();
    for attempt in 1..=TRIES {
        let (pass, text) = preset_try(&shared, &rad, case, preset, opts);
        say(&format!("{what}, try {attempt}:\n{text}"));
        if pass { return; }
        if text.contains("no usable GPU") {
            say(&format!("{what}: no GPU adapter, nothing checked\n"));
            return;
        }
        last = text;
    }
    panic!("{what}: failed {TRIES} times:\n{last}");
}

#[test]
fn cache_in_passes_honeybee_medium_tutorial_room() { gate("tutorial_room", "medium", "-g-"); }

/// The same on the GPU (lavapipe in CI): its record samples and lookups, the twin's
/// algorithm. Before the samples' effective distances (session 9) the GPU's scatter was 7-10%
/// where the twin's was 4-6%; after, 20 runs each: GPU 4.7%, twin 4.5%, Radiance's own 4.2%.
#[test]
fn gpu_cache_in_passes_honeybee_medium_tutorial_room() { gate("tutorial_room", "medium", "-g+"); }

/// honeybee-low (`-dt .5`) on office_classic through the twin: Radiance's `-dt` skipping weighs
/// the sources it does not test by hit statistics learned over the run, and a point's direct
/// light comes after its own hemisphere's shadow tests. The twin's replay takes the statistics
/// learned by then (amb_passes.rs, `CpuPassTracer::stats`): scatter 1.2% against Radiance's
/// 1.5%, where the defer pass's statistics gave 3.6% (sensor 35 +9%, 4-5 outliers per try).
/// Measured: 4 outright passes in 8 tries (3 of 4 here, 1 of 4 in CI, where Radiance's own
/// new-seed run failed 3 of the 4 on a single outlier: radcheck allows none on 49 sensors).
#[test]
fn cache_in_passes_honeybee_low_office_classic() { gate("office_classic", "low", "-g-"); }
