// reference_envelope: can the two-quadrotor slung-load system follow the figure-eight
// (reference_paths.hpp) at a given peak speed and acceleration? Prints the numbers of
// docs/references.md:
//
//  1. quasi-static: a rigid formation accelerating with the payload at a (trim rope
//     directions d_k = rho(90 deg, +-45 deg) in the x-z plane; an acceleration across that
//     plane tilts it about x, alpha_1 = alpha_2 = 90 deg + asin(a_y / G)):
//        T_1 d_1 + T_2 d_2 = m_P (a + g E3)
//        =>  T_{1,2} = m_P (G -+ a_x) / sqrt(2),  G = |(0, a_y, g + a_z)|
//     so rope 1 goes slack at a_x = G (= g for a horizontal path), and each quadrotor needs
//        F_k = m_Q (a + g E3) + T_k d_k,   omega_k = sqrt(|F_k| / (4 kF))   (all rotors equal)
//     evaluated over one steady period of the figure-eight for each heading;
//  2. the largest peak acceleration (any peak speed: the shape scales, |a| / G does not)
//     whose quasi-static minimum tension stays >= margin * T_hover, by bisection;
//  3. dynamic: the offline iLQR (ilqr.hpp, as in spiral_sim) on the discrete model
//     (discrete.hpp) tracking `duration` s of the figure-eight from the hover trim; the
//     plan's minimum rope tension (model.hpp accelerations_and_tensions), rotor-speed range
//     against the bounds, tracking error and rope-angle excursion.
//
// Usage: reference_envelope [--envelope V:G ...] [--heading-deg H ...] [--duration S]
//                           [--dt S] [--margin F] [--max-iterations N] [--no-ilqr]
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "slungload/model/constants.hpp"
#include "slungload/model/discrete.hpp"
#include "slungload/model/hover.hpp"
#include "slungload/solvers/ilqr.hpp"
#include "slungload/model/model.hpp"
#include "slungload/reference/reference_paths.hpp"
#include "slungload/control/tracking.hpp"
#include "slungload/control/weights.hpp"

using namespace slungload;

namespace {

struct QuasiStatic {
  double min_tension_ratio = 1e300;  ///< min_k T_k / T_hover
  double max_rotor = 0.0;            ///< [rad/s]
  double min_rotor = 1e300;          ///< [rad/s]
  double max_in_plane_acc = 0.0;     ///< max |a_x| [m/s^2]
  double max_cross_acc = 0.0;        ///< max |a_y| [m/s^2]
};

// Quasi-static tensions and rotor speeds of the rigid formation at payload acceleration a.
void quasi_static_point(const Params& p, const Vector3& a, QuasiStatic& qs) {
  const double g = p.gravity, s = 1.0 / std::sqrt(2.0);
  const Vector3 up(0.0, a.y(), g + a.z());  // the tilted rope plane's "vertical"
  const double G = up.norm();
  const Vector3 n = up / G;
  const Vector3 ex = Vector3::UnitX();
  const double T_hover = p.payload_mass * g * s;
  const double T[2] = {p.payload_mass * (G - a.x()) * s, p.payload_mass * (G + a.x()) * s};
  const Vector3 d[2] = {-s * ex + s * n, s * ex + s * n};  // rho_1 (beta = +45), rho_2 (-45)
  for (int k = 0; k < 2; ++k) {
    const double mq = p.quad[static_cast<std::size_t>(k)].mass;
    Vector3 F = mq * a + T[k] * d[k];
    F.z() += mq * g;
    const double w = std::sqrt(F.norm() / (4.0 * p.k_thrust));
    qs.min_tension_ratio = std::min(qs.min_tension_ratio, T[k] / T_hover);
    qs.max_rotor = std::max(qs.max_rotor, w);
    qs.min_rotor = std::min(qs.min_rotor, w);
  }
  qs.max_in_plane_acc = std::max(qs.max_in_plane_acc, std::abs(a.x()));
  qs.max_cross_acc = std::max(qs.max_cross_acc, std::abs(a.y()));
}

// Over one steady period (after the ramp; the ramp's accelerations are smaller) and the ramp.
QuasiStatic quasi_static(const Params& p, const FigureEightReference& r) {
  QuasiStatic qs;
  const int n = 20000;
  PayloadSample s;
  const double t1 = r.ramp_time() + r.period();
  for (int i = 0; i <= n; ++i) {
    r.sample(t1 * i / n, s);
    quasi_static_point(p, s.acceleration, qs);
  }
  return qs;
}

// Largest G with quasi-static min tension ratio >= margin (bisection on [0, 10 g]).
double largest_quasi_static_acc(const Params& p, double heading, double margin) {
  double lo = 0.0, hi = 10.0 * p.gravity;
  for (int it = 0; it < 60; ++it) {
    const double mid = 0.5 * (lo + hi);
    const FigureEightReference r(FigureEightSpec{5.0, mid, heading});
    (quasi_static(p, r).min_tension_ratio >= margin ? lo : hi) = mid;
  }
  return lo;
}

bool progress(const IlqrIterationStats& it, void*) {
  std::fprintf(stderr, "  ilqr iter %3d  cost %.6e  alpha %.4f  mu %.1e  |k| %.2e  %s  %.1f s\n",
               it.iteration, it.cost, it.alpha, it.mu, it.feedforward_norm,
               it.accepted ? "accepted" : "rejected", it.time_s);
  return true;
}

struct PlanResult {
  IlqrStatus status = IlqrStatus::kNotSolved;
  int iterations = 0;
  double solve_s = 0.0;
  double min_tension = 1e300, t_min_tension = 0.0;
  double max_rotor = 0.0, min_rotor = 1e300;
  double at_bound_fraction = 0.0;
  double rms_error = 0.0, max_error = 0.0;
  double max_rope_dev = 0.0;  ///< max |alpha_k, beta_k - trim| [rad]
  double max_tilt = 0.0;      ///< max |roll|, |pitch| [rad]
};

PlanResult plan(const Params& p, const HoverTrim& trim, const FigureEightReference& r,
                double duration, double dt, int max_iterations) {
  const SlungLoadDiscrete model(p, dt);
  const int N = static_cast<int>(std::lround(duration / dt));
  IlqrOptions opt;
  opt.max_iterations = max_iterations;
  auto solver = std::make_unique<Ilqr<SlungLoadDiscrete>>(model, N, opt);
  const MatrixXX Q = state_weight_matrix(TrackingWeights{});
  solver->set_weights(Q, input_weight_matrix(TrackingWeights{}), Q);
  const VectorU lo = VectorU::Constant(p.rotor_speed_min), hi = VectorU::Constant(p.rotor_speed_max);
  solver->set_input_bounds(lo, hi);
  set_tracking_reference(*solver, r, trim.x, trim.u, 0.0, dt);
  solver->set_controls(trim.u);
  solver->set_progress_callback(&progress);
  PlanResult out;
  out.status = solver->solve(trim.x);
  out.iterations = solver->stats().iterations;
  out.solve_s = solver->stats().solve_time_s;
  long at_bound = 0;
  double sq = 0.0;
  PayloadSample s;
  for (int t = 0; t < N; ++t) {
    const VectorX& x = solver->state(t);
    const VectorU& u = solver->control(t);
    VectorQ q, qd, qdd;
    split_state(x, q, qd);
    Eigen::Vector2d T;
    accelerations_and_tensions<double>(p, q, qd, u, qdd, T);
    if (T.minCoeff() < out.min_tension) {
      out.min_tension = T.minCoeff();
      out.t_min_tension = t * dt;
    }
    out.max_rotor = std::max(out.max_rotor, u.maxCoeff());
    out.min_rotor = std::min(out.min_rotor, u.minCoeff());
    for (int i = 0; i < kNu; ++i)
      if (u(i) <= lo(i) + 1e-9 || u(i) >= hi(i) - 1e-9) ++at_bound;
    r.sample(t * dt, s);
    const double e = (q.head<3>() - s.position).norm();
    sq += e * e;
    out.max_error = std::max(out.max_error, e);
    for (int k = 0; k < kNumQuads; ++k) {
      out.max_rope_dev = std::max({out.max_rope_dev,
                                   std::abs(x(x_pos(qi::alpha(k))) - trim.x(x_pos(qi::alpha(k)))),
                                   std::abs(x(x_pos(qi::beta(k))) - trim.x(x_pos(qi::beta(k))))});
      out.max_tilt = std::max({out.max_tilt, std::abs(x(x_pos(qi::eta(k)))),
                               std::abs(x(x_pos(qi::eta(k) + 1)))});
    }
  }
  out.rms_error = std::sqrt(sq / N);
  out.at_bound_fraction = static_cast<double>(at_bound) / (static_cast<double>(N) * kNu);
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"reference_envelope: quasi-static and iLQR check of the figure-eight envelope"};
  std::vector<std::string> envelopes{"5:8"};
  std::vector<double> headings_deg{0.0, 90.0};
  double duration = 12.0, dt = 1e-3, margin = 0.2;
  int max_iterations = 60;
  bool no_ilqr = false;
  app.add_option("--envelope", envelopes, "peak speed [m/s] : peak acceleration [m/s^2]")
      ->capture_default_str();
  app.add_option("--heading-deg", headings_deg, "long-axis heading(s) [deg] from the x axis "
                 "(the rope plane)")->capture_default_str();
  app.add_option("--duration", duration, "iLQR horizon [s]")->check(CLI::Range(0.1, 120.0))
      ->capture_default_str();
  app.add_option("--dt", dt, "control period [s]")->check(CLI::Range(1e-4, 0.05))
      ->capture_default_str();
  app.add_option("--margin", margin, "required min tension / hover tension")
      ->check(CLI::Range(0.0, 1.0))->capture_default_str();
  app.add_option("--max-iterations", max_iterations, "iLQR iterations")
      ->check(CLI::Range(1, 1000))->capture_default_str();
  app.add_flag("--no-ilqr", no_ilqr, "quasi-static analysis only");
  CLI11_PARSE(app, argc, argv);

  struct Env {
    double v, a;
  };
  std::vector<Env> envs;
  for (const std::string& e : envelopes) {
    Env x{};
    char extra = 0;
    if (std::sscanf(e.c_str(), "%lf:%lf%c", &x.v, &x.a, &extra) != 2 || !(x.v > 0.0) ||
        !(x.a > 0.0) || !std::isfinite(x.v) || !std::isfinite(x.a)) {
      std::fprintf(stderr, "reference_envelope: --envelope '%s': expected V:G, both > 0\n",
                   e.c_str());
      return 2;
    }
    envs.push_back(x);
  }

  const Params p;
  const Vector3 p0(0.0, 0.0, 1.0);
  const HoverTrim trim = symmetric_hover_trim(p, p0);
  const double T_hover = trim.tensions(0);
  std::printf("hover trim: T = %.4f N per rope, rotor speeds %.1f rad/s (bounds %.0f..%.0f)\n",
              T_hover, trim.u(0), p.rotor_speed_min, p.rotor_speed_max);
  std::printf("quasi-static slack: rope 1 at a_x = +G, rope 2 at a_x = -G "
              "(G = |(0, a_y, g + a_z)| >= g = %.2f m/s^2); margin %.0f %% at |a_x| <= %.2f m/s^2 "
              "for a_y = a_z = 0\n\n",
              p.gravity, 100.0 * margin, (1.0 - margin) * p.gravity);

  std::printf("== quasi-static over the figure-eight ==\n");
  std::printf("%6s %6s %8s %8s %9s %9s %10s %12s %12s\n", "V", "G", "heading", "A [m]",
              "period", "max|a_x|", "max|a_y|", "min T/Thov", "rotor range");
  for (const Env& e : envs)
    for (double h = 0.0; h <= 90.0 + 1e-9; h += 15.0) {
      const FigureEightReference r(FigureEightSpec{e.v, e.a, h * kDegToRad}, p0);
      const QuasiStatic qs = quasi_static(p, r);
      std::printf("%6.2f %6.2f %7.0f° %8.3f %8.3fs %9.3f %10.3f %12.3f %6.0f..%4.0f\n", e.v, e.a,
                  h, r.amplitude(), r.period(), qs.max_in_plane_acc, qs.max_cross_acc,
                  qs.min_tension_ratio, qs.min_rotor, qs.max_rotor);
    }
  std::printf("\nlargest peak acceleration with quasi-static min T >= %.0f %% T_hover:\n",
              100.0 * margin);
  for (double h : {0.0, 45.0, 90.0})
    std::printf("  heading %3.0f°: G <= %.2f m/s^2\n", h,
                largest_quasi_static_acc(p, h * kDegToRad, margin));
  {
    const FigureEightReference r(FigureEightSpec{}, p0);
    std::printf("ramp (default spec): T_r = %.3f s = %d half periods\n", r.ramp_time(),
                r.ramp_half_periods());
  }
  if (no_ilqr) return 0;

  std::printf("\n== iLQR plan on the discrete model (%.1f s, dt = %g s, default weights) ==\n",
              duration, dt);
  std::printf("%6s %6s %8s %18s %5s %8s %10s %8s %9s %10s %9s %9s %9s %9s\n", "V", "G",
              "heading", "status", "iter", "solve", "min T [N]", "T/Thov", "at t [s]",
              "rotor", "at bound", "rms e", "max e", "rope dev");
  for (const Env& e : envs)
    for (double h : headings_deg) {
      const FigureEightReference r(FigureEightSpec{e.v, e.a, h * kDegToRad}, p0);
      std::fprintf(stderr, "V = %g, G = %g, heading %g deg\n", e.v, e.a, h);
      const PlanResult pr = plan(p, trim, r, duration, dt, max_iterations);
      std::printf("%6.2f %6.2f %7.0f° %18s %5d %7.1fs %10.4f %8.3f %9.3f %5.0f..%4.0f %8.2f%% "
                  "%9.4f %9.4f %9.3f\n",
                  e.v, e.a, h, to_string(pr.status), pr.iterations, pr.solve_s, pr.min_tension,
                  pr.min_tension / T_hover, pr.t_min_tension, pr.min_rotor, pr.max_rotor,
                  100.0 * pr.at_bound_fraction, pr.rms_error, pr.max_error, pr.max_rope_dev);
      std::fflush(stdout);
    }
  return 0;
}
