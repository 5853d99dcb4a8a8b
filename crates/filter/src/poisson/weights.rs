//! The Poisson weight of Eqn. 8, normalised by its maximum, from a table for small
//! counts and from ln n! beyond.

/// Counts below this get their Poisson weights from a table: every count of a
/// 1024-spp render, in 4.2 MB at most (the table is as large as the capture's highest
/// count needs).
const WEIGHT_TABLE: usize = 1025;

/// ln n! for the Poisson weights: a table for small n, Stirling's series beyond; and the
/// weights themselves for counts up to `WEIGHT_TABLE`.
pub struct PoissonFilter {
    ln_factorial: Vec<f64>,
    table: Vec<f32>,
    side: usize,
}

impl PoissonFilter {
    pub fn new(max_count: u32) -> Self {
        let n = (max_count as usize).min(1 << 16) + 1;
        let mut ln_factorial = Vec::with_capacity(n);
        let mut acc = 0.0f64;
        ln_factorial.push(0.0);
        for k in 1..n {
            acc += (k as f64).ln();
            ln_factorial.push(acc);
        }
        let mut f = Self {
            ln_factorial,
            table: Vec::new(),
            side: 0,
        };
        let t = (max_count as usize).min(WEIGHT_TABLE - 1) + 1;
        let mut table = vec![0.0f32; t * t];
        for n_p in 0..t {
            for n_c in 0..t {
                table[n_p * t + n_c] = f.weight_exact(n_p as u32, n_c as u32);
            }
        }
        f.table = table;
        f.side = t;
        f
    }

    fn ln_fact(&self, n: u32) -> f64 {
        match self.ln_factorial.get(n as usize) {
            Some(&v) => v,
            None => {
                // Stirling's series; its error at n > 65536 is far below f64 resolution.
                let n = n as f64;
                n * n.ln() - n + 0.5 * (2.0 * std::f64::consts::PI * n).ln() + 1.0 / (12.0 * n)
                    - 1.0 / (360.0 * n * n * n)
            }
        }
    }

    /// Eqn. 8 normalised by its maximum: P(X = n_p | λ = n_c) / P(X = n_c | λ = n_c).
    #[inline(always)]
    pub fn weight(&self, n_p: u32, n_c: u32) -> f32 {
        let t = self.side;
        if (n_p as usize) < t && (n_c as usize) < t {
            return self.table[n_p as usize * t + n_c as usize];
        }
        self.weight_exact(n_p, n_c)
    }

    /// The weight table, W(n_p, n_c) at `n_p * side + n_c`, and its side.
    pub(super) fn table(&self) -> (&[f32], usize) {
        (&self.table, self.side)
    }

    #[cold]
    #[inline(never)]
    fn weight_exact(&self, n_p: u32, n_c: u32) -> f32 {
        if n_c == 0 {
            return if n_p == 0 { 1.0 } else { 0.0 };
        }
        let ln_w =
            (n_p as f64 - n_c as f64) * (n_c as f64).ln() - self.ln_fact(n_p) + self.ln_fact(n_c);
        ln_w.exp() as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poisson_weight_is_one_at_equal_counts_and_falls_away() {
        let f = PoissonFilter::new(100);
        assert!((f.weight(16, 16) - 1.0).abs() < 1e-6);
        // P(15 | 16) = P(16 | 16) for integer λ.
        assert!((f.weight(15, 16) - 1.0).abs() < 1e-5);
        // Hand-worked: P(8 | 16)/P(16 | 16) = 16! / (8! · 16^8) = 2.0923e13 / 1.7317e14 = 0.12082.
        assert!(
            (f.weight(8, 16) - 0.120_82).abs() < 1e-4,
            "{}",
            f.weight(8, 16)
        );
        assert!(f.weight(0, 16) < 1e-5);
        assert_eq!(f.weight(3, 0), 0.0);
        assert_eq!(f.weight(0, 0), 1.0);
    }

    #[test]
    fn poisson_weight_is_stable_for_millions_of_samples() {
        let f = PoissonFilter::new(4_000_000);
        assert!((f.weight(3_000_000, 3_000_000) - 1.0).abs() < 1e-4);
        let w = f.weight(2_999_000, 3_000_000);
        // Near the peak the Poisson is a Gaussian of variance λ: exp(−1000²/(2·3e6)).
        assert!(
            (w - (-(1000.0f32 * 1000.0) / 6e6).exp()).abs() < 1e-3,
            "{w}"
        );
        assert!(f.weight(1_000_000, 3_000_000).is_finite());
        // Past the table, Stirling agrees with the table at its edge.
        let small = PoissonFilter::new(10);
        assert!((small.weight(70_000, 70_100) - f.weight(70_000, 70_100)).abs() < 1e-4);
    }
}
