//! Patterns against real Radiance where the answer hangs on the last bits of the geometry:
//! `fnoise3` on a surface that lies exactly on one of its lattice planes, read from the
//! `.rad` file, from a non-frozen octree and from a frozen one (`oconv -f`).
//!
//! `fnoise3` starts from `(long)(2000*x)`; a panel whose pattern coordinate is exactly on a
//! lattice plane (here pattern z = 1.0, argument z/40 = 0.025 = 50/2000, as office_classic's
//! desk panels under woodpat.cal `-s .05`) gets 49 or 50 depending on whether the stored
//! coordinate came out a hair below or above. A frozen octree stores every real argument
//! through `putflt`/`getflt` (31-bit mantissa), a non-frozen one re-reads the text, so
//! Radiance itself gives a different grain for the two (office view ray 17: 6.33 vs 6.81
//! cd/m2). Candela must reproduce each of them: the `.rad` files and a non-frozen octree as
//! Radiance's non-frozen octree, a frozen octree as Radiance's frozen one.
//!
//! `-ab 0 -av 1 1 1` with no light sources: the value is the pattern times the reflectance,
//! deterministic. Radiance from PATH, else the pyradiance package (as corpus_rtrace.rs);
//! skipped with a message when neither is there.

use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Stdio};

/// Radiance's bin/ and lib/ (pyradiance package), or None to use PATH.
fn radiance() -> Option<(PathBuf, Option<PathBuf>)> {
    if Command::new("rtrace").arg("-version").stdout(Stdio::null()).stderr(Stdio::null()).status().is_ok() {
        return Some((PathBuf::from(""), None));
    }
    let out = Command::new("python3")
        .args(["-c", "import pyradiance,os;print(os.path.dirname(pyradiance.__file__))"])
        .output()
        .ok()?;
    let d = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim());
    (out.status.success() && d.join("bin/rtrace").exists()).then(|| (d.join("bin"), Some(d.join("lib"))))
}

fn run(cmd: &mut Command, input: &str) -> String {
    let mut ch = cmd.stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("spawn");
    ch.stdin.take().unwrap().write_all(input.as_bytes()).unwrap();
    let out = ch.wait_with_output().unwrap();
    assert!(out.status.success(), "{:?} failed: {}", cmd, String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

fn values(s: &str) -> Vec<f64> {
    s.split_whitespace().map(|w| w.parse().unwrap()).collect()
}

fn close(name: &str, a: &[f64], b: &[f64]) {
    assert_eq!(a.len(), b.len(), "{name}: value counts differ");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!((x - y).abs() <= 2e-5 * x.abs() + 2e-6, "{name}: value {i} (ray {}): radiance {x} candela {y}", i / 3);
    }
}

// Grain in [0.3, 0.7]; the lattice panel at z = 0.05 (pattern z = 1.0 after `-s .05`), an
// ordinary panel at z = 0.0517 beside it, both seen from above.
const CAL: &str = "g = .5 + .2*fnoise3(Px/40, Py/40, Pz/40);\n";
const SCENE: &str = "void brightfunc grain\n4 g n.cal -s .05\n0\n0\n\
grain plastic wood\n0\n0\n5 .5 .5 .5 0 0\n\
wood polygon on_lattice\n0\n0\n12  0 0 .05  7.5 0 .05  7.5 2.2 .05  0 2.2 .05\n\
wood polygon off_lattice\n0\n0\n12  0 3 .0517  7.5 3 .0517  7.5 5.2 .0517  0 5.2 .0517\n";

fn rays(y0: f64) -> String {
    let mut s = String::new();
    for i in 0..12 {
        for j in 0..4 {
            let (x, y) = (0.3 + 0.6 * i as f64, y0 + 0.55 * j as f64);
            s.push_str(&format!("{x} {y} 1 {} {} -1\n", 0.05 * (i % 3) as f64 - 0.05, 0.04 * (j as f64 - 1.5)));
        }
    }
    s
}

#[test]
fn fnoise3_on_lattice_plane_frozen_and_not() {
    let Some((bin, lib)) = radiance() else {
        eprintln!("SKIPPED fnoise3_on_lattice_plane_frozen_and_not: Radiance rtrace/oconv not found (PATH or pyradiance)");
        return;
    };
    let d = std::env::temp_dir().join(format!("candela-pat-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(d.join("n.cal"), CAL).unwrap();
    std::fs::write(d.join("s.rad"), SCENE).unwrap();
    let raypath = match (&lib, std::env::var("RAYPATH")) {
        (Some(l), _) => format!(".:{}", l.display()),
        (None, Ok(r)) => format!(".:{r}"),
        (None, Err(_)) => ".".to_string(),
    };
    let tool = |name: &str| -> Command {
        let mut c = Command::new(if bin.as_os_str().is_empty() { PathBuf::from(name) } else { bin.join(name) });
        c.current_dir(&d).env("RAYPATH", &raypath);
        c
    };
    for (oct, frozen) in [("nf.oct", false), ("f.oct", true)] {
        let mut oc = tool("oconv");
        if frozen {
            oc.arg("-f");
        }
        let out = oc.arg("s.rad").output().unwrap();
        assert!(out.status.success(), "oconv: {}", String::from_utf8_lossy(&out.stderr));
        std::fs::write(d.join(oct), &out.stdout).unwrap();
    }
    let opts = ["-h", "-ab", "0", "-av", "1", "1", "1", "-ov"];
    let rtrace = |scene: &str, input: &str| values(&run(tool("rtrace").args(opts).arg(scene), input));
    let candela = |scene: &str, input: &str| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_candela"));
        c.arg("rtrace").arg("-g-").args(opts).arg(scene).current_dir(&d).env("RAYPATH", &raypath);
        values(&run(&mut c, input))
    };

    let on = rays(0.2);
    let (rad_nf, rad_f) = (rtrace("nf.oct", &on), rtrace("f.oct", &on));
    // the test means something only if Radiance's two readings do differ on the lattice panel
    let differ = rad_nf.chunks(3).zip(rad_f.chunks(3)).filter(|(a, b)| (a[0] - b[0]).abs() > 1e-4 * a[0].abs()).count();
    assert!(differ >= 12, "only {differ} of 48 lattice-plane rays differ (by > 1e-4) between Radiance's frozen and non-frozen octree: the test no longer probes the lattice plane");
    close("lattice panel, .rad vs Radiance non-frozen octree", &rad_nf, &candela("s.rad", &on));
    close("lattice panel, non-frozen octree", &rad_nf, &candela("nf.oct", &on));
    close("lattice panel, frozen octree", &rad_f, &candela("f.oct", &on));

    // off the lattice the two readings agree (to print precision) and so must candela
    let off = rays(3.2);
    let (rad_nf, rad_f) = (rtrace("nf.oct", &off), rtrace("f.oct", &off));
    close("off-lattice panel, Radiance frozen vs not", &rad_nf, &rad_f);
    close("off-lattice panel, .rad", &rad_nf, &candela("s.rad", &off));
    close("off-lattice panel, frozen octree", &rad_f, &candela("f.oct", &off));
    let _ = std::fs::remove_dir_all(&d);
}
