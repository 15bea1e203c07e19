//! The irradiance cache's lookups skip subtrees out of their records' reach
//! (crates/render/src/ambient.rs, `Reach`): that must change no sum. rtrace and
//! rpict with the cache (`-u- -n 1`, so every run makes the same records in the same order)
//! print the same numbers with the skip on and off (`CANDELA_AMB_NOREACH=1`, Radiance's walk).

mod common;

use std::io::Write;
use std::process::{Command, Stdio};

/// Candela's output bytes (rpict's are a binary picture) with the skip on or off.
fn run(dir: &std::path::Path, corpus: &std::path::Path, args: &[&str], input: &[u8], noreach: bool) -> Vec<u8> {
    let mut cmd = Command::new(common::candela());
    cmd.args(args).current_dir(dir).env("RAYPATH", format!(".:{}", corpus.join("radlib").display()))
        .stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::piped());
    if noreach { cmd.env("CANDELA_AMB_NOREACH", "1"); } else { cmd.env_remove("CANDELA_AMB_NOREACH"); }
    let mut ch = cmd.spawn().unwrap();
    ch.stdin.take().unwrap().write_all(input).unwrap();
    let out = ch.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    out.stdout
}

#[test]
fn reach_skip_changes_nothing() {
    let Some(corpus) = common::shared_dir().map(|d| d.join("corpus")) else {
        eprintln!("SKIPPED: shared/corpus not found");
        return;
    };
    let case = corpus.join("cornell_box");
    let sensors = std::fs::read(case.join("sensors_irr.pts")).unwrap();
    let opts = ["rtrace", "-g-", "-n", "1", "-u-", "-h", "-I", "-ov", "-ab", "2", "-ad", "256", "-as", "64", "-aa", ".1", "-ar", "64", "cornell.rad"];
    let a = run(&case, &corpus, &opts, &sensors, false);
    let b = run(&case, &corpus, &opts, &sensors, true);
    assert!(a.len() > 81 * 10, "rtrace printed too little");
    assert_eq!(String::from_utf8_lossy(&a), String::from_utf8_lossy(&b), "rtrace: the reach skip changed the cache's sums");
    // a picture: many lookups at every level, through the adaptive sampling's interpolation
    let view = ["rpict", "-g-", "-n", "1", "-u-", "-vf", "cornell.vf",
        "-x", "48", "-y", "48", "-ab", "2", "-ad", "256", "-as", "64", "-aa", ".15", "-ar", "64", "cornell.rad"];
    let pa = run(&case, &corpus, &view, b"", false);
    let pb = run(&case, &corpus, &view, b"", true);
    // the pixels after the header (which has no date when only the command line differs)
    let body = |p: &[u8]| p.windows(2).position(|w| w == b"\n\n").map(|i| p[i..].to_vec()).unwrap_or_default();
    assert!(body(&pa).len() > 48 * 4, "rpict wrote no picture");
    assert!(body(&pa) == body(&pb), "rpict: the reach skip changed the picture");
}
