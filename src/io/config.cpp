#include "config.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <limits>
#include <sstream>

#include <toml++/toml.h>

#include "slungload/control/disturbance_observer.hpp"  // kMaxObserverDelaySteps

namespace slungload::io {
namespace {

[[noreturn]] void fail(const std::string& key, const std::string& why) {
  throw ConfigError("config: " + key + ": " + why);
}

std::string where(const toml::node& n) {
  std::ostringstream s;
  s << " (line " << n.source().begin.line << ")";
  return s.str();
}

void check_keys(const toml::table& t, const std::string& prefix,
                std::initializer_list<const char*> allowed) {
  for (const auto& [k, v] : t) {
    bool ok = false;
    for (const char* a : allowed) ok = ok || k.str() == a;
    if (!ok) fail(prefix + std::string(k.str()), "unknown key" + where(v));
  }
}

void read(const toml::table& t, const std::string& prefix, const char* key, double& out) {
  const toml::node* n = t.get(key);
  if (!n) return;
  if (auto v = n->value<double>(); v && (n->is_floating_point() || n->is_integer())) {
    out = *v;
    return;
  }
  fail(prefix + key, "expected a number" + where(*n));
}

void read(const toml::table& t, const std::string& prefix, const char* key, int& out) {
  const toml::node* n = t.get(key);
  if (!n) return;
  if (!n->is_integer()) fail(prefix + key, "expected an integer" + where(*n));
  const int64_t v = n->as_integer()->get();  // TOML integers are 64-bit
  if (v < std::numeric_limits<int>::min() || v > std::numeric_limits<int>::max())
    fail(prefix + key, "integer " + std::to_string(v) + " does not fit in int (" +
                           std::to_string(std::numeric_limits<int>::min()) + " .. " +
                           std::to_string(std::numeric_limits<int>::max()) + ")" + where(*n));
  out = static_cast<int>(v);
}

void read(const toml::table& t, const std::string& prefix, const char* key, bool& out) {
  const toml::node* n = t.get(key);
  if (!n) return;
  if (!n->is_boolean()) fail(prefix + key, "expected true or false" + where(*n));
  out = n->as_boolean()->get();
}

void read(const toml::table& t, const std::string& prefix, const char* key, std::string& out) {
  const toml::node* n = t.get(key);
  if (!n) return;
  if (!n->is_string()) fail(prefix + key, "expected a string" + where(*n));
  out = *n->value<std::string>();
}

template <std::size_t N>
void read(const toml::table& t, const std::string& prefix, const char* key,
          std::array<double, N>& out) {
  const toml::node* n = t.get(key);
  if (!n) return;
  const toml::array* a = n->as_array();
  if (!a || a->size() != N)
    fail(prefix + key, "expected an array of " + std::to_string(N) + " numbers" + where(*n));
  for (std::size_t i = 0; i < N; ++i) {
    auto v = (*a)[i].value<double>();
    if (!v) fail(prefix + key + "[" + std::to_string(i) + "]", "expected a number" + where(*n));
    out[i] = *v;
  }
}

const toml::table* sub(const toml::table& t, const std::string& prefix, const char* key) {
  const toml::node* n = t.get(key);
  if (!n) return nullptr;
  const toml::table* s = n->as_table();
  if (!s) fail(prefix + key, "expected a table" + where(*n));
  return s;
}

void read_quad(const toml::table& t, const std::string& prefix, QuadParams& q) {
  check_keys(t, prefix, {"mass", "inertia", "arm_length", "rope_length"});
  read(t, prefix, "mass", q.mass);
  read(t, prefix, "inertia", q.inertia);
  read(t, prefix, "arm_length", q.arm_length);
  read(t, prefix, "rope_length", q.rope_length);
}

void require(bool ok, const std::string& key, const std::string& why) {
  if (!ok) fail(key, why);
}

/// value must be one of `allowed`; otherwise an error naming the key and listing them.
template <std::size_t N>
void require_one_of(const std::string& value, const char* const (&allowed)[N],
                    const std::string& key) {
  std::string list;
  for (std::size_t i = 0; i < N; ++i) {
    if (value == allowed[i]) return;
    list += (i == 0 ? "\"" : (i + 1 == N ? " or \"" : ", \"")) + std::string(allowed[i]) + "\"";
  }
  fail(key, "expected " + list + ", got \"" + value + "\"");
}

[[noreturn]] void parse_failure(const std::string& source, const toml::parse_error& e) {
  std::ostringstream s;
  s << "config: " << source << ":" << e.source().begin.line << ":" << e.source().begin.column
    << ": " << e.description();
  throw ConfigError(s.str());
}

/// The parsed document over the defaults; a relative reference.file is resolved against
/// base_dir. Ends with validate().
ExperimentConfig from_table(const toml::table& root, const std::filesystem::path& base_dir) {
  ExperimentConfig c;
  check_keys(root, "", {"duration", "dt", "params", "weights", "reference", "trajectory",
                        "figure8", "trim", "plant", "ilqr", "mpc", "constraints"});
  read(root, "", "duration", c.duration);
  read(root, "", "dt", c.dt);
  if (const auto* t = sub(root, "", "params")) {
    const std::string p = "params.";
    check_keys(*t, p, {"payload_mass", "gravity", "k_thrust", "k_moment", "rotor_inertia",
                       "drag_model", "rotor_speed_min", "rotor_speed_max", "quad1", "quad2"});
    read(*t, p, "payload_mass", c.params.payload_mass);
    read(*t, p, "gravity", c.params.gravity);
    read(*t, p, "k_thrust", c.params.k_thrust);
    read(*t, p, "k_moment", c.params.k_moment);
    read(*t, p, "rotor_inertia", c.params.rotor_inertia);
    read(*t, p, "rotor_speed_min", c.params.rotor_speed_min);
    read(*t, p, "rotor_speed_max", c.params.rotor_speed_max);
    std::string drag = "paper";
    read(*t, p, "drag_model", drag);
    if (drag == "paper")
      c.params.drag_model = RotorDragModel::kPaperHubForces;
    else if (drag == "pure_yaw_torque")
      c.params.drag_model = RotorDragModel::kPureYawTorque;
    else
      fail(p + "drag_model", "expected \"paper\" or \"pure_yaw_torque\", got \"" + drag + "\"");
    if (const auto* q = sub(*t, p, "quad1")) read_quad(*q, p + "quad1.", c.params.quad[0]);
    if (const auto* q = sub(*t, p, "quad2")) read_quad(*q, p + "quad2.", c.params.quad[1]);
  }
  if (const auto* t = sub(root, "", "weights")) {
    const std::string p = "weights.";
    check_keys(*t, p, {"payload_position", "payload_velocity", "rope_angle", "rope_rate",
                       "attitude", "attitude_rate", "yaw", "yaw_rate", "rotor"});
    TrackingWeights& w = c.weights;
    read(*t, p, "payload_position", w.payload_position);
    read(*t, p, "payload_velocity", w.payload_velocity);
    read(*t, p, "rope_angle", w.rope_angle);
    read(*t, p, "rope_rate", w.rope_rate);
    read(*t, p, "attitude", w.attitude);
    read(*t, p, "attitude_rate", w.attitude_rate);
    read(*t, p, "yaw", w.yaw);
    read(*t, p, "yaw_rate", w.yaw_rate);
    read(*t, p, "rotor", w.rotor);
  }
  if (const auto* t = sub(root, "", "reference")) {
    const std::string p = "reference.";
    check_keys(*t, p, {"kind", "file"});
    read(*t, p, "kind", c.reference.kind);
    read(*t, p, "file", c.reference.file);
    // A relative CSV path is relative to the config file's directory.
    if (!c.reference.file.empty()) {
      const std::filesystem::path f(c.reference.file);
      if (f.is_relative())
        c.reference.file = (base_dir / f).lexically_normal().string();
    }
  }
  if (const auto* t = sub(root, "", "figure8")) {
    const std::string p = "figure8.";
    check_keys(*t, p, {"peak_speed", "peak_acceleration", "heading_deg"});
    read(*t, p, "peak_speed", c.figure8.peak_speed);
    read(*t, p, "peak_acceleration", c.figure8.peak_acceleration);
    read(*t, p, "heading_deg", c.figure8.heading_deg);
  }
  if (const auto* t = sub(root, "", "trajectory")) {
    const std::string p = "trajectory.";
    check_keys(*t, p, {"radius_rate", "angular_rate", "z0", "climb_rate"});
    read(*t, p, "radius_rate", c.spiral.radius_rate);
    read(*t, p, "angular_rate", c.spiral.angular_rate);
    read(*t, p, "z0", c.spiral.z0);
    read(*t, p, "climb_rate", c.spiral.climb_rate);
  }
  if (const auto* t = sub(root, "", "trim")) {
    const std::string p = "trim.";
    check_keys(*t, p, {"payload_position", "alpha_deg", "beta_deg", "yaw_deg"});
    read(*t, p, "payload_position", c.trim.payload_position);
    read(*t, p, "alpha_deg", c.trim.alpha_deg);
    read(*t, p, "beta_deg", c.trim.beta_deg);
    read(*t, p, "yaw_deg", c.trim.yaw_deg);
  }
  if (const auto* t = sub(root, "", "plant")) {
    const std::string p = "plant.";
    check_keys(*t, p, {"rtol", "atol"});
    read(*t, p, "rtol", c.plant.rtol);
    read(*t, p, "atol", c.plant.atol);
  }
  if (const auto* t = sub(root, "", "ilqr")) {
    const std::string p = "ilqr.";
    check_keys(*t, p, {"max_iterations", "cost_tolerance", "discretisation", "terminal_weight",
                       "initialization", "accept_iteration_limit"});
    read(*t, p, "max_iterations", c.ilqr.max_iterations);
    read(*t, p, "cost_tolerance", c.ilqr.cost_tolerance);
    read(*t, p, "discretisation", c.ilqr.discretisation);
    read(*t, p, "terminal_weight", c.ilqr.terminal_weight);
    read(*t, p, "initialization", c.ilqr.initialization);
    read(*t, p, "accept_iteration_limit", c.ilqr.accept_iteration_limit);
  }
  if (const auto* t = sub(root, "", "mpc")) {
    const std::string p = "mpc.";
    check_keys(*t, p,
               {"horizon", "knot_dt", "replan_period", "iterations", "discretisation",
                "reference_shape", "payload_position_weight", "estimate_disturbance",
                "disturbance_time_constant", "disturbance_max_force", "disturbance_delay_steps",
                "disturbance_rotor_time_constant", "estimate_parameters", "parameter_window",
                "latency", "interpolate_controls",
                "replan_blend", "retry_warm_start", "fine_knots", "coarse_knot_dt",
                "constraint_extra_iterations", "constraint_extra_violation"});
    read(*t, p, "horizon", c.mpc.horizon);
    read(*t, p, "knot_dt", c.mpc.knot_dt);
    read(*t, p, "replan_period", c.mpc.replan_period);
    read(*t, p, "iterations", c.mpc.iterations);
    read(*t, p, "discretisation", c.mpc.discretisation);
    read(*t, p, "reference_shape", c.mpc.reference_shape);
    read(*t, p, "payload_position_weight", c.mpc.payload_position_weight);
    read(*t, p, "estimate_disturbance", c.mpc.estimate_disturbance);
    read(*t, p, "disturbance_time_constant", c.mpc.disturbance_time_constant);
    read(*t, p, "disturbance_max_force", c.mpc.disturbance_max_force);
    read(*t, p, "disturbance_delay_steps", c.mpc.disturbance_delay_steps);
    read(*t, p, "disturbance_rotor_time_constant", c.mpc.disturbance_rotor_time_constant);
    read(*t, p, "estimate_parameters", c.mpc.estimate_parameters);
    read(*t, p, "parameter_window", c.mpc.parameter_window);
    read(*t, p, "interpolate_controls", c.mpc.interpolate_controls);
    read(*t, p, "replan_blend", c.mpc.replan_blend);
    read(*t, p, "retry_warm_start", c.mpc.retry_warm_start);
    read(*t, p, "fine_knots", c.mpc.fine_knots);
    read(*t, p, "coarse_knot_dt", c.mpc.coarse_knot_dt);
    read(*t, p, "constraint_extra_iterations", c.mpc.constraint_extra_iterations);
    read(*t, p, "constraint_extra_violation", c.mpc.constraint_extra_violation);
    if (const toml::node* n = t->get("latency")) {
      if (n->is_string())
        set_latency(c.mpc, *n->value<std::string>(), p + "latency");
      else if (n->is_number())
        set_fixed_latency(c.mpc, *n->value<double>(), p + "latency");
      else
        fail(p + "latency", "expected \"zero\", \"measured\" or a number of seconds" + where(*n));
    }
  }
  if (const auto* t = sub(root, "", "constraints")) {
    const std::string p = "constraints.";
    check_keys(*t, p, {"enabled", "min_tension", "max_tilt_deg", "min_payload_altitude",
                       "max_rope_beta_deg", "guard_tension", "guard_robust"});
    read(*t, p, "enabled", c.constraints.enabled);
    read(*t, p, "min_tension", c.constraints.min_tension);
    read(*t, p, "max_tilt_deg", c.constraints.max_tilt_deg);
    read(*t, p, "min_payload_altitude", c.constraints.min_payload_altitude);
    read(*t, p, "max_rope_beta_deg", c.constraints.max_rope_beta_deg);
    read(*t, p, "guard_tension", c.constraints.guard_tension);
    read(*t, p, "guard_robust", c.constraints.guard_robust);
  }
  validate(c);
  return c;
}

}  // namespace

namespace {

/// toml++ 3.3.0 (Debian 12) reaches TOML_UNREACHABLE (undefined behaviour; found twice by
/// test/fuzz/fuzz_config under UBSan) in impl::is_non_ascii_horizontal_whitespace()
/// (toml++/impl/unicode_autogenerated.h:44): it splits U+00A0..U+FEFF into 64 blocks of
/// 0x3FA code points and has a branch for blocks 5 and 7 only, so the blocks 0, 11 and 63
/// fall through to the unreachable default, except their three real whitespace characters
/// (U+00A0, U+3000, U+FEFF). Exhaustively, over U+0000..U+10FFFF, the code points are
///   U+00A1..U+0499, U+2C5E..U+2FFF, U+3001..U+3057, U+FB26..U+FEFE.
/// The parser asks that question (is_whitespace, is_horizontal_whitespace,
/// is_value_terminator) of every character it meets between tokens, in keys and table
/// headers, in every bare value (number, date, boolean...), and in a multi-line basic string
/// right after a backslash and in the whitespace a line-ending backslash trims; never inside a
/// comment or elsewhere in a string. Such a character is therefore refused before parsing
/// unless it is inside a comment or a string (see check_toml_characters for which quotes open
/// one).
bool unsafe_for_toml33(char32_t c) {
  return (c >= 0xA1 && c <= 0x499) || (c >= 0x2C5E && c <= 0x3057 && c != 0x3000) ||
         (c >= 0xFB26 && c <= 0xFEFE);
}

/// What is_non_ascii_horizontal_whitespace() answers true for (outside unsafe_for_toml33()).
bool toml33_non_ascii_horizontal_whitespace(char32_t c) {
  return c == 0xA0 || c == 0x1680 || c == 0x180E || (c >= 0x2000 && c <= 0x200B) ||
         c == 0x202F || c == 0x205F || c == 0x2060 || c == 0x3000 || c == 0xFEFF;
}

/// The well-formed UTF-8 sequence at text[i] (RFC 3629 / Unicode table 3-7: no overlong
/// form, no surrogate, nothing above U+10FFFF), as its code point and length; length 0 and
/// a reason for anything else. toml++ refuses the same sequences; checking them here keeps the
/// scan below on exactly the code points toml++ decodes.
std::size_t decode_utf8(std::string_view text, std::size_t i, char32_t& c, const char*& why) {
  const auto byte = [&](std::size_t k) { return static_cast<unsigned char>(text[i + k]); };
  const unsigned char b = byte(0);
  std::size_t len = 0;
  unsigned char lo = 0x80, hi = 0xBF;  // the range of the second byte
  const char* second_why = "";         // why a continuation byte outside [lo, hi] is refused
  if (b < 0x80) {
    c = b;
    return 1;
  } else if (b >= 0xC2 && b <= 0xDF) {
    len = 2;
    c = b & 0x1Fu;
  } else if (b >= 0xE0 && b <= 0xEF) {
    len = 3;
    c = b & 0x0Fu;
    if (b == 0xE0) { lo = 0xA0; second_why = "overlong encoding"; }
    if (b == 0xED) { hi = 0x9F; second_why = "UTF-16 surrogate code point"; }
  } else if (b >= 0xF0 && b <= 0xF4) {
    len = 4;
    c = b & 0x07u;
    if (b == 0xF0) { lo = 0x90; second_why = "overlong encoding"; }
    if (b == 0xF4) { hi = 0x8F; second_why = "code point above U+10FFFF"; }
  } else {
    if (b <= 0xBF) why = "continuation byte without a lead byte";
    else if (b <= 0xC1) why = "overlong encoding";
    else why = "byte that never occurs in UTF-8";
    return 0;
  }
  for (std::size_t k = 1; k < len; ++k) {
    if (i + k >= text.size()) {
      why = "sequence cut short by the end of the text";
      return 0;
    }
    const unsigned char cb = byte(k);
    if ((cb & 0xC0) != 0x80) {
      why = "sequence cut short (a lead byte not followed by enough continuation bytes)";
      return 0;
    }
    if (k == 1 && (cb < lo || cb > hi)) {
      why = second_why;
      return 0;
    }
    c = (c << 6) | (cb & 0x3Fu);
  }
  return len;
}

/// Refuses, with its line and column (in code points), any text toml++ 3.3.0 would take into
/// undefined behaviour: malformed UTF-8 anywhere, and a character of unsafe_for_toml33()
/// outside comments and strings. Which quote opens a string follows toml++'s parser: where a
/// value may start (after '=', and after '[', ',' or a line break inside an array), a word
/// that does not start with a quote, '[' or '{' is a bare value (number, date-time, boolean,
/// inf, nan), which toml++ scans up to the next value terminator (ASCII whitespace, ']', '}',
/// ',', '#'; over one space into the time of a date-time), asking of each character whether
/// it is whitespace: a quote there is an ordinary character (the whole of 1"x" or 1="x" is one
/// value). Elsewhere (keys, table headers) a quote opens a string, or toml++ fails at it.
void check_toml_characters(std::string_view text, const std::string& source) {
  enum class St { kNormal, kComment, kBasic, kLiteral, kMlBasic, kMlLiteral };
  St st = St::kNormal;
  bool escaped = false;     // basic strings: the previous character was an unescaped backslash
  bool trimming = false;    // multi-line basic: inside the whitespace after a line-ending '\'
  bool bare_value = false;  // normal: inside a bare value (see above)
  bool bare_space = false;  // normal: the previous character was a space ending a bare value
  bool expect_value = false;  // normal: a value may start here
  std::string containers;     // the open arrays ('A') and inline tables ('T'), innermost last
  std::size_t line = 1, column = 0;
  const auto run_of = [&](std::size_t i, char q) {
    std::size_t n = 0;
    while (i + n < text.size() && text[i + n] == q) ++n;
    return n;
  };
  const auto fail = [&](const std::string& what) {
    std::ostringstream m;
    m << "config: " << source << ":" << line << ":" << column << ": " << what;
    throw ConfigError(m.str());
  };
  // the ASCII characters toml++'s is_value_terminator() accepts (it also takes \v, \f and
  // non-ASCII whitespace; leaving those out only makes a bare value look longer here)
  const auto terminator = [](char t) {
    return t == ' ' || t == '\t' || t == '\n' || t == '\r' || t == ']' || t == '}' ||
           t == ',' || t == '#';
  };
  for (std::size_t i = 0; i < text.size(); ++i) {
    const unsigned char b = static_cast<unsigned char>(text[i]);
    ++column;
    if (b >= 0x80) {
      char32_t c = 0;
      const char* why = "";
      const std::size_t len = decode_utf8(text, i, c, why);
      if (len == 0) {
        std::ostringstream m;
        m << "invalid UTF-8 (" << why << ", byte 0x" << std::hex << std::uppercase
          << static_cast<unsigned>(b) << ")";
        fail(m.str());
      }
      const bool inside = st == St::kComment || st == St::kBasic || st == St::kLiteral ||
                          st == St::kMlLiteral || (st == St::kMlBasic && !escaped && !trimming);
      if (unsafe_for_toml33(c) && !inside) {
        std::ostringstream m;
        m << "the character U+" << std::hex << std::uppercase << static_cast<unsigned long>(c)
          << " is accepted only inside a comment or a string here (toml++ 3.3.0 cannot "
             "classify it)";
        fail(m.str());
      }
      escaped = false;
      // toml++ skips its non-ASCII horizontal whitespace too where a line-ending backslash
      // trims, and goes on asking about the characters after it
      trimming = trimming && toml33_non_ascii_horizontal_whitespace(c);
      bare_space = false;
      i += len - 1;
      continue;
    }
    const char ch = static_cast<char>(b);
    if (ch == '\n') {
      ++line;
      column = 0;
    }
    switch (st) {
      case St::kNormal: {
        const bool after_bare_space = bare_space;
        bare_space = false;
        if (terminator(ch)) {
          bare_space = bare_value && ch == ' ';
          bare_value = false;
          if (ch == '#') {
            st = St::kComment;
          } else if (ch == '\n') {
            if (containers.empty()) expect_value = false;  // a key next (in an array: a value)
          } else if (ch == ',') {
            if (!containers.empty()) expect_value = containers.back() == 'A';
          } else if (ch == ']' || ch == '}') {
            if (!containers.empty() && containers.back() == (ch == ']' ? 'A' : 'T'))
              containers.pop_back();
            expect_value = false;
          }
        } else if (bare_value) {
          // quotes, '=', '[', '{' are ordinary characters of the value here
        } else if (after_bare_space && ch >= '0' && ch <= '9') {
          bare_value = true;  // toml++ scans on over the space (a date-time's time)
        } else if (ch == '"' || ch == '\'') {
          const bool ml = run_of(i, ch) >= 3;
          st = ch == '"' ? (ml ? St::kMlBasic : St::kBasic) : (ml ? St::kMlLiteral : St::kLiteral);
          if (ml) { i += 2; column += 2; }
          escaped = trimming = false;
          expect_value = false;
        } else if (ch == '=') {
          expect_value = true;
        } else if (ch == '[') {
          if (expect_value) containers += 'A';  // an array (else a table header)
        } else if (ch == '{') {
          if (expect_value) containers += 'T';
          expect_value = false;
        } else if (expect_value) {
          bare_value = true;
          expect_value = false;
        }
        break;
      }
      case St::kComment:
        if (ch == '\n') {
          st = St::kNormal;
          if (containers.empty()) expect_value = false;
        }
        break;
      case St::kBasic:
      case St::kMlBasic: {
        const bool ml = st == St::kMlBasic;
        if (escaped) {
          escaped = false;
          if (ml && (ch == ' ' || ch == '\t' || ch == '\r' || ch == '\n')) trimming = true;
        } else if (trimming && (ch == ' ' || ch == '\t' || ch == '\r' || ch == '\n')) {
        } else if (ch == '\\') {
          trimming = false;
          escaped = true;
        } else {
          trimming = false;
          if (ch == '"') {
            if (!ml) {
              st = St::kNormal;
            } else if (const std::size_t n = run_of(i, '"'); n >= 3) {
              st = St::kNormal;  // """ closes; up to two more quotes belong to the string
              i += n - 1;
              column += n - 1;
            }
          } else if (ch == '\n' && !ml) {
            st = St::kNormal;  // an unterminated string: the parser stops here
          }
        }
        break;
      }
      case St::kLiteral:
        if (ch == '\'' || ch == '\n') st = St::kNormal;
        break;
      case St::kMlLiteral:
        if (ch == '\'') {
          if (const std::size_t n = run_of(i, '\''); n >= 3) {
            st = St::kNormal;
            i += n - 1;
            column += n - 1;
          }
        }
        break;
    }
  }
}

toml::table parse_text(std::string_view text, const std::string& source) {
  check_toml_characters(text, source);
  try {
    return toml::parse(text, source);
  } catch (const toml::parse_error& e) {
    parse_failure(source, e);
  }
}

}  // namespace

void set_fixed_latency(MpcSettings& m, double seconds, const std::string& key) {
  if (!(std::isfinite(seconds) && seconds >= 0.0 && seconds <= 1.0))
    fail(key, "must be in [0, 1] s, got " + std::to_string(seconds));
  m.latency_mode = seconds == 0.0 ? "zero" : "fixed";
  m.latency = seconds;
}

void set_latency(MpcSettings& m, const std::string& spec, const std::string& key) {
  if (spec == "zero" || spec == "measured") {
    m.latency_mode = spec;
    m.latency = 0.0;
    return;
  }
  double v = 0.0;
  std::size_t used = 0;
  try {
    v = std::stod(spec, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used == 0 || used != spec.size())
    fail(key, "expected \"zero\", \"measured\" or a number of seconds, got \"" + spec + "\"");
  set_fixed_latency(m, v, key);
}

ExperimentConfig load_config(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  toml::table root;
  if (!in) {  // toml++'s own message for a file it cannot open, as before
    try {
      root = toml::parse_file(path);
    } catch (const toml::parse_error& e) {
      parse_failure(path, e);
    }
  } else {
    std::ostringstream text;
    text << in.rdbuf();
    root = parse_text(text.str(), path);
  }
  return from_table(root, std::filesystem::path(path).parent_path());
}

ExperimentConfig parse_config(std::string_view text, const std::string& base_dir,
                              const std::string& source_name) {
  return from_table(parse_text(text, source_name), std::filesystem::path(base_dir));
}

void validate(const ExperimentConfig& c) {
  const ParamCheck pc = slungload::validate(c.params);
  if (!pc.ok) {
    std::string f = pc.field;
    // Report quad fields with the file's names (quad1/quad2).
    if (f.rfind("quad[0]", 0) == 0) f = "quad1" + f.substr(7);
    if (f.rfind("quad[1]", 0) == 0) f = "quad2" + f.substr(7);
    fail("params." + f, pc.reason);
  }
  if (const char* w = invalid_weight(c.weights))
    fail(std::string("weights.") + w, std::string(w) == "rotor" ? "must be finite and > 0"
                                                                 : "must be finite and >= 0");
  require(std::isfinite(c.duration) && c.duration > 0.0, "duration", "must be finite and > 0");
  require(std::isfinite(c.dt) && c.dt > 0.0 && c.dt <= 0.1, "dt", "must be in (0, 0.1] s");
  require(c.duration / c.dt <= 1e7, "duration", "more than 1e7 control steps");
  const double steps = c.duration / c.dt;
  require(std::abs(steps - std::round(steps)) < 1e-6 * steps, "duration",
          "must be a whole number of control periods dt");
  require_one_of(c.reference.kind, kReferenceKinds, "reference.kind");
  if (c.reference.kind == "csv")
    require(!c.reference.file.empty(), "reference.file",
            "required when reference.kind = \"csv\" (a CSV of t, x, y, z)");
  else
    require(c.reference.file.empty(), "reference.file",
            "is set, but it is used only with reference.kind = \"csv\" (kind is \"" +
                c.reference.kind + "\")");
  require(std::isfinite(c.figure8.peak_speed) && c.figure8.peak_speed > 0.0,
          "figure8.peak_speed", "must be finite and > 0 m/s");
  require(std::isfinite(c.figure8.peak_acceleration) && c.figure8.peak_acceleration > 0.0,
          "figure8.peak_acceleration", "must be finite and > 0 m/s^2");
  require(std::isfinite(c.figure8.heading_deg), "figure8.heading_deg", "must be finite");
  require(std::isfinite(c.spiral.radius_rate), "trajectory.radius_rate", "must be finite");
  require(std::isfinite(c.spiral.angular_rate), "trajectory.angular_rate", "must be finite");
  require(std::isfinite(c.spiral.z0), "trajectory.z0", "must be finite");
  require(std::isfinite(c.spiral.climb_rate), "trajectory.climb_rate", "must be finite");
  for (int i = 0; i < 3; ++i)
    require(std::isfinite(c.trim.payload_position[static_cast<std::size_t>(i)]),
            "trim.payload_position", "must be finite");
  for (std::size_t k = 0; k < 2; ++k) {
    require(std::isfinite(c.trim.alpha_deg[k]) && c.trim.alpha_deg[k] > 0.0 &&
                c.trim.alpha_deg[k] < 180.0,
            "trim.alpha_deg", "must be in (0, 180) deg");
    require(std::isfinite(c.trim.beta_deg[k]) && std::abs(c.trim.beta_deg[k]) < 90.0,
            "trim.beta_deg", "must be in (-90, 90) deg");
    require(std::isfinite(c.trim.yaw_deg[k]), "trim.yaw_deg", "must be finite");
  }
  if (c.reference.kind == "spiral") {
    // The spiral starts at (0, 0, z0) (reference.hpp spiral_payload at t = 0); the trim the
    // controllers linearise about and the plant starts from must be there. (For the other
    // kinds the app checks the reference's start.)
    const std::array<double, 3> start{0.0, 0.0, c.spiral.z0};
    double gap = 0.0;
    for (std::size_t i = 0; i < 3; ++i)
      gap = std::max(gap, std::abs(start[i] - c.trim.payload_position[i]));
    if (!(gap <= kStartTolerance)) {
      std::ostringstream s;
      s.precision(17);
      s << "the spiral starts at (0, 0, trajectory.z0) = (0, 0, " << c.spiral.z0
        << ") m but trim.payload_position = (" << c.trim.payload_position[0] << ", "
        << c.trim.payload_position[1] << ", " << c.trim.payload_position[2]
        << ") m; they must agree within " << kStartTolerance << " m";
      fail("trajectory.z0 / trim.payload_position", s.str());
    }
  }
  require(std::isfinite(c.plant.rtol) && c.plant.rtol > 0.0 && c.plant.rtol < 1.0, "plant.rtol",
          "must be in (0, 1)");
  require(std::isfinite(c.plant.atol) && c.plant.atol > 0.0, "plant.atol", "must be > 0");
  require(c.ilqr.max_iterations >= 1 && c.ilqr.max_iterations <= 10000, "ilqr.max_iterations",
          "must be in [1, 10000]");
  require(std::isfinite(c.ilqr.cost_tolerance) && c.ilqr.cost_tolerance > 0.0,
          "ilqr.cost_tolerance", "must be > 0");
  static constexpr const char* kDiscretisations[] = {"semi_implicit_euler", "rk4"};
  require_one_of(c.ilqr.discretisation, kDiscretisations, "ilqr.discretisation");
  require_one_of(c.ilqr.terminal_weight, kTerminalWeights, "ilqr.terminal_weight");
  require_one_of(c.ilqr.initialization, kIlqrInitializations, "ilqr.initialization");
  require(std::isfinite(c.constraints.min_tension) && c.constraints.min_tension >= 0.0 &&
              c.constraints.min_tension <= 100.0,
          "constraints.min_tension", "must be in [0, 100] N");
  require(std::isfinite(c.constraints.guard_tension) && c.constraints.guard_tension >= 0.0 &&
              c.constraints.guard_tension <= 100.0,
          "constraints.guard_tension", "must be in [0, 100] N (0: off)");
  require(c.constraints.max_tilt_deg >= 0.0 && c.constraints.max_tilt_deg < 90.0,
          "constraints.max_tilt_deg", "must be in [0, 90) deg (0: off)");
  require(c.constraints.max_rope_beta_deg >= 0.0 && c.constraints.max_rope_beta_deg < 90.0,
          "constraints.max_rope_beta_deg", "must be in [0, 90) deg (0: off)");
  require(!std::isnan(c.constraints.min_payload_altitude) &&
              c.constraints.min_payload_altitude < std::numeric_limits<double>::infinity(),
          "constraints.min_payload_altitude", "must be a number below +inf (-inf: off)");
  require(c.mpc.horizon >= 1 && c.mpc.horizon <= 100000, "mpc.horizon", "must be in [1, 100000]");
  require(std::isfinite(c.mpc.knot_dt) && c.mpc.knot_dt > 0.0 && c.mpc.knot_dt <= 1.0,
          "mpc.knot_dt", "must be in (0, 1] s");
  require(c.mpc.fine_knots >= 0 && c.mpc.fine_knots <= c.mpc.horizon, "mpc.fine_knots",
          "must be in [0, mpc.horizon] (0: a uniform grid)");
  require(c.mpc.fine_knots == 0 || c.mpc.fine_knots == c.mpc.horizon ||
              (std::isfinite(c.mpc.coarse_knot_dt) && c.mpc.coarse_knot_dt >= c.mpc.knot_dt &&
               c.mpc.coarse_knot_dt <= 1.0),
          "mpc.coarse_knot_dt", "must be in [mpc.knot_dt, 1] s when mpc.fine_knots is set");
  require(c.mpc.iterations >= 1 && c.mpc.iterations <= 100, "mpc.iterations",
          "must be in [1, 100]");
  require(c.mpc.constraint_extra_iterations >= 0 && c.mpc.constraint_extra_iterations <= 10,
          "mpc.constraint_extra_iterations", "must be in [0, 10] (0: off)");
  require(std::isfinite(c.mpc.constraint_extra_violation) &&
              c.mpc.constraint_extra_violation >= 0.0 && c.mpc.constraint_extra_violation <= 100.0,
          "mpc.constraint_extra_violation", "must be in [0, 100] (the constraint's units: N)");
  require_one_of(c.mpc.discretisation, kDiscretisations, "mpc.discretisation");
  static constexpr const char* kReferenceShapes[] = {"trim", "quasi_static"};
  require_one_of(c.mpc.reference_shape, kReferenceShapes, "mpc.reference_shape");
  require(std::isfinite(c.mpc.payload_position_weight) && c.mpc.payload_position_weight > 0.0,
          "mpc.payload_position_weight", "must be finite and > 0");
  require(std::isfinite(c.mpc.replan_blend) && c.mpc.replan_blend >= 0.0 &&
              c.mpc.replan_blend <= 1.0,
          "mpc.replan_blend", "must be in [0, 1] s");
  require(std::isfinite(c.mpc.disturbance_time_constant) &&
              c.mpc.disturbance_time_constant > 0.0 && c.mpc.disturbance_time_constant <= 100.0,
          "mpc.disturbance_time_constant", "must be in (0, 100] s");
  require(std::isfinite(c.mpc.disturbance_max_force) && c.mpc.disturbance_max_force > 0.0 &&
              c.mpc.disturbance_max_force <= 1e3,
          "mpc.disturbance_max_force", "must be in (0, 1000] N");
  require(c.mpc.disturbance_delay_steps >= 0 &&
              c.mpc.disturbance_delay_steps <= kMaxObserverDelaySteps,
          "mpc.disturbance_delay_steps",
          "must be in [0, " + std::to_string(kMaxObserverDelaySteps) + "]");
  require(c.mpc.latency_mode == "zero" || c.mpc.latency_mode == "fixed" ||
              c.mpc.latency_mode == "measured",
          "mpc.latency", "expected \"zero\", \"measured\" or a number of seconds");
  require(std::isfinite(c.mpc.latency) && c.mpc.latency >= 0.0 && c.mpc.latency <= 1.0 &&
              (c.mpc.latency_mode == "fixed" || c.mpc.latency == 0.0),
          "mpc.latency", "must be in [0, 1] s");
  require(std::isfinite(c.mpc.disturbance_rotor_time_constant) &&
              c.mpc.disturbance_rotor_time_constant >= 0.0 &&
              c.mpc.disturbance_rotor_time_constant <= 1.0,
          "mpc.disturbance_rotor_time_constant", "must be in [0, 1] s");
  require(std::isfinite(c.mpc.parameter_window) && c.mpc.parameter_window > 0.0 &&
              c.mpc.parameter_window <= 100.0,
          "mpc.parameter_window", "must be in (0, 100] s");
  {
    const double n = std::round(c.mpc.replan_period / c.dt);
    require(std::isfinite(c.mpc.replan_period) && c.mpc.replan_period > 0.0 && n >= 1.0 &&
                std::abs(n * c.dt - c.mpc.replan_period) <= 1e-9 * c.mpc.replan_period,
            "mpc.replan_period", "must be a positive whole number of dt");
  }
}

nlohmann::json to_json(const ExperimentConfig& c) {
  nlohmann::json j;
  const Params& p = c.params;
  j["params"] = {{"payload_mass", p.payload_mass},
                 {"gravity", p.gravity},
                 {"k_thrust", p.k_thrust},
                 {"k_moment", p.k_moment},
                 {"rotor_inertia", p.rotor_inertia},
                 {"drag_model", p.drag_model == RotorDragModel::kPaperHubForces ? "paper"
                                                                               : "pure_yaw_torque"},
                 {"rotor_speed_min", p.rotor_speed_min},
                 {"rotor_speed_max", p.rotor_speed_max}};
  for (std::size_t k = 0; k < 2; ++k) {
    const QuadParams& q = p.quad[k];
    j["params"][k == 0 ? "quad1" : "quad2"] = {{"mass", q.mass},
                                                {"inertia", q.inertia},
                                                {"arm_length", q.arm_length},
                                                {"rope_length", q.rope_length}};
  }
  const TrackingWeights& w = c.weights;
  j["weights"] = {{"payload_position", w.payload_position}, {"payload_velocity", w.payload_velocity},
                  {"rope_angle", w.rope_angle},             {"rope_rate", w.rope_rate},
                  {"attitude", w.attitude},                 {"attitude_rate", w.attitude_rate},
                  {"yaw", w.yaw},                           {"yaw_rate", w.yaw_rate},
                  {"rotor", w.rotor}};
  j["reference"] = {{"kind", c.reference.kind}, {"file", c.reference.file}};
  j["figure8"] = {{"peak_speed", c.figure8.peak_speed},
                  {"peak_acceleration", c.figure8.peak_acceleration},
                  {"heading_deg", c.figure8.heading_deg}};
  j["trajectory"] = {{"radius_rate", c.spiral.radius_rate},
                     {"angular_rate", c.spiral.angular_rate},
                     {"z0", c.spiral.z0},
                     {"climb_rate", c.spiral.climb_rate}};
  j["trim"] = {{"payload_position", c.trim.payload_position},
               {"alpha_deg", c.trim.alpha_deg},
               {"beta_deg", c.trim.beta_deg},
               {"yaw_deg", c.trim.yaw_deg}};
  j["plant"] = {{"rtol", c.plant.rtol}, {"atol", c.plant.atol}};
  j["ilqr"] = {{"max_iterations", c.ilqr.max_iterations},
               {"cost_tolerance", c.ilqr.cost_tolerance},
               {"discretisation", c.ilqr.discretisation},
               {"terminal_weight", c.ilqr.terminal_weight},
               {"initialization", c.ilqr.initialization},
               {"accept_iteration_limit", c.ilqr.accept_iteration_limit}};
  j["mpc"] = {{"horizon", c.mpc.horizon},
              {"knot_dt", c.mpc.knot_dt},
              {"replan_period", c.mpc.replan_period},
              {"iterations", c.mpc.iterations},
              {"discretisation", c.mpc.discretisation},
              {"reference_shape", c.mpc.reference_shape},
              {"payload_position_weight", c.mpc.payload_position_weight},
              {"estimate_disturbance", c.mpc.estimate_disturbance},
              {"disturbance_time_constant", c.mpc.disturbance_time_constant},
              {"disturbance_max_force", c.mpc.disturbance_max_force},
              {"disturbance_delay_steps", c.mpc.disturbance_delay_steps},
              {"disturbance_rotor_time_constant", c.mpc.disturbance_rotor_time_constant},
              {"estimate_parameters", c.mpc.estimate_parameters},
              {"parameter_window", c.mpc.parameter_window},
              {"latency", c.mpc.latency_mode == "fixed" ? nlohmann::json(c.mpc.latency)
                                                        : nlohmann::json(c.mpc.latency_mode)},
              {"interpolate_controls", c.mpc.interpolate_controls},
              {"replan_blend", c.mpc.replan_blend},
              {"retry_warm_start", c.mpc.retry_warm_start},
              {"fine_knots", c.mpc.fine_knots},
              {"coarse_knot_dt", c.mpc.coarse_knot_dt},
              {"constraint_extra_iterations", c.mpc.constraint_extra_iterations},
              {"constraint_extra_violation", c.mpc.constraint_extra_violation}};
  j["constraints"] = {{"enabled", c.constraints.enabled},
                      {"min_tension", c.constraints.min_tension},
                      {"guard_tension", c.constraints.guard_tension},
                      {"guard_robust", c.constraints.guard_robust},
                      {"max_tilt_deg", c.constraints.max_tilt_deg},
                      {"max_rope_beta_deg", c.constraints.max_rope_beta_deg},
                      {"min_payload_altitude",
                       std::isfinite(c.constraints.min_payload_altitude)
                           ? nlohmann::json(c.constraints.min_payload_altitude)
                           : nlohmann::json("-inf")}};
  j["duration_s"] = c.duration;
  j["dt_s"] = c.dt;
  return j;
}

}  // namespace slungload::io
