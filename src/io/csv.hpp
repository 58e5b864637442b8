#pragma once
// Numeric CSV for the apps (model_eval, spiral_sim): a strict reader of "header row + rows
// of N numbers" that reports the line and column of the first problem, and a writer with
// a configurable number of significant digits. Edge code: exceptions, allocation and
// streams are fine here; the core never includes this header.
//
// Reader rules (read_numeric_table / read_numeric_csv):
//   * fields are separated by ',', a line ends with "\n" or "\r\n";
//   * the first non-blank line is the header; it must have exactly `columns` fields
//     (names are free-form; surrounding double quotes are removed);
//   * blank lines (only spaces/tabs) are skipped everywhere;
//   * every data field is a finite number in the C locale grammar of std::from_chars
//     (decimal or exponent form, an optional leading '+' is accepted), surrounded by
//     optional spaces/tabs; anything else (empty field, "abc", "1.5x", "0x10", "nan",
//     "inf", a value outside the range of double such as 1e999, or 1e-400 which would
//     underflow to zero; subnormals are accepted) is an error;
//   * lines and columns are 1-based; the column is the field index.
// Writer rules (CsvWriter): '\n' line ends, values as printf("%.{d}g") would print them but
// via std::to_chars (locale independent); header names are quoted only when needed.
#include <cstddef>
#include <iosfwd>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace slungload::io {

/// A malformed CSV input: what(), and where (1-based line and column; column 0 when the
/// problem concerns the whole line or the stream).
class CsvError : public std::runtime_error {
 public:
  CsvError(const std::string& message, std::size_t line, std::size_t column);
  std::size_t line() const noexcept { return line_; }
  std::size_t column() const noexcept { return column_; }
  /// The message without the location prefix.
  const std::string& message() const noexcept { return message_; }

 private:
  std::string message_;
  std::size_t line_;
  std::size_t column_;
};

/// A parsed numeric CSV: header names, rows, and the 1-based input line of every row.
struct NumericTable {
  std::vector<std::string> header;
  std::vector<std::vector<double>> rows;
  std::vector<std::size_t> lines;
};

/// Reads a header row and rows of exactly `columns` finite numbers. Throws CsvError.
NumericTable read_numeric_table(std::istream& in, std::size_t columns);

/// The rows only (see read_numeric_table). Throws CsvError.
std::vector<std::vector<double>> read_numeric_csv(std::istream& in, std::size_t columns);

/// Parses one field as a finite double (rules above); false if it is not one. On false,
/// `reason` says why ("not a number", "non-finite value", "out of range", "empty field").
bool parse_finite_double(const std::string& field, double& value, const char*& reason);

/// Writes a header row and numeric rows to a stream.
class CsvWriter {
 public:
  /// significant_digits in [1, 17] (17 round-trips every double); std::invalid_argument
  /// otherwise.
  explicit CsvWriter(std::ostream& out, int significant_digits = 17);

  /// Writes the header; afterwards every row must have as many values as the header.
  void header(const std::vector<std::string>& names);

  /// Writes one row of n values. std::invalid_argument if n differs from the header size.
  void row(const double* v, std::size_t n);
  void row(const std::vector<double>& v) { row(v.data(), v.size()); }

  /// Any Eigen vector or matrix, written in storage-independent order: a vector as is, a
  /// matrix row-major (M(0,0), M(0,1), ...).
  template <typename Derived>
  void row(const Eigen::DenseBase<Derived>& v) {
    scratch_.resize(static_cast<std::size_t>(v.size()));
    std::size_t k = 0;
    for (Eigen::Index i = 0; i < v.rows(); ++i)
      for (Eigen::Index j = 0; j < v.cols(); ++j) scratch_[k++] = static_cast<double>(v(i, j));
    row(scratch_.data(), scratch_.size());
  }

  int significant_digits() const noexcept { return digits_; }
  std::size_t rows_written() const noexcept { return rows_; }

 private:
  std::ostream& out_;
  int digits_;
  std::size_t columns_ = 0;  ///< 0 until a header is written
  std::size_t rows_ = 0;
  std::vector<double> scratch_;
};

/// Formats one double with the given number of significant digits (std::to_chars, general
/// format, C locale). Non-finite values come out as "inf", "-inf", "nan".
std::string format_double(double v, int significant_digits);

}  // namespace slungload::io
