//! Runtime dispatch to AVX-512F / AVX2 for plain loops: the same Rust code, the same operations in the same order
//! (hence the same results), compiled with wider vectors when the CPU has them.

/// `avx2_kernel!(fn name(a: A, b: B) => body)` defines `fn name` that calls the `#[inline(always)]`
/// function `body` from a copy compiled with AVX-512F or AVX2 when the CPU supports it, and directly
/// otherwise. No FMA is enabled, so every variant performs the same roundings.
/// (A closure is not reliably inlined into a `#[target_feature]` function; a named body is.)
#[macro_export]
macro_rules! avx2_kernel {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) => $body:path) => {
        $(#[$m])*
        $vis fn $name($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f")]
                unsafe fn widest($($arg: $ty),*) {
                    $body($($arg),*)
                }
                #[target_feature(enable = "avx2")]
                unsafe fn wide($($arg: $ty),*) {
                    $body($($arg),*)
                }
                if std::is_x86_feature_detected!("avx512f") {
                    // SAFETY: the CPU supports AVX-512F, checked just above.
                    return unsafe { widest($($arg),*) };
                }
                if std::is_x86_feature_detected!("avx2") {
                    // SAFETY: the CPU supports AVX2, checked just above.
                    return unsafe { wide($($arg),*) };
                }
            }
            $body($($arg),*)
        }
    };
}
