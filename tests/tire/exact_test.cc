// The exact numerical brush model of Appendix B (exact.h).
#include "vbif/tire/exact.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>
#include <vector>

namespace vbif::tire {
namespace {

constexpr double kFz = 5000.0;

// An independent solution of (B30) as printed (Cartesian xi, eta, in x, with
// r Omega = 1), by classical RK4 with a step graded towards the singular
// edges, with the quadratures of (B31)/(B37) carried as extra states.
// Forward rolling. Returns {Fx, Fy, Mz}.
std::array<double, 3> Rk4Reference(const TireParams& tp, double fz, double sx, double sy,
                                   SlideStart start) {
  const double a = tp.a, kx = tp.kx, ky = tp.ky;
  const double cs = 3.0 * tp.mu * fz / (4.0 * a);
  auto fslid = [&](double x) { return cs * (1.0 - x * x / (a * a)); };             // (B16)
  auto dfslid = [&](double x) { return cs * (-2.0 * x / (a * a)); };
  const double rho = std::hypot(kx * sx, ky * sy) / (3.0 * tp.mu0 * fz / (2.0 * a * a));
  double fx = 0.0, fy = 0.0, mz = 0.0, x0, xi, eta;
  if (rho < 1.0) {
    const double lam = 2.0 * a - 4.0 * a * a * a / (3.0 * tp.mu0 * fz) * std::hypot(kx * sx, ky * sy);  // (B18)
    fx = lam * lam / 2.0 * kx * sx;  // (B13) integrated
    fy = lam * lam / 2.0 * ky * sy;
    mz = (3.0 * a - 2.0 * lam) * lam * lam / 6.0 * ky * sy;
    x0 = a - lam;
    const double xi_a = sx * lam, eta_a = sy * lam, target = fslid(x0);
    if (start == SlideStart::kScaled) {
      const double s = target / std::hypot(kx * xi_a, ky * eta_a);
      xi = s * xi_a;
      eta = s * eta_a;
    } else {
      // Relaxation along d(xi, eta)/ds = -(kx xi, ky eta) until (B28), by bisection.
      double lo = 0.0, hi = 1.0 / std::min(kx, ky);
      auto mag = [&](double s) { return std::hypot(kx * xi_a * std::exp(-kx * s), ky * eta_a * std::exp(-ky * s)); };
      while (mag(hi) > target) hi *= 2.0;
      for (int i = 0; i < 200; ++i) (mag(0.5 * (lo + hi)) > target ? lo : hi) = 0.5 * (lo + hi);
      xi = xi_a * std::exp(-kx * lo);
      eta = eta_a * std::exp(-ky * lo);
    }
  } else {
    // Any direction at the right magnitude close to the leading edge: the
    // physical solution attracts its neighbours (exact.h), so this converges
    // to it without using the ray of the library.
    const double tau0 = 1e-6;
    x0 = a - tau0;
    const double m = fslid(x0) / std::hypot(sx, sy);
    xi = m * sx / kx;
    eta = m * sy / ky;
  }
  // y = (xi, eta, Fx, Fy, Mz) as functions of s = -x.
  using Y = std::array<double, 5>;
  auto rhs = [&](double s, const Y& y) {
    const double x = -s, g = fslid(x) * dfslid(x);
    const double den = kx * kx * kx * y[0] * y[0] + ky * ky * ky * y[1] * y[1];
    const double dxi = (-sx * ky * ky * ky * y[1] * y[1] + sy * kx * ky * ky * y[0] * y[1] + g * kx * y[0]) / den;
    const double deta = (-sy * kx * kx * kx * y[0] * y[0] + sx * kx * kx * ky * y[0] * y[1] + g * ky * y[1]) / den;
    return Y{-dxi, -deta, kx * y[0], ky * y[1], x * ky * y[1]};
  };
  Y y{xi, eta, 0.0, 0.0, 0.0};
  const double x_end = -a + 1e-6;  // the omitted tail carries ~c a (1e-6)^2 ~ 1e-7 N
  double s = -x0;
  while (s < -x_end) {
    const double x = -s;
    double h = std::min(5e-6, 0.05 * std::min(a - x, x + a));
    h = std::min(h, -x_end - s);
    const Y k1 = rhs(s, y);
    Y t;
    for (int i = 0; i < 5; ++i) t[i] = y[i] + 0.5 * h * k1[i];
    const Y k2 = rhs(s + 0.5 * h, t);
    for (int i = 0; i < 5; ++i) t[i] = y[i] + 0.5 * h * k2[i];
    const Y k3 = rhs(s + 0.5 * h, t);
    for (int i = 0; i < 5; ++i) t[i] = y[i] + h * k3[i];
    const Y k4 = rhs(s + h, t);
    for (int i = 0; i < 5; ++i) y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    s += h;
  }
  return {fx + y[2], fy + y[3], mz + y[4]};
}

TEST(ExactModel, MatchesIndependentRk4SolutionOfB30) {
  const TireParams tp;
  const double slips[][2] = {{0.05, 0.05},   {0.0474, 0.2522}, {0.14, 0.05},  {-0.03, 0.12},
                             {0.1374, 0.1979}, {0.3, -0.2},    {-0.5, 0.45}, {0.02, 0.4}};
  for (const auto& s : slips) {
    for (SlideStart start : {SlideStart::kRelaxation, SlideStart::kScaled}) {
      ExactOptions opt;
      opt.slide_start = start;
      const ExactResult r = ExactCombinedSlip(tp, kFz, s[0], s[1], opt);
      ASSERT_EQ(r.status, ExactStatus::kOk) << r.message;
      const auto ref = Rk4Reference(tp, kFz, s[0], s[1], start);
      // Measured: the two agree to ~1e-6 N (7e-5 N at (0.1374, 0.1979), right
      // outside the ellipse, where the reference's off-ray start decays
      // slowly); halving the RK4 step changes it by ~1e-9 N. 1e-3 N and
      // 1e-4 N m are ~1e-5 of the exact-minus-analytical differences (~100 N,
      // ~5 N m) that this model exists to resolve.
      EXPECT_NEAR(r.forces.Fx, ref[0], 1e-3) << s[0] << " " << s[1];
      EXPECT_NEAR(r.forces.Fy, ref[1], 1e-3) << s[0] << " " << s[1];
      EXPECT_NEAR(r.forces.Mz, ref[2], 1e-4) << s[0] << " " << s[1];
    }
  }
}

TEST(ExactModel, EqualsAnalyticalModelForIsotropicTire) {
  // With kx = ky the sliding direction is constant along the contact line and
  // the approximation of (B21)-(B23) is exact (Section 3.2).
  TireParams tp;
  tp.ky = tp.kx;
  for (double sx : {-0.3, -0.05, 0.0, 0.02, 0.1, 0.4}) {
    for (double sy : {-0.2, 0.0, 0.03, 0.08, 0.5}) {
      const ExactResult r = ExactCombinedSlip(tp, kFz, sx, sy);
      const TireForces<double> an = CombinedSlip(tp, kFz, sx, sy);
      ASSERT_EQ(r.status, ExactStatus::kOk) << r.message;
      // Integration tolerance rtol 1e-10 on forces of ~3e3 N, and the
      // edge_offset pieces O(1e-14 mu Fz): 1e-5 N / 1e-6 N m.
      EXPECT_NEAR(r.forces.Fx, an.Fx, 1e-5) << sx << " " << sy;
      EXPECT_NEAR(r.forces.Fy, an.Fy, 1e-5) << sx << " " << sy;
      EXPECT_NEAR(r.forces.Mz, an.Mz, 1e-6) << sx << " " << sy;
      EXPECT_DOUBLE_EQ(r.adhesion_length, AdhesionLength(tp, kFz, sx, sy));
    }
  }
}

TEST(ExactModel, EqualsAnalyticalModelForPureSlip) {
  const TireParams tp;
  for (double s : {-0.5, -0.2, -0.1, -0.01, 0.001, 0.05, 0.15, 0.3, 0.5}) {
    for (int dir = 0; dir < 2; ++dir) {
      const double sx = dir == 0 ? s : 0.0, sy = dir == 0 ? 0.0 : s;
      const ExactResult r = ExactCombinedSlip(tp, kFz, sx, sy);
      const TireForces<double> an = CombinedSlip(tp, kFz, sx, sy);
      ASSERT_EQ(r.status, ExactStatus::kOk);
      // As in the isotropic test: the force direction is constant.
      EXPECT_NEAR(r.forces.Fx, an.Fx, 1e-5) << sx << " " << sy;
      EXPECT_NEAR(r.forces.Fy, an.Fy, 1e-5) << sx << " " << sy;
      EXPECT_NEAR(r.forces.Mz, an.Mz, 1e-6) << sx << " " << sy;
    }
  }
}

TEST(ExactModel, ZeroSlipGivesZeroForce) {
  const TireParams tp;
  const ExactResult r = ExactCombinedSlip(tp, kFz, 0.0, 0.0);
  EXPECT_EQ(r.status, ExactStatus::kOk);
  EXPECT_EQ(r.forces.Fx, 0.0);
  EXPECT_EQ(r.forces.Fy, 0.0);
  EXPECT_EQ(r.forces.Mz, 0.0);
  EXPECT_EQ(r.adhesion_length, 2.0 * tp.a);
  EXPECT_FALSE(r.total_sliding);
}

TEST(ExactModel, SymmetriesOfForcesAndMoment) {
  const TireParams tp;
  for (double sx : {0.03, 0.1, 0.25}) {
    for (double sy : {0.02, 0.12, 0.3}) {
      const ExactResult f = ExactCombinedSlip(tp, kFz, sx, sy);
      const ExactResult mx = ExactCombinedSlip(tp, kFz, -sx, sy);
      const ExactResult my = ExactCombinedSlip(tp, kFz, sx, -sy);
      // The mirrored problems are solved by separate adaptive integrations:
      // agreement to the integration accuracy, 1e-5 N / 1e-6 N m.
      EXPECT_NEAR(mx.forces.Fx, -f.forces.Fx, 1e-5);
      EXPECT_NEAR(my.forces.Fx, f.forces.Fx, 1e-5);
      EXPECT_NEAR(my.forces.Fy, -f.forces.Fy, 1e-5);
      EXPECT_NEAR(mx.forces.Fy, f.forces.Fy, 1e-5);
      EXPECT_NEAR(my.forces.Mz, -f.forces.Mz, 1e-6);
      EXPECT_NEAR(mx.forces.Mz, f.forces.Mz, 1e-6);
    }
  }
}

TEST(ExactModel, BackwardRollingIsTheMirrorImage) {
  const TireParams tp;
  for (const auto& s : {std::array<double, 2>{0.05, 0.05}, {0.14, 0.05}, {0.2, 0.3}}) {
    ExactOptions fwd, bwd;
    fwd.profile_points = bwd.profile_points = 201;
    bwd.direction = RollingDirection::kBackward;
    const ExactResult f = ExactCombinedSlip(tp, kFz, s[0], s[1], fwd);
    const ExactResult b = ExactCombinedSlip(tp, kFz, s[0], s[1], bwd);
    // (B11) mirrors the distributions in x: the forces are equal and the
    // moment, an integral of x f_y, changes sign. (The analytical (B32)
    // prints the same Mz for both directions; see EXACT_MODEL.md.)
    EXPECT_DOUBLE_EQ(b.forces.Fx, f.forces.Fx);  // the same integration in tau
    EXPECT_DOUBLE_EQ(b.forces.Fy, f.forces.Fy);
    EXPECT_DOUBLE_EQ(b.forces.Mz, -f.forces.Mz);
    ASSERT_EQ(b.profile.x.size(), 201u);
    for (std::size_t i = 0; i < 201; ++i) {
      EXPECT_NEAR(b.profile.fy[i], f.profile.fy[200 - i], 1e-9 * 3e4);  // same values, mirrored
    }
  }
}

TEST(ExactModel, ContinuousAcrossTheAdhesionEllipse) {
  const TireParams tp;
  const double c = EllipseRadius(tp, kFz);
  for (double phi : {0.3, 0.9, 1.3, 2.2, 4.0}) {
    const double sx = c * std::cos(phi) / tp.kx, sy = c * std::sin(phi) / tp.ky;
    const double eps = 1e-6;
    const ExactResult in = ExactCombinedSlip(tp, kFz, (1 - eps) * sx, (1 - eps) * sy);
    const ExactResult out = ExactCombinedSlip(tp, kFz, (1 + eps) * sx, (1 + eps) * sy);
    EXPECT_FALSE(in.total_sliding);
    EXPECT_TRUE(out.total_sliding);
    // Just inside, the short adhesion region (lambda = 2e-7 m) starts the
    // sliding ODE near the leading edge, where it is attracted to the
    // total-sliding ray. The forces vary by O(mu0 Fz) = 4.5e3 N per unit rho,
    // so a 2e-6 change in rho allows ~1e-2 N; a jump would be tens of N.
    EXPECT_NEAR(in.forces.Fx, out.forces.Fx, 2e-2) << phi;
    EXPECT_NEAR(in.forces.Fy, out.forces.Fy, 2e-2) << phi;
    EXPECT_NEAR(in.forces.Mz, out.forces.Mz, 2e-3) << phi;
  }
}

TEST(ExactModel, TotalSlidingForceWithinFrictionLimitAndNonzeroMoment) {
  const TireParams tp;
  ExactOptions opt;
  opt.profile_points = 401;
  // Fig B4's slips: sliding along the whole contact line.
  const ExactResult r = ExactCombinedSlip(tp, kFz, 0.1374, 0.1979, opt);
  ASSERT_TRUE(r.total_sliding);
  EXPECT_EQ(r.adhesion_length, 0.0);
  // |int f_slid u dx| <= int f_slid dx = mu Fz, strictly when u turns.
  EXPECT_LT(std::hypot(r.forces.Fx, r.forces.Fy), tp.mu * kFz);
  EXPECT_GT(std::hypot(r.forces.Fx, r.forces.Fy), 0.95 * tp.mu * kFz);  // it turns only a little
  // The asymmetric lateral distribution gives a moment, unlike (B38).
  EXPECT_GT(std::abs(r.forces.Mz), 1.0);
  // (B28) along the profile: the force per unit length has the sliding magnitude.
  for (std::size_t i = 0; i < r.profile.x.size(); ++i) {
    const double x = r.profile.x[i];
    const double fs = 3.0 * tp.mu * kFz / (4.0 * tp.a) * (1.0 - x * x / (tp.a * tp.a));
    EXPECT_NEAR(std::hypot(r.profile.fx[i], r.profile.fy[i]), fs, 1e-9 * 2.25e4);  // rounding
  }
}

TEST(ExactModel, ProfileIntegratesToTheForces) {
  const TireParams tp;
  ExactOptions opt;
  opt.profile_points = 4001;
  for (const auto& s : {std::array<double, 2>{0.05, 0.05}, {0.1374, 0.1979}}) {
    const ExactResult r = ExactCombinedSlip(tp, kFz, s[0], s[1], opt);
    const auto& p = r.profile;
    double fx = 0.0, fy = 0.0;
    for (std::size_t i = 1; i < p.x.size(); ++i) {
      const double h = p.x[i] - p.x[i - 1];
      fx += 0.5 * h * (p.fx[i] + p.fx[i - 1]);
      fy += 0.5 * h * (p.fy[i] + p.fy[i - 1]);
    }
    // Trapezoid rule with h = 5e-5 m: the force drop at the adhesion boundary
    // (~1e4 N/m) costs up to h * 1e4 / 2 ~ 0.25 N, the curvature much less.
    EXPECT_NEAR(fx, r.forces.Fx, 0.5);
    EXPECT_NEAR(fy, r.forces.Fy, 0.5);
  }
}

TEST(ExactModel, LeadingEdgeRaySolvesTheAsymptoticEquations) {
  const TireParams tp;
  const double cs = 3.0 * tp.mu * kFz / (2.0 * tp.a * tp.a);
  for (const auto& s : {std::array<double, 2>{0.1374, 0.1979}, {0.5, 0.01}, {-0.3, 0.1}, {0.01, -0.4}, {40.0, 30.0}}) {
    const double th = LeadingEdgeRayAngle(tp, kFz, s[0], s[1]);
    const double a_ = cs * std::cos(th) / tp.kx, b_ = cs * std::sin(th) / tp.ky;  // xi = A tau, eta = B tau
    const double vx = s[0] - a_, vy = s[1] - b_;  // tip sliding velocity / (-|r Omega|)
    // The force (kx A, ky B) is along +(vx, vy): cross product zero, dot positive.
    EXPECT_NEAR(std::cos(th) * vy - std::sin(th) * vx, 0.0, 1e-12 * std::hypot(s[0], s[1]));
    EXPECT_GT(std::cos(th) * vx + std::sin(th) * vy, 0.0);
  }
}

TEST(ExactModel, WholeGridIsConsistentAndWithinFigB3Bounds) {
  // Fig B3: max |exact - analytical| is "around 300 N" for the forces and
  // "around 15 N m" for Mz on [-0.5, 0.5]^2. Ours must not exceed those.
  const TireParams tp;
  double dfx = 0.0, dfy = 0.0, dmz = 0.0;
  for (int i = 0; i < 41; ++i) {
    for (int j = 0; j < 41; ++j) {
      const double sx = -0.5 + 0.025 * i, sy = -0.5 + 0.025 * j;
      const ExactResult r = ExactCombinedSlip(tp, kFz, sx, sy);
      ASSERT_EQ(r.status, ExactStatus::kOk) << sx << " " << sy << ": " << r.message;
      ASSERT_TRUE(std::isfinite(r.forces.Fx) && std::isfinite(r.forces.Fy) && std::isfinite(r.forces.Mz));
      if (sx != 0.0 || sy != 0.0) {
        EXPECT_GT(r.min_sliding_speed, 0.0);
      }
      const TireForces<double> an = CombinedSlip(tp, kFz, sx, sy);
      dfx = std::max(dfx, std::abs(r.forces.Fx - an.Fx));
      dfy = std::max(dfy, std::abs(r.forces.Fy - an.Fy));
      dmz = std::max(dmz, std::abs(r.forces.Mz - an.Mz));
    }
  }
  EXPECT_LT(dfx, 300.0);
  EXPECT_LT(dfy, 300.0);
  EXPECT_LT(dmz, 15.0);
  EXPECT_GT(dmz, 1.0);  // but the moment does differ visibly (Fig B3(e,f))
}

// Table B1, "Numerical" column. The published numbers cannot be reproduced:
// at the round slips that reproduce the analytical column (brush_test.cc) the
// exact model gives Fy 1388.8 N (row 1) against 1235 N, and no start choice
// for the sliding region that we tried (tire/EXACT_MODEL.md) matches all
// rows. What does agree is the direction of the corrections: the exact model
// raises Fx and lowers Fy relative to the analytical model at all three rows,
// by less than the published differences (<= 236 N).
TEST(TableB1, ExactMinusAnalyticalHasThePublishedSigns) {
  const TireParams tp;
  const double rows[][2] = {{0.05, 0.05}, {0.05, 0.25}, {0.14, 0.05}};
  for (const auto& s : rows) {
    const ExactResult r = ExactCombinedSlip(tp, kFz, s[0], s[1]);
    const TireForces<double> an = CombinedSlip(tp, kFz, s[0], s[1]);
    EXPECT_GT(r.forces.Fx - an.Fx, 0.0);
    EXPECT_LT(r.forces.Fy - an.Fy, 0.0);
    EXPECT_LT(std::abs(r.forces.Fx - an.Fx), 236.0);
    EXPECT_LT(std::abs(r.forces.Fy - an.Fy), 236.0);
  }
}

TEST(ExactModel, ExtremeSlipsStayFinite) {
  const TireParams tp;
  for (const auto& s : {std::array<double, 2>{1e-9, 2e-9}, {1e3, -5e2}, {-1e6, 1.0}, {1e-4, 0.0}}) {
    const ExactResult r = ExactCombinedSlip(tp, kFz, s[0], s[1]);
    EXPECT_NE(r.status, ExactStatus::kIntegrationFailure) << r.message;
    EXPECT_TRUE(std::isfinite(r.forces.Fx) && std::isfinite(r.forces.Fy) && std::isfinite(r.forces.Mz));
    EXPECT_LE(std::hypot(r.forces.Fx, r.forces.Fy), tp.mu0 * kFz);
  }
  // Huge slips: the force is mu Fz along the sliding velocity (the ray tends
  // to the slip direction as kappa -> 0).
  const ExactResult big = ExactCombinedSlip(tp, kFz, 1e3, -5e2);
  EXPECT_NEAR(std::atan2(big.forces.Fy, big.forces.Fx), std::atan2(-5e2, 1e3), 1e-3);
}

TEST(ExactModel, RejectsBadInput) {
  TireParams tp;
  EXPECT_THROW(ExactCombinedSlip(tp, kFz, std::nan(""), 0.1), std::invalid_argument);
  EXPECT_THROW(ExactCombinedSlip(tp, kFz, 0.1, INFINITY), std::invalid_argument);
  EXPECT_THROW(ExactCombinedSlip(tp, 0.0, 0.1, 0.1), std::invalid_argument);
  EXPECT_THROW(ExactCombinedSlip(tp, -5.0, 0.1, 0.1), std::invalid_argument);
  ExactOptions bad;
  bad.rtol = 0.0;
  EXPECT_THROW(ExactCombinedSlip(tp, kFz, 0.1, 0.1, bad), std::invalid_argument);
  tp.mu = 1.0;  // sliding friction above static friction
  EXPECT_THROW(ExactCombinedSlip(tp, kFz, 0.1, 0.1), std::invalid_argument);
}

}  // namespace
}  // namespace vbif::tire
