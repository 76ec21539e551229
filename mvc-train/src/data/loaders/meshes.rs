//! Folders of meshes made into datasets (`mvc data meshes`): every `.obj`, `.off`, `.stl` and
//! `.ply` below the input folder, including the ShapeNetCore layouts v1
//! (`<synset>/<model>/model.obj`) and v2 (`<synset>/<model>/models/model_normalized.obj`),
//! named `<synset>_<model>`. Each mesh is turned y-up (`--up z` for z-up sources, mapping
//! `(x, y, z) -> (x, z, -y)`, so a z-up model whose front faces -y ends facing +z), turned
//! about y by `--yaw`, normalised, voxelized and rendered like the benchmark.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use indicatif::ProgressBar;
use mvc_infer::geometry::{Mat3, Vec3};
use rayon::prelude::*;

use super::{obj, off, ply, stl};
use crate::data::dataset::WriteSummary;
use crate::data::dataset::{self, Converted, LoadSummary, Skipped};
use crate::data::mesh::Mesh;
use crate::data::rng::{self, Purpose};
use crate::data::synth::{self, ViewConfig};

/// Which axis of a source points up.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum UpAxis {
    /// y up (OBJ and ShapeNet convention; nothing to do).
    #[default]
    Y,
    /// z up (CAD, Blender and many PLY/STL files).
    Z,
}

/// Settings of a mesh folder conversion.
#[derive(Clone, Debug, PartialEq)]
pub struct ConvertConfig {
    /// Up axis of the sources.
    pub up: UpAxis,
    /// Turn about the up axis after orienting, degrees (`R_y`, +x toward -z).
    pub yaw_deg: f32,
    /// The category name for `dataset.json` (default: from ShapeNet synsets or the folder name).
    pub category: Option<String>,
    /// Seed of the cameras and the splits.
    pub seed: u64,
    /// Cameras, rendering and voxels.
    pub view: ViewConfig,
}

/// A mesh file found in a folder, and the instance name it gets.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MeshSource {
    /// The instance name.
    pub name: String,
    /// The file.
    pub path: PathBuf,
    /// The ShapeNet synset, when the file sits in a ShapeNet layout.
    pub synset: Option<String>,
}

const EXTENSIONS: [&str; 4] = ["obj", "off", "stl", "ply"];

fn extension(p: &Path) -> Option<String> {
    p.extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
}

fn sanitize(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// The mesh files below `dir`, sorted by path.
///
/// # Errors
/// When `dir` cannot be read or holds no mesh file (the error names the folder).
pub fn discover(dir: &Path) -> Result<Vec<MeshSource>> {
    let mut files = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let entries = std::fs::read_dir(&d)
            .with_context(|| format!("{}: cannot read folder", d.display()))?;
        for entry in entries {
            let path = entry
                .with_context(|| format!("{}: cannot read folder", d.display()))?
                .path();
            let hidden = path
                .file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with('.'));
            if hidden {
                continue;
            }
            if path.is_dir() {
                stack.push(path);
            } else if extension(&path).is_some_and(|e| EXTENSIONS.contains(&e.as_str())) {
                files.push(path);
            }
        }
    }
    files.sort();
    if files.is_empty() {
        bail!(
            "{}: no mesh files (.obj, .off, .stl, .ply) in this folder",
            dir.display()
        );
    }
    let mut out: Vec<MeshSource> = files
        .into_iter()
        .map(|path| {
            let rel = path.strip_prefix(dir).unwrap_or(&path).to_path_buf();
            let parts: Vec<String> = rel
                .components()
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .collect();
            let file = parts.last().cloned().unwrap_or_default();
            let n = parts.len();
            let shapenet = match file.as_str() {
                "model.obj" if n >= 3 => Some((parts[n - 3].clone(), parts[n - 2].clone())),
                "model_normalized.obj" if n >= 4 && parts[n - 2] == "models" => {
                    Some((parts[n - 4].clone(), parts[n - 3].clone()))
                }
                _ => None,
            };
            match shapenet {
                Some((synset, model)) => MeshSource {
                    name: sanitize(&format!("{synset}_{model}")),
                    path,
                    synset: Some(synset),
                },
                None => {
                    let stem = rel.with_extension("");
                    let name = sanitize(&stem.to_string_lossy());
                    MeshSource {
                        name,
                        path,
                        synset: None,
                    }
                }
            }
        })
        .collect();
    // Same stem in two formats: keep both under distinct names.
    let mut seen = std::collections::HashMap::new();
    for s in &mut out {
        let count = seen.entry(s.name.clone()).or_insert(0usize);
        *count += 1;
        if *count > 1 {
            s.name = format!("{}_{}", s.name, extension(&s.path).unwrap_or_default());
        }
    }
    Ok(out)
}

/// Reads a mesh file by its extension.
///
/// # Errors
/// An error naming the file: an unknown extension, or the format reader's error.
pub fn read_mesh(path: &Path) -> Result<Mesh> {
    match extension(path).as_deref() {
        Some("obj") => obj::read(path),
        Some("off") => off::read(path),
        Some("stl") => stl::read(path),
        Some("ply") => ply::read(path),
        _ => bail!(
            "{}: unknown mesh format (use .obj, .off, .stl or .ply)",
            path.display()
        ),
    }
}

/// Turns a mesh y-up (from `up`) and by `yaw_deg` about y, then normalises it.
///
/// # Errors
/// When the mesh is degenerate.
pub fn orient_and_normalize(mesh: &mut Mesh, up: UpAxis, yaw_deg: f32) -> Result<()> {
    if up == UpAxis::Z {
        mesh.map_positions(|p| Vec3::new(p.x, p.z, -p.y));
    }
    if yaw_deg != 0.0 {
        let (s, c) = yaw_deg.to_radians().sin_cos();
        mesh.rotate(&Mat3([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]));
    }
    mesh.normalize()
}

/// The category name of a ShapeNet synset of the paper's three categories.
fn synset_category(s: &str) -> Option<&'static str> {
    match s {
        "03001627" => Some("chair"),
        "02958343" => Some("car"),
        "02691156" => Some("airplane"),
        _ => None,
    }
}

/// Converts the meshes below `input` into a dataset in `out`, in parallel, ticking `progress`
/// once per mesh. Bad meshes are skipped and listed in the returned summary.
///
/// # Errors
/// Bad settings, an input folder without meshes, no mesh converted, or an output file that
/// cannot be written.
pub fn convert(
    input: &Path,
    out: &Path,
    cfg: &ConvertConfig,
    progress: &ProgressBar,
) -> Result<(WriteSummary, LoadSummary)> {
    let start = Instant::now();
    cfg.view.validate()?;
    let sources = discover(input)?;
    let splits = dataset::assign_splits(sources.len(), cfg.seed);
    progress.set_length(sources.len() as u64);
    let results: Vec<Converted> = sources
        .par_iter()
        .enumerate()
        .map(|(i, src)| {
            let r = (|| -> Result<()> {
                let mut mesh = read_mesh(&src.path)?;
                orient_and_normalize(&mut mesh, cfg.up, cfg.yaw_deg)
                    .with_context(|| format!("{}", src.path.display()))?;
                let mut rng = rng::stream(cfg.seed, Purpose::Views, i as u64);
                let inst =
                    synth::render_instance(src.name.clone(), splits[i], &mesh, &mut rng, &cfg.view);
                dataset::write_instance(out, &inst, cfg.view.depth_format, cfg.view.grid_size)
            })();
            progress.inc(1);
            match r {
                Ok(()) => Ok((src.name.clone(), splits[i], cfg.view.views)),
                Err(e) => Err(Skipped {
                    path: src.path.clone(),
                    reason: format!("{e:#}"),
                }),
            }
        })
        .collect();
    let (names, summary) = dataset::gather(results, input, "meshes")?;
    let category = cfg.category.clone().unwrap_or_else(|| {
        let synsets: Vec<&str> = sources.iter().filter_map(|s| s.synset.as_deref()).collect();
        match synsets.first() {
            Some(first) if synsets.len() == sources.len() && synsets.iter().all(|s| s == first) => {
                synset_category(first).map_or_else(|| first.to_string(), str::to_string)
            }
            _ => input.file_name().map_or_else(
                || "meshes".to_string(),
                |n| n.to_string_lossy().into_owned(),
            ),
        }
    });
    let mut meta = cfg.view.meta("meshes", &category, cfg.seed);
    if let Some(g) = &mut meta.generator {
        g.extra.insert("input".into(), input.display().to_string());
        g.extra
            .insert("up".into(), format!("{:?}", cfg.up).to_lowercase());
        g.extra.insert("yaw_deg".into(), cfg.yaw_deg.to_string());
    }
    let w = dataset::finish(out, meta, &names, summary.views, start)?;
    Ok((w, summary))
}
