// iLQR benchmarks (Google Benchmark; single thread). Run, e.g.
//   taskset -c 1 build/bench/bench_ilqr --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
// Counters:
//   us_per_knot   wall time of the timed call (backward / forward pass, iteration) over the
//                 horizon
//   iterations / backward_passes / rollouts   of the timed solve
//   peak_rss_MB   peak resident set of the process so far (getrusage): run BM_Spiral40s alone
//                 (--benchmark_filter=Spiral) to see the solve's own peak; the 40,000-knot
//                 iteration benchmarks before it hold two solvers (~2 x 102 MB) at once
//   solver_MB     the solver's per-knot arrays (bytes_per_knot x knots)
// Numbers depend on the build flags: the project default (-O3, SSE2 baseline) or, for the
// hardware's vector units, -DCMAKE_CXX_FLAGS="-march=native" (with GCC 12.0-12.2 and
// SLUNGLOAD_WERROR=ON add -Wno-maybe-uninitialized -Wno-uninitialized: GCC bug 105593 in
// avx512fintrin.h fires inside Eigen's AVX-512 kernels).
#include <benchmark/benchmark.h>

#include <sys/resource.h>

#include <chrono>
#include <cmath>
#include <memory>

#include "slungload/model/discrete.hpp"
#include "slungload/solvers/ilqr.hpp"
#include "slungload/reference/reference.hpp"
#include "slungload/solvers/riccati.hpp"
#include "slungload/control/weights.hpp"
#include "support/fixtures.hpp"

namespace {
using namespace slungload;

using fixtures::Trim;
using fixtures::hover_trim;

using Clock = std::chrono::steady_clock;
double elapsed_us(Clock::time_point a) {
  return std::chrono::duration<double, std::micro>(Clock::now() - a).count();
}

/// Wall time per knot of the timed calls [us]; set after the benchmark loop.
void set_per_knot(benchmark::State& st, double total_us, int N) {
  st.counters["us_per_knot"] =
      total_us / static_cast<double>(st.iterations()) / static_cast<double>(N);
}

double peak_rss_mb() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return static_cast<double>(ru.ru_maxrss) / 1024.0;  // Linux: kB
}

/// SlungLoadDiscrete with linearize() replaced by a copy of Jacobians frozen at one point:
/// the backward pass then costs everything except the linearisation (same flop count in the
/// Riccati step and the box QP; step() is the real one).
class FrozenJacobians {
 public:
  static constexpr int kStates = kNx;
  static constexpr int kInputs = kNu;
  using StateVec = VectorX;
  using InputVec = VectorU;
  using StateMat = MatrixXX;
  using InputMat = MatrixXU;
  FrozenJacobians(const SlungLoadDiscrete& m, const VectorX& x, const VectorU& u) : m_(m) {
    m_.linearize(x, u, xn_, A_, B_);
  }
  void step(const VectorX& x, const VectorU& u, VectorX& x_next) const { m_.step(x, u, x_next); }
  void linearize(const VectorX&, const VectorU&, VectorX& x_next, MatrixXX& A, MatrixXU& B) const {
    x_next = xn_;
    A = A_;
    B = B_;
  }

 private:
  SlungLoadDiscrete m_;
  VectorX xn_;
  MatrixXX A_;
  MatrixXU B_;
};

template <class Model>
void setup_spiral(Ilqr<Model>& s, const Trim& tr, const Params& p) {
  fixtures::setup_spiral(s, tr, p, 0.0, 1e-3);
}

// ---- building blocks ---------------------------------------------------------------------------

void BM_Linearize(benchmark::State& st) {
  const Params p;
  const Trim tr = hover_trim(p);
  const SlungLoadDiscrete m(p, 1e-3);
  VectorX xn;
  MatrixXX A;
  MatrixXU B;
  for (auto _ : st) {
    m.linearize(tr.x, tr.u, xn, A, B);
    benchmark::DoNotOptimize(A.data());
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_Linearize);

void BM_Step(benchmark::State& st) {
  const Params p;
  const Trim tr = hover_trim(p);
  const SlungLoadDiscrete m(p, 1e-3);
  VectorX xn;
  for (auto _ : st) {
    m.step(tr.x, tr.u, xn);
    benchmark::DoNotOptimize(xn.data());
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_Step);

/// The shared Riccati step alone: riccati_q_function + riccati_gains + riccati_value.
void BM_RiccatiStep(benchmark::State& st) {
  const Params p;
  const Trim tr = hover_trim(p);
  const SlungLoadDiscrete m(p, 1e-3);
  VectorX xn;
  MatrixXX A;
  MatrixXU B;
  m.linearize(tr.x, tr.u, xn, A, B);
  const TrackingWeights w;
  const MatrixXX Q = state_weight_matrix(w);
  const Eigen::Matrix<double, kNu, kNu> R = input_weight_matrix(w);
  const Eigen::Matrix<double, kNu, kNx> lux = Eigen::Matrix<double, kNu, kNx>::Zero();
  const VectorX lx = VectorX::Ones();
  const VectorU lu = VectorU::Ones();
  MatrixXX P = 1e3 * MatrixXX::Identity(), P2;
  VectorX pv = VectorX::Ones(), p2;
  QFunction<kNx, kNu> qf;
  RiccatiWorkspace<kNx, kNu> ws;
  Eigen::Matrix<double, kNu, kNx> K;
  VectorU k;
  for (auto _ : st) {
    riccati_q_function<kNx, kNu, double>(A, B, P, pv, Q, lux, R, lx, lu, qf, ws);
    riccati_gains<kNx, kNu, double>(qf, 0.0, K, k, ws);
    riccati_value<kNx, kNu, double>(qf, K, k, P2, p2);
    benchmark::DoNotOptimize(P2.data());
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_RiccatiStep);

void BM_BoxQp(benchmark::State& st) {
  // a representative knot: Quu of the trim LQ, gradient that pushes 3 inputs onto bounds
  Eigen::Matrix<double, 8, 8> H = Eigen::Matrix<double, 8, 8>::Identity() * 1e-4;
  for (int i = 0; i < 8; ++i)
    for (int j = 0; j < 8; ++j) H(i, j) += 2e-5 / (1.0 + std::abs(i - j));
  Eigen::Matrix<double, 8, 1> g, lo = Eigen::Matrix<double, 8, 1>::Constant(-5.0),
                                 hi = Eigen::Matrix<double, 8, 1>::Constant(5.0);
  g << 1e-3, -2e-3, 5e-5, -1e-4, 8e-4, 2e-5, -3e-5, 1e-5;
  BoxQpResult<8> r;
  const BoxQpOptions<double> opt;
  const Eigen::Matrix<double, 8, 1> x0 = Eigen::Matrix<double, 8, 1>::Zero();
  for (auto _ : st) {
    box_qp<8>(H, g, lo, hi, x0, opt, r);
    benchmark::DoNotOptimize(r.x.data());
    benchmark::ClobberMemory();
  }
  st.counters["clamped"] = 8 - r.num_free;
  st.counters["qp_iterations"] = r.iterations;
}
BENCHMARK(BM_BoxQp);

// ---- backward pass per knot -----------------------------------------------------------------

/// Backward pass at the converged trajectory of a 1,000-knot spiral (bounds on, box QP path).
template <class Model>
void backward_pass_bench(benchmark::State& st, Ilqr<Model>& s, const VectorX& x0) {
  s.rollout(x0);
  s.compute_gains(0.0);  // fills the linearisation cache (when kept)
  double total = 0.0;
  for (auto _ : st) {
    const Clock::time_point t0 = Clock::now();
    const bool ok = s.compute_gains(0.0);
    total += elapsed_us(t0);
    benchmark::DoNotOptimize(ok);
    benchmark::ClobberMemory();
  }
  set_per_knot(st, total, s.horizon());
}

/// The 1 ms spiral over N knots solved to convergence from the trim: realistic x, u and
/// references for the per-knot benchmarks.
struct ConvergedSpiral {
  Params p;
  Trim tr = hover_trim(p);
  SlungLoadDiscrete m{p, 1e-3};
  std::unique_ptr<Ilqr<SlungLoadDiscrete>> s;
  explicit ConvergedSpiral(int N) : s(std::make_unique<Ilqr<SlungLoadDiscrete>>(m, N)) {
    setup_spiral(*s, tr, p);
    s->solve(tr.x);
  }
};

/// The backward pass without the linearisation: the cache of the trajectory is warm (as for a
/// pass redone after a rejected line search), so a knot costs the structured Q-function
/// (discrete.hpp lq_products), the gains (box QP) and the value update.
void BM_BackwardPass(benchmark::State& st) {
  ConvergedSpiral c(static_cast<int>(st.range(0)));
  backward_pass_bench(st, *c.s, c.tr.x);
}
BENCHMARK(BM_BackwardPass)->Arg(1000)->Unit(benchmark::kMillisecond);

/// The backward pass with the linearisation of every knot (no cache: each pass linearises).
void BM_BackwardPassWithLinearize(benchmark::State& st) {
  ConvergedSpiral c(static_cast<int>(st.range(0)));
  IlqrOptions o;
  o.cache_linearization = false;
  c.s->set_options(o);
  backward_pass_bench(st, *c.s, c.tr.x);
}
BENCHMARK(BM_BackwardPassWithLinearize)->Arg(1000)->Unit(benchmark::kMillisecond);

/// The dense Riccati path for comparison: a model without the structured products (Jacobians
/// frozen at the trim, A and B copied per knot, [A B]^T P [A B] formed densely).
void BM_BackwardPassDense(benchmark::State& st) {
  const int N = static_cast<int>(st.range(0));
  ConvergedSpiral c(N);
  Ilqr<FrozenJacobians> s(FrozenJacobians(c.m, c.tr.x, c.tr.u), N);
  setup_spiral(s, c.tr, c.p);
  for (int t = 0; t < N; ++t) s.set_control(t, c.s->control(t));
  backward_pass_bench(st, s, c.tr.x);
}
BENCHMARK(BM_BackwardPassDense)->Arg(1000)->Unit(benchmark::kMillisecond);

/// The forward pass per knot: the line search's closed-loop rollout at alpha = 1 (feedback
/// law, clamp, stage cost, one model step).
void BM_ForwardPass(benchmark::State& st) {
  const int N = static_cast<int>(st.range(0));
  ConvergedSpiral c(N);
  c.s->compute_gains(0.0);
  double total = 0.0;
  for (auto _ : st) {
    const Clock::time_point t0 = Clock::now();
    const double J = c.s->trial_rollout(1.0);
    total += elapsed_us(t0);
    benchmark::DoNotOptimize(J);
  }
  set_per_knot(st, total, N);
}
BENCHMARK(BM_ForwardPass)->Arg(1000)->Unit(benchmark::kMillisecond);

// ---- one full iteration and the whole spiral ----------------------------------------------------

/// One iteration from the trim: initial rollout + backward pass + line search (max_iterations
/// = 1, no gain refresh). From the trim this is the unconstrained warm-up iteration.
void BM_Iteration(benchmark::State& st) {
  const Params p;
  const Trim tr = hover_trim(p);
  const SlungLoadDiscrete m(p, 1e-3);
  const int N = static_cast<int>(st.range(0));
  IlqrOptions o;
  o.max_iterations = 1;
  o.refresh_gains = false;
  Ilqr<SlungLoadDiscrete> s(m, N, o);
  setup_spiral(s, tr, p);
  double total = 0.0;
  for (auto _ : st) {
    st.PauseTiming();
    s.set_controls(tr.u);
    st.ResumeTiming();
    const Clock::time_point t0 = Clock::now();
    benchmark::DoNotOptimize(s.solve(tr.x));
    total += elapsed_us(t0);
  }
  st.counters["rollouts"] = s.stats().rollouts;
  set_per_knot(st, total, N);
}
BENCHMARK(BM_Iteration)->Arg(100)->Arg(1000)->Arg(40000)->Unit(benchmark::kMillisecond);

/// One box-QP iteration near the optimum: warm start from the converged controls, one backward
/// pass with the box QP + line search. arg 1 = 1: tight bounds (trim + 5 rad/s, thousands of
/// clamped inputs); 0: the default [0, 1200] rad/s (nothing clamped at the optimum).
void BM_IterationBoxQp(benchmark::State& st) {
  Params p;
  const Trim tr = hover_trim(p);
  if (st.range(1) != 0) p.rotor_speed_max = tr.u(0) + 5.0;
  const SlungLoadDiscrete m(p, 1e-3);
  const int N = static_cast<int>(st.range(0));
  auto conv = std::make_unique<Ilqr<SlungLoadDiscrete>>(m, N);
  setup_spiral(*conv, tr, p);
  conv->solve(tr.x);
  IlqrOptions o;
  o.max_iterations = 1;
  o.refresh_gains = false;
  o.unconstrained_warmup = 0;
  o.cost_tolerance = 0.0;
  o.feedforward_tolerance = 0.0;
  auto s = std::make_unique<Ilqr<SlungLoadDiscrete>>(m, N, o);
  setup_spiral(*s, tr, p);
  int clamped = 0;
  double total = 0.0;
  for (auto _ : st) {
    st.PauseTiming();
    for (int t = 0; t < N; ++t) s->set_control(t, conv->control(t));
    st.ResumeTiming();
    const Clock::time_point t0 = Clock::now();
    benchmark::DoNotOptimize(s->solve(tr.x));
    total += elapsed_us(t0);
    clamped = s->iteration(0).clamped_inputs;
  }
  st.counters["clamped_inputs"] = clamped;
  set_per_knot(st, total, N);
}
BENCHMARK(BM_IterationBoxQp)->Args({1000, 1})->Args({40000, 0})->Unit(benchmark::kMillisecond);

/// The whole 40 s spiral (40,000 knots, dt = 1 ms) from the trim to convergence, default
/// options, bounds [0, 1200] rad/s.
void BM_Spiral40s(benchmark::State& st) {
  const Params p;
  const Trim tr = hover_trim(p);
  const SlungLoadDiscrete m(p, 1e-3);
  constexpr int N = 40000;
  auto s = std::make_unique<Ilqr<SlungLoadDiscrete>>(m, N);
  setup_spiral(*s, tr, p);
  IlqrStatus status = IlqrStatus::kNotSolved;
  for (auto _ : st) {
    st.PauseTiming();
    s->set_controls(tr.u);
    st.ResumeTiming();
    status = s->solve(tr.x);
  }
  if (status != IlqrStatus::kConverged) st.SkipWithError(to_string(status));
  st.counters["iterations"] = s->stats().iterations;
  st.counters["backward_passes"] = s->stats().backward_passes;
  st.counters["rollouts"] = s->stats().rollouts;
  st.counters["final_cost"] = s->cost();
  st.counters["solver_MB"] = static_cast<double>(s->memory_bytes()) / 1e6;
  st.counters["bytes_per_knot"] = static_cast<double>(Ilqr<SlungLoadDiscrete>::bytes_per_knot() +
                                                      s->cache_bytes_per_knot());
  st.counters["linearizations"] = static_cast<double>(s->stats().linearizations);
  st.counters["peak_rss_MB"] = peak_rss_mb();
}
BENCHMARK(BM_Spiral40s)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
