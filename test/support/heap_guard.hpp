#pragma once
// The heap detector of the tests that prove a path allocation-free (test/support/heap_guard.cpp).
//
// It sees every heap call of the process, whoever makes it (Eigen, the standard library, the
// solvers in slungload_instances, libc itself):
//   - without ASan, the executable defines malloc, calloc, realloc, free, aligned_alloc,
//     posix_memalign, memalign, valloc and pvalloc (forwarding to glibc's __libc_* entry
//     points). Symbol interposition routes every caller to them, libstdc++'s operator new
//     (all its forms: plain, array, aligned, nothrow) included;
//   - under ASan, which owns malloc, through the sanitizer's allocator hooks
//     (__sanitizer_install_malloc_and_free_hooks), which see every allocation and free.
// Counting is per thread: a HeapGuard counts the calls of the thread that armed it, from its
// construction to its destruction (or to stop()). A positive control (test_heap_guard in
// test_ilqr_noalloc.cpp) shows that each route fires.
#include <cstdint>

namespace slungload::test_support {

/// Heap calls seen while armed, by kind.
struct HeapCalls {
  std::int64_t allocations = 0;  ///< malloc, calloc, realloc, aligned/posix_memalign, ...
  std::int64_t frees = 0;        ///< free (and realloc's release)
  std::int64_t total() const noexcept { return allocations + frees; }
};

/// "interposed malloc" or "sanitizer allocator hooks": how this build sees the heap.
const char* heap_guard_route() noexcept;

/// Counts the heap calls of the calling thread while alive. Not nestable.
class HeapGuard {
 public:
  HeapGuard() noexcept;
  ~HeapGuard();
  HeapGuard(const HeapGuard&) = delete;
  HeapGuard& operator=(const HeapGuard&) = delete;
  /// Stops counting (the destructor does too); the counts stay readable.
  void stop() noexcept;
  HeapCalls calls() const noexcept;

 private:
  bool armed_ = true;
  HeapCalls at_stop_{};
};

}  // namespace slungload::test_support
