#include "vbif/continuation/hopf.h"

#include "hopf_internal.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <utility>

#include "vbif/core/eigen_instances.h"

namespace vbif {
namespace {

using internal::AdjointEigenvector;
using internal::CanonicalPhase;

using Eigen::MatrixXcd;
using Eigen::MatrixXd;
using Eigen::VectorXcd;
using Eigen::VectorXd;
using Complex = std::complex<double>;

constexpr double kEps = std::numeric_limits<double>::epsilon();
const double kDefaultBStep = std::cbrt(kEps);             // 6.06e-6
const double kDefaultCStep = std::sqrt(std::sqrt(kEps));  // 1.22e-4

[[noreturn]] void Invalid(const std::string& msg) { throw std::invalid_argument(msg); }

void CheckVector(const char* name, const VectorXd& v, Eigen::Index n) {
  if (v.size() != n) {
    std::ostringstream os;
    os << name << " has size " << v.size() << ", expected " << n;
    Invalid(os.str());
  }
  if (!v.allFinite()) Invalid(std::string(name) + " has non-finite entries");
}

void CheckVector(const char* name, const VectorXcd& v, Eigen::Index n) {
  if (v.size() != n) {
    std::ostringstream os;
    os << name << " has size " << v.size() << ", expected " << n;
    Invalid(os.str());
  }
  if (!v.allFinite()) Invalid(std::string(name) + " has non-finite entries");
}

template <class Options>
void ThrowIfInvalid(const Options& options) {
  std::string error;
  if (!options.IsValid(&error)) Invalid(error);
}

bool PositiveFinite(double v) { return std::isfinite(v) && v > 0.0; }

double InfNorm(const MatrixXd& a) {
  return a.size() == 0 ? 0.0 : a.cwiseAbs().rowwise().sum().maxCoeff();
}

double SpectralScale(const VectorXcd& eigenvalues) {
  double s = 0.0;
  for (Eigen::Index i = 0; i < eigenvalues.size(); ++i) s = std::max(s, std::abs(eigenvalues[i]));
  return s;
}

VectorXcd Eigenvalues(const MatrixXd& j) {
  Eigen::EigenSolver<MatrixXd> es(j, /*computeEigenvectors=*/false);
  return es.eigenvalues();
}

// ---------------------------------------------------------------------------
// Differences of the exact Jacobian.

// Evaluates J_x (and optionally one column of J_p) of a vector field at
// perturbed states, counting evaluations.
class JacobianProbe {
 public:
  JacobianProbe(const VectorField& vf, const VectorXd& x, const VectorXd& params,
                const MultilinearOptions& options)
      : vf_(vf), x_(x), params_(params) {
    if (options.x_scale.size() == 0) {
      scale_ = x.cwiseAbs().cwiseMax(1.0);
    } else {
      scale_ = options.x_scale;
    }
    b_step_ = options.b_step > 0.0 ? options.b_step : kDefaultBStep;
    c_step_ = options.c_step > 0.0 ? options.c_step : kDefaultCStep;
  }

  int evaluations() const { return evaluations_; }
  double b_step() const { return b_step_; }
  double c_step() const { return c_step_; }

  // The parameter t for which t v has scaled inf-norm `step` (0 if v = 0).
  double StepFor(const VectorXd& v, double step) const {
    const double nv = (v.array().abs() / scale_.array()).maxCoeff();
    return nv > 0.0 ? step / nv : 0.0;
  }

  // J_x (and J_p if jp) at x + d.
  bool At(const VectorXd& d, MatrixXd* jx, MatrixXd* jp = nullptr) {
    ++evaluations_;
    const VectorXd xp = x_ + d;
    if (vf_.Jacobian(xp, params_, nullptr, jx, jp) != EvalStatus::kOk) return false;
    return jx->allFinite() && (!jp || jp->allFinite());
  }

  // D J[v] = d/dt J_x(x + t v) by the central difference with scaled step
  // `step` (and, if dp, d/dt J_p(x + t v)(:, param)).
  bool Directional(const VectorXd& v, double step, MatrixXd* dj, VectorXd* dp = nullptr,
                   int param = 0) {
    const Eigen::Index n = x_.size();
    const double t = StepFor(v, step);
    if (t == 0.0) {
      dj->setZero(n, n);
      if (dp) dp->setZero(n);
      return true;
    }
    MatrixXd jp, jm, pp, pm;
    if (!At(t * v, &jp, dp ? &pp : nullptr) || !At(-t * v, &jm, dp ? &pm : nullptr)) return false;
    *dj = (jp - jm) / (2.0 * t);
    if (dp) *dp = (pp.col(param) - pm.col(param)) / (2.0 * t);
    return true;
  }

  // D^2 J[w, w] = d^2/dt^2 J_x(x + t w) by the three-point second difference
  // (j0 = J_x(x)).
  bool SecondDirectional(const VectorXd& w, double step, const MatrixXd& j0, MatrixXd* d2) {
    const Eigen::Index n = x_.size();
    const double t = StepFor(w, step);
    if (t == 0.0) {
      d2->setZero(n, n);
      return true;
    }
    MatrixXd jp, jm;
    if (!At(t * w, &jp) || !At(-t * w, &jm)) return false;
    *d2 = (jp - 2.0 * j0 + jm) / (t * t);
    return true;
  }

  // D^2 J[v, w] by the four-point mixed difference.
  bool Mixed(const VectorXd& v, const VectorXd& w, double step, MatrixXd* d2) {
    const Eigen::Index n = x_.size();
    const double s = StepFor(v, step), r = StepFor(w, step);
    if (s == 0.0 || r == 0.0) {
      d2->setZero(n, n);
      return true;
    }
    MatrixXd a, b, c, d;
    if (!At(s * v + r * w, &a) || !At(s * v - r * w, &b) || !At(-s * v + r * w, &c) ||
        !At(-s * v - r * w, &d))
      return false;
    *d2 = (a - b - c + d) / (4.0 * s * r);
    return true;
  }

 private:
  const VectorField& vf_;
  const VectorXd& x_;
  const VectorXd& params_;
  VectorXd scale_;
  double b_step_ = 0.0, c_step_ = 0.0;
  int evaluations_ = 0;
};

void CheckPoint(const VectorField& vf, const VectorXd& x, const VectorXd& params,
                const char* x_name, const char* p_name) {
  CheckVector(x_name, x, vf.dim());
  CheckVector(p_name, params, vf.num_params());
}

void CheckDifferenceOptions(const MultilinearOptions& options, Eigen::Index n) {
  ThrowIfInvalid(options);
  if (options.x_scale.size() != 0 && options.x_scale.size() != n) {
    std::ostringstream os;
    os << "MultilinearOptions.x_scale has size " << options.x_scale.size() << ", expected " << n;
    Invalid(os.str());
  }
}

// ---------------------------------------------------------------------------
// Hopf helpers.

std::optional<int> NearestComplex(const VectorXcd& eigenvalues, double imag_tol,
                                  const std::function<double(const Complex&)>& distance) {
  const double s = SpectralScale(eigenvalues);
  std::optional<int> best;
  double best_d = 0.0, best_im = 0.0;
  for (Eigen::Index i = 0; i < eigenvalues.size(); ++i) {
    const Complex l = eigenvalues[i];
    if (!(l.imag() > imag_tol * s)) continue;
    const double d = distance(l);
    if (!best || d < best_d || (d == best_d && l.imag() < best_im)) {
      best = static_cast<int>(i);
      best_d = d;
      best_im = l.imag();
    }
  }
  return best;
}

}  // namespace

namespace internal {

// Rotates q by a unit complex factor so that q^T q (unconjugated) is real and
// >= 0, i.e. Re q is orthogonal to Im q and ||Re q|| >= ||Im q||.
VectorXcd CanonicalPhase(const VectorXcd& q) {
  const Complex qq = q.transpose() * q;
  if (std::abs(qq) == 0.0) return q;
  return q * std::polar(1.0, -0.5 * std::arg(qq));
}

// The adjoint eigenvector p (J^T p = -i omega p) with <p, q> = 1, from the
// bordered system [K, q; q^H, 0] [p; s] = [0; 1], K = J^T + i omega I, which
// is nonsingular at a simple eigenvalue i omega: q spans the null space of
// K^H = J - i omega I, so the border column q is not in the range of K, and
// q^H p = conj <p, q> != 0. Multiplying the first row by q^H gives s = 0.
bool AdjointEigenvector(const MatrixXd& j, double omega, const VectorXcd& q, VectorXcd* p) {
  const Eigen::Index n = j.rows();
  MatrixXcd m = MatrixXcd::Zero(n + 1, n + 1);
  m.topLeftCorner(n, n) = j.transpose().cast<Complex>();
  m.topLeftCorner(n, n).diagonal().array() += Complex(0.0, omega);
  m.topRightCorner(n, 1) = q;
  m.bottomLeftCorner(1, n) = q.adjoint();
  VectorXcd rhs = VectorXcd::Zero(n + 1);
  rhs[n] = 1.0;
  Eigen::PartialPivLU<MatrixXcd> lu(m);
  if (lu.matrixLU().diagonal().cwiseAbs().minCoeff() == 0.0 || !(lu.rcond() > 1e-14))
    return false;
  const VectorXcd sol = lu.solve(rhs);
  if (!sol.allFinite()) return false;
  *p = sol.head(n);
  // One step of iterative refinement (the matrix is well conditioned, this
  // just removes the last few ulps of the solve).
  const VectorXcd r = rhs - m * sol;
  *p += lu.solve(r).head(n);
  return p->allFinite();
}

}  // namespace internal

// ---------------------------------------------------------------------------
// Test functions.

MatrixXd BialternateProduct(const MatrixXd& j) {
  if (j.rows() != j.cols()) {
    std::ostringstream os;
    os << "J must be square, got " << j.rows() << " x " << j.cols();
    Invalid(os.str());
  }
  if (j.rows() == 0) Invalid("J is empty");
  if (!j.allFinite()) Invalid("J has non-finite entries");
  const Eigen::Index n = j.rows(), m = n * (n - 1) / 2;
  auto index = [](Eigen::Index i, Eigen::Index k) { return i * (i - 1) / 2 + k; };  // i > k
  MatrixXd b = MatrixXd::Zero(m, m);
  // Column of e_r ^ e_s (r > s): J e_r ^ e_s + e_r ^ J e_s, each e_a ^ e_b
  // rewritten as +-e_max ^ e_min.
  for (Eigen::Index r = 1; r < n; ++r) {
    for (Eigen::Index s = 0; s < r; ++s) {
      const Eigen::Index col = index(r, s);
      for (Eigen::Index k = 0; k < n; ++k) {
        if (k > s) b(index(k, s), col) += j(k, r);
        if (k < s) b(index(s, k), col) -= j(k, r);
        if (k < r) b(index(r, k), col) += j(k, s);
        if (k > r) b(index(k, r), col) -= j(k, s);
      }
    }
  }
  return b;
}

namespace {

// log|det M| and sign(det M) by partial-pivoting LU; false if det M = 0.
bool LogDeterminant(const MatrixXd& m, double* log_abs, double* sign) {
  Eigen::PartialPivLU<MatrixXd> lu(m);
  const auto& u = lu.matrixLU();
  *log_abs = 0.0;
  *sign = lu.permutationP().determinant();
  for (Eigen::Index k = 0; k < u.rows(); ++k) {
    const double d = u(k, k);
    if (d == 0.0 || !std::isfinite(d)) return false;
    if (d < 0.0) *sign = -*sign;
    *log_abs += std::log(std::abs(d));
  }
  return true;
}

double ScaledBialternate(const MatrixXd& j, const VectorXcd* eigenvalues) {
  const MatrixXd m = BialternateProduct(j);
  if (m.rows() == 0) return 1.0;
  double log_abs = 0.0, sign = 1.0;
  if (!LogDeterminant(m, &log_abs, &sign)) return 0.0;
  double log_scale = 0.0;
  bool have_scale = false;
  VectorXcd computed;
  if (!eigenvalues) {
    Eigen::EigenSolver<MatrixXd> es(j, /*computeEigenvectors=*/false);
    if (es.info() == Eigen::Success) {
      computed = es.eigenvalues();
      eigenvalues = &computed;
    }
  }
  if (eigenvalues) {
    have_scale = true;
    const Eigen::Index n = eigenvalues->size();
    for (Eigen::Index i = 0; i < n && have_scale; ++i)
      for (Eigen::Index k = i + 1; k < n; ++k) {
        const double s = std::abs((*eigenvalues)[i]) + std::abs((*eigenvalues)[k]);
        if (s == 0.0) return 0.0;  // a double zero: lambda_i + lambda_k = 0 too
        log_scale += std::log(s);
      }
  }
  if (!have_scale) {  // Hadamard's bound prod_k ||M_k||_2 >= |det M|
    for (Eigen::Index k = 0; k < m.rows(); ++k) {
      const double r = m.row(k).norm();
      if (r == 0.0) return 0.0;
      log_scale += std::log(r);
    }
  }
  return sign * std::exp(log_abs - log_scale);
}

}  // namespace

double BialternateHopfTest(const MatrixXd& j) { return ScaledBialternate(j, nullptr); }

double BialternateHopfTest(const MatrixXd& j, const VectorXcd& eigenvalues) {
  if (eigenvalues.size() != j.rows()) {
    std::ostringstream os;
    os << "eigenvalues has size " << eigenvalues.size() << ", expected " << j.rows();
    Invalid(os.str());
  }
  if (!eigenvalues.allFinite()) Invalid("eigenvalues has non-finite entries");
  return ScaledBialternate(j, &eigenvalues);
}

const char* ToString(BialternateZeroKind kind) {
  switch (kind) {
    case BialternateZeroKind::kHopf:
      return "hopf";
    case BialternateZeroKind::kNeutralSaddle:
      return "neutral_saddle";
    case BialternateZeroKind::kDoubleZero:
      return "double_zero";
  }
  return "unknown";
}

BialternateZero ClassifyBialternateZero(const VectorXcd& eigenvalues, double tol) {
  if (eigenvalues.size() < 2) Invalid("eigenvalues must have at least 2 entries");
  if (!eigenvalues.allFinite()) Invalid("eigenvalues has non-finite entries");
  if (!(tol > 0.0 && tol < 1.0)) Invalid("tol must be in (0, 1)");
  const Eigen::Index n = eigenvalues.size();
  Eigen::Index bi = 0, bj = 1;
  double best = std::abs(eigenvalues[0] + eigenvalues[1]);
  for (Eigen::Index i = 0; i < n; ++i)
    for (Eigen::Index k = i + 1; k < n; ++k) {
      const double d = std::abs(eigenvalues[i] + eigenvalues[k]);
      if (d < best) {
        best = d;
        bi = i;
        bj = k;
      }
    }
  BialternateZero z;
  z.first = eigenvalues[bi];
  z.second = eigenvalues[bj];
  z.pair_sum = best;
  const double s = SpectralScale(eigenvalues);
  const double eps = tol * s;
  if (std::abs(z.first) <= eps && std::abs(z.second) <= eps) {
    z.kind = BialternateZeroKind::kDoubleZero;
    return z;
  }
  const bool conjugate = std::abs(z.second - std::conj(z.first)) <= eps;
  if (conjugate && std::abs(z.first.imag()) > eps) {
    if (z.first.imag() < 0.0) std::swap(z.first, z.second);
    z.kind = BialternateZeroKind::kHopf;
    z.omega = z.first.imag();
    return z;
  }
  z.kind = BialternateZeroKind::kNeutralSaddle;
  z.kappa = std::abs(z.first);
  return z;
}

BialternateZero ClassifyBialternateZeroOfJacobian(const MatrixXd& j, double tol) {
  if (j.rows() != j.cols() || j.rows() < 2) Invalid("J must be square with n >= 2");
  if (!j.allFinite()) Invalid("J has non-finite entries");
  return ClassifyBialternateZero(Eigenvalues(j), tol);
}

bool IsNeutralSaddle(const VectorXcd& eigenvalues, double tol) {
  return ClassifyBialternateZero(eigenvalues, tol).kind == BialternateZeroKind::kNeutralSaddle;
}

std::optional<Complex> CriticalComplexEigenvalue(const VectorXcd& eigenvalues, double imag_tol) {
  if (!eigenvalues.allFinite()) Invalid("eigenvalues has non-finite entries");
  if (!(imag_tol >= 0.0 && imag_tol < 1.0)) Invalid("imag_tol must be in [0, 1)");
  const auto i =
      NearestComplex(eigenvalues, imag_tol, [](const Complex& l) { return std::abs(l.real()); });
  if (!i) return std::nullopt;
  return eigenvalues[*i];
}

std::optional<Complex> CriticalComplexEigenvalue(const VectorXcd& eigenvalues, Complex previous,
                                                 double imag_tol) {
  if (!eigenvalues.allFinite()) Invalid("eigenvalues has non-finite entries");
  if (!std::isfinite(previous.real()) || !std::isfinite(previous.imag()))
    Invalid("previous is not finite");
  if (!(imag_tol >= 0.0 && imag_tol < 1.0)) Invalid("imag_tol must be in [0, 1)");
  const Complex target(previous.real(), std::abs(previous.imag()));
  const auto i =
      NearestComplex(eigenvalues, imag_tol, [&](const Complex& l) { return std::abs(l - target); });
  if (!i) return std::nullopt;
  return eigenvalues[*i];
}

std::optional<double> CriticalPairRealPart(const VectorXcd& eigenvalues, double imag_tol) {
  const auto l = CriticalComplexEigenvalue(eigenvalues, imag_tol);
  if (!l) return std::nullopt;
  return l->real();
}

std::optional<double> CriticalPairRealPart(const VectorXcd& eigenvalues, Complex previous,
                                           double imag_tol) {
  const auto l = CriticalComplexEigenvalue(eigenvalues, previous, imag_tol);
  if (!l) return std::nullopt;
  return l->real();
}

// ---------------------------------------------------------------------------
// Multilinear forms.

bool MultilinearOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& msg) {
    if (error) *error = "MultilinearOptions." + msg;
    return false;
  };
  for (Eigen::Index i = 0; i < x_scale.size(); ++i)
    if (!PositiveFinite(x_scale[i]))
      return fail("x_scale[" + std::to_string(i) + "] must be finite and > 0");
  if (!(std::isfinite(b_step) && b_step >= 0.0 && b_step < 1.0))
    return fail("b_step must be in [0, 1) (0 = automatic)");
  if (!(std::isfinite(c_step) && c_step >= 0.0 && c_step < 1.0))
    return fail("c_step must be in [0, 1) (0 = automatic)");
  return true;
}

EvalStatus BilinearForm(const VectorField& vf, const VectorXd& x, const VectorXd& params,
                        const VectorXcd& u, const VectorXcd& v, VectorXcd* out,
                        const MultilinearOptions& options) {
  CheckPoint(vf, x, params, "x", "params");
  CheckVector("u", u, vf.dim());
  CheckVector("v", v, vf.dim());
  if (!out) Invalid("out is null");
  CheckDifferenceOptions(options, vf.dim());
  JacobianProbe probe(vf, x, params, options);
  MatrixXd dr, di;
  if (!probe.Directional(v.real(), probe.b_step(), &dr) ||
      !probe.Directional(v.imag(), probe.b_step(), &di))
    return EvalStatus::kUndefined;
  *out = dr * u + Complex(0.0, 1.0) * (di * u);
  return EvalStatus::kOk;
}

EvalStatus TrilinearForm(const VectorField& vf, const VectorXd& x, const VectorXd& params,
                         const VectorXcd& u, const VectorXcd& v, const VectorXcd& w,
                         VectorXcd* out, const MultilinearOptions& options) {
  CheckPoint(vf, x, params, "x", "params");
  CheckVector("u", u, vf.dim());
  CheckVector("v", v, vf.dim());
  CheckVector("w", w, vf.dim());
  if (!out) Invalid("out is null");
  CheckDifferenceOptions(options, vf.dim());
  JacobianProbe probe(vf, x, params, options);
  const VectorXd vr = v.real(), vi = v.imag(), wr = w.real(), wi = w.imag();
  MatrixXd rr, ii, ri, ir;
  const double h = probe.c_step();
  if (!probe.Mixed(vr, wr, h, &rr) || !probe.Mixed(vi, wi, h, &ii) ||
      !probe.Mixed(vr, wi, h, &ri) || !probe.Mixed(vi, wr, h, &ir))
    return EvalStatus::kUndefined;
  // D^2 J[v, w] = D^2J[vr, wr] - D^2J[vi, wi] + i (D^2J[vr, wi] + D^2J[vi, wr]).
  *out = (rr - ii) * u + Complex(0.0, 1.0) * ((ri + ir) * u);
  return EvalStatus::kOk;
}

// ---------------------------------------------------------------------------
// Hopf location.

bool HopfOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& msg) {
    if (error) *error = "HopfOptions." + msg;
    return false;
  };
  std::string sub;
  if (!newton.IsValid(&sub)) return fail("newton: " + sub);
  if (!differences.IsValid(&sub)) return fail("differences: " + sub);
  if (!(std::isfinite(omega_guess) && omega_guess >= 0.0))
    return fail("omega_guess must be finite and >= 0");
  if (!(imag_tol >= 0.0 && imag_tol < 1.0)) return fail("imag_tol must be in [0, 1)");
  if (!PositiveFinite(real_part_tol)) return fail("real_part_tol must be finite and > 0");
  if (!(min_omega_rel >= 0.0 && min_omega_rel < 1.0))
    return fail("min_omega_rel must be in [0, 1)");
  return true;
}

const char* ToString(HopfStatus status) {
  switch (status) {
    case HopfStatus::kConverged:
      return "converged";
    case HopfStatus::kNoComplexPair:
      return "no_complex_pair";
    case HopfStatus::kNewtonFailed:
      return "newton_failed";
    case HopfStatus::kUndefined:
      return "undefined";
    case HopfStatus::kDegenerateOmega:
      return "degenerate_omega";
    case HopfStatus::kVerificationFailed:
      return "verification_failed";
  }
  return "unknown";
}

HopfResult LocateHopf(const VectorField& vf, const VectorXd& x0, const VectorXd& params,
                      int param_index, const HopfOptions& options) {
  const int n = vf.dim();
  if (n < 2) Invalid("vf: a Hopf bifurcation needs dimension >= 2");
  CheckPoint(vf, x0, params, "x0", "params");
  if (param_index < 0 || param_index >= vf.num_params()) {
    std::ostringstream os;
    os << "param_index " << param_index << " out of range [0, " << vf.num_params() << ")";
    Invalid(os.str());
  }
  ThrowIfInvalid(options);
  if (options.newton.x_scale.size() != 0 && options.newton.x_scale.size() != 3 * n + 2)
    Invalid("HopfOptions.newton.x_scale must be empty or of size 3n+2");
  if (options.newton.f_scale.size() != 0 && options.newton.f_scale.size() != 3 * n + 2)
    Invalid("HopfOptions.newton.f_scale must be empty or of size 3n+2");
  CheckDifferenceOptions(options.differences, n);

  HopfResult res;
  res.x = x0;
  res.params = params;
  res.param_index = param_index;
  res.param_value = params[param_index];
  int evaluations = 0;

  // 1. The equilibrium at the initial parameters (optional) and its spectrum.
  VectorXd x = x0;
  if (options.correct_initial_state) {
    const ResidualFn eq = [&](const VectorXd& xv, VectorXd* f, MatrixXd* jac) {
      ++evaluations;
      return vf.Jacobian(xv, params, f, jac) == EvalStatus::kOk;
    };
    NewtonOptions no = options.newton;
    no.x_scale.resize(0);
    no.f_scale.resize(0);
    const NewtonResult nr = SolveNewton(eq, x, no);
    if (nr.converged()) x = nr.x;
  }
  VectorXd f0;
  MatrixXd j0;
  ++evaluations;
  if (vf.Jacobian(x, params, &f0, &j0) != EvalStatus::kOk || !j0.allFinite()) {
    res.status = HopfStatus::kUndefined;
    res.message = "vector field undefined at the initial point";
    res.jacobian_evaluations = evaluations;
    return res;
  }
  Eigen::EigenSolver<MatrixXd> es0(j0);
  const VectorXcd eig0 = es0.eigenvalues();
  std::optional<int> pick;
  if (options.omega_guess > 0.0) {
    const Complex target(0.0, options.omega_guess);
    pick = NearestComplex(eig0, options.imag_tol,
                          [&](const Complex& l) { return std::abs(l - target); });
  } else {
    pick = NearestComplex(eig0, options.imag_tol,
                          [](const Complex& l) { return std::abs(l.real()); });
  }
  if (!pick) {
    res.x = x;
    res.eigenvalues = eig0;
    res.status = HopfStatus::kNoComplexPair;
    res.message = "no complex eigenvalue pair at the initial point";
    res.jacobian_evaluations = evaluations;
    return res;
  }
  const VectorXcd q0 = CanonicalPhase(es0.eigenvectors().col(*pick));
  const VectorXd c = q0.real() / q0.real().squaredNorm();
  const double omega0 = eig0[*pick].imag();

  // 2. Newton on the augmented system z = (x, lambda, omega, q_r, q_i).
  const int nz = 3 * n + 2;
  VectorXd z(nz);
  z << x, params[param_index], omega0, q0.real(), q0.imag();
  const ResidualFn system = [&](const VectorXd& zv, VectorXd* g, MatrixXd* jac) {
    const VectorXd xv = zv.head(n);
    VectorXd pv = params;
    pv[param_index] = zv[n];
    const double om = zv[n + 1];
    const VectorXd qr = zv.segment(n + 2, n), qi = zv.segment(2 * n + 2, n);
    VectorXd f;
    MatrixXd jx, jp;
    ++evaluations;
    if (vf.Jacobian(xv, pv, &f, &jx, &jp) != EvalStatus::kOk) return false;
    g->resize(nz);
    g->segment(0, n) = f;
    g->segment(n, n) = jx * qr + om * qi;
    g->segment(2 * n, n) = jx * qi - om * qr;
    (*g)[3 * n] = c.dot(qr) - 1.0;
    (*g)[3 * n + 1] = c.dot(qi);
    if (!jac) return true;
    JacobianProbe probe(vf, xv, pv, options.differences);
    MatrixXd hr, hi;
    VectorXd dpr, dpi;
    const bool ok = probe.Directional(qr, probe.b_step(), &hr, &dpr, param_index) &&
                    probe.Directional(qi, probe.b_step(), &hi, &dpi, param_index);
    evaluations += probe.evaluations();
    if (!ok) return false;
    jac->setZero(nz, nz);
    const MatrixXd eye = MatrixXd::Identity(n, n);
    // Rows of f.
    jac->block(0, 0, n, n) = jx;
    jac->block(0, n, n, 1) = jp.col(param_index);
    // Rows of J q_r + omega q_i.
    jac->block(n, 0, n, n) = hr;
    jac->block(n, n, n, 1) = dpr;
    jac->block(n, n + 1, n, 1) = qi;
    jac->block(n, n + 2, n, n) = jx;
    jac->block(n, 2 * n + 2, n, n) = om * eye;
    // Rows of J q_i - omega q_r.
    jac->block(2 * n, 0, n, n) = hi;
    jac->block(2 * n, n, n, 1) = dpi;
    jac->block(2 * n, n + 1, n, 1) = -qr;
    jac->block(2 * n, n + 2, n, n) = -om * eye;
    jac->block(2 * n, 2 * n + 2, n, n) = jx;
    // Normalisation rows.
    jac->block(3 * n, n + 2, 1, n) = c.transpose();
    jac->block(3 * n + 1, 2 * n + 2, 1, n) = c.transpose();
    return jac->allFinite();
  };
  const NewtonResult nr = SolveNewton(system, z, options.newton);
  res.iterations = nr.iterations;
  res.residual_norm = nr.residual_norm;
  z = nr.x;
  res.x = z.head(n);
  res.params[param_index] = z[n];
  res.param_value = z[n];
  res.omega = z[n + 1];
  if (!nr.converged()) {
    res.status = nr.status == NewtonStatus::kUndefined && nr.iterations == 0
                     ? HopfStatus::kUndefined
                     : HopfStatus::kNewtonFailed;
    res.message = std::string("Newton on the Hopf system: ") + ToString(nr.status) + ": " +
                  nr.message;
    res.jacobian_evaluations = evaluations;
    return res;
  }

  // 3. Eigen-data and the independent check at the solution.
  VectorXcd q(n);
  q.real() = z.segment(n + 2, n);
  q.imag() = z.segment(2 * n + 2, n);
  if (res.omega < 0.0) {  // the conjugate solution (-omega, conj q) is as good
    res.omega = -res.omega;
    q = q.conjugate().eval();
  }
  MatrixXd j;
  ++evaluations;
  res.jacobian_evaluations = evaluations;
  if (vf.Jacobian(res.x, res.params, nullptr, &j) != EvalStatus::kOk || !j.allFinite()) {
    res.status = HopfStatus::kNewtonFailed;
    res.message = "vector field undefined at the converged point";
    return res;
  }
  const double jscale = std::max(1.0, InfNorm(j));
  res.eigenvalues = Eigenvalues(j);
  if (!(res.omega > options.min_omega_rel * jscale)) {
    std::ostringstream os;
    os << "converged to omega = " << res.omega
       << " ~ 0: a Bogdanov-Takens point or a neutral saddle, not a Hopf point";
    res.status = HopfStatus::kDegenerateOmega;
    res.message = os.str();
    return res;
  }
  Eigen::Index crit = 0;
  for (Eigen::Index i = 1; i < res.eigenvalues.size(); ++i)
    if (std::abs(res.eigenvalues[i] - Complex(0.0, res.omega)) <
        std::abs(res.eigenvalues[crit] - Complex(0.0, res.omega)))
      crit = i;
  res.critical_eigenvalue = res.eigenvalues[crit];
  res.critical_real_part = res.critical_eigenvalue.real();

  q = CanonicalPhase(q / q.norm());
  res.eigenvector = q;
  res.eigenvector_residual =
      (j.cast<Complex>() * q - Complex(0.0, res.omega) * q).lpNorm<Eigen::Infinity>();
  VectorXcd p;
  if (AdjointEigenvector(j, res.omega, q, &p)) {
    res.adjoint_eigenvector = p;
    res.adjoint_residual =
        (j.transpose().cast<Complex>() * p + Complex(0.0, res.omega) * p).lpNorm<Eigen::Infinity>() /
        p.lpNorm<Eigen::Infinity>();
  }

  std::ostringstream os;
  if (p.size() == 0) {
    res.status = HopfStatus::kVerificationFailed;
    os << "adjoint eigenvector: the bordered system is singular (i omega not simple?)";
  } else if (std::abs(res.critical_real_part) > options.real_part_tol * jscale) {
    res.status = HopfStatus::kVerificationFailed;
    os << "critical eigenvalue " << res.critical_eigenvalue.real() << " + "
       << res.critical_eigenvalue.imag() << "i is not on the imaginary axis";
  } else {
    res.status = HopfStatus::kConverged;
    os << "Hopf point at " << (vf.params().empty() ? std::string("p") : vf.params()[param_index].name)
       << " = " << res.param_value << ", omega = " << res.omega << " (" << nr.iterations
       << " Newton iterations, |Re lambda| = " << std::abs(res.critical_real_part) << ")";
  }
  res.message = os.str();
  return res;
}

HopfResult LocateHopf(const VectorField& vf, const VectorXd& x_a, const VectorXd& params_a,
                      const VectorXd& x_b, const VectorXd& params_b, int param_index,
                      const HopfOptions& options) {
  CheckPoint(vf, x_a, params_a, "x_a", "params_a");
  CheckPoint(vf, x_b, params_b, "x_b", "params_b");
  if (param_index < 0 || param_index >= vf.num_params()) {
    std::ostringstream os;
    os << "param_index " << param_index << " out of range [0, " << vf.num_params() << ")";
    Invalid(os.str());
  }
  ThrowIfInvalid(options);
  MatrixXd ja, jb;
  double theta = 0.5;
  if (vf.Jacobian(x_a, params_a, nullptr, &ja) == EvalStatus::kOk &&
      vf.Jacobian(x_b, params_b, nullptr, &jb) == EvalStatus::kOk && ja.allFinite() &&
      jb.allFinite()) {
    const VectorXcd ea = Eigenvalues(ja), eb = Eigenvalues(jb);
    double va = 0.0, vb = 0.0;
    bool have = false;
    if (const auto la = CriticalComplexEigenvalue(ea, options.imag_tol)) {
      if (const auto lb = CriticalComplexEigenvalue(eb, *la, options.imag_tol)) {
        va = la->real();
        vb = lb->real();
        have = true;
      }
    }
    if (!have || !(va * vb <= 0.0)) {
      va = BialternateHopfTest(ja);
      vb = BialternateHopfTest(jb);
    }
    if (va * vb <= 0.0 && va != vb) theta = std::clamp(va / (va - vb), 0.0, 1.0);
  }
  const VectorXd x0 = x_a + theta * (x_b - x_a);
  const VectorXd p0 = params_a + theta * (params_b - params_a);
  return LocateHopf(vf, x0, p0, param_index, options);
}

// ---------------------------------------------------------------------------
// First Lyapunov coefficient.

bool LyapunovOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& msg) {
    if (error) *error = "LyapunovOptions." + msg;
    return false;
  };
  std::string sub;
  if (!differences.IsValid(&sub)) return fail("differences: " + sub);
  if (!(degenerate_tol >= 0.0 && degenerate_tol < 1.0))
    return fail("degenerate_tol must be in [0, 1)");
  if (!PositiveFinite(eigenvector_tol)) return fail("eigenvector_tol must be finite and > 0");
  if (!(singular_rcond >= 0.0 && singular_rcond < 1.0))
    return fail("singular_rcond must be in [0, 1)");
  return true;
}

const char* ToString(LyapunovStatus status) {
  switch (status) {
    case LyapunovStatus::kOk:
      return "ok";
    case LyapunovStatus::kUndefined:
      return "undefined";
    case LyapunovStatus::kSingular:
      return "singular";
    case LyapunovStatus::kBadEigenvectors:
      return "bad_eigenvectors";
  }
  return "unknown";
}

const char* ToString(HopfCriticality criticality) {
  switch (criticality) {
    case HopfCriticality::kSupercritical:
      return "supercritical";
    case HopfCriticality::kSubcritical:
      return "subcritical";
    case HopfCriticality::kDegenerate:
      return "degenerate";
  }
  return "unknown";
}

namespace {

struct L1Terms {
  Complex cubic, h11_term, h20_term;
  VectorXcd h11, h20;
};

// The three terms of G21 with difference steps (b_step, c_step) scaled by
// `factor`. Returns false with *status set on failure.
bool ComputeL1Terms(JacobianProbe& probe, const MatrixXd& a, double omega, const VectorXcd& q,
                    const VectorXcd& p, double factor, double singular_rcond, L1Terms* out,
                    LyapunovStatus* status, std::string* message) {
  const VectorXd qr = q.real(), qi = q.imag();
  MatrixXd hr, hi, d2r, d2i;
  if (!probe.Directional(qr, factor * probe.b_step(), &hr) ||
      !probe.Directional(qi, factor * probe.b_step(), &hi) ||
      !probe.SecondDirectional(qr, factor * probe.c_step(), a, &d2r) ||
      !probe.SecondDirectional(qi, factor * probe.c_step(), a, &d2i)) {
    *status = LyapunovStatus::kUndefined;
    *message = "Jacobian undefined at a perturbed point";
    return false;
  }
  const Complex i1(0.0, 1.0);
  // H(v) = D J[v] is linear in v: H(q) = hr + i hi, H(conj q) = hr - i hi;
  // B(u, v) = H(v) u = H(u) v.
  const MatrixXcd hq = hr.cast<Complex>() + i1 * hi.cast<Complex>();
  const MatrixXcd hqbar = hr.cast<Complex>() - i1 * hi.cast<Complex>();
  const VectorXd b_qqbar = hr * qr + hi * qi;  // B(q, conj q) = B(qr,qr) + B(qi,qi), real
  const VectorXcd b_qq = hq * q;

  Eigen::PartialPivLU<MatrixXd> lu_a(a);
  const double rc_a = lu_a.matrixLU().diagonal().cwiseAbs().minCoeff() > 0.0 ? lu_a.rcond() : 0.0;
  if (!(rc_a > singular_rcond)) {
    *status = LyapunovStatus::kSingular;
    std::ostringstream os;
    os << "A is singular (rcond " << rc_a << "): zero eigenvalue at the Hopf point (fold-Hopf?)";
    *message = os.str();
    return false;
  }
  MatrixXcd m = -a.cast<Complex>();
  m.diagonal().array() += Complex(0.0, 2.0 * omega);
  Eigen::PartialPivLU<MatrixXcd> lu_m(m);
  const double rc_m = lu_m.matrixLU().diagonal().cwiseAbs().minCoeff() > 0.0 ? lu_m.rcond() : 0.0;
  if (!(rc_m > singular_rcond)) {
    *status = LyapunovStatus::kSingular;
    std::ostringstream os;
    os << "2 i omega I - A is singular (rcond " << rc_m << "): 1:2 resonance with 2 i omega";
    *message = os.str();
    return false;
  }
  const VectorXd h11 = -lu_a.solve(b_qqbar);
  const VectorXcd h20 = lu_m.solve(b_qq);
  // C(q, q, conj q) = D^2 J[q, conj q] q = (D^2 J[qr, qr] + D^2 J[qi, qi]) q.
  const VectorXcd c_qqqbar = (d2r + d2i).cast<Complex>() * q;
  const VectorXcd b_q_h11 = hq * h11.cast<Complex>();
  const VectorXcd b_qbar_h20 = hqbar * h20;
  out->cubic = p.dot(c_qqqbar);  // Eigen's dot conjugates its first argument: <p, .>
  out->h11_term = p.dot(b_q_h11);
  out->h20_term = p.dot(b_qbar_h20);
  const auto finite = [](const Complex& v) { return std::isfinite(v.real()) && std::isfinite(v.imag()); };
  if (!finite(out->cubic) || !finite(out->h11_term) || !finite(out->h20_term)) {
    *status = LyapunovStatus::kSingular;
    *message = "non-finite normal form terms (A or 2 i omega I - A numerically singular)";
    return false;
  }
  out->h11 = h11.cast<Complex>();
  out->h20 = h20;
  return true;
}

}  // namespace

LyapunovResult FirstLyapunovCoefficient(const VectorField& vf, const VectorXd& x,
                                        const VectorXd& params, double omega,
                                        const VectorXcd& q, const VectorXcd& p,
                                        const LyapunovOptions& options) {
  const Eigen::Index n = vf.dim();
  if (n < 2) Invalid("vf: a Hopf bifurcation needs dimension >= 2");
  CheckPoint(vf, x, params, "x", "params");
  if (!PositiveFinite(omega)) Invalid("omega must be finite and > 0");
  CheckVector("q", q, n);
  CheckVector("p", p, n);
  if (q.norm() == 0.0) Invalid("q is zero");
  if (p.norm() == 0.0) Invalid("p is zero");
  ThrowIfInvalid(options);
  CheckDifferenceOptions(options.differences, n);

  LyapunovResult res;
  JacobianProbe probe(vf, x, params, options.differences);
  MatrixXd a;
  if (!probe.At(VectorXd::Zero(n), &a)) {
    res.status = LyapunovStatus::kUndefined;
    res.message = "Jacobian undefined at the Hopf point";
    res.jacobian_evaluations = probe.evaluations();
    return res;
  }

  // Normalisation <q, q> = 1, <p, q> = 1.
  const VectorXcd qn = q / q.norm();
  const Complex pq = p.dot(qn);
  if (!(std::abs(pq) > 1e-8 * p.norm())) {
    res.status = LyapunovStatus::kBadEigenvectors;
    res.message = "<p, q> ~ 0: p is not the adjoint eigenvector of q";
    res.jacobian_evaluations = probe.evaluations();
    return res;
  }
  const VectorXcd pn = p / std::conj(pq);
  res.q = qn;
  res.p = pn;
  const double ascale = std::max(1.0, InfNorm(a));
  const Complex iw(0.0, omega);
  const double rq = (a.cast<Complex>() * qn - iw * qn).lpNorm<Eigen::Infinity>();
  const double rp = (a.transpose().cast<Complex>() * pn + iw * pn).lpNorm<Eigen::Infinity>() /
                    pn.lpNorm<Eigen::Infinity>();
  if (rq > options.eigenvector_tol * ascale || rp > options.eigenvector_tol * ascale) {
    res.status = LyapunovStatus::kBadEigenvectors;
    std::ostringstream os;
    os << "eigenvector residuals ||A q - i omega q|| = " << rq
       << ", ||A^T p + i omega p|| / ||p|| = " << rp << " exceed the tolerance";
    res.message = os.str();
    res.jacobian_evaluations = probe.evaluations();
    return res;
  }

  L1Terms t;
  if (!ComputeL1Terms(probe, a, omega, qn, pn, 1.0, options.singular_rcond, &t, &res.status,
                      &res.message)) {
    res.jacobian_evaluations = probe.evaluations();
    return res;
  }
  res.cubic_term = t.cubic;
  res.h11_term = t.h11_term;
  res.h20_term = t.h20_term;
  res.h11 = t.h11;
  res.h20 = t.h20;
  res.g21 = t.cubic + 2.0 * t.h11_term + t.h20_term;
  res.l1 = res.g21.real() / (2.0 * omega);

  if (options.estimate_error) {
    L1Terms t2;
    LyapunovStatus s2;
    std::string m2;
    if (ComputeL1Terms(probe, a, omega, qn, pn, 2.0, options.singular_rcond, &t2, &s2, &m2)) {
      const double l1_2 = (t2.cubic + 2.0 * t2.h11_term + t2.h20_term).real() / (2.0 * omega);
      res.l1_error_estimate = std::abs(res.l1 - l1_2) / 3.0;
    }
  }
  res.jacobian_evaluations = probe.evaluations();

  const double scale = (std::abs(t.cubic) + 2.0 * std::abs(t.h11_term) + std::abs(t.h20_term)) /
                       (2.0 * omega);
  if (std::abs(res.l1) <= options.degenerate_tol * scale ||
      std::abs(res.l1) <= 10.0 * res.l1_error_estimate) {
    res.criticality = HopfCriticality::kDegenerate;
  } else {
    res.criticality =
        res.l1 < 0.0 ? HopfCriticality::kSupercritical : HopfCriticality::kSubcritical;
  }
  res.status = LyapunovStatus::kOk;
  std::ostringstream os;
  os << "l1 = " << res.l1 << " (" << ToString(res.criticality) << ")";
  res.message = os.str();
  return res;
}

LyapunovResult FirstLyapunovCoefficient(const VectorField& vf, const HopfResult& hopf,
                                        const LyapunovOptions& options) {
  if (hopf.status != HopfStatus::kConverged)
    Invalid(std::string("hopf has status ") + ToString(hopf.status) + ", expected converged");
  return FirstLyapunovCoefficient(vf, hopf.x, hopf.params, hopf.omega, hopf.eigenvector,
                                  hopf.adjoint_eigenvector, options);
}

TestFunction HopfTestFunction(const HopfOptions& hopf, const LyapunovOptions& lyap) {
  TestFunction t;
  t.type = PointType::kHopf;
  t.name = "hopf_bialternate";
  t.eigenvalue_crossings = 2;
  t.value = [](const PointData& d) { return BialternateHopfTest(d.jx, d.eigenvalues); };
  t.refine = [hopf, lyap](const PointData& d, SpecialPoint* sp) {
    if (IsNeutralSaddle(d.eigenvalues)) return false;
    const HopfResult h = LocateHopf(*d.field, d.x, d.params, d.param_index, hopf);
    if (h.status != HopfStatus::kConverged) {
      sp->status = SpecialPointStatus::kGuess;
      sp->message = std::string("Hopf refinement: ") + h.message;
      return true;
    }
    sp->point.x = h.x;
    sp->point.params = h.params;
    sp->point.param = h.param_value;
    sp->point.eigenvalues = h.eigenvalues;
    sp->values["omega"] = h.omega;
    const LyapunovResult l = FirstLyapunovCoefficient(*d.field, h, lyap);
    if (l.status == LyapunovStatus::kOk) {
      sp->values["l1"] = l.l1;
      sp->values["criticality"] = l.criticality == HopfCriticality::kSupercritical  ? -1.0
                                  : l.criticality == HopfCriticality::kSubcritical ? 1.0
                                                                                   : 0.0;
    } else {
      sp->message = std::string("first Lyapunov coefficient: ") + l.message;
    }
    return true;
  };
  return t;
}

}  // namespace vbif
