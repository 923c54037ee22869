// Internal to vbif_continuation: what the periodic-orbit sources
// (periodic.cc, the engine; floquet.cc; product_eigen.cc; periodic_mesh.cc;
// periodic_export.cc) share besides the public API of periodic.h.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <functional>
#include <stdexcept>
#include <string>

#include "vbif/continuation/collocation.h"
#include "vbif/continuation/periodic.h"

namespace vbif::internal {

// The Lagrange basis on the nodes i / m (i = 0..m) of [0, 1] at z (any z:
// outside [0, 1] it extrapolates): L_i(z) and, where d is not null,
// L_i'(z) (collocation.cc).
void Lagrange(int m, double z, Eigen::VectorXd* l, Eigen::VectorXd* d);

// The std::invalid_argument of the public functions' input checks.
[[noreturn]] inline void Invalid(const std::string& what) { throw std::invalid_argument(what); }

// The multipliers of the collocation system's last solve (floquet.cc): the
// pencil's or, where they need it (above: the product_floquet_above of
// PeriodicOptions), the product eigensolver's, with the trivial one deflated
// at a fold of cycles when deflate; f_at(k, &f) gives f(u(t_k)) at mesh
// point k (false where undefined); *product says whether the product
// eigensolver was used.
FloquetResult SystemMultipliers(const CollocationSystem& sys, double tol_stability, double above,
                                bool deflate,
                                const std::function<bool(int, Eigen::VectorXd*)>& f_at,
                                bool* product);

// Linearises sys at the packed orbit u (floquet.cc) and solves the
// homogeneous system bordered by the phase row against u and the row fixing
// p, or where that is singular (a fold of cycles) and or_period, the row
// fixing T: then sys holds the condensed factors at u (Monodromy,
// Multipliers, TransferMatrices, EigenFunction), which do not depend on the
// border. kUndefined where the field is undefined on the orbit, kFailed
// where the system is singular.
enum class OrbitFactor { kOk, kUndefined, kFailed };
OrbitFactor FactorAtOrbit(CollocationSystem& sys, const Eigen::VectorXd& u,
                          const Eigen::VectorXd& params, bool or_period);

// In a set of multipliers with the trivial one first (DeflatedMultipliers,
// OrbitPoint::multipliers_estimated): the index of the non-trivial one
// nearest the unit circle in |ln |mu|| (the first of equals; a zero is
// infinitely far), -1 for fewer than two.
inline Eigen::Index NearestUnitCircle(const Eigen::VectorXcd& mu) {
  if (mu.size() < 2) return -1;
  Eigen::Index best = 1;
  for (Eigen::Index i = 2; i < mu.size(); ++i)
    if (std::abs(std::log(std::abs(mu[i]))) < std::abs(std::log(std::abs(mu[best])))) best = i;
  return best;
}

}  // namespace vbif::internal
