//! rtrace streaming: a program that writes one ray and a flush request (a zero
//! direction) gets the answer without closing its end of the pipe.

use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

#[test]
fn flush_request_answers_without_eof() {
    let d = std::env::temp_dir().join(format!("candela-stream-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(d.join("s.rad"), "void light lamp 0 0 3 100 100 100\nlamp sphere bulb 0 0 4 0 0 4 0.5\nvoid plastic grey 0 0 5 .7 .7 .7 0 0\ngrey polygon floor 0 0 12 -10 -10 0 10 -10 0 10 10 0 -10 10 0\n").unwrap();
    let mut ch = Command::new(env!("CARGO_BIN_EXE_candela")).args(["rtrace", "-h", "-ov", "s.rad"]).current_dir(&d)
        .stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::null()).spawn().unwrap();
    let mut stdin = ch.stdin.take().unwrap();
    stdin.write_all(b"0 0 1 0 0 -1\n0 0 0 0 0 0\n").unwrap();
    stdin.flush().unwrap();
    let out = ch.stdout.take().unwrap();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut r = BufReader::new(out);
        for _ in 0..2 {
            let mut l = String::new();
            if r.read_line(&mut l).unwrap_or(0) == 0 { break; }
            let _ = tx.send(l);
        }
    });
    let first = rx.recv_timeout(Duration::from_secs(20)).expect("no answer while stdin stays open");
    let bogus = rx.recv_timeout(Duration::from_secs(20)).expect("no flush record");
    assert_eq!(first.trim_end(), "1.093750e+00\t1.093750e+00\t1.093750e+00");
    assert_eq!(bogus.trim_end(), "0.000000e+00\t0.000000e+00\t0.000000e+00");
    drop(stdin);
    let _ = ch.wait();
    let _ = std::fs::remove_dir_all(&d);
}
