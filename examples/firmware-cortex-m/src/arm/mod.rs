//! Cortex-M (QEMU's mps2 boards and the micro:bit): cortex-m-rt's start-up (which paints the
//! stack at reset), SysTick as the clock, semihosting for the report and the exit status.

mod clock;
mod exit;
#[path = "../semihosting.rs"]
mod semihosting;

pub use clock::SysTickClock as Clock;
pub use exit::exit;

/// The board's name in the report.
#[cfg(feature = "mps2")]
pub const BOARD: &str = "mps2";
#[cfg(feature = "microbit")]
pub const BOARD: &str = "microbit";
/// The clock's name and rate in the report.
pub const CLOCK: &str = "systick";
#[cfg(feature = "mps2")]
/// The mps2 boards' core clock, which SysTick counts.
pub const CORE_HZ: u32 = 25_000_000;
#[cfg(feature = "microbit")]
/// The nRF51's 16 MHz clock.
pub const CORE_HZ: u32 = 16_000_000;
/// Where RAM starts on both boards (the program's writable data starts there).
pub fn ram_start() -> usize {
    0x2000_0000
}
/// The pattern of the unused stack.
pub const STACK_PAINT: u32 = cortex_m_rt::STACK_PAINT_VALUE;

/// Status when the core peripherals were already taken (a bug).
const NO_PERIPHERALS: i32 = 3;

/// The semihosting output stream.
pub type Out = cortex_m_semihosting::hio::HostStream;

/// Opens the semihosting output.
pub fn stdout() -> Option<Out> {
    cortex_m_semihosting::hio::hstdout().ok()
}

/// Starts the clock, or the status to exit with.
pub fn clock() -> Result<Clock, i32> {
    let cp = cortex_m::Peripherals::take().ok_or(NO_PERIPHERALS)?;
    Ok(clock::SysTickClock::start(cp.SYST))
}

/// Nothing to do: cortex-m-rt painted the stack at reset.
pub fn paint_stack() {}

unsafe extern "C" {
    /// The end of the statically allocated RAM (.data, .bss, .uninit): the stack's bottom.
    static _stack_end: u32;
    /// The top of the stack (the end of RAM).
    static _stack_start: u32;
}

/// The stack region, `(bottom, top)`.
pub fn stack_region() -> (usize, usize) {
    (
        core::ptr::addr_of!(_stack_end) as usize,
        core::ptr::addr_of!(_stack_start) as usize,
    )
}
