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
/// before that session's cache changes 3 of 8), the GPU on lavapipe 6 of 8; five tries fail
/// by chance ~1 time in 130, while the old tail rule (0 of 6) still fails.
const TRIES: usize = 5;

/// One try of `presets-check.py` on tutorial_room honeybee-medium with candela `opts`:
/// (candela passed outright, the script's output).
fn medium_try(shared: &Path, rad: &Path, opts: &str) -> (bool, String) { preset_try(shared, rad, "tutorial_room", "medium", opts) }

/// One try of `presets-check.py` on `case` at `preset` with candela `opts`.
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

#[test]
fn cache_in_passes_honeybee_medium_tutorial_room() {
    let (Some(shared), Some(rad)) = (shared_dir(), radiance_dir(&["rtrace", "oconv"])) else {
        say("presets in passes: SKIPPED (shared/corpus or Radiance not found)\n");
        return;
    };
    let mut last = String::new();
    for attempt in 1..=TRIES {
        let (pass, text) = medium_try(&shared, &rad, "-g-");
        say(&format!("presets in passes, try {attempt}:\n{text}"));
        if pass { return; }
        last = text;
    }
    panic!("cache in passes, honeybee-medium tutorial_room, failed {TRIES} times:\n{last}");
}

/// The same on the GPU (lavapipe in CI): its record samples and lookups, the twin's
/// algorithm. Before the samples' effective distances (session 9) the GPU's scatter was 7-10%
/// where the twin's was 4-6%; after, 20 runs each: GPU 4.7%, twin 4.5%, Radiance's own 4.2%.
/// No Vulkan adapter: says so and passes.
#[test]
fn gpu_cache_in_passes_honeybee_medium_tutorial_room() {
    let (Some(shared), Some(rad)) = (shared_dir(), radiance_dir(&["rtrace", "oconv"])) else {
        say("presets in passes on the GPU: SKIPPED (shared/corpus or Radiance not found)\n");
        return;
    };
    let mut last = String::new();
    for attempt in 1..=TRIES {
        let (pass, text) = medium_try(&shared, &rad, "-g+");
        say(&format!("presets in passes on the GPU, try {attempt}:\n{text}"));
        if pass { return; }
        if text.contains("no usable GPU") {
            say("presets in passes on the GPU: no GPU adapter, nothing checked\n");
            return;
        }
        last = text;
    }
    panic!("GPU cache in passes, honeybee-medium tutorial_room, failed {TRIES} times:\n{last}");
}

/// Whether candela's line of a `presets-check.py` output is within the bias and scatter limits
/// with at most one outlier: radcheck allows none on 49 sensors, and Radiance's own new-seed
/// run there had one in 3 of 4 tries (CI, session 9).
fn near_pass(text: &str, opts: &str) -> bool {
    let Some(l) = text.lines().find(|l| l.contains(&format!("{opts}: "))) else { return false };
    let num = |key: &str| -> Option<f64> {
        let i = l.find(key)? + key.len();
        l[i..].trim_start_matches(['+', ' ']).split(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-')).next()?.parse().ok()
    };
    let (Some(b), Some(bl), Some(sc), Some(sl), Some(o)) = (num("bias="), num("(limit "), num("scatter="), l.rfind("(limit ").and_then(|i| l[i + 7..].split('%').next()?.parse::<f64>().ok()), num("outliers="))
        else { return false };
    b.abs() <= bl && sc <= sl && o <= 1.0
}

/// honeybee-low (`-dt .5`) on office_classic through the twin: Radiance's `-dt` skipping weighs
/// the sources it does not test by hit statistics learned over the run, and a point's direct
/// light comes after its own hemisphere's shadow tests. The twin's replay takes the statistics
/// learned by then (amb_passes.rs, `CpuPassTracer::stats`): scatter 1.2% against Radiance's
/// 1.5%, where the defer pass's statistics gave 3.6% (sensor 35 +9%). Measured 3 outright
/// passes of 4 (one "FAIL as Radiance"); a try also counts when candela is within the bias and
/// scatter limits with one outlier (`near_pass`): the twin before this fix had 4-5 outliers and
/// a scatter of 3.5% against limits of about 2.2%.
#[test]
fn cache_in_passes_honeybee_low_office_classic() {
    let (Some(shared), Some(rad)) = (shared_dir(), radiance_dir(&["rtrace", "oconv"])) else {
        say("presets in passes (office_classic low): SKIPPED (shared/corpus or Radiance not found)\n");
        return;
    };
    let mut last = String::new();
    for attempt in 1..=TRIES {
        let (pass, text) = preset_try(&shared, &rad, "office_classic", "low", "-g-");
        say(&format!("presets in passes, office_classic low, try {attempt}:\n{text}"));
        if pass || near_pass(&text, "-g-") { return; }
        last = text;
    }
    panic!("cache in passes, honeybee-low office_classic, failed {TRIES} times:\n{last}");
}

#[test]
fn near_pass_reads_the_limits() {
    let ok = "office_classic low /x/candela rtrace -g-: FAIL as Radiance: bias=-0.03% (limit 1.47%) scatter=1.71% vs radiance 0.99% (limit 2.16%) outliers=1 wall=1.05s";
    assert!(near_pass(ok, "-g-"));
    let old = "office_classic low /x/candela rtrace -g-: FAIL: bias=+1.73% (limit 1.55%) scatter=4.37% vs radiance 1.11% (limit 2.43%) outliers=4 wall=1.75s";
    assert!(!near_pass(old, "-g-"));
    let two = "office_classic low /x/candela rtrace -g-: FAIL: bias=+0.10% (limit 1.55%) scatter=1.37% vs radiance 1.11% (limit 2.43%) outliers=2 wall=1.75s";
    assert!(!near_pass(two, "-g-"));
}
