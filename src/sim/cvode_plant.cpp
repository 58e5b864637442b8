// CVODE plant: see include/slungload/sim/cvode_plant.hpp for the contract.
#include "slungload/sim/cvode_plant.hpp"

#include <cvode/cvode.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_version.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>
#include <sunnonlinsol/sunnonlinsol_fixedpoint.h>

#include <algorithm>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <stdexcept>
#include <type_traits>
#include <utility>

#include "slungload/model/constants.hpp"
#include "slungload/model/discrete.hpp"  // continuous_jacobians (Newton methods)

namespace slungload::sim {

// =========================================================================================
// Every SUNDIALS call whose signature differs between major versions, in one place.
// Built and tested against 6.4.1 (Debian 12). The 7.x branch follows the 7.0 API
// (SUNComm, context error handlers) but is not compiled on this machine.
namespace sun {

#if SUNDIALS_VERSION_MAJOR < 6
#error "slungload::sim needs SUNDIALS >= 6 (SUNContext)"
#endif

using Real = sunrealtype;
static_assert(std::is_same<Real, double>::value, "slungload::sim needs SUNDIALS built with double");
static_assert(sizeof(sunindextype) >= sizeof(int), "sunindextype too small");

/// The error-handler callback stores the message; its signature is version specific.
using MessageSink = void (*)(void* user, int code, const char* where, const char* msg);

#if SUNDIALS_VERSION_MAJOR >= 7
inline int context_create(SUNContext* ctx) { return SUNContext_Create(SUN_COMM_NULL, ctx); }
struct SinkData {
  MessageSink sink;
  void* user;
};
inline void err_fn(int /*line*/, const char* func, const char* /*file*/, const char* msg,
                   SUNErrCode code, void* data, SUNContext /*ctx*/) {
  auto* s = static_cast<SinkData*>(data);
  s->sink(s->user, static_cast<int>(code), func, msg);
}
inline int set_error_handler(void* /*mem*/, SUNContext ctx, SinkData* data) {
  SUNContext_ClearErrHandlers(ctx);
  return static_cast<int>(SUNContext_PushErrHandler(ctx, err_fn, data));
}
#else
inline int context_create(SUNContext* ctx) { return SUNContext_Create(nullptr, ctx); }
struct SinkData {
  MessageSink sink;
  void* user;
};
inline void err_fn(int code, const char* /*module*/, const char* function, char* msg,
                   void* data) {
  auto* s = static_cast<SinkData*>(data);
  s->sink(s->user, code, function, msg);
}
inline int set_error_handler(void* mem, SUNContext /*ctx*/, SinkData* data) {
  return CVodeSetErrHandlerFn(mem, err_fn, data);
}
#endif

/// CVODE's name of a return flag ("CV_TOO_MUCH_WORK"); the C string is malloc'ed by CVODE.
inline std::string flag_name(int flag) {
  char* n = CVodeGetReturnFlagName(static_cast<long>(flag));
  std::string s = n != nullptr ? n : "unknown flag";
  std::free(n);
  return s;
}

// RAII owners of the handles.
struct ContextFree {
  void operator()(SUNContext c) const { SUNContext_Free(&c); }
};
struct VectorFree {
  void operator()(N_Vector v) const { N_VDestroy(v); }
};
struct MatrixFree {
  void operator()(SUNMatrix m) const { SUNMatDestroy(m); }
};
struct LinSolFree {
  void operator()(SUNLinearSolver s) const { SUNLinSolFree(s); }
};
struct NonlinSolFree {
  void operator()(SUNNonlinearSolver s) const { SUNNonlinSolFree(s); }
};
struct CvodeFree {
  void operator()(void* m) const { CVodeFree(&m); }
};
using Context = std::unique_ptr<std::remove_pointer_t<SUNContext>, ContextFree>;
using Vector = std::unique_ptr<std::remove_pointer_t<N_Vector>, VectorFree>;
using Matrix = std::unique_ptr<std::remove_pointer_t<SUNMatrix>, MatrixFree>;
using LinSol = std::unique_ptr<std::remove_pointer_t<SUNLinearSolver>, LinSolFree>;
using NonlinSol = std::unique_ptr<std::remove_pointer_t<SUNNonlinearSolver>, NonlinSolFree>;
using Cvode = std::unique_ptr<void, CvodeFree>;

}  // namespace sun
// =========================================================================================

namespace {

#if defined(__GNUC__)
__attribute__((format(printf, 1, 2)))
#endif
std::string format(const char* fmt, ...) {
  char buf[512];
  va_list args;
  va_start(args, fmt);
  const int n = std::vsnprintf(buf, sizeof buf, fmt, args);
  va_end(args);
  return n < 0 ? std::string(fmt) : std::string(buf);
}

/// "qdot theta1" for x index i.
std::string state_entry_name(int i) {
  return format("%s %s", (i % 2 == 0) ? "q" : "qdot", coordinate_name(i / 2));
}

[[noreturn]] void bad_option(const char* field, const std::string& why) {
  throw std::invalid_argument(std::string("PlantOptions.") + field + " " + why);
}

void validate_options(const PlantOptions& o) {
  if (!(std::isfinite(o.rtol) && o.rtol > 0.0 && o.rtol < 1.0))
    bad_option("rtol", format("must be finite and in (0, 1), got %g", o.rtol));
  if (!(std::isfinite(o.atol) && o.atol > 0.0))
    bad_option("atol", format("must be finite and > 0, got %g", o.atol));
  const int m = static_cast<int>(o.method);
  if (m < static_cast<int>(Method::kAdamsFixedPoint) || m > static_cast<int>(Method::kBdfNewton))
    bad_option("method", format("is not a Method enumerator (%d)", m));
  if (o.max_steps <= 0) bad_option("max_steps", format("must be > 0, got %ld", o.max_steps));
  if (!(std::isfinite(o.singular_margin_rad) && o.singular_margin_rad > 0.0 &&
        o.singular_margin_rad < 0.5 * kPi))
    bad_option("singular_margin_rad",
               format("must be in (0, pi/2) rad, got %g", o.singular_margin_rad));
  if (!(std::isfinite(o.min_tension) && o.min_tension >= 0.0))
    bad_option("min_tension", format("must be finite and >= 0 N, got %g", o.min_tension));
  const int max_ord = o.method == Method::kBdfNewton ? 5 : 12;
  if (o.max_order < 0 || o.max_order > max_ord)
    bad_option("max_order",
               format("must be 0 (default) or 1..%d for %s, got %d", max_ord, to_string(o.method),
                      o.max_order));
  if (o.anderson_depth < 0 || o.anderson_depth > kNx)
    bad_option("anderson_depth", format("must be in 0..%d, got %d", kNx, o.anderson_depth));
}

void validate_params(const Params& p) {
  const ParamCheck c = validate(p);
  if (!c.ok) throw std::invalid_argument(std::string("Params.") + c.field + " " + c.reason);
}

}  // namespace

const char* to_string(Method m) {
  switch (m) {
    case Method::kAdamsFixedPoint: return "adams-fixed-point";
    case Method::kAdamsNewton: return "adams-newton";
    case Method::kBdfNewton: return "bdf-newton";
  }
  return "unknown";
}

const char* to_string(PlantStatus s) {
  switch (s) {
    case PlantStatus::kOk: return "ok";
    case PlantStatus::kNonFiniteInput: return "non-finite input";
    case PlantStatus::kNonFiniteState: return "non-finite state";
    case PlantStatus::kIntegratorFailure: return "integrator failure";
    case PlantStatus::kRopeSlack: return "rope slack";
    case PlantStatus::kSingularConfiguration: return "singular configuration";
    case PlantStatus::kInvalidArgument: return "invalid argument";
  }
  return "unknown";
}

// -----------------------------------------------------------------------------------------

struct CvodePlant::Impl {
  Params p;
  PlantOptions o;

  // Storage wrapped by `y` (N_VMake_Serial): must outlive it, so declared first.
  VectorX x = VectorX::Zero();
  VectorU u = VectorU::Constant(std::numeric_limits<double>::quiet_NaN());  ///< held input
  double t = 0.0;

  bool initialised = false;   ///< a reset() succeeded
  bool need_restart = true;   ///< next advance must CVodeReInit
  bool failed = false;        ///< sticky failure until reset()
  StepReport failure;
  double h0_hint = 0.0;       ///< first step for the next restart (0: CVODE estimates)
  /// Tensions at (t, x, u) from check_tension_at_start(), handed to CVODE's first root
  /// evaluation of the interval (at t, the same point) instead of computing them twice.
  Eigen::Vector2d start_tensions = Eigen::Vector2d::Zero();
  bool start_tensions_valid = false;
  long failures_at_restart = 0;  ///< error-test + convergence failures before this interval

  Stats totals;
  long rhs_count = 0;
  long seen_steps = 0, seen_netf = 0, seen_ncfn = 0, seen_nje = 0;  ///< CVODE counters read

  std::string last_error;  ///< last message from SUNDIALS' error handler
  sun::SinkData sink{nullptr, nullptr};

  // SUNDIALS handles, destroyed in reverse order: cvode memory first, context last.
  sun::Context ctx;
  sun::Vector y;
  sun::Matrix A;
  sun::LinSol ls;
  sun::NonlinSol nls;
  sun::Cvode mem;

  Impl(const Params& params, const PlantOptions& opts) : p(params), o(opts) {}

  const ExternalForceField* field = nullptr;  ///< external forces (set_external_forces)

  /// xdot = F(x, u) at time tt, with the external forces when a field is set.
  void vector_field(double tt, const VectorX& xx, VectorX& f) const {
    if (field == nullptr) {
      dynamics<double>(p, xx, u, f);
      return;
    }
    ExternalForces<double> ext;
    field->forces(tt, xx, ext);
    dynamics<double>(p, xx, u, ext, f);
  }
  /// Rope tensions at (tt, xx) with the held input, with the external forces.
  Eigen::Vector2d tensions_at(double tt, const VectorX& xx) const {
    VectorQ q, qd, qdd;
    Eigen::Vector2d T;
    split_state<VectorX, double>(xx, q, qd);
    if (field == nullptr) {
      accelerations_and_tensions<double>(p, q, qd, u, qdd, T);
    } else {
      ExternalForces<double> ext;
      field->forces(tt, xx, ext);
      accelerations_and_tensions<double>(p, q, qd, u, ext, qdd, T);
    }
    return T;
  }

  void setup();
  StepReport fail(PlantStatus s, int index, std::string msg);
  StepReport cvode_failure(int flag, const char* call);
  StepReport check_after_step();
  StepReport check_tension_at_start();
  StepReport slack_at_root();
  int accumulate_stats();  ///< CV_SUCCESS or the failing getter's flag
  void update_first_step_hint();

  static int rhs(sun::Real t, N_Vector yv, N_Vector ydot, void* data);
  static int roots(sun::Real t, N_Vector yv, sun::Real* gout, void* data);
  static int jac(sun::Real t, N_Vector yv, N_Vector fy, SUNMatrix J, void* data, N_Vector,
                 N_Vector, N_Vector);
  static void on_message(void* user, int code, const char* where, const char* msg);
};

namespace {
void check_setup(int flag, const char* call, const std::string& detail) {
  if (flag < 0)
    throw std::runtime_error(std::string("slungload::sim::CvodePlant: ") + call + " failed (" +
                             sun::flag_name(flag) + ")" + (detail.empty() ? "" : ": ") + detail);
}
template <typename T>
T* check_handle(T* h, const char* call) {
  if (h == nullptr)
    throw std::runtime_error(std::string("slungload::sim::CvodePlant: ") + call +
                             " returned null (out of memory?)");
  return h;
}
}  // namespace

void CvodePlant::Impl::on_message(void* user, int code, const char* where, const char* msg) {
  auto* self = static_cast<Impl*>(user);
  if (code < 0 || self->last_error.empty())
    self->last_error = std::string(where != nullptr ? where : "?") + ": " + (msg ? msg : "");
}

// xdot = F(x, u) with the held input u. A non-finite value is a recoverable error (> 0):
// CVODE retries with a smaller step, and fails with CV_REPTD_RHSERR if it persists.
int CvodePlant::Impl::rhs(sun::Real t, N_Vector yv, N_Vector ydot, void* data) {
  auto* self = static_cast<Impl*>(data);
  ++self->rhs_count;
  const VectorX x = Eigen::Map<const VectorX>(N_VGetArrayPointer(yv));
  VectorX f;
  self->vector_field(t, x, f);
  if (!f.allFinite()) return 1;
  Eigen::Map<VectorX>(N_VGetArrayPointer(ydot)) = f;
  return 0;
}

// Root functions of the slack-rope event, g_k(t, x) = T_k(x, u) - min_tension (k = 1, 2),
// with the tensions of model.hpp at the held input u:
//   T_k = rho_k . (F_k - m_k g E3 - m_k xi_Q_ddot)   (accelerations_and_tensions)
// CVODE evaluates g at the end of every step and, on a sign change, locates the zero by
// its Illinois-modified secant iteration on the step's interpolating polynomial; only
// decreasing crossings (taut -> slack) are reported (CVodeSetRootDirection, -1). A
// non-finite state is an unrecoverable root-function failure (CV_RTFUNC_FAIL), which
// cvode_failure() then names by the state check.
int CvodePlant::Impl::roots(sun::Real t, N_Vector yv, sun::Real* gout, void* data) {
  auto* self = static_cast<Impl*>(data);
  Eigen::Vector2d T;
  if (self->start_tensions_valid && t == self->t) {
    // CVODE's first evaluation after CVodeReInit is at the interval's start, (t, x) with
    // the same u: check_tension_at_start() has just computed exactly these tensions.
    T = self->start_tensions;
  } else {
    T = self->tensions_at(t, VectorX(Eigen::Map<const VectorX>(N_VGetArrayPointer(yv))));
  }
  self->start_tensions_valid = false;
  if (!T.allFinite()) return -1;
  gout[0] = T(0) - self->o.min_tension;
  gout[1] = T(1) - self->o.min_tension;
  return 0;
}

// Exact dF/dx (26x26) by forward-mode autodiff; SUNDIALS dense storage is column-major.
int CvodePlant::Impl::jac(sun::Real /*t*/, N_Vector yv, N_Vector /*fy*/, SUNMatrix J,
                          void* data, N_Vector, N_Vector, N_Vector) {
  auto* self = static_cast<Impl*>(data);
  const VectorX x = Eigen::Map<const VectorX>(N_VGetArrayPointer(yv));
  VectorX f;
  MatrixXX Ax;
  MatrixXU Bu;
  continuous_jacobians(self->p, x, self->u, f, Ax, Bu);
  if (!Ax.allFinite()) return 1;
  Eigen::Map<MatrixXX>(SUNDenseMatrix_Data(J)) = Ax;
  return 0;
}

void CvodePlant::Impl::setup() {
  SUNContext c = nullptr;
  check_setup(sun::context_create(&c), "SUNContext_Create", "");
  ctx.reset(check_handle(c, "SUNContext_Create"));

  y.reset(check_handle(N_VMake_Serial(kNx, x.data(), ctx.get()), "N_VMake_Serial"));

  const bool newton = o.method != Method::kAdamsFixedPoint;
  const int lmm = o.method == Method::kBdfNewton ? CV_BDF : CV_ADAMS;
  mem.reset(check_handle(CVodeCreate(lmm, ctx.get()), "CVodeCreate"));
  void* m = mem.get();

  sink = sun::SinkData{&Impl::on_message, this};
  check_setup(sun::set_error_handler(m, ctx.get(), &sink), "set error handler", last_error);
  check_setup(CVodeInit(m, &Impl::rhs, t, y.get()), "CVodeInit", last_error);
  check_setup(CVodeSetUserData(m, this), "CVodeSetUserData", last_error);
  check_setup(CVodeSStolerances(m, o.rtol, o.atol), "CVodeSStolerances", last_error);
  check_setup(CVodeSetMaxNumSteps(m, o.max_steps), "CVodeSetMaxNumSteps", last_error);
  if (o.max_order > 0) check_setup(CVodeSetMaxOrd(m, o.max_order), "CVodeSetMaxOrd", last_error);
  if (newton) {
    A.reset(check_handle(SUNDenseMatrix(kNx, kNx, ctx.get()), "SUNDenseMatrix"));
    ls.reset(check_handle(SUNLinSol_Dense(y.get(), A.get(), ctx.get()), "SUNLinSol_Dense"));
    check_setup(CVodeSetLinearSolver(m, ls.get(), A.get()), "CVodeSetLinearSolver", last_error);
    if (o.analytic_jacobian) check_setup(CVodeSetJacFn(m, &Impl::jac), "CVodeSetJacFn", last_error);
    // CVODE's default nonlinear solver is Newton: nothing more to attach.
  } else {
    nls.reset(check_handle(SUNNonlinSol_FixedPoint(y.get(), o.anderson_depth, ctx.get()),
                           "SUNNonlinSol_FixedPoint"));
    check_setup(CVodeSetNonlinearSolver(m, nls.get()), "CVodeSetNonlinearSolver", last_error);
  }
  if (o.check_tension) {
    // The slack-rope event inside an interval (roots() above). CVodeReInit keeps the root
    // functions and their directions.
    check_setup(CVodeRootInit(m, kNumQuads, &Impl::roots), "CVodeRootInit", last_error);
    int direction[kNumQuads] = {-1, -1};
    check_setup(CVodeSetRootDirection(m, direction), "CVodeSetRootDirection", last_error);
    // A tension exactly at min_tension at a restart is not a warning here: the interval's
    // start is checked by check_tension_at_start().
    check_setup(CVodeSetNoInactiveRootWarn(m), "CVodeSetNoInactiveRootWarn", last_error);
  }
}

StepReport CvodePlant::Impl::fail(PlantStatus s, int index, std::string msg) {
  StepReport r;
  r.status = s;
  r.t = t;
  r.index = index;
  r.message = format("t = %.9g s: ", t) + msg;
  if (s != PlantStatus::kNonFiniteInput && s != PlantStatus::kInvalidArgument) {
    failed = true;
    failure = r;
  }
  return r;
}

StepReport CvodePlant::Impl::cvode_failure(int flag, const char* call) {
  std::string msg = std::string(call) + " returned " + sun::flag_name(flag);
  if (!last_error.empty()) msg += " (" + last_error + ")";
  // The integration stopped at t: a singular or non-finite state there is the cause.
  const StateCheck c = check_state(x, o.singular_margin_rad);
  if (c.status == StateStatus::kNonFinite)
    return fail(PlantStatus::kNonFiniteState, c.index,
                state_entry_name(c.index) + " is not finite; " + msg);
  if (c.status != StateStatus::kOk)
    return fail(PlantStatus::kSingularConfiguration, c.index,
                format("%s = %.6g rad: %s; ", coordinate_name(c.index), x(x_pos(c.index)),
                       slungload::to_string(c.status)) + msg);
  return fail(PlantStatus::kIntegratorFailure, -1, msg);
}

StepReport CvodePlant::Impl::check_after_step() {
  const StateCheck c = check_state(x, o.singular_margin_rad);
  if (c.status == StateStatus::kNonFinite)
    return fail(PlantStatus::kNonFiniteState, c.index,
                state_entry_name(c.index) + format(" = %g after integration", x(c.index)));
  if (c.status != StateStatus::kOk)
    return fail(PlantStatus::kSingularConfiguration, c.index,
                format("%s = %.6g rad is within %.4g rad of +-90 deg: %s",
                       coordinate_name(c.index), x(x_pos(c.index)), o.singular_margin_rad,
                       slungload::to_string(c.status)));
  if (o.check_tension) {
    const Eigen::Vector2d T = tensions_at(t, x);
    for (int k = 0; k < kNumQuads; ++k)
      if (!(T(k) > o.min_tension))
        return fail(PlantStatus::kRopeSlack, k,
                    format("rope %d tension %.6g N <= min_tension %.3g N (rope slack: the "
                           "rigid-rope model no longer applies)",
                           k + 1, T(k), o.min_tension));
  }
  StepReport r;
  r.t = t;
  return r;
}

// The new input applies at the interval's start: the tensions jump with u (they depend on
// the accelerations), so a command that unloads a rope does so at t, before any step. The
// root functions only see sign changes after t, hence this check.
StepReport CvodePlant::Impl::check_tension_at_start() {
  StepReport r;
  r.t = t;
  if (!o.check_tension) return r;
  const Eigen::Vector2d T = tensions_at(t, x);
  start_tensions = T;
  start_tensions_valid = true;
  for (int k = 0; k < kNumQuads; ++k)
    if (!(T(k) > o.min_tension))
      return fail(PlantStatus::kRopeSlack, k,
                  format("rope %d tension %.6g N <= min_tension %.3g N at the start of the "
                         "interval, with the new input (rope slack: the rigid-rope model no "
                         "longer applies); nothing integrated",
                         k + 1, T(k), o.min_tension));
  return r;
}

// CVode returned CV_ROOT_RETURN: a rope tension fell to min_tension at t (< t + dt), where
// the integration stopped; x is CVODE's interpolated state at t.
StepReport CvodePlant::Impl::slack_at_root() {
  int found[kNumQuads] = {0, 0};
  const int flag = CVodeGetRootInfo(mem.get(), found);
  if (flag < 0) return cvode_failure(flag, "CVodeGetRootInfo");
  int k = 0;
  while (k < kNumQuads - 1 && found[k] == 0) ++k;
  const Eigen::Vector2d T = tensions_at(t, x);
  return fail(PlantStatus::kRopeSlack, k,
              format("rope %d tension fell to min_tension %.3g N inside the control interval "
                     "(root of T - min_tension; T = %.6g N there; rope slack: the rigid-rope "
                     "model no longer applies)",
                     k + 1, o.min_tension, T(k)));
}

int CvodePlant::Impl::accumulate_stats() {
  void* m = mem.get();
  long nst = 0, netf = 0, ncfn = 0, nje = 0;
  int flag = CVodeGetNumSteps(m, &nst);
  if (flag == CV_SUCCESS) flag = CVodeGetNumErrTestFails(m, &netf);
  if (flag == CV_SUCCESS) flag = CVodeGetNumNonlinSolvConvFails(m, &ncfn);
  if (flag == CV_SUCCESS && ls) flag = CVodeGetNumJacEvals(m, &nje);
  if (flag != CV_SUCCESS) return flag;
  totals.steps += nst - seen_steps;
  totals.error_test_failures += netf - seen_netf;
  totals.nonlinear_conv_failures += ncfn - seen_ncfn;
  totals.jac_evals += nje - seen_nje;
  seen_steps = nst;
  seen_netf = netf;
  seen_ncfn = ncfn;
  seen_nje = nje;
  totals.rhs_evals = rhs_count;
  return CV_SUCCESS;
}

// First-step hint for the next restart, from the interval just integrated: after a restart
// CVODE is at order 1 and its own estimate (cvHin) costs 2-4 extra right-hand sides, is tiny
// near an equilibrium (xdot ~ 0 gives h0 ~ 1e-12 s at hover) and was followed by an
// error-test failure on every interval in the measurements. Grow the step that was used by
// 2x after a clean interval, halve it after an interval with a failure: the hint settles
// just below the step that fails, recovering from a tiny start in ~25 intervals.
void CvodePlant::Impl::update_first_step_hint() {
  sun::Real h0 = 0.0;
  if (CVodeGetActualInitStep(mem.get(), &h0) != CV_SUCCESS || !std::isfinite(h0) || !(h0 > 0.0))
    return;
  const long failures =
      totals.error_test_failures + totals.nonlinear_conv_failures - failures_at_restart;
  h0_hint = failures == 0 ? 2.0 * h0 : 0.5 * h0;
}

// -----------------------------------------------------------------------------------------

CvodePlant::CvodePlant(const Params& p, const PlantOptions& o) {
  validate_params(p);
  validate_options(o);
  impl_ = std::make_unique<Impl>(p, o);
  impl_->setup();
}

CvodePlant::~CvodePlant() = default;
CvodePlant::CvodePlant(CvodePlant&&) noexcept = default;
CvodePlant& CvodePlant::operator=(CvodePlant&&) noexcept = default;

StepReport CvodePlant::reset(double t0, const VectorX& x0) {
  Impl& d = *impl_;
  d.initialised = false;
  d.failed = false;
  d.need_restart = true;
  d.h0_hint = 0.0;
  d.start_tensions_valid = false;
  d.u.setConstant(std::numeric_limits<double>::quiet_NaN());
  if (!std::isfinite(t0)) {
    StepReport r;
    r.status = PlantStatus::kNonFiniteInput;
    r.t = t0;
    r.message = format("reset: t0 = %g is not finite", t0);
    return r;
  }
  d.t = t0;
  d.x = x0;
  const StateCheck c = check_state(x0, d.o.singular_margin_rad);
  if (c.status == StateStatus::kNonFinite)
    return d.fail(PlantStatus::kNonFiniteState, c.index,
                  "reset: x0[" + std::to_string(c.index) + "] (" + state_entry_name(c.index) +
                      format(") = %g is not finite", x0(c.index)));
  if (c.status != StateStatus::kOk)
    return d.fail(PlantStatus::kSingularConfiguration, c.index,
                  format("reset: %s = %.6g rad is within %.4g rad of +-90 deg: %s",
                         coordinate_name(c.index), x0(x_pos(c.index)), d.o.singular_margin_rad,
                         slungload::to_string(c.status)));
  d.initialised = true;
  StepReport r;
  r.t = t0;
  return r;
}

StepReport CvodePlant::advance(const VectorU& u, double dt) {
  Impl& d = *impl_;
  StepReport bad;
  bad.t = d.t;
  if (!std::isfinite(dt)) {
    bad.status = PlantStatus::kNonFiniteInput;
    bad.message = format("t = %.9g s: advance: dt = %g is not finite; nothing integrated", d.t, dt);
    return bad;
  }
  const int iu = first_non_finite(u);
  if (iu >= 0) {
    bad.status = PlantStatus::kNonFiniteInput;
    bad.index = iu;
    bad.message = format("t = %.9g s: advance: u[%d] (rotor %d of quadrotor %d) = %g is not "
                         "finite; nothing integrated",
                         d.t, iu, iu % kRotorsPerQuad + 1, iu / kRotorsPerQuad + 1, u(iu));
    return bad;
  }
  if (d.failed) {
    StepReport r = d.failure;
    r.message = "plant stopped by an earlier failure (call reset()): " + r.message;
    return r;
  }
  if (!d.initialised) {
    bad.status = PlantStatus::kInvalidArgument;
    bad.message = "advance() before a successful reset()";
    return bad;
  }
  const double tout = d.t + dt;
  if (!(dt > 0.0) || !(tout > d.t)) {
    bad.status = PlantStatus::kInvalidArgument;
    bad.message = format("t = %.9g s: advance: dt = %g must be > 0 (and resolvable at this t)",
                         d.t, dt);
    return bad;
  }

  void* m = d.mem.get();
  // Restart at an input change: xdot jumps, so the Nordsieck history (and, for Newton, the
  // Jacobian) of the previous interval does not describe the new one.
  const bool restart = d.need_restart || (u.array() != d.u.array()).any();
  d.u = u;
  d.last_error.clear();
  if (restart) {
    // An unchanged input continues a taut interval: only a new input can unload a rope at t.
    const StepReport start = d.check_tension_at_start();
    if (!start.ok()) return start;
  }
  int flag = 0;
  if (restart) {
    flag = CVodeReInit(m, d.t, d.y.get());
    if (flag < 0) return d.cvode_failure(flag, "CVodeReInit");
    ++d.totals.restarts;
    d.failures_at_restart = d.totals.error_test_failures + d.totals.nonlinear_conv_failures;
    d.seen_steps = d.seen_netf = d.seen_ncfn = d.seen_nje = 0;  // CVODE restarts its counters
    d.need_restart = false;
    if (d.o.first_step_hint) {
      flag = CVodeSetInitStep(m, std::min(d.h0_hint, dt));  // 0 = let CVODE estimate
      if (flag < 0) return d.cvode_failure(flag, "CVodeSetInitStep");
    }
  }
  flag = CVodeSetStopTime(m, tout);
  if (flag < 0) return d.cvode_failure(flag, "CVodeSetStopTime");

  sun::Real tret = d.t;
  flag = CVode(m, tout, d.y.get(), &tret, CV_NORMAL);
  const int stats_flag = d.accumulate_stats();
  d.t = tret;  // == tout on success (CVODE stops exactly at tstop); the root's time on a root
  if (flag < 0) return d.cvode_failure(flag, "CVode");
  if (stats_flag < 0) return d.cvode_failure(stats_flag, "CVodeGet* (statistics)");
  if (restart && d.o.first_step_hint) d.update_first_step_hint();
  if (flag == CV_ROOT_RETURN) return d.slack_at_root();
  return d.check_after_step();
}

double CvodePlant::time() const { return impl_->t; }
const VectorX& CvodePlant::state() const { return impl_->x; }
const Params& CvodePlant::params() const { return impl_->p; }
const PlantOptions& CvodePlant::options() const { return impl_->o; }
CvodePlant::Stats CvodePlant::stats() const { return impl_->totals; }

Eigen::Vector2d CvodePlant::tensions() const {
  const Impl& d = *impl_;
  if (!d.u.allFinite()) return Eigen::Vector2d::Constant(std::numeric_limits<double>::quiet_NaN());
  return d.tensions_at(d.t, d.x);
}

void CvodePlant::set_external_forces(const ExternalForceField* field) { impl_->field = field; }
const ExternalForceField* CvodePlant::external_forces() const { return impl_->field; }

}  // namespace slungload::sim
