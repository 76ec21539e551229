//! The firmware's RAM: one static buffer for the networks' int8 arena, the occupancy grid,
//! and the stack's high-water mark (cortex-m-rt's `paint-stack` fills the stack with a
//! pattern at reset; the first word below the top that still holds it bounds what the stack
//! ever used). The consistency loss and refinement need no buffer of their own.

use core::ptr::{addr_of, addr_of_mut};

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
    /// The occupancy grid.
    #[cfg(not(given_occupancy))]
    pub occupancy: &'static mut [u8],
}

/// The static buffers. Call once.
///
/// # Safety
/// At most one call in the program: each call hands out `&'static mut` to the same statics.
pub unsafe fn take() -> Memory {
    // Safety: the caller calls this once, and nothing else names the statics.
    unsafe {
        Memory {
            arena: &mut *addr_of_mut!(ARENA),
            #[cfg(not(given_occupancy))]
            occupancy: &mut *addr_of_mut!(OCCUPANCY),
        }
    }
}

/// The arena's bytes, for the report.
pub const ARENA_BYTES: usize = core::mem::size_of::<[i16; ARENA_I16]>();

unsafe extern "C" {
    /// The end of the statically allocated RAM (.data, .bss, .uninit): the stack's bottom.
    static _stack_end: u32;
    /// The top of the stack (the end of RAM).
    static _stack_start: u32;
}

/// The RAM layout: (static bytes from the start of RAM, stack bytes used, stack region).
pub fn usage(ram_start: usize) -> (usize, usize, usize) {
    let bottom = addr_of!(_stack_end) as usize;
    let top = addr_of!(_stack_start) as usize;
    let mut p = bottom;
    // Safety: [bottom, top) is the stack region, mapped RAM; words are read one at a time.
    while p < top
        && unsafe { core::ptr::read_volatile(p as *const u32) } == cortex_m_rt::STACK_PAINT_VALUE
    {
        p += 4;
    }
    (bottom - ram_start, top - p, top - bottom)
}
