//! Which instruction set the direct layers ([`super::conv_direct`], [`super::conv2d_direct`],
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
    /// The kernels this CPU can run, fastest first (empty off x86-64 or without AVX2), checked
    /// once.
    pub fn available() -> &'static [Kernel] {
        static FOUND: std::sync::OnceLock<Vec<Kernel>> = std::sync::OnceLock::new();
        FOUND.get_or_init(|| {
            let mut found = Vec::new();
            if super::avx512::available() {
                found.push(Kernel::Avx512);
            }
            if super::avx2::available() {
                found.push(Kernel::Avx2);
            }
            found
        })
    }

    /// The fastest kernel this CPU runs (`None`: the layers run their GEMM form).
    pub fn best() -> Option<Kernel> {
        Kernel::available().first().copied()
    }

    /// Whether this CPU runs the kernel.
    pub fn runs_here(self) -> bool {
        Kernel::available().contains(&self)
    }
}
