// Parameter validation (params.hpp) and state checks (model.hpp: check_state).
// Oracles: the paper's table 2 typed in here, and the field names as a user would write
// them; every field is broken one at a time.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "slungload/model/model.hpp"
#include "slungload/model/params.hpp"
#include "slungload/model/state.hpp"
#include "slungload/model/constants.hpp"
#include "support/fixtures.hpp"

namespace {

using namespace slungload;

constexpr double kDeg = kDegToRad;
const double kNaN = std::numeric_limits<double>::quiet_NaN();
const double kInf = std::numeric_limits<double>::infinity();

TEST(Params, DefaultsAreTable2AndValid) {
  const Params p;
  EXPECT_DOUBLE_EQ(p.payload_mass, 0.2);
  EXPECT_DOUBLE_EQ(p.gravity, 9.81);
  EXPECT_DOUBLE_EQ(p.rotor_inertia, 4.4e-5);
  for (int k = 0; k < kNumQuads; ++k) {
    EXPECT_DOUBLE_EQ(p.quad[k].mass, 0.55);
    EXPECT_DOUBLE_EQ(p.quad[k].inertia[0], 4.4e-3);
    EXPECT_DOUBLE_EQ(p.quad[k].inertia[1], 4.4e-3);
    EXPECT_DOUBLE_EQ(p.quad[k].inertia[2], 8.8e-3);
    EXPECT_DOUBLE_EQ(p.quad[k].arm_length, 0.17);
    EXPECT_DOUBLE_EQ(p.quad[k].rope_length, 1.0);
  }
  EXPECT_GT(p.k_thrust, 0.0);
  EXPECT_GT(p.k_moment, 0.0);
  EXPECT_EQ(p.drag_model, RotorDragModel::kPaperHubForces);
  const ParamCheck c = validate(p);
  EXPECT_TRUE(c.ok) << c.field << ": " << c.reason;
  EXPECT_STREQ(c.field, "");
}

/// A named accessor to one positive field.
struct Field {
  std::string name;
  std::function<double&(Params&)> ref;
};

std::vector<Field> positive_fields() {
  std::vector<Field> f = {
      {"payload_mass", [](Params& p) -> double& { return p.payload_mass; }},
      {"gravity", [](Params& p) -> double& { return p.gravity; }},
      {"k_thrust", [](Params& p) -> double& { return p.k_thrust; }},
      {"k_moment", [](Params& p) -> double& { return p.k_moment; }},
      {"rotor_inertia", [](Params& p) -> double& { return p.rotor_inertia; }},
  };
  for (int k = 0; k < kNumQuads; ++k) {
    const std::string q = "quad[" + std::to_string(k) + "].";
    const auto uk = static_cast<std::size_t>(k);
    f.push_back({q + "mass", [uk](Params& p) -> double& { return p.quad[uk].mass; }});
    f.push_back({q + "arm_length", [uk](Params& p) -> double& { return p.quad[uk].arm_length; }});
    f.push_back(
        {q + "rope_length", [uk](Params& p) -> double& { return p.quad[uk].rope_length; }});
    for (std::size_t i = 0; i < 3; ++i)
      f.push_back({q + "inertia[" + std::to_string(i) + "]",
                   [uk, i](Params& p) -> double& { return p.quad[uk].inertia[i]; }});
  }
  return f;
}

TEST(Params, EveryPositiveFieldRejectsNonFiniteAndNonPositive) {
  const std::vector<Field> fields = positive_fields();
  ASSERT_EQ(fields.size(), 5u + 2u * 6u);  // every double of Params but the speed bounds
  for (const Field& f : fields) {
    for (double bad : {kNaN, kInf, -kInf}) {
      Params p;
      f.ref(p) = bad;
      const ParamCheck c = validate(p);
      EXPECT_FALSE(c.ok) << f.name << " = " << bad;
      EXPECT_EQ(std::string(c.field), f.name) << "value " << bad;
      EXPECT_STREQ(c.reason, "must be finite") << f.name;
    }
    for (double bad : {0.0, -0.0, -1.0, -1e-300}) {
      Params p;
      f.ref(p) = bad;
      const ParamCheck c = validate(p);
      EXPECT_FALSE(c.ok) << f.name << " = " << bad;
      EXPECT_EQ(std::string(c.field), f.name) << "value " << bad;
      EXPECT_STREQ(c.reason, "must be > 0") << f.name;
    }
    // Tiny and large positive values are physically odd but valid.
    for (double good : {1e-300, 1e300}) {
      Params p;
      f.ref(p) = good;
      EXPECT_TRUE(validate(p).ok) << f.name << " = " << good;
    }
  }
}

TEST(Params, FirstOffendingFieldIsNamed) {
  Params p;
  p.quad[1].rope_length = -1.0;
  p.k_moment = kNaN;
  const ParamCheck c = validate(p);  // declaration order: quad[] before k_moment
  EXPECT_FALSE(c.ok);
  EXPECT_STREQ(c.field, "quad[1].rope_length");
}

TEST(Params, RotorSpeedBounds) {
  // rotor_speed_min: finite and >= 0 (0 rad/s, a stopped rotor, is the default and valid).
  {
    Params p;
    p.rotor_speed_min = 0.0;
    EXPECT_TRUE(validate(p).ok);
  }
  for (double bad : {kNaN, kInf, -kInf, -1.0, -1e-12}) {
    Params p;
    p.rotor_speed_min = bad;
    const ParamCheck c = validate(p);
    EXPECT_FALSE(c.ok) << "rotor_speed_min = " << bad;
    // +inf also fails max > min; the min check comes first and must name min.
    EXPECT_STREQ(c.field, "rotor_speed_min") << bad;
  }
  // rotor_speed_max: finite and strictly above the minimum (so > 0 with the default min).
  for (double bad : {kNaN, kInf, -kInf, 0.0, -5.0}) {
    Params p;
    p.rotor_speed_max = bad;
    const ParamCheck c = validate(p);
    EXPECT_FALSE(c.ok) << "rotor_speed_max = " << bad;
    EXPECT_STREQ(c.field, "rotor_speed_max") << bad;
  }
  {
    Params p;
    p.rotor_speed_min = 500.0;
    p.rotor_speed_max = 500.0;  // empty range
    EXPECT_STREQ(validate(p).field, "rotor_speed_max");
    p.rotor_speed_max = 499.0;
    EXPECT_STREQ(validate(p).field, "rotor_speed_max");
    p.rotor_speed_max = 501.0;
    EXPECT_TRUE(validate(p).ok);
  }
}

// ---------------------------------------------------------------------------------------
// check_state

VectorX nominal_state() {
  VectorX x = fixtures::hover_configuration();
  for (int i = 0; i < kNq; ++i) x(x_vel(i)) = 0.1 * (i + 1);
  return x;
}

TEST(CheckState, NominalIsOk) {
  const StateCheck c = check_state(nominal_state());
  EXPECT_TRUE(c.ok());
  EXPECT_EQ(c.status, StateStatus::kOk);
  EXPECT_EQ(c.index, -1);
}

TEST(CheckState, NonFiniteEntryIsFlaggedWithItsIndex) {
  for (int i = 0; i < kNx; ++i) {
    for (double bad : {kNaN, kInf, -kInf}) {
      VectorX x = nominal_state();
      x(i) = bad;
      const StateCheck c = check_state(x);
      EXPECT_EQ(c.status, StateStatus::kNonFinite) << "x(" << i << ") = " << bad;
      EXPECT_EQ(c.index, i);
    }
  }
  // The first one wins, and non-finite takes precedence over a singular angle.
  VectorX x = nominal_state();
  x(x_pos(qi::kBeta1)) = kPi / 2;
  x(x_vel(qi::kPsi2)) = kNaN;
  x(x_pos(qi::kPsi2)) = kNaN;
  const StateCheck c = check_state(x);
  EXPECT_EQ(c.status, StateStatus::kNonFinite);
  EXPECT_EQ(c.index, x_pos(qi::kPsi2));
}

TEST(CheckState, RopeAngleNear90DegIsSingular) {
  for (int k = 0; k < kNumQuads; ++k) {
    const int b = qi::beta(k);
    // Within the default 5 degree margin of +-90 deg (and of the equivalent 270 deg).
    for (double beta_deg : {90.0, 89.0, 85.5, 94.9, -90.0, -86.0, 270.0}) {
      VectorX x = nominal_state();
      x(x_pos(b)) = beta_deg * kDeg;
      const StateCheck c = check_state(x);
      EXPECT_EQ(c.status, StateStatus::kRopeSingular) << "beta" << k + 1 << " = " << beta_deg;
      EXPECT_EQ(c.index, b);
    }
    // Outside the margin.
    for (double beta_deg : {84.5, -84.5, 0.0, 60.0, 95.5, 180.0}) {
      VectorX x = nominal_state();
      x(x_pos(b)) = beta_deg * kDeg;
      EXPECT_TRUE(check_state(x).ok()) << "beta" << k + 1 << " = " << beta_deg;
    }
    // A wider margin flags 80 deg.
    VectorX x = nominal_state();
    x(x_pos(b)) = 80.0 * kDeg;
    EXPECT_TRUE(check_state(x).ok());
    EXPECT_EQ(check_state(x, 15.0 * kDeg).status, StateStatus::kRopeSingular);
  }
}

TEST(CheckState, PitchNear90DegIsSingular) {
  for (int k = 0; k < kNumQuads; ++k) {
    const int t = qi::eta(k) + 1;
    ASSERT_EQ(t, k == 0 ? qi::kTheta1 : qi::kTheta2);
    for (double theta_deg : {90.0, 87.0, -90.0, -93.0}) {
      VectorX x = nominal_state();
      x(x_pos(t)) = theta_deg * kDeg;
      const StateCheck c = check_state(x);
      EXPECT_EQ(c.status, StateStatus::kAttitudeSingular) << "theta" << k + 1 << " = " << theta_deg;
      EXPECT_EQ(c.index, t);
    }
    for (double theta_deg : {80.0, -80.0, 0.0}) {
      VectorX x = nominal_state();
      x(x_pos(t)) = theta_deg * kDeg;
      EXPECT_TRUE(check_state(x).ok()) << "theta" << k + 1 << " = " << theta_deg;
    }
    // Roll and yaw have no singularity in Z-Y-X angles.
    VectorX x = nominal_state();
    x(x_pos(qi::eta(k))) = 90.0 * kDeg;
    x(x_pos(qi::eta(k) + 2)) = 90.0 * kDeg;
    EXPECT_TRUE(check_state(x).ok());
  }
}

TEST(CheckState, StatusNamesAndInputCheck) {
  for (StateStatus s : {StateStatus::kOk, StateStatus::kNonFinite, StateStatus::kRopeSingular,
                        StateStatus::kAttitudeSingular})
    EXPECT_GT(std::string(to_string(s)).size(), 1u);
  EXPECT_STRNE(to_string(StateStatus::kRopeSingular), to_string(StateStatus::kAttitudeSingular));
  VectorU u = VectorU::Constant(600.0);
  EXPECT_EQ(first_non_finite(u), -1);
  u(5) = kNaN;
  u(6) = kInf;
  EXPECT_EQ(first_non_finite(u), 5);
}

}  // namespace
