// Newton solvers for square nonlinear systems F(x) = 0 and for the bordered
// (pseudo-arclength) systems of continuation correctors:
//
//   SolveNewton:          damped Newton, dense LU, backtracking on ||F||.
//   SolveBordered:        [A B; C^T D][X; Y] = [F; G] by block elimination,
//                         falling back to one LU of the whole matrix when A is
//                         nearly singular (folds, branch points).
//   SolveBorderedNewton:  F(u) = 0 (n equations, u = (x, lambda) in R^{n+1})
//                         plus the plane t^T (u - u_pred) = 0.
//
// Scaling convention (shared with SolveKinsol): x_scale and f_scale are the
// typical magnitudes of the components, and every norm divides by them:
// ||dx|| = max_i |dx_i| / x_scale_i, ||F|| = max_i |F_i| / f_scale_i.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <string>
#include <vector>

namespace vbif {

// The residual of a nonlinear system at x: writes F(x) into *f (resized by the
// callee if needed) and, when jac is not null, the Jacobian dF/dx into *jac.
// For square systems F: R^n -> R^n and *jac is n x n; for SolveBorderedNewton
// F: R^{n+1} -> R^n and *jac is n x (n+1). Returns false where F is undefined
// (the solvers then backtrack or report NewtonStatus::kUndefined); it must not
// return non-finite values (they are treated as undefined).
using ResidualFn =
    std::function<bool(const Eigen::VectorXd& x, Eigen::VectorXd* f, Eigen::MatrixXd* jac)>;

enum class NewtonStatus {
  kConverged,         // residual (or step) tolerance met
  kMaxIterations,     // max_iterations reached without convergence
  kSingularJacobian,  // the (scaled) Jacobian is numerically singular
  kUndefined,         // F undefined at x0, or at every trial point of a line search
  kDiverged,          // line search failed to reduce ||F||, or the iterate ran away
  kSolverError,       // the underlying library failed (memory, bad input to KINSOL)
};

// Short name of a status ("converged", "max_iterations", ...).
const char* ToString(NewtonStatus status);

struct NewtonOptions {
  // Maximum number of Newton iterations (Jacobian factorisations).
  int max_iterations = 50;
  // Converged when ||F||_scaled,inf <= residual_abs_tol + residual_rel_tol * ||F(x0)||.
  double residual_abs_tol = 1e-10;
  // Relative part of the residual test (0 disables it).
  double residual_rel_tol = 0.0;
  // Also converged when a full (undamped) step has ||dx||_scaled,inf <=
  // step_abs_tol + step_rel_tol * ||x||_scaled,inf and ||F|| <= step_residual_tol.
  double step_abs_tol = 1e-14;
  // Relative part of the step test.
  double step_rel_tol = 1e-14;
  // Largest residual accepted together with a converged step (guards against
  // stalling at a non-root where the step happens to be small).
  double step_residual_tol = 1e-6;
  // Typical magnitude of each unknown (empty: all ones). Size n (n+1 bordered).
  Eigen::VectorXd x_scale;
  // Typical magnitude of each residual component (empty: all ones).
  Eigen::VectorXd f_scale;
  // Backtracking: smallest step fraction tried before giving up.
  double min_damping = 1e-6;
  // Backtracking: Armijo sufficient-decrease constant on 0.5 ||F||_2^2.
  double armijo = 1e-4;
  // Non-monotone line search (Grippo-Lampariello-Lucidi): a trial point is
  // compared with the largest merit of the last nonmonotone_window iterates.
  // 1 = monotone (each step must reduce ||F||), the safe choice for
  // continuation correctors; 5-10 lets standalone solves cross curved valleys
  // where a good Newton step first increases ||F||.
  int nonmonotone_window = 1;
  // Largest scaled step length allowed in one iteration (inf-norm; the step is
  // shortened, not rejected). Infinity: unlimited.
  double max_step = 1e300;
  // The Jacobian counts as singular when the reciprocal condition estimate of
  // the scaled Jacobian is below this.
  double singular_rcond = 1e-14;
  // Diverged when ||x||_scaled,inf exceeds this.
  double divergence_limit = 1e12;

  // True if every field is usable; otherwise false and *error names the field.
  bool IsValid(std::string* error) const;
};

struct NewtonResult {
  NewtonStatus status = NewtonStatus::kMaxIterations;
  std::string message;
  // The last accepted iterate (x0 if no step was accepted).
  Eigen::VectorXd x;
  // ||F(x)||_scaled,inf at the returned x; +infinity if F is undefined there.
  double residual_norm = 0.0;
  // Scaled inf-norm of the last accepted step.
  double step_norm = 0.0;
  // Newton iterations (accepted or attempted steps).
  int iterations = 0;
  // Residual evaluations, including line-search trial points.
  int function_evaluations = 0;
  // Jacobian evaluations (each also returns the residual).
  int jacobian_evaluations = 0;
  // Line-search step reductions over the whole solve.
  int backtracks = 0;
  // ||F||_scaled,inf after each accepted iterate, starting with x0.
  std::vector<double> residual_history;

  bool converged() const { return status == NewtonStatus::kConverged; }
};

// Damped Newton for a square system F(x) = 0 (F: R^n -> R^n). Each iteration
// factors the scaled Jacobian with partial-pivoting LU (singularity from its
// condition estimate), takes the Newton step, and backtracks (quadratic/cubic
// model, at least halving) until 0.5||F||^2 decreases sufficiently (relative
// to the last nonmonotone_window iterates); a trial
// point where F is undefined halves the step. The Jacobian is requested at
// every trial point, since AD residuals compute both at once.
// Throws std::invalid_argument on invalid options or mismatched sizes.
NewtonResult SolveNewton(const ResidualFn& residual, Eigen::VectorXd x0,
                         const NewtonOptions& options = {});

struct BorderedSolveOptions {
  // Block elimination is used only if the reciprocal condition estimates of A
  // and of the Schur complement D - C^T A^{-1} B (relative to the terms it is
  // formed from) are at least this; otherwise the whole matrix is factored by
  // partial-pivoting LU, which stays accurate near folds where A is singular
  // but the bordered matrix is not.
  double block_rcond = 1e-6;
  // The whole matrix counts as singular below this reciprocal condition estimate.
  double singular_rcond = 1e-14;

  bool IsValid(std::string* error) const;
};

struct BorderedSolution {
  // False if the bordered matrix is numerically singular (x, y then empty).
  bool ok = false;
  // True if the fallback (one LU of the whole (n+k) x (n+k) matrix) was used.
  bool used_full_lu = false;
  // Reciprocal condition estimate of the last matrix factored.
  double rcond = 0.0;
  Eigen::MatrixXd x;  // n x m
  Eigen::MatrixXd y;  // k x m
};

// Solves [A B; C^T D][X; Y] = [F; G] with A n x n, B and C n x k, D k x k,
// F n x m, G k x m. Throws std::invalid_argument naming a mismatched argument.
BorderedSolution SolveBordered(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b,
                               const Eigen::MatrixXd& c, const Eigen::MatrixXd& d,
                               const Eigen::MatrixXd& f, const Eigen::MatrixXd& g,
                               const BorderedSolveOptions& options = {});

struct BorderedVectorSolution {
  bool ok = false;
  bool used_full_lu = false;
  double rcond = 0.0;
  Eigen::VectorXd x;
  double y = 0.0;
};

// The k = m = 1 case: [A b; c^T d][x; y] = [f; g].
BorderedVectorSolution SolveBordered(const Eigen::MatrixXd& a, const Eigen::VectorXd& b,
                                     const Eigen::VectorXd& c, double d, const Eigen::VectorXd& f,
                                     double g, const BorderedSolveOptions& options = {});

// Pseudo-arclength corrector: solves F(u) = 0, t^T (u - u_pred) = 0 for
// u = (x, lambda) in R^{n+1}, where residual returns F (size n) and its
// n x (n+1) Jacobian. Each Newton step solves the bordered system
// [F_x F_lambda; t_x^T t_lambda] du = -[F; t^T(u - u_pred)] with SolveBordered
// (block elimination, full LU at folds); the line search acts on the
// (n+1)-residual. options.x_scale has size n+1; options.f_scale has size n
// (the plane row then has scale 1) or n+1 (its last entry scales the plane
// row). The result's x is u and its residual_norm covers all n+1 rows.
// Singularity of the bordered matrix is judged by linear_options.singular_rcond
// (options.singular_rcond is not used here).
// Throws std::invalid_argument on mismatched sizes or invalid options.
NewtonResult SolveBorderedNewton(const ResidualFn& residual, Eigen::VectorXd u0,
                                 const Eigen::VectorXd& tangent, const Eigen::VectorXd& u_pred,
                                 const NewtonOptions& options = {},
                                 const BorderedSolveOptions& linear_options = {});

}  // namespace vbif
