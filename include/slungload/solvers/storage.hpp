#pragma once
// Storage policies of the horizon solvers (ilqr.hpp, mpc.hpp): where the per-knot arrays live.
//
//   DynamicStorage (default, the host): std::vector with Eigen's aligned allocator, sized by
//       reserve(N) / the constructor at set-up (heap allocation there, never in solve() or
//       control()); any horizon.
//   StaticStorage<K, C, L>: every per-knot array is a member array of K (states: K + 1)
//       entries inside the solver object, so the object is its own workspace (a firmware
//       places it in .bss or on a task's stack; nothing touches the heap, not even at set-up);
//       horizons 1 .. K; C: whether the linearisation cache is kept; the iteration log holds
//       L entries (later iterations are counted, not logged).
//
// KnotArray<T, Capacity> is the one container behind both (Capacity = 0: dynamic).
#include <cstddef>
#include <utility>
#include <vector>

#include <Eigen/Core>

namespace slungload {

struct DynamicStorage {
  static constexpr int kMaxKnots = 0;      ///< 0: any horizon, heap at set-up
  static constexpr int kCacheKnots = 0;    ///< the linearisation cache as the options say
  static constexpr int kIterationLog = 0;  ///< 0: sized from max_iterations at set-up
};

/// CacheLinearization = false leaves the linearisation cache out of the object (the solver then
/// relinearises a knot when a backward pass is redone, as with cache_linearization = false):
/// 1,456 B a knot less for the float slung load, and no work lost with one iteration a replan.
template <int MaxKnots, bool CacheLinearization = true, int IterationLog = 4>
struct StaticStorage {
  static_assert(MaxKnots >= 1, "StaticStorage: MaxKnots >= 1");
  static_assert(IterationLog >= 1, "StaticStorage: IterationLog >= 1");
  static constexpr int kMaxKnots = MaxKnots;
  static constexpr int kCacheKnots = CacheLinearization ? MaxKnots : 1;
  static constexpr int kIterationLog = IterationLog;
};

/// Fixed capacity: the elements are members (no heap). assign/resize beyond the capacity
/// return false and leave the array unchanged.
template <class T, int Capacity>
class KnotArray {
  static_assert(Capacity > 0, "KnotArray: Capacity > 0 (0 selects the dynamic array)");

 public:
  static constexpr bool kDynamic = false;
  bool assign(std::size_t n, const T& value) {
    if (n > static_cast<std::size_t>(Capacity)) return false;
    for (std::size_t i = 0; i < n; ++i) data_[i] = value;
    size_ = n;
    return true;
  }
  bool resize(std::size_t n) {
    if (n > static_cast<std::size_t>(Capacity)) return false;
    size_ = n;
    return true;
  }
  /// Empties the array (the storage stays in the object).
  void release() { size_ = 0; }
  std::size_t size() const { return size_; }
  static constexpr std::size_t capacity() { return static_cast<std::size_t>(Capacity); }
  /// Heap bytes held: none.
  static constexpr std::size_t heap_bytes() { return 0; }
  T& operator[](std::size_t i) { return data_[i]; }
  const T& operator[](std::size_t i) const { return data_[i]; }
  T* begin() { return data_; }
  T* end() { return data_ + size_; }
  const T* begin() const { return data_; }
  const T* end() const { return data_ + size_; }
  /// Exchanges the contents (element by element: O(size), no allocation).
  void swap(KnotArray& o) {
    const std::size_t common = size_ < o.size_ ? size_ : o.size_;
    for (std::size_t i = 0; i < common; ++i) std::swap(data_[i], o.data_[i]);
    // the longer array's tail moves to the shorter one (never read a slot not written)
    for (std::size_t i = common; i < o.size_; ++i) data_[i] = o.data_[i];
    for (std::size_t i = common; i < size_; ++i) o.data_[i] = data_[i];
    std::swap(size_, o.size_);
  }

 private:
  T data_[Capacity];
  std::size_t size_ = 0;
};

/// Dynamic capacity: a std::vector (Eigen's aligned allocator), sized at set-up.
template <class T>
class KnotArray<T, 0> {
 public:
  static constexpr bool kDynamic = true;
  bool assign(std::size_t n, const T& value) {
    v_.assign(n, value);
    return true;
  }
  bool resize(std::size_t n) {
    v_.resize(n);
    return true;
  }
  /// Frees the storage.
  void release() { Vector().swap(v_); }
  std::size_t size() const { return v_.size(); }
  std::size_t capacity() const { return v_.capacity(); }
  std::size_t heap_bytes() const { return v_.capacity() * sizeof(T); }
  T& operator[](std::size_t i) { return v_[i]; }
  const T& operator[](std::size_t i) const { return v_[i]; }
  T* begin() { return v_.data(); }
  T* end() { return v_.data() + v_.size(); }
  const T* begin() const { return v_.data(); }
  const T* end() const { return v_.data() + v_.size(); }
  /// Exchanges the buffers (O(1), no allocation).
  void swap(KnotArray& o) { v_.swap(o.v_); }

 private:
  using Vector = std::vector<T, Eigen::aligned_allocator<T>>;
  Vector v_;
};

template <class T, int Capacity>
inline void swap(KnotArray<T, Capacity>& a, KnotArray<T, Capacity>& b) {
  a.swap(b);
}

}  // namespace slungload
