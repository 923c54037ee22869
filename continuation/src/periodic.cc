#include "vbif/continuation/periodic.h"

#include <Eigen/QR>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <complex>
#include <deque>
#include <memory>
#include <numbers>
#include <sstream>
#include <stdexcept>

#include "periodic_internal.h"
#include "vbif/continuation/periodic_export.h"
#include "vbif/continuation/thread_team.h"
#include "vbif/core/eigen_instances.h"

namespace vbif {
namespace {

using Eigen::MatrixXd;
using Eigen::VectorXcd;
using Eigen::VectorXd;
using Complex = std::complex<double>;

using internal::Invalid;

int ResolveParam(const VectorField& vf, const PeriodicOptions& o) {
  int idx = o.param_index;
  if (idx < 0) idx = vf.ParamIndex(o.param_name);
  if (idx < 0 || idx >= vf.num_params()) Invalid("param_index / param_name: no such parameter");
  if (o.phase_component >= vf.dim()) Invalid("phase_component: no such state component");
  return idx;
}

void ValidateOptions(const PeriodicOptions& o) {
  std::string err;
  if (!o.IsValid(&err)) Invalid(err);
}

// Test functions from the multipliers (see the header comment).
double PdTest(const VectorXcd& mu) {
  Complex prod = 1.0;
  for (int i = 0; i < mu.size(); ++i) prod *= (mu[i] + 1.0) / (std::abs(mu[i]) + 1.0);
  return prod.real();
}

double NsTest(const VectorXcd& mu, int trivial) {
  Complex prod = 1.0;
  for (int i = 0; i < mu.size(); ++i)
    for (int j = i + 1; j < mu.size(); ++j) {
      if (i == trivial || j == trivial) continue;
      const Complex pij = mu[i] * mu[j];
      prod *= (pij - 1.0) / (std::abs(pij) + 1.0);
    }
  return prod.real();
}

// True if the non-trivial pair nearest mu_i mu_j = 1 is a complex pair (NS),
// false if it is real (a neutral saddle of the map).
bool NsPairIsComplex(const VectorXcd& mu, int trivial) {
  double best = std::numeric_limits<double>::infinity();
  bool complex_pair = false;
  for (int i = 0; i < mu.size(); ++i)
    for (int j = i + 1; j < mu.size(); ++j) {
      if (i == trivial || j == trivial) continue;
      const double d = std::abs(mu[i] * mu[j] - 1.0);
      if (d < best) {
        best = d;
        complex_pair = std::abs(mu[i].imag()) > 1e-6 * std::max(1.0, std::abs(mu[i]));
      }
    }
  return complex_pair;
}

// At a fold of cycles the multiplier 1 is double (a Jordan block), so the
// collocation's error d splits it into two at ~1 +- sqrt(d) whose mean is
// off by O(d): |mean of the two multipliers nearest 1 - 1|, the located
// fold's measure of reliability in place of the trivial multiplier's
// distance. Sets *first, *second to the two (nearest first).
double FoldPairDistance(const VectorXcd& mu, Complex* first, Complex* second) {
  int i1 = -1, i2 = -1;
  for (int i = 0; i < mu.size(); ++i) {
    const double d = std::abs(mu[i] - 1.0);
    if (i1 < 0 || d < std::abs(mu[i1] - 1.0))
      i2 = i1, i1 = i;
    else if (i2 < 0 || d < std::abs(mu[i2] - 1.0))
      i2 = i;
  }
  if (i2 < 0) return std::numeric_limits<double>::infinity();
  *first = mu[i1];
  *second = mu[i2];
  return std::abs(0.5 * (mu[i1] + mu[i2]) - 1.0);
}

// Extremum of node values y (cyclic, y[N-1] == y[0]) refined by a parabola
// through the extremal node and its neighbours (in node index).
double RefinedExtremum(const std::vector<double>& y, bool minimum) {
  const int m = static_cast<int>(y.size()) - 1;  // distinct nodes
  if (m < 3) return minimum ? *std::min_element(y.begin(), y.end()) : *std::max_element(y.begin(), y.end());
  int best = 0;
  for (int i = 1; i < m; ++i)
    if (minimum ? y[i] < y[best] : y[i] > y[best]) best = i;
  const double ym = y[(best - 1 + m) % m], y0 = y[best], yp = y[(best + 1) % m];
  const double curv = ym - 2.0 * y0 + yp;
  double v = y0;
  if ((minimum && curv > 0.0) || (!minimum && curv < 0.0)) {
    const double shift = (ym - yp) / (2.0 * curv);
    if (std::abs(shift) <= 1.0) v = y0 - 0.125 * (yp - ym) * (yp - ym) / curv;
  }
  return minimum ? std::min(v, y0) : std::max(v, y0);
}

// One point of the continuation: packed unknowns, unit tangent and data.
struct State {
  VectorXd u, t;
  FloquetResult floquet;
  double pd = 0.0, lpc = 0.0, ns = 0.0;
  VectorXd hmin, hmax;
  int newton_iterations = 0;
  // Converged by the error estimate (NewtonMode::estimate).
  bool estimated = false;
  // The chord corrector's first contraction ||dU_2|| / ||dU_1|| (0 when it
  // converged in one step) and the Jacobians its contraction test asked for.
  double contraction = 0.0;
  int refactors = 0;
};

// Variants of the corrector (Engine::Newton).
struct NewtonMode {
  bool estimate = false;
  // Fail at the first Newton step that does not shrink.
  bool monotone = false;
};

// The predictor-corrector on one mesh.
class Engine {
 public:
  // On `orbit`'s mesh, collocation points and parameters.
  Engine(const VectorField& vf, int pidx, const PeriodicOrbit& orbit, const PeriodicOptions& o,
         PeriodicDiagnostics* diag)
      : vf_(vf), params_(orbit.params), pidx_(pidx), o_(o), diag_(diag) {
    if (o.threads > 1) team_ = std::make_unique<ThreadTeam>(o.threads);
    Rebuild(orbit);
  }

  // A new collocation system on `orbit`'s mesh and collocation points.
  void Rebuild(const PeriodicOrbit& orbit) {
    sys_ = std::make_unique<CollocationSystem>(vf_, pidx_, orbit.mesh, orbit.ncol, orbit.points);
    sys_->SetTeam(team_.get());
    border_ = MatrixXd::Zero(2, sys_->size());
    have_tangent_ = false;
    at_solution_ = Known::kNothing;
    stale_ = true;
    residual_known_ = false;
  }

  CollocationSystem& sys() { return *sys_; }
  int nn() const { return sys_->n() * sys_->num_nodes(); }

  double Inner(const VectorXd& a, const VectorXd& b) {
    sys_->IntegralRow(b.head(nn()), false, &row_);
    const VectorXd& row = row_;
    return row.dot(a.head(nn())) + o_.period_weight * a[nn()] * b[nn()] +
           o_.param_weight * a[nn() + 1] * b[nn() + 1];
  }

  void SetArclengthRow(const VectorXd& t) {
    sys_->IntegralRow(t.head(nn()), false, &row_);
    border_.row(1).head(nn()) = row_.transpose();
    border_(1, nn()) = o_.period_weight * t[nn()];
    border_(1, nn() + 1) = o_.param_weight * t[nn() + 1];
  }
  void SetParamRow() {
    border_.row(1).setZero();
    border_(1, nn() + 1) = 1.0;
  }
  void SetPeriodRow() {
    border_.row(1).setZero();
    border_(1, nn()) = 1.0;
  }
  // Row 0 of *border: the phase condition's linearisation against ref, the
  // integral one (ref's derivative against the orbit) or, with
  // phase_component k >= 0, u_k(0) itself.
  void PhaseRow(const VectorXd& ref, MatrixXd* border) {
    if (o_.phase_component >= 0) {
      border->row(0).setZero();
      (*border)(0, o_.phase_component) = 1.0;
      return;
    }
    sys_->IntegralRow(ref.head(nn()), true, &row_);
    border->row(0).head(nn()) = row_.transpose();
    (*border)(0, nn()) = (*border)(0, nn() + 1) = 0.0;
  }
  void SetPhaseRow(const VectorXd& ref) { PhaseRow(ref, &border_); }

  // Newton on collocation + phase (against `ref`) + row 1 of border_
  // (residual row1 . (u - base) - target). On success *u is the solution.
  // With o_.chord, a chord (simplified Newton) iteration: the Jacobian and
  // its factorisation are those of the last point where the system was
  // linearised (the last solution, on this mesh), only the residual is
  // evaluated at each iterate, and the Jacobian is re-evaluated at the
  // iterate when a step contracts by less than chord_contraction (or
  // grows). The iteration stops on ||dU|| <= newton_tol max(1, ||U||) with
  // the residual at the new iterate <= residual_tol max(1, ||U||); with
  // jacobian_at_solution, the system is then linearised at the solution
  // itself (for Finish's tangent and multipliers), else only its residual is
  // evaluated. *its counts the solves. mode.estimate (Newton with want_tangent only):
  // also converged by the error estimate of PeriodicOptions::newton_estimate
  // (State::estimated says which way it converged).
  bool Newton(VectorXd* u, const VectorXd& ref, const VectorXd& base, double target, int* its,
              std::string* why, bool jacobian_at_solution = true, NewtonMode mode = {}) {
    estimated_ = false;
    return o_.chord ? Chord(u, ref, base, target, its, why, jacobian_at_solution)
                    : FullNewton(u, ref, base, target, its, why, jacobian_at_solution, mode);
  }
  // How far (in newton_tol) the Jacobian of an estimated convergence may
  // lie from the solution (PeriodicOptions::newton_estimate).
  static constexpr double kEstimateReach = 1e3;

  // Newton with a Jacobian per iteration. With want_tangent, the last
  // iteration also solves (same elimination) the tangent system at its
  // iterate u_k: the Jacobian at u_k bordered by the phase row against u_k
  // and row 1, rhs (0, 1); Finish takes it and the multipliers of that
  // Jacobian (<= newton_tol relative from the solution).
  bool FullNewton(VectorXd* u, const VectorXd& ref, const VectorXd& base, double target, int* its,
                  std::string* why, bool want_tangent, NewtonMode mode) {
    SetPhaseRow(ref);
    at_solution_ = Known::kNothing;
    have_tangent_ = false;
    if (want_tangent) border2_.resize(2, sys_->size());
    VectorXd du;
    double last = std::numeric_limits<double>::infinity();
    for (int it = 1; it <= o_.max_newton_iterations; ++it) {
      ++diag_->residual_evaluations;
      ++diag_->jacobian_evaluations;
      if (sys_->Linearize(*u, params_) != EvalStatus::kOk) {
        *why = "the vector field is undefined on the orbit";
        return false;
      }
      const Eigen::Vector2d rb(-border_.row(0).dot(*u - ref), -(border_.row(1).dot(*u - base) - target));
      ++diag_->corrector_solves;
      if (!sys_->Solve(border_, rb, false, &du)) {
        *why = "singular collocation system";
        return false;
      }
      // The iterate u_k itself, for the tangent below.
      if (want_tangent) uk_ = *u;
      *u += du;
      ++diag_->newton_iterations;
      *its = it;
      if (!u->allFinite() || (*u)[nn()] <= 0.0) {
        *why = "Newton diverged (non-finite iterate or period <= 0)";
        return false;
      }
      const double scale = std::max(1.0, u->lpNorm<Eigen::Infinity>());
      // Converged in the step; where the linearisation is stiff (large |J|)
      // a step that small can still leave a residual above residual_tol at
      // the new iterate: iterate on then (the result is the same wherever
      // the first test already sufficed).
      // The tangent at u_k, with the same factorisation (the border rows
      // never pivot: the same bits as solving both systems together, but
      // only at the last iteration).
      const auto tangent = [&] {
        if (!want_tangent) return true;
        PhaseRow(uk_, &border2_);
        border2_.row(1) = border_.row(1);
        if (!sys_->Solve(border2_, Eigen::Vector2d(0.0, 1.0), true, &tangent_)) {
          *why = "singular collocation system";
          return false;
        }
        have_tangent_ = true;
        return true;
      };
      const double step = du.lpNorm<Eigen::Infinity>();
      if (step <= o_.newton_tol * scale && (it == o_.max_newton_iterations || ResidualBelowTol(*u)))
        return tangent();
      // The estimate: contracting (theta = ||dU_k|| / ||dU_{k-1}|| <= 0.1)
      // and theta ||dU_k|| below newton_tol.
      if (mode.estimate && want_tangent && it >= 2 && step <= 0.1 * last &&
          step * (step / last) <= o_.newton_tol * scale &&
          step <= kEstimateReach * o_.newton_tol * scale && ResidualBelowTol(*u)) {
        estimated_ = true;
        return tangent();
      }
      if (mode.monotone && it >= 2 && step > last) {
        *why = "Newton step grew";
        return false;
      }
      last = step;
    }
    *why = "Newton did not converge in max_newton_iterations";
    return false;
  }

  // The chord iteration (PeriodicOptions::chord).
  bool Chord(VectorXd* u, const VectorXd& ref, const VectorXd& base, double target, int* its,
             std::string* why, bool jacobian_at_solution) {
    SetPhaseRow(ref);
    at_solution_ = Known::kNothing;
    have_tangent_ = false;
    const auto eval = [&](bool jacobian) {
      ++diag_->residual_evaluations;
      if (jacobian) ++diag_->jacobian_evaluations;
      return (jacobian ? sys_->Linearize(*u, params_) : sys_->UpdateResidual(*u, params_)) ==
             EvalStatus::kOk;
    };
    bool refactor = stale_ || !sys_->factored();
    if (!eval(refactor)) {
      stale_ = true;
      *why = "the vector field is undefined on the orbit";
      return false;
    }
    // The first contraction ||dU_2|| / ||dU_1|| (both with the same
    // Jacobian; 0 if the first step converged) and the Jacobians the
    // contraction test asked for: the step control's measures.
    contraction_ = 0.0;
    refactors_ = 0;
    VectorXd du;
    double last = std::numeric_limits<double>::infinity(), first = 0.0;
    int jacobians = refactor ? 1 : 0;
    const int max_its = 4 * o_.max_newton_iterations;
    for (int it = 1; it <= max_its; ++it) {
      const Eigen::Vector2d rb(-border_.row(0).dot(*u - ref), -(border_.row(1).dot(*u - base) - target));
      ++diag_->corrector_solves;
      if (!sys_->Solve(border_, rb, false, &du)) {
        stale_ = true;
        *why = "singular collocation system";
        return false;
      }
      *u += du;
      ++diag_->newton_iterations;
      *its = it;
      if (!u->allFinite() || (*u)[nn()] <= 0.0) {
        stale_ = true;
        *why = "Newton diverged (non-finite iterate or period <= 0)";
        return false;
      }
      const double scale = std::max(1.0, u->lpNorm<Eigen::Infinity>());
      const double step = du.lpNorm<Eigen::Infinity>();
      const bool small = step <= o_.newton_tol * scale;
      if (it == 1) first = step;
      if (it == 2 && refactors_ == 0)
        contraction_ = step > 100.0 * o_.newton_tol * scale ? step / first : 0.0;
      // Converged in the step; where the linearisation is stiff (large |J|)
      // a step that small can still leave a residual above residual_tol at
      // the new iterate: iterate on then.
      refactor = small ? jacobian_at_solution : step > o_.chord_contraction * last;
      if (refactor && !small) {
        ++refactors_;
        if (++jacobians > o_.max_newton_iterations) break;
      }
      last = step;
      if (!eval(refactor)) {
        stale_ = true;
        *why = "the vector field is undefined on the orbit";
        return false;
      }
      if (small && (it == max_its ||
                    sys_->ResidualNorm() <= o_.residual_tol * std::max(1.0, u->head(nn()).lpNorm<Eigen::Infinity>()))) {
        stale_ = false;
        at_solution_ = refactor ? Known::kJacobian : Known::kResidual;
        return true;
      }
    }
    stale_ = true;
    *why = "Newton did not converge in max_newton_iterations";
    return false;
  }

  // At a solution u (Newton's): tangent (bordered by the phase row against
  // u and border row 1 as set), multipliers and test functions, all from the
  // Jacobian at u.
  bool Finish(const VectorXd& u, State* s, std::string* why) {
    if (have_tangent_) return FinishWith(tangent_, u, s, why);
    if (at_solution_ != Known::kJacobian) {
      ++diag_->jacobian_evaluations;
      if (sys_->Linearize(u, params_) != EvalStatus::kOk) {
        stale_ = true;
        *why = "the vector field is undefined on the orbit";
        return false;
      }
      at_solution_ = Known::kJacobian;
    }
    if (!ResidualOk(u, why)) return false;
    VectorXd t;
    SetPhaseRow(u);
    ++diag_->corrector_solves;
    if (!sys_->Solve(border_, Eigen::Vector2d(0.0, 1.0), true, &t)) {
      stale_ = true;
      *why = "singular collocation system at the solution";
      return false;
    }
    return FinishWith(t, u, s, why, false);
  }

  // Finish with the tangent t (unnormalised), the multipliers of the last
  // factorisation; check_residual: the residual at u first.
  bool FinishWith(const VectorXd& t, const VectorXd& u, State* s, std::string* why,
                  bool check_residual = true) {
    if (check_residual && !ResidualOk(u, why)) return false;
    const double nt = std::sqrt(Inner(t, t));
    if (!(nt > 0.0) || !std::isfinite(nt)) {
      *why = "degenerate tangent";
      return false;
    }
    s->u = u;
    s->t = t / nt;
    const auto tf = std::chrono::steady_clock::now();
    bool product = false;
    VectorXd params = params_;
    params[pidx_] = u[nn() + 1];
    const int ncol = sys_->ncol();
    s->floquet = internal::SystemMultipliers(
        *sys_, o_.tol_stability, o_.product_floquet_above, o_.deflate_trivial,
        [&](int k, VectorXd* f) {
          return vf_.F(u.segment(static_cast<Eigen::Index>(k) * ncol * sys_->n(), sys_->n()), params,
                       f) == EvalStatus::kOk;
        },
        &product);
    if (product) ++diag_->product_floquet;
    diag_->floquet_time +=
        std::chrono::duration<double>(std::chrono::steady_clock::now() - tf).count();
    s->pd = PdTest(s->floquet.multipliers);
    s->ns = NsTest(s->floquet.multipliers, s->floquet.trivial_index);
    s->lpc = s->t[nn() + 1];
    Switching(u, s);
    return true;
  }

  void Switching(const VectorXd& u, State* s) {
    const int ns = vf_.num_switching(), n = sys_->n(), nodes = sys_->num_nodes();
    s->hmin.resize(ns);
    s->hmax.resize(ns);
    if (ns == 0) return;
    VectorXd p = params_, x(n), h(ns);
    p[pidx_] = u[nn() + 1];
    std::vector<std::vector<double>> vals(ns, std::vector<double>(nodes));
    for (int k = 0; k < nodes; ++k) {
      x = u.segment(k * n, n);
      vf_.Switching(x, p, &h);
      for (int q = 0; q < ns; ++q) vals[q][k] = h[q];
    }
    for (int q = 0; q < ns; ++q) {
      s->hmin[q] = RefinedExtremum(vals[q], true);
      s->hmax[q] = RefinedExtremum(vals[q], false);
    }
  }

  // The collocation residual at u; Newton's convergence test and Finish's
  // check ask for it at the same u, which is then evaluated once.
  double ResidualAt(const VectorXd& u) {
    if (!(residual_known_ && residual_u_.size() == u.size() && residual_u_ == u)) {
      residual_u_ = u;
      residual_ = sys_->ResidualAt(u, params_);
      residual_known_ = true;
    }
    return residual_;
  }

  // The collocation residual at the corrected u itself (not at Newton's last
  // linearisation point, one step before) against residual_tol.
  bool ResidualBelowTol(const VectorXd& u) {
    const double scale = std::max(1.0, u.head(nn()).lpNorm<Eigen::Infinity>());
    return ResidualAt(u) <= o_.residual_tol * scale;
  }

  // The collocation residual at the corrected u itself against
  // residual_tol (from the chord iteration's last evaluation, which was at
  // u, when known).
  bool ResidualOk(const VectorXd& u, std::string* why) {
    const double scale = std::max(1.0, u.head(nn()).lpNorm<Eigen::Infinity>());
    const double res = at_solution_ != Known::kNothing ? sys_->ResidualNorm() : ResidualAt(u);
    if (!(res <= o_.residual_tol * scale)) {
      std::ostringstream m;
      m << "collocation residual " << res << " above residual_tol";
      *why = m.str();
      return false;
    }
    return true;
  }

  // At a solution u, without tangent and multipliers: the residual check,
  // the switching extrema and the parameter (what the grazing and parameter
  // bound tests need).
  bool FinishLight(const VectorXd& u, State* s, std::string* why) {
    if (!ResidualOk(u, why)) return false;
    s->u = u;
    s->t.resize(0);
    s->floquet = FloquetResult();
    Switching(u, s);
    return true;
  }

  // Predictor from `a` with step ds, corrector, tangent, Floquet, tests. The
  // corrector solves the equations of the predictor a.u + ds a.t (phase
  // condition against it, arclength plane from a.u) from the initial guess
  // *guess if given (else the predictor itself): a guess changes the
  // iterations, not the solution. full = false: FinishLight instead of
  // Finish (no tangent, no multipliers).
  bool Step(const State& a, double ds, State* b, bool check_angle, std::string* why,
            const VectorXd* guess = nullptr, bool full = true, NewtonMode mode = {}) {
    const VectorXd pred = a.u + ds * a.t;
    VectorXd u = guess ? *guess : pred;
    SetArclengthRow(a.t);
    int its = 0;
    if (!Newton(&u, pred, a.u, ds, &its, why, full, mode)) return false;
    if (!(full ? Finish(u, b, why) : FinishLight(u, b, why))) return false;
    b->newton_iterations = its;
    b->estimated = estimated_;
    b->contraction = contraction_;
    b->refactors = refactors_;
    if (check_angle) {
      const double c = std::clamp(Inner(b->t, a.t), -1.0, 1.0);
      if (std::acos(c) > o_.max_angle) {
        ++diag_->angle_rejections;
        *why = "tangent angle above max_angle";
        return false;
      }
    }
    return true;
  }

  // Corrects u0 at fixed parameter (or, with fix_period, at fixed period);
  // tangent with dp = 1 (dT = 1) oriented by sign.
  bool Start(const VectorXd& u0, double sign, State* s, std::string* why, bool fix_period = false) {
    VectorXd u = u0;
    if (fix_period)
      SetPeriodRow();
    else
      SetParamRow();
    int its = 0;
    if (!Newton(&u, u0, u0, 0.0, &its, why, true)) return false;
    if (!Finish(u, s, why)) return false;
    s->newton_iterations = its;
    if (sign < 0) s->t = -s->t, s->lpc = -s->lpc;
    return true;
  }

  double Param(const State& s) const {
    if (s.u.size() == 0) throw std::logic_error("periodic: parameter of an empty State");
    return s.u[s.u.size() - 1];
  }

  OrbitPoint MakePoint(const State& s, bool keep_profile) {
    OrbitPoint p;
    const int n = sys_->n();
    const PeriodicOrbit orbit = sys_->Unpack(s.u, params_);
    p.params = orbit.params;
    p.param = orbit.params[pidx_];
    p.period = orbit.period;
    p.x_min = orbit.profile.rowwise().minCoeff();
    p.x_max = orbit.profile.rowwise().maxCoeff();
    // Mean by the collocation quadrature.
    VectorXd mean = VectorXd::Zero(n);
    const CollocationBasis& b = sys_->basis();
    const int m = b.ncol;
    for (int j = 0; j < sys_->ntst(); ++j) {
      const double h = sys_->mesh()[j + 1] - sys_->mesh()[j];
      for (int k = 0; k < m; ++k)
        mean.noalias() += (h * b.weights[k]) * (orbit.profile.middleCols(j * m, m + 1) * b.l.row(k).transpose());
    }
    double amp = 0.0;
    for (int k = 0; k < orbit.num_nodes(); ++k) amp = std::max(amp, (orbit.profile.col(k) - mean).norm());
    p.amplitude = amp;
    p.multipliers = s.floquet.multipliers;
    p.trivial_distance = s.floquet.trivial_distance;
    p.n_unstable = s.floquet.n_unstable;
    p.stable = p.n_unstable == 0;
    p.multipliers_reliable = s.floquet.trivial_distance <= o_.trivial_tol;
    p.switching_min = s.hmin;
    p.switching_max = s.hmax;
    p.test_pd = s.pd;
    p.test_lpc = s.lpc;
    p.test_ns = s.ns;
    p.newton_iterations = s.newton_iterations;
    p.orbit = orbit;
    if (!keep_profile) p.orbit.profile.resize(n, 0);
    return p;
  }

  const VectorXd& params() const { return params_; }

 private:
  const VectorField& vf_;
  VectorXd params_;
  int pidx_;
  PeriodicOptions o_;
  PeriodicDiagnostics* diag_;
  // (Declared before sys_, which uses it: destroyed after it.)
  std::unique_ptr<ThreadTeam> team_;
  std::unique_ptr<CollocationSystem> sys_;
  MatrixXd border_, border2_;
  VectorXd row_;
  // FullNewton's tangent, solved with its last step (valid while have_tangent_).
  VectorXd tangent_, uk_;
  bool have_tangent_ = false;
  // What the system holds of Newton's solution: its residual, or also its
  // Jacobian (Finish then needs no new linearisation).
  enum class Known { kNothing, kResidual, kJacobian };
  Known at_solution_ = Known::kNothing;
  // The last Newton converged by the error estimate (NewtonMode::estimate; State::estimated).
  bool estimated_ = false;
  // The last chord corrector's contraction and refactorisations (State).
  double contraction_ = 0.0;
  int refactors_ = 0;
  // The factorised Jacobian is of a failed iterate: the next corrector
  // re-evaluates it at its initial guess.
  bool stale_ = true;
  // ResidualAt's last u and residual (on this system).
  VectorXd residual_u_;
  double residual_ = 0.0;
  bool residual_known_ = false;
};

// Adds the corrector solves made during its lifetime to *counter.
class SolveCounter {
 public:
  SolveCounter(PeriodicDiagnostics* d, int* counter)
      : d_(d), counter_(counter), start_(d->corrector_solves) {}
  ~SolveCounter() { *counter_ += d_->corrector_solves - start_; }
  SolveCounter(const SolveCounter&) = delete;
  SolveCounter& operator=(const SolveCounter&) = delete;

 private:
  PeriodicDiagnostics* d_;
  int* counter_;
  int start_;
};

// Illinois on sigma in (lo, hi) for fn(State from a) = 0. *out is the last
// corrected trial; it is left untouched (empty for a fresh State) and false
// is returned when no trial corrected.
// b is the corrected state at sigma = hi (the step's end), the initial
// guess of every trial is interpolated between the bracket's corrected
// states (a at 0 or `lower` at lo, b at hi, then the trials): the trials
// solve the same equations as from the predictor, in fewer Newton
// iterations. full = false: fn needs no tangent or multipliers; the trials
// skip them and the returned *out gets them by one more corrector from its
// own solution. ga = fn at the bracket's lower end, gb at b.
bool LocateRoot(Engine* eng, const PeriodicOptions& o, PeriodicDiagnostics* diag, const State& a,
                const State& b, double hi, double ga, double gb,
                const std::function<double(const State&)>& fn, bool full, State* out, double* sig,
                double* lo_out, double* hi_out, int* its, std::string* msg, double lo = 0.0,
                const State* lower = nullptr) {
  const SolveCounter count(diag, &diag->location_solves);
  double flo = ga, fhi = gb;
  VectorXd ulo = lower ? lower->u : a.u, uhi = b.u, guess;
  int side = 0;
  bool have = false;
  *its = 0;
  const double tol = o.location_tol * std::max(1.0, std::abs(hi));
  for (int it = 0; it < o.max_location_steps; ++it) {
    double sigma = (fhi != flo) ? (lo * fhi - hi * flo) / (fhi - flo) : 0.5 * (lo + hi);
    if (!(sigma > lo && sigma < hi)) sigma = 0.5 * (lo + hi);
    State trial;
    std::string why;
    ++*its;
    const double w = (sigma - lo) / (hi - lo);
    guess = (1.0 - w) * ulo + w * uhi;
    // Where Newton's domain of attraction is small, the interpolated guess
    // can miss what the predictor reaches: then from the predictor.
    if (!eng->Step(a, sigma, &trial, false, &why, &guess, full) &&
        !eng->Step(a, sigma, &trial, false, &why, nullptr, full)) {
      *msg = "location corrector failed: " + why;
      break;
    }
    const double g = fn(trial);
    if (!std::isfinite(g)) {
      *msg = "the test function is undefined at a trial";
      break;
    }
    *out = trial;
    *sig = sigma;
    have = true;
    if (g == 0.0) {
      lo = hi = sigma;
      break;
    }
    if ((g > 0) == (flo > 0)) {
      lo = sigma, flo = g, ulo = trial.u;
      if (side == -1) fhi *= 0.5;
      side = -1;
    } else {
      hi = sigma, fhi = g, uhi = trial.u;
      if (side == 1) flo *= 0.5;
      side = 1;
    }
    if (hi - lo <= tol) break;
  }
  *lo_out = lo;
  *hi_out = hi;
  if (!have) return false;
  if (!full) {
    // Tangent and multipliers of the last trial: its own solution is the guess.
    State done;
    std::string why;
    guess = out->u;
    if (!eng->Step(a, *sig, &done, false, &why, &guess, true)) {
      *msg = "location corrector failed: " + why;
      *out = State();
      return false;
    }
    done.newton_iterations = out->newton_iterations;
    done.contraction = out->contraction;
    done.refactors = out->refactors;
    *out = done;
  }
  return hi - lo <= tol;
}

// ln|mu_k| of SplitMeshMultipliers(split) of the orbit (index 0 is the
// trivial multiplier, then the others by decreasing modulus: the k-th
// non-trivial one), NaN where it is not computed; *f gets the multipliers.
double SplitCrossing(const VectorField& vf, const PeriodicOrbit& o, int k, int split,
                     double tol_stability, FloquetResult* f) {
  if (o.profile.cols() == 0) return std::numeric_limits<double>::quiet_NaN();
  *f = SplitMeshMultipliers(vf, o, split, tol_stability);
  if (!f->ok || f->multipliers.size() <= k) return std::numeric_limits<double>::quiet_NaN();
  return std::log(std::abs(f->multipliers[k]));
}

// The type of the point where the multiplier mu is on the unit circle: NS
// for one of a complex pair, else LPC at +1, PD at -1.
PointType CircleCrossingType(Complex mu) {
  if (std::abs(mu.imag()) > 1e-12 * std::abs(mu)) return PointType::kNeimarkSacker;
  return mu.real() > 0.0 ? PointType::kFoldOfCycles : PointType::kPeriodDoubling;
}

// A test function of a State, with its special-point type and name.
struct TestSpec {
  PointType type;
  std::string name;
  std::function<double(const State&)> value;
  int expected_delta;  // expected |change| of n_unstable (-1: none)
  bool needs_floquet;  // value() reads the multipliers or the tangent
};

// The continuation loop shared by every start.
class Runner {
 public:
  Runner(const VectorField& vf, Engine* eng, const PeriodicOptions& o, const OrbitObserver& obs,
         PeriodicResult* res)
      : vf_(vf), eng_(eng), o_(o), obs_(obs), res_(res) {
    if (o.detect_pd)
      tests_.push_back({PointType::kPeriodDoubling, "period_doubling",
                        [](const State& s) { return s.pd; }, 1, true});
    if (o.detect_lpc)
      tests_.push_back({PointType::kFoldOfCycles, "fold_of_cycles",
                        [](const State& s) { return s.lpc; }, 1, true});
    if (o.detect_ns)
      tests_.push_back({PointType::kNeimarkSacker, "neimark_sacker",
                        [](const State& s) { return s.ns; }, 2, true});
    if (o.detect_nonsmooth)
      for (int k = 0; k < vf.num_switching(); ++k) {
        const std::string nm = vf.switching_names()[k].name;
        tests_.push_back({PointType::kNonsmooth, "graze_min:" + nm,
                          [k](const State& s) { return s.hmin[k]; }, -1, false});
        tests_.push_back({PointType::kNonsmooth, "graze_max:" + nm,
                          [k](const State& s) { return s.hmax[k]; }, -1, false});
      }
  }

  bool AddPoint(const State& s, PointType type, double ds) {
    OrbitPoint p = eng_->MakePoint(s, o_.store_profiles || type != PointType::kRegular);
    p.step = step_;
    p.s = s_;
    p.type = type;
    p.ds = ds;
    res_->branch.points.push_back(std::move(p));
    if (obs_ && !obs_(res_->branch.points.back())) return false;
    return true;
  }

  void Run(State cur, double ds) {
    const auto t0 = std::chrono::steady_clock::now();
    ds = std::abs(ds);
    res_->status = ContinuationStatus::kMaxSteps;
    bool go = AddPoint(cur, PointType::kEndPoint, 0.0);
    if (!go) {
      Stop(ContinuationStatus::kObserverStopped, "the observer stopped the run", t0);
      return;
    }
    int since_adapt = 0, retries = 0;
    bool adapted_on_failure = false;
    // The quadratic predictor's curvature term (valid while have_prev: the
    // previous point is on the current mesh).
    bool have_prev = false;
    VectorXd curve, guess;
    // The last backtrack_steps (max_backtracks + 1) + 1 accepted points,
    // for backtracking.
    struct Checkpoint {
      State state;
      Eigen::VectorXd mesh;  // state.u's
      double ds;
      int since_adapt, step;
      double s;
      size_t points, special_points, unexplained;
    };
    std::deque<Checkpoint> ring;
    const auto checkpoint = [&] {
      if (o_.max_backtracks == 0) return;
      ring.push_back({cur, eng_->sys().mesh(), ds, since_adapt, step_, s_,
                      res_->branch.points.size(), res_->branch.special_points.size(),
                      res_->diagnostics.unexplained.size()});
      if (static_cast<int>(ring.size()) > o_.backtrack_steps * (o_.max_backtracks + 1) + 1)
        ring.pop_front();
    };
    checkpoint();
    while (true) {
      if (step_ >= o_.max_steps) {
        res_->branch.points.back().type = PointType::kEndPoint;
        Stop(ContinuationStatus::kMaxSteps, "max_steps reached", t0);
        return;
      }
      State next;
      std::string why;
      const int solves0 = res_->diagnostics.corrector_solves;
      const VectorXd* start = nullptr;
      if (o_.quadratic_predictor && have_prev) {
        // The parabola through the previous point with the current tangent
        // (u(s) = u + s t + s^2 c, u(-h) = u_prev) extrapolated to ds: the
        // initial guess only, the equations are the tangent predictor's.
        guess = cur.u + ds * cur.t + (ds * ds) * curve;
        start = &guess;
      }
      if (!eng_->Step(cur, ds, &next, true, &why, start, true, {.estimate = o_.newton_estimate})) {
        res_->diagnostics.rejected_solves += res_->diagnostics.corrector_solves - solves0;
        ++res_->diagnostics.corrector_failures;
        ds *= 0.5;
        if (ds < o_.ds_min) {
          const int done = static_cast<int>(res_->diagnostics.backtracks.size());
          if (done < o_.max_backtracks && ring.size() >= 2) {
            // Resume from (done + 1) backtrack_steps points back (or the
            // oldest kept) with a shorter step: each attempt a new approach.
            const size_t back = static_cast<size_t>(o_.backtrack_steps) * (done + 1);
            const size_t keep = ring.size() > back + 1 ? ring.size() - back - 1 : 0;
            const Checkpoint ck = ring[keep];
            const double resume_ds = std::max(o_.ds_min, ck.ds * std::pow(0.7, done + 1));
            std::ostringstream m;
            m.precision(10);
            m << "step " << step_ << " at " << eng_->Param(cur) << ": step below ds_min: " << why
              << "; resumed from step " << ck.step << " at " << eng_->Param(ck.state)
              << " with ds " << resume_ds;
            res_->diagnostics.backtracks.push_back(m.str());
            PeriodicOrbit on;  // Rebuild reads the mesh and the collocation points
            on.mesh = ck.mesh;
            on.ncol = eng_->sys().ncol();
            on.points = eng_->sys().basis().kind;
            eng_->Rebuild(on);
            cur = ck.state;
            have_prev = false;
            ds = resume_ds;
            since_adapt = ck.since_adapt;
            step_ = ck.step;
            s_ = ck.s;
            res_->branch.points.resize(ck.points);
            res_->branch.special_points.resize(ck.special_points);
            res_->diagnostics.unexplained.resize(ck.unexplained);
            retries = 0;
            adapted_on_failure = false;
            ring.resize(keep + 1);
            continue;
          }
          res_->branch.points.back().type = PointType::kEndPoint;
          Stop(ContinuationStatus::kStepTooSmall, "step below ds_min: " + why, t0);
          return;
        }
        // The first failure after an accepted step also re-adapts the mesh
        // on the last orbit before the retry: a mesh point (on Radau points
        // a collocation point) that sits on a near-discontinuous layer of
        // the field, as where a tire is caught into sticking on a nearly
        // stopped wheel (the car's adhesion region is then ~1e-5 s thin),
        // makes Newton cycle on that one point at every smaller step; the
        // adapted mesh moves it (of 18 perturbed starts and first steps of
        // the car's branches at gamma = 5 and 10 deg, 6 stopped without
        // this, 2 with it).
        if (o_.adapt_every > 0 && !adapted_on_failure) {
          adapted_on_failure = true;
          Adapt(&cur);
          have_prev = false;
          since_adapt = 0;
        }
        continue;
      }
      double sigma_end = ds;
      // A parameter bound inside the step: locate it and end there.
      const double pn = eng_->Param(next), pc = eng_->Param(cur);
      int bound = 0;
      if (pn > o_.p_max || pn < o_.p_min) {
        const double pb = pn > o_.p_max ? o_.p_max : o_.p_min;
        bound = pn > o_.p_max ? 1 : -1;
        State at;
        double sg = ds, lo, hi;
        int its;
        std::string msg;
        const auto fn = [this, pb](const State& s) { return eng_->Param(s) - pb; };
        // LocateRoot leaves `at` empty when no trial corrected (e.g. its first
        // trial lands where the vector field is undefined): never read it then.
        const bool located =
            LocateRoot(eng_, o_, &res_->diagnostics, cur, next, ds, pc - pb, pn - pb, fn, false,
                       &at, &sg, &lo, &hi, &its, &msg);
        if (at.u.size() > 0 &&
            (located || std::abs(eng_->Param(at) - pb) <= 1e-9 * std::max(1.0, std::abs(pb)))) {
          next = at;
          sigma_end = sg;
          next.u[next.u.size() - 1] = pb;  // exact bound (within the location tolerance)
        } else {
          bound = 0;  // could not land on the bound: halve the step instead
          ds *= 0.5;
          if (ds < o_.ds_min) {
            Stop(ContinuationStatus::kStepTooSmall, "cannot land on the parameter bound", t0);
            return;
          }
          continue;
        }
      }
      if (stop_at_parent && !bound && CrossesParent(cur, next)) {
        // The last point before it is the branch's end; the parent's
        // period doubling between the two is where the branch ends.
        res_->branch.points.back().type = PointType::kEndPoint;
        // (Near it the doubled branch is a parabola in the parameter, both
        // sides of it on the same side of the parent's period doubling: the
        // step crosses it without bracketing its parameter.)
        char msg[320];
        std::snprintf(msg, sizeof msg,
                      "the period-doubled orbits come back to their parent's (traversed twice),"
                      " at a period doubling of the parent, in the step from p = %.10g, T = %.10g"
                      " to p = %.10g, T = %.10g (the half-period difference changes sign); the"
                      " branch ends before it",
                      pc, cur.u[eng_->nn()], eng_->Param(next), next.u[eng_->nn()]);
        Stop(ContinuationStatus::kRejoined, msg, t0);
        return;
      }
      std::vector<Found> found;
      const bool can_retry = retries < o_.max_unexplained_retries && 0.5 * ds >= o_.ds_min;
      const bool unexplained = Events(cur, next, sigma_end, can_retry, &found);
      if (unexplained && can_retry) {
        // A PD/LPC/NS whose stability change does not fit (or between
        // orbits with unreliable multipliers): retry the step smaller, as for
        // equilibria; a genuine point is then bracketed more tightly.
        ++retries;
        ++res_->diagnostics.unexplained_retries;
        ds *= 0.5;
        continue;
      }
      retries = 0;
      adapted_on_failure = false;
      Commit(&found);
      s_ += sigma_end;
      ++step_;
      ++res_->diagnostics.steps;
      if (!AddPoint(next, bound ? PointType::kEndPoint : PointType::kRegular, sigma_end)) {
        Stop(ContinuationStatus::kObserverStopped, "the observer stopped the run", t0);
        return;
      }
      if (bound) {
        Stop(bound > 0 ? ContinuationStatus::kReachedPMax : ContinuationStatus::kReachedPMin,
             bound > 0 ? "reached p_max" : "reached p_min", t0);
        return;
      }
      if (next.u[eng_->nn()] > o_.period_max) {
        res_->branch.points.back().type = PointType::kEndPoint;
        Stop(ContinuationStatus::kDiverged, "period above period_max (homoclinic orbit?)", t0);
        return;
      }
      if (Grow(next))
        ds = std::min(o_.ds_max, ds * o_.step_grow);
      else if (Shrink(next))
        ds = std::max(o_.ds_min, ds * o_.step_shrink);
      const bool had_trivial = cur.floquet.trivial_distance <= o_.trivial_tol;
      if (o_.quadratic_predictor) {
        curve = (cur.u - next.u + sigma_end * next.t) / (sigma_end * sigma_end);
        have_prev = true;
      }
      cur = next;
      // Lost trivial multiplier: adapt the mesh at once (the usual cause is
      // an under-resolved fast segment of the orbit), where the previous
      // orbit had it. Where that did not bring it back, the orbits that
      // follow keep the usual schedule (on the car's nearly vertical segment
      // at 488.5133 N m, gamma = 10 deg, with multipliers up to 1e10, 109 of
      // 176 adaptations re-adapted orbits whose previous adaptation had not
      // restored it, and none did).
      bool forced = false;
      if (o_.adapt_every > 0 && cur.floquet.trivial_distance > o_.trivial_tol && had_trivial) {
        since_adapt = o_.adapt_every;
        forced = true;
      }
      if (o_.adapt_every > 0 && ++since_adapt >= o_.adapt_every) {
        since_adapt = 0;
        // A mesh that already equidistributes the monitor is kept.
        if (forced || o_.adapt_above <= 0.0 ||
            MeshEquidistribution(eng_->sys().Unpack(cur.u, eng_->params())) >= o_.adapt_above) {
          Adapt(&cur);
          have_prev = false;
        } else {
          ++res_->diagnostics.adaptations_skipped;
        }
      }
      checkpoint();
    }
  }

 private:
  void Stop(ContinuationStatus st, const std::string& msg,
            std::chrono::steady_clock::time_point t0) {
    res_->status = st;
    res_->message = msg;
    auto& pts = res_->branch.points;
    if (!pts.empty() && pts.back().type == PointType::kEndPoint) {
      OrbitSpecialPoint sp;
      sp.type = PointType::kEndPoint;
      sp.test_name = "end_point";
      sp.point = pts.back();
      sp.index = static_cast<int>(pts.size()) - 1;
      sp.param_lo = sp.param_hi = sp.point.param;
      sp.s_lo = sp.s_hi = sp.point.s;
      sp.n_unstable_before = sp.n_unstable_after = sp.point.n_unstable;
      res_->branch.special_points.push_back(sp);
    }
    res_->diagnostics.wall_time +=
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }

  // Step control. Newton: by the iterations against target_iterations (one
  // stopped by the error estimate counts the iteration it saved, so that
  // the estimate leaves the step sizes as they were).
  // Chord: by the first contraction against target_contraction (it grows
  // like the step, while the number of chord iterations hardly changes
  // with it); a corrector that needed a new Jacobian keeps the step, one
  // that needed two or more shrinks it.
  bool Grow(const State& s) const {
    if (o_.chord) return s.refactors == 0 && s.contraction < o_.target_contraction / o_.step_grow;
    return s.newton_iterations + (s.estimated ? 1 : 0) < o_.target_iterations;
  }
  bool Shrink(const State& s) const {
    if (o_.chord) return s.refactors >= 2 || (s.refactors == 0 && s.contraction > o_.target_contraction);
    return s.newton_iterations + (s.estimated ? 1 : 0) > o_.target_iterations;
  }

  void Adapt(State* cur) {
    const SolveCounter count(&res_->diagnostics, &res_->diagnostics.adaptation_solves);
    const PeriodicOrbit o = eng_->sys().Unpack(cur->u, eng_->params());
    const PeriodicOrbit t = eng_->sys().Unpack(cur->t, eng_->params());
    // Equidistribution only: mesh points moved onto the switching crossings
    // (AdaptMesh with the field, as for the labelled orbits of the car) make
    // the branch stop at 544.59 N m on the car's front-wheel standstill
    // passage (gamma = 10 deg), where it gets through without.
    const PeriodicOrbit a = AdaptMesh(o);
    // Tangent profile on the new mesh by the same interpolation.
    PeriodicOrbit ta = a;
    for (int k = 0; k < a.num_nodes(); ++k) ta.profile.col(k) = t.Evaluate(a.NodeTime(k));
    eng_->Rebuild(a);
    State base;
    base.u = eng_->sys().Pack(a);
    base.t = eng_->sys().Pack(ta);
    base.t[base.t.size() - 2] = cur->t[cur->t.size() - 2];
    base.t[base.t.size() - 1] = cur->t[cur->t.size() - 1];
    base.t /= std::sqrt(eng_->Inner(base.t, base.t));
    // Corrected on the new mesh without a tangent and multipliers of its
    // own (FinishLight: the Jacobian stays the one at the interpolated
    // orbit, for the next step's chord iterations): the interpolated
    // tangent and the multipliers and test functions of the same orbit on
    // the old mesh (they differ by the discretisation error) go with it.
    State corrected;
    std::string why;
    // The re-correction fails at its first Newton step that does not
    // shrink (the old mesh is kept then): a re-correction that diverges
    // costs no more than two solves. (Of the 18 perturbed starts of the
    // car's branches at gamma = 5 and 10 deg, all get through with it as
    // without, with 4.5 % (10 deg) and 7 % (5 deg) fewer solves.)
    if (eng_->Step(base, 0.0, &corrected, false, &why, nullptr, !o_.chord, {.monotone = true})) {
      if (o_.chord) {
        corrected.t = base.t;
        corrected.floquet = cur->floquet;
        corrected.pd = cur->pd;
        corrected.lpc = cur->lpc;
        corrected.ns = cur->ns;
      }
      corrected.newton_iterations = cur->newton_iterations;
      corrected.contraction = cur->contraction;
      corrected.refactors = cur->refactors;
      *cur = corrected;
      ++res_->diagnostics.mesh_adaptations;
    } else {
      // Keep the old mesh.
      eng_->Rebuild(o);
    }
  }

  struct Found {
    double sigma;
    OrbitSpecialPoint sp;
    bool unexplained = false;
    bool located = true;  // false: a candidate dropped without location
    // A located PD/LPC/NS: the n_unstable change it explains (0 for others),
    // whether its own orbit's multipliers are reliable, and its message
    // before the judgement of its stability change (Reconcile).
    int expected_delta = 0;
    bool at_reliable = false;
    std::string located_message;
  };

  // Special points between a and b (sorted by arclength) into *found;
  // true if one of them is unexplained while a and b have reliable
  // multipliers (see Run: the step is then retried smaller when can_retry).
  // Only what is kept is located: a PD/LPC/NS whose n_unstable change
  // between a and b does not fit makes the step a retry (can_retry; the
  // step and its points are then discarded) before anything is located
  // (an NS is located first: a neutral saddle there is no candidate at
  // all), and one next to an unreliable orbit is dropped with its bracket,
  // not located (an NS only if a or b has a complex pair nearest
  // mu_i mu_j = 1).
  bool Events(const State& a, const State& b, double sigma_b, bool can_retry,
              std::vector<Found>* out) {
    std::vector<Found>& found = *out;
    found.clear();
    bool any_unexplained = false;
    const bool reliable = a.floquet.trivial_distance <= o_.trivial_tol &&
                          b.floquet.trivial_distance <= o_.trivial_tol;
    const int delta = b.floquet.n_unstable - a.floquet.n_unstable;
    // Unexplained whatever the location gives (before the located orbit's
    // own trivial multiplier is known).
    const auto mismatch = [&](const TestSpec& ts) {
      return ts.expected_delta > 0 && (std::abs(delta) != ts.expected_delta || !reliable);
    };
    for (const TestSpec& ts : tests_)
      if (can_retry && reliable && ts.type != PointType::kNeimarkSacker && mismatch(ts) &&
          ts.value(a) * ts.value(b) < 0.0)
        return true;
    // Two or more PD/LPC/NS candidates in a step next to an unreliable
    // orbit, once its retries are spent: where the split mesh gives both
    // ends the same n_unstable (an excursion of the stability within the
    // step, which no estimate between the branch's points can see; the car
    // at 5 deg near 463.520866 N m on the 0.85 ds path, where the step's end
    // has its trivial multiplier off by 0.017), they are located and judged
    // as between reliable orbits (Reconcile), by the split mesh's counts.
    Ends ends{{a.floquet.n_unstable, false}, {b.floquet.n_unstable, false}};
    bool judged = reliable;
    if (!reliable && !can_retry && o_.reconcile_split >= 2) {
      int candidates = 0;
      for (const TestSpec& ts : tests_)
        if (ts.expected_delta > 0 && ts.value(a) * ts.value(b) < 0.0) ++candidates;
      judged = candidates >= 2 && SplitCount(a, &ends.a) && SplitCount(b, &ends.b) &&
               ends.a.n == ends.b.n;
    }
    for (const TestSpec& ts : tests_) {
      const double ga = ts.value(a), gb = ts.value(b);
      if (!(ga * gb < 0.0)) continue;
      if (!judged && mismatch(ts)) {
        // An NS only where a or b has its pair nearest mu_i mu_j = 1 complex.
        if (ts.type != PointType::kNeimarkSacker ||
            NsPairIsComplex(a.floquet.multipliers, a.floquet.trivial_index) ||
            NsPairIsComplex(b.floquet.multipliers, b.floquet.trivial_index))
          found.push_back(Unlocated(ts, a, b, sigma_b));
        continue;
      }
      State at;
      double sg = sigma_b, lo = 0, hi = sigma_b;
      int its = 0;
      std::string msg;
      bool conv =
          LocateRoot(eng_, o_, &res_->diagnostics, a, b, sigma_b, ga, gb, ts.value,
                     ts.needs_floquet, &at, &sg, &lo, &hi, &its, &msg);
      if (its == 0 || at.u.size() == 0) {
        // No trial corrected (the car's front-wheel standstill passages at
        // 5 deg on the 0.7 ds path, where the wheel speed's minimum crosses
        // zero). A PD/LPC/NS is dropped, saying so; a nonsmooth event is
        // still one, reported at the end of the step nearer the crossing.
        const std::string why = "location failed" + (msg.empty() ? std::string() : ": " + msg);
        if (ts.expected_delta > 0) {
          found.push_back(Unlocated(ts, a, b, sigma_b, why + " (not located)"));
          continue;
        }
        const bool at_a = std::abs(ga) <= std::abs(gb);
        at = at_a ? a : b;
        sg = at_a ? 0.0 : sigma_b;
        lo = 0.0;
        hi = sigma_b;
        conv = false;
        msg = why + "; the orbit at the " + (at_a ? "start" : "end") +
              " of the step, the nearer one by the test function";
      }
      if (ts.type == PointType::kNeimarkSacker &&
          !NsPairIsComplex(at.floquet.multipliers, at.floquet.trivial_index))
        continue;  // neutral saddle of the Poincare map
      OrbitSpecialPoint sp;
      sp.type = ts.type;
      sp.test_name = ts.name;
      sp.status = conv ? SpecialPointStatus::kConverged : SpecialPointStatus::kGuess;
      sp.point = eng_->MakePoint(at, true);
      sp.point.type = ts.type;
      sp.point.step = step_ + 1;
      sp.point.s = s_ + sg;
      sp.point.ds = sg;
      sp.tangent = at.t;
      const double pa = eng_->Param(a), pb = eng_->Param(b);
      const double plo = pa + (pb - pa) * (lo / sigma_b), phi = pa + (pb - pa) * (hi / sigma_b);
      sp.param_lo = std::min(plo, phi);
      sp.param_hi = std::max(plo, phi);
      sp.s_lo = s_ + lo;
      sp.s_hi = s_ + hi;
      sp.test_value = ts.value(at);
      sp.n_unstable_before = a.floquet.n_unstable;
      sp.n_unstable_after = b.floquet.n_unstable;
      sp.delta_unstable = sp.n_unstable_after - sp.n_unstable_before;
      sp.location_iterations = its;
      sp.message = msg;
      bool unexplained = false;
      std::string located_message;
      // A located fold whose own trivial multiplier is off (the split of
      // its double multiplier 1) is judged by the mean of the pair
      // (FoldPairDistance). (Retrying it with smaller steps, as before,
      // re-located the same fold to 1e-10 N m on the car at gamma = 10 deg,
      // 3 retries for nothing.)
      double at_off = at.floquet.trivial_distance;
      if (ts.type == PointType::kFoldOfCycles && at_off > o_.trivial_tol) {
        Complex m1, m2;
        const double pair = FoldPairDistance(at.floquet.multipliers, &m1, &m2);
        if (pair <= o_.trivial_tol) {
          at_off = pair;
          std::ostringstream m;
          if (!sp.message.empty()) m << sp.message << "; ";
          // (A split into a complex pair 1 +- i eps shows its imaginary parts.)
          const auto put = [&m](Complex z) {
            m << z.real();
            if (z.imag() != 0.0) m << (z.imag() > 0.0 ? "+" : "-") << std::abs(z.imag()) << "i";
          };
          m << "the fold's double multiplier 1 is split to ";
          put(m1);
          m << ", ";
          put(m2);
          m << " (the trivial multiplier off by " << at.floquet.trivial_distance
            << "): the mean of the two, off by " << pair << ", is within trivial_tol";
          sp.message = m.str();
        }
      }
      located_message = sp.message;
      if (ts.expected_delta > 0 &&
          (std::abs(sp.delta_unstable) != ts.expected_delta || !reliable ||
           at_off > o_.trivial_tol)) {
        std::ostringstream m;
        if (!sp.message.empty()) m << sp.message << "; ";
        m << "n_unstable changes by " << sp.delta_unstable << " (expected +-" << ts.expected_delta
          << ")";
        if (!reliable || at_off > o_.trivial_tol)
          m << ", trivial multiplier off by up to "
            << std::max({a.floquet.trivial_distance, b.floquet.trivial_distance,
                         at.floquet.trivial_distance})
            << " (above trivial_tol)";
        sp.message = m.str();
        unexplained = true;
        // Only a mismatch between reliable orbits is worth a smaller step:
        // next to an unreliable orbit the test functions change sign at
        // random, and halving the step for each such change collapses the
        // step (gamma = 5 deg: ds ~ 1e-7 for thousands of steps); the mesh
        // adaptation, not the step, restores the multipliers.
        if (reliable) any_unexplained = true;
      }
      found.push_back({sg, std::move(sp), unexplained, true, std::max(ts.expected_delta, 0),
                       at_off <= o_.trivial_tol, located_message});
      if (any_unexplained && can_retry) return true;  // the step is retried
    }
    std::sort(found.begin(), found.end(),
              [](const Found& x, const Found& y) { return x.sigma < y.sigma; });
    if (judged && !can_retry && Reconcile(a, b, sigma_b, ends, &found)) {
      any_unexplained = false;
      for (const Found& f : found) any_unexplained = any_unexplained || (f.unexplained && f.located);
    }
    return any_unexplained;
  }

  // Two or more located PD/LPC/NS in one step change n_unstable between a
  // and b by the sum of their changes (on the car's folds at 5 deg near
  // 463.5216 N m a multiplier passes through +1 at the fold and through -1
  // 0.01 s of period later, within one step however halved: n_unstable is
  // the same at both ends). Then each is judged by the stability between
  // them: n_unstable of orbits corrected at the midpoints between
  // consecutive ones (sorted by arclength). Where a midpoint's own
  // multipliers are unreliable, its n_unstable is that of
  // SplitMeshMultipliers(reconcile_split), which must have the trivial
  // multiplier within trivial_tol; and a located point whose own orbit's
  // multipliers are unreliable (its test function's zero is then not where
  // the multiplier is on the circle) is located again, between the
  // midpoints next to it, where the crossing multiplier of the split mesh
  // is on the circle, and typed by it (at 5 deg near 463.52087 N m a
  // multiplier falls from 45 to -62 within a step, through +1 and -1 a few
  // 1e-4 s of period apart, where the branch's trivial multiplier is off by
  // 0.16 to 0.57). Only the judgement changes, not the step (this runs after
  // the step's retries, when a mismatch no longer makes it retry: the path
  // is the same). True if it judged them.
  // n_unstable at a step's ends, each by its own multipliers or (by_split)
  // by the split mesh's where they are unreliable.
  struct Count {
    int n = 0;
    bool by_split = false;
  };
  struct Ends {
    Count a, b;
  };

  // *c from s's own multipliers where reliable, else from
  // SplitMeshMultipliers(reconcile_split) if its trivial multiplier is
  // within trivial_tol; false if neither.
  bool SplitCount(const State& s, Count* c) {
    c->n = s.floquet.n_unstable;
    c->by_split = false;
    if (s.floquet.trivial_distance <= o_.trivial_tol) return true;
    if (o_.reconcile_split < 2) return false;
    const FloquetResult f = SplitMeshMultipliers(vf_, Orbit(s), o_.reconcile_split, o_.tol_stability);
    if (!f.ok || f.trivial_distance > o_.trivial_tol) return false;
    c->n = f.n_unstable;
    c->by_split = true;
    return true;
  }

  bool Reconcile(const State& a, const State& b, double sigma_b, const Ends& ends,
                 std::vector<Found>* found) {
    std::vector<Found*> located;
    for (Found& f : *found)
      if (f.located && f.expected_delta > 0) located.push_back(&f);
    if (located.size() < 2) return false;
    const int split = o_.reconcile_split;
    const size_t m = located.size();
    // The brackets' ends (a, the midpoints, b) at their sigma, with n_unstable.
    std::vector<State> end(m + 1);
    std::vector<double> sig(m + 1);
    std::vector<int> n(m + 1);
    std::vector<bool> by_split(m + 1, false);
    end[0] = a, sig[0] = 0.0, n[0] = ends.a.n, by_split[0] = ends.a.by_split;
    end[m] = b, sig[m] = sigma_b, n[m] = ends.b.n, by_split[m] = ends.b.by_split;
    for (size_t i = 1; i < m; ++i) {
      std::string why;
      sig[i] = 0.5 * (located[i - 1]->sigma + located[i]->sigma);
      {
        const SolveCounter count(&res_->diagnostics, &res_->diagnostics.location_solves);
        if (!eng_->Step(a, sig[i], &end[i], false, &why)) return false;
      }
      Count c;
      if (!SplitCount(end[i], &c)) return false;
      n[i] = c.n;
      by_split[i] = c.by_split;
    }
    for (size_t i = 0; i < m; ++i) {
      Found& f = *located[i];
      const int delta = n[i + 1] - n[i];
      std::string relocated;
      if (!f.at_reliable && split >= 2 && std::abs(delta) == f.expected_delta)
        relocated =
            Relocate(a, end[i], sig[i], end[i + 1], sig[i + 1], std::max(n[i], n[i + 1]), &f);
      f.sp.n_unstable_before = n[i];
      f.sp.n_unstable_after = n[i + 1];
      f.sp.delta_unstable = delta;
      f.unexplained = std::abs(delta) != f.expected_delta || !f.at_reliable;
      std::ostringstream msg;
      if (!f.located_message.empty()) msg << f.located_message << "; ";
      msg << m << " in one step: n_unstable " << n[i] << " -> " << n[i + 1]
          << " by the orbits corrected between them";
      if (by_split[i] || by_split[i + 1])
        msg << " (where their own multipliers are unreliable, on the mesh split " << split
            << " times)";
      if (std::abs(delta) != f.expected_delta) msg << " (expected +-" << f.expected_delta << ")";
      if (!relocated.empty()) msg << "; " << relocated;
      if (!f.at_reliable)
        msg << "; its own trivial multiplier off by " << f.sp.point.trivial_distance
            << " (above trivial_tol)";
      f.sp.message = msg.str();
    }
    return true;
  }

  PeriodicOrbit Orbit(const State& s) { return eng_->sys().Unpack(s.u, eng_->params()); }

  // Locates *f again between lower (at sigma lo from a) and upper (at hi)
  // where ln|mu_k| of SplitMeshMultipliers(reconcile_split) is zero (see
  // Reconcile). On success *f is the located point, with those multipliers
  // as its multipliers_estimated, and at_reliable; the returned text says
  // what was done (or why not).
  std::string Relocate(const State& a, const State& lower, double lo, const State& upper,
                       double hi, int k, Found* f) {
    const int split = o_.reconcile_split;
    FloquetResult fl, fu, fat;
    const auto g = [&](const State& s) {
      FloquetResult r;
      return SplitCrossing(vf_, Orbit(s), k, split, o_.tol_stability, &r);
    };
    const double gl = SplitCrossing(vf_, Orbit(lower), k, split, o_.tol_stability, &fl);
    const double gu = SplitCrossing(vf_, Orbit(upper), k, split, o_.tol_stability, &fu);
    std::ostringstream m;
    if (!(gl * gu < 0.0)) {
      m << "not located again: ln|mu_" << k << "| on the mesh split " << split << " times is "
        << gl << " and " << gu << " at the ends of its bracket";
      return m.str();
    }
    State at;
    double sg = hi, blo = lo, bhi = hi;
    int its = 0;
    std::string why;
    const bool conv = LocateRoot(eng_, o_, &res_->diagnostics, a, upper, hi, gl, gu, g, false, &at,
                                 &sg, &blo, &bhi, &its, &why, lo, lo > 0.0 ? &lower : nullptr);
    if (its == 0 || at.u.size() == 0) {
      m << "not located again (" << (why.empty() ? std::string("no trial corrected") : why) << ")";
      return m.str();
    }
    OrbitSpecialPoint& sp = f->sp;
    OrbitPoint pt = eng_->MakePoint(at, true);
    const double test = SplitCrossing(vf_, pt.orbit, k, split, o_.tol_stability, &fat);
    if (!(fat.trivial_distance <= o_.trivial_tol)) {
      m << "not located again: on the mesh split " << split
        << " times the located orbit's trivial multiplier is off by " << fat.trivial_distance;
      return m.str();
    }
    const PointType type = CircleCrossingType(fat.multipliers[k]);
    if ((type == PointType::kNeimarkSacker) != (f->expected_delta == 2)) {
      m << "not located again: the multiplier on the circle there, " << fat.multipliers[k]
        << ", is not " << (f->expected_delta == 2 ? "one of a complex pair" : "real");
      return m.str();
    }
    m << "located again on the multipliers of the mesh split " << split << " times (ln|mu_" << k
      << "| = " << test << ")";
    if (type != sp.type) m << ", where the multiplier on the circle makes it " << ToString(type);
    if (!why.empty()) m << "; " << why;
    const double pa = eng_->Param(a), pb = eng_->Param(upper);
    const double plo = pa + (pb - pa) * (blo / hi), phi = pa + (pb - pa) * (bhi / hi);
    sp.type = type;
    sp.test_name = type == PointType::kFoldOfCycles     ? "fold_of_cycles"
                   : type == PointType::kPeriodDoubling ? "period_doubling"
                                                        : "neimark_sacker";
    sp.status = conv ? SpecialPointStatus::kConverged : SpecialPointStatus::kGuess;
    sp.point = std::move(pt);
    sp.point.type = type;
    sp.point.step = step_ + 1;
    sp.point.s = s_ + sg;
    sp.point.ds = sg;
    sp.point.multipliers_estimated = fat.multipliers;
    sp.point.n_unstable_estimated = -1;  // on the circle
    sp.tangent = at.t;
    sp.param_lo = std::min(plo, phi);
    sp.param_hi = std::max(plo, phi);
    sp.s_lo = s_ + blo;
    sp.s_hi = s_ + bhi;
    sp.test_value = test;
    sp.location_iterations += its;
    f->sigma = sg;
    f->at_reliable = true;
    return m.str();
  }

  // A PD/LPC/NS candidate next to an unreliable orbit, not located: its
  // bracket (a, b) and why it is dropped.
  Found Unlocated(const TestSpec& ts, const State& a, const State& b, double sigma_b,
                  const std::string& reason = "") {
    Found f;
    f.sigma = sigma_b;
    f.unexplained = true;
    f.located = false;
    f.sp.type = ts.type;
    f.sp.test_name = ts.name;
    f.sp.status = SpecialPointStatus::kGuess;
    f.sp.param_lo = std::min(eng_->Param(a), eng_->Param(b));
    f.sp.param_hi = std::max(eng_->Param(a), eng_->Param(b));
    f.sp.n_unstable_before = a.floquet.n_unstable;
    f.sp.n_unstable_after = b.floquet.n_unstable;
    f.sp.delta_unstable = f.sp.n_unstable_after - f.sp.n_unstable_before;
    std::ostringstream m;
    if (!reason.empty())
      m << reason;
    else
      m << "n_unstable changes by " << f.sp.delta_unstable << " (expected +-" << ts.expected_delta
        << "), trivial multiplier off by up to "
        << std::max(a.floquet.trivial_distance, b.floquet.trivial_distance)
        << " (above trivial_tol; not located)";
    f.sp.message = m.str();
    const int n = eng_->nn();
    f.sp.point.period = b.u[n];  // for the message
    f.sp.point.param = eng_->Param(b);
    return f;
  }

  // Records the found points; unexplained ones (after the retries) are not
  // special points: they go to the diagnostics with their reason.
  void Commit(std::vector<Found>* found_list) {
    for (Found& f : *found_list) {
      if (f.unexplained) {
        std::ostringstream m;
        if (f.located)
          m << ToString(f.sp.type) << " candidate at " << f.sp.point.param << " (period "
            << f.sp.point.period << ")";
        else {
          const auto prec = m.precision(10);  // a bracket, however short
          m << ToString(f.sp.type) << " candidate between " << f.sp.param_lo << " and "
            << f.sp.param_hi;
          m.precision(prec);
          m << " (period at the step's end " << f.sp.point.period << ")";
        }
        m << " not reported: " << f.sp.message;
        res_->diagnostics.unexplained.push_back(m.str());
        continue;
      }
      res_->branch.points.push_back(f.sp.point);
      f.sp.index = static_cast<int>(res_->branch.points.size()) - 1;
      res_->branch.special_points.push_back(std::move(f.sp));
    }
  }

  // u(tau) - u(tau + 1/2) of the state's orbit at kHalfPoints points of
  // [0, 1/2): zero where the orbit is one of period T/2 traversed twice.
  static constexpr int kHalfPoints = 64;
  MatrixXd HalfPeriodDifference(const State& s) const {
    const PeriodicOrbit o = eng_->sys().Unpack(s.u, eng_->params());
    MatrixXd w(o.profile.rows(), kHalfPoints);
    for (int i = 0; i < kHalfPoints; ++i) {
      const double tau = 0.5 * i / kHalfPoints;
      w.col(i) = o.Evaluate(tau) - o.Evaluate(tau + 0.5);
    }
    return w;
  }

  // Whether the step from cur to next of a period-doubled branch crosses
  // its parent branch (the parent's orbit traversed twice, at another of its
  // period doublings: a branch point of the doubled system, where the
  // doubled orbits meet the parent's). The branch goes on through it along
  // the same orbits shifted by half a period, back to where it started, and
  // then round again; across it their half-period difference changes sign
  // (or, should the step land on the parent's orbit, vanishes). On the
  // crossings seen (the car at 10 and 15 deg, the Rossler bubble) it turns
  // round whole: cos -1 between the two; a step over which it merely turns
  // by more than 90 degrees (cos > -1/2) is not taken for one.
  bool CrossesParent(const State& cur, const State& next) {
    const MatrixXd a = HalfPeriodDifference(cur), b = HalfPeriodDifference(next);
    const double na = a.norm(), nb = b.norm();
    half_max_ = std::max({half_max_, na, nb});
    if (!(half_max_ > 0.0)) return false;
    return (a.array() * b.array()).sum() < -0.5 * na * nb || nb <= 1e-6 * half_max_;
  }

  const VectorField& vf_;
  Engine* eng_;
  PeriodicOptions o_;
  OrbitObserver obs_;
  PeriodicResult* res_;
  std::vector<TestSpec> tests_;
  int step_ = 0;
  double s_ = 0.0;
  double half_max_ = 0.0;

 public:
  // SwitchAtPeriodDoubling's branches end where they come back to their
  // parent (ContinuationStatus::kRejoined).
  bool stop_at_parent = false;
};

// Validates the options and the orbit (`what` names it in the message);
// returns the continuation parameter's index.
int ValidateRun(const VectorField& vf, const PeriodicOptions& options, const PeriodicOrbit& orbit,
                const char* what) {
  ValidateOptions(options);
  const int pidx = ResolveParam(vf, options);
  try {
    orbit.Validate(vf.dim(), vf.num_params());
  } catch (const std::invalid_argument& e) {
    Invalid(std::string(what) + "." + e.what());
  }
  return pidx;
}

void InitBranch(const VectorField& vf, int pidx, PeriodicResult* r) {
  r->branch.param_index = pidx;
  r->branch.state_names = vf.states();
  r->branch.param_names = vf.params();
  r->branch.switching_names = vf.switching_names();
}

// Runs from a "virtual" point (u0, t0) that need not be a solution (a Hopf
// point, a PD point of the doubled orbit): the first step has length |ds|.
PeriodicResult RunFromSeed(const VectorField& vf, const PeriodicOrbit& seed,
                           const MatrixXd& direction, int pidx, const PeriodicOptions& o,
                           const OrbitObserver& obs, bool stop_at_parent = false) {
  PeriodicResult r;
  InitBranch(vf, pidx, &r);
  const auto t0 = std::chrono::steady_clock::now();
  Engine eng(vf, pidx, seed, o, &r.diagnostics);
  State a;
  a.u = eng.sys().Pack(seed);
  a.t = VectorXd::Zero(a.u.size());
  a.t.head(eng.nn()) = Eigen::Map<const VectorXd>(direction.data(), eng.nn());
  a.t /= std::sqrt(eng.Inner(a.t, a.t));
  State first;
  std::string why;
  double ds = std::abs(o.ds);
  bool ok = false;
  while (ds >= o.ds_min) {
    if (eng.Step(a, ds, &first, false, &why)) {
      ok = true;
      break;
    }
    ++r.diagnostics.corrector_failures;
    ds *= 0.5;
  }
  r.diagnostics.wall_time +=
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!ok) {
    r.status = ContinuationStatus::kStartFailed;
    r.message = "no orbit found along the start direction: " + why;
    return r;
  }
  Runner run(vf, &eng, o, obs, &r);
  run.stop_at_parent = stop_at_parent;
  run.Run(first, ds);
  return r;
}

}  // namespace

bool PeriodicOptions::IsValid(std::string* error) const {
  const auto fail = [&](const char* what) {
    if (error) *error = what;
    return false;
  };
  if (ntst < 1) return fail("ntst must be >= 1");
  if (ncol < 1 || ncol > 7) return fail("ncol must lie in [1, 7]");
  if (!(std::isfinite(ds_min) && ds_min > 0.0)) return fail("ds_min must be finite and > 0");
  if (!(std::isfinite(ds_max) && ds_max >= ds_min)) return fail("ds_max must be finite and >= ds_min");
  if (!(std::abs(ds) >= ds_min && std::abs(ds) <= ds_max)) return fail("|ds| must lie in [ds_min, ds_max]");
  if (std::isnan(p_min) || std::isnan(p_max) || !(p_min < p_max)) return fail("p_min must be < p_max");
  if (max_steps < 0) return fail("max_steps must be >= 0");
  if (threads < 1 || threads > 64) return fail("threads must lie in [1, 64]");
  if (!(period_max > 0.0)) return fail("period_max must be > 0");
  if (!(period_weight >= 0.0 && std::isfinite(period_weight))) return fail("period_weight must be >= 0");
  if (!(param_weight >= 0.0 && std::isfinite(param_weight))) return fail("param_weight must be >= 0");
  if (max_newton_iterations < 1) return fail("max_newton_iterations must be >= 1");
  if (phase_component < -1) return fail("phase_component must be -1 (integral) or a state index");
  if (!(newton_tol > 0.0)) return fail("newton_tol must be > 0");
  if (!(chord_contraction > 0.0 && chord_contraction < 1.0)) return fail("chord_contraction must lie in (0, 1)");
  if (!(residual_tol > 0.0)) return fail("residual_tol must be > 0");
  if (target_iterations < 1) return fail("target_iterations must be >= 1");
  if (!(target_contraction > 0.0 && target_contraction < 1.0)) return fail("target_contraction must lie in (0, 1)");
  if (!(step_grow >= 1.0)) return fail("step_grow must be >= 1");
  if (!(step_shrink > 0.0 && step_shrink <= 1.0)) return fail("step_shrink must lie in (0, 1]");
  if (!(max_angle > 0.0)) return fail("max_angle must be > 0");
  if (!(tol_stability >= 0.0)) return fail("tol_stability must be >= 0");
  if (!(product_floquet_above > 1.0)) return fail("product_floquet_above must be > 1");
  if (!(trivial_tol > 0.0)) return fail("trivial_tol must be > 0");
  if (max_unexplained_retries < 0) return fail("max_unexplained_retries must be >= 0");
  if (reconcile_split < 0 || reconcile_split == 1) return fail("reconcile_split must be 0 or >= 2");
  if (max_backtracks < 0) return fail("max_backtracks must be >= 0");
  if (backtrack_steps < 1) return fail("backtrack_steps must be >= 1");
  if (!(location_tol > 0.0)) return fail("location_tol must be > 0");
  if (max_location_steps < 1) return fail("max_location_steps must be >= 1");
  if (adapt_every < 0) return fail("adapt_every must be >= 0");
  if (!(adapt_above >= 0.0) || !std::isfinite(adapt_above)) return fail("adapt_above must be >= 0 (finite)");
  return true;
}

PeriodicOrbit OrbitFromHopf(const HopfResult& hopf, double amplitude, int ntst, int ncol,
                            CollocationPoints points) {
  if (hopf.status != HopfStatus::kConverged || !(hopf.omega > 0.0) ||
      hopf.eigenvector.size() != hopf.x.size())
    Invalid("hopf must be a converged HopfResult with omega > 0 and its eigenvector");
  if (!std::isfinite(amplitude)) Invalid("amplitude must be finite");
  if (ntst < 1) Invalid("ntst must be >= 1");
  if (ncol < 1 || ncol > 7) Invalid("ncol must lie in [1, 7]");
  PeriodicOrbit o;
  o.mesh = UniformMesh(ntst);
  o.ncol = ncol;
  o.points = points;
  o.period = 2.0 * std::numbers::pi / hopf.omega;
  o.params = hopf.params;
  o.profile.resize(hopf.x.size(), ntst * ncol + 1);
  for (int k = 0; k < o.profile.cols(); ++k) {
    const double th = 2.0 * std::numbers::pi * o.NodeTime(k);
    o.profile.col(k) = hopf.x + amplitude * (hopf.eigenvector.real() * std::cos(th) -
                                             hopf.eigenvector.imag() * std::sin(th));
  }
  return o;
}

PeriodicResult ContinueOrbitsFromHopf(const VectorField& vf, const HopfResult& hopf,
                                      const PeriodicOptions& options,
                                      const OrbitObserver& observer) {
  ValidateOptions(options);
  const int pidx = ResolveParam(vf, options);
  if (hopf.x.size() != vf.dim() || hopf.params.size() != vf.num_params())
    Invalid("hopf: sizes do not match the vector field");
  const PeriodicOrbit seed = OrbitFromHopf(hopf, 0.0, options.ntst, options.ncol, options.points);
  const PeriodicOrbit dir = OrbitFromHopf(hopf, 1.0, options.ntst, options.ncol, options.points);
  MatrixXd direction = dir.profile - seed.profile;
  return RunFromSeed(vf, seed, direction, pidx, options, observer);
}

PeriodicResult ContinuePeriodicOrbits(const VectorField& vf, const PeriodicOrbit& start,
                                      const PeriodicOptions& options,
                                      const OrbitObserver& observer) {
  const int pidx = ValidateRun(vf, options, start, "start");
  const double p0 = start.params[pidx];
  if (p0 < options.p_min || p0 > options.p_max) Invalid("start: parameter outside [p_min, p_max]");
  PeriodicResult r;
  InitBranch(vf, pidx, &r);
  const auto t0 = std::chrono::steady_clock::now();
  Engine eng(vf, pidx, start, options, &r.diagnostics);
  State s;
  std::string why;
  std::string why_param;
  const double sign = options.ds >= 0 ? 1.0 : -1.0;
  const bool at_param = eng.Start(eng.sys().Pack(start), sign, &s, &why_param);
  r.diagnostics.started_at_fixed_period = !at_param;
  if (!at_param && !eng.Start(eng.sys().Pack(start), sign, &s, &why, true)) {
    why = why_param + "; at fixed period: " + why;
    r.status = ContinuationStatus::kStartFailed;
    r.message = "start orbit did not converge: " + why;
    return r;
  }
  r.diagnostics.wall_time +=
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  Runner run(vf, &eng, options, observer, &r);
  run.Run(s, options.ds);
  return r;
}

PeriodicResult SwitchAtPeriodDoubling(const VectorField& vf, const OrbitSpecialPoint& pd,
                                      const PeriodicOptions& options,
                                      const OrbitObserver& observer) {
  ValidateOptions(options);
  const int pidx = ResolveParam(vf, options);
  if (pd.type != PointType::kPeriodDoubling) Invalid("pd must be a period-doubling point");
  const PeriodicOrbit& o = pd.point.orbit;
  try {
    o.Validate(vf.dim(), vf.num_params());
  } catch (const std::invalid_argument& e) {
    Invalid(std::string("pd.point.orbit.") + e.what());
  }
  const int n = vf.dim();
  // Floquet eigenfunction of -1: null vector of A* + mu B* at mu = -1.
  CollocationSystem sys(vf, pidx, o.mesh, o.ncol, o.points);
  const VectorXd u = sys.Pack(o);
  PeriodicResult fail;
  InitBranch(vf, pidx, &fail);
  fail.status = ContinuationStatus::kBranchSwitchFailed;
  switch (internal::FactorAtOrbit(sys, u, o.params, false)) {
    case internal::OrbitFactor::kOk: break;
    case internal::OrbitFactor::kUndefined:
      fail.message = "the vector field is undefined on the PD orbit";
      return fail;
    case internal::OrbitFactor::kFailed:
      fail.message = "singular collocation system at the PD orbit";
      return fail;
  }
  const MatrixXd mono = sys.Monodromy();
  Eigen::JacobiSVD<MatrixXd> svd(mono + MatrixXd::Identity(n, n), Eigen::ComputeFullV);
  const VectorXd v0 = svd.matrixV().col(n - 1);
  const MatrixXd phi = sys.EigenFunction(v0, -1.0);
  // The doubled orbit on 2 ntst intervals.
  const int nt = o.ntst(), m = o.ncol, nodes = o.num_nodes();
  PeriodicOrbit d;
  d.ncol = m;
  d.points = o.points;
  d.period = 2.0 * o.period;
  d.params = o.params;
  d.mesh.resize(2 * nt + 1);
  d.mesh.head(nt + 1) = 0.5 * o.mesh;
  d.mesh.tail(nt) = 0.5 + 0.5 * o.mesh.tail(nt).array();
  d.mesh[2 * nt] = 1.0;
  d.profile.resize(n, 2 * nt * m + 1);
  d.profile.leftCols(nodes) = o.profile;
  d.profile.rightCols(nodes - 1) = o.profile.rightCols(nodes - 1);
  MatrixXd dir(n, 2 * nt * m + 1);
  dir.leftCols(nodes) = phi;
  dir.rightCols(nodes - 1) = -phi.rightCols(nodes - 1);
  PeriodicResult r = RunFromSeed(vf, d, dir, pidx, options, observer, true);
  if (r.status == ContinuationStatus::kStartFailed) r.status = ContinuationStatus::kBranchSwitchFailed;
  return r;
}

OrbitCorrection CorrectOrbit(const VectorField& vf, const PeriodicOrbit& orbit,
                             const PeriodicOptions& options, OrbitConstraint constraint) {
  const int pidx = ValidateRun(vf, options, orbit, "orbit");
  OrbitCorrection c;
  PeriodicDiagnostics diag;
  Engine eng(vf, pidx, orbit, options, &diag);
  State s;
  std::string why;
  if (!eng.Start(eng.sys().Pack(orbit), 1.0, &s, &why, constraint == OrbitConstraint::kPeriod)) {
    c.message = "correction did not converge: " + why;
    return c;
  }
  c.point = eng.MakePoint(s, true);
  c.ok = true;
  c.message = "ok";
  return c;
}

int LocateEstimatedStabilityChanges(const VectorField& vf, PeriodicBranch* branch,
                                    const PeriodicOptions& options, int split,
                                    std::vector<std::string>* messages) {
  if (branch == nullptr) Invalid("branch must not be null");
  if (split < 2) Invalid("split must be >= 2");
  std::vector<OrbitPoint>& pts = branch->points;
  const auto note = [&](const EstimatedStabilityChange& c, const std::string& m) {
    if (messages == nullptr) return;
    std::ostringstream os;
    os.precision(10);
    // (On a steep segment the parameter hardly moves: the periods say where.)
    os << "stability change " << c.n_unstable_before << " -> " << c.n_unstable_after
       << " between the orbits at " << pts[c.before].param << " (period " << pts[c.before].period
       << ") and " << pts[c.at].param << " (period " << pts[c.at].period << "): " << m;
    messages->push_back(os.str());
  };
  const std::vector<EstimatedStabilityChange> changes = EstimatedStabilityChanges(*branch);
  int located = 0;
  // From the last: an inserted point shifts only the indices after it.
  for (auto c = changes.rbegin(); c != changes.rend(); ++c) {
    const int nb = c->n_unstable_before, na = c->n_unstable_after;
    const int delta = std::abs(na - nb);
    if (delta != 1 && delta != 2) {
      note(*c, "not located (n_unstable changes by more than one multiplier or pair)");
      continue;
    }
    // The multiplier that crosses: the max(nb, na)-th non-trivial one by
    // modulus (index 0 is the trivial one) lies outside the circle on the
    // unstable side and inside on the other.
    const int k = std::max(nb, na);
    if (k >= vf.dim()) {
      note(*c, "not located (n_unstable out of range)");
      continue;
    }
    // ln|mu_k| on the mesh split `times` times (NaN where not computed).
    const auto crossing = [&](const PeriodicOrbit& o, FloquetResult* f, int times) {
      return SplitCrossing(vf, o, k, times, options.tol_stability, f);
    };
    // The pair of consecutive points where that multiplier crosses (the
    // points between before and at, if any, are of unknown stability: their
    // estimate is not settled, but its sign is what the location follows;
    // a PD, LPC or NS point among them, on the circle already, is skipped).
    FloquetResult fat;
    int ia = -1, ib = -1, last = -1;
    double ga = std::numeric_limits<double>::quiet_NaN(), prev = ga;
    for (int i = c->before; i <= c->at; ++i) {
      if (i != c->before && i != c->at && IsCycleBifurcation(pts[i].type)) continue;
      const double gi = crossing(pts[i].orbit, &fat, split);
      if (last >= 0 && prev * gi < 0.0) {
        ia = last, ib = i;
        ga = prev;
        break;
      }
      prev = gi;
      last = i;
    }
    if (ia < 0) {
      note(*c, "not located (the multipliers on the split mesh do not bracket the crossing)");
      continue;
    }
    const OrbitPoint& a = pts[ia];
    const OrbitPoint& b = pts[ib];
    const int pidx = ValidateRun(vf, options, a.orbit, "orbit");
    if (pidx != branch->param_index) Invalid("options.param_index is not the branch's");
    PeriodicDiagnostics diag;
    Engine eng(vf, pidx, a.orbit, options, &diag);
    const auto g = [&](const State& s) {
      FloquetResult f;
      return crossing(eng.sys().Unpack(s.u, eng.params()), &f, split);
    };
    // The secant from a to b (on a's mesh), as the arclength direction.
    State sa, sb;
    sa.u = eng.sys().Pack(a.orbit);
    const VectorXd ub = eng.sys().Pack(OrbitOnMesh(b.orbit, a.orbit.mesh));
    const VectorXd d = ub - sa.u;
    const double len = std::sqrt(eng.Inner(d, d));
    if (!(len > 0.0) || !std::isfinite(len)) {
      note(*c, "not located (the two orbits coincide)");
      continue;
    }
    sa.t = d / len;
    std::string why;
    if (!eng.Step(sa, len, &sb, false, &why, &ub, false)) {
      note(*c, "not located (the later orbit does not correct on the earlier one's mesh: " + why +
                   ")");
      continue;
    }
    const double gb = g(sb);
    if (!(ga * gb < 0.0)) {
      note(*c, "not located (on the earlier orbit's mesh the later one's multipliers on the split"
               " mesh do not bracket the crossing)");
      continue;
    }
    State at;
    double sig = len, lo = 0.0, hi = len;
    int its = 0;
    std::string msg;
    const bool conv =
        LocateRoot(&eng, options, &diag, sa, sb, len, ga, gb, g, false, &at, &sig, &lo, &hi, &its,
                   &msg);
    if (its == 0 || at.u.size() == 0) {
      note(*c, "not located (" + (msg.empty() ? std::string("no trial corrected") : msg) + ")");
      continue;
    }
    OrbitSpecialPoint sp;
    sp.point = eng.MakePoint(at, true);
    const double test = crossing(sp.point.orbit, &fat, split);
    // The type by the multiplier on the circle at the located orbit (not by
    // the change's `through`, the multiplier nearest the circle at its side:
    // past a fold the one through +1 can be followed by one through -1
    // within a step of the branch, the car's near 463.5209 N m at 5 deg).
    const Complex mu = fat.multipliers[k];
    const bool pair = CircleCrossingType(mu) == PointType::kNeimarkSacker;
    if (pair != (delta == 2)) {
      std::ostringstream m;
      m << "not located (the multiplier on the circle at the located orbit, " << mu.real()
        << (mu.imag() < 0.0 ? "-" : "+") << std::abs(mu.imag()) << "i, is not "
        << (delta == 2 ? "one of a complex pair" : "real") << ")";
      note(*c, m.str());
      continue;
    }
    sp.type = CircleCrossingType(mu);
    sp.test_name = sp.type == PointType::kFoldOfCycles     ? "estimated_fold_of_cycles"
                   : sp.type == PointType::kPeriodDoubling ? "estimated_period_doubling"
                                                           : "estimated_neimark_sacker";
    sp.status = conv ? SpecialPointStatus::kConverged : SpecialPointStatus::kGuess;
    FloquetResult coarse;
    const double test_coarse = crossing(sp.point.orbit, &coarse, split / 2);
    sp.point.type = sp.type;
    sp.point.step = b.step;
    const double w = sig / len;
    sp.point.s = a.s + w * (b.s - a.s);
    sp.point.ds = b.ds * w;
    sp.point.multipliers_estimated = fat.multipliers;
    sp.point.n_unstable_estimated = -1;  // on the circle
    const double pa = a.param, pb = sb.u[sb.u.size() - 1];
    const double plo = pa + (pb - pa) * (lo / len), phi = pa + (pb - pa) * (hi / len);
    sp.param_lo = std::min(plo, phi);
    sp.param_hi = std::max(plo, phi);
    sp.s_lo = a.s + (lo / len) * (b.s - a.s);
    sp.s_hi = a.s + (hi / len) * (b.s - a.s);
    sp.test_value = test;
    sp.n_unstable_before = nb;
    sp.n_unstable_after = na;
    sp.delta_unstable = na - nb;
    sp.location_iterations = its;
    sp.tangent = at.t;
    std::ostringstream m;
    m << "located on the multipliers of the linearisation on the mesh split " << split
      << " times (SplitMeshMultipliers; the branch's own trivial multiplier is off by "
      << sp.point.trivial_distance << " here): ln|mu_" << k << "| = " << test
      << " there, on the mesh split " << split / 2 << " times " << test_coarse;
    if (!msg.empty()) m << "; " << msg;
    sp.message = m.str();
    std::ostringstream ok;
    ok.precision(10);
    ok << "located as " << ToString(sp.type) << " at " << sp.point.param << " (period "
       << sp.point.period << ")";
    note(*c, ok.str());
    // Into the branch between a and b, in arclength order (a and b are not
    // used after this).
    int pos = ia + 1;
    while (pos < ib && pts[pos].s <= sp.point.s) ++pos;
    for (OrbitSpecialPoint& q : branch->special_points)
      if (q.index >= pos) ++q.index;
    pts.insert(pts.begin() + pos, sp.point);
    sp.index = pos;
    auto where = std::find_if(branch->special_points.begin(), branch->special_points.end(),
                              [pos](const OrbitSpecialPoint& q) { return q.index > pos; });
    branch->special_points.insert(where, std::move(sp));
    ++located;
  }
  return located;
}

}  // namespace vbif
