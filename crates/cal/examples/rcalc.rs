//! `cargo run --example rcalc -- ARGS` runs our rcalc.
fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let stdin = std::io::stdin();
    let mut inp = stdin.lock();
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let rc = candela_cal::rcalc::main(&args, &mut inp, &mut out);
    drop(out);
    std::process::exit(rc);
}
