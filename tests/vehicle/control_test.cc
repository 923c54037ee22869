// LQR design at the unstable steady states C (drifting) and D (donut) of
// gamma = 10 deg, Md = 696.7 N m (Section 5, eq 41).
#include "vbif/vehicle/control.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "vbif/core/eigen_instances.h"
#include "vbif/vehicle/steady_state.h"

namespace vbif::vehicle {
namespace {

constexpr double kGamma = 10.0 * M_PI / 180.0, kMd = 696.7;

// The published gains of eq (41), rows (gamma, Md), columns (v, sigma,
// omega, Omega_r, Omega_f).
Eigen::MatrixXd PublishedK(SteadyType type) {
  Eigen::MatrixXd k(2, 5);
  if (type == SteadyType::kDrifting)
    k << -3.2418, 2.0429, -7.9585, -0.0197, -1.1311, -0.2272, -0.1002, 0.2201, -0.0315, -0.0023;
  else
    k << 2.1612, 5.2897, -13.0428, 0.1002, 0.9900, -0.2204, 0.0926, -0.3553, -0.0235, -0.0023;
  return k;
}

const SteadyState& StateOfType(const SteadyResult& r, SteadyType type) {
  for (const SteadyState& s : r.states)
    if (s.type == type) return s;
  ADD_FAILURE() << "no " << ToString(type) << " state";
  return r.states.front();
}

// The LQR cost matrix of any stabilizing gain K: (A + B K)^T X + X (A + B K)
// = -(Q + K^T R K), so that J(x0) = x0^T X x0 (Kronecker solve, n = 5).
Eigen::MatrixXd CostMatrix(const Linearization5& lin, const Eigen::MatrixXd& k) {
  const Eigen::MatrixXd ac = lin.a + lin.b * k;
  const Eigen::MatrixXd m = DefaultLqrQ() + k.transpose() * DefaultLqrR() * k;
  const int n = 5;
  Eigen::MatrixXd kron = Eigen::MatrixXd::Zero(n * n, n * n);
  const Eigen::MatrixXd id = Eigen::MatrixXd::Identity(n, n);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i)
      for (int l = 0; l < n; ++l) {
        kron(j * n + i, j * n + l) += ac(l, i);
        kron(j * n + i, l * n + i) += ac(l, j);
      }
  const Eigen::VectorXd v =
      kron.partialPivLu().solve(-Eigen::Map<const Eigen::VectorXd>(m.data(), n * n));
  return Eigen::Map<const Eigen::MatrixXd>(v.data(), n, n);
}

class Eq41 : public ::testing::TestWithParam<SteadyType> {};

TEST_P(Eq41, ExactLinearisationAndOptimalStabilizingGain) {
  const SingleTrack5 car;
  const SteadyResult found = FindSteadyStates5(car, kGamma, kMd);
  const SteadyState& s = StateOfType(found, GetParam());
  ASSERT_GE(s.n_unstable, 1);  // the state to stabilize is unstable
  const LqrDesign5 d = DesignLqr5(car, s.x, kGamma, kMd);
  ASSERT_EQ(d.care.status, CareStatus::kOk) << d.care.message;
  EXPECT_TRUE(d.care.controllability.controllable);
  EXPECT_LT(d.care.residual, 1e-12);

  // B against central differences of f in (gamma, Md): the AD Jacobian carries
  // every path of the inputs (explicit sin/cos, front slips, loads (17)).
  // Steps 1e-6 rad and 1e-3 N m: truncation ~h^2 |f'''|, rounding ~eps |f| / h,
  // both below 1e-6 relative to the column.
  for (int col = 0; col < 2; ++col) {
    const double h = col == 0 ? 1e-6 : 1e-3;
    const Linearization5 lp = Linearize5(car, s.x, kGamma + (col == 0 ? h : 0), kMd + (col ? h : 0));
    const Linearization5 lm = Linearize5(car, s.x, kGamma - (col == 0 ? h : 0), kMd - (col ? h : 0));
    const Eigen::VectorXd fd = (lp.f - lm.f) / (2 * h);
    EXPECT_LT((fd - d.lin.b.col(col)).norm(), 1e-6 * d.lin.b.col(col).norm()) << "column " << col;
  }

  // Optimality, independently of the Riccati solver: the cost x0^T X_K x0 of
  // the computed gain is below that of every other stabilizing gain tried —
  // the published gain of eq (41) and random perturbations of ours.
  const Eigen::MatrixXd p_opt = CostMatrix(d.lin, d.care.k);
  EXPECT_LT((p_opt - d.care.p).norm(), 1e-8 * d.care.p.norm());
  std::mt19937 gen(3);
  std::normal_distribution<double> nd;
  for (int trial = 0; trial < 20; ++trial) {
    Eigen::MatrixXd k = d.care.k;
    for (int i = 0; i < 2; ++i)
      for (int j = 0; j < 5; ++j) k(i, j) *= 1.0 + 0.05 * nd(gen);
    const Eigen::VectorXcd ev = Eigen::EigenSolver<Eigen::MatrixXd>(Eigen::MatrixXd(d.lin.a + d.lin.b * k)).eigenvalues();
    if (ev.real().maxCoeff() >= 0.0) continue;
    const Eigen::MatrixXd x = CostMatrix(d.lin, k);
    EXPECT_GE((x - p_opt).eigenvalues().real().minCoeff(), -1e-9 * p_opt.norm());
  }
  // The published gain stabilizes our linearisation too (all closed-loop
  // eigenvalues in the left half plane) but is not its LQR gain: it costs
  // more (README "Model notes": the gains differ in magnitude, with the
  // same signs in all 20 entries).
  const Eigen::MatrixXd kp = PublishedK(GetParam());
  const Eigen::VectorXcd ev = Eigen::EigenSolver<Eigen::MatrixXd>(Eigen::MatrixXd(d.lin.a + d.lin.b * kp)).eigenvalues();
  EXPECT_LT(ev.real().maxCoeff(), 0.0);
  EXPECT_GT(CostMatrix(d.lin, kp).trace(), p_opt.trace());
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 5; ++j)
      EXPECT_EQ(std::signbit(kp(i, j)), std::signbit(d.care.k(i, j))) << "K(" << i << "," << j << ")";
}

INSTANTIATE_TEST_SUITE_P(DriftingCAndDonutD, Eq41,
                         ::testing::Values(SteadyType::kDrifting, SteadyType::kDonut));

TEST(Linearize5, RejectsBadStates) {
  const SingleTrack5 car;
  EXPECT_THROW(Linearize5(car, Eigen::VectorXd::Zero(4), kGamma, kMd), std::invalid_argument);
  Eigen::VectorXd x = Eigen::VectorXd::Zero(5);
  x[0] = NAN;
  EXPECT_THROW(Linearize5(car, x, kGamma, kMd), std::invalid_argument);
}

}  // namespace
}  // namespace vbif::vehicle
