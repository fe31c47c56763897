/* Memory of the firmware image on QEMU's mps2-an386 (Cortex-M4 with FPU).
 *
 * The board (QEMU hw/arm/mps2.c, AN385/AN386 map) has 4 MB of ZBT SSRAM1 at
 * 0x0000_0000, which holds the image and stands for flash, and 4 MB of
 * SSRAM2/3 at 0x2000_0000 for RAM. The regions below are the image's budget
 * (issue 6: 64 KB of flash, 8 KB of RAM, stack included), not the board's
 * sizes, so that the linker refuses an image that outgrows it.
 *
 * RAM: the stack takes the first 2 KB and grows down towards 0x2000_0000,
 * so that an overflow runs off the bottom of RAM instead of silently
 * overwriting .data/.bss (the layout flip-link makes); on a microcontroller
 * with nothing mapped below RAM that is a bus fault. QEMU's mps2 reads zeros
 * and ignores writes there instead, so the firmware reads the stack's
 * high-water mark back from the paint cortex-m-rt's `paint-stack` feature
 * leaves in [_stack_end, _stack_start) at reset, and the test script rejects
 * a stack used to its last word. .data, .bss and .uninit take the other
 * 6 KB: most of it is the MPC's workspace, a static (src/main.rs).
 */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 64K
  STACK : ORIGIN = 0x20000000, LENGTH = 2K
  RAM   : ORIGIN = 0x20000800, LENGTH = 6K
}

_stack_end = ORIGIN(STACK);
_stack_start = ORIGIN(STACK) + LENGTH(STACK);
