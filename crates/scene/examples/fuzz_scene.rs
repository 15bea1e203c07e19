//! Mutation fuzzer for the scene readers, on stable Rust (no cargo-fuzz).
//!
//! `cargo run -p candela-scene --release --example fuzz_scene -- SECONDS [--seed N] [--out DIR] [--selftest]`
//! (`--selftest` plants a panic in the `.rad` target to check the harness reports it)
//!
//! Seeds: the corpus `.rad` files (with every `!` replaced so that no shell
//! command is ever run), octrees made by `oconv` (frozen and not) when it is on
//! `PATH` or in pyradiance, the corpus's instance octrees, `woman.rtm` and a small
//! `obj2mesh` mesh. Mutations: bit flips, interesting bytes, truncation,
//! splices, chunk duplication/deletion, huge or negative counts, word-level
//! edits for text. Targets: `Parser::parse_bytes`, `read_octree`/`read_mesh`
//! (through temp files) and their in-memory forms, `Xform::parse`. A panic is
//! caught with `catch_unwind`, its input saved under `--out` (default
//! `fuzz-out/` in the current folder), and reported; so are inputs that take
//! over a second.

use candela_scene::mesh::{read_mesh, read_mesh_bytes};
use candela_scene::octree::{read_octree, read_octree_bytes};
use candela_scene::parse::Parser;
use candela_scene::Xform;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// xorshift64* generator (deterministic for a seed).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize { if n == 0 { 0 } else { (self.next() % n as u64) as usize } }
    fn chance(&mut self, p: u32) -> bool { self.below(1000) < p as usize }
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Kind { Rad, Octree, Mesh }

struct Seed { kind: Kind, name: String, data: Vec<u8> }

fn corpus_dir() -> Option<PathBuf> {
    if let Ok(p) = std::env::var("CANDELA_CORPUS") { return Some(PathBuf::from(p)); }
    let m = Path::new(env!("CARGO_MANIFEST_DIR"));
    [m.join("../../shared/corpus"), m.join("../../../shared/corpus"), PathBuf::from("/work/shared/corpus")]
        .into_iter().find(|p| p.join("README.md").is_file())
}

fn radiance_bin() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("PATH") {
        if let Some(d) = std::env::split_paths(&p).find(|d| d.join("oconv").is_file()) { return Some(d); }
    }
    let out = Command::new("python3").args(["-c", "import pyradiance,os;print(os.path.dirname(pyradiance.__file__))"])
        .stderr(Stdio::null()).output().ok()?;
    let d = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim()).join("bin");
    d.join("oconv").is_file().then_some(d)
}

/// Replace `!` so that the parser never runs a shell command.
fn defuse(mut b: Vec<u8>) -> Vec<u8> {
    for c in &mut b { if *c == b'!' { *c = b'#'; } }
    b
}

fn collect_rad(dir: &Path, out: &mut Vec<Seed>, depth: usize) {
    let Ok(rd) = std::fs::read_dir(dir) else { return };
    let mut entries: Vec<_> = rd.flatten().map(|e| e.path()).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() && depth < 3 { collect_rad(&p, out, depth + 1); continue; }
        let ext = p.extension().and_then(|e| e.to_str()).unwrap_or("");
        if !matches!(ext, "rad" | "mat" | "b90" | "norm") { continue; }
        let Ok(d) = std::fs::read(&p) else { continue };
        // keep the seeds small: big files are cut to their first 64 KiB
        let d = if d.len() > 65536 { d[..65536].to_vec() } else { d };
        out.push(Seed { kind: Kind::Rad, name: p.display().to_string(), data: defuse(d) });
    }
}

fn make_seeds(tmp: &Path) -> Vec<Seed> {
    let mut seeds = Vec::new();
    let Some(corpus) = corpus_dir() else {
        eprintln!("corpus not found (set CANDELA_CORPUS); using built-in seeds only");
        seeds.push(Seed { kind: Kind::Rad, name: "builtin".into(), data: b"void plastic m 0 0 5 .5 .5 .5 0 0\nm sphere s 0 0 4 0 0 0 1\ninherit alias a m\n".to_vec() });
        return seeds;
    };
    collect_rad(&corpus, &mut seeds, 0);
    for f in ["rt_inst/porsche.octf", "radlib/n.150.oct", "radlib/sapling.oct", "radlib/tree.oct"] {
        if let Ok(d) = std::fs::read(corpus.join(f)) { seeds.push(Seed { kind: Kind::Octree, name: f.into(), data: d }); }
    }
    if let Ok(d) = std::fs::read(corpus.join("rt_mesh/woman.rtm")) {
        seeds.push(Seed { kind: Kind::Mesh, name: "woman.rtm".into(), data: d });
    }
    if let Some(bin) = radiance_bin() {
        let raypath = format!(".:{}", corpus.join("radlib").display());
        for (case, files) in [("cornell_box", "cornell.rad"), ("rt_mirror", "basic.mat diorama_walls.rad closed_end.rad front_cap.rad glass_pane.rad antimatter_portal.rad bubble_in_cube.rad mirror.rad sky_gensky.rad"),
                              ("tutorial_room", "sky_gendaylit.rad materials.rad room.rad objects/Glazing.rad"), ("rt_inst", "basic.mat porsches.rad")] {
            for frozen in [false, true] {
                let mut c = Command::new(bin.join("oconv"));
                if frozen { c.arg("-f"); }
                let Ok(out) = c.args(files.split_whitespace()).current_dir(corpus.join(case)).env("RAYPATH", &raypath)
                    .env("PATH", format!("{}:{}", bin.display(), std::env::var("PATH").unwrap_or_default()))
                    .stderr(Stdio::null()).output() else { continue };
                if out.status.success() && !out.stdout.is_empty() {
                    seeds.push(Seed { kind: Kind::Octree, name: format!("{case}{}.oct", if frozen { ".f" } else { "" }), data: out.stdout });
                }
            }
        }
        let obj = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 .5\nvn 0 0 1\nvn .6 0 .8\nvt 0 0\nvt 1 0\nvt 1 1\nvt .2 .7\nusemtl a\nf 1/1/1 2/2/2 3/3/1\nusemtl b\nf 1/1/1 3/3/2 4/4/2\nf 1 2 4\n";
        let _ = std::fs::write(tmp.join("s.obj"), obj);
        let _ = std::fs::write(tmp.join("s.mat"), "void plastic a 0 0 5 .5 .5 .5 0 0\nvoid brightfunc p 2 x y.cal 0 0\np alias b a\n");
        let ok = Command::new(bin.join("obj2mesh")).args(["-a", "s.mat", "s.obj", "s.rtm"]).current_dir(tmp)
            .stderr(Stdio::null()).status().is_ok_and(|s| s.success());
        if ok {
            if let Ok(d) = std::fs::read(tmp.join("s.rtm")) { seeds.push(Seed { kind: Kind::Mesh, name: "small.rtm".into(), data: d }); }
        }
    } else {
        eprintln!("oconv not found: octree seeds are the corpus's instance octrees only");
    }
    seeds
}

const INTERESTING32: [u32; 8] = [0, 1, 0x7f, 0x80, 0xffff, 0x7fff_ffff, 0x8000_0000, 0xffff_ffff];

fn mutate(rng: &mut Rng, d: &mut Vec<u8>, seeds: &[Seed], kind: Kind) {
    let n_mut = 1 + rng.below(4);
    for _ in 0..n_mut {
        if d.is_empty() { d.push(rng.next() as u8); continue; }
        // half the time aim at the first 2 KiB (headers, counts, type tables)
        let pos = |rng: &mut Rng, len: usize| if rng.chance(500) { rng.below(len.min(2048)) } else { rng.below(len) };
        match rng.below(if kind == Kind::Rad { 11 } else { 9 }) {
            0 => { let p = pos(rng, d.len()); d[p] ^= 1 << rng.below(8); }
            1 => { let p = pos(rng, d.len()); d[p] = [0u8, 0xff, 0x7f, 0x80, 1, 2][rng.below(6)]; }
            2 => { let p = pos(rng, d.len()); d[p] = rng.next() as u8; }
            3 => { let l = rng.below(d.len()); d.truncate(l); }
            4 => {
                // big-endian interesting 1/2/4-byte value
                let v = INTERESTING32[rng.below(INTERESTING32.len())];
                let w = [1usize, 2, 4][rng.below(3)];
                let p = pos(rng, d.len());
                let bytes = v.to_be_bytes();
                for k in 0..w { if p + k < d.len() { d[p + k] = bytes[4 - w + k]; } }
            }
            5 => {
                // splice in a chunk of another seed of the same kind
                let same: Vec<&Seed> = seeds.iter().filter(|s| s.kind == kind).collect();
                let s = &same[rng.below(same.len())].data;
                if !s.is_empty() {
                    let a = rng.below(s.len());
                    let b = (a + 1 + rng.below(4096)).min(s.len());
                    let p = pos(rng, d.len());
                    let tail = d.split_off(p);
                    d.extend_from_slice(&s[a..b]);
                    if rng.chance(500) { d.extend_from_slice(&tail); }
                }
            }
            6 => {
                // duplicate a chunk
                let a = pos(rng, d.len());
                let b = (a + 1 + rng.below(512)).min(d.len());
                let chunk = d[a..b].to_vec();
                let p = rng.below(d.len());
                d.splice(p..p, chunk);
            }
            7 => {
                // delete a chunk
                let a = pos(rng, d.len());
                let b = (a + 1 + rng.below(512)).min(d.len());
                d.drain(a..b);
            }
            8 => { let p = pos(rng, d.len()); d.insert(p, rng.next() as u8); }
            9 | 10 => {
                // text: replace a word with something nasty
                let words: Vec<usize> = (0..d.len()).filter(|&i| !d[i].is_ascii_whitespace() && (i == 0 || d[i - 1].is_ascii_whitespace())).collect();
                if words.is_empty() { continue; }
                let s = words[rng.below(words.len())];
                let e = (s..d.len()).find(|&i| d[i].is_ascii_whitespace()).unwrap_or(d.len());
                let nasty: [&[u8]; 16] = [b"999999999999", b"-1", b"268435456", b"1e308", b"-1e-320", b"nan", b"inf", b"0",
                    b"\"", b"'", b"void", b"inherit", b"alias", b"", b"4294967297", b"1e99999"];
                let r = nasty[rng.below(nasty.len())].to_vec();
                d.splice(s..e, r);
            }
            _ => unreachable!(),
        }
    }
    if kind == Kind::Rad {
        for c in d.iter_mut() { if *c == b'!' { *c = b'#'; } }
    }
}

fn xform_words(rng: &mut Rng) -> Vec<String> {
    const W: [&str; 24] = ["-t", "-rx", "-ry", "-rz", "-s", "-mx", "-my", "-mz", "-i", "-a", "1", "0", "-2.5", "1e300", "1e-300",
        "3", "1000000", "-1", "x", "-", "-t1", "90", "1e", ".5"];
    (0..rng.below(12)).map(|_| W[rng.below(W.len())].to_string()).collect()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let secs: f64 = args.first().and_then(|s| s.parse().ok()).unwrap_or(60.0);
    let mut seed: u64 = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(1) | 1;
    let mut out_dir = PathBuf::from("fuzz-out");
    let mut selftest = false;
    let mut i = 1;
    while i < args.len() {
        match args[i].as_str() {
            "--seed" => { seed = args.get(i + 1).and_then(|s| s.parse().ok()).unwrap_or(seed); i += 1; }
            "--selftest" => selftest = true,
            "--out" => { if let Some(d) = args.get(i + 1) { out_dir = PathBuf::from(d); } i += 1; }
            _ => {}
        }
        i += 1;
    }
    let tmp = std::env::temp_dir().join(format!("candela-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).expect("temp dir");
    let seeds = make_seeds(&tmp);
    let count = |k: Kind| seeds.iter().filter(|s| s.kind == k).count();
    eprintln!("fuzz_scene: {secs} s, seed {seed}, {} .rad / {} octree / {} mesh seeds", count(Kind::Rad), count(Kind::Octree), count(Kind::Mesh));

    // quiet panic hook: remember the message, print nothing
    let last_panic: Arc<Mutex<String>> = Arc::new(Mutex::new(String::new()));
    {
        let lp = last_panic.clone();
        std::panic::set_hook(Box::new(move |info| {
            let loc = info.location().map(|l| format!("{}:{}", l.file(), l.line())).unwrap_or_default();
            let msg = info.payload().downcast_ref::<&str>().map(|s| s.to_string())
                .or_else(|| info.payload().downcast_ref::<String>().cloned()).unwrap_or_default();
            *lp.lock().unwrap() = format!("{msg} at {loc}");
        }));
    }

    let mut rng = Rng(seed);
    let start = Instant::now();
    let deadline = Duration::from_secs_f64(secs);
    let (mut runs, mut oks, mut errs) = ([0u64; 4], [0u64; 4], [0u64; 4]);
    let mut findings: Vec<String> = Vec::new();
    let mut seen = std::collections::HashSet::new();
    let mut slow = 0;
    let mut last_report = Instant::now();
    let dir = tmp.clone();
    while start.elapsed() < deadline {
        let which = rng.below(20);
        let t0 = Instant::now();
        let (slot, result, input, label): (usize, std::thread::Result<bool>, Vec<u8>, String) = if which == 0 {
            let w = xform_words(&mut rng);
            let label = format!("xform {}", w.join(" "));
            let r = catch_unwind(|| {
                let refs: Vec<&str> = w.iter().map(|s| s.as_str()).collect();
                let a = Xform::parse(&refs).is_ok();
                let _ = Xform::parse_inverse(&refs);
                a
            });
            (3, r, w.join(" ").into_bytes(), label)
        } else {
            let kind = match which % 3 { 0 => Kind::Rad, 1 => Kind::Octree, _ => Kind::Mesh };
            let pool: Vec<&Seed> = seeds.iter().filter(|s| s.kind == kind).collect();
            if pool.is_empty() { continue; }
            let s = pool[rng.below(pool.len())];
            let mut d = s.data.clone();
            mutate(&mut rng, &mut d, &seeds, kind);
            let via_file = rng.chance(125);
            let label = format!("{:?} from {}{}", kind, s.name, if via_file { " (file)" } else { "" });
            let dd = &d;
            let dir = &dir;
            let r = catch_unwind(AssertUnwindSafe(|| match kind {
                Kind::Rad => {
                    // --selftest: a planted bug, to show that panics are caught and reported
                    assert!(!(selftest && dd.len().is_multiple_of(97)), "planted self-test panic");
                    let mut p = Parser::new(dir);
                    p.parse_bytes(dd, "fuzz.rad", dir).is_ok()
                }
                Kind::Octree if via_file => {
                    let f = dir.join("fuzz.oct");
                    std::fs::write(&f, dd).is_ok() && read_octree(&f).is_ok()
                }
                Kind::Octree => read_octree_bytes(dd, "fuzz.oct").is_ok(),
                Kind::Mesh if via_file => {
                    let f = dir.join("fuzz.rtm");
                    std::fs::write(&f, dd).is_ok() && read_mesh(&f).is_ok()
                }
                Kind::Mesh => read_mesh_bytes(dd, "fuzz.rtm").is_ok(),
            }));
            (kind as usize, r, d, label)
        };
        let took = t0.elapsed();
        runs[slot] += 1;
        if took > Duration::from_secs(1) && slow < 5 {
            slow += 1;
            let _ = std::fs::create_dir_all(&out_dir);
            let f = out_dir.join(format!("slow-{slow}.bin"));
            let _ = std::fs::write(&f, &input);
            let line = format!("SLOW {:.1} s [{label}] input saved to {}", took.as_secs_f64(), f.display());
            eprintln!("{line}");
            findings.push(line);
        }
        match result {
            Ok(true) => oks[slot] += 1,
            Ok(false) => errs[slot] += 1,
            Err(_) => {
                let msg = last_panic.lock().unwrap().clone();
                let key = msg.split(" at ").nth(1).unwrap_or(&msg).to_string();
                if seen.insert(key.clone()) {
                    let _ = std::fs::create_dir_all(&out_dir);
                    let f = out_dir.join(format!("panic-{}.bin", seen.len()));
                    let _ = std::fs::write(&f, &input);
                    let line = format!("PANIC {msg} [{label}] input saved to {}", f.display());
                    eprintln!("{line}");
                    findings.push(line);
                }
            }
        }
        if last_report.elapsed() > Duration::from_secs(30) {
            eprintln!("  {:.0} s: {} runs", start.elapsed().as_secs_f64(), runs.iter().sum::<u64>());
            last_report = Instant::now();
        }
    }
    let _ = std::fs::remove_dir_all(&tmp);
    let names = ["rad", "octree", "mesh", "xform"];
    println!("fuzz_scene: {:.1} s, seed {seed}", start.elapsed().as_secs_f64());
    for k in 0..4 {
        println!("  {:7} {:9} runs: {:9} accepted, {:9} rejected with an error", names[k], runs[k], oks[k], errs[k]);
    }
    if findings.is_empty() {
        println!("  no panics");
    } else {
        println!("  {} findings (distinct panic sites, slow inputs):", findings.len());
        for f in &findings { println!("  {f}"); }
        std::process::exit(1);
    }
}
