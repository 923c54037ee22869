// Floquet multipliers of collocated periodic orbits (the pencil of the
// condensed system, the periodic product eigensolver over its transfer
// matrices, the trivial multiplier deflated at folds of cycles) and the
// check against CVODE's variational monodromy (periodic.h). Apart from
// periodic.cc (the engine) and product_eigen.cc (the product eigensolver's
// fixed-size kernels), so that the three compile in parallel.
#include "vbif/continuation/periodic.h"

#include "periodic_internal.h"

#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <complex>
#include <functional>
#include <limits>
#include <sstream>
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

// The single pencil (A*, -B*) is accurate while the multipliers' moduli stay
// within a few decades of 1; beyond, or when it has lost the trivial
// multiplier, the product eigensolver takes over.
bool NeedsProduct(const FloquetResult& f, double above) {
  if (f.multipliers.size() == 0) return false;
  return !f.ok || std::abs(f.multipliers[0]) > above || f.trivial_distance > 1e-3;
}

}  // namespace

FloquetResult ClassifyDeflatedMultipliers(const VectorXcd& mu, double tol_stability) {
  FloquetResult r;
  r.ok = mu.allFinite();
  const int n = static_cast<int>(mu.size());
  std::vector<int> order(n);
  for (int i = 0; i < n; ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&mu](int a, int b) { return std::abs(mu[a]) > std::abs(mu[b]); });
  r.multipliers.resize(n);
  for (int i = 0; i < n; ++i) {
    r.multipliers[i] = mu[order[i]];
    if (order[i] == 0) r.trivial_index = i;
  }
  r.trivial_distance = n ? std::abs(mu[0] - 1.0) : 0.0;
  for (int i = 0; i < n; ++i)
    if (i != r.trivial_index && std::abs(r.multipliers[i]) > 1.0 + tol_stability) ++r.n_unstable;
  return r;
}

namespace internal {

// The multipliers of the collocation system's last solve: the pencil's, or
// the product eigensolver's over the transfer matrices where NeedsProduct
// (*product set then); with the trivial one deflated (DeflatedMultipliers
// of the monodromy, or DeflatedProductMultipliers; f_at(k, &f) gives
// f(u(t_k)) at mesh point k, false where undefined) where two or more
// plain multipliers lie within kDeflateWithin of 1 (the nearly double 1 of
// a fold of cycles, split by ~sqrt(d) for a collocation error d: 1.6e-8 on
// the quintic normal form's fold, 1.5e-5 on the car's at 15 deg) and the
// deflated trivial one does too. Elsewhere the plain trivial multiplier is
// off by O(d) as well, and its distance from 1 is the better error
// indicator: on strongly non-normal monodromies (the car's grazing orbits,
// |M| up to 1e17) the deflated trivial multiplier, a product of per-interval
// Rayleigh quotients, stays near 1 where the others are off (1e-10 against
// a matrix difference of 1e-5 from CVODE's), and where the plain product
// has lost the trivial multiplier altogether (-2.4e7 and -2e-6 against a
// deflated 1.00002 and -0.73) it would hide that the orbit's linearisation
// is not resolved.
constexpr double kDeflateWithin = 1e-2;

namespace {

// The orbit's directions at the starts of `count` factors, as
// DeflatedProductMultipliers takes them (n x (count + 1), the last column
// the first's): f_at(k, &f) gives f at the start of factor k; false where
// one is undefined.
bool FactorDirections(int n, int count, const std::function<bool(int, VectorXd*)>& f_at,
                      MatrixXd* f) {
  f->resize(n, count + 1);
  VectorXd fk(n);
  for (int k = 0; k < count; ++k) {
    if (!f_at(k, &fk)) return false;
    f->col(k) = fk;
  }
  f->col(count) = f->col(0);
  return true;
}

// DeflatedProductMultipliers of the transfer matrices with f(u(t_k)) at
// their mesh points (f_at as for SystemMultipliers); empty where an f is
// undefined.
VectorXcd IntervalDeflated(const std::vector<MatrixXd>& factors, int n,
                           const std::function<bool(int, VectorXd*)>& f_at) {
  MatrixXd f;
  if (!FactorDirections(n, static_cast<int>(factors.size()), f_at, &f)) return VectorXcd();
  return DeflatedProductMultipliers(factors, f);
}

bool AllFinite(const std::vector<MatrixXd>& factors) {
  bool finite = !factors.empty();
  for (const MatrixXd& f : factors) finite = finite && f.allFinite();
  return finite;
}

}  // namespace

FloquetResult SystemMultipliers(const CollocationSystem& sys, double tol_stability, double above,
                                bool deflate,
                                const std::function<bool(int, VectorXd*)>& f_at, bool* product) {
  *product = false;
  FloquetResult r = ClassifyMultipliers(sys.Multipliers(), tol_stability);
  std::vector<MatrixXd> factors;
  if (NeedsProduct(r, above)) {
    // A singular interval block gives non-finite factors, which the
    // product eigensolver rejects (invalid_argument): keep the pencil's
    // multipliers then (their trivial distance flags them).
    factors = sys.TransferMatrices();
    if (AllFinite(factors)) {
      r = ClassifyMultipliers(PeriodicProductEigenvalues(factors).values, tol_stability);
      *product = true;
    }
  }
  const int n = sys.n();
  int near_one = 0;
  for (int i = 0; i < r.multipliers.size(); ++i)
    if (std::abs(r.multipliers[i] - 1.0) <= kDeflateWithin) ++near_one;
  if (!deflate || near_one < 2) return r;
  VectorXcd mu;
  if (*product) {
    mu = IntervalDeflated(factors, n, f_at);
  } else {
    VectorXd f0(n);
    if (!f_at(0, &f0)) return r;
    mu = DeflatedMultipliers(sys.Monodromy(), f0);
  }
  if (mu.size() != n || !mu.allFinite()) return r;
  FloquetResult d = ClassifyDeflatedMultipliers(mu, tol_stability);
  if (!(d.trivial_distance <= kDeflateWithin)) return r;
  return d;
}

OrbitFactor FactorAtOrbit(CollocationSystem& sys, const VectorXd& u, const VectorXd& params,
                          bool or_period) {
  if (sys.Linearize(u, params) != EvalStatus::kOk) return OrbitFactor::kUndefined;
  MatrixXd border = MatrixXd::Zero(2, sys.size());
  VectorXd prow, du;
  sys.IntegralRow(u.head(sys.size() - 2), true, &prow);
  border.row(0).head(sys.size() - 2) = prow.transpose();
  border(1, sys.size() - 1) = 1.0;
  if (sys.Solve(border, Eigen::Vector2d::Zero(), true, &du)) return OrbitFactor::kOk;
  if (!or_period) return OrbitFactor::kFailed;
  border(1, sys.size() - 1) = 0.0;
  border(1, sys.size() - 2) = 1.0;
  return sys.Solve(border, Eigen::Vector2d::Zero(), true, &du) ? OrbitFactor::kOk
                                                                : OrbitFactor::kFailed;
}

}  // namespace internal

FloquetResult ClassifyMultipliers(const Eigen::VectorXcd& multipliers, double tol_stability) {
  FloquetResult r;
  r.ok = multipliers.allFinite();
  std::vector<Complex> mu(multipliers.data(), multipliers.data() + multipliers.size());
  std::stable_sort(mu.begin(), mu.end(),
                   [](const Complex& a, const Complex& b) { return std::abs(a) > std::abs(b); });
  r.multipliers = Eigen::Map<const VectorXcd>(mu.data(), static_cast<int>(mu.size()));
  double best = std::numeric_limits<double>::infinity();
  for (int i = 0; i < static_cast<int>(mu.size()); ++i) {
    const double d = std::abs(mu[i] - 1.0);
    if (d < best) best = d, r.trivial_index = i;
  }
  r.trivial_distance = mu.empty() ? 0.0 : best;
  for (int i = 0; i < static_cast<int>(mu.size()); ++i)
    if (i != r.trivial_index && std::abs(mu[i]) > 1.0 + tol_stability) ++r.n_unstable;
  return r;
}

namespace {

// FloquetMultipliers with the collocation system of the orbit (param_index
// valid) built and factored at it by the caller, who may use it further
// (its transfer matrices: CheckMonodromy).
FloquetResult FloquetOfSystem(const VectorField& vf, const PeriodicOrbit& orbit,
                              CollocationSystem* sys, double tol_stability, bool deflate_trivial) {
  FloquetResult r;
  // Factored at the orbit (the period row where the parameter's is singular).
  switch (internal::FactorAtOrbit(*sys, sys->Pack(orbit), orbit.params, true)) {
    case internal::OrbitFactor::kOk: break;
    case internal::OrbitFactor::kUndefined:
      r.message = "the vector field is undefined on the orbit";
      return r;
    case internal::OrbitFactor::kFailed:
      r.message = "singular collocation system";
      return r;
  }
  bool product = false;
  r = internal::SystemMultipliers(
      *sys, tol_stability, 1e3, deflate_trivial,
      [&](int k, VectorXd* f) {
        return vf.F(orbit.profile.col(static_cast<Eigen::Index>(k) * orbit.ncol), orbit.params, f) ==
               EvalStatus::kOk;
      },
      &product);
  r.monodromy = sys->Monodromy();
  r.message = r.ok ? "ok" : "non-finite multipliers";
  return r;
}

void ValidateOrbit(const VectorField& vf, const PeriodicOrbit& orbit) {
  try {
    orbit.Validate(vf.dim(), vf.num_params());
  } catch (const std::invalid_argument& e) {
    Invalid(std::string("orbit.") + e.what());
  }
}

}  // namespace

FloquetResult FloquetMultipliers(const VectorField& vf, const PeriodicOrbit& orbit,
                                 int param_index, double tol_stability, bool deflate_trivial) {
  ValidateOrbit(vf, orbit);
  if (param_index < 0 || param_index >= vf.num_params()) Invalid("param_index out of range");
  CollocationSystem sys(vf, param_index, orbit.mesh, orbit.ncol, orbit.points);
  return FloquetOfSystem(vf, orbit, &sys, tol_stability, deflate_trivial);
}

namespace {

// The collocation's transfer matrices at `orbit` (on its own mesh). They
// need the intervals' condensation only (Factor), not the periodic
// system's solve: that is singular where a non-trivial multiplier is 1,
// which is where LocateEstimatedStabilityChanges looks. False with *why
// where the field is undefined on the orbit, the condensation singular or
// a matrix not finite.
bool OrbitTransferMatrices(const VectorField& vf, const PeriodicOrbit& orbit,
                           std::vector<MatrixXd>* transfer, std::string* why) {
  CollocationSystem sys(vf, 0, orbit.mesh, orbit.ncol, orbit.points);
  if (sys.Linearize(sys.Pack(orbit), orbit.params) != EvalStatus::kOk) {
    *why = "the vector field is undefined on the orbit";
    return false;
  }
  if (!sys.Factor()) {
    *why = "singular condensation of the collocation intervals";
    return false;
  }
  *transfer = sys.TransferMatrices();
  if (!internal::AllFinite(*transfer)) {
    *why = "non-finite transfer matrices";
    return false;
  }
  return true;
}

}  // namespace

FloquetResult SplitMeshMultipliers(const VectorField& vf, const PeriodicOrbit& orbit, int split,
                                   double tol_stability) {
  ValidateOrbit(vf, orbit);
  if (split < 1) Invalid("split must be >= 1");
  FloquetResult r;
  // The orbit's interpolant on the split mesh (node j k + i at
  // tau_{jk+i}; the last node is the orbit's own).
  PeriodicOrbit fine = orbit;
  const int nt = orbit.ntst(), n = vf.dim();
  fine.mesh.resize(static_cast<Eigen::Index>(nt) * split + 1);
  for (int j = 0; j < nt; ++j)
    for (int i = 0; i < split; ++i)
      fine.mesh[j * split + i] = orbit.mesh[j] + (orbit.mesh[j + 1] - orbit.mesh[j]) * i / split;
  fine.mesh[nt * split] = 1.0;
  fine.profile.resize(n, static_cast<Eigen::Index>(nt) * split * orbit.ncol + 1);
  for (Eigen::Index k = 0; k + 1 < fine.profile.cols(); ++k)
    fine.profile.col(k) = orbit.Evaluate(fine.NodeTime(static_cast<int>(k)));
  fine.profile.col(fine.profile.cols() - 1) = orbit.profile.col(orbit.profile.cols() - 1);
  std::vector<MatrixXd> factors;
  if (!OrbitTransferMatrices(vf, fine, &factors, &r.message)) return r;
  const VectorXcd mu = internal::IntervalDeflated(factors, n, [&](int k, VectorXd* f) {
    return vf.F(fine.profile.col(static_cast<Eigen::Index>(k) * fine.ncol), fine.params, f) ==
           EvalStatus::kOk;
  });
  if (mu.size() != n || !mu.allFinite()) {
    r.message = "the orbit's direction f(u) is undefined or zero at a mesh point";
    return r;
  }
  r = ClassifyDeflatedMultipliers(mu, tol_stability);
  r.multipliers = mu;
  std::stable_sort(r.multipliers.begin() + 1, r.multipliers.end(),
                   [](const Complex& a, const Complex& b) { return std::abs(a) > std::abs(b); });
  r.trivial_index = 0;
  r.message = "ok";
  return r;
}

namespace {

// dx/dtau of mesh interval j's Lagrange interpolant (its ncol + 1 nodes) at
// tau, which may lie outside the interval (extrapolation); j is taken
// modulo the intervals, tau shifted by the period with it.
VectorXd IntervalDerivative(const PeriodicOrbit& o, int j, double tau) {
  const int nt = o.ntst(), m = o.ncol;
  while (j < 0) j += nt, tau += 1.0;
  while (j >= nt) j -= nt, tau -= 1.0;
  const double h = o.mesh[j + 1] - o.mesh[j];
  VectorXd l, d;
  internal::Lagrange(m, (tau - o.mesh[j]) / h, &l, &d);
  return o.profile.middleCols(j * m, m + 1) * d / h;
}

// The gradient of switching function k at x (central differences, steps
// 1e-7 max(1, |x_i|)).
VectorXd SwitchingGradient(const VectorField& vf, const VectorXd& x, const VectorXd& params, int k) {
  const int n = vf.dim(), ns = vf.num_switching();
  VectorXd g(n), hp(ns), hm(ns);
  for (int i = 0; i < n; ++i) {
    const double d = 1e-7 * std::max(1.0, std::abs(x[i]));
    VectorXd xp = x, xm = x;
    xp[i] += d;
    xm[i] -= d;
    vf.Switching(xp, params, &hp);
    vf.Switching(xm, params, &hm);
    g[i] = (hp[k] - hm[k]) / (2.0 * d);
  }
  return g;
}

// The passages whose transfer the saltated factors take: those that
// collapse, each but the first of two that share an interval left out.
std::vector<StandstillPassage> AppliedPassages(const std::vector<StandstillPassage>& all, int nt) {
  std::vector<StandstillPassage> out;
  std::vector<bool> covered(nt, false);
  for (const StandstillPassage& ps : all) {
    const int j = ps.mesh_point;
    if (!ps.collapses || j < 1 || j >= nt || covered[j - 1] || covered[j]) continue;
    covered[j - 1] = covered[j] = true;
    out.push_back(ps);
  }
  return out;
}

// The collocation's transfer matrices with the saltation matrix of each
// transversal switching crossing folded into the interval the crossing lies
// in (S T_j or T_j S, by the nearer end; SaltatedMultipliers): one factor per interval, so that
// the products over shooting segments compare with CVODE's factors that
// apply the same matrices at its own crossings (CheckMonodromy); with
// `standstills`, the transfers of the orbit's passages (StandstillPassages)
// in place of the transfer matrices next to them. r's counts set,
// r.floquet untouched; empty where the orbit has fewer than 3 intervals
// (r.floquet.message says why).
std::vector<MatrixXd> SaltatedFactorsWith(const VectorField& vf, const PeriodicOrbit& orbit,
                                          const std::vector<MatrixXd>& transfer,
                                          const std::vector<StandstillPassage>& passages,
                                          bool standstills, SaltationResult* r) {
  const int n = vf.dim(), ns = vf.num_switching(), nt = orbit.ntst(), m = orbit.ncol;
  if (nt < 3) {
    r->floquet.message = "needs at least 3 mesh intervals";
    return {};
  }
  std::vector<MatrixXd> factors = transfer;
  r->jumps = VectorXd::Zero(ns);
  // Passages through a standstill of the field: their transfer S for the
  // two intervals that meet there (S for the first, I for the second, so
  // that there is still one factor per interval), and no saltation within
  // them (S carries the field's jump).
  r->passages = passages;
  std::vector<bool> covered(nt, false);
  for (const StandstillPassage& ps :
       standstills ? AppliedPassages(r->passages, nt) : std::vector<StandstillPassage>{}) {
    const int j = ps.mesh_point;
    covered[j - 1] = covered[j] = true;
    factors[j - 1] = ps.transfer;
    factors[j] = MatrixXd::Identity(n, n);
    ++r->standstills;
  }
  // The sign changes of each switching function between mesh points, at
  // tc within (t_j, t_j+1] (one at a mesh point is the interval's that ends
  // there).
  struct Crossing {
    int k, j;
    double tc;
  };
  std::vector<Crossing> found;
  VectorXd ha(ns), hb(ns), hx(ns);
  for (int j = 0; j < nt && ns > 0; ++j) {
    vf.Switching(orbit.profile.col(j * m), orbit.params, &ha);
    vf.Switching(orbit.profile.col((j + 1) * m), orbit.params, &hb);
    for (int k = 0; k < ns; ++k) {
      if (!((ha[k] < 0.0 && hb[k] >= 0.0) || (ha[k] > 0.0 && hb[k] <= 0.0))) continue;
      ++r->crossings;
      double lo = orbit.mesh[j], hi = orbit.mesh[j + 1];
      const double sign_lo = ha[k] < 0.0 ? -1.0 : 1.0;
      for (int it = 0; it < 60 && hb[k] != 0.0; ++it) {
        const double mid = 0.5 * (lo + hi);
        vf.Switching(orbit.Evaluate(mid), orbit.params, &hx);
        ((hx[k] < 0.0 ? -1.0 : 1.0) == sign_lo ? lo : hi) = mid;
      }
      found.push_back({k, j, hb[k] == 0.0 ? orbit.mesh[j + 1] : 0.5 * (lo + hi)});
    }
  }
  const auto width = [&](int j) { return orbit.mesh[j + 1] - orbit.mesh[j]; };
  // Within 1e-9 of the wider interval, tau = 0 and 1 being one time.
  const auto same_time = [&](double ta, int ja, double tb, int jb) {
    const double d = std::abs(ta - tb);
    return std::min(d, 1.0 - d) <= 1e-9 * std::max(width(ja), width(jb));
  };
  // A function that changes sign twice at one time (at a mesh point, in the
  // intervals either side of it) touches its surface there without
  // crossing it: neither counts. On the car's orbits through the front
  // wheel's standstill the front adhesion function vanishes at the very
  // point where the wheel's speed changes sign; taken as two more crossings
  // it put two more saltations onto the one jump, and the trivial
  // multiplier came out 8e-4 off instead of 2e-9.
  std::vector<bool> gone(found.size(), false);
  for (size_t a = 0; a < found.size(); ++a)
    for (size_t b = a + 1; b < found.size() && !gone[a]; ++b)
      if (!gone[b] && found[b].k == found[a].k &&
          same_time(found[a].tc, found[a].j, found[b].tc, found[b].j))
        gone[a] = gone[b] = true;
  // Where several functions cross at one time the field jumps once there:
  // one saltation, by the surface crossed most transversally
  // (|g^T f-| / (|g| |f-|) largest), each of which maps f- onto f+.
  struct Saltation {
    int k, at;    // switching function, interval
    bool before;  // S before the interval's transfer matrix, else after it
    double tc, transversality;
    VectorXd fm, fp, g;
    int mesh_point;  // the mesh point it is taken at (0 for tau = 1), -1 inside an interval
  };
  std::vector<Saltation> salts;
  for (size_t a = 0; a < found.size(); ++a) {
    if (gone[a]) continue;
    const auto [k, j, tc] = found[a];
    if (covered[j] || (tc - orbit.mesh[j] <= 1e-6 * width(j) && covered[(j + nt - 1) % nt])) continue;
    // The field's limits either side along the orbit: at a mesh point (to
    // 1e-6 of the interval) the derivatives of the interpolants of the
    // intervals that end and start there; inside an interval (whose
    // interpolant straddles the jump), those of its neighbours extrapolated
    // to the crossing. A crossing at the interval's start (a round-off sign
    // at the mesh point) is the previous one's end. (Within 1e-6 the
    // straddled piece costs less than extrapolating a neighbour over a
    // whole interval: on the car's 550 N m end point at 10 deg, on 960
    // intervals with the mesh point 3e-8 of an interval from the front
    // wheel's reversal, the trivial multiplier is 3.5e-9 off with this bound
    // and 5e-7 with 1e-9.)
    const double hj = width(j);
    const bool at_start = tc - orbit.mesh[j] <= 1e-6 * hj;
    const bool at_end = orbit.mesh[j + 1] - tc <= 1e-6 * hj;
    const int c = at_start ? j - 1 : j;  // the interval the crossing ends or lies in
    const bool at_mesh_point = at_start || at_end;
    const VectorXd fm = IntervalDerivative(orbit, at_mesh_point ? c : c - 1, tc) / orbit.period;
    const VectorXd fp = IntervalDerivative(orbit, c + 1, tc) / orbit.period;
    // The switching function's gradient there.
    const VectorXd g = SwitchingGradient(vf, orbit.Evaluate(tc), orbit.params, k);
    const double gm = g.dot(fm), gp = g.dot(fp);
    // Transversal from both sides; a grazing or sliding passage gets none.
    if (!(gm * gp > 0.0) || !(std::abs(gm) > 1e-8 * g.norm() * fm.norm()) || !fm.allFinite() ||
        !fp.allFinite()) {
      ++r->skipped;
      continue;
    }
    // Applied at the mesh point nearest the crossing: after the transfer
    // matrix of the interval it lies in if past the interval's middle, else
    // before it (the interval's collocation points, and so its transfer
    // matrix, then lie mostly past the jump). Either way into that
    // interval's factor, whose time span CVODE crosses the surface in.
    const bool before = at_start || (!at_end && tc - orbit.mesh[j] <= 0.5 * hj);
    const int mp = at_start ? j : (at_end ? (j + 1) % nt : -1);
    Saltation sl{k, j, before, tc, std::abs(gm) / (g.norm() * fm.norm()), fm, fp, g, mp};
    bool merged = false;
    for (Saltation& o : salts) {
      // Two crossings taken at one mesh point have the same limits f-, f+
      // there: one jump (the car's full stop, where both wheel speeds change
      // sign 1e-12 apart in tau, more than 1e-9 of the short interval next
      // to it; two saltations there left the trivial multiplier 1.3e-4 off).
      if (!same_time(o.tc, o.at, tc, j) && !(mp >= 0 && o.mesh_point == mp)) continue;
      if (sl.transversality > o.transversality) o = std::move(sl);
      merged = true;
      break;
    }
    if (!merged) salts.push_back(std::move(sl));
  }
  for (const Saltation& sl : salts) {
    const double jump = (sl.fp - sl.fm).norm() / std::max(sl.fm.norm(), sl.fp.norm());
    r->largest_jump = std::max(r->largest_jump, jump);
    r->jumps[sl.k] = std::max(r->jumps[sl.k], jump);
    ++r->saltations;
    // S = I + (f+ - f-) g^T / (g^T f-) (Leine and Nijmeijer, Dynamics and
    // Bifurcations of Non-Smooth Mechanical Systems, 2004, ch. 2).
    const MatrixXd sm = MatrixXd::Identity(n, n) + (sl.fp - sl.fm) * sl.g.transpose() / sl.g.dot(sl.fm);
    factors[sl.at] = sl.before ? MatrixXd(factors[sl.at] * sm) : MatrixXd(sm * factors[sl.at]);
  }
  return factors;
}

FloquetResult ProductFloquet(const std::vector<MatrixXd>& factors, double tol_stability);

// SaltatedFactorsWith, the standstill passages' transfers taken unless the
// saltation matrices alone give a trivial multiplier ten times closer to 1
// (the product eigensolver's over the factors). At a passage those give the
// jump of the field but not the collapse of the directions transverse to
// the wheel's velocities, which the transfer matrices next to it do not
// resolve: on the car's orbit at T = 78.26 s, 5 deg, both products have lost
// the trivial multiplier (superstable, |M| ~ 1e9), and deflated per interval
// it is 0.157 off without the transfer, 3.5e-6 with it on the graded mesh;
// on the 76.39 s orbit through the full stop the check agrees per segment
// with it only. On the 530 N m end point (5 deg) the saltation alone gives
// 9.7e-9 and the transfer 3.2e-7, on the 550 N m one (10 deg) 5.9e-12 and
// 8.8e-5: there the transfer's own error, first order in the intervals next
// to the passage, is the larger.
// r->floquet is the chosen factors' ProductFloquet (tol_stability) where
// both were compared, else untouched.
std::vector<MatrixXd> SaltatedFactors(const VectorField& vf, const PeriodicOrbit& orbit,
                                      const std::vector<MatrixXd>& transfer, SaltationResult* r,
                                      double tol_stability) {
  const std::vector<StandstillPassage> passages = StandstillPassages(vf, orbit);
  SaltationResult with;
  std::vector<MatrixXd> f = SaltatedFactorsWith(vf, orbit, transfer, passages, true, &with);
  if (with.standstills == 0) {
    *r = std::move(with);
    return f;
  }
  SaltationResult without;
  std::vector<MatrixXd> g = SaltatedFactorsWith(vf, orbit, transfer, passages, false, &without);
  if (internal::AllFinite(f)) with.floquet = ProductFloquet(f, tol_stability);
  if (internal::AllFinite(g)) without.floquet = ProductFloquet(g, tol_stability);
  const double dw = with.floquet.ok ? with.floquet.trivial_distance : std::numeric_limits<double>::infinity();
  const double dg = without.floquet.ok ? without.floquet.trivial_distance : std::numeric_limits<double>::infinity();
  if (!(dg <= 0.1 * dw)) {
    *r = std::move(with);
    return f;
  }
  *r = std::move(without);
  return g;
}

// The multipliers of the product of `factors` (the periodic product
// eigensolver, or the eigenvalues of the assembled matrix where it does not
// converge), classified, with monodromy the assembled product.
FloquetResult ProductFloquet(const std::vector<MatrixXd>& factors, double tol_stability) {
  FloquetResult r;
  if (factors.empty()) {
    r.message = "no factors";
    return r;
  }
  MatrixXd prod = MatrixXd::Identity(factors[0].rows(), factors[0].cols());
  for (const MatrixXd& f : factors) prod = f * prod;
  const ProductEigenvalues pe = PeriodicProductEigenvalues(factors);
  VectorXcd mu;
  if (pe.converged) {
    mu = pe.values;
  } else {
    Eigen::EigenSolver<MatrixXd> es(prod, false);
    if (es.info() != Eigen::Success) {
      r.message = "the eigenvalue solver failed";
      return r;
    }
    mu = es.eigenvalues();
  }
  r = ClassifyMultipliers(mu, tol_stability);
  r.monodromy = std::move(prod);
  r.message = r.ok ? "ok" : "non-finite multipliers";
  return r;
}

}  // namespace

SaltationResult SaltatedMultipliers(const VectorField& vf, const PeriodicOrbit& orbit,
                                    double tol_stability) {
  ValidateOrbit(vf, orbit);
  SaltationResult r;
  if (orbit.ntst() < 3) {
    r.floquet.message = "needs at least 3 mesh intervals";
    return r;
  }
  std::vector<MatrixXd> transfer;
  if (!OrbitTransferMatrices(vf, orbit, &transfer, &r.floquet.message)) return r;
  const std::vector<MatrixXd> factors = SaltatedFactors(vf, orbit, transfer, &r, tol_stability);
  if (r.floquet.multipliers.size() == 0) r.floquet = ProductFloquet(factors, tol_stability);
  return r;
}

bool SaltationPreferred(double plain_trivial_distance, const SaltationResult& saltated, double tol) {
  return plain_trivial_distance > 0.1 * tol && saltated.saltations + saltated.standstills > 0 &&
         saltated.floquet.ok &&
         saltated.floquet.trivial_distance < 0.1 * plain_trivial_distance;
}

namespace {

// The modulus of the non-trivial multiplier nearest the unit circle
// (internal::NearestUnitCircle); 1 for n = 1.
double NearestCircle(const VectorXcd& mu) {
  const Eigen::Index i = internal::NearestUnitCircle(mu);
  return i < 0 ? 1.0 : std::abs(mu[i]);
}

}  // namespace

int EstimateUnreliableStability(const VectorField& vf, PeriodicBranch* branch, int split,
                                double tol_stability) {
  if (branch == nullptr) Invalid("branch must not be null");
  if (split < 1) Invalid("split must be >= 1");
  int estimated = 0;
  const auto estimate = [&](OrbitPoint* p) {
    // A PD/LPC/NS located on the split mesh keeps the multipliers it was
    // located by (on the circle: n_unstable_estimated -1).
    if (IsCycleBifurcation(p->type) && p->multipliers_estimated.size() > 0) return;
    p->multipliers_estimated.resize(0);
    p->n_unstable_estimated = -1;
    if (p->multipliers_reliable || p->orbit.profile.cols() == 0) return;
    const FloquetResult coarse = SplitMeshMultipliers(vf, p->orbit, split, tol_stability);
    const FloquetResult fine = SplitMeshMultipliers(vf, p->orbit, 2 * split, tol_stability);
    if (!coarse.ok || !fine.ok) return;
    p->multipliers_estimated = fine.multipliers;
    // Settled where the two agree on the count and the finer one's
    // multiplier nearest the unit circle is farther from it than the two
    // differ there (their difference: about the coarser one's error, which
    // halving the intervals divides by ~2^(2 ncol - 1) on Radau points,
    // 2^(2 ncol) on Gauss points, where the discretisation converges).
    const double rc = NearestCircle(coarse.multipliers), rf = NearestCircle(fine.multipliers);
    const bool settled = coarse.n_unstable == fine.n_unstable &&
                         ((rc == 0.0 && rf == 0.0) ||
                          std::abs(std::log(rf)) > std::abs(std::log(rf) - std::log(rc)));
    if (settled) p->n_unstable_estimated = fine.n_unstable;
    ++estimated;
  };
  for (OrbitPoint& p : branch->points) estimate(&p);
  for (OrbitSpecialPoint& sp : branch->special_points) estimate(&sp.point);
  return estimated;
}

namespace {

// z as "re+imi" / "re-imi" in os's precision (with real_bare, a real z as
// "re" alone): the form of the messages' multipliers.
std::ostream& WriteComplex(std::ostream& os, std::complex<double> z, bool real_bare = false) {
  os << z.real();
  if (!(real_bare && z.imag() == 0.0)) os << (z.imag() < 0.0 ? "-" : "+") << std::abs(z.imag()) << 'i';
  return os;
}

// The largest distance between the multipliers of a and their greedy
// nearest matches in b, relative to max(1, |mu|) (inf for a non-finite one,
// empty sets or sets of unequal size); *worst_at (if not null) the
// multiplier of a where it is; *match (if not null) the index in b of each
// one's match.
double MatchedDifference(const VectorXcd& a, const VectorXcd& b,
                         std::complex<double>* worst_at = nullptr,
                         std::vector<int>* match = nullptr) {
  const int n = static_cast<int>(a.size());
  if (n == 0 || b.size() != n) return std::numeric_limits<double>::infinity();
  if (match) match->assign(n, -1);
  std::vector<bool> used(n, false);
  double worst = 0.0;
  for (int i = 0; i < n; ++i) {
    int bj = -1;
    double bd = std::numeric_limits<double>::infinity();
    for (int j = 0; j < n; ++j)
      if (!used[j] && std::abs(a[i] - b[j]) < bd) bd = std::abs(a[i] - b[j]), bj = j;
    if (bj < 0) return std::numeric_limits<double>::infinity();  // non-finite: no match
    used[bj] = true;
    if (match) (*match)[i] = bj;
    const double rel = bd / std::max(1.0, std::abs(a[i]));
    if (rel >= worst) {
      worst = rel;
      if (worst_at) *worst_at = a[i];
    }
  }
  return worst;
}

// The largest difference between the means of matched clusters of the two
// sets of multipliers, relative to max(1, |mean|). A cluster: multipliers
// of both sets linked by distances below 10 sqrt(d) max(1, |mu|) (d: the
// relative matrix difference; a defective multiplier splits by ~sqrt(d)).
// The mean of a cluster is as well-conditioned as the matrix (O(d); Kato,
// Perturbation Theory for Linear Operators, II-§1.2), its members are not.
// inf if a cluster holds unequal numbers from the two sets; *largest: the
// largest cluster's size per set.
double ClusterDifference(const VectorXcd& a, const VectorXcd& b, double d, int* largest) {
  const int n = static_cast<int>(a.size());
  *largest = 0;
  if (b.size() != n || n == 0) return std::numeric_limits<double>::infinity();
  std::vector<Complex> mu(2 * n);
  for (int i = 0; i < n; ++i) mu[i] = a[i], mu[n + i] = b[i];
  for (const Complex& z : mu)
    if (!std::isfinite(z.real()) || !std::isfinite(z.imag())) return std::numeric_limits<double>::infinity();
  const double r = 10.0 * std::sqrt(std::max(d, 1e-16));
  // Single linkage by union-find.
  std::vector<int> parent(2 * n);
  for (int i = 0; i < 2 * n; ++i) parent[i] = i;
  const auto find = [&](int i) {
    while (parent[i] != i) i = parent[i] = parent[parent[i]];
    return i;
  };
  for (int i = 0; i < 2 * n; ++i)
    for (int j = i + 1; j < 2 * n; ++j)
      if (std::abs(mu[i] - mu[j]) <= r * std::max({1.0, std::abs(mu[i]), std::abs(mu[j])}))
        parent[find(i)] = find(j);
  double worst = 0.0;
  for (int root = 0; root < 2 * n; ++root) {
    if (find(root) != root) continue;
    Complex sa = 0.0, sb = 0.0;
    int na = 0, nb = 0;
    for (int i = 0; i < 2 * n; ++i) {
      if (find(i) != root) continue;
      if (i < n)
        sa += mu[i], ++na;
      else
        sb += mu[i], ++nb;
    }
    if (na != nb) return std::numeric_limits<double>::infinity();
    *largest = std::max(*largest, na);
    const Complex ma = sa / static_cast<double>(na), mb = sb / static_cast<double>(nb);
    worst = std::max(worst, std::abs(ma - mb) / std::max(1.0, std::abs(mb)));
  }
  return worst;
}

// |J| at the orbit's nodes (the last, node 0 again, left out; 0 where the
// field is undefined) and their median.
struct NodeJacobians {
  std::vector<double> norms;
  double median = 0.0;
};
NodeJacobians JacobianNorms(const VectorField& vf, const PeriodicOrbit& orbit) {
  const int n = vf.dim(), nodes = orbit.num_nodes();
  NodeJacobians r;
  if (nodes < 2) return r;
  r.norms.assign(nodes - 1, 0.0);
  VectorXd f(n);
  MatrixXd jx(n, n);
  for (int k = 0; k + 1 < nodes; ++k)
    if (vf.Jacobian(orbit.profile.col(k), orbit.params, &f, &jx) == EvalStatus::kOk)
      r.norms[k] = jx.norm();
  std::vector<double> sorted = r.norms;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  r.median = sorted[sorted.size() / 2];
  return r;
}

// max |g_k| over the orbit's nodes, per switching function.
VectorXd SwitchingScale(const VectorField& vf, const PeriodicOrbit& orbit) {
  const int ns = vf.num_switching();
  VectorXd h(ns), scale = VectorXd::Zero(ns);
  for (int j = 0; j < orbit.num_nodes(); ++j) {
    vf.Switching(orbit.profile.col(j), orbit.params, &h);
    scale = scale.cwiseMax(h.cwiseAbs());
  }
  return scale;
}

// Why an integrator's steps can collapse on an orbit: where the field's
// Jacobian peaks along it near tau_fail (the largest |J_x|_F at the nodes
// within 1 % of the period, or at the integrator's last state x_fail, above
// 1e3 times the median over the nodes), the orbit passes
// (nearly) through a point where the field is not Lipschitz (the car: a tire
// sticking on its wheel as the wheel turns back, |J| ~ stiffness / |r
// Omega|). Empty otherwise.
std::string SingularStretch(const VectorField& vf, const PeriodicOrbit& orbit, double tau_fail,
                            const VectorXd& x_fail) {
  const int n = vf.dim();
  const NodeJacobians nj = JacobianNorms(vf, orbit);
  if (nj.norms.empty()) return "";
  double near = 0.0;
  for (size_t k = 0; k < nj.norms.size(); ++k) {
    const double d = std::abs(orbit.NodeTime(static_cast<int>(k)) - tau_fail);
    if (std::min(d, 1.0 - d) <= 0.01) near = std::max(near, nj.norms[k]);
  }
  VectorXd f(n);
  MatrixXd jx(n, n);
  const bool defined = vf.Jacobian(x_fail, orbit.params, &f, &jx) == EvalStatus::kOk;
  const double at_fail = defined ? jx.norm() : std::numeric_limits<double>::infinity();
  const double median = nj.median;
  const double peak = std::max(near, at_fail);
  if (!(peak > 1e3 * median)) return "";
  std::ostringstream m;
  m << "the field's Jacobian along the orbit peaks near tau = " << tau_fail << " (|J| up to "
    << near << " at the collocation nodes there and ";
  if (defined)
    m << at_fail;
  else
    m << "undefined";
  m << " at the state where CVODE stopped, against a median of " << median
    << " over the orbit): the orbit passes (nearly) through a point where the field is not "
       "Lipschitz, and CVODE cannot integrate its variational equations through it";
  return m.str();
}

}  // namespace

namespace {

// CVODE left the orbit when its closure exceeds this times max(1, |u|):
// the comparison is then not attainable, and tighter tolerances do not help.
constexpr double kLeftOrbit = 1e-4;

// The band |g_k| < kBridgeBand max |g_k| that CheckMonodromy's bridged
// integration steps across (CheckMonodromyAt). On the car's end point at
// 550 N m (gamma = 10 deg, 480 intervals) the bridged integration's trivial
// multiplier stays within 1e-7 for absolute bands of 1e-4 to 1e-8 rad/s on
// the front wheel's speed (a harness); the band's own error is O(band).
constexpr double kBridgeBand = 1e-7;

// The longest bridge, in units of the period: one step over a kink of the
// field (where it is continuous but its Jacobian jumps) misses ~dt T |J| of
// Phi, so only crossings that take the trajectory at most this long across
// the band are bridged (on the car's front wheel, 1e-7 and 1e-9; its front
// tire's adhesion surface next to it, 2e-4).
constexpr double kBridgeLongest = 1e-6;

// The collocation's saltation matrices mark a switching function's
// crossings for bridging where the field jumps there by more than this
// relative to |f| (CheckMonodromy).
constexpr double kBridgeJump = 1e-2;

// "g0, g3" for {0, 3}.
std::string Indices(const std::vector<int>& ks) {
  std::ostringstream m;
  for (size_t i = 0; i < ks.size(); ++i) m << (i ? ", g" : "g") << ks[i];
  return m.str();
}

// The switching functions that the orbit crosses (a sign change between
// consecutive nodes, not a single node on the other side, which only
// touches the surface) where the field's Jacobian at the nodes next to the
// crossing exceeds 1e3 times its median over the orbit (the stretch
// SingularStretch reports where CVODE fails on it), not counting those
// within the intervals of `passages` (whose transfers carry them).
std::vector<int> SingularCrossings(const VectorField& vf, const PeriodicOrbit& orbit,
                                   const std::vector<StandstillPassage>& passages = {}) {
  const int ns = vf.num_switching(), nodes = orbit.num_nodes();
  std::vector<int> out;
  if (ns == 0 || nodes < 4) return out;
  const NodeJacobians nj = JacobianNorms(vf, orbit);
  const std::vector<double>& norms = nj.norms;
  const double median = nj.median;
  const int m = nodes - 1;  // node m is node 0 again
  MatrixXd h(ns, m);
  VectorXd hj(ns);
  for (int j = 0; j < m; ++j) {
    vf.Switching(orbit.profile.col(j), orbit.params, &hj);
    h.col(j) = hj;
  }
  const auto neg = [&](int k, int j) { return h(k, ((j % m) + m) % m) < 0.0; };
  const auto within_passage = [&](int node) {
    const int interval = (((node % m) + m) % m) / orbit.ncol;
    for (const StandstillPassage& ps : passages)
      if (interval == ps.mesh_point - 1 || interval == ps.mesh_point) return true;
    return false;
  };
  for (int j = 1; j <= m; ++j) {
    if (within_passage(j - 1) || within_passage(j)) continue;
    double peak = 0.0;
    for (int i = j - 2; i <= j + 1; ++i) peak = std::max(peak, norms[((i % m) + m) % m]);
    for (int k = 0; k < ns; ++k) {
      if (neg(k, j - 1) == neg(k, j) || !(peak > 1e3 * median) ||
          std::find(out.begin(), out.end(), k) != out.end())
        continue;
      // A node alone on the other side is a touch of the surface, not a
      // crossing (the car's front adhesion function at the node where the
      // front wheel's centre stops, on a mesh with a point there).
      if (neg(k, j - 2) == neg(k, j) || neg(k, j - 1) == neg(k, j + 1)) continue;
      out.push_back(k);
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

// The switching functions, not in `skip`, that vanish at the state x where
// CVODE failed: those within 1e-6 of their largest modulus over the orbit's
// nodes, or else the one nearest to zero within 1e-2 of it (the car's front
// wheel turning back while its tire sticks: its speed and its adhesion
// function both vanish there); empty if none.
std::vector<int> VanishingSurfaces(const VectorField& vf, const PeriodicOrbit& orbit,
                                   const VectorXd& x, const std::vector<int>& skip) {
  const int ns = vf.num_switching();
  if (ns == 0 || x.size() != vf.dim() || !x.allFinite()) return {};
  const VectorXd scale = SwitchingScale(vf, orbit);
  VectorXd h(ns);
  vf.Switching(x, orbit.params, &h);
  std::vector<int> out;
  int best = -1;
  double best_r = 1e-2;
  for (int k = 0; k < ns; ++k) {
    if (std::find(skip.begin(), skip.end(), k) != skip.end() || !(scale[k] > 0.0)) continue;
    const double r = std::abs(h[k]) / scale[k];
    if (r <= 1e-6) out.push_back(k);
    if (r <= best_r) best = k, best_r = r;
  }
  if (out.empty() && best >= 0) out.push_back(best);
  return out;
}

// Shooting segments start outside the stretch around a standstill passage
// where h T |J| exceeds this on every interval (CheckMonodromyAt).
constexpr double kPassageStiff = 100.0;

// Segments of the multiple-shooting retry (CheckMonodromy).
constexpr int kRetrySegments = 64;

// CheckMonodromy with one CVODE tolerance and at least min_segments
// shooting segments (at most one per mesh interval), against the
// collocation's multipliers `collocation` (FloquetMultipliers of the orbit).
// transfer: the collocation's transfer matrices at the orbit (empty where
// not available), for the comparison per segment. passages: the standstill
// passages whose transfer S the collocation's factors carry
// (SaltatedFactors): CVODE integrates to the start of the first interval
// of each, multiplies Phi by S and goes on from the orbit's state at the
// end of the second (no shooting segment starts at the passage itself).
MonodromyCheck CheckMonodromyAt(const VectorField& vf, const PeriodicOrbit& orbit, double tol,
                                const CvodeOptions& cvode, const FloquetResult& collocation,
                                const std::vector<MatrixXd>& transfer, int min_segments = 1,
                                const std::vector<int>& bridged = {},
                                const std::vector<StandstillPassage>& passages = {}) {
  MonodromyCheck c;
  c.cvode_rtol = cvode.rtol;
  c.collocation = collocation;
  const int n = vf.dim();
  const double period = orbit.period;
  const VectorXd params = orbit.params;
  OdeProblem prob;
  prob.rhs = [&vf, n, period, params](double, const VectorXd& y, VectorXd* dy) {
    VectorXd f(n);
    MatrixXd jx(n, n);
    const VectorXd x = y.head(n);
    if (vf.Jacobian(x, params, &f, &jx, nullptr) != EvalStatus::kOk) return EvalStatus::kUndefined;
    dy->head(n) = period * f;
    const Eigen::Map<const MatrixXd> phi(y.data() + n, n, n);
    Eigen::Map<MatrixXd>(dy->data() + n, n, n) = period * jx * phi;
    return EvalStatus::kOk;
  };
  // Restarted at every zero of a switching function: across a kink of the
  // field the BDF history (and its error estimate) would straddle two smooth
  // pieces; from the restart every step lies in one of them.
  const int ns = vf.num_switching();
  // For each bridged switching function g_k, also the zeros of g_k -+
  // delta_k, delta_k = kBridgeBand max |g_k| over the orbit's nodes: where
  // the trajectory reaches the band |g_k| < delta_k heading for the
  // surface, it is carried across it in one step and Phi multiplied by the
  // crossing's saltation matrix (below).
  const int nb = static_cast<int>(bridged.size());
  VectorXd band = VectorXd::Zero(nb);
  if (nb > 0) {
    const VectorXd scale = SwitchingScale(vf, orbit);
    for (int b = 0; b < nb; ++b) band[b] = kBridgeBand * scale[bridged[b]];
  }
  if (ns > 0) {
    prob.num_roots = ns + 2 * nb;
    prob.roots = [&vf, n, ns, nb, &band, &bridged, params](double, const VectorXd& y,
                                                            VectorXd* g) {
      VectorXd h(ns);
      vf.Switching(y.head(n), params, &h);
      g->head(ns) = h;
      for (int b = 0; b < nb; ++b) {
        (*g)[ns + 2 * b] = h[bridged[b]] - band[b];
        (*g)[ns + 2 * b + 1] = h[bridged[b]] + band[b];
      }
    };
  }
  // The bridge over the band of g_k from the state y at tau = *t (on its
  // edge, heading for the surface): Heun's step over the time the linear
  // approximation takes to cross the band, x_b = x_a + dt T (f(x_a) +
  // f(x_p)) / 2 with x_p = x_a + dt T f(x_a) on the other side, and Phi <-
  // S Phi, S = I + (f(x_b) - f(x_a)) g^T / (g^T f(x_a)) (g the switching
  // function's gradient, central differences). The step skips the stretch
  // where the field is not Lipschitz (the car's front tire sticking as its
  // wheel turns back, |J| ~ 1 / |r Omega_f|), and S carries the jump of the
  // field across it, which the variational equations alone miss. False
  // (and y untouched) where the state is not heading across the band
  // within kBridgeLongest of the period (grazing, or a slow crossing) or the
  // field is undefined.
  const auto bridge_at = [&](double* t, VectorXd* y) {
    const VectorXd xa = y->head(n);
    VectorXd h(ns), hp(ns), fa(n), fp(n), fb(n);
    vf.Switching(xa, params, &h);
    if (vf.F(xa, params, &fa) != EvalStatus::kOk) return false;
    for (int b = 0; b < nb; ++b) {
      const int k = bridged[b];
      if (!(std::abs(std::abs(h[k]) - band[b]) <= 1e-3 * band[b])) continue;
      const VectorXd g = SwitchingGradient(vf, xa, params, k);
      const double gf = g.dot(fa);
      if (!(h[k] * gf < 0.0)) continue;  // leaving the surface
      const double dt = 2.0 * std::abs(h[k]) / (period * std::abs(gf));
      if (!(dt <= kBridgeLongest)) continue;
      const VectorXd xp = xa + dt * period * fa;
      vf.Switching(xp, params, &hp);
      if (!(hp[k] * h[k] < 0.0) || vf.F(xp, params, &fp) != EvalStatus::kOk) continue;
      const VectorXd xb = xa + 0.5 * dt * period * (fa + fp);
      if (vf.F(xb, params, &fb) != EvalStatus::kOk) continue;
      const MatrixXd sm = MatrixXd::Identity(n, n) + (fb - fa) * g.transpose() / gf;
      Eigen::Map<MatrixXd> phi(y->data() + n, n, n);
      const MatrixXd next = sm * phi;
      phi = next;
      y->head(n) = xb;
      *t += dt;
      ++c.bridges;
      return true;
    }
    return false;
  };
  CvodeIntegrator integrator;
  // One segment [t0, t1] from the orbit's state x0 with Phi = I: *phi its
  // monodromy, *closure ||x(t1) - u(t1)||_inf; false with c.message set.
  long steps_left = cvode.max_steps;
  // Where CVODE failed: how far its state was from the orbit's there.
  double failed_off = 0.0;
  // CVODE from tau = *t to t1 (*y: the state and Phi), restarted at the
  // switching functions' zeros and across the bridged bands; false with
  // c.message set where it fails.
  const auto advance = [&](double* tp, double t1, VectorXd* yp) {
    CvodeOptions co = cvode;
    co.stop_at_root = true;
    double& t = *tp;
    VectorXd& y = *yp;
    while (true) {
      co.max_steps = std::max(1L, steps_left);
      const CvodeResult cr = integrator.Integrate(prob, t, y, t1, {}, co);
      if (!cr.ok()) {
        c.message = "CVODE failed: " + cr.message;
        c.cvode_failed_at = cr.t;
        c.cvode_failure = cr.status;
        c.cvode_failed_state = cr.x.head(n);
        const VectorXd on_orbit = orbit.Evaluate(std::clamp(cr.t, 0.0, 1.0));
        failed_off = (cr.x.head(n) - on_orbit).lpNorm<Eigen::Infinity>();
        c.limitation = SingularStretch(vf, orbit, cr.t, cr.x.head(n));
        if (!c.limitation.empty()) c.message += "; not attainable: " + c.limitation;
        return false;
      }
      steps_left -= cr.num_steps;
      y = cr.x;
      if (cr.status == CvodeStatus::kSuccess || !(cr.t < t1)) break;
      ++c.restarts;
      if (c.restarts > 10000 || steps_left <= 0) {
        c.message = "CVODE failed: too many switching restarts";
        return false;
      }
      t = cr.t;
      if (nb > 0 && bridge_at(&t, &y) && !(t < t1)) break;
    }
    t = t1;
    return true;
  };
  const auto segment = [&](double t0, double t1, MatrixXd* phi, double* closure) {
    VectorXd y(n + n * n);
    y.head(n) = orbit.Evaluate(t0);
    if (t0 == 0.0) y.head(n) = orbit.profile.col(0);
    Eigen::Map<MatrixXd>(y.data() + n, n, n).setIdentity();
    double t = t0;
    // The skipped stretches within [t0, t1]: t_j-1 to t_j (Phi <- S Phi)
    // and t_j to t_j+1 (I) of each passage.
    for (const StandstillPassage& ps : passages) {
      const int j = ps.mesh_point;
      for (int half = 0; half < 2; ++half) {
        const double a = orbit.mesh[j - 1 + half], b = orbit.mesh[j + half];
        if (a < t || b > t1) continue;
        if (t < a && !advance(&t, a, &y)) return false;
        if (half == 0) {
          Eigen::Map<MatrixXd> phi(y.data() + n, n, n);
          const MatrixXd next = ps.transfer * phi;
          phi = next;
        }
        y.head(n) = b == 1.0 ? VectorXd(orbit.profile.col(0)) : orbit.Evaluate(b);
        t = b;
      }
    }
    if (t < t1 && !advance(&t, t1, &y)) return false;
    const VectorXd end = t1 == 1.0 ? VectorXd(orbit.profile.col(0)) : orbit.Evaluate(t1);
    *closure = (y.head(n) - end).lpNorm<Eigen::Infinity>();
    *phi = Eigen::Map<const MatrixXd>(y.data() + n, n, n);
    return true;
  };
  // Single shooting over the period; where CVODE leaves the orbit (a
  // strongly unstable one amplifies the start's error beyond 1e-8 of the
  // state's scale), multiple shooting: 8, 64, ... segments starting from the
  // orbit at mesh points, whose monodromies multiply to M (its multipliers
  // by the periodic product eigensolver, which keeps the small ones
  // accurate next to a large one).
  const double scale = std::max(1.0, orbit.profile.cwiseAbs().maxCoeff());
  const int nt = orbit.ntst();
  // The mesh point where shooting segment q of k starts: (q nt) / k, or the
  // one after it where that is a standstill passage's (where f is not
  // defined, and CVODE could not start).
  // Nor inside the stiff stretch around a passage (the intervals next to
  // it with h T |J| above kPassageStiff, contiguous), moved to its end:
  // there the field collapses the directions transverse to the wheel's
  // velocities at rates ~ 1 / |z|, which CVODE follows and a factor's Gauss
  // collocation (not L-stable: its transfer keeps a mode that decays by
  // exp(h lambda) at |R(h lambda)| -> 1) does not, so that a factor
  // starting from Phi = I there differs in those directions, which the
  // passage's transfer (or the one after it) annihilates within a factor
  // that spans it. On the car's orbit at T = 78.26 s (5 deg, 1936
  // intervals graded at the front wheel's standstill) h T |J| is 1e2 to
  // 2e4 over the 97 intervals around it and below 25 next to them, and a
  // factor starting 4 intervals after it differs by 6.3e-3 (1e-7 where
  // none starts there).
  std::vector<std::pair<int, int>> zones;  // [first, last] interval
  if (!passages.empty()) {
    const NodeJacobians nj = JacobianNorms(vf, orbit);
    const auto stiff = [&](int i) {
      if (i < 0 || i >= nt) return false;
      double peak = 0.0;
      for (int r = 0; r <= orbit.ncol; ++r)
        peak = std::max(peak, nj.norms[std::min<size_t>(i * orbit.ncol + r, nj.norms.size() - 1)]);
      return (orbit.mesh[i + 1] - orbit.mesh[i]) * period * peak > kPassageStiff;
    };
    for (const StandstillPassage& ps : passages) {
      int lo = ps.mesh_point - 1, hi = ps.mesh_point;
      while (lo > 1 && stiff(lo - 1)) --lo;
      while (hi < nt - 2 && stiff(hi + 1)) ++hi;
      zones.push_back({lo, hi});
    }
  }
  const auto first_interval = [&](int q, int k) {
    int j = (q * nt) / k;
    if (q > 0 && q < k)
      for (const auto& [lo, hi] : zones)
        if (lo < j && j <= hi) j = hi + 1;
    return j;
  };
  std::vector<MatrixXd> factors;
  // Where CVODE failed after it had left the orbit (a strongly unstable one
  // amplifies its error until the trajectory reaches a stiff or singular
  // region the orbit only passes near), shorter segments stay on it.
  std::string left_before;
  for (int k = std::clamp(min_segments, 1, nt);; k = std::min(nt, 8 * k)) {
    bool left = false;
    factors.assign(k, MatrixXd());
    c.closure = 0.0;
    c.restarts = 0;
    c.bridges = 0;
    c.segments = k;
    steps_left = cvode.max_steps;
    for (int q = 0; q < k; ++q) {
      double closure = 0.0;
      const double t0 = q == 0 ? 0.0 : orbit.mesh[first_interval(q, k)];
      const double t1 = q == k - 1 ? 1.0 : orbit.mesh[first_interval(q + 1, k)];
      // A failure on the orbit (CVODE's steps collapsing on a stiff or
      // singular stretch) is not cured by more segments: reported as it is.
      // One after CVODE had left the orbit is the shooting's: more segments.
      if (!segment(t0, t1, &factors[q], &closure)) {
        if (!(failed_off > kLeftOrbit * scale) || k == nt) return c;
        std::ostringstream m;
        m.precision(3);
        m << "; on " << k << (k == 1 ? " segment" : " segments") << " CVODE left the orbit (by "
          << failed_off << ") and failed";
        left_before = m.str();
        left = true;
        break;
      }
      c.closure = std::max(c.closure, closure);
    }
    if (left) continue;
    if (c.closure <= 1e-8 * scale || k == nt) break;
  }
  MatrixXd m = factors[0];
  for (size_t q = 1; q < factors.size(); ++q) m = factors[q] * m;
  if (factors.size() == 1) {
    Eigen::EigenSolver<MatrixXd> es(m, false);
    c.integration = ClassifyMultipliers(es.eigenvalues(), 1e-6);
    c.integration.ok = es.info() == Eigen::Success;
  } else {
    // The periodic QR iteration does not converge on a (nearly) double
    // multiplier of a Jordan block (next to a fold of cycles), where the
    // moduli are not spread either: then the eigenvalues of M itself.
    const ProductEigenvalues pe = PeriodicProductEigenvalues(factors);
    if (pe.converged) {
      c.integration = ClassifyMultipliers(pe.values, 1e-6);
      c.integration.ok = true;
    } else {
      Eigen::EigenSolver<MatrixXd> es(m, false);
      c.integration = ClassifyMultipliers(es.eigenvalues(), 1e-6);
      c.integration.ok = es.info() == Eigen::Success;
    }
  }
  c.integration.monodromy = m;
  if (!c.collocation.ok || !c.integration.ok) {
    c.message = "multipliers not available: " + c.collocation.message;
    return c;
  }
  // (inf, not NaN, where an assembled matrix overflowed: the product of
  // the transfer matrices of the car's NSM at T = 76.46 s, gamma = 5 deg,
  // whose multipliers the product eigensolver still gives.)
  // The matrices' difference relative to CVODE's largest entry (>= 1).
  const double m_max = m.allFinite() ? std::max(1.0, m.cwiseAbs().maxCoeff())
                                     : std::numeric_limits<double>::infinity();
  c.matrix_difference = c.collocation.monodromy.allFinite() && m.allFinite()
                            ? (c.collocation.monodromy - m).cwiseAbs().maxCoeff() / m_max
                            : std::numeric_limits<double>::infinity();
  std::complex<double> worst_at = 1.0, deflated_worst_at = 1.0;
  c.multiplier_difference =
      MatchedDifference(c.collocation.multipliers, c.integration.multipliers, &worst_at);
  {
    VectorXd f0(n);
    const bool have_f = vf.F(orbit.profile.col(0), orbit.params, &f0) == EvalStatus::kOk;
    if (have_f) {
      c.deflated_collocation = DeflatedMultipliers(c.collocation.monodromy, f0);
      c.deflated_integration = DeflatedMultipliers(m, f0);
    }
    c.deflated_difference =
        MatchedDifference(c.deflated_collocation, c.deflated_integration, &deflated_worst_at);
  }
  c.agree = c.matrix_difference <= tol &&
            (c.multiplier_difference <= tol || c.deflated_difference <= tol);
  // Per segment: the collocation's transfer matrices over each segment
  // against CVODE's factors, and both products' multipliers deflated per
  // segment (Lust 2001), which keep the factors' accuracy where the
  // assembled monodromy is an ill-conditioned product.
  if (factors.size() > 1 && static_cast<int>(transfer.size()) == nt) {
    const int k = static_cast<int>(factors.size());
    std::vector<MatrixXd> grouped(k);
    c.segment_difference = 0.0;
    for (int q = 0; q < k; ++q) {
      const int j0 = first_interval(q, k), j1 = first_interval(q + 1, k);
      MatrixXd p = MatrixXd::Identity(n, n);
      for (int j = j0; j < j1; ++j) p = transfer[j] * p;
      const double d = (p - factors[q]).cwiseAbs().maxCoeff() /
                       std::max(1.0, factors[q].cwiseAbs().maxCoeff());
      c.segment_difference = std::max(c.segment_difference, d);
      grouped[q] = std::move(p);
    }
    constexpr double kInf = std::numeric_limits<double>::infinity();
    if (!std::isfinite(c.segment_difference)) c.segment_difference = kInf;
    MatrixXd fs;
    const auto f_at = [&](int q, VectorXd* f) {
      const Eigen::Index j0 = first_interval(q, k);
      return vf.F(orbit.profile.col(j0 * orbit.ncol), orbit.params, f) == EvalStatus::kOk;
    };
    if (internal::FactorDirections(n, k, f_at, &fs)) {
      c.segment_deflated_collocation = DeflatedProductMultipliers(grouped, fs);
      c.segment_deflated_integration = DeflatedProductMultipliers(factors, fs);
      c.segment_deflated_difference =
          c.segment_deflated_collocation.size() == n && c.segment_deflated_integration.size() == n
              ? MatchedDifference(c.segment_deflated_collocation, c.segment_deflated_integration)
              : kInf;
    }
    if (!c.agree && c.segment_difference <= tol && c.segment_deflated_difference <= tol)
      c.agree = c.agree_per_segment = true;
  }
  c.cluster_difference = ClusterDifference(c.collocation.multipliers, c.integration.multipliers,
                                           c.matrix_difference, &c.largest_cluster);
  // Eigenvalue condition numbers of CVODE's monodromy (||x|| ||y|| / |y^H x|
  // from the right eigenvectors V and the rows of V^-1), over the multipliers
  // above 1e-8 of the largest (the superstable ones differ by O(1e-15) anyway).
  {
    Eigen::EigenSolver<MatrixXd> ev(m, true);
    const Eigen::MatrixXcd v = ev.eigenvectors();
    Eigen::FullPivLU<Eigen::MatrixXcd> lu(v);
    const double top = ev.eigenvalues().cwiseAbs().maxCoeff();
    if (lu.isInvertible()) {
      const Eigen::MatrixXcd w = lu.inverse();
      for (int i = 0; i < n; ++i)
        if (std::abs(ev.eigenvalues()[i]) >= 1e-8 * top)
          c.multiplier_condition = std::max(c.multiplier_condition, v.col(i).norm() * w.row(i).norm());
    } else {
      c.multiplier_condition = std::numeric_limits<double>::infinity();
    }
  }
  const double mu_max = c.collocation.multipliers.size() ? std::abs(c.collocation.multipliers[0]) : 0.0;
  std::ostringstream lim;
  if (c.closure > kLeftOrbit * scale) {
    lim << "CVODE left the orbit (closure " << c.closure << " over each of " << c.segments
        << " segments): the start's error is amplified beyond the tolerance (collocation |mu| up to "
        << mu_max << ", trivial multiplier off by " << c.collocation.trivial_distance
        << "): a strongly unstable or unresolved orbit";
  } else if (!c.agree && c.matrix_difference <= tol &&
             c.multiplier_difference <= std::max(c.multiplier_condition * c.matrix_difference,
                                                 std::sqrt(c.matrix_difference))) {
    lim << "the multipliers are ill-conditioned (condition number " << c.multiplier_condition
        << "): ";
    // Why: a nearly double multiplier 1 (next to a fold of cycles), or
    // another ill-conditioned eigenvalue of a far-from-normal monodromy (on
    // the car's approach to its full stop at 5 deg the trivial multiplier
    // alone is near 1, the other four ~0).
    int near_one = 0;
    for (Eigen::Index i = 0; i < c.collocation.multipliers.size(); ++i)
      near_one += std::abs(c.collocation.multipliers[i] - 1.0) <= 0.1;
    if (near_one >= 2)
      lim << "next to a fold of cycles the multiplier 1 is nearly double (a Jordan block), where a "
             "matrix difference d moves the multipliers by up to ~sqrt(d)";
    else
      WriteComplex(lim << "they differ most at ", worst_at)
          << ", an ill-conditioned eigenvalue of a far-from-normal monodromy (a matrix difference "
             "d moves it by up to the condition number x d, or ~d^(1/k) where k multipliers form a "
             "Jordan block)";
    if (c.largest_cluster > 1)
      lim << "; the means of the clusters of nearly equal multipliers, which d moves by O(d), "
          << (c.cluster_difference <= tol ? "agree" : "differ") << " to " << c.cluster_difference;
  } else if (!c.agree && c.matrix_difference > tol && c.collocation.trivial_distance > 0.1 * tol &&
             c.closure <= 0.01 * c.matrix_difference &&
             c.matrix_difference <= 10.0 * c.collocation.trivial_distance &&
             c.multiplier_difference <= std::max(1.0, c.multiplier_condition) * c.matrix_difference) {
    // The collocation's own error, by its trivial multiplier (exactly 1 for
    // the exact orbit), is of the order of the tolerance, and the matrices
    // differ by no more than 10 times it (CVODE's side closes far below).
    lim << "the collocation resolves this orbit to ~" << c.collocation.trivial_distance
        << " only (its trivial multiplier's distance from 1, on " << orbit.ntst()
        << " intervals): the monodromy matrices differ by " << c.matrix_difference
        << ", within 10 times that, the multipliers by " << c.multiplier_difference
        << " (condition number " << c.multiplier_condition << ")";
  } else if (!c.agree && c.multiplier_condition * c.matrix_difference >= c.multiplier_difference &&
             c.multiplier_condition > 1e3) {
    lim << "multipliers ill-conditioned (condition number " << c.multiplier_condition
        << "): the multiplier difference is within condition number x matrix difference";
    if (c.largest_cluster > 1)
      lim << "; the means of the clusters of nearly equal multipliers "
          << (c.cluster_difference <= tol ? "agree" : "differ") << " to " << c.cluster_difference;
  } else if (!c.agree && c.collocation.trivial_distance > tol) {
    // Checked after the conditioning: at a fold of cycles both methods'
    // trivial multipliers are off by ~sqrt(error), a Jordan block.
    lim << "the collocation does not resolve this orbit: its trivial multiplier is off by "
        << c.collocation.trivial_distance << " (CVODE's by " << c.integration.trivial_distance
        << "), so its multipliers cannot agree to " << tol;
  }
  c.limitation = lim.str();
  std::ostringstream msg;
  if (c.agree_per_segment) {
    // Agreeing only segment by segment: that comparison first, then the
    // whole orbit's products, which an ill-conditioned product (multipliers
    // spread over many decades) makes differ (they are not the verdict).
    msg << "agree per segment: factors " << c.segment_difference
        << ", multipliers with the trivial one deflated per segment " << c.segment_deflated_difference
        << " (tol " << tol << ", multiple shooting, " << c.segments << " segments" << left_before
        << "); the products over the whole orbit differ by more (matrix difference "
        << c.matrix_difference << ", multiplier difference " << c.multiplier_difference
        << ", with the trivial one deflated " << c.deflated_difference << "), CVODE closure "
        << c.closure;
  } else {
    msg << (c.agree ? "agree" : "DISAGREE") << ": matrix difference " << c.matrix_difference
        << ", multiplier difference " << c.multiplier_difference << ", with the trivial one deflated "
        << c.deflated_difference << " (tol " << tol << "), CVODE closure " << c.closure;
  }
  if (c.agree && !c.agree_per_segment && c.deflated_difference > tol &&
      std::isfinite(c.deflated_difference)) {
    // Agreeing plain but not deflated: next to a multiplier of modulus
    // |M| (a strongly unstable orbit) the matrices' relative difference d is
    // d |M| in absolute terms, which the deflated small multipliers (the
    // trivial one's replacement among them) take whole.
    const double abs_deflated = c.deflated_difference * std::max(1.0, std::abs(deflated_worst_at));
    const double abs_matrix = c.matrix_difference * m_max;
    WriteComplex(msg << " (the deflated ones differ by " << abs_deflated << " at ", deflated_worst_at)
        << ": " << (abs_deflated <= abs_matrix ? "within" : "beyond")
        << " the matrices' difference in absolute terms, " << abs_matrix << " with |M| up to "
        << m_max << ")";
  }
  if (c.segments > 1 && !c.agree_per_segment) {
    msg << " (multiple shooting, " << c.segments << " segments" << left_before;
    if (!std::isnan(c.segment_difference))
      msg << "; per segment: factors " << c.segment_difference
          << ", multipliers with the trivial one deflated per segment "
          << c.segment_deflated_difference;
    msg << ")";
  }
  if (!c.collocation.monodromy.allFinite() || !m.allFinite())
    msg << " (the " << (m.allFinite() ? "collocation's" : "CVODE") << " monodromy matrix is not finite)";
  if (!c.limitation.empty()) msg << "; not attainable: " << c.limitation;
  c.message = msg.str();
  return c;
}

// Text into a check's message, at the end of its first clause (before any
// "; not attainable").
void Remark(MonodromyCheck* m, const std::string& text) {
  const size_t cut = m->message.find("; not attainable");
  m->message.insert(cut == std::string::npos ? m->message.size() : cut, text);
}

// CheckMonodromy from the orbit's tau = 0.
MonodromyCheck CheckMonodromyFromZero(const VectorField& vf, const PeriodicOrbit& orbit,
                                      double tol, const CvodeOptions& cvode) {
  // The plain eigenvalues, as CVODE's (the deflated ones of both are
  // compared as well).
  ValidateOrbit(vf, orbit);
  CollocationSystem sys(vf, 0, orbit.mesh, orbit.ncol, orbit.points);
  const FloquetResult collocation = FloquetOfSystem(vf, orbit, &sys, 1e-6, false);
  // The collocation's transfer matrices, from the same factorisation (for
  // the comparison per segment and the product's conditioning; empty where
  // not available or not finite).
  std::vector<MatrixXd> transfer;
  if (collocation.monodromy.size() > 0) {  // the system was factored at the orbit
    transfer = sys.TransferMatrices();
    for (const MatrixXd& f : transfer)
      if (!f.allFinite()) transfer.clear();
  }
  // Where the plain trivial multiplier is off and the saltation matrices at
  // the orbit's switching crossings bring it ten times closer to 1 (the
  // field jumps there: SaltatedMultipliers), the collocation side is the
  // saltated one, and CVODE applies saltation matrices at its own crossings
  // (bridges) so that both are the monodromy of the flow.
  FloquetResult coll = collocation;
  std::vector<MatrixXd> factors = transfer;
  bool saltated = false;
  int saltations = 0;
  std::vector<int> bridged;  // the switching functions whose crossings CVODE bridges
  SaltationResult sr;
  std::vector<MatrixXd> sf;  // the saltated factors (empty where there are none)
  bool sf_done = false;
  // Whether there are saltated factors, computed where first asked.
  const auto have_saltated = [&] {
    if (!sf_done && collocation.ok && !transfer.empty() &&
        (vf.num_switching() > 0 || !vf.Standstills(orbit.params).empty())) {
      sf = SaltatedFactors(vf, orbit, transfer, &sr, 1e-6);
      if (sr.saltations + sr.standstills > 0 && internal::AllFinite(sf)) {
        if (sr.floquet.multipliers.size() == 0) sr.floquet = ProductFloquet(sf, 1e-6);
      } else {
        sf.clear();
      }
    }
    sf_done = true;
    return !sf.empty();
  };
  // The collocation side saltated, and CVODE's bridges across the surfaces
  // where the field jumps (by more than the interpolants' extrapolation
  // error at a kink, ~1e-3 of |f| on the car's orbits) and those crossed
  // where the field is not Lipschitz (CVODE would fail there: the car's
  // front wheel turning back while its tire sticks, whose crossings the
  // saltation matrices are for).
  std::vector<StandstillPassage> skips;  // CVODE's, where the factors carry their S
  const auto use_saltated = [&] {
    coll = sr.floquet;
    factors = sf;
    saltated = true;
    if (sr.standstills > 0) skips = AppliedPassages(sr.passages, orbit.ntst());
    saltations = sr.saltations;
    for (int k : SingularCrossings(vf, orbit, skips))
      if (std::find(bridged.begin(), bridged.end(), k) == bridged.end()) bridged.push_back(k);
    for (int k = 0; k < vf.num_switching(); ++k)
      if (sr.jumps[k] > kBridgeJump &&
          std::find(bridged.begin(), bridged.end(), k) == bridged.end())
        bridged.push_back(k);
  };
  // Where the orbit passes through a standstill of the field (transfers in
  // the saltated factors), the plain factors miss its collapse whatever the
  // mesh, and CVODE cannot integrate across it: the saltated side from the
  // start.
  if ((collocation.trivial_distance > 0.1 * tol && have_saltated() &&
       SaltationPreferred(collocation.trivial_distance, sr, tol)) ||
      (have_saltated() && sr.standstills > 0))
    use_saltated();
  MonodromyCheck c = CheckMonodromyAt(vf, orbit, tol, cvode, coll, factors, 1, bridged, skips);
  // CVODE failed on a stretch where the field is not Lipschitz (the orbit
  // passes through a point where |J| is unbounded: the car's front tire
  // sticking while its wheel turns back, |J| ~ 1 / |r Omega_f|): again with
  // bridges across the switching surfaces that vanish at the state where it
  // failed, which step over the singular point; and so on while it fails so
  // and further surfaces vanish where it stops (the car's NSM at T = 76.46 s,
  // gamma = 5 deg, gets round once the rear wheel's speed, which vanishes
  // there too, is bridged as well).
  std::string unbridged;
  // Not where CVODE ran out of steps: it crawled on (a sliding passage
  // along a surface rather than across it, which a bridge cannot carry).
  for (int round = 0; round < vf.num_switching() && !c.integration.ok && !c.limitation.empty() &&
                      c.cvode_failure != CvodeStatus::kMaxSteps;
       ++round) {
    const std::vector<int> more = VanishingSurfaces(vf, orbit, c.cvode_failed_state, bridged);
    if (more.empty()) break;
    bridged.insert(bridged.end(), more.begin(), more.end());
    // CVODE's monodromy now has saltation matrices at its bridged crossings:
    // the collocation's gets those at its crossings too, so that both are the
    // flow's (where the field jumps at a bridged crossing, the plain factors
    // differ from CVODE's by the jump: on the car's orbits through the full
    // stop at 463.5209 N m, gamma = 5 deg, the factors per segment by 0.019
    // to 0.031 on 3840 to 960 intervals, the stop's jump being 0.034 of |f|;
    // with the saltation on both sides 4.8e-5 on 3840. Test
    // CarOrbits.Gamma5EndPointPassesThroughTheFullStopAndAgreesWithCvode).
    // Not where the saltation matrices take its trivial multiplier farther
    // from 1 (crossings inside coarse intervals: the 550 N m end point at 10
    // deg on the branch's 80 intervals, 0.039 off against 6e-4 plain).
    if (!saltated && have_saltated() &&
        sr.floquet.trivial_distance <= collocation.trivial_distance)
      use_saltated();
    MonodromyCheck d = CheckMonodromyAt(vf, orbit, tol, cvode, coll, factors, 1, bridged, skips);
    if (unbridged.empty())
      unbridged = std::string(bridged.size() > more.size() ? "; bridging fewer, " : "; without, ") +
                  c.message.substr(0, c.message.find("; not attainable"));
    c = std::move(d);
  }
  const auto best = [](const MonodromyCheck& m) {
    return std::min(m.multiplier_difference, m.deflated_difference);
  };
  // Multiple shooting where single shooting got round the orbit but does
  // not agree: from the orbit's states at kRetrySegments mesh points, each
  // factor integrated from Phi = I (so that CVODE's error is relative to
  // each factor, not to the transient growth of Phi over the period) and
  // the multipliers by the product eigensolver. Where the multipliers are
  // ill-conditioned as eigenvalues of the assembled matrix, this is the
  // accurate side: the car's PD at 463.512 N m (gamma = 5 deg) differed by
  // 2.6e-6 with one segment at rtol 1e-13, by 7.3e-10 with 64 at 1e-11. Kept
  // if it agrees or comes closer.
  const int retry = std::min(kRetrySegments, orbit.ntst());
  if (!c.agree && c.integration.ok && c.collocation.ok && c.segments < retry) {
    MonodromyCheck d = CheckMonodromyAt(vf, orbit, tol, cvode, coll, factors, retry, bridged, skips);
    if (d.integration.ok && (d.agree || best(d) < best(c))) {
      std::ostringstream more;
      more.precision(3);
      more << " (" << c.segments << (c.segments == 1 ? " segment" : " segments")
           << ": multiplier difference " << c.multiplier_difference << ", deflated "
           << c.deflated_difference << ")";
      Remark(&d, more.str());
      c = std::move(d);
    }
  }
  // CVODE's own error: where it got round the orbit and the two still
  // disagree, while the collocation resolves the orbit (its trivial
  // multiplier within tol of 1) or the matrices agree (the multipliers are
  // ill-conditioned, as next to a fold of cycles, where the trivial one is
  // split by ~sqrt(d)), or, with multiple shooting, the segments' factors
  // agree (the plain multipliers of the assembled matrices can be far off
  // while those deflated per segment keep the factors' accuracy: on the
  // car's LPC and PD 3e-4 s of period apart at 463.5209 N m, gamma = 5 deg,
  // factors 6e-11 apart, and the multipliers deflated per segment 4.8e-6
  // at rtol 1e-11, 1.0e-6 at 1e-12): tighter tolerances, while CVODE
  // succeeds and its matrix converges, the first run that agrees ending it.
  const double scale = std::max(1.0, orbit.profile.cwiseAbs().maxCoeff());
  CvodeOptions tight = cvode;
  for (int k = 0; k < 2 && !c.agree && c.integration.ok && c.collocation.ok &&
                  (c.collocation.trivial_distance <= tol || c.matrix_difference <= tol ||
                   (c.segments > 1 && c.segment_difference <= tol)) &&
                  c.closure <= kLeftOrbit * scale && tight.rtol >= 1e-12 * (1.0 - 1e-9);
       ++k) {
    tight.rtol /= 10.0;
    tight.atol /= 10.0;
    MonodromyCheck d = CheckMonodromyAt(vf, orbit, tol, tight, coll, factors, c.segments, bridged, skips);
    if (!d.integration.ok) break;
    const MatrixXd& m0 = c.integration.monodromy;
    const MatrixXd& m1 = d.integration.monodromy;
    d.cvode_change = (m1 - m0).cwiseAbs().maxCoeff() / std::max(1.0, m1.cwiseAbs().maxCoeff());
    // CVODE no longer converging with its tolerance (roundoff: at the car's
    // fold of cycles at 488.5177 N m its matrix moved by 9.7e-8 from 1e-11 to
    // 1e-12 and by 2.3e-7 from 1e-12 to 1e-13): the run before is kept.
    if (k > 0 && d.cvode_change >= c.cvode_change) break;
    std::ostringstream more;
    more.precision(3);
    more << " (CVODE at rtol " << tight.rtol << ": its monodromy moved by " << d.cvode_change
         << " from rtol " << c.cvode_rtol << ")";
    Remark(&d, more.str());
    c = std::move(d);
  }
  c.collocation_saltated = saltated;
  c.bridged = bridged;
  c.standstills = static_cast<int>(skips.size());
  if (saltated || c.bridges > 0) {
    std::ostringstream more;
    if (saltated) {
      more << " (the collocation's multipliers with the saltation matrices at its " << saltations
           << " switching crossing(s)";
      if (!skips.empty())
        more << " and the transfer across " << skips.size()
             << " standstill passage(s), by which CVODE's monodromy is carried across them too";
      more << ": plain, the trivial one is off by " << collocation.trivial_distance << ")";
    }
    if (c.bridges > 0)
      more << " (CVODE stepped across " << c.bridges
           << " crossing(s) of the switching surface(s) " << Indices(bridged)
           << " with their saltation matrices" << unbridged << ")";
    Remark(&c, more.str());
  }
  // The conditioning of M as the product of the collocation's transfer
  // matrices: where the two disagree, whether errors of the factors can be
  // what differs.
  if (!transfer.empty()) c.product_condition = ProductCondition(transfer);
  if (!c.agree && !std::isnan(c.product_condition)) {
    std::ostringstream more;
    more.precision(3);
    more << "; the collocation's transfer matrices multiply to M with condition number "
         << c.product_condition << " (max_j |T_K-1 ... T_j+1| |T_j ... T_0| / |M|)";
    c.message += more.str();
  }
  return c;
}

// The mesh point (other than 0) whose state is farthest from every
// switching surface (the smallest |g_k| / max |g_k| over the orbit's nodes
// is largest there); 0 where the field has none or the orbit one interval.
int FarthestFromSwitching(const VectorField& vf, const PeriodicOrbit& orbit) {
  const int ns = vf.num_switching();
  if (ns == 0) return 0;
  const VectorXd scale = SwitchingScale(vf, orbit);
  VectorXd h(ns);
  int best = 0;
  double best_r = -1.0;
  for (int j = 1; j < orbit.ntst(); ++j) {
    vf.Switching(orbit.profile.col(j * orbit.ncol), orbit.params, &h);
    double r = std::numeric_limits<double>::infinity();
    for (int k = 0; k < ns; ++k)
      if (scale[k] > 0.0) r = std::min(r, std::abs(h[k]) / scale[k]);
    if (r > best_r) best = j, best_r = r;
  }
  return best;
}

}  // namespace

MonodromyCheck CheckMonodromy(const VectorField& vf, const PeriodicOrbit& orbit, double tol,
                              const CvodeOptions& cvode) {
  if (!(tol > 0.0)) Invalid("tol must be > 0");
  MonodromyCheck c = CheckMonodromyFromZero(vf, orbit, tol, cvode);
  // CVODE failed within the first mesh interval, where it starts: the
  // orbit's tau = 0 can be a point where the field is not Lipschitz (the
  // car's full stop, where every direction of the velocities gives other
  // slips), from which CVODE cannot take a step, while it steps across it
  // from elsewhere (bridges). Then the check is made on the orbit rotated by
  // whole intervals to the mesh point farthest from the switching surfaces
  // (the same collocation solution; the multipliers do not depend on the
  // base point, the monodromy matrices are those at it), kept if CVODE gets
  // round there. On the car's end point at 530 N m, gamma = 5 deg, with the
  // stop moved to tau = 0: CVODE failed at tau = 5e-14 ("not attainable"),
  // and rotated the check agrees as it does on the orbit the study gives.
  if (c.integration.ok || !(c.cvode_failed_at < orbit.mesh[1])) return c;
  const int k = FarthestFromSwitching(vf, orbit);
  if (k == 0) return c;
  MonodromyCheck d = CheckMonodromyFromZero(vf, RotatedByIntervals(orbit, k), tol, cvode);
  if (!d.integration.ok) return c;
  d.base_tau = orbit.mesh[k];
  std::ostringstream more;
  more.precision(6);
  more << " (from tau = " << d.base_tau << ", mesh point " << k
       << ", the monodromy matrices taken there; from tau = 0 CVODE failed at tau = ";
  more.precision(3);
  more << c.cvode_failed_at << ")";
  Remark(&d, more.str());
  return d;
}

OneSidedMultipliers CompareOneSided(const VectorXcd& before, const VectorXcd& after, double tol,
                                    double tol_stability) {
  if (!(tol > 0.0)) Invalid("tol must be > 0");
  OneSidedMultipliers r;
  std::ostringstream m;
  m.precision(3);
  const bool have_before = before.size() > 0 && before.allFinite();
  const bool have_after = after.size() > 0 && after.allFinite();
  if (!have_before || !have_after) {
    m << (have_before ? "only the side before it has"
                      : have_after ? "only the side after it has" : "neither side has")
      << " multipliers that CVODE confirms: no limit";
    r.message = m.str();
    return r;
  }
  const int n = static_cast<int>(before.size());
  if (after.size() != n) {
    m << "the sides have " << n << " and " << after.size() << " multipliers: no limit";
    r.message = m.str();
    return r;
  }
  // The trivial multiplier is 1 on both sides, its distance from 1 each
  // side's error (on the car's orbits through a wheel's standstill, that of
  // the transfer across it: 8e-5 and 3.7e-4 next to the 78.84 s graze at
  // 5 deg, on paths that put the NSM on its far side, while the other four
  // are below 1e-13 on both sides): it is not compared, and the limit's
  // trivial distance is the larger of the two. The others are matched
  // greedily, as the check matches the collocation's with CVODE's.
  std::vector<int> match;
  const double worst =
      MatchedDifference(before.tail(n - 1), after.tail(n - 1), nullptr, &match);
  VectorXcd mean(n);
  mean[0] = 0.5 * (before[0] + after[0]);
  for (int i = 1; i < n && std::isfinite(worst); ++i)
    mean[i] = 0.5 * (before[i] + after[1 + match[i - 1]]);
  const double triv_before = std::abs(before[0] - 1.0), triv_after = std::abs(after[0] - 1.0);
  r.difference = worst;
  r.agree = worst <= tol;
  m << "the non-trivial multipliers either side, as CVODE confirms them, "
    << (r.agree ? "agree to " : "differ by ") << worst << " (tol " << tol
    << "; the trivial ones off by " << triv_before << " before it and " << triv_after << " after it)";
  if (r.agree) {
    r.limit = ClassifyDeflatedMultipliers(mean, tol_stability);
    r.limit.trivial_distance = std::max(triv_before, triv_after);
    m << ": as their limit (the means)";
    for (int i = 0; i < n; ++i) {
      WriteComplex(m << (i ? ", " : " "), r.limit.multipliers[i], true);
    }
    m << " (n_unstable " << r.limit.n_unstable << ")";
  } else {
    m << ": the multipliers jump at this point";
  }
  r.message = m.str();
  return r;
}

}  // namespace vbif
