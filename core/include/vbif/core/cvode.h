// Time integration of dx/dt = f(t, x) with SUNDIALS CVODE (variable-order,
// variable-step BDF or Adams-Moulton, Newton iteration with a dense direct
// linear solver), wrapped once here with RAII so that no other code sees
// N_Vector, SUNContext or void* user data.
//
// Outputs: the state at requested times (interpolated by CVODE's dense output,
// to the integration accuracy), optionally the state after every internal step,
// and the zero crossings of optional root functions g_k(t, x) with their
// direction. Numerical failure is reported as a status, never thrown; invalid
// input (non-finite x0, t_end < t0, bad tolerances) throws std::invalid_argument.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "vbif/core/model.h"

namespace vbif {

// The right-hand side f(t, x) -> *dxdt (already sized to x.size()). Returning
// kUndefined, or writing a non-finite value, is treated as a recoverable
// failure: CVODE retries with a smaller step and reports kRhsFailure if it
// cannot get past it.
using OdeRhs = std::function<EvalStatus(double t, const Eigen::VectorXd& x, Eigen::VectorXd* dxdt)>;
// The Jacobian df/dx -> *jac (already sized n x n).
using OdeJacobian = std::function<void(double t, const Eigen::VectorXd& x, Eigen::MatrixXd* jac)>;
// Root functions g(t, x) -> *g (already sized num_roots); zeros are located.
using OdeRootFunctions = std::function<void(double t, const Eigen::VectorXd& x, Eigen::VectorXd* g)>;

struct OdeProblem {
  OdeRhs rhs;                  // required
  OdeJacobian jacobian;        // optional; empty = CVODE's difference quotients
  int num_roots = 0;           // number of root functions (0 = none)
  OdeRootFunctions roots;      // required when num_roots > 0
};

enum class CvodeMethod {
  kBdf,    // backward differentiation formulas, orders 1-5: stiff problems
  kAdams,  // Adams-Moulton, orders 1-12: non-stiff problems
};

struct CvodeOptions {
  CvodeMethod method = CvodeMethod::kBdf;
  double rtol = 1e-8;                // relative tolerance [-], in (0, 1)
  double atol = 1e-10;               // absolute tolerance, every component, > 0
  Eigen::VectorXd atol_vector;       // per-component absolute tolerances; overrides atol if set
  long max_steps = 100000;           // internal steps allowed over the whole run, > 0
  double max_step = 0.0;             // largest step (units of t), 0 = unlimited
  double initial_step = 0.0;         // first step (units of t), 0 = CVODE's estimate
  int max_order = 0;                 // cap on the method order (BDF <= 5, Adams <= 12), 0 = the method's maximum
  // Steps between Newton-matrix setups and Jacobian evaluations; 0 = CVODE's
  // defaults (a setup every 20 steps, a Jacobian every 51). 1 suits problems
  // whose stiff eigenvalues change fast along the solution, where a stale
  // Newton matrix lets the iteration stop early.
  long jacobian_update_interval = 0;
  bool stability_limit_detection = false;  // BDF: CVODE's STALD, lowers the order when order >= 3 is unstable
  bool record_steps = false;         // keep (t, x) after every internal step (dense history)
  bool stop_at_root = true;          // end the run at the first root found, else log and go on

  // True if the options are usable; otherwise false with the offending field
  // named in *error (if given).
  bool IsValid(std::string* error = nullptr) const;
};

enum class CvodeStatus {
  kSuccess,              // reached t_end
  kRootFound,            // stopped at a root (stop_at_root)
  kMaxSteps,             // max_steps internal steps taken before t_end
  kTooMuchAccuracy,      // the tolerances cannot be met in double precision
  kErrorTestFailure,     // repeated local error test failures (e.g. a singularity)
  kConvergenceFailure,   // repeated Newton convergence failures
  kLinearSolverFailure,  // the dense factorisation failed
  kRhsFailure,           // f failed (kUndefined / non-finite) and could not be stepped past
  kRootFunctionFailure,  // a root function returned a non-finite value
  kStepTooSmall,         // t + h == t for 10 steps in a row: a singularity or the edge of f's domain
  kOtherFailure,         // any other CVODE error (see message)
};

// Short name of a status ("success", "max_steps", ...).
const char* ToString(CvodeStatus status);

// A zero of root function `index` at time t, crossed upwards (direction +1)
// or downwards (direction -1).
struct OdeRootEvent {
  double t = 0.0;
  Eigen::VectorXd x;
  int index = 0;
  int direction = 0;
};

struct CvodeResult {
  CvodeStatus status = CvodeStatus::kOtherFailure;
  std::string message;          // human-readable outcome, CVODE's message on failure
  double t = 0.0;               // time reached (t_end on success, the root time on kRootFound)
  Eigen::VectorXd x;            // state at t (always finite)
  std::vector<double> output_times;     // the requested times reached, in order
  std::vector<Eigen::VectorXd> outputs; // the state at each of them
  std::vector<double> step_times;       // with record_steps: t0 and every internal step
  std::vector<Eigen::VectorXd> step_states;
  std::vector<OdeRootEvent> roots;      // every root found, in time order
  long num_steps = 0;
  long num_rhs_evals = 0;
  long num_jac_evals = 0;
  long num_error_test_failures = 0;
  long num_nonlinear_failures = 0;

  bool ok() const { return status == CvodeStatus::kSuccess || status == CvodeStatus::kRootFound; }
};

// A reusable CVODE integrator: owns the SUNDIALS context, vectors, matrix,
// linear solver and CVODE memory, and re-initialises them (CVodeReInit) when
// called again with the same dimension and number of root functions, which
// makes repeated short integrations (the exact tire model) cheap. Not
// thread-safe: use one per thread.
class CvodeIntegrator {
 public:
  CvodeIntegrator();
  ~CvodeIntegrator();
  CvodeIntegrator(CvodeIntegrator&&) noexcept;
  CvodeIntegrator& operator=(CvodeIntegrator&&) noexcept;
  CvodeIntegrator(const CvodeIntegrator&) = delete;
  CvodeIntegrator& operator=(const CvodeIntegrator&) = delete;

  // Integrates from (t0, x0) to t_end >= t0, never evaluating f beyond t_end.
  // output_times must be non-decreasing and lie in [t0, t_end].
  // Throws std::invalid_argument on bad input; numerical failures are a status.
  CvodeResult Integrate(const OdeProblem& problem, double t0, const Eigen::VectorXd& x0,
                        double t_end, const std::vector<double>& output_times = {},
                        const CvodeOptions& options = {});

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// One-shot convenience: a fresh CvodeIntegrator.
CvodeResult IntegrateOde(const OdeProblem& problem, double t0, const Eigen::VectorXd& x0,
                         double t_end, const std::vector<double>& output_times = {},
                         const CvodeOptions& options = {});

}  // namespace vbif
