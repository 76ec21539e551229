//! What both platforms share about leaving QEMU: the semihosting `SYS_EXIT_EXTENDED` call's
//! numbers (any code; plain `SYS_EXIT` carries only success or failure), and the panic
//! handler, which prints the panic and exits with [`PANIC`] through the platform's `exit`
//! instead of hanging, or, with the feature `panic-free-proof`, proves that no panic is
//! reachable. Included by `arm/mod.rs` and `riscv/mod.rs` as `platform::semihosting`.

use core::panic::PanicInfo;

/// `SYS_EXIT_EXTENDED`.
pub const SYS_EXIT_EXTENDED: usize = 0x20;
/// `ADP_Stopped_ApplicationExit`: the program ended, with the exit code in the second word.
pub const APPLICATION_EXIT: usize = 0x20026;

/// The status of a panic.
#[cfg(not(feature = "panic-free-proof"))]
pub const PANIC: i32 = 101;
/// The status of a fault (a HardFault, a RISC-V exception).
pub const FAULT: i32 = 102;

#[cfg(not(feature = "panic-free-proof"))]
#[panic_handler]
fn panic(info: &PanicInfo<'_>) -> ! {
    use core::fmt::Write;
    if let Some(mut out) = super::stdout() {
        let _ = writeln!(out, "error panic: {info}");
    }
    super::exit(PANIC)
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
