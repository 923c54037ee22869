// Eigen's dense decompositions that many of vbif's translation units use,
// instantiated once (core/src/eigen_instances.cc) instead of in each of
// them: explicit instantiation declarations (C++11 extern template). Each
// instantiation of EigenSolver<MatrixXd> cost about 10 s of compile time at
// -O3 (g++ 12), and 19 translation units had one. Include this header
// where EigenSolver, JacobiSVD or PartialPivLU of a MatrixXd is used (for
// <Eigen/Eigenvalues>, <Eigen/SVD> and <Eigen/LU>), and pass a MatrixXd,
// not an expression, to EigenSolver's constructor or compute() (those are
// member templates: an expression instantiates its own). The results are
// the same bit for bit: the same code, compiled once.
#pragma once

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/SVD>

namespace Eigen {

extern template class EigenSolver<MatrixXd>;
extern template EigenSolver<MatrixXd>::EigenSolver(const EigenBase<MatrixXd>&, bool);
extern template EigenSolver<MatrixXd>& EigenSolver<MatrixXd>::compute(const EigenBase<MatrixXd>&,
                                                                      bool);
extern template class JacobiSVD<MatrixXd>;
extern template class PartialPivLU<MatrixXd>;

}  // namespace Eigen
