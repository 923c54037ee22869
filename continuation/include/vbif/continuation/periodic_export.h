// Export of periodic-orbit branches (periodic.h) in the triplet of export.h:
// a branch table (CSV, one row per orbit, %.17g), the special points (JSON,
// the schema of SpecialPointsJson with "multipliers" in place of
// "eigenvalues") and, per labelled orbit, its full profile (CSV). The
// functions return text; writing files is the caller's.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <string>
#include <vector>

#include "vbif/continuation/branch.h"
#include "vbif/continuation/periodic.h"
#include "vbif/core/vector_field.h"

namespace vbif {

// The branch as CSV. Header: step, s, the parameters by name with units,
// "period [s]" (T in the time unit of the field; "[s]" is the default unit),
// amplitude (max_tau ||u - mean u||_2), for every state "<name>_min" and
// "<name>_max" (with units), for every switching function "h_<h>_min" and
// "h_<h>_max" (over the orbit; prefixed since a switching function may share
// a state's name), the multipliers sorted by decreasing modulus
// as "mu<k>_re", "mu<k>_im", "mu<k>_abs" (k = 1..n), trivial_distance
// (|mu_trivial - 1|), multipliers_reliable (0/1), n_unstable, stable (0/1),
// type (AUTO's short name: EP, RG, PD, LPC, NS, NSM), ds, newton_iterations,
// and where the multipliers are not reliable the estimate of
// EstimateUnreliableStability (periodic.h): n_unstable_estimated ("nan"
// where not settled) and mu_estimated_max_abs (the largest non-trivial
// modulus of OrbitPoint::multipliers_estimated); "nan" elsewhere.
// Throws std::invalid_argument if a point's sizes do not match the names.
std::string PeriodicBranchCsv(const PeriodicBranch& branch, const std::string& time_unit = "s");

// The special points of several orbit branches as one JSON array of objects
//   {"branch": k, "type": "PD", "params": {name: value},
//    "state": {name: u(0)}, "multipliers": [[re, im], ...],
//    "multipliers_reliable": b, ["multipliers_estimated": [[re, im], ...],]
//    "data": {"period": T, "amplitude": A, "trivial_distance": d,
//             ["n_unstable_estimated": k, "mu_estimated_max_abs": m,] (estimate)
//             "<state>_min": ..., "<state>_max": ...},
//    "bracket": [p_a, p_b], "status": "converged" | "guess",
//    "delta_unstable": d, "n_unstable": n, "test": name, "message": text}
// with k = first_index + the branch's index in `branches`. Non-finite
// numbers become null.
std::string OrbitSpecialPointsJson(const std::vector<const PeriodicBranch*>& branches,
                                   int first_index = 0);

// Where the stability along a branch changes by the estimate of
// EstimateUnreliableStability: between consecutive points whose stability is
// known (n_unstable where the multipliers are reliable, n_unstable_estimated
// where they are not and it is settled), at least one of them an estimate,
// and the two counts differ; or both reliable with points of unknown
// stability between them (which the detection does not bracket). A change
// between two reliable points with no point of unknown stability between is
// the detection's (PD, LPC, NS), not listed here. PD, LPC and NS points
// themselves (a multiplier on the circle: their own count is either side's)
// are skipped. Points of unknown stability lie between `before` and
// `at` (indices into branch.points; `at` is the first point known after the
// change).
// `through` says how the estimate's non-trivial multiplier nearest the
// unit circle at the estimated side (at `at`, or else at `before`) lies:
// "+1" or "-1" (real, the sign: through +1 generically a fold of cycles,
// through -1 a period doubling), "complex" (a pair), or "" where neither
// side is an estimate.
struct EstimatedStabilityChange {
  int before = -1, at = -1;
  int n_unstable_before = 0, n_unstable_after = 0;
  std::string through;
};
std::vector<EstimatedStabilityChange> EstimatedStabilityChanges(const PeriodicBranch& branch);

// Extra per-node columns of a profile (e.g. tire slips), from a state and
// the parameters.
struct ProfileColumns {
  std::vector<VariableInfo> names;
  std::function<std::vector<double>(const Eigen::VectorXd& x, const Eigen::VectorXd& params)>
      compute;
};

// The orbit's profile as CSV, one row per collocation node in time order
// (the last row closes the orbit at t = T): "t [<time_unit>]", tau (t / T),
// the states with units, the field's switching functions ("h_<name>"), the
// extra columns.
// Throws std::invalid_argument ("orbit.<field>") on an orbit inconsistent
// with vf, or extra columns of the wrong count.
std::string OrbitProfileCsv(const VectorField& vf, const PeriodicOrbit& orbit,
                            const ProfileColumns& extra = {}, const std::string& time_unit = "s");

}  // namespace vbif
