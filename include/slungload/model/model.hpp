#pragma once
// Hand-derived Euler-Lagrange model of section 2: M(q) qddot = f(q, qdot, u)  (eq. 7).
// The derivation is written out step by step in docs/model.md; the equations used are
// repeated next to the code. Everything is templated on the scalar S (double, float,
// Eigen::AutoDiffScalar), fixed-size, and free of heap allocation.
//
// Per quadrotor k, with J_k = [d rho/d alpha, d rho/d beta] (3x2), L = L_r^k, m = m_Q^k:
//   xi_Q_dot = xi_P_dot + L J a_dot,      a = (alpha, beta)
//   xi_Q_ddot = xi_P_ddot + L J a_ddot + L c,  c = rho_aa ad^2 + 2 rho_ab ad bd + rho_bb bd^2
//   F   = R f_body(u)  total rotor force (inertial),   tau = torque about the centre (body)
// Generalised forces by virtual work (eq. 6): Q_P = sum_k F_k, Q_a = L J^T F, Q_eta = W^T tau.
// Forcing:
//   f_P   = sum_k F_k - (m_P + sum m_k) g E3 - sum_k m_k L_k c_k
//   f_a   = L J^T (F - m g E3 - m L c)
//   f_eta = W^T (tau - I Wdot eta_dot - Omega x I Omega)
// Mass matrix (block structure; every other block is zero):
//   M_PP = (m_P + m_1 + m_2) I3,  M_Pa = m L J,  M_aa = m L^2 J^T J = m L^2 diag(cos^2 b, 1),
//   M_eta = W^T I W.
#include <cmath>

#include <Eigen/Geometry>

#include "slungload/model/constants.hpp"
#include "slungload/model/kinematics.hpp"
#include "slungload/model/params.hpp"
#include "slungload/model/state.hpp"

namespace slungload {

/// Everything the model needs about one quadrotor at (q, qdot, u).
template <typename S>
struct QuadTerms {
  RopeGeometry<S> rope;
  Vec3<S> c;          ///< L-free rope bias acceleration rho_ddot at a_ddot = 0
  Mat3<S> R;          ///< body -> inertial
  Mat3<S> W;          ///< Euler-rate matrix
  Vec3<S> omega;      ///< body rates Omega = W eta_dot
  Vec3<S> wdot_bias;  ///< Wdot eta_dot
  Vec3<S> force;      ///< total rotor force F (inertial)
  Vec3<S> torque;     ///< total rotor torque about the centre (body)
  S cphi, sphi, ctheta, stheta;  ///< cos/sin of roll and pitch
};

/// Rotor wrench of quadrotor k in its body frame from its four rotor speeds (eq. 4).
///   thrust    kF w_j^2 e3 at hub j
///   horizontal +kM w1^2 e2, +kM w2^2 e1, -kM w3^2 e2, -kM w4^2 e1 at hubs 1..4
/// Body force  = [kM (w2^2 - w4^2), kM (w1^2 - w3^2), kF sum w^2]  (x, y zero for kPureYawTorque)
/// Body torque = [L kF (w2^2 - w4^2), L kF (w3^2 - w1^2), L kM (w1^2 - w2^2 + w3^2 - w4^2)]
template <typename S, typename DerivedU>
inline void rotor_wrench_body(const Params& p, int k, const Eigen::MatrixBase<DerivedU>& u,
                              Vec3<S>& force, Vec3<S>& torque) {
  const int o = u_rotor(k, 0);
  const S w1 = u(o) * u(o), w2 = u(o + 1) * u(o + 1), w3 = u(o + 2) * u(o + 2),
          w4 = u(o + 3) * u(o + 3);
  const S kf = cst<S>(p.k_thrust), km = cst<S>(p.k_moment), L = cst<S>(p.quad[k].arm_length);
  if (p.drag_model == RotorDragModel::kPaperHubForces) {
    force << km * (w2 - w4), km * (w1 - w3), kf * (w1 + w2 + w3 + w4);
  } else {
    force << S(0), S(0), kf * (w1 + w2 + w3 + w4);
  }
  torque << L * kf * (w2 - w4), L * kf * (w3 - w1), L * km * (w1 - w2 + w3 - w4);
}

template <typename S, typename DerivedU>
inline void quad_terms(const Params& p, const VecQ<S>& q, const VecQ<S>& qd,
                       const Eigen::MatrixBase<DerivedU>& u, int k, QuadTerms<S>& t) {
  const int a = qi::alpha(k), e = qi::eta(k);
  rope_geometry<S>(q(a), q(a + 1), t.rope);
  const S ad = qd(a), bd = qd(a + 1);
  t.c = t.rope.d_aa * (ad * ad) + t.rope.d_ab * (S(2) * ad * bd) + t.rope.d_bb * (bd * bd);
  using std::cos;
  using std::sin;
  t.cphi = cos(q(e));
  t.sphi = sin(q(e));
  t.ctheta = cos(q(e + 1));
  t.stheta = sin(q(e + 1));
  t.R = rotation<S>(q(e), q(e + 1), q(e + 2));
  t.W = euler_rate_matrix<S>(q(e), q(e + 1));
  const Vec3<S> eta_d = qd.template segment<3>(e);
  t.omega = t.W * eta_d;
  t.wdot_bias = euler_rate_bias<S>(q(e), q(e + 1), eta_d);
  Vec3<S> fb;
  rotor_wrench_body<S>(p, k, u, fb, t.torque);
  t.force = t.R * fb;
}

/// Diagonal inertia of quadrotor k as a vector.
template <typename S>
inline Vec3<S> quad_inertia(const Params& p, int k) {
  return Vec3<S>(cst<S>(p.quad[k].inertia[0]), cst<S>(p.quad[k].inertia[1]), cst<S>(p.quad[k].inertia[2]));
}

inline double total_mass(const Params& p) {
  return p.payload_mass + p.quad[0].mass + p.quad[1].mass;
}

/// M(q), 13x13, symmetric positive definite away from cos(beta) = 0.
template <typename S>
inline void mass_matrix(const Params& p, const VecQ<S>& q, MatQ<S>& M) {
  M.setZero();
  M.template block<3, 3>(qi::kXP, qi::kXP) = Mat3<S>::Identity() * cst<S>(total_mass(p));
  for (int k = 0; k < kNumQuads; ++k) {
    const int a = qi::alpha(k), e = qi::eta(k);
    RopeGeometry<S> g;
    rope_geometry<S>(q(a), q(a + 1), g);
    const S m = cst<S>(p.quad[k].mass), L = cst<S>(p.quad[k].rope_length);
    Eigen::Matrix<S, 3, 2> J;
    J << g.d_a, g.d_b;
    M.template block<3, 2>(qi::kXP, a) = (m * L) * J;
    M.template block<2, 3>(a, qi::kXP) = (m * L) * J.transpose();
    M.template block<2, 2>(a, a) = (m * L * L) * (J.transpose() * J);
    const Mat3<S> W = euler_rate_matrix<S>(q(e), q(e + 1));
    M.template block<3, 3>(e, e) = W.transpose() * quad_inertia<S>(p, k).asDiagonal() * W;
  }
}

/// Generalised forces of eq. (6) from the rotor forces, given precomputed quad terms.
template <typename S>
inline void generalized_forces(const Params& p, const QuadTerms<S> (&t)[kNumQuads],
                               VecQ<S>& Q) {
  Q.template segment<3>(qi::kXP) = t[0].force + t[1].force;
  for (int k = 0; k < kNumQuads; ++k) {
    const int a = qi::alpha(k), e = qi::eta(k);
    const S L = cst<S>(p.quad[k].rope_length);
    Q(a) = L * t[k].rope.d_a.dot(t[k].force);
    Q(a + 1) = L * t[k].rope.d_b.dot(t[k].force);
    Q.template segment<3>(e) = t[k].W.transpose() * t[k].torque;
  }
}

/// Generalised forces Q(q, u) of eq. (6).
template <typename S, typename DerivedU>
inline void generalized_forces(const Params& p, const VecQ<S>& q,
                               const Eigen::MatrixBase<DerivedU>& u, VecQ<S>& Q) {
  const VecQ<S> qd = VecQ<S>::Zero();
  QuadTerms<S> t[kNumQuads];
  for (int k = 0; k < kNumQuads; ++k) quad_terms<S>(p, q, qd, u, k, t[k]);
  generalized_forces<S>(p, t, Q);
}

/// Forcing f of eq. (7) from precomputed quad terms.
template <typename S>
inline void forcing(const Params& p, const QuadTerms<S> (&t)[kNumQuads], VecQ<S>& f) {
  const S g = cst<S>(p.gravity);
  Vec3<S> fp = t[0].force + t[1].force;
  fp(2) -= cst<S>(total_mass(p)) * g;
  for (int k = 0; k < kNumQuads; ++k) {
    const int a = qi::alpha(k), e = qi::eta(k);
    const S m = cst<S>(p.quad[k].mass), L = cst<S>(p.quad[k].rope_length);
    fp -= (m * L) * t[k].c;
    Vec3<S> fq = t[k].force - (m * L) * t[k].c;
    fq(2) -= m * g;
    f(a) = L * t[k].rope.d_a.dot(fq);
    f(a + 1) = L * t[k].rope.d_b.dot(fq);
    const Vec3<S> I = quad_inertia<S>(p, k);
    const Vec3<S> Iw = I.cwiseProduct(t[k].omega);
    f.template segment<3>(e) =
        t[k].W.transpose() * (t[k].torque - I.cwiseProduct(t[k].wdot_bias) - t[k].omega.cross(Iw));
  }
  f.template segment<3>(qi::kXP) = fp;
}

/// Forcing f(q, qdot, u) of eq. (7).
template <typename S, typename DerivedU>
inline void forcing(const Params& p, const VecQ<S>& q, const VecQ<S>& qd,
                    const Eigen::MatrixBase<DerivedU>& u, VecQ<S>& f) {
  QuadTerms<S> t[kNumQuads];
  for (int k = 0; k < kNumQuads; ++k) quad_terms<S>(p, q, qd, u, k, t[k]);
  forcing<S>(p, t, f);
}

/// qddot = M^-1 f by the block structure of M, without forming M:
///  payload (Schur complement of the rope blocks, always SPD):
///    (m_P I + sum_k m_k rho_k rho_k^T) xi_P_ddot = f_P - sum_k (1/L_k)(d_a f_a0 / cos^2 b + d_b f_a1)
///  ropes:     a_ddot = D^-1 (f_a - m L J^T xi_P_ddot),  D = m L^2 diag(cos^2 b, 1)
///  attitude:  eta_ddot = W^-1 I^-1 W^-T f_eta   (M_eta = W^T I W)
template <typename S>
inline void accelerations(const Params& p, const QuadTerms<S> (&t)[kNumQuads],
                          const VecQ<S>& f, VecQ<S>& qdd) {
  using std::cos;
  using std::sin;
  Mat3<S> Sm = Mat3<S>::Identity() * cst<S>(p.payload_mass);
  Vec3<S> rhs = f.template segment<3>(qi::kXP);
  S cb2[kNumQuads];
  for (int k = 0; k < kNumQuads; ++k) {
    const int a = qi::alpha(k);
    const S m = cst<S>(p.quad[k].mass), L = cst<S>(p.quad[k].rope_length);
    Sm.noalias() += m * (t[k].rope.rho * t[k].rope.rho.transpose());
    cb2[k] = t[k].rope.d_a.squaredNorm();  // cos^2 beta
    rhs -= (t[k].rope.d_a * (f(a) / cb2[k]) + t[k].rope.d_b * f(a + 1)) / L;
  }
  const Vec3<S> acc = Sm.ldlt().solve(rhs);
  qdd.template segment<3>(qi::kXP) = acc;
  for (int k = 0; k < kNumQuads; ++k) {
    const int a = qi::alpha(k), e = qi::eta(k);
    const S m = cst<S>(p.quad[k].mass), L = cst<S>(p.quad[k].rope_length);
    const S mL = m * L, mLL = m * L * L;
    qdd(a) = (f(a) - mL * t[k].rope.d_a.dot(acc)) / (mLL * cb2[k]);
    qdd(a + 1) = (f(a + 1) - mL * t[k].rope.d_b.dot(acc)) / mLL;
    // eta_ddot = W^-1 I^-1 W^-T f_eta (for the model's own f_eta this equals
    // W^-1 (I^-1 (tau - Omega x I Omega) - Wdot eta_dot)).
    // W^-1 = [1, s_phi t_theta, c_phi t_theta; 0, c_phi, -s_phi; 0, s_phi/c_theta, c_phi/c_theta]
    const S cf = t[k].cphi, sf = t[k].sphi, st = t[k].stheta, ct = t[k].ctheta;
    const S fe0 = f(e), fe1 = f(e + 1), fe2 = f(e + 2);
    const Vec3<S> y(fe0,  // y = W^-T f_eta
                    (sf * fe0 * st + sf * fe2) / ct + cf * fe1,
                    (cf * fe0 * st + cf * fe2) / ct - sf * fe1);
    const Vec3<S> z = y.cwiseQuotient(quad_inertia<S>(p, k));
    qdd(e) = z(0) + (sf * z(1) + cf * z(2)) * st / ct;
    qdd(e + 1) = cf * z(1) - sf * z(2);
    qdd(e + 2) = (sf * z(1) + cf * z(2)) / ct;
  }
}

/// qddot(q, qdot, u).
template <typename S, typename DerivedU>
inline void accelerations(const Params& p, const VecQ<S>& q, const VecQ<S>& qd,
                          const Eigen::MatrixBase<DerivedU>& u, VecQ<S>& qdd) {
  QuadTerms<S> t[kNumQuads];
  for (int k = 0; k < kNumQuads; ++k) quad_terms<S>(p, q, qd, u, k, t[k]);
  VecQ<S> f;
  forcing<S>(p, t, f);
  accelerations<S>(p, t, f, qdd);
}

/// The 26-state vector field xdot = F(x, u) (eq. 9 order).
template <typename S, typename DerivedX, typename DerivedU>
inline void dynamics(const Params& p, const Eigen::MatrixBase<DerivedX>& x,
                     const Eigen::MatrixBase<DerivedU>& u, VecX<S>& xdot) {
  VecQ<S> q, qd, qdd;
  split_state<DerivedX, S>(x, q, qd);
  accelerations<S>(p, q, qd, u, qdd);
  join_state<S>(qd, qdd, xdot);
}

/// Rope tensions (positive = taut) from each quadrotor's Newton equation
///   m_k xi_Q_ddot = F_k - m_k g E3 - T_k rho_k   =>   T_k = rho_k . (F_k - m_k g E3 - m_k xi_Q_ddot)
template <typename S>
inline void rope_tensions(const Params& p, const QuadTerms<S> (&t)[kNumQuads],
                          const VecQ<S>& qdd, Eigen::Matrix<S, 2, 1>& T) {
  const Vec3<S> acc = qdd.template segment<3>(qi::kXP);
  for (int k = 0; k < kNumQuads; ++k) {
    const int a = qi::alpha(k);
    const S m = cst<S>(p.quad[k].mass), L = cst<S>(p.quad[k].rope_length);
    const Vec3<S> aq =
        acc + L * (t[k].rope.d_a * qdd(a) + t[k].rope.d_b * qdd(a + 1) + t[k].c);
    Vec3<S> r = t[k].force - m * aq;
    r(2) -= m * cst<S>(p.gravity);
    T(k) = t[k].rope.rho.dot(r);
  }
}

/// Accelerations and rope tensions at (q, qdot, u).
template <typename S, typename DerivedU>
inline void accelerations_and_tensions(const Params& p, const VecQ<S>& q, const VecQ<S>& qd,
                                       const Eigen::MatrixBase<DerivedU>& u, VecQ<S>& qdd,
                                       Eigen::Matrix<S, 2, 1>& T) {
  QuadTerms<S> t[kNumQuads];
  for (int k = 0; k < kNumQuads; ++k) quad_terms<S>(p, q, qd, u, k, t[k]);
  VecQ<S> f;
  forcing<S>(p, t, f);
  accelerations<S>(p, t, f, qdd);
  rope_tensions<S>(p, t, qdd, T);
}

// ---- external forces (wind drag, pushes) -----------------------------------------------
// Forces in the inertial frame acting at the payload and at each quadrotor's centre of mass
// (no moment about the centre). By virtual work, with xi_Q = xi_P + L rho(a):
//   delta W = F_P . delta xi_P + sum_k F_k . (delta xi_P + L J_k delta a_k)
//   =>  Q_P += F_P + sum_k F_k,   Q_a_k += L J_k^T F_k,   Q_eta unchanged,
// which is exactly how the rotor force F_k of quadrotor k enters (it acts at the same point),
// so F_k is added to QuadTerms::force; and the rope tension from quadrotor k's Newton
// equation, T_k = rho_k . (F_k + F_ext,k - m_k g E3 - m_k xi_Q_ddot), includes it too.
template <typename S>
struct ExternalForces {
  Vec3<S> payload = Vec3<S>::Zero();                      ///< on the payload [N]
  Vec3<S> quad[kNumQuads] = {Vec3<S>::Zero(), Vec3<S>::Zero()};  ///< on quadrotor k [N]
};

/// The per-quadrotor terms and the forcing f at (q, qdot, u) with external forces `ext`
/// (F_k added to the rotor force at the same point, F_P to the payload rows; see above).
template <typename S, typename DerivedU>
inline void terms_and_forcing(const Params& p, const VecQ<S>& q, const VecQ<S>& qd,
                              const Eigen::MatrixBase<DerivedU>& u, const ExternalForces<S>& ext,
                              QuadTerms<S> (&t)[kNumQuads], VecQ<S>& f) {
  for (int k = 0; k < kNumQuads; ++k) {
    quad_terms<S>(p, q, qd, u, k, t[k]);
    t[k].force += ext.quad[k];
  }
  forcing<S>(p, t, f);
  f.template segment<3>(qi::kXP) += ext.payload;
}

/// Accelerations and rope tensions at (q, qdot, u) with external forces `ext`.
template <typename S, typename DerivedU>
inline void accelerations_and_tensions(const Params& p, const VecQ<S>& q, const VecQ<S>& qd,
                                       const Eigen::MatrixBase<DerivedU>& u,
                                       const ExternalForces<S>& ext, VecQ<S>& qdd,
                                       Eigen::Matrix<S, 2, 1>& T) {
  QuadTerms<S> t[kNumQuads];
  VecQ<S> f;
  terms_and_forcing<S>(p, q, qd, u, ext, t, f);
  accelerations<S>(p, t, f, qdd);
  rope_tensions<S>(p, t, qdd, T);
}

/// qddot(q, qdot, u) with external forces `ext` (the accelerations of
/// accelerations_and_tensions above, without the tensions).
template <typename S, typename DerivedU>
inline void accelerations(const Params& p, const VecQ<S>& q, const VecQ<S>& qd,
                          const Eigen::MatrixBase<DerivedU>& u, const ExternalForces<S>& ext,
                          VecQ<S>& qdd) {
  QuadTerms<S> t[kNumQuads];
  VecQ<S> f;
  terms_and_forcing<S>(p, q, qd, u, ext, t, f);
  accelerations<S>(p, t, f, qdd);
}

/// xdot = F(x, u) with external forces `ext` (eq. 9 order).
template <typename S, typename DerivedX, typename DerivedU>
inline void dynamics(const Params& p, const Eigen::MatrixBase<DerivedX>& x,
                     const Eigen::MatrixBase<DerivedU>& u, const ExternalForces<S>& ext,
                     VecX<S>& xdot) {
  VecQ<S> q, qd, qdd;
  split_state<DerivedX, S>(x, q, qd);
  Eigen::Matrix<S, 2, 1> T;
  accelerations_and_tensions<S>(p, q, qd, u, ext, qdd, T);
  join_state<S>(qd, qdd, xdot);
}

/// Kinetic energy T of eq. (2).
template <typename S>
inline S kinetic_energy(const Params& p, const VecQ<S>& q, const VecQ<S>& qd) {
  const Vec3<S> vp = qd.template segment<3>(qi::kXP);
  S T = cst<S>(0.5 * p.payload_mass) * vp.squaredNorm();
  for (int k = 0; k < kNumQuads; ++k) {
    const int a = qi::alpha(k), e = qi::eta(k);
    RopeGeometry<S> g;
    rope_geometry<S>(q(a), q(a + 1), g);
    const Vec3<S> vq = vp + cst<S>(p.quad[k].rope_length) * (g.d_a * qd(a) + g.d_b * qd(a + 1));
    const Vec3<S> w = euler_rate_matrix<S>(q(e), q(e + 1)) * qd.template segment<3>(e);
    T += cst<S>(0.5 * p.quad[k].mass) * vq.squaredNorm() +
         S(0.5) * w.dot(quad_inertia<S>(p, k).cwiseProduct(w));
  }
  return T;
}

/// Potential energy U of eq. (2) (zero at z = 0).
template <typename S>
inline S potential_energy(const Params& p, const VecQ<S>& q) {
  const S g = cst<S>(p.gravity);
  S U = cst<S>(p.payload_mass) * g * q(qi::kZP);
  for (int k = 0; k < kNumQuads; ++k) U += cst<S>(p.quad[k].mass) * g * quad_position<S>(p, q, k)(2);
  return U;
}

// ---------------------------------------------------------------------------------------
// State checks (no exceptions: a status the caller turns into an error at its edge).

enum class StateStatus {
  kOk = 0,
  kNonFinite,          ///< a state or input entry is NaN or infinite
  kRopeSingular,       ///< |cos beta_k| below the margin (beta near +-90 deg)
  kAttitudeSingular,   ///< |cos theta_k| below the margin (theta near +-90 deg)
};

struct StateCheck {
  StateStatus status = StateStatus::kOk;
  int index = -1;  ///< offending entry: index in x (kNonFinite) or in q (singularities)
  bool ok() const { return status == StateStatus::kOk; }
};

/// Default distance from the singular angle: 5 degrees.
constexpr double kDefaultSingularMarginRad = 5.0 * kPi / 180.0;

inline const char* to_string(StateStatus s) {
  switch (s) {
    case StateStatus::kOk: return "ok";
    case StateStatus::kNonFinite: return "non-finite value";
    case StateStatus::kRopeSingular: return "rope angle beta near +-90 deg (coordinate singularity)";
    case StateStatus::kAttitudeSingular: return "pitch theta near +-90 deg (Euler singularity)";
  }
  return "unknown";
}

/// Checks a state x (26) for non-finite entries and the coordinate singularities
/// cos(beta_k) = 0 and cos(theta_k) = 0 within `margin` radians.
template <typename DerivedX>
inline StateCheck check_state(const Eigen::MatrixBase<DerivedX>& x,
                              double margin = kDefaultSingularMarginRad) {
  for (int i = 0; i < kNx; ++i)
    if (!std::isfinite(x(i))) return StateCheck{StateStatus::kNonFinite, i};
  const double lim = std::sin(margin);
  for (int k = 0; k < kNumQuads; ++k) {
    if (std::abs(std::cos(x(x_pos(qi::beta(k))))) < lim)
      return StateCheck{StateStatus::kRopeSingular, qi::beta(k)};
    if (std::abs(std::cos(x(x_pos(qi::eta(k) + 1)))) < lim)
      return StateCheck{StateStatus::kAttitudeSingular, qi::eta(k) + 1};
  }
  return StateCheck{};
}

/// Index of the first non-finite entry of u, or -1.
template <typename DerivedU>
inline int first_non_finite(const Eigen::MatrixBase<DerivedU>& v) {
  for (int i = 0; i < v.size(); ++i)
    if (!std::isfinite(v(i))) return i;
  return -1;
}

}  // namespace slungload
