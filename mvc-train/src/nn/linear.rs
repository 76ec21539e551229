//! Fully connected layer over a whole batch: one GEMM each way.
//!
//! Shapes: input `(batch, inputs)`, output `(batch, outputs)`, weight `(outputs, inputs)`
//! (PyTorch's `Linear`), bias `(outputs,)`.
//! - forward: `y = x W^T + b`
//! - backward: 1. `db += sum over the batch of dy`, 2. `dW += dy^T x`, 3. `dx = dy W`.

use super::gemm::{View, gemm};

/// One linear layer's sizes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LinearShape {
    /// Rows (images) in the batch.
    pub batch: usize,
    /// Input features.
    pub inputs: usize,
    /// Output features.
    pub outputs: usize,
}

/// `out = x W^T + b` for the whole batch.
///
/// # Panics
/// If a slice's length does not match `shape`.
pub fn linear_forward(
    out: &mut [f32],
    x: &[f32],
    weight: &[f32],
    bias: &[f32],
    shape: LinearShape,
) {
    let LinearShape {
        batch,
        inputs,
        outputs,
    } = shape;
    assert!(
        out.len() == batch * outputs && x.len() == batch * inputs,
        "linear: tensor lengths"
    );
    assert!(
        weight.len() == outputs * inputs && bias.len() == outputs,
        "linear: parameter lengths"
    );
    for row in out.chunks_exact_mut(outputs.max(1)) {
        row.copy_from_slice(bias);
    }
    gemm(
        out,
        outputs,
        true,
        View::new(x, batch, inputs),
        View::new(weight, outputs, inputs).t(),
    );
}

/// Backward pass: `d_weight`, `d_bias` accumulated (`+=`); `d_input`, when given, overwritten.
///
/// # Panics
/// If a slice's length does not match `shape`.
#[allow(clippy::too_many_arguments)]
pub fn linear_backward(
    d_input: Option<&mut [f32]>,
    d_weight: &mut [f32],
    d_bias: &mut [f32],
    d_out: &[f32],
    x: &[f32],
    weight: &[f32],
    shape: LinearShape,
) {
    let LinearShape {
        batch,
        inputs,
        outputs,
    } = shape;
    assert!(
        d_out.len() == batch * outputs && x.len() == batch * inputs,
        "linear: tensor lengths"
    );
    assert!(
        weight.len() == outputs * inputs
            && d_weight.len() == weight.len()
            && d_bias.len() == outputs
    );
    for row in d_out.chunks_exact(outputs.max(1)) {
        d_bias.iter_mut().zip(row).for_each(|(b, d)| *b += d);
    }
    let dy = View::new(d_out, batch, outputs);
    gemm(d_weight, inputs, true, dy.t(), View::new(x, batch, inputs));
    if let Some(dx) = d_input {
        assert_eq!(dx.len(), x.len(), "linear: d_input length");
        gemm(dx, inputs, false, dy, View::new(weight, outputs, inputs));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_by_two() {
        let s = LinearShape {
            batch: 1,
            inputs: 2,
            outputs: 2,
        };
        let w = [1.0, 2.0, 3.0, 4.0];
        let mut y = [0.0; 2];
        linear_forward(&mut y, &[1.0, -1.0], &w, &[0.5, 0.0], s);
        assert_eq!(y, [-0.5, -1.0]);
        let (mut dw, mut db, mut dx) = ([0.0; 4], [0.0; 2], [0.0; 2]);
        linear_backward(
            Some(&mut dx),
            &mut dw,
            &mut db,
            &[1.0, 0.0],
            &[1.0, -1.0],
            &w,
            s,
        );
        assert_eq!(
            (dw, db, dx),
            ([1.0, -1.0, 0.0, 0.0], [1.0, 0.0], [1.0, 2.0])
        );
    }
}
