#pragma once
// The hand-over between a replanner and a feedback that must never wait: a single-writer,
// single-reader triple buffer (lock-free and wait-free on both sides) for the newest value
// (the MPC's plans and requests), a single-producer single-consumer ring for a stream of
// values (the feedback's log for the replanner's observer), and a latency histogram.
//
// Three slots: the writer owns one (back), the reader one (front), and the third (middle) is
// exchanged through one atomic byte that also carries a "new" bit:
//   writer:  fill back();  publish():  back <-> middle (new bit set)
//   reader:  acquire():    if the new bit is set, front <-> middle (bit cleared)
// Each side touches only the slot it owns, so the reader always sees one whole value, never
// a half-written one, and neither side ever blocks, retries or waits for the other (the
// newest published value wins; one the reader never acquired is overwritten). The two
// exchanges are acq_rel: everything the writer wrote into a slot before publish() is visible
// to the reader after the acquire() that takes it, and the reader's last reads of the slot it
// gives back happen before the writer can write it again.
//
// The writer may also read the value it published last (published()): that slot is either
// the middle or the reader's front, and nobody writes it until the writer's own next
// publish() hands it back: the MPC's replanner warm-starts from it without a fourth copy.
//
// On a microcontroller the feedback (a timer interrupt) and the replanner (the main loop) use
// it the same way: a byte exchange is lock-free on every target with LDREXB/STREXB or an
// equivalent (static_assert below), so an interrupt can never deadlock on it.
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <limits>

namespace slungload {

namespace detail {
/// __builtin_prefetch over the cache lines of [p, p + bytes); kWrite: fetched for ownership.
template <int kWrite>
inline void prefetch_lines(const void* p, std::size_t bytes) noexcept {
#if defined(__GNUC__) || defined(__clang__)
  const char* c = static_cast<const char*>(p);
  for (std::size_t off = 0; off < bytes; off += 64) __builtin_prefetch(c + off, kWrite, 3);
#else
  (void)p;
  (void)bytes;
#endif
}
}  // namespace detail

/// A hint that the cache lines of [p, p + bytes) will be read soon (nothing is read now; a
/// no-op for a compiler without __builtin_prefetch).
inline void prefetch_bytes(const void* p, std::size_t bytes) noexcept {
  detail::prefetch_lines<0>(p, bytes);
}
/// The same hint for lines that will be written soon (fetched for ownership).
inline void prefetch_bytes_for_write(const void* p, std::size_t bytes) noexcept {
  detail::prefetch_lines<1>(p, bytes);
}

/// The alignment that keeps what one side writes off the cache line the other side writes
/// (false sharing: each write would cost the other core a miss). 64 bytes on x86-64 and on
/// the Cortex-M7's cache lines (32 bytes there, so 64 is two of them).
constexpr std::size_t kCacheLineBytes = 64;

template <class T>
class TripleBuffer {
 public:
  static_assert(std::atomic<std::uint8_t>::is_always_lock_free,
                "the plan exchange needs a lock-free byte exchange");

  TripleBuffer() = default;
  TripleBuffer(const TripleBuffer&) = delete;
  TripleBuffer& operator=(const TripleBuffer&) = delete;

  /// Set-up (neither side running): every slot, e.g. to size the storage of each.
  T& slot(int i) noexcept { return slots_[i]; }
  const T& slot(int i) const noexcept { return slots_[i]; }
  /// Forgets what was published (neither side running).
  void reset() noexcept {
    back_ = 0;
    middle_.store(1, std::memory_order_relaxed);
    front_ = 2;
    published_ = kNone;
    has_front_ = false;
  }

  // ---- the writer ---------------------------------------------------------------------------
  T& back() noexcept { return slots_[back_]; }
  /// Hands back() to the reader; the writer gets a free slot as its new back().
  void publish() noexcept {
    published_ = back_;
    const std::uint8_t old =
        middle_.exchange(static_cast<std::uint8_t>(back_ | kNew), std::memory_order_acq_rel);
    back_ = static_cast<std::uint8_t>(old & kIndex);
  }
  /// The value published last (writer side only); has_published() first.
  bool has_published() const noexcept { return published_ != kNone; }
  const T& published() const noexcept { return slots_[published_ == kNone ? 0 : published_]; }

  // ---- the reader ---------------------------------------------------------------------------
  /// Takes the newest published value into front() when there is one; true when it did.
  bool acquire() noexcept {
    if ((middle_.load(std::memory_order_acquire) & kNew) == 0) return false;
    const std::uint8_t old = middle_.exchange(front_, std::memory_order_acq_rel);
    front_ = static_cast<std::uint8_t>(old & kIndex);
    has_front_ = true;
    return true;
  }
  /// Where the value acquire() would take now lies, for a cache prefetch hint only: the
  /// reader must not read through it (the writer may swap and rewrite it at any time);
  /// nullptr when nothing new was published.
  const T* pending_address() const noexcept {
    const std::uint8_t m = middle_.load(std::memory_order_relaxed);
    return (m & kNew) != 0 ? &slots_[m & kIndex] : nullptr;
  }
  /// Whether front() holds a published value (after the first successful acquire()).
  bool has_front() const noexcept { return has_front_; }
  const T& front() const noexcept { return slots_[front_]; }

 private:
  static constexpr std::uint8_t kIndex = 0x3, kNew = 0x4, kNone = 0xff;
  // each side's indices on its own cache line, the exchanged byte on a third
  T slots_[3];
  alignas(kCacheLineBytes) std::uint8_t back_ = 0;  // writer's
  std::uint8_t published_ = kNone;                  // writer's
  alignas(kCacheLineBytes) std::atomic<std::uint8_t> middle_{1};
  alignas(kCacheLineBytes) std::uint8_t front_ = 2;  // reader's
  bool has_front_ = false;                           // reader's
};

/// A single-producer, single-consumer ring of N values (N a power of two), lock-free and
/// wait-free on both sides: the producer's push() copies a value in or, when the ring is full,
/// returns false and drops it (the consumer sees the gap in whatever sequence the values carry);
/// the consumer reads the oldest with peek() and frees it with pop(). The two indices only grow
/// (modulo 2^32); each is written by its own side alone, release after the slot's write or
/// read, acquire before the other side uses it. The MPC's feedback logs each call here for the
/// replanner's disturbance observer (mpc.hpp).
template <class T, int N>
class SpscRing {
 public:
  static_assert(N >= 2 && (N & (N - 1)) == 0, "SpscRing: N must be a power of two");
  static_assert(std::atomic<std::uint32_t>::is_always_lock_free,
                "SpscRing needs lock-free 32-bit atomics");
  static constexpr int kCapacity = N;

  SpscRing() = default;
  SpscRing(const SpscRing&) = delete;
  SpscRing& operator=(const SpscRing&) = delete;

  /// Empties the ring (neither side running).
  void reset() noexcept {
    head_.store(0, std::memory_order_relaxed);
    tail_.store(0, std::memory_order_relaxed);
  }
  // ---- the producer ---------------------------------------------------------------------------
  /// The slot the next push() publishes (fill it in place, then push()); nullptr when full.
  T* prepare() noexcept {
    const std::uint32_t h = head_.load(std::memory_order_relaxed);
    if (h - tail_.load(std::memory_order_acquire) >= static_cast<std::uint32_t>(N)) return nullptr;
    return &slots_[h & kMask];
  }
  /// The slot the next push() will fill, for a cache prefetch hint only (its address; the
  /// consumer may still be reading it).
  const T* next_address() const noexcept {
    return &slots_[head_.load(std::memory_order_relaxed) & kMask];
  }
  /// Publishes the slot prepare() returned (only after a non-null prepare()).
  void push() noexcept {
    head_.store(head_.load(std::memory_order_relaxed) + 1u, std::memory_order_release);
  }
  // ---- the consumer ---------------------------------------------------------------------------
  /// The oldest value, or nullptr when the ring is empty.
  const T* peek() const noexcept {
    const std::uint32_t t = tail_.load(std::memory_order_relaxed);
    if (head_.load(std::memory_order_acquire) == t) return nullptr;
    return &slots_[t & kMask];
  }
  /// Frees the value peek() returned.
  void pop() noexcept {
    tail_.store(tail_.load(std::memory_order_relaxed) + 1u, std::memory_order_release);
  }

 private:
  static constexpr std::uint32_t kMask = static_cast<std::uint32_t>(N - 1);
  T slots_[N];
  alignas(kCacheLineBytes) std::atomic<std::uint32_t> head_{0};  // the producer's
  alignas(kCacheLineBytes) std::atomic<std::uint32_t> tail_{0};  // the consumer's
};

/// A histogram of latencies with fixed bins (no allocation): the median to a bin's width, the
/// exact maximum.
struct LatencyHistogram {
  static constexpr int kBins = 256;
  static constexpr double kBinWidth = 1e-4;  ///< [s]: 0 .. 25.6 ms, the last bin open above
  std::uint32_t count[kBins] = {};
  std::int64_t n = 0;
  double max = 0.0;
  double sum = 0.0;

  void add(double seconds) noexcept {
    if (!(seconds >= 0.0)) seconds = 0.0;
    double b = seconds / kBinWidth;
    int i = b >= static_cast<double>(kBins - 1) ? kBins - 1 : static_cast<int>(b);
    ++count[i];
    ++n;
    sum += seconds;
    if (seconds > max) max = seconds;
  }
  /// The quantile q (0..1) to the upper edge of its bin (the exact max for the top); 0 if empty.
  double quantile(double q) const noexcept {
    if (n == 0) return 0.0;
    const double target = q * static_cast<double>(n);
    std::int64_t c = 0;
    for (int i = 0; i < kBins; ++i) {
      c += count[i];
      if (static_cast<double>(c) >= target && count[i] > 0) {
        const double edge = static_cast<double>(i + 1) * kBinWidth;
        return edge < max ? edge : max;
      }
    }
    return max;
  }
};

}  // namespace slungload
