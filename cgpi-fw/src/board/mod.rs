//! The board seam: the few things the firmware needs from hardware.
//!
//! Owns: UART bytes in and out, sleeping until an event, a 64-bit tick
//! counter on SysTick, logging and fatal exits. One module per board,
//! selected by a cargo feature; each provides the same free functions.
//! Must not touch: protocol or adapter logic.

#[cfg(all(feature = "board-qemu", feature = "board-nucleo-f446re"))]
compile_error!("select exactly one board feature");

#[cfg(feature = "board-nucleo-f446re")]
mod nucleo_f446re;
#[cfg(feature = "board-nucleo-f446re")]
pub use nucleo_f446re::*;

#[cfg(all(feature = "board-qemu", not(feature = "board-nucleo-f446re")))]
mod qemu;
#[cfg(all(feature = "board-qemu", not(feature = "board-nucleo-f446re")))]
pub use qemu::*;

#[cfg(not(any(feature = "board-qemu", feature = "board-nucleo-f446re")))]
compile_error!("select a board feature: board-qemu (default) or board-nucleo-f446re");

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
