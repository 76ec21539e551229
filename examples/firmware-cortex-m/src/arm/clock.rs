//! The SysTick clock: the core's 24-bit down-counter on the processor clock, extended to 64
//! bits by counting its wraps in the SysTick exception.
//!
//! Under QEMU with `-icount shift=0` (what `run-cortex-m.sh` uses) virtual time advances 1 ns
//! per executed instruction, so on mps2 (25 MHz) one tick is 40 instructions.

use core::sync::atomic::{AtomicU32, Ordering};

use cortex_m::peripheral::SYST;
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::exception;

/// The reload value: the counter runs `RELOAD..=0`, `2^24` ticks a wrap.
const RELOAD: u32 = 0x00FF_FFFF;
/// Wraps so far (written only by the SysTick handler).
static WRAPS: AtomicU32 = AtomicU32::new(0);

#[exception]
fn SysTick() {
    // The only writer: a load and a store suffice (ARMv6-M has no atomic read-modify-write).
    WRAPS.store(
        WRAPS.load(Ordering::Relaxed).wrapping_add(1),
        Ordering::Relaxed,
    );
}

/// The running SysTick counter.
pub struct SysTickClock {
    _syst: SYST,
    last: u64,
}

impl SysTickClock {
    /// Starts the counter on the processor clock, with its wrap interrupt.
    pub fn start(mut syst: SYST) -> SysTickClock {
        syst.set_clock_source(SystClkSource::Core);
        syst.set_reload(RELOAD);
        syst.clear_current();
        syst.enable_interrupt();
        syst.enable_counter();
        SysTickClock {
            _syst: syst,
            last: 0,
        }
    }
}

impl SysTickClock {
    /// Ticks since [`SysTickClock::start`] (the self-test's `mvc_selftest::Clock` is this).
    pub fn now(&mut self) -> u64 {
        let mut t = loop {
            let wraps = WRAPS.load(Ordering::Relaxed);
            let current = SYST::get_current();
            if WRAPS.load(Ordering::Relaxed) == wraps {
                break (u64::from(wraps) << 24) | u64::from(RELOAD - current);
            }
        };
        // A wrap whose interrupt was not yet taken reads as time going back by one period.
        if t < self.last {
            t += 1 << 24;
        }
        self.last = t;
        t
    }
}
