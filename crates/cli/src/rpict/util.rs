//! Small helpers for rpict: Hilbert pixel numbers, `%d` file patterns,
//! error texts, progress reports and the `-e` error file.

use std::io::Write;
use std::sync::Mutex;

/// The Hilbert-curve index of pixel `(x, y)` on a `2^nbits` square grid,
/// where `nbits` is the bit length of `max(xres, yres)` (Radiance's
/// `pixnumber`). Used to pick each pixel's random stream, so neighbouring
/// pixels get unrelated streams while a picture stays repeatable with `-u-`.
/// (The curve's orientation may differ from Radiance's `hilbert_c2i`; only
/// uniqueness matters here, since the random generator differs anyway.)
pub fn pixnumber(x: i32, y: i32, xres: usize, yres: usize) -> u64 {
    let mut m = xres.max(yres);
    let mut nbits = 0u32;
    while m > 0 {
        m >>= 1;
        nbits += 1;
    }
    let n: u64 = 1u64 << nbits.min(31);
    let (mut x, mut y) = (x.max(0) as u64, y.max(0) as u64);
    let mut d = 0u64;
    let mut s = n / 2;
    while s > 0 {
        let rx = (x & s > 0) as u64;
        let ry = (y & s > 0) as u64;
        d += s * s * ((3 * rx) ^ ry);
        if ry == 0 {
            if rx == 1 {
                x = (n - 1).wrapping_sub(x);
                y = (n - 1).wrapping_sub(y);
            }
            std::mem::swap(&mut x, &mut y);
        }
        s /= 2;
    }
    d
}

/// C `sprintf(pattern, n)` for the `%d`-style conversions file patterns use
/// (`%d`, `%i`, `%u`, with flags `-0+ ` and a width; `%%`). Other text is
/// copied. Patterns without a conversion give the pattern itself.
pub fn format_frame(pattern: &str, n: i64) -> String {
    let b = pattern.as_bytes();
    let mut out = String::new();
    let mut i = 0;
    let mut used = false;
    while i < b.len() {
        if b[i] != b'%' {
            let ch = pattern[i..].chars().next().unwrap_or('?');
            out.push(ch);
            i += ch.len_utf8();
            continue;
        }
        let start = i;
        i += 1;
        if i < b.len() && b[i] == b'%' {
            out.push('%');
            i += 1;
            continue;
        }
        let (mut zero, mut left, mut plus, mut space) = (false, false, false, false);
        while i < b.len() && matches!(b[i], b'0' | b'-' | b'+' | b' ') {
            match b[i] {
                b'0' => zero = true,
                b'-' => left = true,
                b'+' => plus = true,
                _ => space = true,
            }
            i += 1;
        }
        let mut width = 0usize;
        while i < b.len() && b[i].is_ascii_digit() {
            width = width * 10 + (b[i] - b'0') as usize;
            i += 1;
        }
        if i < b.len() && matches!(b[i], b'd' | b'i' | b'u') && !used {
            used = true;
            i += 1;
            let mut digits = n.unsigned_abs().to_string();
            let sign = if n < 0 { "-" } else if plus { "+" } else if space { " " } else { "" };
            let len = sign.len() + digits.len();
            if len < width {
                let pad = width - len;
                if left {
                    digits = format!("{sign}{digits}{}", " ".repeat(pad));
                } else if zero {
                    digits = format!("{sign}{}{digits}", "0".repeat(pad));
                } else {
                    digits = format!("{}{sign}{digits}", " ".repeat(pad));
                }
            } else {
                digits = format!("{sign}{digits}");
            }
            out.push_str(&digits);
        } else {
            out.push_str(&pattern[start..i]);
        }
    }
    out
}

/// The C library's `strerror` text of an I/O error (without Rust's
/// ` (os error N)` suffix).
pub fn strerror(e: &std::io::Error) -> String {
    let s = e.to_string();
    match s.find(" (os error") {
        Some(i) => s[..i].to_string(),
        None => s,
    }
}

static ERRFILE: Mutex<Option<std::fs::File>> = Mutex::new(None);

/// Send messages to the `-e` file (appending) from now on.
pub fn set_error_file(f: std::fs::File) {
    if let Ok(mut g) = ERRFILE.lock() {
        *g = Some(f);
    }
}

/// Write a message (complete text, newline included) to the error file
/// given with `-e`, else to standard error.
pub fn emsg(s: &str) {
    if let Ok(mut g) = ERRFILE.lock() {
        if let Some(f) = g.as_mut() {
            let _ = f.write_all(s.as_bytes());
            let _ = f.flush();
            return;
        }
    }
    let mut e = std::io::stderr().lock();
    let _ = e.write_all(s.as_bytes());
    let _ = e.flush();
}

/// User and system CPU time of this process in seconds (Linux `/proc`; 0 elsewhere).
pub fn cpu_times() -> (f64, f64) {
    let Ok(s) = std::fs::read_to_string("/proc/self/stat") else { return (0.0, 0.0) };
    let Some(p) = s.rfind(')') else { return (0.0, 0.0) };
    let f: Vec<&str> = s[p + 1..].split_whitespace().collect();
    // fields after the command: state(3) ... utime(14) stime(15) cutime(16) cstime(17)
    let get = |i: usize| f.get(i - 3).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    let tick = 100.0;
    ((get(14) + get(16)) / tick, (get(15) + get(17)) / tick)
}

/// The host name (`myhostname`).
pub fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .or_else(|_| std::fs::read_to_string("/etc/hostname"))
        .map(|s| s.trim().to_string())
        .ok()
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "localhost".to_string())
}

/// Radiance's progress line:
/// `rpict: N rays, P% after Uu Ss Rr hours on HOST (PID n)`.
pub fn report_line(nrays: u64, pct: f64, elapsed_secs: u64) -> String {
    let (u, s) = cpu_times();
    format!(
        "rpict: {} rays, {:4.2}% after {:.3}u {:.3}s {:.3}r hours on {} (PID {})\n",
        nrays,
        pct,
        u / 3600.0,
        s / 3600.0,
        elapsed_secs as f64 / 3600.0,
        hostname(),
        std::process::id()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hilbert_is_a_permutation() {
        let mut seen = std::collections::HashSet::new();
        for y in 0..13 {
            for x in 0..21 {
                assert!(seen.insert(pixnumber(x, y, 21, 13)));
            }
        }
        // neighbours along the curve: index 0 and 1 are adjacent pixels
        assert_eq!(pixnumber(0, 0, 4, 4), 0);
    }

    #[test]
    fn frame_patterns() {
        assert_eq!(format_frame("f%d.hdr", 7), "f7.hdr");
        assert_eq!(format_frame("f%03d.hdr", 7), "f007.hdr");
        assert_eq!(format_frame("f%3d.hdr", 7), "f  7.hdr");
        assert_eq!(format_frame("plain.hdr", 7), "plain.hdr");
        assert_eq!(format_frame("a%%b%d", 12), "a%b12");
    }
}
