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
            println!("{i:4} {n:?}");
        }
        println!("pool {:?}", p.pool);
    }
}
