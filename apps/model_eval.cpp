// model_eval: evaluates the model of include/slungload/model/model.hpp at the states of a CSV.
//
//   model_eval [FILE]          FILE = '-' or absent: standard input
//
// Input: a header row, then rows of 34 numbers (SI units: m, rad, m/s, rad/s)
//   q (13) = xP yP zP alpha1 beta1 phi1 theta1 psi1 alpha2 beta2 phi2 theta2 psi2
//   qdot (13), same order
//   u (8)  = rotor speeds w1..w8 [rad/s]
// Output (standard output): a header row and, per input row, 197 numbers with 17
// significant digits:
//   M_r_c   the mass matrix M(q), row-major, r and c 0-based indices into q (169)
//   f_<coordinate>    the forcing f(q, qdot, u) of M qddot = f (13)
//   qdd_<coordinate>  qddot = M^-1 f (13)
//   T1, T2  rope tensions [N] (positive = taut)
// Parameters: table 2 of the paper (slungload::Params defaults).
//
// Exit status: 0 success; 2 bad input or bad command line; 1 when the file cannot be opened
// or the output cannot be written. Bad input, each reported on stderr with its line:
//   - a malformed row: wrong column count, non-numeric or non-finite field (line and column);
//   - a singular configuration: beta_k or theta_k within 5 deg of +-90 deg (model.hpp
//     check_state, kDefaultSingularMarginRad), where M(q) is singular or ill-conditioned;
//   - a row whose result is not finite (e.g. rotor speeds so large that w^2 overflows): the
//     line and the first non-finite output column.
// On any error nothing is written to standard output: results are buffered and printed
// only when every row has been read and evaluated and every result is finite.
// Warning (stderr, exit status unaffected): a numeric first row, which is taken as the
// header and so not evaluated.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "csv.hpp"
#include "slungload/model/constants.hpp"
#include "slungload/model/model.hpp"
#include "slungload/model/params.hpp"
#include "slungload/model/state.hpp"

namespace {

using namespace slungload;

constexpr std::size_t kInputColumns = 2 * kNq + kNu;                   // 34
constexpr std::size_t kOutputColumns = kNq * kNq + 2 * kNq + kNumQuads;  // 197

std::vector<std::string> output_header() {
  std::vector<std::string> h;
  h.reserve(kOutputColumns);
  for (int r = 0; r < kNq; ++r)
    for (int c = 0; c < kNq; ++c) h.push_back("M_" + std::to_string(r) + "_" + std::to_string(c));
  for (int i = 0; i < kNq; ++i) h.push_back(std::string("f_") + coordinate_name(i));
  for (int i = 0; i < kNq; ++i) h.push_back(std::string("qdd_") + coordinate_name(i));
  h.push_back("T1");
  h.push_back("T2");
  return h;
}

/// One output row (197 values) for one input row (34 values).
void evaluate(const Params& p, const std::vector<double>& in, std::vector<double>& out) {
  VectorQ q, qd;
  VectorU u;
  for (int i = 0; i < kNq; ++i) {
    q(i) = in[static_cast<std::size_t>(i)];
    qd(i) = in[static_cast<std::size_t>(kNq + i)];
  }
  for (int j = 0; j < kNu; ++j) u(j) = in[static_cast<std::size_t>(2 * kNq + j)];
  MatrixQ M;
  mass_matrix<double>(p, q, M);
  QuadTerms<double> t[kNumQuads];
  for (int k = 0; k < kNumQuads; ++k) quad_terms<double>(p, q, qd, u, k, t[k]);
  VectorQ f, qdd;
  forcing<double>(p, t, f);
  accelerations<double>(p, t, f, qdd);
  Eigen::Vector2d T;
  rope_tensions<double>(p, t, qdd, T);
  out.clear();
  out.reserve(kOutputColumns);
  for (int r = 0; r < kNq; ++r)
    for (int c = 0; c < kNq; ++c) out.push_back(M(r, c));
  for (int i = 0; i < kNq; ++i) out.push_back(f(i));
  for (int i = 0; i < kNq; ++i) out.push_back(qdd(i));
  out.push_back(T(0));
  out.push_back(T(1));
}

/// Why the state of one row cannot be evaluated (non-finite or singular), or "".
std::string state_error(const std::vector<double>& in) {
  VectorX x;
  for (int i = 0; i < kNq; ++i) {
    x(x_pos(i)) = in[static_cast<std::size_t>(i)];
    x(x_vel(i)) = in[static_cast<std::size_t>(kNq + i)];
  }
  const StateCheck c = check_state(x);
  if (c.ok()) return {};
  if (c.status == StateStatus::kNonFinite)  // the CSV reader rejects these first
    return std::string(to_string(c.status)) + " in the state";
  std::ostringstream s;
  s.precision(17);
  s << to_string(c.status) << ": " << coordinate_name(c.index) << " = " << x(x_pos(c.index))
    << " rad is within " << kDefaultSingularMarginRad * kRadToDeg << " deg of +-90 deg";
  return s.str();
}

/// Index of the first non-finite value of an output row, or -1.
int first_non_finite_column(const std::vector<double>& out) {
  for (std::size_t i = 0; i < out.size(); ++i)
    if (!std::isfinite(out[i])) return static_cast<int>(i);
  return -1;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Evaluate M(q), f(q, qdot, u), qddot and the rope tensions of the two-quadrotor "
               "slung-load model at the states of a CSV file (header + rows of q, qdot, u)."};
  std::string file = "-";
  app.add_option("FILE", file, "input CSV ('-' or omitted: standard input)");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);  // prints help or the error
    return rc == 0 ? 0 : 2;
  }

  const std::string name = file == "-" ? "<stdin>" : file;
  std::ifstream fin;
  if (file != "-") {
    fin.open(file, std::ios::in | std::ios::binary);
    if (!fin) {
      std::cerr << "model_eval: cannot open '" << file << "'\n";
      return 1;
    }
  }
  std::istream& in = file == "-" ? std::cin : fin;

  io::NumericTable table;
  try {
    table = io::read_numeric_table(in, kInputColumns);
  } catch (const io::CsvError& e) {
    std::cerr << "model_eval: " << name << ": " << e.what() << "\n";
    return 2;
  }

  // A header-less file would silently lose its first state: warn when the header row is
  // entirely numeric.
  bool header_numeric = true;
  for (const std::string& h : table.header) {
    double v = 0;
    const char* why = "";
    header_numeric = header_numeric && io::parse_finite_double(h, v, why);
  }
  if (header_numeric)
    std::cerr << "model_eval: " << name << ": warning: the header row is numeric; "
              << "it was skipped as a header, not evaluated\n";

  const Params p;
  std::ostringstream buffer;
  io::CsvWriter writer(buffer, 17);
  writer.header(output_header());
  const std::vector<std::string> columns = output_header();
  std::vector<double> out;
  for (std::size_t r = 0; r < table.rows.size(); ++r) {
    const std::string why = state_error(table.rows[r]);
    if (!why.empty()) {
      std::cerr << "model_eval: " << name << ": line " << table.lines[r] << ": " << why
                << "; nothing written\n";
      return 2;
    }
    evaluate(p, table.rows[r], out);
    const int bad = first_non_finite_column(out);
    if (bad >= 0) {
      std::cerr << "model_eval: " << name << ": line " << table.lines[r]
                << ": the result is not finite (" << columns[static_cast<std::size_t>(bad)]
                << " = " << out[static_cast<std::size_t>(bad)] << "); nothing written\n";
      return 2;
    }
    writer.row(out);
  }

  const std::string s = buffer.str();
  std::cout.write(s.data(), static_cast<std::streamsize>(s.size()));
  std::cout.flush();
  if (!std::cout) {
    std::cerr << "model_eval: error writing standard output\n";
    return 1;
  }
  return 0;
}
