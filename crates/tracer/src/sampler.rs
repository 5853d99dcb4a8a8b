//! Random numbers as a pure function of (seed, pixel, sample index, dimension), so that
//! renders are identical whatever thread ran which pixel, and a resumed render can
//! regenerate exactly the samples it would have taken.

/// The stream of one sample of one pixel; `next` walks its dimensions in order.
#[derive(Debug, Clone)]
pub struct SampleStream {
    key: u64,
    dimension: u64,
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl SampleStream {
    pub fn new(seed: u64, pixel_idx: u64, sample_idx: u64) -> Self {
        let key = splitmix64(splitmix64(splitmix64(seed) ^ pixel_idx) ^ sample_idx);
        Self { key, dimension: 0 }
    }

    /// The next uniform number in [0, 1).
    pub fn uniform(&mut self) -> f32 {
        let bits = splitmix64(self.key ^ splitmix64(self.dimension));
        self.dimension += 1;
        // 24 random mantissa bits: exactly representable, strictly below 1.
        (bits >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
    }

    pub fn uniform2(&mut self) -> (f32, f32) {
        let a = self.uniform();
        (a, self.uniform())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_pure_functions_of_their_key() {
        let a: Vec<f32> = {
            let mut s = SampleStream::new(1, 2, 3);
            (0..8).map(|_| s.uniform()).collect()
        };
        let mut s = SampleStream::new(1, 2, 3);
        let b: Vec<f32> = (0..8).map(|_| s.uniform()).collect();
        assert_eq!(a, b);
        let mut other = SampleStream::new(1, 2, 4);
        assert_ne!(a[0], other.uniform());
    }

    #[test]
    fn numbers_are_uniform_in_unit_interval() {
        let mut s = SampleStream::new(9, 0, 0);
        let n = 100_000;
        let mut sum = 0.0f64;
        for _ in 0..n {
            let x = s.uniform();
            assert!((0.0..1.0).contains(&x));
            sum += x as f64;
        }
        assert!((sum / n as f64 - 0.5).abs() < 0.005);
    }
}
