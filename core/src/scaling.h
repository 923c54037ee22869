// Internal helpers shared by the Newton solvers (newton.cc, kinsol.cc): the
// scaling convention of NewtonOptions/KinsolOptions (typical magnitudes).
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

namespace vbif::internal {

inline bool Positive(double v) { return std::isfinite(v) && v > 0.0; }

// Scaled inf-norm max_i |v_i| / s_i.
inline double ScaledInfNorm(const Eigen::VectorXd& v, const Eigen::VectorXd& s) {
  return v.size() == 0 ? 0.0 : (v.array().abs() / s.array()).maxCoeff();
}

// The scale vector `scale` (ones if empty) for n unknowns; `field` names the
// option ("NewtonOptions.x_scale") in the error for a wrong size.
inline Eigen::VectorXd ResolveScale(const Eigen::VectorXd& scale, Eigen::Index n,
                                    const std::string& field) {
  if (scale.size() == 0) return Eigen::VectorXd::Ones(n);
  if (scale.size() != n) {
    std::ostringstream os;
    os << field << " has size " << scale.size() << ", expected " << n;
    throw std::invalid_argument(os.str());
  }
  return scale;
}

}  // namespace vbif::internal
