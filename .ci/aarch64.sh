#!/usr/bin/env bash
# The host side on the robot's perception computer, an AArch64 Linux
# (Jetson-class) machine: `cgpi` and the golden-fixture tests built for
# aarch64-unknown-linux-gnu into target/aarch64-unknown-linux-gnu/, and run
# here under qemu-aarch64 (user mode).
#
#   bash .ci/aarch64.sh          build, then run the golden fixtures (cgpi-core's
#                                tests and tests/tests/golden.rs) and
#                                `cgpi replay tests/golden/steps.cgpilog --check`
#
# rustup fetches no other target here, so this uses Debian's rustc-web,
# cargo-web and rust-web-src (1.96) with -Z build-std (RUSTC_BOOTSTRAP=1),
# linked by Debian's gcc-aarch64-linux-gnu; doctests are not run (rustdoc
# would meet another toolchain's std). .ci/setup.sh installs the packages.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
target=aarch64-unknown-linux-gnu
sysroot=/usr/aarch64-linux-gnu
export RUSTC=/usr/bin/rustc RUSTDOC=/usr/bin/rustdoc RUSTC_BOOTSTRAP=1
export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER=aarch64-linux-gnu-gcc
export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_RUNNER="qemu-aarch64-static -L $sysroot"
cargo=(/usr/bin/cargo)
common=(-Z build-std --target "$target")

# Release throughout: the code the robot runs, one std build for all, and
# tests that finish under emulation (cgpi-core's math.rs sweeps the f32 range).
# Without debug line tables (the workspace's release profile keeps them for
# profiling on the desk): this tree is built once, nobody profiles it here,
# and they cost build time under CI's two cores. This script is the
# documented AArch64 build, so what it tests is what it builds.
export CARGO_PROFILE_RELEASE_DEBUG=false
# `cgpi` as the robot's computer runs it: without the `simulator` feature
# (the bridge, replay, inspect and export; no simulated worlds or plots).
"${cargo[@]}" build "${common[@]}" --release -p cgpi-cli --no-default-features --bin cgpi
"${cargo[@]}" test "${common[@]}" --release -p cgpi-core --lib --tests
"${cargo[@]}" test "${common[@]}" --release -p cgpi-tests --test golden
bin="target/$target/release/cgpi"
# ELF e_machine (offset 18) 183 is AArch64.
[ "$(od -An -t u2 -j 18 -N 2 "$bin" | tr -d ' ')" = 183 ] || { echo "aarch64: $bin is not an AArch64 ELF" >&2; exit 1; }
out=$(qemu-aarch64-static -L "$sysroot" "$bin" replay tests/golden/steps.cgpilog --check)
echo "$out"
case "$out" in
  "identical: 48 steps replayed bit for bit"*) echo "aarch64: cgpi replay --check says identical" ;;
  *) echo "aarch64: cgpi replay --check did not say identical" >&2; exit 1 ;;
esac
