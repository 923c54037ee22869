// Periodic orbits of dx/dt = f(x, p) by orthogonal collocation (Doedel's AUTO
// notes; Ascher, Mattheij & Russell, Numerical Solution of BVPs for ODEs,
// Ch. 5), and the structured linear algebra that also yields the monodromy
// matrix (Doedel, Keller & Kernevez 1991, Part II; Lust, IJBC 11 (2001)
// 2389, "Improved numerical Floquet multipliers").
//
// Time is rescaled to tau = t / T in [0, 1]. The mesh 0 = tau_0 < ... <
// tau_ntst = 1 (not necessarily uniform) has ntst intervals of widths h_j;
// on interval j the orbit is the polynomial of degree ncol interpolating its
// values at the ncol + 1 equally spaced nodes tau_{j,i} = tau_j + (i / ncol) h_j
// (Lagrange basis), continuous across intervals, so the profile has
// N = ntst * ncol + 1 node values (the last one is u(1)). The collocation
// equations hold at the ncol Gauss-Legendre points z_{j,k} of every interval:
//     u'(z_{j,k}) = T f(u(z_{j,k}), p),
// with periodicity u(1) = u(0) and two border equations: the integral phase
// condition int_0^1 <u(tau) - u_ref(tau), u_ref'(tau)> dtau = 0 and the
// pseudo-arclength equation; integrals are Gauss-Legendre quadratures on the
// collocation points (exact for the degree-2 ncol - 1 products of the basis).
//
// Linear solves (AUTO's condensation of parameters): on every interval the
// interior nodes are eliminated by Gaussian elimination with partial pivoting
// within the interval's n ncol collocation rows, which leaves n equations
// A_j v_j + B_j v_{j+1} + C_j (dT, dp) = c_j in the mesh values v_j; the
// border rows are eliminated alongside (never pivot rows). The block-
// bidiagonal reduced system is then eliminated sequentially (v_1, v_2, ...,
// each by partial pivoting over the 2n rows of the carried equation and the
// next interval's), leaving A* v_0 + B* v_ntst + C* (dT, dp) = c*. With the
// periodicity rows and the border rows this is a (2n + 2)-square system. The
// homogeneous part of the final equation, A* v_0 + B* v_ntst = 0, is the
// discrete variational equation over one period: the monodromy matrix is
// M = -B*^{-1} A*, and the Floquet multipliers are the generalised
// eigenvalues of the pencil (A*, -B*) (QZ, so that a nearly singular B* of a
// strongly unstable orbit gives a large multiplier, not a failed inversion).
// Cost: O(ntst (n ncol)^3), no heap allocation per collocation point.
// The elimination of the collocation and periodicity rows (Factor) is kept
// with its multipliers and row exchanges, so that further solves with the
// same Jacobian (other border rows, other right-hand sides: the tangent, a
// chord iteration's residual) cost O(ntst (n ncol)^2); border rows equal to
// the previous solve's are not even eliminated again. Every such solve
// gives bit for bit what a fresh linearisation and solve would.
#pragma once

#include <Eigen/Core>
#include <Eigen/LU>
#include <string>
#include <vector>

#include "vbif/core/model.h"
#include "vbif/core/vector_field.h"

namespace vbif {

class ThreadTeam;

// Where the collocation equations hold in each interval.
//  kGauss: the ncol Gauss-Legendre points (AUTO's choice; order 2 ncol at
//    the mesh points, symmetric). Its stability function tends to (-1)^ncol
//    for stiff decaying components (A- but not L-stable), so a component
//    much faster than the mesh (h |lambda| >> 1) is not damped across the
//    intervals.
//  kRadau: the ncol Radau IIA points, the last one at the interval's end
//    (order 2 ncol - 1; L-stable: such a component is on its slow manifold
//    at every collocation point). For stiff orbits, e.g. the car's while a
//    tire sticks on a nearly stopped wheel, where the tire stiffness over
//    |r Omega| makes h |lambda| ~ 1e4..1e8 (Hairer & Wanner, Solving ODEs
//    II, Sec. IV.3 and IV.5; Ascher, Mattheij & Russell, Ch. 10).
enum class CollocationPoints { kGauss, kRadau };
const char* ToString(CollocationPoints p);  // "gauss", "radau"

// The collocation constants of one interval (on [0, 1]).
struct CollocationBasis {
  int ncol = 0;
  CollocationPoints kind = CollocationPoints::kGauss;
  // The collocation points z_k on [0, 1] and the weights of the quadrature
  // on them (ncol of each; exact for degree 2 ncol - 1 (Gauss), 2 ncol - 2
  // (Radau)).
  Eigen::VectorXd points, weights;
  // l(k, i) = L_i(z_k) and d(k, i) = L_i'(z_k): the Lagrange basis on the
  // nodes i / ncol (i = 0..ncol) and its derivative at the collocation points.
  Eigen::MatrixXd l, d;
  // Throws std::invalid_argument ("ncol") unless 1 <= ncol <= 7.
  static CollocationBasis Make(int ncol, CollocationPoints kind = CollocationPoints::kGauss);
};

// A periodic orbit on a collocation mesh.
struct PeriodicOrbit {
  // ntst + 1 strictly increasing mesh points, mesh[0] = 0, mesh[ntst] = 1.
  Eigen::VectorXd mesh;
  // Collocation points per interval, and which.
  int ncol = 4;
  CollocationPoints points = CollocationPoints::kGauss;
  // n x N node values, N = ntst * ncol + 1; column j * ncol + i is u at
  // tau_{j,i} = mesh[j] + (i / ncol) (mesh[j + 1] - mesh[j]).
  Eigen::MatrixXd profile;
  // The period T > 0.
  double period = 0.0;
  // All parameters (the continuation parameter included).
  Eigen::VectorXd params;

  int ntst() const { return static_cast<int>(mesh.size()) - 1; }
  int num_nodes() const { return static_cast<int>(profile.cols()); }
  // tau of node `node` (0 <= node < num_nodes()).
  double NodeTime(int node) const;
  // u(tau) by the interval's Lagrange interpolation, tau in [0, 1] (taken
  // modulo 1 outside).
  Eigen::VectorXd Evaluate(double tau) const;
  // Throws std::invalid_argument naming the inconsistent field ("mesh",
  // "ncol", "profile", "period", "params") against a field of dimension n
  // with num_params parameters.
  void Validate(int n, int num_params) const;
};

// A uniform mesh of ntst intervals. Throws std::invalid_argument ("ntst") if
// ntst < 1.
Eigen::VectorXd UniformMesh(int ntst);

// `orbit` cyclically shifted by whole intervals, mesh point k becoming
// tau = 0: the same collocation solution (the same equations in another
// order). Throws std::invalid_argument ("k") unless 0 <= k < ntst.
PeriodicOrbit RotatedByIntervals(const PeriodicOrbit& orbit, int k);

// The collocation system of a field on a fixed mesh, with its condensed
// linear algebra (see the file comment). The unknown vector is
// U = (u_0, ..., u_{N-1}, T, p) with u_k = profile.col(k) (size n N + 2);
// p = params[param_index]. Not thread-safe (it is a workspace); the field
// must outlive it. With a ThreadTeam (SetTeam) the intervals' linearisation,
// condensation and back-substitution run on its threads, with the same
// results bit for bit (each interval's operations are the same on any
// thread, and sums over the intervals stay in order).
class CollocationSystem {
 public:
  // Throws std::invalid_argument ("mesh", "ncol", "param_index") on
  // inconsistent input.
  CollocationSystem(const VectorField& vf, int param_index, const Eigen::VectorXd& mesh, int ncol,
                    CollocationPoints points = CollocationPoints::kGauss);

  int n() const { return n_; }
  int ntst() const { return ntst_; }
  int ncol() const { return ncol_; }
  int num_nodes() const { return nodes_; }
  int size() const { return nodes_ * n_ + 2; }
  int param_index() const { return pidx_; }
  const Eigen::VectorXd& mesh() const { return mesh_; }
  const CollocationBasis& basis() const { return basis_; }

  // The team whose threads share the work over the intervals (not owned:
  // it must outlive the system's use of it), or nullptr: the calling
  // thread alone (the default).
  void SetTeam(ThreadTeam* team);

  // Packing between a PeriodicOrbit (with this mesh) and U.
  Eigen::VectorXd Pack(const PeriodicOrbit& orbit) const;
  PeriodicOrbit Unpack(const Eigen::VectorXd& u, const Eigen::VectorXd& params) const;

  // Evaluates the collocation and periodicity residuals and their Jacobian
  // blocks at U (params: all parameters; its param_index entry is replaced
  // by U's p). kUndefined if f is undefined at a collocation point.
  EvalStatus Linearize(const Eigen::VectorXd& u, const Eigen::VectorXd& params);
  // The infinity norm of the last Linearize's collocation and periodicity residual.
  double ResidualNorm() const { return residual_norm_; }
  // The same norm at U (f only, no Jacobian; the linearisation is kept):
  // +inf if f is undefined at a collocation point.
  double ResidualAt(const Eigen::VectorXd& u, const Eigen::VectorXd& params);

  // The residuals at U (f only) as the right-hand side of the next Solve,
  // keeping the last Linearize's Jacobian and its factorisation: a chord
  // (simplified Newton) iteration solves with the Jacobian of an earlier
  // iterate. ResidualNorm() then refers to U. kUndefined if f is undefined
  // at a collocation point.
  EvalStatus UpdateResidual(const Eigen::VectorXd& u, const Eigen::VectorXd& params);

  // Factorises the last Linearize's Jacobian (the condensation of every
  // interval and the elimination of the reduced system, all of which is
  // independent of the border rows and of the right-hand side); Solve calls
  // it when needed, so that any number of solves with other border rows or
  // right-hand sides share one factorisation; the elimination works in
  // place, so a Jacobian is factorised once (again: true at once). false if
  // numerically singular, and then until the next Linearize.
  bool Factor();
  // Whether the last Linearize's Jacobian is factorised.
  bool factored() const { return factored_; }

  // Solves J dU = rhs, where J is the last Linearize's Jacobian bordered by
  // the two rows `border` (2 x size()), and rhs is minus the last residual
  // (Linearize's or UpdateResidual's; zero if homogeneous) with border_rhs
  // in the two border rows. Factorises J first if needed. false if the
  // system is numerically singular. After a successful solve, Monodromy()
  // and the multipliers refer to this linearisation.
  bool Solve(const Eigen::MatrixXd& border, const Eigen::Vector2d& border_rhs, bool homogeneous,
             Eigen::VectorXd* du);
  // The same, and with the same elimination of the collocation rows (the
  // border rows never pivot) also the homogeneous system bordered by
  // `border2` (2 x size()) with border2_rhs in its border rows, into *du2
  // (e.g. the tangent at Newton's iterate alongside the Newton step). false
  // if either system is numerically singular.
  bool Solve(const Eigen::MatrixXd& border, const Eigen::Vector2d& border_rhs, bool homogeneous,
             Eigen::VectorXd* du, const Eigen::MatrixXd* border2, const Eigen::Vector2d& border2_rhs,
             Eigen::VectorXd* du2);

  // The monodromy matrix M = -B*^{-1} A* of the last solve.
  Eigen::MatrixXd Monodromy() const;
  // The discrete transfer matrices of the last solve's intervals: v_{j+1} =
  // T_j v_j (T_j = -B_j^{-1} A_j of the condensed homogeneous equations), whose
  // product T_{ntst-1} ... T_0 is the monodromy matrix. Each factor is near
  // I + h_j T J and well conditioned, so that a product eigensolver
  // (PeriodicProductEigenvalues of periodic.h) resolves multipliers spread over
  // many orders of magnitude, which the single pencil (A*, -B*) cannot.
  std::vector<Eigen::MatrixXd> TransferMatrices() const;
  // The Floquet multipliers: generalised eigenvalues of (A*, -B*). A
  // multiplier with beta ~ 0 is returned as a large finite number (1e300).
  Eigen::VectorXcd Multipliers() const;
  // The profile (n x N) of the solution of the homogeneous variational
  // equation with v(0) = v0 and v(1) = mu v0 (mu a real multiplier,
  // v0 its eigenvector of M), by back-substitution through the saved
  // elimination (the Floquet eigenfunction of mu).
  Eigen::MatrixXd EigenFunction(const Eigen::VectorXd& v0, double mu) const;

  // Row of the integral inner product over the profile: the coefficients c
  // (*row, resized to n N) with c . w = int_0^1 <w(tau), v(tau)> dtau for every profile w
  // (v given by its node values, n N); with derivative = true, against
  // v'(tau) instead of v(tau).
  void IntegralRow(const Eigen::VectorXd& v, bool derivative, Eigen::VectorXd* row) const;

 private:
  // Interval j's right-hand side (minus its residual, or zero) through its
  // condensation, into work_[j]'s rhs column (and, unless homogeneous, y:
  // n ncol).
  void IntervalRhs(int j, bool homogeneous, double* y);
  // The carried right-hand side through mesh point k's stored elimination
  // (pivot rows' part into chain_[k]'s rhs column, the rest carried on).
  void ChainRhs(int k);
  // The residual norm at U (+inf where f is undefined); with store, the
  // residuals become the right-hand side of the next Solve.
  double Residuals(const Eigen::VectorXd& u, const Eigen::VectorXd& params, bool store);
  bool FinalSolve(bool homogeneous, const Eigen::Vector2d& border_rhs, bool two,
                  const Eigen::Vector2d& border2_rhs, Eigen::VectorXd* du, Eigen::VectorXd* du2);
  void BackSubstitute(const Eigen::VectorXd& v0, const Eigen::VectorXd& vn,
                      const Eigen::Vector2d& g, bool homogeneous, Eigen::VectorXd* du) const;

  // Row-major: the eliminations work on contiguous rows.
  using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

  const VectorField& vf_;
  int pidx_ = 0, n_ = 0, ntst_ = 0, ncol_ = 0, nodes_ = 0;
  Eigen::VectorXd mesh_;
  CollocationBasis basis_;
  // Per interval the work matrix (row stride ld_, a multiple of 4): the
  // Jacobian (n ncol rows; columns interior | left | right | T p | the last
  // solve's rhs, then padding) as Linearize writes it, condensed in place by
  // Factor (rows: n (ncol - 1) pivot rows, n condensed rows, with the
  // multipliers below the diagonal), then 4 border rows; and the residual.
  std::vector<RowMatrix> work_;
  int ld_ = 0, ldc_ = 0;
  std::vector<Eigen::VectorXd> res_;
  Eigen::VectorXd per_res_;  // u_N - u_0
  double residual_norm_ = 0.0;
  // Row exchanges of each interval's condensation (n (ncol - 1) each).
  std::vector<int> perm_;
  // Reduced elimination: per mesh point k = 1..ntst-1 the factorised 2n
  // rows of the carried equation and interval k (columns v_k | v_0 | v_{k+1}
  // | g | rhs, padded to ldc_; the top n rows are the pivot rows, with the last solve's
  // right-hand side) and their row exchanges, the border rows' work matrix,
  // the carried equation and border rows, the final system.
  std::vector<RowMatrix> chain_;
  std::vector<int> chain_perm_;
  RowMatrix stack_;
  // (back_work_ is written by the const BackSubstitute and IntegralRow: a
  // workspace, no allocation per call.)
  Eigen::VectorXd stack_rhs_;
  mutable Eigen::VectorXd back_work_;
  // linearized_: work_ holds the last Linearize's Jacobian (not yet
  // eliminated); factored_: its elimination.
  bool linearized_ = false, factored_ = false;
  // The border rows of the last solve, eliminated with the factorisation
  // of generation border_generation_ (their multipliers: in work_'s border
  // rows and, per mesh point k, in row k of chain_border_fac_), and the
  // final system's factorisations: a solve with the same border rows (a
  // chord iteration) only passes its right-hand side through.
  long factor_generation_ = 0, border_generation_ = -1;
  int border_rows_ = 0;
  Eigen::MatrixXd border_cache_, border2_cache_;
  RowMatrix chain_border_fac_;
  Eigen::FullPivLU<Eigen::MatrixXd> final_lu_[2];
  Eigen::VectorXd final_scale_[2];
  bool final_factored_[2] = {false, false};
  RowMatrix carry_, carry_border_, mesh_border_;
  Eigen::MatrixXd a_star_, b_star_;
  // u and u' at the collocation point z_k of the interval whose ncol + 1
  // node values start at `nodes` (h: its width).
  void PointValues(const double* nodes, int k, double h, double* x, double* dx) const;
  // The basis values l(k, i), d(k, i), row-major.
  std::vector<double> lk_, dk_;
  Eigen::VectorXd pfull_;
  // Per thread of the team (one without): buffers for the field
  // evaluations and the interval eliminations.
  struct Slot {
    // jx: J_x row-major (n x n); jp: df/dp of the continuation parameter.
    Eigen::VectorXd x, rk, f, rhs, back, jx, jp;
  };
  mutable std::vector<Slot> slots_;
  ThreadTeam* team_ = nullptr;
  // Per interval, written by its thread and read in interval order
  // afterwards: the border rows' right-hand-side contributions of a solve
  // with the previous border rows (4 each), and interval_status_: the
  // residual norm (Linearize, Residuals; +inf where f is undefined), or 0 /
  // 1 for a regular / singular condensation (Factor).
  std::vector<double> interval_border_rhs_;
  std::vector<double> interval_status_;
  // fn(j, slot) for the intervals j = 0..ntst-1, on the team if any.
  template <typename F>
  void ForIntervals(F&& fn) const;
  // fn(q, slot) for the interval pairs (2 q, 2 q + 1), q < ceil(ntst / 2)
  // (the last pair may be interval ntst - 1 alone), on the team if any.
  template <typename F>
  void ForPairs(F&& fn) const;
};

}  // namespace vbif
