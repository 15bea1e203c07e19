//! Bad scenes and bad ray input give one clear error and a non-zero exit,
//! never a panic or a partial result passed off as whole.

use std::io::Write;
use std::process::{Command, Stdio};

fn candela() -> Command { Command::new(env!("CARGO_BIN_EXE_candela")) }

fn tmpdir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("candela-bad-{}-{}", name, std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

const LIB: &str = "../../../shared/corpus/radlib";

/// Run `candela rtrace` on `scene` text with `rays` on stdin; returns (status code, stderr).
fn rtrace_scene(name: &str, scene: &[u8], rays: &[u8], opts: &[&str]) -> (i32, String, Vec<u8>) {
    let d = tmpdir(name);
    std::fs::write(d.join("s.rad"), scene).unwrap();
    let lib = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(LIB);
    let mut c = candela();
    c.arg("rtrace").args(opts).arg("s.rad").current_dir(&d)
        .env("RAYPATH", format!(".:{}", lib.display()))
        .stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::piped());
    let mut ch = c.spawn().unwrap();
    ch.stdin.take().unwrap().write_all(rays).ok();
    let out = ch.wait_with_output().unwrap();
    let _ = std::fs::remove_dir_all(&d);
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stderr).into_owned(), out.stdout)
}

const GOOD: &str = "void light lamp 0 0 3 100 100 100\nlamp sphere bulb 0 0 4 0 0 4 0.5\nvoid plastic grey 0 0 5 .7 .7 .7 0 0\ngrey polygon floor 0 0 12 -10 -10 0 10 -10 0 10 10 0 -10 10 0\n";

fn assert_clean_error(code: i32, err: &str, needle: &str) {
    assert_ne!(code, 0, "expected failure, stderr: {err}");
    assert!(!err.contains("panicked"), "panic: {err}");
    assert!(err.contains(needle), "expected {needle:?} in: {err}");
    assert!(err.lines().count() <= 3, "one clear error expected, got: {err}");
}

#[test]
fn good_scene_works() {
    let (code, err, out) = rtrace_scene("good", GOOD.as_bytes(), b"0 0 1 0 0 -1\n", &["-h"]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(String::from_utf8(out).unwrap(), "1.093750e+00\t1.093750e+00\t1.093750e+00\t\n");
}

#[test]
fn truncated_file() {
    let t = &GOOD[..GOOD.len() - 20];
    let (code, err, _) = rtrace_scene("trunc", t.as_bytes(), b"", &["-h"]);
    assert_clean_error(code, &err, "s.rad:4");
}

#[test]
fn bad_counts() {
    let (code, err, _) = rtrace_scene("count", b"void plastic m 0 0 4 1 1 1 0\n", b"", &["-h"]);
    assert_clean_error(code, &err, "bad number of arguments");
    let (code, err, _) = rtrace_scene("count2", b"void plastic m 0 0 x 1 1 1 0 0\n", b"", &["-h"]);
    assert_clean_error(code, &err, "bad real arguments");
}

#[test]
fn unknown_type() {
    let (code, err, _) = rtrace_scene("type", b"void plastik m 0 0 5 1 1 1 0 0\n", b"", &["-h"]);
    assert_clean_error(code, &err, "unknown type \"plastik\"");
}

#[test]
fn missing_modifier() {
    let (code, err, _) = rtrace_scene("mod", b"nosuch sphere s 0 0 4 0 0 0 1\n", b"", &["-h"]);
    assert_clean_error(code, &err, "undefined modifier \"nosuch\"");
}

#[test]
fn missing_include_and_files() {
    let (code, err, _) = rtrace_scene("inc", b"!cat missing-file.rad\n", b"", &["-h"]);
    assert_clean_error(code, &err, "failed");
    let (code, err, _) = rtrace_scene("cal", b"void brightfunc f 2 x nosuch.cal 0 0\nf light l 0 0 3 1 1 1\nl sphere s 0 0 4 0 0 0 1\n", b"", &["-h"]);
    assert_clean_error(code, &err, "nosuch.cal");
    let d = tmpdir("nofile");
    let out = candela().args(["rtrace", "-h", "nosuch.rad"]).current_dir(&d).stdin(Stdio::null()).output().unwrap();
    assert_clean_error(out.status.code().unwrap_or(-1), &String::from_utf8_lossy(&out.stderr), "nosuch.rad");
}

#[test]
fn binary_garbage() {
    let mut g = Vec::new();
    let mut x: u32 = 12345;
    for _ in 0..100_000 { x = x.wrapping_mul(1664525).wrapping_add(1013904223); g.push((x >> 24) as u8); }
    let (code, err, _) = rtrace_scene("garbage", &g, b"", &["-h"]);
    assert_ne!(code, 0);
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn ten_megabyte_line() {
    let mut s = String::from("void plastic m 0 0 5 1 1 1 0 0 ");
    s.push_str(&"x".repeat(10 << 20));
    let (code, err, _) = rtrace_scene("long", s.as_bytes(), b"", &["-h"]);
    assert_ne!(code, 0);
    assert!(!err.contains("panicked"), "{err}");
    assert!(err.len() < 2000, "error message should be short, got {} bytes", err.len());
}

#[test]
fn garbage_octree() {
    let d = tmpdir("oct");
    let mut f = b"#?RADIANCE\nFORMAT=Radiance_octree\n\n".to_vec();
    f.extend_from_slice(&[1, 31, b'x', 0, 0xff, 0xfe]);
    std::fs::write(d.join("bad.oct"), &f).unwrap();
    let out = candela().args(["rtrace", "-h", "bad.oct"]).current_dir(&d).stdin(Stdio::null()).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_ne!(out.status.code(), Some(0));
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn bad_ray_input() {
    // ASCII: a non-number ends input, as in Radiance (exit 0, rays before it computed)
    let (code, err, out) = rtrace_scene("rays1", GOOD.as_bytes(), b"0 0 1 0 0 -1\n0 0 x 0 0 1\n", &["-h"]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(String::from_utf8(out).unwrap().lines().count(), 1);
    // truncated binary record: ignored
    let mut b = Vec::new();
    for v in [0.0f32, 0.0, 1.0, 0.0, 0.0, -1.0, 0.0, 0.0] { b.extend_from_slice(&v.to_ne_bytes()); }
    let (code, err, out) = rtrace_scene("rays2", GOOD.as_bytes(), &b, &["-h", "-ff"]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(out.len(), 12);
    // NaN direction: clear error, no panic
    let mut b = Vec::new();
    for v in [0.0f64, 0.0, 1.0, f64::NAN, 0.0, -1.0] { b.extend_from_slice(&v.to_ne_bytes()); }
    let (code, err, _) = rtrace_scene("rays3", GOOD.as_bytes(), &b, &["-h", "-fd"]);
    assert_ne!(code, 0);
    assert!(!err.contains("panicked") && err.contains("non-finite"), "{err}");
}

#[test]
fn function_file_without_rayinit_cal() {
    // Radiance stops when a primitive names a function file and rayinit.cal is not on
    // RAYPATH; so do we (the scene would otherwise compile against undefined A1, PI, ...)
    let scene = format!("{GOOD}void brightfunc glowy 2 A1*PI . 0 1 0.5\nglowy plastic red 0 0 5 .7 .2 .2 0 0\n");
    let d = tmpdir("norayinit");
    std::fs::write(d.join("s.rad"), &scene).unwrap();
    let out = candela().arg("rtrace").arg("s.rad").current_dir(&d).env("RAYPATH", ".")
        .stdin(Stdio::null()).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_clean_error(out.status.code().unwrap_or(-1), &err, "cannot find function file \"rayinit.cal\"");
    assert!(err.contains("brightfunc \"glowy\""), "the message should name the primitive: {err}");
    // with Radiance's library on RAYPATH the same scene loads
    let (code, err, _) = rtrace_scene("withrayinit", scene.as_bytes(), b"0 0 1 0 0 -1\n", &["-h", "-ab", "0"]);
    assert_eq!(code, 0, "{err}");
}

/// Outputs the GPU kernel does not compute (mirrored parts and lengths, local
/// coordinates, perturbed normals, ray-tree traces): `-g+` refuses them before
/// tracing anything (whether or not this machine has a GPU), and without `-g` the
/// CPU answers them (here as the default would anyway on a machine without one).
#[test]
fn gpu_refuses_outputs_it_does_not_compute() {
    for o in ["-ovr", "-ox", "-oR", "-oX", "-oc", "-on", "-ovtv"] {
        let (code, err, out) = rtrace_scene("gpuout", GOOD.as_bytes(), b"0 0 1 0 0 -1\n", &["-h", "-g+", o]);
        assert_clean_error(code, &err, "not computed by the GPU backend");
        assert!(out.is_empty(), "{o}: output written: {out:?}");
    }
    let (code, err, out) = rtrace_scene("gpuout-cpu", GOOD.as_bytes(), b"0 0 1 0 0 -1\n", &["-h", "-ovr"]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(String::from_utf8(out).unwrap().split_whitespace().count(), 6);
}
