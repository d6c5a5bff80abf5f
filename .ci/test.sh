#!/usr/bin/env bash
# The whole test suite: formatting, lints, the no_std and firmware builds for
# thumbv7em-none-eabihf, and every test (host, in-process device, and the
# firmware under QEMU over a real pty). Installs what it needs first.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

step() { printf '\n==> %s\n' "$*"; }

step "setup"
bash .ci/setup.sh

step "cargo fmt --check (workspace and firmware)"
cargo fmt --all -- --check
(cd cgpi-fw && cargo fmt -- --check)

step "cargo clippy --workspace --all-targets -- -D warnings"
cargo clippy --workspace --all-targets -- -D warnings

step "docs build without warnings"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --quiet

step "no_std build of cgpi-core for thumbv7em-none-eabihf"
bash .ci/fw-build.sh core --release >/dev/null

step "firmware for the Nucleo-F446RE board (compile and link)"
nucdir=$(bash .ci/fw-build.sh fw --release --no-default-features --features board-nucleo-f446re --bin cgpi-fw | tail -n 1)
# Kept aside: the QEMU-board build below writes the same path. The reset
# test runs this image on QEMU's netduinoplus2 (tests/src/board.rs).
cp "$nucdir/release/cgpi-fw" "$nucdir/release/cgpi-fw-nucleo"

step "firmware for the QEMU board"
fwdir=$(bash .ci/fw-build.sh fw --release | tail -n 1)
export CGPI_FW_DIR="$fwdir/release"
size "$CGPI_FW_DIR/cgpi-fw"

step "cargo test --workspace"
cargo test --workspace
