//! The two networks' architectures (SPEC section 4), defined once from a small config: the
//! trainer builds its layers from these lists, the exporter writes weights in their order, and
//! the inference validates a weights file against them.
//!
//! Shape network `f_s` (64x64 RGB -> 32^3 occupancy):
//! ```text
//!   image (3, 64, 64)
//!   5 x [conv 3x3 pad 1, BatchNorm, LeakyReLU 0.2, maxpool 2]   channels 8 16 32 64 128 -> (128, 2, 2)
//!   flatten 512, 2 x [dense, BatchNorm, LeakyReLU 0.2]           100, 100                 (the feature)
//!   dense 100 -> 128 * 2^3, BatchNorm, ReLU                      reshaped (128, 2, 2, 2)
//!   4 x [transposed conv3d 4x4x4 stride 2 pad 1, BatchNorm, ReLU] channels 64 32 16 8 -> (8, 32, 32, 32)
//!   conv3d 3x3x3 pad 1 -> 1 channel, (tanh + 1) / 2                                        (1, 32, 32, 32)
//! ```
//! Pose network `f_p`: the same encoder (its own weights), then heads on the feature: K azimuths
//! (`2 pi sigmoid(.) + 2 pi k / K`), K elevations (`el_min + el_range sigmoid(.)`), K
//! hypothesis logits (softmax), and when the translation is unknown, a translation
//! `(0, 0, 4) + 0.25 tanh(.)`.
//!
//! Layouts: images and 2-D activations are channel-major `(C, H, W)`; the encoder flattens
//! `(C, H, W)` in that order; 3-D activations are `(C, D, H, W)` with `(D, H, W)` the grid's
//! `[z][y][x]` ([`crate::grid`]); the occupancy output is one grid of `G^3` values.

use heapless::Vec;

/// The largest number of layers a network of this family can have.
pub const MAX_LAYERS: usize = 24;
/// Encoder blocks (each halves the image side).
pub const ENCODER_BLOCKS: usize = 5;
/// Transposed 3-D convolutions in the decoder (each doubles the grid side).
pub const DECODER_UPSAMPLES: usize = 4;
/// Layers of the encoder, the start of both networks: a conv and a max pool per block, then
/// the two dense layers.
pub const ENCODER_LAYERS: usize = 2 * ENCODER_BLOCKS + 2;
/// Layers of the shape network: the encoder, the dense layer into the decoder, the transposed
/// convolutions and the occupancy convolution.
pub const SHAPE_LAYERS: usize = ENCODER_LAYERS + 1 + DECODER_UPSAMPLES + 1;
// The counts are those of the lists (checked at compile time).
const _: () = assert!(
    NetConfig::PAPER.encoder_list().len() == ENCODER_LAYERS
        && NetConfig::PAPER.shape_list().len() == SHAPE_LAYERS
);
/// The side of the decoder's first 3-D volume.
pub const DECODER_START: usize = 2;
/// Slope of the LeakyReLU activations.
pub const LEAKY_SLOPE: f32 = 0.2;
/// Half-range of the predicted translation around the default `(0, 0, 4)`.
pub const TRANSLATION_RANGE: f32 = 0.25;

/// The sizes of both networks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NetConfig {
    /// Side of the square RGB input image.
    pub image_size: usize,
    /// Output channels of the encoder's 5 conv blocks.
    pub encoder_channels: [usize; ENCODER_BLOCKS],
    /// Widths of the encoder's two dense layers; the last is the feature size.
    pub feature_sizes: [usize; 2],
    /// Channels of the decoder's first volume (`DECODER_START^3`) and after each transposed conv.
    pub decoder_channels: [usize; DECODER_UPSAMPLES + 1],
    /// Number of pose hypotheses, K.
    pub hypotheses: usize,
    /// Lowest predicted elevation, radians.
    pub elevation_min: f32,
    /// Range of predicted elevations, radians.
    pub elevation_range: f32,
    /// Whether the pose network predicts a translation (the unknown-translation setting).
    pub predict_translation: bool,
}

impl NetConfig {
    /// The paper's sizes.
    pub const PAPER: NetConfig = NetConfig {
        image_size: 64,
        encoder_channels: [8, 16, 32, 64, 128],
        feature_sizes: [100, 100],
        decoder_channels: [128, 64, 32, 16, 8],
        hypotheses: 8,
        elevation_min: -20.0 * core::f32::consts::PI / 180.0,
        elevation_range: 60.0 * core::f32::consts::PI / 180.0,
        predict_translation: false,
    };

    /// A small network of the same structure for tests and quick runs.
    pub const SMALL: NetConfig = NetConfig {
        image_size: 64,
        encoder_channels: [4, 8, 8, 16, 16],
        feature_sizes: [32, 32],
        decoder_channels: [16, 8, 8, 4, 4],
        hypotheses: 4,
        ..NetConfig::PAPER
    };

    /// The smallest network of the family (32x32 images, 2 channels per layer, 2
    /// hypotheses): fuzzing, tests and the micro:bit firmware.
    pub const TINY: NetConfig = NetConfig {
        image_size: 32,
        encoder_channels: [2, 2, 2, 2, 2],
        feature_sizes: [4, 4],
        decoder_channels: [2, 2, 2, 2, 2],
        hypotheses: 2,
        ..NetConfig::PAPER
    };

    /// The occupancy grid's side: `DECODER_START * 2^DECODER_UPSAMPLES` (32).
    pub const fn grid_size(&self) -> usize {
        DECODER_START << DECODER_UPSAMPLES
    }

    /// The side of the encoder's last feature map (`image_size / 32`).
    pub const fn encoder_output_size(&self) -> usize {
        self.image_size >> ENCODER_BLOCKS
    }

    /// The feature size (the encoder's output).
    pub const fn feature_size(&self) -> usize {
        self.feature_sizes[1]
    }

    /// Checks that the sizes make a valid network.
    pub fn is_valid(&self) -> bool {
        self.image_size >= 1 << ENCODER_BLOCKS
            && self.image_size.is_multiple_of(1 << ENCODER_BLOCKS)
            && self.image_size <= 4096
            && self
                .encoder_channels
                .iter()
                .all(|&c| (1..=4096).contains(&c))
            && self.feature_sizes.iter().all(|&c| (1..=4096).contains(&c))
            && self
                .decoder_channels
                .iter()
                .all(|&c| (1..=4096).contains(&c))
            && (1..=64).contains(&self.hypotheses)
            && self.elevation_min.is_finite()
            && self.elevation_range.is_finite()
    }

    /// The encoder's layers (the start of both networks).
    const fn encoder_list(&self) -> LayerList {
        let mut layers = LayerList::new();
        let mut cin = 3;
        let mut size = self.image_size;
        let mut b = 0;
        while b < ENCODER_BLOCKS {
            let cout = self.encoder_channels[b];
            layers.push(Layer::new(
                Op::Conv2d { cin, cout, size },
                true,
                Activation::LeakyRelu,
            ));
            layers.push(Layer::new(
                Op::MaxPool2d {
                    channels: cout,
                    size,
                },
                false,
                Activation::Identity,
            ));
            cin = cout;
            size /= 2;
            b += 1;
        }
        let mut inputs = cin * size * size;
        let mut d = 0;
        while d < self.feature_sizes.len() {
            let outputs = self.feature_sizes[d];
            layers.push(Layer::new(
                Op::Dense { inputs, outputs },
                true,
                Activation::LeakyRelu,
            ));
            inputs = outputs;
            d += 1;
        }
        layers
    }

    /// The shape network's layers, input to output, as a list built in const context (the
    /// one definition behind [`NetConfig::shape_layers`]).
    pub(crate) const fn shape_list(&self) -> LayerList {
        let mut layers = self.encoder_list();
        let d = &self.decoder_channels;
        let start = DECODER_START * DECODER_START * DECODER_START;
        layers.push(Layer::new(
            Op::Dense {
                inputs: self.feature_size(),
                outputs: d[0] * start,
            },
            true,
            Activation::Relu,
        ));
        let mut size = DECODER_START;
        let mut u = 0;
        while u < DECODER_UPSAMPLES {
            layers.push(Layer::new(
                Op::ConvTranspose3d {
                    cin: d[u],
                    cout: d[u + 1],
                    size,
                },
                true,
                Activation::Relu,
            ));
            size *= 2;
            u += 1;
        }
        layers.push(Layer::new(
            Op::Conv3d {
                cin: d[DECODER_UPSAMPLES],
                cout: 1,
                size,
            },
            false,
            Activation::Occupancy,
        ));
        layers
    }

    /// The shape network's layers, input to output.
    pub fn shape_layers(&self) -> Vec<Layer, MAX_LAYERS> {
        self.shape_list().to_vec()
    }

    /// The pose network's encoder layers (its heads are [`NetConfig::pose_heads`]).
    pub fn pose_layers(&self) -> Vec<Layer, MAX_LAYERS> {
        self.encoder_list().to_vec()
    }

    /// The number of pose heads: 3, or 4 with the translation head.
    pub const fn pose_head_count(&self) -> usize {
        if self.predict_translation { 4 } else { 3 }
    }

    /// Pose head `i` in storage order (`None` past [`NetConfig::pose_head_count`]): a dense
    /// layer on the feature.
    pub const fn pose_head(&self, i: usize) -> Option<(PoseHead, Layer)> {
        let k = self.hypotheses;
        let (head, outputs, act) = match i {
            0 => (PoseHead::Azimuth, k, Activation::Sigmoid),
            1 => (PoseHead::Elevation, k, Activation::Sigmoid),
            2 => (PoseHead::Logits, k, Activation::Identity),
            3 if self.predict_translation => (PoseHead::Translation, 3, Activation::Tanh),
            _ => return None,
        };
        let inputs = self.feature_size();
        Some((head, Layer::new(Op::Dense { inputs, outputs }, false, act)))
    }

    /// The pose network's heads, each a dense layer on the feature, in storage order.
    pub fn pose_heads(&self) -> Vec<(PoseHead, Layer), 4> {
        let mut heads = Vec::new();
        let mut i = 0;
        while let Some(h) = self.pose_head(i) {
            let _ = heads.push(h);
            i += 1;
        }
        heads
    }

    /// The pose network's layers as one list built in const context: the encoder (the first
    /// [`NetConfig::pose_layers`]`.len()`), then the heads.
    pub(crate) const fn pose_list(&self) -> LayerList {
        let mut layers = self.encoder_list();
        let mut i = 0;
        while let Some((_, l)) = self.pose_head(i) {
            layers.push(l);
            i += 1;
        }
        layers
    }

    /// Parameters of the shape network (as the trainer holds them, BatchNorm included).
    pub fn shape_parameters(&self) -> usize {
        self.shape_layers().iter().map(Layer::parameters).sum()
    }

    /// Parameters of the pose network, heads included.
    pub fn pose_parameters(&self) -> usize {
        self.pose_layers()
            .iter()
            .map(Layer::parameters)
            .sum::<usize>()
            + self
                .pose_heads()
                .iter()
                .map(|(_, l)| l.parameters())
                .sum::<usize>()
    }

    /// Multiply-adds of one shape inference.
    pub fn shape_macs(&self) -> usize {
        self.shape_layers().iter().map(Layer::macs).sum()
    }

    /// Multiply-adds of one pose inference.
    pub fn pose_macs(&self) -> usize {
        self.pose_layers().iter().map(Layer::macs).sum::<usize>()
            + self
                .pose_heads()
                .iter()
                .map(|(_, l)| l.macs())
                .sum::<usize>()
    }
}

/// The capacity of a [`LayerList`]: the layers of either network with the pose heads.
const LIST_MAX: usize = MAX_LAYERS + 4;

/// Up to [`LIST_MAX`] layers held inline, which const functions can build (a
/// `heapless::Vec` cannot be pushed to in const context). [`MAX_LAYERS`] bounds every
/// network of this family (5 * 2 + 2 + 1 + 4 + 1 = 18 shape layers; the pose network is the
/// encoder's 12 and up to 4 heads).
#[derive(Clone, Copy, Debug)]
pub(crate) struct LayerList {
    layers: [Layer; LIST_MAX],
    len: usize,
}

impl LayerList {
    /// An empty list.
    const fn new() -> LayerList {
        let unused = Layer::new(
            Op::MaxPool2d {
                channels: 0,
                size: 0,
            },
            false,
            Activation::Identity,
        );
        LayerList {
            layers: [unused; LIST_MAX],
            len: 0,
        }
    }

    /// Appends `layer` (dropped when the list is full, which no network of the family fills).
    const fn push(&mut self, layer: Layer) {
        if self.len < LIST_MAX {
            self.layers[self.len] = layer;
            self.len += 1;
        }
    }

    /// The number of layers.
    pub(crate) const fn len(&self) -> usize {
        self.len
    }

    /// The layers.
    pub(crate) const fn as_slice(&self) -> &[Layer] {
        match self.layers.split_at_checked(self.len) {
            Some((layers, _)) => layers,
            None => &self.layers,
        }
    }

    /// The layers as a `heapless::Vec` (empty if `M` is too small, which no caller's is).
    fn to_vec<const M: usize>(self) -> Vec<Layer, M> {
        Vec::from_slice(self.as_slice()).unwrap_or_default()
    }
}

/// What a pose head predicts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PoseHead {
    /// Azimuth of each hypothesis (sigmoid, scaled to a full turn and offset by `2 pi k / K`).
    Azimuth,
    /// Elevation of each hypothesis (sigmoid, scaled to the elevation range).
    Elevation,
    /// Logits of the hypotheses' probabilities (softmax).
    Logits,
    /// Translation offset (tanh, scaled by [`TRANSLATION_RANGE`]).
    Translation,
}

/// One layer's operation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Op {
    /// 2-D convolution, 3x3, padding 1, stride 1, on `size x size` inputs.
    Conv2d {
        /// Input channels.
        cin: usize,
        /// Output channels.
        cout: usize,
        /// Input (and output) side.
        size: usize,
    },
    /// 2x2 max pooling, stride 2, `size` the input side.
    MaxPool2d {
        /// Channels.
        channels: usize,
        /// Input side.
        size: usize,
    },
    /// Fully connected layer.
    Dense {
        /// Inputs.
        inputs: usize,
        /// Outputs.
        outputs: usize,
    },
    /// 3-D transposed convolution, kernel 4, stride 2, padding 1: side `size` to `2 size`.
    ConvTranspose3d {
        /// Input channels.
        cin: usize,
        /// Output channels.
        cout: usize,
        /// Input side.
        size: usize,
    },
    /// 3-D convolution, 3x3x3, padding 1, stride 1, on `size^3` inputs.
    Conv3d {
        /// Input channels.
        cin: usize,
        /// Output channels.
        cout: usize,
        /// Input (and output) side.
        size: usize,
    },
}

/// The activation after a layer (and its BatchNorm, if any).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Activation {
    /// None.
    Identity,
    /// `max(x, 0)`.
    Relu,
    /// `x` for `x > 0`, `0.2 x` otherwise.
    LeakyRelu,
    /// `(tanh(x) + 1) / 2`: the occupancy output.
    Occupancy,
    /// `1 / (1 + exp(-x))`.
    Sigmoid,
    /// `tanh(x)`.
    Tanh,
}

/// One layer: an operation, optionally BatchNorm, then an activation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layer {
    /// The operation.
    pub op: Op,
    /// Whether BatchNorm follows the operation (over its output channels).
    pub batch_norm: bool,
    /// The activation.
    pub activation: Activation,
}

impl Layer {
    /// A layer from its parts.
    pub const fn new(op: Op, batch_norm: bool, activation: Activation) -> Layer {
        Layer {
            op,
            batch_norm,
            activation,
        }
    }

    /// `(weights, bias)` element counts of the operation (weights laid out as PyTorch's:
    /// conv `(cout, cin, k..)`, transposed conv `(cin, cout, k..)`, dense `(outputs, inputs)`).
    pub const fn weight_and_bias(&self) -> (usize, usize) {
        match self.op {
            Op::Conv2d { cin, cout, .. } => (cout * cin * 9, cout),
            Op::MaxPool2d { .. } => (0, 0),
            Op::Dense { inputs, outputs } => (outputs * inputs, outputs),
            Op::ConvTranspose3d { cin, cout, .. } => (cin * cout * 64, cout),
            Op::Conv3d { cin, cout, .. } => (cout * cin * 27, cout),
        }
    }

    /// Output channels (or outputs, for a dense layer).
    pub const fn out_channels(&self) -> usize {
        match self.op {
            Op::Conv2d { cout, .. }
            | Op::ConvTranspose3d { cout, .. }
            | Op::Conv3d { cout, .. } => cout,
            Op::MaxPool2d { channels, .. } => channels,
            Op::Dense { outputs, .. } => outputs,
        }
    }

    /// Values in one input.
    pub const fn input_len(&self) -> usize {
        match self.op {
            Op::Conv2d { cin, size, .. } => cin * size * size,
            Op::MaxPool2d { channels, size } => channels * size * size,
            Op::Dense { inputs, .. } => inputs,
            Op::ConvTranspose3d { cin, size, .. } | Op::Conv3d { cin, size, .. } => {
                cin * size * size * size
            }
        }
    }

    /// Values in one output.
    pub const fn output_len(&self) -> usize {
        match self.op {
            Op::Conv2d { cout, size, .. } => cout * size * size,
            Op::MaxPool2d { channels, size } => channels * (size / 2) * (size / 2),
            Op::Dense { outputs, .. } => outputs,
            Op::ConvTranspose3d { cout, size, .. } => cout * 8 * size * size * size,
            Op::Conv3d { cout, size, .. } => cout * size * size * size,
        }
    }

    /// Trainable parameters: weights, bias, and BatchNorm's scale and shift.
    pub const fn parameters(&self) -> usize {
        let (w, b) = self.weight_and_bias();
        w + b
            + if self.batch_norm {
                2 * self.out_channels()
            } else {
                0
            }
    }

    /// Multiply-adds of the operation for one input.
    pub const fn macs(&self) -> usize {
        match self.op {
            Op::Conv2d { cin, cout, size } => cin * cout * 9 * size * size,
            Op::MaxPool2d { .. } => 0,
            Op::Dense { inputs, outputs } => inputs * outputs,
            Op::ConvTranspose3d { cin, cout, size } => cin * cout * 64 * size * size * size,
            Op::Conv3d { cin, cout, size } => cin * cout * 27 * size * size * size,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_sizes_match_the_spec() {
        let c = NetConfig::PAPER;
        assert!(c.is_valid() && NetConfig::SMALL.is_valid());
        assert_eq!(c.grid_size(), 32);
        // SPEC: about 0.96 M parameters and 75.8 M multiply-adds for a shape.
        let p = c.shape_parameters();
        assert!((950_000..970_000).contains(&p), "{p}");
        let m = c.shape_macs();
        assert!((75_000_000..76_500_000).contains(&m), "{m}");
        // Pose: about 0.16 M parameters and 5.7 M multiply-adds.
        let p = c.pose_parameters();
        assert!((155_000..165_000).contains(&p), "{p}");
        let m = c.pose_macs();
        assert!((5_600_000..5_800_000).contains(&m), "{m}");
        let shape = c.shape_layers();
        assert_eq!(shape.len(), 18);
        assert_eq!(shape.last().map(|l| l.output_len()), Some(32 * 32 * 32));
        // Each layer's output feeds the next (a flatten or reshape keeps the count).
        for w in shape.windows(2) {
            assert_eq!(w[0].output_len(), w[1].input_len(), "{:?}", w[1]);
        }
    }
}
