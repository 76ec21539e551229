//! Quantization of packed layers into the int8 blob's tensors (TFLite-style):
//! - weights per output row, symmetric: `s_w = max |W_r| / 127`, `q = round(W / s_w)`;
//! - activations per tensor, asymmetric over the calibrated range `[lo, hi]` (widened to hold
//!   0): `s = (hi - lo) / 255`, `z = round(-128 - lo / s)`;
//! - bias `round(b / (s_in s_w))` in i32; requantization `s_in s_w / s_out = M 2^-n` with
//!   `M` in `[2^30, 2^31)` ([`multiplier`]); LeakyReLU's negative side with the slope folded in;
//! - final layers: a symmetric 16-bit pre-activation (`s = max |x| / 32767`) and a 257-entry
//!   table of the output function (`mvc_infer::kernels::lut`);
//! - the input: a `[3, 256]` table from pixel values to `q - z` of the normalised image.

use std::collections::HashMap;

use anyhow::{Result, bail};
use mvc_infer::arch::{Activation, LEAKY_SLOPE, Op, PoseHead};
use mvc_infer::model::format::NET_LEVEL;
use mvc_infer::model::layout::f32_weight_index;
use mvc_infer::model::{ModelConfig, Net, Role, is_final};

use super::blob::TensorOut;
use super::pack::{PackedLayer, layers_of};

/// An activation's quantization: `real = (q - zero_point) * scale`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ActQuant {
    /// Scale.
    pub scale: f64,
    /// Zero point, in `[-128, 127]`.
    pub zero_point: i32,
}

/// The asymmetric int8 quantization of the range `[lo, hi]` (widened to hold 0).
pub fn asymmetric(lo: f64, hi: f64) -> ActQuant {
    let (lo, hi) = (lo.min(0.0), hi.max(0.0));
    let scale = ((hi - lo) / 255.0).max(1e-8);
    let zero_point = (-128.0 - lo / scale).round().clamp(-128.0, 127.0) as i32;
    ActQuant { scale, zero_point }
}

/// `m = M 2^-n` with `M` in `[2^30, 2^31)` and `n` in `1..=62` (a multiplier too small for
/// that is rounded at `n = 62`, possibly to 0; one too large is clamped); `n` as the blob
/// stores it, an `i8`.
pub fn multiplier(m: f64) -> (i32, i8) {
    if m.is_nan() || m <= 0.0 {
        return (0, 31);
    }
    // m = f 2^e, f in [0.5, 1).
    let e = m.log2().floor() as i32 + 1;
    let mut n = 31 - e;
    let mut big = (m * 2f64.powi(n)).round();
    if big >= 2f64.powi(31) {
        big /= 2.0;
        n -= 1;
    }
    if n > 62 {
        return ((m * 2f64.powi(62)).round() as i32, 62);
    }
    if n < 1 {
        return (i32::MAX, 1);
    }
    // (`n` is in `1..=62` here.)
    (big as i32, n as i8)
}

/// The output function a final layer's table holds, and whether its input is `max - v`
/// (the softmax's exponentials) rather than `v + 32768`.
fn final_function(act: Activation, head: Option<PoseHead>) -> (fn(f64) -> f64, bool) {
    match (act, head) {
        (_, Some(PoseHead::Logits)) => (|d: f64| (-d).exp(), true),
        (Activation::Sigmoid, _) => (|x: f64| 1.0 / (1.0 + (-x).exp()), false),
        _ => (|x: f64| (x.tanh() + 1.0) / 2.0, false),
    }
}

/// The 257-entry table of a final layer of pre-activation scale `s`.
pub fn table(act: Activation, head: Option<PoseHead>, s: f64) -> Vec<u16> {
    let (g, unsigned) = final_function(act, head);
    (0..=256)
        .map(|i| {
            let u = 256.0 * i as f64;
            let x = if unsigned { u * s } else { (u - 32768.0) * s };
            (65535.0 * g(x)).round().clamp(0.0, 65535.0) as u16
        })
        .collect()
}

/// The range of the normalised input `pixel * a + b` over pixels 0..=255, all channels.
pub fn input_range(config: &ModelConfig) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for c in 0..3 {
        for p in [0.0, 255.0] {
            let x = p * f64::from(config.input_scale[c]) + f64::from(config.input_offset[c]);
            lo = lo.min(x);
            hi = hi.max(x);
        }
    }
    (lo, hi)
}

/// The int8 tensors of one network, from its packed layers and the calibrated ranges of each
/// layer's output (pre-activation for final layers), keyed by list index.
///
/// # Errors
/// When a layer has no calibrated range.
pub fn int8_tensors(
    config: &ModelConfig,
    net: Net,
    packed: &[PackedLayer],
    ranges: &HashMap<usize, (f64, f64)>,
) -> Result<Vec<TensorOut>> {
    let mut out = Vec::new();
    let (lo, hi) = input_range(config);
    let input = asymmetric(lo, hi);
    let mut table_in = Vec::with_capacity(768);
    for c in 0..3 {
        for p in 0..256 {
            let x = p as f64 * f64::from(config.input_scale[c]) + f64::from(config.input_offset[c]);
            let q = ((x / input.scale).round() + f64::from(input.zero_point)).clamp(-128.0, 127.0);
            table_in.push((q as i32 - input.zero_point) as i16);
        }
    }
    let level = usize::from(NET_LEVEL);
    out.push(TensorOut::i16(
        net,
        level,
        Role::InputTable,
        [3, 256],
        &table_in,
    ));
    out.push(TensorOut::f32(
        net,
        level,
        Role::InputScale,
        [1, 1],
        &[input.scale as f32],
    ));
    out.push(TensorOut::i32(
        net,
        level,
        Role::InputZeroPoint,
        [1, 1],
        &[input.zero_point],
    ));

    let encoder = config.net.pose_layers().len();
    let heads: Vec<PoseHead> = config.net.pose_heads().iter().map(|(h, _)| *h).collect();
    let mut s_in = input.scale;
    let mut s_feature = input.scale;
    let mut packed_iter = packed.iter();
    for (i, layer) in layers_of(config, net) {
        if matches!(layer.op, Op::MaxPool2d { .. }) {
            continue;
        }
        let Some(p) = packed_iter.next() else {
            bail!("{net:?}: fewer packed layers than layers");
        };
        let head = (net == Net::Pose && i >= encoder)
            .then(|| heads.get(i - encoder).copied())
            .flatten();
        let s_layer_in = if head.is_some() { s_feature } else { s_in };
        let Some(&(lo, hi)) = ranges.get(&i) else {
            bail!("{net:?} layer {i}: no calibrated range");
        };
        let final_layer = is_final(net, i, config);
        let (s_out, zp) = if final_layer {
            ((lo.abs().max(hi.abs()) / 32767.0).max(1e-8), 0)
        } else {
            let q = asymmetric(lo, hi);
            (q.scale, q.zero_point)
        };
        let (rows, red) = (p.layout.rows, p.layout.reduction);
        let mut wq = vec![0i8; rows * red];
        let mut bias = vec![0i32; rows];
        let mut mult = vec![0i32; rows];
        let mut shift = vec![0i8; rows];
        let mut nmult = vec![0i32; rows];
        let mut nshift = vec![0i8; rows];
        for r in 0..rows {
            let row = &p.weight[r * red..(r + 1) * red];
            let max = row.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let sw = if max > 0.0 { max / 127.0 } else { 1.0 };
            for (q, &w) in wq[r * red..(r + 1) * red].iter_mut().zip(row) {
                *q = (w / sw).round().clamp(-127.0, 127.0) as i8;
            }
            let acc_scale = s_layer_in * sw;
            bias[r] = (p.bias[r] / acc_scale)
                .round()
                .clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32;
            (mult[r], shift[r]) = multiplier(acc_scale / s_out);
            (nmult[r], nshift[r]) = multiplier(acc_scale * f64::from(LEAKY_SLOPE) / s_out);
        }
        out.push(TensorOut::i8(net, i, Role::Weight, [rows, red], &wq));
        out.push(TensorOut::i32(net, i, Role::Bias, [rows, 1], &bias));
        out.push(TensorOut::i32(net, i, Role::Multiplier, [rows, 1], &mult));
        out.push(TensorOut::i8(net, i, Role::Shift, [rows, 1], &shift));
        if layer.activation == Activation::LeakyRelu && !final_layer {
            out.push(TensorOut::i32(
                net,
                i,
                Role::NegMultiplier,
                [rows, 1],
                &nmult,
            ));
            out.push(TensorOut::i8(net, i, Role::NegShift, [rows, 1], &nshift));
        }
        out.push(TensorOut::f32(
            net,
            i,
            Role::OutputScale,
            [1, 1],
            &[s_out as f32],
        ));
        if final_layer {
            out.push(TensorOut::u16(
                net,
                i,
                Role::Table,
                [257, 1],
                &table(layer.activation, head, s_out),
            ));
        } else {
            out.push(TensorOut::i32(net, i, Role::OutputZeroPoint, [1, 1], &[zp]));
        }
        if head.is_none() {
            s_in = s_out;
            if net == Net::Pose && i + 1 == encoder {
                s_feature = s_out;
            }
        }
    }
    Ok(out)
}

/// The f32 tensors of one network.
pub fn f32_tensors(net: Net, packed: &[PackedLayer]) -> Vec<TensorOut> {
    let mut out = Vec::new();
    for p in packed {
        // Stored in the f32 panel layout (the packed matrix is row after row).
        let (rows, red) = (p.layout.rows, p.layout.reduction);
        let mut w = vec![0.0f32; rows * red];
        for (i, &v) in p.weight.iter().enumerate().take(rows * red) {
            w[f32_weight_index(rows, red, i / red, i % red)] = v as f32;
        }
        let b: Vec<f32> = p.bias.iter().map(|&v| v as f32).collect();
        out.push(TensorOut::f32(
            net,
            p.index,
            Role::Weight,
            [p.layout.rows, p.layout.reduction],
            &w,
        ));
        out.push(TensorOut::f32(
            net,
            p.index,
            Role::Bias,
            [p.layout.rows, 1],
            &b,
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn multipliers_represent_the_scale() {
        for m in [1e-9, 3.7e-5, 0.0123, 0.5, 0.75, 0.999_999_9, 1.0, 17.0] {
            let (mm, n) = multiplier(m);
            assert!((1..=62).contains(&n));
            let back = f64::from(mm) / 2f64.powi(i32::from(n));
            assert!(
                (back - m).abs() <= m * 1e-9 + 2f64.powi(-62),
                "{m} -> {mm} {n}"
            );
            if n < 62 {
                assert!(mm >= 1 << 30, "{m}");
            }
        }
        let q = asymmetric(0.0, 6.0);
        assert_eq!(q.zero_point, -128);
        let q = asymmetric(-1.0, 1.0);
        assert!(q.zero_point == 0 || q.zero_point == -1);
        let t = table(Activation::Occupancy, None, 1e-3);
        assert_eq!(t.len(), 257);
        assert_eq!(t[128], 32768);
        assert!(t.windows(2).all(|w| w[0] <= w[1]));
    }
}
