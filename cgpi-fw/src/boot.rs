//! The boot counter: how many times the firmware has started since the
//! board was last powered on.
//!
//! Owns: three words in `.uninit` (cortex-m-rt's section that the start-up
//! code neither zeroes nor loads), so a warm reset (watchdog, brown-out
//! detector, reset pin, QEMU `system_reset`) keeps them and a power cut
//! scrambles them. Must not touch: anything else; the firmware has no RNG
//! and no non-volatile storage.
//!
//! The count is reported in `Info::boot`: 1 after a power cut, one more
//! after each warm reset. It explains what happened; what makes a reboot
//! certain to be noticed is the session rule (`NoSession`, PROTOCOL.md
//! "Boot identifier and recovery"), which needs no memory at all.

use core::mem::MaybeUninit;

const MAGIC: u32 = 0xC6B1_B007;

/// `[MAGIC, count, !count]`, valid only after a previous boot wrote it.
#[link_section = ".uninit.cgpi_boot"]
static mut CELL: MaybeUninit<[u32; 3]> = MaybeUninit::uninit();

/// Counts this boot and returns its number (1 when the cell held no valid
/// count: the first boot after power-on).
pub fn count() -> u32 {
    let p = (&raw mut CELL).cast::<u32>();
    // SAFETY: `CELL` is three aligned words of RAM owned by this module; any
    // bit pattern is a valid `u32`, so reading them uninitialised is a read
    // of whatever the RAM holds. Called once at boot from the main thread
    // (interrupts do not touch it), so nothing aliases it.
    unsafe {
        let magic = p.read_volatile();
        let count = p.add(1).read_volatile();
        let check = p.add(2).read_volatile();
        let next = if magic == MAGIC && check == !count {
            count.wrapping_add(1).max(1)
        } else {
            1
        };
        p.write_volatile(MAGIC);
        p.add(1).write_volatile(next);
        p.add(2).write_volatile(!next);
        next
    }
}
