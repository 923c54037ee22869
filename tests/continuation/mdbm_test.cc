#include "vbif/continuation/mdbm.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <vector>

#include "vbif/core/kinsol.h"
#include "vbif/core/model.h"
#include "vbif/core/vector_field.h"

namespace vbif {
namespace {

using Eigen::Ref;
using Eigen::VectorXd;

// A test problem: f for the grid and the same f with its Jacobian for Newton.
struct Problem {
  MdbmFunction f;
  ResidualFn residual;
};

// Builds both callbacks from one generic lambda `eval(x, f, jac_or_null)`.
template <class Eval>
Problem MakeProblem(int n, Eval eval) {
  Problem p;
  p.f = [n, eval](Ref<const VectorXd> x, Ref<VectorXd> f) {
    Eigen::VectorXd xv = x, fv(n);
    if (!eval(xv, &fv, nullptr)) return false;
    f = fv;
    return true;
  };
  p.residual = [n, eval](const VectorXd& x, VectorXd* f, Eigen::MatrixXd* jac) {
    f->resize(n);
    if (jac) jac->setZero(n, n);
    return eval(x, f, jac);
  };
  return p;
}

MdbmOptions Box(const VectorXd& lower, const VectorXd& upper, int grid, int refinements) {
  MdbmOptions o;
  o.lower = lower;
  o.upper = upper;
  o.grid_points = {grid};
  o.refinements = refinements;
  // O(1) roots with well-conditioned Jacobians: a 1e-13 residual means an
  // error of about 1e-13, below the 1e-12 the tests check.
  o.newton.residual_abs_tol = 1e-13;
  return o;
}

// Each expected root matched by exactly one found root within tol.
void ExpectRoots(const MdbmResult& r, const std::vector<VectorXd>& expected, double tol) {
  ASSERT_EQ(r.status, MdbmStatus::kOk) << r.message;
  ASSERT_EQ(r.roots.size(), expected.size()) << r.message;
  std::vector<bool> used(r.roots.size(), false);
  for (const VectorXd& e : expected) {
    int match = -1;
    for (size_t i = 0; i < r.roots.size(); ++i)
      if (!used[i] && (r.roots[i].x - e).lpNorm<Eigen::Infinity>() <= tol)
        match = static_cast<int>(i);
    ASSERT_GE(match, 0) << "expected root not found: " << e.transpose();
    used[match] = true;
    EXPECT_TRUE(r.roots[match].polished);
  }
}

void ExpectSortedLexicographically(const MdbmResult& r) {
  for (size_t i = 1; i < r.roots.size(); ++i) {
    const VectorXd& a = r.roots[i - 1].x;
    const VectorXd& b = r.roots[i].x;
    EXPECT_TRUE(
        std::lexicographical_compare(a.data(), a.data() + a.size(), b.data(), b.data() + b.size()));
  }
}

TEST(FindRootsMdbm, FindsThreeRootsIn1d) {
  // cos(3x) on [0, 3]: roots pi/6, pi/2, 5pi/6.
  const Problem p = MakeProblem(1, [](const VectorXd& x, VectorXd* f, Eigen::MatrixXd* j) {
    (*f)[0] = std::cos(3 * x[0]);
    if (j) (*j)(0, 0) = -3 * std::sin(3 * x[0]);
    return true;
  });
  const MdbmResult r =
      FindRootsMdbm(p.f, p.residual, Box(VectorXd::Zero(1), VectorXd::Constant(1, 3.0), 10, 3));
  const double pi = std::acos(-1.0);
  ExpectRoots(r,
              {VectorXd::Constant(1, pi / 6), VectorXd::Constant(1, pi / 2),
               VectorXd::Constant(1, 5 * pi / 6)},
              1e-12);  // |f'| = 3: error = residual / 3
}

TEST(FindRootsMdbm, CircleAndLineHaveExactlyTwoRoots) {
  const Problem p = MakeProblem(2, [](const VectorXd& v, VectorXd* f, Eigen::MatrixXd* j) {
    (*f) << v[0] * v[0] + v[1] * v[1] - 1.0, v[1] - 0.3 * v[0] - 0.1;
    if (j) (*j) << 2 * v[0], 2 * v[1], -0.3, 1.0;
    return true;
  });
  const MdbmResult r = FindRootsMdbm(
      p.f, p.residual, Box(Eigen::Vector2d(-2.0, -1.9), Eigen::Vector2d(2.1, 2.0), 12, 3));
  // y = 0.3 x + 0.1 in the circle: 1.09 x^2 + 0.06 x - 0.99 = 0.
  const double disc = std::sqrt(0.06 * 0.06 + 4 * 1.09 * 0.99);
  const double x1 = (-0.06 - disc) / 2.18, x2 = (-0.06 + disc) / 2.18;
  ExpectRoots(r, {Eigen::Vector2d(x1, 0.3 * x1 + 0.1), Eigen::Vector2d(x2, 0.3 * x2 + 0.1)},
              1e-12);  // see Box(): residual 1e-13, transversal intersection
  EXPECT_LT(r.roots[0].x[0], r.roots[1].x[0]);
  for (const MdbmRoot& root : r.roots) {
    EXPECT_LE(root.residual_norm, 1e-13);
    EXPECT_TRUE((root.cell_lower.array() <= root.cell_upper.array()).all());
    EXPECT_GE(root.group_size, 1);
  }
}

TEST(FindRootsMdbm, FindsTwelveRootsOfSeparable3dPolynomial) {
  // x^2 - 1, y^2 - 4, z^3 - z: 2 x 2 x 3 roots; the box avoids roots on nodes.
  const Problem p = MakeProblem(3, [](const VectorXd& v, VectorXd* f, Eigen::MatrixXd* j) {
    (*f) << v[0] * v[0] - 1.0, v[1] * v[1] - 4.0, v[2] * v[2] * v[2] - v[2];
    if (j) j->diagonal() << 2 * v[0], 2 * v[1], 3 * v[2] * v[2] - 1.0;
    return true;
  });
  const MdbmResult r =
      FindRootsMdbm(p.f, p.residual,
                    Box(Eigen::Vector3d(-1.7, -2.6, -1.45), Eigen::Vector3d(1.9, 2.3, 1.3), 9, 3));
  std::vector<VectorXd> expected;
  for (double x : {-1.0, 1.0})
    for (double y : {-2.0, 2.0})
      for (double z : {-1.0, 0.0, 1.0}) expected.push_back(Eigen::Vector3d(x, y, z));
  ExpectRoots(r, expected, 1e-12);  // see Box(): diagonal J with |J_ii| >= 1
  ExpectSortedLexicographically(r);
  EXPECT_EQ(r.diagnostics.candidates, 12);
  EXPECT_EQ(r.diagnostics.polish_failures, 0);
}

// x1^2 = 1, x2^2 = 1/4, x3 = x1 x2, x4^2 = 1 + x3: 8 roots.
Problem Coupled4d() {
  return MakeProblem(4, [](const VectorXd& v, VectorXd* f, Eigen::MatrixXd* j) {
    (*f) << v[0] * v[0] - 1.0, v[1] * v[1] - 0.25, v[2] - v[0] * v[1], v[3] * v[3] - 1.0 - v[2];
    if (j) {
      (*j)(0, 0) = 2 * v[0];
      (*j)(1, 1) = 2 * v[1];
      (*j)(2, 0) = -v[1];
      (*j)(2, 1) = -v[0];
      (*j)(2, 2) = 1.0;
      (*j)(3, 2) = -1.0;
      (*j)(3, 3) = 2 * v[3];
    }
    return true;
  });
}

std::vector<VectorXd> Coupled4dRoots() {
  std::vector<VectorXd> roots;
  for (double a : {-1.0, 1.0})
    for (double b : {-0.5, 0.5})
      for (double s : {-1.0, 1.0}) {
        Eigen::Vector4d v(a, b, a * b, s * std::sqrt(1.0 + a * b));
        roots.push_back(v);
      }
  return roots;
}

TEST(FindRootsMdbm, FindsEightRootsOfCoupled4dSystem) {
  // The grid function written directly (no allocation), as a model would be.
  const MdbmFunction f = [](Ref<const VectorXd> v, Ref<VectorXd> out) {
    out << v[0] * v[0] - 1.0, v[1] * v[1] - 0.25, v[2] - v[0] * v[1], v[3] * v[3] - 1.0 - v[2];
    return true;
  };
  const MdbmOptions o = Box(VectorXd::Constant(4, -1.6), VectorXd::Constant(4, 1.7), 16, 3);
  const MdbmResult r = FindRootsMdbm(f, Coupled4d().residual, o);
  ExpectRoots(r, Coupled4dRoots(), 1e-12);  // see Box(): triangular J, |J_ii| >= 1
  ExpectSortedLexicographically(r);
  std::printf(
      "[ bench    ] 4-D, 16^4 grid, depth 3: %lld evaluations, grid %.2f ms, polish %.2f ms, "
      "total %.2f ms, cells per level %lld %lld %lld %lld\n",
      static_cast<long long>(r.diagnostics.function_evaluations), 1e3 * r.diagnostics.grid_time,
      1e3 * r.diagnostics.polish_time, 1e3 * r.diagnostics.wall_time,
      static_cast<long long>(r.diagnostics.cells_per_level[0]),
      static_cast<long long>(r.diagnostics.cells_per_level[1]),
      static_cast<long long>(r.diagnostics.cells_per_level[2]),
      static_cast<long long>(r.diagnostics.cells_per_level[3]));
  // The 16^4 level-0 grid is evaluated once; refinement adds a small fraction.
  EXPECT_GE(r.diagnostics.function_evaluations, 65536);
  EXPECT_LE(r.diagnostics.function_evaluations, 65536 + 20000);
}

TEST(FindRootsMdbm, FindsEightRootsOfCoupled5dSystem) {
  // x1^2 = 0.64, x2^2 = 1 - x1, x3 = x1 x2, x4^2 = 1/4, x5 = 0.1 x1 - x3 x4.
  const Problem p = MakeProblem(5, [](const VectorXd& v, VectorXd* f, Eigen::MatrixXd* j) {
    (*f) << v[0] * v[0] - 0.64, v[1] * v[1] + v[0] - 1.0, v[2] - v[0] * v[1], v[3] * v[3] - 0.25,
        v[4] + v[2] * v[3] - 0.1 * v[0];
    if (j) {
      (*j)(0, 0) = 2 * v[0];
      (*j)(1, 0) = 1.0;
      (*j)(1, 1) = 2 * v[1];
      (*j)(2, 0) = -v[1];
      (*j)(2, 1) = -v[0];
      (*j)(2, 2) = 1.0;
      (*j)(3, 3) = 2 * v[3];
      (*j)(4, 0) = -0.1;
      (*j)(4, 2) = v[3];
      (*j)(4, 3) = v[2];
      (*j)(4, 4) = 1.0;
    }
    return true;
  });
  std::vector<VectorXd> expected;
  for (double a : {-0.8, 0.8})
    for (double sb : {-1.0, 1.0})
      for (double d : {-0.5, 0.5}) {
        const double b = sb * std::sqrt(1.0 - a), c = a * b;
        VectorXd v(5);
        v << a, b, c, d, 0.1 * a - c * d;
        expected.push_back(v);
      }
  const MdbmResult r = FindRootsMdbm(
      p.f, p.residual, Box(VectorXd::Constant(5, -1.55), VectorXd::Constant(5, 1.5), 9, 3));
  ExpectRoots(r, expected, 1e-12);  // see Box(): triangular J, |J_ii| >= 0.9
  ExpectSortedLexicographically(r);
}

TEST(FindRootsMdbm, FindsRootOnGridNode) {
  // Box [-2, 2]^2 with 5 nodes per axis: the root (0, 0) is a node, where both
  // components vanish; the four cells around it are kept and form one group.
  // (The other root, y = -50, is outside.)
  const Problem p = MakeProblem(2, [](const VectorXd& v, VectorXd* f, Eigen::MatrixXd* j) {
    (*f) << v[0] + 0.1 * v[1] * v[1], v[1] - 0.2 * v[0];
    if (j) (*j) << 1.0, 0.2 * v[1], -0.2, 1.0;
    return true;
  });
  const MdbmResult r =
      FindRootsMdbm(p.f, p.residual, Box(Eigen::Vector2d(-2, -2), Eigen::Vector2d(2, 2), 5, 2));
  ASSERT_EQ(r.roots.size(), 1u) << r.message;
  EXPECT_EQ(r.diagnostics.cells_per_level, (std::vector<std::int64_t>{4, 4, 4}));
  EXPECT_EQ(r.diagnostics.candidates, 1);
  EXPECT_EQ(r.roots[0].group_size, 4);  // the four finest cells around the node
  EXPECT_LE(r.roots[0].x.lpNorm<Eigen::Infinity>(), 1e-12);  // see Box(): J ~ I
}

TEST(FindRootsMdbm, ReturnsEmptyWhenThereAreNoRoots) {
  const Problem p = MakeProblem(2, [](const VectorXd& v, VectorXd* f, Eigen::MatrixXd* j) {
    (*f) << v[0] * v[0] + v[1] * v[1] + 0.5, v[0] - v[1];
    if (j) (*j) << 2 * v[0], 2 * v[1], 1.0, -1.0;
    return true;
  });
  const MdbmResult r =
      FindRootsMdbm(p.f, p.residual, Box(Eigen::Vector2d(-1, -1), Eigen::Vector2d(1, 1), 10, 3));
  EXPECT_EQ(r.status, MdbmStatus::kOk);
  EXPECT_TRUE(r.roots.empty());
  EXPECT_EQ(r.diagnostics.candidates, 0);
  EXPECT_EQ(r.diagnostics.function_evaluations, 100);  // the level-0 grid only
}

TEST(FindRootsMdbm, FindsRootsNearAndOnTheBoxEdge) {
  // x = 0.9995 lies in the last finest cell (2.5e-4 box widths from the
  // edge), y = 1 on the upper face itself (a node row).
  const Problem p = MakeProblem(2, [](const VectorXd& v, VectorXd* f, Eigen::MatrixXd* j) {
    (*f) << (v[0] - 0.9995) * (v[0] + 0.26), (v[1] - 1.0) * (v[1] + 0.31);
    if (j) j->diagonal() << 2 * v[0] + 0.26 - 0.9995, 2 * v[1] + 0.31 - 1.0;
    return true;
  });
  const MdbmResult r =
      FindRootsMdbm(p.f, p.residual, Box(Eigen::Vector2d(-1, -1), Eigen::Vector2d(1, 1), 11, 3));
  ExpectRoots(r,
              {Eigen::Vector2d(-0.26, -0.31), Eigen::Vector2d(-0.26, 1.0),
               Eigen::Vector2d(0.9995, -0.31), Eigen::Vector2d(0.9995, 1.0)},
              1e-12);  // see Box(): |J_ii| >= 1.2
  EXPECT_EQ(r.diagnostics.outside_box, 0);
}

TEST(FindRootsMdbm, DropsRootsOutsideTheBoxUnlessAsked) {
  const Problem p = MakeProblem(1, [](const VectorXd& x, VectorXd* f, Eigen::MatrixXd* j) {
    (*f)[0] = x[0] - 0.3;
    if (j) (*j)(0, 0) = 1.0;
    return true;
  });
  // A polish that lands outside (e.g. a solver jumping to another root).
  const MdbmPolishFn outside = [](const VectorXd& x0) {
    NewtonResult nr;
    nr.status = NewtonStatus::kConverged;
    nr.x = x0 + VectorXd::Constant(1, 5.0);
    return nr;
  };
  MdbmOptions o = Box(VectorXd::Zero(1), VectorXd::Ones(1), 11, 2);
  MdbmResult r = FindRootsMdbm(p.f, outside, o);
  EXPECT_TRUE(r.roots.empty());
  EXPECT_EQ(r.diagnostics.outside_box, 1);
  o.drop_outside_box = false;
  r = FindRootsMdbm(p.f, outside, o);
  ASSERT_EQ(r.roots.size(), 1u);
  EXPECT_GT(r.roots[0].x[0], 5.0);
}

TEST(FindRootsMdbm, DropsFailedPolishesAfterASecondStart) {
  const MdbmFunction f = [](Ref<const VectorXd> x, Ref<VectorXd> out) {
    out[0] = x[0] * x[0] - 0.3;  // nonlinear: the fitted start is not the cell centre
    return true;
  };
  int calls = 0;
  const MdbmPolishFn failing = [&calls](const VectorXd& x0) {
    ++calls;
    NewtonResult nr;
    nr.status = NewtonStatus::kMaxIterations;
    nr.x = x0;
    return nr;
  };
  const MdbmResult r = FindRootsMdbm(f, failing, Box(VectorXd::Zero(1), VectorXd::Ones(1), 11, 2));
  EXPECT_EQ(r.status, MdbmStatus::kOk);
  EXPECT_TRUE(r.roots.empty());
  EXPECT_EQ(r.diagnostics.candidates, 1);
  EXPECT_EQ(r.diagnostics.polish_failures, 1);
  EXPECT_EQ(calls, 2);  // the affine estimate, then the cell centre
}

TEST(FindRootsMdbm, DeduplicatesPolishedRoots) {
  // cos(3x) on [0, 3] has three groups; a polish sending all of them to within
  // 1e-9 box widths of one point leaves one root, then three with a smaller tol.
  const Problem p = MakeProblem(1, [](const VectorXd& x, VectorXd* f, Eigen::MatrixXd* j) {
    (*f)[0] = std::cos(3 * x[0]);
    if (j) (*j)(0, 0) = -3 * std::sin(3 * x[0]);
    return true;
  });
  const MdbmPolishFn collapse = [](const VectorXd& x0) {
    NewtonResult nr;
    nr.status = NewtonStatus::kConverged;
    nr.x = VectorXd::Constant(1, 1.0 + 1e-9 * std::floor(x0[0]));  // 1, 1, 1 + 2e-9
    return nr;
  };
  MdbmOptions o = Box(VectorXd::Zero(1), VectorXd::Constant(1, 3.0), 10, 3);
  MdbmResult r = FindRootsMdbm(p.f, collapse, o);
  EXPECT_EQ(r.diagnostics.candidates, 3);
  EXPECT_EQ(r.roots.size(), 1u);
  EXPECT_EQ(r.diagnostics.duplicates, 2);
  o.dedup_tol = 5e-10;  // 1e-9 / 3 box widths: duplicate; 2e-9 / 3: distinct
  r = FindRootsMdbm(p.f, collapse, o);
  EXPECT_EQ(r.roots.size(), 2u);
  EXPECT_EQ(r.diagnostics.duplicates, 1);
}

TEST(FindRootsMdbm, CountsEvaluationsExactly) {
  // f = x - a (component-wise) with a off every node: level 0 evaluates N^n
  // nodes, and each level refines one cell, adding 3^n - 2^n new nodes.
  for (int n = 1; n <= 3; ++n) {
    const VectorXd a = VectorXd::LinSpaced(n, 0.3141, 0.7183);
    const MdbmFunction f = [a](Ref<const VectorXd> x, Ref<VectorXd> out) {
      out = x - a;
      return true;
    };
    const int grid = 7, k = 3;
    MdbmOptions o = Box(VectorXd::Zero(n), VectorXd::Ones(n), grid, k);
    const MdbmResult r = FindRootsMdbm(f, MdbmPolishFn{}, o);
    const long long level0 = std::llround(std::pow(grid, n));
    const long long per_level = std::llround(std::pow(3, n) - std::pow(2, n));
    EXPECT_EQ(r.diagnostics.function_evaluations, level0 + k * per_level) << "n = " << n;
    EXPECT_EQ(r.diagnostics.cells_per_level, std::vector<std::int64_t>(k + 1, 1)) << "n = " << n;
    ASSERT_EQ(r.roots.size(), 1u);
    EXPECT_FALSE(r.roots[0].polished);
    EXPECT_EQ(r.diagnostics.candidate_evaluations, 1);
    // The affine fit is exact for an affine f.
    EXPECT_LE((r.roots[0].x - a).lpNorm<Eigen::Infinity>(), 1e-14) << "n = " << n;
  }
}

TEST(FindRootsMdbm, OrderIsDeterministic) {
  const Problem p = Coupled4d();
  const MdbmOptions o = Box(VectorXd::Constant(4, -1.6), VectorXd::Constant(4, 1.7), 10, 3);
  const MdbmResult a = FindRootsMdbm(p.f, p.residual, o);
  const MdbmResult b = FindRootsMdbm(p.f, p.residual, o);
  ASSERT_EQ(a.roots.size(), 8u);
  ASSERT_EQ(a.roots.size(), b.roots.size());
  for (size_t i = 0; i < a.roots.size(); ++i) EXPECT_EQ(a.roots[i].x, b.roots[i].x);  // bitwise
  EXPECT_EQ(a.diagnostics.function_evaluations, b.diagnostics.function_evaluations);
  ExpectSortedLexicographically(a);
}

TEST(FindRootsMdbm, SkipsUndefinedCorners) {
  // log(x) is undefined on the face x = 0 and for x < 0; the root is (0.3, 0.6).
  const Problem p = MakeProblem(2, [](const VectorXd& v, VectorXd* f, Eigen::MatrixXd* j) {
    if (v[0] <= 0.0) return false;
    (*f) << std::log(v[0]) - std::log(0.3), v[1] - 0.6;
    if (j) (*j) << 1.0 / v[0], 0.0, 0.0, 1.0;
    return true;
  });
  const MdbmResult r = FindRootsMdbm(
      p.f, p.residual, Box(Eigen::Vector2d(-0.5, 0.0), Eigen::Vector2d(1.0, 1.0), 16, 3));
  ExpectRoots(r, {Eigen::Vector2d(0.3, 0.6)}, 1e-12);  // see Box(): |J_00| = 3.3
  EXPECT_GT(r.diagnostics.undefined_evaluations, 0);
  EXPECT_EQ(r.diagnostics.cells_with_undefined_corners, 0);  // defined corners exclude them
}

TEST(FindRootsMdbm, KeepsCellWhoseDefinedCornersBracket) {
  // f undefined at one corner of the only bracketing cell: still found.
  const Problem p = MakeProblem(2, [](const VectorXd& v, VectorXd* f, Eigen::MatrixXd* j) {
    if (std::abs(v[0] - 0.4) < 1e-12 && std::abs(v[1] - 0.4) < 1e-12) return false;
    (*f) << v[0] - 0.35, v[1] - 0.35;
    if (j) j->setIdentity();
    return true;
  });
  const MdbmResult r =
      FindRootsMdbm(p.f, p.residual, Box(Eigen::Vector2d(0, 0), Eigen::Vector2d(1, 1), 11, 2));
  ExpectRoots(r, {Eigen::Vector2d(0.35, 0.35)}, 1e-12);  // linear f: Newton is exact
  EXPECT_EQ(r.diagnostics.undefined_evaluations, 1);
  EXPECT_GE(r.diagnostics.cells_with_undefined_corners, 1);
}

TEST(FindRootsMdbm, GuardsReportTooManyCells) {
  // f1 = f2 = x - y: a whole diagonal of roots keeps ~grid cells per level.
  const MdbmFunction f = [](Ref<const VectorXd> x, Ref<VectorXd> out) {
    out[0] = out[1] = x[0] - x[1] + 1e-3;
    return true;
  };
  MdbmOptions o = Box(Eigen::Vector2d(0, 0), Eigen::Vector2d(1, 1), 50, 6);
  o.max_cells = 200;
  MdbmResult r = FindRootsMdbm(f, MdbmPolishFn{}, o);
  EXPECT_EQ(r.status, MdbmStatus::kTooManyCells);
  EXPECT_TRUE(r.roots.empty());
  EXPECT_NE(r.message.find("max_cells"), std::string::npos);
  o.max_cells = 1'000'000;
  o.max_evaluations = 3000;  // level 0 takes 2500, the diagonal needs many more
  r = FindRootsMdbm(f, MdbmPolishFn{}, o);
  EXPECT_EQ(r.status, MdbmStatus::kTooManyCells);
  EXPECT_NE(r.message.find("max_evaluations"), std::string::npos);
  EXPECT_LE(r.diagnostics.function_evaluations, 3000 + 9);  // stops after the cell (3^2 nodes)
  o.max_evaluations = 50'000'000;
  o.max_grid_nodes = 100;  // 50^2 = 2500 nodes
  r = FindRootsMdbm(f, MdbmPolishFn{}, o);
  EXPECT_EQ(r.status, MdbmStatus::kTooManyCells);
  EXPECT_EQ(r.diagnostics.function_evaluations, 0);
  EXPECT_NE(r.message.find("max_grid_nodes"), std::string::npos);
}

TEST(MdbmOptions, InvalidBoxThrowsNamingTheDimension) {
  const MdbmFunction f = [](Ref<const VectorXd> x, Ref<VectorXd> out) {
    out = x;
    return true;
  };
  auto message = [&](const MdbmOptions& o) -> std::string {
    try {
      FindRootsMdbm(f, MdbmPolishFn{}, o);
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "no exception";
  };
  MdbmOptions o = Box(Eigen::Vector3d(0, 1, 0), Eigen::Vector3d(1, 1, 1), 5, 1);
  EXPECT_NE(message(o).find("dimension 1"), std::string::npos) << message(o);
  o.upper = Eigen::Vector3d(1, 2, std::nan(""));
  EXPECT_NE(message(o).find("dimension 2"), std::string::npos) << message(o);
  o.upper = Eigen::Vector3d(1, 2, 1);
  o.lower = Eigen::Vector3d(2, 1, 0);
  EXPECT_NE(message(o).find("dimension 0"), std::string::npos) << message(o);
  o.lower = Eigen::Vector2d(0, 0);
  EXPECT_NE(message(o).find("upper has size 3"), std::string::npos) << message(o);
  o.lower = VectorXd();
  o.upper = VectorXd();
  EXPECT_NE(message(o).find("lower is empty"), std::string::npos) << message(o);
  o = Box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1), 5, 1);
  o.grid_points = {5, 1, 5};
  EXPECT_NE(message(o).find("grid_points[1]"), std::string::npos) << message(o);
  o.grid_points = {5, 5};
  EXPECT_NE(message(o).find("grid_points has 2 entries"), std::string::npos) << message(o);
}

TEST(FindRootsMdbm, AcceptsKinsolAsPolish) {
  const Problem p = Coupled4d();
  const MdbmPolishFn kinsol = [&](const VectorXd& x0) {
    KinsolOptions ko;
    ko.fnorm_tol = 1e-13;  // as Box()
    return SolveKinsol(p.residual, x0, ko);
  };
  const MdbmResult r = FindRootsMdbm(
      p.f, kinsol, Box(VectorXd::Constant(4, -1.6), VectorXd::Constant(4, 1.7), 10, 3));
  ExpectRoots(r, Coupled4dRoots(), 1e-12);  // see Box()
}

// x' = y, y' = x - x^3 - c y: a saddle at 0 and two stable foci at (+-1, 0).
struct Duffing {
  static constexpr int kDim = 2, kNumParams = 1, kNumSwitching = 0;
  std::vector<VariableInfo> States() const { return {{"x", "1", ""}, {"y", "1", ""}}; }
  std::vector<VariableInfo> Params() const { return {{"c", "1", "damping"}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, 2>& x, const Vec<T, 1>& p, Vec<T, 2>* dx) const {
    (*dx)[0] = x[1];
    (*dx)[1] = x[0] - x[0] * x[0] * x[0] - p[0] * x[1];
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, 2>&, const Vec<T, 1>&, Vec<T, 0>*) const {}
};

TEST(FindRootsMdbm, FindsEquilibriaOfVectorFieldWithStability) {
  const VectorField field = MakeVectorField(Duffing{});
  const MdbmOptions o = Box(Eigen::Vector2d(-1.6, -1.0), Eigen::Vector2d(1.7, 1.1), 11, 3);
  const MdbmResult r = FindRootsMdbm(field, VectorXd::Constant(1, 0.2), o);
  ExpectRoots(r, {Eigen::Vector2d(-1, 0), Eigen::Vector2d(0, 0), Eigen::Vector2d(1, 0)},
              1e-12);  // see Box()
  EXPECT_EQ(r.roots[0].num_unstable, 0);
  EXPECT_EQ(r.roots[1].num_unstable, 1);  // saddle
  EXPECT_EQ(r.roots[2].num_unstable, 0);
  EXPECT_EQ(r.roots[1].eigenvalues.size(), 2);
  EXPECT_THROW(FindRootsMdbm(field, VectorXd::Zero(2), o), std::invalid_argument);
}

}  // namespace
}  // namespace vbif
