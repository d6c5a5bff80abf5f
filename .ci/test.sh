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

step "firmware for the QEMU board"
fwdir=$(bash .ci/fw-build.sh fw --release | tail -n 1)
export CGPI_FW_DIR="$fwdir/release"
size "$CGPI_FW_DIR/cgpi-fw"

step "cargo test --workspace"
cargo test --workspace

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
