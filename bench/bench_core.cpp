// Core timings at the hover trim (and a generic state for the model terms): mass matrix M,
// forcing f, accelerations, continuous Jacobians, discrete linearisation (both methods), the
// 26 x 8 DARE (with and without the PBH checks), one LQR control step, and the feedback's
// rope-tension guard (tension_guard.hpp): the model's accelerations and tensions (what the
// guard evaluated 1-3 times a call until 2026-12-25) beside its closed-form guard at the
// point and over the stated uncertainty's box (4 corners), passing and acting.
//
//   cmake -S . -B build-bench -G Ninja -DCMAKE_BUILD_TYPE=Release -DSLUNGLOAD_BUILD_BENCH=ON
//         [-DCMAKE_CXX_FLAGS=-march=native]
//   ninja -C build-bench bench_core && build-bench/bench/bench_core
#include <benchmark/benchmark.h>

#include <cmath>
#include <memory>

#include "slungload/control/lqr.hpp"
#include "slungload/control/tension_guard.hpp"
#include "support/fixtures.hpp"

namespace {
using namespace slungload;

using fixtures::hover_trim;  // the closed form of hover.hpp (test/support/fixtures.hpp)

struct Fixture {
  Fixture() {
    hover_trim(params, x, u);
    // A generic state with non-zero rates for the model-term benchmarks.
    xg = x;
    for (int i = 0; i < kNq; ++i) xg(x_vel(i)) = 0.2 * std::sin(1.0 + i);
    split_state<VectorX, double>(xg, q, qd);
  }
  Params params;
  VectorX x, xg;
  VectorU u;
  VectorQ q, qd;
};

const Fixture& fixture() {
  static const Fixture f;
  return f;
}

void BM_MassMatrix(benchmark::State& state) {
  const Fixture& f = fixture();
  MatrixQ M;
  for (auto _ : state) {
    mass_matrix<double>(f.params, f.q, M);
    benchmark::DoNotOptimize(M.data());
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_MassMatrix);

void BM_Forcing(benchmark::State& state) {
  const Fixture& f = fixture();
  VectorQ fq;
  for (auto _ : state) {
    forcing<double>(f.params, f.q, f.qd, f.u, fq);
    benchmark::DoNotOptimize(fq.data());
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_Forcing);

void BM_Accelerations(benchmark::State& state) {
  const Fixture& f = fixture();
  VectorQ qdd;
  for (auto _ : state) {
    accelerations<double>(f.params, f.q, f.qd, f.u, qdd);
    benchmark::DoNotOptimize(qdd.data());
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_Accelerations);

void BM_ContinuousJacobians(benchmark::State& state) {
  const Fixture& f = fixture();
  VectorX xdot;
  MatrixXX A;
  MatrixXU B;
  for (auto _ : state) {
    continuous_jacobians(f.params, f.xg, f.u, xdot, A, B);
    benchmark::DoNotOptimize(A.data());
    benchmark::DoNotOptimize(B.data());
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_ContinuousJacobians);

void BM_DiscreteLinearize(benchmark::State& state, DiscreteMethod method) {
  const Fixture& f = fixture();
  const SlungLoadDiscrete model(f.params, 1e-3, method);
  VectorX xn;
  MatrixXX A;
  MatrixXU B;
  for (auto _ : state) {
    model.linearize(f.xg, f.u, xn, A, B);
    benchmark::DoNotOptimize(A.data());
    benchmark::DoNotOptimize(B.data());
    benchmark::ClobberMemory();
  }
}
BENCHMARK_CAPTURE(BM_DiscreteLinearize, semi_implicit_euler, DiscreteMethod::kSemiImplicitEuler);
BENCHMARK_CAPTURE(BM_DiscreteLinearize, rk4, DiscreteMethod::kRk4);

// The 26 x 8 DARE at the hover linearisation (dt = 1 ms, default TrackingWeights).
void BM_Dare(benchmark::State& state, bool check_conditions) {
  const Fixture& f = fixture();
  const SlungLoadDiscrete model(f.params, 1e-3);
  VectorX xn;
  MatrixXX A;
  MatrixXU B;
  model.linearize(f.x, f.u, xn, A, B);
  const TrackingWeights w;
  const MatrixXX Q = state_weight_matrix(w);
  const auto R = input_weight_matrix(w);
  DareOptions<double> opt;
  opt.check_conditions = check_conditions;
  auto solver = std::make_unique<SlungLoadDareSolver>(opt);
  auto res = std::make_unique<DareResult<kNx, kNu>>();
  for (auto _ : state) {
    const DareStatus st = solver->solve(A, B, Q, R, *res);
    if (st != DareStatus::kOk) state.SkipWithError(to_string(st));
    benchmark::DoNotOptimize(res->K.data());
    benchmark::ClobberMemory();
  }
  state.counters["iterations"] = res->iterations;
  state.counters["residual"] = res->residual;
}
BENCHMARK_CAPTURE(BM_Dare, with_pbh_checks, true)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_Dare, doubling_only, false)->Unit(benchmark::kMicrosecond);

void BM_LqrControl(benchmark::State& state) {
  const Fixture& f = fixture();
  const SlungLoadDiscrete model(f.params, 1e-3);
  auto solver = std::make_unique<SlungLoadDareSolver>();
  auto lqr = std::make_unique<SlungLoadLqr>();
  if (design_lqr(*lqr, model, f.x, f.u, TrackingWeights{}, *solver) != DareStatus::kOk)
    state.SkipWithError("LQR design failed");
  VectorX x = f.x;
  x(x_pos(qi::kXP)) += 0.01;
  VectorU u;
  for (auto _ : state) {
    benchmark::DoNotOptimize(lqr->control(x, f.x, u));
    benchmark::DoNotOptimize(u.data());
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_LqrControl);

void BM_AccelerationsAndTensions(benchmark::State& state) {
  const Fixture& f = fixture();
  VectorQ qdd;
  Eigen::Vector2d T;
  for (auto _ : state) {
    accelerations_and_tensions<double>(f.params, f.q, f.qd, f.u, qdd, T);
    benchmark::DoNotOptimize(T.data());
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_AccelerationsAndTensions);

/// Arg 0: corners (1: the point, 4: the box of +-0.3 payload mass, +-0.1 thrust); arg 1:
/// the floor acts (1: above the hover tension of 1.39 N) or passes (0: 0.3 N).
void BM_TensionGuard(benchmark::State& state) {
  const Fixture& f = fixture();
  TensionGuard<double> g(f.params, state.range(1) != 0 ? 1.6 : 0.3);
  if (state.range(0) == 4) g.set_uncertainty({0.3, 0.1});
  const VectorU lo = VectorU::Constant(f.params.rotor_speed_min);
  const VectorU hi = VectorU::Constant(f.params.rotor_speed_max);
  VectorU u;
  bool acted = false;
  for (auto _ : state) {
    u = f.u;
    acted = g.apply(f.xg, u, lo, hi).acted;
    benchmark::DoNotOptimize(u.data());
    benchmark::ClobberMemory();
  }
  if (acted != (state.range(1) != 0)) state.SkipWithError("the guard did not do as the case says");
}
BENCHMARK(BM_TensionGuard)->Args({1, 0})->Args({1, 1})->Args({4, 0})->Args({4, 1});

}  // namespace

BENCHMARK_MAIN();
