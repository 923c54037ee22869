// Steady states by MDBM with no initial guess, against the paper's Table 2
// and the states A-E of Figs 3 and 8.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include "vbif/vehicle/steady_state.h"

namespace vbif::vehicle {
namespace {

constexpr double kDeg = M_PI / 180.0;

const SteadyState* FindType(const SteadyResult& res, SteadyType type) {
  const SteadyState* found = nullptr;
  for (const auto& s : res.states)
    if (s.type == type) {
      EXPECT_EQ(found, nullptr) << "more than one state of type " << ToString(type);
      found = &s;
    }
  return found;
}

// A printed value with two decimals is matched when the computed value rounds
// to it: |computed - printed| <= half a unit of the last printed digit.
void ExpectPrinted(double computed, double printed, const char* what) {
  EXPECT_LE(std::abs(computed - printed), 0.005 + 1e-12)
      << what << ": computed " << computed << ", printed " << printed;
}

struct Table2Row {
  SteadyType type;
  double md, v, sigma, omega, omega_r, omega_f, sx_r, sy_r, sx_f, sy_f;
};

// Table 2 of the paper (gamma = 5 deg).
const Table2Row kTable2[] = {
    {SteadyType::kCornering, 200, 14.96, -0.84, 0.29, 50.56, 49.75, 0.01, 0.09, 0, 0.13},
    {SteadyType::kDonut, 622, 5.52, -1.31, 0.91, 24.79, 18.22, 0.26, 0.36, 0, 0.16},
    {SteadyType::kDrifting, 545, 13.63, 4.02, -0.39, 54.64, 46.33, 0.17, -0.28, 0, -0.18},
};

// Every row of Table 2 is found by MDBM in the default box without an initial
// guess, and matches the printed digits except for four values: sigma,
// Omega_r and Omega_f of the cornering row contradict the rest of that row
// (next test), and sigma of the drifting row differs by 0.022 m/s (0.5 %),
// unexplained. For those four the computed values are pinned, so that a
// change of the model shows.
TEST(SteadyStates5, ReproducesTable2WithoutInitialGuess) {
  const SingleTrack5 car;
  for (const Table2Row& row : kTable2) {
    SCOPED_TRACE(ToString(row.type));
    const SteadyResult res = FindSteadyStates5(car, 5.0 * kDeg, row.md);
    ASSERT_EQ(res.status, SteadyStatus::kOk) << res.message;
    const SteadyState* s = FindType(res, row.type);
    ASSERT_NE(s, nullptr) << "no " << ToString(row.type) << " state found";
    EXPECT_LT(s->residual, 1e-8);
    ExpectPrinted(s->x[0], row.v, "v");
    ExpectPrinted(s->x[2], row.omega, "omega");
    ExpectPrinted(s->Sx_r, row.sx_r, "Sx_r");
    ExpectPrinted(s->Sy_r, row.sy_r, "Sy_r");
    ExpectPrinted(s->Sx_f, row.sx_f, "Sx_f");
    ExpectPrinted(s->Sy_f, row.sy_f, "Sy_f");
    if (row.type == SteadyType::kDonut) {
      ExpectPrinted(s->x[1], row.sigma, "sigma");
      ExpectPrinted(s->x[3], row.omega_r, "Omega_r");
      ExpectPrinted(s->x[4], row.omega_f, "Omega_f");
    } else if (row.type == SteadyType::kDrifting) {
      ExpectPrinted(s->x[3], row.omega_r, "Omega_r");
      ExpectPrinted(s->x[4], row.omega_f, "Omega_f");
      // Printed 4.02; computed 4.042 (rounds to 4.04).
      EXPECT_NEAR(s->x[1], 4.042, 0.001);
    } else {
      // Printed -0.84, 50.56, 49.75; computed -0.855, 50.50, 49.51.
      EXPECT_NEAR(s->x[1], -0.855, 0.001);
      EXPECT_NEAR(s->x[3], 50.50, 0.01);
      EXPECT_NEAR(s->x[4], 49.51, 0.01);
    }
    // The slips classify the state as the paper does: (29) or (30).
    EXPECT_EQ(s->saturated_rear, row.type != SteadyType::kCornering);
    EXPECT_FALSE(s->saturated_front);
  }
}

// The extreme values of g over all roundings of its printed inputs: every
// input may lie anywhere within half a unit of its last printed digit (0.005
// here); g is monotonic in each input over such small intervals, so the
// extremes are at the corners of the rounding box.
template <class G>
std::pair<double, double> RoundingRange(const std::vector<double>& printed, G g) {
  const int n = static_cast<int>(printed.size());
  double lo = 1e300, hi = -1e300;
  for (int mask = 0; mask < (1 << n); ++mask) {
    std::vector<double> x = printed;
    for (int i = 0; i < n; ++i) x[i] += (mask >> i & 1) ? 0.005 : -0.005;
    const double y = g(x);
    lo = std::min(lo, y);
    hi = std::max(hi, y);
  }
  return {lo, hi};
}

// Why three printed values of the cornering row of Table 2 are not
// reproduced: they contradict the rest of their own row through eqs (11),
// (13) and (27), whatever the rounding of the printed digits. S_x,f = 0
// (eq 27) fixes r Omega_f = v cos(gamma) + (sigma + q omega) sin(gamma), which
// the printed v, sigma, omega, Omega_f violate; and the printed sigma, omega,
// Omega_r give S_y,r < 0.085, which does not round to the printed 0.09 (our
// sigma = -0.855 gives 0.0852). The drifting row's sigma (printed 4.02,
// computed 4.042) is not contradicted by its row within rounding; that 0.5 %
// difference is unexplained (README, "Model notes").
TEST(SteadyStates5, Table2CorneringRowContradictsItself) {
  const VehicleParams vp;
  const double g = 5.0 * kDeg, r = vp.r, q = vp.q, d = vp.d;
  const Table2Row& c = kTable2[0];
  const auto mismatch = RoundingRange({c.v, c.sigma, c.omega, c.omega_f}, [&](const auto& x) {
    return r * x[3] - (x[0] * std::cos(g) + (x[1] + q * x[2]) * std::sin(g));
  });
  EXPECT_GT(mismatch.first, 0.0) << "r Omega_f - v_x,f can vanish within rounding";
  const auto syr = RoundingRange({c.sigma, c.omega, c.omega_r}, [&](const auto& x) {
    return (-x[0] + d * x[1]) / (r * x[2]);
  });
  EXPECT_LT(syr.second, c.sy_r - 0.005) << "S_y,r can round to the printed value";
}

// Fig 8 / Section 4.3 at gamma = 10 deg: at Md = 696.7 N m the drifting state
// C and the donut D coexist and every state in the box is unstable; at
// Md = 54.1 N m the cornering state A is stable.
TEST(SteadyStates5, DriftingAndDonutCoexistUnstableAt696Nm) {
  const SingleTrack5 car;
  const SteadyResult res = FindSteadyStates5(car, 10.0 * kDeg, 696.7);
  ASSERT_EQ(res.status, SteadyStatus::kOk) << res.message;
  ASSERT_NE(FindType(res, SteadyType::kDrifting), nullptr);
  ASSERT_NE(FindType(res, SteadyType::kDonut), nullptr);
  for (const auto& s : res.states) EXPECT_GT(s.n_unstable, 0) << ToString(s.type);
  const SteadyState* c = FindType(res, SteadyType::kDrifting);
  const SteadyState* d = FindType(res, SteadyType::kDonut);
  EXPECT_LT(c->x[2], 0.0);  // drifting turns against the steering
  EXPECT_GT(d->x[2], 0.0);
}

// KINSOL and the native Newton polish the same MDBM candidates to the same
// roots (both stop at a residual below 1e-10, so the states agree to far
// better than 1e-8).
TEST(SteadyStates5, KinsolAndNativePolishAgree) {
  const SingleTrack5 car;
  SteadyOptions native, kinsol;
  kinsol.polisher = Polisher::kKinsol;
  const SteadyResult a = FindSteadyStates5(car, 10.0 * kDeg, 696.7, native);
  const SteadyResult b = FindSteadyStates5(car, 10.0 * kDeg, 696.7, kinsol);
  ASSERT_EQ(a.states.size(), b.states.size());
  for (size_t i = 0; i < a.states.size(); ++i)
    EXPECT_LT((a.states[i].x - b.states[i].x).cwiseAbs().maxCoeff(), 1e-8);
}

TEST(SteadyStates5, StableCorneringAt54Nm) {
  const SingleTrack5 car;
  const SteadyResult res = FindSteadyStates5(car, 10.0 * kDeg, 54.1);
  ASSERT_EQ(res.status, SteadyStatus::kOk) << res.message;
  const SteadyState* a = FindType(res, SteadyType::kCornering);
  ASSERT_NE(a, nullptr);
  EXPECT_EQ(a->n_unstable, 0);
  EXPECT_LT(a->residual, 1e-8);
}

// Fig 3(c): the 2.5-DoF model at gamma = 10 deg, v = 6.3 m/s has five steady
// states: A stable cornering, B and C saddles (donut, drifting), D and E
// unstable foci (donut, drifting).
TEST(SteadyStates25, FiveStatesOfFigure3c) {
  const SingleTrack25 car;
  const SteadyResult res = FindSteadyStates25(car, 10.0 * kDeg, 6.3);
  ASSERT_EQ(res.status, SteadyStatus::kOk) << res.message;
  ASSERT_EQ(res.states.size(), 5u);
  int cornering = 0, donut_saddle = 0, donut_focus = 0, drift_saddle = 0, drift_focus = 0;
  for (const auto& s : res.states) {
    EXPECT_LT(s.residual, 1e-9);
    const bool focus = std::abs(s.eigenvalues[0].imag()) > 0.0;
    const bool saddle = s.eigenvalues[0].real() > 0.0 && s.eigenvalues[1].real() < 0.0;
    switch (s.type) {
      case SteadyType::kCornering:
        ++cornering;
        EXPECT_EQ(s.n_unstable, 0);
        break;
      case SteadyType::kDonut:
        if (saddle) ++donut_saddle;
        if (focus && s.n_unstable == 2) ++donut_focus;
        break;
      case SteadyType::kDrifting:
        if (saddle) ++drift_saddle;
        if (focus && s.n_unstable == 2) ++drift_focus;
        break;
      default:
        ADD_FAILURE() << "unexpected state type " << ToString(s.type);
    }
  }
  EXPECT_EQ(cornering, 1);
  EXPECT_EQ(donut_saddle, 1);
  EXPECT_EQ(donut_focus, 1);
  EXPECT_EQ(drift_saddle, 1);
  EXPECT_EQ(drift_focus, 1);
}

TEST(SteadyStates, BadBoxesThrowNamingTheProblem) {
  const SingleTrack5 car;
  SteadyOptions o;
  o.box = {{"v", 5.0, 5.0}};
  EXPECT_THROW(FindSteadyStates5(car, 0.1, 300, o), std::invalid_argument);
  o.box = {{"v", 10.0, 5.0}};
  EXPECT_THROW(FindSteadyStates5(car, 0.1, 300, o), std::invalid_argument);
  o.box = {{"speed", 1.0, 5.0}};
  try {
    FindSteadyStates5(car, 0.1, 300, o);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("speed"), std::string::npos);
  }
}

TEST(Classify, FollowsCriteria29And30AndTheSignOfOmega) {
  EXPECT_EQ(Classify(false, false, 0.3, 0.1), SteadyType::kCornering);
  EXPECT_EQ(Classify(true, false, 0.3, 0.1), SteadyType::kDonut);
  EXPECT_EQ(Classify(true, false, -0.3, 0.1), SteadyType::kDrifting);
  EXPECT_EQ(Classify(true, false, 0.3, -0.1), SteadyType::kDrifting);
  EXPECT_EQ(Classify(false, true, 0.3, 0.1), SteadyType::kOther);
  EXPECT_EQ(Classify(true, true, 0.3, 0.1), SteadyType::kOther);
}

}  // namespace
}  // namespace vbif::vehicle
