/* STM32F405 (QEMU's netduinoplus2): 1 MB flash at 0x08000000, 128 KB SRAM at 0x20000000 and
 * 64 KB CCM at 0x10000000 (QEMU 7.2 maps no CCM, so nothing goes there). RAM is used from the
 * bottom up (data, bss, the config slot, the stack) and must fit 96 KB, so the same image also
 * runs on the smallest board docs/pil.md names (STM32F401RE: 512 KB flash, 96 KB SRAM). */
ENTRY(Reset_Handler)

MEMORY
{
  FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 1024K
  SRAM  (rwx) : ORIGIN = 0x20000000, LENGTH = 128K
  CCM   (rw)  : ORIGIN = 0x10000000, LENGTH = 64K
}

STACK_SIZE = 16K;
CONFIG_SLOT_SIZE = 2K;

SECTIONS
{
  .isr_vector : { KEEP(*(.isr_vector)) } > FLASH
  .text : { *(.text .text.*) *(.rodata .rodata.*) . = ALIGN(4); } > FLASH
  .ARM.exidx : { *(.ARM.exidx*) } > FLASH

  _sidata = LOADADDR(.data);
  .data : { . = ALIGN(4); _sdata = .; *(.data .data.*) . = ALIGN(4); _edata = .; } > SRAM AT > FLASH
  .bss (NOLOAD) : { . = ALIGN(4); _sbss = .; *(.bss .bss.* COMMON) . = ALIGN(4); _ebss = .; } > SRAM

  /* The configuration blob (bra_config_blob.h): put there before reset by QEMU's loader or a
   * debugger; never zeroed by the start-up code. */
  .config_slot (NOLOAD) : { . = ALIGN(8); bra_config_slot = .; . += CONFIG_SLOT_SIZE; bra_config_slot_end = .; } > SRAM
  .stack (NOLOAD) : { . = ALIGN(8); . += STACK_SIZE; _estack = .; } > SRAM

  ASSERT(_estack <= 0x20018000, "RAM use exceeds 96 KB: the image would not fit an STM32F401RE")
  ASSERT(SIZEOF(.text) + SIZEOF(.data) <= 512K, "flash use exceeds 512 KB (STM32F401RE/F411RE)")
}
