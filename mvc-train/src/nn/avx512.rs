//! What the direct AVX-512 layers ([`super::conv_transpose_direct`], [`super::conv_direct`])
//! share: the run-time check and the lane shifts that turn one loaded row into its
//! neighbours `x[m - 1]` and `x[m + 1]`.

/// Whether this CPU has AVX-512F (checked at run time, as faer does for its kernels).
#[cfg(target_arch = "x86_64")]
pub fn available() -> bool {
    std::arch::is_x86_feature_detected!("avx512f")
}

/// Whether this CPU has AVX-512F (never on other architectures).
#[cfg(not(target_arch = "x86_64"))]
pub fn available() -> bool {
    false
}

#[cfg(target_arch = "x86_64")]
pub use x86::*;

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    /// `v[m - 1]` in lane `m`, `low` in lane 0: `[low, v0 .. v14]`.
    ///
    /// # Safety
    /// The CPU must have AVX-512F ([`super::available`]).
    #[target_feature(enable = "avx512f")]
    pub fn shift_up_from(v: __m512, low: __m512) -> __m512 {
        let (v, low) = (_mm512_castps_si512(v), _mm512_castps_si512(low));
        _mm512_castsi512_ps(_mm512_alignr_epi32::<15>(v, low))
    }

    /// `v[m + 1]` in lane `m`, `high[0]` in lane 15: `[v1 .. v15, high0]`.
    ///
    /// # Safety
    /// The CPU must have AVX-512F ([`super::available`]).
    #[target_feature(enable = "avx512f")]
    pub fn shift_down_from(v: __m512, high: __m512) -> __m512 {
        let (v, high) = (_mm512_castps_si512(v), _mm512_castps_si512(high));
        _mm512_castsi512_ps(_mm512_alignr_epi32::<1>(high, v))
    }

    /// `v[m - 1]` in lane `m`, 0 in lane 0.
    ///
    /// # Safety
    /// The CPU must have AVX-512F ([`super::available`]).
    #[target_feature(enable = "avx512f")]
    pub fn shift_up(v: __m512) -> __m512 {
        shift_up_from(v, _mm512_setzero_ps())
    }

    /// `v[m + 1]` in lane `m`, 0 in lane 15.
    ///
    /// # Safety
    /// The CPU must have AVX-512F ([`super::available`]).
    #[target_feature(enable = "avx512f")]
    pub fn shift_down(v: __m512) -> __m512 {
        shift_down_from(v, _mm512_setzero_ps())
    }

    /// A register of 16 lane indices (for `vpermt2ps`).
    ///
    /// # Safety
    /// The CPU must have AVX-512F ([`super::available`]).
    #[target_feature(enable = "avx512f")]
    pub fn indices(idx: [i32; 16]) -> __m512i {
        // SAFETY: 16 i32 values are read from a local array.
        unsafe { _mm512_loadu_epi32(idx.as_ptr()) }
    }
}
