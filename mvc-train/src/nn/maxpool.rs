//! 2x2 max pooling, stride 2, over `planes` square planes of side `side` (even).
//!
//! Backward routes each output gradient to the first maximum of its window in the order
//! (0,0), (0,1), (1,0), (1,1) (PyTorch's tie rule), recomputed from the input rather than
//! stored; all other inputs get 0.

/// The first maximum of a window `[a, b, c, d]` (row-major 2x2) and which of the four it is,
/// as selects (a later value wins only if it is greater), so that the loops below vectorise.
#[inline(always)]
fn first_max(a: f32, b: f32, c: f32, d: f32) -> (f32, u8) {
    let (m, i) = if b > a { (b, 1) } else { (a, 0) };
    let (m, i) = if c > m { (c, 2) } else { (m, i) };
    if d > m { (d, 3) } else { (m, i) }
}

/// Calls `f(output row, input row 2y, input row 2y + 1)` (their starts) for every output row.
fn rows(len: usize, side: usize, mut f: impl FnMut(usize, usize, usize)) {
    let half = side / 2;
    for p in 0..len / (side * side).max(1) {
        for y in 0..half {
            let top = p * side * side + 2 * y * side;
            f((p * half + y) * half, top, top + side);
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
    let half = side / 2;
    rows(input.len(), side, |o, top, bottom| {
        let pairs = input[top..top + side]
            .chunks_exact(2)
            .zip(input[bottom..bottom + side].chunks_exact(2));
        for (v, (t, b)) in out[o..o + half].iter_mut().zip(pairs) {
            *v = first_max(t[0], t[1], b[0], b[1]).0;
        }
    });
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
    // Zeros, then one write per window, at an index computed without a branch (a `match` on
    // the maximum's position mispredicts on real data: 3-4x slower).
    d_input.fill(0.0);
    let half = side / 2;
    rows(input.len(), side, |o, top, bottom| {
        let pairs = input[top..top + side]
            .chunks_exact(2)
            .zip(input[bottom..bottom + side].chunks_exact(2));
        for (x, (g, (t, b))) in d_out[o..o + half].iter().zip(pairs).enumerate() {
            // Window position `i` of the maximum: column `i & 1`, row `i >> 1` (no branch).
            let i = usize::from(first_max(t[0], t[1], b[0], b[1]).1);
            let at = top + 2 * x + (i & 1) + (i >> 1) * side;
            d_input[at] = *g;
        }
    });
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
