//! The stages of a self-test run, timed on the target's clock, layer by layer for the
//! networks (through [`mvc_infer::forward::Observer`]: the time between two layer outputs is
//! the later layer's; the streamed decoder layers report slice by slice and are summed).

use core::fmt;

use mvc_infer::arch::MAX_LAYERS;
use mvc_infer::consistency_fixed::{self, FixedObservation};
use mvc_infer::forward::Observer;
use mvc_infer::geometry::Pose;
use mvc_infer::model::{Model, ModelConfig, Net, Precision};
use mvc_infer::refine::{self, RefineSettings, Refined};
use mvc_infer::{Error, pose, shape};

use crate::digest;

/// Most layers of one network (the pose network's encoder and its heads).
pub const MAX_NET_LAYERS: usize = MAX_LAYERS + 4;
/// Refinement steps of a run (each one gradient sweep and one or more loss sweeps).
pub const REFINE_STEPS: usize = 3;

/// A monotonic counter: SysTick ticks on a Cortex-M, nanoseconds on the host.
pub trait Clock {
    /// The current count.
    fn now(&mut self) -> u64;
}

/// Where the occupancy grid comes from.
pub enum Occupancy<'m> {
    /// Predicted by the shape network into this buffer (`G^3` bytes).
    Predict(&'m mut [u8]),
    /// Given (the host's shape output, for a target whose RAM cannot hold the grid and the
    /// shape network's arena): the shape stage is skipped.
    Given(&'m [u8]),
}

/// What to run besides the networks and the consistency loss.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Options {
    /// Refine the pose (f32: for targets with an FPU).
    pub refine: bool,
}

/// The test vector.
#[derive(Clone, Copy, Debug)]
pub struct Inputs<'a> {
    /// The model blob (int8).
    pub model: &'a [u8],
    /// The RGB image, interleaved, `image_size^2 * 3` bytes.
    pub image: &'a [u8],
    /// The depth observation of the model's intrinsics, in [`crate::DEPTH_SCALE`] units.
    pub depth: &'a [u16],
}

/// The stages of a run, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Parsing and checking the blob.
    Parse,
    /// The shape network.
    Shape,
    /// The pose network.
    Pose,
    /// The fixed-point consistency loss.
    Consistency,
    /// Pose refinement.
    Refine,
}

impl Stage {
    /// Every stage, in order.
    pub const ALL: [Stage; 5] = [
        Stage::Parse,
        Stage::Shape,
        Stage::Pose,
        Stage::Consistency,
        Stage::Refine,
    ];

    /// The stage's name in reports.
    pub const fn name(self) -> &'static str {
        match self {
            Stage::Parse => "parse",
            Stage::Shape => "shape",
            Stage::Pose => "pose",
            Stage::Consistency => "consistency",
            Stage::Refine => "refine",
        }
    }

    /// The exit status a firmware reports when this stage fails (10 + its index).
    pub const fn exit_code(self) -> i32 {
        10 + self as i32
    }
}

/// A stage that failed, and why.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Failure {
    /// The stage.
    pub stage: Stage,
    /// The error.
    pub error: Error,
}

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} failed: {}", self.stage.name(), self.error)
    }
}

/// One stage's time and digest.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StageResult {
    /// Clock counts the stage took.
    pub ticks: u64,
    /// The digest of its outputs.
    pub digest: u32,
}

/// Clock counts per layer of one network, in layer order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LayerTicks {
    /// Counts of layer `i` at `i`.
    pub ticks: [u64; MAX_NET_LAYERS],
}

impl Default for LayerTicks {
    fn default() -> LayerTicks {
        LayerTicks {
            ticks: [0; MAX_NET_LAYERS],
        }
    }
}

/// Everything a run measured and computed.
#[derive(Clone, Debug, PartialEq)]
pub struct Report {
    /// The model's config.
    pub config: ModelConfig,
    /// Per stage ([`Stage::ALL`] order), `None` if it did not run.
    pub stages: [Option<StageResult>; 5],
    /// The shape network's layers.
    pub shape_layers: LayerTicks,
    /// The pose network's layers (encoder, then heads).
    pub pose_layers: LayerTicks,
    /// The pose the consistency loss and refinement start from (the most probable hypothesis).
    pub pose: Pose,
    /// The consistency loss, Q16.
    pub consistency_q16: u32,
    /// The refinement's result, if it ran.
    pub refined: Option<Refined>,
}

impl Report {
    /// The result of `stage`, if it ran.
    pub fn stage(&self, stage: Stage) -> Option<StageResult> {
        self.stages[stage as usize]
    }
}

/// Times the layers of one network: the count since the previous layer output is added to
/// the reported layer's.
struct LayerClock<'c, C: Clock> {
    clock: &'c mut C,
    last: u64,
    ticks: LayerTicks,
}

impl<C: Clock> LayerClock<'_, C> {
    fn tick(&mut self, layer: usize) {
        let now = self.clock.now();
        if let Some(t) = self.ticks.ticks.get_mut(layer) {
            *t += now.wrapping_sub(self.last);
        }
        self.last = now;
    }
}

impl<C: Clock> Observer for LayerClock<'_, C> {
    fn f32(&mut self, _: Net, layer: usize, _: usize, _: &[f32]) {
        self.tick(layer);
    }
    fn int8(&mut self, _: Net, layer: usize, _: usize, _: &[i16]) {
        self.tick(layer);
    }
}

/// Runs the stages on one test vector (see the crate docs).
///
/// # Errors
/// The first stage that fails, with its error: a blob that does not parse or is not int8,
/// inputs or buffers of the wrong size (an arena shorter than [`Model::arena_len`]).
pub fn run<C: Clock>(
    inputs: &Inputs<'_>,
    arena: &mut [i16],
    occupancy: Occupancy<'_>,
    options: &Options,
    clock: &mut C,
) -> Result<Report, Failure> {
    let fail = |stage| move |error| Failure { stage, error };
    let t = clock.now();
    let model = Model::parse(inputs.model).map_err(fail(Stage::Parse))?;
    if model.precision() != Precision::Int8 {
        return Err(fail(Stage::Parse)(Error::WrongPrecision));
    }
    let blob_crc = inputs
        .model
        .last_chunk::<4>()
        .map_or(0, |b| u32::from_le_bytes(*b));
    let config = *model.config();
    let mut report = Report {
        config,
        stages: [None; 5],
        shape_layers: LayerTicks::default(),
        pose_layers: LayerTicks::default(),
        pose: Pose::look_at(0.0, 0.0, 4.0),
        consistency_q16: 0,
        refined: None,
    };
    mark(&mut report, Stage::Parse, t, clock.now(), blob_crc);

    let occupancy: &[u8] = match occupancy {
        Occupancy::Predict(out) => {
            let start = clock.now();
            report.shape_layers =
                shape_stage(&model, inputs.image, arena, out, clock).map_err(fail(Stage::Shape))?;
            let end = clock.now();
            mark(
                &mut report,
                Stage::Shape,
                start,
                end,
                digest::occupancy(out),
            );
            out
        }
        Occupancy::Given(occ) => occ,
    };

    let start = clock.now();
    let (layers, pose, d) =
        pose_stage(&model, inputs.image, arena, clock).map_err(fail(Stage::Pose))?;
    (report.pose_layers, report.pose) = (layers, pose);
    mark(&mut report, Stage::Pose, start, clock.now(), d);

    let start = clock.now();
    report.consistency_q16 = consistency_stage(&config, &pose, occupancy, inputs.depth)
        .map_err(fail(Stage::Consistency))?;
    let d = digest::consistency(report.consistency_q16);
    mark(&mut report, Stage::Consistency, start, clock.now(), d);

    if options.refine {
        let start = clock.now();
        let r = refine_pose(&config, pose, occupancy, inputs.depth).map_err(fail(Stage::Refine))?;
        report.refined = Some(r);
        mark(
            &mut report,
            Stage::Refine,
            start,
            clock.now(),
            digest::refined(&r),
        );
    }
    Ok(report)
}

// The stages are kept out of line so that their buffers share one stack frame's worth of
// memory on a device instead of adding up in the caller's.

/// The shape network, timed per layer.
#[inline(never)]
fn shape_stage<C: Clock>(
    model: &Model<'_>,
    image: &[u8],
    arena: &mut [i16],
    out: &mut [u8],
    clock: &mut C,
) -> Result<LayerTicks, Error> {
    let mut lc = LayerClock {
        last: clock.now(),
        clock,
        ticks: LayerTicks::default(),
    };
    shape::predict_int8_observed(model, image, arena, out, &mut lc)?;
    Ok(lc.ticks)
}

/// The pose network, timed per layer: the layer times, the most probable pose and the
/// digest of the whole int8 prediction.
#[inline(never)]
fn pose_stage<C: Clock>(
    model: &Model<'_>,
    image: &[u8],
    arena: &mut [i16],
    clock: &mut C,
) -> Result<(LayerTicks, Pose, u32), Error> {
    let mut lc = LayerClock {
        last: clock.now(),
        clock,
        ticks: LayerTicks::default(),
    };
    let fixed = pose::predict_int8_observed(model, image, arena, &mut lc)?;
    let pose = fixed.pose(model.config());
    Ok((lc.ticks, pose, digest::pose(&fixed)))
}

/// The fixed-point consistency loss (Q16) of an occupancy grid (`G^3` bytes) seen from
/// `pose` against a depth observation (the config's intrinsics, [`crate::DEPTH_SCALE`]
/// units), with the config's depth samples and background settings: the consistency stage
/// ([`consistency_fixed::score`]).
///
/// # Errors
/// As [`consistency_fixed::score`] (wrong sizes, a bad pose).
#[inline(never)]
pub fn consistency_stage(
    config: &ModelConfig,
    pose: &Pose,
    occupancy: &[u8],
    depth: &[u16],
) -> Result<u32, Error> {
    consistency_fixed::score(config, occupancy, pose, FixedObservation::Depth(depth))
}

/// Records a stage's time and digest.
fn mark(report: &mut Report, stage: Stage, start: u64, end: u64, digest: u32) {
    report.stages[stage as usize] = Some(StageResult {
        ticks: end.wrapping_sub(start),
        digest,
    });
}

/// Refines `pose` on the occupancy bytes against the depth observation
/// ([`refine::refine_model`]: no float copy of either).
#[inline(never)]
fn refine_pose(
    config: &ModelConfig,
    pose: Pose,
    occupancy: &[u8],
    depth: &[u16],
) -> Result<Refined, Error> {
    let opts = RefineSettings {
        steps: REFINE_STEPS,
        ..RefineSettings::default()
    };
    refine::refine_model(
        config,
        occupancy,
        pose,
        FixedObservation::Depth(depth),
        &opts,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::vec;
    use std::vec::Vec;

    /// The fuzz seeds' tiny models (`docs/INFERENCE.md`, Fuzzing): 32x32 images.
    const TINY_INT8: &[u8] = include_bytes!("../../fuzz/seeds/tiny-int8.mvc");
    const TINY_F32: &[u8] = include_bytes!("../../fuzz/seeds/tiny-f32.mvc");

    struct Counter(u64);
    impl Clock for Counter {
        fn now(&mut self) -> u64 {
            self.0 += 1;
            self.0
        }
    }

    fn vector() -> (Vec<u8>, Vec<u16>) {
        let image = (0..32 * 32 * 3).map(|i| (i * 7 % 256) as u8).collect();
        let depth = (0..32 * 32)
            .map(|i| if i % 5 == 0 { 20_000 } else { 3_500 + i as u16 })
            .collect();
        (image, depth)
    }

    fn heap(blob: &[u8]) -> Vec<i16> {
        vec![0; Model::parse(blob).unwrap().arena_len()]
    }

    #[test]
    fn runs_are_reproducible_and_given_occupancy_agrees() {
        let (image, depth) = vector();
        let inputs = Inputs {
            model: TINY_INT8,
            image: &image,
            depth: &depth,
        };
        let opts = Options { refine: true };
        let mut occ = vec![0u8; 32 * 32 * 32];
        let mut mem = heap(TINY_INT8);
        let a = run(
            &inputs,
            &mut mem,
            Occupancy::Predict(&mut occ),
            &opts,
            &mut Counter(0),
        )
        .unwrap();
        assert!(Stage::ALL.iter().all(|&s| a.stage(s).is_some()));
        let mut occ2 = vec![0u8; 32 * 32 * 32];
        let b = run(
            &inputs,
            &mut heap(TINY_INT8),
            Occupancy::Predict(&mut occ2),
            &opts,
            &mut Counter(0),
        )
        .unwrap();
        assert_eq!(a, b);
        assert_eq!(occ, occ2);
        // The layer clock saw every layer of both networks (each took at least one count).
        let n = a.config.net;
        assert!(
            a.shape_layers.ticks[..n.shape_layers().len()]
                .iter()
                .all(|&t| t > 0)
        );
        let pose_layers = n.pose_layers().len() + n.pose_heads().len();
        assert!(a.pose_layers.ticks[..pose_layers].iter().all(|&t| t > 0));
        let r = a.refined.unwrap();
        assert!(r.loss <= r.initial_loss);

        let c = run(
            &inputs,
            &mut heap(TINY_INT8),
            Occupancy::Given(&occ),
            &opts,
            &mut Counter(0),
        )
        .unwrap();
        assert!(c.stage(Stage::Shape).is_none());
        for s in [Stage::Parse, Stage::Pose, Stage::Consistency, Stage::Refine] {
            assert_eq!(c.stage(s).map(|r| r.digest), a.stage(s).map(|r| r.digest));
        }
        let mut text = std::string::String::new();
        crate::report::write(&mut text, &a, "ticks").unwrap();
        assert!(text.contains("digest shape 0x") && text.contains("layer pose 0 conv2d"));
    }

    #[test]
    fn bad_inputs_fail_at_their_stage() {
        let (image, depth) = vector();
        let opts = Options { refine: true };
        let mut occ = vec![0u8; 32 * 32 * 32];
        let inputs = Inputs {
            model: TINY_F32,
            image: &image,
            depth: &depth,
        };
        // The stage at which a run of `inputs` in `arena` fails.
        let mut failing = |inputs: &Inputs<'_>, arena: &mut [i16]| {
            let r = run(
                inputs,
                arena,
                Occupancy::Predict(&mut occ),
                &opts,
                &mut Counter(0),
            );
            r.map(|_| ()).unwrap_err().stage
        };
        assert_eq!(failing(&inputs, &mut heap(TINY_F32)), Stage::Parse);
        let inputs = Inputs {
            model: TINY_INT8,
            ..inputs
        };
        let mut short = heap(TINY_INT8);
        short.pop();
        assert_eq!(failing(&inputs, &mut short), Stage::Shape);
        let short_depth = Inputs {
            depth: &depth[1..],
            ..inputs
        };
        assert_eq!(
            failing(&short_depth, &mut heap(TINY_INT8)),
            Stage::Consistency
        );
    }
}
