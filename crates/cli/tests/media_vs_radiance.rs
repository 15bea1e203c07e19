//! Participating media against real Radiance: the global medium (`-me -ma -mg`, ambient
//! in-scattering from `-av`) and `mist` volumes (extinction, albedo, eccentricity, the
//! sources listed for in-scattering, relayed ones named `mirror>source`, rays starting
//! inside a mist, shadow rays through a mist).
//!
//! Paths without source in-scattering are deterministic and must agree to 1e-4. Source
//! in-scattering places its samples at random along the ray (`srcscatter`), in Radiance as
//! in candela, so those rays are repeated many times and the means compared with a
//! tolerance from the measured spread of both. Skipped (with a message) when Radiance's
//! rtrace/oconv are not on PATH.

mod common;
use common::{have, run, values};
use std::path::PathBuf;
use std::process::Command;




/// A scratch directory with `s.rad` and its octree; None (test skipped) without Radiance.
fn setup(name: &str, scene: &str) -> Option<PathBuf> {
    if !have("rtrace") || !have("oconv") {
        eprintln!("SKIPPED {name}: Radiance rtrace/oconv not on PATH");
        return None;
    }
    let d = std::env::temp_dir().join(format!("candela-media-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(d.join("s.rad"), scene).unwrap();
    let oct = Command::new("oconv").arg("s.rad").current_dir(&d).output().unwrap();
    assert!(oct.status.success(), "oconv: {}", String::from_utf8_lossy(&oct.stderr));
    std::fs::write(d.join("s.oct"), &oct.stdout).unwrap();
    Some(d)
}

/// Radiance's and candela's values for `rays` with `opts`.
fn both(d: &PathBuf, rays: &str, opts: &[&str]) -> (Vec<f64>, Vec<f64>) {
    let rad = run(Command::new("rtrace").arg("-h").args(opts).arg("s.oct").current_dir(d), rays);
    let ours = run(Command::new(env!("CARGO_BIN_EXE_candela")).args(["rtrace", "-g-", "-h"]).args(opts).arg("s.rad").current_dir(d), rays);
    (values(&rad), values(&ours))
}

/// Deterministic comparison to 1e-4 relative.
fn compare(name: &str, scene: &str, rays: &str, opts: &[&str]) {
    let Some(d) = setup(name, scene) else { return };
    let (a, b) = both(&d, rays, opts);
    assert_eq!(a.len(), b.len(), "{name}: value counts differ");
    assert!(a.iter().any(|x| *x > 1e-4), "{name}: everything black, the test probes nothing");
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        let tol = 1e-4 * x.abs().max(1e-6);
        assert!((x - y).abs() <= tol, "{name}: value {i} (ray {}): radiance {x} candela {y}", i / 3);
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// Each ray of `rays` repeated `n` times; per ray and channel the means must agree within
/// 4.5 standard errors of their difference (from both programs' spread), plus 1e-6 relative.
/// Returns the largest |z| seen.
fn compare_stats(name: &str, scene: &str, rays: &[&str], n: usize, opts: &[&str]) -> f64 {
    let Some(d) = setup(name, scene) else { return 0.0 };
    let mut input = String::new();
    for r in rays {
        for _ in 0..n { input.push_str(r); input.push('\n'); }
    }
    let (a, b) = both(&d, &input, opts);
    assert_eq!(a.len(), b.len(), "{name}: value counts differ");
    let stats = |v: &[f64], ray: usize, ch: usize| {
        let xs: Vec<f64> = (0..n).map(|k| v[(ray * n + k) * 3 + ch]).collect();
        let m = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1) as f64;
        (m, var)
    };
    let mut zmax: f64 = 0.0;
    for (ray, rtext) in rays.iter().enumerate() {
        for ch in 0..3 {
            let ((ma, va), (mb, vb)) = (stats(&a, ray, ch), stats(&b, ray, ch));
            let se = ((va + vb) / n as f64).sqrt();
            let diff = (ma - mb).abs();
            assert!(ma > 1e-5, "{name}: ray {ray} ({}) is black in Radiance, the test probes nothing", rtext);
            assert!(diff <= 4.5 * se + 1e-6 * ma.abs(),
                "{name}: ray {ray} ({}) channel {ch}: radiance mean {ma} candela mean {mb}, difference {diff} = {:.1} standard errors ({se})",
                rtext, diff / se.max(1e-300));
            if se > 0.0 { zmax = zmax.max(diff / se); }
        }
    }
    eprintln!("{name}: {} rays x {n}: largest |z| {zmax:.2}", rays.len());
    let _ = std::fs::remove_dir_all(&d);
    zmax
}

const FLOOR: &str = "void plastic grey 0 0 5 .6 .5 .4 0 0\ngrey polygon floor 0 0 12 -10 -10 -2 10 -10 -2 10 10 -2 -10 10 -2\n";

/// A light bulb inside a mist ball that lists it, over a floor.
fn bulb_in_mist(margs: &str) -> String {
    format!("void light lamp 0 0 3 100 90 80\nlamp sphere bulb 0 0 4 0 0 0 0.1\n\
             void mist fog 1 bulb 0 {margs}\nfog sphere fogball 0 0 4 0 0 0 1.5\n{FLOOR}")
}

/// Rays seen from outside the ball, through it at several offsets and angles.
const THROUGH: &[&str] = &["0 -5 0.5 0 1 0", "0 -5 -0.5 0 1 -0.1", "0.3 -5 0.2 -0.05 1 0.02", "-4 -4 0 1 1 0.05", "0 0 5 0.05 0.1 -1"];

#[test]
fn mist_source_scattering_isotropic_and_forward() {
    // isotropic, one sample per ray (-ms 0)
    compare_stats("mist_iso", &bulb_in_mist("6 0.2 0.3 0.4 0.8 0.7 0.6"), THROUGH, 1500, &["-ab", "0", "-dj", "0", "-ds", "0"]);
    // forward scattering, stratified samples every 0.05 (up to 16 a segment)
    compare_stats("mist_hg", &bulb_in_mist("7 0.2 0.3 0.4 0.8 0.7 0.6 0.3"), THROUGH, 1500, &["-ab", "0", "-dj", "0", "-ds", "0", "-ms", "0.05"]);
}

#[test]
fn mist_inside_global_medium_with_jitter() {
    // the mist adds to the global medium; leaving it restores -me/-ma/-mg; source jitter
    compare_stats("mist_global", &bulb_in_mist("7 0.2 0.3 0.4 0.8 0.7 0.6 0.3"), THROUGH, 1500,
        &["-ab", "0", "-dj", "0.7", "-ms", "0.3", "-mg", "0.5", "-me", "0.01", "0.02", "0.03", "-ma", ".5", ".5", ".5", "-av", ".1", ".1", ".1"]);
}

#[test]
fn mist_box_distant_source_and_relay() {
    // a box of mist polygons with a bulb, the sun and the bulb's image in a mirror listed
    // (`mir>bulb`); rays from outside and from inside the box (the mist is found when
    // the ray leaves it). -dp 0: Radiance looks a mist's sources up at its first hit, which
    // with the virtual-source pretest can come before the relayed source exists.
    let scene = format!("void light sun 0 0 3 1e4 1e4 9e3\nsun source s 0 0 4 0.3 0.2 1 0.5\n\
        void light lamp 0 0 3 100 90 80\nlamp sphere bulb 0 0 4 1.5 0 0 0.1\n\
        void mirror m 0 0 3 .8 .8 .8\nm polygon mir 0 0 12 3 -3 -3 3 -3 3 3 3 3 3 3 -3\n\
        void mist fog 3 bulb s mir>bulb 0 7 0.2 0.3 0.4 0.8 0.7 0.6 0.3\n\
        fog polygon f1 0 0 12 -2 -2 -1 -2 2 -1 2 2 -1 2 -2 -1\n\
        fog polygon f2 0 0 12 -2 -2 2 2 -2 2 2 2 2 -2 2 2\n\
        fog polygon f3 0 0 12 -2 -2 -1 2 -2 -1 2 -2 2 -2 -2 2\n\
        fog polygon f4 0 0 12 -2 2 -1 -2 2 2 2 2 2 2 2 -1\n\
        fog polygon f5 0 0 12 -2 -2 -1 -2 -2 2 -2 2 2 -2 2 -1\n\
        fog polygon f6 0 0 12 2 -2 -1 2 2 -1 2 2 2 2 -2 2\n{FLOOR}");
    let rays = ["0 -5 0.5 0 1 0", "0 -5 -0.5 0.2 1 -0.1", "0 0 0 0.2 1 -0.1", "1 0.5 0 0.3 -1 -0.6", "-5 0 0.5 1 0.1 0"];
    compare_stats("mist_box", &scene, &rays, 1500, &["-ab", "0", "-dj", "0", "-ds", "0", "-ms", "0.1", "-dp", "0"]);
}

#[test]
fn shadows_through_mist_are_deterministic() {
    // rays that miss the mist but see the floor lit through it: absorption only
    // (extinction times 1 - albedo) along the shadow rays, no random sampling
    let mut rays = String::new();
    for i in 0..6 {
        for j in 0..4 {
            let (x, y) = (-2.5 + i as f64, -2.5 + 1.7 * j as f64);
            rays.push_str(&format!("{x} {y} -1.9 0.1 0.05 -1\n{x} {y} -1.95 -0.3 0.2 -0.9\n"));
        }
    }
    compare("mist_shadow", &bulb_in_mist("6 0.4 0.3 0.2 0.5 0.6 0.7"), &rays, &["-ab", "0", "-dj", "0", "-ds", "0"]);
    // with a pattern scaling the extinction and a shadowing sphere inside
    let scene = format!("void light lamp 0 0 3 100 90 80\nlamp sphere bulb 0 0 4 0 0 0 0.1\n\
        void brightfunc dens 2 1.5+Pz/3 . 0 0\ndens mist fog 1 bulb 0 3 0.4 0.3 0.2\nfog sphere fogball 0 0 4 0 0 0 1.5\n\
        void plastic black 0 0 5 0 0 0 0 0\nblack sphere blocker 0 0 4 0.4 0.2 -0.6 0.15\n{FLOOR}");
    compare("mist_shadow_pattern", &scene, &rays, &["-ab", "0", "-dj", "0", "-ds", "0"]);
}

#[test]
fn global_medium_without_mist() {
    // -me/-ma/-mg alone: extinction along every ray, absorption only along shadow rays,
    // ambient in-scattering from -av; no sources listed, so no random sampling
    let scene = format!("void light lamp 0 0 3 100 90 80\nlamp sphere bulb 0 0 4 0 0 1 0.2\n\
        void plastic red 0 0 5 .7 .2 .1 0 0\nred sphere ball 0 0 4 1 1 -1 0.6\n{FLOOR}");
    let mut rays = String::new();
    for i in 0..5 {
        for j in 0..5 {
            let (x, y) = (-3.0 + 1.5 * i as f64, -6.0 + 0.5 * j as f64);
            rays.push_str(&format!("{x} {y} 1 {} 1 -0.5\n", -0.1 * x));
        }
    }
    rays.push_str("0 -6 1 0 1 0.3\n0 -6 1 0 0.1 1\n");
    compare("global_medium", &scene, &rays, &["-ab", "0", "-dj", "0", "-ds", "0", "-me", "0.05", "0.1", "0.2", "-ma", "0.6", "0.5", "0.4", "-mg", "0.4", "-av", "0.2", "0.3", "0.4"]);
}
