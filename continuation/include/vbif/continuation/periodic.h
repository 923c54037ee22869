// Periodic orbits: Floquet multipliers, continuation in one parameter from a
// Hopf point or from a given orbit, detection and location of period
// doubling (PD), fold of cycles (LPC), Neimark-Sacker (NS) and grazing of
// switching surfaces (NSM), and branch switching at a PD point. The
// discretisation and its linear algebra are in collocation.h.
//
// Continuation (pseudo-arclength, Doedel's AUTO notes): unknowns
// U = (u(.), T, p) with the inner product
//     <U, V> = int_0^1 <u(tau), v(tau)> dtau + period_weight T_U T_V
//              + param_weight p_U p_V,
// predictor U_a + ds t_a, corrector on the plane <U - U_a, t_a> = ds, phase
// condition int_0^1 <u - u_pred, u_pred'> dtau = 0 against the predicted
// profile (so that it also holds at a Hopf start, where u_a is constant). The
// tangent t_b solves the Jacobian bordered by the phase row and t_a, and is
// normalised in <., .>.
//
// Floquet multipliers come from the condensed collocation Jacobian at every
// accepted point (collocation.h; Lust 2001). The trivial multiplier is the
// one nearest 1, or, where two lie near 1 (a fold of cycles), the one
// deflated by the orbit's direction (PeriodicOptions::deflate_trivial);
// n_unstable counts the others with |mu| > 1 + tol_stability.
// Test functions (sign changes between consecutive points, located by the
// Illinois variant of regula falsi on the arclength, every trial re-corrected):
//  - PD:  prod_i (mu_i + 1) / (|mu_i| + 1) (det(M + I), scaled so that every
//         factor has modulus <= 1; its sign is that of det(M + I), so it
//         changes when an odd number of real multipliers passes -1, however
//         far a multiplier jumps in one step);
//  - LPC: the parameter component of the unit tangent (fold of cycles);
//  - NS:  prod_{i<j} (mu_i mu_j - 1) / (|mu_i mu_j| + 1) over the
//         non-trivial multipliers (the bialternate product of M - "pair
//         product" - Kuznetsov EABT 3rd ed. Sec. 10.3.2); a zero with a real
//         pair (a neutral saddle, mu_i mu_j = 1 with real mu) is dropped;
//  - NSM: for every switching function h_k, min_tau h_k and max_tau h_k over
//         the orbit (node values refined by a parabola through the extremal
//         node and its neighbours): a sign change is a grazing of h_k = 0.
// Each located point carries n_unstable before and after; a PD, LPC or NS
// without the expected change (1, 1, 2) says so in its message.
//
// Invalid input throws std::invalid_argument naming the field; numerical
// outcomes are statuses (ContinuationStatus of equilibrium.h).
#pragma once

#include <Eigen/Core>
#include <functional>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include "vbif/continuation/branch.h"
#include "vbif/continuation/collocation.h"
#include "vbif/continuation/equilibrium.h"
#include "vbif/continuation/hopf.h"
#include "vbif/core/cvode.h"
#include "vbif/core/vector_field.h"

namespace vbif {

// ---------------------------------------------------------------------------
// Floquet multipliers.

struct FloquetResult {
  bool ok = false;
  std::string message;
  // The monodromy matrix (from u(0) to u(1) in the state coordinates).
  Eigen::MatrixXd monodromy;
  // The multipliers, sorted by decreasing modulus.
  Eigen::VectorXcd multipliers;
  // Index of the trivial multiplier (the deflated one, or else the one
  // nearest 1) and |mu_trivial - 1|.
  int trivial_index = -1;
  double trivial_distance = 0.0;
  // Non-trivial multipliers with |mu| > 1 + tol_stability.
  int n_unstable = 0;
};

// Multipliers from the collocation system at a solution `orbit` (its mesh,
// ncol, period and params; param_index only selects the border column and
// does not affect the result), with the trivial one deflated unless
// deflate_trivial is false (PeriodicOptions::deflate_trivial). Throws
// std::invalid_argument on an orbit inconsistent with vf ("orbit.<field>"),
// or on param_index out of range.
FloquetResult FloquetMultipliers(const VectorField& vf, const PeriodicOrbit& orbit,
                                 int param_index = 0, double tol_stability = 1e-6,
                                 bool deflate_trivial = true);

// Eigenvalues of a product P = M_{K-1} ... M_0 of n x n factors without
// forming P (which loses every eigenvalue below eps |mu_max| once the moduli
// spread over many decades: Lust, IJBC 11 (2001) 2389). Periodic QR
// (treppen) iteration: Q_{k+1} R_k = M_k Q_k, k = 0..K-1, repeated from
// Q_0 <- Q_K until W = Q_0^T Q_K is block diagonal (1 x 1 and 2 x 2 blocks:
// the nested invariant subspaces of P, ordered by modulus, have converged).
// Then P Q_0 = Q_K R with R = R_{K-1} ... R_0 upper triangular, so that the
// eigenvalues are those of the blocks W_bb R_bb, each R_bb a product of the
// factors' diagonal blocks (accumulated with rescaling): every multiplier
// keeps the relative accuracy of the factors. A pair of comparable moduli
// (a complex pair, or two real ones within a factor 1e8) may stay a 2 x 2
// block, its eigenvalues those of the block's product (the smaller then
// good to ~eps 1e8 relative); a pair further apart is iterated on until it
// splits, for at most 4 more cycles (a pair at the roundoff level of the
// largest cannot: then the blocks at convergence are kept).
struct ProductEigenvalues {
  bool converged = false;
  int cycles = 0;
  Eigen::VectorXcd values;
};
// Throws std::invalid_argument ("factors") on an empty list or a non-square
// or inconsistent factor.
ProductEigenvalues PeriodicProductEigenvalues(const std::vector<Eigen::MatrixXd>& factors,
                                              int max_cycles = 300, double tol = 1e-13);

// How much the product P = F_{K-1} ... F_0 of n x n factors amplifies
// their errors: max over the splits j of |F_{K-1} ... F_{j+1}| |F_j ... F_0|
// / |P| (spectral norms; >= 1, and 1 for K = 1), computed with rescaled
// partial products so that nothing overflows; inf where P or a partial
// product is zero or not finite. A relative error e in F_j moves P by up to
// that times e relative. On the car's labelled orbits that agree with
// CVODE, 29 to 3.4e6 (2.2e8 at the rear tire's grazing orbit at 488.51326
// N m, gamma = 10 deg); 7.6e11 at the front tire's (docs/periodic-orbits.md).
// Throws std::invalid_argument ("factors") on an empty list or factors
// that are not n x n of one size.
double ProductCondition(const std::vector<Eigen::MatrixXd>& factors);

// The multipliers of a monodromy matrix with the trivial one deflated (Lust,
// IJBC 11, 2001): with q1 = f0 / |f0| (f0 = f(u(0)), the exact monodromy's
// trivial eigenvector) completed to an orthonormal basis [q1 Q2], the
// trivial multiplier q1^T M q1 first, then the eigenvalues of Q2^T M Q2 by
// decreasing modulus. Empty for f0 = 0 or a non-finite matrix.
Eigen::VectorXcd DeflatedMultipliers(const Eigen::MatrixXd& monodromy, const Eigen::VectorXd& f0);
// The same for the product T_{K-1} ... T_0 of transfer matrices, per factor:
// f (n x (K+1)) holds f(u(t_j)) at the factors' end points (f.col(K) =
// f.col(0)); each factor in the bases of f_j and f_{j+1} is block upper
// triangular up to its error; the trivial multiplier is the product of the
// (1,1) entries, the others the PeriodicProductEigenvalues of the trailing
// blocks (keeping multipliers spread over many decades). Empty where an f_j
// is zero or a factor is not finite.
Eigen::VectorXcd DeflatedProductMultipliers(const std::vector<Eigen::MatrixXd>& factors,
                                            const Eigen::MatrixXd& f);

// The multipliers of an orbit's linearisation on a finer mesh: every mesh
// interval split into `split` equal ones, the orbit's interpolant taken there
// (not re-solved), and the trivial multiplier deflated per interval
// (DeflatedProductMultipliers of the transfer matrices with f(u) at the new
// mesh points): the trivial one first, then the others by decreasing
// modulus; n_unstable counts those above 1 + tol_stability. The collocation
// solution is accurate well before its linearisation is: the variational
// equation's stiff modes (the car's wheels, h T lambda ~ -4 and below on the
// branch's mesh) need the finer mesh, the orbit does not (Radau IIA's
// stability function is off by 8.7e-4 at z = -4: docs/periodic-orbits.md). On the car's
// steep segments at ntst 80, where the branch's own multipliers have lost
// the trivial one, split 4 gives CVODE's multipliers (from its factors over
// the same intervals) to ~1 % down to moduli of 1e-4, split 1 to within
// factors of 5 (10 and 15 deg) or not at all (5 deg: 1.7e3 against 0.115).
// ok false, with a message, where the field is undefined on the orbit, the
// system is singular or f(u) vanishes at a mesh point. Throws like
// FloquetMultipliers, and std::invalid_argument ("split") unless split >= 1.
FloquetResult SplitMeshMultipliers(const VectorField& vf, const PeriodicOrbit& orbit, int split,
                                   double tol_stability = 1e-6);

// A passage of a periodic orbit through a standstill of its field
// (VectorField::Standstills: z = P x = 0, where the field depends on the
// direction of z only) at a mesh point t_j, 1 <= j < ntst: |z(t_j)| below
// 1e-4 of |z| in the middle of the intervals either side, and z linear in
// time on both (|z| there within 10 % of |P f| times the time to t_j). The
// orbit passes through z = 0 (z = a-(t - t_s) before, a+(t - t_s) after),
// not next to it. There |J| ~ 1 / |z|, and the transfer matrices of the
// intervals next to t_j do not converge with the mesh however short those
// are (h |J| at their collocation points does not fall with h). In the
// limit of short ones the map across them is
//   S = C+ [I + (f+ - f-) n^T / (n^T f-)] C-   (transfer)
// with J ~ N P / |z| near t_s (N = |z| J P^+ at a state on the ray,
// 1e-3 of the interval from t_j), M = P N (M d = 0 along the ray's
// direction d = z / |z|), eta M's left null vector, and
// C = I - N M^+ Pi P, M^+ the pseudo-inverse of rank m - 1 and
// Pi = I - d eta^T / (eta^T d) the projector onto M's range along d, on
// the arrival (C-, whose eta gives n = P^T eta) and on the departure
// (C+). C- is the collapse of the perturbations of z transverse to the
// arrival, which the field turns onto it as the orbit nears the
// standstill, with the kick that gives the rest of the state (the
// linearisation there is dz'/dt = M z / (|a| |t - t_s|), an Euler equation
// whose transverse solutions die as powers of |t - t_s|); C+ the same
// collapse onto the departure (which the intervals after it would have to
// resolve); the middle factor the saltation of the field's jump from f- to
// f+ (the limits at t_s, taken half an interval either side), with the
// time shift read off eta^T z. S maps f- onto f+. It holds where the
// transverse directions collapse on both sides: M's other eigenvalues in
// the open left half plane (collapses); elsewhere (a saddle ray, as the
// car's full stop entered along ray b, docs/periodic-orbits.md) the passage has no
// transfer. Its error is of the order of the two intervals' length: on
// the car's orbit at T = 78.26 s (5 deg, 1920 Gauss intervals, the front
// wheel's standstill) the trivial multiplier deflated per interval is 0.157
// off without S, 3.5e-6 with it and the intervals either side of t_j
// 1/256 of the mesh's (GradedAtStandstills; a harness without C+: 1.1e-3,
// 1.4e-4 and 8.4e-6 for 1/2, 1/16 and 1/256).
struct StandstillPassage {
  // Index into VectorField::Standstills; -1 where several are passed at
  // the mesh point (the car's full stop): then z = Q x, Q an orthonormal
  // basis of their maps' rows (the identity at the full stop, where the
  // transfer has rank one: every direction collapses onto the arrival's).
  int standstill = -1;
  int mesh_point = -1;  // j
  double tau = 0.0;     // t_j
  double distance = 0.0;                       // |z(t_j)|
  double speed_before = 0.0, speed_after = 0.0;  // |P f-|, |P f+|
  bool collapses = false;
  Eigen::MatrixXd transfer;  // S (n x n; empty unless collapses)
  // M's eigenvalues other than the one along d, over |P f-| (the rates of
  // the collapse relative to the arrival's).
  Eigen::VectorXcd rates;
  std::string message;  // what was found, or why there is no transfer
};
std::vector<StandstillPassage> StandstillPassages(const VectorField& vf, const PeriodicOrbit& orbit);

// The orbit interpolated onto its mesh with each passage's two intervals
// halved towards t_j `levels` times (2 levels more mesh intervals per
// passage; the intervals either side of t_j then 2^-levels of the mesh's).
// Throws std::invalid_argument ("levels") unless 0 <= levels <= 30.
PeriodicOrbit GradedAtStandstills(const PeriodicOrbit& orbit,
                                  const std::vector<StandstillPassage>& passages, int levels = 8);

// The collocation multipliers of `orbit` with a saltation matrix at each
// transversal crossing of a switching surface (between the transfer
// matrices either side of the mesh point nearest the crossing): S = I + (f+ - f-) g^T
// / (g^T f-), g the switching function's gradient (central differences),
// f-, f+ the field's limits either side along the orbit (the neighbouring
// intervals' interpolants extrapolated to the crossing; at a crossing
// within 1e-6 of an interval from a mesh point, those of the two intervals
// that meet there). One matrix per time: where several functions change
// sign at one time (within 1e-9 of an interval) the one crossed most
// transversally gives it, and a function that changes sign twice at one
// time (either side of a mesh point) only touches its surface and gives
// none. Where the field
// jumps across the surface, the monodromy of the flow includes S, which
// the product of the transfer matrices alone misses: its trivial multiplier
// stays off by about the jump however fine the mesh (the car's front wheel
// turning back while its tire sticks, where the aligning moment flips
// sign; docs/periodic-orbits.md). Where the field is continuous S is I to the
// extrapolation's error. The multipliers by the product eigensolver over
// the transfer matrices and the saltation matrices, not deflated (the
// trivial one's distance from 1 is the error indicator); a grazing or
// sliding passage (g^T f- and g^T f+ not of one sign) gets none (skipped).
// Passages through a standstill of the field (StandstillPassages) whose
// transverse directions collapse get its transfer S instead.
struct SaltationResult {
  FloquetResult floquet;
  int crossings = 0;   // sign changes between mesh points: transversal or not, touches too
  int saltations = 0;  // matrices inserted
  int skipped = 0;     // crossings not transversal from both sides
  // The passages through a standstill (StandstillPassages) whose transfer S
  // replaces the transfer matrices of the two intervals that meet there (S
  // for the first, I for the second; crossings within them get no
  // saltation: S carries the field's jump), and all that were found.
  int standstills = 0;
  std::vector<StandstillPassage> passages;
  // Largest |f+ - f-| / max(|f-|, |f+|) over the saltations.
  double largest_jump = 0.0;
  // The same per switching function (0 where it has none).
  Eigen::VectorXd jumps;
};
SaltationResult SaltatedMultipliers(const VectorField& vf, const PeriodicOrbit& orbit,
                                    double tol_stability = 1e-6);

// Whether the saltated multipliers are the ones to take (CheckMonodromy,
// the car's labelled orbits): the plain trivial multiplier is off by more
// than 0.1 tol, and saltation matrices or standstill transfers (at least
// one) bring it ten times closer to 1.
bool SaltationPreferred(double plain_trivial_distance, const SaltationResult& saltated, double tol);

// The stability of the branch's orbits whose multipliers are not reliable
// (multipliers_reliable false, profile kept; points and special points):
// SplitMeshMultipliers with split and 2 split, the finer ones reported as
// OrbitPoint::multipliers_estimated, and its n_unstable as
// n_unstable_estimated where the two settle it: the same count, and the
// finer one's non-trivial multiplier nearest the unit circle farther from
// it (in |ln |mu||) than the two sets differ there (their difference is
// the coarser one's error, a bound on the finer one's where the
// discretisation converges); -1 where not. A PD, LPC or NS point that
// already carries multipliers_estimated (located on the split mesh: by
// LocateEstimatedStabilityChanges, or located again by the continuation,
// PeriodicOptions::reconcile_split) keeps them. A separate estimate: it changes
// nothing else on the branch (no detection, no step control). Returns the
// number of points estimated. Throws std::invalid_argument ("branch",
// "split") on a null branch or split < 1.
struct PeriodicBranch;  // below
int EstimateUnreliableStability(const VectorField& vf, PeriodicBranch* branch, int split = 2,
                                double tol_stability = 1e-6);

// Classifies multipliers (sorting, trivial one, n_unstable) into a result.
FloquetResult ClassifyMultipliers(const Eigen::VectorXcd& multipliers, double tol_stability);
// The same for a set whose first entry is the trivial multiplier
// (DeflatedMultipliers, DeflatedProductMultipliers): sorted by decreasing
// modulus, the trivial one tracked (trivial_index) rather than taken as the
// one nearest 1.
FloquetResult ClassifyDeflatedMultipliers(const Eigen::VectorXcd& multipliers, double tol_stability);

// Independent check: the monodromy by CVODE on the variational equation
// x' = T f(x, p), Phi' = T J_x(x, p) Phi, Phi(0) = I, over tau in [0, 1]
// from x(0) = u(0), against the collocation monodromy. The integration stops
// at every zero of a switching function of vf (CVODE root finding) and is
// restarted from there. Where single shooting leaves the orbit (closure
// above 1e-8 max(1, |u|): a strongly unstable orbit amplifies the start's
// error), or CVODE fails after it has left it (its state farther than 1e-4
// max(1, |u|) from the orbit's: the trajectory reached a stiff or
// undefined region the orbit only passes near; on the car's 5 deg steep
// segment at ntst 80, 27 of 77 sampled orbits get round so), multiple
// shooting: 8, 64, ... segments (up to one per mesh interval) from the
// orbit's states at mesh points, M the product of their monodromies and
// its multipliers from PeriodicProductEigenvalues.
struct MonodromyCheck {
  FloquetResult collocation, integration;
  // max_ij |M_coll - M_cvode| / max(1, max_ij |M_cvode|).
  double matrix_difference = 0.0;
  // Largest distance between matched multipliers (greedy nearest matching),
  // relative to max(1, |mu|).
  double multiplier_difference = 0.0;
  // ||x(1) - u(0)||_inf of the integrated orbit (how periodic it is for
  // CVODE); with multiple shooting the largest ||x(t_end) - u(t_end)||_inf
  // over the segments.
  double closure = 0.0;
  int segments = 1;  // shooting segments
  // CVODE restarts at zeros of the switching functions (the integration is
  // restarted at every one, so that no step straddles a kink of the field).
  int restarts = 0;
  // Where the check integrates with bridges (CheckMonodromy: where CVODE
  // fails on a stretch where the field is not Lipschitz, or where the
  // collocation's multipliers are taken with saltation matrices): the
  // crossings of a switching surface that CVODE stepped across in one Heun
  // step from the edge of a band |g_k| < 1e-7 max |g_k|, its variational
  // matrix multiplied by the crossing's saltation matrix
  // S = I + (f+ - f-) g^T / (g^T f-) (0 without bridges).
  int bridges = 0;
  // The collocation side is SaltatedMultipliers' (its transfer matrices
  // with the saltation matrices of its switching crossings folded in; the
  // per-segment comparison with those factors): chosen where the plain
  // trivial multiplier is off by more than 0.1 tol and the saltation
  // matrices bring it ten times closer to 1, and wherever CVODE needs
  // bridges (its monodromy then has saltation matrices, so the
  // collocation's takes them too).
  bool collocation_saltated = false;
  // The standstill passages (StandstillPassages) whose transfer S the
  // saltated collocation side carries, where it brings the trivial
  // multiplier closer to 1 (SaltatedMultipliers): CVODE integrates up to
  // the two intervals that meet at each, multiplies its variational matrix
  // by the same S and goes on from the orbit's state after them (its
  // variational equations cannot be integrated through the standstill,
  // where |J| ~ 1 / |z|). No shooting segment starts within the stiff
  // stretch around one. The comparison is then of everything but the
  // standstill itself, as across a jump with the saltation matrices; S's
  // own error shows in the trivial multiplier's distance from 1.
  int standstills = 0;
  // tau, the state and the status where CVODE failed (NaN, empty,
  // kSuccess where it did not), and the switching
  // functions whose crossings were bridged.
  double cvode_failed_at = std::numeric_limits<double>::quiet_NaN();
  Eigen::VectorXd cvode_failed_state;
  CvodeStatus cvode_failure = CvodeStatus::kSuccess;
  std::vector<int> bridged;
  // The phase at which both monodromy matrices are taken: 0, or where CVODE
  // could not start at the orbit's tau = 0 (a point where the field is not
  // Lipschitz, as the car's full stop) but got round from the mesh point
  // farthest from the switching surfaces, that mesh point's tau (the check
  // then made on RotatedByIntervals of the orbit; the multipliers do not
  // depend on it).
  double base_tau = 0.0;
  // The same with the trivial multiplier deflated from each matrix by the
  // orbit's direction f(x(0)) (the trivial eigenvector of the exact
  // monodromy): its Rayleigh quotient and the eigenvalues of the matrix on
  // the orthogonal complement. Next to a fold of cycles, where the
  // multiplier 1 is double and defective, a matrix difference d moves the
  // plain eigenvalues by ~sqrt(d) and these by O(d) (inf when f(x(0)) is
  // not available).
  double deflated_difference = 0.0;
  // With multiple shooting (segments > 1), the comparison per segment: the
  // collocation's transfer matrices multiplied over each shooting segment
  // against CVODE's factor of it (the largest max_ij |C_q - Phi_q| /
  // max(1, max_ij |Phi_q|)), and the multipliers of the two products with
  // the trivial one deflated per segment (DeflatedProductMultipliers with
  // f(u) at the segments' starts: the trivial one a product of Rayleigh
  // quotients, the others the product eigenvalues of the trailing blocks),
  // greedy matched as multiplier_difference. Where the monodromy is an
  // ill-conditioned product (product_condition ~1e12), the assembled
  // matrices carry errors of ~product_condition x eps x |M| whichever way
  // they are computed, while the factors and these multipliers keep the
  // factors' accuracy: on the car's front-tire grazing orbit at 488.51327
  // N m (gamma = 10 deg) the matrices are 3e-3 apart and the factors 4e-10
  // on 64 segments, 4.5 and 1e-7 on the check's 8 (docs/periodic-orbits.md). NaN (and empty)
  // with one segment.
  double segment_difference = std::numeric_limits<double>::quiet_NaN();
  double segment_deflated_difference = std::numeric_limits<double>::quiet_NaN();
  Eigen::VectorXcd segment_deflated_collocation, segment_deflated_integration;
  // agree holds by the comparison per segment only (the assembled matrices
  // or their eigenvalues differ by more than tol).
  bool agree_per_segment = false;
  // Those deflated multipliers of the collocation's and of CVODE's
  // monodromy: the trivial one (q1^T M q1) first, then the others by
  // decreasing modulus (empty where not computed).
  Eigen::VectorXcd deflated_collocation, deflated_integration;
  // CVODE succeeded, the matrix difference is <= tol, and the multipliers
  // agree to tol, plainly or deflated; or, with multiple shooting, the
  // segments' factors and the multipliers deflated per segment agree to tol.
  bool agree = false;
  // The same over clusters of nearly equal multipliers (linked within
  // 10 sqrt(matrix_difference) max(1, |mu|)): the largest difference of the
  // clusters' means, relative to max(1, |mean|) (inf if a cluster holds
  // unequal numbers of the two sets), and the largest cluster's size. Where
  // a multiplier is defective (the nearly double 1 next to a fold of cycles)
  // the members of its cluster move by ~sqrt(d) with a perturbation d of the
  // matrix, the mean by O(d): this is the comparison that can reach tol.
  double cluster_difference = 0.0;
  int largest_cluster = 0;
  // Largest eigenvalue condition number of CVODE's monodromy (over the
  // multipliers above 1e-8 of the largest; inf for a defective matrix).
  double multiplier_condition = 0.0;
  // How ill-conditioned the monodromy is as the product of the collocation's
  // transfer matrices T_j over the mesh intervals (TransferMatrices):
  // ProductCondition of them. A relative error e in one factor (the
  // discretisation's, or CVODE's over a segment) moves M by up to ~kappa e
  // relative (norm-wise: a multiplier far below |M| can be much more
  // sensitive); the message of a check that disagrees reports it (NaN where
  // the collocation system could not be factored).
  double product_condition = std::numeric_limits<double>::quiet_NaN();
  // CVODE's relative tolerance in the run compared (cvode.rtol, or tighter:
  // CheckMonodromy), and where it was tightened, how far CVODE's monodromy
  // moved from the run at 10 times it (max_ij |dM| / max(1, max_ij |M|);
  // 0 when it was not tightened).
  double cvode_rtol = 0.0;
  double cvode_change = 0.0;
  // Non-empty when the comparison cannot reach tol, and why: CVODE left a
  // strongly unstable orbit (closure above 1e-4 max(1, |u|) even with
  // multiple shooting), the collocation does not resolve the orbit (its
  // trivial multiplier is off by more than tol), or the multipliers are
  // ill-conditioned (matrix difference d <= tol and a multiplier difference
  // within max(condition number x d, sqrt(d)): the nearly double multiplier
  // 1 next to a fold of cycles where two multipliers lie within 0.1 of 1,
  // else an ill-conditioned eigenvalue of a far-from-normal monodromy, the
  // message saying where they differ most; or within condition number x d
  // with a condition number above 1e3; the message then adds how the
  // cluster means compare);
  // or CVODE failed where the field's Jacobian peaks along the orbit (above
  // 1e3 times its median over the orbit, at the nodes within 1 % of the
  // period of where CVODE stopped or at its last state): the orbit passes
  // (nearly) through a point where the field is not Lipschitz.
  // The message then says "not attainable: ..." and why.
  std::string limitation;
  std::string message;
};

// Where single shooting got round the orbit and does not agree, CVODE's
// side is computed again by multiple shooting over 64 segments (at most one
// per mesh interval) from the orbit's states at mesh points, and kept if it
// agrees or comes closer (the message says what one segment gave): each
// factor is integrated from Phi = I, so that CVODE's error is relative to
// each factor rather than to Phi's transient growth over the period, and the
// product eigensolver keeps the multipliers that are ill-conditioned as
// eigenvalues of the assembled matrix (the car's PD at 463.512 N m,
// gamma = 5 deg: 2.6e-6 with one segment even at rtol 1e-13, 7.3e-10 with
// 64 at 1e-11).
// Where the two then disagree, CVODE got round the orbit, and the collocation
// resolves it (its trivial multiplier within tol of 1) or the matrices agree
// (ill-conditioned multipliers, as next to a fold of cycles), CVODE's side
// is integrated again at rtol and atol / 10 and then / 100 (not below rtol
// 1e-13), and the last run is the one compared, as long as CVODE succeeds
// and its matrix moves less from one tolerance to the next than it did
// from the one before (the first run that agrees ends it): its own error,
// not the collocation's, can be what differs (the car's PD next to its fold
// of cycles at 488.5177 N m: matrix difference 1.9e-7 at rtol 1e-11, 5e-8
// at 1e-12).
// Where the field jumps or is not Lipschitz at a switching crossing: where
// the plain trivial multiplier is off by more than 0.1 tol and the
// saltation matrices bring it ten times closer to 1 (SaltatedMultipliers),
// the collocation side is the saltated one, and CVODE bridges the crossings
// of the surfaces where the collocation saw a jump above 1e-2 |f| or a
// Jacobian above 1e3 times its median; where a run fails on a singular
// stretch (not by running out of steps), again bridging the surfaces that
// vanish where it failed (MonodromyCheck::bridges): so that both sides are
// the flow's monodromy, saltation included (docs/periodic-orbits.md: the car's front wheel
// turning back while its tire sticks).
// Where CVODE fails within the first mesh interval (the orbit's tau = 0 on
// a point where the field is not Lipschitz, as the car's full stop), the
// check is made again on the orbit rotated by whole intervals to the mesh
// point farthest from the switching surfaces (MonodromyCheck::base_tau),
// and kept if CVODE gets round from there.
// Throws like FloquetMultipliers, and std::invalid_argument ("tol") unless tol > 0.
MonodromyCheck CheckMonodromy(const VectorField& vf, const PeriodicOrbit& orbit, double tol = 1e-6,
                              const CvodeOptions& cvode = [] {
                                CvodeOptions o;
                                o.rtol = 1e-11;
                                o.atol = 1e-13;
                                o.max_steps = 1000000;
                                return o;
                              }());

// The multipliers at a point of a branch where the orbit's own cannot be
// checked (MonodromyCheck::limitation: it touches a point where the field
// is not Lipschitz, and neither the collocation nor CVODE resolves its
// linearisation), from the orbits on either side of it, each confirmed by
// CVODE. At a nonsmooth bifurcation the Poincare map need not be
// differentiable, and its multipliers are one-sided (di Bernardo, Budd,
// Champneys, Kowalczyk, Piecewise-smooth Dynamical Systems, 2008, chs 6-7:
// the grazing maps); where both sides agree to tol, their common value is
// the point's multipliers as a limit, and otherwise the multipliers jump
// there.
struct OneSidedMultipliers {
  // Both sides given, of the same size, and their non-trivial multipliers
  // within tol of each other.
  bool agree = false;
  // The largest difference between the two sides' non-trivial multipliers
  // (matched greedily), relative to max(1, |mu|); inf where a side is
  // missing or the sizes differ. The trivial ones are not compared: 1 on
  // both sides, their distance from 1 is each side's error.
  double difference = std::numeric_limits<double>::infinity();
  // Where they agree: the matched pairs' means, classified
  // (ClassifyDeflatedMultipliers, the trivial one tracked), with the
  // larger of the two sides' trivial distances; else not ok.
  FloquetResult limit;
  std::string message;
};

// before, after: each side's multipliers with the trivial one first (as
// DeflatedMultipliers gives them), empty for a side without multipliers
// that CVODE confirms. Throws std::invalid_argument ("tol") unless tol > 0.
OneSidedMultipliers CompareOneSided(const Eigen::VectorXcd& before, const Eigen::VectorXcd& after,
                                    double tol, double tol_stability);

// ---------------------------------------------------------------------------
// Continuation.

struct PeriodicOptions {
  // Index of the continuation parameter; -1: look it up by param_name.
  int param_index = -1;
  std::string param_name;
  // Mesh intervals and collocation points for starts from a Hopf point
  // (ContinuePeriodicOrbits keeps the start orbit's mesh).
  int ntst = 50;
  int ncol = 4;
  // Their collocation points (collocation.h): Gauss (AUTO's) or Radau IIA
  // (for stiff orbits).
  CollocationPoints points = CollocationPoints::kGauss;
  // Initial step (its sign: the direction of the parameter for
  // ContinuePeriodicOrbits; from a Hopf or PD point the first step always
  // increases the amplitude and |ds| is used), smallest and largest steps,
  // all in the norm of the file comment.
  double ds = 0.01;
  double ds_min = 1e-8;
  double ds_max = 0.1;
  // Bounds of the continuation parameter: the run ends exactly on a bound (EP).
  double p_min = -std::numeric_limits<double>::infinity();
  double p_max = std::numeric_limits<double>::infinity();
  // Maximum accepted steps.
  int max_steps = 200;
  // The run stops (kDiverged) when the period exceeds this (e.g. a homoclinic orbit).
  double period_max = 1e6;
  // Weights of T and p in the arclength inner product.
  double period_weight = 1.0;
  double param_weight = 1.0;
  // Corrector: Newton until ||dU||_inf <= newton_tol * max(1, ||U||_inf)
  // and the collocation residual at the new iterate is
  // <= residual_tol * max(1, ||u||_inf) (on a stiff segment, e.g. where a
  // tire force is nearly singular, a Newton step below newton_tol can still
  // leave a residual above residual_tol: Newton then iterates on rather than
  // the step being rejected), at most max_newton_iterations iterations; the
  // corrected orbit is then accepted if its own collocation residual
  // (evaluated at it, not at the last linearisation point) is
  // <= residual_tol * max(1, ||u||_inf).
  int max_newton_iterations = 10;
  // The phase condition: -1 the integral one against the reference orbit
  // (AUTO's; the default), k >= 0 the point condition u_k(0) = ref_k(0),
  // which pins where mesh point 0 sits on the orbit (it needs u_k' != 0
  // there; along a branch u_k(0) keeps the start's value). The car's
  // orbits through its full stop are refined with it (vehicle/orbits.h).
  int phase_component = -1;
  double newton_tol = 1e-12;
  double residual_tol = 1e-7;
  // Newton (not chord) on the continuation steps also stops when the error
  // estimate of its quadratic convergence, ||dU_k||^2 / ||dU_{k-1}||
  // (Deuflhard, Newton Methods for Nonlinear Problems, 2004, Sec. 2.1), is
  // <= newton_tol * max(1, ||U||_inf), with ||dU_k|| <= ||dU_{k-1}|| / 10 and
  // ||dU_k|| <= 1e3 newton_tol * max(1, ||U||_inf), and the residual test as
  // above: this saves the last iteration, which would only have confirmed
  // the convergence (its step at roundoff level), and the tangent and
  // multipliers then come from the Jacobian one step (<= 1e3 newton_tol
  // relative) from the solution instead of <= newton_tol. The step control
  // counts the saved iteration. Located points, starts and mesh adaptations
  // always converge in the step. Off by default: with the Jacobian up to
  // 1e3 newton_tol from the solution the trivial multiplier of a smooth
  // orbit is off by up to ~1e-9 instead of < 1e-10 (the Hopf normal form's
  // and Lorenz's orbits in the tests). On for the car
  // (vehicle::DefaultOrbitOptions5): 28 % fewer corrector solves there,
  // and its front-wheel standstill passages, which any change of the path
  // redraws, get through with backtracking (max_backtracks).
  bool newton_estimate = false;
  // Chord (simplified Newton) corrector: the iterations solve with the
  // factorised Jacobian of the last point where the system was linearised
  // on this mesh (usually the previous solution: one factorisation per step
  // instead of one per iteration), and the Jacobian is re-evaluated at the
  // iterate when a step is not below chord_contraction times the previous
  // one. max_newton_iterations then bounds the Jacobian evaluations, and
  // 4 max_newton_iterations the iterations. The solution is the same (to
  // newton_tol), and the tangent and multipliers always come from the
  // Jacobian at the solution. After a mesh adaptation the orbit is
  // re-corrected on the new mesh but keeps the tangent and multipliers of
  // the old one (interpolated; they differ by the discretisation error).
  // false (the default): Newton, a Jacobian per iteration. On smooth
  // problems the chord iteration takes about 30 % less time per step
  // (bench_periodic_orbits); on the car's branch at gamma = 10 deg the
  // Jacobian changes too fast along the stiff stretch before the front
  // wheel's standstill for a reused one, and the branch takes more steps
  // (bench_orbits_car ... chord), so Newton stays the default.
  bool chord = false;
  double chord_contraction = 0.3;
  // Initial guess of the continuation steps' corrector: the parabola
  // through the previous point with the current tangent, extrapolated to
  // the step (error O(ds^3) against the tangent predictor's O(ds^2)); the
  // tangent predictor after a start, a mesh adaptation or a backtrack (no
  // previous point on the current mesh). The equations are the tangent
  // predictor's either way: a guess changes the iterations, not the
  // solution. With the step control below it makes longer steps: 9 %, 10 %
  // and 16 % fewer corrector solves on the car's branches at gamma = 5, 10
  // and 15 deg (README: the robustness check), 20 % fewer Jacobians on
  // bench_periodic_orbits' fixed steps.
  bool quadratic_predictor = true;
  // Step control: grow by step_grow after fewer than target_iterations
  // Newton iterations, shrink by step_shrink after more; halve on failure.
  int target_iterations = 4;
  // With the chord corrector: grow by step_grow when the corrector's first
  // contraction ||dU_2|| / ||dU_1|| is below target_contraction / step_grow,
  // shrink by step_shrink when above target_contraction; a corrector that
  // had to re-evaluate its Jacobian once keeps the step, more than once
  // shrinks it.
  double target_contraction = 0.3;
  double step_grow = 1.5;
  double step_shrink = 0.7;
  // Largest angle between successive tangents [rad] (beyond: step halved).
  double max_angle = 0.3;
  // |mu| > 1 + tol_stability counts as unstable.
  double tol_stability = 1e-6;
  // The multipliers come from the product eigensolver
  // (PeriodicProductEigenvalues over the intervals' transfer matrices) when the
  // pencil's largest modulus exceeds this or it lost the trivial multiplier
  // (|mu_trivial - 1| > 1e-3).
  double product_floquet_above = 1e3;
  // The trivial multiplier deflated from the reported multipliers (Lust,
  // Improved numerical Floquet multipliers, IJBC 11, 2001): the exact
  // monodromy maps the orbit's direction f(u(0)) to itself, so in an
  // orthonormal basis [q1 Q2] with q1 = f(u(0)) / |f(u(0))| it is block upper
  // triangular; the discretisation's error d fills in Q2^T M q1. The
  // multipliers are then taken as q1^T M q1 (the trivial one) and the
  // eigenvalues of Q2^T M Q2, which that error does not touch; with the
  // product eigensolver, per interval from f(u(t_j)) (Q_{j+1}^T T_j Q_j). At a
  // fold of cycles, where the multiplier 1 is double and defective, the
  // plain eigenvalues split by ~sqrt(d) (1 +- 1.5e-5 i at the car's LPC at
  // gamma = 15 deg) and these move by O(d). Only where that is the case:
  // two or more plain multipliers within 1e-2 of 1 (and the deflated trivial
  // one too). Elsewhere the plain eigenvalues are reported; their trivial
  // distance is the error indicator (trivial_tol, mesh adaptation), which
  // the deflated trivial multiplier is not: on strongly non-normal
  // monodromies it stays near 1 where the others are off. false: the plain
  // eigenvalues everywhere.
  bool deflate_trivial = true;
  // An orbit whose trivial multiplier is farther than this from 1 has
  // unreliable multipliers (the stiff or fast segments of the orbit are
  // under-resolved, or the product is too ill-conditioned): its stability is
  // reported but flagged, it triggers a mesh adaptation (if adapt_every > 0),
  // and no PD/LPC/NS is reported next to it.
  double trivial_tol = 1e-2;
  // A PD, LPC or NS whose n_unstable change does not fit (1, 1, 2) between
  // orbits with reliable multipliers is retried with halved steps this many
  // times, then dropped; one next to an unreliable orbit is dropped at once
  // (PeriodicDiagnostics::unexplained says where and why in both cases).
  // Neither is located before the last retry (an NS is: whether its pair is
  // complex decides), and one next to an unreliable orbit never is (its
  // bracket is what unexplained gives then), unless two or more are in one
  // step that the split mesh judges (reconcile_split). A located LPC is judged by its
  // own trivial multiplier or, where that is off, by the mean of its two
  // multipliers nearest 1 (at a fold the multiplier 1 is double: the
  // collocation error d splits it by ~sqrt(d), their mean by O(d)).
  int max_unexplained_retries = 3;
  // Two or more PD/LPC/NS located in one step (after its retries) are
  // judged by the orbits corrected between them (n_unstable on each side).
  // Where those orbits' own multipliers are unreliable, by
  // SplitMeshMultipliers with this split instead (its trivial multiplier
  // within trivial_tol); a located one whose own orbit is unreliable is
  // located again, where the crossing multiplier of the split mesh is on the
  // circle (its multipliers_estimated). Two or more candidates in a step
  // with an unreliable end are located and judged so too where the split
  // mesh gives both ends the same n_unstable (a stability excursion within
  // the step, which EstimateUnreliableStability between the branch's points
  // cannot see). 0: none of this (such points are dropped as unexplained).
  int reconcile_split = 8;
  // Backtracking: a step that fails below ds_min (where the run would stop
  // with kStepTooSmall) resumes from the accepted point k backtrack_steps
  // steps before the last one at the k-th backtrack of the run, with the
  // step it had there times 0.7^k, at most max_backtracks times per run;
  // the points and special points after it are discarded (an observer sees
  // their replacements as new points; PeriodicDiagnostics::backtracks says
  // where and why). On stiff passages whose outcome depends on the path at
  // round-off level (the car's front tire sticking on its nearly stopped
  // wheel: docs/periodic-orbits.md) each attempt is a new approach. A run that never fails
  // below ds_min is unchanged by it, bit for bit. 0: stop at once.
  int max_backtracks = 3;
  int backtrack_steps = 10;
  // Detection of special points.
  bool detect_pd = true;
  bool detect_lpc = true;
  bool detect_ns = true;
  bool detect_nonsmooth = true;
  // Location stops when the arclength bracket is below
  // location_tol * max(1, |ds|), or after max_location_steps corrector solves.
  double location_tol = 1e-10;
  int max_location_steps = 60;
  // Mesh adaptation (AdaptMesh: AUTO's equidistribution, on the smoothed
  // monitor) every adapt_every accepted steps; 0: never.
  int adapt_every = 0;
  // Such a scheduled adaptation is skipped when the mesh equidistributes
  // the monitor within this ratio (MeshEquidistribution below it; 0: never
  // skipped, as AUTO). The adaptations after a lost trivial multiplier and
  // after a failed step are never skipped.
  // The car's orbits use 3 (vehicle::DefaultOrbitOptions5: why).
  double adapt_above = 0.0;
  // Keep each point's profile in the branch (the special points always keep theirs).
  bool store_profiles = true;
  // Threads sharing each collocation system's intervals (ThreadTeam of
  // thread_team.h): linearisation, condensation, back-substitution and the
  // transfer matrices. The branch is the same bit for bit on any number
  // (test CarOrbits.BranchIsTheSameBitForBitOnTwoThreads); only the
  // wall time changes. 1 (the default): the calling thread alone; at most 64.
  int threads = 1;

  bool IsValid(std::string* error) const;
};

// One orbit of a branch.
struct OrbitPoint {
  int step = 0;
  // Cumulative arclength, 0 at the first corrected orbit.
  double s = 0.0;
  Eigen::VectorXd params;
  double param = 0.0;
  double period = 0.0;
  // The orbit (mesh, profile, period, params); the profile is empty when
  // store_profiles is false (except for special points).
  PeriodicOrbit orbit;
  // Per-state min and max over the nodes; amplitude = max over nodes of
  // ||u(tau) - mean u||_2 (the radius for a circle).
  Eigen::VectorXd x_min, x_max;
  double amplitude = 0.0;
  // Floquet multipliers (sorted by decreasing modulus), trivial distance, stability.
  Eigen::VectorXcd multipliers;
  double trivial_distance = 0.0;
  int n_unstable = 0;
  bool stable = true;
  // trivial_distance <= trivial_tol (see PeriodicOptions).
  bool multipliers_reliable = true;
  // Where the multipliers are not reliable: the estimate of
  // EstimateUnreliableStability (empty and -1 until it has run; -1 also
  // where it is not settled). The trivial multiplier first, then the others
  // by decreasing modulus.
  Eigen::VectorXcd multipliers_estimated;
  int n_unstable_estimated = -1;
  // Per switching function: min and max over the orbit.
  Eigen::VectorXd switching_min, switching_max;
  // Test functions at the point.
  double test_pd = 0.0, test_lpc = 0.0, test_ns = 0.0;
  PointType type = PointType::kRegular;
  double ds = 0.0;
  int newton_iterations = 0;
};

// A PD, LPC or NS: a bifurcation of cycles, whose orbit has a non-trivial
// multiplier on the unit circle (its own n_unstable is either side's).
inline bool IsCycleBifurcation(PointType type) {
  return type == PointType::kPeriodDoubling || type == PointType::kFoldOfCycles ||
         type == PointType::kNeimarkSacker;
}

struct OrbitSpecialPoint {
  PointType type = PointType::kRegular;
  // "period_doubling", "fold_of_cycles", "neimark_sacker", "end_point",
  // "graze_min:<h name>", "graze_max:<h name>".
  std::string test_name;
  SpecialPointStatus status = SpecialPointStatus::kConverged;
  OrbitPoint point;
  int index = -1;  // in PeriodicBranch::points
  double param_lo = 0.0, param_hi = 0.0, s_lo = 0.0, s_hi = 0.0;
  double test_value = 0.0;
  int n_unstable_before = 0, n_unstable_after = 0, delta_unstable = 0;
  int location_iterations = 0;
  // The unit tangent at the point (for branch switching).
  Eigen::VectorXd tangent;
  std::string message;
};

struct PeriodicBranch {
  int param_index = 0;
  std::vector<VariableInfo> state_names, param_names, switching_names;
  std::vector<OrbitPoint> points;
  std::vector<OrbitSpecialPoint> special_points;
};

using OrbitObserver = std::function<bool(const OrbitPoint&)>;

struct PeriodicDiagnostics {
  // Accepted steps (after a backtrack, those discarded count too: the
  // diagnostics count the work done).
  int steps = 0;
  int corrector_failures = 0;
  int angle_rejections = 0;
  int newton_iterations = 0;
  int corrector_solves = 0;
  // Evaluations of the collocation residual, and of the Jacobian with it
  // (each followed by a factorisation when solved with).
  int residual_evaluations = 0;
  int jacobian_evaluations = 0;
  int mesh_adaptations = 0;
  // Scheduled adaptations skipped on a mesh that equidistributed the
  // monitor within adapt_above.
  int adaptations_skipped = 0;
  // Points whose multipliers came from the product eigensolver.
  int product_floquet = 0;
  int unexplained_retries = 0;
  // ContinuePeriodicOrbits' start was corrected at fixed period (its
  // correction at fixed parameter failed), so sign(ds) was the period's.
  bool started_at_fixed_period = false;
  // Where the corrector solves went: event location (special points and
  // parameter bounds), mesh adaptation, rejected steps (failed correctors
  // and tangent-angle rejections).
  int location_solves = 0;
  int adaptation_solves = 0;
  int rejected_solves = 0;
  // Time in the Floquet multipliers (pencil and product eigensolver) [s].
  double floquet_time = 0.0;
  // PD/LPC/NS candidates not reported, with the reason (of the path kept).
  std::vector<std::string> unexplained;
  // Each backtrack (PeriodicOptions::max_backtracks): where the step failed,
  // why, and where the run resumed.
  std::vector<std::string> backtracks;
  double wall_time = 0.0;  // [s]
};

struct PeriodicResult {
  ContinuationStatus status = ContinuationStatus::kMaxSteps;
  std::string message;
  PeriodicBranch branch;
  PeriodicDiagnostics diagnostics;
};

// The small-amplitude orbit at a Hopf point: u(tau) = x + amplitude (Re q
// cos 2 pi tau - Im q sin 2 pi tau), T = 2 pi / omega, on a uniform mesh.
// Throws std::invalid_argument ("hopf", "amplitude", "ntst", "ncol").
PeriodicOrbit OrbitFromHopf(const HopfResult& hopf, double amplitude, int ntst, int ncol = 4,
                            CollocationPoints points = CollocationPoints::kGauss);

// Continues the orbits born at a converged Hopf point (HopfResult of
// LocateHopf) in params[options.param_index] (which should be hopf.param_index);
// the first step leaves the Hopf point along the amplitude direction with
// step |ds|. Throws std::invalid_argument on invalid options or a Hopf
// result that is not converged ("hopf").
PeriodicResult ContinueOrbitsFromHopf(const VectorField& vf, const HopfResult& hopf,
                                      const PeriodicOptions& options,
                                      const OrbitObserver& observer = {});

// Continues from an (approximate) orbit: it is corrected at fixed parameter,
// then continued in the direction sign(ds) of the parameter. Where that
// correction fails (singular on a fold of cycles or on a near-vertical
// segment of the branch, such as the car's at 463.5209 N m, gamma = 5 deg),
// it is corrected at fixed period instead and continued in the direction
// sign(ds) of the period.
PeriodicResult ContinuePeriodicOrbits(const VectorField& vf, const PeriodicOrbit& start,
                                      const PeriodicOptions& options,
                                      const OrbitObserver& observer = {});

// Starts the period-doubled branch at a located PD point (type
// kPeriodDoubling): the orbit traversed twice (period 2T, 2 ntst intervals)
// plus a step along the Floquet eigenfunction of -1, sign-flipped on the
// second half. Throws std::invalid_argument ("pd") for another type.
// Where the branch comes back to its parent, at another of the parent's
// period doublings (a period-doubling bubble, as the car's at gamma = 10
// deg between 488.089 and 488.5177 N m), it ends at its last point before
// it, status kRejoined: through that branch point of the doubled system it
// would go on along the same orbits shifted by half a period, round the
// bubble again. The step across it is the one where the half-period
// difference u(tau) - u(tau + 1/2) of the orbits changes sign; the message
// gives its ends (near the parent's point the doubled branch is a parabola
// in the parameter, so they need not bracket the parent's parameter).
PeriodicResult SwitchAtPeriodDoubling(const VectorField& vf, const OrbitSpecialPoint& pd,
                                      const PeriodicOptions& options,
                                      const OrbitObserver& observer = {});

// An adapted mesh for `orbit`: AUTO's equidistribution of
// |u^(ncol+1)|^(1/(ncol+1)) (the ncol-th derivatives of the interval
// polynomials, differenced between neighbouring intervals), the monitor
// smoothed over neighbouring intervals, with the profile interpolated onto
// it. ntst may differ from the orbit's (0: keep).
PeriodicOrbit AdaptMesh(const PeriodicOrbit& orbit, int ntst = 0);

// How far orbit's mesh is from equidistributing AdaptMesh's monitor: the
// largest of the intervals' shares rho_j h_j of the monitor's integral over
// their mean (1 where AdaptMesh would keep the mesh).
double MeshEquidistribution(const PeriodicOrbit& orbit);

// `orbit` interpolated onto `mesh` (increasing from 0 to 1; the number of
// intervals may differ), the last node kept exactly. Throws
// std::invalid_argument for another mesh.
PeriodicOrbit OrbitOnMesh(const PeriodicOrbit& orbit, const Eigen::VectorXd& mesh);

// The times tau in (0, 1) where a switching function h_k(u(tau), p) of vf
// changes sign along the orbit (sign changes between consecutive nodes,
// refined by bisection on the interval polynomial to ~1e-15), sorted. On
// these the vector field of a piecewise-smooth model is only finitely smooth
// (the car's adhesion ellipses: f is C^1, its second derivative jumps), so
// the collocation polynomials lose their order on the interval that contains
// one.
std::vector<double> SwitchingCrossings(const VectorField& vf, const PeriodicOrbit& orbit);

// The same equidistribution, then the mesh point nearest to each switching
// crossing (SwitchingCrossings) is moved onto it, so that no interval
// contains a kink of the field in its interior (mesh points 0 and 1 stay;
// a crossing in the first or last interval moves mesh point 1 or ntst - 1;
// two crossings never share a mesh point: the later one is then left
// inside its interval). On the car's orbit H (541.5 N m, gamma = 10 deg)
// this is what makes the collocation monodromy converge with the mesh:
// with the kinks inside intervals its trivial multiplier is off by 3e-6 at
// 240 and 3e-4 at 480 intervals; with mesh points on them, 5e-8 at 480.
// Without switching functions this is AdaptMesh(orbit, ntst).
PeriodicOrbit AdaptMesh(const VectorField& vf, const PeriodicOrbit& orbit, int ntst = 0);

// Largest distance from a switching crossing of `orbit` to its nearest mesh
// point, relative to the width of the interval it lies in (0: every
// crossing on a mesh point, or none).
double SwitchingMeshDistance(const VectorField& vf, const PeriodicOrbit& orbit);

// Which of the orbit's period and parameter CorrectOrbit keeps fixed.
enum class OrbitConstraint {
  kParameter,  // p = params[param_index] (singular at a fold of cycles)
  kPeriod,     // T (singular where T is extremal along the branch)
};

// Corrects `orbit` on its own mesh by Newton (options: tolerances, ncol as
// in the orbit) with the phase condition against itself (the integral one,
// or u_k(0) fixed with options.phase_component = k) and the constraint
// fixed; the result carries multipliers, stability and switching extrema as
// on a branch. ok false with a message if Newton fails. Throws like
// ContinuePeriodicOrbits on invalid options or orbit.
struct OrbitCorrection {
  bool ok = false;
  std::string message;
  OrbitPoint point;
};
OrbitCorrection CorrectOrbit(const VectorField& vf, const PeriodicOrbit& orbit,
                             const PeriodicOptions& options,
                             OrbitConstraint constraint = OrbitConstraint::kParameter);

// Locates the stability changes of EstimatedStabilityChanges
// (periodic_export.h) where n_unstable changes by one (a real multiplier
// crosses the unit circle) or two (a complex pair) by the estimate. The crossing
// multiplier is the max(n_before, n_after)-th non-trivial one of
// SplitMeshMultipliers(split), whose ln|mu| changes sign: between the
// adjacent pair of points (from the change's `before` to `at`, across any
// points of unknown stability) where it does, by Illinois along the secant
// from the earlier orbit to the later one (both on the earlier one's mesh,
// the arclength plane orthogonal to the secant). The split mesh's transfer
// matrices need only the intervals' condensation, which stays regular where
// a non-trivial multiplier is 1. Each located one is inserted into the
// branch (points and special points, between the pair) by the multiplier on
// the circle at the located orbit: an LPC at +1 (generically a fold of
// cycles, though on the car's steep segments the branch's parameter turns
// there by less than its discretisation error), a PD at -1, an NS for a
// complex pair (else it is not located), test name "estimated_<test>", the split mesh's
// multipliers as multipliers_estimated (n_unstable_estimated -1: on the
// circle); its message gives ln|mu| of the same multiplier on the mesh split
// split / 2 times, about 2^(2 ncol - 1) times the location's error in it
// on Radau points (PeriodicOrbits.LocatesEstimatedStabilityChanges...).
// The branch's own multipliers at the point are as unreliable as on either
// side. One line per change (located or why not) goes to *messages if not
// null. Returns the number located. Throws std::invalid_argument
// ("branch", "split") on a null branch or split < 2, and like CorrectOrbit
// on invalid options.
int LocateEstimatedStabilityChanges(const VectorField& vf, PeriodicBranch* branch,
                                    const PeriodicOptions& options, int split = 8,
                                    std::vector<std::string>* messages = nullptr);

}  // namespace vbif
