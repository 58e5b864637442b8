#pragma once
// The time-varying feedback of an optimised plan (the offline iLQR) as a controller of the
// interface in controller.hpp.
//
// A plan is a trajectory (x*_t, u*_t, K_t), t = 0 .. N-1, on a grid of period dt starting at
// t_start, with input bounds [u_min, u_max]. At time t the knot is i = floor((t - t_start)/dt
// + 1e-6) (the knot whose period contains t) and the law is
//   u = clamp(u*_i + K_i (x - x*_i), u_min, u_max)        (the sign convention of controller.hpp)
// with the angles of x - x*_i wrapped to (-pi, pi] (MeasurementCheck::periodic).
// x_ref is not used: the plan already encodes the reference it was optimised for.
//   kOk / kLimited   the law at knot i
//   kFallback        x fails the measurement check (controller.hpp: non-finite, out of its
//                    box, near a singular angle): u = clamp(u*_i) (the plan's open-loop
//                    command; the feedback K_i (x - x*_i) of a rejected x is not used); or t past
//                    the plan's end: the law at the last knot, u*_{N-1} + K_{N-1} (x - x*_{N-1});
//                    or t before its start: the law at knot 0
//   kFailed          not armed (arm() was not called, or refused the plan), or the solver
//                    changed the plan since arm() (its revision()): u = clamp(u_safe)
// arm() refuses a plan whose solve did not end in an accepted status (ilqr_plan_accepted:
// converged, or the iteration limit on an accepted step when accept_iteration_limit, the
// default), so gains from a failed backward pass are never flown. With the default, an
// iteration-limited plan IS flown: pass accept_iteration_limit = false to fly converged
// plans only. The measurement check starts as DefaultMeasurementCheck of the plan's
// model (the slung-load envelope for the slung-load model); the first good measurement after
// a rejected one is flown with the law again (the controller keeps no fault state).
#include <cmath>
#include <cstdint>
#include <limits>

#include "slungload/control/controller.hpp"
#include "slungload/solvers/ilqr.hpp"

namespace slungload {

namespace detail {
/// The model a plan was optimised on (void when the solver is not an Ilqr).
template <class Solver>
struct PlanModelOf {
  using type = void;
};
template <class Model, class Storage, class Clock>
struct PlanModelOf<Ilqr<Model, Storage, Clock>> {
  using type = Model;
};
}  // namespace detail

template <class Solver>
class PlanController {
 public:
  using StateVec = typename Solver::StateVec;
  using InputVec = typename Solver::InputVec;
  using Scalar = typename StateVec::Scalar;
  static constexpr int kStates = StateVec::RowsAtCompileTime;
  using Check = MeasurementCheck<kStates, Scalar>;

  /// u_safe: the command of kFailed (e.g. the trim input), clamped to [u_min, u_max] (the
  /// bounds of kFailed before a plan is armed; arm() replaces them with the plan's). A
  /// non-finite entry of u_safe is replaced by 0 before the clamp (the command is never
  /// non-finite).
  explicit PlanController(const InputVec& u_safe,
                          const InputVec& u_min = InputVec::Constant(
                              -std::numeric_limits<Scalar>::infinity()),
                          const InputVec& u_max = InputVec::Constant(
                              std::numeric_limits<Scalar>::infinity())) noexcept
      : u_safe_(u_safe),
        lo_(u_min),
        hi_(u_max),
        check_(DefaultMeasurementCheck<typename detail::PlanModelOf<Solver>::type, kStates,
                                       Scalar>::make()) {
    for (int i = 0; i < u_safe_.size(); ++i) {
      if (!std::isfinite(u_safe_(i))) u_safe_(i) = Scalar(0);
      if (std::isnan(lo_(i)) || std::isnan(hi_(i)) || lo_(i) > hi_(i)) {  // no usable bound
        lo_(i) = -std::numeric_limits<Scalar>::infinity();
        hi_(i) = std::numeric_limits<Scalar>::infinity();
      }
    }
  }

  /// The envelope control() accepts x in (controller.hpp); false (unchanged) unless valid.
  bool set_measurement_check(const Check& check) noexcept {
    if (!check.valid()) return false;
    check_ = check;
    return true;
  }
  const Check& measurement_check() const noexcept { return check_; }
  /// Why control() would reject x (ok() when it would not).
  template <typename Derived>
  MeasurementVerdict check_measurement(const Eigen::MatrixBase<Derived>& x) const noexcept {
    return check_.check(x);
  }

  /// Flies `plan` (which must outlive this controller) from t_start with knot period dt.
  /// Returns false (and stays disarmed) when the solve's status is not accepted
  /// (ilqr_plan_accepted: converged, or kIterationLimit when accept_iteration_limit; a budget
  /// that ended on a rejected step, kStepRejected, is refused) or dt <= 0. The plan's
  /// revision() is recorded: if the solver changes the plan afterwards (another solve(),
  /// set_control, ...), control() refuses it (kFailed) until arm() is called again.
  bool arm(const Solver& plan, double t_start, double dt, bool accept_iteration_limit = true) noexcept {
    plan_ = nullptr;
    if (!ilqr_plan_accepted(plan.status(), accept_iteration_limit) || !(dt > 0.0) ||
        !std::isfinite(t_start) || plan.horizon() < 1)
      return false;
    plan_ = &plan;
    revision_ = plan.revision();
    lo_ = plan.input_lower_bound();
    hi_ = plan.input_upper_bound();
    t_start_ = t_start;
    dt_ = dt;
    return true;
  }
  /// Armed, and the plan unchanged since arm().
  bool armed() const noexcept { return plan_ != nullptr && plan_->revision() == revision_; }

  ControlStatus control(double t, const StateVec& x, const StateVec& /*x_ref*/,
                        InputVec& u) const noexcept {
    if (!armed()) {  // never armed, refused, or the solver changed the plan since arm()
      u = u_safe_;
      clamp_to_bounds(u, lo_, hi_);
      return ControlStatus::kFailed;
    }
    const Solver& p = *plan_;
    const int N = p.horizon();
    bool outside = false;
    int i = 0;
    const double s = (t - t_start_) / dt_ + 1e-6;
    if (!(s >= 0.0)) {  // before the start, or t non-finite
      outside = true;
    } else if (s >= static_cast<double>(N)) {
      i = N - 1;
      outside = true;
    } else {
      i = static_cast<int>(s);
    }
    if (!check_.check(x).ok()) {  // a rejected measurement: the plan's open loop at knot i
      u = p.control(i);
      clamp_to_bounds(u, p.input_lower_bound(), p.input_upper_bound());
      return ControlStatus::kFallback;
    }
    StateVec e = x - p.state(i);
    check_.wrap_error(e);  // periodic entries (angles) modulo 2 pi (controller.hpp)
    u = p.control(i);
    u.noalias() += p.gain(i) * e;
    if (!u.allFinite()) {
      u = p.control(i);
      clamp_to_bounds(u, p.input_lower_bound(), p.input_upper_bound());
      return ControlStatus::kFallback;
    }
    const bool limited = clamp_to_bounds(u, p.input_lower_bound(), p.input_upper_bound());
    if (outside) return ControlStatus::kFallback;
    return limited ? ControlStatus::kLimited : ControlStatus::kOk;
  }

 private:
  const Solver* plan_ = nullptr;
  std::uint64_t revision_ = 0;  ///< the plan's revision() at arm()
  InputVec u_safe_;
  InputVec lo_, hi_;            ///< bounds of the kFailed command (the plan's once armed)
  Check check_;
  double t_start_ = 0.0;
  double dt_ = 1.0;
};

}  // namespace slungload
