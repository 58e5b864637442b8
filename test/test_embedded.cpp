// The float and static-storage instantiations on the host, and the firmware's closed loop.
//
//  - Float model: the float discrete linearisation against the double one (the float
//    Jacobian is the same closed form evaluated in float: agreement to float round-off).
//  - Static storage: Ilqr with StaticStorage<K> computes bit for bit what DynamicStorage
//    computes (two containers, one algorithm), refuses horizons above K, and its size is its
//    whole workspace (no heap bytes).
//  - Float iLQR: solves the spiral problem to the double solution's cost within float round-off.
//  - The firmware program (embedded/firmware_program.hpp) on the host, float against double:
//    float rms payload error <= 1.2x double's on the spiral, no fallback, no failed replan.
//  - With SLUNGLOAD_FIRMWARE_OUTPUT set (ctest sets it after scripts/embedded.sh ran the
//    firmware under QEMU): the Cortex-M7 float trajectory against the host float run of the
//    same program, and the target's double build against its float build.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <memory>
#include <new>
#include <sstream>
#include <string>
#include <vector>

#include "embedded/firmware_program.hpp"
#include "slungload/model/discrete.hpp"
#include "slungload/model/hover.hpp"
#include "slungload/solvers/ilqr.hpp"
#include "slungload/reference/reference.hpp"
#include "slungload/solvers/storage.hpp"
#include "slungload/control/lqr.hpp"
#include "slungload/control/tracking.hpp"
#include "slungload/control/weights.hpp"
#include "support/heap_guard.hpp"

namespace {
using namespace slungload;

TEST(FloatModel, DiscreteLinearizationMatchesDouble) {
  const Params p;
  const HoverTrim tr = symmetric_hover_trim(p);
  const SlungLoadDiscrete md(p, 0.02);
  const SlungLoadDiscreteF mf(p, 0.02);
  for (int trial = 0; trial < 20; ++trial) {
    // states around the trim: the float rounding of x, u is the only difference
    VectorX x = tr.x + 0.05 * VectorX::Random();
    const VectorU u = tr.u + 20.0 * VectorU::Random();
    const VecX<float> xf = x.cast<float>();
    const VecU<float> uf = u.cast<float>();
    x = xf.cast<double>();
    const VectorU ud = uf.cast<double>();
    VectorX xn;
    MatrixXX A;
    MatrixXU B;
    md.linearize(x, ud, xn, A, B);
    VecX<float> xnf;
    MatXX<float> Af;
    MatXU<float> Bf;
    mf.linearize(xf, uf, xnf, Af, Bf);
    // relative to each row's scale, a few hundred float epsilons (the Jacobian's closed form
    // has a 3x3 solve and products of ~100 terms)
    for (int i = 0; i < kNx; ++i) {
      const double sa = std::max(1.0, A.row(i).cwiseAbs().maxCoeff());
      const double sb = std::max(1e-6, B.row(i).cwiseAbs().maxCoeff());
      EXPECT_LE((Af.row(i).cast<double>() - A.row(i)).cwiseAbs().maxCoeff(), 2e-5 * sa) << i;
      EXPECT_LE((Bf.row(i).cast<double>() - B.row(i)).cwiseAbs().maxCoeff(), 2e-5 * sb) << i;
      EXPECT_NEAR(static_cast<double>(xnf(i)), xn(i), 2e-5 * std::max(1.0, std::abs(xn(i))));
    }
  }
}

/// The spiral problem of the iLQR tests on a short horizon.
template <class Solver>
void setup(Solver& s, const HoverTrim& tr, const Params& p, double dt) {
  using S = typename Solver::Scalar;
  const TrackingWeights w;
  ASSERT_TRUE(s.set_weights(state_weight_matrix(w).cast<S>(), input_weight_matrix(w).cast<S>(),
                            state_weight_matrix(w).cast<S>()));
  ASSERT_TRUE(s.set_input_bounds(VecU<S>::Constant(static_cast<S>(p.rotor_speed_min)),
                                 VecU<S>::Constant(static_cast<S>(p.rotor_speed_max))));
  const SpiralReference spiral;
  ASSERT_TRUE(set_tracking_reference(s, spiral, tr.x, tr.u, 0.0, dt));
  s.set_controls(tr.u.cast<S>());
}

TEST(StaticStorage, SameResultsAsDynamicStorageBitForBit) {
  const Params p;
  const HoverTrim tr = symmetric_hover_trim(p);
  const SlungLoadDiscrete m(p, 0.02);
  constexpr int N = 60;
  IlqrOptions o;
  o.max_iterations = 8;
  auto dyn = std::make_unique<Ilqr<SlungLoadDiscrete>>(m, N, o);
  auto sta = std::make_unique<Ilqr<SlungLoadDiscrete, StaticStorage<N>>>(m, N, o);
  setup(*dyn, tr, p, 0.02);
  setup(*sta, tr, p, 0.02);
  VectorX x0 = tr.x;
  x0(x_pos(qi::kXP)) += 0.1;
  const IlqrStatus s1 = dyn->solve(x0);
  const IlqrStatus s2 = sta->solve(x0);
  EXPECT_EQ(s1, s2);
  EXPECT_EQ(dyn->cost(), sta->cost());
  EXPECT_EQ(dyn->stats().iterations, sta->stats().iterations);
  for (int t = 0; t < N; ++t) {
    ASSERT_EQ(dyn->control(t), sta->control(t)) << t;
    ASSERT_EQ(dyn->gain(t), sta->gain(t)) << t;
  }
  EXPECT_EQ(dyn->state(N), sta->state(N));
  EXPECT_EQ(sta->heap_bytes(), 0u);
  EXPECT_GT(dyn->heap_bytes(), 0u);
  // the static object holds its whole workspace: N knots of the per-knot arrays and the
  // linearisation cache (counted from the element sizes, not from the object's own report)
  const std::size_t per_knot = Ilqr<SlungLoadDiscrete>::bytes_per_knot() +
                               sizeof(SlungLoadDiscrete::LinearizationCache);
  EXPECT_GE(sizeof(*sta), static_cast<std::size_t>(N) * per_knot);
  EXPECT_EQ(sta->cache_bytes_per_knot(), sizeof(SlungLoadDiscrete::LinearizationCache));
}

TEST(StaticStorage, RefusesHorizonsAboveItsCapacity) {
  const Params p;
  const SlungLoadDiscreteF m(p, 0.04);
  auto s = std::make_unique<Ilqr<SlungLoadDiscreteF, StaticStorage<10, false>>>(m, 10);
  EXPECT_EQ(s->horizon(), 10);
  EXPECT_FALSE(s->reserve(11));
  EXPECT_EQ(s->horizon(), 0);
  EXPECT_EQ(s->solve(VecX<float>::Zero()), IlqrStatus::kNotReserved);
  EXPECT_TRUE(s->reserve(7));
  EXPECT_EQ(s->horizon(), 7);
  // without room for the cache the solver relinearises (no cache mode)
  EXPECT_EQ(s->cache_mode(), (Ilqr<SlungLoadDiscreteF, StaticStorage<10, false>>::CacheMode::kNone));
  MpcOptions mo;
  mo.horizon = 11;
  using SmallMpc = Mpc<SlungLoadDiscreteF, std::chrono::steady_clock, StaticStorage<10, false>>;
  auto mpc = std::make_unique<SmallMpc>(m, mo);
  EXPECT_FALSE(mpc->valid());
  mo.horizon = 10;
  auto mpc2 = std::make_unique<SmallMpc>(m, mo);
  EXPECT_TRUE(mpc2->valid());
  // the MPC object holds the plan (x*: 11 states, u*, K: 10 knots) and the solver's arrays
  const std::size_t plan = 11 * sizeof(VecX<float>) + 10 * (sizeof(VecU<float>) +
                                                             sizeof(Eigen::Matrix<float, kNu, kNx>));
  EXPECT_GE(mpc2->workspace_bytes(), plan + 10 * Ilqr<SlungLoadDiscreteF>::bytes_per_knot());
  EXPECT_EQ(mpc2->solver().heap_bytes(), 0u);
}

TEST(FloatIlqr, ReachesTheDoubleSolutionsCost) {
  const Params p;
  const HoverTrim tr = symmetric_hover_trim(p);
  constexpr int N = 100;
  const double dt = 0.02;
  auto d = std::make_unique<Ilqr<SlungLoadDiscrete>>(SlungLoadDiscrete(p, dt), N);
  auto f = std::make_unique<Ilqr<SlungLoadDiscreteF>>(SlungLoadDiscreteF(p, dt), N);
  setup(*d, tr, p, dt);
  setup(*f, tr, p, dt);
  VectorX x0 = tr.x;
  x0(x_pos(qi::kXP)) += 0.1;
  x0(x_pos(qi::kZP)) -= 0.05;
  const IlqrStatus sd = d->solve(x0);
  const IlqrStatus sf = f->solve(x0.cast<float>());
  EXPECT_EQ(sd, IlqrStatus::kConverged);
  // float: converged, or at the iteration limit with a feedforward at float resolution
  EXPECT_TRUE(sf == IlqrStatus::kConverged || sf == IlqrStatus::kIterationLimit) << to_string(sf);
  EXPECT_LE(f->stats().final_feedforward_norm, 1e-3);
  // the float optimum's cost, evaluated in double by rolling its controls out on the double
  // model, is within 1e-3 of the double optimum's (an independent check: the float solver's own
  // cost is in float)
  auto check = std::make_unique<Ilqr<SlungLoadDiscrete>>(SlungLoadDiscrete(p, dt), N);
  setup(*check, tr, p, dt);
  for (int t = 0; t < N; ++t) check->set_control(t, f->control(t).cast<double>());
  const double J = check->rollout(x0);
  EXPECT_LE(J, d->cost() * (1.0 + 1e-3));
  EXPECT_GE(J, d->cost() * (1.0 - 1e-9));  // the double optimum is (locally) optimal
  EXPECT_NEAR(static_cast<double>(f->cost()), d->cost(), 1e-3 * d->cost());
}

TEST(FloatIlqr, OptionsScaleWithTheScalarsEpsilon) {
  const IlqrOptions od = ilqr_options_for<double>();
  const IlqrOptions of = ilqr_options_for<float>();
  EXPECT_EQ(od.cost_tolerance, IlqrOptions{}.cost_tolerance);
  EXPECT_EQ(od.feedforward_tolerance, IlqrOptions{}.feedforward_tolerance);
  const double eps = static_cast<double>(std::numeric_limits<float>::epsilon());
  EXPECT_GE(of.cost_tolerance, 10.0 * eps);
  EXPECT_GE(of.feedforward_tolerance, 10.0 * eps);
  EXPECT_GE(of.box_qp.gradient_tolerance, eps);
}

// ---- the firmware program on the host -------------------------------------------------------

struct Rows {
  std::vector<std::vector<double>> rows;
  void operator()(int /*step*/, const double* row, int n) { rows.emplace_back(row, row + n); }
};

template <typename S>
struct HostRun {
  firmware::FlightResult result[2];
  Rows rows[2];
};

template <typename S>
std::unique_ptr<HostRun<S>> run_host() {
  using P = firmware::Program<S, std::chrono::steady_clock>;
  auto prog = std::make_unique<P>();
  auto run = std::make_unique<HostRun<S>>();
  if (!prog->ok()) return nullptr;
  const auto zero = [] { return 0ull; };
  for (int i = 0; i < 2; ++i)
    run->result[i] = prog->fly(static_cast<firmware::Path>(i), zero, run->rows[i]);
  return run;
}

const std::unique_ptr<HostRun<float>>& host_float_run() {
  static const std::unique_ptr<HostRun<float>> r = run_host<float>();
  return r;
}
const std::unique_ptr<HostRun<double>>& host_double_run() {
  static const std::unique_ptr<HostRun<double>> r = run_host<double>();
  return r;
}
bool host_float_ok() { return host_float_run() != nullptr; }
bool host_double_ok() { return host_double_run() != nullptr; }
const HostRun<float>& host_float() { return *host_float_run(); }
const HostRun<double>& host_double() { return *host_double_run(); }

// StaticStorage (storage.hpp): not even the set-up touches the heap. The firmware program of
// the Cortex-M7 test (the float MPC with its whole workspace inside the object, the float
// plant, the references) is constructed into static memory and flies both references with
// the heap guard (test/support/heap_guard.hpp) armed from before the constructor to after
// the last control step (moved here from test_ilqr_noalloc: one unit instantiates the program).
TEST(NoAlloc, StaticStorageFloatMpcFromSetUpToTheLastStep) {
  using Program = firmware::Program<float, std::chrono::steady_clock>;
  alignas(Program) static unsigned char storage[sizeof(Program)];
  struct Sink {
    long rows = 0;
    void operator()(int, const double*, int) { ++rows; }
  } sink;
  firmware::FlightResult r[2];
  Program* prog = nullptr;
  test_support::HeapGuard guard;
  prog = new (storage) Program();  // placement: no allocation
  const bool ok = prog->ok();
  const auto zero = [] { return 0ull; };
  for (int i = 0; ok && i < 2; ++i) r[i] = prog->fly(static_cast<firmware::Path>(i), zero, sink);
  guard.stop();
  ASSERT_TRUE(ok);
  EXPECT_EQ(guard.calls().total(), 0) << test_support::heap_guard_route();
  EXPECT_EQ(prog->controller().solver().heap_bytes(), 0u);
  for (int i = 0; i < 2; ++i) {
    EXPECT_EQ(r[i].steps, firmware::kSteps);
    EXPECT_GT(r[i].replans, 0);
    EXPECT_FALSE(r[i].diverged);
  }
  EXPECT_EQ(sink.rows, 2L * firmware::kSteps / firmware::kRowEvery);
  prog->~Program();
}



// ---- the firmware's fallback LQR: a double design on the host, stored as float constants ----

TEST(FallbackGain, StoredConstantsAreTheHostDesign) {
  // The DARE needs double (dare.hpp), so the firmware flies the gain of the host's design,
  // stored in test/embedded/fallback_gain.hpp. Designed again here with the same inputs
  // (default Params, the closed-form hover trim, the 1 ms semi-implicit Euler model,
  // TrackingWeights{}), the stored constants must be its float rounding: within 1e-6 of the
  // largest gain entry (float keeps 7 digits). On a mismatch the header to commit is written
  // to the build tree.
  const Params p;
  const HoverTrim tr = symmetric_hover_trim(p);
  const SlungLoadDiscrete model(p, firmware::kControlDt);
  auto dare = std::make_unique<SlungLoadDareSolver>();
  SlungLoadLqr lqr;
  ASSERT_EQ(design_lqr(lqr, model, tr.x, tr.u, TrackingWeights{}, *dare), DareStatus::kOk);
  const Eigen::Matrix<double, kNu, kNx>& K = lqr.gain();
  double worst = 0.0;
  for (int i = 0; i < kNu; ++i)
    for (int j = 0; j < kNx; ++j)
      worst = std::max(worst, std::abs(K(i, j) - static_cast<double>(firmware::kFallbackGain[i][j])));
  const double scale = K.cwiseAbs().maxCoeff();
  if (!(worst <= 1e-6 * scale)) {
    std::ofstream out(SLUNGLOAD_FALLBACK_GAIN_OUT);
    std::ifstream in(SLUNGLOAD_FALLBACK_GAIN_IN);
    std::string line;
    while (std::getline(in, line) && line.rfind("constexpr float", 0) != 0) out << line << "\n";
    out << "constexpr float kFallbackGain[8][26] = {\n";
    char buf[64];
    for (int i = 0; i < kNu; ++i) {
      out << "    {";
      for (int j = 0; j < kNx; ++j) {
        std::snprintf(buf, sizeof buf, "%.9gf", static_cast<double>(static_cast<float>(K(i, j))));
        out << buf << (j + 1 < kNx ? (j % 6 == 5 ? ",\n     " : ", ") : "");
      }
      out << (i + 1 < kNu ? "},\n" : "}};\n");
    }
    out << "\n}  // namespace slungload::firmware\n";
  }
  EXPECT_LE(worst, 1e-6 * scale) << "stored fallback gain differs from the host design; the "
                                    "header to copy to test/embedded/ is " SLUNGLOAD_FALLBACK_GAIN_OUT;
}

TEST(FallbackGain, TheFloatFallbackFliesTheDoubleDesignsCommandsAndHoldsTheHover) {
  // The firmware program's float LQR (stored gain) against the host's double LQR cast to
  // float (cast_design): the same command to float rounding at states along its own hover
  // flight from the firmware's initial offset, which it must fly out (no fallback, taut).
  using P = firmware::Program<float, std::chrono::steady_clock>;
  auto prog = std::make_unique<P>();
  ASSERT_TRUE(prog->ok());
  const Params p;
  const HoverTrim tr = symmetric_hover_trim(p);
  auto dare = std::make_unique<SlungLoadDareSolver>();
  SlungLoadLqr lqr;
  ASSERT_EQ(design_lqr(lqr, SlungLoadDiscrete(p, firmware::kControlDt), tr.x, tr.u,
                       TrackingWeights{}, *dare), DareStatus::kOk);
  Lqr<kNx, kNu, float> cast;
  ASSERT_TRUE(cast_design(lqr, cast));
  VecX<float> x = tr.x.cast<float>();
  for (int i = 0; i < kNx; ++i) x(i) += static_cast<float>(firmware::kInitialOffset[i]);
  VecU<float> u1, u2;
  const VecX<float> xref = tr.x.cast<float>();
  EXPECT_EQ(prog->fallback().control(0.0, x, xref, u1), ControlStatus::kOk);
  EXPECT_EQ(cast.control(0.0, x, xref, u2), ControlStatus::kOk);
  EXPECT_LE((u1 - u2).cwiseAbs().maxCoeff(), 1e-5f * u2.cwiseAbs().maxCoeff());
  unsigned long long ticks = 0;
  const firmware::FlightResult r = prog->fly_fallback([] { return 0ull; }, ticks);
  std::printf("fallback LQR hover: rms %.4f m, max %.4f m, min tension %.3f N\n", r.rms_error_m,
              r.max_error_m, r.min_tension_n);
  EXPECT_FALSE(r.diverged);
  EXPECT_EQ(r.fallback_steps, 0);
  EXPECT_GT(r.min_tension_n, 0.0);
  // the initial offset is 6.2 cm (kInitialOffset): the LQR must bring the error below it
  EXPECT_LT(r.rms_error_m, 0.062);
}

TEST(StaticStorage, KnotArraySwapAndCapacity) {
  KnotArray<int, 4> a, b;
  EXPECT_TRUE(a.assign(3, 7));
  EXPECT_TRUE(b.assign(1, 2));
  EXPECT_FALSE(a.assign(5, 1));  // beyond the capacity: unchanged
  EXPECT_EQ(a.size(), 3u);
  a[1] = 8;
  a[2] = 9;
  a.swap(b);
  ASSERT_EQ(a.size(), 1u);
  ASSERT_EQ(b.size(), 3u);
  EXPECT_EQ(a[0], 2);  // b's old contents
  EXPECT_EQ(b[0], 7);  // a's old contents, the tail included
  EXPECT_EQ(b[1], 8);
  EXPECT_EQ(b[2], 9);
  EXPECT_FALSE(b.resize(5));
  EXPECT_EQ((KnotArray<int, 4>::heap_bytes()), 0u);
}

TEST(StaticStorage, IterationLogHoldsItsCapacity) {
  const Params p;
  const HoverTrim tr = symmetric_hover_trim(p);
  const SlungLoadDiscrete m(p, 0.02);
  IlqrOptions o;
  o.max_iterations = 10;
  auto s = std::make_unique<Ilqr<SlungLoadDiscrete, StaticStorage<20, true, 2>>>(m, 20, o);
  setup(*s, tr, p, 0.02);
  VectorX x0 = tr.x;
  x0(x_pos(qi::kXP)) += 0.2;
  s->solve(x0);
  EXPECT_GT(s->stats().iterations, 2);      // more iterations ran ...
  EXPECT_EQ(s->num_iteration_stats(), 2);   // ... than the log holds
  EXPECT_EQ(s->iteration(1).iteration, 1);
}

/// Control calls before the first plan arrives (the firmware's modelled latency).
constexpr std::int64_t kLatencySteps =
    static_cast<std::int64_t>(firmware::kLatency / firmware::kControlDt + 0.5);

TEST(FirmwareProgram, FloatTracksWithinTheFactorOfDoubleOnTheHost) {
  ASSERT_TRUE(host_float_ok());
  ASSERT_TRUE(host_double_ok());
  const auto& f = host_float();
  const auto& d = host_double();
  for (int i = 0; i < 2; ++i) {
    SCOPED_TRACE(firmware::to_string(static_cast<firmware::Path>(i)));
    EXPECT_FALSE(f.result[i].diverged);
    EXPECT_FALSE(d.result[i].diverged);
    EXPECT_EQ(f.result[i].steps, firmware::kSteps);
    EXPECT_EQ(f.result[i].failed_replans, 0);
    // the first plan arrives after the modelled latency: the fallback LQR flies until then
    EXPECT_EQ(f.result[i].fallback_steps, kLatencySteps);
    EXPECT_GT(f.result[i].min_tension_n, 0.0);  // ropes taut throughout
    EXPECT_LE(f.result[i].rms_error_m, 1.2 * d.result[i].rms_error_m);
  }
  // the spiral's error at the end of the flight: the initial offset (5.8 cm) is flown out
  const auto& last = f.rows[0].rows.back();
  const double e = std::sqrt(std::pow(last[1] - last[4], 2) + std::pow(last[2] - last[5], 2) +
                             std::pow(last[3] - last[6], 2));
  EXPECT_LE(e, 0.01);
}

// ---- the Cortex-M7 run (scripts/embedded.sh's output) ---------------------------------------

struct FirmwareOutput {
  std::map<std::string, double> results;
  std::vector<std::vector<double>> traj[2];
};

bool read_output(const std::string& path, FirmwareOutput& out) {
  std::ifstream in(path);
  if (!in) return false;
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream ls(line);
    std::string tag;
    ls >> tag;
    if (tag == "result") {
      std::string key;
      double v = 0.0;
      if (ls >> key >> v) out.results[key] = v;
    } else if (tag == "traj") {
      std::string path_name;
      ls >> path_name;
      std::vector<double> row;
      double v = 0.0;
      while (ls >> v) row.push_back(v);
      out.traj[path_name == "spiral" ? 0 : 1].push_back(row);
    }
  }
  return true;
}

const char* firmware_dir() { return std::getenv("SLUNGLOAD_FIRMWARE_OUTPUT"); }

TEST(FirmwareOnCortexM7, TrajectoryMatchesTheHostFloatRun) {
  if (firmware_dir() == nullptr) GTEST_SKIP() << "SLUNGLOAD_FIRMWARE_OUTPUT not set";
  FirmwareOutput fw;
  ASSERT_TRUE(read_output(std::string(firmware_dir()) + "/firmware_output.txt", fw));
  ASSERT_TRUE(host_float_ok());
  const auto& host = host_float();
  // Tolerance: the target and the host compute in IEEE single with the same operations; they
  // differ in libm (newlib's sinf/cosf against glibc's, an ulp here and there) and in how the
  // compilers order and contract operations, so the closed loops drift apart by round-off
  // amplified by the dynamics: measured 3.6e-7 m at most on the payload coordinates (both
  // references, 5 s each); the tolerance is 1e-5 m, against a tracking error of cm.
  for (int i = 0; i < 2; ++i) {
    SCOPED_TRACE(firmware::to_string(static_cast<firmware::Path>(i)));
    ASSERT_EQ(fw.traj[i].size(), host.rows[i].rows.size());
    double worst = 0.0;
    for (std::size_t k = 0; k < fw.traj[i].size(); ++k) {
      ASSERT_EQ(fw.traj[i][k].size(), 7u);
      EXPECT_NEAR(fw.traj[i][k][0], host.rows[i].rows[k][0], 1e-9);
      for (int c = 1; c < 7; ++c)
        worst = std::max(worst, std::abs(fw.traj[i][k][static_cast<std::size_t>(c)] -
                                         host.rows[i].rows[k][static_cast<std::size_t>(c)]));
    }
    std::printf("%s: max |target - host| payload/reference coordinate = %.3e m\n",
                firmware::to_string(static_cast<firmware::Path>(i)), worst);
    EXPECT_LE(worst, 1e-5);
    const std::string name = firmware::to_string(static_cast<firmware::Path>(i));
    EXPECT_EQ(fw.results.at(name + ".diverged"), 0.0);
    // the target flies cooperatively (the feedback in SysTick, the replans in main()), the
    // host inline with the same latency: the same plans at the same calls, so the same
    // flight, provided that no plan finished after its start
    EXPECT_EQ(fw.results.at(name + ".late_plans"), 0.0);
    EXPECT_EQ(fw.results.at(name + ".fallback_steps"), static_cast<double>(kLatencySteps));
    EXPECT_EQ(fw.results.at(name + ".failed_replans"), 0.0);
    EXPECT_LE(fw.results.at(name + ".feedback_instructions_max"), 30000.0);  // 50 us at 600 MHz
    EXPECT_NEAR(fw.results.at(name + ".rms_error_m"), host.result[i].rms_error_m,
                1e-3 + 0.05 * host.result[i].rms_error_m);
  }
}

TEST(FirmwareOnCortexM7, FloatWithinTheFactorOfTheTargetsDoubleBuild) {
  if (firmware_dir() == nullptr) GTEST_SKIP() << "SLUNGLOAD_FIRMWARE_OUTPUT not set";
  FirmwareOutput f, d;
  ASSERT_TRUE(read_output(std::string(firmware_dir()) + "/firmware_output.txt", f));
  ASSERT_TRUE(read_output(std::string(firmware_dir()) + "/firmware_double_output.txt", d));
  EXPECT_LE(f.results.at("spiral.rms_error_m"), 1.2 * d.results.at("spiral.rms_error_m"));
  EXPECT_LE(f.results.at("instructions_per_replan_max"), 6e6);
}

}  // namespace
