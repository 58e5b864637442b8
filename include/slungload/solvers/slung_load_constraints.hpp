#pragma once
// The slung load's built-in stage constraints (solvers/constraints.hpp) for the discrete
// model BasicSlungLoadDiscrete<S>, each c(x, u) <= 0 at every knot:
//   rope tension   c_k = T_min - T_k(x, u),               k = 1, 2   (2 rows)
//       T_k from the model at the knot's state and input, with the model's external forces
//       (the MPC's disturbance estimate) when set: model.hpp accelerations_and_tensions, the
//       tension the semi-implicit Euler step's acceleration implies. Jacobian in closed form
//       (model_jacobian.hpp tension_jacobian), checked against autodiff.
//   quadrotor tilt c_k = cos(tilt_max) - cos(phi_k) cos(theta_k),  k = 1, 2   (2 rows)
//       the angle between body z and world z is acos(R_33) with R = Rz Ry Rx, R_33 = c_phi c_theta
//   payload floor  c = z_min - z_P                                             (1 row)
//   rope angle     c_k = beta_k^2 - beta_max^2,                      k = 1, 2   (2 rows)
//       |beta_k| <= beta_max < pi/2 keeps the rope away from the coordinate singularity of
//       beta = +-pi/2 (the rope horizontal in its plane): a plan that raises a tension by
//       spreading the quadrotors apart moves beta towards it
// and the set of them a flight stack switches on (SlungLoadConstraintSpec).
#include <cmath>
#include <limits>

#include "slungload/model/constants.hpp"
#include "slungload/model/discrete.hpp"
#include "slungload/model/model_jacobian.hpp"
#include "slungload/solvers/constraints.hpp"

namespace slungload {

/// Which built-in constraints to apply; a bound that is not finite (or, for the tilt, not in
/// (0, pi/2)) switches its constraint off.
struct SlungLoadConstraintSpec {
  /// [N] lowest rope tension of every knot of a plan. Hover tension is 1.39 N per rope
  /// (Table 1); 0.4 N leaves ~29 % of it as the margin that noise, delay and model error eat
  /// before a rope goes slack (README "Taut ropes" measures the flight's lowest tension).
  double min_tension = 0.4;
  /// [rad] largest tilt of either quadrotor's body z from world z (off by default).
  double max_tilt = std::numeric_limits<double>::infinity();
  /// [m] lowest payload altitude z_P (off by default).
  double min_payload_altitude = -std::numeric_limits<double>::infinity();
  /// [rad] largest |beta_k| of either rope, in (0, pi/2) (off by default; hover: pi/4).
  double max_rope_beta = std::numeric_limits<double>::infinity();
};

namespace detail {

template <typename S>
inline void tension_rows(const StageConstraint<BasicSlungLoadDiscrete<S>>& self,
                         const BasicSlungLoadDiscrete<S>& model, int /*knot*/, const VecX<S>& x,
                         const VecU<S>& u, bool jacobian, int row0,
                         typename StageConstraint<BasicSlungLoadDiscrete<S>>::Rows& out) {
  VecQ<S> q, qd, qdd;
  split_state<VecX<S>, S>(x, q, qd);
  const ExternalForces<S>* ext = model.has_external_forces() ? &model.external_forces() : nullptr;
  Eigen::Matrix<S, kNumQuads, 1> T;
  if (!jacobian) {
    if (ext != nullptr)
      accelerations_and_tensions<S>(model.params(), q, qd, u, *ext, qdd, T);
    else
      accelerations_and_tensions<S>(model.params(), q, qd, u, qdd, T);
  } else {
    AccelJacobian<S> J;
    TensionJacobian<S> JT;
    tension_jacobian<S>(model.params(), q, qd, u, ext, qdd, J, T, JT);
    for (int k = 0; k < kNumQuads; ++k) {
      const int row = row0 + k;
      out.cx.row(row).setZero();
      for (int i = 3; i < kNq; ++i) {  // T does not depend on xi_P, xi_P_dot
        out.cx(row, x_pos(i)) = -JT(k, jac_q(i));
        out.cx(row, x_vel(i)) = -JT(k, jac_qd(i));
      }
      for (int j = 0; j < kNu; ++j) out.cu(row, j) = -JT(k, jac_u(j));
    }
  }
  const S t_min = static_cast<S>(self.param[0]);
  for (int k = 0; k < kNumQuads; ++k) out.c(row0 + k) = t_min - T(k);
}

template <typename S>
inline void tilt_rows(const StageConstraint<BasicSlungLoadDiscrete<S>>& self,
                      const BasicSlungLoadDiscrete<S>& /*model*/, int /*knot*/, const VecX<S>& x,
                      const VecU<S>& /*u*/, bool jacobian, int row0,
                      typename StageConstraint<BasicSlungLoadDiscrete<S>>::Rows& out) {
  using std::cos;
  using std::sin;
  const S cos_max = static_cast<S>(self.param[0]);
  for (int k = 0; k < kNumQuads; ++k) {
    const int row = row0 + k, e = qi::eta(k);
    const S phi = x(x_pos(e)), theta = x(x_pos(e + 1));
    out.c(row) = cos_max - cos(phi) * cos(theta);
    if (jacobian) {
      out.cx.row(row).setZero();
      out.cu.row(row).setZero();
      out.cx(row, x_pos(e)) = sin(phi) * cos(theta);
      out.cx(row, x_pos(e + 1)) = cos(phi) * sin(theta);
    }
  }
}

template <typename S>
inline void altitude_rows(const StageConstraint<BasicSlungLoadDiscrete<S>>& self,
                          const BasicSlungLoadDiscrete<S>& /*model*/, int /*knot*/,
                          const VecX<S>& x, const VecU<S>& /*u*/, bool jacobian, int row0,
                          typename StageConstraint<BasicSlungLoadDiscrete<S>>::Rows& out) {
  out.c(row0) = static_cast<S>(self.param[0]) - x(x_pos(qi::kZP));
  if (jacobian) {
    out.cx.row(row0).setZero();
    out.cu.row(row0).setZero();
    out.cx(row0, x_pos(qi::kZP)) = S(-1);
  }
}

template <typename S>
inline void rope_beta_rows(const StageConstraint<BasicSlungLoadDiscrete<S>>& self,
                           const BasicSlungLoadDiscrete<S>& /*model*/, int /*knot*/,
                           const VecX<S>& x, const VecU<S>& /*u*/, bool jacobian, int row0,
                           typename StageConstraint<BasicSlungLoadDiscrete<S>>::Rows& out) {
  const S b_max = static_cast<S>(self.param[0]);
  for (int k = 0; k < kNumQuads; ++k) {
    const int row = row0 + k;
    const S b = x(x_pos(qi::beta(k)));
    out.c(row) = b * b - b_max * b_max;
    if (jacobian) {
      out.cx.row(row).setZero();
      out.cu.row(row).setZero();
      out.cx(row, x_pos(qi::beta(k))) = S(2) * b;
    }
  }
}

}  // namespace detail

/// |beta_k| <= max_beta [rad] for both ropes, 0 < max_beta < pi/2.
template <typename S>
inline StageConstraint<BasicSlungLoadDiscrete<S>> rope_beta_constraint(double max_beta) {
  StageConstraint<BasicSlungLoadDiscrete<S>> c;
  c.evaluate = &detail::rope_beta_rows<S>;
  c.rows = kNumQuads;
  c.param[0] = max_beta;
  c.name = "rope_beta";
  return c;
}

/// T_k >= min_tension [N] for both ropes.
template <typename S>
inline StageConstraint<BasicSlungLoadDiscrete<S>> tension_constraint(double min_tension) {
  StageConstraint<BasicSlungLoadDiscrete<S>> c;
  c.evaluate = &detail::tension_rows<S>;
  c.rows = kNumQuads;
  c.param[0] = min_tension;
  c.name = "rope_tension";
  return c;
}

/// Tilt of both quadrotors <= max_tilt [rad], 0 < max_tilt < pi/2.
template <typename S>
inline StageConstraint<BasicSlungLoadDiscrete<S>> tilt_constraint(double max_tilt) {
  StageConstraint<BasicSlungLoadDiscrete<S>> c;
  c.evaluate = &detail::tilt_rows<S>;
  c.rows = kNumQuads;
  c.param[0] = std::cos(max_tilt);
  c.name = "quad_tilt";
  return c;
}

/// z_P >= min_altitude [m].
template <typename S>
inline StageConstraint<BasicSlungLoadDiscrete<S>> payload_altitude_constraint(double min_altitude) {
  StageConstraint<BasicSlungLoadDiscrete<S>> c;
  c.evaluate = &detail::altitude_rows<S>;
  c.rows = 1;
  c.param[0] = min_altitude;
  c.name = "payload_altitude";
  return c;
}

/// Whether each constraint of the spec is on.
inline bool tension_constraint_on(const SlungLoadConstraintSpec& s) {
  return std::isfinite(s.min_tension);
}
inline bool tilt_constraint_on(const SlungLoadConstraintSpec& s) {
  return std::isfinite(s.max_tilt) && s.max_tilt > 0.0 && s.max_tilt < 0.5 * kPi;
}
inline bool altitude_constraint_on(const SlungLoadConstraintSpec& s) {
  return std::isfinite(s.min_payload_altitude);
}
inline bool rope_beta_constraint_on(const SlungLoadConstraintSpec& s) {
  return std::isfinite(s.max_rope_beta) && s.max_rope_beta > 0.0 && s.max_rope_beta < 0.5 * kPi;
}

/// The lowest rope tension of a plan, from the per-constraint largest values c of a solve or
/// of the MPC's plans (IlqrSolveStats::constraint_max, MpcStats::plan_constraint_max) of the
/// constraints add_slung_load_constraints added: the tension's are first, c = min_tension - T,
/// so min T = min_tension - constraint_max[0]. NaN when the spec has no tension floor.
inline double plan_min_tension(double min_tension, const double* constraint_max) {
  if (!std::isfinite(min_tension) || constraint_max == nullptr)
    return std::numeric_limits<double>::quiet_NaN();
  return min_tension - constraint_max[0];
}

/// Adds the spec's constraints to an iLQR on BasicSlungLoadDiscrete<S> (the tension first, so
/// its rows are 0 and 1 and stats().constraint_max[0] = min_tension - min T). Returns false
/// when the solver refuses one (then the solver holds the ones before it).
template <class Solver>
inline bool add_slung_load_constraints(Solver& solver, const SlungLoadConstraintSpec& s) {
  using S = typename Solver::Scalar;
  if (tension_constraint_on(s) && !solver.add_constraint(tension_constraint<S>(s.min_tension)))
    return false;
  if (tilt_constraint_on(s) && !solver.add_constraint(tilt_constraint<S>(s.max_tilt)))
    return false;
  if (altitude_constraint_on(s) &&
      !solver.add_constraint(payload_altitude_constraint<S>(s.min_payload_altitude)))
    return false;
  if (rope_beta_constraint_on(s) && !solver.add_constraint(rope_beta_constraint<S>(s.max_rope_beta)))
    return false;
  return true;
}

}  // namespace slungload
