//! Pose inference: one 64x64 RGB image to K rotation hypotheses (azimuth and elevation, as
//! in SPEC section 4) with their probabilities, and a translation (predicted, or the default
//! `(0, 0, 4)`).
//!
//! The f32 path returns a [`PosePrediction`]. The int8 path returns a [`PoseFixed`] in
//! integers only (fractions of a turn, of the elevation range, of 1), which
//! [`PoseFixed::to_prediction`] turns into the same floats.
//!
//! ```
//! # fn demo(blob: &[u8], image: &[u8]) -> Result<(), mvc_infer::Error> {
//! use mvc_infer::{model::Model, pose};
//! let model = Model::parse(blob)?;
//! let mut arena = vec![0.0f32; model.arena_len()];
//! let p = pose::predict_f32(&model, image, &mut arena)?;
//! let best = p.best().map(|h| h.rotation());
//! let camera = p.pose(); // the most probable hypothesis, with the translation
//! # let _ = (best, camera); Ok(()) }
//! ```

use crate::arch::PoseHead;
use crate::arena::plan;
use crate::error::Error;
use crate::forward::{self, F32Exec, Int8Exec, NoObserver, Observer, Scratch};
use crate::geometry::{Pose, Quat, Vec3};
use crate::kernels::{f32::output, lut};
use crate::model::{Model, ModelConfig, Net, Precision, Role, layer_layout};
use crate::pose_head;
use crate::shape::{input_f32, input_int8};

/// The most hypotheses a model may have (as [`crate::arch::NetConfig::is_valid`] allows).
pub const MAX_HYPOTHESES: usize = 64;

/// One rotation hypothesis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hypothesis {
    /// Azimuth, radians in `[0, 2 pi)`.
    pub azimuth: f32,
    /// Elevation, radians.
    pub elevation: f32,
    /// Probability (the hypotheses' sum to 1).
    pub probability: f32,
}

impl Hypothesis {
    /// The camera rotation ([`Quat::from_azimuth_elevation`]).
    pub fn rotation(&self) -> Quat {
        Quat::from_azimuth_elevation(self.azimuth, self.elevation)
    }
}

/// A pose prediction: every hypothesis and the translation.
#[derive(Clone, Debug, PartialEq)]
pub struct PosePrediction {
    /// The K hypotheses, in the network's order.
    pub hypotheses: heapless::Vec<Hypothesis, MAX_HYPOTHESES>,
    /// The translation (the default `(0, 0, 4)` when the model does not predict it).
    pub translation: Vec3,
}

impl PosePrediction {
    /// The index of the most probable hypothesis (the first of equals; 0 if none).
    pub fn best_index(&self) -> usize {
        let mut best = 0;
        for (k, h) in self.hypotheses.iter().enumerate() {
            if h.probability
                > self
                    .hypotheses
                    .get(best)
                    .map_or(f32::MIN, |b| b.probability)
            {
                best = k;
            }
        }
        best
    }

    /// The most probable hypothesis.
    pub fn best(&self) -> Option<&Hypothesis> {
        self.hypotheses.get(self.best_index())
    }

    /// The camera pose of the most probable hypothesis.
    pub fn pose(&self) -> Pose {
        let rotation = self.best().map_or(Quat::IDENTITY, Hypothesis::rotation);
        Pose {
            rotation,
            translation: self.translation,
        }
    }
}

/// One hypothesis in fixed point.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct HypothesisFixed {
    /// Azimuth in 1/65536 of a turn.
    pub azimuth: u16,
    /// Elevation as a fraction of the elevation range (`0` = `elevation_min`, `65535` =
    /// `elevation_min + elevation_range`).
    pub elevation: u16,
    /// Probability, `65535` = 1.
    pub probability: u16,
}

/// A pose prediction of the int8 path, in integers.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PoseFixed {
    /// The K hypotheses.
    pub hypotheses: heapless::Vec<HypothesisFixed, MAX_HYPOTHESES>,
    /// `(tanh + 1) / 2` of the translation head per axis (`65535` = 1), if predicted.
    pub translation: Option<[u16; 3]>,
}

impl PoseFixed {
    /// The index of the most probable hypothesis (the first of equals).
    pub fn best_index(&self) -> usize {
        let mut best = 0;
        for (k, h) in self.hypotheses.iter().enumerate() {
            if h.probability > self.hypotheses.get(best).map_or(0, |b| b.probability) {
                best = k;
            }
        }
        best
    }

    /// The prediction in floats (radians, probabilities summing to about 1).
    pub fn to_prediction(&self, config: &ModelConfig) -> PosePrediction {
        let n = &config.net;
        // Pushed, not collected: `heapless`'s `collect` panics on overflow; both vectors hold
        // `MAX_HYPOTHESES`, so every push fits.
        let mut hypotheses = heapless::Vec::new();
        for h in &self.hypotheses {
            let pushed = hypotheses.push(Hypothesis {
                azimuth: pose_head::azimuth_from_fixed(h.azimuth),
                elevation: pose_head::elevation_from_fixed(h.elevation, n),
                probability: f32::from(h.probability) / 65535.0,
            });
            debug_assert!(pushed.is_ok(), "as many float hypotheses as fixed ones");
        }
        let translation = self.translation.map_or(
            pose_head::DEFAULT_TRANSLATION,
            pose_head::translation_from_fixed,
        );
        PosePrediction {
            hypotheses,
            translation,
        }
    }

    /// The camera pose of the most probable hypothesis, in floats: what
    /// `self.to_prediction(config).pose()` gives.
    pub fn pose(&self, config: &ModelConfig) -> Pose {
        self.to_prediction(config).pose()
    }
}

/// Offsets of the heads' outputs in the arena, in storage order, with their kinds.
fn head_offsets(config: &ModelConfig, base: usize) -> heapless::Vec<(PoseHead, usize, usize), 4> {
    let encoder = crate::arch::ENCODER_LAYERS;
    let mut off = base;
    let mut out = heapless::Vec::new();
    for (h, (kind, _)) in config.net.pose_heads().iter().enumerate() {
        let l = layer_layout(config, Net::Pose, encoder + h);
        debug_assert!(l.is_some(), "a validated config lays out every pose head");
        let len = l.map_or(0, |l| l.output_len);
        // (At most four heads: each push fits. No assert: one on the push's result changed
        // the release code.)
        let _ = out.push((*kind, off, len));
        off += len;
    }
    out
}

fn check(model: &Model<'_>, precision: Precision) -> Result<(), Error> {
    if model.precision() == precision {
        Ok(())
    } else {
        Err(Error::WrongPrecision)
    }
}

/// The pose of an image (interleaved RGB8) from an f32 model.
///
/// # Errors
/// [`Error::WrongPrecision`] for an int8 model, [`Error::BufferSize`] for an image or arena
/// of the wrong size.
pub fn predict_f32(
    model: &Model<'_>,
    image: &[u8],
    arena: &mut [f32],
) -> Result<PosePrediction, Error> {
    predict_f32_observed(model, image, arena, &mut NoObserver)
}

/// As [`predict_f32`], reporting every layer's output to `obs`.
///
/// # Errors
/// As [`predict_f32`].
pub fn predict_f32_observed(
    model: &Model<'_>,
    image: &[u8],
    arena: &mut [f32],
    obs: &mut dyn Observer,
) -> Result<PosePrediction, Error> {
    check(model, Precision::F32)?;
    let c = model.config();
    let p = plan(c, Precision::F32, Net::Pose);
    forward::check_arena(arena.len(), &p)?;
    let encoder = crate::arch::ENCODER_LAYERS;
    let total = encoder + c.net.pose_head_count();
    let (arena, _) = forward::split(arena, &p);
    input_f32(
        model,
        image,
        arena.get_mut(p.a..).ok_or(forward::arena_error(&p))?,
    )?;
    let mut s = Scratch { stage: &mut [] };
    let in_a = forward::walk::<F32Exec>(model, Net::Pose, total, encoder, &p, arena, &mut s, obs)?;
    let base = if in_a { 0 } else { p.a };
    let k = c.net.hypotheses;
    let (mut az, mut el, mut logits, mut trans) = (&[][..], &[][..], &[][..], None);
    for (kind, off, len) in head_offsets(c, base) {
        let v = arena.get(off..off + len).ok_or(forward::arena_error(&p))?;
        match kind {
            PoseHead::Azimuth => az = v,
            PoseHead::Elevation => el = v,
            PoseHead::Logits => logits = v,
            PoseHead::Translation => trans = Some(v),
        }
    }
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let sum: f32 = logits.iter().map(|&l| crate::math::expf(l - max)).sum();
    let mut hypotheses = heapless::Vec::new();
    debug_assert!(
        az.len() >= k && el.len() >= k && logits.len() >= k,
        "every hypothesis has an azimuth, an elevation and a logit"
    );
    for i in 0..k.min(MAX_HYPOTHESES) {
        let sigmoid = |v: &[f32]| {
            output(
                crate::arch::Activation::Sigmoid,
                v.get(i).copied().unwrap_or(0.0),
            )
        };
        let probability = crate::math::expf(logits.get(i).copied().unwrap_or(max) - max) / sum;
        // (`k.min(MAX_HYPOTHESES)` pushes: each fits. No assert, as in `head_offsets`.)
        let _ = hypotheses.push(Hypothesis {
            azimuth: pose_head::wrap_azimuth(pose_head::azimuth(sigmoid(az), i, k)),
            elevation: pose_head::elevation(sigmoid(el), &c.net),
            probability,
        });
    }
    let translation = trans.map_or(pose_head::DEFAULT_TRANSLATION, |t| {
        debug_assert!(t.len() >= 3, "the translation head has three outputs");
        let tanh = |i: usize| crate::math::tanhf(t.get(i).copied().unwrap_or(0.0));
        pose_head::translation([tanh(0), tanh(1), tanh(2)])
    });
    Ok(PosePrediction {
        hypotheses,
        translation,
    })
}

/// The pose of an image from an int8 model, with integer arithmetic only.
///
/// # Errors
/// As [`predict_f32`] ([`Error::WrongPrecision`] for an f32 model).
pub fn predict_int8(
    model: &Model<'_>,
    image: &[u8],
    arena: &mut [i16],
) -> Result<PoseFixed, Error> {
    predict_int8_observed(model, image, arena, &mut NoObserver)
}

/// As [`predict_int8`], reporting every layer's output to `obs`.
///
/// # Errors
/// As [`predict_int8`].
pub fn predict_int8_observed(
    model: &Model<'_>,
    image: &[u8],
    arena: &mut [i16],
    obs: &mut dyn Observer,
) -> Result<PoseFixed, Error> {
    check(model, Precision::Int8)?;
    let c = model.config();
    let p = plan(c, Precision::Int8, Net::Pose);
    forward::check_arena(arena.len(), &p)?;
    let encoder = crate::arch::ENCODER_LAYERS;
    let total = encoder + c.net.pose_head_count();
    let (main, stage) = forward::split(arena, &p);
    input_int8(
        model,
        Net::Pose,
        image,
        main.get_mut(p.a..).ok_or(forward::arena_error(&p))?,
    )?;
    let mut s = Scratch { stage };
    let in_a = forward::walk::<Int8Exec>(model, Net::Pose, total, encoder, &p, main, &mut s, obs)?;
    let base = if in_a { 0 } else { p.a };
    let k = c.net.hypotheses.min(MAX_HYPOTHESES);
    let mut az = [0u16; MAX_HYPOTHESES];
    let mut el = [0u16; MAX_HYPOTHESES];
    let mut prob = [0u16; MAX_HYPOTHESES];
    let mut translation = None;
    for (h, (kind, off, len)) in head_offsets(c, base).into_iter().enumerate() {
        let v = main.get(off..off + len).ok_or(forward::arena_error(&p))?;
        let table = model.require(Net::Pose, encoder + h, Role::Table)?;
        match kind {
            PoseHead::Azimuth | PoseHead::Elevation => {
                let out = if kind == PoseHead::Azimuth {
                    &mut az
                } else {
                    &mut el
                };
                for (o, &x) in out.iter_mut().zip(v.iter()) {
                    *o = lut::lookup_signed(&table, x);
                }
            }
            PoseHead::Logits => {
                debug_assert!(k <= v.len(), "the logits head has a logit per hypothesis");
                lut::softmax_q16(&table, v.get(..k).unwrap_or(v), &mut prob)
            }
            PoseHead::Translation => {
                let mut t = [0u16; 3];
                for (o, &x) in t.iter_mut().zip(v.iter()) {
                    *o = lut::lookup_signed(&table, x);
                }
                translation = Some(t);
            }
        }
    }
    let mut hypotheses = heapless::Vec::new();
    for i in 0..k {
        let _ = hypotheses.push(HypothesisFixed {
            azimuth: pose_head::azimuth_fixed(az[i], i, k),
            elevation: el[i],
            probability: prob[i],
        });
    }
    Ok(PoseFixed {
        hypotheses,
        translation,
    })
}
