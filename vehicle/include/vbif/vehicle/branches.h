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
};

// Study options with continuation steps suited to each model's varied input:
// Md in N m (ds 1, ds_max 20, 2000 steps per direction, range 1..900) and v
// in m/s (ds 0.1, ds_max 1, range 0.5..30).
BranchStudyOptions DefaultStudy5();
BranchStudyOptions DefaultStudy25();

struct BranchStudyResult {
  SeededResult seeded;
  int seed_states = 0;  // states MDBM found over all seed values
  // Wall time [s] of the MDBM seed searches and of the continuation of every
  // branch from the seeds (seeded.wall_time).
  double seeding_seconds = 0.0;
};

// 5-DoF model varying Md (param "Md") at fixed gamma [rad].
BranchStudyResult ContinueSteadyStates5(const SingleTrack5& car, double gamma,
                                        const BranchStudyOptions& opts);

// 2.5-DoF model varying v at fixed gamma [rad].
BranchStudyResult ContinueSteadyStates25(const SingleTrack25& car, double gamma,
                                         const BranchStudyOptions& opts);

// Columns derived from each 5-DoF branch point: the slips Sx_r, Sy_r, Sx_f,
// Sy_f and the tires' saturation (0/1); for the 2.5-DoF model the slip angles
// alpha_r, alpha_f [rad] and saturation.
DerivedColumns DerivedColumns5(const SingleTrack5& car);
DerivedColumns DerivedColumns25(const SingleTrack25& car);

}  // namespace vbif::vehicle
