//! Leaving QEMU with a status (semihosting `SYS_EXIT_EXTENDED`), and the HardFault handler,
//! which prints where it happened and exits with [`FAULT`] instead of hanging.

use core::fmt::Write;

use cortex_m_rt::{ExceptionFrame, exception};

use super::semihosting::{APPLICATION_EXIT, FAULT, SYS_EXIT_EXTENDED};

/// Ends the program with `code` as QEMU's exit status.
pub fn exit(code: i32) -> ! {
    let block = [APPLICATION_EXIT, code as u32 as usize];
    // Safety: SYS_EXIT_EXTENDED reads the two-word parameter block, alive for the call.
    unsafe {
        cortex_m_semihosting::syscall(SYS_EXIT_EXTENDED, &block);
    }
    // Only reached if the host declined to stop.
    loop {
        cortex_m::asm::wfi();
    }
}

#[exception]
unsafe fn HardFault(frame: &ExceptionFrame) -> ! {
    if let Some(mut out) = super::stdout() {
        let _ = writeln!(out, "error hardfault at pc 0x{:08x}", frame.pc());
    }
    exit(FAULT)
}
