#include "vbif/core/newton.h"
#include "scaling.h"

#include <algorithm>
#include <cmath>
#include <deque>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <utility>

#include "vbif/core/eigen_instances.h"

namespace vbif {
namespace {

using internal::Positive;
using internal::ResolveScale;
using internal::ScaledInfNorm;

constexpr double kInf = std::numeric_limits<double>::infinity();

bool NonNegative(double v) { return std::isfinite(v) && v >= 0.0; }



// Square dense solve with singularity detection. Returns false if singular.
bool SolveSquare(const Eigen::MatrixXd& m, const Eigen::VectorXd& rhs, double singular_rcond,
                 Eigen::VectorXd* z, double* rcond) {
  Eigen::PartialPivLU<Eigen::MatrixXd> lu(m);
  const double min_pivot = lu.matrixLU().diagonal().cwiseAbs().minCoeff();
  *rcond = min_pivot > 0.0 ? lu.rcond() : 0.0;
  if (!(*rcond >= singular_rcond)) return false;  // also catches NaN
  *z = lu.solve(rhs);
  return z->allFinite();
}

// The augmented system the Newton loop works on: eval gives the N residuals
// and the N x N Jacobian; solve returns the scaled Newton direction.
struct NewtonSystem {
  std::function<bool(const Eigen::VectorXd&, Eigen::VectorXd*, Eigen::MatrixXd*)> eval;
  std::function<bool(const Eigen::MatrixXd&, const Eigen::VectorXd&, Eigen::VectorXd*, double*)>
      solve;
};

NewtonResult RunNewton(const NewtonSystem& sys, Eigen::VectorXd x, const Eigen::VectorXd& xs,
                       const Eigen::VectorXd& fs, const NewtonOptions& opt) {
  NewtonResult r;
  const Eigen::Index n = x.size();
  Eigen::VectorXd f(n), ft(n), dz(n), dx(n), xt(n);
  Eigen::MatrixXd jac(n, n), jt(n, n), js(n, n);

  auto evaluate = [&](const Eigen::VectorXd& at, Eigen::VectorXd* fv, Eigen::MatrixXd* jv) {
    ++r.function_evaluations;
    ++r.jacobian_evaluations;
    return sys.eval(at, fv, jv);
  };
  auto phi = [&](const Eigen::VectorXd& fv) {
    return 0.5 * (fv.array() / fs.array()).square().sum();
  };

  r.x = x;
  if (!evaluate(x, &f, &jac)) {
    r.status = NewtonStatus::kUndefined;
    r.residual_norm = kInf;
    r.message = "residual undefined at the initial point";
    return r;
  }
  double fnorm = ScaledInfNorm(f, fs);
  r.residual_norm = fnorm;
  r.residual_history.push_back(fnorm);
  const double res_tol = opt.residual_abs_tol + opt.residual_rel_tol * fnorm;
  std::deque<double> merit = {phi(f)};  // merits of the last nonmonotone_window iterates
  if (fnorm <= res_tol) {
    r.status = NewtonStatus::kConverged;
    r.message = "initial point satisfies the residual tolerance";
    return r;
  }

  for (int it = 1; it <= opt.max_iterations; ++it) {
    r.iterations = it;
    // Scaled Jacobian D_f^{-1} J D_x, so that rcond and step norms are scale free.
    js = fs.cwiseInverse().asDiagonal() * jac * xs.asDiagonal();
    const Eigen::VectorXd rhs = -(f.array() / fs.array()).matrix();
    double rcond = 0.0;
    if (!sys.solve(js, rhs, &dz, &rcond)) {
      r.status = NewtonStatus::kSingularJacobian;
      std::ostringstream os;
      os << "singular Jacobian at iteration " << it << " (rcond " << rcond << ", ||F|| " << fnorm
         << ")";
      r.message = os.str();
      return r;
    }
    double step = dz.lpNorm<Eigen::Infinity>();
    double shorten = 1.0;
    if (step > opt.max_step) {
      shorten = opt.max_step / step;
      dz *= shorten;
      step = opt.max_step;
    }
    dx = xs.cwiseProduct(dz);
    const double step_tol = opt.step_abs_tol + opt.step_rel_tol * ScaledInfNorm(x, xs);

    // A negligible full step at a small residual: converged by the step test,
    // even if roundoff keeps the residual above residual_abs_tol.
    if (shorten == 1.0 && step <= step_tol && fnorm <= opt.step_residual_tol) {
      xt = x + dx;
      if (evaluate(xt, &ft, &jt) && ScaledInfNorm(ft, fs) <= opt.step_residual_tol) {
        x = xt;
        f = ft;
        fnorm = ScaledInfNorm(f, fs);
      }
      r.x = x;
      r.residual_norm = fnorm;
      r.step_norm = step;
      r.residual_history.push_back(fnorm);
      r.status = NewtonStatus::kConverged;
      r.message = "step tolerance met";
      return r;
    }

    // Backtracking on phi = 0.5 ||D_f^{-1} F||_2^2; along the Newton direction
    // the slope is -2 phi (times the shortening factor).
    const double phi0 = phi(f);
    const double slope = -2.0 * phi0 * shorten;
    const double phi_ref = *std::max_element(merit.begin(), merit.end());
    double lambda = 1.0;
    bool last_undefined = false;
    bool accepted = false;
    while (lambda >= opt.min_damping) {
      xt = x + lambda * dx;
      if (evaluate(xt, &ft, &jt)) {
        last_undefined = false;
        const double phit = phi(ft);
        if (phit <= phi_ref + opt.armijo * lambda * slope) {
          accepted = true;
          break;
        }
        // Minimiser of the quadratic through phi0, slope and phit, kept in
        // [0.1, 0.5] lambda (phit is finite: non-finite values are undefined).
        const double denom = 2.0 * (phit - phi0 - slope * lambda);
        double next = denom > 0.0 ? -slope * lambda * lambda / denom : 0.5 * lambda;
        lambda = std::clamp(next, 0.1 * lambda, 0.5 * lambda);
      } else {
        last_undefined = true;
        lambda *= 0.5;
      }
      ++r.backtracks;
    }
    if (!accepted) {
      r.status = last_undefined ? NewtonStatus::kUndefined : NewtonStatus::kDiverged;
      std::ostringstream os;
      os << "line search failed at iteration " << it << ": "
         << (last_undefined ? "residual undefined along the Newton direction"
                            : "no sufficient decrease of ||F||")
         << " (||F|| " << fnorm << ")";
      r.message = os.str();
      return r;
    }
    x.swap(xt);
    f.swap(ft);
    jac.swap(jt);
    fnorm = ScaledInfNorm(f, fs);
    merit.push_back(phi(f));
    if (static_cast<int>(merit.size()) > opt.nonmonotone_window) merit.pop_front();
    r.x = x;
    r.residual_norm = fnorm;
    r.step_norm = lambda * step;
    r.residual_history.push_back(fnorm);
    if (fnorm <= res_tol) {
      r.status = NewtonStatus::kConverged;
      r.message = "residual tolerance met";
      return r;
    }
    if (ScaledInfNorm(x, xs) > opt.divergence_limit) {
      r.status = NewtonStatus::kDiverged;
      r.message = "iterate exceeded divergence_limit";
      return r;
    }
  }
  r.status = NewtonStatus::kMaxIterations;
  std::ostringstream os;
  os << "no convergence in " << opt.max_iterations << " iterations (||F|| " << fnorm << ")";
  r.message = os.str();
  return r;
}

void ThrowIfInvalid(const NewtonOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw std::invalid_argument(error);
}

[[noreturn]] void ThrowSize(const char* what, Eigen::Index got, Eigen::Index want) {
  std::ostringstream os;
  os << what << " has size " << got << ", expected " << want;
  throw std::invalid_argument(os.str());
}

// Calls the user's residual and checks its sizes and finiteness.
bool CallResidual(const ResidualFn& residual, const Eigen::VectorXd& x, Eigen::Index n_eq,
                  Eigen::VectorXd* f, Eigen::MatrixXd* jac) {
  if (!residual(x, f, jac)) return false;
  if (f->size() != n_eq) ThrowSize("residual f", f->size(), n_eq);
  if (jac && (jac->rows() != n_eq || jac->cols() != x.size())) {
    std::ostringstream os;
    os << "residual Jacobian is " << jac->rows() << " x " << jac->cols() << ", expected " << n_eq
       << " x " << x.size();
    throw std::invalid_argument(os.str());
  }
  return f->allFinite() && (!jac || jac->allFinite());
}

}  // namespace

const char* ToString(NewtonStatus status) {
  switch (status) {
    case NewtonStatus::kConverged:
      return "converged";
    case NewtonStatus::kMaxIterations:
      return "max_iterations";
    case NewtonStatus::kSingularJacobian:
      return "singular_jacobian";
    case NewtonStatus::kUndefined:
      return "undefined";
    case NewtonStatus::kDiverged:
      return "diverged";
    case NewtonStatus::kSolverError:
      return "solver_error";
  }
  return "unknown";
}

bool NewtonOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& msg) {
    if (error) *error = "NewtonOptions." + msg;
    return false;
  };
  if (max_iterations < 1) return fail("max_iterations must be >= 1");
  if (!NonNegative(residual_abs_tol)) return fail("residual_abs_tol must be finite and >= 0");
  if (!NonNegative(residual_rel_tol)) return fail("residual_rel_tol must be finite and >= 0");
  if (!NonNegative(step_abs_tol)) return fail("step_abs_tol must be finite and >= 0");
  if (!NonNegative(step_rel_tol)) return fail("step_rel_tol must be finite and >= 0");
  if (!NonNegative(step_residual_tol)) return fail("step_residual_tol must be finite and >= 0");
  if (residual_abs_tol == 0.0 && residual_rel_tol == 0.0 && step_abs_tol == 0.0 &&
      step_rel_tol == 0.0)
    return fail("residual_abs_tol: all tolerances are zero");
  for (Eigen::Index i = 0; i < x_scale.size(); ++i)
    if (!Positive(x_scale[i]))
      return fail("x_scale[" + std::to_string(i) + "] must be finite and > 0");
  for (Eigen::Index i = 0; i < f_scale.size(); ++i)
    if (!Positive(f_scale[i]))
      return fail("f_scale[" + std::to_string(i) + "] must be finite and > 0");
  if (!(min_damping > 0.0 && min_damping <= 1.0)) return fail("min_damping must be in (0, 1]");
  if (!(armijo > 0.0 && armijo < 0.5)) return fail("armijo must be in (0, 0.5)");
  if (nonmonotone_window < 1) return fail("nonmonotone_window must be >= 1");
  if (!(max_step > 0.0)) return fail("max_step must be > 0");
  if (!NonNegative(singular_rcond) || singular_rcond >= 1.0)
    return fail("singular_rcond must be in [0, 1)");
  if (!(divergence_limit > 0.0)) return fail("divergence_limit must be > 0");
  return true;
}

bool BorderedSolveOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& msg) {
    if (error) *error = "BorderedSolveOptions." + msg;
    return false;
  };
  if (!NonNegative(block_rcond) || block_rcond >= 1.0) return fail("block_rcond must be in [0, 1)");
  if (!NonNegative(singular_rcond) || singular_rcond >= 1.0)
    return fail("singular_rcond must be in [0, 1)");
  return true;
}

NewtonResult SolveNewton(const ResidualFn& residual, Eigen::VectorXd x0,
                         const NewtonOptions& options) {
  ThrowIfInvalid(options);
  if (!residual) throw std::invalid_argument("SolveNewton: residual is empty");
  if (x0.size() == 0) throw std::invalid_argument("SolveNewton: x0 is empty");
  const Eigen::Index n = x0.size();
  const Eigen::VectorXd xs = ResolveScale(options.x_scale, n, "NewtonOptions.x_scale");
  const Eigen::VectorXd fs = ResolveScale(options.f_scale, n, "NewtonOptions.f_scale");
  NewtonSystem sys;
  sys.eval = [&](const Eigen::VectorXd& x, Eigen::VectorXd* f, Eigen::MatrixXd* jac) {
    return CallResidual(residual, x, n, f, jac);
  };
  sys.solve = [&](const Eigen::MatrixXd& m, const Eigen::VectorXd& rhs, Eigen::VectorXd* z,
                  double* rcond) { return SolveSquare(m, rhs, options.singular_rcond, z, rcond); };
  return RunNewton(sys, std::move(x0), xs, fs, options);
}

BorderedSolution SolveBordered(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b,
                               const Eigen::MatrixXd& c, const Eigen::MatrixXd& d,
                               const Eigen::MatrixXd& f, const Eigen::MatrixXd& g,
                               const BorderedSolveOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw std::invalid_argument(error);
  const Eigen::Index n = a.rows(), k = d.rows(), m = f.cols();
  auto shape = [](const char* name, const Eigen::MatrixXd& x, Eigen::Index r, Eigen::Index c) {
    if (x.rows() != r || x.cols() != c) {
      std::ostringstream os;
      os << "SolveBordered: " << name << " is " << x.rows() << " x " << x.cols() << ", expected "
         << r << " x " << c;
      throw std::invalid_argument(os.str());
    }
  };
  shape("a", a, n, n);
  shape("d", d, k, k);
  shape("b", b, n, k);
  shape("c", c, n, k);
  shape("f", f, n, m);
  shape("g", g, k, m);
  if (n + k == 0) throw std::invalid_argument("SolveBordered: the system is empty");

  BorderedSolution s;
  if (n > 0 && k > 0) {
    Eigen::PartialPivLU<Eigen::MatrixXd> lu_a(a);
    const double rc_a = lu_a.matrixLU().diagonal().cwiseAbs().minCoeff() > 0.0 ? lu_a.rcond() : 0.0;
    if (rc_a >= options.block_rcond) {
      const Eigen::MatrixXd x1 = lu_a.solve(f);
      const Eigen::MatrixXd x2 = lu_a.solve(b);
      const Eigen::MatrixXd schur = d - c.transpose() * x2;
      Eigen::PartialPivLU<Eigen::MatrixXd> lu_s(schur);
      // Conditioning of S relative to the terms it is formed from, 1 /
      // (||S^-1||_1 ||(|D| + |C|^T |X2|)||_1): catches cancellation in
      // D - C^T X2, which a k = 1 Schur complement's own rcond (always 1) misses.
      const double scale =
          (d.cwiseAbs() + c.cwiseAbs().transpose() * x2.cwiseAbs()).colwise().sum().maxCoeff();
      double rc_s = 0.0;
      if (lu_s.matrixLU().diagonal().cwiseAbs().minCoeff() > 0.0 && scale > 0.0) {
        const double inv_norm =
            lu_s.inverse().cwiseAbs().colwise().sum().maxCoeff();  // k x k, k small
        rc_s = 1.0 / (inv_norm * scale);
      }
      if (rc_s >= options.block_rcond) {
        s.y = lu_s.solve(g - c.transpose() * x1);
        s.x = x1 - x2 * s.y;
        if (s.x.allFinite() && s.y.allFinite()) {
          s.ok = true;
          s.rcond = std::min(rc_a, rc_s);
          return s;
        }
      }
    }
  }
  // Fallback: one LU of the whole matrix (A nearly singular at folds and
  // branch points, while the bordered matrix is not).
  s.used_full_lu = true;
  Eigen::MatrixXd full(n + k, n + k);
  full << a, b, c.transpose(), d;
  Eigen::MatrixXd rhs(n + k, m);
  rhs << f, g;
  Eigen::PartialPivLU<Eigen::MatrixXd> lu(full);
  s.rcond = lu.matrixLU().diagonal().cwiseAbs().minCoeff() > 0.0 ? lu.rcond() : 0.0;
  if (!(s.rcond >= options.singular_rcond)) {
    s.x.resize(0, 0);
    s.y.resize(0, 0);
    return s;
  }
  const Eigen::MatrixXd z = lu.solve(rhs);
  if (!z.allFinite()) return s;
  s.x = z.topRows(n);
  s.y = z.bottomRows(k);
  s.ok = true;
  return s;
}

BorderedVectorSolution SolveBordered(const Eigen::MatrixXd& a, const Eigen::VectorXd& b,
                                     const Eigen::VectorXd& c, double d, const Eigen::VectorXd& f,
                                     double g, const BorderedSolveOptions& options) {
  const BorderedSolution s =
      SolveBordered(a, Eigen::MatrixXd(b), Eigen::MatrixXd(c), Eigen::MatrixXd::Constant(1, 1, d),
                    Eigen::MatrixXd(f), Eigen::MatrixXd::Constant(1, 1, g), options);
  BorderedVectorSolution v;
  v.ok = s.ok;
  v.used_full_lu = s.used_full_lu;
  v.rcond = s.rcond;
  if (s.ok) {
    v.x = s.x.col(0);
    v.y = s.y(0, 0);
  }
  return v;
}

NewtonResult SolveBorderedNewton(const ResidualFn& residual, Eigen::VectorXd u0,
                                 const Eigen::VectorXd& tangent, const Eigen::VectorXd& u_pred,
                                 const NewtonOptions& options,
                                 const BorderedSolveOptions& linear_options) {
  ThrowIfInvalid(options);
  std::string error;
  if (!linear_options.IsValid(&error)) throw std::invalid_argument(error);
  if (!residual) throw std::invalid_argument("SolveBorderedNewton: residual is empty");
  const Eigen::Index n1 = u0.size();
  if (n1 < 2) throw std::invalid_argument("SolveBorderedNewton: u0 must have size n + 1 >= 2");
  const Eigen::Index n = n1 - 1;
  if (tangent.size() != n1) ThrowSize("SolveBorderedNewton: tangent", tangent.size(), n1);
  if (u_pred.size() != n1) ThrowSize("SolveBorderedNewton: u_pred", u_pred.size(), n1);
  if (!tangent.allFinite() || tangent.squaredNorm() == 0.0)
    throw std::invalid_argument("SolveBorderedNewton: tangent must be finite and non-zero");
  if (!u_pred.allFinite()) throw std::invalid_argument("SolveBorderedNewton: u_pred is not finite");
  const Eigen::VectorXd xs = ResolveScale(options.x_scale, n1, "NewtonOptions.x_scale");
  Eigen::VectorXd fs;
  if (options.f_scale.size() == n) {
    fs.resize(n1);
    fs << options.f_scale, 1.0;
  } else {
    fs = ResolveScale(options.f_scale, n1, "NewtonOptions.f_scale");
  }

  Eigen::VectorXd fu(n);
  Eigen::MatrixXd ju(n, n1);
  NewtonSystem sys;
  sys.eval = [&](const Eigen::VectorXd& u, Eigen::VectorXd* f, Eigen::MatrixXd* jac) {
    if (!CallResidual(residual, u, n, &fu, jac ? &ju : nullptr)) return false;
    f->resize(n1);
    f->head(n) = fu;
    (*f)[n] = tangent.dot(u - u_pred);
    if (jac) {
      jac->resize(n1, n1);
      jac->topRows(n) = ju;
      jac->row(n) = tangent.transpose();
    }
    return std::isfinite((*f)[n]);
  };
  sys.solve = [&](const Eigen::MatrixXd& m, const Eigen::VectorXd& rhs, Eigen::VectorXd* z,
                  double* rcond) {
    const BorderedVectorSolution s =
        SolveBordered(m.topLeftCorner(n, n), m.col(n).head(n), m.row(n).head(n).transpose(),
                      m(n, n), rhs.head(n), rhs[n], linear_options);
    *rcond = s.rcond;
    if (!s.ok) return false;
    z->resize(n1);
    z->head(n) = s.x;
    (*z)[n] = s.y;
    return true;
  };
  return RunNewton(sys, std::move(u0), xs, fs, options);
}

}  // namespace vbif
