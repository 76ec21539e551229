//! Leaving QEMU with a status: semihosting `SYS_EXIT_EXTENDED`, and the panic and exception
//! handlers, which print what happened and exit with a status of their own instead of hanging.

use core::fmt::Write;
use core::panic::PanicInfo;

use riscv_semihosting::hio;

/// `SYS_EXIT_EXTENDED`.
const SYS_EXIT_EXTENDED: usize = 0x20;
/// `ADP_Stopped_ApplicationExit`: the program ended, with the exit code in the second word.
const APPLICATION_EXIT: usize = 0x20026;

/// The status of a panic.
#[cfg(not(feature = "panic-free-proof"))]
pub const PANIC: i32 = 101;
/// The status of an exception (a fault).
pub const FAULT: i32 = 102;

/// Ends the program with `code` as QEMU's exit status.
pub fn exit(code: i32) -> ! {
    let block = [APPLICATION_EXIT, code as u32 as usize];
    // Safety: SYS_EXIT_EXTENDED reads the two-word parameter block, alive for the call.
    unsafe {
        riscv_semihosting::syscall(SYS_EXIT_EXTENDED, &block);
    }
    // Only reached if the host declined to stop.
    loop {
        riscv::asm::wfi();
    }
}

#[cfg(not(feature = "panic-free-proof"))]
#[panic_handler]
fn panic(info: &PanicInfo<'_>) -> ! {
    if let Ok(mut out) = hio::hstdout() {
        let _ = writeln!(out, "error panic: {info}");
    }
    exit(PANIC)
}

/// The proof that no panic is reachable (feature `panic-free-proof`): the handler calls a
/// function that exists nowhere, so the link fails, naming
/// `mvc_firmware_panic_is_reachable`, if and only if the optimised program still contains a
/// path to a panic.
#[cfg(feature = "panic-free-proof")]
#[panic_handler]
fn panic(_: &PanicInfo<'_>) -> ! {
    unsafe extern "C" {
        /// Deliberately undefined.
        fn mvc_firmware_panic_is_reachable() -> !;
    }
    // Safety: never runs; the program does not link if this is reachable.
    unsafe { mvc_firmware_panic_is_reachable() }
}

/// Every exception (an illegal instruction, a misaligned or faulting access...).
#[unsafe(export_name = "ExceptionHandler")]
fn exception_handler(_frame: &riscv_rt::TrapFrame) -> ! {
    let cause = riscv::register::mcause::read().bits();
    let pc = riscv::register::mepc::read();
    if let Ok(mut out) = hio::hstdout() {
        let _ = writeln!(out, "error exception {cause} at pc 0x{pc:08x}");
    }
    exit(FAULT)
}
