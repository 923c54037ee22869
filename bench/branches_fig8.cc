// Benchmark: branches of 5-DoF steady states in Md from 1 to 900 N m (Fig 8):
// one gamma = 10 deg study (MDBM seeding + continuation + special points) and
// the continuation of the gamma = 10 deg cornering/donut branch alone, then all
// six steering angles of Fig 8 (+-5, +-10, +-15 deg). Median of repeated runs.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <vector>

#include "vbif/continuation/hopf.h"
#include "vbif/continuation/hopf_curve.h"
#include "vbif/continuation/seeding.h"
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
  const double deg = M_PI / 180.0;
  // The cornering/donut branch alone, from the state A at 54.1 N m.
  {
    const VectorField field = MakeVectorField(car);
    const SteadyResult a = FindSteadyStates5(car, 10 * deg, 54.1);
    EquilibriumOptions o;
    o.param_index = 1;
    o.ds = 1.0;
    o.ds_max = 20.0;
    o.p_min = 1.0;
    o.p_max = 900.0;
    ContinuationHooks hooks;
    hooks.test_functions.push_back(HopfTestFunction());
    for (TestFunction& t : SwitchingTestFunctions(field)) hooks.test_functions.push_back(t);
    std::vector<double> ms;
    EquilibriumResult r;
    for (int rep = 0; rep < 7; ++rep) {
      r = ContinueEquilibriaBothWays(field, a.states[0].x, Eigen::Vector2d(10 * deg, 54.1), o, hooks);
      ms.push_back(1e3 * r.diagnostics.wall_time);
    }
    std::printf("branch gamma=10 deg, Md 1..900 N m: %zu points, %zu special points, median %.1f ms\n",
                r.branch.points.size(), r.branch.special_points.size(), Median(ms));
  }
  // Whole studies (MDBM seeds at 5 torques + continuation of every branch),
  // with the two phases timed apart: the MDBM seed searches, and the
  // continuation of all branches from the seeds with every special point.
  std::vector<double> all, seeding, continuation;
  for (int rep = 0; rep < 5; ++rep) {
    const auto t0 = std::chrono::steady_clock::now();
    size_t branches = 0, specials = 0, points = 0;
    double seed_s = 0.0, cont_s = 0.0;
    for (double g : {5.0, 10.0, 15.0, -5.0, -10.0, -15.0}) {
      const BranchStudyResult r = ContinueSteadyStates5(car, g * deg, DefaultStudy5());
      branches += r.seeded.runs.size();
      for (const auto& run : r.seeded.runs) {
        specials += run.result.branch.special_points.size();
        points += run.result.branch.points.size();
      }
      seed_s += r.seeding_seconds;
      cont_s += r.seeded.wall_time;
    }
    all.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    seeding.push_back(1e3 * seed_s);
    continuation.push_back(1e3 * cont_s);
    if (rep == 0)
      std::printf("Fig 8 (6 steering angles): %zu branches, %zu points, %zu special points\n",
                  branches, points, specials);
  }
  std::printf("Fig 8 studies: median %.1f ms in all = MDBM seeding %.1f ms (30 searches) + "
              "continuation of all branches %.1f ms\n",
              Median(all), Median(seeding), Median(continuation));
  // The Hopf curve for gamma in [3, 20] deg from the gamma = 10 deg Hopf point
  // (both directions, l1 at every point, GH located).
  {
    const VectorField field = MakeVectorField(car);
    const BranchStudyResult r = ContinueSteadyStates5(car, 10 * deg, DefaultStudy5());
    const SpecialPoint* hb = nullptr;
    for (const auto& run : r.seeded.runs)
      for (const auto& sp : run.result.branch.special_points)
        if (sp.type == PointType::kHopf && !hb) hb = &sp;
    if (!hb) return 1;
    const HopfResult start = LocateHopf(field, hb->point.x, hb->point.params, 1);
    HopfCurveOptions o;
    o.pb_min = 3 * deg;
    o.pb_max = 20 * deg;
    o.ds = 1.0;
    o.ds_max = 10.0;
    o.max_steps = 2000;
    std::vector<double> ms;
    size_t points = 0, gh = 0;
    for (int rep = 0; rep < 7; ++rep) {
      const auto t0 = std::chrono::steady_clock::now();
      points = gh = 0;
      for (int dir : {-1, 1}) {
        o.direction = dir;
        const HopfCurveResult c = ContinueHopfCurve(field, start, 1, 0, o);
        points += c.points.size();
        for (const auto& sp : c.special_points) gh += sp.type == HopfCurveSpecialType::kGeneralizedHopf;
      }
      ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    }
    std::printf("Hopf curve gamma 3..20 deg: %zu points, %zu GH, median %.1f ms\n", points, gh, Median(ms));
  }
  return 0;
}
