//! Compare our view rays, sizes and VIEW= text with real Radiance (`vwrays`,
//! `rpict`, `oconv`) where it is installed (PATH, `$RADIANCE_BIN`, or the
//! pyradiance package); tests skip (pass, with a note) where it is not.

use candela_io::header::read_header;
use candela_io::view::{normaspect, parse_view_arg, read_view_file, View, FTINY};
use std::path::PathBuf;
use std::process::Command;

fn rad_bin(name: &str) -> Option<PathBuf> {
    let mut dirs: Vec<PathBuf> = Vec::new();
    if let Ok(d) = std::env::var("RADIANCE_BIN") {
        dirs.push(d.into());
    }
    if let Ok(p) = std::env::var("PATH") {
        dirs.extend(std::env::split_paths(&p));
    }
    if let Ok(out) = Command::new("python3").args(["-c", "import pyradiance,os;print(os.path.dirname(pyradiance.__file__))"]).output() {
        if out.status.success() {
            dirs.push(PathBuf::from(String::from_utf8_lossy(&out.stdout).trim()).join("bin"));
        }
    }
    dirs.into_iter().map(|d| d.join(name)).find(|p| p.is_file())
}

fn corpus() -> Option<PathBuf> {
    let here = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    [here.join("../../../shared/corpus"), here.join("../../shared/corpus"), PathBuf::from("/work/shared/corpus")]
        .into_iter()
        .find(|p| p.is_dir())
}

fn corpus_views() -> Vec<PathBuf> {
    let Some(c) = corpus() else { return vec![] };
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(&c) {
        for e in rd.flatten() {
            let p = e.path();
            for sub in [p.join("views"), p.clone()] {
                if let Ok(rd2) = std::fs::read_dir(&sub) {
                    for f in rd2.flatten() {
                        let fp = f.path();
                        if fp.extension().is_some_and(|x| x == "vf") {
                            out.push(fp);
                        }
                    }
                }
            }
        }
    }
    out.sort();
    out
}

fn words(s: &str) -> Vec<String> {
    s.split_whitespace().map(|w| w.to_string()).collect()
}

fn parse_all(v: &mut View, args: &[String]) {
    let mut i = 0;
    while i < args.len() {
        let n = parse_view_arg(v, &args[i..]).unwrap();
        assert!(n > 0, "not a view option: {}", args[i]);
        i += n;
    }
}

/// Rays as vwrays gives them: org, dir·maxdist (0 where none), top scanline first.
fn our_rays(v: &View, xr: usize, yr: usize) -> Vec<[f64; 6]> {
    let mut out = Vec::new();
    for sc in 0..yr {
        for si in 0..xr {
            let x = (si as f64 + 0.5) / xr as f64;
            let y = ((yr - 1 - sc) as f64 + 0.5) / yr as f64;
            match v.ray(x, y) {
                None => out.push([0.0; 6]),
                Some((o, mut d, m)) => {
                    if m > FTINY {
                        for c in d.iter_mut() {
                            *c *= m;
                        }
                    }
                    out.push([o[0], o[1], o[2], d[0], d[1], d[2]]);
                }
            }
        }
    }
    out
}

fn vwrays_rays(vw: &PathBuf, view_args: &[String], xr: usize, yr: usize) -> (Vec<[f64; 6]>, (usize, usize)) {
    let out = Command::new(vw).args(["-fd", "-x", &xr.to_string(), "-y", &yr.to_string()]).args(view_args).output().unwrap();
    assert!(out.status.success(), "vwrays failed: {}", String::from_utf8_lossy(&out.stderr));
    let vals: Vec<f64> = out.stdout.chunks_exact(8).map(|c| f64::from_ne_bytes(c.try_into().unwrap())).collect();
    let rays: Vec<[f64; 6]> = vals.chunks_exact(6).map(|c| c.try_into().unwrap()).collect();
    let d = Command::new(vw).args(["-d", "-x", &xr.to_string(), "-y", &yr.to_string()]).args(view_args).output().unwrap();
    let dt = String::from_utf8_lossy(&d.stdout);
    let w: Vec<&str> = dt.split_whitespace().collect();
    let dims = (w[1].parse().unwrap(), w[3].parse().unwrap());
    (rays, dims)
}

fn compare(label: &str, ours: &[[f64; 6]], theirs: &[[f64; 6]]) {
    assert_eq!(ours.len(), theirs.len(), "{label}: ray count");
    for (k, (a, b)) in ours.iter().zip(theirs).enumerate() {
        for c in 0..6 {
            assert!((a[c] - b[c]).abs() <= 1e-6 * (1.0 + b[c].abs()), "{label}: ray {k} comp {c}: ours {a:?} vwrays {b:?}");
        }
    }
}

fn check_view(vw: &PathBuf, label: &str, v: &View, view_args: &[String], xr: usize, yr: usize) {
    let mut v = v.clone();
    v.setup().unwrap();
    let (_, x, y) = normaspect(v.aspect(), 1.0, xr, yr);
    let (theirs, dims) = vwrays_rays(vw, view_args, xr, yr);
    assert_eq!((x, y), dims, "{label}: size");
    compare(label, &our_rays(&v, x, y), &theirs);
}

#[test]
fn corpus_views_match_vwrays() {
    let Some(vw) = rad_bin("vwrays") else {
        eprintln!("vwrays not found: skipped");
        return;
    };
    let views = corpus_views();
    if views.is_empty() {
        eprintln!("corpus not found: skipped");
        return;
    }
    let mut n = 0;
    for f in &views {
        let mut v = View::default();
        let got = read_view_file(&mut v, f.to_str().unwrap()).unwrap();
        assert!(got > 0, "no view in {}", f.display());
        let args = vec!["-vf".to_string(), f.to_str().unwrap().to_string()];
        check_view(&vw, &f.display().to_string(), &v, &args, 64, 64);
        // also through parse_view_arg
        let mut v2 = View::default();
        assert_eq!(parse_view_arg(&mut v2, &args).unwrap(), 2);
        assert_eq!(v2, v);
        n += 1;
    }
    assert!(n >= 10);
}

#[test]
fn synthetic_views_match_vwrays() {
    let Some(vw) = rad_bin("vwrays") else {
        eprintln!("vwrays not found: skipped");
        return;
    };
    let cases = [
        "-vtv -vp 1 2 3 -vd 1 0.5 -0.2 -vu 0 0 1 -vh 70 -vv 40",
        "-vtv -vp 1 2 3 -vd 3 1.5 -0.6 -vh 50 -vv 50 -vo 0.5 -va 8 -vs 0.2 -vl -0.1",
        "-vtl -vp 0 0 5 -vd 0 0 -1 -vu 0 1 0 -vh 10 -vv 6 -vo 1 -va 7",
        "-vta -vp 0 0 0 -vd 0 1 0 -vh 180 -vv 175",
        "-vta -vp 1 1 1 -vd 1 1 0 -vh 360 -vv 360 -vo 0.2 -va 5 -vs 0.1",
        "-vth -vp 0 0 1 -vd 0 0 1 -vu 0 1 0 -vh 180 -vv 180",
        "-vth -vp 0 0 1 -vd 1 0 0 -vh 150 -vv 120 -vo 0.1 -va 3 -vl 0.2",
        "-vts -vp 0 0 0 -vd 0 1 0 -vh 200 -vv 180",
        "-vts -vp 2 0 0 -vd -1 -1 -1 -vh 120 -vv 90 -va 4",
        "-vtc -vp 0 0 0 -vd 0 1 0 -vh 360 -vv 90",
        "-vtc -vp 0 0 0 -vd 0 1 0.3 -vh 240 -vv 60 -vo 0.3 -va 9 -vs -0.1",
    ];
    for c in cases {
        let args = words(c);
        let mut v = View::default();
        parse_all(&mut v, &args);
        for (xr, yr) in [(64, 64), (40, 23)] {
            check_view(&vw, c, &v, &args, xr, yr);
        }
    }
}

/// VIEW= lines and picture sizes as rpict writes them.
#[test]
fn rpict_view_line_and_size() {
    let (Some(rpict), Some(oconv)) = (rad_bin("rpict"), rad_bin("oconv")) else {
        eprintln!("rpict/oconv not found: skipped");
        return;
    };
    let dir = std::env::temp_dir().join(format!("candela_view_test_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let rad = dir.join("s.rad");
    std::fs::write(&rad, "void plastic m 0 0 5 .5 .5 .5 0 0\nm sphere s 0 0 4 0 0 0 1\n").unwrap();
    let oct = dir.join("s.oct");
    let o = Command::new(&oconv).arg(&rad).output().unwrap();
    assert!(o.status.success());
    std::fs::write(&oct, &o.stdout).unwrap();
    let mut cases: Vec<(Vec<String>, usize, usize, f64)> = vec![
        (words("-vp 0 -6 2 -vd 0 1 -0.3"), 64, 48, 1.0),
        (words("-vp 0 -6 2 -vd 0 1 -0.3"), 64, 48, 0.0),
        (words("-vp 0 -6 2"), 64, 64, 1.5),
        (words("-vh 60 -vv 40 -vd 0 2 0"), 100, 100, 1.0),
        (words("-vth -vh 180 -vv 180"), 100, 80, 1.0),
        (words("-vtc -vh 300 -vv 70 -vp 0.1234567891 -0.000012345 1e7 -vu 0 0 2"), 50, 50, 1.0),
        (words("-vta -vh 123.456789 -vv 98.7654321 -vo 0.00012345678 -va 12345678 -vs 0.333333333 -vl -0.25"), 30, 30, 1.0),
    ];
    for f in corpus_views().into_iter().take(6) {
        cases.push((vec!["-vf".into(), f.to_str().unwrap().into()], 32, 32, 1.0));
    }
    for (vargs, xr, yr, pa) in cases {
        let lib = rpict.parent().unwrap().join("../lib");
        let raypath = std::env::var("RAYPATH").unwrap_or_else(|_| format!(".:{}", lib.display()));
        let out = Command::new(&rpict)
            .env("RAYPATH", raypath)
            .args(["-x", &xr.to_string(), "-y", &yr.to_string(), "-pa", &pa.to_string(), "-ps", "16", "-ab", "0"])
            .args(&vargs)
            .arg(&oct)
            .output()
            .unwrap();
        assert!(out.status.success(), "rpict {:?}: {}", vargs, String::from_utf8_lossy(&out.stderr));
        let mut r = &out.stdout[..];
        let h = read_header(&mut r).unwrap();
        let mut v = View::default();
        parse_all(&mut v, &vargs);
        v.setup().unwrap();
        let view_line = h.lines.iter().find(|l| l.starts_with("VIEW=")).unwrap();
        assert_eq!(view_line, &format!("VIEW={}", v.format()), "{vargs:?}");
        let (pa2, x, y) = normaspect(v.aspect(), pa, xr, yr);
        let res_line = String::from_utf8_lossy(&r[..r.iter().position(|&b| b == b'\n').unwrap() + 1]).to_string();
        assert_eq!(res_line, candela_io::picture::Resolution::standard(x, y).to_line(), "{vargs:?}");
        let pal = h.lines.iter().find(|l| l.starts_with("PIXASPECT="));
        if (pa2 - 1.0).abs() > 0.005 {
            assert_eq!(pal.unwrap(), &format!("PIXASPECT={}", candela_io::header::fmt_f(pa2)));
        } else {
            assert!(pal.is_none());
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn view_file_forms() {
    let dir = std::env::temp_dir().join(format!("candela_vf_test_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("a.vf");
    // several view lines accumulate; other lines are ignored; no final newline
    std::fs::write(&f, "# comment\nVIEW= -vta -vp 1 2 3\noconv -vp 9 9 9\n/usr/local/bin/rview -vh 100 -vv 90").unwrap();
    let mut v = View::default();
    assert_eq!(read_view_file(&mut v, f.to_str().unwrap()).unwrap(), 2);
    assert_eq!(v.vp, [1.0, 2.0, 3.0]);
    assert_eq!((v.horiz, v.vert), (100.0, 90.0));
    // the header ends at the first empty line
    std::fs::write(&f, "rpict -vp 1 1 1\n\nVIEW= -vp 2 2 2\n").unwrap();
    let mut v = View::default();
    assert_eq!(read_view_file(&mut v, f.to_str().unwrap()).unwrap(), 1);
    assert_eq!(v.vp, [1.0, 1.0, 1.0]);
    // no view: "bad view file"
    std::fs::write(&f, "nothing here\n").unwrap();
    let mut v = View::default();
    let e = parse_view_arg(&mut v, &["-vf".into(), f.to_str().unwrap().into()]).unwrap_err();
    assert_eq!(e, format!("bad view file \"{}\"", f.display()));
    // an unknown view type is reported as such
    std::fs::write(&f, "VIEW= -vtq -vp 1 1 1\n").unwrap();
    let e = parse_view_arg(&mut View::default(), &["-vf".into(), f.to_str().unwrap().into()]).unwrap_err();
    assert_eq!(e, "unknown view type");
    // binary garbage: no view, no panic
    std::fs::write(&f, [0u8, 1, 2, 255, 10, 10]).unwrap();
    assert_eq!(read_view_file(&mut View::default(), f.to_str().unwrap()).unwrap(), 0);
    let _ = std::fs::remove_dir_all(&dir);
}
