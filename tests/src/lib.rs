//! Support for the cross-crate integration tests in `tests/tests/`: the QEMU
//! helpers of `cgpi-host`, re-exported.

pub use cgpi_host::qemu::*;
