// libFuzzer target: spiral_sim's command line (apps/spiral_sim_cli.hpp). The input is split at
// whitespace into argv words (argv[0] = "spiral_sim") and parsed as main() does; an accepted
// --initial-offset / --initial-state is then parsed by parse_offset / parse_state, and the
// whole input is also given to both parsers directly. Documented failures: a nonzero status
// from parse_spiral_sim_cli (CLI11's ParseError is caught inside) and io::ConfigError from the
// value parsers. Anything else escaping, a crash, a sanitizer report or a hang is a finding.
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string>
#include <vector>

#include "config.hpp"
#include "spiral_sim_cli.hpp"

namespace {

void value_parsers(const std::string& offset, const std::string& state) {
  try {
    (void)slungload::apps::parse_offset(offset);
  } catch (const slungload::io::ConfigError&) {
  }
  try {
    (void)slungload::apps::parse_state(state);
  } catch (const slungload::io::ConfigError&) {
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  std::vector<std::string> words{"spiral_sim"};
  std::string w;
  for (const char ch : text) {
    if (ch == ' ' || ch == '\t' || ch == '\n' || ch == '\r') {
      if (!w.empty()) words.push_back(w);
      w.clear();
    } else {
      w += ch;
    }
  }
  if (!w.empty()) words.push_back(w);
  std::vector<const char*> argv;
  for (const std::string& s : words) argv.push_back(s.c_str());
  argv.push_back(nullptr);

  slungload::apps::SpiralSimOptions o;
  std::ostringstream out, err;
  const int rc = slungload::apps::parse_spiral_sim_cli(static_cast<int>(words.size()), argv.data(),
                                                       o, out, err);
  if (rc != -1 && rc != 0 && rc != 2) __builtin_trap();  // documented statuses only
  if (rc == -1) value_parsers(o.offset_spec, o.state_spec);
  value_parsers(text, text);
  return 0;
}
