// Benchmark of the car's periodic orbits (Fig 9(d-e)): the orbits born at the
// Hopf point of the 5-DoF car at gamma = 10 deg continued in Md over
// [480, 550] N m with DefaultOrbitOptions5 (ntst 80, ncol 4, mesh adapted
// every 3 steps), as vbif orbits does. Reports the special points, the
// accepted steps, the corrector solves (Newton iterations) and where they
// went (event location, mesh adaptation, rejected steps), the wall and CPU
// time of the continuation and per step (corrector, tangent, Floquet
// multipliers, event location and mesh adaptation included), the time spent
// in the Floquet multipliers within it, and the cost of the Floquet
// multipliers alone (FloquetMultipliers re-run on every stored orbit: one
// linearisation and condensation plus the eigenvalue solve). On a shared
// machine the CPU times are the figures to compare.
//
//   bench_orbits_car [gamma_deg = 10] [max_steps = 3000] [chord] [no-estimate] [gauss]
//                    [tangent] [target=N] [threads=N] [repeat=N]
//
// With "chord", the corrector is the chord iteration (PeriodicOptions::chord)
// instead of Newton; with "no-estimate", Newton does not stop by its error
// estimate (PeriodicOptions::newton_estimate, on in the car's defaults,
// DefaultOrbitOptions5); with "gauss", the collocation
// points are Gauss-Legendre instead of the car's default Radau IIA; with
// "tangent", the corrector starts from the tangent predictor instead of the
// quadratic one (PeriodicOptions::quadratic_predictor); target=N sets
// PeriodicOptions::target_iterations; with threads=N, N threads share each
// collocation system's intervals
// (PeriodicOptions::threads, default 1: the branch is the same bit for bit,
// the wall time is what changes, and the CPU time counts all threads).
// With repeat=N (default 1) the continuation is run N times (the same
// branch each time) and the time per step of each run is printed with their
// minimum and median: on a shared VM whose other tenants slow a run by up
// to 2x from one minute to the next, the minimum is the machine's speed
// and the median the typical one.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <cstdio>
#include <cstdlib>
#include <numbers>
#include <string>
#include <vector>

#include "vbif/continuation/hopf.h"
#include "vbif/continuation/periodic.h"
#include "vbif/vehicle/branches.h"
#include "vbif/vehicle/orbits.h"
#include "vbif/vehicle/single_track.h"

int main(int argc, char** argv) {
  using namespace vbif;
  using Clock = std::chrono::steady_clock;
  const double gamma_deg = argc > 1 ? std::atof(argv[1]) : 10.0;
  const int max_steps = argc > 2 ? std::atoi(argv[2]) : 3000;
  bool chord = false, no_estimate = false, gauss = false, tangent = false;
  int threads = 1, target = 0, repeat = 1;
  for (int i = 3; i < argc; ++i) {
    if (std::string(argv[i]).rfind("threads=", 0) == 0) threads = std::atoi(argv[i] + 8);
    chord = chord || std::string(argv[i]) == "chord";
    no_estimate = no_estimate || std::string(argv[i]) == "no-estimate";
    gauss = gauss || std::string(argv[i]) == "gauss";
    tangent = tangent || std::string(argv[i]) == "tangent";
    if (std::string(argv[i]).rfind("target=", 0) == 0) target = std::atoi(argv[i] + 7);
    if (std::string(argv[i]).rfind("repeat=", 0) == 0) repeat = std::atoi(argv[i] + 7);
  }
  if (repeat < 1 || repeat > 100) {
    std::fprintf(stderr, "repeat must lie in [1, 100]\n");
    return 2;
  }
  const double gamma = gamma_deg * std::numbers::pi / 180.0;
  const vehicle::SingleTrack5 car;
  const VectorField vf = MakeVectorField(car);
  vehicle::BranchStudyOptions st = vehicle::DefaultStudy5();
  st.from = 480.0;
  st.to = 550.0;
  auto t0 = Clock::now();
  const vehicle::BranchStudyResult study = vehicle::ContinueSteadyStates5(car, gamma, st);
  const double steady_s = std::chrono::duration<double>(Clock::now() - t0).count();
  const SpecialPoint* hb = nullptr;
  for (const auto& run : study.seeded.runs)
    for (const auto& sp : run.result.branch.special_points)
      if (sp.type == PointType::kHopf && !hb) hb = &sp;
  if (!hb) {
    std::printf("no Hopf point in [%g, %g]\n", st.from, st.to);
    return 1;
  }
  const HopfResult h = LocateHopf(vf, hb->point.x, hb->point.params, vehicle::SingleTrack5::kMd);
  if (h.status != HopfStatus::kConverged) {
    std::printf("Hopf point not located: %s\n", h.message.c_str());
    return 1;
  }
  PeriodicOptions o = vehicle::DefaultOrbitOptions5();
  o.p_min = st.from;
  o.p_max = st.to;
  o.max_steps = max_steps;
  o.chord = chord;
  if (no_estimate) o.newton_estimate = false;
  if (gauss) o.points = CollocationPoints::kGauss;
  o.threads = threads;
  if (tangent) o.quadratic_predictor = false;
  if (target > 0) o.target_iterations = target;
  t0 = Clock::now();
  const std::clock_t c0 = std::clock();
  const PeriodicResult r = ContinueOrbitsFromHopf(vf, h, o);
  const double total = std::chrono::duration<double>(Clock::now() - t0).count();
  const double cpu = static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC;
  std::vector<double> per_step{r.diagnostics.steps > 0 ? 1e3 * total / r.diagnostics.steps : NAN};
  for (int k = 1; k < repeat; ++k) {
    const auto t = Clock::now();
    const PeriodicResult again = ContinueOrbitsFromHopf(vf, h, o);
    const double s = std::chrono::duration<double>(Clock::now() - t).count();
    if (again.diagnostics.steps != r.diagnostics.steps) {
      std::printf("repeat %d took %d steps, the first %d\n", k, again.diagnostics.steps,
                  r.diagnostics.steps);
      return 1;
    }
    per_step.push_back(1e3 * s / again.diagnostics.steps);
  }
  const PeriodicDiagnostics& d = r.diagnostics;
  // Floquet multipliers alone, on every stored orbit of the branch.
  int n_floquet = 0;
  t0 = Clock::now();
  const std::clock_t c1 = std::clock();
  for (const OrbitPoint& p : r.branch.points) {
    if (p.orbit.profile.cols() == 0) continue;
    const FloquetResult f = FloquetMultipliers(vf, p.orbit, vehicle::SingleTrack5::kMd);
    n_floquet += f.ok ? 1 : 0;
  }
  const double floquet_s = std::chrono::duration<double>(Clock::now() - t0).count();
  const double floquet_cpu = static_cast<double>(std::clock() - c1) / CLOCKS_PER_SEC;
  std::printf("car orbits, gamma = %g deg, %s points, %d thread%s: Hopf Md = %.6f, "
              "steady-state study %.2f s\n",
              gamma_deg, ToString(o.points), threads, threads == 1 ? "" : "s", h.param_value, steady_s);
  std::printf("  status %s (%s), last Md = %.6f\n", ToString(r.status), r.message.c_str(),
              r.branch.points.empty() ? NAN : r.branch.points.back().param);
  for (const OrbitSpecialPoint& sp : r.branch.special_points)
    std::printf("  %-4s Md = %.8f  T = %.5f  amplitude %.4f  %s\n", ToString(sp.type), sp.point.param,
                sp.point.period, sp.point.amplitude, sp.test_name.c_str());
  std::printf("  steps %d, corrector failures %d, corrector solves %d, mesh adaptations %d "
              "(%d skipped), product eigensolver %d, unexplained retries %d\n",
              d.steps, d.corrector_failures, d.corrector_solves, d.mesh_adaptations,
              d.adaptations_skipped, d.product_floquet, d.unexplained_retries);
  std::printf("  corrector solves: %d Newton, %d location, %d mesh adaptation, %d rejected steps\n",
              d.newton_iterations, d.location_solves, d.adaptation_solves, d.rejected_solves);
  std::printf("  evaluations: %d residuals, %d Jacobians (each factorised once); %.2f Jacobians/step\n",
              d.residual_evaluations, d.jacobian_evaluations,
              d.steps > 0 ? static_cast<double>(d.jacobian_evaluations) / d.steps : NAN);
  std::printf("  continuation %.3f s wall, %.3f s CPU, %.2f ms/step wall, %.2f ms/step CPU; "
              "Floquet within it %.3f s wall\n",
              total, cpu, d.steps > 0 ? 1e3 * total / d.steps : NAN,
              d.steps > 0 ? 1e3 * cpu / d.steps : NAN, d.floquet_time);
  if (repeat > 1) {
    std::printf("  %d runs, ms/step wall:", repeat);
    for (double v : per_step) std::printf(" %.2f", v);
    std::vector<double> sorted = per_step;
    std::sort(sorted.begin(), sorted.end());
    const size_t mid = sorted.size() / 2;
    const double median = sorted.size() % 2 ? sorted[mid] : 0.5 * (sorted[mid - 1] + sorted[mid]);
    std::printf("; minimum %.2f, median %.2f ms/step\n", sorted.front(), median);
  }
  std::printf("  Floquet multipliers alone: %d orbits, %.3f s wall, %.3f s CPU, %.2f ms/orbit CPU\n",
              n_floquet, floquet_s, floquet_cpu, n_floquet > 0 ? 1e3 * floquet_cpu / n_floquet : NAN);
  // After the continuation (as the study runs them): the stability where the
  // trivial multiplier is lost, and the location of its changes.
  PeriodicBranch branch = r.branch;
  t0 = Clock::now();
  const int estimated = EstimateUnreliableStability(vf, &branch, 2, o.tol_stability);
  const double estimate_s = std::chrono::duration<double>(Clock::now() - t0).count();
  t0 = Clock::now();
  const int located = LocateEstimatedStabilityChanges(vf, &branch, o);
  const double locate_s = std::chrono::duration<double>(Clock::now() - t0).count();
  std::printf("  stability estimate on %d orbits %.3f s wall (%.2f ms/orbit), %d change(s) located "
              "%.3f s wall\n",
              estimated, estimate_s, estimated > 0 ? 1e3 * estimate_s / estimated : NAN, located,
              locate_s);
  return 0;
}
