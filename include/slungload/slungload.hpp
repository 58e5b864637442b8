#pragma once
// Umbrella header of slungload::core (Eigen only).
#include "slungload/state.hpp"
#include "slungload/params.hpp"
#include "slungload/kinematics.hpp"
#include "slungload/model.hpp"
#include "slungload/discrete.hpp"
#include "slungload/riccati.hpp"
#include "slungload/weights.hpp"
#include "slungload/reference.hpp"
#include "slungload/dare.hpp"
#include "slungload/lqr.hpp"
#include "slungload/box_qp.hpp"
#include "slungload/ilqr.hpp"
