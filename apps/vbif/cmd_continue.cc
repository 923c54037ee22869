// vbif continue: branches of steady states while one input varies, seeded by
// MDBM across the range, with their special points; exported to a run folder.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>

#include "cli.h"
#include "model_options.h"
#include "vbif/vehicle/branches.h"

namespace po = boost::program_options;

namespace vbif::cli {
namespace {

const char* kUsage =
    "usage: vbif continue --model 5dof --gamma-deg G --vary Md --from A --to B --out DIR\n"
    "       vbif continue --model 2.5dof --gamma-deg G --vary v --from A --to B --out DIR\n"
    "\n"
    "Seeds with MDBM at --seeds values of the varied input across [A, B] (both ends\n"
    "included), continues every steady state found in both directions by\n"
    "pseudo-arclength continuation (skipping seeds on a branch already computed),\n"
    "and locates folds (LP), branch points (BP), Hopf points (HB, with frequency and\n"
    "first Lyapunov coefficient l1: l1 < 0 supercritical) and nonsmooth events (NSM:\n"
    "a tire entering or leaving total sliding, a wheel speed changing sign).\n"
    "Writes DIR/branch-<k>.csv (k = 1, 2, ...), DIR/special_points.json and\n"
    "DIR/run.json (README: output schema). Units: Md in N m, v in m/s.\n"
    "A branch that escapes to infinity at a finite input (the drifting branches: v\n"
    "and sigma grow without bound as omega -> 0) stops when its states exceed 2000\n"
    "(inf-norm) and ends with a SING point at the extrapolated asymptote.";

nlohmann::json StatusJson(const EquilibriumResult& r) {
  return {{"forward", {{"status", ToString(r.status)}, {"message", r.message}}},
          {"backward",
           {{"status", ToString(r.backward_status)}, {"message", r.backward_message}}},
          {"points", r.branch.points.size()},
          {"special_points", r.branch.special_points.size()},
          {"unexplained_stability_changes", r.diagnostics.unexplained.size()},
          {"wall_time_s", r.diagnostics.wall_time}};
}

}  // namespace

int RunContinue(const std::vector<std::string>& args, std::ostream& os) {
  po::options_description opts("options");
  std::string model, gamma_deg, vary, from, to, out;
  int seeds = 5, max_steps = 2000;
  std::string ds, ds_min, ds_max;
  opts.add_options()
      ("model", po::value(&model)->default_value("5dof"), "5dof or 2.5dof")
      ("gamma-deg", po::value(&gamma_deg)->required(), "steering angle gamma [deg]")
      ("vary", po::value(&vary)->required(), "the varied input: Md (5dof) or v (2.5dof)")
      ("from", po::value(&from)->required(), "start of the range (N m or m/s)")
      ("to", po::value(&to)->required(), "end of the range")
      ("out", po::value(&out)->required(), "run folder (created if missing)")
      ("seeds", po::value(&seeds)->default_value(5), "MDBM seed values across the range (>= 2)")
      ("ds", po::value(&ds), "initial step (default 1 for Md, 0.1 for v)")
      ("ds-min", po::value(&ds_min), "smallest step (default 1e-8)")
      ("ds-max", po::value(&ds_max), "largest step (default 20 for Md, 1 for v)")
      ("max-steps", po::value(&max_steps)->default_value(2000), "steps per direction");
  AddModelOptions(&opts);
  po::variables_map vm;
  if (!ParseOptions(args, opts, kUsage, &vm)) return 0;
  const vehicle::VehicleParams vp = ModelParamsFromOptions(vm);
  const double gamma = ParseFinite(gamma_deg, "--gamma-deg") * M_PI / 180.0;
  const bool five = model == "5dof";
  vehicle::BranchStudyOptions so = five ? vehicle::DefaultStudy5() : vehicle::DefaultStudy25();
  so.from = ParseFinite(from, "--from");
  so.to = ParseFinite(to, "--to");
  if (!(so.from < so.to)) throw UsageError("--from " + from + " must be below --to " + to);
  if (seeds < 2 || seeds > 1000) throw UsageError("--seeds: must be in 2..1000");
  if (max_steps < 1) throw UsageError("--max-steps: must be positive");
  so.seeds = seeds;
  if (!five && model != "2.5dof")
    throw UsageError("--model: '" + model + "' is not one of 5dof, 2.5dof");
  if (five && vary != "Md") throw UsageError("--vary: the 5dof model varies Md (got '" + vary + "')");
  if (!five && vary != "v") throw UsageError("--vary: the 2.5dof model varies v (got '" + vary + "')");
  if (!five && !(so.from > 0.0)) throw UsageError("--from: v must be positive, got " + from);
  EquilibriumOptions& eo = so.continuation;
  if (vm.count("ds")) eo.ds = ParseFinite(ds, "--ds");
  if (vm.count("ds-min")) eo.ds_min = ParseFinite(ds_min, "--ds-min");
  if (vm.count("ds-max")) eo.ds_max = ParseFinite(ds_max, "--ds-max");
  eo.max_steps = max_steps;
  eo.param_index = 1;
  eo.p_min = so.from;
  eo.p_max = so.to;
  std::string why;
  if (!eo.IsValid(&why)) throw UsageError(why);

  MakeOutputFolder(out);

  const auto t0 = std::chrono::steady_clock::now();
  vehicle::BranchStudyResult res;
  DerivedColumns derived;
  std::unique_ptr<vehicle::SingleTrack5> car5;
  std::unique_ptr<vehicle::SingleTrack25> car25;
  if (five) {
    car5 = std::make_unique<vehicle::SingleTrack5>(vp);
    res = vehicle::ContinueSteadyStates5(*car5, gamma, so);
    derived = vehicle::DerivedColumns5(*car5);
  } else {
    car25 = std::make_unique<vehicle::SingleTrack25>(vp);
    res = vehicle::ContinueSteadyStates25(*car25, gamma, so);
    derived = vehicle::DerivedColumns25(*car25);
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  std::vector<const Branch*> branches;
  nlohmann::json runs = nlohmann::json::array();
  for (size_t k = 0; k < res.seeded.runs.size(); ++k) {
    const EquilibriumResult& r = res.seeded.runs[k].result;
    branches.push_back(&r.branch);
    WriteFileAtomic(out + "/branch-" + std::to_string(k + 1) + ".csv", BranchCsv(r.branch, derived));
    nlohmann::json j = StatusJson(r);
    j["branch"] = k + 1;
    j["seed"] = res.seeded.runs[k].seed_index;
    runs.push_back(j);
  }
  WriteFileAtomic(out + "/special_points.json", SpecialPointsJson(branches, 1));
  nlohmann::json run;
  run["vbif_version"] = "0.1.0";
  run["command"] = "continue";
  run["model"] = model;
  run["inputs"] = {{"gamma_rad", gamma}, {"vary", vary}, {"from", so.from}, {"to", so.to}};
  run["options"] = {{"seeds", seeds},       {"ds", eo.ds},         {"ds_min", eo.ds_min},
                    {"ds_max", eo.ds_max},  {"max_steps", eo.max_steps},
                    {"tol_stability", eo.tol_stability}, {"mdbm_depth", so.steady.depth}};
  nlohmann::json params = nlohmann::json::object();
  for (const auto& [name, value] : vehicle::ListParams(vp)) params[name] = value;
  run["parameters"] = params;
  run["seed_states"] = res.seed_states;
  run["skipped_seeds"] = res.seeded.skipped_seeds;
  run["failed_seeds"] = res.seeded.failed_seeds;
  run["messages"] = res.seeded.messages;
  run["branches"] = runs;
  run["wall_time_s"] = seconds;
  // The two phases: MDBM seed searches, continuation of every branch.
  run["phases"] = {{"seeding", {{"wall_time_s", res.seeding_seconds}}},
                   {"continuation", {{"wall_time_s", res.seeded.wall_time}}}};
  WriteFileAtomic(out + "/run.json", run.dump(2) + "\n");

  Print(os, "%zu branch(es) from %d MDBM seed state(s) (%d on known branches), %.1f ms -> %s/\n",
              res.seeded.runs.size(), res.seed_states, res.seeded.skipped_seeds, 1e3 * seconds,
              out.c_str());
  for (size_t k = 0; k < res.seeded.runs.size(); ++k) {
    const EquilibriumResult& r = res.seeded.runs[k].result;
    Print(os, "branch %zu: %zu points; ends: %s / %s\n", k + 1, r.branch.points.size(),
                ToString(r.backward_status), ToString(r.status));
    for (const SpecialPoint& sp : r.branch.special_points) {
      if (sp.type == PointType::kEndPoint) continue;
      Print(os, "  %-4s %s = %.6f", ToString(sp.type), vary.c_str(), sp.point.param);
      if (sp.type == PointType::kNonsmooth) Print(os, "  (%s)", sp.test_name.c_str());
      for (const auto& [key, value] : sp.values) Print(os, "  %s = %.6g", key.c_str(), value);
      if (sp.status == SpecialPointStatus::kGuess) Print(os, "  [guess: %s]", sp.message.c_str());
      Print(os, "\n");
    }
  }
  return 0;
}

}  // namespace vbif::cli
