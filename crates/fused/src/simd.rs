//! One kernel compiled several times, for the widest vector extension the CPU has, chosen at run
//! time: [`simd_dispatch!`].
//!
//! The kernels it wraps are element-wise IEEE arithmetic (Rust never contracts `a * b + c` into a
//! fused multiply-add), so every copy computes bit-identical results; only the vector width, and
//! with it the speed, differs.

/// Defines `fn NAME<T: BOUND>(ARGS) -> RET` that calls the kernel `BODY(ARGS)` compiled for
/// AVX-512F + FMA when the CPU has them, else for AVX2 + FMA, else as the baseline build.
///
/// ```ignore
/// fused::simd_dispatch!(
///     /// Docs of the dispatching function.
///     pub(crate) fn forward_dispatch<T: Float>(inputs: StepInputs<'_, T>) -> Vec<T> => forward
/// );
/// ```
#[macro_export]
macro_rules! simd_dispatch {
    (
        $(#[$meta:meta])*
        $vis:vis fn $name:ident<$t:ident: $bound:path>($($arg:ident: $ty:ty),* $(,)?) -> $ret:ty
            => $body:ident
    ) => {
        $(#[$meta])*
        $vis fn $name<$t: $bound>($($arg: $ty),*) -> $ret {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,fma")]
                unsafe fn wide<$t: $bound>($($arg: $ty),*) -> $ret {
                    $body($($arg),*)
                }
                #[target_feature(enable = "avx2,fma")]
                unsafe fn narrow<$t: $bound>($($arg: $ty),*) -> $ret {
                    $body($($arg),*)
                }
                if ::std::arch::is_x86_feature_detected!("avx512f")
                    && ::std::arch::is_x86_feature_detected!("fma")
                {
                    // SAFETY: the target features were detected at run time.
                    return unsafe { wide($($arg),*) };
                }
                if ::std::arch::is_x86_feature_detected!("avx2")
                    && ::std::arch::is_x86_feature_detected!("fma")
                {
                    // SAFETY: the target features were detected at run time.
                    return unsafe { narrow($($arg),*) };
                }
            }
            $body($($arg),*)
        }
    };
}
