//! Host half of the counter-based random numbers: the initial PCG32 state of a
//! primary ray's stream, exactly as `candela_render::rng::Rng::for_ray` makes
//! it (SplitMix64 seeding). The kernel continues the stream with 32-bit
//! arithmetic (`next_u32` in kernel.wgsl), and [`Pcg32`] is its CPU twin.

use candela_render::rng::mix64;

/// PCG32 state and increment.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Pcg32 {
    pub state: u64,
    pub inc: u64,
}

impl Pcg32 {
    /// The stream of primary ray `index` (`Rng::for_ray`).
    pub fn for_ray(seed: u64, index: u64) -> Pcg32 {
        let s = mix64(seed ^ mix64(index));
        let mut r = Pcg32 { state: 0, inc: (mix64(s ^ 0x5851_F42D_4C95_7F2D) << 1) | 1 };
        r.next_u32();
        r.state = r.state.wrapping_add(s);
        r.next_u32();
        r
    }
    /// Next output (`Rng::next_u32`).
    pub fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old.wrapping_mul(6364136223846793005).wrapping_add(self.inc);
        let xs = (((old >> 18) ^ old) >> 27) as u32;
        let rot = (old >> 59) as u32;
        xs.rotate_right(rot)
    }
    /// The four words the kernel's `RayIn.rng` holds.
    pub fn words(&self) -> [u32; 4] {
        [self.state as u32, (self.state >> 32) as u32, self.inc as u32, (self.inc >> 32) as u32]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The host stream equals the CPU renderer's.
    #[test]
    fn same_stream_as_cpu() {
        for idx in [0u64, 1, 17, 123456789] {
            let mut a = candela_render::rng::Rng::for_ray(7, idx);
            let mut b = Pcg32::for_ray(7, idx);
            for _ in 0..100 { assert_eq!(a.next_u32(), b.next_u32()); }
        }
    }
}
