//! Which vector instructions the ray-tracing kernels may use, detected once at run time.

/// The vector instruction set for the BVH and triangle kernels. `avx2` is true only where the CPU has
/// AVX2, so kernels may rely on it; [`Simd::portable`] selects the plain loops everywhere.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Simd {
    pub(crate) avx2: bool,
}

impl Simd {
    /// The best this CPU offers.
    pub fn detect() -> Simd {
        #[cfg(target_arch = "x86_64")]
        {
            Simd {
                avx2: std::arch::is_x86_feature_detected!("avx2"),
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            Simd { avx2: false }
        }
    }

    /// No vector instructions beyond what the compiler picks for plain loops.
    pub const fn portable() -> Simd {
        Simd { avx2: false }
    }

    /// Whether the AVX2 kernels are in use.
    pub fn uses_avx2(self) -> bool {
        self.avx2
    }
}
