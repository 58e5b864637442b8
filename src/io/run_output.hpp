#pragma once
// Output of the apps' closed-loop runs (edge code: streams, allocation and exceptions are
// fine here; the core never includes this header).
//
//   TrajectoryRecorder  a ClosedLoopObserver that keeps one row per record (t, payload
//                       reference, the 26 states, the 8 commands, the two tensions, the
//                       control status) and writes them as CSV
//   ProgressObserver    prints the simulated time every `every_s` seconds to a stream
//   summary_json        the metrics of a run as the summaries' JSON keys
//   OutputStage         all-or-nothing output: files are written into a staging folder beside
//                       the target folder; commit() checks every stream and moves the files
//                       into place; without commit() (an error, an exception) the staging
//                       folder is removed and the target is untouched
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "slungload/closed_loop/closed_loop.hpp"

namespace slungload::io {

/// A failure while writing output.
class OutputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class TrajectoryRecorder final : public ClosedLoopObserver {
 public:
  /// Columns: t, xP_ref, yP_ref, zP_ref, 26 states, w1..w8, T1, T2, status.
  static constexpr int kColT = 0;
  static constexpr int kColRef = 1;
  static constexpr int kColX = 4;
  static constexpr int kColU = kColX + kNx;
  static constexpr int kColTension = kColU + kNu;
  static constexpr int kColStatus = kColTension + 2;
  static constexpr int kNumCols = kColStatus + 1;

  void on_start(const ClosedLoopRunInfo& info) override;
  bool on_step(const StepRecord& r) override;

  std::size_t num_rows() const { return rows_.size() / kNumCols; }
  const double* row(std::size_t i) const { return rows_.data() + i * kNumCols; }
  static std::vector<std::string> header();
  /// CSV with `digits` significant digits (the status as its integer code, see README).
  void write_csv(std::ostream& os, int digits = 10) const;

 private:
  std::vector<double> rows_;
};

class ProgressObserver final : public ClosedLoopObserver {
 public:
  ProgressObserver(std::string name, double duration_s, double every_s = 5.0,
                   std::FILE* out = stderr)
      : name_(std::move(name)), duration_(duration_s), every_(every_s), out_(out) {}
  void on_start(const ClosedLoopRunInfo& info) override {
    t0_ = info.t0;
    next_ = every_;
  }
  bool on_step(const StepRecord& r) override {
    const double t = r.t - t0_;
    if (t >= next_ - 1e-9) {
      std::fprintf(out_, "%s: t = %5.1f / %.1f s\n", name_.c_str(), t, duration_);
      next_ += every_;
    }
    return true;
  }

 private:
  std::string name_;
  double duration_, every_, t0_ = 0.0, next_ = 0.0;
  std::FILE* out_;
};

/// The metrics of a run as the summary JSON keys of the README.
nlohmann::json summary_json(const ClosedLoopMetrics& m);

class OutputStage {
 public:
  /// Creates the staging folder `<parent>/.<name>.staging-<pid>-<n>` beside `target`.
  explicit OutputStage(std::filesystem::path target);
  ~OutputStage();
  OutputStage(const OutputStage&) = delete;
  OutputStage& operator=(const OutputStage&) = delete;

  /// Opens a file of the output by name (no folders) for writing. Throws OutputError.
  std::ofstream& open(const std::string& name);
  /// Writes a whole text file.
  void write(const std::string& name, const std::string& text);
  /// Closes every stream, checks each one's state (throws OutputError naming the file), then
  /// moves the files into the target folder (created if missing). A target that does not
  /// exist yet is replaced by the staging folder in one rename.
  void commit();
  const std::filesystem::path& target() const { return target_; }

 private:
  std::filesystem::path target_, stage_;
  std::vector<std::pair<std::string, std::unique_ptr<std::ofstream>>> files_;
  bool committed_ = false;
};

}  // namespace slungload::io
