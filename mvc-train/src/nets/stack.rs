//! A chain of [`mvc_infer::arch::Layer`]s run forward and backward over a batch: the part the
//! shape network and the pose network's encoder share.
//!
//! Per layer it keeps `pre` (the operation's output, `(batch, output_len)`) and `post` (after
//! BatchNorm and the activation; empty when the layer has neither), the BatchNorm statistics
//! the forward used, and nothing else: im2col matrices and max-pool winners are recomputed in
//! the backward.
//!
//! Threads: convolutions and max pooling split the batch into [`SHARDS`] fixed contiguous
//! shards (images `s B / SHARDS .. (s + 1) B / SHARDS`), one rayon task each with its own
//! scratch; shard 0 accumulates weight gradients straight into the gradient buffer and shard
//! `s > 0` into a buffer of its own, added after the backward in shard order. BatchNorm sums
//! one channel per task in image order; dense layers are one product for the batch. So the
//! partition never depends on the thread count, and outputs and gradients are bit-identical
//! whatever the size of the rayon pool (with one thread the shards run one after the other).

use core::ops::Range;
use std::time::Instant;

use mvc_infer::arch::{Activation, Layer, Op};
use rayon::prelude::*;

use super::table::{LayerSlots, Table};
use crate::nn::{
    BnSaved, BnShape, ConvShape, ConvTransposeShape, LinearShape, Mode, Scratch,
    activation_backward, activation_forward, batchnorm_activation_backward,
    batchnorm_activation_forward, conv_backward, conv_forward, conv_transpose_backward,
    conv_transpose_backward_images, conv_transpose_forward, conv_transpose_forward_images,
    linear_backward, linear_forward, maxpool2_backward, maxpool2_forward,
};

/// Fixed number of batch shards (the 2 cores of the target machine; see the module docs).
pub const SHARDS: usize = 2;

/// Images of shard `s` in a batch of `batch`.
fn shard(s: usize, batch: usize) -> Range<usize> {
    s * batch / SHARDS..(s + 1) * batch / SHARDS
}

/// Splits `buf` (`batch` items of `unit` values) into the shards' parts.
fn split_shards(buf: &mut [f32], batch: usize, unit: usize) -> Vec<&mut [f32]> {
    let mut parts = Vec::with_capacity(SHARDS);
    let mut rest = buf;
    for s in 0..SHARDS {
        let (a, b) = rest.split_at_mut(shard(s, batch).len() * unit);
        parts.push(a);
        rest = b;
    }
    parts
}

/// Two disjoint mutable ranges of one buffer, `a` before `b`.
fn two_mut(buf: &mut [f32], a: Range<usize>, b: Range<usize>) -> (&mut [f32], &mut [f32]) {
    let (lo, hi) = buf.split_at_mut(b.start);
    (&mut lo[a], &mut hi[..b.len()])
}

/// Seconds one layer took in the last forward and the last backward (BatchNorm and
/// activation included), for profiling (`examples/layer_profile.rs`): wall-clock, and CPU
/// time of the whole process (all threads; on a machine shared with other work the CPU time
/// is the steadier measure of the work done).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LayerTime {
    /// The layer (its operation and sizes).
    pub layer: Option<Layer>,
    /// Wall-clock seconds of the last forward.
    pub forward: f64,
    /// Wall-clock seconds of the last backward (0 before any).
    pub backward: f64,
    /// Process CPU seconds of the last forward.
    pub forward_cpu: f64,
    /// Process CPU seconds of the last backward.
    pub backward_cpu: f64,
}

/// CPU seconds the process has used (all threads), `CLOCK_PROCESS_CPUTIME_ID`.
pub fn process_cpu_seconds() -> f64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // Safety: `t` is a valid, writable timespec and the call writes only it.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut t) };
    if rc != 0 {
        return 0.0;
    }
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}

/// One layer and what its forward saved.
#[derive(Clone, Debug)]
struct Stage {
    layer: Layer,
    slots: LayerSlots,
    saved: BnSaved,
    /// `(batch, output_len)`: the operation's output.
    pre: Vec<f32>,
    /// `(batch, output_len)`: after BatchNorm and activation (empty when neither).
    post: Vec<f32>,
    /// The last forward's and backward's wall-clock time.
    time: LayerTime,
}

impl Stage {
    fn has_post(&self) -> bool {
        self.layer.batch_norm || self.layer.activation != Activation::Identity
    }

    fn output(&self) -> &[f32] {
        if self.has_post() {
            &self.post
        } else {
            &self.pre
        }
    }

    /// Whether the weight gradient is computed per shard (then reduced).
    fn sharded(&self) -> bool {
        !matches!(self.layer.op, Op::Dense { .. } | Op::MaxPool2d { .. })
    }
}

/// A chain of layers with its saved activations and work buffers.
#[derive(Clone, Debug)]
pub(crate) struct Stack {
    stages: Vec<Stage>,
    /// `(batch, input_len)`: a copy of the forward's input.
    input: Vec<f32>,
    batch: usize,
    mode: Option<Mode>,
    scratch: Vec<Scratch>,
    /// Gradient ping-pong buffers, `(batch, max len)`.
    d_a: Vec<f32>,
    d_b: Vec<f32>,
    /// Weight gradients of shards `1..SHARDS` (parameter layout; only sharded layers used).
    shard_grads: Vec<Vec<f32>>,
}

impl Stack {
    /// A stack of `layers`, registering their tensors in `table` under `names(i)`.
    pub fn new(layers: &[Layer], table: &mut Table, names: impl Fn(usize) -> String) -> Stack {
        let stages = layers
            .iter()
            .enumerate()
            .map(|(i, l)| Stage {
                layer: *l,
                slots: table.add_layer(&names(i), l),
                saved: BnSaved::default(),
                pre: Vec::new(),
                post: Vec::new(),
                time: LayerTime {
                    layer: Some(*l),
                    ..LayerTime::default()
                },
            })
            .collect();
        Stack {
            stages,
            input: Vec::new(),
            batch: 0,
            mode: None,
            scratch: vec![Scratch::new(); SHARDS],
            d_a: Vec::new(),
            d_b: Vec::new(),
            shard_grads: Vec::new(),
        }
    }

    /// The slots of layer `i` (in arch order).
    pub fn slots(&self, i: usize) -> &LayerSlots {
        &self.stages[i].slots
    }

    /// Each layer's time in the last forward and backward, in arch order.
    pub fn layer_times(&self) -> Vec<LayerTime> {
        self.stages.iter().map(|s| s.time).collect()
    }

    /// The last forward's batch and mode.
    pub fn last_forward(&self) -> Option<(usize, Mode)> {
        self.mode.map(|m| (self.batch, m))
    }

    /// The last forward's output (the input itself for an empty chain).
    pub fn output(&self) -> &[f32] {
        self.stages.last().map_or(&self.input, |s| s.output())
    }

    /// Runs the chain on `input` (`(batch, input_len)`), returning `(batch, output_len)`.
    /// The caller has checked the lengths and that training batches have 2 or more images.
    pub fn forward(
        &mut self,
        input: &[f32],
        batch: usize,
        mode: Mode,
        params: &[f32],
        stats: &mut [f32],
    ) -> &[f32] {
        self.input.clear();
        self.input.extend_from_slice(input);
        self.batch = batch;
        self.mode = Some(mode);
        for i in 0..self.stages.len() {
            let (done, rest) = self.stages.split_at_mut(i);
            let x: &[f32] = done.last().map_or(&self.input, |s| s.output());
            let (start, cpu) = (Instant::now(), process_cpu_seconds());
            stage_forward(
                &mut rest[0],
                x,
                batch,
                mode,
                params,
                stats,
                &mut self.scratch,
            );
            rest[0].time.forward = start.elapsed().as_secs_f64();
            rest[0].time.forward_cpu = process_cpu_seconds() - cpu;
        }
        self.stages.last().map_or(&self.input, |s| s.output())
    }

    /// Backpropagates `d_out` (`(batch, output_len)`, the gradient with respect to the last
    /// forward's output), accumulating parameter gradients into `grads`. The gradient with
    /// respect to the input is not computed (the input is an image).
    pub fn backward(&mut self, d_out: &[f32], params: &[f32], grads: &mut [f32]) {
        let batch = self.batch;
        let max = self
            .stages
            .iter()
            .map(|s| s.layer.input_len().max(s.layer.output_len()))
            .max()
            .unwrap_or(0);
        for d in [&mut self.d_a, &mut self.d_b] {
            if d.len() < batch * max {
                d.resize(batch * max, 0.0);
            }
        }
        if self.shard_grads.len() + 1 < SHARDS {
            self.shard_grads = vec![vec![0.0; grads.len()]; SHARDS - 1];
        }
        self.d_a[..d_out.len()].copy_from_slice(d_out);
        for i in (0..self.stages.len()).rev() {
            let (before, rest) = self.stages.split_at(i);
            let x: &[f32] = before.last().map_or(&self.input, |s| s.output());
            let stage = &rest[0];
            let (n_out, n_in) = (
                batch * stage.layer.output_len(),
                batch * stage.layer.input_len(),
            );
            let d_in = (i > 0).then(|| &mut self.d_b[..n_in]);
            let (start, cpu) = (Instant::now(), process_cpu_seconds());
            stage_backward(
                stage,
                &mut self.d_a[..n_out],
                d_in,
                x,
                batch,
                params,
                grads,
                &mut self.shard_grads,
                &mut self.scratch,
            );
            self.stages[i].time.backward = start.elapsed().as_secs_f64();
            self.stages[i].time.backward_cpu = process_cpu_seconds() - cpu;
            core::mem::swap(&mut self.d_a, &mut self.d_b);
        }
        // Shard reduction, in shard order.
        for stage in self.stages.iter().filter(|s| s.sharded()) {
            let r = stage.slots.weight.start..stage.slots.bias.end;
            for sg in &mut self.shard_grads {
                grads[r.clone()]
                    .iter_mut()
                    .zip(&sg[r.clone()])
                    .for_each(|(g, s)| *g += s);
                sg[r.clone()].fill(0.0);
            }
        }
    }
}

/// A layer's forward on one image: `(output, input, scratch)`.
type ImageOp<'a> = dyn Fn(&mut [f32], &[f32], &mut Scratch) + Sync + 'a;

fn stage_forward(
    st: &mut Stage,
    x: &[f32],
    batch: usize,
    mode: Mode,
    params: &[f32],
    stats: &mut [f32],
    scratch: &mut [Scratch],
) {
    let l = st.layer;
    let (in_len, out_len) = (l.input_len(), l.output_len());
    st.pre.resize(batch * out_len, 0.0);
    let w = &params[st.slots.weight.clone()];
    let b = &params[st.slots.bias.clone()];
    let mut per_image = |out: &mut [f32], f: &ImageOp<'_>| {
        split_shards(out, batch, out_len)
            .into_par_iter()
            .zip(scratch.par_iter_mut())
            .enumerate()
            .for_each(|(s, (o, sc))| {
                for (j, img) in shard(s, batch).enumerate() {
                    f(
                        &mut o[j * out_len..(j + 1) * out_len],
                        &x[img * in_len..(img + 1) * in_len],
                        sc,
                    );
                }
            });
    };
    match l.op {
        Op::Conv2d { cin, cout, size } => per_image(&mut st.pre, &|o, x, sc| {
            conv_forward(o, x, w, b, ConvShape::conv2d(cin, cout, size), sc)
        }),
        Op::Conv3d { cin, cout, size } => per_image(&mut st.pre, &|o, x, sc| {
            conv_forward(o, x, w, b, ConvShape::conv3d(cin, cout, size), sc)
        }),
        Op::ConvTranspose3d { cin, cout, size }
            if ConvTransposeShape {
                cin,
                cout,
                side: size,
            }
            .images_per_product()
                == 1 =>
        {
            per_image(&mut st.pre, &|o, x, sc| {
                conv_transpose_forward(
                    o,
                    x,
                    w,
                    b,
                    ConvTransposeShape {
                        cin,
                        cout,
                        side: size,
                    },
                    sc,
                )
            })
        }
        Op::ConvTranspose3d { cin, cout, size } => {
            // One call per shard: the smallest layer's images share one product.
            let shape = ConvTransposeShape {
                cin,
                cout,
                side: size,
            };
            split_shards(&mut st.pre, batch, out_len)
                .into_par_iter()
                .zip(scratch.par_iter_mut())
                .enumerate()
                .for_each(|(s, (o, sc))| {
                    let r = shard(s, batch);
                    let xs = &x[r.start * in_len..r.end * in_len];
                    conv_transpose_forward_images(o, xs, w, b, shape, r.len(), sc);
                });
        }
        Op::MaxPool2d { channels, size } => per_image(&mut st.pre, &|o, x, _| {
            maxpool2_forward(o, x, channels, size)
        }),
        Op::Dense { inputs, outputs } => linear_forward(
            &mut st.pre,
            x,
            w,
            b,
            LinearShape {
                batch,
                inputs,
                outputs,
            },
        ),
    }
    if !st.has_post() {
        st.post.clear();
        return;
    }
    st.post.resize(batch * out_len, 0.0);
    if let Some(bn) = &st.slots.bn {
        let shape = BnShape {
            batch,
            channels: l.out_channels(),
            spatial: out_len / l.out_channels(),
        };
        let (mean, var) = two_mut(stats, bn.mean.clone(), bn.var.clone());
        let (g, be) = (&params[bn.gamma.clone()], &params[bn.beta.clone()]);
        // BatchNorm and the activation in one pass over the output.
        batchnorm_activation_forward(
            &mut st.post,
            &st.pre,
            shape,
            g,
            be,
            mean,
            var,
            mode,
            &mut st.saved,
            l.activation,
        );
    } else {
        st.post
            .par_chunks_mut(out_len.max(1))
            .zip(st.pre.par_chunks(out_len.max(1)))
            .for_each(|(c, p)| {
                c.copy_from_slice(p);
                activation_forward(l.activation, c);
            });
    }
}

#[allow(clippy::too_many_arguments)]
fn stage_backward(
    st: &Stage,
    d: &mut [f32],
    d_in: Option<&mut [f32]>,
    x: &[f32],
    batch: usize,
    params: &[f32],
    grads: &mut [f32],
    shard_grads: &mut [Vec<f32>],
    scratch: &mut [Scratch],
) {
    let l = st.layer;
    let (in_len, out_len) = (l.input_len(), l.output_len());
    if let Some(bn) = &st.slots.bn {
        let shape = BnShape {
            batch,
            channels: l.out_channels(),
            spatial: out_len / l.out_channels(),
        };
        let (dg, db) = two_mut(grads, bn.gamma.clone(), bn.beta.clone());
        // The activation's backward inside BatchNorm's summing pass.
        batchnorm_activation_backward(
            d,
            &st.pre,
            shape,
            &params[bn.gamma.clone()],
            &st.saved,
            dg,
            db,
            l.activation,
            &st.post,
        );
    } else if l.activation != Activation::Identity {
        d.par_chunks_mut(out_len.max(1))
            .zip(st.post.par_chunks(out_len.max(1)))
            .for_each(|(d, a)| activation_backward(l.activation, d, a));
    }
    let d: &[f32] = d;
    let (wr, br) = (st.slots.weight.clone(), st.slots.bias.clone());
    let w = &params[wr.clone()];
    if let Op::Dense { inputs, outputs } = l.op {
        let (dw, db) = two_mut(grads, wr, br);
        linear_backward(
            d_in,
            dw,
            db,
            d,
            x,
            w,
            LinearShape {
                batch,
                inputs,
                outputs,
            },
        );
        return;
    }
    // Per-shard targets for the weight gradients: shard 0 the gradient buffer itself.
    let wb = wr.start..br.end;
    let mut targets: Vec<&mut [f32]> = Vec::with_capacity(SHARDS);
    targets.push(&mut grads[wb.clone()]);
    targets.extend(shard_grads.iter_mut().map(|g| &mut g[wb.clone()]));
    let d_ins: Vec<Option<&mut [f32]>> = match d_in {
        Some(di) => split_shards(di, batch, in_len)
            .into_iter()
            .map(Some)
            .collect(),
        None => (0..SHARDS).map(|_| None).collect(),
    };
    let wlen = wr.len();
    targets
        .into_par_iter()
        .zip(d_ins)
        .zip(scratch.par_iter_mut())
        .enumerate()
        .for_each(|(s, ((target, mut d_in), sc))| {
            let (dw, db) = target.split_at_mut(wlen);
            let grouped = match l.op {
                Op::ConvTranspose3d { cin, cout, size } => Some(ConvTransposeShape {
                    cin,
                    cout,
                    side: size,
                })
                .filter(|s| s.images_per_product() > 1),
                _ => None,
            };
            if let Some(shape) = grouped {
                // One call per shard: the smallest layer's images share one product.
                let r = shard(s, batch);
                let (xs, ds) = (
                    &x[r.start * in_len..r.end * in_len],
                    &d[r.start * out_len..r.end * out_len],
                );
                conv_transpose_backward_images(d_in, dw, db, ds, xs, w, shape, r.len(), sc);
                return;
            }
            for (j, img) in shard(s, batch).enumerate() {
                let di = d_in
                    .as_deref_mut()
                    .map(|v| &mut v[j * in_len..(j + 1) * in_len]);
                let (xi, doi) = (
                    &x[img * in_len..(img + 1) * in_len],
                    &d[img * out_len..(img + 1) * out_len],
                );
                match l.op {
                    Op::Conv2d { cin, cout, size } => conv_backward(
                        di,
                        dw,
                        db,
                        doi,
                        xi,
                        w,
                        ConvShape::conv2d(cin, cout, size),
                        sc,
                    ),
                    Op::Conv3d { cin, cout, size } => conv_backward(
                        di,
                        dw,
                        db,
                        doi,
                        xi,
                        w,
                        ConvShape::conv3d(cin, cout, size),
                        sc,
                    ),
                    Op::ConvTranspose3d { cin, cout, size } => {
                        let shape = ConvTransposeShape {
                            cin,
                            cout,
                            side: size,
                        };
                        conv_transpose_backward(di, dw, db, doi, xi, w, shape, sc)
                    }
                    Op::MaxPool2d { channels, size } => {
                        if let Some(di) = di {
                            maxpool2_backward(di, doi, xi, channels, size);
                        }
                    }
                    Op::Dense { .. } => {}
                }
            }
        });
}
