// Continuation of fold (limit, saddle-node) points of equilibria in two
// parameters (a fold curve), with detection of Bogdanov-Takens (BT) and cusp
// (CP) points on it; location of BT points by Newton on a minimally augmented
// system.
//
// Fold system (minimally augmented; Govaerts, Numerical Methods for
// Bifurcations of Dynamical Equilibria, 2000; Kuznetsov, EABT 3rd ed.,
// Sec. 10.2.2): unknowns z = (x, p_a, p_b) in R^{n+2} (p_a =
// params[param_a], p_b = params[param_b]), n+1 equations
//     f(x, p) = 0,   g(x, p) = 0,
// with g from the bordered system
//     M [v; g] = [0; 1],   M = [[J_x, b], [c^T, 0]],
// which is nonsingular near a simple fold if b is not in the range of J_x and
// c is not orthogonal to its null vector; g = 0 exactly where J_x is singular,
// and then J_x v = 0. Its gradient is g_z = -w^T (J_z v) with w from the
// transposed system M^T [w; g] = [0; 1] (w^T J_x = 0 at a fold); the
// second-derivative products J_z v = d/dt [J_x, J_p](x + t v) come from central
// differences of the exact (AD) Jacobian along v, as in hopf_curve.cc
// (MultilinearOptions::b_step, eps^(1/3) scaled). b and c are renewed at every
// accepted point, b = w / |w|, c = v / |v|, so M stays well conditioned and
// the signs of v and w stay continuous along the curve (c_new^T v > 0,
// b_new^T w > 0).
//
// The curve is followed by pseudo-arclength continuation: the tangent is the
// null vector of the (n+1) x (n+2) Jacobian (SVD), oriented like the previous
// one; the corrector is SolveBorderedNewton on the plane t^T (z - z_pred) = 0;
// step control and bounds on both parameters as in ContinueHopfCurve.
//
// Codim-2 test functions at every point, with v_n = v / |v|, w_n = w / |w|:
//   - Bogdanov-Takens: psi_BT = w_n^T v_n. At a BT point the zero eigenvalue
//     is double with a Jordan block, so the left and right null vectors are
//     orthogonal (Kuznetsov EABT Sec. 10.2.2; MatCont's LP-curve BT test).
//   - Cusp: psi_CP = (1/2) w_n^T B(v_n, v_n), B = D^2_x f. The fold
//     normal-form coefficient is a = (1/2) w^T B(v, v) with w^T v = 1, i.e.
//     a = psi_CP / psi_BT (|v| = 1); psi_CP has the zeros of a but stays
//     finite (and does not change sign) through a BT point, where a has a pole.
// A sign change between consecutive points is located by regula falsi
// (Illinois) with bisection safeguards on the arclength of the step,
// re-correcting the curve at every trial point, until |psi| <= test_tol or
// the bracket is below bracket_tol (as the GH points of ContinueHopfCurve).
//
// Bogdanov-Takens location (LocateBogdanovTakens): Newton on the square
// system in z (a minimally augmented BT system in the spirit of Govaerts 2000)
//     f = 0,   g1 = 0,   g2 = 0,
//     M [v1; g1] = [0; 1],   M [v2; g2] = [v1; 0].
// At a fold (g1 = 0) J v1 = 0 and w^T v1 = g2 w^T b, so g2 = 0 exactly where
// the left and right null vectors are orthogonal. The residual needs J only
// (exact); the Jacobian rows are g1_z = -w^T (J_z v1) and
// g2_z = w^T (v1_z - J_z v2), v1_z = -[M^{-1} [J_z v1; 0]]_{1..n}, with the
// products J_z v1, J_z v2 by differences of the exact Jacobian.
// At the BT point the normal form w0' = w1, w1' = a w0^2 + b w0 w1 + ...
// (Kuznetsov EABT 3rd ed., Sec. 8.4; Kuznetsov, SIAM J. Numer. Anal. 36
// (1999) 1104-1124, the coefficients MatCont reports) has
//     a = (1/2) p1^T B(q0, q0),   b = p0^T B(q0, q0) + p1^T B(q0, q1),
//     A q0 = 0, A q1 = q0, A^T p1 = 0, A^T p0 = p1,
// normalised as in MatCont: |q0| = 1, q0^T q1 = 0, p1^T q1 = 1, p0^T q1 = 0
// (so p0^T q0 = 1, p1^T q0 = 0). The sign of q0 is free (it flips a and b
// together); q0 is chosen with a >= 0, so the sign of b is that of a b, which
// tells the two BT unfoldings apart.
//
// Invalid input throws std::invalid_argument naming the field; numerical
// failures are statuses.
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
// measured in z = (x, p_a, p_b) and the corrector Newton on the (n+1)-system
// plus the plane (it also polishes the start, f = 0, g = 0 in (x, p_a) at
// fixed p_b).
struct FoldCurveOptions : Codim2CurveOptions {
  // Largest angle between successive unit tangents [rad]; beyond it the step
  // is rejected and halved (guards against jumping between nearby folds).
  double max_angle = 0.35;
  // An eigenvalue is unstable if Re > tol_stability * max(1, ||J_x||_inf)
  // (relative, so that the fold's zero eigenvalue, ~eps ||J||, never counts).
  double tol_stability = 1e-9;
  // Codim-2 detection and location.
  bool detect_bogdanov_takens = true;
  bool detect_cusp = true;
  double test_tol = 1e-13;       // |psi| below this ends a location
  double bracket_tol = 1e-11;    // arclength bracket below this ends it
  int location_max_iterations = 60;
  // Polish each located BT point by LocateBogdanovTakens (reported in
  // FoldCurveSpecialPoint::bt, with the normal-form coefficients a, b).
  bool polish_bogdanov_takens = true;
  // Singular point of the second kind: when an accepted point has
  // |x|_inf > escape_limit the fold escapes to infinity at finite parameters
  // (e.g. the car's drifting folds, v -> infinity); the run stops with
  // kEscaped and a SING end point, and the asymptote (p_a, p_b) is
  // extrapolated by least squares p = c0 + c1 s + c2 s^2 in s = 1/|x|_2 over
  // the last points (as ContinueEquilibria does). Infinity disables it.
  double escape_limit = std::numeric_limits<double>::infinity();

  bool IsValid(std::string* error) const;
};

enum class FoldCurveStatus {
  kBoundReached,  // stopped on a bound of p_a or p_b
  kMaxSteps,      // max_steps accepted points
  kStepTooSmall,  // the corrector failed with ds < ds_min, or the system became singular
  kStartFailed,   // the start could not be polished onto a regular fold
  kEscaped,       // |x|_inf exceeded escape_limit: the fold escapes to infinity
};

const char* ToString(FoldCurveStatus status);

struct FoldCurvePoint {
  Eigen::VectorXd x;
  Eigen::VectorXd params;  // all parameters
  double pa = 0.0, pb = 0.0;
  // Unit right and left null vectors of J_x (J v = 0, w^T J = 0), signs
  // continuous along the curve.
  Eigen::VectorXd v, w;
  // Test functions (header comment): psi_BT = w^T v, psi_CP = w^T B(v, v) / 2;
  // fold_a = psi_CP / psi_BT, the fold normal-form coefficient (0 if psi_BT = 0).
  double bt_test = 0.0;
  double cusp_test = 0.0;
  double fold_a = 0.0;
  // Eigenvalues of J_x and the number with Re > tol_stability * max(1, ||J||).
  Eigen::VectorXcd eigenvalues;
  int n_unstable = 0;
  double arclength = 0.0;  // accumulated from the start
};

// Options of LocateBogdanovTakens.
struct BogdanovTakensOptions {
  NewtonOptions newton = [] {
    NewtonOptions o;
    o.residual_abs_tol = 1e-12;
    o.step_abs_tol = 1e-13;
    o.step_rel_tol = 1e-12;
    o.max_iterations = 30;
    return o;
  }();
  MultilinearOptions differences;
  // Converged only if J_x at the solution has two eigenvalues with
  // |lambda| <= zero_tol * max(1, ||J_x||_inf) (an independent check by the
  // eigenvalue solver; a double zero with a Jordan block splits by
  // ~sqrt(eps ||J||), ~1e-8 relative).
  double zero_tol = 1e-6;

  bool IsValid(std::string* error) const;
};

enum class BogdanovTakensStatus {
  kConverged,           // Newton converged and the double zero was verified
  kNewtonFailed,        // Newton did not converge (see message)
  kUndefined,           // the field is undefined at the start
  kVerificationFailed,  // converged, but J_x has no double zero eigenvalue
};

const char* ToString(BogdanovTakensStatus status);

struct BogdanovTakensResult {
  BogdanovTakensStatus status = BogdanovTakensStatus::kNewtonFailed;
  std::string message;
  Eigen::VectorXd x;
  Eigen::VectorXd params;
  double pa = 0.0, pb = 0.0;
  Eigen::VectorXcd eigenvalues;
  // Jordan chain and adjoint chain in the header's normalisation.
  Eigen::VectorXd q0, q1, p0, p1;
  // Normal-form coefficients (header comment); normal_form_ok false if the
  // chains could not be computed.
  double a = 0.0, b = 0.0;
  bool normal_form_ok = false;
  int iterations = 0;
  double residual_norm = 0.0;
};

// Newton on the BT system from (x0, params0) in params[param_a],
// params[param_b]. Throws std::invalid_argument naming "x0", "params0",
// "param_a", "param_b" or the option.
BogdanovTakensResult LocateBogdanovTakens(const VectorField& vf, const Eigen::VectorXd& x0,
                                          const Eigen::VectorXd& params0, int param_a, int param_b,
                                          const BogdanovTakensOptions& options = {});

enum class FoldCurveSpecialType { kBogdanovTakens, kCusp, kEndPoint, kSingular };

// "BT", "CP", "EP", "SING" (the last point of an escaped run).
const char* ToString(FoldCurveSpecialType type);

struct FoldCurveSpecialPoint {
  FoldCurveSpecialType type = FoldCurveSpecialType::kEndPoint;
  FoldCurvePoint point;  // the located point (state, params, eigenvalues, tests)
  // Index of the accepted point before it (BT, CP) or of the point itself (EP).
  int index = 0;
  // BT, CP: the final arclength bracket and whether |psi| <= test_tol or the
  // bracket criterion was met.
  double bracket = 0.0;
  bool converged = false;
  // BT with polish_bogdanov_takens: the Newton-polished point and its normal
  // form (bt.status says whether it converged).
  BogdanovTakensResult bt;
  std::string message;
};

struct FoldCurveResult {
  FoldCurveStatus status = FoldCurveStatus::kStartFailed;
  std::string message;
  std::vector<FoldCurvePoint> points;
  std::vector<FoldCurveSpecialPoint> special_points;
  // kEscaped only: the extrapolated asymptote (p_a, p_b) (else 0).
  double asymptote_pa = 0.0, asymptote_pb = 0.0;
};

// Continues the fold through (x0, params0) in params[param_a],
// params[param_b] (distinct). The start (e.g. an LP of a one-parameter branch
// in p_a) is first polished onto the fold system by Newton in (x, p_a) at
// fixed p_b (then in (x, p_b) at fixed p_a if that fails). A start on a
// bound whose direction leaves the range ends at once (kBoundReached, one
// point). Throws
// std::invalid_argument naming "x0", "params0", "param_a", "param_b" or the
// option.
FoldCurveResult ContinueFoldCurve(const VectorField& vf, const Eigen::VectorXd& x0,
                                  const Eigen::VectorXd& params0, int param_a, int param_b,
                                  const FoldCurveOptions& options = {});

}  // namespace vbif
