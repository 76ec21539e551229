/* QEMU virt (riscv32): the first 4 MiB of its RAM at 0x80000000, where -bios none starts (QEMU
   puts its device tree at the end of RAM). Code and weights
   are loaded there too (QEMU has no flash the ELF loader fills on this board); the flash and
   RAM figures of scripts/embed-check.sh come from the sections (code, read-only data and
   initial values against data, bss and the stack's high-water mark), not from these regions. */
MEMORY
{
  RAM : ORIGIN = 0x80000000, LENGTH = 4M
}
REGION_ALIAS("REGION_TEXT", RAM);
REGION_ALIAS("REGION_RODATA", RAM);
REGION_ALIAS("REGION_DATA", RAM);
REGION_ALIAS("REGION_BSS", RAM);
REGION_ALIAS("REGION_HEAP", RAM);
REGION_ALIAS("REGION_STACK", RAM);
