//! A Radiance-compatible `rcalc` (record calculator) for common use:
//! `-e expr`, `-f file` (searched along RAYPATH), `-n`, `-w`, `-u`, `-b`,
//! `-l`, `-tS`, `-in N`, `-on N`, `-ia`, `-oa`, input files; `$N` input
//! fields, `$N = expr` outputs in channel order, `cond`, `recno`, `outno`.
//! Formatted (`-i fmt`/`-o fmt`), binary (`-id`, `-of` ...) and passive modes
//! are rejected with a message.

use crate::compile::{Compiler, Ctx, EvalState};
use crate::{CalLibrary, Env};
use std::io::{BufRead, Write};

const RECNO_CHAN: u32 = 1_000_001;
const OUTNO_CHAN: u32 = 1_000_002;

/// C library `atof` (`strtod` prefix parsing: decimal, hexadecimal, inf, nan).
pub fn atof(s: &str) -> f64 {
    let b = s.as_bytes();
    let mut i = 0;
    while i < b.len() && matches!(b[i], b' ' | b'\t' | b'\n' | b'\r' | 0x0b | 0x0c) {
        i += 1;
    }
    let mut neg = false;
    if i < b.len() && (b[i] == b'+' || b[i] == b'-') {
        neg = b[i] == b'-';
        i += 1;
    }
    let rest = &b[i..];
    let lower = |k: usize| rest.get(k).map(|c| c.to_ascii_lowercase());
    let v = if lower(0) == Some(b'i') && lower(1) == Some(b'n') && lower(2) == Some(b'f') {
        f64::INFINITY
    } else if lower(0) == Some(b'n') && lower(1) == Some(b'a') && lower(2) == Some(b'n') {
        f64::NAN
    } else if rest.first() == Some(&b'0')
        && lower(1) == Some(b'x')
        && rest.get(2).map(|c| c.is_ascii_hexdigit() || (*c == b'.' && rest.get(3).map(|d| d.is_ascii_hexdigit()).unwrap_or(false))).unwrap_or(false)
    {
        parse_hex(&rest[2..])
    } else {
        let mut j = 0;
        let mut nd = 0;
        while j < rest.len() && rest[j].is_ascii_digit() {
            j += 1;
            nd += 1;
        }
        if j < rest.len() && rest[j] == b'.' {
            j += 1;
            while j < rest.len() && rest[j].is_ascii_digit() {
                j += 1;
                nd += 1;
            }
        }
        if nd == 0 {
            return 0.0;
        }
        if j < rest.len() && (rest[j] == b'e' || rest[j] == b'E') {
            let mut k = j + 1;
            if k < rest.len() && (rest[k] == b'+' || rest[k] == b'-') {
                k += 1;
            }
            if k < rest.len() && rest[k].is_ascii_digit() {
                while k < rest.len() && rest[k].is_ascii_digit() {
                    k += 1;
                }
                j = k;
            }
        }
        let txt = std::str::from_utf8(&rest[..j]).unwrap_or("0");
        let txt = if txt.starts_with('.') { format!("0{txt}") } else { txt.to_string() };
        let txt = if txt.ends_with('.') { format!("{txt}0") } else { txt };
        let txt = txt.replace(".e", ".0e").replace(".E", ".0E");
        txt.parse::<f64>().unwrap_or(0.0)
    };
    if neg {
        -v
    } else {
        v
    }
}

fn parse_hex(b: &[u8]) -> f64 {
    let mut mant: f64 = 0.0;
    let mut exp: i32 = 0;
    let mut i = 0;
    let mut seen_dot = false;
    while i < b.len() {
        let c = b[i];
        if c == b'.' && !seen_dot {
            seen_dot = true;
        } else if let Some(d) = (c as char).to_digit(16) {
            mant = mant * 16.0 + d as f64;
            if seen_dot {
                exp -= 4;
            }
        } else {
            break;
        }
        i += 1;
    }
    if i < b.len() && (b[i] == b'p' || b[i] == b'P') {
        let mut k = i + 1;
        let mut eneg = false;
        if k < b.len() && (b[k] == b'+' || b[k] == b'-') {
            eneg = b[k] == b'-';
            k += 1;
        }
        if k < b.len() && b[k].is_ascii_digit() {
            let mut e: i32 = 0;
            while k < b.len() && b[k].is_ascii_digit() {
                e = e.saturating_mul(10).saturating_add((b[k] - b'0') as i32);
                k += 1;
            }
            exp = exp.saturating_add(if eneg { -e } else { e });
        }
    }
    mant * 2f64.powi(exp)
}

/// C `printf("%.*g", prec, v)`.
pub fn fmt_g(v: f64, prec: usize) -> String {
    let p = prec.max(1);
    if v.is_nan() {
        return if v.is_sign_negative() { "-nan".into() } else { "nan".into() };
    }
    if v.is_infinite() {
        return if v < 0.0 { "-inf".into() } else { "inf".into() };
    }
    if v == 0.0 {
        return if v.is_sign_negative() { "-0".into() } else { "0".into() };
    }
    let e = format!("{:.*e}", p - 1, v);
    let (mant, exp) = e.split_once('e').unwrap_or((&e, "0"));
    let x: i32 = exp.parse().unwrap_or(0);
    if x < -4 || x >= p as i32 {
        let m = strip_zeros(mant);
        let sign = if x < 0 { '-' } else { '+' };
        format!("{m}e{sign}{:02}", x.abs())
    } else {
        let f = format!("{:.*}", (p as i32 - 1 - x).max(0) as usize, v);
        strip_zeros(&f).to_string()
    }
}

fn strip_zeros(s: &str) -> &str {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.')
    } else {
        s
    }
}

struct RecEnv {
    fields: Vec<f64>,
    ncols: usize,
    recno: f64,
    outno: f64,
    noinput: bool,
}

impl Env for RecEnv {
    fn channel(&self, n: usize) -> f64 {
        if n == RECNO_CHAN as usize {
            return self.recno;
        }
        if n == OUTNO_CHAN as usize {
            return self.outno;
        }
        if self.noinput {
            return 0.0;
        }
        n.checked_sub(1).and_then(|i| self.fields.get(i)).copied().unwrap_or(0.0)
    }
    fn arg(&self, _n: usize) -> f64 {
        0.0
    }
    fn nargs(&self) -> usize {
        self.ncols
    }
}

fn split_fields(line: &str, sep: u8, blnk: bool, out: &mut Vec<f64>) -> usize {
    out.clear();
    let b = line.as_bytes();
    let is_space = |c: u8| matches!(c, b' ' | b'\t' | b'\n' | b'\r' | 0x0b | 0x0c);
    if blnk && is_space(sep) {
        let mut i = 0;
        loop {
            while i < b.len() && is_space(b[i]) {
                i += 1;
            }
            if i >= b.len() {
                break;
            }
            let st = i;
            while i < b.len() && !is_space(b[i]) {
                i += 1;
            }
            out.push(atof(&line[st..i]));
        }
        out.len()
    } else {
        let mut n = 0;
        let body = line.strip_suffix('\n').unwrap_or(line);
        for f in body.split(sep as char) {
            out.push(atof(f));
        }
        for f in line.split(sep as char) {
            if f != "\n" {
                n += 1;
            }
        }
        n
    }
}

fn usage(err: &mut dyn Write, msg: &str) -> i32 {
    let _ = writeln!(err, "rcalc: {msg}");
    let _ = writeln!(
        err,
        "Usage: rcalc [-b][-l][-n][-w][-u][-tS][-e expr][-f source][-in N][-on N] [file ..]"
    );
    1
}

/// Run rcalc with `args` (not including the program name), reading records
/// from `input` (or from files named in `args`) and writing to `output`.
/// Diagnostics go to standard error. Returns the exit status.
pub fn main(args: &[String], input: &mut dyn BufRead, output: &mut dyn Write) -> i32 {
    let mut err = std::io::stderr();
    let mut lib = CalLibrary::new_rcalc();
    let mut noinput = false;
    let mut blnkeq = true;
    let mut sepchar = b'\t';
    let mut unbuff = false;
    let mut incnt: u64 = 0;
    let mut outcnt: u64 = 0;
    let mut i = 0;
    while i < args.len() && args[i].starts_with('-') && args[i].len() > 1 {
        let a = args[i].as_str();
        let opt = &a[1..];
        let mut next = || -> Option<String> {
            i += 1;
            args.get(i).cloned()
        };
        match opt.as_bytes()[0] {
            b'b' => blnkeq = !blnkeq,
            b'l' => {} // igneol: records are lines either way here
            b'w' => {}
            b'u' => unbuff = !unbuff,
            b't' => sepchar = opt.as_bytes().get(1).copied().unwrap_or(0),
            b'f' => {
                let Some(f) = next() else { return usage(&mut err, "missing file after -f") };
                let Some(path) = crate::find_on_path(&f, &crate::env_raypath()) else {
                    let _ = writeln!(err, "rcalc: cannot find file '{f}'");
                    return 1;
                };
                if let Err(e) = lib.load_file_global(&path) {
                    let _ = writeln!(err, "{e}");
                    return 1;
                }
            }
            b'e' => {
                let Some(e) = next() else { return usage(&mut err, "missing expression after -e") };
                if let Err(e) = lib.define(&e, "") {
                    let _ = writeln!(err, "{e}");
                    return 1;
                }
            }
            b'n' => {
                noinput = true;
                lib.set_rconst(false);
            }
            b'i' | b'o' => {
                let which = opt.as_bytes()[0];
                match opt.as_bytes().get(1) {
                    Some(b'n') => {
                        let Some(n) = next() else { return usage(&mut err, "missing count") };
                        let n = n.trim().parse::<i64>().unwrap_or(0).max(0) as u64;
                        if which == b'i' {
                            incnt = n
                        } else {
                            outcnt = n
                        }
                    }
                    Some(b'a') => {}
                    Some(_) => {
                        return usage(&mut err, &format!("option {a}: binary formats are not supported"))
                    }
                    None => {
                        return usage(&mut err, &format!("option {a}: record formats are not supported"))
                    }
                }
            }
            b's' => return usage(&mut err, "string variables (-s) are not supported"),
            b'P' | b'p' => return usage(&mut err, "passive mode requires -i/-o formats (not supported)"),
            _ => return usage(&mut err, &format!("unknown option {a}")),
        }
        i += 1;
    }
    let files: Vec<String> = args[i.min(args.len())..].to_vec();
    if noinput && !files.is_empty() {
        let _ = writeln!(err, "rcalc: file argument(s) incompatible with -n");
        return 1;
    }
    // special variables
    for (name, ch) in [("recno", RECNO_CHAN), ("outno", OUTNO_CHAN)] {
        if lib.names().lookup(name).is_some() {
            let _ = lib.define(&format!("{name}=${ch};"), "");
        }
    }
    let names = lib.names();
    let cond_slot = names.lookup("cond").filter(|&s| names.slots[s as usize].def.is_some());
    if let Some(s) = cond_slot {
        let d = names.slots[s as usize].def.as_ref();
        if d.map(|d| d.colon && d.params.is_none()).unwrap_or(false) && !noinput {
            let _ = writeln!(err, "cond: defined as constant");
            return 1;
        }
    }
    let mut comp = Compiler::new(names);
    let cond_root = match cond_slot {
        Some(s) => match comp.root(&crate::parse::Ast::Var(s)) {
            Ok(r) => Some(r),
            Err(m) => {
                let _ = writeln!(err, "cond: {m}");
                return 1;
            }
        },
        None => None,
    };
    let mut outs = Vec::new();
    for oc in &names.outchans {
        match comp.root(&oc.expr) {
            Ok(r) => outs.push((oc.chan as usize, r)),
            Err(m) => {
                let _ = writeln!(err, "${}: {m}", oc.chan);
                return 1;
            }
        }
    }
    let prog = comp.finish();
    let mut st = EvalState::default();
    let mut env = RecEnv { fields: Vec::new(), ncols: 0, recno: 0.0, outno: 0.0, noinput };
    let mut line_out = String::new();

    let mut put = |env: &RecEnv, st: &mut EvalState, output: &mut dyn Write, noc: bool| -> Result<bool, i32> {
        st.begin(&prog);
        let mut ctx = Ctx::new(&prog, env, &[], st);
        if !noc {
            if let Some(c) = cond_root {
                let v = ctx.root(c);
                if let Some(m) = ctx.fatal() {
                    let _ = writeln!(std::io::stderr(), "{m}");
                    return Err(1);
                }
                if v <= 0.0 {
                    return Ok(false);
                }
            }
        }
        line_out.clear();
        let mut colpos = 0usize;
        for &(ch, r) in &outs {
            let v = ctx.root(r);
            if let Some(m) = ctx.fatal() {
                let _ = output.write_all(line_out.as_bytes());
                let _ = output.flush();
                let _ = writeln!(std::io::stderr(), "{m}");
                return Err(1);
            }
            if colpos == 0 {
                colpos = 1;
            }
            while colpos < ch {
                line_out.push(sepchar as char);
                colpos += 1;
            }
            line_out.push_str(&fmt_g(v, 9));
        }
        if colpos > 0 {
            line_out.push('\n');
        }
        let _ = output.write_all(line_out.as_bytes());
        if unbuff {
            let _ = output.flush();
        }
        Ok(true)
    };

    if noinput {
        let r = put(&env, &mut st, output, true);
        let _ = output.flush();
        return match r {
            Ok(_) => 0,
            Err(c) => c,
        };
    }
    let mut nrecs: u64 = 0;
    let mut nout: u64 = 0;
    let mut process = |rd: &mut dyn BufRead, output: &mut dyn Write| -> Result<bool, i32> {
        let mut buf = Vec::new();
        loop {
            buf.clear();
            match rd.read_until(b'\n', &mut buf) {
                Ok(0) => return Ok(true),
                Ok(_) => {}
                Err(_) => return Ok(true),
            }
            let line = String::from_utf8_lossy(&buf);
            nrecs += 1;
            env.ncols = split_fields(&line, sepchar, blnkeq, &mut env.fields);
            env.recno = nrecs as f64;
            env.outno = (nout + 1) as f64;
            if put(&env, &mut st, output, false)? {
                nout += 1;
            }
            if incnt > 0 && nrecs >= incnt {
                return Ok(false);
            }
            if outcnt > 0 && nout >= outcnt {
                return Ok(false);
            }
        }
    };
    let status = if files.is_empty() {
        process(input, output)
    } else {
        let mut r = Ok(true);
        for f in &files {
            match std::fs::File::open(f) {
                Ok(fh) => {
                    let mut rd = std::io::BufReader::new(fh);
                    r = process(&mut rd, output);
                    if !matches!(r, Ok(true)) {
                        break;
                    }
                }
                Err(_) => {
                    let _ = writeln!(err, "{f}: cannot open");
                    r = Err(1);
                    break;
                }
            }
        }
        r
    };
    let _ = output.flush();
    match status {
        Ok(_) => 0,
        Err(c) => c,
    }
}
