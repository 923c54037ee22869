// Benchmark: MDBM finds every 5-DoF steady state at one (gamma, Md) in the
// default box (issue target: under 50 ms on the reference machine). Reports the
// median wall time of repeated runs and the residual evaluations per run.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <vector>

#include "vbif/vehicle/steady_state.h"

int main() {
  using namespace vbif::vehicle;
  const SingleTrack5 car;
  struct Case { double gamma_deg, md; } cases[] = {{5, 200}, {5, 545}, {5, 622}, {10, 696.7}, {10, 54.1}};
  int failures = 0;
  for (const Case& c : cases) {
    std::vector<double> ms;
    SteadyResult res;
    for (int rep = 0; rep < 7; ++rep) {
      const auto t0 = std::chrono::steady_clock::now();
      res = FindSteadyStates5(car, c.gamma_deg * M_PI / 180.0, c.md);
      ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    }
    std::sort(ms.begin(), ms.end());
    if (res.status != SteadyStatus::kOk) ++failures;
    std::printf("mdbm_steady gamma=%4.1f deg Md=%6.1f N m: %zu states, %ld evaluations, %d candidates, median %.1f ms (min %.1f)\n",
                c.gamma_deg, c.md, res.states.size(), res.evaluations, res.candidates, ms[ms.size() / 2], ms[0]);
  }
  return failures == 0 ? 0 : 1;
}
