// The heap detector (heap_guard.hpp). Linked into a test executable, it replaces the process's
// malloc family (or, under ASan, installs the sanitizer's allocator hooks).
#include "support/heap_guard.hpp"

#include <cstddef>

#if defined(__SANITIZE_ADDRESS__)
#define SLUNGLOAD_HEAP_GUARD_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define SLUNGLOAD_HEAP_GUARD_ASAN 1
#endif
#endif

namespace {
// Plain thread_local PODs of the executable: static TLS, no allocation to reach them.
thread_local bool t_armed = false;
thread_local std::int64_t t_allocations = 0;
thread_local std::int64_t t_frees = 0;
inline void on_alloc() noexcept {
  if (t_armed) ++t_allocations;
}
inline void on_free(const void* p) noexcept {
  if (t_armed && p != nullptr) ++t_frees;
}
}  // namespace

#if defined(SLUNGLOAD_HEAP_GUARD_ASAN)
#include <sanitizer/allocator_interface.h>
namespace {
void malloc_hook(const volatile void*, std::size_t) { on_alloc(); }
void free_hook(const volatile void* p) { on_free(const_cast<const void*>(p)); }
struct InstallHooks {
  InstallHooks() { __sanitizer_install_malloc_and_free_hooks(&malloc_hook, &free_hook); }
} g_install_hooks;
}  // namespace
const char* slungload::test_support::heap_guard_route() noexcept { return "sanitizer allocator hooks"; }
#else
extern "C" {
void* __libc_malloc(std::size_t) noexcept;
void* __libc_calloc(std::size_t, std::size_t) noexcept;
void* __libc_realloc(void*, std::size_t) noexcept;
void* __libc_memalign(std::size_t, std::size_t) noexcept;
void __libc_free(void*) noexcept;

void* malloc(std::size_t n) noexcept {
  on_alloc();
  return __libc_malloc(n);
}
void* calloc(std::size_t n, std::size_t s) noexcept {
  on_alloc();
  return __libc_calloc(n, s);
}
void* realloc(void* p, std::size_t n) noexcept {
  on_alloc();
  on_free(p);
  return __libc_realloc(p, n);
}
void free(void* p) noexcept {
  on_free(p);
  __libc_free(p);
}
void* memalign(std::size_t a, std::size_t n) noexcept {
  on_alloc();
  return __libc_memalign(a, n);
}
void* aligned_alloc(std::size_t a, std::size_t n) noexcept {
  on_alloc();
  return __libc_memalign(a, n);
}
int posix_memalign(void** out, std::size_t a, std::size_t n) noexcept {
  on_alloc();
  if (a < sizeof(void*) || (a & (a - 1)) != 0) return 22;  // EINVAL
  void* p = __libc_memalign(a, n);
  if (p == nullptr) return 12;  // ENOMEM
  *out = p;
  return 0;
}
void* valloc(std::size_t n) noexcept {
  on_alloc();
  return __libc_memalign(4096, n);
}
void* pvalloc(std::size_t n) noexcept {
  on_alloc();
  return __libc_memalign(4096, (n + 4095) / 4096 * 4096);
}
}
const char* slungload::test_support::heap_guard_route() noexcept { return "interposed malloc"; }
#endif

namespace slungload::test_support {

HeapGuard::HeapGuard() noexcept {
  t_allocations = 0;
  t_frees = 0;
  t_armed = true;
}
HeapGuard::~HeapGuard() { stop(); }
void HeapGuard::stop() noexcept {
  if (!armed_) return;
  t_armed = false;
  at_stop_.allocations = t_allocations;
  at_stop_.frees = t_frees;
  armed_ = false;
}
HeapCalls HeapGuard::calls() const noexcept {
  if (!armed_) return at_stop_;
  HeapCalls c;
  c.allocations = t_allocations;
  c.frees = t_frees;
  return c;
}

}  // namespace slungload::test_support
