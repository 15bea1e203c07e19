//! Header details against Radiance (FORMAT= padding of rtrace's binary
//! output to a file, CAPDATE/GMT shape) and the PNG export.

use candela_io::header::*;
use candela_io::png::hdr_to_png;
use std::path::PathBuf;
use std::process::{Command, Stdio};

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

fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("candela_hp_{}_{}", tag, std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// rtrace -ff/-fd to a file pads FORMAT= so data is aligned; to a pipe it does not.
#[test]
fn format_padding_matches_rtrace() {
    let (Some(rtrace), Some(oconv)) = (rad_bin("rtrace"), rad_bin("oconv")) else {
        eprintln!("rtrace/oconv not found: skipped");
        return;
    };
    let dir = tmpdir("fmt");
    let rad = dir.join("s.rad");
    std::fs::write(&rad, "void plastic m 0 0 5 .5 .5 .5 0 0\nm sphere s 0 0 4 0 0 0 1\n").unwrap();
    let o = Command::new(&oconv).arg(&rad).output().unwrap();
    let oct = dir.join("s.oct");
    std::fs::write(&oct, &o.stdout).unwrap();
    let lib = rtrace.parent().unwrap().join("../lib");
    let mut n = 0;
    // vary the header length so several paddings occur
    for extra in ["", "-ab 0", "-ab 0 -aa .2", "-ab 0 -aa .25", "-ab 0 -aa .225", "-ab 0 -aa .2225", "-ab 0 -aa .22225"] {
        for fmt in ["-ff", "-fd"] {
            let out = dir.join("o.dat");
            let f = std::fs::File::create(&out).unwrap();
            let mut child = Command::new(&rtrace)
                .env("RAYPATH", format!(".:{}", lib.display()))
                .args([fmt])
                .args(extra.split_whitespace())
                .arg(&oct)
                .stdin(Stdio::piped())
                .stdout(f)
                .spawn()
                .unwrap();
            use std::io::Write;
            child.stdin.take().unwrap().write_all(b"0 0 5 0 0 -1\n").unwrap();
            assert!(child.wait().unwrap().success());
            let data = std::fs::read(&out).unwrap();
            let text = String::from_utf8_lossy(&data);
            let fpos = text.find("FORMAT=").unwrap();
            let end = text[fpos..].find('\n').unwrap() + fpos + 1;
            let name = if fmt == "-ff" { "float" } else { "double" };
            assert_eq!(&text[fpos..end], format_line(name, Some(fpos as u64)), "{extra} {fmt}");
            if format_padding(name, Some((fpos + 7 + name.len()) as u64)) > 0 {
                n += 1;
            }
            // data aligned
            assert_eq!((end + 1) % if fmt == "-ff" { 4 } else { 8 }, 0);
        }
    }
    assert!(n > 0, "no case needed padding");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn dates_and_builder() {
    let t = 1_700_000_000; // 2023-11-14 22:13:20 UTC
    let lines = date_lines(t);
    let mut it = lines.lines();
    let cap = it.next().unwrap();
    let gmt = it.next().unwrap();
    assert_eq!(gmt, "GMT= 2023:11:14 22:13:20");
    assert!(cap.starts_with("CAPDATE= ") && cap.len() == gmt.len() + 4, "{cap}");
    let mut hb = HeaderBuilder::new(Some(0));
    hb.copy_lines(&["#?RADIANCE".into(), "oconv a.rad".into(), "FORMAT=Radiance_octree".into()])
        .command(&["rtrace".into(), "-ov".into()])
        .software("RADIANCE 6.0a")
        .dates(t)
        .line("NCOMP=3")
        .format("float");
    let s = hb.finish();
    assert!(s.starts_with("#?RADIANCE\noconv a.rad\nrtrace -ov\nSOFTWARE= RADIANCE 6.0a\nCAPDATE= "));
    assert_eq!(s.len() % 4, 0, "data must start aligned: {s:?}");
    let h = read_header(&mut s.as_bytes()).unwrap();
    assert_eq!(h.format().as_deref(), Some("float"));
    assert_eq!(h.copy_lines().len(), 6);
}

#[test]
fn png_export() {
    let dir = tmpdir("png");
    let hdr = dir.join("a.hdr");
    let (w, h) = (37usize, 5usize);
    let mut px: Vec<[f32; 3]> = (0..w * h).map(|i| [i as f32 * 0.01, 0.5, if i % 2 == 0 { 100.0 } else { 0.0 }]).collect();
    px[0] = [0.5, 0.5, 0.5];
    candela_io::picture::write_picture(std::fs::File::create(&hdr).unwrap(), &[], w, h, &px, false).unwrap();
    let out = dir.join("a.png");
    for e in [None, Some(1.0), Some(0.001)] {
        hdr_to_png(hdr.to_str().unwrap(), out.to_str().unwrap(), e).unwrap();
        let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&out).unwrap()));
        let mut rd = dec.read_info().unwrap();
        let mut buf = vec![0u8; rd.output_buffer_size()];
        let info = rd.next_frame(&mut buf).unwrap();
        assert_eq!((info.width as usize, info.height as usize), (w, h));
        assert_eq!(info.color_type, png::ColorType::Rgb);
        if e == Some(1.0) {
            // pixel 0: 0.5 (decoded 0.50195) -> sRGB 188
            assert_eq!(&buf[..3], &[188, 188, 188]);
            let pic = candela_io::picture::read_picture_file(hdr.to_str().unwrap()).unwrap();
            let want = candela_io::png::tone_map(&candela_io::png::picture_linear_rgb(&pic), 1.0);
            assert_eq!(&buf[..w * h * 3], &want[..]);
        }
    }
    assert!(hdr_to_png("/nonexistent.hdr", out.to_str().unwrap(), None).is_err());
    std::fs::write(&hdr, b"garbage").unwrap();
    assert!(hdr_to_png(hdr.to_str().unwrap(), out.to_str().unwrap(), None).is_err());
    // reference picture, if present
    let r = PathBuf::from("/work/shared/corpus/cornell_box/reference/view_accurate.hdr");
    if r.is_file() {
        hdr_to_png(r.to_str().unwrap(), out.to_str().unwrap(), None).unwrap();
    }
    let _ = std::fs::remove_dir_all(&dir);
}
