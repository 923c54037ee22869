// Closed-loop maneuvers (maneuver.h): the controller (42) with LQR and the
// published gains (41), phase switches by time and by event, the mirror
// symmetry, failures as statuses, and the LQR weight tuning.
#include "vbif/vehicle/maneuver.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "vbif/vehicle/control.h"
#include "vbif/vehicle/steady_state.h"

namespace vbif::vehicle {
namespace {

constexpr double kGamma = 10.0 * M_PI / 180.0, kMd = 696.7;

ManeuverPhase Phase(const std::string& name, SteadyType type, double gamma, const Gain5* k,
                    bool mirror = false) {
  ManeuverPhase p;
  p.name = name;
  p.target.gamma = gamma;
  p.target.md = kMd;
  p.target.type = type;
  if (k) {
    p.controller.source = GainSource::kExplicit;
    p.controller.k = *k;
  }
  p.controller.mirror = mirror;
  return p;
}

const SteadyState& StateOfType(const SteadyResult& r, SteadyType type) {
  for (const SteadyState& s : r.states)
    if (s.type == type) return s;
  ADD_FAILURE() << "no " << ToString(type) << " state";
  return r.states.front();
}

TEST(Maneuver, StartingAtTheTargetStaysThere) {
  const SingleTrack5 car;
  const SteadyResult found = FindSteadyStates5(car, kGamma, kMd);
  const SteadyState& d = StateOfType(found, SteadyType::kDonut);
  ManeuverSpec spec;
  spec.s0 = MakeSimState(d.x);
  spec.standstill_eps = 0.0;  // not at standstill: the unregularised model
  spec.t_end = 10.0;
  spec.dt = 0.1;
  spec.phases = {Phase("D", SteadyType::kDonut, kGamma, nullptr)};
  const ManeuverResult r = RunManeuver(car, spec);
  ASSERT_TRUE(r.ok()) << r.message;
  ASSERT_EQ(r.summaries.size(), 1u);
  const PhaseSummary& s = r.summaries[0];
  EXPECT_TRUE(r.phases[0].linearly_stable);
  EXPECT_TRUE(s.converged);
  EXPECT_EQ(s.t_converge, 0.0);
  // The start is the Newton-polished D (residual ~1e-12), so the error starts
  // at rounding level; the closed loop is stable, so CVODE's local errors
  // (rtol = atol = 1e-8) are damped, not amplified (we measure ~1e-14).
  // 1e-9 is well below the integration tolerance and fails clearly if the
  // loop were open: D's unstable pair (Re = +0.47/s) grows e^{4.7} in 10 s.
  EXPECT_LT(s.final_error, 1e-9);
  EXPECT_EQ(s.saturated_fraction, 0.0);
  EXPECT_NEAR(s.peak_steering_deg, 10.0, 1e-4);
  EXPECT_EQ(s.t_end, 10.0);
}

TEST(Maneuver, PublishedDonutGainConvergesFromStandstill) {
  const SingleTrack5 car;
  ManeuverSpec spec;  // standstill at the origin, paper limits, eps = 1e-3 m/s
  // The slowest closed-loop eigenvalue of K_D at D is -0.25/s on our model:
  // from the end of the spin-up (~8 s) the 1e-3 tolerance takes ~30 s more.
  spec.t_end = 60.0;
  const Gain5 kd = PublishedGainD();
  spec.phases = {Phase("D", SteadyType::kDonut, kGamma, &kd)};
  const ManeuverResult r = RunManeuver(car, spec);
  ASSERT_TRUE(r.ok()) << r.message;
  const PhaseSummary& s = r.summaries[0];
  EXPECT_TRUE(s.converged) << "final error " << s.final_error;
  EXPECT_LT(s.final_error, spec.tolerance);
  EXPECT_GT(s.t_converge, 1.0);  // from standstill it takes time to spin up
  EXPECT_LT(s.t_converge, 60.0);
  // The start saturates the steering (|K (x - x*)| is large at standstill).
  EXPECT_GT(s.peak_steering_deg, 10.0);
  EXPECT_LE(s.peak_steering_deg, 30.0 + 1e-12);
  // The trajectory ends on the donut circle: omega = omega_D.
  EXPECT_NEAR(r.simulation.s[kSimOmega], r.phases[0].x_star[2], 1e-3 * std::abs(r.phases[0].x_star[2]));
}

// The mirrored maneuver (targets at -gamma, gains S_u K S_x) from the
// (symmetric) standstill is the mirror image of the original.
TEST(Maneuver, MirroredManeuverIsTheMirrorImage) {
  const SingleTrack5 car;
  ManeuverSpec a;
  a.t_end = 8.0;
  a.dt = 0.05;
  const Gain5 kd = PublishedGainD();
  a.phases = {Phase("D", SteadyType::kDonut, kGamma, &kd)};
  ManeuverSpec b = a;
  b.phases = {Phase("mirrored D", SteadyType::kDonut, -kGamma, &kd, /*mirror=*/true)};
  const ManeuverResult ra = RunManeuver(car, a), rb = RunManeuver(car, b);
  ASSERT_TRUE(ra.ok() && rb.ok()) << ra.message << " / " << rb.message;
  EXPECT_TRUE((rb.phases[0].x_star - Vec<double, 5>(1, -1, -1, 1, 1).cwiseProduct(ra.phases[0].x_star))
                  .cwiseAbs()
                  .maxCoeff() < 1e-9);
  ASSERT_EQ(ra.simulation.rows.size(), rb.simulation.rows.size());
  double worst = 0.0, worst_gamma = 0.0;
  for (std::size_t i = 0; i < ra.simulation.rows.size(); ++i) {
    const SimState m = MirrorSimState(ra.simulation.rows[i].s);
    const SimState& s = rb.simulation.rows[i].s;
    worst = std::max(worst, ((s - m).cwiseAbs().array() / (m.cwiseAbs().array().max(1.0))).maxCoeff());
    worst_gamma = std::max(worst_gamma, std::abs(rb.simulation.rows[i].u.gamma + ra.simulation.rows[i].u.gamma));
  }
  std::printf("mirror: worst scaled state difference %.3g, steering %.3g rad\n", worst, worst_gamma);
  // The model is symmetric to rounding, but CVODE's error control sees
  // different roundings of mirrored numbers: the trajectories agree to a
  // few times the tolerance (1e-8), amplified by the unstable start; 1e-5 is
  // far below the scale of a genuine asymmetry (O(1) after a few seconds).
  EXPECT_LT(worst, 1e-5);
  EXPECT_LT(worst_gamma, 1e-4);  // the gains (|K| <= 13) times the state difference
  // LQR: the gain designed at the mirrored state is the mirrored gain.
  const SteadyResult fa = FindSteadyStates5(car, kGamma, kMd), fb = FindSteadyStates5(car, -kGamma, kMd);
  const SteadyState& d = StateOfType(fa, SteadyType::kDonut);
  const SteadyState& dm = StateOfType(fb, SteadyType::kDonut);
  const LqrDesign5 da = DesignLqr5(car, d.x, kGamma, kMd), dbm = DesignLqr5(car, dm.x, -kGamma, kMd);
  ASSERT_EQ(da.care.status, CareStatus::kOk);
  ASSERT_EQ(dbm.care.status, CareStatus::kOk);
  // Both are solutions of well-conditioned Riccati equations (relative
  // residual < 1e-10) from states that agree to the MDBM/Newton tolerance.
  EXPECT_LT((MirrorGain(da.care.k) - Gain5(dbm.care.k)).cwiseAbs().maxCoeff(), 1e-6);
  // Mirroring twice is the identity.
  EXPECT_EQ(MirrorGain(MirrorGain(kd)), kd);
}

// A time switch happens exactly at its time (the grid row there belongs to
// the new phase); an event switch at the crossing located by CVODE.
TEST(Maneuver, ScheduleAndEventSwitchesHappenAtTheRightTime) {
  const SingleTrack5 car;
  ManeuverSpec spec;
  spec.t_end = 6.0;
  spec.dt = 0.01;
  const Gain5 kd = PublishedGainD();
  ManeuverPhase p0 = Phase("spin up", SteadyType::kDonut, kGamma, &kd);
  ManeuverPhase p1 = Phase("after v = 2", SteadyType::kDonut, kGamma, nullptr);
  p1.start.at_event = true;
  p1.start.state = kSimV;
  p1.start.level = 2.0;
  p1.start.direction = 1;
  ManeuverPhase p2 = Phase("after 4 s", SteadyType::kDonut, kGamma, &kd);
  p2.start.t = 4.0;
  spec.phases = {p0, p1, p2};
  const ManeuverResult r = RunManeuver(car, spec);
  ASSERT_TRUE(r.ok()) << r.message;
  ASSERT_EQ(r.summaries.size(), 3u);
  // The event row: v = 2 to the root-finding tolerance of CVODE (its
  // interpolant at the located root; 1e-6 m/s is ~100 x rtol * |v|).
  const SimulationRow* ev = nullptr;
  for (const SimulationRow& row : r.simulation.rows)
    if (row.event >= 0) ev = &row;
  ASSERT_NE(ev, nullptr);
  EXPECT_NEAR(ev->s[kSimV], 2.0, 1e-6);
  EXPECT_EQ(ev->mode, 0);
  EXPECT_EQ(r.summaries[1].t_start, ev->t);
  EXPECT_EQ(r.summaries[0].t_end, ev->t);
  EXPECT_GT(ev->t, 0.1);
  EXPECT_LT(ev->t, 4.0);
  EXPECT_EQ(r.summaries[1].t_end, 4.0);
  EXPECT_EQ(r.summaries[2].t_start, 4.0);
  EXPECT_EQ(r.summaries[2].t_end, 6.0);
  // Modes: 0 before the event, 1 until 4 s, 2 from the grid row at 4 s on.
  for (const SimulationRow& row : r.simulation.rows) {
    if (row.event >= 0) continue;
    const int want = row.t <= ev->t ? 0 : (row.t < 4.0 - 1e-12 ? 1 : 2);
    EXPECT_EQ(row.mode, want) << "t = " << row.t;
  }
  // Before the event, the speed is below 2 m/s on every grid row.
  for (const SimulationRow& row : r.simulation.rows) {
    if (row.event < 0 && row.t < ev->t) {
      EXPECT_LT(row.s[kSimV], 2.0);
    }
  }
}

TEST(Maneuver, LastPhaseStopsTheRunAtTheNextStart) {
  const SingleTrack5 car;
  ManeuverSpec spec;
  spec.t_end = 6.0;
  spec.dt = 0.1;
  const Gain5 kd = PublishedGainD();
  ManeuverPhase p1 = Phase("second", SteadyType::kDonut, kGamma, &kd);
  p1.start.t = 2.5;
  spec.phases = {Phase("first", SteadyType::kDonut, kGamma, &kd), p1};
  ManeuverRunOptions ro;
  ro.last_phase = 0;
  const ManeuverResult r = RunManeuver(car, spec, ro);
  ASSERT_TRUE(r.ok()) << r.message;
  EXPECT_EQ(r.summaries.size(), 1u);
  EXPECT_EQ(r.simulation.t, 2.5);
  EXPECT_EQ(r.summaries[0].t_end, 2.5);
  // An event start of the next phase stops the run at the event.
  spec.phases[1].start.at_event = true;
  spec.phases[1].start.state = kSimV;
  spec.phases[1].start.level = 2.0;
  spec.phases[1].start.direction = 1;
  const ManeuverResult re = RunManeuver(car, spec, ro);
  ASSERT_TRUE(re.ok()) << re.message;
  EXPECT_EQ(re.simulation.status, SimulationStatus::kStoppedByEvent);
  EXPECT_NEAR(re.simulation.s[kSimV], 2.0, 1e-6);  // CVODE's located root (as above)
  EXPECT_EQ(re.summaries[0].t_end, re.simulation.t);
  EXPECT_LT(re.simulation.t, 2.5);
}

// A design that cannot be made is a status with the phase in its message,
// never a gain: no steady state of the asked type, a target where the model
// cannot be linearised (a wheel and its centre at rest), and a target whose
// linearisation is not stabilisable.
TEST(Maneuver, FailedTargetOrDesignIsAnErrorNotAGain) {
  const SingleTrack5 car;
  ManeuverSpec spec;
  spec.t_end = 1.0;
  // At Md = 100 N m, gamma = 10 deg there is stable cornering only.
  ManeuverPhase p = Phase("no drifting here", SteadyType::kDrifting, kGamma, nullptr);
  p.target.md = 100.0;
  spec.phases = {p};
  ManeuverResult r = RunManeuver(car, spec);
  EXPECT_EQ(r.status, ManeuverStatus::kTargetNotFound);
  EXPECT_EQ(r.failed_phase, 0);
  EXPECT_NE(r.message.find("phase 0 'no drifting here'"), std::string::npos) << r.message;
  EXPECT_NE(r.message.find("no drifting steady state"), std::string::npos) << r.message;
  EXPECT_TRUE(r.simulation.rows.empty());

  ManeuverPhase q = Phase("at rest", SteadyType::kDonut, kGamma, nullptr);
  q.target.explicit_state = true;
  q.target.x.setZero();
  spec.phases = {q};
  r = RunManeuver(car, spec);
  EXPECT_FALSE(r.ok());
  EXPECT_TRUE(r.status == ManeuverStatus::kDesignFailed || r.status == ManeuverStatus::kTargetNotFound);
  EXPECT_NE(r.message.find("phase 0 'at rest'"), std::string::npos) << r.message;
  EXPECT_TRUE(r.simulation.rows.empty());

  // Not stabilisable: a locked-wheel skid (v = 10 m/s, both wheels at rest).
  // A locked tire slides with mu Fz against its contact point's velocity
  // whatever the wheel's direction, so gamma has no effect on (7), and the
  // neutral modes of the skid (eigenvalues 0) cannot be moved: the PBH test
  // of SolveLqr fails, and the phase gets no gain.
  ManeuverPhase skid = Phase("locked skid", SteadyType::kOther, kGamma, nullptr);
  skid.target.explicit_state = true;
  skid.target.md = 0.0;
  skid.target.x << 10.0, 0.0, 0.0, 0.0, 0.0;
  spec.phases = {skid};
  r = RunManeuver(car, spec);
  EXPECT_EQ(r.status, ManeuverStatus::kDesignFailed);
  EXPECT_NE(r.message.find("phase 0 'locked skid'"), std::string::npos) << r.message;
  EXPECT_NE(r.message.find("not_stabilizable"), std::string::npos) << r.message;
  EXPECT_TRUE(r.phases.empty());
  EXPECT_TRUE(r.simulation.rows.empty());
}

TEST(Maneuver, InvalidSpecThrowsNamingTheField) {
  const SingleTrack5 car;
  ManeuverSpec spec;
  EXPECT_THROW(RunManeuver(car, spec), std::invalid_argument);  // no phase
  spec.phases = {Phase("a", SteadyType::kDonut, kGamma, nullptr), Phase("b", SteadyType::kDonut, kGamma, nullptr)};
  spec.phases[1].start.t = 20.0;  // beyond t_end = 10
  std::string why;
  EXPECT_FALSE(spec.IsValid(&why));
  EXPECT_NE(why.find("phases[1]"), std::string::npos) << why;
  spec.phases[1].start.t = 5.0;
  spec.phases[1].controller.q[2] = 0.0;
  EXPECT_FALSE(spec.IsValid(&why));
  EXPECT_NE(why.find("controller.q"), std::string::npos) << why;
}

// Tuning on a cheap case: from the donut D perturbed, 6 s, a small budget.
TEST(Maneuver, TuneFindsNoWorseWeightsReproducibly) {
  const SingleTrack5 car;
  const SteadyResult found = FindSteadyStates5(car, kGamma, kMd);
  const SteadyState& d = StateOfType(found, SteadyType::kDonut);
  ManeuverSpec spec;
  Eigen::VectorXd x0 = d.x;
  x0[1] += 0.3;  // sigma + 0.3 m/s
  x0[2] -= 0.1;  // omega - 0.1 rad/s
  spec.s0 = MakeSimState(x0);
  spec.standstill_eps = 0.0;
  spec.t_end = 6.0;
  spec.dt = 0.02;
  spec.phases = {Phase("D", SteadyType::kDonut, kGamma, nullptr)};
  TuneOptions to;
  to.max_evals = 12;
  const TuneResult a = TuneLqrWeights(car, spec, 0, to);
  const TuneResult b = TuneLqrWeights(car, spec, 0, to);
  EXPECT_LE(a.evaluations, 12);
  EXPECT_GE(a.evaluations, 6);  // more than the start and a few coordinate steps
  EXPECT_EQ(a.history.size(), static_cast<std::size_t>(a.evaluations));
  // The first evaluation is eq (37).
  EXPECT_EQ(a.initial.q, (Vec<double, 5>::Ones()));
  EXPECT_NEAR(a.initial.r[0], 0.5, 1e-15);
  EXPECT_LE(a.best.cost, a.initial.cost);
  std::printf("tune: %d simulations, cost %.4g -> %.4g s\n", a.evaluations, a.initial.cost, a.best.cost);
  // Reproducible to the bit: the search and the simulations are deterministic.
  EXPECT_EQ(a.best.cost, b.best.cost);
  EXPECT_EQ(a.best.q, b.best.q);
  EXPECT_EQ(a.k, b.k);
  ASSERT_EQ(a.history.size(), b.history.size());
  for (std::size_t i = 0; i < a.history.size(); ++i) EXPECT_EQ(a.history[i].cost, b.history[i].cost);
  // The re-run of the best weights reproduces its cost.
  EXPECT_EQ(TuneCost(a.summary, a.summary.t_end - a.summary.t_start, spec.tolerance, to, false),
            a.best.cost);
}

}  // namespace
}  // namespace vbif::vehicle
