//! `mvc-wasm`: `mvc-infer` as a WebAssembly module for `wasm32-unknown-unknown`, with plain
//! `extern "C"` exports and no imports (no wasm-bindgen, no JavaScript glue): any host that
//! can instantiate a module and write into its memory can use it.
//!
//! Usage (see `test/selftest.test.mjs`):
//! 1. `alloc(len) -> ptr` reserves memory (page-aligned, zeroed); copy an int8 blob there and
//!    call `load_model(ptr, len) -> 0` (the blob must stay unchanged while loaded: the model
//!    reads its weights in place). The module allocates the model's arena itself.
//! 2. `image_size()`, `grid_size()`, `hypotheses()` size the buffers; allocate an image
//!    (`image_size^2 * 3` RGB bytes) and the outputs.
//! 3. `shape(image, image_len, out, out_len) -> 0`: the occupancy, `G^3` bytes (`255` = 1),
//!    `[z][y][x]`.
//! 4. `pose(image, image_len, out, out_len) -> n`: `n` f32 written: per hypothesis azimuth,
//!    elevation (radians), probability, then the translation (`mvc_selftest::vectors`).
//! 5. `consistency(occupancy, len, depth, len, azimuth, elevation, tx, ty, tz) -> q16`: the
//!    fixed-point consistency loss of an occupancy grid (bytes) seen from that pose against a
//!    depth image (`u16` thousandths, the model's intrinsics), Q16 (`65536` = 1).
//!
//! 6. `refine(occupancy, len, depth, len, azimuth, elevation, tx, ty, tz, steps, out, out_len)
//!    -> 12`: gradient steps on that pose against the depth image (`mvc_infer::refine`, f32):
//!    writes the refined rotation quaternion `w x y z`, translation, azimuth and elevation,
//!    the initial and final losses and the number of accepted steps (12 f32).
//!
//! The JavaScript package `mvc-wasm/js/` wraps these in typed functions.
//!
//! Every call returns a negative value on error; `error_message(out, len) -> n` then writes
//! the reason (UTF-8, `n` bytes). Ranges are checked: inside the memory, aligned for their
//! element type, and not overlapping the model, its arena or each other.
//!
//! The module runs int8 models only (the deployment format: a quarter of the f32 weights);
//! with the f32 path the module measured 82 KB instead of 63 KB, past the 64 KB goal.
#![no_std]
#![deny(missing_docs)]

mod mem;

use core::fmt::{self, Write};
use core::ptr::addr_of_mut;

use mem::{Range, view, view_mut};
use mvc_infer::consistency_fixed::{self, FixedObservation};
use mvc_infer::geometry::{Pose, Quat, Vec3};
use mvc_infer::model::{Model, Precision};
use mvc_infer::pose::PosePrediction;
use mvc_infer::refine::{self, RefineSettings};
use mvc_infer::{pose as pose_net, shape as shape_net};

/// The floats of a pose prediction: per hypothesis azimuth, elevation, probability, then the
/// translation.
const fn pose_len(hypotheses: usize) -> usize {
    3 * hypotheses + 3
}

/// Writes [`pose_len`] floats of `p` into `out` (as many as fit); returns how many.
fn pose_floats(p: &PosePrediction, out: &mut [f32]) -> usize {
    let values = p
        .hypotheses
        .iter()
        .flat_map(|h| [h.azimuth, h.elevation, h.probability])
        .chain(p.translation.to_array());
    let mut n = 0;
    for (o, v) in out.iter_mut().zip(values) {
        *o = v;
        n += 1;
    }
    n
}

/// Why the last call failed.
#[derive(Clone, Copy, Debug)]
enum ApiError {
    /// `mvc-infer` refused it.
    Infer(mvc_infer::Error),
    /// No model is loaded.
    NoModel,
    /// A range is null, misaligned, outside the memory, or overlaps another.
    BadRange(&'static str),
    /// The memory cannot grow.
    OutOfMemory,
}

impl ApiError {
    /// Writes the message (`mvc-infer`'s text for its errors) without the formatting
    /// machinery (`core::fmt::write` and the integer formatting cost about 4 KB of module).
    fn write_message(&self, w: &mut dyn Write) -> fmt::Result {
        match self {
            ApiError::Infer(e) => e.write_message(w),
            ApiError::NoModel => w.write_str("no model loaded (call load_model first)"),
            ApiError::BadRange(what) => {
                w.write_str(what)?;
                w.write_str(": null, misaligned, outside the memory or overlapping another buffer")
            }
            ApiError::OutOfMemory => w.write_str("out of memory (cannot grow)"),
        }
    }
}

/// The loaded model.
struct State {
    model: Model<'static>,
    blob: Range,
    arena: &'static mut [i16],
    arena_range: Range,
}

static mut STATE: Option<State> = None;
static mut LAST_ERROR: Option<ApiError> = None;

/// The module's state.
fn globals() -> (&'static mut Option<State>, &'static mut Option<ApiError>) {
    // Safety: wasm32-unknown-unknown without threads runs one export at a time and the module
    // imports nothing, so no export re-enters another: each call holds the only references.
    unsafe { (&mut *addr_of_mut!(STATE), &mut *addr_of_mut!(LAST_ERROR)) }
}

/// Records an error and returns -1.
fn fail(e: ApiError) -> i32 {
    *globals().1 = Some(e);
    -1
}

/// Allocates `len` bytes, page-aligned and zeroed; 0 when the memory cannot grow.
#[unsafe(no_mangle)]
pub extern "C" fn alloc(len: usize) -> usize {
    mem::alloc(len)
}

/// Loads a model blob (`len` bytes at `ptr`, which must stay unchanged while loaded) and
/// allocates its arena. Returns 0, or -1 (see `error_message`).
#[unsafe(no_mangle)]
pub extern "C" fn load_model(ptr: usize, len: usize) -> i32 {
    let (state, _) = globals();
    let blob = Range::new(ptr, len);
    if !blob.valid(1) {
        return fail(ApiError::BadRange("model"));
    }
    // The previous model (if any) is dropped first: nothing refers to its blob any more.
    *state = None;
    // Safety: a valid range; the module keeps no other reference into it (the old state is
    // gone, and later calls refuse ranges that overlap it).
    let bytes: &'static [u8] = unsafe { view(blob) };
    let model = match Model::parse(bytes) {
        Ok(m) => m,
        Err(e) => return fail(ApiError::Infer(e)),
    };
    if model.precision() != Precision::Int8 {
        return fail(ApiError::Infer(mvc_infer::Error::WrongPrecision));
    }
    let bytes = 2 * model.arena_len();
    let arena_range = Range::new(mem::alloc(bytes), bytes);
    if !arena_range.valid(2) {
        return fail(ApiError::OutOfMemory);
    }
    // Safety: fresh pages from `alloc` (zeroed: valid i16 values), aligned, owned by the
    // state from now on.
    let arena = unsafe { view_mut(arena_range) };
    *state = Some(State {
        model,
        blob,
        arena,
        arena_range,
    });
    0
}

/// Checks that caller ranges are valid (with their alignments) and overlap neither each
/// other, nor the model's blob or arena.
fn check(state: &State, ranges: &[(Range, usize, &'static str)]) -> Result<(), ApiError> {
    for (i, &(r, align, what)) in ranges.iter().enumerate() {
        let clash = r.overlaps(state.blob)
            || r.overlaps(state.arena_range)
            || ranges[..i].iter().any(|&(o, _, _)| r.overlaps(o));
        if !r.valid(align) || clash {
            return Err(ApiError::BadRange(what));
        }
    }
    Ok(())
}

fn loaded() -> Result<&'static mut State, ApiError> {
    globals().0.as_mut().ok_or(ApiError::NoModel)
}

fn shape_call(image: Range, out: Range) -> Result<(), ApiError> {
    let s = loaded()?;
    check(s, &[(image, 1, "image"), (out, 1, "output")])?;
    // Safety: checked valid and disjoint from each other and the state's buffers.
    let (image, out) = unsafe { (view::<u8>(image), view_mut::<u8>(out)) };
    shape_net::predict_int8(&s.model, image, s.arena, out).map_err(ApiError::Infer)
}

/// The occupancy grid of an RGB image into `out` (`G^3` bytes, `255` = 1). Returns 0, or
/// -1.
#[unsafe(no_mangle)]
pub extern "C" fn shape(image: usize, image_len: usize, out: usize, out_len: usize) -> i32 {
    match shape_call(Range::new(image, image_len), Range::new(out, out_len)) {
        Ok(()) => 0,
        Err(e) => fail(e),
    }
}

fn pose_call(image: Range, out: Range) -> Result<i32, ApiError> {
    let s = loaded()?;
    check(s, &[(image, 1, "image"), (out, 4, "output")])?;
    // Safety: checked as above.
    let (image, out) = unsafe { (view::<u8>(image), view_mut::<f32>(out)) };
    let p = pose_net::predict_int8(&s.model, image, s.arena)
        .map_err(ApiError::Infer)?
        .to_prediction(s.model.config());
    if out.len() < pose_len(p.hypotheses.len()) {
        return Err(ApiError::Infer(mvc_infer::Error::BufferSize {
            input: mvc_infer::error::Input::Output,
            expected: 4 * pose_len(p.hypotheses.len()),
            actual: 4 * out.len(),
        }));
    }
    Ok(pose_floats(&p, out) as i32)
}

/// The pose of an RGB image into `out` (f32: per hypothesis azimuth, elevation, probability,
/// then the translation; `4 (3 K + 3)` bytes). Returns the number of floats, or -1.
#[unsafe(no_mangle)]
pub extern "C" fn pose(image: usize, image_len: usize, out: usize, out_len: usize) -> i32 {
    pose_call(Range::new(image, image_len), Range::new(out, out_len)).unwrap_or_else(fail)
}

fn consistency_call(occupancy: Range, depth: Range, pose: Pose) -> Result<i32, ApiError> {
    let s = loaded()?;
    check(s, &[(occupancy, 1, "occupancy"), (depth, 2, "depth")])?;
    // Safety: checked as above (read-only views).
    let (occ, depth) = unsafe { (view::<u8>(occupancy), view::<u16>(depth)) };
    let q16 =
        consistency_fixed::score(s.model.config(), occ, &pose, FixedObservation::Depth(depth))
            .map_err(ApiError::Infer)?;
    Ok(i32::try_from(q16).unwrap_or(i32::MAX))
}

/// The fixed-point consistency loss (Q16) of an occupancy grid (`G^3` bytes) seen from the
/// pose `(azimuth, elevation)` (radians) and translation `t` against a depth image (`u16`
/// thousandths of a grid unit, the model's intrinsics). Returns the loss, or -1.
#[unsafe(no_mangle)]
#[allow(clippy::too_many_arguments)]
pub extern "C" fn consistency(
    occupancy: usize,
    occupancy_len: usize,
    depth: usize,
    depth_len: usize,
    azimuth: f32,
    elevation: f32,
    tx: f32,
    ty: f32,
    tz: f32,
) -> i32 {
    let pose = Pose {
        rotation: Quat::from_azimuth_elevation(azimuth, elevation),
        translation: Vec3::new(tx, ty, tz),
    };
    consistency_call(
        Range::new(occupancy, occupancy_len),
        Range::new(depth, depth_len),
        pose,
    )
    .unwrap_or_else(fail)
}

/// The floats `refine` writes.
const REFINED_LEN: usize = 12;

#[allow(clippy::too_many_arguments)]
fn refine_call(
    occupancy: Range,
    depth: Range,
    pose: Pose,
    steps: u32,
    out: Range,
) -> Result<i32, ApiError> {
    let s = loaded()?;
    check(
        s,
        &[
            (occupancy, 1, "occupancy"),
            (depth, 2, "depth"),
            (out, 4, "output"),
        ],
    )?;
    // Safety: checked valid and disjoint from each other and the state's buffers.
    let (occ, depth, out) = unsafe {
        (
            view::<u8>(occupancy),
            view::<u16>(depth),
            view_mut::<f32>(out),
        )
    };
    if out.len() < REFINED_LEN {
        return Err(ApiError::Infer(mvc_infer::Error::BufferSize {
            input: mvc_infer::error::Input::Output,
            expected: 4 * REFINED_LEN,
            actual: 4 * out.len(),
        }));
    }
    let opts = RefineSettings {
        steps: steps as usize,
        ..RefineSettings::default()
    };
    let r = refine::refine_model(
        s.model.config(),
        occ,
        pose,
        FixedObservation::Depth(depth),
        &opts,
    )
    .map_err(ApiError::Infer)?;
    let q = r.pose.rotation.to_array();
    let t = r.pose.translation.to_array();
    let (az, el) = r.pose.rotation.azimuth_elevation();
    let values = [
        q[0],
        q[1],
        q[2],
        q[3],
        t[0],
        t[1],
        t[2],
        az,
        el,
        r.initial_loss,
        r.loss,
        r.accepted as f32,
    ];
    for (o, v) in out.iter_mut().zip(values) {
        *o = v;
    }
    Ok(REFINED_LEN as i32)
}

/// Refines the pose `(azimuth, elevation)` (radians), translation `t` of an occupancy grid
/// (`G^3` bytes) against a depth image (`u16` thousandths, the model's intrinsics) with
/// `steps` gradient steps; writes 12 f32 into `out` (quaternion `w x y z`, translation,
/// azimuth, elevation, initial loss, loss, accepted steps). Returns 12, or -1.
#[unsafe(no_mangle)]
#[allow(clippy::too_many_arguments)]
pub extern "C" fn refine(
    occupancy: usize,
    occupancy_len: usize,
    depth: usize,
    depth_len: usize,
    azimuth: f32,
    elevation: f32,
    tx: f32,
    ty: f32,
    tz: f32,
    steps: u32,
    out: usize,
    out_len: usize,
) -> i32 {
    let pose = Pose {
        rotation: Quat::from_azimuth_elevation(azimuth, elevation),
        translation: Vec3::new(tx, ty, tz),
    };
    refine_call(
        Range::new(occupancy, occupancy_len),
        Range::new(depth, depth_len),
        pose,
        steps,
        Range::new(out, out_len),
    )
    .unwrap_or_else(fail)
}

/// The loaded model's input image side, or -1.
#[unsafe(no_mangle)]
pub extern "C" fn image_size() -> i32 {
    loaded().map_or_else(fail, |s| s.model.config().net.image_size as i32)
}

/// The loaded model's occupancy grid side, or -1.
#[unsafe(no_mangle)]
pub extern "C" fn grid_size() -> i32 {
    loaded().map_or_else(fail, |s| s.model.config().net.grid_size() as i32)
}

/// The loaded model's number of pose hypotheses, or -1.
#[unsafe(no_mangle)]
pub extern "C" fn hypotheses() -> i32 {
    loaded().map_or_else(fail, |s| s.model.config().net.hypotheses as i32)
}

/// Bytes of the loaded model's arena, or -1.
#[unsafe(no_mangle)]
pub extern "C" fn arena_bytes() -> i32 {
    loaded().map_or_else(fail, |s| s.arena_range.len as i32)
}

/// The number of outputs in which the int8 kernels this module was built with differ from the
/// portable kernels over `rounds` pseudo-random cases from `seed`
/// ([`mvc_infer::kernels::check::simd_mismatches`]; 0 = bit for bit equal). Only in a build
/// with the `kernel-check` feature.
#[cfg(feature = "kernel-check")]
#[unsafe(no_mangle)]
pub extern "C" fn kernel_check(seed: u32, rounds: u32) -> i32 {
    let n = mvc_infer::kernels::check::simd_mismatches(seed, rounds);
    i32::try_from(n).unwrap_or(i32::MAX)
}

/// Whether this module was built with the SIMD128 kernels (1) or the portable ones (0).
#[unsafe(no_mangle)]
pub extern "C" fn simd() -> i32 {
    i32::from(cfg!(target_feature = "simd128"))
}

/// Writes into a caller buffer, truncating.
struct Truncating<'a> {
    out: &'a mut [u8],
    len: usize,
}

impl Write for Truncating<'_> {
    // (Out of line: one copy for every piece of a message.)
    #[inline(never)]
    fn write_str(&mut self, s: &str) -> fmt::Result {
        for &b in s.as_bytes() {
            if let Some(slot) = self.out.get_mut(self.len) {
                *slot = b;
                self.len += 1;
            }
        }
        Ok(())
    }
}

/// Writes why the last failing call failed (UTF-8, truncated to `len`); returns the bytes
/// written (0 if nothing failed), or -1 for a bad buffer.
#[unsafe(no_mangle)]
pub extern "C" fn error_message(out: usize, len: usize) -> i32 {
    let (state, last) = globals();
    let r = Range::new(out, len);
    let clash = state
        .as_ref()
        .is_some_and(|s| r.overlaps(s.blob) || r.overlaps(s.arena_range));
    if !r.valid(1) || clash {
        return -1;
    }
    let Some(e) = *last else { return 0 };
    // Safety: checked valid and disjoint from the state's buffers.
    let mut w = Truncating {
        out: unsafe { view_mut(r) },
        len: 0,
    };
    let _ = e.write_message(&mut w);
    w.len as i32
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    core::arch::wasm32::unreachable()
}
