// Time simulation of the 5-DoF single-track car with its latent kinematics:
// the essential dynamics (7) for (v, sigma, omega, Omega_r, Omega_f) together
// with the kinematics (6) of the centre of gravity, x_G' = v cos psi -
// sigma sin psi, y_G' = v sin psi + sigma cos psi, psi' = omega (v, sigma are
// the body-frame components of G's velocity; LatentRhs5). Integrated by CVODE
// (BDF, core/cvode.h) with root finding for events.
//
// The inputs u = (gamma, Md) come from a policy u = policy(t, s, mode): open
// loop (ConstantInputs) or a state feedback such as the LQR law (42). They
// are saturated to SimulationOptions::limits (the paper's -30..30 deg,
// 0..900 N m for its controllers). The integer `mode` selects a controller: it
// starts at initial_mode and changes at given times (mode_switches) or when a
// state event fires (SimEvent::next_mode); the integrator is restarted at each
// switch (and at each event when some watched event is terminal or switches
// the mode), so a discontinuous policy is never stepped across.
//
// Steering rate. gamma enters (7) through the front wheel's velocity (12) and
// the force directions (cos gamma, sin gamma), and gamma'' through the moment
// C gamma'' of the steered wheel (A24)-(A26); gamma' does not appear (turn
// slip is not modelled). A time-varying gamma(t) therefore needs gamma'' too:
// the policy may return it (CarInputs::gamma_ddot, added to the model's own
// constant SingleTrack5::gamma_ddot()). A feedback law that sets gamma
// directly (the paper's controllers, which jump at a controller switch) has no
// finite gamma''; it leaves gamma_ddot = 0, i.e. the C gamma'' term is
// neglected (C = 2.77 kg m^2 against J = 2831 kg m^2).
//
// Standstill. The tire forces are evaluated from velocities
// (tire::CombinedSlipFromVelocity), so a wheel speed through zero is regular;
// the field is undefined only where a wheel's speed and its centre's velocity
// vanish together, as at a standstill start x0 = 0. A standstill start needs
// the tire's standstill regularisation: SimulationOptions::standstill_eps > 0
// (kStandstillEps = 1e-3 m/s recommended) replaces the totally sliding force
// mu Fz s/|s| by mu Fz s/sqrt(|s|^2 + eps^2) (TireParams::standstill_eps) for
// the whole run. Without it a start at an undefined state returns
// kUndefinedStart before any integration.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "vbif/core/cvode.h"
#include "vbif/vehicle/single_track.h"

namespace vbif::vehicle {

// The simulated state s (8 components): the latent pose, then the model's
// states in SingleTrack5 order.
enum SimIndex { kSimX = 0, kSimY, kSimPsi, kSimV, kSimSigma, kSimOmega, kSimOmegaR, kSimOmegaF };
inline constexpr int kSimDim = 8;
using SimState = Eigen::Matrix<double, kSimDim, 1>;

// The body states (v, sigma, omega, Omega_r, Omega_f) of s.
inline Vec<double, 5> BodyState(const SimState& s) { return s.tail<5>(); }
// A simulated state at the pose (x, y, psi) with body states x5.
SimState MakeSimState(const Eigen::VectorXd& x5, double x = 0.0, double y = 0.0,
                      double psi = 0.0);

// The recommended standstill regularisation [m/s] (see the header comment).
inline constexpr double kStandstillEps = 1e-3;

struct CarInputs {
  double gamma = 0.0;       // steering angle [rad]
  double Md = 0.0;          // driving torque [N m]
  double gamma_ddot = 0.0;  // steering acceleration [rad/s^2] (the C gamma'' term of (7))
};

// u = policy(t, s, mode). Called at every right-hand-side evaluation: it must
// be deterministic in (t, s, mode) (no hidden state changing between calls).
using InputPolicy = std::function<CarInputs(double t, const SimState& s, int mode)>;

// Open loop: constant gamma [rad] and Md [N m] in every mode.
InputPolicy ConstantInputs(double gamma, double md);

// Input saturation, applied to the policy's gamma and Md.
struct InputLimits {
  double gamma_min = -std::numeric_limits<double>::infinity();  // [rad]
  double gamma_max = std::numeric_limits<double>::infinity();   // [rad]
  double md_min = -std::numeric_limits<double>::infinity();     // [N m]
  double md_max = std::numeric_limits<double>::infinity();      // [N m]
};

// A state event: a zero of g(t, s, u) crossed in `direction` (+1 upwards,
// -1 downwards, 0 either way), located by CVODE's root finding to the
// integration tolerance.
struct SimEvent {
  std::string name;  // for output rows and messages
  std::function<double(double t, const SimState& s, const CarInputs& u)> g;
  int direction = 0;
  bool terminal = false;  // stop the simulation at the event
  int next_mode = -1;     // >= 0: switch the policy's mode at the event
  // The modes in which the event is watched; empty = all.
  std::vector<int> active_modes;
};

// A controller switch at a given time.
struct ModeSwitch {
  double t = 0.0;
  int mode = 0;
};

struct SimulationOptions {
  double t0 = 0.0;     // start time [s]
  double t_end = 10.0; // end time [s], > t0
  double dt = 0.01;    // output grid t0, t0 + dt, ..., t_end [s], > 0, at most 1e7 rows
  int initial_mode = 0;
  std::vector<ModeSwitch> mode_switches;  // in (t0, t_end), increasing times
  std::vector<SimEvent> events;
  InputLimits limits;
  // Also log crossings of the model's switching functions (adhesion ellipse of
  // each tire, sign of each wheel speed; SingleTrack5::Switching) as events
  // (non-terminal: rows only).
  bool log_switching = false;
  double standstill_eps = 0.0;  // tire regularisation for the run [m/s]; 0 = the model's own
  // CVODE settings: BDF, rtol 1e-8, atol 1e-8 (m, rad, m/s, rad/s), 5e7
  // steps per segment, max_step 0.1 s so that events on a fast transient are
  // not stepped over, a Newton-matrix update every step (the tire stiffness
  // ~ 1/|r Omega| changes fast near standstill).
  CvodeOptions cvode = DefaultCvode();

  static CvodeOptions DefaultCvode();
  // True if usable; otherwise false with the offending field named in *error.
  bool IsValid(std::string* error = nullptr) const;
};

// One output row: on the time grid (event = -1) or at an event (event = index
// into SimulationOptions::events, then the model's switching functions when
// log_switching: events.size() + SingleTrack5::Switch).
struct SimulationRow {
  double t = 0.0;
  SimState s = SimState::Zero();
  CarInputs u;  // the applied (saturated) inputs
  int mode = 0;
  int event = -1;
  int direction = 0;  // event rows: +1 / -1
};

enum class SimulationStatus {
  kSuccess,          // reached t_end
  kStoppedByEvent,   // a terminal event fired
  kUndefinedStart,   // the model is undefined at x0 (standstill without regularisation)
  kIntegratorFailure // CVODE failed (see message): e.g. a singularity reached
};
const char* ToString(SimulationStatus status);

struct SimulationResult {
  SimulationStatus status = SimulationStatus::kIntegratorFailure;
  std::string message;
  CvodeStatus cvode_status = CvodeStatus::kSuccess;  // of the last segment
  double t = 0.0;                  // time reached
  SimState s = SimState::Zero();   // state at t
  int mode = 0;                    // mode at t
  std::vector<SimulationRow> rows; // grid rows and event rows, in time order
  std::vector<std::string> event_names;  // names of the event indices
  long num_steps = 0, num_rhs_evals = 0, num_segments = 0;
  double wall_time = 0.0;  // [s]

  bool ok() const {
    return status == SimulationStatus::kSuccess || status == SimulationStatus::kStoppedByEvent;
  }
};

// Simulates from s0 (pose and body states) at t0. Throws std::invalid_argument
// on invalid options (naming the field), a non-finite s0 or an empty policy.
SimulationResult SimulateCar5(const SingleTrack5& car, const SimulationOptions& opts,
                              const SimState& s0, const InputPolicy& policy);

// Tire quantities along a row: slips (9) (infinite at a zero wheel speed),
// the switching functions and the forces.
struct SimTires {
  double Sx_r, Sy_r, Sx_f, Sy_f;
  Vec<double, SingleTrack5::kNumSwitching> h;
  double Fx_r, Fy_r, Fx_f, Fy_f;
};
SimTires EvalSimTires(const SingleTrack5& car, const SimulationRow& row);

// A periodic attractor from the event rows of a Poincare section (one event
// index): the smallest k such that the body state returns to within rel_tol
// (relative to its range over the run's second half) after k crossings; the
// last such return spans [t_start, t_end] = one period.
struct PoincarePeriod {
  bool found = false;
  std::string message;
  int crossings_per_period = 0;
  double period = 0.0, t_start = 0.0, t_end = 0.0;
  double return_error = 0.0;  // |s5(t_end) - s5(t_start)|_inf relative to the state range
};
PoincarePeriod DetectPeriod(const SimulationResult& res, int event_index, double rel_tol = 1e-4,
                            int max_crossings_per_period = 8);

// A Poincare section omega = omega_ref crossed upwards (the usual section
// through a Hopf orbit around a steady state with that yaw rate).
SimEvent YawRateSection(double omega_ref, const std::string& name = "section");

}  // namespace vbif::vehicle
