#include "vbif/continuation/seeding.h"

#include <chrono>
#include <cmath>

#include "vbif/core/eigen_instances.h"
#include "vbif/core/newton.h"

namespace vbif {

bool SeedOnBranch(const VectorField& field, const Branch& branch, const Eigen::VectorXd& x,
                  const Eigen::VectorXd& params, double tol) {
  const int k = branch.param_index;
  const double p = params[k];
  const double scale = 1.0 + x.cwiseAbs().maxCoeff();
  const ResidualFn fn = [&field, &params](const Eigen::VectorXd& y, Eigen::VectorXd* f,
                                          Eigen::MatrixXd* j) {
    return field.Jacobian(y, params, f, j) == EvalStatus::kOk;
  };
  for (size_t i = 0; i + 1 < branch.points.size(); ++i) {
    const BranchPoint& a = branch.points[i];
    const BranchPoint& b = branch.points[i + 1];
    const double lo = std::min(a.param, b.param), hi = std::max(a.param, b.param);
    if (p < lo || p > hi) continue;
    const double t = hi > lo ? (p - a.param) / (b.param - a.param) : 0.0;
    const Eigen::VectorXd guess = a.x + t * (b.x - a.x);
    // Cheap rejection: far from the segment's chord, it is another branch.
    if ((guess - x).cwiseAbs().maxCoeff() > 10.0 * (a.x - b.x).cwiseAbs().maxCoeff() + tol * scale)
      continue;
    const NewtonResult nr = SolveNewton(fn, guess);
    if (nr.converged() && (nr.x - x).cwiseAbs().maxCoeff() <= tol * scale) return true;
  }
  return false;
}

SeededResult ContinueFromSeeds(const VectorField& field, const std::vector<Seed>& seeds,
                               const EquilibriumOptions& options,
                               const ContinuationHooks& hooks) {
  const auto t0 = std::chrono::steady_clock::now();
  SeededResult out;
  const int k = options.param_index >= 0 ? options.param_index : field.ParamIndex(options.param_name);
  for (size_t i = 0; i < seeds.size(); ++i) {
    const Seed& s = seeds[i];
    if (k < 0 || s.params[k] < options.p_min || s.params[k] > options.p_max) {
      ++out.failed_seeds;
      out.messages.push_back("seed " + std::to_string(i) + ": outside the parameter range");
      continue;
    }
    bool known = false;
    for (const SeededRun& r : out.runs)
      if (SeedOnBranch(field, r.result.branch, s.x, s.params)) known = true;
    if (known) {
      ++out.skipped_seeds;
      continue;
    }
    SeededRun run;
    run.seed_index = static_cast<int>(i);
    run.result = ContinueEquilibriaBothWays(field, s.x, s.params, options, hooks);
    if (run.result.status == ContinuationStatus::kStartFailed) {
      ++out.failed_seeds;
      out.messages.push_back("seed " + std::to_string(i) + ": " + run.result.message);
      continue;
    }
    out.runs.push_back(std::move(run));
  }
  out.wall_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

std::vector<TestFunction> SwitchingTestFunctions(const VectorField& field) {
  std::vector<TestFunction> out;
  for (int i = 0; i < field.num_switching(); ++i) {
    TestFunction t;
    t.type = PointType::kNonsmooth;
    t.name = field.switching_names()[static_cast<size_t>(i)].name;
    t.eigenvalue_crossings = -1;
    t.value = [i](const PointData& d) {
      Eigen::VectorXd h;
      d.field->Switching(d.x, d.params, &h);
      return h[i];
    };
    // The one-sided Jacobians: at u -+ delta t along the unit tangent, with
    // delta far above rounding and far below the branch's curvature scale.
    t.refine = [](const PointData& d, SpecialPoint* sp) {
      const Eigen::Index n = d.x.size();
      const double delta = 1e-7 * (1.0 + d.x.cwiseAbs().maxCoeff());
      for (int side : {-1, 1}) {
        Eigen::VectorXd x = d.x + side * delta * d.tangent.head(n);
        Eigen::VectorXd p = d.params;
        p[d.param_index] += side * delta * d.tangent[n];
        Eigen::VectorXd f;
        Eigen::MatrixXd j;
        if (d.field->Jacobian(x, p, &f, &j) != EvalStatus::kOk) continue;
        Eigen::EigenSolver<Eigen::MatrixXd> es(j, false);
        (side < 0 ? sp->eigenvalues_before : sp->eigenvalues_after) = es.eigenvalues();
      }
      return true;
    };
    out.push_back(t);
  }
  return out;
}

}  // namespace vbif
