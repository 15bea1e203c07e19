//! `valgrind --tool=callgrind target/release/examples/bench_count [N [CASE [hand]]]`: N evaluations
//! (default 20000) of each of bench.rs's three sky cases (or only `clear`, `inter`
//! or `perez`: second argument; `dx`: only the expression `Dx`), for repeatable
//! instruction counts of the evaluator (`CalLibrary::eval` per case is in
//! `run_case`; `hand` runs bench.rs's hand-written formulas instead). Also usable
//! with `perf stat -e cycles:u` (user cycles, less sensitive to other load).

use candela_cal::{CalLibrary, Env};
use std::path::Path;

type Hand = fn([f64; 3], &[f64; 10]) -> f64;

struct RayEnv {
    d: [f64; 3],
    args: [f64; 10],
    n: usize,
}
impl Env for RayEnv {
    fn channel(&self, n: usize) -> f64 {
        if (1..=3).contains(&n) {
            self.d[n - 1]
        } else {
            0.0
        }
    }
    fn arg(&self, n: usize) -> f64 {
        if n == 0 {
            self.n as f64
        } else {
            self.args.get(n - 1).copied().unwrap_or(0.0)
        }
    }
    fn nargs(&self) -> usize {
        self.n
    }
}

fn acos_b(x: f64) -> f64 {
    x.clamp(-1.0, 1.0).acos()
}

fn skybr_hand(d: [f64; 3], a: &[f64; 10]) -> f64 {
    let (dz, sel) = (d[2], a[0]);
    let cosg = d[0] * a[4] + d[1] * a[5] + d[2] * a[6];
    let gamma = acos_b(cosg);
    let f = match (sel + 0.5) as i32 {
        1 => {
            a[1] * (0.91 + 10.0 * (-3.0 * gamma).exp() + 0.45 * cosg * cosg)
                * if dz - 0.01 > 0.0 { 1.0 - (-0.32 / dz).exp() } else { 1.0 }
                / a[3]
        }
        2 => a[1] * (1.0 + 2.0 * dz) / 3.0,
        3 => a[1],
        _ => {
            let zt = acos_b(a[6]);
            let eta = acos_b(dz);
            a[1] * ((1.35 * (5.631 - 3.59 * eta).sin() + 3.12) * (4.396 - 2.6 * zt).sin() + 6.37 - eta) / 2.326
                * (gamma * -0.563 * ((2.629 - eta) * (1.562 - zt) + 0.812)).exp()
                / a[3]
        }
    };
    let w1 = (dz + 1.01).powf(10.0);
    let w2 = (dz + 1.01).powf(-10.0);
    (w1 * f + w2 * a[2]) / (w1 + w2)
}

fn exp_b(x: f64) -> f64 {
    if -x - 100.0 > 0.0 {
        0.0
    } else {
        x.exp()
    }
}

fn perez_hand(d: [f64; 3], a: &[f64; 10]) -> f64 {
    let dz = d[2];
    let cosg = d[0] * a[7] + d[1] * a[8] + d[2] * a[9];
    let gamma = acos_b(cosg);
    let dzc = if dz - 0.01 > 0.0 { dz } else { 0.01 };
    let p = a[0] * (1.0 + a[2] * exp_b(a[3] / dzc)) * (1.0 + a[4] * exp_b(a[5] * gamma) + a[6] * cosg * cosg);
    let w1 = (dz + 1.01).powf(10.0);
    let w2 = (dz + 1.01).powf(-10.0);
    (w1 * p + w2 * a[1]) / (w1 + w2)
}

#[inline(never)]
fn run_case(lib: &CalLibrary, e: &candela_cal::Expr, env: &mut RayEnv, n: usize, hand: Option<Hand>) -> f64 {
    let mut acc = 0.0;
    for i in 0..n {
        let t = i as f64 / n as f64 * 6.0;
        let z = 0.05 + 0.9 * ((i * 7919) % 1000) as f64 / 1000.0;
        let s = (1.0 - z * z).sqrt();
        env.d = [s * t.cos(), s * t.sin(), z];
        acc += match hand {
            Some(h) => h(std::hint::black_box(env.d), std::hint::black_box(&env.args)),
            None => lib.eval(e, std::hint::black_box(&*env)).unwrap_or(0.0),
        };
    }
    acc
}

fn main() {
    let n: usize = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(20000);
    let only = std::env::args().nth(2);
    let raypath = candela_cal::env_raypath();
    let find = |n: &str| candela_cal::find_on_path(n, &raypath).unwrap_or_else(|| panic!("{n} not on RAYPATH"));
    let mut lib = CalLibrary::new();
    lib.load_file(&find("rayinit.cal")).unwrap();
    let sky = lib.compile("skybr", Some(Path::new("skybright.cal"))).unwrap();
    let perez = lib.compile("skybright", Some(Path::new("perezlum.cal"))).unwrap();
    let use_hand = std::env::args().nth(3).is_some_and(|a| a == "hand");
    if only.as_deref() == Some("dx") {
        // the per-call fixed cost: bench.rs's `Dx` row
        let e = lib.compile("Dx", None).unwrap();
        let mut env = RayEnv { d: [0.0; 3], args: [1.0; 10], n: 10 };
        println!("dx {}", run_case(&lib, &e, &mut env, n, None));
        return;
    }
    let cases: [(&str, &candela_cal::Expr, [f64; 10], usize, Hand); 3] = [
        ("clear", &sky, [1., 20., 0.2, 1.5, 0.3, 0.3, 0.905, 0., 0., 0.], 7, skybr_hand),
        ("inter", &sky, [4., 20., 0.2, 1.5, 0.3, 0.3, 0.905, 0., 0., 0.], 7, skybr_hand),
        ("perez", &perez, [10., 0.2, -1.0, -0.3, 5.0, -2.5, 0.3, 0.3, 0.3, 0.905], 10, perez_hand),
    ];
    for (name, e, args, na, h) in cases {
        if only.as_deref().is_some_and(|o| o != name) {
            continue;
        }
        let mut env = RayEnv { d: [0.0; 3], args, n: na };
        println!("{name} {}", run_case(&lib, e, &mut env, n, use_hand.then_some(h)));
    }
}
