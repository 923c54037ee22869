// Benchmark: a 130 s simulation of the 5-DoF car with its latent kinematics at
// gamma = 10 deg, Md = 696.7 N m from the donut D (perturbed along its leading
// eigenvector): the trajectory leaves D and settles on the large stable orbit
// through the near-standstill (Figs 10(d), 11(d)). Reports simulated seconds
// per wall-clock second (median of repeated runs) and the CVODE work.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include "vbif/vehicle/simulate.h"
#include "vbif/vehicle/steady_state.h"

int main() {
  using namespace vbif::vehicle;
  const SingleTrack5 car;
  const double gamma = 10.0 * M_PI / 180.0, md = 696.7;
  const SteadyResult sr = FindSteadyStates5(car, gamma, md);
  const SteadyState* d = nullptr;
  for (const SteadyState& s : sr.states)
    if (s.type == SteadyType::kDonut) d = &s;
  if (!d) {
    std::printf("simulate_car: no donut state at Md = %.1f\n", md);
    return 1;
  }
  Eigen::VectorXd x0 = d->x;
  x0[1] += 0.01;
  SimulationOptions o;
  o.t_end = 130.0;
  o.dt = 0.01;
  o.events = {YawRateSection(d->x[2])};
  o.log_switching = true;
  std::vector<double> wall;
  SimulationResult r;
  for (int rep = 0; rep < 5; ++rep) {
    r = SimulateCar5(car, o, MakeSimState(x0), ConstantInputs(gamma, md));
    wall.push_back(r.wall_time);
  }
  std::sort(wall.begin(), wall.end());
  const PoincarePeriod p = DetectPeriod(r, 0);
  std::printf("simulate_car Md=%.1f N m, 130 s from D: %s, %zu rows, %ld steps, %ld rhs evals; "
              "median %.1f ms -> %.0f simulated s per wall s; attractor period %.4f s (%s)\n",
              md, ToString(r.status), r.rows.size(), r.num_steps, r.num_rhs_evals, 1e3 * wall[2],
              o.t_end / wall[2], p.period, p.message.c_str());
  return r.ok() ? 0 : 1;
}
