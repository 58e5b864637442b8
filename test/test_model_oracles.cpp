// Independent oracles for the hand-derived model of include/slungload/model/model.hpp.
//
// Nothing here asserts a number copied from the model's own output. The oracle is a second,
// deliberately naive model written in this file straight from section 2 of the paper:
//   * positions only (eqs. 1 and 5): xi_P, xi_Q^k = xi_P + L_r rho^k, the four rotor hubs
//     xi_j^k = xi_Q^k +- L_Q e_{1,2}^k, with R = Rz(psi) Ry(theta) Rx(phi) built as a product
//     of elementary rotations;
//   * velocities by forward-mode autodiff IN TIME along q(t) = q + t qdot (a one-direction
//     AutoDiffScalar), never by a hand-written Jacobian;
//   * Omega = W(eta) eta_dot with W typed in again from eq. (1);
//   * T and U of eq. (2); the Euler-Lagrange terms by nested (second-order) autodiff of
//     L = T - U with respect to z = (q, qdot);
//   * generalised forces from the virtual power P = sum_j F_j . xi_j_dot (+ tau . omega for
//     a pure torque), Q = dP/dqdot, with the rotor forces of eq. (4) typed in again.
//
// Tolerances are stated next to each assertion with their reasoning: the oracle and the
// model are two exact computations of the same quantity, so the differences are rounding
// only, bounded by a small multiple of the unit round-off times the magnitude of the terms
// that are summed (cancellation included) and, for a linear solve, times the condition
// number of M in its natural (diagonally scaled) metric. Every test prints the worst
// |error| / tolerance it saw ("[ margin ]" lines), so the slack of each bound is visible.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <Eigen/LU>
#include <unsupported/Eigen/AutoDiff>

#include "slungload/model/kinematics.hpp"
#include "slungload/model/model.hpp"
#include "slungload/model/params.hpp"
#include "slungload/model/state.hpp"

namespace {

using namespace slungload;

constexpr double kEps = std::numeric_limits<double>::epsilon();

// ---------------------------------------------------------------------------------------
// Random states, portable: mt19937_64 is fully specified by the standard, the mapping to
// [lo, hi) below is written out (std::uniform_real_distribution is not portable).

class Rng {
 public:
  explicit Rng(std::uint64_t seed) : gen_(seed) {}
  double uniform(double lo, double hi) {
    const double u01 = static_cast<double>(gen_() >> 11) * 0x1.0p-53;
    return lo + (hi - lo) * u01;
  }

 private:
  std::mt19937_64 gen_;
};

struct Sample {
  VectorQ q, qd;
  VectorU u;
};

/// A state away from the coordinate singularities: |beta| <= 1.2 rad (69 deg),
/// |phi|, |theta| <= 0.9 rad (52 deg), with generous rates and rotor speeds.
Sample random_sample(Rng& r) {
  Sample s;
  for (int i = 0; i < 3; ++i) {
    s.q(i) = r.uniform(-3.0, 3.0);
    s.qd(i) = r.uniform(-2.0, 2.0);
  }
  for (int k = 0; k < kNumQuads; ++k) {
    const int a = qi::alpha(k), e = qi::eta(k);
    s.q(a) = r.uniform(0.2, kPi - 0.2);
    s.q(a + 1) = r.uniform(-1.2, 1.2);
    s.q(e) = r.uniform(-0.9, 0.9);
    s.q(e + 1) = r.uniform(-0.9, 0.9);
    s.q(e + 2) = r.uniform(-3.0, 3.0);
    s.qd(a) = r.uniform(-2.0, 2.0);
    s.qd(a + 1) = r.uniform(-2.0, 2.0);
    for (int i = 0; i < 3; ++i) s.qd(e + i) = r.uniform(-3.0, 3.0);
  }
  for (int j = 0; j < kNu; ++j) s.u(j) = r.uniform(200.0, 900.0);
  return s;
}

/// Table 2 (symmetric) and a deliberately asymmetric set that exposes index mix-ups.
Params paper_params() { return Params{}; }
Params asymmetric_params() {
  Params p;
  p.payload_mass = 0.31;
  p.quad[0].mass = 0.55;
  p.quad[0].inertia = {4.4e-3, 5.1e-3, 8.8e-3};
  p.quad[0].arm_length = 0.17;
  p.quad[0].rope_length = 1.0;
  p.quad[1].mass = 0.72;
  p.quad[1].inertia = {6.0e-3, 3.9e-3, 1.1e-2};
  p.quad[1].arm_length = 0.21;
  p.quad[1].rope_length = 1.35;
  p.k_thrust = 3.3e-6;
  p.k_moment = 9.1e-7;
  return p;
}

// ---------------------------------------------------------------------------------------
// The oracle: kinematics of eqs. (1), (5) typed in again, on any scalar T.

namespace oracle {

/// A constant of scalar type T, built level by level: nested AutoDiffScalar types cannot be
/// constructed from a double in one implicit conversion.
template <typename T>
struct ConstantOf {
  static T make(double v) { return T(v); }
};
template <typename D>
struct ConstantOf<Eigen::AutoDiffScalar<D>> {
  using A = Eigen::AutoDiffScalar<D>;
  using Inner = typename D::Scalar;
  static A make(double v) {
    A a;
    a.value() = ConstantOf<Inner>::make(v);
    for (Eigen::Index i = 0; i < a.derivatives().size(); ++i)
      a.derivatives()(i) = ConstantOf<Inner>::make(0.0);
    return a;
  }
};
template <typename T>
T cnst(double v) {
  return ConstantOf<T>::make(v);
}

template <typename T>
Vec3<T> rho(const T& a, const T& b) {  // eq. (1)
  using std::cos;
  using std::sin;
  return Vec3<T>(-sin(b), -cos(a) * cos(b), sin(a) * cos(b));
}

template <typename T>
Mat3<T> rot_x(const T& t) {
  using std::cos;
  using std::sin;
  Mat3<T> m;
  m << cnst<T>(1), cnst<T>(0), cnst<T>(0), cnst<T>(0), cos(t), -sin(t), cnst<T>(0), sin(t), cos(t);
  return m;
}
template <typename T>
Mat3<T> rot_y(const T& t) {
  using std::cos;
  using std::sin;
  Mat3<T> m;
  m << cos(t), cnst<T>(0), sin(t), cnst<T>(0), cnst<T>(1), cnst<T>(0), -sin(t), cnst<T>(0), cos(t);
  return m;
}
template <typename T>
Mat3<T> rot_z(const T& t) {
  using std::cos;
  using std::sin;
  Mat3<T> m;
  m << cos(t), -sin(t), cnst<T>(0), sin(t), cos(t), cnst<T>(0), cnst<T>(0), cnst<T>(0), cnst<T>(1);
  return m;
}

/// Body -> inertial, Z-Y-X Euler angles (table 1): R = Rz(psi) Ry(theta) Rx(phi).
template <typename T>
Mat3<T> rot(const VecQ<T>& q, int k) {
  const int e = qi::eta(k);
  const Mat3<T> zy = rot_z<T>(q(e + 2)) * rot_y<T>(q(e + 1));
  return zy * rot_x<T>(q(e));
}

/// Eq. (1): Omega = W eta_dot.
template <typename T>
Mat3<T> w_matrix(const T& phi, const T& theta) {
  using std::cos;
  using std::sin;
  Mat3<T> w;
  w << cnst<T>(1), cnst<T>(0), -sin(theta),                    //
      cnst<T>(0), cos(phi), sin(phi) * cos(theta),        //
      cnst<T>(0), -sin(phi), cos(phi) * cos(theta);
  return w;
}

template <typename T>
Vec3<T> payload(const VecQ<T>& q) {
  return Vec3<T>(q(0), q(1), q(2));
}

template <typename T>
Vec3<T> quad(const Params& p, const VecQ<T>& q, int k) {
  const Vec3<T> r = rho<T>(q(qi::alpha(k)), q(qi::beta(k)));
  return payload<T>(q) + r * cnst<T>(p.quad[k].rope_length);
}

/// Eq. (5): hubs at +L e1, +L e2, -L e1, -L e2 (e_i = columns of R).
template <typename T>
Vec3<T> hub(const Params& p, const VecQ<T>& q, int k, int j) {
  const Mat3<T> R = rot<T>(q, k);
  const T L = cnst<T>(p.quad[k].arm_length);
  const Vec3<T> c = quad<T>(p, q, k);
  switch (j) {
    case 0: return c + R.col(0) * L;
    case 1: return c + R.col(1) * L;
    case 2: return c - R.col(0) * L;
    default: return c - R.col(1) * L;
  }
}

// --- forward-mode autodiff in time -----------------------------------------------------

/// One derivative direction (time) over the scalar S.
template <typename S>
using Dt = Eigen::AutoDiffScalar<Eigen::Matrix<S, 1, 1>>;

/// q(t) = q + t qdot, seeded at t = 0.
template <typename S>
VecQ<Dt<S>> path(const VecQ<S>& q, const VecQ<S>& qd) {
  VecQ<Dt<S>> x;
  for (int i = 0; i < kNq; ++i) {
    x(i).value() = q(i);
    x(i).derivatives()(0) = qd(i);
  }
  return x;
}

template <typename S>
Vec3<S> rate(const Vec3<Dt<S>>& x) {
  return Vec3<S>(x(0).derivatives()(0), x(1).derivatives()(0), x(2).derivatives()(0));
}
template <typename S>
Mat3<S> rate(const Mat3<Dt<S>>& x) {
  Mat3<S> m;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) m(i, j) = x(i, j).derivatives()(0);
  return m;
}
template <typename S>
Mat3<S> value(const Mat3<Dt<S>>& x) {
  Mat3<S> m;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) m(i, j) = x(i, j).value();
  return m;
}

template <typename S>
S dot3(const Vec3<S>& a, const Vec3<S>& b) {
  S s = a(0) * b(0);
  s += a(1) * b(1);
  s += a(2) * b(2);
  return s;
}

/// Kinetic and potential energy of eq. (2), velocities by autodiff in time.
template <typename S>
void energies(const Params& p, const VecQ<S>& q, const VecQ<S>& qd, S& T, S& U) {
  const VecQ<Dt<S>> x = path<S>(q, qd);
  const Vec3<S> vp = rate<S>(payload<Dt<S>>(x));
  T = S(0.5 * p.payload_mass) * dot3<S>(vp, vp);
  U = S(p.payload_mass * p.gravity) * q(2);
  for (int k = 0; k < kNumQuads; ++k) {
    const Vec3<Dt<S>> xq = quad<Dt<S>>(p, x, k);
    const Vec3<S> vq = rate<S>(xq);
    const int e = qi::eta(k);
    const Vec3<S> eta_d(qd(e), qd(e + 1), qd(e + 2));
    const Vec3<S> om = w_matrix<S>(q(e), q(e + 1)) * eta_d;
    const Vec3<S> I(S(p.quad[k].inertia[0]), S(p.quad[k].inertia[1]), S(p.quad[k].inertia[2]));
    T += S(0.5 * p.quad[k].mass) * dot3<S>(vq, vq);
    T += S(0.5) * (I(0) * om(0) * om(0) + I(1) * om(1) * om(1) + I(2) * om(2) * om(2));
    U += S(p.quad[k].mass * p.gravity) * xq(2).value();
  }
}

/// Rotor forces of eq. (4) in the inertial frame, per hub, and the pure yaw torque
/// (inertial) used by kPureYawTorque instead of the horizontal hub forces.
struct RotorLoads {
  Vec3<double> force[kNumQuads][kRotorsPerQuad];
  Vec3<double> pure_torque[kNumQuads];
};

RotorLoads rotor_loads(const Params& p, const VectorQ& q, const VectorU& u) {
  RotorLoads l;
  for (int k = 0; k < kNumQuads; ++k) {
    const Mat3<double> R = rot<double>(q, k);
    const Vector3 e1 = R.col(0), e2 = R.col(1), e3 = R.col(2);
    double w2[4];
    for (int j = 0; j < 4; ++j) w2[j] = u(u_rotor(k, j)) * u(u_rotor(k, j));
    const bool hub_forces = p.drag_model == RotorDragModel::kPaperHubForces;
    const double km = hub_forces ? p.k_moment : 0.0;
    l.force[k][0] = p.k_thrust * w2[0] * e3 + km * w2[0] * e2;
    l.force[k][1] = p.k_thrust * w2[1] * e3 + km * w2[1] * e1;
    l.force[k][2] = p.k_thrust * w2[2] * e3 - km * w2[2] * e2;
    l.force[k][3] = p.k_thrust * w2[3] * e3 - km * w2[3] * e1;
    l.pure_torque[k] = hub_forces ? Vector3::Zero().eval()
                                  : Vector3(p.quad[k].arm_length * p.k_moment *
                                            (w2[0] - w2[1] + w2[2] - w2[3]) * e3);
  }
  return l;
}

/// Inertial angular velocity from R^T-free kinematics: [omega]_x = Rdot R^T.
template <typename S>
Vec3<S> inertial_rate(const Mat3<Dt<S>>& Rt) {
  const Mat3<S> Om = rate<S>(Rt) * value<S>(Rt).transpose();
  return Vec3<S>(Om(2, 1), Om(0, 2), Om(1, 0));
}

/// Virtual power of the rotor loads at (q, qdot): sum F_j . xi_j_dot + tau . omega.
/// Loads are evaluated at q and held fixed (they are the applied forces of eq. 6).
template <typename S>
S rotor_power(const Params& p, const RotorLoads& l, const VectorQ& q0, const VecQ<S>& qd) {
  const VecQ<S> q = q0.cast<S>();
  const VecQ<Dt<S>> x = path<S>(q, qd);
  S P(0.0);
  for (int k = 0; k < kNumQuads; ++k) {
    for (int j = 0; j < kRotorsPerQuad; ++j) {
      const Vec3<S> v = rate<S>(hub<Dt<S>>(p, x, k, j));
      P += dot3<S>(l.force[k][j].cast<S>(), v);
    }
    const Vec3<S> w = inertial_rate<S>(rot<Dt<S>>(x, k));
    P += dot3<S>(l.pure_torque[k].cast<S>(), w);
  }
  return P;
}

/// Q = dP/dqdot (P is linear in qdot), by first-order autodiff.
VectorQ generalized_forces(const Params& p, const VectorQ& q, const VectorU& u) {
  using A = Eigen::AutoDiffScalar<Eigen::Matrix<double, kNq, 1>>;
  VecQ<A> qd;
  for (int i = 0; i < kNq; ++i) qd(i) = A(0.0, kNq, i);
  const A P = rotor_power<A>(p, rotor_loads(p, q, u), q, qd);
  return P.derivatives();
}

// --- Euler-Lagrange terms by second-order autodiff of L = T - U --------------------------
// Inner level: first derivatives over z = (q, qdot) (26); outer level: derivatives over
// qdot only (13), which is all the Euler-Lagrange equations need: d2T/dqdot dz.

constexpr int kNz = 2 * kNq;
using Ad1 = Eigen::AutoDiffScalar<Eigen::Matrix<double, kNz, 1>>;
using Ad2 = Eigen::AutoDiffScalar<Eigen::Matrix<Ad1, kNq, 1>>;

struct LagrangeTerms {
  double T = 0, U = 0;
  Eigen::Matrix<double, kNz, 1> grad_T, grad_U;  ///< d/dz
  Eigen::Matrix<double, kNq, kNz> hess_T;        ///< d^2 T / dqdot dz
  MatrixQ M() const { return hess_T.block<kNq, kNq>(0, kNq); }
  /// (d^2 T / dqdot dq) qdot = d/dt (dT/dqdot) at qddot = 0.
  VectorQ mixed(const VectorQ& qd) const { return hess_T.block<kNq, kNq>(0, 0) * qd; }
};

LagrangeTerms lagrange_terms(const Params& p, const VectorQ& q, const VectorQ& qd) {
  VecQ<Ad2> zq, zqd;
  for (int i = 0; i < kNq; ++i) {
    zq(i).value() = Ad1(q(i), kNz, i);
    zqd(i).value() = Ad1(qd(i), kNz, kNq + i);
    for (int j = 0; j < kNq; ++j) {
      zq(i).derivatives()(j) = Ad1(0.0);
      zqd(i).derivatives()(j) = Ad1(i == j ? 1.0 : 0.0);
    }
  }
  Ad2 T, U;
  energies<Ad2>(p, zq, zqd, T, U);
  LagrangeTerms r;
  r.T = T.value().value();
  r.U = U.value().value();
  r.grad_T = T.value().derivatives();
  r.grad_U = U.value().derivatives();
  for (int i = 0; i < kNq; ++i) r.hess_T.row(i) = T.derivatives()(i).derivatives().transpose();
  return r;
}

/// f = Q - d/dt(dT/dqdot)|_{qddot=0} + dT/dq - dU/dq, with
/// d/dt(dT/dqdot)|_{qddot=0} = (d^2 T / dqdot dq) qdot.
struct ForcingTerms {
  VectorQ f, Q, mixed, dTdq, dUdq;
  /// Sum of the magnitudes of the four terms: the rounding scale of f, component-wise.
  VectorQ scale() const {
    return Q.cwiseAbs() + mixed.cwiseAbs() + dTdq.cwiseAbs() + dUdq.cwiseAbs();
  }
};

ForcingTerms forcing(const Params& p, const LagrangeTerms& lt, const VectorQ& q,
                     const VectorQ& qd, const VectorU& u) {
  ForcingTerms t;
  t.Q = generalized_forces(p, q, u);
  t.mixed = lt.mixed(qd);
  t.dTdq = lt.grad_T.head<kNq>();
  t.dUdq = lt.grad_U.head<kNq>();
  t.f = t.Q - t.mixed + t.dTdq - t.dUdq;
  return t;
}

}  // namespace oracle

// ---------------------------------------------------------------------------------------
// Small helpers.

MatrixQ model_M(const Params& p, const VectorQ& q) {
  MatrixQ M;
  mass_matrix<double>(p, q, M);
  return M;
}
VectorQ model_f(const Params& p, const Sample& s) {
  VectorQ f;
  forcing<double>(p, s.q, s.qd, s.u, f);
  return f;
}
VectorQ model_qdd(const Params& p, const Sample& s) {
  VectorQ qdd;
  accelerations<double>(p, s.q, s.qd, s.u, qdd);
  return qdd;
}

/// Both parameter sets, both drag models.
std::vector<Params> all_params() {
  std::vector<Params> v;
  for (const Params& base : {paper_params(), asymmetric_params()})
    for (RotorDragModel m : {RotorDragModel::kPaperHubForces, RotorDragModel::kPureYawTorque}) {
      Params p = base;
      p.drag_model = m;
      v.push_back(p);
    }
  return v;
}

constexpr int kSamples = 25;

/// Smallest Cholesky pivot of a symmetric matrix relative to its diagonal, min_i
/// l_ii^2 / a_ii: in (0, 1] exactly when the matrix is positive definite (plain
/// column-by-column Cholesky, written out to stay independent of the solvers under test).
double cholesky_min_pivot_ratio(const MatrixQ& A) {
  MatrixQ L = MatrixQ::Zero();
  double worst = 1.0;
  for (int j = 0; j < kNq; ++j) {
    double d = A(j, j);
    for (int k = 0; k < j; ++k) d -= L(j, k) * L(j, k);
    worst = std::min(worst, d / A(j, j));
    if (!(d > 0.0)) return worst;
    L(j, j) = std::sqrt(d);
    for (int i = j + 1; i < kNq; ++i) {
      double s = A(i, j);
      for (int k = 0; k < j; ++k) s -= L(i, k) * L(j, k);
      L(i, j) = s / L(j, j);
    }
  }
  return worst;
}

/// Worst ratio |error| / tolerance seen by a test, printed and recorded as a property so
/// the margin of every tolerance is visible in the test log (and in --gtest_output=xml).
class Margin {
 public:
  explicit Margin(const char* what) : what_(what) {}
  /// Records and returns |a - b|, for use as CHECK_CLOSE(margin, a, b, tol).
  double add(double a, double b, double tol) {
    const double err = std::abs(a - b);
    const double ratio = tol > 0 && std::isfinite(err) ? err / tol : (err == 0 ? 0.0 : 1e300);
    worst_ = std::max(worst_, ratio);
    return err;
  }
  ~Margin() {
    std::printf("[ margin   ] %s: worst |err|/tol = %.3g\n", what_, worst_);
    ::testing::Test::RecordProperty(what_, std::to_string(worst_));
  }

 private:
  const char* what_;
  double worst_ = 0.0;
};

// |a - b| <= tol, recording the margin; the failure message shows a, b and tol.
#define CHECK_CLOSE(margin, a, b, tol)                                               \
  EXPECT_LE((margin).add((a), (b), (tol)), (tol)) << "  a = " << (a) << ", b = " << (b) \
                                                  << ", tol = " << (tol) << "; "

// ---------------------------------------------------------------------------------------
// The oracle itself.

TEST(ModelOracle, OracleEnergiesSanity) {
  // Limits of eq. (2) that need no model: pure payload translation moves every body with
  // the payload (T = 1/2 m_total |v|^2); then the model's energy functions, which are
  // written with the hand Jacobian J, against the oracle's autodiff velocities.
  const Params p = asymmetric_params();
  Rng r(11);
  Margin m("energies");
  for (int n = 0; n < kSamples; ++n) {
    const Sample s = random_sample(r);
    VectorQ qd = VectorQ::Zero();
    qd.head<3>() = s.qd.head<3>();
    double T = 0, U = 0;
    oracle::energies<double>(p, s.q, qd, T, U);
    const double Tt = 0.5 * total_mass(p) * qd.head<3>().squaredNorm();
    CHECK_CLOSE(m, T, Tt, 8 * kEps * Tt);
    oracle::energies<double>(p, s.q, s.qd, T, U);
    // A sum of 5 non-negative terms of O(10) rounded operations each: 64 eps relative.
    CHECK_CLOSE(m, kinetic_energy<double>(p, s.q, s.qd), T, 64 * kEps * T);
    // U = g sum m z: relative to g sum m |z| (the terms may cancel around z = 0).
    const double Us = p.gravity * (p.payload_mass * std::abs(s.q(2)) +
                                   p.quad[0].mass * (std::abs(s.q(2)) + p.quad[0].rope_length) +
                                   p.quad[1].mass * (std::abs(s.q(2)) + p.quad[1].rope_length));
    CHECK_CLOSE(m, potential_energy<double>(p, s.q), U, 16 * kEps * Us);
  }
}

TEST(ModelOracle, EulerRateMatrixMatchesRotationKinematics) {
  // Omega (body) = W(eta) eta_dot of eq. (1) must equal vee(R^T Rdot) for R = Rz Ry Rx,
  // here as R Omega = vee(Rdot R^T) with Rdot from autodiff in time of the oracle's R.
  Rng r(6);
  Margin m("euler_rates");
  for (int n = 0; n < kSamples; ++n) {
    const Sample s = random_sample(r);
    const VecQ<oracle::Dt<double>> x = oracle::path<double>(s.q, s.qd);
    for (int k = 0; k < kNumQuads; ++k) {
      const Mat3<oracle::Dt<double>> Rt = oracle::rot<oracle::Dt<double>>(x, k);
      const Mat3<double> R = oracle::value<double>(Rt);
      const Vector3 w_inertial = oracle::inertial_rate<double>(Rt);
      const int e = qi::eta(k);
      const Vector3 om = euler_rate_matrix<double>(s.q(e), s.q(e + 1)) * s.qd.segment<3>(e);
      // Products of a few rounded sines/cosines: 32 eps relative to |eta_dot|.
      const double tol = 32 * kEps * s.qd.segment<3>(e).norm();
      for (int i = 0; i < 3; ++i) CHECK_CLOSE(m, (R * om)(i), w_inertial(i), tol);
      // The model's expanded R(eta) equals the product of the elementary rotations.
      const Mat3<double> Rm = quad_rotation<double>(s.q, k);
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) CHECK_CLOSE(m, Rm(i, j), R(i, j), 8 * kEps);
    }
  }
}

// ---------------------------------------------------------------------------------------
// Mass matrix.

TEST(ModelOracle, MassMatrixIsSpdAndEqualsHessianOfKineticEnergy) {
  Margin m("mass_matrix");
  for (const Params& p : all_params()) {
    Rng r(1);
    for (int n = 0; n < kSamples; ++n) {
      const Sample s = random_sample(r);
      const MatrixQ M = model_M(p, s.q);
      // Positive definite: every Cholesky pivot positive. Away from the singularities the
      // smallest relative pivot is bounded below by the cos^2 beta, cos^2 theta factors and
      // the mass ratios (> 1e-3 here); near 0 it would flag a singular M.
      EXPECT_GT(cholesky_min_pivot_ratio(M), 1e-3) << "M not positive definite, sample " << n;
      const oracle::LagrangeTerms lt = oracle::lagrange_terms(p, s.q, s.qd);
      const MatrixQ Mo = lt.M();
      // Entry-wise relative to the natural scale sqrt(M_ii M_jj) of an SPD matrix (masses
      // ~1 kg and inertias ~5e-3 kg m^2 share the matrix). Symmetry: J^T J and W^T I W are
      // formed as products whose (i,j) and (j,i) entries round differently: a few eps.
      // Hessian: 1e-12 (~4500 eps) as asked; the observed error is a few eps, every entry
      // being a short sum of products of sines and cosines with no cancellation.
      for (int i = 0; i < kNq; ++i)
        for (int j = 0; j < kNq; ++j) {
          const double scale = std::sqrt(Mo(i, i) * Mo(j, j));
          CHECK_CLOSE(m, M(i, j), M(j, i), 4 * kEps * scale) << "symmetry " << i << "," << j;
          CHECK_CLOSE(m, M(i, j), Mo(i, j), 1e-12 * scale)
              << "M(" << i << "," << j << ") sample " << n;
        }
      // T is a quadratic form in qdot: T = 1/2 qdot^T M qdot.
      CHECK_CLOSE(m, lt.T, 0.5 * s.qd.dot(M * s.qd), 1e-12 * lt.T);
    }
  }
}

// ---------------------------------------------------------------------------------------
// Forcing and accelerations.

TEST(ModelOracle, ForcingMatchesEulerLagrangeByAutodiff) {
  Margin m("forcing");
  for (const Params& p : all_params()) {
    Rng r(2);
    for (int n = 0; n < kSamples; ++n) {
      const Sample s = random_sample(r);
      const oracle::LagrangeTerms lt = oracle::lagrange_terms(p, s.q, s.qd);
      const oracle::ForcingTerms ft = oracle::forcing(p, lt, s.q, s.qd, s.u);
      const VectorQ f = model_f(p, s);
      const VectorQ scale = ft.scale();
      // Both sides are exact formulas evaluated in double. Per component the result is a
      // sum of the four terms Q, (d2T/dqd dq) qd, dT/dq, dU/dq, each itself a sum of O(100)
      // rounded products, so the rounding error is bounded by a modest multiple of eps
      // times the sum of the term magnitudes (which covers the cancellation between them).
      // 200 eps (4.4e-14) of that scale; a sign error or a missing term is O(scale).
      for (int i = 0; i < kNq; ++i)
        CHECK_CLOSE(m, f(i), ft.f(i), 200 * kEps * scale(i))
            << "f_" << coordinate_name(i) << " sample " << n << " (Q " << ft.Q(i) << ", mixed "
            << ft.mixed(i) << ", dT/dq " << ft.dTdq(i) << ", dU/dq " << ft.dUdq(i) << ")";
    }
  }
}

TEST(ModelOracle, AccelerationsEqualDenseSolveOfOracleSystem) {
  Margin m("accelerations_vs_lu");
  for (const Params& p : all_params()) {
    Rng r(3);
    for (int n = 0; n < kSamples; ++n) {
      const Sample s = random_sample(r);
      const oracle::LagrangeTerms lt = oracle::lagrange_terms(p, s.q, s.qd);
      const oracle::ForcingTerms ft = oracle::forcing(p, lt, s.q, s.qd, s.u);
      const MatrixQ Mo = lt.M();
      const VectorQ qdd_lu = Mo.partialPivLu().solve(ft.f);
      const VectorQ qdd = model_qdd(p, s);
      // Perturbation bound in the natural metric of an SPD mass matrix: with D = diag(M),
      // Mt = D^-1/2 M D^-1/2 (unit diagonal), xt = D^1/2 qdd, ft = D^-1/2 f,
      //   |d xt| <= |Mt^-1| (|d ft| + |d Mt| |xt|)      (1-norms)
      // |d Mt| ~ n eps |Mt| (either solver's backward error; the model's M matches the
      // oracle's to a few eps in this metric, see the mass-matrix test), |d ft_j| <=
      // 200 eps scale_j / sqrt(M_jj) (the forcing test). |Mt^-1|_1 = 1/(rcond |Mt|_1) from
      // the LU; factor 10 for the estimate and for going back to components:
      //   tol_i = 10 |d xt| / sqrt(M_ii).
      const VectorQ d = Mo.diagonal().cwiseSqrt();
      const MatrixQ Mt = d.cwiseInverse().asDiagonal() * Mo * d.cwiseInverse().asDiagonal();
      const Eigen::PartialPivLU<MatrixQ> lu(Mt);
      const double norm_Mt = Mt.cwiseAbs().colwise().sum().maxCoeff();
      const double norm_Mt_inv = 1.0 / (lu.rcond() * norm_Mt);
      const double dft = (200 * kEps * ft.scale().cwiseQuotient(d)).sum();
      const double xt = d.cwiseProduct(qdd_lu).cwiseAbs().sum();
      const double dxt = norm_Mt_inv * (dft + kNq * kEps * norm_Mt * xt);
      for (int i = 0; i < kNq; ++i)
        CHECK_CLOSE(m, qdd(i), qdd_lu(i), 10 * dxt / d(i))
            << "qdd_" << coordinate_name(i) << " sample " << n;
    }
  }
}

TEST(ModelOracle, PowerBalanceAlongModelMotion) {
  // Energy: along the model's own motion, d(T + U)/dt equals the power of the rotor loads
  // (the only non-conservative forces), P = sum_j F_j . xi_j_dot (+ tau . omega). dE/dt by
  // the chain rule from the oracle's autodiff gradients: dE/dq . qdot + dT/dqdot . qddot,
  // with the model's qddot. One scalar identity per state that involves neither M nor f.
  Margin m("power_balance");
  for (const Params& p : all_params()) {
    Rng r(14);
    for (int n = 0; n < kSamples; ++n) {
      const Sample s = random_sample(r);
      const VectorQ qdd = model_qdd(p, s);
      const oracle::LagrangeTerms lt = oracle::lagrange_terms(p, s.q, s.qd);
      const double Edot = (lt.grad_T.head<kNq>() + lt.grad_U.head<kNq>()).dot(s.qd) +
                          lt.grad_T.tail<kNq>().dot(qdd);
      const double P = oracle::rotor_power<double>(p, oracle::rotor_loads(p, s.q, s.u), s.q, s.qd);
      // Rounding scale: sum_i |qdot_i| (|f_i| + |(M qddot)_i|), the magnitudes that cancel in
      // qdot . (M qddot - f) = 0; the accelerations carry the block solve's error (a few
      // eps in the scaled metric): 256 eps of that scale.
      const VectorQ f = model_f(p, s);
      const VectorQ Ma = model_M(p, s.q) * qdd;
      const double scale = s.qd.cwiseAbs().dot(f.cwiseAbs() + Ma.cwiseAbs());
      CHECK_CLOSE(m, Edot, P, 256 * kEps * scale) << "sample " << n;
    }
  }
}

TEST(ModelContract, DynamicsInterleavesStateAsEq9) {
  // x = [xP, xP_dot, yP, yP_dot, ..., psi2, psi2_dot] (eq. 9), so xdot = [xP_dot, xP_ddot,
  // ...]: the layout typed in from the paper, against the model's accelerations.
  const Params p = asymmetric_params();
  Rng r(15);
  const Sample s = random_sample(r);
  VectorX x, xdot;
  for (int i = 0; i < kNq; ++i) {
    x(2 * i) = s.q(i);
    x(2 * i + 1) = s.qd(i);
  }
  dynamics<double>(p, x, s.u, xdot);
  const VectorQ qdd = model_qdd(p, s);
  for (int i = 0; i < kNq; ++i) {
    EXPECT_EQ(xdot(2 * i), s.qd(i)) << coordinate_name(i);
    EXPECT_EQ(xdot(2 * i + 1), qdd(i)) << coordinate_name(i);
  }
}

TEST(ModelContract, BlockSolveIsMInverseForAnyForcing) {
  // accelerations(p, terms, f, qdd) is documented as "qddot = M^-1 f by the block
  // structure of M". Check that contract for a forcing other than the model's own (e.g.
  // the model's f plus a generalised disturbance), against a dense LU solve of the
  // oracle's M. The attitude rows must use f too, not a recomputation from the torques.
  Margin m("block_solve_any_f");
  for (const Params& p : all_params()) {
    Rng r(16);
    for (int n = 0; n < kSamples; ++n) {
      const Sample s = random_sample(r);
      QuadTerms<double> t[kNumQuads];
      for (int k = 0; k < kNumQuads; ++k) quad_terms<double>(p, s.q, s.qd, s.u, k, t[k]);
      VectorQ f;
      forcing<double>(p, t, f);
      VectorQ disturbance;
      for (int i = 0; i < kNq; ++i) disturbance(i) = r.uniform(-1.0, 1.0) * (i < 3 ? 1.0 : 0.05);
      const VectorQ fd = f + disturbance;
      VectorQ qdd;
      accelerations<double>(p, t, fd, qdd);
      const MatrixQ Mo = oracle::lagrange_terms(p, s.q, s.qd).M();
      const VectorQ ref = Mo.partialPivLu().solve(fd);
      // The model's M agrees with the oracle's to ~eps in the scaled metric and the solve
      // is well conditioned there (see AccelerationsEqualDenseSolveOfOracleSystem): 1e-12
      // of (|qdd|_inf + 1) is ~1e3 times the rounding seen, and a dropped term is O(1).
      const double tol = 1e-12 * (ref.cwiseAbs().maxCoeff() + 1.0);
      for (int i = 0; i < kNq; ++i)
        CHECK_CLOSE(m, qdd(i), ref(i), tol) << "qdd_" << coordinate_name(i) << " sample " << n;
      if (::testing::Test::HasFailure()) return;  // one failing state is enough to read
    }
  }
}

// ---------------------------------------------------------------------------------------
// Generalised forces.

TEST(ModelOracle, GeneralizedForcesEqualVirtualPower) {
  Margin m("virtual_power");
  for (const Params& p : all_params()) {
    Rng r(4);
    for (int n = 0; n < kSamples; ++n) {
      const Sample s = random_sample(r);
      VectorQ Q;
      generalized_forces<double>(p, s.q, s.u, Q);
      // Power of the hub forces (eq. 4 at the hubs of eq. 5) and, for kPureYawTorque, of
      // the pure yaw torque tau . omega, every hub velocity and omega by autodiff in time.
      const oracle::RotorLoads loads = oracle::rotor_loads(p, s.q, s.u);
      const double P = oracle::rotor_power<double>(p, loads, s.q, s.qd);
      // Rounding scale of the power: sum_j |F_j| |xi_j_dot| (+ |tau| |omega|), hub speeds
      // from the oracle; 16 eps of it for a dot-product sum of a dozen rounded terms.
      // Component-wise the same with qdot = e_i: scale_i = sum_j |F_j| |d xi_j / d q_i|.
      auto power_scale = [&](const VectorQ& v) {
        const VecQ<oracle::Dt<double>> x = oracle::path<double>(s.q, v);
        double sc = 0.0;
        for (int k = 0; k < kNumQuads; ++k) {
          for (int j = 0; j < kRotorsPerQuad; ++j)
            sc += loads.force[k][j].norm() *
                  oracle::rate<double>(oracle::hub<oracle::Dt<double>>(p, x, k, j)).norm();
          sc += loads.pure_torque[k].norm() *
                oracle::inertial_rate<double>(oracle::rot<oracle::Dt<double>>(x, k)).norm();
        }
        return sc;
      };
      CHECK_CLOSE(m, Q.dot(s.qd), P, 16 * kEps * power_scale(s.qd)) << "sample " << n;
      // Component-wise: Q = dP/dqdot (the power is linear in qdot), by autodiff.
      const VectorQ Qo = oracle::generalized_forces(p, s.q, s.u);
      for (int i = 0; i < kNq; ++i)
        CHECK_CLOSE(m, Q(i), Qo(i), 16 * kEps * power_scale(VectorQ::Unit(i)))
            << "Q_" << coordinate_name(i);
    }
  }
}

TEST(ModelOracle, RotorWrenchMatchesHubForces) {
  // The body wrench of rotor_wrench_body equals the sum of the oracle's hub forces of
  // eq. (4) and of their moments about the centre (plus the pure torque, kPureYawTorque).
  // In particular kPureYawTorque has no net horizontal body force and the same torque.
  Margin m("rotor_wrench");
  Rng r(5);
  for (int n = 0; n < kSamples; ++n) {
    const Sample s = random_sample(r);
    for (const Params& p : all_params()) {
      const oracle::RotorLoads l = oracle::rotor_loads(p, s.q, s.u);
      for (int k = 0; k < kNumQuads; ++k) {
        Vector3 Fo = Vector3::Zero(), tau_o = l.pure_torque[k];
        const Vector3 c = oracle::quad<double>(p, s.q, k);
        for (int j = 0; j < 4; ++j) {
          Fo += l.force[k][j];
          tau_o += (oracle::hub<double>(p, s.q, k, j) - c).cross(l.force[k][j]);
        }
        Vector3 fb, tb;
        rotor_wrench_body<double>(p, k, s.u, fb, tb);
        const Mat3<double> R = oracle::rot<double>(s.q, k);
        const Vector3 F = R * fb, tau = R * tb;
        // The hub offsets are differences of O(|xi|) positions: rounding 16 eps |xi| |F|.
        const double tol_F = 16 * kEps * Fo.norm();
        const double tol_t = 16 * kEps * Fo.norm() * (s.q.head<3>().norm() + 3.0);
        for (int i = 0; i < 3; ++i) {
          CHECK_CLOSE(m, F(i), Fo(i), tol_F);
          CHECK_CLOSE(m, tau(i), tau_o(i), tol_t);
        }
        if (p.drag_model == RotorDragModel::kPureYawTorque) {
          EXPECT_EQ(fb(0), 0.0);
          EXPECT_EQ(fb(1), 0.0);
        }
      }
    }
  }
}

// ---------------------------------------------------------------------------------------
// Invariants.

TEST(ModelInvariant, RopeLengthIsConstantAndPositionsMatchOracle) {
  const Params p = asymmetric_params();
  Rng r(7);
  Margin m("positions");
  for (int n = 0; n < kSamples; ++n) {
    const Sample s = random_sample(r);
    const double xs = s.q.head<3>().cwiseAbs().maxCoeff() + 2.0;
    for (int k = 0; k < kNumQuads; ++k) {
      const Vector3 xq = quad_position<double>(p, s.q, k);
      const double len = (xq - payload_position<double>(s.q)).norm();
      // |xi_Q - xi_P| = L_r |rho|, rounding from the subtraction of O(|xi_P|) vectors.
      CHECK_CLOSE(m, len, p.quad[k].rope_length, 8 * kEps * xs);
      const Vector3 xo = oracle::quad<double>(p, s.q, k);
      for (int i = 0; i < 3; ++i) CHECK_CLOSE(m, xq(i), xo(i), 4 * kEps * xs);
      for (int j = 0; j < 4; ++j) {
        const Vector3 h = rotor_position<double>(p, s.q, k, j);
        const Vector3 ho = oracle::hub<double>(p, s.q, k, j);
        for (int i = 0; i < 3; ++i) CHECK_CLOSE(m, h(i), ho(i), 8 * kEps * xs);
      }
    }
  }
}

/// Relabel the quadrotors: swap the q-blocks [alpha, beta, phi, theta, psi] and the u-blocks.
void swap_labels(VectorQ& v) {
  const Eigen::Matrix<double, 5, 1> b1 = v.segment<5>(qi::kAlpha1);
  v.segment<5>(qi::kAlpha1) = v.segment<5>(qi::kAlpha2);
  v.segment<5>(qi::kAlpha2) = b1;
}
void swap_labels(VectorU& u) {
  const Eigen::Matrix<double, 4, 1> b1 = u.head<4>();
  u.head<4>() = u.tail<4>();
  u.tail<4>() = b1;
}

/// The rotation by pi about E3: (x, y, z) -> (-x, -y, z). rho(alpha, beta) maps to
/// rho(pi - alpha, -beta); R -> Rz(pi) R, i.e. psi -> psi + pi with phi, theta unchanged;
/// rotor speeds are unchanged (a proper rotation keeps the spin directions). Combined with
/// the relabelling it maps the paper's equilibrium (quad 1 at -x with beta1 = +45 deg,
/// quad 2 at +x with beta2 = -45 deg: mirror images) onto itself, so it physically exchanges
/// the two vehicles. (The mirror x -> -x itself is NOT a symmetry: it reverses the rotor
/// spin directions, i.e. the sign of the kM terms of eq. 4.) On rates: the linear part.
void rotate_pi_about_z(VectorQ& v, bool is_rate) {
  v(qi::kXP) = -v(qi::kXP);
  v(qi::kYP) = -v(qi::kYP);
  for (int k = 0; k < kNumQuads; ++k) {
    v(qi::alpha(k)) = (is_rate ? 0.0 : kPi) - v(qi::alpha(k));
    v(qi::beta(k)) = -v(qi::beta(k));
    if (!is_rate) v(qi::eta(k) + 2) += kPi;
  }
}

TEST(ModelInvariant, ExchangingQuadrotorsExchangesAccelerations) {
  Margin m("exchange");
  for (RotorDragModel dm : {RotorDragModel::kPaperHubForces, RotorDragModel::kPureYawTorque}) {
    Params p = paper_params();  // identical vehicles
    p.drag_model = dm;
    Rng r(8);
    for (int n = 0; n < kSamples; ++n) {
      const Sample s = random_sample(r);
      const VectorQ qdd = model_qdd(p, s);
      const double scale = qdd.cwiseAbs().maxCoeff() + p.gravity;
      // (a) Relabelling: the equations are the same for k = 1 and k = 2, so accelerations
      // are exchanged up to the order of the two-term payload sums (a few eps, times the
      // cond(Schur) ~ 10 of the payload solve).
      Sample t = s;
      swap_labels(t.q);
      swap_labels(t.qd);
      swap_labels(t.u);
      VectorQ expect = qdd;
      swap_labels(expect);
      const VectorQ got = model_qdd(p, t);
      for (int i = 0; i < kNq; ++i)
        CHECK_CLOSE(m, got(i), expect(i), 64 * kEps * scale) << coordinate_name(i);
      // (b) Physical exchange: rotate the whole system by pi about E3 and relabel. The
      // angles pi - alpha and psi + pi are rounded (|d angle| <= eps * pi), amplified by
      // d qdd / d q (~|qdd| + g per rad) and the block solve: 2e3 eps * scale.
      Sample w = s;
      rotate_pi_about_z(w.q, false);
      rotate_pi_about_z(w.qd, true);
      swap_labels(w.q);
      swap_labels(w.qd);
      swap_labels(w.u);
      VectorQ expect_w = qdd;
      rotate_pi_about_z(expect_w, true);
      swap_labels(expect_w);
      const VectorQ got_w = model_qdd(p, w);
      for (int i = 0; i < kNq; ++i)
        CHECK_CLOSE(m, got_w(i), expect_w(i), 2e3 * kEps * scale) << coordinate_name(i);
    }
  }
}

TEST(ModelInvariant, TranslatingOrBoostingPayloadLeavesAccelerationsUnchanged) {
  const Params p = asymmetric_params();
  Rng r(9);
  for (int n = 0; n < kSamples; ++n) {
    const Sample s = random_sample(r);
    Sample t = s;
    t.q.head<3>() += Vector3(17.0, -42.5, 3.25);
    // xi_P enters neither M nor f (only rope directions and the constant gravity):
    // bitwise identical.
    EXPECT_EQ(model_qdd(p, s), model_qdd(p, t)) << "sample " << n;
    // Galilean invariance: a uniform velocity added to xi_P_dot moves every body uniformly
    // (xi_Q_dot = xi_P_dot + L J a_dot), so no force changes: bitwise identical too.
    // (discrete.hpp relies on both to drop the xi_P, xi_P_dot derivative directions.)
    Sample g = s;
    g.qd.head<3>() += Vector3(-3.0, 0.5, 8.0);
    EXPECT_EQ(model_qdd(p, s), model_qdd(p, g)) << "sample " << n;
  }
}

TEST(ModelInvariant, TensionsAgreeWithPayloadNewtonEquation) {
  Margin m("tensions");
  int used = 0;
  for (const Params& p : all_params()) {
    Rng r(10);
    for (int n = 0; n < kSamples; ++n) {
      const Sample s = random_sample(r);
      VectorQ qdd;
      Eigen::Vector2d ten;
      accelerations_and_tensions<double>(p, s.q, s.qd, s.u, qdd, ten);
      // Payload: m_P (xi_P_ddot + g E3) = T1 rho1 + T2 rho2, three equations, two unknowns:
      // least squares with the oracle's rho; the residual must vanish too (the rope
      // directions span the payload's net force).
      Eigen::Matrix<double, 3, 2> A;
      A.col(0) = oracle::rho<double>(s.q(qi::kAlpha1), s.q(qi::kBeta1));
      A.col(1) = oracle::rho<double>(s.q(qi::kAlpha2), s.q(qi::kBeta2));
      Vector3 b = p.payload_mass * qdd.head<3>();
      b(2) += p.payload_mass * p.gravity;
      // Normal equations in closed form (A^T A is 2x2 SPD); sigma_min(A)^2 = its smallest
      // eigenvalue.
      const Eigen::Matrix2d N = A.transpose() * A;
      const double det = N(0, 0) * N(1, 1) - N(0, 1) * N(0, 1);
      const Eigen::Vector2d Atb = A.transpose() * b;
      const Eigen::Vector2d T_ls((N(1, 1) * Atb(0) - N(0, 1) * Atb(1)) / det,
                                 (N(0, 0) * Atb(1) - N(0, 1) * Atb(0)) / det);
      const double half_tr = 0.5 * (N(0, 0) + N(1, 1));
      const double smin = std::sqrt(half_tr - std::sqrt(half_tr * half_tr - det));
      if (smin < 0.25) continue;  // ropes within ~15 deg of parallel: LS ill-posed
      ++used;
      // Error sources: the accelerations (a few eps relative in the scaled metric) enter
      // the quadrotor balance with the forces |F_k| + m_k |a_Q_k| and the payload balance
      // with m_P |a_P|; the LS solve amplifies by 1/sigma_min. Scale = the sum of those
      // force magnitudes / sigma_min; tolerance 256 eps of it.
      double fs = b.norm();
      for (int k = 0; k < kNumQuads; ++k) {
        Vector3 fb, tb;
        rotor_wrench_body<double>(p, k, s.u, fb, tb);
        fs += fb.norm() + p.quad[k].mass * (qdd.cwiseAbs().maxCoeff() *
                                            (1.0 + 2 * p.quad[k].rope_length) + p.gravity);
      }
      const double tol = 256 * kEps * fs / smin;
      CHECK_CLOSE(m, ten(0), T_ls(0), tol) << "sample " << n;
      CHECK_CLOSE(m, ten(1), T_ls(1), tol) << "sample " << n;
      const Vector3 res = A * ten - b;
      for (int i = 0; i < 3; ++i) CHECK_CLOSE(m, res(i), 0.0, tol) << "residual, sample " << n;
    }
  }
  EXPECT_GT(used, 50);  // most samples are well posed
}

/// The paper's equilibrium (section 4) with the closed-form statics: T = m_P g / (2 s),
/// quad k balances m_Q g E3 + T rho_k with its thrust, tilted by theta in the x-z plane.
struct Hover {
  Sample s;
  double tension;
};
Hover hover(const Params& p) {
  const double sq = std::sin(kPi / 4);
  const double T = p.payload_mass * p.gravity / (2 * sq);
  const double mq = p.quad[0].mass;
  const double theta1 = -std::atan2(T * sq, mq * p.gravity + T * sq);
  const double F = std::hypot(T * sq, mq * p.gravity + T * sq);
  Hover h;
  h.s.q.setZero();
  h.s.qd.setZero();
  h.s.q(qi::kZP) = 1.0;
  h.s.q(qi::kAlpha1) = kPi / 2;
  h.s.q(qi::kBeta1) = kPi / 4;
  h.s.q(qi::kTheta1) = theta1;
  h.s.q(qi::kAlpha2) = kPi / 2;
  h.s.q(qi::kBeta2) = -kPi / 4;
  h.s.q(qi::kTheta2) = -theta1;
  h.s.u.setConstant(std::sqrt(F / (4 * p.k_thrust)));
  h.tension = T;
  return h;
}

TEST(ModelInvariant, HoverEquilibriumHasZeroAcceleration) {
  Margin m("hover");
  for (RotorDragModel dm : {RotorDragModel::kPaperHubForces, RotorDragModel::kPureYawTorque}) {
    Params p = paper_params();
    p.drag_model = dm;
    const Hover h = hover(p);
    VectorQ qdd;
    Eigen::Vector2d ten;
    accelerations_and_tensions<double>(p, h.s.q, h.s.qd, h.s.u, qdd, ten);
    // Forces are O(m g) ~ 5 N; the statics are exact up to rounding of sin/cos(pi/4), the
    // atan2 and the sqrt of the rotor speeds: residual forces ~10 eps * 5 N; divided by the
    // smallest effective mass (the payload Schur complement ~ m_P, 0.2 kg) the accelerations
    // are ~1e-13 at most. 1e-12 m/s^2 (rad/s^2) absolute; any modelling error gives O(1).
    for (int i = 0; i < kNq; ++i) CHECK_CLOSE(m, qdd(i), 0.0, 1e-12) << coordinate_name(i);
    CHECK_CLOSE(m, ten(0), h.tension, 64 * kEps * h.tension);
    CHECK_CLOSE(m, ten(1), h.tension, 64 * kEps * h.tension);
  }
}

// ---------------------------------------------------------------------------------------
// Scalar types.

TEST(ModelScalar, FloatAgreesWithDouble) {
  Margin m("float");
  for (const Params& p : all_params()) {
    Rng r(12);
    for (int n = 0; n < kSamples; ++n) {
      const Sample s = random_sample(r);
      const VecQ<float> qf = s.q.cast<float>(), qdf = s.qd.cast<float>();
      const VecU<float> uf = s.u.cast<float>();
      MatQ<float> Mf;
      VecQ<float> ff, qddf;
      mass_matrix<float>(p, qf, Mf);
      forcing<float>(p, qf, qdf, uf, ff);
      accelerations<float>(p, qf, qdf, uf, qddf);
      // Reference: double at the float-rounded inputs, so the comparison measures the float
      // arithmetic (not the eps_f perturbation of the inputs, which cond(M) would amplify).
      Sample sr;
      sr.q = qf.cast<double>();
      sr.qd = qdf.cast<double>();
      sr.u = uf.cast<double>();
      const MatrixQ M = model_M(p, sr.q);
      const VectorQ f = model_f(p, sr);
      const VectorQ qdd = model_qdd(p, sr);
      const double ef = std::numeric_limits<float>::epsilon();
      // M: a few products per entry, no cancellation: 16 eps_f relative to sqrt(Mii Mjj).
      for (int i = 0; i < kNq; ++i)
        for (int j = 0; j < kNq; ++j)
          CHECK_CLOSE(m, Mf(i, j), M(i, j), 16 * ef * std::sqrt(M(i, i) * M(j, j)));
      // f: ~100 operations with cancellation between gravity, thrust and the centripetal
      // terms, and sines of angles up to 3 rad: 200 eps_f of (|f|_inf + m_total g).
      const double fscale = f.cwiseAbs().maxCoeff() + total_mass(p) * p.gravity;
      for (int i = 0; i < kNq; ++i) CHECK_CLOSE(m, ff(i), f(i), 200 * ef * fscale);
      // qdd: the block solve adds the Schur complement and the W^-1 (1/cos theta) steps;
      // cond-weighted: 2e3 eps_f (2.4e-4) of (|qdd|_inf + g).
      const double ascale = qdd.cwiseAbs().maxCoeff() + p.gravity;
      for (int i = 0; i < kNq; ++i)
        CHECK_CLOSE(m, qddf(i), qdd(i), 2e3 * ef * ascale) << coordinate_name(i) << " " << n;
    }
  }
}

TEST(ModelScalar, AutodiffAgreesWithDoubleAndCentralDifferences) {
  // The 13-direction scalar the oracle already uses (shares its instantiations), seeded
  // in three passes: d/dq, d/dqdot, d/du (8 of the 13 directions).
  using Ad = Eigen::AutoDiffScalar<Eigen::Matrix<double, kNq, 1>>;
  const Params p = asymmetric_params();
  Rng r(13);
  Margin mv("autodiff_value"), md("autodiff_vs_central_differences");
  for (int n = 0; n < 5; ++n) {
    const Sample s = random_sample(r);
    const VectorQ qdd0 = model_qdd(p, s);
    const double scale = qdd0.cwiseAbs().maxCoeff() + p.gravity;
    for (int pass = 0; pass < 3; ++pass) {
      // Fixed-size derivatives: the constant entries get explicit zero derivatives.
      VecQ<Ad> q, qd, qdd;
      VecU<Ad> u;
      for (int i = 0; i < kNq; ++i) {
        q(i) = Ad(s.q(i), kNq, pass == 0 ? i : 0);
        qd(i) = Ad(s.qd(i), kNq, pass == 1 ? i : 0);
        if (pass != 0) q(i).derivatives().setZero();
        if (pass != 1) qd(i).derivatives().setZero();
      }
      for (int j = 0; j < kNu; ++j) {
        u(j) = Ad(s.u(j), kNq, pass == 2 ? j : 0);
        if (pass != 2) u(j).derivatives().setZero();
      }
      accelerations<Ad>(p, q, qd, u, qdd);
      // Same formulas on the value part, but Eigen vectorises the double path (different
      // summation order in the 3x3 products and the LDLT): a few eps times cond(Schur) ~10:
      // 16 eps of (|qdd|_inf + g).
      for (int i = 0; i < kNq; ++i)
        CHECK_CLOSE(mv, qdd(i).value(), qdd0(i), 16 * kEps * scale);
      // Derivatives against central differences, step h = 1e-5 max(1, |z|): truncation
      // h^2/6 |d3 qdd| ~ 2e-11 * O(100) and rounding eps |qdd| / h ~ 1e-9: 1e-7 (1 + |d|)
      // is above both and far below any error in a derivative.
      const int ndir = pass == 2 ? kNu : kNq;
      for (int c = 0; c < ndir; ++c) {
        Sample sp = s, sm = s;
        double* zp = pass == 0 ? &sp.q(c) : pass == 1 ? &sp.qd(c) : &sp.u(c);
        double* zm = pass == 0 ? &sm.q(c) : pass == 1 ? &sm.qd(c) : &sm.u(c);
        const double h = 1e-5 * std::max(1.0, std::abs(*zp));
        *zp += h;
        *zm -= h;
        const VectorQ cd = (model_qdd(p, sp) - model_qdd(p, sm)) / (2 * h);
        for (int i = 0; i < kNq; ++i)
          CHECK_CLOSE(md, qdd(i).derivatives()(c), cd(i), 1e-7 * (1.0 + std::abs(cd(i))))
              << "d qdd_" << coordinate_name(i) << " / d "
              << (pass == 0 ? "q" : pass == 1 ? "qd" : "u") << c << " sample " << n;
      }
    }
  }
}

}  // namespace
