// The analytical brush models of brush.h: Section 3.2, eqs (15)-(20), and
// the pure-lateral model (4)-(5).
#include "vbif/tire/brush.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <vector>

#include "vbif/core/dual.h"

namespace vbif::tire {
namespace {

constexpr double kFz = 5000.0;

std::vector<double> Linspace(double lo, double hi, int n) {
  std::vector<double> v;
  for (int i = 0; i < n; ++i) v.push_back(lo + (hi - lo) * i / (n - 1));
  return v;
}

TEST(CombinedSlip, EqualsBrushLateralForPureLateralSlip) {
  const TireParams tp;
  const double alpha_cr = CriticalSlipAngle(tp, kFz);
  std::vector<double> alphas = Linspace(-1.4, 1.4, 561);
  alphas.push_back(alpha_cr);
  alphas.push_back(-alpha_cr);
  alphas.push_back(0.0);
  for (double alpha : alphas) {
    const TireForces<double> c = CombinedSlip(tp, kFz, 0.0, std::tan(alpha));
    const TireForces<double> b = BrushLateral(tp, kFz, alpha);
    // The two are the same polynomial in tan(alpha) written differently; the
    // cubic form (4)-(5) cancels terms of up to ~1.4e4 N (Fy) and ~5e2 N m (Mz)
    // down to ~3e3 N and ~35 N m, so rounding allows ~1e-11 relative to those
    // terms: 1e-8 N and 1e-9 N m.
    EXPECT_NEAR(c.Fx, 0.0, 1e-12) << alpha;
    EXPECT_NEAR(c.Fy, b.Fy, 1e-8) << alpha;
    EXPECT_NEAR(c.Mz, b.Mz, 1e-9) << alpha;
  }
}

TEST(CombinedSlip, SymmetriesOfForcesAndMoment) {
  const TireParams tp;
  for (double sx : Linspace(-0.5, 0.5, 41)) {
    for (double sy : Linspace(-0.5, 0.5, 41)) {
      const TireForces<double> f = CombinedSlip(tp, kFz, sx, sy);
      const TireForces<double> mx = CombinedSlip(tp, kFz, -sx, sy);
      const TireForces<double> my = CombinedSlip(tp, kFz, sx, -sy);
      // The formulas see the signs only through sx, sy themselves and their
      // squares, so the symmetries hold to the last bit (DOUBLE_EQ: 4 ulp).
      EXPECT_DOUBLE_EQ(mx.Fx, -f.Fx);  // Fx odd in Sx
      EXPECT_DOUBLE_EQ(my.Fx, f.Fx);   // Fx even in Sy
      EXPECT_DOUBLE_EQ(my.Fy, -f.Fy);  // Fy odd in Sy
      EXPECT_DOUBLE_EQ(mx.Fy, f.Fy);   // Fy even in Sx
      EXPECT_DOUBLE_EQ(my.Mz, -f.Mz);  // Mz odd in Sy
      EXPECT_DOUBLE_EQ(mx.Mz, f.Mz);   // Mz even in Sx
    }
  }
}

// "The pure slip cases correspond to the largest tire-road friction" (Sec 3.2),
// in two exact forms. (For a fixed Euclidean slip magnitude |S| the statement
// would be ambiguous: at small |S| pure longitudinal slip gives the largest
// |F| but pure lateral slip the smallest, since kx > ky.)
TEST(CombinedSlip, PureSlipIsTheRidgeOfEachForceComponent) {
  // |Fy(Sx, Sy)| <= |Fy(0, Sy)| and |Fx(Sx, Sy)| <= |Fx(Sx, 0)|: the red
  // pure-slip curves of Fig 7 are the ridges of the surfaces.
  const TireParams tp;
  for (double sx : Linspace(-0.5, 0.5, 201)) {
    for (double sy : Linspace(-0.5, 0.5, 201)) {
      const TireForces<double> f = CombinedSlip(tp, kFz, sx, sy);
      // 1e-9 N: room for rounding only (the inequality is exact).
      EXPECT_LE(std::abs(f.Fy), std::abs(CombinedSlip(tp, kFz, 0.0, sy).Fy) + 1e-9) << sx << " " << sy;
      EXPECT_LE(std::abs(f.Fx), std::abs(CombinedSlip(tp, kFz, sx, 0.0).Fx) + 1e-9) << sx << " " << sy;
    }
  }
}

TEST(CombinedSlip, PureSlipMaximisesFrictionAtFixedEllipseNorm) {
  // At a fixed normalised slip rho = sqrt(kx^2 Sx^2 + ky^2 Sy^2) / (3 mu0 Fz/(2a^2))
  // (a fixed adhesion length), |F| = |3 mu0 Fz rho (1-rho)^2 u + mu Fz rho^2 (3-2rho) v|
  // with unit vectors u (along (kx Sx, ky Sy)) and v (along (Sx, Sy)); it is largest
  // when u = v, i.e. for pure slip, where both directions give the same value.
  const TireParams tp;
  auto pure = [&](double rho) {
    return rho < 1.0 ? 3.0 * tp.mu0 * kFz * rho * (1 - rho) * (1 - rho) +
                           tp.mu * kFz * rho * rho * (3.0 - 2.0 * rho)
                     : tp.mu * kFz;
  };
  const double c = EllipseRadius(tp, kFz);
  for (double rho : Linspace(0.0, 1.5, 61)) {
    for (double phi : Linspace(0.0, 2.0 * std::numbers::pi, 73)) {
      const double sx = rho * c * std::cos(phi) / tp.kx, sy = rho * c * std::sin(phi) / tp.ky;
      const TireForces<double> f = CombinedSlip(tp, kFz, sx, sy);
      // 1e-9 N relative 3e-13 of the force scale: rounding only.
      EXPECT_LE(std::hypot(f.Fx, f.Fy), pure(rho) + 1e-9) << rho << " " << phi;
    }
    const TireForces<double> lon = CombinedSlip(tp, kFz, rho * c / tp.kx, 0.0);
    const TireForces<double> lat = CombinedSlip(tp, kFz, 0.0, rho * c / tp.ky);
    EXPECT_NEAR(lon.Fx, pure(rho), 1e-9);  // rounding only
    EXPECT_NEAR(lat.Fy, pure(rho), 1e-9);
  }
}

TEST(CombinedSlip, ContinuousAcrossTheAdhesionEllipse) {
  const TireParams tp;
  const double c = EllipseRadius(tp, kFz);
  const double eps = 1e-9;
  for (double phi : Linspace(0.0, 2.0 * std::numbers::pi, 37)) {
    const double sx = c * std::cos(phi) / tp.kx, sy = c * std::sin(phi) / tp.ky;
    const TireForces<double> in = CombinedSlip(tp, kFz, (1 - eps) * sx, (1 - eps) * sy);
    const TireForces<double> out = CombinedSlip(tp, kFz, (1 + eps) * sx, (1 + eps) * sy);
    EXPECT_LT(AdhesionSwitch(tp, kFz, (1 - eps) * sx, (1 - eps) * sy), 0.0);
    EXPECT_GT(AdhesionSwitch(tp, kFz, (1 + eps) * sx, (1 + eps) * sy), 0.0);
    // dF/drho -> 0 at rho = 1 and the force scale is mu Fz = 3000 N, so a
    // 2e-9 step in rho changes F by far less than 1e-5 N; a jump would be O(N).
    EXPECT_NEAR(in.Fx, out.Fx, 1e-5) << phi;
    EXPECT_NEAR(in.Fy, out.Fy, 1e-5) << phi;
    EXPECT_NEAR(in.Mz, out.Mz, 1e-7) << phi;  // Mz ~ (1-rho)^2 near the ellipse
  }
}

TEST(CombinedSlip, ZeroSlipGivesZeroForceAndFiniteDerivatives) {
  const TireParams tp;
  using D = Dual<3>;
  const D fz = D::Variable(kFz, 0), sx = D::Variable(0.0, 1), sy = D::Variable(0.0, 2);
  const TireForces<D> f = CombinedSlip(tp, fz, sx, sy);
  EXPECT_EQ(f.Fx.value(), 0.0);
  EXPECT_EQ(f.Fy.value(), 0.0);
  EXPECT_EQ(f.Mz.value(), 0.0);
  for (const D* d : {&f.Fx, &f.Fy, &f.Mz}) EXPECT_TRUE(isfinite(*d));
  // The slopes at the origin are the stiffnesses: 2 a^2 kx, 2 a^2 ky, -(2/3) a^3 ky.
  EXPECT_DOUBLE_EQ(f.Fx.grad()[1], 2.0 * tp.a * tp.a * tp.kx);
  EXPECT_DOUBLE_EQ(f.Fy.grad()[2], 2.0 * tp.a * tp.a * tp.ky);
  EXPECT_DOUBLE_EQ(f.Mz.grad()[2], -2.0 / 3.0 * tp.a * tp.a * tp.a * tp.ky);
  EXPECT_EQ(f.Fx.grad()[2], 0.0);
  EXPECT_EQ(f.Fy.grad()[1], 0.0);
  EXPECT_EQ(f.Fx.grad()[0], 0.0);

  // The same through the velocity form at pure rolling.
  using D3 = Dual<3>;
  const TireState<D3> st =
      CombinedSlipFromVelocity(tp, D3(kFz), D3::Variable(10.0, 0), D3::Variable(0.0, 1), D3::Variable(10.0, 2));
  EXPECT_TRUE(st.defined);
  EXPECT_FALSE(st.total_sliding);
  EXPECT_EQ(st.forces.Fx.value(), 0.0);
  EXPECT_EQ(st.forces.Fy.value(), 0.0);
  for (const D3* d : {&st.forces.Fx, &st.forces.Fy, &st.forces.Mz}) EXPECT_TRUE(isfinite(*d));
}

// Central-difference check of the AD gradient of g at p.
template <class G>
void ExpectGradientMatches(G g, const Eigen::Vector3d& p, const char* what) {
  using D = Dual<3>;
  const D v = g(D::Variable(p[0], 0), D::Variable(p[1], 1), D::Variable(p[2], 2));
  for (int i = 0; i < 3; ++i) {
    // Step relative to the variable (slips ~0.05-0.3, velocities ~10 m/s, Fz
    // 5000 N): truncation O(h^2 g''') ~1e-10 relative, rounding eps g / h ~1e-9
    // relative; 1e-6 of the gradient scale (plus 1e-6 absolute) is safe.
    const double h = 1e-6 * std::max(1.0, std::abs(p[i]));
    Eigen::Vector3d pp = p, pm = p;
    pp[i] += h;
    pm[i] -= h;
    const double fd = (g(pp[0], pp[1], pp[2]) - g(pm[0], pm[1], pm[2])) / (2.0 * h);
    const double scale = std::max(std::abs(fd), std::abs(v.grad()[i]));
    EXPECT_NEAR(v.grad()[i], fd, 1e-6 * scale + 1e-6) << what << " d/dvar" << i << " at " << p.transpose();
  }
}

TEST(CombinedSlip, AutodiffMatchesCentralDifferences) {
  const TireParams tp;
  const std::vector<Eigen::Vector3d> points = {
      {kFz, 0.05, 0.05}, {kFz, 0.0474, 0.2522}, {kFz, 0.1374, 0.047}, {kFz, -0.08, 0.03},  // adhesion
      {kFz, 0.3, 0.2},   {kFz, -0.2, -0.4},     {3000.0, 0.1, 0.3}};                     // total sliding
  for (const auto& p : points) {
    ExpectGradientMatches([&](auto fz, auto sx, auto sy) { return CombinedSlip(tp, fz, sx, sy).Fx; }, p, "Fx");
    ExpectGradientMatches([&](auto fz, auto sx, auto sy) { return CombinedSlip(tp, fz, sx, sy).Fy; }, p, "Fy");
    ExpectGradientMatches([&](auto fz, auto sx, auto sy) { return CombinedSlip(tp, fz, sx, sy).Mz; }, p, "Mz");
  }
}

TEST(CombinedSlipFromVelocity, AutodiffMatchesCentralDifferences) {
  const TireParams tp;
  // (vx, vy, r Omega): forward adhesion, forward sliding, backward rolling
  // (adhesion and sliding), a locked wheel sliding.
  const std::vector<Eigen::Vector3d> points = {
      {10.0, -0.5, 10.3}, {10.0, -3.0, 12.0}, {-10.0, 0.4, -10.2}, {-5.0, 2.0, -4.0}, {8.0, 1.0, 0.5}};
  for (const auto& p : points) {
    ExpectGradientMatches(
        [&](auto vx, auto vy, auto ro) {
          using T = decltype(vx);
          return CombinedSlipFromVelocity(tp, T(kFz), vx, vy, ro).forces.Fx;
        },
        p, "Fx");
    ExpectGradientMatches(
        [&](auto vx, auto vy, auto ro) {
          using T = decltype(vx);
          return CombinedSlipFromVelocity(tp, T(kFz), vx, vy, ro).forces.Fy;
        },
        p, "Fy");
    ExpectGradientMatches(
        [&](auto vx, auto vy, auto ro) {
          using T = decltype(vx);
          return CombinedSlipFromVelocity(tp, T(kFz), vx, vy, ro).forces.Mz;
        },
        p, "Mz");
  }
}

TEST(CombinedSlipFromVelocity, EqualsCombinedSlipOfTheSlips) {
  const TireParams tp;
  for (double ro : {10.3, -10.2, 4.0, -4.0}) {
    const double vx = 10.0 * (ro > 0 ? 1 : -1), vy = 0.3;
    const TireState<double> st = CombinedSlipFromVelocity(tp, kFz, vx, vy, ro);
    const TireForces<double> f = CombinedSlip(tp, kFz, (ro - vx) / std::abs(ro), -vy / std::abs(ro));
    EXPECT_DOUBLE_EQ(st.forces.Fx, f.Fx);  // same arithmetic up to a division
    EXPECT_DOUBLE_EQ(st.forces.Fy, f.Fy);
    // Backward rolling mirrors the force distribution, so Mz changes sign
    // ((B31) with (B11); the exact model's BackwardRollingIsTheMirrorImage).
    EXPECT_DOUBLE_EQ(st.forces.Mz, ro > 0 ? f.Mz : -f.Mz);
  }
}

TEST(CombinedSlipFromVelocity, FiniteAndContinuousThroughZeroWheelSpeed) {
  const TireParams tp;
  const double vx = 10.0, vy = 1.0;
  // As r Omega -> 0 from either side the tire slides totally against the
  // sliding velocity s = (r Omega - vx, -vy): F -> mu Fz s / |s|.
  const double ref_x = tp.mu * kFz * (-vx) / std::hypot(vx, vy);
  const double ref_y = tp.mu * kFz * (-vy) / std::hypot(vx, vy);
  for (double ro : {1e-3, 1e-6, 1e-12, 0.0, -1e-12, -1e-6, -1e-3}) {
    const TireState<double> st = CombinedSlipFromVelocity(tp, kFz, vx, vy, ro);
    EXPECT_TRUE(st.defined);
    EXPECT_TRUE(st.total_sliding);
    // |dF/d(r Omega)| <= mu Fz / |s| ~ 300 N/(m/s): 1e-3 m/s moves F by < 0.5 N.
    EXPECT_NEAR(st.forces.Fx, ref_x, 0.5) << ro;
    EXPECT_NEAR(st.forces.Fy, ref_y, 0.5) << ro;
    EXPECT_EQ(st.forces.Mz, 0.0);
  }
  // Everything finite over a sweep of wheel speeds, forwards and backwards.
  for (double ro : Linspace(-20.0, 20.0, 4001)) {
    for (double v : {-10.0, 0.0, 10.0}) {
      const TireState<double> st = CombinedSlipFromVelocity(tp, kFz, v, vy, ro);
      EXPECT_TRUE(st.defined);
      EXPECT_TRUE(std::isfinite(st.forces.Fx) && std::isfinite(st.forces.Fy) && std::isfinite(st.forces.Mz));
    }
  }
  // And continuity from both sides of zero (a jump would be O(mu Fz)).
  const TireState<double> p = CombinedSlipFromVelocity(tp, kFz, vx, vy, 1e-9);
  const TireState<double> m = CombinedSlipFromVelocity(tp, kFz, vx, vy, -1e-9);
  EXPECT_NEAR(p.forces.Fx, m.forces.Fx, 1e-6);  // slope bound as above times 2e-9
  EXPECT_NEAR(p.forces.Fy, m.forces.Fy, 1e-6);
}

// Where a wheel turns back while its tire sticks (the car's front wheel on
// its standstill orbits: r Omega, v_x, v_y pass through 0 together, the
// slips s / |r Omega| staying inside the ellipse), the forces have the
// same limit from both sides but the aligning moment flips sign with the
// rolling direction ((B31) with (B11)): the field jumps by 2 Mz in the yaw
// and lateral equations however close to standstill, so the orbit's
// monodromy needs a saltation matrix there (docs/periodic-orbits.md). In total sliding Mz = 0
// and nothing jumps (FiniteAndContinuousThroughZeroWheelSpeed).
TEST(CombinedSlipFromVelocity, AligningMomentFlipsThroughStandstillWhileSticking) {
  const TireParams tp;
  const double sx = 0.01, sy = 0.02;  // inside the ellipse at kFz
  for (double eps : {1e-3, 1e-9, 1e-15}) {
    // Forward: r Omega = eps, s = (r Omega - v_x, -v_y) = eps (sx, sy);
    // backward: r Omega = -eps, the same s / |r Omega|.
    const TireState<double> fw =
        CombinedSlipFromVelocity(tp, kFz, eps * (1.0 - sx), -eps * sy, eps);
    const TireState<double> bw =
        CombinedSlipFromVelocity(tp, kFz, -eps * (1.0 + sx), -eps * sy, -eps);
    ASSERT_FALSE(fw.total_sliding);
    ASSERT_FALSE(bw.total_sliding);
    EXPECT_NEAR(fw.forces.Fx, bw.forces.Fx, 1e-9 * std::abs(fw.forces.Fx)) << eps;
    EXPECT_NEAR(fw.forces.Fy, bw.forces.Fy, 1e-9 * std::abs(fw.forces.Fy)) << eps;
    EXPECT_GT(std::abs(fw.forces.Mz), 1.0) << eps;  // N m: a jump of O(a Fy)
    EXPECT_NEAR(bw.forces.Mz, -fw.forces.Mz, 1e-9 * std::abs(fw.forces.Mz)) << eps;
  }
}

TEST(CombinedSlipFromVelocity, UndefinedOnlyAtStandstill) {
  TireParams tp;
  const TireState<double> st = CombinedSlipFromVelocity(tp, kFz, 0.0, 0.0, 0.0);
  EXPECT_FALSE(st.defined);
  EXPECT_TRUE(std::isfinite(st.forces.Fx) && std::isfinite(st.forces.Fy) && std::isfinite(st.forces.Mz));
  EXPECT_TRUE(CombinedSlipFromVelocity(tp, kFz, 1e-12, 0.0, 0.0).defined);
  EXPECT_TRUE(CombinedSlipFromVelocity(tp, kFz, 0.0, 1e-12, 0.0).defined);
  EXPECT_TRUE(CombinedSlipFromVelocity(tp, kFz, 0.0, 0.0, 1e-12).defined);

  tp.standstill_eps = 0.01;
  using D = Dual<3>;
  const TireState<D> reg =
      CombinedSlipFromVelocity(tp, D(kFz), D::Variable(0.0, 0), D::Variable(0.0, 1), D::Variable(0.0, 2));
  EXPECT_TRUE(reg.defined);
  EXPECT_EQ(reg.forces.Fx.value(), 0.0);
  EXPECT_EQ(reg.forces.Fy.value(), 0.0);
  for (const D* d : {&reg.forces.Fx, &reg.forces.Fy, &reg.forces.Mz}) EXPECT_TRUE(isfinite(*d));
  // Far from standstill the regularisation changes F by O(eps^2/|s|^2).
  tp.standstill_eps = 0.01;
  const TireState<double> far = CombinedSlipFromVelocity(tp, kFz, 10.0, 1.0, 0.0);
  TireParams tp0;
  const TireState<double> far0 = CombinedSlipFromVelocity(tp0, kFz, 10.0, 1.0, 0.0);
  EXPECT_NEAR(far.forces.Fx, far0.forces.Fx, 3000.0 * 1e-5);  // eps^2/|s|^2 ~ 1e-6
}

// Table B1, "Analytical approximation" column. The published numbers are NOT
// the model at the slips printed in the table (e.g. Fx(0.0474, 0.0525) =
// 2236.5 N against the printed 2332), nor at another Fz; they are the model at
// the round slips (0.05, 0.05), (0.05, 0.25), (0.14, 0.05), to all printed
// digits, except that the third row's Mz is printed with the opposite sign
// (+1.41 for -1.41). See tire/EXACT_MODEL.md.
TEST(TableB1, AnalyticalColumnIsCombinedSlipAtRoundSlips) {
  const TireParams tp;
  struct Row {
    double sx, sy, fx, fy, mz;
  };
  const Row rows[] = {{0.05, 0.05, 2332, 1438, -21.54}, {0.05, 0.25, 689, 3038, 6.89}, {0.14, 0.05, 2914, 991, 1.41}};
  for (const Row& r : rows) {
    const TireForces<double> f = CombinedSlip(tp, kFz, r.sx, r.sy);
    // +-1% as specified; the agreement is in fact to the printed rounding.
    EXPECT_NEAR(f.Fx, r.fx, 0.01 * std::abs(r.fx));
    EXPECT_NEAR(f.Fy, r.fy, 0.01 * std::abs(r.fy));
    EXPECT_NEAR(std::abs(f.Mz), std::abs(r.mz), 0.01 * std::abs(r.mz));  // row 3 sign misprinted
  }
  // The printed slips give other forces (documented, not a requirement).
  EXPECT_GT(std::abs(CombinedSlip(tp, kFz, 0.0474, 0.0525).Fx - 2332.0), 0.03 * 2332.0);
}

}  // namespace
}  // namespace vbif::tire
