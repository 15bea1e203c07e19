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
