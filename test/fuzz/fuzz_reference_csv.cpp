// libFuzzer target: the reference path CSV (src/io/reference_csv.hpp io::read_reference_csv,
// spiral_sim --reference FILE.csv). Documented failure: io::CsvError. An accepted path is a
// PayloadReference, whose contract is a finite sample for every t >= 0: it is sampled at every
// knot, between knots and past the end, and a non-finite value is a finding, like anything
// else escaping, a crash, a sanitizer report or a hang.
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string>

#include "reference_csv.hpp"

namespace {

void check(const slungload::SplineReference& r, double t) {
  slungload::PayloadSample s;
  r.sample(t, s);
  if (!s.position.allFinite() || !s.velocity.allFinite() || !s.acceleration.allFinite())
    __builtin_trap();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
  try {
    const slungload::SplineReference r = slungload::io::read_reference_csv(in);
    // the knot times again, from the same text (the reader has checked them)
    std::istringstream again(std::string(reinterpret_cast<const char*>(data), size));
    const slungload::io::NumericTable t = slungload::io::read_numeric_table(again, 4);
    double prev = 0.0;
    for (const auto& row : t.rows) {
      check(r, row[0]);
      check(r, 0.5 * (prev + row[0]));
      prev = row[0];
    }
    check(r, prev + 1.0);
    check(r, 2.0 * prev + 1e3);
  } catch (const slungload::io::CsvError&) {
  }
  return 0;
}
