//! Counter-based random numbers: every primary ray gets its own stream from
//! `(seed, ray index)`, so results do not depend on thread scheduling, and the
//! GPU backend can reproduce the same stream (PCG32 output, SplitMix64 seeding).

/// A small, fast generator (PCG-XSH-RR 32).
#[derive(Clone, Debug)]
pub struct Rng {
    state: u64,
    inc: u64,
}

/// SplitMix64 finaliser, used to decorrelate seeds.
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Rng {
    /// Stream for one primary ray.
    pub fn for_ray(seed: u64, index: u64) -> Rng {
        let s = mix64(seed ^ mix64(index));
        let mut r = Rng { state: 0, inc: (mix64(s ^ 0x5851_F42D_4C95_7F2D) << 1) | 1 };
        r.next_u32();
        r.state = r.state.wrapping_add(s);
        r.next_u32();
        r
    }
    /// Next 32 random bits.
    #[inline]
    pub fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old.wrapping_mul(6364136223846793005).wrapping_add(self.inc);
        let xs = (((old >> 18) ^ old) >> 27) as u32;
        let rot = (old >> 59) as u32;
        xs.rotate_right(rot)
    }
    /// Uniform in [0,1).
    #[inline]
    pub fn f64(&mut self) -> f64 {
        let a = (self.next_u32() >> 5) as u64;
        let b = (self.next_u32() >> 6) as u64;
        ((a << 26) | b) as f64 * (1.0 / (1u64 << 53) as f64)
    }
    /// Uniform integer in [0, n).
    #[inline]
    pub fn below(&mut self, n: u32) -> u32 { ((self.next_u32() as u64 * n as u64) >> 32) as u32 }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Chi-square test of uniformity over 64 bins.
    #[test]
    fn uniform_chi_square() {
        let mut r = Rng::for_ray(42, 7);
        let n = 64_000;
        let mut bins = [0u32; 64];
        for _ in 0..n { bins[(r.f64() * 64.0) as usize] += 1; }
        let e = n as f64 / 64.0;
        let chi: f64 = bins.iter().map(|&b| (b as f64 - e).powi(2) / e).sum();
        // 63 dof: 99.9% quantile ~ 103
        assert!(chi < 103.0, "chi2 = {chi}");
    }

    #[test]
    fn streams_differ() {
        let a: Vec<u32> = { let mut r = Rng::for_ray(1, 0); (0..4).map(|_| r.next_u32()).collect() };
        let b: Vec<u32> = { let mut r = Rng::for_ray(1, 1); (0..4).map(|_| r.next_u32()).collect() };
        assert_ne!(a, b);
    }
}
