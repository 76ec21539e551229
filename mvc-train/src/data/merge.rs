//! `mvc data merge A B ... --out C`: one dataset from several, for a category gathered from
//! many sources. The inputs must agree on what a learner reads (image sizes, intrinsics, grid,
//! depth encoding); each instance is copied with its files and keeps its split (a split is a
//! property of the instance, so no instance is in two), or all are drawn again with
//! `--resplit SEED`. Instances whose names collide are renamed `<dataset folder>_<name>`.
//! Each instance's provenance (its source file and orientation when the input recorded them,
//! the datasets it was merged from, its old name) goes to `dataset.json`.
//!
//! No two instances may share their cameras: datasets converted with one `--seed` before the
//! cameras depended on the source (or two benchmarks of one seed) give instance `i` of each the
//! same views, which would teach a pose network the index, not the object; the merge refuses
//! them, naming both, since without the meshes it cannot draw new cameras.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use indicatif::ProgressBar;

use super::dataset::{self, LoadSummary, Meta, Provenance, Split, WriteSummary};
use super::instance_files::poses_path;
use crate::io;

/// Settings of a merge.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MergeConfig {
    /// The category of the merged dataset (default: the inputs' common one, else their names
    /// joined by `+`).
    pub category: Option<String>,
    /// Draw the splits again over all instances from this seed (default: keep each
    /// instance's).
    pub resplit: Option<u64>,
}

/// Copies the folder `from` (files and sub-folders) to `to`.
fn copy_dir(from: &Path, to: &Path) -> Result<()> {
    std::fs::create_dir_all(to)
        .with_context(|| format!("{}: cannot create folder", to.display()))?;
    let entries = std::fs::read_dir(from)
        .with_context(|| format!("{}: cannot read folder", from.display()))?;
    for e in entries {
        let e = e.with_context(|| format!("{}: cannot read folder", from.display()))?;
        let (src, dst) = (e.path(), to.join(e.file_name()));
        if src.is_dir() {
            copy_dir(&src, &dst)?;
        } else {
            std::fs::copy(&src, &dst)
                .with_context(|| format!("cannot copy {} to {}", src.display(), dst.display()))?;
        }
    }
    Ok(())
}

/// Checks that `m` agrees with `first` on what a learner reads.
fn check_compatible(first: (&Path, &Meta), m: (&Path, &Meta)) -> Result<()> {
    let (a, b) = (first.1, m.1);
    let fields = [
        ("rgb_size", a.rgb_size == b.rgb_size),
        ("intrinsics", a.intrinsics == b.intrinsics),
        ("grid_size", a.grid_size == b.grid_size),
        ("depth_png_scale", a.depth_png_scale == b.depth_png_scale),
        ("background_depth", a.background_depth == b.background_depth),
    ];
    if let Some((f, _)) = fields.iter().find(|f| !f.1) {
        bail!(
            "{}: its {f} differs from {}'s; only datasets made with the same camera, image and grid settings can be merged",
            m.0.join("dataset.json").display(),
            first.0.join("dataset.json").display()
        );
    }
    Ok(())
}

/// The folder name of a dataset, for renaming and provenance.
fn folder_name(dir: &Path) -> String {
    dir.canonicalize()
        .ok()
        .and_then(|d| d.file_name().map(|n| n.to_string_lossy().into_owned()))
        .unwrap_or_else(|| dir.display().to_string())
}

/// Merges the datasets in `inputs` into a new dataset in `out`, ticking `progress` once per
/// instance.
///
/// # Errors
/// Fewer than two inputs, an output folder that holds a dataset or is an input, inputs that
/// disagree on their camera, image or grid settings, two instances with the same cameras,
/// `--resplit` of a dataset with random training translations, or a file that cannot be
/// read or written (each error names the folder or file).
pub fn merge(
    inputs: &[PathBuf],
    out: &Path,
    cfg: &MergeConfig,
    progress: &ProgressBar,
) -> Result<(WriteSummary, LoadSummary)> {
    let start = Instant::now();
    if inputs.len() < 2 {
        bail!("mvc data merge: give at least two datasets to merge");
    }
    if out.join("dataset.json").exists() {
        bail!(
            "{}: a dataset is already there; choose another --out",
            out.display()
        );
    }
    let out_abs = out.canonicalize().ok();
    let mut metas = Vec::new();
    for dir in inputs {
        if out_abs.is_some() && dir.canonicalize().ok() == out_abs {
            bail!("{}: --out is one of the inputs", out.display());
        }
        metas.push(dataset::read_meta(dir)?);
    }
    for (dir, m) in inputs.iter().zip(&metas).skip(1) {
        check_compatible((&inputs[0], &metas[0]), (dir, m))?;
    }
    if cfg.resplit.is_some()
        && let Some((dir, _)) = inputs.iter().zip(&metas).find(|(_, m)| {
            m.generator
                .as_ref()
                .is_some_and(|g| g.translation_range > 0.0)
        })
    {
        bail!(
            "{}: --resplit cannot be used: this dataset translates its training views only (validation and test views are centred), so its instances must keep their splits",
            dir.join("dataset.json").display()
        );
    }

    // Every instance: (input index, old name, split, new name).
    let mut taken = HashSet::new();
    let mut items = Vec::new();
    for (k, m) in metas.iter().enumerate() {
        let folder = folder_name(&inputs[k]);
        for split in [Split::Train, Split::Val, Split::Test] {
            for name in m.splits.names(split) {
                let mut new = name.clone();
                if taken.contains(&new) {
                    let base = format!("{folder}_{name}");
                    new = base.clone();
                    let mut c = 2;
                    while taken.contains(&new) {
                        new = format!("{base}_{c}");
                        c += 1;
                    }
                }
                taken.insert(new.clone());
                items.push((k, name.clone(), split, new));
            }
        }
    }

    // No two instances with one set of cameras.
    let mut cameras: HashMap<String, usize> = HashMap::new();
    for (i, (k, name, _, _)) in items.iter().enumerate() {
        let path = poses_path(&inputs[*k].join(name));
        if !path.exists() {
            continue;
        }
        let poses: dataset::PosesJson = io::read_json(&path)?;
        let key = serde_json::to_string(&poses.poses)?;
        if let Some(&j) = cameras.get(&key) {
            let (kj, nj) = (items[j].0, &items[j].1);
            bail!(
                "{} and {} have the same cameras (converted with one --seed, by a version whose cameras did not depend on the source?); convert one again with another --seed, or convert the meshes together with `mvc data meshes --in A --in B`",
                inputs[kj].join(nj).display(),
                inputs[*k].join(name).display()
            );
        }
        cameras.insert(key, i);
    }

    std::fs::create_dir_all(out)
        .with_context(|| format!("{}: cannot create folder", out.display()))?;
    progress.set_length(items.len() as u64);
    let splits = cfg
        .resplit
        .map(|seed| dataset::assign_splits(items.len(), seed));
    let mut names = Vec::with_capacity(items.len());
    let mut provenance = BTreeMap::new();
    let mut views = 0;
    for (i, (k, name, split, new)) in items.iter().enumerate() {
        copy_dir(&inputs[*k].join(name), &out.join(new))?;
        let split = splits.as_ref().map_or(*split, |s| s[i]);
        names.push((new.clone(), split));
        let input = inputs[*k].display().to_string();
        let mut p = metas[*k]
            .provenance
            .get(name)
            .cloned()
            .unwrap_or_else(|| Provenance {
                source: inputs[*k].join(name).display().to_string(),
                ..Provenance::default()
            });
        p.merged_from.push(input);
        if new != name {
            p.renamed_from = Some(name.clone());
        }
        provenance.insert(new.clone(), p);
        views += metas[*k].generator.as_ref().map_or(0, |g| g.views);
        progress.inc(1);
    }
    let categories: Vec<&str> = {
        let mut c: Vec<&str> = Vec::new();
        for m in &metas {
            if !c.contains(&m.category.as_str()) {
                c.push(&m.category);
            }
        }
        c
    };
    let category = cfg.category.clone().unwrap_or_else(|| categories.join("+"));
    let mut meta = metas[0].clone();
    meta.source = "merge".into();
    meta.category = category;
    meta.provenance = provenance;
    if let Some(g) = &mut meta.generator {
        g.extra.insert(
            "merged_from".into(),
            inputs
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
        );
        if let Some(seed) = cfg.resplit {
            g.extra.insert("resplit_seed".into(), seed.to_string());
        }
    }
    let w = dataset::finish(out, meta, &names, views, start)?;
    let summary = LoadSummary {
        instances: w.instances,
        views,
        ..LoadSummary::default()
    };
    Ok((w, summary))
}
