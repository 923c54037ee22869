// Hopf curves in two parameters and generalized Hopf (Bautin) points.
//
// Reference problems:
//  - Bautin normal form z' = (b1 + i) z + b2 z |z|^2 - z |z|^4 in Cartesian
//    coordinates (x = Re z, y = Im z). The origin is an equilibrium for all
//    (b1, b2) with eigenvalues b1 +- i, so the Hopf curve is b1 = 0, omega = 1.
//    With vbif's normalisation (hopf.h: q = (1, -i)/sqrt(2), z_cm = z/sqrt(2))
//    the planar form w' = i w + (a + i c) w |w|^2 has l1 = 2 a / omega, hence
//    l1 = 2 b2 here, and the GH point is (b1, b2) = (0, 0).
//  - Brusselator x' = a - (b + 1) x + x^2 y, y' = b x - x^2 y: Hopf at
//    b = 1 + a^2 with omega = a and l1 = -(a^2 + 2) / (2 a (1 + 2 a^2))
//    (derived in hopf_test.cc), a curve on which the Hopf value moves.
//  - Bogdanov-Takens normal form x1' = x2, x2' = b1 + b2 x1 + x1^2 + s x1 x2
//    (s = -1, +1). Equilibria x2 = 0, x1^2 + b2 x1 + b1 = 0 with J = [[0, 1],
//    [b2 + 2 x1, s x1]]: Hopf where trace s x1 = 0 (so b1 = 0) and
//    det = -b2 > 0, i.e. the curve b1 = 0, b2 < 0 with omega^2 = -b2, ending
//    at the BT point (0, 0); for b2 > 0 the same x1 = 0 is a neutral saddle
//    (eigenvalues +-sqrt(b2)). BT normal-form coefficients (fold_curve.h's
//    normalisation, derived in fold_curve_test.cc): a = 1, b = s.
#include "vbif/continuation/hopf_curve.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <vector>

#include "vbif/continuation/hopf.h"
#include "vbif/core/model.h"
#include "vbif/core/vector_field.h"
#include "reference_models.h"

namespace vbif {
namespace {

using reference::Brusselator;

struct Bautin {
  static constexpr int kDim = 2, kNumParams = 2, kNumSwitching = 0;
  std::vector<VariableInfo> States() const { return {{"x", "1", ""}, {"y", "1", ""}}; }
  std::vector<VariableInfo> Params() const { return {{"beta1", "1", ""}, {"beta2", "1", ""}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, 2>& x, const Vec<T, 2>& p, Vec<T, 2>* dx) const {
    const T r2 = x[0] * x[0] + x[1] * x[1];
    const T g = p[0] + p[1] * r2 - r2 * r2;  // real part of the radial factor
    (*dx)[0] = g * x[0] - x[1];
    (*dx)[1] = x[0] + g * x[1];
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, 2>&, const Vec<T, 2>&, Vec<T, 0>*) const {}
};


struct BogdanovTakensNormalForm {
  static constexpr int kDim = 2, kNumParams = 2, kNumSwitching = 0;
  double s = -1.0;
  std::vector<VariableInfo> States() const { return {{"x1", "1", ""}, {"x2", "1", ""}}; }
  std::vector<VariableInfo> Params() const { return {{"b1", "1", ""}, {"b2", "1", ""}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, 2>& x, const Vec<T, 2>& p, Vec<T, 2>* dx) const {
    (*dx)[0] = x[1];
    (*dx)[1] = p[0] + p[1] * x[0] + x[0] * x[0] + s * x[0] * x[1];
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, 2>&, const Vec<T, 2>&, Vec<T, 0>*) const {}
};

TEST(HopfCurve, OptionsValidation) {
  HopfCurveOptions o;
  std::string err;
  EXPECT_TRUE(o.IsValid(&err)) << err;
  o.ds = 1.0;  // > ds_max
  EXPECT_FALSE(o.IsValid(&err));
  o = HopfCurveOptions{};
  o.pb_min = 1.0;
  o.pb_max = 0.0;
  EXPECT_FALSE(o.IsValid(&err));
  o = HopfCurveOptions{};
  o.direction = 0;
  EXPECT_FALSE(o.IsValid(&err));
  o = HopfCurveOptions{};
  o.bt_lookahead = 0.0;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_NE(err.find("bt_lookahead"), std::string::npos) << err;
  o = HopfCurveOptions{};
  o.bt_reach_factor = -1.0;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_NE(err.find("bt_reach_factor"), std::string::npos) << err;

  const VectorField vf = MakeVectorField(Bautin{});
  const HopfResult h = LocateHopf(vf, Eigen::Vector2d(0.0, 0.0), Eigen::Vector2d(0.1, -0.5), 0);
  ASSERT_EQ(h.status, HopfStatus::kConverged) << h.message;
  EXPECT_THROW(ContinueHopfCurve(vf, h, 0, 0), std::invalid_argument);
  EXPECT_THROW(ContinueHopfCurve(vf, h, 0, 2), std::invalid_argument);
  HopfResult bad = h;
  bad.status = HopfStatus::kNewtonFailed;
  EXPECT_EQ(ContinueHopfCurve(vf, bad, 0, 1).status, HopfCurveStatus::kStartFailed);
}

TEST(HopfCurve, BautinNormalFormGeneralizedHopfAtOrigin) {
  const VectorField vf = MakeVectorField(Bautin{});
  const HopfResult h = LocateHopf(vf, Eigen::Vector2d(0.0, 0.0), Eigen::Vector2d(0.1, -0.5), 0);
  ASSERT_EQ(h.status, HopfStatus::kConverged) << h.message;
  HopfCurveOptions o;
  o.pb_max = 0.5;
  o.ds = 0.05;
  const HopfCurveResult r = ContinueHopfCurve(vf, h, 0, 1, o);
  ASSERT_EQ(r.status, HopfCurveStatus::kBoundReached) << r.message;
  ASSERT_GE(r.points.size(), 5u);
  // The bound is imposed as an equation of the final corrector: exact.
  EXPECT_EQ(r.points.back().pb, 0.5);
  EXPECT_NEAR(r.points.front().pb, -0.5, 1e-14);
  for (const HopfCurvePoint& p : r.points) {
    // beta1 = Re lambda, and the eigen-rows are linear in it with O(1)
    // coefficients: it is zero to the corrector's residual (1e-12) ~ roundoff.
    EXPECT_LT(std::abs(p.pa), 1e-10) << "at beta2 = " << p.pb;
    EXPECT_LT(p.x.norm(), 1e-12);
    // omega = Im lambda = 1 exactly on the curve, same argument.
    EXPECT_NEAR(p.omega, 1.0, 1e-10);
    ASSERT_TRUE(p.l1_ok);
    // Polynomial field: the differences in l1 are exact up to rounding
    // (~ eps / h_C^2 ~ 1.5e-8 relative to O(1) terms); 1e-7 absolute.
    EXPECT_NEAR(p.l1, 2.0 * p.pb, 1e-7) << "at beta2 = " << p.pb;
  }
  int gh = 0;
  for (const HopfCurveSpecialPoint& sp : r.special_points) {
    if (sp.type != HopfCurveSpecialType::kGeneralizedHopf) continue;
    ++gh;
    EXPECT_TRUE(sp.converged) << sp.message;
    // l1 = 2 beta2 is linear in the arclength (beta2 = s + const on the
    // straight curve), so regula falsi lands on the zero up to the rounding
    // in l1 (absolute ~ eps * |beta2| here, since the cubic term vanishes
    // with beta2): 1e-8 as asked, 1e-10 for beta1 as above.
    EXPECT_NEAR(sp.point.pb, 0.0, 1e-8);
    EXPECT_LT(std::abs(sp.point.pa), 1e-10);
    std::printf("[ bautin ] GH at beta1 = %.3e, beta2 = %.3e, l1 = %.3e, bracket %.1e (%s)\n",
                sp.point.pa, sp.point.pb, sp.point.l1, sp.bracket, sp.message.c_str());
  }
  EXPECT_EQ(gh, 1);
}

double BrusselatorL1(double a) { return -(a * a + 2.0) / (2.0 * a * (1.0 + 2.0 * a * a)); }

TEST(HopfCurve, BrusselatorHopfCurveBEqualsOnePlusASquared) {
  const VectorField vf = MakeVectorField(Brusselator{});
  const double a0 = 1.0, b0 = 2.1;
  const HopfResult h = LocateHopf(vf, Eigen::Vector2d(a0, b0 / a0), Eigen::Vector2d(a0, b0), 1);
  ASSERT_EQ(h.status, HopfStatus::kConverged) << h.message;
  HopfCurveOptions o;
  o.pb_min = 0.9;  // p_b = a, continued from 1 up to 2
  o.pb_max = 2.0;
  const HopfCurveResult r = ContinueHopfCurve(vf, h, /*param_a=*/1, /*param_b=*/0, o);
  ASSERT_EQ(r.status, HopfCurveStatus::kBoundReached) << r.message;
  EXPECT_EQ(r.points.back().pb, 2.0);
  double worst_b = 0.0, worst_w = 0.0;
  for (const HopfCurvePoint& p : r.points) {
    const double a = p.pb, b = p.pa;
    // O(1), well-conditioned system solved to a residual of 1e-12: the
    // curve is exact to ~1e-12; 1e-9 leaves room for conditioning.
    EXPECT_LT(std::abs(b - (1.0 + a * a)), 1e-9) << "at a = " << a;
    EXPECT_LT(std::abs(p.omega - a), 1e-9) << "at a = " << a;
    EXPECT_NEAR(p.x[0], a, 1e-9);
    worst_b = std::max(worst_b, std::abs(b - (1.0 + a * a)));
    worst_w = std::max(worst_w, std::abs(p.omega - a));
    ASSERT_TRUE(p.l1_ok);
    // Cubic field, rounding in the C term ~1.5e-8 relative (hopf_test.cc): 1e-7.
    EXPECT_NEAR(p.l1, BrusselatorL1(a), 1e-7 * std::abs(BrusselatorL1(a)));
  }
  for (const HopfCurveSpecialPoint& sp : r.special_points)
    EXPECT_NE(sp.type, HopfCurveSpecialType::kGeneralizedHopf) << sp.message;  // l1 < 0 throughout
  std::printf("[ brusselator ] %zu points, max |b - 1 - a^2| = %.1e, max |omega - a| = %.1e\n",
              r.points.size(), worst_b, worst_w);
}

// The Hopf curve b1 = 0, b2 < 0 ends at the BT point (0, 0). With
// bt_lookahead tiny the omega^2 extrapolation never triggers, and the BT
// point is found when the corrector crosses omega = 0 or the step collapses.
void CheckBtNormalFormHopfCurve(double lookahead) {
  for (double s : {-1.0, 1.0}) {
    BogdanovTakensNormalForm m;
    m.s = s;
    const VectorField vf = MakeVectorField(m);
    const HopfResult h =
        LocateHopf(vf, Eigen::Vector2d(0.01, 0.0), Eigen::Vector2d(0.0, -0.5), /*b1*/ 0);
    ASSERT_EQ(h.status, HopfStatus::kConverged) << h.message;
    EXPECT_NEAR(h.omega, std::sqrt(0.5), 1e-10);
    HopfCurveOptions o;
    o.pb_min = -1.0;
    o.pb_max = 1.0;  // beyond BT: must not be reached (neutral saddles)
    o.direction = 1;  // b2 increasing towards 0
    o.ds = 0.05;
    o.bt_lookahead = lookahead;
    const HopfCurveResult r = ContinueHopfCurve(vf, h, /*param_a=*/0, /*param_b=*/1, o);
    ASSERT_EQ(r.status, HopfCurveStatus::kBogdanovTakens) << r.message;
    ASSERT_GE(r.points.size(), 3u);
    for (const HopfCurvePoint& p : r.points) {
      // Every reported point is a true Hopf point: b1 = 0, omega^2 = -b2 > 0
      // (the exact condition trace = 0, det = -b2 > 0), to the corrector's
      // residual (1e-12) times O(1) conditioning, which degrades as omega -> 0
      // (the system is singular at BT): 1e-9.
      EXPECT_LT(p.pb, 0.0) << "a point on the neutral-saddle side, b2 = " << p.pb;
      EXPECT_GT(p.omega, 0.0);
      EXPECT_NEAR(p.pa, 0.0, 1e-9) << "b2 = " << p.pb;
      EXPECT_NEAR(p.omega * p.omega, -p.pb, 1e-9) << "b2 = " << p.pb;
    }
    int bts = 0;
    for (const HopfCurveSpecialPoint& sp : r.special_points) {
      if (sp.type != HopfCurveSpecialType::kBogdanovTakens) continue;
      ++bts;
      EXPECT_TRUE(sp.converged);
      // Newton on the regular square BT system (residual 1e-12): the BT point
      // is exact to ~1e-12, not limited by the last Hopf point's distance
      // O(omega^2); 1e-8 (better than the ~1e-6 asked).
      EXPECT_NEAR(sp.point.pa, 0.0, 1e-8) << sp.message;
      EXPECT_NEAR(sp.point.pb, 0.0, 1e-8) << sp.message;
      EXPECT_LT(sp.point.x.norm(), 1e-8);
      EXPECT_EQ(sp.point.omega, 0.0);
      ASSERT_EQ(sp.eigenvalues.size(), 2);
      EXPECT_LT(std::abs(sp.eigenvalues[0]), 1e-6);
      EXPECT_LT(std::abs(sp.eigenvalues[1]), 1e-6);
      ASSERT_TRUE(sp.normal_form_ok);
      EXPECT_NEAR(sp.bt_a, 1.0, 1e-8);
      EXPECT_NEAR(sp.bt_b, s, 1e-8);
      std::printf("[ bt s=%+g lookahead %g ] Hopf curve: %zu points, last omega = %.3e; BT at b1 = %.2e, "
                  "b2 = %.2e (%s)\n",
                  s, lookahead, r.points.size(), r.points.back().omega, sp.point.pa, sp.point.pb,
                  sp.message.c_str());
    }
    EXPECT_EQ(bts, 1);
    EXPECT_EQ(r.special_points.back().type, HopfCurveSpecialType::kEndPoint);
  }
}

TEST(HopfCurve, BogdanovTakensNormalFormCurveEndsAtBt) { CheckBtNormalFormHopfCurve(2.0); }

TEST(HopfCurve, BogdanovTakensFoundWithoutExtrapolation) { CheckBtNormalFormHopfCurve(1e-9); }


}  // namespace
}  // namespace vbif
