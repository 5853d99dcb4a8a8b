//! Which instructions the filter's inner loops run with, chosen at run time.
//!
//! The build targets baseline x86-64 (SSE2), which runs on any x86-64 CPU. Where the
//! CPU also has AVX2 and FMA (x86-64-v3: Intel since 2013, AMD since 2015), the Poisson
//! filter's inner loops (`poisson::gather`, `poisson::patches`) run as a copy of the same code compiled for
//! them. It is the same arithmetic in the same order (the compiler fuses no multiply
//! and add on its own, and `wide` picks its operations when the crate is compiled, not
//! per copy), so the image is the same to the bit; the copy is faster for broadcasts
//! from memory, blends and three-operand forms (docs/performance.md). Since `wide`'s
//! eight-lane type is two halves of four in such a build, the one loop that runs on
//! eight lanes (`poisson::chi2`) calls AVX's operations itself, one for each of
//! `wide`'s, so that it too gives the same result to the bit.

use std::sync::atomic::{AtomicBool, Ordering};

/// Set by a test to run the baseline copy on a CPU that has more.
static BASELINE_ONLY: AtomicBool = AtomicBool::new(false);

/// The instruction set this CPU runs the inner loops with.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Instructions {
    /// AVX2, FMA, BMI1 and BMI2 are there (only ever set by `detect`).
    x86_64_v3: bool,
}

impl Instructions {
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        let x86_64_v3 = !BASELINE_ONLY.load(Ordering::Relaxed)
            && std::is_x86_feature_detected!("avx2")
            && std::is_x86_feature_detected!("fma")
            && std::is_x86_feature_detected!("bmi1")
            && std::is_x86_feature_detected!("bmi2");
        #[cfg(not(target_arch = "x86_64"))]
        let x86_64_v3 = false;
        Self { x86_64_v3 }
    }

    /// Whether the CPU has x86-64-v3: then a copy of the inner loops compiled for it
    /// may run (`poisson::gather`).
    pub fn x86_64_v3(self) -> bool {
        self.x86_64_v3
    }
}

/// Runs `f` with the baseline copy only (other threads meanwhile may take it too,
/// which gives them the same results).
#[cfg(test)]
pub(crate) fn with_baseline_only<T>(f: impl FnOnce() -> T) -> T {
    BASELINE_ONLY.store(true, Ordering::Relaxed);
    let out = f();
    BASELINE_ONLY.store(false, Ordering::Relaxed);
    out
}
