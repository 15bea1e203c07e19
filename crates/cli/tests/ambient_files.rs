//! Ambient files (`-af`) against real Radiance 6: a file written by Radiance's
//! rtrace is loaded and reused by candela, a file written by candela is
//! decoded by `lookamb`/`getinfo` and reused by Radiance's rtrace, loaded
//! records feed `-aw` as in Radiance, and the errors and warnings are
//! Radiance's. Radiance is `$CANDELA_RADIANCE_BIN`, else the pyradiance
//! package's binaries, else `rtrace` on PATH; the scene is the corpus'
//! cornell_box (`shared/corpus`, or `$CANDELA_SHARED/corpus`). Each test is
//! skipped with a message when either is missing.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

const OPTS: &[&str] = &["-n", "1", "-h", "-I", "-ab", "2", "-aa", "0.1", "-ar", "64", "-ad", "512"];
const RECORD: u64 = 67;

struct Env {
    /// Directory of Radiance's binaries (None: on PATH).
    bin: Option<PathBuf>,
    raypath: Option<String>,
    case: PathBuf,
    dir: PathBuf,
}

fn radiance_bin() -> Option<Option<PathBuf>> {
    if let Ok(d) = std::env::var("CANDELA_RADIANCE_BIN") {
        let d = PathBuf::from(d);
        let b = if d.join("bin/rtrace").exists() { d.join("bin") } else { d };
        return b.join("rtrace").exists().then_some(Some(b));
    }
    if let Ok(out) = Command::new("python3").args(["-c", "import pyradiance,os;print(os.path.dirname(pyradiance.__file__))"]).output() {
        let d = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim());
        if out.status.success() && d.join("bin/rtrace").exists() && d.join("bin/lookamb").exists() {
            return Some(Some(d.join("bin")));
        }
    }
    let on_path = |c: &str| Command::new(c).arg("-version").stdout(Stdio::null()).stderr(Stdio::null()).status().is_ok();
    if on_path("rtrace") && on_path("oconv") && Command::new("lookamb").stdout(Stdio::null()).stderr(Stdio::null()).status().is_ok() {
        return Some(None);
    }
    None
}

fn setup(name: &str) -> Option<Env> {
    let Some(bin) = radiance_bin() else {
        eprintln!("SKIPPED {name}: Radiance (rtrace, oconv, lookamb, getinfo) not found");
        return None;
    };
    let m = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut shared: Vec<PathBuf> = std::env::var("CANDELA_SHARED").map(|s| vec![PathBuf::from(s)]).unwrap_or_default();
    shared.extend([m.join("../../../shared"), m.join("../../shared")]);
    let Some(case) = shared.iter().map(|s| s.join("corpus/cornell_box")).find(|c| c.join("cornell.rad").exists()) else {
        eprintln!("SKIPPED {name}: shared/corpus/cornell_box not found (set CANDELA_SHARED)");
        return None;
    };
    let raypath = bin.as_ref().and_then(|b| b.parent()).map(|p| p.join("lib")).filter(|l| l.is_dir())
        .map(|l| format!(".:{}", l.display()));
    let dir = std::env::temp_dir().join(format!("candela-ambfile-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(case.join("cornell.rad"), dir.join("cornell.rad")).unwrap();
    let env = Env { bin, raypath, case, dir };
    let oct = env.rad("oconv").arg("cornell.rad").output().unwrap();
    assert!(oct.status.success(), "oconv: {}", String::from_utf8_lossy(&oct.stderr));
    std::fs::write(env.dir.join("c.oct"), &oct.stdout).unwrap();
    Some(env)
}

impl Env {
    fn rad(&self, prog: &str) -> Command {
        let mut c = Command::new(self.bin.as_ref().map(|b| b.join(prog)).unwrap_or_else(|| prog.into()));
        c.current_dir(&self.dir);
        if let Some(rp) = &self.raypath { c.env("RAYPATH", rp); }
        c
    }
    fn candela(&self, prog: &str) -> Command {
        let mut c = Command::new(env!("CARGO_BIN_EXE_candela"));
        c.arg(prog).current_dir(&self.dir).env("CANDELA_STATS", "1").env_remove("CANDELA_AMB");
        c
    }
    fn sensors(&self) -> String { std::fs::read_to_string(self.case.join("sensors_irr.pts")).unwrap() }
    fn path(&self, f: &str) -> PathBuf { self.dir.join(f) }
    fn len(&self, f: &str) -> u64 { std::fs::metadata(self.path(f)).unwrap().len() }
    fn copy(&self, from: &str, to: &str) { std::fs::copy(self.path(from), self.path(to)).unwrap(); }
    /// `lookamb -h -d file`: one line of 21 numbers a record.
    fn lookamb(&self, f: &str) -> Vec<Vec<f64>> {
        let out = self.rad("lookamb").args(["-h", "-d", f]).output().unwrap();
        assert!(out.status.success(), "lookamb -d {f}: {}", String::from_utf8_lossy(&out.stderr));
        let recs = parse_records(&String::from_utf8_lossy(&out.stdout));
        assert!(!recs.is_empty(), "lookamb found no records in {f}");
        recs
    }
}

impl Drop for Env {
    fn drop(&mut self) { let _ = std::fs::remove_dir_all(&self.dir); }
}

fn parse_records(s: &str) -> Vec<Vec<f64>> {
    s.lines().filter(|l| !l.trim().is_empty()).map(|l| {
        let v: Vec<f64> = l.split_whitespace().map(|w| w.parse().unwrap_or_else(|_| panic!("bad number {w:?} in {l:?}"))).collect();
        assert_eq!(v.len(), 21, "record line {l:?}");
        v
    }).collect()
}

fn run(cmd: &mut Command, input: &str) -> Output {
    let mut ch = cmd.stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("spawn");
    // a program that fails at start-up may close its input unread
    let _ = ch.stdin.take().unwrap().write_all(input.as_bytes());
    ch.wait_with_output().unwrap()
}

fn ok(cmd: &mut Command, input: &str) -> Output {
    let out = run(cmd, input);
    assert!(out.status.success(), "{cmd:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    out
}

fn values(o: &Output) -> Vec<f64> { String::from_utf8_lossy(&o.stdout).split_whitespace().map(|w| w.parse().unwrap()).collect() }

/// candela's stats line: (records in the cache, loaded from the file, written to it).
fn stats(o: &Output) -> (usize, usize, usize) { let s = stats4(o); (s.0, s.1, s.2) }

/// As [`stats`], and the records other processes added to the file.
fn stats4(o: &Output) -> (usize, usize, usize, usize) {
    let e = String::from_utf8_lossy(&o.stderr);
    let l = e.lines().find(|l| l.contains("stats - ")).unwrap_or_else(|| panic!("no stats line in {e}"));
    let num = |after: &str, before: &str| -> usize {
        let s = &l[l.find(after).map(|i| i + after.len()).unwrap_or(0)..];
        s[..s.find(before).unwrap()].trim().parse().unwrap()
    };
    (num("stats - ", " ambient records"), num("sources, ", " records loaded"), num("loaded from and ", " written"),
        num("ambient file, ", " added there"))
}

fn max_rel_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs() / y.abs().max(1e-9)).fold(0.0, f64::max)
}

/// (1) Radiance's file is loaded whole and reused: candela computes
/// (almost) no new records and its values are close to Radiance's.
#[test]
fn radiance_file_is_reused_by_candela() {
    let Some(e) = setup("rad2cand") else { return };
    let pts = e.sensors();
    let rad = ok(e.rad("rtrace").args(OPTS).args(["-af", "rad.amb", "c.oct"]), &pts);
    let nrad = e.lookamb("rad.amb").len();
    // without the file candela makes thousands of records: reuse is not for free
    let fresh = ok(e.candela("rtrace").args(OPTS).arg("cornell.rad"), &pts);
    assert!(stats(&fresh).0 > 1000, "fresh run: {:?}", stats(&fresh));
    e.copy("rad.amb", "reuse.amb");
    let before = e.len("reuse.amb");
    let ours = ok(e.candela("rtrace").args(OPTS).args(["-af", "reuse.amb", "cornell.rad"]), &pts);
    let (total, loaded, written) = stats(&ours);
    assert_eq!(loaded, nrad, "every record of Radiance's file is loaded");
    assert_eq!(total, loaded + written);
    assert!(written * 100 <= nrad, "{written} new records for {nrad} loaded");
    assert_eq!(e.len("reuse.amb"), before + written as u64 * RECORD, "new records appended to the file");
    let d = max_rel_diff(&values(&ours), &values(&rad));
    assert!(d < 0.01, "candela with Radiance's cache differs from Radiance by {d}");
    // Radiance run again on its own file: both use exactly the same records
    // (neither makes new ones), so both give the same values
    e.copy("rad.amb", "again.amb");
    let rad2 = ok(e.rad("rtrace").args(OPTS).args(["-af", "again.amb", "c.oct"]), &pts);
    assert_eq!(e.len("again.amb"), before, "Radiance made new records on its own file");
    assert_eq!(written, 0);
    let d = max_rel_diff(&values(&ours), &values(&rad2));
    assert!(d < 1e-5, "same cache, different values: candela vs Radiance {d}");
}

/// (2) candela's file: `getinfo` shows its header, `lookamb -d` decodes the
/// records candela holds (CANDELA_AMBDUMP), Radiance's rtrace reuses them.
#[test]
fn candela_file_is_read_by_radiance() {
    let Some(e) = setup("cand2rad") else { return };
    let pts = e.sensors();
    let ours = ok(e.candela("rtrace").args(OPTS).args(["-af", "cand.amb", "cornell.rad"]).env("CANDELA_AMBDUMP", e.path("cand.dump")), &pts);
    let (total, loaded, written) = stats(&ours);
    assert_eq!((loaded, written), (0, total));
    let info = e.rad("getinfo").arg("cand.amb").output().unwrap();
    let info = String::from_utf8_lossy(&info.stdout);
    assert!(info.contains("rtrace -av 0 0 0 -aw 0 -ab 2 -aa 0.1 -ad 512 -as 512 -ar 64 -dr 2 "), "{info}");
    assert!(info.contains("FORMAT=Radiance_ambval") && info.contains("NCOMP=3"), "{info}");
    let look = e.lookamb("cand.amb");
    let dump = parse_records(&std::fs::read_to_string(e.path("cand.dump")).unwrap());
    assert_eq!(look.len(), total);
    assert_eq!(dump.len(), total);
    // -n 1: the file holds the records in the order they were made
    for (k, (l, d)) in look.iter().zip(&dump).enumerate() {
        let near = |i: usize, tol: f64| (l[i] - d[i]).abs() <= tol * d[i].abs().max(1.0);
        for i in 0..3 { assert!(near(i, 2e-6), "record {k} position: lookamb {l:?} candela {d:?}"); }
        for i in 3..9 { assert!(near(i, 2e-4), "record {k} directions: lookamb {l:?} candela {d:?}"); }
        assert_eq!(l[9], d[9], "record {k} level");
        for i in [10, 11, 12, 16, 17, 18, 19] { assert!(near(i, 2e-6), "record {k} field {i}: lookamb {l:?} candela {d:?}"); }
        for i in 13..16 { assert!((l[i] - d[i]).abs() <= d[i].abs() / 100.0 + 1e-30, "record {k} value: lookamb {l:?} candela {d:?}"); }
        assert_eq!(l[20], d[20], "record {k} corral");
    }
    e.copy("cand.amb", "cand2.amb");
    let rad = ok(e.rad("rtrace").args(OPTS).args(["-af", "cand2.amb", "c.oct"]), &pts);
    let grown = (e.len("cand2.amb") - e.len("cand.amb")) / RECORD;
    assert!(grown as usize * 100 <= total, "Radiance made {grown} new records beside candela's {total}");
    let d = max_rel_diff(&values(&rad), &values(&ours));
    assert!(d < 0.01, "Radiance with candela's cache differs from candela by {d}");
    // candela run again on its file: the same records on both sides, the same values
    e.copy("cand.amb", "cand3.amb");
    let ours2 = ok(e.candela("rtrace").args(OPTS).args(["-af", "cand3.amb", "cornell.rad"]), &pts);
    assert_eq!(stats(&ours2), (total, total, 0));
    assert_eq!(grown, 0, "Radiance made new records on candela's file");
    let d = max_rel_diff(&values(&ours2), &values(&rad));
    assert!(d < 1e-5, "same cache, different values: candela vs Radiance {d}");
    // a second candela run appends to its own file
    let more = "0.1 0.2 -0.3 0 0 1\n-0.2 0.35 0.1 1 0 0\n0.3 -0.3 0.49 0 0 -1\n";
    let again = ok(e.candela("rtrace").args(OPTS).args(["-af", "cand.amb", "cornell.rad"]), more);
    let (_, loaded2, written2) = stats(&again);
    assert_eq!(loaded2, total);
    assert!(written2 > 0, "new points need new records");
    assert_eq!(e.lookamb("cand.amb").len(), total + written2);
}

/// Records loaded from a file are in `-aw`'s average as in Radiance: with
/// `-ab 0` the ambient term is the average of -av and the file's values.
#[test]
fn loaded_records_feed_aw() {
    let Some(e) = setup("aw") else { return };
    let pts = e.sensors();
    ok(e.rad("rtrace").args(OPTS).args(["-af", "rad.amb", "c.oct"]), &pts);
    e.copy("rad.amb", "w.amb");
    let o = ["-n", "1", "-h", "-I", "-ab", "0", "-aw", "10", "-av", "0.2", "0.2", "0.2", "-dj", "0"];
    let rad = ok(e.rad("rtrace").args(o).args(["-af", "rad.amb", "c.oct"]), &pts);
    let ours = ok(e.candela("rtrace").args(o).args(["-af", "w.amb", "cornell.rad"]), &pts);
    let plain = ok(e.candela("rtrace").args(o).arg("cornell.rad"), &pts);
    let d = max_rel_diff(&values(&ours), &values(&rad));
    assert!(d < 1e-4, "-aw with a loaded file: candela differs from Radiance by {d}");
    assert!(max_rel_diff(&values(&plain), &values(&rad)) > 0.01, "the file's records must change the -aw average");
    assert_eq!(std::fs::read(e.path("w.amb")).unwrap(), std::fs::read(e.path("rad.amb")).unwrap(), "-ab 0 adds nothing");
}

/// Opening errors and warnings are Radiance's, with its exit statuses.
#[test]
fn errors_and_warnings_as_radiance() {
    let Some(e) = setup("errors") else { return };
    let ray = "0 0 -0.45 0 0 1\n";
    let o = ["-n", "1", "-h", "-I", "-ab", "1"];
    let both = |af: &str, extra: &[&str], prep: &dyn Fn(&str)| -> (Output, Output) {
        prep("r_");
        let r = run(e.rad("rtrace").args(o).args(extra).args(["-af", &af.replace('@', "r_"), "c.oct"]), ray);
        prep("c_");
        let c = run(e.candela("rtrace").args(o).args(extra).args(["-af", &af.replace('@', "c_"), "cornell.rad"]), ray);
        (r, c)
    };
    let msg = |o: &Output| String::from_utf8_lossy(&o.stderr).lines().filter(|l| !l.contains("stats - ")).map(|l| l.replace("r_", "@").replace("c_", "@")).collect::<Vec<_>>();
    // a file that cannot be created
    let (r, c) = both("/nonexistent-dir/@x.amb", &[], &|_| {});
    assert_eq!(r.status.code(), Some(2));
    assert_eq!(c.status.code(), r.status.code());
    assert_eq!(msg(&c), msg(&r));
    assert!(msg(&c)[0].contains("cannot open ambient file"), "{:?}", msg(&c));
    // not an ambient file
    let (r, c) = both("@bad.amb", &[], &|p| std::fs::write(e.path(&format!("{p}bad.amb")), "junk\n").unwrap());
    assert_eq!(r.status.code(), Some(1));
    assert_eq!(c.status.code(), r.status.code());
    assert_eq!(msg(&c), msg(&r));
    // a picture is not an ambient file either (wrong FORMAT)
    let (r, c) = both("@pic.amb", &[], &|p| std::fs::write(e.path(&format!("{p}pic.amb")), "#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 1 +X 1\n\0\0\0\0").unwrap());
    assert_eq!(c.status.code(), Some(1));
    assert_eq!(msg(&c), msg(&r));
    // -aa 0: not opened, a warning
    let (r, c) = both("@zero.amb", &["-aa", "0"], &|_| {});
    assert!(r.status.success() && c.status.success());
    assert_eq!(msg(&c), msg(&r));
    assert!(!e.path("c_zero.amb").exists() && !e.path("r_zero.amb").exists());
    // a cut-off last record: the loaded part is kept, the rest cut off, with a warning
    ok(e.rad("rtrace").args(OPTS).args(["-af", "src.amb", "c.oct"]), "0 0 -0.45 0 0 1\n0.2 0.2 -0.45 0 0 1\n");
    let full = e.len("src.amb");
    let cut = |p: &str| {
        let f = e.path(&format!("{p}cut.amb"));
        std::fs::copy(e.path("src.amb"), &f).unwrap();
        std::fs::OpenOptions::new().write(true).open(&f).unwrap().set_len(full - 30).unwrap();
    };
    let (r, c) = both("@cut.amb", &["-ab", "0"], &cut);
    assert!(r.status.success() && c.status.success());
    assert_eq!(msg(&c), msg(&r));
    assert!(msg(&c).iter().any(|l| l.contains("ignoring last")), "{:?}", msg(&c));
    assert_eq!(e.len("c_cut.amb"), e.len("r_cut.amb"));
    assert_eq!(e.len("c_cut.amb"), full - RECORD);
}

/// rpict writes and reads ambient files too.
#[test]
fn rpict_ambient_file() {
    let Some(e) = setup("rpict") else { return };
    std::fs::copy(e.case.join("cornell.vf"), e.path("cornell.vf")).unwrap();
    let pic = e.candela("rpict").args(["-x", "32", "-y", "32", "-ab", "1", "-af", "p.amb", "-vf", "cornell.vf", "cornell.rad"]).output().unwrap();
    assert!(pic.status.success(), "{}", String::from_utf8_lossy(&pic.stderr));
    let info = e.rad("getinfo").arg("p.amb").output().unwrap();
    let info = String::from_utf8_lossy(&info.stdout);
    assert!(info.contains("rpict -av 0 0 0 -aw 0 -ab 1 -aa 0.2 -ad 512 -as 128 -ar 64 -dr 1 -ds 0.25"), "{info}");
    let n = e.lookamb("p.amb").len();
    // rtrace with rpict's settings finds them all and reuses them
    let o = ["-n", "1", "-h", "-I", "-ab", "1", "-aa", "0.2", "-ad", "512", "-as", "128", "-ar", "64"];
    let rt = ok(e.candela("rtrace").args(o).args(["-af", "p.amb", "cornell.rad"]), "0 0 -0.45 0 0 1\n");
    assert_eq!(stats(&rt).1, n);
    // a second rpict run loads the file and adds few records (the same view)
    let before = e.len("p.amb");
    let pic2 = e.candela("rpict").args(["-x", "32", "-y", "32", "-ab", "1", "-af", "p.amb", "-vf", "cornell.vf", "cornell.rad"]).output().unwrap();
    assert!(pic2.status.success());
    let added = ((e.len("p.amb") - before) / RECORD) as usize;
    assert!(added * 10 <= n, "{added} records added to {n}");
}

/// Two candela processes and Radiance's rtrace share one file at the same
/// time: under the file locks no record is lost or torn, and each candela
/// process sees records the others made.
#[test]
fn processes_share_one_file() {
    let Some(e) = setup("shared") else { return };
    let pts = e.sensors();
    // more points than the corpus gives, two different halves
    let mut a = String::new();
    let mut b = String::new();
    for k in 0..6 {
        for (i, l) in pts.lines().enumerate() {
            let v: Vec<f64> = l.split_whitespace().map(|w| w.parse().unwrap()).collect();
            let x = v[0] + 0.017 * k as f64;
            let line = format!("{x} {} {} {} {} {}\n", v[1], v[2], v[3], v[4], v[5]);
            if i % 2 == 0 { a.push_str(&line) } else { b.push_str(&line) }
        }
    }
    let spawn = |mut c: Command, input: String| std::thread::spawn(move || run(&mut c, &input));
    let mut ca = e.candela("rtrace");
    ca.args(OPTS).args(["-af", "sh.amb", "cornell.rad"]);
    let ta = spawn(ca, a);
    std::thread::sleep(std::time::Duration::from_millis(300));
    let mut cb = e.candela("rtrace");
    cb.args(OPTS).args(["-af", "sh.amb", "cornell.rad"]);
    let tb = spawn(cb, b);
    let mut cr = e.rad("rtrace");
    cr.args(OPTS).args(["-af", "sh.amb", "c.oct"]);
    let tr = spawn(cr, pts.clone());
    let (oa, ob, or) = (ta.join().unwrap(), tb.join().unwrap(), tr.join().unwrap());
    for o in [&oa, &ob, &or] { assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr)); }
    let (sa, sb) = (stats4(&oa), stats4(&ob));
    let n = e.lookamb("sh.amb").len();
    let check = ok(e.candela("rtrace").args(["-h", "-I", "-ab", "0", "-af", "sh.amb", "cornell.rad"]), "0 0 -0.45 0 0 1\n");
    assert!(!String::from_utf8_lossy(&check.stderr).contains("warning"), "{}", String::from_utf8_lossy(&check.stderr));
    assert_eq!(stats(&check).1, n, "every record whole and loaded");
    assert!(n > sa.2 + sb.2, "{n} records: candela wrote {} and {}, Radiance some more", sa.2, sb.2);
    assert!(sa.1 + sa.3 > 0 && sb.1 + sb.3 > 0, "each candela process saw others' records: {sa:?} {sb:?}");
}
