#pragma once
// Kinematics of eqs. (1) and (5), templated on the scalar type.
//
//   rho(a, b) = [-sin b, -cos a cos b, sin a cos b]            unit vector payload -> quad k
//   xi_Q^k    = xi_P + L_r^k rho^k                             quadrotor centre
//   R(eta)    = Rz(psi) Ry(theta) Rx(phi)                      body -> inertial, e_i^k = R E_i
//   Omega^k   = W(phi, theta) eta_dot                          body rates
//   W         = [1, 0, -s_theta; 0, c_phi, s_phi c_theta; 0, -s_phi, c_phi c_theta]
//   xi_1..4^k = xi_Q^k + L_Q (e1, e2, -e1, -e2)                rotor hubs (eq. 5)
#include <cmath>
#include <type_traits>

#include "slungload/model/params.hpp"
#include "slungload/model/state.hpp"

namespace slungload {

namespace detail {
/// The real type under S: S itself, or the value type of an autodiff scalar.
template <typename S, class = void>
struct RealOf {
  using type = S;
};
template <typename S>
struct RealOf<S, std::void_t<typename S::Real>> {
  using type = typename S::Real;
};
}  // namespace detail

/// A double constant (parameter) in scalar type S, without narrowing warnings for float (nor
/// for an autodiff scalar over float).
template <typename S>
inline S cst(double v) {
  return S(static_cast<typename detail::RealOf<S>::type>(v));
}

/// Rope unit vector rho(alpha, beta) and its partial derivatives up to second order.
template <typename S>
struct RopeGeometry {
  Vec3<S> rho;      ///< rho
  Vec3<S> d_a;      ///< d rho / d alpha          (|d_a| = cos beta)
  Vec3<S> d_b;      ///< d rho / d beta           (|d_b| = 1, d_a . d_b = 0)
  Vec3<S> d_aa;     ///< d^2 rho / d alpha^2
  Vec3<S> d_ab;     ///< d^2 rho / d alpha d beta
  Vec3<S> d_bb;     ///< d^2 rho / d beta^2
};

template <typename S>
inline void rope_geometry(const S& a, const S& b, RopeGeometry<S>& g) {
  using std::cos;
  using std::sin;
  const S sa = sin(a), ca = cos(a), sb = sin(b), cb = cos(b);
  g.rho << -sb, -ca * cb, sa * cb;
  g.d_a << S(0), sa * cb, ca * cb;
  g.d_b << -cb, ca * sb, -sa * sb;
  g.d_aa << S(0), ca * cb, -sa * cb;
  g.d_ab << S(0), -sa * sb, -ca * sb;
  g.d_bb << sb, ca * cb, -sa * cb;
}

/// rho(alpha, beta) alone.
template <typename S>
inline Vec3<S> rope_unit_vector(const S& a, const S& b) {
  using std::cos;
  using std::sin;
  return Vec3<S>(-sin(b), -cos(a) * cos(b), sin(a) * cos(b));
}

/// Body -> inertial rotation R = Rz(psi) Ry(theta) Rx(phi).
template <typename S>
inline Mat3<S> rotation(const S& phi, const S& theta, const S& psi) {
  using std::cos;
  using std::sin;
  const S cf = cos(phi), sf = sin(phi), ct = cos(theta), st = sin(theta), cp = cos(psi),
          sp = sin(psi);
  Mat3<S> R;
  R << cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf,  //
      sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf,   //
      -st, ct * sf, ct * cf;
  return R;
}

/// Euler-rate matrix W of eq. (1): Omega = W(phi, theta) eta_dot.
template <typename S>
inline Mat3<S> euler_rate_matrix(const S& phi, const S& theta) {
  using std::cos;
  using std::sin;
  const S cf = cos(phi), sf = sin(phi), ct = cos(theta), st = sin(theta);
  Mat3<S> W;
  W << S(1), S(0), -st,  //
      S(0), cf, sf * ct,  //
      S(0), -sf, cf * ct;
  return W;
}

/// dW/dt * eta_dot, the velocity-product term of Omega_dot = W eta_ddot + Wdot eta_dot.
template <typename S>
inline Vec3<S> euler_rate_bias(const S& phi, const S& theta, const Vec3<S>& eta_d) {
  using std::cos;
  using std::sin;
  const S cf = cos(phi), sf = sin(phi), ct = cos(theta), st = sin(theta);
  const S fd = eta_d(0), td = eta_d(1), pd = eta_d(2);
  return Vec3<S>(-ct * td * pd,                                   //
                 -sf * fd * td + (cf * ct * fd - sf * st * td) * pd,  //
                 -cf * fd * td + (-sf * ct * fd - cf * st * td) * pd);
}

/// Payload position xi_P from q.
template <typename S>
inline Vec3<S> payload_position(const VecQ<S>& q) {
  return q.template segment<3>(qi::kXP);
}

/// Centre of quadrotor k (0 or 1): xi_Q^k = xi_P + L_r^k rho^k.
template <typename S>
inline Vec3<S> quad_position(const Params& p, const VecQ<S>& q, int k) {
  return payload_position(q) +
         cst<S>(p.quad[k].rope_length) * rope_unit_vector<S>(q(qi::alpha(k)), q(qi::beta(k)));
}

/// Body -> inertial rotation of quadrotor k.
template <typename S>
inline Mat3<S> quad_rotation(const VecQ<S>& q, int k) {
  const int e = qi::eta(k);
  return rotation<S>(q(e), q(e + 1), q(e + 2));
}

/// Body position of rotor hub j (0..3) of eq. (5): L_Q * (e1, e2, -e1, -e2).
template <typename S>
inline Vec3<S> rotor_offset_body(const Params& p, int k, int j) {
  const S L = cst<S>(p.quad[k].arm_length);
  switch (j) {
    case 0: return Vec3<S>(L, S(0), S(0));
    case 1: return Vec3<S>(S(0), L, S(0));
    case 2: return Vec3<S>(-L, S(0), S(0));
    default: return Vec3<S>(S(0), -L, S(0));
  }
}

/// Inertial position of rotor hub j (0..3) of quadrotor k, eq. (5).
template <typename S>
inline Vec3<S> rotor_position(const Params& p, const VecQ<S>& q, int k, int j) {
  return quad_position(p, q, k) + quad_rotation(q, k) * rotor_offset_body<S>(p, k, j);
}

}  // namespace slungload
