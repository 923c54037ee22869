#include "vbif/vehicle/steady_state.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <sstream>
#include <stdexcept>

#include "vbif/continuation/mdbm.h"
#include "vbif/core/eigen_instances.h"
#include "vbif/core/kinsol.h"
#include "vbif/core/newton.h"
#include "vbif/core/vector_field.h"

namespace vbif::vehicle {
namespace {

std::vector<BoxRange> MergeBox(const std::vector<BoxRange>& defaults,
                               const std::vector<BoxRange>& user) {
  std::vector<BoxRange> box = defaults;
  for (const BoxRange& u : user) {
    auto it = std::find_if(box.begin(), box.end(), [&](const BoxRange& b) { return b.name == u.name; });
    if (it == box.end()) {
      std::string names;
      for (const auto& b : defaults) names += (names.empty() ? "" : ", ") + b.name;
      throw std::invalid_argument("box: unknown state '" + u.name + "' (expected one of " + names +
                                  ")");
    }
    if (!std::isfinite(u.lower) || !std::isfinite(u.upper))
      throw std::invalid_argument("box: " + u.name + " bounds must be finite");
    if (!(u.lower < u.upper)) {
      std::ostringstream os;
      os << "box: " << u.name << " interval " << u.lower << ":" << u.upper
         << (u.lower == u.upper ? " is empty" : " is inverted");
      throw std::invalid_argument(os.str());
    }
    *it = u;
  }
  return box;
}

// Eigenvalues sorted by decreasing real part, then imaginary part.
Eigen::VectorXcd SortedEigenvalues(const Eigen::MatrixXd& a) {
  Eigen::EigenSolver<Eigen::MatrixXd> es(a, /*computeEigenvectors=*/false);
  Eigen::VectorXcd ev = es.eigenvalues();
  std::vector<std::complex<double>> v(ev.data(), ev.data() + ev.size());
  std::sort(v.begin(), v.end(), [](auto x, auto y) {
    return x.real() != y.real() ? x.real() > y.real() : x.imag() > y.imag();
  });
  for (size_t i = 0; i < v.size(); ++i) ev[static_cast<int>(i)] = v[i];
  return ev;
}

int CountUnstable(const Eigen::VectorXcd& ev, double tol) {
  int n = 0;
  for (int i = 0; i < ev.size(); ++i) n += ev[i].real() > tol;
  return n;
}

// Residual, eigenvalues of the exact J_x and the unstable count at (x, p).
template <Model M>
void Linearize(const M& model, const Vec<double, M::kDim>& x, const Vec<double, M::kNumParams>& p,
               double tol_stability, SteadyState* s) {
  Vec<double, M::kDim> f;
  Eigen::Matrix<double, M::kDim, M::kDim> jx;
  if (ModelJacobian(model, x, p, &f, &jx, nullptr) != EvalStatus::kOk) return;
  s->residual = f.cwiseAbs().maxCoeff();
  s->eigenvalues = SortedEigenvalues(jx);
  s->n_unstable = CountUnstable(s->eigenvalues, tol_stability);
}

// Map from the MDBM coordinates y = (v, sigma, omega, Sx_r) to the 5-D state.
Vec<double, 5> StateFromSearch5(const SingleTrack5& car, const double* y, double cg, double sg) {
  const VehicleParams& vp = car.params();
  Vec<double, 5> x;
  x[0] = y[0];
  x[1] = y[1];
  x[2] = y[2];
  x[3] = y[0] / (vp.r * (1.0 - y[3]));
  x[4] = (y[0] * cg + (y[1] + vp.q * y[2]) * sg) / vp.r;
  return x;
}

// Runs MDBM on `f` (search coordinates, box) with `polish` mapping a
// candidate to a polished root in search coordinates.
SteadyResult RunSearch(const std::vector<BoxRange>& box, const std::vector<int>& grid, int depth,
                       const MdbmFunction& f, const MdbmPolishFn& polish) {
  const int n = static_cast<int>(box.size());
  MdbmOptions mo;
  mo.lower.resize(n);
  mo.upper.resize(n);
  for (int i = 0; i < n; ++i) {
    mo.lower[i] = box[i].lower;
    mo.upper[i] = box[i].upper;
  }
  mo.grid_points = grid;
  mo.refinements = depth;
  const MdbmResult mr = FindRootsMdbm(f, polish, mo);
  SteadyResult res;
  res.evaluations = mr.diagnostics.function_evaluations;
  res.candidates = mr.diagnostics.candidates;
  res.seconds = mr.diagnostics.wall_time;
  if (mr.status != MdbmStatus::kOk) {
    res.status = SteadyStatus::kTooManyCells;
    res.message = mr.message;
  }
  for (const MdbmRoot& r : mr.roots) {
    if (!r.polished) continue;
    SteadyState st;
    st.x = r.x;  // search coordinates; the callers map them to states
    st.residual = r.residual_norm;
    res.states.push_back(st);
  }
  return res;
}

NewtonResult Polish(const ResidualFn& fn, const Eigen::VectorXd& x0, Polisher polisher) {
  return polisher == Polisher::kKinsol ? SolveKinsol(fn, x0) : SolveNewton(fn, x0);
}

}  // namespace

const char* ToString(SteadyType t) {
  switch (t) {
    case SteadyType::kCornering: return "cornering";
    case SteadyType::kDonut: return "donut";
    case SteadyType::kDrifting: return "drifting";
    case SteadyType::kOther: return "other";
  }
  return "other";
}

SteadyType Classify(bool saturated_rear, bool saturated_front, double omega, double gamma) {
  if (!saturated_rear && !saturated_front) return SteadyType::kCornering;
  if (saturated_rear && !saturated_front) {
    if (omega * gamma > 0.0) return SteadyType::kDonut;
    if (omega * gamma < 0.0) return SteadyType::kDrifting;
  }
  return SteadyType::kOther;
}

std::vector<BoxRange> EffectiveBox5(const SteadyOptions& opts, double md) {
  const std::vector<BoxRange> defaults = {
      {"v", 0.5, 40.0},
      {"sigma", -15.0, 15.0},
      {"omega", -4.0, 4.0},
      // F_x,r has the sign of S_x,r, and F_x,r = Md/r in a steady state.
      md >= 0.0 ? BoxRange{"Sx_r", -0.02, 0.99} : BoxRange{"Sx_r", -10.0, 0.02}};
  return MergeBox(defaults, opts.box);
}

std::vector<BoxRange> EffectiveBox25(const SteadyOptions& opts) {
  return MergeBox({{"sigma", -15.0, 15.0}, {"omega", -4.0, 4.0}}, opts.box);
}

SteadyState DescribeTires5(const SingleTrack5& car, const Eigen::VectorXd& x, double gamma,
                           double md) {
  SteadyState s;
  s.x = x;
  const Vec<double, 5> xs = x;
  const Vec<double, 2> p(gamma, md);
  const Wheels5<double> w = car.EvalWheels<double>(xs, p);
  const double rr = std::abs(w.roll_r), rf = std::abs(w.roll_f);
  s.Sx_r = rr > 0 ? (w.roll_r - w.vx_r) / rr : 0.0;
  s.Sy_r = rr > 0 ? -w.vy_r / rr : 0.0;
  s.Sx_f = rf > 0 ? (w.roll_f - w.vx_f) / rf : 0.0;
  s.Sy_f = rf > 0 ? -w.vy_f / rf : 0.0;
  s.saturated_rear = w.rear.total_sliding;
  s.saturated_front = w.front.total_sliding;
  s.type = Classify(s.saturated_rear, s.saturated_front, x[2], gamma);
  return s;
}

SteadyState Describe5(const SingleTrack5& car, const Eigen::VectorXd& x, double gamma, double md,
                      double tol_stability) {
  SteadyState s = DescribeTires5(car, x, gamma, md);
  Linearize(car, Vec<double, 5>(x), Vec<double, 2>(gamma, md), tol_stability, &s);
  return s;
}

SteadyState DescribeTires25(const SingleTrack25& car, const Eigen::VectorXd& x, double gamma,
                            double v) {
  SteadyState s;
  s.x = x;
  const Vec<double, 2> xs = x;
  const Vec<double, 2> p(gamma, v);
  const Wheels25<double> w = car.EvalWheels<double>(xs, p);
  s.Sy_r = std::tan(w.alpha_r);
  s.Sy_f = std::tan(w.alpha_f);
  Vec<double, 2> h;
  car.Switching<double>(xs, p, &h);
  s.saturated_rear = h[0] > 0.0;
  s.saturated_front = h[1] > 0.0;
  s.type = Classify(s.saturated_rear, s.saturated_front, x[1], gamma);
  return s;
}

SteadyState Describe25(const SingleTrack25& car, const Eigen::VectorXd& x, double gamma, double v,
                       double tol_stability) {
  SteadyState s = DescribeTires25(car, x, gamma, v);
  Linearize(car, Vec<double, 2>(x), Vec<double, 2>(gamma, v), tol_stability, &s);
  return s;
}

SteadyResult FindSteadyStates5(const SingleTrack5& car, double gamma, double md,
                               const SteadyOptions& opts) {
  if (!std::isfinite(gamma) || !std::isfinite(md))
    throw std::invalid_argument("steady states: gamma and Md must be finite");
  const std::vector<BoxRange> box = EffectiveBox5(opts, md);
  const Vec<double, 2> p(gamma, md);
  // Residual in the search coordinates: the v, sigma, omega and Omega_r rows of
  // eq (7) at the state with S_x,f = 0 (the Omega_f row then vanishes).
  const double cg = std::cos(gamma), sg = std::sin(gamma);
  auto f = [&car, cg, sg, p](Eigen::Ref<const Eigen::VectorXd> y, Eigen::Ref<Eigen::VectorXd> out) {
    if (!(y[3] < 1.0)) return false;
    const Vec<double, 5> x = StateFromSearch5(car, y.data(), cg, sg);
    Vec<double, 5> dx;
    if (car.Rhs<double>(x, p, cg, sg, &dx) != EvalStatus::kOk) return false;
    out = dx.head<4>();
    return true;
  };
  const ResidualFn full = ModelResidual(car, p);
  const double r = car.params().r;
  // Newton on the full 5-D system, reported back in search coordinates.
  const MdbmPolishFn polish = [&](const Eigen::VectorXd& y) {
    NewtonResult nr =
        Polish(full, Eigen::VectorXd(StateFromSearch5(car, y.data(), cg, sg)), opts.polisher);
    if (nr.converged()) {
      const Eigen::VectorXd x = nr.x;
      nr.x.resize(4);
      nr.x << x[0], x[1], x[2], 1.0 - x[0] / (r * x[3]);
    }
    return nr;
  };
  // Default grid: 16 nodes in v, sigma, omega and 10 in Sx_r, whose range is
  // narrower relative to the features of the residual.
  const std::vector<int> grid = !opts.grid_points.empty() ? opts.grid_points
                                : opts.grid > 0          ? std::vector<int>(4, opts.grid)
                                                         : std::vector<int>{16, 16, 16, 10};
  SteadyResult res = RunSearch(box, grid, opts.depth, f, polish);
  for (SteadyState& st : res.states)
    st.x = Eigen::VectorXd(StateFromSearch5(car, st.x.data(), cg, sg));
  for (SteadyState& s : res.states) {
    const double resid = s.residual;
    s = Describe5(car, s.x, gamma, md, opts.tol_stability);
    s.residual = resid;
  }
  return res;
}

SteadyResult FindSteadyStates25(const SingleTrack25& car, double gamma, double v,
                                const SteadyOptions& opts) {
  if (!std::isfinite(gamma) || !(v > 0.0) || !std::isfinite(v))
    throw std::invalid_argument("steady states: gamma must be finite and v positive");
  const std::vector<BoxRange> box = EffectiveBox25(opts);
  const Vec<double, 2> p(gamma, v);
  auto f = [&car, p](Eigen::Ref<const Eigen::VectorXd> y, Eigen::Ref<Eigen::VectorXd> out) {
    Vec<double, 2> dx;
    if (car.Rhs<double>(Vec<double, 2>(y[0], y[1]), p, &dx) != EvalStatus::kOk) return false;
    out = dx;
    return true;
  };
  const ResidualFn full = ModelResidual(car, p);
  const MdbmPolishFn polish = [&](const Eigen::VectorXd& y) {
    return Polish(full, y, opts.polisher);
  };
  const std::vector<int> grid = !opts.grid_points.empty()
                                    ? opts.grid_points
                                    : std::vector<int>(2, opts.grid > 0 ? opts.grid : 40);
  SteadyResult res = RunSearch(box, grid, opts.depth, f, polish);
  for (SteadyState& s : res.states) {
    const double resid = s.residual;
    s = Describe25(car, s.x, gamma, v, opts.tol_stability);
    s.residual = resid;
  }
  return res;
}

}  // namespace vbif::vehicle
