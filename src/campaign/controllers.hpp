#pragma once
// The apps' controller set-up from an experiment configuration, in one place: the trim, the
// LQR about it, the offline iLQR plan and the MPC, each configured as configs/spiral.toml
// says. A flight stack that wants what `campaign` or `spiral_sim` flies calls these.
#include <memory>
#include <string>

#include "config.hpp"
#include "reference_factory.hpp"
#include "slungload/control/ilqr_warm_start.hpp"
#include "slungload/control/mpc_setup.hpp"
#include "slungload/solvers/slung_load_constraints.hpp"
#include "slungload/slungload.hpp"
#include "slungload/trim/trim.hpp"

namespace slungload::campaign {

/// A set-up that cannot be made (a DARE that fails, invalid weights, an iLQR plan that
/// cannot be flown). The message names the controller and the reason.
struct SetupError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

using SlungLoadIlqr = Ilqr<SlungLoadDiscrete>;
using SlungLoadMpc = Mpc<SlungLoadDiscrete>;
using SlungLoadMpcWithFallback = MpcWithFallback<>;

/// The stage constraints of [constraints] (tilt in radians; off bounds infinite).
SlungLoadConstraintSpec constraint_spec(const io::ExperimentConfig& c);

/// The trim of the configured equilibrium ([trim]). Throws trim::TrimError.
trim::TrimResult solve_configured_trim(const io::ExperimentConfig& c);

/// The LQR about the trim on the controller's discrete model at the control period.
/// Throws SetupError.
std::unique_ptr<SlungLoadLqr> make_lqr(const io::ExperimentConfig& c, const trim::TrimResult& t);

/// The offline iLQR plan of the configured reference from x0 over c.duration ([ilqr]:
/// terminal weight, LQR warm start or trim start). Returns the solved solver; throws
/// SetupError if the plan cannot be flown (arm() would refuse it). With [constraints]
/// enabled the plan carries them (the augmented Lagrangian's outer updates). `progress` may be null;
/// `warm_start` (may be null) receives the LQR warm start's result (initialization "lqr";
/// ok false when it diverged and the solve started from the trim controls).
std::unique_ptr<SlungLoadIlqr> solve_ilqr_plan(const io::ExperimentConfig& c,
                                               const trim::TrimResult& t,
                                               const PayloadReference& reference,
                                               const VectorX& x0,
                                               IlqrProgressCallback progress = nullptr,
                                               WarmStartResult* warm_start = nullptr);

/// The MpcSetupOptions of a configuration ([mpc], [weights], [constraints], dt).
MpcSetupOptions mpc_setup_options(const io::ExperimentConfig& c);

/// The MPC of [mpc] with its fallback LQR: the library's recommended set-up
/// (make_slung_load_mpc, control/mpc_setup.hpp) from the configuration. Throws SetupError
/// naming the step that failed.
std::unique_ptr<SlungLoadMpcWithFallback> make_mpc(const io::ExperimentConfig& c,
                                                   const trim::TrimResult& t,
                                                   const PayloadReference& reference);

}  // namespace slungload::campaign
