// VectorField: the type-erased view of a Model that the numerical engine works
// on (dimension, f, exact J_x and J_p by forward-mode AD, names, switching
// functions). Copyable, immutable and re-entrant: batch runs share one.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "vbif/core/dual.h"
#include "vbif/core/model.h"
#include "vbif/core/newton.h"

namespace vbif {

class VectorField {
 public:
  using VectorXd = Eigen::VectorXd;
  using MatrixXd = Eigen::MatrixXd;

  int dim() const { return dim_; }
  int num_params() const { return num_params_; }
  int num_switching() const { return num_switching_; }
  const std::vector<VariableInfo>& states() const { return states_; }
  const std::vector<VariableInfo>& params() const { return params_; }
  const std::vector<VariableInfo>& switching_names() const { return switching_names_; }

  // f(x, p). On kUndefined *f is left unchanged.
  EvalStatus F(const VectorXd& x, const VectorXd& p, VectorXd* f) const { return f_(x, p, f); }

  // f, J_x = df/dx and J_p = df/dp, exact (forward-mode AD). jp may be null.
  EvalStatus Jacobian(const VectorXd& x, const VectorXd& p, VectorXd* f, MatrixXd* jx,
                      MatrixXd* jp = nullptr) const {
    return jac_(x, p, f, jx, jp);
  }

  // The collocation's hot path: f (n), J_x row-major (n x n) and the column
  // df/dp_k (n, k in [0, num_params())) at (x[0..n), p), exact, in one AD
  // pass over the n state directions and p_k alone (the same values as
  // Jacobian's), without allocation.
  EvalStatus JacobianColumn(const double* x, const VectorXd& p, int k, double* f, double* jx,
                            double* jpk) const {
    return jac_col_(x, p, k, f, jx, jpk);
  }

  // The switching functions h_k(x, p).
  void Switching(const VectorXd& x, const VectorXd& p, VectorXd* h) const { sw_(x, p, h); }

  // The model's standstills (optional, Model::Standstills): linear maps
  // z = P x, one m x n matrix P each at the parameters p, near whose zero
  // set the field depends on the direction of z only (a tire at its wheel's
  // standstill: its slips are ratios of velocities that vanish together),
  // so that the field is not Lipschitz at z = 0 (|J| ~ 1 / |z|). Empty for
  // a model without them.
  std::vector<MatrixXd> Standstills(const VectorXd& p) const {
    return standstills_ ? standstills_(p) : std::vector<MatrixXd>{};
  }

  // Index of a state or parameter by name, or -1.
  int StateIndex(const std::string& name) const;
  int ParamIndex(const std::string& name) const;

  template <Model M>
  friend VectorField MakeVectorField(M model);

 private:
  int dim_ = 0, num_params_ = 0, num_switching_ = 0;
  std::vector<VariableInfo> states_, params_, switching_names_;
  std::function<EvalStatus(const VectorXd&, const VectorXd&, VectorXd*)> f_;
  std::function<EvalStatus(const VectorXd&, const VectorXd&, VectorXd*, MatrixXd*, MatrixXd*)> jac_;
  std::function<EvalStatus(const double*, const VectorXd&, int, double*, double*, double*)> jac_col_;
  std::function<void(const VectorXd&, const VectorXd&, VectorXd*)> sw_;
  std::function<std::vector<MatrixXd>(const VectorXd&)> standstills_;
};

// Exact Jacobians of a model at (x, p): one AD pass over kDim + kNumParams
// directions.
template <Model M>
EvalStatus ModelJacobian(const M& model, const Vec<double, M::kDim>& x,
                         const Vec<double, M::kNumParams>& p, Vec<double, M::kDim>* f,
                         Eigen::Matrix<double, M::kDim, M::kDim>* jx,
                         Eigen::Matrix<double, M::kDim, M::kNumParams>* jp) {
  constexpr int n = M::kDim, np = M::kNumParams;
  // The gradient padded to an even length: Eigen vectorises fixed sizes
  // that are multiples of its packet (two doubles), and the padding stays 0.
  using D = Dual<(n + np + 1) / 2 * 2>;
  Vec<D, n> xd;
  Vec<D, np> pd;
  for (int i = 0; i < n; ++i) xd[i] = D::Variable(x[i], i);
  for (int i = 0; i < np; ++i) pd[i] = D::Variable(p[i], n + i);
  Vec<D, n> fd;
  const EvalStatus s = model.template Rhs<D>(xd, pd, &fd);
  if (s != EvalStatus::kOk) return s;
  for (int i = 0; i < n; ++i) {
    if (f) (*f)[i] = fd[i].value();
    if (jx) jx->row(i) = fd[i].grad().template head<n>().transpose();
    if (jp) jp->row(i) = fd[i].grad().template segment<np>(n).transpose();
  }
  return EvalStatus::kOk;
}

// f, J_x and df/dp_k alone: derivatives in the n state directions and p_k
// (the other parameters enter as constants), the same values as
// ModelJacobian's (each derivative direction is computed on its own).
template <Model M>
EvalStatus ModelJacobianColumn(const M& model, const Vec<double, M::kDim>& x,
                               const Vec<double, M::kNumParams>& p, int k,
                               Vec<double, M::kDim>* f, Eigen::Matrix<double, M::kDim, M::kDim>* jx,
                               Vec<double, M::kDim>* jpk) {
  constexpr int n = M::kDim, np = M::kNumParams;
  using D = Dual<(n + 2) / 2 * 2>;  // padded to even, as in ModelJacobian
  Vec<D, n> xd;
  Vec<D, np> pd;
  for (int i = 0; i < n; ++i) xd[i] = D::Variable(x[i], i);
  for (int i = 0; i < np; ++i) pd[i] = i == k ? D::Variable(p[i], n) : D(p[i]);
  Vec<D, n> fd;
  const EvalStatus s = model.template Rhs<D>(xd, pd, &fd);
  if (s != EvalStatus::kOk) return s;
  for (int i = 0; i < n; ++i) {
    (*f)[i] = fd[i].value();
    jx->row(i) = fd[i].grad().template head<n>().transpose();
    (*jpk)[i] = fd[i].grad()[n];
  }
  return EvalStatus::kOk;
}

// f(x, p) and J_x alone: derivatives in the n state directions only (the
// parameters enter as constants), the same values as ModelJacobian's.
template <Model M>
EvalStatus ModelStateJacobian(const M& model, const Vec<double, M::kDim>& x,
                              const Vec<double, M::kNumParams>& p, Vec<double, M::kDim>* f,
                              Eigen::Matrix<double, M::kDim, M::kDim>* jx) {
  constexpr int n = M::kDim, np = M::kNumParams;
  using D = Dual<n>;
  Vec<D, n> xd;
  Vec<D, np> pd;
  for (int i = 0; i < n; ++i) xd[i] = D::Variable(x[i], i);
  for (int i = 0; i < np; ++i) pd[i] = D(p[i]);
  Vec<D, n> fd;
  const EvalStatus s = model.template Rhs<D>(xd, pd, &fd);
  if (s != EvalStatus::kOk) return s;
  for (int i = 0; i < n; ++i) {
    if (f) (*f)[i] = fd[i].value();
    if (jx) jx->row(i) = fd[i].grad().transpose();
  }
  return EvalStatus::kOk;
}

// The steady-state residual x -> f(x, p) of a model at fixed parameters, with
// its exact Jacobian J_x, for the Newton solvers. Captures the model by
// reference: it must outlive the function.
template <Model M>
ResidualFn ModelResidual(const M& model, const Vec<double, M::kNumParams>& p) {
  constexpr int n = M::kDim;
  return [&model, p](const Eigen::VectorXd& x, Eigen::VectorXd* fx, Eigen::MatrixXd* jx) {
    Vec<double, n> fv;
    Eigen::Matrix<double, n, n> a;
    if (ModelStateJacobian(model, Vec<double, n>(x), p, &fv, jx ? &a : nullptr) !=
        EvalStatus::kOk)
      return false;
    *fx = fv;
    if (jx) *jx = a;
    return true;
  };
}

template <Model M>
VectorField MakeVectorField(M model) {
  constexpr int n = M::kDim, np = M::kNumParams, ns = M::kNumSwitching;
  auto m = std::make_shared<const M>(std::move(model));
  VectorField vf;
  vf.dim_ = n;
  vf.num_params_ = np;
  vf.num_switching_ = ns;
  vf.states_ = m->States();
  vf.params_ = m->Params();
  vf.switching_names_ = m->SwitchingNames();
  vf.f_ = [m](const Eigen::VectorXd& x, const Eigen::VectorXd& p, Eigen::VectorXd* f) {
    Vec<double, n> fx;
    const EvalStatus s = m->template Rhs<double>(x, p, &fx);
    if (s == EvalStatus::kOk) *f = fx;
    return s;
  };
  vf.jac_ = [m](const Eigen::VectorXd& x, const Eigen::VectorXd& p, Eigen::VectorXd* f,
                Eigen::MatrixXd* jx, Eigen::MatrixXd* jp) {
    Vec<double, n> fx;
    Eigen::Matrix<double, n, n> a;
    Eigen::Matrix<double, n, np> b;
    const EvalStatus s = ModelJacobian(*m, Vec<double, n>(x), Vec<double, np>(p), &fx, &a, &b);
    if (s != EvalStatus::kOk) return s;
    if (f) *f = fx;
    if (jx) *jx = a;
    if (jp) *jp = b;
    return s;
  };
  vf.jac_col_ = [m](const double* x, const Eigen::VectorXd& p, int k, double* f, double* jx,
                    double* jpk) {
    Vec<double, n> fx, jk;
    Eigen::Matrix<double, n, n> a;
    const EvalStatus s = ModelJacobianColumn(*m, Eigen::Map<const Vec<double, n>>(x),
                                             Vec<double, np>(p), k, &fx, &a, &jk);
    if (s != EvalStatus::kOk) return s;
    for (int i = 0; i < n; ++i) {
      f[i] = fx[i];
      jpk[i] = jk[i];
      for (int j = 0; j < n; ++j) jx[i * n + j] = a(i, j);
    }
    return s;
  };
  vf.sw_ = [m](const Eigen::VectorXd& x, const Eigen::VectorXd& p, Eigen::VectorXd* h) {
    Vec<double, ns> hv;
    m->template Switching<double>(Vec<double, n>(x), Vec<double, np>(p), &hv);
    *h = hv;
  };
  if constexpr (requires(const M& mm, const Vec<double, np>& pp) {
                  { mm.Standstills(pp) } -> std::convertible_to<std::vector<Eigen::MatrixXd>>;
                }) {
    vf.standstills_ = [m](const Eigen::VectorXd& p) { return m->Standstills(Vec<double, np>(p)); };
  }
  return vf;
}

}  // namespace vbif
