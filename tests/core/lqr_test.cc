#include "vbif/core/lqr.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <stdexcept>

#include "vbif/core/eigen_instances.h"

namespace vbif {
namespace {

using Eigen::MatrixXd;

MatrixXd M(int r, int c, std::initializer_list<double> v) {
  MatrixXd m(r, c);
  auto it = v.begin();
  for (int i = 0; i < r; ++i)
    for (int j = 0; j < c; ++j) m(i, j) = *it++;
  return m;
}

// Scalar x' = a x + b u: P = r (a + sqrt(a^2 + b^2 q / r)) / b^2, K = -b P / r,
// closed loop a + b K = -sqrt(a^2 + b^2 q / r).
TEST(SolveLqr, ScalarClosedForm) {
  for (double a : {-2.0, 0.0, 0.7, 5.0}) {
    const double b = 1.3, q = 2.0, r = 0.5;
    const CareResult res = SolveLqr(M(1, 1, {a}), M(1, 1, {b}), M(1, 1, {q}), M(1, 1, {r}));
    ASSERT_EQ(res.status, CareStatus::kOk) << res.message;
    const double s = std::sqrt(a * a + b * b * q / r);
    const double p = r * (a + s) / (b * b);
    // The sign iteration plus Newton-Kleinman: P to roundoff (1e-14 relative).
    EXPECT_NEAR(res.p(0, 0), p, 1e-13 * p);
    EXPECT_NEAR(res.k(0, 0), -b * p / r, 1e-13 * b * p / r);
    EXPECT_NEAR(res.closed_loop_eigenvalues[0].real(), -s, 1e-13 * s);
    EXPECT_LT(res.residual, 1e-14);
  }
}

// Double integrator, Q = I, R = 1: P = [[sqrt 3, 1], [1, sqrt 3]], K = -[1, sqrt 3]
// (Anderson & Moore, Optimal Control, the classic example).
TEST(SolveLqr, DoubleIntegrator) {
  const CareResult res = SolveLqr(M(2, 2, {0, 1, 0, 0}), M(2, 1, {0, 1}), MatrixXd::Identity(2, 2),
                                  M(1, 1, {1}));
  ASSERT_EQ(res.status, CareStatus::kOk) << res.message;
  const double s3 = std::sqrt(3.0);
  EXPECT_NEAR(res.p(0, 0), s3, 1e-13);
  EXPECT_NEAR(res.p(0, 1), 1.0, 1e-13);
  EXPECT_NEAR(res.p(1, 0), 1.0, 1e-13);
  EXPECT_NEAR(res.p(1, 1), s3, 1e-13);
  EXPECT_NEAR(res.k(0, 0), -1.0, 1e-13);
  EXPECT_NEAR(res.k(0, 1), -s3, 1e-13);
  EXPECT_TRUE(res.controllability.controllable);
}

// An unstable 6 x 6 system with 2 inputs: the residual is at roundoff, the
// closed loop Hurwitz, and P equals the independent Hamiltonian-eigenvector
// solution P = X2 X1^{-1} (stable eigenvectors of H) computed here.
TEST(SolveLqr, MatchesHamiltonianEigenvectorSolution) {
  std::mt19937 gen(11);
  std::normal_distribution<double> nd;
  const int n = 6, m = 2;
  MatrixXd a(n, n), b(n, m), c(n, n);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) a(i, j) = nd(gen) + (i == j ? 0.8 : 0.0);
    for (int j = 0; j < m; ++j) b(i, j) = nd(gen);
    for (int j = 0; j < n; ++j) c(i, j) = nd(gen);
  }
  const MatrixXd q = c.transpose() * c + MatrixXd::Identity(n, n);
  const MatrixXd r = M(2, 2, {2.0, 0.3, 0.3, 0.5});
  const CareResult res = SolveLqr(a, b, q, r);
  ASSERT_EQ(res.status, CareStatus::kOk) << res.message;
  EXPECT_LT(res.residual, 1e-13);
  for (Eigen::Index i = 0; i < n; ++i) EXPECT_LT(res.closed_loop_eigenvalues[i].real(), 0.0);

  MatrixXd h(2 * n, 2 * n);
  const MatrixXd g = b * r.inverse() * b.transpose();
  h << a, -g, -q, -a.transpose();
  Eigen::EigenSolver<MatrixXd> es(h);
  Eigen::MatrixXcd x(2 * n, n);
  int k = 0;
  for (int i = 0; i < 2 * n; ++i)
    if (es.eigenvalues()[i].real() < 0.0) x.col(k++) = es.eigenvectors().col(i);
  ASSERT_EQ(k, n);
  const MatrixXd p_ref = (x.bottomRows(n) * x.topRows(n).inverse()).real();
  // Eigenvectors of a non-normal 12 x 12 matrix: ~1e-12 relative here.
  EXPECT_LT((res.p - p_ref).norm(), 1e-9 * p_ref.norm());
  EXPECT_LT((res.k + r.inverse() * b.transpose() * res.p).norm(), 1e-12 * res.k.norm());
}

TEST(SolveLqr, UnstabilizableModeIsAnErrorNotAGain) {
  // x1' = x1 (unstable, no input), x2' = -x2 + u.
  const CareResult res = SolveLqr(M(2, 2, {1, 0, 0, -1}), M(2, 1, {0, 1}),
                                  MatrixXd::Identity(2, 2), M(1, 1, {1}));
  EXPECT_EQ(res.status, CareStatus::kNotStabilizable);
  EXPECT_NE(res.message.find("not stabilizable"), std::string::npos) << res.message;
  EXPECT_EQ(res.k.size(), 0);
  ASSERT_EQ(res.controllability.uncontrollable_modes.size(), 1u);
  EXPECT_NEAR(res.controllability.uncontrollable_modes[0].real(), 1.0, 1e-14);
  // A stable uncontrollable mode is fine (stabilizable, not controllable).
  const CareResult ok = SolveLqr(M(2, 2, {-1, 0, 0, 1}), M(2, 1, {0, 1}),
                                 MatrixXd::Identity(2, 2), M(1, 1, {1}));
  EXPECT_EQ(ok.status, CareStatus::kOk) << ok.message;
  EXPECT_FALSE(ok.controllability.controllable);
  EXPECT_TRUE(ok.controllability.stabilizable);
  EXPECT_EQ(ok.controllability.rank, 1);
}

TEST(SolveLqr, UndetectableImaginaryModeHasNoStabilizingSolution) {
  // A = rotation (eigenvalues +-i), Q = 0: the Hamiltonian's eigenvalues are
  // +-i twice; no stabilizing solution exists.
  const CareResult res = SolveLqr(M(2, 2, {0, 1, -1, 0}), M(2, 1, {0, 1}), MatrixXd::Zero(2, 2),
                                  M(1, 1, {1}));
  EXPECT_NE(res.status, CareStatus::kOk);
  EXPECT_EQ(res.k.size(), 0);
  EXPECT_FALSE(res.message.empty());
}

TEST(SolveLqr, BadInputThrowsNamingTheArgument) {
  const MatrixXd a = MatrixXd::Identity(2, 2), b = M(2, 1, {0, 1});
  auto message = [&](const MatrixXd& aa, const MatrixXd& bb, const MatrixXd& q, const MatrixXd& r) {
    try {
      SolveLqr(aa, bb, q, r);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no exception");
  };
  EXPECT_EQ(message(a, b, MatrixXd::Identity(2, 2), M(1, 1, {-1})).substr(0, 2), "R:");
  EXPECT_EQ(message(a, b, M(2, 2, {1, 1, 0, 1}), M(1, 1, {1})).substr(0, 2), "Q:");
  EXPECT_EQ(message(a, b, M(2, 2, {1, 0, 0, -1}), M(1, 1, {1})).substr(0, 2), "Q:");
  EXPECT_EQ(message(a, M(3, 1, {0, 1, 0}), MatrixXd::Identity(2, 2), M(1, 1, {1})).substr(0, 2),
            "B:");
  EXPECT_EQ(message(M(2, 1, {1, 1}), b, MatrixXd::Identity(2, 2), M(1, 1, {1})).substr(0, 2), "A:");
}

}  // namespace
}  // namespace vbif
