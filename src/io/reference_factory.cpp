#include "reference_factory.hpp"

#include <cmath>
#include <filesystem>
#include <sstream>

#include "reference_csv.hpp"
#include "slungload/model/constants.hpp"
#include "slungload/reference/reference_paths.hpp"

namespace slungload::io {

namespace {
Vector3 trim_position(const ExperimentConfig& cfg) {
  return Vector3(cfg.trim.payload_position[0], cfg.trim.payload_position[1],
                 cfg.trim.payload_position[2]);
}
}  // namespace

void select_reference(ExperimentConfig& cfg, const std::string& value) {
  if (value == "spiral" || value == "hover" || value == "figure8") {
    cfg.reference.kind = value;
    cfg.reference.file.clear();
  } else {
    cfg.reference.kind = "csv";
    cfg.reference.file = value;
  }
}

ReferenceHandle make_reference(const ExperimentConfig& cfg) {
  const std::string& kind = cfg.reference.kind;
  if (kind == "spiral") return make_reference_handle(SpiralReference(cfg.spiral));
  if (kind == "hover") return make_reference_handle(HoverReference(trim_position(cfg)));
  if (kind == "figure8") {
    FigureEightSpec spec;
    spec.peak_speed = cfg.figure8.peak_speed;
    spec.peak_acceleration = cfg.figure8.peak_acceleration;
    spec.heading = cfg.figure8.heading_deg * kDegToRad;
    FigureEightReference r(spec, trim_position(cfg));
    if (!r.valid()) throw ConfigError("figure8: invalid peak_speed / peak_acceleration / heading_deg");
    return make_reference_handle(std::move(r));
  }
  if (kind == "csv") {
    if (cfg.reference.file.empty()) throw ConfigError("reference.file: required when reference.kind = \"csv\"");
    try {
      return make_reference_handle(SplineReference(read_reference_csv_file(cfg.reference.file)));
    } catch (const CsvError& e) {
      throw CsvError(cfg.reference.file + ": " + e.message(), e.line(), e.column());
    }
  }
  throw ConfigError("reference.kind: unknown value '" + kind +
                    "' (spiral, hover, figure8 or csv)");
}

void check_reference_start(const PayloadReference& r, const ExperimentConfig& cfg) {
  PayloadSample s;
  r.sample(0.0, s);
  const Vector3 p0 = trim_position(cfg);
  if ((s.position - p0).lpNorm<Eigen::Infinity>() > 1e-9) {
    std::ostringstream m;
    m.precision(10);
    m << "trim.payload_position = [" << p0(0) << ", " << p0(1) << ", " << p0(2)
      << "] differs from the start of the " << r.name() << " reference [" << s.position(0) << ", "
      << s.position(1) << ", " << s.position(2)
      << "]: set trim.payload_position to the reference's start";
    throw ConfigError(m.str());
  }
}

}  // namespace slungload::io
