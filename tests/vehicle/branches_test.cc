// Branches of 5-DoF steady states in Md (Fig 8): the cornering/donut branch
// with its Hopf point and two folds, the drifting branch with its singular
// point, and the states A, E, B, D of Section 4.3 on them.
#include <gtest/gtest.h>

#include <cmath>

#include "vbif/vehicle/branches.h"

namespace vbif::vehicle {
namespace {

constexpr double kDeg = M_PI / 180.0;

std::vector<const SpecialPoint*> Specials(const Branch& b, PointType t) {
  std::vector<const SpecialPoint*> v;
  for (const auto& sp : b.special_points)
    if (sp.type == t) v.push_back(&sp);
  return v;
}

class Fig8Gamma10 : public testing::Test {
 protected:
  static void SetUpTestSuite() {
    car_ = new SingleTrack5();
    const BranchStudyOptions o = DefaultStudy5();
    result_ = new BranchStudyResult(ContinueSteadyStates5(*car_, 10.0 * kDeg, o));
  }
  static void TearDownTestSuite() {
    delete result_;
    delete car_;
  }
  // The branch holding a state of the given type at Md.
  static const Branch* BranchWith(double md, SteadyType type, Eigen::VectorXd* x) {
    const SteadyResult sr = FindSteadyStates5(*car_, 10.0 * kDeg, md);
    const VectorField field = MakeVectorField(*car_);
    for (const SteadyState& s : sr.states) {
      if (s.type != type) continue;
      *x = s.x;
      for (const auto& run : result_->seeded.runs)
        // On the branch to 1e-8 (relative to 1 + |x|): Newton from the
        // branch's own interpolation lands on the MDBM state.
        if (SeedOnBranch(field, run.result.branch, s.x, Eigen::Vector2d(10.0 * kDeg, md), 1e-8))
          return &run.result.branch;
    }
    return nullptr;
  }
  static SingleTrack5* car_;
  static BranchStudyResult* result_;
};
SingleTrack5* Fig8Gamma10::car_ = nullptr;
BranchStudyResult* Fig8Gamma10::result_ = nullptr;

TEST_F(Fig8Gamma10, TwoBranchesCorneringDonutAndDrifting) {
  ASSERT_EQ(result_->seeded.runs.size(), 2u);
  Eigen::VectorXd x;
  const Branch* a = BranchWith(54.1, SteadyType::kCornering, &x);
  const Branch* d = BranchWith(696.7, SteadyType::kDonut, &x);
  const Branch* c = BranchWith(696.7, SteadyType::kDrifting, &x);
  ASSERT_NE(a, nullptr);
  EXPECT_EQ(a, d);  // the cornering state A and the donut D share a branch
  ASSERT_NE(c, nullptr);
  EXPECT_NE(c, a);
  // E (487.7 N m, just past the Hopf point) and B (541.5 N m, past the folds).
  EXPECT_EQ(BranchWith(487.7, SteadyType::kCornering, &x), a);
  EXPECT_EQ(BranchWith(541.5, SteadyType::kDonut, &x), a);
}

TEST_F(Fig8Gamma10, HopfThenTwoFoldsOnTheCorneringDonutBranch) {
  Eigen::VectorXd x;
  const Branch* b = BranchWith(54.1, SteadyType::kCornering, &x);
  ASSERT_NE(b, nullptr);
  const auto hb = Specials(*b, PointType::kHopf);
  ASSERT_EQ(hb.size(), 1u);
  EXPECT_EQ(hb[0]->status, SpecialPointStatus::kConverged) << hb[0]->message;
  // Supercritical at 10 deg as in the paper (Fig 9): l1 < 0.
  EXPECT_LT(hb[0]->values.at("l1"), 0.0);
  // The Hopf point precedes the paper's state E (487.7 N m), which is
  // already unstable, and lies near the maximum of v along the branch.
  EXPECT_LT(hb[0]->point.param, 487.7);
  EXPECT_GT(hb[0]->point.param, 480.0);
  EXPECT_EQ(hb[0]->delta_unstable, 2);
  // Located on the Hopf system: the critical pair is on the imaginary axis
  // to 1e-10 (LocateHopf verifies this before it reports convergence).
  // The reported frequency is that pair's imaginary part (the eigenvalues
  // come from an independent eigen-decomposition of J_x at the point).
  double min_re = 1e300, omega = 0.0;
  for (int i = 0; i < hb[0]->point.eigenvalues.size(); ++i) {
    const auto z = hb[0]->point.eigenvalues[i];
    if (std::abs(z.imag()) > 1e-6 && std::abs(z.real()) < min_re) {
      min_re = std::abs(z.real());
      omega = std::abs(z.imag());
    }
  }
  EXPECT_LT(min_re, 1e-10);
  EXPECT_NEAR(hb[0]->values.at("omega"), omega, 1e-8);
  double vmax = 0.0;
  for (const auto& p : b->points) vmax = std::max(vmax, p.x[0]);
  EXPECT_LT(vmax - hb[0]->point.x[0], 0.05 * vmax);
  const auto lp = Specials(*b, PointType::kFold);
  ASSERT_EQ(lp.size(), 2u);
  for (const auto* f : lp) EXPECT_GT(f->point.param, hb[0]->point.param);
  // The folds change the unstable count by one each, in opposite directions.
  EXPECT_EQ(lp[0]->delta_unstable + lp[1]->delta_unstable, 0);
  // The rear tire saturates between them: a nonsmooth event, with the
  // eigenvalues of the one-sided Jacobians. Model (20) is C^1 across the
  // adhesion ellipse (the sliding share rho^2 (3 - 2 rho) and (1 - rho)^2 have
  // zero slope at rho = 1), so J_x does not jump there: the one-sided
  // eigenvalues, taken 1e-7 (1 + |x|) ~ 4e-6 apart along the branch, agree to
  // O(that distance), far below 1e-4; only higher derivatives jump.
  const auto nsm = Specials(*b, PointType::kNonsmooth);
  ASSERT_FALSE(nsm.empty());
  EXPECT_EQ(nsm[0]->test_name, "adhesion_rear");
  ASSERT_EQ(nsm[0]->eigenvalues_before.size(), 5);
  ASSERT_EQ(nsm[0]->eigenvalues_after.size(), 5);
  EXPECT_LT((nsm[0]->eigenvalues_before - nsm[0]->eigenvalues_after).norm(), 1e-4);
}

TEST_F(Fig8Gamma10, DriftingBranchEndsAtItsSingularPointRightOfHopf) {
  Eigen::VectorXd x;
  const Branch* drift = BranchWith(696.7, SteadyType::kDrifting, &x);
  const Branch* main = BranchWith(54.1, SteadyType::kCornering, &x);
  ASSERT_NE(drift, nullptr);
  ASSERT_NE(main, nullptr);
  const auto sing = Specials(*drift, PointType::kSingular);
  ASSERT_EQ(sing.size(), 1u);
  const double asymptote = sing[0]->values.at("asymptote");
  // Section 4.2: the singular point lies right of the Hopf point.
  EXPECT_GT(asymptote, Specials(*main, PointType::kHopf)[0]->point.param);
  EXPECT_LT(asymptote, 696.7);
  // omega -> 0 while v grows without bound along the escape.
  const BranchPoint& end = sing[0]->point;
  EXPECT_GT(end.x[0], 100.0);
  EXPECT_LT(std::abs(end.x[2]), 0.05);
  for (const auto& p : drift->points) EXPECT_GT(p.n_unstable, 0);  // drifting is always unstable
}

}  // namespace
}  // namespace vbif::vehicle

namespace vbif::vehicle {
namespace {

// No branch jumping: with ds_max ten times the default (200 instead of 20 N m
// per unit arclength) the gamma = 10 deg study finds the same special points.
// Each is located to the engine's tolerance (1e-12 in arclength), so the two
// runs agree to far better than the 1e-6 N m asserted.
TEST(Fig8, LargeMaximumStepFindsTheSameSpecialPoints) {
  const SingleTrack5 car;
  const BranchStudyOptions small = DefaultStudy5();
  BranchStudyOptions large = DefaultStudy5();
  large.continuation.ds_max = 200.0;
  const BranchStudyResult a = ContinueSteadyStates5(car, 10.0 * M_PI / 180.0, small);
  const BranchStudyResult b = ContinueSteadyStates5(car, 10.0 * M_PI / 180.0, large);
  ASSERT_EQ(a.seeded.runs.size(), b.seeded.runs.size());
  for (size_t k = 0; k < a.seeded.runs.size(); ++k) {
    const auto& sa = a.seeded.runs[k].result.branch.special_points;
    const auto& sb = b.seeded.runs[k].result.branch.special_points;
    ASSERT_EQ(sa.size(), sb.size()) << "branch " << k;
    for (size_t i = 0; i < sa.size(); ++i) {
      EXPECT_EQ(sa[i].type, sb[i].type);
      if (sa[i].type == PointType::kSingular) {
        // An extrapolation from the last points, which depend on the steps.
        EXPECT_NEAR(sa[i].values.at("asymptote"), sb[i].values.at("asymptote"), 1e-3);
      } else {
        EXPECT_NEAR(sa[i].point.param, sb[i].point.param, 1e-6) << ToString(sa[i].type);
      }
    }
  }
}

}  // namespace
}  // namespace vbif::vehicle

namespace vbif::vehicle {
namespace {

// Section 4.3: the Hopf bifurcation is supercritical for gamma = 5 and 10 deg
// and subcritical for gamma = 15 deg (the sign of the first Lyapunov
// coefficient; 10 deg is asserted in Fig8Gamma10).
TEST(Fig8, HopfCriticalityChangesBetweenTenAndFifteenDegrees) {
  const SingleTrack5 car;
  for (double g : {5.0, 15.0}) {
    const BranchStudyResult r = ContinueSteadyStates5(car, g * M_PI / 180.0, DefaultStudy5());
    int hopf = 0;
    for (const auto& run : r.seeded.runs)
      for (const auto& sp : run.result.branch.special_points) {
        if (sp.type != PointType::kHopf) continue;
        ++hopf;
        ASSERT_EQ(sp.status, SpecialPointStatus::kConverged) << sp.message;
        if (g < 10.0) EXPECT_LT(sp.values.at("l1"), 0.0) << "gamma " << g;
        else EXPECT_GT(sp.values.at("l1"), 0.0) << "gamma " << g;
      }
    EXPECT_EQ(hopf, 1) << "gamma " << g;
  }
}

}  // namespace
}  // namespace vbif::vehicle

namespace vbif::vehicle {
namespace {

// The mirror symmetry behind BranchStudyOptions::use_mirror_symmetry is exact
// in floating point: f(S x; -gamma, Md) = S f(x; gamma, Md) bit for bit, with
// S = diag(1, -1, -1, 1, 1), at states in adhesion and in total sliding, and
// the Jacobians satisfy J(S x; -gamma) = S J(x; gamma) S.
TEST(Fig8Mirror, ModelIsExactlySymmetric) {
  const SingleTrack5 car;
  const VectorField field = MakeVectorField(car);
  const Eigen::VectorXd s = (Eigen::VectorXd(5) << 1, -1, -1, 1, 1).finished();
  int tested = 0;
  for (double g : {3.0, 10.0, 15.0, 27.0})
    for (double md : {1.0, 54.1, 487.7, 900.0})
      for (int k = 0; k < 25; ++k) {
        // Deterministic spread of states: slow and fast, both yaw directions,
        // small and large wheel slips.
        const double t = 0.37 * k;
        Eigen::VectorXd x(5);
        x << 0.5 + 1.3 * k, 4.0 * std::sin(3.1 * t), 1.5 * std::cos(2.3 * t),
            (0.5 + 1.3 * k) / 0.3 * (1.0 + 0.4 * std::sin(1.7 * t)),
            (0.5 + 1.3 * k) / 0.3 * (1.0 + 0.05 * std::cos(0.9 * t));
        const Eigen::VectorXd p = Eigen::Vector2d(g * kDeg, md);
        const Eigen::VectorXd pm = Eigen::Vector2d(-g * kDeg, md);
        Eigen::VectorXd f, fm;
        Eigen::MatrixXd j, jm;
        ASSERT_EQ(field.F(x, p, &f), EvalStatus::kOk);
        ASSERT_EQ(field.F(MirrorState5(x), pm, &fm), EvalStatus::kOk);
        for (int i = 0; i < 5; ++i) EXPECT_EQ(fm[i], s[i] * f[i]) << "row " << i;
        ASSERT_EQ(field.Jacobian(x, p, &f, &j), EvalStatus::kOk);
        ASSERT_EQ(field.Jacobian(MirrorState5(x), pm, &fm, &jm), EvalStatus::kOk);
        EXPECT_EQ((jm - s.asDiagonal() * j * s.asDiagonal()).cwiseAbs().maxCoeff(), 0.0);
        ++tested;
      }
  EXPECT_EQ(tested, 400);
}

// The mirrored gamma = 10 deg study: every branch point and special point is
// an equilibrium at gamma = -10 deg to round-off, and it agrees with the study
// computed directly at -10 deg (same branches, same special points).
TEST(Fig8Mirror, MirroredStudyMatchesTheDirectStudy) {
  const SingleTrack5 car;
  const VectorField field = MakeVectorField(car);
  BranchStudyOptions o = DefaultStudy5();
  o.use_mirror_symmetry = true;
  const BranchStudies both = ContinueSteadyStates5(car, {10.0 * kDeg, -10.0 * kDeg}, o);
  ASSERT_EQ(both.studies.size(), 2u);
  EXPECT_FALSE(both.studies[0].mirrored);
  EXPECT_TRUE(both.studies[1].mirrored);
  EXPECT_EQ(both.searches, o.seeds);
  const BranchStudyResult& m = both.studies[1];
  Eigen::VectorXd f;
  for (const auto& run : m.seeded.runs) {
    for (const BranchPoint& pt : run.result.branch.points) {
      ASSERT_DOUBLE_EQ(pt.params[0], -10.0 * kDeg);
      ASSERT_EQ(field.F(pt.x, pt.params, &f), EvalStatus::kOk);
      EXPECT_LE(f.cwiseAbs().maxCoeff(), 1e-8 * (1.0 + pt.x.cwiseAbs().maxCoeff()))
          << "Md " << pt.param;
    }
  }
  const BranchStudyResult direct = ContinueSteadyStates5(car, -10.0 * kDeg, DefaultStudy5());
  ASSERT_EQ(direct.seeded.runs.size(), m.seeded.runs.size());
  for (size_t k = 0; k < m.seeded.runs.size(); ++k) {
    const auto& sm = m.seeded.runs[k].result.branch.special_points;
    const auto& sd = direct.seeded.runs[k].result.branch.special_points;
    ASSERT_EQ(sm.size(), sd.size()) << "branch " << k;
    for (size_t i = 0; i < sm.size(); ++i) {
      EXPECT_EQ(sm[i].type, sd[i].type);
      EXPECT_EQ(sm[i].n_unstable_before, sd[i].n_unstable_before);
      EXPECT_EQ(sm[i].n_unstable_after, sd[i].n_unstable_after);
      if (sm[i].type == PointType::kSingular) {
        EXPECT_NEAR(sm[i].values.at("asymptote"), sd[i].values.at("asymptote"), 1e-3);
      } else {
        EXPECT_NEAR(sm[i].point.param, sd[i].point.param, 1e-6) << ToString(sm[i].type);
        EXPECT_LE((sm[i].point.x - sd[i].point.x).cwiseAbs().maxCoeff(), 1e-6)
            << ToString(sm[i].type);
      }
    }
  }
}

}  // namespace
}  // namespace vbif::vehicle
