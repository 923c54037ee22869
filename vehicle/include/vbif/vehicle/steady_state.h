// Every steady state of the single-track models in a box of states, without an
// initial guess (MDBM seeding, Newton polish), with stability and the paper's
// classification (Section 4.1, criteria (29)-(30)).
#pragma once

#include <Eigen/Core>
#include <complex>
#include <string>
#include <vector>

#include "vbif/vehicle/single_track.h"

namespace vbif::vehicle {

enum class SteadyType { kCornering, kDonut, kDrifting, kOther };
const char* ToString(SteadyType t);

// Classification of Section 4.1: cornering when neither tire slides totally
// (29); with the rear tire sliding totally and the front one not (30), a
// donut when the car turns the way it is steered (omega gamma > 0) and
// drifting when it turns against the steering (omega gamma < 0); anything
// else (front tire saturated, no steering, ...) is "other".
SteadyType Classify(bool saturated_rear, bool saturated_front, double omega, double gamma);

// A closed interval per named state.
struct BoxRange {
  std::string name;
  double lower = 0.0, upper = 0.0;
};

// The Newton solver that polishes the MDBM candidates.
enum class Polisher {
  kNative,  // vbif's damped Newton (SolveNewton)
  kKinsol,  // SUNDIALS KINSOL with line search (SolveKinsol)
};

struct SteadyOptions {
  // The box; each entry names a state of the search coordinates (5-DoF: v,
  // sigma, omega and Sx_r; 2.5-DoF: sigma, omega). Missing entries take the
  // defaults below. Throws std::invalid_argument on an unknown name, an empty,
  // inverted or non-finite interval.
  std::vector<BoxRange> box;
  int grid = 0;   // initial MDBM grid points per dimension; 0 = the model's default
  // Initial MDBM grid points for each search coordinate (5-DoF: 4 entries,
  // 2.5-DoF: 2); overrides `grid` when not empty.
  std::vector<int> grid_points;
  int depth = 3;  // MDBM refinement depth (each level halves the kept cells)
  double tol_stability = 1e-9;  // Re(lambda) > tol counts as unstable [1/s]
  Polisher polisher = Polisher::kNative;  // both converge to the same roots; native is faster
};

struct SteadyState {
  Eigen::VectorXd x;  // the model's states (5-DoF: v, sigma, omega, Omega_r, Omega_f)
  // 5-DoF slips (eqs 11, 13); for the 2.5-DoF model Sx = 0 and Sy = tan(alpha).
  double Sx_r = 0.0, Sy_r = 0.0, Sx_f = 0.0, Sy_f = 0.0;
  bool saturated_rear = false, saturated_front = false;
  Eigen::VectorXcd eigenvalues;  // of J_x, sorted by decreasing real part
  int n_unstable = 0;
  SteadyType type = SteadyType::kOther;
  double residual = 0.0;  // |f(x)|_inf after the polish
};

enum class SteadyStatus { kOk, kTooManyCells };

struct SteadyResult {
  SteadyStatus status = SteadyStatus::kOk;
  std::string message;
  std::vector<SteadyState> states;  // sorted by the first state coordinate
  long evaluations = 0;             // residual evaluations by MDBM
  int candidates = 0;               // MDBM candidates polished
  double seconds = 0.0;
};

// The effective search box (defaults filled in), in the order of the search
// coordinates: 5-DoF v, sigma, omega, Sx_r; 2.5-DoF sigma, omega.
std::vector<BoxRange> EffectiveBox5(const SteadyOptions& opts, double md);
std::vector<BoxRange> EffectiveBox25(const SteadyOptions& opts);

// 5-DoF steady states at (gamma, Md). MDBM works in (v, sigma, omega, Sx_r):
// the front wheel speed follows from F_x,f = 0 <=> S_x,f = 0 (eq 27), i.e.
// r Omega_f = v cos(gamma) + (sigma + q omega) sin(gamma), and the rear wheel
// speed from its slip, r Omega_r = v / (1 - Sx_r). The rear wheel equation
// F_x,r = Md/r cannot be eliminated as well: for mu < mu0 the longitudinal
// force is not monotonic in the wheel speed (it peaks above the sliding level
// before the tire saturates), so it can have up to three roots, and a residual
// in (v, sigma, omega) alone would be multivalued. Each MDBM candidate is
// polished with Newton on the full 5-D system f(x) = 0.
SteadyResult FindSteadyStates5(const SingleTrack5& car, double gamma, double md,
                               const SteadyOptions& opts = SteadyOptions());

// 2.5-DoF steady states at (gamma, v), MDBM in (sigma, omega).
SteadyResult FindSteadyStates25(const SingleTrack25& car, double gamma, double v,
                                const SteadyOptions& opts = SteadyOptions());

// Slips, saturation and type of a state x (no linearization): what branch
// tables need at every point.
SteadyState DescribeTires5(const SingleTrack5& car, const Eigen::VectorXd& x, double gamma,
                           double md);
SteadyState DescribeTires25(const SingleTrack25& car, const Eigen::VectorXd& x, double gamma,
                            double v);

// DescribeTires plus the residual, the eigenvalues of J_x and n_unstable.
SteadyState Describe5(const SingleTrack5& car, const Eigen::VectorXd& x, double gamma, double md,
                      double tol_stability = 1e-9);
SteadyState Describe25(const SingleTrack25& car, const Eigen::VectorXd& x, double gamma,
                       double v, double tol_stability = 1e-9);

}  // namespace vbif::vehicle
