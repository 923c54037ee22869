// Branches of steady states of the single-track models while one input
// varies: MDBM seeds at several parameter values across the range, each seed
// continued both ways (skipping seeds on branches already found), with fold,
// branch-point, Hopf (frequency and first Lyapunov coefficient) and
// nonsmooth (tire saturation, wheel-speed sign) events located.
#pragma once

#include <string>

#include "vbif/continuation/export.h"
#include "vbif/continuation/seeding.h"
#include "vbif/vehicle/steady_state.h"

namespace vbif::vehicle {

struct BranchStudyOptions {
  double from = 1.0, to = 900.0;  // range of the varied parameter (SI units)
  int seeds = 5;                  // MDBM seeding at this many values, both ends included
  SteadyOptions steady;           // the MDBM search at each seed value
  // Threads for the MDBM searches at the seed values (independent, so they run
  // concurrently; the seeds are collected in seed-value order, so the result
  // does not depend on it). 0: std::thread::hardware_concurrency().
  int threads = 0;
  EquilibriumOptions continuation;  // param_index, p_min, p_max are set from the study
  // A branch whose states exceed this (inf-norm; the wheel speeds in rad/s
  // dominate) escapes to infinity: the drifting branches of Fig 8, whose v and
  // sigma grow without bound as omega -> 0 (the model has no aerodynamic
  // drag). It then ends with a SING point at the extrapolated asymptote.
  double escape_limit = 2e3;
  // Studies of several steering angles (the vector overload of
  // ContinueSteadyStates5): derive the study at -gamma from the one at +gamma
  // by the car's mirror symmetry (MirrorStudy5) instead of computing it. The
  // 5-DoF model with gamma'' = 0 is exactly symmetric under (gamma, v, sigma,
  // omega, Omega_r, Omega_f) -> (-gamma, v, -sigma, -omega, Omega_r, Omega_f)
  // (IEEE sign flips are exact, cos is even and sin odd), so the mirrored
  // branches are equilibria at -gamma to round-off and carry the same special
  // points; with gamma'' != 0 the option is ignored. Fig 8's driver uses it.
  bool use_mirror_symmetry = false;
};

// Study options with continuation steps suited to each model's varied input:
// Md in N m (ds 1, ds_max 20, 2000 steps per direction, range 1..900) and v
// in m/s (ds 0.1, ds_max 1, range 0.5..30). The 5-DoF seeding searches start
// from a coarser MDBM grid ({8, 8, 8, 5} nodes in v, sigma, omega, Sx_r) with
// one more refinement (depth 4) than FindSteadyStates5's default: finest
// cells about as fine, half the residual evaluations. Both searches are
// resolution-limited only next to folds, where two states can share a finest
// cell: over gamma = 3, 5, ..., 20 deg (8 values) x 101 Md in 1..900 N m this
// one finds 1138 of the default's 1139 states (not one at gamma = 3 deg,
// Md = 525.7 N m, by a fold) plus 4 that the default misses, and at the
// default seed values exactly the same states.
BranchStudyOptions DefaultStudy5();
BranchStudyOptions DefaultStudy25();

struct BranchStudyResult {
  SeededResult seeded;
  int seed_states = 0;  // states MDBM found over all seed values
  // Wall time [s] of the MDBM seed searches and of the continuation of every
  // branch from the seeds (seeded.wall_time).
  double seeding_seconds = 0.0;
  int seed_searches = 0;        // MDBM searches (one per seed value)
  long seed_evaluations = 0;    // residual evaluations of the MDBM grids, all searches
  bool mirrored = false;        // derived by MirrorStudy5 (no search, no continuation)
};

// 5-DoF model varying Md (param "Md") at fixed gamma [rad].
BranchStudyResult ContinueSteadyStates5(const SingleTrack5& car, double gamma,
                                        const BranchStudyOptions& opts);

// Several steering angles [rad], one study each, in the order given. All
// MDBM searches (every gamma and seed value) share one pool of opts.threads
// threads, and so do the continuations of the studies. With
// opts.use_mirror_symmetry a gamma whose mirror -gamma comes earlier in the
// list is MirrorStudy5 of that study (Fig 8: +-5, +-10, +-15 deg costs three
// studies). Each study's seeding_seconds is the sum of its searches' times.
struct BranchStudies {
  std::vector<BranchStudyResult> studies;
  double seeding_seconds = 0.0;       // wall time of all MDBM searches
  double continuation_seconds = 0.0;  // wall time of all continuations and mirrors
  int searches = 0;                   // MDBM searches
  long evaluations = 0;               // their residual evaluations
};
BranchStudies ContinueSteadyStates5(const SingleTrack5& car, const std::vector<double>& gammas,
                                    const BranchStudyOptions& opts);

// The 5-DoF state mirrored: (v, sigma, omega, Omega_r, Omega_f) ->
// (v, -sigma, -omega, Omega_r, Omega_f).
Eigen::VectorXd MirrorState5(const Eigen::VectorXd& x);

// The study at -gamma from the one at gamma (5-DoF, gamma'' = 0): every
// branch point, tangent, special point and null vector mirrored, gamma
// negated; eigenvalues, stability, test values, Hopf frequency and l1 are
// invariant (J_x(-) = S J_x S with S = diag(1, -1, -1, 1, 1)).
BranchStudyResult MirrorStudy5(const BranchStudyResult& study);

// 2.5-DoF model varying v at fixed gamma [rad].
BranchStudyResult ContinueSteadyStates25(const SingleTrack25& car, double gamma,
                                         const BranchStudyOptions& opts);

// Columns derived from each 5-DoF branch point: the slips Sx_r, Sy_r, Sx_f,
// Sy_f and the tires' saturation (0/1); for the 2.5-DoF model the slip angles
// alpha_r, alpha_f [rad] and saturation.
DerivedColumns DerivedColumns5(const SingleTrack5& car);
DerivedColumns DerivedColumns25(const SingleTrack25& car);

}  // namespace vbif::vehicle
