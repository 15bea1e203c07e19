//! noise3 / fnoise3 / noise3x / noise3z against values recorded with Radiance 6.0a
//! rtrace (tests/data/noise_rtrace.txt; values went through Radiance's float colours).

use candela_cal::{CalLibrary, SimpleEnv};

#[test]
fn noise_matches_rtrace() {
    let text = include_str!("data/noise_rtrace.txt");
    let cal: String = text
        .lines()
        .filter_map(|l| l.strip_prefix("# "))
        .filter(|l| l.contains('='))
        .collect::<Vec<_>>()
        .join("\n");
    let mut lib = CalLibrary::new();
    lib.define(&cal, "nz.cal").unwrap();
    let mut n = 0;
    for line in text.lines().filter(|l| !l.starts_with('#')) {
        let f: Vec<&str> = line.split_whitespace().collect();
        let e = lib.compile(f[0], None).unwrap();
        let p: Vec<f64> = f[1..4].iter().map(|s| s.parse().unwrap()).collect();
        let want: f64 = f[4].parse().unwrap();
        let mut chans = vec![0.0; 27];
        chans[6..9].copy_from_slice(&p);
        let got = lib.eval(&e, &SimpleEnv { chans, args: vec![] }).unwrap();
        assert!((got - want).abs() <= 1e-6 * want.abs().max(1.0), "{line}: ours {got}");
        // Radiance stores colours in single precision
        assert_eq!(got as f32, want as f32, "{line}");
        n += 1;
    }
    assert_eq!(n, 800);
}
