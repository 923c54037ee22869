// Mesh adaptation of collocated periodic orbits: AUTO's equidistribution,
// interpolation onto a new mesh, mesh points on the switching crossings
// (periodic.h).
#include "vbif/continuation/periodic.h"

#include "periodic_internal.h"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

namespace vbif {
namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;

using internal::Invalid;

}  // namespace

namespace {

// AUTO's error monitor per interval of orbit's mesh (ADAPT/EQDF): the
// (ncol+1)-th derivative's norm to the power 1 / (ncol + 1), smoothed over
// neighbouring intervals and floored at 5 % of its mean.
VectorXd MeshMonitor(const PeriodicOrbit& orbit) {
  const int nt = orbit.ntst(), m = orbit.ncol, n = static_cast<int>(orbit.profile.rows());
  if (orbit.profile.cols() != nt * m + 1) Invalid("orbit.profile does not match the mesh");
  // ncol-th derivative on every interval: m-th forward difference over (h/m)^m.
  std::vector<double> binom(m + 1, 1.0);
  for (int i = 1; i <= m; ++i) binom[i] = binom[i - 1] * (m - i + 1) / i;
  MatrixXd dm(n, nt);
  for (int j = 0; j < nt; ++j) {
    const double h = orbit.mesh[j + 1] - orbit.mesh[j];
    VectorXd diff = VectorXd::Zero(n);
    for (int i = 0; i <= m; ++i)
      diff += (((m - i) % 2) ? -1.0 : 1.0) * binom[i] * orbit.profile.col(j * m + i);
    dm.col(j) = diff / std::pow(h / m, m);
  }
  // (ncol+1)-th derivative by differences of neighbouring intervals (cyclic),
  // monitor |u^(m+1)|^(1/(m+1)) per interval (AUTO's ADAPT/EQDF).
  VectorXd rho(nt);
  for (int j = 0; j < nt; ++j) {
    const int jp = (j + 1) % nt, jm = (j - 1 + nt) % nt;
    const double hj = orbit.mesh[j + 1] - orbit.mesh[j];
    const double hp = orbit.mesh[jp + 1] - orbit.mesh[jp], hm = orbit.mesh[jm + 1] - orbit.mesh[jm];
    const double d = ((dm.col(jp) - dm.col(j)).norm() / (0.5 * (hp + hj)) +
                      (dm.col(j) - dm.col(jm)).norm() / (0.5 * (hm + hj))) /
                     2.0;
    rho[j] = std::pow(d, 1.0 / (m + 1));
  }
  // Two passes of the filter (1/4, 1/2, 1/4) over neighbouring intervals,
  // as moving-mesh methods smooth their monitors (Huang & Russell, Adaptive
  // Moving Mesh Methods, 2011). Where the field is only C^1 (a tire entering
  // total sliding: its second derivative jumps) the estimate on the interval
  // that holds the kink depends on where in it the kink falls, and the mesh
  // does not settle: ten adaptations in a row of one orbit of the car (520
  // N m, gamma = 10 deg, each re-corrected) left MeshEquidistribution
  // between 1.4 and 6.9 unsmoothed (above 3 twice), 1.3 and 3.6 smoothed
  // (above 3 once). With PeriodicOptions::adapt_above the car's branches take
  // fewer solves smoothed (vehicle::DefaultOrbitOptions5).
  for (int pass = 0; pass < 2; ++pass) {
    const VectorXd r = rho;
    for (int j = 0; j < nt; ++j)
      rho[j] = 0.25 * r[(j - 1 + nt) % nt] + 0.5 * r[j] + 0.25 * r[(j + 1) % nt];
  }
  // A floor keeps every interval from collapsing where u is nearly polynomial.
  const double mean_rho = rho.mean();
  rho = rho.array().max(0.05 * mean_rho + 1e-300);
  return rho;
}

// The mesh of ntst intervals that equidistributes MeshMonitor(orbit).
VectorXd EquidistributedMesh(const PeriodicOrbit& orbit, int ntst) {
  const int nt = orbit.ntst();
  const VectorXd rho = MeshMonitor(orbit);
  VectorXd cum(nt + 1);
  cum[0] = 0.0;
  for (int j = 0; j < nt; ++j) cum[j + 1] = cum[j] + rho[j] * (orbit.mesh[j + 1] - orbit.mesh[j]);
  VectorXd mesh(ntst + 1);
  mesh[0] = 0.0;
  mesh[ntst] = 1.0;
  int j = 0;
  for (int k = 1; k < ntst; ++k) {
    const double target = cum[nt] * k / ntst;
    while (j < nt - 1 && cum[j + 1] < target) ++j;
    mesh[k] = orbit.mesh[j] + (target - cum[j]) / rho[j];
  }
  return mesh;
}

}  // namespace

PeriodicOrbit OrbitOnMesh(const PeriodicOrbit& orbit, const Eigen::VectorXd& mesh) {
  const int nt = static_cast<int>(mesh.size()) - 1, n = static_cast<int>(orbit.profile.rows());
  if (orbit.profile.cols() != orbit.ntst() * orbit.ncol + 1)
    Invalid("orbit.profile does not match the mesh");
  if (nt < 1 || mesh[0] != 0.0 || mesh[nt] != 1.0) Invalid("mesh must run from 0 to 1");
  for (int j = 0; j < nt; ++j)
    if (!(mesh[j + 1] > mesh[j])) Invalid("mesh must increase");
  PeriodicOrbit a;
  a.ncol = orbit.ncol;
  a.points = orbit.points;
  a.period = orbit.period;
  a.params = orbit.params;
  a.mesh = mesh;
  a.profile.resize(n, nt * a.ncol + 1);
  for (int k = 0; k < a.profile.cols(); ++k) a.profile.col(k) = orbit.Evaluate(a.NodeTime(k));
  a.profile.col(a.profile.cols() - 1) = orbit.profile.col(orbit.profile.cols() - 1);
  return a;
}

PeriodicOrbit AdaptMesh(const PeriodicOrbit& orbit, int ntst) {
  if (ntst == 0) ntst = orbit.ntst();
  if (ntst < 1) Invalid("ntst must be >= 1");
  return OrbitOnMesh(orbit, EquidistributedMesh(orbit, ntst));
}

double MeshEquidistribution(const PeriodicOrbit& orbit) {
  const VectorXd rho = MeshMonitor(orbit);
  const int nt = orbit.ntst();
  double sum = 0.0, mx = 0.0;
  for (int j = 0; j < nt; ++j) {
    const double e = rho[j] * (orbit.mesh[j + 1] - orbit.mesh[j]);
    sum += e;
    mx = std::max(mx, e);
  }
  return mx / (sum / nt);
}

std::vector<double> SwitchingCrossings(const VectorField& vf, const PeriodicOrbit& orbit) {
  std::vector<double> out;
  const int ns = vf.num_switching(), nodes = orbit.num_nodes();
  if (ns == 0 || nodes < 2) return out;
  VectorXd h(ns);
  MatrixXd vals(ns, nodes);
  for (int k = 0; k < nodes; ++k) {
    vf.Switching(orbit.profile.col(k), orbit.params, &h);
    vals.col(k) = h;
  }
  for (int q = 0; q < ns; ++q)
    for (int k = 0; k + 1 < nodes; ++k) {
      if ((vals(q, k) > 0.0) == (vals(q, k + 1) > 0.0)) continue;
      double a = orbit.NodeTime(k), b = k + 1 == nodes - 1 ? 1.0 : orbit.NodeTime(k + 1);
      const bool pos_a = vals(q, k) > 0.0;
      // Bisection on the interval polynomial (the node pair lies in one interval).
      for (int it = 0; it < 60 && b - a > 1e-15; ++it) {
        const double m = 0.5 * (a + b);
        vf.Switching(orbit.Evaluate(m), orbit.params, &h);
        if ((h[q] > 0.0) == pos_a) a = m;
        else b = m;
      }
      const double t = 0.5 * (a + b);
      if (t > 0.0 && t < 1.0) out.push_back(t);
    }
  std::sort(out.begin(), out.end());
  return out;
}

PeriodicOrbit AdaptMesh(const VectorField& vf, const PeriodicOrbit& orbit, int ntst) {
  PeriodicOrbit eq = AdaptMesh(orbit, ntst);
  const std::vector<double> crossings = SwitchingCrossings(vf, orbit);
  const int nt = eq.ntst();
  if (crossings.empty() || nt < 2) return eq;
  VectorXd mesh = eq.mesh;
  std::vector<bool> fixed(nt + 1, false);
  fixed[0] = fixed[nt] = true;
  bool moved = false;
  for (double t : crossings) {
    // Nearest interior mesh point of the equidistributed mesh.
    int j = 1;
    for (int i = 2; i < nt; ++i)
      if (std::abs(eq.mesh[i] - t) < std::abs(eq.mesh[j] - t)) j = i;
    if (fixed[j] || !(t > mesh[j - 1] && t < mesh[j + 1])) continue;
    // Never an interval below 1e-6 of its neighbour pair (a crossing next to
    // tau = 0 or to another crossing stays inside its interval instead).
    const double pair = mesh[j + 1] - mesh[j - 1];
    if (t - mesh[j - 1] < 1e-6 * pair || mesh[j + 1] - t < 1e-6 * pair) continue;
    mesh[j] = t;
    fixed[j] = true;
    moved = true;
  }
  if (!moved) return eq;
  PeriodicOrbit a = eq;
  a.mesh = mesh;
  for (int k = 0; k < a.num_nodes(); ++k) a.profile.col(k) = orbit.Evaluate(a.NodeTime(k));
  a.profile.col(a.profile.cols() - 1) = orbit.profile.col(orbit.profile.cols() - 1);
  return a;
}

double SwitchingMeshDistance(const VectorField& vf, const PeriodicOrbit& orbit) {
  double worst = 0.0;
  const int nt = orbit.ntst();
  for (double t : SwitchingCrossings(vf, orbit)) {
    const int j = std::clamp(static_cast<int>(std::upper_bound(orbit.mesh.data(), orbit.mesh.data() + nt + 1, t) -
                                              orbit.mesh.data()) - 1,
                             0, nt - 1);
    const double h = orbit.mesh[j + 1] - orbit.mesh[j];
    const double d = std::min(t - orbit.mesh[j], orbit.mesh[j + 1] - t);
    worst = std::max(worst, std::max(0.0, d) / h);
  }
  return worst;
}

}  // namespace vbif
