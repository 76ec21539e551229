//! Which instruction set the direct layers ([`super::conv_direct`],
//! [`super::conv_transpose_direct`]) run on this CPU, checked at run time as faer does.

/// The instruction sets the direct kernels are written for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    /// 512-bit registers of 16 lanes ([`super::avx512`]).
    Avx512,
    /// 256-bit registers of 8 lanes with fused multiply-adds ([`super::avx2`]).
    Avx2,
}

impl Kernel {
    /// The kernels this CPU can run, fastest first (empty off x86-64 or without AVX2).
    pub fn available() -> Vec<Kernel> {
        let mut found = Vec::new();
        if super::avx512::available() {
            found.push(Kernel::Avx512);
        }
        if super::avx2::available() {
            found.push(Kernel::Avx2);
        }
        found
    }

    /// The fastest kernel this CPU runs (`None`: the layers run their GEMM form), checked once.
    pub fn best() -> Option<Kernel> {
        static BEST: std::sync::OnceLock<Option<Kernel>> = std::sync::OnceLock::new();
        *BEST.get_or_init(|| Kernel::available().first().copied())
    }
}
