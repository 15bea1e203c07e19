//! plastic2, metal2, trans2 and ashik2 against real rtrace: direct light
//! only (the sampled specular rays see a black world), so values are exact.

mod materials_common;
use glam::DVec3;
use materials_common::*;

const ANISO_CAL: &str = "{ orientation helpers }\nupx = .5 + .2*Px;\nupy = 1;\nupz = .1*Py;\n";

const SCENE: &str = r#"
void light bright 0 0 3 1000 1000 1000
bright sphere lamp 0 0 4 0.3 0.2 2 0.05
void plastic2 pl2 4 1 0.3 0 . 0 6 .6 .4 .2 .08 .05 .2
void metal2 mt2 6 upx upy upz or.cal -rz 35 0 6 .6 .4 .2 .8 .1 .03
void trans2 tr2 4 1 0 0 . 0 8 .6 .5 .4 .05 .1 .15 .5 .6
void ashik2 ash 6 Px+1 0.3 Py . -rz 20 0 8 .3 .1 .05 .05 .05 .08 5 30
void ashik2 ashiso 4 0 0 1 . 0 8 .4 .3 .2 .3 .3 .3 20 20
pl2 polygon f1 0 0 12 -1 -1 0  1 -1 0  1 1 0  -1 1 0
mt2 polygon f2 0 0 12 2 -1 0  4 -1 0  4 1 0  2 1 0
tr2 polygon f3 0 0 12 -4 -1 0  -2 -1 0  -2 1 0  -4 1 0
ash polygon f4 0 0 12 -1 2 0  1 2 0  1 4 0  -1 4 0
ashiso polygon f5 0 0 12 2 2 0  4 2 0  4 4 0  2 4 0
void plastic2 unused_bad 4 1 0 0 . 0 6 .5 .5 .5 .05 0 0
"#;

fn rays() -> Vec<(DVec3, DVec3)> {
    let th = [5.0, 25.0, 45.0, 65.0, 80.0];
    let ph = [0.0, 40.0, 95.0, 160.0, 250.0, 310.0];
    let mut v = Vec::new();
    for c in [DVec3::new(0.1, 0.05, 0.0), DVec3::new(3.2, -0.3, 0.0), DVec3::new(-2.7, 0.2, 0.0), DVec3::new(0.3, 3.1, 0.0), DVec3::new(3.0, 2.8, 0.0)] {
        v.extend(rays_at(c, &th, &ph, false));
    }
    // trans2 from below, and a back-side view of plastic2
    v.extend(rays_at(DVec3::new(-3.0, 0.1, 0.0), &[10.0, 40.0, 70.0], &[0.0, 90.0, 200.0], true));
    v.extend(rays_at(DVec3::new(0.2, 0.0, 0.0), &[30.0], &[0.0, 90.0], true));
    v
}

#[test]
fn aniso_and_ashikhmin_match_rtrace() {
    let Some(case) = Case::new("aniso", &[("s.rad", SCENE.as_bytes()), ("or.cal", ANISO_CAL.as_bytes())]) else { return };
    let rays = rays();
    let want = case.rtrace("s.rad", &rays, &[]);
    let rd = case.renderer("s.rad", |_| {}).expect("scene loads");
    let got = case.candela(&rd, &rays);
    assert_close("plastic2/metal2/trans2/ashik2", &rays, &want, &got, 2e-5, 1e-9);
    // the same with the specular threshold above the specular values (no sampling, ambient gets them)
    let want = case.rtrace("s.rad", &rays, &["-st", "1", "-av", ".1", ".2", ".3"]);
    let rd = case.renderer("s.rad", |p| { p.st = 1.0; p.av = [0.1, 0.2, 0.3]; }).expect("scene loads");
    let got = case.candela(&rd, &rays);
    assert_close("aniso -st 1 -av", &rays, &want, &got, 2e-5, 1e-9);
}

#[test]
fn ashik2_in_instance_matches_rtrace() {
    let inner = "void ashik2 ia 4 1 1 0 . 0 8 .3 .2 .1 .1 .1 .1 8 60\nia polygon p 0 0 12 -1 -1 0 1 -1 0 1 1 0 -1 1 0\n\
                 void metal2 im 4 0 1 0 . 0 6 .5 .5 .3 .7 .2 .05\nim sphere s 0 0 4 0 0 0.6 0.4\n";
    let outer = "void light bright 0 0 3 1000 1000 1000\nbright sphere lamp 0 0 4 0.3 0.2 2.5 0.05\n\
                 void instance inst 9 in.oct -rz 30 -s 1.5 -t 0.2 0.1 0 0 0\n";
    let Some(case) = Case::new("aniso_inst", &[("in.rad", inner.as_bytes()), ("s.rad", outer.as_bytes())]) else { return };
    case.oconv_frozen("in.rad", "in.oct");
    let mut rays = rays_at(DVec3::new(0.3, 0.2, 0.0), &[10.0, 35.0, 60.0], &[0.0, 70.0, 150.0, 230.0], false);
    rays.extend(rays_at(DVec3::new(0.2, 0.1, 1.2), &[20.0, 50.0], &[0.0, 120.0, 240.0], false));
    // -st 1: no sampled specular rays (the sphere and the polygon see each other)
    let want = case.rtrace("s.rad", &rays, &["-st", "1"]);
    let rd = case.renderer("s.rad", |p| p.st = 1.0).expect("scene loads");
    let got = case.candela(&rd, &rays);
    assert_close("ashik2/metal2 in an instance", &rays, &want, &got, 2e-5, 1e-9);
}

#[test]
fn bad_arguments_are_errors_only_when_used() {
    let Some(case) = Case::new("aniso_err", &[("s.rad", SCENE.as_bytes()), ("or.cal", ANISO_CAL.as_bytes())]) else { return };
    // the scene has an unused plastic2 with zero roughness: fine
    assert!(case.renderer("s.rad", |_| {}).is_ok());
    let used = format!("{SCENE}\nunused_bad sphere b 0 0 4 0 0 -3 .5\n");
    std::fs::write(case.dir.join("u.rad"), used).unwrap();
    let e = case.renderer("u.rad", |_| {}).err().expect("error for a used bad plastic2");
    assert!(e.contains("roughness too small") && e.contains("unused_bad"), "{e}");
    std::fs::write(case.dir.join("v.rad"), "void ashik2 a 4 0 0 1 nofile.cal 0 8 .3 .1 .05 .05 .05 .08 5 30\na sphere b 0 0 4 0 0 -3 .5\n").unwrap();
    let e = case.renderer("v.rad", |_| {}).err().expect("error for a missing function file");
    assert!(e.contains("nofile.cal"), "{e}");
}
