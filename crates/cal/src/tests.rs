use super::*;

fn lib() -> CalLibrary {
    CalLibrary::new()
}

fn ev(src: &str, e: &str) -> Result<f64, CalError> {
    let mut l = lib();
    l.define(src, "test")?;
    let x = l.compile(e, None)?;
    l.eval(&x, &SimpleEnv { chans: (1..=37).map(|i| i as f64 * 0.1).collect(), args: vec![1.0, 2.0, 3.0] })
}

#[test]
fn basics() {
    assert_eq!(ev("", "1+2*3").unwrap(), 7.0);
    assert_eq!(ev("", "-2^2").unwrap(), 4.0);
    assert_eq!(ev("", "2^3^2").unwrap(), 512.0);
    assert_eq!(ev("a = 3; f(x) = x*a;", "f(2)").unwrap(), 6.0);
    assert_eq!(ev("", "if(-1, 1, 2)").unwrap(), 2.0);
    assert_eq!(ev("", "select(2, 5, 6, 7)").unwrap(), 6.0);
    assert_eq!(ev("", "select(0, 5, 6, 7)").unwrap(), 3.0);
    assert_eq!(ev("", "max(1, 5, 3)").unwrap(), 5.0);
    assert_eq!(ev("", "min(4, 5, 3, 9)").unwrap(), 3.0);
    assert!((ev("", "Dx").unwrap() - 0.1).abs() < 1e-12);
    assert_eq!(ev("", "arg(0)").unwrap(), 3.0);
    assert_eq!(ev("", "arg(2)").unwrap(), 2.0);
    assert!(ev("", "arg(5)").is_err());
    assert!(ev("", "1/(Dx-Dx)").is_err());
    assert!(ev("", "undefinedvar").is_err());
    assert!(ev("", "1/0").is_err());
    assert_eq!(ev("fact(n) = if(n-.5, n*fact(n-1), 1);", "fact(Dx*50)").unwrap(), 120.0);
    assert!(ev("inf(n) = inf(n+1)+1;", "inf(Dx)").is_err());
    assert_eq!(ev("d(i)=select(i,1,2,3); dot(v1,v2) = v1(1)*v2(1)+v1(2)*v2(2)+v1(3)*v2(3);", "dot(d,d)").unwrap(), 14.0);
}

#[test]
#[ignore]
fn dump_sky() {
    let raypath = crate::env_raypath();
    let find = |n: &str| crate::find_on_path(n, &raypath).unwrap();
    let mut lib = CalLibrary::new();
    lib.load_file(&find("rayinit.cal")).unwrap();
    for (v, f) in [("skybr", "skybright.cal"), ("skybright", "perezlum.cal")] {
        let e = lib.compile(v, Some(std::path::Path::new(f))).unwrap();
        let p = e.program();
        println!("== {v} root {}", e.root_id());
        for (i, n) in p.nodes.iter().enumerate() {
            println!("{i:4} {n:?}   =>  {:?}", p.code[i]);
        }
        println!("pool {:?}", p.pool);
        for (i, o) in p.vm.code.iter().enumerate() {
            println!("vm {i:4} {o:?}");
        }
        println!("consts {:?}", p.vm.consts);
    }
}

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
    fn pick<'a>(&mut self, v: &[&'a str]) -> &'a str {
        v[self.below(v.len())]
    }
}

fn rand_expr(r: &mut Rng, d: u32, nvars: usize, params: &[&str]) -> String {
    if d == 0 || r.below(4) == 0 {
        return match r.below(9) {
            0 => r.pick(&["0", "1", "-1", ".5", "2", "1e308", "3", "10", "-.01", "1e-300"]).to_string(),
            1 => r.pick(&["Dx", "Dy", "Dz", "$4", "Px", "T"]).to_string(),
            2 => r.pick(&["A1", "A2", "A3", "A4", "arg(0)", "arg(2)", "arg(5)"]).to_string(),
            3 | 4 if nvars > 0 => format!("v{}", r.below(nvars)),
            5 | 6 if !params.is_empty() => params[r.below(params.len())].to_string(),
            7 => r.pick(&["c0", "c1", "sqrt(4)", "exp(0)", "PIX"]).to_string(),
            _ => format!("{}", (r.below(2000) as f64 - 1000.0) / 100.0),
        };
    }
    let mut e = || rand_expr(r, d - 1, nvars, params);
    let (a, b, c) = (e(), e(), e());
    let mut op = r.below(27);
    if !params.is_empty() && (15..=17).contains(&op) {
        op = 20; // no calls inside function bodies (exponential work)
    }
    match op {
        0 => format!("({a}+{b})"),
        1 => format!("({a}-{b})"),
        2 => format!("({a}*{b})"),
        3 => format!("({a}/{b})"),
        4 => format!("({a}^{b})"),
        5 => format!("(-{a})"),
        6 => format!("if({a},{b},{c})"),
        7 => format!("select({a},{b},{c})"),
        8 => format!("max({a},{b},{c})"),
        9 => format!("min({a},{b})"),
        10 => format!("sqrt({a})"),
        11 => format!("exp({a})"),
        12 => format!("log({a})"),
        13 => format!("Acos({a})"),
        14 => format!("sin({a})"),
        15 => format!("f1({a})"),
        16 => format!("f2({a},{b})"),
        17 => format!("fr({a})"),
        18 => format!("floor({a})"),
        19 => format!("atan2({a},{b})"),
        20 => format!("({a}*2)"),
        21 => format!("(1/{a})"),
        // constant-coefficient shapes (affine handlers)
        22 => format!("(3-(1.5*{a}))"),
        23 => format!("((.5*{a})+2)"),
        24 => format!("(({a}*-2)+1e308)"),
        25 => format!("(-1+({a}*.25))"),
        _ => format!("(4-({a}*0))"),
    }
}

/// The optimised evaluation form gives exactly the results and errors of the
/// plain one-to-one form, for random programs in both math modes.
#[test]
fn optimised_eval_matches_reference() {
    let mut r = Rng(0x9e37_79b9_7f4a_7c15);
    let mut checked = 0usize;
    for case in 0..3000 {
        let mut src = String::from(
            "A1=arg(1);A2=arg(2);A3=arg(3);A4=arg(4);c0:3*2;c1:sqrt(2);PIX:3.14159;\
             bound(a,x,b) : if(a-x, a, if(x-b, b, x)); Acos(x) : acos(bound(-1,x,1));",
        );
        src.push_str(&format!("f1(x) = {};", rand_expr(&mut r, 3, 0, &["x", "x"])));
        src.push_str(&format!("f2(x,y) = {};", rand_expr(&mut r, 3, 0, &["x", "y"])));
        src.push_str(&format!(
            "fr(n) = if(n-1, if(10-n, fr(n-1)*{}+1, -n), {});",
            rand_expr(&mut r, 2, 0, &["n"]),
            rand_expr(&mut r, 1, 0, &["n"])
        ));
        let nv = 1 + r.below(6);
        for i in 0..nv {
            // later variables and self references allowed now and then
            let vis = if r.below(8) == 0 { nv } else { i };
            src.push_str(&format!("v{i} = {};", rand_expr(&mut r, 4, vis, &[])));
        }
        let top = rand_expr(&mut r, 5, nv, &[]);
        for mode in [MathMode::Checked, MathMode::Lenient] {
            let mut l = lib();
            l.set_math_mode(mode);
            if l.define(&src, "test").is_err() {
                continue;
            }
            let Ok(x) = l.compile(&top, None) else { continue };
            let mut p = (*x.prog).clone();
            p.set_code(false);
            let y = Expr { prog: std::sync::Arc::new(p), root: x.root };
            // a self-referencing variable sees the value left by the previous
            // evaluation: hold the shared state so every evaluation starts fresh
            STATE.with(|c| {
            let _held = c.borrow_mut();
            for k in 0..6 {
                let env = SimpleEnv {
                    chans: (1..=37).map(|i| ((i * 7 + k * 13 + case) % 23) as f64 / 7.0 - 1.5).collect(),
                    args: (0..(k % 5)).map(|i| i as f64 * 0.75 - 0.5 + k as f64).collect(),
                };
                let a = l.eval(&x, &env).map(f64::to_bits).map_err(|e| e.0);
                let b = l.eval(&y, &env).map(f64::to_bits).map_err(|e| e.0);
                assert_eq!(a, b, "case {case} {mode:?} env {k}\n{src}\n{top}");
                let mut o1 = [0.0; 2];
                let mut o2 = [0.0; 2];
                let a = l.eval_many(&[x.clone(), x.clone()], &env, &mut o1).map_err(|e| e.0);
                let b = l.eval_many(&[y.clone(), y.clone()], &env, &mut o2).map_err(|e| e.0);
                assert_eq!(a, b);
                assert_eq!(o1.map(f64::to_bits), o2.map(f64::to_bits));
                checked += 1;
            }
            });
        }
    }
    assert!(checked > 5000, "{checked}");
}

/// A condition `x + k` fused into its jump is not computed any more: a later
/// equal `x + k` must not reuse its register (found by the random test above
/// with more cases).
#[test]
fn fused_condition_not_reused() {
    let mut l = lib();
    l.define("f2(x,y) = ((.5*A4)+2); A4=arg(4); fr(n) = if(n-1, fr(n-1)*2+1, 4);", "test").unwrap();
    let x = l.compile("if(f2(1,Dy),(if(f2(1,6.41),fr(1.91),(1/8.72))*2),3)", None).unwrap();
    let mut p = (*x.prog).clone();
    p.set_code(false);
    let y = Expr { prog: std::sync::Arc::new(p), root: x.root };
    let env = SimpleEnv { chans: vec![0.5; 8], args: vec![1.0, 2.0, 3.0, 4.0] };
    let (a, b) = (l.eval(&x, &env).unwrap(), l.eval(&y, &env).unwrap());
    assert_eq!(a.to_bits(), b.to_bits(), "{a} {b}");
    assert_eq!(a, 18.0);
}

/// A variable first computed in a division's numerator, which a zero
/// denominator skips, is not known to be computed after the division.
#[test]
fn numerator_skipped_by_zero_denominator() {
    let mut l = lib();
    l.define("v = Dx*3 + Dy; A1 = arg(1);", "test").unwrap();
    let x = l.compile("(v/Dz)^Dx + (v + A1)", None).unwrap();
    let mut p = (*x.prog).clone();
    p.set_code(false);
    let y = Expr { prog: std::sync::Arc::new(p), root: x.root };
    let env = SimpleEnv { chans: vec![1.0, 2.0, 0.0], args: vec![1.0] };
    let (a, b) = (l.eval(&x, &env).unwrap(), l.eval(&y, &env).unwrap());
    assert_eq!(a.to_bits(), b.to_bits(), "{a} {b}");
    assert_eq!(a, 6.0);
}
