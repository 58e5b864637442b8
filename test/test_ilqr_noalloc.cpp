// Proof that Ilqr::solve() (and the other numeric entry points) never touch the heap, with the
// heap guard of test/support/heap_guard.hpp: every malloc-family call of the process is seen
// (interposed malloc, calloc, realloc, free, aligned_alloc, posix_memalign, memalign; under
// ASan the sanitizer's allocator hooks), whoever makes it: Eigen, the standard library,
// operator new in every form, the solver compiled once in slungload_instances. A positive
// control first shows that each route fires on a real allocation.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <memory>
#include <new>
#include <vector>

#include <Eigen/Core>

#include "slungload/model/discrete.hpp"
#include "slungload/solvers/ilqr.hpp"
#include "slungload/control/ilqr_warm_start.hpp"
#include "slungload/control/lqr.hpp"
#include "slungload/reference/reference.hpp"
#include "slungload/control/weights.hpp"
#include "support/fixtures.hpp"
#include "support/heap_guard.hpp"

namespace {
using namespace slungload;

using test_support::HeapGuard;

/// Runs f under a fresh guard and returns what it saw (f's own objects are destroyed inside).
template <class F>
test_support::HeapCalls seen(F f) {
  HeapGuard g;
  f();
  g.stop();
  return g.calls();
}

TEST(HeapGuard, SeesEveryRouteToTheHeap) {
  // The positive control: each of these must be seen, or a "0 heap calls" below means nothing.
  std::printf("heap guard route: %s\n", test_support::heap_guard_route());
  EXPECT_GE(seen([] { Eigen::MatrixXd m = Eigen::MatrixXd::Random(7, 7);
                      volatile double sink = m.sum(); (void)sink; }).allocations, 1)
      << "Eigen's aligned_malloc";
  EXPECT_GE(seen([] { int* volatile p = new int(3); delete p; }).allocations, 1) << "new";
  EXPECT_GE(seen([] { int* volatile p = new int[9]; delete[] p; }).allocations, 1) << "new[]";
  struct alignas(64) Wide { double v[8]; };
  EXPECT_GE(seen([] { Wide* volatile p = new Wide(); delete p; }).allocations, 1)
      << "aligned new";
  EXPECT_GE(seen([] { int* volatile p = new (std::nothrow) int(1); delete p; }).allocations, 1)
      << "nothrow new";
  EXPECT_GE(seen([] { void* volatile p = std::malloc(24); std::free(p); }).allocations, 1)
      << "malloc";
  EXPECT_GE(seen([] { void* volatile p = std::calloc(3, 8); std::free(p); }).allocations, 1)
      << "calloc";
  EXPECT_GE(seen([] { void* p = std::malloc(8); void* volatile q = std::realloc(p, 4096);
                      std::free(q); }).allocations, 2) << "realloc";
  EXPECT_GE(seen([] { void* volatile p = std::aligned_alloc(64, 128); std::free(p); }).allocations,
            1) << "aligned_alloc";
  // (the buffer's address escapes into a volatile: clang elides a vector's new/delete pair
  // that nothing observes, as C++14 allows, and the control would see nothing)
  EXPECT_GE(seen([] { std::vector<double> v(100); v.push_back(1.0);
                      double* volatile escape = v.data(); (void)escape; }).allocations, 1)
      << "std::vector";
  EXPECT_GE(seen([] { void* volatile p = std::malloc(24); std::free(p); }).frees, 1) << "free";
  // and nothing is seen where nothing happens (a fixed-size matrix lives on the stack)
  EXPECT_EQ(seen([] { Eigen::Matrix<double, 26, 26> m = Eigen::Matrix<double, 26, 26>::Identity();
                      volatile double sink = m.sum(); (void)sink; }).total(), 0);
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
  const test_support::HeapCalls heap = seen([&] {
    if (c.lqr_start) ws = closed_loop_warm_start(s, model, lqr, x0, 1e-3);
    st1 = s.solve(x0);
    st2 = s.solve(x0);  // warm start from the optimum
    J = s.rollout(x0);
    gains_ok = s.compute_gains(0.0);
    s.feedback_control(10, x0, u);
  });
  EXPECT_EQ(heap.total(), 0) << heap.allocations << " allocations, " << heap.frees
                           << " frees (" << test_support::heap_guard_route() << ")";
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

}  // namespace
