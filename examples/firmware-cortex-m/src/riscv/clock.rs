//! The `mcycle` clock: the 64-bit cycle counter (under QEMU's `-icount shift=0`, one count per
//! executed instruction).

use mvc_selftest::Clock;

/// The running cycle counter.
pub struct CycleClock;

impl Clock for CycleClock {
    fn now(&mut self) -> u64 {
        riscv::register::mcycle::read64()
    }
}
