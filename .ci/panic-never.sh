#!/usr/bin/env bash
# Proof that no panic path survives optimisation in the firmware (issue 9).
#
#   .ci/panic-never.sh board-qemu | board-nucleo-f446re
#
# Builds `cgpi-fw` (release) with the `panic-never` feature, whose panic
# handler calls an undefined symbol: a build in which any panic path
# survived does not link. The link runs with --noinhibit-exec so that the
# binary is still written and every surviving call site can be named
# (llvm-objdump + llvm-addr2line), then:
#
# * no call site at all: proven panic-free; exit 0.
# * otherwise every site must be the one known, reviewed exception: the
#   varint encoders of the `postcard` crate (`varint_u16/u32/u64/usize`,
#   `out[i]` in a loop the optimiser cannot bound), recognisable as
#   `panic_bounds_check(k, k)` with k = 3, 5 or 10, their buffer lengths,
#   which the loop cannot reach (a u16/u32/u64 has at most 3/5/10 groups of
#   7 bits). Any other site fails with its source location.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
board=${1:?usage: $0 board-qemu|board-nucleo-f446re}
log=$(mktemp)
FW_RUSTC_FLAGS="-C link-arg=--noinhibit-exec" \
  bash "$root/.ci/fw-build.sh" fw-rustc --release --no-default-features \
  --features "$board panic-never" --bin cgpi-fw >"$log" 2>&1 || { cat "$log"; exit 1; }
tdir=$(tail -n 1 "$log")
bin="$tdir/release/cgpi-fw"
# (cargo hides the linker's complaint when the link "succeeds": read the
# symbol table instead.)
if ! llvm-objdump -t "$bin" | grep -q "UND.*cgpi_fw_panic_never"; then
  echo "panic-never ($board): linked; no panic path survives optimisation"
  exit 0
fi
dis=$(mktemp)
llvm-objdump -d --demangle --no-show-raw-insn "$bin" >"$dis"
# Every call into a panic entry point from outside the panic machinery,
# with the two instructions before it (the arguments).
sites=$(awk '
  />:$/ { fn = $0 }
  { prev2 = prev1; prev1 = cur; cur = $0 }
  /bl(\.w)?[ \t]+0x[0-9a-f]+ <core::(panicking|slice::index|option|result)::/ &&
    fn !~ /<core::(panicking|slice::index)::/ { print cur " | " prev2 " | " prev1 }' "$dis")
bad=0
total=0
while IFS= read -r line; do
  [ -z "$line" ] && continue
  total=$((total + 1))
  if [[ "$line" =~ \<core::panicking::panic_bounds_check\>.*movs[[:space:]]+r0,\ \#(3|5|10)[[:space:]].*movs[[:space:]]+r1,\ \#(3|5|10)[[:space:]]*$ ]] &&
     [ "${BASH_REMATCH[1]}" = "${BASH_REMATCH[2]}" ]; then
    continue
  fi
  addr=$(echo "$line" | awk '{print $1}' | tr -d ':')
  echo "panic-never ($board): a panic path at 0x$addr: $line" >&2
  llvm-addr2line -f -i -C -e "$bin" "0x$addr" | paste - - >&2
  bad=1
done <<<"$sites"
if [ "$bad" -ne 0 ]; then
  echo "panic-never ($board): FAILED: a panic path survives optimisation" >&2
  exit 1
fi
echo "panic-never ($board): the only surviving panic paths are $total bounds checks in postcard's varint encoders (index = length = 3, 5 or 10: unreachable); nothing else"
