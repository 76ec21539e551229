//! The kernel layout of every layer: how its activations and weights are laid out in the
//! arena and in a blob, and where each stored value comes from in the trainer's (PyTorch)
//! layout. The exporter fills tensors through [`LayerLayout::weight_source`] and
//! [`LayerLayout::row_source`], so this module is the one definition of the layout.
//!
//! Activations are channels-last with the channel count padded to even ([`padded`]; the
//! padding channel holds 0), so that every reduction run is a whole number of 16-bit pairs:
//! 2-D maps are `(H, W, C')`, volumes `(D, H, W, C')` (`D, H, W` the grid's `z, y, x`), dense
//! vectors `(N')`. The RGB input becomes `(H, W, 4)`. The occupancy output is the grid, `G^3`.
//!
//! Weights are `[rows, reduction]`, one row per output channel (dense: per output in the
//! output layout), reduction in the order the kernels read the input (f32 tensors store the
//! matrix in panels of 16 rows, [`f32_weight_index`]; int8 tensors row after row):
//! - conv 3x3: `[dy 3][dx 3][ci C']` (input pixel `(y + dy - 1, x + dx - 1)`);
//! - conv 3x3x3: `[dz 3][dy 3][dx 3][ci C']`;
//! - transposed conv 4x4x4, stride 2, pad 1: `[pz 2][py 2][px 2][jz 2][jy 2][jx 2][ci C']`:
//!   output `o = 2 m + p` on each axis reads input `m + j - 1` (p = 0) or `m + j` (p = 1)
//!   through kernel tap [`TRANSPOSED_TAP`]`[p][j]` (3, 1 for p = 0; 2, 0 for p = 1);
//! - dense: `[input layout]`; the encoder's flatten reads `(H, W, C')` where PyTorch reads
//!   `(C, H, W)`, and the decoder's reshape writes rows `(z, y, x, C')` where PyTorch writes
//!   `(C, z, y, x)`.

use crate::arch::{DECODER_START, Layer, Op};

/// Channels rounded up to even.
pub const fn padded(c: usize) -> usize {
    c + (c & 1)
}

/// Output channels (weight rows) per panel of an f32 weight tensor ([`f32_weight_index`]).
pub const PANEL: usize = 16;

/// Where the weight `(row, col)` of an f32 `[rows, reduction]` weight tensor is stored, in
/// elements from the tensor's start. f32 weights are stored in *panels* of [`PANEL`] rows
/// (the last panel holds the `rows % PANEL` remaining rows, if any): panel `q` covers rows
/// `PANEL q ..` (width `w = min(PANEL, rows - PANEL q)`) and stores `[col][row - PANEL q]`,
/// so one reduction index gives `w` consecutive output channels, which the outer-product
/// microkernel ([`crate::kernels::dot::panel_f32`]) loads as one vector. A one-row tensor is
/// stored as its row. int8 weights keep the row layout (`row * reduction + col`).
pub const fn f32_weight_index(rows: usize, reduction: usize, row: usize, col: usize) -> usize {
    let base = row / PANEL * PANEL;
    let rest = rows.saturating_sub(base);
    let w = if rest < PANEL { rest } else { PANEL };
    base * reduction + col * w + (row - base)
}

/// `TRANSPOSED_TAP[p][j]`: the kernel tap of a transposed convolution (kernel 4, stride 2,
/// pad 1) that links output parity `p` to the `j`-th of its two input positions.
pub const TRANSPOSED_TAP: [[usize; 2]; 2] = [[3, 1], [2, 0]];

/// The layout of one layer in its network.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LayerLayout {
    /// The layer.
    pub layer: Layer,
    /// Weight rows (0 for max pooling).
    pub rows: usize,
    /// Weight columns: the reduction of one output (0 for max pooling).
    pub reduction: usize,
    /// Values in the layer's input, padding included.
    pub input_len: usize,
    /// Values in the layer's output, padding included.
    pub output_len: usize,
    /// For a dense layer after a 2-D map: the map's side and channels (the flatten).
    flatten: Option<(usize, usize)>,
    /// For the dense layer that feeds the decoder: its volume's channels (the reshape).
    reshape: Option<usize>,
}

impl LayerLayout {
    /// The layout of `layers[index]` (`None` for an index out of range). A dense layer's
    /// layout depends on its neighbours (a flatten before it, a reshape after it); the last
    /// layer of a list writes an unpadded output.
    pub const fn of(layers: &[Layer], index: usize) -> Option<LayerLayout> {
        if index >= layers.len() {
            return None;
        }
        let layer = layers[index];
        let prev = match index.checked_sub(1) {
            Some(i) => Some(layers[i].op),
            None => None,
        };
        let next = if index + 1 < layers.len() {
            Some(layers[index + 1].op)
        } else {
            None
        };
        let last = next.is_none();
        let mut l = LayerLayout::empty(layer);
        match layer.op {
            Op::Conv2d { cin, cout, size } => {
                l.rows = cout;
                l.reduction = 9 * padded(cin);
                l.input_len = size * size * padded(cin);
                l.output_len = size * size * padded(cout);
            }
            Op::MaxPool2d { channels, size } => {
                l.input_len = size * size * padded(channels);
                l.output_len = (size / 2) * (size / 2) * padded(channels);
            }
            Op::Dense { inputs, outputs } => {
                if let Some(Op::MaxPool2d { channels, size }) = prev {
                    let side = size / 2;
                    l.flatten = Some((side, channels));
                    l.reduction = side * side * padded(channels);
                } else {
                    l.reduction = padded(inputs);
                }
                if let Some(Op::ConvTranspose3d { cin, .. }) = next {
                    let cells = DECODER_START * DECODER_START * DECODER_START;
                    l.reshape = Some(cin);
                    l.rows = cells * padded(cin);
                } else if last {
                    l.rows = outputs;
                } else {
                    l.rows = padded(outputs);
                }
                l.input_len = l.reduction;
                l.output_len = l.rows;
            }
            Op::ConvTranspose3d { cin, cout, size } => {
                l.rows = cout;
                l.reduction = 64 * padded(cin);
                l.input_len = size * size * size * padded(cin);
                l.output_len = 8 * size * size * size * padded(cout);
            }
            Op::Conv3d { cin, cout, size } => {
                l.rows = cout;
                l.reduction = 27 * padded(cin);
                l.input_len = size * size * size * padded(cin);
                let c = if last { cout } else { padded(cout) };
                l.output_len = size * size * size * c;
            }
        }
        Some(l)
    }

    /// The layout of a pose head (a dense layer on the feature, last of its list).
    pub const fn head(layer: Layer) -> LayerLayout {
        let one = [layer];
        // A one-layer list always has index 0.
        match LayerLayout::of(&one, 0) {
            Some(l) => l,
            None => LayerLayout::empty(layer),
        }
    }

    /// A layout with no sizes yet.
    const fn empty(layer: Layer) -> LayerLayout {
        LayerLayout {
            layer,
            rows: 0,
            reduction: 0,
            input_len: 0,
            output_len: 0,
            flatten: None,
            reshape: None,
        }
    }

    /// Where the stored weight `(row, col)` comes from in the trainer's flat weight tensor
    /// (PyTorch layout, see [`crate::arch::Layer::weight_and_bias`]), or `None` for padding
    /// (stored as 0).
    pub fn weight_source(&self, row: usize, col: usize) -> Option<usize> {
        if row >= self.rows || col >= self.reduction {
            return None;
        }
        match self.layer.op {
            Op::Conv2d { cin, .. } => {
                let cp = padded(cin);
                let (tap, ci) = (col / cp, col % cp);
                (ci < cin).then(|| (row * cin + ci) * 9 + tap)
            }
            Op::Conv3d { cin, .. } => {
                let cp = padded(cin);
                let (tap, ci) = (col / cp, col % cp);
                (ci < cin).then(|| (row * cin + ci) * 27 + tap)
            }
            Op::ConvTranspose3d { cin, cout, .. } => {
                let cp = padded(cin);
                let (idx, ci) = (col / cp, col % cp);
                if ci >= cin {
                    return None;
                }
                // idx = parity (pz py px) * 8 + j (jz jy jx).
                let (par, j) = (idx / 8, idx % 8);
                let tap = |axis: usize| TRANSPOSED_TAP[(par >> axis) & 1][(j >> axis) & 1];
                let (kz, ky, kx) = (tap(2), tap(1), tap(0));
                Some((((ci * cout + row) * 4 + kz) * 4 + ky) * 4 + kx)
            }
            Op::Dense { inputs, .. } => {
                let out = self.row_source(row)?;
                let input = match self.flatten {
                    Some((side, channels)) => {
                        let cp = padded(channels);
                        let (pix, c) = (col / cp, col % cp);
                        if c >= channels {
                            return None;
                        }
                        c * side * side + pix
                    }
                    None if col < inputs => col,
                    None => return None,
                };
                Some(out * inputs + input)
            }
            Op::MaxPool2d { .. } => None,
        }
    }

    /// Which trainer output channel (bias, BatchNorm entry) stored row `row` is, or `None`
    /// for a padding row.
    pub fn row_source(&self, row: usize) -> Option<usize> {
        if row >= self.rows {
            return None;
        }
        match (self.layer.op, self.reshape) {
            (Op::Dense { .. }, Some(c)) => {
                let cp = padded(c);
                let (cell, ch) = (row / cp, row % cp);
                let cells = DECODER_START * DECODER_START * DECODER_START;
                (ch < c).then_some(ch * cells + cell)
            }
            (Op::Dense { outputs, .. }, None) => (row < outputs).then_some(row),
            _ => Some(row),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arch::NetConfig;

    #[test]
    fn layouts_chain_and_cover_every_weight_once() {
        for config in [NetConfig::PAPER, NetConfig::SMALL] {
            let layers = config.shape_layers();
            let mut prev_out = config.image_size * config.image_size * 4;
            for i in 0..layers.len() {
                let l = LayerLayout::of(&layers, i).unwrap();
                assert_eq!(l.input_len, prev_out, "layer {i}");
                prev_out = l.output_len;
                let (w, b) = l.layer.weight_and_bias();
                let mut seen = std::vec![0u8; w];
                for r in 0..l.rows {
                    for c in 0..l.reduction {
                        if let Some(s) = l.weight_source(r, c) {
                            seen[s] += 1;
                        }
                    }
                }
                assert!(seen.iter().all(|&n| n == 1), "layer {i}");
                let mut stored = std::vec![0u8; l.rows * l.reduction];
                for r in 0..l.rows {
                    for c in 0..l.reduction {
                        stored[f32_weight_index(l.rows, l.reduction, r, c)] += 1;
                    }
                }
                assert!(stored.iter().all(|&n| n == 1), "layer {i}");
                let mut rows = std::vec![0u8; b];
                for r in 0..l.rows {
                    if let Some(s) = l.row_source(r) {
                        rows[s] += 1;
                    }
                }
                assert!(rows.iter().all(|&n| n == 1), "layer {i}");
            }
            assert_eq!(prev_out, 32 * 32 * 32);
        }
    }
}
