// Numeric CSV reader and writer; see csv.hpp for the rules.
#include "csv.hpp"

#include <cctype>
#include <charconv>
#include <cmath>
#include <istream>
#include <ostream>
#include <system_error>

namespace slungload::io {

namespace {

std::string location_prefix(std::size_t line, std::size_t column) {
  std::string s = "line " + std::to_string(line);
  if (column > 0) s += ", column " + std::to_string(column);
  return s + ": ";
}

bool is_blank(char c) { return c == ' ' || c == '\t'; }

/// [b, e) without surrounding spaces and tabs.
void trim(const char*& b, const char*& e) {
  while (b < e && is_blank(*b)) ++b;
  while (e > b && is_blank(*(e - 1))) --e;
}

bool blank_line(const std::string& s) {
  for (char c : s)
    if (!is_blank(c)) return false;
  return true;
}

/// Splits a line at commas (no quoting: numeric CSV). Fields are views into `line`.
struct Field {
  const char* begin;
  const char* end;
};
void split(const std::string& line, std::vector<Field>& out) {
  out.clear();
  const char* p = line.data();
  const char* const end = p + line.size();
  const char* start = p;
  for (; p < end; ++p) {
    if (*p == ',') {
      out.push_back({start, p});
      start = p + 1;
    }
  }
  out.push_back({start, end});
}

/// Quoted (RFC 4180) when the name contains a separator, a quote or a line break.
std::string quote_if_needed(const std::string& s) {
  if (s.find_first_of(",\"\r\n") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) {
    if (c == '"') q += '"';
    q += c;
  }
  return q + '"';
}

std::string header_name(const Field& f) {
  const char* b = f.begin;
  const char* e = f.end;
  trim(b, e);
  if (e - b >= 2 && *b == '"' && *(e - 1) == '"') {
    ++b;
    --e;
  }
  return std::string(b, e);
}

bool parse_field(const char* b, const char* e, double& value, const char*& reason) {
  trim(b, e);
  if (b == e) {
    reason = "empty field";
    return false;
  }
  // std::from_chars takes no leading '+'; accept exactly one before a digit or a point.
  if (*b == '+' && e - b > 1 && (std::isdigit(static_cast<unsigned char>(b[1])) || b[1] == '.'))
    ++b;
  const std::from_chars_result r = std::from_chars(b, e, value, std::chars_format::general);
  if (r.ec == std::errc::result_out_of_range) {
    reason = "out of range";
    return false;
  }
  if (r.ec != std::errc() || r.ptr != e) {
    reason = "not a number";
    return false;
  }
  if (!std::isfinite(value)) {
    reason = "non-finite value";
    return false;
  }
  return true;
}

}  // namespace

CsvError::CsvError(const std::string& message, std::size_t line, std::size_t column)
    : std::runtime_error(location_prefix(line, column) + message),
      message_(message),
      line_(line),
      column_(column) {}

bool parse_finite_double(const std::string& field, double& value, const char*& reason) {
  return parse_field(field.data(), field.data() + field.size(), value, reason);
}

NumericTable read_numeric_table(std::istream& in, std::size_t columns) {
  if (columns == 0) throw std::invalid_argument("read_numeric_table: columns must be > 0");
  NumericTable t;
  std::string line;
  std::vector<Field> fields;
  std::size_t lineno = 0;
  bool have_header = false;
  while (std::getline(in, line)) {
    ++lineno;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (blank_line(line)) continue;
    split(line, fields);
    if (fields.size() != columns) {
      const std::size_t col = fields.size() < columns ? fields.size() + 1 : columns + 1;
      throw CsvError(std::string(have_header ? "" : "header: ") + "expected " +
                         std::to_string(columns) + " columns, found " +
                         std::to_string(fields.size()),
                     lineno, col);
    }
    if (!have_header) {
      t.header.reserve(columns);
      for (const Field& f : fields) t.header.push_back(header_name(f));
      have_header = true;
      continue;
    }
    std::vector<double> row(columns);
    for (std::size_t c = 0; c < columns; ++c) {
      const char* reason = "";
      if (!parse_field(fields[c].begin, fields[c].end, row[c], reason)) {
        const char* b = fields[c].begin;
        const char* e = fields[c].end;
        trim(b, e);
        std::string text(b, e);
        if (text.size() > 40) text = text.substr(0, 40) + "...";
        throw CsvError(std::string(reason) + (text.empty() ? "" : " '" + text + "'"), lineno,
                       c + 1);
      }
    }
    t.rows.push_back(std::move(row));
    t.lines.push_back(lineno);
  }
  if (in.bad()) throw CsvError("read error", lineno + 1, 0);
  if (!have_header) throw CsvError("no header row (empty input)", lineno + 1, 0);
  return t;
}

std::vector<std::vector<double>> read_numeric_csv(std::istream& in, std::size_t columns) {
  return read_numeric_table(in, columns).rows;
}

std::string format_double(double v, int significant_digits) {
  char buf[64];
  const std::to_chars_result r =
      std::to_chars(buf, buf + sizeof buf, v, std::chars_format::general, significant_digits);
  // 64 characters always suffice for <= 17 significant digits ("-d.dddde-308").
  return std::string(buf, r.ptr);
}

CsvWriter::CsvWriter(std::ostream& out, int significant_digits)
    : out_(out), digits_(significant_digits) {
  if (significant_digits < 1 || significant_digits > 17)
    throw std::invalid_argument("CsvWriter: significant_digits must be in [1, 17], got " +
                                std::to_string(significant_digits));
}

void CsvWriter::header(const std::vector<std::string>& names) {
  if (names.empty()) throw std::invalid_argument("CsvWriter::header: no names");
  if (columns_ != 0 || rows_ != 0)
    throw std::logic_error("CsvWriter::header: header must come first and only once");
  std::string s;
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (i) s += ',';
    s += quote_if_needed(names[i]);
  }
  s += '\n';
  out_.write(s.data(), static_cast<std::streamsize>(s.size()));
  columns_ = names.size();
}

void CsvWriter::row(const double* v, std::size_t n) {
  if (columns_ != 0 && n != columns_)
    throw std::invalid_argument("CsvWriter::row: " + std::to_string(n) +
                                " values for a header of " + std::to_string(columns_));
  std::string s;
  s.reserve(n * 25);
  char buf[64];
  for (std::size_t i = 0; i < n; ++i) {
    if (i) s += ',';
    const std::to_chars_result r =
        std::to_chars(buf, buf + sizeof buf, v[i], std::chars_format::general, digits_);
    s.append(buf, r.ptr);
  }
  s += '\n';
  out_.write(s.data(), static_cast<std::streamsize>(s.size()));
  ++rows_;
}

}  // namespace slungload::io
