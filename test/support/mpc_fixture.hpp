#pragma once
// The MPC of the MPC suites (test_mpc, test_mpc_threads): the hover trim, the plant and knot
// models, the LQR fallback at the control period and the DARE terminal weight at the knot
// period, and an MPC built from them with any options.
#include <gtest/gtest.h>

#include <memory>

#include "slungload/control/lqr.hpp"
#include "slungload/control/mpc.hpp"
#include "slungload/model/hover.hpp"
#include "slungload/reference/reference.hpp"
#include "slungload/solvers/dare.hpp"

namespace slungload::test {

struct MpcFixture {
  Params p;
  HoverTrim tr = symmetric_hover_trim(p);
  SlungLoadDiscrete plant_model{p, 1e-3};
  SlungLoadDiscrete knot_model{p, 0.01};
  std::unique_ptr<SlungLoadDareSolver> dare = std::make_unique<SlungLoadDareSolver>();
  SlungLoadLqr lqr;
  MatrixXX Qf;  ///< terminal weight: the DARE solution at the knot period (stabilising)
  MpcFixture() {
    EXPECT_EQ(design_lqr(lqr, plant_model, tr.x, tr.u, TrackingWeights{}, *dare), DareStatus::kOk);
    SlungLoadLqr knot_lqr;
    EXPECT_EQ(design_lqr(knot_lqr, knot_model, tr.x, tr.u, TrackingWeights{}, *dare), DareStatus::kOk);
    Qf = knot_lqr.dare().P;
    Qf = (0.5 * (Qf + Qf.transpose())).eval();
  }
  std::unique_ptr<Mpc<SlungLoadDiscrete>> make_mpc(const PayloadReference& ref, int horizon = 100) const {
    MpcOptions o;
    o.horizon = horizon;
    return make_mpc(ref, o);
  }
  /// The MPC with options `o`, the stage weights, the terminal weight Qf, the rotor bounds,
  /// the reference from the trim and the LQR fallback.
  std::unique_ptr<Mpc<SlungLoadDiscrete>> make_mpc(const PayloadReference& ref, const MpcOptions& o,
                                  const IlqrOptions& ilqr = IlqrOptions{}) const {
    auto m = std::make_unique<Mpc<SlungLoadDiscrete>>(knot_model, o, ilqr);
    const TrackingWeights w;
    EXPECT_TRUE(m->set_weights(state_weight_matrix(w), input_weight_matrix(w), Qf));
    EXPECT_TRUE(m->set_input_bounds(VectorU::Constant(p.rotor_speed_min),
                                    VectorU::Constant(p.rotor_speed_max)));
    EXPECT_TRUE(m->set_reference(ref, tr.x, tr.u));
    m->set_fallback(&lqr);
    EXPECT_TRUE(m->valid());
    return m;
  }
};


}  // namespace slungload::test
