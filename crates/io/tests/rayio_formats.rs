//! rayio tests that need no Radiance installation: input parsing, output
//! formatting of fixed records, spec validation, header layout.

use candela_io::rayio::*;

fn rec() -> RayRecord<'static> {
    RayRecord {
        org: [0.0, -5.0, 0.0],
        dir: [0.0, 1.0, 0.0],
        value: [1.09375, 0.15625, 0.15625],
        weight: 1.0,
        coef: [1.0, 0.5, 0.25],
        length_eff: 4.5,
        length_first: 4.5,
        uv: [0.25, 0.75],
        point: [0.0, -0.5, 0.0],
        normal_pert: [0.0, -1.0, 0.0],
        normal: [0.0, -1.0, 0.0],
        surface: Some("ball"),
        modifier: Some("lamp"),
        material: Some("lamp"),
        mirrored: [0.5, 0.0, 0.0],
        mirrored_len: 1e10,
        unmirrored_len: 4.5,
    }
}

fn ctx(fmt: Format) -> SpecContext {
    SpecContext { out_format: fmt, ncolor: 3, irradiance: false, imm_irradiance: false, ambounce: 0, ambacc: 0.1, ambssamp: 512 }
}

#[test]
fn ascii_record() {
    let (spec, w) = OutputSpec::parse("vodLsmM~wWcpnNrxRXlV", &ctx(Format::Ascii)).unwrap();
    assert!(w.iter().any(|w| w == "-oVW options require trace mode"));
    let wr = ValueWriter::new(Format::Ascii, OutputColor::Rgb);
    let mut out = Vec::new();
    wr.write_record(&mut out, &spec.fields, &rec(), 0);
    let want = "1.093750e+00\t1.562500e-01\t1.562500e-01\t0.000000e+00\t-5.000000e+00\t0.000000e+00\t\
0.000000e+00\t1.000000e+00\t0.000000e+00\t4.500000e+00\tball\tlamp\tlamp\t~\t1.000000e+00\t\
1.000000e+00\t5.000000e-01\t2.500000e-01\t2.500000e-01\t7.500000e-01\t0.000000e+00\t-5.000000e-01\t0.000000e+00\t\
0.000000e+00\t-1.000000e+00\t0.000000e+00\t0.000000e+00\t-1.000000e+00\t0.000000e+00\t\
5.000000e-01\t0.000000e+00\t0.000000e+00\t5.937500e-01\t1.562500e-01\t1.562500e-01\t1.000000e+10\t4.500000e+00\t4.500000e+00\t\
1.093750e+00\t7.812500e-02\t3.906250e-02\t\n";
    assert_eq!(String::from_utf8(out).unwrap(), want);
    assert_eq!(spec.ncomp, 3 + 3 + 3 + 1 + 3 + 1 + 3 + 2 + 3 + 3 + 3 + 3 + 3 + 1 + 1 + 1 + 3);
}

#[test]
fn printf_e_matches_c() {
    // Values whose %e text is known from C printf.
    let cases: &[(f64, &str)] = &[
        (0.5, "5.000000e-01"),
        (1.0 / 3.0, "3.333333e-01"),
        (2.0 / 3.0, "6.666667e-01"),
        (-123.4567891, "-1.234568e+02"),
        (9.9999995e-5, "9.999999e-05"),
        (9.9999996e-5, "1.000000e-04"),
        (1e100, "1.000000e+100"),
        (5e-324, "4.940656e-324"),
        (1.0000005, "1.000001e+00"), // binary value is above the tie
        (0.0000125, "1.250000e-05"),
        (1.5e10, "1.500000e+10"),
    ];
    for (x, s) in cases {
        assert_eq!(c_e(*x), *s, "{x:e}");
    }
    // exact ties round half to even, as glibc does
    let p = |x: f64, n: usize| {
        let mut v = Vec::new();
        push_c_e_prec(&mut v, x, n);
        String::from_utf8(v).unwrap()
    };
    assert_eq!(p(2.5, 0), "2e+00");
    assert_eq!(p(1.125, 2), "1.12e+00");
    assert_eq!(p(1.375, 2), "1.38e+00");
    assert_eq!(p(0.25, 1), "2.5e-01");
}

#[test]
fn binary_records() {
    let (spec, _) = OutputSpec::parse("odsL", &ctx(Format::Float)).unwrap();
    let r = rec();
    let mut out = Vec::new();
    ValueWriter::new(Format::Float, OutputColor::Rgb).write_record(&mut out, &spec.fields, &r, 0);
    let mut want = Vec::new();
    for v in [0.0f32, -5.0, 0.0, 0.0, 1.0, 0.0] {
        want.extend_from_slice(&v.to_ne_bytes());
    }
    want.extend_from_slice(b"ball\t");
    want.extend_from_slice(&4.5f32.to_ne_bytes());
    assert_eq!(out, want);
    let mut out = Vec::new();
    ValueWriter::new(Format::Double, OutputColor::Rgb).write_record(&mut out, &[Field::LengthFirst, Field::Tilde], &r, 2);
    let mut want = b"\t\t".to_vec();
    want.extend_from_slice(&4.5f64.to_ne_bytes());
    want.extend_from_slice(b"~\t");
    assert_eq!(out, want);
}

#[test]
fn color_records() {
    let (spec, _) = OutputSpec::parse("v", &ctx(Format::Color)).unwrap();
    let mut out = Vec::new();
    ValueWriter::new(Format::Color, OutputColor::Rgb).write_record(&mut out, &spec.fields, &rec(), 0);
    // 1.09375 -> frexp 0.546875 * 2^1; scale 0.546875*256/1.09375 = 128
    assert_eq!(out, vec![140, 20, 20, 129]);
    assert_eq!(rgbe_encode([1e-33, 0.0, 0.0]), [0, 0, 0, 0]);
    assert_eq!(rgbe_encode([0.0, 2.0, 0.0]), [0, 128, 0, 130]);
}

#[test]
fn colour_spaces() {
    let v = [1.09375, 0.15625, 0.15625];
    let (y, n) = OutputColor::Photopic.convert(v, true);
    assert_eq!(n, 1);
    assert!((y[0] - 72.4568).abs() < 1e-3, "{}", y[0]);
    let (a, _) = OutputColor::Average.convert(v, true);
    assert!((a[0] - 0.46875).abs() < 1e-12);
    let (x, n) = OutputColor::Xyz.convert([1.0, 1.0, 1.0], true);
    assert_eq!(n, 3);
    for c in x {
        assert!((c - 179.0).abs() < 1e-3, "{c}");
    }
    let (y1, _) = OutputColor::Photopic.convert([1.0; 3], false);
    assert!((y1[0] - 1.0).abs() < 1e-6);
    // custom primaries equal to the standard ones with EE white = identity
    let (c, _) = OutputColor::Primaries(STD_PRIMARIES).convert([0.2, 0.5, 0.7], true);
    for (a, b) in c.iter().zip([0.2, 0.5, 0.7]) {
        assert!((a - b).abs() < 1e-4, "{c:?}");
    }
    assert_eq!(OutputColor::Xyz.header_primaries(), Some(XYZ_PRIMARIES));
    assert_eq!(OutputColor::Rgb.header_primaries(), None);
}

#[test]
fn spec_rules() {
    let c = ctx(Format::Ascii);
    assert_eq!(OutputSpec::parse("", &c).unwrap_err(), "empty output specification");
    assert_eq!(OutputSpec::parse("vq", &c).unwrap_err(), "unrecognized output option 'q'");
    assert_eq!(OutputSpec::parse("vo", &ctx(Format::Color)).unwrap_err(), "color format only with -ov, -or, -ox");
    assert_eq!(OutputSpec::parse("d", &ctx(Format::Color)).unwrap_err(), "color format only with -ov, -or, -ox");
    assert!(OutputSpec::parse("x", &ctx(Format::Color)).is_ok());
    let mut c1 = ctx(Format::Color);
    c1.ncolor = 1;
    assert_eq!(OutputSpec::parse("v", &c1).unwrap_err(), "color format incompatible with -pY, -pS, -pM");
    assert_eq!(OutputSpec::parse("vs", &c).unwrap().0.ncomp, 4);
    assert_eq!(OutputSpec::parse("vodLlw", &c).unwrap().0.ncomp, 12);
    assert_eq!(OutputSpec::parse("~", &c).unwrap().0.ncomp, 0);
    let mut cy = c.clone();
    cy.ncolor = 1;
    assert_eq!(OutputSpec::parse("vrx", &cy).unwrap().0.ncomp, 3);
    // cast-only
    assert!(OutputSpec::parse("odcLpNswmM~", &c).unwrap().0.cast_only);
    for l in ["v", "V", "W", "l", "n", "r", "x", "R", "X"] {
        assert!(!OutputSpec::parse(l, &c).unwrap().0.cast_only, "{l}");
    }
    // trace mode
    let (s, _) = OutputSpec::parse("vtod", &c).unwrap();
    assert_eq!(s.fields, vec![Field::Value]);
    assert_eq!(s.trace_fields, vec![Field::Origin, Field::Direction]);
    assert_eq!(s.ncomp, 0);
    assert!(!s.trace_sources && !s.cast_only);
    let (s, _) = OutputSpec::parse("Tod", &c).unwrap();
    assert!(s.trace_sources && s.fields.is_empty());
    let (s, _) = OutputSpec::parse("ot", &c).unwrap();
    assert!(!s.trace_mode() && s.cast_only && s.ncomp == 3);
    // irradiance needs values
    let mut ci = c.clone();
    ci.imm_irradiance = true;
    assert_eq!(OutputSpec::parse("od", &ci).unwrap_err(), "-I+ and -i+ options require some value output");
    let (_, w) = OutputSpec::parse("vr", &ci).unwrap();
    assert_eq!(w, vec!["-orRxX options incompatible with -I+ and -i+".to_string()]);
    let mut ca = c.clone();
    ca.ambounce = 1;
    let (_, w) = OutputSpec::parse("tV", &ca).unwrap();
    assert_eq!(w, vec!["-otV accuracy depends on -aa 0 -as 0".to_string()]);
}

#[test]
fn ascii_input() {
    let text = b"0 -5 0 0 1 0\n1e1 +.5 5. 1.e1 -0 '3'\n\"4\" 5 6 0 0 0 7 8 9 1 1 x 9 9 9 9 9 9";
    let mut r = RayReader::new(&text[..], Format::Ascii).unwrap();
    assert_eq!(r.next_ray().unwrap(), Some([0.0, -5.0, 0.0, 0.0, 1.0, 0.0]));
    assert_eq!(r.next_ray().unwrap(), Some([10.0, 0.5, 5.0, 10.0, -0.0, 3.0]));
    let f = r.next_ray().unwrap().unwrap();
    assert!(is_flush_request(&f));
    assert_eq!(r.next_ray().unwrap(), None); // "x" ends input; partial ray ignored
    assert_eq!(r.next_ray().unwrap(), None);
    let mut r = RayReader::new(&b"1 2 3 4 5"[..], Format::Ascii).unwrap();
    assert_eq!(r.next_ray().unwrap(), None);
    let mut r = RayReader::new(&b"1 2 3 4 5 inf"[..], Format::Ascii).unwrap();
    assert_eq!(r.next_ray().unwrap(), None);
    assert!(RayReader::new(&b""[..], Format::Color).is_err());
}

#[test]
fn binary_input() {
    let mut b = Vec::new();
    for v in [1.0f32, 2.0, 3.0, 0.0, 0.0, 1.0, 9.0, 9.0] {
        b.extend_from_slice(&v.to_ne_bytes());
    }
    let mut r = RayReader::new(&b[..], Format::Float).unwrap();
    assert_eq!(r.next_ray().unwrap(), Some([1.0, 2.0, 3.0, 0.0, 0.0, 1.0]));
    assert_eq!(r.next_ray().unwrap(), None);
    let mut b = Vec::new();
    for v in [1.0f64, 2.0, 3.0, 0.0, 0.0, 1.0, 4.0, 5.0, 6.0, 1.0, 0.0, 0.0] {
        b.extend_from_slice(&v.to_ne_bytes());
    }
    b.pop();
    let mut r = RayReader::new(&b[..], Format::Double).unwrap();
    assert_eq!(r.next_ray().unwrap(), Some([1.0, 2.0, 3.0, 0.0, 0.0, 1.0]));
    assert_eq!(r.next_ray().unwrap(), None);
}

#[test]
fn normalise() {
    let mut d = [0.0, 3.0, 4.0];
    assert_eq!(normalize(&mut d), 5.0);
    assert_eq!(d, [0.0, 3.0 * (1.0 / 5.0), 4.0 * (1.0 / 5.0)]); // multiply by 1/len, as Radiance
    let mut z = [0.0; 3];
    assert_eq!(normalize(&mut z), 0.0);
}

#[test]
fn header_layout() {
    let h = RtraceHeader {
        octree_lines: vec!["oconv t.rad".into()],
        command_line: vec!["/usr/bin/rtrace".into(), "-ov".into(), "-e".into(), "a b".into(), "it's".into(), "".into()],
        software: "RADIANCE 6.0a".into(),
        time: 1_800_000_000,
        ncomp: 3,
        primaries: None,
        format: Format::Ascii,
        xyz: false,
    };
    let t = h.text(None);
    let lines: Vec<&str> = t.split('\n').collect();
    assert_eq!(lines[0], "#?RADIANCE");
    assert_eq!(lines[1], "oconv t.rad");
    assert_eq!(lines[2], "rtrace -ov -e \"a b\" \"it's\" \"\"");
    assert_eq!(lines[3], "SOFTWARE= RADIANCE 6.0a");
    assert!(lines[4].starts_with("CAPDATE= "));
    assert_eq!(lines[5], "GMT= 2027:01:15 08:00:00");
    assert_eq!(lines[6], "NCOMP=3");
    assert_eq!(lines[7], "FORMAT=ascii");
    assert_eq!(&lines[8..], &["", ""]);
    let mut h2 = h.clone();
    h2.format = Format::Double;
    h2.ncomp = 0;
    h2.primaries = Some(XYZ_PRIMARIES);
    let t = h2.text(Some(0));
    assert!(t.contains("\nPRIMARIES= 1.0000 0.0000 0.0000 1.0000 0.0000 0.0000 0.3333 0.3333\nBigEndian=0\nFORMAT=double"));
    assert_eq!(t.len() % 8, 0, "{t:?}");
    assert!(!t.contains("NCOMP"));
    let t = h2.text(None);
    assert!(t.ends_with("FORMAT=double\n\n"));
    assert_eq!(format_line("float", Some(0)), "FORMAT=float  \n");
    assert_eq!(format_line("32-bit_rle_rgbe", Some(1)), "FORMAT=32-bit_rle_rgbe\n");
    assert_eq!(resolution_line(3, 2), "-Y        2 +X        3\n");
    assert_eq!(quote_word("say \"hi\""), "'say \"hi\"'");
    assert_eq!(quote_word("ab\""), "ab\"");
    assert_eq!(candela_io::header::gmt_time(0).unwrap().radiance_text(), "1970:01:01 00:00:00");
    assert_eq!(candela_io::header::gmt_time(951_782_400).unwrap().radiance_text(), "2000:02:29 00:00:00");
}
