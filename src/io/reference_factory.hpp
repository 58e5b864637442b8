#pragma once
// The apps' payload reference from the configuration and the command line (edge code).
//
//   kind "spiral"   SpiralReference of [trajectory] (the paper's; default)
//        "hover"    HoverReference at trim.payload_position
//        "figure8"  FigureEightReference of [figure8], starting at trim.payload_position
//        "csv"      SplineReference through the rows of reference.file (t, x, y, z)
// On the command line (--reference) a value other than spiral/hover/figure8 is a CSV file.
// Every reference must start at trim.payload_position (check_reference_start).
#include <memory>
#include <string>
#include <utility>

#include "config.hpp"
#include "slungload/reference.hpp"

namespace slungload::io {

/// Owns a reference of any type and lends it as a PayloadReference (whose destructor is
/// protected: the core never deletes through the interface). Copies share the reference.
class ReferenceHandle {
 public:
  ReferenceHandle() = default;
  template <class R>
  static ReferenceHandle make(R reference) {
    auto owned = std::make_shared<const R>(std::move(reference));
    ReferenceHandle h;
    h.ptr_ = owned.get();
    h.owner_ = std::move(owned);  // shared_ptr<const void> keeps R's deleter
    return h;
  }
  const PayloadReference& operator*() const noexcept { return *ptr_; }
  const PayloadReference* operator->() const noexcept { return ptr_; }
  explicit operator bool() const noexcept { return ptr_ != nullptr; }

 private:
  std::shared_ptr<const void> owner_;
  const PayloadReference* ptr_ = nullptr;
};

/// Applies a --reference value to the configuration (kind, and file for a CSV path).
void select_reference(ExperimentConfig& cfg, const std::string& value);

/// Builds the configured reference (load_config has already resolved a relative
/// reference.file against the config's folder). Throws ConfigError / CsvError.
ReferenceHandle make_reference(const ExperimentConfig& cfg);

/// Throws ConfigError unless the reference starts (t = 0) at trim.payload_position (1e-9 m).
void check_reference_start(const PayloadReference& r, const ExperimentConfig& cfg);

}  // namespace slungload::io
