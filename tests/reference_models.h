// Textbook models shared by the tests and the benchmarks, written once as
// vbif Models (core/model.h).
#pragma once

#include <string>
#include <vector>

#include "vbif/core/model.h"

namespace vbif::reference {

// S-curve x' = lambda + x - x^3 (folds at lambda = -+2/(3 sqrt 3)) driving a
// stable linear chain of length kDim - 1.
template <int D>
struct SCurveChain {
  static constexpr int kDim = D, kNumParams = 1, kNumSwitching = 0;
  std::vector<VariableInfo> States() const {
    std::vector<VariableInfo> s;
    for (int i = 0; i < D; ++i) {
      std::string name = "x";  // (not "x" + ...: a false -Wrestrict of g++ 12)
      name += std::to_string(i);
      s.push_back({name, "1", ""});
    }
    return s;
  }
  std::vector<VariableInfo> Params() const { return {{"lambda", "1", ""}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, D>& x, const Vec<T, 1>& p, Vec<T, D>* dx) const {
    (*dx)[0] = p[0] + x[0] - x[0] * x[0] * x[0];
    for (int i = 1; i < D; ++i) (*dx)[i] = x[i - 1] - (1.0 + 0.5 * i) * x[i];
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, D>&, const Vec<T, 1>&, Vec<T, 0>*) const {}
};

// Brusselator x' = a - (b + 1) x + x^2 y, y' = b x - x^2 y; parameters (a, b).
// Equilibrium (a, b/a); Hopf at b = 1 + a^2 with omega = a.
struct Brusselator {
  static constexpr int kDim = 2, kNumParams = 2, kNumSwitching = 0;
  std::vector<VariableInfo> States() const { return {{"x", "1", ""}, {"y", "1", ""}}; }
  std::vector<VariableInfo> Params() const { return {{"a", "1", ""}, {"b", "1", ""}}; }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, 2>& x, const Vec<T, 2>& p, Vec<T, 2>* dx) const {
    const T x2y = x[0] * x[0] * x[1];
    (*dx)[0] = p[0] - (p[1] + 1.0) * x[0] + x2y;
    (*dx)[1] = p[1] * x[0] - x2y;
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, 2>&, const Vec<T, 2>&, Vec<T, 0>*) const {}
};

// Lorenz x' = sigma (y - x), y' = r x - y - x z, z' = x y - b z; parameters
// (sigma, r, b). The origin has a pitchfork at r = 1, where the pair C+- =
// (+-s, +-s, r - 1), s = sqrt(b (r - 1)), branches off; C+- lose stability in
// a subcritical Hopf bifurcation at r = sigma (sigma + b + 3)/(sigma - b - 1)
// (470/19 for sigma = 10, b = 8/3).
struct Lorenz {
  static constexpr int kDim = 3, kNumParams = 3, kNumSwitching = 0;
  std::vector<VariableInfo> States() const { return {{"x", "1", ""}, {"y", "1", ""}, {"z", "1", ""}}; }
  std::vector<VariableInfo> Params() const {
    return {{"sigma", "1", ""}, {"r", "1", ""}, {"b", "1", ""}};
  }
  std::vector<VariableInfo> SwitchingNames() const { return {}; }
  template <class T>
  EvalStatus Rhs(const Vec<T, 3>& x, const Vec<T, 3>& p, Vec<T, 3>* dx) const {
    (*dx)[0] = p[0] * (x[1] - x[0]);
    (*dx)[1] = p[1] * x[0] - x[1] - x[0] * x[2];
    (*dx)[2] = x[0] * x[1] - p[2] * x[2];
    return EvalStatus::kOk;
  }
  template <class T>
  void Switching(const Vec<T, 3>&, const Vec<T, 3>&, Vec<T, 0>*) const {}
};

}  // namespace vbif::reference
