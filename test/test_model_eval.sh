#!/bin/sh
# ctest driver for apps/model_eval (registered in test/apps.cmake).
#   sh test_model_eval.sh MODEL_EVAL WORKDIR
# Generates a small input, runs the binary from a file, from '-' and from plain stdin, and
# checks: 197 columns and the header names; M symmetric with a positive diagonal;
# M qdd = f row by row (which also checks the row-major order and the column blocks);
# the 17 significant digits; that malformed inputs exit 2 with the line and column in
# the message and nothing on stdout; and that a singular configuration (beta or theta
# within 5 deg of +-90 deg) or a non-finite result exits 2 naming the line, nothing on stdout. POSIX sh and awk only (awk for the arithmetic).
set -u
exe=$1
dir=$2
mkdir -p "$dir" || exit 1
failures=0
fail() {
  echo "FAIL: $*" >&2
  failures=$((failures + 1))
}

# --- input: 4 states around the paper's equilibrium, plus a header ----------------------
awk 'BEGIN {
  pi = atan2(0, -1)
  split("xP yP zP alpha1 beta1 phi1 theta1 psi1 alpha2 beta2 phi2 theta2 psi2", n, " ")
  h = ""
  for (i = 1; i <= 13; i++) h = h (i > 1 ? "," : "") n[i]
  for (i = 1; i <= 13; i++) h = h "," n[i] "_dot"
  for (j = 1; j <= 8; j++) h = h ",w" j
  print h
  for (r = 0; r < 4; r++) {
    q[1] = 0.1 * r;            q[2] = -0.2 * r;          q[3] = 1 + 0.05 * r
    q[4] = pi / 2 + 0.1 * r;   q[5] = pi / 4 - 0.05 * r; q[6] = 0.02 * r
    q[7] = -0.3 + 0.01 * r;    q[8] = 0.1 * r
    q[9] = pi / 2 - 0.1 * r;   q[10] = -pi / 4 + 0.07 * r; q[11] = -0.03 * r
    q[12] = 0.3;               q[13] = -0.2 * r
    line = ""
    for (i = 1; i <= 13; i++) line = line (i > 1 ? "," : "") sprintf("%.17g", q[i])
    for (i = 1; i <= 13; i++) line = line "," sprintf("%.17g", 0.1 * i * (r - 1.5))
    for (j = 1; j <= 8; j++) line = line "," sprintf("%.17g", 600 + 20 * j + 10 * r)
    print line
  }
}' > "$dir/good.csv"
rows=4

# --- a good run ---------------------------------------------------------------------
"$exe" "$dir/good.csv" > "$dir/out.csv" 2> "$dir/err.txt"
rc=$?
[ "$rc" -eq 0 ] || fail "good input: exit $rc ($(cat "$dir/err.txt"))"
[ -s "$dir/err.txt" ] && fail "good input: unexpected stderr: $(cat "$dir/err.txt")"

awk -F, -v rows="$rows" '
  function abs(x) { return x < 0 ? -x : x }
  function bad(msg) { print "FAIL: output line " NR ": " msg > "/dev/stderr"; status = 1 }
  NR == 1 {
    if (NF != 197) bad("header has " NF " columns, expected 197")
    if ($1 != "M_0_0" || $2 != "M_0_1" || $14 != "M_1_0" || $169 != "M_12_12") bad("M names")
    if ($170 != "f_xP" || $182 != "f_psi2") bad("f names: " $170 " .. " $182)
    if ($183 != "qdd_xP" || $195 != "qdd_psi2") bad("qdd names: " $183 " .. " $195)
    if ($196 != "T1" || $197 != "T2") bad("tension names: " $196 ", " $197)
    next
  }
  {
    if (NF != 197) { bad(NF " columns, expected 197"); next }
    for (i = 1; i <= NF; i++) {
      if ($i !~ /^-?[0-9]/) bad("field " i " is not a number: " $i)
    }
    for (r = 0; r < 13; r++)
      for (c = 0; c < 13; c++) M[r, c] = $(1 + 13 * r + c) + 0
    for (r = 0; r < 13; r++) {
      f[r] = $(170 + r) + 0
      a[r] = $(183 + r) + 0
      if (!(M[r, r] > 0)) bad("M_" r "_" r " = " M[r, r] " not positive")
    }
    # Symmetry, relative to the natural scale sqrt(M_rr M_cc): the model forms the
    # off-diagonal blocks as products in two orders, so they agree to a few ulps.
    for (r = 0; r < 13; r++)
      for (c = r + 1; c < 13; c++)
        if (abs(M[r, c] - M[c, r]) > 1e-12 * sqrt(M[r, r] * M[c, c]))
          bad("M not symmetric at (" r "," c "): " M[r, c] " vs " M[c, r])
    # M qdd = f: with 17 digits the residual is rounding only (1e-9 relative is loose).
    for (r = 0; r < 13; r++) {
      s = 0; sc = abs(f[r])
      for (c = 0; c < 13; c++) { s += M[r, c] * a[c]; sc += abs(M[r, c] * a[c]) }
      if (abs(s - f[r]) > 1e-9 * sc + 1e-300) bad("(M qdd - f)_" r " = " s - f[r])
    }
    # M_0_0 is the total mass m_P + m_Q1 + m_Q2 = 1.3 kg (table 2).
    if (abs(M[0, 0] - 1.3) > 1e-15) bad("M_0_0 = " M[0, 0] ", expected 1.3")
    # 17 significant digits: the longest mantissa of the row has exactly 17 digits (%g
    # drops trailing zeros, so single values may be shorter, e.g. 1.3 or 0).
    maxd = 0
    for (i = 1; i <= NF; i++) {
      m = $i
      sub(/[eE].*$/, "", m); gsub(/[-+.]/, "", m); sub(/^0+/, "", m)
      if (length(m) > maxd) maxd = length(m)
    }
    if (maxd != 17) bad("longest mantissa has " maxd " digits, expected 17")
    n++
  }
  END {
    if (n != rows) { print "FAIL: " n " data rows, expected " rows > "/dev/stderr"; status = 1 }
    exit status
  }' "$dir/out.csv" || fail "output checks (see above)"

# --- standard input: '-' and no argument, and CRLF line ends give the same output -------
"$exe" - < "$dir/good.csv" > "$dir/out_dash.csv" 2>/dev/null || fail "'-': exit $?"
cmp -s "$dir/out.csv" "$dir/out_dash.csv" || fail "'-' output differs from the file output"
"$exe" < "$dir/good.csv" > "$dir/out_stdin.csv" 2>/dev/null || fail "stdin: exit $?"
cmp -s "$dir/out.csv" "$dir/out_stdin.csv" || fail "stdin output differs from the file output"
awk '{ printf "%s\r\n", $0 }' "$dir/good.csv" > "$dir/crlf.csv"
"$exe" "$dir/crlf.csv" > "$dir/out_crlf.csv" 2>/dev/null || fail "CRLF: exit $?"
cmp -s "$dir/out.csv" "$dir/out_crlf.csv" || fail "CRLF output differs"

# --- header only: just the output header -----------------------------------------------
head -n 1 "$dir/good.csv" > "$dir/header_only.csv"
"$exe" "$dir/header_only.csv" > "$dir/out_header.csv" 2>/dev/null || fail "header only: exit $?"
[ "$(wc -l < "$dir/out_header.csv" | tr -d ' ')" = 1 ] || fail "header only: expected 1 line"

# --- warning: exit 0, results on stdout, a note on stderr -------------------------------
# A header-less file: its first row is taken as the header (and reported).
tail -n +2 "$dir/good.csv" > "$dir/no_header.csv"
"$exe" "$dir/no_header.csv" > "$dir/out_nh.csv" 2> "$dir/nh.err" || fail "no header: exit $?"
grep -q "warning: the header row is numeric" "$dir/nh.err" || fail "no header: no warning"
[ "$(wc -l < "$dir/out_nh.csv" | tr -d ' ')" = "$rows" ] || fail "no header: expected $rows lines"

# --- rows that cannot be evaluated: exit 2, the line on stderr, nothing on stdout --------
# bad_row NAME LINE COLUMN VALUE PATTERN: set field COLUMN of LINE to VALUE and expect
# exit 2, "line LINE" and PATTERN on stderr, and an empty stdout (the good rows before and
# after it are not printed either: the output is all or nothing).
bad_row() {
  name=$1 line=$2 col=$3 value=$4 pattern=$5
  awk -F, -v OFS=, -v L="$line" -v C="$col" -v V="$value" 'NR == L { $C = V } { print }' \
    "$dir/good.csv" > "$dir/$name.csv"
  "$exe" "$dir/$name.csv" > "$dir/$name.out" 2> "$dir/$name.err"
  rc=$?
  [ "$rc" -eq 2 ] || fail "$name: exit $rc, expected 2"
  [ -s "$dir/$name.out" ] && fail "$name: wrote to stdout on error"
  grep -q "line $line: .*$pattern" "$dir/$name.err" ||
    fail "$name: message lacks 'line $line: ... $pattern': $(cat "$dir/$name.err")"
}
# The coordinate singularities (model.hpp check_state, 5 deg margin): beta_k, theta_k at
# +-90 deg exactly and 4 deg inside the margin. Columns: beta1 5, theta1 7, beta2 10, theta2 12.
bad_row beta1_90 3 5 1.5707963267948966 "rope angle beta.*beta1"
bad_row beta2_minus_86 4 10 -1.5009831567151235 "rope angle beta.*beta2"
bad_row theta1_94 2 7 1.6406094968746698 "pitch theta.*theta1"
bad_row theta2_minus_90 5 12 -1.5707963267948966 "pitch theta.*theta2"
# Just outside the margin (beta1 = 84 deg): evaluated, exit 0.
awk -F, -v OFS=, 'NR == 3 { $5 = "1.4660765716752369" } { print }' "$dir/good.csv" \
  > "$dir/beta1_84.csv"
"$exe" "$dir/beta1_84.csv" > "$dir/beta1_84.out" 2> "$dir/beta1_84.err" ||
  fail "beta1 = 84 deg: exit $? ($(cat "$dir/beta1_84.err"))"
[ "$(wc -l < "$dir/beta1_84.out" | tr -d ' ')" = $((rows + 1)) ] || fail "beta1 = 84 deg: rows"
# A finite input whose result is not: w1 = 1e200 rad/s overflows w1^2 (column 27 is w1).
bad_row overflow_result 4 27 1e200 "the result is not finite (f_"
# --- malformed inputs --------------------------------------------------------------------
# mutate NAME LINE COLUMN VALUE: replace field COLUMN of LINE ("drop" removes it, "add"
# appends one more field) and expect exit 2, "line L, column C" on stderr, empty stdout.
expect_error() {
  name=$1 line=$2 col=$3 value=$4
  awk -F, -v L="$line" -v C="$col" -v V="$value" '
    NR == L {
      out = ""; k = 0
      for (i = 1; i <= NF; i++) {
        f = $i
        if (i == C && V == "drop") continue
        if (i == C && V != "drop" && V != "add") f = V
        out = out (k++ ? "," : "") f
      }
      if (V == "add") out = out ",1"
      print out; next
    }
    { print }' "$dir/good.csv" > "$dir/$name.csv"
  "$exe" "$dir/$name.csv" > "$dir/$name.out" 2> "$dir/$name.err"
  rc=$?
  [ "$rc" -eq 2 ] || fail "$name: exit $rc, expected 2"
  [ -s "$dir/$name.out" ] && fail "$name: wrote to stdout on error"
  grep -q "line $line, column $5" "$dir/$name.err" ||
    fail "$name: message lacks 'line $line, column $5': $(cat "$dir/$name.err")"
}
expect_error non_numeric 2 5 abc 5
expect_error trailing_garbage 3 1 1.5x 1
expect_error nan 4 30 nan 30
expect_error inf 5 26 inf 26
expect_error negative_inf 2 34 -inf 34
expect_error overflow 3 7 1e999 7
expect_error empty_field 4 12 "" 12
expect_error too_few 3 10 drop 34     # 33 fields: the first missing column is 34
expect_error too_many 5 1 add 35      # 35 fields: column 35 is one too many
expect_error header_short 1 2 drop 34

# The reported line counts physical lines, blank lines included.
{ head -n 2 "$dir/good.csv"; echo ""; echo "1,2,3"; } > "$dir/blank_then_short.csv"
"$exe" "$dir/blank_then_short.csv" > "$dir/bts.out" 2> "$dir/bts.err"
[ $? -eq 2 ] || fail "blank_then_short: expected exit 2"
grep -q "line 4, column 4" "$dir/bts.err" || fail "blank_then_short: $(cat "$dir/bts.err")"

# Empty input (no header): exit 2, nothing on stdout.
: > "$dir/empty.csv"
"$exe" "$dir/empty.csv" > "$dir/empty.out" 2>/dev/null
[ $? -eq 2 ] || fail "empty input: expected exit 2"
[ -s "$dir/empty.out" ] && fail "empty input: wrote to stdout"

# --- command line --------------------------------------------------------------------------
"$exe" "$dir/does_not_exist.csv" > /dev/null 2>&1
[ $? -eq 1 ] || fail "missing file: expected exit 1"
"$exe" "$dir/good.csv" extra > /dev/null 2>&1
[ $? -eq 2 ] || fail "extra argument: expected exit 2"
"$exe" --help > /dev/null 2>&1 || fail "--help: expected exit 0"

if [ "$failures" -ne 0 ]; then
  echo "$failures check(s) failed" >&2
  exit 1
fi
echo "model_eval: all checks passed"
