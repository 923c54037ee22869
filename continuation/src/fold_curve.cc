#include "vbif/continuation/fold_curve.h"

#include "codim2_internal.h"

#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <tuple>

#include "vbif/core/eigen_instances.h"

namespace vbif {
namespace {

using Eigen::MatrixXd;
using Eigen::VectorXcd;
using Eigen::VectorXd;

[[noreturn]] void Invalid(const std::string& what) { throw std::invalid_argument(what); }

VectorXcd Eigenvalues(const MatrixXd& j) {
  Eigen::EigenSolver<MatrixXd> es(j, /*computeEigenvectors=*/false);
  if (es.info() != Eigen::Success) return VectorXcd();
  return es.eigenvalues();
}

int CountUnstable(const VectorXcd& ev, const MatrixXd& j, double tol) {
  const double thr = tol * std::max(1.0, j.cwiseAbs().rowwise().sum().maxCoeff());
  int k = 0;
  for (Eigen::Index i = 0; i < ev.size(); ++i) k += ev[i].real() > thr;
  return k;
}

using Differences = internal::JacobianDifferences;

// The bordered matrix M = [[J, b], [c^T, 0]], factored.
struct Bordered {
  Eigen::PartialPivLU<MatrixXd> lu;
  bool ok = false;
  Bordered(const MatrixXd& j, const VectorXd& b, const VectorXd& c) {
    const Eigen::Index n = j.rows();
    MatrixXd m = MatrixXd::Zero(n + 1, n + 1);
    m.topLeftCorner(n, n) = j;
    m.col(n).head(n) = b;
    m.row(n).head(n) = c.transpose();
    lu.compute(m);
    ok = lu.rcond() > 1e-14 && std::isfinite(lu.rcond());
  }
  // M^{-1} e_{n+1} = [v; g] and M^{-T} e_{n+1} = [w; g].
  void Null(Eigen::Index n, VectorXd* v, VectorXd* w, double* g) const {
    const VectorXd e = VectorXd::Unit(n + 1, n);
    const VectorXd r = lu.solve(e);
    const VectorXd l = lu.transpose().solve(e);
    *v = r.head(n);
    *w = l.head(n);
    *g = r[n];
  }
};

// Initial borders: the singular vectors of J for its smallest singular value.
void BordersFromSvd(const MatrixXd& j, VectorXd* b, VectorXd* c) {
  Eigen::JacobiSVD<MatrixXd> svd(j, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Index n = j.rows();
  *b = svd.matrixU().col(n - 1);
  *c = svd.matrixV().col(n - 1);
}

// The fold system of the header comment on z = (x, p_a, p_b).
class FoldSystem {
 public:
  FoldSystem(const VectorField& vf, const VectorXd& params, int pa, int pb,
             const MultilinearOptions& differences)
      : vf_(vf), params_(params), pa_(pa), pb_(pb), diff_(vf, differences), n_(vf.dim()) {}

  int n() const { return n_; }
  int unknowns() const { return n_ + 2; }
  const VectorXd& b() const { return b_; }
  const VectorXd& c() const { return c_; }
  void set_borders(const VectorXd& b, const VectorXd& c) {
    b_ = b;
    c_ = c;
  }
  const Differences& differences() const { return diff_; }

  VectorXd Params(const VectorXd& z) const {
    VectorXd p = params_;
    p[pa_] = z[n_];
    p[pb_] = z[n_ + 1];
    return p;
  }

  // v, w (unnormalised, c^T v = 1, b^T w = 1) and g at z.
  bool NullVectors(const VectorXd& z, MatrixXd* jx, VectorXd* v, VectorXd* w, double* g) const {
    if (vf_.Jacobian(z.head(n_), Params(z), nullptr, jx) != EvalStatus::kOk) return false;
    const Bordered m(*jx, b_, c_);
    if (!m.ok) return false;
    m.Null(n_, v, w, g);
    return v->allFinite() && w->allFinite() && std::isfinite(*g);
  }

  bool Residual(const VectorXd& z, VectorXd* out, MatrixXd* jac) const {
    const int n = n_;
    const VectorXd x = z.head(n);
    const VectorXd p = Params(z);
    VectorXd f;
    MatrixXd jx, jp;
    if (vf_.Jacobian(x, p, &f, &jx, &jp) != EvalStatus::kOk) return false;
    const Bordered m(jx, b_, c_);
    if (!m.ok) return false;
    VectorXd v, w;
    double g;
    m.Null(n, &v, &w, &g);
    out->resize(n + 1);
    out->head(n) = f;
    (*out)[n] = g;
    if (!out->allFinite()) return false;
    if (!jac) return true;
    MatrixXd h, hp;
    if (!diff_.Directional(x, p, v, &h, &hp)) return false;
    jac->setZero(n + 1, n + 2);
    jac->block(0, 0, n, n) = jx;
    jac->col(n).head(n) = jp.col(pa_);
    jac->col(n + 1).head(n) = jp.col(pb_);
    // g_z = -w^T (J_z v); (J_x)_{x_k} v = D J[v] e_k by symmetry.
    jac->block(n, 0, 1, n) = -(w.transpose() * h);
    (*jac)(n, n) = -w.dot(hp.col(pa_));
    (*jac)(n, n + 1) = -w.dot(hp.col(pb_));
    return jac->allFinite();
  }

 private:
  const VectorField& vf_;
  VectorXd params_;
  int pa_, pb_;
  Differences diff_;
  int n_;
  VectorXd b_, c_;
};

// Renews the borders from the null vectors at z.
bool Renew(FoldSystem* sys, const VectorXd& z) {
  MatrixXd j;
  VectorXd v, w;
  double g;
  if (!sys->NullVectors(z, &j, &v, &w, &g)) return false;
  if (!(v.norm() > 0.0) || !(w.norm() > 0.0)) return false;
  sys->set_borders(w / w.norm(), v / v.norm());
  return true;
}

using internal::Tangent;

bool MakePoint(const FoldSystem& sys, const VectorXd& z, int pa, int pb,
               double arclength, double tol_stability, FoldCurvePoint* pt) {
  const int n = sys.n();
  MatrixXd j;
  VectorXd v, w;
  double g;
  if (!sys.NullVectors(z, &j, &v, &w, &g)) return false;
  pt->x = z.head(n);
  pt->params = sys.Params(z);
  pt->pa = pt->params[pa];
  pt->pb = pt->params[pb];
  pt->v = v / v.norm();
  pt->w = w / w.norm();
  pt->arclength = arclength;
  MatrixXd h;
  if (!sys.differences().Directional(pt->x, pt->params, pt->v, &h, nullptr)) return false;
  pt->bt_test = pt->w.dot(pt->v);
  pt->cusp_test = 0.5 * pt->w.dot(h * pt->v);
  pt->fold_a = pt->bt_test != 0.0 ? pt->cusp_test / pt->bt_test : 0.0;
  pt->eigenvalues = Eigenvalues(j);
  pt->n_unstable = CountUnstable(pt->eigenvalues, j, tol_stability);
  return std::isfinite(pt->bt_test) && std::isfinite(pt->cusp_test);
}

}  // namespace

// ---------------------------------------------------------------------------

bool FoldCurveOptions::IsValid(std::string* error) const {
  const auto fail = [&](const char* what) {
    if (error) *error = what;
    return false;
  };
  if (!Codim2CurveOptions::IsValid(error)) return false;
  if (!(max_angle > 0.0 && max_angle <= M_PI)) return fail("max_angle must lie in (0, pi]");
  if (!(tol_stability >= 0.0) || !std::isfinite(tol_stability))
    return fail("tol_stability must be finite and >= 0");
  if (!(test_tol >= 0.0) || !std::isfinite(test_tol)) return fail("test_tol must be finite and >= 0");
  if (!(bracket_tol > 0.0) || !std::isfinite(bracket_tol))
    return fail("bracket_tol must be finite and > 0");
  if (location_max_iterations < 1) return fail("location_max_iterations must be >= 1");
  if (!(escape_limit > 0.0)) return fail("escape_limit must be > 0");
  return true;
}

bool BogdanovTakensOptions::IsValid(std::string* error) const {
  if (!(zero_tol > 0.0 && zero_tol < 1.0)) {
    if (error) *error = "zero_tol must lie in (0, 1)";
    return false;
  }
  return internal::NestedValid(newton, "newton", error) &&
         internal::NestedValid(differences, "differences", error);
}

const char* ToString(FoldCurveStatus status) {
  switch (status) {
    case FoldCurveStatus::kBoundReached: return "bound_reached";
    case FoldCurveStatus::kMaxSteps: return "max_steps";
    case FoldCurveStatus::kStepTooSmall: return "step_too_small";
    case FoldCurveStatus::kStartFailed: return "start_failed";
    case FoldCurveStatus::kEscaped: return "escaped";
  }
  return "unknown";
}

const char* ToString(FoldCurveSpecialType type) {
  switch (type) {
    case FoldCurveSpecialType::kBogdanovTakens: return "BT";
    case FoldCurveSpecialType::kCusp: return "CP";
    case FoldCurveSpecialType::kEndPoint: return "EP";
    case FoldCurveSpecialType::kSingular: return "SING";
  }
  return "unknown";
}

const char* ToString(BogdanovTakensStatus status) {
  switch (status) {
    case BogdanovTakensStatus::kConverged: return "converged";
    case BogdanovTakensStatus::kNewtonFailed: return "newton_failed";
    case BogdanovTakensStatus::kUndefined: return "undefined";
    case BogdanovTakensStatus::kVerificationFailed: return "verification_failed";
  }
  return "unknown";
}

// ---------------------------------------------------------------------------
// Bogdanov-Takens location.

namespace {

// The BT system of the header comment on z = (x, p_a, p_b), square (n + 2).
bool BtResidual(const VectorField& vf, const Differences& diff, const VectorXd& params, int pa,
                int pb, const VectorXd& b, const VectorXd& c, const VectorXd& z, VectorXd* out,
                MatrixXd* jac) {
  const Eigen::Index n = vf.dim();
  const VectorXd x = z.head(n);
  VectorXd p = params;
  p[pa] = z[n];
  p[pb] = z[n + 1];
  VectorXd f;
  MatrixXd jx, jp;
  if (vf.Jacobian(x, p, &f, &jx, &jp) != EvalStatus::kOk) return false;
  const Bordered m(jx, b, c);
  if (!m.ok) return false;
  VectorXd rhs = VectorXd::Zero(n + 1);
  rhs[n] = 1.0;
  const VectorXd s1 = m.lu.solve(rhs);
  const VectorXd v1 = s1.head(n);
  rhs.head(n) = v1;
  rhs[n] = 0.0;
  const VectorXd s2 = m.lu.solve(rhs);
  const VectorXd v2 = s2.head(n);
  out->resize(n + 2);
  out->head(n) = f;
  (*out)[n] = s1[n];
  (*out)[n + 1] = s2[n];
  if (!out->allFinite()) return false;
  if (!jac) return true;
  // e_{n+1}^T M^{-1} = [w1; h1]^T.
  const VectorXd l = m.lu.transpose().solve(VectorXd::Unit(n + 1, n));
  const VectorXd w1 = l.head(n);
  MatrixXd h1, h1p, h2, h2p;
  if (!diff.Directional(x, p, v1, &h1, &h1p) || !diff.Directional(x, p, v2, &h2, &h2p))
    return false;
  MatrixXd a1(n, n + 2), a2(n, n + 2);  // J_z v1, J_z v2
  a1 << h1, h1p.col(pa), h1p.col(pb);
  a2 << h2, h2p.col(pa), h2p.col(pb);
  MatrixXd big = MatrixXd::Zero(n + 1, n + 2);
  big.topRows(n) = a1;
  const MatrixXd v1z = -(m.lu.solve(big)).topRows(n);  // d v1 / dz
  jac->resize(n + 2, n + 2);
  jac->topLeftCorner(n, n) = jx;
  jac->col(n).head(n) = jp.col(pa);
  jac->col(n + 1).head(n) = jp.col(pb);
  jac->row(n) = -(w1.transpose() * a1);
  jac->row(n + 1) = w1.transpose() * (v1z - a2);
  return jac->allFinite();
}

// Jordan chains and the BT normal-form coefficients (header comment).
bool BtNormalForm(const Differences& diff, const VectorXd& x, const VectorXd& p, const MatrixXd& j,
                  BogdanovTakensResult* r) {
  const Eigen::Index n = j.rows();
  Eigen::JacobiSVD<MatrixXd> svd(j, Eigen::ComputeFullU | Eigen::ComputeFullV);
  VectorXd q0 = svd.matrixV().col(n - 1);
  VectorXd p1 = svd.matrixU().col(n - 1);
  // q1: A q1 = q0, q0^T q1 = 0 (bordered with p1, not in the range of A).
  MatrixXd m = MatrixXd::Zero(n + 1, n + 1);
  m.topLeftCorner(n, n) = j;
  m.col(n).head(n) = p1;
  m.row(n).head(n) = q0.transpose();
  Eigen::PartialPivLU<MatrixXd> lu(m);
  if (!(lu.rcond() > 1e-14)) return false;
  VectorXd rhs = VectorXd::Zero(n + 1);
  rhs.head(n) = q0;
  VectorXd q1 = lu.solve(rhs).head(n);
  const double s = p1.dot(q1);
  if (!(std::abs(s) > 0.0)) return false;
  p1 /= s;  // p1^T q1 = 1
  // p0: A^T p0 = p1, q1^T p0 = 0 (bordered with q0, not in the range of A^T).
  MatrixXd mt = MatrixXd::Zero(n + 1, n + 1);
  mt.topLeftCorner(n, n) = j.transpose();
  mt.col(n).head(n) = q0;
  mt.row(n).head(n) = q1.transpose();
  Eigen::PartialPivLU<MatrixXd> lut(mt);
  if (!(lut.rcond() > 1e-14)) return false;
  rhs.head(n) = p1;
  rhs[n] = 0.0;
  VectorXd p0 = lut.solve(rhs).head(n);
  MatrixXd h0, h1;
  if (!diff.Directional(x, p, q0, &h0, nullptr) || !diff.Directional(x, p, q1, &h1, nullptr))
    return false;
  const VectorXd b00 = h0 * q0, b01 = h0 * q1;  // B(q0, q0), B(q0, q1)
  double a = 0.5 * p1.dot(b00);
  double b = p0.dot(b00) + p1.dot(b01);
  if (a < 0.0) {  // the other sign of q0 (flips the whole chain)
    a = -a;
    b = -b;
    q0 = -q0;
    q1 = -q1;
    p0 = -p0;
    p1 = -p1;
  }
  if (!std::isfinite(a) || !std::isfinite(b)) return false;
  r->q0 = q0;
  r->q1 = q1;
  r->p0 = p0;
  r->p1 = p1;
  r->a = a;
  r->b = b;
  r->normal_form_ok = true;
  return true;
}

}  // namespace

BogdanovTakensResult LocateBogdanovTakens(const VectorField& vf, const VectorXd& x0,
                                          const VectorXd& params0, int param_a, int param_b,
                                          const BogdanovTakensOptions& options) {
  const int n = vf.dim();
  if (n < 2) Invalid("vf: a Bogdanov-Takens point needs dimension >= 2");
  if (x0.size() != n || !x0.allFinite()) Invalid("x0: mis-sized or non-finite");
  if (params0.size() != vf.num_params() || !params0.allFinite())
    Invalid("params0: mis-sized or non-finite");
  internal::CheckParameterPair(vf, param_a, param_b);
  {
    std::string err;
    if (!options.IsValid(&err)) Invalid("BogdanovTakensOptions." + err);
  }
  if (options.differences.x_scale.size() != 0 && options.differences.x_scale.size() != n)
    Invalid("BogdanovTakensOptions.differences.x_scale must be empty or of size n");

  BogdanovTakensResult res;
  res.x = x0;
  res.params = params0;
  const Differences diff(vf, options.differences);
  MatrixXd j;
  if (vf.Jacobian(x0, params0, nullptr, &j) != EvalStatus::kOk || !j.allFinite()) {
    res.status = BogdanovTakensStatus::kUndefined;
    res.message = "the vector field is undefined at the start";
    return res;
  }
  VectorXd b, c;
  BordersFromSvd(j, &b, &c);
  VectorXd z(n + 2);
  z << x0, params0[param_a], params0[param_b];
  NewtonOptions newton = options.newton;
  newton.x_scale.resize(0);
  newton.f_scale.resize(0);
  NewtonResult nr;
  // Two passes: the second with borders renewed at the first solution (the
  // solution set does not depend on them; the conditioning does).
  for (int pass = 0; pass < 2; ++pass) {
    const ResidualFn residual = [&](const VectorXd& u, VectorXd* out, MatrixXd* jac) {
      return BtResidual(vf, diff, params0, param_a, param_b, b, c, u, out, jac);
    };
    nr = SolveNewton(residual, z, newton);
    res.iterations += nr.iterations;
    if (!nr.converged()) break;
    z = nr.x;
    VectorXd p = params0;
    p[param_a] = z[n];
    p[param_b] = z[n + 1];
    if (vf.Jacobian(z.head(n), p, nullptr, &j) != EvalStatus::kOk) break;
    BordersFromSvd(j, &b, &c);
  }
  res.x = nr.x.head(n);
  res.params = params0;
  res.params[param_a] = nr.x[n];
  res.params[param_b] = nr.x[n + 1];
  res.pa = nr.x[n];
  res.pb = nr.x[n + 1];
  res.residual_norm = nr.residual_norm;
  if (!nr.converged()) {
    res.status = BogdanovTakensStatus::kNewtonFailed;
    res.message = std::string("Newton on the BT system: ") + ToString(nr.status) + " (" +
                  nr.message + ")";
    return res;
  }
  if (vf.Jacobian(res.x, res.params, nullptr, &j) != EvalStatus::kOk) {
    res.status = BogdanovTakensStatus::kUndefined;
    res.message = "the vector field is undefined at the solution";
    return res;
  }
  res.eigenvalues = Eigenvalues(j);
  std::vector<double> mags;
  for (Eigen::Index i = 0; i < res.eigenvalues.size(); ++i)
    mags.push_back(std::abs(res.eigenvalues[i]));
  std::sort(mags.begin(), mags.end());
  const double scale = std::max(1.0, j.cwiseAbs().rowwise().sum().maxCoeff());
  std::ostringstream os;
  os << "BT at p_a = " << res.pa << ", p_b = " << res.pb << " (two smallest |lambda| "
     << (mags.size() >= 2 ? mags[0] : 0.0) << ", " << (mags.size() >= 2 ? mags[1] : 0.0) << ")";
  if (mags.size() < 2 || !(mags[1] <= options.zero_tol * scale)) {
    res.status = BogdanovTakensStatus::kVerificationFailed;
    res.message = "converged, but J_x has no double zero eigenvalue: " + os.str();
    return res;
  }
  res.status = BogdanovTakensStatus::kConverged;
  if (!BtNormalForm(diff, res.x, res.params, j, &res)) os << "; normal form not computed";
  res.message = os.str();
  return res;
}

// ---------------------------------------------------------------------------
// Fold curve.

FoldCurveResult ContinueFoldCurve(const VectorField& vf, const VectorXd& x0,
                                  const VectorXd& params0, int param_a, int param_b,
                                  const FoldCurveOptions& options) {
  const int n = vf.dim();
  if (n < 1) Invalid("vf: empty vector field");
  internal::CheckParameterPair(vf, param_a, param_b);
  {
    std::string err;
    if (!options.IsValid(&err)) Invalid("FoldCurveOptions." + err);
  }
  if (x0.size() != n || !x0.allFinite()) Invalid("x0: mis-sized or non-finite");
  if (params0.size() != vf.num_params() || !params0.allFinite())
    Invalid("params0: mis-sized or non-finite");
  if (options.differences.x_scale.size() != 0 && options.differences.x_scale.size() != n)
    Invalid("FoldCurveOptions.differences.x_scale must be empty or of size n");

  FoldCurveResult res;
  FoldSystem sys(vf, params0, param_a, param_b, options.differences);
  const int nz = sys.unknowns();
  const int ia = n, ib = n + 1;
  NewtonOptions newton = options.newton;
  newton.x_scale.resize(0);
  newton.f_scale.resize(0);

  // Start: borders from the SVD of J, then Newton on (f, g) in (x, p_k) at
  // fixed p_other (k = a first, then b).
  VectorXd z(nz);
  z << x0, params0[param_a], params0[param_b];
  {
    MatrixXd j;
    if (vf.Jacobian(x0, params0, nullptr, &j) != EvalStatus::kOk || !j.allFinite()) {
      res.status = FoldCurveStatus::kStartFailed;
      res.message = "the vector field is undefined at the start";
      return res;
    }
    VectorXd b, c;
    BordersFromSvd(j, &b, &c);
    sys.set_borders(b, c);
    bool polished = false;
    std::string why;
    for (int k : {ia, ib}) {
      const int fixed = k == ia ? ib : ia;
      const VectorXd z_start = z;
      const auto embed = [fixed, nz, z_start](const VectorXd& y) {
        VectorXd zz(nz);
        int m = 0;
        for (int i = 0; i < nz; ++i) zz[i] = i == fixed ? z_start[fixed] : y[m++];
        return zz;
      };
      const ResidualFn square = [&](const VectorXd& y, VectorXd* out, MatrixXd* jac) {
        MatrixXd full;
        if (!sys.Residual(embed(y), out, jac ? &full : nullptr)) return false;
        if (jac) {
          jac->resize(n + 1, n + 1);
          int m = 0;
          for (int i = 0; i < nz; ++i)
            if (i != fixed) jac->col(m++) = full.col(i);
        }
        return true;
      };
      VectorXd y(nz - 1);
      for (int i = 0, m = 0; i < nz; ++i)
        if (i != fixed) y[m++] = z_start[i];
      const NewtonResult nr = SolveNewton(square, y, newton);
      if (nr.converged()) {
        z = embed(nr.x);
        polished = true;
        break;
      }
      why += std::string(why.empty() ? "" : "; ") + "Newton at fixed " +
             (fixed == ib ? "p_b" : "p_a") + ": " + ToString(nr.status);
    }
    if (!polished || !Renew(&sys, z)) {
      res.status = FoldCurveStatus::kStartFailed;
      res.message = "the start could not be polished onto the fold system (" +
                    (why.empty() ? std::string("bordered matrix singular") : why) + ")";
      return res;
    }
  }

  const ResidualFn residual = [&sys](const VectorXd& v, VectorXd* g, MatrixXd* jac) {
    return sys.Residual(v, g, jac);
  };
  VectorXd t;
  if (!Tangent(sys, z, &t)) {
    res.status = FoldCurveStatus::kStartFailed;
    res.message = "the fold system is singular at the start (no unique tangent)";
    return res;
  }
  {
    const double lead = std::abs(t[ib]) > 1e-12 ? t[ib] : t[ia];
    if (lead * options.direction < 0.0) t = -t;
  }
  {
    FoldCurvePoint p0;
    if (!MakePoint(sys, z, param_a, param_b, 0.0, options.tol_stability, &p0)) {
      res.status = FoldCurveStatus::kStartFailed;
      res.message = "null vectors undefined at the start";
      return res;
    }
    res.points.push_back(p0);
  }

  const auto correct_at = [&](const VectorXd& z0, const VectorXd& t0, double s,
                              const VectorXd& guess, VectorXd* out) {
    const VectorXd pred = z0 + s * t0;
    const NewtonResult nr = SolveBorderedNewton(residual, guess, t0, pred, newton);
    if (!nr.converged()) return false;
    *out = nr.x;
    return true;
  };

  // Illinois regula falsi on s in [0, s1] for the test `test` between the
  // accepted points z (value fa) and z1 (value fb).
  const auto locate = [&](const VectorXd& z0, const VectorXd& z1, const VectorXd& t0, double s1,
                          double arc0, double fa, double fb,
                          const std::function<double(const FoldCurvePoint&)>& test,
                          FoldCurvePoint* best, double* bracket, std::string* msg) {
    double a = 0.0, b = s1;
    bool conv = false;
    for (int it = 0; it < options.location_max_iterations; ++it) {
      double s = b - fb * (b - a) / (fb - fa);
      const double lo = std::min(a, b), hi = std::max(a, b);
      if (!(s > lo && s < hi)) s = 0.5 * (a + b);
      VectorXd zs;
      if (!correct_at(z0, t0, s, z0 + (s / s1) * (z1 - z0), &zs)) {
        s = 0.5 * (a + b);
        if (!correct_at(z0, t0, s, z0 + (s / s1) * (z1 - z0), &zs)) {
          *msg = "corrector failed inside the bracket";
          break;
        }
      }
      FoldCurvePoint ps;
      if (!MakePoint(sys, zs, param_a, param_b, arc0 + (zs - z0).norm(),
                     options.tol_stability, &ps)) {
        *msg = "test function undefined inside the bracket";
        break;
      }
      *best = ps;
      const double fs = test(ps);
      if (std::abs(fs) <= options.test_tol) {
        conv = true;
        break;
      }
      if (fs * fb < 0.0) {
        a = b;
        fa = fb;
      } else {
        fa *= 0.5;
      }
      b = s;
      fb = fs;
      if (std::abs(b - a) <= options.bracket_tol) {
        conv = true;
        break;
      }
    }
    *bracket = std::abs(b - a);
    return conv;
  };

  double arclength = 0.0;
  double ds = options.ds;
  const double cos_max = std::cos(options.max_angle);
  res.status = FoldCurveStatus::kMaxSteps;
  // A start on a bound, directed out of the range.
  for (const auto& [k, lo, hi] : {std::tuple{ia, options.pa_min, options.pa_max},
                                  std::tuple{ib, options.pb_min, options.pb_max}}) {
    const double tol = 1e-12 * std::max(1.0, std::abs(z[k]));
    if ((std::abs(z[k] - lo) <= tol && t[k] < 0.0) || (std::abs(z[k] - hi) <= tol && t[k] > 0.0)) {
      res.status = FoldCurveStatus::kBoundReached;
      std::ostringstream os;
      os << "the start lies on a bound and the direction leaves the range (p_a = " << z[ia]
         << ", p_b = " << z[ib] << ")";
      res.message = os.str();
    }
  }
  while (res.status == FoldCurveStatus::kMaxSteps &&
         static_cast<int>(res.points.size()) < options.max_steps + 1) {
    const VectorXd pred = z + ds * t;
    NewtonResult nr = SolveBorderedNewton(residual, pred, t, pred, newton);
    bool ok = nr.converged();
    VectorXd z1 = nr.x;
    bool final_point = false;
    VectorXd t1;
    if (ok) {
      const internal::BoundClip clip =
          internal::ClipStepToBounds(residual, z, ia, ib, options, newton, &z1);
      ok = clip != internal::BoundClip::kFailed;
      final_point = clip == internal::BoundClip::kOnBound;
    }
    // Tangent at z1 (the borders do not change the curve) and the angle test.
    if (ok) ok = Tangent(sys, z1, &t1);
    if (ok) {
      if (t1.dot(t) < 0.0) t1 = -t1;
      if (t1.dot(t) < cos_max && ds > options.ds_min) ok = false;
    }
    FoldCurvePoint pt;
    const double s1 = ok ? t.dot(z1 - z) : 0.0;
    if (ok)
      ok = MakePoint(sys, z1, param_a, param_b, arclength + (z1 - z).norm(),
                     options.tol_stability, &pt);
    if (!ok) {
      ds *= 0.5;
      if (ds < options.ds_min) {
        res.status = FoldCurveStatus::kStepTooSmall;
        std::ostringstream os;
        os << "corrector failed with ds < ds_min at p_a = " << z[ia] << ", p_b = " << z[ib];
        res.message = os.str();
        break;
      }
      continue;
    }
    const FoldCurvePoint prev = res.points.back();
    const double arc0 = arclength;
    arclength = pt.arclength;

    struct Candidate {
      FoldCurveSpecialType type;
      double fa, fb;
      std::function<double(const FoldCurvePoint&)> test;
    };
    std::vector<Candidate> cands;
    const auto changes = [](double a, double b) { return (a < 0.0 && b > 0.0) || (a > 0.0 && b < 0.0); };
    if (options.detect_bogdanov_takens && changes(prev.bt_test, pt.bt_test))
      cands.push_back({FoldCurveSpecialType::kBogdanovTakens, prev.bt_test, pt.bt_test,
                       [](const FoldCurvePoint& p) { return p.bt_test; }});
    if (options.detect_cusp && changes(prev.cusp_test, pt.cusp_test))
      cands.push_back({FoldCurveSpecialType::kCusp, prev.cusp_test, pt.cusp_test,
                       [](const FoldCurvePoint& p) { return p.cusp_test; }});
    std::vector<FoldCurveSpecialPoint> found;
    for (const Candidate& cand : cands) {
      FoldCurveSpecialPoint sp;
      sp.type = cand.type;
      sp.index = static_cast<int>(res.points.size()) - 1;
      std::string msg;
      sp.point = pt;
      sp.converged = locate(z, z1, t, s1, arc0, cand.fa, cand.fb, cand.test, &sp.point,
                            &sp.bracket, &msg);
      std::ostringstream os;
      if (cand.type == FoldCurveSpecialType::kBogdanovTakens) {
        os << "Bogdanov-Takens point at p_a = " << sp.point.pa << ", p_b = " << sp.point.pb
           << ", psi_BT = " << sp.point.bt_test;
        if (options.polish_bogdanov_takens) {
          BogdanovTakensOptions bo;
          bo.newton = options.newton;
          bo.newton.max_iterations = std::max(bo.newton.max_iterations, 30);
          bo.differences = options.differences;
          sp.bt = LocateBogdanovTakens(vf, sp.point.x, sp.point.params, param_a, param_b, bo);
          if (sp.bt.status == BogdanovTakensStatus::kConverged && sp.bt.normal_form_ok)
            os << "; normal form a = " << sp.bt.a << ", b = " << sp.bt.b;
          else
            os << "; polishing: " << ToString(sp.bt.status);
        }
      } else {
        os << "cusp point at p_a = " << sp.point.pa << ", p_b = " << sp.point.pb
           << ", psi_CP = " << sp.point.cusp_test;
      }
      os << " (bracket " << sp.bracket << ")";
      if (!msg.empty()) os << "; " << msg;
      sp.message = os.str();
      found.push_back(sp);
    }
    std::sort(found.begin(), found.end(), [](const auto& a, const auto& b) {
      return a.point.arclength < b.point.arclength;
    });
    for (auto& sp : found) res.special_points.push_back(std::move(sp));
    res.points.push_back(pt);
    if (final_point) {
      res.status = FoldCurveStatus::kBoundReached;
      std::ostringstream os;
      os << "bound reached at p_a = " << pt.pa << ", p_b = " << pt.pb;
      res.message = os.str();
      break;
    }
    if (pt.x.lpNorm<Eigen::Infinity>() > options.escape_limit) {
      // Least squares p = c0 + c1 s + c2 s^2, s = 1 / |x|_2 -> 0 at the asymptote.
      const int m = std::min<int>(8, static_cast<int>(res.points.size()));
      res.asymptote_pa = pt.pa;
      res.asymptote_pb = pt.pb;
      if (m >= 3) {
        MatrixXd a(m, 3), rhs(m, 2);
        for (int i = 0; i < m; ++i) {
          const FoldCurvePoint& q = res.points[res.points.size() - 1 - static_cast<size_t>(i)];
          const double w = 1.0 / q.x.norm();
          a.row(i) << 1.0, w, w * w;
          rhs.row(i) << q.pa, q.pb;
        }
        const MatrixXd c = a.colPivHouseholderQr().solve(rhs);
        res.asymptote_pa = c(0, 0);
        res.asymptote_pb = c(0, 1);
      }
      res.status = FoldCurveStatus::kEscaped;
      std::ostringstream os;
      os.precision(10);
      os << "the fold escapes to infinity (|x|_inf = " << pt.x.lpNorm<Eigen::Infinity>()
         << " > escape_limit) near p_a = " << res.asymptote_pa << ", p_b = " << res.asymptote_pb
         << " (extrapolated)";
      res.message = os.str();
      break;
    }
    z = z1;
    t = t1;
    if (!Renew(&sys, z)) {
      res.status = FoldCurveStatus::kStepTooSmall;
      res.message = "the bordered fold matrix became singular";
      break;
    }
    if (nr.iterations <= 3) ds = std::min(1.5 * ds, options.ds_max);
  }
  if (res.status == FoldCurveStatus::kMaxSteps) res.message = "max_steps reached";

  for (int k : {0, static_cast<int>(res.points.size()) - 1}) {
    FoldCurveSpecialPoint sp;
    sp.type = k > 0 && res.status == FoldCurveStatus::kEscaped ? FoldCurveSpecialType::kSingular
                                                               : FoldCurveSpecialType::kEndPoint;
    sp.point = res.points[k];
    sp.index = k;
    sp.converged = true;
    sp.message = k == 0 ? "start" : res.message;
    res.special_points.push_back(sp);
    if (res.points.size() == 1) break;
  }
  return res;
}

}  // namespace vbif
