#include "vbif/vehicle/control.h"

#include <stdexcept>

#include "vbif/core/vector_field.h"

namespace vbif::vehicle {

Linearization5 Linearize5(const SingleTrack5& car, const Eigen::VectorXd& x, double gamma,
                          double md) {
  if (x.size() != SingleTrack5::kDim || !x.allFinite())
    throw std::invalid_argument("state: need 5 finite values (v, sigma, omega, Omega_r, Omega_f)");
  const Vec<double, 5> xs = x;
  const Vec<double, 2> p(gamma, md);
  Vec<double, 5> f;
  Eigen::Matrix<double, 5, 5> jx;
  Eigen::Matrix<double, 5, 2> jp;
  if (ModelJacobian(car, xs, p, &f, &jx, &jp) != EvalStatus::kOk)
    throw std::invalid_argument("state: the model is undefined there (a wheel and its centre at rest)");
  Linearization5 lin;
  lin.a = jx;
  lin.b = jp;  // the parameters are (gamma, Md): u's order
  lin.f = f;
  return lin;
}

Eigen::MatrixXd DefaultLqrQ() { return Eigen::MatrixXd::Identity(5, 5); }
Eigen::MatrixXd DefaultLqrR() { return 0.5 * Eigen::MatrixXd::Identity(2, 2); }

LqrDesign5 DesignLqr5(const SingleTrack5& car, const Eigen::VectorXd& x, double gamma, double md,
                      const Eigen::MatrixXd& q, const Eigen::MatrixXd& r,
                      const CareOptions& options) {
  LqrDesign5 d;
  d.lin = Linearize5(car, x, gamma, md);
  d.care = SolveLqr(d.lin.a, d.lin.b, q, r, options);
  return d;
}

}  // namespace vbif::vehicle
