#pragma once
// A plant of the closed-loop runner's concept (closed_loop.hpp) made from a discrete model of
// the linearisation contract (discrete.hpp): advance(u, dt) applies model.step() round(dt /
// model.dt()) times with u held. For tests, benchmarks, firmware (no SUNDIALS) and as the
// example of a user plant; the CVODE plant (sim/cvode_plant.hpp) is the reference plant.
//
// After each advance the state is checked (check_state: non-finite entries, beta/theta near
// +-90 deg); a failure is reported and sticks until reset(). The rope tensions are not checked
// here (the runner records them; the CVODE plant reports slack ropes).
#include <cmath>

#include "slungload/model/model.hpp"
#include "slungload/model/params.hpp"
#include "slungload/model/state.hpp"

namespace slungload {

struct DiscretePlantReport {
  StateStatus status = StateStatus::kOk;
  int index = -1;       ///< offending entry (check_state)
  bool bad_dt = false;  ///< dt is not a positive whole multiple of the model's dt
  double t = 0.0;       ///< time reached
  bool ok() const noexcept { return status == StateStatus::kOk && !bad_dt; }
};

template <class Model>
class DiscretePlant {
 public:
  explicit DiscretePlant(const Model& model) : model_(model) { x_.setZero(); }

  DiscretePlantReport reset(double t0, const VectorX& x0) noexcept {
    t_ = t0;
    x_ = x0;
    const StateCheck c = check_state(x0);
    last_ = DiscretePlantReport{c.status, c.index, false, t0};
    return last_;
  }

  DiscretePlantReport advance(const VectorU& u, double dt) noexcept {
    if (!last_.ok()) return last_;
    const double n = std::round(dt / model_.dt());
    if (!(n >= 1.0) || std::abs(n * model_.dt() - dt) > 1e-9 * dt || !u.allFinite()) {
      DiscretePlantReport r = last_;
      r.bad_dt = true;
      return r;  // nothing integrated; the plant stays usable
    }
    VectorX xn;
    for (int i = 0; i < static_cast<int>(n); ++i) {
      model_.step(x_, u, xn);
      x_ = xn;
    }
    t_ += dt;
    const StateCheck c = check_state(x_);
    last_ = DiscretePlantReport{c.status, c.index, false, t_};
    return last_;
  }

  const VectorX& state() const noexcept { return x_; }
  double time() const noexcept { return t_; }
  const Params& params() const noexcept { return model_.params(); }
  const Model& model() const noexcept { return model_; }

 private:
  Model model_;
  VectorX x_;
  double t_ = 0.0;
  DiscretePlantReport last_{};
};

}  // namespace slungload
