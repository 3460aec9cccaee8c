/* Memory map of QEMU's `mps2-an500` machine (hw/arm/mps2.c, FPGA_AN500):
 *   0x00000000 .. 0x003fffff  ZBT SSRAM1, 4 MiB   -> used as FLASH (code, rodata, the model)
 *   0x20000000 .. 0x203fffff  ZBT SSRAM2&3, 4 MiB -> used as RAM (data, bss, stack)
 *   0x60000000 .. 0x60ffffff  PSRAM, 16 MiB       -> unused
 * QEMU loads the ELF's segments straight into these RAMs (-kernel); a real part would hold
 * FLASH in on-chip flash. The sizes the firmware actually uses are printed by the firmware
 * (flash_bytes / ram_bytes) and compared to a 2 MiB flash / 1 MiB RAM part in docs/mcu.md. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}

/* For the firmware's flash_bytes figure. */
_flash_start = ORIGIN(FLASH);
