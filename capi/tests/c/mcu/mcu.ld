/* Bare-metal layout for QEMU's mps2-an500 (Cortex-M7), as runtime/mcu-demo/memory.x:
 * 4 MiB at 0x00000000 used as flash (vectors, code, constants, the model), 4 MiB at
 * 0x20000000 as RAM (data, bss, the workspace, the stack at its top). */
MEMORY
{
  FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}

ENTRY(vxs_reset)
_estack = ORIGIN(RAM) + LENGTH(RAM);

SECTIONS
{
  .vectors : { KEEP(*(.vectors)) } > FLASH
  .text : { *(.text .text.*) *(.rodata .rodata.*) . = ALIGN(4); } > FLASH
  /* Unwind tables (libgcc refers to their bounds; nothing unwinds: panics abort). */
  .ARM.exidx : { __exidx_start = .; *(.ARM.exidx .ARM.exidx.* .gnu.linkonce.armexidx.*) __exidx_end = .; } > FLASH
  .data : { _sdata = .; *(.data .data.*) . = ALIGN(4); _edata = .; } > RAM AT > FLASH
  _sidata = LOADADDR(.data);
  .bss (NOLOAD) : { _sbss = .; *(.bss .bss.*) *(COMMON) . = ALIGN(4); _ebss = .; } > RAM
  /DISCARD/ : { *(.ARM.attributes*) }
}
