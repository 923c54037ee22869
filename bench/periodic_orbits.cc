// Benchmark of the periodic-orbit engine: orbits of a 5-D system (a Hopf
// normal form driving a stable linear chain of three states) continued from
// the Hopf point with ntst = 80, ncol = 4, PD/LPC/NS detection on. Reports
// the median wall time per continuation step (corrector, tangent and Floquet
// multipliers included) over repeated runs, with the Newton corrector and
// with the chord iteration (PeriodicOptions::chord).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include "vbif/continuation/hopf.h"
#include "vbif/continuation/periodic.h"
#include "vbif/core/vector_field.h"

namespace {

struct NormalFormChain {
  static constexpr int kDim = 5, kNumParams = 1, kNumSwitching = 1;
  std::vector<vbif::VariableInfo> States() const {
    return {{"x", "1", ""}, {"y", "1", ""}, {"z1", "1", ""}, {"z2", "1", ""}, {"z3", "1", ""}};
  }
  std::vector<vbif::VariableInfo> Params() const { return {{"mu", "1", ""}}; }
  std::vector<vbif::VariableInfo> SwitchingNames() const { return {{"z3_minus_limit", "1", ""}}; }
  template <class T>
  vbif::EvalStatus Rhs(const vbif::Vec<T, 5>& x, const vbif::Vec<T, 1>& p,
                       vbif::Vec<T, 5>* dx) const {
    const T r2 = x[0] * x[0] + x[1] * x[1];
    (*dx)[0] = p[0] * x[0] - x[1] - (x[0] + 0.3 * x[1]) * r2;
    (*dx)[1] = x[0] + p[0] * x[1] + (0.3 * x[0] - x[1]) * r2;
    (*dx)[2] = x[0] * x[0] - 2.0 * x[2];
    (*dx)[3] = x[2] - 3.0 * x[3] + x[1];
    (*dx)[4] = x[3] * x[3] - 0.5 * x[4];
    return vbif::EvalStatus::kOk;
  }
  template <class T>
  void Switching(const vbif::Vec<T, 5>& x, const vbif::Vec<T, 1>&, vbif::Vec<T, 1>* h) const {
    (*h)[0] = x[4] - 0.05;
  }
};

}  // namespace

int main() {
  const vbif::VectorField vf = vbif::MakeVectorField(NormalFormChain{});
  const vbif::HopfResult h =
      vbif::LocateHopf(vf, Eigen::VectorXd::Zero(5), Eigen::VectorXd::Constant(1, 0.05), 0);
  if (h.status != vbif::HopfStatus::kConverged) {
    std::printf("periodic_orbits: Hopf location failed: %s\n", h.message.c_str());
    return 1;
  }
  vbif::PeriodicOptions o;
  o.param_index = 0;
  o.ntst = 80;
  o.ncol = 4;
  o.ds = 0.02;
  o.ds_max = 0.02;  // fixed steps: the time per step is what is measured
  o.max_steps = 100;
  // Newton (the default corrector), then the chord iteration.
  bool all_steps = true;
  for (const bool chord : {false, true}) {
    o.chord = chord;
    std::vector<double> per_step;
    vbif::PeriodicResult r;
    for (int rep = 0; rep < 5; ++rep) {
      r = vbif::ContinueOrbitsFromHopf(vf, h, o);
      per_step.push_back(1e3 * r.diagnostics.wall_time / std::max(1, r.diagnostics.steps));
    }
    std::sort(per_step.begin(), per_step.end());
    const vbif::PeriodicDiagnostics& d = r.diagnostics;
    std::printf(
        "periodic_orbits (%s): n = 5, ntst = 80, ncol = 4: %d steps to mu = %.4f, %d iterations, "
        "%d Jacobians, %zu special points, median %.3f ms per step (min %.3f)\n",
        chord ? "chord" : "Newton", d.steps, r.branch.points.back().param, d.newton_iterations,
        d.jacobian_evaluations, r.branch.special_points.size(), per_step[per_step.size() / 2],
        per_step[0]);
    all_steps = all_steps && d.steps == o.max_steps;
  }
  return all_steps ? 0 : 1;
}
