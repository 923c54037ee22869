#include "vbif/core/lqr.h"

#include <Eigen/Cholesky>
#include <Eigen/QR>
#include <cmath>
#include <sstream>
#include <stdexcept>

#include "vbif/core/eigen_instances.h"

namespace vbif {
namespace {

using Eigen::MatrixXcd;
using Eigen::MatrixXd;
using Eigen::VectorXcd;
using Eigen::VectorXd;

void Require(bool ok, const std::string& what) {
  if (!ok) throw std::invalid_argument(what);
}

bool Symmetric(const MatrixXd& m) {
  return (m - m.transpose()).norm() <= 1e-12 * std::max(1.0, m.norm());
}

// Relative CARE residual (header comment).
double RelativeResidual(const MatrixXd& a, const MatrixXd& g, const MatrixXd& q,
                        const MatrixXd& p) {
  const MatrixXd pgp = p * g * p;
  const MatrixXd res = a.transpose() * p + p * a - pgp + q;
  const double scale = 2.0 * a.norm() * p.norm() + pgp.norm() + q.norm();
  return scale > 0.0 ? res.norm() / scale : res.norm();
}

// Solves A^T X + X A = -M (M symmetric) by the Kronecker system; false if singular.
bool SolveLyapunov(const MatrixXd& a, const MatrixXd& m, MatrixXd* x) {
  const int n = static_cast<int>(a.rows());
  MatrixXd kron = MatrixXd::Zero(n * n, n * n);
  // vec(A^T X) = (I (x) A^T) vec X, vec(X A) = (A^T (x) I) vec X (column-major).
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i)
      for (int k = 0; k < n; ++k) {
        kron(j * n + i, j * n + k) += a(k, i);  // (A^T)(i, k) X(k, j)
        kron(j * n + i, k * n + i) += a(k, j);  // X(i, k) A(k, j)
      }
  Eigen::PartialPivLU<MatrixXd> lu(kron);
  if (!(std::abs(lu.determinant()) > 0.0) || !(lu.rcond() > 1e-14)) return false;
  const VectorXd rhs = -Eigen::Map<const VectorXd>(m.data(), n * n);
  const VectorXd v = lu.solve(rhs);
  *x = Eigen::Map<const MatrixXd>(v.data(), n, n);
  *x = 0.5 * (*x + x->transpose());
  return x->allFinite();
}

}  // namespace

ControllabilityResult CheckControllability(const MatrixXd& a, const MatrixXd& b, double rank_tol,
                                           double tol_stability) {
  const Eigen::Index n = a.rows(), m = b.cols();
  Require(n > 0 && a.cols() == n && a.allFinite(), "A: must be square, non-empty and finite");
  Require(b.rows() == n && m > 0 && b.allFinite(), "B: must have as many rows as A, and be finite");
  ControllabilityResult out;
  MatrixXd ctrb(n, n * m);
  MatrixXd block = b;
  for (Eigen::Index k = 0; k < n; ++k) {
    const double norm = block.norm();
    ctrb.middleCols(k * m, m) = norm > 0.0 ? MatrixXd(block / norm) : block;
    block = a * block;
  }
  Eigen::JacobiSVD<MatrixXd> svd(ctrb);
  out.singular_values = svd.singularValues();
  const double smax = out.singular_values.size() ? out.singular_values[0] : 0.0;
  for (Eigen::Index i = 0; i < out.singular_values.size(); ++i)
    if (out.singular_values[i] > rank_tol * smax) ++out.rank;
  out.controllable = out.rank == n;

  Eigen::EigenSolver<MatrixXd> es(a, false);
  out.stabilizable = es.info() == Eigen::Success;
  const VectorXcd lambda = es.eigenvalues();
  for (Eigen::Index i = 0; i < lambda.size(); ++i) {
    if (lambda[i].real() < -tol_stability) continue;
    if (lambda[i].imag() < 0.0) continue;  // conjugate pairs: test one
    MatrixXcd pbh(n, n + m);
    pbh.leftCols(n) = a.cast<std::complex<double>>() -
                      lambda[i] * MatrixXcd::Identity(n, n);
    pbh.rightCols(m) = b.cast<std::complex<double>>();
    Eigen::JacobiSVD<MatrixXcd> s(pbh);
    const VectorXd sv = s.singularValues();
    const double margin = sv[0] > 0.0 ? sv[n - 1] / sv[0] : 0.0;
    out.eigenvalues_tested.push_back(lambda[i]);
    out.pbh_margin.push_back(margin);
    if (!(margin > rank_tol)) {
      out.stabilizable = false;
      out.uncontrollable_modes.push_back(lambda[i]);
    }
  }
  return out;
}

bool CareOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& msg) {
    if (error) *error = "CareOptions." + msg;
    return false;
  };
  if (max_sign_iterations < 1) return fail("max_sign_iterations must be >= 1");
  if (!(sign_tol > 0.0 && sign_tol < 1.0)) return fail("sign_tol must be in (0, 1)");
  if (max_newton_steps < 0) return fail("max_newton_steps must be >= 0");
  if (!(residual_tol > 0.0 && residual_tol < 1.0)) return fail("residual_tol must be in (0, 1)");
  if (!(rank_tol > 0.0 && rank_tol < 1.0)) return fail("rank_tol must be in (0, 1)");
  return true;
}

const char* ToString(CareStatus status) {
  switch (status) {
    case CareStatus::kOk: return "ok";
    case CareStatus::kNotStabilizable: return "not_stabilizable";
    case CareStatus::kNoStabilizingSolution: return "no_stabilizing_solution";
    case CareStatus::kNotConverged: return "not_converged";
  }
  return "unknown";
}

CareResult SolveLqr(const MatrixXd& a, const MatrixXd& b, const MatrixXd& q, const MatrixXd& r,
                    const CareOptions& options) {
  std::string why;
  Require(options.IsValid(&why), why);
  const Eigen::Index n = a.rows(), m = b.cols();
  Require(n > 0 && a.cols() == n && a.allFinite(), "A: must be square, non-empty and finite");
  Require(b.rows() == n && m > 0 && b.allFinite(), "B: must be n x m with m >= 1, finite");
  Require(q.rows() == n && q.cols() == n && q.allFinite() && Symmetric(q),
          "Q: must be a finite symmetric n x n matrix");
  Require(r.rows() == m && r.cols() == m && r.allFinite() && Symmetric(r),
          "R: must be a finite symmetric m x m matrix");
  Eigen::LLT<MatrixXd> r_llt(r);
  Require(r_llt.info() == Eigen::Success, "R: must be positive definite");
  {
    Eigen::SelfAdjointEigenSolver<MatrixXd> qe(q, Eigen::EigenvaluesOnly);
    Require(qe.eigenvalues().minCoeff() >= -1e-12 * std::max(1.0, q.norm()),
            "Q: must be positive semidefinite");
  }

  CareResult out;
  out.controllability = CheckControllability(a, b, options.rank_tol);
  if (!out.controllability.stabilizable) {
    std::ostringstream os;
    os.precision(6);
    os << "(A, B) is not stabilizable: the unstable mode(s)";
    for (const auto& z : out.controllability.uncontrollable_modes)
      os << " " << z.real() << (z.imag() >= 0 ? "+" : "-") << std::abs(z.imag()) << "i";
    os << " cannot be moved by the inputs (PBH test)";
    out.status = CareStatus::kNotStabilizable;
    out.message = os.str();
    return out;
  }

  const MatrixXd g = b * r_llt.solve(b.transpose());
  // Hamiltonian and its sign function.
  MatrixXd z(2 * n, 2 * n);
  z << a, -g, -q, -a.transpose();
  const MatrixXd identity = MatrixXd::Identity(2 * n, 2 * n);
  bool converged = false;
  for (int it = 0; it < options.max_sign_iterations; ++it) {
    Eigen::PartialPivLU<MatrixXd> lu(z);
    const double logdet = lu.matrixLU().diagonal().array().abs().log().sum();
    if (!std::isfinite(logdet) || !(lu.rcond() > 1e-14)) {
      out.status = CareStatus::kNoStabilizingSolution;
      out.message =
          "the Hamiltonian matrix has eigenvalues on or near the imaginary axis: no "
          "stabilizing solution (is (Q, A) detectable?)";
      return out;
    }
    const double c = std::exp(logdet / (2.0 * n));  // |det Z|^(1/2n)
    const MatrixXd next = 0.5 * (z / c + c * lu.inverse());
    const double change = (next - z).lpNorm<1>();
    z = next;
    out.sign_iterations = it + 1;
    if (change <= options.sign_tol * z.lpNorm<1>()) {
      converged = true;
      break;
    }
  }
  if (!converged) {
    out.status = CareStatus::kNoStabilizingSolution;
    out.message = "the matrix sign iteration did not converge in " +
                  std::to_string(options.max_sign_iterations) +
                  " steps (eigenvalues of the Hamiltonian near the imaginary axis?)";
    return out;
  }
  // [W12; W22 + I] P = -[W11 + I; W21].
  MatrixXd lhs(2 * n, n), rhs(2 * n, n);
  lhs << z.topRightCorner(n, n), z.bottomRightCorner(n, n) + MatrixXd::Identity(n, n);
  rhs << z.topLeftCorner(n, n) + MatrixXd::Identity(n, n), z.bottomLeftCorner(n, n);
  MatrixXd p = lhs.colPivHouseholderQr().solve(-rhs);
  p = 0.5 * (p + p.transpose());
  double res = p.allFinite() ? RelativeResidual(a, g, q, p) : INFINITY;

  // Newton-Kleinman refinement.
  for (int k = 0; k < options.max_newton_steps && std::isfinite(res); ++k) {
    const MatrixXd ak = a - g * p;
    MatrixXd next;
    if (!SolveLyapunov(ak, q + p * g * p, &next)) break;
    const double next_res = RelativeResidual(a, g, q, next);
    if (!(next_res < res)) break;
    p = next;
    res = next_res;
    out.newton_steps = k + 1;
    if (res < 1e-3 * options.residual_tol) break;
  }
  out.residual = res;
  const MatrixXd k = -r_llt.solve(b.transpose() * p);
  const VectorXcd cl = Eigen::EigenSolver<MatrixXd>(MatrixXd(a + b * k), false).eigenvalues();
  double max_re = -INFINITY;
  for (Eigen::Index i = 0; i < cl.size(); ++i) max_re = std::max(max_re, cl[i].real());
  if (!(res <= options.residual_tol) || !(max_re < 0.0)) {
    std::ostringstream os;
    os.precision(3);
    os << "the Riccati solution failed its checks: relative residual " << res << " (tolerance "
       << options.residual_tol << "), largest closed-loop real part " << max_re;
    out.status = CareStatus::kNotConverged;
    out.message = os.str();
    return out;
  }
  out.status = CareStatus::kOk;
  out.p = p;
  out.k = k;
  out.closed_loop_eigenvalues = cl;
  return out;
}

}  // namespace vbif
