// Tire curves: the lateral force of the combined-slip brush model (eq 20)
// against the slip angle, at zero longitudinal slip and at Sx = 0.05, next to
// the pure-lateral brush model (4)-(5) that it reduces to for Sx = 0.
#include <cmath>
#include <cstdio>

#include "vbif/tire/brush.h"

int main() {
  using namespace vbif::tire;
  const TireParams tp;  // Table 1
  const double fz = 5000.0;
  std::printf("alpha_deg,Fy_brush_N,Fy_combined_Sx0_N,Fy_combined_Sx005_N\n");
  for (int i = 0; i <= 30; ++i) {
    const double alpha = i * M_PI / 180.0;
    const double sy = std::tan(alpha);
    std::printf("%d,%.3f,%.3f,%.3f\n", i, BrushLateral(tp, fz, alpha).Fy,
                CombinedSlip(tp, fz, 0.0, sy).Fy, CombinedSlip(tp, fz, 0.05, sy).Fy);
  }
  return 0;
}
