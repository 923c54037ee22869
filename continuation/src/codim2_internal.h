// Internal helpers shared by the two-parameter continuations fold_curve.cc and
// hopf_curve.cc (not installed).
#pragma once

#include <Eigen/Core>
#include <string>

#include "vbif/continuation/codim2.h"
#include "vbif/continuation/hopf.h"
#include "vbif/core/eigen_instances.h"
#include "vbif/core/newton.h"
#include "vbif/core/vector_field.h"

namespace vbif::internal {

// Directional derivatives of the exact Jacobian: d/dt J_x(x + t v) and
// d/dt J_p(x + t v) by central differences, with the perturbation scaled as
// in MultilinearOptions (max_i |t v_i| / x_scale_i = b_step, eps^(1/3) by
// default; x_scale empty: max(1, |x_i|)). By the symmetry of D^2 f,
// D J_x[v] u = B(v, u) = B(u, v).
class JacobianDifferences {
 public:
  JacobianDifferences(const VectorField& vf, const MultilinearOptions& o);
  // *dj = d J_x / dt, and *djp = d J_p / dt unless djp is null. False if the
  // field is undefined at x +- t v or a derivative is not finite.
  bool Directional(const Eigen::VectorXd& x, const Eigen::VectorXd& p, const Eigen::VectorXd& v,
                   Eigen::MatrixXd* dj, Eigen::MatrixXd* djp) const;

 private:
  const VectorField& vf_;
  MultilinearOptions o_;
  double step_;
};

// The unit null vector of a full-rank m x (m + 1) Jacobian (the curve's
// tangent, up to sign) by SVD; false if the smallest singular value is below
// 1e-12 of the largest (no unique tangent) or the vector is not finite.
bool NullVector(const Eigen::MatrixXd& jac, Eigen::VectorXd* t);

// The tangent at u of the curve sys.Residual(u) = 0 (up to sign).
template <class System>
bool Tangent(const System& sys, const Eigen::VectorXd& u, Eigen::VectorXd* t) {
  Eigen::VectorXd g;
  Eigen::MatrixXd jac;
  return sys.Residual(u, &g, &jac) && NullVector(jac, t);
}

// True if the nested options o are valid; otherwise false with *error =
// "<name>.<what o's IsValid says>".
template <class Options>
bool NestedValid(const Options& o, const char* name, std::string* error) {
  std::string sub;
  if (o.IsValid(&sub)) return true;
  if (error) *error = std::string(name) + "." + sub;
  return false;
}

// The bounds of a step u0 -> *u1 of a two-parameter curve with p_a = u[ia],
// p_b = u[ib]. If the step crosses a bound of options (pa_min, ..., pb_max),
// the curve is re-solved on the first bound crossed (Newton with the bordering
// row e_k, from the linear interpolation) and *u1 becomes that point, with
// u[k] set exactly to the bound.
enum class BoundClip {
  kInside,   // no bound crossed, *u1 unchanged
  kOnBound,  // *u1 is the curve's point on the bound: the run's last point
  kFailed,   // the re-solve failed (*u1 unchanged): treat the step as failed
};
BoundClip ClipStepToBounds(const ResidualFn& residual, const Eigen::VectorXd& u0, int ia, int ib,
                           const Codim2CurveOptions& options, const NewtonOptions& newton,
                           Eigen::VectorXd* u1);

// Throws std::invalid_argument unless param_a and param_b are two distinct
// parameter indices of vf.
void CheckParameterPair(const VectorField& vf, int param_a, int param_b);

}  // namespace vbif::internal
