//! Runtime dispatch to AVX2 for plain loops: the same Rust code, the same operations in the same order
//! (hence the same results), compiled with wider vectors when the CPU has them.

/// Runs `f` inside a function compiled with AVX2 when the CPU supports it, so the loops `f` inlines
/// vectorise 4-wide for f64; otherwise runs it as compiled for the baseline target.
#[inline(always)]
pub fn with_avx2<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx2")]
        unsafe fn run<R>(f: impl FnOnce() -> R) -> R {
            f()
        }
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            return unsafe { run(f) };
        }
    }
    f()
}
