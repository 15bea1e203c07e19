//! `candela`: Radiance-compatible rtrace and rpict. Called through a link named
//! `rtrace` or `rpict`, it acts as that program.

#[allow(dead_code)]
mod options;

fn main() {
    std::process::exit(0);
}
