//! The f32 path's transcendental functions, from `libm` (correctly rounded to within an ulp
//! or two). They run once per output value of a final layer (32^3 tanh per shape), not in
//! the inner loops.

/// `tanh(x)`.
#[inline]
pub fn tanhf(x: f32) -> f32 {
    libm::tanhf(x)
}

/// `exp(x)`.
#[inline]
pub fn expf(x: f32) -> f32 {
    libm::expf(x)
}

/// `1 / (1 + exp(-x))`.
#[inline]
pub fn sigmoidf(x: f32) -> f32 {
    1.0 / (1.0 + expf(-x))
}
