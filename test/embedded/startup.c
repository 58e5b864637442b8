/* Startup code for the slungload firmware test on QEMU mps2-an500 (Cortex-M7, FPv5).
 *
 * Reset_Handler: enable the FPU, copy .data, zero .bss, paint the stack for the high-water
 * measurement, run the static constructors, call main() and end QEMU by semihosting with
 * main's return code. Faults print their name and the fault registers by semihosting and
 * exit with status 99.
 * No libc is used here (the copy loops are written so GCC cannot turn them into calls).
 */
#include <stdint.h>

/* Symbols from mps2_an500.ld. */
extern uint32_t __data_load_start, __data_start, __data_end;
extern uint32_t __bss_start, __bss_end;
extern uint32_t __stack_bottom, __stack_top;
extern void (*__preinit_array_start[])(void);
extern void (*__preinit_array_end[])(void);
extern void (*__init_array_start[])(void);
extern void (*__init_array_end[])(void);

extern int main(void);

/* Stack paint pattern; platform.cpp scans for it (keep both in sync). */
#define STACK_PAINT 0xDEADBEEFu
/* Bytes left unpainted below the SP of the painting function (its own frame lives above). */
#define STACK_PAINT_MARGIN 64u

/* Exit status used for every fault / unexpected exception. */
#define FAULT_EXIT_CODE 99

/* ---- minimal semihosting (independent of platform.cpp so faults are always reported) ---- */
static inline uint32_t semi_call(uint32_t op, const void* arg)
{
  register uint32_t r0 __asm__("r0") = op;
  register const void* r1 __asm__("r1") = arg;
  __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
  return r0;
}

static void semi_write0(const char* s) { (void)semi_call(0x04u /* SYS_WRITE0 */, s); }

static void __attribute__((noreturn)) semi_exit(int code)
{
  /* SYS_EXIT_EXTENDED with {ADP_Stopped_ApplicationExit, code}: QEMU exits with `code`, which
   * the host truncates to 8 bits (256 would read as success): map codes outside 1..255 to 255. */
  if (code < 1 || code > 255) code = 255;
  uint32_t block[2] = {0x20026u, (uint32_t)code};
  (void)semi_call(0x20u /* SYS_EXIT_EXTENDED */, block);
  for (;;) {
  }
}

static void semi_write_hex(uint32_t v)
{
  char buf[11];
  buf[0] = '0';
  buf[1] = 'x';
  for (int i = 0; i < 8; ++i) {
    uint32_t nib = (v >> (28 - 4 * i)) & 0xFu;
    buf[2 + i] = (char)(nib < 10u ? '0' + nib : 'a' + nib - 10u);
  }
  buf[10] = '\0';
  semi_write0(buf);
}

/* ---- fault handlers ----------------------------------------------------------------------- */
#define SCB_CFSR (*(volatile uint32_t*)0xE000ED28u)
#define SCB_HFSR (*(volatile uint32_t*)0xE000ED2Cu)
#define SCB_MMFAR (*(volatile uint32_t*)0xE000ED34u)
#define SCB_BFAR (*(volatile uint32_t*)0xE000ED38u)
#define SCB_ICSR (*(volatile uint32_t*)0xE000ED04u)

/* Prints the exception, the fault status registers and the stacked PC, then exits. */
void __attribute__((used, noreturn)) fault_report(const char* name, const uint32_t* frame)
{
  semi_write0("\nFAULT ");
  semi_write0(name);
  semi_write0(" ICSR=");
  semi_write_hex(SCB_ICSR);
  semi_write0(" CFSR=");
  semi_write_hex(SCB_CFSR);
  semi_write0(" HFSR=");
  semi_write_hex(SCB_HFSR);
  semi_write0(" MMFAR=");
  semi_write_hex(SCB_MMFAR);
  semi_write0(" BFAR=");
  semi_write_hex(SCB_BFAR);
  if (frame != 0) {
    semi_write0(" PC=");
    semi_write_hex(frame[6]);
    semi_write0(" LR=");
    semi_write_hex(frame[5]);
  }
  semi_write0("\n");
  semi_exit(FAULT_EXIT_CODE);
}

/* Each handler passes the exception frame (MSP or PSP, from EXC_RETURN bit 2) to fault_report. */
#define FAULT_HANDLER(fn, label)                                                         \
  static const char fn##_name[] __attribute__((used)) = label;                           \
  void __attribute__((naked, noreturn)) fn(void)                                         \
  {                                                                                      \
    __asm__ volatile("tst lr, #4\n\t"                                                    \
                     "ite eq\n\t"                                                        \
                     "mrseq r1, msp\n\t"                                                 \
                     "mrsne r1, psp\n\t"                                                 \
                     "ldr r0, =" #fn "_name\n\t"                                         \
                     "b fault_report\n\t"                                                \
                     ".ltorg");                                                          \
  }

FAULT_HANDLER(NMI_Handler, "NMI")
FAULT_HANDLER(HardFault_Handler, "HardFault")
FAULT_HANDLER(MemManage_Handler, "MemManage")
FAULT_HANDLER(BusFault_Handler, "BusFault")
FAULT_HANDLER(UsageFault_Handler, "UsageFault")
FAULT_HANDLER(SVC_Handler, "SVC")
FAULT_HANDLER(DebugMon_Handler, "DebugMon")
FAULT_HANDLER(PendSV_Handler, "PendSV")
FAULT_HANDLER(Default_Handler, "unexpected interrupt")

/* SysTick_Handler is defined in platform.cpp (instruction counter). */
void SysTick_Handler(void);
void Reset_Handler(void);

/* ---- vector table -------------------------------------------------------------------------- */
typedef void (*vector_t)(void);

#define NUM_EXTERNAL_IRQS 32

__attribute__((section(".isr_vector"), used)) const vector_t g_vector_table[16 + NUM_EXTERNAL_IRQS] = {
  (vector_t)&__stack_top, /* initial SP */
  Reset_Handler,
  NMI_Handler,
  HardFault_Handler,
  MemManage_Handler,
  BusFault_Handler,
  UsageFault_Handler,
  0,
  0,
  0,
  0,
  SVC_Handler,
  DebugMon_Handler,
  0,
  PendSV_Handler,
  SysTick_Handler,
  [16 ... 16 + NUM_EXTERNAL_IRQS - 1] = Default_Handler,
};

/* ---- reset --------------------------------------------------------------------------------- */
#define SCB_CPACR (*(volatile uint32_t*)0xE000ED88u)
#define SCB_SHCSR (*(volatile uint32_t*)0xE000ED24u)

/* Everything after the FPU is on. noinline + the volatile accesses keep GCC from emitting
 * memcpy/memset calls or FPU instructions before CPACR is written. */
static void __attribute__((noinline, noreturn)) reset_continue(void)
{
  /* .data: FLASH -> RAM */
  const uint32_t* src = &__data_load_start;
  for (volatile uint32_t* dst = &__data_start; dst < &__data_end;) {
    *dst++ = *src++;
  }
  /* .bss: zero */
  for (volatile uint32_t* dst = &__bss_start; dst < &__bss_end;) {
    *dst++ = 0u;
  }
  /* Paint the stack from its bottom up to a little below the current SP. */
  uint32_t sp;
  __asm__ volatile("mov %0, sp" : "=r"(sp));
  for (volatile uint32_t* p = &__stack_bottom; (uint32_t)p < sp - STACK_PAINT_MARGIN;) {
    *p++ = STACK_PAINT;
  }

  /* Report MemManage/BusFault/UsageFault separately instead of escalating to HardFault. */
  SCB_SHCSR |= (1u << 16) | (1u << 17) | (1u << 18);

  for (void (**f)(void) = __preinit_array_start; f < __preinit_array_end; ++f) {
    (*f)();
  }
  for (void (**f)(void) = __init_array_start; f < __init_array_end; ++f) {
    (*f)();
  }

  int rc = main();
  if (rc == 0) {
    (void)semi_call(0x18u /* SYS_EXIT */, (const void*)0x20026u /* ADP_Stopped_ApplicationExit */);
    for (;;) {
    }
  }
  semi_exit(rc);
}

void __attribute__((noreturn)) Reset_Handler(void)
{
  /* Full access to CP10/CP11 (the FPU), then make it take effect before any FP instruction. */
  SCB_CPACR |= 0xFu << 20;
  __asm__ volatile("dsb\n\tisb" ::: "memory");
  reset_continue();
}

/* newlib's libc objects may reference these (crti/crtn are not linked: -nostartfiles). */
void _init(void) {}
void _fini(void) {}
