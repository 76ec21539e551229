//! The firmware's RAM: one static buffer for the networks' int8 arena, the occupancy grid
//! (linked only by a program that takes it), and the stack's high-water mark (the platform fills the unused stack with a pattern before
//! the self-test: cortex-m-rt's `paint-stack` at reset, `riscv::paint_stack` at the start of
//! `main`). The consistency loss and refinement need no buffer of their own.

use core::ptr::addr_of_mut;

use crate::platform;
use crate::vectors::NET;
use mvc_infer::model::Precision;

/// The int8 arena, `i16` values: what both networks of a model with the embedded model's sizes
/// need, evaluated at compile time (it is `Model::arena_len`).
#[cfg(not(given_occupancy))]
const ARENA_I16: usize = NET.arena_len(Precision::Int8);
/// The int8 arena, `i16` values. The micro:bit runs the pose network only: its arena is the
/// pose network's.
#[cfg(given_occupancy)]
const ARENA_I16: usize = mvc_infer::arena::arena_len(
    &mvc_infer::model::ModelConfig::new(NET),
    Precision::Int8,
    mvc_infer::model::Net::Pose,
);

/// Occupancy cells, `G^3`.
#[cfg(not(given_occupancy))]
const CELLS: usize = NET.grid_size().pow(3);

static mut ARENA: [i16; ARENA_I16] = [0; ARENA_I16];

#[cfg(not(given_occupancy))]
static mut OCCUPANCY: [u8; CELLS] = [0; CELLS];

/// The static buffers.
pub struct Memory {
    /// The arena.
    pub arena: &'static mut [i16],
}

/// The static arena. Call once.
///
/// # Safety
/// At most one call in the program: each call hands out `&'static mut` to the same static.
pub unsafe fn take() -> Memory {
    // Safety: the caller calls this once, and nothing else names the static.
    unsafe {
        Memory {
            arena: &mut *addr_of_mut!(ARENA),
        }
    }
}

/// The static occupancy grid, for a program that keeps the whole grid (the self-test; the
/// plain example streams it and links no grid). Call once.
///
/// # Safety
/// At most one call in the program, as [`take`].
#[cfg(not(given_occupancy))]
// (Unused in the plain example, which includes this module too.)
#[allow(dead_code)]
pub unsafe fn take_occupancy() -> &'static mut [u8] {
    // Safety: the caller calls this once, and nothing else names the static.
    unsafe { &mut *addr_of_mut!(OCCUPANCY) }
}

/// The arena's bytes, for the report.
pub const ARENA_BYTES: usize = core::mem::size_of::<[i16; ARENA_I16]>();

/// The RAM layout: (static bytes from the start of the writable data, stack bytes used, stack region). The
/// stack was painted with [`platform::STACK_PAINT`] below what was in use when it was painted;
/// the first word from the bottom that no longer holds it bounds what the stack ever used.
pub fn usage() -> (usize, usize, usize) {
    let (bottom, top) = platform::stack_region();
    let mut p = bottom;
    // Safety: [bottom, top) is the stack region, mapped RAM; words are read one at a time.
    while p < top && unsafe { core::ptr::read_volatile(p as *const u32) } == platform::STACK_PAINT {
        p += 4;
    }
    (bottom - platform::ram_start(), top - p, top - bottom)
}
