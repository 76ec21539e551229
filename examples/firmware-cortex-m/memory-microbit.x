/* QEMU microbit with the nRF51822-QFAC's 32 KiB of RAM (-global nrf51-soc.sram-size=32768; the
   micro:bit's QFAA has 16 KiB, too small: see docs/EMBEDDING.md): 256 KiB of flash at 0x0. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 256K
  RAM   : ORIGIN = 0x20000000, LENGTH = 32K
}
