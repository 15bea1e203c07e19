//! Mutation fuzzer for the .cal parser/compiler/evaluator (stable Rust, no cargo-fuzz):
//! `cargo run --release -p candela-cal --example fuzz_cal -- SECONDS [SEED]`.
//! Seeds are the .cal files found in the RAYPATH directories plus built-in snippets;
//! each mutated text is loaded, every defined name compiled and evaluated.
//! Any panic is reported with the offending input saved to fuzz-crash-N.cal.

use candela_cal::{CalLibrary, SimpleEnv};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::{Duration, Instant};

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: usize) -> usize {
        if n == 0 { 0 } else { (self.next() % n as u64) as usize }
    }
}

const TOKENS: &[&str] = &[
    "(", ")", "{", "}", "^", "-", "+", "*", "/", "`", "$1", "$0", "$99", "if(", "select(", "1e308", "1e-320",
    ";", "=", ":", ",", "x", "f(x)", "a", "Dx", "arg(", "A1", "noise3(", "fnoise3(", "max(", "min(", "rand(",
    "0", "0.", ".", "1e", "PI", "f(f(x))", "g(h,x)=h(x);", "r(n)=r(n+1);", "q=q+1;", "`ctx", "name`", "..",
    "source_corr(", "source_phi(", "sqrt(-1)", "1/0", "e-", "9999999999999999999999", "\n", " ", "\t", "\0",
];

const SNIPPETS: &[&str] = &[
    "f(x)=x*x; y = f(Dx)+1; z : 2^3^2;",
    "fact(n) = if(n-.5, n*fact(n-1), 1); v = fact(Dz*10);",
    "dot(a,b)=a(1)*b(1)+a(2)*b(2); d(i)=select(i,Dx,Dy); w = dot(d,d);",
    "t(x,s) = if(s-1.01, 0, noise3(x/s,x,x)*s + t(x, 2*s)); u = t(Px, .01);",
    "a = b; b = a; c = 1/(a-b);",
];

fn mutate(rng: &mut Rng, src: &[u8], other: &[u8]) -> Vec<u8> {
    let mut v = src.to_vec();
    let n = 1 + rng.below(8);
    for _ in 0..n {
        let len = v.len();
        match rng.below(7) {
            0 if len > 0 => {
                let i = rng.below(len);
                v[i] = rng.next() as u8;
            }
            1 => {
                let i = rng.below(len + 1);
                let t = TOKENS[rng.below(TOKENS.len())].as_bytes();
                v.splice(i..i, t.iter().copied());
            }
            2 if len > 0 => {
                let i = rng.below(len);
                let j = (i + 1 + rng.below(40)).min(len);
                v.drain(i..j);
            }
            3 if len > 0 => {
                let i = rng.below(len);
                let j = (i + 1 + rng.below(80)).min(len);
                let chunk: Vec<u8> = v[i..j].to_vec();
                let k = rng.below(len + 1);
                v.splice(k..k, chunk);
            }
            4 if !other.is_empty() => {
                let i = rng.below(other.len());
                let j = (i + 1 + rng.below(200)).min(other.len());
                let k = rng.below(len + 1);
                v.splice(k..k, other[i..j].iter().copied());
            }
            5 => {
                // deep nesting
                let k = rng.below(len + 1);
                let d = 1 + rng.below(600);
                let s: String = "(".repeat(d) + "1" + &")".repeat(rng.below(d + 1));
                v.splice(k..k, s.bytes());
            }
            _ => {
                let k = rng.below(len + 1);
                let s = format!("{}", (rng.next() as i64) as f64 / 1e3);
                v.splice(k..k, s.bytes());
            }
        }
    }
    v.truncate(200_000);
    v
}

fn defined_names(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for stmt in text.split(';') {
        let s = stmt.trim_start();
        let end = s.find(|c: char| !(c.is_ascii_alphanumeric() || c == '_' || c == '.' || c == '`')).unwrap_or(s.len());
        if end > 0 && s[end..].trim_start().starts_with(['=', ':']) {
            out.push(s[..end].to_string());
        }
        if out.len() > 30 {
            break;
        }
    }
    out
}

fn exercise(rayinit: &Option<String>, text: &str) -> usize {
    let mut lib = CalLibrary::new();
    if let Some(r) = rayinit {
        let _ = lib.define(r, "rayinit.cal");
    }
    let _ = lib.define(text, "fuzz");
    let env = SimpleEnv { chans: (1..=37).map(|i| (i as f64 * 0.37).sin()).collect(), args: vec![1.0, 2.0, 0.5] };
    let mut n = 0;
    for name in defined_names(text) {
        for e in [name.clone(), format!("{name}(Dx,2,3)"), format!("{name}*2+{name}")] {
            if let Ok(x) = lib.compile(&e, None) {
                let _ = lib.eval(&x, &env);
                n += 1;
            }
        }
    }
    n
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let secs: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(60);
    let mut rng = Rng(args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0x9e37_79b9_7f4a_7c15));
    let mut seeds: Vec<Vec<u8>> = SNIPPETS.iter().map(|s| s.as_bytes().to_vec()).collect();
    let mut rayinit = None;
    for dir in candela_cal::env_raypath() {
        let d = if dir.is_empty() { ".".to_string() } else { dir };
        if let Ok(rd) = std::fs::read_dir(&d) {
            for e in rd.flatten() {
                let p = e.path();
                if p.extension().map(|x| x == "cal").unwrap_or(false) {
                    if let Ok(b) = std::fs::read(&p) {
                        if p.file_name().map(|f| f == "rayinit.cal").unwrap_or(false) {
                            rayinit = Some(String::from_utf8_lossy(&b).into_owned());
                        }
                        seeds.push(b);
                    }
                }
            }
        }
    }
    std::panic::set_hook(Box::new(|_| {}));
    let start = Instant::now();
    let (mut iters, mut evals, mut crashes) = (0u64, 0usize, 0usize);
    let mut slowest = Duration::ZERO;
    while start.elapsed() < Duration::from_secs(secs) {
        let a = &seeds[rng.below(seeds.len())];
        let b = &seeds[rng.below(seeds.len())];
        let m = mutate(&mut rng, a, b);
        let text = String::from_utf8_lossy(&m).into_owned();
        let t0 = Instant::now();
        match catch_unwind(AssertUnwindSafe(|| exercise(&rayinit, &text))) {
            Ok(n) => evals += n,
            Err(_) => {
                let f = format!("fuzz-crash-{crashes}.cal");
                let _ = std::fs::write(&f, &m);
                eprintln!("PANIC on input saved to {f}");
                crashes += 1;
            }
        }
        if t0.elapsed() > Duration::from_secs(2) && std::env::var("FUZZ_SAVE_SLOW").is_ok() {
            let _ = std::fs::write(format!("fuzz-slow-{iters}.cal"), &m);
        }
        slowest = slowest.max(t0.elapsed());
        iters += 1;
    }
    println!(
        "fuzz_cal: {:.0} s, {iters} inputs, {evals} compiled+evaluated expressions, {crashes} panics, slowest input {:.2} s",
        start.elapsed().as_secs_f64(),
        slowest.as_secs_f64()
    );
    if crashes > 0 {
        std::process::exit(1);
    }
}
