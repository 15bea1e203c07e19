//! `candela`: Radiance-compatible rtrace and rpict. Called through a link named
//! `rtrace` or `rpict`, it acts as that program.

mod load;
#[allow(dead_code)]
mod options;
mod rpict;
mod rtrace;

use std::process::ExitCode;

const USAGE: &str = "usage: candela rtrace [options] scene < rays\n       candela rpict [options] scene > picture.hdr\n       candela rcalc [options] [file..]\n       candela topng in.hdr out.png [-e exposure|auto]\n";

fn main() -> ExitCode {
    let argv: Vec<String> = std::env::args().collect();
    let prog = argv.first().map(|a| std::path::Path::new(a).file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default()).unwrap_or_default();
    let prog = prog.strip_suffix(".exe").unwrap_or(&prog).to_string();
    let code = match prog.as_str() {
        "rtrace" => rtrace::main(&argv),
        "rpict" => rpict::main(&argv),
        "rcalc" => rcalc(&argv),
        _ => {
            let Some(sub) = argv.get(1) else { eprint!("{USAGE}"); return ExitCode::from(1) };
            let rest: Vec<String> = std::iter::once(sub.clone()).chain(argv[2..].iter().cloned()).collect();
            match sub.as_str() {
                "rtrace" => rtrace::main(&rest),
                "rpict" => rpict::main(&rest),
                "rcalc" => rcalc(&rest),
                "topng" => topng(&rest),
                "-h" | "--help" | "help" => { print!("{USAGE}"); 0 }
                "--version" | "-version" => { println!("candela {}", env!("CARGO_PKG_VERSION")); 0 }
                _ => { eprint!("candela: unknown command '{sub}'\n{USAGE}"); 1 }
            }
        }
    };
    ExitCode::from(code as u8)
}

fn rcalc(argv: &[String]) -> i32 {
    let stdin = std::io::stdin();
    let mut input = stdin.lock();
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    candela_cal::rcalc::main(&argv[1..], &mut input, &mut out)
}

fn topng(argv: &[String]) -> i32 {
    let mut files = Vec::new();
    let mut exposure = None;
    let mut i = 1;
    while i < argv.len() {
        if argv[i] == "-e" && i + 1 < argv.len() {
            match candela_io::png::parse_exposure(&argv[i + 1]) {
                Ok(e) => exposure = e,
                Err(e) => { eprintln!("candela topng: {e}"); return 1; }
            }
            i += 2;
            continue;
        }
        files.push(argv[i].clone());
        i += 1;
    }
    if files.len() != 2 { eprintln!("usage: candela topng in.hdr out.png [-e exposure|auto]"); return 1; }
    match candela_io::png::hdr_to_png(&files[0], &files[1], exposure) {
        Ok(()) => 0,
        Err(e) => { eprintln!("candela topng: {e}"); 1 }
    }
}
