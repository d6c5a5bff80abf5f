//! # cgpi-fw: the CGPI adapter as Cortex-M4F firmware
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
//! * [`stream`]: a deterministic synthetic step stream for benchmarks, the
//!   same source file the host tests use to reproduce the device's results.
//!
//! Must not touch: the method. Everything CGPI computes comes from
//! `cgpi-core`, the same code the host runs, so the results are
//! bit-identical.
//!
//! `unsafe` is confined to the board's register accesses and the stack
//! painter, each with its safety argument.

#![no_std]

pub mod board;
pub mod boot;
pub mod stack;
pub mod stream;

/// Firmware version reported in `Info`.
pub const FIRMWARE_VERSION: [u16; 3] = [0, 1, 0];

/// Dimensions and buffer sizes of the served adapter.
///
/// Only the firmware profile is served. The reference profile (16/16/16/64)
/// does not fit the Nucleo-F446RE's 120 KiB budget with an atomic
/// `PutState`, measured by building this crate with the reference
/// dimensions for the QEMU board and serving it the 400-step stream,
/// `GetState` and `PutState` (issue 8): `.bss` 152 600 B (adapter 75 984 B,
/// `PutState` staging 75 049 B, receive/response buffers) + `.uninit` 12 B
/// + serving stack 21 936 B (the frame of `observe` alone 16 384 B) = 174 548 B, 175 588
/// B with the Nucleo's receive ring, against 122 880 B. Without the staging
/// buffer it would be about 100 500 B. A blob that fails validation must
/// leave the running adapter bit-identical, so the new state has to be held
/// somewhere until its last byte is checked: dropping the staging buffer
/// needs a protocol change (a validate pass, then a commit pass of the same
/// chunks checked against the first pass's per-chunk CRCs, with a device
/// phase for an interrupted commit) or staging in flash (which QEMU's
/// netduinoplus2 does not emulate: its flash interface is unimplemented).
pub mod profile {
    use cgpi_core::wire::{request_frame_len, response_frame_len, state_blob_len, DeviceService};
    use cgpi_core::Adapter;

    /// The firmware profile (`cgpi_core::profile::FirmwareAdapter`).
    pub const N: usize = cgpi_core::profile::firmware::N;
    pub const F: usize = cgpi_core::profile::firmware::F;
    pub const H: usize = cgpi_core::profile::firmware::H;
    pub const M: usize = cgpi_core::profile::firmware::M;
    /// Largest request frame.
    pub const RX: usize = request_frame_len::<N, F>();
    /// Largest response frame.
    pub const TX: usize = response_frame_len::<N>();
    /// Largest state blob (the `PutState` staging buffer).
    pub const STATE: usize = state_blob_len::<N, F, H, M>();

    pub type FirmwareAdapter = Adapter<N, F, H, M>;
    pub type FirmwareService = DeviceService<N, F, H, M, RX, TX, STATE>;
}

/// Creates the device service in `.bss`, once. Not inlined, so the
/// temporaries of construction leave the stack before serving starts.
#[inline(never)]
pub fn boot_service(config: cgpi_core::Config) -> &'static mut profile::FirmwareService {
    let Ok(adapter) = profile::FirmwareAdapter::new(config) else {
        board::fatal(4)
    };
    let service = cortex_m::singleton!(: profile::FirmwareService = profile::FirmwareService::new(adapter, FIRMWARE_VERSION));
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
