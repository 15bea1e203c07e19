//! brighttext, colortext, mixtext, colorpict, mixpict, texdata, mixdata
//! against real rtrace: grids of rays over the patterns, exact agreement.

mod materials_common;
use glam::DVec3;
use materials_common::*;
use std::process::Command;

const TEXT: &[u8] = b"Hello World\n  Second line, indented!\n\nA  very   long line of text with many words to test proportional spacing\n";

const TEXT_SCENE: &str = r#"
void light bright 0 0 3 1000 1000 1000
bright sphere lamp 0 0 4 0 0 3 0.05
void plastic white 0 0 5 .8 .8 .8 0 0
void plastic black 0 0 5 .05 .05 .05 0 0
void brighttext bt1 2 helvet.fnt t1.txt 0 11 -2 2 0  .1 0 0  0 -.2 0  1 .1
void colortext ct1 2 helvet.fnt t1.txt 0 16 -2 -0.5 0  .1 0 0  0 -.2 0  1 .2 .1  .1 .2 .9 .3
void mixtext mt1 7 white black helvet.fnt This is a line 0 10 -2 -3 0 .1 .02 0  0 -.2 0 -.15
void mixtext mt2 5 void white helvet.fnt . Transparent_text 0 9 -2 -3.5 0 .1 0 0  0 -.2 0
bt1 plastic p1 0 0 5 .8 .8 .8 0 0
ct1 plastic p2 0 0 5 .8 .8 .8 0 0
p1 polygon f1 0 0 12 -3 0.2 0  3 0.2 0  3 3 0  -3 3 0
p2 polygon f2 0 0 12 -3 -2.5 0  3 -2.5 0  3 0.1 0  -3 0.1 0
mt1 polygon f3 0 0 12 -3 -3.3 0  3 -3.3 0  3 -2.6 0  -3 -2.6 0
mt2 polygon f4 0 0 12 -3 -4 0  3 -4 0  3 -3.4 0  -3 -3.4 0
black polygon under 0 0 12 -3 -4 -.1  3 -4 -.1  3 -3.4 -.1  -3 -3.4 -.1
"#;

#[test]
fn text_patterns_match_rtrace() {
    let Some(case) = Case::new("text", &[("s.rad", TEXT_SCENE.as_bytes()), ("t1.txt", TEXT)]) else { return };
    if !case.has("helvet.fnt") { eprintln!("skipping text test: helvet.fnt not on RAYPATH"); return; }
    let rays = grid_down(-2.95, 2.95, -3.95, 2.95, 240, 280);
    let want = case.rtrace("s.rad", &rays, &[]);
    let rd = case.renderer("s.rad", |_| {}).expect("scene loads");
    let got = case.candela(&rd, &rays);
    assert_close("brighttext/colortext/mixtext", &rays, &want, &got, 1e-5, 1e-9);
    // the text must have been seen as foreground somewhere in each area
    let on = |x0: f64, x1: f64, y0: f64, y1: f64| rays.iter().zip(&want).filter(|((o, _), _)| o.x > x0 && o.x < x1 && o.y > y0 && o.y < y1)
        .map(|(_, v)| v.x).fold((f64::MAX, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
    let (lo, hi) = on(-2.0, 0.0, 1.0, 2.0);
    assert!(hi > 5.0 * lo, "brighttext contrast {lo} {hi}");
}

const PICT_SCENE: &str = r#"
void light bright 0 0 3 1000 1000 1000
bright sphere lamp 0 0 4 0 0 3 0.05
void plastic white 0 0 5 .8 .8 .8 0 0
void plastic black 0 0 5 .05 .05 .05 0 0
void colorpict cp0 7 red green blue p1.hdr picture.cal pic_u pic_v 0 0
void colorpict cp2 9 grey grey grey p2.hdr . Px Py+2.5 -s 1.5 0 0
void colorpict cp3 7 clip_r clip_g clip_b p0.hdr . Px+2.7 Py 0 1 1
void mixpict mp 9 white black grey p1.hdr . Px Py+4 -rz 10 0 0
cp0 plastic pp0 0 0 5 .8 .8 .8 0 0
cp2 plastic pp2 0 0 5 .8 .8 .8 0 0
cp3 plastic pp3 0 0 5 .8 .8 .8 0 0
pp0 polygon f0 0 0 12 -0.3 -0.3 0  1.7 -0.3 0  1.7 2.3 0  -0.3 2.3 0
pp3 polygon f1 0 0 12 -2.7 -0.3 0  -0.45 -0.3 0  -0.45 2.3 0  -2.7 2.3 0
pp2 polygon f2 0 0 12 -2.7 -2.7 0  1.7 -2.7 0  1.7 -0.4 0  -2.7 -0.4 0
mp polygon f3 0 0 12 -2.7 -4.5 0  1.7 -4.5 0  1.7 -2.8 0  -2.7 -2.8 0
"#;

const PICTURE_CAL: &str = "pic_u = Px;\npic_v = Py;\n";

#[test]
fn picture_patterns_match_rtrace() {
    let Some(case) = Case::new("pict", &[("s.rad", PICT_SCENE.as_bytes()), ("picture.cal", PICTURE_CAL.as_bytes())]) else { return };
    // pictures made with Radiance's own tools: 12x7, one with PIXASPECT, one rotated
    let sh = |cmd: &str| {
        let st = Command::new("sh").arg("-c").arg(cmd).current_dir(&case.dir).status();
        st.map(|s| s.success()).unwrap_or(false)
    };
    if !sh("pcomb -x 12 -y 7 -e 'ro=x/12;go=y/7;bo=.3+.2*x*y/84' > p0.hdr && getinfo -a 'PIXASPECT=1.5' < p0.hdr > p1.hdr && protate p0.hdr > p2.hdr") {
        eprintln!("skipping picture test: pcomb/getinfo/protate failed");
        return;
    }
    let rays = grid_down(-2.68, 1.68, -4.48, 2.28, 120, 180);
    let want = case.rtrace("s.rad", &rays, &[]);
    let rd = case.renderer("s.rad", |_| {}).expect("scene loads");
    let got = case.candela(&rd, &rays);
    assert_close("colorpict/mixpict", &rays, &want, &got, 1e-5, 1e-9);
}

const TD_CAL: &str = "tx(a,b,c) = .3*a - .1*b;\nty(a,b,c) = .2*b*c;\ntz(a,b,c) = 0;\nmixf(v) = v*1.2;\n";
const XY_DAT: &str = "2\n-2 2 5\n-2 2 4\n0 .1 .2 .3\n.1 .2 .3 .4\n.2 .3 .4 .5\n.3 .4 .5 .6\n.4 .5 .6 .8\n";
const TD_SCENE: &str = r#"
void light bright 0 0 3 1000 1000 1000
bright sphere lamp 0 0 4 0 0 3 0.05
void plastic white 0 0 5 .8 .8 .8 0 0
void metal shiny 0 0 5 .05 .5 .05 .9 0.1
void texdata tdat 13 tx ty tz xy.dat xy.dat xy.dat td.cal Px Py -rz 30 -s 1.2 0 0
void mixdata mdat 7 white shiny mixf xy.dat td.cal Px Py-2 0 0
tdat plastic pt 0 0 5 .5 .5 .5 .1 .1
pt polygon f0 0 0 12 -2 -2 0  2 -2 0  2 0 0  -2 0 0
mdat polygon f1 0 0 12 -2 0 0  2 0 0  2 2 0  -2 2 0
"#;

#[test]
fn data_texture_and_mixture_match_rtrace() {
    let Some(case) = Case::new("tdata", &[("s.rad", TD_SCENE.as_bytes()), ("td.cal", TD_CAL.as_bytes()), ("xy.dat", XY_DAT.as_bytes())]) else { return };
    let mut rays = Vec::new();
    for i in 0..400 {
        let x = -1.9 + 3.8 * ((i as f64 * 0.618) % 1.0);
        let y = -1.9 + 3.8 * ((i as f64 * 0.377) % 1.0);
        let (t, p) = ((10.0 + (i % 5) as f64 * 12.0f64).to_radians(), i as f64 * 0.7);
        let d = DVec3::new(t.sin() * p.cos(), t.sin() * p.sin(), t.cos());
        rays.push((DVec3::new(x, y, 0.0) + d, -d));
    }
    let want = case.rtrace("s.rad", &rays, &["-st", "1"]);
    let rd = case.renderer("s.rad", |p| p.st = 1.0).expect("scene loads");
    let got = case.candela(&rd, &rays);
    assert_close("texdata/mixdata", &rays, &want, &got, 2e-5, 1e-9);
}

#[test]
fn pattern_errors_name_object() {
    let Some(case) = Case::new("pat_err", &[]) else { return };
    std::fs::write(case.dir.join("a.rad"), "void colorpict cp 7 red green blue nopic.hdr . Px Py 0 0\ncp plastic m 0 0 5 .5 .5 .5 0 0\nm sphere s 0 0 4 0 0 0 1\n").unwrap();
    let e = case.renderer("a.rad", |_| {}).err().expect("missing picture");
    assert!(e.contains("nopic.hdr") && e.contains("cp"), "{e}");
    std::fs::write(case.dir.join("b.rad"), "void brighttext bt 3 nofont.fnt hello world 0 11 0 0 0 1 0 0 0 -1 0 1 0\nbt plastic m 0 0 5 .5 .5 .5 0 0\nm sphere s 0 0 4 0 0 0 1\n").unwrap();
    let e = case.renderer("b.rad", |_| {}).err().expect("missing font");
    assert!(e.contains("font") && e.contains("bt"), "{e}");
    std::fs::write(case.dir.join("c.rad"), "void mixtext mx 5 nomod void helvet.fnt hi there 0 9 0 0 0 1 0 0 0 -1 0\nmx sphere s 0 0 4 0 0 0 1\n").unwrap();
    if !case.has("helvet.fnt") { return; }
    let e = case.renderer("c.rad", |_| {}).err().expect("undefined modifier");
    assert!(e.contains("nomod"), "{e}");
}
