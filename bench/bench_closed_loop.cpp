// The whole 40 s closed-loop LQR spiral on the CVODE plant (the experiment of spiral_sim
// without I/O): trim (Ipopt) and DARE at set-up, then 40,000 control steps of
// u = sat(u_trim - K (x - x_ref(t))) each followed by a 1 ms zero-order-hold CVODE advance.
// Target (issue 3): <= 1 s of wall time on one core, Release.
#include <benchmark/benchmark.h>

#include <memory>
#include <stdexcept>

#include "slungload/lqr.hpp"
#include "slungload/reference.hpp"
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
    const TrackingWeights w;
    if (lqr.design(model, tr.x, tr.u, state_weight_matrix(w), input_weight_matrix(w), *solver) !=
        DareStatus::kOk)
      throw std::runtime_error("DARE failed");
    lqr.set_input_bounds(VectorU::Constant(p.rotor_speed_min),
                         VectorU::Constant(p.rotor_speed_max));
  }
};

void BM_LqrSpiralClosedLoop(benchmark::State& state) {
  static const Fixture f;
  const double dt = 1e-3;
  const int steps = static_cast<int>(state.range(0));
  const SpiralSpec spiral;
  double err = 0.0;
  for (auto _ : state) {
    sim::CvodePlant plant(f.p);
    if (!plant.reset(0.0, f.tr.x).ok()) state.SkipWithError("reset failed");
    VectorX x_ref;
    VectorU u;
    for (int k = 0; k < steps; ++k) {
      spiral_reference(spiral, f.tr.x, k * dt, x_ref);
      f.lqr.control(plant.state(), x_ref, u);
      if (!plant.advance(u, dt).ok()) {
        state.SkipWithError("plant failed");
        break;
      }
    }
    spiral_reference(spiral, f.tr.x, steps * dt, x_ref);
    err = (plant.state() - x_ref).head<6>().norm();
    benchmark::DoNotOptimize(err);
  }
  state.counters["simulated_s"] = steps * dt;
  state.counters["final_state_err"] = err;
}
BENCHMARK(BM_LqrSpiralClosedLoop)->Arg(40000)->Unit(benchmark::kMillisecond)->Iterations(3);

}  // namespace

BENCHMARK_MAIN();
