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
bash .ci/fw-build.sh fw --release --no-default-features --features board-nucleo-f446re --bin cgpi-fw >/dev/null

step "panic-never: no panic path survives optimisation in the firmware (both boards)"
bash .ci/panic-never.sh board-qemu
bash .ci/panic-never.sh board-nucleo-f446re

step "cargo clippy -D warnings on the firmware (both boards)"
# Lints are checked for the host target (the firmware's code is the same;
# clippy is not shipped with the build-std toolchain of .ci/fw-build.sh).
for board in board-qemu board-nucleo-f446re; do
  (cd cgpi-fw && cargo clippy --target x86_64-unknown-linux-gnu --target-dir target/clippy-host \
      --no-default-features --features "$board" --bins --lib -- -D warnings)
done

step "firmware for the QEMU board"
fwdir=$(bash .ci/fw-build.sh fw --release | tail -n 1)
export CGPI_FW_DIR="$fwdir/release"
size "$CGPI_FW_DIR/cgpi-fw"

step "cargo test --workspace"
cargo test --workspace

step "cargo fuzz smoke run (${CGPI_FUZZ_SECONDS:-20} s per target, on a copy of the committed corpus)"
command -v cargo-fuzz >/dev/null 2>&1 || cargo +nightly install cargo-fuzz --locked
for t in wire_service state_import steplog_read json_import; do
  work=$(mktemp -d)
  (cd fuzz && cargo +nightly fuzz run -O "$t" "$work" "corpus/$t" -- \
      -max_total_time="${CGPI_FUZZ_SECONDS:-20}" -max_len=8192 -print_final_stats=1 2>&1 | tail -n 12)
  rm -rf "$work"
done
