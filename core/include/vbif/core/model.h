// The model concept: what a dynamical system dx/dt = f(x, p) provides to vbif.
//
// A model is a small immutable value (its physical constants are members) with
//  - kDim states, kNumParams continuation parameters, kNumSwitching switching
//    functions, all fixed at compile time;
//  - States(), Params(), SwitchingNames(): names with units; the names are the
//    CSV column headers and the keys of JSON output;
//  - template <class T> EvalStatus Rhs(x, p, dx): the right-hand side, written
//    once for T = double and T = Dual<N> (exact Jacobians). It returns
//    kUndefined, and leaves dx unspecified, where the vector field is not
//    defined; it never returns NaN;
//  - template <class T> void Switching(x, p, h): the functions h_k(x, p) whose
//    zero sets separate the smooth regions of a piecewise-smooth model.
#pragma once

#include <Eigen/Core>
#include <concepts>
#include <string>
#include <vector>

namespace vbif {

template <class T, int N>
using Vec = Eigen::Matrix<T, N, 1>;

// A named variable with its unit (SI; radians for angles).
struct VariableInfo {
  std::string name;
  std::string unit;
  std::string description;
};

enum class EvalStatus {
  kOk,
  kUndefined,  // the vector field is not defined at this point
};

template <class M>
concept Model = requires(const M& m, const Vec<double, M::kDim>& x,
                         const Vec<double, M::kNumParams>& p, Vec<double, M::kDim>* dx,
                         Vec<double, M::kNumSwitching>* h) {
  { M::kDim } -> std::convertible_to<int>;
  { M::kNumParams } -> std::convertible_to<int>;
  { M::kNumSwitching } -> std::convertible_to<int>;
  { m.States() } -> std::convertible_to<std::vector<VariableInfo>>;
  { m.Params() } -> std::convertible_to<std::vector<VariableInfo>>;
  { m.SwitchingNames() } -> std::convertible_to<std::vector<VariableInfo>>;
  { m.template Rhs<double>(x, p, dx) } -> std::same_as<EvalStatus>;
  { m.template Switching<double>(x, p, h) };
};

}  // namespace vbif
