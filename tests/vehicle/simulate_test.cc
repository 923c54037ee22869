// Time simulation of the 5-DoF car with its latent kinematics (simulate.h),
// checked against steady states, their eigenvalues, the latent circle of a
// steady state, a conservation law of straight driving, and event location.
#include "vbif/vehicle/simulate.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "vbif/core/eigen_instances.h"
#include "vbif/core/vector_field.h"
#include "vbif/vehicle/steady_state.h"

namespace vbif::vehicle {
namespace {

constexpr double kGamma10 = 10.0 * M_PI / 180.0;

SteadyState FindType(double md, SteadyType type) {
  const SingleTrack5 car;
  const SteadyResult res = FindSteadyStates5(car, kGamma10, md);
  for (const SteadyState& s : res.states)
    if (s.type == type) return s;
  ADD_FAILURE() << "no " << ToString(type) << " state at Md = " << md;
  return {};
}

TEST(Simulate, StaysAtAStableSteadyStateAndTracesItsCircle) {
  const SingleTrack5 car;
  const SteadyState a = FindType(54.1, SteadyType::kCornering);  // A, Fig 10(a)
  ASSERT_EQ(a.x.size(), 5);
  ASSERT_EQ(a.n_unstable, 0);
  SimulationOptions o;
  o.t_end = 20.0;
  o.dt = 0.05;
  const SimulationResult r =
      SimulateCar5(car, o, MakeSimState(a.x), ConstantInputs(kGamma10, 54.1));
  ASSERT_EQ(r.status, SimulationStatus::kSuccess) << r.message;
  ASSERT_EQ(r.rows.size(), 401u);
  EXPECT_DOUBLE_EQ(r.rows.back().t, 20.0);
  // The polished state has |f| ~ 1e-12 and is stable: the simulation can
  // only drift by the integration error, far below 1e-8 (the tolerances act on
  // differences of a constant solution).
  const double rho = std::hypot(a.x[0], a.x[1]) / std::abs(a.x[2]);  // Section 2.2
  const Eigen::Vector2d centre = rho * Eigen::Vector2d(-a.x[1], a.x[0]).normalized();  // omega > 0
  for (const SimulationRow& row : r.rows) {
    EXPECT_LT((BodyState(row.s) - a.x).cwiseAbs().maxCoeff(), 1e-8) << "t = " << row.t;
    // The latent trace (6): a circle of radius |v_G|/omega about `centre`,
    // to the integration accuracy (rtol 1e-8 over ~1.2 turns, radius 16 m).
    EXPECT_NEAR((row.s.head<2>() - centre).norm(), rho, 1e-5) << "t = " << row.t;
    EXPECT_NEAR(row.s[kSimPsi], a.x[2] * row.t, 1e-7);
    EXPECT_DOUBLE_EQ(row.u.gamma, kGamma10);
    EXPECT_DOUBLE_EQ(row.u.Md, 54.1);
  }
}

// Deviation of the body state from x* in the coordinates of J's eigenvectors.
Eigen::VectorXcd Modal(const Eigen::MatrixXcd& vinv, const SimulationRow& row,
                       const Eigen::VectorXd& xs) {
  return vinv * (BodyState(row.s) - xs).cast<std::complex<double>>();
}

TEST(Simulate, PerturbedStableStateConvergesAtItsSlowestEigenvalue) {
  const SingleTrack5 car;
  const SteadyState a = FindType(54.1, SteadyType::kCornering);
  ASSERT_EQ(a.x.size(), 5);
  SimulationOptions o;
  o.t_end = 120.0;
  o.dt = 1.0;
  Eigen::VectorXd x0 = a.x;
  x0[SingleTrack5::kSigma] += 0.3;
  x0[SingleTrack5::kOmega] += 0.1;
  x0[SingleTrack5::kV] -= 1.0;
  const SimulationResult r = SimulateCar5(car, o, MakeSimState(x0), ConstantInputs(kGamma10, 54.1));
  ASSERT_EQ(r.status, SimulationStatus::kSuccess) << r.message;
  const double lam = a.eigenvalues[0].real();  // the slowest mode, about -0.071 1/s
  ASSERT_LT(lam, 0.0);
  ASSERT_NEAR(a.eigenvalues[0].imag(), 0.0, 1e-12);
  // Late in the run only the slowest mode is left (the next decays at
  // Re = -6 1/s): the deviation shrinks by exp(lam * 20 s) between t = 80
  // and t = 100 s, to a few per cent (nonlinear terms ~ deviation ~ 1e-3).
  const double d80 = (BodyState(r.rows[80].s) - a.x).norm();
  const double d100 = (BodyState(r.rows[100].s) - a.x).norm();
  EXPECT_NEAR(std::log(d100 / d80) / 20.0, lam, 0.03 * std::abs(lam));
  EXPECT_LT((BodyState(r.rows.back().s) - a.x).norm(), 1e-2 * (x0 - a.x).norm());
}

TEST(Simulate, UnstableStatesGrowAtTheirEigenvalueRate) {
  const SingleTrack5 car;
  const VectorField vf = MakeVectorField(car);
  for (SteadyType type : {SteadyType::kDonut, SteadyType::kDrifting}) {  // D and C at 696.7 N m
    const SteadyState st = FindType(696.7, type);
    ASSERT_EQ(st.x.size(), 5);
    Eigen::VectorXd f;
    Eigen::MatrixXd jx;
    ASSERT_EQ(vf.Jacobian(st.x, Eigen::Vector2d(kGamma10, 696.7), &f, &jx), EvalStatus::kOk);
    Eigen::EigenSolver<Eigen::MatrixXd> es(jx);
    int k = 0;
    for (int i = 1; i < 5; ++i)
      if (es.eigenvalues()[i].real() > es.eigenvalues()[k].real()) k = i;
    const std::complex<double> lam = es.eigenvalues()[k];
    ASSERT_GT(lam.real(), 0.1);
    const Eigen::MatrixXcd vinv = es.eigenvectors().inverse();
    // Start along the real part of the leading eigenvector, 1e-6 of the state.
    Eigen::VectorXd dir = es.eigenvectors().col(k).real();
    if (dir.norm() < 1e-3) dir = es.eigenvectors().col(k).imag();
    const Eigen::VectorXd x0 = st.x + 1e-6 * st.x.norm() * dir.normalized();
    SimulationOptions o;
    o.t_end = 4.0;
    o.dt = 0.5;
    o.cvode.rtol = 1e-11;
    o.cvode.atol = 1e-13;
    const SimulationResult r =
        SimulateCar5(car, o, MakeSimState(x0), ConstantInputs(kGamma10, 696.7));
    ASSERT_EQ(r.status, SimulationStatus::kSuccess) << r.message;
    // The modal amplitude of the leading eigenvalue grows as exp(Re lambda t)
    // (for a complex pair its modulus does); at 1e-6 the nonlinear terms are
    // ~1e-5 relative after the growth (e^(1.2*4) ~ 120), and the integration
    // error (rtol 1e-11) is far smaller: a few per cent is generous.
    const double c0 = std::abs(Modal(vinv, r.rows.front(), st.x)[k]);
    const double c4 = std::abs(Modal(vinv, r.rows.back(), st.x)[k]);
    const double rate = std::log(c4 / c0) / 4.0;
    EXPECT_NEAR(rate, lam.real(), 0.02 * lam.real()) << ToString(type);
    // And it does diverge: the deviation grew (by e^(4 Re lambda) = 6.6 for
    // D, 127 for C, up to the projection of the start on the other modes).
    EXPECT_GT((BodyState(r.rows.back().s) - st.x).norm(),
              2.0 * (x0 - st.x).norm()) << ToString(type);
  }
}

// Straight driving (gamma = 0, sigma = omega = 0): m v' = Fx_r + Fx_f and
// D Omega' = Md - r Fx_r, -r Fx_f (eq 7) give the exact balance
// m v + (D/r)(Omega_r + Omega_f) = const + Md t / r, whatever the tire does.
TEST(Simulate, StraightDrivingConservesTheMomentumBalanceAndSwitchesModesOnTime) {
  const SingleTrack5 car;
  const VehicleParams& vp = car.params();
  SimulationOptions o;
  o.t_end = 3.0;
  o.dt = 0.01;
  o.mode_switches = {{1.0, 1}};
  const InputPolicy policy = [](double, const SimState&, int mode) {
    return CarInputs{0.0, mode == 0 ? 0.0 : 400.0, 0.0};
  };
  // Rear wheel spinning faster than the car: the tire slips and accelerates it.
  const SimState s0 = MakeSimState((Eigen::VectorXd(5) << 5.0, 0.0, 0.0, 20.0, 5.0 / vp.r).finished());
  const SimulationResult r = SimulateCar5(car, o, s0, policy);
  ASSERT_EQ(r.status, SimulationStatus::kSuccess) << r.message;
  EXPECT_EQ(r.num_segments, 2);
  auto balance = [&](const SimulationRow& row) {
    return vp.m() * row.s[kSimV] + vp.D / vp.r * (row.s[kSimOmegaR] + row.s[kSimOmegaF]);
  };
  const double b0 = balance(r.rows.front());  // 6000 + 15 (20 + 16.7) ~ 6550 kg m/s
  double energy = std::numeric_limits<double>::infinity();
  for (const SimulationRow& row : r.rows) {
    const double expected = b0 + (row.t > 1.0 ? 400.0 * (row.t - 1.0) / vp.r : 0.0);
    // rtol 1e-8 on states of size 10: the balance holds to ~1e-6 relative.
    EXPECT_NEAR(balance(row), expected, 1e-6 * b0) << "t = " << row.t;
    if (row.event < 0) {
      EXPECT_EQ(row.mode, row.t < 1.0 ? 0 : 1) << "t = " << row.t;
    }
    EXPECT_EQ(row.s[kSimY], 0.0);
    EXPECT_EQ(row.s[kSimSigma], 0.0);
    EXPECT_EQ(row.s[kSimPsi], 0.0);
    // Without torque the tire only dissipates: kinetic energy never grows.
    if (row.t <= 1.0) {
      const double e = 0.5 * vp.m() * Square(row.s[kSimV]) +
                       0.5 * vp.D * (Square(row.s[kSimOmegaR]) + Square(row.s[kSimOmegaF]));
      EXPECT_LE(e, energy * (1.0 + 1e-9)) << "t = " << row.t;
      energy = e;
    }
  }
  // x advances by the integral of v: trapezoid rule on the 0.01 s grid, to
  // O(dt^2 v'') ~ 1e-4 m.
  double x = 0.0;
  for (std::size_t i = 1; i < r.rows.size(); ++i)
    x += 0.5 * (r.rows[i].t - r.rows[i - 1].t) * (r.rows[i].s[kSimV] + r.rows[i - 1].s[kSimV]);
  EXPECT_NEAR(r.rows.back().s[kSimX], x, 1e-3);
}

TEST(Simulate, LocatesAStateEventAndSwitchesTheModeThere) {
  const SingleTrack5 car;
  const SteadyState a = FindType(54.1, SteadyType::kCornering);  // Omega_r = 20.8 rad/s
  ASSERT_EQ(a.x.size(), 5);
  const double threshold = 15.0;
  SimulationOptions o;
  o.t_end = 10.0;
  o.dt = 0.1;
  SimEvent ev;
  ev.name = "rear_slow";
  ev.g = [threshold](double, const SimState& s, const CarInputs&) {
    return s[kSimOmegaR] - threshold;
  };
  ev.direction = -1;
  ev.next_mode = 1;
  ev.active_modes = {0};
  o.events = {ev};
  // Mode 0 brakes the rear wheel; mode 1 releases the brake.
  const InputPolicy policy = [](double, const SimState&, int mode) {
    return CarInputs{kGamma10, mode == 0 ? -400.0 : 0.0, 0.0};
  };
  const SimulationResult r = SimulateCar5(car, o, MakeSimState(a.x), policy);
  ASSERT_EQ(r.status, SimulationStatus::kSuccess) << r.message;
  ASSERT_EQ(r.event_names, std::vector<std::string>{"rear_slow"});
  int n_events = 0;
  double t_event = 0.0;
  for (const SimulationRow& row : r.rows) {
    if (row.event != 0) continue;
    ++n_events;
    t_event = row.t;
    EXPECT_EQ(row.direction, -1);
    // CVODE's root finder brackets the zero to ~1e-12 s: g at the event is
    // |Omega_r'| * 1e-12 plus the interpolation error, far below 1e-6.
    EXPECT_NEAR(row.s[kSimOmegaR], threshold, 1e-6);
  }
  ASSERT_EQ(n_events, 1);
  for (const SimulationRow& row : r.rows) {
    if (row.event >= 0) continue;
    EXPECT_EQ(row.mode, row.t < t_event ? 0 : 1);
    EXPECT_DOUBLE_EQ(row.u.Md, row.t < t_event ? -400.0 : 0.0);
  }
  // Independent check of the event time: a terminal event in a run at much
  // tighter tolerance (its own root finding) agrees to the integration error.
  SimulationOptions tight = o;
  tight.events[0].next_mode = -1;
  tight.events[0].terminal = true;
  tight.cvode.rtol = 1e-12;
  tight.cvode.atol = 1e-12;
  const SimulationResult rt = SimulateCar5(car, tight, MakeSimState(a.x), policy);
  ASSERT_EQ(rt.status, SimulationStatus::kStoppedByEvent) << rt.message;
  EXPECT_NEAR(rt.t, t_event, 1e-6);
  EXPECT_NEAR(rt.s[kSimOmegaR], threshold, 1e-9);
  EXPECT_GT(t_event, 0.0);
}

TEST(Simulate, StartsFromStandstillWithTheRegularisation) {
  const SingleTrack5 car;
  SimulationOptions o;
  o.t_end = 5.0;
  o.dt = 0.05;
  const SimState s0 = SimState::Zero();
  const InputPolicy policy = ConstantInputs(kGamma10, 300.0);
  // Without regularisation both wheels and their centres are at rest: undefined.
  const SimulationResult bad = SimulateCar5(car, o, s0, policy);
  EXPECT_EQ(bad.status, SimulationStatus::kUndefinedStart);
  EXPECT_EQ(bad.rows.size(), 0u);
  o.standstill_eps = kStandstillEps;
  o.log_switching = true;
  const SimulationResult r = SimulateCar5(car, o, s0, policy);
  ASSERT_EQ(r.status, SimulationStatus::kSuccess) << r.message;
  for (const SimulationRow& row : r.rows) ASSERT_TRUE(row.s.allFinite()) << "t = " << row.t;
  // The car has driven off forwards, turning left.
  EXPECT_GT(r.s[kSimV], 1.0);
  EXPECT_GT(r.s[kSimX], 1.0);
  EXPECT_GT(r.s[kSimPsi], 0.0);
  // The front tire leaves total sliding once the front wheel spins up:
  // an adhesion event of the front tire is logged.
  bool front_adhesion = false;
  for (const SimulationRow& row : r.rows)
    front_adhesion = front_adhesion || row.event == SingleTrack5::kAdhesionFront;
  EXPECT_TRUE(front_adhesion);
}

TEST(Simulate, RejectsBadOptionsNamingTheField) {
  const SingleTrack5 car;
  SimulationOptions o;
  o.dt = 0.0;
  std::string why;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("dt"), std::string::npos);
  EXPECT_THROW(SimulateCar5(car, o, SimState::Zero(), ConstantInputs(0, 0)), std::invalid_argument);
  o = SimulationOptions();
  o.mode_switches = {{20.0, 1}};  // beyond t_end
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("mode_switches"), std::string::npos);
  o = SimulationOptions();
  EXPECT_THROW(SimulateCar5(car, o, SimState::Constant(NAN), ConstantInputs(0, 0)),
               std::invalid_argument);
  EXPECT_THROW(SimulateCar5(car, o, SimState::Zero(), InputPolicy()), std::invalid_argument);
}

TEST(Simulate, SaturatesTheInputs) {
  const SingleTrack5 car;
  SimulationOptions o;
  o.t_end = 0.1;
  o.dt = 0.05;
  o.limits.gamma_max = 30.0 * M_PI / 180.0;
  o.limits.md_min = 0.0;
  o.limits.md_max = 900.0;
  const SteadyState a = FindType(54.1, SteadyType::kCornering);
  ASSERT_EQ(a.x.size(), 5);
  const SimulationResult r = SimulateCar5(car, o, MakeSimState(a.x), ConstantInputs(1.0, 2000.0));
  ASSERT_TRUE(r.ok()) << r.message;
  EXPECT_DOUBLE_EQ(r.rows.front().u.gamma, 30.0 * M_PI / 180.0);
  EXPECT_DOUBLE_EQ(r.rows.front().u.Md, 900.0);
}

TEST(Simulate, DetectsThePeriodOfAStableOrbit) {
  // A synthetic result: omega = sin(2 pi t / 3) sampled with section events
  // at its upward zeros; the period is 3 s.
  SimulationResult r;
  for (int i = 0; i <= 300; ++i) {
    SimulationRow row;
    row.t = 0.05 * i;
    row.s[kSimOmega] = std::sin(2.0 * M_PI * row.t / 3.0);
    row.s[kSimV] = std::cos(2.0 * M_PI * row.t / 3.0);
    r.rows.push_back(row);
    if (i % 60 == 0) {
      row.event = 0;
      r.rows.push_back(row);
    }
  }
  const PoincarePeriod p = DetectPeriod(r, 0);
  ASSERT_TRUE(p.found) << p.message;
  EXPECT_EQ(p.crossings_per_period, 1);
  EXPECT_NEAR(p.period, 3.0, 1e-12);
  EXPECT_NEAR(p.t_end, 15.0, 1e-12);
}

}  // namespace
}  // namespace vbif::vehicle
