// The fold curves of the 5-DoF car in (Md, gamma). At gamma = 10 deg the
// Md-study has two folds (LP at Md = 533.62 and 519.37 N m). Followed for
// gamma in [3, 20] deg they stay apart (12.5 N m at 3 deg, 25.5 N m at
// 20 deg): no cusp and no Bogdanov-Takens point there. Beyond 20 deg the
// upper fold has a BT point near gamma = 26.95 deg, Md = 622.75 N m, where
// the Hopf curve of the cornering/donut state (Fig 9(a)) ends. Below
// ~5.27 deg the drifting branch has a third fold, close to its vertical
// asymptote (the branch escapes to infinity, no drag); its fold curve escapes
// to infinity (v -> infinity) where it meets that asymptote.
#include "vbif/continuation/fold_curve.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include "vbif/continuation/hopf.h"
#include "vbif/continuation/hopf_curve.h"
#include "vbif/core/eigen_instances.h"
#include "vbif/vehicle/branches.h"

namespace vbif::vehicle {
namespace {

constexpr double kDeg = M_PI / 180.0;

// The converged LP points of the Md-study at gamma, by increasing Md.
std::vector<SpecialPoint> FoldsOfStudy(const SingleTrack5& car, double gamma) {
  const BranchStudyResult r = ContinueSteadyStates5(car, gamma, DefaultStudy5());
  std::vector<SpecialPoint> lps;
  for (const auto& run : r.seeded.runs)
    for (const auto& sp : run.result.branch.special_points)
      if (sp.type == PointType::kFold && sp.status == SpecialPointStatus::kConverged)
        lps.push_back(sp);
  std::sort(lps.begin(), lps.end(),
            [](const SpecialPoint& a, const SpecialPoint& b) { return a.point.param < b.point.param; });
  return lps;
}

FoldCurveOptions CarOptions(double gamma_lo, double gamma_hi) {
  FoldCurveOptions o;
  o.pb_min = gamma_lo;
  o.pb_max = gamma_hi;
  // Unscaled arclength, dominated by Md [N m] and the wheel speeds [rad/s].
  o.ds = 1.0;
  o.ds_min = 1e-6;
  o.ds_max = 2.0;
  o.max_steps = 2000;
  o.escape_limit = DefaultStudy5().escape_limit;  // |x|_inf > 2000: escaped
  return o;
}

// Both halves of the fold curve through `lp`, ordered by increasing gamma.
std::vector<FoldCurvePoint> FoldCurve(const VectorField& vf, const SpecialPoint& lp,
                                      FoldCurveOptions o, std::vector<FoldCurveSpecialPoint>* sps) {
  std::vector<FoldCurvePoint> pts;
  for (int dir : {-1, 1}) {
    o.direction = dir;
    const FoldCurveResult r =
        ContinueFoldCurve(vf, lp.point.x, lp.point.params, SingleTrack5::kMd, SingleTrack5::kGamma, o);
    EXPECT_EQ(r.status, FoldCurveStatus::kBoundReached) << "direction " << dir << ": " << r.message;
    if (r.points.empty()) continue;
    if (dir < 0) {
      pts.assign(r.points.rbegin(), r.points.rend());
    } else {
      pts.insert(pts.end(), r.points.begin() + 1, r.points.end());
    }
    for (const auto& sp : r.special_points)
      if (sp.type != FoldCurveSpecialType::kEndPoint) sps->push_back(sp);
  }
  return pts;
}

// The fold on the curve at exactly gamma: interpolated between the curve
// points around it, then polished (ContinueFoldCurve polishes its start in
// (x, Md) at fixed gamma).
FoldCurvePoint FoldAt(const VectorField& vf, const std::vector<FoldCurvePoint>& pts, double gamma) {
  size_t k = 1;
  while (k < pts.size() && pts[k].pb < gamma) ++k;
  EXPECT_LT(k, pts.size());
  k = std::min(k, pts.size() - 1);
  const double w = (gamma - pts[k - 1].pb) / (pts[k].pb - pts[k - 1].pb);
  Eigen::VectorXd p = pts[k].params;
  p[SingleTrack5::kGamma] = gamma;
  p[SingleTrack5::kMd] = (1 - w) * pts[k - 1].pa + w * pts[k].pa;
  FoldCurveOptions one = CarOptions(3.0 * kDeg, 20.0 * kDeg);
  one.max_steps = 1;
  const FoldCurveResult r = ContinueFoldCurve(vf, (1 - w) * pts[k - 1].x + w * pts[k].x, p,
                                              SingleTrack5::kMd, SingleTrack5::kGamma, one);
  EXPECT_NE(r.status, FoldCurveStatus::kStartFailed) << r.message;
  return r.points.empty() ? FoldCurvePoint{} : r.points.front();
}

TEST(FoldCurve5, TwoFoldsJoinTheOneParameterLpsWithoutCodim2PointsIn3To20Deg) {
  const SingleTrack5 car;
  const VectorField vf = MakeVectorField(car);
  const std::vector<SpecialPoint> lp10 = FoldsOfStudy(car, 10.0 * kDeg);
  ASSERT_EQ(lp10.size(), 2u);
  // vbif continue at 10 deg: LP at 519.366525 and 533.622937 N m.
  EXPECT_NEAR(lp10[0].point.param, 519.366525, 1e-6);
  EXPECT_NEAR(lp10[1].point.param, 533.622937, 1e-6);

  std::vector<std::vector<FoldCurvePoint>> curves;
  for (const SpecialPoint& lp : lp10) {
    std::vector<FoldCurveSpecialPoint> sps;
    curves.push_back(FoldCurve(vf, lp, CarOptions(3.0 * kDeg, 20.0 * kDeg), &sps));
    // No cusp and no BT on either fold in [3, 20] deg.
    for (const auto& sp : sps) ADD_FAILURE() << ToString(sp.type) << ": " << sp.message;
    const auto& pts = curves.back();
    ASSERT_GE(pts.size(), 3u);
    EXPECT_EQ(pts.front().pb, 3.0 * kDeg);
    EXPECT_EQ(pts.back().pb, 20.0 * kDeg);
    for (size_t k = 1; k < pts.size(); ++k) ASSERT_GT(pts[k].pb, pts[k - 1].pb);  // gamma monotone
    // Away from BT (|w^T v| >= 0.05) and from a cusp (a keeps its sign).
    for (const auto& p : pts) {
      EXPECT_GT(std::abs(p.bt_test), 0.05) << p.pb / kDeg;
      EXPECT_EQ(p.cusp_test > 0, pts.front().cusp_test > 0) << p.pb / kDeg;
    }
    std::printf("[ car ] fold from LP %.6f N m: %zu points, Md %.3f (3 deg) .. %.3f (20 deg)\n",
                lp.point.param, pts.size(), pts.front().pa, pts.back().pa);
  }

  for (double g_deg : {5.0, 10.0, 15.0}) {
    const double g = g_deg * kDeg;
    std::vector<SpecialPoint> lps = FoldsOfStudy(car, g);
    // At 5 deg the drifting fold lies between the two (FoldCurve5.DriftingFold...).
    if (g_deg == 5.0 && lps.size() == 3u) lps.erase(lps.begin() + 1);
    // Independent check that the folds do not merge (no cusp) in the range:
    // the one-parameter study has both, distinct, at every gamma.
    ASSERT_EQ(lps.size(), 2u) << g_deg;
    EXPECT_GT(lps[1].point.param - lps[0].point.param, 10.0) << g_deg;
    for (size_t i = 0; i < 2; ++i) {
      const FoldCurvePoint f = FoldAt(vf, curves[i], g);
      const double md = lps[i].point.param;
      std::printf("[ car ] gamma = %g deg: LP of the study %.10f N m, on the fold curve %.10f N m\n",
                  g_deg, md, f.pa);
      // Both solve regular fold conditions (the study's LP by its location
      // to 1e-12 in the arclength, the curve point by Newton to 1e-12) at
      // Md ~ 500 N m: equal to ~1e-10 relative; 1e-8 relative as asked.
      EXPECT_NEAR(f.pa, md, 1e-8 * std::abs(md)) << g_deg;
      EXPECT_LT((f.x - lps[i].point.x).norm(), 1e-8 * lps[i].point.x.norm()) << g_deg;
    }
  }
}

TEST(FoldCurve5, UpperFoldHasBogdanovTakensWhereTheHopfCurveEnds) {
  const SingleTrack5 car;
  const VectorField vf = MakeVectorField(car);
  const std::vector<SpecialPoint> lp10 = FoldsOfStudy(car, 10.0 * kDeg);
  ASSERT_EQ(lp10.size(), 2u);
  FoldCurveOptions o = CarOptions(10.0 * kDeg, 30.0 * kDeg);
  o.direction = 1;
  const FoldCurveResult r = ContinueFoldCurve(vf, lp10[1].point.x, lp10[1].point.params,
                                              SingleTrack5::kMd, SingleTrack5::kGamma, o);
  ASSERT_EQ(r.status, FoldCurveStatus::kBoundReached) << r.message;
  std::vector<FoldCurveSpecialPoint> bts;
  for (const auto& sp : r.special_points) {
    EXPECT_NE(sp.type, FoldCurveSpecialType::kCusp) << sp.message;
    if (sp.type == FoldCurveSpecialType::kBogdanovTakens) bts.push_back(sp);
  }
  ASSERT_EQ(bts.size(), 1u);
  const FoldCurveSpecialPoint& bt = bts.front();
  EXPECT_TRUE(bt.converged) << bt.message;
  ASSERT_EQ(bt.bt.status, BogdanovTakensStatus::kConverged) << bt.bt.message;
  std::printf("[ car ] BT on the fold curve: gamma = %.10f deg, Md = %.8f N m (polished %.10f deg, "
              "%.8f N m), a = %.4g, b = %.4g\n",
              bt.point.pb / kDeg, bt.point.pa, bt.bt.pb / kDeg, bt.bt.pa, bt.bt.a, bt.bt.b);
  EXPECT_GT(bt.point.pb, 26.0 * kDeg);
  EXPECT_LT(bt.point.pb, 28.0 * kDeg);
  // The regula falsi point on w^T v = 0 and the Newton solution of the BT
  // system agree: two methods on regular conditions, 1e-8 relative.
  EXPECT_NEAR(bt.bt.pa, bt.point.pa, 1e-8 * bt.point.pa);
  EXPECT_NEAR(bt.bt.pb, bt.point.pb, 1e-8 * bt.point.pb);

  // Independent check 1: J_x has a double zero eigenvalue there (the other
  // three well away from it).
  Eigen::MatrixXd j;
  ASSERT_EQ(vf.Jacobian(bt.point.x, bt.point.params, nullptr, &j), EvalStatus::kOk);
  Eigen::EigenSolver<Eigen::MatrixXd> es(j, false);
  std::vector<double> mags;
  for (int i = 0; i < 5; ++i) mags.push_back(std::abs(es.eigenvalues()[i]));
  std::sort(mags.begin(), mags.end());
  const double norm = j.cwiseAbs().rowwise().sum().maxCoeff();
  std::printf("[ car ] |lambda| at BT: %.2e %.2e %.3g %.3g %.3g (||J|| = %.3g)\n", mags[0], mags[1],
              mags[2], mags[3], mags[4], norm);
  // A double zero with a Jordan block splits by ~sqrt(eps ||J||^2 cond) when
  // the point is off by delta: |lambda| ~ sqrt(delta); 1e-4 relative.
  EXPECT_LT(mags[1], 1e-4 * norm);
  EXPECT_GT(mags[2], 1e3 * mags[1]);

  // Independent check 2: the Hopf curve from the 10 deg study's Hopf point,
  // continued upward in gamma, ends at the same BT point (omega -> 0), found
  // from the Hopf side.
  const BranchStudyResult st = ContinueSteadyStates5(car, 10.0 * kDeg, DefaultStudy5());
  const SpecialPoint* hb = nullptr;
  for (const auto& run : st.seeded.runs)
    for (const auto& sp : run.result.branch.special_points)
      if (sp.type == PointType::kHopf && sp.status == SpecialPointStatus::kConverged && !hb) hb = &sp;
  ASSERT_NE(hb, nullptr);
  const HopfResult h = LocateHopf(vf, hb->point.x, hb->point.params, SingleTrack5::kMd);
  ASSERT_EQ(h.status, HopfStatus::kConverged) << h.message;
  HopfCurveOptions ho;
  ho.pb_min = 3.0 * kDeg;
  ho.pb_max = 40.0 * kDeg;
  ho.ds = 1.0;
  ho.ds_min = 1e-6;
  ho.ds_max = 10.0;
  ho.max_steps = 2000;
  ho.direction = 1;
  const HopfCurveResult hr = ContinueHopfCurve(vf, h, SingleTrack5::kMd, SingleTrack5::kGamma, ho);
  ASSERT_EQ(hr.status, HopfCurveStatus::kBogdanovTakens) << hr.message;
  const HopfCurveSpecialPoint* hbt = nullptr;
  for (const auto& sp : hr.special_points)
    if (sp.type == HopfCurveSpecialType::kBogdanovTakens) hbt = &sp;
  ASSERT_NE(hbt, nullptr);
  std::printf("[ car ] Hopf curve ends at gamma = %.10f deg, Md = %.8f N m (%s)\n",
              hbt->point.pb / kDeg, hbt->point.pa, hbt->message.c_str());
  // Every Hopf point before it has omega > 0.
  for (const auto& p : hr.points) EXPECT_GT(p.omega, 0.0);
  // Same point from the fold side (regula falsi on w^T v) and from the Hopf
  // side (Newton from the last Hopf point): 1e-8 relative.
  EXPECT_NEAR(hbt->point.pa, bt.point.pa, 1e-8 * bt.point.pa);
  EXPECT_NEAR(hbt->point.pb, bt.point.pb, 1e-8 * bt.point.pb);
}

TEST(FoldCurve5, DriftingFoldEscapesToInfinityAtItsAsymptote) {
  const SingleTrack5 car;
  const VectorField vf = MakeVectorField(car);
  // At 3 deg: LPs at 514.34, 516.84 (drifting branch) and 526.82 N m.
  const std::vector<SpecialPoint> lp3 = FoldsOfStudy(car, 3.0 * kDeg);
  ASSERT_EQ(lp3.size(), 3u);
  FoldCurveOptions o = CarOptions(3.0 * kDeg, 20.0 * kDeg);
  o.direction = 1;
  o.max_steps = 4000;
  const FoldCurveResult r = ContinueFoldCurve(vf, lp3[1].point.x, lp3[1].point.params,
                                              SingleTrack5::kMd, SingleTrack5::kGamma, o);
  ASSERT_EQ(r.status, FoldCurveStatus::kEscaped) << r.message;
  EXPECT_EQ(r.special_points.back().type, FoldCurveSpecialType::kSingular);
  for (const auto& sp : r.special_points) {
    EXPECT_NE(sp.type, FoldCurveSpecialType::kCusp) << sp.message;
    EXPECT_NE(sp.type, FoldCurveSpecialType::kBogdanovTakens) << sp.message;
  }
  const double g_inf = r.asymptote_pb, md_inf = r.asymptote_pa;
  std::printf("[ car ] drifting fold: %zu points, escapes near gamma = %.6f deg, Md = %.6f N m\n",
              r.points.size(), g_inf / kDeg, md_inf);
  EXPECT_GT(g_inf, 5.0 * kDeg);
  EXPECT_LT(g_inf, 5.5 * kDeg);

  // It passes through the drifting branch's LP of the 5 deg study.
  std::vector<FoldCurvePoint> pts = r.points;
  const std::vector<SpecialPoint> lp5 = FoldsOfStudy(car, 5.0 * kDeg);
  ASSERT_EQ(lp5.size(), 3u);
  const FoldCurvePoint f5 = FoldAt(vf, pts, 5.0 * kDeg);
  EXPECT_NEAR(f5.pa, lp5[1].point.param, 1e-8 * lp5[1].point.param);

  // Independent checks of the escape: the Md-study at gamma_inf has no LP on
  // the drifting branch, only its asymptote (SING), at the same Md (both are
  // extrapolations in 1/|x| from |x| ~ 2000: agree to ~1e-4 N m; 0.01 N m);
  // 0.05 deg below gamma_inf the drifting LP is still there, just below the
  // asymptote.
  const BranchStudyResult at = ContinueSteadyStates5(car, g_inf, DefaultStudy5());
  int lps_at = 0;
  double sing = 0.0;
  for (const auto& run : at.seeded.runs)
    for (const auto& sp : run.result.branch.special_points) {
      lps_at += sp.type == PointType::kFold;
      if (sp.type == PointType::kSingular) sing = sp.values.at("asymptote");
    }
  EXPECT_EQ(lps_at, 2);
  std::printf("[ car ] study at gamma_inf: SING asymptote Md = %.6f N m\n", sing);
  EXPECT_NEAR(sing, md_inf, 1e-2);
  const std::vector<SpecialPoint> below = FoldsOfStudy(car, g_inf - 0.05 * kDeg);
  EXPECT_EQ(below.size(), 3u);
}

}  // namespace
}  // namespace vbif::vehicle
