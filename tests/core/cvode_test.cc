// CVODE wrapper on problems with known solutions.
#include "vbif/core/cvode.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <stdexcept>

namespace vbif {
namespace {

OdeProblem Decay(double k) {
  OdeProblem p;
  p.rhs = [k](double, const Eigen::VectorXd& x, Eigen::VectorXd* dx) {
    *dx = -k * x;
    return EvalStatus::kOk;
  };
  return p;
}

// x'' = -w^2 x as (x, v).
OdeProblem Oscillator(double w, bool with_jacobian) {
  OdeProblem p;
  p.rhs = [w](double, const Eigen::VectorXd& x, Eigen::VectorXd* dx) {
    (*dx)[0] = x[1];
    (*dx)[1] = -w * w * x[0];
    return EvalStatus::kOk;
  };
  if (with_jacobian) {
    p.jacobian = [w](double, const Eigen::VectorXd&, Eigen::MatrixXd* j) {
      *j << 0.0, 1.0, -w * w, 0.0;
    };
  }
  return p;
}

TEST(Cvode, ExponentialDecayAtOutputTimes) {
  CvodeOptions opt;
  opt.rtol = 1e-10;
  opt.atol = 1e-14;
  const std::vector<double> times = {0.0, 0.1, 0.5, 1.0, 2.0, 3.0};
  const CvodeResult r = IntegrateOde(Decay(1.5), 0.0, Eigen::VectorXd::Constant(1, 2.0), 3.0, times, opt);
  ASSERT_EQ(r.status, CvodeStatus::kSuccess) << r.message;
  ASSERT_EQ(r.outputs.size(), times.size());
  for (std::size_t i = 0; i < times.size(); ++i) {
    EXPECT_EQ(r.output_times[i], times[i]);
    // Global relative error of a BDF run at rtol 1e-10 stays within a few
    // hundred rtol over these few time constants; 1e-7 relative leaves margin.
    EXPECT_NEAR(r.outputs[i][0], 2.0 * std::exp(-1.5 * times[i]), 1e-7 * 2.0 * std::exp(-1.5 * times[i]));
  }
  EXPECT_EQ(r.t, 3.0);
  EXPECT_GT(r.num_steps, 0);
  EXPECT_GT(r.num_rhs_evals, r.num_steps - 1);
}

TEST(Cvode, HarmonicOscillatorEnergyAndPhaseAfterFivePeriods) {
  const double w = 2.0, period = 2.0 * std::numbers::pi / w, t_end = 5.0 * period;
  for (CvodeMethod method : {CvodeMethod::kBdf, CvodeMethod::kAdams}) {
    for (bool jac : {false, true}) {
      CvodeOptions opt;
      opt.method = method;
      opt.rtol = 1e-11;
      opt.atol = 1e-13;
      Eigen::VectorXd x0(2);
      x0 << 1.0, 0.0;
      const CvodeResult r = IntegrateOde(Oscillator(w, jac), 0.0, x0, t_end, {period, 2.5 * period}, opt);
      ASSERT_EQ(r.status, CvodeStatus::kSuccess) << r.message;
      // Exact: x = cos(w t), v = -w sin(w t). Errors grow about linearly over
      // the periods; with rtol 1e-11 a few 1e-9 is typical, 1e-7 is a safe bound
      // that still catches a wrong phase (one step of phase error is ~1e-3).
      EXPECT_NEAR(r.x[0], 1.0, 1e-7);
      EXPECT_NEAR(r.x[1], 0.0, 1e-7 * w);
      EXPECT_NEAR(r.outputs[0][0], 1.0, 1e-7);
      EXPECT_NEAR(r.outputs[1][0], -1.0, 1e-7);
      EXPECT_NEAR(r.outputs[1][1], 0.0, 1e-7 * w);
      const double energy = 0.5 * (r.x[1] * r.x[1] + w * w * r.x[0] * r.x[0]);
      EXPECT_NEAR(energy, 0.5 * w * w, 1e-7 * w * w);
      if (jac) {
        EXPECT_GT(r.num_jac_evals, 0);
      }
    }
  }
}

TEST(Cvode, StopsAtRootWithDirection) {
  // A falling body: y' = v, v' = -g; it hits y = 0 at sqrt(2 h / g), going down.
  const double g = 9.81, h = 10.0;
  OdeProblem p;
  p.rhs = [g](double, const Eigen::VectorXd& x, Eigen::VectorXd* dx) {
    (*dx)[0] = x[1];
    (*dx)[1] = -g;
    return EvalStatus::kOk;
  };
  p.num_roots = 1;
  p.roots = [](double, const Eigen::VectorXd& x, Eigen::VectorXd* r) { (*r)[0] = x[0]; };
  Eigen::VectorXd x0(2);
  x0 << h, 0.0;
  CvodeOptions opt;
  opt.rtol = 1e-10;
  opt.atol = 1e-12;
  const CvodeResult r = IntegrateOde(p, 0.0, x0, 10.0, {0.5, 5.0}, opt);
  ASSERT_EQ(r.status, CvodeStatus::kRootFound) << r.message;
  ASSERT_EQ(r.roots.size(), 1u);
  const double t_hit = std::sqrt(2.0 * h / g);
  // CVODE locates roots to about 100 ulp of t in time, but the state is
  // interpolated at rtol: 1e-8 s is well above both.
  EXPECT_NEAR(r.roots[0].t, t_hit, 1e-8);
  EXPECT_EQ(r.roots[0].index, 0);
  EXPECT_EQ(r.roots[0].direction, -1);
  EXPECT_NEAR(r.t, t_hit, 1e-8);
  EXPECT_NEAR(r.x[1], -g * t_hit, 1e-7);
  // Only the output time before the root is produced.
  ASSERT_EQ(r.outputs.size(), 1u);
  EXPECT_NEAR(r.outputs[0][0], h - 0.5 * g * 0.25, 1e-8);
}

TEST(Cvode, ReportsEveryRootWhenContinuing) {
  // x = sin t from the oscillator; roots of x at pi, 2 pi, 3 pi, alternating.
  OdeProblem p = Oscillator(1.0, true);
  p.num_roots = 1;
  p.roots = [](double, const Eigen::VectorXd& x, Eigen::VectorXd* r) { (*r)[0] = x[0]; };
  Eigen::VectorXd x0(2);
  x0 << 0.0, 1.0;
  CvodeOptions opt;
  opt.rtol = 1e-11;
  opt.atol = 1e-13;
  opt.stop_at_root = false;
  opt.record_steps = true;
  const CvodeResult r = IntegrateOde(p, 0.0, x0, 10.0, {}, opt);
  ASSERT_EQ(r.status, CvodeStatus::kSuccess) << r.message;
  ASSERT_EQ(r.roots.size(), 3u);
  for (int k = 0; k < 3; ++k) {
    // See StopsAtRootWithDirection for the tolerance.
    EXPECT_NEAR(r.roots[k].t, (k + 1) * std::numbers::pi, 1e-8);
    EXPECT_EQ(r.roots[k].direction, k % 2 == 0 ? -1 : 1);
  }
  ASSERT_GE(r.step_times.size(), 2u);
  EXPECT_EQ(r.step_times.front(), 0.0);
  EXPECT_EQ(r.step_times.back(), 10.0);
  for (std::size_t i = 1; i < r.step_times.size(); ++i) EXPECT_GT(r.step_times[i], r.step_times[i - 1]);
  EXPECT_EQ(r.step_times.size(), r.step_states.size());
}

TEST(Cvode, NeverEvaluatesBeyondTheEnd) {
  // sqrt(1 - t) is undefined beyond t = 1: the integrator must stop at 1.
  double t_max = 0.0;
  OdeProblem p;
  p.rhs = [&t_max](double t, const Eigen::VectorXd&, Eigen::VectorXd* dx) {
    t_max = std::max(t_max, t);
    if (t > 1.0) return EvalStatus::kUndefined;
    (*dx)[0] = std::sqrt(1.0 - t);
    return EvalStatus::kOk;
  };
  const CvodeResult r = IntegrateOde(p, 0.0, Eigen::VectorXd::Zero(1), 0.99, {});
  ASSERT_EQ(r.status, CvodeStatus::kSuccess) << r.message;
  EXPECT_LE(t_max, 0.99);
  // x = (2/3)(1 - (1 - t)^1.5); the default rtol 1e-8 gives ~1e-8 relative.
  EXPECT_NEAR(r.x[0], 2.0 / 3.0 * (1.0 - std::pow(0.01, 1.5)), 1e-6);
}

TEST(Cvode, FailureIsAStatusNotAnException) {
  // x' = x^2, x(0) = 1 blows up at t = 1.
  OdeProblem blow;
  blow.rhs = [](double, const Eigen::VectorXd& x, Eigen::VectorXd* dx) {
    *dx = x.array().square().matrix();
    return EvalStatus::kOk;
  };
  const CvodeResult r = IntegrateOde(blow, 0.0, Eigen::VectorXd::Ones(1), 2.0, {1.5});
  EXPECT_FALSE(r.ok());
  EXPECT_FALSE(r.message.empty());
  EXPECT_TRUE(r.x.allFinite());
  EXPECT_LT(r.t, 1.0 + 1e-3);
  EXPECT_TRUE(r.outputs.empty());

  // A right-hand side that becomes undefined.
  OdeProblem undef;
  undef.rhs = [](double t, const Eigen::VectorXd&, Eigen::VectorXd* dx) {
    if (t > 0.5) return EvalStatus::kUndefined;
    (*dx)[0] = 1.0;
    return EvalStatus::kOk;
  };
  const CvodeResult u = IntegrateOde(undef, 0.0, Eigen::VectorXd::Zero(1), 1.0);
  // CVODE creeps up to t = 0.5, where steps stop advancing t.
  EXPECT_TRUE(u.status == CvodeStatus::kStepTooSmall || u.status == CvodeStatus::kRhsFailure)
      << u.message;
  EXPECT_TRUE(u.x.allFinite());
  EXPECT_LE(u.t, 0.5);
  EXPECT_GT(u.t, 0.5 - 1e-9);  // it got as close as double precision allows
  EXPECT_LT(u.num_steps, 5000);  // and stopped promptly

  CvodeOptions few;
  few.max_steps = 5;
  const CvodeResult m = IntegrateOde(Oscillator(1.0, false), 0.0, Eigen::Vector2d(1.0, 0.0), 100.0, {}, few);
  EXPECT_EQ(m.status, CvodeStatus::kMaxSteps);
  EXPECT_EQ(m.num_steps, 5);
}

TEST(Cvode, RejectsBadInput) {
  const OdeProblem p = Decay(1.0);
  const Eigen::VectorXd x0 = Eigen::VectorXd::Ones(1);
  EXPECT_THROW(IntegrateOde(p, 0.0, Eigen::VectorXd::Constant(1, std::nan("")), 1.0), std::invalid_argument);
  EXPECT_THROW(IntegrateOde(p, 0.0, Eigen::VectorXd(), 1.0), std::invalid_argument);
  EXPECT_THROW(IntegrateOde(p, 1.0, x0, 0.0), std::invalid_argument);
  EXPECT_THROW(IntegrateOde(p, 0.0, x0, std::numeric_limits<double>::infinity()), std::invalid_argument);
  EXPECT_THROW(IntegrateOde(p, 0.0, x0, 1.0, {2.0}), std::invalid_argument);
  EXPECT_THROW(IntegrateOde(p, 0.0, x0, 1.0, {0.5, 0.2}), std::invalid_argument);
  CvodeOptions bad;
  bad.rtol = 0.0;
  EXPECT_THROW(IntegrateOde(p, 0.0, x0, 1.0, {}, bad), std::invalid_argument);
  bad = CvodeOptions();
  bad.atol = -1.0;
  EXPECT_THROW(IntegrateOde(p, 0.0, x0, 1.0, {}, bad), std::invalid_argument);
  bad = CvodeOptions();
  bad.atol_vector = Eigen::VectorXd::Ones(3);
  EXPECT_THROW(IntegrateOde(p, 0.0, x0, 1.0, {}, bad), std::invalid_argument);
  std::string why;
  bad = CvodeOptions();
  bad.max_steps = 0;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("max_steps"), std::string::npos);
  OdeProblem no_roots = p;
  no_roots.num_roots = 1;
  EXPECT_THROW(IntegrateOde(no_roots, 0.0, x0, 1.0), std::invalid_argument);
}

TEST(Cvode, ZeroLengthIntervalReturnsInitialState) {
  const CvodeResult r = IntegrateOde(Decay(1.0), 2.0, Eigen::VectorXd::Constant(1, 3.0), 2.0, {2.0});
  ASSERT_EQ(r.status, CvodeStatus::kSuccess);
  EXPECT_EQ(r.x[0], 3.0);
  ASSERT_EQ(r.outputs.size(), 1u);
  EXPECT_EQ(r.outputs[0][0], 3.0);
}

TEST(Cvode, IntegratorIsReusableAcrossDimensions) {
  CvodeIntegrator integ;
  CvodeOptions opt;
  opt.rtol = 1e-10;
  opt.atol = 1e-13;
  for (int rep = 0; rep < 3; ++rep) {
    const CvodeResult a = integ.Integrate(Decay(2.0), 0.0, Eigen::VectorXd::Ones(3), 1.0, {}, opt);
    ASSERT_EQ(a.status, CvodeStatus::kSuccess);
    // Same bound as ExponentialDecayAtOutputTimes.
    EXPECT_NEAR(a.x[2], std::exp(-2.0), 1e-7 * std::exp(-2.0));
    const CvodeResult b = integ.Integrate(Oscillator(1.0, true), 0.0, Eigen::Vector2d(1.0, 0.0),
                                          std::numbers::pi, {}, opt);
    ASSERT_EQ(b.status, CvodeStatus::kSuccess);
    EXPECT_NEAR(b.x[0], -1.0, 1e-7);  // as in the oscillator test
  }
}

TEST(Cvode, UserExceptionsPropagate) {
  OdeProblem p;
  p.rhs = [](double t, const Eigen::VectorXd&, Eigen::VectorXd* dx) -> EvalStatus {
    (*dx)[0] = 1.0;
    if (t > 0.1) throw std::logic_error("user bug");
    return EvalStatus::kOk;
  };
  EXPECT_THROW(IntegrateOde(p, 0.0, Eigen::VectorXd::Zero(1), 1.0), std::logic_error);
}

}  // namespace
}  // namespace vbif
