//! Random numbers as a pure function of (seed, pixel, sample index, dimension), so that
//! renders are identical whatever thread ran which pixel, and a resumed render can
//! regenerate exactly the samples it would have taken.
//!
//! Two samplers: independent numbers (a hash of all four, the default), or an
//! Owen-scrambled Sobol sequence per pixel (the `sobol_burley` crate, a pure function of
//! index, dimension and a per-pixel seed). Sobol points are stratified across a pixel's
//! samples; each point is still uniform on its own, so every estimate stays unbiased.
//! Beyond the crate's 2^16 samples or 256 dimensions the stream goes on with
//! independent numbers.

/// How a pixel's samples draw their numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Sampler {
    /// Independent uniform numbers (the paper's assumption: a pixel's band counts are
    /// multinomial).
    #[default]
    Independent,
    /// Owen-scrambled Sobol, seeded per pixel.
    Sobol,
}

/// Samples and dimensions the Sobol sequence of `sobol_burley` covers.
const SOBOL_SAMPLES: u64 = 1 << 16;
const SOBOL_DIMENSIONS: u64 = 256;

/// The stream of one sample of one pixel; `next` walks its dimensions in order.
#[derive(Debug, Clone)]
pub struct SampleStream {
    key: u64,
    dimension: u64,
    /// (sample index, per-pixel scramble seed) when the Sobol sampler covers the sample.
    sobol: Option<(u32, u32)>,
    /// Sobol dimensions 4k..4k+3, drawn together (`sample_4d` computes four at the
    /// price of about one).
    four: [f32; 4],
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl SampleStream {
    /// Independent numbers.
    pub fn new(seed: u64, pixel_idx: u64, sample_idx: u64) -> Self {
        let key = splitmix64(splitmix64(splitmix64(seed) ^ pixel_idx) ^ sample_idx);
        Self {
            key,
            dimension: 0,
            sobol: None,
            four: [0.0; 4],
        }
    }

    /// The numbers of `sampler`.
    pub fn of(sampler: Sampler, seed: u64, pixel_idx: u64, sample_idx: u64) -> Self {
        let mut stream = Self::new(seed, pixel_idx, sample_idx);
        if sampler == Sampler::Sobol && sample_idx < SOBOL_SAMPLES {
            // A scramble per pixel, from a key other than the independent stream's.
            let pixel_seed = splitmix64(splitmix64(seed ^ 0x005b_0b01) ^ pixel_idx) as u32;
            stream.sobol = Some((sample_idx as u32, pixel_seed));
        }
        stream
    }

    /// The next uniform number in [0, 1).
    pub fn uniform(&mut self) -> f32 {
        let dimension = self.dimension;
        self.dimension += 1;
        if let Some((index, seed)) = self.sobol
            && dimension < SOBOL_DIMENSIONS
        {
            if dimension.is_multiple_of(4) {
                self.four = sobol_burley::sample_4d(index, (dimension / 4) as u32, seed);
            }
            return self.four[(dimension % 4) as usize];
        }
        let bits = splitmix64(self.key ^ splitmix64(dimension));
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

    /// Sobol: the first 2^k samples of a pixel put exactly one point in each of the 2^k
    /// strata of every dimension (what independent numbers do not), each stream is a pure
    /// function of its key, and past 256 dimensions the numbers go on independently.
    #[test]
    fn sobol_streams_are_stratified_per_pixel_and_pure() {
        let n = 64u64;
        for pixel in [0u64, 7, 1000] {
            for dim in [0usize, 1, 5, 40] {
                let mut strata = vec![0u32; n as usize];
                for i in 0..n {
                    let mut s = SampleStream::of(Sampler::Sobol, 3, pixel, i);
                    let x = (0..=dim).map(|_| s.uniform()).last().unwrap();
                    assert!((0.0..1.0).contains(&x));
                    strata[(x * n as f32) as usize] += 1;
                }
                assert!(
                    strata.iter().all(|&c| c == 1),
                    "pixel {pixel} dim {dim}: {strata:?}"
                );
            }
        }
        let draw = |pixel, sample| {
            let mut s = SampleStream::of(Sampler::Sobol, 3, pixel, sample);
            (0..300).map(|_| s.uniform()).collect::<Vec<f32>>()
        };
        assert_eq!(draw(5, 9), draw(5, 9));
        assert_ne!(draw(5, 9)[0], draw(6, 9)[0], "pixels are scrambled apart");
        let mut independent = SampleStream::new(3, 5, 9);
        let tail: Vec<f32> = (0..300).map(|_| independent.uniform()).collect();
        assert_eq!(
            draw(5, 9)[256..],
            tail[256..],
            "independent past 256 dimensions"
        );
        assert_ne!(draw(5, 9)[..256], tail[..256]);
        // Past the sequence's 2^16 samples, a sample is drawn independently.
        let mut late = SampleStream::of(Sampler::Sobol, 3, 5, 1 << 16);
        let mut plain = SampleStream::new(3, 5, 1 << 16);
        assert!((0..8).all(|_| late.uniform() == plain.uniform()));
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
