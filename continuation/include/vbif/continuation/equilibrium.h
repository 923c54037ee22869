// Pseudo-arclength continuation (PALC) of equilibria f(x, p) = 0 in one
// parameter p_k, with detection and location of folds (LP), branch points (BP)
// and of any externally supplied test function (Hopf points: HB), and
// branch switching at simple branch points.
//
// With u = (x, p_k) in R^{n+1} and J = [J_x J_p] (exact, by AD), one step from
// a point u_a with unit tangent t_a and step h is
//   predictor  u_pred = u_a + h t_a,
//   corrector  f(u) = 0, t_a^T (u - u_pred) = 0        (SolveBorderedNewton),
//   tangent    [J; t_a^T] z = e_{n+1}, t_b = z / |z|    (so t_b . t_a > 0),
// and the step is rejected and h halved when the corrector fails, the angle
// between t_a and t_b exceeds max_angle, or the chord u_b - u_a deviates from
// the mean tangent t_a + t_b by more than max_chord_angle (a jump to a nearby
// branch). After a success h grows or shrinks with the Newton iterations.
//
// Test functions, evaluated at every accepted point:
//   LP   tau = t_p, the parameter component of the tangent;
//   BP   tau = det [J; t^T] / prod_i |row_i| (sign of the LU determinant,
//        Hadamard-scaled into [-1, 1], computed in logarithms);
//   any  TestFunction supplied by the caller (HB: a bialternate-product test).
// Since sign(det J_x) = sign(tau_BP) sign(tau_LP), a real eigenvalue crosses
// zero in a step iff exactly one of LP, BP changes sign. A step where both do
// is retried with smaller steps (max_unexplained_retries halvings) to
// separate them; if they stay together it is one BP (a pitchfork seen along
// its parabola), located by the BP test alone. A sign change is located
// by the Illinois method on the step's pseudo-arclength sigma in [0, h], the
// corrector re-solved at each trial sigma on the plane t_a^T (u - u_a) =
// sigma, down to a bracket of width location_tol. A step whose change in the
// unstable-eigenvalue count is not explained by the test functions that
// changed sign (|dn| <= their crossings, same parity) is retried with half
// the step max_unexplained_retries times, then accepted and reported in the
// diagnostics (no special point is invented). A location whose final bracket
// ends are far apart in u (more than 10x the sigma width) reveals a corrector
// that switched branches inside the step: the step is rejected and halved.
//
// Hopf points plug in as a TestFunction of type kHopf (value: a bialternate
// test of PointData::jx; refine: reject neutral saddles, polish, store
// "omega" and "l1" in SpecialPoint::values). Nothing is printed; no file I/O.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "vbif/continuation/branch.h"
#include "vbif/core/newton.h"
#include "vbif/core/vector_field.h"

namespace vbif {

// Everything known at a corrected point, handed to test functions and hooks.
struct PointData {
  // The vector field and the index of the continuation parameter.
  const VectorField* field = nullptr;
  int param_index = 0;
  // The state and all parameters.
  Eigen::VectorXd x;
  Eigen::VectorXd params;
  // J_x (n x n) and df/dp_k (n).
  Eigen::MatrixXd jx;
  Eigen::VectorXd jp;
  // Unit tangent in (x, p_k), size n + 1.
  Eigen::VectorXd tangent;
  // Eigenvalues of J_x and the unstable counts (as in BranchPoint).
  Eigen::VectorXcd eigenvalues;
  int n_unstable = 0;
  int n_imag = 0;
};

// A scalar function along the branch whose sign change marks a special point.
struct TestFunction {
  // The type of point a zero means (kHopf for a Hopf test).
  PointType type = PointType::kHopf;
  // Name reported in SpecialPoint::test_name.
  std::string name;
  // The test function; a non-finite value counts as "no sign" at that point.
  std::function<double(const PointData&)> value;
  // Number of eigenvalues that cross the imaginary axis at a zero (2 for a
  // Hopf pair, 1 for a real eigenvalue, 0 if none, -1 if unknown: any change
  // of n_unstable in the step is then taken as explained).
  int eigenvalue_crossings = 2;
  // Optional, called with the located point: may refine it (overwrite
  // sp->point, status, values, message; e.g. polish with a Hopf system and
  // store the frequency and first Lyapunov coefficient) and returns false to
  // reject it (e.g. a neutral saddle), in which case it is not reported.
  std::function<bool(const PointData& located, SpecialPoint* sp)> refine;
};

// Caller-supplied hooks of a run.
struct ContinuationHooks {
  // Extra test functions (Hopf, user events), after the built-in LP and BP.
  std::vector<TestFunction> test_functions;
  // Called for every point added to the branch; false stops the run.
  BranchObserver observer;
};

struct EquilibriumOptions {
  // Index of the continuation parameter among the field's params; -1: look
  // it up by param_name.
  int param_index = -1;
  // Name of the continuation parameter (used when param_index == -1).
  std::string param_name;
  // Initial step length; its sign is the initial direction of p_k.
  double ds = 0.01;
  // Smallest step length (> 0): a run whose step must go below it stops.
  double ds_min = 1e-8;
  // Largest step length.
  double ds_max = 0.1;
  // Bounds on the continuation parameter; the run ends exactly on a bound
  // with an EP point.
  double p_min = -std::numeric_limits<double>::infinity();
  double p_max = std::numeric_limits<double>::infinity();
  // Maximum number of accepted continuation steps per direction.
  int max_steps = 1000;
  // Corrector Newton options (x_scale empty or of size n + 1; f_scale empty
  // or of size n or n + 1); default 10 iterations, residual 1e-10.
  NewtonOptions newton = [] {
    NewtonOptions o;
    o.max_iterations = 10;
    return o;
  }();
  // Linear algebra of the bordered corrector.
  BorderedSolveOptions linear;
  // Largest angle between successive unit tangents [rad]; beyond it the step
  // is rejected and halved.
  double max_angle = 0.35;
  // Largest angle between the chord u_b - u_a and the mean tangent t_a + t_b
  // [rad] (about h * curvature' / 12 on a smooth branch; a jump to a nearby
  // branch makes it large). Beyond it the step is rejected and halved.
  double max_chord_angle = 0.05;
  // Step adaptation: the step grows by step_grow after a corrector that took
  // fewer than target_iterations Newton iterations, and shrinks by
  // step_shrink after one that took more.
  int target_iterations = 3;
  double step_grow = 1.5;
  double step_shrink = 0.7;
  // Factor applied to the step after a rejected step (in (0, 1)).
  double step_reject = 0.5;
  // An eigenvalue is unstable if its real part exceeds this; also the
  // imaginary-part threshold of n_imag.
  double tol_stability = 1e-10;
  // Detect and locate folds and branch points.
  bool detect_fold = true;
  bool detect_bp = true;
  // Location stops when the sigma bracket is narrower than
  // location_tol * max(1, |u_a|_inf) ...
  double location_tol = 1e-12;
  // ... or when |tau| <= location_test_tol (0: only the bracket width).
  double location_test_tol = 0.0;
  // Maximum corrector solves per location.
  int max_bisection_steps = 100;
  // Retries (each halving the step) of a step with an unexplained stability change.
  int max_unexplained_retries = 3;
  // The run stops with kDiverged when |u|_inf exceeds this.
  double divergence_limit = 1e10;
  // Singular point of the second kind: when an accepted point has
  // |x|_inf > escape_limit the branch is taken to escape to infinity at a
  // finite parameter value; the run stops with kEscaped and ends with a SING
  // point whose values["asymptote"] is the extrapolated parameter of the
  // vertical asymptote. Infinity (the default) disables the test.
  double escape_limit = std::numeric_limits<double>::infinity();
  // Keep each point's eigenvalues in the branch (they are always computed).
  bool store_eigenvalues = true;

  // True if every field is usable; otherwise false and *error names the field.
  bool IsValid(std::string* error) const;
};

enum class ContinuationStatus {
  kReachedPMin,        // ended exactly on p_min (EP point)
  kReachedPMax,        // ended exactly on p_max (EP point)
  kMaxSteps,           // max_steps accepted steps
  kStepTooSmall,       // the step had to go below ds_min (message says why)
  kUndefined,          // the vector field is undefined just ahead (within ds_min)
  kObserverStopped,    // the observer returned false
  kDiverged,           // |u| exceeded divergence_limit
  kEscaped,            // |x| exceeded escape_limit: a SING point (escape to infinity)
  kStartFailed,        // Newton at the start point did not converge
  kBranchSwitchFailed, // SwitchBranchAtBp found no second branch
  kRejoined,           // a period-doubled orbit branch came back to its parent (SwitchAtPeriodDoubling)
};

const char* ToString(ContinuationStatus status);

// A step whose change in n_unstable no test function explains.
struct UnexplainedStabilityChange {
  // The step's bracket in s and in the continuation parameter.
  double s_lo = 0.0, s_hi = 0.0;
  double param_lo = 0.0, param_hi = 0.0;
  int n_unstable_before = 0, n_unstable_after = 0;
  std::string message;
};

struct ContinuationDiagnostics {
  // Accepted continuation steps (both directions).
  int steps = 0;
  // Rejected step attempts, by reason.
  int corrector_failures = 0;
  int angle_rejections = 0;
  int chord_rejections = 0;
  int jump_rejections = 0;  // a location found the corrector switching branches
  int unexplained_retries = 0;
  int merge_retries = 0;  // an LP and a BP in one step, retried to separate them
  // Newton iterations and corrector solves, including location.
  int newton_iterations = 0;
  int corrector_solves = 0;
  // Located test-function zeros rejected by a refine hook.
  int rejected_special_points = 0;
  // Smallest and largest accepted step lengths.
  double ds_min_used = 0.0, ds_max_used = 0.0;
  std::vector<UnexplainedStabilityChange> unexplained;
  // Wall time [s].
  double wall_time = 0.0;
};

struct EquilibriumResult {
  // How the run (in the direction of options.ds) ended, and why.
  ContinuationStatus status = ContinuationStatus::kMaxSteps;
  std::string message;
  // ContinueEquilibriaBothWays only: how the backward run ended.
  bool has_backward = false;
  ContinuationStatus backward_status = ContinuationStatus::kMaxSteps;
  std::string backward_message;
  Branch branch;
  ContinuationDiagnostics diagnostics;
};

// Continues the equilibria of `field` from the guess (x0, params) in the
// direction sign(options.ds) of the continuation parameter. The start is first
// corrected by Newton at fixed parameters. params holds all parameters (the
// others stay fixed). The branch starts with an EP point and ends with one.
// Throws std::invalid_argument on invalid options, sizes, an unknown
// parameter name, or a start parameter outside [p_min, p_max].
EquilibriumResult ContinueEquilibria(const VectorField& field, const Eigen::VectorXd& x0,
                                     const Eigen::VectorXd& params,
                                     const EquilibriumOptions& options,
                                     const ContinuationHooks& hooks = {});

// Continues in both directions from the corrected start and merges the two
// runs into one branch ordered along the arclength: the backward run
// (step < 0, s < 0) reversed, then the start (step 0, s = 0), then the forward
// run. status/message describe the forward end (direction of options.ds),
// backward_status/backward_message the other; diagnostics are summed.
EquilibriumResult ContinueEquilibriaBothWays(const VectorField& field, const Eigen::VectorXd& x0,
                                             const Eigen::VectorXd& params,
                                             const EquilibriumOptions& options,
                                             const ContinuationHooks& hooks = {});

// Starts the second branch through a simple branch point bp (a SpecialPoint
// of type kBranchPoint, e.g. from a previous run with the same options'
// parameter). The predictor leaves bp along the null vector of [J_x J_p]
// orthogonal to the incoming tangent (bp.null_vectors column 1, recomputed if
// empty), oriented with a positive parameter component (or, if that is ~0,
// a positive largest component) and multiplied by sign(options.ds); the
// corrector plane is orthogonal to it. The new branch starts with the BP
// point (s = 0). Status kBranchSwitchFailed if the corrector does not land
// on a second branch near bp. Throws std::invalid_argument on invalid options
// or a bp of another type or size.
EquilibriumResult SwitchBranchAtBp(const VectorField& field, const SpecialPoint& bp,
                                   const EquilibriumOptions& options,
                                   const ContinuationHooks& hooks = {});

}  // namespace vbif
