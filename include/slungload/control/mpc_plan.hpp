#pragma once
// The MPC's plan as a value, and the law the feedback flies from it (mpc.hpp). The replanner
// (mpc_replanner.hpp) writes plans, the feedback (mpc.hpp control()) reads them through a
// triple buffer (plan_exchange.hpp); both evaluate the same law: the feedback on the plan in
// force, the replanner's latency prediction on the plan it published last.
//
// Plan: H knots of period h starting at t_p: (x*_i, u*_i, K_i), i = 0 .. H-1, and x*_H.
// The law at time t and state x:
//   i = floor((t - t_p) / h),  x*(t) = x*_i + (t - t_p - i h)/h (x*_{i+1} - x*_i)
// (on a graded grid, knot_grid.hpp, i = floor(s(t - t_p)) and the fraction
// (t - t_p - t_i) / h_i of knot i's own period)
//   u = clamp(u*(t) + K_i (x - x*(t)))            (the sign convention of controller.hpp)
// with u*(t) = u*_i held over the knot, or interpolated as x* is (interpolate_controls: no
// step of the command at a knot; the last knot's held). A non-finite command falls back to
// clamp(u*_i) with status kFallback.
#include <cstddef>
#include <cstdint>

#include "slungload/control/controller.hpp"
#include "slungload/control/plan_exchange.hpp"
#include "slungload/model/params.hpp"
#include "slungload/solvers/knot_grid.hpp"
#include "slungload/solvers/storage.hpp"

namespace slungload {

/// One plan of the MPC: H knots of period h from t_start, the states x*_0 .. x*_H, the controls
/// u*_i and the feedback gains K_i, and where it came from. A value: the replanner writes it,
/// the feedback reads it (TripleBuffer).
template <class StateVecT, class InputVecT, class GainMatT, int kMaxKnotsT>
struct MpcPlan {
  using StateVec = StateVecT;
  using InputVec = InputVecT;
  using GainMat = GainMatT;
  using Scalar = typename StateVec::Scalar;
  static constexpr int kMaxKnots = kMaxKnotsT;
  static constexpr int kStateKnots = kMaxKnots > 0 ? kMaxKnots + 1 : 0;
  KnotArray<StateVec, kStateKnots> x;
  KnotArray<InputVec, kMaxKnots> u;
  KnotArray<GainMat, kMaxKnots> K;
  double t_start = 0.0;     ///< [s] the time of knot 0 (the measurement's + the latency)
  double t_measured = 0.0;  ///< [s] the measurement it was planned from
  /// The feedback's call count at which the plan starts (the request's + the latency in
  /// control periods, modulo 2^32): a plan published after it is late (refused).
  std::uint32_t start_tick = 0;
  std::int64_t seq = 0;     ///< 1, 2, ... in the order the replanner published them
  /// The parameter estimate the plan was solved on ({1, 1}: the nominal model; mpc_options.hpp
  /// estimate_parameters), for the feedback's tension guard.
  ParameterFactors factors{};

  void assign(int horizon) {
    x.assign(static_cast<std::size_t>(horizon + 1), StateVec::Zero());
    u.assign(static_cast<std::size_t>(horizon), InputVec::Zero());
    K.assign(static_cast<std::size_t>(horizon), GainMat::Zero());
  }
  std::size_t heap_bytes() const { return x.heap_bytes() + u.heap_bytes() + K.heap_bytes(); }
};

/// The law of a plan (the top): the knot period, the horizon, the input box and whether the
/// controls are interpolated. Set up once; then const, read by the feedback and the replanner.
template <class Plan>
struct MpcPlanLaw {
  using StateVec = typename Plan::StateVec;
  using InputVec = typename Plan::InputVec;
  using Scalar = typename Plan::Scalar;

  double h = 0.01;   ///< [s] knot period (the fine period of a graded grid)
  KnotGrid grid = KnotGrid::uniform(0.01);  ///< the knots' periods (graded: knot_grid.hpp)
  int horizon = 1;   ///< H
  bool interpolate_controls = false;
  InputVec lo = InputVec::Zero(), hi = InputVec::Zero();

  /// floor((t - t_p) / h) in [0, H]: H when t is past the plan (a tolerance of 1e-6 knot so
  /// that a time on a knot is on it whatever the rounding).
  int knot_of(const Plan& p, double t) const noexcept {
    const double s =
        (grid.graded() ? grid.position(t - p.t_start) : (t - p.t_start) / h) + 1e-6;
    if (!(s >= 0.0)) return 0;
    if (s >= static_cast<double>(horizon)) return horizon;
    return static_cast<int>(s);
  }
  bool covers(const Plan& p, double t) const noexcept { return knot_of(p, t) < horizon; }

  /// x*(t) = x*_i + (t - t_p - i h)/h (x*_{i+1} - x*_i), i = knot_of(t) < H.
  void state_at(const Plan& p, double t, StateVec& out) const noexcept {
    const int i = knot_of(p, t);
    const std::size_t k = static_cast<std::size_t>(i);
    const Scalar frac = fraction(p, t, i);
    out = p.x[k] + frac * (p.x[k + 1] - p.x[k]);
  }

  /// u = clamp(u*(t) + K_i (x - x*(t))) (covers(p, t) first). kLimited when clamped.
  ControlStatus command(const Plan& p, double t, const StateVec& x, InputVec& u) const noexcept {
    const int i = knot_of(p, t);
    const std::size_t k = static_cast<std::size_t>(i);
    const Scalar frac = fraction(p, t, i);
    u = p.u[k];
    if (interpolate_controls && i + 1 < horizon) u += frac * (p.u[k + 1] - p.u[k]);
    // x - x*(t), x*(t) as in state_at (this order of the sums: the stop-16 rounding)
    u.noalias() += p.K[k] * (x - p.x[k] - frac * (p.x[k + 1] - p.x[k]));
    if (!u.allFinite()) {
      u = p.u[k];
      clamp_to_bounds(u, lo, hi);
      return ControlStatus::kFallback;
    }
    return clamp_to_bounds(u, lo, hi) ? ControlStatus::kLimited : ControlStatus::kOk;
  }

  /// A cache hint for knot i < H (x*_i, x*_{i+1}, u*_i, u*_{i+1}, K_i: what command() reads).
  /// `p` may be a plan the caller must not read (TripleBuffer::pending_address): only the
  /// addresses of its knots are taken (their storage is fixed after set-up).
  void prefetch(const Plan& p, int i) const noexcept {
    const std::size_t k = static_cast<std::size_t>(i);
    prefetch_bytes(&p.K[k], sizeof(typename Plan::GainMat));
    prefetch_bytes(&p.x[k], 2 * sizeof(StateVec));
    prefetch_bytes(&p.u[k], (i + 1 < horizon ? 2 : 1) * sizeof(InputVec));
  }

  /// The open loop of the plan at t: clamp(u*_i) (a rejected measurement's command).
  void open_loop(const Plan& p, double t, InputVec& u) const noexcept {
    u = p.u[static_cast<std::size_t>(knot_of(p, t))];
    clamp_to_bounds(u, lo, hi);
  }

 private:
  Scalar fraction(const Plan& p, double t, int i) const noexcept {
    double f = grid.graded() ? (t - p.t_start - grid.time(i)) / grid.period(i)
                             : (t - p.t_start) / h - static_cast<double>(i);
    f = f < 0.0 ? 0.0 : (f > 1.0 ? 1.0 : f);
    return static_cast<Scalar>(f);
  }
};

}  // namespace slungload
