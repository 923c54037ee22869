// Uses the installed vbif through find_package(vbif) and vbif::vehicle: finds
// the steady states of the 5-DoF car at one (gamma, Md) by MDBM and checks the
// cornering state of Table 2 (gamma = 5 deg, Md = 200 N m: v = 14.96 m/s).
// Prints "consumer ok" on success; scripts/test.sh checks for that line.
#include <cmath>
#include <cstdio>

#include "vbif/vehicle/steady_state.h"

int main() {
  using namespace vbif::vehicle;
  const SingleTrack5 car;  // Table 1 parameters
  const SteadyResult res = FindSteadyStates5(car, 5.0 * M_PI / 180.0, 200.0);
  bool ok = res.status == SteadyStatus::kOk && res.states.size() == 1;
  if (ok) {
    const SteadyState& s = res.states[0];
    std::printf("%s v = %.4f m/s, %d unstable eigenvalues\n", ToString(s.type), s.x[0],
                s.n_unstable);
    ok = s.type == SteadyType::kCornering && std::abs(s.x[0] - 14.96) <= 0.005 &&
         s.n_unstable == 0;
  }
  std::printf("%s\n", ok ? "consumer ok" : "consumer FAILED");
  return ok ? 0 : 1;
}
