// Continuation of Hopf points in two parameters (a Hopf curve) and detection
// of generalized Hopf (Bautin, GH) points on it.
//
// Unknowns u = (x, q_r, q_i, omega, p_a, p_b) in R^{3n+3}, with p_a =
// params[param_a], p_b = params[param_b]; the 3n+2 equations are the standard
// Hopf system of LocateHopf (hopf.h):
//     f(x, p)            = 0
//     J q_r + omega q_i  = 0
//     J q_i - omega q_r  = 0
//     c^T q_r - 1        = 0
//     c^T q_i            = 0
// Its solution set near a regular Hopf point is a curve, followed by
// pseudo-arclength continuation: the tangent is the null vector of the
// (3n+2) x (3n+3) Jacobian (SVD), oriented like the previous one; the
// corrector is SolveBorderedNewton on the plane t^T (u - u_pred) = 0. The
// second-derivative blocks d(J v)/dx, d(J v)/dp come from central differences
// of the exact Jacobian along v = q_r, q_i (as in LocateHopf). The
// normalisation vector c is renewed at every accepted point (c = Re q / |Re q|^2
// for q rotated so that Re q is orthogonal to Im q), so it never becomes
// orthogonal to the eigenvector; the point's q is rescaled accordingly.
//
// At every accepted point the first Lyapunov coefficient l1 is computed
// (FirstLyapunovCoefficient, Richardson-extrapolated in its second-difference
// step by default; the adjoint eigenvector by a bordered solve). A
// sign change of l1 between consecutive points is a GH point; it is located by
// regula falsi (Illinois) with bisection safeguards on the arclength of the
// step, re-correcting the curve at every trial point, until |l1| <= gh_l1_tol
// or the bracket is below gh_bracket_tol.
//
// Bogdanov-Takens (BT) points. As the curve approaches a BT point omega -> 0
// (omega^2 is linear in the arclength there, e.g. omega^2 = -beta2 for the BT
// normal form), and at omega = 0 the standard system above is singular: its
// solutions with omega = 0, q_i = 0 are the fold curve, which the Hopf curve
// meets there (a branch point of the system), and past it only the mirror
// image omega < 0 of the same curve exists. So BT is detected, not crossed:
// when at an accepted point omega decreased and the linear extrapolation of
// omega^2 reaches 0 within bt_lookahead steps of the last length, when the
// corrector converged to omega <= 0 (the step crossed the BT point), or when
// the run is about to stop (step too small, singular system) with omega
// decreasing, the BT point is located by Newton on the minimally augmented BT
// system (LocateBogdanovTakens, fold_curve.h) from the last Hopf point. It is
// accepted if it converged with a verified double zero eigenvalue and lies
// within bt_reach_factor times the predicted remaining arclength (or the
// step) of that point; the run then stops with status kBogdanovTakens and a
// BT special point (normal-form coefficients a, b). A failed or distant
// location is ignored and the run goes on. Re-formulating with kappa =
// omega^2 (MatCont) would carry the curve through BT onto the neutral-saddle
// branch (real pair +-sqrt(-kappa)), which is not a Hopf curve; stopping at BT
// guarantees that neutral saddles are never reported as Hopf points (every
// point has omega > 0, J q = i omega q), and the BT point itself is located
// on a regular square system, to the Newton tolerance (not to the O(omega^2)
// distance of the last Hopf point).
//
// A run ends at a bound on p_a or p_b (the last point is re-solved exactly on
// the bound), after max_steps, when the step falls below ds_min, or at a BT
// point. Invalid input throws std::invalid_argument naming the field.
#pragma once

#include <Eigen/Core>
#include <limits>
#include <string>
#include <vector>

#include "vbif/continuation/codim2.h"
#include "vbif/continuation/hopf.h"
#include "vbif/core/newton.h"
#include "vbif/core/vector_field.h"

namespace vbif {

// The common fields (steps, bounds, direction, the corrector and the
// differences) are those of Codim2CurveOptions (codim2.h), with the step
// measured in all the unknowns u = (x, q_r, q_i, omega, p_a, p_b) and the
// corrector Newton on the (3n+2)-system plus the plane.
struct HopfCurveOptions : Codim2CurveOptions {
  // l1 at every point, and GH detection.
  LyapunovOptions lyapunov;
  // Richardson extrapolation of l1 in the second-difference step: l1 =
  // (4 l1(h) - l1(2h)) / 3 with h = lyapunov.differences.c_step, or
  // eps^(1/6) ~ 2.5e-3 if that is 0 (balancing the remaining O(h^4)
  // truncation against the O(eps / h^2) rounding: error ~ eps^(2/3) ~ 4e-11
  // instead of eps^(1/2) ~ 1.5e-8 for the plain difference). It matters at a
  // GH point, where l1 ~ 0 and its absolute error moves the located zero.
  // false: FirstLyapunovCoefficient with `lyapunov` as given.
  bool richardson_l1 = true;
  bool detect_generalized_hopf = true;
  double gh_l1_tol = 1e-12;
  double gh_bracket_tol = 1e-10;
  int gh_max_iterations = 60;
  // BT detection (header comment): lookahead in steps for the omega^2
  // extrapolation, and the acceptance radius of the located BT point in
  // (x, p_a, p_b) as a multiple of the predicted remaining arclength (or of
  // the step, whichever is larger).
  bool detect_bogdanov_takens = true;
  double bt_lookahead = 2.0;
  double bt_reach_factor = 4.0;

  bool IsValid(std::string* error) const;
};

enum class HopfCurveStatus {
  kBoundReached,   // stopped on a bound of p_a or p_b
  kMaxSteps,       // max_steps accepted points
  kStepTooSmall,   // the corrector failed with ds < ds_min
  kStartFailed,    // the start is not a converged Hopf point or is singular
  kBogdanovTakens, // stopped at a Bogdanov-Takens point (omega -> 0), located
};

const char* ToString(HopfCurveStatus status);

struct HopfCurvePoint {
  Eigen::VectorXd x;
  Eigen::VectorXd params;  // all parameters
  double omega = 0.0;
  double pa = 0.0, pb = 0.0;
  // First Lyapunov coefficient (l1_ok false if it could not be computed).
  double l1 = 0.0;
  bool l1_ok = false;
  Eigen::VectorXcd q;       // eigenvector, J q = i omega q
  double arclength = 0.0;   // accumulated from the start
};

enum class HopfCurveSpecialType { kGeneralizedHopf, kBogdanovTakens, kEndPoint };

const char* ToString(HopfCurveSpecialType type);

struct HopfCurveSpecialPoint {
  HopfCurveSpecialType type = HopfCurveSpecialType::kEndPoint;
  HopfCurvePoint point;
  // Index of the accepted point before it (GH, BT) or of the point itself (EP).
  // A BT point has omega = 0, q = q0 (real: J q0 = 0), l1_ok = false.
  int index = 0;
  // GH: the final bracket width on the arclength, and whether |l1| <= gh_l1_tol
  // or the bracket criterion was met.
  double bracket = 0.0;
  bool converged = false;
  // BT only: eigenvalues of J_x at the point and the normal-form
  // coefficients a, b of LocateBogdanovTakens (normal_form_ok false if not
  // computed).
  Eigen::VectorXcd eigenvalues;
  double bt_a = 0.0, bt_b = 0.0;
  bool normal_form_ok = false;
  std::string message;
};

struct HopfCurveResult {
  HopfCurveStatus status = HopfCurveStatus::kStartFailed;
  std::string message;
  std::vector<HopfCurvePoint> points;
  std::vector<HopfCurveSpecialPoint> special_points;
};

// Continues the Hopf point `start` (LocateHopf's result, converged, in any
// parameter) in params[param_a], params[param_b] (distinct indices). Throws
// std::invalid_argument naming "start", "param_a", "param_b" or the option.
HopfCurveResult ContinueHopfCurve(const VectorField& vf, const HopfResult& start, int param_a,
                                  int param_b, const HopfCurveOptions& options = {});

}  // namespace vbif
