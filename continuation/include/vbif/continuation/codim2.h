// Options shared by the continuations of codim-1 points of equilibria in two
// parameters, p_a = params[param_a] and p_b = params[param_b]: Hopf curves
// (hopf_curve.h) and fold curves (fold_curve.h). Both follow a curve of a
// square-plus-one system by pseudo-arclength continuation (tangent = null
// vector of the Jacobian, corrector = Newton on the system plus the plane
// t^T (u - u_pred) = 0), with second-derivative products from central
// differences of the exact Jacobian.
#pragma once

#include <limits>
#include <string>

#include "vbif/continuation/hopf.h"
#include "vbif/core/newton.h"

namespace vbif {

struct Codim2CurveOptions {
  // Arclength step (initial, smallest, largest) in the system's unknowns,
  // unscaled Euclidean norm.
  double ds = 0.02;
  double ds_min = 1e-6;
  double ds_max = 0.1;
  int max_steps = 500;
  // Bounds on the two parameters (the run stops on them, the last point
  // re-solved exactly on the bound).
  double pa_min = -std::numeric_limits<double>::infinity();
  double pa_max = std::numeric_limits<double>::infinity();
  double pb_min = -std::numeric_limits<double>::infinity();
  double pb_max = std::numeric_limits<double>::infinity();
  // Initial direction: +1 or -1, the sign of d p_b / ds at the start (of
  // d p_a / ds if p_b is stationary there).
  int direction = 1;
  // The corrector (and any polishing Newton of the start).
  NewtonOptions newton = [] {
    NewtonOptions o;
    o.residual_abs_tol = 1e-12;
    o.step_abs_tol = 1e-13;
    o.step_rel_tol = 1e-12;
    o.max_iterations = 12;
    return o;
  }();
  // Differences for the second-derivative products (b_step, x_scale).
  MultilinearOptions differences;

  // True if the fields above are usable; otherwise false with the offending
  // field named in *error.
  bool IsValid(std::string* error) const;
};

}  // namespace vbif
