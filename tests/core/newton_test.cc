#include "vbif/core/newton.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <stdexcept>
#include <string>

#include "vbif/core/eigen_instances.h"
#include "vbif/core/kinsol.h"

namespace vbif {
namespace {

// Gradient of the Rosenbrock function (1-x)^2 + 100 (y-x^2)^2; its only zero
// is the minimum (1, 1), its Jacobian the Hessian.
bool RosenbrockGradient(const Eigen::VectorXd& v, Eigen::VectorXd* f, Eigen::MatrixXd* jac) {
  const double x = v[0], y = v[1];
  f->resize(2);
  (*f)[0] = -2.0 * (1.0 - x) - 400.0 * x * (y - x * x);
  (*f)[1] = 200.0 * (y - x * x);
  if (jac) {
    jac->resize(2, 2);
    (*jac) << 2.0 - 400.0 * y + 1200.0 * x * x, -400.0 * x, -400.0 * x, 200.0;
  }
  return true;
}

// A linear system with a rank-one, inconsistent matrix.
bool SingularLinear(const Eigen::VectorXd& v, Eigen::VectorXd* f, Eigen::MatrixXd* jac) {
  f->resize(2);
  (*f) << v[0] + v[1] - 1.0, 2.0 * v[0] + 2.0 * v[1] - 3.0;
  if (jac) {
    jac->resize(2, 2);
    (*jac) << 1.0, 1.0, 2.0, 2.0;
  }
  return true;
}

// log(x) - 1 = 0, undefined for x <= 0; from x0 = 10 the first Newton step
// lands at x = -3.03.
bool LogMinusOne(const Eigen::VectorXd& v, Eigen::VectorXd* f, Eigen::MatrixXd* jac) {
  if (v[0] <= 0.0) return false;
  f->resize(1);
  (*f)[0] = std::log(v[0]) - 1.0;
  if (jac) {
    jac->resize(1, 1);
    (*jac)(0, 0) = 1.0 / v[0];
  }
  return true;
}

// A 3-D nonlinear system with the regular root (1, 1, 1) (det J = -8 there).
bool Nonlinear3d(const Eigen::VectorXd& v, Eigen::VectorXd* f, Eigen::MatrixXd* jac) {
  const double x = v[0], y = v[1], z = v[2];
  f->resize(3);
  (*f) << x * x + 2 * y * y + 3 * z * z - 6.0, x * y * z - 1.0,
      std::exp(x - 1.0) - y + std::sin(z - 1.0);
  if (jac) {
    jac->resize(3, 3);
    (*jac) << 2 * x, 4 * y, 6 * z,  //
        y * z, x * z, x * y,        //
        std::exp(x - 1.0), -1.0, std::cos(z - 1.0);
  }
  return true;
}

TEST(SolveNewton, ConvergesOnRosenbrockGradient) {
  // From the classic start the Newton steps along the curved valley first
  // increase ||F||: the monotone default stalls (ReportsMaxIterations), a
  // non-monotone window of 10 converges.
  NewtonOptions options;
  options.nonmonotone_window = 10;
  const NewtonResult r = SolveNewton(RosenbrockGradient, Eigen::Vector2d(-1.2, 1.0), options);
  ASSERT_EQ(r.status, NewtonStatus::kConverged) << r.message;
  // ||H^-1|| ~ 2.5 at (1, 1) times the 1e-10 residual tolerance, with margin.
  EXPECT_NEAR(r.x[0], 1.0, 1e-9);
  EXPECT_NEAR(r.x[1], 1.0, 1e-9);
  EXPECT_LE(r.residual_norm, 1e-10);
  EXPECT_GT(r.iterations, 1);
  EXPECT_EQ(static_cast<int>(r.residual_history.size()), r.iterations + 1);
}

TEST(SolveNewton, ReportsMaxIterations) {
  NewtonOptions options;  // monotone: creeps along the Rosenbrock valley
  options.max_iterations = 20;
  const NewtonResult r = SolveNewton(RosenbrockGradient, Eigen::Vector2d(-1.2, 1.0), options);
  EXPECT_EQ(r.status, NewtonStatus::kMaxIterations);
  EXPECT_EQ(r.iterations, 20);
  EXPECT_TRUE(std::isfinite(r.residual_norm));
}

TEST(SolveNewton, ReportsSingularJacobian) {
  const NewtonResult r = SolveNewton(SingularLinear, Eigen::Vector2d(0.3, 0.1));
  EXPECT_EQ(r.status, NewtonStatus::kSingularJacobian) << r.message;
  EXPECT_NE(r.message.find("singular"), std::string::npos);
}

TEST(SolveNewton, BacktracksOutOfUndefinedRegion) {
  const NewtonResult r = SolveNewton(LogMinusOne, Eigen::VectorXd::Constant(1, 10.0));
  ASSERT_EQ(r.status, NewtonStatus::kConverged) << r.message;
  // |f'(e)|^-1 = e times the 1e-10 residual tolerance.
  EXPECT_NEAR(r.x[0], std::exp(1.0), 3e-10);
  EXPECT_GE(r.backtracks, 1);
}

TEST(SolveNewton, ReportsUndefinedInitialPoint) {
  const NewtonResult r = SolveNewton(LogMinusOne, Eigen::VectorXd::Constant(1, -1.0));
  EXPECT_EQ(r.status, NewtonStatus::kUndefined);
  EXPECT_TRUE(std::isinf(r.residual_norm));
}

TEST(SolveNewton, UsesComponentScaling) {
  // Residuals of magnitude 1e6 and 1, unknowns of magnitude 1e-3 and 1.
  const ResidualFn scaled = [](const Eigen::VectorXd& v, Eigen::VectorXd* f, Eigen::MatrixXd* jac) {
    f->resize(2);
    (*f) << 1e9 * (v[0] * v[0] - 4e-6), v[1] - v[0] * 1e3;
    if (jac) {
      jac->resize(2, 2);
      (*jac) << 2e9 * v[0], 0.0, -1e3, 1.0;
    }
    return true;
  };
  NewtonOptions options;
  options.x_scale = Eigen::Vector2d(1e-3, 1.0);
  options.f_scale = Eigen::Vector2d(1e3, 1.0);
  const NewtonResult r = SolveNewton(scaled, Eigen::Vector2d(3e-3, 0.0), options);
  ASSERT_EQ(r.status, NewtonStatus::kConverged) << r.message;
  // Scaled residual <= 1e-10 on f_0 / 1e3, whose slope is 4e3: |dx_0| <= 2.5e-14;
  // then |dy| <= 1e-10 + 1e3 |dx_0|.
  EXPECT_NEAR(r.x[0], 2e-3, 1e-13);
  EXPECT_NEAR(r.x[1], 2.0, 2e-10);
}

TEST(NewtonOptions, IsValidNamesTheField) {
  NewtonOptions options;
  std::string error;
  EXPECT_TRUE(options.IsValid(&error));
  options.max_iterations = 0;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("max_iterations"), std::string::npos);
  try {
    SolveNewton(RosenbrockGradient, Eigen::Vector2d(0, 0), options);
    FAIL() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("max_iterations"), std::string::npos);
  }
  options = NewtonOptions();
  options.x_scale = Eigen::Vector3d(1, 1, 1);
  EXPECT_THROW(SolveNewton(RosenbrockGradient, Eigen::Vector2d(0, 0), options),
               std::invalid_argument);
}

TEST(SolveKinsol, AgreesWithNativeOn3dSystem) {
  const Eigen::Vector3d x0(1.4, 0.8, 1.2);
  const NewtonResult native = SolveNewton(Nonlinear3d, x0);
  const NewtonResult kinsol = SolveKinsol(Nonlinear3d, x0);
  ASSERT_EQ(native.status, NewtonStatus::kConverged) << native.message;
  ASSERT_EQ(kinsol.status, NewtonStatus::kConverged) << kinsol.message;
  // Both stop at ||F||_inf <= 1e-10 and ||J^-1|| = O(1) at (1, 1, 1).
  EXPECT_LE((native.x - kinsol.x).lpNorm<Eigen::Infinity>(), 1e-9);
  EXPECT_LE((kinsol.x - Eigen::Vector3d::Ones()).lpNorm<Eigen::Infinity>(), 1e-9);
  EXPECT_LE(kinsol.residual_norm, 1e-10);
  EXPECT_GT(kinsol.iterations, 0);
  EXPECT_GT(kinsol.jacobian_evaluations, 0);
}

TEST(SolveKinsol, RecoversFromUndefinedTrialPoint) {
  const NewtonResult r = SolveKinsol(LogMinusOne, Eigen::VectorXd::Constant(1, 10.0));
  ASSERT_EQ(r.status, NewtonStatus::kConverged) << r.message;
  EXPECT_NEAR(r.x[0], std::exp(1.0), 3e-10);  // e times the 1e-10 fnorm_tol
}

TEST(SolveKinsol, ReportsUndefinedInitialPoint) {
  const NewtonResult r = SolveKinsol(LogMinusOne, Eigen::VectorXd::Constant(1, -1.0));
  EXPECT_EQ(r.status, NewtonStatus::kUndefined) << r.message;
  EXPECT_NE(r.message.find("KIN_"), std::string::npos);
}

TEST(SolveKinsol, ReportsSingularJacobian) {
  const NewtonResult r = SolveKinsol(SingularLinear, Eigen::Vector2d(0.3, 0.1));
  EXPECT_EQ(r.status, NewtonStatus::kSingularJacobian) << r.message;
}

TEST(SolveKinsol, RethrowsResidualException) {
  const ResidualFn throwing = [](const Eigen::VectorXd&, Eigen::VectorXd*,
                                 Eigen::MatrixXd*) -> bool { throw std::runtime_error("boom"); };
  EXPECT_THROW(SolveKinsol(throwing, Eigen::Vector2d(0, 0)), std::runtime_error);
}

TEST(KinsolOptions, IsValidNamesTheField) {
  KinsolOptions options;
  options.fnorm_tol = -1.0;
  std::string error;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("fnorm_tol"), std::string::npos);
  EXPECT_THROW(SolveKinsol(Nonlinear3d, Eigen::Vector3d(1, 1, 1), options), std::invalid_argument);
}

// The full (n+k) x (n+k) matrix of a bordered system.
Eigen::MatrixXd Assemble(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b,
                         const Eigen::MatrixXd& c, const Eigen::MatrixXd& d) {
  Eigen::MatrixXd m(a.rows() + d.rows(), a.cols() + d.cols());
  m << a, b, c.transpose(), d;
  return m;
}

TEST(SolveBordered, BlockEliminationEqualsFullLu) {
  std::srand(7);
  const int n = 6, k = 2, m = 3;
  const Eigen::MatrixXd a = Eigen::MatrixXd::Random(n, n) + 4.0 * Eigen::MatrixXd::Identity(n, n);
  const Eigen::MatrixXd b = Eigen::MatrixXd::Random(n, k), c = Eigen::MatrixXd::Random(n, k);
  const Eigen::MatrixXd d = Eigen::MatrixXd::Random(k, k) + 3.0 * Eigen::MatrixXd::Identity(k, k);
  const Eigen::MatrixXd f = Eigen::MatrixXd::Random(n, m), g = Eigen::MatrixXd::Random(k, m);
  const BorderedSolution s = SolveBordered(a, b, c, d, f, g);
  ASSERT_TRUE(s.ok);
  EXPECT_FALSE(s.used_full_lu);
  Eigen::MatrixXd rhs(n + k, m);
  rhs << f, g;
  const Eigen::MatrixXd z = Assemble(a, b, c, d).fullPivLu().solve(rhs);
  // Condition numbers O(10) with O(1) data: agreement to a few hundred ulps.
  EXPECT_LE((s.x - z.topRows(n)).lpNorm<Eigen::Infinity>(), 1e-13);
  EXPECT_LE((s.y - z.bottomRows(k)).lpNorm<Eigen::Infinity>(), 1e-13);

  // The vector form.
  const BorderedVectorSolution v = SolveBordered(a, b.col(0), c.col(0), d(0, 0), f.col(0), g(0, 0));
  ASSERT_TRUE(v.ok);
  Eigen::VectorXd rv(n + 1);
  rv << f.col(0), g(0, 0);
  const Eigen::VectorXd zv =
      Assemble(a, b.col(0), c.col(0), d.topLeftCorner(1, 1)).fullPivLu().solve(rv);
  EXPECT_LE((v.x - zv.head(n)).lpNorm<Eigen::Infinity>(), 1e-13);  // as above
  EXPECT_NEAR(v.y, zv[n], 1e-13);
}

TEST(SolveBordered, FallsBackToFullLuWhenASingular) {
  // A singular (a fold: F_x has a null vector) but the bordered matrix is not.
  Eigen::MatrixXd a(2, 2);
  a << 1.0, 0.0, 0.0, 0.0;
  const Eigen::Vector2d b(0.0, 1.0), c(0.0, 1.0), f(1.0, 2.0);
  const BorderedVectorSolution s = SolveBordered(a, b, c, 0.0, f, 3.0);
  ASSERT_TRUE(s.ok);
  EXPECT_TRUE(s.used_full_lu);
  // [1 0 0; 0 0 1; 0 1 0] [x; y] = [1; 2; 3]: x = (1, 3), y = 2, exact in floating point.
  EXPECT_EQ(s.x[0], 1.0);
  EXPECT_EQ(s.x[1], 3.0);
  EXPECT_EQ(s.y, 2.0);
}

TEST(SolveBordered, ReportsSingularBorderedMatrix) {
  const Eigen::MatrixXd a = Eigen::MatrixXd::Identity(2, 2);
  const BorderedVectorSolution s = SolveBordered(a, Eigen::Vector2d(1, 1), Eigen::Vector2d(1, 1),
                                                 2.0, Eigen::Vector2d(1, 1), 1.0);
  EXPECT_FALSE(s.ok);  // last row = sum of the first two
}

TEST(SolveBordered, RejectsMismatchedSizes) {
  try {
    SolveBordered(Eigen::MatrixXd::Identity(2, 2), Eigen::MatrixXd::Ones(3, 1),
                  Eigen::MatrixXd::Ones(2, 1), Eigen::MatrixXd::Ones(1, 1),
                  Eigen::MatrixXd::Ones(2, 1), Eigen::MatrixXd::Ones(1, 1));
    FAIL() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("b is 3 x 1"), std::string::npos) << e.what();
  }
}

// F(x, lambda) = x^2 + lambda^2 - 1: a circle of solutions, folds at x = 0.
bool Circle(const Eigen::VectorXd& u, Eigen::VectorXd* f, Eigen::MatrixXd* jac) {
  f->resize(1);
  (*f)[0] = u[0] * u[0] + u[1] * u[1] - 1.0;
  if (jac) {
    jac->resize(1, 2);
    (*jac) << 2.0 * u[0], 2.0 * u[1];
  }
  return true;
}

TEST(SolveBorderedNewton, CorrectsOntoCircleAlongTangentPlane) {
  // From (0.6, 0.8) along the tangent (-0.8, 0.6) by ds = 0.1; the corrector
  // moves along the normal (0.6, 0.8): u = u_pred + alpha (0.6, 0.8) with
  // |u_pred|^2 + 2 alpha + alpha^2 = 1, |u_pred|^2 = 1.01.
  const Eigen::Vector2d t(-0.8, 0.6), u_pred(0.52, 0.86);
  NewtonOptions options;
  options.residual_abs_tol = 1e-14;  // O(1) data: roundoff level
  const NewtonResult r = SolveBorderedNewton(Circle, u_pred, t, u_pred, options);
  ASSERT_EQ(r.status, NewtonStatus::kConverged) << r.message;
  const double alpha = -1.0 + std::sqrt(0.99);
  // Well-conditioned 2x2 corrector at roundoff residual: error ~1e-15.
  EXPECT_NEAR(r.x[0], 0.52 + 0.6 * alpha, 1e-12);
  EXPECT_NEAR(r.x[1], 0.86 + 0.8 * alpha, 1e-12);
}

TEST(SolveBorderedNewton, PassesThroughFold) {
  // At the fold (0, 1) F_x = 0: block elimination is impossible, the full LU
  // is used; the tangent (1, 0) fixes x = 0 and Newton solves lambda^2 = 1.
  const Eigen::Vector2d t(1.0, 0.0), u_pred(0.0, 1.01);
  const NewtonResult r = SolveBorderedNewton(Circle, u_pred, t, u_pred);
  ASSERT_EQ(r.status, NewtonStatus::kConverged) << r.message;
  EXPECT_EQ(r.x[0], 0.0);
  EXPECT_NEAR(r.x[1], 1.0, 1e-10);  // |dF/dlambda|^-1 = 0.5 times the 1e-10 tolerance
}

TEST(SolveBorderedNewton, RejectsMismatchedTangent) {
  EXPECT_THROW(SolveBorderedNewton(Circle, Eigen::Vector2d(0, 1), Eigen::Vector3d(1, 0, 0),
                                   Eigen::Vector2d(0, 1)),
               std::invalid_argument);
}

}  // namespace
}  // namespace vbif
