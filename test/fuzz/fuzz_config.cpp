// libFuzzer target: the TOML experiment configuration (src/io/config.hpp). The input is the
// file's text; io::parse_config (load_config's parser, from memory) reads it over the
// defaults and validates it. Documented failure: io::ConfigError. Anything else escaping
// (another exception, a crash, a sanitizer report, a hang) is a finding.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "config.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    const slungload::io::ExperimentConfig c = slungload::io::parse_config(text, "fuzz_base");
    slungload::io::validate(c);                    // accepted once: must pass again
    (void)slungload::io::to_json(c).dump();        // and serialise
  } catch (const slungload::io::ConfigError&) {
  }
  return 0;
}
