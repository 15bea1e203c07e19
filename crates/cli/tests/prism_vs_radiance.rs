//! prism1 and prism2 (light-redirecting materials, `m_direct.c`) against real
//! Radiance: a prismatic window film that bends sunlight up to the ceiling,
//! a film that aims at a local source through `DxA DyA DzA`, prism2 with two
//! directions (and with a pass-through one), a transformed function, a ring
//! skylight, and a prism beside a mirror. Direct-only (`-ab 0 -dj 0 -dt 0`,
//! deterministic in candela) irradiance at many ceiling and floor points and
//! radiance of view rays through the film, with `-dr 0` and `-dr 1`: values
//! must agree to 1e-4 relative, with Radiance's default run or, where its
//! random virtual-source pretest changed a value, with its `-dp 0` run (see
//! `compare_dr`). Skipped (with a message) when rtrace/oconv are not on PATH.

mod common;
use common::{have, run, values};
use std::process::Command;




/// A small deterministic generator for ray positions.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, a: f64, b: f64) -> f64 { a + (b - a) * self.next() }
}

/// The room: a 6 x 6 x 3 box whose x = 0 wall has a 2 x 1 window (y -1..1,
/// z 1..2) made of `film`, ground outside, no other walls (light only comes
/// in through the window: the ceiling, floor and wall block the rest).
fn room(extra: &str) -> String {
    format!("void plastic wallm 0 0 5 .6 .5 .4 0 0
wallm polygon ceiling 0 0 12  0 -3 3  6 -3 3  6 3 3  0 3 3
wallm polygon floor 0 0 12  0 -3 0  0 3 0  6 3 0  6 -3 0
wallm polygon wbelow 0 0 12  0 -3 0  0 -3 1  0 3 1  0 3 0
wallm polygon wabove 0 0 12  0 -3 2  0 -3 3  0 3 3  0 3 2
wallm polygon wleft 0 0 12  0 -3 1  0 -3 2  0 -1 2  0 -1 1
wallm polygon wright 0 0 12  0 1 1  0 1 2  0 3 2  0 3 1
wallm polygon ground 0 0 12  -20 -20 -.5  -20 20 -.5  -.2 20 -.5  -.2 -20 -.5
{extra}")
}

const WINDOW: &str = "film polygon window 0 0 12  0 -1 1  0 1 1  0 1 2  0 -1 2\n";
const SUN: &str = "void light sunl 0 0 3 1e5 1e5 1e5\nsunl source sun 0 0 4 -1 0.3 0.8 0.53\nvoid glow skyg 0 0 4 .5 .6 .9 0\nskyg source sky 0 0 4 0 0 1 180\n";

/// Irradiance sensors (for `-I`): a grid just under the ceiling facing down
/// (straight and tilted) and a grid on the floor facing up.
fn sensors() -> String {
    let mut s = String::new();
    for i in 0..8 {
        for j in 0..7 {
            let (x, y) = (0.6 + i as f64 * 0.45, -2.2 + j as f64 * 0.6);
            s.push_str(&format!("{x} {y} 2.99 0 0 -1\n{x} {y} 2.99 0.3 0.1 -0.95\n{x} {y} 0.01 0 0 1\n{x} {y} 0.01 -0.2 0.1 0.97\n"));
        }
    }
    s
}

/// View rays from inside the room: at window points (through the film) and at
/// ceiling and floor points.
fn view_rays(seed: u64) -> String {
    let mut g = Lcg(seed);
    let mut s = String::new();
    for k in 0..60 {
        let o = [g.range(1.0, 5.0), g.range(-2.0, 2.0), g.range(0.3, 2.7)];
        let p = if k < 40 { [0.0, g.range(-0.95, 0.95), g.range(1.05, 1.95)] }
            else if k < 50 { [g.range(0.5, 4.0), g.range(-2.0, 2.0), 3.0] }
            else { [g.range(0.5, 4.0), g.range(-2.0, 2.0), 0.0] };
        let d = [p[0] - o[0], p[1] - o[1], p[2] - o[2]];
        let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        s.push_str(&format!("{} {} {} {} {} {}\n", o[0], o[1], o[2], d[0] / l, d[1] / l, d[2] / l));
    }
    s
}

/// Compare candela and Radiance on `scene` (with function files `files`), for
/// the sensors (`-I`) and the view rays, with `-dr 0` and `-dr 1`. Returns,
/// for each `-dr`, the sums of Radiance's values at the ceiling sensors, the
/// floor sensors and the view rays, so that callers can check what lit what.
fn compare(name: &str, scene: &str, files: &[(&str, &str)], extra_opts: &[&str]) -> Option<[[f64; 3]; 2]> {
    compare_dr(name, scene, files, extra_opts, ["0", "1"])
}

/// [`compare`] for the two `-dr` values `drs`.
fn compare_dr(name: &str, scene: &str, files: &[(&str, &str)], extra_opts: &[&str], drs: [&str; 2]) -> Option<[[f64; 3]; 2]> {
    if !have("rtrace") || !have("oconv") {
        eprintln!("SKIPPED {name}: Radiance rtrace/oconv not on PATH");
        return None;
    }
    let d = std::env::temp_dir().join(format!("candela-prism-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(d.join("s.rad"), scene).unwrap();
    for (f, text) in files {
        std::fs::write(d.join(f), text).unwrap();
        // a .rad file is an instance's: frozen into an octree of the same name
        if let Some(stem) = f.strip_suffix(".rad") {
            let o = Command::new("oconv").args(["-f", f]).current_dir(&d).output().unwrap();
            assert!(o.status.success(), "oconv -f {f}: {}", String::from_utf8_lossy(&o.stderr));
            std::fs::write(d.join(format!("{stem}.oct")), &o.stdout).unwrap();
        }
    }
    let oct = Command::new("oconv").arg("s.rad").current_dir(&d).output().unwrap();
    assert!(oct.status.success(), "oconv: {}", String::from_utf8_lossy(&oct.stderr));
    std::fs::write(d.join("s.oct"), &oct.stdout).unwrap();
    let mut sums = [[0.0; 3]; 2];
    let views = view_rays(name.len() as u64 * 7919 + 17);
    for (di, dr) in drs.iter().enumerate() {
        for (irr, rays) in [(true, sensors()), (false, views.clone())] {
            let mut opts = vec!["-h", "-ov", "-ab", "0", "-dj", "0", "-dt", "0", "-dr", dr];
            if irr { opts.push("-I"); }
            opts.extend_from_slice(extra_opts);
            let rad = run(Command::new("rtrace").args(&opts).arg("s.oct").current_dir(&d), &rays);
            let ours = run(Command::new(env!("CARGO_BIN_EXE_candela")).arg("rtrace").args(&opts).arg("s.rad").current_dir(&d), &rays);
            let (a, b) = (values(&rad), values(&ours));
            assert_eq!(a.len(), b.len(), "{name} -dr {dr}: value counts differ");
            let close = |x: f64, y: f64| (x - y).abs() <= 1e-4 * x.abs().max(1e-6);
            // Radiance's virtual-source pretest (-dp, vstestvis()) is random and
            // seeded from the clock (rtrace's default -u+ does srandom(time(0))):
            // when its samples of a relay all reach the source it clears SFOLLOW,
            // and shadow rays that reach the relay then take the source's
            // unoccluded value. Candela does no pretest (it always follows the
            // path), which is Radiance's answer with -dp 0. So a value that
            // differs is judged against Radiance run again with -dp 0: it passes
            // only if candela matches that and Radiance's own two runs differ.
            let mut dp0: Option<Vec<f64>> = None;
            let mut by_pretest = 0;
            for (i, (&x, &y)) in a.iter().zip(&b).enumerate() {
                if close(x, y) { continue; }
                let what = if irr { "-I" } else { "-I-" };
                assert!(!extra_opts.contains(&"-dp"), "{name} -dr {dr} {what} {extra_opts:?}: value {i} (ray {}): radiance {x} candela {y}", i / 3);
                let c = dp0.get_or_insert_with(|| {
                    let mut o = opts.clone();
                    o.extend_from_slice(&["-dp", "0"]);
                    values(&run(Command::new("rtrace").args(&o).arg("s.oct").current_dir(&d), &rays))
                })[i];
                assert!(close(c, y) && !close(x, c), "{name} -dr {dr} {what}: value {i} (ray {}): radiance {x} (with -dp 0: {c}) candela {y}", i / 3);
                by_pretest += 1;
            }
            if by_pretest > 0 {
                eprintln!("{name} -dr {dr}: {by_pretest} values differ from Radiance's by its virtual-source pretest (time-seeded); they match its -dp 0");
                // the pretest's shortcut is rare (here a few sensors whose relayed
                // source path a small occluder crosses); many would be suspicious
                assert!(by_pretest * 20 <= a.len(), "{name} -dr {dr}: {by_pretest} of {} values differ by the pretest", a.len());
            }
            for (i, x) in a.iter().enumerate() {
                let k = if !irr { 2 } else if (i / 3) % 4 < 2 { 0 } else { 1 };
                sums[di][k] += x;
            }
        }
    }
    let _ = std::fs::remove_dir_all(&d);
    eprintln!("{name}: ceiling, floor, view sums: -dr {} {:?}, -dr {} {:?}", drs[0], sums[0], drs[1], sums[1]);
    Some(sums)
}

/// Asserts that `-dr 1` brought light that `-dr 0` did not to the sensors
/// `k` (0: ceiling, 1: floor).
fn check_relayed(name: &str, s: Option<[[f64; 3]; 2]>, k: usize) {
    if let Some(s) = s {
        assert!(s[1][k] > s[0][k] * 1.05 + 1.0, "{name}: virtual sources added nothing to sensors {k} (-dr 0: {:?}, -dr 1: {:?})", s[0], s[1]);
    }
}

const UP_CAL: &str = "{ prismatic film: the vertical component of the direction is reversed }
coef1 = .1 + .7*abs(Dx);
dx1 = Dx; dy1 = Dy; dz1 = -Dz;
";

#[test]
fn prism1_film_bends_sunlight_to_ceiling() {
    let scene = room(&format!("{SUN}void prism1 film 5 coef1 dx1 dy1 dz1 up.cal 0 0\n{WINDOW}"));
    let s = compare("film", &scene, &[("up.cal", UP_CAL)], &[]);
    check_relayed("film", s, 0);
}

#[test]
fn prism1_transformed_function() {
    // the function seen in a rotated and scaled frame (Dx then differs), and an
    // expression as an argument
    let scene = room(&format!("{SUN}void prism1 film 9 coef1*A1 dx1 dy1 dz1 up.cal -rz 40 -s 2 0 1 0.9\n{WINDOW}"));
    let s = compare("film_xf", &scene, &[("up.cal", UP_CAL)], &[]);
    check_relayed("film_xf", s, 0);
}

#[test]
fn prism1_aims_at_local_source_with_dxa() {
    // a local sphere source outside the window; the relayed source ray takes
    // the direction DxA DyA DzA toward the source (as prism functions do)
    let cal = "set = DxA*DxA + DyA*DyA + DzA*DzA - .5;
coef1 = .15 + .6*abs(Dx);
dx1 = if(set, DxA, Dx); dy1 = if(set, DyA, Dy); dz1 = if(set, DzA, -Dz);
";
    let scene = room(&format!("void light bulb 0 0 3 300 280 250\nbulb sphere lamp 0 0 4 -3 0.5 3.5 0.25\nvoid prism1 film 5 coef1 dx1 dy1 dz1 aim.cal 0 0\n{WINDOW}"));
    let s = compare("aim", &scene, &[("aim.cal", cal)], &[]);
    check_relayed("aim", s, 0);
}

const TWO_CAL: &str = "{ two redirections: up to the ceiling (a reversible map), and flattened
  down to the floor (not reversible: a relayed source ray aims at its source,
  DxA DyA DzA); the second coefficient depends on that direction too }
set = DxA*DxA + DyA*DyA + DzA*DzA - .5;
coef1 = .1 + .5*abs(Dx);
dx1 = Dx; dy1 = Dy; dz1 = -Dz;
coef2 = if(set, .2 + .3*DzA, .35);
dx2 = if(set, DxA, Dx); dy2 = if(set, DyA, .5*Dy); dz2 = if(set, DzA, .4*Dz);
";

#[test]
fn prism2_two_directions() {
    let scene = room(&format!("{SUN}void prism2 film 9 coef1 dx1 dy1 dz1 coef2 dx2 dy2 dz2 two.cal 0 0\n{WINDOW}"));
    let s = compare("two", &scene, &[("two.cal", TWO_CAL)], &[]);
    check_relayed("two", s, 0);
    check_relayed("two", s, 1);
}

#[test]
fn prism2_local_source_and_mirror() {
    // a prism2 window, a local source outside and a mirror on the room's side
    // wall: both relay the source (and, with -dr 1, nothing more)
    let scene = room(&format!("void light bulb 0 0 3 300 280 250\nbulb sphere lamp 0 0 4 -3 0.5 3.5 0.25\n\
void prism2 film 9 coef1 dx1 dy1 dz1 coef2 dx2 dy2 dz2 two.cal 0 0\n{WINDOW}\
void mirror mir 0 0 3 .8 .8 .8\nmir polygon mpanel 0 0 12  2 2.99 .5  4 2.99 .5  4 2.99 2.5  2 2.99 2.5\n\
{SUN}"));
    // Radiance's -dp pretest makes this case random in rtrace (see compare_dr):
    // the lamp outside stands in the sun's path through the film for a few
    // sensors, and when the pretest's samples over the window all miss the
    // lamp (about 1 seed in 5 for each of the sun's two projections) Radiance
    // lights them anyway. Measured over 101 seeds (time(0) 1000..1100):
    // ceiling sensor ray 120 was 2.326 in 21 and 0.3636 (candela's value, and
    // Radiance's with -dp 0) in 80; floor rays 178/179/206/207 were high in 23.
    let s = compare("two_mirror", &scene, &[("two.cal", TWO_CAL)], &[]);
    check_relayed("two_mirror", s, 0);
    check_relayed("two_mirror", s, 1);
    // and with the pretest off both sides are deterministic and must agree everywhere
    let s = compare("two_mirror_dp0", &scene, &[("two.cal", TWO_CAL)], &["-dp", "0"]);
    check_relayed("two_mirror_dp0", s, 0);
    check_relayed("two_mirror_dp0", s, 1);
}

#[test]
fn prism2_with_pass_through_direction() {
    // the second direction is the ray's own: a no-op projection (Radiance makes
    // no virtual source of it), but view rays see straight through
    let cal = "coef1 = .5; dx1 = Dx; dy1 = Dy; dz1 = -Dz;\ncoef2 = .3; dx2 = Dx; dy2 = Dy; dz2 = Dz;\n";
    let scene = room(&format!("{SUN}void prism2 film 9 coef1 dx1 dy1 dz1 coef2 dx2 dy2 dz2 pass.cal 0 0\n{WINDOW}"));
    let s = compare("pass", &scene, &[("pass.cal", cal)], &[]);
    check_relayed("pass", s, 0);
    // Radiance's makevsrc() answers a no-op projection with source 0, which
    // vproject() then relays again: with -dr 2 the sun's image comes twice
    if let Some(s) = compare_dr("pass_dr2", &scene, &[("pass.cal", cal)], &[], ["1", "2"]) {
        assert!((s[1][0] - 2.0 * s[0][0]).abs() < 1e-3 * s[0][0], "{s:?}");
    }
}

#[test]
fn prism1_ring_skylight() {
    // a ring in a hole of a ceiling turning sunlight sideways
    let cal = "coef1 = .9*abs(Dz); dx1 = -Dx; dy1 = Dy; dz1 = Dz;\n";
    let scene = "void plastic wallm 0 0 5 .6 .5 .4 0 0
wallm ring roof 0 0 8  2 0 3  0 0 -1  .5 6
wallm polygon floor 0 0 12  -4 -4 0  -4 4 0  4 4 0  4 -4 0
void prism1 sky 5 coef1 dx1 dy1 dz1 ring.cal 0 0
sky ring skylight 0 0 8  2 0 3  0 0 -1  0 .5
void light sunl 0 0 3 1e5 1e5 1e5
sunl source sun 0 0 4 0.4 -0.2 1 0.53
";
    let s = compare("ring", scene, &[("ring.cal", cal)], &[]);
    check_relayed("ring", s, 1);
}

#[test]
fn prism1_after_mirror_two_relays() {
    // a lamp outside below the window, a mirror on the ground outside: with
    // -dr 2 the lamp's image in the mirror is relayed again by the film
    let cal = "set = DxA*DxA + DyA*DyA + DzA*DzA - .5;
coef1 = .15 + .6*abs(Dx);
dx1 = if(set, DxA, Dx); dy1 = if(set, DyA, Dy); dz1 = if(set, DzA, -Dz);
";
    let scene = room(&format!("void light bulb 0 0 3 300 280 250\nbulb sphere lamp 0 0 4 -3 0.3 0.8 0.2\n\
void prism1 film 5 coef1 dx1 dy1 dz1 aim.cal 0 0\n{WINDOW}\
void mirror mir 0 0 3 .8 .8 .8\nmir polygon mground 0 0 12  -2.5 -1.5 -.3  -.1 -1.5 -.3  -.1 1.5 -.3  -2.5 1.5 -.3\n"));
    let s = compare_dr("mirror_film", &scene, &[("aim.cal", cal)], &[], ["1", "2"]);
    check_relayed("mirror_film", s, 1);
}

#[test]
fn prism1_in_an_instance() {
    // the film in a rotated, moved instance: rays are redirected in the
    // instance's frame (no virtual sources: Radiance relays top-level surfaces only)
    let cal = "coef1 = .4 + .3*Dx + .2*Dy;\ndx1 = Dx; dy1 = Dy; dz1 = -Dz;\n";
    let win = "void prism1 film 5 coef1 dx1 dy1 dz1 upx.cal 0 0\nfilm polygon window 0 0 12  0 -1 -.5  0 -1 .5  0 1 .5  0 1 -.5\n";
    let scene = room(&format!("{SUN}void instance w 7 win.oct -rz 180 -t 0 0 1.5 0 0\n"));
    let s = compare("inst", &scene, &[("upx.cal", cal), ("win.rad", win)], &[]);
    if let Some(s) = s { assert!(s[0][2] > 1.0, "{s:?}"); }
}
