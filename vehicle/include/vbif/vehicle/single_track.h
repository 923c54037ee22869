// Single-track vehicle models of the paper: the traditional 2.5-DoF model
// (eqs 1-5) and the 5-DoF Appellian model (eqs 6-8, 11, 13, 17) with the
// anisotropic combined-slip brush tire (eqs 9, 15, 16, 20).
//
// Axes (ISO 8855): x forward, y left, z up; yaw rate, steering angle and
// sideslip positive to the left. Slips: S_x = (r Omega - v_x)/|r Omega|,
// S_y = -v_y/|r Omega| with (v_x, v_y) the wheel-centre velocity in the wheel
// frame (eq 9); a positive S_y gives a positive lateral force.
#pragma once

#include <array>
#include <cmath>
#include <string>
#include <vector>

#include "vbif/core/dual.h"
#include "vbif/core/model.h"
#include "vbif/tire/brush.h"
#include "vbif/vehicle/params.h"

namespace vbif::vehicle {

// ---------------------------------------------------------------------------
// 5-DoF model. States x = (v, sigma, omega, Omega_r, Omega_f), parameters
// p = (gamma, Md). The steering acceleration gamma'' (the C gamma'' terms of
// eq 7) is a model input, 0 by default (constant steering).
// ---------------------------------------------------------------------------

// Tire-level quantities of the 5-DoF model at one state.
template <class T>
struct Wheels5 {
  T fz_r, fz_f;              // normal loads, eq (17) [N]
  T vx_r, vy_r, vx_f, vy_f;  // wheel-centre velocities in the wheel frames, (10), (12)
  T roll_r, roll_f;          // r Omega [m/s]
  tire::TireState<T> rear, front;
};

class SingleTrack5 {
 public:
  static constexpr int kDim = 5;
  static constexpr int kNumParams = 2;
  static constexpr int kNumSwitching = 4;
  enum State { kV = 0, kSigma, kOmega, kOmegaR, kOmegaF };
  enum Param { kGamma = 0, kMd };
  enum Switch { kAdhesionRear = 0, kAdhesionFront, kWheelSpeedRear, kWheelSpeedFront };

  // Throws std::invalid_argument if the parameters are not physical.
  explicit SingleTrack5(const VehicleParams& vp = VehicleParams(), double gamma_ddot = 0.0);

  const VehicleParams& params() const { return vp_; }
  double gamma_ddot() const { return gamma_ddot_; }

  std::vector<VariableInfo> States() const;
  std::vector<VariableInfo> Params() const;
  std::vector<VariableInfo> SwitchingNames() const;

  // Loads, velocities and tire forces at (x, p).
  template <class T>
  Wheels5<T> EvalWheels(const Vec<T, kDim>& x, const Vec<T, kNumParams>& p) const {
    using std::cos;
    using std::sin;
    return EvalWheels(x, p, T(cos(p[kGamma])), T(sin(p[kGamma])));
  }

  // The same with cos(gamma), sin(gamma) given (hot loops at fixed gamma).
  template <class T>
  Wheels5<T> EvalWheels(const Vec<T, kDim>& x, const Vec<T, kNumParams>& p, const T& cg,
                        const T& sg) const {
    const VehicleParams& vp = vp_;
    const T& v = x[kV];
    const T& sigma = x[kSigma];
    const T& omega = x[kOmega];
    const T& md = p[kMd];
    const double l = vp.l();
    Wheels5<T> w;
    w.fz_f = vp.m_w * vp.g + (vp.m_v * vp.g * vp.d - md) / l;  // (17)
    w.fz_r = vp.m_w * vp.g + (vp.m_v * vp.g * vp.q + md) / l;
    w.vx_r = v;                    // (10)
    w.vy_r = sigma - vp.d * omega;
    const T lat = sigma + vp.q * omega;
    w.vx_f = v * cg + lat * sg;    // (12)
    w.vy_f = -v * sg + lat * cg;
    w.roll_r = vp.r * x[kOmegaR];
    w.roll_f = vp.r * x[kOmegaF];
    w.rear = tire::CombinedSlipFromVelocity(vp.tire, w.fz_r, w.vx_r, w.vy_r, w.roll_r);
    w.front = tire::CombinedSlipFromVelocity(vp.tire, w.fz_f, w.vx_f, w.vy_f, w.roll_f);
    return w;
  }

  // The essential dynamics, eq (7). Undefined only where a wheel's speed and
  // its centre's velocity vanish together (with the standstill
  // regularisation off).
  template <class T>
  EvalStatus Rhs(const Vec<T, kDim>& x, const Vec<T, kNumParams>& p, Vec<T, kDim>* dx) const {
    using std::cos;
    using std::sin;
    return Rhs(x, p, T(cos(p[kGamma])), T(sin(p[kGamma])), dx);
  }

  // The same with cos(gamma), sin(gamma) given (hot loops at fixed gamma).
  template <class T>
  EvalStatus Rhs(const Vec<T, kDim>& x, const Vec<T, kNumParams>& p, const T& cg, const T& sg,
                 Vec<T, kDim>* dx) const {
    const Wheels5<T> w = EvalWheels(x, p, cg, sg);
    if (!w.rear.defined || !w.front.defined) return EvalStatus::kUndefined;
    const VehicleParams& vp = vp_;
    const double m = vp.m(), pp = vp.p(), jj = vp.J();
    const double den = jj * m - pp * pp;
    const T& sigma = x[kSigma];
    const T& omega = x[kOmega];
    const T& fxr = w.rear.forces.Fx;
    const T& fyr = w.rear.forces.Fy;
    const T& fxf = w.front.forces.Fx;
    const T& fyf = w.front.forces.Fy;
    const T mz = w.rear.forces.Mz + w.front.forces.Mz - vp.C * gamma_ddot_;
    const T front_lat = fxf * sg + fyf * cg;  // front force along the body's y axis
    (*dx)[kV] = sigma * omega + (pp * omega * omega + fxr + fxf * cg - fyf * sg) / m;
    (*dx)[kSigma] = -x[kV] * omega +
                    ((jj + pp * vp.d) * fyr + (jj - pp * vp.q) * front_lat - pp * mz) / den;
    (*dx)[kOmega] = (-(m * vp.d + pp) * fyr + (m * vp.q - pp) * front_lat + m * mz) / den;
    (*dx)[kOmegaR] = (p[kMd] - vp.r * fxr) / vp.D;
    (*dx)[kOmegaF] = (-vp.r * fxf) / vp.D;
    return EvalStatus::kOk;
  }

  // The wheels' standstills (VectorField::Standstills): the velocities
  // (v_x, v_y, r Omega) of the rear and of the front wheel, linear in x by
  // (10) and (12). Where one vanishes, that tire's slips (and forces) depend
  // on its direction only.
  std::vector<Eigen::MatrixXd> Standstills(const Vec<double, kNumParams>& p) const;

  // Switching functions: the adhesion ellipse of each tire in velocity form
  // ((r Omega)^2 h: same zero set and sign as h = kx^2 Sx^2 + ky^2 Sy^2 -
  // (3 mu0 Fz/(2a^2))^2, finite through Omega = 0; >= 0 total sliding), and
  // each wheel speed (its sign change, a wheel turning backwards, is an event).
  template <class T>
  void Switching(const Vec<T, kDim>& x, const Vec<T, kNumParams>& p,
                 Vec<T, kNumSwitching>* h) const {
    const Wheels5<T> w = EvalWheels(x, p);
    (*h)[kAdhesionRear] =
        tire::AdhesionSwitchFromVelocity(vp_.tire, w.fz_r, w.vx_r, w.vy_r, w.roll_r);
    (*h)[kAdhesionFront] =
        tire::AdhesionSwitchFromVelocity(vp_.tire, w.fz_f, w.vx_f, w.vy_f, w.roll_f);
    (*h)[kWheelSpeedRear] = x[kOmegaR];
    (*h)[kWheelSpeedFront] = x[kOmegaF];
  }

 private:
  VehicleParams vp_;
  double gamma_ddot_;
};

// The latent dynamics (6): d/dt (x_G, y_G, psi, theta_r, theta_f) from the
// body states (v, sigma, omega, Omega_r, Omega_f) and the yaw angle psi.
template <class T>
Vec<T, 5> LatentRhs5(const Vec<T, 5>& x, const T& psi) {
  using std::cos;
  using std::sin;
  Vec<T, 5> d;
  d[0] = x[0] * cos(psi) - x[1] * sin(psi);
  d[1] = x[0] * sin(psi) + x[1] * cos(psi);
  d[2] = x[2];
  d[3] = x[3];
  d[4] = x[4];
  return d;
}

// ---------------------------------------------------------------------------
// 2.5-DoF model (eqs 1-5): states x = (sigma, omega), parameters
// p = (gamma, v) with the longitudinal speed v a constant parameter. Static
// loads (3) with m = m_v + 2 m_w; the brush tire (4)-(5) with the slip angles (2).
// ---------------------------------------------------------------------------

template <class T>
struct Wheels25 {
  T alpha_r, alpha_f;  // slip angles, eq (2) [rad]
  tire::TireForces<T> rear, front;
};

class SingleTrack25 {
 public:
  static constexpr int kDim = 2;
  static constexpr int kNumParams = 2;
  static constexpr int kNumSwitching = 2;
  enum State { kSigma = 0, kOmega };
  enum Param { kGamma = 0, kV };
  enum Switch { kSaturationRear = 0, kSaturationFront };

  explicit SingleTrack25(const VehicleParams& vp = VehicleParams());

  const VehicleParams& params() const { return vp_; }
  double fz_r() const { return fz_r_; }
  double fz_f() const { return fz_f_; }

  std::vector<VariableInfo> States() const;
  std::vector<VariableInfo> Params() const;
  std::vector<VariableInfo> SwitchingNames() const;

  template <class T>
  Wheels25<T> EvalWheels(const Vec<T, kDim>& x, const Vec<T, kNumParams>& p) const {
    using std::atan;
    Wheels25<T> w;
    const T& v = p[kV];
    w.alpha_r = -atan((x[kSigma] - vp_.d * x[kOmega]) / v);
    w.alpha_f = p[kGamma] - atan((x[kSigma] + vp_.q * x[kOmega]) / v);
    w.rear = tire::BrushLateral(vp_.tire, T(fz_r_), w.alpha_r);
    w.front = tire::BrushLateral(vp_.tire, T(fz_f_), w.alpha_f);
    return w;
  }

  // Eq (1), first two rows. Undefined at v = 0.
  template <class T>
  EvalStatus Rhs(const Vec<T, kDim>& x, const Vec<T, kNumParams>& p, Vec<T, kDim>* dx) const {
    using std::cos;
    if (!(Value(p[kV]) != 0.0)) return EvalStatus::kUndefined;
    const Wheels25<T> w = EvalWheels(x, p);
    const T cg = cos(p[kGamma]);
    (*dx)[kSigma] = -p[kV] * x[kOmega] + (w.rear.Fy + w.front.Fy * cg) / vp_.m();
    (*dx)[kOmega] = (-w.rear.Fy * vp_.d + w.front.Fy * vp_.q * cg + w.rear.Mz + w.front.Mz) /
                    vp_.J_G;
    return EvalStatus::kOk;
  }

  // |tan alpha| - tan alpha_cr per tire: >= 0 the tire slides totally.
  template <class T>
  void Switching(const Vec<T, kDim>& x, const Vec<T, kNumParams>& p,
                 Vec<T, kNumSwitching>* h) const {
    using std::abs;
    using std::tan;
    const Wheels25<T> w = EvalWheels(x, p);
    const double cy = 2.0 * vp_.tire.ky * vp_.tire.a * vp_.tire.a;
    (*h)[kSaturationRear] = abs(tan(w.alpha_r)) - 3.0 * vp_.tire.mu0 * fz_r_ / cy;
    (*h)[kSaturationFront] = abs(tan(w.alpha_f)) - 3.0 * vp_.tire.mu0 * fz_f_ / cy;
  }

 private:
  VehicleParams vp_;
  double fz_r_, fz_f_;  // static loads (3)
};

}  // namespace vbif::vehicle
