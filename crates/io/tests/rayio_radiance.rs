//! rayio compared with the real Radiance 6.0a `rtrace` (skipped when it is not
//! installed: set CANDELA_RADIANCE_BIN to a folder with bin/ and lib/, or have
//! the pyradiance Python package). Ray-cast-only letters and rays that hit
//! only light sources or nothing are deterministic, so rtrace's own values
//! (read back in double format) are fed to our writer and the bytes compared.

use candela_io::rayio::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::io::Write;

fn radiance() -> Option<PathBuf> {
    if let Ok(d) = std::env::var("CANDELA_RADIANCE_BIN") {
        return Some(d.into());
    }
    let out = Command::new("python3")
        .args(["-c", "import pyradiance,os;print(os.path.dirname(pyradiance.__file__))"])
        .output()
        .ok()?;
    let d = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim());
    if out.status.success() && d.join("bin/rtrace").exists() { Some(d) } else { None }
}

struct Scene {
    dir: PathBuf,
    rad: PathBuf,
}

const SCENE: &str = "void light lamp\n0 0 3 1.09375 .15625 .15625\nlamp sphere ball\n0 0 4 0 0 0 0.5\n\
void light blue\n0 0 3 0.1 0.2 7.5\nblue sphere bball\n0 0 4 3 0 0 0.5\n\
void plastic grey\n0 0 5 .5 .5 .5 0 0\ngrey polygon floor\n0 0 12 -10 -10 -1 10 -10 -1 10 10 -1 -10 10 -1\n";

/// Rays: lamp, lamp at an angle, flush, miss, lamp from above, floor (cast
/// only), blue lamp, another miss.
const RAYS: &str = "0 -5 0 0 1 0\n0 -5 0 0 1 -0.1\n0 -5 0 0 0 0\n0 -5 0 0 -1 0\n0 0 5 0 0 -2\n\
0 -5 0 0 1 -1\n3 -5 0 0 1 0.01\n1e3 2 3 0 0 1\n";
const SHADED_RAYS: &str = "0 -5 0 0 1 0\n0 -5 0 0 1 -0.1\n0 -5 0 0 -1 0\n0 0 5 0 0 -2\n3 -5 0 0 1 0.01\n3 -5 0 0 -1 1\n";

fn setup(rad: &Path) -> Option<Scene> {
    static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let k = N.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
    let d = std::env::temp_dir().join(format!("candela_rayio_{}_{k}", std::process::id()));
    std::fs::create_dir_all(&d).ok()?;
    let r = d.join("t.rad");
    std::fs::write(&r, SCENE).ok()?;
    let oct = std::fs::File::create(d.join("t.oct")).ok()?;
    let st = Command::new(rad.join("bin/oconv")).arg("t.rad").current_dir(&d).stdout(oct).status().ok()?;
    if !st.success() {
        return None;
    }
    Some(Scene { dir: d, rad: rad.to_path_buf() })
}

impl Scene {
    fn rtrace(&self, opts: &[&str], input: &[u8]) -> Vec<u8> {
        let mut c = Command::new(self.rad.join("bin/rtrace"))
            .args(opts)
            .arg("t.oct")
            .current_dir(&self.dir)
            .env("RAYPATH", format!(".:{}", self.rad.join("lib").display()))
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("run rtrace");
        c.stdin.take().unwrap().write_all(input).unwrap();
        c.wait_with_output().unwrap().stdout
    }

    fn octree_lines(&self) -> Vec<String> {
        let b = std::fs::read(self.dir.join("t.oct")).unwrap();
        let end = b.windows(2).position(|w| w == b"\n\n").unwrap();
        String::from_utf8_lossy(&b[..end])
            .lines()
            .skip(1)
            .filter(|l| !l.starts_with("FORMAT="))
            .map(|l| l.to_string())
            .collect()
    }
}

impl Drop for Scene {
    fn drop(&mut self) {
        std::fs::remove_dir_all(&self.dir).ok();
    }
}

/// Owned record parsed back from rtrace `-fad` output (no header).
#[derive(Default, Clone, Debug)]
struct Owned {
    org: [f64; 3],
    dir: [f64; 3],
    value: [f64; 3],
    weight: f64,
    coef: [f64; 3],
    l: f64,
    big_l: f64,
    uv: [f64; 2],
    point: [f64; 3],
    n: [f64; 3],
    big_n: [f64; 3],
    names: [Option<String>; 3],
    mirrored: [f64; 3],
    big_r: f64,
    big_x: f64,
}

impl Owned {
    fn record(&self) -> RayRecord<'_> {
        RayRecord {
            org: self.org,
            dir: self.dir,
            value: self.value,
            weight: self.weight,
            coef: self.coef,
            length_eff: self.l,
            length_first: self.big_l,
            uv: self.uv,
            point: self.point,
            normal_pert: self.n,
            normal: self.big_n,
            surface: self.names[0].as_deref(),
            modifier: self.names[1].as_deref(),
            material: self.names[2].as_deref(),
            mirrored: self.mirrored,
            mirrored_len: self.big_r,
            unmirrored_len: self.big_x,
        }
    }
}

fn parse_doubles(spec: &str, mut b: &[u8]) -> Vec<Owned> {
    let mut recs = Vec::new();
    let fields: Vec<Field> = spec.chars().map(|c| Field::from_char(c).unwrap()).collect();
    let get = |b: &mut &[u8], n: usize| -> Vec<f64> {
        let v = (0..n).map(|i| f64::from_ne_bytes(b[8 * i..8 * i + 8].try_into().unwrap())).collect();
        *b = &b[8 * n..];
        v
    };
    while !b.is_empty() {
        let mut r = Owned::default();
        let mut x = None;
        for f in &fields {
            let a3 = |v: Vec<f64>| [v[0], v[1], v[2]];
            match f {
                Field::Origin => r.org = a3(get(&mut b, 3)),
                Field::Direction => r.dir = a3(get(&mut b, 3)),
                Field::Value => r.value = a3(get(&mut b, 3)),
                Field::Weight => r.weight = get(&mut b, 1)[0],
                Field::Coefficient => r.coef = a3(get(&mut b, 3)),
                Field::LengthEff => r.l = get(&mut b, 1)[0],
                Field::LengthFirst => r.big_l = get(&mut b, 1)[0],
                Field::LocalUv => {
                    let v = get(&mut b, 2);
                    r.uv = [v[0], v[1]]
                }
                Field::Point => r.point = a3(get(&mut b, 3)),
                Field::Normal => r.n = a3(get(&mut b, 3)),
                Field::NormalUnperturbed => r.big_n = a3(get(&mut b, 3)),
                Field::Surface | Field::Modifier | Field::Material => {
                    let t = b.iter().position(|&c| c == b'\t').unwrap();
                    let s = String::from_utf8(b[..t].to_vec()).unwrap();
                    b = &b[t + 1..];
                    let k = match f { Field::Surface => 0, Field::Modifier => 1, _ => 2 };
                    r.names[k] = if s == "*" { None } else { Some(s) };
                }
                Field::Mirrored => r.mirrored = a3(get(&mut b, 3)),
                Field::Unmirrored => x = Some(a3(get(&mut b, 3))),
                Field::MirroredLen => r.big_r = get(&mut b, 1)[0],
                Field::UnmirroredLen => r.big_x = get(&mut b, 1)[0],
                Field::Tilde => b = &b[2..],
                Field::Contribution => {
                    get(&mut b, 3);
                }
            }
        }
        if let Some(x) = x {
            // value = mirrored + unmirrored
            for i in 0..3 {
                assert!((r.value[i] - r.mirrored[i] - x[i]).abs() < 1e-6);
            }
        }
        recs.push(r);
    }
    recs
}

fn ours(spec: &str, fmt: Format, color: OutputColor, recs: &[Owned]) -> Vec<u8> {
    let c = SpecContext { out_format: fmt, ncolor: color.ncolor(), irradiance: false, imm_irradiance: false, ambounce: 0, ambacc: 0.1, ambssamp: 512 };
    let (s, _) = OutputSpec::parse(spec, &c).unwrap();
    let w = ValueWriter::new(fmt, color);
    let mut out = Vec::new();
    for r in recs {
        w.write_record(&mut out, &s.fields, &r.record(), 0);
    }
    out
}

#[test]
fn cast_only_records_match_rtrace() {
    let Some(rad) = radiance() else { eprintln!("Radiance not found: skipped"); return };
    let sc = setup(&rad).unwrap();
    for spec in ["odLNpsmM", "oodLNpcsmMw~", "Lw~sp", "dNo"] {
        let o = format!("-o{spec}");
        let dbl = sc.rtrace(&["-h-", "-fad", &o], RAYS.as_bytes());
        let recs = parse_doubles(spec, &dbl);
        assert_eq!(recs.len(), 8, "{spec}");
        for (fmt, flag) in [(Format::Ascii, "-faa"), (Format::Float, "-faf"), (Format::Double, "-fad")] {
            let want = sc.rtrace(&["-h-", flag, &o], RAYS.as_bytes());
            let got = ours(spec, fmt, OutputColor::Rgb, &recs);
            assert_eq!(String::from_utf8_lossy(&got), String::from_utf8_lossy(&want), "{spec} {flag}");
            assert_eq!(got, want, "{spec} {flag}");
        }
    }
}

#[test]
fn light_values_match_rtrace() {
    let Some(rad) = radiance() else { return };
    let sc = setup(&rad).unwrap();
    let spec = "vodwWlLcpnNsmMrRX~";
    let dbl = sc.rtrace(&["-h-", "-fad", "-ovodwWlLcpnNsmMrxRX~"], SHADED_RAYS.as_bytes());
    let recs = parse_doubles("vodwWlLcpnNsmMrxRX~", &dbl);
    assert_eq!(recs.len(), 6);
    // same letters, all formats, exact bytes
    for (fmt, flag) in [(Format::Ascii, "-faa"), (Format::Float, "-faf"), (Format::Double, "-fad")] {
        let want = sc.rtrace(&["-h-", flag, &format!("-o{spec}x")], SHADED_RAYS.as_bytes());
        let got = ours(&format!("{spec}x"), fmt, OutputColor::Rgb, &recs);
        assert_eq!(String::from_utf8_lossy(&got), String::from_utf8_lossy(&want), "{flag}");
    }
    // RGBE
    let want = sc.rtrace(&["-h-", "-fac", "-ov"], SHADED_RAYS.as_bytes());
    assert_eq!(ours("v", Format::Color, OutputColor::Rgb, &recs), want);
    let want = sc.rtrace(&["-h-", "-fac", "-ov", "-pXYZ"], SHADED_RAYS.as_bytes());
    let got = ours("v", Format::Color, OutputColor::Xyz, &recs);
    assert_eq!(got.len(), want.len());
    for (g, w) in got.chunks(4).zip(want.chunks(4)) {
        assert_eq!(g[3], w[3]);
        for k in 0..3 {
            assert!((g[k] as i32 - w[k] as i32).abs() <= 1, "{g:?} {w:?}");
        }
    }
    // colour spaces: numerically (Radiance converts in single precision)
    for (flag, color) in [
        ("-pXYZ", OutputColor::Xyz),
        ("-pY", OutputColor::Photopic),
        ("-pS", OutputColor::Scotopic),
        ("-pM", OutputColor::Melanopic),
        ("-pA", OutputColor::Average),
        ("-pc", OutputColor::Primaries([0.7, 0.3, 0.2, 0.7, 0.1, 0.05, 0.3127, 0.329])),
    ] {
        let mut opts = vec!["-h-", "-fad", "-ovW"];
        opts.push(flag);
        if flag == "-pc" {
            opts.extend(["0.7", "0.3", "0.2", "0.7", "0.1", "0.05", "0.3127", "0.329"]);
        }
        let want = sc.rtrace(&opts, SHADED_RAYS.as_bytes());
        let got = ours("vW", Format::Double, color.clone(), &recs);
        assert_eq!(got.len(), want.len(), "{flag}");
        for (g, w) in got.chunks(8).zip(want.chunks(8)) {
            let g = f64::from_ne_bytes(g.try_into().unwrap());
            let w = f64::from_ne_bytes(w.try_into().unwrap());
            // Radiance's matrices are single precision
            let tol = if flag == "-pc" { 2e-5 } else { 2e-6 };
            assert!((g - w).abs() <= tol * w.abs().max(1e-3), "{flag}: ours {g} radiance {w}");
        }
    }
}

#[test]
fn ascii_input_matches_rtrace() {
    let Some(rad) = radiance() else { return };
    let sc = setup(&rad).unwrap();
    let inputs: &[&str] = &[
        "1 2 3 0 0 1 '4' \"5\" 6 0 1 0 7 8 9 1 0 0x 3 3 3 3 3",
        "1e1 +.5 5. 1.e1 -0 3\n4 5 6 0 0 2\n7 8",
        "1 2 3 0 0 1\n1 2 3 0 0 1 x",
        "0.12345678901234567890123456789012345 1 2 3 4 5 6 7 8 9 10 11 12",
    ];
    for inp in inputs {
        let want = sc.rtrace(&["-h-", "-fad", "-ood"], inp.as_bytes());
        let mut r = RayReader::new(inp.as_bytes(), Format::Ascii).unwrap();
        let mut got = Vec::new();
        let mut prev = [0.0f64; 6];
        while let Some(mut ray) = r.next_ray().unwrap() {
            let mut d = [ray[3], ray[4], ray[5]];
            if is_flush_request(&ray) {
                ray = prev; // rtrace's bogus record repeats the previous ray
            } else {
                normalize(&mut d);
                ray[3..].copy_from_slice(&d);
                prev = ray;
            }
            for v in ray {
                got.extend_from_slice(&v.to_ne_bytes());
            }
        }
        assert_eq!(got, want, "{inp:?}");
    }
}

fn header_part(b: &[u8]) -> String {
    let end = b.windows(2).position(|w| w == b"\n\n").unwrap() + 2;
    String::from_utf8_lossy(&b[..end]).into_owned()
}

fn strip_dates(s: &str) -> String {
    s.lines().filter(|l| !l.starts_with("CAPDATE=") && !l.starts_with("GMT=")).collect::<Vec<_>>().join("\n")
}

#[test]
fn headers_match_rtrace() {
    let Some(rad) = radiance() else { return };
    let sc = setup(&rad).unwrap();
    let cases: &[(&[&str], &str, Format, OutputColor)] = &[
        (&["-ov"], "v", Format::Ascii, OutputColor::Rgb),
        (&["-ovodLlw", "-ab", "1"], "vodLlw", Format::Ascii, OutputColor::Rgb),
        (&["-ffd", "-ovs"], "vs", Format::Double, OutputColor::Rgb),
        (&["-faf", "-pXYZ"], "v", Format::Float, OutputColor::Xyz),
        (&["-ffc", "-pXYZ"], "v", Format::Color, OutputColor::Xyz),
        (&["-fac"], "v", Format::Color, OutputColor::Rgb),
        (&["-pY", "-ovr"], "vr", Format::Ascii, OutputColor::Photopic),
        (&["-otvod"], "tvod", Format::Ascii, OutputColor::Rgb),
        (&["-o~"], "~", Format::Ascii, OutputColor::Rgb),
        (&["-e", "a b", "-pc", "0.7", "0.3", "0.2", "0.7", "0.1", "0.05", "0.3127", "0.329"], "v", Format::Ascii,
            OutputColor::Primaries([0.7, 0.3, 0.2, 0.7, 0.1, 0.05, 0.3127, 0.329])),
    ];
    for (opts, spec, fmt, color) in cases {
        let want = header_part(&sc.rtrace(opts, b""));
        let c = SpecContext { out_format: *fmt, ncolor: color.ncolor(), irradiance: false, imm_irradiance: false, ambounce: 0, ambacc: 0.1, ambssamp: 512 };
        let (s, _) = OutputSpec::parse(spec, &c).unwrap();
        let mut cmd = vec!["rtrace".to_string()];
        cmd.extend(opts.iter().map(|s| s.to_string()));
        let h = RtraceHeader {
            octree_lines: sc.octree_lines(),
            command_line: cmd,
            software: "RADIANCE 6.0a".into(),
            time: now_secs(),
            ncomp: s.ncomp,
            primaries: color.header_primaries(),
            format: *fmt,
            xyz: color.is_xyz(),
        };
        assert_eq!(strip_dates(&h.text(None)), strip_dates(&want), "{opts:?}");
    }
}

#[test]
fn header_padding_and_resolution_match_rtrace() {
    let Some(rad) = radiance() else { return };
    let sc = setup(&rad).unwrap();
    for (opts, fmt) in [
        (vec!["-faf", "-x", "3", "-y", "1"], Format::Float),
        (vec!["-fad", "-ov"], Format::Double),
        (vec!["-fad", "-ovv"], Format::Double),
        (vec!["-faf", "-ovvv"], Format::Float),
    ] {
        let path = sc.dir.join("out.bin");
        let f = std::fs::File::create(&path).unwrap();
        let mut c = Command::new(sc.rad.join("bin/rtrace"))
            .args(&opts)
            .arg("t.oct")
            .current_dir(&sc.dir)
            .env("RAYPATH", format!(".:{}", sc.rad.join("lib").display()))
            .stdin(Stdio::piped())
            .stdout(f)
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        c.stdin.take().unwrap().write_all(b"0 -5 0 0 1 0\n0 -5 0 0 1 0\n0 -5 0 0 1 0\n").unwrap();
        c.wait().unwrap();
        let b = std::fs::read(&path).unwrap();
        let want = header_part(&b);
        let spec = opts.iter().find(|o| o.starts_with("-o")).map(|o| &o[2..]).unwrap_or("v");
        let cc = SpecContext { out_format: fmt, ncolor: 3, irradiance: false, imm_irradiance: false, ambounce: 0, ambacc: 0.1, ambssamp: 512 };
        let (s, _) = OutputSpec::parse(spec, &cc).unwrap();
        let mut cmd = vec!["rtrace".to_string()];
        cmd.extend(opts.iter().map(|s| s.to_string()));
        let h = RtraceHeader {
            octree_lines: sc.octree_lines(),
            command_line: cmd,
            software: "RADIANCE 6.0a".into(),
            time: now_secs(),
            ncomp: s.ncomp,
            primaries: None,
            format: fmt,
            xyz: false,
        };
        let ours = h.text(Some(0));
        assert_eq!(ours.len(), want.len(), "{opts:?}: {ours:?} vs {want:?}");
        assert_eq!(strip_dates(&ours), strip_dates(&want), "{opts:?}");
        if opts.contains(&"-y") {
            let rest = &b[want.len()..];
            assert!(rest.starts_with(resolution_line(3, 1).as_bytes()));
        }
    }
}
