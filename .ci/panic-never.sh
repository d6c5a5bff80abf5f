#!/usr/bin/env bash
# Proof that no panic path survives optimisation in the firmware (issue 9).
#
#   .ci/panic-never.sh board-qemu | board-nucleo-f446re | "board-nucleo-f446re profile-reference"
#
# Builds `cgpi-fw` (release) with the `panic-never` feature, whose panic
# handler calls an undefined symbol: a build in which any panic path
# survived does not link, and then this script fails. There is no
# allow-list: every panic path is a failure.
#
# When the link fails, the firmware is linked a second time with
# --noinhibit-exec (the binary is written despite the undefined symbol) so
# that every surviving call into the panic machinery can be named with its
# source location (llvm-objdump + llvm-addr2line).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
board=${1:?usage: $0 board-qemu|board-nucleo-f446re}
log=$(mktemp)
build() {
  bash "$root/.ci/fw-build.sh" fw-rustc --release --no-default-features \
    --features "$board panic-never" --bin cgpi-fw >"$log" 2>&1
}
if build && ! grep -q "cgpi_fw_panic_never" "$log"; then
  echo "panic-never ($board): linked; no panic path survives optimisation"
  exit 0
fi
if ! grep -q "cgpi_fw_panic_never" "$log"; then
  # Not the panic-never symbol: some other build error.
  cat "$log"
  exit 1
fi
echo "panic-never ($board): FAILED: the firmware does not link, a panic path survives optimisation" >&2
grep -m 5 "cgpi_fw_panic_never" "$log" >&2 || true
# Name every site: link again, keeping the binary despite the undefined symbol.
# With debug information (whatever the environment says) for llvm-addr2line.
CARGO_PROFILE_RELEASE_DEBUG=true FW_RUSTC_FLAGS="-C link-arg=--noinhibit-exec" build || true
tdir=$(tail -n 1 "$log")
bin="$tdir/release/cgpi-fw"
[ -f "$bin" ] || { cat "$log"; exit 1; }
dis=$(mktemp)
llvm-objdump -d --demangle --no-show-raw-insn "$bin" >"$dis"
# Every call into a panic entry point from outside the panic machinery,
# with the two instructions before it (the arguments).
awk '
  />:$/ { fn = $0 }
  { prev2 = prev1; prev1 = cur; cur = $0 }
  /bl(\.w)?[ \t]+0x[0-9a-f]+ <core::(panicking|slice::index|option|result)::/ &&
    fn !~ /<core::(panicking|slice::index)::/ { print cur " | " prev2 " | " prev1 }' "$dis" |
while IFS= read -r line; do
  [ -z "$line" ] && continue
  addr=$(echo "$line" | awk '{print $1}' | tr -d ':')
  echo "panic-never ($board): a panic path at 0x$addr: $line" >&2
  llvm-addr2line -f -i -C -e "$bin" "0x$addr" | paste - - >&2
done
exit 1
