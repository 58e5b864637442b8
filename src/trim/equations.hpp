#pragma once
// The trim equations handed to Ipopt (private to slungload::trim, Eigen only).
//
// Unknowns z (12), all of order one:
//   z = [phi1, theta1, phi2, theta2, v1, ..., v8],   rotor speed w_j = speed_scale * v_j
// Equations c(z) = 0 (12), in acceleration units (m/s^2, rad/s^2), evaluated at qdot = 0
// through the core model (accelerations<S>), nothing re-derived here:
//   c = [a . xi_P_ddot,  b . xi_P_ddot,  qddot_3, ..., qddot_12]
// with (a, b) an orthonormal basis of the rope plane span(rho1, rho2).
//
// Why 12 of the 13 accelerations: at qdot = 0 the payload row of the model reads
//   (m_P I + sum_k m_k rho_k rho_k^T) xi_P_ddot = sum_k rho_k rho_k^T (F_k - m_k g E3) - m_P g E3
// (the rope rows remove the part of each rotor force F_k tangent to its sphere), so along
// n = rho1 x rho2, which is orthogonal to both ropes,
//   n . xi_P_ddot = -g n . E3      for every attitude and rotor speed.
// That row does not depend on the unknowns at all (a zero row of the 13 x 12 Jacobian): it is
// a property of the configuration. solve_trim() checks it (gravity in the rope plane) before
// calling Ipopt; the other 12 rows form a square system that is nonsingular at the trim
// (rho1, rho2 not parallel, rotor forces non-zero).
#include <Eigen/Core>

#include "slungload/model/model.hpp"
#include "slungload/model/params.hpp"
#include "slungload/model/state.hpp"

namespace slungload::trim::detail {

constexpr int kNz = 12;  ///< unknowns = equations
template <typename S> using VecZ = Eigen::Matrix<S, kNz, 1>;
using VectorZ = VecZ<double>;
using MatrixZ = Eigen::Matrix<double, kNz, kNz>;

/// Index in z of roll (phi) and pitch (theta) of quadrotor k, and of rotor j of quadrotor k.
constexpr int z_roll(int k) { return 2 * k; }
constexpr int z_pitch(int k) { return 2 * k + 1; }
constexpr int z_rotor(int k, int j) { return 2 * kNumQuads + u_rotor(k, j); }

/// Fixed data of one trim problem.
struct TrimEquations {
  Params params;
  VectorQ q_fixed = VectorQ::Zero();  ///< payload position, rope angles, yaw (roll/pitch unused)
  Vector3 plane_a = Vector3::UnitX();  ///< orthonormal basis of the rope plane
  Vector3 plane_b = Vector3::UnitZ();
  double speed_scale = 1.0;  ///< w = speed_scale * v [rad/s]

  /// q (13) and u (8) of the unknowns z (12).
  template <typename S>
  void unpack(const VecZ<S>& z, VecQ<S>& q, VecU<S>& u) const {
    for (int i = 0; i < kNq; ++i) q(i) = S(q_fixed(i));
    for (int k = 0; k < kNumQuads; ++k) {
      q(qi::eta(k)) = z(z_roll(k));
      q(qi::eta(k) + 1) = z(z_pitch(k));
      for (int j = 0; j < kRotorsPerQuad; ++j) u(u_rotor(k, j)) = S(speed_scale) * z(z_rotor(k, j));
    }
  }

  /// c(z) (12), see the file comment.
  template <typename S>
  void residual(const VecZ<S>& z, VecZ<S>& c) const {
    VecQ<S> q, qdd;
    VecU<S> u;
    unpack<S>(z, q, u);
    const VecQ<S> qd = VecQ<S>::Zero();
    accelerations<S>(params, q, qd, u, qdd);
    const Vec3<S> acc = qdd.template segment<3>(qi::kXP);
    c(0) = plane_a.cast<S>().dot(acc);
    c(1) = plane_b.cast<S>().dot(acc);
    for (int i = qi::kAlpha1; i < kNq; ++i) c(i - 1) = qdd(i);
  }
};

/// c(z) in double.
void evaluate(const TrimEquations& eq, const VectorZ& z, VectorZ& c);
/// c(z) and its exact Jacobian dc/dz (12 x 12) by forward-mode automatic differentiation.
void evaluate_with_jacobian(const TrimEquations& eq, const VectorZ& z, VectorZ& c, MatrixZ& J);

}  // namespace slungload::trim::detail
