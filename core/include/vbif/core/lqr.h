// Linear-quadratic regulator: stabilizability and controllability tests, and
// the continuous algebraic Riccati equation (CARE)
//     A^T P + P A - P B R^{-1} B^T P + Q = 0                      (paper eq 40)
// with the state feedback u = K x, K = -R^{-1} B^T P              (eqs 38-39),
// minimising int_0^inf (x^T Q x + u^T R u) dt subject to x' = A x + B u (36).
//
// Method. The stabilizing solution P (A + B K Hurwitz, P = P^T >= 0) spans the
// stable invariant subspace of the Hamiltonian H = [A, -G; -Q, -A^T],
// G = B R^{-1} B^T. It is computed with the matrix sign function (Roberts
// 1971; Byers 1987; Kenney & Laub 1995): Z <- (Z/c + c Z^{-1})/2 from Z = H
// with the determinant scaling c = |det Z|^(1/2n), converging quadratically
// to W = sign(H); then [W12; W22 + I] P = -[W11 + I; W21] is solved by least
// squares (Gardiner & Laub 1986). P is symmetrized and refined by
// Newton-Kleinman steps (Kleinman 1968): with A_k = A - G P_k, solve the
// Lyapunov equation A_k^T P_{k+1} + P_{k+1} A_k = -(Q + P_k G P_k), which
// converge quadratically from a stabilizing P_k. The Lyapunov equations are
// solved as the Kronecker system (I (x) A_k^T + A_k^T (x) I) vec P = vec(-M),
// O(n^6): meant for the small systems of vehicle models (n <= ~15).
//
// Checks. Stabilizability by the Popov-Belevitch-Hautus test: every
// eigenvalue lambda of A with Re lambda >= -tol must have rank [A - lambda I,
// B] = n (relative SVD threshold). The solution is accepted only if the
// relative residual ||A^T P + P A - P G P + Q||_F / (2 ||A||_F ||P||_F +
// ||P G P||_F + ||Q||_F) is below residual_tol and every closed-loop
// eigenvalue has Re < 0. Otherwise the status says why and no gain is given.
//
// Invalid input (sizes, non-finite entries, R not symmetric positive definite,
// Q not symmetric positive semidefinite) throws std::invalid_argument naming
// the argument.
#pragma once

#include <Eigen/Core>
#include <complex>
#include <string>
#include <vector>

namespace vbif {

// Controllability of (A, B).
struct ControllabilityResult {
  // Singular values of the controllability matrix [B, A B, ..., A^{n-1} B]
  // with its block columns scaled to unit Frobenius norm (so the powers of A
  // do not swamp the test), descending, and its numerical rank (threshold
  // rank_tol * sigma_max).
  Eigen::VectorXd singular_values;
  int rank = 0;
  bool controllable = false;
  // PBH test at every eigenvalue with Re >= -tol_stability: the smallest
  // singular value of [A - lambda I, B] relative to its largest.
  std::vector<std::complex<double>> eigenvalues_tested;
  std::vector<double> pbh_margin;
  // Every tested eigenvalue passes (pbh_margin > rank_tol).
  bool stabilizable = false;
  // The eigenvalues that fail the test.
  std::vector<std::complex<double>> uncontrollable_modes;
};

ControllabilityResult CheckControllability(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b,
                                           double rank_tol = 1e-10, double tol_stability = 1e-10);

struct CareOptions {
  // Matrix-sign iterations (one 2n x 2n inverse each) and their stopping test
  // ||Z_{k+1} - Z_k||_1 <= sign_tol ||Z_{k+1}||_1.
  int max_sign_iterations = 100;
  double sign_tol = 1e-13;
  // Newton-Kleinman refinement steps after the sign-function solution, ended
  // early when the relative residual stops decreasing.
  int max_newton_steps = 8;
  // Accept P when its relative residual (header comment) is below this.
  double residual_tol = 1e-10;
  // Threshold of the rank and PBH tests (relative singular values).
  double rank_tol = 1e-10;

  bool IsValid(std::string* error) const;
};

enum class CareStatus {
  kOk,                // P stabilizing, residual below residual_tol
  kNotStabilizable,   // PBH test failed at an unstable or marginal eigenvalue
  kNoStabilizingSolution,  // H has eigenvalues on (or too near) the imaginary axis
  kNotConverged,      // the residual or the closed loop failed the checks
};

const char* ToString(CareStatus status);

struct CareResult {
  CareStatus status = CareStatus::kNotConverged;
  std::string message;
  Eigen::MatrixXd p;  // the stabilizing solution (empty unless kOk)
  Eigen::MatrixXd k;  // K = -R^{-1} B^T P, m x n (empty unless kOk)
  Eigen::VectorXcd closed_loop_eigenvalues;  // of A + B K (empty unless kOk)
  double residual = 0.0;  // relative residual of the returned (or last) P
  int sign_iterations = 0;
  int newton_steps = 0;
  ControllabilityResult controllability;
};

// The stabilizing solution of the CARE and the LQR gain for x' = A x + B u
// (A n x n, B n x m, Q n x n, R m x m).
CareResult SolveLqr(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b, const Eigen::MatrixXd& q,
                    const Eigen::MatrixXd& r, const CareOptions& options = {});

}  // namespace vbif
