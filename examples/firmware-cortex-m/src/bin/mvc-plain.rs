//! Plain inference: the program an embedder writes. The int8 model blob and one RGB image
//! are in flash (`include_bytes!`, from the test-vector folder by `build.rs`), the arena is a
//! static (`memory.rs`, sized at compile time). It parses the blob, runs the shape network
//! on the image with the occupancy streamed one z-slice at a time
//! (`shape::predict_int8_slices`: no `32^3` grid in RAM), counting the occupied voxels and
//! the CRC-32 of the bytes as they come, then the pose network, prints the most probable
//! hypothesis' azimuth and elevation, the translation, the count and the CRC over
//! semihosting and exits with 0 (or 10 + the failed step: parse, shape, pose).
//!
//! Nothing else: no `mvc-selftest`, no digests, no consistency loss or refinement. Built with
//! the `panic-free-proof` feature, it links only if no panic is reachable
//! (`scripts/embed-check.sh` builds it both ways and checks its output against the host's).
//! It needs the shape network's RAM: the mps2 boards and virt, not the micro:bit.
#![no_std]
#![no_main]

#[cfg(given_occupancy)]
compile_error!("mvc-plain runs the shape network, whose grid and arena do not fit the micro:bit");

#[path = "../memory.rs"]
mod memory;
#[cfg_attr(target_arch = "arm", path = "../arm/mod.rs")]
#[cfg_attr(target_arch = "riscv32", path = "../riscv/mod.rs")]
mod platform;

/// The test vector and its model's network sizes (`build.rs`; only the blob and the image
/// are used here).
#[allow(dead_code)]
mod vectors {
    include!(concat!(env!("OUT_DIR"), "/vectors.rs"));
}

use core::fmt::Write;

use mvc_infer::model::{Model, Precision, crc32_update};
use mvc_infer::{Error, pose, shape};
use platform::{BOARD, CLOCK, CORE_HZ};

/// Status when semihosting output cannot be opened.
const NO_OUTPUT: i32 = 2;
/// Status when the output cannot be written.
const WRITE_FAILED: i32 = 4;
/// Status when the blob does not parse or is not int8.
const PARSE_FAILED: i32 = 10;
/// Status when the shape network fails.
const SHAPE_FAILED: i32 = 11;
/// Status when the pose network fails.
const POSE_FAILED: i32 = 12;

/// Occupancy bytes at or above this (0.5) count as occupied.
const OCCUPIED: u8 = 128;

#[cfg_attr(target_arch = "arm", cortex_m_rt::entry)]
#[cfg_attr(target_arch = "riscv32", riscv_rt::entry)]
fn main() -> ! {
    platform::paint_stack();
    let Some(mut out) = platform::stdout() else {
        platform::exit(NO_OUTPUT)
    };
    let code = infer(&mut out).err().unwrap_or(0);
    platform::exit(code)
}

/// Degrees times 1000 of an angle in radians, rounded to nearest (integers only in the
/// output: no float formatting code in the image).
fn millidegrees(radians: f32) -> i32 {
    let md = radians * (180_000.0 / core::f32::consts::PI);
    (if md < 0.0 { md - 0.5 } else { md + 0.5 }) as i32
}

/// The shape network on the image, with what this program needs of the grid made slice by
/// slice: the occupied voxels, the cells, and the CRC-32 of the bytes in grid order (the
/// host's `digest shape`). (A function of its own, not inlined: its stack frame, with the
/// network's, is gone before the pose network's is made.)
#[inline(never)]
fn shape_summary(model: &Model<'_>, arena: &mut [i16]) -> Result<(usize, usize, u32), Error> {
    let (mut occupied, mut cells, mut crc) = (0usize, 0usize, 0xFFFF_FFFFu32);
    shape::predict_int8_slices(model, vectors::IMAGE, arena, &mut |_z, bytes| {
        occupied += bytes.iter().filter(|&&b| b >= OCCUPIED).count();
        cells += bytes.len();
        crc = crc32_update(crc, bytes);
    })?;
    Ok((occupied, cells, !crc))
}

/// The most probable pose hypothesis (the first of equals) and the translation.
struct Best {
    /// Its index.
    index: usize,
    /// The number of hypotheses.
    hypotheses: usize,
    /// Azimuth, radians.
    azimuth: f32,
    /// Elevation, radians.
    elevation: f32,
    /// Its probability.
    probability: f32,
    /// The translation (the default one when the model predicts none).
    translation: mvc_infer::geometry::Vec3,
    /// Whether the model predicted the translation.
    predicted_translation: bool,
}

/// The pose network on the image, reduced to what this program prints. (Not inlined, as
/// [`shape_summary`]: the hypotheses' frame is gone when this returns.)
#[inline(never)]
fn best_pose(model: &Model<'_>, arena: &mut [i16]) -> Result<Best, Error> {
    let fixed = pose::predict_int8(model, vectors::IMAGE, arena)?;
    let prediction = fixed.to_prediction(model.config());
    let (azimuth, elevation, probability) = prediction
        .best()
        .map_or((0.0, 0.0, 0.0), |h| (h.azimuth, h.elevation, h.probability));
    Ok(Best {
        index: prediction.best_index(),
        hypotheses: prediction.hypotheses.len(),
        azimuth,
        elevation,
        probability,
        translation: prediction.translation,
        predicted_translation: fixed.translation.is_some(),
    })
}

fn infer(out: &mut platform::Out) -> Result<(), i32> {
    let w = |r: core::fmt::Result| r.map_err(|_| WRITE_FAILED);
    // The step's status, after printing its error.
    let failed = |out: &mut platform::Out, step: &str, e: Error, code: i32| {
        let _ = writeln!(out, "error {step}: {e}");
        code
    };
    let mut clock = platform::clock()?;
    w(writeln!(
        out,
        "plain board {BOARD} target {} vectors {}",
        env!("MVC_TARGET"),
        vectors::VECTORS
    ))?;
    // Safety: the one call of the program.
    let mem = unsafe { memory::take() };

    let model = Model::parse(vectors::MODEL).map_err(|e| failed(out, "parse", e, PARSE_FAILED))?;
    if model.precision() != Precision::Int8 {
        return Err(failed(out, "parse", Error::WrongPrecision, PARSE_FAILED));
    }

    let t0 = clock.now();
    let (occupied, cells, crc) =
        shape_summary(&model, mem.arena).map_err(|e| failed(out, "shape", e, SHAPE_FAILED))?;
    let t1 = clock.now();
    let best = best_pose(&model, mem.arena).map_err(|e| failed(out, "pose", e, POSE_FAILED))?;
    let t2 = clock.now();
    let (k, t) = (best.index, best.translation);
    let (azimuth, elevation, probability) = (best.azimuth, best.elevation, best.probability);

    w(writeln!(
        out,
        "pose hypothesis {k} of {} azimuth_mdeg {} elevation_mdeg {} probability_e4 {}",
        best.hypotheses,
        millidegrees(azimuth),
        millidegrees(elevation),
        (probability * 10_000.0 + 0.5) as u32
    ))?;
    w(writeln!(
        out,
        "translation {} mm {} {} {}",
        if best.predicted_translation {
            "predicted"
        } else {
            "default"
        },
        (t.x * 1000.0) as i32,
        (t.y * 1000.0) as i32,
        (t.z * 1000.0) as i32
    ))?;
    // The exact values, as f32 bits, to compare with the host's `pose.f32`.
    w(writeln!(
        out,
        "bits pose {:08x} {:08x} translation {:08x} {:08x} {:08x}",
        azimuth.to_bits(),
        elevation.to_bits(),
        t.x.to_bits(),
        t.y.to_bits(),
        t.z.to_bits()
    ))?;
    w(writeln!(
        out,
        "occupied {occupied} of {cells} (occupancy >= 0.5)"
    ))?;
    w(writeln!(out, "digest shape {crc:#010x}"))?;
    w(writeln!(
        out,
        "time shape {} pose {} ticks of {CLOCK} at {CORE_HZ} Hz",
        t1.wrapping_sub(t0),
        t2.wrapping_sub(t1)
    ))?;
    let (statics, stack, region) = memory::usage();
    w(writeln!(
        out,
        "memory static {statics} arena {} stack {stack} stack_region {region} ram {}",
        memory::ARENA_BYTES,
        statics + stack
    ))?;
    w(writeln!(out, "ok"))
}
