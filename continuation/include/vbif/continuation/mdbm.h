// Multi-dimensional bisection method (MDBM) for the isolated roots of
// f: R^n -> R^n in a box (Bachrathy & Stepan, "Bisection method in higher
// dimensions and the efficiency number", Periodica Polytechnica Mech. Eng.
// 56(2), 2012), used to seed continuation without an initial guess.
//
// 1. f is evaluated on a uniform grid of grid_points[d] nodes per dimension.
// 2. A cell is kept when, over its 2^n corners, every component of f takes a
//    value >= 0 and a value <= 0 (a zero counts as a sign change).
// 3. Kept cells are halved `refinements` times (2^n children each); children
//    that pass the same test are kept. Node values are cached: neighbouring
//    cells and successive levels share corners, so each node is evaluated once.
// 4. Surviving cells are clustered into groups of cells that touch (by a
//    face, edge or corner). Each group gives one candidate: the zero of the
//    least-squares affine fit of f over a cell's corners, taken from the cell
//    whose estimate is most central, clamped to that cell.
// 5. Each candidate is polished (default: SolveNewton with the caller's
//    Jacobian, else the caller's polish function, e.g. SolveKinsol); failed
//    polishes and duplicates are dropped, and optionally roots outside the box.
//
// Undefined points (f returns false): they carry no sign information and are
// skipped in the corner test, so a cell is kept iff its *defined* corners still
// bracket every component (they do not exclude a root); a cell with no defined
// corner is dropped. This never keeps a cell merely for touching the undefined
// set (which would keep every cell of an undefined face, e.g. v = 0, growing by
// 2^(n-1) per level). Its price: a root whose only bracketing corner is
// undefined at a coarse level can be missed, i.e. roots within about one
// initial cell of the undefined set are not guaranteed.
//
// Limits: roots where some component of f does not change sign (even
// multiplicity, tangencies) are invisible to the sign test; two roots in
// touching finest cells form one group and give one candidate.
#pragma once

#include <Eigen/Core>
#include <complex>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "vbif/core/newton.h"
#include "vbif/core/vector_field.h"

namespace vbif {

// The function sampled on the grid: writes f(x) (n values) into f and returns
// false where f is undefined. Called once per grid node in the hot loop; the
// arguments refer to preallocated storage (no allocation per call).
using MdbmFunction =
    std::function<bool(Eigen::Ref<const Eigen::VectorXd> x, Eigen::Ref<Eigen::VectorXd> f)>;

// Polishes a candidate into a root. An empty function skips polishing: the
// candidates themselves are returned (MdbmRoot::polished = false).
using MdbmPolishFn = std::function<NewtonResult(const Eigen::VectorXd& x0)>;

struct MdbmOptions {
  // Lower corner of the box, one entry per dimension (n = lower.size(), 1..10).
  Eigen::VectorXd lower;
  // Upper corner of the box; upper[d] > lower[d], both finite.
  Eigen::VectorXd upper;
  // Initial grid nodes per dimension (>= 2): one entry for every dimension, or n.
  std::vector<int> grid_points = {11};
  // Number of halvings k of the kept cells.
  int refinements = 3;
  // Options of the default polish (SolveNewton with the caller's Jacobian).
  NewtonOptions newton;
  // Two polished roots are duplicates if their box-scaled coordinates
  // (x - lower) / (upper - lower) differ by at most this (inf-norm).
  double dedup_tol = 1e-7;
  // Drop polished roots outside the box.
  bool drop_outside_box = true;
  // A root counts as inside if its box-scaled coordinates are in
  // [-outside_tol, 1 + outside_tol] (roots on the boundary polish to it only
  // up to roundoff).
  double outside_tol = 1e-9;
  // Guard: stop with kTooManyCells if more cells than this are kept at a level.
  std::int64_t max_cells = 1'000'000;
  // Guard: stop with kTooManyCells before evaluating if the initial grid has
  // more nodes than this (the level-0 cache holds (n + 1) doubles per node).
  std::int64_t max_grid_nodes = 5'000'000;
  // Guard: stop with kTooManyCells once the refinement has evaluated f more
  // often than this in total (bounds the run time).
  std::int64_t max_evaluations = 50'000'000;

  // True if every field is usable; otherwise false and *error names the field
  // (and the dimension for the box).
  bool IsValid(std::string* error) const;
};

enum class MdbmStatus {
  kOk,            // the search completed (possibly with no roots)
  kTooManyCells,  // a guard (max_cells, max_grid_nodes, max_evaluations) stopped it; no roots
};

const char* ToString(MdbmStatus status);

struct MdbmRoot {
  Eigen::VectorXd x;
  // ||f(x)||_inf as reported by the polish (scaled as in its options); for an
  // unpolished candidate, the inf-norm of f at the candidate (+inf if undefined).
  double residual_norm = 0.0;
  // Newton iterations of the polish (0 if unpolished).
  int newton_iterations = 0;
  // True if the polish converged; false for unpolished candidates.
  bool polished = false;
  // The finest cell the candidate came from.
  Eigen::VectorXd cell_lower, cell_upper;
  // Number of finest cells in its group.
  int group_size = 0;
  // Only from the VectorField overload: the eigenvalues of J_x at the root and
  // the number with positive real part (-1: not computed).
  Eigen::VectorXcd eigenvalues;
  int num_unstable = -1;
};

struct MdbmDiagnostics {
  // Evaluations of the grid function (each grid node once).
  std::int64_t function_evaluations = 0;
  // Grid evaluations where f was undefined.
  std::int64_t undefined_evaluations = 0;
  // Extra evaluations of the grid function at unpolished candidates.
  std::int64_t candidate_evaluations = 0;
  // Residual evaluations inside the polishes (sum of NewtonResult counters).
  std::int64_t polish_evaluations = 0;
  // Kept cells after the test on level 0 (initial grid), 1, ..., refinements.
  std::vector<std::int64_t> cells_per_level;
  // Kept cells that had at least one undefined corner (all levels).
  std::int64_t cells_with_undefined_corners = 0;
  // Groups of touching finest cells, i.e. polish candidates.
  int candidates = 0;
  // Candidates whose polish did not converge.
  int polish_failures = 0;
  // Converged polishes dropped as duplicates of an earlier root.
  int duplicates = 0;
  // Converged polishes dropped for lying outside the box.
  int outside_box = 0;
  // Wall time of the whole search, and of the grid/refinement and polish phases [s].
  double wall_time = 0.0;
  double grid_time = 0.0;
  double polish_time = 0.0;
};

struct MdbmResult {
  MdbmStatus status = MdbmStatus::kOk;
  std::string message;
  // Roots sorted lexicographically by x (deterministic for a given input).
  std::vector<MdbmRoot> roots;
  MdbmDiagnostics diagnostics;
};

// Roots of f in the box, polished by `polish` (may be empty: no polishing).
// Throws std::invalid_argument if the options are invalid (naming the field
// and dimension) or f is empty.
MdbmResult FindRootsMdbm(const MdbmFunction& f, const MdbmPolishFn& polish,
                         const MdbmOptions& options);

// Roots of f in the box, polished by SolveNewton(jacobian_residual, x0,
// options.newton); jacobian_residual must be the same function as f, with its
// n x n Jacobian.
MdbmResult FindRootsMdbm(const MdbmFunction& f, const ResidualFn& jacobian_residual,
                         const MdbmOptions& options);

// Equilibria of a vector field at the fixed parameters p: roots of
// field.F(x, p) in the box of states, polished by SolveNewton with the exact
// field.Jacobian; each root also carries the eigenvalues of J_x (stability).
// Throws std::invalid_argument if p or the box does not match
// the field's dimensions.
MdbmResult FindRootsMdbm(const VectorField& field, const Eigen::VectorXd& p,
                         const MdbmOptions& options);

}  // namespace vbif
