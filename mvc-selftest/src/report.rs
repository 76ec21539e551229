//! The text of a run's report, the same on every target (the firmware prints it over
//! semihosting, the host tool writes it as the expected output), one fact per line:
//!
//! ```text
//! model image 64 encoder 8 16 32 64 128 features 100 100 decoder 128 64 32 16 8 hypotheses 8 translation 0
//! digest parse 0x1c2f9e07            one per stage that ran: these lines must match the host's
//! digest shape 0x5be0a1d3
//! time shape 3081234 ticks           the stage's clock counts (ticks or ns)
//! layer shape 0 conv2d macs 884736 ticks 104321
//! value consistency_q16 812
//! value refine accepted 3 initial_loss_e6 12345 loss_e6 11012
//! ```
//!
//! Numbers are integers only (no float formatting code in a firmware): losses in millionths.

use core::fmt::{self, Write};

use mvc_infer::arch::{Layer, Op};

use crate::run::{LayerTicks, Report, Stage};

/// A layer operation's name in reports.
pub const fn op_name(op: Op) -> &'static str {
    match op {
        Op::Conv2d { .. } => "conv2d",
        Op::MaxPool2d { .. } => "maxpool2d",
        Op::Dense { .. } => "dense",
        Op::ConvTranspose3d { .. } => "convtranspose3d",
        Op::Conv3d { .. } => "conv3d",
    }
}

fn list(w: &mut dyn Write, name: &str, values: &[usize]) -> fmt::Result {
    write!(w, " {name}")?;
    values.iter().try_for_each(|v| write!(w, " {v}"))
}

fn layers(
    w: &mut dyn Write,
    net: &str,
    layers: impl Iterator<Item = Layer>,
    ticks: &LayerTicks,
    unit: &str,
) -> fmt::Result {
    for (i, (l, t)) in layers.zip(ticks.ticks.iter()).enumerate() {
        writeln!(
            w,
            "layer {net} {i} {} macs {} {unit} {t}",
            op_name(l.op),
            l.macs()
        )?;
    }
    Ok(())
}

/// Millionths of a loss, for printing without float formatting.
fn micro(v: f32) -> i64 {
    (v * 1e6) as i64
}

/// Writes `report`; clock counts are labelled with `unit` (`ticks`, `ns`).
///
/// # Errors
/// Those of the writer.
#[inline(never)]
pub fn write(w: &mut dyn Write, report: &Report, unit: &str) -> fmt::Result {
    let n = &report.config.net;
    write!(w, "model image {}", n.image_size)?;
    list(w, "encoder", &n.encoder_channels)?;
    list(w, "features", &n.feature_sizes)?;
    list(w, "decoder", &n.decoder_channels)?;
    writeln!(
        w,
        " hypotheses {} translation {}",
        n.hypotheses,
        u8::from(n.predict_translation)
    )?;
    for s in Stage::ALL {
        if let Some(r) = report.stage(s) {
            writeln!(w, "digest {} 0x{:08x}", s.name(), r.digest)?;
        }
    }
    for s in Stage::ALL {
        if let Some(r) = report.stage(s) {
            writeln!(w, "time {} {} {unit}", s.name(), r.ticks)?;
        }
    }
    if report.stage(Stage::Shape).is_some() {
        let shape = n.shape_layers();
        layers(
            w,
            "shape",
            shape.iter().copied(),
            &report.shape_layers,
            unit,
        )?;
    }
    if report.stage(Stage::Pose).is_some() {
        let encoder = n.pose_layers();
        let heads = n.pose_heads();
        let all = encoder.iter().copied().chain(heads.iter().map(|h| h.1));
        layers(w, "pose", all, &report.pose_layers, unit)?;
    }
    if report.stage(Stage::Consistency).is_some() {
        writeln!(w, "value consistency_q16 {}", report.consistency_q16)?;
    }
    if let Some(r) = &report.refined {
        writeln!(
            w,
            "value refine accepted {} initial_loss_e6 {} loss_e6 {}",
            r.accepted,
            micro(r.initial_loss),
            micro(r.loss)
        )?;
    }
    Ok(())
}
