//! The corpus gate: `candela rtrace` (release binary, CPU backend) against the Radiance 6.0a
//! references of every case in `shared/corpus`, judged by `shared/tools/radcheck.py`, plus a
//! geometry check of first-hit distances (`rtrace -h -oL`) against the real Radiance.
//!
//! Expectations are in `corpus_expect.toml` next to this file: every (case, set, kind) is
//! `expect = "pass"` or `expect = "fail"` with `reason = "feature missing: ..."`, and
//! `ci = false` for the expensive ones (run only with `CANDELA_FULL_CORPUS=1`).
//! A listed failure is reported, an expected pass must pass (three retries: the mc sets are
//! stochastic), and an unexpected pass is reported as good news.
//!
//! Environment: `CANDELA_SHARED` (default `../shared` beside the checkout),
//! `CANDELA_RADIANCE_BIN` (folder with Radiance's `bin/` and `lib/`; default: the
//! pyradiance package), `CANDELA_FULL_CORPUS=1` (also the `ci = false` combinations),
//! `CANDELA_CORPUS_ONLY=case,case` (only these cases), `CANDELA_CORPUS_TIMEOUT` (seconds
//! per radcheck run, default 1800).
//!
//! Run with `cargo test --release -p candela --test corpus_rtrace` (the table is written
//! to the terminal even without `--nocapture`, and to `$CARGO_TARGET_TMPDIR/corpus_rtrace.txt`).

mod common;
use common::{candela, case_field, flag, say, strip_comment};
use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The two tests each use every core: run them one after the other.
static SERIAL: Mutex<()> = Mutex::new(());

/// Retries of a failed expected pass (see the measurement in `corpus_rtrace`).
const RETRIES: usize = 3;

const EXPECT_FILE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/corpus_expect.toml");



fn shared_dir() -> PathBuf {
    if let Ok(d) = std::env::var("CANDELA_SHARED") {
        return PathBuf::from(d);
    }
    let m = Path::new(env!("CARGO_MANIFEST_DIR"));
    for c in [m.join("../../../shared"), m.join("../../shared")] {
        if c.join("corpus").is_dir() {
            return c.canonicalize().unwrap_or(c);
        }
    }
    panic!(
        "shared/ not found: expected ../shared beside the checkout ({}); set CANDELA_SHARED",
        m.join("../../../shared").display()
    );
}

/// Radiance 6 (bin/ and lib/): `$CANDELA_RADIANCE_BIN`, else the pyradiance package.
fn radiance_dir() -> Option<PathBuf> {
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

/// PATH with Radiance's bin/ first: scenes run `!xform`, `!gensky`, `!genprism` ...
fn path_with_radiance(rad: Option<&Path>) -> String {
    let old = std::env::var("PATH").unwrap_or_default();
    match rad {
        Some(r) => format!("{}:{old}", r.join("bin").display()),
        None => old,
    }
}

struct Ran {
    code: Option<i32>,
    stdout: Vec<u8>,
    stderr: Vec<u8>,
    wall: f64,
    timed_out: bool,
}

/// Run a command with optional stdin, collecting its output, killing it after `limit`.
fn run_limited(mut cmd: Command, input: Option<Vec<u8>>, limit: Duration) -> Ran {
    cmd.stdin(if input.is_some() { Stdio::piped() } else { Stdio::null() })
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let t0 = Instant::now();
    let mut child = match cmd.spawn() {
        Ok(c) => c,
        Err(e) => {
            return Ran { code: None, stdout: vec![], stderr: format!("cannot start {cmd:?}: {e}").into_bytes(), wall: 0.0, timed_out: false }
        }
    };
    let feeder = input.map(|data| {
        let mut w = child.stdin.take().unwrap();
        std::thread::spawn(move || {
            let _ = w.write_all(&data);
        })
    });
    let mut so = child.stdout.take().unwrap();
    let mut se = child.stderr.take().unwrap();
    let ho = std::thread::spawn(move || {
        let mut v = Vec::new();
        let _ = so.read_to_end(&mut v);
        v
    });
    let he = std::thread::spawn(move || {
        let mut v = Vec::new();
        let _ = se.read_to_end(&mut v);
        v
    });
    let mut timed_out = false;
    let status = loop {
        match child.try_wait() {
            Ok(Some(s)) => break Some(s),
            Ok(None) if t0.elapsed() > limit => {
                timed_out = true;
                let _ = child.kill();
                break child.wait().ok();
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(20)),
            Err(_) => break None,
        }
    };
    let wall = t0.elapsed().as_secs_f64();
    if let Some(f) = feeder {
        let _ = f.join();
    }
    Ran { code: status.and_then(|s| s.code()), stdout: ho.join().unwrap_or_default(), stderr: he.join().unwrap_or_default(), wall, timed_out }
}

// ------------------------------------------------------------ tiny TOML subset

/// `[a.b.c]` tables of `key = "string" | true | false | number`, `#` comments: the subset
/// corpus_expect.toml uses (no TOML crate among the dev-dependencies).
fn parse_expect(text: &str) -> BTreeMap<String, BTreeMap<String, String>> {
    let mut out: BTreeMap<String, BTreeMap<String, String>> = BTreeMap::new();
    let mut cur: Option<String> = None;
    for (n, raw) in text.lines().enumerate() {
        let line = strip_comment(raw).trim().to_string();
        if line.is_empty() {
            continue;
        }
        if let Some(h) = line.strip_prefix('[') {
            let h = h.strip_suffix(']').unwrap_or_else(|| panic!("corpus_expect.toml:{}: bad table header", n + 1)).trim();
            assert!(!out.contains_key(h), "corpus_expect.toml:{}: table [{h}] given twice", n + 1);
            out.insert(h.to_string(), BTreeMap::new());
            cur = Some(h.to_string());
            continue;
        }
        let (k, v) = line.split_once('=').unwrap_or_else(|| panic!("corpus_expect.toml:{}: expected key = value", n + 1));
        let v = v.trim();
        let v = v.strip_prefix('"').and_then(|s| s.strip_suffix('"')).unwrap_or(v);
        let t = cur.as_ref().unwrap_or_else(|| panic!("corpus_expect.toml:{}: key outside a table", n + 1));
        out.get_mut(t).unwrap().insert(k.trim().to_string(), v.replace("\\\"", "\""));
    }
    out
}



fn unquote_list(v: &str) -> Vec<String> {
    v.trim_start_matches('[').trim_end_matches(']').split(',').map(|s| s.trim().trim_matches('"').to_string()).filter(|s| !s.is_empty()).collect()
}

fn cases(corpus: &Path) -> Vec<String> {
    let only: Option<Vec<String>> = std::env::var("CANDELA_CORPUS_ONLY").ok().map(|s| s.split(',').map(|x| x.trim().to_string()).collect());
    let mut v: Vec<String> = std::fs::read_dir(corpus)
        .unwrap_or_else(|e| panic!("{}: {e}", corpus.display()))
        .filter_map(|e| e.ok())
        .filter(|e| e.path().join("case.toml").is_file())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|c| only.as_ref().map(|o| o.contains(c)).unwrap_or(true))
        .collect();
    v.sort();
    v
}


// ------------------------------------------------------------ radcheck rtrace

struct Check {
    pass: bool,
    could_not_run: bool,
    bias: String,
    scatter: String,
    limit: String,
    wall: f64,
    note: String,
}

/// Pull `bias=+0.04% (limit 1.10%) scatter=0.33% vs radiance 0.26% (limit 0.93%)` apart.
fn parse_summary(line: &str) -> (String, String, String) {
    let grab = |key: &str| -> Option<String> {
        let i = line.find(key)? + key.len();
        Some(line[i..].split_whitespace().next()?.to_string())
    };
    let limits: Vec<String> = line.match_indices("(limit ").map(|(i, _)| line[i + 7..].split(')').next().unwrap_or("").to_string()).collect();
    let bias = grab("bias=").unwrap_or_else(|| "-".into());
    let scatter = match (grab("scatter="), grab("vs radiance ")) {
        (Some(s), Some(r)) => format!("{s} ({r})"),
        (Some(s), None) => s,
        _ => "-".into(),
    };
    let limit = if limits.len() >= 2 { format!("{} / {}", limits[0], limits[1]) } else { "-".into() };
    (bias, scatter, limit)
}

/// Whether the case's reference was rendered from a frozen octree (`oconv -f`).
///
/// Such a case is judged with candela reading that same frozen octree (`radcheck --scene oct`,
/// made by Radiance's oconv with the case's options), not the `.rad` files: a frozen octree
/// stores every real argument through `putflt`/`getflt` (31-bit mantissa), and a surface lying
/// exactly on a `fnoise3` lattice plane (office_classic's desk panels: woodpat.cal `-s .05`
/// puts the panel at pattern z = 1.0, `fnoise3` argument 0.025 = 50/2000, where its integer
/// truncation `(long)(2000*x)` flips between 49 and 50) then gets a different grain in
/// Radiance itself: 6.33 cd/m2 on office view ray 17 from the frozen octree, 6.81 from a
/// non-frozen one or the `.rad` files. Candela reproduces both exactly
/// (tests/patterns_vs_radiance.rs); comparing `.rad` input with a frozen-octree reference is
/// not like with like.
fn frozen_reference(shared: &Path, case: &str) -> bool {
    let toml = std::fs::read_to_string(shared.join("corpus").join(case).join("case.toml")).unwrap_or_default();
    case_field(&toml, "scene", "oconv_options")
        .map(|v| v.trim_matches('"').split_whitespace().any(|w| w == "-f"))
        .unwrap_or(false)
}

fn radcheck(shared: &Path, rad: Option<&Path>, case: &str, set: &str, kind: &str, limit: Duration) -> Check {
    radcheck_with(shared, rad, case, set, kind, limit, "-g-")
}

/// [`radcheck`] with candela's backend option `backend` (`-g-` CPU, `-g+` GPU).
fn radcheck_with(shared: &Path, rad: Option<&Path>, case: &str, set: &str, kind: &str, limit: Duration, backend: &str) -> Check {
    radcheck_env(shared, rad, case, set, kind, limit, backend, &[])
}

/// [`radcheck_with`] with environment variables for candela (e.g. `CANDELA_AMB=passes`).
#[allow(clippy::too_many_arguments)]
fn radcheck_env(shared: &Path, rad: Option<&Path>, case: &str, set: &str, kind: &str, limit: Duration, backend: &str, env: &[(&str, &str)]) -> Check {
    let mut cmd = Command::new("python3");
    cmd.envs(env.iter().copied());
    cmd.arg(shared.join("tools/radcheck.py"))
        .arg("rtrace")
        .arg(shared.join("corpus").join(case))
        .arg("--bin")
        .arg(format!("{} rtrace", candela()))
        .args(["--set", set, "--kind", kind, &format!("--opts={backend}")])
        .env("PATH", path_with_radiance(rad));
    if frozen_reference(shared, case) {
        cmd.args(["--scene", "oct"]);
    }
    let r = run_limited(cmd, None, limit);
    let out = String::from_utf8_lossy(&r.stdout);
    let last = out.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("").to_string();
    let err = String::from_utf8_lossy(&r.stderr);
    let (bias, scatter, lim) = parse_summary(&last);
    let mut note = String::new();
    if r.timed_out {
        note = format!("timed out after {:.0} s", limit.as_secs_f64());
    } else if r.code != Some(0) && !last.contains("bias=") {
        // not a statistical verdict (those are in the columns): the candidate's first
        // fatal/error line, else radcheck's own words
        note = err.lines().find(|l| l.contains("fatal") || l.contains("rror")).map(|l| l.trim().to_string())
            .unwrap_or_else(|| last.split(": FAIL: ").nth(1).unwrap_or(&last).to_string());
        if note.len() > 160 {
            let mut cut = 160;
            while !note.is_char_boundary(cut) { cut -= 1; }
            note.truncate(cut);
            note.push_str("...");
        }
    }
    Check { pass: r.code == Some(0), could_not_run: r.timed_out || !(r.code == Some(0) || r.code == Some(1)), bias, scatter, limit: lim, wall: r.wall, note }
}

#[test]
fn corpus_rtrace() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let shared = shared_dir();
    let corpus = shared.join("corpus");
    let rad = radiance_dir();
    let expect = parse_expect(&std::fs::read_to_string(EXPECT_FILE).expect("read corpus_expect.toml"));
    let full = flag("CANDELA_FULL_CORPUS");
    let limit = Duration::from_secs(std::env::var("CANDELA_CORPUS_TIMEOUT").ok().and_then(|s| s.parse().ok()).unwrap_or(1800));
    if rad.is_none() {
        say("corpus_rtrace: warning: Radiance (pyradiance) not found: scenes with !xform/!gensky lines will fail\n");
    }

    let mut table = String::new();
    let mut problems: Vec<String> = Vec::new();
    let mut known = 0;
    let mut good_news: Vec<String> = Vec::new();
    let mut skipped = 0;
    let mut passed = 0;
    let t_all = Instant::now();
    let header = format!("{:<15} {:<8} {:<4} {:>8} {:>16} {:>16} {:<6} {:>8}  {}\n", "case", "set", "kind", "bias", "scatter (rad.)", "limits b / s", "result", "wall s", "expected / note");
    table.push_str(&header);
    say(&format!("\ncorpus rtrace: candela {} vs Radiance 6.0a references in {}{}\n{header}", candela(), corpus.display(), if full { " (full corpus)" } else { "" }));
    let mut seen = std::collections::BTreeSet::new();
    for case in cases(&corpus) {
        for (set, kind, tag) in [("mc", "irr", "mc"), ("mc", "rad", "mc"), ("accurate", "irr", "acc"), ("accurate", "rad", "acc")] {
            if !corpus.join(&case).join("reference").join(format!("{kind}_{tag}_stats.txt")).exists() {
                continue;
            }
            let key = format!("{case}.{set}.{kind}");
            seen.insert(key.clone());
            let Some(e) = expect.get(&key) else {
                problems.push(format!("{key}: no entry in corpus_expect.toml (add [{key}] with expect = \"pass\" or \"fail\")"));
                continue;
            };
            let want_pass = match e.get("expect").map(String::as_str) {
                Some("pass") => true,
                Some("fail") => false,
                other => panic!("corpus_expect.toml [{key}]: expect must be \"pass\" or \"fail\", not {other:?}"),
            };
            let reason = e.get("reason").cloned().unwrap_or_default();
            if !want_pass && reason.is_empty() {
                problems.push(format!("{key}: expect = \"fail\" needs a reason"));
            }
            let in_ci = e.get("ci").map(|v| v != "false").unwrap_or(true);
            if !in_ci && !full {
                skipped += 1;
                let line = format!("{case:<15} {set:<8} {kind:<4} {:>8} {:>16} {:>16} {:<6} {:>8}  skipped: ci = false (CANDELA_FULL_CORPUS=1 runs it){}\n", "", "", "", "SKIP", "",
                    if want_pass { String::new() } else { format!("; expected fail: {reason}") });
                table.push_str(&line);
                say(&line);
                continue;
            }
            let mut c = radcheck(&shared, rad.as_deref(), &case, set, kind, limit);
            let mut retried = false;
            // the sets are Monte Carlo (and with the irradiance cache, thread order changes
            // the records): a test judged on 2-5 reference runs fails now and then by chance;
            // up to three retries, each reported. Measured at 5c09524 (session 9): rt_trans mc rad
            // fails radcheck's scatter limit in 4 of 30 candela runs and in 1 of 6 distinct
            // Radiance seeds (both 8-15% against a limit of 13.6%), so two retries failed CI
            // now and then by chance
            let mut tries = 0;
            let mut figures = vec![format!("{} {}", c.bias, c.scatter)];
            while want_pass && !c.pass && !c.could_not_run && tries < RETRIES {
                let again = radcheck(&shared, rad.as_deref(), &case, set, kind, limit);
                retried = true;
                tries += 1;
                figures.push(format!("{} {}", again.bias, again.scatter));
                if again.pass {
                    c = again;
                } else {
                    say(&format!("{key}: try {} failed too (bias {} scatter {})\n", tries + 1, again.bias, again.scatter));
                }
            }
            let result = if c.pass { "PASS" } else { "FAIL" };
            let verdict = match (want_pass, c.pass) {
                (true, true) if retried => "expected pass (passed on retry: flaky?)".to_string(),
                (true, true) => "expected pass".to_string(),
                (true, false) => {
                    problems.push(format!("{key}: expected to pass, failed{}: {}", if retried { " on every retry" } else { "" }, if c.note.is_empty() { format!("bias/scatter per try {} limits {}", figures.join(", "), c.limit) } else { c.note.clone() }));
                    format!("EXPECTED PASS: {}", c.note)
                }
                (false, false) => {
                    known += 1;
                    format!("known failure: {reason}{}", if c.note.is_empty() { String::new() } else { format!(" [{}]", c.note) })
                }
                (false, true) => {
                    good_news.push(key.clone());
                    format!("UNEXPECTED PASS (good news: set expect = \"pass\"); was: {reason}")
                }
            };
            if c.pass {
                passed += 1;
            }
            let line = format!("{case:<15} {set:<8} {kind:<4} {:>8} {:>16} {:>16} {result:<6} {:>8.1}  {verdict}\n", c.bias, c.scatter, c.limit, c.wall);
            table.push_str(&line);
            say(&line);
        }
    }
    for k in expect.keys() {
        if !k.starts_with("hits.") && !seen.contains(k) && std::env::var("CANDELA_CORPUS_ONLY").is_err() {
            problems.push(format!("corpus_expect.toml [{k}]: no such case/reference in the corpus"));
        }
    }
    let summary = format!(
        "corpus rtrace: {passed} passed, {known} known failures, {} unexpected passes, {skipped} skipped (ci = false), {} problems; {:.0} s\n",
        good_news.len(), problems.len(), t_all.elapsed().as_secs_f64());
    table.push_str(&summary);
    say(&summary);
    for g in &good_news {
        say(&format!("  good news: {g} passes now: change it to expect = \"pass\" in corpus_expect.toml\n"));
    }
    let _ = std::fs::write(Path::new(env!("CARGO_TARGET_TMPDIR")).join("corpus_rtrace.txt"), &table);
    assert!(problems.is_empty(), "corpus rtrace problems:\n  {}", problems.join("\n  "));
}

// ------------------------------------------------------------ hit distances

fn parse_floats(b: &[u8]) -> Vec<f64> {
    String::from_utf8_lossy(b).split_whitespace().filter_map(|w| w.parse().ok()).collect()
}

fn agree(a: f64, b: f64) -> bool {
    let miss = |x: f64| x >= 1e9;
    if miss(a) || miss(b) {
        return miss(a) && miss(b);
    }
    (a - b).abs() <= 1e-4 * a.abs().max(b.abs()).max(1e-6)
}

/// First-hit distances (`rtrace -h -oL`) of the view rays and of the sensors (as rays from
/// the sensor point along its normal) against real Radiance on the oconv'd octree.
#[test]
fn corpus_hit_distances() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let shared = shared_dir();
    let corpus = shared.join("corpus");
    let rad = radiance_dir().expect("Radiance 6 not found: pip install pyradiance, or set CANDELA_RADIANCE_BIN");
    let expect = parse_expect(&std::fs::read_to_string(EXPECT_FILE).expect("read corpus_expect.toml"));
    let path = path_with_radiance(Some(&rad));
    let tmp = Path::new(env!("CARGO_TARGET_TMPDIR")).join("corpus_hits");
    let _ = std::fs::create_dir_all(&tmp);
    let raypath = format!(".:{}", corpus.join("radlib").display());
    let limit = Duration::from_secs(600);

    let (mut total, mut agreeing) = (0usize, 0usize);
    let mut problems = Vec::new();
    let mut report = format!("\ncorpus hit distances (rtrace -h -oL, view rays + sensor rays), candela vs Radiance 6.0a:\n{:<15} {:>6} {:>8} {:>8} {:>7}  {}\n", "case", "rays", "agree", "misses", "wall s", "note");
    for case in cases(&corpus) {
        let dir = corpus.join(&case);
        let toml = std::fs::read_to_string(dir.join("case.toml")).unwrap();
        let files = unquote_list(&case_field(&toml, "scene", "files").expect("case.toml [scene] files"));
        let oconv_opts: Vec<String> = case_field(&toml, "scene", "oconv_options").map(|v| v.trim_matches('"').split_whitespace().map(String::from).collect()).unwrap_or_default();
        let mut rays = Vec::new();
        for key in ["radiance", "irradiance"] {
            let name = case_field(&toml, "sensors", key).map(|v| v.trim_matches('"').to_string()).unwrap_or_else(|| if key == "radiance" { "rays_view.txt".into() } else { "sensors_irr.pts".into() });
            rays.extend(std::fs::read(dir.join(&name)).unwrap_or_else(|e| panic!("{case}/{name}: {e}")));
            if !rays.ends_with(b"\n") {
                rays.push(b'\n');
            }
        }
        let nrays = String::from_utf8_lossy(&rays).lines().filter(|l| l.split_whitespace().count() >= 6).count();
        let want = expect.get(&format!("hits.{case}"));
        let want_fail = want.and_then(|e| e.get("expect")).map(|v| v == "fail").unwrap_or(false);
        let reason = want.and_then(|e| e.get("reason")).cloned().unwrap_or_default();

        let oct = tmp.join(format!("{case}.oct"));
        let mut oc = Command::new(rad.join("bin/oconv"));
        oc.args(&oconv_opts).args(&files).current_dir(&dir).env("RAYPATH", &raypath).env("PATH", &path);
        let r = run_limited(oc, None, limit);
        if r.code != Some(0) {
            problems.push(format!("{case}: oconv failed: {}", String::from_utf8_lossy(&r.stderr)));
            continue;
        }
        std::fs::write(&oct, &r.stdout).unwrap();

        let mut rc = Command::new(rad.join("bin/rtrace"));
        rc.args(["-h", "-oL"]).arg(&oct).current_dir(&dir).env("RAYPATH", &raypath).env("PATH", &path);
        let theirs = run_limited(rc, Some(rays.clone()), limit);
        let mut cc = Command::new(candela());
        cc.args(["rtrace", "-h", "-oL", "-g-"]).args(&files).current_dir(&dir).env("RAYPATH", &raypath).env("PATH", &path);
        let ours = run_limited(cc, Some(rays), limit);
        let _ = std::fs::remove_file(&oct);
        if theirs.code != Some(0) {
            problems.push(format!("{case}: Radiance rtrace failed: {}", String::from_utf8_lossy(&theirs.stderr)));
            continue;
        }
        let (a, b) = (parse_floats(&theirs.stdout), parse_floats(&ours.stdout));
        let note;
        if ours.code != Some(0) || b.len() != a.len() {
            let err = String::from_utf8_lossy(&ours.stderr);
            let msg = err.lines().find(|l| l.contains("fatal")).unwrap_or_else(|| err.lines().last().unwrap_or("")).trim().to_string();
            let msg = if ours.code == Some(0) { format!("{} distances for {} rays", b.len(), a.len()) } else { msg };
            if want_fail {
                note = format!("known failure: {reason} [{msg}]");
            } else {
                problems.push(format!("{case}: candela rtrace -oL: {msg}"));
                note = format!("FAILED: {msg}");
            }
            report.push_str(&format!("{case:<15} {nrays:>6} {:>8} {:>8} {:>7.2}  {note}\n", "-", "-", ours.wall));
            continue;
        }
        let ok = a.iter().zip(&b).filter(|(x, y)| agree(**x, **y)).count();
        let misses = a.iter().filter(|x| **x >= 1e9).count();
        let bad: Vec<String> = a.iter().zip(&b).enumerate().filter(|(_, (x, y))| !agree(**x, **y)).take(3).map(|(i, (x, y))| format!("ray {i}: radiance {x} candela {y}")).collect();
        note = if bad.is_empty() {
            if want_fail { format!("UNEXPECTED PASS (good news: drop [hits.{case}]); was: {reason}") } else { String::new() }
        } else {
            bad.join("; ")
        };
        if !want_fail {
            total += a.len();
            agreeing += ok;
        }
        report.push_str(&format!("{case:<15} {:>6} {:>8} {:>8} {:>7.2}  {note}\n", a.len(), ok, misses, ours.wall));
    }
    let frac = if total > 0 { agreeing as f64 / total as f64 } else { 1.0 };
    report.push_str(&format!("hit distances: {agreeing} of {total} agree to 1e-4 relative ({:.3}%; need >= 99.9%)\n", 100.0 * frac));
    say(&report);
    assert!(problems.is_empty(), "hit-distance problems:\n  {}", problems.join("\n  "));
    assert!(total > 0, "no rays compared");
    assert!(frac >= 0.999, "only {agreeing} of {total} hit distances agree with Radiance");
}

/// Issue 7's fidelity gate for the GPU's cache algorithm, run through its CPU twin
/// (`CANDELA_AMB=passes -g-`: the irradiance cache built in passes, level-0 queries in
/// doubling groups, the GPU's order and rules with the CPU tracing): radcheck's accurate
/// set (Radiance's own cache settings) against Radiance's cached references. CI runs
/// cornell_box, where resolving all sensors at once failed (Radiance's serial order puts
/// its cached answers +0.5% above the converged one) and tutorial_room; `CANDELA_FULL_PASSES=1`
/// every case but rt_mesh, whose accurate set is a known failure of the serial cache too
/// (`corpus_expect.toml`: one sensor inside a closed mesh; the twin failed it 3 times in a
/// row in CI). Three retries, as for the serial cache.
#[test]
fn corpus_rtrace_cache_in_passes() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let shared = shared_dir();
    let rad = radiance_dir();
    let limit = Duration::from_secs(std::env::var("CANDELA_CORPUS_TIMEOUT").ok().and_then(|s| s.parse().ok()).unwrap_or(1800));
    let mut cases = vec!["cornell_box", "tutorial_room"];
    if flag("CANDELA_FULL_PASSES") {
        cases = vec!["cornell_box", "tutorial_room", "room_jugs", "manhattan", "rt_inst", "rt_trans", "rt_mirror", "office_classic", "house_pool"];
    }
    let mut problems = Vec::new();
    say("\ncorpus rtrace, accurate set, cache in passes (CPU twin of the GPU's):\n");
    for case in cases {
        let run = || radcheck_env(&shared, rad.as_deref(), case, "accurate", "irr", limit, "-g-", &[("CANDELA_AMB", "passes")]);
        let mut c = run();
        let mut tries = 0;
        while !c.pass && !c.could_not_run && tries < RETRIES {
            say(&format!("{case} accurate irr (passes): failed (bias {} scatter {}), retrying\n", c.bias, c.scatter));
            c = run();
            tries += 1;
        }
        say(&format!("{case:<15} accurate irr  {:>8} {:>16} {:>16} {:<6} {:>8.1}  {}\n", c.bias, c.scatter, c.limit, if c.pass { "PASS" } else { "FAIL" }, c.wall, c.note));
        if !c.pass { problems.push(format!("{case} accurate irr (passes): {}", if c.note.is_empty() { format!("bias {} scatter {}", c.bias, c.scatter) } else { c.note.clone() })); }
    }
    assert!(problems.is_empty(), "cache in passes: {}", problems.join("; "));
}

/// The corpus gate on the GPU backend (`--opts=-g+`; lavapipe in CI): the same radcheck
/// verdict against Radiance's references. CI runs rt_mirror's radiance rays (antimatter,
/// mirrors with virtual sources, glass: one kernel compile of a few minutes on lavapipe);
/// `CANDELA_FULL_GPU_CORPUS=1` runs the mc sets of every case the GPU renders (hours on
/// lavapipe; CI's `CANDELA_FULL_GPU=1` is for the GPU crate's own tests of every case). Three retries, as
/// for the CPU. Without any Vulkan adapter the test says so and checks nothing.
#[test]
fn corpus_rtrace_gpu() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let shared = shared_dir();
    let rad = radiance_dir();
    let limit = Duration::from_secs(std::env::var("CANDELA_CORPUS_TIMEOUT").ok().and_then(|s| s.parse().ok()).unwrap_or(1800));
    let mut runs: Vec<(&str, &str, &str)> = vec![("rt_mirror", "mc", "rad")];
    if flag("CANDELA_FULL_GPU_CORPUS") {
        runs = Vec::new();
        for case in ["cornell_box", "tutorial_room", "room_jugs", "manhattan", "rt_mesh", "rt_inst", "rt_trans", "rt_mirror", "office_classic"] {
            runs.push((case, "mc", "irr"));
            runs.push((case, "mc", "rad"));
        }
    }
    let mut problems = Vec::new();
    say("\ncorpus rtrace on the GPU (-g+):\n");
    for (case, set, kind) in runs {
        let mut tries = 0;
        let mut c = radcheck_with(&shared, rad.as_deref(), case, set, kind, limit, "-g+");
        if c.note.contains("Vulkan adapter") || c.note.contains("no GPU") {
            say(&format!("corpus_rtrace_gpu: no GPU adapter, nothing checked ({})\n", c.note));
            return;
        }
        while !c.pass && !c.could_not_run && tries < RETRIES {
            say(&format!("{case} {set} {kind}: failed (bias {} scatter {}), retrying\n", c.bias, c.scatter));
            c = radcheck_with(&shared, rad.as_deref(), case, set, kind, limit, "-g+");
            tries += 1;
        }
        say(&format!("{case:<15} {set:<8} {kind:<4} {:>8} {:>16} {:>16} {:<6} {:>8.1}  {}\n", c.bias, c.scatter, c.limit, if c.pass { "PASS" } else { "FAIL" }, c.wall, c.note));
        if !c.pass { problems.push(format!("{case} {set} {kind}: {}", if c.note.is_empty() { format!("bias {} scatter {}", c.bias, c.scatter) } else { c.note.clone() })); }
    }
    assert!(problems.is_empty(), "GPU corpus gate: {}", problems.join("; "));
}
