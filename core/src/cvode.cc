#include "vbif/core/cvode.h"

#include <cvode/cvode.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>

#include <algorithm>
#include <cmath>
#include <exception>
#include <limits>
#include <stdexcept>
#include <utility>

namespace vbif {
namespace {

// What the C callbacks need; reached through CVODE's user-data pointer.
struct CallbackData {
  const OdeProblem* problem = nullptr;
  Eigen::VectorXd x, f, g;
  Eigen::MatrixXd jac;
  std::exception_ptr exception;
  std::string last_error;
};

Eigen::Map<Eigen::VectorXd> View(N_Vector v) {
  return Eigen::Map<Eigen::VectorXd>(N_VGetArrayPointer(v), N_VGetLength(v));
}

int RhsTrampoline(sunrealtype t, N_Vector y, N_Vector ydot, void* user_data) {
  auto* d = static_cast<CallbackData*>(user_data);
  try {
    d->x = View(y);
    const EvalStatus s = d->problem->rhs(t, d->x, &d->f);
    if (s != EvalStatus::kOk || d->f.size() != d->x.size() || !d->f.allFinite()) return 1;
    View(ydot) = d->f;
    return 0;
  } catch (...) {
    d->exception = std::current_exception();
    return -1;
  }
}

int JacTrampoline(sunrealtype t, N_Vector y, N_Vector /*fy*/, SUNMatrix jac, void* user_data,
                  N_Vector /*tmp1*/, N_Vector /*tmp2*/, N_Vector /*tmp3*/) {
  auto* d = static_cast<CallbackData*>(user_data);
  try {
    const Eigen::Index n = N_VGetLength(y);
    d->x = View(y);
    d->problem->jacobian(t, d->x, &d->jac);
    if (d->jac.rows() != n || d->jac.cols() != n || !d->jac.allFinite()) return 1;
    // SUNDenseMatrix storage is column-major, as Eigen's default.
    Eigen::Map<Eigen::MatrixXd>(SUNDenseMatrix_Data(jac), n, n) = d->jac;
    return 0;
  } catch (...) {
    d->exception = std::current_exception();
    return -1;
  }
}

int RootTrampoline(sunrealtype t, N_Vector y, sunrealtype* gout, void* user_data) {
  auto* d = static_cast<CallbackData*>(user_data);
  try {
    d->x = View(y);
    d->problem->roots(t, d->x, &d->g);
    if (d->g.size() != d->problem->num_roots || !d->g.allFinite()) return -1;
    std::copy(d->g.data(), d->g.data() + d->g.size(), gout);
    return 0;
  } catch (...) {
    d->exception = std::current_exception();
    return -1;
  }
}

// CVODE reports through this instead of printing to stderr.
void ErrorHandler(int error_code, const char* /*module*/, const char* function, char* msg,
                  void* user_data) {
  if (error_code == CV_WARNING) return;
  auto* d = static_cast<CallbackData*>(user_data);
  d->last_error = std::string(function ? function : "CVODE") + ": " + (msg ? msg : "");
}

CvodeStatus StatusFromFlag(int flag) {
  switch (flag) {
    case CV_TOO_MUCH_WORK: return CvodeStatus::kMaxSteps;
    case CV_TOO_MUCH_ACC: return CvodeStatus::kTooMuchAccuracy;
    case CV_ERR_FAILURE: return CvodeStatus::kErrorTestFailure;
    case CV_CONV_FAILURE:
    case CV_NLS_FAIL:
    case CV_NLS_SETUP_FAIL: return CvodeStatus::kConvergenceFailure;
    case CV_LINIT_FAIL:
    case CV_LSETUP_FAIL:
    case CV_LSOLVE_FAIL: return CvodeStatus::kLinearSolverFailure;
    case CV_RHSFUNC_FAIL:
    case CV_FIRST_RHSFUNC_ERR:
    case CV_REPTD_RHSFUNC_ERR:
    case CV_UNREC_RHSFUNC_ERR: return CvodeStatus::kRhsFailure;
    case CV_RTFUNC_FAIL: return CvodeStatus::kRootFunctionFailure;
    default: return CvodeStatus::kOtherFailure;
  }
}

void Check(int flag, const char* what) {
  if (flag < 0) throw std::runtime_error(std::string("CVODE setup failed in ") + what);
}

}  // namespace

const char* ToString(CvodeStatus status) {
  switch (status) {
    case CvodeStatus::kSuccess: return "success";
    case CvodeStatus::kRootFound: return "root_found";
    case CvodeStatus::kMaxSteps: return "max_steps";
    case CvodeStatus::kTooMuchAccuracy: return "too_much_accuracy";
    case CvodeStatus::kErrorTestFailure: return "error_test_failure";
    case CvodeStatus::kConvergenceFailure: return "convergence_failure";
    case CvodeStatus::kLinearSolverFailure: return "linear_solver_failure";
    case CvodeStatus::kRhsFailure: return "rhs_failure";
    case CvodeStatus::kRootFunctionFailure: return "root_function_failure";
    case CvodeStatus::kStepTooSmall: return "step_too_small";
    case CvodeStatus::kOtherFailure: return "other_failure";
  }
  return "unknown";
}

bool CvodeOptions::IsValid(std::string* error) const {
  auto fail = [error](const std::string& msg) {
    if (error) *error = msg;
    return false;
  };
  if (!(std::isfinite(rtol) && rtol > 0.0 && rtol < 1.0)) return fail("rtol must be in (0, 1)");
  if (!(std::isfinite(atol) && atol > 0.0)) return fail("atol must be finite and > 0");
  if (atol_vector.size() > 0 && !(atol_vector.allFinite() && (atol_vector.array() > 0.0).all()))
    return fail("atol_vector entries must be finite and > 0");
  if (max_steps <= 0) return fail("max_steps must be > 0");
  if (jacobian_update_interval < 0) return fail("jacobian_update_interval must be >= 0");
  if (!(std::isfinite(max_step) && max_step >= 0.0)) return fail("max_step must be finite and >= 0");
  if (!(std::isfinite(initial_step) && initial_step >= 0.0))
    return fail("initial_step must be finite and >= 0");
  if (max_order < 0 || max_order > (method == CvodeMethod::kBdf ? 5 : 12))
    return fail("max_order must be 0 or in [1, 5] (BDF) / [1, 12] (Adams)");
  return true;
}

struct CvodeIntegrator::Impl {
  SUNContext ctx = nullptr;
  N_Vector y = nullptr;
  N_Vector tmp = nullptr;
  N_Vector abstol = nullptr;
  SUNMatrix mat = nullptr;
  SUNLinearSolver ls = nullptr;
  void* mem = nullptr;
  sunindextype n = -1;
  CvodeMethod method = CvodeMethod::kBdf;
  CallbackData data;

  Impl() { Check(SUNContext_Create(nullptr, &ctx), "SUNContext_Create"); }
  ~Impl() {
    FreeSolver();
    if (ctx) SUNContext_Free(&ctx);
  }
  Impl(const Impl&) = delete;
  Impl& operator=(const Impl&) = delete;

  void FreeSolver() {
    if (mem) CVodeFree(&mem);
    if (ls) SUNLinSolFree(ls);
    if (mat) SUNMatDestroy(mat);
    if (abstol) N_VDestroy(abstol);
    if (tmp) N_VDestroy(tmp);
    if (y) N_VDestroy(y);
    mem = nullptr;
    ls = nullptr;
    mat = nullptr;
    abstol = tmp = y = nullptr;
    n = -1;
  }

  // Creates the solver for dimension `dim` and method, or re-initialises the
  // existing one, at (t0, x0).
  void Setup(sunindextype dim, CvodeMethod m, double t0, const Eigen::VectorXd& x0) {
    if (mem && dim == n && m == method) {
      View(y) = x0;
      Check(CVodeReInit(mem, t0, y), "CVodeReInit");
      return;
    }
    FreeSolver();
    y = N_VNew_Serial(dim, ctx);
    tmp = N_VNew_Serial(dim, ctx);
    abstol = N_VNew_Serial(dim, ctx);
    if (!y || !tmp || !abstol) throw std::runtime_error("CVODE: cannot allocate vectors");
    View(y) = x0;
    mem = CVodeCreate(m == CvodeMethod::kBdf ? CV_BDF : CV_ADAMS, ctx);
    if (!mem) throw std::runtime_error("CVODE: CVodeCreate failed");
    Check(CVodeSetErrHandlerFn(mem, ErrorHandler, &data), "CVodeSetErrHandlerFn");
    Check(CVodeInit(mem, RhsTrampoline, t0, y), "CVodeInit");
    mat = SUNDenseMatrix(dim, dim, ctx);
    ls = SUNLinSol_Dense(y, mat, ctx);
    if (!mat || !ls) throw std::runtime_error("CVODE: cannot allocate the dense solver");
    Check(CVodeSetLinearSolver(mem, ls, mat), "CVodeSetLinearSolver");
    n = dim;
    method = m;
  }

  void Stats(CvodeResult* r) const {
    long v = 0;
    if (CVodeGetNumSteps(mem, &v) >= 0) r->num_steps = v;
    if (CVodeGetNumRhsEvals(mem, &v) >= 0) r->num_rhs_evals = v;
    if (CVodeGetNumJacEvals(mem, &v) >= 0) r->num_jac_evals = v;
    if (CVodeGetNumErrTestFails(mem, &v) >= 0) r->num_error_test_failures = v;
    if (CVodeGetNumNonlinSolvConvFails(mem, &v) >= 0) r->num_nonlinear_failures = v;
  }
};

CvodeIntegrator::CvodeIntegrator() : impl_(std::make_unique<Impl>()) {}
CvodeIntegrator::~CvodeIntegrator() = default;
CvodeIntegrator::CvodeIntegrator(CvodeIntegrator&&) noexcept = default;
CvodeIntegrator& CvodeIntegrator::operator=(CvodeIntegrator&&) noexcept = default;

CvodeResult CvodeIntegrator::Integrate(const OdeProblem& problem, double t0,
                                       const Eigen::VectorXd& x0, double t_end,
                                       const std::vector<double>& output_times,
                                       const CvodeOptions& options) {
  // Input checks: these are caller errors, not numerical outcomes.
  std::string err;
  if (!options.IsValid(&err)) throw std::invalid_argument("CvodeOptions: " + err);
  if (!problem.rhs) throw std::invalid_argument("OdeProblem: rhs is empty");
  if (problem.num_roots < 0) throw std::invalid_argument("OdeProblem: num_roots < 0");
  if (problem.num_roots > 0 && !problem.roots)
    throw std::invalid_argument("OdeProblem: num_roots > 0 but roots is empty");
  if (x0.size() == 0) throw std::invalid_argument("IntegrateOde: x0 is empty");
  if (!x0.allFinite()) throw std::invalid_argument("IntegrateOde: x0 is not finite");
  if (!std::isfinite(t0) || !std::isfinite(t_end))
    throw std::invalid_argument("IntegrateOde: t0 and t_end must be finite");
  if (t_end < t0) throw std::invalid_argument("IntegrateOde: t_end < t0");
  if (options.atol_vector.size() > 0 && options.atol_vector.size() != x0.size())
    throw std::invalid_argument("CvodeOptions: atol_vector size differs from x0 size");
  for (std::size_t i = 0; i < output_times.size(); ++i) {
    const double to = output_times[i];
    if (!std::isfinite(to) || to < t0 || to > t_end)
      throw std::invalid_argument("IntegrateOde: output_times must lie in [t0, t_end]");
    if (i > 0 && to < output_times[i - 1])
      throw std::invalid_argument("IntegrateOde: output_times must be non-decreasing");
  }

  const Eigen::Index dim = x0.size();
  CvodeResult res;
  res.t = t0;
  res.x = x0;
  std::size_t next_out = 0;
  auto emit_until = [&](double t_reached, auto&& state_at) {
    while (next_out < output_times.size() && output_times[next_out] <= t_reached) {
      res.output_times.push_back(output_times[next_out]);
      res.outputs.push_back(state_at(output_times[next_out]));
      ++next_out;
    }
  };
  if (options.record_steps) {
    res.step_times.push_back(t0);
    res.step_states.push_back(x0);
  }
  emit_until(t0, [&](double) { return Eigen::VectorXd(x0); });

  // An interval CVODE cannot resolve (CV_TOO_CLOSE): one explicit Euler step
  // is exact to the precision the interval allows.
  const double span_floor =
      4.0 * std::numeric_limits<double>::epsilon() * std::max({1.0, std::abs(t0), std::abs(t_end)});
  if (t_end - t0 <= span_floor) {
    if (t_end > t0) {
      Eigen::VectorXd f(dim);
      const EvalStatus s = problem.rhs(t0, x0, &f);
      if (s != EvalStatus::kOk || !f.allFinite()) {
        res.status = CvodeStatus::kRhsFailure;
        res.message = "the right-hand side failed at t0";
        return res;
      }
      res.x = x0 + (t_end - t0) * f;
      res.t = t_end;
    }
    emit_until(t_end, [&](double) { return Eigen::VectorXd(res.x); });
    res.status = CvodeStatus::kSuccess;
    res.message = "reached t_end";
    return res;
  }

  Impl& im = *impl_;
  im.data.problem = &problem;
  im.data.x.resize(dim);
  im.data.f.resize(dim);
  im.data.g.resize(problem.num_roots);
  im.data.jac.resize(dim, dim);
  im.data.exception = nullptr;
  im.data.last_error.clear();
  im.Setup(dim, options.method, t0, x0);

  void* mem = im.mem;
  Check(CVodeSetUserData(mem, &im.data), "CVodeSetUserData");
  if (options.atol_vector.size() > 0) {
    View(im.abstol) = options.atol_vector;
    Check(CVodeSVtolerances(mem, options.rtol, im.abstol), "CVodeSVtolerances");
  } else {
    Check(CVodeSStolerances(mem, options.rtol, options.atol), "CVodeSStolerances");
  }
  Check(CVodeSetJacFn(mem, problem.jacobian ? JacTrampoline : nullptr), "CVodeSetJacFn");
  Check(CVodeSetMaxNumSteps(mem, options.max_steps), "CVodeSetMaxNumSteps");
  Check(CVodeSetMaxStep(mem, options.max_step), "CVodeSetMaxStep");
  Check(CVodeSetInitStep(mem, options.initial_step), "CVodeSetInitStep");
  Check(CVodeSetMaxOrd(mem, options.max_order > 0 ? options.max_order
                                                  : (options.method == CvodeMethod::kBdf ? 5 : 12)),
        "CVodeSetMaxOrd");
  Check(CVodeSetLSetupFrequency(mem, options.jacobian_update_interval), "CVodeSetLSetupFrequency");
  Check(CVodeSetJacEvalFrequency(mem, options.jacobian_update_interval), "CVodeSetJacEvalFrequency");
  if (options.method == CvodeMethod::kBdf)
    Check(CVodeSetStabLimDet(mem, options.stability_limit_detection ? SUNTRUE : SUNFALSE),
          "CVodeSetStabLimDet");
  Check(CVodeSetMaxHnilWarns(mem, -1), "CVodeSetMaxHnilWarns");
  Check(CVodeSetStopTime(mem, t_end), "CVodeSetStopTime");
  Check(CVodeRootInit(mem, problem.num_roots, problem.num_roots > 0 ? RootTrampoline : nullptr),
        "CVodeRootInit");
  if (problem.num_roots > 0) Check(CVodeSetNoInactiveRootWarn(mem), "CVodeSetNoInactiveRootWarn");

  auto interpolate = [&](double t) -> Eigen::VectorXd {
    if (CVodeGetDky(mem, t, 0, im.tmp) < 0) return View(im.y);  // cannot happen inside the step
    return View(im.tmp);
  };
  std::vector<int> root_info(static_cast<std::size_t>(std::max(problem.num_roots, 1)));

  res.status = CvodeStatus::kOtherFailure;
  constexpr int kMaxStagnantSteps = 10;
  int stagnant = 0;
  while (true) {
    sunrealtype tret = res.t;
    const int flag = CVode(mem, t_end, im.y, &tret, CV_ONE_STEP);
    if (im.data.exception) std::rethrow_exception(im.data.exception);
    if (flag < 0) {
      res.status = StatusFromFlag(flag);
      res.message = std::string(ToString(res.status)) + " at t = " + std::to_string(res.t) +
                    (im.data.last_error.empty() ? "" : " (" + im.data.last_error + ")");
      break;
    }
    emit_until(tret, interpolate);
    res.t = tret;
    res.x = View(im.y);
    if (flag == CV_ROOT_RETURN) {
      Check(CVodeGetRootInfo(mem, root_info.data()), "CVodeGetRootInfo");
      for (int i = 0; i < problem.num_roots; ++i) {
        if (root_info[static_cast<std::size_t>(i)] == 0) continue;
        res.roots.push_back({tret, res.x, i, root_info[static_cast<std::size_t>(i)] > 0 ? 1 : -1});
      }
      if (options.stop_at_root) {
        res.status = CvodeStatus::kRootFound;
        res.message = "stopped at a root at t = " + std::to_string(tret);
        break;
      }
      continue;
    }
    if (options.record_steps) {
      res.step_times.push_back(tret);
      res.step_states.push_back(res.x);
    }
    if (flag == CV_TSTOP_RETURN || tret >= t_end) {
      res.status = CvodeStatus::kSuccess;
      res.message = "reached t_end";
      emit_until(t_end, [&](double) { return Eigen::VectorXd(res.x); });
      break;
    }
    sunrealtype h_last = 0.0;
    CVodeGetLastStep(mem, &h_last);
    stagnant = (tret + h_last == tret) ? stagnant + 1 : 0;
    if (stagnant >= kMaxStagnantSteps) {
      res.status = CvodeStatus::kStepTooSmall;
      res.message = "step size below the resolution of t at t = " + std::to_string(tret) +
                    (im.data.last_error.empty() ? "" : " (" + im.data.last_error + ")");
      break;
    }
    long nst = 0;
    CVodeGetNumSteps(mem, &nst);
    if (nst >= options.max_steps) {
      res.status = CvodeStatus::kMaxSteps;
      res.message = "max_steps (" + std::to_string(options.max_steps) +
                    ") reached at t = " + std::to_string(tret);
      break;
    }
  }
  im.Stats(&res);
  im.data.problem = nullptr;
  return res;
}

CvodeResult IntegrateOde(const OdeProblem& problem, double t0, const Eigen::VectorXd& x0,
                         double t_end, const std::vector<double>& output_times,
                         const CvodeOptions& options) {
  CvodeIntegrator integrator;
  return integrator.Integrate(problem, t0, x0, t_end, output_times, options);
}

}  // namespace vbif
