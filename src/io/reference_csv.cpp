#include "reference_csv.hpp"

#include <cmath>
#include <fstream>
#include <string>
#include <istream>
#include <vector>

namespace slungload::io {

namespace {
constexpr double kMaxTime = 1e9;        // s, ~32 years
constexpr double kMinStep = 1e-9;       // s, between consecutive knots
constexpr double kMaxCoordinate = 1e9;  // m, |x|, |y|, |z|
}  // namespace

SplineReference read_reference_csv(std::istream& in, SplineEnd end) {
  const NumericTable table = read_numeric_table(in, 4);  // header, finite numbers, 4 columns
  const std::size_t n = table.rows.size();
  if (n == 0) throw CsvError("no data rows (need rows of t, x, y, z after the header)", 0, 0);
  std::vector<double> t(n);
  std::vector<Vector3> p(n);
  for (std::size_t i = 0; i < n; ++i) {
    const std::vector<double>& r = table.rows[i];
    t[i] = r[0];
    p[i] = Vector3(r[1], r[2], r[3]);
    if (i == 0 && t[0] != 0.0)
      throw CsvError("t must start at 0 (found " + format_double(t[0], 17) + ")",
                     table.lines[0], 1);
    if (i > 0 && !(t[i] > t[i - 1]))
      throw CsvError("t must be strictly increasing (" + format_double(t[i], 17) +
                         " after " + format_double(t[i - 1], 17) + ")",
                     table.lines[i], 1);
    // Bounds that keep the cubic spline finite everywhere (found by fuzz_reference_csv: a
    // knot at t ~ 2.2e109 made a^3 in SplineReference::sample overflow to inf, then NaN). With
    // them a knot acceleration is at most ~6 * 2e9 m / (1e-9 s)^2 and every term of sample()
    // stays below ~1e50.
    if (t[i] > kMaxTime)
      throw CsvError("t must be at most 1e9 s (found " + format_double(t[i], 17) + ")",
                     table.lines[i], 1);
    if (i > 0 && t[i] - t[i - 1] < kMinStep)
      throw CsvError("t steps must be at least 1e-9 s (" + format_double(t[i], 17) + " after " +
                         format_double(t[i - 1], 17) + ")",
                     table.lines[i], 1);
    for (std::size_t j = 1; j <= 3; ++j)
      if (std::abs(r[j]) > kMaxCoordinate)
        throw CsvError(std::string(1, "xyz"[j - 1]) + " must be within +-1e9 m (found " +
                           format_double(r[j], 17) + ")",
                       table.lines[i], j + 1);
  }
  if (n < 2) throw CsvError("at least 2 rows needed", table.lines[0], 0);
  SplineReference s;
  const SplineCheck c = SplineReference::build(t.data(), p.data(), static_cast<int>(n), s, end);
  if (!c.ok()) {  // the checks above and the reader's make this unreachable; kept as a guard
    const std::size_t line = c.index >= 0 ? table.lines[static_cast<std::size_t>(c.index)] : 0;
    throw CsvError(to_string(c.status), line, 0);
  }
  return s;
}

SplineReference read_reference_csv_file(const std::string& path, SplineEnd end) {
  std::ifstream in(path);
  if (!in) throw CsvError("cannot open reference path file '" + path + "'", 0, 0);
  return read_reference_csv(in, end);
}

}  // namespace slungload::io
