// Benchmark of the equilibrium continuation engine on a textbook problem: 500
// PALC steps of a 5-D S-curve (two folds located), with LP/BP detection.
// Reports the median wall time of repeated runs.
#include <algorithm>
#include <cstdio>
#include <string>
#include <vector>

#include "vbif/continuation/equilibrium.h"
#include "vbif/core/vector_field.h"
#include "reference_models.h"

int main() {
  const vbif::VectorField field = vbif::MakeVectorField(vbif::reference::SCurveChain<5>{});
  vbif::EquilibriumOptions o;
  o.param_index = 0;
  o.ds = 0.01;
  o.ds_max = 0.01;
  o.max_steps = 500;
  Eigen::VectorXd x0 = Eigen::VectorXd::Zero(5);
  x0[0] = -1.3;
  std::vector<double> ms;
  vbif::EquilibriumResult r;
  for (int rep = 0; rep < 7; ++rep) {
    r = vbif::ContinueEquilibria(field, x0, Eigen::VectorXd::Constant(1, -1.0), o);
    ms.push_back(1e3 * r.diagnostics.wall_time);
  }
  std::sort(ms.begin(), ms.end());
  int folds = 0;
  for (const auto& sp : r.branch.special_points) folds += sp.type == vbif::PointType::kFold;
  std::printf("continuation_scurve: %zu points, %d folds, %d corrector solves, median %.2f ms (min %.2f)\n",
              r.branch.points.size(), folds, r.diagnostics.corrector_solves, ms[ms.size() / 2], ms[0]);
  return folds == 2 ? 0 : 1;
}
