// Hopf bifurcations of equilibria of dx/dt = f(x, p): test functions for
// their detection, their location by Newton on the standard augmented system,
// and their first Lyapunov coefficient l1 (super- or subcritical).
//
// Test functions (sign changes bracket a Hopf point or a neutral saddle):
//  - BialternateHopfTest(J): det(2J (.) I), the bialternate product of
//    Govaerts (2000) and Kuznetsov, Elements of Applied Bifurcation Theory
//    (3rd ed., Sec. 10.2), of dimension m = n(n-1)/2 with eigenvalues
//    lambda_i + lambda_j (i < j). It vanishes at a Hopf point (lambda, conj =
//    +-i omega) and at a neutral saddle (a real pair +-kappa), which
//    ClassifyBialternateZero tells apart. It is scaled to stay O(1), within
//    [-1, 1], for 20-D systems (m = 190): see BialternateHopfTest.
//  - CriticalPairRealPart(eigenvalues): Re of the complex pair nearest the
//    imaginary axis (or of the one tracked from the previous point); it is
//    defined only where a complex pair exists.
//
// Location: LocateHopf solves, for z = (x, lambda, omega, q_r, q_i) in
// R^{3n+2} (lambda = params[param_index], q = q_r + i q_i),
//     f(x, lambda)          = 0
//     J q_r + omega q_i     = 0        (J q = i omega q, real and imaginary parts)
//     J q_i - omega q_r     = 0
//     c^T q_r - 1           = 0        (scale)
//     c^T q_i               = 0        (phase)
// with J = J_x(x, lambda) exact (AD) and c = the real part of the initial
// eigenvector, rotated so that Re q0 is orthogonal to Im q0, over ||Re q0||^2.
// Its Jacobian needs the second derivatives of f; they come from central
// differences of the exact Jacobian along q_r and q_i: D_x(J v)[.] is the
// matrix d/dt J_x(x + t v) (symmetry of second derivatives), and
// d/dlambda (J v) = d/dt J_p(x + t v)(:, param_index), so one pair of
// Jacobian evaluations per direction gives both blocks. Their O(eps^(2/3))
// error only slows Newton's convergence, never its limit (the residual is exact).
//
// First Lyapunov coefficient, in Kuznetsov's normalisation (EABT 3rd ed.,
// eq. (3.20), valid in R^n by the projection method of Sec. 5.4; the
// normalisation MatCont uses, with its sign convention l1 < 0 supercritical):
//     A q = i omega q,   A^T p = -i omega p,   <q, q> = 1,   <p, q> = 1,
//     <u, v> = conj(u)^T v,   A = J_x at the Hopf point,   omega > 0,
//     h11 = -A^{-1} B(q, conj q),   h20 = (2 i omega I - A)^{-1} B(q, q),
//     G21 = <p, C(q, q, conj q) + 2 B(q, h11) + B(conj q, h20)>,
//     l1  = Re(G21) / (2 omega).
// On the centre manifold x = x* + z q + conj(z q) + O(|z|^2) the restricted
// system has the normal form dz/dt = i omega z + (G21 / 2) z |z|^2 + ..., so
// l1 = Re(c1) / omega with c1 = G21 / 2; l1 < 0: supercritical (a stable cycle
// of amplitude |z|^2 = -mu / (omega l1) where the equilibrium is unstable,
// mu = Re lambda); l1 > 0: subcritical. The magnitude depends on the
// normalisation <q, q> = 1: for the planar normal form written in Cartesian
// coordinates, x' = -omega y + (a x - b y)(x^2 + y^2),
// y' = omega x + (b x + a y)(x^2 + y^2) (w = x + i y obeys
// w' = i omega w + (a + i b) w |w|^2), q = (1, -i)/sqrt(2) gives z = w/sqrt(2)
// and l1 = 2 a / omega, not a / omega. This equals Kuznetsov's planar formula
// l1 = (f_xxx + f_xyy + g_xxy + g_yyy)/(8 omega) + (f_xy (f_xx + f_yy) -
// g_xy (g_xx + g_yy) - f_xx g_xx + f_yy g_yy)/(8 omega^2).
//
// Multilinear forms: B(u, v) = D^2 f(x)[u, v], C(u, v, w) = D^3 f(x)[u, v, w]
// (Kuznetsov's convention: f(x* + y) = A y + B(y, y)/2 + C(y, y, y)/6 + ...),
// complex arguments by multilinearity (not sesquilinearity). They are
// differences of the exact Jacobian J(x) = J_x(x, p) along real directions:
//     B(u, v) = D J[v] u,   D J[v] ~ (J(x + t v) - J(x - t v)) / (2 t),
//     C(u, v, w) = D^2 J[v, w] u,
//     D^2 J[v, w] ~ (J(x + s v + r w) - J(x + s v - r w) - J(x - s v + r w)
//                    + J(x - s v - r w)) / (4 s r),
// (D^2 J[w, w] by (J(x + t w) - 2 J(x) + J(x - t w)) / t^2). The perturbation
// t v has size h_B = eps^(1/3) ~ 6e-6 in the scaled inf-norm (x_scale, default
// max(1, |x_i|)): the central difference's truncation error is O(h^2) relative
// and its rounding error O(eps / h), balanced at h ~ eps^(1/3) (error ~
// eps^(2/3) ~ 4e-11 relative). The second differences use h_C = eps^(1/4) ~
// 1.2e-4: truncation O(h^2), rounding O(eps / h^2), balanced at eps^(1/4)
// (error ~ eps^(1/2) ~ 1.5e-8 relative). On polynomial fields the
// differences are exact (J is at most quadratic along a line for a cubic f:
// the central first and second differences of a quadratic are exact) and
// only the rounding error remains. The differences use J_x, not f, so that
// one derivative order is exact (AD) and only one or two are differenced.
//
// Invalid input (sizes, non-finite values, omega <= 0, bad options) throws
// std::invalid_argument naming the field; numerical outcomes are statuses.
#pragma once

#include <Eigen/Core>
#include <complex>
#include <optional>
#include <string>

#include "vbif/continuation/equilibrium.h"
#include "vbif/core/model.h"
#include "vbif/core/newton.h"
#include "vbif/core/vector_field.h"

namespace vbif {

// ---------------------------------------------------------------------------
// Test functions.

// The bialternate product 2J (.) I of an n x n matrix (n >= 1): the
// m x m matrix, m = n(n-1)/2, of the derivation u ^ v -> J u ^ v + u ^ J v on
// the basis e_i ^ e_j (i > j, ordered (1,0), (2,0), (2,1), (3,0), ...).
// Its eigenvalues are lambda_i + lambda_j, i < j. Throws std::invalid_argument
// ("J") if J is not square, is empty or has non-finite entries.
Eigen::MatrixXd BialternateProduct(const Eigen::MatrixXd& j);

// The scaled determinant of 2J (.) I:
//     psi(J) = det(M) / prod_{i<j} (|lambda_i| + |lambda_j|),   M = 2J (.) I,
// det(M) by partial-pivoting LU in log space (so neither factor overflows),
// the normaliser from the eigenvalues of J. Since det M = prod_{i<j}
// (lambda_i + lambda_j), psi = prod_{i<j} (lambda_i + lambda_j) /
// (|lambda_i| + |lambda_j|): each factor has modulus <= 1 and is -1 for two
// stable real eigenvalues, so |psi| <= 1 and psi = O(1) away from its zeros
// whatever n and the stiffness (a raw det M overflows already for n = 20).
// The normaliser is positive and smooth in J near a simple zero (the critical
// pair is nonzero there), so psi has the zeros and signs of det M, crosses
// zero linearly at a Hopf point (the factor of the pair is Re lambda / |lambda|)
// and at a neutral saddle, and secant or bisection locate them as on det M.
// psi is invariant under J -> c J (c > 0); psi = 0 at a double zero; for n = 1
// (no pairs) psi = 1. If the eigenvalue solver fails, Hadamard's bound
// prod_k ||M_k||_2 (rows of M) replaces the normaliser (still |psi| <= 1,
// smooth, but psi may then be tiny for stiff, strongly non-normal J).
// Cost: O(m^3) = O(n^6 / 8), ~ 2e6 flops at n = 20. Throws like
// BialternateProduct.
double BialternateHopfTest(const Eigen::MatrixXd& j);
// The same with the eigenvalues of J already computed (e.g. for stability).
// Throws std::invalid_argument ("eigenvalues") if their number is not n.
double BialternateHopfTest(const Eigen::MatrixXd& j, const Eigen::VectorXcd& eigenvalues);

enum class BialternateZeroKind {
  kHopf,           // a conjugate pair lambda = +-i omega, omega > 0
  kNeutralSaddle,  // a real pair +-kappa, kappa > 0, or a quadruple +-a +- i b
  kDoubleZero,     // both eigenvalues of the pair are ~0 (Bogdanov-Takens candidate)
};

const char* ToString(BialternateZeroKind kind);

// The eigenvalue pair responsible for a (near) zero of the bialternate test.
struct BialternateZero {
  BialternateZeroKind kind = BialternateZeroKind::kDoubleZero;
  // The pair (lambda_i, lambda_j), i < j, with the smallest |lambda_i + lambda_j|;
  // for kHopf, first is the one with Im > 0.
  std::complex<double> first, second;
  // |first + second|, the distance of the pair from the Hopf/neutral condition.
  double pair_sum = 0.0;
  // kHopf: omega = Im first > 0; otherwise 0.
  double omega = 0.0;
  // kNeutralSaddle: kappa = |first| (the real pair +-kappa); otherwise 0.
  double kappa = 0.0;
};

// Which pair of eigenvalues makes the bialternate test (nearly) vanish, and
// whether it is a Hopf pair or a neutral saddle. `tol` is relative to the
// spectral radius s = max |lambda|: an eigenvalue is real if |Im| <= tol s,
// two eigenvalues are conjugate if |lambda_j - conj lambda_i| <= tol s, and
// zero if |lambda| <= tol s. Throws std::invalid_argument ("eigenvalues") for
// fewer than 2 or non-finite eigenvalues, or ("tol") for tol outside (0, 1).
BialternateZero ClassifyBialternateZero(const Eigen::VectorXcd& eigenvalues, double tol = 1e-8);
// The same from J (its eigenvalues by Eigen's real Schur decomposition).
// Throws std::invalid_argument ("J") unless J is square, n >= 2, finite.
BialternateZero ClassifyBialternateZeroOfJacobian(const Eigen::MatrixXd& j, double tol = 1e-8);

// True if the pair nearest lambda_i + lambda_j = 0 is a neutral saddle.
bool IsNeutralSaddle(const Eigen::VectorXcd& eigenvalues, double tol = 1e-8);

// The eigenvalue with Im > imag_tol * max|lambda| nearest the imaginary axis
// (smallest |Re|; ties: smaller Im), or nullopt if none is complex.
std::optional<std::complex<double>> CriticalComplexEigenvalue(const Eigen::VectorXcd& eigenvalues,
                                                              double imag_tol = 1e-8);
// Tracking version: the complex eigenvalue (Im > imag_tol * max|lambda|)
// nearest `previous` (a critical eigenvalue at the previous point, either
// sign of Im), so that a pair crossing the axis is followed even when another
// pair is closer to it.
std::optional<std::complex<double>> CriticalComplexEigenvalue(const Eigen::VectorXcd& eigenvalues,
                                                              std::complex<double> previous,
                                                              double imag_tol = 1e-8);

// Re of CriticalComplexEigenvalue: the alternative Hopf test function.
std::optional<double> CriticalPairRealPart(const Eigen::VectorXcd& eigenvalues,
                                           double imag_tol = 1e-8);
std::optional<double> CriticalPairRealPart(const Eigen::VectorXcd& eigenvalues,
                                           std::complex<double> previous, double imag_tol = 1e-8);

// ---------------------------------------------------------------------------
// Multilinear forms by differences of the exact Jacobian (see the header
// comment for the formulas and step sizes).

struct MultilinearOptions {
  // Typical magnitude of each state (size n, all > 0); empty: max(1, |x_i|).
  // Perturbations t v are sized so that max_i |t v_i| / x_scale_i = step.
  Eigen::VectorXd x_scale;
  // Scaled perturbation for the first differences (B, and the Hopf system's
  // second-derivative blocks); 0: eps^(1/3) = 6.06e-6.
  double b_step = 0.0;
  // Scaled perturbation for the second differences (C); 0: eps^(1/4) = 1.22e-4.
  double c_step = 0.0;

  bool IsValid(std::string* error) const;
};

// *out = B(u, v) = D^2_x f(x, p)[u, v] (complex u, v). Returns the status of
// the Jacobian evaluations (kUndefined if any perturbed point is undefined;
// *out is then unchanged). Throws std::invalid_argument naming a mis-sized or
// non-finite argument ("x", "params", "u", "v") or an invalid option.
EvalStatus BilinearForm(const VectorField& vf, const Eigen::VectorXd& x,
                        const Eigen::VectorXd& params, const Eigen::VectorXcd& u,
                        const Eigen::VectorXcd& v, Eigen::VectorXcd* out,
                        const MultilinearOptions& options = {});

// *out = C(u, v, w) = D^3_x f(x, p)[u, v, w]. 16 Jacobian evaluations (4 per
// pair of real and imaginary parts of v and w). Throws like BilinearForm.
EvalStatus TrilinearForm(const VectorField& vf, const Eigen::VectorXd& x,
                         const Eigen::VectorXd& params, const Eigen::VectorXcd& u,
                         const Eigen::VectorXcd& v, const Eigen::VectorXcd& w,
                         Eigen::VectorXcd* out, const MultilinearOptions& options = {});

// ---------------------------------------------------------------------------
// Location of a Hopf point.

struct HopfOptions {
  // Newton on the (3n+2)-system. Its defaults differ from NewtonOptions' in
  // the step test: a full step below 1e-12 relative ends the solve, since the
  // residual's roundoff floor (~ eps ||J|| ||x||) may exceed residual_abs_tol
  // for large states while the quadratically converging iterate is exact.
  NewtonOptions newton = [] {
    NewtonOptions o;
    o.residual_abs_tol = 1e-11;
    o.step_abs_tol = 1e-13;
    o.step_rel_tol = 1e-12;
    o.max_iterations = 30;
    return o;
  }();
  // Steps of the differences for the second-derivative blocks (b_step, x_scale).
  MultilinearOptions differences;
  // First solve f(x, p0) = 0 for x at the initial parameters (SolveNewton with
  // `newton`), so that the initial eigenvector is the equilibrium's; if that
  // fails, x0 is used as given.
  bool correct_initial_state = true;
  // Pick the initial complex pair nearest i omega_guess (> 0); 0: the pair
  // nearest the imaginary axis.
  double omega_guess = 0.0;
  // A pair counts as complex if Im lambda > imag_tol * max|lambda|.
  double imag_tol = 1e-8;
  // Converged only if the critical eigenvalue of J at the solution has
  // |Re lambda| <= real_part_tol * max(1, ||J||_inf) (an independent check by
  // the eigenvalue solver; its own error is ~ eps ||J|| cond).
  double real_part_tol = 1e-8;
  // Converged only if omega > min_omega_rel * max(1, ||J||_inf); smaller omega
  // means the iteration went to a Bogdanov-Takens point or a neutral saddle.
  double min_omega_rel = 1e-8;

  bool IsValid(std::string* error) const;
};

enum class HopfStatus {
  kConverged,           // Newton converged and the eigenvalue check passed
  kNoComplexPair,       // no complex pair at the initial point to start from
  kNewtonFailed,        // Newton did not converge (see message)
  kUndefined,           // the vector field is undefined at the initial point
  kDegenerateOmega,     // converged to omega ~ 0 (Bogdanov-Takens / neutral saddle)
  kVerificationFailed,  // converged, but |Re lambda| of the critical pair is not ~0
};

const char* ToString(HopfStatus status);

struct HopfResult {
  HopfStatus status = HopfStatus::kNewtonFailed;
  std::string message;
  // The last iterate (the Hopf point on success).
  Eigen::VectorXd x;
  Eigen::VectorXd params;      // all parameters, params[param_index] = param_value
  int param_index = 0;
  double param_value = 0.0;
  double omega = 0.0;          // > 0 on success
  // Eigenvalues of J_x at (x, params), and the critical one (~ i omega).
  Eigen::VectorXcd eigenvalues;
  std::complex<double> critical_eigenvalue;
  double critical_real_part = 0.0;   // Re of critical_eigenvalue
  // q: J q = i omega q, <q, q> = 1, Re q orthogonal to Im q (q^T q real >= 0).
  Eigen::VectorXcd eigenvector;
  // p: J^T p = -i omega p, <p, q> = conj(p)^T q = 1.
  Eigen::VectorXcd adjoint_eigenvector;
  // ||J q - i omega q||_inf and ||J^T p + i omega p||_inf / ||p||_inf at the result.
  double eigenvector_residual = 0.0;
  double adjoint_residual = 0.0;
  // Newton diagnostics on the augmented system.
  int iterations = 0;
  double residual_norm = 0.0;
  int jacobian_evaluations = 0;   // of the vector field (J_x, J_p), all phases
};

// Locates a Hopf point from (x0, params), varying params[param_index].
// Throws std::invalid_argument naming "x0", "params", "param_index" (or the
// option) for mis-sized or non-finite input, or "vf" if vf.dim() < 2.
HopfResult LocateHopf(const VectorField& vf, const Eigen::VectorXd& x0,
                      const Eigen::VectorXd& params, int param_index,
                      const HopfOptions& options = {});

// From a bracket: two points (x_a, params_a), (x_b, params_b) on a branch
// (differing in params[param_index] only) on either side of a sign change.
// The start is the secant zero of CriticalPairRealPart between them (tracked
// from a to b), or of BialternateHopfTest if a complex pair is missing at
// either end, or the midpoint if neither changes sign. Throws as LocateHopf,
// naming "x_a", "params_a", "x_b", "params_b".
HopfResult LocateHopf(const VectorField& vf, const Eigen::VectorXd& x_a,
                      const Eigen::VectorXd& params_a, const Eigen::VectorXd& x_b,
                      const Eigen::VectorXd& params_b, int param_index,
                      const HopfOptions& options = {});

// ---------------------------------------------------------------------------
// First Lyapunov coefficient.

struct LyapunovOptions {
  MultilinearOptions differences;
  // l1 counts as zero (kDegenerate) if |l1| <= degenerate_tol * scale, where
  // scale = (|T_C| + 2 |T_11| + |T_20|) / (2 omega) is the size of the terms
  // whose real parts cancel in it, or if |l1| <= 10 * l1_error_estimate.
  double degenerate_tol = 1e-6;
  // The input eigenvectors are rejected (kBadEigenvectors) if, after
  // normalisation, ||A q - i omega q||_inf or ||A^T p + i omega p||_inf / ||p||_inf
  // exceeds eigenvector_tol * max(1, ||A||_inf).
  double eigenvector_tol = 1e-6;
  // A and 2 i omega I - A count as singular below this reciprocal condition
  // estimate (fold-Hopf, 1:2 resonance: l1 is then not defined).
  double singular_rcond = 1e-13;
  // Also compute l1 with doubled steps and report the difference as the
  // error estimate (8 more Jacobian evaluations).
  bool estimate_error = true;

  bool IsValid(std::string* error) const;
};

enum class LyapunovStatus {
  kOk,
  kUndefined,         // J undefined at a perturbed point
  kSingular,          // A or 2 i omega I - A singular (see singular_rcond)
  kBadEigenvectors,   // q, p are not the (adjoint) eigenvectors for i omega, or <p, q> ~ 0
};

enum class HopfCriticality {
  kSupercritical,  // l1 < 0: a stable cycle bifurcates
  kSubcritical,    // l1 > 0: an unstable cycle bifurcates
  kDegenerate,     // l1 = 0 within the tolerance (Bautin / generalised Hopf candidate)
};

const char* ToString(LyapunovStatus status);
const char* ToString(HopfCriticality criticality);

struct LyapunovResult {
  LyapunovStatus status = LyapunovStatus::kBadEigenvectors;
  std::string message;
  double l1 = 0.0;
  HopfCriticality criticality = HopfCriticality::kDegenerate;
  // G21 = <p, C(q,q,conj q)> + 2 <p, B(q,h11)> + <p, B(conj q,h20)>; c1 = G21 / 2.
  std::complex<double> g21;
  // Its three terms (T_C, T_11 = <p, B(q, h11)>, T_20), for diagnostics.
  std::complex<double> cubic_term, h11_term, h20_term;
  // |l1(h) - l1(2h)| / 3 (central differences: error ~ h^2), 0 if not estimated.
  double l1_error_estimate = 0.0;
  // The normalised eigenvectors used (<q, q> = 1, <p, q> = 1) and the centre
  // manifold coefficients h11, h20.
  Eigen::VectorXcd q, p, h11, h20;
  int jacobian_evaluations = 0;
};

// l1 at a Hopf point (x, params) with frequency omega and eigenvectors q
// (J q = i omega q) and p (J^T p = -i omega p), in the normalisation of the
// header comment. q and p are renormalised here (q to <q, q> = 1 keeping its
// phase, p to <p, q> = 1), so any nonzero multiples may be passed.
// Throws std::invalid_argument naming "x", "params", "omega" (<= 0 or
// non-finite), "q", "p" (size, non-finite, zero) or an invalid option.
LyapunovResult FirstLyapunovCoefficient(const VectorField& vf, const Eigen::VectorXd& x,
                                        const Eigen::VectorXd& params, double omega,
                                        const Eigen::VectorXcd& q, const Eigen::VectorXcd& p,
                                        const LyapunovOptions& options = {});

// l1 at a located Hopf point. Throws std::invalid_argument ("hopf") if
// hopf.status is not kConverged.
LyapunovResult FirstLyapunovCoefficient(const VectorField& vf, const HopfResult& hopf,
                                        const LyapunovOptions& options = {});

// The Hopf test function for ContinueEquilibria's hook: the scaled
// bialternate determinant; a zero is kept only if the eigenvalues there show a
// complex pair (neutral saddles are rejected), then refined by LocateHopf and
// given the frequency "omega" and the first Lyapunov coefficient "l1" in
// SpecialPoint::values ("criticality": -1 super-, +1 subcritical, 0
// degenerate). A failed refinement keeps the bracket estimate with status
// kGuess and the reason in the message.
TestFunction HopfTestFunction(const HopfOptions& hopf = {}, const LyapunovOptions& lyap = {});

}  // namespace vbif
