// Benchmark of the equilibrium continuation engine on a textbook problem: 500
// PALC steps of a 5-D S-curve (two folds located), with LP/BP detection.
// Reports the median wall time of repeated runs.
#include <algorithm>
#include <cstdio>
#include <string>
#include <vector>

#include "vbif/continuation/equilibrium.h"
#include "vbif/core/vector_field.h"

namespace {

// x0' = lambda + x0 - x0^3, x_i' = x_{i-1} - (1 + i/2) x_i: an S-shaped branch
// with two folds, a chain of stable modes attached.
struct SCurveChain {
  static constexpr int kDim = 5, kNumParams = 1, kNumSwitching = 0;
  std::vector<vbif::VariableInfo> States() const {
    std::vector<vbif::VariableInfo> s;
    for (int i = 0; i < kDim; ++i) {
      std::string name = "x";  // (not "x" + ...: a false -Wrestrict of g++ 12)
      name += std::to_string(i);
      s.push_back({name, "1", ""});
    }
    return s;
  }
  std::vector<vbif::VariableInfo> Params() const { return {{"lambda", "1", ""}}; }
  std::vector<vbif::VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  vbif::EvalStatus Rhs(const vbif::Vec<T, 5>& x, const vbif::Vec<T, 1>& p,
                       vbif::Vec<T, 5>* dx) const {
    (*dx)[0] = p[0] + x[0] - x[0] * x[0] * x[0];
    for (int i = 1; i < kDim; ++i) (*dx)[i] = x[i - 1] - (1.0 + 0.5 * i) * x[i];
    return vbif::EvalStatus::kOk;
  }
  template <class T>
  void Switching(const vbif::Vec<T, 5>&, const vbif::Vec<T, 1>&, vbif::Vec<T, 0>*) const {}
};

}  // namespace

int main() {
  const vbif::VectorField field = vbif::MakeVectorField(SCurveChain{});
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
