//! Elementwise activations, applied in place, and their backward passes computed from the
//! activation's *output* (so a network keeps one buffer per activation, not two).
//!
//! | activation | forward `a = f(y)` | derivative from the output |
//! |---|---|---|
//! | ReLU | `max(y, 0)` | `a > 0` |
//! | LeakyReLU 0.2 | `y` if `y > 0`, else `0.2 y` | `1` if `a > 0`, else `0.2` |
//! | occupancy | `(tanh(y) + 1) / 2` | `2 a (1 - a)` |
//! | sigmoid | `1 / (1 + exp(-y))` | `a (1 - a)` |
//! | tanh | `tanh(y)` | `1 - a^2` |
//!
//! At `y = 0` ReLU and LeakyReLU take the derivative of the `y <= 0` side (PyTorch's choice).

use mvc_infer::arch::{Activation, LEAKY_SLOPE};
use mvc_infer::kernels::f32::output;

/// Applies `act` to every value of `x` in place.
pub fn activation_forward(act: Activation, x: &mut [f32]) {
    match act {
        Activation::Identity => {}
        Activation::Relu => x.iter_mut().for_each(|v| *v = v.max(0.0)),
        Activation::LeakyRelu => x
            .iter_mut()
            .for_each(|v| *v *= if *v > 0.0 { 1.0 } else { LEAKY_SLOPE }),
        // The output functions are `mvc-infer`'s (the occupancy's branch-free `exp`
        // vectorises here too), so training and inference compute the same values.
        Activation::Occupancy => x
            .iter_mut()
            .for_each(|v| *v = output(Activation::Occupancy, *v)),
        Activation::Sigmoid => x
            .iter_mut()
            .for_each(|v| *v = output(Activation::Sigmoid, *v)),
        Activation::Tanh => x.iter_mut().for_each(|v| *v = output(Activation::Tanh, *v)),
    }
}

/// Turns `d` from the gradient with respect to the activation's output into the gradient with
/// respect to its input, in place: `d *= f'(y)`, with `f'` computed from `output = f(y)`.
///
/// # Panics
/// If the slices' lengths differ.
pub fn activation_backward(act: Activation, d: &mut [f32], output: &[f32]) {
    assert_eq!(d.len(), output.len(), "activation_backward: lengths");
    let it = d.iter_mut().zip(output);
    match act {
        Activation::Identity => {}
        // Selects, not branches: these loops vectorise.
        Activation::Relu => it.for_each(|(d, &a)| *d = if a > 0.0 { *d } else { 0.0 }),
        Activation::LeakyRelu => {
            it.for_each(|(d, &a)| *d *= if a > 0.0 { 1.0 } else { LEAKY_SLOPE })
        }
        Activation::Occupancy => it.for_each(|(d, &a)| *d *= 2.0 * a * (1.0 - a)),
        Activation::Sigmoid => it.for_each(|(d, &a)| *d *= a * (1.0 - a)),
        Activation::Tanh => it.for_each(|(d, &a)| *d *= 1.0 - a * a),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ALL: [Activation; 6] = [
        Activation::Identity,
        Activation::Relu,
        Activation::LeakyRelu,
        Activation::Occupancy,
        Activation::Sigmoid,
        Activation::Tanh,
    ];

    #[test]
    fn known_values() {
        let mut x = [-1.0, 0.0, 2.0];
        activation_forward(Activation::LeakyRelu, &mut x);
        assert_eq!(x, [-0.2, 0.0, 2.0]);
        let mut x = [0.0f32, 100.0, -100.0];
        activation_forward(Activation::Occupancy, &mut x);
        assert_eq!(x[..2], [0.5, 1.0]);
        assert!((0.0..1e-38).contains(&x[2]));
        let mut x = [-1000.0f32, 1000.0, 0.3];
        activation_forward(Activation::Sigmoid, &mut x);
        assert_eq!(x[..2], [0.0, 1.0]);
        assert!((x[2] - 1.0 / (1.0 + (-0.3f32).exp())).abs() < 1e-7);
        // The occupancy `(tanh + 1) / 2` within a few f32 roundings, relative, over `[-20, 20]`.
        let mut y: Vec<f32> = (-4000..=4000).map(|i| i as f32 * 0.005).collect();
        let want: Vec<f64> = y
            .iter()
            .map(|&v| 1.0 / (1.0 + (-2.0 * f64::from(v)).exp()))
            .collect();
        activation_forward(Activation::Occupancy, &mut y);
        for (a, w) in y.iter().zip(&want) {
            assert!((f64::from(*a) - w).abs() <= 4e-7 * w, "{a} vs {w}");
        }
    }

    #[test]
    fn backward_matches_central_differences() {
        for act in ALL {
            for &y in &[-1.3f32, -0.4, 0.35, 1.7] {
                let f = |v: f32| {
                    let mut a = [v];
                    activation_forward(act, &mut a);
                    a[0]
                };
                let h = 1e-3;
                let fd = (f(y + h) - f(y - h)) / (2.0 * h);
                let mut d = [1.0];
                activation_backward(act, &mut d, &[f(y)]);
                assert!((d[0] - fd).abs() < 2e-3, "{act:?} at {y}: {} vs {fd}", d[0]);
            }
        }
    }
}
