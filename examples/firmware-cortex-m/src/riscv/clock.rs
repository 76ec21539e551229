//! The `mcycle` clock: the 64-bit cycle counter (under QEMU's `-icount shift=0`, one count per
//! executed instruction).

/// The running cycle counter.
pub struct CycleClock;

impl CycleClock {
    /// Cycles since reset (the self-test's `mvc_selftest::Clock` is this).
    pub fn now(&mut self) -> u64 {
        riscv::register::mcycle::read64()
    }
}
