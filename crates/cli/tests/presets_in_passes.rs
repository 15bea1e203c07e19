//! The irradiance cache in passes (the GPU's algorithm, here through its CPU twin
//! `CANDELA_AMB=passes`) at a coarse preset, honeybee-medium on tutorial_room, against Radiance's
//! own cached results: `scripts/presets-check.py` (Radiance `-n 1` four times with new seeds,
//! radcheck's criterion), judged strictly: candela must pass outright on one of two tries.
//! Before level 0 kept Radiance's reuse between nearby sensors (amb_passes.rs, the tail rule)
//! candela passed 0 of 6 tries (scatter 11-13% against Radiance's 4-6%); after, 4 of 4. Skipped (with a message) without Radiance (pyradiance) or the corpus.

mod common;

use common::{candela, radiance_dir, say, shared_dir};
use std::path::Path;
use std::process::Command;



#[test]
fn cache_in_passes_honeybee_medium_tutorial_room() {
    let (Some(shared), Some(rad)) = (shared_dir(), radiance_dir(&["rtrace", "oconv"])) else {
        say("presets in passes: SKIPPED (shared/corpus or Radiance not found)\n");
        return;
    };
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts/presets-check.py");
    let path = format!("{}:{}", rad.join("bin").display(), std::env::var("PATH").unwrap_or_default());
    let mut last = String::new();
    for attempt in 1..=2 {
        let out = Command::new("python3")
            .arg(&script)
            .arg(shared.join("corpus/tutorial_room"))
            .args(["medium", "--runs", "4", "--bin", &format!("{} rtrace", candela()), "--opts=-g-"])
            .env("CANDELA_AMB", "passes")
            .env("RADCHECK", shared.join("tools/radcheck.py"))
            .env("PATH", &path)
            .output()
            .expect("python3");
        last = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        say(&format!("presets in passes, try {attempt}:\n{last}"));
        // strict: candela's own verdict (not "FAIL as Radiance"), which the old tail rule
        // never reached (0 of 6 tries)
        if out.status.success() && last.lines().any(|l| l.contains("-g-: PASS")) {
            return;
        }
    }
    panic!("cache in passes, honeybee-medium tutorial_room, failed twice:\n{last}");
}
