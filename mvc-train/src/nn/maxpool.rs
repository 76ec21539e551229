//! 2x2 max pooling, stride 2, over `planes` square planes of side `side` (even).
//!
//! Backward routes each output gradient to the first maximum of its window in the order
//! (0,0), (0,1), (1,0), (1,1) (PyTorch's tie rule), recomputed from the input rather than
//! stored; all other inputs get 0.

/// The window offset of the first maximum of `[a, b, c, d]` (row-major 2x2 window).
fn argmax(w: [f32; 4]) -> usize {
    let mut best = 0;
    for i in 1..4 {
        if w[i] > w[best] {
            best = i;
        }
    }
    best
}

fn windows(input: &[f32], side: usize, mut f: impl FnMut(usize, [usize; 4], [f32; 4])) {
    let half = side / 2;
    for p in 0..input.len() / (side * side).max(1) {
        for y in 0..half {
            for x in 0..half {
                let i = p * side * side + 2 * y * side + 2 * x;
                let idx = [i, i + 1, i + side, i + side + 1];
                f((p * half + y) * half + x, idx, idx.map(|i| input[i]));
            }
        }
    }
}

/// `out[p][y][x] = max of input[p][2y..2y+2][2x..2x+2]`.
///
/// # Panics
/// If `side` is odd or the lengths do not match `planes` planes.
pub fn maxpool2_forward(out: &mut [f32], input: &[f32], planes: usize, side: usize) {
    assert!(
        side.is_multiple_of(2)
            && input.len() == planes * side * side
            && out.len() * 4 == input.len()
    );
    windows(input, side, |o, _, w| out[o] = w[argmax(w)]);
}

/// Backward pass: overwrites `d_input` (see the module docs).
///
/// # Panics
/// If `side` is odd or the lengths do not match `planes` planes.
pub fn maxpool2_backward(
    d_input: &mut [f32],
    d_out: &[f32],
    input: &[f32],
    planes: usize,
    side: usize,
) {
    assert!(
        side.is_multiple_of(2)
            && input.len() == planes * side * side
            && d_input.len() == input.len()
    );
    assert_eq!(
        d_out.len() * 4,
        input.len(),
        "maxpool2_backward: d_out length"
    );
    d_input.fill(0.0);
    windows(input, side, |o, idx, w| d_input[idx[argmax(w)]] = d_out[o]);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pools_and_routes_to_the_first_maximum() {
        let x = [
            1.0, 5.0, 2.0, 2.0, 3.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
        ];
        let mut y = [0.0; 4];
        maxpool2_forward(&mut y, &x, 1, 4);
        assert_eq!(y, [5.0, 2.0, 0.0, 0.0]);
        let mut dx = [9.0; 16];
        maxpool2_backward(&mut dx, &[1.0, 2.0, 3.0, 4.0], &x, 1, 4);
        assert_eq!(
            dx,
            [
                0.0, 1.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 3.0, 0.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0
            ]
        );
    }
}
