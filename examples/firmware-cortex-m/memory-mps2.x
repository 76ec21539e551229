/* QEMU mps2-an386 / mps2-an385: 4 MiB of SSRAM at 0x0 for code and weights, 4 MiB of RAM at
   0x20000000. The RAM budget is what the firmware uses (data + bss + stack high-water mark),
   measured by scripts/embed-check.sh, not this size. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
