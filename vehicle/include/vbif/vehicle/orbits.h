// Periodic orbits of the 5-DoF car (Section 4.3, Fig 9(b-g)): the Hopf
// points of the steady-state branches within a range of the driving torque
// Md are located (LocateHopf), the orbits born at each are continued in Md
// (ContinueOrbitsFromHopf: collocation, Floquet multipliers, PD / LPC / NS
// and grazing (NSM) events), and the labelled orbits (every special point,
// plus orbits at requested Md values such as G = 487.7 and H = 541.5 N m for
// gamma = 10 deg) are re-solved on a finer adapted mesh and checked against
// CVODE's variational monodromy.
//
// A wheel speed crossing zero along an orbit (a wheel locking and turning
// back while the tire slides) is a grazing event of the Omega switching
// functions (graze_min:Omega_r / Omega_f); the tire is evaluated from
// velocities (SingleTrack5), so the branch continues through it.
#pragma once

#include <limits>
#include <string>
#include <vector>

#include "vbif/continuation/hopf.h"
#include "vbif/continuation/periodic.h"
#include "vbif/continuation/periodic_export.h"
#include "vbif/vehicle/branches.h"
#include "vbif/vehicle/single_track.h"

namespace vbif::vehicle {

// Orbit continuation options for the car: ntst 80, ncol 4, ds 0.05, ds_max 1
// (in the arclength norm, dominated by the wheel speeds in rad/s), mesh
// adaptation every 3 steps, 3000 steps, period_max 500 s.
PeriodicOptions DefaultOrbitOptions5();

struct OrbitStudyOptions {
  // Range of Md [N m] where Hopf points are sought (steady-state branches by
  // ContinueSteadyStates5 over it).
  double from = 480.0, to = 550.0;
  // The orbits are continued within [from, continue_to] (continue_to >= to;
  // NaN: to), so a branch can be followed beyond the Hopf search range.
  double continue_to = std::numeric_limits<double>::quiet_NaN();
  // The steady-state study (from / to are set from the fields above).
  BranchStudyOptions steady = DefaultStudy5();
  // Orbit continuation (param_index, p_min, p_max are set from the study).
  PeriodicOptions periodic = DefaultOrbitOptions5();
  // Orbits at these Md values are extracted from each branch (every crossing
  // of the value by the branch, corrected at fixed Md) as labelled orbits.
  std::vector<double> labels;
  // Labelled orbits are re-solved on an adapted mesh with refine_factor x the
  // branch's intervals (1: as on the branch), with mesh points on their
  // switching crossings, before their multipliers are reported and checked
  // against CVODE. Where that does not correct on the branch's Radau points
  // (a crossing through the front wheel's standstill, where the last Radau
  // point of an interval would sit on it) they are re-solved on Gauss
  // points (PeriodicOrbit::points says which).
  int refine_factor = 3;
  // Then, while the trivial multiplier of a labelled orbit is farther than
  // 0.1 monodromy_tol from 1, it is re-solved on twice the intervals, up to
  // min(max_refine_ntst, 8 refine_factor ntst) (the trivial multiplier's
  // distance from 1 is the a-posteriori error of the collocation monodromy).
  int max_refine_ntst = 1920;
  // EstimateUnreliableStability on every branch (split 2 and 4): where the
  // branch's multipliers have lost the trivial one (the steep segments after
  // the grazing points), the multipliers of its orbits' linearisation on the
  // finer mesh, reported beside the plain ones (OrbitPoint::
  // multipliers_estimated, n_unstable_estimated; docs/periodic-orbits.md).
  bool estimate_unreliable = true;
  // Then LocateEstimatedStabilityChanges (split 8) on every branch: each
  // change of the estimated stability by one multiplier or pair is located
  // and becomes a special point (LPC, PD or NS, test "estimated_...") and
  // so a labelled orbit.
  bool locate_estimated = true;
  // CVODE monodromy check of every labelled orbit (tolerance of agreement).
  // With it, a special point whose own refinement fails is refined from its
  // nearest refined neighbours (LabelledOrbit::refined_from); without it
  // such a point stays on the branch's mesh.
  bool check_monodromy = true;
  double monodromy_tol = 1e-6;
  // The period-doubled orbits from every period doubling of the Hopf
  // branches (SwitchAtPeriodDoubling, on twice the intervals), each a branch
  // of its own (OrbitBranchRun::parent), up to where it comes back to its
  // parent at another of its period doublings (a bubble: at gamma = 10 deg
  // the doubled orbits born at 488.089 N m come back at 488.5177), whose
  // own doubled branch is then not computed again. The period doublings
  // located from the stability estimate (test "estimated_...") are not
  // switched at: their branch's multipliers are not reliable there.
  bool switch_period_doubling = false;
  // With switch_period_doubling: how many times over (1: the doubled orbits
  // of the Hopf branches; 2: also theirs, of four times the period; ...; at
  // most 4). Level k is on 2^k ntst intervals.
  int period_doubling_levels = 1;

  bool IsValid(std::string* error) const;
};

// The nearest orbit on one side of a labelled special point that refines,
// and its CVODE check (LabelledOrbit::neighbours).
struct NeighbourCheck {
  int points = 0;  // how far along the branch: < 0 before the point, > 0 after
  // Refined; its multipliers are check's segment_deflated_collocation where
  // the check agrees per shooting segment only (as a labelled orbit's).
  OrbitPoint point;
  MonodromyCheck check;
};

// One labelled orbit: a special point of a branch or a requested Md value.
struct LabelledOrbit {
  std::string label;   // "PD", "NSM", ..., or "Md=487.7"
  int branch = 0;      // index into OrbitStudyResult::branches
  int special_point = -1;  // index in the branch's special_points, -1 for a requested value
  OrbitPoint point;    // the refined orbit with its multipliers
  bool refined = false;
  // 0: refined from its own orbit. Otherwise a special point whose own
  // refinement failed, refined from the nearest refined orbit this many
  // points along the branch (< 0 before it), carried to its period by
  // continuation at fixed period (the car's NSM at T = 78.84 s, 5 deg: -16;
  // with check_monodromy only).
  int refined_from = 0;
  // point's multipliers are SaltatedMultipliers' (the plain trivial one
  // stayed off, and the saltation matrices at the switching crossings bring
  // it ten times closer to 1: the field jumps there).
  bool saltated = false;
  std::string message;
  // Tires over the orbit: whether each exceeds its adhesion ellipse (enters
  // total sliding) somewhere, and the largest switching values.
  bool rear_saturates = false, front_saturates = false;
  MonodromyCheck check;
  bool checked = false;
  // Where the check of a special point's orbit cannot reach monodromy_tol
  // (check.limitation is not empty: the orbit touches a point where the
  // field is not Lipschitz, or is not resolved) and does not agree: on each
  // side of it, the nearest orbit on the branch that refines (1, 2, 4, ...,
  // 256 points away), refined like the labelled orbits, with its own check;
  // the one before it first (where one refines). On the car's NSM at
  // T = 76.46 s, 5 deg (between the front wheel's standstill and the car's
  // full stop) both agree per segment, with the transfer across the
  // standstill (factors 1.5e-8 and 2.3e-7 apart). (The NSM at T = 78.84 s
  // refines from its neighbour and agrees: refined_from.)
  std::vector<NeighbourCheck> neighbours;
  // With neighbours: their multipliers as CVODE confirms them, compared
  // (CompareOneSided, to monodromy_tol). Where they agree, point's
  // multipliers, trivial distance and stability are their limit
  // (one_sided_limit()): on the NSM at T = 76.46 s both sides are
  // superstable, 1 and four below 1e-13, and so is the limit.
  OneSidedMultipliers one_sided;
  bool one_sided_limit() const { return one_sided.agree && one_sided.limit.ok; }
  // point's multipliers are the check's segment_deflated_collocation
  // (ContinueOrbits5 reports those where the check agrees per shooting
  // segment only), not the branch's plain ones.
  bool deflated_per_segment() const { return checked && check.agree_per_segment; }
};

struct OrbitBranchRun {
  HopfResult hopf;  // of the branch, or of its parent's (a period-doubled branch)
  double l1 = std::numeric_limits<double>::quiet_NaN();  // of the HB point, if reported
  int steady_branch = -1;   // index in steady.seeded.runs
  // A period-doubled branch (switch_period_doubling): the index of its
  // parent in OrbitStudyResult::branches and of the parent's special point
  // (the PD) it was born at, and where it ended coming back to the parent
  // (result.status kRejoined) the parent's PD it came back at (-1 if none
  // matches the end). -1 for a branch from a Hopf point.
  int parent = -1, parent_special_point = -1, rejoins_special_point = -1;
  int level = 0;  // 0 for a Hopf branch, its parent's + 1 for a period-doubled one
  PeriodicResult result;
  // LocateEstimatedStabilityChanges: one line per estimated change.
  std::vector<std::string> estimate_locations;
};

struct OrbitStudyResult {
  BranchStudyResult steady;
  std::vector<OrbitBranchRun> branches;
  std::vector<LabelledOrbit> labelled;
  std::vector<std::string> messages;
  double steady_seconds = 0.0, orbit_seconds = 0.0, estimate_seconds = 0.0, check_seconds = 0.0;
};

// Throws std::invalid_argument naming the field on invalid options.
OrbitStudyResult ContinueOrbits5(const SingleTrack5& car, double gamma,
                                 const OrbitStudyOptions& options);

// The orbit-profile columns of the 5-DoF car: slips Sx_r, Sy_r, Sx_f, Sy_f
// and the saturation flags of each tire (DescribeTires5).
ProfileColumns OrbitProfileColumns5(const SingleTrack5& car);

}  // namespace vbif::vehicle
