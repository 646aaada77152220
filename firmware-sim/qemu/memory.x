/* QEMU mps2-an386 (Cortex-M4F). The board has 4 MB of each; RAM is limited to 64 KB here so
   that the link fails if the firmware's statics do not fit a small MCU, and the stack (at the
   top of RAM) has what is left. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 64K
}
