//! What a load or a dataset write made and skipped: the summaries the `mvc data` commands print,
//! and the last step shared by every writer (the splits record and `dataset.json`).

use std::fmt;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Result, bail};

use super::dataset::{Meta, Split, Splits};
use crate::io;

/// An input that was skipped, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct Skipped {
    /// The instance folder or file.
    pub path: PathBuf,
    /// The error, naming the bad file.
    pub reason: String,
}

/// What a load or conversion read and what it skipped.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LoadSummary {
    /// Instances loaded.
    pub instances: usize,
    /// Views loaded.
    pub views: usize,
    /// Inputs skipped, with their errors.
    pub skipped: Vec<Skipped>,
    /// Inputs kept with a doubt (a voxel check, a look of being mis-oriented), and the
    /// collection's own warnings (with the input folder as the path).
    pub warnings: Vec<Skipped>,
}

impl fmt::Display for LoadSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} instances ({} views), {} skipped",
            self.instances,
            self.views,
            self.skipped.len()
        )?;
        for s in &self.skipped {
            write!(f, "\n  skipped {}: {}", s.path.display(), s.reason)?;
        }
        for s in &self.warnings {
            write!(f, "\n  warning {}: {}", s.path.display(), s.reason)?;
        }
        Ok(())
    }
}

/// What a dataset writer made.
#[derive(Clone, Debug, PartialEq)]
pub struct WriteSummary {
    /// Instances written.
    pub instances: usize,
    /// Views written.
    pub views: usize,
    /// Instances in the train, validation and test splits.
    pub split_counts: [usize; 3],
    /// Wall time, seconds.
    pub seconds: f64,
}

/// The splits record of `names` with their splits, and the count of each.
pub fn splits_of(names: &[(String, Split)]) -> (Splits, [usize; 3]) {
    let mut splits = Splits::default();
    let mut counts = [0; 3];
    for (n, s) in names {
        splits.push(*s, n.clone());
        counts[*s as usize] += 1;
    }
    (splits, counts)
}

/// Writes `dataset.json` (`meta` with the splits of `names`) after the instances, and returns
/// the summary of the whole write, timed from `start`.
///
/// # Errors
/// When the file cannot be written.
pub fn finish(
    out: &Path,
    mut meta: Meta,
    names: &[(String, Split)],
    views: usize,
    start: Instant,
) -> Result<WriteSummary> {
    let (splits, split_counts) = splits_of(names);
    meta.splits = splits;
    io::write_json(&out.join("dataset.json"), &meta)?;
    Ok(WriteSummary {
        instances: names.len(),
        views,
        split_counts,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// One input of a conversion: its instance name, split and number of views, or why it was
/// skipped.
pub type Converted = Result<(String, Split, usize), Skipped>;

/// Gathers the results of converting `total` inputs of `input` (called `what`, e.g. "meshes"):
/// the converted instances with their splits, and the summary of what was loaded and skipped.
///
/// # Errors
/// When no input was converted (the error quotes the first skip).
pub fn gather(
    results: Vec<Converted>,
    input: &Path,
    what: &str,
) -> Result<(Vec<(String, Split)>, LoadSummary)> {
    let total = results.len();
    let mut summary = LoadSummary::default();
    let mut names = Vec::new();
    for r in results {
        match r {
            Ok((name, split, views)) => {
                summary.instances += 1;
                summary.views += views;
                names.push((name, split));
            }
            Err(s) => summary.skipped.push(s),
        }
    }
    if names.is_empty() {
        let why = summary
            .skipped
            .first()
            .map(|s| s.reason.clone())
            .unwrap_or_default();
        bail!(
            "{}: none of the {total} {what} could be converted (first error: {why})",
            input.display()
        );
    }
    Ok((names, summary))
}
