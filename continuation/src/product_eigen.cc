// Linear algebra of matrix products for the Floquet multipliers
// (periodic.h): the eigenvalues of a product by periodic QR (treppen)
// iteration (Lust, IJBC 11 (2001)) and the deflation of the trivial
// multiplier by Householder reflections of the orbit's direction, with
// fixed-size kernels for the car's n = 5 (every other n dynamic). Its own
// translation unit: the fixed-size instantiations are the library's
// heaviest to compile (about 23 s of one core each with g++ 12 at -O2;
// with n = 2..6 this file alone took 105 s), and they build in parallel
// with the rest.
#include "vbif/continuation/periodic.h"

#include "periodic_internal.h"

#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "vbif/core/eigen_instances.h"

namespace vbif {
namespace {

using Eigen::MatrixXd;
using Eigen::VectorXcd;
using Eigen::VectorXd;
using Complex = std::complex<double>;

using internal::Invalid;

// The Householder reflection Q = I - beta v v^T whose first column is +-f /
// |f| (v = f / |f| + sign(f_1) e_1, beta = 2 / v^T v). false for f zero or
// not finite.
template <class Vec>
bool Reflector(const Eigen::Ref<const VectorXd>& f, Vec* v, double* beta) {
  const double norm = f.norm();
  if (!(norm > 0.0) || !std::isfinite(norm)) return false;
  *v = f / norm;
  (*v)[0] += (*v)[0] < 0.0 ? -1.0 : 1.0;
  *beta = 2.0 / v->squaredNorm();
  return true;
}

// One factor's change of basis: Q_{k+1}^T T Q_k with the reflections
// (v0, b0) and (v1, b1) of Reflector. Mat: fixed 5 x 5 or dynamic.
template <class Mat, class Vec>
void DeflateFactor(const Mat& t, const Vec& v0, double b0, const Vec& v1, double b1, Mat* out) {
  Mat x = t;
  x.noalias() -= b0 * (t * v0) * v0.transpose();     // T Q_k
  *out = x;
  out->noalias() -= b1 * v1 * (v1.transpose() * x);  // Q_{k+1}^T (T Q_k), Q symmetric
}

}  // namespace

// The multipliers of a monodromy matrix m with the trivial one deflated
// (Lust, Improved numerical Floquet multipliers, Int. J. Bifurcation Chaos
// 11, 2001): with q1 = f(x(0)) / |f(x(0))|, the exact monodromy's trivial
// eigenvector, completed to an orthonormal basis [q1 Q2], Q^T m Q is block
// upper triangular up to Q2^T (m q1 - q1), the discretisation's error, so
// the multipliers are q1^T m q1 (the trivial one) and the eigenvalues of
// Q2^T m Q2, which that error does not touch. Next to a fold of cycles the
// multiplier 1 is double and defective: a perturbation d of m moves the
// eigenvalues of m by ~sqrt(d), these by O(d). Empty for f(x(0)) = 0.
VectorXcd DeflatedMultipliers(const MatrixXd& m, const VectorXd& f0) {
  const int n = static_cast<int>(m.rows());
  VectorXd v;
  double beta = 0.0;
  if (!m.allFinite() || !Reflector(f0, &v, &beta)) return VectorXcd();
  MatrixXd t;
  DeflateFactor<MatrixXd, VectorXd>(m, v, beta, v, beta, &t);
  VectorXcd mu(n);
  mu[0] = t(0, 0);
  if (n > 1) {
    Eigen::EigenSolver<MatrixXd> es(MatrixXd(t.bottomRightCorner(n - 1, n - 1)), false);
    if (es.info() != Eigen::Success) return VectorXcd();
    mu.tail(n - 1) = es.eigenvalues();
    std::stable_sort(mu.data() + 1, mu.data() + n,
                     [](const Complex& a, const Complex& b) { return std::abs(a) > std::abs(b); });
  }
  return mu;
}

namespace {

template <class Mat, class Vec>
VectorXcd DeflatedProductOf(const std::vector<MatrixXd>& factors, const MatrixXd& f, int n) {
  const int k_count = static_cast<int>(factors.size());
  std::vector<Vec> v(k_count + 1, Vec::Zero(n));
  std::vector<double> beta(k_count + 1, 0.0);
  for (int k = 0; k < k_count; ++k)
    if (!factors[k].allFinite() || !Reflector(f.col(k), &v[k], &beta[k])) return VectorXcd();
  v[k_count] = v[0];
  beta[k_count] = beta[0];
  double lg = 0.0;
  bool negative = false;
  std::vector<MatrixXd> blocks(n > 1 ? k_count : 0);
  Mat t = Mat::Zero(n, n);
  for (int k = 0; k < k_count; ++k) {
    DeflateFactor<Mat, Vec>(Mat(factors[k]), v[k], beta[k], v[k + 1], beta[k + 1], &t);
    if (!(t(0, 0) != 0.0)) return VectorXcd();
    lg += std::log(std::abs(t(0, 0)));
    negative = negative != (t(0, 0) < 0.0);
    if (n > 1) blocks[k] = t.bottomRightCorner(n - 1, n - 1);
  }
  VectorXcd mu(n);
  mu[0] = (negative ? -1.0 : 1.0) * std::exp(std::min(lg, 690.0));
  if (n > 1) {
    const ProductEigenvalues pe = PeriodicProductEigenvalues(blocks);
    mu.tail(n - 1) = pe.values;
    std::stable_sort(mu.data() + 1, mu.data() + n,
                     [](const Complex& a, const Complex& b) { return std::abs(a) > std::abs(b); });
  }
  return mu;
}

}  // namespace

// The same per interval for the product eigensolver: with f_j = f(u(t_j))
// at the mesh points (f_ntst = f_0) and orthonormal bases Q_j = [q_j ...],
// q_j = f_j / |f_j|, each factor becomes Q_{j+1}^T T_j Q_j, block upper
// triangular up to its own error (the exact transfer maps f_j to f_{j+1});
// the trivial multiplier is the product of their (1,1) entries
// (telescoping to 1 for the exact factors; the reflections' signs cancel
// since Q_ntst = Q_0), the others the product eigenvalues of their
// trailing (n-1) x (n-1) blocks, which keep the relative accuracy of the
// factors. Empty where an f_j is zero or a factor is not finite.
VectorXcd DeflatedProductMultipliers(const std::vector<MatrixXd>& factors, const MatrixXd& f) {
  const int k_count = static_cast<int>(factors.size());
  if (k_count == 0 || f.cols() != k_count + 1) return VectorXcd();
  const int n = static_cast<int>(f.rows());
  switch (n) {
    case 5:
      return DeflatedProductOf<Eigen::Matrix<double, 5, 5>, Eigen::Matrix<double, 5, 1>>(factors, f, n);
    default: return DeflatedProductOf<MatrixXd, VectorXd>(factors, f, n);
  }
}

namespace {

// PeriodicProductEigenvalues for n x n factors, Mat fixed at n (5) or
// dynamic: with fixed sizes Eigen's products and QR of these small
// matrices are unrolled and allocate nothing (the car's 5 x 5 factors of
// an ntst-80 orbit: 215 us a call with MatrixXd).
template <class Mat>
ProductEigenvalues ProductEigenvaluesOf(const std::vector<Eigen::MatrixXd>& factors, int n,
                                        int max_cycles, double tol) {
  const int k_count = static_cast<int>(factors.size());
  ProductEigenvalues out;
  Mat q0 = Mat::Identity(n, n), q = Mat::Zero(n, n), z = Mat::Zero(n, n), f = Mat::Zero(n, n);
  std::vector<Mat> r(k_count, Mat::Zero(n, n));
  Mat w = Mat::Zero(n, n);
  // Block structure of W: start[i] = true where a block starts.
  std::vector<int> bsize(n, 1);
  const auto structure = [&](double thr, bool* ok) {
    *ok = true;
    for (int j = 0; j < n; ++j)
      for (int i = j + 2; i < n; ++i)
        if (std::abs(w(i, j)) > thr) *ok = false;
    std::fill(bsize.begin(), bsize.end(), 0);
    for (int i = 0; i < n;) {
      if (i + 1 < n && std::abs(w(i + 1, i)) > thr) {
        if (i + 2 < n && std::abs(w(i + 2, i + 1)) > thr) *ok = false;
        bsize[i] = 2;
        i += 2;
      } else {
        bsize[i] = 1;
        i += 1;
      }
    }
  };
  // The eigenvalues of the 2 x 2 block at i: of W_bb R_bb, R_bb the
  // product of the factors' diagonal blocks accumulated with rescaling
  // (their common scale exp(lg) apart).
  const auto block_eigenvalues = [&](int i, Complex* e0, Complex* e1, double* lg) {
    Eigen::Matrix2d b = Eigen::Matrix2d::Identity();
    *lg = 0.0;
    for (int k = 0; k < k_count; ++k) {
      b = r[k].template block<2, 2>(i, i) * b;
      const double sc = b.cwiseAbs().maxCoeff();
      if (!(sc > 0.0)) break;
      b /= sc;
      *lg += std::log(sc);
    }
    const Eigen::Matrix2d wb = w.template block<2, 2>(i, i) * b;
    Eigen::EigenSolver<Eigen::Matrix2d> es(wb, false);
    *e0 = es.eigenvalues()[0];
    *e1 = es.eigenvalues()[1];
  };
  // A 2 x 2 block is kept only for a pair whose moduli are within
  // kBlockRatio (a complex pair, two close real ones, which the iteration
  // cannot or only slowly separates, or any two within 1e8): from the
  // assembled 2 x 2 product the smaller eigenvalue has an error of ~eps
  // |mu_big| / |mu_small| relative, 2e-8 at that ratio. A pair further
  // apart is iterated on until it splits (by that ratio per cycle at
  // least): kept as a block, triangular factors of modulus 0.96 and 0.0215
  // over 10 intervals gave the smaller eigenvalue 2.11e-17 of the product as
  // 1.9e-18 (test PeriodicProductEigenvalues.WidelySpreadRealPairOfTriangularFactors).
  // 1e-8 rather than tighter: 1e-3 doubled the 10 deg bench's Floquet time
  // for no multiplier that the detection uses.
  constexpr double kBlockRatio = 1e-8;
  // Cycles a spread pair gets to split (it does at that ratio per cycle).
  constexpr int kSplitCycles = 4;
  VectorXcd fallback;
  int fallback_cycles = 0;
  bool split = false;
  const auto blocks_comparable = [&]() {
    for (int i = 0; i < n;) {
      if (bsize[i] != 2) {
        i += 1;
        continue;
      }
      Complex e0, e1;
      double lg = 0.0;
      block_eigenvalues(i, &e0, &e1, &lg);
      const double a0 = std::abs(e0), a1 = std::abs(e1);
      if (!(std::min(a0, a1) >= kBlockRatio * std::max(a0, a1))) return false;
      i += 2;
    }
    return true;
  };
  // The eigenvalues by the current block structure.
  const auto values_now = [&]() {
    VectorXcd vals(n);
    for (int i = 0; i < n;) {
      if (bsize[i] == 1) {
        double lg = 0.0;
        bool zero = false;
        for (int k = 0; k < k_count; ++k) {
          if (!(r[k](i, i) > 0.0)) zero = true;
          else lg += std::log(r[k](i, i));
        }
        const double mag = zero ? 0.0 : std::exp(std::min(lg, 690.0));
        vals[i] = Complex((w(i, i) < 0.0 ? -1.0 : 1.0) * mag, 0.0);
        i += 1;
      } else {
        Complex e0, e1;
        double lg = 0.0;
        block_eigenvalues(i, &e0, &e1, &lg);
        const double scale = std::exp(std::min(lg, 690.0));
        vals[i] = e0 * scale;
        vals[i + 1] = e1 * scale;
        i += 2;
      }
    }
    return vals;
  };
  // One QR object and identity for all factors and cycles (no allocation
  // per factor beyond the product with Q).
  Eigen::HouseholderQR<Mat> qr(n, n);
  const Mat ident = Mat::Identity(n, n);
  for (int cycle = 1; cycle <= max_cycles; ++cycle) {
    q = q0;
    for (int k = 0; k < k_count; ++k) {
      f = factors[k];
      z.noalias() = f * q;
      qr.compute(z);
      q = qr.householderQ() * ident;
      r[k] = qr.matrixQR().template triangularView<Eigen::Upper>();
      for (int i = 0; i < n; ++i)
        if (r[k](i, i) < 0.0) r[k].row(i) *= -1.0, q.col(i) *= -1.0;
    }
    w.noalias() = q0.transpose() * q;
    bool ok = false;
    structure(tol, &ok);
    if (ok && fallback_cycles == 0) {
      // The structure has converged with 2 x 2 blocks as they are: the
      // eigenvalues by it are kept in case a spread pair does not split
      // within kSplitCycles more cycles (a pair at roundoff level of the
      // largest, which the iteration cannot separate).
      fallback = values_now();
      fallback_cycles = cycle;
    }
    split = ok && blocks_comparable();
    out.cycles = cycle;
    if (split || (fallback_cycles > 0 && cycle >= fallback_cycles + kSplitCycles)) {
      out.converged = true;
      if (!split) out.cycles = fallback_cycles;
      break;
    }
    if (cycle < max_cycles) q0 = q;
  }
  if (!out.converged && fallback_cycles > 0) {
    // max_cycles reached while a spread pair was still being iterated on.
    out.converged = true;
    out.cycles = fallback_cycles;
  } else if (!out.converged) {
    bool ok = false;
    structure(std::sqrt(tol), &ok);
  }
  out.values = fallback_cycles > 0 && !split ? fallback : values_now();
  return out;
}

}  // namespace

ProductEigenvalues PeriodicProductEigenvalues(const std::vector<Eigen::MatrixXd>& factors,
                                              int max_cycles, double tol) {
  if (factors.empty()) Invalid("factors must not be empty");
  const int n = static_cast<int>(factors[0].rows());
  for (const MatrixXd& f : factors)
    if (f.rows() != n || f.cols() != n || !f.allFinite())
      Invalid("factors must be finite n x n matrices of one size");
  switch (n) {
    case 5: return ProductEigenvaluesOf<Eigen::Matrix<double, 5, 5>>(factors, n, max_cycles, tol);
    default: return ProductEigenvaluesOf<MatrixXd>(factors, n, max_cycles, tol);
  }
}

double ProductCondition(const std::vector<MatrixXd>& factors) {
  if (factors.empty()) Invalid("factors must not be empty");
  const Eigen::Index n = factors[0].rows();
  for (const MatrixXd& f : factors)
    if (f.rows() != n || f.cols() != n) Invalid("factors must be n x n matrices of one size");
  const int k = static_cast<int>(factors.size());
  constexpr double kInf = std::numeric_limits<double>::infinity();
  const auto norm2 = [](const MatrixXd& a) {
    return Eigen::JacobiSVD<MatrixXd>(a).singularValues()(0);
  };
  // log |F_j ... F_0| (pre[j]) and log |F_{K-1} ... F_j| (suf[j]), each
  // partial product kept at norm 1 with its log-scale carried apart; false
  // where one is zero or not finite.
  std::vector<double> pre(k), suf(k + 1, 0.0);
  const auto accumulate = [&](bool prefix, std::vector<double>* logs) {
    MatrixXd p = MatrixXd::Identity(n, n);
    double lg = 0.0;
    for (int i = 0; i < (prefix ? k : k - 1); ++i) {
      const int j = prefix ? i : k - 1 - i;
      p = prefix ? MatrixXd(factors[j] * p) : MatrixXd(p * factors[j]);
      const double s = norm2(p);
      if (!(s > 0.0) || !std::isfinite(s)) return false;
      p /= s;
      lg += std::log(s);
      (*logs)[j] = lg;
    }
    return true;
  };
  if (!accumulate(true, &pre) || !accumulate(false, &suf)) return kInf;
  double worst = pre[k - 1];  // the split after the last factor: |P| itself
  for (int j = 0; j + 1 < k; ++j) worst = std::max(worst, suf[j + 1] + pre[j]);
  return std::exp(worst - pre[k - 1]);
}

}  // namespace vbif
