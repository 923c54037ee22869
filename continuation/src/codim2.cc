#include "vbif/continuation/codim2.h"

#include <cmath>
#include <limits>
#include <stdexcept>

#include "codim2_internal.h"
#include "vbif/core/eigen_instances.h"

namespace vbif {

bool Codim2CurveOptions::IsValid(std::string* error) const {
  const auto fail = [&](const char* what) {
    if (error) *error = what;
    return false;
  };
  if (!(std::isfinite(ds_min) && ds_min > 0.0)) return fail("ds_min must be finite and > 0");
  if (!(std::isfinite(ds_max) && ds_max >= ds_min)) return fail("ds_max must be finite and >= ds_min");
  if (!(ds >= ds_min && ds <= ds_max)) return fail("ds must lie in [ds_min, ds_max]");
  if (max_steps < 1) return fail("max_steps must be >= 1");
  if (std::isnan(pa_min) || std::isnan(pa_max) || !(pa_min < pa_max))
    return fail("pa_min must be < pa_max");
  if (std::isnan(pb_min) || std::isnan(pb_max) || !(pb_min < pb_max))
    return fail("pb_min must be < pb_max");
  if (direction != 1 && direction != -1) return fail("direction must be +1 or -1");
  return internal::NestedValid(newton, "newton", error) &&
         internal::NestedValid(differences, "differences", error);
}

namespace internal {

JacobianDifferences::JacobianDifferences(const VectorField& vf, const MultilinearOptions& o)
    : vf_(vf), o_(o) {
  step_ = o_.b_step > 0.0 ? o_.b_step : std::cbrt(std::numeric_limits<double>::epsilon());
}

bool JacobianDifferences::Directional(const Eigen::VectorXd& x, const Eigen::VectorXd& p,
                                      const Eigen::VectorXd& v, Eigen::MatrixXd* dj,
                                      Eigen::MatrixXd* djp) const {
  const Eigen::Index n = x.size();
  const Eigen::VectorXd scale = o_.x_scale.size() == n ? Eigen::VectorXd(o_.x_scale)
                                                       : Eigen::VectorXd(x.cwiseAbs().cwiseMax(1.0));
  const double nv = (v.array().abs() / scale.array()).maxCoeff();
  if (!(nv > 0.0)) {
    dj->setZero(n, n);
    if (djp) djp->setZero(n, p.size());
    return true;
  }
  const double t = step_ / nv;
  Eigen::MatrixXd jp1, jm1, pp1, pm1;
  if (vf_.Jacobian(x + t * v, p, nullptr, &jp1, djp ? &pp1 : nullptr) != EvalStatus::kOk ||
      vf_.Jacobian(x - t * v, p, nullptr, &jm1, djp ? &pm1 : nullptr) != EvalStatus::kOk)
    return false;
  *dj = (jp1 - jm1) / (2.0 * t);
  if (djp) *djp = (pp1 - pm1) / (2.0 * t);
  return dj->allFinite() && (!djp || djp->allFinite());
}

bool NullVector(const Eigen::MatrixXd& jac, Eigen::VectorXd* t) {
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(jac, Eigen::ComputeFullV);
  const Eigen::VectorXd& s = svd.singularValues();
  if (!(s[s.size() - 1] > 1e-12 * s[0])) return false;
  *t = svd.matrixV().col(jac.cols() - 1);
  return t->allFinite();
}

BoundClip ClipStepToBounds(const ResidualFn& residual, const Eigen::VectorXd& u0, int ia, int ib,
                           const Codim2CurveOptions& options, const NewtonOptions& newton,
                           Eigen::VectorXd* u1) {
  double theta = 2.0;
  int k_bound = -1;
  double bound_value = 0.0;
  const auto check = [&](int k, double lo, double hi) {
    const double p0 = u0[k], p1 = (*u1)[k];
    for (double b : {lo, hi}) {
      if (!std::isfinite(b)) continue;
      const bool crossed = (b == lo) ? (p1 < b && p0 >= b) : (p1 > b && p0 <= b);
      if (!crossed) continue;
      const double th = (b - p0) / (p1 - p0);
      if (th < theta) {
        theta = th;
        k_bound = k;
        bound_value = b;
      }
    }
  };
  check(ia, options.pa_min, options.pa_max);
  check(ib, options.pb_min, options.pb_max);
  if (k_bound < 0) return BoundClip::kInside;
  Eigen::VectorXd ub = u0 + theta * (*u1 - u0);
  ub[k_bound] = bound_value;
  const Eigen::VectorXd e = Eigen::VectorXd::Unit(u0.size(), k_bound);
  const NewtonResult nb = SolveBorderedNewton(residual, ub, e, ub, newton);
  if (!nb.converged()) return BoundClip::kFailed;
  *u1 = nb.x;
  (*u1)[k_bound] = bound_value;  // exact up to the corrector's last step
  return BoundClip::kOnBound;
}

void CheckParameterPair(const VectorField& vf, int param_a, int param_b) {
  if (param_a < 0 || param_a >= vf.num_params())
    throw std::invalid_argument("param_a out of range");
  if (param_b < 0 || param_b >= vf.num_params())
    throw std::invalid_argument("param_b out of range");
  if (param_a == param_b) throw std::invalid_argument("param_a and param_b must differ");
}

}  // namespace internal
}  // namespace vbif
