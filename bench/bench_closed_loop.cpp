// The whole 40 s closed-loop LQR spiral on the CVODE plant (the experiment of spiral_sim
// without I/O), through the library's runner (closed_loop.hpp) with its metrics observer:
// trim (Ipopt) and DARE at set-up, then 40,000 control steps of
// u = sat(u_trim + K (x - x_ref(t))) each followed by a 1 ms zero-order-hold CVODE advance.
// Target (issue 3): <= 1 s of wall time on one core, Release.
#include <benchmark/benchmark.h>

#include <memory>
#include <stdexcept>

#include "slungload/closed_loop/closed_loop.hpp"
#include "slungload/control/lqr.hpp"
#include "slungload/reference/reference.hpp"
#include "slungload/sim/cvode_plant.hpp"
#include "slungload/trim/trim.hpp"

namespace {
using namespace slungload;

struct Fixture {
  Params p;
  trim::TrimResult tr;
  SlungLoadLqr lqr;
  Fixture() {
    tr = trim::solve_trim(p);
    const SlungLoadDiscrete model(p, 1e-3);
    auto solver = std::make_unique<SlungLoadDareSolver>();
    if (design_lqr(lqr, model, tr.x, tr.u, TrackingWeights{}, *solver) != DareStatus::kOk)
      throw std::runtime_error("DARE failed");
  }
};

void BM_LqrSpiralClosedLoop(benchmark::State& state) {
  static const Fixture f;
  ClosedLoopOptions o;
  o.dt = 1e-3;
  o.duration = static_cast<double>(state.range(0)) * o.dt;
  const SpiralReference spiral;
  double rms = 0.0;
  for (auto _ : state) {
    sim::CvodePlant plant(f.p);
    MetricsObserver metrics;
    const auto res = run_closed_loop(plant, f.lqr, spiral, f.tr.x, f.tr.x, f.tr.u, o, {&metrics});
    if (!res.ok()) state.SkipWithError(to_string(res.status));
    // DoNotOptimize on a const reference: Google Benchmark 1.7.1's non-const overload ("+m,r")
    // clobbered this double under GCC 12 and the counter read 0.
    benchmark::DoNotOptimize(metrics.metrics().rms_error_m);
    rms = metrics.metrics().rms_error_m;
  }
  state.counters["simulated_s"] = o.duration;
  state.counters["rms_error_m"] = rms;
}
BENCHMARK(BM_LqrSpiralClosedLoop)->Arg(40000)->Unit(benchmark::kMillisecond)->Iterations(3);

}  // namespace

BENCHMARK_MAIN();
