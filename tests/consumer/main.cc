// Uses the installed vbif: a header-only template (the combined-slip brush
// model) and a compiled symbol of libvbif_core (VectorField::StateIndex).
// Prints "consumer ok" on success; scripts/test.sh checks for that line.
// TODO(lead): switch to a vehicle API call once vehicle/ has a stable one.
#include <cmath>
#include <cstdio>

#include "vbif/core/vector_field.h"
#include "vbif/tire/brush.h"

int main() {
  const vbif::tire::TireParams tp;  // Table 1 defaults
  const auto f = vbif::tire::CombinedSlip(tp, 5000.0, 0.0474, 0.0525);
  std::printf("Fx = %.2f N, Fy = %.2f N, Mz = %.3f N m\n", f.Fx, f.Fy, f.Mz);

  const vbif::VectorField vf;  // empty field: no states, so every name is unknown
  const int idx = vf.StateIndex("v");
  std::printf("StateIndex(\"v\") on an empty field = %d\n", idx);

  const bool ok = std::isfinite(f.Fx) && std::isfinite(f.Fy) && std::isfinite(f.Mz) &&
                  f.Fx > 0.0 && f.Fy > 0.0 && idx == -1;
  std::printf("%s\n", ok ? "consumer ok" : "consumer FAILED");
  return ok ? 0 : 1;
}
