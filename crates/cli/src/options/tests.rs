use super::*;

fn args(s: &[&str]) -> Vec<String> {
    s.iter().map(|w| w.to_string()).collect()
}

#[test]
fn rtrace_defaults_literal() {
    let want = "-w+\t\t\t\t# warning messages on\n-n 1 \t\t\t\t# number of rendering processes\n-x 0        \t\t\t# flush interval\n-y 0        \t\t\t# y resolution\n-ld-\t\t\t\t# limit distance off\n-h+\t\t\t\t# output header\n-faa\t\t\t\t# format input/output = ascii/ascii\n-ov        \t\t\t# output value\n-pRGB\t\t\t\t# standard RGB color output\n-i-\t\t\t\t# irradiance calculation off\n-u+\t\t\t\t# uncorrelated Monte Carlo sampling\n-bv+\t\t\t\t# back face visibility on\n-dt 0.030000\t\t\t# direct threshold\n-dc 0.750000\t\t\t# direct certainty\n-dj 0.000000\t\t\t# direct jitter\n-ds 0.200000\t\t\t# direct sampling\n-dr 2        \t\t\t# direct relays\n-dp 512      \t\t\t# direct pretest density\n-dv+\t\t\t\t# direct visibility on\n-ss 1.000000\t\t\t# specular sampling\n-st 0.150000\t\t\t# specular threshold\n-av 0.000000 0.000000 0.000000\t# ambient value\n-aw 0        \t\t\t# ambient value weight\n-ab 0        \t\t\t# ambient bounces\n-aa 0.100000\t\t\t# ambient accuracy\n-ar 256      \t\t\t# ambient resolution\n-ad 1024     \t\t\t# ambient divisions\n-as 512      \t\t\t# ambient super-samples\n-me 0.00e+00 0.00e+00 0.00e+00\t# mist extinction coefficient\n-ma 0.000000 0.000000 0.000000\t# mist scattering albedo\n-mg 0.000000\t\t\t# mist scattering eccentricity\n-ms 0.000000\t\t\t# mist sampling distance\n-lr -10      \t\t\t# limit reflection (Russian roulette)\n-lw 1.00e-04\t\t\t# limit weight\n-am 0.0\t\t\t\t# max photon search radius\n";
    assert_eq!(rtrace_defaults(), want);
    assert_eq!(parse_rtrace(&args(&["rtrace", "-defaults"])).unwrap(), Parsed::Defaults(want.to_string()));
    assert_eq!(parse_rtrace(&args(&["rtrace", "-help"])).unwrap(), Parsed::Defaults(want.to_string()));
}

#[test]
fn rpict_defaults_literal() {
    let d = rpict_defaults();
    assert!(d.starts_with("-vtv\t\t\t\t# view type perspective\n-vp 0.000000 0.000000 0.000000\t# view point\n"));
    assert!(d.contains("-x  512      \t\t\t# x resolution\n-y  512      \t\t\t# y resolution\n-pRGB\t\t\t\t# standard RGB color output\n-pa 1.000000\t\t\t# pixel aspect ratio\n"));
    assert!(d.contains("-t  0        \t\t\t# time between reports\n-w+\t\t\t\t# warning messages on\n-i-\t\t\t\t# irradiance calculation off\n-u-\t\t\t\t# correlated quasi-Monte Carlo sampling\n"));
    assert!(d.ends_with("-lr 7        \t\t\t# limit reflection\n-lw 1.00e-04\t\t\t# limit weight\n-am 0.0\t\t\t\t# max photon search radius\n"));
}

#[test]
fn rtrace_run_basic() {
    let p = parse_rtrace(&args(&["rtrace", "-ab", "2", "-ovodL", "-faf", "-I+", "-x", "3", "-y", "2", "s.oct"])).unwrap();
    let Parsed::Run(a) = p else { panic!("not run") };
    assert_eq!(a.params.ab, 2);
    assert_eq!(a.in_fmt, Format::Ascii);
    assert_eq!(a.out_fmt, Format::Float);
    assert!(a.irr_input);
    assert_eq!((a.xres, a.yres), (3, 2));
    assert_eq!(a.output.ncomp, 10);
    assert_eq!(a.scene, args(&["s.oct"]));
    assert_eq!(a.command_line.len(), 10);
    assert_eq!(a.command_line[0], "rtrace");
}

#[test]
fn booleans() {
    let run = |w: &[&str]| match parse_rtrace(&args(w)).unwrap() {
        Parsed::Run(a) => a,
        _ => panic!(),
    };
    assert!(!run(&["rtrace", "-dv", "x.oct"]).params.dv);
    assert!(!run(&["rtrace", "-dv-", "x.oct"]).params.dv);
    assert!(!run(&["rtrace", "-dv0", "x.oct"]).params.dv);
    assert!(run(&["rtrace", "-dv", "-dv", "x.oct"]).params.dv);
    assert!(run(&["rtrace", "-dv-", "-dv1", "x.oct"]).params.dv);
    assert!(!run(&["rtrace", "-h-", "x.oct"]).header);
    assert_eq!(run(&["rtrace", "-g", "x.oct"]).params.gpu, Some(true));
    assert_eq!(run(&["rtrace", "-g-", "x.oct"]).params.gpu, Some(false));
    assert_eq!(run(&["rtrace", "x.oct"]).params.gpu, None);
    for bad in ["-dvT", "-dvy", "-hN", "-wx", "-i++", "-uyes"] {
        assert_eq!(
            parse_rtrace(&args(&["rtrace", bad, "x.oct"])).unwrap_err(),
            format!("rtrace: fatal - command line error at '{bad}'")
        );
    }
}

#[test]
fn errors() {
    let err = |w: &[&str]| parse_rtrace(&args(w)).unwrap_err();
    assert_eq!(err(&["rtrace", "-ab"]), "rtrace: fatal - command line error at '-ab'");
    assert_eq!(err(&["rtrace", "-ab", "x", "s.oct"]), "rtrace: fatal - command line error at '-ab'");
    assert_eq!(err(&["rtrace", "-aF", "s.oct"]), "rtrace: fatal - command line error at '-aF'");
    assert_eq!(err(&["rtrace", "-E", "s.oct"]), "rtrace: fatal - command line error at '-E'");
    assert_eq!(err(&["rtrace", "-ov"]), "rtrace: fatal - missing octree argument");
    assert_eq!(err(&["rtrace", "-o", "s.oct"]), "rtrace: fatal - empty output specification");
    assert_eq!(err(&["rtrace", "-ovq", "s.oct"]), "rtrace: fatal - unrecognized output option 'q'");
    assert_eq!(err(&["rtrace", "-fac", "-ovd", "s.oct"]), "rtrace: fatal - color format only with -ov, -or, -ox");
    assert_eq!(err(&["rtrace", "-I", "-ood", "s.oct"]), "rtrace: fatal - -I+ and -i+ options require some value output");
    assert_eq!(err(&["rtrace", "-n", "0", "s.oct"]), "rtrace: fatal - bad number of processes");
    assert_eq!(err(&["rtrace", "s.oct", "-ab", "2"]), "rtrace: fatal - command line error at '-ab'");
    assert_eq!(err(&["rtrace", "-am", "0", "s.oct"]), "rtrace: fatal - invalid max photon search radius");
    assert!(err(&["rtrace", "-ap", "x.pm", "s.oct"]).contains("'-ap' is not supported"));
    assert!(err(&["rtrace", "-P", "pf", "s.oct"]).contains("(-P) is not supported"));
    assert!(err(&["rtrace", "-cs", "5", "s.oct"]).contains("-cs 5"));
    assert_eq!(err(&["rtrace", "@/nonexistent/x", "s.oct"]), "rtrace: system - cannot expand '@/nonexistent/x': No such file or directory");
    assert_eq!(err(&["rtrace", "-pY", "-fac", "s.oct"]), "rtrace: fatal - color format incompatible with -pY, -pS, -pM");
    // rpict does not know rtrace's options
    let perr = |w: &[&str]| parse_rpict(&args(w)).unwrap_err();
    assert_eq!(perr(&["rpict", "-pY", "s.oct"]), "rpict: fatal - command line error at '-pY'");
    assert_eq!(perr(&["rpict", "-ov", "s.oct"]), "rpict: fatal - command line error at '-ov'");
    assert_eq!(perr(&["rpict", "-S", "1"]), "rpict: fatal - missing octree argument");
}

#[test]
fn rpict_run() {
    let Parsed::Run(a) = parse_rpict(&args(&["rpict", "-x", "64", "-y", "48", "-ps", "1", "-ro", "part.hdr", "-t", "5", "s.oct"])).unwrap() else { panic!() };
    assert_eq!((a.xres, a.yres, a.ps, a.report_secs), (64, 48, 1, 5));
    assert_eq!(a.recover.as_deref(), Some("part.hdr"));
    assert_eq!(a.out_spec.as_deref(), Some("part.hdr"));
    assert!(a.recover_overwrite);
    assert!(!a.params.uncorrelated);
    assert_eq!(a.params.seed, 0);
    let Parsed::Run(b) = parse_rpict(&args(&["rpict"])).unwrap() else { panic!() };
    assert!(b.scene.is_empty());
}

#[test]
fn cal_and_error_file() {
    let Parsed::Run(a) = parse_rtrace(&args(&["rtrace", "-e", "x=1;", "-f", "a.cal", "-e", "errs.txt", "s.oct"])).unwrap() else { panic!() };
    assert_eq!(a.params.cal_defs, vec![(false, "x=1;".to_string()), (true, "a.cal".to_string())]);
    assert_eq!(a.error_file.as_deref(), Some("errs.txt"));
}

#[test]
fn expansion() {
    let dir = std::env::temp_dir().join(format!("candela_opts_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("opts");
    std::fs::write(&f, "-ab 3\n -ad 77 -defaults\n").unwrap();
    let at = format!("@{}", f.display());
    let Parsed::Defaults(d) = parse_rtrace(&args(&["rtrace", &at])).unwrap() else { panic!() };
    assert!(d.contains("-ab 3        \t\t\t# ambient bounces\n"));
    assert!(d.contains("-ad 77       \t\t\t# ambient divisions\n"));
    std::env::set_var("CANDELA_OPTS_TEST_EV", "-lr 4 -ovL");
    let Parsed::Run(a) = parse_rtrace(&args(&["rtrace", "$CANDELA_OPTS_TEST_EV", "s.oct"])).unwrap() else { panic!() };
    assert_eq!(a.params.lr, 4);
    assert_eq!(a.out_spec, "vL");
    assert!(!a.output.cast_only);
    assert_eq!(a.command_line, args(&["rtrace", "-lr", "4", "-ovL"]));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn features_list() {
    let Parsed::Features { stdout, error } = parse_rtrace(&args(&["rtrace", "-features"])).unwrap() else { panic!() };
    assert!(error.is_none());
    assert!(stdout.starts_with("VirtualSources\n"));
    assert!(stdout.ends_with("OutputCS=RGB,XYZ,Y,S,M,prims\n"));
    let Parsed::Features { stdout, error } = parse_rtrace(&args(&["rtrace", "-features", "Outputs", "IrradianceCalc", "Foo"])).unwrap() else { panic!() };
    assert_eq!(stdout, "Outputs=o,d,v,V,w,W,l,L,c,p,n,N,s,m,M,r,x,R,X,~\n");
    assert_eq!(error.as_deref(), Some("rtrace: missing feature - Foo\n"));
    let Parsed::Features { error, .. } = parse_rtrace(&args(&["rtrace", "-features", "Outputs=v,L", "InputFormats=a,x"])).unwrap() else { panic!() };
    assert_eq!(error.as_deref(), Some("rtrace: missing feature - InputFormats=a,x\n"));
    assert_eq!(parse_rpict(&args(&["rpict", "-version"])).unwrap(), Parsed::Version("RADIANCE 6.0a\n".into()));
}

// ---- comparison with the real Radiance binaries, when installed ----

fn radiance_bin() -> Option<std::path::PathBuf> {
    static BIN: std::sync::OnceLock<Option<std::path::PathBuf>> = std::sync::OnceLock::new();
    BIN.get_or_init(find_radiance).clone()
}

fn find_radiance() -> Option<std::path::PathBuf> {
    if let Ok(d) = std::env::var("CANDELA_RADIANCE_BIN") {
        return Some(d.into());
    }
    let out = std::process::Command::new("python3")
        .args(["-c", "import pyradiance,os;print(os.path.dirname(pyradiance.__file__))"])
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    let d = std::path::PathBuf::from(String::from_utf8_lossy(&out.stdout).trim());
    if d.join("bin/rtrace").exists() { Some(d) } else { None }
}

fn real(prog: &str, words: &[&str]) -> Option<(String, String, i32)> {
    let d = radiance_bin()?;
    let lib = d.join("lib");
    let out = std::process::Command::new(d.join("bin").join(prog))
        .args(words)
        .env("RAYPATH", format!(".:{}", lib.display()))
        .stdin(std::process::Stdio::null())
        .output()
        .ok()?;
    Some((
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
        out.status.code().unwrap_or(-1),
    ))
}

const RTRACE_COMBOS: &[&[&str]] = &[
    &[],
    &["-ab", "2", "-I+"],
    &["-I", "-I"],
    &["-x", "3", "-y", "2"],
    &["-x", "5"],
    &["-x", "-1", "-y", "4"],
    &["-w-", "-h-", "-ld+", "-n", "4"],
    &["-n", "12"],
    &["-faf"], &["-ffd"], &["-fdc"], &["-fac", "-pXYZ"], &["-fa"], &["-fda"],
    &["-ovodLNpsmMw~"], &["-otTvVwWlLcpnNsmMrxRX~"], &["-o"], &["-oqz"], &["-ov123456789"],
    &["-pXYZ"], &["-pY"], &["-pS"], &["-pM"], &["-pA"], &["-pY", "-pRGB"], &["-pS", "-pXYZ"],
    &["-pc", "0.7", "0.3", "0.2", "0.7", "0.1", "0.05", "0.3127", "0.329"],
    &["-pc", "0.64", "0.33", "0.29", "0.6", "0.15", "0.06", "0.3333", "0.3333"],
    &["-i+", "-u-", "-bv-", "-dv-"],
    &["-i", "-u", "-bv", "-dv"],
    &["-dt", "0.5", "-dc", ".25", "-dj", "1e-1", "-ds", "3", "-dr", "-4", "-dp", "1024"],
    &["-ss", "12.5", "-st", "-0.000001", "-av", "1", "2", "3.5", "-aw", "7"],
    &["-ab", "-3", "-aa", "0", "-ar", "123456789", "-ad", "5", "-as", "0"],
    &["-me", "1e-3", "2", "123456", "-ma", "0.5", ".25", "1", "-mg", ".7", "-ms", "0.1"],
    &["-lr", "0", "-lw", "2e-7"], &["-lr", "8"], &["-lr", "-1"],
    &["-am", "2.25"],
    &["-e", "x=1", "-f", "rayinit.cal", "-aI", "/dev/null", "-ae", "foo", "-af", "amb.cache"],
    &["-ti", "m1", "-te", "m2", "-tE", "/dev/null"],
    &["-cs", "3", "-cw", "400", "700"],
    &["-co", "-fac"], &["-co+", "-co-"],
    &["-e", "errfile.txt"],
    &["-dt", "1000000"],
];

#[test]
fn rtrace_defaults_match_radiance() {
    if radiance_bin().is_none() {
        eprintln!("real Radiance not found: skipping");
        return;
    }
    for combo in RTRACE_COMBOS {
        let mut words: Vec<&str> = combo.to_vec();
        words.push("-defaults");
        let (want, _err, rc) = real("rtrace", &words).unwrap();
        assert_eq!(rc, 0, "rtrace {words:?}");
        let mut av = vec!["rtrace"];
        av.extend(&words);
        match parse_rtrace(&args(&av)) {
            Ok(Parsed::Defaults(got)) => assert_eq!(got, want, "rtrace {words:?}"),
            other => panic!("rtrace {words:?}: {other:?}"),
        }
    }
}

const RPICT_COMBOS: &[&[&str]] = &[
    &[],
    &["-x", "64", "-y", "48", "-pa", "0", "-pj", "0", "-pm", ".5", "-pd", "0.1", "-ps", "1", "-pt", "0.2", "-t", "30"],
    &["-pXYZ"],
    &["-pc", "0.7", "0.3", "0.2", "0.7", "0.1", "0.05", "0.3127", "0.329"],
    &["-w", "-u+", "-i", "-ab", "1", "-lr", "-3"],
    &["-S", "1", "-o", "f%03d.hdr", "-z", "z.dat", "-r", "rec.hdr", "-ro", "x.hdr"],
    &["-n", "3"],
];

#[test]
fn rpict_defaults_match_radiance() {
    if radiance_bin().is_none() {
        eprintln!("real Radiance not found: skipping");
        return;
    }
    for combo in RPICT_COMBOS {
        let mut words: Vec<&str> = combo.iter().copied().filter(|w| *w != "-n" && *w != "3").collect();
        words.push("-defaults");
        let (want, _err, rc) = real("rpict", &words).unwrap();
        assert_eq!(rc, 0, "rpict {words:?}");
        let mut av = vec!["rpict"];
        av.extend(combo.iter());
        av.push("-defaults");
        match parse_rpict(&args(&av)) {
            Ok(Parsed::Defaults(got)) => assert_eq!(got, want, "rpict {combo:?}"),
            other => panic!("rpict {combo:?}: {other:?}"),
        }
    }
}

#[test]
fn rpict_view_defaults_match_radiance() {
    if radiance_bin().is_none() {
        return;
    }
    let combos: &[&[&str]] = &[
        &["-vth", "-vp", "1", "2", "3", "-vd", "0", "2", "-0.5", "-vu", "0", "1", "0", "-vh", "180", "-vv", "170"],
        &["-vtl", "-vo", "1", "-va", "20", "-vs", "0.25", "-vl", "-0.5"],
        &["-vta"], &["-vtc"], &["-vts"], &["-vtv"],
    ];
    for combo in combos {
        let mut words: Vec<&str> = combo.to_vec();
        words.push("-defaults");
        let (want, _e, rc) = real("rpict", &words).unwrap();
        assert_eq!(rc, 0);
        let mut av = vec!["rpict"];
        av.extend(&words);
        match parse_rpict(&args(&av)) {
            Ok(Parsed::Defaults(got)) => assert_eq!(got, want, "rpict {combo:?}"),
            other => panic!("rpict {combo:?}: {other:?}"),
        }
    }
}

#[test]
fn command_line_errors_match_radiance() {
    if radiance_bin().is_none() {
        return;
    }
    let combos: &[&[&str]] = &[
        &["-dvT"], &["-dvy"], &["-hN"], &["-aF"], &["-E"], &["-ab"], &["-ab", "x"], &["-dt", "1e"],
        &["-x", "1.5"], &["-fz"], &["-fcf"], &["-fafx"], &["-pRGBX"], &["-pYY"], &["-pc", "1", "2"],
        &["-l"], &["-ldx"], &["-t"], &["-tx", "m"], &["-av", "1", "2"],
        &["-features2"], &["-vtv"], &["-n", "x"], &["-u", "-z"], &["-coT"],
    ];
    for combo in combos {
        let mut words: Vec<&str> = combo.to_vec();
        words.push("-defaults");
        let (_out, err, rc) = real("rtrace", &words).unwrap();
        let mut av = vec!["rtrace"];
        av.extend(&words);
        let got = parse_rtrace(&args(&av));
        assert_eq!(rc, 1, "rtrace {words:?}");
        assert_eq!(got.unwrap_err() + "\n", err, "rtrace {words:?}");
    }
    let pcombos: &[&[&str]] = &[&["-pY"], &["-ov"], &["-vp", "1"], &["-ps", "1.5"], &["-t", "1.5"], &["-rx", "f"], &["-I"], &["-co"]];
    for combo in pcombos {
        let mut words: Vec<&str> = combo.to_vec();
        words.push("-defaults");
        let (_out, err, rc) = real("rpict", &words).unwrap();
        let mut av = vec!["rpict"];
        av.extend(&words);
        let got = parse_rpict(&args(&av));
        assert_eq!(rc, 1, "rpict {words:?}");
        // rpict adds a progress report line when it quits
        assert_eq!(got.unwrap_err(), err.lines().next().unwrap_or(""), "rpict {words:?}");
    }
}

#[test]
fn rtrace_helpers() {
    let run = |w: &[&str]| match parse_rtrace(&args(w)).unwrap() {
        Parsed::Run(a) => a,
        _ => panic!(),
    };
    let a = run(&["rtrace", "-x", "3", "-y", "2", "s.oct"]);
    assert_eq!((a.flush_interval(), a.ray_limit()), (0, 6));
    assert_eq!(a.resolution_line().as_deref(), Some("-Y        2 +X        3\n"));
    let a = run(&["rtrace", "-x", "5", "s.oct"]);
    assert_eq!((a.flush_interval(), a.ray_limit(), a.resolution_line()), (5, 0, None));
    let a = run(&["rtrace", "-x", "1", "-y", "4", "s.oct"]);
    assert_eq!((a.flush_interval(), a.ray_limit()), (1, 4));
    let a = run(&["rtrace", "-e", "err file", "s.oct"]);
    assert_eq!(a.error_banner(42), "**************\n*** PID    42: rtrace -e \"err file\" s.oct\n");
    let a = run(&["rtrace", "-ffc", "-pXYZ", "-ab", "1", "s.oct"]);
    let h = a.header_info(vec!["oconv s.rad".into()], 0);
    assert_eq!(h.format, Format::Color);
    assert!(h.xyz);
    assert_eq!(h.ncomp, 3);
    assert_eq!(a.params.color_space, ColorSpace::Xyz);
    assert_eq!(a.writer().format, Format::Color);
}
