//! Support for the cross-crate integration tests in `tests/tests/`: the
//! QEMU helpers of `cgpi-host` (re-exported), the deterministic step stream
//! the on-device benchmark uses ([`stream`], one copy for every test), a
//! faulty line with rebooting devices ([`faults`]) and both QEMU boards as
//! resettable devices ([`board`]).

pub mod board;
pub mod faults;
#[path = "../../cgpi-fw/src/stream.rs"]
pub mod stream;

pub use cgpi_host::qemu::*;
