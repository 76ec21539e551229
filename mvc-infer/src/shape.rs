//! Shape inference: one 64x64 RGB image to a `32^3` occupancy grid (laid out as
//! [`crate::grid`]: `[z][y][x]`), f32 or int8, inside the caller's arena.
//!
//! ```
//! # fn demo(blob: &[u8], image: &[u8]) -> Result<(), mvc_infer::Error> {
//! use mvc_infer::{model::Model, shape};
//! let model = Model::parse(blob)?;
//! let mut arena = vec![0i16; model.arena_len()];
//! let mut occupancy = [0u8; 32 * 32 * 32];
//! shape::predict_int8(&model, image, &mut arena, &mut occupancy)?;
//! # Ok(()) }
//! ```
//! (`vec!` for brevity: on a device the arena is a `static` array of
//! [`crate::arch::NetConfig::arena_len`] elements, a `const fn`.)

use crate::arena::plan;
use crate::error::{Error, Input, check_len};
use crate::forward::{self, F32Exec, INPUT_LAYER, Int8Exec, NoObserver, Observer, Scratch};
use crate::kernels::lut;
use crate::model::{Model, Net, Precision, Role};

/// Converts an interleaved RGB8 image into the `(H, W, 4)` f32 input.
pub(crate) fn input_f32(model: &Model<'_>, image: &[u8], out: &mut [f32]) -> Result<(), Error> {
    let c = model.config();
    let s = c.net.image_size;
    check_len(image.len(), s * s * 3, Input::Image)?;
    debug_assert!(
        out.len() >= s * s * 4,
        "the plan's input region holds the image"
    );
    for (o, px) in out.chunks_exact_mut(4).zip(image.chunks_exact(3)) {
        for k in 0..3 {
            o[k] = f32::from(px[k]) * c.input_scale[k] + c.input_offset[k];
        }
        o[3] = 0.0;
    }
    Ok(())
}

/// Converts an interleaved RGB8 image into the `(H, W, 4)` int8 input through the
/// network's input table.
pub(crate) fn input_int8(
    model: &Model<'_>,
    net: Net,
    image: &[u8],
    out: &mut [i16],
) -> Result<(), Error> {
    let s = model.config().net.image_size;
    check_len(image.len(), s * s * 3, Input::Image)?;
    let table = model.require(net, INPUT_LAYER, Role::InputTable)?;
    debug_assert!(
        out.len() >= s * s * 4,
        "the plan's input region holds the image"
    );
    for (o, px) in out.chunks_exact_mut(4).zip(image.chunks_exact(3)) {
        for k in 0..3 {
            o[k] = table.i16_at(k * 256 + usize::from(px[k]));
        }
        o[3] = 0;
    }
    Ok(())
}

fn check_io(model: &Model<'_>, precision: Precision, out_len: usize) -> Result<usize, Error> {
    if model.precision() != precision {
        return Err(Error::WrongPrecision);
    }
    let g = model.config().net.grid_size();
    check_len(out_len, g * g * g, Input::Prediction)?;
    Ok(g)
}

/// The occupancy grid of an image (interleaved RGB8, `image_size^2 * 3` bytes) from an f32
/// model, values in `[0, 1]`.
///
/// # Errors
/// [`Error::WrongPrecision`] for an int8 model, [`Error::BufferSize`] for an image, arena
/// (see [`Model::arena_len`]) or output of the wrong size.
pub fn predict_f32(
    model: &Model<'_>,
    image: &[u8],
    arena: &mut [f32],
    occupancy: &mut [f32],
) -> Result<(), Error> {
    predict_f32_observed(model, image, arena, occupancy, &mut NoObserver)
}

/// As [`predict_f32`], reporting every layer's output to `obs` (calibration, checks).
///
/// # Errors
/// As [`predict_f32`].
pub fn predict_f32_observed(
    model: &Model<'_>,
    image: &[u8],
    arena: &mut [f32],
    occupancy: &mut [f32],
    obs: &mut dyn Observer,
) -> Result<(), Error> {
    check_io(model, Precision::F32, occupancy.len())?;
    let p = plan(model.config(), Precision::F32, Net::Shape);
    forward::check_arena(arena.len(), &p)?;
    let n = crate::arch::SHAPE_LAYERS;
    let (main, _) = forward::split(arena, &p);
    let a = main.get_mut(p.a..).ok_or(forward::arena_error(&p))?;
    input_f32(model, image, a)?;
    let mut s = Scratch { stage: &mut [] };
    let in_a =
        forward::walk::<F32Exec>(model, Net::Shape, n - 3, usize::MAX, &p, main, &mut s, obs)?;
    forward::stream_tail::<F32Exec, _>(model, &p, main, in_a, &mut s, obs, occupancy, |_, slice| {
        crate::math::occupancy_slice(slice)
    })
}

/// The occupancy grid of an image from an int8 model, as bytes (`255` = 1), with integer
/// arithmetic only.
///
/// # Errors
/// As [`predict_f32`] ([`Error::WrongPrecision`] for an f32 model).
pub fn predict_int8(
    model: &Model<'_>,
    image: &[u8],
    arena: &mut [i16],
    occupancy: &mut [u8],
) -> Result<(), Error> {
    predict_int8_observed(model, image, arena, occupancy, &mut NoObserver)
}

/// As [`predict_int8`], reporting every layer's output to `obs`.
///
/// # Errors
/// As [`predict_int8`].
pub fn predict_int8_observed(
    model: &Model<'_>,
    image: &[u8],
    arena: &mut [i16],
    occupancy: &mut [u8],
    obs: &mut dyn Observer,
) -> Result<(), Error> {
    let g = check_io(model, Precision::Int8, occupancy.len())?;
    let plane = g * g;
    int8_tail(model, image, arena, obs, |table, z, slice| {
        let out = occupancy.get_mut(z * plane..(z + 1) * plane);
        // (`check_io` checked the occupancy's length: a slice outside it is a bug. The
        // assert reads only `out`: a new capture would change the release code.)
        debug_assert!(out.is_some(), "occupancy slice inside the grid");
        let out = out.unwrap_or(&mut []);
        for (o, &v) in out.iter_mut().zip(slice.iter()) {
            *o = lut::q16_to_u8(lut::lookup_signed(table, v));
        }
    })
}

/// As [`predict_int8`], without the `G^3` grid: each z-slice of the occupancy bytes
/// (`G^2` of them, `[y][x]`, slice `z` of the grid) is handed to `sink(z, bytes)` as soon as
/// it is made, in increasing `z`. A firmware that only needs what it computes from the
/// slices (a count, a bit grid, a digest, a stream to a host) saves the grid's `G^3` bytes
/// of RAM (32 KiB at the paper's sizes). The bytes and their order are
/// [`predict_int8`]'s.
///
/// ```
/// # fn demo(blob: &[u8], image: &[u8]) -> Result<(), mvc_infer::Error> {
/// use mvc_infer::{model::Model, shape};
/// let model = Model::parse(blob)?;
/// let mut arena = vec![0i16; model.arena_len()];
/// let mut occupied = 0;
/// shape::predict_int8_slices(&model, image, &mut arena, &mut |_z, bytes| {
///     occupied += bytes.iter().filter(|&&b| b >= 128).count();
/// })?;
/// # Ok(()) }
/// ```
///
/// # Errors
/// As [`predict_int8`] (there is no grid to be of the wrong size).
pub fn predict_int8_slices(
    model: &Model<'_>,
    image: &[u8],
    arena: &mut [i16],
    sink: &mut dyn FnMut(usize, &[u8]),
) -> Result<(), Error> {
    if model.precision() != Precision::Int8 {
        return Err(Error::WrongPrecision);
    }
    // The bytes of one slice, on the stack (`G^2`, 1 KiB: the grid's side is fixed).
    let mut bytes = [0u8; SLICE_BYTES];
    debug_assert!(
        model.config().net.grid_size().pow(2) == SLICE_BYTES,
        "the grid's side is the architecture's"
    );
    int8_tail(model, image, arena, &mut NoObserver, |table, z, slice| {
        for (o, &v) in bytes.iter_mut().zip(slice.iter()) {
            *o = lut::q16_to_u8(lut::lookup_signed(table, v));
        }
        sink(z, &bytes);
    })
}

/// Bytes of one occupancy z-slice, `G^2` (the grid's side `G` is the architecture's, 32).
const SLICE_BYTES: usize = {
    let g = crate::arch::NetConfig::PAPER.grid_size();
    g * g
};

/// The int8 shape network, each occupancy pre-activation slice `z` handed to
/// `sink(table, z, slice)` with the occupancy table. (Generic: a program that calls one of
/// the int8 entry points gets one copy of the streamed tail, inlined with its sink.)
fn int8_tail<F: FnMut(&crate::model::Tensor<'_>, usize, &mut [i16])>(
    model: &Model<'_>,
    image: &[u8],
    arena: &mut [i16],
    obs: &mut dyn Observer,
    mut sink: F,
) -> Result<(), Error> {
    let p = plan(model.config(), Precision::Int8, Net::Shape);
    forward::check_arena(arena.len(), &p)?;
    let n = crate::arch::SHAPE_LAYERS;
    let table = model.require(Net::Shape, n - 1, Role::Table)?;
    let (main, stage) = forward::split(arena, &p);
    let a = main.get_mut(p.a..).ok_or(forward::arena_error(&p))?;
    input_int8(model, Net::Shape, image, a)?;
    let mut s = Scratch { stage };
    let in_a =
        forward::walk::<Int8Exec>(model, Net::Shape, n - 3, usize::MAX, &p, main, &mut s, obs)?;
    forward::stream_tail::<Int8Exec, _>(model, &p, main, in_a, &mut s, obs, &mut [], |z, slice| {
        sink(&table, z, slice)
    })
}

/// Occupancy bytes (`255` = 1) as f32 values in `[0, 1]` ([`crate::grid::byte_occupancy`];
/// the consistency loss and refinement also read the bytes directly, as a `Grid<u8>`).
pub fn occupancy_to_f32(bytes: &[u8], out: &mut [f32]) {
    for (o, &b) in out.iter_mut().zip(bytes.iter()) {
        *o = crate::grid::byte_occupancy(b);
    }
}
