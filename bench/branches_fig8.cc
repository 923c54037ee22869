// Benchmark: branches of 5-DoF steady states in Md from 1 to 900 N m (Fig 8):
// the continuation of the gamma = 10 deg cornering/donut branch alone, then
// all of Fig 8's data (+-5, +-10, +-15 deg: MDBM seeding at 5 torques each,
// continuation of every branch found with all special points) two ways: the
// six studies one by one, and as Fig 8's driver runs them (one thread pool,
// the -gamma studies mirrored from the +gamma ones). Seeding, continuation,
// total and process CPU time (median and minimum of repeated runs), MDBM
// searches and residual evaluations. Then the Hopf curve for gamma in
// [3, 20] deg. --dump FILE / --dump-direct FILE: every special point of the
// six studies (driver / one by one) with 17 digits, for before/after diffs.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <string>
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

double CpuSeconds() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

const std::vector<double> kFig8GammasDeg = {5.0, 10.0, 15.0, -5.0, -10.0, -15.0};

// Fig 8's six studies: one by one (ContinueSteadyStates5 per gamma, each
// with its own MDBM searches), or as Fig 8's driver runs them (the vector
// overload: one thread pool for all searches and continuations, and the
// -gamma studies mirrored from the +gamma ones).
vbif::vehicle::BranchStudies Fig8Studies(bool driver) {
  using namespace vbif::vehicle;
  const SingleTrack5 car;
  std::vector<double> gammas;
  for (double g : kFig8GammasDeg) gammas.push_back(g * M_PI / 180.0);
  BranchStudyOptions o = DefaultStudy5();
  if (driver) {
    o.use_mirror_symmetry = true;
    return ContinueSteadyStates5(car, gammas, o);
  }
  BranchStudies out;
  for (double g : gammas) {
    out.studies.push_back(ContinueSteadyStates5(car, g, o));
    out.seeding_seconds += out.studies.back().seeding_seconds;
    out.continuation_seconds += out.studies.back().seeded.wall_time;
    out.searches += out.studies.back().seed_searches;
    out.evaluations += out.studies.back().seed_evaluations;
  }
  return out;
}

// Every special point of the six studies with 17 digits, one line each, for
// before/after comparisons: gamma [deg], branch, type, test, Md, x.
void DumpSpecialPoints(const char* path, bool driver) {
  using namespace vbif;
  std::FILE* out = std::fopen(path, "w");
  if (!out) return;
  const vehicle::BranchStudies all = Fig8Studies(driver);
  for (size_t k = 0; k < all.studies.size(); ++k) {
    const double g = kFig8GammasDeg[k];
    const auto& r = all.studies[k];
    for (size_t b = 0; b < r.seeded.runs.size(); ++b) {
      const auto& br = r.seeded.runs[b].result.branch;
      std::fprintf(out, "gamma %g branch %zu seed %d points %zu\n", g, b,
                   r.seeded.runs[b].seed_index, br.points.size());
      for (const auto& sp : br.special_points) {
        std::fprintf(out, "%g %zu %s %s %.17g", g, b, ToString(sp.type), sp.test_name.c_str(),
                     sp.point.param);
        for (int i = 0; i < sp.point.x.size(); ++i) std::fprintf(out, " %.17g", sp.point.x[i]);
        std::fprintf(out, "\n");
      }
    }
  }
  std::fclose(out);
}
}  // namespace

int main(int argc, char** argv) {
  using namespace vbif;
  using namespace vbif::vehicle;
  // --dump FILE: the special points of Fig 8's driver; --dump-direct FILE:
  // of the six studies computed one by one.
  if (argc == 3 && (std::string(argv[1]) == "--dump" || std::string(argv[1]) == "--dump-direct")) {
    DumpSpecialPoints(argv[2], std::string(argv[1]) == "--dump");
    return 0;
  }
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
  // All of Fig 8's data, the six studies one by one and as Fig 8's driver
  // runs them. Wall times (median and minimum of the repetitions: the
  // machine may be shared) of the MDBM seeding and of the continuation of
  // all branches with every special point, and the process CPU time.
  for (bool driver : {false, true}) {
    std::vector<double> all, seeding, continuation, cpu;
    BranchStudies r;
    for (int rep = 0; rep < 5; ++rep) {
      const double c0 = CpuSeconds();
      const auto t0 = std::chrono::steady_clock::now();
      r = Fig8Studies(driver);
      all.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      cpu.push_back(1e3 * (CpuSeconds() - c0));
      seeding.push_back(1e3 * r.seeding_seconds);
      continuation.push_back(1e3 * r.continuation_seconds);
    }
    size_t branches = 0, specials = 0, points = 0;
    for (const auto& s : r.studies)
      for (const auto& run : s.seeded.runs) {
        ++branches;
        specials += run.result.branch.special_points.size();
        points += run.result.branch.points.size();
      }
    std::printf("Fig 8 %s: %zu branches, %zu points, %zu special points; %d MDBM searches, "
                "%ld evaluations\n",
                driver ? "driver (one pool, -gamma mirrored)" : "studies one by one", branches,
                points, specials, r.searches, r.evaluations);
    std::printf("  total median %.1f ms (min %.1f) = MDBM seeding %.1f ms (min %.1f) + "
                "continuation %.1f ms (min %.1f); CPU median %.1f ms (min %.1f)\n",
                Median(all), *std::min_element(all.begin(), all.end()), Median(seeding),
                *std::min_element(seeding.begin(), seeding.end()), Median(continuation),
                *std::min_element(continuation.begin(), continuation.end()), Median(cpu),
                *std::min_element(cpu.begin(), cpu.end()));
  }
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
