//! The f32 layer kernel: bias, the runs' dot products, and the activation, for every output
//! channel of one position. BatchNorm is folded into the weights at export.
//!
//! Final layers (the occupancy conv, the pose heads) write their pre-activation; the entry
//! points apply the output function ([`output`]) after an observer has seen it, so the f32
//! and int8 paths expose the same quantity per layer.

use super::dot::{block_f32, panel_f32, panel_f32_any};
use super::{BLOCK_F32, Runs, positions_per_panel};
use crate::arch::{Activation, LEAKY_SLOPE};
use crate::model::Tensor;
use crate::model::layout::PANEL;

/// One f32 layer's weights and activation.
#[derive(Clone, Copy, Debug)]
pub struct F32Layer<'a> {
    /// `[rows, reduction]` f32 weights.
    pub weight: Tensor<'a>,
    /// `[rows]` f32 biases.
    pub bias: Tensor<'a>,
    /// The activation (not applied on final layers).
    pub activation: Activation,
    /// Whether the layer is final (writes its pre-activation).
    pub final_layer: bool,
    /// Whether the input is the RGB image (`(H, W, 4)`, the fourth channel zero), whose
    /// padding values an 8-channel panel skips on x86-64 with FMA (the same sums).
    pub rgb_input: bool,
}

/// Applies a hidden layer's activation.
#[inline(always)]
pub fn hidden(activation: Activation, x: f32) -> f32 {
    match activation {
        Activation::Relu => relu(x),
        Activation::LeakyRelu => leaky(x),
        _ => x,
    }
}

/// ReLU (0 for -0 and NaN).
#[inline(always)]
fn relu(x: f32) -> f32 {
    if x > 0.0 { x } else { 0.0 }
}

/// LeakyReLU.
#[inline(always)]
fn leaky(x: f32) -> f32 {
    if x > 0.0 { x } else { x * LEAKY_SLOPE }
}

/// The output function of a final layer: `(tanh + 1) / 2`, sigmoid, tanh or identity.
#[inline]
pub fn output(activation: Activation, x: f32) -> f32 {
    match activation {
        Activation::Occupancy => crate::math::occupancy(x),
        Activation::Sigmoid => crate::math::sigmoidf(x),
        Activation::Tanh => crate::math::tanhf(x),
        _ => hidden(activation, x),
    }
}

/// Up to 8 positions: calls `$f::<P>` with the const `P` equal to the runtime `$m`.
macro_rules! with_positions {
    ($m:expr, $s:ident . $f:ident, $($arg:expr),*) => {
        match $m {
            1 => $s.$f::<1>($($arg),*),
            2 => $s.$f::<2>($($arg),*),
            3 => $s.$f::<3>($($arg),*),
            4 => $s.$f::<4>($($arg),*),
            5 => $s.$f::<5>($($arg),*),
            6 => $s.$f::<6>($($arg),*),
            7 => $s.$f::<7>($($arg),*),
            _ => $s.$f::<8>($($arg),*),
        }
    };
}

/// Where a block of positions writes: `out[(o0 + p * ostride) * cp + channel]`.
struct Dest<'o> {
    out: &'o mut [f32],
    o0: usize,
    ostride: usize,
    cp: usize,
}

/// One panel's sums for `P` positions (the first `w` channels used).
type Sums<const P: usize> = [[f32; PANEL]; P];

impl F32Layer<'_> {
    /// Writes `bias + sum`, activated, for channels `q0..q0 + w` of `P` positions.
    #[inline(always)]
    fn emit<const P: usize, const W: usize>(
        &self,
        d: &[[f32; W]; P],
        q0: usize,
        w: usize,
        dest: &mut Dest<'_>,
    ) {
        let bias: [f32; W] = core::array::from_fn(|j| self.bias.f32_at(q0 + j));
        let activation = if self.final_layer {
            Activation::Identity
        } else {
            self.activation
        };
        for (p, dp) in d.iter().enumerate() {
            let at = (dest.o0 + p * dest.ostride) * dest.cp + q0;
            let Some(o) = dest.out.get_mut(at..at + w) else {
                continue;
            };
            let sums = core::array::from_fn::<f32, W, _>(|j| bias[j] + dp[j]);
            let o = o.iter_mut().zip(sums);
            match activation {
                Activation::Relu => o.for_each(|(o, v)| *o = relu(v)),
                Activation::LeakyRelu => o.for_each(|(o, v)| *o = leaky(v)),
                _ => o.for_each(|(o, v)| *o = v),
            }
        }
    }

    /// `P` positions of one panel (channels `q0..q0 + w`): the sums and their output. Out of
    /// line, with the microkernel inlined, so that the sums go from registers to the output.
    #[allow(clippy::too_many_arguments)]
    #[inline(never)]
    fn panel<const P: usize>(
        &self,
        planes: &[&[f32]; 3],
        runs: &Runs,
        stride: usize,
        panel: &[u8],
        q0: usize,
        w: usize,
        dest: &mut Dest<'_>,
    ) {
        let runs = runs.as_slice();
        match w {
            16 => {
                let d = panel_f32::<P, 16>(planes, runs, stride, panel);
                self.emit::<P, 16>(&d, q0, w, dest);
            }
            #[cfg(all(target_arch = "x86_64", target_feature = "avx", target_feature = "fma"))]
            8 if self.rgb_input => {
                let d = super::x86::panel_f32_rgb::<P>(planes, runs, stride, panel);
                self.emit::<P, 8>(&d, q0, w, dest);
            }
            8 => {
                let d = panel_f32::<P, 8>(planes, runs, stride, panel);
                self.emit::<P, 8>(&d, q0, w, dest);
            }
            1 => {
                let d = block_f32::<P, 1>(planes, runs, stride, [panel]);
                self.emit::<P, 1>(&d, q0, w, dest);
            }
            _ => {
                let d: Sums<P> = panel_f32_any::<P>(planes, runs, stride, panel, w);
                self.emit::<P, PANEL>(&d, q0, w, dest);
            }
        }
    }

    /// `P` positions of `Q` full panels (channels `q0..q0 + 16 Q`), for blocks too small to
    /// keep one panel's FMA chains busy: the same sums as [`Self::panel`], so the same bits.
    #[cfg(all(target_arch = "x86_64", target_feature = "avx", target_feature = "fma"))]
    #[inline(never)]
    fn panels<const P: usize, const Q: usize>(
        &self,
        planes: &[&[f32]; 3],
        runs: &Runs,
        stride: usize,
        q0: usize,
        dest: &mut Dest<'_>,
    ) {
        let red = self.weight.cols;
        let bytes = |q: usize| {
            let at = 4 * (q0 + q * PANEL) * red;
            self.weight
                .bytes
                .get(at..at + 4 * PANEL * red)
                .unwrap_or(&[])
        };
        let d = super::x86::panels_f32_fma::<P, Q>(
            planes,
            runs.as_slice(),
            stride,
            core::array::from_fn(bytes),
        );
        for (q, dq) in d.iter().enumerate() {
            self.emit::<P, PANEL>(dq, q0 + q * PANEL, PANEL, dest);
        }
    }

    /// Computes every output channel of `n` positions (at most [`BLOCK_F32`]) whose runs are
    /// `runs` shifted by `p * stride` for position `p`, writing position `p`'s channels at
    /// `out[(o0 + p * ostride) * cp..][..cp]` (padding channels set to 0). Each weight panel
    /// is applied to the positions in register blocks of [`positions_per_panel`]; on x86-64
    /// with FMA, a last block of one or two positions takes several full panels at once
    /// ([`Self::panels`]).
    #[allow(clippy::too_many_arguments)]
    pub fn positions(
        &self,
        planes: &[&[f32]; 3],
        runs: &Runs,
        stride: usize,
        n: usize,
        out: &mut [f32],
        o0: usize,
        ostride: usize,
        cp: usize,
    ) {
        let (rows, red) = (self.weight.rows, self.weight.cols);
        let n = n.min(BLOCK_F32);
        let dest = Dest {
            out,
            o0,
            ostride,
            cp,
        };
        // Positions `small..n` (at most two) are left to the multi-panel pass below.
        let pmax = positions_per_panel(PANEL);
        let multi = cfg!(all(
            target_arch = "x86_64",
            target_feature = "avx",
            target_feature = "fma"
        )) && rows >= 2 * PANEL
            && n % pmax <= 2;
        let small = if multi { n - n % pmax } else { n };
        let mut q0 = 0;
        while q0 < rows {
            let w = (rows - q0).min(PANEL);
            let panel = self
                .weight
                .bytes
                .get(4 * q0 * red..4 * (q0 + w) * red)
                .unwrap_or(&[]);
            let pmax = positions_per_panel(w);
            // Full panels leave their small last block to the multi-panel pass.
            let end = if w == PANEL { small } else { n };
            let mut p0 = 0;
            while p0 < end {
                let m = (end - p0).min(pmax);
                // Positions from p0 on: the same runs on planes shifted by p0 positions.
                let shift = p0 * stride;
                let shifted = planes.map(|p| p.get(shift..).unwrap_or(&[]));
                let mut d = Dest {
                    out: &mut *dest.out,
                    o0: o0 + p0 * ostride,
                    ostride,
                    cp,
                };
                with_positions!(m, self.panel, &shifted, runs, stride, panel, q0, w, &mut d);
                p0 += m;
            }
            q0 += w;
        }
        #[cfg(all(target_arch = "x86_64", target_feature = "avx", target_feature = "fma"))]
        if small < n {
            let shift = small * stride;
            let shifted = planes.map(|p| p.get(shift..).unwrap_or(&[]));
            let mut d = Dest {
                out: &mut *dest.out,
                o0: o0 + small * ostride,
                ostride,
                cp,
            };
            let full = rows / PANEL;
            let mut q = 0;
            while q < full {
                let (g, q0) = ((full - q).min(4 / (n - small)), q * PANEL);
                match (n - small, g) {
                    (1, 4) => self.panels::<1, 4>(&shifted, runs, stride, q0, &mut d),
                    (1, 3) => self.panels::<1, 3>(&shifted, runs, stride, q0, &mut d),
                    (1, 2) => self.panels::<1, 2>(&shifted, runs, stride, q0, &mut d),
                    (2, 2) => self.panels::<2, 2>(&shifted, runs, stride, q0, &mut d),
                    (2, _) => self.panels::<2, 1>(&shifted, runs, stride, q0, &mut d),
                    _ => self.panels::<1, 1>(&shifted, runs, stride, q0, &mut d),
                }
                q += g;
            }
        }
        for p in 0..n {
            let at = (o0 + p * ostride) * cp;
            if let Some(o) = dest.out.get_mut(at..at + cp) {
                o.iter_mut().skip(rows).for_each(|v| *v = 0.0);
            }
        }
    }
}
