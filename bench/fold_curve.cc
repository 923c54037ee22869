// Benchmark: the two fold curves of the 5-DoF car's cornering/donut branch in
// (Md, gamma) for gamma in [3, 20] deg, started from the LP points of the
// gamma = 10 deg Md-study (the study is not timed). Median of repeated runs.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <vector>

#include "vbif/continuation/fold_curve.h"
#include "vbif/vehicle/branches.h"

namespace {
double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}
}  // namespace

int main() {
  using namespace vbif;
  using namespace vbif::vehicle;
  const SingleTrack5 car;
  const VectorField vf = MakeVectorField(car);
  const double deg = M_PI / 180.0;
  const BranchStudyResult study = ContinueSteadyStates5(car, 10 * deg, DefaultStudy5());
  std::vector<const SpecialPoint*> lps;
  for (const auto& run : study.seeded.runs)
    for (const auto& sp : run.result.branch.special_points)
      if (sp.type == PointType::kFold && sp.status == SpecialPointStatus::kConverged)
        lps.push_back(&sp);
  FoldCurveOptions o;
  o.pb_min = 3 * deg;
  o.pb_max = 20 * deg;
  o.ds = 1.0;
  o.ds_min = 1e-6;
  o.ds_max = 2.0;
  o.max_steps = 4000;
  std::vector<double> ms;
  size_t points = 0, specials = 0;
  for (int rep = 0; rep < 7; ++rep) {
    points = specials = 0;
    const auto t0 = std::chrono::steady_clock::now();
    for (const SpecialPoint* lp : lps)
      for (int dir : {-1, 1}) {
        o.direction = dir;
        const FoldCurveResult r =
            ContinueFoldCurve(vf, lp->point.x, lp->point.params, SingleTrack5::kMd, SingleTrack5::kGamma, o);
        points += r.points.size();
        specials += r.special_points.size();
      }
    ms.push_back(1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  std::printf("fold curves gamma 3..20 deg from %zu LPs at 10 deg: %zu points, %zu special points, "
              "median %.1f ms\n",
              lps.size(), points, specials, Median(ms));
  return 0;
}
