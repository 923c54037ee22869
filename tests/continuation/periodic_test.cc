// Periodic orbits by collocation, Floquet multipliers and their test
// functions, on problems with exact or independently computed answers.
//
// Reference values:
//  - Planar normal form x' = mu x - w y + (a x - c y) r^2, y' = w x + mu y +
//    (c x + a y) r^2 (polar: r' = mu r + a r^3, theta' = w + c r^2), a < 0:
//    the orbit is the circle r^2 = -mu/a with T = 2 pi / (w - c mu / a);
//    its multipliers are 1 and exp(T d/dr(mu r + a r^3)) = exp(-2 mu T), and
//    tr J = 2 mu + 4 a r^2 = -2 mu on it (Liouville: the product of the
//    multipliers is exp(int_0^T tr J dt) = exp(-2 mu T)).
//  - Quintic normal form r' = r (mu + r^2 - r^4): orbits at mu = r^4 - r^2,
//    a fold of cycles at r^2 = 1/2, mu = -1/4.
//  - Two uncoupled oscillators (r1' = r1 (mu - r1^2), r2' = r2 (mu - 0.1 - r2^2)
//    with frequencies 1 and sqrt 2): the orbit r1^2 = mu, r2 = 0 has the pair
//    exp((mu - 0.1 +- i sqrt 2) T): a Neimark-Sacker point at mu = 0.1.
//  - Lorenz (sigma = 10, b = 8/3): subcritical Hopf at r = 470/19 with
//    omega^2 = 1760/19 (see hopf_test.cc), so the orbits born there are
//    unstable and start with T = 2 pi / omega.
//  - Rossler x' = -y - z, y' = x + a y, z' = b + z (x - c), a = b = 0.2: the
//    first period doubling of the period-1 orbit near c = 2.83 (the value
//    quoted for this cascade, e.g. in the numerical studies of the Rossler
//    cascade c = 2.83, 3.84, 4.14, ...); checked independently here by CVODE
//    variational integration at the located orbit (a multiplier at -1).
#include "vbif/continuation/periodic.h"
#include "vbif/continuation/periodic_export.h"

#include <gtest/gtest.h>

#include <Eigen/QR>
#include <algorithm>

#include <cmath>
#include <complex>
#include <functional>
#include <memory>
#include <numbers>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "vbif/core/cvode.h"
#include "vbif/core/eigen_instances.h"
#include "vbif/core/model.h"
#include "vbif/core/vector_field.h"
#include "reference_models.h"

namespace vbif {
namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;
constexpr double kPi = std::numbers::pi;

// Planar normal form with a switching function h = x - 0.5.
struct HopfNormalForm {
  static constexpr int kDim = 2, kNumParams = 1, kNumSwitching = 1;
  double w = 1.3, a = -1.0, c = 0.5;
  std::vector<VariableInfo> States() const { return {{"x", "1", ""}, {"y", "1", ""}}; }
  std::vector<VariableInfo> Params() const { return {{"mu", "1", ""}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {{"x_minus_half", "1", ""}}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, 2>& x, const Vec<T, 1>& p, Vec<T, 2>* dx) const {
    const T r2 = x[0] * x[0] + x[1] * x[1];
    (*dx)[0] = p[0] * x[0] - w * x[1] + (a * x[0] - c * x[1]) * r2;
    (*dx)[1] = w * x[0] + p[0] * x[1] + (c * x[0] + a * x[1]) * r2;
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, 2>& x, const Vec<T, 1>&, Vec<T, 1>* h) const {
    (*h)[0] = x[0] - 0.5;
  }
};

// The planar normal form (a = -1, no switching) driving an unstable third
// direction z' = lam z + (r^2 - mu): the circle r^2 = mu, z = 0 is the orbit
// (any error in r^2 grows along z like exp(lam t)); the Jacobian is block
// triangular, so the multipliers are 1, exp(-2 mu T) and exp(lam T).
struct UnstableNormalForm {
  static constexpr int kDim = 3, kNumParams = 1, kNumSwitching = 0;
  double w = 1.3, c = 0.5, lam = 4.0;
  std::vector<VariableInfo> States() const { return {{"x", "1", ""}, {"y", "1", ""}, {"z", "1", ""}}; }
  std::vector<VariableInfo> Params() const { return {{"mu", "1", ""}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, 3>& x, const Vec<T, 1>& p, Vec<T, 3>* dx) const {
    const T r2 = x[0] * x[0] + x[1] * x[1];
    (*dx)[0] = p[0] * x[0] - w * x[1] + (-x[0] - c * x[1]) * r2;
    (*dx)[1] = w * x[0] + p[0] * x[1] + (c * x[0] - x[1]) * r2;
    (*dx)[2] = lam * x[2] + (r2 - p[0]);
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, 3>&, const Vec<T, 1>&, Vec<T, 0>*) const {}
};

// A mode (a, b) = R(theta / 2) (xi, eta) that turns half a turn per turn
// of the orbit (theta the orbit's angle, cos and sin of it given, theta' =
// 2 half), with xi' = l1 xi, eta' = l2 eta: R(theta/2) diag(l1, l2)
// R(-theta/2) needs cos theta and sin theta only. Over a period (a, b) is
// mapped by -R diag(exp int l1, exp int l2) R^-1: multipliers -exp(int l1)
// and -exp(int l2).
template <class T>
void TwistedMode(const T& a, const T& b, const T& ct, const T& st, const T& half, const T& l1,
                 const T& l2, T* da, T* db) {
  const T m = 0.5 * (l1 + l2), d = 0.5 * (l1 - l2);
  *da = -half * b + (m + d * ct) * a + d * st * b;
  *db = half * a + d * st * a + (m - d * ct) * b;
}

// The planar normal form (a = -1: r^2 = mu, theta' = w + c mu, T = 2 pi /
// (w + c mu)) driving, along the orbit x, y, z = a = b = 0, two stiff modes
// whose rates swing with x (+-kappa sqrt(mu), one sign on each half of the
// orbit) and average to mu - mu0 and mu - mu1 (the integral of x over a
// period is 0):
//   z' = (kappa x + mu - mu0) z: the multiplier exp((mu - mu0) T), through +1
//     at mu0;
//   (a, b) a TwistedMode with l1 = kappa x + mu - mu1, l2 = -1: the
//     multipliers -exp((mu - mu1) T) (through -1 at mu1) and -exp(-T).
// The multipliers cross the circle at mu0 and mu1 exactly, whatever kappa;
// a coarse mesh (h kappa sqrt(mu) T ~ 10) places the crossings elsewhere.
struct StiffCrossingNormalForm {
  static constexpr int kDim = 5, kNumParams = 1, kNumSwitching = 0;
  double w = 1.3, c = 0.5, kappa = 40.0, mu0 = 0.3, mu1 = 0.5;
  std::vector<VariableInfo> States() const {
    return {{"x", "1", ""}, {"y", "1", ""}, {"z", "1", ""}, {"a", "1", ""}, {"b", "1", ""}};
  }
  std::vector<VariableInfo> Params() const { return {{"mu", "1", ""}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, 5>& x, const Vec<T, 1>& p, Vec<T, 5>* dx) const {
    using std::sqrt;
    const T r2 = x[0] * x[0] + x[1] * x[1], r = sqrt(r2);
    (*dx)[0] = p[0] * x[0] - w * x[1] + (-x[0] - c * x[1]) * r2;
    (*dx)[1] = w * x[0] + p[0] * x[1] + (c * x[0] - x[1]) * r2;
    (*dx)[2] = (kappa * x[0] + p[0] - mu0) * x[2];
    TwistedMode(x[3], x[4], T(x[0] / r), T(x[1] / r), T(0.5 * (w + c * r2)),
                T(kappa * x[0] + p[0] - mu1), T(-1.0), &(*dx)[3], &(*dx)[4]);
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, 5>&, const Vec<T, 1>&, Vec<T, 0>*) const {}
};

// r' = r (mu + r^2 - r^4), theta' = 1 + 0.2 r^2.
struct QuinticNormalForm {
  static constexpr int kDim = 2, kNumParams = 1, kNumSwitching = 0;
  std::vector<VariableInfo> States() const { return {{"x", "1", ""}, {"y", "1", ""}}; }
  std::vector<VariableInfo> Params() const { return {{"mu", "1", ""}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, 2>& x, const Vec<T, 1>& p, Vec<T, 2>* dx) const {
    const T r2 = x[0] * x[0] + x[1] * x[1];
    const T g = p[0] + r2 - r2 * r2, om = 1.0 + 0.2 * r2;
    (*dx)[0] = g * x[0] - om * x[1];
    (*dx)[1] = om * x[0] + g * x[1];
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, 2>&, const Vec<T, 1>&, Vec<T, 0>*) const {}
};

// The quintic normal form driving a TwistedMode with l1 = r^2 - r1^2, l2 =
// -1: its multipliers are -exp((r^2 - r1^2) T) and -exp(-T). Along the branch from the outer orbit r^2 is
// monotone through the fold at r^2 = 1/2; with r1^2 = 1/2 - 1e-4 the mode
// crosses -1 (unstable -> stable) 1e-4 in r^2 after the fold's multiplier
// crossed +1 (stable -> unstable): n_unstable 1, 2, 1.
struct QuinticWithTwistedMode {
  static constexpr int kDim = 4, kNumParams = 1, kNumSwitching = 0;
  double r1sq = 0.5 - 1e-4;
  std::vector<VariableInfo> States() const {
    return {{"x", "1", ""}, {"y", "1", ""}, {"a", "1", ""}, {"b", "1", ""}};
  }
  std::vector<VariableInfo> Params() const { return {{"mu", "1", ""}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, 4>& x, const Vec<T, 1>& p, Vec<T, 4>* dx) const {
    using std::sqrt;
    const T r2 = x[0] * x[0] + x[1] * x[1], r = sqrt(r2);
    const T g = p[0] + r2 - r2 * r2, om = 1.0 + 0.2 * r2;
    (*dx)[0] = g * x[0] - om * x[1];
    (*dx)[1] = om * x[0] + g * x[1];
    TwistedMode(x[2], x[3], T(x[0] / r), T(x[1] / r), T(0.5 * om), T(r2 - r1sq), T(-1.0),
                &(*dx)[2], &(*dx)[3]);
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, 4>&, const Vec<T, 1>&, Vec<T, 0>*) const {}
};

// r' = r (1 - r^2), theta' = w0 + c theta with theta = atan2(y, x) in
// (-pi, pi]: on the orbit r = 1 the angular speed jumps from w0 + c pi to
// w0 - c pi where it crosses the negative x axis (the switching function
// y, which it also crosses at theta = 0, where the field is continuous).
// T = ln((w0 + c pi) / (w0 - c pi)) / c; the radial multiplier exp(-2 T).
struct SawtoothOscillator {
  static constexpr int kDim = 2, kNumParams = 1, kNumSwitching = 1;
  double w0 = 1.0, c = 0.1;
  std::vector<VariableInfo> States() const { return {{"x", "1", ""}, {"y", "1", ""}}; }
  std::vector<VariableInfo> Params() const { return {{"mu", "1", ""}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {{"y", "1", ""}}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, 2>& x, const Vec<T, 1>&, Vec<T, 2>* dx) const {
    using std::atan2;
    const T rad = 1.0 - (x[0] * x[0] + x[1] * x[1]);
    const T om = w0 + c * atan2(x[1], x[0]);
    (*dx)[0] = rad * x[0] - om * x[1];
    (*dx)[1] = rad * x[1] + om * x[0];
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, 2>& x, const Vec<T, 1>&, Vec<T, 1>* h) const {
    (*h)[0] = x[1];
  }
};

// SawtoothOscillator's field, states and parameters, for the models below
// that give it other switching functions.
struct SawtoothField {
  static constexpr int kDim = 2, kNumParams = 1;
  SawtoothOscillator base;
  std::vector<VariableInfo> States() const { return base.States(); }
  std::vector<VariableInfo> Params() const { return base.Params(); }
  template <class T>
  EvalStatus Rhs(const Vec<T, 2>& x, const Vec<T, 1>& p, Vec<T, 2>* dx) const {
    return base.Rhs(x, p, dx);
  }
};

// SawtoothOscillator with two more switching functions that meet its
// jump: 2y, whose surface is y = 0 again, and 1e-24 - y^2, which vanishes
// where y does without changing sign there (on the exact orbit it is
// positive only at the mesh points where y = 0, negative at every other
// node: it changes sign in both intervals next to each of them, at one
// time). The field and its orbits are SawtoothOscillator's.
struct SawtoothWithCoincidentSurfaces : SawtoothField {
  static constexpr int kNumSwitching = 3;
  std::vector<VariableInfo> SwitchingNames() const {
    return {{"y", "1", ""}, {"2y", "1", ""}, {"touch", "1", ""}};
  }
  template <class T>
  void Switching(const Vec<T, 2>& x, const Vec<T, 1>&, Vec<T, 3>* h) const {
    (*h)[0] = x[1];
    (*h)[1] = 2.0 * x[1];
    (*h)[2] = 1e-24 - x[1] * x[1];
  }
};

// SawtoothOscillator with a second surface next to its jump: y + eps = 0,
// which the orbit crosses eps / |y'| after the jump (and before y = 0 at
// theta = 0, where the field is smooth). The field and its orbits are
// SawtoothOscillator's.
struct SawtoothWithANearbySurface : SawtoothField {
  static constexpr int kNumSwitching = 2;
  double eps = 1e-8;
  std::vector<VariableInfo> SwitchingNames() const { return {{"y", "1", ""}, {"y+eps", "1", ""}}; }
  template <class T>
  void Switching(const Vec<T, 2>& x, const Vec<T, 1>&, Vec<T, 2>* h) const {
    (*h)[0] = x[1];
    (*h)[1] = x[1] + eps;
  }
};

// SawtoothOscillator's exact orbit (r = 1) on `half` equal intervals either
// side of its jump, mesh points at its two crossings of y = 0: theta from 0
// to pi over t1, then from -pi back to 0.
PeriodicOrbit SawtoothOrbit(const SawtoothOscillator& so, int half, CollocationPoints points) {
  const double w0 = so.w0, c = so.c, pi = std::numbers::pi;
  const double t1 = std::log((pi + w0 / c) / (w0 / c)) / c;
  const double period = std::log((w0 + c * pi) / (w0 - c * pi)) / c;
  PeriodicOrbit o;
  o.ncol = 4;
  o.points = points;
  o.mesh.resize(2 * half + 1);
  for (int j = 0; j <= half; ++j) {
    o.mesh[j] = (t1 / period) * j / half;
    o.mesh[half + j] = t1 / period + (1.0 - t1 / period) * j / half;
  }
  o.period = period;
  o.params = Eigen::VectorXd::Zero(1);
  o.profile.resize(2, 2 * half * o.ncol + 1);
  for (int k = 0; k < o.profile.cols(); ++k) {
    const double t = o.NodeTime(k) * period;
    const double th = t <= t1 ? (w0 / c) * (std::exp(c * t) - 1.0)
                              : (-pi + w0 / c) * std::exp(c * (t - t1)) - w0 / c;
    o.profile.col(k) << std::cos(th), std::sin(th);
  }
  return o;
}

// Two uncoupled oscillators; the second one's growth rate is mu - 0.1.
struct TwoOscillators {
  static constexpr int kDim = 4, kNumParams = 1, kNumSwitching = 0;
  std::vector<VariableInfo> States() const {
    return {{"x1", "1", ""}, {"y1", "1", ""}, {"x2", "1", ""}, {"y2", "1", ""}};
  }
  std::vector<VariableInfo> Params() const { return {{"mu", "1", ""}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, 4>& x, const Vec<T, 1>& p, Vec<T, 4>* dx) const {
    const T r1 = x[0] * x[0] + x[1] * x[1], r2 = x[2] * x[2] + x[3] * x[3];
    const double w2 = std::numbers::sqrt2;
    (*dx)[0] = (p[0] - r1) * x[0] - x[1];
    (*dx)[1] = x[0] + (p[0] - r1) * x[1];
    (*dx)[2] = (p[0] - 0.1 - r2) * x[2] - w2 * x[3];
    (*dx)[3] = w2 * x[2] + (p[0] - 0.1 - r2) * x[3];
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, 4>&, const Vec<T, 1>&, Vec<T, 0>*) const {}
};

// With `bubble`, its third parameter is mu and c = 2 + 4 mu (1 - mu): as mu
// goes from 0 to 1, c rises to 3 and falls back, so the orbits at mu and
// 1 - mu are the same and the first period doubling (c ~ 2.83) is crossed
// twice, at mu1 and mu2 = 1 - mu1: a period-doubling bubble by
// construction, whose doubled branch must leave one and come back at the
// other.
struct Rossler {
  static constexpr int kDim = 3, kNumParams = 3, kNumSwitching = 0;
  bool bubble = false;
  std::vector<VariableInfo> States() const { return {{"x", "1", ""}, {"y", "1", ""}, {"z", "1", ""}}; }
  std::vector<VariableInfo> Params() const {
    return {{"a", "1", ""}, {"b", "1", ""}, {bubble ? "mu" : "c", "1", ""}};
  }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, 3>& x, const Vec<T, 3>& p, Vec<T, 3>* dx) const {
    const T c = bubble ? T(2.0 + 4.0 * p[2] * (1.0 - p[2])) : p[2];
    (*dx)[0] = -x[1] - x[2];
    (*dx)[1] = x[0] + p[0] * x[1];
    (*dx)[2] = p[1] + x[2] * (x[0] - c);
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, 3>&, const Vec<T, 3>&, Vec<T, 0>*) const {}
};

// The stable orbit of a field at params by simulation: settle over t_settle,
// period between two upward crossings of x_0 = 0, nodes sampled by CVODE.
PeriodicOrbit SimulatedOrbit(const VectorField& vf, const VectorXd& params, const VectorXd& x0,
                             double t_settle, int ntst, int ncol) {
  OdeProblem prob;
  prob.rhs = [&vf, params](double, const VectorXd& x, VectorXd* dx) { return vf.F(x, params, dx); };
  const CvodeResult settle = IntegrateOde(prob, 0.0, x0, t_settle);
  EXPECT_TRUE(settle.ok()) << settle.message;
  prob.num_roots = 1;
  prob.roots = [](double, const VectorXd& x, VectorXd* g) { (*g)[0] = x[0]; };
  CvodeOptions co;
  co.rtol = 1e-12;
  co.atol = 1e-12;
  co.stop_at_root = false;
  const CvodeResult cross = IntegrateOde(prob, 0.0, settle.x, 40.0, {}, co);
  std::vector<OdeRootEvent> up;
  for (const auto& e : cross.roots)
    if (e.direction > 0) up.push_back(e);
  PeriodicOrbit o;
  if (up.size() < 2) {
    ADD_FAILURE() << "no two upward crossings";
    return o;
  }
  o.mesh = UniformMesh(ntst);
  o.ncol = ncol;
  o.period = up[1].t - up[0].t;
  o.params = params;
  const int nodes = ntst * ncol + 1;
  std::vector<double> times;
  for (int k = 0; k < nodes; ++k) times.push_back(up[0].t + o.period * o.NodeTime(k));
  prob.num_roots = 0;
  co.stop_at_root = true;
  const CvodeResult r = IntegrateOde(prob, up[0].t, up[0].x, up[0].t + o.period, times, co);
  EXPECT_TRUE(r.ok()) << r.message;
  o.profile.resize(vf.dim(), nodes);
  for (int k = 0; k < nodes; ++k) o.profile.col(k) = r.outputs[k];
  return o;
}

// int_0^T tr J_x(u(t)) dt by the collocation quadrature (Gauss points).
double TraceIntegral(const VectorField& vf, const PeriodicOrbit& o) {
  const CollocationBasis b = CollocationBasis::Make(o.ncol);
  double s = 0.0;
  VectorXd f;
  MatrixXd jx;
  for (int j = 0; j < o.ntst(); ++j) {
    const double h = o.mesh[j + 1] - o.mesh[j];
    for (int k = 0; k < o.ncol; ++k) {
      const VectorXd x = o.Evaluate(o.mesh[j] + h * b.points[k]);
      vf.Jacobian(x, o.params, &f, &jx);
      s += h * b.weights[k] * jx.trace();
    }
  }
  return o.period * s;
}

const OrbitSpecialPoint* FindSpecial(const PeriodicResult& r, PointType type) {
  for (const auto& sp : r.branch.special_points)
    if (sp.type == type) return &sp;
  return nullptr;
}

TEST(CollocationBasis, GaussLegendreAndLagrangeIdentities) {
  for (int m = 1; m <= 7; ++m) {
    const CollocationBasis b = CollocationBasis::Make(m);
    // Gauss-Legendre with m points integrates z^k exactly for k <= 2m - 1.
    for (int k = 0; k <= 2 * m - 1; ++k) {
      double q = 0.0;
      for (int i = 0; i < m; ++i) q += b.weights[i] * std::pow(b.points[i], k);
      EXPECT_NEAR(q, 1.0 / (k + 1), 1e-14) << "m = " << m << ", k = " << k;
    }
    // Partition of unity and its derivative.
    for (int i = 0; i < m; ++i) {
      EXPECT_NEAR(b.l.row(i).sum(), 1.0, 1e-13);
      EXPECT_NEAR(b.d.row(i).sum(), 0.0, 1e-11);
    }
  }
  EXPECT_THROW(CollocationBasis::Make(0), std::invalid_argument);
  EXPECT_THROW(CollocationBasis::Make(8), std::invalid_argument);
}

// The stability function R(z) of one interval's collocation on y' = lambda y
// (z = h lambda): the degree-m polynomial with p(0) = 1 and p' = z p at the
// collocation points, from the basis tables the collocation system uses
// (node values u_i at i / m, u_0 = 1); R(z) = p(1) = u_m.
double StabilityFunction(const CollocationBasis& b, double z) {
  const int m = b.ncol;
  MatrixXd a(m, m);
  VectorXd rhs(m);
  for (int k = 0; k < m; ++k) {
    for (int i = 1; i <= m; ++i) a(k, i - 1) = b.d(k, i) - z * b.l(k, i);
    rhs[k] = -(b.d(k, 0) - z * b.l(k, 0));
  }
  return a.fullPivLu().solve(rhs)[m - 1];
}

TEST(CollocationBasis, RadauIIAPointsWeightsAndStiffDecay) {
  // Closed forms (Hairer & Wanner II, Table IV.5.5): m = 2: c = (1/3, 1),
  // b = (3/4, 1/4); m = 3: c = ((4 -+ sqrt 6) / 10, 1), b = ((16 -+ sqrt 6) / 36, 1/9).
  const CollocationBasis r2 = CollocationBasis::Make(2, CollocationPoints::kRadau);
  EXPECT_NEAR(r2.points[0], 1.0 / 3.0, 1e-15);
  EXPECT_EQ(r2.points[1], 1.0);
  EXPECT_NEAR(r2.weights[0], 0.75, 1e-15);
  EXPECT_NEAR(r2.weights[1], 0.25, 1e-15);
  const CollocationBasis r3 = CollocationBasis::Make(3, CollocationPoints::kRadau);
  const double s6 = std::sqrt(6.0);
  EXPECT_NEAR(r3.points[0], (4.0 - s6) / 10.0, 1e-15);
  EXPECT_NEAR(r3.points[1], (4.0 + s6) / 10.0, 1e-15);
  EXPECT_NEAR(r3.weights[0], (16.0 - s6) / 36.0, 1e-15);
  EXPECT_NEAR(r3.weights[1], (16.0 + s6) / 36.0, 1e-15);
  EXPECT_NEAR(r3.weights[2], 1.0 / 9.0, 1e-15);
  for (int m = 1; m <= 7; ++m) {
    const CollocationBasis g = CollocationBasis::Make(m);
    const CollocationBasis b = CollocationBasis::Make(m, CollocationPoints::kRadau);
    EXPECT_EQ(b.kind, CollocationPoints::kRadau);
    EXPECT_EQ(b.points[m - 1], 1.0);
    // Radau quadrature with m points is exact for degree <= 2m - 2, not
    // 2m - 1 (its error there falls with m, to 2.4e-8 at m = 7: far above
    // rounding).
    for (int k = 0; k <= 2 * m - 1; ++k) {
      double q = 0.0;
      for (int i = 0; i < m; ++i) q += b.weights[i] * std::pow(b.points[i], k);
      if (k <= 2 * m - 2) EXPECT_NEAR(q, 1.0 / (k + 1), 1e-14) << "m = " << m << ", k = " << k;
      else EXPECT_GT(std::abs(q - 1.0 / (k + 1)), 1e-10) << "m = " << m;
    }
    for (int i = 0; i < m; ++i) {
      EXPECT_NEAR(b.l.row(i).sum(), 1.0, 1e-13);
      EXPECT_NEAR(b.d.row(i).sum(), 0.0, 1e-11);
    }
    // Both approximate exp(z) to order 2m (Gauss) and 2m - 1 (Radau): at
    // z = -0.1 the error is below 0.1^(2m-1) / (2m-1)! (the leading terms'
    // constants are smaller), plus 1e-14 for the rounding of the m x m solve.
    double fact = 1.0;
    for (int k = 2; k <= 2 * m - 1; ++k) fact *= k;
    const double bound = std::pow(0.1, 2 * m - 1) / fact + 1e-14;
    EXPECT_NEAR(StabilityFunction(g, -0.1), std::exp(-0.1), bound) << "m = " << m;
    EXPECT_NEAR(StabilityFunction(b, -0.1), std::exp(-0.1), bound) << "m = " << m;
    // A stiff decaying component (h lambda = -1e10): Gauss keeps it,
    // R = (-1)^m (1 + O(1/z)) (A- but not L-stable; the O(1/z) term is
    // 1.1e-6 at z = -1e8 for m = 7, so ~1e-8 here); Radau IIA damps it,
    // R = O(1/z) (L-stable).
    EXPECT_NEAR(StabilityFunction(g, -1e10), m % 2 ? -1.0 : 1.0, 1e-6) << "m = " << m;
    EXPECT_LT(std::abs(StabilityFunction(b, -1e10)), 1e-8) << "m = " << m;
  }
}

// Orbits of the normal forms from their Hopf point at mu = 0 up to mu = 0.2.
// The Hopf point of a normal form with its equilibrium at the origin (mu = 0
// there; located from mu = 0.05).
HopfResult NormalFormHopf(const VectorField& vf, const VectorXd& x0) {
  return LocateHopf(vf, x0, VectorXd::Constant(1, 0.05), 0);
}

PeriodicOptions NormalFormOptions() {
  PeriodicOptions o;
  o.param_index = 0;
  o.ntst = 40;
  o.ds = 0.01;
  o.ds_max = 0.05;
  o.p_max = 0.2;
  return o;
}

// The last orbit of the branch from the Hopf point at the origin of a
// normal form of dimension n, continued to mu = 0.2 (NormalFormOptions).
void LastNormalFormOrbit(const VectorField& vf, int n, PeriodicOrbit* orbit) {
  const HopfResult h = NormalFormHopf(vf, VectorXd::Zero(n));
  ASSERT_EQ(h.status, HopfStatus::kConverged) << h.message;
  const PeriodicResult r = ContinueOrbitsFromHopf(vf, h, NormalFormOptions());
  ASSERT_EQ(r.status, ContinuationStatus::kReachedPMax) << r.message;
  *orbit = r.branch.points.back().orbit;
}

void CheckHopfNormalFormBranch(bool chord) {
  const HopfNormalForm nf;
  const VectorField vf = MakeVectorField(nf);
  const HopfResult h = NormalFormHopf(vf, Eigen::Vector2d(0.0, 0.0));
  ASSERT_EQ(h.status, HopfStatus::kConverged) << h.message;
  PeriodicOptions o = NormalFormOptions();
  o.detect_nonsmooth = false;
  o.chord = chord;
  const PeriodicResult r = ContinueOrbitsFromHopf(vf, h, o);
  ASSERT_EQ(r.status, ContinuationStatus::kReachedPMax) << r.message;
  ASSERT_GE(r.branch.points.size(), 5u);
  EXPECT_NEAR(r.branch.points.back().param, 0.2, 1e-12);
  for (const OrbitPoint& p : r.branch.points) {
    const double mu = p.param, t_exact = 2.0 * kPi / (nf.w - nf.c * mu / nf.a);
    // The exact orbit is a circle: the degree-4 interpolant of sin and cos on
    // ntst = 40 intervals has error ~ (2 pi h)^5 / 5! / 16 ~ 1e-7 between
    // nodes, but the collocation solution at the nodes is superconvergent
    // (O(h^{2 ncol}) at mesh points, O(h^{ncol+2}) at interior nodes; here
    // ~1e-11 or below), so 1e-8 is a strict check of the discretisation.
    EXPECT_NEAR(p.period, t_exact, 1e-8 * t_exact) << "mu = " << mu;
    double worst = 0.0;
    for (int k = 0; k < p.orbit.num_nodes(); ++k)
      worst = std::max(worst, std::abs(p.orbit.profile.col(k).norm() - std::sqrt(-mu / nf.a)));
    EXPECT_LT(worst, 1e-8) << "mu = " << mu;
    EXPECT_NEAR(p.amplitude, std::sqrt(-mu / nf.a), 1e-8);
    // Floquet: trivial multiplier (the discrete monodromy's is exact to the
    // mesh-point superconvergence, ~1e-14 here).
    EXPECT_LT(p.trivial_distance, 1e-10);
    ASSERT_EQ(p.multipliers.size(), 2);
    const int other = std::abs(p.multipliers[0] - 1.0) < std::abs(p.multipliers[1] - 1.0) ? 1 : 0;
    EXPECT_NEAR(p.multipliers[other].real(), std::exp(-2.0 * mu * p.period), 1e-9);
    EXPECT_NEAR(p.multipliers[other].imag(), 0.0, 1e-12);
    EXPECT_EQ(p.n_unstable, 0);
    // Liouville: prod mu_i = exp(int tr J dt) on the computed orbit (both
    // sides carry the same O(h^8) quadrature/collocation error).
    const double prod = (p.multipliers[0] * p.multipliers[1]).real();
    EXPECT_NEAR(prod, std::exp(TraceIntegral(vf, p.orbit)), 1e-9);
  }
  // The start: T = 2 pi / omega at the Hopf point, amplitude ~ ds.
  EXPECT_NEAR(r.branch.points.front().period, 2.0 * kPi / nf.w, 1e-3);
}

TEST(PeriodicOrbits, HopfNormalFormPeriodAmplitudeAndMultipliers) { CheckHopfNormalFormBranch(false); }

// The chord corrector meets the same closed-form values and tolerances.
TEST(PeriodicOrbits, HopfNormalFormWithTheChordCorrector) { CheckHopfNormalFormBranch(true); }

// A strongly unstable orbit (mu_max = exp(lam T) ~ 1e8): single shooting
// amplifies the start's error ~1e-15 to ~1e-7 over the period, so the check
// shoots from 8 (or more) points of the orbit, and the product of the
// segments' monodromies agrees with the collocation and with the closed
// form (relative to max(1, |mu|), as the check measures).
TEST(PeriodicOrbits, MonodromyCheckShootsInSegmentsOnAStronglyUnstableOrbit) {
  const UnstableNormalForm nf;
  const VectorField vf = MakeVectorField(nf);
  PeriodicOrbit orbit;
  ASSERT_NO_FATAL_FAILURE(LastNormalFormOrbit(vf, 3, &orbit));
  const double t = orbit.period, big = std::exp(nf.lam * t);
  ASSERT_GT(big, 1e7);
  const MonodromyCheck c = CheckMonodromy(vf, orbit, 1e-6);
  EXPECT_TRUE(c.agree) << c.message;
  EXPECT_GE(c.segments, 8);
  EXPECT_LT(c.closure, 1e-8);
  ASSERT_EQ(c.integration.multipliers.size(), 3);
  EXPECT_NEAR(std::abs(c.integration.multipliers[0]) / big, 1.0, 1e-6);
  EXPECT_NEAR(std::abs(c.collocation.multipliers[0]) / big, 1.0, 1e-6);
}

// SplitMeshMultipliers on a stiff mode, in closed form: UnstableNormalForm
// with lam = -8 (stable) has the orbit r^2 = mu, z = 0, theta = 2 pi tau,
// T = 2 pi / (w + c mu), and a block-triangular Jacobian whose z-mode is
// decoupled from the orbit's path: the exact multiplier is exp(lam T), and
// on N uniform Radau IIA intervals (ncol 4) the collocation's is exactly
// R(lam T / N)^N, R the (3,4) Pade approximant of exp (Radau IIA's stability
// function, Hairer & Wanner II, IV.5). On the orbit's 10 intervals
// (h T lam = -3.81) that is 27 % off, split 2 times 2.2e-3, split 4 times
// 1.7e-5 (closed forms). The other multipliers: the trivial one 1 and
// exp(-2 mu T). The z-mode's multiplier is 2e-17 of the others: the product
// eigensolver must keep it to roundoff relative.
TEST(PeriodicOrbits, SplitMeshMultipliersResolveAStiffModeInClosedForm) {
  UnstableNormalForm nf;
  nf.lam = -8.0;
  const VectorField vf = MakeVectorField(nf);
  const double mu = 0.04, r = std::sqrt(mu), t = 2.0 * kPi / (nf.w + nf.c * mu);
  PeriodicOrbit o;
  const int nt = 10;
  o.mesh = VectorXd::LinSpaced(nt + 1, 0.0, 1.0);
  o.ncol = 4;
  o.points = CollocationPoints::kRadau;
  o.period = t;
  o.params = VectorXd::Constant(1, mu);
  o.profile.resize(3, nt * o.ncol + 1);
  for (int k = 0; k < o.profile.cols(); ++k) {
    const double th = 2.0 * kPi * o.NodeTime(k);
    o.profile.col(k) = Eigen::Vector3d(r * std::cos(th), r * std::sin(th), 0.0);
  }
  const auto pade = [](double z) {
    return (1.0 + 3.0 * z / 7.0 + z * z / 14.0 + z * z * z / 210.0) /
           (1.0 - 4.0 * z / 7.0 + z * z / 7.0 - 2.0 * z * z * z / 105.0 + z * z * z * z / 840.0);
  };
  const double exact = std::exp(nf.lam * t);
  std::vector<double> errors;
  for (int split : {1, 2, 4}) {
    const FloquetResult f = SplitMeshMultipliers(vf, o, split);
    ASSERT_TRUE(f.ok) << f.message;
    ASSERT_EQ(f.multipliers.size(), 3);
    EXPECT_EQ(f.trivial_index, 0);
    // The trivial one: a product of per-interval Rayleigh quotients along
    // the interpolated circle (interpolation error ~(2 pi / 10)^5 / 5! / 16).
    EXPECT_NEAR(std::abs(f.multipliers[0] - 1.0), 0.0, 1e-5) << split;
    // The others by decreasing modulus: exp(-2 mu T) = 0.68, then the z-mode.
    EXPECT_NEAR(f.multipliers[1].real(), std::exp(-2.0 * mu * t), 1e-5) << split;
    const int n = nt * split;
    const double discrete = std::pow(pade(nf.lam * t / n), n);
    // The discrete value to roundoff of the condensation (1e-10 relative).
    EXPECT_NEAR(f.multipliers[2].real() / discrete, 1.0, 1e-10) << split;
    EXPECT_NEAR(f.multipliers[2].imag(), 0.0, 1e-12 * exact);
    errors.push_back(std::abs(f.multipliers[2].real() / exact - 1.0));
    EXPECT_EQ(f.n_unstable, 0);
  }
  EXPECT_NEAR(errors[0], 0.27122, 1e-4);
  EXPECT_NEAR(errors[1], 2.1659e-3, 1e-6);
  EXPECT_NEAR(errors[2], 1.7462e-5, 1e-8);
  EXPECT_LT(errors[2], errors[1]);
  EXPECT_LT(errors[1], errors[0]);
  EXPECT_THROW(SplitMeshMultipliers(vf, o, 0), std::invalid_argument);
}

// LocateEstimatedStabilityChanges on StiffCrossingNormalForm, whose
// multipliers cross +1 at mu0 = 0.3 and -1 at mu1 = 0.5 exactly. On the
// branch's 20 uniform Radau intervals (h kappa sqrt(mu) T up to ~5) the
// stiff modes' multipliers are off; the branch's points are marked
// unreliable here (as where the car's lose the trivial multiplier) so that
// the estimate and its location run on them.
TEST(PeriodicOrbits, LocatesEstimatedStabilityChangesOnTheSplitMesh) {
  const StiffCrossingNormalForm nf;
  const VectorField vf = MakeVectorField(nf);
  PeriodicOptions o;
  o.param_index = 0;
  o.ntst = 20;
  o.ncol = 4;
  o.points = CollocationPoints::kRadau;
  o.ds = 0.02;
  o.ds_max = 0.02;
  o.p_max = 0.6;
  o.adapt_every = 0;
  const double mu = 0.2;
  PeriodicOrbit start;
  start.mesh = VectorXd::LinSpaced(o.ntst + 1, 0.0, 1.0);
  start.ncol = o.ncol;
  start.points = o.points;
  start.period = 2.0 * kPi / (nf.w + nf.c * mu);
  start.params = VectorXd::Constant(1, mu);
  start.profile = MatrixXd::Zero(5, o.ntst * o.ncol + 1);
  for (int k = 0; k < start.profile.cols(); ++k) {
    const double th = 2.0 * kPi * start.NodeTime(k);
    start.profile(0, k) = std::sqrt(mu) * std::cos(th);
    start.profile(1, k) = std::sqrt(mu) * std::sin(th);
  }
  PeriodicResult r = ContinuePeriodicOrbits(vf, start, o);
  ASSERT_EQ(r.status, ContinuationStatus::kReachedPMax) << r.message;
  // The branch's own multipliers miss both crossings: at mu = 0.6 the exact
  // ones are exp(0.3 T) = 3.4 and -exp(0.1 T) = -1.5, the branch has all
  // non-trivial ones inside the circle.
  ASSERT_GE(r.branch.points.size(), 10u);
  EXPECT_EQ(r.branch.points.back().n_unstable, 0);
  for (OrbitPoint& p : r.branch.points) p.multipliers_reliable = false;
  for (OrbitSpecialPoint& sp : r.branch.special_points) sp.point.multipliers_reliable = false;
  EstimateUnreliableStability(vf, &r.branch, 4);
  EXPECT_EQ(r.branch.points.front().n_unstable_estimated, 0);
  EXPECT_EQ(r.branch.points.back().n_unstable_estimated, 2);
  const size_t before = r.branch.points.size();
  std::vector<std::string> msgs;
  EXPECT_EQ(LocateEstimatedStabilityChanges(vf, &r.branch, o, 8, &msgs), 2);
  ASSERT_EQ(msgs.size(), 2u);
  EXPECT_NE(msgs[0].find("located as PD"), std::string::npos) << msgs[0];
  EXPECT_NE(msgs[1].find("located as LPC"), std::string::npos) << msgs[1];
  ASSERT_EQ(r.branch.points.size(), before + 2);
  // Special points in branch order, each at its index in the points.
  std::vector<const OrbitSpecialPoint*> found;
  for (size_t i = 0; i < r.branch.special_points.size(); ++i) {
    const OrbitSpecialPoint& sp = r.branch.special_points[i];
    ASSERT_GE(sp.index, 0);
    ASSERT_LT(sp.index, static_cast<int>(r.branch.points.size()));
    EXPECT_EQ(r.branch.points[sp.index].param, sp.point.param);
    EXPECT_EQ(r.branch.points[sp.index].type, sp.type);
    if (i > 0) {
      EXPECT_GT(sp.index, r.branch.special_points[i - 1].index);
    }
    if (sp.test_name.rfind("estimated_", 0) == 0) found.push_back(&sp);
  }
  for (size_t i = 1; i < r.branch.points.size(); ++i)
    EXPECT_GT(r.branch.points[i].param, r.branch.points[i - 1].param) << i;
  ASSERT_EQ(found.size(), 2u);
  const struct {
    PointType type;
    const char* test;
    double exact;
    int before, after;
  } want[] = {{PointType::kFoldOfCycles, "estimated_fold_of_cycles", nf.mu0, 0, 1},
              {PointType::kPeriodDoubling, "estimated_period_doubling", nf.mu1, 1, 2}};
  for (int q = 0; q < 2; ++q) {
    const OrbitSpecialPoint& sp = *found[q];
    EXPECT_EQ(sp.type, want[q].type);
    EXPECT_EQ(sp.test_name, want[q].test);
    EXPECT_EQ(sp.status, SpecialPointStatus::kConverged) << sp.message;
    EXPECT_EQ(sp.n_unstable_before, want[q].before);
    EXPECT_EQ(sp.n_unstable_after, want[q].after);
    EXPECT_EQ(sp.point.n_unstable_estimated, -1);
    ASSERT_EQ(sp.point.multipliers_estimated.size(), 5);
    // The crossing multiplier on the circle, with the crossing's sign.
    const std::complex<double> m = sp.point.multipliers_estimated[want[q].after];
    EXPECT_NEAR(std::abs(m), 1.0, 1e-9);
    EXPECT_EQ(m.real() > 0.0, q == 0);
    // Against the exact crossing: its ln|mu| moves by T per unit mu, and
    // the split-4 set's value at the located orbit (in the message) is off
    // by about 2^7 times the split-8 set's error (Radau IIA of order 7:
    // the closed-form stiff mode above): a bound on the location's error
    // in mu of |ln|mu_4|| / T, and the error itself far below it (measured
    // 1/132 and 1/150 of it; asserted 1/32).
    const std::string key = "on the mesh split 4 times ";
    const size_t at = sp.message.find(key);
    ASSERT_NE(at, std::string::npos) << sp.message;
    const double coarse = std::abs(std::stod(sp.message.substr(at + key.size())));
    const double bound = coarse / sp.point.period;
    EXPECT_GT(bound, 1e-6);
    EXPECT_LT(std::abs(sp.point.param - want[q].exact), bound / 32.0)
        << sp.point.param << " bound " << bound;
  }
  EXPECT_THROW(LocateEstimatedStabilityChanges(vf, nullptr, o), std::invalid_argument);
  EXPECT_THROW(LocateEstimatedStabilityChanges(vf, &r.branch, o, 1), std::invalid_argument);
}

// The field undefined off the orbit (|z| > 1e-3) on a strongly unstable
// one (lam = 7, exp(lam T) ~ 3e14): single shooting amplifies the start's
// roundoff past |z| = 1e-3 and CVODE fails there, away from the orbit.
// That failure is the shooting's, not the orbit's: the check shoots again
// in 8 segments (each amplifying by exp(lam T / 8) ~ 70), which stay on it
// and agree, and says what one segment did.
struct GuardedUnstableNormalForm : UnstableNormalForm {
  template <class T>
  EvalStatus Rhs(const Vec<T, 3>& x, const Vec<T, 1>& p, Vec<T, 3>* dx) const {
    if (std::abs(Value(x[2])) > 1e-3) return EvalStatus::kUndefined;
    return UnstableNormalForm::Rhs(x, p, dx);
  }
};

TEST(PeriodicOrbits, MonodromyCheckShootsInSegmentsWhereCvodeFailedOffTheOrbit) {
  GuardedUnstableNormalForm nf;
  nf.lam = 7.0;
  const VectorField vf = MakeVectorField(nf);
  PeriodicOrbit orbit;
  ASSERT_NO_FATAL_FAILURE(LastNormalFormOrbit(vf, 3, &orbit));
  const double big = std::exp(nf.lam * orbit.period);
  ASSERT_GT(big, 1e13);
  const MonodromyCheck c = CheckMonodromy(vf, orbit, 1e-6);
  EXPECT_TRUE(c.agree) << c.message;
  EXPECT_GE(c.segments, 8);
  EXPECT_NE(c.message.find("on 1 segment CVODE left the orbit"), std::string::npos) << c.message;
  ASSERT_EQ(c.integration.multipliers.size(), 3);
  EXPECT_NEAR(std::abs(c.integration.multipliers[0]) / big, 1.0, 1e-6);
}

// A CVODE failure on a smooth orbit (here its step budget) is reported as
// it is: no limitation is claimed (the Jacobian is bounded along the
// orbit), so the check says only that CVODE failed.
TEST(PeriodicOrbits, MonodromyCheckClaimsNoLimitationForACvodeFailureOnASmoothOrbit) {
  const VectorField vf = MakeVectorField(HopfNormalForm{});
  const HopfResult h = NormalFormHopf(vf, Eigen::Vector2d(0.0, 0.0));
  ASSERT_EQ(h.status, HopfStatus::kConverged) << h.message;
  const PeriodicOrbit o = OrbitFromHopf(h, 0.1, 20, 4);
  CvodeOptions cv;
  cv.rtol = 1e-11;
  cv.atol = 1e-13;
  cv.max_steps = 5;
  const MonodromyCheck c = CheckMonodromy(vf, o, 1e-6, cv);
  EXPECT_FALSE(c.integration.ok);
  EXPECT_FALSE(c.agree);
  EXPECT_NE(c.message.find("CVODE failed"), std::string::npos) << c.message;
  EXPECT_TRUE(c.limitation.empty()) << c.limitation;
}

TEST(PeriodicOrbits, GrazingOfASwitchingSurfaceIsLocated) {
  // max_tau x = r = sqrt(mu) reaches the surface x = 0.5 at mu = 0.25.
  const VectorField vf = MakeVectorField(HopfNormalForm{});
  const HopfResult h = NormalFormHopf(vf, Eigen::Vector2d(0.0, 0.0));
  ASSERT_EQ(h.status, HopfStatus::kConverged);
  PeriodicOptions o;
  o.param_index = 0;
  o.ntst = 40;
  o.ds = 0.02;
  o.ds_max = 0.1;
  o.p_max = 0.4;
  const PeriodicResult r = ContinueOrbitsFromHopf(vf, h, o);
  ASSERT_EQ(r.status, ContinuationStatus::kReachedPMax) << r.message;
  const OrbitSpecialPoint* g = FindSpecial(r, PointType::kNonsmooth);
  ASSERT_NE(g, nullptr);
  EXPECT_EQ(g->test_name, "graze_max:x_minus_half");
  EXPECT_EQ(g->status, SpecialPointStatus::kConverged);
  // The extremum is refined by a parabola through the extremal node and its
  // neighbours (node spacing 1/160 of the period); the location then finds
  // the zero of the refined maximum to 1e-10 in arclength. Measured error
  // ~2e-14; the parabola's own error near a maximum of r cos(2 pi tau) is
  // at most ~(2 pi / 160)^4 r / 24 ~ 5e-8 in x, i.e. 2 r dx ~ 5e-8 in mu.
  EXPECT_NEAR(g->point.param, 0.25, 1e-7);
  // Continuation goes on through it to p_max.
  EXPECT_NEAR(r.branch.points.back().param, 0.4, 1e-12);
}

// The point phase condition (PeriodicOptions::phase_component = k): the
// corrected orbit keeps the seed's u_k(0) exactly, where the integral one
// lets the phase move with the correction. The seed is the normal form's
// circle r = 0.7 with its phase distorted (theta = 2 pi tau + 0.3 + 0.05
// sin 2 pi tau) and its radius 3 % off; both corrections find the circle
// (radius and period to 1e-8), the point one with y(0) = the seed's.
// The Hopf normal form's orbit of radius r (mu = r^2, T = 2 pi / (w - c mu
// / a)) on 40 uniform intervals, theta(2 pi tau) its phase and `scale`
// times r its radius (1 and the identity: the exact circle).
PeriodicOrbit NormalFormCircle(
    double r, double scale = 1.0,
    const std::function<double(double)>& theta = [](double s) { return s; }) {
  PeriodicOrbit o;
  o.ncol = 4;
  o.mesh = UniformMesh(40);
  o.period = 2.0 * kPi / (1.3 + 0.5 * r * r);
  o.params = VectorXd::Constant(1, r * r);
  o.profile.resize(2, 40 * 4 + 1);
  for (int k = 0; k < o.num_nodes(); ++k) {
    const double th = theta(2.0 * kPi * o.NodeTime(k));
    o.profile.col(k) << scale * r * std::cos(th), scale * r * std::sin(th);
  }
  return o;
}

TEST(PeriodicOrbits, PointPhaseConditionKeepsTheSeedsComponentAtTauZero) {
  const VectorField vf = MakeVectorField(HopfNormalForm{});
  const double r = 0.7;
  const PeriodicOrbit o =
      NormalFormCircle(r, 1.03, [](double s) { return s + 0.3 + 0.05 * std::sin(s); });
  PeriodicOptions po;
  po.param_index = 0;
  const OrbitCorrection integral = CorrectOrbit(vf, o, po);
  po.phase_component = 1;
  const OrbitCorrection point = CorrectOrbit(vf, o, po);
  ASSERT_TRUE(integral.ok) << integral.message;
  ASSERT_TRUE(point.ok) << point.message;
  for (const OrbitCorrection* c : {&integral, &point}) {
    EXPECT_NEAR(c->point.amplitude, r, 1e-8);
    EXPECT_NEAR(c->point.orbit.period, o.period, 1e-8);
  }
  const double y0 = o.profile(1, 0);
  EXPECT_NEAR(point.point.orbit.profile(1, 0), y0, 1e-12);
  EXPECT_GT(std::abs(integral.point.orbit.profile(1, 0) - y0), 1e-3);
  po.phase_component = 2;  // the normal form has 2 states
  EXPECT_THROW(CorrectOrbit(vf, o, po), std::invalid_argument);
  po.phase_component = -2;
  EXPECT_THROW(CorrectOrbit(vf, o, po), std::invalid_argument);
}

// RotatedByIntervals moves mesh point k to tau = 0 and keeps the solution:
// on the adapted (non-uniform) mesh of the normal form's circle, the rotated
// orbit at tau is the orbit at tau + tau_k (the same interval's polynomial,
// so to roundoff), and rotating back gives the orbit again; k outside
// [0, ntst) is refused, naming it.
TEST(PeriodicOrbits, RotatedByIntervalsStartsTheSameSolutionAtAnotherMeshPoint) {
  const VectorField vf = MakeVectorField(HopfNormalForm{});
  const PeriodicOrbit o = AdaptMesh(vf, NormalFormCircle(0.7));
  const int nt = o.ntst(), k = 13;
  const PeriodicOrbit r = RotatedByIntervals(o, k);
  ASSERT_EQ(r.ntst(), nt);
  EXPECT_EQ(r.mesh[0], 0.0);
  EXPECT_EQ(r.mesh[nt], 1.0);
  for (int j = 0; j < nt; ++j) EXPECT_GT(r.mesh[j + 1], r.mesh[j]);
  EXPECT_EQ(r.profile.col(0), o.profile.col(k * o.ncol));
  EXPECT_EQ(r.profile.col(r.num_nodes() - 1), r.profile.col(0));
  for (double t = 0.0; t < 1.0; t += 0.037)
    EXPECT_LT((r.Evaluate(t) - o.Evaluate(std::fmod(t + o.mesh[k], 1.0))).norm(), 1e-12) << t;
  const PeriodicOrbit back = RotatedByIntervals(r, nt - k);
  EXPECT_LT((back.mesh - o.mesh).cwiseAbs().maxCoeff(), 1e-15);
  // (the last node is u(1) = u(0): the rotation copies node 0 there)
  const int n_nodes = o.num_nodes();
  EXPECT_EQ(back.profile.leftCols(n_nodes - 1), o.profile.leftCols(n_nodes - 1));
  for (int bad : {-1, nt}) {
    try {
      RotatedByIntervals(o, bad);
      ADD_FAILURE() << "no exception for k = " << bad;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find('k'), std::string::npos) << e.what();
    }
  }
}

// The circle r = 0.7 of the normal form crosses x = 0.5 at 2 pi tau =
// +-acos(0.5 / 0.7): SwitchingCrossings finds both, and AdaptMesh with the
// field moves a mesh point onto each (a uniform mesh of 40 intervals has
// neither on a mesh point).
TEST(PeriodicOrbits, AdaptedMeshHasPointsOnTheSwitchingCrossings) {
  const VectorField vf = MakeVectorField(HopfNormalForm{});
  const double r = 0.7;
  const PeriodicOrbit o = NormalFormCircle(r);
  const std::vector<double> c = SwitchingCrossings(vf, o);
  ASSERT_EQ(c.size(), 2u);
  const double t1 = std::acos(0.5 / r) / (2.0 * kPi);
  // Degree-4 interpolation of cos over h = 1/40 of the period: error
  // <= (2 pi / 40)^5 r / 5! ~ 5e-7 in x, over |dx/dtau| ~ 3 at the crossing.
  EXPECT_NEAR(c[0], t1, 1e-6);
  EXPECT_NEAR(c[1], 1.0 - t1, 1e-6);
  EXPECT_GT(SwitchingMeshDistance(vf, o), 0.05);
  const PeriodicOrbit a = AdaptMesh(vf, o);
  ASSERT_EQ(a.ntst(), 40);
  for (int j = 0; j < a.ntst(); ++j) EXPECT_GT(a.mesh[j + 1], a.mesh[j]);
  // The crossings of the interpolated profile on the new mesh lie on mesh
  // points up to the bisection's resolution (1e-15) and the interpolation's
  // (the new profile is the old one's interpolant at the new nodes).
  EXPECT_LT(SwitchingMeshDistance(vf, a), 1e-6);
  // Corrected on that mesh, the orbit is the circle again.
  PeriodicOptions po;
  po.param_index = 0;
  const OrbitCorrection fixed_t = CorrectOrbit(vf, a, po, OrbitConstraint::kPeriod);
  ASSERT_TRUE(fixed_t.ok) << fixed_t.message;
  EXPECT_NEAR(fixed_t.point.param, r * r, 1e-8);
  EXPECT_NEAR(fixed_t.point.amplitude, r, 1e-8);
}

// The quintic normal form's orbits from the stable outer orbit at mu = 0
// (r^2 = 1) down in mu through the fold of cycles, stopped on the inner
// branch before it reaches the (subcritical) Hopf point at mu = 0, where
// the amplitude vanishes.
PeriodicResult QuinticThroughTheFold(const VectorField& vf, double trivial_tol = 1e-2,
                                     bool deflate_trivial = true) {
  PeriodicOrbit start;
  start.mesh = UniformMesh(40);
  start.ncol = 4;
  start.params = VectorXd::Constant(1, 0.0);
  start.period = 2.0 * kPi / 1.2;
  start.profile.resize(2, 161);
  for (int k = 0; k < 161; ++k) {
    const double th = 2.0 * kPi * start.NodeTime(k);
    start.profile.col(k) << std::cos(th), std::sin(th);
  }
  PeriodicOptions o;
  o.param_index = 0;
  o.ds = -0.02;
  o.ds_max = 0.05;
  o.p_min = -1.0;
  o.p_max = 0.1;
  o.max_steps = 60;
  o.trivial_tol = trivial_tol;
  o.deflate_trivial = deflate_trivial;
  return ContinuePeriodicOrbits(vf, start, o, [](const OrbitPoint& p) { return p.amplitude > 0.3; });
}

TEST(PeriodicOrbits, FoldOfCyclesOfTheQuinticNormalForm) {
  const VectorField vf = MakeVectorField(QuinticNormalForm{});
  const PeriodicResult r = QuinticThroughTheFold(vf);
  EXPECT_EQ(r.status, ContinuationStatus::kObserverStopped) << r.message;
  EXPECT_FALSE(r.diagnostics.started_at_fixed_period);
  const OrbitSpecialPoint* lpc = FindSpecial(r, PointType::kFoldOfCycles);
  ASSERT_NE(lpc, nullptr) << r.message;
  EXPECT_EQ(lpc->status, SpecialPointStatus::kConverged);
  // Exact: mu = -1/4, r^2 = 1/2, T = 2 pi / 1.1. The location stops on the
  // arclength bracket (1e-10); the fold is quadratic in s, so mu is exact
  // to ~1e-12 plus the collocation error (~1e-12 at ntst = 40).
  EXPECT_NEAR(lpc->point.param, -0.25, 1e-9);
  EXPECT_NEAR(lpc->point.period, 2.0 * kPi / 1.1, 1e-8);
  EXPECT_NEAR(lpc->point.amplitude, std::sqrt(0.5), 1e-6);
  // Stable outer orbit -> unstable inner orbit: one multiplier crosses +1.
  EXPECT_EQ(lpc->n_unstable_before, 0);
  EXPECT_EQ(lpc->n_unstable_after, 1);
  // After the fold mu increases again (the inner, unstable orbit), with the
  // multiplier exp(2 r^2 (1 - 2 r^2) T) > 1.
  const OrbitPoint& last = r.branch.points.back();
  EXPECT_GT(last.param, -0.25);
  const double r2 = last.amplitude * last.amplitude;
  double largest = 0.0;
  for (const auto& m : last.multipliers) largest = std::max(largest, std::abs(m));
  EXPECT_NEAR(largest, std::exp(2.0 * r2 * (1.0 - 2.0 * r2) * last.period), 1e-8);
  EXPECT_EQ(r.branch.points.back().n_unstable, 1);
}

// Started on the fold itself (mu = -1/4, r^2 = 1/2, T = 2 pi / 1.1), where
// the correction at fixed mu is singular, the start is corrected at fixed
// period (T = 2 pi / (1 + 0.2 r^2) is monotone in r^2 there) and the branch
// leaves in the direction sign(ds) of the period: ds > 0 onto the inner
// orbits (r^2 < 1/2), ds < 0 onto the outer ones. On both sides mu =
// r^4 - r^2 (where g = mu + r^2 - r^4 vanishes) grows from -1/4. (Without
// the fallback the start fails: status kStartFailed.)
TEST(PeriodicOrbits, StartsOnAFoldOfCyclesAtFixedPeriod) {
  const VectorField vf = MakeVectorField(QuinticNormalForm{});
  PeriodicOrbit start;
  start.mesh = UniformMesh(40);
  start.ncol = 4;
  start.params = VectorXd::Constant(1, -0.25);
  start.period = 2.0 * kPi / 1.1;
  start.profile.resize(2, 161);
  for (int k = 0; k < 161; ++k) {
    const double th = 2.0 * kPi * start.NodeTime(k);
    start.profile.col(k) << std::sqrt(0.5) * std::cos(th), std::sqrt(0.5) * std::sin(th);
  }
  for (double ds : {0.02, -0.02}) {
    PeriodicOptions o;
    o.param_index = 0;
    o.ds = ds;
    o.ds_max = 0.05;
    o.max_steps = 5;
    const PeriodicResult r = ContinuePeriodicOrbits(vf, start, o);
    ASSERT_EQ(r.status, ContinuationStatus::kMaxSteps) << r.message;
    EXPECT_TRUE(r.diagnostics.started_at_fixed_period);
    ASSERT_GE(r.branch.points.size(), 4u);
    // The start: the fold orbit itself (collocation error ~1e-12 at ntst 40).
    EXPECT_NEAR(r.branch.points[0].param, -0.25, 1e-10);
    EXPECT_NEAR(r.branch.points[0].period, 2.0 * kPi / 1.1, 1e-10);
    for (size_t i = 1; i < r.branch.points.size(); ++i) {
      const OrbitPoint& p = r.branch.points[i];
      EXPECT_EQ(p.period > r.branch.points[i - 1].period, ds > 0) << i;
      // On the branch: mu = r^4 - r^2 with r^2 from the period.
      const double r2 = (2.0 * kPi / p.period - 1.0) / 0.2;
      EXPECT_NEAR(p.param, r2 * r2 - r2, 1e-9) << i;
      EXPECT_GT(p.param, -0.25) << i;
      EXPECT_EQ(r2 < 0.5, ds > 0) << i;
    }
  }
}

// A fold of cycles and a period doubling 1e-4 apart in r^2
// (QuinticWithTwistedMode) in one step: n_unstable is 1 at both its ends,
// which explains neither (+1 at the fold, -1 at the PD). Halving the step
// separates them here (with the retries on, a step end lands between);
// on the car's branch at 5 deg (PD and LPC 0.01 s of period apart near 463.5216
// N m) the halvings did not, and once they are spent (here at once:
// max_unexplained_retries 0) each is judged by the orbit corrected between
// them (n_unstable 2): both are reported, each with its own change, at
// their exact places (fold at mu = -1/4, r^2 = 1/2; PD at r^2 = r1^2).
TEST(PeriodicOrbits, FoldAndPeriodDoublingInOneStepAreEachJudgedByTheOrbitBetween) {
  const QuinticWithTwistedMode nf;
  const VectorField vf = MakeVectorField(nf);
  PeriodicOrbit start;
  start.mesh = UniformMesh(40);
  start.ncol = 4;
  start.params = VectorXd::Constant(1, 0.0);
  start.period = 2.0 * kPi / 1.2;
  start.profile = MatrixXd::Zero(4, 161);
  for (int k = 0; k < 161; ++k) {
    const double th = 2.0 * kPi * start.NodeTime(k);
    start.profile(0, k) = std::cos(th);
    start.profile(1, k) = std::sin(th);
  }
  PeriodicOptions o;
  o.param_index = 0;
  o.ds = -0.02;
  o.ds_max = 0.05;
  o.p_min = -1.0;
  o.p_max = 0.1;
  o.max_steps = 60;
  o.max_unexplained_retries = 0;
  const PeriodicResult r =
      ContinuePeriodicOrbits(vf, start, o, [](const OrbitPoint& p) { return p.amplitude > 0.3; });
  EXPECT_EQ(r.status, ContinuationStatus::kObserverStopped) << r.message;
  EXPECT_TRUE(r.diagnostics.unexplained.empty())
      << (r.diagnostics.unexplained.empty() ? "" : r.diagnostics.unexplained[0]);
  EXPECT_EQ(r.diagnostics.unexplained_retries, 0);
  const OrbitSpecialPoint* lpc = FindSpecial(r, PointType::kFoldOfCycles);
  const OrbitSpecialPoint* pd = FindSpecial(r, PointType::kPeriodDoubling);
  ASSERT_NE(lpc, nullptr);
  ASSERT_NE(pd, nullptr);
  // In one step: the same step number.
  EXPECT_EQ(lpc->point.step, pd->point.step);
  EXPECT_NEAR(lpc->point.param, -0.25, 1e-9);
  EXPECT_EQ(lpc->n_unstable_before, 1);
  EXPECT_EQ(lpc->n_unstable_after, 2);
  EXPECT_EQ(pd->n_unstable_before, 2);
  EXPECT_EQ(pd->n_unstable_after, 1);
  // r^2 on the circle r: amplitude^2 (the collocation error ~1e-12).
  EXPECT_NEAR(pd->point.amplitude * pd->point.amplitude, nf.r1sq, 1e-8);
  EXPECT_NE(pd->message.find("2 in one step"), std::string::npos) << pd->message;
}

// Without the deflation (deflate_trivial = false), at the located fold the
// double multiplier 1 is split by ~sqrt(d) (d: the error of the collocation
// monodromy; measured 1.6e-8 here) while the orbits either side have their
// trivial multipliers within 1e-8 of 1. With trivial_tol = 1e-8 the fold's
// own trivial multiplier fails it, and the mean of the pair (off by O(d))
// reports it, at the exact mu = -1/4.
TEST(PeriodicOrbits, FoldOfCyclesIsJudgedByTheMeanOfItsDoubleMultiplier) {
  const VectorField vf = MakeVectorField(QuinticNormalForm{});
  const PeriodicResult r = QuinticThroughTheFold(vf, 1e-8, false);
  EXPECT_EQ(r.status, ContinuationStatus::kObserverStopped) << r.message;
  const OrbitSpecialPoint* lpc = FindSpecial(r, PointType::kFoldOfCycles);
  ASSERT_NE(lpc, nullptr) << (r.diagnostics.unexplained.empty() ? r.message
                                                                 : r.diagnostics.unexplained[0]);
  EXPECT_GT(lpc->point.trivial_distance, 1e-8);  // the split pair ...
  EXPECT_NE(lpc->message.find("split"), std::string::npos) << lpc->message;
  std::vector<std::complex<double>> mu(lpc->point.multipliers.begin(), lpc->point.multipliers.end());
  ASSERT_EQ(mu.size(), 2u);
  EXPECT_LT(std::abs(0.5 * (mu[0] + mu[1]) - 1.0), 1e-10);  // ... and its mean
  EXPECT_NEAR(lpc->point.param, -0.25, 1e-9);
  EXPECT_EQ(lpc->n_unstable_before, 0);
  EXPECT_EQ(lpc->n_unstable_after, 1);
  // It is judged by the pair's mean at once: the step across it is not
  // retried (its own trivial multiplier fails trivial_tol, and retrying with
  // smaller steps only re-located the same fold); nothing is left unexplained.
  EXPECT_EQ(r.diagnostics.unexplained_retries, 0);
  EXPECT_TRUE(r.diagnostics.unexplained.empty())
      << (r.diagnostics.unexplained.empty() ? "" : r.diagnostics.unexplained[0]);
}

// With the trivial multiplier deflated (the default), the same fold's
// multipliers are the deflated trivial one and the fold's, both real and
// both 1 to O(d) rather than split by ~sqrt(d): no split pair to judge, the
// fold's own trivial multiplier passes trivial_tol = 1e-8. The exact
// multipliers there are 1 (trivial) and exp(2 r^2 (1 - 2 r^2) T) = 1 at
// r^2 = 1/2. Measured: 1 + 1.1e-14 and 1 - 1.3e-14 (the plain pair: 1 +-
// 1.6e-8).
TEST(PeriodicOrbits, FoldOfCyclesHasBothMultipliersAtOneWithTheTrivialOneDeflated) {
  const VectorField vf = MakeVectorField(QuinticNormalForm{});
  const PeriodicResult r = QuinticThroughTheFold(vf, 1e-8);
  EXPECT_EQ(r.status, ContinuationStatus::kObserverStopped) << r.message;
  const OrbitSpecialPoint* lpc = FindSpecial(r, PointType::kFoldOfCycles);
  ASSERT_NE(lpc, nullptr) << (r.diagnostics.unexplained.empty() ? r.message
                                                                 : r.diagnostics.unexplained[0]);
  const auto& mu = lpc->point.multipliers;
  ASSERT_EQ(mu.size(), 2);
  // Both 1 to the collocation's error (~1e-12 at ntst = 40).
  EXPECT_LT(std::abs(mu[0] - 1.0), 1e-12);
  EXPECT_LT(std::abs(mu[1] - 1.0), 1e-12);
  EXPECT_LT(lpc->point.trivial_distance, 1e-12);
  // The plain eigenvalues of the same orbit split by ~sqrt(d).
  const FloquetResult plain = FloquetMultipliers(vf, lpc->point.orbit, 0, 1e-6, false);
  ASSERT_EQ(plain.multipliers.size(), 2);
  EXPECT_GT(std::abs(plain.multipliers[0] - 1.0), 1e-9);
  EXPECT_GT(std::abs(plain.multipliers[1] - 1.0), 1e-9);
  EXPECT_NEAR(lpc->point.param, -0.25, 1e-9);
  EXPECT_EQ(lpc->n_unstable_before, 0);
  EXPECT_EQ(lpc->n_unstable_after, 1);
  EXPECT_EQ(lpc->message.find("split"), std::string::npos) << lpc->message;
  EXPECT_EQ(r.diagnostics.unexplained_retries, 0);
  EXPECT_TRUE(r.diagnostics.unexplained.empty());
}

// Away from a fold (one multiplier near 1) the multipliers are the plain
// ones, bit for bit: the deflated trivial multiplier is no error indicator
// there (PeriodicOptions::deflate_trivial), so the plain set and its
// trivial distance are kept. The quintic branch's first orbit (mu = 0, r =
// 1: multipliers 1 and exp(-8 pi / 1.2)).
TEST(PeriodicOrbits, MultipliersAwayFromAFoldAreThePlainOnes) {
  const VectorField vf = MakeVectorField(QuinticNormalForm{});
  const PeriodicResult r = QuinticThroughTheFold(vf);
  ASSERT_FALSE(r.branch.points.empty());
  const PeriodicOrbit& o = r.branch.points.front().orbit;
  const FloquetResult deflated = FloquetMultipliers(vf, o, 0, 1e-6, true);
  const FloquetResult plain = FloquetMultipliers(vf, o, 0, 1e-6, false);
  ASSERT_EQ(deflated.multipliers.size(), 2);
  ASSERT_EQ(plain.multipliers.size(), 2);
  EXPECT_LT(std::abs(plain.multipliers[1]), 0.5);  // one multiplier near 1 only
  for (int i = 0; i < 2; ++i) EXPECT_EQ(deflated.multipliers[i], plain.multipliers[i]);
  EXPECT_EQ(deflated.trivial_distance, plain.trivial_distance);
}

// The deflation per interval (DeflatedProductMultipliers: each transfer
// matrix in the bases of f(u(t_j)) and f(u(t_{j+1}))) at the same fold:
// its two multipliers are 1 to the same O(d) as with the monodromy
// deflated (DeflatedMultipliers), against the plain pair's ~sqrt(d).
TEST(PeriodicOrbits, FoldOfCyclesDeflatedPerInterval) {
  const VectorField vf = MakeVectorField(QuinticNormalForm{});
  const PeriodicResult r = QuinticThroughTheFold(vf);
  const OrbitSpecialPoint* lpc = FindSpecial(r, PointType::kFoldOfCycles);
  ASSERT_NE(lpc, nullptr) << r.message;
  const PeriodicOrbit& o = lpc->point.orbit;
  CollocationSystem sys(vf, 0, o.mesh, o.ncol, o.points);
  const VectorXd u = sys.Pack(o);
  ASSERT_EQ(sys.Linearize(u, o.params), EvalStatus::kOk);
  Eigen::MatrixXd border = Eigen::MatrixXd::Zero(2, sys.size());
  VectorXd prow, du;
  sys.IntegralRow(u.head(sys.size() - 2), true, &prow);
  border.row(0).head(sys.size() - 2) = prow.transpose();
  border(1, sys.size() - 2) = 1.0;  // T fixed (p is singular at the fold)
  ASSERT_TRUE(sys.Solve(border, Eigen::Vector2d::Zero(), true, &du));
  const std::vector<Eigen::MatrixXd> factors = sys.TransferMatrices();
  Eigen::MatrixXd f(2, o.ntst() + 1);
  for (int j = 0; j < o.ntst(); ++j) {
    VectorXd fj(2);
    ASSERT_EQ(vf.F(o.profile.col(j * o.ncol), o.params, &fj), EvalStatus::kOk);
    f.col(j) = fj;
  }
  f.col(o.ntst()) = f.col(0);
  const Eigen::VectorXcd per_interval = DeflatedProductMultipliers(factors, f);
  const Eigen::VectorXcd whole = DeflatedMultipliers(sys.Monodromy(), f.col(0));
  ASSERT_EQ(per_interval.size(), 2);
  ASSERT_EQ(whole.size(), 2);
  for (int i = 0; i < 2; ++i) {
    EXPECT_LT(std::abs(per_interval[i] - 1.0), 1e-12) << per_interval.transpose();
    EXPECT_LT(std::abs(per_interval[i] - whole[i]), 1e-12);
  }
}

// DeflatedProductMultipliers on factors of known structure: T_j = Q_{j+1}
// [[a_j, b_j], [0, D_j]] Q_j^T with Q_j orthogonal, first column f_j / |f_j|
// (so T_j maps f_j along f_{j+1}), a_j with product 1, D_j = diag(10, 0.1,
// 2) rotated by a 2 x 2 block: the product's multipliers are exactly 1 and
// 1e20, 1e-20, 2^20. The deflated ones keep every one to 1e-12 relative;
// the eigenvalues of the assembled product lose the one at 1e-20 (below
// eps x 1e20).
TEST(PeriodicOrbits, DeflatedProductMultipliersOfKnownFactors) {
  const int n = 4, k_count = 20;
  std::mt19937 gen(7);
  std::normal_distribution<double> nd;
  Eigen::MatrixXd f(n, k_count + 1);
  for (int j = 0; j < k_count; ++j)
    for (int i = 0; i < n; ++i) f(i, j) = nd(gen);
  f.col(k_count) = f.col(0);
  std::vector<Eigen::MatrixXd> q(k_count + 1);
  for (int j = 0; j < k_count; ++j) {
    Eigen::MatrixXd m(n, n);
    m.col(0) = f.col(j);
    for (int c = 1; c < n; ++c)
      for (int i = 0; i < n; ++i) m(i, c) = nd(gen);
    Eigen::MatrixXd qj = Eigen::HouseholderQR<Eigen::MatrixXd>(m).householderQ();
    if (qj.col(0).dot(f.col(j)) < 0.0) qj.col(0) *= -1.0;
    q[j] = qj;
  }
  q[k_count] = q[0];
  std::vector<Eigen::MatrixXd> factors(k_count);
  Eigen::MatrixXd product = Eigen::MatrixXd::Identity(n, n);
  for (int j = 0; j < k_count; ++j) {
    Eigen::MatrixXd b = Eigen::MatrixXd::Zero(n, n);
    // a_j alternates 2 and 1/2 (product 1); D_j: a random 2 x 2 similarity of diag(10, 0.1), and 2.
    b(0, 0) = j % 2 ? 0.5 : 2.0;
    for (int c = 1; c < n; ++c) b(0, c) = nd(gen);
    // Rotations that close over the K factors (R_K = R_0), so that the
    // blocks' product is R_0 diag(1e20, 1e-20) R_0^T.
    const double th = 2.0 * std::numbers::pi * j / k_count;
    const double th1 = 2.0 * std::numbers::pi * (j + 1) / k_count;
    Eigen::Matrix2d rot;
    rot << std::cos(th), -std::sin(th), std::sin(th), std::cos(th);
    Eigen::Matrix2d rot1;
    rot1 << std::cos(th1), -std::sin(th1), std::sin(th1), std::cos(th1);
    b.block(1, 1, 2, 2) = rot1 * Eigen::Vector2d(10.0, 0.1).asDiagonal() * rot.transpose();
    b(3, 3) = 2.0;
    factors[j] = q[j + 1] * b * q[j].transpose();
    product = factors[j] * product;
  }
  const Eigen::VectorXcd mu = DeflatedProductMultipliers(factors, f);
  ASSERT_EQ(mu.size(), n);
  EXPECT_NEAR(mu[0].real(), 1.0, 1e-12);
  std::vector<double> rest = {std::abs(mu[1]), std::abs(mu[2]), std::abs(mu[3])};
  std::sort(rest.begin(), rest.end());
  EXPECT_NEAR(rest[0] / 1e-20, 1.0, 1e-12);
  EXPECT_NEAR(rest[1] / std::pow(2.0, 20), 1.0, 1e-12);
  EXPECT_NEAR(rest[2] / 1e20, 1.0, 1e-12);
  // The assembled product's smallest eigenvalue is noise of ~eps x 1e20.
  Eigen::EigenSolver<Eigen::MatrixXd> es(product, false);
  double smallest = 1e300;
  for (int i = 0; i < n; ++i) smallest = std::min(smallest, std::abs(es.eigenvalues()[i]));
  EXPECT_GT(std::abs(smallest / 1e-20 - 1.0), 1e-3);
}

// ProductCondition against its definition, max_j |F_K-1..F_j+1| |F_j..F_0|
// / |P| in spectral norms, on factors where it is known in closed form and
// on random ones (formed directly, their partial products far from
// overflow). Tolerance 1e-12: the rescaled and the direct products differ
// by roundoff, ~1e-15 relative over these few factors.
TEST(PeriodicOrbits, ProductConditionOfKnownFactors) {
  // diag(1e6, 1) then diag(1e-6, 1): P = I, and the split between them
  // gives |F_1| |F_0| = 1 x 1e6.
  const std::vector<Eigen::MatrixXd> pair = {Eigen::Vector2d(1e6, 1.0).asDiagonal().toDenseMatrix(),
                                             Eigen::Vector2d(1e-6, 1.0).asDiagonal().toDenseMatrix()};
  EXPECT_NEAR(ProductCondition(pair) / 1e6, 1.0, 1e-12);
  // One factor: no split.
  EXPECT_DOUBLE_EQ(ProductCondition({pair[0]}), 1.0);
  // 40 factors 1e10 I: P = 1e400 I overflows a double, the ratio is 1 (the
  // partial products are rescaled).
  const std::vector<Eigen::MatrixXd> big(40, 1e10 * Eigen::MatrixXd::Identity(3, 3));
  EXPECT_NEAR(ProductCondition(big), 1.0, 1e-12);
  // A zero product: no conditioning to speak of.
  EXPECT_TRUE(std::isinf(ProductCondition({pair[0], Eigen::MatrixXd::Zero(2, 2)})));
  // Random 4 x 4 factors, against the products formed directly.
  std::mt19937 gen(11);
  std::normal_distribution<double> nd;
  std::vector<Eigen::MatrixXd> f(12, Eigen::MatrixXd(4, 4));
  for (Eigen::MatrixXd& m : f)
    for (int i = 0; i < 16; ++i) m.data()[i] = nd(gen);
  const auto norm2 = [](const Eigen::MatrixXd& a) {
    return Eigen::JacobiSVD<Eigen::MatrixXd>(a).singularValues()(0);
  };
  Eigen::MatrixXd p = Eigen::MatrixXd::Identity(4, 4);
  for (const Eigen::MatrixXd& m : f) p = m * p;
  double worst = 1.0;
  for (size_t j = 0; j + 1 < f.size(); ++j) {
    Eigen::MatrixXd pre = Eigen::MatrixXd::Identity(4, 4), suf = pre;
    for (size_t i = 0; i <= j; ++i) pre = f[i] * pre;
    for (size_t i = j + 1; i < f.size(); ++i) suf = f[i] * suf;
    worst = std::max(worst, norm2(suf) * norm2(pre) / norm2(p));
  }
  EXPECT_GT(worst, 1.5);  // the random factors do not commute
  EXPECT_NEAR(ProductCondition(f) / worst, 1.0, 1e-12);
  EXPECT_THROW(ProductCondition({}), std::invalid_argument);
  EXPECT_THROW(ProductCondition({pair[0], Eigen::MatrixXd::Identity(3, 3)}), std::invalid_argument);
}

// At the fold of cycles the multiplier 1 is double and defective (a Jordan
// block): a matrix difference d splits it by ~sqrt(d), so the CVODE check
// compares the mean of that cluster, which moves by O(d) only. The
// located LPC orbit's multipliers are 1 (trivial) and exp(2 r^2 (1 - 2 r^2)
// T), exactly 1 at r^2 = 1/2: one cluster of two. Measured: the matrices
// differ by 4e-9, the individual multipliers by 2.6e-5 (~sqrt(4e-9)), the
// cluster means by 2e-9; the bounds below are the check's tolerance 1e-6
// (the mean is 1 to O(d) as well), and the individual difference being ten
// times the clusters' is the sqrt(d) against d that the cluster removes.
TEST(PeriodicOrbits, MonodromyCheckComparesTheDoubleMultiplierAtAFoldAsACluster) {
  const VectorField vf = MakeVectorField(QuinticNormalForm{});
  const PeriodicResult r = QuinticThroughTheFold(vf);
  const OrbitSpecialPoint* lpc = FindSpecial(r, PointType::kFoldOfCycles);
  ASSERT_NE(lpc, nullptr) << r.message;
  const MonodromyCheck c = CheckMonodromy(vf, lpc->point.orbit, 1e-6);
  ASSERT_TRUE(c.integration.ok) << c.message;
  EXPECT_LT(c.matrix_difference, 1e-6) << c.message;
  EXPECT_EQ(c.largest_cluster, 2) << c.message;
  EXPECT_LT(c.cluster_difference, 1e-6) << c.message;
  EXPECT_GT(c.multiplier_difference, 10.0 * c.cluster_difference) << c.message;
  // Both means are 1: the trivial multiplier and the one crossing +1.
  const std::complex<double> mean = 0.5 * (c.integration.multipliers[0] + c.integration.multipliers[1]);
  EXPECT_NEAR(mean.real(), 1.0, 1e-6);
  // With the trivial multiplier deflated by f(x(0)) (Lust 2001) the
  // multiplier crossing +1 is simple: the two sets agree to O(d) (measured
  // 4.8e-9 against the plain eigenvalues' 2.6e-5), and the check agrees
  // although the plain eigenvalues cannot.
  EXPECT_GT(c.multiplier_difference, 1e-6) << c.message;
  EXPECT_LT(c.deflated_difference, 1e-6) << c.message;
  EXPECT_TRUE(c.agree) << c.message;
  // Both deflated multipliers of either matrix are the exact 1 (the trivial
  // one and the one crossing +1 at r^2 = 1/2) to O(d), not ~sqrt(d)
  // (measured: 1e-14 and 2e-14 for the collocation's, 1.1e-9 and 4.8e-9 for
  // CVODE's; the bound is the check's tolerance).
  for (const Eigen::VectorXcd* mu : {&c.deflated_collocation, &c.deflated_integration}) {
    ASSERT_EQ(mu->size(), 2);
    EXPECT_LT(std::abs((*mu)[0] - 1.0), 1e-6);
    EXPECT_LT(std::abs((*mu)[1] - 1.0), 1e-6);
  }
}

TEST(PeriodicOrbits, NeimarkSackerOfTwoOscillators) {
  const VectorField vf = MakeVectorField(TwoOscillators{});
  PeriodicOrbit start;
  start.mesh = UniformMesh(40);
  start.ncol = 4;
  start.params = VectorXd::Constant(1, 0.04);
  start.period = 2.0 * kPi;
  start.profile = MatrixXd::Zero(4, 161);
  for (int k = 0; k < 161; ++k) {
    const double th = 2.0 * kPi * start.NodeTime(k);
    start.profile(0, k) = 0.2 * std::cos(th);
    start.profile(1, k) = 0.2 * std::sin(th);
  }
  PeriodicOptions o;
  o.param_index = 0;
  o.ds = 0.01;
  o.ds_max = 0.05;
  o.p_max = 0.2;
  const PeriodicResult r = ContinuePeriodicOrbits(vf, start, o);
  ASSERT_EQ(r.status, ContinuationStatus::kReachedPMax) << r.message;
  const OrbitSpecialPoint* ns = FindSpecial(r, PointType::kNeimarkSacker);
  ASSERT_NE(ns, nullptr);
  EXPECT_EQ(ns->status, SpecialPointStatus::kConverged);
  // Exact NS value 0.1; the multipliers exp((mu - 0.1) T) e^{+-i sqrt2 T} are
  // computed to ~1e-12, the pair-product test is linear in mu there.
  EXPECT_NEAR(ns->point.param, 0.1, 1e-9);
  EXPECT_EQ(ns->n_unstable_before, 0);
  EXPECT_EQ(ns->n_unstable_after, 2);
  // The critical pair is on the unit circle with angle sqrt(2) T mod 2 pi.
  int on_circle = 0;
  for (const auto& m : ns->point.multipliers)
    if (std::abs(std::abs(m) - 1.0) < 1e-8 && std::abs(m.imag()) > 0.1) ++on_circle;
  EXPECT_EQ(on_circle, 2);
  EXPECT_EQ(FindSpecial(r, PointType::kPeriodDoubling), nullptr);
  EXPECT_EQ(FindSpecial(r, PointType::kFoldOfCycles), nullptr);
}

TEST(PeriodicOrbits, LorenzOrbitsFromTheSubcriticalHopfPoint) {
  const double sigma = 10.0, b = 8.0 / 3.0, r0 = 23.0;
  const VectorField vf = MakeVectorField(reference::Lorenz{});
  const double s0 = std::sqrt(b * (r0 - 1.0));
  VectorXd x0(3), p0(3);
  x0 << s0, s0, r0 - 1.0;
  p0 << sigma, r0, b;
  const HopfResult h = LocateHopf(vf, x0, p0, 1);
  ASSERT_EQ(h.status, HopfStatus::kConverged) << h.message;
  const double w_h = std::sqrt(1760.0 / 19.0);
  const PeriodicOrbit seed = OrbitFromHopf(h, 0.0, 50);
  EXPECT_NEAR(seed.period, 2.0 * kPi / w_h, 1e-10);
  PeriodicOptions o;
  o.param_index = 1;
  o.ntst = 50;
  o.ds = 0.05;
  o.ds_max = 0.5;
  o.max_steps = 8;
  const PeriodicResult r = ContinueOrbitsFromHopf(vf, h, o);
  ASSERT_EQ(r.status, ContinuationStatus::kMaxSteps) << r.message;
  ASSERT_EQ(r.diagnostics.steps, 8);
  // The first orbit (amplitude ~ ds) has T = 2 pi / omega + O(amplitude^2).
  EXPECT_NEAR(r.branch.points.front().period, 2.0 * kPi / w_h, 1e-3);
  for (const OrbitPoint& p : r.branch.points) {
    // Subcritical: the orbits exist for r < r_H and are unstable.
    EXPECT_LT(p.param, 470.0 / 19.0);
    EXPECT_EQ(p.n_unstable, 1);
    EXPECT_LT(p.trivial_distance, 1e-9);
  }
  // Floquet from the collocation system against CVODE variational
  // integration (rtol 1e-11): both are accurate to ~1e-10 here.
  const MonodromyCheck c = CheckMonodromy(vf, r.branch.points.back().orbit, 1e-6);
  EXPECT_TRUE(c.agree) << c.message;
  EXPECT_LT(c.matrix_difference, 1e-6);
  EXPECT_LT(c.multiplier_difference, 1e-6);
  EXPECT_LT(c.closure, 1e-6);
}

class RosslerTest : public ::testing::Test {
 protected:
  static PeriodicResult Run(int ntst, double ds_max, double ds, double max_angle = 0.3,
                            bool chord = false, bool estimate = false, bool quadratic = true) {
    const VectorField vf = MakeVectorField(Rossler{});
    VectorXd p(3);
    p << 0.2, 0.2, 2.5;
    const PeriodicOrbit start = SimulatedOrbit(vf, p, Eigen::Vector3d(0.0, -4.0, 0.0), 300.0, ntst, 4);
    PeriodicOptions o;
    o.param_index = 2;
    o.ds = ds;
    o.ds_max = ds_max;
    o.max_angle = max_angle;
    o.p_max = 3.0;
    o.chord = chord;
    o.newton_estimate = estimate;
    o.quadratic_predictor = quadratic;
    return ContinuePeriodicOrbits(vf, start, o);
  }
  // The period doubling of `other`, converged and within the location
  // tolerance's reach (1e-8) of the reference run's (null on failure).
  static const OrbitSpecialPoint* SamePeriodDoubling(const PeriodicResult& ref,
                                                     const PeriodicResult& other) {
    EXPECT_EQ(other.status, ContinuationStatus::kReachedPMax) << other.message;
    const OrbitSpecialPoint* pr = FindSpecial(ref, PointType::kPeriodDoubling);
    const OrbitSpecialPoint* po = FindSpecial(other, PointType::kPeriodDoubling);
    if (!pr || !po) {
      ADD_FAILURE() << "no period doubling";
      return nullptr;
    }
    EXPECT_EQ(po->status, SpecialPointStatus::kConverged);
    EXPECT_NEAR(po->point.param, pr->point.param, 1e-8);
    return po;
  }
};

TEST_F(RosslerTest, FirstPeriodDoublingLocatedAndVerifiedByCvode) {
  const PeriodicResult r = Run(50, 0.2, 0.01);
  ASSERT_EQ(r.status, ContinuationStatus::kReachedPMax) << r.message;
  const OrbitSpecialPoint* pd = FindSpecial(r, PointType::kPeriodDoubling);
  ASSERT_NE(pd, nullptr);
  EXPECT_EQ(pd->status, SpecialPointStatus::kConverged);
  // Published value ~2.83 (to the two decimals quoted).
  EXPECT_NEAR(pd->point.param, 2.83, 0.005);
  EXPECT_EQ(pd->n_unstable_before, 0);
  EXPECT_EQ(pd->n_unstable_after, 1);
  // Independent check: CVODE's monodromy at the located orbit has a
  // multiplier at -1 (its error ~1e-10 at rtol 1e-11).
  const VectorField vf = MakeVectorField(Rossler{});
  const MonodromyCheck c = CheckMonodromy(vf, pd->point.orbit, 1e-6);
  EXPECT_TRUE(c.agree) << c.message;
  double nearest = 1e9;
  for (const auto& m : c.integration.multipliers) nearest = std::min(nearest, std::abs(m + 1.0));
  EXPECT_LT(nearest, 1e-6);
}

// Where CVODE's own error is what differs, CheckMonodromy tightens its
// tolerance: at rtol 1e-6 (atol 1e-8) CVODE's monodromy of the PD orbit is
// off by more than the 1e-6 tolerance; the check integrates again at 1e-7
// (and would at 1e-8), where they agree (matrix difference 2.9e-7 here;
// CVODE's matrix moved by 1.1e-5 between the two), and says so. A check that
// agrees at once is not repeated.
TEST_F(RosslerTest, MonodromyCheckTightensCvodeWhereItsErrorDiffers) {
  CvodeOptions loose;
  loose.rtol = 1e-6;
  loose.atol = 1e-8;
  const PeriodicResult r = Run(50, 0.2, 0.01);
  const OrbitSpecialPoint* pd = FindSpecial(r, PointType::kPeriodDoubling);
  ASSERT_NE(pd, nullptr);
  const MonodromyCheck c = CheckMonodromy(MakeVectorField(Rossler{}), pd->point.orbit, 1e-6, loose);
  EXPECT_LT(c.cvode_rtol, loose.rtol);
  EXPECT_GE(c.cvode_rtol, 1e-8 * (1 - 1e-9));
  EXPECT_GT(c.cvode_change, 0.0);
  EXPECT_TRUE(c.agree) << c.message;
  EXPECT_NE(c.message.find("CVODE at rtol"), std::string::npos) << c.message;
  const MonodromyCheck d = CheckMonodromy(MakeVectorField(Rossler{}), pd->point.orbit, 1e-6);
  EXPECT_TRUE(d.agree) << d.message;
  EXPECT_EQ(d.cvode_rtol, 1e-11);
  EXPECT_EQ(d.cvode_change, 0.0);
}

TEST_F(RosslerTest, PeriodDoublingIndependentOfStepAndMesh) {
  const PeriodicResult a = Run(50, 0.2, 0.01);
  // ds_max 10x larger and a first step that jumps far past -1.
  const PeriodicResult b = Run(50, 2.0, 1.0, 1.0);
  const PeriodicResult c = Run(100, 0.2, 0.01);
  const OrbitSpecialPoint* pa = FindSpecial(a, PointType::kPeriodDoubling);
  const OrbitSpecialPoint* pb = FindSpecial(b, PointType::kPeriodDoubling);
  const OrbitSpecialPoint* pc = FindSpecial(c, PointType::kPeriodDoubling);
  ASSERT_TRUE(pa && pb && pc);
  // The multiplier jumped well past -1 within the bracketing step of b.
  const OrbitPoint& after = b.branch.points[pb->index + 1];
  double most_negative = 0.0;
  for (const auto& m : after.multipliers) most_negative = std::min(most_negative, m.real());
  EXPECT_LT(most_negative, -1.1);
  // Same point to the location tolerance (the test function is smooth and
  // crosses zero linearly: 1e-10 in arclength ~ 1e-10 in c).
  EXPECT_NEAR(pb->point.param, pa->point.param, 1e-8);
  // Mesh independence: O(h^8) mesh-point superconvergence of the periodic
  // solution and its monodromy; 50 -> 100 intervals changes c by < 1e-6 relative.
  EXPECT_LT(std::abs(pc->point.param - pa->point.param), 1e-6 * pa->point.param);
}

// The chord corrector (one Jacobian per step, PeriodicOptions::chord)
// solves the same equations: the period doubling it locates is Newton's to
// the location tolerance (as between step sizes above), and its multipliers
// come from the Jacobian at the located orbit. It must also actually save
// Jacobians: at most about one and a half per step here, against Newton's
// one per iteration (3 to 4 per step, plus the location trials).
TEST_F(RosslerTest, ChordCorrectorLocatesTheSamePeriodDoublingWithFewerJacobians) {
  const PeriodicResult newton = Run(50, 0.2, 0.01);
  const PeriodicResult chord = Run(50, 0.2, 0.01, 0.3, true);
  const OrbitSpecialPoint* pc = SamePeriodDoubling(newton, chord);
  ASSERT_NE(pc, nullptr);
  double nearest = 1e9;
  for (const auto& m : pc->point.multipliers) nearest = std::min(nearest, std::abs(m + 1.0));
  EXPECT_LT(nearest, 1e-6);
  EXPECT_LT(pc->point.trivial_distance, 1e-8);
  const PeriodicDiagnostics& dc = chord.diagnostics;
  const PeriodicDiagnostics& dn = newton.diagnostics;
  EXPECT_EQ(dn.jacobian_evaluations, dn.residual_evaluations);  // Newton: one per iteration
  EXPECT_LT(dc.jacobian_evaluations, dc.residual_evaluations);
  EXPECT_LT(dc.jacobian_evaluations, dn.jacobian_evaluations / 2)
      << dc.jacobian_evaluations << " vs " << dn.jacobian_evaluations;
}

// Newton stopped by the error estimate of its quadratic convergence
// (PeriodicOptions::newton_estimate) saves the iteration that only confirms
// it: the same steps (the step control counts the saved iteration), the same
// period doubling to the location tolerance (located points always converge
// in the step), and fewer Jacobians.
TEST_F(RosslerTest, NewtonErrorEstimateLocatesTheSamePeriodDoublingWithFewerJacobians) {
  const PeriodicResult plain = Run(50, 0.2, 0.01);
  const PeriodicResult est = Run(50, 0.2, 0.01, 0.3, false, true);
  ASSERT_NE(SamePeriodDoubling(plain, est), nullptr);
  EXPECT_EQ(est.diagnostics.steps, plain.diagnostics.steps);
  EXPECT_LT(est.diagnostics.jacobian_evaluations, plain.diagnostics.jacobian_evaluations)
      << est.diagnostics.jacobian_evaluations << " vs " << plain.diagnostics.jacobian_evaluations;
}

// The quadratic predictor (PeriodicOptions::quadratic_predictor, the
// default) is only the corrector's initial guess: on steps of a fixed
// length (ds_max = ds = 0.03) it solves the same equations as the tangent
// predictor, so the period doubling is the same to the location tolerance,
// in fewer Newton iterations (its initial error is O(ds^3) against O(ds^2);
// at ds 0.1 both take 3 per step here).
TEST_F(RosslerTest, QuadraticPredictorSavesNewtonIterationsOnTheSameSteps) {
  const PeriodicResult tangent = Run(50, 0.03, 0.03, 0.3, false, false, false);
  const PeriodicResult quadratic = Run(50, 0.03, 0.03);
  ASSERT_NE(SamePeriodDoubling(tangent, quadratic), nullptr);
  const PeriodicDiagnostics& dt = tangent.diagnostics;
  const PeriodicDiagnostics& dq = quadratic.diagnostics;
  EXPECT_EQ(dq.steps, dt.steps);
  // Measured: 106 iterations against 77 over the 29 steps (3 per step
  // against 2 after the first); the bound asks for at least 2 of every 3
  // steps to save one.
  EXPECT_LT(dq.newton_iterations, dt.newton_iterations - 2 * dt.steps / 3)
      << dq.newton_iterations << " vs " << dt.newton_iterations;
}

TEST_F(RosslerTest, BranchSwitchingAtPeriodDoubling) {
  const PeriodicResult r = Run(50, 0.2, 0.01);
  const OrbitSpecialPoint* pd = FindSpecial(r, PointType::kPeriodDoubling);
  ASSERT_NE(pd, nullptr);
  const VectorField vf = MakeVectorField(Rossler{});
  PeriodicOptions o;
  o.param_index = 2;
  o.ds = 0.05;
  o.ds_max = 0.2;
  o.p_max = 3.2;
  o.p_min = 2.0;
  const PeriodicResult d = SwitchAtPeriodDoubling(vf, *pd, o);
  ASSERT_EQ(d.status, ContinuationStatus::kReachedPMax) << d.message;
  const OrbitPoint& first = d.branch.points.front();
  // Period about twice the PD orbit's (the new branch starts at the PD point).
  EXPECT_NEAR(first.period, 2.0 * pd->point.period, 0.05 * pd->point.period);
  // Supercritical PD: the doubled orbits exist for c > c_PD and are stable.
  const OrbitPoint& last = d.branch.points.back();
  EXPECT_NEAR(last.param, 3.2, 1e-12);
  EXPECT_EQ(last.n_unstable, 0);
  // A genuine period-2 orbit: u(tau) and u(tau + 1/2) differ.
  const PeriodicOrbit& o2 = last.orbit;
  double diff = 0.0;
  for (int k = 0; k < 20; ++k)
    diff = std::max(diff, (o2.Evaluate(k / 40.0) - o2.Evaluate(k / 40.0 + 0.5)).norm());
  EXPECT_GT(diff, 0.1);
  // Independent check: CVODE over one period 2T from u(0) returns to u(0).
  const MonodromyCheck c = CheckMonodromy(vf, o2, 1e-6);
  EXPECT_LT(c.closure, 1e-6) << c.message;
  EXPECT_TRUE(c.agree) << c.message;
}

// SwitchAtPeriodDoubling on a bubble: the doubled branch from either period
// doubling ends where it comes back to the parent at the other (status
// kRejoined) instead of going on round the bubble along the orbits shifted
// by half a period (without the stop it did, until a step failed).
TEST(PeriodicOrbits, PeriodDoubledBranchEndsWhereItRejoinsItsParent) {
  const VectorField vf = MakeVectorField(Rossler{.bubble = true});
  // c = 2.5 at mu0 = (1 - sqrt(1/2)) / 2.
  const double mu0 = 0.5 * (1.0 - std::sqrt(0.5));
  VectorXd p(3);
  p << 0.2, 0.2, mu0;
  const PeriodicOrbit start = SimulatedOrbit(vf, p, Eigen::Vector3d(0.0, -4.0, 0.0), 300.0, 50, 4);
  PeriodicOptions o;
  o.param_index = 2;
  o.ds = 0.005;
  o.ds_max = 0.05;
  o.p_min = 0.0;
  o.p_max = 0.9;
  const PeriodicResult r = ContinuePeriodicOrbits(vf, start, o);
  ASSERT_EQ(r.status, ContinuationStatus::kReachedPMax) << r.message;
  std::vector<const OrbitSpecialPoint*> pds;
  for (const OrbitSpecialPoint& sp : r.branch.special_points)
    if (sp.type == PointType::kPeriodDoubling) pds.push_back(&sp);
  ASSERT_EQ(pds.size(), 2u);
  const OrbitSpecialPoint& pd1 = *pds[0];
  const OrbitSpecialPoint& pd2 = *pds[1];
  // The symmetry: mu2 = 1 - mu1 and the same orbit (to the location's
  // tolerance, ~1e-9 in mu; the periods to the collocation's error).
  EXPECT_NEAR(pd1.point.param + pd2.point.param, 1.0, 1e-7);
  EXPECT_NEAR(pd1.point.period, pd2.point.period, 1e-6 * pd1.point.period);
  for (const OrbitSpecialPoint* from : {&pd1, &pd2}) {
    const OrbitSpecialPoint& to = from == &pd1 ? pd2 : pd1;
    const PeriodicResult d = SwitchAtPeriodDoubling(vf, *from, o);
    ASSERT_EQ(d.status, ContinuationStatus::kRejoined) << d.message;
    EXPECT_NE(d.message.find("come back to their parent's"), std::string::npos) << d.message;
    // Every point between the two period doublings (where the doubled
    // orbits exist: c above its value there), the last one next to the
    // other. Near it the doubled branch is a parabola, mu - mu2 and
    // T - 2 T2 ~ a^2 in its half-period difference a, so one step (ds_max
    // 0.05 in the arclength norm) before it is within ~ds_max^2 of it
    // (measured 7.1e-6 in mu, 1e-7 relative in the period).
    const double lo = std::min(pd1.point.param, pd2.point.param) - 1e-6;
    const double hi = std::max(pd1.point.param, pd2.point.param) + 1e-6;
    for (const OrbitPoint& q : d.branch.points) {
      EXPECT_GE(q.param, lo);
      EXPECT_LE(q.param, hi);
    }
    const OrbitPoint& last = d.branch.points.back();
    EXPECT_EQ(last.type, PointType::kEndPoint);
    EXPECT_NEAR(last.param, to.point.param, 2.5e-3);
    EXPECT_NEAR(last.period, 2.0 * to.point.period, 2.5e-3 * to.point.period);
    // Between them the doubled orbits are stable (a supercritical bubble)
    // and of period 2: u(tau) and u(tau + 1/2) differ at the midpoint mu = 1/2.
    const OrbitPoint* mid = nullptr;
    for (const OrbitPoint& q : d.branch.points)
      if (!mid || std::abs(q.param - 0.5) < std::abs(mid->param - 0.5)) mid = &q;
    ASSERT_LT(std::abs(mid->param - 0.5), 0.05);
    EXPECT_EQ(mid->n_unstable, 0);
    double diff = 0.0;
    for (int k = 0; k < 20; ++k)
      diff = std::max(diff, (mid->orbit.Evaluate(k / 40.0) - mid->orbit.Evaluate(k / 40.0 + 0.5)).norm());
    EXPECT_GT(diff, 0.1);
  }
}

TEST_F(RosslerTest, MeshAdaptationKeepsTheSolution) {
  const PeriodicResult a = Run(50, 0.2, 0.01);
  const VectorField vf = MakeVectorField(Rossler{});
  VectorXd p(3);
  p << 0.2, 0.2, 2.5;
  const PeriodicOrbit start = SimulatedOrbit(vf, p, Eigen::Vector3d(0.0, -4.0, 0.0), 300.0, 50, 4);
  const PeriodicOrbit adapted = AdaptMesh(start);
  // The Rossler orbit has a fast spike in z: the adapted mesh is non-uniform.
  double hmin = 1.0, hmax = 0.0;
  for (int j = 0; j < adapted.ntst(); ++j) {
    hmin = std::min(hmin, adapted.mesh[j + 1] - adapted.mesh[j]);
    hmax = std::max(hmax, adapted.mesh[j + 1] - adapted.mesh[j]);
  }
  EXPECT_GT(hmax / hmin, 2.0);
  PeriodicOptions o;
  o.param_index = 2;
  o.ds = 0.01;
  o.ds_max = 0.2;
  o.p_max = 3.0;
  o.adapt_every = 2;
  // Every scheduled adaptation carried out (adapt_above 0, the default), and
  // with adapt_above 3 (the car's): the mesh adapted at the start
  // equidistributes the monitor well enough along this branch that all of
  // them are skipped.
  const PeriodicResult b = ContinuePeriodicOrbits(vf, adapted, o);
  ASSERT_EQ(b.status, ContinuationStatus::kReachedPMax) << b.message;
  EXPECT_GT(b.diagnostics.mesh_adaptations, 0);
  EXPECT_EQ(b.diagnostics.adaptations_skipped, 0);
  o.adapt_above = 3.0;
  const PeriodicResult c = ContinuePeriodicOrbits(vf, adapted, o);
  ASSERT_EQ(c.status, ContinuationStatus::kReachedPMax) << c.message;
  EXPECT_GT(c.diagnostics.adaptations_skipped, 0);
  EXPECT_EQ(c.diagnostics.mesh_adaptations, 0);
  EXPECT_LT(MeshEquidistribution(c.branch.points.back().orbit), o.adapt_above);
  const OrbitSpecialPoint* pa = FindSpecial(a, PointType::kPeriodDoubling);
  const OrbitSpecialPoint* pb = FindSpecial(b, PointType::kPeriodDoubling);
  const OrbitSpecialPoint* pc = FindSpecial(c, PointType::kPeriodDoubling);
  ASSERT_TRUE(pa && pb && pc);
  EXPECT_LT(std::abs(pb->point.param - pa->point.param), 1e-6 * pa->point.param);
  EXPECT_LT(std::abs(pc->point.param - pa->point.param), 1e-6 * pa->point.param);
}

// MeshEquidistribution is 1 on a mesh that equidistributes the monitor
// exactly and grows with the mismatch; OrbitOnMesh interpolates onto another
// mesh and refuses what is not a mesh.
TEST_F(RosslerTest, MeshEquidistributionAndOrbitOnMesh) {
  const VectorField vf = MakeVectorField(Rossler{});
  VectorXd p(3);
  p << 0.2, 0.2, 2.5;
  const PeriodicOrbit start = SimulatedOrbit(vf, p, Eigen::Vector3d(0.0, -4.0, 0.0), 300.0, 50, 4);
  const PeriodicOrbit full = AdaptMesh(start);
  // Halfway between the uniform and the adapted mesh.
  const PeriodicOrbit half = OrbitOnMesh(start, 0.5 * (start.mesh + full.mesh));
  // The uniform mesh does not equidistribute the monitor over the spike of
  // z. On this smooth orbit the monitor re-estimated on the adapted mesh
  // changes little: one adaptation equidistributes it to within 10 % (1.045
  // here, from 1.79 on the uniform mesh), a second one further (1.018), and
  // the mesh halfway in between comes out in between (1.43). The ratio is
  // >= 1 by definition.
  const double r0 = MeshEquidistribution(start), r1 = MeshEquidistribution(full);
  EXPECT_GT(r0, 1.5);
  EXPECT_LT(r1, 1.1);
  EXPECT_GE(r1, 1.0);
  EXPECT_LT(MeshEquidistribution(AdaptMesh(full)), r1);
  const double rh = MeshEquidistribution(half);
  EXPECT_LT(rh, r0);
  EXPECT_GT(rh, r1);
  VectorXd bad = start.mesh;
  bad[1] = bad[2];
  EXPECT_THROW(OrbitOnMesh(start, bad), std::invalid_argument);
  PeriodicOrbit broken = start;
  broken.profile.conservativeResize(Eigen::NoChange, 3);
  EXPECT_THROW(OrbitOnMesh(broken, start.mesh), std::invalid_argument);
  EXPECT_THROW(MeshEquidistribution(broken), std::invalid_argument);
  // The profile interpolated onto another mesh (37 uniform intervals) is
  // the same function to the interpolation error of its degree-4 pieces
  // (5.5e-6 here, on a profile of scale 4.7; the bound leaves a factor 20),
  // and keeps the last node exactly.
  const PeriodicOrbit on = OrbitOnMesh(full, UniformMesh(37));
  EXPECT_EQ(on.ntst(), 37);
  double err = 0.0;
  for (int k = 0; k < 200; ++k)
    err = std::max(err, (on.Evaluate(k / 200.0) - full.Evaluate(k / 200.0)).norm());
  EXPECT_LT(err, 1e-4);
  EXPECT_EQ(on.profile.col(on.profile.cols() - 1), full.profile.col(full.profile.cols() - 1));
}

// x' = -p x in N dimensions: IntegralRow's tests (N = 5 takes the
// kernels unrolled for n <= 5, N = 6 the general one).
template <int N>
struct DecayN {
  static constexpr int kDim = N, kNumParams = 1, kNumSwitching = 0;
  std::vector<VariableInfo> States() const {
    std::vector<VariableInfo> v;
    for (int i = 0; i < N; ++i) v.push_back({"x" + std::to_string(i), "1", ""});
    return v;
  }
  std::vector<VariableInfo> Params() const { return {{"p", "1", ""}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, N>& x, const Vec<T, 1>& p, Vec<T, N>* dx) const {
    for (int i = 0; i < N; ++i) (*dx)[i] = -p[0] * x[i];
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, N>&, const Vec<T, 1>&, Vec<T, 0>*) const {}
};

// IntegralRow(v) . a is the collocation quadrature of int_0^1 <a, v> dtau
// (with derivative, <a, v'>). For profiles linear in tau (exact at the
// equidistant nodes) the integrand is quadratic, which Gauss-Legendre with
// ncol = 3 points (exact to degree 5) and Radau IIA (degree 4) integrate
// exactly: the closed form to roundoff (1e-13 on values of order 1), on a
// non-uniform mesh, for n = 5 and n = 6.
template <int N>
void CheckIntegralRow(CollocationPoints points) {
  const VectorField vf = MakeVectorField(DecayN<N>{});
  Eigen::VectorXd mesh(6);
  mesh << 0.0, 0.1, 0.35, 0.5, 0.8, 1.0;
  const int ncol = 3;
  CollocationSystem sys(vf, 0, mesh, ncol, points);
  const int nodes = 5 * ncol + 1;
  VectorXd v(N * nodes), a(N * nodes);
  Eigen::VectorXd cv(N), dv(N), ca(N), da(N);
  for (int q = 0; q < N; ++q) {
    cv[q] = 0.3 + 0.1 * q, dv[q] = 1.0 - 0.25 * q, ca[q] = -0.7 + 0.2 * q, da[q] = 0.5 + 0.05 * q;
  }
  for (int j = 0; j < 5; ++j)
    for (int i = 0; i < ncol; ++i) {
      const double tau = mesh[j] + (mesh[j + 1] - mesh[j]) * i / ncol;
      for (int q = 0; q < N; ++q) {
        v[(j * ncol + i) * N + q] = cv[q] + dv[q] * tau;
        a[(j * ncol + i) * N + q] = ca[q] + da[q] * tau;
      }
    }
  for (int q = 0; q < N; ++q) {
    v[(nodes - 1) * N + q] = cv[q] + dv[q];
    a[(nodes - 1) * N + q] = ca[q] + da[q];
  }
  double value = 0.0, derivative = 0.0;
  for (int q = 0; q < N; ++q) {
    // int_0^1 (ca + da t)(cv + dv t) dt and int_0^1 (ca + da t) dv dt.
    value += ca[q] * cv[q] + (ca[q] * dv[q] + da[q] * cv[q]) / 2.0 + da[q] * dv[q] / 3.0;
    derivative += (ca[q] + da[q] / 2.0) * dv[q];
  }
  VectorXd row;
  sys.IntegralRow(v, false, &row);
  ASSERT_EQ(row.size(), N * nodes);
  EXPECT_NEAR(row.dot(a), value, 1e-13) << "n = " << N << ", " << ToString(points);
  sys.IntegralRow(v, true, &row);
  EXPECT_NEAR(row.dot(a), derivative, 1e-13) << "n = " << N << ", " << ToString(points);
}

TEST(CollocationSystem, IntegralRowIsTheQuadratureOfTheInnerProduct) {
  CheckIntegralRow<5>(CollocationPoints::kGauss);
  CheckIntegralRow<6>(CollocationPoints::kGauss);
  CheckIntegralRow<5>(CollocationPoints::kRadau);
  CheckIntegralRow<6>(CollocationPoints::kRadau);
}

// One factorisation serves solves with other border rows and right-hand
// sides (Factor / Solve / UpdateResidual): each gives bit for bit what a
// fresh system linearised at the same point gives, whether or not the border
// rows are those of the previous solve (the chord iteration's cached path),
// and a residual at another point is solved with the old Jacobian.
TEST(CollocationSystem, FactorisationIsReusedExactlyAcrossSolves) {
  const VectorField vf = MakeVectorField(HopfNormalForm{});
  const HopfResult h = NormalFormHopf(vf, Eigen::Vector2d(0.0, 0.0));
  ASSERT_EQ(h.status, HopfStatus::kConverged) << h.message;
  const PeriodicOrbit o = OrbitFromHopf(h, 0.1, 12, 4);
  const auto solve = [&](CollocationSystem* sys, const MatrixXd& border, bool hom) {
    VectorXd du;
    EXPECT_TRUE(sys->Solve(border, Eigen::Vector2d(0.3, -0.2), hom, &du));
    return du;
  };
  CollocationSystem a(vf, 0, o.mesh, 4), b(vf, 0, o.mesh, 4);
  const VectorXd u0 = a.Pack(o);
  VectorXd u1 = u0;
  u1.head(u1.size() - 2).array() += 1e-3;
  MatrixXd b1 = MatrixXd::Zero(2, a.size()), b2 = b1;
  for (int i = 0; i < a.size(); ++i) {
    b1(0, i) = std::sin(0.7 * i);
    b1(1, i) = std::cos(0.3 * i);
    b2(0, i) = std::cos(1.1 * i);
    b2(1, i) = std::sin(0.2 * i + 1.0);
  }
  ASSERT_EQ(a.Linearize(u0, o.params), EvalStatus::kOk);
  const VectorXd first = solve(&a, b1, false);
  const VectorXd other = solve(&a, b2, false);  // new border rows
  const VectorXd again = solve(&a, b2, false);  // the cached border rows
  const VectorXd hom = solve(&a, b2, true);
  ASSERT_EQ(b.Linearize(u0, o.params), EvalStatus::kOk);
  EXPECT_EQ(solve(&b, b2, false), other);
  EXPECT_EQ(again, other);
  EXPECT_EQ(solve(&b, b2, true), hom);
  EXPECT_NE(first, other);
  // A chord step: the residual at u1 solved with the Jacobian at u0.
  ASSERT_EQ(a.UpdateResidual(u1, o.params), EvalStatus::kOk);
  EXPECT_TRUE(a.factored());
  const VectorXd chord = solve(&a, b2, false);
  CollocationSystem c(vf, 0, o.mesh, 4);
  ASSERT_EQ(c.Linearize(u1, o.params), EvalStatus::kOk);
  const VectorXd newton = solve(&c, b2, false);
  EXPECT_GT((chord - newton).norm(), 0.0);  // another Jacobian ...
  EXPECT_LT((chord - newton).norm(), 0.1 * newton.norm());  // ... close to it
  // A Jacobian at u1 for the old right-hand side: Linearize drops the
  // factorisation, and the next solve factorises again.
  ASSERT_EQ(a.Linearize(u1, o.params), EvalStatus::kOk);
  EXPECT_FALSE(a.factored());
  EXPECT_EQ(solve(&a, b2, false), newton);
}

TEST(PeriodicOptions, InvalidInputThrowsNamingTheField) {
  PeriodicOptions o;
  std::string err;
  EXPECT_TRUE(o.IsValid(&err));
  o.ds_min = 0.0;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_NE(err.find("ds_min"), std::string::npos);
  o = PeriodicOptions();
  o.chord_contraction = 1.0;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_NE(err.find("chord_contraction"), std::string::npos);
  o = PeriodicOptions();
  o.target_contraction = 0.0;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_NE(err.find("target_contraction"), std::string::npos);
  const VectorField vf = MakeVectorField(HopfNormalForm{});
  PeriodicOrbit bad;
  bad.mesh = UniformMesh(4);
  bad.profile = MatrixXd::Zero(2, 10);  // should be 17 columns
  bad.period = 1.0;
  bad.params = VectorXd::Zero(1);
  PeriodicOptions ok;
  ok.param_index = 0;
  try {
    ContinuePeriodicOrbits(vf, bad, ok);
    ADD_FAILURE() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("profile"), std::string::npos) << e.what();
  }
  HopfResult not_converged;
  EXPECT_THROW(ContinueOrbitsFromHopf(vf, not_converged, ok), std::invalid_argument);
}

// Where the field jumps across a switching surface, the flow's monodromy
// includes the saltation matrix S = I + (f+ - f-) g^T / (g^T f-) (Leine and
// Nijmeijer 2004), which the collocation's transfer matrices alone miss.
// On SawtoothOscillator's exact orbit (mesh points at its two crossings of
// y = 0): exact multipliers 1 and exp(-2 T). Without S the trivial one comes
// out as the ratio of the angular speeds across the jump, (w0 - c pi) /
// (w0 + c pi) = 0.522 or its inverse; with it, 1 to the discretisation's
// error, which converges: on Gauss points as h^4 (the one-sided limits'
// extrapolation; 9.1e-7, 6.4e-8, 4.2e-9 on 40, 80, 160 intervals), on Radau
// points as h^2 (2.8e-5, 7.1e-6, 1.8e-6: its last collocation point is
// the jump itself). The radial multiplier exp(-2 T) to 1e-8.
TEST(SaltatedMultipliers, RestoreTheTrivialMultiplierAcrossAJumpOfTheField) {
  const SawtoothOscillator so;
  const VectorField vf = MakeVectorField(so);
  const double w0 = so.w0, c = so.c;
  const double period = std::log((w0 + c * kPi) / (w0 - c * kPi)) / c;
  const auto orbit = [&](int half, CollocationPoints points) {
    return SawtoothOrbit(so, half, points);
  };
  const double ratio = (w0 - c * kPi) / (w0 + c * kPi);
  const auto expect = [&](const PeriodicOrbit& o, double trivial_bound) {
    SCOPED_TRACE(o.ntst());
    const FloquetResult plain = FloquetMultipliers(vf, o, 0, 1e-6, false);
    ASSERT_TRUE(plain.ok) << plain.message;
    const std::complex<double> lost = plain.multipliers[0];
    EXPECT_LT(std::min(std::abs(lost - ratio), std::abs(lost - 1.0 / ratio)), 1e-3)
        << plain.multipliers.transpose();
    const SaltationResult sr = SaltatedMultipliers(vf, o);
    ASSERT_TRUE(sr.floquet.ok) << sr.floquet.message;
    EXPECT_EQ(sr.crossings, 2);
    EXPECT_EQ(sr.saltations, 2);
    EXPECT_EQ(sr.skipped, 0);
    // |f+ - f-| / |f| at the jump: 2 c pi / (w0 + c pi).
    EXPECT_NEAR(sr.largest_jump, 2.0 * c * kPi / (w0 + c * kPi), 1e-6);
    EXPECT_LT(sr.floquet.trivial_distance, trivial_bound) << sr.floquet.multipliers.transpose();
    ASSERT_EQ(sr.floquet.multipliers.size(), 2);
    const double radial = sr.floquet.multipliers[1 - sr.floquet.trivial_index].real();
    EXPECT_NEAR(radial, std::exp(-2.0 * period), 1e-8 * std::exp(-2.0 * period));
  };
  expect(orbit(40, CollocationPoints::kGauss), 1e-6);
  expect(orbit(80, CollocationPoints::kRadau), 1e-5);
  // The convergence on Radau points: halving h divides the error by ~4.
  const double d1 = SaltatedMultipliers(vf, orbit(20, CollocationPoints::kRadau)).floquet.trivial_distance;
  const double d2 = SaltatedMultipliers(vf, orbit(40, CollocationPoints::kRadau)).floquet.trivial_distance;
  EXPECT_GT(d1 / d2, 3.0) << d1 << " " << d2;
}

// One jump, one saltation matrix: where several switching functions change
// sign at the jump (SawtoothWithCoincidentSurfaces), S is applied once, by
// one of the surfaces crossed (each maps f- onto f+), and a function that
// changes sign twice at one time (either side of a mesh point, also across
// tau = 0 = 1) touches its surface there and counts for none. Applied
// once per function instead, the trivial multiplier came out as the
// angular speeds' ratio again, and CVODE bridged both surfaces. (The car's
// orbits through its front wheel's standstill, where the front adhesion
// function vanishes with the wheel's speed, had their trivial multiplier
// 8e-4 off so on meshes with a point at the stop.)
TEST(SaltatedMultipliers, OneSaltationPerJumpWhereSeveralSurfacesMeetIt) {
  const SawtoothWithCoincidentSurfaces model;
  const VectorField vf = MakeVectorField(model);
  const double w0 = model.base.w0, c = model.base.c;
  const double period = std::log((w0 + c * kPi) / (w0 - c * kPi)) / c;
  const PeriodicOrbit o = SawtoothOrbit(model.base, 40, CollocationPoints::kGauss);
  const SaltationResult sr = SaltatedMultipliers(vf, o);
  ASSERT_TRUE(sr.floquet.ok) << sr.floquet.message;
  // y and 2y twice each; the touching function in the two intervals next to
  // each of the two mesh points where y = 0.
  EXPECT_EQ(sr.crossings, 8);
  EXPECT_EQ(sr.saltations, 2);
  EXPECT_EQ(sr.skipped, 0);
  ASSERT_EQ(sr.jumps.size(), 3);
  EXPECT_NEAR(sr.jumps[0], 2.0 * c * kPi / (w0 + c * kPi), 1e-6);  // the first of the tie
  EXPECT_EQ(sr.jumps[1], 0.0);
  EXPECT_EQ(sr.jumps[2], 0.0);
  // As with the jump's own surface alone (RestoreTheTrivialMultiplier...).
  EXPECT_LT(sr.floquet.trivial_distance, 1e-6) << sr.floquet.multipliers.transpose();
  const double radial = sr.floquet.multipliers[1 - sr.floquet.trivial_index].real();
  EXPECT_NEAR(radial, std::exp(-2.0 * period), 1e-8 * std::exp(-2.0 * period));
  // CVODE bridges the one surface that carries the jump, and agrees.
  CvodeOptions co;
  co.rtol = 1e-11;
  co.atol = 1e-13;
  const MonodromyCheck m = CheckMonodromy(vf, o, 1e-6, co);
  EXPECT_TRUE(m.collocation_saltated) << m.message;
  EXPECT_EQ(m.bridged, std::vector<int>{0}) << m.message;
  EXPECT_TRUE(m.agree) << m.message;
}

// Two crossings taken at one mesh point are one jump, though they lie
// farther apart than "one time" (1e-9 of the interval): the field's limits
// f-, f+ there are the same two interpolants' derivatives for both, so a
// second saltation would map f+ again. With y + 1e-8 = 0 crossed 1.5e-7 of
// an interval after the jump's mesh point (within the 1e-6 taken as at
// it), the trivial multiplier was 0.5 off with the two saltations, and is
// 6.4e-8 off with one, as with y alone. (The car's full stop at 530 N m,
// 5 deg: both wheel speeds change sign there 1e-12 apart in tau, more than
// 1e-9 of the short interval next to it; with two saltations its trivial
// multiplier stayed 1.3e-4 off on 2560 intervals.)
TEST(SaltatedMultipliers, CrossingsTakenAtOneMeshPointAreOneJump) {
  const SawtoothWithANearbySurface model;
  const VectorField vf = MakeVectorField(model);
  const PeriodicOrbit o = SawtoothOrbit(model.base, 40, CollocationPoints::kGauss);
  // The second surface's crossing next to the jump (mesh point 40): between
  // 1e-9 and 1e-6 of its interval from it.
  double rel = -1.0;
  for (double t : SwitchingCrossings(vf, o))
    if (t > o.mesh[40] && t < o.mesh[41]) rel = (t - o.mesh[40]) / (o.mesh[41] - o.mesh[40]);
  ASSERT_GT(rel, 1e-9);
  ASSERT_LT(rel, 1e-6);
  const SaltationResult sr = SaltatedMultipliers(vf, o);
  ASSERT_TRUE(sr.floquet.ok) << sr.floquet.message;
  EXPECT_EQ(sr.crossings, 4);
  EXPECT_EQ(sr.saltations, 2);  // one at each mesh point where y = 0
  EXPECT_LT(sr.floquet.trivial_distance, 1e-6) << sr.floquet.multipliers.transpose();
}

// The jump off a mesh point: SawtoothOscillator's exact orbit with the mesh
// point at the jump moved by rel h either way (interpolated onto that mesh),
// on 40 + 40 Gauss intervals, where with the mesh point on the jump the
// saltated trivial multiplier is 6.4e-8 off (RestoreTheTrivialMultiplier...).
// Within 1e-6 h of the mesh point the crossing is taken as at it (f+- from
// the two intervals that meet there): at rel = 3e-8, 2.3e-7 and 2.9e-7 off
// (the error grows like rel; taken inside an interval, 9.3e-6 and 2.0e-6).
// Further inside, f+- come from the neighbouring intervals extrapolated, and
// S is applied at the mesh point nearer the crossing (at the far one, the
// crossing interval's transfer matrix, all of whose collocation points lie
// past the jump, came before S: 3.9e-3 off at rel = 1e-4 after the mesh
// point, 1.5e-2 on 20 + 20 intervals); then 9.3e-6 and 2.0e-6 off, converging
// like h^4 (ratios 13 and 20 from 20 + 20 intervals).
TEST(SaltatedMultipliers, JumpOffAMeshPointIsSaltatedAtTheNearestOne) {
  const SawtoothOscillator so;
  const VectorField vf = MakeVectorField(so);
  const auto trivial = [&](int half, double rel) {
    const PeriodicOrbit o = SawtoothOrbit(so, half, CollocationPoints::kGauss);
    Eigen::VectorXd mesh = o.mesh;
    mesh[half] += rel * (mesh[half + 1] - mesh[half]);
    const SaltationResult sr = SaltatedMultipliers(vf, OrbitOnMesh(o, mesh));
    EXPECT_TRUE(sr.floquet.ok) << sr.floquet.message;
    EXPECT_EQ(sr.saltations, 2);
    return sr.floquet.trivial_distance;
  };
  for (double rel : {3e-8, -3e-8}) EXPECT_LT(trivial(40, rel), 1e-6) << rel;
  for (double rel : {1e-4, -1e-4}) {
    const double d40 = trivial(40, rel), d20 = trivial(20, rel);
    EXPECT_LT(d40, 2e-5) << rel;
    EXPECT_GT(d20 / d40, 8.0) << rel << ": " << d20 << " " << d40;
  }
}

// The CVODE check of such an orbit: the collocation's plain trivial
// multiplier is off (0.52), the saltated one is not, so the check compares
// the saltated multipliers, and CVODE, whose variational equations alone
// would lose the same factor, steps across the crossings of the surface
// where the collocation saw the field jump (y = 0) with the crossings'
// saltation matrices. Both then give the flow's multipliers 1 and exp(-2 T)
// (the closed form), to the tolerance.
TEST(SaltatedMultipliers, MonodromyCheckBridgesTheJumpWithItsSaltationMatrix) {
  const SawtoothOscillator so;
  const VectorField vf = MakeVectorField(so);
  const double period = std::log((so.w0 + so.c * kPi) / (so.w0 - so.c * kPi)) / so.c;
  const PeriodicOrbit o = SawtoothOrbit(so, 80, CollocationPoints::kGauss);
  CvodeOptions co;
  co.rtol = 1e-11;
  co.atol = 1e-13;
  const MonodromyCheck m = CheckMonodromy(vf, o, 1e-6, co);
  EXPECT_TRUE(m.collocation_saltated) << m.message;
  ASSERT_EQ(m.bridged.size(), 1u) << m.message;
  EXPECT_EQ(m.bridged[0], 0);
  EXPECT_GE(m.bridges, 1) << m.message;
  EXPECT_NE(m.message.find("saltation"), std::string::npos) << m.message;
  ASSERT_TRUE(m.integration.ok) << m.message;
  EXPECT_TRUE(m.agree) << m.message;
  ASSERT_EQ(m.integration.multipliers.size(), 2);
  // CVODE's own: the trivial one to 1e-6 (the band's O(1e-7) and the
  // tolerance), the radial one to 1e-6 relative.
  EXPECT_LT(m.integration.trivial_distance, 1e-6) << m.integration.multipliers.transpose();
  const double radial = m.integration.multipliers[1 - m.integration.trivial_index].real();
  EXPECT_NEAR(radial, std::exp(-2.0 * period), 1e-6 * std::exp(-2.0 * period));
}

// A field with a standstill: z = (z1, z2) with z1' = w1 and z2' = c z2 / |z|
// (the direction of z alone near z = 0, so the field is not Lipschitz
// there), driven by the oscillator w' = (-w2, w1), and y' = k z2 / |z|. Its
// orbit z1 = -cos t, z2 = 0, w = (sin t, -cos t), y = 0 (period 2 pi)
// passes through z = 0 at t = pi / 2 and 3 pi / 2, with speed 1 along z1.
// Along it z2' = c z2 / |cos t|: for c < 0 a perturbation of z2 dies at a
// passage, as |t - t_s|^-c, and kicks y by k / |c| times itself (the
// integral of k exp(c G) dG over G = ln(sec t + tan t) from 0 to infinity).
struct StandstillOscillator {
  static constexpr int kDim = 5, kNumParams = 2, kNumSwitching = 0;
  std::vector<VariableInfo> States() const {
    return {{"z1", "1", ""}, {"z2", "1", ""}, {"w1", "1", ""}, {"w2", "1", ""}, {"y", "1", ""}};
  }
  std::vector<VariableInfo> Params() const { return {{"c", "1", ""}, {"k", "1", ""}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, 5>& x, const Vec<T, 2>& p, Vec<T, 5>* dx) const {
    using std::sqrt;
    const T r = sqrt(x[0] * x[0] + x[1] * x[1]);
    if (!(r > 0.0)) return EvalStatus::kUndefined;
    (*dx)[0] = x[2];
    (*dx)[1] = p[0] * x[1] / r;
    (*dx)[2] = -x[3];
    (*dx)[3] = x[2];
    (*dx)[4] = p[1] * x[1] / r;
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, 5>&, const Vec<T, 2>&, Vec<T, 0>*) const {}
  std::vector<MatrixXd> Standstills(const Vec<double, 2>&) const {
    MatrixXd p = MatrixXd::Zero(2, 5);
    p(0, 0) = p(1, 1) = 1.0;
    return {p};
  }
};

// The same field with its standstill declared as two maps, z1 and z2
// apart: both vanish at the passages (z2 all along the orbit).
struct StandstillOscillatorSplit : StandstillOscillator {
  std::vector<MatrixXd> Standstills(const Vec<double, 2>&) const {
    MatrixXd a = MatrixXd::Zero(1, 5), b = MatrixXd::Zero(1, 5);
    a(0, 0) = 1.0;
    b(0, 1) = 1.0;
    return {a, b};
  }
};

// Its exact orbit on `mesh` (c = -3, k = 2).
PeriodicOrbit StandstillOrbit(const VectorXd& mesh) {
  PeriodicOrbit o;
  o.ncol = 4;
  o.points = CollocationPoints::kGauss;
  o.mesh = mesh;
  o.period = 2.0 * kPi;
  o.params.resize(2);
  o.params << -3.0, 2.0;
  o.profile.resize(5, (mesh.size() - 1) * 4 + 1);
  for (int k = 0; k < o.num_nodes(); ++k) {
    const double t = 2.0 * kPi * o.NodeTime(k);
    o.profile.col(k) << -std::cos(t), 0.0, std::sin(t), -std::cos(t), 0.0;
  }
  return o;
}

TEST(StandstillPassages, TransferCollapsesTheTransverseDirectionsWithTheirKick) {
  const VectorField vf = MakeVectorField(StandstillOscillator{});
  const PeriodicOrbit o = StandstillOrbit(UniformMesh(40));
  ASSERT_EQ(vf.Standstills(o.params).size(), 1u);
  const std::vector<StandstillPassage> ps = StandstillPassages(vf, o);
  ASSERT_EQ(ps.size(), 2u);
  const double h = 1.0 / 40;
  for (int i = 0; i < 2; ++i) {
    SCOPED_TRACE(i);
    EXPECT_EQ(ps[i].mesh_point, 10 + 20 * i);
    EXPECT_TRUE(ps[i].collapses) << ps[i].message;
    // |P f| half an interval from the passage: |sin(pi/2 - pi h)|.
    EXPECT_NEAR(ps[i].speed_before, std::cos(kPi * h), 1e-12);
    // M = P N = diag(0, c): the collapse rate c over that speed.
    ASSERT_EQ(ps[i].rates.size(), 1);
    EXPECT_NEAR(ps[i].rates[0].real(), -3.0 / std::cos(kPi * h), 1e-9);
    const MatrixXd& s = ps[i].transfer;
    ASSERT_EQ(s.rows(), 5);
    // z2 is annihilated, in and out (the collapses before and after it),
    // and kicks y by k / |c| = 2/3 in the limit, which S is (N is exact on
    // this orbit, where z2 = 0): to round-off.
    EXPECT_LT(s.row(1).norm(), 1e-12) << s;
    EXPECT_NEAR(s(4, 1), 2.0 / 3.0, 1e-12) << s;
    EXPECT_NEAR(s(4, 4), 1.0, 1e-12) << s;
    // S maps f- onto f+ (the field half an interval either side).
    const double tm = o.mesh[ps[i].mesh_point] - 0.5 * h, tp = o.mesh[ps[i].mesh_point] + 0.5 * h;
    VectorXd fm(5), fp(5);
    ASSERT_EQ(vf.F(o.Evaluate(tm), o.params, &fm), EvalStatus::kOk);
    ASSERT_EQ(vf.F(o.Evaluate(tp), o.params, &fp), EvalStatus::kOk);
    EXPECT_LT((s * fm - fp).norm(), 1e-12 * fp.norm());
  }
  // Graded: 8 halvings either side of each passage, 32 intervals more.
  const PeriodicOrbit g = GradedAtStandstills(o, ps, 8);
  EXPECT_EQ(g.ntst(), 72);
  const std::vector<StandstillPassage> gs = StandstillPassages(vf, StandstillOrbit(g.mesh));
  ASSERT_EQ(gs.size(), 2u);
  const int j = gs[0].mesh_point;
  EXPECT_NEAR(g.mesh[j] - g.mesh[j - 1], h / 256, 1e-15);
  EXPECT_NEAR(g.mesh[j + 1] - g.mesh[j], h / 256, 1e-15);
  EXPECT_THROW(GradedAtStandstills(o, ps, -1), std::invalid_argument);
}

// A map whose z vanishes along the orbit (z2's here) is not passed through
// anywhere: the orbit stays on its zero set. (Where two maps are passed at
// one point they are one standstill, z = Q x with Q a basis of their rows:
// the car's full stop, CarOrbits.Gamma5SteepSegmentOrbitsAgree...)
TEST(StandstillPassages, AMapThatVanishesAlongTheOrbitIsNotPassed) {
  const PeriodicOrbit o = StandstillOrbit(UniformMesh(40));
  const std::vector<StandstillPassage> one =
      StandstillPassages(MakeVectorField(StandstillOscillator{}), o);
  const std::vector<StandstillPassage> two =
      StandstillPassages(MakeVectorField(StandstillOscillatorSplit{}), o);
  ASSERT_EQ(one.size(), 2u);
  ASSERT_EQ(two.size(), 2u);
  for (int i = 0; i < 2; ++i) {
    EXPECT_EQ(one[i].standstill, 0);
    EXPECT_EQ(two[i].standstill, 0);  // z1's map alone
    EXPECT_EQ(two[i].mesh_point, one[i].mesh_point);
    EXPECT_TRUE(two[i].collapses) << two[i].message;
  }
  // z1's map alone has no transverse direction to collapse (M is 1 x 1,
  // its only eigenvalue the arrival's 0): S is the saltation of the field
  // alone, and z2 is not annihilated.
  EXPECT_EQ(two[0].rates.size(), 0);
  EXPECT_GT(two[0].transfer.col(1).norm(), 0.5);
}

// The monodromy across the passages. Gauss points resolve z2' = c z2 /
// |cos t| here (the plain multipliers: four at 1 to 1e-12, z2's below
// 1e-12). With the transfers (taken: the saltation matrices alone, none
// here, do not give a trivial multiplier ten times closer to 1) the moduli
// are the same, z2's at round-off (S annihilates it), and CVODE carried
// across the passages by the same transfers agrees.
TEST(StandstillPassages, MonodromyWithTheTransfersAgreesWithCvodeCarriedAcross) {
  const VectorField vf = MakeVectorField(StandstillOscillator{});
  const PeriodicOrbit o = StandstillOrbit(UniformMesh(40));
  const PeriodicOrbit g = StandstillOrbit(GradedAtStandstills(o, StandstillPassages(vf, o), 8).mesh);
  const FloquetResult plain = FloquetMultipliers(vf, g, 0, 1e-6, false);
  ASSERT_TRUE(plain.ok) << plain.message;
  ASSERT_EQ(plain.multipliers.size(), 5);
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(std::abs(plain.multipliers[i]), 1.0, 1e-12);
  EXPECT_LT(std::abs(plain.multipliers[4]), 1e-12);
  const SaltationResult sr = SaltatedMultipliers(vf, g);
  ASSERT_TRUE(sr.floquet.ok) << sr.floquet.message;
  EXPECT_EQ(sr.passages.size(), 2u);
  EXPECT_EQ(sr.standstills, 2);
  ASSERT_EQ(sr.floquet.multipliers.size(), 5);
  // The moduli: four at 1 to round-off, z2's at round-off. (The
  // oscillator's pair turns by 1.7e-3 rad: S takes the rotation over the
  // intervals next to the passages, 2 x 2 / 10240 of the period, as its
  // limit, the first-order error CVODE shares through the same S.)
  for (int i = 0; i < 4; ++i)
    EXPECT_NEAR(std::abs(sr.floquet.multipliers[i]), 1.0, 1e-12) << sr.floquet.multipliers.transpose();
  EXPECT_LT(std::abs(sr.floquet.multipliers[4]), 1e-15) << sr.floquet.multipliers.transpose();
  const MonodromyCheck m = CheckMonodromy(vf, g);
  EXPECT_EQ(m.standstills, 2) << m.message;
  EXPECT_TRUE(m.collocation_saltated) << m.message;
  EXPECT_TRUE(m.agree) << m.message;
  EXPECT_LE(m.matrix_difference, 1e-7) << m.message;
}

}  // namespace
}  // namespace vbif

namespace vbif {
namespace {

// The product eigensolver against a closed form: K factors exp(h A) of one
// matrix A = S diag-block(lambda) S^-1 (real eigenvalues 0.3, 0, -0.2 and the
// pair -0.5 +- 1.3 i), so that the product exp(K h A) has the eigenvalues
// exp(K h lambda): with K h = 100 they span e^30 ~ 1e13 down to e^-50 ~ 2e-22.
// Forming the product loses everything below eps e^30 ~ 2e-3 (shown); the
// product solver keeps each to the factors' rounding, ~1e-12 relative after
// K = 200 factors.
TEST(PeriodicProductEigenvalues, SpreadMultipliersOfAMatrixExponential) {
  const int n = 5, kf = 200;
  const double h = 100.0 / kf;
  // exp(h B) of the block-diagonal B in closed form.
  Eigen::MatrixXd e = Eigen::MatrixXd::Zero(n, n);
  const double lam[3] = {0.3, 0.0, -0.2};
  for (int i = 0; i < 3; ++i) e(i, i) = std::exp(h * lam[i]);
  const double a = -0.5, w = 1.3;
  e(3, 3) = e(4, 4) = std::exp(h * a) * std::cos(h * w);
  e(3, 4) = -std::exp(h * a) * std::sin(h * w);
  e(4, 3) = -e(3, 4);
  Eigen::MatrixXd s(n, n);
  s << 1.0, 0.2, -0.3, 0.1, 0.0, 0.1, 1.0, 0.2, 0.0, -0.2, 0.0, 0.3, 1.0, 0.1, 0.1, 0.2, 0.0, 0.1,
      1.0, 0.3, -0.1, 0.1, 0.0, 0.2, 1.0;
  const Eigen::MatrixXd m = s * e * s.inverse();
  const std::vector<Eigen::MatrixXd> factors(kf, m);
  const ProductEigenvalues pe = PeriodicProductEigenvalues(factors);
  ASSERT_TRUE(pe.converged);
  std::vector<std::complex<double>> exact = {
      std::exp(100.0 * 0.3), 1.0, std::exp(100.0 * -0.2),
      std::exp(std::complex<double>(100.0 * a, 100.0 * w)),
      std::exp(std::complex<double>(100.0 * a, -100.0 * w))};
  for (const auto& ex : exact) {
    double best = 1e300;
    for (Eigen::Index i = 0; i < pe.values.size(); ++i)
      best = std::min(best, std::abs(pe.values[i] - ex) / std::abs(ex));
    EXPECT_LT(best, 1e-10) << ex;
  }
  // The plain product loses the small ones.
  Eigen::MatrixXd p = Eigen::MatrixXd::Identity(n, n);
  for (const auto& f : factors) p = f * p;
  Eigen::EigenSolver<Eigen::MatrixXd> es(p, false);
  double worst = 0.0;
  const std::complex<double> small = exact[2];
  double best = 1e300;
  for (Eigen::Index i = 0; i < n; ++i) best = std::min(best, std::abs(es.eigenvalues()[i] - small) / std::abs(small));
  worst = best;
  EXPECT_GT(worst, 1e-3);
  EXPECT_THROW(PeriodicProductEigenvalues({}), std::invalid_argument);
}

// The solver is compiled for fixed sizes 2..6 and for any other n
// (dynamic matrices): both against the closed form, n = 4 and n = 7, with
// 100 factors exp(h A), A = S diag(0.3 - 0.1 i) S^-1, the product's
// eigenvalues exp(100 (0.3 - 0.1 i)) spanning e^30 down to e^-30 (n = 7),
// each to 1e-10 relative as above.
// Triangular factors [[a, 0], [b, c]] with a = 0.9626, c = 0.0215: the
// product of K = 10 has the eigenvalues a^K = 0.683 and c^K = 2.1e-17
// exactly, whatever b. The subspace iteration separates them in a cycle or
// two; taken as one 2 x 2 block the assembled product gave c^K with a
// relative error of 1e-4, 9 % and 91 % for b = 0.01, 0.3 and 3 (eps |a^K| /
// c^K ~ 7). Each factor is exact in floating point and triangular, so both
// products keep ~K eps relative: 1e-12 is a bound with margin.
TEST(PeriodicProductEigenvalues, WidelySpreadRealPairOfTriangularFactors) {
  const double a = 0.9626, c = 0.0215;
  for (const double b : {0.0, 0.01, 0.3, 3.0}) {
    std::vector<MatrixXd> factors(10, MatrixXd(2, 2));
    for (MatrixXd& f : factors) f << a, 0.0, b, c;
    const ProductEigenvalues pe = PeriodicProductEigenvalues(factors);
    ASSERT_TRUE(pe.converged);
    ASSERT_EQ(pe.values.size(), 2);
    EXPECT_NEAR(pe.values[0].real() / std::pow(a, 10), 1.0, 1e-12) << b;
    EXPECT_NEAR(pe.values[1].real() / std::pow(c, 10), 1.0, 1e-12) << b;
    EXPECT_EQ(pe.values[0].imag(), 0.0);
    EXPECT_EQ(pe.values[1].imag(), 0.0);
  }
}

TEST(PeriodicProductEigenvalues, FixedAndDynamicSizesAgainstTheClosedForm) {
  for (int n : {4, 7}) {
    const int kf = 100;
    const double h = 100.0 / kf;
    Eigen::MatrixXd e = Eigen::MatrixXd::Zero(n, n), s = Eigen::MatrixXd::Identity(n, n);
    for (int i = 0; i < n; ++i) {
      e(i, i) = std::exp(h * (0.3 - 0.1 * i));
      for (int j = 0; j < n; ++j)
        if (j != i) s(i, j) = 0.1 * std::sin(1.0 + i + 2.0 * j);
    }
    const Eigen::MatrixXd m = s * e * s.inverse();
    const ProductEigenvalues pe = PeriodicProductEigenvalues(std::vector<Eigen::MatrixXd>(kf, m));
    ASSERT_TRUE(pe.converged) << "n = " << n;
    ASSERT_EQ(pe.values.size(), n);
    for (int i = 0; i < n; ++i) {
      const double ex = std::exp(100.0 * (0.3 - 0.1 * i));
      double best = 1e300;
      for (Eigen::Index k = 0; k < pe.values.size(); ++k)
        best = std::min(best, std::abs(pe.values[k] - ex) / ex);
      EXPECT_LT(best, 1e-10) << "n = " << n << ", exp(100 lambda_" << i << ") = " << ex;
    }
  }
}


// The planar normal form, undefined (EvalStatus::kUndefined) for mu in
// [0.22, 0.31): a step from below the gap that succeeds lands beyond
// p_max = 0.3, and the location of the bound then starts with a corrector
// trial inside the gap, which fails.
struct GappedNormalForm : HopfNormalForm {
  template <class T>
  EvalStatus Rhs(const Vec<T, 2>& x, const Vec<T, 1>& p, Vec<T, 2>* dx) const {
    if (p[0] >= 0.22 && p[0] < 0.31) return EvalStatus::kUndefined;
    return HopfNormalForm::Rhs(x, p, dx);
  }
};

// The Hopf normal form, undefined beyond mu = 0.1 while `armed`: a barrier
// that every step across fails on, down to ds_min, as long as it stands.
struct TrappedNormalForm : HopfNormalForm {
  std::shared_ptr<bool> armed = std::make_shared<bool>(true);
  template <class T>
  EvalStatus Rhs(const Vec<T, 2>& x, const Vec<T, 1>& p, Vec<T, 2>* dx) const {
    if (*armed && p[0] > 0.1) return EvalStatus::kUndefined;
    return HopfNormalForm::Rhs(x, p, dx);
  }
};

// PeriodicOptions::max_backtracks: a step that fails below ds_min resumes
// from backtrack_steps accepted points back, with a shorter step, and the
// discarded points are replaced. The observer disarms the barrier when it
// first sees a step number repeat (the resumed path), so that the first
// approach fails and the second gets through: without backtracking the run
// stops at the barrier; with it the branch reaches p_max, one backtrack is
// recorded, and the branch kept is one consistent path (steps numbered
// 0, 1, 2, ..., arclength and mu increasing, every orbit the exact circle).
TEST(PeriodicOrbits, StepBelowDsMinBacktracksAndResumesWithAShorterStep) {
  for (int backtracks : {0, 3}) {
    const TrappedNormalForm nf;
    const VectorField vf = MakeVectorField(nf);
    const HopfResult h = NormalFormHopf(vf, Eigen::Vector2d(0.0, 0.0));
    ASSERT_EQ(h.status, HopfStatus::kConverged) << h.message;
    PeriodicOptions o = NormalFormOptions();
    o.detect_nonsmooth = false;
    o.max_backtracks = backtracks;
    int last_step = -1;
    const auto observer = [&](const OrbitPoint& p) {
      if (p.step <= last_step) *nf.armed = false;
      last_step = p.step;
      return true;
    };
    const PeriodicResult r = ContinueOrbitsFromHopf(vf, h, o, observer);
    if (backtracks == 0) {
      EXPECT_EQ(r.status, ContinuationStatus::kStepTooSmall) << r.message;
      EXPECT_TRUE(r.diagnostics.backtracks.empty());
      EXPECT_LT(r.branch.points.back().param, 0.1);
      EXPECT_GT(r.branch.points.back().param, 0.1 - 1e-6);
      continue;
    }
    ASSERT_EQ(r.status, ContinuationStatus::kReachedPMax) << r.message;
    ASSERT_EQ(r.diagnostics.backtracks.size(), 1u);
    EXPECT_NE(r.diagnostics.backtracks[0].find("step below ds_min"), std::string::npos)
        << r.diagnostics.backtracks[0];
    EXPECT_NE(r.diagnostics.backtracks[0].find("resumed from step"), std::string::npos);
    EXPECT_FALSE(*nf.armed);
    const auto& pts = r.branch.points;
    ASSERT_GT(pts.size(), 10u);
    for (size_t i = 1; i < pts.size(); ++i) {
      EXPECT_EQ(pts[i].step, pts[i - 1].step + 1) << "point " << i;
      EXPECT_GT(pts[i].s, pts[i - 1].s) << "point " << i;
      EXPECT_GT(pts[i].param, pts[i - 1].param) << "point " << i;
    }
    for (const OrbitPoint& p : pts) EXPECT_NEAR(p.amplitude, std::sqrt(p.param), 1e-8);
    EXPECT_EQ(pts.back().param, 0.2);
  }
}

// A run that never fails below ds_min is the same bit for bit with and
// without backtracking (the checkpoints it keeps have no effect on the path).
TEST(PeriodicOrbits, BacktrackingLeavesARunWithoutFailuresUnchanged) {
  const HopfNormalForm nf;
  const VectorField vf = MakeVectorField(nf);
  const HopfResult h = NormalFormHopf(vf, Eigen::Vector2d(0.0, 0.0));
  ASSERT_EQ(h.status, HopfStatus::kConverged) << h.message;
  PeriodicResult r[2];
  for (int i = 0; i < 2; ++i) {
    PeriodicOptions o = NormalFormOptions();
    o.max_backtracks = i == 0 ? 0 : 3;
    o.adapt_every = 2;
    r[i] = ContinueOrbitsFromHopf(vf, h, o);
    ASSERT_EQ(r[i].status, ContinuationStatus::kReachedPMax) << r[i].message;
  }
  ASSERT_EQ(r[1].branch.points.size(), r[0].branch.points.size());
  for (size_t i = 0; i < r[0].branch.points.size(); ++i) {
    EXPECT_EQ(r[1].branch.points[i].param, r[0].branch.points[i].param);
    EXPECT_EQ(r[1].branch.points[i].orbit.profile, r[0].branch.points[i].orbit.profile);
  }
  EXPECT_EQ(r[1].diagnostics.corrector_solves, r[0].diagnostics.corrector_solves);
}

TEST(PeriodicOrbits, FailedFirstTrialLocatingTheParameterBoundIsNotACrash) {
  // Regression: the bound location's first trial failing left its State
  // empty, and Runner::Run read its parameter (u[size - 1] of an empty
  // vector: a segfault in the 5-DoF car's run at gamma = 10 deg). Now the
  // step is halved, as for any failed location.
  const VectorField vf = MakeVectorField(GappedNormalForm{});
  const HopfResult h = NormalFormHopf(vf, Eigen::Vector2d(0.0, 0.0));
  ASSERT_EQ(h.status, HopfStatus::kConverged) << h.message;
  PeriodicOptions o;
  o.param_index = 0;
  o.ntst = 20;
  o.ds = 0.02;
  o.ds_max = 0.5;
  o.ds_min = 1e-4;
  o.step_grow = 3.0;
  o.target_iterations = 10;
  o.max_newton_iterations = 20;
  o.max_angle = 3.0;
  o.p_max = 0.3;
  o.detect_nonsmooth = false;
  const PeriodicResult r = ContinueOrbitsFromHopf(vf, h, o);
  EXPECT_TRUE(r.status == ContinuationStatus::kStepTooSmall ||
              r.status == ContinuationStatus::kReachedPMax)
      << r.message;
  ASSERT_FALSE(r.branch.points.empty());
  for (const OrbitPoint& p : r.branch.points) {
    EXPECT_TRUE(p.param < 0.22 || std::abs(p.param - 0.3) < 1e-9) << p.param;
    EXPECT_LE(p.param, 0.3 + 1e-12);
  }
}

// The one-sided multipliers of a point whose own are not resolved
// (CompareOneSided): the non-trivial ones matched whatever their order, the
// difference relative to max(1, |mu|); the trivial ones (1 on both sides)
// not compared, the larger distance from 1 kept. Values built by hand:
// agreeing sides give their means, a multiplier leaving the circle between
// the sides is a jump, a missing side no limit.
TEST(OneSidedMultipliers, AgreeingSidesGiveTheirMeanAndAJumpIsNoLimit) {
  using C = std::complex<double>;
  Eigen::VectorXcd before(5), after(5);
  before << C(1.0 - 1e-8), C(3.0), C(0.5, 0.2), C(0.5, -0.2), C(1e-20);
  // Permuted, and 3.0 off by 2e-6: 6.7e-7 relative to |mu| = 3.
  after << C(1.0 + 1e-8), C(0.5, -0.2 + 1e-9), C(-1e-20), C(3.0 + 2e-6), C(0.5, 0.2);
  const OneSidedMultipliers a = CompareOneSided(before, after, 1e-6, 1e-6);
  EXPECT_TRUE(a.agree) << a.message;
  EXPECT_NEAR(a.difference, 2e-6 / 3.0, 1e-12);
  ASSERT_TRUE(a.limit.ok);
  ASSERT_EQ(a.limit.multipliers.size(), 5);
  // Sorted by modulus, the trivial one tracked: 3, 1, the pair, ~0.
  EXPECT_NEAR(std::abs(a.limit.multipliers[0] - C(3.0 + 1e-6)), 0.0, 1e-12);
  EXPECT_EQ(a.limit.trivial_index, 1);
  EXPECT_NEAR(a.limit.trivial_distance, 1e-8, 1e-15);
  EXPECT_NEAR(a.limit.multipliers[1].real(), 1.0, 1e-15);  // the means'
  // A trivial multiplier off by 4e-4 on one side (a transfer's error) is
  // no jump: kept as the limit's trivial distance.
  Eigen::VectorXcd off = after;
  off[0] = C(1.0 + 4e-4);
  const OneSidedMultipliers o = CompareOneSided(before, off, 1e-6, 1e-6);
  EXPECT_TRUE(o.agree) << o.message;
  EXPECT_NEAR(o.difference, a.difference, 1e-15);
  EXPECT_NEAR(o.limit.trivial_distance, 4e-4, 1e-15);
  EXPECT_NEAR(std::abs(a.limit.multipliers[2].imag()), 0.2, 1e-9);
  EXPECT_NEAR(a.limit.multipliers[2].real(), 0.5, 1e-15);
  EXPECT_NEAR(a.limit.multipliers[2].imag(), -a.limit.multipliers[3].imag(), 1e-9);
  EXPECT_LT(std::abs(a.limit.multipliers[4]), 1e-19);
  EXPECT_EQ(a.limit.n_unstable, 1);  // 3, not the trivial one
  EXPECT_NE(a.message.find("agree to"), std::string::npos) << a.message;
  EXPECT_NE(a.message.find("n_unstable 1"), std::string::npos) << a.message;

  // The pair leaves the unit circle between the sides: a jump, no limit.
  Eigen::VectorXcd jumped = after;
  jumped[4] = C(1.1, 0.5);
  const OneSidedMultipliers j = CompareOneSided(before, jumped, 1e-6, 1e-6);
  EXPECT_FALSE(j.agree);
  EXPECT_FALSE(j.limit.ok);
  EXPECT_GT(j.difference, 0.5);
  EXPECT_NE(j.message.find("jump"), std::string::npos) << j.message;
  // The trivial one is the first on each side: with 3.0 first there, 3.0
  // on this side is matched with the other's 1 and differs by 2/3
  // (relative to 3; matched greedily over all five they would agree).
  Eigen::VectorXcd swapped = after;
  std::swap(swapped[0], swapped[3]);
  const OneSidedMultipliers w = CompareOneSided(before, swapped, 1e-6, 1e-6);
  EXPECT_NEAR(w.difference, 2.0 / 3.0, 1e-5);
  EXPECT_FALSE(w.agree);

  // A side missing or of another size: no limit, and the message says so.
  const OneSidedMultipliers m = CompareOneSided(before, Eigen::VectorXcd(), 1e-6, 1e-6);
  EXPECT_FALSE(m.agree);
  EXPECT_TRUE(std::isinf(m.difference));
  EXPECT_NE(m.message.find("only the side before it"), std::string::npos) << m.message;
  EXPECT_FALSE(CompareOneSided(before, before.head(4), 1e-6, 1e-6).agree);
  Eigen::VectorXcd bad = before;
  bad[2] = C(std::numeric_limits<double>::quiet_NaN());
  EXPECT_NE(CompareOneSided(bad, after, 1e-6, 1e-6).message.find("only the side after it"),
            std::string::npos);
  EXPECT_THROW(CompareOneSided(before, after, 0.0, 1e-6), std::invalid_argument);
}

}  // namespace
}  // namespace vbif
