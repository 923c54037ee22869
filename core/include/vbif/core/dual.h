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

template <int N>
class Dual {
 public:
  using Grad = Eigen::Matrix<double, N, 1>;

  Dual() : v_(0.0), d_(Grad::Zero()) {}
  Dual(double value) : v_(value), d_(Grad::Zero()) {}  // NOLINT: implicit by design
  Dual(double value, const Grad& grad) : v_(value), d_(grad) {}

  // The i-th independent variable with value `value`.
  static Dual Variable(double value, int i) {
    Dual x(value);
    x.d_[i] = 1.0;
    return x;
  }

  double value() const { return v_; }
  const Grad& grad() const { return d_; }
  Grad& grad() { return d_; }

  Dual operator-() const { return Dual(-v_, -d_); }
  Dual& operator+=(const Dual& o) { v_ += o.v_; d_ += o.d_; return *this; }
  Dual& operator-=(const Dual& o) { v_ -= o.v_; d_ -= o.d_; return *this; }
  Dual& operator*=(const Dual& o) { d_ = d_ * o.v_ + o.d_ * v_; v_ *= o.v_; return *this; }
  Dual& operator/=(const Dual& o) {
    const double inv = 1.0 / o.v_;
    d_ = (d_ - o.d_ * (v_ * inv)) * inv;
    v_ *= inv;
    return *this;
  }

  friend Dual operator+(Dual a, const Dual& b) { return a += b; }
  friend Dual operator-(Dual a, const Dual& b) { return a -= b; }
  friend Dual operator*(Dual a, const Dual& b) { return a *= b; }
  friend Dual operator/(Dual a, const Dual& b) { return a /= b; }
  friend Dual operator+(Dual a, double b) { a.v_ += b; return a; }
  friend Dual operator+(double b, Dual a) { a.v_ += b; return a; }
  friend Dual operator-(Dual a, double b) { a.v_ -= b; return a; }
  friend Dual operator-(double b, const Dual& a) { return Dual(b - a.v_, -a.d_); }
  friend Dual operator*(Dual a, double b) { a.v_ *= b; a.d_ *= b; return a; }
  friend Dual operator*(double b, Dual a) { a.v_ *= b; a.d_ *= b; return a; }
  friend Dual operator/(Dual a, double b) { a.v_ /= b; a.d_ /= b; return a; }
  friend Dual operator/(double b, const Dual& a) {
    const double q = b / a.v_;
    return Dual(q, a.d_ * (-q / a.v_));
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
  friend Dual sqrt(const Dual& a) {
    const double s = std::sqrt(a.v_);
    return Dual(s, a.d_ * (0.5 / s));
  }
  friend Dual abs(const Dual& a) { return a.v_ < 0.0 ? -a : a; }
  friend Dual fabs(const Dual& a) { return abs(a); }
  friend Dual sin(const Dual& a) { return Dual(std::sin(a.v_), a.d_ * std::cos(a.v_)); }
  friend Dual cos(const Dual& a) { return Dual(std::cos(a.v_), a.d_ * -std::sin(a.v_)); }
  friend Dual tan(const Dual& a) {
    const double t = std::tan(a.v_);
    return Dual(t, a.d_ * (1.0 + t * t));
  }
  friend Dual atan(const Dual& a) { return Dual(std::atan(a.v_), a.d_ / (1.0 + a.v_ * a.v_)); }
  friend Dual atan2(const Dual& y, const Dual& x) {
    const double r2 = x.v_ * x.v_ + y.v_ * y.v_;
    return Dual(std::atan2(y.v_, x.v_), (y.d_ * x.v_ - x.d_ * y.v_) / r2);
  }
  friend Dual exp(const Dual& a) {
    const double e = std::exp(a.v_);
    return Dual(e, a.d_ * e);
  }
  friend Dual log(const Dual& a) { return Dual(std::log(a.v_), a.d_ / a.v_); }
  friend Dual pow(const Dual& a, double n) {
    const double p = std::pow(a.v_, n);
    return Dual(p, a.d_ * (n * std::pow(a.v_, n - 1.0)));
  }
  friend Dual hypot(const Dual& x, const Dual& y) {
    const double h = std::hypot(x.v_, y.v_);
    if (h == 0.0) return Dual(0.0);  // one-sided choice: zero derivative at the origin
    return Dual(h, (x.d_ * x.v_ + y.d_ * y.v_) / h);
  }
  friend bool isfinite(const Dual& a) { return std::isfinite(a.v_) && a.d_.allFinite(); }

 private:
  double v_;
  Grad d_;
};

// The value of a scalar, for branching in generic code.
inline double Value(double x) { return x; }
template <int N>
double Value(const Dual<N>& x) { return x.value(); }

template <class T>
T Square(const T& x) { return x * x; }

}  // namespace vbif
