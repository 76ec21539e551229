//! The size table of a network (llm.c style): every tensor's name, shape and place in one of
//! two flat buffers, the trainable parameters and the BatchNorm running statistics; and the
//! seeded initialisation of SPEC section 4.
//!
//! Names follow PyTorch's `state_dict`: a section (`encoder`, `decoder`, or a pose head),
//! the index of the layer among that section's layers with parameters, the operation
//! (`conv`, `fc`, `deconv`) or `bn`, and the tensor: `encoder.0.conv.weight`,
//! `encoder.0.bn.running_var`, `decoder.1.deconv.bias`, `azimuth.weight`.

use core::ops::Range;

use mvc_infer::arch::{Layer, Op};
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};

/// Which flat buffer a tensor lives in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Buffer {
    /// Trainable parameters (with a gradient of the same layout).
    Params,
    /// BatchNorm running statistics (not trained by gradient).
    Stats,
}

/// One tensor of a network: where it lives and what it is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TensorSpec {
    /// PyTorch-style name, e.g. `encoder.0.conv.weight`.
    pub name: String,
    /// PyTorch shape, e.g. `[8, 3, 3, 3]`.
    pub shape: Vec<usize>,
    /// The buffer holding it.
    pub buffer: Buffer,
    /// Its elements: `offset..offset + len` of that buffer.
    pub range: Range<usize>,
}

/// The slots of one BatchNorm.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct BnSlots {
    pub gamma: Range<usize>,
    pub beta: Range<usize>,
    pub mean: Range<usize>,
    pub var: Range<usize>,
}

/// The slots of one layer's parameters (empty ranges for a layer without any).
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct LayerSlots {
    pub weight: Range<usize>,
    pub bias: Range<usize>,
    pub bn: Option<BnSlots>,
}

/// A growing size table.
#[derive(Clone, Debug, Default)]
pub(crate) struct Table {
    pub tensors: Vec<TensorSpec>,
    pub params: usize,
    pub stats: usize,
}

impl Table {
    fn push(&mut self, name: String, shape: Vec<usize>, buffer: Buffer) -> Range<usize> {
        let len: usize = shape.iter().product();
        let end = match buffer {
            Buffer::Params => &mut self.params,
            Buffer::Stats => &mut self.stats,
        };
        let range = *end..*end + len;
        *end += len;
        self.tensors.push(TensorSpec {
            name,
            shape,
            buffer,
            range: range.clone(),
        });
        range
    }

    /// Adds a layer's tensors under `prefix` (e.g. `encoder.0`); a layer without parameters
    /// adds nothing.
    pub fn add_layer(&mut self, prefix: &str, layer: &Layer) -> LayerSlots {
        let (op, wshape) = match layer.op {
            Op::Conv2d { cin, cout, .. } => ("conv", vec![cout, cin, 3, 3]),
            Op::Conv3d { cin, cout, .. } => ("conv", vec![cout, cin, 3, 3, 3]),
            Op::ConvTranspose3d { cin, cout, .. } => ("deconv", vec![cin, cout, 4, 4, 4]),
            Op::Dense { inputs, outputs } => ("fc", vec![outputs, inputs]),
            Op::MaxPool2d { .. } => {
                return LayerSlots {
                    weight: self.params..self.params,
                    bias: self.params..self.params,
                    bn: None,
                };
            }
        };
        let c = layer.out_channels();
        let join = |t: &str| {
            if prefix.is_empty() {
                t.to_string()
            } else {
                format!("{prefix}.{t}")
            }
        };
        let weight = self.push(join(&format!("{op}.weight")), wshape, Buffer::Params);
        let bias = self.push(join(&format!("{op}.bias")), vec![c], Buffer::Params);
        let bn = layer.batch_norm.then(|| BnSlots {
            gamma: self.push(join("bn.weight"), vec![c], Buffer::Params),
            beta: self.push(join("bn.bias"), vec![c], Buffer::Params),
            mean: self.push(join("bn.running_mean"), vec![c], Buffer::Stats),
            var: self.push(join("bn.running_var"), vec![c], Buffer::Stats),
        });
        LayerSlots { weight, bias, bn }
    }

    /// Adds a pose head: a dense layer named without an op part (`azimuth.weight`).
    pub fn add_head(&mut self, name: &str, layer: &Layer) -> LayerSlots {
        let (outputs, inputs) = match layer.op {
            Op::Dense { inputs, outputs } => (outputs, inputs),
            _ => (0, 0),
        };
        let weight = self.push(
            format!("{name}.weight"),
            vec![outputs, inputs],
            Buffer::Params,
        );
        let bias = self.push(format!("{name}.bias"), vec![outputs], Buffer::Params);
        LayerSlots {
            weight,
            bias,
            bn: None,
        }
    }

    /// Initial values (SPEC section 4): weights N(0, 0.02), biases 0, BatchNorm scale
    /// N(1, 0.02) and shift 0, running mean 0 and variance 1; normal draws from a ChaCha8
    /// stream seeded by `seed`, in table order.
    pub fn init(&self, seed: u64) -> (Vec<f32>, Vec<f32>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut params = vec![0.0; self.params];
        let mut stats = vec![0.0; self.stats];
        for t in &self.tensors {
            let (buf, mean, std) = match t.name.rsplit('.').next() {
                Some("running_var") => (&mut stats, 1.0, 0.0),
                Some("running_mean") => (&mut stats, 0.0, 0.0),
                Some("weight") if t.name.ends_with("bn.weight") => (&mut params, 1.0, 0.02),
                Some("weight") => (&mut params, 0.0, 0.02),
                _ => (&mut params, 0.0, 0.0),
            };
            for v in &mut buf[t.range.clone()] {
                *v = if std > 0.0 {
                    mean + std * normal(&mut rng)
                } else {
                    mean
                };
            }
        }
        (params, stats)
    }
}

/// A standard normal draw (Box-Muller on two 53-bit uniforms, the first in (0, 1]).
fn normal(rng: &mut ChaCha8Rng) -> f32 {
    let u = |r: &mut ChaCha8Rng| (r.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
    let u1 = 1.0 - u(rng);
    let u2 = u(rng);
    ((-2.0 * u1.ln()).sqrt() * (core::f64::consts::TAU * u2).cos()) as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use mvc_infer::arch::Activation;

    #[test]
    fn init_follows_the_spec_and_the_seed() {
        let layer = Layer::new(
            Op::Dense {
                inputs: 100,
                outputs: 100,
            },
            true,
            Activation::Relu,
        );
        let mut t = Table::default();
        let s = t.add_layer("encoder.5", &layer);
        assert_eq!(t.tensors[0].name, "encoder.5.fc.weight");
        let (p, st) = t.init(7);
        let w = &p[s.weight.clone()];
        let mean = w.iter().sum::<f32>() / w.len() as f32;
        let var = w.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / w.len() as f32;
        assert!(
            mean.abs() < 0.002 && (var.sqrt() - 0.02).abs() < 0.002,
            "{mean} {var}"
        );
        assert!(p[s.bias.clone()].iter().all(|&b| b == 0.0));
        let bn = s.bn.clone().unwrap();
        assert!(p[bn.gamma].iter().all(|g| (g - 1.0).abs() < 0.1));
        assert!(st[bn.var].iter().all(|&v| v == 1.0) && st[bn.mean].iter().all(|&v| v == 0.0));
        assert_eq!(t.init(7), (p.clone(), st));
        assert_ne!(t.init(8).0, p);
    }
}
