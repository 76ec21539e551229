//! `mvc infer`: runs a `.mvc` model on one image through `mvc-infer`, the way a device
//! would: the occupancy grid (`voxels.npy`, `(G, G, G)` indexed `[z][y][x]`), the pose with
//! every hypothesis (`pose.json`), and a shaded render of the voxels from the predicted pose
//! (`render.png`). With `--observation`, it also scores the prediction against that depth or
//! mask image (the consistency loss, f32 and fixed point) and, with `--refine N`, refines the
//! pose by N gradient steps on it.

use std::path::PathBuf;

use anyhow::{Context, Result, anyhow};
use clap::Args as ClapArgs;
use mvc_infer::consistency::{Observation, View};
use mvc_infer::consistency_fixed::{self, FixedObservation};
use mvc_infer::forward::NoObserver;
use mvc_infer::geometry::Pose;
use mvc_infer::grid::Grid;
use mvc_infer::model::Model;
use mvc_infer::refine::{self, RefineSettings};
use serde::Serialize;

use crate::commands::consistency::{Kind, read_observation};
use crate::commands::export::read_rgb;
use crate::export::calibrate::predict;
use crate::{io, render_voxels};

/// Arguments of `mvc infer`.
#[derive(Clone, Debug, ClapArgs)]
pub struct Args {
    /// The model blob (`mvc export`).
    #[arg(long)]
    pub model: PathBuf,
    /// The RGB image (PNG of the model's image size).
    #[arg(long)]
    pub image: PathBuf,
    /// An observed depth or mask image of the object (NPY or PNG, the model's camera).
    #[arg(long)]
    pub observation: Option<PathBuf>,
    /// Whether the observation is a depth image or a mask.
    #[arg(long, value_enum, default_value_t = Kind::Depth)]
    pub kind: Kind,
    /// Gradient steps of pose refinement against the observation.
    #[arg(long, default_value_t = 0)]
    pub refine: usize,
    /// Occupancy at which the render draws the surface (`mvc eval` reports the model's best
    /// threshold on validation; trained models' occupancies rarely reach 0.5).
    #[arg(long, default_value_t = 0.5)]
    pub threshold: f32,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Print the results (what `pose.json` holds) as JSON on stdout, and nothing else.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Serialize)]
struct HypothesisJson {
    azimuth_deg: f32,
    elevation_deg: f32,
    probability: f32,
}

#[derive(Debug, Serialize)]
struct PoseOut {
    quaternion: [f32; 4],
    translation: [f32; 3],
}

impl From<&Pose> for PoseOut {
    fn from(p: &Pose) -> PoseOut {
        PoseOut {
            quaternion: p.rotation.to_array(),
            translation: p.translation.to_array(),
        }
    }
}

#[derive(Debug, Serialize)]
struct ConsistencyJson {
    kind: String,
    loss: f32,
    loss_fixed_point: f32,
    #[serde(skip_serializing_if = "Option::is_none")]
    refined: Option<RefinedJson>,
}

#[derive(Debug, Serialize)]
struct RefinedJson {
    steps: usize,
    accepted: usize,
    loss: f32,
    pose: PoseOut,
}

#[derive(Debug, Serialize)]
struct PoseJson {
    precision: String,
    best: usize,
    pose: PoseOut,
    hypotheses: Vec<HypothesisJson>,
    #[serde(skip_serializing_if = "Option::is_none")]
    consistency: Option<ConsistencyJson>,
}

/// Runs `mvc infer`.
pub fn run(args: &Args) -> Result<()> {
    // With --json, stdout carries the JSON document alone.
    let say = |line: std::fmt::Arguments<'_>| {
        if !args.json {
            println!("{line}");
        }
    };
    let blob = std::fs::read(&args.model)
        .with_context(|| format!("{}: cannot read", args.model.display()))?;
    let model = Model::parse(&blob).map_err(|e| anyhow!("{}: {e}", args.model.display()))?;
    let config = *model.config();
    let image = read_rgb(&args.image, config.net.image_size)?;
    let p = predict(&model, &image, &mut NoObserver)
        .with_context(|| format!("{}", args.image.display()))?;
    let g = config.net.grid_size();
    let grid = Grid::new(&p.occupancy, g).map_err(|e| anyhow!("occupancy: {e}"))?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("{}: cannot create folder", args.out.display()))?;
    io::write_npy(&args.out.join("voxels.npy"), &[g, g, g], &p.occupancy)?;
    let mut pose = p.pose.pose();
    let mut consistency = None;
    if let Some(obs_path) = &args.observation {
        let k = config.intrinsics;
        let obs = read_observation(obs_path, args.kind, &k)?;
        let settings = config
            .ray_settings()
            .map_err(|e| anyhow!("model config: {e}"))?;
        let observation = match args.kind {
            Kind::Depth => Observation::Depth(&obs),
            Kind::Mask => Observation::Mask(&obs),
        };
        let view = View {
            intrinsics: k,
            pose,
            observation,
        };
        let loss = mvc_infer::consistency::loss(&grid, &view, &settings)
            .map_err(|e| anyhow!("{}: {e}", obs_path.display()))?;
        let occ_bytes: Vec<u8> = p
            .occupancy
            .iter()
            .map(|v| (v * 255.0).round().clamp(0.0, 255.0) as u8)
            .collect();
        let (depth_q, mask_q): (Vec<u16>, Vec<u8>) = match args.kind {
            Kind::Depth => (
                obs.iter()
                    .map(|d| (d * 1000.0).round().clamp(0.0, 65535.0) as u16)
                    .collect(),
                vec![],
            ),
            Kind::Mask => (
                vec![],
                obs.iter()
                    .map(|m| (m * 255.0).round().clamp(0.0, 255.0) as u8)
                    .collect(),
            ),
        };
        let fixed_obs = match args.kind {
            Kind::Depth => FixedObservation::Depth(&depth_q),
            Kind::Mask => FixedObservation::Mask(&mask_q),
        };
        let fixed = consistency_fixed::score(&config, &occ_bytes, &pose, fixed_obs)
            .map_err(|e| anyhow!("fixed-point loss: {e}"))?;
        say(format_args!(
            "consistency loss {loss:.6} (fixed point {:.6})",
            consistency_fixed::to_f32(fixed)
        ));
        let refined = if args.refine > 0 {
            let opts = RefineSettings {
                steps: args.refine,
                ..RefineSettings::default()
            };
            let r = refine::refine(&grid, &view, &settings, &opts)
                .map_err(|e| anyhow!("refinement: {e}"))?;
            say(format_args!(
                "refined in {} of {} steps: loss {:.6} -> {:.6}",
                r.accepted, args.refine, r.initial_loss, r.loss
            ));
            pose = r.pose;
            Some(RefinedJson {
                steps: args.refine,
                accepted: r.accepted,
                loss: r.loss,
                pose: PoseOut::from(&r.pose),
            })
        } else {
            None
        };
        consistency = Some(ConsistencyJson {
            kind: format!("{:?}", args.kind).to_lowercase(),
            loss,
            loss_fixed_point: consistency_fixed::to_f32(fixed),
            refined,
        });
    }
    let json = PoseJson {
        precision: format!("{:?}", model.precision()).to_lowercase(),
        best: p.pose.best_index(),
        pose: PoseOut::from(&p.pose.pose()),
        hypotheses: p
            .pose
            .hypotheses
            .iter()
            .map(|h| HypothesisJson {
                azimuth_deg: h.azimuth.to_degrees(),
                elevation_deg: h.elevation.to_degrees(),
                probability: h.probability,
            })
            .collect(),
        consistency,
    };
    io::write_json(&args.out.join("pose.json"), &json)?;
    let render =
        render_voxels::render(&grid, &config.intrinsics.scaled(4.0), &pose, args.threshold);
    io::write_png(&args.out.join("render.png"), &render)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&json)?);
    } else {
        println!(
            "wrote voxels.npy, pose.json and render.png to {}",
            args.out.display()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::commands::export::{self, FormatArg, SizeArg};

    #[test]
    fn export_then_infer_with_refinement() {
        let dir = tempfile::tempdir().unwrap();
        let image = crate::export::synthetic_images(32, 1, 9).remove(0);
        let img_path = dir.path().join("in.png");
        io::write_png(
            &img_path,
            &io::Image8 {
                width: 32,
                height: 32,
                channels: 3,
                data: image,
            },
        )
        .unwrap();
        let depth: Vec<f32> = (0..32 * 32i32)
            .map(|i| {
                if (i % 32 - 16).pow(2) + (i / 32 - 16).pow(2) < 60 {
                    4.0
                } else {
                    20.0
                }
            })
            .collect();
        let obs = dir.path().join("depth.npy");
        io::write_npy(&obs, &[32, 32], &depth).unwrap();
        for format in [FormatArg::F32, FormatArg::Int8] {
            let model = dir.path().join(format!("{format:?}.mvc"));
            export::run(&export::Args {
                run: None,
                random_init: Some(4),
                size: SizeArg::Tiny,
                predict_translation: true,
                format,
                out: model.clone(),
                calibration: None,
                calibration_count: 3,
            })
            .unwrap();
            let out = dir.path().join(format!("out-{format:?}"));
            run(&Args {
                model,
                image: img_path.clone(),
                observation: Some(obs.clone()),
                kind: Kind::Depth,
                refine: 3,
                threshold: 0.5,
                out: out.clone(),
                json: false,
            })
            .unwrap();
            let v = io::read_npy(&out.join("voxels.npy")).unwrap();
            assert_eq!(v.shape, vec![32, 32, 32]);
            let json: serde_json::Value = io::read_json(&out.join("pose.json")).unwrap();
            let c = &json["consistency"];
            let (l0, l1) = (
                c["loss"].as_f64().unwrap(),
                c["refined"]["loss"].as_f64().unwrap(),
            );
            assert!(l1 <= l0, "{l0} {l1}");
            assert!((c["loss_fixed_point"].as_f64().unwrap() - l0).abs() < 0.01 * l0 + 1e-3);
            assert_eq!(io::read_png(&out.join("render.png")).unwrap().width, 128);
        }
        let bad = dir.path().join("bad.mvc");
        std::fs::write(&bad, b"MVCW not really").unwrap();
        let e = run(&Args {
            model: bad,
            image: img_path,
            observation: None,
            kind: Kind::Depth,
            refine: 0,
            threshold: 0.5,
            out: dir.path().join("x"),
            json: false,
        })
        .unwrap_err();
        assert!(format!("{e:#}").contains("bad.mvc"), "{e:#}");
    }
}
