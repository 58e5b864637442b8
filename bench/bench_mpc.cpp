// One MPC replan (mpc.hpp): 100 knots of 10 ms, one real-time iteration (linearisation of
// the horizon, backward pass with the box QP, forward pass / line search, plan copy), measured
// inside a closed loop so every replan starts from a shifted warm start at a real state.
//
// Scenario: the default spiral from the hover trim; the plant is the discrete model at 1 ms
// (DiscretePlant), the MPC is called every 1 ms and replans every 10 ms. One benchmark
// iteration = one replan period (10 control calls and 10 plant steps); the time reported
// (manual time) is the replan call alone. Counters: replan median / p99 / max [us] over the
// run, iterations per replan, the MPC's whole workspace and the solver's bytes per knot.
// Target (issue 8): median <= 1 ms, p99 <= 1.5 ms on one core.
// BM_MpcReplanConstrained: the same with the rope-tension floor of [constraints] (0.4 N,
// slung_load_constraints.hpp; issue 20's target: <= 1.3x the unconstrained replan). Both
// without the cold start (MpcOptions::cold_start_iterations = 0): every replan measured is
// one real-time iteration.
// BM_MpcFeedback / BM_MpcFeedbackBesideReplanner*: the control call of the split MPC
// (kExternal) alone, without and with the replanner running on the other core (issue 19's
// targets: p99 <= 5 us, max <= 50 us beside it); BM_MpcFeedbackBesideComputeOnly, the control
// experiment: a neighbour that shares no data. Counters: the call's median / p99 / max, the
// median of the calls that took a new plan (handover) and the p99 of the others (steady), and
// a fixed reference compute timed in the same periods (reference_us_*: the machine's own noise).
#include <benchmark/benchmark.h>
#include <pthread.h>
#include <sched.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <memory>
#include <thread>
#include <vector>

#include "slungload/solvers/dare.hpp"
#include "slungload/closed_loop/discrete_plant.hpp"
#include "slungload/model/hover.hpp"
#include "slungload/control/lqr.hpp"
#include "slungload/control/mpc.hpp"
#include "slungload/control/knot_worker.hpp"
#include "slungload/control/mpc_thread.hpp"
#include "slungload/solvers/slung_load_constraints.hpp"
#include "slungload/reference/reference.hpp"
#include "slungload/control/weights.hpp"

namespace {
using namespace slungload;
using Clock = std::chrono::steady_clock;

/// The scenario of every benchmark here: the hover trim, the plant at 1 ms, knots of 10 ms,
/// the default spiral.
struct Scenario {
  Params p;
  HoverTrim tr = symmetric_hover_trim(p);
  SlungLoadDiscrete plant_model{p, 1e-3};
  SlungLoadDiscrete knot_model{p, 0.01};
  SpiralReference spiral;
};

/// The MPC of options o (horizon st.range(0), no cold start) on the scenario: the stage
/// weights, the DARE terminal weight at the knot period, the rotor bounds, the spiral from
/// the trim. nullptr, the benchmark skipped, when the DARE fails.
std::unique_ptr<Mpc<SlungLoadDiscrete>> make_mpc(benchmark::State& st, const Scenario& sc,
                                                 MpcOptions o) {
  auto dare = std::make_unique<SlungLoadDareSolver>();
  SlungLoadLqr knot_lqr;
  if (design_lqr(knot_lqr, sc.knot_model, sc.tr.x, sc.tr.u, TrackingWeights{}, *dare) !=
      DareStatus::kOk) {
    st.SkipWithError("DARE failed");
    return nullptr;
  }
  MatrixXX Qf = knot_lqr.dare().P;
  Qf = (0.5 * (Qf + Qf.transpose())).eval();
  o.horizon = static_cast<int>(st.range(0));
  o.cold_start_iterations = 0;
  auto mpc = std::make_unique<Mpc<SlungLoadDiscrete>>(sc.knot_model, o);
  const TrackingWeights w;
  mpc->set_weights(state_weight_matrix(w), input_weight_matrix(w), Qf);
  mpc->set_input_bounds(VectorU::Constant(sc.p.rotor_speed_min),
                        VectorU::Constant(sc.p.rotor_speed_max));
  mpc->set_reference(sc.spiral, sc.tr.x, sc.tr.u);
  return mpc;
}

/// The f-quantile of sorted values (0 when empty).
double sorted_quantile(const std::vector<double>& v, double f) {
  return v.empty() ? 0.0 : v[static_cast<std::size_t>(f * static_cast<double>(v.size() - 1))];
}

void replan_benchmark(benchmark::State& st, bool constrained, bool two_threads = false) {
  const Scenario sc;
  auto mpc = make_mpc(st, sc, MpcOptions{});
  if (!mpc) return;
  // two_threads: the knots' linearisation shared with a KnotWorker thread (the replan's
  // results are bit for bit those of one thread: test_mpc_threads)
  std::unique_ptr<KnotWorker> worker;
  if (two_threads) {
    cpu_set_t cpus;
    if (sched_getaffinity(0, sizeof cpus, &cpus) != 0 || CPU_COUNT(&cpus) < 2) {
      st.SkipWithError("needs two cores: run bench_mpc --benchmark_filter=TwoThreads without taskset");
      return;
    }
    worker = std::make_unique<KnotWorker>();
    mpc->solver().set_parallel_for(worker->parallel_for());
  }
  if (constrained && !add_slung_load_constraints(mpc->solver(), SlungLoadConstraintSpec{})) {
    st.SkipWithError("constraints refused");
    return;
  }
  DiscretePlant<SlungLoadDiscrete> plant(sc.plant_model);
  plant.reset(0.0, sc.tr.x);
  std::vector<double> times;
  times.reserve(static_cast<std::size_t>(st.max_iterations));
  VectorU u;
  VectorX x_ref = sc.tr.x;
  long step = 0;
  for (auto _ : st) {
    for (int c = 0; c < 10; ++c, ++step) {
      const double t = static_cast<double>(step) * 1e-3;
      const long replans = mpc->stats().replans;
      const Clock::time_point t0 = Clock::now();
      const ControlStatus s = mpc->control(t, plant.state(), x_ref, u);
      const double dt = std::chrono::duration<double>(Clock::now() - t0).count();
      if (mpc->stats().replans != replans) {
        st.SetIterationTime(dt);
        times.push_back(dt * 1e6);
      }
      if (s == ControlStatus::kFailed || !plant.advance(u, 1e-3).ok()) {
        st.SkipWithError("closed loop failed");
        return;
      }
    }
  }
  std::sort(times.begin(), times.end());
  const auto q = [&](double f) { return sorted_quantile(times, f); };
  st.counters["replan_us_median"] = q(0.5);
  st.counters["replan_us_p99"] = q(0.99);
  st.counters["replan_us_max"] = times.empty() ? 0.0 : times.back();
  st.counters["iterations_per_replan"] =
      static_cast<double>(mpc->stats().iterations_total) / static_cast<double>(mpc->stats().replans);
  st.counters["failed_replans"] = static_cast<double>(mpc->stats().failed_replans);
  st.counters["workspace_bytes"] = static_cast<double>(mpc->workspace_bytes());
  st.counters["bytes_per_knot"] =
      static_cast<double>(Ilqr<SlungLoadDiscrete>::bytes_per_knot() + mpc->solver().cache_bytes_per_knot());
  if (worker) {
    st.counters["worker_chunks"] = static_cast<double>(worker->worker_chunks());
    mpc->solver().set_parallel_for(ParallelFor{});
  }
}
void BM_MpcReplan(benchmark::State& st) { replan_benchmark(st, false); }
/// The same replan with the linearisation on two threads (section 3 of issue 21), and the
/// one-thread replan again right after it in the same process, for a side-by-side pair.
void BM_MpcReplanTwoThreads(benchmark::State& st) { replan_benchmark(st, false, true); }
void BM_MpcReplanOneThreadBeside(benchmark::State& st) { replan_benchmark(st, false, false); }
void BM_MpcReplanConstrained(benchmark::State& st) { replan_benchmark(st, true); }
/// The feedback alone (issue 19): kExternal, one benchmark iteration = one control call, the
/// time reported its own. beside = false: the replans run in this thread between the calls
/// (replan_once after each request, untimed: the cost of the call without contention);
/// beside = true: on their own thread (MpcReplanThread) while the calls are paced at 1 kHz
/// against the clock (the flight stack's case: two cores, the replanner busy beside).
void feedback_benchmark(benchmark::State& st, bool beside, bool observer = true,
                        bool paced = false, bool spin = false, bool pin = false) {
  const Scenario sc;
  MpcOptions o;
  o.execution = MpcExecution::kExternal;
  o.estimate_disturbance = observer;
  auto mpc = make_mpc(st, sc, o);
  if (!mpc) return;
  DiscretePlant<SlungLoadDiscrete> plant(sc.plant_model);
  plant.reset(0.0, sc.tr.x);
  std::vector<double> times, handover, steady;  // every call; those that took a new plan; the rest
  std::vector<double> reference;               // the fixed reference compute of each period
  std::vector<double> ref_k(kNu * kNx, 0.01), ref_x(kNx, 1.0), ref_u(kNu, 0.0);
  times.reserve(static_cast<std::size_t>(st.max_iterations));
  reference.reserve(static_cast<std::size_t>(st.max_iterations));
  handover.reserve(static_cast<std::size_t>(st.max_iterations));
  steady.reserve(static_cast<std::size_t>(st.max_iterations));
  VectorU u;
  VectorX x_ref = sc.tr.x;
  long step = 0;
  MpcReplanThread<Mpc<SlungLoadDiscrete>> replanner(*mpc);
  cpu_set_t cpus;
  if (beside && (sched_getaffinity(0, sizeof cpus, &cpus) != 0 || CPU_COUNT(&cpus) < 2)) {
    // scripts/bench.sh pins every suite to one core: the replanner would share it
    st.SkipWithError("needs two cores: run bench_mpc --benchmark_filter=Beside without taskset");
    return;
  }
  // a flight stack's placement: the feedback on one core, the replanner on the other (the
  // scheduler otherwise moves them, and a moved feedback starts on cold caches); the feedback
  // at a real-time priority when the process may take one (root, CAP_SYS_NICE)
  cpu_set_t saved;
  CPU_ZERO(&saved);
  bool pinned = false, realtime = false;
  int saved_policy = 0;
  sched_param saved_param{};
  int second = 0;  // the replanner's core when pinned
  if (beside && pin) {
    int first = 0;
    while (first < CPU_SETSIZE && !CPU_ISSET(first, &cpus)) ++first;
    second = first + 1;
    while (second < CPU_SETSIZE && !CPU_ISSET(second, &cpus)) ++second;
    pthread_getaffinity_np(pthread_self(), sizeof saved, &saved);
    cpu_set_t one;
    CPU_ZERO(&one);
    CPU_SET(first, &one);
    pinned = pthread_setaffinity_np(pthread_self(), sizeof one, &one) == 0;
    pthread_getschedparam(pthread_self(), &saved_policy, &saved_param);
    sched_param rt{};
    rt.sched_priority = sched_get_priority_max(SCHED_FIFO) - 1;
    realtime = pthread_setschedparam(pthread_self(), SCHED_FIFO, &rt) == 0;
  }
  const auto unpin = [&] {  // this thread's placement and priority as they were
    if (!(beside && pin)) return;
    pthread_setschedparam(pthread_self(), saved_policy, &saved_param);
    pthread_setaffinity_np(pthread_self(), sizeof saved, &saved);
  };
  if (beside && !replanner.start()) {
    unpin();
    st.SkipWithError("no replanner thread");
    return;
  }
  if (beside && pin) {
    cpu_set_t one;
    CPU_ZERO(&one);
    CPU_SET(second, &one);
    pinned = pinned && pthread_setaffinity_np(replanner.native_handle(), sizeof one, &one) == 0;
  }
  const Clock::time_point start = Clock::now();
  for (auto _ : st) {
    const double t = static_cast<double>(step) * 1e-3;
    if (beside || paced) {
      const Clock::time_point next = start + std::chrono::microseconds(1000 * step);
      if (spin) {
        while (Clock::now() < next) {
        }
      } else {
        std::this_thread::sleep_until(next);
      }
    }
    const long plans_before = mpc->stats().plans_received;
    const Clock::time_point t0 = Clock::now();
    const ControlStatus s = mpc->control(t, plant.state(), x_ref, u);
    const double dt = std::chrono::duration<double>(Clock::now() - t0).count();
    st.SetIterationTime(dt);
    times.push_back(dt * 1e6);
    (mpc->stats().plans_received != plans_before ? handover : steady).push_back(dt * 1e6);
    // the platform's own noise in the same period: a fixed compute of about the call's median
    // (an 8x26 gain times a state, 10 times), timed the same way; when its p99 or max is
    // large the machine (here a VM) stalled the thread, not the MPC
    const Clock::time_point r0 = Clock::now();
    for (int r = 0; r < 10; ++r) {
      for (int i = 0; i < kNu; ++i) {
        double a = 0.0;
        for (int j = 0; j < kNx; ++j) a += ref_k[i * kNx + j] * ref_x[j];
        ref_u[i] = a;
      }
      ref_x[0] += 1e-12 * ref_u[0];
      benchmark::DoNotOptimize(ref_u);
    }
    reference.push_back(std::chrono::duration<double>(Clock::now() - r0).count() * 1e6);
    if (!beside) mpc->replan_once();
    ++step;
    if (s == ControlStatus::kFailed || !plant.advance(u, 1e-3).ok()) {
      st.SkipWithError("closed loop failed");
      return;
    }
  }
  replanner.stop();
  unpin();
  std::sort(times.begin(), times.end());
  const auto q = [&](double f) { return sorted_quantile(times, f); };
  st.counters["feedback_us_median"] = q(0.5);
  st.counters["feedback_us_p99"] = q(0.99);
  st.counters["feedback_us_max"] = times.empty() ? 0.0 : times.back();
  std::sort(handover.begin(), handover.end());
  std::sort(steady.begin(), steady.end());
  st.counters["handover_us_median"] = sorted_quantile(handover, 0.5);
  st.counters["steady_us_p99"] = sorted_quantile(steady, 0.99);
  st.counters["steady_us_median"] = sorted_quantile(steady, 0.5);
  std::sort(reference.begin(), reference.end());
  st.counters["reference_us_median"] = sorted_quantile(reference, 0.5);
  st.counters["reference_us_p99"] = sorted_quantile(reference, 0.99);
  st.counters["reference_us_max"] = reference.empty() ? 0.0 : reference.back();
  benchmark::DoNotOptimize(ref_x.data());
  st.counters["plans_received"] = static_cast<double>(mpc->stats().plans_received);
  st.counters["late_plans"] = static_cast<double>(mpc->stats().late_plans);
  if (beside) {
    st.counters["pinned"] = pinned ? 1.0 : 0.0;
    st.counters["realtime"] = realtime ? 1.0 : 0.0;
  }
}
void BM_MpcFeedback(benchmark::State& st) { feedback_benchmark(st, false); }
void BM_MpcFeedbackBesideReplanner(benchmark::State& st) { feedback_benchmark(st, true); }
/// Beside the replanner, the wait for the next period a busy loop instead of a sleep (a
/// flight stack's control core that never idles): the caches and the core stay warm.
void BM_MpcFeedbackBesideReplannerSpinning(benchmark::State& st) {
  feedback_benchmark(st, true, true, false, true);
}
/// Spinning beside the replanner, each thread pinned to its own core and the feedback's thread
/// at SCHED_FIFO when allowed (counters pinned, realtime): a flight stack's set-up on Linux.
void BM_MpcFeedbackBesideReplannerPinned(benchmark::State& st) {
  feedback_benchmark(st, true, true, false, true, true);
}
/// Paced at 1 kHz like BM_MpcFeedbackBesideReplanner, the replans in this thread after the
/// calls (untimed): what the sleep between calls costs the call without a second thread.
void BM_MpcFeedbackPaced(benchmark::State& st) { feedback_benchmark(st, false, true, true); }
/// The same call without the disturbance observer's log (estimate_disturbance = false; the
/// observer itself runs on the replanner's side): the log's share of the feedback's cost.
void BM_MpcFeedbackNoObserver(benchmark::State& st) { feedback_benchmark(st, false, false); }
// 4000 calls = the first 4 s of the spiral
BENCHMARK(BM_MpcFeedback)->Arg(100)->Iterations(4000)->UseManualTime()->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_MpcFeedbackNoObserver)->Arg(100)->Iterations(4000)->UseManualTime()->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_MpcFeedbackPaced)->Arg(100)->Iterations(4000)->UseManualTime()->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_MpcFeedbackBesideReplannerSpinning)->Arg(100)->Iterations(4000)->UseManualTime()->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_MpcFeedbackBesideReplannerPinned)->Arg(100)->Iterations(4000)->UseManualTime()->Unit(benchmark::kMicrosecond);
/// The control experiment for the two above: the replans in this thread between the calls
/// (untimed, as BM_MpcFeedback), the calls paced by a busy loop, and on the other core a thread
/// that shares no data with the MPC and only multiplies 26x26 matrices in its own L1 cache.
/// What this costs the call is the machine's (two vCPUs sharing a core's resources), not the
/// exchange's.
void BM_MpcFeedbackBesideComputeOnly(benchmark::State& st) {
  std::atomic<bool> stop{false};
  std::thread neighbour([&] {
    Eigen::Matrix<double, 26, 26> a = Eigen::Matrix<double, 26, 26>::Constant(0.01), b = a;
    while (!stop.load(std::memory_order_relaxed)) {
      for (int i = 0; i < 1000; ++i) b = (a * b).eval() + a;
      benchmark::DoNotOptimize(b(0, 0));
    }
  });
  feedback_benchmark(st, false, true, true, true);
  stop.store(true);
  neighbour.join();
}
BENCHMARK(BM_MpcFeedbackBesideComputeOnly)->Arg(100)->Iterations(4000)->UseManualTime()->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_MpcFeedbackBesideReplanner)->Arg(100)->Iterations(4000)->UseManualTime()->Unit(benchmark::kMicrosecond);
// 400 replans = the first 4 s of the spiral
BENCHMARK(BM_MpcReplanConstrained)->Arg(100)->Iterations(400)->UseManualTime()->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_MpcReplan)->Arg(100)->Iterations(400)->UseManualTime()->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_MpcReplanTwoThreads)->Arg(100)->Iterations(400)->UseManualTime()->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_MpcReplanOneThreadBeside)->Arg(100)->Iterations(400)->UseManualTime()->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
