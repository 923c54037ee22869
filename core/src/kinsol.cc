#include "vbif/core/kinsol.h"
#include "scaling.h"

#include <kinsol/kinsol.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>

#include <cmath>
#include <exception>
#include <limits>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>

namespace vbif {
namespace {

using internal::Positive;
using internal::ResolveScale;
using internal::ScaledInfNorm;

// RAII owners of the SUNDIALS objects, destroyed in reverse order of creation
// (solver memory, linear solver, matrix, vectors, context).
struct ContextDeleter {
  void operator()(SUNContext ctx) const { SUNContext_Free(&ctx); }
};
struct VectorDeleter {
  void operator()(N_Vector v) const { N_VDestroy(v); }
};
struct MatrixDeleter {
  void operator()(SUNMatrix m) const { SUNMatDestroy(m); }
};
struct LinearSolverDeleter {
  void operator()(SUNLinearSolver ls) const { SUNLinSolFree(ls); }
};
struct KinsolDeleter {
  void operator()(void* mem) const { KINFree(&mem); }
};
using ContextPtr = std::unique_ptr<std::remove_pointer_t<SUNContext>, ContextDeleter>;
using VectorPtr = std::unique_ptr<std::remove_pointer_t<N_Vector>, VectorDeleter>;
using MatrixPtr = std::unique_ptr<std::remove_pointer_t<SUNMatrix>, MatrixDeleter>;
using LinearSolverPtr =
    std::unique_ptr<std::remove_pointer_t<SUNLinearSolver>, LinearSolverDeleter>;
using KinsolPtr = std::unique_ptr<void, KinsolDeleter>;

// What the C callbacks see through user_data.
struct CallbackData {
  const ResidualFn* residual = nullptr;
  Eigen::Index n = 0;
  Eigen::VectorXd x, f;
  Eigen::MatrixXd jac;
  std::exception_ptr error;  // first exception thrown by the residual
  std::string last_message;  // last KINSOL error/warning message
};

Eigen::Map<Eigen::VectorXd> Map(N_Vector v) {
  return Eigen::Map<Eigen::VectorXd>(N_VGetArrayPointer(v), N_VGetLength(v));
}

bool CheckedResidual(CallbackData* d, N_Vector u, Eigen::MatrixXd* jac) {
  d->x = Map(u);
  if (!(*d->residual)(d->x, &d->f, jac)) return false;
  if (d->f.size() != d->n) {
    std::ostringstream os;
    os << "residual f has size " << d->f.size() << ", expected " << d->n;
    throw std::invalid_argument(os.str());
  }
  if (jac && (jac->rows() != d->n || jac->cols() != d->n)) {
    std::ostringstream os;
    os << "residual Jacobian is " << jac->rows() << " x " << jac->cols() << ", expected " << d->n
       << " x " << d->n;
    throw std::invalid_argument(os.str());
  }
  return d->f.allFinite() && (!jac || jac->allFinite());
}

// KINSysFn: 0 ok, > 0 recoverable (undefined: KINSOL shortens the step),
// < 0 unrecoverable (an exception, rethrown after KINSol returns).
int SysFn(N_Vector u, N_Vector fval, void* user_data) {
  auto* d = static_cast<CallbackData*>(user_data);
  try {
    if (!CheckedResidual(d, u, nullptr)) return 1;
    Map(fval) = d->f;
    return 0;
  } catch (...) {
    if (!d->error) d->error = std::current_exception();
    return -1;
  }
}

// KINLsJacFn: dense column-major Jacobian into J.
int JacFn(N_Vector u, N_Vector /*fu*/, SUNMatrix jmat, void* user_data, N_Vector /*tmp1*/,
          N_Vector /*tmp2*/) {
  auto* d = static_cast<CallbackData*>(user_data);
  try {
    if (!CheckedResidual(d, u, &d->jac)) return 1;
    Eigen::Map<Eigen::MatrixXd>(SM_DATA_D(jmat), d->n, d->n) = d->jac;
    return 0;
  } catch (...) {
    if (!d->error) d->error = std::current_exception();
    return -1;
  }
}

void ErrHandler(int /*error_code*/, const char* module, const char* function, char* msg,
                void* eh_data) {
  auto* d = static_cast<CallbackData*>(eh_data);
  d->last_message = std::string(module ? module : "") + "/" + (function ? function : "") + ": " +
                    (msg ? msg : "");
}

// KINGetReturnFlagName in 6.4 misses some flags ("NONE"), so name them here.
std::string FlagName(int flag) {
  switch (flag) {
    case KIN_SUCCESS:
      return "KIN_SUCCESS";
    case KIN_INITIAL_GUESS_OK:
      return "KIN_INITIAL_GUESS_OK";
    case KIN_STEP_LT_STPTOL:
      return "KIN_STEP_LT_STPTOL";
    case KIN_WARNING:
      return "KIN_WARNING";
    case KIN_MEM_NULL:
      return "KIN_MEM_NULL";
    case KIN_ILL_INPUT:
      return "KIN_ILL_INPUT";
    case KIN_NO_MALLOC:
      return "KIN_NO_MALLOC";
    case KIN_MEM_FAIL:
      return "KIN_MEM_FAIL";
    case KIN_LINESEARCH_NONCONV:
      return "KIN_LINESEARCH_NONCONV";
    case KIN_MAXITER_REACHED:
      return "KIN_MAXITER_REACHED";
    case KIN_MXNEWT_5X_EXCEEDED:
      return "KIN_MXNEWT_5X_EXCEEDED";
    case KIN_LINESEARCH_BCFAIL:
      return "KIN_LINESEARCH_BCFAIL";
    case KIN_LINSOLV_NO_RECOVERY:
      return "KIN_LINSOLV_NO_RECOVERY";
    case KIN_LINIT_FAIL:
      return "KIN_LINIT_FAIL";
    case KIN_LSETUP_FAIL:
      return "KIN_LSETUP_FAIL";
    case KIN_LSOLVE_FAIL:
      return "KIN_LSOLVE_FAIL";
    case KIN_SYSFUNC_FAIL:
      return "KIN_SYSFUNC_FAIL";
    case KIN_FIRST_SYSFUNC_ERR:
      return "KIN_FIRST_SYSFUNC_ERR";
    case KIN_REPTD_SYSFUNC_ERR:
      return "KIN_REPTD_SYSFUNC_ERR";
    case KIN_VECTOROP_ERR:
      return "KIN_VECTOROP_ERR";
    case KIN_CONTEXT_ERR:
      return "KIN_CONTEXT_ERR";
  }
  return "KIN flag " + std::to_string(flag);
}

void Check(int flag, const char* call) {
  if (flag != 0) {
    // Only misuse (bad sizes, memory) fails here; the inputs were validated.
    throw std::runtime_error(std::string("SolveKinsol: ") + call + " failed with flag " +
                             std::to_string(flag));
  }
}



}  // namespace

bool KinsolOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& msg) {
    if (error) *error = "KinsolOptions." + msg;
    return false;
  };
  if (max_iterations < 1) return fail("max_iterations must be >= 1");
  if (!Positive(fnorm_tol)) return fail("fnorm_tol must be finite and > 0");
  if (!Positive(scaled_step_tol)) return fail("scaled_step_tol must be finite and > 0");
  if (!(std::isfinite(step_residual_tol) && step_residual_tol >= 0.0))
    return fail("step_residual_tol must be finite and >= 0");
  if (max_setup_calls < 1) return fail("max_setup_calls must be >= 1");
  if (!(std::isfinite(max_newton_step) && max_newton_step >= 0.0))
    return fail("max_newton_step must be finite and >= 0");
  for (Eigen::Index i = 0; i < x_scale.size(); ++i)
    if (!Positive(x_scale[i]))
      return fail("x_scale[" + std::to_string(i) + "] must be finite and > 0");
  for (Eigen::Index i = 0; i < f_scale.size(); ++i)
    if (!Positive(f_scale[i]))
      return fail("f_scale[" + std::to_string(i) + "] must be finite and > 0");
  if (print_level < 0 || print_level > 3) return fail("print_level must be in 0..3");
  return true;
}

NewtonResult SolveKinsol(const ResidualFn& residual, Eigen::VectorXd x0,
                         const KinsolOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw std::invalid_argument(error);
  if (!residual) throw std::invalid_argument("SolveKinsol: residual is empty");
  const Eigen::Index n = x0.size();
  if (n == 0) throw std::invalid_argument("SolveKinsol: x0 is empty");
  const Eigen::VectorXd xs = ResolveScale(options.x_scale, n, "KinsolOptions.x_scale");
  const Eigen::VectorXd fs = ResolveScale(options.f_scale, n, "KinsolOptions.f_scale");

  CallbackData data;
  data.residual = &residual;
  data.n = n;
  data.x.resize(n);
  data.f.resize(n);
  data.jac.resize(n, n);

  SUNContext raw_ctx = nullptr;
  Check(SUNContext_Create(nullptr, &raw_ctx), "SUNContext_Create");
  ContextPtr ctx(raw_ctx);
  VectorPtr u(N_VNew_Serial(n, ctx.get()));
  VectorPtr u_scale(N_VNew_Serial(n, ctx.get()));
  VectorPtr f_scale(N_VNew_Serial(n, ctx.get()));
  MatrixPtr jmat(SUNDenseMatrix(n, n, ctx.get()));
  if (!u || !u_scale || !f_scale || !jmat) throw std::bad_alloc();
  LinearSolverPtr ls(SUNLinSol_Dense(u.get(), jmat.get(), ctx.get()));
  KinsolPtr mem(KINCreate(ctx.get()));
  if (!ls || !mem) throw std::bad_alloc();

  Map(u.get()) = x0;
  Map(u_scale.get()) = xs.cwiseInverse();
  Map(f_scale.get()) = fs.cwiseInverse();

  void* m = mem.get();
  Check(KINSetErrHandlerFn(m, ErrHandler, &data), "KINSetErrHandlerFn");
  Check(KINInit(m, SysFn, u.get()), "KINInit");
  Check(KINSetUserData(m, &data), "KINSetUserData");
  Check(KINSetLinearSolver(m, ls.get(), jmat.get()), "KINSetLinearSolver");
  Check(KINSetJacFn(m, JacFn), "KINSetJacFn");
  Check(KINSetNumMaxIters(m, options.max_iterations), "KINSetNumMaxIters");
  Check(KINSetFuncNormTol(m, options.fnorm_tol), "KINSetFuncNormTol");
  Check(KINSetScaledStepTol(m, options.scaled_step_tol), "KINSetScaledStepTol");
  Check(KINSetMaxSetupCalls(m, options.max_setup_calls), "KINSetMaxSetupCalls");
  if (options.max_newton_step > 0.0)
    Check(KINSetMaxNewtonStep(m, options.max_newton_step), "KINSetMaxNewtonStep");
  Check(KINSetPrintLevel(m, options.print_level), "KINSetPrintLevel");

  const int flag = KINSol(m, u.get(), options.line_search ? KIN_LINESEARCH : KIN_NONE,
                          u_scale.get(), f_scale.get());
  if (data.error) std::rethrow_exception(data.error);

  NewtonResult r;
  long nni = 0, nfe = 0, nje = 0, nbt = 0;
  KINGetNumNonlinSolvIters(m, &nni);
  KINGetNumFuncEvals(m, &nfe);
  KINGetNumJacEvals(m, &nje);
  KINGetNumBacktrackOps(m, &nbt);
  r.iterations = static_cast<int>(nni);
  r.function_evaluations = static_cast<int>(nfe);
  r.jacobian_evaluations = static_cast<int>(nje);
  r.backtracks = static_cast<int>(nbt);
  r.x = Map(u.get());

  // The residual at the returned point, in the vbif norm.
  Eigen::VectorXd f(n);
  ++r.function_evaluations;
  const bool defined = residual(r.x, &f, nullptr) && f.size() == n && f.allFinite();
  r.residual_norm =
      defined ? (f.array().abs() / fs.array()).maxCoeff() : std::numeric_limits<double>::infinity();
  r.residual_history.push_back(r.residual_norm);

  switch (flag) {
    case KIN_SUCCESS:
    case KIN_INITIAL_GUESS_OK:
      r.status = NewtonStatus::kConverged;
      break;
    case KIN_STEP_LT_STPTOL:
      r.status = defined && r.residual_norm <= options.step_residual_tol ? NewtonStatus::kConverged
                                                                         : NewtonStatus::kDiverged;
      break;
    case KIN_MAXITER_REACHED:
      r.status = NewtonStatus::kMaxIterations;
      break;
    case KIN_LINESEARCH_NONCONV:
    case KIN_LINESEARCH_BCFAIL:
    case KIN_MXNEWT_5X_EXCEEDED:
      r.status = NewtonStatus::kDiverged;
      break;
    case KIN_LINSOLV_NO_RECOVERY:
    case KIN_LSETUP_FAIL:
    case KIN_LSOLVE_FAIL:
      r.status = NewtonStatus::kSingularJacobian;
      break;
    case KIN_SYSFUNC_FAIL:
    case KIN_FIRST_SYSFUNC_ERR:
    case KIN_REPTD_SYSFUNC_ERR:
      r.status = NewtonStatus::kUndefined;
      break;
    default:
      r.status = NewtonStatus::kSolverError;
      break;
  }
  if (r.status == NewtonStatus::kConverged && !defined) r.status = NewtonStatus::kUndefined;
  r.message = FlagName(flag);
  if (!data.last_message.empty() && r.status != NewtonStatus::kConverged)
    r.message += " (" + data.last_message + ")";
  return r;
}

}  // namespace vbif
