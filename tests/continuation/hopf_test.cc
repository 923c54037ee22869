// Hopf test functions, location and first Lyapunov coefficient on problems
// with known answers.
//
// Reference values (Kuznetsov's normalisation <q, q> = 1, <p, q> = 1, see hopf.h):
//  - Planar normal form x' = b x - w y + (a x - c y) r^2, y' = w x + b y +
//    (c x + a y) r^2: with q = (1, -i)/sqrt(2) the centre-manifold coordinate
//    is z = (x + i y)/sqrt(2), so z' = i w z + 2 (a + i c) z |z|^2 at b = 0
//    and l1 = Re(2 (a + i c)) / w = 2 a / w. For the textbook form with
//    w = 1, a = s = +-1 this is l1 = 2 s (not s).
//  - General planar quadratic + cubic terms in the coordinates of
//    A = [0 -w; w 0]: Kuznetsov's planar formula
//    l1 = (f_xxx + f_xyy + g_xxy + g_yyy)/(8w)
//         + (f_xy (f_xx + f_yy) - g_xy (g_xx + g_yy) - f_xx g_xx + f_yy g_yy)/(8w^2),
//    i.e. 2/w times Guckenheimer-Holmes' coefficient a (their eq. 3.4.11),
//    an independent check of the h11 and h20 terms.
//  - Lorenz (sigma = 10, b = 8/3): at C+ = (s, s, r - 1), s = sqrt(b (r - 1)),
//    the characteristic polynomial is l^3 + (sigma + b + 1) l^2 + b (sigma + r) l
//    + 2 sigma b (r - 1). l = i w solves it iff w^2 = b (sigma + r) and
//    (sigma + b + 1) b (sigma + r) = 2 sigma b (r - 1), i.e.
//    r_H = sigma (sigma + b + 3)/(sigma - b - 1) = 470/19 and
//    w^2 = b (sigma + r_H) = 1760/19. Subcritical (l1 > 0), a classical fact.
//  - Brusselator x' = a - (b + 1) x + x^2 y, y' = b x - x^2 y: at (a, b/a),
//    J = [b - 1, a^2; -b, -a^2], trace b - 1 - a^2, det a^2: Hopf at
//    b = 1 + a^2 with w = a. Derivation of l1 (u = x - a, v = y - b/a): the
//    nonlinearity is (1, -1) N with N = (b/a) u^2 + 2 a u v + u^2 v, so
//    B = e beta, beta(s, t) = (2b/a) s1 t1 + 2a (s1 t2 + s2 t1), and
//    C = e 2 (s1 t1 r2 + s1 t2 r1 + s2 t1 r1), e = (1, -1). With
//    q~ = (a, i - a) (A q~ = i a q~), p~ = (a - i, a) (A^T p~ = -i a p~):
//    <p~, q~> = 2 i a, ||q~||^2 = 1 + 2a^2 =: N^2, and <p, e s> = N s / (2a) for
//    q = q~/N, p = (i N / 2a) p~. Then beta(q~, conj q~) = 2a (1 - a^2),
//    beta(q~, q~) = 2a (1 - a^2) + 4 i a^2, A^{-1} e = (0, 1/a^2),
//    (2 i a - A)^{-1} e = (-2i/(3a), (1 + 2 i a)/(3 a^2)), and
//    Re[C + 2 B(q~, h11) + B(conj q~, h20)] = -6a^3 - 8a(1 - a^2) + 4a(1 - a^2)
//    = -2a (a^2 + 2). Scaling back (a factor 1/N^3 from q, N/(2a) from p):
//    Re G21 = -(a^2 + 2)/(1 + 2a^2), so
//        l1 = -(a^2 + 2) / (2 a (1 + 2 a^2))     (a = 1: -1/2; a = 2: -1/6),
//    supercritical. Checked independently below by simulating the stable
//    cycle: its mean |<p, x - x*>|^2 tends to -mu / (w l1).
#include "vbif/continuation/hopf.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <complex>
#include <cstdio>
#include <limits>
#include <numbers>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "vbif/core/eigen_instances.h"
#include "vbif/core/model.h"
#include "vbif/core/vector_field.h"
#include "reference_models.h"

namespace vbif {
namespace {

using reference::Brusselator;
using reference::Lorenz;

using Eigen::MatrixXcd;
using Eigen::MatrixXd;
using Eigen::VectorXcd;
using Eigen::VectorXd;
using Complex = std::complex<double>;

// Expects `fn` to throw std::invalid_argument whose message contains `field`.
template <class Fn>
void ExpectThrowsNaming(Fn fn, const std::string& field) {
  try {
    fn();
    ADD_FAILURE() << "no exception; expected one naming " << field;
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(field), std::string::npos)
        << "message '" << e.what() << "' does not name " << field;
  }
}

// ---------------------------------------------------------------------------
// Models.

// Planar system x' = beta x - w y + f(x, y), y' = w x + beta y + g(x, y)
// with f, g quadratic + cubic: f = sum fc[k] m_k(x, y) over the monomials
// m = (x^2, x y, y^2, x^3, x^2 y, x y^2, y^3). Parameter: beta.
struct PlanarHopf {
  static constexpr int kDim = 2, kNumParams = 1, kNumSwitching = 0;
  double w = 1.0;
  std::array<double, 7> fc{}, gc{};
  std::vector<VariableInfo> States() const { return {{"x", "1", ""}, {"y", "1", ""}}; }
  std::vector<VariableInfo> Params() const { return {{"beta", "1/s", ""}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, 2>& s, const Vec<T, 1>& p, Vec<T, 2>* ds) const {
    const T x = s[0], y = s[1];
    const std::array<T, 7> m = {x * x, x * y, y * y, x * x * x, x * x * y, x * y * y, y * y * y};
    T f = p[0] * x - w * y, g = w * x + p[0] * y;
    for (int k = 0; k < 7; ++k) {
      f += fc[k] * m[k];
      g += gc[k] * m[k];
    }
    (*ds)[0] = f;
    (*ds)[1] = g;
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, 2>&, const Vec<T, 1>&, Vec<T, 0>*) const {}

  // Kuznetsov's planar formula (header comment) at beta = 0.
  double ExactL1() const {
    const double fxx = 2 * fc[0], fxy = fc[1], fyy = 2 * fc[2];
    const double gxx = 2 * gc[0], gxy = gc[1], gyy = 2 * gc[2];
    const double fxxx = 6 * fc[3], fxyy = 2 * fc[5], gxxy = 2 * gc[4], gyyy = 6 * gc[6];
    return (fxxx + fxyy + gxxy + gyyy) / (8 * w) +
           (fxy * (fxx + fyy) - gxy * (gxx + gyy) - fxx * gxx + fyy * gyy) / (8 * w * w);
  }
};

// The normal form x' = beta x - w y + (a x - c y)(x^2 + y^2),
// y' = w x + beta y + (c x + a y)(x^2 + y^2) as a PlanarHopf.
PlanarHopf NormalForm(double w, double a, double c) {
  PlanarHopf m;
  m.w = w;
  m.fc = {0, 0, 0, a, -c, a, -c};
  m.gc = {0, 0, 0, c, a, c, a};
  return m;
}

// A planar system embedded in R^N: xi = Q^T x, xi_0, xi_1 follow PlanarHopf,
// xi_k' = -k xi_k + xi_0^2 (k >= 2, coupled one way), x' = Q xi'. With Q
// orthogonal <q, q> is preserved, so l1 equals the planar value.
template <int N>
struct EmbeddedHopf {
  static constexpr int kDim = N, kNumParams = 1, kNumSwitching = 0;
  PlanarHopf planar;
  Eigen::Matrix<double, N, N> q;
  std::vector<VariableInfo> States() const {
    static const char* const kNames[] = {"x0", "x1", "x2", "x3", "x4", "x5", "x6", "x7"};
    static_assert(N <= 8);
    std::vector<VariableInfo> v;
    for (int i = 0; i < N; ++i) v.push_back({kNames[i], "1", ""});
    return v;
  }
  std::vector<VariableInfo> Params() const { return {{"beta", "1/s", ""}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, N>& x, const Vec<T, 1>& p, Vec<T, N>* dx) const {
    Vec<T, N> xi, dxi;
    for (int i = 0; i < N; ++i) {
      xi[i] = T(0.0);
      for (int k = 0; k < N; ++k) xi[i] += q(k, i) * x[k];
    }
    Vec<T, 2> s(xi[0], xi[1]), ds;
    planar.Rhs<T>(s, p, &ds);
    dxi[0] = ds[0];
    dxi[1] = ds[1];
    for (int i = 2; i < N; ++i) dxi[i] = -double(i) * xi[i] + xi[0] * xi[0];
    for (int i = 0; i < N; ++i) {
      (*dx)[i] = T(0.0);
      for (int k = 0; k < N; ++k) (*dx)[i] += q(i, k) * dxi[k];
    }
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, N>&, const Vec<T, 1>&, Vec<T, 0>*) const {}
};

// f_i(x) = sum_jk Q_ijk x_j x_k + sum_jkl T_ijkl x_j x_k x_l + L x (n = 3),
// coefficients from a fixed seed. Its exact forms are below.
struct Polynomial3 {
  static constexpr int kDim = 3, kNumParams = 1, kNumSwitching = 0;
  double lin[3][3], quad[3][3][3], cub[3][3][3][3];
  Polynomial3() {
    std::mt19937 gen(7);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (auto& r : lin) for (double& v : r) v = u(gen);
    for (auto& a : quad) for (auto& b : a) for (double& v : b) v = u(gen);
    for (auto& a : cub) for (auto& b : a) for (auto& c : b) for (double& v : c) v = u(gen);
  }
  std::vector<VariableInfo> States() const { return {{"x0", "", ""}, {"x1", "", ""}, {"x2", "", ""}}; }
  std::vector<VariableInfo> Params() const { return {{"p", "", ""}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, 3>& x, const Vec<T, 1>& p, Vec<T, 3>* dx) const {
    for (int i = 0; i < 3; ++i) {
      T f = p[0] * 0.0;
      for (int j = 0; j < 3; ++j) {
        f += lin[i][j] * x[j];
        for (int k = 0; k < 3; ++k) {
          f += quad[i][j][k] * x[j] * x[k];
          for (int l = 0; l < 3; ++l) f += cub[i][j][k][l] * x[j] * x[k] * x[l];
        }
      }
      (*dx)[i] = f;
    }
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, 3>&, const Vec<T, 1>&, Vec<T, 0>*) const {}

  // Exact D^2 f(x)[u, v]: the symmetrised second derivative of each monomial.
  VectorXcd B(const VectorXd& x, const VectorXcd& u, const VectorXcd& v) const {
    VectorXcd out = VectorXcd::Zero(3);
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        for (int k = 0; k < 3; ++k) {
          out[i] += quad[i][j][k] * (u[j] * v[k] + v[j] * u[k]);
          for (int l = 0; l < 3; ++l)
            out[i] += cub[i][j][k][l] * (u[j] * v[k] * x[l] + v[j] * u[k] * x[l] +
                                         u[j] * x[k] * v[l] + v[j] * x[k] * u[l] +
                                         x[j] * u[k] * v[l] + x[j] * v[k] * u[l]);
        }
    return out;
  }
  // Exact D^3 f[u, v, w]: the sum over the 6 orderings of (u, v, w).
  VectorXcd C(const VectorXcd& u, const VectorXcd& v, const VectorXcd& w) const {
    VectorXcd out = VectorXcd::Zero(3);
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        for (int k = 0; k < 3; ++k)
          for (int l = 0; l < 3; ++l)
            out[i] += cub[i][j][k][l] *
                      (u[j] * v[k] * w[l] + u[j] * w[k] * v[l] + v[j] * u[k] * w[l] +
                       v[j] * w[k] * u[l] + w[j] * u[k] * v[l] + w[j] * v[k] * u[l]);
    return out;
  }
};

VectorXd Param(double v) { return VectorXd::Constant(1, v); }

// A deterministic orthogonal N x N matrix (QR of a seeded random matrix).
template <int N>
Eigen::Matrix<double, N, N> RandomOrthogonal(unsigned seed) {
  std::mt19937 gen(seed);
  std::normal_distribution<double> d;
  Eigen::Matrix<double, N, N> m;
  for (int i = 0; i < N; ++i)
    for (int k = 0; k < N; ++k) m(i, k) = d(gen);
  Eigen::HouseholderQR<Eigen::Matrix<double, N, N>> qr(m);
  return qr.householderQ();
}

// ---------------------------------------------------------------------------
// Bialternate product and the test functions.

TEST(BialternateHopfTest, ZeroAtHopfAndAtNeutralSaddle) {
  MatrixXd hopf(2, 2);
  hopf << 0, -2, 2, 0;
  // 2J (.) I of a 2 x 2 matrix is its trace: exactly 0 here.
  EXPECT_EQ(BialternateHopfTest(hopf), 0.0);
  const BialternateZero zh = ClassifyBialternateZeroOfJacobian(hopf);
  EXPECT_EQ(zh.kind, BialternateZeroKind::kHopf);
  EXPECT_NEAR(zh.omega, 2.0, 1e-14);  // eigenvalues of a 2x2 rotation: exact to rounding

  MatrixXd saddle = Eigen::Vector3d(1, -1, -3).asDiagonal();
  // Diagonal J: 2J (.) I is diagonal with the pair sums 0, -2, -4: det exactly 0.
  EXPECT_EQ(BialternateHopfTest(saddle), 0.0);
  const BialternateZero zs = ClassifyBialternateZeroOfJacobian(saddle);
  EXPECT_EQ(zs.kind, BialternateZeroKind::kNeutralSaddle);
  EXPECT_EQ(zs.kappa, 1.0);
  EXPECT_TRUE(IsNeutralSaddle(Eigen::Vector3cd(1, -1, -3)));
  EXPECT_FALSE(IsNeutralSaddle(Eigen::Vector3cd(Complex(0, 2), Complex(0, -2), -3)));

  // A complex quadruple +-1 +- 2i is a neutral saddle too (not Hopf).
  Eigen::Vector4cd quad(Complex(1, 2), Complex(1, -2), Complex(-1, 2), Complex(-1, -2));
  EXPECT_EQ(ClassifyBialternateZero(VectorXcd(quad)).kind, BialternateZeroKind::kNeutralSaddle);
  // A double zero (nilpotent Jordan block).
  MatrixXd bt(2, 2);
  bt << 0, 1, 0, 0;
  EXPECT_EQ(ClassifyBialternateZero(VectorXcd(Eigen::Vector2cd(0, 0))).kind, BialternateZeroKind::kDoubleZero);
  EXPECT_EQ(BialternateHopfTest(bt), 0.0);

  // Near (not at) the zero a Hopf pair is still told from a neutral saddle
  // by which pair is nearest lambda_i + lambda_j = 0.
  Eigen::Vector4cd near(Complex(1e-9, 3), Complex(1e-9, -3), Complex(-0.5, 0), Complex(2, 0));
  const BialternateZero zn = ClassifyBialternateZero(VectorXcd(near));
  EXPECT_EQ(zn.kind, BialternateZeroKind::kHopf);
  EXPECT_NEAR(zn.pair_sum, 2e-9, 1e-20);
  EXPECT_EQ(zn.first, Complex(1e-9, 3));
}

TEST(BialternateHopfTest, EigenvaluesArePairSumsAndSignMatchesTheirProduct) {
  std::mt19937 gen(3);
  std::normal_distribution<double> d;
  for (int n : {3, 4, 6}) {
    MatrixXd j(n, n);
    for (int i = 0; i < n; ++i)
      for (int k = 0; k < n; ++k) j(i, k) = d(gen);
    const VectorXcd lam = Eigen::EigenSolver<MatrixXd>(j, false).eigenvalues();
    const MatrixXd b = BialternateProduct(j);
    ASSERT_EQ(b.rows(), n * (n - 1) / 2);
    VectorXcd mu = Eigen::EigenSolver<MatrixXd>(b, false).eigenvalues();
    std::vector<bool> used(mu.size(), false);
    Complex prod = 1.0;
    for (int i = 0; i < n; ++i)
      for (int k = i + 1; k < n; ++k) {
        const Complex s = lam[i] + lam[k];
        prod *= s;
        Eigen::Index best = -1;
        for (Eigen::Index m = 0; m < mu.size(); ++m)
          if (!used[m] && (best < 0 || std::abs(mu[m] - s) < std::abs(mu[best] - s))) best = m;
        used[best] = true;
        // Eigenvalues of O(1) random matrices: errors ~ 1e-15 x condition
        // (< 1e3 for these seeds); 1e-10 is far above that and far below
        // the O(0.1) spacing of the sums.
        EXPECT_NEAR(std::abs(mu[best] - s), 0.0, 1e-10) << "n = " << n;
      }
    const double psi = BialternateHopfTest(j);
    // |psi| = prod |l_i + l_k| / (|l_i| + |l_k|) <= 1 (up to rounding).
    EXPECT_LE(std::abs(psi), 1.0 + 1e-12);
    EXPECT_NEAR(psi, prod.real() / [&] {
      double d = 1.0;
      for (int i = 0; i < n; ++i)
        for (int k = i + 1; k < n; ++k) d *= std::abs(lam[i]) + std::abs(lam[k]);
      return d;
    }(), 1e-10 * std::abs(psi));  // det by LU vs eigenvalues: ~1e-13 x condition
    EXPECT_EQ(BialternateHopfTest(j, lam), psi);
    EXPECT_EQ(psi > 0.0, prod.real() > 0.0) << "n = " << n;
    // Invariance under J -> c J: only rounding (1e-13 relative) differs.
    EXPECT_NEAR(BialternateHopfTest(3.7 * j), psi, 1e-13 * std::abs(psi));
  }
}

// In 20 dimensions (m = 190) the raw determinant of 2J (.) I overflows; the
// scaled test stays O(1), also for a strongly non-normal J (coupling 1: the
// eigenvector matrix has condition ~1e2), and regula falsi locates its zero.
TEST(BialternateHopfTest, LocatesHopfCrossingIn20DWithoutOverflow) {
  constexpr int n = 20;
  for (double coupling : {0.2, 1.0}) {
    std::mt19937 gen(11);
    std::normal_distribution<double> d;
    MatrixXd s = MatrixXd::Identity(n, n);
    for (int i = 0; i < n; ++i)
      for (int k = 0; k < n; ++k) s(i, k) += coupling * d(gen) / std::sqrt(double(n));
    const MatrixXd s_inv = s.inverse();
    const double omega = 1.5;
    auto jac = [&](double t) {
      MatrixXd dm = MatrixXd::Zero(n, n);
      dm(0, 0) = t;
      dm(1, 1) = t;
      dm(0, 1) = -omega;
      dm(1, 0) = omega;
      // 18 stable real eigenvalues, -1 ... -1e4 (a stiff spectrum).
      for (int i = 2; i < n; ++i) dm(i, i) = -std::pow(1e4, double(i - 2) / (n - 3));
      return MatrixXd(s * dm * s_inv);
    };
    const double raw = BialternateProduct(jac(0.1)).determinant();
    EXPECT_TRUE(!std::isfinite(raw) || std::abs(raw) > 1e300) << raw;
    double a = -0.3, b = 0.2;
    double fa = BialternateHopfTest(jac(a)), fb = BialternateHopfTest(jac(b));
    std::printf("[ bialternate 20-D ] coupling %g: raw det %.3e, psi(-0.3) = %.6e, psi(0.2) = %.6e\n",
                coupling, raw, fa, fb);
    // psi = prod_{i<k} (l_i + l_k) / (|l_i| + |l_k|) over the known spectrum
    // t +- i omega, mu_2..mu_19: O(1e-2) here (not 1e-113 as for the Hadamard
    // row-norm scaling). The LU determinant of the non-normal M agrees with it
    // to ~cond * eps; 1e-8 relative.
    auto expected = [&](double t) {
      std::vector<Complex> l = {Complex(t, omega), Complex(t, -omega)};
      for (int i = 2; i < n; ++i) l.push_back(-std::pow(1e4, double(i - 2) / (n - 3)));
      Complex p = 1.0;
      for (int i = 0; i < n; ++i)
        for (int k = i + 1; k < n; ++k) p *= (l[i] + l[k]) / (std::abs(l[i]) + std::abs(l[k]));
      return p.real();
    };
    EXPECT_NEAR(fa, expected(a), 1e-8 * std::abs(expected(a)));
    EXPECT_NEAR(fb, expected(b), 1e-8 * std::abs(expected(b)));
    EXPECT_GT(std::abs(fb), 1e-3);
    ASSERT_LT(fa * fb, 0.0);
    // Illinois regula falsi on [a, b], b the latest iterate.
    double t = b;
    for (int it = 0; it < 100 && std::abs(b - a) > 1e-14; ++it) {
      t = (a * fb - b * fa) / (fb - fa);
      const double ft = BialternateHopfTest(jac(t));
      ASSERT_TRUE(std::isfinite(ft));
      if (ft == 0.0) break;
      if (ft * fb < 0.0) {
        a = b;
        fa = fb;
      } else {
        fa *= 0.5;
      }
      b = t;
      fb = ft;
    }
    // psi has a simple zero at t = 0 with slope ~ -1/omega; the eigenvalues
    // of s D s^-1 carry rounding ~ eps ||J|| cond(s) ~ 1e-16 * 1e4 * 1e2 =
    // 1e-10, which bounds the located t.
    EXPECT_NEAR(t, 0.0, 1e-9) << "coupling " << coupling;
  }
}

TEST(HopfCriticalPair, PicksPairNearestAxisOrTrackedPair) {
  VectorXcd eig(5);
  eig << Complex(-1, 5), Complex(-1, -5), Complex(-0.1, 2), Complex(-0.1, -2), 3.0;
  ASSERT_TRUE(CriticalPairRealPart(eig).has_value());
  EXPECT_EQ(*CriticalPairRealPart(eig), -0.1);
  EXPECT_EQ(*CriticalComplexEigenvalue(eig), Complex(-0.1, 2));
  // Tracking from -0.9 - 5i follows the pair at Im = 5 (either sign accepted).
  EXPECT_EQ(*CriticalPairRealPart(eig, Complex(-0.9, -5)), -1.0);
  VectorXcd real(3);
  real << 1.0, -2.0, -3.0;
  EXPECT_FALSE(CriticalPairRealPart(real).has_value());
  EXPECT_FALSE(CriticalPairRealPart(real, Complex(0, 1)).has_value());
}

// ---------------------------------------------------------------------------
// Multilinear forms.

TEST(LyapunovMultilinearForms, ExactOnCubicPolynomialField) {
  const Polynomial3 model;
  const VectorField vf = MakeVectorField(model);
  VectorXd x(3);
  x << 0.3, -0.7, 1.2;
  VectorXcd u(3), v(3), w(3);
  u << Complex(0.5, -1.0), Complex(1.2, 0.3), Complex(-0.4, 0.8);
  v << Complex(-0.9, 0.2), Complex(0.1, 0.6), Complex(0.7, -0.5);
  w << Complex(0.3, 0.3), Complex(-1.1, 0.0), Complex(0.2, 0.9);
  VectorXcd b, c;
  ASSERT_EQ(BilinearForm(vf, x, Param(0.0), u, v, &b), EvalStatus::kOk);
  ASSERT_EQ(TrilinearForm(vf, x, Param(0.0), u, v, w, &c), EvalStatus::kOk);
  const VectorXcd b_exact = model.B(x, u, v), c_exact = model.C(u, v, w);
  // J is quadratic in x, so the central differences are exact but for
  // rounding: B ~ eps ||J|| / h_B = 2e-16 * O(10) / 6e-6 ~ 4e-10 relative,
  // C ~ eps ||J|| / h_C^2 = 2e-16 * O(10) / 1.5e-8 ~ 1.5e-7 worst case (the
  // mixed differences combine four evaluations; typical errors are ~1e-9).
  const double eb = (b - b_exact).lpNorm<Eigen::Infinity>() / b_exact.lpNorm<Eigen::Infinity>();
  const double ec = (c - c_exact).lpNorm<Eigen::Infinity>() / c_exact.lpNorm<Eigen::Infinity>();
  EXPECT_LT(eb, 1e-8) << eb;
  EXPECT_LT(ec, 1e-7) << ec;
  std::printf("[ multilinear ] relative error B %.2e, C %.2e\n", eb, ec);
  // Symmetry B(u, v) = B(v, u), up to the same rounding.
  VectorXcd b2;
  ASSERT_EQ(BilinearForm(vf, x, Param(0.0), v, u, &b2), EvalStatus::kOk);
  EXPECT_LT((b2 - b).lpNorm<Eigen::Infinity>() / b_exact.lpNorm<Eigen::Infinity>(), 1e-8);
}

TEST(LyapunovMultilinearForms, QuadraticFieldHasZeroTrilinearForm) {
  // Lorenz is quadratic: C = 0 up to rounding of the second difference of a
  // linear J, ~ eps ||J|| / h_C^2 ~ 2e-16 * 30 / 1.5e-8 / (x scale^2 ~ 64) ~ 1e-8.
  const VectorField vf = MakeVectorField(Lorenz{});
  VectorXd x(3), p(3);
  x << 7.9, 7.9, 23.7;
  p << 10.0, 24.7, 8.0 / 3.0;
  VectorXcd u = VectorXcd::Ones(3), c;
  ASSERT_EQ(TrilinearForm(vf, x, p, u, u, u, &c), EvalStatus::kOk);
  EXPECT_LT(c.lpNorm<Eigen::Infinity>(), 1e-7);
  VectorXcd b;
  ASSERT_EQ(BilinearForm(vf, x, p, u, u, &b), EvalStatus::kOk);
  // Exact: B(u, u) = (0, -2 u0 u2, 2 u0 u1) = (0, -2, 2).
  EXPECT_NEAR(std::abs(b[0]), 0.0, 1e-9);
  EXPECT_NEAR(std::abs(b[1] - Complex(-2.0)), 0.0, 1e-9);
  EXPECT_NEAR(std::abs(b[2] - Complex(2.0)), 0.0, 1e-9);
}

// ---------------------------------------------------------------------------
// Hopf normal forms.

TEST(LocateHopf, NormalFormExactPointAndLyapunovCoefficient) {
  for (double s : {1.0, -1.0}) {
    const VectorField vf = MakeVectorField(NormalForm(1.0, s, 0.0));
    // Start off the point (beta = 0.2) and off the equilibrium.
    const HopfResult h = LocateHopf(vf, Eigen::Vector2d(0.01, -0.02), Param(0.2), 0);
    ASSERT_EQ(h.status, HopfStatus::kConverged) << h.message;
    // The Hopf system is well conditioned here (O(1) entries): the solution
    // is exact to a few ulps.
    EXPECT_NEAR(h.param_value, 0.0, 1e-13);
    EXPECT_NEAR(h.omega, 1.0, 1e-13);
    EXPECT_LT(h.x.lpNorm<Eigen::Infinity>(), 1e-13);
    EXPECT_LT(std::abs(h.critical_real_part), 1e-13);
    EXPECT_NEAR(h.eigenvector.norm(), 1.0, 1e-14);
    EXPECT_NEAR(std::abs(h.adjoint_eigenvector.dot(h.eigenvector) - 1.0), 0.0, 1e-14);
    const LyapunovResult l = FirstLyapunovCoefficient(vf, h);
    ASSERT_EQ(l.status, LyapunovStatus::kOk) << l.message;
    // Exact value 2 s (header comment). Cubic field at x = 0: the second
    // differences are exact but for rounding, eps / h_C^2 ~ 1.5e-8 relative.
    EXPECT_NEAR(l.l1, 2.0 * s, 1e-7);
    EXPECT_EQ(l.criticality, s < 0 ? HopfCriticality::kSupercritical : HopfCriticality::kSubcritical);
    EXPECT_LT(l.l1_error_estimate, 1e-7);
    std::printf("[ normal form ] s = %+g: l1 = %.15f (error %.1e), |Re lambda| = %.1e\n", s, l.l1,
                std::abs(l.l1 - 2 * s), std::abs(h.critical_real_part));
  }
}

TEST(LocateHopf, GeneralCubicNormalFormGivesTwoAOverOmega) {
  const double w = 2.5, a = -0.7, c = 1.3;
  const VectorField vf = MakeVectorField(NormalForm(w, a, c));
  const HopfResult h = LocateHopf(vf, Eigen::Vector2d(0, 0), Param(-0.3), 0);
  ASSERT_EQ(h.status, HopfStatus::kConverged) << h.message;
  EXPECT_NEAR(h.omega, w, 1e-13 * w);
  const LyapunovResult l = FirstLyapunovCoefficient(vf, h);
  ASSERT_EQ(l.status, LyapunovStatus::kOk) << l.message;
  // l1 = 2 a / w (header comment); G21 = 4 (a + i c) exactly. Tolerance as
  // in the s = +-1 case, scaled by |l1|.
  EXPECT_NEAR(l.l1, 2.0 * a / w, 1e-7 * std::abs(2.0 * a / w));
  EXPECT_NEAR(std::abs(l.g21 - 4.0 * Complex(a, c)), 0.0, 1e-6);
  EXPECT_EQ(l.criticality, HopfCriticality::kSupercritical);

  // c alone (a = 0) gives Re G21 = 0: degenerate (Bautin candidate).
  const VectorField vf0 = MakeVectorField(NormalForm(w, 0.0, c));
  const HopfResult h0 = LocateHopf(vf0, Eigen::Vector2d(0, 0), Param(0.1), 0);
  ASSERT_EQ(h0.status, HopfStatus::kConverged) << h0.message;
  const LyapunovResult l0 = FirstLyapunovCoefficient(vf0, h0);
  ASSERT_EQ(l0.status, LyapunovStatus::kOk);
  EXPECT_EQ(l0.criticality, HopfCriticality::kDegenerate) << l0.l1;
}

TEST(LocateHopf, QuadraticTermsMatchPlanarFormula) {
  // Quadratic terms enter l1 through h11 and h20; compare with Kuznetsov's
  // planar formula (= 2/w x Guckenheimer-Holmes' a), several coefficient sets.
  std::mt19937 gen(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 4; ++trial) {
    PlanarHopf m;
    m.w = 0.5 + 2.0 * std::abs(u(gen));
    for (int k = 0; k < 7; ++k) {
      m.fc[k] = u(gen);
      m.gc[k] = u(gen);
    }
    const VectorField vf = MakeVectorField(m);
    const HopfResult h = LocateHopf(vf, Eigen::Vector2d(0, 0), Param(0.05), 0);
    ASSERT_EQ(h.status, HopfStatus::kConverged) << h.message;
    EXPECT_NEAR(h.param_value, 0.0, 1e-12);
    EXPECT_LT(h.x.norm(), 1e-12);
    const LyapunovResult l = FirstLyapunovCoefficient(vf, h);
    ASSERT_EQ(l.status, LyapunovStatus::kOk) << l.message;
    const double exact = m.ExactL1();
    // Relative to the size of the terms (they partly cancel): FD rounding
    // ~1e-8 of the C term, ~1e-10 of the B terms.
    const double scale = (std::abs(l.cubic_term) + 2 * std::abs(l.h11_term) +
                          std::abs(l.h20_term)) / (2 * m.w);
    EXPECT_NEAR(l.l1, exact, 1e-7 * scale) << "trial " << trial;
    std::printf("[ planar ] trial %d: l1 = %.12f exact %.12f\n", trial, l.l1, exact);
  }
}

TEST(LocateHopf, EmbeddedNormalFormIn5DKeepsL1UnderOrthogonalChange) {
  EmbeddedHopf<5> m;
  m.planar = NormalForm(1.3, -0.8, 0.4);
  m.planar.fc[0] = 0.6;  // a quadratic term too: xi_0' += 0.6 xi_0^2
  m.planar.gc[1] = -0.9;  // xi_1' -= 0.9 xi_0 xi_1
  m.q = RandomOrthogonal<5>(9);
  const VectorField vf = MakeVectorField(m);
  VectorXd x0 = VectorXd::Constant(5, 0.01);
  const HopfResult h = LocateHopf(vf, x0, Param(0.15), 0);
  ASSERT_EQ(h.status, HopfStatus::kConverged) << h.message;
  EXPECT_NEAR(h.param_value, 0.0, 1e-12);
  EXPECT_NEAR(h.omega, 1.3, 1e-12);
  EXPECT_LT(std::abs(h.critical_real_part), 1e-12);
  const LyapunovResult l = FirstLyapunovCoefficient(vf, h);
  ASSERT_EQ(l.status, LyapunovStatus::kOk) << l.message;
  // The planar value (the stable directions are driven by, but do not feed
  // back into, the planar subsystem); tolerance as in the planar test.
  EXPECT_NEAR(l.l1, m.planar.ExactL1(), 1e-7 * std::abs(m.planar.ExactL1()));
}

// ---------------------------------------------------------------------------
// Lorenz.

TEST(LocateHopf, LorenzSubcriticalHopfAt470Over19) {
  const double sigma = 10.0, b = 8.0 / 3.0, r0 = 23.0;
  const VectorField vf = MakeVectorField(Lorenz{});
  const double s0 = std::sqrt(b * (r0 - 1.0));
  VectorXd x0(3), p0(3);
  x0 << s0, s0, r0 - 1.0;
  p0 << sigma, r0, b;
  const HopfResult h = LocateHopf(vf, x0, p0, 1);
  ASSERT_EQ(h.status, HopfStatus::kConverged) << h.message;
  const double r_h = 470.0 / 19.0, w_h = std::sqrt(1760.0 / 19.0);
  // A well-conditioned 11 x 11 system with O(25) entries: the located r is
  // exact to ~1e-14 relative; 1e-10 absolute is the requirement.
  EXPECT_NEAR(h.param_value, r_h, 1e-10);
  EXPECT_NEAR(h.omega * h.omega, b * (sigma + h.param_value), 1e-10 * b * (sigma + r_h));
  EXPECT_NEAR(h.omega, w_h, 1e-10);
  const double s_h = std::sqrt(b * (r_h - 1.0));
  EXPECT_NEAR(h.x[0], s_h, 1e-10);
  EXPECT_NEAR(h.x[1], s_h, 1e-10);
  EXPECT_NEAR(h.x[2], r_h - 1.0, 1e-10);
  // Eigenvalues: +-i w and -(sigma + b + 1) = -41/3.
  EXPECT_LT(std::abs(h.critical_real_part), 1e-10);
  EXPECT_NEAR(h.critical_eigenvalue.imag(), w_h, 1e-10);
  double third = 0.0;
  for (Eigen::Index i = 0; i < 3; ++i)
    if (std::abs(h.eigenvalues[i].imag()) < 1e-8) third = h.eigenvalues[i].real();
  EXPECT_NEAR(third, -41.0 / 3.0, 1e-10);
  EXPECT_LT(h.eigenvector_residual, 1e-12);
  EXPECT_LT(h.adjoint_residual, 1e-12);
  std::printf("[ lorenz ] r = %.15f (470/19 = %.15f), |Re lambda| = %.1e, %d iterations\n",
              h.param_value, r_h, std::abs(h.critical_real_part), h.iterations);

  const LyapunovResult l = FirstLyapunovCoefficient(vf, h);
  ASSERT_EQ(l.status, LyapunovStatus::kOk) << l.message;
  EXPECT_GT(l.l1, 0.0);
  EXPECT_EQ(l.criticality, HopfCriticality::kSubcritical);

  // Independent evaluation with the exact bilinear form of Lorenz,
  // B(u, v) = (0, -(u0 v2 + u2 v0), u0 v1 + u1 v0), C = 0, and eigenvectors
  // from Eigen's complex eigensolver.
  Eigen::Matrix3d a;
  a << -sigma, sigma, 0, 1, -1, -s_h, s_h, s_h, -b;
  Eigen::ComplexEigenSolver<Eigen::Matrix3cd> es(a.cast<Complex>());
  Eigen::ComplexEigenSolver<Eigen::Matrix3cd> est(a.transpose().cast<Complex>());
  int iq = 0, ip = 0;
  for (int i = 0; i < 3; ++i) {
    if (std::abs(es.eigenvalues()[i] - Complex(0, w_h)) < 1e-6) iq = i;
    if (std::abs(est.eigenvalues()[i] - Complex(0, -w_h)) < 1e-6) ip = i;
  }
  VectorXcd q = es.eigenvectors().col(iq);
  q /= q.norm();
  VectorXcd p = est.eigenvectors().col(ip);
  p /= std::conj(p.dot(q));
  auto bf = [](const VectorXcd& u, const VectorXcd& v) {
    VectorXcd o(3);
    o << 0.0, -(u[0] * v[2] + u[2] * v[0]), u[0] * v[1] + u[1] * v[0];
    return o;
  };
  const VectorXcd h11 = -a.cast<Complex>().lu().solve(bf(q, q.conjugate()));
  const VectorXcd h20 =
      (Complex(0, 2 * w_h) * Eigen::Matrix3cd::Identity() - a.cast<Complex>()).lu().solve(bf(q, q));
  const double l1_exact = (p.dot(2.0 * bf(q, h11) + bf(q.conjugate(), h20))).real() / (2 * w_h);
  // J is linear in x, so D J[v] by central differences is exact but for
  // rounding, eps ||J|| / h_B ~ 2e-16 * 30 / (6e-6 * 8) ~ 1e-10 relative.
  EXPECT_NEAR(l.l1, l1_exact, 1e-8 * std::abs(l1_exact));
  std::printf("[ lorenz ] l1 = %.12e, exact-B reference %.12e (rel. diff %.1e)\n", l.l1, l1_exact,
              std::abs(l.l1 / l1_exact - 1));
}

// ---------------------------------------------------------------------------
// Brusselator.

double BrusselatorL1(double a) { return -(a * a + 2.0) / (2.0 * a * (1.0 + 2.0 * a * a)); }

TEST(LocateHopf, BrusselatorSupercriticalHopfWithAnalyticL1) {
  const VectorField vf = MakeVectorField(Brusselator{});
  for (double a : {1.0, 2.0, 0.5}) {
    const double b0 = 1.0 + a * a + 0.1;
    const HopfResult h = LocateHopf(vf, Eigen::Vector2d(a, b0 / a), Eigen::Vector2d(a, b0), 1);
    ASSERT_EQ(h.status, HopfStatus::kConverged) << h.message;
    // O(1) well-conditioned system: exact to ~1e-14.
    EXPECT_NEAR(h.param_value, 1.0 + a * a, 1e-12);
    EXPECT_NEAR(h.omega, a, 1e-12);
    EXPECT_LT(std::abs(h.critical_real_part), 1e-12);
    const LyapunovResult l = FirstLyapunovCoefficient(vf, h);
    ASSERT_EQ(l.status, LyapunovStatus::kOk) << l.message;
    // Cubic field: the differences are exact but for rounding (C term,
    // ~ eps / h_C^2 ~ 1.5e-8 relative); 1e-7 relative.
    EXPECT_NEAR(l.l1, BrusselatorL1(a), 1e-7 * std::abs(BrusselatorL1(a)));
    EXPECT_EQ(l.criticality, HopfCriticality::kSupercritical);
    std::printf("[ brusselator ] a = %g: l1 = %.12f, analytic %.12f (rel. error %.1e)\n", a, l.l1,
                BrusselatorL1(a), std::abs(l.l1 / BrusselatorL1(a) - 1));
  }
}

TEST(LocateHopf, BrusselatorL1MatchesSimulatedCycleAmplitude) {
  // Independent check of the value and normalisation of l1: at b = 1 + a^2
  // + delta the equilibrium has Re lambda = mu = delta/2 and the stable
  // cycle has, on average over a period, |z|^2 = -mu / (w l1) (normal form
  // z' = (mu + i w) z + w l1 z |z|^2), with z = <p, x - x*> up to terms that
  // average out at O(|z|^3) and corrections O(mu) relative.
  const double a = 1.0;
  const VectorField vf = MakeVectorField(Brusselator{});
  const HopfResult h = LocateHopf(vf, Eigen::Vector2d(a, 2.1 / a), Eigen::Vector2d(a, 2.1), 1);
  ASSERT_EQ(h.status, HopfStatus::kConverged) << h.message;
  const VectorXcd p = h.adjoint_eigenvector;
  const Brusselator model;
  auto measure = [&](double delta) {
    const double b = 1.0 + a * a + delta;
    const Eigen::Vector2d xs(a, b / a), pv(a, b);
    auto rhs = [&](const Eigen::Vector2d& x) {
      Eigen::Vector2d dx;
      model.Rhs<double>(x, pv, &dx);
      return dx;
    };
    // Start on twice the expected |z|^2 (any nearby start converges: the
    // cycle attracts at rate 2 mu); integrate 12 / (2 mu) for transients.
    const double mu = 0.5 * delta;
    const double z0 = std::sqrt(2.0 * mu / (a * 0.5));
    Eigen::Vector2d x = xs + 2.0 * (z0 * h.eigenvector).real();
    const double dt = 0.02;  // RK4: amplitude drift (w dt)^6/144 per step, negligible vs mu
    const int transient = static_cast<int>(12.0 / (2.0 * mu) / dt);
    const int average = static_cast<int>(50 * 2.0 * std::numbers::pi / a / dt);  // 50 periods
    auto step = [&] {
      const Eigen::Vector2d k1 = rhs(x), k2 = rhs(x + 0.5 * dt * k1), k3 = rhs(x + 0.5 * dt * k2),
                            k4 = rhs(x + dt * k3);
      x += dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    };
    for (int i = 0; i < transient; ++i) step();
    double sum = 0.0;
    for (int i = 0; i < average; ++i) {
      step();
      sum += std::norm(p.dot((x - xs).cast<Complex>()));
    }
    const double z2 = sum / average;
    return -mu / (a * z2);  // the l1 estimate
  };
  const double l1_d1 = measure(4e-3), l1_d2 = measure(2e-3);
  // The estimate has an O(mu) error: Richardson extrapolation to mu = 0.
  const double l1_sim = 2.0 * l1_d2 - l1_d1;
  const LyapunovResult l = FirstLyapunovCoefficient(vf, h);
  ASSERT_EQ(l.status, LyapunovStatus::kOk);
  std::printf("[ brusselator sim ] l1 estimates %.6f (delta 4e-3), %.6f (2e-3), extrapolated %.6f;"
              " formula %.6f\n", l1_d1, l1_d2, l1_sim, l.l1);
  // What remains is O(mu^2) and the averaging over a non-integer number of
  // orbit periods (a ripple of relative size O(|z|) ~ 0.1, averaged over 50
  // periods); observed 3e-5 relative, 1e-3 leaves margin while a wrong
  // normalisation (a factor 2) or sign fails by far.
  EXPECT_NEAR(l1_sim, l.l1, 1e-3 * std::abs(l.l1));
}

TEST(LocateHopf, FromBracketOnBrusselatorBranch) {
  const VectorField vf = MakeVectorField(Brusselator{});
  const double a = 1.5;
  const double b1 = 1.0 + a * a - 0.2, b2 = 1.0 + a * a + 0.3;
  const HopfResult h = LocateHopf(vf, Eigen::Vector2d(a, b1 / a), Eigen::Vector2d(a, b1),
                                  Eigen::Vector2d(a, b2 / a), Eigen::Vector2d(a, b2), 1);
  ASSERT_EQ(h.status, HopfStatus::kConverged) << h.message;
  EXPECT_NEAR(h.param_value, 1.0 + a * a, 1e-12);
  EXPECT_GE(h.param_value, b1);
  EXPECT_LE(h.param_value, b2);
}

// ---------------------------------------------------------------------------
// Statuses and bad input.

// x' = A(p) x with real eigenvalues p, -1, -3 (a neutral saddle at p = 1).
struct RealSpectrum {
  static constexpr int kDim = 3, kNumParams = 1, kNumSwitching = 0;
  std::vector<VariableInfo> States() const { return {{"x", "", ""}, {"y", "", ""}, {"z", "", ""}}; }
  std::vector<VariableInfo> Params() const { return {{"p", "", ""}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, 3>& x, const Vec<T, 1>& p, Vec<T, 3>* dx) const {
    (*dx)[0] = p[0] * x[0] + x[1] * x[1];
    (*dx)[1] = -x[1];
    (*dx)[2] = -3.0 * x[2];
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, 3>&, const Vec<T, 1>&, Vec<T, 0>*) const {}
};

// A Hopf pair together with a zero eigenvalue (fold-Hopf): l1 undefined.
struct FoldHopf {
  static constexpr int kDim = 3, kNumParams = 1, kNumSwitching = 0;
  std::vector<VariableInfo> States() const { return {{"x", "", ""}, {"y", "", ""}, {"z", "", ""}}; }
  std::vector<VariableInfo> Params() const { return {{"p", "", ""}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, 3>& x, const Vec<T, 1>& p, Vec<T, 3>* dx) const {
    (*dx)[0] = p[0] * x[0] - x[1] + x[0] * x[2];
    (*dx)[1] = x[0] + p[0] * x[1];
    (*dx)[2] = x[0] * x[0] + x[2] * x[2];
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, 3>&, const Vec<T, 1>&, Vec<T, 0>*) const {}
};

TEST(LocateHopf, StatusesForNoComplexPairAndBadEigenvectors) {
  const VectorField vf = MakeVectorField(RealSpectrum{});
  const HopfResult h = LocateHopf(vf, Eigen::Vector3d(0, 0, 0), Param(1.0), 0);
  EXPECT_EQ(h.status, HopfStatus::kNoComplexPair) << h.message;
  EXPECT_EQ(h.eigenvalues.size(), 3);
  // The bialternate test vanishes there; the classifier says neutral saddle.
  MatrixXd j;
  vf.Jacobian(Eigen::Vector3d(0, 0, 0), Param(1.0), nullptr, &j);
  EXPECT_EQ(BialternateHopfTest(j), 0.0);
  EXPECT_EQ(ClassifyBialternateZeroOfJacobian(j).kind, BialternateZeroKind::kNeutralSaddle);

  // Wrong eigenvectors are a status, not a silent l1.
  const VectorField nf = MakeVectorField(NormalForm(1.0, -1.0, 0.0));
  const LyapunovResult bad = FirstLyapunovCoefficient(
      nf, Eigen::Vector2d(0, 0), Param(0.0), 1.0, Eigen::Vector2cd(1.0, 0.0),
      Eigen::Vector2cd(1.0, 0.0));
  EXPECT_EQ(bad.status, LyapunovStatus::kBadEigenvectors) << bad.message;

  // Fold-Hopf: at p = 0, x = 0 the eigenvalues are +-i and 0, so A is
  // singular and h11 = -A^{-1} B(q, conj q) is undefined.
  const VectorField fh = MakeVectorField(FoldHopf{});
  const Eigen::Vector3cd qf = Eigen::Vector3cd(1.0, Complex(0, -1), 0.0) / std::sqrt(2.0);
  const LyapunovResult ls =
      FirstLyapunovCoefficient(fh, Eigen::Vector3d(0, 0, 0), Param(0.0), 1.0, qf, qf);
  EXPECT_EQ(ls.status, LyapunovStatus::kSingular) << ls.message;
}

TEST(LocateHopf, BadInputThrowsNamingTheField) {
  const VectorField vf = MakeVectorField(Brusselator{});
  const Eigen::Vector2d x(1, 2), p(1, 2);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  ExpectThrowsNaming([&] { LocateHopf(vf, Eigen::Vector2d(nan, 0), p, 1); }, "x0");
  ExpectThrowsNaming([&] { LocateHopf(vf, Eigen::Vector3d(1, 2, 3), p, 1); }, "x0");
  ExpectThrowsNaming([&] { LocateHopf(vf, x, Param(1.0), 1); }, "params");
  ExpectThrowsNaming([&] { LocateHopf(vf, x, p, 2); }, "param_index");
  ExpectThrowsNaming([&] { LocateHopf(vf, x, p, -1); }, "param_index");
  ExpectThrowsNaming([&] { LocateHopf(vf, x, p, x, Eigen::Vector2d(nan, 1), 1); }, "params_b");
  HopfOptions ho;
  ho.real_part_tol = -1.0;
  ExpectThrowsNaming([&] { LocateHopf(vf, x, p, 1, ho); }, "real_part_tol");
  ho = HopfOptions{};
  ho.newton.max_iterations = 0;
  ExpectThrowsNaming([&] { LocateHopf(vf, x, p, 1, ho); }, "max_iterations");

  const Eigen::Vector2cd q(1.0, Complex(0, -1)), pa(1.0, Complex(0, -1));
  ExpectThrowsNaming([&] { FirstLyapunovCoefficient(vf, x, p, 0.0, q, pa); }, "omega");
  ExpectThrowsNaming([&] { FirstLyapunovCoefficient(vf, x, p, -1.0, q, pa); }, "omega");
  ExpectThrowsNaming([&] { FirstLyapunovCoefficient(vf, x, p, nan, q, pa); }, "omega");
  ExpectThrowsNaming([&] { FirstLyapunovCoefficient(vf, x, p, 1.0, Eigen::Vector3cd::Ones(), pa); },
                     "q");
  ExpectThrowsNaming([&] { FirstLyapunovCoefficient(vf, x, p, 1.0, q, Eigen::Vector2cd::Zero()); },
                     "p");
  ExpectThrowsNaming([&] { FirstLyapunovCoefficient(vf, Eigen::Vector2d(nan, 1), p, 1.0, q, pa); },
                     "x");
  ExpectThrowsNaming([&] { FirstLyapunovCoefficient(vf, HopfResult{}); }, "hopf");
  LyapunovOptions lo;
  lo.differences.b_step = -1e-3;
  ExpectThrowsNaming([&] { FirstLyapunovCoefficient(vf, x, p, 1.0, q, pa, lo); }, "b_step");
  lo = LyapunovOptions{};
  lo.differences.x_scale = Eigen::VectorXd::Ones(3);
  ExpectThrowsNaming([&] { FirstLyapunovCoefficient(vf, x, p, 1.0, q, pa, lo); }, "x_scale");

  ExpectThrowsNaming([&] { BialternateHopfTest(MatrixXd::Zero(2, 3)); }, "J");
  ExpectThrowsNaming([&] { BialternateHopfTest(MatrixXd::Constant(2, 2, nan)); }, "J");
  ExpectThrowsNaming([&] { ClassifyBialternateZero(VectorXcd(VectorXcd::Zero(1))); }, "eigenvalues");
  ExpectThrowsNaming([&] { ClassifyBialternateZero(VectorXcd(Eigen::Vector2cd(1, -1)), 0.0); }, "tol");
  VectorXcd u = VectorXcd::Ones(2), out;
  ExpectThrowsNaming([&] { BilinearForm(vf, x, p, u, VectorXcd::Ones(3), &out); }, "v");
  ExpectThrowsNaming([&] { TrilinearForm(vf, x, p, u, u, VectorXcd::Ones(1), &out); }, "w");

  // n = 1: no pairs, the empty determinant (a 1-D model is not built here:
  // GCC 12 warns (-Warray-bounds) inside Eigen for 1 x 1 fixed-size Jacobians).
  EXPECT_EQ(BialternateHopfTest(MatrixXd::Constant(1, 1, -2.0)), 1.0);
}

TEST(LyapunovOptions, DefaultsAreValidAndFieldsAreChecked) {
  std::string error;
  EXPECT_TRUE(HopfOptions{}.IsValid(&error)) << error;
  EXPECT_TRUE(LyapunovOptions{}.IsValid(&error)) << error;
  EXPECT_TRUE(MultilinearOptions{}.IsValid(&error)) << error;
  LyapunovOptions lo;
  lo.degenerate_tol = 2.0;
  EXPECT_FALSE(lo.IsValid(&error));
  EXPECT_NE(error.find("degenerate_tol"), std::string::npos);
  HopfOptions ho;
  ho.omega_guess = -1.0;
  EXPECT_FALSE(ho.IsValid(&error));
  EXPECT_NE(error.find("omega_guess"), std::string::npos);
  MultilinearOptions mo;
  mo.x_scale = Eigen::Vector2d(1.0, 0.0);
  EXPECT_FALSE(mo.IsValid(&error));
  EXPECT_NE(error.find("x_scale[1]"), std::string::npos);
  EXPECT_STREQ(ToString(HopfStatus::kConverged), "converged");
  EXPECT_STREQ(ToString(HopfCriticality::kSubcritical), "subcritical");
  EXPECT_STREQ(ToString(LyapunovStatus::kSingular), "singular");
  EXPECT_STREQ(ToString(BialternateZeroKind::kNeutralSaddle), "neutral_saddle");
}

}  // namespace
}  // namespace vbif

namespace vbif {
namespace {

// The packaged Hopf test function in a continuation run: the Brusselator
// (a = 1.5) continued in b through its Hopf point b = 1 + a^2 = 3.25 with
// omega = a and l1 = -(a^2 + 2)/(2a(1 + 2a^2)) (derived at the top of this
// file). The Lorenz system's subcritical Hopf point is in LorenzBranches below.
TEST(HopfTestFunction, LocatesAndClassifiesHopfPointsDuringContinuation) {
  const double a = 1.5;
  const VectorField bru = MakeVectorField(Brusselator{});
  EquilibriumOptions o;
  o.param_index = 1;
  o.ds = 0.05;
  o.ds_max = 0.1;
  o.p_max = 5.0;
  ContinuationHooks hooks;
  hooks.test_functions.push_back(HopfTestFunction());
  Eigen::VectorXd x0(2), p0(2);
  x0 << a, 1.0 / a;  // the equilibrium (a, b/a) at b = 1
  p0 << a, 1.0;
  const EquilibriumResult r = ContinueEquilibria(bru, x0, p0, o, hooks);
  ASSERT_EQ(r.status, ContinuationStatus::kReachedPMax) << r.message;
  int hopf = 0;
  for (const SpecialPoint& sp : r.branch.special_points) {
    if (sp.type != PointType::kHopf) continue;
    ++hopf;
    ASSERT_EQ(sp.status, SpecialPointStatus::kConverged) << sp.message;
    // LocateHopf converges to ~1e-12 here (LocateHopf tests); 1e-10 leaves margin.
    EXPECT_NEAR(sp.point.param, 1.0 + a * a, 1e-10);
    EXPECT_NEAR(sp.values.at("omega"), a, 1e-10);
    // l1 by finite differences of exact Jacobians: ~1e-9 relative (above).
    const double l1 = -(a * a + 2.0) / (2.0 * a * (1.0 + 2.0 * a * a));
    EXPECT_NEAR(sp.values.at("l1"), l1, 1e-7 * std::abs(l1));
    EXPECT_EQ(sp.values.at("criticality"), -1.0);
    EXPECT_EQ(sp.delta_unstable, 2);
  }
  EXPECT_EQ(hopf, 1);
}


// The Lorenz system (sigma = 10, b = 8/3) as a user meets it: the origin
// continued in r has a pitchfork (BP) at r = 1 exactly (J_x there has the
// eigenvalue r - 1 crossing zero along e_x + e_y, by symmetry the branch
// point of the pair C+-); switching branches at it gives C+- with
// x^2 = y^2 = b (r - 1), z = r - 1, which lose stability in a subcritical
// Hopf bifurcation at r = sigma (sigma + b + 3) / (sigma - b - 1) = 470/19
// with omega^2 = b (sigma + r) = 1760/19 (Sparrow, The Lorenz Equations,
// 1982; the characteristic polynomial of C+- is lambda^3 + (sigma + b + 1)
// lambda^2 + b (sigma + r) lambda + 2 b sigma (r - 1)).
TEST(LorenzBranches, PitchforkAtOneThenSubcriticalHopfAt470Over19) {
  const VectorField vf = MakeVectorField(Lorenz{});
  const double b = 8.0 / 3.0;
  EquilibriumOptions o;
  o.param_index = 1;
  o.ds = 0.1;
  o.ds_max = 1.0;
  o.p_min = 0.0;
  o.p_max = 30.0;
  ContinuationHooks hooks;
  hooks.test_functions.push_back(HopfTestFunction());
  Eigen::VectorXd p0(3);
  p0 << 10.0, 0.5, b;
  const EquilibriumResult origin = ContinueEquilibria(vf, Eigen::VectorXd::Zero(3), p0, o, hooks);
  ASSERT_EQ(origin.status, ContinuationStatus::kReachedPMax) << origin.message;
  const SpecialPoint* bp = nullptr;
  int others = 0;
  for (const SpecialPoint& sp : origin.branch.special_points) {
    if (sp.type == PointType::kBranchPoint) bp = &sp;
    else if (sp.type != PointType::kEndPoint) ++others;
  }
  ASSERT_NE(bp, nullptr);
  // The origin has no other special point: its eigenvalues -b and
  // (-(sigma + 1) +- sqrt((sigma - 1)^2 + 4 sigma r)) / 2 are real for r > 0.
  EXPECT_EQ(others, 0);
  // The bracket is 1e-12 in the arclength, which is r on the trivial branch.
  EXPECT_NEAR(bp->point.param, 1.0, 1e-10);
  EXPECT_EQ(bp->delta_unstable, 1);

  EquilibriumOptions os = o;
  os.ds = 0.05;
  const EquilibriumResult c = SwitchBranchAtBp(vf, *bp, os, hooks);
  ASSERT_EQ(c.status, ContinuationStatus::kReachedPMax) << c.message;
  for (const BranchPoint& pt : c.branch.points) {
    if (pt.param < 1.0 + 1e-3) continue;
    // On C+- (corrector residual 1e-10, J = O(10)): 1e-9 absolute.
    EXPECT_NEAR(pt.x[0] * pt.x[0], b * (pt.param - 1.0), 1e-8 * (1.0 + pt.param));
    EXPECT_NEAR(pt.x[2], pt.param - 1.0, 1e-9 * (1.0 + pt.param));
  }
  std::vector<const SpecialPoint*> hopf;
  for (const SpecialPoint& sp : c.branch.special_points)
    if (sp.type == PointType::kHopf) hopf.push_back(&sp);
  ASSERT_EQ(hopf.size(), 1u);
  const SpecialPoint& hb = *hopf[0];
  ASSERT_EQ(hb.status, SpecialPointStatus::kConverged) << hb.message;
  // LocateHopf's Newton converges to ~1e-12 (LocateHopf tests above).
  EXPECT_NEAR(hb.point.param, 470.0 / 19.0, 1e-9);
  EXPECT_NEAR(hb.values.at("omega"), std::sqrt(1760.0 / 19.0), 1e-9);
  EXPECT_GT(hb.values.at("l1"), 0.0);  // subcritical
  EXPECT_EQ(hb.values.at("criticality"), 1.0);
  EXPECT_EQ(hb.delta_unstable, 2);
}

}  // namespace
}  // namespace vbif
