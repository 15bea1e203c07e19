//! `candela rpict`: Radiance's rpict driver (views, pixel sampling, pictures).

/// Entry point.
pub fn main(_argv: &[String]) -> i32 {
    eprintln!("rpict: fatal - rpict is not implemented yet");
    1
}
