#include "vbif/vehicle/branches.h"

#include <algorithm>
#include <atomic>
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

// Runs task(i) for i in [0, count) on `threads` threads, each taking the next
// task when it is done with one (searches differ in cost); each task writes
// only its own result, so the results do not depend on the scheduling.
// Rethrows the first exception (in thread order).
template <class Task>
void RunPool(size_t count, int threads_option, const Task& task) {
  if (count == 0) return;
  const int hw = static_cast<int>(std::thread::hardware_concurrency());
  const int threads = std::clamp(threads_option > 0 ? threads_option : std::max(hw, 1), 1,
                                 static_cast<int>(count));
  std::vector<std::exception_ptr> errors(threads);
  std::atomic<size_t> next{0};
  auto work = [&](int t) {
    try {
      for (size_t i = next++; i < count; i = next++) task(i);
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

// The seeds of one study from the searches at the seed values (in seed-value
// order, so the result does not depend on the threads).
void CollectSeeds(const std::vector<SteadyResult>& found, const std::vector<double>& values,
                  double gamma, std::vector<Seed>* seeds, BranchStudyResult* out) {
  out->seed_searches = static_cast<int>(values.size());
  for (size_t i = 0; i < values.size(); ++i) {
    out->seed_evaluations += found[i].evaluations;
    for (const SteadyState& s : found[i].states) {
      Seed seed;
      seed.x = s.x;
      seed.params = Eigen::Vector2d(gamma, values[i]);
      seeds->push_back(seed);
      ++out->seed_states;
    }
  }
}

// Continues every seed of a study both ways with all special points.
template <class Car>
void ContinueStudy(const Car& car, int param_index, const BranchStudyOptions& opts,
                   const std::vector<Seed>& seeds, BranchStudyResult* out) {
  const VectorField field = MakeVectorField(car);
  EquilibriumOptions eo = opts.continuation;
  eo.param_index = param_index;
  eo.p_min = opts.from;
  eo.p_max = opts.to;
  if (!std::isfinite(eo.escape_limit)) eo.escape_limit = opts.escape_limit;
  ContinuationHooks hooks;
  hooks.test_functions.push_back(HopfTestFunction());
  for (TestFunction& t : SwitchingTestFunctions(field)) hooks.test_functions.push_back(t);
  out->seeded = ContinueFromSeeds(field, seeds, eo, hooks);
}

template <class Car, class Find>
BranchStudyResult Study(const Car& car, double gamma, int param_index,
                        const BranchStudyOptions& opts, Find find) {
  BranchStudyResult out;
  const auto t0 = std::chrono::steady_clock::now();
  const std::vector<double> values = SeedValues(opts);
  std::vector<SteadyResult> found(values.size());
  RunPool(values.size(), opts.threads, [&](size_t i) { found[i] = find(values[i]); });
  std::vector<Seed> seeds;
  CollectSeeds(found, values, gamma, &seeds, &out);
  out.seeding_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ContinueStudy(car, param_index, opts, seeds, &out);
  return out;
}

}  // namespace

BranchStudyOptions DefaultStudy5() {
  BranchStudyOptions o;
  o.from = 1.0;
  o.to = 900.0;
  // MDBM seeding: an initial grid half as fine as FindSteadyStates5's default
  // ({16, 16, 16, 10}, depth 3) and one more halving, so the finest cells are
  // about as fine (7 * 16 = 112 intervals in v, sigma, omega and 4 * 16 = 64
  // in Sx_r against 120 and 72) at half the residual evaluations: the coarse
  // levels only keep the cells where every component changes sign.
  o.steady.grid_points = {8, 8, 8, 5};
  o.steady.depth = 4;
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

BranchStudies ContinueSteadyStates5(const SingleTrack5& car, const std::vector<double>& gammas,
                                    const BranchStudyOptions& opts) {
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  const bool mirror = opts.use_mirror_symmetry && car.gamma_ddot() == 0.0;
  BranchStudies out;
  out.studies.resize(gammas.size());
  // mirror_of[i]: the earlier study whose mirror study i is, or -1 (computed).
  std::vector<int> mirror_of(gammas.size(), -1), computed;
  for (size_t i = 0; i < gammas.size(); ++i) {
    if (!std::isfinite(gammas[i]))
      throw std::invalid_argument("branch study: gamma must be finite");
    for (size_t j = 0; j < i && mirror && mirror_of[i] < 0; ++j)
      if (mirror_of[j] < 0 && gammas[j] == -gammas[i] && gammas[i] != 0.0)
        mirror_of[i] = static_cast<int>(j);
    if (mirror_of[i] < 0) computed.push_back(static_cast<int>(i));
  }
  // All MDBM searches of the computed studies in one pool.
  const std::vector<double> values = SeedValues(opts);
  const size_t nv = values.size();
  std::vector<SteadyResult> found(computed.size() * nv);
  RunPool(found.size(), opts.threads, [&](size_t t) {
    found[t] = FindSteadyStates5(car, gammas[computed[t / nv]], values[t % nv], opts.steady);
  });
  std::vector<std::vector<Seed>> seeds(computed.size());
  for (size_t c = 0; c < computed.size(); ++c) {
    BranchStudyResult& r = out.studies[computed[c]];
    const std::vector<SteadyResult> mine(found.begin() + c * nv, found.begin() + (c + 1) * nv);
    CollectSeeds(mine, values, gammas[computed[c]], &seeds[c], &r);
    for (const SteadyResult& f : mine) r.seeding_seconds += f.seconds;
    out.searches += r.seed_searches;
    out.evaluations += r.seed_evaluations;
  }
  const auto t1 = Clock::now();
  out.seeding_seconds = std::chrono::duration<double>(t1 - t0).count();
  // The continuations of the computed studies (independent) in one pool, then
  // the mirrored ones.
  RunPool(computed.size(), opts.threads, [&](size_t c) {
    ContinueStudy(car, SingleTrack5::kMd, opts, seeds[c], &out.studies[computed[c]]);
  });
  for (size_t i = 0; i < gammas.size(); ++i)
    if (mirror_of[i] >= 0) out.studies[i] = MirrorStudy5(out.studies[mirror_of[i]]);
  out.continuation_seconds = std::chrono::duration<double>(Clock::now() - t1).count();
  return out;
}

Eigen::VectorXd MirrorState5(const Eigen::VectorXd& x) {
  Eigen::VectorXd y = x;
  y[SingleTrack5::kSigma] = -y[SingleTrack5::kSigma];
  y[SingleTrack5::kOmega] = -y[SingleTrack5::kOmega];
  return y;
}

namespace {

// Rows sigma and omega of a state-sized head (tangent, null vectors).
template <class Derived>
void MirrorRows(Eigen::MatrixBase<Derived>&& m) {
  m.row(SingleTrack5::kSigma) *= -1.0;
  m.row(SingleTrack5::kOmega) *= -1.0;
}

void MirrorPoint(int param_index, BranchPoint* pt) {
  pt->x = MirrorState5(pt->x);
  pt->params[SingleTrack5::kGamma] = -pt->params[SingleTrack5::kGamma];
  if (pt->tangent.size() >= SingleTrack5::kDim) MirrorRows(pt->tangent.head(SingleTrack5::kDim));
  if (param_index == SingleTrack5::kGamma) {
    pt->param = -pt->param;
    if (pt->tangent.size() > SingleTrack5::kDim) pt->tangent[SingleTrack5::kDim] *= -1.0;
  }
}

}  // namespace

BranchStudyResult MirrorStudy5(const BranchStudyResult& study) {
  const auto t0 = std::chrono::steady_clock::now();
  BranchStudyResult out = study;
  out.seeding_seconds = 0.0;
  out.seed_searches = 0;
  out.seed_evaluations = 0;
  out.mirrored = true;
  for (SeededRun& run : out.seeded.runs) {
    Branch& b = run.result.branch;
    for (BranchPoint& pt : b.points) MirrorPoint(b.param_index, &pt);
    for (SpecialPoint& sp : b.special_points) {
      MirrorPoint(b.param_index, &sp.point);
      if (sp.null_vectors.rows() >= SingleTrack5::kDim)
        MirrorRows(sp.null_vectors.topRows(SingleTrack5::kDim));
      if (b.param_index == SingleTrack5::kGamma) {
        std::swap(sp.param_lo, sp.param_hi);
        sp.param_lo = -sp.param_lo;
        sp.param_hi = -sp.param_hi;
      }
    }
  }
  out.seeded.wall_time =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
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
