//! The architecture and camera config a blob carries (so a device needs nothing but the
//! blob): the network sizes of [`NetConfig`], the default intrinsics of the observations, the
//! depth samples and background settings of the consistency loss, and the input image's
//! normalisation `x = pixel * input_scale[c] + input_offset[c]`.
//!
//! Stored as [`CONFIG_LEN`] bytes of little-endian `u32` and `f32` words, in the order of
//! [`ModelConfig::to_bytes`]. Decoding and validating use integer operations only (floats are
//! checked through their bit patterns), so the int8 path needs no floating point.

use crate::arch::{DECODER_UPSAMPLES, ENCODER_BLOCKS, NetConfig};
use crate::consistency::{
    self, DEFAULT_BACKGROUND_DEPTH, DEFAULT_BACKGROUND_WEIGHT, DEFAULT_DEPTH_RANGE,
    DEFAULT_DEPTH_SAMPLE_COUNT, DepthSamples, MAX_DEPTH_SAMPLES, RaySettings,
};
use crate::error::Error;
use crate::geometry::Intrinsics;

/// The pixel value that is 1 at the networks' input: the trainer feeds `pixel / PIXEL_MAX`,
/// and a blob's default normalisation is `pixel * INPUT_SCALE` (the same to within an ulp).
pub const PIXEL_MAX: f32 = 255.0;
/// The default [`ModelConfig::input_scale`] of every channel: `1 / PIXEL_MAX`.
pub const INPUT_SCALE: f32 = 1.0 / PIXEL_MAX;

/// Words in the config block.
const WORDS: usize = 34;
/// Bytes of the config block.
pub const CONFIG_LEN: usize = WORDS * 4;

/// Everything a blob says about the networks and the camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelConfig {
    /// The network sizes.
    pub net: NetConfig,
    /// The camera of the observation images (depth, mask).
    pub intrinsics: Intrinsics,
    /// Nearest depth sample of the consistency loss.
    pub depth_near: f32,
    /// Farthest depth sample.
    pub depth_far: f32,
    /// Number of depth samples per ray.
    pub depth_count: usize,
    /// Depth of pixels that see no object.
    pub background_depth: f32,
    /// Weight of background pixels in the loss.
    pub background_weight: f32,
    /// Input normalisation: `x = pixel * input_scale[c] + input_offset[c]` for channel `c`
    /// (pixel values 0..=255).
    pub input_scale: [f32; 3],
    /// See `input_scale`.
    pub input_offset: [f32; 3],
}

impl ModelConfig {
    /// A config with the project's defaults around network sizes `net`: the default
    /// intrinsics, 80 depth samples in [2, 6], background depth 20 and weight 0.2, and pixels
    /// scaled to [0, 1].
    pub const fn new(net: NetConfig) -> ModelConfig {
        ModelConfig {
            net,
            intrinsics: Intrinsics::DEFAULT,
            depth_near: DEFAULT_DEPTH_RANGE.0,
            depth_far: DEFAULT_DEPTH_RANGE.1,
            depth_count: DEFAULT_DEPTH_SAMPLE_COUNT,
            background_depth: DEFAULT_BACKGROUND_DEPTH,
            background_weight: DEFAULT_BACKGROUND_WEIGHT,
            input_scale: [INPUT_SCALE; 3],
            input_offset: [0.0; 3],
        }
    }

    /// The config's bytes.
    pub fn to_bytes(&self) -> [u8; CONFIG_LEN] {
        let n = &self.net;
        let k = &self.intrinsics;
        let mut w = [0u32; WORDS];
        let mut i = 0;
        let mut put = |v: u32| {
            if let Some(slot) = w.get_mut(i) {
                *slot = v;
            }
            i += 1;
        };
        put(n.image_size as u32);
        n.encoder_channels.iter().for_each(|&c| put(c as u32));
        n.feature_sizes.iter().for_each(|&c| put(c as u32));
        n.decoder_channels.iter().for_each(|&c| put(c as u32));
        put(n.hypotheses as u32);
        put(u32::from(n.predict_translation));
        put(n.elevation_min.to_bits());
        put(n.elevation_range.to_bits());
        [k.fu, k.fv, k.u0, k.v0]
            .iter()
            .for_each(|v| put(v.to_bits()));
        put(k.width as u32);
        put(k.height as u32);
        put(self.depth_near.to_bits());
        put(self.depth_far.to_bits());
        put(self.depth_count as u32);
        put(self.background_depth.to_bits());
        put(self.background_weight.to_bits());
        self.input_scale.iter().for_each(|v| put(v.to_bits()));
        self.input_offset.iter().for_each(|v| put(v.to_bits()));
        let mut b = [0u8; CONFIG_LEN];
        for (chunk, v) in b.chunks_exact_mut(4).zip(w.iter()) {
            chunk.copy_from_slice(&v.to_le_bytes());
        }
        b
    }

    /// Decodes and validates a config.
    ///
    /// # Errors
    /// [`Error::Truncated`] for fewer than [`CONFIG_LEN`] bytes, [`Error::InvalidConfig`] for
    /// any field out of range (see [`ModelConfig::validate`]).
    pub fn from_bytes(b: &[u8]) -> Result<ModelConfig, Error> {
        let b = b.get(..CONFIG_LEN).ok_or(Error::Truncated {
            needed: CONFIG_LEN,
            actual: b.len(),
        })?;
        let mut w = [0u32; WORDS];
        for (v, chunk) in w.iter_mut().zip(b.chunks_exact(4)) {
            *v = u32::from_le_bytes([chunk[0], chunk[1], chunk[2], chunk[3]]);
        }
        let mut it = w.iter().copied();
        let mut next = || it.next().unwrap_or(0);
        let mut u = || next() as usize;
        let image_size = u();
        let encoder_channels: [usize; ENCODER_BLOCKS] = core::array::from_fn(|_| u());
        let feature_sizes: [usize; 2] = core::array::from_fn(|_| u());
        let decoder_channels: [usize; DECODER_UPSAMPLES + 1] = core::array::from_fn(|_| u());
        let hypotheses = u();
        let flag = u();
        let mut f = || f32::from_bits(u() as u32);
        let elevation_min = f();
        let elevation_range = f();
        let (fu, fv, u0, v0) = (f(), f(), f(), f());
        let mut u = || next() as usize;
        let (width, height) = (u(), u());
        let mut f = || f32::from_bits(next());
        let depth_near = f();
        let depth_far = f();
        let depth_count = next() as usize;
        let mut f = || f32::from_bits(next());
        let background_depth = f();
        let background_weight = f();
        let input_scale = [f(), f(), f()];
        let input_offset = [f(), f(), f()];
        if flag > 1 {
            return Err(Error::InvalidConfig);
        }
        let config = ModelConfig {
            net: NetConfig {
                image_size,
                encoder_channels,
                feature_sizes,
                decoder_channels,
                hypotheses,
                elevation_min,
                elevation_range,
                predict_translation: flag == 1,
            },
            intrinsics: Intrinsics {
                fu,
                fv,
                u0,
                v0,
                width,
                height,
            },
            depth_near,
            depth_far,
            depth_count,
            background_depth,
            background_weight,
            input_scale,
            input_offset,
        };
        config.validate()?;
        Ok(config)
    }

    /// Checks every field: the network sizes ([`NetConfig::is_valid`], with at most 64
    /// hypotheses, and every layer's activation and weight count below `2^31`), finite floats, nonzero focal lengths, an image of 1 to 4096 pixels a side,
    /// `near < far`, 1 to [`MAX_DEPTH_SAMPLES`] depth samples, a background weight with a clear
    /// sign bit (`>= +0`).
    ///
    /// # Errors
    /// [`Error::InvalidConfig`].
    pub fn validate(&self) -> Result<(), Error> {
        let n = &self.net;
        let k = &self.intrinsics;
        let floats = [
            n.elevation_min,
            n.elevation_range,
            k.fu,
            k.fv,
            k.u0,
            k.v0,
            self.depth_near,
            self.depth_far,
            self.background_depth,
            self.background_weight,
            self.input_scale[0],
            self.input_scale[1],
            self.input_scale[2],
            self.input_offset[0],
            self.input_offset[1],
            self.input_offset[2],
        ];
        let ok = n.is_valid()
            && sizes_fit(n)
            && floats.iter().all(|v| finite(*v))
            && magnitude_at_least(k.fu, 1e-30)
            && magnitude_at_least(k.fv, 1e-30)
            && (1..=4096).contains(&k.width)
            && (1..=4096).contains(&k.height)
            && order_key(self.depth_near) < order_key(self.depth_far)
            && (1..=MAX_DEPTH_SAMPLES).contains(&self.depth_count)
            && self.background_weight.to_bits() >> 31 == 0;
        if ok {
            Ok(())
        } else {
            Err(Error::InvalidConfig)
        }
    }

    /// The depth samples of the consistency loss: `depth_count` values evenly spaced over
    /// `[depth_near, depth_far]`, held inline.
    ///
    /// # Errors
    /// As [`DepthSamples::evenly_spaced`] (a validated config has none).
    pub fn depth_samples(&self) -> Result<DepthSamples<'static>, Error> {
        DepthSamples::evenly_spaced(self.depth_near, self.depth_far, self.depth_count)
    }

    /// The loss settings of the config: its depth samples and background settings.
    ///
    /// # Errors
    /// As [`ModelConfig::depth_samples`] and [`RaySettings::new`].
    pub fn ray_settings(&self) -> Result<RaySettings<'static>, Error> {
        let depths = self.depth_samples()?;
        consistency::RaySettings::new(depths, self.background_depth, self.background_weight)
    }
}

/// Whether every activation and weight count of both networks (padding included) is below
/// `2^31`, so that the layouts' `usize` arithmetic cannot overflow on 32-bit targets.
fn sizes_fit(n: &NetConfig) -> bool {
    use crate::arch::Op;
    let (shape, pose) = (n.shape_list(), n.pose_list());
    shape
        .as_slice()
        .iter()
        .chain(pose.as_slice())
        .all(|l| match l.op {
            Op::Conv2d { cin, cout, size } => {
                fits(&[size, size, cin.max(cout)]) && fits(&[cin, cout, 9])
            }
            Op::MaxPool2d { channels, size } => fits(&[size, size, channels]),
            Op::Dense { inputs, outputs } => fits(&[inputs, outputs]),
            Op::ConvTranspose3d { cin, cout, size } => {
                fits(&[2 * size, 2 * size, 2 * size, cin.max(cout)]) && fits(&[cin, cout, 64])
            }
            Op::Conv3d { cin, cout, size } => {
                fits(&[size, size, size, cin.max(cout)]) && fits(&[cin, cout, 27])
            }
        })
}

/// Whether the product of `factors`, each plus one, is below `2^31`. (Out of line on wasm32:
/// inlined, its nine calls are 0.5 KB of module.)
#[cfg_attr(target_arch = "wasm32", inline(never))]
fn fits(factors: &[usize]) -> bool {
    factors
        .iter()
        .try_fold(1u64, |acc, &f| acc.checked_mul(f as u64 + 1))
        .is_some_and(|v| v < 1 << 31)
}

/// Whether `v` is finite, from its bits.
pub(crate) fn finite(v: f32) -> bool {
    v.to_bits() & 0x7F80_0000 != 0x7F80_0000
}

/// Whether `|v| >= min` for finite non-negative `min`, from the bits.
fn magnitude_at_least(v: f32, min: f32) -> bool {
    v.to_bits() & 0x7FFF_FFFF >= min.to_bits()
}

/// A key that orders finite floats as `<` does (`-0` before `+0`), from the bits.
fn order_key(v: f32) -> i64 {
    let b = v.to_bits();
    let mag = i64::from(b & 0x7FFF_FFFF);
    if b >> 31 == 1 { -mag - 1 } else { mag }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_validation() {
        let c = ModelConfig {
            net: NetConfig {
                predict_translation: true,
                ..NetConfig::SMALL
            },
            ..ModelConfig::new(NetConfig::PAPER)
        };
        let b = c.to_bytes();
        assert_eq!(ModelConfig::from_bytes(&b).unwrap(), c);
        assert!(ModelConfig::from_bytes(&b[..10]).is_err());
        let mut bad = c;
        bad.depth_far = bad.depth_near;
        assert_eq!(bad.validate(), Err(Error::InvalidConfig));
        let mut bad = c;
        bad.background_weight = -0.5;
        assert_eq!(bad.validate(), Err(Error::InvalidConfig));
        let mut bad = c;
        bad.intrinsics.fu = f32::NAN;
        assert_eq!(bad.validate(), Err(Error::InvalidConfig));
        let mut bad = c;
        bad.net.hypotheses = 0;
        assert_eq!(bad.validate(), Err(Error::InvalidConfig));
        assert!(order_key(-1.0) < order_key(-0.0) && order_key(-0.0) < order_key(0.0));
        assert!(order_key(0.5) < order_key(2.0) && order_key(-3.0) < order_key(-2.0));
        let mut bad = c;
        bad.net.image_size = 4096;
        bad.net.encoder_channels = [4096; 5];
        assert!(
            bad.net.is_valid(),
            "valid sizes, but too large for 32-bit layouts"
        );
        assert_eq!(bad.validate(), Err(Error::InvalidConfig));
        let s = c.ray_settings().unwrap();
        assert_eq!(s.depths().len(), 80);
        let mut buf = [0.0; 80];
        let by_hand = DepthSamples::linspace(2.0, 6.0, &mut buf).unwrap();
        assert_eq!(s.depths(), by_hand.as_slice());
        let mut most = c;
        most.depth_count = MAX_DEPTH_SAMPLES;
        assert_eq!(
            most.ray_settings().unwrap().depths().len(),
            MAX_DEPTH_SAMPLES
        );
        most.depth_count += 1;
        assert_eq!(most.validate(), Err(Error::InvalidConfig));
        assert!(most.ray_settings().is_err());
    }
}
