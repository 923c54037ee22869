// The latent dynamics (6) along a steady state: the centre of gravity runs on
// a circle of radius rho_G = sqrt(v^2 + sigma^2)/|omega| (Section 2.2), turning
// counterclockwise for omega > 0.
#include <gtest/gtest.h>

#include <cmath>

#include "vbif/core/cvode.h"
#include "vbif/vehicle/single_track.h"
#include "vbif/vehicle/steady_state.h"

namespace vbif::vehicle {
namespace {

TEST(LatentKinematics, SteadyStatesTraceCirclesOfTheExpectedRadius) {
  const SingleTrack5 car;
  const SteadyResult res = FindSteadyStates5(car, 10.0 * M_PI / 180.0, 696.7);
  ASSERT_EQ(res.status, SteadyStatus::kOk);
  ASSERT_FALSE(res.states.empty());
  for (const SteadyState& s : res.states) {
    const Vec<double, 5> x = s.x;
    OdeProblem prob;
    prob.rhs = [&x](double, const Eigen::VectorXd& q, Eigen::VectorXd* dq) {
      *dq = LatentRhs5<double>(x, q[2]);
      return EvalStatus::kOk;
    };
    const double period = 2.0 * M_PI / std::abs(x[2]);
    std::vector<double> times;
    for (int k = 1; k <= 8; ++k) times.push_back(period * k / 8.0);
    CvodeOptions o;
    o.rtol = 1e-10;
    o.atol = 1e-10;
    const CvodeResult r = IntegrateOde(prob, 0.0, Eigen::VectorXd::Zero(5), period, times, o);
    ASSERT_EQ(r.status, CvodeStatus::kSuccess) << r.message;
    // Centre of the circle: from the origin, perpendicular to the initial
    // velocity (v, sigma), on the side of the turn.
    const double rho = std::hypot(x[0], x[1]) / std::abs(x[2]);
    const double sgn = x[2] > 0 ? 1.0 : -1.0;
    const Eigen::Vector2d centre = sgn * rho * Eigen::Vector2d(-x[1], x[0]).normalized();
    for (const Eigen::VectorXd& q : r.outputs) {
      // rtol 1e-10 over one period: the radius is kept to ~1e-8 relative.
      EXPECT_NEAR((q.head<2>() - centre).norm(), rho, 1e-7 * rho) << ToString(s.type);
    }
    // After one period the car is back at the start with psi = +-2 pi.
    EXPECT_NEAR(r.outputs.back().head<2>().norm(), 0.0, 1e-6 * rho);
    EXPECT_NEAR(r.outputs.back()[2], sgn * 2.0 * M_PI, 1e-8);
  }
}

}  // namespace
}  // namespace vbif::vehicle
