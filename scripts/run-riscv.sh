#!/usr/bin/env bash
# run-riscv.sh - run a bare-metal riscv32 ELF on QEMU's virt board with semihosting, the
# RISC-V sibling of ../shared/tools/run-cortex-m.sh (same settings and output):
#   run-riscv.sh <firmware.elf>
# - semihosting output on stdout; exits with the firmware's SYS_EXIT_EXTENDED status (124 on
#   a timeout);
# - `-icount shift=0`: virtual time is the instruction count (1 ns each), so the firmware's
#   `mcycle` counts executed instructions and the run is deterministic;
# - counts executed instructions with the TCG plugin ../shared/tools/qemu-insn-count.c
#   (built with cc on first use, cached under ~/.cache) and prints "insns: N" on stderr.
# Settings (environment): QEMU_MACHINE (default virt), QEMU_CPU (default rv32),
# RUN_TIMEOUT (seconds, default 60), QEMU_EXTRA (more options, split on spaces),
# INSN_COUNT (1 default, 0 = off).
set -u
elf=${1:?usage: run-riscv.sh <firmware.elf>}
[ -f "$elf" ] || { echo "run-riscv: no such file: $elf" >&2; exit 2; }
command -v qemu-system-riscv32 >/dev/null ||
  { echo "run-riscv: qemu-system-riscv32 missing (apt-get install -y --no-install-recommends qemu-system-misc)" >&2; exit 2; }
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
tools=$here/../../shared/tools
[ -f "$tools/qemu-insn-count.c" ] || tools=/work/shared/tools
args=(-M "${QEMU_MACHINE:-virt}" -cpu "${QEMU_CPU:-rv32}" -bios none -nographic
  -semihosting-config enable=on,target=native -icount shift=0 -kernel "$elf")
# shellcheck disable=SC2206  # QEMU_EXTRA is meant to be split on spaces
[ -n "${QEMU_EXTRA:-}" ] && args+=(${QEMU_EXTRA})

count_file=
src=$tools/qemu-insn-count.c
if [ "${INSN_COUNT:-1}" = 1 ] && [ -f "$src" ] && command -v cc >/dev/null; then
  qver=$(qemu-system-riscv32 --version | sed -n '1s/.*version \([0-9.]*\).*/\1/p')
  api=1; [ "${qver%%.*}" -ge 9 ] 2>/dev/null && api=2
  so=${XDG_CACHE_HOME:-$HOME/.cache}/qemu-insn-count/libinsncount-rv-$qver-$(cksum <"$src" | cut -d' ' -f1).so
  if [ ! -f "$so" ]; then
    mkdir -p "$(dirname "$so")"
    if ! cc -shared -fPIC -O2 -DPLUGIN_API_VERSION=$api -o "$so" "$src" ||
       ! echo quit | qemu-system-riscv32 -M none -display none -monitor stdio -plugin "$so" >/dev/null 2>&1; then
      echo "run-riscv: instruction-count plugin unusable here; not counting" >&2
      rm -f "$so"
    fi
  fi
  if [ -f "$so" ]; then
    count_file=$(mktemp)
    args+=(-plugin "$so,mode=insn,outfile=$count_file")
  fi
fi
timeout --foreground -k 5 "${RUN_TIMEOUT:-60}" qemu-system-riscv32 "${args[@]}"
status=$?
[ "$status" = 124 ] && echo "run-riscv: timed out after ${RUN_TIMEOUT:-60}s" >&2
if [ -n "$count_file" ]; then
  [ -s "$count_file" ] && cat "$count_file" >&2
  rm -f "$count_file"
fi
echo "run-riscv: exit status $status" >&2
exit "$status"
