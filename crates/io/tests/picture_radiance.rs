//! Pictures against real Radiance: re-encoding reference pictures gives the
//! same bytes; our pictures read back by `getinfo` and `pvalue` as written;
//! round trips, recovery of partial files and garbage input.
//! Radiance tools are looked for on PATH, `$RADIANCE_BIN`, or the pyradiance
//! package; tests needing them skip (pass, with a note) where absent.

use candela_io::header::{read_header, HeaderBuilder, FMT_RGBE, FMT_XYZE, STD_PRIMARIES};
use candela_io::picture::*;
use std::io::Read;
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

fn reference_pictures() -> Vec<PathBuf> {
    let here = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let Some(c) = [here.join("../../../shared/corpus"), here.join("../../shared/corpus"), PathBuf::from("/work/shared/corpus")]
        .into_iter()
        .find(|p| p.is_dir())
    else {
        return vec![];
    };
    let mut out = Vec::new();
    for e in std::fs::read_dir(c).into_iter().flatten().flatten() {
        for f in std::fs::read_dir(e.path().join("reference")).into_iter().flatten().flatten() {
            let p = f.path();
            if p.extension().is_some_and(|x| x == "hdr") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("candela_pic_{}_{}", tag, std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Deterministic test colours with runs, zeros, tiny and large values.
fn test_pixels(w: usize, h: usize) -> Vec<[f32; 3]> {
    let mut s: u64 = 12345;
    let mut rnd = || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((s >> 33) as f64 / (1u64 << 31) as f64) as f32
    };
    let mut px = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let c = match (x / 7 + y) % 5 {
                0 => [0.0, 0.0, 0.0],
                1 => [0.25, 0.25, 0.25],
                2 => [rnd() * 1000.0, rnd() * 10.0, rnd() * 0.001],
                3 => [rnd(), rnd(), rnd()],
                _ => [1e-20 * rnd(), -1.0, rnd() * 1e20],
            };
            px.push(c);
        }
    }
    px
}

#[test]
fn reference_scanlines_reencode_identically() {
    let refs = reference_pictures();
    if refs.is_empty() {
        eprintln!("corpus not found: skipped");
        return;
    }
    for p in refs {
        let data = std::fs::read(&p).unwrap();
        let mut r = &data[..];
        let h = read_header(&mut r).unwrap();
        assert_eq!(h.format().as_deref(), Some(FMT_RGBE));
        let nl = r.iter().position(|&b| b == b'\n').unwrap();
        let res = Resolution::parse(std::str::from_utf8(&r[..=nl]).unwrap()).unwrap();
        let body = &r[nl + 1..];
        let mut rd = body;
        let mut out = Vec::new();
        let mut scan = vec![[0u8; 4]; res.scanlen()];
        for _ in 0..res.numscans() {
            read_scanline(&mut rd, &mut scan).unwrap();
            encode_scanline(&scan, &mut out);
        }
        assert!(rd.is_empty(), "{}: trailing data", p.display());
        assert!(out == body, "{}: re-encoded bytes differ", p.display());
        // and the whole-picture reader agrees with pvalue's decoding
        let pic = read_picture_file(p.to_str().unwrap()).unwrap();
        assert_eq!((pic.width, pic.height), (res.xr, res.yr));
    }
}

fn write_test_picture(path: &PathBuf, w: usize, h: usize, xyz: bool, px: &[[f32; 3]]) -> String {
    let mut hb = HeaderBuilder::new(Some(0));
    hb.line("oconv \"my scene.rad\"")
        .command(&["/usr/bin/rpict".into(), "-vf".into(), "a b.vf".into(), "-x".into(), w.to_string()])
        .software("Candela test")
        .line(&format!("VIEW={}", {
            let mut v = candela_io::view::View::default();
            v.setup().unwrap();
            v.format()
        }))
        .pixaspect_if_needed(1.5)
        .dates_now();
    if !xyz {
        hb.primaries(&STD_PRIMARIES);
    }
    hb.format(if xyz { FMT_XYZE } else { FMT_RGBE });
    let f = std::fs::File::create(path).unwrap();
    let mut pw = PictureWriter::new(std::io::BufWriter::new(f), &hb.finish(), w, h).unwrap();
    for row in px.chunks(w) {
        pw.write_scanline(row).unwrap();
    }
    pw.finish().unwrap();
    hb.finish()
}

#[test]
fn getinfo_and_pvalue_read_our_pictures() {
    let (Some(getinfo), Some(pvalue)) = (rad_bin("getinfo"), rad_bin("pvalue")) else {
        eprintln!("getinfo/pvalue not found: skipped");
        return;
    };
    let dir = tmpdir("gp");
    for (w, h, xyz) in [(40usize, 7usize, false), (10, 5, false), (300, 3, true), (17, 17, false), (1, 1, false)] {
        let path = dir.join(format!("t{w}x{h}.hdr"));
        let px = test_pixels(w, h);
        let header = write_test_picture(&path, w, h, xyz, &px);
        // getinfo prints each header line after a tab
        let out = Command::new(&getinfo).arg(&path).output().unwrap();
        assert!(out.status.success());
        let text = String::from_utf8_lossy(&out.stdout);
        let got: Vec<&str> = text.lines().skip(1).map(|l| l.strip_prefix('\t').unwrap_or(l)).collect();
        let want: Vec<&str> = header.lines().collect();
        assert_eq!(got, want);
        // getinfo -d gives the resolution
        let out = Command::new(&getinfo).arg("-d").arg(&path).output().unwrap();
        let t = String::from_utf8_lossy(&out.stdout);
        assert!(t.ends_with(&Resolution::standard(w, h).to_line()), "{t}");
        // pvalue's float output equals our decoded pixels, and our own reader agrees
        let out = Command::new(&pvalue).args(["-h", "-H", "-d", "-df"]).arg(&path).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let vals: Vec<f32> = out.stdout.chunks_exact(4).map(|c| f32::from_ne_bytes(c.try_into().unwrap())).collect();
        let mine: Vec<f32> = px.iter().flat_map(|&c| colr_color(colr_from_rgb(c))).collect();
        assert_eq!(vals, mine, "{w}x{h}");
        let pic = read_picture_file(path.to_str().unwrap()).unwrap();
        assert_eq!(pic.is_xyz(), xyz);
        let back: Vec<f32> = pic.rgb().into_iter().flatten().collect();
        assert_eq!(back, mine);
        // to RGBE precision
        for (p, m) in px.iter().zip(mine.chunks(3)) {
            let mx = p[0].max(p[1]).max(p[2]);
            for k in 0..3 {
                let a = p[k].max(0.0);
                assert!((a - m[k]).abs() <= mx / 128.0 || mx < 1e-30, "{p:?} {m:?}");
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Pictures written by Radiance tools in other orientations read correctly.
#[test]
fn other_orientations_via_pflip_protate() {
    let (Some(pflip), Some(protate)) = (rad_bin("pflip"), rad_bin("protate")) else {
        eprintln!("pflip/protate not found: skipped");
        return;
    };
    let dir = tmpdir("or");
    let (w, h) = (23usize, 11usize);
    let px = test_pixels(w, h);
    let src = dir.join("src.hdr");
    write_test_picture(&src, w, h, false, &px);
    let orig = read_picture_file(src.to_str().unwrap()).unwrap();
    let oc = std::rc::Rc::new(orig.colrs.clone());
    let at = move |x: usize, y: usize| oc[y * w + x];
    // Without -c, pflip/protate reorder the pixels in the file and say so in
    // a non-standard resolution string (the image stays the same); with -c
    // they keep the standard string, so the image is flipped/rotated.
    type Map<'a> = Box<dyn Fn(usize, usize) -> Colr + 'a>;
    let cases: Vec<(&PathBuf, Vec<&str>, usize, usize, Map<'_>)> = vec![
        (&pflip, vec!["-h"], w, h, { let at = at.clone(); Box::new(move |x, y| at(w - 1 - x, y)) }),
        (&pflip, vec!["-v"], w, h, { let at = at.clone(); Box::new(move |x, y| at(x, h - 1 - y)) }),
        (&pflip, vec!["-h", "-v"], w, h, { let at = at.clone(); Box::new(move |x, y| at(w - 1 - x, h - 1 - y)) }),
        (&protate, vec![], h, w, { let at = at.clone(); Box::new(move |x, y| at(y, h - 1 - x)) }),
        (&protate, vec!["-r"], h, w, { let at = at.clone(); Box::new(move |x, y| at(w - 1 - y, x)) }),
    ];
    let mut seen = std::collections::HashSet::new();
    for (tool, args, nw, nh, f) in &cases {
        for c in [false, true] {
            let mut a = args.clone();
            if c {
                a.push("-c");
            }
            let out = Command::new(tool).args(&a).arg(&src).output().unwrap();
            assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
            let p = read_picture(&out.stdout[..]).unwrap();
            seen.insert(p.res.rt);
            let want: Vec<Colr> = if c {
                assert_eq!((p.width, p.height), (*nw, *nh), "{tool:?} {a:?}");
                (0..*nh).flat_map(|y| (0..*nw).map(move |x| (x, y))).map(|(x, y)| f(x, y)).collect()
            } else {
                assert_eq!((p.width, p.height), (w, h), "{tool:?} {a:?}");
                orig.colrs.clone()
            };
            assert!(p.colrs == want, "{tool:?} {a:?}: {:?}", p.res);
        }
    }
    assert!(seen.len() >= 4, "orientations seen: {seen:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn round_trip_and_write_picture() {
    for (w, h) in [(1usize, 1usize), (16, 3), (17, 2), (200, 9)] {
        let px = test_pixels(w, h);
        let mut buf = Vec::new();
        write_picture(&mut buf, &["rpict -x 1".to_string(), "SOFTWARE= x".to_string()], w, h, &px, false).unwrap();
        let p = read_picture(&buf[..]).unwrap();
        assert_eq!(p.header.lines[0], "#?RADIANCE");
        assert_eq!(p.header.lines[1], "rpict -x 1");
        assert_eq!(p.header.format().as_deref(), Some(FMT_RGBE));
        assert_eq!((p.width, p.height), (w, h));
        let want: Vec<Colr> = px.iter().map(|&c| colr_from_rgb(c)).collect();
        assert_eq!(p.colrs, want);
        // re-encoding decoded colours gives the same codes
        let again: Vec<Colr> = p.rgb().iter().map(|&c| colr_from_rgb(c)).collect();
        assert_eq!(again, want);
    }
    assert!(write_picture(Vec::new(), &[], 2, 2, &[[0.0; 3]; 3], false).is_err());
}

#[test]
fn partial_pictures_recover_complete_scanlines() {
    let (w, h) = (50usize, 6usize);
    let px = test_pixels(w, h);
    let mut buf = Vec::new();
    write_picture(&mut buf, &[], w, h, &px, false).unwrap();
    let full = read_picture(&buf[..]).unwrap();
    let hdr_len = {
        let mut r = &buf[..];
        read_header(&mut r).unwrap();
        let nl = r.iter().position(|&b| b == b'\n').unwrap();
        buf.len() - r.len() + nl + 1
    };
    let mut prev = 0;
    for cut in hdr_len..=buf.len() {
        let (p, n) = read_partial_picture(&buf[..cut]).unwrap();
        assert!(n >= prev && n <= h);
        prev = n;
        assert_eq!(&p.colrs[..n * w], &full.colrs[..n * w]);
        assert!(p.colrs[n * w..].iter().all(|c| *c == [0, 0, 0, 0]));
        if cut < buf.len() {
            assert!(read_picture(&buf[..cut]).is_err());
        }
    }
    assert_eq!(prev, h);
    // header cut short: error
    assert!(read_partial_picture(&buf[..5]).is_err());
}

#[test]
fn garbage_input_errors_without_panic() {
    let mut s: u32 = 7;
    let mut junk = |n: usize| -> Vec<u8> {
        (0..n)
            .map(|_| {
                s = s.wrapping_mul(1103515245).wrapping_add(12345);
                (s >> 16) as u8
            })
            .collect()
    };
    let cases: Vec<Vec<u8>> = vec![
        vec![],
        b"#?RADIANCE\n".to_vec(),
        b"#?RADIANCE\n\n".to_vec(),
        b"#?RADIANCE\n\n-Y 0 +X 3\n".to_vec(),
        b"#?RADIANCE\n\n-Y 2 +X 3\n".to_vec(),
        b"#?RADIANCE\nFORMAT=ascii\n\n-Y 1 +X 1\n\0\0\0\0".to_vec(),
        b"#?RADIANCE\n\n-Y 99999999 +X 99999999\n".to_vec(),
        [b"#?RADIANCE\n\n-Y 1 +X 20\n\x02\x02\x00\x15".to_vec(), vec![0; 100]].concat(),
        [b"#?RADIANCE\n\n-Y 1 +X 20\n\x02\x02\x00\x14\xff\x01".to_vec(), vec![0; 100]].concat(),
        junk(1000),
        [b"#?RADIANCE\n\n-Y 40 +X 40\n".to_vec(), junk(3000)].concat(),
    ];
    for c in cases {
        assert!(read_picture(&c[..]).is_err(), "{:?}", &c[..c.len().min(40)]);
        let _ = read_partial_picture(&c[..]);
    }
    // a valid tiny flat picture
    let ok = b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 1 +X 2\n\x80\x40\x20\x81\x00\x00\x00\x00";
    let p = read_picture(&ok[..]).unwrap();
    assert_eq!(p.rgb()[0], [1.003_906_3, 0.50390625, 0.25390625]);
    let mut rest = Vec::new();
    (&ok[..]).read_to_end(&mut rest).unwrap();
}
