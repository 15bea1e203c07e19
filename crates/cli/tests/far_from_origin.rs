//! A scene placed 10 km from the origin renders like the same scene at the
//! origin (double precision on the CPU): hit distances to 1e-6 and direct
//! lighting to 1e-4 relative on the Cornell box.

use std::io::Write;
use std::process::{Command, Stdio};

fn corpus() -> std::path::PathBuf {
    match std::env::var_os("CANDELA_SHARED") {
        Some(s) => std::path::PathBuf::from(s).join("corpus"),
        None => std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/corpus"),
    }
}

fn rtrace(dir: &std::path::Path, scene: &str, opts: &[&str], rays: &str) -> Vec<f64> {
    let mut ch = Command::new(env!("CARGO_BIN_EXE_candela")).arg("rtrace").args(opts).arg(scene)
        .current_dir(dir).env("RAYPATH", format!(".:{}", corpus().join("radlib").display()))
        .stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    ch.stdin.take().unwrap().write_all(rays.as_bytes()).unwrap();
    let out = ch.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap().split_whitespace().map(|w| w.parse().unwrap()).collect()
}

#[test]
fn cornell_box_10km_away() {
    let case = corpus().join("cornell_box");
    if !case.join("cornell.rad").exists() {
        eprintln!("SKIPPED: corpus not found at {}", case.display());
        return;
    }
    let (dx, dy, dz) = (10000.0, -10000.0, 300.0);
    let text = std::fs::read_to_string(case.join("cornell.rad")).unwrap();
    // translate every object with our own parser-independent method: wrap in an xform-free
    // copy where polygon vertices and sphere centres are shifted
    let far = shift_scene(&text, dx, dy, dz);
    let d = std::env::temp_dir().join(format!("candela-far-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(d.join("near.rad"), &text).unwrap();
    std::fs::write(d.join("far.rad"), &far).unwrap();
    // sensors nudged off the grid so no ray is exactly tangent to the sphere
    // (tangent hits flip with the last bit of the input either way)
    let grid = std::fs::read_to_string(case.join("sensors_irr.pts")).unwrap();
    let pts: Vec<Vec<f64>> = grid.lines().filter(|l| !l.trim().is_empty())
        .map(|l| l.split_whitespace().map(|w| w.parse().unwrap()).collect()).collect();
    let fmt = |v: &Vec<f64>, ox: f64, oy: f64, oz: f64| format!("{} {} {} {} {} {}\n", v[0] + 0.0123 + ox, v[1] + 0.0071 + oy, v[2] + oz, v[3], v[4], v[5]);
    let sensors: String = pts.iter().map(|v| fmt(v, 0.0, 0.0, 0.0)).collect();
    let shifted: String = pts.iter().map(|v| fmt(v, dx, dy, dz)).collect();
    let near_dist = rtrace(&d, "near.rad", &["-h", "-oL"], &sensors);
    let far_dist = rtrace(&d, "far.rad", &["-h", "-oL"], &shifted);
    assert_eq!(near_dist.len(), far_dist.len());
    for (a, b) in near_dist.iter().zip(&far_dist) {
        assert!((a - b).abs() <= 1e-6 * a.abs().max(1.0), "distance {a} vs {b}");
    }
    let opts = ["-h", "-I", "-ov", "-ab", "0", "-dj", "0"];
    let near = rtrace(&d, "near.rad", &opts, &sensors);
    let far = rtrace(&d, "far.rad", &opts, &shifted);
    for (a, b) in near.iter().zip(&far) {
        assert!((a - b).abs() <= 1e-4 * a.abs().max(1e-3), "irradiance {a} vs {b}");
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// Shift polygons (all vertices) and spheres (centre) of a simple scene.
fn shift_scene(text: &str, dx: f64, dy: f64, dz: f64) -> String {
    let words: Vec<&str> = text.lines().map(|l| l.split('#').next().unwrap()).flat_map(|l| l.split_whitespace()).collect();
    let mut out = String::new();
    let mut i = 0;
    while i < words.len() {
        let (m, t, n) = (words[i], words[i + 1], words[i + 2]);
        i += 3;
        let ns: usize = words[i].parse().unwrap();
        let s = &words[i + 1..i + 1 + ns];
        i += 1 + ns;
        let ni: usize = words[i].parse().unwrap();
        i += 1 + ni;
        let nf: usize = words[i].parse().unwrap();
        let mut f: Vec<f64> = words[i + 1..i + 1 + nf].iter().map(|w| w.parse().unwrap()).collect();
        i += 1 + nf;
        match t {
            "polygon" => for k in 0..nf / 3 { f[3 * k] += dx; f[3 * k + 1] += dy; f[3 * k + 2] += dz; },
            "sphere" | "bubble" => { f[0] += dx; f[1] += dy; f[2] += dz; }
            _ => {}
        }
        out.push_str(&format!("{m} {t} {n}\n{ns} {}\n0\n{nf} {}\n", s.join(" "), f.iter().map(|x| format!("{x:.17}")).collect::<Vec<_>>().join(" ")));
    }
    out
}
