#pragma once
// Infinite-horizon discrete LQR about a trim (x_trim, u_trim).
//
//   design:   (A, B) = d step / d (x, u) at the trim, through the linearisation contract
//             model.linearize(x_trim, u_trim, x_next, A, B)            (discrete.hpp)
//             P, K from the DARE with weights Q (N x N, PSD), R (M x M, PD)   (dare.hpp)
//   control:  u = sat(u_trim + K (x - x_ref)),  sat = clamp to [u_min, u_max] per input,
//             the angles of x - x_ref wrapped to (-pi, pi] (MeasurementCheck::periodic),
//             K = -K_dare (the sign convention of controller.hpp: u = u_ref + K (x - x_ref))
//   faults:   x outside the measurement check (controller.hpp: non-finite, out of the box,
//             near a singular angle), a non-finite x_ref or a non-finite law: kFallback with
//             u = sat(u_trim) (hold the trim); the next good measurement is flown normally.
//             design(model, ...) installs DefaultMeasurementCheck<Model> (the slung-load
//             envelope for the slung-load model) unless set_measurement_check was called.
//
// The stage cost is 1/2 e^T Q e + 1/2 du^T R du with e = x - x_ref, du = u - u_trim, as in
// weights.hpp. control() is noexcept and allocation-free; design() needs a DareSolver, whose
// workspace (~190 kB for the slung load) is created once at set-up and may be shared by
// several controllers.
#include <cmath>
#include <limits>

#include "slungload/control/controller.hpp"
#include "slungload/solvers/dare.hpp"
#include "slungload/model/discrete.hpp"
#include "slungload/control/weights.hpp"

namespace slungload {

template <int N, int M, typename S = double>
class Lqr {
 public:
  using StateVec = Eigen::Matrix<S, N, 1>;
  using InputVec = Eigen::Matrix<S, M, 1>;
  using StateMat = Eigen::Matrix<S, N, N>;
  using InputMat = Eigen::Matrix<S, N, M>;
  using InputWeight = Eigen::Matrix<S, M, M>;
  using Gain = Eigen::Matrix<S, M, N>;
  using Solver = DareSolver<N, M, S>;

  Lqr() noexcept {
    K_.setZero();
    x_trim_.setZero();
    u_trim_.setZero();
    u_min_.setConstant(-std::numeric_limits<S>::infinity());
    u_max_.setConstant(std::numeric_limits<S>::infinity());
    A_.setZero();
    B_.setZero();
    x_next_.setZero();
  }

  /// Designs K from the model's discrete linearisation at the trim. On failure the previous
  /// design (if any) stays in force and the status says why. Unless set_measurement_check()
  /// was called, the measurement check becomes the model's default (controller.hpp).
  template <class Model>
  DareStatus design(const Model& model, const StateVec& x_trim, const InputVec& u_trim,
                    const StateMat& Q, const InputWeight& R, Solver& solver) noexcept {
    if (!check_given_) check_ = DefaultMeasurementCheck<Model, N, S>::make();
    model.linearize(x_trim, u_trim, x_next_, A_, B_);
    trim_defect_ = (x_next_ - x_trim).template lpNorm<Eigen::Infinity>();
    return design_from_linearization(A_, B_, x_trim, u_trim, Q, R, solver);
  }

  /// Designs K from a given discrete pair (A, B) about (x_trim, u_trim).
  DareStatus design_from_linearization(const StateMat& A, const InputMat& B,
                                       const StateVec& x_trim, const InputVec& u_trim,
                                       const StateMat& Q, const InputWeight& R,
                                       Solver& solver) noexcept {
    if (&A != &A_) A_ = A;
    if (&B != &B_) B_ = B;
    if (!x_trim.allFinite() || !u_trim.allFinite()) {
      status_ = DareStatus::kNonFinite;
      return status_;
    }
    status_ = solver.solve(A_, B_, Q, R, dare_);
    if (status_ == DareStatus::kOk) {
      K_ = -dare_.K;
      x_trim_ = x_trim;
      u_trim_ = u_trim;
      designed_ = true;
    }
    return status_;
  }

  /// Installs a gain designed elsewhere (u = u_trim + K (x - x_ref), controller.hpp's sign):
  /// a float controller flies the gain of a double design (the DARE needs double: dare.hpp),
  /// e.g. computed on the host and stored in the firmware as constants. false (the design in
  /// force unchanged) unless K, x_trim, u_trim are finite.
  bool set_design(const Gain& K, const StateVec& x_trim, const InputVec& u_trim) noexcept {
    if (!K.allFinite() || !x_trim.allFinite() || !u_trim.allFinite()) return false;
    K_ = K;
    x_trim_ = x_trim;
    u_trim_ = u_trim;
    status_ = DareStatus::kOk;
    designed_ = true;
    return true;
  }

  /// Per-input bounds for control(); false (bounds unchanged) unless u_min <= u_max, no NaN.
  bool set_input_bounds(const InputVec& u_min, const InputVec& u_max) noexcept {
    for (int i = 0; i < M; ++i)
      if (std::isnan(u_min(i)) || std::isnan(u_max(i)) || u_min(i) > u_max(i)) return false;
    u_min_ = u_min;
    u_max_ = u_max;
    return true;
  }

  /// The envelope control() accepts x in (controller.hpp); false (unchanged) unless
  /// check.valid(). Kept by later design() calls.
  bool set_measurement_check(const MeasurementCheck<N, S>& check) noexcept {
    if (!check.valid()) return false;
    check_ = check;
    check_given_ = true;
    return true;
  }
  const MeasurementCheck<N, S>& measurement_check() const noexcept { return check_; }
  /// Why control() would reject x (ok() when it would not): for the caller's report.
  template <typename Derived>
  MeasurementVerdict check_measurement(const Eigen::MatrixBase<Derived>& x) const noexcept {
    return check_.check(x);
  }

  /// The controller interface (controller.hpp): u = clamp(u_trim + K (x - x_ref)).
  ///   kOk / kLimited: the gain law (kLimited: an input was clamped);
  ///   kFallback: x fails the measurement check (non-finite, out of range, near a singular
  ///              angle: check_measurement(x) says which), x_ref has a non-finite entry, or
  ///              the law overflowed: u = clamp(u_trim) (hold the trim);
  ///   kFailed: no successful design yet, u = clamp(u_trim) (zero before any trim is known).
  /// t is unused (the law is time-invariant).
  ControlStatus control(double /*t*/, const StateVec& x, const StateVec& x_ref,
                        InputVec& u) const noexcept {
    return control(x, x_ref, u);
  }
  ControlStatus control(const StateVec& x, const StateVec& x_ref, InputVec& u) const noexcept {
    if (!designed_) {
      u = u_trim_;
      clamp_to_bounds(u, u_min_, u_max_);
      return ControlStatus::kFailed;
    }
    // A measurement the check rejects is not used at all: the linear law about the trim says
    // nothing true there (and a NaN would propagate into u).
    if (!check_.check(x).ok() || !x_ref.allFinite()) {
      u = u_trim_;
      clamp_to_bounds(u, u_min_, u_max_);
      return ControlStatus::kFallback;
    }
    StateVec e = x - x_ref;
    check_.wrap_error(e);  // periodic entries (angles) modulo 2 pi (controller.hpp)
    u = u_trim_;
    u.noalias() += K_ * e;
    if (!u.allFinite()) {  // overflow of a huge but finite error
      u = u_trim_;
      clamp_to_bounds(u, u_min_, u_max_);
      return ControlStatus::kFallback;
    }
    return clamp_to_bounds(u, u_min_, u_max_) ? ControlStatus::kLimited : ControlStatus::kOk;
  }

  bool designed() const noexcept { return designed_; }
  DareStatus status() const noexcept { return status_; }  ///< of the last design()
  const Gain& gain() const noexcept { return K_; }  ///< u = u_trim + K (x - x_ref), K = -K_dare
  const StateVec& x_trim() const noexcept { return x_trim_; }
  const InputVec& u_trim() const noexcept { return u_trim_; }
  const InputVec& u_min() const noexcept { return u_min_; }
  const InputVec& u_max() const noexcept { return u_max_; }
  const StateMat& A() const noexcept { return A_; }  ///< last linearisation
  const InputMat& B() const noexcept { return B_; }
  /// |step(x_trim, u_trim) - x_trim|_inf of the last design(): 0 at an exact equilibrium.
  S trim_defect() const noexcept { return trim_defect_; }
  /// DARE solution, iterations and residual of the last design().
  const DareResult<N, M, S>& dare() const noexcept { return dare_; }

 private:
  Gain K_;
  StateVec x_trim_;
  InputVec u_trim_, u_min_, u_max_;
  StateMat A_;
  InputMat B_;
  StateVec x_next_;
  DareResult<N, M, S> dare_;
  S trim_defect_ = S(0);
  DareStatus status_ = DareStatus::kNoConvergence;
  bool designed_ = false;
  MeasurementCheck<N, S> check_;  ///< finite-only until design() or set_measurement_check()
  bool check_given_ = false;
};

/// dst (scalar T, e.g. float) flies src's design (scalar S, e.g. double): gain, trim, bounds and
/// measurement check cast to T. false (dst unchanged) when src has no design.
template <int N, int M, typename T, typename S>
inline bool cast_design(const Lqr<N, M, S>& src, Lqr<N, M, T>& dst) noexcept {
  if (!src.designed()) return false;
  const MeasurementCheck<N, S>& c = src.measurement_check();
  MeasurementCheck<N, T> ct;
  ct.lower = c.lower.template cast<T>();
  ct.upper = c.upper.template cast<T>();
  for (int j = 0; j < MeasurementCheck<N, S>::kMaxSingularAngles; ++j)
    ct.singular_angle[j] = c.singular_angle[j];
  ct.num_singular_angles = c.num_singular_angles;
  ct.singular_margin_rad = c.singular_margin_rad;
  for (int j = 0; j < MeasurementCheck<N, S>::kMaxPeriodic; ++j) ct.periodic[j] = c.periodic[j];
  ct.num_periodic = c.num_periodic;
  if (!dst.set_design(src.gain().template cast<T>(), src.x_trim().template cast<T>(),
                      src.u_trim().template cast<T>()))
    return false;
  dst.set_input_bounds(src.u_min().template cast<T>(), src.u_max().template cast<T>());
  dst.set_measurement_check(ct);
  return true;
}

// ---- the slung load -----------------------------------------------------------------------
using SlungLoadLqr = Lqr<kNx, kNu, double>;
using SlungLoadDareSolver = DareSolver<kNx, kNu, double>;

/// Slung-load LQR with weight matrices; rotor bounds from model.params(). (Templates on the
/// scalar, deduced: a non-template inline function would be compiled, with the whole DARE it
/// instantiates, in every translation unit that includes this header.)
template <typename S>
inline DareStatus design_lqr(Lqr<kNx, kNu, S>& lqr, const BasicSlungLoadDiscrete<S>& model,
                             const VecX<S>& x_trim, const VecU<S>& u_trim, const MatXX<S>& Q,
                             const Eigen::Matrix<S, kNu, kNu>& R,
                             DareSolver<kNx, kNu, S>& solver) noexcept {
  const Params& p = model.params();
  lqr.set_input_bounds(VecU<S>::Constant(static_cast<S>(p.rotor_speed_min)),
                       VecU<S>::Constant(static_cast<S>(p.rotor_speed_max)));
  return lqr.design(model, x_trim, u_trim, Q, R, solver);
}

/// Slung-load LQR with TrackingWeights (Q = state_weight_matrix, R = input_weight_matrix).
template <typename S>
inline DareStatus design_lqr(Lqr<kNx, kNu, S>& lqr, const BasicSlungLoadDiscrete<S>& model,
                             const VecX<S>& x_trim, const VecU<S>& u_trim,
                             const TrackingWeights& w, DareSolver<kNx, kNu, S>& solver) noexcept {
  if (invalid_weight(w) != nullptr) return DareStatus::kInvalidWeights;
  const MatXX<S> Q = state_weight_matrix(w).template cast<S>();
  const Eigen::Matrix<S, kNu, kNu> R = input_weight_matrix(w).template cast<S>();
  return design_lqr<S>(lqr, model, x_trim, u_trim, Q, R, solver);
}

}  // namespace slungload
