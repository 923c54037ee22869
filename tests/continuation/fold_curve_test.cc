// Fold curves in two parameters, with cusp (CP) and Bogdanov-Takens (BT)
// points (BT at the end of Hopf curves: hopf_curve_test.cc).
//
// Reference problems:
//  - Cusp normal form x0' = b1 + b2 x0 - x0^3, driving a stable linear chain
//    x1' = x0 - 2 x1, x2' = x1 - 3 x2 (eigenvalues -2, -3 never meet the
//    fold's 0: no BT). Folds where b2 = 3 x0^2 and b1 = -2 x0^3, i.e.
//    27 b1^2 = 4 b2^3; the fold coefficient a = (1/2) w^T B(v, v) is
//    proportional to -6 x0, so the cusp is x0 = 0, (b1, b2) = (0, 0). Also
//    under an orthogonal change of coordinates y = Q x (y' = Q f(Q^T y)).
//  - Bogdanov-Takens normal form x1' = x2, x2' = b1 + b2 x1 + x1^2 + s x1 x2
//    (s = -1, +1). Equilibria x2 = 0, x1^2 + b2 x1 + b1 = 0; J = [[0, 1],
//    [b2 + 2 x1, s x1]], trace s x1, det -(b2 + 2 x1). Folds: double root,
//    b1 = b2^2 / 4 at x1 = -b2 / 2, eigenvalues 0 and -s b2 / 2, so BT at
//    (0, 0). Hopf: trace 0 (x1 = 0, hence b1 = 0) with det = -b2 > 0, i.e.
//    b1 = 0, b2 < 0, omega^2 = -b2; for b2 > 0 the same x1 = 0 is a neutral
//    saddle (eigenvalues +-sqrt(b2)). At the BT point A = [[0, 1], [0, 0]],
//    B(u, v) = (0, 2 u1 v1 + s (u1 v2 + u2 v1)); with q0 = (1, 0),
//    q1 = (0, 1), p1 = (0, 1), p0 = (1, 0) (the header's normalisation):
//    a = p1^T B(q0, q0) / 2 = 1, b = p0^T B(q0, q0) + p1^T B(q0, q1) = s.
#include "vbif/continuation/fold_curve.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <vector>

#include "vbif/continuation/hopf.h"
#include "vbif/core/model.h"
#include "vbif/core/vector_field.h"

namespace vbif {
namespace {

// The cusp normal form with a linear chain, optionally in rotated coordinates.
struct CuspChain {
  static constexpr int kDim = 3, kNumParams = 2, kNumSwitching = 0;
  Eigen::Matrix3d q = Eigen::Matrix3d::Identity();  // y = Q x
  std::vector<VariableInfo> States() const {
    return {{"y0", "1", ""}, {"y1", "1", ""}, {"y2", "1", ""}};
  }
  std::vector<VariableInfo> Params() const { return {{"b1", "1", ""}, {"b2", "1", ""}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, 3>& y, const Vec<T, 2>& p, Vec<T, 3>* dy) const {
    Vec<T, 3> x;
    for (int i = 0; i < 3; ++i) x[i] = q(0, i) * y[0] + q(1, i) * y[1] + q(2, i) * y[2];
    Vec<T, 3> f;
    f[0] = p[0] + p[1] * x[0] - x[0] * x[0] * x[0];
    f[1] = x[0] - 2.0 * x[1];
    f[2] = x[1] - 3.0 * x[2];
    for (int i = 0; i < 3; ++i) (*dy)[i] = q(i, 0) * f[0] + q(i, 1) * f[1] + q(i, 2) * f[2];
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, 3>&, const Vec<T, 2>&, Vec<T, 0>*) const {}
};

struct BtNormalForm {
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

Eigen::Matrix3d Rotation() {
  return (Eigen::AngleAxisd(0.7, Eigen::Vector3d(1.0, 2.0, 3.0).normalized()) *
          Eigen::AngleAxisd(-1.1, Eigen::Vector3d(0.0, 1.0, -1.0).normalized()))
      .toRotationMatrix();
}

TEST(FoldCurve, OptionsValidation) {
  FoldCurveOptions o;
  std::string err;
  EXPECT_TRUE(o.IsValid(&err)) << err;
  o.ds = 1.0;  // > ds_max
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_NE(err.find("ds"), std::string::npos) << err;
  o = FoldCurveOptions{};
  o.pb_min = 1.0;
  o.pb_max = 0.0;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_NE(err.find("pb_min"), std::string::npos) << err;
  o = FoldCurveOptions{};
  o.direction = 0;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_NE(err.find("direction"), std::string::npos) << err;
  o = FoldCurveOptions{};
  o.bracket_tol = 0.0;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_NE(err.find("bracket_tol"), std::string::npos) << err;
  o = FoldCurveOptions{};
  o.max_angle = -1.0;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_NE(err.find("max_angle"), std::string::npos) << err;
  BogdanovTakensOptions bo;
  EXPECT_TRUE(bo.IsValid(&err)) << err;
  bo.zero_tol = 2.0;
  EXPECT_FALSE(bo.IsValid(&err));
  EXPECT_NE(err.find("zero_tol"), std::string::npos) << err;

  const VectorField vf = MakeVectorField(CuspChain{});
  const Eigen::Vector3d x0(0.5, 0.25, 0.25 / 3.0);
  const Eigen::Vector2d p0(-0.25, 0.75);
  const auto expect_throw_naming = [](const auto& call, const std::string& name) {
    try {
      call();
      ADD_FAILURE() << "no throw, expected one naming " << name;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    }
  };
  expect_throw_naming([&] { ContinueFoldCurve(vf, x0, p0, 0, 0); }, "param_a");
  expect_throw_naming([&] { ContinueFoldCurve(vf, x0, p0, 0, 2); }, "param_b");
  expect_throw_naming([&] { ContinueFoldCurve(vf, Eigen::Vector2d(0, 0), p0, 0, 1); }, "x0");
  expect_throw_naming(
      [&] { ContinueFoldCurve(vf, x0, Eigen::Vector2d(NAN, 0.0), 0, 1); }, "params0");
  FoldCurveOptions bad;
  bad.max_steps = 0;
  expect_throw_naming([&] { ContinueFoldCurve(vf, x0, p0, 0, 1, bad); }, "max_steps");
  expect_throw_naming([&] { LocateBogdanovTakens(vf, x0, p0, 1, 1); }, "param_a");
  BogdanovTakensOptions bbad;
  bbad.newton.max_iterations = 0;
  expect_throw_naming([&] { LocateBogdanovTakens(vf, x0, p0, 0, 1, bbad); }, "newton");
}

// x0 of the cusp model at a point (undoing the rotation).
double CuspX0(const FoldCurvePoint& p, const Eigen::Matrix3d& q) {
  return (q.transpose() * p.x)[0];
}

void CheckCuspCurve(const Eigen::Matrix3d& q, const char* label) {
  CuspChain m;
  m.q = q;
  const VectorField vf = MakeVectorField(m);
  // A rough start near the fold at b2 = 0.75 (x0 = 0.5, b1 = -0.25), as an LP
  // of a b1-branch would give it; polished onto the fold system.
  const Eigen::Vector3d xs(0.5 + 1e-3, 0.25, 0.25 / 3.0);
  const Eigen::Vector2d ps(-0.25 + 1e-3, 0.75);
  FoldCurveOptions o;
  o.pb_max = 0.75;
  o.pb_min = -1.0;
  o.ds = 0.05;
  o.direction = -1;  // b2 decreasing: through the cusp to the other fold
  const FoldCurveResult r = ContinueFoldCurve(vf, q * xs, ps, /*param_a=*/0, /*param_b=*/1, o);
  ASSERT_EQ(r.status, FoldCurveStatus::kBoundReached) << r.message;
  ASSERT_GE(r.points.size(), 10u);
  // The start was polished in (x, b1) at fixed b2; the end lies on b2 = 0.75
  // again, on the other fold (x0 = -0.5, b1 = +0.25).
  EXPECT_EQ(r.points.front().pb, 0.75);
  EXPECT_NEAR(r.points.front().pa, -0.25, 1e-12);
  EXPECT_EQ(r.points.back().pb, 0.75);
  EXPECT_NEAR(r.points.back().pa, 0.25, 1e-12);
  double worst = 0.0;
  for (const FoldCurvePoint& p : r.points) {
    const double b1 = p.pa, b2 = p.pb, x0 = CuspX0(p, q);
    // O(1) polynomial system solved to a residual of 1e-12: 27 b1^2 - 4 b2^3
    // (terms <= 1.7 here) is zero to ~1e-12; 1e-10 as asked.
    EXPECT_LT(std::abs(27.0 * b1 * b1 - 4.0 * b2 * b2 * b2), 1e-10) << label << " b2 = " << b2;
    EXPECT_NEAR(b2, 3.0 * x0 * x0, 1e-10) << label;
    EXPECT_NEAR(b1, -2.0 * x0 * x0 * x0, 1e-10) << label;
    worst = std::max(worst, std::abs(27.0 * b1 * b1 - 4.0 * b2 * b2 * b2));
    // Eigenvalues 0, -2, -3: w^T v stays away from 0 (no BT); never unstable.
    EXPECT_GT(std::abs(p.bt_test), 0.1) << label;
    EXPECT_EQ(p.n_unstable, 0) << label;
  }
  int cusps = 0;
  for (const FoldCurveSpecialPoint& sp : r.special_points) {
    EXPECT_NE(sp.type, FoldCurveSpecialType::kBogdanovTakens) << sp.message;
    if (sp.type != FoldCurveSpecialType::kCusp) continue;
    ++cusps;
    EXPECT_TRUE(sp.converged) << sp.message;
    // psi_CP ~ -3 x0 is linear in the arclength near the cusp (x0 ~ s): the
    // regula falsi lands on x0 = 0 to the rounding of B(v, v) by differences
    // of the exact Jacobian (~eps / h_B ~ 4e-11), so b2 = 3 x0^2 ~ 1e-20 and
    // b1 = -2 x0^3: 1e-8 as asked is loose; the state is checked to 1e-9.
    EXPECT_NEAR(sp.point.pa, 0.0, 1e-8) << sp.message;
    EXPECT_NEAR(sp.point.pb, 0.0, 1e-8) << sp.message;
    EXPECT_LT(sp.point.x.norm(), 1e-9) << sp.message;
    EXPECT_LT(std::abs(sp.point.cusp_test), 1e-9);
    std::printf("[ cusp %s ] CP at b1 = %.2e, b2 = %.2e, |x| = %.1e, psi_CP = %.1e (%s)\n", label,
                sp.point.pa, sp.point.pb, sp.point.x.norm(), sp.point.cusp_test,
                sp.message.c_str());
  }
  EXPECT_EQ(cusps, 1) << label;
  std::printf("[ cusp %s ] %zu points, max |27 b1^2 - 4 b2^3| = %.1e\n", label, r.points.size(),
              worst);
}

TEST(FoldCurve, CuspNormalFormWithLinearChain) { CheckCuspCurve(Eigen::Matrix3d::Identity(), "I"); }

TEST(FoldCurve, CuspNormalFormRotated) { CheckCuspCurve(Rotation(), "Q"); }

TEST(FoldCurve, BogdanovTakensNormalForm) {
  for (double s : {-1.0, 1.0}) {
    BtNormalForm m;
    m.s = s;
    const VectorField vf = MakeVectorField(m);
    // Fold at b2 = 1: x1 = -1/2, b1 = 1/4 (started slightly off).
    FoldCurveOptions o;
    o.pb_min = -1.0;
    o.pb_max = 1.0;
    o.direction = -1;
    o.ds = 0.05;
    const FoldCurveResult r = ContinueFoldCurve(vf, Eigen::Vector2d(-0.49, 0.01),
                                                Eigen::Vector2d(0.26, 1.0), 0, 1, o);
    ASSERT_EQ(r.status, FoldCurveStatus::kBoundReached) << r.message;
    EXPECT_EQ(r.points.back().pb, -1.0);
    for (const FoldCurvePoint& p : r.points) {
      // Quadratic field, residual 1e-12: the curve is exact to ~1e-12.
      EXPECT_NEAR(p.pa, 0.25 * p.pb * p.pb, 1e-10) << "s = " << s << ", b2 = " << p.pb;
      EXPECT_NEAR(p.x[0], -0.5 * p.pb, 1e-10);
      EXPECT_NEAR(p.x[1], 0.0, 1e-10);
      // The nonzero eigenvalue -s b2 / 2: unstable on one side of BT.
      const bool unstable = -s * p.pb / 2.0 > 1e-6;
      if (std::abs(p.pb) > 1e-6) {
        EXPECT_EQ(p.n_unstable, unstable ? 1 : 0) << p.pb;
      }
    }
    int bts = 0;
    for (const FoldCurveSpecialPoint& sp : r.special_points) {
      EXPECT_NE(sp.type, FoldCurveSpecialType::kCusp) << sp.message;  // a = 1 / (w^T v) != 0
      if (sp.type != FoldCurveSpecialType::kBogdanovTakens) continue;
      ++bts;
      EXPECT_TRUE(sp.converged) << sp.message;
      // psi_BT = w^T v ~ -s x1 is linear in the arclength (x1 = -b2 / 2): regula
      // falsi converges to rounding, so b2 ~ 1e-12 and b1 = b2^2 / 4 ~ 1e-24;
      // 1e-8 as asked.
      EXPECT_NEAR(sp.point.pa, 0.0, 1e-8) << sp.message;
      EXPECT_NEAR(sp.point.pb, 0.0, 1e-8) << sp.message;
      EXPECT_LT(sp.point.x.norm(), 1e-8);
      // The polished point (Newton on the square BT system, residual 1e-12,
      // regular at a nondegenerate BT): to 1e-10.
      ASSERT_EQ(sp.bt.status, BogdanovTakensStatus::kConverged) << sp.bt.message;
      EXPECT_NEAR(sp.bt.pa, 0.0, 1e-10);
      EXPECT_NEAR(sp.bt.pb, 0.0, 1e-10);
      EXPECT_LT(sp.bt.x.norm(), 1e-10);
      ASSERT_TRUE(sp.bt.normal_form_ok);
      // Quadratic field: B by differences of the exact (linear) Jacobian is
      // exact up to rounding ~eps / h_B ~ 4e-11; 1e-8.
      EXPECT_NEAR(sp.bt.a, 1.0, 1e-8);
      EXPECT_NEAR(sp.bt.b, s, 1e-8);
      std::printf("[ bt s=%+g ] fold curve BT at b1 = %.2e, b2 = %.2e; polished %.2e, %.2e; "
                  "a = %.12f, b = %.12f\n",
                  s, sp.point.pa, sp.point.pb, sp.bt.pa, sp.bt.pb, sp.bt.a, sp.bt.b);
    }
    EXPECT_EQ(bts, 1) << "s = " << s;
  }
}

TEST(FoldCurve, LocateBogdanovTakensFromAFarStart) {
  BtNormalForm m;
  m.s = 1.0;
  const VectorField vf = MakeVectorField(m);
  const BogdanovTakensResult bt =
      LocateBogdanovTakens(vf, Eigen::Vector2d(0.2, -0.1), Eigen::Vector2d(0.1, -0.3), 0, 1);
  ASSERT_EQ(bt.status, BogdanovTakensStatus::kConverged) << bt.message;
  EXPECT_NEAR(bt.pa, 0.0, 1e-10);
  EXPECT_NEAR(bt.pb, 0.0, 1e-10);
  EXPECT_LT(bt.x.norm(), 1e-10);
  // The cusp chain has no BT point at all (eigenvalues 0, -2, -3 on its
  // folds): the location must not report one.
  const VectorField vc = MakeVectorField(CuspChain{});
  const BogdanovTakensResult none = LocateBogdanovTakens(
      vc, Eigen::Vector3d(0.5, 0.25, 0.25 / 3.0), Eigen::Vector2d(-0.25, 0.75), 0, 1);
  EXPECT_NE(none.status, BogdanovTakensStatus::kConverged) << none.message;
}

}  // namespace
}  // namespace vbif
