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
#include <memory>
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
#include "slungload/ilqr_warm_start.hpp"
#include "slungload/lqr.hpp"
#include "slungload/reference.hpp"
#include "slungload/weights.hpp"
#include "embedded/firmware_program.hpp"
#include "support/fixtures.hpp"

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

using fixtures::Trim;
using fixtures::hover_trim;

bool count_calls(const IlqrIterationStats&, void* user) {
  ++*static_cast<int*>(user);
  return true;
}

struct Case {
  double rotor_max = 1200.0;
  bool bounded = true;
  bool cache = true;
  IlqrRegularization regularization = IlqrRegularization::kControl;
  bool lqr_start = false;  ///< warm start from the LQR closed loop, from an offset state
};

void run_case(const Case& c) {
  Params p;
  const Trim tr = hover_trim(p);
  p.rotor_speed_max = c.rotor_max;
  const SlungLoadDiscrete model(p, 1e-3);
  constexpr int N = 200;
  using Solver = Ilqr<SlungLoadDiscrete>;
  IlqrOptions o;
  o.cache_linearization = c.cache;
  o.regularization = c.regularization;
  Solver s(model, N, o);  // all allocation happens here, before the guard
  EXPECT_EQ(s.cache_mode(), c.cache ? Solver::CacheMode::kCompact : Solver::CacheMode::kNone);
  ASSERT_TRUE(fixtures::setup_spiral(s, tr, p, 0.0, 1e-3, c.bounded).ok);
  if (!c.bounded) s.clear_input_bounds();
  // the LQR and its DARE workspace are set-up objects too (allocated before the guard)
  auto dare = std::make_unique<SlungLoadDareSolver>();
  SlungLoadLqr lqr;
  ASSERT_EQ(design_lqr(lqr, model, tr.x, tr.u, TrackingWeights{}, *dare), DareStatus::kOk);
  VectorX x0 = tr.x;
  if (c.lqr_start) {
    x0(x_pos(qi::kXP)) += 0.05;
    x0(x_pos(qi::kPsi1)) += 0.05;
  }
  int calls = 0;
  s.set_progress_callback(&count_calls, &calls);
  IlqrStatus st1, st2;
  double J = 0.0;
  bool gains_ok = false;
  WarmStartResult ws;
  VectorU u;
  long violations = 0;
  {
    NoAllocGuard g;
    if (c.lqr_start) ws = closed_loop_warm_start(s, model, lqr, x0, 1e-3);
    st1 = s.solve(x0);
    st2 = s.solve(x0);  // warm start from the optimum
    J = s.rollout(x0);
    gains_ok = s.compute_gains(0.0);
    s.feedback_control(10, x0, u);
    violations = noalloc::total();
  }
  EXPECT_EQ(violations, 0) << "eigen " << noalloc::eigen_violations << " new "
                           << noalloc::new_violations << " malloc " << noalloc::malloc_violations;
  if (c.lqr_start) {
    EXPECT_TRUE(ws.ok);
  }
  EXPECT_EQ(st1, IlqrStatus::kConverged) << to_string(st1);
  EXPECT_EQ(st2, IlqrStatus::kConverged) << to_string(st2);
  EXPECT_TRUE(std::isfinite(J));
  EXPECT_TRUE(gains_ok);
  EXPECT_GT(calls, 1);
  if (c.bounded && c.rotor_max < 800.0) {  // the box-QP path with active bounds was exercised
    int clamped = 0;
    for (int i = 0; i < s.num_iteration_stats(); ++i) clamped += s.iteration(i).clamped_inputs;
    EXPECT_GT(clamped, 0);
  }
}

TEST(NoAlloc, SolveBoundedTight) { run_case(Case{745.0, true}); }
TEST(NoAlloc, SolveBoundedDefault) { run_case(Case{1200.0, true}); }
TEST(NoAlloc, SolveUnbounded) { run_case(Case{1200.0, false}); }
TEST(NoAlloc, SolveWithoutLinearizationCache) { run_case(Case{745.0, true, false}); }
TEST(NoAlloc, SolveWithStateRegularization) {
  run_case(Case{745.0, true, true, IlqrRegularization::kState});
}
TEST(NoAlloc, LqrWarmStartAndSolve) {
  run_case(Case{1200.0, true, true, IlqrRegularization::kControl, true});
}

// StaticStorage (storage.hpp): not even the set-up touches the heap. The firmware program of
// the Cortex-M7 test (the float MPC with its whole workspace inside the object, the float
// plant, the references) is constructed into static memory and flies both references with
// every detector armed from before the constructor to after the last control step.
TEST(NoAlloc, StaticStorageFloatMpcFromSetUpToTheLastStep) {
  using Program = firmware::Program<float, std::chrono::steady_clock>;
  alignas(Program) static unsigned char storage[sizeof(Program)];
  struct Sink {
    long rows = 0;
    void operator()(int, const double*, int) { ++rows; }
  } sink;
  firmware::FlightResult r[2];
  Program* prog = nullptr;
  {
    NoAllocGuard g;
    prog = new (storage) Program();  // placement: no allocation
    ASSERT_TRUE(prog->ok());
    const auto zero = [] { return 0ull; };
    for (int i = 0; i < 2; ++i) r[i] = prog->fly(static_cast<firmware::Path>(i), zero, sink);
    EXPECT_EQ(noalloc::eigen_violations, 0);
    EXPECT_EQ(noalloc::new_violations, 0);
    EXPECT_EQ(noalloc::malloc_violations, 0);
  }
  EXPECT_EQ(prog->controller().solver().heap_bytes(), 0u);
  for (int i = 0; i < 2; ++i) {
    EXPECT_EQ(r[i].steps, firmware::kSteps);
    EXPECT_GT(r[i].replans, 0);
    EXPECT_FALSE(r[i].diverged);
  }
  EXPECT_EQ(sink.rows, 2L * firmware::kSteps / firmware::kRowEvery);
  prog->~Program();
}

}  // namespace
