//! The board seam: the few things the firmware needs from hardware.
//!
//! Owns: UART bytes in and out, sleeping until an event, a 64-bit tick
//! counter on SysTick, logging and fatal exits. One module per board,
//! selected by a cargo feature; each provides the same free functions.
//! Must not touch: protocol or adapter logic.

// The boards: one feature each. `board-qemu` is QEMU's mps2-an386
// (Cortex-M4F); `board-mps2-an385` (Cortex-M3, soft float) and
// `board-mps2-an500` (Cortex-M7) are the same FPGA image family, with the
// same CMSDK UART0 and memory map, so they share `qemu.rs`.
#[cfg(any(
    all(feature = "board-qemu", feature = "board-nucleo-f446re"),
    all(feature = "board-qemu", feature = "board-mps2-an385"),
    all(feature = "board-qemu", feature = "board-mps2-an500"),
    all(feature = "board-nucleo-f446re", feature = "board-mps2-an385"),
    all(feature = "board-nucleo-f446re", feature = "board-mps2-an500"),
    all(feature = "board-mps2-an385", feature = "board-mps2-an500"),
))]
compile_error!("select exactly one board feature");

#[cfg(feature = "board-nucleo-f446re")]
mod nucleo_f446re;
#[cfg(feature = "board-nucleo-f446re")]
pub use nucleo_f446re::*;

#[cfg(all(
    any(
        feature = "board-qemu",
        feature = "board-mps2-an385",
        feature = "board-mps2-an500"
    ),
    not(feature = "board-nucleo-f446re")
))]
mod qemu;
#[cfg(all(
    any(
        feature = "board-qemu",
        feature = "board-mps2-an385",
        feature = "board-mps2-an500"
    ),
    not(feature = "board-nucleo-f446re")
))]
pub use qemu::*;

#[cfg(not(any(
    feature = "board-qemu",
    feature = "board-nucleo-f446re",
    feature = "board-mps2-an385",
    feature = "board-mps2-an500"
)))]
compile_error!(
    "select a board feature: board-qemu (default), board-nucleo-f446re, board-mps2-an385 or board-mps2-an500"
);

use core::sync::atomic::{AtomicU32, Ordering};
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m::peripheral::SYST;

/// SysTick wraps (each `2^24` ticks), counted by [`on_systick`].
static WRAPS: AtomicU32 = AtomicU32::new(0);
const RELOAD: u32 = 0x00FF_FFFF;

/// Starts SysTick on the core clock, free-running with a wrap interrupt.
pub fn start_ticks(syst: &mut SYST) {
    syst.set_clock_source(SystClkSource::Core);
    syst.set_reload(RELOAD);
    syst.clear_current();
    syst.enable_interrupt();
    syst.enable_counter();
}

/// Core clock ticks since [`start_ticks`].
pub fn ticks() -> u64 {
    loop {
        let w1 = WRAPS.load(Ordering::Acquire);
        let current = SYST::get_current();
        let w2 = WRAPS.load(Ordering::Acquire);
        if w1 == w2 {
            return u64::from(w1) * u64::from(RELOAD + 1) + u64::from(RELOAD - current);
        }
    }
}

/// Call from the SysTick exception handler.
pub fn on_systick() {
    WRAPS.fetch_add(1, Ordering::AcqRel);
}
