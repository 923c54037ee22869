#include "vbif/continuation/hopf_curve.h"

#include "codim2_internal.h"
#include "hopf_internal.h"
#include "vbif/continuation/fold_curve.h"
#include "vbif/core/eigen_instances.h"

#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace vbif {
namespace {

using internal::AdjointEigenvector;
using internal::CanonicalPhase;

using Eigen::MatrixXcd;
using Eigen::MatrixXd;
using Eigen::VectorXcd;
using Eigen::VectorXd;
using Complex = std::complex<double>;

[[noreturn]] void Invalid(const std::string& what) { throw std::invalid_argument(what); }

// The Hopf system of the header comment with its Jacobian, on
// u = (x, q_r, q_i, omega, p_a, p_b).
class HopfCurveSystem {
 public:
  HopfCurveSystem(const VectorField& vf, const VectorXd& params, int pa, int pb,
                  const MultilinearOptions& differences)
      : vf_(vf), params_(params), pa_(pa), pb_(pb), diff_(vf, differences), n_(vf.dim()) {}

  int n() const { return n_; }
  int unknowns() const { return 3 * n_ + 3; }
  int equations() const { return 3 * n_ + 2; }
  const VectorXd& c() const { return c_; }
  void set_c(const VectorXd& c) { c_ = c; }

  VectorXd Params(const VectorXd& u) const {
    VectorXd p = params_;
    p[pa_] = u[3 * n_ + 1];
    p[pb_] = u[3 * n_ + 2];
    return p;
  }

  bool Residual(const VectorXd& u, VectorXd* g, MatrixXd* jac) const {
    const int n = n_;
    const VectorXd x = u.head(n), qr = u.segment(n, n), qi = u.segment(2 * n, n);
    const double om = u[3 * n];
    const VectorXd p = Params(u);
    VectorXd f;
    MatrixXd jx, jp;
    if (vf_.Jacobian(x, p, &f, &jx, &jp) != EvalStatus::kOk) return false;
    g->resize(3 * n + 2);
    g->segment(0, n) = f;
    g->segment(n, n) = jx * qr + om * qi;
    g->segment(2 * n, n) = jx * qi - om * qr;
    (*g)[3 * n] = c_.dot(qr) - 1.0;
    (*g)[3 * n + 1] = c_.dot(qi);
    if (!g->allFinite()) return false;
    if (!jac) return true;
    MatrixXd hr, hi, hpr, hpi;
    if (!diff_.Directional(x, p, qr, &hr, &hpr) || !diff_.Directional(x, p, qi, &hi, &hpi))
      return false;
    const MatrixXd eye = MatrixXd::Identity(n, n);
    jac->setZero(3 * n + 2, 3 * n + 3);
    const int io = 3 * n, ia = 3 * n + 1, ib = 3 * n + 2;
    jac->block(0, 0, n, n) = jx;
    jac->col(ia).head(n) = jp.col(pa_);
    jac->col(ib).head(n) = jp.col(pb_);
    jac->block(n, 0, n, n) = hr;
    jac->block(n, n, n, n) = jx;
    jac->block(n, 2 * n, n, n) = om * eye;
    jac->col(io).segment(n, n) = qi;
    jac->col(ia).segment(n, n) = hpr.col(pa_);
    jac->col(ib).segment(n, n) = hpr.col(pb_);
    jac->block(2 * n, 0, n, n) = hi;
    jac->block(2 * n, n, n, n) = -om * eye;
    jac->block(2 * n, 2 * n, n, n) = jx;
    jac->col(io).segment(2 * n, n) = -qr;
    jac->col(ia).segment(2 * n, n) = hpi.col(pa_);
    jac->col(ib).segment(2 * n, n) = hpi.col(pb_);
    jac->block(3 * n, n, 1, n) = c_.transpose();
    jac->block(3 * n + 1, 2 * n, 1, n) = c_.transpose();
    return jac->allFinite();
  }

 private:
  const VectorField& vf_;
  VectorXd params_;
  int pa_, pb_;
  internal::JacobianDifferences diff_;  // d(J v)/dx, d(J v)/dp along v = q_r, q_i
  int n_;
  VectorXd c_;
};

// Renews c from the point's eigenvector and rescales that eigenvector in u.
void Renormalise(HopfCurveSystem* sys, VectorXd* u) {
  const int n = sys->n();
  VectorXcd q(n);
  q.real() = u->segment(n, n);
  q.imag() = u->segment(2 * n, n);
  q = CanonicalPhase(q / q.norm());
  sys->set_c(q.real() / q.real().squaredNorm());
  u->segment(n, n) = q.real();
  u->segment(2 * n, n) = q.imag();
}

using internal::Tangent;

HopfCurvePoint MakePoint(const VectorField& vf, const HopfCurveSystem& sys, const VectorXd& u,
                         int pa, int pb, double arclength, const LyapunovOptions& lyap,
                         bool richardson) {
  const int n = sys.n();
  HopfCurvePoint pt;
  pt.x = u.head(n);
  pt.params = sys.Params(u);
  pt.pa = pt.params[pa];
  pt.pb = pt.params[pb];
  pt.omega = u[3 * n];
  pt.arclength = arclength;
  VectorXcd q(n);
  q.real() = u.segment(n, n);
  q.imag() = u.segment(2 * n, n);
  double om = pt.omega;
  if (om < 0.0) {  // the conjugate solution
    om = -om;
    q = q.conjugate().eval();
  }
  pt.q = q;
  MatrixXd j;
  VectorXcd p;
  if (om > 0.0 && vf.Jacobian(pt.x, pt.params, nullptr, &j) == EvalStatus::kOk &&
      AdjointEigenvector(j, om, q / q.norm(), &p)) {
    if (richardson) {
      // l1 with second-difference steps h and 2 h: the O(h^2) truncation
      // cancels in (4 l1(h) - l1(2h)) / 3, leaving O(h^4 + eps / h^2).
      LyapunovOptions lo = lyap;
      lo.estimate_error = false;
      const double h = lyap.differences.c_step > 0.0
                           ? lyap.differences.c_step
                           : std::pow(std::numeric_limits<double>::epsilon(), 1.0 / 6.0);
      lo.differences.c_step = h;
      const LyapunovResult l_h = FirstLyapunovCoefficient(vf, pt.x, pt.params, om, q, p, lo);
      lo.differences.c_step = 2.0 * h;
      const LyapunovResult l_2h = FirstLyapunovCoefficient(vf, pt.x, pt.params, om, q, p, lo);
      if (l_h.status == LyapunovStatus::kOk && l_2h.status == LyapunovStatus::kOk) {
        pt.l1 = (4.0 * l_h.l1 - l_2h.l1) / 3.0;
        pt.l1_ok = true;
      }
    } else {
      const LyapunovResult l = FirstLyapunovCoefficient(vf, pt.x, pt.params, om, q, p, lyap);
      if (l.status == LyapunovStatus::kOk) {
        pt.l1 = l.l1;
        pt.l1_ok = true;
      }
    }
  }
  return pt;
}

}  // namespace

bool HopfCurveOptions::IsValid(std::string* error) const {
  const auto fail = [&](const char* what) {
    if (error) *error = what;
    return false;
  };
  if (!Codim2CurveOptions::IsValid(error)) return false;
  if (!(gh_l1_tol >= 0.0) || !std::isfinite(gh_l1_tol)) return fail("gh_l1_tol must be >= 0");
  if (!(gh_bracket_tol > 0.0) || !std::isfinite(gh_bracket_tol))
    return fail("gh_bracket_tol must be > 0");
  if (gh_max_iterations < 1) return fail("gh_max_iterations must be >= 1");
  if (!(bt_lookahead > 0.0) || !std::isfinite(bt_lookahead))
    return fail("bt_lookahead must be finite and > 0");
  if (!(bt_reach_factor > 0.0) || !std::isfinite(bt_reach_factor))
    return fail("bt_reach_factor must be finite and > 0");
  return internal::NestedValid(lyapunov, "lyapunov", error);
}

const char* ToString(HopfCurveStatus status) {
  switch (status) {
    case HopfCurveStatus::kBoundReached: return "bound_reached";
    case HopfCurveStatus::kMaxSteps: return "max_steps";
    case HopfCurveStatus::kStepTooSmall: return "step_too_small";
    case HopfCurveStatus::kStartFailed: return "start_failed";
    case HopfCurveStatus::kBogdanovTakens: return "bogdanov_takens";
  }
  return "unknown";
}

const char* ToString(HopfCurveSpecialType type) {
  switch (type) {
    case HopfCurveSpecialType::kGeneralizedHopf: return "GH";
    case HopfCurveSpecialType::kBogdanovTakens: return "BT";
    case HopfCurveSpecialType::kEndPoint: return "EP";
  }
  return "unknown";
}

HopfCurveResult ContinueHopfCurve(const VectorField& vf, const HopfResult& start, int param_a,
                                  int param_b, const HopfCurveOptions& options) {
  const int n = vf.dim();
  if (n < 2) Invalid("vf: a Hopf curve needs dimension >= 2");
  internal::CheckParameterPair(vf, param_a, param_b);
  {
    std::string err;
    if (!options.IsValid(&err)) Invalid("HopfCurveOptions." + err);
  }
  if (start.x.size() != n || start.params.size() != vf.num_params() ||
      start.eigenvector.size() != n || !start.x.allFinite() || !start.params.allFinite())
    Invalid("start: mis-sized or non-finite x, params or eigenvector");
  if (options.differences.x_scale.size() != 0 && options.differences.x_scale.size() != n)
    Invalid("HopfCurveOptions.differences.x_scale must be empty or of size n");

  HopfCurveResult res;
  if (start.status != HopfStatus::kConverged || !(start.omega > 0.0)) {
    res.status = HopfCurveStatus::kStartFailed;
    res.message = std::string("start has status ") + ToString(start.status);
    return res;
  }

  HopfCurveSystem sys(vf, start.params, param_a, param_b, options.differences);
  const int nu = sys.unknowns();
  const int ia = 3 * n + 1, ib = 3 * n + 2;
  VectorXd u(nu);
  u << start.x, start.eigenvector.real(), start.eigenvector.imag(), start.omega,
      start.params[param_a], start.params[param_b];
  Renormalise(&sys, &u);

  const ResidualFn residual = [&sys](const VectorXd& v, VectorXd* g, MatrixXd* jac) {
    return sys.Residual(v, g, jac);
  };
  NewtonOptions newton = options.newton;
  newton.x_scale.resize(0);
  newton.f_scale.resize(0);

  VectorXd t;
  if (!Tangent(sys, u, &t)) {
    res.status = HopfCurveStatus::kStartFailed;
    res.message = "the Hopf system is singular at the start (no unique tangent)";
    return res;
  }
  {
    const double lead = std::abs(t[ib]) > 1e-12 ? t[ib] : t[ia];
    if (lead * options.direction < 0.0) t = -t;
  }
  double arclength = 0.0;
  res.points.push_back(
      MakePoint(vf, sys, u, param_a, param_b, 0.0, options.lyapunov, options.richardson_l1));

  // Corrects the curve at arclength s along the step from (u0, t0), starting
  // from the guess u_guess.
  const auto correct_at = [&](const VectorXd& u0, const VectorXd& t0, double s,
                              const VectorXd& guess, VectorXd* out) {
    const VectorXd pred = u0 + s * t0;
    const NewtonResult nr = SolveBorderedNewton(residual, guess, t0, pred, newton);
    if (!nr.converged()) return false;
    *out = nr.x;
    return true;
  };

  // Bogdanov-Takens detection (header comment).
  double last_chord = 0.0;  // |u_k - u_{k-1}| of the last accepted step
  int bt_tried = -1;        // the accepted point a BT location started from
  // Arclength to omega = 0 by linear extrapolation of omega^2 over the last
  // step; infinity if omega did not decrease.
  const auto remaining_to_bt = [&]() {
    const size_t k = res.points.size();
    if (k < 2) return std::numeric_limits<double>::infinity();
    const double w1 = res.points[k - 1].omega, w0 = res.points[k - 2].omega;
    const double drop = w0 * w0 - w1 * w1;
    if (!(drop > 0.0) || !(last_chord > 0.0)) return std::numeric_limits<double>::infinity();
    return w1 * w1 * last_chord / drop;
  };
  // Locates BT from the last accepted point; true (and the run stops) if it
  // converged within `reach` of it in (x, p_a, p_b).
  const auto try_bt = [&](double reach, const char* why) {
    if (!options.detect_bogdanov_takens || !std::isfinite(reach)) return false;
    const int k = static_cast<int>(res.points.size()) - 1;
    if (bt_tried == k) return false;
    bt_tried = k;
    const HopfCurvePoint& last = res.points.back();
    BogdanovTakensOptions bo;
    bo.newton = options.newton;
    bo.newton.max_iterations = std::max(bo.newton.max_iterations, 30);
    bo.differences = options.differences;
    const BogdanovTakensResult bt =
        LocateBogdanovTakens(vf, last.x, last.params, param_a, param_b, bo);
    if (bt.status != BogdanovTakensStatus::kConverged) return false;
    const double dist = std::sqrt((bt.x - last.x).squaredNorm() + std::pow(bt.pa - last.pa, 2) +
                                  std::pow(bt.pb - last.pb, 2));
    if (!(dist <= reach)) return false;
    HopfCurveSpecialPoint sp;
    sp.type = HopfCurveSpecialType::kBogdanovTakens;
    sp.point.x = bt.x;
    sp.point.params = bt.params;
    sp.point.pa = bt.pa;
    sp.point.pb = bt.pb;
    sp.point.omega = 0.0;
    sp.point.l1_ok = false;
    sp.point.q = bt.q0.size() == n ? VectorXcd(bt.q0.cast<Complex>()) : VectorXcd();
    sp.point.arclength = last.arclength + dist;
    sp.index = k;
    sp.converged = true;
    sp.eigenvalues = bt.eigenvalues;
    sp.bt_a = bt.a;
    sp.bt_b = bt.b;
    sp.normal_form_ok = bt.normal_form_ok;
    std::ostringstream os;
    os << "Bogdanov-Takens point at p_a = " << bt.pa << ", p_b = " << bt.pb << " (" << why
       << "; last Hopf point omega = " << last.omega << " at distance " << dist << ")";
    if (bt.normal_form_ok) os << ", normal form a = " << bt.a << ", b = " << bt.b;
    sp.message = os.str();
    res.special_points.push_back(sp);
    res.status = HopfCurveStatus::kBogdanovTakens;
    std::ostringstream ms;
    ms << "the Hopf curve ends at a Bogdanov-Takens point (omega -> 0) at p_a = " << bt.pa
       << ", p_b = " << bt.pb;
    res.message = ms.str();
    return true;
  };

  double ds = options.ds;
  bool done = false;
  res.status = HopfCurveStatus::kMaxSteps;
  while (!done && static_cast<int>(res.points.size()) < options.max_steps + 1) {
    const VectorXd pred = u + ds * t;
    NewtonResult nr = SolveBorderedNewton(residual, pred, t, pred, newton);
    bool ok = nr.converged() && nr.x[3 * n] > 0.0;
    if (nr.converged() && !(nr.x[3 * n] > 0.0) &&
        try_bt(options.bt_reach_factor * ds,
               "the corrector crossed omega = 0"))
      break;
    VectorXd u1 = nr.x;
    bool final_point = false;
    if (ok) {
      // Bounds: re-solve on the first bound crossed within the step.
      const internal::BoundClip clip =
          internal::ClipStepToBounds(residual, u, ia, ib, options, newton, &u1);
      ok = clip != internal::BoundClip::kFailed;
      final_point = clip == internal::BoundClip::kOnBound;
    }
    if (!ok) {
      ds *= 0.5;
      if (ds < options.ds_min) {
        if (try_bt(options.bt_reach_factor * std::max(remaining_to_bt(), 2.0 * options.ds_min),
                   "the step fell below ds_min while omega decreased"))
          break;
        res.status = HopfCurveStatus::kStepTooSmall;
        std::ostringstream os;
        os << "corrector failed with ds < ds_min at p_a = " << u[ia] << ", p_b = " << u[ib];
        res.message = os.str();
        break;
      }
      continue;
    }

    // Accept u1.
    const double s1 = t.dot(u1 - u);
    last_chord = (u1 - u).norm();
    arclength += last_chord;
    HopfCurvePoint pt = MakePoint(vf, sys, u1, param_a, param_b, arclength, options.lyapunov,
                                  options.richardson_l1);
    const HopfCurvePoint& prev = res.points.back();
    if (options.detect_generalized_hopf && prev.l1_ok && pt.l1_ok &&
        ((prev.l1 < 0.0 && pt.l1 > 0.0) || (prev.l1 > 0.0 && pt.l1 < 0.0))) {
      // Illinois regula falsi on s in [0, s1].
      double a = 0.0, fa = prev.l1, b = s1, fb = pt.l1;
      double best_s = s1, best_f = fb;
      HopfCurvePoint best_pt = pt;
      bool conv = false;
      std::string msg;
      for (int it = 0; it < options.gh_max_iterations; ++it) {
        double s = b - fb * (b - a) / (fb - fa);
        const double lo = std::min(a, b), hi = std::max(a, b);
        if (!(s > lo && s < hi)) s = 0.5 * (a + b);
        const VectorXd guess = u + (s / s1) * (u1 - u);
        VectorXd us;
        if (!correct_at(u, t, s, guess, &us)) {
          s = 0.5 * (a + b);
          if (!correct_at(u, t, s, u + (s / s1) * (u1 - u), &us)) {
            msg = "corrector failed inside the GH bracket";
            break;
          }
        }
        const HopfCurvePoint ps = MakePoint(vf, sys, us, param_a, param_b,
                                            arclength - (u1 - u).norm() + (us - u).norm(),
                                            options.lyapunov, options.richardson_l1);
        if (!ps.l1_ok) {
          msg = "l1 undefined inside the GH bracket";
          break;
        }
        best_s = s;
        best_f = ps.l1;
        best_pt = ps;
        if (std::abs(ps.l1) <= options.gh_l1_tol) {
          conv = true;
          break;
        }
        if (ps.l1 * fb < 0.0) {
          a = b;
          fa = fb;
        } else {
          fa *= 0.5;
        }
        b = s;
        fb = ps.l1;
        if (std::abs(b - a) <= options.gh_bracket_tol) {
          conv = true;
          break;
        }
      }
      HopfCurveSpecialPoint sp;
      sp.type = HopfCurveSpecialType::kGeneralizedHopf;
      sp.point = best_pt;
      sp.index = static_cast<int>(res.points.size()) - 1;
      sp.bracket = std::abs(b - a);
      sp.converged = conv;
      std::ostringstream os;
      os << "generalized Hopf point at p_a = " << best_pt.pa << ", p_b = " << best_pt.pb
         << ", l1 = " << best_f << " (s = " << best_s << " of " << s1 << ")";
      if (!msg.empty()) os << "; " << msg;
      sp.message = os.str();
      res.special_points.push_back(sp);
    }
    res.points.push_back(pt);
    if (final_point) {
      res.status = HopfCurveStatus::kBoundReached;
      std::ostringstream os;
      os << "bound reached at p_a = " << pt.pa << ", p_b = " << pt.pb;
      res.message = os.str();
      done = true;
      break;
    }

    // Next tangent with a renewed normalisation, oriented like the last one
    // on the components that do not depend on the normalisation.
    const VectorXd t_old = t;
    u = u1;
    Renormalise(&sys, &u);
    if (!Tangent(sys, u, &t)) {
      if (try_bt(options.bt_reach_factor * std::max(remaining_to_bt(), last_chord),
                 "the Hopf system became singular while omega decreased"))
        break;
      res.status = HopfCurveStatus::kStepTooSmall;
      res.message = "the Hopf system became singular (no unique tangent)";
      break;
    }
    double dot = t.head(n).dot(t_old.head(n)) + t.tail(3).dot(t_old.tail(3));
    if (dot == 0.0) dot = t.dot(t_old);
    if (dot < 0.0) t = -t;
    if (nr.iterations <= 3) ds = std::min(1.5 * ds, options.ds_max);
    // omega^2 extrapolated to 0 within bt_lookahead steps of the last length.
    {
      const double rem = remaining_to_bt();
      if (rem <= options.bt_lookahead * last_chord &&
          try_bt(options.bt_reach_factor * std::max(rem, last_chord),
                 "omega^2 extrapolates to 0 within the next steps"))
        break;
    }
  }
  if (res.status == HopfCurveStatus::kMaxSteps) res.message = "max_steps reached";

  for (int k : {0, static_cast<int>(res.points.size()) - 1}) {
    HopfCurveSpecialPoint sp;
    sp.type = HopfCurveSpecialType::kEndPoint;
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
