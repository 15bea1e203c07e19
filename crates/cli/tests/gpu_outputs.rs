//! What `candela rtrace -g+` writes for the effective length (`-ol`, Radiance's
//! `raydistance`): through an untextured glass pane onto a glow it runs on to the glow,
//! elsewhere the pane's reflection decides it; the GPU must write the CPU's lengths
//! (f32 on the device). No Vulkan adapter: prints `skipped (no GPU)` and passes.

use std::io::Write;
use std::process::{Command, Stdio};

const SCENE: &str = "\
void light lamp 0 0 3 50 50 50
lamp sphere bulb 0 0 4 0 0 5 0.3
void plastic grey 0 0 5 .6 .6 .6 0 0
grey polygon floor 0 0 12 -10 -10 0 10 -10 0 10 10 0 -10 10 0
void glass clear 0 0 3 .9 .9 .9
clear polygon pane 0 0 12 -3 -2 0 -3 2 0 -3 2 3 -3 -2 3
void glow farglow 0 0 4 5 5 5 0
farglow polygon farlamp 0 0 12 -6 -1 1 -6 1 1 -6 1 2.5 -6 -1 2.5
";

fn rtrace(dir: &std::path::Path, gpu: &str, rays: &str) -> (bool, String, String) {
    let mut c = Command::new(env!("CARGO_BIN_EXE_candela"));
    c.args(["rtrace", gpu, "-h", "-ovLl", "-ab", "0", "scene.rad"]).current_dir(dir)
        .stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::piped());
    let mut ch = c.spawn().expect("candela");
    ch.stdin.take().unwrap().write_all(rays.as_bytes()).unwrap();
    let o = ch.wait_with_output().unwrap();
    (o.status.success(), String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

#[test]
fn gpu_effective_lengths_match_cpu() {
    let dir = std::env::temp_dir().join(format!("candela-gpu-ol-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("scene.rad"), SCENE).unwrap();
    let mut rays = String::new();
    for k in 0..12 { rays.push_str(&format!("0 0 1.5 -1 {} {}\n", -0.6 + 0.1 * k as f64, -0.2 + 0.05 * k as f64)); }
    let (ok_c, cpu, err_c) = rtrace(&dir, "-g-", &rays);
    assert!(ok_c, "CPU run failed: {err_c}");
    let (ok_g, gpu, err_g) = rtrace(&dir, "-g+", &rays);
    let _ = std::fs::remove_dir_all(&dir);
    if !ok_g && err_g.contains("no usable GPU") {
        eprintln!("skipped (no GPU): {err_g}");
        return;
    }
    assert!(ok_g, "GPU run failed: {err_g}");
    let parse = |s: &str| -> Vec<Vec<f64>> { s.lines().map(|l| l.split_whitespace().map(|w| w.parse().unwrap()).collect()).collect() };
    let (c, g) = (parse(&cpu), parse(&gpu));
    assert_eq!(c.len(), 12);
    assert_eq!(g.len(), 12);
    let mut beyond = 0;
    for (i, (a, b)) in c.iter().zip(&g).enumerate() {
        // v (3), L, l
        let (l_cpu, l_gpu) = (a[4].min(1e10), b[4].min(1e10));
        if l_cpu > a[3] * (1.0 + 1e-6) { beyond += 1; }
        assert!((l_cpu - l_gpu).abs() <= 1e-4 * l_cpu.max(1e-2), "ray {i}: effective length CPU {l_cpu} GPU {l_gpu} (first hit {})", a[3]);
    }
    assert!(beyond >= 3, "only {beyond} rays run on past the first hit: the test checks little");
}
