//! Several GPUs from the command line, tested with logical devices: `candela
//! rtrace -g+` (and `rpict -g+`) with `CANDELA_GPU_LOGICAL=2` (two devices on
//! the one adapter, lavapipe here) must write exactly what the single-device
//! run writes, and name its devices on stderr with `CANDELA_VERBOSE` (stdout
//! stays clean). Small chunks (`CANDELA_GPU_CHUNK=2`) make both devices work.
//! No Vulkan: prints `skipped (no GPU)` and passes.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn shared_dir() -> PathBuf {
    if let Ok(d) = std::env::var("CANDELA_SHARED") { return PathBuf::from(d); }
    let m = Path::new(env!("CARGO_MANIFEST_DIR"));
    for c in [m.join("../../../shared"), m.join("../../shared")] {
        if c.join("corpus").is_dir() { return c.canonicalize().unwrap_or(c); }
    }
    panic!("shared/ not found beside the checkout; set CANDELA_SHARED");
}

const ENV: [&str; 5] = ["CANDELA_GPU_LOGICAL", "CANDELA_GPUS", "CANDELA_GPU_CHUNK", "CANDELA_VERBOSE", "CANDELA_GPU_ADAPTER"];

/// Run candela with `args` in `dir`, `input` on stdin and `env` set (the multi-GPU variables cleared first).
fn candela(dir: &Path, args: &[&str], input: &[u8], env: &[(&str, &str)]) -> (bool, Vec<u8>, String) {
    let mut c = Command::new(env!("CARGO_BIN_EXE_candela"));
    c.args(args).current_dir(dir).stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::piped());
    for v in ENV { c.env_remove(v); }
    for (k, v) in env { c.env(k, v); }
    let mut ch = c.spawn().expect("candela binary");
    ch.stdin.take().unwrap().write_all(input).unwrap();
    let o = ch.wait_with_output().unwrap();
    (o.status.success(), o.stdout, String::from_utf8_lossy(&o.stderr).into_owned())
}

fn first_lines(p: &Path, n: usize) -> Vec<u8> {
    let t = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    t.lines().take(n).map(|l| format!("{l}\n")).collect::<String>().into_bytes()
}

/// The pixels of an RGBE picture (everything after the header, which holds the date).
fn pixels(pic: &[u8]) -> &[u8] {
    let i = pic.windows(2).position(|w| w == b"\n\n").expect("picture header");
    &pic[i..]
}

#[test]
fn rtrace_two_logical_gpus_equal_one() {
    let case = shared_dir().join("corpus/cornell_box");
    let sensors = first_lines(&case.join("sensors_irr.pts"), 12);
    let view = first_lines(&case.join("rays_view.txt"), 10);
    let irr = ["rtrace", "-g+", "-h", "-u-", "-I", "-ab", "0", "cornell.rad"];
    let (ok, single, err) = candela(&case, &irr, &sensors, &[]);
    if !ok && err.contains("no usable GPU") {
        println!("skipped (no GPU): {}", err.trim());
        eprintln!("skipped (no GPU): {}", err.trim());
        return;
    }
    assert!(ok, "single device rtrace failed: {err}");
    assert_eq!(single.iter().filter(|&&b| b == b'\n').count(), 12);

    let two = [("CANDELA_GPU_LOGICAL", "2"), ("CANDELA_GPU_CHUNK", "2"), ("CANDELA_VERBOSE", "1")];
    let (ok, multi, err) = candela(&case, &irr, &sensors, &two);
    assert!(ok, "2 logical devices: {err}");
    eprintln!("{err}");
    assert!(err.contains("2 GPU devices") && err.contains("device 0:") && err.contains("device 1:"), "devices not named on stderr: {err}");
    assert_eq!(String::from_utf8_lossy(&multi), String::from_utf8_lossy(&single), "-I -ab 0: 2 logical devices differ from one");
    let traced: u64 = err.lines().filter(|l| l.contains("chunks,")).map(|l| {
        l.split("chunks, ").nth(1).and_then(|r| r.split(' ').next()).and_then(|n| n.parse::<u64>().ok()).expect("rays in the report")
    }).sum();
    assert_eq!(traced, 12, "the per-device report covers every ray: {err}");

    // radiance rays, default chunking (one chunk of 10 on device 0) and chunks of 3 (4 chunks)
    let val = ["rtrace", "-g+", "-h", "-u-", "-ab", "0", "-ovdl", "cornell.rad"];
    let (ok, single, err) = candela(&case, &val, &view, &[]);
    assert!(ok, "{err}");
    for chunk in ["3", "1000"] {
        let (ok, multi, err) = candela(&case, &val, &view, &[("CANDELA_GPU_LOGICAL", "2"), ("CANDELA_GPU_CHUNK", chunk)]);
        assert!(ok, "{err}");
        assert!(err.is_empty(), "stderr without CANDELA_VERBOSE: {err}");
        assert_eq!(String::from_utf8_lossy(&multi), String::from_utf8_lossy(&single), "-ovdl, chunks of {chunk}: differs from one device");
    }

    // CANDELA_GPUS=1: a single device again, the plain backend
    let (ok, one, err) = candela(&case, &irr, &sensors, &[("CANDELA_GPU_LOGICAL", "2"), ("CANDELA_GPUS", "1"), ("CANDELA_VERBOSE", "1")]);
    assert!(ok, "{err}");
    assert!(err.contains("rendering on GPU,") && !err.contains("GPU devices"), "CANDELA_GPUS=1 should use one device: {err}");
    assert_eq!(one, first_or(&case, &irr, &sensors));
}

fn first_or(case: &Path, args: &[&str], input: &[u8]) -> Vec<u8> { candela(case, args, input, &[]).1 }

#[test]
fn rpict_two_logical_gpus_equal_one() {
    let case = shared_dir().join("corpus/cornell_box");
    let args = ["rpict", "-g+", "-u-", "-ab", "0", "-x", "16", "-y", "16", "-ps", "1", "-pj", "0", "-vf", "cornell.vf", "cornell.rad"];
    let (ok, single, err) = candela(&case, &args, b"", &[]);
    if !ok && err.contains("no usable GPU") {
        println!("skipped (no GPU): {}", err.trim());
        return;
    }
    assert!(ok, "{err}");
    let (ok, multi, err) = candela(&case, &args, b"", &[("CANDELA_GPU_LOGICAL", "2"), ("CANDELA_GPU_CHUNK", "5")]);
    assert!(ok, "{err}");
    assert!(pixels(&single) == pixels(&multi), "rpict: 2 logical devices give other pixels than one");
}
