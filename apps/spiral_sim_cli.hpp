#pragma once
// spiral_sim's command line (CLI11) and its two value parsers, outside main() so that the
// fuzz target test/fuzz/fuzz_spiral_sim_cli.cpp and the tests can drive them.
#include <iosfwd>
#include <string>

#include "slungload/model/state.hpp"

namespace slungload::apps {

/// Every option of spiral_sim (defaults as documented by --help).
struct SpiralSimOptions {
  std::string controller = "both";  ///< lqr, ilqr, mpc, both, all, open-loop
  std::string out_dir = "results";
  std::string config_path;          ///< empty: the built-in defaults
  std::string reference;            ///< empty: the config's reference.kind
  std::string offset_spec;          ///< --initial-offset
  std::string state_spec;           ///< --initial-state
  double duration = -1.0;           ///< <= 0: the config's
  double dt = -1.0;                 ///< <= 0: the config's
  bool keep_going = false;
  bool no_timing = false;           ///< --no-timing: no wall-clock values in the files
  bool no_constraints = false;      ///< --no-constraints: [constraints] enabled = false
  std::string mpc_latency;          ///< --mpc-latency: empty, or [mpc] latency's value
};

/// Parses argv into `o`. Returns -1 when the program should go on; otherwise the exit status
/// (0 after --help, printed to `out`; 2 for a usage error, the message on `err`). Throws
/// nothing but std::bad_alloc.
int parse_spiral_sim_cli(int argc, const char* const* argv, SpiralSimOptions& o,
                         std::ostream& out, std::ostream& err);

/// "--initial-offset zP=-0.1,beta1=0.05,xP_dot=0.2" (SI: m, rad, m/s, rad/s); "" = zero.
/// Throws io::ConfigError naming the bad item.
VectorX parse_offset(const std::string& spec);

/// "--initial-state v0,...,v25" in the x order of eq. (9). Throws io::ConfigError.
VectorX parse_state(const std::string& spec);

}  // namespace slungload::apps
