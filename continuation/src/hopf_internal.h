// Internal helpers shared by hopf.cc and hopf_curve.cc (not installed).
#pragma once

#include <Eigen/Core>

namespace vbif::internal {

// Rotates q by a unit complex factor so that q^T q (unconjugated) is real and
// >= 0, i.e. Re q is orthogonal to Im q and ||Re q|| >= ||Im q||.
Eigen::VectorXcd CanonicalPhase(const Eigen::VectorXcd& q);

// The adjoint eigenvector p (J^T p = -i omega p) with <p, q> = 1 by a bordered
// solve; false if the bordered matrix is singular (omega not simple).
bool AdjointEigenvector(const Eigen::MatrixXd& j, double omega, const Eigen::VectorXcd& q,
                        Eigen::VectorXcd* p);

}  // namespace vbif::internal
