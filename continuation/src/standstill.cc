// Passages of periodic orbits through a standstill of their field (a set
// z = P x = 0 near which the field depends on the direction of z only), the
// transfer across one in the limit of short intervals, and the mesh graded
// towards them (periodic.h).
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "vbif/continuation/periodic.h"
#include "vbif/core/eigen_instances.h"

namespace vbif {
namespace {

using Eigen::MatrixXd;
using Eigen::VectorXcd;
using Eigen::VectorXd;

// |z(t_j)| below this times |z| half an interval either side: the orbit
// reaches the standstill at the mesh point. On the car's refined orbit at
// T = 78.26 s, 5 deg, 1.9e-13 m/s against ~1e-2 (2e-11); next to the
// graze at T = 78.8428 s, where it arrives at 0.05 m/s, 2e-10 against
// 4e-5 (5e-6); on the near side, at the NSM T = 78.84 s, it passes next to
// the standstill, 2.9e-5 against 3e-2 (1e-3), and is not counted.
constexpr double kAtStandstill = 1e-4;
// z linear in time either side: |z| half an interval away within this of
// |P f| times that time.
constexpr double kLinear = 0.1;

// The collapse onto the ray the orbit arrives along (side -1) or leaves
// along (+1) at the passage's mesh point j: C = I - N M^+ Pi P from the
// Jacobian 1e-3 of the interval from t_j on that side (periodic.h), its
// rates into *rates and its left null vector into *eta. False with *why.
bool Collapse(const VectorField& vf, const PeriodicOrbit& orbit, const MatrixXd& P, int j,
              double side, double speed, MatrixXd* c, VectorXcd* rates, VectorXd* eta,
              std::string* why) {
  const int n = vf.dim(), rows = static_cast<int>(P.rows());
  const double h = side < 0.0 ? orbit.mesh[j] - orbit.mesh[j - 1] : orbit.mesh[j + 1] - orbit.mesh[j];
  const char* where = side < 0.0 ? "arrival" : "departure";
  std::ostringstream m;
  m.precision(3);
  // N = |z| J P^+ on the ray: the part of J that grows as 1 / |z| (J of
  // degree -1 in z there).
  const VectorXd x = orbit.Evaluate(orbit.mesh[j] + side * 1e-3 * h);
  VectorXd f(n);
  MatrixXd jx(n, n);
  if (vf.Jacobian(x, orbit.params, &f, &jx) != EvalStatus::kOk) {
    *why = std::string("the field is undefined on the ") + where;
    return false;
  }
  const VectorXd z = P * x;
  const double nz = z.norm();
  // One row: no direction transverse to the ray, nothing to collapse (a
  // switching surface z = 0 whose field depends on the sign of z).
  if (rows == 1 && nz > 0.0) {
    *c = MatrixXd::Identity(n, n);
    rates->resize(0);
    *eta = VectorXd::Constant(1, 1.0);
    return true;
  }
  Eigen::JacobiSVD<MatrixXd> svp(P);
  if (rows > n || !(nz > 0.0) || svp.rank() < rows) {
    *why = "the standstill's map is not of full row rank";
    return false;
  }
  const MatrixXd N = nz * jx * P.transpose() * (P * P.transpose()).inverse();
  const MatrixXd M = P * N;
  const VectorXd d = z / nz;
  Eigen::JacobiSVD<MatrixXd> sv(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const VectorXd s = sv.singularValues();
  // M d = 0: the field along the ray does not turn it.
  if (!(s[0] > 0.0)) {
    *why = std::string("the field's Jacobian has no part of order 1 / |z| on the ") + where;
    return false;
  }
  if (!((M * d).norm() <= 1e-2 * s[0]) || !(s[rows - 1] <= 1e-2 * s[0])) {
    m << "the field turns the " << where << " direction (|M d| = " << (M * d).norm() / s[0]
      << " |M|): not a passage along a ray";
    *why = m.str();
    return false;
  }
  // M's other eigenvalues relative to the speed along the ray: the rates at
  // which the transverse directions collapse (on the car's front wheel at
  // T = 78.26 s, -2080 and -54 on both sides).
  Eigen::EigenSolver<MatrixXd> es(M, false);
  const VectorXcd ev = es.eigenvalues();
  int zero = 0;
  for (int i = 1; i < rows; ++i)
    if (std::abs(ev[i]) < std::abs(ev[zero])) zero = i;
  rates->resize(rows - 1);
  bool collapses = true;
  for (int i = 0, k = 0; i < rows; ++i)
    if (i != zero) {
      (*rates)[k] = ev[i] / speed;
      collapses = collapses && (*rates)[k].real() < 0.0;
      ++k;
    }
  if (!collapses) {
    m << "a direction transverse to the " << where << " is repelled (rates";
    for (int i = 0; i < rows - 1; ++i) m << " " << (*rates)[i].real();
    m << " of its speed): no transfer across it";
    *why = m.str();
    return false;
  }
  *eta = sv.matrixU().col(rows - 1);
  MatrixXd mplus = MatrixXd::Zero(rows, rows);
  for (int i = 0; i < rows - 1; ++i)
    mplus += sv.matrixV().col(i) * sv.matrixU().col(i).transpose() / s[i];
  const MatrixXd pi = MatrixXd::Identity(rows, rows) - d * eta->transpose() / eta->dot(d);
  *c = MatrixXd::Identity(n, n) - N * mplus * pi * P;
  return true;
}

// The transfer across the passage ps (its mesh point j, P the standstill's
// map, f-+ the field's limits either side), into ps (periodic.h).
void Transfer(const VectorField& vf, const PeriodicOrbit& orbit, const MatrixXd& P,
              const VectorXd& fm, const VectorXd& fp, StandstillPassage* ps) {
  const int n = vf.dim(), rows = static_cast<int>(P.rows());
  const int j = ps->mesh_point;
  MatrixXd before, after;
  VectorXcd rates_after;
  VectorXd eta, eta_after;
  if (!Collapse(vf, orbit, P, j, -1.0, ps->speed_before, &before, &ps->rates, &eta, &ps->message) ||
      !Collapse(vf, orbit, P, j, 1.0, ps->speed_after, &after, &rates_after, &eta_after,
                &ps->message))
    return;
  const VectorXd nn = P.transpose() * eta;
  const double nf = nn.dot(fm);
  if (!(std::abs(nf) > 1e-12 * nn.norm() * fm.norm())) {
    ps->message = "the arrival is tangent to the time shift's direction: no transfer across it";
    return;
  }
  const MatrixXd jump = MatrixXd::Identity(n, n) + (fp - fm) * nn.transpose() / nf;
  ps->transfer = after * jump * before;
  if (!ps->transfer.allFinite()) {
    ps->transfer.resize(0, 0);
    ps->message = "the transfer is not finite";
    return;
  }
  ps->collapses = true;
  std::ostringstream m;
  m.precision(3);
  m << "through the standstill at tau = " << ps->tau << " (|z| = " << ps->distance
    << ", collapse rates";
  for (int i = 0; i < rows - 1; ++i) m << " " << ps->rates[i].real();
  m << " before, ";
  for (int i = 0; i < rows - 1; ++i) m << (i ? " " : "") << rates_after[i].real();
  m << " after, |S f- - f+| / |f+| = " << (ps->transfer * fm - fp).norm() / fp.norm() << ")";
  ps->message = m.str();
}

}  // namespace

std::vector<StandstillPassage> StandstillPassages(const VectorField& vf, const PeriodicOrbit& orbit) {
  std::vector<StandstillPassage> out;
  const int n = vf.dim(), nt = orbit.ntst(), m = orbit.ncol;
  if (nt < 3 || orbit.profile.rows() != n) return out;
  const std::vector<MatrixXd> maps = vf.Standstills(orbit.params);
  // Whether the orbit passes through P x = 0 at mesh point j (into *ps:
  // distance and speeds; *fm, *fp the field half an interval either side).
  const auto passes = [&](const MatrixXd& P, int j, StandstillPassage* ps, VectorXd* fm,
                          VectorXd* fp) {
    const double z = (P * orbit.profile.col(j * m)).norm();
    const double hl = orbit.mesh[j] - orbit.mesh[j - 1], hr = orbit.mesh[j + 1] - orbit.mesh[j];
    const VectorXd xl = orbit.Evaluate(orbit.mesh[j] - 0.5 * hl);
    const VectorXd xr = orbit.Evaluate(orbit.mesh[j] + 0.5 * hr);
    const double zl = (P * xl).norm(), zr = (P * xr).norm();
    // (Not where z vanishes either side too: it does not pass through z = 0
    // there, it stays on it.)
    if (!(std::min(zl, zr) > 0.0) || !(z <= kAtStandstill * std::min(zl, zr))) return false;
    fm->resize(n);
    fp->resize(n);
    if (vf.F(xl, orbit.params, fm) != EvalStatus::kOk ||
        vf.F(xr, orbit.params, fp) != EvalStatus::kOk)
      return false;
    const double al = (P * *fm).norm(), ar = (P * *fp).norm();
    const double tl = 0.5 * hl * orbit.period, tr = 0.5 * hr * orbit.period;
    if (!(std::abs(zl - al * tl) <= kLinear * zl && std::abs(zr - ar * tr) <= kLinear * zr))
      return false;
    ps->mesh_point = j;
    ps->tau = orbit.mesh[j];
    ps->distance = z;
    ps->speed_before = al;
    ps->speed_after = ar;
    return true;
  };
  for (int j = 1; j < nt; ++j) {
    std::vector<int> ks;
    StandstillPassage ps;
    VectorXd fm, fp;
    for (int k = 0; k < static_cast<int>(maps.size()); ++k)
      if (maps[k].cols() == n && maps[k].rows() >= 1 && passes(maps[k], j, &ps, &fm, &fp))
        ks.push_back(k);
    if (ks.empty()) continue;
    if (ks.size() == 1) {
      ps.standstill = ks[0];
      Transfer(vf, orbit, maps[ks[0]], fm, fp, &ps);
      out.push_back(std::move(ps));
      continue;
    }
    // Several standstills passed at one mesh point (the car's full stop,
    // where both wheels' velocities vanish with the state): the field there
    // depends on the direction of all of them together, z = Q x with Q an
    // orthonormal basis of their maps' rows (Q = I at the full stop).
    MatrixXd stacked(0, n);
    for (int k : ks) {
      stacked.conservativeResize(stacked.rows() + maps[k].rows(), n);
      stacked.bottomRows(maps[k].rows()) = maps[k];
    }
    Eigen::JacobiSVD<MatrixXd> sv(stacked, Eigen::ComputeFullV);
    const int rank = static_cast<int>(sv.rank());
    const MatrixXd q = sv.matrixV().leftCols(rank).transpose();
    StandstillPassage all;
    if (!passes(q, j, &all, &fm, &fp)) continue;
    all.standstill = -1;
    Transfer(vf, orbit, q, fm, fp, &all);
    out.push_back(std::move(all));
  }
  return out;
}

PeriodicOrbit GradedAtStandstills(const PeriodicOrbit& orbit,
                                  const std::vector<StandstillPassage>& passages, int levels) {
  if (levels < 0 || levels > 30) throw std::invalid_argument("levels must be in [0, 30]");
  const int nt = orbit.ntst();
  std::vector<double> mesh(orbit.mesh.data(), orbit.mesh.data() + orbit.mesh.size());
  std::vector<int> done;
  for (const StandstillPassage& ps : passages) {
    const int j = ps.mesh_point;
    if (j < 1 || j >= nt || std::find(done.begin(), done.end(), j) != done.end()) continue;
    done.push_back(j);
    const double ts = orbit.mesh[j], hl = ts - orbit.mesh[j - 1], hr = orbit.mesh[j + 1] - ts;
    for (int i = 1; i <= levels; ++i) {
      mesh.push_back(ts - std::ldexp(hl, -i));
      mesh.push_back(ts + std::ldexp(hr, -i));
    }
  }
  std::sort(mesh.begin(), mesh.end());
  return OrbitOnMesh(orbit, Eigen::Map<const VectorXd>(mesh.data(), static_cast<Eigen::Index>(mesh.size())));
}

}  // namespace vbif
