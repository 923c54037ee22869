// Tests of the single-track models: exact AD Jacobians, the reduction of the
// 5-DoF model to the 2.5-DoF model (Section 3.3), the wheel-speed limit
// Omega -> 0, and parameter handling.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "vbif/core/vector_field.h"
#include "vbif/vehicle/params.h"
#include "vbif/vehicle/single_track.h"

namespace vbif::vehicle {
namespace {

using V5 = Vec<double, 5>;
using P2 = Vec<double, 2>;
using M5 = Eigen::Matrix<double, 5, 5>;
using M52 = Eigen::Matrix<double, 5, 2>;

// True when no switching function changes sign within +-h of x in any
// coordinate direction, so that central differences see one smooth piece.
bool SmoothAround(const SingleTrack5& car, const V5& x, const P2& p, double rel_h) {
  Vec<double, 4> h0;
  car.Switching<double>(x, p, &h0);
  for (int j = 0; j < 7; ++j) {
    for (double s : {-1.0, 1.0}) {
      V5 xs = x;
      P2 ps = p;
      if (j < 5) xs[j] += s * rel_h * std::max(1.0, std::abs(x[j]));
      else ps[j - 5] += s * rel_h * std::max(1.0, std::abs(p[j - 5]));
      Vec<double, 4> h1;
      car.Switching<double>(xs, ps, &h1);
      for (int k = 0; k < 4; ++k)
        if ((h0[k] < 0) != (h1[k] < 0)) return false;
    }
  }
  return true;
}

// Central-difference Jacobians (the test oracle).
void CentralDifferences(const SingleTrack5& car, const V5& x, const P2& p, double rel_h, M5* jx,
                        M52* jp) {
  for (int j = 0; j < 7; ++j) {
    V5 xp = x, xm = x;
    P2 pp = p, pm = p;
    const double h = rel_h * std::max(1.0, std::abs(j < 5 ? x[j] : p[j - 5]));
    if (j < 5) { xp[j] += h; xm[j] -= h; }
    else { pp[j - 5] += h; pm[j - 5] -= h; }
    V5 fp = V5::Zero(), fm = V5::Zero();
    ASSERT_EQ(car.Rhs<double>(xp, pp, &fp), EvalStatus::kOk);
    ASSERT_EQ(car.Rhs<double>(xm, pm, &fm), EvalStatus::kOk);
    const V5 col = (fp - fm) / (2.0 * h);
    if (j < 5) jx->col(j) = col;
    else jp->col(j - 5) = col;
  }
}

enum class Regime { kAdhesionBoth, kRearSliding, kBothSliding, kFrontBackward };

// A random state in the requested tire regime (rejection sampling).
bool SampleState(const SingleTrack5& car, Regime regime, std::mt19937* rng, V5* x, P2* p) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const double r = car.params().r;
  for (int attempt = 0; attempt < 100000; ++attempt) {
    const double v = 8.0 + 6.0 * u(*rng);
    (*x)[0] = v;
    (*x)[1] = 2.0 * u(*rng);
    (*x)[2] = 0.8 * u(*rng);
    const double slip_r = regime == Regime::kAdhesionBoth ? 0.02 : 0.4;
    (*x)[3] = v * (1.0 + slip_r * u(*rng)) / r;
    (*x)[4] = regime == Regime::kFrontBackward ? -std::abs(2.0 * u(*rng)) / r
              : v * (1.0 + (regime == Regime::kBothSliding ? 0.5 : 0.01) * u(*rng)) / r;
    (*p)[0] = 0.3 * u(*rng);
    (*p)[1] = 400.0 + 300.0 * u(*rng);
    Vec<double, 4> h;
    car.Switching<double>(*x, *p, &h);
    const bool rear_slides = h[0] >= 0, front_slides = h[1] >= 0;
    bool ok = false;
    switch (regime) {
      case Regime::kAdhesionBoth: ok = !rear_slides && !front_slides; break;
      case Regime::kRearSliding: ok = rear_slides && !front_slides; break;
      case Regime::kBothSliding: ok = rear_slides && front_slides; break;
      case Regime::kFrontBackward: ok = (*x)[4] < 0; break;
    }
    if (ok && SmoothAround(car, *x, *p, 1e-5)) return true;
  }
  return false;
}

TEST(SingleTrack5, AdJacobianMatchesCentralDifferencesInEveryTireRegime) {
  const SingleTrack5 car;
  std::mt19937 rng(12345);
  for (Regime regime : {Regime::kAdhesionBoth, Regime::kRearSliding, Regime::kBothSliding,
                        Regime::kFrontBackward}) {
    for (int trial = 0; trial < 20; ++trial) {
      V5 x;
      P2 p;
      ASSERT_TRUE(SampleState(car, regime, &rng, &x, &p)) << "regime " << int(regime);
      V5 f;
      M5 jx;
      M52 jp;
      ASSERT_EQ(ModelJacobian(car, x, p, &f, &jx, &jp), EvalStatus::kOk);
      M5 jx_fd;
      M52 jp_fd;
      CentralDifferences(car, x, p, 1e-6, &jx_fd, &jp_fd);
      // Central differences with h = 1e-6 (relative) have truncation error
      // O(h^2 |f'''|) and rounding error O(eps |f| / h) ~ 1e-10 |f|: agreement
      // to 1e-6 of each column's scale leaves margin for both.
      for (int j = 0; j < 5; ++j) {
        const double scale = 1.0 + jx_fd.col(j).norm();
        EXPECT_LT((jx.col(j) - jx_fd.col(j)).norm(), 1e-6 * scale)
            << "regime " << int(regime) << " column " << j << "\nAD\n" << jx << "\nFD\n" << jx_fd;
      }
      for (int j = 0; j < 2; ++j) {
        const double scale = 1.0 + jp_fd.col(j).norm();
        EXPECT_LT((jp.col(j) - jp_fd.col(j)).norm(), 1e-6 * scale) << "regime " << int(regime);
      }
    }
  }
}

// The collocation's Jacobian (VectorField::JacobianColumn: one AD pass over
// the 5 states and one parameter, Dual<6>) against the full one (Dual<8>):
// every derivative direction goes through the same operations, so f, J_x
// and the parameter's column agree to the bit, in every tire regime.
TEST(SingleTrack5, JacobianColumnIsTheFullJacobiansToTheBit) {
  const SingleTrack5 car;
  const VectorField vf = MakeVectorField(car);
  std::mt19937 rng(777);
  for (Regime regime : {Regime::kAdhesionBoth, Regime::kRearSliding, Regime::kBothSliding,
                        Regime::kFrontBackward}) {
    for (int trial = 0; trial < 10; ++trial) {
      V5 xs;
      P2 ps;
      ASSERT_TRUE(SampleState(car, regime, &rng, &xs, &ps));
      const Eigen::VectorXd x = xs, p = ps;
      Eigen::VectorXd f;
      Eigen::MatrixXd jx, jp;
      ASSERT_EQ(vf.Jacobian(x, p, &f, &jx, &jp), EvalStatus::kOk);
      for (int k = 0; k < 2; ++k) {
        double fc[5], jr[25], jk[5];
        ASSERT_EQ(vf.JacobianColumn(x.data(), p, k, fc, jr, jk), EvalStatus::kOk);
        for (int a = 0; a < 5; ++a) {
          EXPECT_EQ(fc[a], f[a]);
          EXPECT_EQ(jk[a], jp(a, k)) << "regime " << int(regime) << " row " << a << " param " << k;
          for (int b = 0; b < 5; ++b)
            EXPECT_EQ(jr[a * 5 + b], jx(a, b)) << "regime " << int(regime) << " entry " << a << b;
        }
      }
    }
  }
}

TEST(SingleTrack5, VectorFieldAgreesWithModel) {
  const SingleTrack5 car;
  const VectorField vf = MakeVectorField(car);
  ASSERT_EQ(vf.dim(), 5);
  EXPECT_EQ(vf.StateIndex("Omega_f"), 4);
  EXPECT_EQ(vf.ParamIndex("Md"), 1);
  EXPECT_EQ(vf.ParamIndex("nope"), -1);
  Eigen::VectorXd x(5), p(2), f;
  x << 10.0, 0.5, 0.3, 34.0, 33.0;
  p << 0.1, 300.0;
  ASSERT_EQ(vf.F(x, p, &f), EvalStatus::kOk);
  V5 f2;
  ASSERT_EQ(car.Rhs<double>(x, p, &f2), EvalStatus::kOk);
  EXPECT_EQ((f - f2).norm(), 0.0);  // the same arithmetic
}

// Section 3.3: with m_w = C = 0 and the wheel equations taken in the limit
// D -> 0 as the constraints F_x,r = M_d/r, F_x,f = 0 (v held fixed), the
// lateral dynamics of the 5-DoF model are those of the 2.5-DoF model. The
// constraints are met by choosing the wheel speeds: F_x,f = 0 <=> S_x,f = 0
// (r Omega_f = v_x,f), and with M_d = 0, F_x,r = 0 <=> r Omega_r = v.
TEST(SingleTrack5, ReducesToTraditionalModelWithoutWheelMassAndTorque) {
  VehicleParams vp;
  vp.m_w = 0.0;
  vp.C = 0.0;
  const SingleTrack5 car5(vp);
  const SingleTrack25 car25(vp);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 200; ++trial) {
    const double v = 10.0 + 8.0 * u(rng), gamma = 0.25 * u(rng);
    const double sigma = 3.0 * u(rng), omega = 1.0 * u(rng);  // adhesion and sliding alike
    V5 x;
    x << v, sigma, omega, v / vp.r, 0.0;
    const double vxf = v * std::cos(gamma) + (sigma + vp.q * omega) * std::sin(gamma);
    x[4] = vxf / vp.r;
    P2 p(gamma, 0.0);
    V5 f5 = V5::Zero();
    ASSERT_EQ(car5.Rhs<double>(x, p, &f5), EvalStatus::kOk);
    const Wheels5<double> w = car5.EvalWheels<double>(x, p);
    ASSERT_NEAR(w.rear.forces.Fx, 0.0, 1e-9);   // the constraints hold
    ASSERT_NEAR(w.front.forces.Fx, 0.0, 1e-9);
    Vec<double, 2> f25 = Vec<double, 2>::Zero();
    ASSERT_EQ(car25.Rhs<double>(Vec<double, 2>(sigma, omega), Vec<double, 2>(gamma, v), &f25),
              EvalStatus::kOk);
    // Identical formulas up to rounding: the loads (17) equal (3) when M_d = 0
    // and m_w = 0, S_y = tan(alpha) exactly, and J = J_G, p = 0. 1e-9 relative
    // to the force scale ~ mu Fz / m ~ 5 m/s^2 is rounding level.
    EXPECT_NEAR(f5[1], f25[0], 1e-9 * (1.0 + std::abs(f25[0])));
    EXPECT_NEAR(f5[2], f25[1], 1e-9 * (1.0 + std::abs(f25[1])));
  }
}

// With a driving torque the reduction is only approximate, for two reasons the
// paper's Section 3.3 passes over: (17) moves M_d/l of load from the front to
// the rear axle, which (3) does not, and F_x,r = M_d/r != 0 needs S_x,r != 0,
// which lowers the rear lateral force through the combined-slip coupling.
// This test pins that the difference is real and of the expected sign.
TEST(SingleTrack5, TorqueBreaksExactReductionThroughLoadTransferAndCombinedSlip) {
  VehicleParams vp;
  vp.m_w = 0.0;
  vp.C = 0.0;
  const SingleTrack5 car5(vp);
  const SingleTrack25 car25(vp);
  const double v = 12.0, gamma = 0.05, sigma = -0.3, omega = 0.2, md = 400.0;
  // Rear wheel speed with F_x,r = M_d/r, by bisection on r Omega_r in [v, 1.2 v].
  auto fx_rear = [&](double roll) {
    V5 x;
    x << v, sigma, omega, roll / vp.r, v / vp.r;
    return car5.EvalWheels<double>(x, P2(gamma, md)).rear.forces.Fx - md / vp.r;
  };
  double lo = v, hi = 1.2 * v;
  ASSERT_LT(fx_rear(lo), 0.0);
  ASSERT_GT(fx_rear(hi), 0.0);
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    (fx_rear(mid) < 0.0 ? lo : hi) = mid;
  }
  V5 x;
  x << v, sigma, omega, lo / vp.r, 0.0;
  x[4] = (v * std::cos(gamma) + (sigma + vp.q * omega) * std::sin(gamma)) / vp.r;
  const Wheels5<double> w = car5.EvalWheels<double>(x, P2(gamma, md));
  const Wheels25<double> w25 =
      car25.EvalWheels<double>(Vec<double, 2>(sigma, omega), Vec<double, 2>(gamma, v));
  // Rear lateral force: combined slip and a larger rear load. Here the extra
  // load wins (the slip is small): |F_y,r| of the 5-DoF model differs by more
  // than 1 %, which is far above rounding, so the models genuinely differ.
  EXPECT_GT(std::abs(w.rear.forces.Fy - w25.rear.Fy), 0.01 * std::abs(w25.rear.Fy));
  EXPECT_LT(w.fz_f, car25.fz_f());  // (17): driving torque unloads the front axle
  EXPECT_NEAR(w.fz_f, car25.fz_f() - md / vp.l(), 1e-9);
}

// The tire is evaluated from velocities: the forces stay finite and continuous
// as a wheel speed passes through zero while the wheel centre moves, and the
// wheel speed is exposed as a switching function.
TEST(SingleTrack5, FiniteAndContinuousThroughZeroWheelSpeed) {
  const SingleTrack5 car;
  const P2 p(0.1, 200.0);
  V5 x;
  x << 5.0, 0.4, 0.3, 0.0, 10.0;
  V5 f0;
  ASSERT_EQ(car.Rhs<double>(x, p, &f0), EvalStatus::kOk);
  ASSERT_TRUE(f0.allFinite());
  for (double dOmega : {1e-3, 1e-6, 1e-9}) {
    for (double s : {-1.0, 1.0}) {
      V5 xs = x;
      xs[3] = s * dOmega;
      V5 fs;
      ASSERT_EQ(car.Rhs<double>(xs, p, &fs), EvalStatus::kOk);
      // The totally sliding force mu Fz s/|s| is Lipschitz in r Omega with
      // constant ~ mu Fz / |s| ~ 3500 N / 5 m/s, so f moves by O(dOmega r).
      EXPECT_LT((fs - f0).norm(), 1e3 * dOmega * car.params().r + 1e-9) << dOmega;
    }
  }
  Vec<double, 4> h;
  V5 xb = x;
  xb[3] = -0.5;
  car.Switching<double>(xb, p, &h);
  EXPECT_LT(h[SingleTrack5::kWheelSpeedRear], 0.0);
  EXPECT_GE(h[SingleTrack5::kAdhesionRear], 0.0);  // a locked or reversed wheel slides
}

TEST(SingleTrack5, UndefinedOnlyWhereWheelAndCentreRest) {
  const SingleTrack5 car;
  const P2 p(0.0, 0.0);
  V5 x = V5::Zero();
  V5 f;
  EXPECT_EQ(car.Rhs<double>(x, p, &f), EvalStatus::kUndefined);
  x[0] = 1e-12;  // the centres move: defined
  EXPECT_EQ(car.Rhs<double>(x, p, &f), EvalStatus::kOk);
  EXPECT_TRUE(f.allFinite());
  VehicleParams vp;
  vp.tire.standstill_eps = 0.05;  // the documented regularisation
  const SingleTrack5 reg(vp);
  x.setZero();
  ASSERT_EQ(reg.Rhs<double>(x, p, &f), EvalStatus::kOk);
  EXPECT_EQ(f.norm(), 0.0);  // at rest with no input nothing moves
}

TEST(VehicleParams, DerivedQuantitiesOfEquation8) {
  const VehicleParams vp;
  EXPECT_DOUBLE_EQ(vp.l(), 2.5);
  EXPECT_DOUBLE_EQ(vp.m(), 1400.0);
  EXPECT_DOUBLE_EQ(vp.p(), 100.0 * (1.0 - 1.5));
  EXPECT_DOUBLE_EQ(vp.J(), 2500.0 + 100.0 * (2.25 + 1.0) + 2.0 * 2.77);
}

TEST(VehicleParams, LookupByNameAndErrors) {
  VehicleParams vp;
  SetParam(&vp, "mu", 0.9);
  EXPECT_EQ(vp.tire.mu, 0.9);
  ApplyAssignment(&vp, "k_x=3e6");
  EXPECT_EQ(GetParam(vp, "k_x"), 3e6);
  EXPECT_EQ(GetParam(vp, "l"), 2.5);
  EXPECT_THROW(SetParam(&vp, "l", 3.0), std::invalid_argument);  // derived
  EXPECT_THROW(SetParam(&vp, "mass", 3.0), std::invalid_argument);
  EXPECT_THROW(SetParam(&vp, "m_v", std::nan("")), std::invalid_argument);
  EXPECT_THROW(ApplyAssignment(&vp, "m_v"), std::invalid_argument);
  EXPECT_THROW(ApplyAssignment(&vp, "m_v=abc"), std::invalid_argument);
  VehicleParams bad;
  bad.m_v = -1.0;
  try {
    SingleTrack5 car(bad);
    FAIL() << "negative mass accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("m_v"), std::string::npos);
  }
}

}  // namespace
}  // namespace vbif::vehicle

namespace vbif::vehicle {
namespace {

TEST(VehicleParams, Table1FileReproducesTheDefaults) {
  VehicleParams vp;
  vp.m_v = 1.0;  // overwritten by the file
  LoadParamsToml(&vp, std::string(VBIF_SOURCE_DIR) + "/examples/params/table1.toml");
  const VehicleParams def;
  for (const auto& [name, value] : ListParams(def)) EXPECT_EQ(GetParam(vp, name), value) << name;
}

}  // namespace
}  // namespace vbif::vehicle
