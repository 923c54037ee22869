// KINSOL (SUNDIALS) for square nonlinear systems F(x) = 0: Newton with a line
// search (KIN_LINESEARCH), a dense direct linear solver and the caller's exact
// Jacobian. The SUNDIALS objects (context, vectors, matrix, linear solver,
// solver memory) live only inside SolveKinsol; callers never see them.
//
// Scaling follows the vbif convention of newton.h: x_scale and f_scale are
// typical magnitudes (KINSOL receives their reciprocals as u_scale, f_scale).
// Where the residual is undefined, KINSOL is told the failure is recoverable:
// at the first trial point of an iteration it halves the step (up to 5 times);
// an undefined point inside the backtracking loop ends the solve with
// NewtonStatus::kUndefined (KINSOL 6.4 does not recover there).
#pragma once

#include <Eigen/Core>
#include <string>

#include "vbif/core/newton.h"

namespace vbif {

struct KinsolOptions {
  // Maximum number of nonlinear iterations (KINSetNumMaxIters).
  int max_iterations = 200;
  // Stop when ||D_f F||_inf <= fnorm_tol (KINSetFuncNormTol); D_f = 1 / f_scale.
  double fnorm_tol = 1e-10;
  // Stop when the relative step max_i |dx_i| / (|x_i| + x_scale_i) <=
  // scaled_step_tol (KINSetScaledStepTol).
  double scaled_step_tol = 1e-13;
  // A stop on scaled_step_tol (KIN_STEP_LT_STPTOL) counts as converged only
  // when ||D_f F||_inf is at most this; otherwise it is reported as kDiverged.
  double step_residual_tol = 1e-6;
  // Iterations between Jacobian updates (KINSetMaxSetupCalls); 1 = exact Newton.
  int max_setup_calls = 1;
  // Largest scaled Newton step (KINSetMaxNewtonStep); 0 = KINSOL's default
  // 1000 * max(||D_x x0||_2, ||D_x||_2).
  double max_newton_step = 0.0;
  // Typical magnitude of each unknown (empty: all ones).
  Eigen::VectorXd x_scale;
  // Typical magnitude of each residual component (empty: all ones).
  Eigen::VectorXd f_scale;
  // Line search (KIN_LINESEARCH); false = full Newton steps (KIN_NONE).
  bool line_search = true;
  // KINSOL's own diagnostic print level 0..3 (KINSetPrintLevel), to stdout.
  int print_level = 0;

  // True if every field is usable; otherwise false and *error names the field.
  bool IsValid(std::string* error) const;
};

// Solves F(x) = 0 from x0 with KINSOL. residual must fill the n x n Jacobian
// when asked. The result's residual_norm is ||F(x)||_scaled,inf at the
// returned x (one extra evaluation); iterations, function and Jacobian
// evaluations and backtracks are KINSOL's counters; the message carries the
// KINSOL return flag name and its last error message.
// Throws std::invalid_argument on invalid options or mismatched sizes; an
// exception thrown by residual is rethrown after KINSOL has been freed.
NewtonResult SolveKinsol(const ResidualFn& residual, Eigen::VectorXd x0,
                         const KinsolOptions& options = {});

}  // namespace vbif
