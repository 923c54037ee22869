#include "vbif/vehicle/orbits.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <optional>
#include <sstream>
#include <stdexcept>

#include "vbif/core/cvode.h"
#include "vbif/vehicle/simulate.h"
#include "vbif/vehicle/steady_state.h"

namespace vbif::vehicle {
namespace {

double Seconds(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// The car's flow by CVODE with vbif simulate's settings (BDF, a Newton
// matrix at every step: near the stop the tire stiffness grows like
// 1/|r Omega|), tighter (rtol = atol = 1e-11) and capped at 2e6 steps.
CvodeResult CarFlow(const VectorField& vf, const Eigen::VectorXd& params, double t0,
                    const Eigen::VectorXd& x0, double t1, const std::vector<double>& outputs,
                    bool record_steps) {
  OdeProblem pr;
  pr.rhs = [&](double, const Eigen::VectorXd& x, Eigen::VectorXd* dx) { return vf.F(x, params, dx); };
  pr.jacobian = [&](double, const Eigen::VectorXd& x, Eigen::MatrixXd* j) {
    Eigen::VectorXd f(x.size());
    vf.Jacobian(x, params, &f, j);
  };
  CvodeOptions co = SimulationOptions::DefaultCvode();
  co.rtol = 1e-11;
  co.atol = 1e-11;
  co.max_steps = 2000000;
  co.record_steps = record_steps;
  return IntegrateOde(pr, t0, x0, t1, outputs, co);
}

// Where the orbit passes through the car's full stop (v, sigma, omega and
// both wheel speeds zero at once: the 5 deg end point at 530 N m, where the
// car, sliding backwards, comes to rest and sets off forwards): the seed of
// an orbit on `nt` intervals with the stop on mesh point 0, or false where
// CVODE's trajectory across the orbit's closest approach to rest stays
// farther than 1e-6 from it. Near the stop the field depends on the
// direction of x only (the slips are ratios of velocities), the solution is
// linear either side of it, x = a-+ (t - t_s), and the slips relax onto
// those two directions infinitely fast (the flow has rank one there: every
// perturbation but the one along the orbit dies). The collocation
// polynomials represent that exactly with the stop on a mesh point, not
// with it inside an interval (on the 80 intervals of the branch the end
// point passes 4e-3 from rest, its trivial multiplier 2.3e-3 off). The seed
// is multiple shooting by CVODE from o's mesh points (across the stop from
// the one before it, where the collapse puts the trajectory on the orbit),
// on o's equidistributed mesh rotated by the stop, on Gauss points (Radau's
// last point of the interval ending at the stop would lie on it, where the
// field is undefined); its u(0) is set to 0, which the point phase condition
// Omega_r(0) = 0 keeps (PeriodicOptions::phase_component).
bool SeedAtTheStop(const VectorField& vf, const PeriodicOrbit& o, int nt, PeriodicOrbit* seed,
                   double* tau_stop) {
  const double period = o.period;
  double closest = std::numeric_limits<double>::infinity(), at = 0.0;
  for (int j = 0; j < o.ntst(); ++j)
    for (int i = 0; i < 64; ++i) {
      const double t = o.mesh[j] + (o.mesh[j + 1] - o.mesh[j]) * i / 64.0;
      const double d = o.Evaluate(t).norm();
      if (d < closest) closest = d, at = t;
    }
  int kb = 0;
  while (kb + 1 < o.ntst() && o.mesh[kb + 1] <= at) ++kb;
  const int ka = (kb + o.ntst() - 1) % o.ntst();
  const double ta = o.mesh[ka] * period;
  const double span = (o.mesh[kb + 1] - o.mesh[kb]) + (o.mesh[ka + 1] - o.mesh[ka]);
  const CvodeResult across = CarFlow(vf, o.params, ta, o.Evaluate(o.mesh[ka]), ta + span * period, {}, true);
  if (across.status != CvodeStatus::kSuccess) return false;
  double rest = std::numeric_limits<double>::infinity(), ts = 0.0;
  for (size_t i = 0; i < across.step_times.size(); ++i)
    if (across.step_states[i].norm() < rest) rest = across.step_states[i].norm(), ts = across.step_times[i];
  if (!(rest <= 1e-6)) return false;  // (SI units: m/s, rad/s)
  const double c = std::fmod(ts / period, 1.0);
  // The equidistributed mesh, rotated so that the stop is tau = 0.
  const PeriodicOrbit eq = AdaptMesh(o, nt);
  std::vector<double> mesh{0.0, 1.0};
  for (int i = 1; i < nt; ++i) {
    const double t = std::fmod(eq.mesh[i] - c + 1.0, 1.0);
    if (t > 1e-6 / nt && t < 1.0 - 1e-6 / nt) mesh.push_back(t);
  }
  std::sort(mesh.begin(), mesh.end());
  PeriodicOrbit s;
  s.mesh = Eigen::Map<const Eigen::VectorXd>(mesh.data(), static_cast<Eigen::Index>(mesh.size()));
  s.ncol = o.ncol;
  s.points = CollocationPoints::kGauss;
  s.period = period;
  s.params = o.params;
  const int nodes = s.ntst() * s.ncol + 1;
  s.profile.resize(o.profile.rows(), nodes);
  // Each node from the shooting segment of o's interval it falls in (in o's
  // time), the two intervals up to the stop's integrated from the one
  // before them.
  std::vector<std::vector<std::pair<double, int>>> by_interval(o.ntst());
  for (int j = 0; j < nodes; ++j) {
    const double t = std::fmod(c + s.NodeTime(j), 1.0);
    int k = 0;
    while (k + 1 < o.ntst() && o.mesh[k + 1] <= t) ++k;
    by_interval[k].push_back({t, j});
  }
  for (int k = 0; k < o.ntst(); ++k) {
    std::vector<std::pair<double, int>>& nodes_k = by_interval[k];
    if (nodes_k.empty()) continue;
    const int from = (k == kb || k == (kb + 1) % o.ntst()) ? ka : k;
    const double t0 = o.mesh[from] * period;
    for (auto& [t, j] : nodes_k) {
      t *= period;
      if (t < t0) t += period;  // past tau = 1 from the interval before the stop
    }
    std::sort(nodes_k.begin(), nodes_k.end());
    std::vector<double> times;
    for (const auto& [t, j] : nodes_k) times.push_back(t);
    const CvodeResult r = CarFlow(vf, o.params, t0, o.Evaluate(o.mesh[from]), times.back(), times, false);
    if (r.outputs.size() != times.size()) return false;
    for (size_t i = 0; i < times.size(); ++i) s.profile.col(nodes_k[i].second) = r.outputs[i];
  }
  s.profile.col(0).setZero();
  s.profile.col(nodes - 1).setZero();
  *seed = std::move(s);
  *tau_stop = c;
  return true;
}

// Re-solves `start` on an adapted mesh of `ntst` intervals with mesh points
// on its switching crossings (AdaptMesh with the field), then re-adapts on
// the refined solution until the crossings stay on mesh points (they move
// with the solution); the constraints are tried in order (a special point
// on a fold or on the near-vertical segment is singular at fixed Md, not at
// fixed T). Then, while the orbit's error indicator is above
// `trivial_goal` and ntst <= max_ntst / 2, the same on twice the intervals.
// The indicator is the larger of the trivial multiplier's distance from 1
// (as the orbit reports it) and |M f - f| / |f| with f = f(u(0)) (the exact
// monodromy M maps the orbit's direction to itself): both are errors of the
// collocation monodromy that the CVODE check compares, along the orbit's
// direction. Either alone can hide the error: next to a fold of cycles the
// reported trivial multiplier is the deflated one, which is no error
// indicator (on the car's LPC at 463.520866 N m, gamma = 5 deg, on 240
// intervals it was off by 2e-10, |M f - f| / |f| 2.5e-4, and the check
// found the factors 1.3e-5 from CVODE's), and the plain one is off by
// ~sqrt(d) for an error d of M (5e-6 on the car's 5 deg LPC at 463.578 N m
// against 5e-11 for the other two: it would refine every fold to
// max_ntst). Where the field jumps on the orbit and the saltation matrices
// are taken (SaltationPreferred), the same two of the saltated monodromy.
// *trivial_by_ntst gets the plain trivial multiplier's distance from 1 on
// each mesh, *mult the multipliers of *out (the saltated ones only where
// its plain trivial one is farther than trivial_goal from 1). Where neither
// mesh corrects and the orbit passes through the car's full stop, it is
// refined with the stop on a mesh point (SeedAtTheStop, through_stop below)
// on this and every finer mesh.
struct RefinedMultipliers {
  FloquetResult plain;
  SaltationResult saltated;
};
bool Refine(const VectorField& vf, const PeriodicOrbit& start, int ntst, int max_ntst,
            double trivial_goal, const std::vector<OrbitConstraint>& constraints,
            const PeriodicOptions& po, OrbitPoint* out, std::string* why,
            std::vector<std::pair<int, double>>* trivial_by_ntst, RefinedMultipliers* mult) {
  PeriodicOptions o = po;
  o.p_min = -std::numeric_limits<double>::infinity();
  o.p_max = std::numeric_limits<double>::infinity();
  o.ds = std::abs(o.ds);
  const auto correct = [&](const PeriodicOrbit& a, OrbitPoint* p) {
    for (OrbitConstraint c : constraints) {
      const OrbitCorrection r = CorrectOrbit(vf, a, o, c);
      if (r.ok) {
        *p = r.point;
        return true;
      }
      *why = r.message;
    }
    return false;
  };
  // Re-adapted on the solution until the crossings stay on mesh points (they
  // move with it).
  const auto readapt = [&](OrbitPoint* p) {
    for (int k = 0; k < 3; ++k) {
      OrbitPoint q;
      if (!correct(AdaptMesh(vf, p->orbit), &q)) break;
      *p = q;
      if (SwitchingMeshDistance(vf, p->orbit) <= 1e-8 && k >= 1) break;
    }
  };
  // Through the car's full stop (SeedAtTheStop): corrected with the stop on
  // mesh point 0 (the point phase condition Omega_r(0) = 0), re-adapted on
  // the solution (mesh points 0 and 1 stay, the other crossings move onto
  // mesh points), then rotated back by whole intervals so that tau = 0 is
  // next to the given orbit's (the branch's phase, and where CVODE's check
  // starts: not on the stop, from which it would restart elsewhere).
  // On the end point at 530 N m, 5 deg (80 Radau intervals on the branch,
  // where the refinement on either points failed): the saltated trivial
  // multiplier 9.7e-9 off on 960 intervals, the check agreeing to 1.1e-8.
  const auto through_stop = [&](const PeriodicOrbit& from, int nt, OrbitPoint* p) {
    PeriodicOrbit seed;
    double c = 0.0;
    if (!SeedAtTheStop(vf, from, nt, &seed, &c)) return false;
    const std::string before = *why;
    const int phase = o.phase_component;
    o.phase_component = SingleTrack5::kOmegaR;
    OrbitPoint q;
    const bool ok = correct(seed, &q);
    if (ok) readapt(&q);
    o.phase_component = phase;
    // The premise checked on the solution: it passes through the stop at
    // mesh point 0 (the end point: |u(0)| 7e-12 on 960 intervals). (The NSM at
    // T = 76.46 s, 5 deg, corrects on 240 intervals passing 2.8e-5 from
    // rest: not through the stop.)
    if (!ok || !(q.orbit.profile.col(0).norm() <= 1e-6)) {
      std::ostringstream m;
      m.precision(3);
      m << before << "; with the car's full stop on a mesh point: ";
      if (ok)
        m << "the solution passes " << q.orbit.profile.col(0).norm() << " from rest there";
      else
        m << *why;
      *why = m.str();
      return false;
    }
    const Eigen::VectorXd& m = q.orbit.mesh;
    const double origin = std::fmod(1.0 - c, 1.0);
    int k = 0;
    for (int i = 1; i < q.orbit.ntst(); ++i)
      if (std::abs(m[i] - origin) < std::abs(m[k] - origin)) k = i;
    q.orbit = RotatedByIntervals(q.orbit, k);
    *p = q;
    return true;
  };
  PeriodicOrbit base = start;
  bool have = false, stop = false;
  for (int nt = ntst;; nt *= 2) {
    OrbitPoint p;
    // On the mesh moved onto the switching crossings, re-adapted on the
    // fine solution until the crossings stay on mesh points. Where that does
    // not correct, on the equidistributed mesh, and from there on the moved
    // mesh with Gauss points: the front tire's standstill passages, where
    // the front wheel's centre stops (v_x = v_y = r Omega_f = 0, where the
    // tire's force is defined only as a limit along the orbit). Radau's
    // last point per interval is the mesh point itself, there the stop, and
    // Newton cycles (on every mesh of the 550 N m end point at 10 deg);
    // Gauss points lie inside the intervals. The saltated trivial
    // multiplier then converges (1e-8 on 480 and 960 intervals, where it
    // stays 3e-6 to 6e-6 off with the reversal inside an interval).
    if (stop) {
      if (!through_stop(base, nt, &p)) return have;
    } else if (correct(AdaptMesh(vf, AdaptMesh(base, nt)), &p)) {
      readapt(&p);
    } else {
      // (On the given orbit's points: Radau for the car, where Gauss points
      // fail on the stiff sticking elsewhere; collocation.h.)
      PeriodicOrbit eq = AdaptMesh(base, nt);
      eq.points = start.points;
      if (!correct(eq, &p)) {
        if (!through_stop(base, nt, &p)) return have;
        stop = true;
      } else if (p.orbit.points == CollocationPoints::kRadau &&
                 SwitchingMeshDistance(vf, p.orbit) > 0.0) {
        PeriodicOrbit gauss = AdaptMesh(vf, p.orbit);
        gauss.points = CollocationPoints::kGauss;
        OrbitPoint g;
        if (correct(gauss, &g)) {
          p = g;
          readapt(&p);
        }
      }
    }
    // Through a wheel's standstill (StandstillPassages: the front wheel's
    // centre and the wheel come to rest together and go on in another
    // direction, on the far side of the NSM at T = 78.84 s, 5 deg): the
    // mesh graded towards it, so that the standstill's transfer S (in the
    // saltated multipliers and CVODE's check), whose error is of the order
    // of the two intervals next to it, holds to ~1e-5 (on the orbit at
    // T = 78.26 s, 1920 intervals: 3.5e-6 with 8 levels; with 10 and more
    // the collocation no longer corrects: the direction of the wheel's
    // velocities is known only to round-off / |z| there).
    std::optional<SaltationResult> graded;  // the graded orbit's, where it is kept
    {
      const std::vector<StandstillPassage> passages = StandstillPassages(vf, p.orbit);
      // (Not the car's full stop, both wheels' standstills at once: the
      // orbits through it have their own refinement, through_stop above, on
      // which the saltation at the stop gives 1e-8 ungraded.)
      const auto collapsing = [](const std::vector<StandstillPassage>& v) {
        return std::count_if(v.begin(), v.end(), [](const StandstillPassage& s) {
          return s.collapses && s.standstill >= 0;
        });
      };
      // Kept where the saltated multipliers take the transfer there (they
      // choose it where it brings the trivial multiplier closer to 1 than
      // the saltation matrices alone: not on the 550 N m end point at
      // 10 deg, which passes the front wheel's standstill too, and whose
      // saltated trivial multiplier is 1e-8 off on the ungraded mesh).
      OrbitPoint g;
      if (collapsing(passages) > 0 && correct(GradedAtStandstills(p.orbit, passages, 8), &g)) {
        SaltationResult sr = SaltatedMultipliers(vf, g.orbit, po.tol_stability);
        if (sr.standstills > 0 && collapsing(sr.passages) >= collapsing(passages)) {
          p = g;
          graded = std::move(sr);
        }
      }
    }
    *out = p;
    have = true;
    base = p.orbit;
    const FloquetResult f = FloquetMultipliers(vf, p.orbit, po.param_index, po.tol_stability, false);
    // Where the field jumps on the orbit the plain monodromy misses the
    // saltation matrices and its trivial multiplier stays off however fine
    // the mesh; the saltated one (taken by the same rule as for the report)
    // is then the indicator (the 550 N m end point at 10 deg: 1e-8 saltated
    // on 480 intervals, 3.9e-4 plain on every mesh).
    mult->plain = f;
    mult->saltated = !(f.ok && f.trivial_distance > trivial_goal) ? SaltationResult{}
                     : graded ? std::move(*graded)
                              : SaltatedMultipliers(vf, p.orbit, po.tol_stability);
    const SaltationResult& sr = mult->saltated;
    constexpr double kInf = std::numeric_limits<double>::infinity();
    double indicator = kInf;
    Eigen::VectorXd f0(vf.dim());
    if (f.ok && vf.F(p.orbit.profile.col(0), p.orbit.params, &f0) == EvalStatus::kOk &&
        f0.norm() > 0.0) {
      const double plain = std::max(p.trivial_distance, (f.monodromy * f0 - f0).norm() / f0.norm());
      if (SaltationPreferred(f.trivial_distance, sr, 10.0 * trivial_goal))
        indicator = std::max(sr.floquet.trivial_distance,
                             (sr.floquet.monodromy * f0 - f0).norm() / f0.norm());
      else if (std::isfinite(plain))
        indicator = plain;
    }
    trivial_by_ntst->push_back({nt, f.ok ? f.trivial_distance : kInf});
    if (indicator <= trivial_goal || 2 * nt > max_ntst) return true;
  }
}

// Where a check agrees per shooting segment only (an ill-conditioned or
// strongly non-normal product), the collocation's multipliers deflated per
// segment are the ones CVODE confirms: *p reports those, with their
// stability.
// p's multipliers, trivial distance and stability from d.
void TakeMultipliers(const FloquetResult& d, const PeriodicOptions& po, OrbitPoint* p) {
  p->multipliers = d.multipliers;
  p->trivial_distance = d.trivial_distance;
  p->n_unstable = d.n_unstable;
  p->stable = d.n_unstable == 0;
  p->multipliers_reliable = d.trivial_distance <= po.trivial_tol;
}

void TakeDeflatedPerSegment(const MonodromyCheck& c, const PeriodicOptions& po, OrbitPoint* p) {
  TakeMultipliers(ClassifyDeflatedMultipliers(c.segment_deflated_collocation, po.tol_stability), po, p);
}

// The nearest of the branch's orbits on one side of points[index] (side
// -1: before it, +1: after it; 1, 2, 4, ..., 256 points away) that Refine
// refines (on ntst to max_ntst intervals, the constraints tried in order):
// *points says where (signed). On the car's NSM at T = 78.84 s, 5 deg, the
// orbits 1, 2, 4 and 8 points before it (T = 78.848 to 78.944 s on the
// branch's 80 intervals) do not correct on 240 intervals, and the one 16
// before it (T = 79.25 s) refines to 1920. After the NSM at T = 76.46 s,
// on the path with the first step 0.9 times the default, the through-stop
// orbits 1 to 64 points after it pass 1e-5 to 7e-4 from rest where the stop
// path corrects them (not refined), and the one 128 after it (T = 75.89 s)
// refines (256 is the bound; 64 was, and left that NSM one side only).
bool NearestRefined(const VectorField& vf, const PeriodicBranch& br, int index, int side, int ntst,
                    int max_ntst, double trivial_goal,
                    const std::vector<OrbitConstraint>& constraints, const PeriodicOptions& po,
                    OrbitPoint* out, int* points) {
  for (int b = 1; b <= 256; b *= 2) {
    const int j = index + side * b;
    if (j < 0 || j >= static_cast<int>(br.points.size())) break;
    const PeriodicOrbit& o = br.points[j].orbit;
    if (o.profile.cols() == 0) continue;
    std::string why;
    std::vector<std::pair<int, double>> trivial;
    RefinedMultipliers mult;
    if (Refine(vf, o, ntst, max_ntst, trivial_goal, constraints, po, out, &why, &trivial, &mult)) {
      *points = side * b;
      return true;
    }
  }
  return false;
}

// Carries `from` (a refined orbit of the branch next to a labelled special
// point whose own refinement failed) to the given period by natural
// continuation at fixed period: each correction on the last solution's mesh
// moved onto its switching crossings (AdaptMesh with the field), the step
// halved where it does not correct and 1.5 x where it does, up to
// kMaxCorrections corrections. *corrections counts them. On the car's NSM at
// T = 78.843898 s, 5 deg (the front wheel's centre and the wheel nearly at
// rest together, min |w_f| 2.9e-5 m/s): the branch's orbits 1 to 8 points
// before it do not correct on 240 intervals, the one 16 before it (T =
// 79.2506 s) refines to 1920, and from there 35 corrections (13 of them
// halved) reach the NSM's period, where its check agrees per shooting
// segment (docs/periodic-orbits.md).
bool ContinueToPeriod(const VectorField& vf, const PeriodicOrbit& from, double period,
                      const PeriodicOptions& po, PeriodicOrbit* out, int* corrections,
                      std::string* why) {
  constexpr int kMaxCorrections = 64;
  PeriodicOptions o = po;
  o.p_min = -std::numeric_limits<double>::infinity();
  o.p_max = std::numeric_limits<double>::infinity();
  o.ntst = from.ntst();
  const double span = period - from.period;
  double h = span / 16.0;
  PeriodicOrbit cur = from;
  *corrections = 0;
  while (cur.period != period) {
    if (*corrections >= kMaxCorrections || std::abs(h) < 1e-5 * std::abs(span)) {
      std::ostringstream m;
      m.precision(8);
      m << "the continuation at fixed period stopped at T = " << cur.period << " after "
        << *corrections << " corrections";
      if (!why->empty()) m << " (" << *why << ")";
      *why = m.str();
      return false;
    }
    PeriodicOrbit s = cur;
    s.period = std::abs(period - cur.period) <= std::abs(h) ? period : cur.period + h;
    s = AdaptMesh(vf, s);
    ++*corrections;
    const OrbitCorrection c = CorrectOrbit(vf, s, o, OrbitConstraint::kPeriod);
    if (!c.ok) {
      *why = c.message;
      h *= 0.5;
      continue;
    }
    cur = c.point.orbit;
    h *= 1.5;
  }
  *out = std::move(cur);
  return true;
}

}  // namespace

PeriodicOptions DefaultOrbitOptions5() {
  PeriodicOptions o;
  o.param_index = SingleTrack5::kMd;
  o.ntst = 80;
  o.ncol = 4;
  // Radau IIA, not Gauss: the front tire sticking on its nearly stopped
  // wheel (gamma = 5 deg at 463.52 N m, 10 deg beyond 543.96 N m) is stiff
  // (tire stiffness / |r Omega_f|: h |lambda| >> 1), and on Gauss points the
  // undamped fast component alternates the sticking force between +-mu Fz
  // from node to node until Newton fails (collocation.h).
  o.points = CollocationPoints::kRadau;
  o.ds = 0.05;
  o.ds_min = 1e-8;
  o.ds_max = 1.0;
  o.adapt_every = 3;
  // A scheduled adaptation is skipped on a mesh whose largest share of the
  // (smoothed) monitor is below 3 times the mean (PeriodicOptions::
  // adapt_above). Of the 9 perturbed starts at each of gamma = 5, 10 and
  // 15 deg (README: the robustness check), all 27 get through, with 36 %,
  // 12 % and 14 % fewer corrector solves than with the unsmoothed monitor
  // adapted every time (4819, 1236, 682 on average against 7501, 1408,
  // 795); the smoothing alone takes 17 % fewer at 5 deg but 11 % more at
  // 10 deg. With adapt_above 4: 4116, 1337, 678, all through, but 2 of the
  // 10 deg runs need backtracks (none with 3; 2 of the 5 deg runs with 3,
  // none with 4). These figures are of the tangent predictor; the
  // quadratic one (PeriodicOptions::quadratic_predictor) takes 4406, 1116,
  // 573, all 27 through.
  o.adapt_above = 3.0;
  o.max_steps = 3000;
  o.period_max = 500.0;
  // Newton stops on its error estimate (PeriodicOptions::newton_estimate):
  // of 9 perturbed starts at gamma = 10 deg, 28 % fewer corrector solves
  // than before it and backtracking (1408 against 1968 on average), at 5
  // deg 30 %; the multipliers along the branch come from a Jacobian up to
  // 1e3 newton_tol (relative) from the solution, far inside tol_stability,
  // and the special points and labelled orbits converge in the step.
  o.newton_estimate = true;
  return o;
}

bool OrbitStudyOptions::IsValid(std::string* error) const {
  const auto fail = [&](const std::string& what) {
    if (error) *error = what;
    return false;
  };
  if (!(std::isfinite(from) && std::isfinite(to) && from < to)) return fail("from must be < to (finite)");
  if (!std::isnan(continue_to) && !(std::isfinite(continue_to) && continue_to >= to))
    return fail("continue_to must be >= to (or NaN)");
  for (double l : labels)
    if (!std::isfinite(l)) return fail("labels must be finite");
  if (refine_factor < 1 || refine_factor > 20) return fail("refine_factor must lie in [1, 20]");
  if (max_refine_ntst < 1) return fail("max_refine_ntst must be >= 1");
  if (period_doubling_levels < 1 || period_doubling_levels > 4)
    return fail("period_doubling_levels must lie in [1, 4]");
  if (!(monodromy_tol > 0.0)) return fail("monodromy_tol must be > 0");
  std::string why;
  PeriodicOptions p = periodic;
  p.param_index = SingleTrack5::kMd;
  p.p_min = from;
  p.p_max = std::isnan(continue_to) ? to : continue_to;
  if (!p.IsValid(&why)) return fail("periodic." + why);
  return true;
}

ProfileColumns OrbitProfileColumns5(const SingleTrack5& car) {
  ProfileColumns c;
  c.names = {{"Sx_r", "-", ""}, {"Sy_r", "-", ""}, {"Sx_f", "-", ""}, {"Sy_f", "-", ""},
             {"saturated_rear", "-", ""}, {"saturated_front", "-", ""}};
  c.compute = [&car](const Eigen::VectorXd& x, const Eigen::VectorXd& p) {
    const SteadyState s = DescribeTires5(car, x, p[SingleTrack5::kGamma], p[SingleTrack5::kMd]);
    return std::vector<double>{s.Sx_r, s.Sy_r, s.Sx_f, s.Sy_f, double(s.saturated_rear),
                               double(s.saturated_front)};
  };
  return c;
}

OrbitStudyResult ContinueOrbits5(const SingleTrack5& car, double gamma,
                                 const OrbitStudyOptions& options) {
  std::string err;
  if (!options.IsValid(&err)) throw std::invalid_argument(err);
  if (!std::isfinite(gamma)) throw std::invalid_argument("gamma must be finite");
  OrbitStudyResult res;
  const VectorField vf = MakeVectorField(car);
  auto t0 = std::chrono::steady_clock::now();
  BranchStudyOptions so = options.steady;
  so.from = options.from;
  so.to = options.to;
  res.steady = ContinueSteadyStates5(car, gamma, so);
  res.steady_seconds = Seconds(t0);

  PeriodicOptions po = options.periodic;
  po.param_index = SingleTrack5::kMd;
  po.p_min = options.from;
  po.p_max = std::isnan(options.continue_to) ? options.to : options.continue_to;

  t0 = std::chrono::steady_clock::now();
  std::vector<double> hopf_values;
  for (size_t b = 0; b < res.steady.seeded.runs.size(); ++b) {
    for (const SpecialPoint& sp : res.steady.seeded.runs[b].result.branch.special_points) {
      if (sp.type != PointType::kHopf) continue;
      const double md = sp.point.params[SingleTrack5::kMd];
      if (md < options.from || md > options.to) continue;
      // The same Hopf point reached from two seeds: once.
      bool seen = false;
      for (double v : hopf_values) seen = seen || std::abs(v - md) <= 1e-6 * std::max(1.0, std::abs(md));
      if (seen) continue;
      OrbitBranchRun run;
      run.steady_branch = static_cast<int>(b);
      run.hopf = LocateHopf(vf, sp.point.x, sp.point.params, SingleTrack5::kMd);
      auto l1 = sp.values.find("l1");
      if (l1 != sp.values.end()) run.l1 = l1->second;
      if (run.hopf.status != HopfStatus::kConverged) {
        res.messages.push_back("Hopf point near Md = " + std::to_string(md) +
                               " not located: " + run.hopf.message);
        continue;
      }
      hopf_values.push_back(md);
      run.result = ContinueOrbitsFromHopf(vf, run.hopf, po);
      res.branches.push_back(std::move(run));
    }
  }
  // The period-doubled orbits from the Hopf branches' period doublings.
  if (options.switch_period_doubling) {
    // The branches appended as they are found, so that their own period
    // doublings are switched at in turn, up to the levels asked for.
    for (size_t b = 0; b < res.branches.size(); ++b) {
      if (res.branches[b].level >= options.period_doubling_levels) continue;
      const std::vector<OrbitSpecialPoint> sps = res.branches[b].result.branch.special_points;
      std::vector<bool> done(sps.size(), false);
      for (size_t k = 0; k < sps.size(); ++k) {
        const OrbitSpecialPoint& sp = sps[k];
        if (sp.type != PointType::kPeriodDoubling || done[k]) continue;
        done[k] = true;
        char at[96];
        std::snprintf(at, sizeof at, "period doubling at Md = %.6f of branch %zu", sp.point.param,
                      b + 1);
        if (sp.status != SpecialPointStatus::kConverged) {
          res.messages.push_back(std::string(at) + ": not switched at, its location is a guess");
          continue;
        }
        OrbitBranchRun run;
        run.hopf = res.branches[b].hopf;
        run.l1 = res.branches[b].l1;
        run.steady_branch = res.branches[b].steady_branch;
        run.parent = static_cast<int>(b);
        run.parent_special_point = static_cast<int>(k);
        run.level = res.branches[b].level + 1;
        run.result = SwitchAtPeriodDoubling(vf, sp, po);
        if (run.result.branch.points.size() < 2) {
          res.messages.push_back(std::string(at) + ": no period-doubled orbits: " +
                                 run.result.message);
          continue;
        }
        if (run.result.status == ContinuationStatus::kRejoined) {
          // The parent's period doubling it came back at: the one whose
          // orbit traversed twice is nearest its last point (within a step
          // of it: near it the doubled branch is a parabola in Md; within
          // 1e-2 in the period and 1e-4 relative in Md, against 1.3e-4 and
          // 3e-8 measured at 10 deg, 1e-6 at 5 deg). It may be the one it
          // was born at, had it turned back.
          const OrbitPoint& last = run.result.branch.points.back();
          double best = std::numeric_limits<double>::infinity();
          for (size_t q = 0; q < sps.size(); ++q) {
            if (sps[q].type != PointType::kPeriodDoubling) continue;
            const double dt = std::abs(2.0 * sps[q].point.period - last.period) / last.period;
            const double dm = std::abs(sps[q].point.param - last.param) / std::max(1.0, std::abs(last.param));
            if (dt <= 1e-2 && dm <= 1e-4 && dt + dm < best) {
              best = dt + dm;
              run.rejoins_special_point = static_cast<int>(q);
            }
          }
          if (run.rejoins_special_point >= 0) done[run.rejoins_special_point] = true;
        }
        res.branches.push_back(std::move(run));
      }
    }
  }
  res.orbit_seconds = Seconds(t0);
  // The stability where the branches' multipliers have lost the trivial one
  // (before the labelled orbits copy their special points).
  t0 = std::chrono::steady_clock::now();
  if (options.estimate_unreliable)
    for (OrbitBranchRun& run : res.branches) {
      EstimateUnreliableStability(vf, &run.result.branch, 2, po.tol_stability);
      if (options.locate_estimated)
        LocateEstimatedStabilityChanges(vf, &run.result.branch, po, 8, &run.estimate_locations);
    }
  res.estimate_seconds = Seconds(t0);

  // Labelled orbits: special points and requested values.
  t0 = std::chrono::steady_clock::now();
  const int fine = std::max(po.ntst, po.ntst * options.refine_factor);
  for (size_t b = 0; b < res.branches.size(); ++b) {
    const PeriodicBranch& br = res.branches[b].result.branch;
    for (size_t k = 0; k < br.special_points.size(); ++k) {
      const OrbitSpecialPoint& sp = br.special_points[k];
      if (sp.type == PointType::kEndPoint && k + 1 != br.special_points.size()) continue;
      // The end of a period-doubled branch that came back to its parent is a
      // step before the parent's period doubling, whose orbit traversed
      // twice it nearly is (that one is labelled on the parent): next to a
      // branch point of the doubled system, whose multiplier +1 is double
      // there ((-1)^2) besides the trivial one, so its multipliers are as
      // ill-conditioned as at a fold, and CVODE's check of it depends on how
      // close the step put it (agrees at 1.4e-5 N m from the tip, not at
      // 3.6e-7). Not labelled.
      if (sp.type == PointType::kEndPoint && res.branches[b].result.status == ContinuationStatus::kRejoined)
        continue;
      LabelledOrbit lo;
      lo.label = ToString(sp.type);
      lo.branch = static_cast<int>(b);
      lo.special_point = static_cast<int>(k);
      lo.point = sp.point;
      res.labelled.push_back(std::move(lo));
    }
    for (double value : options.labels) {
      const auto& pts = br.points;
      for (size_t i = 0; i + 1 < pts.size(); ++i) {
        const double a = pts[i].param - value, c = pts[i + 1].param - value;
        if (!(a * c <= 0.0) || a == c) continue;
        const OrbitPoint& near = std::abs(a) <= std::abs(c) ? pts[i] : pts[i + 1];
        if (near.orbit.profile.cols() == 0) continue;
        LabelledOrbit lo;
        std::ostringstream nm;
        nm << "Md=" << value;
        lo.label = nm.str();
        lo.branch = static_cast<int>(b);
        lo.point = near;
        lo.point.orbit.params[SingleTrack5::kMd] = value;
        lo.point.param = value;
        lo.point.params = lo.point.orbit.params;
        res.labelled.push_back(std::move(lo));
      }
    }
  }
  for (LabelledOrbit& lo : res.labelled) {
    OrbitPoint refined;
    std::string why;
    const bool is_value = lo.special_point < 0;
    // A requested value must be corrected at its Md in any case.
    const int nt = options.refine_factor > 1 || is_value ? fine : lo.point.orbit.ntst();
    // Requested values and end points stay at their Md; special points keep their period
    // first (fixed Md is singular at an LPC and on the steep segment).
    const bool at_md = is_value || lo.point.type == PointType::kEndPoint;
    const std::vector<OrbitConstraint> constraints =
        at_md ? std::vector<OrbitConstraint>{OrbitConstraint::kParameter}
                 : std::vector<OrbitConstraint>{OrbitConstraint::kPeriod, OrbitConstraint::kParameter};
    const int max_nt = std::max(nt, std::min(options.max_refine_ntst, nt * 8));
    std::vector<std::pair<int, double>> trivial;
    RefinedMultipliers mult;
    const double goal = 0.1 * options.monodromy_tol;
    bool ok = Refine(vf, lo.point.orbit, nt, max_nt, goal, constraints, po, &refined, &why,
                     &trivial, &mult);
    // The nearest refined orbits of the branch on either side of a special
    // point (NearestRefined), searched once: where its own refinement fails,
    // the refinement starts from them, and where its check cannot reach the
    // tolerance they are checked.
    std::vector<NeighbourCheck> near;
    bool searched = false;
    const auto find_neighbours = [&]() {
      if (searched) return;
      searched = true;
      const PeriodicBranch& br = res.branches[lo.branch].result.branch;
      for (const int side : {-1, 1}) {
        NeighbourCheck n;
        if (NearestRefined(vf, br, br.special_points[lo.special_point].index, side, nt, max_nt, goal,
                           constraints, po, &n.point, &n.points))
          near.push_back(std::move(n));
      }
    };
    // Where a special point's own refinement fails: from the nearest refined
    // orbit before it (then after it), carried to its period at fixed
    // period (ContinueToPeriod) and refined there on that orbit's mesh. With
    // the check only: the search for those orbits is the check's, and costs
    // the 5 deg study 25 s without it (10.7 s against 36 s).
    std::ostringstream via;
    via.precision(6);
    if (!ok && lo.special_point >= 0 && options.check_monodromy) {
      find_neighbours();
      for (const NeighbourCheck& n : near) {
        PeriodicOrbit arrived;
        int corrections = 0;
        std::string how;
        std::ostringstream from;
        from.precision(6);
        from << " the orbit " << std::abs(n.points) << " point(s) "
             << (n.points < 0 ? "before" : "after") << " it on the branch (T = " << n.point.orbit.period << " s, " << n.point.orbit.ntst()
             << " intervals)";
        if (!ContinueToPeriod(vf, n.point.orbit, lo.point.orbit.period, po, &arrived, &corrections,
                              &how)) {
          via << "; from" << from.str() << ": " << how;
          continue;
        }
        trivial.clear();
        mult = RefinedMultipliers{};
        if (!Refine(vf, arrived, arrived.ntst(), arrived.ntst(), goal, {OrbitConstraint::kPeriod}, po,
                    &refined, &how, &trivial, &mult)) {
          via << "; from" << from.str() << ", carried to its period in " << corrections
              << " corrections: " << how;
          continue;
        }
        ok = true;
        lo.refined_from = n.points;
        std::ostringstream m;
        m << "refined from" << from.str()
          << ", carried to its period by continuation at fixed period in " << corrections
          << " corrections; its own refinement failed: " << why;
        why = m.str();
        break;
      }
    }
    if (ok) {
      refined.type = lo.point.type;
      refined.step = lo.point.step;
      refined.s = lo.point.s;
      lo.point = refined;
      lo.refined = true;
      if (lo.refined_from != 0) lo.message = why;
      // Where the trivial multiplier stays off (the collocation monodromy
      // does not converge with the mesh): how it went.
      if (trivial.size() >= 2 && trivial.back().second > 0.1 * options.monodromy_tol) {
        std::ostringstream m;
        m.precision(3);
        m << "the plain trivial multiplier off by";
        for (size_t i = 0; i < trivial.size(); ++i)
          m << (i ? ", " : " ") << trivial[i].second << " on " << trivial[i].first;
        m << " intervals";
        lo.message = lo.message.empty() ? m.str() : lo.message + "; " + m.str();
      }
    } else {
      lo.message = "refinement failed: " + why + via.str();
    }
    const PeriodicOrbit& o = lo.point.orbit;
    // Where the plain trivial multiplier stays off: the field may jump at a
    // switching crossing (the front wheel turning back while its tire
    // sticks: the aligning moment flips sign with the rolling direction),
    // where the flow's monodromy has a saltation matrix that the transfer
    // matrices alone miss. Reported with them where they bring the trivial
    // multiplier ten times closer to 1. (A refined orbit's, as the
    // refinement computed them.)
    if (!lo.refined && o.profile.cols() > 0 && o.ntst() >= 3) {
      mult.plain = FloquetMultipliers(vf, o, po.param_index, po.tol_stability, false);
      if (mult.plain.ok && mult.plain.trivial_distance > 0.1 * options.monodromy_tol)
        mult.saltated = SaltatedMultipliers(vf, o, po.tol_stability);
    }
    if (SaltationPreferred(mult.plain.trivial_distance, mult.saltated, options.monodromy_tol)) {
      const SaltationResult& sr = mult.saltated;
      std::ostringstream m;
      m.precision(3);
      m << "multipliers with the saltation matrices at the orbit's " << sr.saltations
        << " switching crossing(s) (the field jumps by up to " << sr.largest_jump
        << " of |f| there): the trivial one off by " << sr.floquet.trivial_distance
        << " (without them " << mult.plain.trivial_distance << ")";
      lo.message = lo.message.empty() ? m.str() : lo.message + "; " + m.str();
      TakeMultipliers(sr.floquet, po, &lo.point);
      lo.saltated = true;
    }
    if (lo.point.switching_max.size() >= 2) {
      lo.rear_saturates = lo.point.switching_max[SingleTrack5::kAdhesionRear] >= 0.0;
      lo.front_saturates = lo.point.switching_max[SingleTrack5::kAdhesionFront] >= 0.0;
    }
    if (options.check_monodromy && o.profile.cols() > 0) {
      lo.check = CheckMonodromy(vf, o, options.monodromy_tol);
      lo.checked = true;
      // Where only the comparison per shooting segment agrees (an
      // ill-conditioned or strongly non-normal product), the collocation's
      // multipliers deflated per segment are the ones CVODE confirms: they
      // are reported (on the car's 5 deg NSMs at 463.5209 N m the plain
      // ones lose the trivial multiplier and one of them its stability).
      if (lo.check.agree_per_segment) {
        std::ostringstream why;
        why.precision(4);
        why << "multipliers deflated per shooting segment, as CVODE confirms them; the plain ones"
               " (as the branch computes them):";
        for (Eigen::Index i = 0; i < std::min<Eigen::Index>(3, lo.point.multipliers.size()); ++i)
          why << ' ' << lo.point.multipliers[i].real()
              << (lo.point.multipliers[i].imag() < 0.0 ? "-" : "+")
              << std::abs(lo.point.multipliers[i].imag()) << 'i';
        why << " (trivial multiplier off by " << lo.point.trivial_distance << ", n_unstable "
            << lo.point.n_unstable << ")";
        lo.message = lo.message.empty() ? why.str() : lo.message + "; " + why.str();
        TakeDeflatedPerSegment(lo.check, po, &lo.point);
      }
      // Where the check cannot reach the tolerance on a special point (the
      // orbit touches a point where the field is not Lipschitz, or is not
      // resolved), the nearest orbit on each side of it on the branch that
      // refines is checked instead: the multipliers either side, as CVODE
      // has them.
      if (!lo.check.agree && !lo.check.limitation.empty() && lo.special_point >= 0) {
        find_neighbours();
        for (NeighbourCheck& n : near) {
          n.check = CheckMonodromy(vf, n.point.orbit, options.monodromy_tol);
          // Reported by the same rule as the labelled orbits' (the plain
          // multipliers of the 79.25 s neighbour of the 78.84 s NSM, 10.6,
          // ~0, ..., say unstable; deflated per segment: 1 - 7e-8, ~0, ...).
          if (n.check.agree_per_segment) TakeDeflatedPerSegment(n.check, po, &n.point);
          lo.neighbours.push_back(std::move(n));
        }
        // The two sides' multipliers that CVODE confirms (trivial first),
        // compared: where they agree, the point's are their limit.
        Eigen::VectorXcd side[2];
        for (const NeighbourCheck& n : lo.neighbours)
          if (n.check.agree)
            side[n.points > 0 ? 1 : 0] = n.check.agree_per_segment
                                             ? n.check.segment_deflated_collocation
                                             : n.check.deflated_collocation;
        lo.one_sided = CompareOneSided(side[0], side[1], options.monodromy_tol, po.tol_stability);
        if (lo.one_sided_limit()) TakeMultipliers(lo.one_sided.limit, po, &lo.point);
        const std::string m = "one-sided: " + lo.one_sided.message;
        lo.message = lo.message.empty() ? m : lo.message + "; " + m;
      }
    }
  }
  res.check_seconds = Seconds(t0);
  return res;
}

}  // namespace vbif::vehicle
