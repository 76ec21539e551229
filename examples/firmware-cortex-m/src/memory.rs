//! The firmware's RAM: one static buffer for the networks' int8 arena and, after them, the
//! refinement's floats (never used at the same time), the occupancy grid, and the stack's
//! high-water mark (cortex-m-rt's `paint-stack` fills the stack with a pattern at reset; the
//! first word below the top that still holds it bounds what the stack ever used).

use core::ptr::{addr_of, addr_of_mut};

use mvc_selftest::Arena;

use crate::vectors::{ARENA_I16, REFINE_F32};

/// The arena seen as `i16` values (inference) or `f32` values (refinement).
#[repr(C)]
pub union Buffers {
    int8: [i16; ARENA_I16],
    f32: [f32; REFINE_F32],
}

static mut BUFFERS: Buffers = Buffers {
    int8: [0; ARENA_I16],
};

#[cfg(not(given_occupancy))]
static mut OCCUPANCY: [u8; crate::vectors::CELLS] = [0; crate::vectors::CELLS];

/// The arena, handed out once.
pub struct StaticArena(&'static mut Buffers);

impl Arena for StaticArena {
    fn int8(&mut self) -> &mut [i16] {
        // Safety: every bit pattern is a valid `i16`, and `&mut self` makes this the only
        // live view of the buffer.
        unsafe { &mut self.0.int8 }
    }
    fn f32(&mut self) -> &mut [f32] {
        // Safety: every bit pattern is a valid `f32`; as above, the only live view.
        unsafe { &mut self.0.f32 }
    }
}

/// The static buffers.
pub struct Memory {
    /// The arena.
    pub arena: StaticArena,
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
            arena: StaticArena(&mut *addr_of_mut!(BUFFERS)),
            #[cfg(not(given_occupancy))]
            occupancy: &mut *addr_of_mut!(OCCUPANCY),
        }
    }
}

/// The bytes of one buffer, for the report.
pub const ARENA_BYTES: usize = core::mem::size_of::<Buffers>();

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
