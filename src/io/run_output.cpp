#include "run_output.hpp"

#include <unistd.h>

#include <atomic>
#include <system_error>

#include "csv.hpp"

namespace fs = std::filesystem;

namespace slungload::io {

void TrajectoryRecorder::on_start(const ClosedLoopRunInfo& info) {
  rows_.clear();
  rows_.reserve(static_cast<std::size_t>(info.steps + 1) * kNumCols);
}

bool TrajectoryRecorder::on_step(const StepRecord& r) {
  double row[kNumCols];
  row[kColT] = r.t;
  for (int i = 0; i < 3; ++i) row[kColRef + i] = r.ref->position(i);
  for (int i = 0; i < kNx; ++i) row[kColX + i] = (*r.x)(i);
  for (int j = 0; j < kNu; ++j) row[kColU + j] = (*r.u)(j);
  row[kColTension] = r.tensions(0);
  row[kColTension + 1] = r.tensions(1);
  row[kColStatus] = static_cast<double>(static_cast<int>(r.status));
  rows_.insert(rows_.end(), row, row + kNumCols);
  return true;
}

std::vector<std::string> TrajectoryRecorder::header() {
  std::vector<std::string> h;
  h.push_back("t [s]");
  for (const char* n : {"xP_ref [m]", "yP_ref [m]", "zP_ref [m]"}) h.push_back(n);
  for (int i = 0; i < kNq; ++i) {
    const std::string n = coordinate_name(i);
    const bool ang = coordinate_is_angle(i);
    h.push_back(n + (ang ? " [rad]" : " [m]"));
    h.push_back(n + "_dot" + (ang ? " [rad/s]" : " [m/s]"));
  }
  for (int j = 0; j < kNu; ++j) h.push_back("w" + std::to_string(j + 1) + " [rad/s]");
  h.push_back("T1 [N]");
  h.push_back("T2 [N]");
  h.push_back("status");
  return h;
}

void TrajectoryRecorder::write_csv(std::ostream& os, int digits) const {
  CsvWriter w(os, digits);
  w.header(header());
  for (std::size_t i = 0; i < num_rows(); ++i) w.row(row(i), kNumCols);
}

nlohmann::json summary_json(const ClosedLoopMetrics& m) {
  nlohmann::json j;
  j["rms_error_m"] = m.rms_error_m;
  j["max_error_m"] = m.max_error_m;
  j["final10s_rms_error_m"] = m.final_rms_error_m;
  j["final_window_s"] = m.final_window_s;
  j["max_rope_angle_dev_rad"] = m.max_rope_angle_dev_rad;
  j["rms_rope_rate_rad_s"] = m.rms_rope_rate_rad_s;
  j["max_yaw_dev_rad"] = m.max_yaw_dev_rad;
  j["min_tension_n"] = m.min_tension_n;
  j["saturated_fraction"] = m.saturated_fraction;
  j["fallback_steps"] = m.fallback_steps;
  j["failed_steps"] = m.failed_steps;
  j["step_time_us_median"] = m.step_time_us_median;
  j["step_time_us_p99"] = m.step_time_us_p99;
  j["step_time_us_max"] = m.step_time_us_max;
  return j;
}

namespace {
std::atomic<int> g_stage_counter{0};
}

OutputStage::OutputStage(fs::path target) : target_(std::move(target)) {
  if (target_.empty()) throw OutputError("output folder: empty path");
  fs::path abs = fs::absolute(target_).lexically_normal();
  if (abs.filename().empty()) abs = abs.parent_path();  // "dir/" -> "dir"
  target_ = abs;
  const fs::path parent = target_.parent_path();
  std::error_code ec;
  fs::create_directories(parent, ec);
  if (ec) throw OutputError("cannot create " + parent.string() + ": " + ec.message());
  if (fs::exists(target_) && !fs::is_directory(target_))
    throw OutputError("output folder " + target_.string() + " exists and is not a folder");
  stage_ = parent / ("." + target_.filename().string() + ".staging-" + std::to_string(::getpid()) +
                     "-" + std::to_string(g_stage_counter++));
  fs::remove_all(stage_, ec);
  if (!fs::create_directory(stage_, ec) || ec)
    throw OutputError("cannot create the staging folder " + stage_.string() +
                      (ec ? ": " + ec.message() : std::string()));
}

OutputStage::~OutputStage() {
  if (committed_) return;
  files_.clear();
  std::error_code ec;
  fs::remove_all(stage_, ec);
}

std::ofstream& OutputStage::open(const std::string& name) {
  if (committed_) throw OutputError("output already committed: " + name);
  if (name.empty() || name.find('/') != std::string::npos)
    throw OutputError("invalid output file name '" + name + "'");
  for (const auto& f : files_)
    if (f.first == name) throw OutputError("output file written twice: " + name);
  auto os = std::make_unique<std::ofstream>(stage_ / name, std::ios::binary);
  if (!*os) throw OutputError("cannot write " + (stage_ / name).string());
  files_.emplace_back(name, std::move(os));
  return *files_.back().second;
}

void OutputStage::write(const std::string& name, const std::string& text) {
  std::ofstream& os = open(name);
  os << text;
}

void OutputStage::commit() {
  for (auto& [name, os] : files_) {
    os->flush();
    os->close();
    if (os->fail()) throw OutputError("write failed: " + name + " (disk full or I/O error?)");
  }
  std::error_code ec;
  if (!fs::exists(target_)) {
    fs::rename(stage_, target_, ec);  // one rename: all or nothing
    if (ec) throw OutputError("cannot move " + stage_.string() + " to " + target_.string() + ": " +
                              ec.message());
    committed_ = true;
    return;
  }
  // The target exists (a previous run, other files): move every file in, each by a rename
  // within one file system (nothing is moved before every file has been written and checked).
  for (const auto& f : files_) {
    fs::rename(stage_ / f.first, target_ / f.first, ec);
    if (ec) throw OutputError("cannot move " + f.first + " into " + target_.string() + ": " +
                              ec.message());
  }
  fs::remove_all(stage_, ec);
  committed_ = true;
}

}  // namespace slungload::io
