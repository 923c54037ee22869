// The exact numerical combined-slip brush model of Appendix B: adhesion
// region analytic, (B12)-(B13); in the sliding region the force direction
// follows the sliding velocity of the bristle tip P, (B24)-(B27), rather than
// that of the band point Q, so the deformations solve the ODE (B30); forces
// and moment by quadrature of (B31) (adhesion region exists) or (B37) (total
// sliding). For forward (Omega > 0, boundary condition (B10)) and backward
// rolling (Omega < 0, (B11), the mirror image).
//
// Formulation. With tau the distance a particle has travelled from the
// leading edge (tau = a - x forward, tau = a + x backward) and the slips of
// (B33), forward and backward rolling give the same problem in tau, so Fx and
// Fy are the same and Mz (an integral of x f_y) changes sign with the rolling
// direction. (B30) conserves k_x^2 xi^2 + k_y^2 eta^2 - f_slid^2 exactly, and
// its solutions that satisfy (B28) are those of the angle theta of the force
// per unit length (k_x xi, k_y eta) = f_slid (cos theta, sin theta):
//   dtheta/dtau = [S_y cos th - S_x sin th + f_slid' sin th cos th (1/k_x - 1/k_y)]
//                 / [f_slid (cos^2 th / k_y + sin^2 th / k_x)],
// which is (B27) with (B28) substituted. We integrate this with CVODE (BDF,
// rtol 1e-10) together with the quadratures of (B31)/(B37): (B28) then holds
// to rounding instead of drifting, which matters near the trailing edge where
// f_slid -> 0. The deformations are xi = f_slid cos(theta)/k_x,
// eta = f_slid sin(theta)/k_y.
//
// Start of the sliding region after adhesion (the paper leaves it open). At
// tau = lambda the adhesion deformation (S_x, S_y) lambda carries the force
// mu0 p, but a sliding bristle carries mu p (B28): with mu < mu0 the force
// drops, as in Fig B2(a), so the deformation jumps. During the jump the band
// does not move, and the tip slips in the direction of the net force on it,
// which is the spring force -(k_x xi, k_y eta): the only direction in which
// Coulomb friction (opposite to the sliding velocity, (B25)) stays collinear
// with the spring force, i.e. the limit of a vanishing viscous regularisation.
// So the deformation relaxes along xi = S_x lambda e^{-k_x s},
// eta = S_y lambda e^{-k_y s} until (B28) holds (SlideStart::kRelaxation, the
// default). SlideStart::kScaled instead keeps the direction of the adhesion
// force and scales its magnitude by mu/mu0. Both coincide for isotropic tires
// (k_x = k_y) and pure slip; then the exact model equals the analytical (20).
//
// Start in total sliding. At the leading edge tau = 0 all forces vanish and
// (B30) is 0/0. Its solutions leave tau = 0 along rays xi = A tau,
// eta = B tau, with (k_x A, k_y B) = kappa (S_x - A, S_y - B), kappa > 0 (the
// force along the sliding velocity of the tip), and
// |(k_x A, k_y B)| = f_slid'(0) = 3 mu Fz / (2 a^2) (B28). Hence
// A = kappa S_x / (k_x + kappa), B = kappa S_y / (k_y + kappa), with kappa the
// unique positive root of kappa^2 [k_x^2 S_x^2/(k_x+kappa)^2 +
// k_y^2 S_y^2/(k_y+kappa)^2] = (3 mu Fz/(2 a^2))^2, which exists in total
// sliding since there k_x^2 S_x^2 + k_y^2 S_y^2 >= (3 mu0 Fz/(2 a^2))^2. The
// ray is attracting as tau grows (errors decay like a power of tau), so we
// start on it a distance edge_offset * 2a inside and add the first piece
// analytically. At the trailing edge f_slid -> 0 again and the solution tends
// to an attracting direction; we stop edge_offset * 2a before it and add the
// rest analytically (an O(edge_offset^2) correction).
#pragma once

#include <string>
#include <vector>

#include "vbif/tire/brush.h"

namespace vbif::tire {

enum class RollingDirection {
  kForward,   // Omega > 0: particles enter at x = +a, (B10)
  kBackward,  // Omega < 0: particles enter at x = -a, (B11)
};

// How the sliding region starts where an adhesion region precedes it.
enum class SlideStart {
  kRelaxation,  // the deformation relaxes along the spring force until (B28) holds
  kScaled,      // the adhesion force direction is kept, its magnitude scaled by mu/mu0
};

struct ExactOptions {
  RollingDirection direction = RollingDirection::kForward;
  SlideStart slide_start = SlideStart::kRelaxation;
  double rtol = 1e-10;         // CVODE relative tolerance [-]
  double atol_angle = 1e-12;   // absolute tolerance on the force angle [rad]
  double atol_force = 1e-8;    // absolute tolerance on the force quadratures [N]
  double atol_moment = 1e-10;  // absolute tolerance on the moment quadrature [N m]
  double edge_offset = 1e-7;   // start/stop distance from a singular edge, in units of 2a [-]
  long max_steps = 20000;      // CVODE internal steps per evaluation
  int profile_points = 0;      // if > 0, sample xi, eta, f_x, f_y at this many x in [-a, a]

  bool IsValid(std::string* error = nullptr) const;
};

enum class ExactStatus {
  kOk,
  // The tip's sliding velocity reverses somewhere in the sliding region: the
  // one-adhesion-then-sliding structure assumed by Appendix B does not hold
  // there (forces are still those of (B30)).
  kSlidingReversal,
  // CVODE failed; the forces are those of the analytical model (20) instead.
  kIntegrationFailure,
};

const char* ToString(ExactStatus status);

// Distributions along the contact line, x from -a to a (Fig B4).
struct ContactProfile {
  std::vector<double> x;    // position along the contact line [m]
  std::vector<double> xi;   // longitudinal deformation [m]
  std::vector<double> eta;  // lateral deformation [m]
  std::vector<double> fx;   // longitudinal force per unit length [N/m]
  std::vector<double> fy;   // lateral force per unit length [N/m]
  std::vector<bool> sliding;
};

struct ExactResult {
  ExactStatus status = ExactStatus::kOk;
  std::string message;
  TireForces<double> forces;    // Fx [N], Fy [N], Mz [N m] about the patch centre
  double adhesion_length = 0.0; // lambda of (B18) [m]; 0 in total sliding
  bool total_sliding = false;   // (19)
  // Smallest sliding speed of a tip in the sliding region divided by |r Omega|
  // (the component along the friction force); > 0 means consistent.
  double min_sliding_speed = 0.0;
  long num_steps = 0;
  long num_rhs_evals = 0;
  ContactProfile profile;       // filled if profile_points > 0
};

// The exact model at slips (S_x, S_y) of (B33) and normal force fz [N] > 0.
// Throws std::invalid_argument for non-finite slips, fz <= 0, invalid
// parameters (k_x, k_y, a, mu0 > 0, 0 < mu <= mu0) or options. Never returns
// NaN. Uses a thread-local CVODE integrator: cheap to call repeatedly.
ExactResult ExactCombinedSlip(const TireParams& tp, double fz, double sx, double sy,
                              const ExactOptions& options = {});

// The angle theta* of the force (k_x A, k_y B) on the leading-edge ray in
// total sliding (see above); requires k_x^2 S_x^2 + k_y^2 S_y^2 >
// (3 mu Fz/(2 a^2))^2.
double LeadingEdgeRayAngle(const TireParams& tp, double fz, double sx, double sy);

}  // namespace vbif::tire
