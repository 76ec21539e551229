//! Softmax over the last axis of a `(rows, K)` matrix, and its backward pass.
//!
//! Forward subtracts each row's maximum before exponentiating (no overflow). Backward uses
//! `dz_k = p_k (dp_k - sum_j dp_j p_j)`, computed from the saved probabilities.

/// `probabilities[r] = softmax(logits[r])` for each row of `k` values.
///
/// # Panics
/// If the lengths differ or are not a multiple of `k`.
pub fn softmax_forward(probabilities: &mut [f32], logits: &[f32], k: usize) {
    assert_eq!(probabilities.len(), logits.len(), "softmax: lengths");
    assert!(
        k > 0 && logits.len().is_multiple_of(k),
        "softmax: rows of {k}"
    );
    for (p, z) in probabilities
        .chunks_exact_mut(k)
        .zip(logits.chunks_exact(k))
    {
        let max = z.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v));
        let mut sum = 0.0f32;
        for (p, &z) in p.iter_mut().zip(z) {
            *p = (z - max).exp();
            sum += *p;
        }
        let inv = 1.0 / sum;
        p.iter_mut().for_each(|p| *p *= inv);
    }
}

/// `d_logits = J^T d_probabilities` row by row (overwrites `d_logits`), from the forward's
/// probabilities.
///
/// # Panics
/// If the lengths differ or are not a multiple of `k`.
pub fn softmax_backward(
    d_logits: &mut [f32],
    d_probabilities: &[f32],
    probabilities: &[f32],
    k: usize,
) {
    assert!(d_logits.len() == d_probabilities.len() && d_logits.len() == probabilities.len());
    assert!(
        k > 0 && d_logits.len().is_multiple_of(k),
        "softmax: rows of {k}"
    );
    for ((dz, dp), p) in d_logits
        .chunks_exact_mut(k)
        .zip(d_probabilities.chunks_exact(k))
        .zip(probabilities.chunks_exact(k))
    {
        let dot: f32 = dp.iter().zip(p).map(|(a, b)| a * b).sum();
        for ((dz, &dp), &p) in dz.iter_mut().zip(dp).zip(p) {
            *dz = p * (dp - dot);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_sum_to_one_and_large_logits_do_not_overflow() {
        let z = [1000.0, 1000.0, 0.0, -1.0, 0.0, 1.0];
        let mut p = [0.0; 6];
        softmax_forward(&mut p, &z, 3);
        assert!((p[0] - 0.5).abs() < 1e-6 && p[2] == 0.0);
        assert!((p[3..].iter().sum::<f32>() - 1.0).abs() < 1e-6);
    }

    #[test]
    fn backward_of_a_constant_shift_is_zero() {
        // Adding the same value to every logit does not change p: J^T 1 = 0 along the row.
        let z = [0.3, -0.2, 0.9];
        let mut p = [0.0; 3];
        softmax_forward(&mut p, &z, 3);
        let mut dz = [0.0; 3];
        softmax_backward(&mut dz, &[2.0, -1.0, 0.5], &p, 3);
        assert!(dz.iter().sum::<f32>().abs() < 1e-6);
    }
}
