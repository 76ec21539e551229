//! One training step (SPEC section 5), for every supervision setting:
//!
//! - **no-rot / no-rot-trans** (the paper's method): the shape network sees one view of each of
//!   the batch's instances, the pose network its verification views; each pose image samples a
//!   hypothesis from its predicted distribution; the consistency loss of (shape, sampled pose,
//!   observation) trains the shape network, the chosen hypothesis' azimuth and elevation (and
//!   the translation, when predicted) through its exact pose gradient, and the hypothesis
//!   probabilities through REINFORCE with the loss plus the prior loss as the cost. The
//!   adversarial prior adds `BCE(D(q), real)` on the chosen rotations; the discriminator takes
//!   one Adam step on prior samples against those rotations, each quaternion's sign flipped at
//!   random.
//! - **gt-pose**: the consistency loss under the true poses trains the shape network; the pose
//!   network regresses the true rotation: `sum_k p_k min(|q_k - q|^2, |q_k + q|^2)`, the
//!   expected squared quaternion distance under its own hypothesis probabilities.
//! - **3d**: the shape network against the ground-truth voxels, binary cross-entropy.
//!
//! Every random draw comes from the run's one generator in a fixed order, and every parallel
//! part reduces in a fixed order, so a step's results depend only on the state and the data.

use anyhow::{Context, Result, anyhow, bail, ensure};
use mvc_infer::consistency::{DepthSamples, RaySettings, View};
use mvc_infer::consistency_lanes::PaddedGrid;
use mvc_infer::geometry::{
    DEFAULT_DISTANCE, Mat3, Pose, Quat, Vec3, azimuth_elevation_quaternion_jacobian,
};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::batch::{self, Batch, TrainSet};
use super::config::{HypothesisGradient, Supervision, TrainConfig};
use super::hypotheses::{self, Baseline};
use super::prior;
use super::rng::{self, RngState};
use super::scoring::{self, Candidates};
use super::views::{self, ShapeViews};
use crate::checkpoint::{Checkpoint, Tensor};
use crate::nets::{Discriminator, PoseGrad, PoseNet, ShapeNet};
use crate::nn::Mode;
use crate::optim::Adam;

/// Losses and statistics of one step (means over the batch).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StepStats {
    /// The iteration this step was (0-based).
    pub iteration: usize,
    /// What the networks minimised: consistency + weighted prior, or the supervised losses.
    pub total: f32,
    /// Mean consistency loss of the verification views.
    pub consistency: f32,
    /// Mean generator loss of the prior, `-log D(q)` (unweighted; 0 when inactive).
    pub prior: f32,
    /// The discriminator's loss (0 when inactive).
    pub discriminator: f32,
    /// Mean entropy of the hypothesis distributions, nats.
    pub entropy: f32,
    /// gt-pose: the pose network's regression loss; 3d: the voxel cross-entropy.
    pub supervised: f32,
}

/// The trainer's state other than tensors, as stored in checkpoints.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Meta {
    format: String,
    version: u32,
    config: TrainConfig,
    iteration: usize,
    baseline: Baseline,
    rng: RngState,
    adam_steps: [u64; 3],
}

const FORMAT: &str = "mvc-checkpoint";
const VERSION: u32 = 1;
/// The RNG stream of [`Trainer::recalibrate`]'s batches (training draws from stream 0).
const RECALIBRATION_STREAM: u64 = 0xba7c_4e03;
/// Training batches [`Trainer::recalibrate`] averages at the end of a run (1,600 training
/// images for the shape network at batch 8; the estimate's noise is then far below the lag
/// it removes).
pub const RECALIBRATION_BATCHES: usize = 200;

/// The networks, their optimisers and everything else a run carries from step to step.
pub struct Trainer {
    config: TrainConfig,
    shape: ShapeNet,
    pose: PoseNet,
    disc: Discriminator,
    shape_opt: Adam,
    pose_opt: Adam,
    disc_opt: Adam,
    baseline: Baseline,
    rng: ChaCha8Rng,
    iteration: usize,
    depths: Vec<f32>,
}

fn adam(n: usize, lr: f32, cfg: &TrainConfig) -> Adam {
    Adam {
        beta1: cfg.beta1,
        beta2: cfg.beta2,
        ..Adam::with_lr(n, lr)
    }
}

impl Trainer {
    /// Fresh networks and optimisers for `config`, all seeded from `config.seed`.
    ///
    /// # Errors
    /// If the settings are invalid ([`TrainConfig::validate`]).
    pub fn new(config: TrainConfig) -> Result<Trainer> {
        config.validate()?;
        let net = config.net_config();
        let s = config.seed.wrapping_mul(4);
        let shape = ShapeNet::new(&net, s.wrapping_add(1))?;
        let pose = PoseNet::new(&net, s.wrapping_add(2))?;
        let disc = Discriminator::new(s.wrapping_add(3));
        let mut depths = vec![0.0; config.depth_samples];
        DepthSamples::linspace(config.depth_range.0, config.depth_range.1, &mut depths)
            .map_err(|e| anyhow!("depth samples: {e}"))?;
        RaySettings::new(
            DepthSamples::new(&depths).map_err(|e| anyhow!("depth samples: {e}"))?,
            config.background_depth,
            config.background_weight,
        )
        .map_err(|e| anyhow!("--background-depth/--background-weight: {e}"))?;
        Ok(Trainer {
            shape_opt: adam(shape.weights().len(), config.lr, &config),
            pose_opt: adam(pose.weights().len(), config.lr, &config),
            disc_opt: adam(disc.weights().len(), config.disc_lr, &config),
            baseline: Baseline::new(config.baseline_momentum),
            rng: rng::seeded(s),
            iteration: 0,
            config,
            shape,
            pose,
            disc,
            depths,
        })
    }

    /// The run's settings.
    pub fn config(&self) -> &TrainConfig {
        &self.config
    }

    /// Steps taken so far.
    pub fn iteration(&self) -> usize {
        self.iteration
    }

    /// The shape network.
    pub fn shape_net(&self) -> &ShapeNet {
        &self.shape
    }

    /// The shape network, mutable (evaluation runs forwards on it).
    pub fn shape_net_mut(&mut self) -> &mut ShapeNet {
        &mut self.shape
    }

    /// The pose network.
    pub fn pose_net(&self) -> &PoseNet {
        &self.pose
    }

    /// The pose network, mutable.
    pub fn pose_net_mut(&mut self) -> &mut PoseNet {
        &mut self.pose
    }

    /// Replaces the iteration count to train to (for `--resume` with a new `--iters`).
    pub fn set_iters(&mut self, iters: usize) {
        self.config.iters = iters;
    }

    /// One training step on a batch drawn from `set`.
    ///
    /// # Errors
    /// If a loss or gradient is not finite (the networks are then left as they were before
    /// the step's updates), or the data are inconsistent.
    pub fn step(&mut self, set: &TrainSet<'_>) -> Result<StepStats> {
        let it = self.iteration;
        let batch = batch::draw(set, self.config.batch, self.config.views, &mut self.rng);
        let stats = match self.config.supervision {
            Supervision::ThreeD => self.step_3d(set, &batch)?,
            _ => self.step_multiview(set, &batch)?,
        };
        for (name, v) in [
            ("total", stats.total),
            ("consistency", stats.consistency),
            ("prior", stats.prior),
            ("discriminator", stats.discriminator),
            ("supervised", stats.supervised),
        ] {
            if !v.is_finite() {
                bail!("non-finite {name} loss ({v}) at iteration {it}");
            }
        }
        let lr = self.config.lr_at(it);
        self.shape_opt.lr = lr;
        self.pose_opt.lr = lr;
        let (p, g) = self.shape.weights_mut().params_and_grads();
        self.shape_opt
            .step(p, g)
            .with_context(|| format!("shape network update at iteration {it}"))?;
        if self.config.supervision != Supervision::ThreeD {
            let (p, g) = self.pose.weights_mut().params_and_grads();
            self.pose_opt
                .step(p, g)
                .with_context(|| format!("pose network update at iteration {it}"))?;
        }
        self.iteration += 1;
        Ok(StepStats {
            iteration: it,
            ..stats
        })
    }

    /// Re-estimates every BatchNorm layer's running statistics for the weights as they are
    /// ("precise BatchNorm"): each becomes the exact average of the batch statistics over
    /// `batches` training batches drawn as in training (shape images for the shape network,
    /// verification views for the pose network), from an RNG of their own (the run's seed, a
    /// separate stream), so the training RNG and the weights are untouched.
    ///
    /// Why: training updates the running statistics with momentum 0.1, so they average the
    /// last ~10 batches' statistics under weights that Adam has since moved; at lr 1e-3 the
    /// lag was large enough that the pose network of a gt-pose run scored a median error of
    /// 43 deg in evaluation mode against 10 deg with batch statistics, and 9.5 deg after this.
    ///
    /// # Errors
    /// If the set is empty or a forward pass fails.
    pub fn recalibrate(&mut self, set: &TrainSet<'_>, batches: usize) -> Result<()> {
        ensure!(
            !set.instances.is_empty(),
            "no training instances to recalibrate on"
        );
        let mut rng = rng::seeded(self.config.seed);
        rng.set_stream(RECALIBRATION_STREAM);
        let pose_too = self.config.supervision != Supervision::ThreeD;
        for t in 0..batches {
            let batch = batch::draw(set, self.config.batch, self.config.views, &mut rng);
            let mode = Mode::Calibrate(u32::try_from(t).unwrap_or(u32::MAX));
            let images = Self::shape_images(set, &batch);
            self.shape.forward(&images, batch.shapes.len(), mode)?;
            if pose_too {
                let mut pose_images = Vec::new();
                for &(slot, v) in &batch.views {
                    batch::push_chw(
                        &mut pose_images,
                        &set.instances[batch.shapes[slot].0].views[v],
                    );
                }
                self.pose.forward(&pose_images, batch.views.len(), mode)?;
            }
        }
        Ok(())
    }

    /// The shape images of a batch, `(B, 3, S, S)`.
    fn shape_images(set: &TrainSet<'_>, batch: &Batch) -> Vec<f32> {
        let mut images = Vec::new();
        for &(i, v) in &batch.shapes {
            batch::push_chw(&mut images, &set.instances[i].views[v]);
        }
        images
    }

    fn step_3d(&mut self, set: &TrainSet<'_>, batch: &Batch) -> Result<StepStats> {
        let images = Self::shape_images(set, batch);
        let b = batch.shapes.len();
        self.shape.weights_mut().zero_grad();
        let occ = self.shape.forward(&images, b, Mode::Train)?;
        let n = occ.len() / b;
        let mut d_occ = vec![0.0f32; occ.len()];
        let mut ce = 0.0f64;
        for (slot, &(i, _)) in batch.shapes.iter().enumerate() {
            let truth = set.instances[i]
                .voxels
                .as_ref()
                .ok_or_else(|| anyhow!("instance {} has no voxels", set.instances[i].name))?;
            ensure!(
                truth.len() == n,
                "instance {}: voxels of the wrong size",
                set.instances[i].name
            );
            let range = slot * n..(slot + 1) * n;
            for ((d, &o), &y) in d_occ[range.clone()].iter_mut().zip(&occ[range]).zip(truth) {
                // Binary cross-entropy, with the prediction kept off 0 and 1.
                let o = o.clamp(1e-7, 1.0 - 1e-7);
                ce -= f64::from(y * o.ln() + (1.0 - y) * (1.0 - o).ln());
                *d = (-y / o + (1.0 - y) / (1.0 - o)) / (b * n) as f32;
            }
        }
        self.shape.backward(&d_occ)?;
        let ce = (ce / (b * n) as f64) as f32;
        Ok(StepStats {
            total: ce,
            supervised: ce,
            ..StepStats::default()
        })
    }

    fn step_multiview(&mut self, set: &TrainSet<'_>, batch: &Batch) -> Result<StepStats> {
        let cfg = self.config.clone();
        let gt = cfg.supervision == Supervision::GtPose;
        let b = batch.shapes.len();
        let j_total = batch.views.len();
        let scale = 1.0 / j_total as f32;
        let g3 = self.shape.output_len();

        // Forward both networks.
        let shape_images = Self::shape_images(set, batch);
        let mut pose_images = Vec::with_capacity(j_total * shape_images.len() / b);
        for &(slot, v) in &batch.views {
            batch::push_chw(
                &mut pose_images,
                &set.instances[batch.shapes[slot].0].views[v],
            );
        }
        self.shape.weights_mut().zero_grad();
        self.pose.weights_mut().zero_grad();
        // The two networks are independent: one rayon task each (each splits its batch into
        // fixed shards, so the results do not depend on how the tasks share the threads).
        let (shape, pose) = (&mut self.shape, &mut self.pose);
        let (occ, pose_out) = rayon::join(
            || {
                shape
                    .forward(&shape_images, b, Mode::Train)
                    .map(<[f32]>::to_vec)
            },
            || {
                pose.forward(&pose_images, j_total, Mode::Train).map(|o| {
                    (
                        o.azimuth.to_vec(),
                        o.elevation.to_vec(),
                        o.probabilities.to_vec(),
                        o.translation.map(<[f32]>::to_vec),
                    )
                })
            },
        );
        let occ = occ?;
        let (az, el, probs, trans) = pose_out?;
        let k = probs.len() / j_total;

        // The pose of each verification view: sampled hypothesis, or the truth for gt-pose.
        let mut chosen = vec![0usize; j_total];
        let mut poses = Vec::with_capacity(j_total);
        for j in 0..j_total {
            let (slot, v) = batch.views[j];
            let view = &set.instances[batch.shapes[slot].0].views[v];
            let pose = if gt {
                view.true_pose
                    .ok_or_else(|| anyhow!("a gt-pose view has no true pose"))?
            } else {
                let c = hypotheses::sample(&probs[j * k..(j + 1) * k], &mut self.rng);
                chosen[j] = c;
                let translation = match &trans {
                    Some(t) => Vec3::new(t[3 * j], t[3 * j + 1], t[3 * j + 2]),
                    None => Vec3::new(0.0, 0.0, DEFAULT_DISTANCE),
                };
                let rotation = if cfg.known_rotation {
                    view.true_pose
                        .ok_or_else(|| anyhow!("--known-rotation: a view has no true pose"))?
                        .rotation
                } else {
                    Quat::from_azimuth_elevation(az[j * k + c], el[j * k + c])
                };
                Pose {
                    rotation,
                    translation,
                }
            };
            poses.push(pose);
        }

        // Consistency of every shape with its views, in parallel over shapes.
        // Borrows only the depths and the config, so that `self.shape` stays free below.
        let settings = ray_settings(&self.depths, &self.config)?;
        let grid = self.shape.config().grid_size();
        let mut pad_buffers = vec![Vec::new(); b];
        let grids = views::pad_shapes(&occ, grid, &mut pad_buffers)?;
        let shapes: Vec<ShapeViews<'_>> = (0..b)
            .map(|slot| ShapeViews {
                grid: grids[slot],
                views: batch
                    .views
                    .iter()
                    .zip(&poses)
                    .filter(|((s, _), _)| *s == slot)
                    .map(|(&(_, v), pose)| {
                        let view = &set.instances[batch.shapes[slot].0].views[v];
                        View {
                            intrinsics: view.intrinsics,
                            pose: *pose,
                            observation: set.observation(view),
                        }
                    })
                    .collect(),
            })
            .collect();
        let results = views::evaluate(&shapes, &settings)?;
        let mut losses = Vec::with_capacity(j_total);
        let mut pose_grads = Vec::with_capacity(j_total);
        let mut d_occ = vec![0.0f32; occ.len()];
        for (slot, r) in results.into_iter().enumerate() {
            losses.extend_from_slice(&r.losses);
            pose_grads.extend(r.pose_grads);
            for (d, g) in d_occ[slot * g3..(slot + 1) * g3]
                .iter_mut()
                .zip(&r.d_occupancy)
            {
                *d = g * scale;
            }
        }
        // `losses` and `pose_grads` follow `batch.views`, which is grouped by slot in order.
        let exact =
            cfg.hypothesis_gradient == HypothesisGradient::Exact && !gt && !cfg.known_rotation;
        let consistency = losses.iter().sum::<f32>() * scale;
        // The shape network's backward needs only `d_occ`; everything on the pose side (the
        // hypotheses' scoring, the prior, the pose network's backward) reads the forward's
        // outputs only. So the two run as one rayon task each, and each fills the threads the
        // other leaves idle. Neither touches the RNG or the weights of the other, so the
        // result is the same as one after the other.
        let Trainer {
            shape,
            pose,
            disc,
            disc_opt,
            baseline,
            rng,
            iteration,
            ..
        } = self;
        let iteration = *iteration;
        let (shape_backward, stats) = rayon::join(
            || shape.backward(&d_occ),
            || -> Result<StepStats> {
                let hypothesis_costs = if exact {
                    let candidates = hypothesis_candidates(set, batch, &grids, &poses, &az, &el);
                    Some(scoring::score(&candidates, &settings)?)
                } else {
                    None
                };

                let mut d_az = vec![0.0f32; j_total * k];
                let mut d_el = vec![0.0f32; j_total * k];
                let mut d_prob = vec![0.0f32; j_total * k];
                let mut d_trans = trans.as_ref().map(|_| vec![0.0f32; j_total * 3]);
                let mut stats = StepStats {
                    consistency,
                    entropy: (0..j_total)
                        .map(|j| hypotheses::entropy(&probs[j * k..(j + 1) * k]))
                        .sum::<f32>()
                        * scale,
                    ..StepStats::default()
                };

                if gt {
                    stats.supervised = pose_regression(
                        &poses,
                        &az,
                        &el,
                        &probs,
                        k,
                        scale,
                        &mut d_az,
                        &mut d_el,
                        &mut d_prob,
                    );
                    stats.total = consistency + stats.supervised;
                } else {
                    for j in 0..j_total {
                        let c = j * k + chosen[j];
                        if !cfg.known_rotation {
                            let (da, de) = pose_grads[j].azimuth_elevation(az[c], el[c]);
                            d_az[c] += da * scale;
                            d_el[c] += de * scale;
                        }
                        if let Some(dt) = d_trans.as_mut() {
                            let g = pose_grads[j].translation.to_array();
                            dt[3 * j..3 * j + 3]
                                .iter_mut()
                                .zip(g)
                                .for_each(|(d, g)| *d = g * scale);
                        }
                    }
                    let prior_on = cfg.prior_active(iteration) && !cfg.known_rotation;
                    let prior_w = cfg.prior_weight * cfg.prior_scale();
                    if let (Some(dt), Some(t)) = (d_trans.as_mut(), trans.as_ref()) {
                        stats.total += translation_prior(
                            t,
                            cfg.translation_prior_weight * cfg.prior_scale(),
                            dt,
                        );
                        let rotations: Vec<Mat3> =
                            poses.iter().map(|p| p.rotation.to_matrix()).collect();
                        stats.total += shape_translation_prior(
                            t,
                            &rotations,
                            cfg.shape_translation_prior_weight * cfg.prior_scale(),
                            dt,
                        );
                    }
                    // Exact mode: the generator cost of every hypothesis, with the
                    // discriminator as it is before this step's update (as the chosen ones'
                    // below).
                    let generator_costs = match (&hypothesis_costs, prior_on) {
                        (Some(_), true) => Some(prior::generator_costs(disc, &az, &el)?),
                        _ => None,
                    };
                    let mut rewards = losses.clone();
                    if prior_on {
                        let fakes: Vec<[f32; 4]> = (0..j_total)
                            .map(|j| {
                                Quat::from_azimuth_elevation(
                                    az[j * k + chosen[j]],
                                    el[j * k + chosen[j]],
                                )
                                .to_array()
                            })
                            .collect();
                        let adversary = prior::Adversary {
                            disc,
                            disc_opt,
                            rng,
                            elevation_deg: cfg.prior_elevation_deg,
                        };
                        let (generator, disc_loss) = adversary.step(
                            &fakes, &az, &el, &chosen, k, scale, prior_w, &mut d_az, &mut d_el,
                        )?;
                        for (r, g) in rewards.iter_mut().zip(&generator) {
                            *r += prior_w * g;
                        }
                        stats.prior = generator.iter().sum::<f32>() * scale;
                        stats.discriminator = disc_loss;
                    }
                    stats.total += consistency + if prior_on { prior_w * stats.prior } else { 0.0 };
                    if let Some(costs) = &hypothesis_costs {
                        // The exact gradient of the expected cost: d/dp_k sum_k p_k c_k = c_k.
                        for (i, (d, c)) in d_prob.iter_mut().zip(costs).enumerate() {
                            let g = generator_costs.as_ref().map_or(0.0, |g| prior_w * g[i]);
                            *d = (c + g) * scale;
                        }
                    } else if !cfg.known_rotation {
                        // REINFORCE on the chosen hypotheses' probabilities.
                        let advantages = baseline.advantages(&rewards);
                        for j in 0..j_total {
                            let c = j * k + chosen[j];
                            d_prob[c] = advantages[j] / probs[c].max(1e-20) * scale;
                        }
                    }
                }
                pose.backward(PoseGrad {
                    azimuth: &d_az,
                    elevation: &d_el,
                    probabilities: &d_prob,
                    translation: d_trans.as_deref(),
                })?;
                Ok(stats)
            },
        );
        shape_backward?;
        stats
    }
}

/// Every hypothesis of every verification view (`az`, `el`: `(views, K)`) as a candidate pose
/// for [`scoring::score`], with the translation the view's loss used (`poses`).
fn hypothesis_candidates<'a>(
    set: &TrainSet<'a>,
    batch: &Batch,
    grids: &[PaddedGrid<'a>],
    poses: &[Pose],
    az: &[f32],
    el: &[f32],
) -> Vec<Candidates<'a>> {
    let k = az.len() / poses.len().max(1);
    batch
        .views
        .iter()
        .zip(poses)
        .enumerate()
        .map(|(j, (&(slot, v), pose))| {
            let view = &set.instances[batch.shapes[slot].0].views[v];
            Candidates {
                grid: grids[slot],
                intrinsics: view.intrinsics,
                observation: set.observation(view),
                poses: (0..k)
                    .map(|h| Pose {
                        rotation: Quat::from_azimuth_elevation(az[j * k + h], el[j * k + h]),
                        translation: pose.translation,
                    })
                    .collect(),
            }
        })
        .collect()
}

/// gt-pose: the expected squared quaternion distance to the truth; fills the gradients and
/// returns the mean loss.
#[allow(clippy::too_many_arguments)]
fn pose_regression(
    truth: &[Pose],
    az: &[f32],
    el: &[f32],
    probs: &[f32],
    k: usize,
    scale: f32,
    d_az: &mut [f32],
    d_el: &mut [f32],
    d_prob: &mut [f32],
) -> f32 {
    let mut total = 0.0;
    for (j, pose) in truth.iter().enumerate() {
        let t = pose.rotation.to_array();
        for h in 0..k {
            let i = j * k + h;
            let q = Quat::from_azimuth_elevation(az[i], el[i]).to_array();
            let plus: f32 = (0..4).map(|c| (q[c] - t[c]).powi(2)).sum();
            let minus: f32 = (0..4).map(|c| (q[c] + t[c]).powi(2)).sum();
            let (e, sign) = if plus <= minus {
                (plus, 1.0)
            } else {
                (minus, -1.0)
            };
            total += probs[i] * e;
            d_prob[i] += e * scale;
            let (ja, je) = azimuth_elevation_quaternion_jacobian(az[i], el[i]);
            for c in 0..4 {
                let dq = probs[i] * 2.0 * (q[c] - sign * t[c]) * scale;
                d_az[i] += dq * ja[c];
                d_el[i] += dq * je[c];
            }
        }
    }
    total * scale
}

impl Trainer {
    /// The full state as a checkpoint.
    pub fn checkpoint(&self) -> Result<Checkpoint> {
        let meta = Meta {
            format: FORMAT.into(),
            version: VERSION,
            config: self.config.clone(),
            iteration: self.iteration,
            baseline: self.baseline,
            rng: rng::state(&self.rng),
            adam_steps: [self.shape_opt.step, self.pose_opt.step, self.disc_opt.step],
        };
        let flat = |name: &str, data: &[f32]| Tensor {
            name: name.into(),
            shape: vec![data.len()],
            data: data.to_vec(),
        };
        let sw = self.shape.weights();
        let pw = self.pose.weights();
        let dw = self.disc.weights();
        Ok(Checkpoint {
            meta: serde_json::to_value(meta)?,
            tensors: vec![
                flat("shape.params", sw.params()),
                flat("shape.stats", sw.stats()),
                flat("shape.adam.m", &self.shape_opt.m),
                flat("shape.adam.v", &self.shape_opt.v),
                flat("pose.params", pw.params()),
                flat("pose.stats", pw.stats()),
                flat("pose.adam.m", &self.pose_opt.m),
                flat("pose.adam.v", &self.pose_opt.v),
                flat("disc.params", dw.params()),
                flat("disc.adam.m", &self.disc_opt.m),
                flat("disc.adam.v", &self.disc_opt.v),
            ],
        })
    }

    /// A trainer in the state of a checkpoint read from `source`.
    ///
    /// # Errors
    /// If the checkpoint is not a trainer's, or its tensors do not fit its settings (every
    /// message names `source`).
    pub fn from_checkpoint(ck: &Checkpoint, source: &std::path::Path) -> Result<Trainer> {
        let bad = |what: String| anyhow!("{}: {what}", source.display());
        let meta: Meta = serde_json::from_value(ck.meta.clone())
            .map_err(|e| bad(format!("not a training checkpoint: {e}")))?;
        if meta.format != FORMAT || meta.version > VERSION {
            return Err(bad(format!(
                "unsupported checkpoint {} v{}",
                meta.format, meta.version
            )));
        }
        let mut t = Trainer::new(meta.config.clone()).map_err(|e| bad(format!("{e:#}")))?;
        let get = |name: &str| ck.tensor(name, source).map(|t| t.data.clone());
        t.shape
            .weights_mut()
            .load(&get("shape.params")?, &get("shape.stats")?)
            .map_err(|e| bad(format!("shape network: {e:#}")))?;
        t.pose
            .weights_mut()
            .load(&get("pose.params")?, &get("pose.stats")?)
            .map_err(|e| bad(format!("pose network: {e:#}")))?;
        t.disc
            .weights_mut()
            .load(&get("disc.params")?, &[])
            .map_err(|e| bad(format!("discriminator: {e:#}")))?;
        for (opt, name, step) in [
            (&mut t.shape_opt, "shape", meta.adam_steps[0]),
            (&mut t.pose_opt, "pose", meta.adam_steps[1]),
            (&mut t.disc_opt, "disc", meta.adam_steps[2]),
        ] {
            let (m, v) = (
                get(&format!("{name}.adam.m"))?,
                get(&format!("{name}.adam.v"))?,
            );
            if m.len() != opt.m.len() || v.len() != opt.v.len() {
                return Err(bad(format!("{name} optimiser state has the wrong size")));
            }
            opt.m = m;
            opt.v = v;
            opt.step = step;
        }
        t.baseline = meta.baseline;
        t.rng = rng::restore(&meta.rng).map_err(|e| bad(format!("{e:#}")))?;
        t.iteration = meta.iteration;
        Ok(t)
    }
}

/// The translation prior: `w |mean_j (t_j - t0)|^2` over the batch's predicted translations
/// `t` (`(images, 3)`), `t0 = (0, 0, DEFAULT_DISTANCE)`; adds its gradient to `d_trans` and
/// returns its value.
fn translation_prior(t: &[f32], w: f32, d_trans: &mut [f32]) -> f32 {
    let n = t.len() / 3;
    if w == 0.0 || n == 0 {
        return 0.0;
    }
    let mut mean = [0.0f32; 3];
    for row in t.chunks_exact(3) {
        for a in 0..3 {
            let base = if a == 2 { DEFAULT_DISTANCE } else { 0.0 };
            mean[a] += (row[a] - base) / n as f32;
        }
    }
    for row in d_trans.chunks_exact_mut(3) {
        for a in 0..3 {
            row[a] += w * 2.0 * mean[a] / n as f32;
        }
    }
    w * mean.iter().map(|m| m * m).sum::<f32>()
}

/// The shape-frame translation prior: `w |mean_j R_j (t_j - t0)|^2` over the batch's predicted
/// translations `t` (`(images, 3)`) and the rotations `R_j` they are rendered with; adds its
/// gradient with respect to the translations (the rotations held fixed) to `d_trans` and
/// returns its value. A shape moved by `s` in its grid, with translations `t_j - R_j^T s` that
/// render it the same, has mean `-s` here whatever the rotations.
fn shape_translation_prior(t: &[f32], rotations: &[Mat3], w: f32, d_trans: &mut [f32]) -> f32 {
    let n = t.len() / 3;
    if w == 0.0 || n == 0 || rotations.len() != n {
        return 0.0;
    }
    let t0 = Vec3::new(0.0, 0.0, DEFAULT_DISTANCE);
    let offset = |j: usize| Vec3::new(t[3 * j], t[3 * j + 1], t[3 * j + 2]) - t0;
    let mut mean = Vec3::new(0.0, 0.0, 0.0);
    for (j, r) in rotations.iter().enumerate() {
        mean += r.mul_vec(offset(j));
    }
    let mean = mean * (1.0 / n as f32);
    for (row, r) in d_trans.chunks_exact_mut(3).zip(rotations) {
        let g = r.transpose().mul_vec(mean).to_array();
        for a in 0..3 {
            row[a] += w * 2.0 * g[a] / n as f32;
        }
    }
    w * mean.dot(mean)
}

/// The consistency loss's settings from the depth samples and the run's configuration.
fn ray_settings<'a>(depths: &'a [f32], config: &TrainConfig) -> Result<RaySettings<'a>> {
    let d = DepthSamples::new(depths).map_err(|e| anyhow!("depth samples: {e}"))?;
    RaySettings::new(d, config.background_depth, config.background_weight)
        .map_err(|e| anyhow!("ray settings: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shape-frame prior's gradient against central differences, and its value for a
    /// moved shape: translations `t0 - R_j^T s` give the mean `-s`, so the value `w |s|^2`.
    #[test]
    fn shape_translation_prior_sees_a_moved_shape_and_its_gradient_is_right() {
        let rotations: Vec<Mat3> = [0.3f32, 1.9, 3.4, 5.0]
            .iter()
            .map(|&a| Quat::from_azimuth_elevation(a, 0.2 * a - 0.4).to_matrix())
            .collect();
        let s = Vec3::new(0.05, -0.02, 0.08);
        let t0 = Vec3::new(0.0, 0.0, DEFAULT_DISTANCE);
        let moved: Vec<f32> = rotations
            .iter()
            .flat_map(|r| (t0 - r.transpose().mul_vec(s)).to_array())
            .collect();
        let v = shape_translation_prior(&moved, &rotations, 2.0, &mut [0.0; 12]);
        assert!((v - 2.0 * s.dot(s)).abs() < 1e-6, "{v}");
        let t: Vec<f32> = vec![
            0.1, -0.05, 4.1, -0.07, 0.02, 3.95, 0.03, 0.11, 4.02, -0.12, 0.04, 3.9,
        ];
        let mut g = vec![0.0f32; 12];
        shape_translation_prior(&t, &rotations, 2.0, &mut g);
        let h = 1e-3f32;
        for i in 0..12 {
            let (mut a, mut b) = (t.clone(), t.clone());
            a[i] += h;
            b[i] -= h;
            let mut scratch = [0.0f32; 12];
            let fd = (shape_translation_prior(&a, &rotations, 2.0, &mut scratch)
                - shape_translation_prior(&b, &rotations, 2.0, &mut scratch))
                / (2.0 * h);
            assert!((fd - g[i]).abs() < 1e-3, "{i}: {fd} vs {}", g[i]);
        }
    }

    /// The translation prior's gradient against central differences of its value.
    #[test]
    fn translation_prior_gradient_matches_finite_differences() {
        let t: Vec<f32> = (0..12)
            .map(|i| {
                let base = if i % 3 == 2 { DEFAULT_DISTANCE } else { 0.0 };
                base + 0.03 * ((i * 5 % 7) as f32 - 3.0)
            })
            .collect();
        let mut g = vec![0.0; 12];
        let v = translation_prior(&t, 2.0, &mut g);
        assert!(v > 0.0);
        for i in 0..12 {
            let h = 1e-3;
            let (mut a, mut b) = (t.clone(), t.clone());
            a[i] += h;
            b[i] -= h;
            let mut scratch = vec![0.0; 12];
            let fd = (translation_prior(&a, 2.0, &mut scratch)
                - translation_prior(&b, 2.0, &mut scratch))
                / (2.0 * h);
            assert!((fd - g[i]).abs() < 1e-3, "{i}: {fd} vs {}", g[i]);
        }
        // Offsets that average to zero cost nothing.
        let centred = [0.1, -0.1, 4.05, -0.1, 0.1, 3.95];
        assert!(translation_prior(&centred, 1.0, &mut [0.0; 6]).abs() < 1e-10);
    }
}
