#include "vbif/continuation/collocation.h"

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>

namespace vbif {
namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;
using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

[[noreturn]] void Invalid(const std::string& what) { throw std::invalid_argument(what); }

// Gauss-Legendre points and weights on [-1, 1] by Newton on P_m (three-term
// recurrence), from the Tricomi-type initial guess cos(pi (k - 1/4) / (m + 1/2)).
void GaussLegendre(int m, VectorXd* x, VectorXd* w) {
  x->resize(m);
  w->resize(m);
  for (int k = 0; k < m; ++k) {
    double z = std::cos(std::numbers::pi * (k + 0.75) / (m + 0.5));
    double dp = 1.0;
    for (int it = 0; it < 100; ++it) {
      double p0 = 1.0, p1 = z;
      for (int j = 2; j <= m; ++j) {
        const double p2 = ((2.0 * j - 1.0) * z * p1 - (j - 1.0) * p0) / j;
        p0 = p1;
        p1 = p2;
      }
      dp = m * (z * p1 - p0) / (z * z - 1.0);
      const double dz = p1 / dp;
      z -= dz;
      if (std::abs(dz) < 1e-16) break;
    }
    // Recompute P_m' at the converged point for the weight.
    double p0 = 1.0, p1 = z;
    for (int j = 2; j <= m; ++j) {
      const double p2 = ((2.0 * j - 1.0) * z * p1 - (j - 1.0) * p0) / j;
      p0 = p1;
      p1 = p2;
    }
    dp = m * (z * p1 - p0) / (z * z - 1.0);
    (*x)[m - 1 - k] = z;
    (*w)[m - 1 - k] = 2.0 / ((1.0 - z * z) * dp * dp);
  }
}

// Lagrange basis on the nodes i / m (i = 0..m): L_i(z) and L_i'(z).
void Lagrange(int m, double z, VectorXd* l, VectorXd* d) {
  l->resize(m + 1);
  d->resize(m + 1);
  for (int i = 0; i <= m; ++i) {
    const double si = static_cast<double>(i) / m;
    double prod = 1.0, deriv = 0.0;
    for (int j = 0; j <= m; ++j) {
      if (j == i) continue;
      const double sj = static_cast<double>(j) / m;
      prod *= (z - sj) / (si - sj);
    }
    for (int q = 0; q <= m; ++q) {
      if (q == i) continue;
      const double sq = static_cast<double>(q) / m;
      double term = 1.0 / (si - sq);
      for (int j = 0; j <= m; ++j) {
        if (j == i || j == q) continue;
        const double sj = static_cast<double>(j) / m;
        term *= (z - sj) / (si - sj);
      }
      deriv += term;
    }
    (*l)[i] = prod;
    (*d)[i] = deriv;
  }
}

// LU factorisation with partial row pivoting of the first npiv columns of
// the first `rows` rows of m (all of them pivot candidates): as Eliminate,
// but the multipliers are kept below the diagonal (rows are swapped whole,
// as in LAPACK's getrf) and the pivot rows in perm[0..npiv), so that
// ForwardRows can later apply the same elimination to a right-hand side.
bool FactorRows(RowMatrix& m, int npiv, int rows, int* perm) {
  const int cols = static_cast<int>(m.cols());
  double* a = m.data();
  for (int c = 0; c < npiv; ++c) {
    int p = c;
    double best = std::abs(a[c * cols + c]);
    for (int r = c + 1; r < rows; ++r) {
      const double v = std::abs(a[r * cols + c]);
      if (v > best) best = v, p = r;
    }
    if (!(best > 0.0)) return false;
    perm[c] = p;
    if (p != c) std::swap_ranges(a + c * cols, a + (c + 1) * cols, a + p * cols);
    const double* pr = a + c * cols;
    const double inv = 1.0 / pr[c];
    for (int r = c + 1; r < rows; ++r) {
      double* rr = a + r * cols;
      const double fac = rr[c] * inv;
      rr[c] = fac;
      if (fac == 0.0) continue;
      for (int q = c + 1; q < cols; ++q) rr[q] -= fac * pr[q];
    }
  }
  return true;
}

// Applies FactorRows' elimination (row swaps and multipliers of m) to the
// right-hand side y (size rows): afterwards y[0..npiv) are the pivot rows'
// and y[npiv..rows) the remaining rows' right-hand sides.
void ForwardRows(const RowMatrix& m, int npiv, int rows, const int* perm, double* y) {
  const int cols = static_cast<int>(m.cols());
  const double* a = m.data();
  // Rows were swapped whole, so the multipliers are in the final row
  // order: all exchanges first, then the unit lower triangle (the same
  // operations, in the same order, as eliminating y alongside).
  for (int c = 0; c < npiv; ++c)
    if (perm[c] != c) std::swap(y[c], y[perm[c]]);
  for (int c = 0; c < npiv; ++c) {
    const double yc = y[c];
    for (int r = c + 1; r < rows; ++r) {
      const double fac = a[r * cols + c];
      if (fac != 0.0) y[r] -= fac * yc;
    }
  }
}

// Eliminates the first npiv columns of the rows [first, first + count) of
// m against the pivot rows [0, npiv) of the factor u (FactorRows; the
// columns beyond npiv of both matrices correspond, the pivot rows'
// right-hand sides in its columns beyond as well): the border rows of a
// bordered solve, which never pivot. The multipliers are left in the
// eliminated columns (for BorderRhs).
void EliminateAgainst(const RowMatrix& u, int npiv, RowMatrix& m, int first, int count) {
  const int cols = static_cast<int>(m.cols());
  const double* a = u.data();
  const int ucols = static_cast<int>(u.cols());
  for (int c = 0; c < npiv; ++c) {
    const double* pr = a + c * ucols;
    const double inv = 1.0 / pr[c];
    for (int r = first; r < first + count; ++r) {
      double* rr = m.data() + r * cols;
      const double fac = rr[c] * inv;
      if (fac == 0.0) continue;
      rr[c] = fac;
      for (int q = c + 1; q < cols; ++q) rr[q] -= fac * pr[q];
    }
  }
}

// What EliminateAgainst does to a border row's right-hand side b, from its
// stored multipliers fac[0..npiv) and the pivot rows' right-hand sides y
// (the same operations in the same order).
double BorderRhs(const double* fac, int npiv, const double* y, double b) {
  for (int c = 0; c < npiv; ++c)
    if (fac[c] != 0.0) b -= fac[c] * y[c];
  return b;
}

}  // namespace

CollocationBasis CollocationBasis::Make(int ncol) {
  if (ncol < 1 || ncol > 7) Invalid("ncol must lie in [1, 7]");
  CollocationBasis b;
  b.ncol = ncol;
  VectorXd x, w;
  GaussLegendre(ncol, &x, &w);
  b.points = (x.array() + 1.0) / 2.0;
  b.weights = w / 2.0;
  b.l.resize(ncol, ncol + 1);
  b.d.resize(ncol, ncol + 1);
  VectorXd l, d;
  for (int k = 0; k < ncol; ++k) {
    Lagrange(ncol, b.points[k], &l, &d);
    b.l.row(k) = l.transpose();
    b.d.row(k) = d.transpose();
  }
  return b;
}

Eigen::VectorXd UniformMesh(int ntst) {
  if (ntst < 1) Invalid("ntst must be >= 1");
  VectorXd m = VectorXd::LinSpaced(ntst + 1, 0.0, 1.0);
  m[0] = 0.0;
  m[ntst] = 1.0;
  return m;
}

double PeriodicOrbit::NodeTime(int node) const {
  const int j = std::min(node / ncol, ntst() - 1);
  const int i = node - j * ncol;
  return mesh[j] + (static_cast<double>(i) / ncol) * (mesh[j + 1] - mesh[j]);
}

Eigen::VectorXd PeriodicOrbit::Evaluate(double tau) const {
  tau -= std::floor(tau);
  const int nt = ntst();
  int j = static_cast<int>(std::upper_bound(mesh.data(), mesh.data() + nt + 1, tau) - mesh.data()) - 1;
  j = std::clamp(j, 0, nt - 1);
  const double h = mesh[j + 1] - mesh[j];
  VectorXd l, d;
  Lagrange(ncol, (tau - mesh[j]) / h, &l, &d);
  return profile.middleCols(j * ncol, ncol + 1) * l;
}

void PeriodicOrbit::Validate(int n, int num_params) const {
  if (ncol < 1 || ncol > 7) Invalid("ncol must lie in [1, 7]");
  if (mesh.size() < 2 || mesh[0] != 0.0 || mesh[mesh.size() - 1] != 1.0)
    Invalid("mesh must start at 0, end at 1 and have >= 2 points");
  for (int j = 0; j + 1 < mesh.size(); ++j)
    if (!(mesh[j + 1] > mesh[j])) Invalid("mesh must be strictly increasing");
  if (profile.rows() != n || profile.cols() != ntst() * ncol + 1)
    Invalid("profile must be n x (ntst * ncol + 1)");
  if (!profile.allFinite()) Invalid("profile must be finite");
  if (!(std::isfinite(period) && period > 0.0)) Invalid("period must be finite and > 0");
  if (params.size() != num_params || !params.allFinite())
    Invalid("params must have the field's number of parameters, all finite");
}

CollocationSystem::CollocationSystem(const VectorField& vf, int param_index,
                                     const Eigen::VectorXd& mesh, int ncol)
    : vf_(vf), pidx_(param_index), n_(vf.dim()), mesh_(mesh) {
  if (param_index < 0 || param_index >= vf.num_params()) Invalid("param_index out of range");
  basis_ = CollocationBasis::Make(ncol);
  ncol_ = ncol;
  ntst_ = static_cast<int>(mesh.size()) - 1;
  if (ntst_ < 1 || mesh[0] != 0.0 || mesh[ntst_] != 1.0) Invalid("mesh must run from 0 to 1");
  for (int j = 0; j < ntst_; ++j)
    if (!(mesh[j + 1] > mesh[j])) Invalid("mesh must be strictly increasing");
  nodes_ = ntst_ * ncol_ + 1;
  const int n = n_, m = ncol_, nm = n * m, npiv = n * (m - 1);
  const int raw_cols = npiv + 2 * n + 2;
  raw_.assign(ntst_, MatrixXd::Zero(nm, raw_cols));
  // Two border rows, and two more for a second, homogeneous system.
  work_.assign(ntst_, RowMatrix::Zero(nm + 4, raw_cols + 1));
  res_.assign(ntst_, VectorXd::Zero(nm));
  per_res_ = VectorXd::Zero(n);
  perm_.assign(static_cast<size_t>(ntst_) * npiv, 0);
  chain_.assign(ntst_, RowMatrix::Zero(2 * n, 3 * n + 3));
  chain_perm_.assign(static_cast<size_t>(ntst_) * n, 0);
  stack_ = RowMatrix::Zero(4, 3 * n + 3);
  stack_rhs_ = VectorXd::Zero(2 * n);
  chain_border_fac_ = RowMatrix::Zero(ntst_, 4 * n);
  rhs_work_ = VectorXd::Zero(nm);
  carry_ = MatrixXd::Zero(n, 2 * n + 3);
  carry_border_ = MatrixXd::Zero(4, 2 * n + 3);
  mesh_border_ = MatrixXd::Zero(4, n * (ntst_ + 1));
  a_star_ = MatrixXd::Zero(n, n);
  b_star_ = MatrixXd::Zero(n, n);
  x_ = VectorXd::Zero(n);
  f_ = VectorXd::Zero(n);
  jx_ = MatrixXd::Zero(n, n);
  jp_ = MatrixXd::Zero(n, vf.num_params());
}

Eigen::VectorXd CollocationSystem::Pack(const PeriodicOrbit& orbit) const {
  if (orbit.profile.rows() != n_ || orbit.profile.cols() != nodes_ || orbit.ncol != ncol_)
    Invalid("orbit: profile does not match the collocation mesh");
  VectorXd u(size());
  u.head(n_ * nodes_) = Eigen::Map<const VectorXd>(orbit.profile.data(), n_ * nodes_);
  u[n_ * nodes_] = orbit.period;
  u[n_ * nodes_ + 1] = orbit.params[pidx_];
  return u;
}

PeriodicOrbit CollocationSystem::Unpack(const Eigen::VectorXd& u,
                                        const Eigen::VectorXd& params) const {
  PeriodicOrbit o;
  o.mesh = mesh_;
  o.ncol = ncol_;
  o.profile = Eigen::Map<const MatrixXd>(u.data(), n_, nodes_);
  o.period = u[n_ * nodes_];
  o.params = params;
  o.params[pidx_] = u[n_ * nodes_ + 1];
  return o;
}

EvalStatus CollocationSystem::Linearize(const Eigen::VectorXd& u, const Eigen::VectorXd& params) {
  const int n = n_, m = ncol_, npiv = n * (m - 1);
  const int cl = npiv, cr = npiv + n, cg = npiv + 2 * n;
  const Eigen::Map<const MatrixXd> prof(u.data(), n, nodes_);
  const double period = u[n * nodes_];
  pfull_ = params;
  pfull_[pidx_] = u[n * nodes_ + 1];
  const auto col_of = [&](int i) { return i == 0 ? cl : (i == m ? cr : (i - 1) * n); };
  factored_ = false;
  double rnorm = 0.0;
  for (int j = 0; j < ntst_; ++j) {
    const double h = mesh_[j + 1] - mesh_[j];
    MatrixXd& a = raw_[j];
    VectorXd& r = res_[j];
    for (int k = 0; k < m; ++k) {
      x_.noalias() = prof.middleCols(j * m, m + 1) * basis_.l.row(k).transpose();
      if (vf_.Jacobian(x_, pfull_, &f_, &jx_, &jp_) != EvalStatus::kOk) return EvalStatus::kUndefined;
      for (int i = 0; i <= m; ++i) {
        auto blk = a.block(k * n, col_of(i), n, n);
        blk.noalias() = (-period * basis_.l(k, i)) * jx_;
        blk.diagonal().array() += basis_.d(k, i) / h;
      }
      a.block(k * n, cg, n, 1) = -f_;
      a.block(k * n, cg + 1, n, 1) = -period * jp_.col(pidx_);
      auto rk = r.segment(k * n, n);
      rk.noalias() = prof.middleCols(j * m, m + 1) * basis_.d.row(k).transpose();
      rk /= h;
      rk -= period * f_;
      rnorm = std::max(rnorm, rk.lpNorm<Eigen::Infinity>());
    }
  }
  per_res_ = prof.col(nodes_ - 1) - prof.col(0);
  residual_norm_ = std::max(rnorm, per_res_.lpNorm<Eigen::Infinity>());
  if (!std::isfinite(residual_norm_)) return EvalStatus::kUndefined;
  return EvalStatus::kOk;
}

double CollocationSystem::ResidualAt(const Eigen::VectorXd& u, const Eigen::VectorXd& params) {
  return Residuals(u, params, false);
}

EvalStatus CollocationSystem::UpdateResidual(const Eigen::VectorXd& u, const Eigen::VectorXd& params) {
  residual_norm_ = Residuals(u, params, true);
  return std::isfinite(residual_norm_) ? EvalStatus::kOk : EvalStatus::kUndefined;
}

double CollocationSystem::Residuals(const Eigen::VectorXd& u, const Eigen::VectorXd& params,
                                    bool store) {
  const int n = n_, m = ncol_;
  const Eigen::Map<const MatrixXd> prof(u.data(), n, nodes_);
  const double period = u[n * nodes_];
  pfull_ = params;
  pfull_[pidx_] = u[n * nodes_ + 1];
  double rnorm = (prof.col(nodes_ - 1) - prof.col(0)).lpNorm<Eigen::Infinity>();
  if (store) per_res_ = prof.col(nodes_ - 1) - prof.col(0);
  VectorXd rk(n);
  for (int j = 0; j < ntst_; ++j) {
    const double h = mesh_[j + 1] - mesh_[j];
    for (int k = 0; k < m; ++k) {
      x_.noalias() = prof.middleCols(j * m, m + 1) * basis_.l.row(k).transpose();
      if (vf_.F(x_, pfull_, &f_) != EvalStatus::kOk) return std::numeric_limits<double>::infinity();
      rk.noalias() = prof.middleCols(j * m, m + 1) * basis_.d.row(k).transpose();
      rk /= h;
      rk -= period * f_;
      rnorm = std::max(rnorm, rk.lpNorm<Eigen::Infinity>());
      if (store) res_[j].segment(k * n, n) = rk;
    }
  }
  return std::isfinite(rnorm) ? rnorm : std::numeric_limits<double>::infinity();
}

bool CollocationSystem::Factor() {
  factored_ = false;
  const int n = n_, m = ncol_, nm = n * m, npiv = n * (m - 1);
  const int cl = npiv, cr = npiv + n, cg = npiv + 2 * n, cb = cg + 2;
  // Condensation of every interval's interior unknowns.
  for (int j = 0; j < ntst_; ++j) {
    RowMatrix& w = work_[j];
    w.topLeftCorner(nm, cb) = raw_[j];
    if (!FactorRows(w, npiv, nm, perm_.data() + j * npiv)) return false;
  }
  // The reduced block-bidiagonal system, eliminated sequentially; carry_
  // columns: v_0 | v_cur | g | rhs (the rhs is Solve's).
  const RowMatrix& w0 = work_[0];
  carry_.middleCols(0, n) = w0.block(npiv, cl, n, n);
  carry_.middleCols(n, n) = w0.block(npiv, cr, n, n);
  carry_.middleCols(2 * n, 2) = w0.block(npiv, cg, n, 2);
  for (int k = 1; k < ntst_; ++k) {
    const RowMatrix& wk = work_[k];
    // chain_[k] columns: v_k | v_0 | v_{k+1} | g | rhs (Solve's).
    RowMatrix& s = chain_[k];
    s.setZero();
    s.block(0, 0, n, n) = carry_.middleCols(n, n);
    s.block(0, n, n, n) = carry_.middleCols(0, n);
    s.block(0, 3 * n, n, 2) = carry_.middleCols(2 * n, 2);
    s.block(n, 0, n, n) = wk.block(npiv, cl, n, n);
    s.block(n, 2 * n, n, n) = wk.block(npiv, cr, n, n);
    s.block(n, 3 * n, n, 2) = wk.block(npiv, cg, n, 2);
    if (!FactorRows(s, n, 2 * n, chain_perm_.data() + k * n)) return false;
    carry_.middleCols(0, n) = s.block(n, n, n, n);
    carry_.middleCols(n, n) = s.block(n, 2 * n, n, n);
    carry_.middleCols(2 * n, 2) = s.block(n, 3 * n, n, 2);
  }
  a_star_ = carry_.middleCols(0, n);
  b_star_ = carry_.middleCols(n, n);
  factored_ = true;
  ++factor_generation_;
  return true;
}

void CollocationSystem::IntervalRhs(int j, bool homogeneous) {
  const int nm = n_ * ncol_, npiv = n_ * (ncol_ - 1), cb = npiv + 2 * n_ + 2;
  RowMatrix& w = work_[j];
  if (homogeneous) {
    w.col(cb).head(nm).setZero();
    return;
  }
  rhs_work_ = -res_[j];
  ForwardRows(w, npiv, nm, perm_.data() + j * npiv, rhs_work_.data());
  w.col(cb).head(nm) = rhs_work_;
}

void CollocationSystem::ChainRhs(int k) {
  const int n = n_, cb = n_ * (ncol_ - 1) + 2 * n_ + 2;
  RowMatrix& s = chain_[k];
  stack_rhs_.head(n) = carry_.col(2 * n + 2);
  stack_rhs_.tail(n) = work_[k].block(n_ * (ncol_ - 1), cb, n, 1);
  ForwardRows(s, n, 2 * n, chain_perm_.data() + k * n, stack_rhs_.data());
  s.col(3 * n + 2) = stack_rhs_;
  carry_.col(2 * n + 2) = stack_rhs_.tail(n);
}

bool CollocationSystem::Solve(const Eigen::MatrixXd& border, const Eigen::Vector2d& border_rhs,
                              bool homogeneous, Eigen::VectorXd* du) {
  return Solve(border, border_rhs, homogeneous, du, nullptr, Eigen::Vector2d::Zero(), nullptr);
}

bool CollocationSystem::Solve(const Eigen::MatrixXd& border, const Eigen::Vector2d& border_rhs,
                              bool homogeneous, Eigen::VectorXd* du, const Eigen::MatrixXd* border2,
                              const Eigen::Vector2d& border2_rhs, Eigen::VectorXd* du2) {
  if (!factored_ && !Factor()) return false;
  const int n = n_, m = ncol_, nm = n * m, npiv = n * (m - 1);
  const int cl = npiv, cr = npiv + n, cg = npiv + 2 * n, cb = cg + 2;
  const int nn = n * nodes_;
  const bool two = border2 != nullptr && du2 != nullptr;
  // Border rows: 2, or 4 with the second system's (rows 2, 3); they never
  // pivot, so the collocation rows' elimination (Factor) serves both, and
  // they are eliminated against its pivot rows here.
  const int nb = two ? 4 : 2;
  // The same border rows as the last solve with this factorisation (a
  // chord iteration): only the right-hand side goes through the
  // elimination, with the border rows' stored multipliers.
  const auto same = [](const MatrixXd& a, const MatrixXd& b) {
    return a.rows() == b.rows() && a.cols() == b.cols() && a == b;
  };
  if (border_generation_ == factor_generation_ && border_rows_ == nb && same(border, border_cache_) &&
      (!two || same(*border2, border2_cache_))) {
    Eigen::Vector4d rb = Eigen::Vector4d::Zero();
    rb.head(2) = border_rhs;
    for (int j = 0; j < ntst_; ++j) {
      RowMatrix& w = work_[j];
      IntervalRhs(j, homogeneous);
      for (int r = 0; r < nb; ++r)
        rb[r] += homogeneous ? 0.0 : BorderRhs(&w(nm + r, 0), npiv, rhs_work_.data(), 0.0);
    }
    carry_.col(2 * n + 2) = work_[0].block(npiv, cb, n, 1);
    for (int k = 1; k < ntst_; ++k) {
      ChainRhs(k);
      for (int r = 0; r < nb; ++r)
        rb[r] = BorderRhs(&chain_border_fac_(k, r * n), n, stack_rhs_.data(), rb[r]);
    }
    carry_border_.block(0, 2 * n + 2, nb, 1) = rb.head(nb);
    return FinalSolve(homogeneous, border_rhs, two, border2_rhs, du, du2);
  }
  // Border coefficients on the mesh values (node j m), on g, and its rhs.
  for (int j = 0; j <= ntst_; ++j) {
    mesh_border_.block(0, j * n, 2, n) = border.middleCols(j * m * n, n);
    if (two) mesh_border_.block(2, j * n, 2, n) = border2->middleCols(j * m * n, n);
  }
  Eigen::Matrix<double, 4, 2> g_border = Eigen::Matrix<double, 4, 2>::Zero();
  g_border.topRows(2) = border.middleCols(nn, 2);
  if (two) g_border.bottomRows(2) = border2->middleCols(nn, 2);
  Eigen::Vector4d rhs_border = Eigen::Vector4d::Zero();
  rhs_border.head(2) = border_rhs;
  for (int j = 0; j < ntst_; ++j) {
    RowMatrix& w = work_[j];
    IntervalRhs(j, homogeneous);
    w.bottomRows(4).setZero();
    for (int i = 1; i < m; ++i) {
      w.block(nm, (i - 1) * n, 2, n) = border.middleCols((j * m + i) * n, n);
      if (two) w.block(nm + 2, (i - 1) * n, 2, n) = border2->middleCols((j * m + i) * n, n);
    }
    EliminateAgainst(w, npiv, w, nm, nb);
    mesh_border_.block(0, j * n, nb, n) += w.block(nm, cl, nb, n);
    mesh_border_.block(0, (j + 1) * n, nb, n) += w.block(nm, cr, nb, n);
    g_border.topRows(nb) += w.block(nm, cg, nb, 2);
    rhs_border.head(nb) += w.block(nm, cb, nb, 1);
  }
  // The reduced system's right-hand side and border rows through the
  // chain's stored elimination; carry_border_ columns as carry_'s.
  carry_.col(2 * n + 2) = work_[0].block(npiv, cb, n, 1);
  carry_border_.block(0, 0, nb, n) = mesh_border_.block(0, 0, nb, n);
  carry_border_.block(0, n, nb, n) = mesh_border_.block(0, n, nb, n);
  carry_border_.block(0, 2 * n, nb, 2) = g_border.topRows(nb);
  carry_border_.block(0, 2 * n + 2, nb, 1) = rhs_border.head(nb);
  for (int k = 1; k < ntst_; ++k) {
    RowMatrix& s = chain_[k];
    ChainRhs(k);
    // Border rows, columns v_k | v_0 | v_{k+1} | g | rhs.
    stack_.setZero();
    stack_.block(0, 0, nb, n) = carry_border_.block(0, n, nb, n);
    stack_.block(0, n, nb, n) = carry_border_.block(0, 0, nb, n);
    stack_.block(0, 2 * n, nb, n) = mesh_border_.block(0, (k + 1) * n, nb, n);
    stack_.block(0, 3 * n, nb, 3) = carry_border_.block(0, 2 * n, nb, 3);
    EliminateAgainst(s, n, stack_, 0, nb);
    for (int r = 0; r < nb; ++r) chain_border_fac_.row(k).segment(r * n, n) = stack_.row(r).head(n);
    carry_border_.block(0, 0, nb, n) = stack_.block(0, n, nb, n);
    carry_border_.block(0, n, nb, n) = stack_.block(0, 2 * n, nb, n);
    carry_border_.block(0, 2 * n, nb, 3) = stack_.block(0, 3 * n, nb, 3);
  }
  border_cache_ = border;
  if (two) border2_cache_ = *border2;
  border_rows_ = nb;
  border_generation_ = factor_generation_;
  final_factored_[0] = final_factored_[1] = false;
  return FinalSolve(homogeneous, border_rhs, two, border2_rhs, du, du2);
}

bool CollocationSystem::FinalSolve(bool homogeneous, const Eigen::Vector2d& border_rhs, bool two,
                                   const Eigen::Vector2d& border2_rhs, Eigen::VectorXd* du,
                                   Eigen::VectorXd* du2) {
  const int n = n_;
  // Final (2n + 2) system in (v_0, v_N, g), with the border rows `first`
  // (0, or 2 for the second system); its factorisation is kept for the next
  // solve with the same border rows.
  const int fs = 2 * n + 2;
  const auto final_solve = [&](int first, bool hom, const Eigen::Vector2d& brhs, VectorXd* z) {
    const int which = first / 2;
    VectorXd& scale = final_scale_[which];
    if (!final_factored_[which]) {
      MatrixXd fin = MatrixXd::Zero(fs, fs);
      fin.block(0, 0, n, 2 * n + 2) = carry_.leftCols(2 * n + 2);
      fin.block(n, 0, n, n) = -MatrixXd::Identity(n, n);
      fin.block(n, n, n, n) = MatrixXd::Identity(n, n);
      fin.block(2 * n, 0, 2, 2 * n + 2) = carry_border_.block(first, 0, 2, 2 * n + 2);
      // Row equilibration: the carried rows of a strongly unstable orbit
      // scale like |mu_max| (A* = -B* M), the periodicity rows like 1, so
      // that FullPivLU's relative pivot threshold would call a well-posed
      // system singular at |mu| ~ 1e10. Scaling rows changes no solution.
      scale.resize(fs);
      for (int i = 0; i < fs; ++i) {
        const double sc = fin.row(i).cwiseAbs().maxCoeff();
        if (!(sc > 0.0) || !std::isfinite(sc)) return false;
        fin.row(i) /= sc;
        scale[i] = sc;
      }
      final_lu_[which].compute(fin);
      if (!final_lu_[which].isInvertible()) return false;
      final_factored_[which] = true;
    }
    VectorXd frhs(fs);
    if (hom)
      frhs.head(n).setZero();
    else
      frhs.head(n) = carry_.col(2 * n + 2);
    if (hom)
      frhs.segment(n, n).setZero();
    else
      frhs.segment(n, n) = -per_res_;
    // The second system is homogeneous in the collocation rows: its border
    // rows keep their own right-hand side through the elimination.
    frhs.tail(2) = first == 0 ? Eigen::Vector2d(carry_border_.block(0, 2 * n + 2, 2, 1)) : brhs;
    for (int i = 0; i < fs; ++i) frhs[i] /= scale[i];
    *z = final_lu_[which].solve(frhs);
    return z->allFinite();
  };
  VectorXd z;
  if (!final_solve(0, homogeneous, border_rhs, &z)) return false;
  BackSubstitute(z.head(n), z.segment(n, n), z.tail<2>(), homogeneous, du);
  if (!du->allFinite()) return false;
  if (two) {
    if (!final_solve(2, true, border2_rhs, &z)) return false;
    BackSubstitute(z.head(n), z.segment(n, n), z.tail<2>(), true, du2);
    if (!du2->allFinite()) return false;
  }
  return true;
}

void CollocationSystem::BackSubstitute(const Eigen::VectorXd& v0, const Eigen::VectorXd& vn,
                                       const Eigen::Vector2d& g, bool homogeneous,
                                       Eigen::VectorXd* du) const {
  const int n = n_, m = ncol_, npiv = n * (m - 1);
  const int cl = npiv, cb = npiv + 2 * n + 2;
  du->resize(size());
  Eigen::Map<MatrixXd> prof(du->data(), n, nodes_);
  prof.col(0) = v0;
  prof.col(nodes_ - 1) = vn;
  (*du)[n * nodes_] = g[0];
  (*du)[n * nodes_ + 1] = g[1];
  VectorXd rhs(n);
  for (int k = ntst_ - 1; k >= 1; --k) {
    // chain_[k] columns: v_k | v_0 | v_{k+1} | g | rhs; its top n rows pivot.
    const auto p = chain_[k].topRows(n);
    if (homogeneous)
      rhs.setZero();
    else
      rhs = p.col(3 * n + 2);
    rhs.noalias() -= p.middleCols(n, n) * v0;
    rhs.noalias() -= p.middleCols(2 * n, n) * prof.col((k + 1) * m);
    rhs.noalias() -= p.middleCols(3 * n, 2) * g;
    prof.col(k * m) = p.leftCols(n).triangularView<Eigen::Upper>().solve(rhs);
  }
  if (npiv == 0) return;
  VectorXd ri(npiv);
  for (int j = 0; j < ntst_; ++j) {
    const RowMatrix& w = work_[j];
    if (homogeneous)
      ri.setZero();
    else
      ri = w.col(cb).head(npiv);
    ri.noalias() -= w.block(0, cl, npiv, n) * prof.col(j * m);
    ri.noalias() -= w.block(0, cl + n, npiv, n) * prof.col((j + 1) * m);
    ri.noalias() -= w.block(0, cl + 2 * n, npiv, 2) * g;
    w.topLeftCorner(npiv, npiv).triangularView<Eigen::Upper>().solveInPlace(ri);
    for (int i = 1; i < m; ++i) prof.col(j * m + i) = ri.segment((i - 1) * n, n);
  }
}

Eigen::MatrixXd CollocationSystem::Monodromy() const {
  return -b_star_.partialPivLu().solve(a_star_);
}

std::vector<Eigen::MatrixXd> CollocationSystem::TransferMatrices() const {
  const int n = n_, npiv = n * (ncol_ - 1), cl = npiv, cr = npiv + n;
  std::vector<MatrixXd> t(ntst_);
  for (int j = 0; j < ntst_; ++j) {
    const MatrixXd a = work_[j].block(npiv, cl, n, n), b = work_[j].block(npiv, cr, n, n);
    t[j] = -b.partialPivLu().solve(a);
  }
  return t;
}

Eigen::VectorXcd CollocationSystem::Multipliers() const {
  Eigen::GeneralizedEigenSolver<MatrixXd> ges(a_star_, -b_star_, false);
  const Eigen::VectorXcd alpha = ges.alphas();
  const VectorXd beta = ges.betas();
  Eigen::VectorXcd mu(n_);
  for (int i = 0; i < n_; ++i) {
    if (std::abs(beta[i]) <= 1e-300 * std::max(1.0, std::abs(alpha[i])))
      mu[i] = std::complex<double>(1e300, 0.0);
    else
      mu[i] = alpha[i] / beta[i];
  }
  return mu;
}

Eigen::MatrixXd CollocationSystem::EigenFunction(const Eigen::VectorXd& v0, double mu) const {
  VectorXd du;
  BackSubstitute(v0, mu * v0, Eigen::Vector2d::Zero(), true, &du);
  return Eigen::Map<const MatrixXd>(du.data(), n_, nodes_);
}

void CollocationSystem::IntegralRow(const Eigen::VectorXd& v, bool derivative,
                                    Eigen::VectorXd* out) const {
  const int n = n_, m = ncol_;
  const Eigen::Map<const MatrixXd> prof(v.data(), n, nodes_);
  out->setZero(n * nodes_);
  VectorXd& row = *out;
  VectorXd val(n);
  for (int j = 0; j < ntst_; ++j) {
    const double h = mesh_[j + 1] - mesh_[j];
    for (int k = 0; k < m; ++k) {
      if (derivative)
        val.noalias() = prof.middleCols(j * m, m + 1) * (basis_.d.row(k).transpose() / h);
      else
        val.noalias() = prof.middleCols(j * m, m + 1) * basis_.l.row(k).transpose();
      const double wk = h * basis_.weights[k];
      for (int i = 0; i <= m; ++i) row.segment((j * m + i) * n, n) += (wk * basis_.l(k, i)) * val;
    }
  }
}

}  // namespace vbif
