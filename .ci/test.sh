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

step "firmware for the Nucleo-F446RE serving the reference profile, 16/16/16/64 (compile and link)"
refdir=$(bash .ci/fw-build.sh fw --release --no-default-features --features "board-nucleo-f446re profile-reference" --bin cgpi-fw | tail -n 1)
# Kept aside too: tests/tests/firmware_bench.rs measures its RAM on netduinoplus2.
cp "$refdir/release/cgpi-fw" "$refdir/release/cgpi-fw-nucleo-reference"

step "panic-never: no panic path survives optimisation in the firmware (both boards, and the reference profile)"
bash .ci/panic-never.sh board-qemu
bash .ci/panic-never.sh board-nucleo-f446re
bash .ci/panic-never.sh "board-nucleo-f446re profile-reference"

step "cargo clippy -D warnings on the firmware (both boards)"
# Lints are checked for the host target (the firmware's code is the same;
# clippy is not shipped with the build-std toolchain of .ci/fw-build.sh).
for board in board-qemu board-nucleo-f446re "board-nucleo-f446re profile-reference"; do
  (cd cgpi-fw && cargo clippy --target x86_64-unknown-linux-gnu --target-dir target/clippy-host \
      --no-default-features --features "$board" --bins --lib -- -D warnings)
done

step "firmware for the QEMU board"
fwdir=$(bash .ci/fw-build.sh fw --release | tail -n 1)
export CGPI_FW_DIR="$fwdir/release"
size "$CGPI_FW_DIR/cgpi-fw"

step "cargo test --workspace"
cargo test --workspace

# The numerics promise the same bits from any code generation (math.rs: no
# fusing, no reordering). The golden step log is replayed by a release build
# that may use AVX2 and FMA (x86-64-v3), where the processor has them.
if grep -qw avx2 /proc/cpuinfo && grep -qw fma /proc/cpuinfo; then cpu=x86-64-v3; else cpu=x86-64-v2; fi
step "golden fixtures, bit for bit, from a release build for -C target-cpu=$cpu"
RUSTFLAGS="-C target-cpu=$cpu" cargo test --release -p cgpi-tests --test golden --target-dir "target/$cpu"

step "cargo fuzz smoke run (${CGPI_FUZZ_SECONDS:-20} s per target, on a copy of the committed corpus)"
command -v cargo-fuzz >/dev/null 2>&1 || cargo +nightly install cargo-fuzz --locked
for t in wire_service state_import steplog_read json_import; do
  work=$(mktemp -d)
  (cd fuzz && cargo +nightly fuzz run -O "$t" "$work" "corpus/$t" -- \
      -max_total_time="${CGPI_FUZZ_SECONDS:-20}" -max_len=8192 -print_final_stats=1 2>&1 | tail -n 12)
  rm -rf "$work"
done
step "Python package: pip install ./cgpi-py into a fresh venv, then pytest"
# The install a user does (pip builds the extension with maturin, in release),
# into a virtual environment this script creates; then the pytest suite,
# including the firmware under QEMU ($CGPI_FW_DIR) and the `cgpi` CLI replays.
py_start=$SECONDS
venv=target/py-venv
rm -rf "$venv"
python3 -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --upgrade pip
"$venv/bin/python" -m pip install --quiet ./cgpi-py pytest
cargo build --quiet -p cgpi-host --bin cgpi
set +e
(cd cgpi-py && CGPI_BIN="$PWD/../target/debug/cgpi" "../$venv/bin/python" -m pytest tests -q -p no:cacheprovider)
rc=$?
set -e
# pytest: 0 all passed, 1 failures, 2 interrupted, 3 internal error, 4 usage, 5 no tests collected.
case $rc in
  0) ;;
  5) echo "pytest collected no tests (cgpi-py/tests)"; exit 1 ;;
  *) echo "pytest failed with exit status $rc"; exit "$rc" ;;
esac
"$venv/bin/python" cgpi-py/examples/loop.py --steps 120 --log target/py-example.cgpilog >/dev/null
target/debug/cgpi replay target/py-example.cgpilog --check
echo "python step: $((SECONDS - py_start)) s"
