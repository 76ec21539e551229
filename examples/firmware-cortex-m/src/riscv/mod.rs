//! RISC-V (QEMU's virt board, riscv32imac): riscv-rt's start-up, the `mcycle` counter as the
//! clock, semihosting for the report and the exit status. riscv-rt does not paint the stack,
//! so [`paint_stack`] does at the start of `main`.

mod clock;
mod exit;
#[path = "../semihosting.rs"]
mod semihosting;

pub use clock::CycleClock as Clock;
pub use exit::exit;

/// The board's name in the report.
pub const BOARD: &str = "virt";
/// The clock's name and rate in the report: QEMU's `mcycle` counts executed instructions
/// under `-icount shift=0` (1 ns each), so it runs at 1 GHz of virtual time.
pub const CLOCK: &str = "mcycle";
/// The clock's rate.
pub const CORE_HZ: u32 = 1_000_000_000;
/// The pattern of the unused stack.
pub const STACK_PAINT: u32 = 0xCCCC_CCCC;
/// Bytes below the stack pointer left unpainted: what the painting call itself may use.
const PAINT_MARGIN: usize = 256;

/// The semihosting output stream.
pub type Out = riscv_semihosting::hio::HostStream;

/// Opens the semihosting output.
pub fn stdout() -> Option<Out> {
    riscv_semihosting::hio::hstdout().ok()
}

/// Starts the clock (it cannot fail here).
pub fn clock() -> Result<Clock, i32> {
    Ok(clock::CycleClock)
}

unsafe extern "C" {
    /// The start of the initialised data, the first RAM the program writes (code and
    /// read-only data are below it, in what would be flash on a device).
    static __sdata: u32;
    /// The bottom of the stack region (the end of the heap, which is empty).
    static __estack: u32;
    /// The top of the stack (the end of RAM).
    static _stack_start: u32;
}

/// Where the program's writable data starts.
pub fn ram_start() -> usize {
    core::ptr::addr_of!(__sdata) as usize
}

/// The stack region, `(bottom, top)`.
pub fn stack_region() -> (usize, usize) {
    (
        core::ptr::addr_of!(__estack) as usize,
        core::ptr::addr_of!(_stack_start) as usize,
    )
}

/// Fills the stack below the current stack pointer (less a margin) with [`STACK_PAINT`].
#[inline(never)]
pub fn paint_stack() {
    let sp: usize;
    // Safety: reads the stack pointer, nothing else.
    unsafe { core::arch::asm!("mv {}, sp", out(reg) sp) };
    let (bottom, _) = stack_region();
    let mut p = bottom;
    while p + PAINT_MARGIN < sp {
        // Safety: [bottom, sp - margin) is stack nobody uses yet, mapped RAM.
        unsafe { core::ptr::write_volatile(p as *mut u32, STACK_PAINT) };
        p += 4;
    }
}
