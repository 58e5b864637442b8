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

#include "config.hpp"
#include "slungload/reference.hpp"

namespace slungload::io {

/// Applies a --reference value to the configuration (kind, and file for a CSV path).
void select_reference(ExperimentConfig& cfg, const std::string& value);

/// Builds the configured reference (load_config has already resolved a relative
/// reference.file against the config's folder). Throws ConfigError / CsvError.
std::unique_ptr<PayloadReference> make_reference(const ExperimentConfig& cfg);

/// Throws ConfigError unless the reference starts (t = 0) at trim.payload_position (1e-9 m).
void check_reference_start(const PayloadReference& r, const ExperimentConfig& cfg);

}  // namespace slungload::io
