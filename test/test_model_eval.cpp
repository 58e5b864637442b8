// The CSV layer of model_eval (src/io/csv.hpp): reader rules and error locations, writer
// format, and the reader-writer round trip. The binary itself is driven by
// test_model_eval.sh (see apps.cmake).
#include <gtest/gtest.h>

#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "csv.hpp"

namespace {

using slungload::io::CsvError;
using slungload::io::CsvWriter;
using slungload::io::NumericTable;
using slungload::io::read_numeric_csv;
using slungload::io::read_numeric_table;

NumericTable read(const std::string& text, std::size_t columns) {
  std::istringstream in(text);
  return read_numeric_table(in, columns);
}

/// The CsvError thrown by reading `text`, or a failure.
CsvError error_of(const std::string& text, std::size_t columns) {
  try {
    read(text, columns);
  } catch (const CsvError& e) {
    return e;
  }
  ADD_FAILURE() << "no CsvError for input:\n" << text;
  return CsvError("none", 0, 0);
}

TEST(CsvRead, HeaderRowsAndLines) {
  const NumericTable t =
      read("a, \"b\" ,c\n1,2,3\n\n  \t\n-4.5e-3 , +7 ,\t.25\r\n1e300,-0,5.\n", 3);
  ASSERT_EQ(t.header.size(), 3u);
  EXPECT_EQ(t.header[0], "a");
  EXPECT_EQ(t.header[1], "b");  // trimmed, quotes removed
  EXPECT_EQ(t.header[2], "c");
  ASSERT_EQ(t.rows.size(), 3u);
  EXPECT_EQ(t.rows[0], (std::vector<double>{1, 2, 3}));
  EXPECT_EQ(t.rows[1], (std::vector<double>{-4.5e-3, 7, 0.25}));
  EXPECT_EQ(t.rows[2][0], 1e300);
  EXPECT_TRUE(std::signbit(t.rows[2][1]));
  EXPECT_EQ(t.rows[2][2], 5.0);
  EXPECT_EQ(t.lines, (std::vector<std::size_t>{2, 5, 6}));  // physical lines, blanks counted
}

TEST(CsvRead, ExactDecimalConversion) {
  // std::from_chars is correctly rounded: the nearest double, like the compiler's literal.
  const NumericTable t = read("x,y,z\n0.1,2.2250738585072014e-308,4.9406564584124654e-324\n", 3);
  EXPECT_EQ(t.rows[0][0], 0.1);
  EXPECT_EQ(t.rows[0][1], std::numeric_limits<double>::min());
  EXPECT_EQ(t.rows[0][2], std::numeric_limits<double>::denorm_min());
}

TEST(CsvRead, HeaderOnlyAndNoTrailingNewline) {
  EXPECT_TRUE(read("a,b\n", 2).rows.empty());
  const NumericTable t = read("a,b\n1,2", 2);  // last line without '\n'
  ASSERT_EQ(t.rows.size(), 1u);
  EXPECT_EQ(t.rows[0][1], 2.0);
  std::istringstream in("a,b\n3,4\n");
  EXPECT_EQ(read_numeric_csv(in, 2), (std::vector<std::vector<double>>{{3, 4}}));
}

struct BadField {
  const char* text;
  const char* reason;
};

TEST(CsvRead, BadFieldsNameLineAndColumn) {
  const BadField cases[] = {
      {"abc", "not a number"},   {"1.5x", "not a number"},  {"0x10", "not a number"},
      {"1 2", "not a number"},   {"--1", "not a number"},   {"+-1", "not a number"},
      {"+", "not a number"},     {"", "empty field"},
      {"  ", "empty field"},     {"nan", "non-finite value"}, {"-inf", "non-finite value"},
      {"infinity", "non-finite value"}, {"1e999", "out of range"}, {"-1e400", "out of range"},
      {"1e-400", "out of range"}, {"\"1\"", "not a number"},
  };
  for (const BadField& c : cases) {
    // Line 3, column 2 of a 3-column file.
    const std::string text = "a,b,c\n1,2,3\n4," + std::string(c.text) + ",6\n7,8,9\n";
    const CsvError e = error_of(text, 3);
    EXPECT_EQ(e.line(), 3u) << c.text;
    EXPECT_EQ(e.column(), 2u) << c.text;
    EXPECT_NE(e.message().find(c.reason), std::string::npos) << c.text << ": " << e.what();
    EXPECT_EQ(std::string(e.what()).rfind("line 3, column 2: ", 0), 0u) << e.what();
  }
}

TEST(CsvRead, WrongColumnCount) {
  {  // too few: the first missing column
    const CsvError e = error_of("a,b,c\n1,2,3\n1,2\n", 3);
    EXPECT_EQ(e.line(), 3u);
    EXPECT_EQ(e.column(), 3u);
    EXPECT_NE(std::string(e.what()).find("expected 3 columns, found 2"), std::string::npos);
  }
  {  // too many: the first extra column
    const CsvError e = error_of("a,b,c\n1,2,3,4,5\n", 3);
    EXPECT_EQ(e.line(), 2u);
    EXPECT_EQ(e.column(), 4u);
  }
  {  // a trailing comma is one more (empty) field
    const CsvError e = error_of("a,b\n1,2,\n", 2);
    EXPECT_EQ(e.line(), 2u);
    EXPECT_EQ(e.column(), 3u);
  }
  {  // the header is checked too
    const CsvError e = error_of("\n\na,b\n1,2\n", 3);
    EXPECT_EQ(e.line(), 3u);
    EXPECT_NE(std::string(e.what()).find("header"), std::string::npos);
  }
  {  // empty input: no header
    const CsvError e = error_of("", 3);
    EXPECT_EQ(e.line(), 1u);
    EXPECT_EQ(e.column(), 0u);
    const CsvError b = error_of("\n \n", 3);
    EXPECT_EQ(b.line(), 3u);
  }
}

TEST(CsvRead, FirstErrorWins) {
  const CsvError e = error_of("a,b\n1,x\ny,2\n", 2);
  EXPECT_EQ(e.line(), 2u);
  EXPECT_EQ(e.column(), 2u);
}

// ---------------------------------------------------------------------------------------
// Writer.

TEST(CsvWrite, HeaderRowsAndDigits) {
  std::ostringstream out;
  CsvWriter w(out, 6);
  w.header({"t", "x,y", "say \"hi\""});
  const double r[3] = {0.1, 3.14159265358979, -2.5e-12};
  w.row(r, 3);
  w.row(std::vector<double>{1e300, -0.0, 42});
  EXPECT_EQ(out.str(),
            "t,\"x,y\",\"say \"\"hi\"\"\"\n"
            "0.1,3.14159,-2.5e-12\n"
            "1e+300,-0,42\n");
  EXPECT_EQ(w.rows_written(), 2u);
  EXPECT_THROW(w.row(r, 2), std::invalid_argument);   // header has 3
  EXPECT_THROW(w.header({"again"}), std::logic_error);
  EXPECT_THROW(CsvWriter(out, 0), std::invalid_argument);
  EXPECT_THROW(CsvWriter(out, 18), std::invalid_argument);
}

TEST(CsvWrite, EigenOverloadIsRowMajor) {
  std::ostringstream out;
  CsvWriter w(out);
  Eigen::Matrix2d M;
  M << 1, 2, 3, 4;  // column-major storage 1, 3, 2, 4
  w.row(M);
  w.row(Eigen::Vector3d(5, 6, 7));
  EXPECT_EQ(out.str(), "1,2,3,4\n5,6,7\n");
}

TEST(CsvWrite, SeventeenDigitsRoundTripBitwise) {
  // Oracle: the round trip itself. 17 significant digits identify every double uniquely;
  // write random doubles (random bit patterns, all magnitudes), read them back.
  std::mt19937_64 gen(42);
  std::vector<std::vector<double>> rows;
  for (int r = 0; r < 200; ++r) {
    std::vector<double> row;
    for (int c = 0; c < 5; ++c) {
      double v;
      do {
        const std::uint64_t bits = gen();
        std::memcpy(&v, &bits, sizeof v);
      } while (!std::isfinite(v));
      row.push_back(v);
    }
    rows.push_back(row);
  }
  std::ostringstream out;
  CsvWriter w(out, 17);
  w.header({"a", "b", "c", "d", "e"});
  for (const auto& row : rows) w.row(row);
  std::istringstream in(out.str());
  const std::vector<std::vector<double>> back = read_numeric_csv(in, 5);
  ASSERT_EQ(back.size(), rows.size());
  for (std::size_t r = 0; r < rows.size(); ++r)
    for (std::size_t c = 0; c < 5; ++c)
      EXPECT_EQ(std::memcmp(&back[r][c], &rows[r][c], sizeof(double)), 0)
          << rows[r][c] << " read back as " << back[r][c];
  // And 16 digits do not suffice in general (why 17 is the default).
  int lost = 0;
  for (const auto& row : rows) {
    for (double v : row) {
      const std::string s = slungload::io::format_double(v, 16);
      double b = 0;
      std::from_chars(s.data(), s.data() + s.size(), b);
      lost += (b != v);
    }
  }
  EXPECT_GT(lost, 0);
}

}  // namespace
