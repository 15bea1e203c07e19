//! `cargo run --release -p candela-cal --example bench`: ns/call of skybright.cal's
//! `skybr` and perezlum.cal's `skybright` through the .cal engine, against
//! hand-written Rust formulas of the same. Library files are found along RAYPATH.

use candela_cal::{CalLibrary, Env};
use std::path::Path;
use std::time::Instant;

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

fn dirs(n: usize) -> Vec<[f64; 3]> {
    let mut s = 0x1234_5678_u64;
    let mut r = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let mut v = Vec::with_capacity(n);
    while v.len() < n {
        let d = [r(), r(), r()];
        let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if l > 0.1 && l < 1.0 {
            v.push([d[0] / l, d[1] / l, d[2] / l]);
        }
    }
    v
}

fn main() {
    let raypath = candela_cal::env_raypath();
    let find = |n: &str| candela_cal::find_on_path(n, &raypath).unwrap_or_else(|| panic!("{n} not on RAYPATH"));
    let mut lib = CalLibrary::new();
    lib.load_file(&find("rayinit.cal")).unwrap();
    let sky = lib.compile("skybr", Some(Path::new("skybright.cal"))).unwrap();
    let perez = lib.compile("skybright", Some(Path::new("perezlum.cal"))).unwrap();
    overhead(&mut lib);
    let ds = dirs(4096);
    let iters = 2_000_000usize;
    let cases: Vec<(&str, &candela_cal::Expr, [f64; 10], usize, fn([f64; 3], &[f64; 10]) -> f64)> = vec![
        ("skybr clear", &sky, [1., 20., 0.2, 1.5, 0.3, 0.3, 0.905, 0., 0., 0.], 7, skybr_hand),
        ("skybr intermediate", &sky, [4., 20., 0.2, 1.5, 0.3, 0.3, 0.905, 0., 0., 0.], 7, skybr_hand),
        ("perezlum skybright", &perez, [10., 0.2, -1.0, -0.3, 5.0, -2.5, 0.3, 0.3, 0.3, 0.905], 10, perez_hand),
    ];
    for (name, e, args, n, hand) in cases {
        let mut env = RayEnv { d: [0.0; 3], args, n };
        // check agreement
        let mut maxrel: f64 = 0.0;
        for d in &ds {
            env.d = *d;
            let a = lib.eval(e, &env).unwrap();
            let b = hand(*d, &args);
            maxrel = maxrel.max((a - b).abs() / b.abs().max(1e-12));
        }
        let t = Instant::now();
        let mut acc = 0.0;
        for i in 0..iters {
            env.d = ds[i & 4095];
            acc += lib.eval(e, std::hint::black_box(&env)).unwrap_or(0.0);
        }
        let cal_ns = t.elapsed().as_nanos() as f64 / iters as f64;
        let t = Instant::now();
        let mut acc2 = 0.0;
        for i in 0..iters {
            acc2 += hand(std::hint::black_box(ds[i & 4095]), std::hint::black_box(&args));
        }
        let hand_ns = t.elapsed().as_nanos() as f64 / iters as f64;
        println!(
            "{name:22} cal {cal_ns:7.1} ns/call   hand {hand_ns:7.1} ns/call   ratio {:.2}   max rel diff {maxrel:.1e}   ({} nodes) [{:.3e} {:.3e}]",
            cal_ns / hand_ns,
            e.size(),
            acc,
            acc2
        );
    }
}

#[allow(dead_code)]
fn overhead(lib: &mut CalLibrary) {
    for src in ["Dx", "Dx*Dy+Dz", "A1", "sqrt(Dx*Dx+1)", "Acos(Dz)"] {
        let e = lib.compile(src, None).unwrap();
        let env = RayEnv { d: [0.1, 0.2, 0.3], args: [1.0; 10], n: 10 };
        let t = Instant::now();
        let mut acc = 0.0;
        for _ in 0..2_000_000 {
            acc += lib.eval(&e, std::hint::black_box(&env)).unwrap_or(0.0);
        }
        println!("{src:16} {:6.1} ns/call ({} nodes) {acc}", t.elapsed().as_nanos() as f64 / 2e6, e.size());
    }
}
