// Brush tire models of the paper, templated on the scalar type so that
// Jacobians through them are exact (T = double or vbif::Dual<N>).
//
// Conventions (paper, Fig 5 and eq 9): the wheel frame has x forward in the
// wheel plane, y to the left, z up. The wheel centre moves with velocity
// (v_x, v_y) in that frame and the wheel spins at Omega (positive rolling
// forward). Slips S_x = (r Omega - v_x) / |r Omega| and S_y = -v_y / |r Omega|;
// a positive S_y (positive slip angle) gives a positive lateral force.
#pragma once

#include <cmath>

#include "vbif/core/dual.h"

namespace vbif::tire {

// Tire constants (Table 1 defaults).
struct TireParams {
  double kx = 4e6;    // longitudinal stiffness per unit length [N/m^2]
  double ky = 2e6;    // lateral stiffness per unit length [N/m^2]
  double a = 0.1;     // half contact-patch length [m]
  double mu0 = 0.9;   // static friction coefficient [-]
  double mu = 0.6;    // sliding friction coefficient [-]
  // Standstill regularisation [m/s], 0 = off (the default). With eps > 0 the
  // totally sliding force mu Fz s/|s| becomes mu Fz s/sqrt(|s|^2 + eps^2), so
  // the force is defined (zero) when the wheel and its centre are both at rest
  // and a simulation can start from standstill. It changes forces by a relative
  // O(eps^2/|s|^2) where the sliding velocity |s| is large compared with eps.
  double standstill_eps = 0.0;
};

template <class T>
struct TireForces {
  T Fx{0.0};  // longitudinal force [N]
  T Fy{0.0};  // lateral force [N]
  T Mz{0.0};  // aligning moment about the contact-patch centre [N m]
};

// Critical value 3 mu0 Fz / (2 a^2) of sqrt(kx^2 Sx^2 + ky^2 Sy^2): the
// adhesion ellipse (18) has this "radius".
template <class T>
T EllipseRadius(const TireParams& tp, const T& fz) {
  return 3.0 * tp.mu0 * fz / (2.0 * tp.a * tp.a);
}

// Switching function of the adhesion ellipse, (18)/(19):
// h = kx^2 Sx^2 + ky^2 Sy^2 - (3 mu0 Fz / (2 a^2))^2; h < 0 adhesion region
// exists, h >= 0 total sliding.
template <class T>
T AdhesionSwitch(const TireParams& tp, const T& fz, const T& sx, const T& sy) {
  return Square(tp.kx * sx) + Square(tp.ky * sy) - Square(EllipseRadius(tp, fz));
}

// Adhesion length lambda of (16); zero in total sliding.
template <class T>
T AdhesionLength(const TireParams& tp, const T& fz, const T& sx, const T& sy) {
  using std::sqrt;
  const T rho = sqrt(Square(tp.kx * sx) + Square(tp.ky * sy)) / EllipseRadius(tp, fz);
  return rho < 1.0 ? T(2.0 * tp.a * (1.0 - rho)) : T(0.0);
}

// The anisotropic combined-slip brush model (15), (16), (20), valid for either
// sign of the wheel speed through the slip definitions (9)/(B33).
//
// With rho = sqrt(kx^2 Sx^2 + ky^2 Sy^2) / (3 mu0 Fz / (2 a^2)), (16) reads
// lambda = 2a (1 - rho), and (20) becomes, inside the ellipse (rho < 1),
//   Fx = 2 a^2 (1-rho)^2 kx Sx + rho^2 (3 - 2 rho) mu Fz cos(beta),
//   Fy = 2 a^2 (1-rho)^2 ky Sy + rho^2 (3 - 2 rho) mu Fz sin(beta),
//   Mz = (2/3) a^3 (4 rho - 1)(1-rho)^2 ky Sy - 3 a rho^2 (1-rho)^2 mu Fz sin(beta),
// and outside (total sliding) Fx = mu Fz cos(beta), Fy = mu Fz sin(beta), Mz = 0.
// At Sx = Sy = 0 the forces are zero (the sliding terms carry rho^2).
//
// Mz is the moment for forward rolling (Omega > 0). For backward rolling the
// particles enter at the trailing edge (B11) and the force distribution is the
// mirror image x -> -x, so integrating (B31) gives the same Fx, Fy and the
// opposite Mz: e.g. the adhesion part is int_{-a}^{-a+lambda} x k_y S_y (a+x) dx
// = -(3a - 2 lambda) lambda^2 k_y S_y / 6. The Omega < 0 line of (B32), and so
// (B34)/(20), print the forward Mz for both directions; vbif follows (B31).
// CombinedSlipFromVelocity applies the sign from the wheel speed.
template <class T>
TireForces<T> CombinedSlip(const TireParams& tp, const T& fz, const T& sx, const T& sy) {
  using std::sqrt;
  TireForces<T> out;
  const double a = tp.a;
  const T slip2 = sx * sx + sy * sy;
  if (!(slip2 > 0.0)) {
    // The origin: rho = 0, and the rho-dependent terms have zero derivative
    // there, so the linear (cornering-stiffness) part is the exact Jacobian.
    out.Fx = 2.0 * a * a * tp.kx * sx;
    out.Fy = 2.0 * a * a * tp.ky * sy;
    out.Mz = -(2.0 / 3.0) * a * a * a * tp.ky * sy;
    return out;
  }
  const T slip = sqrt(slip2);
  const T cb = sx / slip, sb = sy / slip;
  const T rho = sqrt(Square(tp.kx * sx) + Square(tp.ky * sy)) / EllipseRadius(tp, fz);
  const T mufz = tp.mu * fz;
  if (rho >= 1.0) {
    out.Fx = mufz * cb;
    out.Fy = mufz * sb;
    out.Mz = T(0.0);
    return out;
  }
  const T om = 1.0 - rho, om2 = om * om, rho2 = rho * rho;
  const T slide = rho2 * (3.0 - 2.0 * rho) * mufz;
  out.Fx = 2.0 * a * a * om2 * tp.kx * sx + slide * cb;
  out.Fy = 2.0 * a * a * om2 * tp.ky * sy + slide * sb;
  out.Mz = (2.0 / 3.0) * a * a * a * (4.0 * rho - 1.0) * om2 * tp.ky * sy -
           3.0 * a * rho2 * om2 * mufz * sb;
  return out;
}

// Result of evaluating the tire from velocities.
template <class T>
struct TireState {
  TireForces<T> forces;
  bool defined = true;         // false only when r Omega = v_x = v_y = 0
  bool total_sliding = false;  // outside the adhesion ellipse
};

// The combined-slip model evaluated from velocities: v_x, v_y of the wheel
// centre in the wheel frame and the rolling speed r Omega [m/s].
//
// The slips divide by |r Omega|, but the forces have a limit as Omega -> 0
// while the centre moves: with the sliding velocity s = (r Omega - v_x, -v_y),
// the ellipse test kx^2 Sx^2 + ky^2 Sy^2 < c^2 is kx^2 s_x^2 + ky^2 s_y^2 <
// c^2 (r Omega)^2, which fails as r Omega -> 0, and total sliding gives
// mu Fz s / |s|, independent of |r Omega|. So the forces are finite and
// continuous through Omega = 0 (Mz vanishes in total sliding, so its sign
// change for backward rolling is continuous too). Only r Omega = v_x = v_y = 0 is undefined
// (the direction of s is), unless the standstill regularisation is on.
template <class T>
TireState<T> CombinedSlipFromVelocity(const TireParams& tp, const T& fz, const T& vx,
                                      const T& vy, const T& r_omega) {
  using std::abs;
  using std::sqrt;
  TireState<T> st;
  const T svx = r_omega - vx, svy = -vy;
  const T roll = abs(r_omega);
  const T q2 = Square(tp.kx * svx) + Square(tp.ky * svy);
  if (q2 < Square(EllipseRadius(tp, fz) * roll)) {  // adhesion region exists; roll > 0 here
    st.forces = CombinedSlip(tp, fz, T(svx / roll), T(svy / roll));
    if (r_omega < 0.0) st.forces.Mz = -st.forces.Mz;  // backward rolling, (B31) with (B11)
    return st;
  }
  st.total_sliding = true;
  const T s2 = svx * svx + svy * svy;
  const double eps2 = tp.standstill_eps * tp.standstill_eps;
  if (!(s2 + eps2 > 0.0)) {
    st.defined = false;
    return st;
  }
  const T inv = 1.0 / sqrt(s2 + eps2);
  st.forces.Fx = tp.mu * fz * svx * inv;
  st.forces.Fy = tp.mu * fz * svy * inv;
  st.forces.Mz = T(0.0);
  return st;
}

// The adhesion-ellipse switching function in velocity form,
// (r Omega)^2 h = kx^2 s_x^2 + ky^2 s_y^2 - c^2 (r Omega)^2: the same zero set
// and sign as h of AdhesionSwitch, but finite through Omega = 0.
template <class T>
T AdhesionSwitchFromVelocity(const TireParams& tp, const T& fz, const T& vx, const T& vy,
                             const T& r_omega) {
  return Square(tp.kx * (r_omega - vx)) + Square(tp.ky * vy) -
         Square(EllipseRadius(tp, fz) * r_omega);
}

// The pure-lateral brush model (4)-(5) of the 2.5-DoF model, with the slip
// angle alpha [rad]. Fx = 0. Equals CombinedSlip with Sx = 0, Sy = tan(alpha)
// (Section 3.3).
template <class T>
TireForces<T> BrushLateral(const TireParams& tp, const T& fz, const T& alpha) {
  using std::abs;
  using std::tan;
  TireForces<T> out;
  const T t = tan(alpha);
  const T at = abs(t);
  const double sgn = Value(t) > 0.0 ? 1.0 : (Value(t) < 0.0 ? -1.0 : 0.0);
  const double cy = 2.0 * tp.ky * tp.a * tp.a;  // cornering stiffness
  const T tcr = 3.0 * tp.mu0 * fz / cy;         // tan(alpha_cr)
  if (at > tcr) {
    out.Fy = sgn * tp.mu * fz;
    return out;
  }
  const double r = tp.mu / tp.mu0;
  const T s = 3.0 * tp.mu0 * fz;
  const T phi2 = -(cy * cy) / s * (2.0 - r);
  const T phi3 = (cy * cy * cy) / (s * s) * (1.0 - 2.0 * r / 3.0);
  const double mu1 = -tp.a / 3.0 * cy;
  const T mu2 = -tp.a * phi2;
  const T mu3 = -3.0 * tp.a * phi3;
  const T mu4 = tp.a * (cy * cy * cy * cy) / (s * s * s) * (4.0 / 3.0 - r);
  const T t2 = t * t;
  out.Fy = cy * t + phi2 * sgn * t2 + phi3 * t2 * t;
  out.Mz = mu1 * t + mu2 * sgn * t2 + mu3 * t2 * t + mu4 * sgn * t2 * t2;
  return out;
}

// Critical slip angle alpha_cr = arctan(3 mu0 Fz / (2 ky a^2)) of (4).
inline double CriticalSlipAngle(const TireParams& tp, double fz) {
  return std::atan(3.0 * tp.mu0 * fz / (2.0 * tp.ky * tp.a * tp.a));
}

}  // namespace vbif::tire
