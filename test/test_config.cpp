// Tests of the experiment configuration (src/io/config.*): the TOML reader, validate() and
// to_json(). Every error must name its key; the committed configs/spiral.toml must be the
// defaults (it "lists every key with its default"); the new keys round-trip.
#include "config.hpp"
#include "slungload/control/mpc.hpp"

#include <gtest/gtest.h>
#include <unistd.h>  // getpid

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

namespace {

using slungload::io::ConfigError;
using slungload::io::ExperimentConfig;
using slungload::io::load_config;
using slungload::io::to_json;
using slungload::io::validate;

namespace fs = std::filesystem;

/// A fresh directory for this test's files (per process: CI runs the gcc and the sanitizer
/// suites at the same time).
fs::path test_dir() {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  const fs::path d = fs::temp_directory_path() /
                     ("slungload_test_config_" + std::to_string(::getpid())) /
                     (std::string(info->test_suite_name()) + "." + info->name());
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

/// Writes `text` to dir/name and returns the path.
std::string write(const fs::path& dir, const std::string& name, const std::string& text) {
  const fs::path p = dir / name;
  std::ofstream(p) << text;
  return p.string();
}

/// The message of the ConfigError that loading `text` throws ("" if none).
std::string load_error(const std::string& text) {
  const std::string path = write(test_dir(), "c.toml", text);
  try {
    load_config(path);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

/// The message of the ConfigError that validate(c) throws ("" if none).
std::string validate_error(const ExperimentConfig& c) {
  try {
    validate(c);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

bool contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

// ---------------------------------------------------------------------------------------
// The committed file

TEST(ConfigFile, CommittedSpiralTomlIsExactlyTheDefaults) {
  const ExperimentConfig c = load_config(std::string(SLUNGLOAD_SOURCE_DIR) + "/configs/spiral.toml");
  EXPECT_EQ(to_json(c), to_json(ExperimentConfig{})) << to_json(c).dump(1);
}

TEST(ConfigFile, DefaultsValidate) { EXPECT_EQ(validate_error(ExperimentConfig{}), ""); }

// Every committed configuration loads (the README's and the docs' commands name them): a key
// renamed or removed, or a value a default change left out of range, fails here, not in a
// user's campaign. The files that pin an old default must still differ from the defaults.
TEST(ConfigFile, EveryCommittedConfigLoads) {
  int n = 0;
  for (const auto& e : std::filesystem::directory_iterator(std::string(SLUNGLOAD_SOURCE_DIR) +
                                                           "/configs")) {
    if (e.path().extension() != ".toml") continue;
    ++n;
    EXPECT_NO_THROW({
      const ExperimentConfig c = load_config(e.path().string());
      EXPECT_EQ(validate_error(c), "") << e.path();
      if (e.path().filename() != "spiral.toml")
        EXPECT_NE(to_json(c), to_json(ExperimentConfig{})) << e.path() << " is the default";
    }) << e.path();
  }
  EXPECT_GE(n, 2);
}

TEST(ConfigFile, ToJsonCarriesTheNewKeys) {
  const nlohmann::json j = to_json(ExperimentConfig{});
  EXPECT_EQ(j.at("reference").at("kind"), "spiral");
  EXPECT_EQ(j.at("reference").at("file"), "");
  EXPECT_EQ(j.at("figure8").at("peak_speed"), 5.0);
  EXPECT_EQ(j.at("figure8").at("peak_acceleration"), 8.0);
  EXPECT_EQ(j.at("figure8").at("heading_deg"), 90.0);
  EXPECT_EQ(j.at("ilqr").at("terminal_weight"), "dare");
  EXPECT_EQ(j.at("ilqr").at("initialization"), "lqr");
  EXPECT_EQ(j.at("ilqr").at("accept_iteration_limit"), true);
}

// ---------------------------------------------------------------------------------------
// Integers: no narrowing

TEST(ConfigIntegers, ValueBeyondIntIsAnErrorNamingTheKey) {
  for (const char* v : {"3000000000", "-3000000000", "2147483648", "9223372036854775807"}) {
    SCOPED_TRACE(v);
    const std::string e = load_error(std::string("[ilqr]\nmax_iterations = ") + v + "\n");
    EXPECT_TRUE(contains(e, "ilqr.max_iterations")) << e;
    EXPECT_TRUE(contains(e, "does not fit in int")) << e;
    EXPECT_TRUE(contains(e, "line 2")) << e;
  }
}

// INT_MAX fits: it is read as is, and then the range check of validate() speaks.
TEST(ConfigIntegers, IntMaxIsReadAndThenRangeChecked) {
  const std::string e = load_error("[ilqr]\nmax_iterations = 2147483647\n");
  EXPECT_TRUE(contains(e, "ilqr.max_iterations")) << e;
  EXPECT_TRUE(contains(e, "must be in [1, 10000]")) << e;
  EXPECT_FALSE(contains(e, "does not fit")) << e;
}

TEST(ConfigIntegers, InRangeValueIsRead) {
  const fs::path d = test_dir();
  const ExperimentConfig c = load_config(write(d, "c.toml", "[ilqr]\nmax_iterations = 7\n"));
  EXPECT_EQ(c.ilqr.max_iterations, 7);
}

TEST(ConfigIntegers, FloatForAnIntegerIsAnError) {
  const std::string e = load_error("[ilqr]\nmax_iterations = 7.0\n");
  EXPECT_TRUE(contains(e, "ilqr.max_iterations")) << e;
  EXPECT_TRUE(contains(e, "expected an integer")) << e;
}

// ---------------------------------------------------------------------------------------
// Weights: Q = diag(state weights) is PSD iff every weight >= 0 (and finite); R = rotor I is
// positive definite iff rotor > 0.

const char* const kStateWeights[] = {"payload_position", "payload_velocity", "rope_angle",
                                     "rope_rate",        "attitude",         "attitude_rate",
                                     "yaw",              "yaw_rate"};

TEST(ConfigWeights, NegativeOrNonFiniteStateWeightNamesTheKey) {
  for (const char* key : kStateWeights)
    for (const char* v : {"-1e-12", "-5.0", "nan", "inf", "-inf"}) {
      SCOPED_TRACE(std::string(key) + " = " + v);
      const std::string e = load_error(std::string("[weights]\n") + key + " = " + v + "\n");
      EXPECT_TRUE(contains(e, std::string("weights.") + key + ":")) << e;
      EXPECT_TRUE(contains(e, ">= 0")) << e;
    }
}

// A zero state weight keeps Q PSD (that state is simply not penalised): accepted.
TEST(ConfigWeights, ZeroStateWeightIsAccepted) {
  for (const char* key : kStateWeights) {
    SCOPED_TRACE(key);
    EXPECT_EQ(load_error(std::string("[weights]\n") + key + " = 0.0\n"), "");
  }
}

TEST(ConfigWeights, RotorWeightMustBePositive) {
  for (const char* v : {"0.0", "-1e-4", "nan", "inf"}) {
    SCOPED_TRACE(v);
    const std::string e = load_error(std::string("[weights]\nrotor = ") + v + "\n");
    EXPECT_TRUE(contains(e, "weights.rotor:")) << e;
    EXPECT_TRUE(contains(e, "> 0")) << e;
  }
  EXPECT_EQ(load_error("[weights]\nrotor = 1e-12\n"), "");
}

// The same checks on a struct built in code (validate() is the one place).
TEST(ConfigWeights, ValidateChecksStructsBuiltInCode) {
  ExperimentConfig c;
  c.weights.yaw = -1.0;
  EXPECT_TRUE(contains(validate_error(c), "weights.yaw:")) << validate_error(c);
  c = ExperimentConfig{};
  c.weights.rope_rate = std::numeric_limits<double>::quiet_NaN();
  EXPECT_TRUE(contains(validate_error(c), "weights.rope_rate:")) << validate_error(c);
  c = ExperimentConfig{};
  c.weights.rotor = 0.0;
  EXPECT_TRUE(contains(validate_error(c), "weights.rotor:")) << validate_error(c);
}

// ---------------------------------------------------------------------------------------
// The new keys

TEST(ConfigNewKeys, AreReadIntoTheStructs) {
  const fs::path d = test_dir();
  const ExperimentConfig c = load_config(write(d, "c.toml",
                                               "[reference]\n"
                                               "kind = \"figure8\"\n"
                                               "[figure8]\n"
                                               "peak_speed = 2.5\n"
                                               "peak_acceleration = 3\n"  // an integer is a number
                                               "heading_deg = -30.0\n"
                                               "[ilqr]\n"
                                               "terminal_weight = \"stage\"\n"
                                               "initialization = \"trim\"\n"
                                               "accept_iteration_limit = false\n"));
  EXPECT_EQ(c.reference.kind, "figure8");
  EXPECT_EQ(c.reference.file, "");
  EXPECT_EQ(c.figure8.peak_speed, 2.5);
  EXPECT_EQ(c.figure8.peak_acceleration, 3.0);
  EXPECT_EQ(c.figure8.heading_deg, -30.0);
  EXPECT_EQ(c.ilqr.terminal_weight, "stage");
  EXPECT_EQ(c.ilqr.initialization, "trim");
  EXPECT_FALSE(c.ilqr.accept_iteration_limit);
  const nlohmann::json j = to_json(c);
  EXPECT_EQ(j.at("reference").at("kind"), "figure8");
  EXPECT_EQ(j.at("figure8").at("heading_deg"), -30.0);
  EXPECT_EQ(j.at("ilqr").at("accept_iteration_limit"), false);
}

TEST(ConfigNewKeys, EveryAllowedValueIsAccepted) {
  for (const char* k : {"spiral", "hover", "figure8"})
    EXPECT_EQ(load_error(std::string("[reference]\nkind = \"") + k + "\"\n"), "") << k;
  for (const char* k : {"dare", "stage"})
    EXPECT_EQ(load_error(std::string("[ilqr]\nterminal_weight = \"") + k + "\"\n"), "") << k;
  for (const char* k : {"lqr", "trim"})
    EXPECT_EQ(load_error(std::string("[ilqr]\ninitialization = \"") + k + "\"\n"), "") << k;
}

TEST(ConfigNewKeys, UnknownValueNamesTheKeyAndListsTheAllowedOnes) {
  struct Case {
    const char* text;
    const char* key;
    std::vector<const char*> allowed;
  };
  const Case cases[] = {
      {"[reference]\nkind = \"circle\"\n", "reference.kind:", {"spiral", "hover", "figure8", "csv"}},
      {"[reference]\nkind = \"Spiral\"\n", "reference.kind:", {"spiral", "hover", "figure8", "csv"}},
      {"[ilqr]\nterminal_weight = \"riccati\"\n", "ilqr.terminal_weight:", {"dare", "stage"}},
      {"[ilqr]\ninitialization = \"zero\"\n", "ilqr.initialization:", {"lqr", "trim"}},
      {"[ilqr]\ndiscretisation = \"euler\"\n", "ilqr.discretisation:", {"semi_implicit_euler", "rk4"}},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.text);
    const std::string e = load_error(c.text);
    EXPECT_TRUE(contains(e, c.key)) << e;
    for (const char* a : c.allowed) EXPECT_TRUE(contains(e, std::string("\"") + a + "\"")) << e;
  }
}

TEST(ConfigNewKeys, WrongTypesNameTheKey) {
  std::string e = load_error("[ilqr]\naccept_iteration_limit = 1\n");
  EXPECT_TRUE(contains(e, "ilqr.accept_iteration_limit")) << e;
  EXPECT_TRUE(contains(e, "expected true or false")) << e;
  e = load_error("[reference]\nkind = 3\n");
  EXPECT_TRUE(contains(e, "reference.kind")) << e;
  e = load_error("[figure8]\npeak_speed = \"fast\"\n");
  EXPECT_TRUE(contains(e, "figure8.peak_speed")) << e;
  e = load_error("[figure8]\npeak_jerk = 1.0\n");
  EXPECT_TRUE(contains(e, "figure8.peak_jerk")) << e;
  EXPECT_TRUE(contains(e, "unknown key")) << e;
  e = load_error("[reference]\npath = \"a.csv\"\n");
  EXPECT_TRUE(contains(e, "reference.path")) << e;
}

TEST(ConfigMpcKeys, AreReadIntoTheStructAndTheJson) {
  const fs::path d = test_dir();
  const ExperimentConfig c = load_config(write(d, "m.toml",
                                               "[mpc]\n"
                                               "reference_shape = \"quasi_static\"\n"
                                               "payload_position_weight = 500.0\n"
                                               "estimate_disturbance = false\n"
                                               "disturbance_time_constant = 0.25\n"
                                               "disturbance_max_force = 5\n"));
  EXPECT_EQ(c.mpc.reference_shape, "quasi_static");
  EXPECT_EQ(c.mpc.payload_position_weight, 500.0);
  EXPECT_EQ(c.weights.payload_position, ExperimentConfig{}.weights.payload_position);
  EXPECT_FALSE(c.mpc.estimate_disturbance);
  EXPECT_EQ(c.mpc.disturbance_time_constant, 0.25);
  EXPECT_EQ(c.mpc.disturbance_max_force, 5.0);
  const nlohmann::json j = to_json(c);
  EXPECT_EQ(j.at("mpc").at("reference_shape"), "quasi_static");
  EXPECT_EQ(j.at("mpc").at("estimate_disturbance"), false);
  EXPECT_EQ(j.at("mpc").at("disturbance_time_constant"), 0.25);
  // the defaults are the library's (mpc.hpp MpcOptions)
  const ExperimentConfig def;
  const slungload::MpcOptions mo;
  EXPECT_EQ(def.mpc.estimate_disturbance, mo.estimate_disturbance);
  EXPECT_EQ(def.mpc.disturbance_time_constant, mo.disturbance_time_constant);
  EXPECT_EQ(def.mpc.disturbance_max_force, mo.disturbance_max_force);
  EXPECT_EQ(def.mpc.disturbance_delay_steps, mo.disturbance_delay_steps);
  EXPECT_EQ(def.mpc.disturbance_rotor_time_constant, mo.disturbance_rotor_time_constant);
  EXPECT_EQ(def.mpc.estimate_parameters, mo.estimate_parameters);
  EXPECT_EQ(def.mpc.parameter_window, mo.parameter_window);
  EXPECT_EQ(def.mpc.reference_shape, slungload::to_string(mo.reference_shape));
}

TEST(ConfigMpcKeys, BadValuesNameTheKey) {
  EXPECT_NE(load_error("[mpc]\nparameter_window = 0.0\n").find("mpc.parameter_window"),
            std::string::npos);
  EXPECT_NE(load_error("[mpc]\nestimate_parameters = 3\n").find("mpc.estimate_parameters"),
            std::string::npos);
  std::string e = load_error("[mpc]\nreference_shape = \"tilted\"\n");
  EXPECT_TRUE(contains(e, "mpc.reference_shape:")) << e;
  EXPECT_TRUE(contains(e, "\"quasi_static\"")) << e;
  EXPECT_TRUE(contains(e, "\"trim\"")) << e;
  for (const char* v : {"0.0", "-1.0", "nan", "inf"}) {
    e = load_error(std::string("[mpc]\npayload_position_weight = ") + v + "\n");
    EXPECT_TRUE(contains(e, "mpc.payload_position_weight:")) << v << ": " << e;
  }
  e = load_error("[mpc]\nestimate_disturbance = 1\n");
  EXPECT_TRUE(contains(e, "mpc.estimate_disturbance")) << e;
  for (const char* v : {"0.0", "-1.0", "nan", "inf", "1e4"}) {
    SCOPED_TRACE(v);
    e = load_error(std::string("[mpc]\ndisturbance_time_constant = ") + v + "\n");
    EXPECT_TRUE(contains(e, "mpc.disturbance_time_constant:")) << e;
    e = load_error(std::string("[mpc]\ndisturbance_max_force = ") + v + "\n");
    EXPECT_TRUE(contains(e, "mpc.disturbance_max_force:")) << e;
  }
}

TEST(ConfigMpcGrid, IsReadAndBadValuesNameTheKey) {
  const ExperimentConfig c = slungload::io::parse_config(
      "[mpc]\nhorizon = 50\nknot_dt = 0.015\nfine_knots = 25\ncoarse_knot_dt = 0.045\n");
  EXPECT_EQ(c.mpc.fine_knots, 25);
  EXPECT_EQ(c.mpc.coarse_knot_dt, 0.045);
  EXPECT_NEAR(c.mpc.look_ahead(), 25 * 0.015 + 25 * 0.045, 1e-12);
  EXPECT_EQ(to_json(c).at("mpc").at("fine_knots").get<int>(), 25);
  // the default is the uniform grid, as the library's
  const ExperimentConfig def;
  EXPECT_EQ(def.mpc.fine_knots, slungload::MpcOptions{}.fine_knots);
  EXPECT_NEAR(def.mpc.look_ahead(), def.mpc.horizon * def.mpc.knot_dt, 1e-12);
  for (const char* v : {"-1", "101"}) {  // horizon 100 by default
    const std::string e = load_error(std::string("[mpc]\nfine_knots = ") + v +
                                     "\ncoarse_knot_dt = 0.03\n");
    EXPECT_TRUE(contains(e, "mpc.fine_knots:")) << v << ": " << e;
  }
  for (const char* v : {"0.0", "0.01", "nan", "2.0"}) {  // below knot_dt 0.015, or above 1 s
    const std::string e =
        load_error(std::string("[mpc]\nfine_knots = 20\ncoarse_knot_dt = ") + v + "\n");
    EXPECT_TRUE(contains(e, "mpc.coarse_knot_dt:")) << v << ": " << e;
  }
  const std::string e = load_error("[mpc]\nfine_knots = 2.5\n");
  EXPECT_TRUE(contains(e, "mpc.fine_knots")) << e;
}

TEST(ConfigConstraints, AreReadAndBadValuesNameTheKey) {
  const ExperimentConfig c = slungload::io::parse_config(
      "[constraints]\nenabled = true\nmin_tension = 0.7\nmax_tilt_deg = 40.0\n"
      "min_payload_altitude = 0.2\nmax_rope_beta_deg = 70.0\n");
  EXPECT_TRUE(c.constraints.enabled);
  EXPECT_EQ(c.constraints.min_tension, 0.7);
  EXPECT_EQ(c.constraints.max_tilt_deg, 40.0);
  EXPECT_EQ(c.constraints.min_payload_altitude, 0.2);
  EXPECT_EQ(c.constraints.max_rope_beta_deg, 70.0);
  EXPECT_EQ(to_json(c).at("constraints").at("min_tension").get<double>(), 0.7);
  EXPECT_EQ(slungload::io::parse_config("[constraints]\nmin_payload_altitude = -inf\n")
                .constraints.min_payload_altitude,
            -std::numeric_limits<double>::infinity());
  for (const char* v : {"-0.1", "nan", "inf", "1e3"}) {
    const std::string e = load_error(std::string("[constraints]\nmin_tension = ") + v + "\n");
    EXPECT_TRUE(contains(e, "constraints.min_tension:")) << v << ": " << e;
  }
  for (const char* v : {"-1.0", "90.0", "nan"}) {
    std::string e = load_error(std::string("[constraints]\nmax_tilt_deg = ") + v + "\n");
    EXPECT_TRUE(contains(e, "constraints.max_tilt_deg:")) << v << ": " << e;
    e = load_error(std::string("[constraints]\nmax_rope_beta_deg = ") + v + "\n");
    EXPECT_TRUE(contains(e, "constraints.max_rope_beta_deg:")) << v << ": " << e;
  }
  for (const char* v : {"nan", "inf"}) {
    const std::string e =
        load_error(std::string("[constraints]\nmin_payload_altitude = ") + v + "\n");
    EXPECT_TRUE(contains(e, "constraints.min_payload_altitude:")) << v << ": " << e;
  }
  // the MPC's tension guard: MpcOptions' floor unless set, 0 switches it off
  EXPECT_EQ(slungload::io::parse_config("").constraints.guard_tension,
            slungload::MpcOptions{}.tension_guard);
  EXPECT_EQ(slungload::io::parse_config("[constraints]\nguard_tension = 0.0\n")
                .constraints.guard_tension,
            0.0);
  EXPECT_EQ(slungload::io::parse_config("[constraints]\nguard_tension = 0.2\n")
                .constraints.guard_tension,
            0.2);
  EXPECT_EQ(to_json(slungload::io::parse_config("[constraints]\nguard_tension = 0.25\n"))
                .at("constraints")
                .at("guard_tension")
                .get<double>(),
            0.25);
  for (const char* v : {"-0.1", "nan", "inf", "1e3", "true"}) {
    const std::string e = load_error(std::string("[constraints]\nguard_tension = ") + v + "\n");
    EXPECT_TRUE(contains(e, "constraints.guard_tension")) << v << ": " << e;
  }
  // the robust guard: MpcOptions' default unless set
  EXPECT_EQ(slungload::io::parse_config("").constraints.guard_robust,
            slungload::MpcOptions{}.robust_tension_guard);
  EXPECT_FALSE(slungload::io::parse_config("[constraints]\nguard_robust = false\n")
                   .constraints.guard_robust);
  EXPECT_FALSE(to_json(slungload::io::parse_config("[constraints]\nguard_robust = false\n"))
                   .at("constraints")
                   .at("guard_robust")
                   .get<bool>());
  for (const char* v : {"0", "\"yes\"", "1.5"}) {
    const std::string e = load_error(std::string("[constraints]\nguard_robust = ") + v + "\n");
    EXPECT_TRUE(contains(e, "constraints.guard_robust")) << v << ": " << e;
  }
  std::string e = load_error("[constraints]\nenabled = 1\n");
  EXPECT_TRUE(contains(e, "constraints.enabled")) << e;
  e = load_error("[constraints]\nmin_tensoin = 0.4\n");
  EXPECT_TRUE(contains(e, "min_tensoin")) << e;
}

TEST(ConfigMpcLatency, TheThreeModesAreReadAndBadValuesNameTheKey) {
  ExperimentConfig c = slungload::io::parse_config("[mpc]\nlatency = 0.008\n");
  EXPECT_EQ(c.mpc.latency_mode, "fixed");
  EXPECT_EQ(c.mpc.latency, 0.008);
  EXPECT_EQ(to_json(c).at("mpc").at("latency").get<double>(), 0.008);
  c = slungload::io::parse_config(
      "[mpc]\nlatency = \"measured\"\ninterpolate_controls = true\nreplan_blend = 0.015\n");
  EXPECT_EQ(c.mpc.latency_mode, "measured");
  EXPECT_TRUE(c.mpc.interpolate_controls);
  EXPECT_EQ(c.mpc.replan_blend, 0.015);
  EXPECT_EQ(to_json(c).at("mpc").at("replan_blend").get<double>(), 0.015);
  for (const char* v : {"-0.001", "2.0", "nan", "\"x\""}) {
    const std::string e = load_error(std::string("[mpc]\nreplan_blend = ") + v + "\n");
    EXPECT_TRUE(contains(e, "mpc.replan_blend")) << v << ": " << e;
  }
  EXPECT_EQ(to_json(c).at("mpc").at("latency").get<std::string>(), "measured");
  // the retried warm start: on unless the key says false; a non-boolean is named
  EXPECT_TRUE(slungload::io::parse_config("").mpc.retry_warm_start);
  c = slungload::io::parse_config("[mpc]\nretry_warm_start = false\n");
  EXPECT_FALSE(c.mpc.retry_warm_start);
  EXPECT_FALSE(to_json(c).at("mpc").at("retry_warm_start").get<bool>());
  for (const char* v : {"1", "\"yes\""}) {
    const std::string e = load_error(std::string("[mpc]\nretry_warm_start = ") + v + "\n");
    EXPECT_TRUE(contains(e, "mpc.retry_warm_start")) << v << ": " << e;
  }
  // the extra iteration on a violated plan: 1 at 0.05 unless set; out of range is named
  c = slungload::io::parse_config("");
  EXPECT_EQ(c.mpc.constraint_extra_iterations, 1);
  EXPECT_EQ(c.mpc.constraint_extra_violation, 0.05);
  c = slungload::io::parse_config(
      "[mpc]\nconstraint_extra_iterations = 0\nconstraint_extra_violation = 0.2\n");
  EXPECT_EQ(c.mpc.constraint_extra_iterations, 0);
  EXPECT_EQ(c.mpc.constraint_extra_violation, 0.2);
  EXPECT_EQ(to_json(c).at("mpc").at("constraint_extra_iterations").get<int>(), 0);
  EXPECT_EQ(to_json(c).at("mpc").at("constraint_extra_violation").get<double>(), 0.2);
  for (const char* v : {"-1", "11", "1.5", "\"one\""}) {
    const std::string e = load_error(std::string("[mpc]\nconstraint_extra_iterations = ") + v + "\n");
    EXPECT_TRUE(contains(e, "mpc.constraint_extra_iterations")) << v << ": " << e;
  }
  for (const char* v : {"-0.1", "nan", "inf", "1000.0", "true"}) {
    const std::string e = load_error(std::string("[mpc]\nconstraint_extra_violation = ") + v + "\n");
    EXPECT_TRUE(contains(e, "mpc.constraint_extra_violation")) << v << ": " << e;
  }
  EXPECT_EQ(slungload::io::parse_config("[mpc]\nlatency = 0\n").mpc.latency_mode, "zero");
  EXPECT_EQ(slungload::io::parse_config("").mpc.latency_mode, "zero");  // the default
  for (const char* v : {"-0.001", "2.0", "nan", "inf", "\"fast\"", "true"}) {
    const std::string e = load_error(std::string("[mpc]\nlatency = ") + v + "\n");
    EXPECT_TRUE(contains(e, "mpc.latency:")) << v << ": " << e;
  }
  // the command line's form (spiral_sim --mpc-latency)
  slungload::io::MpcSettings m;
  slungload::io::set_latency(m, "0.0025", "--mpc-latency");
  EXPECT_EQ(m.latency_mode, "fixed");
  EXPECT_EQ(m.latency, 0.0025);
  for (const char* v : {"", "8ms", "0.008x", "-1", "nan", "Measured"}) {
    try {
      slungload::io::set_latency(m, v, "--mpc-latency");
      ADD_FAILURE() << "accepted '" << v << "'";
    } catch (const slungload::io::ConfigError& ex) {
      EXPECT_TRUE(contains(ex.what(), "--mpc-latency")) << ex.what();
    }
  }
}

TEST(ConfigNewKeys, Figure8ValuesAreChecked) {
  for (const char* key : {"peak_speed", "peak_acceleration"})
    for (const char* v : {"0.0", "-1.0", "nan", "inf"}) {
      SCOPED_TRACE(std::string(key) + " = " + v);
      const std::string e = load_error(std::string("[figure8]\n") + key + " = " + v + "\n");
      EXPECT_TRUE(contains(e, std::string("figure8.") + key + ":")) << e;
    }
  for (const char* v : {"nan", "inf"}) {
    const std::string e = load_error(std::string("[figure8]\nheading_deg = ") + v + "\n");
    EXPECT_TRUE(contains(e, "figure8.heading_deg:")) << e;
  }
  EXPECT_EQ(load_error("[figure8]\nheading_deg = 370.0\n"), "");  // any finite direction
}

TEST(ConfigReferenceFile, CsvKindRequiresAFile) {
  std::string e = load_error("[reference]\nkind = \"csv\"\n");
  EXPECT_TRUE(contains(e, "reference.file:")) << e;
  EXPECT_TRUE(contains(e, "required")) << e;
  e = load_error("[reference]\nkind = \"csv\"\nfile = \"\"\n");
  EXPECT_TRUE(contains(e, "reference.file:")) << e;
}

TEST(ConfigReferenceFile, FileWithAnotherKindIsAnError) {
  const std::string e = load_error("[reference]\nkind = \"hover\"\nfile = \"path.csv\"\n");
  EXPECT_TRUE(contains(e, "reference.file:")) << e;
  EXPECT_TRUE(contains(e, "\"hover\"")) << e;
}

TEST(ConfigReferenceFile, RelativePathIsRelativeToTheConfigDirectory) {
  const fs::path d = test_dir();
  fs::create_directories(d / "sub");
  const std::string path =
      write(d / "sub", "c.toml", "[reference]\nkind = \"csv\"\nfile = \"../paths/p.csv\"\n");
  const ExperimentConfig c = load_config(path);
  EXPECT_EQ(fs::path(c.reference.file), (d / "paths" / "p.csv").lexically_normal());
  EXPECT_EQ(to_json(c).at("reference").at("file"), c.reference.file);
}

TEST(ConfigReferenceFile, AbsolutePathIsKept) {
  const fs::path d = test_dir();
  const std::string abs = (d / "elsewhere" / "p.csv").string();
  const ExperimentConfig c =
      load_config(write(d, "c.toml", "[reference]\nkind = \"csv\"\nfile = \"" + abs + "\"\n"));
  EXPECT_EQ(c.reference.file, abs);
}

// ---------------------------------------------------------------------------------------
// The spiral starts at (0, 0, z0): the trim must be there.

TEST(ConfigSpiralStart, MismatchNamesBothKeys) {
  for (const char* text : {"[trajectory]\nz0 = 2.0\n",
                           "[trim]\npayload_position = [0.0, 0.5, 1.0]\n",
                           "[trim]\npayload_position = [-1e-6, 0.0, 1.0]\n",
                           "[trajectory]\nz0 = 1.00000001\n"}) {
    SCOPED_TRACE(text);
    const std::string e = load_error(text);
    EXPECT_TRUE(contains(e, "trajectory.z0")) << e;
    EXPECT_TRUE(contains(e, "trim.payload_position")) << e;
  }
}

TEST(ConfigSpiralStart, AgreementWithinTheToleranceAndMovedTogetherAreAccepted) {
  EXPECT_EQ(load_error("[trajectory]\nz0 = 1.0000000001\n"), "");  // 1e-10 m < 1e-9 m
  EXPECT_EQ(load_error("[trajectory]\nz0 = 3.0\n[trim]\npayload_position = [0.0, 0.0, 3.0]\n"),
            "");
}

// Only the spiral's start is the config's to check; other kinds are checked by the app.
TEST(ConfigSpiralStart, OtherKindsAreNotCheckedAgainstTheSpiral) {
  for (const char* k : {"hover", "figure8"}) {
    SCOPED_TRACE(k);
    EXPECT_EQ(load_error(std::string("[reference]\nkind = \"") + k +
                         "\"\n[trajectory]\nz0 = 2.0\n"),
              "");
  }
}

TEST(ConfigSpiralStart, ValidateChecksStructsBuiltInCode) {
  ExperimentConfig c;
  c.trim.payload_position = {0.0, 0.0, 1.5};
  EXPECT_TRUE(contains(validate_error(c), "trajectory.z0 / trim.payload_position"))
      << validate_error(c);
  c.spiral.z0 = 1.5;
  EXPECT_EQ(validate_error(c), "");
}

}  // namespace
