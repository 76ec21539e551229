//! Leaving QEMU with a status (semihosting `SYS_EXIT_EXTENDED`), and the exception handler,
//! which prints the cause and where it happened and exits with [`FAULT`] instead of hanging.

use core::fmt::Write;

use super::semihosting::{APPLICATION_EXIT, FAULT, SYS_EXIT_EXTENDED};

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

/// Every exception (an illegal instruction, a misaligned or faulting access...).
#[unsafe(export_name = "ExceptionHandler")]
fn exception_handler(_frame: &riscv_rt::TrapFrame) -> ! {
    let cause = riscv::register::mcause::read().bits();
    let pc = riscv::register::mepc::read();
    if let Some(mut out) = super::stdout() {
        let _ = writeln!(out, "error exception {cause} at pc 0x{pc:08x}");
    }
    exit(FAULT)
}
