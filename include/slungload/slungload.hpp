#pragma once
// Umbrella header of slungload::core (Eigen and the standard library only): every core header,
// layer by layer. Each layer includes only the layers above it in this list.

// model/: state layout, parameters, kinematics, the hand-derived model, its Jacobian and the
// one discrete linearisation contract
#include "slungload/model/constants.hpp"
#include "slungload/model/state.hpp"
#include "slungload/model/params.hpp"
#include "slungload/model/kinematics.hpp"
#include "slungload/model/model.hpp"
#include "slungload/model/model_jacobian.hpp"
#include "slungload/model/discrete.hpp"
#include "slungload/model/hover.hpp"

// solvers/: Riccati step, DARE, box QP, iLQR, storage policies
#include "slungload/solvers/storage.hpp"
#include "slungload/solvers/riccati.hpp"
#include "slungload/solvers/dare.hpp"
#include "slungload/solvers/box_qp.hpp"
#include "slungload/solvers/ilqr_types.hpp"
#include "slungload/solvers/constraints.hpp"
#include "slungload/solvers/slung_load_constraints.hpp"
#include "slungload/solvers/ilqr.hpp"

// reference/: payload paths and the reference states built from them
#include "slungload/reference/reference.hpp"
#include "slungload/reference/reference_paths.hpp"
#include "slungload/reference/reference_shape.hpp"

// control/: the one controller interface, LQR, plan controller, MPC and its observer
#include "slungload/control/controller.hpp"
#include "slungload/control/weights.hpp"
#include "slungload/control/tracking.hpp"
#include "slungload/control/lqr.hpp"
#include "slungload/control/ilqr_warm_start.hpp"
#include "slungload/control/plan_controller.hpp"
#include "slungload/control/disturbance_observer.hpp"
#include "slungload/control/plan_exchange.hpp"
#include "slungload/control/mpc_options.hpp"
#include "slungload/control/mpc_plan.hpp"
#include "slungload/control/mpc_replanner.hpp"
#include "slungload/control/mpc.hpp"
#include "slungload/control/mpc_setup.hpp"
// (control/mpc_thread.hpp, the replanner on a std::thread, is host-only and not included:
// a bare-metal build has no threads)

// closed_loop/: the closed loop, the discrete plant, disturbances and seeded perturbations
#include "slungload/closed_loop/discrete_plant.hpp"
#include "slungload/closed_loop/closed_loop.hpp"
#include "slungload/closed_loop/disturbance.hpp"
#include "slungload/closed_loop/perturbation.hpp"
