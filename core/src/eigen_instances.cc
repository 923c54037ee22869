// The instances that vbif/core/eigen_instances.h declares.
#include "vbif/core/eigen_instances.h"

namespace Eigen {

template class EigenSolver<MatrixXd>;
template EigenSolver<MatrixXd>::EigenSolver(const EigenBase<MatrixXd>&, bool);
template EigenSolver<MatrixXd>& EigenSolver<MatrixXd>::compute(const EigenBase<MatrixXd>&, bool);
template class JacobiSVD<MatrixXd>;
template class PartialPivLU<MatrixXd>;

}  // namespace Eigen
