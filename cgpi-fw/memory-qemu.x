/* QEMU mps2-an386 (Cortex-M4F), checked with `info mtree -f` on QEMU 7.2:
   0x0000_0000 4 MiB SSRAM1 (the CPU boots from 0x0: used as FLASH),
   0x2000_0000 4 MiB SSRAM2/3 (RAM). */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
