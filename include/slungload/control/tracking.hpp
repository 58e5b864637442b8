#pragma once
// Setting up a tracking problem for a horizon solver (the iLQR, later the MPC) from a payload
// reference: the one place the "reference over a horizon" set-up is written.
//
//   xref_t = reference_state(reference(t0 + t dt), x_trim),  t = 0 .. N
// (on a knot grid, knot_grid.hpp, at t0 + t_t: grid.time(t))
//   uref_t = u_trim,                                         t = 0 .. N-1
//
// Solver: anything with horizon(), set_reference(t, x) and set_input_reference(u) (ilqr.hpp)
// and a Scalar (double or float: the references are built in double and rounded to it).
#include "slungload/reference/reference.hpp"
#include "slungload/reference/reference_shape.hpp"
#include "slungload/model/state.hpp"
#include "slungload/solvers/knot_grid.hpp"

namespace slungload {

/// Fills the solver's state references from `reference` sampled at t0 + t dt and its input
/// reference with u_trim. Returns false if a sample is non-finite (the solver's references
/// are then partly written).
template <class Solver>
inline bool set_tracking_reference(Solver& solver, const PayloadReference& reference,
                                   const VectorX& x_trim, const VectorU& u_trim, double t0,
                                   const KnotGrid& grid) noexcept {
  VectorX x_ref;
  PayloadSample s;
  for (int t = 0; t <= solver.horizon(); ++t) {
    reference.sample(t0 + grid.time(t), s);
    reference_state(s, x_trim, x_ref);
    if (!x_ref.allFinite()) return false;
    solver.set_reference(t, x_ref.template cast<typename Solver::Scalar>());
  }
  solver.set_input_reference(u_trim.template cast<typename Solver::Scalar>());
  return true;
}
/// The uniform grid of period dt: samples at t0 + t dt.
template <class Solver>
inline bool set_tracking_reference(Solver& solver, const PayloadReference& reference,
                                   const VectorX& x_trim, const VectorU& u_trim, double t0,
                                   double dt) noexcept {
  return set_tracking_reference(solver, reference, x_trim, u_trim, t0, KnotGrid::uniform(dt));
}

/// The same with a reference shape (reference_shape.hpp). kQuasiStatic: every knot's state
/// and input reference are the quasi-static ones of the payload's acceleration there (angle
/// rates by central differences over +-dt/2), a knot without that equilibrium the trim
/// reference; `gravity` [m/s^2] is the model's. kTrim: the function above.
template <class Solver>
inline bool set_tracking_reference(Solver& solver, const PayloadReference& reference,
                                   const VectorX& x_trim, const VectorU& u_trim, double t0,
                                   const KnotGrid& grid, ReferenceShape shape,
                                   double gravity) noexcept {
  if (shape == ReferenceShape::kTrim)
    return set_tracking_reference(solver, reference, x_trim, u_trim, t0, grid);
  using S = typename Solver::Scalar;
  VectorX x_ref;
  VectorU u_ref;
  for (int t = 0; t <= solver.horizon(); ++t) {
    const double tt = t0 + grid.time(t);
    quasi_static_reference_state(reference, tt, 0.5 * grid.period(t), x_trim, u_trim, gravity,
                                 x_ref, u_ref);
    if (!x_ref.allFinite() || !u_ref.allFinite()) return false;
    solver.set_reference(t, x_ref.template cast<S>());
    if (t < solver.horizon()) solver.set_input_reference(t, u_ref.template cast<S>());
  }
  return true;
}
template <class Solver>
inline bool set_tracking_reference(Solver& solver, const PayloadReference& reference,
                                   const VectorX& x_trim, const VectorU& u_trim, double t0,
                                   double dt, ReferenceShape shape, double gravity) noexcept {
  return set_tracking_reference(solver, reference, x_trim, u_trim, t0, KnotGrid::uniform(dt),
                                shape, gravity);
}

}  // namespace slungload
