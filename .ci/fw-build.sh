#!/usr/bin/env bash
# Builds for thumbv7em-none-eabihf (or $FW_TARGET, e.g. thumbv7m-none-eabi),
# with whichever toolchain this machine has:
#
#   .ci/fw-build.sh core              no_std build of cgpi-core (the library alone)
#   .ci/fw-build.sh core-check        the same as `cargo check` (no code generation:
#                                     what CI runs; the images build the code)
#   .ci/fw-build.sh fw [cargo args]   the firmware crate (cgpi-fw), e.g. --release
#   .ci/fw-build.sh fw-rustc [args]   `cargo rustc` on the firmware; $FW_RUSTC_FLAGS
#                                     reach the final crate only (.ci/panic-never.sh)
#   .ci/fw-build.sh fw-clippy [args]  `cargo clippy` on the firmware
#   .ci/fw-build.sh images            every serving image, release, side by side in
#                                     the thumbv7em-none-eabihf release directory:
#       cgpi-fw                    QEMU mps2-an386 (Cortex-M4F), the default board
#       cgpi-fw-bench              its on-device benchmark
#       cgpi-fw-nucleo             Nucleo-F446RE (runs on QEMU netduinoplus2)
#       cgpi-fw-nucleo-reference   the same serving the reference profile
#       cgpi-fw-mps2-an500         QEMU mps2-an500 (Cortex-M7), and its
#       cgpi-fw-bench-mps2-an500   benchmark
#       cgpi-fw-mps2-an385         QEMU mps2-an385 (Cortex-M3, thumbv7m-none-eabi, soft
#       cgpi-fw-bench-mps2-an385   float), and its benchmark
#       cgpi-fw-mps2-an505         QEMU mps2-an505 (Cortex-M33, thumbv8m.main-none-eabihf),
#       cgpi-fw-bench-mps2-an505   and its benchmark
#       cgpi-fw-riscv32-virt       qemu-system-riscv32 -machine virt (riscv32imac-unknown-none-elf,
#       cgpi-fw-bench-riscv32-virt soft float), and its benchmark
#       cgpi-fw-microbit           QEMU microbit (Cortex-M0, thumbv6m-none-eabi, soft float,
#                                  16 KiB RAM: the small profile; no benchmark, which needs
#                                  more RAM)
#
# Path A: the rustup target is installed (`rustup target add thumbv7em-none-eabihf`)
#         -> plain stable cargo.
# Path B: otherwise -> Debian's rustc-web/cargo-web/rust-web-src (1.96) with
#         `-Z build-std=core` (RUSTC_BOOTSTRAP=1), linked with rustup's rust-lld
#         or Debian's ld.lld. `.ci/setup.sh` installs those packages. Being a
#         nightly build, it also enables cgpi-core's `core-float-math` (the
#         FPU's `sqrt`: the same bits, fewer cycles; cgpi-core/Cargo.toml).
#
# Prints the target directory on stdout (the last line).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
target=${FW_TARGET:-thumbv7em-none-eabihf}
what=${1:-}
shift || true

if [ "$what" = images ]; then
  self="$root/.ci/fw-build.sh"
  one() { # NAME TARGET [cargo args]: builds cgpi-fw, copies it to NAME
    local name=$1 tgt=$2; shift 2
    local d
    d=$(FW_TARGET=$tgt bash "$self" fw --release --bin cgpi-fw "$@" | tail -n 1)
    cp "$d/release/cgpi-fw" "$out/$name"
  }
  mps2() { # BOARD TARGET: the serving image and the benchmark of a board
    local d
    d=$(FW_TARGET=$2 bash "$self" fw --release --no-default-features --features "board-$1" | tail -n 1)
    cp "$d/release/cgpi-fw" "$out/cgpi-fw-$1"
    cp "$d/release/cgpi-fw-bench" "$out/cgpi-fw-bench-$1"
  }
  out=$(FW_TARGET=thumbv7em-none-eabihf bash "$self" fw --release --no-default-features \
          --features board-nucleo-f446re --bin cgpi-fw | tail -n 1)/release
  cp "$out/cgpi-fw" "$out/cgpi-fw-nucleo"
  one cgpi-fw-nucleo-reference thumbv7em-none-eabihf --no-default-features --features "board-nucleo-f446re profile-reference"
  mps2 mps2-an500 thumbv7em-none-eabihf
  mps2 mps2-an385 thumbv7m-none-eabi
  mps2 mps2-an505 thumbv8m.main-none-eabihf
  mps2 riscv32-virt riscv32imac-unknown-none-elf
  one cgpi-fw-microbit thumbv6m-none-eabi --no-default-features --features board-microbit
  # Last: the default board's images keep their own names.
  FW_TARGET=thumbv7em-none-eabihf bash "$self" fw --release >/dev/null
  echo "${out%/release}"
  exit 0
fi

# The Cortex-M4F/M7 images are tuned by the cycle estimate (docs/CYCLES.md):
# - `slowfpvmlx`: LLVM emits `vmul` + `vadd` (the same bits, 2 cycles on the
#   M4) instead of `vmla` (3 cycles);
# - the instructions are scheduled by LLVM's Cortex-M7 model, whose
#   floating-point latencies keep a result away from the instruction right
#   after it (the M4 charges one more cycle then; LLVM's cortex-m4 model
#   does not know it and chains each `vmul` into its `vadd`), while the
#   features are the target's own FPv4-SP-D16 (`-fp-armv8d16sp,-fp64,
#   +vfp4d16sp`: no FPv5 instruction, no double precision, the same
#   hard-float ABI): the Cortex-M7 is ARMv7E-M like the M4, so the
#   instruction set is the M4F's. rustc warns that it does not know these
#   LLVM feature names ("might be unsound"): it passes them to LLVM, and
#   the result is the target's own FPU, so its ABI is the target's.
# $FW_TARGET_CPU overrides it: a CPU name (e.g. cortex-m4, LLVM's own model)
# or empty (generic ARMv7E-M).
cpu_flags=()
if [ "$target" = thumbv7em-none-eabihf ]; then
  if [ -z "${FW_TARGET_CPU+set}" ]; then
    cpu_flags=(--config "target.$target.rustflags=['-C', 'target-cpu=cortex-m7', '-C', 'target-feature=-fp-armv8d16sp,-fp64,+vfp4d16sp,+slowfpvmlx']")
  elif [ -n "$FW_TARGET_CPU" ]; then
    cpu_flags=(--config "target.$target.rustflags=['-C', 'target-cpu=$FW_TARGET_CPU']")
  fi
fi
tail=()
[ -n "${FW_RUSTC_FLAGS:-}" ] && [ "$what" = fw-rustc ] && read -r -a tail <<<"-- $FW_RUSTC_FLAGS"

case "$what" in
  core) dir="$root"; args=(build -p cgpi-core --target "$target" "${cpu_flags[@]}" "$@") ;;
  core-check) dir="$root"; args=(check -p cgpi-core --target "$target" "${cpu_flags[@]}" "$@") ;;
  fw)   dir="$root/cgpi-fw"; args=(build --target "$target" "${cpu_flags[@]}" "$@") ;;
  fw-rustc)  dir="$root/cgpi-fw"; args=(rustc --target "$target" "${cpu_flags[@]}" "$@") ;;
  fw-clippy) dir="$root/cgpi-fw"; args=(clippy --target "$target" "${cpu_flags[@]}" "$@") ;;
  *) echo "usage: $0 core|core-check|fw|fw-rustc|fw-clippy [cargo args]" >&2; exit 2 ;;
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
  linker_var="CARGO_TARGET_$(echo "$target" | tr 'a-z.-' 'A-Z__')_LINKER"
  if [ -z "${!linker_var:-}" ]; then
    # The linker, in order of preference: the rust-lld of the rustup toolchain
    # (always there with rustup), Debian's rust-lld (a symlink that works only
    # with the lld-NN package it points to), Debian's ld.lld.
    lld=""
    if command -v rustc >/dev/null 2>&1 && [ "$(command -v rustc)" != /usr/bin/rustc ]; then
      lld="$(rustc --print sysroot)/lib/rustlib/$(rustc -vV | sed -n "s/^host: //p")/bin/rust-lld"
    fi
    if [ -n "$lld" ] && "$lld" -flavor gnu --version >/dev/null 2>&1; then
      export "$linker_var=$lld"
    elif /usr/bin/rust-lld -flavor gnu --version >/dev/null 2>&1; then
      export "$linker_var=/usr/bin/rust-lld"
    elif command -v ld.lld >/dev/null 2>&1; then
      export "$linker_var=$(command -v ld.lld)"
    else
      echo "fw-build: no usable lld linker: apt-get install lld" >&2
      exit 1
    fi
  fi
  echo "fw-build: Debian rustc $(/usr/bin/rustc --version | cut -d' ' -f2) with -Z build-std=core, linker ${!linker_var:-rust-lld}" >&2
  # A separate target directory: the two toolchains would invalidate each other's artifacts.
  tdir="$dir/target/build-std"
  (cd "$dir" && RUSTC=/usr/bin/rustc RUSTDOC=/usr/bin/rustdoc RUSTC_BOOTSTRAP=1 \
      /usr/bin/cargo "${args[@]}" --features cgpi-core/core-float-math --target-dir "$tdir" \
      -Z build-std=core "${tail[@]}" >&2)
fi
echo "$tdir/$target"
