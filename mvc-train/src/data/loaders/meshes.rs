//! Folders of meshes made into datasets (`mvc data meshes`): every `.obj`, `.off`, `.stl` and
//! `.ply` below each input folder, including the ShapeNetCore layouts v1
//! (`<synset>/<model>/model.obj`) and v2 (`<synset>/<model>/models/model_normalized.obj`, also
//! with the input folder being the synset folder), named by their model id. Each mesh is turned
//! into the shape frame (y up, front +z) by its source's [`Orient`] (ShapeNet files by default
//! from ShapeNet's frame, y up and front -z), normalised, voxelized and rendered like the
//! benchmark; its voxels are checked ([`crate::data::voxel_check`]) and the collection's look
//! of being upright ([`crate::data::orient::check_upright`]), with doubts listed as warnings
//! in the summary. The cameras of an instance are drawn from its seed and its source path
//! (input folder name and path inside it), so two conversions with one `--seed` do not share
//! cameras, and where each instance came from is kept in `dataset.json`'s `provenance`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use indicatif::ProgressBar;
use mvc_infer::geometry::Mat3;
use rayon::prelude::*;

use super::{obj, off, ply, stl};
use crate::data::dataset::WriteSummary;
use crate::data::dataset::{self, Converted, LoadSummary, Provenance, Skipped};
use crate::data::mesh::Mesh;
use crate::data::orient::{self, Axis, Orient};
use crate::data::rng::{self, Purpose};
use crate::data::synth::{self, ViewConfig};
use crate::data::voxel_check::{self, VoxelCheck};

/// Settings of a mesh folder conversion.
#[derive(Clone, Debug, PartialEq)]
pub struct ConvertConfig {
    /// How the sources are turned upright (for [`convert`]; [`convert_sources`] takes one per
    /// source).
    pub orient: Orient,
    /// The category name for `dataset.json` (default: from ShapeNet synsets or the folder name).
    pub category: Option<String>,
    /// Seed of the cameras and the splits.
    pub seed: u64,
    /// Cameras, rendering and voxels.
    pub view: ViewConfig,
    /// What to do with objects whose voxels fail the checks.
    pub voxel_check: VoxelCheck,
}

/// One input folder of a conversion and how its meshes are turned upright.
#[derive(Clone, Debug, PartialEq)]
pub struct SourceSpec {
    /// The folder.
    pub input: PathBuf,
    /// Its orientation.
    pub orient: Orient,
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
    /// Whether the file sits in a ShapeNet layout (then it is in ShapeNet's frame).
    pub shapenet: bool,
    /// The input folder's name and the file's path inside it (`chair/a/b.obj`): the key of
    /// its cameras.
    pub key: String,
}

/// Whether `s` looks like a ShapeNet synset id (8 digits).
fn is_synset(s: &str) -> bool {
    s.len() == 8 && s.bytes().all(|b| b.is_ascii_digit())
}

/// 64-bit FNV-1a of `s`: a stable key (unlike std's hasher, the same in every build).
fn fnv1a(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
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
    let dir_name = dir
        .canonicalize()
        .ok()
        .and_then(|d| d.file_name().map(|n| n.to_string_lossy().into_owned()))
        .or_else(|| dir.file_name().map(|n| n.to_string_lossy().into_owned()))
        .unwrap_or_default();
    let mut out: Vec<MeshSource> = files
        .into_iter()
        .map(|path| {
            let rel = path.strip_prefix(dir).unwrap_or(&path).to_path_buf();
            // The input folder's own name first: `--in ShapeNetCore.v2/03001627` is a synset.
            let parts: Vec<String> = std::iter::once(dir_name.clone())
                .chain(
                    rel.components()
                        .map(|c| c.as_os_str().to_string_lossy().into_owned()),
                )
                .collect();
            let key = parts.join("/");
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
                Some((synset, model)) if is_synset(&synset) => MeshSource {
                    name: sanitize(&model),
                    path,
                    synset: Some(synset),
                    shapenet: true,
                    key,
                },
                _ => {
                    let stem = rel.with_extension("");
                    let name = sanitize(&stem.to_string_lossy());
                    MeshSource {
                        name,
                        path,
                        synset: None,
                        shapenet: false,
                        key,
                    }
                }
            }
        })
        .collect();
    // Same stem in two formats, or one model id in two synsets: keep both under distinct
    // names.
    dedupe(&mut out, |s| match &s.synset {
        Some(synset) => format!("{synset}_{}", s.name),
        None => format!("{}_{}", s.name, extension(&s.path).unwrap_or_default()),
    });
    Ok(out)
}

/// Renames the second and later sources of a name by `rename` (then by a counter).
fn dedupe(sources: &mut [MeshSource], rename: impl Fn(&MeshSource) -> String) {
    let mut seen = std::collections::HashSet::new();
    for s in sources.iter_mut() {
        if !seen.insert(s.name.clone()) {
            let base = rename(s);
            let mut name = base.clone();
            let mut k = 2;
            while seen.contains(&name) {
                name = format!("{base}_{k}");
                k += 1;
            }
            s.name = name.clone();
            seen.insert(name);
        }
    }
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

/// Turns a mesh into the shape frame by `rotation` (from [`Orient::matrix`]), then normalises
/// it.
///
/// # Errors
/// When the mesh is degenerate.
pub fn orient_and_normalize(mesh: &mut Mesh, rotation: &Mat3) -> Result<()> {
    if *rotation != Mat3::IDENTITY {
        mesh.rotate(rotation);
    }
    mesh.normalize()
}

/// The category name of a ShapeNet synset of the paper's three categories.
pub fn synset_category(s: &str) -> Option<&'static str> {
    match s {
        "03001627" => Some("chair"),
        "02958343" => Some("car"),
        "02691156" => Some("airplane"),
        _ => None,
    }
}

/// Converts the meshes below `input` into a dataset in `out`, turned by `cfg.orient`
/// ([`convert_sources`] with one source).
///
/// # Errors
/// As [`convert_sources`].
pub fn convert(
    input: &Path,
    out: &Path,
    cfg: &ConvertConfig,
    progress: &ProgressBar,
) -> Result<(WriteSummary, LoadSummary)> {
    let spec = SourceSpec {
        input: input.to_path_buf(),
        orient: cfg.orient.clone(),
    };
    convert_sources(&[spec], out, cfg, progress)
}

/// What converting one mesh gave: its instance (name, split, views) or why it was skipped,
/// the doubts about its orientation, and the other warnings about it.
type MeshResult = (Converted, Vec<String>, Vec<String>);

/// The dataset category of the sources: `category` if given, else the paper's name of their
/// common ShapeNet synset (or the synset id), else the first input folder's name.
fn category_of(category: Option<&str>, sources: &[MeshSource], first: &Path) -> String {
    if let Some(c) = category {
        return c.to_string();
    }
    let synsets: Vec<&str> = sources.iter().filter_map(|s| s.synset.as_deref()).collect();
    match synsets.first() {
        Some(s0) if synsets.len() == sources.len() && synsets.iter().all(|s| s == s0) => {
            synset_category(s0).map_or_else(|| s0.to_string(), str::to_string)
        }
        _ => first
            .canonicalize()
            .ok()
            .and_then(|d| d.file_name().map(|n| n.to_string_lossy().into_owned()))
            .unwrap_or_else(|| "meshes".to_string()),
    }
}

/// Converts the meshes below every input folder of `sources` (each turned upright by its own
/// [`Orient`]) into one dataset in `out`, in parallel, ticking `progress` once per mesh. Each
/// instance gets its own cameras (see the module doc) and a split drawn over all of them;
/// instances whose names collide across sources are prefixed with their folder's name. Bad
/// meshes, and with [`VoxelCheck::Skip`] bad voxels, are skipped and listed in the summary;
/// voxel and orientation doubts are listed as its warnings.
///
/// # Errors
/// Bad settings (naming the source), an input folder without meshes, no mesh converted, or
/// an output file that cannot be written.
pub fn convert_sources(
    specs: &[SourceSpec],
    out: &Path,
    cfg: &ConvertConfig,
    progress: &ProgressBar,
) -> Result<(WriteSummary, LoadSummary)> {
    let start = Instant::now();
    cfg.view.validate()?;
    if specs.is_empty() {
        bail!("mvc data meshes: give at least one --in folder");
    }
    let mut sources: Vec<(MeshSource, Mat3, String)> = Vec::new();
    for spec in specs {
        let found = discover(&spec.input)?;
        for src in found {
            let frame = if src.shapenet && spec.orient.is_default() {
                orient::SHAPENET
            } else {
                (Axis::Y, Axis::Z)
            };
            let m = spec
                .orient
                .matrix(frame)
                .with_context(|| format!("--in {}", spec.input.display()))?;
            let d = spec.orient.describe(frame);
            sources.push((src, m, d));
        }
    }
    let folder = |s: &MeshSource| s.key.split('/').next().unwrap_or_default().to_string();
    {
        let mut only: Vec<MeshSource> = sources.iter().map(|s| s.0.clone()).collect();
        dedupe(&mut only, |s| {
            sanitize(&format!("{}_{}", folder(s), s.name))
        });
        for (s, renamed) in sources.iter_mut().zip(only) {
            s.0.name = renamed.name;
        }
    }
    let plain: Vec<MeshSource> = sources.iter().map(|s| s.0.clone()).collect();
    let category = category_of(cfg.category.as_deref(), &plain, &specs[0].input);
    let splits = dataset::assign_splits(sources.len(), cfg.seed);
    progress.set_length(sources.len() as u64);
    let g = cfg.view.grid_size;
    let results: Vec<MeshResult> = sources
        .par_iter()
        .enumerate()
        .map(|(i, (src, rotation, _))| {
            let (mut doubts, mut notes) = (Vec::new(), Vec::new());
            let r = (|| -> Result<()> {
                let mut mesh = read_mesh(&src.path)?;
                orient_and_normalize(&mut mesh, rotation)
                    .with_context(|| format!("{}", src.path.display()))?;
                let mut rng = rng::stream(cfg.seed, Purpose::Views, fnv1a(&src.key));
                let mut inst =
                    synth::render_instance(src.name.clone(), splits[i], &mesh, &mut rng, &cfg.view);
                let voxels = inst.voxels.clone().unwrap_or_default();
                if let Some(shape) = orient::shape_of(&voxels, g) {
                    doubts.extend(orient::check_upright(&category, &shape));
                }
                if cfg.voxel_check != VoxelCheck::Off {
                    let mut q = voxel_check::assess(&mesh, &voxels, g, &inst);
                    if cfg.voxel_check == VoxelCheck::Fill
                        && q.cavity_fraction > voxel_check::HOLLOW_LIMIT
                    {
                        let filled = voxel_check::fill_enclosed(&mesh, &voxels, g);
                        notes.push(format!(
                            "hollow voxels filled ({:.0}% of the enclosed volume was empty)",
                            100.0 * q.cavity_fraction
                        ));
                        q = voxel_check::assess(&mesh, &filled, g, &inst);
                        inst.voxels = Some(filled);
                    }
                    let problems = q.problems();
                    if cfg.voxel_check == VoxelCheck::Skip && !problems.is_empty() {
                        bail!("{} (--voxel-check skip)", problems.join("; "));
                    }
                    notes.extend(problems);
                }
                dataset::write_instance(out, &inst, cfg.view.depth_format, g)
            })();
            progress.inc(1);
            let converted = match r {
                Ok(()) => Ok((src.name.clone(), splits[i], cfg.view.views)),
                Err(e) => Err(Skipped {
                    path: src.path.clone(),
                    reason: format!("{e:#}"),
                }),
            };
            (converted, doubts, notes)
        })
        .collect();
    let mut warnings = Vec::new();
    let mut doubtful = 0usize;
    let mut first_doubt = None;
    let mut converted = Vec::with_capacity(results.len());
    for ((c, doubts, notes), (src, _, _)) in results.into_iter().zip(&sources) {
        if c.is_ok() {
            if let Some(d) = doubts.first() {
                doubtful += 1;
                first_doubt.get_or_insert_with(|| format!("{}: {d}", src.name));
            }
            warnings.extend(doubts.into_iter().chain(notes).map(|reason| Skipped {
                path: src.path.clone(),
                reason,
            }));
        }
        converted.push(c);
    }
    let inputs: Vec<String> = specs
        .iter()
        .map(|s| s.input.display().to_string())
        .collect();
    let (names, mut summary) = dataset::gather(converted, &specs[0].input, "meshes")?;
    if doubtful > 0 && 2 * doubtful >= names.len() {
        warnings.insert(
            0,
            Skipped {
                path: specs[0].input.clone(),
                reason: format!(
                    "{doubtful} of {} {category} meshes look mis-oriented (e.g. {}); check --up, --front or --rotate (docs/DATA.md lists what each common source needs)",
                    names.len(),
                    first_doubt.unwrap_or_default()
                ),
            },
        );
    }
    summary.warnings = warnings;
    let mut meta = cfg.view.meta("meshes", &category, cfg.seed);
    if let Some(gn) = &mut meta.generator {
        gn.extra.insert("input".into(), inputs.join(", "));
        let orientations: Vec<String> = specs
            .iter()
            .map(|s| {
                format!(
                    "{}: {}",
                    s.input.display(),
                    s.orient.describe((Axis::Y, Axis::Z))
                )
            })
            .collect();
        gn.extra
            .insert("orientation".into(), orientations.join("; "));
        gn.extra.insert(
            "voxel_check".into(),
            format!("{:?}", cfg.voxel_check).to_lowercase(),
        );
    }
    let kept: std::collections::HashSet<&str> = names.iter().map(|n| n.0.as_str()).collect();
    for (src, _, orientation) in &sources {
        if kept.contains(src.name.as_str()) {
            meta.provenance.insert(
                src.name.clone(),
                Provenance {
                    source: src.path.display().to_string(),
                    orientation: orientation.clone(),
                    ..Provenance::default()
                },
            );
        }
    }
    let w = dataset::finish(out, meta, &names, summary.views, start)?;
    Ok((w, summary))
}
