//! `report.md`: the metrics of one evaluation as a Markdown page.

use std::fmt::Write;

use super::bootstrap::Interval;
use super::paper;
use super::score::Metrics;
use crate::train::config::{ObsKind, Supervision};

/// Formats an optional number.
fn opt(v: Option<f32>, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.digits$}"))
}

/// ` [lo, hi]` of an interval, or nothing.
fn ci(i: Option<Interval>, digits: usize) -> String {
    i.map_or(String::new(), |i| {
        format!(" [{:.digits$}, {:.digits$}]", i.lo, i.hi)
    })
}

/// The report of `m`; with the training setting known, the paper's numbers for `category`
/// beside ours.
pub fn markdown(m: &Metrics, setting: Option<(Supervision, ObsKind)>, category: &str) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Evaluation\n");
    let _ = writeln!(s, "- model: {}", m.model);
    let _ = writeln!(
        s,
        "- data: `{}`, split {:?}: {} objects, {} images",
        m.data, m.split, m.objects, m.images
    );
    let _ = writeln!(
        s,
        "- frame alignment (predicted to ground-truth frame, quaternion w x y z): [{:.4}, {:.4}, {:.4}, {:.4}], soft IoU on the alignment set {:.3} (unaligned {:.3})",
        m.alignment[0],
        m.alignment[1],
        m.alignment[2],
        m.alignment[3],
        m.alignment_score.0,
        m.alignment_score.1
    );
    let _ = writeln!(
        s,
        "- binarisation threshold {:.2} (best on validation: IoU {:.3})\n",
        m.threshold, m.val_iou
    );
    let iv = m.intervals.as_ref();
    if let Some(iv) = iv {
        let _ = writeln!(
            s,
            "Brackets: {:.0}% confidence intervals, a bootstrap over the {} objects ({} resamples, fixed seed).\n",
            iv.level * 100.0,
            iv.objects,
            iv.resamples
        );
    }
    let _ = writeln!(
        s,
        "| measure | ours | paper (ShapeNet {category}) |\n|---|---|---|"
    );
    let p = setting.and_then(|(sup, obs)| paper::cell(category, sup, obs));
    let _ = writeln!(
        s,
        "| IoU | {:.3}{} | {} |",
        m.iou,
        ci(iv.map(|i| i.iou), 3),
        opt(p.map(|p| p.iou), 2)
    );
    if let Some(b) = m.baseline {
        let _ = writeln!(
            s,
            "| IoU of the mean-shape baseline (the {} training shapes' mean, threshold {:.2}) | {:.3} ({:+.3}) | - |",
            b.train_objects,
            b.threshold,
            b.iou,
            m.iou - b.iou
        );
    }
    let _ = writeln!(
        s,
        "| Acc_pi/6 | {}{} | {} |",
        opt(m.acc_pi_6, 3),
        ci(iv.and_then(|i| i.acc_pi_6), 3),
        opt(p.and_then(|p| p.pose).map(|x| x.0), 2)
    );
    let _ = writeln!(
        s,
        "| median rotation error (deg) | {}{} | {} |",
        opt(m.median_rotation_error_deg, 1),
        ci(iv.and_then(|i| i.median_rotation_error_deg), 1),
        opt(p.and_then(|p| p.pose).map(|x| x.1), 1)
    );
    let _ = writeln!(
        s,
        "| mean translation error | {} | - |",
        opt(m.mean_translation_error, 3)
    );
    s
}
