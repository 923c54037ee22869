#include "vbif/continuation/collocation.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <mutex>
#include <numbers>
#include <stdexcept>
#include <string>
#include <vector>

#include "periodic_internal.h"
#include "vbif/continuation/thread_team.h"
#include "vbif/core/eigen_instances.h"

namespace vbif {

namespace internal {

// Lagrange basis on the nodes i / m (i = 0..m): L_i(z) and L_i'(z).
// (d may be null: the values alone.)
void Lagrange(int m, double z, Eigen::VectorXd* l, Eigen::VectorXd* d) {
  l->resize(m + 1);
  if (d) d->resize(m + 1);
  for (int i = 0; i <= m; ++i) {
    const double si = static_cast<double>(i) / m;
    double prod = 1.0, deriv = 0.0;
    for (int j = 0; j <= m; ++j) {
      if (j == i) continue;
      const double sj = static_cast<double>(j) / m;
      prod *= (z - sj) / (si - sj);
    }
    (*l)[i] = prod;
    if (!d) continue;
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
    (*d)[i] = deriv;
  }
}

}  // namespace internal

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

// Radau IIA points and weights on [0, 1]: the zeros of
// P_m(2z - 1) - P_{m-1}(2z - 1) (Legendre polynomials), the last one z = 1
// (Hairer & Wanner II, Sec. IV.5), found as the sign changes on a fine grid
// refined by bisection to the last bit (they are simple and at least
// ~0.02 apart for m <= 7); the weights integrate 1, z, ..., z^(m-1) exactly.
void RadauIIA(int m, VectorXd* z, VectorXd* w) {
  const auto f = [m](double x) {
    const double t = 2.0 * x - 1.0;
    double p0 = 1.0, p1 = t;
    for (int j = 2; j <= m; ++j) {
      const double p2 = ((2.0 * j - 1.0) * t * p1 - (j - 1.0) * p0) / j;
      p0 = p1;
      p1 = p2;
    }
    return p1 - p0;  // P_m - P_{m-1} (m = 1: t - 1)
  };
  z->resize(m);
  int found = 0;
  const int grid = 4096;
  for (int g = 0; g < grid - 1 && found < m - 1; ++g) {
    double a = static_cast<double>(g) / grid, c = static_cast<double>(g + 1) / grid;
    const bool pa = f(a) > 0.0;
    if (pa == (f(c) > 0.0)) continue;
    while (true) {
      const double mid = 0.5 * (a + c);
      if (mid <= a || mid >= c) break;
      if ((f(mid) > 0.0) == pa) a = mid;
      else c = mid;
    }
    (*z)[found++] = 0.5 * (a + c);
  }
  if (found != m - 1) Invalid("RadauIIA: point search failed");
  (*z)[m - 1] = 1.0;
  MatrixXd v(m, m);
  VectorXd rhs(m);
  for (int k = 0; k < m; ++k) {
    rhs[k] = 1.0 / (k + 1);
    for (int i = 0; i < m; ++i) v(k, i) = std::pow((*z)[i], k);
  }
  *w = v.fullPivLu().solve(rhs);
}

using internal::Lagrange;

// The rows of the work matrices are padded to a multiple of four doubles
// (ld), so that an elimination updates whole vectors of four (GCC's vector
// extensions) from the multiple of four at or below its first column; the
// entries below that column, which the update must not change, are put
// back. Where the CPU has AVX2 an AVX2 clone of the kernels is chosen when
// the library is loaded: the same IEEE operations in the same order, no
// fused multiply-add, so every clone gives the same bits.
using V4 = double __attribute__((vector_size(32), aligned(8)));

#if defined(__GNUC__) && defined(__x86_64__) && !defined(__clang__)
#define VBIF_KERNEL __attribute__((target_clones("avx2", "default")))
#else
#define VBIF_KERNEL
#endif

int Pad4(int cols) { return (cols + 3) & ~3; }

using M4 = long long __attribute__((vector_size(32), aligned(8)));

// rr[q] -= fac pr[q] for q in [q0, ld) (q0 and ld multiples of 4), leaving
// rr[q0..keep) as it was, then rr[keep] = value (q0 - 1 <= keep <= q0 + 3). The
// first vector is blended in registers and stored whole rather than patched
// by scalar stores afterwards: the next elimination step loads that vector
// again, and a vector load of freshly stored scalars waits for them (a
// store-forwarding stall, once per row and pivot; 12-16 % of the
// factorisation's time).
inline void SubtractRow(double* __restrict rr, const double* __restrict pr, double fac, int q0,
                        int keep, double value, int ld) {
  const V4 f = {fac, fac, fac, fac};
  V4 x, y;
  std::memcpy(&x, rr + q0, sizeof x);
  std::memcpy(&y, pr + q0, sizeof y);
  V4 z = x - f * y;
  const M4 lane = {0, 1, 2, 3};
  const long long k = keep - q0;
  const V4 v = {value, value, value, value};
  z = lane < k ? x : z;
  z = lane == k ? v : z;
  std::memcpy(rr + q0, &z, sizeof z);
  for (int q = q0 + 4; q < ld; q += 4) {
    std::memcpy(&x, rr + q, sizeof x);
    std::memcpy(&y, pr + q, sizeof y);
    x -= f * y;
    std::memcpy(rr + q, &x, sizeof x);
  }
  if (keep < q0) rr[keep] = value;
}

// LU factorisation with partial row pivoting of the first npiv columns of
// the first `rows` rows of the row-major a (row stride ld, all rows pivot
// candidates): the multipliers are kept below the diagonal (rows are swapped
// whole, as in LAPACK's getrf) and the pivot rows in perm[0..npiv), so that
// ForwardRows can later apply the same elimination to a right-hand side.
VBIF_KERNEL bool FactorRows(double* a, int ld, int npiv, int rows, int* perm) {
  for (int c = 0; c < npiv; ++c) {
    int p = c;
    double best = std::abs(a[c * ld + c]);
    for (int r = c + 1; r < rows; ++r) {
      const double v = std::abs(a[r * ld + c]);
      if (v > best) best = v, p = r;
    }
    if (!(best > 0.0)) return false;
    perm[c] = p;
    if (p != c) std::swap_ranges(a + c * ld, a + (c + 1) * ld, a + p * ld);
    const double* pr = a + c * ld;
    const double inv = 1.0 / pr[c];
    const int q0 = (c + 1) & ~3;
    for (int r = c + 1; r < rows; ++r) {
      double* rr = a + r * ld;
      const double fac = rr[c] * inv;
      if (fac != 0.0)
        SubtractRow(rr, pr, fac, q0, c, fac, ld);
      else
        rr[c] = fac;
    }
  }
  return true;
}

// Applies FactorRows' elimination (row swaps and multipliers of a) to the
// right-hand side y (size rows): afterwards y[0..npiv) are the pivot rows'
// and y[npiv..rows) the remaining rows' right-hand sides.
void ForwardRows(const double* a, int ld, int npiv, int rows, const int* perm, double* y) {
  // Rows were swapped whole, so the multipliers are in the final row
  // order: all exchanges first, then the unit lower triangle (the same
  // operations, in the same order, as eliminating y alongside), row by row:
  // y[r] -= a[r][c] y[c] for c = 0, 1, ... as the elimination subtracts
  // them, each y[c] (c < r) final by then. Along the contiguous row, with
  // no test of the multiplier (a zero one subtracts an exact zero: the same
  // value for finite y).
  for (int c = 0; c < npiv; ++c)
    if (perm[c] != c) std::swap(y[c], y[perm[c]]);
  for (int r = 1; r < rows; ++r) {
    const double* ar = a + r * ld;
    const int cmax = std::min(r, npiv);
    double s = y[r];
    for (int c = 0; c < cmax; ++c) s -= ar[c] * y[c];
    y[r] = s;
  }
}

// Eliminates the first npiv columns of the rows [first, first + count) of
// m against the pivot rows [0, npiv) of the factor u (FactorRows; both with
// row stride ld, their columns beyond npiv corresponding, the pivot rows'
// right-hand sides in its columns beyond as well): the border rows of a
// bordered solve, which never pivot. The multipliers are left in the
// eliminated columns (for BorderRhs).
VBIF_KERNEL void EliminateAgainst(const double* u, int ld, int npiv, double* m, int first,
                                  int count) {
  for (int c = 0; c < npiv; ++c) {
    const double* pr = u + c * ld;
    const double inv = 1.0 / pr[c];
    const int q0 = (c + 1) & ~3;
    for (int r = first; r < first + count; ++r) {
      double* rr = m + r * ld;
      const double fac = rr[c] * inv;
      if (fac != 0.0) SubtractRow(rr, pr, fac, q0, c, fac, ld);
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

// sum_q a[q] x[q], q < len, in four interleaved partial sums (which the
// compiler keeps in one vector register: no chain of dependent additions).
inline double Dot(const double* a, const double* x, int len) {
  double s[4] = {0.0, 0.0, 0.0, 0.0};
  int q = 0;
  for (; q + 4 <= len; q += 4)
    for (int i = 0; i < 4; ++i) s[i] += a[q + i] * x[q + i];
  for (; q < len; ++q) s[q % 4] += a[q] * x[q];
  return (s[0] + s[1]) + (s[2] + s[3]);
}

// x (size rows) = U^{-1} x for the upper triangle of the first rows x rows
// of the row-major a (stride ld): back substitution.
void UpperSolve(const double* a, int ld, int rows, double* x) {
  for (int r = rows - 1; r >= 0; --r) {
    const double* ar = a + r * ld;
    x[r] = (x[r] - Dot(ar + r + 1, x + r + 1, rows - r - 1)) / ar[r];
  }
}

// UpperSolve on two independent systems at once, row by row: the same
// operations on each, but the two chains of dependent divisions overlap.
void UpperSolve2(const double* a1, double* x1, const double* a2, double* x2, int ld, int rows) {
  for (int r = rows - 1; r >= 0; --r) {
    const double* ar1 = a1 + r * ld;
    const double* ar2 = a2 + r * ld;
    const double d1 = Dot(ar1 + r + 1, x1 + r + 1, rows - r - 1);
    const double d2 = Dot(ar2 + r + 1, x2 + r + 1, rows - r - 1);
    x1[r] = (x1[r] - d1) / ar1[r];
    x2[r] = (x2[r] - d2) / ar2[r];
  }
}

}  // namespace

const char* ToString(CollocationPoints p) {
  return p == CollocationPoints::kRadau ? "radau" : "gauss";
}

CollocationBasis CollocationBasis::Make(int ncol, CollocationPoints kind) {
  if (ncol < 1 || ncol > 7) Invalid("ncol must lie in [1, 7]");
  CollocationBasis b;
  b.ncol = ncol;
  b.kind = kind;
  if (kind == CollocationPoints::kRadau) {
    RadauIIA(ncol, &b.points, &b.weights);
  } else {
    VectorXd x, w;
    GaussLegendre(ncol, &x, &w);
    b.points = (x.array() + 1.0) / 2.0;
    b.weights = w / 2.0;
  }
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

namespace {

// CollocationBasis::Make's result, computed once per (ncol, points): every
// mesh adaptation builds a new system.
const CollocationBasis& CachedBasis(int ncol, CollocationPoints kind) {
  if (ncol < 1 || ncol > 7) Invalid("ncol must lie in [1, 7]");
  static std::once_flag once[2][8];
  static CollocationBasis basis[2][8];
  const int k = kind == CollocationPoints::kRadau ? 1 : 0;
  std::call_once(once[k][ncol], [&] { basis[k][ncol] = CollocationBasis::Make(ncol, kind); });
  return basis[k][ncol];
}

}  // namespace

Eigen::VectorXd UniformMesh(int ntst) {
  if (ntst < 1) Invalid("ntst must be >= 1");
  VectorXd m = VectorXd::LinSpaced(ntst + 1, 0.0, 1.0);
  m[0] = 0.0;
  m[ntst] = 1.0;
  return m;
}

PeriodicOrbit RotatedByIntervals(const PeriodicOrbit& o, int k) {
  const int nt = o.ntst(), m = o.ncol;
  if (k < 0 || k >= nt) Invalid("k must be a mesh point index in [0, ntst)");
  PeriodicOrbit r = o;
  const double base = o.mesh[k];
  for (int i = 0; i < nt; ++i) {
    const double t = o.mesh[(k + i) % nt] - base;
    r.mesh[i] = t < 0.0 ? t + 1.0 : t;
  }
  r.mesh[nt] = 1.0;
  for (int c = 0; c < nt * m; ++c) r.profile.col(c) = o.profile.col((k * m + c) % (nt * m));
  r.profile.col(nt * m) = r.profile.col(0);
  return r;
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
  VectorXd l;
  Lagrange(ncol, (tau - mesh[j]) / h, &l, nullptr);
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
                                     const Eigen::VectorXd& mesh, int ncol,
                                     CollocationPoints points)
    : vf_(vf), pidx_(param_index), n_(vf.dim()), mesh_(mesh) {
  if (param_index < 0 || param_index >= vf.num_params()) Invalid("param_index out of range");
  basis_ = CachedBasis(ncol, points);
  ncol_ = ncol;
  ntst_ = static_cast<int>(mesh.size()) - 1;
  if (ntst_ < 1 || mesh[0] != 0.0 || mesh[ntst_] != 1.0) Invalid("mesh must run from 0 to 1");
  for (int j = 0; j < ntst_; ++j)
    if (!(mesh[j + 1] > mesh[j])) Invalid("mesh must be strictly increasing");
  nodes_ = ntst_ * ncol_ + 1;
  const int n = n_, m = ncol_, nm = n * m, npiv = n * (m - 1);
  lk_.resize(m * (m + 1));
  dk_.resize(m * (m + 1));
  for (int k = 0; k < m; ++k)
    for (int i = 0; i <= m; ++i) {
      lk_[k * (m + 1) + i] = basis_.l(k, i);
      dk_[k * (m + 1) + i] = basis_.d(k, i);
    }
  // Columns: interior | left | right | T p | rhs, padded.
  ld_ = Pad4(npiv + 2 * n + 3);
  // Two border rows, and two more for a second, homogeneous system.
  work_.assign(ntst_, RowMatrix::Zero(nm + 4, ld_));
  res_.assign(ntst_, VectorXd::Zero(nm));
  per_res_ = VectorXd::Zero(n);
  perm_.assign(static_cast<size_t>(ntst_) * npiv, 0);
  // Columns: v_k | v_0 | v_{k+1} | g | rhs, padded.
  ldc_ = Pad4(3 * n + 3);
  chain_.assign(ntst_, RowMatrix::Zero(2 * n, ldc_));
  chain_perm_.assign(static_cast<size_t>(ntst_) * n, 0);
  stack_ = RowMatrix::Zero(4, ldc_);
  stack_rhs_ = VectorXd::Zero(2 * n);
  chain_border_fac_ = RowMatrix::Zero(ntst_, 4 * n);
  back_work_ = VectorXd::Zero(3 * n + 2);
  carry_ = RowMatrix::Zero(n, 2 * n + 3);
  carry_border_ = RowMatrix::Zero(4, 2 * n + 3);
  mesh_border_ = RowMatrix::Zero(4, n * (ntst_ + 1));
  a_star_ = MatrixXd::Zero(n, n);
  b_star_ = MatrixXd::Zero(n, n);
  interval_border_rhs_.assign(static_cast<size_t>(ntst_) * 4, 0.0);
  interval_status_.assign(ntst_, 0.0);
  SetTeam(nullptr);
}

void CollocationSystem::SetTeam(ThreadTeam* team) {
  team_ = team != nullptr && team->size() > 1 ? team : nullptr;
  const int n = n_, m = ncol_;
  slots_.clear();
  slots_.resize(team_ ? team_->size() : 1);
  for (Slot& s : slots_) {
    s.x = VectorXd::Zero(n);
    s.rk = VectorXd::Zero(n);
    s.f = VectorXd::Zero(n);
    s.rhs = VectorXd::Zero(n * m);
    s.back = VectorXd::Zero(3 * n + 2);
    s.jx = VectorXd::Zero(n * n);
    s.jp = VectorXd::Zero(n);
  }
}

template <typename F>
void CollocationSystem::ForIntervals(F&& fn) const {
  if (team_ == nullptr) {
    for (int j = 0; j < ntst_; ++j) fn(j, 0);
    return;
  }
  team_->For(ntst_, [&fn](int begin, int end, int slot) {
    for (int j = begin; j < end; ++j) fn(j, slot);
  });
}

template <typename F>
void CollocationSystem::ForPairs(F&& fn) const {
  const int pairs = (ntst_ + 1) / 2;
  if (team_ == nullptr) {
    for (int q = 0; q < pairs; ++q) fn(q, 0);
    return;
  }
  team_->For(pairs, [&fn](int begin, int end, int slot) {
    for (int q = begin; q < end; ++q) fn(q, slot);
  });
}

Eigen::VectorXd CollocationSystem::Pack(const PeriodicOrbit& orbit) const {
  if (orbit.profile.rows() != n_ || orbit.profile.cols() != nodes_ || orbit.ncol != ncol_ ||
      orbit.points != basis_.kind)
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
  o.points = basis_.kind;
  o.profile = Eigen::Map<const MatrixXd>(u.data(), n_, nodes_);
  o.period = u[n_ * nodes_];
  o.params = params;
  o.params[pidx_] = u[n_ * nodes_ + 1];
  return o;
}

namespace {

// x[a] = sum_i nodes[i n + a] b[i] over an interval's m + 1 nodes (n
// states each, node-major) with basis values b: each state's sum in node
// order, accumulated in a register. NT > 0: n = NT at compile time
// (unrolled), 0: n at run time.
template <int NT>
void NodeSums(const double* __restrict nodes, int n_run, int m, const double* __restrict b,
              double* __restrict x) {
  const int n = NT > 0 ? NT : n_run;
  for (int a = 0; a < n; ++a) {
    double s = nodes[a] * b[0];
    for (int i = 1; i <= m; ++i) s += nodes[i * n + a] * b[i];
    x[a] = s;
  }
}

// u(z_k) and u'(z_k) on one interval from its nodes and point k's basis
// values lk, dk: NodeSums of both in one loop (the same sums; fused, as
// the linearisation needs both: two passes took 40 % more instructions), the
// derivative's times inv_h = 1 / h.
template <int NT>
void PointSums(const double* __restrict nodes, int n_run, int m, const double* __restrict lk,
               const double* __restrict dk, double inv_h, double* __restrict x,
               double* __restrict dx) {
  const int n = NT > 0 ? NT : n_run;
  for (int a = 0; a < n; ++a) {
    double s = nodes[a] * lk[0], t = nodes[a] * dk[0];
    for (int i = 1; i <= m; ++i) {
      s += nodes[i * n + a] * lk[i];
      t += nodes[i * n + a] * dk[i];
    }
    x[a] = s;
    dx[a] = t * inv_h;
  }
}

// The collocation rows (k n + a, a < n) of point k in the interval's work
// matrix w (row stride ld): -T L_i(z_k) J + L_i'(z_k) / h I in node i's
// columns col[i] (sk = -T L_i(z_k), dkh = L_i'(z_k) / h), -f in column cg
// and -T df/dp in cg + 1; jx row-major. NT as for PointSums.
template <int NT>
void PointRows(double* __restrict w, int ld, int k, int n_run, int m, const double* __restrict jx,
               const double* __restrict sk, const double* __restrict dkh, const int* col,
               const double* __restrict f, const double* __restrict jp, double period, int cg) {
  const int n = NT > 0 ? NT : n_run;
  for (int a = 0; a < n; ++a) {
    double* row = w + (k * n + a) * ld;
    const double* ja = jx + a * n;
    for (int i = 0; i <= m; ++i) {
      const double s = sk[i];
      double* blk = row + col[i];
      for (int b = 0; b < n; ++b) blk[b] = s * ja[b];
      blk[a] += dkh[i];
    }
    row[cg] = -f[a];
    row[cg + 1] = -period * jp[a];
  }
}

// fn.template operator()<NT>() with NT = n for the unrolled kernels' sizes
// 2..5, NT = 0 (n at run time) for any other n.
template <typename F>
void WithDim(int n, F&& fn) {
  switch (n) {
    case 2: return fn.template operator()<2>();
    case 3: return fn.template operator()<3>();
    case 4: return fn.template operator()<4>();
    case 5: return fn.template operator()<5>();
    default: return fn.template operator()<0>();
  }
}

}  // namespace

void CollocationSystem::PointValues(const double* nodes, int k, double h, double* x,
                                    double* dx) const {
  // With the basis values of point k (lk_, dk_: row-major).
  const int m = ncol_;
  const double* lk = lk_.data() + k * (m + 1);
  const double* dk = dk_.data() + k * (m + 1);
  const double inv_h = 1.0 / h;
  WithDim(n_, [&]<int NT>() { PointSums<NT>(nodes, n_, m, lk, dk, inv_h, x, dx); });
}

EvalStatus CollocationSystem::Linearize(const Eigen::VectorXd& u, const Eigen::VectorXd& params) {
  const int n = n_, m = ncol_, npiv = n * (m - 1), ld = ld_;
  const int cl = npiv, cr = npiv + n, cg = npiv + 2 * n;
  const Eigen::Map<const MatrixXd> prof(u.data(), n, nodes_);
  const double period = u[n * nodes_];
  pfull_ = params;
  pfull_[pidx_] = u[n * nodes_ + 1];
  const auto col_of = [&](int i) { return i == 0 ? cl : (i == m ? cr : (i - 1) * n); };
  factored_ = linearized_ = false;
  constexpr double kUndef = std::numeric_limits<double>::infinity();
  ForIntervals([&](int j, int slot) {
    Slot& sl = slots_[slot];
    const double h = mesh_[j + 1] - mesh_[j];
    // The Jacobian goes straight into the work matrix (row-major), which
    // Factor then eliminates in place.
    double* w = work_[j].data();
    VectorXd& r = res_[j];
    double rnorm = 0.0;
    for (int k = 0; k < m; ++k) {
      PointValues(u.data() + j * m * n, k, h, sl.x.data(), sl.rk.data());
      if (vf_.JacobianColumn(sl.x.data(), pfull_, pidx_, sl.f.data(), sl.jx.data(), sl.jp.data()) !=
          EvalStatus::kOk) {
        interval_status_[j] = kUndef;
        return;
      }
      // Per node i (ncol <= 7): L_i'(z_k) / h, -T L_i(z_k) and its columns.
      double dkh[8], sk[8];
      int col[8];
      for (int i = 0; i <= m; ++i) {
        dkh[i] = basis_.d(k, i) / h;
        sk[i] = -period * basis_.l(k, i);
        col[i] = col_of(i);
      }
      const double* jx = sl.jx.data();
      WithDim(n, [&]<int NT>() {
        PointRows<NT>(w, ld, k, n, m, jx, sk, dkh, col, sl.f.data(), sl.jp.data(), period, cg);
      });
      for (int a = 0; a < n; ++a) {
        const double v = sl.rk[a] - period * sl.f[a];
        r[k * n + a] = v;
        rnorm = std::max(rnorm, std::abs(v));
      }
    }
    interval_status_[j] = rnorm;
  });
  // (The maximum is the same in any grouping.)
  double rnorm = 0.0;
  for (int j = 0; j < ntst_; ++j) {
    if (interval_status_[j] == kUndef) return EvalStatus::kUndefined;
    rnorm = std::max(rnorm, interval_status_[j]);
  }
  per_res_ = prof.col(nodes_ - 1) - prof.col(0);
  residual_norm_ = std::max(rnorm, per_res_.lpNorm<Eigen::Infinity>());
  if (!std::isfinite(residual_norm_)) return EvalStatus::kUndefined;
  linearized_ = true;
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
  constexpr double kUndef = std::numeric_limits<double>::infinity();
  double rnorm = (prof.col(nodes_ - 1) - prof.col(0)).lpNorm<Eigen::Infinity>();
  if (store) per_res_ = prof.col(nodes_ - 1) - prof.col(0);
  ForIntervals([&](int j, int slot) {
    Slot& sl = slots_[slot];
    const double h = mesh_[j + 1] - mesh_[j];
    double norm = 0.0;
    for (int k = 0; k < m; ++k) {
      PointValues(u.data() + j * m * n, k, h, sl.x.data(), sl.rk.data());
      if (vf_.F(sl.x, pfull_, &sl.f) != EvalStatus::kOk) {
        interval_status_[j] = kUndef;
        return;
      }
      for (int a = 0; a < n; ++a) {
        const double v = sl.rk[a] - period * sl.f[a];
        if (store) res_[j][k * n + a] = v;
        norm = std::max(norm, std::abs(v));
      }
    }
    interval_status_[j] = norm;
  });
  for (int j = 0; j < ntst_; ++j) {
    if (interval_status_[j] == kUndef) return kUndef;
    rnorm = std::max(rnorm, interval_status_[j]);
  }
  return std::isfinite(rnorm) ? rnorm : kUndef;
}

bool CollocationSystem::Factor() {
  if (factored_) return true;
  // The elimination works in place: once started, the Jacobian is gone.
  if (!linearized_) return false;
  linearized_ = false;
  const int n = n_, m = ncol_, nm = n * m, npiv = n * (m - 1), ld = ld_, lc = ldc_;
  const int cl = npiv, cr = npiv + n, cg = npiv + 2 * n;
  // Condensation of every interval's interior unknowns.
  ForIntervals([&](int j, int) {
    interval_status_[j] = FactorRows(work_[j].data(), ld, npiv, nm, perm_.data() + j * npiv) ? 0.0 : 1.0;
  });
  for (int j = 0; j < ntst_; ++j)
    if (interval_status_[j] != 0.0) return false;
  // The reduced block-bidiagonal system, eliminated sequentially; carry_
  // columns: v_0 | v_cur | g | rhs (the rhs is Solve's).
  const int cc = 2 * n + 3;
  double* carry = carry_.data();
  for (int a = 0; a < n; ++a) {
    const double* src = work_[0].data() + (npiv + a) * ld;
    double* dst = carry + a * cc;
    std::copy(src + cl, src + cl + n, dst);
    std::copy(src + cr, src + cr + n, dst + n);
    std::copy(src + cg, src + cg + 2, dst + 2 * n);
  }
  for (int k = 1; k < ntst_; ++k) {
    // chain_[k] columns: v_k | v_0 | v_{k+1} | g | rhs (Solve's).
    double* s = chain_[k].data();
    std::fill(s, s + 2 * n * lc, 0.0);
    for (int a = 0; a < n; ++a) {
      const double* c = carry + a * cc;
      double* top = s + a * lc;
      std::copy(c + n, c + 2 * n, top);
      std::copy(c, c + n, top + n);
      std::copy(c + 2 * n, c + 2 * n + 2, top + 3 * n);
      const double* src = work_[k].data() + (npiv + a) * ld;
      double* bot = s + (n + a) * lc;
      std::copy(src + cl, src + cl + n, bot);
      std::copy(src + cr, src + cr + n, bot + 2 * n);
      std::copy(src + cg, src + cg + 2, bot + 3 * n);
    }
    if (!FactorRows(s, lc, n, 2 * n, chain_perm_.data() + k * n)) return false;
    for (int a = 0; a < n; ++a) {
      const double* bot = s + (n + a) * lc;
      double* c = carry + a * cc;
      std::copy(bot + n, bot + 3 * n, c);
      std::copy(bot + 3 * n, bot + 3 * n + 2, c + 2 * n);
    }
  }
  a_star_ = carry_.leftCols(n);
  b_star_ = carry_.middleCols(n, n);
  factored_ = true;
  ++factor_generation_;
  return true;
}

void CollocationSystem::IntervalRhs(int j, bool homogeneous, double* y) {
  const int nm = n_ * ncol_, npiv = n_ * (ncol_ - 1), cb = npiv + 2 * n_ + 2, ld = ld_;
  double* w = work_[j].data();
  if (homogeneous) {
    for (int r = 0; r < nm; ++r) w[r * ld + cb] = 0.0;
    return;
  }
  const double* res = res_[j].data();
  for (int r = 0; r < nm; ++r) y[r] = -res[r];
  ForwardRows(w, ld, npiv, nm, perm_.data() + j * npiv, y);
  for (int r = 0; r < nm; ++r) w[r * ld + cb] = y[r];
}

void CollocationSystem::ChainRhs(int k) {
  const int n = n_, npiv = n_ * (ncol_ - 1), cb = npiv + 2 * n_ + 2, ld = ld_, lc = ldc_;
  const int cc = 2 * n + 3;
  double* s = chain_[k].data();
  double* y = stack_rhs_.data();
  double* carry = carry_.data();
  const double* w = work_[k].data();
  for (int a = 0; a < n; ++a) {
    y[a] = carry[a * cc + 2 * n + 2];
    y[n + a] = w[(npiv + a) * ld + cb];
  }
  ForwardRows(s, lc, n, 2 * n, chain_perm_.data() + k * n, y);
  for (int r = 0; r < 2 * n; ++r) s[r * lc + 3 * n + 2] = y[r];
  for (int a = 0; a < n; ++a) carry[a * cc + 2 * n + 2] = y[n + a];
}

bool CollocationSystem::Solve(const Eigen::MatrixXd& border, const Eigen::Vector2d& border_rhs,
                              bool homogeneous, Eigen::VectorXd* du) {
  return Solve(border, border_rhs, homogeneous, du, nullptr, Eigen::Vector2d::Zero(), nullptr);
}

bool CollocationSystem::Solve(const Eigen::MatrixXd& border, const Eigen::Vector2d& border_rhs,
                              bool homogeneous, Eigen::VectorXd* du, const Eigen::MatrixXd* border2,
                              const Eigen::Vector2d& border2_rhs, Eigen::VectorXd* du2) {
  if (!factored_ && !Factor()) return false;
  const int n = n_, m = ncol_, nm = n * m, npiv = n * (m - 1), ld = ld_, lc = ldc_;
  const int cl = npiv, cr = npiv + n, cg = npiv + 2 * n, cb = cg + 2;
  const int nn = n * nodes_, cc = 2 * n + 3, mb = n * (ntst_ + 1);
  const bool two = border2 != nullptr && du2 != nullptr;
  // Border rows: 2, or 4 with the second system's (rows 2, 3); they never
  // pivot, so the collocation rows' elimination (Factor) serves both, and
  // they are eliminated against its pivot rows here.
  const int nb = two ? 4 : 2;
  const auto border_row = [&](int r) -> const MatrixXd& { return r < 2 ? border : *border2; };
  // The same border rows as the last solve with this factorisation (a
  // chord iteration): only the right-hand side goes through the
  // elimination, with the border rows' stored multipliers.
  const auto same = [](const MatrixXd& a, const MatrixXd& b) {
    return a.rows() == b.rows() && a.cols() == b.cols() && a == b;
  };
  if (border_generation_ == factor_generation_ && border_rows_ == nb && same(border, border_cache_) &&
      (!two || same(*border2, border2_cache_))) {
    double rb[4] = {border_rhs[0], border_rhs[1], 0.0, 0.0};
    ForIntervals([&](int j, int slot) {
      double* y = slots_[slot].rhs.data();
      IntervalRhs(j, homogeneous, y);
      if (homogeneous) return;
      const double* w = work_[j].data();
      for (int r = 0; r < nb; ++r)
        interval_border_rhs_[j * 4 + r] = BorderRhs(w + (nm + r) * ld, npiv, y, 0.0);
    });
    if (!homogeneous)
      for (int j = 0; j < ntst_; ++j)
        for (int r = 0; r < nb; ++r) rb[r] += interval_border_rhs_[j * 4 + r];
    for (int a = 0; a < n; ++a) carry_(a, 2 * n + 2) = work_[0](npiv + a, cb);
    for (int k = 1; k < ntst_; ++k) {
      ChainRhs(k);
      for (int r = 0; r < nb; ++r)
        rb[r] = BorderRhs(&chain_border_fac_(k, r * n), n, stack_rhs_.data(), rb[r]);
    }
    for (int r = 0; r < nb; ++r) carry_border_(r, 2 * n + 2) = rb[r];
    return FinalSolve(homogeneous, border_rhs, two, border2_rhs, du, du2);
  }
  // Border coefficients on the mesh values (node j m), on g, and its rhs
  // (mesh_border_ row-major: row r, column j n + i).
  double* mbd = mesh_border_.data();
  for (int r = 0; r < nb; ++r) {
    const MatrixXd& bm = border_row(r);
    const int br = r % 2;
    for (int j = 0; j <= ntst_; ++j)
      for (int i = 0; i < n; ++i) mbd[r * mb + j * n + i] = bm(br, j * m * n + i);
  }
  double g_border[4][2] = {}, rhs_border[4] = {border_rhs[0], border_rhs[1], 0.0, 0.0};
  for (int r = 0; r < nb; ++r)
    for (int c = 0; c < 2; ++c) g_border[r][c] = border_row(r)(r % 2, nn + c);
  ForIntervals([&](int j, int slot) {
    double* w = work_[j].data();
    IntervalRhs(j, homogeneous, slots_[slot].rhs.data());
    for (int r = 0; r < 4; ++r) {
      double* wr = w + (nm + r) * ld;
      std::fill(wr, wr + ld, 0.0);
      if (r >= nb) continue;
      const MatrixXd& bm = border_row(r);
      const int br = r % 2;
      for (int i = 1; i < m; ++i)
        for (int q = 0; q < n; ++q) wr[(i - 1) * n + q] = bm(br, (j * m + i) * n + q);
    }
    EliminateAgainst(w, ld, npiv, w, nm, nb);
  });
  // The border rows' sums over the intervals, in order.
  for (int j = 0; j < ntst_; ++j) {
    const double* w = work_[j].data();
    for (int r = 0; r < nb; ++r) {
      const double* wr = w + (nm + r) * ld;
      double* mr = mbd + r * mb;
      for (int q = 0; q < n; ++q) {
        mr[j * n + q] += wr[cl + q];
        mr[(j + 1) * n + q] += wr[cr + q];
      }
      g_border[r][0] += wr[cg];
      g_border[r][1] += wr[cg + 1];
      rhs_border[r] += wr[cb];
    }
  }
  // The reduced system's right-hand side and border rows through the
  // chain's stored elimination; carry_border_ columns as carry_'s.
  for (int a = 0; a < n; ++a) carry_(a, 2 * n + 2) = work_[0](npiv + a, cb);
  double* cbd = carry_border_.data();
  for (int r = 0; r < nb; ++r) {
    double* cr_ = cbd + r * cc;
    std::copy(mbd + r * mb, mbd + r * mb + 2 * n, cr_);
    cr_[2 * n] = g_border[r][0];
    cr_[2 * n + 1] = g_border[r][1];
    cr_[2 * n + 2] = rhs_border[r];
  }
  double* st = stack_.data();
  for (int k = 1; k < ntst_; ++k) {
    const double* s = chain_[k].data();
    ChainRhs(k);
    // Border rows, columns v_k | v_0 | v_{k+1} | g | rhs.
    for (int r = 0; r < nb; ++r) {
      double* sr = st + r * lc;
      const double* cr_ = cbd + r * cc;
      std::fill(sr, sr + lc, 0.0);
      std::copy(cr_ + n, cr_ + 2 * n, sr);
      std::copy(cr_, cr_ + n, sr + n);
      std::copy(mbd + r * mb + (k + 1) * n, mbd + r * mb + (k + 2) * n, sr + 2 * n);
      std::copy(cr_ + 2 * n, cr_ + 2 * n + 3, sr + 3 * n);
    }
    EliminateAgainst(s, lc, n, st, 0, nb);
    for (int r = 0; r < nb; ++r) {
      const double* sr = st + r * lc;
      double* cr_ = cbd + r * cc;
      std::copy(sr, sr + n, &chain_border_fac_(k, r * n));
      std::copy(sr + n, sr + 3 * n, cr_);
      std::copy(sr + 3 * n, sr + 3 * n + 3, cr_ + 2 * n);
    }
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
  const int n = n_, m = ncol_, npiv = n * (m - 1), ld = ld_, lc = ldc_;
  const int cl = npiv, cb = npiv + 2 * n + 2;
  du->resize(size());
  double* x = du->data();
  std::copy(v0.data(), v0.data() + n, x);
  std::copy(vn.data(), vn.data() + n, x + n * (nodes_ - 1));
  x[n * nodes_] = g[0];
  x[n * nodes_ + 1] = g[1];
  // z: the known values in the order of the columns they multiply.
  double* z = back_work_.data();
  std::copy(v0.data(), v0.data() + n, z + n);
  z[3 * n] = g[0];
  z[3 * n + 1] = g[1];
  for (int k = ntst_ - 1; k >= 1; --k) {
    // chain_[k] columns: v_k | v_0 | v_{k+1} | g | rhs; its top n rows pivot.
    const double* s = chain_[k].data();
    double* xk = x + k * m * n;
    std::copy(x + (k + 1) * m * n, x + (k + 1) * m * n + n, z + 2 * n);
    for (int a = 0; a < n; ++a) {
      const double* sr = s + a * lc;
      xk[a] = (homogeneous ? 0.0 : sr[3 * n + 2]) - Dot(sr + n, z + n, 2 * n + 2);
    }
    UpperSolve(s, lc, n, xk);
  }
  if (npiv == 0) return;
  // Interval j's interior nodes j m + 1 .. j m + m - 1 (contiguous in du)
  // before its back substitution.
  const auto interior_rhs = [&](int j, double* zj) {
    const double* w = work_[j].data();
    // Columns left | right | g.
    std::copy(x + j * m * n, x + j * m * n + n, zj);
    std::copy(x + (j + 1) * m * n, x + (j + 1) * m * n + n, zj + n);
    zj[2 * n] = g[0];
    zj[2 * n + 1] = g[1];
    double* ri = x + (j * m + 1) * n;
    for (int a = 0; a < npiv; ++a) {
      const double* wr = w + a * ld;
      ri[a] = (homogeneous ? 0.0 : wr[cb]) - Dot(wr + cl, zj, 2 * n + 2);
    }
    return ri;
  };
  // Intervals in pairs (2 q, 2 q + 1), their back substitutions interleaved.
  ForPairs([&](int q, int slot) {
    double* zj = slots_[slot].back.data();
    const int j = 2 * q;
    double* r1 = interior_rhs(j, zj);
    if (j + 1 == ntst_) {
      UpperSolve(work_[j].data(), ld, npiv, r1);
      return;
    }
    double* r2 = interior_rhs(j + 1, zj);
    UpperSolve2(work_[j].data(), r1, work_[j + 1].data(), r2, ld, npiv);
  });
}

Eigen::MatrixXd CollocationSystem::Monodromy() const {
  return -b_star_.partialPivLu().solve(a_star_);
}

std::vector<Eigen::MatrixXd> CollocationSystem::TransferMatrices() const {
  const int n = n_, npiv = n * (ncol_ - 1), cl = npiv, cr = npiv + n;
  std::vector<MatrixXd> t(ntst_);
  ForIntervals([&](int j, int) {
    const MatrixXd a = work_[j].block(npiv, cl, n, n), b = work_[j].block(npiv, cr, n, n);
    t[j] = -b.partialPivLu().solve(a);
  });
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
  const int m = ncol_;
  out->setZero(n_ * nodes_);
  double* row = out->data();
  // v or v' at the point (NodeSums: PointSums' sums, of the one needed),
  // in a local array for the unrolled sizes, else in the workspace
  // BackSubstitute also uses.
  back_work_.resize(std::max<Eigen::Index>(back_work_.size(), n_));
  WithDim(n_, [&]<int NT>() {
    const int n = NT > 0 ? NT : n_;
    double local[NT > 0 ? NT : 1];
    double* __restrict w = NT > 0 ? local : back_work_.data();
    for (int j = 0; j < ntst_; ++j) {
      const double h = mesh_[j + 1] - mesh_[j];
      const double inv_h = 1.0 / h;
      const double* __restrict nodes = v.data() + j * m * n;
      for (int k = 0; k < m; ++k) {
        const double* __restrict lk = lk_.data() + k * (m + 1);
        const double* __restrict b = derivative ? dk_.data() + k * (m + 1) : lk;
        NodeSums<NT>(nodes, n, m, b, w);
        if (derivative)
          for (int a = 0; a < n; ++a) w[a] *= inv_h;
        const double wk = h * basis_.weights[k];
        for (int i = 0; i <= m; ++i) {
          const double c = wk * lk[i];
          double* __restrict r = row + (j * m + i) * n;
          for (int a = 0; a < n; ++a) r[a] += c * w[a];
        }
      }
    }
  });
}

}  // namespace vbif
