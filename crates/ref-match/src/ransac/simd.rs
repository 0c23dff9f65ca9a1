//! Runtime selection of the widest vectors for the scoring loops: the crate is built for
//! x86-64-v3 (AVX2, `.cargo/config.toml`), and on a CPU with AVX-512 the same loop, compiled
//! again with `avx512f` enabled, runs 8 `f64` lanes instead of 4.
//!
//! The loops it runs are plain safe Rust whose results do not depend on the vector width: each
//! lane does the same IEEE operations in the same order (Rust never fuses or reassociates
//! floating-point arithmetic) and the reductions are integer counts. So the two builds give
//! bit-identical results; `tests::avx512_and_baseline_agree` in `homography` checks it.
// The one unsafe call: a function compiled for a CPU feature, called after detecting it.
#![allow(unsafe_code)]

/// `f()`, compiled for AVX-512 when the CPU has it.
#[inline]
pub(crate) fn widest<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx512f") {
        // SAFETY: `avx512` only requires the CPU to support AVX-512F, detected just above.
        return unsafe { avx512(f) };
    }
    f()
}

/// `f()`, with its inlined body compiled for AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn avx512<R>(f: impl FnOnce() -> R) -> R {
    f()
}
