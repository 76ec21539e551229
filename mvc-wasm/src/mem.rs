//! Linear memory: allocation by growing the memory (page-aligned, never freed: a page gets a
//! model, its arena, or an input buffer the caller reuses), and checked views of the
//! `(pointer, length)` ranges the caller passes.

use core::arch::wasm32;

/// Bytes of a WebAssembly page.
const PAGE: usize = 65536;

/// Allocates `len` bytes (at least one page, page-aligned, zeroed) by growing the memory.
/// Returns the address, or 0 if the memory cannot grow.
pub fn alloc(len: usize) -> usize {
    let pages = len.div_ceil(PAGE).max(1);
    match wasm32::memory_grow(0, pages) {
        usize::MAX => 0,
        old => old * PAGE,
    }
}

/// A range of linear memory given by the caller.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Range {
    /// First byte.
    pub start: usize,
    /// Bytes.
    pub len: usize,
}

impl Range {
    /// The range `(start, len)`.
    pub const fn new(start: usize, len: usize) -> Range {
        Range { start, len }
    }

    /// One past the last byte.
    fn end(self) -> usize {
        self.start.saturating_add(self.len)
    }

    /// Whether the range is non-null, aligned to `align` bytes and inside the memory.
    pub fn valid(self, align: usize) -> bool {
        let size = wasm32::memory_size(0).saturating_mul(PAGE);
        self.start != 0
            && self.start.is_multiple_of(align)
            && self.start.checked_add(self.len).is_some_and(|e| e <= size)
    }

    /// Whether two ranges share a byte.
    pub fn overlaps(self, other: Range) -> bool {
        self.len > 0 && other.len > 0 && self.start < other.end() && other.start < self.end()
    }
}

/// The bytes of a range.
///
/// # Safety
/// `r` is [`Range::valid`] for `T`'s alignment, its length a multiple of `size_of::<T>()`,
/// and no live `&mut` covers it (checked by the callers with [`Range::overlaps`]). Every bit
/// pattern is a valid `T` (`u8`, `u16`, `i16`, `f32`).
pub unsafe fn view<'a, T>(r: Range) -> &'a [T] {
    // Safety: as the caller promises; linear memory below memory_size is always mapped.
    unsafe { core::slice::from_raw_parts(r.start as *const T, r.len / size_of::<T>()) }
}

/// The bytes of a range, writable.
///
/// # Safety
/// As [`view`], and no other live reference covers it.
pub unsafe fn view_mut<'a, T>(r: Range) -> &'a mut [T] {
    // Safety: as the caller promises.
    unsafe { core::slice::from_raw_parts_mut(r.start as *mut T, r.len / size_of::<T>()) }
}
