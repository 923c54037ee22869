// Closed-loop maneuvers of the 5-DoF car (Section 5 of the paper, Figs
// 14-16): a sequence of phases, each stabilising a target steady state
// (x*, u*) (31)-(32) with the state feedback (42)
//     u = sat(u* + K (x - x*)),   u = (gamma [rad], Md [N m]),
// saturated to the input limits (the paper's -30..30 deg, 0..900 N m). The
// gain K is the LQR gain (36)-(40) of the linearisation at the target, with
// diagonal weights Q, R (default eq 37), or an explicit 2 x 5 gain such as
// the published eq (41). A phase starts at a given time or when a state
// event fires (a state crossing a level), and lasts until the next phase
// starts (or the end of the maneuver). The simulation is SimulateCar5 with
// one controller mode per phase (mode k = phase k).
//
// Mirror symmetry. The car is symmetric under (gamma, Md, v, sigma, omega,
// Omega_r, Omega_f) -> (-gamma, Md, v, -sigma, -omega, Omega_r, Omega_f),
// with the pose (x, y, psi) -> (x, -y, -psi). A gain K stabilising a state
// maps to the gain S_u K S_x, S_u = diag(-1, 1), S_x = diag(1, -1, -1, 1, 1),
// of the mirrored state: the paper's counterclockwise drifting at gamma =
// -10 deg (Fig 15) uses the mirrored K_C.
//
// Convergence of a phase. The scaled error of the body state is
//     e(t) = max_i |x_i(t) - x*_i| / max(|x*_i|, 1)
// (relative for the speeds and rates above 1, absolute below). A phase has
// converged when e stays below a tolerance (default 1e-3) from some output
// time until the phase's end; its convergence time is that time minus the
// phase's start. Only the output rows count (grid and event rows), so the
// time is resolved to the output step dt.
#pragma once

#include <Eigen/Core>
#include <limits>
#include <string>
#include <vector>

#include "vbif/vehicle/simulate.h"
#include "vbif/vehicle/steady_state.h"

namespace vbif::vehicle {

using Gain5 = Eigen::Matrix<double, 2, 5>;  // rows gamma, Md; columns v, sigma, omega, Omega_r, Omega_f

// S_u K S_x (header comment): the gain of the mirrored state.
Gain5 MirrorGain(const Gain5& k);
// (x, y, psi, v, sigma, omega, Omega_r, Omega_f) -> (x, -y, -psi, v, -sigma, -omega, Omega_r, Omega_f).
SimState MirrorSimState(const SimState& s);

// The published gains of eq (41) at gamma = 10 deg, Md = 696.7 N m: K_C of
// the clockwise drifting C and K_D of the counterclockwise donut D.
Gain5 PublishedGainC();
Gain5 PublishedGainD();

// The paper's input limits: gamma in [-30, 30] deg, Md in [0, 900] N m.
InputLimits PaperInputLimits();

// The state a phase stabilises: the steady state of a type at (gamma, Md),
// found by FindSteadyStates5 (exactly one of that type must exist), or an
// explicit body state.
struct ManeuverTarget {
  double gamma = 0.0;  // u* steering [rad]
  double md = 0.0;     // u* torque [N m]
  bool explicit_state = false;
  SteadyType type = SteadyType::kDonut;  // when !explicit_state
  Vec<double, 5> x = Vec<double, 5>::Zero();  // when explicit_state: v, sigma, omega, Omega_r, Omega_f
};

enum class GainSource {
  kLqr,       // the LQR gain at the target with weights Q = diag(q), R = diag(r)
  kExplicit,  // the gain k as given
};
const char* ToString(GainSource s);

struct ManeuverController {
  GainSource source = GainSource::kLqr;
  Vec<double, 5> q = Vec<double, 5>::Ones();         // diagonal of Q, > 0 (eq 37: 1)
  Vec<double, 2> r = Vec<double, 2>::Constant(0.5);  // diagonal of R, > 0 (eq 37: 1/2)
  Gain5 k = Gain5::Zero();                           // when kExplicit
  // Use S_u K S_x instead of K. For kLqr: the LQR gain designed at the
  // mirror image of the target, mirrored back (by the symmetry the same as
  // the gain designed at the target itself, up to rounding).
  bool mirror = false;
};

// When a phase starts: at a time, or at the first crossing of a state
// component through a level (in the given direction, +1 up, -1 down, 0
// either way) while the previous phase is active.
struct PhaseStart {
  bool at_event = false;
  double t = 0.0;            // [s], when !at_event
  SimIndex state = kSimOmega;  // when at_event
  double level = 0.0;        // [SI] when at_event
  int direction = -1;
};

struct ManeuverPhase {
  std::string name;
  PhaseStart start;
  ManeuverTarget target;
  ManeuverController controller;
};

struct ManeuverSpec {
  SimState s0 = SimState::Zero();  // initial pose and body states; default standstill at the origin
  double t_end = 10.0;             // [s], > 0; the maneuver starts at t = 0
  double dt = 0.01;                // output step [s]
  InputLimits limits = PaperInputLimits();
  double standstill_eps = kStandstillEps;  // tire regularisation [m/s] (simulate.h); 0 = none
  double tolerance = 1e-3;                 // convergence tolerance of the scaled error
  double rtol = 1e-8, atol = 1e-8;         // CVODE tolerances (SimulationOptions)
  std::vector<ManeuverPhase> phases;       // phase 0 starts at t = 0

  // True if usable; otherwise false with the offending field named in *error.
  bool IsValid(std::string* error = nullptr) const;
};

// A phase with its target and gain resolved.
struct ResolvedPhase {
  Vec<double, 5> x_star = Vec<double, 5>::Zero();
  double gamma_star = 0.0, md_star = 0.0;
  SteadyType type = SteadyType::kOther;  // of the target (classified also for an explicit state)
  double residual = 0.0;                 // |f(x*, u*)|_inf: ~0 at a steady state
  Eigen::VectorXcd open_loop_eigenvalues;    // of A at the target
  Gain5 k = Gain5::Zero();
  Eigen::VectorXcd closed_loop_eigenvalues;  // of A + B K (linearisation at the target)
  bool linearly_stable = false;              // every closed-loop eigenvalue has Re < 0
};

struct PhaseSummary {
  int index = 0;
  std::string name;
  bool started = false;   // false: the phase never became active (its event did not fire in time)
  double t_start = 0.0, t_end = 0.0;  // [s] (0 when !started)
  bool converged = false;
  double t_converge = 0.0;  // [s] after t_start; meaningful only when converged (0 otherwise)
  double peak_steering_deg = 0.0;  // max |gamma| applied during the phase
  double final_error = 0.0;        // scaled error e at the phase's last row
  Vec<double, 5> final_state_error = Vec<double, 5>::Zero();  // x - x* there [SI]
  // Fraction of the phase's grid rows at which the law (42) exceeded a limit
  // (either input; then gamma and Md alone).
  double saturated_fraction = 0.0, saturated_fraction_gamma = 0.0, saturated_fraction_md = 0.0;
  int rows = 0;  // grid rows in the phase
};

enum class ManeuverStatus {
  kOk,                 // simulated to t_end (or to the end of RunOptions::last_phase)
  kTargetNotFound,     // no steady state of the requested type, or more than one
  kDesignFailed,       // the LQR design failed (not stabilisable, Riccati failure)
  kSimulationFailed,   // the integrator failed (SimulationResult::message)
};
const char* ToString(ManeuverStatus s);

struct ManeuverResult {
  ManeuverStatus status = ManeuverStatus::kSimulationFailed;
  std::string message;
  int failed_phase = -1;  // for kTargetNotFound / kDesignFailed
  std::vector<ResolvedPhase> phases;
  SimulationResult simulation;  // rows: mode = phase index
  std::vector<PhaseSummary> summaries;
  bool ok() const { return status == ManeuverStatus::kOk; }
};

struct ManeuverRunOptions {
  // >= 0: simulate only up to the end of this phase (the next phase's start
  // time, or its event, which then stops the run). -1: the whole maneuver.
  int last_phase = -1;
};

// Resolves a phase's target (FindSteadyStates5) and gain (LQR or explicit).
// Numerical failures are the status of the result (kTargetNotFound,
// kDesignFailed) with a message naming the phase; *out is set on kOk.
ManeuverStatus ResolvePhase(const SingleTrack5& car, const ManeuverPhase& phase, int index,
                            ResolvedPhase* out, std::string* message);

// Resolves every phase, simulates the closed loop (42) and summarises each
// phase. Throws std::invalid_argument on an invalid spec (naming the field).
ManeuverResult RunManeuver(const SingleTrack5& car, const ManeuverSpec& spec,
                           const ManeuverRunOptions& opts = {});

// The summary of each phase from a simulation of it (what RunManeuver does
// after simulating); exposed for tests.
std::vector<PhaseSummary> SummarizePhases(const ManeuverSpec& spec,
                                          const std::vector<ResolvedPhase>& phases,
                                          const SimulationResult& sim, int last_phase = -1);

// --- Tuning the LQR weights of one phase ------------------------------------
//
// NLopt's derivative-free subplex (LN_SBPLX; Rowan 1990) over the log10 of the
// diagonals of Q (5) and R (2), in the box [log10_min, log10_max]^7, starting
// from the phase's own weights (clamped into the box), with an initial step of
// initial_step decades. The cost of phase N (each evaluation simulates only up
// to the end of phase N; the earlier phases keep their controllers):
//   converged:      t_converge + saturation_weight * saturated_fraction
//   not converged:  D (1 + min(log10(e_final / tol), 6) / 6) + saturation_weight * saturated_fraction
// with D the phase's duration, so every non-converging design costs at least D
// and more the farther it ends from the target; a design that fails (LQR
// failure) or a failed simulation costs 3 D. NLopt's subplex is deterministic
// for a given start and budget, and so is the cost: the search is reproducible.
struct TuneOptions {
  int max_evals = 200;        // cost evaluations, >= 1 (a point met twice is simulated once)
  double log10_min = -3.0, log10_max = 3.0;
  double initial_step = 0.5;  // [decades]
  double saturation_weight = 10.0;  // [s] per unit saturated fraction
  double xtol_rel = 1e-4;     // NLopt's relative tolerance on the log-weights
  bool IsValid(std::string* error = nullptr) const;
};

struct TuneEvaluation {
  Vec<double, 5> q;
  Vec<double, 2> r;
  double cost = 0.0;
  bool converged = false;
  double t_converge = 0.0;
};

struct TuneResult {
  std::string message;     // NLopt's outcome
  int evaluations = 0;     // simulations run (<= max_evals)
  TuneEvaluation initial;  // the phase's own weights (the first evaluation)
  TuneEvaluation best;
  Gain5 k = Gain5::Zero();  // the LQR gain of the best weights
  PhaseSummary summary;     // of phase N with the best weights
  std::vector<TuneEvaluation> history;  // every evaluation in order
};

// Tunes the LQR weights of phase `phase` (its controller becomes kLqr, from
// its own Q, R when it has them, else eq 37). The targets of phases 0..N are
// resolved once, before the search. Throws std::invalid_argument on an
// invalid spec, phase index or options, and when a target of phases 0..N
// cannot be resolved (the message of ResolvePhase).
TuneResult TuneLqrWeights(const SingleTrack5& car, const ManeuverSpec& spec, int phase,
                          const TuneOptions& opts = {});

// The tuning cost (above) of one phase summary; `failed` for a design or
// simulation failure.
double TuneCost(const PhaseSummary& s, double phase_duration, double tolerance,
                const TuneOptions& opts, bool failed);

}  // namespace vbif::vehicle
