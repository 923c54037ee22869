#include "vbif/continuation/equilibrium.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <utility>

#include "vbif/core/eigen_instances.h"

namespace vbif {
namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;

constexpr double kInf = std::numeric_limits<double>::infinity();
using Clock = std::chrono::steady_clock;

// Sign with 0 counted as positive: an exact zero at a step end then belongs to
// the side it is reached from, and a located zero is not found twice.
int Sign(double v) { return v < 0.0 ? -1 : 1; }

double AngleBetween(const VectorXd& a, const VectorXd& b) {
  const double na = a.norm(), nb = b.norm();
  if (na == 0.0 || nb == 0.0) return 0.0;
  return std::acos(std::clamp(a.dot(b) / (na * nb), -1.0, 1.0));
}

// A test function as the engine sees it.
struct TestSpec {
  enum class Kind { kFold, kBranchPoint, kExternal };
  Kind kind = Kind::kExternal;
  PointType type = PointType::kRegular;
  std::string name;
  int crossings = 0;
  const TestFunction* external = nullptr;
};

// A corrected point with everything the engine needs.
struct Eval {
  VectorXd u;  // (x, p_k)
  PointData d;
  std::vector<double> tau;  // one per TestSpec
  int newton_iterations = 0;
};

// A located zero of a test function (or of p - bound) inside one step.
struct Location {
  bool ok = false;    // a point was found (converged or guess)
  bool jump = false;  // the bracket ends lie on different branches
  SpecialPointStatus status = SpecialPointStatus::kGuess;
  double sigma = 0.0, lo = 0.0, hi = 0.0;
  double p_lo = 0.0, p_hi = 0.0;
  double value = 0.0;
  Eval e;
  int iterations = 0;
  std::string message;
};

// One located special point before insertion.
struct Event {
  int test = -1;
  PointType type = PointType::kRegular;
  Location loc;
};

// The output of one run in one direction.
struct RunOutput {
  ContinuationStatus status = ContinuationStatus::kMaxSteps;
  std::string message;
  std::vector<BranchPoint> points;
  std::vector<SpecialPoint> specials;
};

class Engine {
 public:
  Engine(const VectorField& field, const VectorXd& params, int k, const EquilibriumOptions& opt,
         const ContinuationHooks& hooks, ContinuationDiagnostics* diag)
      : field_(field),
        params_(params),
        k_(k),
        n_(field.dim()),
        opt_(opt),
        diag_(diag),
        observer_(hooks.observer) {
    if (opt.detect_fold) {
      TestSpec t;
      t.kind = TestSpec::Kind::kFold;
      t.type = PointType::kFold;
      t.name = "fold";
      t.crossings = 1;
      tests_.push_back(t);
    }
    if (opt.detect_bp) {
      TestSpec t;
      t.kind = TestSpec::Kind::kBranchPoint;
      t.type = PointType::kBranchPoint;
      t.name = "branch_point";
      t.crossings = 1;
      tests_.push_back(t);
    }
    for (const TestFunction& f : hooks.test_functions) {
      TestSpec t;
      t.kind = TestSpec::Kind::kExternal;
      t.type = f.type;
      t.name = f.name;
      t.crossings = f.eigenvalue_crossings;
      t.external = &f;
      if (f.type == PointType::kHopf) has_hopf_test_ = true;
      tests_.push_back(t);
    }
    location_newton_ = opt.newton;
    if (opt.newton.step_abs_tol > 0.0 || opt.newton.step_rel_tol > 0.0) {
      location_newton_.residual_abs_tol = 0.0;
      location_newton_.residual_rel_tol = 0.0;
      location_newton_.max_iterations = std::max(opt.newton.max_iterations, 40);
    }
    residual_ = [this](const VectorXd& u, VectorXd* f, MatrixXd* jac) {
      p_work_ = params_;
      p_work_[k_] = u[n_];
      x_work_ = u.head(n_);
      if (!jac) return field_.F(x_work_, p_work_, f) == EvalStatus::kOk;
      if (field_.Jacobian(x_work_, p_work_, f, &jx_work_, &jp_work_) != EvalStatus::kOk)
        return false;
      jac->resize(n_, n_ + 1);
      jac->leftCols(n_) = jx_work_;
      jac->col(n_) = jp_work_.col(k_);
      return true;
    };
  }

  int n() const { return n_; }
  const VectorXd& params() const { return params_; }

  VectorXd FullParams(double pk) const {
    VectorXd p = params_;
    p[k_] = pk;
    return p;
  }

  // Evaluates J, the tangent (bordered by v), the test functions and the
  // eigenvalues at a corrected u. False if the field is undefined there.
  bool Evaluate(const VectorXd& u, const VectorXd& v, Eval* e) {
    e->u = u;
    PointData& d = e->d;
    d.field = &field_;
    d.param_index = k_;
    d.x = u.head(n_);
    d.params = FullParams(u[n_]);
    VectorXd f;
    if (field_.Jacobian(d.x, d.params, &f, &d.jx, &jp_work_) != EvalStatus::kOk) return false;
    d.jp = jp_work_.col(k_);
    if (!d.jx.allFinite() || !d.jp.allFinite()) return false;

    // Tangent: [J; v^T] z = e_{n+1}; det [J; t^T] = |z| det [J; v^T].
    m_work_.resize(n_ + 1, n_ + 1);
    m_work_.topLeftCorner(n_, n_) = d.jx;
    m_work_.topRightCorner(n_, 1) = d.jp;
    m_work_.bottomRows(1) = v.transpose();
    lu_.compute(m_work_);
    const auto diag = lu_.matrixLU().diagonal();
    const bool singular = diag.cwiseAbs().minCoeff() == 0.0;
    VectorXd z;
    if (!singular) {
      z = lu_.solve(VectorXd::Unit(n_ + 1, n_));
    }
    double log_det = -kInf;
    int det_sign = 1;
    if (singular || !z.allFinite() || z.norm() == 0.0) {
      // Exactly singular (a BP hit exactly): the null vector of J nearest v.
      Eigen::JacobiSVD<MatrixXd> svd(m_work_.topRows(n_), Eigen::ComputeFullV);
      z = svd.matrixV().col(n_);
      if (z.dot(v) < 0.0) z = -z;
    } else {
      det_sign = static_cast<int>(lu_.permutationP().determinant());
      log_det = 0.0;
      for (Eigen::Index i = 0; i <= n_; ++i) {
        if (diag[i] < 0.0) det_sign = -det_sign;
        log_det += std::log(std::abs(diag[i]));
      }
      log_det += std::log(z.norm());
    }
    d.tangent = z.normalized();
    if (!has_bp_scale_) {
      // Per-run scale of the BP test: the Hadamard bound of the first point,
      // with rows at least 1e-8 of the largest (a zero row at the start).
      const VectorXd rows = m_work_.topRows(n_).rowwise().norm();
      const double floor = std::max(1e-8 * rows.maxCoeff(), 1e-300);
      bp_log_scale_ = 0.0;
      for (Eigen::Index i = 0; i < n_; ++i) bp_log_scale_ += std::log(std::max(rows[i], floor));
      has_bp_scale_ = true;
    }

    es_.compute(d.jx, false);
    d.eigenvalues = es_.eigenvalues();
    d.n_unstable = 0;
    d.n_imag = 0;
    for (Eigen::Index i = 0; i < d.eigenvalues.size(); ++i) {
      if (d.eigenvalues[i].real() > opt_.tol_stability) {
        ++d.n_unstable;
        if (std::abs(d.eigenvalues[i].imag()) > opt_.tol_stability) ++d.n_imag;
      }
    }

    e->tau.resize(tests_.size());
    for (std::size_t i = 0; i < tests_.size(); ++i) {
      switch (tests_[i].kind) {
        case TestSpec::Kind::kFold:
          e->tau[i] = d.tangent[n_];
          break;
        case TestSpec::Kind::kBranchPoint:
          e->tau[i] = det_sign * std::exp(std::min(log_det - bp_log_scale_, 700.0));
          break;
        case TestSpec::Kind::kExternal:
          e->tau[i] = tests_[i].external->value(d);
          break;
      }
    }
    return true;
  }

  NewtonResult Correct(const VectorXd& guess, const VectorXd& t, const VectorXd& u_pred) {
    NewtonResult r = SolveBorderedNewton(residual_, guess, t, u_pred, opt_.newton, opt_.linear);
    ++diag_->corrector_solves;
    diag_->newton_iterations += r.iterations;
    return r;
  }

  // The branch point on the plane t_a^T (u - u_a) = sigma.
  // Location solves iterate to the step tolerance (near a branch point the
  // residual test alone accepts points far from the branch: there f is
  // quadratic or cubic in the distance); a solve that meets the ordinary
  // residual tolerance but not the step test is accepted as it is.
  bool CorrectAt(const Eval& a, double sigma, const VectorXd& guess, Eval* out) {
    const VectorXd u_pred = a.u + sigma * a.d.tangent;
    NewtonResult r = SolveBorderedNewton(residual_, guess, a.d.tangent, u_pred, location_newton_,
                                         opt_.linear);
    ++diag_->corrector_solves;
    diag_->newton_iterations += r.iterations;
    const bool good = r.converged() || (r.status == NewtonStatus::kMaxIterations &&
                                        r.residual_norm <= opt_.newton.residual_abs_tol);
    if (!good) return false;
    if (!Evaluate(r.x, a.d.tangent, out)) return false;
    out->newton_iterations = r.iterations;
    return true;
  }

  // Locates a zero of g between a (sigma = 0) and b (sigma = sigma_b) by the
  // Illinois method, re-correcting at each trial sigma.
  Location Locate(const Eval& a, const Eval& b, double sigma_b,
                  const std::function<double(const Eval&)>& g) {
    Location L;
    double lo = 0.0, hi = sigma_b;
    double flo = g(a), fhi = g(b);        // true values
    double wlo = flo, whi = fhi;          // Illinois-weighted values
    Eval elo = a, ehi = b;
    const double tol = opt_.location_tol * std::max(1.0, a.u.lpNorm<Eigen::Infinity>());
    int side = 0;
    bool converged = false;
    bool exact = false;
    Eval e;
    if (flo == 0.0 || fhi == 0.0) {  // a zero exactly at a bracket end
      if (flo == 0.0) {
        hi = lo;
        ehi = elo;
        fhi = 0.0;
      } else {
        lo = hi;
        elo = ehi;
        flo = 0.0;
      }
      converged = exact = true;
    }
    for (int it = 0; !exact && it < opt_.max_bisection_steps; ++it) {
      if (hi - lo <= tol ||
          (opt_.location_test_tol > 0.0 &&
           std::min(std::abs(flo), std::abs(fhi)) <= opt_.location_test_tol)) {
        converged = true;
        break;
      }
      double sigma = (lo * whi - hi * wlo) / (whi - wlo);
      const double w = hi - lo;
      // Keep trial points off the bracket ends (a stalled regula falsi).
      if (!(sigma > lo + 1e-3 * w && sigma < hi - 1e-3 * w)) sigma = 0.5 * (lo + hi);
      const double frac = (sigma - lo) / w;
      VectorXd guess = (1.0 - frac) * elo.u + frac * ehi.u;
      ++L.iterations;
      if (!CorrectAt(a, sigma, guess, &e)) {
        sigma = 0.5 * (lo + hi);
        guess = 0.5 * (elo.u + ehi.u);
        ++L.iterations;
        if (!CorrectAt(a, sigma, guess, &e)) {
          L.message = "corrector failed during location";
          break;
        }
      }
      const double f = g(e);
      if (!std::isfinite(f)) {
        L.message = "test function not finite during location";
        break;
      }
      if (f == 0.0) {
        lo = hi = sigma;
        flo = fhi = 0.0;
        elo = e;
        ehi = e;
        converged = exact = true;
        break;
      }
      if (Sign(f) == Sign(fhi)) {
        hi = sigma;
        fhi = whi = f;
        ehi = e;
        if (side == 1) wlo *= 0.5;
        side = 1;
      } else {
        lo = sigma;
        flo = wlo = f;
        elo = e;
        if (side == -1) whi *= 0.5;
        side = -1;
      }
    }
    if (!converged && L.message.empty()) L.message = "max_bisection_steps reached";
    L.ok = true;
    L.status = converged ? SpecialPointStatus::kConverged : SpecialPointStatus::kGuess;
    L.lo = lo;
    L.hi = hi;
    L.p_lo = std::min(elo.u[n_], ehi.u[n_]);
    L.p_hi = std::max(elo.u[n_], ehi.u[n_]);
    const bool take_lo = exact || std::abs(flo) <= std::abs(fhi);
    L.sigma = take_lo ? lo : hi;
    L.value = take_lo ? flo : fhi;
    L.e = take_lo ? elo : ehi;
    // Continuity: on one branch |du| is about the sigma width (the tangent
    // stays within max_angle of t_a); much more means the corrector landed on
    // different branches on either side.
    const double du = (ehi.u - elo.u).norm();
    L.jump = du > 10.0 * (hi - lo) + 1e-6 * std::max(1.0, a.u.lpNorm<Eigen::Infinity>());
    return L;
  }

  // Orthonormal basis of the null space of [J_x J_p] at e: column 0 along
  // e's tangent, column 1 orthogonal to it with a positive parameter
  // component (or a positive largest component).
  MatrixXd BpNullVectors(const Eval& e) const {
    MatrixXd j(n_, n_ + 1);
    j.leftCols(n_) = e.d.jx;
    j.col(n_) = e.d.jp;
    Eigen::JacobiSVD<MatrixXd> svd(j, Eigen::ComputeFullV);
    const MatrixXd basis = svd.matrixV().rightCols(2);
    VectorXd t1 = basis * (basis.transpose() * e.d.tangent);
    if (t1.norm() < 1e-8) t1 = basis.col(0);
    t1.normalize();
    VectorXd t2 = basis.col(0) - t1 * t1.dot(basis.col(0));
    if (t2.norm() < 1e-8) t2 = basis.col(1) - t1 * t1.dot(basis.col(1));
    t2.normalize();
    Eigen::Index imax = 0;
    t2.cwiseAbs().maxCoeff(&imax);
    const double key = std::abs(t2[n_]) > 1e-8 ? t2[n_] : t2[imax];
    if (key < 0.0) t2 = -t2;
    MatrixXd nv(n_ + 1, 2);
    nv.col(0) = t1;
    nv.col(1) = t2;
    return nv;
  }

  BranchPoint MakePoint(const Eval& e, int step, double s, double ds, PointType type) const {
    BranchPoint p;
    p.step = step;
    p.s = s;
    p.params = e.d.params;
    p.param = e.u[n_];
    p.x = e.d.x;
    p.tangent = e.d.tangent;
    if (opt_.store_eigenvalues) p.eigenvalues = e.d.eigenvalues;
    p.n_unstable = e.d.n_unstable;
    p.n_imag = e.d.n_imag;
    p.stable = e.d.n_unstable == 0;
    p.type = type;
    p.ds = ds;
    p.newton_iterations = e.newton_iterations;
    return p;
  }

  RunOutput Run(const Eval& start, double h, int step_sign);

  void set_observer(BranchObserver observer) { observer_ = std::move(observer); }

  // The BP test's scale is taken from the next evaluated point.
  void ResetBpScale() { has_bp_scale_ = false; }

 private:
  // The branch escapes to infinity (|x|_inf > escape_limit) at a finite
  // parameter value: the last point becomes a SING point, and the parameter of
  // the vertical asymptote is extrapolated from the last accepted points by a
  // least-squares fit p = c0 + c1 w + c2 w^2 in w = 1/|x|_2 (w -> 0 at the
  // asymptote), reported as values["asymptote"] with the bracket between the
  // last point and it.
  void MarkEscape(RunOutput* out) const {
    const int m = std::min<int>(8, static_cast<int>(out->points.size()));
    BranchPoint& last = out->points.back();
    SpecialPoint sp;
    sp.type = PointType::kSingular;
    sp.test_name = "escape";
    sp.status = SpecialPointStatus::kGuess;
    double asymptote = last.param;
    if (m >= 3) {
      Eigen::MatrixXd a(m, 3);
      Eigen::VectorXd rhs(m);
      for (int i = 0; i < m; ++i) {
        const BranchPoint& q = out->points[out->points.size() - 1 - static_cast<size_t>(i)];
        const double w = 1.0 / q.x.norm();
        a.row(i) << 1.0, w, w * w;
        rhs[i] = q.param;
      }
      asymptote = a.colPivHouseholderQr().solve(rhs)[0];
    }
    last.type = PointType::kSingular;
    sp.point = last;
    sp.index = static_cast<int>(out->points.size()) - 1;
    sp.param_lo = std::min(last.param, asymptote);
    sp.param_hi = std::max(last.param, asymptote);
    sp.s_lo = sp.s_hi = last.s;
    sp.n_unstable_before = sp.n_unstable_after = last.n_unstable;
    sp.values["asymptote"] = asymptote;
    std::ostringstream os;
    os.precision(10);
    os << "the branch escapes to infinity (|x|_inf = " << last.x.lpNorm<Eigen::Infinity>()
       << " > escape_limit) near the parameter value " << asymptote << " (extrapolated)";
    sp.message = os.str();
    out->status = ContinuationStatus::kEscaped;
    out->message = sp.message;
    out->specials.push_back(std::move(sp));
  }

  // Locates the point where p_k reaches `bound` between a and b and polishes
  // it onto the bound. False if that fails.
  bool LocateBound(const Eval& a, const Eval& b, double sigma_b, double bound, Eval* out,
                   double* sigma_out);

  const VectorField& field_;
  VectorXd params_;
  int k_;
  int n_;
  const EquilibriumOptions& opt_;
  ContinuationDiagnostics* diag_;
  BranchObserver observer_;
  std::vector<TestSpec> tests_;
  bool has_hopf_test_ = false;
  bool has_bp_scale_ = false;
  double bp_log_scale_ = 0.0;
  ResidualFn residual_;
  NewtonOptions location_newton_;
  // Workspaces (the engine is single-threaded).
  VectorXd p_work_, x_work_;
  MatrixXd jx_work_, jp_work_, m_work_;
  Eigen::PartialPivLU<MatrixXd> lu_;
  Eigen::EigenSolver<MatrixXd> es_;
};

bool Engine::LocateBound(const Eval& a, const Eval& b, double sigma_b, double bound, Eval* out,
                         double* sigma_out) {
  const int n = n_;
  Location L = Locate(a, b, sigma_b, [n, bound](const Eval& e) { return e.u[n] - bound; });
  if (!L.ok) return false;
  // Polish onto p_k = bound exactly (Newton in x at fixed parameters).
  NewtonOptions no = opt_.newton;
  if (no.x_scale.size() == n_ + 1) no.x_scale = VectorXd(no.x_scale.head(n_));
  if (no.f_scale.size() == n_ + 1) no.f_scale = VectorXd(no.f_scale.head(n_));
  const VectorXd pb = FullParams(bound);
  ResidualFn res = [this, &pb](const VectorXd& x, VectorXd* f, MatrixXd* jac) {
    if (!jac) return field_.F(x, pb, f) == EvalStatus::kOk;
    return field_.Jacobian(x, pb, f, jac, nullptr) == EvalStatus::kOk;
  };
  const NewtonResult r = SolveNewton(res, L.e.d.x, no);
  VectorXd u = L.e.u;
  if (r.converged() && (r.x - L.e.d.x).norm() <= 1e-6 * std::max(1.0, L.e.d.x.norm())) {
    u.head(n_) = r.x;
    u[n_] = bound;
  }
  if (!Evaluate(u, a.d.tangent, out)) return false;
  out->newton_iterations = L.e.newton_iterations;
  *sigma_out = a.d.tangent.dot(u - a.u);
  return true;
}

RunOutput Engine::Run(const Eval& start, double h, int step_sign) {
  RunOutput out;
  out.points.push_back(MakePoint(start, 0, 0.0, 0.0, PointType::kRegular));
  auto notify = [&](const BranchPoint& p) { return !observer_ || observer_(p); };
  bool stopped = false;
  if (!notify(out.points.back())) {
    out.status = ContinuationStatus::kObserverStopped;
    out.message = "observer stopped the run at the start point";
    stopped = true;
  }
  Eval a = start;
  double s_a = 0.0;
  int step = 0;
  int retries = 0;
  h = std::clamp(h, opt_.ds_min, opt_.ds_max);

  // A start on a bound, heading out of [p_min, p_max].
  if (!stopped) {
    const double tp = a.d.tangent[n_];
    if ((a.u[n_] >= opt_.p_max && tp > 0.0) || (a.u[n_] <= opt_.p_min && tp < 0.0)) {
      const bool at_max = a.u[n_] >= opt_.p_max;
      out.status = at_max ? ContinuationStatus::kReachedPMax : ContinuationStatus::kReachedPMin;
      out.message = "the start lies on the parameter bound and the branch leaves it";
      stopped = true;
    }
  }

  while (!stopped) {
    if (step >= opt_.max_steps) {
      out.status = ContinuationStatus::kMaxSteps;
      out.message = "max_steps reached";
      break;
    }
    // ---- predictor / corrector / step checks ----
    std::string reject_reason;
    bool undefined = false;
    const VectorXd& ta = a.d.tangent;
    const VectorXd u_pred = a.u + h * ta;
    const NewtonResult nr = Correct(u_pred, ta, u_pred);
    Eval b;
    if (!nr.converged()) {
      ++diag_->corrector_failures;
      undefined = nr.status == NewtonStatus::kUndefined;
      reject_reason = std::string("corrector failed (") + ToString(nr.status) + ": " + nr.message +
                      ")";
    } else if (nr.x.lpNorm<Eigen::Infinity>() > opt_.divergence_limit) {
      out.status = ContinuationStatus::kDiverged;
      std::ostringstream os;
      os << "|u|_inf = " << nr.x.lpNorm<Eigen::Infinity>() << " exceeds divergence_limit at step "
         << step + 1;
      out.message = os.str();
      break;
    } else if (!Evaluate(nr.x, ta, &b)) {
      ++diag_->corrector_failures;
      undefined = true;
      reject_reason = "vector field undefined at the corrected point";
    } else {
      b.newton_iterations = nr.iterations;
      const double angle = AngleBetween(ta, b.d.tangent);
      const double chord = AngleBetween(b.u - a.u, ta + b.d.tangent);
      if (angle > opt_.max_angle) {
        ++diag_->angle_rejections;
        std::ostringstream os;
        os << "angle between tangents " << angle << " > max_angle " << opt_.max_angle;
        reject_reason = os.str();
      } else if (chord > opt_.max_chord_angle) {
        ++diag_->chord_rejections;
        std::ostringstream os;
        os << "chord deviates from the mean tangent by " << chord << " > max_chord_angle "
           << opt_.max_chord_angle;
        reject_reason = os.str();
      }
    }
    auto reject = [&]() {
      h *= opt_.step_reject;
      if (h < opt_.ds_min) {
        out.status = undefined ? ContinuationStatus::kUndefined : ContinuationStatus::kStepTooSmall;
        std::ostringstream os;
        os << "step below ds_min = " << opt_.ds_min << " at p = " << a.u[n_] << " after step "
           << step << ": " << reject_reason;
        out.message = os.str();
        return true;
      }
      return false;
    };
    if (!reject_reason.empty()) {
      if (reject()) break;
      continue;
    }

    // ---- bounds ----
    double sigma_b = h;
    bool at_bound = false;
    ContinuationStatus bound_status = ContinuationStatus::kReachedPMax;
    if (b.u[n_] > opt_.p_max || b.u[n_] < opt_.p_min) {
      const bool hi_side = b.u[n_] > opt_.p_max;
      const double bound = hi_side ? opt_.p_max : opt_.p_min;
      Eval eb;
      double sb = 0.0;
      if (!LocateBound(a, b, sigma_b, bound, &eb, &sb)) {
        ++diag_->corrector_failures;
        reject_reason = "locating the parameter bound failed";
        if (reject()) break;
        continue;
      }
      b = std::move(eb);
      sigma_b = sb;
      at_bound = true;
      bound_status = hi_side ? ContinuationStatus::kReachedPMax : ContinuationStatus::kReachedPMin;
    }

    // ---- sign changes and the stability cross-check ----
    std::vector<int> changed;
    bool lp_changed = false, bp_changed = false, any_crossing = false;
    int crossings = 0, parity = 0;
    for (std::size_t i = 0; i < tests_.size(); ++i) {
      const double ta_i = a.tau[i], tb_i = b.tau[i];
      if (!std::isfinite(ta_i) || !std::isfinite(tb_i) || Sign(ta_i) == Sign(tb_i)) continue;
      changed.push_back(static_cast<int>(i));
      if (tests_[i].kind == TestSpec::Kind::kFold) lp_changed = true;
      else if (tests_[i].kind == TestSpec::Kind::kBranchPoint) bp_changed = true;
      else if (tests_[i].crossings < 0) any_crossing = true;
      else {
        crossings += tests_[i].crossings;
        parity += tests_[i].crossings;
      }
    }
    // sign(det J_x) = sign(tau_BP) sign(tau_LP): a real eigenvalue crosses iff
    // exactly one of them changes sign (both: the pitchfork seen along its
    // parabola, where the eigenvalue touches zero; 0 or 2 may cross).
    if (opt_.detect_fold && opt_.detect_bp) {
      crossings += (lp_changed ? 1 : 0) + (bp_changed ? 1 : 0);
      parity += (lp_changed != bp_changed) ? 1 : 0;
    } else {
      crossings += (lp_changed ? 1 : 0) + (bp_changed ? 1 : 0);
      any_crossing = any_crossing || lp_changed || bp_changed;  // parity unknown
    }
    // A fold and a branch point in one step: retry with smaller steps to
    // separate them; if they stay together it is one branch point (the
    // pitchfork seen along its parabola), located by the BP test only.
    const bool lp_bp_together = lp_changed && bp_changed;
    if (lp_bp_together && retries < opt_.max_unexplained_retries &&
        h * opt_.step_reject >= opt_.ds_min) {
      ++retries;
      ++diag_->merge_retries;
      h *= opt_.step_reject;
      continue;
    }
    const int dn = b.d.n_unstable - a.d.n_unstable;
    const bool explained =
        any_crossing || (std::abs(dn) <= crossings && (std::abs(dn) - parity) % 2 == 0);
    const int dn_imag = b.d.n_imag - a.d.n_imag;
    const bool pair_only = dn != 0 && dn_imag == dn && !has_hopf_test_;
    if (!explained && !pair_only && retries < opt_.max_unexplained_retries &&
        h * opt_.step_reject >= opt_.ds_min) {
      ++retries;
      ++diag_->unexplained_retries;
      h *= opt_.step_reject;
      continue;
    }

    // ---- location ----
    std::vector<Event> events;
    bool jump = false;
    for (int i : changed) {
      if (lp_bp_together && tests_[i].kind == TestSpec::Kind::kFold) continue;
      Event ev;
      ev.test = i;
      ev.type = tests_[i].type;
      ev.loc = Locate(a, b, sigma_b, [i](const Eval& e) { return e.tau[i]; });
      if (ev.loc.jump) {
        jump = true;
        break;
      }
      events.push_back(std::move(ev));
    }
    if (jump) {
      ++diag_->jump_rejections;
      reject_reason = "the corrector switched branches inside the step";
      if (reject()) break;
      continue;
    }
    std::sort(events.begin(), events.end(),
              [](const Event& x, const Event& y) { return x.loc.sigma < y.loc.sigma; });
    // n_unstable between successive events (a corrector solve at midpoints).
    std::vector<int> n_between(events.size() + 1);
    n_between.front() = a.d.n_unstable;
    n_between.back() = b.d.n_unstable;
    for (std::size_t i = 0; i + 1 < events.size(); ++i) {
      const double sm = 0.5 * (events[i].loc.sigma + events[i + 1].loc.sigma);
      Eval em;
      const VectorXd guess = 0.5 * (events[i].loc.e.u + events[i + 1].loc.e.u);
      n_between[i + 1] =
          CorrectAt(a, sm, guess, &em) ? em.d.n_unstable : events[i + 1].loc.e.d.n_unstable;
    }

    // ---- accept ----
    ++step;
    ++diag_->steps;
    retries = 0;
    diag_->ds_min_used = diag_->steps == 1 ? sigma_b : std::min(diag_->ds_min_used, sigma_b);
    diag_->ds_max_used = std::max(diag_->ds_max_used, sigma_b);
    const int signed_step = step_sign * step;
    const double s_b = s_a + sigma_b;
    if (!explained) {
      UnexplainedStabilityChange u;
      u.s_lo = step_sign > 0 ? s_a : -s_b;
      u.s_hi = step_sign > 0 ? s_b : -s_a;
      u.param_lo = std::min(a.u[n_], b.u[n_]);
      u.param_hi = std::max(a.u[n_], b.u[n_]);
      u.n_unstable_before = a.d.n_unstable;
      u.n_unstable_after = b.d.n_unstable;
      std::ostringstream os;
      os << "stability change not explained: n_unstable " << a.d.n_unstable << " -> "
         << b.d.n_unstable << " for p in [" << u.param_lo << ", " << u.param_hi << "]";
      if (pair_only)
        os << "; a complex pair crossed the imaginary axis (a Hopf point? no HB test function "
              "was given)";
      else
        os << "; no test function changed sign accordingly (a missed pair of special points, "
              "a degenerate crossing, or a branch jump)";
      u.message = os.str();
      diag_->unexplained.push_back(std::move(u));
    }
    bool b_is_special = false;
    PointType b_type = PointType::kRegular;
    for (std::size_t i = 0; i < events.size() && !stopped; ++i) {
      Event& ev = events[i];
      const TestSpec& spec = tests_[ev.test];
      SpecialPoint sp;
      sp.type = ev.type;
      sp.test_name = spec.name;
      sp.status = ev.loc.status;
      if (sp.status == SpecialPointStatus::kGuess) sp.message = ev.loc.message;
      sp.point = MakePoint(ev.loc.e, signed_step, s_a + ev.loc.sigma, sigma_b, ev.type);
      sp.param_lo = ev.loc.p_lo;
      sp.param_hi = ev.loc.p_hi;
      sp.s_lo = s_a + ev.loc.lo;
      sp.s_hi = s_a + ev.loc.hi;
      sp.test_value = ev.loc.value;
      sp.n_unstable_before = n_between[i];
      sp.n_unstable_after = n_between[i + 1];
      sp.delta_unstable = sp.n_unstable_after - sp.n_unstable_before;
      sp.location_iterations = ev.loc.iterations;
      if (ev.type == PointType::kBranchPoint) sp.null_vectors = BpNullVectors(ev.loc.e);
      if (spec.external && spec.external->refine && !spec.external->refine(ev.loc.e.d, &sp)) {
        ++diag_->rejected_special_points;
        continue;
      }
      sp.point.type = sp.type;
      const double tol_here = 10.0 * opt_.location_tol * std::max(1.0, a.u.lpNorm<Eigen::Infinity>());
      if (ev.loc.sigma >= sigma_b - tol_here) {
        // The zero is the step's end point itself.
        b_is_special = true;
        b_type = sp.type;
        sp.index = static_cast<int>(out.points.size());
        out.specials.push_back(std::move(sp));
        continue;
      }
      if (ev.loc.sigma <= tol_here && out.points.back().type == PointType::kRegular) {
        out.points.back().type = sp.type;
        sp.index = static_cast<int>(out.points.size()) - 1;
        out.specials.push_back(std::move(sp));
        continue;
      }
      sp.index = static_cast<int>(out.points.size());
      out.points.push_back(sp.point);
      out.specials.push_back(std::move(sp));
      if (!notify(out.points.back())) {
        out.status = ContinuationStatus::kObserverStopped;
        out.message = "observer stopped the run";
        stopped = true;
      }
    }
    if (stopped) {
      // Drop a b-coincident special point that will not be added.
      if (b_is_special && !out.specials.empty() &&
          out.specials.back().index == static_cast<int>(out.points.size()))
        out.specials.pop_back();
      break;
    }
    out.points.push_back(MakePoint(b, signed_step, s_b, sigma_b,
                                   b_is_special ? b_type : PointType::kRegular));
    if (!notify(out.points.back())) {
      out.status = ContinuationStatus::kObserverStopped;
      out.message = "observer stopped the run";
      break;
    }
    if (at_bound) {
      out.status = bound_status;
      out.message = bound_status == ContinuationStatus::kReachedPMax ? "reached p_max"
                                                                      : "reached p_min";
      break;
    }
    if (b.u.head(n_).lpNorm<Eigen::Infinity>() > opt_.escape_limit) {
      MarkEscape(&out);
      break;
    }

    // ---- step adaptation ----
    const double angle = AngleBetween(ta, b.d.tangent);
    double factor = 1.0;
    if (nr.iterations < opt_.target_iterations && angle <= 0.5 * opt_.max_angle)
      factor = opt_.step_grow;
    else if (nr.iterations > opt_.target_iterations)
      factor = opt_.step_shrink;
    h = std::clamp(h * factor, opt_.ds_min, opt_.ds_max);
    a = std::move(b);
    s_a = s_b;
  }
  return out;
}

[[noreturn]] void ThrowSize(const char* what, Eigen::Index got, Eigen::Index want) {
  std::ostringstream os;
  os << what << " has size " << got << ", expected " << want;
  throw std::invalid_argument(os.str());
}

int ResolveParamIndex(const VectorField& field, const EquilibriumOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) throw std::invalid_argument(error);
  int k = options.param_index;
  if (k == -1) {
    k = field.ParamIndex(options.param_name);
    if (k < 0)
      throw std::invalid_argument("EquilibriumOptions.param_name: unknown parameter '" +
                                  options.param_name + "'");
  }
  if (k >= field.num_params()) {
    std::ostringstream os;
    os << "EquilibriumOptions.param_index " << k << " out of range (the field has "
       << field.num_params() << " parameters)";
    throw std::invalid_argument(os.str());
  }
  const int n = field.dim();
  const auto xs = options.newton.x_scale.size(), fs = options.newton.f_scale.size();
  if (xs != 0 && xs != n + 1) ThrowSize("EquilibriumOptions.newton.x_scale", xs, n + 1);
  if (fs != 0 && fs != n && fs != n + 1) ThrowSize("EquilibriumOptions.newton.f_scale", fs, n);
  return k;
}

void CheckStart(const VectorField& field, const VectorXd& x0, const VectorXd& params, int k,
                const EquilibriumOptions& options) {
  if (x0.size() != field.dim()) ThrowSize("x0", x0.size(), field.dim());
  if (params.size() != field.num_params()) ThrowSize("params", params.size(), field.num_params());
  if (!x0.allFinite()) throw std::invalid_argument("x0 is not finite");
  if (!params.allFinite()) throw std::invalid_argument("params is not finite");
  if (params[k] < options.p_min || params[k] > options.p_max) {
    std::ostringstream os;
    os << "params[" << k << "] = " << params[k] << " is outside [p_min, p_max] = ["
       << options.p_min << ", " << options.p_max << "]";
    throw std::invalid_argument(os.str());
  }
}

// Newton at fixed parameters from x0. False (with a message) if it fails.
bool CorrectStart(const VectorField& field, const VectorXd& x0, const VectorXd& params,
                  const EquilibriumOptions& options, VectorXd* x, int* iterations,
                  std::string* message) {
  const int n = field.dim();
  NewtonOptions no = options.newton;
  if (no.x_scale.size() == n + 1) no.x_scale = VectorXd(no.x_scale.head(n));
  if (no.f_scale.size() == n + 1) no.f_scale = VectorXd(no.f_scale.head(n));
  ResidualFn res = [&field, &params](const VectorXd& xv, VectorXd* f, MatrixXd* jac) {
    if (!jac) return field.F(xv, params, f) == EvalStatus::kOk;
    return field.Jacobian(xv, params, f, jac, nullptr) == EvalStatus::kOk;
  };
  const NewtonResult r = SolveNewton(res, x0, no);
  *iterations = r.iterations;
  if (!r.converged()) {
    *message = std::string("Newton at the start point failed (") + ToString(r.status) + ": " +
               r.message + ")";
    return false;
  }
  *x = r.x;
  return true;
}

double Direction(double ds) { return ds < 0.0 ? -1.0 : 1.0; }

// The unit null vector of [J_x J_p] at u, oriented with sign(p-component) =
// dir (or, at a fold start, a positive largest component times dir).
VectorXd InitialTangent(const MatrixXd& jx, const VectorXd& jp, double dir) {
  const Eigen::Index n = jx.rows();
  MatrixXd j(n, n + 1);
  j.leftCols(n) = jx;
  j.col(n) = jp;
  Eigen::JacobiSVD<MatrixXd> svd(j, Eigen::ComputeFullV);
  VectorXd t = svd.matrixV().col(n);
  Eigen::Index imax = 0;
  t.cwiseAbs().maxCoeff(&imax);
  const double key = std::abs(t[n]) > 1e-10 ? t[n] : t[imax];
  if (key * dir < 0.0) t = -t;
  return t.normalized();
}

// Appends EP markers to the first (if label_start) and last points.
void LabelEnds(RunOutput* run, bool label_start) {
  auto mark = [&](int index, bool front) {
    BranchPoint& p = run->points[index];
    if (p.type != PointType::kRegular) return;
    p.type = PointType::kEndPoint;
    SpecialPoint sp;
    sp.type = PointType::kEndPoint;
    sp.test_name = "end_point";
    sp.status = SpecialPointStatus::kConverged;
    sp.point = p;
    sp.index = index;
    sp.param_lo = sp.param_hi = p.param;
    sp.s_lo = sp.s_hi = p.s;
    sp.n_unstable_before = sp.n_unstable_after = p.n_unstable;
    if (front)
      run->specials.insert(run->specials.begin(), std::move(sp));
    else
      run->specials.push_back(std::move(sp));
  };
  if (label_start) mark(0, true);
  if (run->points.size() > 1) mark(static_cast<int>(run->points.size()) - 1, false);
}

Branch MakeBranch(const VectorField& field, int k) {
  Branch b;
  b.param_index = k;
  b.state_names = field.states();
  b.param_names = field.params();
  return b;
}

}  // namespace

bool EquilibriumOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& msg) {
    if (error) *error = "EquilibriumOptions." + msg;
    return false;
  };
  auto finite = [](double v) { return std::isfinite(v); };
  if (param_index < -1) return fail("param_index must be >= 0 (or -1: use param_name)");
  if (param_index == -1 && param_name.empty())
    return fail("param_name must be set when param_index is -1");
  if (!(ds_min > 0.0) || !finite(ds_min)) return fail("ds_min must be finite and > 0");
  if (!(ds_max >= ds_min) || !finite(ds_max)) return fail("ds_max must be finite and >= ds_min");
  if (!finite(ds) || std::abs(ds) < ds_min || std::abs(ds) > ds_max)
    return fail("ds must be finite with ds_min <= |ds| <= ds_max");
  if (std::isnan(p_min) || std::isnan(p_max) || !(p_min < p_max))
    return fail("p_min must be < p_max (neither NaN)");
  if (max_steps < 0) return fail("max_steps must be >= 0");
  std::string sub;
  if (!newton.IsValid(&sub)) return fail("newton: " + sub);
  if (!linear.IsValid(&sub)) return fail("linear: " + sub);
  if (!(max_angle > 0.0 && max_angle <= std::numbers::pi))
    return fail("max_angle must be in (0, pi]");
  if (!(max_chord_angle > 0.0 && max_chord_angle <= std::numbers::pi))
    return fail("max_chord_angle must be in (0, pi]");
  if (target_iterations < 1) return fail("target_iterations must be >= 1");
  if (!(step_grow >= 1.0) || !finite(step_grow)) return fail("step_grow must be finite and >= 1");
  if (!(step_shrink > 0.0 && step_shrink <= 1.0)) return fail("step_shrink must be in (0, 1]");
  if (!(step_reject > 0.0 && step_reject < 1.0)) return fail("step_reject must be in (0, 1)");
  if (!(tol_stability >= 0.0) || !finite(tol_stability))
    return fail("tol_stability must be finite and >= 0");
  if (!(location_tol > 0.0) || !finite(location_tol))
    return fail("location_tol must be finite and > 0");
  if (!(location_test_tol >= 0.0) || !finite(location_test_tol))
    return fail("location_test_tol must be finite and >= 0");
  if (max_bisection_steps < 1) return fail("max_bisection_steps must be >= 1");
  if (max_unexplained_retries < 0) return fail("max_unexplained_retries must be >= 0");
  if (!(divergence_limit > 0.0)) return fail("divergence_limit must be > 0");
  if (!(escape_limit > 0.0)) return fail("escape_limit must be > 0");
  return true;
}

const char* ToString(ContinuationStatus status) {
  switch (status) {
    case ContinuationStatus::kReachedPMin:
      return "reached_p_min";
    case ContinuationStatus::kReachedPMax:
      return "reached_p_max";
    case ContinuationStatus::kMaxSteps:
      return "max_steps";
    case ContinuationStatus::kStepTooSmall:
      return "step_too_small";
    case ContinuationStatus::kUndefined:
      return "undefined";
    case ContinuationStatus::kObserverStopped:
      return "observer_stopped";
    case ContinuationStatus::kDiverged:
      return "diverged";
    case ContinuationStatus::kEscaped:
      return "escaped";
    case ContinuationStatus::kStartFailed:
      return "start_failed";
    case ContinuationStatus::kBranchSwitchFailed:
      return "branch_switch_failed";
    case ContinuationStatus::kRejoined:
      return "rejoined";
  }
  return "unknown";
}


namespace {

void Finish(EquilibriumResult* res, Clock::time_point t0) {
  res->diagnostics.wall_time = std::chrono::duration<double>(Clock::now() - t0).count();
}

// The backward run (reversed, start excluded) followed by the forward run.
void Merge(RunOutput fwd, RunOutput bwd, Branch* branch) {
  const int nb = static_cast<int>(bwd.points.size());
  branch->points.clear();
  branch->special_points.clear();
  branch->points.reserve(nb - 1 + fwd.points.size());
  for (int i = nb - 1; i >= 1; --i) {
    BranchPoint p = std::move(bwd.points[i]);
    p.s = -p.s;
    p.tangent = -p.tangent;
    branch->points.push_back(std::move(p));
  }
  const int offset = nb - 1;
  for (BranchPoint& p : fwd.points) branch->points.push_back(std::move(p));
  if (nb == 1 || fwd.points.size() == 1) {
    // The start is an end of the merged branch.
    BranchPoint& p = branch->points[offset];
    if (p.type == PointType::kRegular) {
      p.type = PointType::kEndPoint;
      SpecialPoint sp;
      sp.type = PointType::kEndPoint;
      sp.test_name = "end_point";
      sp.point = p;
      sp.index = offset;
      sp.param_lo = sp.param_hi = p.param;
      sp.s_lo = sp.s_hi = p.s;
      sp.n_unstable_before = sp.n_unstable_after = p.n_unstable;
      if (nb == 1)
        fwd.specials.insert(fwd.specials.begin(), std::move(sp));
      else
        fwd.specials.push_back(std::move(sp));
    }
  }
  for (auto it = bwd.specials.rbegin(); it != bwd.specials.rend(); ++it) {
    SpecialPoint sp = std::move(*it);
    sp.index = nb - 1 - sp.index;
    sp.point.s = -sp.point.s;
    sp.point.tangent = -sp.point.tangent;
    const double s_lo = -sp.s_hi, s_hi = -sp.s_lo;
    sp.s_lo = s_lo;
    sp.s_hi = s_hi;
    std::swap(sp.n_unstable_before, sp.n_unstable_after);
    sp.delta_unstable = -sp.delta_unstable;
    if (sp.null_vectors.cols() == 2) sp.null_vectors.col(0) *= -1.0;
    branch->special_points.push_back(std::move(sp));
  }
  for (SpecialPoint& sp : fwd.specials) {
    sp.index += offset;
    branch->special_points.push_back(std::move(sp));
  }
}

EquilibriumResult Continue(const VectorField& field, const VectorXd& x0, const VectorXd& params,
                           const EquilibriumOptions& options, const ContinuationHooks& hooks,
                           bool both_ways) {
  const auto t0 = Clock::now();
  const int k = ResolveParamIndex(field, options);
  CheckStart(field, x0, params, k, options);
  const int n = field.dim();
  EquilibriumResult res;
  res.branch = MakeBranch(field, k);
  res.has_backward = both_ways;
  auto fail = [&](const std::string& message) {
    res.status = ContinuationStatus::kStartFailed;
    res.message = message;
    if (both_ways) {
      res.backward_status = res.status;
      res.backward_message = message;
    }
    Finish(&res, t0);
    return res;
  };
  VectorXd x;
  int iterations = 0;
  std::string message;
  if (!CorrectStart(field, x0, params, options, &x, &iterations, &message)) return fail(message);
  res.diagnostics.newton_iterations += iterations;

  Engine engine(field, params, k, options, hooks, &res.diagnostics);
  VectorXd u(n + 1);
  u << x, params[k];
  VectorXd f;
  MatrixXd jx, jp;
  if (field.Jacobian(x, params, &f, &jx, &jp) != EvalStatus::kOk)
    return fail("vector field undefined at the start point");
  const VectorXd t0v = InitialTangent(jx, jp.col(k), Direction(options.ds));
  Eval start;
  if (!engine.Evaluate(u, t0v, &start)) return fail("vector field undefined at the start point");
  start.newton_iterations = iterations;
  const double h = std::abs(options.ds);
  RunOutput fwd = engine.Run(start, h, 1);
  res.status = fwd.status;
  res.message = fwd.message;
  if (!both_ways || fwd.status == ContinuationStatus::kObserverStopped) {
    LabelEnds(&fwd, true);
    res.branch.points = std::move(fwd.points);
    res.branch.special_points = std::move(fwd.specials);
    if (both_ways) {
      res.backward_status = ContinuationStatus::kObserverStopped;
      res.backward_message = "not run: the observer stopped the forward run";
    }
    Finish(&res, t0);
    return res;
  }
  Eval back;
  if (!engine.Evaluate(u, -t0v, &back)) return fail("vector field undefined at the start point");
  back.newton_iterations = iterations;
  // The observer has seen the start already.
  if (hooks.observer) {
    auto first = std::make_shared<bool>(true);
    engine.set_observer([first, &hooks](const BranchPoint& p) {
      if (*first) {
        *first = false;
        return true;
      }
      return hooks.observer(p);
    });
  }
  RunOutput bwd = engine.Run(back, h, -1);
  res.backward_status = bwd.status;
  res.backward_message = bwd.message;
  LabelEnds(&fwd, false);
  LabelEnds(&bwd, false);
  Merge(std::move(fwd), std::move(bwd), &res.branch);
  Finish(&res, t0);
  return res;
}

}  // namespace

EquilibriumResult ContinueEquilibria(const VectorField& field, const VectorXd& x0,
                                     const VectorXd& params, const EquilibriumOptions& options,
                                     const ContinuationHooks& hooks) {
  return Continue(field, x0, params, options, hooks, false);
}

EquilibriumResult ContinueEquilibriaBothWays(const VectorField& field, const VectorXd& x0,
                                             const VectorXd& params,
                                             const EquilibriumOptions& options,
                                             const ContinuationHooks& hooks) {
  return Continue(field, x0, params, options, hooks, true);
}

EquilibriumResult SwitchBranchAtBp(const VectorField& field, const SpecialPoint& bp,
                                   const EquilibriumOptions& options,
                                   const ContinuationHooks& hooks) {
  const auto t0 = Clock::now();
  const int k = ResolveParamIndex(field, options);
  if (bp.type != PointType::kBranchPoint)
    throw std::invalid_argument(std::string("SwitchBranchAtBp: bp.type is ") + ToString(bp.type) +
                                ", expected BP");
  const int n = field.dim();
  if (bp.point.x.size() != n) ThrowSize("SwitchBranchAtBp: bp.point.x", bp.point.x.size(), n);
  if (bp.point.params.size() != field.num_params())
    ThrowSize("SwitchBranchAtBp: bp.point.params", bp.point.params.size(), field.num_params());
  if (!bp.point.x.allFinite() || !bp.point.params.allFinite())
    throw std::invalid_argument("SwitchBranchAtBp: bp.point is not finite");
  EquilibriumResult res;
  res.branch = MakeBranch(field, k);
  auto fail = [&](const std::string& message) {
    res.status = ContinuationStatus::kBranchSwitchFailed;
    res.message = message;
    Finish(&res, t0);
    return res;
  };
  Engine engine(field, bp.point.params, k, options, hooks, &res.diagnostics);
  VectorXd u_bp(n + 1);
  u_bp << bp.point.x, bp.point.params[k];
  VectorXd border = bp.point.tangent;
  if (border.size() != n + 1 || !border.allFinite() || border.norm() == 0.0) {
    VectorXd f;
    MatrixXd jx, jp;
    if (field.Jacobian(bp.point.x, bp.point.params, &f, &jx, &jp) != EvalStatus::kOk)
      return fail("vector field undefined at the branch point");
    border = InitialTangent(jx, jp.col(k), 1.0);
  }
  Eval ebp;
  if (!engine.Evaluate(u_bp, border, &ebp)) return fail("vector field undefined at the branch point");
  const MatrixXd nv = (bp.null_vectors.rows() == n + 1 && bp.null_vectors.cols() == 2)
                          ? bp.null_vectors
                          : engine.BpNullVectors(ebp);
  const double h = std::abs(options.ds);
  const VectorXd t2 = Direction(options.ds) * nv.col(1);
  const VectorXd u_pred = u_bp + h * t2;
  const NewtonResult nr = engine.Correct(u_pred, t2, u_pred);
  if (!nr.converged())
    return fail(std::string("corrector from the branch point failed (") + ToString(nr.status) +
                ": " + nr.message + ")");
  const VectorXd chord = nr.x - u_bp;
  const double dist = chord.norm();
  if (dist > 10.0 * h || std::abs(chord.dot(nv.col(0))) > 0.999 * dist) {
    std::ostringstream os;
    os << "the corrector from the branch point landed at distance " << dist << " (step " << h
       << ") along the incoming branch, not on a second branch";
    return fail(os.str());
  }
  engine.ResetBpScale();
  Eval e1;
  if (!engine.Evaluate(nr.x, chord / dist, &e1))
    return fail("vector field undefined at the first point of the new branch");
  e1.newton_iterations = nr.iterations;

  BranchPoint pb = bp.point;
  pb.step = 0;
  pb.s = 0.0;
  pb.type = PointType::kBranchPoint;
  pb.tangent = chord / dist;
  if (hooks.observer && !hooks.observer(pb)) {
    res.status = ContinuationStatus::kObserverStopped;
    res.message = "observer stopped the run at the branch point";
    res.branch.points.push_back(pb);
    SpecialPoint sp = bp;
    sp.point = pb;
    sp.index = 0;
    res.branch.special_points.push_back(std::move(sp));
    Finish(&res, t0);
    return res;
  }
  RunOutput run = engine.Run(e1, h, 1);
  LabelEnds(&run, false);
  res.status = run.status;
  res.message = run.message;
  res.branch.points.reserve(run.points.size() + 1);
  res.branch.points.push_back(pb);
  for (BranchPoint& p : run.points) {
    p.step += 1;
    p.s += dist;
    res.branch.points.push_back(std::move(p));
  }
  SpecialPoint sp0 = bp;  // keeps its location data (brackets in p, stability change)
  sp0.point = pb;
  sp0.index = 0;
  sp0.s_lo = sp0.s_hi = 0.0;
  res.branch.special_points.push_back(std::move(sp0));
  for (SpecialPoint& sp : run.specials) {
    sp.index += 1;
    sp.point.step += 1;
    sp.point.s += dist;
    sp.s_lo += dist;
    sp.s_hi += dist;
    res.branch.special_points.push_back(std::move(sp));
  }
  Finish(&res, t0);
  return res;
}

}  // namespace vbif
