#pragma once
// The recommended slung-load MPC in one call: the MPC of the README (spiral_sim, the
// campaign) with its fallback LQR, from the parameters, the trim, the reference and a small
// options struct, with a status naming what failed.
//
//   MpcSetupStatus status;
//   auto c = make_slung_load_mpc(params, x_trim, u_trim, reference, MpcSetupOptions{}, status);
//   if (status != MpcSetupStatus::kOk) { report to_string(status); }
//   ... every control period:  c->mpc().control(t, x, x_ref, u);
//
// What it sets up (each step's failure is its status):
//   knot model   BasicSlungLoadDiscrete<double>(params, knot_dt, discretisation)
//   weights      Q = state_weight_matrix(weights) with the payload position weight replaced
//                by payload_position_weight (the MPC's own: README "Robustness"),
//                R = input_weight_matrix(weights), Qf = the DARE solution at the knot period
//                about the trim (a stabilising terminal weight)
//   bounds       the rotor speeds' [rotor_speed_min, rotor_speed_max] of params
//   fallback     the LQR of `weights` (the paper's, unchanged) at control_dt about the trim,
//                flown when no plan covers t
//   reference    sampled from t_start; the trim builds its reference states
//   constraints  add_slung_load_constraints(constraint_spec) when `constraints` is set
// Set-up allocates (the MPC's dynamic storage, the DARE solver); nothing does afterwards.
// Host-side: the DARE needs double (dare.hpp). A firmware with static storage builds its MPC
// itself (test/embedded/firmware_program.hpp).
#include <chrono>
#include <cmath>
#include <memory>

#include "slungload/control/ilqr_warm_start.hpp"
#include "slungload/control/lqr.hpp"
#include "slungload/control/mpc.hpp"
#include "slungload/control/weights.hpp"
#include "slungload/model/discrete.hpp"
#include "slungload/solvers/dare.hpp"
#include "slungload/solvers/slung_load_constraints.hpp"

namespace slungload {

struct MpcSetupOptions {
  double control_dt = 1e-3;   ///< [s] the feedback's period (MpcOptions::control_dt is set to it)
  double knot_dt = 0.015;     ///< [s] the MPC model's period (100 knots: 1.5 s ahead)
  DiscreteMethod discretisation = DiscreteMethod::kSemiImplicitEuler;
  TrackingWeights weights{};  ///< the stage weights and the fallback LQR's
  double payload_position_weight = 3000.0;  ///< the MPC's own payload position weight
  /// horizon, replan period, iterations, execution, latency, observer ...; deadline <= 0
  /// means the replan period
  MpcOptions mpc{};
  bool constraints = false;   ///< add the slung-load stage constraints of constraint_spec
  SlungLoadConstraintSpec constraint_spec{};
  double t_start = 0.0;       ///< [s] the reference's t = 0
};

enum class MpcSetupStatus {
  kOk = 0,
  kInvalidOptions,       ///< a period, weight or MPC option out of range (MpcOptions, weights)
  kInvalidTrim,          ///< x_trim or u_trim not finite
  kFallbackDesignFailed, ///< the DARE of the fallback LQR at control_dt
  kTerminalWeightFailed, ///< the DARE at the knot period (the terminal weight)
  kWeightsRefused,       ///< the MPC refused Q, R, Qf (not symmetric / PSD)
  kConstraintsRefused,   ///< the solver refused the stage constraints
};

inline const char* to_string(MpcSetupStatus s) {
  switch (s) {
    case MpcSetupStatus::kOk: return "ok";
    case MpcSetupStatus::kInvalidOptions: return "invalid options";
    case MpcSetupStatus::kInvalidTrim: return "the trim is not finite";
    case MpcSetupStatus::kFallbackDesignFailed: return "the fallback LQR's DARE failed";
    case MpcSetupStatus::kTerminalWeightFailed: return "the DARE at the knot period (terminal weight) failed";
    case MpcSetupStatus::kWeightsRefused: return "the MPC refused the weights";
    case MpcSetupStatus::kConstraintsRefused: return "the solver refused the stage constraints";
  }
  return "unknown";
}

/// The MPC and the fallback LQR it points at (they live and move together: not copyable).
template <class Clock = std::chrono::steady_clock>
class MpcWithFallback {
 public:
  using Controller = Mpc<SlungLoadDiscrete, Clock>;

  MpcWithFallback(const Params& p, const MpcSetupOptions& o)
      : knot_model_(p, o.knot_dt, o.discretisation), mpc_(knot_model_, mpc_options(o)) {}
  MpcWithFallback(const MpcWithFallback&) = delete;
  MpcWithFallback& operator=(const MpcWithFallback&) = delete;

  Controller& mpc() noexcept { return mpc_; }
  const Controller& mpc() const noexcept { return mpc_; }
  const SlungLoadLqr& fallback() const noexcept { return fallback_; }
  const SlungLoadDiscrete& knot_model() const noexcept { return knot_model_; }

  static MpcOptions mpc_options(const MpcSetupOptions& o) {
    MpcOptions m = o.mpc;
    m.control_dt = o.control_dt;
    if (!(m.deadline > 0.0)) m.deadline = m.replan_period;
    return m;
  }

  /// Designs and sets everything (see the top); kOk, or the first step that failed.
  MpcSetupStatus setup(const Params& p, const MpcSetupOptions& o, const VectorX& x_trim,
                       const VectorU& u_trim, const PayloadReference& reference) {
    if (!(std::isfinite(o.control_dt) && o.control_dt > 0.0 && std::isfinite(o.knot_dt) &&
          o.knot_dt > 0.0 && std::isfinite(o.payload_position_weight) &&
          o.payload_position_weight > 0.0 && invalid_weight(o.weights) == nullptr &&
          mpc_.valid()))
      return MpcSetupStatus::kInvalidOptions;
    if (!x_trim.allFinite() || !u_trim.allFinite() || !std::isfinite(o.t_start))
      return MpcSetupStatus::kInvalidTrim;
    auto dare = std::make_unique<SlungLoadDareSolver>();
    const SlungLoadDiscrete control_model(p, o.control_dt, DiscreteMethod::kSemiImplicitEuler);
    if (design_lqr(fallback_, control_model, x_trim, u_trim, state_weight_matrix(o.weights),
                   input_weight_matrix(o.weights), *dare) != DareStatus::kOk)
      return MpcSetupStatus::kFallbackDesignFailed;
    TrackingWeights w = o.weights;
    w.payload_position = o.payload_position_weight;
    const MatrixXX Q = state_weight_matrix(w);
    const Eigen::Matrix<double, kNu, kNu> R = input_weight_matrix(w);
    MatrixXX Qf = Q;
    auto res = std::make_unique<DareResult<kNx, kNu>>();
    if (dare_terminal_weight(knot_model_, x_trim, u_trim, Q, R, *dare, *res, Qf) != DareStatus::kOk)
      return MpcSetupStatus::kTerminalWeightFailed;
    if (!mpc_.set_weights(Q, R, Qf)) return MpcSetupStatus::kWeightsRefused;
    mpc_.set_input_bounds(VectorU::Constant(p.rotor_speed_min),
                          VectorU::Constant(p.rotor_speed_max));
    if (!mpc_.set_reference(reference, x_trim, u_trim, o.t_start))
      return MpcSetupStatus::kInvalidTrim;
    mpc_.set_fallback(&fallback_);
    if (o.constraints && !add_slung_load_constraints(mpc_.solver(), o.constraint_spec))
      return MpcSetupStatus::kConstraintsRefused;
    return MpcSetupStatus::kOk;
  }

 private:
  SlungLoadDiscrete knot_model_;
  Controller mpc_;
  SlungLoadLqr fallback_;
};

/// The recommended MPC and its fallback, set up (see the top). On a status other than kOk the
/// object is returned all the same (its MPC flies the trim: kFailed until set up), so that the
/// caller can report `status`; do not fly it.
template <class Clock = std::chrono::steady_clock>
std::unique_ptr<MpcWithFallback<Clock>> make_slung_load_mpc(
    const Params& p, const VectorX& x_trim, const VectorU& u_trim,
    const PayloadReference& reference, const MpcSetupOptions& o, MpcSetupStatus& status) {
  auto c = std::make_unique<MpcWithFallback<Clock>>(p, o);
  status = c->setup(p, o, x_trim, u_trim, reference);
  return c;
}

}  // namespace slungload
