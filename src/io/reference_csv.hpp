#pragma once
// A payload path from a CSV file (spiral_sim --reference FILE.csv): a header row, then rows
// of  t [s], x, y, z [m]  with t_0 = 0 and t strictly increasing, at any spacing. The rows
// become a SplineReference (reference_paths.hpp): a C2 cubic spline through the points,
// by default clamped with zero end velocity (the path starts and ends at rest), held at its
// end point after the last time. Edge code: throws, allocates.
//
// Errors (all io::CsvError, whose line() is the 1-based line of the file and column() the
// field, 1 = t ... 4 = z): everything read_numeric_table rejects (wrong column count, a
// field that is not a finite number), "no data rows", "at least 2 rows needed" (line of the
// only row), "t must start at 0" (first row, column 1), "t must be strictly increasing"
// (the first row whose t is <= the previous one, column 1). A file that cannot be opened is
// a CsvError at line 0 naming the path.
#include <iosfwd>
#include <string>

#include "csv.hpp"
#include "slungload/reference/reference_paths.hpp"

namespace slungload::io {

/// Reads the path from a stream. Throws CsvError.
SplineReference read_reference_csv(std::istream& in, SplineEnd end = SplineEnd::kRest);

/// Reads the path from a file. Throws CsvError (line 0 if the file cannot be opened).
SplineReference read_reference_csv_file(const std::string& path,
                                        SplineEnd end = SplineEnd::kRest);

}  // namespace slungload::io
