//! Direct lighting from every source geometry against real Radiance, single
//! rays at many positions and angles. With `-dj 0` the source samples are
//! deterministic (partition centres), so values must agree to 1e-4 relative.
//! Skipped (with a message) when Radiance's rtrace/oconv are not on PATH.

mod common;
use common::{have, run, values};
use std::process::Command;




/// Compare candela and Radiance on `scene` for `rays` with `opts`.
fn compare(name: &str, scene: &str, rays: &str, opts: &[&str]) {
    if !have("rtrace") || !have("oconv") {
        eprintln!("SKIPPED {name}: Radiance rtrace/oconv not on PATH");
        return;
    }
    let d = std::env::temp_dir().join(format!("candela-src-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(d.join("s.rad"), scene).unwrap();
    let oct = Command::new("oconv").arg("s.rad").current_dir(&d).output().unwrap();
    assert!(oct.status.success());
    std::fs::write(d.join("s.oct"), &oct.stdout).unwrap();
    let rad = run(Command::new("rtrace").args(opts).arg("s.oct").current_dir(&d), rays);
    let ours = run(Command::new(env!("CARGO_BIN_EXE_candela")).arg("rtrace").args(opts).arg("s.rad").current_dir(&d), rays);
    let (a, b) = (values(&rad), values(&ours));
    assert_eq!(a.len(), b.len(), "{name}: value counts differ");
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        let tol = 1e-4 * x.abs().max(1e-6);
        assert!((x - y).abs() <= tol, "{name}: value {i}: radiance {x} candela {y}\nradiance:\n{rad}\ncandela:\n{ours}");
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// Sensor rays on a grid over the floor, looking up and tilted.
fn sensor_rays() -> String {
    let mut s = String::new();
    for i in 0..5 {
        for j in 0..5 {
            let (x, y) = (-2.0 + i as f64, -2.0 + j as f64);
            s.push_str(&format!("{x} {y} 0 0 0 1\n"));
            s.push_str(&format!("{x} {y} 0 0.3 -0.2 0.93\n"));
        }
    }
    s
}

const FLOOR: &str = "void plastic grey 0 0 5 .6 .5 .4 0 0\ngrey polygon floor 0 0 12 -10 -10 -.01 10 -10 -.01 10 10 -.01 -10 10 -.01\n";
const OPTS: &[&str] = &["-h", "-I", "-ov", "-ab", "0", "-dj", "0", "-dt", "0"];

#[test]
fn polygon_quad_source() {
    let scene = format!("void light lamp 0 0 3 10 9 8\nlamp polygon panel 0 0 12 -1 -0.5 3  -1 0.5 3  1 0.5 3  1 -0.5 3\n{FLOOR}");
    compare("quad", &scene, &sensor_rays(), OPTS);
}

#[test]
fn polygon_triangle_source() {
    let scene = format!("void light lamp 0 0 3 10 9 8\nlamp polygon tri 0 0 9 -1 -0.5 2.5  0 1 2.7  1 -0.5 2.5\n{FLOOR}");
    compare("triangle", &scene, &sensor_rays(), OPTS);
}

#[test]
fn sphere_source() {
    let scene = format!("void light lamp 0 0 3 10 9 8\nlamp sphere ball 0 0 4 0.5 0.2 2 0.3\n{FLOOR}");
    compare("sphere", &scene, &sensor_rays(), OPTS);
}

#[test]
fn ring_source_and_distant_source() {
    // rings and distant sources get a random sampling orientation in Radiance, so no subdivision
    let mut opts = OPTS.to_vec();
    opts.extend(["-ds", "0"]);
    let scene = format!("void light lamp 0 0 3 10 9 8\nlamp ring disk 0 0 8 0 0 2.5 0.1 0 -1 0 0.4\nvoid light sun 0 0 3 1e5 1e5 9e4\nsun source s 0 0 4 0.3 0.2 1 0.5\n{FLOOR}");
    compare("ring+distant", &scene, &sensor_rays(), &opts);
}

#[test]
fn cylinder_source() {
    let scene = format!("void light lamp 0 0 3 10 9 8\nlamp cylinder tube 0 0 7 -1.5 0 2  1.5 0 2  0.05\n{FLOOR}");
    compare("cylinder", &scene, &sensor_rays(), OPTS);
}

#[test]
fn spotlight_and_glow() {
    let scene = format!("void spotlight spot 0 0 7 50 50 50 40 0 0 -1\nspot polygon panel 0 0 12 -0.2 -0.2 3 -0.2 0.2 3 0.2 0.2 3 0.2 -0.2 3\nvoid glow g 0 0 4 5 5 5 3\ng sphere gb 0 0 4 1 1 1.5 0.2\n{FLOOR}");
    compare("spot+glow", &scene, &sensor_rays(), OPTS);
}

#[test]
fn shadows_and_glass() {
    let scene = format!("void light lamp 0 0 3 10 9 8\nlamp polygon panel 0 0 12 -1 -0.5 3  -1 0.5 3  1 0.5 3  1 -0.5 3\nvoid glass clear 0 0 3 .9 .9 .9\nclear polygon pane 0 0 12 -3 -3 1.5 3 -3 1.5 3 0 1.5 -3 0 1.5\nvoid plastic black 0 0 5 0 0 0 0 0\nblack sphere blocker 0 0 4 0.5 1 1 0.3\n{FLOOR}");
    compare("shadows", &scene, &sensor_rays(), OPTS);
}

/// Trace output (`-o...t` and `-o...T`): every ray of the tree, indented by depth, as rtrace prints it.
#[test]
fn trace_output_matches_rtrace() {
    if !have("rtrace") || !have("oconv") {
        eprintln!("SKIPPED trace: Radiance rtrace/oconv not on PATH");
        return;
    }
    let scene = format!("void light lamp 0 0 3 10 9 8\nlamp polygon panel 0 0 12 -1 -0.5 3  -1 0.5 3  1 0.5 3  1 -0.5 3\nvoid glass clear 0 0 3 .9 .9 .9\nclear polygon pane 0 0 12 -3 -3 1.5 3 -3 1.5 3 0 1.5 -3 0 1.5\nvoid light sun 0 0 3 1e5 1e5 9e4\nsun source s 0 0 4 0.3 0.2 1 0.5\n{FLOOR}");
    let d = std::env::temp_dir().join(format!("candela-trace-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(d.join("s.rad"), &scene).unwrap();
    let oct = Command::new("oconv").arg("s.rad").current_dir(&d).output().unwrap();
    std::fs::write(d.join("s.oct"), &oct.stdout).unwrap();
    let rays = "0 -1 2.5 0 0 -1\n0.5 -2 2.5 0.1 0.2 -1\n1 1 0.5 0 0 1\n";
    // (no N: Radiance prints a stale normal for shadow rays that reach a distant source)
    for spec in ["-ovtLsmv", "-ovTLsm", "-otodLw"] {
        let opts = ["-h", "-ab", "0", "-dj", "0", spec];
        let rad = run(Command::new("rtrace").args(opts).arg("s.oct").current_dir(&d), rays);
        let ours = run(Command::new(env!("CARGO_BIN_EXE_candela")).arg("rtrace").args(opts).arg("s.rad").current_dir(&d), rays);
        assert_eq!(rad.lines().count(), ours.lines().count(), "{spec}: line counts\n{rad}\n---\n{ours}");
        for (a, b) in rad.lines().zip(ours.lines()) {
            let (ta, tb) = (a.len() - a.trim_start_matches('\t').len(), b.len() - b.trim_start_matches('\t').len());
            assert_eq!(ta, tb, "{spec}: depth differs:\n{a}\n{b}");
            let (wa, wb): (Vec<&str>, Vec<&str>) = (a.split_whitespace().collect(), b.split_whitespace().collect());
            assert_eq!(wa.len(), wb.len());
            for (x, y) in wa.iter().zip(&wb) {
                match (x.parse::<f64>(), y.parse::<f64>()) {
                    (Ok(p), Ok(q)) => assert!((p - q).abs() <= 1e-4 * p.abs().max(1e-6), "{spec}: {p} vs {q}\n{a}\n{b}"),
                    _ => assert_eq!(x, y, "{spec}"),
                }
            }
        }
    }
    let _ = std::fs::remove_dir_all(&d);
}
