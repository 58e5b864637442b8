#pragma once
// Closed-form Jacobian of the accelerations qdd(q, qdot, u) of model.hpp, differentiated by
// hand through the structure of the model instead of by dual numbers. Templated on the
// scalar; no heap. Checked against forward-mode autodiff (discrete.hpp's
// acceleration_jacobians_autodiff) to round-off in test/test_model_jacobian.cpp.
//
// Layout. qdd does not depend on xi_P or xi_P_dot (translation invariance), so the Jacobian
// is the 13 x 28 matrix  J = [dqdd/dq(3..12) | dqdd/dqdot(3..12) | dqdd/du]  (the columns
// of jac_q(i), jac_qd(i), jac_u(j)). The block structure is used throughout:
//   * the translational rows (xi_P_ddot, alpha_k_ddot, beta_k_ddot) depend on the rope
//     angles and rates of both quadrotors and on each quadrotor's total rotor force
//     F_k = R_k f_body,k(u_k) only (not on the attitude rates);
//   * the attitude rows of quadrotor k depend on phi_k, theta_k, eta_k_dot and u_k only.
//
// Translational rows. With rho_k and its angle derivatives (kinematics.hpp), the rope-frame
// identity rho_a rho_a^T / cos^2 b + rho_b rho_b^T = I - rho rho^T turns model.hpp's
// Schur-complement solve into
//   G_k   = F_k - m_k g E3 - m_k L_k c_k,    c_k = rho_aa ad^2 + 2 rho_ab ad bd + rho_bb bd^2
//   S     = m_P I + sum_k m_k rho_k rho_k^T,  S xi_P_ddot = -m_P g E3 + sum_k rho_k (rho_k . G_k)
//   e_k   = G_k - m_k xi_P_ddot,  T_k = rho_k . e_k   (the rope tension)
//   a_ddot = rho_a . e_k / (m_k L_k cos^2 b),   b_ddot = rho_b . e_k / (m_k L_k).
// A perturbation (d rho_k, d rho_a, d rho_b, d G_k, d cos^2 b) of one quadrotor's inputs gives
//   d xi_P_ddot = S^-1 [ d rho_k T_k + rho_k (d rho_k . e_k + rho_k . d G_k) ]
//   d e_j = d G_j - m_j d xi_P_ddot              (d G_j = 0 for the other quadrotor)
//   d a_ddot_j = (d rho_a . e_j + rho_a . d e_j) / (m L cos^2 b) - a_ddot_j d cos^2 b / cos^2 b
//   d b_ddot_j = (d rho_b . e_j + rho_b . d e_j) / (m L)
// for the seven directions of quadrotor k:
//   alpha: d rho = rho_a, d rho_a = rho_aa, d rho_b = rho_ab, d G = -m L c_a
//   beta:  d rho = rho_b, d rho_a = rho_ab, d rho_b = rho_bb, d G = -m L c_b,
//          d cos^2 b = -2 sin b cos b
//   alpha_dot: d G = -2 m L (rho_aa ad + rho_ab bd);  beta_dot: d G = -2 m L (rho_ab ad + rho_bb bd)
//   F_k (3): d G = E_i
// with c_a = -rho_a ad^2 + 2 rho_aab ad bd - rho_a bd^2, c_b = rho_aab ad^2 - 2 rho_a ad bd
// - rho_b bd^2 (rho_aaa = rho_abb = -rho_a, rho_bbb = -rho_b, rho_aab = [0, -ca sb, sa sb]).
// The attitude and input columns follow by the chain rule through F_k:
//   dF/d eta_i = (dR/d eta_i) f_body,   dF/du_j = R d f_body/du_j.
//
// Attitude rows (quadrotor k). eta_ddot = W^-1 z with z = I^-1 (tau - Omega x I Omega) - Wdot
// eta_dot, Omega = W eta_dot, Wdot eta_dot = phi_dot W_phi eta_dot + theta_dot W_theta eta_dot:
//   d eta_ddot = W^-1 (d z - d W eta_ddot)
//   d z = I^-1 (d tau - d Omega x I Omega - Omega x I d Omega) - d(Wdot eta_dot)
//   phi:   d W = W_phi,   d Omega = W_phi eta_dot,
//          d(Wdot eta_dot) = phi_dot W_phiphi eta_dot + theta_dot W_phitheta eta_dot
//   theta: d W = W_theta, d Omega = W_theta eta_dot,
//          d(Wdot eta_dot) = phi_dot W_phitheta eta_dot + theta_dot W_thetatheta eta_dot
//   eta_dot_i: d Omega = W E_i,
//          d(Wdot eta_dot) = [i = phi] W_phi eta_dot + phi_dot W_phi E_i
//                          + [i = theta] W_theta eta_dot + theta_dot W_theta E_i
//   u_j:   d tau = d tau / d u_j (eq. 4), the rest zero.  psi does not enter.
#include <Eigen/Core>

#include "slungload/model/model.hpp"

namespace slungload {

/// Number of (q, qdot, u) entries the accelerations depend on: q[3..12], qd[3..12], u.
constexpr int kNumAccelInputs = 2 * (kNq - 3) + kNu;
/// Column of dqdd/dq_i (i = 3..12), dqdd/dqdot_i (i = 3..12) and dqdd/du_j in the Jacobian.
constexpr int jac_q(int i) { return i - 3; }
constexpr int jac_qd(int i) { return kNq - 3 + i - 3; }
constexpr int jac_u(int j) { return 2 * (kNq - 3) + j; }

template <typename S>
using AccelJacobian = Eigen::Matrix<S, kNq, kNumAccelInputs>;
/// dT/d(q[3..12], qd[3..12], u) of the two rope tensions (rows T_1, T_2; the columns of
/// AccelJacobian).
template <typename S>
using TensionJacobian = Eigen::Matrix<S, kNumQuads, kNumAccelInputs>;

namespace detail {

/// Partial derivatives of R = Rz(psi) Ry(theta) Rx(phi) (kinematics.hpp rotation()).
template <typename S>
inline void rotation_partials(const S& cf, const S& sf, const S& ct, const S& st, const S& cp,
                              const S& sp, Mat3<S>& R_phi, Mat3<S>& R_theta, Mat3<S>& R_psi) {
  R_phi << S(0), cp * st * cf + sp * sf, -cp * st * sf + sp * cf,  //
      S(0), sp * st * cf - cp * sf, -sp * st * sf - cp * cf,       //
      S(0), ct * cf, -ct * sf;
  R_theta << -cp * st, cp * ct * sf, cp * ct * cf,  //
      -sp * st, sp * ct * sf, sp * ct * cf,         //
      -ct, -st * sf, -st * cf;
  R_psi << -sp * ct, -sp * st * sf - cp * cf, -sp * st * cf + cp * sf,  //
      cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf,          //
      S(0), S(0), S(0);
}

/// d f_body / d u_j and d tau / d u_j of quadrotor k (rotor_wrench_body, eq. 4).
template <typename S>
inline void rotor_wrench_partials(const Params& p, int k, const S& uj, int j, Vec3<S>& dfb,
                                  Vec3<S>& dtau) {
  const S kf = cst<S>(p.k_thrust), km = cst<S>(p.k_moment), L = cst<S>(p.quad[k].arm_length);
  const S two_u = S(2) * uj;  // d (w_j^2) / d u_j
  const S sx = j == 1 ? S(1) : (j == 3 ? S(-1) : S(0));   // w2 - w4
  const S sy = j == 0 ? S(1) : (j == 2 ? S(-1) : S(0));   // w1 - w3
  const S sz = (j == 0 || j == 2) ? S(1) : S(-1);         // w1 - w2 + w3 - w4
  if (p.drag_model == RotorDragModel::kPaperHubForces)
    dfb << two_u * km * sx, two_u * km * sy, two_u * kf;
  else
    dfb << S(0), S(0), two_u * kf;
  dtau << two_u * L * kf * sx, -two_u * L * kf * sy, two_u * L * km * sz;
}

}  // namespace detail

namespace detail {
template <typename S>
inline void acceleration_jacobian_impl(const Params& p, const VecQ<S>& q, const VecQ<S>& qd,
                                       const VecU<S>& u, const ExternalForces<S>* ext,
                                       VecQ<S>& qdd, AccelJacobian<S>& J,
                                       Eigen::Matrix<S, kNumQuads, 1>* T = nullptr,
                                       TensionJacobian<S>* JT = nullptr);
}  // namespace detail

/// qdd(q, qd, u) (bit for bit the value of accelerations()) and its closed-form Jacobian J
/// (13 x 28, columns jac_q / jac_qd / jac_u; see the top of this file).
template <typename S>
inline void acceleration_jacobian(const Params& p, const VecQ<S>& q, const VecQ<S>& qd,
                                  const VecU<S>& u, VecQ<S>& qdd, AccelJacobian<S>& J) {
  detail::acceleration_jacobian_impl<S>(p, q, qd, u, nullptr, qdd, J);
}

/// The same with constant Cartesian external forces `ext` (model.hpp ExternalForces; bit for
/// bit the value of accelerations(p, q, qd, u, ext, qdd)). Still the EXACT Jacobian: a
/// constant force does change it through the rope geometry (the quadrotor force enters by
/// Q_a = L J_k(a)^T F_ext,k, and the payload force through S(a)^-1), and both are taken:
///   - F_ext,k is added to the rotor force F_k in G_k (so T_k, e_k carry it, and every
///     alpha/beta direction differentiates rho_k . G_k with it), but NOT to the chain rule
///     dF_k/d eta = (dR/d eta) f_body, dF_k/du = R df_body/du (it does not rotate with the
///     quadrotor nor depend on u);
///   - F_ext,P joins the constant -m_P g E3 on the right of S xi_P_ddot = ..., which the
///     directions already differentiate through xi_P_ddot (e_k = G_k - m_k xi_P_ddot).
/// test_model_jacobian checks it against autodiff of accelerations() with ext.
template <typename S>
inline void acceleration_jacobian(const Params& p, const VecQ<S>& q, const VecQ<S>& qd,
                                  const VecU<S>& u, const ExternalForces<S>& ext, VecQ<S>& qdd,
                                  AccelJacobian<S>& J) {
  detail::acceleration_jacobian_impl<S>(p, q, qd, u, &ext, qdd, J);
}

/// The rope tensions T (bit for bit those of accelerations_and_tensions(), with `ext` when
/// not null) and their closed-form Jacobian JT (2 x 28, the columns of AccelJacobian):
/// with T_k = rho_k . e_k (top of this file), every direction of quadrotor k gives
///   d T_j = [j = k] d rho_k . e_j + rho_j . d e_j,   d e_j = [j = k] d G_k - m_j d xi_P_ddot,
/// the same directions as the accelerations (the attitude rates do not enter T). The cost is
/// that of acceleration_jacobian (whose J comes out too). Checked against autodiff of
/// accelerations_and_tensions() in test_model_jacobian.cpp.
template <typename S>
inline void tension_jacobian(const Params& p, const VecQ<S>& q, const VecQ<S>& qd,
                             const VecU<S>& u, const ExternalForces<S>* ext, VecQ<S>& qdd,
                             AccelJacobian<S>& J, Eigen::Matrix<S, kNumQuads, 1>& T,
                             TensionJacobian<S>& JT) {
  detail::acceleration_jacobian_impl<S>(p, q, qd, u, ext, qdd, J, &T, &JT);
}

namespace detail {
template <typename S>
inline void acceleration_jacobian_impl(const Params& p, const VecQ<S>& q, const VecQ<S>& qd,
                                       const VecU<S>& u, const ExternalForces<S>* ext,
                                       VecQ<S>& qdd, AccelJacobian<S>& J,
                                       Eigen::Matrix<S, kNumQuads, 1>* T_out,
                                       TensionJacobian<S>* JT) {
  using std::cos;
  using std::sin;
  QuadTerms<S> t[kNumQuads];
  for (int k = 0; k < kNumQuads; ++k) {
    quad_terms<S>(p, q, qd, u, k, t[k]);
    if (ext != nullptr) t[k].force += ext->quad[k];
  }
  VecQ<S> f;
  forcing<S>(p, t, f);
  if (ext != nullptr) f.template segment<3>(qi::kXP) += ext->payload;
  accelerations<S>(p, t, f, qdd);
  J.setZero();
  if (T_out != nullptr) rope_tensions<S>(p, t, qdd, *T_out);
  if (JT != nullptr) JT->setZero();

  // ---- translational rows -------------------------------------------------------------
  const S g = cst<S>(p.gravity);
  const Vec3<S> acc = qdd.template segment<3>(qi::kXP);
  Mat3<S> Sm = Mat3<S>::Identity() * cst<S>(p.payload_mass);
  Vec3<S> G[kNumQuads], e[kNumQuads];
  S T[kNumQuads], cb2[kNumQuads], mL[kNumQuads], mass[kNumQuads];
  for (int k = 0; k < kNumQuads; ++k) {
    const RopeGeometry<S>& r = t[k].rope;
    mass[k] = cst<S>(p.quad[k].mass);
    mL[k] = mass[k] * cst<S>(p.quad[k].rope_length);
    Sm.noalias() += mass[k] * (r.rho * r.rho.transpose());
    G[k] = t[k].force - mL[k] * t[k].c;
    G[k](2) -= mass[k] * g;
    e[k] = G[k] - mass[k] * acc;
    T[k] = r.rho.dot(e[k]);
    cb2[k] = r.d_a.squaredNorm();
  }
  const Mat3<S> Sinv = Sm.inverse();
  // translational output rows in q: xi_P (0..2), alpha_1, beta_1, alpha_2, beta_2
  constexpr int kRows[7] = {qi::kXP, qi::kYP, qi::kZP, qi::alpha(0), qi::beta(0),
                            qi::alpha(1), qi::beta(1)};
  using Vec7 = Eigen::Matrix<S, 7, 1>;
  using Vec2 = Eigen::Matrix<S, kNumQuads, 1>;
  for (int k = 0; k < kNumQuads; ++k) {
    const RopeGeometry<S>& r = t[k].rope;
    const int a = qi::alpha(k), b = qi::beta(k), ek = qi::eta(k);
    const S ad = qd(a), bd = qd(b);
    const S sa = sin(q(a)), ca = cos(q(a)), sb = sin(q(b)), cb = cos(q(b));
    const Vec3<S> r_aab(S(0), -ca * sb, sa * sb);
    const Vec3<S> c_a = -r.d_a * (ad * ad) + r_aab * (S(2) * ad * bd) - r.d_a * (bd * bd);
    const Vec3<S> c_b = r_aab * (ad * ad) - r.d_a * (S(2) * ad * bd) - r.d_b * (bd * bd);

    // One direction of quadrotor k: returns the 7 translational-row derivatives (and, into
    // dT, those of the two tensions).
    const auto direction = [&](const Vec3<S>& d_rho, const Vec3<S>& d_rho_a,
                               const Vec3<S>& d_rho_b, const Vec3<S>& d_G, const S& d_cb2,
                               Vec2& dT) {
      const Vec3<S> rr = d_rho * T[k] + r.rho * (d_rho.dot(e[k]) + r.rho.dot(d_G));
      const Vec3<S> d_acc = Sinv * rr;
      Vec7 out;
      out.template head<3>() = d_acc;
      for (int j = 0; j < kNumQuads; ++j) {
        const RopeGeometry<S>& rj = t[j].rope;
        Vec3<S> d_e = -mass[j] * d_acc;
        S na = S(0), nb = S(0);
        if (j == k) {
          d_e += d_G;
          na = d_rho_a.dot(e[j]);
          nb = d_rho_b.dot(e[j]);
        }
        const int ja = qi::alpha(j);
        S dda = (na + rj.d_a.dot(d_e)) / (mL[j] * cb2[j]);
        if (j == k) dda -= qdd(ja) * d_cb2 / cb2[j];
        out(3 + 2 * j) = dda;
        out(4 + 2 * j) = (nb + rj.d_b.dot(d_e)) / mL[j];
        dT(j) = rj.rho.dot(d_e) + (j == k ? d_rho.dot(e[j]) : S(0));
      }
      return out;
    };
    const Vec3<S> zero = Vec3<S>::Zero();
    Vec2 dT_alpha, dT_beta, dT_alpha_dot, dT_beta_dot;
    const Vec7 d_alpha = direction(r.d_a, r.d_aa, r.d_ab, -mL[k] * c_a, S(0), dT_alpha);
    const Vec7 d_beta =
        direction(r.d_b, r.d_ab, r.d_bb, -mL[k] * c_b, S(-2) * sb * cb, dT_beta);
    const Vec7 d_alpha_dot = direction(
        zero, zero, zero, (S(-2) * mL[k]) * (r.d_aa * ad + r.d_ab * bd), S(0), dT_alpha_dot);
    const Vec7 d_beta_dot = direction(
        zero, zero, zero, (S(-2) * mL[k]) * (r.d_ab * ad + r.d_bb * bd), S(0), dT_beta_dot);
    Eigen::Matrix<S, 7, 3> dF;  // d(rows) / d F_k
    Eigen::Matrix<S, kNumQuads, 3> dT_dF;
    for (int i = 0; i < 3; ++i) {
      Vec2 dTi;
      dF.col(i) = direction(zero, zero, zero, Vec3<S>::Unit(i), S(0), dTi);
      dT_dF.col(i) = dTi;
    }

    // chain rule through F_k = R_k f_body(u_k)
    Vec3<S> fb, tau_unused;
    rotor_wrench_body<S>(p, k, u, fb, tau_unused);
    Mat3<S> R_phi, R_theta, R_psi;
    const S cp = cos(q(ek + 2)), sp = sin(q(ek + 2));
    rotation_partials<S>(t[k].cphi, t[k].sphi, t[k].ctheta, t[k].stheta, cp, sp, R_phi,
                                 R_theta, R_psi);
    Mat3<S> dF_deta;
    dF_deta.col(0) = R_phi * fb;
    dF_deta.col(1) = R_theta * fb;
    dF_deta.col(2) = R_psi * fb;
    const Eigen::Matrix<S, 7, 3> d_eta = dF * dF_deta;
    Eigen::Matrix<S, 3, kRotorsPerQuad> dF_du, dtau_du;
    for (int j = 0; j < kRotorsPerQuad; ++j) {
      Vec3<S> dfb, dtau;
      rotor_wrench_partials<S>(p, k, u(u_rotor(k, j)), j, dfb, dtau);
      dF_du.col(j) = t[k].R * dfb;
      dtau_du.col(j) = dtau;
    }
    const Eigen::Matrix<S, 7, kRotorsPerQuad> d_u = dF * dF_du;
    if (JT != nullptr) {
      JT->col(jac_q(a)) = dT_alpha;
      JT->col(jac_q(b)) = dT_beta;
      JT->col(jac_qd(a)) = dT_alpha_dot;
      JT->col(jac_qd(b)) = dT_beta_dot;
      JT->template middleCols<3>(jac_q(ek)) = dT_dF * dF_deta;
      for (int j = 0; j < kRotorsPerQuad; ++j)
        JT->col(jac_u(u_rotor(k, j))) = dT_dF * dF_du.col(j);
    }
    for (int row = 0; row < 7; ++row) {
      const int i = kRows[row];
      J(i, jac_q(a)) = d_alpha(row);
      J(i, jac_q(b)) = d_beta(row);
      J(i, jac_qd(a)) = d_alpha_dot(row);
      J(i, jac_qd(b)) = d_beta_dot(row);
      for (int c = 0; c < 3; ++c) J(i, jac_q(ek + c)) = d_eta(row, c);
      for (int j = 0; j < kRotorsPerQuad; ++j) J(i, jac_u(u_rotor(k, j))) = d_u(row, j);
    }

    // ---- attitude rows of quadrotor k ---------------------------------------------------
    const S cf = t[k].cphi, sf = t[k].sphi, ct = t[k].ctheta, st = t[k].stheta;
    const Vec3<S> eta_d = qd.template segment<3>(ek);
    const Vec3<S> eta_dd = qdd.template segment<3>(ek);
    const S fd = eta_d(0), td = eta_d(1);
    const Vec3<S> I = quad_inertia<S>(p, k);
    const Vec3<S>& Om = t[k].omega;
    const Vec3<S> IOm = I.cwiseProduct(Om);
    Mat3<S> W_f, W_t, W_ff, W_ft, W_tt, Winv;
    W_f << S(0), S(0), S(0), S(0), -sf, cf * ct, S(0), -cf, -sf * ct;
    W_t << S(0), S(0), -ct, S(0), S(0), -sf * st, S(0), S(0), -cf * st;
    W_ff << S(0), S(0), S(0), S(0), -cf, -sf * ct, S(0), sf, -cf * ct;
    W_ft << S(0), S(0), S(0), S(0), S(0), -cf * st, S(0), S(0), sf * st;
    W_tt << S(0), S(0), st, S(0), S(0), -sf * ct, S(0), S(0), -cf * ct;
    Winv << S(1), sf * st / ct, cf * st / ct, S(0), cf, -sf, S(0), sf / ct, cf / ct;
    const Vec3<S> Wf_ed = W_f * eta_d, Wt_ed = W_t * eta_d;
    // d z for a rate perturbation d Omega (and a bias perturbation d_bias)
    const auto dz_of = [&](const Vec3<S>& d_om, const Vec3<S>& d_bias) {
      return Vec3<S>((-(d_om.cross(IOm) + Om.cross(I.cwiseProduct(d_om)))).cwiseQuotient(I) -
                     d_bias);
    };
    const Vec3<S> dz_phi = dz_of(Wf_ed, fd * (W_ff * eta_d) + td * (W_ft * eta_d));
    const Vec3<S> dz_theta = dz_of(Wt_ed, fd * (W_ft * eta_d) + td * (W_tt * eta_d));
    const Vec3<S> dd_phi = Winv * (dz_phi - W_f * eta_dd);
    const Vec3<S> dd_theta = Winv * (dz_theta - W_t * eta_dd);
    Mat3<S> dd_rate;
    for (int i = 0; i < 3; ++i) {
      Vec3<S> d_bias = fd * W_f.col(i) + td * W_t.col(i);
      if (i == 0) d_bias += Wf_ed;
      if (i == 1) d_bias += Wt_ed;
      dd_rate.col(i) = Winv * dz_of(t[k].W.col(i), d_bias);
    }
    const Eigen::Matrix<S, 3, kRotorsPerQuad> dd_u = Winv * (I.cwiseInverse().asDiagonal() * dtau_du);
    for (int row = 0; row < 3; ++row) {
      const int i = ek + row;
      J(i, jac_q(ek)) = dd_phi(row);
      J(i, jac_q(ek + 1)) = dd_theta(row);
      for (int c = 0; c < 3; ++c) J(i, jac_qd(ek + c)) = dd_rate(row, c);
      for (int j = 0; j < kRotorsPerQuad; ++j) J(i, jac_u(u_rotor(k, j))) = dd_u(row, j);
    }
  }
}
}  // namespace detail

}  // namespace slungload
