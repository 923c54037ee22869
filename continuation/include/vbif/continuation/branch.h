// Branch data: the ordered table of points that a continuation run produces,
// with each point's stability, and the list of its special points (folds,
// branch points, Hopf points, end points, ...) with their location data.
//
// Arclength convention: BranchPoint::s is the cumulative pseudo-arclength in
// the unknowns u = (x, p_k) (unscaled Euclidean), s = 0 at the start point; on a
// branch continued both ways the backward half has s < 0 and step < 0.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "vbif/core/model.h"

namespace vbif {

// The type of a point on a branch. ToString gives AUTO's short labels.
enum class PointType {
  kRegular,          // "RG": an ordinary continuation point
  kEndPoint,         // "EP": first or last point of a run (a bound, max_steps, a stop)
  kFold,             // "LP": limit point (fold, saddle-node) of equilibria
  kBranchPoint,      // "BP": branch point (transcritical, pitchfork) of equilibria
  kHopf,             // "HB": Hopf bifurcation
  kNonsmooth,        // "NSM": crossing of a switching surface h_k = 0
  kSingular,         // "SING": the vector field is undefined or the branch escapes
  kPeriodDoubling,   // "PD": period doubling of cycles
  kFoldOfCycles,     // "LPC": fold of cycles
  kNeimarkSacker,    // "NS": Neimark-Sacker (torus) bifurcation of cycles
  kGeneralizedHopf,  // "GH": Bautin point (codim 2)
  kBogdanovTakens,   // "BT": Bogdanov-Takens point (codim 2)
  kCusp,             // "CP": cusp point (codim 2)
};

// AUTO's short name: "RG", "EP", "LP", "BP", "HB", "NSM", "SING", "PD", "LPC",
// "NS", "GH", "BT", "CP".
const char* ToString(PointType type);

// One point of a branch.
struct BranchPoint {
  // Continuation step that produced the point (0: the start point; a located
  // special point carries the step of its bracket; < 0 on the backward half).
  int step = 0;
  // Cumulative pseudo-arclength (see the file comment).
  double s = 0.0;
  // All parameters at the point (the continuation parameter included).
  Eigen::VectorXd params;
  // The continuation parameter's value, params[Branch::param_index].
  double param = 0.0;
  // The state x.
  Eigen::VectorXd x;
  // Unit tangent of the branch in (x, p_k), size dim + 1, oriented along the run.
  Eigen::VectorXd tangent;
  // Eigenvalues of J_x (empty if EquilibriumOptions::store_eigenvalues is false).
  Eigen::VectorXcd eigenvalues;
  // Number of eigenvalues with real part > tol_stability.
  int n_unstable = 0;
  // Number of those unstable eigenvalues with |imaginary part| > tol_stability.
  int n_imag = 0;
  // n_unstable == 0.
  bool stable = true;
  PointType type = PointType::kRegular;
  // The step length |ds| that produced the point (0 for the start point).
  double ds = 0.0;
  // Newton iterations of its corrector.
  int newton_iterations = 0;
};

enum class SpecialPointStatus {
  kConverged,  // located to the location tolerance
  kGuess,      // location failed or stopped early: the best bracket estimate
};

const char* ToString(SpecialPointStatus status);

// A special point with its location data. Its point is also in
// Branch::points (at `index`).
struct SpecialPoint {
  PointType type = PointType::kRegular;
  // The test function that found it ("fold", "branch_point", "end_point", or
  // the name of an external TestFunction).
  std::string test_name;
  SpecialPointStatus status = SpecialPointStatus::kConverged;
  // The located point (state, parameters, eigenvalues, tangent).
  BranchPoint point;
  // Index of the point in Branch::points.
  int index = -1;
  // Bracket of the continuation parameter and of the arclength s at the end
  // of location (param_lo <= param_hi, s_lo <= s_hi). For end points both
  // brackets are the point itself.
  double param_lo = 0.0, param_hi = 0.0;
  double s_lo = 0.0, s_hi = 0.0;
  // The test function's value at the located point.
  double test_value = 0.0;
  // n_unstable just before and just after the point (along the branch's
  // order) and their difference.
  int n_unstable_before = 0, n_unstable_after = 0;
  int delta_unstable = 0;
  // Corrector solves spent locating it.
  int location_iterations = 0;
  // BP only: an orthonormal basis of the 2-D null space of [J_x J_p] at the
  // point, (dim + 1) x 2: column 0 along the branch's tangent, column 1
  // orthogonal to it (the direction SwitchBranchAtBp starts along).
  Eigen::MatrixXd null_vectors;
  // NSM only: eigenvalues of the one-sided Jacobians just before and just
  // after the crossing (along the branch's order), where J_x jumps.
  Eigen::VectorXcd eigenvalues_before, eigenvalues_after;
  // Extra scalar data set by a refine hook (e.g. "omega", "l1" for a Hopf point).
  std::map<std::string, double> values;
  // Free text: why the status is kGuess, or what a hook reported.
  std::string message;
};

// An ordered branch of equilibria.
struct Branch {
  // Index of the continuation parameter in BranchPoint::params.
  int param_index = 0;
  // Names of the states and parameters (the CSV column headers).
  std::vector<VariableInfo> state_names;
  std::vector<VariableInfo> param_names;
  // The points, in order along the branch (located special points inserted
  // in their place).
  std::vector<BranchPoint> points;
  // The special points, in the same order.
  std::vector<SpecialPoint> special_points;
};

// Called for every point added to a branch, in order; returning false stops
// the run (ContinuationStatus::kObserverStopped) after that point.
using BranchObserver = std::function<bool(const BranchPoint&)>;

}  // namespace vbif
