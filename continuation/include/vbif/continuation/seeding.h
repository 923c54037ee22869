// Many branches from many seeds: continue every seed (e.g. MDBM's roots at
// several parameter values) in both directions, skipping seeds that lie on a
// branch already computed, so that branches existing only on part of the
// range are found too and none twice. Also the nonsmooth-event test functions
// of a piecewise-smooth model.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "vbif/continuation/equilibrium.h"

namespace vbif {

// A start point: a state and all parameters.
struct Seed {
  Eigen::VectorXd x;
  Eigen::VectorXd params;
};

// True if (x, params) lies on `branch`: some segment of the branch brackets
// the continuation parameter params[branch.param_index], and Newton at that
// parameter from the linear interpolation on the segment converges to x
// within tol (inf-norm relative to 1 + |x|).
bool SeedOnBranch(const VectorField& field, const Branch& branch, const Eigen::VectorXd& x,
                  const Eigen::VectorXd& params, double tol = 1e-6);

struct SeededRun {
  int seed_index = -1;       // the seed the branch was started from
  EquilibriumResult result;  // the branch (both ways) and how it ended
};

struct SeededResult {
  std::vector<SeededRun> runs;  // one per distinct branch, in seed order
  int skipped_seeds = 0;        // seeds found on an earlier branch
  int failed_seeds = 0;         // seeds whose start Newton did not converge
  std::vector<std::string> messages;
  double wall_time = 0.0;
};

// Continues each seed both ways with ContinueEquilibriaBothWays, skipping
// seeds on earlier branches (SeedOnBranch). Seeds outside [p_min, p_max]
// are skipped as failed.
SeededResult ContinueFromSeeds(const VectorField& field, const std::vector<Seed>& seeds,
                               const EquilibriumOptions& options,
                               const ContinuationHooks& hooks = {});

// One test function per switching function h_k of the field (type
// kNonsmooth, named after the switching function): its zero along a branch
// is a crossing of the switching surface, where a piecewise-smooth model's
// Jacobian jumps. Any change of stability in such a step is attributed to
// the crossing (eigenvalue_crossings = -1): a nonsmooth bifurcation.
std::vector<TestFunction> SwitchingTestFunctions(const VectorField& field);

}  // namespace vbif
