#include "vbif/vehicle/branches.h"

#include <algorithm>
#include <chrono>
#include <exception>
#include <cmath>
#include <stdexcept>
#include <thread>

#include "vbif/continuation/hopf.h"

namespace vbif::vehicle {
namespace {

std::vector<double> SeedValues(const BranchStudyOptions& o) {
  if (!(o.from < o.to)) throw std::invalid_argument("branch study: --from must be below --to");
  if (o.seeds < 2) throw std::invalid_argument("branch study: seeds must be at least 2");
  std::vector<double> v;
  for (int i = 0; i < o.seeds; ++i) v.push_back(o.from + (o.to - o.from) * i / (o.seeds - 1));
  return v;
}

template <class Car, class Find>
BranchStudyResult Study(const Car& car, double gamma, int param_index,
                        const BranchStudyOptions& opts, Find find) {
  const VectorField field = MakeVectorField(car);
  std::vector<Seed> seeds;
  BranchStudyResult out;
  const auto t0 = std::chrono::steady_clock::now();
  const std::vector<double> values = SeedValues(opts);
  std::vector<SteadyResult> found(values.size());
  {
    // Seed value i goes to thread i mod threads; each writes only found[i].
    const int hw = static_cast<int>(std::thread::hardware_concurrency());
    const int threads = std::clamp(opts.threads > 0 ? opts.threads : std::max(hw, 1), 1,
                                   static_cast<int>(values.size()));
    std::vector<std::exception_ptr> errors(threads);
    auto work = [&](int t) {
      try {
        for (size_t i = t; i < values.size(); i += threads) found[i] = find(values[i]);
      } catch (...) {
        errors[t] = std::current_exception();
      }
    };
    std::vector<std::thread> pool;
    for (int t = 1; t < threads; ++t) pool.emplace_back(work, t);
    work(0);
    for (std::thread& th : pool) th.join();
    for (const std::exception_ptr& e : errors)
      if (e) std::rethrow_exception(e);
  }
  for (size_t i = 0; i < values.size(); ++i) {
    for (const SteadyState& s : found[i].states) {
      Seed seed;
      seed.x = s.x;
      seed.params = Eigen::Vector2d(gamma, values[i]);
      seeds.push_back(seed);
      ++out.seed_states;
    }
  }
  out.seeding_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EquilibriumOptions eo = opts.continuation;
  eo.param_index = param_index;
  eo.p_min = opts.from;
  eo.p_max = opts.to;
  if (!std::isfinite(eo.escape_limit)) eo.escape_limit = opts.escape_limit;
  ContinuationHooks hooks;
  hooks.test_functions.push_back(HopfTestFunction());
  for (TestFunction& t : SwitchingTestFunctions(field)) hooks.test_functions.push_back(t);
  out.seeded = ContinueFromSeeds(field, seeds, eo, hooks);
  return out;
}

}  // namespace

BranchStudyOptions DefaultStudy5() {
  BranchStudyOptions o;
  o.from = 1.0;
  o.to = 900.0;
  o.continuation.ds = 1.0;
  o.continuation.ds_min = 1e-8;
  o.continuation.ds_max = 20.0;
  o.continuation.max_steps = 2000;
  return o;
}

BranchStudyOptions DefaultStudy25() {
  BranchStudyOptions o;
  o.from = 0.5;
  o.to = 30.0;
  o.continuation.ds = 0.1;
  o.continuation.ds_min = 1e-8;
  o.continuation.ds_max = 1.0;
  o.continuation.max_steps = 2000;
  return o;
}

BranchStudyResult ContinueSteadyStates5(const SingleTrack5& car, double gamma,
                                        const BranchStudyOptions& opts) {
  return Study(car, gamma, SingleTrack5::kMd, opts,
               [&](double md) { return FindSteadyStates5(car, gamma, md, opts.steady); });
}

BranchStudyResult ContinueSteadyStates25(const SingleTrack25& car, double gamma,
                                         const BranchStudyOptions& opts) {
  if (!(opts.from > 0.0)) throw std::invalid_argument("branch study: v must stay positive");
  return Study(car, gamma, SingleTrack25::kV, opts,
               [&](double v) { return FindSteadyStates25(car, gamma, v, opts.steady); });
}

DerivedColumns DerivedColumns5(const SingleTrack5& car) {
  DerivedColumns d;
  d.names = {{"Sx_r", "-", ""}, {"Sy_r", "-", ""}, {"Sx_f", "-", ""}, {"Sy_f", "-", ""},
             {"saturated_rear", "-", ""}, {"saturated_front", "-", ""}};
  d.compute = [&car](const BranchPoint& pt) {
    const SteadyState s = DescribeTires5(car, pt.x, pt.params[0], pt.params[1]);
    return std::vector<double>{s.Sx_r, s.Sy_r, s.Sx_f, s.Sy_f, double(s.saturated_rear),
                               double(s.saturated_front)};
  };
  return d;
}

DerivedColumns DerivedColumns25(const SingleTrack25& car) {
  DerivedColumns d;
  d.names = {{"alpha_r", "rad", ""}, {"alpha_f", "rad", ""}, {"saturated_rear", "-", ""},
             {"saturated_front", "-", ""}};
  d.compute = [&car](const BranchPoint& pt) {
    const SteadyState s = DescribeTires25(car, pt.x, pt.params[0], pt.params[1]);
    return std::vector<double>{std::atan(s.Sy_r), std::atan(s.Sy_f), double(s.saturated_rear),
                               double(s.saturated_front)};
  };
  return d;
}

}  // namespace vbif::vehicle
