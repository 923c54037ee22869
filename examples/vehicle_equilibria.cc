// Vehicle equilibria: every steady state of the 5-DoF car at one steering
// angle and driving torque, found by MDBM without an initial guess.
#include <cstdio>

#include "vbif/vehicle/steady_state.h"

int main() {
  using namespace vbif::vehicle;
  const SingleTrack5 car;                // Table 1 parameters
  const double gamma = 10.0 * M_PI / 180.0, md = 696.7;
  const SteadyResult res = FindSteadyStates5(car, gamma, md);
  std::printf("%zu steady states at gamma = 10 deg, Md = 696.7 N m\n", res.states.size());
  for (const SteadyState& s : res.states)
    std::printf("%-9s v=%7.3f sigma=%7.3f omega=%7.3f  %s\n", ToString(s.type), s.x[0], s.x[1],
                s.x[2], s.n_unstable ? "unstable" : "stable");
  return res.status == SteadyStatus::kOk ? 0 : 1;
}
