#!/usr/bin/env bash
# Builds for thumbv7em-none-eabihf, with whichever toolchain this machine has:
#
#   .ci/fw-build.sh core              no_std build of cgpi-core (the library alone)
#   .ci/fw-build.sh fw [cargo args]   the firmware crate (cgpi-fw), e.g. --release
#   .ci/fw-build.sh fw-rustc [args]   `cargo rustc` on the firmware; $FW_RUSTC_FLAGS
#                                     reach the final crate only (.ci/panic-never.sh)
#   .ci/fw-build.sh fw-clippy [args]  `cargo clippy` on the firmware
#
# Path A: the rustup target is installed (`rustup target add thumbv7em-none-eabihf`)
#         -> plain stable cargo.
# Path B: otherwise -> Debian's rustc-web/cargo-web/rust-web-src (1.96) with
#         `-Z build-std=core` (RUSTC_BOOTSTRAP=1), linked with rustup's rust-lld
#         or Debian's ld.lld. `.ci/setup.sh` installs those packages.
#
# Prints the target directory on stdout (the last line).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
target=thumbv7em-none-eabihf
what=${1:-}
shift || true

tail=()
[ -n "${FW_RUSTC_FLAGS:-}" ] && [ "$what" = fw-rustc ] && read -r -a tail <<<"-- $FW_RUSTC_FLAGS"

case "$what" in
  core) dir="$root"; args=(build -p cgpi-core --target "$target" "$@") ;;
  fw)   dir="$root/cgpi-fw"; args=(build "$@") ;;
  fw-rustc)  dir="$root/cgpi-fw"; args=(rustc "$@") ;;
  fw-clippy) dir="$root/cgpi-fw"; args=(clippy "$@") ;;
  *) echo "usage: $0 core|fw|fw-rustc|fw-clippy [cargo args]" >&2; exit 2 ;;
esac

if command -v rustup >/dev/null 2>&1 && rustup target list --installed 2>/dev/null | grep -x "$target" >/dev/null; then
  echo "fw-build: rustup target $target is installed: stable cargo" >&2
  tdir="$dir/target"
  (cd "$dir" && cargo "${args[@]}" --target-dir "$tdir" "${tail[@]}" >&2)
else
  if [ ! -x /usr/bin/rustc ] || [ ! -x /usr/bin/cargo ] || [ ! -f /usr/lib/rustlib/src/rust/library/Cargo.lock ]; then
    echo "fw-build: no rustup target $target and no Debian build-std toolchain." >&2
    echo "fw-build: run .ci/setup.sh (apt-get install rustc-web cargo-web rust-web-src lld)" >&2
    echo "fw-build: or: rustup target add $target" >&2
    exit 1
  fi
  if [ -z "${CARGO_TARGET_THUMBV7EM_NONE_EABIHF_LINKER:-}" ]; then
    # The linker, in order of preference: the rust-lld of the rustup toolchain
    # (always there with rustup), Debian's rust-lld (a symlink that works only
    # with the lld-NN package it points to), Debian's ld.lld.
    lld=""
    if command -v rustc >/dev/null 2>&1 && [ "$(command -v rustc)" != /usr/bin/rustc ]; then
      lld="$(rustc --print sysroot)/lib/rustlib/$(rustc -vV | sed -n "s/^host: //p")/bin/rust-lld"
    fi
    if [ -n "$lld" ] && "$lld" -flavor gnu --version >/dev/null 2>&1; then
      export CARGO_TARGET_THUMBV7EM_NONE_EABIHF_LINKER="$lld"
    elif /usr/bin/rust-lld -flavor gnu --version >/dev/null 2>&1; then
      export CARGO_TARGET_THUMBV7EM_NONE_EABIHF_LINKER=/usr/bin/rust-lld
    elif command -v ld.lld >/dev/null 2>&1; then
      export CARGO_TARGET_THUMBV7EM_NONE_EABIHF_LINKER="$(command -v ld.lld)"
    else
      echo "fw-build: no usable lld linker: apt-get install lld" >&2
      exit 1
    fi
  fi
  echo "fw-build: Debian rustc $(/usr/bin/rustc --version | cut -d' ' -f2) with -Z build-std=core, linker ${CARGO_TARGET_THUMBV7EM_NONE_EABIHF_LINKER:-rust-lld}" >&2
  # A separate target directory: the two toolchains would invalidate each other's artifacts.
  tdir="$dir/target/build-std"
  (cd "$dir" && RUSTC=/usr/bin/rustc RUSTDOC=/usr/bin/rustdoc RUSTC_BOOTSTRAP=1 \
      /usr/bin/cargo "${args[@]}" --target-dir "$tdir" -Z build-std=core "${tail[@]}" >&2)
fi
echo "$tdir/$target"
