// Tests of slungload::trim::solve_trim.
//
// Oracles independent of the solver:
//  * the closed form of the default (symmetric) trim given in the brief;
//  * statics written out here from scratch: rope unit vectors, the rotation R = Rz Ry Rx and
//    the rotor force model of eq. (4) are re-implemented in this file, not taken from the core;
//  * at rest the torque balance forces the four rotors of a quadrotor to the same speed, so
//    every trim has a closed form (F_k = m_k g E3 + T_k rho_k along body z); the general
//    trims are checked against it;
//  * the residual is re-evaluated with the core model (all 13 accelerations).
// The solver's own Jacobian is checked against central differences (white box).
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <thread>

#include "equations.hpp"  // white box: the trim equations (src/trim)
#include "slungload/model/model.hpp"
#include "slungload/trim/trim.hpp"

namespace {

using namespace slungload;
using slungload::kPi;
using trim::solve_trim;
using trim::TrimError;
using trim::TrimRequest;
using trim::TrimResult;

constexpr double kDeg = kPi / 180.0;

// ---- independent re-implementation of the statics -------------------------------------
Eigen::Vector3d rope(double a, double b) {
  return {-std::sin(b), -std::cos(a) * std::cos(b), std::sin(a) * std::cos(b)};
}

Eigen::Matrix3d rot_zyx(double phi, double theta, double psi) {
  const Eigen::Matrix3d Rz = Eigen::AngleAxisd(psi, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const Eigen::Matrix3d Ry = Eigen::AngleAxisd(theta, Eigen::Vector3d::UnitY()).toRotationMatrix();
  const Eigen::Matrix3d Rx = Eigen::AngleAxisd(phi, Eigen::Vector3d::UnitX()).toRotationMatrix();
  return Rz * Ry * Rx;
}

double angle(const TrimResult& r, int qi_index) { return r.x(x_pos(qi_index)); }

/// Rotor force of quadrotor k in the inertial frame, eq. (4) with the paper's hub forces:
/// body force [kM (w2^2 - w4^2), kM (w1^2 - w3^2), kF sum w^2].
Eigen::Vector3d rotor_force(const Params& p, const TrimResult& r, int k) {
  const int o = 4 * k;
  const auto w2 = [&](int j) { return r.u(o + j) * r.u(o + j); };
  const Eigen::Vector3d fb(p.k_moment * (w2(1) - w2(3)), p.k_moment * (w2(0) - w2(2)),
                           p.k_thrust * (w2(0) + w2(1) + w2(2) + w2(3)));
  const int e = k == 0 ? qi::kPhi1 : qi::kPhi2;
  return rot_zyx(angle(r, e), angle(r, e + 1), angle(r, e + 2)) * fb;
}

/// All 13 accelerations at the returned (x, u), from the core model.
VectorQ accelerations_at(const Params& p, const TrimResult& r) {
  VectorQ q, qd, qdd;
  split_state<VectorX, double>(r.x, q, qd);
  accelerations<double>(p, q, qd, r.u, qdd);
  return qdd;
}

/// Expected trim from the statics (closed form valid for any taut configuration):
///   T from m_P g E3 = T1 rho1 + T2 rho2,  F_k = m_k g E3 + T_k rho_k,
///   body z along F_k: Rz(-psi) F/|F| = [s_theta c_phi, -s_phi, c_theta c_phi],
///   four equal rotors w = sqrt(|F| / (4 kF)).
struct ClosedForm {
  Eigen::Vector2d T, phi, theta, w;
};
ClosedForm closed_form(const Params& p, const TrimRequest& rq) {
  const Eigen::Vector3d r1 = rope(rq.alpha[0], rq.beta[0]), r2 = rope(rq.alpha[1], rq.beta[1]);
  Eigen::Matrix<double, 3, 2> A;
  A << r1, r2;
  const Eigen::Vector3d rhs(0, 0, p.payload_mass * p.gravity);
  ClosedForm c;
  c.T = A.colPivHouseholderQr().solve(rhs);
  for (int k = 0; k < 2; ++k) {
    const Eigen::Vector3d rho = k == 0 ? r1 : r2;
    const Eigen::Vector3d F = p.quad[static_cast<std::size_t>(k)].mass * p.gravity *
                                  Eigen::Vector3d::UnitZ() + c.T(k) * rho;
    const Eigen::Vector3d b =
        Eigen::AngleAxisd(-rq.yaw[static_cast<std::size_t>(k)], Eigen::Vector3d::UnitZ()) *
        F.normalized();
    c.phi(k) = std::asin(-b.y());
    c.theta(k) = std::atan2(b.x(), b.z());
    c.w(k) = std::sqrt(F.norm() / (4.0 * p.k_thrust));
  }
  return c;
}

void expect_matches_closed_form(const Params& p, const TrimRequest& rq, const TrimResult& r,
                                double tol) {
  const ClosedForm c = closed_form(p, rq);
  for (int k = 0; k < 2; ++k) {
    const int e = k == 0 ? qi::kPhi1 : qi::kPhi2;
    EXPECT_NEAR(angle(r, e), c.phi(k), tol) << "phi" << k + 1;
    EXPECT_NEAR(angle(r, e + 1), c.theta(k), tol) << "theta" << k + 1;
    EXPECT_NEAR(r.tensions(k), c.T(k), tol * c.T(k)) << "T" << k + 1;
    for (int j = 0; j < 4; ++j) EXPECT_NEAR(r.u(4 * k + j), c.w(k), tol * c.w(k)) << k << j;
  }
}

/// Payload and quadrotor force balances, with the test's own rho, R and rotor forces.
void expect_statics(const Params& p, const TrimResult& r, double tol) {
  const Eigen::Vector3d e3 = Eigen::Vector3d::UnitZ();
  Eigen::Vector3d payload = -p.payload_mass * p.gravity * e3;
  for (int k = 0; k < 2; ++k) {
    const int a = k == 0 ? qi::kAlpha1 : qi::kAlpha2;
    const Eigen::Vector3d rho = rope(angle(r, a), angle(r, a + 1));
    payload += r.tensions(k) * rho;
    const Eigen::Vector3d quad = rotor_force(p, r, k) -
                                 p.quad[static_cast<std::size_t>(k)].mass * p.gravity * e3 -
                                 r.tensions(k) * rho;
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(quad(i), 0.0, tol) << "quad " << k + 1 << " " << i;
  }
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(payload(i), 0.0, tol) << "payload " << i;
}

void expect_is_trim(const Params& p, const TrimRequest& rq, const TrimResult& r) {
  EXPECT_EQ(r.ipopt_status, 0);
  EXPECT_EQ(r.ipopt_status_name, "Solve_Succeeded");
  EXPECT_GT(r.iterations, 0);  // the starting point is not the answer
  EXPECT_LT(r.iterations, 50);
  EXPECT_LE(r.residual, rq.tolerance);
  const VectorQ qdd = accelerations_at(p, r);
  EXPECT_NEAR(qdd.norm(), r.residual, 1e-15);
  EXPECT_LE(qdd.norm(), rq.tolerance);
  // The requested coordinates are untouched, the velocities are zero.
  for (int i = 0; i < 3; ++i) EXPECT_EQ(r.x(x_pos(i)), rq.payload_position(i));
  for (int k = 0; k < 2; ++k) {
    const auto uk = static_cast<std::size_t>(k);
    EXPECT_EQ(r.x(x_pos(qi::alpha(k))), rq.alpha[uk]);
    EXPECT_EQ(r.x(x_pos(qi::beta(k))), rq.beta[uk]);
    EXPECT_EQ(r.x(x_pos(qi::eta(k) + 2)), rq.yaw[uk]);
  }
  for (int i = 0; i < kNq; ++i) EXPECT_EQ(r.x(x_vel(i)), 0.0);
  for (int i = 0; i < kNu; ++i) {
    EXPECT_GE(r.u(i), p.rotor_speed_min);
    EXPECT_LE(r.u(i), p.rotor_speed_max);
  }
  EXPECT_GT(r.tensions.minCoeff(), 0.0);
}

// ---- the default request ------------------------------------------------------------------
TEST(Trim, DefaultMatchesClosedForm) {
  const Params p;
  const TrimRequest rq;
  const TrimResult r = solve_trim(p, rq);
  expect_is_trim(p, rq, r);

  // Oracle: the statics of the symmetric hover by hand (free-body diagrams, written out
  // separately from closed_form() above), against Ipopt's solution of the trim equations.
  // Payload: two ropes at 45 deg carry its weight, 2 T sin 45 = mP g. Quadrotor k: its thrust
  // balances its weight and the rope's pull (T s outward, T s down), so it pitches by
  // theta = -atan2(T s, mq g + T s) and each of its 4 rotors gives a quarter of |thrust|.
  const double s = std::sin(kPi / 4), mq = p.quad[0].mass, g = p.gravity;
  const double T = p.payload_mass * g / (2 * s);
  const double theta = -std::atan2(T * s, mq * g + T * s);
  const double w = std::sqrt(std::hypot(T * s, mq * g + T * s) / (4 * p.k_thrust));

  EXPECT_NEAR(angle(r, qi::kPhi1), 0.0, 1e-8);
  EXPECT_NEAR(angle(r, qi::kPhi2), 0.0, 1e-8);
  EXPECT_NEAR(angle(r, qi::kTheta1), theta, 1e-8);
  EXPECT_NEAR(angle(r, qi::kTheta2), -theta, 1e-8);
  for (int i = 0; i < kNu; ++i) EXPECT_NEAR(r.u(i), w, 1e-8 * w) << "rotor " << i;
  EXPECT_NEAR(r.tensions(0), T, 1e-8 * T);
  EXPECT_NEAR(r.tensions(1), T, 1e-8 * T);
  EXPECT_LE(r.residual, 1e-10);
  expect_statics(p, r, 1e-9);
}

TEST(Trim, SilentByDefault) {
  const Params p;
  testing::internal::CaptureStdout();
  testing::internal::CaptureStderr();
  const TrimResult r = solve_trim(p, TrimRequest{});
  const std::string out = testing::internal::GetCapturedStdout();
  const std::string err = testing::internal::GetCapturedStderr();
  EXPECT_LE(r.residual, 1e-10);
  EXPECT_EQ(out, "");  // no banner, no iteration log
  EXPECT_EQ(err, "");
}

TEST(Trim, BothDragModelsGiveTheSameTrim) {
  // At rest the rotors of each quadrotor spin equally, so the paper's hub forces cancel and the
  // two rotor models share the trim.
  Params hub, pure;
  hub.drag_model = RotorDragModel::kPaperHubForces;
  pure.drag_model = RotorDragModel::kPureYawTorque;
  TrimRequest rq;
  rq.beta = {30 * kDeg, -50 * kDeg};
  rq.yaw = {0.3, -1.1};
  const TrimResult a = solve_trim(hub, rq), b = solve_trim(pure, rq);
  expect_is_trim(hub, rq, a);
  expect_is_trim(pure, rq, b);
  EXPECT_LT((a.x - b.x).norm(), 1e-9);
  EXPECT_LT((a.u - b.u).norm(), 1e-6);
}

// ---- non-symmetric requests ------------------------------------------------------------------
TEST(Trim, NonSymmetricRequest) {
  const Params p;  // paper's hub-force drag model (the default)
  ASSERT_EQ(p.drag_model, RotorDragModel::kPaperHubForces);
  TrimRequest rq;
  rq.beta = {30 * kDeg, -50 * kDeg};
  rq.yaw = {0.3, 0.0};
  const TrimResult r = solve_trim(p, rq);
  expect_is_trim(p, rq, r);
  expect_statics(p, r, 1e-9);
  expect_matches_closed_form(p, rq, r, 1e-8);
  // The rope closer to vertical carries more of the payload.
  EXPECT_GT(r.tensions(0), r.tensions(1));
  // Yaw equations (they carry the hub-force and drag-torque terms).
  const VectorQ qdd = accelerations_at(p, r);
  EXPECT_LE(std::abs(qdd(qi::kPsi1)), 1e-11);
  EXPECT_LE(std::abs(qdd(qi::kPsi2)), 1e-11);
  // Yaw does not change the thrust each quadrotor needs.
  TrimRequest no_yaw = rq;
  no_yaw.yaw = {0.0, 0.0};
  const TrimResult r0 = solve_trim(p, no_yaw);
  EXPECT_LT((r.u - r0.u).norm(), 1e-6);
  EXPECT_NEAR(r.tensions(0), r0.tensions(0), 1e-10);
}

TEST(Trim, TiltedRopePlane) {
  // A rope plane that contains E3 but neither coordinate axis: rho2 = (E3 - 0.6 rho1)/|.|, so
  // E3 = 0.6 rho1 + |.| rho2 with both coefficients positive. Angles back from
  // rho = [-sin b, -cos a cos b, sin a cos b].
  const Params p;
  TrimRequest rq;
  rq.alpha[0] = 100 * kDeg;
  rq.beta[0] = 35 * kDeg;
  const Eigen::Vector3d r1 = rope(rq.alpha[0], rq.beta[0]);
  const Eigen::Vector3d r2 = (Eigen::Vector3d::UnitZ() - 0.6 * r1).normalized();
  rq.beta[1] = -std::asin(r2.x());
  rq.alpha[1] = std::atan2(r2.z(), -r2.y());
  ASSERT_LT((rope(rq.alpha[1], rq.beta[1]) - r2).norm(), 1e-15);
  rq.yaw = {-0.7, 2.0};
  rq.payload_position = {3.0, -2.0, 5.0};
  const TrimResult r = solve_trim(p, rq);
  expect_is_trim(p, rq, r);
  expect_statics(p, r, 1e-9);
  expect_matches_closed_form(p, rq, r, 1e-8);
}

TEST(Trim, RopePlaneYZ) {
  const Params p;
  TrimRequest rq;
  rq.alpha = {60 * kDeg, 120 * kDeg};
  rq.beta = {0.0, 0.0};
  const TrimResult r = solve_trim(p, rq);
  expect_is_trim(p, rq, r);
  expect_statics(p, r, 1e-9);
  expect_matches_closed_form(p, rq, r, 1e-8);
  const double T = p.payload_mass * p.gravity / (2 * std::cos(30 * kDeg));
  EXPECT_NEAR(r.tensions(0), T, 1e-9);
  EXPECT_NEAR(r.tensions(1), T, 1e-9);
}

TEST(Trim, UnequalQuadrotors) {
  Params p;
  p.quad[1].mass = 0.8;
  p.quad[1].rope_length = 1.6;
  p.quad[1].inertia = {6e-3, 7e-3, 1.1e-2};
  TrimRequest rq;
  rq.beta = {20 * kDeg, -60 * kDeg};
  const TrimResult r = solve_trim(p, rq);
  expect_is_trim(p, rq, r);
  expect_statics(p, r, 1e-9);
  expect_matches_closed_form(p, rq, r, 1e-8);
}

TEST(Trim, PayloadPositionDoesNotChangeTheTrim) {
  const Params p;
  TrimRequest a, b;
  b.payload_position = {-4.0, 7.5, 12.0};
  const TrimResult ra = solve_trim(p, a), rb = solve_trim(p, b);
  EXPECT_LT((ra.u - rb.u).norm(), 1e-9);
  for (int i = qi::kAlpha1; i < kNq; ++i) EXPECT_NEAR(ra.x(x_pos(i)), rb.x(x_pos(i)), 1e-12);
}

TEST(Trim, LooseToleranceIsHonoured) {
  const Params p;
  TrimRequest rq;
  rq.tolerance = 1e-6;
  const TrimResult r = solve_trim(p, rq);
  EXPECT_LE(r.residual, 1e-6);
  EXPECT_LE(accelerations_at(p, r).norm(), 1e-6);
}

TEST(Trim, TightRotorBoundStillFeasible) {
  Params p;
  p.rotor_speed_max = 740.0;  // 4.3 rad/s above the trim's 735.69
  p.rotor_speed_min = 700.0;
  const TrimRequest rq;
  const TrimResult r = solve_trim(p, rq);
  expect_is_trim(p, rq, r);
  expect_matches_closed_form(p, rq, r, 1e-8);
}

TEST(Trim, ConcurrentCallsAreSerialisedSafely) {
  const Params p;
  TrimResult r1, r2;
  std::thread t1([&] { r1 = solve_trim(p, TrimRequest{}); });
  std::thread t2([&] {
    TrimRequest rq;
    rq.beta = {30 * kDeg, -50 * kDeg};
    r2 = solve_trim(p, rq);
  });
  t1.join();
  t2.join();
  EXPECT_LE(r1.residual, 1e-10);
  EXPECT_LE(r2.residual, 1e-10);
}

// ---- configurations without a rest state -----------------------------------------------
template <typename F>
std::string invalid_argument_message(F&& f) {
  try {
    f();
  } catch (const std::invalid_argument& e) {
    return e.what();
  } catch (...) {
    return "<other exception>";
  }
  return "<no exception>";
}

TEST(Trim, RopesOnTheSameSideAreRejected) {
  const Params p;
  TrimRequest rq;
  rq.beta = {30 * kDeg, 40 * kDeg};
  const std::string m = invalid_argument_message([&] { solve_trim(p, rq); });
  EXPECT_NE(m.find("alpha/beta"), std::string::npos) << m;
  EXPECT_NE(m.find("tension"), std::string::npos) << m;
  EXPECT_NE(m.find("between the two ropes"), std::string::npos) << m;
}

TEST(Trim, GravityOutOfTheRopePlaneIsRejected) {
  const Params p;
  TrimRequest rq;
  rq.alpha = {80 * kDeg, 80 * kDeg};  // rope plane tilted 10 deg away from vertical
  const std::string m = invalid_argument_message([&] { solve_trim(p, rq); });
  EXPECT_NE(m.find("not in the plane of the two ropes"), std::string::npos) << m;
  EXPECT_NE(m.find("10 deg"), std::string::npos) << m;
  // Slightly off (1e-6 rad) is still no rest state at tolerance 1e-10 ...
  rq.alpha = {kPi / 2 + 1e-6, kPi / 2 + 1e-6};
  EXPECT_NE(invalid_argument_message([&] { solve_trim(p, rq); }).find("plane"), std::string::npos);
  // ... but it is one at a tolerance above the unavoidable out-of-plane g * 1e-6 m/s^2.
  rq.tolerance = 1e-4;
  const TrimResult r = solve_trim(p, rq);
  EXPECT_LE(r.residual, 1e-4);
  EXPECT_GT(r.residual, 1e-6);
}

TEST(Trim, ParallelRopesAreRejected) {
  const Params p;
  TrimRequest rq;
  rq.beta = {0.0, 0.0};  // both vertical
  const std::string m = invalid_argument_message([&] { solve_trim(p, rq); });
  EXPECT_NE(m.find("parallel"), std::string::npos) << m;
}

TEST(Trim, NoTrimWithinRotorBounds) {
  Params p;
  p.rotor_speed_max = 500.0;  // 4 kF 500^2 = 2.98 N per quadrotor, 6.45 N needed
  try {
    solve_trim(p, TrimRequest{});
    FAIL() << "expected TrimError";
  } catch (const TrimError& e) {
    const std::string m = e.what();
    EXPECT_NE(e.ipopt_status(), 0);
    EXPECT_FALSE(e.ipopt_status_name().empty());
    EXPECT_NE(m.find(e.ipopt_status_name()), std::string::npos) << m;
    EXPECT_NE(m.find("(" + std::to_string(e.ipopt_status()) + ")"), std::string::npos) << m;
    EXPECT_NE(m.find("rotor speeds in [0, 500]"), std::string::npos) << m;
    EXPECT_GT(e.residual(), 1.0);  // far from rest
    EXPECT_GT(e.iterations(), 0);
    EXPECT_EQ(e.ipopt_status(), 2) << m;  // Infeasible_Problem_Detected
  }
}

TEST(Trim, NoTrimAboveRotorMinimum) {
  Params p;
  p.rotor_speed_min = 900.0;  // more thrust than needed at the lowest allowed speed
  EXPECT_THROW(solve_trim(p, TrimRequest{}), TrimError);
}

// ---- invalid input ----------------------------------------------------------------------
TEST(Trim, InvalidParamsNameTheField) {
  const auto message = [](const Params& p) {
    return invalid_argument_message([&] { solve_trim(p, TrimRequest{}); });
  };
  Params p;
  p.payload_mass = -0.2;
  EXPECT_NE(message(p).find("payload_mass"), std::string::npos) << message(p);
  p = Params{};
  p.quad[1].rope_length = 0.0;
  EXPECT_NE(message(p).find("quad[1].rope_length"), std::string::npos) << message(p);
  p = Params{};
  p.k_thrust = std::nan("");
  EXPECT_NE(message(p).find("k_thrust"), std::string::npos) << message(p);
  p = Params{};
  p.rotor_speed_max = 0.0;
  EXPECT_NE(message(p).find("rotor_speed_max"), std::string::npos) << message(p);
  p = Params{};
  p.rotor_speed_min = -1.0;
  EXPECT_NE(message(p).find("rotor_speed_min"), std::string::npos) << message(p);
}

TEST(Trim, InvalidRequestNamesTheField) {
  const Params p;
  const auto message = [&](const TrimRequest& rq) {
    return invalid_argument_message([&] { solve_trim(p, rq); });
  };
  TrimRequest rq;
  rq.payload_position.x() = INFINITY;
  EXPECT_NE(message(rq).find("payload_position"), std::string::npos) << message(rq);
  rq = TrimRequest{};
  rq.alpha[0] = std::nan("");
  EXPECT_NE(message(rq).find("alpha[0]"), std::string::npos) << message(rq);
  rq = TrimRequest{};
  rq.yaw[1] = INFINITY;
  EXPECT_NE(message(rq).find("yaw[1]"), std::string::npos) << message(rq);
  rq = TrimRequest{};
  rq.beta[1] = -88 * kDeg;
  EXPECT_NE(message(rq).find("beta[1]"), std::string::npos) << message(rq);
  rq = TrimRequest{};
  rq.tolerance = 0.0;
  EXPECT_NE(message(rq).find("tolerance"), std::string::npos) << message(rq);
  rq.tolerance = 1e-15;  // below the rounding floor
  EXPECT_NE(message(rq).find("tolerance"), std::string::npos) << message(rq);
  rq = TrimRequest{};
  rq.print_level = 13;
  EXPECT_NE(message(rq).find("print_level"), std::string::npos) << message(rq);
}

// ---- white box: the exact Jacobian the solver hands to Ipopt -------------------------------
TEST(TrimEquations, JacobianMatchesCentralDifferences) {
  using trim::detail::MatrixZ;
  using trim::detail::VectorZ;
  trim::detail::TrimEquations eq;
  eq.q_fixed.setZero();
  eq.q_fixed(qi::kAlpha1) = 95 * kDeg;
  eq.q_fixed(qi::kBeta1) = 30 * kDeg;
  eq.q_fixed(qi::kPsi1) = 0.4;
  eq.q_fixed(qi::kAlpha2) = 85 * kDeg;
  eq.q_fixed(qi::kBeta2) = -50 * kDeg;
  eq.q_fixed(qi::kPsi2) = -1.2;
  eq.plane_a = Eigen::Vector3d(1, 2, 3).normalized();
  eq.plane_b = eq.plane_a.unitOrthogonal();
  eq.speed_scale = 1200.0;
  VectorZ z;
  z << 0.1, -0.2, -0.05, 0.3, 0.60, 0.62, 0.58, 0.61, 0.55, 0.63, 0.57, 0.59;  // unequal rotors
  VectorZ c;
  MatrixZ J;
  trim::detail::evaluate_with_jacobian(eq, z, c, J);
  VectorZ c_plain;
  trim::detail::evaluate(eq, z, c_plain);
  EXPECT_LT((c - c_plain).cwiseAbs().maxCoeff(), 1e-13);
  // Central differences: truncation O(h^2) ~ 1e-12, rounding ~ eps |c| / h ~ 1e-9.
  const double h = 1e-6;
  for (int j = 0; j < trim::detail::kNz; ++j) {
    VectorZ zp = z, zm = z, cp, cm;
    zp(j) += h;
    zm(j) -= h;
    trim::detail::evaluate(eq, zp, cp);
    trim::detail::evaluate(eq, zm, cm);
    const VectorZ fd = (cp - cm) / (2 * h);
    for (int i = 0; i < trim::detail::kNz; ++i)
      EXPECT_NEAR(J(i, j), fd(i), 1e-7 * (1.0 + std::abs(fd(i)))) << i << "," << j;
  }
}

TEST(TrimEquations, OutOfPlanePayloadRowIsIndependentOfTheUnknowns) {
  // The reason one of the 13 accelerations is not a constraint: n . xi_P_ddot = -g n . E3 for
  // every attitude and rotor speed (equations.hpp).
  const Params p;
  TrimRequest rq;
  rq.alpha = {80 * kDeg, 70 * kDeg};
  rq.beta = {40 * kDeg, -30 * kDeg};
  const Eigen::Vector3d n =
      rope(rq.alpha[0], rq.beta[0]).cross(rope(rq.alpha[1], rq.beta[1])).normalized();
  VectorQ q = VectorQ::Zero(), qd = VectorQ::Zero(), qdd;
  q(qi::kAlpha1) = rq.alpha[0];
  q(qi::kBeta1) = rq.beta[0];
  q(qi::kAlpha2) = rq.alpha[1];
  q(qi::kBeta2) = rq.beta[1];
  for (int trial = 0; trial < 5; ++trial) {
    q(qi::kPhi1) = 0.1 * trial;
    q(qi::kTheta1) = -0.2 + 0.07 * trial;
    q(qi::kPsi2) = 0.3 * trial;
    q(qi::kTheta2) = 0.05 * trial;
    VectorU u;
    for (int i = 0; i < kNu; ++i) u(i) = 500.0 + 37.0 * i + 11.0 * trial;
    accelerations<double>(p, q, qd, u, qdd);
    EXPECT_NEAR(n.dot(qdd.segment<3>(qi::kXP)), -p.gravity * n.z(), 1e-12) << trial;
  }
}

}  // namespace
