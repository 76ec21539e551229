//! The f32 layer kernel: bias, the runs' dot products, and the activation, for every output
//! channel of one position. BatchNorm is folded into the weights at export.
//!
//! Final layers (the occupancy conv, the pose heads) write their pre-activation; the entry
//! points apply the output function ([`output`]) after an observer has seen it, so the f32
//! and int8 paths expose the same quantity per layer.

use super::dot::{block_f32, panel_f32, panel_f32_any};
#[cfg(mvc_wide)]
use super::x86::wide::Avx512;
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

/// Calls `$s.$f::<N>(args)` with the const `N` equal to the runtime `$m`, for `N` in the
/// listed values (the last one for every larger `$m`).
macro_rules! dispatch {
    ($m:expr, [$($n:literal)*] $last:literal, $s:ident . $f:ident $args:tt) => {
        match $m {
            $($n => $s.$f::<$n> $args,)*
            _ => $s.$f::<$last> $args,
        }
    };
}

/// Position pairs of an 8-channel panel the 512-bit pair kernel keeps in registers (one
/// each).
#[cfg(mvc_wide)]
const PAIRS: usize = 8;

/// Positions of a 16-channel panel the 512-bit kernel keeps in registers (one each).
pub const WIDE_POSITIONS: usize = 12;

/// The 512-bit kernels' token where the build can have them, else nothing.
#[cfg(mvc_wide)]
type Wide = Avx512;
#[cfg(not(mvc_wide))]
type Wide = ();

/// Where a block of positions writes: `out[(o0 + p * ostride) * cp + channel]`.
struct Dest<'o> {
    out: &'o mut [f32],
    o0: usize,
    ostride: usize,
    cp: usize,
}

impl Dest<'_> {
    /// Where the block's positions from `p` on write.
    fn from(&mut self, p: usize) -> Dest<'_> {
        Dest {
            out: &mut *self.out,
            o0: self.o0 + p * self.ostride,
            ..*self
        }
    }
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
            debug_assert!(
                at + w <= dest.out.len(),
                "f32 output channels inside the output"
            );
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
            #[cfg(mvc_fma)]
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
    #[cfg(mvc_fma)]
    #[inline(never)]
    fn panels<const P: usize, const Q: usize>(
        &self,
        planes: &[&[f32]; 3],
        runs: &Runs,
        stride: usize,
        q0: usize,
        dest: &mut Dest<'_>,
    ) {
        let panels = core::array::from_fn(|q| self.panel_bytes(q0 + q * PANEL));
        let d = super::x86::panels_f32_fma::<P, Q>(planes, runs.as_slice(), stride, panels);
        self.emit_panels(&d, q0, dest);
    }

    /// Writes the sums of `Q` full panels from row `q0`, panel by panel.
    #[cfg(mvc_fma)]
    #[inline(always)]
    fn emit_panels<const P: usize, const Q: usize>(
        &self,
        d: &[Sums<P>; Q],
        q0: usize,
        dest: &mut Dest<'_>,
    ) {
        for (q, dq) in d.iter().enumerate() {
            self.emit::<P, PANEL>(dq, q0 + q * PANEL, PANEL, dest);
        }
    }

    /// `P` positions of a full panel in the 512-bit kernel ([`super::x86::wide`]).
    #[cfg(mvc_wide)]
    #[allow(clippy::too_many_arguments)]
    #[inline(never)]
    fn panel_wide<const P: usize>(
        &self,
        t: Avx512,
        planes: &[&[f32]; 3],
        runs: &Runs,
        stride: usize,
        panel: &[u8],
        q0: usize,
        dest: &mut Dest<'_>,
    ) {
        let d = super::x86::wide::panel16::<P>(t, planes, runs.as_slice(), stride, panel);
        self.emit::<P, PANEL>(&d, q0, PANEL, dest);
    }

    /// `2 N` adjacent positions of an 8-channel panel in pairs, in the 512-bit kernel
    /// ([`super::x86::wide::pairs`]: runs of `T` pixels of `CP` values, `C` of them summed).
    #[cfg(mvc_wide)]
    #[inline(never)]
    fn pairs<const N: usize, const T: usize, const CP: usize, const C: usize>(
        &self,
        t: Avx512,
        planes: &[&[f32]; 3],
        runs: &Runs,
        panel: &[u8],
        dest: &mut Dest<'_>,
    ) {
        let d = super::x86::wide::pairs::<N, T, CP, C>(t, planes, runs.as_slice(), panel);
        for (j, pair) in d.iter().enumerate() {
            let (lo, hi) = pair.split_at(8);
            debug_assert!(
                lo.len() == 8 && hi.len() == 8,
                "a pair is two 8-lane halves"
            );
            let two: [[f32; 8]; 2] = [
                lo.try_into().unwrap_or([0.0; 8]),
                hi.try_into().unwrap_or([0.0; 8]),
            ];
            self.emit::<2, 8>(&two, 0, 8, &mut dest.from(2 * j));
        }
    }

    /// Positions `0..n` (adjacent, stride `CP`) of an 8-channel panel in pairs, up to
    /// [`PAIRS`] pairs at a time; returns how many were computed (the last one is left if
    /// `n` is odd).
    #[cfg(mvc_wide)]
    #[allow(clippy::too_many_arguments)]
    fn pair_block<const T: usize, const CP: usize, const C: usize>(
        &self,
        t: Avx512,
        planes: &[&[f32]; 3],
        runs: &Runs,
        n: usize,
        panel: &[u8],
        dest: &mut Dest<'_>,
    ) -> usize {
        let pairs = n / 2;
        let mut j0 = 0;
        while j0 < pairs {
            let k = (pairs - j0).min(PAIRS);
            let shift = 2 * j0 * CP;
            let p = &planes.map(|p| {
                debug_assert!(
                    p.is_empty() || shift <= p.len(),
                    "pair block inside its plane"
                );
                p.get(shift..).unwrap_or(&[])
            });
            let d = &mut dest.from(2 * j0);
            match k {
                1 => self.pairs::<1, T, CP, C>(t, p, runs, panel, d),
                2 => self.pairs::<2, T, CP, C>(t, p, runs, panel, d),
                3 => self.pairs::<3, T, CP, C>(t, p, runs, panel, d),
                4 => self.pairs::<4, T, CP, C>(t, p, runs, panel, d),
                5 => self.pairs::<5, T, CP, C>(t, p, runs, panel, d),
                6 => self.pairs::<6, T, CP, C>(t, p, runs, panel, d),
                7 => self.pairs::<7, T, CP, C>(t, p, runs, panel, d),
                _ => self.pairs::<8, T, CP, C>(t, p, runs, panel, d),
            }
            j0 += k;
        }
        2 * pairs
    }

    /// `P` positions of `Q` full panels in the 512-bit kernel.
    #[cfg(mvc_wide)]
    #[inline(never)]
    fn panels_wide<const P: usize, const Q: usize>(
        &self,
        t: Avx512,
        planes: &[&[f32]; 3],
        runs: &Runs,
        stride: usize,
        q0: usize,
        dest: &mut Dest<'_>,
    ) {
        let panels = core::array::from_fn(|q| self.panel_bytes(q0 + q * PANEL));
        let d = super::x86::wide::panels16::<P, Q>(t, planes, runs.as_slice(), stride, panels);
        self.emit_panels(&d, q0, dest);
    }

    /// The bytes of the full panel starting at row `q0`.
    #[cfg(mvc_fma)]
    fn panel_bytes(&self, q0: usize) -> &[u8] {
        let red = self.weight.cols;
        let at = 4 * q0 * red;
        debug_assert!(
            at + 4 * PANEL * red <= self.weight.bytes.len(),
            "full f32 panel inside the weights"
        );
        self.weight
            .bytes
            .get(at..at + 4 * PANEL * red)
            .unwrap_or(&[])
    }

    /// Computes every output channel of the `n` positions of `work` (at most [`BLOCK_F32`]),
    /// writing position `p`'s channels at `out[(o0 + p * ostride) * cp..][..cp]` (`place`;
    /// padding channels set to 0). Each weight panel
    /// is applied to the positions in register blocks of [`positions_per_panel`]; on x86-64
    /// with FMA, a last block of one to three positions takes several full panels at once
    /// (`panels`), and where the CPU has AVX-512 the full panels run in its 512-bit
    /// registers, [`WIDE_POSITIONS`] positions at a time.
    pub fn positions(&self, work: super::Work<'_, f32>, out: &mut [f32], place: super::Place) {
        let super::Work {
            planes,
            runs,
            stride,
            n,
        } = work;
        let super::Place { o0, ostride, cp } = place;
        let rows = self.weight.rows;
        let n = n.min(BLOCK_F32);
        let mut dest = Dest {
            out,
            o0,
            ostride,
            cp,
        };
        #[cfg(mvc_wide)]
        let wide = Avx512::get();
        #[cfg(not(mvc_wide))]
        let wide: Option<Wide> = None;
        // Full panels leave a small last block (positions `main..n`) to a multi-panel pass.
        let rest = match wide {
            // Blocks of balanced sizes (`panel_positions`): only a whole block of one to
            // three positions is small.
            Some(_) if n > 3 => 0,
            Some(_) => n,
            None => n % positions_per_panel(PANEL),
        };
        let main = if cfg!(mvc_fma) && rows >= 2 * PANEL && rest <= 3 {
            n - rest
        } else {
            n
        };
        let mut q0 = 0;
        while q0 < rows {
            let w = (rows - q0).min(PANEL);
            let end = if w == PANEL { main } else { n };
            self.panel_positions(wide, planes, runs, stride, end, q0, w, &mut dest.from(0));
            q0 += w;
        }
        #[cfg(mvc_fma)]
        if main < n {
            let shift = main * stride;
            let shifted = planes.map(|p| {
                debug_assert!(
                    p.is_empty() || shift <= p.len(),
                    "tail block inside its plane"
                );
                p.get(shift..).unwrap_or(&[])
            });
            let mut d = dest.from(main);
            self.multi_panel(wide, &shifted, runs, stride, n - main, &mut d);
        }
        for p in (0..n).filter(|_| cp > rows) {
            let at = (o0 + p * ostride) * cp;
            if let Some(o) = dest.out.get_mut(at..at + cp) {
                o.iter_mut().skip(rows).for_each(|v| *v = 0.0);
            }
        }
    }

    /// Positions `0..n` of the panel of width `w` at row `q0`, in register blocks.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn panel_positions(
        &self,
        wide: Option<Wide>,
        planes: &[&[f32]; 3],
        runs: &Runs,
        stride: usize,
        n: usize,
        q0: usize,
        w: usize,
        dest: &mut Dest<'_>,
    ) {
        let red = self.weight.cols;
        debug_assert!(
            4 * (q0 + w) * red <= self.weight.bytes.len(),
            "f32 panel inside the weights"
        );
        let panel = self
            .weight
            .bytes
            .get(4 * q0 * red..4 * (q0 + w) * red)
            .unwrap_or(&[]);
        let pmax = match wide {
            Some(_) if w == PANEL => WIDE_POSITIONS,
            _ => positions_per_panel(w),
        };
        // With 512-bit registers, blocks of balanced sizes (30 positions as 10 + 10 + 10, not
        // 12 + 12 + 6): a block of fewer than 8 leaves FMA units idle.
        let balanced = wide.is_some() && w == PANEL;
        let mut p0 = 0;
        // 8-channel panels over adjacent positions whose runs are whole pixels (the RGB
        // layer, the last transposed conv): pairs of positions in 512-bit registers.
        #[cfg(mvc_wide)]
        if let Some(t) = wide
            && w == 8
        {
            let len = |l: usize| runs.as_slice().iter().all(|r| r.len == l);
            // The pair kernel for this run shape, if it has one.
            #[allow(clippy::type_complexity)]
            let block: Option<
                fn(&Self, Avx512, &[&[f32]; 3], &Runs, usize, &[u8], &mut Dest<'_>) -> usize,
            > = match (stride, self.rgb_input) {
                (4, true) if len(12) => Some(Self::pair_block::<3, 4, 3>),
                (4, false) if len(12) => Some(Self::pair_block::<3, 4, 4>),
                (8, false) if len(24) => Some(Self::pair_block::<3, 8, 8>),
                (8, false) if len(16) => Some(Self::pair_block::<2, 8, 8>),
                (16, false) if len(32) => Some(Self::pair_block::<2, 16, 16>),
                _ => None,
            };
            if let Some(block) = block {
                p0 = block(self, t, planes, runs, n, panel, dest);
            }
        }
        while p0 < n {
            let m = if balanced {
                let left = n - p0;
                left.div_ceil(left.div_ceil(pmax))
            } else {
                (n - p0).min(pmax)
            };
            // Positions from p0 on: the same runs on planes shifted by p0 positions.
            let shift = p0 * stride;
            let shifted = planes.map(|p| {
                debug_assert!(
                    p.is_empty() || shift <= p.len(),
                    "position block inside its plane"
                );
                p.get(shift..).unwrap_or(&[])
            });
            let mut d = dest.from(p0);
            match wide {
                #[cfg(mvc_wide)]
                Some(t) if w == PANEL => {
                    let d = &mut d;
                    let p = &shifted;
                    dispatch!(
                        m, [1 2 3 4 5 6 7 8 9 10 11] 12,
                        self.panel_wide(t, p, runs, stride, panel, q0, d)
                    )
                }
                _ => dispatch!(
                    m, [1 2 3 4 5 6 7] 8, self.panel(&shifted, runs, stride, panel, q0, w, &mut d)
                ),
            }
            p0 += m;
        }
    }

    /// A block of one to three positions over every full panel, several panels at a time.
    #[cfg(mvc_fma)]
    fn multi_panel(
        &self,
        wide: Option<Wide>,
        planes: &[&[f32]; 3],
        runs: &Runs,
        stride: usize,
        m: usize,
        d: &mut Dest<'_>,
    ) {
        let full = self.weight.rows / PANEL;
        let mut q = 0;
        while q < full {
            let left = full - q;
            let q0 = q * PANEL;
            #[cfg(mvc_wide)]
            if let Some(t) = wide {
                // Up to 12 sums in 512-bit registers.
                let g = match (m, left) {
                    (1, 8..) => 8,
                    (_, 4..) => 4,
                    (_, 2..) => 2,
                    _ => 1,
                };
                let s = self;
                match (m, g) {
                    (1, 8) => s.panels_wide::<1, 8>(t, planes, runs, stride, q0, d),
                    (1, 4) => s.panels_wide::<1, 4>(t, planes, runs, stride, q0, d),
                    (1, 2) => s.panels_wide::<1, 2>(t, planes, runs, stride, q0, d),
                    (1, _) => s.panels_wide::<1, 1>(t, planes, runs, stride, q0, d),
                    (2, 4) => s.panels_wide::<2, 4>(t, planes, runs, stride, q0, d),
                    (2, 2) => s.panels_wide::<2, 2>(t, planes, runs, stride, q0, d),
                    (2, _) => s.panels_wide::<2, 1>(t, planes, runs, stride, q0, d),
                    (_, 4) => s.panels_wide::<3, 4>(t, planes, runs, stride, q0, d),
                    (_, 2) => s.panels_wide::<3, 2>(t, planes, runs, stride, q0, d),
                    _ => s.panels_wide::<3, 1>(t, planes, runs, stride, q0, d),
                }
                q += g;
                continue;
            }
            // Up to 8 sums in 256-bit registers (two per panel and position).
            let g = left.min(4 / m.max(1)).max(1);
            match (m, g) {
                (1, 4) => self.panels::<1, 4>(planes, runs, stride, q0, d),
                (1, 3) => self.panels::<1, 3>(planes, runs, stride, q0, d),
                (1, 2) => self.panels::<1, 2>(planes, runs, stride, q0, d),
                (1, _) => self.panels::<1, 1>(planes, runs, stride, q0, d),
                (2, 2) => self.panels::<2, 2>(planes, runs, stride, q0, d),
                (2, _) => self.panels::<2, 1>(planes, runs, stride, q0, d),
                _ => self.panels::<3, 1>(planes, runs, stride, q0, d),
            }
            q += g;
        }
    }
}
