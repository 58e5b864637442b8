/* Linker script for the slungload firmware test on QEMU's mps2-an500 (Cortex-M7).
 * Code in FLASH at 0x00000000 (QEMU loads the ELF there; the vector table must be first,
 * VTOR resets to 0), data in RAM at 0x20000000. No heap: nothing here provides `end`/`_end`,
 * and the firmware defines no _sbrk, so any malloc makes the link fail.
 */
ENTRY(Reset_Handler)

MEMORY
{
  FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}

STACK_SIZE = 256K;

SECTIONS
{
  /* Vector table: initial SP, Reset_Handler, exception handlers. KEEP: nothing references it. */
  .isr_vector :
  {
    . = ALIGN(4);
    KEEP(*(.isr_vector))
    . = ALIGN(4);
  } > FLASH

  .text :
  {
    . = ALIGN(4);
    *(.text .text.* .gnu.linkonce.t.*)
    *(.glue_7) *(.glue_7t) *(.vfp11_veneer) *(.v4_bx)
    KEEP(*(.init)) KEEP(*(.fini))
    . = ALIGN(4);
  } > FLASH

  .rodata :
  {
    . = ALIGN(4);
    *(.rodata .rodata.* .gnu.linkonce.r.*)
    . = ALIGN(4);
  } > FLASH

  /* Unwind tables: empty with -fno-exceptions, but libgcc/libm objects may carry some. */
  .ARM.extab : { *(.ARM.extab* .gnu.linkonce.armextab.*) } > FLASH
  .ARM.exidx :
  {
    __exidx_start = .;
    *(.ARM.exidx* .gnu.linkonce.armexidx.*)
    __exidx_end = .;
  } > FLASH

  /* Static constructors, run by Reset_Handler before main(). */
  .preinit_array :
  {
    . = ALIGN(4);
    __preinit_array_start = .;
    KEEP(*(.preinit_array))
    __preinit_array_end = .;
  } > FLASH
  .init_array :
  {
    . = ALIGN(4);
    __init_array_start = .;
    KEEP(*(SORT_BY_INIT_PRIORITY(.init_array.*) SORT_BY_INIT_PRIORITY(.ctors.*)))
    KEEP(*(.init_array .ctors))
    __init_array_end = .;
  } > FLASH
  /* Static destructors: kept for completeness, never run (main's return ends QEMU). */
  .fini_array :
  {
    . = ALIGN(4);
    __fini_array_start = .;
    KEEP(*(SORT_BY_INIT_PRIORITY(.fini_array.*) SORT_BY_INIT_PRIORITY(.dtors.*)))
    KEEP(*(.fini_array .dtors))
    __fini_array_end = .;
  } > FLASH

  /* Initialised data: stored in FLASH (LMA), copied to RAM (VMA) by Reset_Handler. */
  .data : ALIGN(8)
  {
    __data_start = .;
    *(.data .data.* .gnu.linkonce.d.*)
    . = ALIGN(8);
    __data_end = .;
  } > RAM AT > FLASH
  __data_load_start = LOADADDR(.data);

  /* Zero-initialised data, cleared by Reset_Handler. */
  .bss (NOLOAD) : ALIGN(8)
  {
    __bss_start = .;
    *(.bss .bss.* .gnu.linkonce.b.*)
    *(COMMON)
    . = ALIGN(8);
    __bss_end = .;
  } > RAM

  /* Fixed-size stack right after the used RAM (full-descending: SP starts at __stack_top).
   * Reset_Handler paints it with 0xDEADBEEF for the high-water measurement. */
  .stack (NOLOAD) : ALIGN(8)
  {
    __stack_bottom = .;
    . += STACK_SIZE;
    . = ALIGN(8);
    __stack_top = .;
  } > RAM

  /* Thread-local storage is not supported: fail loudly if anything brings some. */
  .tdata : { *(.tdata .tdata.*) }
  .tbss : { *(.tbss .tbss.*) }
  ASSERT(SIZEOF(.tdata) == 0 && SIZEOF(.tbss) == 0, "thread-local storage is not supported")

  .ARM.attributes 0 : { *(.ARM.attributes) }
}
