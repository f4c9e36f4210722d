//! The one CPU-feature dispatch of the crate: [`Simd`] says which vector instructions this CPU has,
//! detected once per process. Two kinds of kernels use it:
//!
//! - plain loops, through [`avx2_kernel!`]: the same Rust code, the same operations in the same order
//!   (hence the same results), compiled with AVX-512F or AVX2 enabled and called when [`Simd::detect`]
//!   reports them;
//! - hand-written AVX2 intrinsics (the ray tracer's BVH and triangle kernels), which take a `Simd` so that
//!   a benchmark can ask for [`Simd::portable`] on a CPU that has AVX2.

use std::sync::OnceLock;

/// The vector instruction sets kernels may use. A flag is true only where the CPU has the instructions,
/// so kernels may rely on it; [`Simd::portable`] turns all off.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Simd {
    pub(crate) avx2: bool,
    pub(crate) avx512f: bool,
}

impl Simd {
    /// The best this CPU offers (detected on the first call).
    pub fn detect() -> Simd {
        static DETECTED: OnceLock<Simd> = OnceLock::new();
        *DETECTED.get_or_init(|| {
            #[cfg(target_arch = "x86_64")]
            {
                Simd {
                    avx2: std::arch::is_x86_feature_detected!("avx2"),
                    avx512f: std::arch::is_x86_feature_detected!("avx512f"),
                }
            }
            #[cfg(not(target_arch = "x86_64"))]
            {
                Simd::portable()
            }
        })
    }

    /// No vector instructions beyond what the compiler picks for plain loops.
    pub const fn portable() -> Simd {
        Simd {
            avx2: false,
            avx512f: false,
        }
    }

    /// Whether AVX2 kernels are in use.
    pub fn uses_avx2(self) -> bool {
        self.avx2
    }

    /// Whether AVX-512F kernels are in use.
    pub fn uses_avx512f(self) -> bool {
        self.avx512f
    }
}

/// `avx2_kernel!(fn name(a: A, b: B) [-> R] => body)` defines `fn name` that calls the `#[inline(always)]`
/// function `body` from a copy compiled with AVX-512F or AVX2 when [`Simd::detect`] reports it, and
/// directly otherwise. No FMA is enabled, so every variant performs the same roundings.
/// (A closure is not reliably inlined into a `#[target_feature]` function; a named body is.)
#[macro_export]
macro_rules! avx2_kernel {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) => $body:path) => {
        $crate::avx2_kernel!($(#[$m])* $vis fn $name($($arg: $ty),*) -> () => $body);
    };
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) -> $ret:ty => $body:path) => {
        $(#[$m])*
        $vis fn $name($($arg: $ty),*) -> $ret {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f")]
                unsafe fn widest($($arg: $ty),*) -> $ret {
                    $body($($arg),*)
                }
                #[target_feature(enable = "avx2")]
                unsafe fn wide($($arg: $ty),*) -> $ret {
                    $body($($arg),*)
                }
                let simd = $crate::util::simd::Simd::detect();
                if simd.uses_avx512f() {
                    // SAFETY: the CPU supports AVX-512F (`Simd::detect`).
                    return unsafe { widest($($arg),*) };
                }
                if simd.uses_avx2() {
                    // SAFETY: the CPU supports AVX2 (`Simd::detect`).
                    return unsafe { wide($($arg),*) };
                }
            }
            $body($($arg),*)
        }
    };
}
