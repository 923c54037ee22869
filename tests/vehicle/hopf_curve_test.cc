// The Hopf curve of the 5-DoF car in (Md, gamma): it joins the one-parameter
// Hopf points of the Md-branches at fixed gamma (Fig 8 studies) and changes
// criticality (a generalized Hopf point) between gamma = 10 and 15 deg, where
// Section 4.3 has l1 < 0 at 10 deg and l1 > 0 at 15 deg.
#include "vbif/continuation/hopf_curve.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <optional>

#include "vbif/continuation/hopf.h"
#include "vbif/vehicle/branches.h"

namespace vbif::vehicle {
namespace {

constexpr double kDeg = M_PI / 180.0;

// The (single) Hopf special point of the Md-study at gamma.
std::optional<SpecialPoint> HopfOfStudy(const SingleTrack5& car, double gamma) {
  const BranchStudyResult r = ContinueSteadyStates5(car, gamma, DefaultStudy5());
  for (const auto& run : r.seeded.runs)
    for (const auto& sp : run.result.branch.special_points)
      if (sp.type == PointType::kHopf && sp.status == SpecialPointStatus::kConverged) return sp;
  return std::nullopt;
}

TEST(HopfCurve5, JoinsOneParameterHopfPointsAndHasGeneralizedHopf) {
  const SingleTrack5 car;
  const VectorField vf = MakeVectorField(car);
  const auto sp10 = HopfOfStudy(car, 10.0 * kDeg);
  ASSERT_TRUE(sp10.has_value());
  const HopfResult h = LocateHopf(vf, sp10->point.x, sp10->point.params, 1);
  ASSERT_EQ(h.status, HopfStatus::kConverged) << h.message;

  HopfCurveOptions o;
  o.pb_min = 3.0 * kDeg;
  o.pb_max = 20.0 * kDeg;
  // Unscaled arclength, dominated by Md [N m] and the wheel speeds [rad/s].
  o.ds = 1.0;
  o.ds_min = 1e-6;
  o.ds_max = 10.0;
  o.max_steps = 2000;
  std::vector<HopfCurvePoint> pts;  // ordered by increasing gamma
  std::vector<HopfCurveSpecialPoint> gh;
  for (int dir : {-1, 1}) {
    o.direction = dir;
    const HopfCurveResult r = ContinueHopfCurve(vf, h, /*param_a=*/1, /*param_b=*/0, o);
    ASSERT_EQ(r.status, HopfCurveStatus::kBoundReached) << "direction " << dir << ": " << r.message;
    std::printf("[ car ] direction %+d: %zu points, gamma %.3f..%.3f deg\n", dir, r.points.size(),
                r.points.front().pb / kDeg, r.points.back().pb / kDeg);
    if (dir < 0) {
      pts.assign(r.points.rbegin(), r.points.rend());
    } else {
      pts.insert(pts.end(), r.points.begin() + 1, r.points.end());
    }
    for (const auto& sp : r.special_points)
      if (sp.type == HopfCurveSpecialType::kGeneralizedHopf) gh.push_back(sp);
  }
  for (size_t k = 1; k < pts.size(); ++k) ASSERT_GT(pts[k].pb, pts[k - 1].pb);  // gamma monotone

  for (double g_deg : {5.0, 15.0}) {
    const double g = g_deg * kDeg;
    const auto sp = HopfOfStudy(car, g);
    ASSERT_TRUE(sp.has_value()) << g_deg;
    size_t k = 1;
    while (k < pts.size() && pts[k].pb < g) ++k;
    ASSERT_LT(k, pts.size());
    const double w = (g - pts[k - 1].pb) / (pts[k].pb - pts[k - 1].pb);
    const Eigen::VectorXd x = (1 - w) * pts[k - 1].x + w * pts[k].x;
    const double md_interp = (1 - w) * pts[k - 1].pa + w * pts[k].pa;
    // Re-solve on the curve at exactly this gamma from the interpolation.
    const HopfResult hg = LocateHopf(vf, x, Eigen::Vector2d(g, md_interp), 1);
    ASSERT_EQ(hg.status, HopfStatus::kConverged) << hg.message;
    const double md_study = sp->point.params[1];
    std::printf("[ car ] gamma = %g deg: Md study %.10f, curve (re-solved) %.10f, interpolated %.6f\n",
                g_deg, md_study, hg.param_value, md_interp);
    // Both are LocateHopf solutions of the same regular system (residual
    // 1e-11 scaled, Md ~ 500 N m): equal to ~1e-10 relative; 1e-8 relative.
    EXPECT_NEAR(hg.param_value, md_study, 1e-8 * std::abs(md_study));
    // The linear interpolation between curve points (steps <= ds_max = 10 in
    // arclength) is close to the curve: within 1 N m.
    EXPECT_NEAR(md_interp, md_study, 1.0);
  }

  ASSERT_EQ(gh.size(), 1u);
  const HopfCurveSpecialPoint& p = gh.front();
  EXPECT_TRUE(p.converged) << p.message;
  EXPECT_GT(p.point.pb, 10.0 * kDeg);
  EXPECT_LT(p.point.pb, 15.0 * kDeg);
  std::printf("[ car ] GH at gamma = %.8f deg, Md = %.6f N m, l1 = %.2e (%s)\n", p.point.pb / kDeg,
              p.point.pa, p.point.l1, p.message.c_str());
  // l1 < 0 below the GH point and > 0 above it along the curve.
  for (const auto& q : pts) {
    if (!q.l1_ok) continue;
    if (q.pb < p.point.pb - 1e-3) {
      EXPECT_LT(q.l1, 0.0) << q.pb / kDeg;
    } else if (q.pb > p.point.pb + 1e-3) {
      EXPECT_GT(q.l1, 0.0) << q.pb / kDeg;
    }
  }
  // Independent check: the one-parameter Hopf point at the GH gamma has
  // l1 ~ 0 by FirstLyapunovCoefficient's plain differences.
  const HopfResult hgh = LocateHopf(vf, p.point.x, p.point.params, 1);
  ASSERT_EQ(hgh.status, HopfStatus::kConverged) << hgh.message;
  EXPECT_NEAR(hgh.param_value, p.point.pa, 1e-8 * std::abs(p.point.pa));
  const LyapunovResult lgh = FirstLyapunovCoefficient(vf, hgh);
  const LyapunovResult l10 = FirstLyapunovCoefficient(vf, h);
  ASSERT_EQ(lgh.status, LyapunovStatus::kOk) << lgh.message;
  ASSERT_EQ(l10.status, LyapunovStatus::kOk) << l10.message;
  std::printf("[ car ] plain l1 at the GH point %.3e (error estimate %.1e), at 10 deg %.3e\n",
              lgh.l1, lgh.l1_error_estimate, l10.l1);
  // The plain differences are accurate to ~eps^(1/2) ~ 1.5e-8 relative to
  // the O(|l1(10 deg)|) terms; 1e-5 |l1(10 deg)| ~ 4e-8 corresponds to a
  // shift of the GH point by ~3e-6 deg (l1 changes by 4e-3 over 0.34 deg).
  EXPECT_LT(std::abs(lgh.l1), 1e-5 * std::abs(l10.l1));
}

}  // namespace
}  // namespace vbif::vehicle
