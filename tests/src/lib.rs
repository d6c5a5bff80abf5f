//! Support for the cross-crate integration tests in `tests/tests/`: the
//! QEMU helpers of `cgpi-host` (re-exported) with panicking conveniences
//! ([`firmware`], [`boot_on_pty`], [`run_to_exit`]), the deterministic step stream
//! the on-device benchmark uses ([`stream`], one copy for every test), a
//! faulty line with rebooting devices ([`faults`]) and both QEMU boards as
//! resettable devices ([`board`]).

pub mod board;
pub mod faults;
pub use cgpi_test_stream as stream;

pub use cgpi_host::qemu::*;

use std::path::{Path, PathBuf};
use std::time::Duration;

/// [`find_firmware`], panicking with the command to run when the image is
/// missing.
pub fn firmware(bin: &str) -> PathBuf {
    find_firmware(bin).unwrap_or_else(|e| panic!("{e}"))
}

/// [`Qemu::try_boot_on_pty`], panicking on failure.
pub fn boot_on_pty(elf: &Path) -> Qemu {
    Qemu::try_boot_on_pty(elf).unwrap_or_else(|e| panic!("{e}"))
}

/// [`try_run_to_exit`], panicking on failure or timeout.
pub fn run_to_exit(elf: &Path, timeout: Duration) -> (i32, String) {
    try_run_to_exit(elf, timeout).unwrap_or_else(|e| panic!("{e}"))
}
