// The quasi-static reference shape (reference_shape.hpp). Oracles independent of its
// construction:
//   - under a constant payload acceleration a, the state and rotor speeds it returns are a
//     relative equilibrium of the hand-derived model (model.hpp): q_ddot = (a, 0, ..., 0);
//   - with a = 0 it is the trim itself;
//   - its angle rates agree with the derivative of its angles along a time-varying path,
//     taken here by a much finer central difference;
//   - where the equilibrium does not exist (effective gravity near zero) it returns false
//     and the trim reference, never a non-finite state.
#include <gtest/gtest.h>

#include <cmath>

#include "slungload/model/hover.hpp"
#include "slungload/model/model.hpp"
#include "slungload/reference/reference_paths.hpp"
#include "slungload/reference/reference_shape.hpp"

namespace slungload {
namespace {

/// p(t) = p0 + v0 t + a t^2 / 2.
class ConstantAcceleration final : public PayloadReference {
 public:
  ConstantAcceleration(const Vector3& p0, const Vector3& v0, const Vector3& a)
      : p0_(p0), v0_(v0), a_(a) {}
  void sample(double t, PayloadSample& s) const noexcept override {
    s.position = p0_ + v0_ * t + 0.5 * a_ * t * t;
    s.velocity = v0_ + a_ * t;
    s.acceleration = a_;
  }
  const char* name() const noexcept override { return "constant_acceleration"; }

 private:
  Vector3 p0_, v0_, a_;
};

void split(const VectorX& x, VectorQ& q, VectorQ& qd) {
  for (int i = 0; i < kNq; ++i) {
    q(i) = x(x_pos(i));
    qd(i) = x(x_vel(i));
  }
}

TEST(QuasiStaticReference, IsARelativeEquilibriumOfTheModelUnderConstantAcceleration) {
  const Params p;
  const HoverTrim tr = symmetric_hover_trim(p);
  const Vector3 cases[] = {Vector3(3.0, 0.0, 0.0),   Vector3(0.0, -5.0, 0.0),
                           Vector3(0.0, 0.0, 4.0),   Vector3(0.0, 0.0, -6.0),
                           Vector3(2.0, 4.0, -3.0), Vector3(-1.5, 6.0, 2.5)};
  for (const Vector3& a : cases) {
    const ConstantAcceleration ref(Vector3(0.0, 0.0, 1.0), Vector3(1.0, -2.0, 0.5), a);
    VectorX x;
    VectorU u;
    ASSERT_TRUE(quasi_static_reference_state(ref, 0.7, 1e-3, tr.x, tr.u, p.gravity, x, u))
        << a.transpose();
    VectorQ q, qd, qdd;
    split(x, q, qd);
    accelerations<double>(p, q, qd, u, qdd);
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(qdd(i), a(i), 1e-9) << a.transpose();
    for (int i = 3; i < kNq; ++i) EXPECT_NEAR(qdd(i), 0.0, 1e-9) << i << ": " << a.transpose();
    // a constant acceleration: every angle is constant, so are the rates
    for (int i = 3; i < kNq; ++i) EXPECT_NEAR(qd(i), 0.0, 1e-9) << i;
    // the payload's own position and velocity are the sample's
    PayloadSample s;
    ref.sample(0.7, s);
    for (int i = 0; i < 3; ++i) {
      EXPECT_DOUBLE_EQ(q(i), s.position(i));
      EXPECT_DOUBLE_EQ(qd(i), s.velocity(i));
    }
  }
}

TEST(QuasiStaticReference, WithoutAccelerationIsTheTrim) {
  const Params p;
  const HoverTrim tr = symmetric_hover_trim(p);
  const HoverReference ref(Vector3(0.0, 0.0, 1.0));
  VectorX x;
  VectorU u;
  ASSERT_TRUE(quasi_static_reference_state(ref, 2.0, 1e-3, tr.x, tr.u, p.gravity, x, u));
  EXPECT_LT((x - tr.x).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((u - tr.u).cwiseAbs().maxCoeff(), 1e-9);
}

TEST(QuasiStaticReference, RatesAreTheDerivativeOfTheAnglesAlongTheFigureEight) {
  const Params p;
  const HoverTrim tr = symmetric_hover_trim(p);
  FigureEightSpec spec;
  const FigureEightReference ref(spec, Vector3(0.0, 0.0, 1.0));
  for (double t : {0.5, 2.0, 3.3, 7.9}) {
    VectorX x, xm, xp;
    VectorU u;
    const double h = 1e-5;
    ASSERT_TRUE(quasi_static_reference_state(ref, t, 5e-3, tr.x, tr.u, p.gravity, x, u));
    ASSERT_TRUE(quasi_static_reference_state(ref, t - h, 5e-3, tr.x, tr.u, p.gravity, xm, u));
    ASSERT_TRUE(quasi_static_reference_state(ref, t + h, 5e-3, tr.x, tr.u, p.gravity, xp, u));
    for (int i = 3; i < kNq; ++i) {
      const double d = (xp(x_pos(i)) - xm(x_pos(i))) / (2.0 * h);
      // the coarse difference (5 ms) against a fine one: O(delta^2) apart
      EXPECT_NEAR(x(x_vel(i)), d, 2e-3 * (1.0 + std::abs(d))) << "t " << t << " q" << i;
    }
  }
}

TEST(QuasiStaticReference, NoEquilibriumGivesFalseAndTheTrimReference) {
  const Params p;
  const HoverTrim tr = symmetric_hover_trim(p);
  // free fall: g' = 0
  const ConstantAcceleration falling(Vector3(0.0, 0.0, 1.0), Vector3::Zero(),
                                     Vector3(0.0, 0.0, -p.gravity));
  VectorX x, x_trim_ref;
  VectorU u;
  EXPECT_FALSE(quasi_static_reference_state(falling, 1.0, 1e-3, tr.x, tr.u, p.gravity, x, u));
  reference_state(falling, tr.x, 1.0, x_trim_ref);
  EXPECT_EQ(x, x_trim_ref);
  EXPECT_EQ(u, tr.u);
  // a sideways acceleration that tips a rope past its chart (beta' near 90 deg)
  const ConstantAcceleration sideways(Vector3(0.0, 0.0, 1.0), Vector3::Zero(),
                                      Vector3(-30.0, 0.0, 0.0));
  EXPECT_FALSE(quasi_static_reference_state(sideways, 1.0, 1e-3, tr.x, tr.u, p.gravity, x, u));
  EXPECT_TRUE(x.allFinite());
  // delta must be > 0
  const HoverReference hover(Vector3(0.0, 0.0, 1.0));
  EXPECT_FALSE(quasi_static_reference_state(hover, 1.0, 0.0, tr.x, tr.u, p.gravity, x, u));
}

}  // namespace
}  // namespace slungload
