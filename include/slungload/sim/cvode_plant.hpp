#pragma once
// slungload::sim — the slung-load model xdot = F(x, u) (model.hpp, 26 states, 8 rotor
// speeds) integrated by CVODE (SUNDIALS 6.4) as a plant for closed-loop simulation.
//
// Zero-order hold: advance(u, dt) holds u constant on [t, t + dt]. CVODE is stopped exactly
// at t + dt (CVodeSetStopTime) and, whenever the next interval's input differs from the
// previous one, restarted there (CVodeReInit): xdot jumps at the update, so the multistep
// history of the old interval must not be reused. An unchanged input is integrated on
// without a restart (the vector field is smooth across that update).
//
// After every advance the plant checks, in this order, and reports with the time and detail:
//   non-finite state        -> kNonFiniteState        (index in x)
//   coordinate singularity  -> kSingularConfiguration (index in q: beta_k or theta_k within
//                                                      singular_margin_rad of +-90 deg)
//   rope slack              -> kRopeSlack             (index k of the rope, tension <=
//                                                      min_tension; model.hpp rope_tensions)
// Rope slack inside an interval (check_tension on): the tensions are watched continuously,
// not only at t + dt. CVODE's root finding (CVodeRootInit) carries the two root functions
//   g_k(t) = T_k(x(t), u) - min_tension,   k = 1, 2   (u the held input)
// evaluated once per integrator step; on a decreasing sign change CVODE locates the zero on
// its interpolating polynomial and the integration stops there: advance() returns
// kRopeSlack with t = the root's time (< t + dt), index = the rope, and time()/state() at
// that root. A rope that dips below min_tension and recovers within one interval is thus
// reported, where a check at t + dt alone would miss it. A new input is also checked at the
// interval's start (the tensions jump with u): a command that unloads a rope at once is
// reported at t with nothing integrated. With check_tension off no root function is set.
// Cost: one tension evaluation (about one right-hand side) per CVODE step; the first one
// of an interval reuses the start check's. Measured on the scenario below (callgrind, to be
// independent of the load on the shared cores): 174 M -> 210 M instructions per simulated
// second (+21 %; the root function is 13 % of the total, CVODE's root bookkeeping and the
// start check the rest); steps, right-hand sides and the error are unchanged. The timings in
// the table were taken before root finding was added: scale them by ~1.2.
// A failed advance leaves time()/state() where the integration stopped (for diagnosis) and
// every later advance() returns the same status until reset(). A non-finite input or dt is
// rejected before integrating and leaves the plant unchanged.
//
// No SUNDIALS header is included here: the handles live in the implementation (pimpl), so
// consumers of slungload::sim need SUNDIALS only to link.
//
// Method choice, by measurement (bench/bench_plant.cpp; Release -O3; Debian 12, 2 shared
// cores; command: `build-sim-bench/bench/bench_plant --benchmark_min_time=2
// --benchmark_repetitions=3`, median CPU time; wall time was ~2x higher because other jobs
// shared the cores). Scenario: 1 s of flight from the hover trim, rotor speeds = hover + 5
// rad/s sinusoids updated every 1 ms (1000 restarts), rtol 1e-8, atol 1e-10. Error =
// max_i |x_i(1 s) - x_ref,i(1 s)| against fixed-step RK4 at h = 1e-5 s with the same held
// input (|x|_inf = 1.9; RK4 at 1e-4 s agrees with that reference to 6e-14).
//
//   method, options                  us / sim. s   steps/s   rhs/s    jac/s  etf/s  error
//   kAdamsFixedPoint, hint (default)      23 300      6 011    9 859      0    495   9.6e-7
//   kAdamsFixedPoint, no hint             33 600      6 002   14 510      0    999   5.0e-6
//   kAdamsNewton, hint, autodiff J       123 800      6 193    9 774   1000    495   8.9e-7
//   kAdamsNewton, no hint, autodiff J    132 600      6 002   13 505   1000    999   5.0e-6
//   kAdamsNewton, hint, DQ J             131 300      6 193   35 774   1000    495   8.9e-7
//   kBdfNewton, hint, autodiff J         158 600     10 754   13 930   1000    495   9.3e-6
//   kBdfNewton, no hint, autodiff J      153 600     10 722   17 879   1000    999   1.4e-5
//   kBdfNewton, hint, DQ J               154 500     10 754   39 930   1000    495   9.3e-6
//   (context) RK4, 1 step per update       1 370          -    4 000      -      -   1.8e-12
//   (context) RK4, 10 steps per update    14 200          -   40 000      -      -   6e-14
//
// Reading: every restart puts CVODE back to order 1 with a small first step; it then needs
// ~6 steps per 1 ms interval whatever the method, and CVODE's per-step overhead (~3 us for
// 26 states: N_Vector passes, error weights) dominates the 0.34 us right-hand side. The
// problem is not stiff, so Newton only adds a Jacobian (12 us by autodiff, 26 rhs by
// difference quotients) and several dense LU factorisations per interval; BDF also needs
// more steps than Adams. Hence Adams + fixed point. The first-step hint (update_first_step_
// hint in the .cpp: grow the last restart's first step 2x after a clean interval, halve it
// after a failure) saves CVODE's own estimate (2-4 rhs, and an error-test failure on every
// interval) and cuts the cost by ~30%. The global error is tolerance-proportional (measured
// 4e-5, 5e-6, 1e-6, 1.4e-7, 1.4e-8 for rtol 1e-6 ... 1e-10, atol = rtol/100).
//
// Note for users of the plant: at 1 ms updates this hover-like scenario is integrated far
// more cheaply and accurately by one fixed-step RK4 step per update; the value of this plant
// is independent error control (violent manoeuvres, fast modes, long updates).
#include <memory>
#include <string>

#include <Eigen/Core>

#include "slungload/closed_loop/disturbance.hpp"
#include "slungload/model/model.hpp"
#include "slungload/model/params.hpp"
#include "slungload/model/state.hpp"

namespace slungload::sim {

/// CVODE linear multistep method and nonlinear solver.
enum class Method {
  kAdamsFixedPoint,  ///< Adams-Moulton (orders 1-12), functional iteration: no Jacobian
  kAdamsNewton,      ///< Adams-Moulton, Newton with a dense Jacobian
  kBdfNewton,        ///< BDF (orders 1-5), Newton with a dense Jacobian (stiff problems)
};
const char* to_string(Method m);

struct PlantOptions {
  double rtol = 1e-8;   ///< CVODE relative tolerance, in (0, 1)
  double atol = 1e-10;  ///< CVODE absolute tolerance (all 26 states), > 0
  Method method = Method::kAdamsFixedPoint;  ///< fastest at 1 ms updates (see above)
  long max_steps = 100000;  ///< CVODE steps allowed per advance(), > 0
  /// Distance from beta_k, theta_k = +-90 deg at which the state counts as singular [rad],
  /// in (0, pi/2).
  double singular_margin_rad = kDefaultSingularMarginRad;
  /// Report kRopeSlack when a rope tension falls to min_tension: at the start of an interval
  /// with a new input, inside it (CVODE root finding, the integration stops at the root) or
  /// at its end. Off for pure ODE studies (free fall with the rotors off has zero tension).
  bool check_tension = true;
  /// Tension at or below which a rope counts as slack [N], finite, >= 0. The small positive
  /// default (~2e-7 of a quadrotor's weight) makes free fall, T = 0 up to round-off, slack.
  double min_tension = 1e-6;
  /// Start each restarted interval with a first step adapted from the previous restarts
  /// (2x the last one after a clean interval, half after a failure) instead of CVODE's own
  /// estimate, which costs extra right-hand sides. The first interval after reset() always
  /// uses CVODE's estimate.
  bool first_step_hint = true;
  /// Newton methods only: exact Jacobian by forward-mode autodiff (discrete.hpp
  /// continuous_jacobians) instead of CVODE's difference quotients (26 extra rhs).
  bool analytic_jacobian = true;
  /// Maximum method order; 0 = CVODE's default (12 Adams, 5 BDF). Otherwise 1..12 (Adams)
  /// or 1..5 (BDF).
  int max_order = 0;
  /// Fixed-point only: Anderson acceleration depth (0 = plain functional iteration), >= 0.
  int anderson_depth = 0;
};

enum class PlantStatus {
  kOk,
  kNonFiniteInput,          ///< u or dt (advance) or t0 (reset) is NaN/inf; nothing integrated
  kNonFiniteState,          ///< x0 (reset) or the integrated state is NaN/inf
  kIntegratorFailure,       ///< a SUNDIALS call failed (message: CVODE flag name and reason)
  kRopeSlack,               ///< a rope tension fell to <= min_tension (t: when; index: rope)
  kSingularConfiguration,   ///< beta_k or theta_k within singular_margin_rad of +-90 deg
  kInvalidArgument,         ///< dt <= 0, or advance() before a successful reset()
};
const char* to_string(PlantStatus s);

struct StepReport {
  PlantStatus status = PlantStatus::kOk;
  double t = 0;   ///< time of the event (time reached when the integration stopped)
  int index = -1; ///< offending entry: in x (state), u (input), q (singular), rope k (slack)
  std::string message;  ///< empty when ok
  bool ok() const { return status == PlantStatus::kOk; }
};

/// Owns every SUNDIALS handle (RAII); movable, not copyable. A moved-from plant may only be
/// destroyed or assigned to. Not thread-safe; one plant per thread.
class CvodePlant {
 public:
  /// Throws std::invalid_argument naming the first bad field of `p` (validate()) or `o`,
  /// or std::runtime_error if SUNDIALS cannot set up (message: the call and its flag).
  explicit CvodePlant(const Params& p, const PlantOptions& o = {});
  ~CvodePlant();
  CvodePlant(CvodePlant&&) noexcept;
  CvodePlant& operator=(CvodePlant&&) noexcept;
  CvodePlant(const CvodePlant&) = delete;
  CvodePlant& operator=(const CvodePlant&) = delete;

  /// Sets t = t0, x = x0 and clears a previous failure. Rejects a non-finite t0
  /// (kNonFiniteInput) or x0 (kNonFiniteState, index in x) and a singular x0
  /// (kSingularConfiguration, index in q); the plant then stays unusable until a good reset.
  StepReport reset(double t0, const VectorX& x0);

  /// Integrates [t, t + dt] with u held (zero-order hold). dt > 0.
  StepReport advance(const VectorU& u, double dt);

  double time() const;
  const VectorX& state() const;
  /// Rope tensions [N] (positive = taut) at the current state and the last input given to
  /// advance(); NaN before the first advance after reset().
  Eigen::Vector2d tensions() const;
  const Params& params() const;
  const PlantOptions& options() const;

  /// External forces (wind drag, disturbances: disturbance.hpp) added to the model's
  /// forcing in the right-hand side, the tension checks and tensions(); nullptr (the
  /// default) for none. Not owned: the field must outlive its use by this plant. The
  /// Newton methods' Jacobian does not include the field (it only steers the iteration).
  void set_external_forces(const ExternalForceField* field);
  const ExternalForceField* external_forces() const;

  /// Counters accumulated since construction (CVODE's own counters restart at every
  /// CVodeReInit). rhs_evals counts every right-hand side CVODE requested, including
  /// difference-quotient Jacobians; restarts counts CVodeReInit calls.
  struct Stats {
    long steps = 0;
    long rhs_evals = 0;
    long jac_evals = 0;
    long restarts = 0;
    long error_test_failures = 0;
    long nonlinear_conv_failures = 0;
  };
  Stats stats() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace slungload::sim
