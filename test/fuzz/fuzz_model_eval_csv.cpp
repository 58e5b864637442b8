// libFuzzer target: model_eval's input CSV (src/io/csv.hpp io::read_numeric_table with
// model_eval's 34 columns: q, qdot, u). Documented failure: io::CsvError. Every accepted row
// must hold 34 finite numbers and have its line number; anything else escaping, a crash, a
// sanitizer report or a hang is a finding.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string>

#include "csv.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  constexpr std::size_t kColumns = 34;  // model_eval.cpp kInputColumns = 2 * kNq + kNu
  std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
  try {
    const slungload::io::NumericTable t = slungload::io::read_numeric_table(in, kColumns);
    if (t.header.size() != kColumns || t.rows.size() != t.lines.size()) __builtin_trap();
    for (const auto& r : t.rows) {
      if (r.size() != kColumns) __builtin_trap();
      for (const double v : r)
        if (!std::isfinite(v)) __builtin_trap();
    }
  } catch (const slungload::io::CsvError&) {
  }
  return 0;
}
