// Export of branch data, in AUTO's triplet: a branch table (CSV, one row per
// point, %.17g), the special points (JSON) and a run record (JSON, assembled
// by the caller). The functions return text; writing files is the caller's.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "vbif/continuation/branch.h"

namespace vbif {

// Extra columns computed from each point (e.g. slips, tire saturation).
struct DerivedColumns {
  std::vector<VariableInfo> names;  // column names and units
  // Values for one point, names.size() of them; may be empty (no columns).
  std::function<std::vector<double>(const BranchPoint&)> compute;
};

// The branch as CSV. Header: step, s, the parameters and states by name with
// their units in brackets ("Md [N m]"), the derived columns, n_unstable,
// stable (0/1), type (AUTO's short name), ds, newton_iterations. One row per
// point in branch order, numbers with 17 significant digits.
std::string BranchCsv(const Branch& branch, const DerivedColumns& derived = {});

// The special points of several branches as one JSON array of objects
//   {"branch": k, "type": "LP", "params": {name: value}, "state": {name: value},
//    "eigenvalues": [[re, im], ...], "data": {key: value}, "bracket": [p_a, p_b],
//    "status": "converged" | "guess", "delta_unstable": d, "test": name}
// where k is the branch's index in `branches` (its number in branch-<k>.csv)
// and "data" holds SpecialPoint::values; NSM points add "eigenvalues_before"
// and "eigenvalues_after" (one-sided Jacobians). Non-finite numbers become null.
std::string SpecialPointsJson(const std::vector<const Branch*>& branches, int first_index = 0);

}  // namespace vbif
