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
#include "slungload/reference/reference.hpp"

namespace slungload::io {

/// A reference of any type owned as a PayloadReference. PayloadReference's destructor is
/// protected (the core never deletes through the interface); a shared_ptr made for the
/// concrete type R keeps R's deleter, so the handle destroys the R it holds.
using ReferenceHandle = std::shared_ptr<const PayloadReference>;
template <class R>
ReferenceHandle make_reference_handle(R reference) {
  return std::make_shared<const R>(std::move(reference));
}

/// Applies a --reference value to the configuration (kind, and file for a CSV path).
void select_reference(ExperimentConfig& cfg, const std::string& value);

/// Builds the configured reference (load_config has already resolved a relative
/// reference.file against the config's folder). Throws ConfigError / CsvError.
ReferenceHandle make_reference(const ExperimentConfig& cfg);

/// Throws ConfigError unless the reference starts (t = 0) at trim.payload_position (1e-9 m).
void check_reference_start(const PayloadReference& r, const ExperimentConfig& cfg);

}  // namespace slungload::io
