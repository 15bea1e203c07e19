//! Compare with Radiance's `rcalc` (skipped with a message when it is not on PATH).
//! Library files are found along `RAYPATH`.

use candela_cal::{CalLibrary, SimpleEnv};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn find_rcalc() -> Option<PathBuf> {
    if let Ok(p) = std::env::var("RCALC") {
        return Some(PathBuf::from(p));
    }
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path).map(|d| d.join("rcalc")).find(|p| p.is_file())
}

fn raypath() -> Vec<String> {
    candela_cal::env_raypath()
}

fn find_lib(name: &str) -> Option<PathBuf> {
    candela_cal::find_on_path(name, &raypath())
}

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn unif(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.unif()
    }
}

fn run_theirs(rcalc: &Path, args: &[String], input: &str) -> (i32, String) {
    let mut child = Command::new(rcalc)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn rcalc");
    let mut stdin = child.stdin.take().unwrap();
    let inp = input.to_string();
    let t = std::thread::spawn(move || {
        let _ = stdin.write_all(inp.as_bytes());
    });
    let out = child.wait_with_output().expect("rcalc output");
    let _ = t.join();
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stdout).into_owned())
}

fn run_ours(args: &[String], input: &str) -> (i32, String) {
    let mut inp = std::io::Cursor::new(input.as_bytes().to_vec());
    let mut out = Vec::new();
    let rc = candela_cal::rcalc::main(args, &mut inp, &mut out);
    (rc, String::from_utf8_lossy(&out).into_owned())
}

fn close(a: &str, b: &str, tol: f64) -> bool {
    if a == b {
        return true;
    }
    let (x, y) = match (a.parse::<f64>(), b.parse::<f64>()) {
        (Ok(x), Ok(y)) => (x, y),
        _ => return a.trim_start_matches('-') == b.trim_start_matches('-') && a.ends_with("nan"),
    };
    if x.is_nan() && y.is_nan() {
        return true;
    }
    (x - y).abs() <= tol * x.abs().max(y.abs()).max(1e-300) || (x - y).abs() < 1e-12
}

/// Compare outputs field by field; returns number of mismatching lines.
fn compare(ours: &str, theirs: &str, tol: f64, what: &str) -> usize {
    let ol: Vec<&str> = ours.lines().collect();
    let tl: Vec<&str> = theirs.lines().collect();
    let mut bad = 0;
    if ol.len() != tl.len() {
        eprintln!("{what}: line count {} vs rcalc {}", ol.len(), tl.len());
        return ol.len().max(tl.len());
    }
    for (i, (a, b)) in ol.iter().zip(&tl).enumerate() {
        let fa: Vec<&str> = a.split('\t').collect();
        let fb: Vec<&str> = b.split('\t').collect();
        let ok = fa.len() == fb.len() && fa.iter().zip(&fb).all(|(x, y)| close(x, y, tol));
        if !ok {
            if bad < 5 {
                eprintln!("{what}: line {i}: ours {a:?} rcalc {b:?}");
            }
            bad += 1;
        }
    }
    bad
}

fn args(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

macro_rules! need_rcalc {
    () => {
        match find_rcalc() {
            Some(r) => r,
            None => {
                println!("rcalc not found on PATH: skipping comparison with Radiance");
                return;
            }
        }
    };
}

fn inputs(rng: &mut Rng, n: usize, cols: usize, lo: f64, hi: f64) -> String {
    let mut s = String::new();
    for _ in 0..n {
        for c in 0..cols {
            if c > 0 {
                s.push(' ');
            }
            let v = rng.range(lo, hi);
            // sometimes exact small integers / zero to hit branches
            let v = match rng.next() % 10 {
                0 => v.round(),
                1 => 0.0,
                _ => v,
            };
            s.push_str(&format!("{v:.10}"));
        }
        s.push('\n');
    }
    s
}

#[test]
fn fixed_expressions_vs_rcalc() {
    let rcalc = need_rcalc!();
    let defs = "sq(x) = x*x; f(x,y) = x*y - y/3; g(x) : if(x, x, -x); \
        fact(n) = if(n - .5, n*fact(n-1), 1); fib(n) = if(n-1.5, fib(n-1)+fib(n-2), 1); \
        c1 : 3.5*PI; v = $1*$2 + c1; w = v*v - $3; ack(k) = if(k-.5, 1+ack(k-1), 0); \
        d(i) = select(i, $1, $2, $3); dot(a,b) = a(1)*b(1)+a(2)*b(2)+a(3)*b(3);";
    let outs = [
        "$1+$2*$3", "$1-$2/$3", "$1^2+$2^3", "-$1^2", "exp($1)", "log(abs($2)+1e-3)", "log10(abs($3)+.1)",
        "sqrt(abs($1))", "sin($1)*cos($2)+tan($3/4)", "asin($1/3)", "acos($2/3)", "atan($3)", "atan2($1,$2)",
        "floor($1*2)", "ceil($2*2)", "rand($1)", "if($1, $2, $3)", "select(floor(abs($1))+1, 10, 20, 30, 40)",
        "max($1,$2,$3)", "min($1,$2,$3,1)", "sq($1)+f($2,$3)", "g($1)", "fact(floor(abs($1))+2)",
        "fib(floor(abs($2))+3)", "w/(abs(v)+1)", "ack(floor(abs($3)*5))", "dot(d,d)", "1/$1", "$2/floor($3)",
        "if($1, 1/floor($2), 3)", "sin(1/floor($3))", "$1*(1/floor($2))", "2^$1", "abs($1)^$2",
        "select(0,1,2,3)", "PI*$1", "exp(-$1*300)", "($1+$2+$3)/3",
    ];
    let abs_def = "abs(x) = if(x, x, -x);";
    let mut e = String::from(defs);
    e.push_str(abs_def);
    for (i, o) in outs.iter().enumerate() {
        e.push_str(&format!("${}={};", i + 1, o));
    }
    let a = args(&["-e", &e]);
    let mut rng = Rng(0x1234_5678_9abc_def1);
    let inp = inputs(&mut rng, 3000, 3, -3.0, 3.0);
    let (rc1, o1) = run_ours(&a, &inp);
    let (rc2, o2) = run_theirs(&rcalc, &a, &inp);
    assert_eq!(rc1, rc2, "exit status");
    assert_eq!(compare(&o1, &o2, 1e-6, "fixed"), 0);
}

#[test]
fn number_format_vs_rcalc() {
    let rcalc = need_rcalc!();
    let a = args(&["-e", "$1=$1;$2=$1*1e-7;$3=$1*1e12;$4=-$1;$5=$1/7;$6=1/3*1e-5;$7=123456789012;$8=0.0001;$9=100000;$10=1e9"]);
    let mut rng = Rng(77);
    let mut inp = String::new();
    for _ in 0..2000 {
        let v = rng.range(-1.0, 1.0) * 10f64.powi((rng.next() % 30) as i32 - 15);
        inp.push_str(&format!("{v:e}\n"));
    }
    inp.push_str("0\n-0\n1e400\n-1e400\nnan\n0x1f\n");
    let (_, o1) = run_ours(&a, &inp);
    let (_, o2) = run_theirs(&rcalc, &a, &inp);
    assert_eq!(o1, o2);
}

fn rand_expr(rng: &mut Rng, depth: u32) -> String {
    if depth == 0 || rng.next().is_multiple_of(4) {
        return match rng.next() % 6 {
            0 => "$1".into(),
            1 => "$2".into(),
            2 => "$3".into(),
            3 => format!("{}", (rng.next() % 7) as f64 * 0.5),
            4 => "PI".into(),
            _ => format!("{:.3}", rng.range(-5.0, 5.0)),
        };
    }
    let a = rand_expr(rng, depth - 1);
    let b = rand_expr(rng, depth - 1);
    match rng.next() % 22 {
        0 => format!("({a})+({b})"),
        1 => format!("({a})-({b})"),
        2 => format!("({a})*({b})"),
        3 => format!("({a})/({b})"),
        4 => format!("({a})^2"),
        5 => format!("-({a})"),
        6 => format!("sin({a})"),
        7 => format!("exp(({a})/8)"),
        8 => format!("sqrt({a})"),
        9 => format!("if({a},{b},{})", rand_expr(rng, depth - 1)),
        10 => format!("select(floor(abs1({a}))%4+1,{b},{a},2)").replace("%4+1", "+1"),
        11 => format!("max({a},{b})"),
        12 => format!("min({a},{b},1)"),
        13 => format!("floor({a})"),
        14 => format!("atan2({a},{b})"),
        15 => format!("uf({a},{b})"),
        16 => format!("rec(floor(abs1({a})))"),
        17 => format!("log({a})"),
        18 => format!("rand(min(max({a},-100),100))"),
        19 => format!("({a})/floor({b})"),
        20 => format!("abs1({a})^({b})"),
        _ => format!("vv*({a})"),
    }
}

#[test]
fn random_expressions_vs_rcalc() {
    let rcalc = need_rcalc!();
    let mut rng = Rng(0xfeed_beef_1234_0001);
    let defs = "abs1(x) = if(x,x,-x); uf(x,y) = x*2 - y; rec(n) = if(n-.5, rec(n-1)+n, 0); vv = $1+$2;";
    let mut bad = 0;
    let mut both_failed = 0;
    let n: usize = std::env::var("CAL_RANDOM_N").ok().and_then(|s| s.parse().ok()).unwrap_or(250);
    for k in 0..n {
        let ex = rand_expr(&mut rng, 5);
        let e = format!("{defs}$1={ex};$2=$1;");
        let a = args(&["-e", &e]);
        let inp = inputs(&mut rng, 120, 3, -4.0, 4.0);
        let (rc1, o1) = run_ours(&a, &inp);
        let (rc2, o2) = run_theirs(&rcalc, &a, &inp);
        if rc1 != 0 && rc2 != 0 {
            // both reject (rcalc may also crash on runaway recursion)
            both_failed += 1;
            continue;
        }
        if rc1 != rc2 {
            eprintln!("expr {k}: {ex}: exit {rc1} vs rcalc {rc2}");
            bad += 1;
            continue;
        }
        if rc1 != 0 {
            both_failed += 1;
            continue;
        }
        if compare(&o1, &o2, 1e-6, &format!("expr {k}: {ex}")) > 0 {
            if std::env::var("CAL_SHOW_INPUT").is_ok() {
                eprintln!("input:\n{inp}");
            }
            bad += 1;
        }
    }
    println!("random expressions: {bad} mismatches, {both_failed} rejected by both");
    assert_eq!(bad, 0);
}

#[test]
fn library_files_load() {
    let rcalc = need_rcalc!();
    let Some(rayinit) = find_lib("rayinit.cal") else {
        println!("rayinit.cal not on RAYPATH: skipping");
        return;
    };
    let dir = rayinit.parent().unwrap().to_path_buf();
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().map(|x| x == "cal").unwrap_or(false))
        .collect();
    files.sort();
    let mut accepted = 0;
    let mut rejected = Vec::new();
    let mut failures = Vec::new();
    for f in &files {
        let a = args(&["-f", &f.to_string_lossy(), "-n", "-e", "$1=0"]);
        let (rc2, _) = run_theirs(&rcalc, &a, "");
        if rc2 != 0 {
            rejected.push(f.file_name().unwrap().to_string_lossy().to_string());
            continue;
        }
        accepted += 1;
        let (rc1, _) = run_ours(&a, "");
        // also as a renderer function file after rayinit.cal
        let mut lib = CalLibrary::new();
        lib.load_file(&rayinit).unwrap();
        let r = lib.load_file(f);
        if rc1 != 0 || r.is_err() {
            failures.push(format!("{}: rc {rc1} {:?}", f.display(), r.err()));
        }
    }
    println!("{} .cal files: {accepted} accepted by rcalc, rejected by rcalc: {rejected:?}", files.len());
    assert!(failures.is_empty(), "{failures:#?}");
}

/// Evaluate a library file's expression with our renderer library (channels and
/// real arguments from an Env) against rcalc with `Dx=$1..` and `A1=$k..` definitions.
fn compare_cal_file(file: &str, expr: &str, nargs: usize, gen: &dyn Fn(&mut Rng) -> (Vec<f64>, Vec<f64>)) {
    let rcalc = need_rcalc!();
    let (Some(path), Some(rayinit)) = (find_lib(file), find_lib("rayinit.cal")) else {
        println!("{file} not on RAYPATH: skipping");
        return;
    };
    let mut lib = CalLibrary::new();
    lib.load_file(&rayinit).unwrap();
    lib.load_file(Path::new(file)).unwrap();
    let e = lib.compile(expr, Some(Path::new(file))).unwrap();
    let mut rng = Rng(0x5eed_0000 + file.len() as u64);
    let mut inp = String::new();
    let mut ours = String::new();
    for _ in 0..2000 {
        let (ch, ar) = gen(&mut rng);
        let env = SimpleEnv { chans: ch.clone(), args: ar.clone() };
        let v = lib.eval(&e, &env);
        ours.push_str(&match v {
            Ok(v) => candela_cal::rcalc::fmt_g(v, 9),
            Err(_) => "ERR".into(),
        });
        ours.push('\n');
        let fields: Vec<String> = ch.iter().chain(ar.iter()).map(|v| format!("{v:.17e}")).collect();
        inp.push_str(&fields.join(" "));
        inp.push('\n');
    }
    let mut e1 = String::new();
    for (i, n) in candela_cal::CHANNEL_NAMES[..27].iter().enumerate() {
        e1.push_str(&format!("{n}=${};", i + 1));
    }
    let mut e2 = String::new();
    for i in 1..=nargs {
        e2.push_str(&format!("A{i}=${};", 27 + i));
    }
    e2.push_str(&format!("AC={nargs};"));
    let a = args(&["-e", &e1, "-f", &rayinit.to_string_lossy(), "-e", &e2, "-f", &path.to_string_lossy(), "-e", &format!("$1={expr}")]);
    let (rc, theirs) = run_theirs(&rcalc, &a, &inp);
    assert_eq!(rc, 0, "rcalc failed");
    assert_eq!(compare(&ours, &theirs, 1e-6, file), 0);
}

fn unit_dir(rng: &mut Rng) -> [f64; 3] {
    loop {
        let v = [rng.range(-1., 1.), rng.range(-1., 1.), rng.range(-1., 1.)];
        let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if l > 0.1 && l <= 1.0 {
            return [v[0] / l, v[1] / l, v[2] / l];
        }
    }
}

fn chans_with_dir(rng: &mut Rng) -> Vec<f64> {
    let d = unit_dir(rng);
    let mut ch: Vec<f64> = (0..27).map(|_| rng.range(-2.0, 2.0)).collect();
    ch[0] = d[0];
    ch[1] = d[1];
    ch[2] = d[2];
    ch
}

#[test]
fn skybright_vs_rcalc() {
    compare_cal_file("skybright.cal", "skybr", 7, &|rng| {
        let ch = chans_with_dir(rng);
        let mut s = unit_dir(rng);
        s[2] = s[2].abs();
        let ty = (rng.next() % 4 + 1) as f64;
        (ch, vec![ty, rng.range(1., 30.), rng.range(0.05, 0.5), rng.range(0.5, 5.0), s[0], s[1], s[2]])
    });
}

#[test]
fn perezlum_vs_rcalc() {
    compare_cal_file("perezlum.cal", "skybright", 10, &|rng| {
        let ch = chans_with_dir(rng);
        let mut s = unit_dir(rng);
        s[2] = s[2].abs();
        (
            ch,
            vec![
                rng.range(1., 30.),
                rng.range(0.05, 0.5),
                rng.range(-1.5, -0.5),
                rng.range(-0.5, -0.05),
                rng.range(0., 10.),
                rng.range(-3., -1.),
                rng.range(0., 0.5),
                s[0],
                s[1],
                s[2],
            ],
        )
    });
}

#[test]
fn source_cal_vs_rcalc() {
    // source.cal: distance-dependent correction functions of Ts etc.
    let Some(p) = find_lib("source.cal") else {
        println!("source.cal not on RAYPATH: skipping");
        return;
    };
    let text = std::fs::read_to_string(&p).unwrap_or_default();
    // compare every variable defined at top level in source.cal
    let mut names = Vec::new();
    for line in text.lines() {
        let l = line.trim();
        if let Some(pos) = l.find(['=', ':']) {
            let n = l[..pos].trim();
            if !n.is_empty() && n.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') && n.chars().next().unwrap().is_ascii_alphabetic() {
                names.push(n.to_string());
            }
        }
    }
    for n in names.iter().take(8) {
        compare_cal_file("source.cal", n, 6, &|rng| {
            let ch = chans_with_dir(rng);
            (ch, (0..6).map(|_| rng.range(0.1, 3.0)).collect())
        });
    }
}
