//! `candela rpict` against the real Radiance 6.0a `rpict` on small scenes
//! made here: headers (getinfo, dates left out), pixel-exact adaptive
//! sampling on emitter-only scenes (`-pj 0` makes pixel values identical, so
//! every sampling decision must agree), small-source drawing, depth files,
//! bad views, sequences, recovery, and `-ps 4` statistics on the Cornell box.
//!
//! Environment: `CANDELA_RADIANCE_BIN` (folder with Radiance's `bin/` and
//! `lib/`; default: the pyradiance package), `CANDELA_SHARED` (default
//! `../shared` beside the checkout). Without Radiance the comparisons are
//! skipped with a message; the self-contained checks still run.

mod common;
use common::{candela, radiance_dir, shared_dir};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};



fn radiance_or_skip(test: &str) -> Option<PathBuf> {
    let r = radiance_dir(&["rpict"]);
    if r.is_none() {
        eprintln!("{test}: SKIPPED (Radiance not found; set CANDELA_RADIANCE_BIN or install pyradiance)");
    }
    r
}


/// A fresh scratch folder for one test.
fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("rpict_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// RAYPATH with Radiance's library (rayinit.cal).
fn raypath(rad: Option<&Path>) -> String {
    match rad {
        Some(r) => format!(".:{}", r.join("lib").display()),
        None => match shared_dir() {
            Some(s) => format!(".:{}", s.join("corpus/radlib").display()),
            None => ".".to_string(),
        },
    }
}

fn run(dir: &Path, prog: &str, args: &[&str], stdin: &[u8], rad: Option<&Path>) -> Output {
    let mut cmd = if prog == "candela" {
        let mut c = Command::new(candela());
        c.arg("rpict");
        c
    } else {
        Command::new(rad.expect("radiance").join("bin").join(prog))
    };
    let mut child = cmd
        .args(args)
        .current_dir(dir)
        .env("RAYPATH", raypath(rad))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    {
        use std::io::Write;
        let mut si = child.stdin.take().unwrap();
        let _ = si.write_all(stdin);
    }
    child.wait_with_output().unwrap()
}

/// Header lines (without the dates) and the bytes after the resolution line.
fn split_picture(data: &[u8]) -> (Vec<String>, String, Vec<u8>) {
    let end = data.windows(2).position(|w| w == b"\n\n").expect("header end") + 2;
    let header: Vec<String> = String::from_utf8_lossy(&data[..end])
        .lines()
        .filter(|l| !l.starts_with("CAPDATE=") && !l.starts_with("GMT=") && !l.is_empty())
        .map(String::from)
        .collect();
    let rl = data[end..].iter().position(|&c| c == b'\n').unwrap() + end + 1;
    let res = String::from_utf8_lossy(&data[end..rl]).trim_end().to_string();
    (header, res, data[rl..].to_vec())
}

/// An emitter-only scene: a 10×10 checkerboard of glow squares with varied
/// colours and two glowing spheres (every ray is exactly one ray, values are
/// deterministic). With `lights`, three small light sources are added (two
/// spheres, one thin panel) for source drawing.
fn glow_scene(dir: &Path, lights: bool) {
    let mut s = String::new();
    let vals = [0.2, 0.5, 1.0, 1.03, 2.0, 5.0];
    let mut k = 7u32;
    for i in 0..10 {
        for j in 0..10 {
            k = k.wrapping_mul(1103515245).wrapping_add(12345);
            let v = vals[(k >> 16) as usize % vals.len()];
            let g = 0.8 + 0.4 * (((k >> 8) & 255) as f64 / 255.0);
            let n = i * 10 + j;
            let (x0, y0) = (i - 5, j - 5);
            s += &format!("void glow g{n} 0 0 4 {v} {:.3} {:.3} 0\n", v * g, v * 0.9);
            s += &format!("g{n} polygon p{n} 0 0 12 {x0} {y0} 0 {} {y0} 0 {} {} 0 {x0} {} 0\n", x0 + 1, x0 + 1, y0 + 1, y0 + 1);
        }
    }
    s += "void glow gs 0 0 4 3 1 0.5 0\ngs sphere ball 0 0 4 0.3 0.2 1 0.7\n";
    s += "void glow gs2 0 0 4 0.1 0.1 0.1 0\ngs2 sphere ball2 0 0 4 -1.3 -0.2 0.6 0.25\n";
    if lights {
        s += "void light lt 0 0 3 50 40 30\nlt sphere lamp1 0 0 4 1.1 1.3 2 0.03\nlt sphere lamp2 0 0 4 -2.1 0.75 1.5 0.05\n";
        s += "void light lt2 0 0 3 20 20 30\nlt2 polygon panel 0 0 12 -0.5 -2 2.5 -0.45 -2 2.5 -0.45 -1.2 2.5 -0.5 -1.2 2.5\n";
    }
    std::fs::write(dir.join("s.rad"), s).unwrap();
}

fn oconv(dir: &Path, rad: &Path) {
    let o = Command::new(rad.join("bin/oconv")).arg("s.rad").current_dir(dir).output().unwrap();
    assert!(o.status.success(), "oconv: {}", String::from_utf8_lossy(&o.stderr));
    std::fs::write(dir.join("s.oct"), o.stdout).unwrap();
}

const GLOW_VIEW: &[&str] = &["-vp", "0.2", "-0.3", "6", "-vd", "0", "0", "-1", "-vu", "0", "1", "0", "-vh", "70", "-vv", "70"];

fn args<'a>(base: &[&'a str], more: &[&'a str]) -> Vec<&'a str> {
    base.iter().chain(more.iter()).copied().collect()
}

#[test]
fn adaptive_sampling_is_pixel_exact() {
    let Some(rad) = radiance_or_skip("adaptive_sampling_is_pixel_exact") else { return };
    let d = scratch("exact");
    glow_scene(&d, false);
    oconv(&d, &rad);
    // odd sizes, several -ps, -z (depth takes part in the decisions), several bands
    for (ps, x, y, z) in [("1", "97", "83", false), ("2", "97", "83", false), ("4", "128", "128", true), ("4", "611", "499", false), ("7", "200", "150", true), ("16", "97", "83", false)] {
        let mut a = args(GLOW_VIEW, &["-pj", "0", "-ps", ps, "-x", x, "-y", y]);
        if z {
            a.extend(["-z", "depth.z"]);
        }
        let mut ra = a.clone();
        ra.push("s.oct");
        let r = run(&d, "rpict", &ra, b"", Some(&rad));
        assert!(r.status.success());
        let rz = if z { std::fs::read(d.join("depth.z")).unwrap() } else { Vec::new() };
        let _ = std::fs::remove_file(d.join("depth.z"));
        let mut ca = a.clone();
        ca.push("s.oct");
        let c = run(&d, "candela", &ca, b"", Some(&rad));
        assert!(c.status.success(), "{}", String::from_utf8_lossy(&c.stderr));
        let cz = if z { std::fs::read(d.join("depth.z")).unwrap() } else { Vec::new() };
        let _ = std::fs::remove_file(d.join("depth.z"));
        let (rh, rres, rpix) = split_picture(&r.stdout);
        let (ch, cres, cpix) = split_picture(&c.stdout);
        assert_eq!(rres, cres, "-ps {ps} {x}x{y}");
        assert_eq!(rh, ch, "-ps {ps} {x}x{y}: headers");
        assert!(rpix == cpix, "-ps {ps} {x}x{y}: pixels differ from Radiance's");
        if z {
            let (w, h): (usize, usize) = (cres.split_whitespace().nth(3).unwrap().parse().unwrap(), cres.split_whitespace().nth(1).unwrap().parse().unwrap());
            assert_eq!(cz.len(), 4 * w * h, "depth file size");
            assert!(rz == cz, "-ps {ps}: depth file differs from Radiance's");
        }
    }
}

#[test]
fn small_sources_are_drawn_like_radiance() {
    let Some(rad) = radiance_or_skip("small_sources_are_drawn_like_radiance") else { return };
    let d = scratch("srcdraw");
    glow_scene(&d, true);
    oconv(&d, &rad);
    for ps in ["4", "8"] {
        let a = args(GLOW_VIEW, &["-pj", "0", "-ps", ps, "-x", "300", "-y", "256", "s.oct"]);
        let r = run(&d, "rpict", &a, b"", Some(&rad));
        let c = run(&d, "candela", &a, b"", Some(&rad));
        assert!(r.status.success() && c.status.success(), "{}", String::from_utf8_lossy(&c.stderr));
        let (rh, _, rp) = split_picture(&r.stdout);
        let (ch, _, cp) = split_picture(&c.stdout);
        assert_eq!(rh, ch);
        assert!(rp == cp, "-ps {ps}: pixels with drawn sources differ from Radiance's");
    }
}

#[test]
fn headers_match_radiance() {
    let Some(rad) = radiance_or_skip("headers_match_radiance") else { return };
    let d = scratch("headers");
    glow_scene(&d, false);
    oconv(&d, &rad);
    let cases: &[&[&str]] = &[
        &["-vp", "0", "-6", "2", "-vd", "0", "1", "-0.3", "-x", "64", "-y", "48"],
        &["-x", "64", "-y", "64", "-pa", "1.5", "-vp", "0.13", "0.07", "5", "-vd", "0", "0", "-1", "-vu", "0", "1", "0"],
        &["-x", "64", "-y", "48", "-pa", "0", "-vp", "0.13", "0.07", "5", "-vd", "0", "0", "-1", "-vu", "0", "1", "0"],
        &["-vth", "-vh", "180", "-vv", "180", "-x", "40", "-y", "30", "-vp", "0.13", "0.07", "5", "-vd", "0", "0", "-1", "-vu", "0", "1", "0"],
        &["-pXYZ", "-x", "16", "-y", "16", "-vp", "0.13", "0.07", "5", "-vd", "0", "0", "-1", "-vu", "0", "1", "0"],
        &["-pc", "0.7", "0.3", "0.2", "0.7", "0.1", "0.05", "0.3127", "0.329", "-x", "16", "-y", "16", "-vp", "0.13", "0.07", "5", "-vd", "0", "0", "-1", "-vu", "0", "1", "0"],
        &["-vtl", "-vh", "8", "-vv", "6", "-x", "32", "-y", "32", "-vp", "0.13", "0.07", "5", "-vd", "0", "0", "-2", "-vu", "0", "1", "0", "-vs", "0.1", "-vl", "-0.2"],
    ];
    for c in cases {
        let a = args(c, &["-pj", "0", "s.oct"]);
        let r = run(&d, "rpict", &a, b"", Some(&rad));
        let o = run(&d, "candela", &a, b"", Some(&rad));
        assert!(r.status.success() && o.status.success(), "{c:?}: {}", String::from_utf8_lossy(&o.stderr));
        let (rh, rres, rp) = split_picture(&r.stdout);
        let (oh, ores, op) = split_picture(&o.stdout);
        assert_eq!(rh, oh, "{c:?}");
        assert_eq!(rres, ores, "{c:?}");
        assert!(rp == op, "{c:?}: pixels");
    }
    // getinfo reads our header like Radiance's (same lines, dates aside)
    let a = args(&["-x", "8", "-y", "8", "-vp", "0", "0", "5", "-vd", "0", "0", "-1", "-vu", "0", "1", "0", "-o", "c.hdr"], &["s.oct"]);
    assert!(run(&d, "candela", &a, b"", Some(&rad)).status.success());
    let gi = Command::new(rad.join("bin/getinfo")).arg("c.hdr").current_dir(&d).output().unwrap();
    let text = String::from_utf8_lossy(&gi.stdout);
    for want in ["oconv s.rad", "rpict -x 8 -y 8", "SOFTWARE= RADIANCE 6.0a", "VIEW= -vtv -vp 0 0 5 -vd 0 0 -1", "CAPDATE=", "GMT=", "PRIMARIES= 0.6400", "FORMAT=32-bit_rle_rgbe"] {
        assert!(text.contains(want), "getinfo lacks {want:?}:\n{text}");
    }
}

#[test]
fn bad_views_are_rejected() {
    let rad = radiance_dir(&["rpict"]);
    let d = scratch("badview");
    glow_scene(&d, false);
    let scene = if let Some(r) = &rad {
        oconv(&d, r);
        "s.oct"
    } else {
        "s.rad"
    };
    let cases: &[(&[&str], &str, i32)] = &[
        (&["-vh", "0"], "rpict: fatal - illegal horizontal view size", 1),
        (&["-vh", "180"], "rpict: fatal - illegal horizontal view size", 1),
        (&["-vv", "0"], "rpict: fatal - illegal vertical view size", 1),
        (&["-vd", "0", "0", "1"], "rpict: fatal - view up parallel to view direction", 1),
        (&["-vd", "0", "0", "0"], "rpict: fatal - zero view direction", 1),
        (&["-vu", "0", "0", "0"], "rpict: fatal - zero view up vector", 1),
        (&["-vo", "2", "-va", "1"], "rpict: fatal - illegal fore/aft clipping plane", 1),
        (&["-vo", "-1"], "rpict: fatal - illegal fore/aft clipping plane", 1),
        (&["-vta", "-vh", "400"], "rpict: fatal - illegal horizontal view size", 1),
        (&["-vth", "-vh", "200"], "rpict: fatal - illegal horizontal view size", 1),
        (&["-vts", "-vh", "360"], "rpict: fatal - illegal horizontal view size", 1),
        (&["-vtc", "-vh", "400"], "rpict: fatal - illegal horizontal view size", 1),
        (&["-vtx"], "rpict: fatal - unknown view type", 1),
        (&["-vf", "nonexistent.vf"], "rpict: system - cannot open view file \"nonexistent.vf\": No such file or directory", 2),
    ];
    for (v, msg, code) in cases {
        let a = args(v, &["-x", "16", "-y", "16", "-o", "out.hdr", scene]);
        let o = run(&d, "candela", &a, b"", rad.as_deref());
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(*code), "{v:?}: {err}");
        assert_eq!(err.lines().next(), Some(*msg), "{v:?}");
        assert!(err.lines().nth(1).is_some_and(|l| l.starts_with("rpict: 0 rays, 0.00% after")), "{v:?}: {err}");
        assert!(!d.join("out.hdr").exists(), "{v:?}: output file left behind");
        if let Some(r) = &rad {
            let ro = run(&d, "rpict", &a, b"", Some(r));
            let rerr = String::from_utf8_lossy(&ro.stderr);
            assert_eq!(ro.status.code(), o.status.code(), "{v:?}");
            assert_eq!(rerr.lines().next(), err.lines().next(), "{v:?}");
            let _ = std::fs::remove_file(d.join("out.hdr"));
        }
    }
    // a bad view in a sequence: the frame's file is removed, exit 1
    let o = run(&d, "candela", &["-S", "1", "-x", "8", "-y", "8", "-o", "f%d.hdr", scene], b"VIEW= -vp 0 0 5 -vd 0 0 -1 -vu 0 1 0\nVIEW= -vh 0\n", rad.as_deref());
    assert_eq!(o.status.code(), Some(1));
    assert!(d.join("f1.hdr").exists() && !d.join("f2.hdr").exists());
}

#[test]
fn sequences_write_frames() {
    let rad = radiance_dir(&["rpict"]);
    let d = scratch("seq");
    glow_scene(&d, false);
    let scene = if let Some(r) = &rad {
        oconv(&d, r);
        "s.oct"
    } else {
        "s.rad"
    };
    let views = b"VIEW= -vp 0 0 5 -vd 0 0 -1 -vu 0 1 0\nnot a view\nrpict -vp 0.5 0 5\nVIEW= -vh 30\n";
    let a = ["-S", "3", "-x", "16", "-y", "16", "-o", "fr%02d.hdr", "-z", "fr%02d.z", scene];
    let o = run(&d, "candela", &a, views, rad.as_deref());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in 3..=5 {
        let p = std::fs::read(d.join(format!("fr{f:02}.hdr"))).unwrap();
        let (h, res, _) = split_picture(&p);
        assert!(h.contains(&format!("FRAME={f}")), "{h:?}");
        assert!(h.iter().any(|l| l == "#?RADIANCE") && h.iter().any(|l| l.starts_with("SOFTWARE=")));
        assert_eq!(res, if f == 5 { "-Y       16 +X       10" } else { "-Y       16 +X       16" }, "frame {f}");
        assert_eq!(std::fs::metadata(d.join(format!("fr{f:02}.z"))).unwrap().len(), if f == 5 { 16 * 10 * 4 } else { 16 * 16 * 4 });
    }
    let h5 = split_picture(&std::fs::read(d.join("fr05.hdr")).unwrap()).0;
    assert!(h5.iter().any(|l| l.starts_with("VIEW= -vtv -vp 0.5 0 5 -vd 0 0 -1 -vu 0 1 0 -vh 30 ")), "{h5:?}");
    assert!(!d.join("fr06.hdr").exists());
    // run again: every frame exists, all are skipped
    let o = run(&d, "candela", &a, views, rad.as_deref());
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("rpict: warning - no output produced"));
    // to stdout: the common header once, then each frame's own lines (as Radiance does)
    let s = ["-S", "1", "-x", "4", "-y", "4", "-pj", "0", scene];
    let o = run(&d, "candela", &s, views, rad.as_deref());
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(text.matches("#?RADIANCE").count(), 1);
    assert_eq!(text.matches("FRAME=").count(), 3);
    assert_eq!(text.matches("\n-Y        4 +X ").count(), 3);
    if let Some(r) = &rad {
        let ro = run(&d, "rpict", &s, views, Some(r));
        let strip = |b: &[u8]| -> Vec<u8> {
            String::from_utf8_lossy(b).lines().filter(|l| !l.starts_with("CAPDATE=") && !l.starts_with("GMT=")).collect::<Vec<_>>().join("\n").into_bytes()
        };
        assert!(strip(&ro.stdout) == strip(&o.stdout), "-S to stdout differs from Radiance's");
    }
}

#[test]
fn recovery_completes_a_picture() {
    let rad = radiance_dir(&["rpict"]);
    let d = scratch("recover");
    glow_scene(&d, false);
    let scene = if let Some(r) = &rad {
        oconv(&d, r);
        "s.oct"
    } else {
        "s.rad"
    };
    let v = ["-x", "64", "-y", "64", "-pj", "0", "-ps", "1", "-vp", "0", "0", "5", "-vd", "0", "0", "-1", "-vu", "0", "1", "0"];
    let full = run(&d, "candela", &args(&v, &["-o", "full.hdr", scene]), b"", rad.as_deref());
    assert!(full.status.success());
    let data = std::fs::read(d.join("full.hdr")).unwrap();
    std::fs::write(d.join("part.hdr"), &data[..data.len() * 2 / 3]).unwrap();
    // -ro: recover in place (view and size come from the file)
    let o = run(&d, "candela", &["-ps", "1", "-pj", "0", "-ro", "part.hdr", scene], b"", rad.as_deref());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (_, res, pix) = split_picture(&std::fs::read(d.join("part.hdr")).unwrap());
    let (_, fres, fpix) = split_picture(&data);
    assert_eq!(res, fres);
    assert!(pix == fpix, "recovered picture differs (same view, -pj 0, emitters only)");
    let leftovers: Vec<_> = std::fs::read_dir(&d).unwrap().filter_map(|e| e.ok()).filter(|e| e.file_name().to_string_lossy().starts_with("rf")).collect();
    assert!(leftovers.is_empty(), "temporary recover file left behind");
    // -r to stdout: the recover file is removed
    std::fs::write(d.join("part2.hdr"), &data[..data.len() / 2]).unwrap();
    let o = run(&d, "candela", &["-ps", "1", "-pj", "0", "-r", "part2.hdr", "-x", "64", "-y", "64", scene], b"", rad.as_deref());
    assert!(o.status.success());
    assert!(!d.join("part2.hdr").exists());
    assert!(split_picture(&o.stdout).2 == fpix);
}

#[test]
fn ps4_statistics_match_radiance_on_cornell_box() {
    let Some(rad) = radiance_or_skip("ps4_statistics_match_radiance_on_cornell_box") else { return };
    let Some(shared) = shared_dir() else {
        eprintln!("ps4_statistics_match_radiance_on_cornell_box: SKIPPED (shared/corpus not found; set CANDELA_SHARED)");
        return;
    };
    let case = shared.join("corpus/cornell_box");
    let d = scratch("ps4");
    let rp = format!(".:{}", shared.join("corpus/radlib").display());
    let o = Command::new(rad.join("bin/oconv")).arg("cornell.rad").current_dir(&case).env("RAYPATH", &rp).output().unwrap();
    std::fs::write(d.join("c.oct"), o.stdout).unwrap();
    let opts = ["-vf", "cornell.vf", "-x", "128", "-y", "128", "-ps", "4", "-ab", "0", "-av", "0.05", "0.05", "0.05"];
    let oct = d.join("c.oct");
    let r = Command::new(rad.join("bin/rpict")).args(opts).arg(&oct).current_dir(&case).env("RAYPATH", &rp).output().unwrap();
    let c = Command::new(candela()).arg("rpict").args(opts).arg("cornell.rad").current_dir(&case).env("RAYPATH", &rp).output().unwrap();
    assert!(r.status.success() && c.status.success(), "{}", String::from_utf8_lossy(&c.stderr));
    std::fs::write(d.join("r.hdr"), &r.stdout).unwrap();
    std::fs::write(d.join("c.hdr"), &c.stdout).unwrap();
    let cmp = Command::new("python3")
        .arg(shared.join("tools/radcheck.py"))
        // (at 64x64 even two Radiance runs with different jitter fail the
        // max-difference limit on this scene's edges; at 32x32 they pass)
        .args(["hdrcompare", "r.hdr", "c.hdr", "--size", "32"])
        .current_dir(&d)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&cmp.stdout);
    eprintln!("{text}");
    assert!(cmp.status.success(), "-ps 4 picture differs from Radiance's -ps 4: {text}");
}
