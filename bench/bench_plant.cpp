// Cost of the CVODE plant per simulated second at 1 ms zero-order-hold updates.
//
// Scenario (the same for every variant): reset at the hover trim, then 1000 updates of
// rotor speeds = hover + 5 rad/s sinusoids (different frequency and phase per rotor), each
// held for 1 ms, so every update restarts CVODE. One benchmark iteration = 1 simulated
// second, so the reported time is the time per simulated second.
// Counters (per simulated second): steps, rhs (right-hand sides), jac (Jacobians), etf
// (error-test failures); max_err = max_i |x_i(1 s) - x_ref,i(1 s)| against fixed-step RK4 at
// h = 1e-5 s with the same held inputs (RK4 at 1e-4 s agrees with it to ~1e-13).
//
// Run: build-sim-bench/bench/bench_plant --benchmark_min_time=2
#include "slungload/model/hover.hpp"
#include "slungload/sim/cvode_plant.hpp"  // first: discrete.hpp needs Eigen/Core before it

#include <benchmark/benchmark.h>

#include <cmath>
#include <string>
#include <vector>

#include "slungload/model/constants.hpp"
#include "slungload/model/discrete.hpp"

namespace {

using namespace slungload;
using slungload::sim::CvodePlant;
using slungload::sim::Method;
using slungload::sim::PlantOptions;

constexpr int kUpdates = 1000;  // 1 s at 1 ms
constexpr double kDt = 1e-3;

/// The hover trim of the default parameters (closed form, hover.hpp).
VectorX hover_state() { return symmetric_hover_trim(Params{}).x; }

const std::vector<VectorU>& inputs() {
  static const std::vector<VectorU> u = [] {
    std::vector<VectorU> v(kUpdates);
    for (int k = 0; k < kUpdates; ++k)
      for (int j = 0; j < kNu; ++j)
        v[static_cast<size_t>(k)](j) =
            735.687 + 5.0 * std::sin(2 * kPi * (0.7 + 0.3 * j) * (k * kDt) + 0.9 * j);
    return v;
  }();
  return u;
}

VectorX rk4(int substeps) {
  const Params p;
  VectorX x = hover_state(), xn;
  const double h = kDt / substeps;
  for (const VectorU& u : inputs())
    for (int s = 0; s < substeps; ++s) {
      rk4_step<double>(p, x, u, h, xn);
      x = xn;
    }
  return x;
}

const VectorX& reference() {
  static const VectorX x = rk4(100);
  return x;
}

void run_plant(benchmark::State& state, const PlantOptions& o) {
  const Params p;
  CvodePlant plant(p, o);
  const std::vector<VectorU>& u = inputs();
  const VectorX& ref = reference();
  for (auto _ : state) {
    plant.reset(0.0, hover_state());
    for (int k = 0; k < kUpdates; ++k) {
      const sim::StepReport r = plant.advance(u[static_cast<size_t>(k)], kDt);
      if (!r.ok()) {
        state.SkipWithError(r.message.c_str());
        return;
      }
    }
    benchmark::DoNotOptimize(plant.state().data());
  }
  const CvodePlant::Stats s = plant.stats();
  const double n = static_cast<double>(state.iterations());
  state.counters["steps"] = static_cast<double>(s.steps) / n;
  state.counters["rhs"] = static_cast<double>(s.rhs_evals) / n;
  state.counters["jac"] = static_cast<double>(s.jac_evals) / n;
  state.counters["etf"] = static_cast<double>(s.error_test_failures) / n;
  state.counters["max_err"] = (plant.state() - ref).cwiseAbs().maxCoeff();
}

// Args: method (0 adams-fixed-point, 1 adams-newton, 2 bdf-newton), first-step hint (0/1),
// analytic Jacobian (0/1, Newton only).
void BM_Plant(benchmark::State& state) {
  PlantOptions o;
  o.method = static_cast<Method>(state.range(0));
  o.first_step_hint = state.range(1) != 0;
  o.analytic_jacobian = state.range(2) != 0;
  state.SetLabel(std::string(sim::to_string(o.method)) + (o.first_step_hint ? " hint" : " no-hint") +
                 (o.method == Method::kAdamsFixedPoint ? ""
                  : o.analytic_jacobian                ? " ad-jac"
                                                       : " dq-jac"));
  run_plant(state, o);
}
BENCHMARK(BM_Plant)
    ->ArgNames({"method", "hint", "adjac"})
    ->Args({0, 1, 1})
    ->Args({0, 0, 1})
    ->Args({1, 1, 1})
    ->Args({1, 0, 1})
    ->Args({1, 1, 0})
    ->Args({2, 1, 1})
    ->Args({2, 0, 1})
    ->Args({2, 1, 0})
    ->Unit(benchmark::kMicrosecond);

// Context: the fixed-step alternative the controllers' discrete model uses, classical RK4
// with N substeps per 1 ms update (4 N right-hand sides per update, no error control).
void BM_Rk4Substeps(benchmark::State& state) {
  const int substeps = static_cast<int>(state.range(0));
  VectorX x;
  for (auto _ : state) {
    x = rk4(substeps);
    benchmark::DoNotOptimize(x.data());
  }
  state.counters["rhs"] = 4.0 * substeps * kUpdates;
  state.counters["max_err"] = (x - reference()).cwiseAbs().maxCoeff();
}
BENCHMARK(BM_Rk4Substeps)->Arg(1)->Arg(2)->Arg(10)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
