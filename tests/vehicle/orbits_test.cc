// Periodic orbits of the 5-DoF car at gamma = 10 deg (Section 4.3, Fig 9(d,e)):
// the orbits born at the Hopf point of the cornering branch, against
// independent checks.
//
// Independent references:
//  - CVODE's variational monodromy (CheckMonodromy) at the labelled orbits:
//    the collocation multipliers must agree to 1e-6 (the collocation error on
//    the refined mesh is ~1e-9 there, CVODE runs at rtol 1e-11).
//  - The paper: a supercritical Hopf point (a stable orbit at onset), the
//    orbit G at Md = 487.7 N m stable with both tires inside their adhesion
//    ellipses, then a period doubling, then the jump in amplitude through a
//    nonsmooth (grazing) point after which the orbit is stable again.
//  - Invariants: every reported PD / LPC / NS changes n_unstable by the
//    expected count (1, 1, 2), and the detection reports no PD / LPC / NS on
//    the steep segment after the grazing point (the Jacobian is exact on
//    each side, so no spurious one may appear there). The one genuine
//    change of stability on each steep segment is located from the
//    split-mesh estimate instead (test names "estimated_...", confirmed by
//    CVODE: StabilityReturnIsLocatedOnEachSteepSegment...).
#include "vbif/vehicle/orbits.h"

#include "vbif/continuation/hopf.h"
#include "vbif/continuation/periodic_export.h"
#include "vbif/core/cvode.h"
#include "vbif/core/eigen_instances.h"
#include "vbif/vehicle/branches.h"
#include "vbif/vehicle/simulate.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <complex>
#include <cstdlib>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

namespace vbif::vehicle {
namespace {

constexpr double kGamma10 = 10.0 * M_PI / 180.0;

// A labelled orbit that agrees with CVODE per shooting segment only reports
// the collocation's multipliers deflated per segment, not its plain ones.
void ExpectReportsDeflatedPerSegment(const LabelledOrbit& lo) {
  const FloquetResult d = ClassifyDeflatedMultipliers(lo.check.segment_deflated_collocation, 1e-6);
  EXPECT_EQ(lo.point.multipliers, d.multipliers);
  EXPECT_EQ(lo.point.trivial_distance, d.trivial_distance);
  EXPECT_EQ(lo.point.n_unstable, d.n_unstable);
}

const OrbitStudyResult& Study10() {
  static const OrbitStudyResult r = [] {
    OrbitStudyOptions o;
    o.from = 486.0;
    o.to = 489.0;
    o.labels = {487.7};
    o.steady.seeds = 2;
    o.periodic.max_steps = 400;
    return ContinueOrbits5(SingleTrack5(), kGamma10, o);
  }();
  return r;
}

TEST(CarOrbits, SupercriticalHopfThenPeriodDoublingThenGrazingJump) {
  const OrbitStudyResult& r = Study10();
  ASSERT_EQ(r.branches.size(), 1u);
  const OrbitBranchRun& b = r.branches[0];
  // Hopf point of the cornering branch (the value of Fig 9(a) at 10 deg).
  EXPECT_NEAR(b.hopf.param_value, 487.514, 2e-3);
  const auto& pts = b.result.branch.points;
  ASSERT_GT(pts.size(), 10u);
  // Supercritical: the orbits near onset are stable.
  for (int i = 1; i < 5; ++i) EXPECT_TRUE(pts[i].stable) << "point " << i;
  const OrbitSpecialPoint* pd = nullptr;
  const OrbitSpecialPoint* graze = nullptr;
  for (const OrbitSpecialPoint& sp : b.result.branch.special_points) {
    if (sp.type == PointType::kPeriodDoubling && !pd) pd = &sp;
    if (sp.type == PointType::kNonsmooth && sp.test_name == "graze_max:adhesion_front") graze = &sp;
    // Every reported PD / LPC / NS explains its stability change.
    if (sp.type == PointType::kPeriodDoubling || sp.type == PointType::kFoldOfCycles) {
      EXPECT_EQ(std::abs(sp.delta_unstable), 1) << ToString(sp.type) << " at " << sp.point.param;
    }
    if (sp.type == PointType::kNeimarkSacker) {
      EXPECT_EQ(std::abs(sp.delta_unstable), 2);
    }
  }
  ASSERT_NE(pd, nullptr);
  EXPECT_EQ(pd->status, SpecialPointStatus::kConverged);
  EXPECT_NEAR(pd->point.param, 488.089, 2e-3);
  EXPECT_EQ(pd->n_unstable_before, 0);
  EXPECT_EQ(pd->n_unstable_after, 1);
  // A multiplier at -1 on the located orbit.
  double dist = 1e9;
  for (auto mu : pd->point.multipliers) dist = std::min(dist, std::abs(mu + 1.0));
  EXPECT_LT(dist, 1e-6);
  // The grazing of the front tire's ellipse lies inside the amplitude jump
  // (the branch is nearly vertical there), the amplitude has grown several
  // fold since the PD, and the orbits after it are stable.
  ASSERT_NE(graze, nullptr);
  EXPECT_GT(graze->point.amplitude, 5.0 * pd->point.amplitude);
  bool after = false;
  for (const OrbitPoint& p : pts) {
    if (p.s > graze->point.s) after = true;
    if (!after) continue;
    // No fold, PD or NS on the steep segment after the grazing.
    EXPECT_TRUE(p.type == PointType::kRegular || p.type == PointType::kEndPoint ||
                p.type == PointType::kNonsmooth)
        << ToString(p.type) << " at " << p.param;
  }
  EXPECT_TRUE(pts.back().stable);
  EXPECT_GT(pts.back().amplitude, 25.0);
}

TEST(CarOrbits, LabelledOrbitsAgreeWithCvodeMonodromy) {
  const OrbitStudyResult& r = Study10();
  bool saw_g = false, saw_pd = false, saw_nsm = false;
  for (const LabelledOrbit& lo : r.labelled) {
    if (lo.label == "Md=487.7") {
      saw_g = true;
      // Orbit G: stable, both tires inside their ellipses all along.
      EXPECT_TRUE(lo.point.stable);
      EXPECT_FALSE(lo.rear_saturates);
      EXPECT_FALSE(lo.front_saturates);
      ASSERT_TRUE(lo.checked);
      EXPECT_TRUE(lo.check.agree) << lo.check.message;
    }
    if (lo.label == "PD" && !saw_pd) {
      saw_pd = true;
      ASSERT_TRUE(lo.checked);
      EXPECT_TRUE(lo.check.agree) << lo.check.message;
    }
    // The rear tire's grazing (NSM 488.51326): a strongly non-normal
    // monodromy, refined on 480 intervals by its plain trivial multiplier
    // (4.5e-8) and agreeing to 2.6e-7. Deflating its trivial multiplier,
    // which stays near 1 where the others are off, stopped the refinement
    // early in a trial (fig9bg path: 240 intervals, 4.8e-5 apart); the
    // deflation is therefore kept to folds (PeriodicOptions::deflate_trivial).
    if (lo.label == "NSM" && std::abs(lo.point.param - 488.5132648) < 3e-7) {
      saw_nsm = true;
      ASSERT_TRUE(lo.checked);
      EXPECT_GE(lo.point.orbit.ntst(), 480);
      EXPECT_TRUE(lo.check.agree) << lo.check.message;
    }
  }
  EXPECT_TRUE(saw_g);
  EXPECT_TRUE(saw_pd);
  EXPECT_TRUE(saw_nsm);
}

// Orbit H (541.5 N m): both tires saturate along it and the front wheel
// nearly stops while rolling (a stiff segment). With mesh points on the
// switching crossings of the adhesion ellipses (where f is only C^1) the
// collocation monodromy converges with the mesh and agrees with CVODE's
// (restarted at each crossing) to the 1e-6; with the crossings inside
// intervals it agreed only to 2e-6 .. 3e-4 on 240 .. 480 intervals.
TEST(CarOrbits, OrbitHAgreesWithCvodeMonodromy) {
  OrbitStudyOptions o;
  o.from = 486.0;
  o.to = 489.0;
  o.continue_to = 541.6;
  o.labels = {541.5};
  o.steady.seeds = 2;
  const OrbitStudyResult r = ContinueOrbits5(SingleTrack5(), kGamma10, o);
  const LabelledOrbit* h = nullptr;
  for (const LabelledOrbit& lo : r.labelled)
    if (lo.label == "Md=541.5") h = &lo;
  ASSERT_NE(h, nullptr);
  ASSERT_TRUE(h->refined) << h->message;
  EXPECT_TRUE(h->rear_saturates);
  EXPECT_TRUE(h->front_saturates);
  ASSERT_TRUE(h->checked);
  EXPECT_TRUE(h->check.agree) << h->check.message;
  // CVODE stopped and restarted at the four crossings of the ellipses.
  EXPECT_GE(h->check.restarts, 4);
  const VectorField vf = MakeVectorField(SingleTrack5());
  EXPECT_LT(SwitchingMeshDistance(vf, h->point.orbit), 1e-6);
}

// Every labelled orbit either agrees with CVODE or says why the comparison
// cannot reach the tolerance (the PD and LPC at 488.5177 N m lie 2e-8 N m
// apart: the multiplier 1 is nearly double, a Jordan block).
// ... and the reason given fits the figures: ill-conditioned multipliers
// only where the matrices themselves agree (on the rear tire's grazing orbit
// at 488.51326 N m the matrices differ by ~3e-6 with condition number ~7:
// that is the collocation's resolution of the orbit, its trivial multiplier
// off by ~6e-7 on 1920 intervals, not the conditioning, which the check
// used to say).
// The PD 2e-8 N m from the fold of cycles at 488.5177 N m is smooth and
// agrees once CVODE's tolerance is tightened from 1e-11 (matrices 1.9e-7,
// multipliers 1.2e-6 apart: CVODE's own error) to 1e-12 (5e-8, 3.2e-7).
TEST(CarOrbits, LabelledOrbitsAgreeOrSayWhyNot) {
  const OrbitStudyResult& r = Study10();
  constexpr double kTol = 1e-6;  // OrbitStudyOptions::monodromy_tol
  bool second_pd = false;
  for (const LabelledOrbit& lo : r.labelled) {
    ASSERT_TRUE(lo.checked) << lo.label;
    // The PD next to the fold of cycles: shooting in 8 segments (its
    // closure in one is above 1e-8) the assembled matrices' multipliers
    // differ by 1.3e-6, but the segments' factors agree (8e-10 on the fig9bg
    // path) and so do the multipliers deflated per segment (2e-7), at
    // CVODE's rtol 1e-11. (Before the comparison per segment, the retry in
    // 64 segments agreed to 9.6e-8; before that retry, only rtol 1e-12 did,
    // by 6.3e-7.)
    if (lo.label == "PD" && std::abs(lo.point.param - 488.5177) < 1e-3) {
      second_pd = true;
      EXPECT_TRUE(lo.check.agree) << lo.check.message;
      EXPECT_TRUE(lo.check.agree_per_segment) << lo.check.message;
      EXPECT_EQ(lo.check.segments, 8) << lo.check.message;
      EXPECT_LE(lo.check.segment_difference, kTol) << lo.check.message;
      EXPECT_LE(lo.check.segment_deflated_difference, kTol) << lo.check.message;
      EXPECT_GT(lo.check.multiplier_difference, kTol) << lo.check.message;
      EXPECT_EQ(lo.check.cvode_rtol, 1e-11) << lo.check.message;
      // The reported multipliers are the deflated ones: -1 and the trivial 1.
      EXPECT_TRUE(lo.deflated_per_segment());
      ExpectReportsDeflatedPerSegment(lo);
      EXPECT_NEAR(lo.point.trivial_distance, 0.0, 1e-9);
    }
    // Where the retry in segments was kept, the message says what the first
    // run gave, in its first clause.
    {
      const std::string& msg = lo.check.message;
      const size_t at = msg.find(" segments: multiplier difference ");
      const size_t at1 = msg.find(" segment: multiplier difference ");
      if (at != std::string::npos || at1 != std::string::npos) {
        EXPECT_EQ(lo.check.segments, 64) << msg;
        const size_t limit = msg.find("; not attainable");
        EXPECT_LT(std::min(at, at1), limit) << msg;
      }
    }
    // Where CVODE was tightened, the message says so at the end of its
    // first clause: right before the next clause ("; not attainable", or
    // the product's condition number) or at its end.
    if (lo.check.cvode_change > 0.0) {
      const std::string& msg = lo.check.message;
      const size_t at = msg.find(" (CVODE at rtol ");
      ASSERT_NE(at, std::string::npos) << msg;
      const size_t close = msg.find(')', at);
      ASSERT_NE(close, std::string::npos) << msg;
      EXPECT_TRUE(close + 1 == msg.size() || msg.compare(close + 1, 2, "; ") == 0) << msg;
    }
    if (lo.check.agree) continue;
    EXPECT_FALSE(lo.check.limitation.empty())
        << lo.label << " at " << lo.point.param << ": " << lo.check.message;
    if (lo.check.matrix_difference > kTol) {
      EXPECT_EQ(lo.check.limitation.find("ill-conditioned"), std::string::npos)
          << lo.label << " at " << lo.point.param << ": " << lo.check.message;
    }
  }
  EXPECT_TRUE(second_pd);
}

// Why the assembled monodromies of the front tire's grazing orbit (the NSM
// at 488.5133 N m, 10 deg) cannot agree with CVODE's while its neighbours'
// do, and how they are compared instead: it is an ill-conditioned product
// of the intervals' transfer matrices, the flow
// over tau ~ 0.4..1 growing ~1e12 times against |M| ~ 21 (ProductCondition
// 7.6e11 measured here and on the fig9bg study's path),
// so per-interval errors of the stiff wheel modes (~1e-3: Radau IIA's
// stability function at h T lambda ~ -4) are amplified past any tolerance;
// on the car's orbits that agree it is 29 to 2.2e8 (G: 342 here). The
// bounds sit a decade or more from the measured values.
TEST(CarOrbits, TheFrontTireGrazingOrbitIsAnIllConditionedProduct) {
  const OrbitStudyResult& r = Study10();
  const LabelledOrbit* front = nullptr;
  const LabelledOrbit* g = nullptr;
  for (const LabelledOrbit& lo : r.labelled) {
    if (lo.label == "Md=487.7") g = &lo;
    if (lo.special_point < 0) continue;
    const OrbitSpecialPoint& sp = r.branches[lo.branch].result.branch.special_points[lo.special_point];
    if (sp.test_name == "graze_max:adhesion_front") front = &lo;
  }
  ASSERT_NE(front, nullptr);
  ASSERT_NE(g, nullptr);
  ASSERT_TRUE(front->checked && g->checked);
  EXPECT_GT(front->check.product_condition, 1e10) << front->check.message;
  EXPECT_LT(g->check.product_condition, 1e4) << g->check.message;
  EXPECT_TRUE(g->check.agree) << g->check.message;
  EXPECT_FALSE(g->check.agree_per_segment) << g->check.message;
  // The assembled monodromies differ (their error is ~kappa eps |M|), but
  // compared per shooting segment the factors agree and so do the
  // multipliers with the trivial one deflated per segment: 1 and ~4e-13
  // (the plain product's: 1 + 8e-4 and 1.6e-6). Those are reported.
  EXPECT_GT(front->check.matrix_difference, 1e-6) << front->check.message;
  EXPECT_TRUE(front->check.agree) << front->check.message;
  EXPECT_TRUE(front->check.agree_per_segment) << front->check.message;
  EXPECT_LE(front->check.segment_difference, 1e-6) << front->check.message;
  EXPECT_LE(front->check.segment_deflated_difference, 1e-6) << front->check.message;
  // The check's message leads with the comparison that agrees, not with the
  // assembled matrices' difference (which is above the tolerance here).
  EXPECT_EQ(front->check.message.rfind("agree per segment: factors ", 0), 0u) << front->check.message;
  EXPECT_EQ(g->check.message.rfind("agree: matrix difference ", 0), 0u) << g->check.message;
  EXPECT_TRUE(front->deflated_per_segment());
  ExpectReportsDeflatedPerSegment(*front);
  ASSERT_EQ(front->point.multipliers.size(), 5);
  EXPECT_LT(front->point.trivial_distance, 1e-7);
  EXPECT_EQ(front->point.n_unstable, 0);
  EXPECT_LT(std::abs(front->point.multipliers[1]), 1e-9);
  // Its message says so, with the plain multipliers it replaces.
  EXPECT_NE(front->message.find("multipliers deflated per shooting segment, as CVODE confirms them; "
                                "the plain ones"),
            std::string::npos)
      << front->message;
}

// gamma = 15 deg: the subcritical branch's fold of cycles (514.905 N m).
// Its multiplier 1 is double and defective: the plain eigenvalues of the
// two monodromies differ by ~sqrt(d) (1.8e-4 measured), far past the 1e-6
// tolerance, while the matrices agree to 2.9e-10; with the trivial multiplier
// deflated by the orbit's direction (MonodromyCheck::deflated_difference)
// they agree to O(d) (1.9e-8 measured). The multipliers reported for the
// orbit are the deflated ones (PeriodicOptions::deflate_trivial): the
// trivial one and the fold's, 1 + 2.1e-11 and 1 + 8.5e-9 (plain: 1 +-
// 1.5e-5 i), so the labelled orbit's trivial distance meets the refinement
// goal (1e-7) on 240 intervals rather than never (1920 before).
const OrbitStudyResult& Study15() {
  static const OrbitStudyResult r = [] {
    OrbitStudyOptions o;
    o.from = 500.0;
    o.to = 520.0;
    o.steady.seeds = 2;
    return ContinueOrbits5(SingleTrack5(), 15.0 * M_PI / 180.0, o);
  }();
  return r;
}

// The rear tire's grazing orbit at 10 deg (NSM at 488.5133 N m, T = 39.6 s)
// is strongly unstable (a multiplier near -2.8e10): its plain multipliers
// agree with CVODE's to ~1e-7, while the deflated ones (the trivial
// multiplier replaced by 10.05 against CVODE's 11.83) differ by 0.18. The
// message says why: the matrices' relative difference ~1.4e-7 is ~1.8e4 in
// absolute terms next to |M| ~ 1e11, which those small multipliers take
// whole.
TEST(CarOrbits, StronglyUnstableOrbitsDeflatedDifferenceIsExplained) {
  const OrbitStudyResult& r = Study10();
  const LabelledOrbit* rear = nullptr;
  for (const LabelledOrbit& lo : r.labelled) {
    if (lo.special_point < 0) continue;
    const OrbitSpecialPoint& sp = r.branches[lo.branch].result.branch.special_points[lo.special_point];
    if (sp.test_name == "graze_max:adhesion_rear") rear = &lo;
  }
  ASSERT_NE(rear, nullptr);
  ASSERT_TRUE(rear->checked);
  const MonodromyCheck& c = rear->check;
  EXPECT_TRUE(c.agree) << c.message;
  EXPECT_FALSE(c.agree_per_segment) << c.message;
  EXPECT_LE(c.multiplier_difference, 1e-6) << c.message;
  EXPECT_GT(c.deflated_difference, 1e-6) << c.message;
  EXPECT_NE(c.message.find("(the deflated ones differ by "), std::string::npos) << c.message;
  EXPECT_NE(c.message.find(": within the matrices' difference in absolute terms"), std::string::npos)
      << c.message;
}

TEST(CarOrbits, FoldOfCyclesAtFifteenDegreesAgreesWithCvodeDeflated) {
  const OrbitStudyResult& r = Study15();
  const LabelledOrbit* lpc = nullptr;
  for (const LabelledOrbit& lo : r.labelled)
    if (lo.label == "LPC") lpc = &lo;
  ASSERT_NE(lpc, nullptr);
  ASSERT_TRUE(lpc->checked);
  // Below the Hopf point (516.1 N m): the branch is subcritical.
  EXPECT_GT(lpc->point.param, 514.0);
  EXPECT_LT(lpc->point.param, 516.0);
  EXPECT_LT(lpc->check.matrix_difference, 1e-6) << lpc->check.message;
  EXPECT_GT(lpc->check.multiplier_difference, 1e-6) << lpc->check.message;
  EXPECT_LT(lpc->check.deflated_difference, 1e-6) << lpc->check.message;
  EXPECT_TRUE(lpc->check.agree) << lpc->check.message;
  // Both multipliers at the fold are 1 to the refinement goal.
  int at_one = 0;
  for (const auto& mu : lpc->point.multipliers) at_one += std::abs(mu - 1.0) < 1e-7;
  EXPECT_EQ(at_one, 2);
  EXPECT_LT(lpc->point.trivial_distance, 1e-7);
  EXPECT_EQ(lpc->point.n_unstable, 0);
}

// gamma = 15 deg: the second grazing point (NSM near 515.18 N m, after the
// PD). Its multipliers are ill-conditioned as eigenvalues of the assembled
// monodromy (condition number 1.8e4): CVODE's single shooting differs from
// the collocation by 1.1e-4 even at rtol 1e-13, with the matrices 2e-7
// apart. Shot in 64 segments from the orbit's mesh points (each factor from
// Phi = I, the product eigensolver on the factors), it agrees at rtol 1e-11
// to 1.4e-8. The check's own tolerance is the bound.
TEST(CarOrbits, GrazingOrbitAtFifteenDegreesAgreesWithCvodeInSegments) {
  const OrbitStudyResult& r = Study15();
  const LabelledOrbit* nsm = nullptr;
  for (const LabelledOrbit& lo : r.labelled)
    if (lo.label == "NSM" && std::abs(lo.point.param - 515.1816) < 2e-3) nsm = &lo;
  ASSERT_NE(nsm, nullptr);
  ASSERT_TRUE(nsm->checked);
  EXPECT_TRUE(nsm->check.agree) << nsm->check.message;
  EXPECT_EQ(nsm->check.segments, 64) << nsm->check.message;
  EXPECT_LT(nsm->check.multiplier_difference, 1e-6) << nsm->check.message;
  // What one segment gave is in the message, and it did not agree.
  const std::string key = " (1 segment: multiplier difference ";
  const size_t at = nsm->check.message.find(key);
  ASSERT_NE(at, std::string::npos) << nsm->check.message;
  EXPECT_GT(std::stod(nsm->check.message.substr(at + key.size())), 1e-6) << nsm->check.message;
}

// The period-doubled orbits at gamma = 10 deg (switch_period_doubling):
// born stable at the first period doubling (488.089 N m, where the
// primary orbit loses its stability: the car then oscillates with twice the
// period), they come back to the primary branch at its second one
// (488.5177), a period-doubling bubble, so the second one's doubled branch
// is the same and is not computed again. Independent checks: CVODE's
// monodromy on every labelled orbit of the doubled branch, and CVODE's flow
// from a doubled orbit, which returns after its period but not after half
// of it.
// The branch from the Hopf point at 10 deg over 486-489 N m, through both
// period doublings, with the period-doubled orbits (levels deep).
OrbitStudyOptions PeriodDoublingStudy10(int levels) {
  OrbitStudyOptions o;
  o.from = 486.0;
  o.to = 489.0;
  o.steady.seeds = 2;
  o.periodic.max_steps = 400;
  o.switch_period_doubling = true;
  o.period_doubling_levels = levels;
  return o;
}

TEST(CarOrbits, PeriodDoubledOrbitsFormABubbleBetweenThePeriodDoublings) {
  const OrbitStudyOptions o = PeriodDoublingStudy10(1);
  const OrbitStudyResult r = ContinueOrbits5(SingleTrack5(), kGamma10, o);
  ASSERT_EQ(r.branches.size(), 2u);
  const PeriodicBranch& primary = r.branches[0].result.branch;
  const OrbitBranchRun& d = r.branches[1];
  EXPECT_EQ(r.branches[0].parent, -1);
  ASSERT_EQ(d.parent, 0);
  ASSERT_EQ(d.result.status, ContinuationStatus::kRejoined) << d.result.message;
  ASSERT_GE(d.parent_special_point, 0);
  ASSERT_GE(d.rejoins_special_point, 0);
  const OrbitSpecialPoint& pd1 = primary.special_points[d.parent_special_point];
  const OrbitSpecialPoint& pd2 = primary.special_points[d.rejoins_special_point];
  EXPECT_EQ(pd1.type, PointType::kPeriodDoubling);
  EXPECT_EQ(pd2.type, PointType::kPeriodDoubling);
  EXPECT_NEAR(pd1.point.param, 488.0890, 1e-4);
  EXPECT_NEAR(pd2.point.param, 488.5177, 1e-4);
  const auto& pts = d.result.branch.points;
  ASSERT_GT(pts.size(), 10u);
  // Onset: twice the period, stable (the doubled orbits exist where the
  // primary one is unstable: a supercritical period doubling).
  EXPECT_NEAR(pts[1].period, 2.0 * pd1.point.period, 1e-2 * pd1.point.period);
  EXPECT_TRUE(pts[1].stable);
  // The end next to the second period doubling, the primary orbit traversed
  // twice: 1e-3 N m tells it from the near-vertical segment 4e-3 N m below
  // it (measured 1.4e-5 N m and 1.3e-4 relative in the period: the last
  // point is a step before the tip of the doubled branch's parabola in Md).
  EXPECT_EQ(pts.back().type, PointType::kEndPoint);
  EXPECT_NEAR(pts.back().param, pd2.point.param, 1e-3);
  EXPECT_NEAR(pts.back().period, 2.0 * pd2.point.period, 1e-3 * pts.back().period);
  for (const OrbitPoint& q : pts) {
    EXPECT_GE(q.param, pd1.point.param - 1e-6);
    EXPECT_LE(q.param, pd2.point.param + 1e-6);
  }
  // The doubled orbits' own period doubling (to period 4) comes first.
  const OrbitSpecialPoint* pd4 = nullptr;
  for (const OrbitSpecialPoint& sp : d.result.branch.special_points)
    if (sp.type == PointType::kPeriodDoubling && !pd4) pd4 = &sp;
  ASSERT_NE(pd4, nullptr);
  EXPECT_NEAR(pd4->point.param, 488.1202, 1e-3);
  EXPECT_EQ(pd4->n_unstable_before, 0);
  EXPECT_EQ(pd4->n_unstable_after, 1);
  // Every labelled orbit of the doubled branch agrees with CVODE.
  int labelled = 0;
  for (const LabelledOrbit& lo : r.labelled) {
    if (lo.branch != 1) continue;
    ++labelled;
    ASSERT_TRUE(lo.checked) << lo.label;
    EXPECT_TRUE(lo.check.agree) << lo.label << " at " << lo.point.param << ": " << lo.check.message;
  }
  EXPECT_GE(labelled, 5);
  // CVODE's flow from the doubled orbit at its own period doubling: back
  // after T (the check's closure, 7e-9 measured) and far off after T / 2.
  const LabelledOrbit* at4 = nullptr;
  for (const LabelledOrbit& lo : r.labelled)
    if (lo.branch == 1 && lo.label == "PD" && !at4) at4 = &lo;
  ASSERT_NE(at4, nullptr);
  EXPECT_LT(at4->check.closure, 1e-6);
  const VectorField vf = MakeVectorField(SingleTrack5());
  const PeriodicOrbit& orb = at4->point.orbit;
  OdeProblem pr;
  pr.rhs = [&](double, const Eigen::VectorXd& x, Eigen::VectorXd* dx) { return vf.F(x, orb.params, dx); };
  CvodeOptions co;
  co.rtol = 1e-10;
  co.atol = 1e-10;
  const Eigen::VectorXd u0 = orb.profile.col(0);
  const CvodeResult half = IntegrateOde(pr, 0.0, u0, 0.5 * orb.period, {}, co);
  ASSERT_EQ(half.status, CvodeStatus::kSuccess) << half.message;
  EXPECT_GT((half.x - u0).lpNorm<Eigen::Infinity>(), 0.1) << (half.x - u0).transpose();
}

// period_doubling_levels 2: the doubled orbits' own first period doubling
// (488.1202 N m) gives orbits of four times the primary's period, which come
// back to the doubled branch at its second one (488.1878, the mirror image
// of the primary's pair at 488.5177): a bubble within the bubble, the start
// of a period-doubling cascade (the next, to period 8, at 488.1249).
TEST(CarOrbits, PeriodDoublingCascadeSecondLevelIsABubbleOnTheDoubledBranch) {
  OrbitStudyOptions o = PeriodDoublingStudy10(2);
  o.check_monodromy = false;
  o.estimate_unreliable = false;
  o.locate_estimated = false;
  const OrbitStudyResult r = ContinueOrbits5(SingleTrack5(), kGamma10, o);
  ASSERT_EQ(r.branches.size(), 3u);
  EXPECT_EQ(r.branches[1].level, 1);
  const OrbitBranchRun& q = r.branches[2];
  EXPECT_EQ(q.level, 2);
  ASSERT_EQ(q.parent, 1);
  ASSERT_EQ(q.result.status, ContinuationStatus::kRejoined) << q.result.message;
  const auto& parent = r.branches[1].result.branch.special_points;
  ASSERT_GE(q.rejoins_special_point, 0);
  const OrbitSpecialPoint& born = parent[q.parent_special_point];
  const OrbitSpecialPoint& back = parent[q.rejoins_special_point];
  EXPECT_EQ(born.type, PointType::kPeriodDoubling);
  EXPECT_EQ(back.type, PointType::kPeriodDoubling);
  EXPECT_NEAR(born.point.param, 488.1202, 1e-3);
  EXPECT_NEAR(back.point.param, 488.1878, 1e-3);
  const auto& pts = q.result.branch.points;
  // Four times the primary's period at the first point, on four times its
  // intervals; stable at onset (supercritical).
  EXPECT_NEAR(pts[1].period, 2.0 * born.point.period, 1e-2 * born.point.period);
  EXPECT_EQ(pts[1].orbit.ntst(), 4 * o.periodic.ntst);
  EXPECT_TRUE(pts[1].stable);
  // Its own period doubling (to period 8) within a few 1e-3 N m.
  const OrbitSpecialPoint* pd8 = nullptr;
  for (const OrbitSpecialPoint& sp : q.result.branch.special_points)
    if (sp.type == PointType::kPeriodDoubling && !pd8) pd8 = &sp;
  ASSERT_NE(pd8, nullptr);
  EXPECT_NEAR(pd8->point.param, 488.1249, 1e-3);
}

TEST(CarOrbits, PeriodDoublingIndependentOfTheMesh) {
  const OrbitBranchRun& b = Study10().branches[0];
  const VectorField vf = MakeVectorField(SingleTrack5());
  double pd[2] = {0.0, 0.0};
  const int ntst[2] = {50, 100};
  for (int k = 0; k < 2; ++k) {
    PeriodicOptions o = DefaultOrbitOptions5();
    o.ntst = ntst[k];
    o.p_min = 486.0;
    o.p_max = 488.2;
    o.max_steps = 200;
    const PeriodicResult r = ContinueOrbitsFromHopf(vf, b.hopf, o);
    for (const OrbitSpecialPoint& sp : r.branch.special_points)
      if (sp.type == PointType::kPeriodDoubling && pd[k] == 0.0) pd[k] = sp.point.param;
  }
  ASSERT_GT(pd[0], 0.0);
  ASSERT_GT(pd[1], 0.0);
  // Radau IIA collocation (the car's) converges like h^(2 ncol - 1) = h^7 at
  // the mesh points: the PD value from 50 and 100 adapted intervals differs
  // far below 1e-6.
  EXPECT_LT(std::abs(pd[0] - pd[1]) / pd[1], 1e-6) << pd[0] << " vs " << pd[1];
}

// The stability's return on the 15 deg steep segment, located from the
// estimate (StabilityReturnIsLocatedOnEachSteepSegment...), on 80 and 120
// intervals: on the steep segment Md hardly moves, the period is where the
// point is. The two located periods differ by far less than the 1e-6
// relative asked of the detected PD (measured 4e-10 relative; 60 intervals
// give 1.4e-7). The branch's paths differ (other steps, other meshes).
TEST(CarOrbits, StabilityReturnLocatedIndependentOfTheMesh) {
  double period[2] = {0.0, 0.0};
  const int ntst[2] = {80, 120};
  for (int k = 0; k < 2; ++k) {
    OrbitStudyOptions o;
    o.from = 500.0;
    o.to = 520.0;
    o.steady.seeds = 2;
    o.periodic.ntst = ntst[k];
    o.check_monodromy = false;
    const OrbitStudyResult r = ContinueOrbits5(SingleTrack5(), 15.0 * M_PI / 180.0, o);
    ASSERT_EQ(r.branches.size(), 1u);
    for (const OrbitSpecialPoint& sp : r.branches[0].result.branch.special_points)
      if (sp.test_name == "estimated_period_doubling") period[k] = sp.point.period;
  }
  ASSERT_GT(period[0], 30.0);
  ASSERT_GT(period[1], 30.0);
  EXPECT_LT(std::abs(period[0] - period[1]) / period[1], 1e-6) << period[0] << " vs " << period[1];
}

// The fold of cycles 2e-8 N m past the second PD (the branch turns back
// there towards the amplitude jump). At the fold the multiplier 1 is double,
// and on 80 intervals the collocation's error splits it to 1 +- 0.011, past
// trivial_tol; the mean of the pair is the reliable measure (off by O(d)
// instead of O(sqrt d)), and the fold is reported. Reference: the same fold
// on 120 intervals, where the trivial multiplier itself is within
// trivial_tol.
TEST(CarOrbits, FoldOfCyclesNextToTheSecondPeriodDoublingIsReported) {
  const OrbitBranchRun& b = Study10().branches[0];
  const auto fold_of = [](const PeriodicResult& r) -> const OrbitSpecialPoint* {
    for (const OrbitSpecialPoint& sp : r.branch.special_points)
      if (sp.type == PointType::kFoldOfCycles && sp.point.param > 488.5 && sp.point.param < 488.53)
        return &sp;
    return nullptr;
  };
  const OrbitSpecialPoint* lpc = fold_of(b.result);
  ASSERT_NE(lpc, nullptr) << "no LPC near 488.5177 on 80 intervals";
  EXPECT_EQ(lpc->status, SpecialPointStatus::kConverged);
  EXPECT_EQ(std::abs(lpc->delta_unstable), 1);
  // The two multipliers nearest 1 average to 1 within the collocation error
  // of the orbits either side (trivial multipliers off by ~1e-4 there).
  std::vector<std::complex<double>> mu(lpc->point.multipliers.begin(),
                                       lpc->point.multipliers.end());
  std::sort(mu.begin(), mu.end(), [](auto x, auto y) { return std::abs(x - 1.0) < std::abs(y - 1.0); });
  ASSERT_GE(mu.size(), 2u);
  EXPECT_LT(std::abs(0.5 * (mu[0] + mu[1]) - 1.0), 1e-3) << mu[0] << " " << mu[1];
  PeriodicOptions o = DefaultOrbitOptions5();
  o.ntst = 120;
  o.p_min = 486.0;
  o.p_max = 488.6;
  o.max_steps = 200;
  const PeriodicResult fine = ContinueOrbitsFromHopf(MakeVectorField(SingleTrack5()), b.hopf, o);
  const OrbitSpecialPoint* ref = fold_of(fine);
  ASSERT_NE(ref, nullptr) << "no LPC near 488.5177 on 120 intervals";
  EXPECT_LE(ref->point.trivial_distance, o.trivial_tol);
  // As for the PD: the fold's Md independent of the mesh to 1e-6 relative.
  EXPECT_LT(std::abs(lpc->point.param - ref->point.param) / ref->point.param, 1e-6)
      << lpc->point.param << " vs " << ref->point.param;
}

// Issue 4: where a wheel speed reaches zero along an orbit (here the front
// wheel, which turns back while the car pivots about it) the tire stays
// defined, the first such orbit is recorded as an event (graze_min:Omega_f),
// and the branch continues through it to the end of the range (it used to
// stop at 544.5 N m on a residual check made one Newton step before the
// corrected orbit).
TEST(CarOrbits, BranchContinuesThroughTheFrontWheelReversalToTheEndOfTheRange) {
  const OrbitBranchRun& b = Study10().branches[0];
  const VectorField vf = MakeVectorField(SingleTrack5());
  PeriodicOptions o = DefaultOrbitOptions5();
  o.p_min = 486.0;
  o.p_max = 550.0;
  const PeriodicResult r = ContinueOrbitsFromHopf(vf, b.hopf, o);
  EXPECT_EQ(r.status, ContinuationStatus::kReachedPMax) << r.message;
  const OrbitSpecialPoint* reversal = nullptr;
  for (const OrbitSpecialPoint& sp : r.branch.special_points)
    if (sp.test_name == "graze_min:Omega_f" && !reversal) reversal = &sp;
  ASSERT_NE(reversal, nullptr);
  EXPECT_EQ(reversal->status, SpecialPointStatus::kConverged);
  // On the located orbit the front wheel speed just reaches zero: its
  // minimum over the orbit is zero relative to its range.
  const Eigen::VectorXd wf = reversal->point.orbit.profile.row(SingleTrack5::kOmegaF).transpose();
  EXPECT_LT(std::abs(wf.minCoeff()), 1e-3 * (wf.maxCoeff() - wf.minCoeff()));
  // Beyond it the orbits go on, with the front wheel turning back somewhere.
  const OrbitPoint& last = r.branch.points.back();
  EXPECT_EQ(last.param, 550.0);
  ASSERT_GE(last.switching_min.size(), 4);
  EXPECT_LT(last.switching_min[SingleTrack5::kWheelSpeedFront], 0.0);
  EXPECT_TRUE(last.stable);
  // There the front wheel turns back while its tire sticks: the adhesion
  // force's Jacobian grows like the stiffness over |r Omega_f| as r Omega_f
  // passes through zero, and CVODE's steps collapse on it (at any rtol from
  // 1e-8 to 1e-11; 1e-8 here for the test's time). The check then
  // integrates again stepping across the surfaces that vanish where it
  // failed (the front wheel's speed and its tire's adhesion function) with
  // their saltation matrices, and gets round: its trivial multiplier within
  // 1e-4 of 1 (4.5e-5 at this rtol; the collocation's plain one, without
  // the saltation, is off by 6e-4 on these 80 intervals, and 3.9e-4 however
  // fine the mesh), its other multipliers stable as the collocation's. The
  // collocation does not resolve this orbit to 1e-6, and the check says so.
  CvodeOptions cv;
  cv.rtol = 1e-8;
  cv.atol = 1e-10;
  cv.max_steps = 1000000;
  const MonodromyCheck c = CheckMonodromy(vf, last.orbit, 1e-6, cv);
  ASSERT_TRUE(c.integration.ok) << c.message;
  EXPECT_GE(c.bridges, 1) << c.message;
  EXPECT_NE(std::find(c.bridged.begin(), c.bridged.end(), int{SingleTrack5::kWheelSpeedFront}),
            c.bridged.end())
      << c.message;
  EXPECT_NE(c.message.find("without, CVODE failed"), std::string::npos) << c.message;
  EXPECT_LT(c.integration.trivial_distance, 1e-4) << c.integration.multipliers.transpose();
  EXPECT_EQ(c.integration.n_unstable, 0) << c.integration.multipliers.transpose();
  EXPECT_FALSE(c.agree);
  EXPECT_NE(c.limitation.find("does not resolve"), std::string::npos) << c.message;
}

// The end point at 550 N m, beyond the front wheel's reversal. There the
// front wheel turns back while its tire sticks and the car pivots about it:
// the wheel's centre stops (v_x = v_y = r Omega_f = 0), where the tire's
// force is defined only as a limit along the orbit, and the field jumps
// (the aligning moment flips sign with the rolling direction,
// CombinedSlipFromVelocity.AligningMomentFlipsThroughStandstillWhileSticking).
// The plain trivial multiplier does not converge with the mesh (3.9e-4 on
// every mesh; a smooth orbit's falls ~2^7 per doubling on Radau points): the
// transfer matrices miss the saltation matrix there, and the message says
// how it went. The labelled orbit's refinement on Radau points moved onto
// the switching crossings fails at every size (Radau's last point per
// interval is the mesh point, here the stop itself, and Newton cycles);
// it is corrected on the equidistributed mesh, then on the moved one with
// Gauss points, whose points lie inside the intervals. With the reversal
// on a mesh point and the saltation matrices (SaltatedMultipliers) the
// trivial multiplier converges: the refinement's goal of 1e-7 is met (9.8e-9
// on 480 intervals; with the reversal inside an interval it stayed 3e-6 to
// 6e-6 off up to 1920). CVODE, independently, steps across the front
// wheel's reversal (found singular from the collocation's Jacobian at its
// crossing) with its saltation matrix, and only there: the front adhesion
// function, which touches zero at the stop, is not bridged (bridged too,
// the monodromy matrices differed by 1.4e-5). The two agree to 1e-6
// (multipliers 4.5e-9, monodromy matrices 5.1e-7, on 480 intervals).
TEST(CarOrbits, StandstillEndPointNeedsTheSaltationWhereTheFrontWheelTurnsBack) {
  // The fig9bg study's gamma = 10 deg task.
  OrbitStudyOptions o;
  o.from = 480.0;
  o.to = 550.0;
  o.labels = {487.7, 541.5};
  o.check_monodromy = false;
  o.estimate_unreliable = false;
  const OrbitStudyResult r = ContinueOrbits5(SingleTrack5(), kGamma10, o);
  const LabelledOrbit* ep = nullptr;
  for (const LabelledOrbit& lo : r.labelled)
    if (lo.label == "EP" && lo.point.param == 550.0) ep = &lo;
  ASSERT_NE(ep, nullptr);
  const VectorField vf = MakeVectorField(SingleTrack5());
  EXPECT_TRUE(ep->refined) << ep->message;
  EXPECT_GE(ep->point.orbit.ntst(), 480);
  EXPECT_EQ(ep->point.orbit.points, CollocationPoints::kGauss);
  EXPECT_LE(SwitchingMeshDistance(vf, ep->point.orbit), 1e-8);
  EXPECT_NE(ep->message.find("trivial multiplier off by"), std::string::npos) << ep->message;
  EXPECT_NE(ep->message.find(" on 240, "), std::string::npos) << ep->message;  // two sizes or more
  const FloquetResult plain = FloquetMultipliers(vf, ep->point.orbit, 0, 1e-6, false);
  EXPECT_GT(plain.trivial_distance, 3e-4);
  EXPECT_TRUE(ep->saltated) << ep->message;
  EXPECT_NE(ep->message.find("saltation"), std::string::npos) << ep->message;
  EXPECT_LT(ep->point.trivial_distance, 1e-7) << ep->message;
  // Where the goal is met, before the largest mesh (1920): the saltated
  // trivial multiplier is the refinement's indicator, not the plain one.
  EXPECT_LT(ep->point.orbit.ntst(), 1920);
  EXPECT_TRUE(ep->point.stable);
  CvodeOptions cv;
  cv.rtol = 1e-11;
  cv.atol = 1e-13;
  cv.max_steps = 1000000;
  const MonodromyCheck c = CheckMonodromy(vf, ep->point.orbit, 1e-6, cv);
  EXPECT_TRUE(c.collocation_saltated) << c.message;
  ASSERT_TRUE(c.integration.ok) << c.message;
  EXPECT_EQ(c.bridged, std::vector<int>{SingleTrack5::kWheelSpeedFront}) << c.message;
  EXPECT_GE(c.bridges, 1);
  // Bridged from the first run (the collocation's Jacobian peaks at that
  // crossing), not after a failed one.
  EXPECT_EQ(c.message.find("CVODE failed"), std::string::npos) << c.message;
  // CVODE's own: 1 to the band's O(1e-7) and the tolerance.
  EXPECT_LT(c.integration.trivial_distance, 1e-6) << c.integration.multipliers.transpose();
  EXPECT_EQ(c.integration.n_unstable, 0);
  EXPECT_TRUE(c.agree) << c.message;
  EXPECT_LE(c.multiplier_difference, 1e-6) << c.message;
  EXPECT_TRUE(c.limitation.empty()) << c.message;
}

// The passage through the near-singular stretch does not hang on the
// round-off of the start: the same branch from a Hopf point moved at
// round-off (1e-11 relative, both signs) also ends at 550.
TEST(CarOrbits, FrontWheelReversalPassageIsRobustToRoundOffOfTheStart) {
  const OrbitBranchRun& b = Study10().branches[0];
  const VectorField vf = MakeVectorField(SingleTrack5());
  struct Variant {
    double rel, p_min, ds_factor;
  };
  const std::vector<Variant> variants = {{1e-11, 486.0, 1.0}, {-1e-11, 486.0, 1.0}};
  for (const Variant& v : variants) {
    HopfResult h = b.hopf;
    h.x *= 1.0 + v.rel;
    PeriodicOptions o = DefaultOrbitOptions5();
    o.p_min = v.p_min;
    o.p_max = 550.0;
    o.ds *= v.ds_factor;
    const PeriodicResult r = ContinueOrbitsFromHopf(vf, h, o);
    EXPECT_EQ(r.status, ContinuationStatus::kReachedPMax)
        << "rel " << v.rel << " p_min " << v.p_min << " ds x" << v.ds_factor << ": " << r.message;
  }
}

// PeriodicOptions::threads changes where the intervals' work runs, not what
// it computes: the branch of the benchmark (486 to 550 N m, through the PDs,
// the grazings, the mesh adaptations and the front wheel's standstill
// passage, which any change of the path at round-off level redraws: docs/periodic-orbits.md)
// is the same bit for bit on two threads as on one. A reduction over the
// intervals summed in another order would change the last bits (and, through
// the passage, the branch).
TEST(CarOrbits, BranchIsTheSameBitForBitOnTwoThreads) {
  const OrbitBranchRun& b = Study10().branches[0];
  const VectorField vf = MakeVectorField(SingleTrack5());
  PeriodicResult r[2];
  for (int t = 0; t < 2; ++t) {
    PeriodicOptions o = DefaultOrbitOptions5();
    o.p_min = 486.0;
    o.p_max = 550.0;
    o.threads = t + 1;
    r[t] = ContinueOrbitsFromHopf(vf, b.hopf, o);
  }
  EXPECT_EQ(r[0].status, ContinuationStatus::kReachedPMax) << r[0].message;
  EXPECT_EQ(r[1].status, r[0].status);
  EXPECT_EQ(r[1].diagnostics.corrector_solves, r[0].diagnostics.corrector_solves);
  EXPECT_EQ(r[1].diagnostics.mesh_adaptations, r[0].diagnostics.mesh_adaptations);
  const auto& p0 = r[0].branch.points;
  const auto& p1 = r[1].branch.points;
  ASSERT_EQ(p1.size(), p0.size());
  ASSERT_GT(p0.size(), 100u);
  for (size_t i = 0; i < p0.size(); ++i) {
    ASSERT_EQ(p1[i].param, p0[i].param) << "point " << i;
    ASSERT_EQ(p1[i].period, p0[i].period) << "point " << i;
    ASSERT_EQ(p1[i].s, p0[i].s) << "point " << i;
    ASSERT_EQ(p1[i].multipliers, p0[i].multipliers) << "point " << i;
    ASSERT_EQ(p1[i].orbit.mesh, p0[i].orbit.mesh) << "point " << i;
    ASSERT_EQ(p1[i].orbit.profile, p0[i].orbit.profile) << "point " << i;
  }
  const auto& s0 = r[0].branch.special_points;
  const auto& s1 = r[1].branch.special_points;
  ASSERT_EQ(s1.size(), s0.size());
  ASSERT_GE(s0.size(), 5u);
  for (size_t i = 0; i < s0.size(); ++i) {
    EXPECT_EQ(s1[i].type, s0[i].type) << "special point " << i;
    EXPECT_EQ(s1[i].test_name, s0[i].test_name) << "special point " << i;
    EXPECT_EQ(s1[i].point.param, s0[i].point.param) << "special point " << i;
    EXPECT_EQ(s1[i].point.multipliers, s0[i].point.multipliers) << "special point " << i;
  }
}

// Fig 9(b) (gamma = 5 deg): from the supercritical Hopf point a PD, then at
// 463.5209 N m the branch climbs at fixed Md through the orbits on which the
// car nearly stops (the front tire sticks while its wheel turns back, a stiff
// stretch: collocation.h), where all four switching functions graze, and on
// to large stable orbits on which both tires saturate and both wheels turn
// back. On Gauss points the sticking force chattered from node to node there
// and the branch stopped at 463.5209 (the reason the car's orbits use Radau
// IIA points).
TEST(CarOrbits, Gamma5BranchClimbsThroughTheStandstillToLargeStableOrbits) {
  OrbitStudyOptions so;
  so.from = 460.0;
  so.to = 463.0;
  so.steady.seeds = 2;
  so.periodic.max_steps = 10;
  const OrbitStudyResult st = ContinueOrbits5(SingleTrack5(), 5.0 * M_PI / 180.0, so);
  ASSERT_EQ(st.branches.size(), 1u);
  const VectorField vf = MakeVectorField(SingleTrack5());
  PeriodicOptions o = DefaultOrbitOptions5();
  ASSERT_EQ(o.points, CollocationPoints::kRadau);
  o.p_min = 460.0;
  o.p_max = 470.0;
  const PeriodicResult r = ContinueOrbitsFromHopf(vf, st.branches[0].hopf, o);
  ASSERT_EQ(r.status, ContinuationStatus::kReachedPMax) << r.message;
  const OrbitSpecialPoint* pd = nullptr;
  int grazings = 0;
  for (const OrbitSpecialPoint& sp : r.branch.special_points) {
    if (sp.type == PointType::kPeriodDoubling && !pd) pd = &sp;
    // All four grazings on the segment, within 1e-7 N m of each other.
    if (sp.type == PointType::kNonsmooth && std::abs(sp.point.param - 463.5209) < 1e-4) ++grazings;
  }
  ASSERT_NE(pd, nullptr);
  EXPECT_EQ(pd->n_unstable_before, 0);
  EXPECT_EQ(pd->n_unstable_after, 1);
  EXPECT_LT(pd->point.param, 463.5);
  EXPECT_EQ(grazings, 4);
  const OrbitPoint& last = r.branch.points.back();
  EXPECT_EQ(last.param, 470.0);
  EXPECT_TRUE(last.stable);
  ASSERT_EQ(last.switching_max.size(), 4);
  EXPECT_GT(last.switching_max[SingleTrack5::kAdhesionRear], 0.0);
  EXPECT_GT(last.switching_max[SingleTrack5::kAdhesionFront], 0.0);
  EXPECT_LT(last.switching_min[SingleTrack5::kWheelSpeedRear], 0.0);
  EXPECT_LT(last.switching_min[SingleTrack5::kWheelSpeedFront], 0.0);
}

// The 5 deg steep segment (460-470 N m); with or without the labelled
// orbits' CVODE checks (two of which take 6 s each where CVODE fails).
OrbitStudyResult Study5Run(bool check) {
  OrbitStudyOptions so;
  so.from = 460.0;
  so.to = 470.0;
  so.steady.seeds = 2;
  so.check_monodromy = check;
  return ContinueOrbits5(SingleTrack5(), 5.0 * M_PI / 180.0, so);
}
const OrbitStudyResult& Study5() {
  static const OrbitStudyResult r = Study5Run(true);
  return r;
}
const OrbitStudyResult& Study5Unchecked() {
  static const OrbitStudyResult r = Study5Run(false);
  return r;
}

// Where a wheel speed first reaches zero along the orbits (the issue's
// event: the minimum over the orbit of Omega_f, then of Omega_r, crossing
// zero on the 5 deg branch's vertical segment at 463.5209 N m) an NSM is
// recorded on every path. On the path with the first step times 0.7 no
// trial of the Omega_f event's location corrects (the front tire sticks on
// its nearly stopped wheel there); the event used to be dropped without a
// word. It is now reported at the step's end nearer the crossing (by the
// test function), as a guess, saying so; the step (T 78.866 to 78.837 s)
// brackets where the default path locates it (78.844 s). Both paths'
// Omega_r events are located, 9e-4 s of period and 1e-9 N m apart: the
// paths' meshes differ, and the collocation does not resolve these
// standstill orbits (docs/periodic-orbits.md); asserted 0.01 s and 5e-8 N m.
TEST(CarOrbits, WheelStandstillEventsAreRecordedOnEveryPath) {
  const OrbitBranchRun& b = Study5Unchecked().branches[0];
  const VectorField vf = MakeVectorField(SingleTrack5());
  PeriodicOptions o = DefaultOrbitOptions5();
  o.p_min = 460.0;
  o.p_max = 464.0;
  o.ds *= 0.7;
  const PeriodicResult r = ContinueOrbitsFromHopf(vf, b.hopf, o);
  EXPECT_EQ(r.status, ContinuationStatus::kReachedPMax) << r.message;
  const auto find = [](const PeriodicBranch& br, const std::string& test) {
    const OrbitSpecialPoint* hit = nullptr;
    for (const OrbitSpecialPoint& sp : br.special_points)
      if (sp.type == PointType::kNonsmooth && sp.test_name == test && hit == nullptr) hit = &sp;
    return hit;
  };
  for (const std::string test : {"graze_min:Omega_f", "graze_min:Omega_r"}) {
    SCOPED_TRACE(test);
    const OrbitSpecialPoint* here = find(r.branch, test);
    const OrbitSpecialPoint* there = find(b.result.branch, test);
    ASSERT_NE(there, nullptr);
    ASSERT_NE(here, nullptr);
    EXPECT_NEAR(here->point.param, there->point.param, 5e-8);
    if (here->status == SpecialPointStatus::kConverged) {
      EXPECT_NEAR(here->point.period, there->point.period, 0.01);
      continue;
    }
    EXPECT_EQ(test, "graze_min:Omega_f");
    EXPECT_NE(here->message.find("location failed"), std::string::npos) << here->message;
    // Within the step it ends (the point before it in the branch).
    ASSERT_GE(here->index, 1);
    const double t0 = r.branch.points[static_cast<size_t>(here->index - 1)].period;
    EXPECT_GE(there->point.period, std::min(t0, here->point.period));
    EXPECT_LE(there->point.period, std::max(t0, here->point.period));
  }
}

// Where the branch's multipliers have lost the trivial one (the steep
// segments after the grazing points, ntst 80: 5 deg at 463.5209 N m, 10 deg
// at 488.5133, 15 deg at 515.18), the study reports the estimate of
// EstimateUnreliableStability: the linearisation on the mesh split 2 and 4
// times. Independent reference: CVODE's factors over the branch's mesh
// intervals from the orbit's states there (CheckMonodromy's multiple
// shooting), deflated the same way (segment_deflated_integration). On six
// orbits sampled evenly from each segment, wherever CVODE gets round
// and the estimate is settled (17 orbits): the same n_unstable, and the
// dominant non-trivial moduli (CVODE's: 5e10 down to 1e-26) within 5 %
// wherever either is >= 1e-4 (measured: 1.5e-4 at most; ~1 % on denser
// samples; below 1e-4, both are far inside the unit circle). The branch's own mesh gives the moduli within factors
// of 5 at 10 and 15 deg and not at all at 5 deg (1.7e3 against CVODE's
// 0.115): the orbit is resolved there, its linearisation's stiff wheel
// modes are not. By the estimate the stability returns once on each steep
// segment, n_unstable 1 -> 0 (the paper: after the jump the orbits are
// stable again), where CVODE places it.
TEST(CarOrbits, EstimatedStabilityOnTheSteepSegmentsIsCvodes) {
  const VectorField vf = MakeVectorField(SingleTrack5());
  int compared = 0, plain_differs = 0, unstable = 0, stable = 0;
  double worst = 0.0;  // largest relative difference of the moduli >= 1e-4
  double smallest = std::numeric_limits<double>::infinity(), largest = 0.0;  // CVODE's dominant
  // How the stability returns: a real multiplier through -1 at 5 and 15
  // deg (as at a period doubling), through +1 at 10 deg (a fold of cycles
  // within the steep segment's Md, which moves by 1e-12 N m per step there).
  const std::vector<std::string> through = {"-1", "+1", "-1"};
  int study = 0;
  for (const OrbitStudyResult* r : {&Study5Unchecked(), &Study10(), &Study15()}) {
    ASSERT_FALSE(r->branches.empty());
    const PeriodicBranch& branch = r->branches[0].result.branch;
    std::vector<const OrbitPoint*> lost;
    for (const OrbitPoint& pt : branch.points) {
      if (pt.multipliers_reliable) {
        EXPECT_EQ(pt.n_unstable_estimated, -1);
        EXPECT_EQ(pt.multipliers_estimated.size(), 0);
        continue;
      }
      lost.push_back(&pt);
    }
    ASSERT_GE(lost.size(), 12u);
    const auto changes = EstimatedStabilityChanges(branch);
    ASSERT_EQ(changes.size(), 1u);
    EXPECT_EQ(changes[0].n_unstable_before, 1);
    EXPECT_EQ(changes[0].n_unstable_after, 0);
    EXPECT_EQ(changes[0].through, through[study++]);
    const size_t every = lost.size() / 6;
    for (size_t k = 0; k < lost.size(); k += every) {
      const OrbitPoint& pt = *lost[k];
      ASSERT_EQ(pt.multipliers_estimated.size(), 5) << "Md " << pt.param;
      // The trivial one first, then the others by decreasing modulus.
      for (int i = 2; i < 5; ++i)
        EXPECT_GE(std::abs(pt.multipliers_estimated[i - 1]), std::abs(pt.multipliers_estimated[i]));
      if (pt.n_unstable_estimated < 0) continue;  // not settled
      const MonodromyCheck c = CheckMonodromy(vf, pt.orbit, 1e-6);
      if (c.segment_deflated_integration.size() != 5) continue;  // CVODE did not get round
      ++compared;
      const FloquetResult cv = ClassifyDeflatedMultipliers(c.segment_deflated_integration, 1e-6);
      EXPECT_EQ(pt.n_unstable_estimated, cv.n_unstable)
          << "Md " << pt.param << " T " << pt.period << ": " << c.message;
      double cv_max = 0.0;
      std::complex<double> cv_dominant = 0.0;
      for (int i = 0; i < 5; ++i)
        if (i != cv.trivial_index && std::abs(cv.multipliers[i]) > cv_max)
          cv_max = std::abs(cv.multipliers[i]), cv_dominant = cv.multipliers[i];
      const double est_max = std::abs(pt.multipliers_estimated[1]);
      smallest = std::min(smallest, cv_max);
      largest = std::max(largest, cv_max);
      // The dominant one real with CVODE's sign.
      if (cv_max >= 1e-4) {
        EXPECT_EQ(pt.multipliers_estimated[1].imag(), 0.0);
        EXPECT_EQ(cv_dominant.imag(), 0.0);
        EXPECT_EQ(pt.multipliers_estimated[1].real() < 0.0, cv_dominant.real() < 0.0)
            << "Md " << pt.param << " T " << pt.period;
      }
      if (std::max(est_max, cv_max) >= 1e-4) {
        const double d = std::abs(est_max / cv_max - 1.0);
        worst = std::max(worst, d);
        EXPECT_LT(d, 0.05) << "Md " << pt.param << " T " << pt.period << ": " << est_max << " vs "
                           << cv_max;
      }
      plain_differs += pt.n_unstable != cv.n_unstable;
      (cv.n_unstable > 0 ? unstable : stable) += 1;
    }
  }
  // Enough orbits compared, on both sides of the unit circle.
  EXPECT_GE(compared, 12);
  EXPECT_GE(unstable, 3);
  EXPECT_GE(stable, 3);
  RecordProperty("plain_n_unstable_differs", plain_differs);
  RecordProperty("compared", compared);
  RecordProperty("max_modulus_relative_difference", std::to_string(worst));
  std::ostringstream range;
  range << smallest << " to " << largest;
  RecordProperty("dominant_modulus_range", range.str());
}

// Where the stability returns on each steep segment (the change above),
// the study locates it (LocateEstimatedStabilityChanges, split 8) as a
// special point: a PD at 5 and 15 deg, an LPC at 10 deg, n_unstable 1 -> 0.
// Independent reference: CVODE's multipliers of the located orbit (from its
// states on the branch's mesh intervals, deflated per segment), one of
// which must be on the unit circle with the crossing's sign. How close:
// against the step the location resolves, the estimate's crossing
// multiplier at the nearer neighbouring point (|ln|mu|| 0.095, 0.27, 0.37);
// the located orbit's CVODE multiplier is within 1 % of that of the circle
// (measured: |ln|mu|| 9.1e-5, 2.0e-5, 6.9e-7, or 9.7e-4, 7.5e-5, 1.9e-6 of
// the step: the split-8 linearisation's error, 1.4e-5 at 5 deg by the
// split-4 one's difference, and the ntst-80 orbit's own).
TEST(CarOrbits, StabilityReturnIsLocatedOnEachSteepSegmentWhereCvodeHasItOnTheCircle) {
  const VectorField vf = MakeVectorField(SingleTrack5());
  const std::vector<PointType> type = {PointType::kPeriodDoubling, PointType::kFoldOfCycles,
                                       PointType::kPeriodDoubling};
  int study = 0;
  for (const OrbitStudyResult* r : {&Study5Unchecked(), &Study10(), &Study15()}) {
    const PointType want = type[study++];
    ASSERT_FALSE(r->branches.empty());
    const PeriodicBranch& branch = r->branches[0].result.branch;
    std::vector<const OrbitSpecialPoint*> located;
    for (const OrbitSpecialPoint& sp : branch.special_points)
      if (sp.test_name.rfind("estimated_", 0) == 0) located.push_back(&sp);
    ASSERT_EQ(located.size(), 1u) << "study " << study;
    const OrbitSpecialPoint& sp = *located[0];
    EXPECT_EQ(sp.type, want);
    EXPECT_EQ(sp.status, SpecialPointStatus::kConverged) << sp.message;
    EXPECT_EQ(sp.n_unstable_before, 1);
    EXPECT_EQ(sp.n_unstable_after, 0);
    // Between the change's two sides.
    const auto changes = EstimatedStabilityChanges(branch);
    ASSERT_EQ(changes.size(), 1u);
    EXPECT_GT(sp.index, changes[0].before);
    EXPECT_LT(sp.index, changes[0].at);
    // The neighbours' estimated crossing multiplier (the first non-trivial).
    double step = std::numeric_limits<double>::infinity();
    for (int i : {sp.index - 1, sp.index + 1}) {
      const OrbitPoint& nb = branch.points[static_cast<size_t>(i)];
      ASSERT_EQ(nb.multipliers_estimated.size(), 5);
      step = std::min(step, std::abs(std::log(std::abs(nb.multipliers_estimated[1]))));
    }
    const MonodromyCheck c = CheckMonodromy(vf, sp.point.orbit, 1e-6);
    ASSERT_EQ(c.segment_deflated_integration.size(), 5) << c.message;
    const FloquetResult cv = ClassifyDeflatedMultipliers(c.segment_deflated_integration, 1e-6);
    const double sign = want == PointType::kPeriodDoubling ? -1.0 : 1.0;
    double best = std::numeric_limits<double>::infinity();
    for (int i = 0; i < 5; ++i)
      if (i != cv.trivial_index && cv.multipliers[i].real() * sign > 0.0 &&
          cv.multipliers[i].imag() == 0.0)
        best = std::min(best, std::abs(std::log(std::abs(cv.multipliers[i]))));
    EXPECT_LT(best, 0.01 * step) << "Md " << sp.point.param << " T " << sp.point.period;
  }
}

// A PD and an LPC of the 5 deg branch within one step (n_unstable the same
// at both ends of it), near md and period: each with its own change, and
// CVODE's monodromy of each labelled (refined) orbit agreeing with the
// collocation's, with the multiplier on the circle (-1, +1) to `circle`.
struct OneStepPair {
  double md, period;
  int pd_before, pd_after, lpc_before, lpc_after;
  bool pd_first;
  const char* message;  // in both points' messages
  double circle;
};
void ExpectOneStepPair(const OrbitStudyResult& r, const OneStepPair& e) {
  SCOPED_TRACE(e.period);
  ASSERT_FALSE(r.branches.empty());
  const PeriodicBranch& branch = r.branches[0].result.branch;
  const OrbitSpecialPoint* pd = nullptr;
  const OrbitSpecialPoint* lpc = nullptr;
  for (const OrbitSpecialPoint& sp : branch.special_points) {
    if (std::abs(sp.point.param - e.md) > 1e-5 || std::abs(sp.point.period - e.period) > 0.02)
      continue;
    if (sp.type == PointType::kPeriodDoubling) pd = &sp;
    if (sp.type == PointType::kFoldOfCycles) lpc = &sp;
  }
  ASSERT_NE(pd, nullptr);
  ASSERT_NE(lpc, nullptr);
  EXPECT_EQ(pd->n_unstable_before, e.pd_before);
  EXPECT_EQ(pd->n_unstable_after, e.pd_after);
  EXPECT_EQ(lpc->n_unstable_before, e.lpc_before);
  EXPECT_EQ(lpc->n_unstable_after, e.lpc_after);
  EXPECT_EQ(pd->point.step, lpc->point.step);  // in one step
  EXPECT_EQ(pd->point.period < lpc->point.period, e.pd_first);
  for (const OrbitSpecialPoint* sp : {pd, lpc})
    EXPECT_NE(sp->message.find(e.message), std::string::npos) << sp->message;
  int checked = 0;
  for (const LabelledOrbit& lo : r.labelled) {
    if (lo.special_point < 0) continue;
    const OrbitSpecialPoint& sp = branch.special_points[static_cast<size_t>(lo.special_point)];
    if (&sp != pd && &sp != lpc) continue;
    ASSERT_TRUE(lo.checked);
    EXPECT_TRUE(lo.check.agree) << lo.check.message;
    const double target = &sp == pd ? -1.0 : 1.0;
    // CVODE's multipliers with the trivial one deflated (first), per
    // segment where the check compared so, else over the whole orbit.
    const Eigen::VectorXcd& cv = lo.check.agree_per_segment ? lo.check.segment_deflated_integration
                                                            : lo.check.deflated_integration;
    ASSERT_EQ(cv.size(), 5);
    double best = std::numeric_limits<double>::infinity();
    for (int i = 1; i < 5; ++i) best = std::min(best, std::abs(cv[i] - target));
    EXPECT_LT(best, e.circle) << lo.label << " T " << lo.point.period;
    ++checked;
  }
  EXPECT_EQ(checked, 2);
}

// Two turns of the 5 deg branch on its way to the vertical segment.
// - Md = 463.521571 (T = 44.72 s): a multiplier passes through -1 (PD) and,
//   0.011 s of period later, the fold's through +1 (LPC), within one step
//   however often it is halved. Each is judged by the orbit corrected
//   between them (n_unstable 0): PD 1 -> 0, LPC 0 -> 1. CVODE's multiplier
//   on the circle: -1.0000490 and 0.9998813, to within the refinement's
//   shift of the orbit at its fixed period (asserted 1e-3, against the
//   neighbouring points' dominant moduli of 1.5 and 6.9).
// - Md = 463.520866 (T = 51.91 s): a real multiplier falls from 45 to -62
//   within one step, through +1 (LPC, 1 -> 0) and 3e-4 s of period later
//   through -1 (PD, 0 -> 1). The orbits where the branch's test functions
//   vanish have unreliable plain multipliers (the trivial one off by 0.57
//   and 0.16: a multiplier sweeping past +1 makes the eigenvalues very
//   ill-conditioned, condition number ~1e9). They are judged by the split
//   mesh's multipliers of the orbit between them and located again where
//   the crossing multiplier of the split mesh is on the circle
//   (PeriodicOptions::reconcile_split; with 0 both are dropped as
//   unexplained: checked), its multipliers reported as multipliers_estimated.
//   CVODE agrees per shooting segment at rtol 1e-13; its multiplier there
//   is 1.00011 and -0.99989: the multiplier moves by ~1e2 over 0.016 s of
//   period, so 1e-3 of it is ~1.5e-7 s of period.
TEST(CarOrbits, Gamma5TwoStabilityChangesWithinOneStepAreReportedAsCvodeHasThem) {
  const OrbitStudyResult& r = Study5();
  ExpectOneStepPair(r, {463.521571, 44.72, 1, 0, 0, 1, true, "2 in one step", 1e-3});
  ExpectOneStepPair(r, {463.520866, 51.9115, 0, 1, 1, 0, false,
                        "located again on the multipliers of the mesh split 8 times", 1e-3});
  for (const OrbitSpecialPoint& sp : r.branches[0].result.branch.special_points) {
    if (std::abs(sp.point.period - 51.9115) > 1e-3 || !IsCycleBifurcation(sp.type)) continue;
    EXPECT_FALSE(sp.point.multipliers_reliable);
    // The split mesh's: the trivial one first (within trivial_tol, as the
    // location requires; 1.7e-6 measured), then the one on the circle (its
    // ln|mu| is the located zero, to 1e-10 in arclength).
    ASSERT_GE(sp.point.multipliers_estimated.size(), 2);
    EXPECT_LT(std::abs(sp.point.multipliers_estimated[0] - 1.0), 1e-2);
    EXPECT_NEAR(sp.point.multipliers_estimated[1].real(),
                sp.type == PointType::kFoldOfCycles ? 1.0 : -1.0, 1e-6);
  }
}

// The labelled orbits of the 5 deg branch's near-vertical segment at
// 463.5209 N m (four grazings within 1e-7 N m; T = 76 to 95 s). On two
// (T = 90 and 95 s, |M| ~5e18 and 6e16) the plain multipliers lose the
// trivial one (off by 1), and on the second they even say unstable
// (6.1e16, -7e-24, ...). Compared per shooting segment (64), the factors
// agree with CVODE's to 1.6e-9 and 1.2e-9 and the multipliers deflated per
// segment to 3e-9 and 1.1e-10: 1, -1.07e17, ... and 1, -4.6e-7, ...; the
// second orbit is stable. Those are reported (their trivial multiplier,
// a product of Rayleigh quotients, within 1e-13 and 5e-12 of 1: the bound
// 1e-9 keeps three decades). The third (T = 78.84 s) passes 2.9e-5 m/s
// from the front tire's standstill (its centre and the wheel at rest
// together, where the field is not Lipschitz). It does not refine from its
// own orbit on 80 intervals; carried to its period from the refined orbit
// 16 points before it (ContinueToPeriod, orbits.cc), it agrees per segment
// (factors 1.7e-7, multipliers 8.1e-8 apart, the trivial ones 1 + 8.2e-9
// and 1 - 7.3e-8: bound 1e-7, the refinement's goal). That holds where
// the branch's NSM lies on the near side of the grazing on the fine mesh,
// as on this path (1.1e-4 s of period above it); on paths that put it on
// the far side it does not (docs/periodic-orbits.md). On the fourth
// (T = 76.46 s, between the front wheel's standstill and the car's full
// stop) neither that nor the check is attainable; the nearest orbits either
// side of it that refine are checked instead.
TEST(CarOrbits, Gamma5SteepSegmentOrbitsAgreePerSegmentOrSayWhyNot) {
  const OrbitStudyResult& r = Study5();
  int per_segment = 0, standstill = 0, refined_from_neighbour = 0;
  bool stable_long = false;
  for (const LabelledOrbit& lo : r.labelled) {
    if (lo.label != "NSM" || std::abs(lo.point.param - 463.5209) > 1e-4) continue;
    ASSERT_TRUE(lo.checked);
    if (lo.check.agree_per_segment) {
      ++per_segment;
      EXPECT_TRUE(lo.check.agree);
      EXPECT_GT(lo.check.matrix_difference, 1e-6) << lo.check.message;
      EXPECT_LE(lo.check.segment_difference, 1e-6) << lo.check.message;
      EXPECT_LE(lo.check.segment_deflated_difference, 1e-6) << lo.check.message;
      EXPECT_TRUE(lo.deflated_per_segment());
      ExpectReportsDeflatedPerSegment(lo);
      EXPECT_TRUE(lo.neighbours.empty());  // only where the check cannot reach tol
      EXPECT_TRUE(lo.refined) << lo.message;
      if (lo.point.period < 80.0) {
        // Refined from the branch's orbit 16 points before it, at its own
        // period (the special point's), on the same segment (Md within 1e-8
        // N m: 4.2e-9 measured, where the branch's own Md moves by ~1e-9 N m
        // from point to point), on 1920 intervals; and stable, as CVODE has
        // it.
        EXPECT_EQ(lo.refined_from, -16) << lo.message;
        EXPECT_NE(lo.message.find("refined from the orbit 16 point(s) before it"), std::string::npos)
            << lo.message;
        const OrbitSpecialPoint& sp = r.branches[lo.branch].result.branch.special_points[lo.special_point];
        EXPECT_NEAR(lo.point.period, sp.point.period, 1e-12 * sp.point.period);
        EXPECT_LT(std::abs(lo.point.param - sp.point.param), 1e-8);
        EXPECT_EQ(lo.point.orbit.ntst(), 1920);
        EXPECT_LT(lo.point.trivial_distance, 1e-7) << lo.message;
        EXPECT_NEAR(lo.check.segment_deflated_integration[0].real(), 1.0, 1e-7) << lo.check.message;
        EXPECT_TRUE(lo.point.stable) << lo.message;
        ++refined_from_neighbour;
        continue;
      }
      EXPECT_EQ(lo.refined_from, 0) << lo.message;
      EXPECT_LT(lo.point.trivial_distance, 1e-9) << lo.message;
      if (lo.point.period > 94.0) {
        stable_long = lo.point.stable;
        // The plain multipliers, in the message, said otherwise.
        EXPECT_NE(lo.message.find("n_unstable 1)"), std::string::npos) << lo.message;
      }
    } else {
      // T = 76.46 s. CVODE gets round stepping across the standstill, where
      // the two sides disagree on an orbit the collocation does not resolve
      // (its trivial multiplier 0.054 off, 0.12 with the saltation
      // matrices): not attainable, and the check says why. The product of
      // its transfer matrices overflows: the matrix difference is then inf,
      // not NaN.
      EXPECT_LT(lo.point.period, 77.0);
      EXPECT_FALSE(lo.check.agree) << lo.check.message;
      EXPECT_FALSE(std::isnan(lo.check.matrix_difference)) << lo.check.message;
      EXPECT_EQ(lo.check.message.find("nan"), std::string::npos) << lo.check.message;
      EXPECT_FALSE(lo.check.limitation.empty()) << lo.check.message;
      // The car stops fully on it, but refined with the stop on a mesh
      // point (as the 530 N m end point is) the solution passes 2.8e-5 from
      // rest there: refused, and the message says so. From its refined
      // neighbours the continuation at fixed period stalls short of its
      // period, on both sides (at T = 76.4643 and 76.3903 s).
      EXPECT_FALSE(lo.refined) << lo.message;
      EXPECT_EQ(lo.refined_from, 0) << lo.message;
      EXPECT_NE(lo.message.find("with the car's full stop on a mesh point: the solution passes"),
                std::string::npos)
          << lo.message;
      EXPECT_NE(lo.message.find("before it on the branch (T = 76.5144 s, 1936 intervals): the "
                                "continuation at fixed period stopped"),
                std::string::npos)
          << lo.message;
      EXPECT_NE(lo.message.find("after it on the branch (T = 76.3856 s, 1920 intervals): the "
                                "continuation at fixed period stopped"),
                std::string::npos)
          << lo.message;
      EXPECT_TRUE(lo.check.integration.ok) << lo.check.message;
      EXPECT_GE(lo.check.bridges, 1) << lo.check.message;
      EXPECT_NE(lo.check.message.find("saltation matrices"), std::string::npos) << lo.check.message;
      // Its trivial multiplier is lost on the branch's mesh (refinement
      // failed; the saltation matrices at the wheels' reversals do not bring
      // it back). The branch's estimate is beside it.
      EXPECT_FALSE(lo.saltated) << lo.message;
      EXPECT_EQ(lo.point.multipliers_estimated.size(), 5);
      // Instead, the nearest orbit on each side of it on the branch that
      // refines is checked: 16 points before it (T = 76.51 s) and 32 after
      // it (T = 76.39 s), both on the same near-vertical segment (Md within
      // 1e-8 N m).
      ASSERT_EQ(lo.neighbours.size(), 2) << lo.message;
      EXPECT_LT(lo.neighbours[0].points, 0);
      EXPECT_GT(lo.neighbours[1].points, 0);
      for (const NeighbourCheck& n : lo.neighbours) {
        const MonodromyCheck& nc = n.check;
        EXPECT_EQ(n.points < 0, n.point.period > lo.point.period);  // T falls along the branch
        EXPECT_LT(std::abs(n.point.param - lo.point.param), 1e-6);
        EXPECT_GT(n.point.orbit.ntst(), lo.point.orbit.ntst());
        EXPECT_EQ(nc.message.find("nan"), std::string::npos) << nc.message;
        // Both sides' multipliers deflated per shooting segment: the trivial
        // one and four below 1e-6 (3e-14 and less measured): on either side
        // of either standstill the orbits are superstable, as the
        // through-stop orbits are.
        ASSERT_EQ(nc.segment_deflated_collocation.size(), 5) << nc.message;
        ASSERT_EQ(nc.segment_deflated_integration.size(), 5) << nc.message;
        for (int i = 1; i < 5; ++i) {
          EXPECT_LT(std::abs(nc.segment_deflated_collocation[i]), 1e-6) << nc.message;
          EXPECT_LT(std::abs(nc.segment_deflated_integration[i]), 1e-6) << nc.message;
        }
        // Both pass through a standstill: before it the front wheel's (its
        // velocities come to rest together and go on in another direction),
        // refined on a mesh graded towards it (1936 intervals); after it the
        // car's full stop (both wheels' at once, z = x, on the stop path's
        // 1920 intervals). With the transfer across it (StandstillPassage)
        // in the collocation's factors and in CVODE's, both agree per
        // segment: before it factors 1.5e-8 apart and multipliers deflated
        // per segment 3.6e-8, after it 2.3e-7 and 1.7e-8 (8 segments; the
        // last release, without the transfer: 1.9e-3 and 1.6e-6, 8.8e-6 and
        // 1.7e-8, neither agreeing).
        EXPECT_EQ(n.point.orbit.ntst(), n.points < 0 ? 1936 : 1920);
        EXPECT_EQ(nc.standstills, 1) << nc.message;
        EXPECT_TRUE(nc.agree) << nc.message;
        EXPECT_TRUE(nc.agree_per_segment) << nc.message;
        EXPECT_LE(nc.segment_difference, 1e-6) << nc.message;
        EXPECT_LE(nc.segment_deflated_difference, 1e-6) << nc.message;
        EXPECT_NE(nc.message.find("standstill passage(s)"), std::string::npos) << nc.message;
      }
      // The two sides' non-trivial multipliers (CompareOneSided) agree to
      // 1e-6 (all below 1e-22 measured; the trivial ones 1 - 1.5e-7 and
      // 1 - 6e-9, each within 1e-7 of CVODE's): reported as the orbit's,
      // their limit, 1 and four below 1e-6: stable. (Without the standstill transfer neither side
      // agreed with CVODE, and the orbit had its own multipliers with the
      // trivial one 0.067 off, flagged unreliable.)
      const OneSidedMultipliers& os = lo.one_sided;
      EXPECT_TRUE(os.agree) << os.message;
      EXPECT_LE(os.difference, 1e-6) << os.message;
      ASSERT_TRUE(lo.one_sided_limit()) << lo.message;
      ASSERT_EQ(lo.point.multipliers.size(), 5);
      EXPECT_EQ(lo.point.multipliers, os.limit.multipliers);
      EXPECT_EQ(os.limit.trivial_index, 0);
      EXPECT_LT(std::abs(lo.point.multipliers[0] - 1.0), 1e-6) << os.message;
      for (int i = 1; i < 5; ++i) EXPECT_LT(std::abs(lo.point.multipliers[i]), 1e-6) << os.message;
      EXPECT_LT(lo.point.trivial_distance, 1e-6);
      EXPECT_TRUE(lo.point.multipliers_reliable) << lo.message;
      EXPECT_TRUE(lo.point.stable) << lo.message;
      EXPECT_NE(lo.message.find("one-sided: the non-trivial multipliers either side, as CVODE "
                                "confirms them, agree to"),
                std::string::npos)
          << lo.message;
      ++standstill;
    }
  }
  EXPECT_EQ(per_segment, 3);
  EXPECT_EQ(refined_from_neighbour, 1);
  EXPECT_EQ(standstill, 1);
  EXPECT_TRUE(stable_long);
}

// The same steep segment on the path with the first step 0.9 times the
// default: both standstill NSMs are checked through their neighbours, and
// every labelled orbit either agrees with CVODE or reports the limit of two
// neighbours that do (CompareOneSided). On this path the 78.84 s NSM lies
// on the far side of the grazing, next to it: its own check cannot reach
// the tolerance (CVODE runs out of steps at the front wheel's standstill),
// and the orbit 16 points after it passes through that standstill, where
// the transfer's own error leaves its trivial multiplier 8e-5 off (CVODE,
// carried across by the same transfer, agrees per segment); the orbit 8
// before it has it 4e-7 off. Their other four are below 1e-13 on both
// sides: no jump, and the trivial ones are not compared (with them
// compared, this read "the multipliers jump"). After the 76.46 s NSM the
// through-stop orbits 1 to 64 points on do not refine (the stop path
// corrects them 1e-5 to 7e-4 from rest), and the one 128 on does: the
// search's bound is 256 points.
TEST(CarOrbits, Gamma5PerturbedPathLabelledOrbitsAgreeOrReportTheirNeighboursLimit) {
  OrbitStudyOptions so;
  so.from = 460.0;
  so.to = 470.0;
  so.steady.seeds = 2;
  so.periodic.ds *= 0.9;
  const OrbitStudyResult r = ContinueOrbits5(SingleTrack5(), 5.0 * M_PI / 180.0, so);
  int agreed = 0, limits = 0;
  for (const LabelledOrbit& lo : r.labelled) {
    ASSERT_TRUE(lo.checked);
    EXPECT_TRUE(lo.check.agree || lo.one_sided_limit()) << lo.label << " " << lo.message;
    agreed += lo.check.agree;
    if (lo.check.agree) {
      EXPECT_TRUE(lo.neighbours.empty());
      EXPECT_FALSE(lo.one_sided_limit());
      continue;
    }
    ++limits;
    SCOPED_TRACE(lo.message);
    EXPECT_EQ(lo.label, "NSM");
    EXPECT_FALSE(lo.check.limitation.empty());
    ASSERT_EQ(lo.neighbours.size(), 2);
    for (const NeighbourCheck& n : lo.neighbours) EXPECT_TRUE(n.check.agree) << n.check.message;
    const OneSidedMultipliers& os = lo.one_sided;
    EXPECT_TRUE(os.agree);
    EXPECT_LE(os.difference, 1e-6);
    ASSERT_EQ(lo.point.multipliers.size(), 5);
    EXPECT_EQ(lo.point.multipliers, os.limit.multipliers);
    EXPECT_LT(std::abs(lo.point.multipliers[os.limit.trivial_index] - 1.0), 1e-3);
    for (int i = 0; i < 5; ++i) {
      if (i != os.limit.trivial_index) {
        EXPECT_LT(std::abs(lo.point.multipliers[i]), 1e-6);
      }
    }
    EXPECT_TRUE(lo.point.stable);
    const auto trivial_off = [](const NeighbourCheck& n) {
      return std::abs(n.check.segment_deflated_collocation[0] - 1.0);
    };
    ASSERT_EQ(lo.neighbours[0].check.segment_deflated_collocation.size(), 5);
    ASSERT_EQ(lo.neighbours[1].check.segment_deflated_collocation.size(), 5);
    const double off_before = trivial_off(lo.neighbours[0]), off_after = trivial_off(lo.neighbours[1]);
    EXPECT_DOUBLE_EQ(lo.point.trivial_distance, std::max(off_before, off_after));
    if (lo.point.period > 78.0) {
      // The trivial ones differ by far more than the tolerance (8e-5
      // measured), the others not.
      EXPECT_GT(std::abs(off_before - off_after), 1e-5);
      EXPECT_LT(lo.point.trivial_distance, 1e-3);
    } else {
      EXPECT_EQ(lo.neighbours[0].points, -64);
      EXPECT_GT(lo.neighbours[1].points, 64);
      EXPECT_LT(lo.point.trivial_distance, 1e-6);
    }
  }
  EXPECT_EQ(limits, 2);
  EXPECT_EQ(agreed + limits, static_cast<int>(r.labelled.size()));
}

// The 5 deg end point (530 N m) passes through the car's full stop: v,
// sigma, omega, Omega_r and Omega_f vanish at once (CVODE's flow passes
// within 1e-9 of x = 0 at rtol 1e-12) and the car, sliding backwards,
// sets off forwards. Near the stop the field depends on the direction of x
// only (the slips are ratios of velocities), so the orbit is linear either
// side of it, and the slips relax onto those two directions infinitely
// fast: the flow collapses every perturbation but the one along the orbit,
// the monodromy has rank one, its four non-trivial multipliers are 0
// (superstable). Measured against CVODE's flow itself (central differences
// of the time-T map: 1.7e-8 and below; bound 1e-6, the differences' noise
// rtol |x| / delta ~ 1e-7 times 10) and against CVODE's monodromy (the
// check). The refinement puts the stop on a mesh point (SeedAtTheStop,
// orbits.cc): |u| 7.3e-12 there (bound 1e-9) on 960 Gauss intervals, the
// saltated trivial multiplier 9.7e-9 off (the refinement's goal 1e-7),
// the check agreeing to 1.1e-8, the period CVODE's to 1.9e-10 relative
// (bound 1e-8). On the branch's 80 Radau intervals the stop lay inside an
// interval 0.63 s long, the orbit passed 4e-3 from rest, its trivial
// multiplier 2.3e-3 off, and the refinement failed.
TEST(CarOrbits, Gamma5EndPointPassesThroughTheFullStopAndAgreesWithCvode) {
  OrbitStudyOptions so;
  so.from = 460.0;
  so.to = 530.0;
  so.steady.seeds = 2;
  so.check_monodromy = false;
  const OrbitStudyResult st = ContinueOrbits5(SingleTrack5(), 5.0 * M_PI / 180.0, so);
  const LabelledOrbit* ep = nullptr;
  for (const LabelledOrbit& lo : st.labelled)
    if (lo.point.type == PointType::kEndPoint && std::abs(lo.point.param - 530.0) < 1e-9) ep = &lo;
  ASSERT_NE(ep, nullptr);
  const PeriodicOrbit& o = ep->point.orbit;
  ASSERT_EQ(ep->point.multipliers.size(), 5);
  EXPECT_LT(std::abs(ep->point.multipliers[0] - 1.0), 1e-2);
  for (int i = 1; i < 5; ++i) EXPECT_LT(std::abs(ep->point.multipliers[i]), 1e-6) << i;
  EXPECT_TRUE(ep->point.stable);
  EXPECT_TRUE(ep->refined) << ep->message;
  EXPECT_EQ(o.points, CollocationPoints::kGauss);
  EXPECT_TRUE(ep->saltated) << ep->message;
  EXPECT_LT(ep->point.trivial_distance, 1e-7) << ep->message;
  // The mesh point closest to rest: the stop, on it.
  int stop = 0;
  for (int j = 1; j < o.ntst(); ++j)
    if (o.Evaluate(o.mesh[j]).norm() < o.Evaluate(o.mesh[stop]).norm()) stop = j;
  EXPECT_LT(o.Evaluate(o.mesh[stop]).norm(), 1e-9);

  const VectorField vf = MakeVectorField(SingleTrack5());
  const Eigen::VectorXd p = o.params;
  OdeProblem pr;
  pr.rhs = [&](double, const Eigen::VectorXd& x, Eigen::VectorXd* d) { return vf.F(x, p, d); };
  pr.jacobian = [&](double, const Eigen::VectorXd& x, Eigen::MatrixXd* j) {
    Eigen::VectorXd f(5);
    vf.Jacobian(x, p, &f, j);
  };
  // vbif simulate's settings (a Newton matrix at every step: the stiffness
  // changes fast at the stop), tighter.
  CvodeOptions co = SimulationOptions::DefaultCvode();
  co.rtol = 1e-12;
  co.atol = 1e-12;
  co.max_steps = 2000000;
  const double t_end = o.period;
  const auto flow = [&](const Eigen::VectorXd& x0, bool record) {
    CvodeOptions c = co;
    c.record_steps = record;
    const CvodeResult r = IntegrateOde(pr, 0.0, x0, t_end, {}, c);
    EXPECT_EQ(r.status, CvodeStatus::kSuccess) << r.message;
    return r;
  };
  // Onto the attractor from the collocation's u(0): 10 periods.
  Eigen::VectorXd x = o.profile.col(0);
  for (int k = 0; k < 10; ++k) x = flow(x, false).x;
  const CvodeResult last = flow(x, true);
  double closest = std::numeric_limits<double>::infinity();
  for (const Eigen::VectorXd& s : last.step_states) closest = std::min(closest, s.norm());
  EXPECT_LT(closest, 1e-6);  // 1.1e-9 measured
  // The period: the time-T map moves x along the orbit by (T_true - T) f.
  Eigen::VectorXd f(5);
  ASSERT_EQ(vf.F(x, p, &f), EvalStatus::kOk);
  const double dt = (last.x - x).dot(f) / f.squaredNorm();
  EXPECT_LT(std::abs(dt) / o.period, 1e-8) << dt;
  // The time-T map's Jacobian by central differences.
  Eigen::MatrixXd m(5, 5);
  for (int i = 0; i < 5; ++i) {
    const double h = 1e-5 * std::max(1.0, std::abs(x[i]));
    Eigen::VectorXd a = x, b = x;
    a[i] += h;
    b[i] -= h;
    m.col(i) = (flow(a, false).x - flow(b, false).x) / (2.0 * h);
  }
  Eigen::EigenSolver<Eigen::MatrixXd> es(m, false);
  std::vector<double> mod;
  for (int i = 0; i < 5; ++i) mod.push_back(std::abs(es.eigenvalues()[i]));
  std::sort(mod.begin(), mod.end(), std::greater<double>());
  EXPECT_LT(std::abs(mod[0] - 1.0), 1e-4) << mod[0];  // the trivial one (3.3e-7 measured)
  for (int i = 1; i < 5; ++i) EXPECT_LT(mod[i], 1e-6) << i;
  // The check, as the study makes it.
  const MonodromyCheck mc = CheckMonodromy(vf, o, 1e-6);
  EXPECT_TRUE(mc.agree) << mc.message;
  EXPECT_LE(mc.matrix_difference, 1e-6) << mc.message;
  // At tol 1e-2 the plain trivial multiplier (1.2e-4 off) is within 0.1 tol,
  // so the check starts from the plain collocation monodromy. CVODE then
  // fails at the stop without bridges, and bridged, its monodromy has the
  // saltation matrices; the collocation's takes them too, so that the two
  // are the same matrix: 1.1e-8 apart as above (the plain one against
  // CVODE's bridged one: 1.2e-4).
  const MonodromyCheck loose = CheckMonodromy(vf, o, 1e-2);
  EXPECT_GE(loose.bridges, 1) << loose.message;
  EXPECT_TRUE(loose.collocation_saltated) << loose.message;
  EXPECT_LE(loose.matrix_difference, 1e-6) << loose.message;
  // The same orbit with the stop at tau = 0: CVODE cannot take a step from
  // the stop (it fails at tau = 5e-14, and the check said "not attainable"),
  // so the check is made from the mesh point farthest from the switching
  // surfaces and agrees there. The multipliers do not depend on the base
  // point: CVODE's from either agree with the collocation's to the check's
  // tolerance, hence with each other to twice it (5e-9 apart measured).
  ASSERT_GT(stop, 0);
  const MonodromyCheck from_stop = CheckMonodromy(vf, RotatedByIntervals(o, stop), 1e-6);
  EXPECT_TRUE(from_stop.agree) << from_stop.message;
  EXPECT_GT(from_stop.base_tau, 0.0) << from_stop.message;
  ASSERT_EQ(from_stop.integration.multipliers.size(), mc.integration.multipliers.size());
  for (Eigen::Index i = 0; i < mc.integration.multipliers.size(); ++i)
    EXPECT_NEAR(std::abs(from_stop.integration.multipliers[i]),
                std::abs(mc.integration.multipliers[i]), 2e-6)
        << i;
}

// A failed corrector step re-adapts the mesh before it retries: the branch
// as bench_orbits_car starts it (the Hopf point of the 480-550 N m study),
// with a first step 1.1 times the default, stopped at 544.62 N m without
// that (Newton cycled on a collocation point at the front tire's capture
// into sticking) and gets to 550 with it.
TEST(CarOrbits, FailedStepReAdaptsTheMeshAtTheCaptureIntoSticking) {
  const SingleTrack5 car;
  const VectorField vf = MakeVectorField(car);
  BranchStudyOptions st = DefaultStudy5();
  st.from = 480.0;
  st.to = 550.0;
  const BranchStudyResult study = ContinueSteadyStates5(car, kGamma10, st);
  const SpecialPoint* hb = nullptr;
  for (const auto& run : study.seeded.runs)
    for (const auto& sp : run.result.branch.special_points)
      if (sp.type == PointType::kHopf && !hb) hb = &sp;
  ASSERT_NE(hb, nullptr);
  const HopfResult h = LocateHopf(vf, hb->point.x, hb->point.params, SingleTrack5::kMd);
  ASSERT_EQ(h.status, HopfStatus::kConverged);
  PeriodicOptions o = DefaultOrbitOptions5();
  o.p_min = 480.0;
  o.p_max = 550.0;
  o.ds *= 1.1;
  const PeriodicResult r = ContinueOrbitsFromHopf(vf, h, o);
  EXPECT_EQ(r.status, ContinuationStatus::kReachedPMax) << r.message;
  EXPECT_GT(r.diagnostics.corrector_failures, 0);
}

TEST(CarOrbits, InvalidOptionsThrowNamingTheField) {
  OrbitStudyOptions o;
  o.from = 500.0;
  o.to = 490.0;
  EXPECT_THROW(ContinueOrbits5(SingleTrack5(), kGamma10, o), std::invalid_argument);
  o = OrbitStudyOptions();
  o.refine_factor = 0;
  std::string why;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("refine_factor"), std::string::npos);
  o = OrbitStudyOptions();
  o.periodic.ntst = 0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("ntst"), std::string::npos);
}

}  // namespace
}  // namespace vbif::vehicle
