// Platform layer of the slungload firmware test (bare-metal Cortex-M7 on QEMU mps2-an500).
//
// Output goes to the host console by ARM semihosting (QEMU -semihosting); no libc stdio and no
// heap are used. Numbers are formatted by hand.
//
// Output format (one line each, parsed by host scripts):
//   result <key> <value>      platform_print_kv / platform_print_u64
//   <tag> <v0> <v1> ...       platform_print_row
// Floating-point values are printed in scientific notation with 9 significant digits
// ("-1.23456789e-05", i.e. printf's "%.8e"; "nan", "inf", "-inf" for non-finite values): enough
// to round-trip any float exactly and a double to 5e-9 relative.
#pragma once

#include <cstddef>

// ---- semihosting --------------------------------------------------------------------------
// Writes a NUL-terminated string to the host console (SYS_WRITE0).
void platform_write(const char* s);
// Ends the program; QEMU exits with `code` (0..255 as such; any other value exits with 255).
// main()'s return value is passed here by the startup code. Faults exit with 99, and calling a
// pure virtual function exits with 98, each after a "FAULT ..." line.
[[noreturn]] void platform_exit(int code);

// ---- number output ------------------------------------------------------------------------
inline constexpr int kPlatformSignificantDigits = 9;
// Worst-case length of one formatted double, without the terminating NUL ("-1.23456789e-308").
inline constexpr std::size_t kPlatformDoubleChars = 16;

// Formats `value` into buf (at least kPlatformDoubleChars + 1 bytes); returns the length.
std::size_t platform_format_double(double value, char* buf);
// Formats `v` in decimal into buf (at least 21 bytes); returns the length.
std::size_t platform_format_u64(unsigned long long v, char* buf);

// "result <key> <value>\n"
void platform_print_kv(const char* key, double value);
// "result <key> <v>\n"
void platform_print_u64(const char* key, unsigned long long v);
// "<tag> v0 v1 ... v(n-1)\n" (any n; long rows are written in several pieces).
void platform_print_row(const char* tag, const double* v, int n);
// Same for float data (avoids a conversion copy in the caller).
void platform_print_row(const char* tag, const float* v, int n);

// ---- instruction counter ------------------------------------------------------------------
// Starts SysTick (reload 0xFFFFFF, processor clock, interrupt on wrap). Under QEMU's
// `-icount shift=0` one SysTick tick is 40 guest instructions. Resets the count to ~0.
void platform_icount_init();
// Guest instructions since platform_icount_init() (resolution 40 instructions; reading it costs
// a few dozen instructions). Consistent across a counter wrap. Without -icount the value is
// proportional to QEMU's virtual time, not to instructions.
unsigned long long platform_instructions();
// Test hook: platform_icount_init() with another SysTick reload value (1..0xFFFFFF), to exercise
// the wrap logic quickly. platform_instructions() stays correct for any reload.
void platform_icount_init_with_reload(unsigned long reload);
// platform_icount_init() with a SysTick period of 600 000 instructions: 1 ms of a nominal
// 600 MHz core (the firmware's InstructionClock), the cooperative MPC's 1 kHz feedback tick.
void platform_icount_init_1khz();
// Called from SysTick_Handler at every wrap (nullptr: none), with interrupts of lower priority
// held off while it runs; set with interrupts masked. The cooperative MPC's feedback.
void platform_set_tick_handler(void (*handler)(void*), void* user);

// Measurement barriers (like Google Benchmark's DoNotOptimize/ClobberMemory). The compiler may
// move computations across the platform_instructions() call when their data is not visible to
// it (const math functions such as sinf with -fno-math-errno, locals, TU-local globals whose
// address never escapes): pass inputs through platform_do_not_optimize() after the first
// reading and results before the second one.
template <typename T>
inline void platform_do_not_optimize(T& value)
{
  __asm__ volatile("" : : "r"(&value) : "memory");
}
inline void platform_clobber_memory() { __asm__ volatile("" : : : "memory"); }

// ---- stack --------------------------------------------------------------------------------
// Deepest stack use since reset, in bytes below __stack_top (the startup code paints the stack
// with 0xDEADBEEF; this finds the lowest overwritten word). Granularity 4 bytes.
std::size_t platform_stack_high_water_bytes();
// Size of the stack region (__stack_top - __stack_bottom).
std::size_t platform_stack_size_bytes();
