//! The generated WGSL parses and validates with naga (the version wgpu 30 uses).

mod wgsl_common;

use candela_cal::wgsl::{generate, generate_with, WgslOptions};
use wgsl_common::*;

fn validate(src: &str) -> Result<(), String> {
    let module = naga::front::wgsl::parse_str(src).map_err(|e| e.emit_to_string(src))?;
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::default())
        .validate(&module)
        .map_err(|e| e.emit_to_string(src))?;
    Ok(())
}

#[test]
fn corpus_functions_validate() {
    let Some(mut lib) = library() else {
        println!("corpus library not found; skipped");
        return;
    };
    let items = items();
    let exprs: Vec<_> = items.iter().map(|it| compile(&mut lib, it)).collect();
    let mut failed = Vec::new();
    for (it, e) in items.iter().zip(&exprs) {
        match generate(&lib, &[(it.wname.as_str(), e)]) {
            Ok(code) => {
                if let Err(m) = validate(&code.source) {
                    failed.push(format!("{}: {m}", it.wname));
                }
            }
            Err(e) => failed.push(format!("{}: generate: {e}", it.wname)),
        }
    }
    assert!(failed.is_empty(), "{}", failed.join("\n"));
    let all: Vec<(&str, &candela_cal::Expr)> = items.iter().zip(&exprs).map(|(i, e)| (i.wname.as_str(), e)).collect();
    let code = generate(&lib, &all).expect("generate all");
    validate(&code.source).expect("whole module");
    assert_eq!(code.functions.len(), items.len());
    println!("{} functions, {} bytes of WGSL", code.functions.len(), code.source.len());
}

#[test]
fn recursion_refused_or_unrolled() {
    let Some(mut lib) = library() else {
        return;
    };
    let e = lib.compile("fact(Px)", None).unwrap();
    let opts = WgslOptions { max_recursion: 0, ..Default::default() };
    let err = generate_with(&lib, &[("f", &e)], &opts).unwrap_err().to_string();
    assert!(err.contains("fact") && err.contains("recursive") && err.contains("test"), "{err}");
    let code = generate(&lib, &[("f", &e)]).unwrap();
    validate(&code.source).unwrap();
    // a constant argument is unrolled by the compiler: nothing recursive left
    let e = lib.compile("fact(5)", None).unwrap();
    let code = generate_with(&lib, &[("f", &e)], &opts).unwrap();
    validate(&code.source).unwrap();
}

#[test]
fn bad_names_refused() {
    let lib = candela_cal::CalLibrary::new();
    let mut l2 = lib.clone();
    let e = l2.compile("Dx", None).unwrap();
    for n in ["sin", "cal_x", "1a", "fn", "a-b", "__x"] {
        assert!(generate(&lib, &[(n, &e)]).is_err(), "{n}");
    }
    assert!(generate(&lib, &[("a", &e), ("a", &e)]).is_err());
    let big = l2.compile("arg(40)", None).unwrap();
    assert!(generate(&lib, &[("a", &big)]).is_err());
    let ok = generate_with(&lib, &[("a", &big)], &WgslOptions { max_args: 64, ..Default::default() }).unwrap();
    validate(&ok.source).unwrap();
}
