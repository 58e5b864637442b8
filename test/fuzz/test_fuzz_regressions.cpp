// What the fuzz targets of test/fuzz found, as unit tests (the inputs themselves are in
// test/fuzz/regressions/<target>/ and replayed by ctest fuzz_replay_<target>).
#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>

#include "config.hpp"
#include "reference_csv.hpp"

using slungload::io::ConfigError;
using slungload::io::load_config;
using slungload::io::parse_config;

namespace {

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

std::string config_error(const std::string& text) {
  try {
    (void)parse_config(text, "", "cfg.toml");
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

const std::string kFuzzInput = SLUNGLOAD_SOURCE_DIR
    "/test/fuzz/regressions/config/toml33_unreachable_U+024F.toml";
const std::string kFuzzInputFEF5 = SLUNGLOAD_SOURCE_DIR
    "/test/fuzz/regressions/config/toml33_unreachable_U+FEF5.toml";

std::string utf8(char32_t c) {
  std::string s;
  if (c < 0x80) {
    s += static_cast<char>(c);
  } else if (c < 0x800) {
    s += static_cast<char>(0xC0 | (c >> 6));
    s += static_cast<char>(0x80 | (c & 0x3F));
  } else if (c < 0x10000) {
    s += static_cast<char>(0xE0 | (c >> 12));
    s += static_cast<char>(0x80 | ((c >> 6) & 0x3F));
    s += static_cast<char>(0x80 | (c & 0x3F));
  } else {
    s += static_cast<char>(0xF0 | (c >> 18));
    s += static_cast<char>(0x80 | ((c >> 12) & 0x3F));
    s += static_cast<char>(0x80 | ((c >> 6) & 0x3F));
    s += static_cast<char>(0x80 | (c & 0x3F));
  }
  return s;
}

std::string hex(char32_t c) {
  char b[16];
  std::snprintf(b, sizeof b, "U+%lX", static_cast<unsigned long>(c));
  return b;
}

std::string replace_all(std::string s, const std::string& from, const std::string& to) {
  for (std::size_t p = s.find(from); p != std::string::npos; p = s.find(from, p + to.size()))
    s.replace(p, from.size(), to);
  return s;
}

// the guard's own refusal (not a toml++ parse error)
bool refused_by_guard(const std::string& e) {
  return e.find("toml++ 3.3.0 cannot classify") != std::string::npos;
}

// every code point on which toml++ 3.3.0's is_non_ascii_horizontal_whitespace() reaches
// TOML_UNREACHABLE is in one of these (checked exhaustively against the header)
constexpr char32_t kUnsafeRanges[][2] = {
    {0xA1, 0x499}, {0x2C5E, 0x2FFF}, {0x3001, 0x3057}, {0xFB26, 0xFEFE}};

}  // namespace

// fuzz_config, UBSan: toml++ 3.3.0 reaches TOML_UNREACHABLE when it asks whether U+024F (a
// code point of U+00A1..U+0499) is whitespace, here inside a table header. The reader now
// refuses such a character outside comments and strings, naming it and its place.
TEST(FuzzRegression, Toml33UnreachableCharacterIsAConfigError) {
  const std::string text = read_file(kFuzzInput);
  ASSERT_FALSE(text.empty()) << kFuzzInput;
  const std::string e = config_error(text);
  EXPECT_NE(e.find("U+24F"), std::string::npos) << e;
  EXPECT_NE(e.find("cfg.toml:1:"), std::string::npos) << e;
  try {
    (void)load_config(kFuzzInput);
    ADD_FAILURE() << "load_config accepted the input";
  } catch (const ConfigError& ex) {
    EXPECT_NE(std::string(ex.what()).find("U+24F"), std::string::npos) << ex.what();
  }
}

TEST(FuzzRegression, Toml33UnsafeCharactersOutsideCommentsAndStrings) {
  for (const char* text : {"duration = 2.0\u00e9\n", "duration = \u00e9\n", "\u00e9 = 1\n",
                           "[mpc]\nhorizon = 10 \u3042\n", "[params\u00b0]\n",
                           "x = \"\"\"a\\\n   \u00e9\"\"\"\n", "x = \"\"\"a\\\u00e9\"\"\"\n",
                           "x = 'a#'\u00e9\n", "x = \"\"\"a\"\"\"\"\u00e9\n"}) {
    const std::string e = config_error(text);
    EXPECT_NE(e.find("U+"), std::string::npos) << text << " -> " << e;
  }
}

TEST(FuzzRegression, Toml33SafeCharactersInCommentsAndStringsStillParse) {
  // the same characters where the parser never classifies them: accepted as before
  const std::string text =
      "# rope angles in \u00b0, \u00e9t\u00e9, \u3042\n"
      "duration = 2.0  # 2 s \u00b1 0\n"
      "[reference]\n"
      "kind = \"csv\"\n"
      "file = \"chemin/\u00e9t\u00e9.csv\"\n"
      "[ilqr]\n"
      "discretisation = 'rk4' # \u00e9\n";
  slungload::io::ExperimentConfig c;
  ASSERT_NO_THROW(c = parse_config(text, "base")) << config_error(text);
  EXPECT_EQ(c.reference.file, "base/chemin/\u00e9t\u00e9.csv");
  EXPECT_EQ(c.ilqr.discretisation, "rk4");
  EXPECT_DOUBLE_EQ(c.duration, 2.0);
  // a multi-line basic string (not after a backslash) and a multi-line literal one
  const std::string ml = "[reference]\nkind = \"csv\"\nfile = \"\"\"\n\u00e9.csv\"\"\"\n";
  ASSERT_NO_THROW(c = parse_config(ml)) << config_error(ml);
  EXPECT_EQ(c.reference.file, "\u00e9.csv");
  const std::string mll = "[reference]\nkind = \"csv\"\nfile = \'\'\'\n\u00e9.csv\'\'\'\n";
  ASSERT_NO_THROW(c = parse_config(mll)) << config_error(mll);
  EXPECT_EQ(c.reference.file, "\u00e9.csv");
}

// fuzz_config, UBSan (the second finding): U+FEF5 (EF BB B5, a mangled byte-order mark) as
// the first character; toml++ asks whether it is whitespace before anything else. The old
// guard knew only two of the four ranges of kUnsafeRanges (and the second one wrongly).
TEST(FuzzRegression, Toml33UnreachableFEF5AtTheStartIsAConfigError) {
  const std::string text = read_file(kFuzzInputFEF5);
  ASSERT_FALSE(text.empty()) << kFuzzInputFEF5;
  const std::string e = config_error(text);
  EXPECT_NE(e.find("cfg.toml:1:1: the character U+FEF5"), std::string::npos) << e;
  try {
    (void)load_config(kFuzzInputFEF5);
    ADD_FAILURE() << "load_config accepted the input";
  } catch (const ConfigError& ex) {
    EXPECT_NE(std::string(ex.what()).find("U+FEF5"), std::string::npos) << ex.what();
  }
}

// Each range's ends and middle, wherever toml++ classifies characters: refused by the guard
// with the code point and its place. The same character in a comment or a string is accepted.
TEST(FuzzRegression, Toml33EveryUnsafeRangeIsRefusedOutsideCommentsAndStrings) {
  for (const auto& r : kUnsafeRanges) {
    for (const char32_t c : {r[0], static_cast<char32_t>((r[0] + r[1]) / 2), r[1]}) {
      const std::string u = utf8(c);
      for (const std::string& text :
           {u, "duration = " + u + "\n", "duration = 2.0" + u + "\n", "[params]\n" + u + " = 1\n",
            "[" + u + "]\n", "duration = 2.0 " + u + "\n", "x = [1, " + u + "]\n",
            "x = \"\"\"a\\\n  " + u + "\"\"\"\n",
            // toml++ trims its non-ASCII whitespace after a line-ending backslash too
            // (found by fuzz_config with a dictionary)
            "x = \"\"\"a\\\n \uFEFF\n\u00A0" + u + "\"\"\"\n"}) {
        const std::string e = config_error(text);
        EXPECT_TRUE(refused_by_guard(e)) << hex(c) << " in [" << text << "] -> " << e;
        EXPECT_NE(e.find("the character " + hex(c) + " "), std::string::npos) << e;
      }
      const std::string line2 = "duration = 2.0\ndt = 0.01 " + u + "\n";
      EXPECT_NE(config_error(line2).find("cfg.toml:2:11: the character " + hex(c)),
                std::string::npos)
          << config_error(line2);
      const std::string ok = "# " + u + "\n[reference] # " + u + "\nkind = \"csv\"\nfile = \"" + u +
                             ".csv\"\n";
      slungload::io::ExperimentConfig cfg;
      ASSERT_NO_THROW(cfg = parse_config(ok)) << hex(c) << ": " << config_error(ok);
      EXPECT_EQ(cfg.reference.file, u + ".csv");
    }
  }
}

// The code points just outside the ranges take defined branches in toml++: the guard lets
// them through and toml++ itself refuses them here (defined behaviour in toml++).
TEST(FuzzRegression, Toml33NeighboursOfTheUnsafeRangesAreLeftToTheParser) {
  for (const char32_t c : {U'\u00A0', U'\u049A', U'\u2C5D', U'\u3000', U'\u3058', U'\u30A2',
                           U'\uFB25', U'\uFEFF', U'\u1680', U'\u2000', U'\u4E00'}) {
    const std::string u = utf8(c);
    for (const std::string& text : {"duration = 2.0" + u + "\n", "[params]\n" + u + " = 1\n"}) {
      const std::string e = config_error(text);
      EXPECT_FALSE(refused_by_guard(e)) << hex(c) << " -> " << e;
      EXPECT_FALSE(e.empty()) << hex(c) << ": toml++ should refuse it";
    }
  }
}

// fuzz_config's class generalised: toml++ scans a bare value (one that starts with a digit,
// '+', '-' or '.') up to the next ASCII whitespace, ']', '}', ',' or '#', asking of every
// character whether it is whitespace, quotes included: 1"\u00e9" is not a string there. The
// old guard took the quote as opening a string and let the character through.
TEST(FuzzRegression, Toml33QuotesInsideABareValueOpenNoString) {
  for (const char32_t c : {char32_t{0xE9}, char32_t{0xFEF5}, char32_t{0x2C5E}}) {
    for (const char* pattern :
         {"duration = 1\"C\"\n", "duration=1\"C\"\n", "duration = -\"C\"\n", "x = +'C'\n",
          "x = .5\"C\"\n", "x = 0x1'C'\n", "x = 1=\"C\"\n", "x = 1[\"C\"]\n", "x = [1\"C\"]\n",
          "x = [1,2\"C\"]\n", "x = [\n 1\"C\"]\n", "x = { a = 1\"C\" }\n", "x = {a=1\"C\"}\n",
          "d = 1979-05-27 1\"C\"\n", "d = 1979-05-27T07:32:00\"C\"\n", "x = 1_0\"\"\"C\"\"\"\n",
          "x = t\"C\"\n", "x = [[1], [2, 3'C']]\n", "x = [ # c\n  1\"C\"]\n",
          // and the other way round: a key that looks like a number, then a string holding
          // a terminator (found by an exhaustive check against toml++'s header)
          "1='#'C\n", "1=\" \"C\n", "-1 = \",\"C\n", "x = { 1 = ']' C }\n"}) {
      const std::string text = replace_all(pattern, "C", utf8(c));
      const std::string e = config_error(text);
      EXPECT_TRUE(refused_by_guard(e)) << text << " -> " << e;
      EXPECT_NE(e.find(hex(c)), std::string::npos) << e;
    }
  }
  // where toml++ parses a string, the guard lets the character through (the key is unknown)
  for (const char* pattern : {"1a = \"C\"\n", "1=\"C\"\n", "-1.x = 'C'\n", "x = [\n  \"C\"]\n",
                              "x = [1, \"C\"]\n", "x = {1=\"C\", 2='C'}\n", "[1.\"C\"]\n"}) {
    const std::string text = replace_all(pattern, "C", utf8(0xE9));
    const std::string e = config_error(text);
    EXPECT_FALSE(refused_by_guard(e)) << text << " -> " << e;
  }
  // where toml++ does parse a string, with or without spaces around it: accepted
  slungload::io::ExperimentConfig c;
  for (const char* text :
       {"[reference]\nkind=\"csv\"\nfile=\"\u00e9\u3042.csv\"\n",
        "reference.kind = \"csv\"\nreference.file = '\u00e9\u3042.csv'\n",
        "reference = {kind=\"csv\",file=\"\u00e9\u3042.csv\"}\n",
        "reference = { kind = \"csv\", file = \"\"\"\u00e9\u3042.csv\"\"\" }\n",
        "[\"reference\"]\n\"kind\" = 'csv'\nfile = \"\u00e9\u3042.csv\" # \u00e9\n"}) {
    ASSERT_NO_THROW(c = parse_config(text, "b")) << text << " -> " << config_error(text);
    EXPECT_EQ(c.reference.file, "b/\u00e9\u3042.csv") << text;
  }
}

// Malformed UTF-8 is refused before toml++ anywhere, comments and strings included, with the
// reason and the place (toml++ refuses the same bytes; the guard then scans exactly the code
// points toml++ decodes). A byte-order mark at the start is still skipped.
TEST(FuzzRegression, MalformedUtf8IsAConfigError) {
  const struct {
    const char* bytes;
    const char* reason;
  } cases[] = {
      {"\xC0\xAF", "overlong encoding"},       {"\xC1\xBF", "overlong encoding"},
      {"\xE0\x82\xA1", "overlong encoding"},  {"\xF0\x80\x80\xAF", "overlong encoding"},
      {"\xED\xA0\x80", "surrogate"},          {"\xED\xBF\xBF", "surrogate"},
      {"\xF4\x90\x80\x80", "above U+10FFFF"}, {"\xF5\x80\x80\x80", "never occurs"},
      {"\xFF", "never occurs"},               {"\x80", "continuation byte without a lead"},
      {"\xC3\x41", "cut short"},              {"\xE3\x81\x41", "cut short"},
  };
  for (const auto& k : cases) {
    const std::string b = k.bytes;
    for (const std::string& text :
         {"duration = 2.0\n# a" + b + "\n", "duration = 2.0\nx = \"a" + b + "\"\n",
          "duration = 2.0\nx = 'a" + b + "'\n", "duration = 2.0\nx = 1a" + b + "\n"}) {
      const std::string e = config_error(text);
      EXPECT_NE(e.find("cfg.toml:2:"), std::string::npos) << e;
      EXPECT_NE(e.find("invalid UTF-8 ("), std::string::npos) << e;
      EXPECT_NE(e.find(k.reason), std::string::npos) << e;
    }
  }
  EXPECT_NE(config_error("duration = 2.0 # \xE3\x81").find("cfg.toml:1:18: invalid UTF-8 "
                                                           "(sequence cut short by the end"),
            std::string::npos)
      << config_error("duration = 2.0 # \xE3\x81");
  slungload::io::ExperimentConfig c;
  const std::string bom = "\xEF\xBB\xBF# \xF0\x9F\x9A\x81 \xF4\x8F\xBF\xBF\nduration = 4.0\n";
  ASSERT_NO_THROW(c = parse_config(bom)) << config_error(bom);
  EXPECT_DOUBLE_EQ(c.duration, 4.0);
}

// The other inputs of test/fuzz/regressions/config/ (replayed by fuzz_replay_config and
// seeded into scripts/fuzz.sh's corpus), each with the error and place it must give.
TEST(FuzzRegression, HandMadeConfigRegressionInputs) {
  const struct {
    const char* file;
    const char* error;
  } cases[] = {
      {"toml33_unreachable_quote_in_bare_value_U+00E9.toml", ":1:14: the character U+E9 "},
      {"toml33_unreachable_quote_in_array_value_U+FEF5.toml", ":3:5: the character U+FEF5 "},
      {"toml33_unreachable_U+2C5E.toml", ":1:15: the character U+2C5E "},
      {"toml33_unreachable_U+FB26.toml", ":2:14: the character U+FB26 "},
      {"invalid_utf8_overlong_U+00A1.toml", ":1:11: invalid UTF-8 (overlong encoding, byte 0xE0)"},
      {"toml33_unreachable_trimmed_after_U+FEFF_U+FB26.toml", ":128:1: the character U+FB26 "},
  };
  for (const auto& k : cases) {
    const std::string path =
        std::string(SLUNGLOAD_SOURCE_DIR) + "/test/fuzz/regressions/config/" + k.file;
    ASSERT_FALSE(read_file(path).empty()) << path;
    try {
      (void)load_config(path);
      ADD_FAILURE() << "load_config accepted " << path;
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(path + k.error), std::string::npos) << e.what();
    }
  }
}

// fuzz_reference_csv (deadly signal: the target's finite-sample check): knots at t = 0 and
// t ~ 2.2e109 s; a^3 in SplineReference::sample overflowed to inf (then NaN). The reader
// now bounds t (<= 1e9 s), the knot spacing (>= 1e-9 s) and |x|, |y|, |z| (<= 1e9 m).
TEST(FuzzRegression, ReferenceCsvBoundsKeepTheSplineFinite) {
  const struct {
    const char* file;
    const char* error;
    std::size_t line, column;
  } cases[] = {
      {"spline_overflow_t_2e109.csv", "t must be at most 1e9 s", 12, 1},
      {"spline_overflow_tiny_step.csv", "t steps must be at least 1e-9 s", 3, 1},
      {"spline_overflow_huge_y.csv", "y must be within +-1e9 m", 3, 3},
  };
  for (const auto& k : cases) {
    const std::string path =
        std::string(SLUNGLOAD_SOURCE_DIR) + "/test/fuzz/regressions/reference_csv/" + k.file;
    ASSERT_FALSE(read_file(path).empty()) << path;
    try {
      (void)slungload::io::read_reference_csv_file(path);
      ADD_FAILURE() << "accepted " << path;
    } catch (const slungload::io::CsvError& e) {
      EXPECT_NE(std::string(e.what()).find(k.error), std::string::npos) << e.what();
      EXPECT_EQ(e.line(), k.line) << e.what();
      EXPECT_EQ(e.column(), k.column) << e.what();
    }
  }
  // the bounds themselves are accepted
  std::istringstream ok("t,x,y,z\n0,-1e9,0,1e9\n1e-9,0,0,0\n1e9,1,2,3\n");
  slungload::SplineReference r;
  ASSERT_NO_THROW(r = slungload::io::read_reference_csv(ok));
  slungload::PayloadSample smp;
  for (const double t : {0.5e-9, 1.0, 5e8}) {
    r.sample(t, smp);
    EXPECT_TRUE(smp.position.allFinite() && smp.velocity.allFinite() &&
                smp.acceleration.allFinite())
        << t;
  }
}

// parse_config is load_config from memory: the committed configs give the same result.
TEST(FuzzRegression, ParseConfigEqualsLoadConfig) {
  for (const char* name : {"/configs/spiral.toml", "/configs/firmware_horizon.toml"}) {
    const std::string path = std::string(SLUNGLOAD_SOURCE_DIR) + name;
    const std::string dir = std::string(SLUNGLOAD_SOURCE_DIR) + "/configs";
    EXPECT_EQ(slungload::io::to_json(load_config(path)),
              slungload::io::to_json(parse_config(read_file(path), dir, path)))
        << name;
  }
  EXPECT_THROW((void)load_config("/nonexistent/dir/x.toml"), ConfigError);
}
