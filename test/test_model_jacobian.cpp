// The closed-form acceleration Jacobian (model_jacobian.hpp) against two independent oracles:
//  * forward-mode autodiff through accelerations() (28 dual directions): agreement to
//    round-off, entry by entry relative to the Jacobian's scale, at random states far from the
//    trim, for both rotor drag models and for two unequal quadrotors (so a swapped index or a
//    per-quadrotor parameter read from the wrong quadrotor shows);
//  * the structural zeros the closed form relies on (attitude rows free of the rope and of
//    the other quadrotor, translational rows free of the attitude rates): the autodiff
//    Jacobian has exact zeros there.
// The value qdd must equal accelerations() bit for bit (the same code computes it).
// The float instantiation is compared with the double one (single-precision round-off).
// The structured LQ products of the semi-implicit Euler step (discrete.hpp lq_products,
// lq_gradient) against the dense [A B]^T P [A B] and [A B]^T p with A, B from the cache.
// The rope-tension Jacobian (tension_jacobian) against autodiff of accelerations_and_tensions
// (with and without external forces), and its tensions bit for bit.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "slungload/model/discrete.hpp"
#include "slungload/model/model_jacobian.hpp"
#include "support/fixtures.hpp"

namespace {
using namespace slungload;

Params unequal_params(RotorDragModel drag) {
  Params p;
  p.drag_model = drag;
  p.payload_mass = 0.31;
  p.quad[1].mass = 0.62;
  p.quad[1].rope_length = 1.3;
  p.quad[1].arm_length = 0.21;
  p.quad[1].inertia = {5.1e-3, 4.0e-3, 9.3e-3};
  return p;
}

// A random state: angles within +-0.6 rad of the hover configuration, rates within +-2 rad/s
// (payload velocity +-2 m/s), rotor speeds 200..900 rad/s.
void random_point(std::mt19937& rng, VectorQ& q, VectorQ& qd, VectorU& u) {
  std::uniform_real_distribution<double> ang(-0.6, 0.6), rate(-2.0, 2.0), w(200.0, 900.0);
  const VectorX xh = fixtures::hover_configuration();
  for (int i = 0; i < kNq; ++i) {
    q(i) = xh(x_pos(i)) + ang(rng);
    qd(i) = rate(rng);
  }
  for (int j = 0; j < kNu; ++j) u(j) = w(rng);
}

class ModelJacobian : public ::testing::TestWithParam<RotorDragModel> {};

TEST_P(ModelJacobian, ClosedFormMatchesAutodiffToRoundOff) {
  std::mt19937 rng(7);
  for (const Params& p : {unequal_params(GetParam()), [] {
                            Params d;
                            return d;
                          }()}) {
    Params pp = p;
    pp.drag_model = GetParam();
    double worst = 0.0;
    for (int trial = 0; trial < 200; ++trial) {
      VectorQ q, qd, qdd_cf, qdd_ad, qdd_ref;
      VectorU u;
      random_point(rng, q, qd, u);
      AccelJacobian<double> Jcf, Jad;
      acceleration_jacobian<double>(pp, q, qd, u, qdd_cf, Jcf);
      acceleration_jacobian_autodiff(pp, q, qd, u, qdd_ad, Jad);
      accelerations<double>(pp, q, qd, u, qdd_ref);
      ASSERT_TRUE((qdd_cf.array() == qdd_ref.array()).all()) << "trial " << trial;
      // scale of each row: the largest autodiff entry of the row (its magnitude is set by
      // thrust over inertia, gravity over rope length, ...; the entries are sums of terms of
      // that size, so round-off is ~eps x row scale x a few dozen operations)
      for (int i = 0; i < kNq; ++i) {
        const double scale = 1.0 + Jad.row(i).cwiseAbs().maxCoeff();
        for (int c = 0; c < kNumAccelInputs; ++c) {
          const double err = std::abs(Jcf(i, c) - Jad(i, c)) / scale;
          worst = std::max(worst, err);
          ASSERT_LE(err, 1e-12) << "row " << i << " column " << c << " trial " << trial
                                << ": closed form " << Jcf(i, c) << " autodiff " << Jad(i, c);
        }
      }
    }
    std::printf("worst relative difference: %.2e\n", worst);
  }
}

TEST_P(ModelJacobian, StructuralZerosHoldInTheAutodiffJacobian) {
  const Params p = unequal_params(GetParam());
  std::mt19937 rng(11);
  VectorQ q, qd, qdd;
  VectorU u;
  random_point(rng, q, qd, u);
  AccelJacobian<double> J;
  acceleration_jacobian_autodiff(p, q, qd, u, qdd, J);
  for (int k = 0; k < kNumQuads; ++k) {
    const int other = 1 - k;
    for (int r = 0; r < 3; ++r) {
      const int row = qi::eta(k) + r;
      // attitude rows: no rope angle or rate, no yaw, nothing of the other quadrotor
      for (int i = 3; i < kNq; ++i) {
        const bool own_attitude = i >= qi::eta(k) && i < qi::eta(k) + 3;
        if (!own_attitude || i == qi::eta(k) + 2) {
          EXPECT_EQ(J(row, jac_q(i)), 0.0) << row << " q" << i;
        }
        if (!own_attitude) {
          EXPECT_EQ(J(row, jac_qd(i)), 0.0) << row << " qd" << i;
        }
      }
      for (int j = 0; j < kRotorsPerQuad; ++j) EXPECT_EQ(J(row, jac_u(u_rotor(other, j))), 0.0);
    }
  }
  const int trans_rows[7] = {0, 1, 2, qi::alpha(0), qi::beta(0), qi::alpha(1), qi::beta(1)};
  for (int row : trans_rows)
    for (int k = 0; k < kNumQuads; ++k)
      for (int r = 0; r < 3; ++r) EXPECT_EQ(J(row, jac_qd(qi::eta(k) + r)), 0.0) << row;
}

TEST_P(ModelJacobian, FloatInstantiationAgreesWithDouble) {
  const Params p = unequal_params(GetParam());
  std::mt19937 rng(3);
  for (int trial = 0; trial < 50; ++trial) {
    VectorQ q, qd, qdd;
    VectorU u;
    random_point(rng, q, qd, u);
    AccelJacobian<double> Jd;
    acceleration_jacobian<double>(p, q, qd, u, qdd, Jd);
    VecQ<float> qf = q.cast<float>(), qdf = qd.cast<float>(), qddf;
    VecU<float> uf = u.cast<float>();
    AccelJacobian<float> Jf;
    acceleration_jacobian<float>(p, qf, qdf, uf, qddf, Jf);
    for (int i = 0; i < kNq; ++i) {
      const double scale = 1.0 + Jd.row(i).cwiseAbs().maxCoeff();
      // float inputs are rounded (relative 6e-8 of rotor speeds ~1e3 and angles ~1): the
      // Jacobian moves by ~1e-6 of its scale at most; 1e-4 leaves margin for cancellation
      EXPECT_LE((Jf.row(i).cast<double>() - Jd.row(i)).cwiseAbs().maxCoeff() / scale, 1e-4)
          << "row " << i;
    }
  }
}

TEST_P(ModelJacobian, StructuredLqProductsMatchTheDenseProducts) {
  const Params p = unequal_params(GetParam());
  std::mt19937 rng(5);
  std::normal_distribution<double> nd(0.0, 1.0);
  for (double dt : {1e-3, 1e-2}) {
    const SlungLoadDiscrete model(p, dt);
    for (int trial = 0; trial < 20; ++trial) {
      VectorQ q, qd;
      VectorU u;
      random_point(rng, q, qd, u);
      VectorX x, xn;
      join_state<double>(q, qd, x);
      SlungLoadDiscrete::LinearizationCache c;
      model.linearize_to_cache(x, u, xn, c);
      MatrixXX A;
      MatrixXU B;
      model.linearization_from_cache(c, A, B);
      // a random symmetric positive definite P with entries of mixed magnitude, and a p
      Eigen::Matrix<double, kNx, kNx> G;
      for (int i = 0; i < kNx; ++i)
        for (int j = 0; j < kNx; ++j) G(i, j) = nd(rng) * std::pow(10.0, (i + j) % 4);
      MatrixXX P = G * G.transpose();
      for (int j = 0; j < kNx; ++j)
        for (int i = j + 1; i < kNx; ++i) P(j, i) = P(i, j);
      VectorX pv;
      for (int i = 0; i < kNx; ++i) pv(i) = nd(rng) * 100.0;
      // the products take and give P, p, H, g in the model's product order (lq_index: the
      // state entry at each position; the inputs after the states): permute here with an
      // explicit permutation matrix, independently of the model's own indexing
      Eigen::Matrix<double, kNx + kNu, kNx + kNu> Pi = decltype(Pi)::Zero();
      for (int k = 0; k < kNx; ++k) Pi(k, SlungLoadDiscrete::lq_index(k)) = 1.0;
      for (int j = 0; j < kNu; ++j) Pi(kNx + j, kNx + j) = 1.0;
      ASSERT_TRUE((Pi * Pi.transpose()).isIdentity(0.0)) << "lq_index must be a permutation";
      const MatrixXX Pis = Pi.topLeftCorner<kNx, kNx>();
      const MatrixXX Po = Pis * P * Pis.transpose();
      const VectorX po = Pis * pv;
      SlungLoadDiscrete::LqHessian H;
      SlungLoadDiscrete::LqGradient g, g2;
      model.lq_products(c, Po, po, H, g);
      model.lq_gradient(c, po, g2);
      Eigen::Matrix<double, kNx, kNx + kNu> AB;
      AB << A, B;
      const SlungLoadDiscrete::LqHessian Hd = Pi * (AB.transpose() * P * AB) * Pi.transpose();
      const SlungLoadDiscrete::LqGradient gd = Pi * (AB.transpose() * pv);
      ASSERT_TRUE(H == H.transpose()) << "H must be exactly symmetric";
      ASSERT_TRUE(g == g2);
      // scale: |A|^2 |P| bounds every entry's summands
      const double scale_h = AB.cwiseAbs().maxCoeff() * AB.cwiseAbs().maxCoeff() *
                             P.cwiseAbs().maxCoeff() * kNx;
      const double scale_g = AB.cwiseAbs().maxCoeff() * pv.cwiseAbs().maxCoeff() * kNx;
      EXPECT_LE((H - Hd).cwiseAbs().maxCoeff() / scale_h, 1e-14) << "dt " << dt;
      EXPECT_LE((g - gd).cwiseAbs().maxCoeff() / scale_g, 1e-14) << "dt " << dt;
    }
  }
}

// The tension Jacobian of the constraint layer against forward-mode autodiff through
// accelerations_and_tensions(): an independent path (rope_tensions of model.hpp, the
// quadrotor's Newton equation, differentiated by dual numbers) for the closed form's
// T_k = rho_k . e_k directions. With external forces too (the MPC plans with its estimate).
TEST_P(ModelJacobian, TensionJacobianMatchesAutodiff) {
  const Params p = unequal_params(GetParam());
  std::mt19937 rng(23);
  using AD = AutoDiffAccelT<double>;
  double worst = 0.0;
  for (int trial = 0; trial < 100; ++trial) {
    VectorQ q, qd, qdd;
    VectorU u;
    random_point(rng, q, qd, u);
    ExternalForces<double> ext;
    const bool with_ext = trial % 2 == 1;
    if (with_ext) {
      std::uniform_real_distribution<double> f(-2.0, 2.0);
      for (int i = 0; i < 3; ++i) {
        ext.payload(i) = f(rng);
        ext.quad[0](i) = f(rng);
        ext.quad[1](i) = f(rng);
      }
    }
    AccelJacobian<double> J;
    Eigen::Vector2d T, T_ref;
    TensionJacobian<double> JT;
    tension_jacobian<double>(p, q, qd, u, with_ext ? &ext : nullptr, qdd, J, T, JT);
    VectorQ qdd_ref;
    if (with_ext)
      accelerations_and_tensions<double>(p, q, qd, u, ext, qdd_ref, T_ref);
    else
      accelerations_and_tensions<double>(p, q, qd, u, qdd_ref, T_ref);
    ASSERT_TRUE((T.array() == T_ref.array()).all()) << "trial " << trial;
    // autodiff
    VecQ<AD> qa, qda, qdda;
    VecU<AD> ua;
    for (int i = 0; i < kNq; ++i) {
      qa(i) = AD(q(i), AD::DerType::Zero());
      qda(i) = AD(qd(i), AD::DerType::Zero());
      if (i >= 3) {
        qa(i).derivatives()(jac_q(i)) = 1.0;
        qda(i).derivatives()(jac_qd(i)) = 1.0;
      }
    }
    for (int j = 0; j < kNu; ++j) {
      ua(j) = AD(u(j), AD::DerType::Zero());
      ua(j).derivatives()(jac_u(j)) = 1.0;
    }
    ExternalForces<AD> ext_ad;
    for (int i = 0; i < 3; ++i) {
      ext_ad.payload(i) = AD(ext.payload(i), AD::DerType::Zero());
      for (int k = 0; k < kNumQuads; ++k) ext_ad.quad[k](i) = AD(ext.quad[k](i), AD::DerType::Zero());
    }
    Eigen::Matrix<AD, 2, 1> Ta;
    accelerations_and_tensions<AD>(p, qa, qda, ua, ext_ad, qdda, Ta);
    for (int k = 0; k < kNumQuads; ++k) {
      const double scale = 1.0 + Ta(k).derivatives().cwiseAbs().maxCoeff();
      for (int c = 0; c < kNumAccelInputs; ++c) {
        const double err = std::abs(JT(k, c) - Ta(k).derivatives()(c)) / scale;
        worst = std::max(worst, err);
        ASSERT_LE(err, 1e-12) << "rope " << k << " column " << c << " trial " << trial
                              << ": closed form " << JT(k, c) << " autodiff "
                              << Ta(k).derivatives()(c);
      }
    }
  }
  std::printf("tension Jacobian, worst relative difference: %.2e\n", worst);
}

INSTANTIATE_TEST_SUITE_P(DragModels, ModelJacobian,
                         ::testing::Values(RotorDragModel::kPaperHubForces,
                                           RotorDragModel::kPureYawTorque));

}  // namespace
