#include "vbif/continuation/equilibrium.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <stdexcept>
#include <string>
#include <vector>

#include "vbif/core/eigen_instances.h"
#include "vbif/core/model.h"
#include "vbif/core/newton.h"
#include "vbif/core/vector_field.h"
#include "reference_models.h"

namespace vbif {
namespace {

using reference::SCurveChain;

using Eigen::MatrixXd;
using Eigen::VectorXd;

// ---------------------------------------------------------------------------
// Textbook models. The scalar ones carry a decoupled stable state z' = -z:
// it changes no bifurcation, and GCC 12 misreports -Warray-bounds on Eigen's
// 1 x 1 fixed matrices inside ModelJacobian.

// Fold normal form x' = lambda - x^2: x = +-sqrt(lambda), one fold at (0, 0);
// J_x = -2x, so the upper half is stable and the lower half unstable.
struct FoldNormalForm {
  static constexpr int kDim = 2, kNumParams = 1, kNumSwitching = 0;
  std::vector<VariableInfo> States() const { return {{"x", "1", ""}, {"z", "1", ""}}; }
  std::vector<VariableInfo> Params() const { return {{"lambda", "1", ""}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, 2>& x, const Vec<T, 1>& p, Vec<T, 2>* dx) const {
    (*dx)[0] = p[0] - x[0] * x[0];
    (*dx)[1] = -x[1];
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, 2>&, const Vec<T, 1>&, Vec<T, 0>*) const {}
};

// Pitchfork x' = lambda x - x^3 (quadratic: true gives the transcritical
// x' = lambda x - x^2). A second parameter mu (unused) tests the indexing.
struct Pitchfork {
  bool transcritical = false;
  static constexpr int kDim = 2, kNumParams = 2, kNumSwitching = 0;
  std::vector<VariableInfo> States() const { return {{"x", "1", ""}, {"z", "1", ""}}; }
  std::vector<VariableInfo> Params() const { return {{"mu", "1", ""}, {"lambda", "1", ""}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, 2>& x, const Vec<T, 2>& p, Vec<T, 2>* dx) const {
    const T nl = transcritical ? x[0] * x[0] : x[0] * x[0] * x[0];
    (*dx)[0] = p[1] * x[0] - nl + 0.0 * p[0];
    (*dx)[1] = -x[1];
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, 2>&, const Vec<T, 2>&, Vec<T, 0>*) const {}
};

// 1-D Bratu problem u'' + lambda e^u = 0, u(0) = u(1) = 0, by second-order
// finite differences on N interior nodes (h = 1 / (N + 1)).
template <int N>
struct Bratu {
  static constexpr int kDim = N, kNumParams = 1, kNumSwitching = 0;
  std::vector<VariableInfo> States() const {
    std::vector<VariableInfo> s;
    for (int i = 0; i < N; ++i) {
      std::string name = "u";
      name += std::to_string(i + 1);
      s.push_back({name, "1", ""});
    }
    return s;
  }
  std::vector<VariableInfo> Params() const { return {{"lambda", "1", ""}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, N>& u, const Vec<T, 1>& p, Vec<T, N>* du) const {
    using std::exp;
    const double inv_h2 = (N + 1.0) * (N + 1.0);
    for (int i = 0; i < N; ++i) {
      const T left = i > 0 ? u[i - 1] : T(0.0);
      const T right = i + 1 < N ? u[i + 1] : T(0.0);
      (*du)[i] = (left - 2.0 * u[i] + right) * inv_h2 + p[0] * exp(u[i]);
    }
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, N>&, const Vec<T, 1>&, Vec<T, 0>*) const {}
};

// x' = lambda - x - x^3, y' = x - y: one stable branch, monotone in lambda.
struct Monotone2d {
  static constexpr int kDim = 2, kNumParams = 1, kNumSwitching = 0;
  std::vector<VariableInfo> States() const { return {{"x", "1", ""}, {"y", "1", ""}}; }
  std::vector<VariableInfo> Params() const { return {{"lambda", "1", ""}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, 2>& x, const Vec<T, 1>& p, Vec<T, 2>* dx) const {
    (*dx)[0] = p[0] - x[0] - x[0] * x[0] * x[0];
    (*dx)[1] = x[0] - x[1];
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, 2>&, const Vec<T, 1>&, Vec<T, 0>*) const {}
};


// Three parallel branches x = g, g + delta, g + 2 delta, g = sin(lambda):
// x' = -(x - g)(x - g - delta)(x - g - 2 delta). The outer two are stable,
// the middle one unstable.
struct ParallelBranches {
  double delta = 0.02;
  static constexpr int kDim = 2, kNumParams = 1, kNumSwitching = 0;
  std::vector<VariableInfo> States() const { return {{"x", "1", ""}, {"z", "1", ""}}; }
  std::vector<VariableInfo> Params() const { return {{"lambda", "1", ""}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, 2>& x, const Vec<T, 1>& p, Vec<T, 2>* dx) const {
    using std::sin;
    const T y = x[0] - sin(p[0]);
    (*dx)[0] = -y * (y - delta) * (y - 2.0 * delta);
    (*dx)[1] = -x[1];
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, 2>&, const Vec<T, 1>&, Vec<T, 0>*) const {}
};

// x' = lambda - x, undefined for lambda > 0.5.
struct HalfDefined {
  static constexpr int kDim = 2, kNumParams = 1, kNumSwitching = 0;
  std::vector<VariableInfo> States() const { return {{"x", "1", ""}, {"z", "1", ""}}; }
  std::vector<VariableInfo> Params() const { return {{"lambda", "1", ""}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, 2>& x, const Vec<T, 1>& p, Vec<T, 2>* dx) const {
    if (p[0] > 0.5) return EvalStatus::kUndefined;
    (*dx)[0] = p[0] - x[0];
    (*dx)[1] = -x[1];
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, 2>&, const Vec<T, 1>&, Vec<T, 0>*) const {}
};

// Hopf normal form x' = lambda x - y - x r^2, y' = x + lambda y - y r^2
// (saddle = false): eigenvalues lambda +- i at the origin, Hopf at 0. With
// saddle = true: x' = lambda x + y, y' = x + lambda y, eigenvalues lambda +- 1,
// a neutral saddle at lambda = 0 (trace zero, no Hopf).
struct HopfOrSaddle {
  bool saddle = false;
  static constexpr int kDim = 2, kNumParams = 1, kNumSwitching = 0;
  std::vector<VariableInfo> States() const { return {{"x", "1", ""}, {"y", "1", ""}}; }
  std::vector<VariableInfo> Params() const { return {{"lambda", "1", ""}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, 2>& x, const Vec<T, 1>& p, Vec<T, 2>* dx) const {
    if (saddle) {
      (*dx)[0] = p[0] * x[0] + x[1];
      (*dx)[1] = x[0] + p[0] * x[1];
    } else {
      const T r2 = x[0] * x[0] + x[1] * x[1];
      (*dx)[0] = p[0] * x[0] - x[1] - x[0] * r2;
      (*dx)[1] = x[0] + p[0] * x[1] - x[1] * r2;
    }
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, 2>&, const Vec<T, 1>&, Vec<T, 0>*) const {}
};

// ---------------------------------------------------------------------------
// Helpers.

// The state (x, z = 0) of the scalar models.
VectorXd X(double x) { return Eigen::Vector2d(x, 0.0); }

EquilibriumOptions Options(int param_index, double ds, double ds_max) {
  EquilibriumOptions o;
  o.param_index = param_index;
  o.ds = ds;
  o.ds_max = ds_max;
  // O(1) problems with O(1) Jacobians: a 1e-13 residual means a state error
  // of about 1e-13, below the 1e-10 location checks.
  o.newton.residual_abs_tol = 1e-13;
  return o;
}

std::vector<const SpecialPoint*> Specials(const Branch& b, PointType type) {
  std::vector<const SpecialPoint*> v;
  for (const SpecialPoint& sp : b.special_points)
    if (sp.type == type) v.push_back(&sp);
  return v;
}

// The structural invariants of any branch: s increasing, every special point
// at its index with the same type, inside its brackets (exactly: the located
// point is a bracket end), and LP/BP/HB points changing n_unstable as their
// type says (LP: by one; BP: by at most one, by one iff no fold coincides,
// i.e. iff the tangent's parameter component keeps its sign; HB: by two).
void ExpectBranchInvariants(const Branch& b) {
  ASSERT_FALSE(b.points.empty());
  for (std::size_t i = 1; i < b.points.size(); ++i)
    EXPECT_GE(b.points[i].s, b.points[i - 1].s) << "point " << i;
  double last_s = -1e300;
  for (const SpecialPoint& sp : b.special_points) {
    ASSERT_GE(sp.index, 0);
    ASSERT_LT(sp.index, static_cast<int>(b.points.size()));
    const BranchPoint& p = b.points[sp.index];
    EXPECT_EQ(p.type, sp.type);
    EXPECT_EQ(p.param, sp.point.param);
    EXPECT_GE(sp.point.s, last_s);
    last_s = sp.point.s;
    EXPECT_LE(sp.param_lo, sp.point.param);
    EXPECT_GE(sp.param_hi, sp.point.param);
    EXPECT_LE(sp.s_lo, sp.point.s);
    EXPECT_GE(sp.s_hi, sp.point.s);
    EXPECT_EQ(sp.delta_unstable, sp.n_unstable_after - sp.n_unstable_before);
    // The first and last points (end points, the BP a switched branch starts
    // from) have no neighbours on both sides.
    if (sp.index == 0 || sp.index + 1 == static_cast<int>(b.points.size())) continue;
    if (sp.index > 0) {
      EXPECT_EQ(sp.n_unstable_before, b.points[sp.index - 1].n_unstable);
    }
    if (sp.index + 1 < static_cast<int>(b.points.size())) {
      EXPECT_EQ(sp.n_unstable_after, b.points[sp.index + 1].n_unstable);
    }
    switch (sp.type) {
      case PointType::kFold:
        EXPECT_EQ(std::abs(sp.delta_unstable), 1) << "LP at " << sp.point.param;
        break;
      case PointType::kBranchPoint: {
        const bool fold_too = sp.index > 0 && sp.index + 1 < static_cast<int>(b.points.size()) &&
                              b.points[sp.index - 1].tangent[b.points[0].x.size()] *
                                      b.points[sp.index + 1].tangent[b.points[0].x.size()] <
                                  0.0;
        EXPECT_EQ(std::abs(sp.delta_unstable) % 2, fold_too ? 0 : 1)
            << "BP at " << sp.point.param;
        break;
      }
      case PointType::kHopf:
        EXPECT_EQ(std::abs(sp.delta_unstable), 2) << "HB at " << sp.point.param;
        break;
      default:
        break;
    }
  }
}

// ---------------------------------------------------------------------------
// 1. Fold.

TEST(ContinueEquilibria, LocatesFoldAndGoesAroundIt) {
  const VectorField field = MakeVectorField(FoldNormalForm{});
  EquilibriumOptions o = Options(0, -0.05, 0.2);
  o.p_max = 1.0;
  const EquilibriumResult r =
      ContinueEquilibria(field, X(1.0), VectorXd::Constant(1, 1.0), o);
  EXPECT_EQ(r.status, ContinuationStatus::kReachedPMax) << r.message;
  ExpectBranchInvariants(r.branch);
  const auto lps = Specials(r.branch, PointType::kFold);
  ASSERT_EQ(lps.size(), 1u);
  const SpecialPoint& lp = *lps[0];
  EXPECT_EQ(lp.status, SpecialPointStatus::kConverged) << lp.message;
  // Location to a 1e-12 arclength bracket with 1e-13 corrector residuals:
  // x within ~1e-12, lambda = x^2 + residual within ~1e-13.
  EXPECT_NEAR(lp.point.param, 0.0, 1e-10);
  EXPECT_NEAR(lp.point.x[0], 0.0, 1e-10);
  EXPECT_EQ(lp.delta_unstable, 1);
  EXPECT_EQ(lp.n_unstable_before, 0);
  EXPECT_LT(lp.s_hi - lp.s_lo, 1e-11);  // location_tol = 1e-12 (times max(1, |u|) = 1)
  // Around the fold: ends on the lower half at lambda = 1, x = -1, unstable.
  const BranchPoint& last = r.branch.points.back();
  EXPECT_EQ(last.type, PointType::kEndPoint);
  EXPECT_EQ(last.param, 1.0);
  EXPECT_NEAR(last.x[0], -1.0, 1e-12);  // Newton at fixed lambda = 1, residual 1e-13
  EXPECT_EQ(last.n_unstable, 1);
  EXPECT_FALSE(last.stable);
  EXPECT_EQ(r.branch.points.front().type, PointType::kEndPoint);
  for (const BranchPoint& p : r.branch.points) {
    EXPECT_NEAR(p.param, p.x[0] * p.x[0], 1e-12);  // on the branch (residual 1e-13)
    EXPECT_EQ(p.n_unstable, p.x[0] < -1e-6 ? 1 : 0);
    ASSERT_EQ(p.eigenvalues.size(), 2);
  }
  EXPECT_TRUE(r.diagnostics.unexplained.empty());
  EXPECT_STREQ(ToString(lp.type), "LP");
}

TEST(ContinueEquilibriaBothWays, MergesAlongArclength) {
  const VectorField field = MakeVectorField(FoldNormalForm{});
  EquilibriumOptions o = Options(0, -0.05, 0.2);
  o.p_max = 4.0;
  const EquilibriumResult r =
      ContinueEquilibriaBothWays(field, X(1.0), VectorXd::Constant(1, 1.0), o);
  EXPECT_TRUE(r.has_backward);
  EXPECT_EQ(r.status, ContinuationStatus::kReachedPMax) << r.message;
  EXPECT_EQ(r.backward_status, ContinuationStatus::kReachedPMax) << r.backward_message;
  ExpectBranchInvariants(r.branch);
  const Branch& b = r.branch;
  // Backward half: up the stable half to (4, 2); forward: around the fold to (4, -2).
  EXPECT_EQ(b.points.front().param, 4.0);
  EXPECT_NEAR(b.points.front().x[0], 2.0, 1e-12);
  EXPECT_EQ(b.points.back().param, 4.0);
  EXPECT_NEAR(b.points.back().x[0], -2.0, 1e-12);
  EXPECT_EQ(b.points.front().type, PointType::kEndPoint);
  EXPECT_EQ(b.points.back().type, PointType::kEndPoint);
  EXPECT_LT(b.points.front().s, 0.0);
  EXPECT_LT(b.points.front().step, 0);
  int starts = 0;
  for (const BranchPoint& p : b.points) starts += p.step == 0 ? 1 : 0;
  EXPECT_EQ(starts, 1);
  ASSERT_EQ(Specials(b, PointType::kFold).size(), 1u);
  ASSERT_EQ(Specials(b, PointType::kEndPoint).size(), 2u);
  EXPECT_EQ(b.special_points.front().type, PointType::kEndPoint);
  EXPECT_EQ(b.special_points.back().type, PointType::kEndPoint);
  // The tangents point along the merged order (x decreases throughout).
  for (const BranchPoint& p : b.points) EXPECT_LT(p.tangent[0], 0.0);
}

// ---------------------------------------------------------------------------
// 2. Branch points and switching.

TEST(ContinueEquilibria, LocatesPitchforkAndSwitchesToParabola) {
  const VectorField field = MakeVectorField(Pitchfork{});
  EquilibriumOptions o = Options(1, 0.07, 0.2);
  o.param_index = -1;
  o.param_name = "lambda";
  o.p_max = 1.0;
  VectorXd params(2);
  params << 0.3, -0.93;
  const EquilibriumResult r = ContinueEquilibria(field, X(0.0), params, o);
  EXPECT_EQ(r.status, ContinuationStatus::kReachedPMax) << r.message;
  ExpectBranchInvariants(r.branch);
  EXPECT_EQ(r.branch.param_index, 1);
  const auto bps = Specials(r.branch, PointType::kBranchPoint);
  ASSERT_EQ(bps.size(), 1u);
  EXPECT_TRUE(Specials(r.branch, PointType::kFold).empty());
  const SpecialPoint& bp = *bps[0];
  EXPECT_EQ(bp.status, SpecialPointStatus::kConverged);
  EXPECT_NEAR(bp.point.param, 0.0, 1e-10);  // bracket 1e-12 along lambda (t = e_lambda)
  EXPECT_NEAR(bp.point.x[0], 0.0, 1e-12);
  EXPECT_EQ(bp.point.params[0], 0.3);  // the other parameter stays fixed
  EXPECT_EQ(bp.delta_unstable, 1);
  ASSERT_EQ(bp.null_vectors.rows(), 3);  // (x, z, lambda)
  ASSERT_EQ(bp.null_vectors.cols(), 2);
  // Column 0 along the trivial branch (lambda), column 1 along x (SVD of an
  // exactly rank-deficient 2 x 3 matrix: roundoff only).
  EXPECT_NEAR(std::abs(bp.null_vectors(2, 0)), 1.0, 1e-12);
  EXPECT_NEAR(std::abs(bp.null_vectors(0, 1)), 1.0, 1e-12);

  for (const double sign : {1.0, -1.0}) {
    EquilibriumOptions os = o;
    os.ds = sign * 0.01;
    const EquilibriumResult s = SwitchBranchAtBp(field, bp, os);
    EXPECT_EQ(s.status, ContinuationStatus::kReachedPMax) << s.message;
    ExpectBranchInvariants(s.branch);
    ASSERT_GE(s.branch.points.size(), 5u);
    EXPECT_EQ(s.branch.points.front().type, PointType::kBranchPoint);
    EXPECT_EQ(s.branch.special_points.front().type, PointType::kBranchPoint);
    for (std::size_t i = 1; i < s.branch.points.size(); ++i) {
      const BranchPoint& p = s.branch.points[i];
      EXPECT_NEAR(p.x[0] * p.x[0], p.param, 1e-12);  // on x^2 = lambda (residual 1e-13)
      EXPECT_GT(sign * p.x[0], 0.0);
      EXPECT_EQ(p.n_unstable, 0);  // supercritical: the parabola is stable
    }
    EXPECT_NEAR(s.branch.points.back().x[0], sign * 1.0, 1e-12);
    EXPECT_TRUE(s.diagnostics.unexplained.empty());
  }
}

TEST(ContinueEquilibria, PitchforkAlongParabolaIsOneBranchPoint) {
  // Through the pitchfork along x^2 = lambda: both the tangent's lambda
  // component and the BP determinant change sign; one BP, no LP, and the
  // eigenvalue -2x^2 only touches zero (n_unstable stays 0).
  const VectorField field = MakeVectorField(Pitchfork{});
  EquilibriumOptions o = Options(1, -0.05, 0.2);
  o.p_max = 1.0;
  VectorXd params(2);
  params << 0.0, 1.0;
  const EquilibriumResult r = ContinueEquilibria(field, X(1.0), params, o);
  EXPECT_EQ(r.status, ContinuationStatus::kReachedPMax) << r.message;
  ExpectBranchInvariants(r.branch);
  const auto bps = Specials(r.branch, PointType::kBranchPoint);
  ASSERT_EQ(bps.size(), 1u);
  EXPECT_TRUE(Specials(r.branch, PointType::kFold).empty());
  // Near a BP the second branch crosses the corrector plane within
  // O(|sigma - sigma*|) of this one and the corrector may land on either, so
  // the bracket ends can differ by ~1e-9 in x (observed 1.5e-9) although the
  // sigma bracket is 1e-12; lambda = x^2 is then ~1e-18.
  EXPECT_NEAR(bps[0]->point.x[0], 0.0, 1e-8);
  EXPECT_NEAR(bps[0]->point.param, 0.0, 1e-10);
  EXPECT_EQ(bps[0]->delta_unstable, 0);
  EXPECT_NEAR(r.branch.points.back().x[0], -1.0, 1e-12);
  EXPECT_TRUE(r.diagnostics.unexplained.empty());
}

TEST(SwitchBranchAtBp, TranscriticalGivesDiagonal) {
  Pitchfork m;
  m.transcritical = true;
  const VectorField field = MakeVectorField(m);
  EquilibriumOptions o = Options(1, 0.1, 0.2);
  o.p_min = -1.0;
  o.p_max = 1.0;
  VectorXd params(2);
  params << 0.0, -0.77;
  const EquilibriumResult r = ContinueEquilibria(field, X(0.0), params, o);
  ASSERT_EQ(r.status, ContinuationStatus::kReachedPMax) << r.message;
  ExpectBranchInvariants(r.branch);
  const auto bps = Specials(r.branch, PointType::kBranchPoint);
  ASSERT_EQ(bps.size(), 1u);
  EXPECT_NEAR(bps[0]->point.param, 0.0, 1e-10);
  EXPECT_THROW(SwitchBranchAtBp(field, r.branch.special_points.front(), o),
               std::invalid_argument);  // an EP, not a BP
  EquilibriumOptions os = o;
  os.ds = 0.01;
  const EquilibriumResult s = SwitchBranchAtBp(field, *bps[0], os);
  EXPECT_EQ(s.status, ContinuationStatus::kReachedPMax) << s.message;
  ExpectBranchInvariants(s.branch);
  for (const BranchPoint& p : s.branch.points)
    EXPECT_NEAR(p.x[0], p.param, 1e-12);  // on x = lambda (residual 1e-13)
  EXPECT_EQ(s.branch.points.back().param, 1.0);
  // The diagonal is stable for lambda > 0 (J = lambda - 2x = -lambda).
  EXPECT_EQ(s.branch.points.back().n_unstable, 0);
}

// ---------------------------------------------------------------------------
// 3. Bratu.

// The fold of the discretised Bratu problem computed independently: Newton on
// the standard fold system F(u, lambda) = 0, J_x v = 0, e^T v = 1 (2N + 1
// unknowns, exact Jacobian: d(J_x v)/du = lambda diag(e^u v)).
template <int N>
double BratuFoldReference() {
  const double inv_h2 = (N + 1.0) * (N + 1.0);
  ResidualFn res = [inv_h2](const VectorXd& z, VectorXd* f, MatrixXd* jac) {
    const VectorXd u = z.head(N), v = z.segment(N, N);
    const double lambda = z[2 * N];
    MatrixXd jx = MatrixXd::Zero(N, N);
    for (int i = 0; i < N; ++i) {
      jx(i, i) = -2.0 * inv_h2 + lambda * std::exp(u[i]);
      if (i > 0) jx(i, i - 1) = inv_h2;
      if (i + 1 < N) jx(i, i + 1) = inv_h2;
    }
    VectorXd fu(N);
    for (int i = 0; i < N; ++i) {
      const double left = i > 0 ? u[i - 1] : 0.0, right = i + 1 < N ? u[i + 1] : 0.0;
      fu[i] = (left - 2.0 * u[i] + right) * inv_h2 + lambda * std::exp(u[i]);
    }
    f->resize(2 * N + 1);
    f->head(N) = fu;
    f->segment(N, N) = jx * v;
    (*f)[2 * N] = v.sum() - 1.0;
    if (jac) {
      jac->setZero(2 * N + 1, 2 * N + 1);
      jac->topLeftCorner(N, N) = jx;
      for (int i = 0; i < N; ++i) {
        (*jac)(i, 2 * N) = std::exp(u[i]);
        (*jac)(N + i, i) = lambda * std::exp(u[i]) * v[i];
        (*jac)(N + i, 2 * N) = std::exp(u[i]) * v[i];
        (*jac)(2 * N, N + i) = 1.0;
      }
      jac->block(N, N, N, N) = jx;
    }
    return true;
  };
  // Start near the continuous fold: u = 1.1868 * 4 s (1 - s) (max u ~ 1.19),
  // v the same shape, lambda = 3.5.
  VectorXd z(2 * N + 1);
  for (int i = 0; i < N; ++i) {
    const double s = (i + 1.0) / (N + 1.0);
    z[i] = 1.1868 * 4.0 * s * (1.0 - s);
    z[N + i] = 4.0 * s * (1.0 - s);
  }
  z.segment(N, N) /= z.segment(N, N).sum();
  z[2 * N] = 3.5;
  NewtonOptions no;
  no.residual_abs_tol = 1e-9;  // residuals scale with 1/h^2 ~ 441..1764
  const NewtonResult r = SolveNewton(res, z, no);
  EXPECT_TRUE(r.converged()) << r.message;
  return r.x[2 * N];
}

template <int N>
double BratuFold(int* n_points) {
  const VectorField field = MakeVectorField(Bratu<N>{});
  EquilibriumOptions o = Options(0, 0.1, 0.5);
  o.newton.residual_abs_tol = 1e-9;  // F ~ (1/h^2) u: relative accuracy ~1e-12
  o.max_steps = 60;
  const EquilibriumResult r =
      ContinueEquilibria(field, VectorXd::Zero(N), VectorXd::Constant(1, 0.0), o);
  EXPECT_EQ(r.status, ContinuationStatus::kMaxSteps) << r.message;
  ExpectBranchInvariants(r.branch);
  EXPECT_TRUE(r.diagnostics.unexplained.empty());
  const auto lps = Specials(r.branch, PointType::kFold);
  EXPECT_EQ(lps.size(), 1u);
  EXPECT_TRUE(Specials(r.branch, PointType::kBranchPoint).empty());
  *n_points = static_cast<int>(r.branch.points.size());
  if (lps.empty()) return 0.0;
  EXPECT_EQ(lps[0]->status, SpecialPointStatus::kConverged);
  EXPECT_EQ(lps[0]->n_unstable_before, 0);
  EXPECT_EQ(lps[0]->n_unstable_after, 1);
  return lps[0]->point.param;
}

TEST(ContinueEquilibria, BratuFoldMatchesFoldSystemAndContinuumLimit) {
  int n20 = 0, n41 = 0;
  const double fold20 = BratuFold<20>(&n20);
  const double fold41 = BratuFold<41>(&n41);
  const double ref20 = BratuFoldReference<20>();
  const double ref41 = BratuFoldReference<41>();
  // At a fold lambda is stationary along the branch: a 1e-12 arclength
  // bracket gives lambda to ~1e-20, so only the two Newton tolerances
  // (relative 1e-12 on residuals ~1e3) remain.
  EXPECT_NEAR(fold20, ref20, 1e-10);
  EXPECT_NEAR(fold41, ref41, 1e-10);
  // Second-order differences: lambda*(h) = lambda* + C h^2 + O(h^4); with
  // h = 1/21 and 1/42 Richardson removes h^2, leaving O(h^4) ~ 5e-6 (C' = O(1)).
  const double richardson = (4.0 * fold41 - fold20) / 3.0;
  EXPECT_NEAR(richardson, 3.513830719, 2e-5);
  EXPECT_LT(fold20, fold41);  // the discrete folds approach the continuous one from below
  EXPECT_LT(fold41, 3.513830719);
  std::printf("[ Bratu ] fold N=20: %.12f (ref %.12f), N=41: %.12f, Richardson %.9f\n", fold20,
              ref20, fold41, richardson);
}

// ---------------------------------------------------------------------------
// 4. Parameter bounds.

TEST(ContinueEquilibria, StopsExactlyOnParameterBounds) {
  const VectorField field = MakeVectorField(Monotone2d{});
  for (const double dir : {1.0, -1.0}) {
    EquilibriumOptions o = Options(0, dir * 0.05, 0.3);
    o.p_min = -0.987654321;
    o.p_max = 1.23456789;
    const EquilibriumResult r =
        ContinueEquilibria(field, VectorXd::Zero(2), VectorXd::Constant(1, 0.0), o);
    const double bound = dir > 0 ? o.p_max : o.p_min;
    EXPECT_EQ(r.status,
              dir > 0 ? ContinuationStatus::kReachedPMax : ContinuationStatus::kReachedPMin)
        << r.message;
    ExpectBranchInvariants(r.branch);
    const BranchPoint& last = r.branch.points.back();
    EXPECT_EQ(last.type, PointType::kEndPoint);
    EXPECT_NEAR(last.param, bound, 1e-12);  // in fact exact: polished at fixed p = bound
    EXPECT_EQ(last.params[0], last.param);
    VectorXd f;
    ASSERT_EQ(field.F(last.x, last.params, &f), EvalStatus::kOk);
    EXPECT_LT(f.lpNorm<Eigen::Infinity>(), 1e-12);  // Newton residual tolerance 1e-13
    for (const BranchPoint& p : r.branch.points) {
      EXPECT_LE(p.param, o.p_max);
      EXPECT_GE(p.param, o.p_min);
      EXPECT_TRUE(p.stable);
    }
    const auto eps = Specials(r.branch, PointType::kEndPoint);
    ASSERT_EQ(eps.size(), 2u);
    EXPECT_EQ(eps.back()->point.param, last.param);
  }
}

// ---------------------------------------------------------------------------
// 5. The detection invariant (BifurcationKit's test_bif_detection style).

TEST(ContinueEquilibria, EverySpecialPointChangesStabilityAndLiesInItsBracket) {
  {
    // S-curve with a 4-D stable chain: LP, LP.
    const VectorField field = MakeVectorField(SCurveChain<5>{});
    EquilibriumOptions o = Options(0, 0.05, 0.15);
    o.p_min = -1.0;
    o.p_max = 1.0;
    VectorXd x0 = VectorXd::Zero(5);
    x0[0] = -1.3;
    const EquilibriumResult r = ContinueEquilibria(field, x0, VectorXd::Constant(1, -1.0), o);
    EXPECT_EQ(r.status, ContinuationStatus::kReachedPMax) << r.message;
    ExpectBranchInvariants(r.branch);
    const auto lps = Specials(r.branch, PointType::kFold);
    ASSERT_EQ(lps.size(), 2u);
    const double lam = 2.0 / (3.0 * std::sqrt(3.0)), xf = 1.0 / std::sqrt(3.0);
    EXPECT_NEAR(lps[0]->point.param, lam, 1e-10);
    EXPECT_NEAR(lps[0]->point.x[0], -xf, 1e-10);
    EXPECT_NEAR(lps[1]->point.param, -lam, 1e-10);
    EXPECT_NEAR(lps[1]->point.x[0], xf, 1e-10);
    EXPECT_EQ(lps[0]->delta_unstable, 1);
    EXPECT_EQ(lps[1]->delta_unstable, -1);
    EXPECT_TRUE(r.diagnostics.unexplained.empty());
  }
  {
    // Pitchfork and transcritical trivial branches, both ways.
    for (const bool tc : {false, true}) {
      Pitchfork m;
      m.transcritical = tc;
      const VectorField field = MakeVectorField(m);
      EquilibriumOptions o = Options(1, 0.1, 0.3);
      o.p_min = -1.0;
      o.p_max = 1.0;
      VectorXd params(2);
      params << 0.0, 0.41;
      const EquilibriumResult r =
          ContinueEquilibriaBothWays(field, X(0.0), params, o);
      ExpectBranchInvariants(r.branch);
      ASSERT_EQ(Specials(r.branch, PointType::kBranchPoint).size(), 1u);
      EXPECT_EQ(Specials(r.branch, PointType::kBranchPoint)[0]->delta_unstable, 1);
      EXPECT_TRUE(r.diagnostics.unexplained.empty());
    }
  }
  {
    // Bratu, both ways from the lower branch.
    const VectorField field = MakeVectorField(Bratu<10>{});
    EquilibriumOptions o = Options(0, 0.1, 0.4);
    o.newton.residual_abs_tol = 1e-10;  // residuals ~ 121 u
    o.max_steps = 40;
    o.p_min = -1.0;
    const EquilibriumResult r =
        ContinueEquilibriaBothWays(field, VectorXd::Zero(10), VectorXd::Constant(1, 0.0), o);
    ExpectBranchInvariants(r.branch);
    EXPECT_EQ(Specials(r.branch, PointType::kFold).size(), 1u);
    EXPECT_EQ(r.backward_status, ContinuationStatus::kReachedPMin) << r.backward_message;
    EXPECT_TRUE(r.diagnostics.unexplained.empty());
  }
}

// ---------------------------------------------------------------------------
// 6. No branch jumping.

TEST(ContinueEquilibria, StaysOnItsBranchBesideParallelBranches) {
  ParallelBranches m;
  const VectorField field = MakeVectorField(m);
  // Aggressive steps: ds_max 50 times the branch spacing, and the step keeps
  // growing (x2) while Newton needs fewer than 12 iterations, so that only the
  // tangent-angle limit (0.35 rad, curvature <= 1) bounds it: the predictor
  // then misses by up to ~0.35^2 / 2 = 0.06, three branch spacings.
  EquilibriumOptions o = Options(0, 0.2, 1.0);
  o.p_max = 12.0;
  o.target_iterations = 12;
  o.newton.max_iterations = 30;
  o.step_grow = 2.0;
  EquilibriumOptions unguarded = o;  // the control: no chord test, no BP test, no retries
  unguarded.max_chord_angle = std::numbers::pi;
  unguarded.detect_bp = false;
  unguarded.max_unexplained_retries = 0;
  double worst_unguarded = 0.0;
  for (int which = 0; which < 3; ++which) {
    const EquilibriumResult r = ContinueEquilibria(field, X(which * m.delta),
                                                   VectorXd::Constant(1, 0.0), o);
    EXPECT_EQ(r.status, ContinuationStatus::kReachedPMax) << r.message;
    ExpectBranchInvariants(r.branch);
    for (const BranchPoint& p : r.branch.points) {
      // On its own branch (residual 1e-13, |f_x| = 2 delta^2 or delta^2).
      ASSERT_NEAR(p.x[0] - std::sin(p.param), which * m.delta, 1e-8) << "at " << p.param;
      EXPECT_EQ(p.n_unstable, which == 1 ? 1 : 0);
    }
    EXPECT_EQ(r.branch.special_points.size(), 2u);  // the two EPs
    EXPECT_TRUE(r.diagnostics.unexplained.empty());
    EXPECT_GT(r.diagnostics.chord_rejections + r.diagnostics.jump_rejections, 0);

    const EquilibriumResult u = ContinueEquilibria(field, X(which * m.delta),
                                                   VectorXd::Constant(1, 0.0), unguarded);
    for (const BranchPoint& p : u.branch.points)
      worst_unguarded =
          std::max(worst_unguarded, std::abs(p.x[0] - std::sin(p.param) - which * m.delta));
  }
  // Without the guards these steps do jump (the test is not vacuous).
  EXPECT_GT(worst_unguarded, 0.5 * m.delta);
}

// ---------------------------------------------------------------------------
// External test functions: the HB hook.

TEST(ContinueEquilibria, ExternalHopfTestFunctionAndRefineHook) {
  // For n = 2 the bialternate product 2 J (.) I is the trace: its zeros are
  // Hopf points and neutral saddles.
  TestFunction hb;
  hb.type = PointType::kHopf;
  hb.name = "trace";
  hb.value = [](const PointData& d) { return d.jx.trace(); };
  hb.refine = [](const PointData& d, SpecialPoint* sp) {
    const double det = d.jx.determinant();
    if (det <= 0.0) return false;  // real eigenvalues +-sqrt(-det): a neutral saddle
    sp->values["omega"] = std::sqrt(det);
    return true;
  };
  ContinuationHooks hooks;
  hooks.test_functions.push_back(hb);
  EquilibriumOptions o = Options(0, 0.1, 0.2);
  o.p_max = 1.0;
  {
    const VectorField field = MakeVectorField(HopfOrSaddle{});
    const EquilibriumResult r =
        ContinueEquilibria(field, VectorXd::Zero(2), VectorXd::Constant(1, -1.0), o, hooks);
    EXPECT_EQ(r.status, ContinuationStatus::kReachedPMax) << r.message;
    ExpectBranchInvariants(r.branch);
    const auto hbs = Specials(r.branch, PointType::kHopf);
    ASSERT_EQ(hbs.size(), 1u);
    EXPECT_EQ(hbs[0]->test_name, "trace");
    EXPECT_NEAR(hbs[0]->point.param, 0.0, 1e-10);  // trace = 2 lambda, bracket 1e-12
    EXPECT_NEAR(hbs[0]->values.at("omega"), 1.0, 1e-10);
    EXPECT_EQ(hbs[0]->delta_unstable, 2);
    EXPECT_EQ(r.branch.points[hbs[0]->index].type, PointType::kHopf);
    EXPECT_TRUE(r.diagnostics.unexplained.empty());

    // Without the hook the pair crossing is reported, not invented.
    const EquilibriumResult plain =
        ContinueEquilibria(field, VectorXd::Zero(2), VectorXd::Constant(1, -1.0), o);
    EXPECT_TRUE(Specials(plain.branch, PointType::kHopf).empty());
    ASSERT_EQ(plain.diagnostics.unexplained.size(), 1u);
    EXPECT_EQ(plain.diagnostics.unexplained[0].n_unstable_after, 2);
    EXPECT_LE(plain.diagnostics.unexplained[0].param_lo, 0.0);
    EXPECT_GE(plain.diagnostics.unexplained[0].param_hi, 0.0);
    EXPECT_NE(plain.diagnostics.unexplained[0].message.find("complex pair"), std::string::npos);
  }
  {
    HopfOrSaddle m;
    m.saddle = true;
    const VectorField field = MakeVectorField(m);
    // Up to lambda = 0.8: at lambda = 1 the saddle has a branch point (J_x
    // singular, J_p = 0 at the origin).
    EquilibriumOptions os = o;
    os.p_max = 0.8;
    const EquilibriumResult r =
        ContinueEquilibria(field, VectorXd::Zero(2), VectorXd::Constant(1, -0.5), os, hooks);
    EXPECT_EQ(r.status, ContinuationStatus::kReachedPMax) << r.message;
    EXPECT_TRUE(Specials(r.branch, PointType::kHopf).empty());  // neutral saddle rejected
    EXPECT_EQ(r.diagnostics.rejected_special_points, 1);
    EXPECT_TRUE(r.diagnostics.unexplained.empty());
  }
}

// ---------------------------------------------------------------------------
// 7. Options, undefined field, observer.

TEST(EquilibriumOptions, IsValidNamesTheField) {
  auto error_of = [](const EquilibriumOptions& o) {
    std::string e;
    EXPECT_FALSE(o.IsValid(&e));
    return e;
  };
  EquilibriumOptions good;
  good.param_index = 0;
  std::string e;
  EXPECT_TRUE(good.IsValid(&e)) << e;
  EquilibriumOptions o = good;
  o.ds_min = 0.0;
  EXPECT_NE(error_of(o).find("ds_min"), std::string::npos);
  o = good;
  o.ds_max = 1e-9;
  EXPECT_NE(error_of(o).find("ds_max"), std::string::npos);
  o = good;
  o.ds = 0.0;
  EXPECT_NE(error_of(o).find("EquilibriumOptions.ds "), std::string::npos);
  o = good;
  o.p_min = 2.0;
  o.p_max = 1.0;
  EXPECT_NE(error_of(o).find("p_min"), std::string::npos);
  o = good;
  o.max_angle = 0.0;
  EXPECT_NE(error_of(o).find("max_angle"), std::string::npos);
  o = good;
  o.tol_stability = -1.0;
  EXPECT_NE(error_of(o).find("tol_stability"), std::string::npos);
  o = good;
  o.location_tol = 0.0;
  EXPECT_NE(error_of(o).find("location_tol"), std::string::npos);
  o = good;
  o.max_bisection_steps = 0;
  EXPECT_NE(error_of(o).find("max_bisection_steps"), std::string::npos);
  o = good;
  o.newton.max_iterations = 0;
  EXPECT_NE(error_of(o).find("newton"), std::string::npos);
  o = good;
  o.param_index = -1;
  EXPECT_NE(error_of(o).find("param_name"), std::string::npos);

  const VectorField field = MakeVectorField(FoldNormalForm{});
  const VectorXd one = VectorXd::Constant(1, 1.0);
  o = good;
  o.param_index = -1;
  o.param_name = "nope";
  try {
    ContinueEquilibria(field, X(1.0), one, o);
    ADD_FAILURE() << "no throw";
  } catch (const std::invalid_argument& ex) {
    EXPECT_NE(std::string(ex.what()).find("param_name"), std::string::npos);
  }
  o = good;
  o.param_index = 3;
  EXPECT_THROW(ContinueEquilibria(field, X(1.0), one, o), std::invalid_argument);
  o = good;
  o.p_max = 0.5;
  EXPECT_THROW(ContinueEquilibria(field, X(1.0), one, o), std::invalid_argument);  // start outside
  EXPECT_THROW(ContinueEquilibria(field, VectorXd::Zero(3), one, good), std::invalid_argument);
  o = good;
  o.ds_min = -1.0;
  EXPECT_THROW(ContinueEquilibria(field, X(1.0), one, o), std::invalid_argument);
  EXPECT_STREQ(ToString(ContinuationStatus::kReachedPMax), "reached_p_max");
  EXPECT_STREQ(ToString(PointType::kBranchPoint), "BP");
  EXPECT_STREQ(ToString(PointType::kNonsmooth), "NSM");
  EXPECT_STREQ(ToString(PointType::kFoldOfCycles), "LPC");
}

TEST(ContinueEquilibria, StopsWhereFieldIsUndefined) {
  const VectorField field = MakeVectorField(HalfDefined{});
  EquilibriumOptions o = Options(0, 0.1, 0.2);
  o.ds_min = 1e-6;
  const EquilibriumResult r =
      ContinueEquilibria(field, X(0.0), VectorXd::Constant(1, 0.0), o);
  EXPECT_EQ(r.status, ContinuationStatus::kUndefined) << r.message;
  EXPECT_FALSE(r.message.empty());
  const BranchPoint& last = r.branch.points.back();
  EXPECT_LE(last.param, 0.5);
  // Steps halve until they are below ds_min: the last point is within a few
  // ds_min of the edge of the domain (the step along t = (1, 1)/sqrt 2).
  EXPECT_GT(last.param, 0.5 - 1e-5);
  EXPECT_EQ(last.type, PointType::kEndPoint);

  // A start where it is undefined.
  EXPECT_EQ(ContinueEquilibria(field, X(0.0), VectorXd::Constant(1, 0.7), o).status,
            ContinuationStatus::kStartFailed);
}

TEST(ContinueEquilibria, ObserverCanStop) {
  const VectorField field = MakeVectorField(Monotone2d{});
  int calls = 0;
  ContinuationHooks hooks;
  hooks.observer = [&calls](const BranchPoint&) { return ++calls < 5; };
  EquilibriumOptions o = Options(0, 0.05, 0.1);
  const EquilibriumResult r =
      ContinueEquilibria(field, VectorXd::Zero(2), VectorXd::Constant(1, 0.0), o, hooks);
  EXPECT_EQ(r.status, ContinuationStatus::kObserverStopped);
  EXPECT_EQ(calls, 5);
  EXPECT_EQ(r.branch.points.size(), 5u);

  calls = 0;
  const EquilibriumResult both =
      ContinueEquilibriaBothWays(field, VectorXd::Zero(2), VectorXd::Constant(1, 0.0), o, hooks);
  EXPECT_EQ(both.status, ContinuationStatus::kObserverStopped);
  EXPECT_EQ(calls, 5);
}

TEST(ContinueEquilibria, MaxStepsAndStepTooSmall) {
  const VectorField field = MakeVectorField(Monotone2d{});
  EquilibriumOptions o = Options(0, 0.05, 0.1);
  o.max_steps = 7;
  const EquilibriumResult r =
      ContinueEquilibria(field, VectorXd::Zero(2), VectorXd::Constant(1, 0.0), o);
  EXPECT_EQ(r.status, ContinuationStatus::kMaxSteps);
  EXPECT_EQ(r.branch.points.size(), 8u);
  EXPECT_EQ(r.diagnostics.steps, 7);
  // A corrector that can never converge (zero iterations allowed beyond the
  // first with an impossible tolerance) shrinks the step below ds_min.
  o.newton.max_iterations = 1;
  o.newton.residual_abs_tol = 1e-300;
  o.newton.step_abs_tol = 0.0;
  o.newton.step_rel_tol = 0.0;
  o.newton.residual_rel_tol = 0.0;
  o.newton.residual_abs_tol = 1e-300;
  o.ds_min = 1e-3;
  const EquilibriumResult s =
      ContinueEquilibria(field, VectorXd::Constant(2, 0.0), VectorXd::Constant(1, 0.0), o);
  EXPECT_EQ(s.status, ContinuationStatus::kStepTooSmall) << s.message;
  EXPECT_NE(s.message.find("corrector failed"), std::string::npos) << s.message;
}

// ---------------------------------------------------------------------------
// Speed.

// 500 steps through both folds of a 5-D S-curve (its speed is measured in
// bench/continuation_scurve.cc, never here).
TEST(ContinueEquilibria, FiveHundredStepsOfFiveDimensionalSystemPassBothFolds) {
  const VectorField field = MakeVectorField(SCurveChain<5>{});
  // 500 steps of 0.01: arclength 5 from (-1.3, lambda = -1) passes both folds.
  EquilibriumOptions o = Options(0, 0.01, 0.01);
  o.max_steps = 500;
  VectorXd x0 = VectorXd::Zero(5);
  x0[0] = -1.3;
  const EquilibriumResult r = ContinueEquilibria(field, x0, VectorXd::Constant(1, -1.0), o);
  EXPECT_EQ(r.status, ContinuationStatus::kMaxSteps) << r.message;
  EXPECT_EQ(r.diagnostics.steps, 500);
  EXPECT_EQ(Specials(r.branch, PointType::kFold).size(), 2u);
}

}  // namespace
}  // namespace vbif

namespace vbif {
namespace {

// x' = (2 - lambda) x - 1 (plus a decoupled stable z): the equilibrium
// x = 1/(2 - lambda) escapes to infinity as lambda -> 2. With w = 1/x,
// lambda = 2 - w exactly, so the asymptote extrapolation is exact up to
// the corrector's accuracy.
struct Escape {
  static constexpr int kDim = 2, kNumParams = 1, kNumSwitching = 0;
  std::vector<VariableInfo> States() const { return {{"x", "1", ""}, {"z", "1", ""}}; }
  std::vector<VariableInfo> Params() const { return {{"lambda", "1", ""}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, 2>& x, const Vec<T, 1>& p, Vec<T, 2>* dx) const {
    (*dx)[0] = (2.0 - p[0]) * x[0] - 1.0;
    (*dx)[1] = -x[1];
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, 2>&, const Vec<T, 1>&, Vec<T, 0>*) const {}
};

TEST(ContinueEquilibria, EscapeToInfinityEndsWithSingularPointAtTheAsymptote) {
  const VectorField field = MakeVectorField(Escape{});
  EquilibriumOptions o = Options(0, 0.01, 1.0);
  o.escape_limit = 1e4;
  o.max_steps = 100000;
  const EquilibriumResult r =
      ContinueEquilibria(field, Eigen::Vector2d(1.0, 0.0), Eigen::VectorXd::Constant(1, 1.0), o);
  ASSERT_EQ(r.status, ContinuationStatus::kEscaped) << r.message;
  const auto sing = Specials(r.branch, PointType::kSingular);
  ASSERT_EQ(sing.size(), 1u);
  // The fit is exact for lambda = 2 - w; the points themselves are corrected
  // to ~1e-13 in residual, i.e. ~1e-9 in x at x ~ 1e4 (|df/dx| = 1/x).
  EXPECT_NEAR(sing[0]->values.at("asymptote"), 2.0, 1e-8);
  EXPECT_LE(sing[0]->param_lo, 2.0);
  EXPECT_GE(sing[0]->param_hi, sing[0]->param_lo);
  EXPECT_EQ(r.branch.points.back().type, PointType::kSingular);
}

}  // namespace
}  // namespace vbif
