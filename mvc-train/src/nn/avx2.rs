//! What the direct AVX2 kernels (`conv_transpose_direct::avx2`, `conv_direct::avx2`,
//! `conv2d_direct::avx2`) share: the run-time check, a row's neighbours `x[m - 1]` and
//! `x[m + 1]` for one register of it, and a register's lane sum. They run on x86-64 CPUs
//! without AVX-512F (where the AVX-512 kernels of [`super::avx512`]'s users run instead).

/// Whether this CPU has AVX2 and FMA (checked at run time).
#[cfg(target_arch = "x86_64")]
pub fn available() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
}

/// Whether this CPU has AVX2 and FMA (never on other architectures).
#[cfg(not(target_arch = "x86_64"))]
pub fn available() -> bool {
    false
}

#[cfg(target_arch = "x86_64")]
pub use x86::*;

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    /// Register `q` of the row of `8 regs` values at `p`, with its neighbours: `(x[m - 1],
    /// x[m], x[m + 1])` for its lanes `m`, 0 beyond the row's ends. Inside the row the
    /// neighbours are unaligned loads; at its ends one lane is rotated in and zeroed, so
    /// nothing outside the row is read.
    ///
    /// # Safety
    /// The CPU must have AVX2 ([`super::available`]); `p` must point at `8 regs` readable
    /// values and `q < regs`.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    pub unsafe fn neighbours(p: *const f32, q: usize, regs: usize) -> [__m256; 3] {
        let zero = _mm256_setzero_ps();
        // SAFETY: every load is inside the row (the caller's).
        unsafe {
            let v = _mm256_loadu_ps(p.add(8 * q));
            let before = if q == 0 {
                let up = _mm256_permutevar8x32_ps(v, _mm256_setr_epi32(7, 0, 1, 2, 3, 4, 5, 6));
                _mm256_blend_ps::<1>(up, zero)
            } else {
                _mm256_loadu_ps(p.add(8 * q - 1))
            };
            let after = if q + 1 == regs {
                let down = _mm256_permutevar8x32_ps(v, _mm256_setr_epi32(1, 2, 3, 4, 5, 6, 7, 0));
                _mm256_blend_ps::<0x80>(down, zero)
            } else {
                _mm256_loadu_ps(p.add(8 * q + 1))
            };
            [before, v, after]
        }
    }

    /// The sum of a register's eight lanes.
    ///
    /// # Safety
    /// The CPU must have AVX2 ([`super::available`]).
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    pub fn lane_sum(v: __m256) -> f32 {
        let s = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
        let s = _mm_add_ps(s, _mm_movehl_ps(s, s));
        _mm_cvtss_f32(_mm_add_ss(s, _mm_movehdup_ps(s)))
    }
}
