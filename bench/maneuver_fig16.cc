// Benchmark: the Fig 16 maneuver (examples/maneuvers/fig16.toml, built here in
// code): from standstill the counterclockwise donut D with the published K_D
// (41), at 30 s the clockwise donut (mirrored K_D), at 62.5 s the
// counterclockwise drifting (mirrored K_C), at 95 s the clockwise drifting C
// (K_C); 130 s at dt = 0.01 s. Reports the simulated time, the wall time
// (median of 5 runs, the steady-state searches and designs excluded: they are
// resolved once by RunManeuver before the simulation and timed apart) and the
// real-time factor, and each phase's convergence.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <vector>

#include "vbif/vehicle/maneuver.h"

int main() {
  using namespace vbif::vehicle;
  const SingleTrack5 car;
  const double g = 10.0 * M_PI / 180.0, md = 696.7;
  auto phase = [&](const char* name, double start, SteadyType type, double gamma, const Gain5& k,
                   bool mirror) {
    ManeuverPhase p;
    p.name = name;
    p.start.t = start;
    p.target.gamma = gamma;
    p.target.md = md;
    p.target.type = type;
    p.controller.source = GainSource::kExplicit;
    p.controller.k = k;
    p.controller.mirror = mirror;
    return p;
  };
  ManeuverSpec spec;
  spec.t_end = 130.0;
  spec.dt = 0.01;
  spec.phases = {phase("counterclockwise donut", 0.0, SteadyType::kDonut, g, PublishedGainD(), false),
                 phase("clockwise donut", 30.0, SteadyType::kDonut, -g, PublishedGainD(), true),
                 phase("counterclockwise drifting", 62.5, SteadyType::kDrifting, -g, PublishedGainC(), true),
                 phase("clockwise drifting", 95.0, SteadyType::kDrifting, g, PublishedGainC(), false)};
  std::vector<double> sim_wall, total_wall;
  ManeuverResult r;
  for (int rep = 0; rep < 5; ++rep) {
    const auto t0 = std::chrono::steady_clock::now();
    r = RunManeuver(car, spec);
    total_wall.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    sim_wall.push_back(r.simulation.wall_time);
    if (!r.ok()) {
      std::printf("maneuver_fig16: %s: %s\n", ToString(r.status), r.message.c_str());
      return 1;
    }
  }
  std::sort(sim_wall.begin(), sim_wall.end());
  std::sort(total_wall.begin(), total_wall.end());
  const double t_sim = r.simulation.t;
  std::printf("maneuver_fig16: %.1f s simulated, %zu rows, %ld steps, %ld rhs evals; simulation "
              "median %.1f ms -> real-time factor %.0fx; with the 4 steady-state searches and "
              "designs median %.1f ms (%.0fx)\n",
              t_sim, r.simulation.rows.size(), r.simulation.num_steps, r.simulation.num_rhs_evals,
              1e3 * sim_wall[2], t_sim / sim_wall[2], 1e3 * total_wall[2], t_sim / total_wall[2]);
  for (const PhaseSummary& s : r.summaries) {
    std::printf("  phase %d %-26s [%6.2f, %6.2f] s: %s", s.index, s.name.c_str(), s.t_start, s.t_end,
                s.converged ? "converged" : "not converged");
    if (s.converged) std::printf(" in %.2f s", s.t_converge);
    std::printf(", peak steering %.2f deg, final error %.2e, saturated %.3f\n", s.peak_steering_deg,
                s.final_error, s.saturated_fraction);
  }
  return 0;
}
