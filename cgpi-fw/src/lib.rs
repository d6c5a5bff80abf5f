//! # cgpi-fw: the CGPI adapter as firmware (Cortex-M0, M3, M4F, M7, M33; RISC-V)
//!
//! The firmware is the `cgpi-core` device service ([`cgpi_core::wire`]) on a
//! UART: bytes in, response frames out, nothing else. This library holds
//! what both firmware binaries share:
//!
//! * [`board`]: the seam to the hardware (one module per board, chosen by a
//!   cargo feature): a byte-oriented UART, sleep until the next event, a
//!   monotonic tick counter, logging and fatal exits.
//! * [`profile`]: the adapter dimensions and the buffer sizes the service
//!   needs, computed from the message types at compile time.
//! * [`boot`]: the boot counter reported in `Info::boot`, kept in RAM that
//!   a warm reset does not clear.
//! * [`stack`]: stack painting, to measure the stack high-water mark.
//! * `mem` (Thumb-2 cores only): the run-time ABI's aligned `memcpy` and
//!   `memclr` in 32-byte blocks, replacing `compiler_builtins`' weak
//!   word-at-a-time ones (the firmware's only hand-written assembly).
//!
//! The benchmark's step stream is the `cgpi-stream` crate, which the host
//! tests depend on too, to reproduce the device's results.
//!
//! Must not touch: the method. Everything CGPI computes comes from
//! `cgpi-core`, the same code the host runs, so the results are
//! bit-identical.
//!
//! `unsafe` is confined to the board's register accesses (and, on the
//! RISC-V board, its boot code and CSR instructions), the stack painter and
//! the RISC-V `singleton!`, each with its safety argument.

#![no_std]

pub mod board;
pub mod boot;
#[cfg(all(target_arch = "arm", target_feature = "thumb2"))]
mod mem;
pub mod stack;

/// `singleton!(: T = expr)`: a `&'static mut T` the first time this call
/// site runs, `None` after. On the Cortex-M boards, `cortex_m::singleton!`
/// (its flag set in a critical section: Armv6-M has no compare-and-swap).
#[cfg(feature = "cortex-m-board")]
#[macro_export]
macro_rules! singleton {
    ($($t:tt)*) => { ::cortex_m::singleton!($($t)*) };
}

/// `singleton!(: T = expr)` on the RISC-V board: the flag is an atomic swap
/// (`riscv32imac` has the A extension), the value written in place into a
/// `static` that only this call site names.
#[cfg(not(feature = "cortex-m-board"))]
#[macro_export]
macro_rules! singleton {
    (: $ty:ty = $expr:expr) => {{
        static TAKEN: ::core::sync::atomic::AtomicBool =
            ::core::sync::atomic::AtomicBool::new(false);
        static mut CELL: ::core::mem::MaybeUninit<$ty> = ::core::mem::MaybeUninit::uninit();
        if TAKEN.swap(true, ::core::sync::atomic::Ordering::AcqRel) {
            None
        } else {
            let value: $ty = $expr;
            // SAFETY: `TAKEN` lets exactly one caller past this point, once,
            // so the `&'static mut` to `CELL` is the only reference ever made.
            Some(unsafe { (*(&raw mut CELL)).write(value) })
        }
    }};
}

/// Firmware version reported in `Info`.
pub const FIRMWARE_VERSION: [u16; 3] = [0, 1, 0];

/// Dimensions and buffer sizes of the served adapter.
///
/// The firmware profile (8/8/8/32) by default; with the `profile-reference`
/// feature, the reference profile (16/16/16/64, the paper's size) for parts
/// with 128 KiB of RAM; with `profile-small` ([`profile::small`], 8/8/8/16)
/// for parts with 16 KiB. Either way the service holds one adapter and one
/// part of a state blob (`PutState` reads the blob in two passes, PROTOCOL.md
/// §7), never a second copy of the state: measured on QEMU's netduinoplus2
/// (`tests/tests/firmware_bench.rs`), the reference profile on the
/// Nucleo-F446RE image needs about 100 KiB, within its 120 KiB budget.
/// Staging the whole incoming blob instead would take 75 049 B more and
/// would not fit (174 548 B, measured with protocol 2, which did).
///
/// Everything here is the served profile of `cgpi_core::profile`, which
/// defines its dimensions (`N`, `F`, `H`, `M`), its frame and blob sizes
/// (`RX`, `TX`, `STATE`, `STATE_PART`) and its adapter and service types
/// once.
pub mod profile {
    #[cfg(all(feature = "profile-reference", feature = "profile-small"))]
    compile_error!("select at most one of profile-reference and profile-small");

    #[cfg(not(any(feature = "profile-reference", feature = "profile-small")))]
    use cgpi_core::profile::firmware as served;
    #[cfg(feature = "profile-reference")]
    use cgpi_core::profile::reference as served;
    #[cfg(all(feature = "profile-small", not(feature = "profile-reference")))]
    use cgpi_core::profile::small as served;

    pub use served::{F, H, M, N, RX, STATE, STATE_PART, TX};

    /// The adapter the firmware serves.
    pub type FirmwareAdapter = served::Adapter;
    /// The device service the firmware runs, with its buffers.
    pub type FirmwareService = served::Service;
}

/// Creates the device service in `.bss`, once. Not inlined, so the
/// temporaries of construction leave the stack before serving starts.
#[inline(never)]
pub fn boot_service(config: cgpi_core::Config) -> &'static mut profile::FirmwareService {
    let Ok(adapter) = profile::FirmwareAdapter::new(config) else {
        board::fatal(4)
    };
    let service = singleton!(: profile::FirmwareService = profile::FirmwareService::new(adapter, FIRMWARE_VERSION));
    match service {
        Some(s) => {
            s.set_boot(boot::count());
            s
        }
        None => board::fatal(5),
    }
}

/// The panic handler never returns silently: it reports and exits (QEMU)
/// or resets (hardware). No code path in `cgpi-core` panics; this is the
/// last line of defence.
#[cfg(not(feature = "panic-never"))]
#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    board::log(format_args!("cgpi-fw: panic: {info}\n"));
    board::fatal(101)
}

/// With the `panic-never` feature the panic handler calls a symbol that no
/// object defines: the firmware links only if the optimiser removed every
/// call to it, i.e. no panic path is left (`.ci/test.sh` builds both boards
/// this way). The linker names the symbol in its error.
#[cfg(feature = "panic-never")]
#[panic_handler]
fn panic(_info: &core::panic::PanicInfo) -> ! {
    extern "Rust" {
        #[link_name = "cgpi_fw_panic_never: a panic path survived optimisation"]
        fn panic_path_survived() -> !;
    }
    // SAFETY: never executed: a build that still calls this does not link.
    unsafe { panic_path_survived() }
}
