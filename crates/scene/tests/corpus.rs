//! Every corpus case: oconv's octrees (frozen and not) read by `read_octree`
//! agree with the `.rad` route (`load_scene` on the case's scene files), and
//! `oconv_cube` on getbbox's box gives oconv's cube.

mod common;

use candela_scene::cube::oconv_cube;
use candela_scene::octree::read_octree;
use candela_scene::{load_scene, Object, ObjType};

fn resolve(objs: &[Object], mut i: usize) -> usize {
    for _ in 0..1000 {
        match objs[i].alias_of {
            Some(t) => i = t,
            None => break,
        }
    }
    i
}

fn close32(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-6 * a.abs().max(b.abs()) + 1e-30
}

/// Radiance's `eqreal`.
fn eqreal(a: f64, b: f64) -> bool {
    let d = if b != 0.0 { a / b - 1.0 } else { a };
    (-1e-6..=1e-6).contains(&d)
}

/// The modifier named `name` defined last before object `obj`.
fn lastmod(objs: &[Object], obj: usize, name: &str) -> Option<usize> {
    (0..obj).rev().find(|&i| !objs[i].otype.is_geometry() && objs[i].name == name)
}

/// Radiance's `eqobjects` (modobject.c): same type and arguments, modifier
/// chains (and modifier names in string arguments) equal in turn. Radiance does
/// not re-index a modifier redefinition equal to the earlier one, so later
/// references resolve to the earlier definition.
fn eqobjects(objs: &[Object], mut a: Option<usize>, mut b: Option<usize>) -> bool {
    let mut guard = 0;
    while a != b {
        guard += 1;
        if guard > 10_000 { return false; }
        let (Some(x), Some(y)) = (a, b) else { return false };
        let (p, q) = (&objs[x], &objs[y]);
        if p.otype != q.otype || p.sargs.len() != q.sargs.len() || p.fargs.len() != q.fargs.len() {
            return false;
        }
        if !p.fargs.iter().zip(&q.fargs).all(|(u, v)| eqreal(*u, *v)) { return false; }
        let n = match p.otype {
            ObjType::Alias | ObjType::Illum | ObjType::Mirror => usize::from(!p.sargs.is_empty()),
            ObjType::Mixfunc | ObjType::Mixdata | ObjType::Mixtext | ObjType::Mixpict => if p.sargs.len() >= 2 { 2 } else { 0 },
            ObjType::Antimatter => p.sargs.len(),
            _ => 0,
        };
        if p.sargs[n..] != q.sargs[n..] { return false; }
        for k in 0..n {
            if !eqobjects(objs, lastmod(objs, x, &p.sargs[k]), lastmod(objs, y, &q.sargs[k])) { return false; }
        }
        a = p.modifier;
        b = q.modifier;
    }
    true
}

/// First difference between the `.rad` route's objects and a frozen octree's.
fn compare(rad: &[Object], oct: &[Object], equal_redefs: &mut usize) -> Result<(), String> {
    if rad.len() != oct.len() {
        return Err(format!("{} objects from .rad, {} in octree", rad.len(), oct.len()));
    }
    for (i, (a, b)) in rad.iter().zip(oct).enumerate() {
        let what = || format!("object {i} ({} / {})", a.describe(), b.describe());
        if a.otype != b.otype || a.name != b.name {
            return Err(format!("{}: type or name differ", what()));
        }
        if a.modifier != b.modifier && eqobjects(rad, a.modifier, b.modifier) {
            // a redefinition equal to an earlier one: Radiance keeps the earlier
            // number (insertobject); the .rad route takes the latest. Same material.
            *equal_redefs += 1;
        } else if a.modifier != b.modifier {
            return Err(format!("{}: modifier {:?} vs {:?}", what(), a.modifier, b.modifier));
        }
        if a.otype == ObjType::Alias {
            // oconv collapses pass-through alias chains; compare what they resolve to
            if resolve(rad, i) != resolve(oct, i) {
                return Err(format!("{}: alias resolves to {} vs {}", what(), resolve(rad, i), resolve(oct, i)));
            }
            continue;
        }
        if a.sargs != b.sargs {
            return Err(format!("{}: sargs {:?} vs {:?}", what(), a.sargs, b.sargs));
        }
        if a.fargs.len() != b.fargs.len() {
            return Err(format!("{}: {} vs {} reals", what(), a.fargs.len(), b.fargs.len()));
        }
        for (k, (x, y)) in a.fargs.iter().zip(&b.fargs).enumerate() {
            if !close32(*x, *y) {
                return Err(format!("{}: real {k}: {x} vs {y}", what()));
            }
        }
    }
    Ok(())
}

#[test]
fn octrees_match_rad_route() {
    let Some((corpus, bin)) = common::setup("octrees_match_rad_route") else { return };
    let tmp = common::tmpdir("octrees");
    let cases = common::cases(&corpus);
    assert!(cases.len() >= 10, "only {} corpus cases found", cases.len());
    let mut failures = Vec::new();
    for case in &cases {
        let t0 = std::time::Instant::now();
        let paths: Vec<String> = case.files.iter().map(|f| case.dir.join(f).display().to_string()).collect();
        let scene = match load_scene(&paths) {
            Ok(s) => s,
            Err(e) => { failures.push(format!("{}: .rad route: {e}", case.name)); continue; }
        };
        let plain = tmp.join(format!("{}.oct", case.name));
        let frozen = tmp.join(format!("{}.f.oct", case.name));
        let mut args: Vec<String> = case.options.iter().filter(|o| *o != "-f").cloned().collect();
        args.extend(case.files.iter().cloned());
        assert!(common::run_to_file(&bin, "oconv", &args, &case.dir, &corpus, &plain), "{}: oconv failed", case.name);
        args.insert(0, "-f".into());
        assert!(common::run_to_file(&bin, "oconv", &args, &case.dir, &corpus, &frozen), "{}: oconv -f failed", case.name);

        let p = match read_octree(&plain) {
            Ok(o) => o,
            Err(e) => { failures.push(format!("{}: {e}", case.name)); continue; }
        };
        let f = match read_octree(&frozen) {
            Ok(o) => o,
            Err(e) => { failures.push(format!("{}: {e}", case.name)); continue; }
        };
        if p.files != case.files { failures.push(format!("{}: file list {:?}", case.name, p.files)); }
        if p.objects.is_some() || !f.files.is_empty() { failures.push(format!("{}: frozen/plain mixed up", case.name)); }
        if p.cube != f.cube { failures.push(format!("{}: cubes differ {:?} {:?}", case.name, p.cube, f.cube)); }
        if !p.header.iter().any(|h| h.starts_with("oconv")) { failures.push(format!("{}: header {:?}", case.name, p.header)); }
        if p.nobjects != scene.objects.len() || f.nobjects != scene.objects.len() {
            failures.push(format!("{}: {} objects from .rad, octrees say {} / {}", case.name, scene.objects.len(), p.nobjects, f.nobjects));
        }
        match &f.objects {
            Some(objs) => {
                let mut redefs = 0;
                if let Err(e) = compare(&scene.objects, objs, &mut redefs) { failures.push(format!("{}: {e}", case.name)); }
                if redefs > 0 {
                    eprintln!("{}: NOTE {redefs} objects use a modifier that Radiance resolves to an earlier, equal definition", case.name);
                }
            }
            None => failures.push(format!("{}: frozen octree has no objects", case.name)),
        }
        eprintln!("{}: {} objects, cube {:?}, ok in {:.2}s", case.name, scene.objects.len(), f.cube, t0.elapsed().as_secs_f64());
    }
    let _ = std::fs::remove_dir_all(&tmp);
    assert!(failures.is_empty(), "failures:\n{}", failures.join("\n"));
}

#[test]
fn oconv_cube_matches_oconv() {
    let Some((corpus, bin)) = common::setup("oconv_cube_matches_oconv") else { return };
    let tmp = common::tmpdir("cube");
    let mut failures = Vec::new();
    for case in common::cases(&corpus) {
        let oct = tmp.join(format!("{}.oct", case.name));
        let mut args = case.files.clone();
        assert!(common::run_to_file(&bin, "oconv", &args, &case.dir, &corpus, &oct));
        let cube = read_octree(&oct).unwrap().cube;
        // getinfo -d prints the cube as stored
        let info = common::run_text(&bin, "getinfo", &["-d".into(), oct.display().to_string()], &case.dir, &corpus).unwrap();
        let nums: Vec<f64> = info.rsplit(':').next().unwrap().split_whitespace().map(|w| w.parse().unwrap()).collect();
        if nums != [cube.org[0], cube.org[1], cube.org[2], cube.size] {
            failures.push(format!("{}: getinfo -d says {nums:?}, read {cube:?}", case.name));
        }
        // oconv_cube on getbbox's box (printed to ~6 digits)
        args.insert(0, "-h".into());
        let bb = common::run_text(&bin, "getbbox", &args, &case.dir, &corpus).unwrap();
        let v: Vec<f64> = bb.split_whitespace().map(|w| w.parse().unwrap()).collect();
        assert_eq!(v.len(), 6, "{}: getbbox said {bb}", case.name);
        let c = oconv_cube([v[0], v[2], v[4]], [v[1], v[3], v[5]]);
        let tol = 1e-4 * cube.size;
        let ok = (c.size - cube.size).abs() <= tol && (0..3).all(|i| (c.org[i] - cube.org[i]).abs() <= tol);
        if !ok { failures.push(format!("{}: oconv_cube {c:?}, oconv {cube:?}", case.name)); }
    }
    let _ = std::fs::remove_dir_all(&tmp);
    assert!(failures.is_empty(), "failures:\n{}", failures.join("\n"));
}

/// With an exactly known bounding box, `oconv_cube` equals oconv's cube bit for bit.
#[test]
fn oconv_cube_exact() {
    let Some((corpus, bin)) = common::setup("oconv_cube_exact") else { return };
    let tmp = common::tmpdir("cube-exact");
    let spheres = [([0.123456789, -3.3, 7.77], 1.2345), ([1e3 / 7.0, 2.0 / 3.0, -5.5], 0.001), ([-1e-3, 4e4, 1.0 / 9.0], 17.0)];
    for (k, (c, r)) in spheres.iter().enumerate() {
        let f = tmp.join(format!("s{k}.rad"));
        std::fs::write(&f, format!("void plastic m 0 0 5 .5 .5 .5 0 0\nm sphere s 0 0 4 {:.17e} {:.17e} {:.17e} {:.17e}\n", c[0], c[1], c[2], r)).unwrap();
        let oct = tmp.join(format!("s{k}.oct"));
        assert!(common::run_to_file(&bin, "oconv", &[f.display().to_string()], &tmp, &corpus, &oct));
        // bbox.c: v[i] -= r; point; v[i] += 2r; point
        let min = c.map(|x| x - r);
        let max = c.map(|x| (x - r) + 2.0 * r);
        let got = oconv_cube(min, max);
        let want = read_octree(&oct).unwrap().cube;
        assert_eq!(got, want, "sphere {k}");
    }
    let _ = std::fs::remove_dir_all(&tmp);
}

/// The library's frozen instance octrees read, with consistent object counts.
#[test]
fn instance_octrees() {
    let Some((corpus, _bin)) = common::setup("instance_octrees") else { return };
    for f in ["rt_inst/porsche.octf", "radlib/tree.oct", "radlib/sapling.oct", "radlib/n.150.oct"] {
        let o = read_octree(&corpus.join(f)).unwrap_or_else(|e| panic!("{e}"));
        let objs = o.objects.as_ref().expect("frozen");
        assert_eq!(objs.len(), o.nobjects, "{f}");
        assert!(o.files.is_empty() && o.cube.size > 0.0, "{f}");
        assert!(objs.iter().any(|x| x.otype.is_geometry()), "{f}");
        eprintln!("{f}: {} objects, cube {:?}", objs.len(), o.cube);
    }
}

/// Alias forms (inherit, same/different modifier, chains) through `oconv -f`.
#[test]
fn aliases_match_oconv() {
    let Some((corpus, bin)) = common::setup("aliases_match_oconv") else { return };
    let tmp = common::tmpdir("alias");
    let rad = "\
void brightfunc pat 2 x y.cal 0 0
void plastic m 0 0 5 .5 .5 .5 0 0
pat plastic pm 0 0 5 .2 .3 .4 0 0
inherit alias a1 m
void alias a2 m
pat alias a3 m
inherit alias a4 a1
void alias a5 a1
pat alias a6 a3
inherit alias a7 pm
pat alias a8 pm
void alias a9 pm
a1 sphere s1 0 0 4 0 0 0 1
a6 sphere s2 0 0 4 1 0 0 1
a9 sphere s3 0 0 4 2 0 0 1
void mixfunc mx 4 a1 pm mx .
0 0
mx polygon p 0 0 9 0 0 0 1 0 0 0 1 0
";
    let f = tmp.join("a.rad");
    std::fs::write(&f, rad).unwrap();
    let oct = tmp.join("a.oct");
    assert!(common::run_to_file(&bin, "oconv", &["-f".into(), f.display().to_string()], &tmp, &corpus, &oct));
    let o = read_octree(&oct).unwrap_or_else(|e| panic!("{e}"));
    let s = load_scene(&[f.display().to_string()]).unwrap();
    let mut redefs = 0;
    compare(&s.objects, o.objects.as_ref().unwrap(), &mut redefs).unwrap();
    assert_eq!(redefs, 0);
    let _ = std::fs::remove_dir_all(&tmp);
}
