#pragma once
// State, input and coordinate layout of the two-quadrotor slung-load system.
//
//   q  (13) = [xP, yP, zP, a1, b1, phi1, theta1, psi1, a2, b2, phi2, theta2, psi2]
//   x  (26) = [q0, qd0, q1, qd1, ..., q12, qd12]   (positions and rates interleaved, eq. 9)
//   u  (8)  = [w1, w2, w3, w4, w5, w6, w7, w8]      rotor speeds in rad/s
//             (w1..w4 quadrotor 1, w5..w8 quadrotor 2)
//
// Angles in radians, lengths in metres.
#include <Eigen/Core>

namespace slungload {

constexpr int kNq = 13;  ///< generalised coordinates
constexpr int kNx = 26;  ///< state dimension
constexpr int kNu = 8;   ///< input dimension (rotor speeds)
constexpr int kNumQuads = 2;
constexpr int kRotorsPerQuad = 4;

/// Named indices into q (and into qdot, qddot).
namespace qi {
constexpr int kXP = 0;
constexpr int kYP = 1;
constexpr int kZP = 2;
constexpr int kAlpha1 = 3;
constexpr int kBeta1 = 4;
constexpr int kPhi1 = 5;
constexpr int kTheta1 = 6;
constexpr int kPsi1 = 7;
constexpr int kAlpha2 = 8;
constexpr int kBeta2 = 9;
constexpr int kPhi2 = 10;
constexpr int kTheta2 = 11;
constexpr int kPsi2 = 12;
/// First index of quadrotor k's block [alpha, beta, phi, theta, psi], k = 0 or 1.
constexpr int quad_block(int k) { return k == 0 ? kAlpha1 : kAlpha2; }
/// Index of alpha_k, beta_k and of the Euler angles eta_k = [phi, theta, psi].
constexpr int alpha(int k) { return quad_block(k); }
constexpr int beta(int k) { return quad_block(k) + 1; }
constexpr int eta(int k) { return quad_block(k) + 2; }
}  // namespace qi

/// Index in x of coordinate i and of its rate.
constexpr int x_pos(int i) { return 2 * i; }
constexpr int x_vel(int i) { return 2 * i + 1; }

/// Index in u of rotor j (0..3) of quadrotor k (0..1).
constexpr int u_rotor(int k, int j) { return kRotorsPerQuad * k + j; }

template <typename S> using Vec3 = Eigen::Matrix<S, 3, 1>;
template <typename S> using Mat3 = Eigen::Matrix<S, 3, 3>;
template <typename S> using VecQ = Eigen::Matrix<S, kNq, 1>;
template <typename S> using MatQ = Eigen::Matrix<S, kNq, kNq>;
template <typename S> using VecX = Eigen::Matrix<S, kNx, 1>;
template <typename S> using VecU = Eigen::Matrix<S, kNu, 1>;
template <typename S> using MatXX = Eigen::Matrix<S, kNx, kNx>;
template <typename S> using MatXU = Eigen::Matrix<S, kNx, kNu>;

using Vector3 = Vec3<double>;
using VectorQ = VecQ<double>;
using MatrixQ = MatQ<double>;
using VectorX = VecX<double>;
using VectorU = VecU<double>;
using MatrixXX = MatXX<double>;
using MatrixXU = MatXU<double>;

/// Split x into (q, qdot).
template <typename DerivedX, typename S>
inline void split_state(const Eigen::MatrixBase<DerivedX>& x, VecQ<S>& q, VecQ<S>& qd) {
  for (int i = 0; i < kNq; ++i) {
    q(i) = x(x_pos(i));
    qd(i) = x(x_vel(i));
  }
}

/// Join (q, qdot) into x.
template <typename S>
inline void join_state(const VecQ<S>& q, const VecQ<S>& qd, VecX<S>& x) {
  for (int i = 0; i < kNq; ++i) {
    x(x_pos(i)) = q(i);
    x(x_vel(i)) = qd(i);
  }
}

/// Short names of the coordinates, in q order (for CSV headers and messages).
inline const char* coordinate_name(int i) {
  static const char* const kNames[kNq] = {"xP",     "yP",   "zP",     "alpha1", "beta1",
                                          "phi1",   "theta1", "psi1", "alpha2", "beta2",
                                          "phi2",   "theta2", "psi2"};
  return (i >= 0 && i < kNq) ? kNames[i] : "?";
}
/// True for coordinates that are angles (rad), false for lengths (m).
constexpr bool coordinate_is_angle(int i) { return i >= qi::kAlpha1; }

}  // namespace slungload
