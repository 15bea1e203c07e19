//! `Xform::parse` against Radiance's `xform` program: transformed polygon
//! vertices and sphere centres/radii agree to 1e-6.

mod common;

use candela_scene::parse::Parser;
use candela_scene::{ObjType, Xform};
use std::path::Path;

const INPUT: &str = "void polygon p 0 0 9 0.1 0.2 0.3 1.7 -2.2 0.9 -3 4 5.5\nvoid sphere s 0 0 4 1 2 3 0.7\n";

#[test]
fn matches_xform_binary() {
    let Some((corpus, bin)) = common::setup("matches_xform_binary") else { return };
    let tmp = common::tmpdir("xform");
    let input = tmp.join("in.rad");
    std::fs::write(&input, INPUT).unwrap();
    let mut base = Parser::new(Path::new("."));
    base.parse_bytes(INPUT.as_bytes(), "in", Path::new(".")).unwrap();
    let orig = base.finish().objects;
    let cases = [
        "-rz 30 -t 1 2 3 -s 2",
        "-rx 45",
        "-ry -60 -t 0 0 1",
        "-s 0.5 -mx",
        "-my -mz -rx 10",
        "-t 1 0 0 -i 3 -rz 90 -t 1 0 0",
        "-rz 30 -t 1 2 3 -s 2 -i 3 -rx 17 -my",
        "-i 2 -s 1.5 -t .1 .2 .3 -i 3 -ry 33",
        "-s 1e3 -rz 123.456 -t -1e2 5 7",
    ];
    let mut checked = 0;
    for args in cases {
        let words: Vec<&str> = args.split_whitespace().collect();
        let (x, n) = Xform::parse(&words).unwrap();
        assert_eq!(n, words.len(), "{args}");
        let mut a: Vec<String> = words.iter().map(|s| s.to_string()).collect();
        a.push(input.display().to_string());
        let out = common::run_text(&bin, "xform", &a, &tmp, &corpus).unwrap_or_else(|| panic!("xform {args} failed"));
        let mut p = Parser::new(Path::new("."));
        p.parse_bytes(out.as_bytes(), "xform-out", Path::new(".")).unwrap();
        let got = p.finish().objects;
        assert_eq!(got.len(), 2, "{args}");
        for (o, g) in orig.iter().zip(&got) {
            match o.otype {
                ObjType::Polygon => {
                    let mut want: Vec<[f64; 3]> = o.fargs.chunks(3).map(|c| x.point([c[0], c[1], c[2]])).collect();
                    // xform reverses vertex order when the transform mirrors
                    if x.sca < 0.0 { want.reverse(); }
                    for (k, w) in want.iter().enumerate() {
                        for j in 0..3 {
                            let v = g.fargs[3 * k + j];
                            assert!((v - w[j]).abs() <= 1e-6 * w[j].abs().max(1.0), "{args}: vertex {k}: {v} vs {}", w[j]);
                        }
                    }
                }
                ObjType::Sphere => {
                    let c = x.point([o.fargs[0], o.fargs[1], o.fargs[2]]);
                    for j in 0..3 {
                        assert!((g.fargs[j] - c[j]).abs() <= 1e-6 * c[j].abs().max(1.0), "{args}: centre");
                    }
                    let r = x.distance(o.fargs[3]);
                    assert!((g.fargs[3] - r).abs() <= 1e-6 * r, "{args}: radius {} vs {r}", g.fargs[3]);
                }
                _ => unreachable!(),
            }
        }
        // the inverse maps xform's output back
        let (xi, _) = Xform::parse_inverse(&words);
        for c in got[0].fargs.chunks(3) {
            let q = xi.point([c[0], c[1], c[2]]);
            assert!(o_contains(&orig[0].fargs, q), "{args}: inverse of {c:?} = {q:?}");
        }
        checked += 1;
    }
    assert_eq!(checked, cases.len());
    let _ = std::fs::remove_dir_all(&tmp);
}

fn o_contains(f: &[f64], q: [f64; 3]) -> bool {
    f.chunks(3).any(|c| (0..3).all(|j| (c[j] - q[j]).abs() < 1e-6 * c[j].abs().max(1.0)))
}

/// `!xform` lines run ahead of their turn in parallel (parse.rs `prefetch`) give the
/// scene that running them one at a time gives, in file order.
#[test]
fn prefetched_xforms_match_sequential() {
    let Some((_corpus, bin)) = common::setup("prefetched_xforms_match_sequential") else { return };
    let tmp = common::tmpdir("xform-prefetch");
    std::fs::write(tmp.join("in.rad"), INPUT).unwrap();
    let xf = bin.join("xform");
    let args = ["-rz 30 -t 1 2 3", "-rx 45 -s 2", "-i 3 -ry 20 -t 0 0 1", "-mx", "-n copy -rz 90"];
    let mut text = String::new();
    for (k, a) in args.iter().enumerate() {
        text.push_str(&format!("!{} {a} in.rad\nvoid plastic m{k} 0 0 5 .5 .5 .5 0 0\n", xf.display()));
    }
    let mut ahead = Parser::new(&tmp);
    ahead.parse_bytes(text.as_bytes(), "ahead.rad", &tmp).unwrap();
    let ahead = ahead.finish().objects;
    let mut one = Parser::new(&tmp);
    for (k, a) in args.iter().enumerate() {
        one.parse_command(&format!("{} {a} in.rad", xf.display()), &tmp).unwrap();
        one.parse_bytes(format!("void plastic m{k} 0 0 5 .5 .5 .5 0 0\n").as_bytes(), "one.rad", &tmp).unwrap();
    }
    let one = one.finish().objects;
    assert_eq!(ahead.len(), one.len());
    assert!(ahead.len() > 2 * args.len(), "xform gave nothing: {} objects", ahead.len());
    for (a, b) in ahead.iter().zip(&one) {
        assert_eq!((&a.name, a.otype, &a.fargs), (&b.name, b.otype, &b.fargs));
    }
}
