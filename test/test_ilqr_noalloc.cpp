// Proof that Ilqr::solve() (and the other numeric entry points) never touch the heap.
// Three independent detectors are armed around the calls:
//  1. Eigen's EIGEN_RUNTIME_NO_MALLOC check, with eigen_assert redirected to a counter so the
//     check is live even in a Release (NDEBUG) build;
//  2. a replaced global operator new / new[] (all sized, aligned and nothrow forms) that counts;
//  3. with GNU ld (SLUNGLOAD_TEST_WRAP_MALLOC), malloc/calloc/realloc wrapped by --wrap: the
//     core is header-only, so every call site of Eigen and of the solver is in this executable.
// A positive-control test first shows that each detector fires on a real allocation.
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <new>

namespace noalloc {
std::atomic<bool> armed{false};
std::atomic<long> eigen_violations{0};
std::atomic<long> new_violations{0};
std::atomic<long> malloc_violations{0};
inline void eigen_assert_failed(const char* what) {
  if (armed.load()) {
    eigen_violations.fetch_add(1);
    std::fputs(what, stderr);
    std::fputc('\n', stderr);
  }
}
inline void reset() {
  eigen_violations = 0;
  new_violations = 0;
  malloc_violations = 0;
}
inline long total() { return eigen_violations + new_violations + malloc_violations; }
}  // namespace noalloc

#define EIGEN_RUNTIME_NO_MALLOC
// Eigen's malloc check is an eigen_assert: keep it active under NDEBUG, count instead of abort
// (other eigen_asserts only count while armed too, and none fires in correct code).
#define eigen_assert(x)                                          \
  do {                                                           \
    if (!(x)) ::noalloc::eigen_assert_failed("eigen_assert: " #x); \
  } while (false)

#include <gtest/gtest.h>

#include <Eigen/Core>

#include "slungload/discrete.hpp"
#include "slungload/ilqr.hpp"
#include "slungload/reference.hpp"
#include "slungload/weights.hpp"

// ---- detector 2: global operator new ----------------------------------------------------------
namespace {
void* counted_alloc(std::size_t n) {
  if (noalloc::armed.load()) noalloc::new_violations.fetch_add(1);
  void* p = std::malloc(n == 0 ? 1 : n);
  if (p == nullptr) throw std::bad_alloc();
  return p;
}
void* counted_alloc_aligned(std::size_t n, std::align_val_t al) {
  if (noalloc::armed.load()) noalloc::new_violations.fetch_add(1);
  const std::size_t a = static_cast<std::size_t>(al);
  const std::size_t size = ((n == 0 ? 1 : n) + a - 1) / a * a;
  void* p = std::aligned_alloc(a, size);
  if (p == nullptr) throw std::bad_alloc();
  return p;
}
}  // namespace

void* operator new(std::size_t n) { return counted_alloc(n); }
void* operator new[](std::size_t n) { return counted_alloc(n); }
void* operator new(std::size_t n, const std::nothrow_t&) noexcept {
  try {
    return counted_alloc(n);
  } catch (...) {
    return nullptr;
  }
}
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept {
  try {
    return counted_alloc(n);
  } catch (...) {
    return nullptr;
  }
}
void* operator new(std::size_t n, std::align_val_t a) { return counted_alloc_aligned(n, a); }
void* operator new[](std::size_t n, std::align_val_t a) { return counted_alloc_aligned(n, a); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }

// ---- detector 3: --wrap=malloc,calloc,realloc ---------------------------------------------------
#if defined(SLUNGLOAD_TEST_WRAP_MALLOC)
extern "C" {
void* __real_malloc(std::size_t n);
void* __real_calloc(std::size_t n, std::size_t s);
void* __real_realloc(void* p, std::size_t n);
void* __wrap_malloc(std::size_t n) {
  if (noalloc::armed.load()) noalloc::malloc_violations.fetch_add(1);
  return __real_malloc(n);
}
void* __wrap_calloc(std::size_t n, std::size_t s) {
  if (noalloc::armed.load()) noalloc::malloc_violations.fetch_add(1);
  return __real_calloc(n, s);
}
void* __wrap_realloc(void* p, std::size_t n) {
  if (noalloc::armed.load()) noalloc::malloc_violations.fetch_add(1);
  return __real_realloc(p, n);
}
}
#endif

namespace {
using namespace slungload;

/// Arms every detector for the lifetime of the guard.
struct NoAllocGuard {
  NoAllocGuard() {
    noalloc::reset();
    Eigen::internal::set_is_malloc_allowed(false);
    noalloc::armed = true;
  }
  ~NoAllocGuard() {
    noalloc::armed = false;
    Eigen::internal::set_is_malloc_allowed(true);
  }
};

TEST(NoAlloc, DetectorsFireOnRealAllocations) {
  long eigen = 0, news = 0, mallocs = 0;
  {
    NoAllocGuard g;
    Eigen::MatrixXd m = Eigen::MatrixXd::Random(7, 7);  // heap (aligned_malloc -> malloc)
    volatile double sink = m.sum();
    (void)sink;
    int* volatile p = new int(3);
    delete p;
    eigen = noalloc::eigen_violations;
    news = noalloc::new_violations;
    mallocs = noalloc::malloc_violations;
  }
  EXPECT_GE(eigen, 1) << "Eigen's runtime malloc check is not live";
  EXPECT_GE(news, 1) << "operator new replacement is not live";
#if defined(SLUNGLOAD_TEST_WRAP_MALLOC)
  EXPECT_GE(mallocs, 1) << "--wrap=malloc is not live";
#else
  (void)mallocs;
#endif
}

struct Trim {
  VectorX x;
  VectorU u;
};

Trim hover_trim(const Params& p) {
  const double s = std::sin(M_PI / 4.0);
  const double Ts = p.payload_mass * p.gravity / (2.0 * s) * s;
  const double mg = p.quad[0].mass * p.gravity;
  Trim tr;
  tr.x.setZero();
  tr.x(x_pos(qi::kZP)) = 1.0;
  tr.x(x_pos(qi::kAlpha1)) = M_PI / 2.0;
  tr.x(x_pos(qi::kBeta1)) = M_PI / 4.0;
  tr.x(x_pos(qi::kAlpha2)) = M_PI / 2.0;
  tr.x(x_pos(qi::kBeta2)) = -M_PI / 4.0;
  tr.x(x_pos(qi::kTheta1)) = -std::atan2(Ts, mg + Ts);
  tr.x(x_pos(qi::kTheta2)) = std::atan2(Ts, mg + Ts);
  tr.u.setConstant(std::sqrt(std::hypot(Ts, mg + Ts) / (4.0 * p.k_thrust)));
  return tr;
}

bool count_calls(const IlqrIterationStats&, void* user) {
  ++*static_cast<int*>(user);
  return true;
}

void run_case(double rotor_max, bool bounded) {
  Params p;
  const Trim tr = hover_trim(p);
  p.rotor_speed_max = rotor_max;
  const SlungLoadDiscrete model(p, 1e-3);
  constexpr int N = 200;
  using Solver = Ilqr<SlungLoadDiscrete>;
  Solver s(model, N);  // all allocation happens here, before the guard
  const TrackingWeights w;
  ASSERT_TRUE(s.set_weights(state_weight_matrix(w), input_weight_matrix(w), state_weight_matrix(w)));
  if (bounded) {
    ASSERT_TRUE(
        s.set_input_bounds(VectorU::Constant(p.rotor_speed_min), VectorU::Constant(rotor_max)));
  }
  VectorX xr;
  for (int t = 0; t <= N; ++t) {
    spiral_reference(SpiralSpec{}, tr.x, 1e-3 * t, xr);
    s.set_reference(t, xr);
  }
  s.set_input_reference(tr.u);
  s.set_controls(tr.u);
  int calls = 0;
  s.set_progress_callback(&count_calls, &calls);
  IlqrStatus st1, st2;
  double J = 0.0;
  bool gains_ok = false;
  VectorU u;
  long violations = 0;
  {
    NoAllocGuard g;
    st1 = s.solve(tr.x);
    st2 = s.solve(tr.x);  // warm start from the optimum
    J = s.rollout(tr.x);
    gains_ok = s.compute_gains(0.0);
    s.feedback_control(10, tr.x, u);
    violations = noalloc::total();
  }
  EXPECT_EQ(violations, 0) << "eigen " << noalloc::eigen_violations << " new "
                           << noalloc::new_violations << " malloc " << noalloc::malloc_violations;
  EXPECT_EQ(st1, IlqrStatus::kConverged) << to_string(st1);
  EXPECT_EQ(st2, IlqrStatus::kConverged) << to_string(st2);
  EXPECT_TRUE(std::isfinite(J));
  EXPECT_TRUE(gains_ok);
  EXPECT_GT(calls, 1);
  if (bounded && rotor_max < 800.0) {  // the box-QP path with active bounds was exercised
    int clamped = 0;
    for (int i = 0; i < s.num_iteration_stats(); ++i) clamped += s.iteration(i).clamped_inputs;
    EXPECT_GT(clamped, 0);
  }
}

TEST(NoAlloc, SolveBoundedTight) { run_case(745.0, true); }
TEST(NoAlloc, SolveBoundedDefault) { run_case(1200.0, true); }
TEST(NoAlloc, SolveUnbounded) { run_case(1200.0, false); }

}  // namespace
