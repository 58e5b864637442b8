#pragma once
// A counting replacement of the global operator new / delete for the tests that prove a code
// path does not allocate (Eigen's own heap use is caught separately by EIGEN_RUNTIME_NO_MALLOC
// and Eigen::internal::set_is_malloc_allowed). Include in exactly ONE translation unit of a
// test executable; read g_operator_new_calls before and after the guarded region.
//
// noinline: once inlined, GCC 12 sees free() of a pointer from (its notion of) operator new and
// warns (-Wmismatched-new-delete), wrongly for a replaced pair.
#include <atomic>
#include <cstdlib>
#include <new>

inline std::atomic<long> g_operator_new_calls{0};

__attribute__((noinline)) void* operator new(std::size_t n) {
  ++g_operator_new_calls;
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
__attribute__((noinline)) void operator delete(void* p) noexcept { std::free(p); }
__attribute__((noinline)) void operator delete(void* p, std::size_t) noexcept { std::free(p); }
