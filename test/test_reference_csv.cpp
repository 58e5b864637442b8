// The CSV payload path reader (src/io/reference_csv.*): every bad case names its line (and
// column), a good file gives the spline through its rows, and the committed example path
// (configs/paths/example_path.csv) is valid, starts at (0, 0, 1) at rest and is smooth.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <sstream>
#include <string>

#include "reference_csv.hpp"

namespace slungload::io {
namespace {

// Expects read_reference_csv(text) to throw a CsvError at `line` (and `column` if >= 0)
// whose message contains `what`.
void expect_error(const std::string& text, std::size_t line, int column, const std::string& what) {
  std::istringstream in(text);
  try {
    (void)read_reference_csv(in);
    ADD_FAILURE() << "no error for:\n" << text;
  } catch (const CsvError& e) {
    EXPECT_EQ(e.line(), line) << e.what();
    if (column >= 0) {
      EXPECT_EQ(e.column(), static_cast<std::size_t>(column)) << e.what();
    }
    EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("line " + std::to_string(line)), std::string::npos)
        << e.what();
  }
}

const char* const kHeader = "t [s],x [m],y [m],z [m]\n";

TEST(ReferenceCsv, AGoodFileGivesTheSplineThroughItsRows) {
  // blank lines and CRLF are allowed by the strict reader
  std::istringstream in(std::string(kHeader) +
                        "0, 0, 0, 1\r\n0.5, 0.1, 0.0, 1.0\n\n1.75, 0.4, -0.2, 1.1\n3, 1, 0, 1.2\n");
  const SplineReference s = read_reference_csv(in);
  ASSERT_EQ(s.size(), 4);
  EXPECT_EQ(s.duration(), 3.0);
  PayloadSample q;
  s.sample(1.75, q);
  EXPECT_LT((q.position - Vector3(0.4, -0.2, 1.1)).norm(), 1e-12);
  s.sample(0.0, q);
  EXPECT_EQ(q.position, Vector3(0.0, 0.0, 1.0));
  s.sample(10.0, q);  // held at the end point
  EXPECT_EQ(q.position, Vector3(1.0, 0.0, 1.2));
  EXPECT_EQ(q.velocity, Vector3::Zero());
}

TEST(ReferenceCsv, AMalformedRowNamesItsLineAndColumn) {
  expect_error(std::string(kHeader) + "0,0,0,1\n1,0,abc,1\n", 3, 3, "not a number");
  expect_error(std::string(kHeader) + "0,0,0,1\n1,0,0\n", 3, -1, "expected 4 columns");
  expect_error(std::string(kHeader) + "0,0,0,1\n1,0,0,1,5\n", 3, -1, "expected 4 columns");
  expect_error(std::string(kHeader) + "0,0,0,1\n\n1,0,,1\n", 4, 3, "empty field");
  expect_error("t,x,y\n0,0,0\n", 1, -1, "header");
}

TEST(ReferenceCsv, ANonFiniteRowNamesItsLine) {
  expect_error(std::string(kHeader) + "0,0,0,1\n1,nan,0,1\n", 3, 2, "non-finite");
  expect_error(std::string(kHeader) + "0,0,0,1\n1,0,0,1\n2,0,inf,1\n", 4, 3, "non-finite");
  expect_error(std::string(kHeader) + "0,0,0,1\n1e999,0,0,1\n", 3, 1, "out of range");
}

TEST(ReferenceCsv, ANonMonotoneRowNamesItsLine) {
  expect_error(std::string(kHeader) + "0,0,0,1\n1,0,0,1\n1,0,0,1\n", 4, 1, "strictly increasing");
  expect_error(std::string(kHeader) + "0,0,0,1\n1,0,0,1\n2,0,0,1\n\n1.5,0,0,1\n", 6, 1,
               "strictly increasing");
  expect_error(std::string(kHeader) + "\n0.1,0,0,1\n1,0,0,1\n", 3, 1, "start at 0");
  expect_error(std::string(kHeader) + "-1,0,0,1\n1,0,0,1\n", 2, 1, "start at 0");
}

TEST(ReferenceCsv, TooFewRowsAreErrors) {
  expect_error(std::string(kHeader), 0, -1, "no data rows");
  expect_error(std::string(kHeader) + "0,0,0,1\n", 2, -1, "at least 2 rows");
  expect_error("", 1, -1, "no header");
}

TEST(ReferenceCsv, AMissingFileIsAnError) {
  try {
    (void)read_reference_csv_file("/nonexistent/path.csv");
    ADD_FAILURE();
  } catch (const CsvError& e) {
    EXPECT_EQ(e.line(), 0u);
    EXPECT_NE(std::string(e.what()).find("/nonexistent/path.csv"), std::string::npos);
  }
}

TEST(ReferenceCsv, TheExamplePathStartsAtTheTrimAtRestAndIsSmooth) {
  const SplineReference s = read_reference_csv_file(SLUNGLOAD_EXAMPLE_PATH);
  ASSERT_GE(s.size(), 5);
  EXPECT_GE(s.duration(), 3.0);
  PayloadSample q;
  s.sample(0.0, q);
  EXPECT_EQ(q.position, Vector3(0.0, 0.0, 1.0));
  EXPECT_EQ(q.velocity, Vector3::Zero());
  // gentle: speed and acceleration bounded well inside the figure-eight envelope
  double vmax = 0.0, amax = 0.0;
  for (int i = 0; i <= 10000; ++i) {
    s.sample(s.duration() * i / 10000.0, q);
    ASSERT_TRUE(q.position.allFinite() && q.velocity.allFinite() && q.acceleration.allFinite());
    vmax = std::max(vmax, q.velocity.norm());
    amax = std::max(amax, q.acceleration.norm());
  }
  EXPECT_LT(vmax, 2.0);
  EXPECT_LT(amax, 2.0);
  std::ifstream f(SLUNGLOAD_EXAMPLE_PATH);
  std::string header;
  std::getline(f, header);
  EXPECT_EQ(header.rfind("t", 0), 0u);
}

}  // namespace
}  // namespace slungload::io
