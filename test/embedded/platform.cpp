// Platform layer of the slungload firmware test: semihosting output/exit, hand-written number
// formatting, a SysTick-based instruction counter and the stack high-water scan.
// No libc stdio, no heap, no exceptions.
#include "platform.hpp"

#include <cstdint>

namespace {

// ---- semihosting ----------------------------------------------------------------------------
constexpr std::uint32_t kSysWrite0 = 0x04;
constexpr std::uint32_t kSysExit = 0x18;
constexpr std::uint32_t kSysExitExtended = 0x20;
constexpr std::uint32_t kAdpStoppedApplicationExit = 0x20026;

inline std::uint32_t semihost(std::uint32_t op, const void* arg)
{
  register std::uint32_t r0 __asm__("r0") = op;
  register const void* r1 __asm__("r1") = arg;
  __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
  return r0;
}

// ---- SysTick / SCB registers --------------------------------------------------------------
inline volatile std::uint32_t& reg(std::uintptr_t addr)
{
  return *reinterpret_cast<volatile std::uint32_t*>(addr);
}
constexpr std::uintptr_t kSystCsr = 0xE000E010;
constexpr std::uintptr_t kSystRvr = 0xE000E014;
constexpr std::uintptr_t kSystCvr = 0xE000E018;
constexpr std::uintptr_t kScbIcsr = 0xE000ED04;
constexpr std::uint32_t kIcsrPendStSet = 1u << 26;
constexpr std::uint32_t kIcsrPendStClr = 1u << 25;
constexpr std::uint32_t kCsrEnableTickintProcessorClock = 7;  // ENABLE | TICKINT | CLKSOURCE
constexpr std::uint32_t kInstructionsPerTick = 40;            // QEMU mps2 under -icount shift=0
constexpr std::uint32_t kInstructionsPerMs = 600000;           // 1 ms of a nominal 600 MHz core

// Wraps of the SysTick counter, incremented by SysTick_Handler. 64-bit: read with interrupts
// masked (two 32-bit loads), written only by the handler.
volatile unsigned long long g_systick_wraps = 0;
std::uint32_t g_systick_reload = 0xFFFFFF;

constexpr std::uint32_t kStackPaint = 0xDEADBEEF;  // keep in sync with startup.c

// ---- line buffer --------------------------------------------------------------------------
// Accumulates one output line and writes it with as few SYS_WRITE0 calls as possible.
class LineWriter {
public:
  void put(char c)
  {
    if (len_ + 1 >= sizeof(buf_)) flush();
    buf_[len_++] = c;
  }
  void put(const char* s)
  {
    while (*s != '\0') put(*s++);
  }
  void put_double(double v)
  {
    if (len_ + kPlatformDoubleChars + 1 >= sizeof(buf_)) flush();
    len_ += platform_format_double(v, buf_ + len_);
  }
  void put_u64(unsigned long long v)
  {
    if (len_ + 21 >= sizeof(buf_)) flush();
    len_ += platform_format_u64(v, buf_ + len_);
  }
  void flush()
  {
    if (len_ == 0) return;
    buf_[len_] = '\0';
    platform_write(buf_);
    len_ = 0;
  }

private:
  char buf_[160];
  std::size_t len_ = 0;
};

template <typename T>
void print_row_impl(const char* tag, const T* v, int n)
{
  LineWriter w;
  w.put(tag);
  for (int i = 0; i < n; ++i) {
    w.put(' ');
    w.put_double(static_cast<double>(v[i]));
  }
  w.put('\n');
  w.flush();
}

}  // namespace

// ---- semihosting ----------------------------------------------------------------------------
void platform_write(const char* s) { (void)semihost(kSysWrite0, s); }

void platform_exit(int code)
{
  if (code == 0) {
    // 32-bit semihosting: SYS_EXIT takes the reason code itself in r1; QEMU exits with 0.
    (void)semihost(kSysExit, reinterpret_cast<const void*>(kAdpStoppedApplicationExit));
  } else {
    // SYS_EXIT_EXTENDED: r1 points to {reason, subcode}; QEMU exits with the subcode, which
    // the host truncates to 8 bits (256 would read as success): codes outside 1..255 -> 255.
    if (code < 1 || code > 255) code = 255;
    const std::uint32_t block[2] = {kAdpStoppedApplicationExit, static_cast<std::uint32_t>(code)};
    (void)semihost(kSysExitExtended, block);
  }
  for (;;) {
    __asm__ volatile("wfi");
  }
}

// ---- number formatting ----------------------------------------------------------------------
std::size_t platform_format_u64(unsigned long long v, char* buf)
{
  char tmp[20];
  std::size_t n = 0;
  // Peel off 9-digit chunks with one 64-bit division each, then use 32-bit arithmetic.
  while (v >= 1000000000ull) {
    std::uint32_t chunk = static_cast<std::uint32_t>(v % 1000000000ull);
    v /= 1000000000ull;
    for (int i = 0; i < 9; ++i) {
      tmp[n++] = static_cast<char>('0' + chunk % 10u);
      chunk /= 10u;
    }
  }
  std::uint32_t low = static_cast<std::uint32_t>(v);
  do {
    tmp[n++] = static_cast<char>('0' + low % 10u);
    low /= 10u;
  } while (low != 0u);
  for (std::size_t i = 0; i < n; ++i) buf[i] = tmp[n - 1 - i];
  buf[n] = '\0';
  return n;
}

std::size_t platform_format_double(double value, char* buf)
{
  static_assert(kPlatformSignificantDigits == 9, "the mantissa code below assumes 9 digits");
  char* p = buf;
  auto put_str = [&p](const char* s) {
    while (*s != '\0') *p++ = *s++;
  };

  if (value != value) {  // NaN (no <cmath>: keeps the code independent of libm)
    put_str("nan");
    *p = '\0';
    return static_cast<std::size_t>(p - buf);
  }
  double a = value;
  if (__builtin_signbit(value)) {
    *p++ = '-';
    a = -value;
  }
  if (a > 1.7976931348623157e308) {
    put_str("inf");
    *p = '\0';
    return static_cast<std::size_t>(p - buf);
  }

  int e = 0;
  std::uint32_t mant = 0;  // 9 significant digits, in [1e8, 1e9)
  if (a != 0.0) {
    // Scale a into [1, 10) with binary powers of ten (at most 9 multiplications/divisions:
    // relative error ~1e-15, far below the 5e-9 of the printed rounding).
    static constexpr double kPow10[9] = {1e1, 1e2, 1e4, 1e8, 1e16, 1e32, 1e64, 1e128, 1e256};
    if (a >= 10.0) {
      for (int i = 8; i >= 0; --i) {
        if (a >= kPow10[i]) {
          a /= kPow10[i];
          e += 1 << i;
        }
      }
    } else if (a < 1.0) {
      for (int i = 8; i >= 0; --i) {
        if (a * kPow10[i] < 10.0) {
          a *= kPow10[i];
          e -= 1 << i;
        }
      }
    }
    mant = static_cast<std::uint32_t>(a * 1e8 + 0.5);
    if (mant >= 1000000000u) {  // rounded up to 10.0000000
      mant = (mant + 5u) / 10u;
      ++e;
    } else if (mant < 100000000u) {  // scaling error left a just below 1
      mant = static_cast<std::uint32_t>(a * 1e9 + 0.5);
      --e;
    }
  }

  // d.dddddddd
  char digits[9];
  for (int i = 8; i >= 0; --i) {
    digits[i] = static_cast<char>('0' + mant % 10u);
    mant /= 10u;
  }
  *p++ = digits[0];
  *p++ = '.';
  for (int i = 1; i < 9; ++i) *p++ = digits[i];

  // e+XX / e-XXX (at least two exponent digits, like printf)
  *p++ = 'e';
  if (e < 0) {
    *p++ = '-';
    e = -e;
  } else {
    *p++ = '+';
  }
  if (e >= 100) *p++ = static_cast<char>('0' + e / 100);
  *p++ = static_cast<char>('0' + (e / 10) % 10);
  *p++ = static_cast<char>('0' + e % 10);
  *p = '\0';
  return static_cast<std::size_t>(p - buf);
}

void platform_print_kv(const char* key, double value)
{
  LineWriter w;
  w.put("result ");
  w.put(key);
  w.put(' ');
  w.put_double(value);
  w.put('\n');
  w.flush();
}

void platform_print_u64(const char* key, unsigned long long v)
{
  LineWriter w;
  w.put("result ");
  w.put(key);
  w.put(' ');
  w.put_u64(v);
  w.put('\n');
  w.flush();
}

void platform_print_row(const char* tag, const double* v, int n) { print_row_impl(tag, v, n); }
void platform_print_row(const char* tag, const float* v, int n) { print_row_impl(tag, v, n); }

// ---- instruction counter --------------------------------------------------------------------
namespace {
void (*volatile g_tick_handler)(void*) = nullptr;
void* volatile g_tick_user = nullptr;
}  // namespace

// Every wrap of the counter; with a reload of 14 999 (platform_icount_init_1khz) that is every
// 600 000 instructions, 1 ms of a 600 MHz core: the cooperative MPC's feedback runs here.
extern "C" void SysTick_Handler() {
  g_systick_wraps = g_systick_wraps + 1;
  void (*const h)(void*) = g_tick_handler;
  if (h != nullptr) h(g_tick_user);
}

void platform_set_tick_handler(void (*handler)(void*), void* user) {
  __asm__ volatile("cpsid i" ::: "memory");
  g_tick_user = user;
  g_tick_handler = handler;
  __asm__ volatile("cpsie i" ::: "memory");
}

void platform_icount_init_1khz() { platform_icount_init_with_reload(kInstructionsPerMs / kInstructionsPerTick - 1); }

void platform_icount_init_with_reload(unsigned long reload_value)
{
  reg(kSystCsr) = 0;  // stop
  const auto reload = static_cast<std::uint32_t>(reload_value & 0xFFFFFFu);
  g_systick_reload = reload;
  reg(kSystRvr) = reload;
  reg(kSystCvr) = 0;  // any write clears the counter; it reloads on the first tick
  reg(kSystCsr) = kCsrEnableTickintProcessorClock;
  // Wait (bounded) for that first reload, so the count starts from a full period.
  for (int i = 0; i < 1000 && reg(kSystCvr) == 0; ++i) {
  }
  __asm__ volatile("cpsid i" ::: "memory");
  reg(kScbIcsr) = kIcsrPendStClr;
  g_systick_wraps = 0;
  __asm__ volatile("cpsie i" ::: "memory");
}

void platform_icount_init() { platform_icount_init_with_reload(0xFFFFFF); }

unsigned long long platform_instructions()
{
  std::uint32_t primask;
  __asm__ volatile("mrs %0, primask" : "=r"(primask));
  __asm__ volatile("cpsid i" ::: "memory");
  unsigned long long wraps = g_systick_wraps;
  std::uint32_t cvr = reg(kSystCvr);
  if ((reg(kScbIcsr) & kIcsrPendStSet) != 0u) {
    // The counter wrapped but SysTick_Handler has not run yet (interrupts are masked here):
    // count that wrap and re-read the counter, which is now certainly past it.
    cvr = reg(kSystCvr);
    ++wraps;
  }
  if ((primask & 1u) == 0u) __asm__ volatile("cpsie i" ::: "memory");
  // One period is reload + 1 ticks (reload, ..., 1, 0). The wrap interrupt is pended on the
  // 1 -> 0 step, one tick before the reload: while the counter reads 0, the current period's
  // wrap is already in `wraps` (checked on QEMU: 0 is visible for one tick, already pending).
  const std::uint32_t reload = g_systick_reload;
  const unsigned long long period = static_cast<unsigned long long>(reload) + 1ull;
  unsigned long long ticks = wraps * period + (reload - cvr);
  if (cvr == 0u && wraps != 0u) ticks -= period;
  return ticks * kInstructionsPerTick;
}

// ---- stack ----------------------------------------------------------------------------------
extern "C" std::uint32_t __stack_bottom[];
extern "C" std::uint32_t __stack_top[];

std::size_t platform_stack_high_water_bytes()
{
  const volatile std::uint32_t* p = __stack_bottom;
  while (p < __stack_top && *p == kStackPaint) ++p;
  return static_cast<std::size_t>(reinterpret_cast<std::uintptr_t>(__stack_top) -
                                  reinterpret_cast<std::uintptr_t>(p));
}

std::size_t platform_stack_size_bytes()
{
  return static_cast<std::size_t>(reinterpret_cast<std::uintptr_t>(__stack_top) -
                                  reinterpret_cast<std::uintptr_t>(__stack_bottom));
}

// ---- C++ runtime support --------------------------------------------------------------------
// Referenced by the vtable of any class with a pure virtual function. Calling it is a bug.
extern "C" [[noreturn]] void __cxa_pure_virtual()
{
  platform_write("\nFAULT pure virtual function called\n");
  platform_exit(98);
}
