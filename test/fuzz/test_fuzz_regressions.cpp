// What the fuzz targets of test/fuzz found, as unit tests (the inputs themselves are in
// test/fuzz/regressions/<target>/ and replayed by ctest fuzz_replay_<target>).
#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <string>

#include "config.hpp"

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
