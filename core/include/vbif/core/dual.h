// Forward-mode automatic differentiation: a dual number with N directional
// derivatives, N fixed at compile time so that a Jacobian of a small model is
// computed in one pass with no heap allocation.
//
// A model's right-hand side is written once as a template on the scalar T and
// evaluated with T = double for values and T = Dual<N> for exact Jacobians,
// including through the piecewise tire formulas: comparisons act on the value,
// so the derivative is the one-sided derivative of the branch the value is on.
#pragma once

#include <Eigen/Core>
#include <cmath>

namespace vbif {

// The gradient is a plain array updated by loops over its N entries, which
// GCC vectorises and inlines for every N: on an Eigen vector, its inliner
// left the assignments and operator*= of some sizes out of line (a call per
// product in the tire formulas). Every entry goes through the same IEEE
// operations as the value's derivative formula says, so the derivatives do
// not depend on N.
#if defined(__GNUC__)
#define VBIF_DUAL_INLINE inline __attribute__((always_inline))
#else
#define VBIF_DUAL_INLINE inline
#endif

template <int N>
class Dual {
 public:
  using Grad = Eigen::Matrix<double, N, 1>;

  Dual() : v_(0.0) { Fill(0.0); }
  Dual(double value) : v_(value) { Fill(0.0); }  // NOLINT: implicit by design
  Dual(double value, const Grad& grad) : v_(value) {
    for (int i = 0; i < N; ++i) d_[i] = grad[i];
  }

  // The i-th independent variable with value `value`.
  static Dual Variable(double value, int i) {
    Dual x(value);
    x.d_[i] = 1.0;
    return x;
  }

  double value() const { return v_; }
  Eigen::Map<const Grad> grad() const { return Eigen::Map<const Grad>(d_); }
  Eigen::Map<Grad> grad() { return Eigen::Map<Grad>(d_); }

  VBIF_DUAL_INLINE Dual operator-() const { return Negated(-v_, *this); }
  VBIF_DUAL_INLINE Dual& operator+=(const Dual& o) {
    v_ += o.v_;
    for (int i = 0; i < N; ++i) d_[i] += o.d_[i];
    return *this;
  }
  VBIF_DUAL_INLINE Dual& operator-=(const Dual& o) {
    v_ -= o.v_;
    for (int i = 0; i < N; ++i) d_[i] -= o.d_[i];
    return *this;
  }
  VBIF_DUAL_INLINE Dual& operator*=(const Dual& o) {
    for (int i = 0; i < N; ++i) d_[i] = d_[i] * o.v_ + o.d_[i] * v_;
    v_ *= o.v_;
    return *this;
  }
  VBIF_DUAL_INLINE Dual& operator/=(const Dual& o) {
    const double inv = 1.0 / o.v_;
    const double q = v_ * inv;
    for (int i = 0; i < N; ++i) d_[i] = (d_[i] - o.d_[i] * q) * inv;
    v_ *= inv;
    return *this;
  }

  friend VBIF_DUAL_INLINE Dual operator+(Dual a, const Dual& b) { return a += b; }
  friend VBIF_DUAL_INLINE Dual operator-(Dual a, const Dual& b) { return a -= b; }
  friend VBIF_DUAL_INLINE Dual operator*(Dual a, const Dual& b) { return a *= b; }
  friend VBIF_DUAL_INLINE Dual operator/(Dual a, const Dual& b) { return a /= b; }
  friend VBIF_DUAL_INLINE Dual operator+(Dual a, double b) { a.v_ += b; return a; }
  friend VBIF_DUAL_INLINE Dual operator+(double b, Dual a) { a.v_ += b; return a; }
  friend VBIF_DUAL_INLINE Dual operator-(Dual a, double b) { a.v_ -= b; return a; }
  friend VBIF_DUAL_INLINE Dual operator-(double b, const Dual& a) { return Negated(b - a.v_, a); }
  friend VBIF_DUAL_INLINE Dual operator*(const Dual& a, double b) { return Scaled(a.v_ * b, a, b); }
  friend VBIF_DUAL_INLINE Dual operator*(double b, const Dual& a) { return Scaled(a.v_ * b, a, b); }
  friend VBIF_DUAL_INLINE Dual operator/(const Dual& a, double b) { return Divided(a.v_ / b, a, b); }
  friend VBIF_DUAL_INLINE Dual operator/(double b, const Dual& a) {
    const double q = b / a.v_;
    return Scaled(q, a, -q / a.v_);
  }

  friend bool operator<(const Dual& a, const Dual& b) { return a.v_ < b.v_; }
  friend bool operator>(const Dual& a, const Dual& b) { return a.v_ > b.v_; }
  friend bool operator<=(const Dual& a, const Dual& b) { return a.v_ <= b.v_; }
  friend bool operator>=(const Dual& a, const Dual& b) { return a.v_ >= b.v_; }
  friend bool operator==(const Dual& a, const Dual& b) { return a.v_ == b.v_; }
  friend bool operator<(const Dual& a, double b) { return a.v_ < b; }
  friend bool operator>(const Dual& a, double b) { return a.v_ > b; }
  friend bool operator<=(const Dual& a, double b) { return a.v_ <= b; }
  friend bool operator>=(const Dual& a, double b) { return a.v_ >= b; }
  friend bool operator<(double a, const Dual& b) { return a < b.v_; }
  friend bool operator>(double a, const Dual& b) { return a > b.v_; }

  // Elementary functions, found by argument-dependent lookup from generic code
  // that says `using std::sqrt; sqrt(x);`.
  friend VBIF_DUAL_INLINE Dual sqrt(const Dual& a) {
    const double s = std::sqrt(a.v_);
    return Scaled(s, a, 0.5 / s);
  }
  friend VBIF_DUAL_INLINE Dual abs(const Dual& a) { return a.v_ < 0.0 ? -a : a; }
  friend VBIF_DUAL_INLINE Dual fabs(const Dual& a) { return abs(a); }
  friend VBIF_DUAL_INLINE Dual sin(const Dual& a) { return Scaled(std::sin(a.v_), a, std::cos(a.v_)); }
  friend VBIF_DUAL_INLINE Dual cos(const Dual& a) { return Scaled(std::cos(a.v_), a, -std::sin(a.v_)); }
  friend VBIF_DUAL_INLINE Dual tan(const Dual& a) {
    const double t = std::tan(a.v_);
    return Scaled(t, a, 1.0 + t * t);
  }
  friend VBIF_DUAL_INLINE Dual atan(const Dual& a) {
    return Divided(std::atan(a.v_), a, 1.0 + a.v_ * a.v_);
  }
  friend VBIF_DUAL_INLINE Dual atan2(const Dual& y, const Dual& x) {
    const double r2 = x.v_ * x.v_ + y.v_ * y.v_;
    Dual r;
    r.v_ = std::atan2(y.v_, x.v_);
    for (int i = 0; i < N; ++i) r.d_[i] = (y.d_[i] * x.v_ - x.d_[i] * y.v_) / r2;
    return r;
  }
  friend VBIF_DUAL_INLINE Dual exp(const Dual& a) {
    const double e = std::exp(a.v_);
    return Scaled(e, a, e);
  }
  friend VBIF_DUAL_INLINE Dual log(const Dual& a) { return Divided(std::log(a.v_), a, a.v_); }
  friend VBIF_DUAL_INLINE Dual pow(const Dual& a, double n) {
    const double p = std::pow(a.v_, n);
    return Scaled(p, a, n * std::pow(a.v_, n - 1.0));
  }
  friend VBIF_DUAL_INLINE Dual hypot(const Dual& x, const Dual& y) {
    const double h = std::hypot(x.v_, y.v_);
    if (h == 0.0) return Dual(0.0);  // one-sided choice: zero derivative at the origin
    Dual r;
    r.v_ = h;
    for (int i = 0; i < N; ++i) r.d_[i] = (x.d_[i] * x.v_ + y.d_[i] * y.v_) / h;
    return r;
  }
  friend bool isfinite(const Dual& a) {
    bool ok = std::isfinite(a.v_);
    for (int i = 0; i < N; ++i) ok = ok && std::isfinite(a.d_[i]);
    return ok;
  }

 private:
  VBIF_DUAL_INLINE void Fill(double x) {
    for (int i = 0; i < N; ++i) d_[i] = x;
  }
  // Value v, gradient a's times c, negated, over c.
  static VBIF_DUAL_INLINE Dual Scaled(double v, const Dual& a, double c) {
    Dual r(v, kNoInit);
    for (int i = 0; i < N; ++i) r.d_[i] = a.d_[i] * c;
    return r;
  }
  static VBIF_DUAL_INLINE Dual Negated(double v, const Dual& a) {
    Dual r(v, kNoInit);
    for (int i = 0; i < N; ++i) r.d_[i] = -a.d_[i];
    return r;
  }
  static VBIF_DUAL_INLINE Dual Divided(double v, const Dual& a, double c) {
    Dual r(v, kNoInit);
    for (int i = 0; i < N; ++i) r.d_[i] = a.d_[i] / c;
    return r;
  }
  enum NoInit { kNoInit };
  Dual(double v, NoInit) : v_(v) {}

  // The gradient first and 16-byte aligned, as Eigen's fixed-size vectors
  // are: its vector loads and stores never split a cache line.
  alignas(16) double d_[N];
  double v_;
};

// The value of a scalar, for branching in generic code.
inline double Value(double x) { return x; }
template <int N>
double Value(const Dual<N>& x) { return x.value(); }

template <class T>
T Square(const T& x) { return x * x; }

}  // namespace vbif
