#include "vbif/tire/exact.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <utility>

#include "vbif/core/cvode.h"

namespace vbif::tire {
namespace {

// The sliding-region problem in tau (distance from the leading edge), with
// f_slid(tau) = c tau (2a - tau), c = 3 mu Fz / (4 a^3), (B16).
struct SlideProblem {
  double sx, sy, kx, ky, a, c;

  double F(double tau) const { return c * tau * (2.0 * a - tau); }
  double Fp(double tau) const { return c * (2.0 * a - 2.0 * tau); }

  // dtheta/dtau: (B27) on the invariant manifold (B28) of (B30).
  double Dtheta(double tau, double th) const {
    const double cs = std::cos(th), sn = std::sin(th);
    const double num = sy * cs - sx * sn + Fp(tau) * sn * cs * (1.0 / kx - 1.0 / ky);
    const double den = F(tau) * (cs * cs / ky + sn * sn / kx);
    return num / den;
  }
  double DdthetaDtheta(double tau, double th) const {
    const double cs = std::cos(th), sn = std::sin(th), kd = 1.0 / kx - 1.0 / ky;
    const double num = sy * cs - sx * sn + Fp(tau) * sn * cs * kd;
    const double dnum = -sy * sn - sx * cs + Fp(tau) * (cs * cs - sn * sn) * kd;
    const double den = F(tau) * (cs * cs / ky + sn * sn / kx);
    const double dden = F(tau) * 2.0 * sn * cs * kd;
    return (dnum * den - num * dden) / (den * den);
  }
  // Sliding speed of the tip along the friction force, divided by |r Omega|:
  // (cos th, sin th) . (S - d(xi, eta)/dtau), see (B6), (B25).
  double SlidingSpeed(double tau, double th) const {
    const double cs = std::cos(th), sn = std::sin(th), f = F(tau), fp = Fp(tau);
    const double dth = Dtheta(tau, th);
    const double dxi = (fp * cs - f * sn * dth) / kx;
    const double deta = (fp * sn + f * cs * dth) / ky;
    return cs * (sx - dxi) + sn * (sy - deta);
  }
  // Integrals of f_slid and of (a - tau) f_slid from 0 to tau.
  double IntF(double tau) const { return c * (a * tau * tau - tau * tau * tau / 3.0); }
  double IntMF(double tau) const {
    const double t2 = tau * tau;
    return c * (a * a * t2 - a * t2 * tau + t2 * t2 / 4.0);
  }
};

void Validate(const TireParams& tp, double fz, double sx, double sy, const ExactOptions& opt) {
  if (!(std::isfinite(fz) && fz > 0.0)) throw std::invalid_argument("exact tire: Fz must be finite and > 0");
  if (!std::isfinite(sx) || !std::isfinite(sy))
    throw std::invalid_argument("exact tire: slips Sx, Sy must be finite");
  const bool ok_params = std::isfinite(tp.kx) && tp.kx > 0.0 && std::isfinite(tp.ky) && tp.ky > 0.0 &&
                         std::isfinite(tp.a) && tp.a > 0.0 && std::isfinite(tp.mu0) && tp.mu0 > 0.0 &&
                         std::isfinite(tp.mu) && tp.mu > 0.0 && tp.mu <= tp.mu0;
  if (!ok_params)
    throw std::invalid_argument("exact tire: need kx, ky, a, mu0 > 0 and 0 < mu <= mu0");
  std::string err;
  if (!opt.IsValid(&err)) throw std::invalid_argument("ExactOptions: " + err);
}

// Angle of the force at the start of the sliding region that follows an
// adhesion region of length lambda (see SlideStart).
double SlideStartAngle(const TireParams& tp, double sx, double sy, SlideStart start) {
  const double fx = tp.kx * sx, fy = tp.ky * sy;
  if (start == SlideStart::kScaled || fx == 0.0 || fy == 0.0 || tp.mu == tp.mu0)
    return std::atan2(fy, fx);
  // Relaxation xi ~ e^{-kx s}, eta ~ e^{-ky s}: solve
  // phi(s) = ux e^{-2 kx s} + uy e^{-2 ky s} - r^2 (ux + uy) = 0. phi is convex
  // and decreasing with phi(0) > 0, so Newton from s = 0 increases monotonically
  // to the root.
  const double ux = fx * fx, uy = fy * fy, r = tp.mu / tp.mu0;
  const double target = r * r * (ux + uy);
  double s = 0.0;
  for (int it = 0; it < 200; ++it) {
    const double ex = std::exp(-2.0 * tp.kx * s), ey = std::exp(-2.0 * tp.ky * s);
    const double phi = ux * ex + uy * ey - target;
    const double dphi = -2.0 * tp.kx * ux * ex - 2.0 * tp.ky * uy * ey;
    const double step = phi / dphi;
    s -= step;
    if (!(std::abs(step) > 1e-15 * s)) break;
  }
  return std::atan2(fy * std::exp(-tp.ky * s), fx * std::exp(-tp.kx * s));
}

}  // namespace

const char* ToString(ExactStatus status) {
  switch (status) {
    case ExactStatus::kOk: return "ok";
    case ExactStatus::kSlidingReversal: return "sliding_reversal";
    case ExactStatus::kIntegrationFailure: return "integration_failure";
  }
  return "unknown";
}

bool ExactOptions::IsValid(std::string* error) const {
  auto fail = [error](const char* msg) {
    if (error) *error = msg;
    return false;
  };
  if (!(std::isfinite(rtol) && rtol > 0.0 && rtol < 1.0)) return fail("rtol must be in (0, 1)");
  if (!(std::isfinite(atol_angle) && atol_angle > 0.0)) return fail("atol_angle must be > 0");
  if (!(std::isfinite(atol_force) && atol_force > 0.0)) return fail("atol_force must be > 0");
  if (!(std::isfinite(atol_moment) && atol_moment > 0.0)) return fail("atol_moment must be > 0");
  if (!(std::isfinite(edge_offset) && edge_offset > 0.0 && edge_offset <= 1e-3))
    return fail("edge_offset must be in (0, 1e-3]");
  if (max_steps <= 0) return fail("max_steps must be > 0");
  if (profile_points < 0 || profile_points == 1 || profile_points > 1000000)
    return fail("profile_points must be 0 or in [2, 1e6]");
  return true;
}

double LeadingEdgeRayAngle(const TireParams& tp, double fz, double sx, double sy) {
  const double fx = tp.kx * sx, fy = tp.ky * sy;
  const double q = std::hypot(fx, fy);
  const double cs = 3.0 * tp.mu * fz / (2.0 * tp.a * tp.a);  // f_slid'(0)
  const double r = cs / q;
  if (!(r < 1.0)) return std::atan2(fy, fx);  // the limit kappa -> infinity (sticking)
  // kappa |(kx Sx/(kx+kappa), ky Sy/(ky+kappa))| increases from 0 to q; at
  // kappa_hi = kmax r/(1-r) it is >= r q = cs, so bisection on [0, kappa_hi].
  auto phi = [&](double k) {
    return k * std::hypot(fx / (tp.kx + k), fy / (tp.ky + k)) - cs;
  };
  double lo = 0.0, hi = std::max(tp.kx, tp.ky) * r / (1.0 - r);
  for (int it = 0; it < 200 && hi - lo > 1e-15 * hi; ++it) {
    const double mid = 0.5 * (lo + hi);
    (phi(mid) < 0.0 ? lo : hi) = mid;
  }
  const double k = 0.5 * (lo + hi);
  return std::atan2(fy / (tp.ky + k), fx / (tp.kx + k));
}

ExactResult ExactCombinedSlip(const TireParams& tp, double fz, double sx, double sy,
                              const ExactOptions& opt) {
  Validate(tp, fz, sx, sy, opt);
  const double a = tp.a;
  const double sign_m = opt.direction == RollingDirection::kForward ? 1.0 : -1.0;
  const SlideProblem sp{sx, sy, tp.kx, tp.ky, a, 3.0 * tp.mu * fz / (4.0 * a * a * a)};

  ExactResult res;
  const double q = std::hypot(tp.kx * sx, tp.ky * sy);
  const double rho = q / EllipseRadius(tp, fz);
  res.total_sliding = !(rho < 1.0);

  // Adhesion part, (B13) integrated over [a - lambda, a] (forward; mirrored).
  double fx_sum = 0.0, fy_sum = 0.0, mz_sum = 0.0;  // mz_sum in the forward x
  double tau0 = 0.0, theta0 = 0.0;
  if (!res.total_sliding) {
    const double lam = 2.0 * a * (1.0 - rho);
    res.adhesion_length = lam;
    fx_sum = 0.5 * lam * lam * tp.kx * sx;
    fy_sum = 0.5 * lam * lam * tp.ky * sy;
    mz_sum = (3.0 * a - 2.0 * lam) * lam * lam / 6.0 * tp.ky * sy;
    tau0 = lam;
    if (q > 0.0) theta0 = SlideStartAngle(tp, sx, sy, opt.slide_start);
  } else {
    // On the leading-edge ray; the piece [0, tau0] at the ray angle.
    tau0 = opt.edge_offset * 2.0 * a;
    theta0 = LeadingEdgeRayAngle(tp, fz, sx, sy);
    fx_sum += sp.IntF(tau0) * std::cos(theta0);
    fy_sum += sp.IntF(tau0) * std::sin(theta0);
    mz_sum += sp.IntMF(tau0) * std::sin(theta0);
  }
  const double tau_end = 2.0 * a * (1.0 - opt.edge_offset);
  const bool has_sliding = q > 0.0;
  const bool integrate = has_sliding && tau0 < tau_end;
  double theta_end = theta0;
  double min_speed = has_sliding ? sp.SlidingSpeed(std::max(tau0, 1e-300), theta0) : 0.0;

  // Profile sample positions, in tau, sorted for CVODE's output times.
  std::vector<double> prof_x, prof_tau;
  std::vector<std::pair<double, std::size_t>> out_req;  // (tau, index) within [tau0, tau_end]
  if (opt.profile_points > 0) {
    const int n = opt.profile_points;
    for (int i = 0; i < n; ++i) {
      const double x = -a + 2.0 * a * i / (n - 1);
      prof_x.push_back(x);
      prof_tau.push_back(opt.direction == RollingDirection::kForward ? a - x : a + x);
    }
    for (std::size_t i = 0; i < prof_tau.size(); ++i)
      if (integrate && prof_tau[i] >= tau0 && prof_tau[i] <= tau_end) out_req.push_back({prof_tau[i], i});
    std::sort(out_req.begin(), out_req.end());
  }
  std::vector<double> prof_theta(prof_x.size(), theta0);

  if (integrate) {
    OdeProblem prob;
    prob.rhs = [&sp](double tau, const Eigen::VectorXd& y, Eigen::VectorXd* dy) {
      const double th = y[0], f = sp.F(tau);
      (*dy)[0] = sp.Dtheta(tau, th);
      (*dy)[1] = f * std::cos(th);
      (*dy)[2] = f * std::sin(th);
      (*dy)[3] = (sp.a - tau) * f * std::sin(th);
      return EvalStatus::kOk;
    };
    prob.jacobian = [&sp](double tau, const Eigen::VectorXd& y, Eigen::MatrixXd* j) {
      const double th = y[0], f = sp.F(tau);
      j->setZero();
      (*j)(0, 0) = sp.DdthetaDtheta(tau, th);
      (*j)(1, 0) = -f * std::sin(th);
      (*j)(2, 0) = f * std::cos(th);
      (*j)(3, 0) = (sp.a - tau) * f * std::cos(th);
    };
    CvodeOptions co;
    co.method = CvodeMethod::kBdf;
    co.rtol = opt.rtol;
    co.atol_vector.resize(4);
    co.atol_vector << opt.atol_angle, opt.atol_force, opt.atol_force, opt.atol_moment;
    co.max_steps = opt.max_steps;
    co.record_steps = true;
    // The stiff rate d(theta')/d(theta) ~ 1/f_slid changes by orders of
    // magnitude near both edges; a Newton matrix more than a step old lets
    // the corrector stop early and theta drift (seen as ~1e-5 rad with
    // CVODE's defaults). A 4x4 refresh per step is cheap.
    co.jacobian_update_interval = 1;
    std::vector<double> times;
    times.reserve(out_req.size());
    for (const auto& r : out_req) times.push_back(r.first);
    Eigen::Vector4d y0(theta0, 0.0, 0.0, 0.0);

    thread_local CvodeIntegrator integrator;
    const CvodeResult cr = integrator.Integrate(prob, tau0, y0, tau_end, times, co);
    res.num_steps = cr.num_steps;
    res.num_rhs_evals = cr.num_rhs_evals;
    if (cr.status != CvodeStatus::kSuccess) {
      // Fall back to the analytical model (20), mirrored like the exact one.
      const TireForces<double> an = CombinedSlip(tp, fz, sx, sy);
      res.forces = {an.Fx, an.Fy, sign_m * an.Mz};
      res.status = ExactStatus::kIntegrationFailure;
      res.message = "sliding-region ODE failed (" + cr.message + "); analytical forces returned";
      res.min_sliding_speed = 0.0;
      return res;
    }
    for (std::size_t i = 0; i < cr.step_times.size(); ++i)
      min_speed = std::min(min_speed, sp.SlidingSpeed(cr.step_times[i], cr.step_states[i][0]));
    for (std::size_t k = 0; k < cr.outputs.size(); ++k) prof_theta[out_req[k].second] = cr.outputs[k][0];
    theta_end = cr.x[0];
    fx_sum += cr.x[1];
    fy_sum += cr.x[2];
    mz_sum += cr.x[3];
  }
  if (has_sliding) {
    // The rest up to the trailing edge at the last angle (all of a sliding
    // region too short to integrate).
    const double t1 = std::max(tau0, tau_end);
    const double df = sp.IntF(2.0 * a) - sp.IntF(t1);
    const double dm = sp.IntMF(2.0 * a) - sp.IntMF(t1);
    fx_sum += df * std::cos(theta_end);
    fy_sum += df * std::sin(theta_end);
    mz_sum += dm * std::sin(theta_end);
    for (std::size_t i = 0; i < prof_tau.size(); ++i)
      if (prof_tau[i] > tau_end) prof_theta[i] = theta_end;
  }
  res.forces.Fx = fx_sum;
  res.forces.Fy = fy_sum;
  res.forces.Mz = sign_m * mz_sum;
  res.min_sliding_speed = min_speed;
  if (has_sliding && !(min_speed > 0.0)) {
    res.status = ExactStatus::kSlidingReversal;
    res.message = "the tip sliding velocity reverses in the sliding region (min " +
                  std::to_string(min_speed) + ")";
  } else {
    res.status = ExactStatus::kOk;
    res.message = "ok";
  }

  if (opt.profile_points > 0) {
    ContactProfile& p = res.profile;
    p.x = prof_x;
    for (std::size_t i = 0; i < prof_x.size(); ++i) {
      const double tau = std::clamp(prof_tau[i], 0.0, 2.0 * a);
      const bool adh = !res.total_sliding && tau <= res.adhesion_length;
      double xi, eta;
      if (adh || !has_sliding) {
        xi = sx * tau;  // (B12) in tau for either rolling direction, (B33)
        eta = sy * tau;
      } else {
        const double f = sp.F(tau);
        xi = f * std::cos(prof_theta[i]) / tp.kx;
        eta = f * std::sin(prof_theta[i]) / tp.ky;
      }
      p.xi.push_back(xi);
      p.eta.push_back(eta);
      p.fx.push_back(tp.kx * xi);
      p.fy.push_back(tp.ky * eta);
      p.sliding.push_back(!adh && has_sliding);
    }
  }
  return res;
}

}  // namespace vbif::tire
