// vbif orbits: the periodic orbits born at the Hopf points of the 5-DoF car's
// steady-state branches within a range of Md, continued in Md with their
// Floquet multipliers and special points; exported to a run folder.
#include <chrono>
#include <cmath>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cli.h"
#include "model_options.h"
#include "vbif/continuation/periodic_export.h"
#include "vbif/vehicle/orbits.h"

namespace po = boost::program_options;

namespace vbif::cli {
namespace {

const char* kUsage =
    "usage: vbif orbits --model 5dof --gamma-deg G --vary Md --from A --to B --out DIR\n"
    "\n"
    "Finds the Hopf points of the steady-state branches with Md in [A, B] (MDBM\n"
    "seeds and continuation, as vbif continue), and continues the periodic orbits\n"
    "born at each in Md within [A, --continue-to] (default B) by orthogonal\n"
    "collocation (--ntst intervals, --ncol points, mesh adapted every\n"
    "--adapt-every steps), with Floquet multipliers, period doubling (PD), folds of\n"
    "cycles (LPC), Neimark-Sacker (NS) and nonsmooth grazing events (NSM: the max or\n"
    "min over the orbit of a tire's adhesion function or of a wheel speed crossing\n"
    "zero). Labelled orbits (every special point, and the orbits at the --label\n"
    "values) are re-solved on a finer mesh and checked against CVODE's monodromy.\n"
    "With --switch-pd the period-doubled orbits born at the period doublings are\n"
    "continued too, each a branch of its own, up to where they rejoin their parent.\n"
    "Writes DIR/orbits-<k>.csv (k = 1, 2, ...: one per Hopf point, then one per\n"
    "period-doubled branch),\n"
    "DIR/special_points.json, DIR/profile-<k>-<label>.csv (t, states, switching\n"
    "functions, slips of each labelled orbit) and DIR/run.json (README: output\n"
    "schema). Units: Md in N m, t in s.";

std::string Slug(const std::string& s) {
  std::string o;
  for (char c : s) o += (std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-') ? c : '_';
  return o;
}

nlohmann::json Jnum(double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(nullptr); }

// Where a period-doubled branch came back to its parent (status rejoined):
// at the parent's period doubling that matches its end (located), or, where
// none does, at its end point's Md and half its period (at 15 deg one of the
// parent's unexplained candidates, on its steep segment).
struct Rejoin {
  bool rejoined = false, located = false;
  double md = 0.0, period = 0.0;
};

Rejoin RejoinOf(const vehicle::OrbitStudyResult& res, const vehicle::OrbitBranchRun& b) {
  Rejoin r;
  if (b.parent < 0 || b.result.status != ContinuationStatus::kRejoined || b.result.branch.points.empty())
    return r;
  r.rejoined = true;
  if (b.rejoins_special_point >= 0) {
    const OrbitPoint& at = res.branches[b.parent].result.branch.special_points[b.rejoins_special_point].point;
    r.located = true;
    r.md = at.param;
    r.period = at.period;
  } else {
    const OrbitPoint& last = b.result.branch.points.back();
    r.md = last.param;
    r.period = 0.5 * last.period;
  }
  return r;
}

nlohmann::json Mults(const Eigen::VectorXcd& mu) {
  nlohmann::json a = nlohmann::json::array();
  for (Eigen::Index i = 0; i < mu.size(); ++i) a.push_back({Jnum(mu[i].real()), Jnum(mu[i].imag())});
  return a;
}

// A branch's EstimatedStabilityChanges: the point after each change.
nlohmann::json EstimatedChangesJson(const PeriodicBranch& branch,
                                    const std::vector<EstimatedStabilityChange>& changes) {
  nlohmann::json a = nlohmann::json::array();
  for (const EstimatedStabilityChange& c : changes) {
    const OrbitPoint& at = branch.points[static_cast<size_t>(c.at)];
    a.push_back({{"Md", Jnum(at.param)},
                 {"period", Jnum(at.period)},
                 {"step", at.step},
                 {"n_unstable_before", c.n_unstable_before},
                 {"n_unstable_after", c.n_unstable_after},
                 {"through", c.through}});
  }
  return a;
}

}  // namespace

int RunOrbits(const std::vector<std::string>& args, std::ostream& os) {
  po::options_description opts("options");
  std::string model, gamma_deg, vary, from, to, out, continue_to, labels, ds, ds_max, collocation;
  int ntst = 80, ncol = 4, max_steps = 3000, adapt_every = 3, seeds = 5, refine = 3, threads = 1;
  bool no_check = false;
  bool switch_pd = false;
  int pd_levels = 1;
  opts.add_options()
      ("model", po::value(&model)->default_value("5dof"), "5dof (the orbits need the 5-DoF model)")
      ("gamma-deg", po::value(&gamma_deg)->required(), "steering angle gamma [deg]")
      ("vary", po::value(&vary)->required(), "the varied input: Md")
      ("from", po::value(&from)->required(), "start of the range [N m]")
      ("to", po::value(&to)->required(), "end of the Hopf search range [N m]")
      ("continue-to", po::value(&continue_to), "continue the orbits up to this Md (>= --to; default --to)")
      ("out", po::value(&out)->required(), "run folder (created if missing)")
      ("ntst", po::value(&ntst)->default_value(80), "collocation intervals (>= 10)")
      ("ncol", po::value(&ncol)->default_value(4), "collocation points per interval (1..7)")
      ("collocation", po::value(&collocation)->default_value("radau"),
       "collocation points: radau (Radau IIA, L-stable: the car's orbits are stiff where a tire "
       "sticks on a nearly stopped wheel) or gauss (Gauss-Legendre, AUTO's)")
      ("adapt-every", po::value(&adapt_every)->default_value(3), "mesh adaptation every so many steps (0: never)")
      ("ds", po::value(&ds), "initial step (default 0.05)")
      ("ds-max", po::value(&ds_max), "largest step (default 1)")
      ("max-steps", po::value(&max_steps)->default_value(3000), "steps per orbit branch")
      ("seeds", po::value(&seeds)->default_value(5), "MDBM seed values for the steady states (>= 2)")
      ("label", po::value(&labels), "comma-separated Md values whose orbits are labelled (e.g. 487.7,541.5)")
      ("refine", po::value(&refine)->default_value(3), "labelled orbits on refine x ntst intervals (1..20)")
      ("no-check", po::bool_switch(&no_check), "skip the CVODE monodromy check of the labelled orbits")
      ("switch-pd", po::bool_switch(&switch_pd),
       "also continue the period-doubled orbits born at each period doubling of the Hopf branches,"
       " each a branch of its own, up to where they come back to their parent")
      ("pd-levels", po::value(&pd_levels)->default_value(1),
       "with --switch-pd: how many times over (1..4; 2 also switches at the doubled orbits' own"
       " period doublings, level k on 2^k x ntst intervals)")
      ("threads", po::value(&threads)->default_value(1),
       "threads sharing the collocation intervals (1..64; the same results bit for bit; what "
       "they save: docs/benchmarks.md, Threads)");
  AddModelOptions(&opts);
  po::variables_map vm;
  if (!ParseOptions(args, opts, kUsage, &vm)) return 0;
  // Every input is validated before the run folder is created (vbif run
  // dry-runs each task with an impossible --out).
  const vehicle::VehicleParams vp = ModelParamsFromOptions(vm);
  if (model != "5dof") throw UsageError("--model: orbits need the 5dof model (got '" + model + "')");
  if (vary != "Md") throw UsageError("--vary: the 5dof model varies Md (got '" + vary + "')");
  const double gamma = ParseFinite(gamma_deg, "--gamma-deg") * M_PI / 180.0;
  vehicle::OrbitStudyOptions so;
  so.from = ParseFinite(from, "--from");
  so.to = ParseFinite(to, "--to");
  if (!(so.from < so.to)) throw UsageError("--from " + from + " must be below --to " + to);
  if (vm.count("continue-to")) {
    so.continue_to = ParseFinite(continue_to, "--continue-to");
    if (!(so.continue_to >= so.to)) throw UsageError("--continue-to: must be >= --to, got " + continue_to);
  }
  if (ntst < 10 || ntst > 2000) throw UsageError("--ntst: must be in 10..2000");
  if (ncol < 1 || ncol > 7) throw UsageError("--ncol: must be in 1..7");
  if (adapt_every < 0) throw UsageError("--adapt-every: must be >= 0");
  if (collocation != "radau" && collocation != "gauss")
    throw UsageError("--collocation: radau or gauss (got '" + collocation + "')");
  if (max_steps < 1) throw UsageError("--max-steps: must be positive");
  if (seeds < 2 || seeds > 1000) throw UsageError("--seeds: must be in 2..1000");
  if (refine < 1 || refine > 20) throw UsageError("--refine: must be in 1..20");
  if (threads < 1 || threads > 64) throw UsageError("--threads: must be in 1..64");
  so.steady.seeds = seeds;
  so.periodic.ntst = ntst;
  so.periodic.ncol = ncol;
  so.periodic.points = collocation == "gauss" ? CollocationPoints::kGauss : CollocationPoints::kRadau;
  so.periodic.adapt_every = adapt_every;
  so.periodic.max_steps = max_steps;
  so.periodic.threads = threads;
  if (vm.count("ds")) so.periodic.ds = ParseFinite(ds, "--ds");
  if (vm.count("ds-max")) so.periodic.ds_max = ParseFinite(ds_max, "--ds-max");
  so.refine_factor = refine;
  so.check_monodromy = !no_check;
  so.switch_period_doubling = switch_pd;
  if (pd_levels < 1 || pd_levels > 4) throw UsageError("--pd-levels: must be in 1..4");
  if (vm.count("pd-levels") && !vm["pd-levels"].defaulted() && !switch_pd)
    throw UsageError("--pd-levels: needs --switch-pd");
  so.period_doubling_levels = pd_levels;
  if (vm.count("label")) {
    std::stringstream ss(labels);
    std::string item;
    while (std::getline(ss, item, ','))
      if (!item.empty()) so.labels.push_back(ParseFinite(item, "--label"));
  }
  std::string why;
  if (!so.IsValid(&why)) throw UsageError(why);

  MakeOutputFolder(out);

  const auto t0 = std::chrono::steady_clock::now();
  const vehicle::SingleTrack5 car(vp);
  const vehicle::OrbitStudyResult res = vehicle::ContinueOrbits5(car, gamma, so);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const VectorField vf = MakeVectorField(car);
  const ProfileColumns columns = vehicle::OrbitProfileColumns5(car);

  std::vector<const PeriodicBranch*> branches;
  std::vector<std::vector<EstimatedStabilityChange>> changes_of;  // per branch
  nlohmann::json runs = nlohmann::json::array();
  for (size_t k = 0; k < res.branches.size(); ++k) {
    const vehicle::OrbitBranchRun& b = res.branches[k];
    branches.push_back(&b.result.branch);
    changes_of.push_back(EstimatedStabilityChanges(b.result.branch));
    WriteFileAtomic(out + "/orbits-" + std::to_string(k + 1) + ".csv", PeriodicBranchCsv(b.result.branch));
    const PeriodicDiagnostics& d = b.result.diagnostics;
    nlohmann::json entry = {{"branch", k + 1},
                    {"status", ToString(b.result.status)},
                    {"message", b.result.message},
                    {"points", b.result.branch.points.size()},
                    {"special_points", b.result.branch.special_points.size()},
                    {"steps", d.steps},
                    {"corrector_failures", d.corrector_failures},
                    {"mesh_adaptations", d.mesh_adaptations},
                    {"adaptations_skipped", d.adaptations_skipped},
                    {"product_floquet", d.product_floquet},
                    {"unexplained_retries", d.unexplained_retries},
                    {"unexplained", d.unexplained},
                    {"backtracks", d.backtracks},
                    {"estimated_stability_changes",
                     EstimatedChangesJson(b.result.branch, changes_of[k])},
                    {"estimated_change_locations", b.estimate_locations},
                    {"wall_time_s", d.wall_time}};
    if (b.parent < 0) {
      entry["hopf"] = {{"Md", Jnum(b.hopf.param_value)}, {"omega", Jnum(b.hopf.omega)},
                       {"period", Jnum(2 * M_PI / b.hopf.omega)}, {"l1", Jnum(b.l1)}};
    } else {
      // A period-doubled branch: the parent's PD it was born at, and where
      // it came back.
      const OrbitPoint& born =
          res.branches[b.parent].result.branch.special_points[b.parent_special_point].point;
      entry["level"] = b.level;
      entry["period_doubling"] = {
          {"branch", b.parent + 1}, {"Md", Jnum(born.param)}, {"period", Jnum(born.period)}};
      const Rejoin rj = RejoinOf(res, b);
      entry["rejoins"] = nullptr;
      if (rj.rejoined)
        entry["rejoins"] = {{"branch", b.parent + 1}, {"Md", Jnum(rj.md)},
                            {"period", Jnum(rj.period)}, {"located", rj.located}};
    }
    runs.push_back(std::move(entry));
  }
  WriteFileAtomic(out + "/special_points.json", OrbitSpecialPointsJson(branches, 1));
  nlohmann::json labelled = nlohmann::json::array();
  std::map<std::string, int> used;
  for (const vehicle::LabelledOrbit& lo : res.labelled) {
    std::ostringstream nm;
    nm << "profile-" << lo.branch + 1 << '-' << Slug(lo.label);
    std::string name = nm.str();
    const int count = ++used[name];
    if (count > 1) name = nm.str() + '-' + std::to_string(count);
    nlohmann::json j = {{"label", lo.label},
                        {"branch", lo.branch + 1},
                        {"Md", Jnum(lo.point.param)},
                        {"period", Jnum(lo.point.period)},
                        {"amplitude", Jnum(lo.point.amplitude)},
                        {"n_unstable", lo.point.n_unstable},
                        {"multipliers", Mults(lo.point.multipliers)},
                        {"trivial_distance", Jnum(lo.point.trivial_distance)},
                        {"multipliers_deflated_per_segment", lo.deflated_per_segment()},
                        {"multipliers_saltated", lo.saltated},
                        {"ntst", lo.point.orbit.ntst()},
                        {"collocation", ToString(lo.point.orbit.points)},
                        {"refined", lo.refined},
                        {"refined_from", lo.refined_from},
                        {"rear_saturates", lo.rear_saturates},
                        {"front_saturates", lo.front_saturates}};
    j["multipliers_reliable"] = lo.point.multipliers_reliable;
    if (lo.point.multipliers_estimated.size() > 0) {
      j["n_unstable_estimated"] = lo.point.n_unstable_estimated;  // -1: not settled
      j["multipliers_estimated"] = Mults(lo.point.multipliers_estimated);
    }
    if (lo.special_point >= 0) j["special_point"] = lo.special_point;
    if (!lo.message.empty()) j["message"] = lo.message;
    if (lo.checked)
      j["monodromy_check"] = {{"agree", lo.check.agree},
                              {"matrix_difference", Jnum(lo.check.matrix_difference)},
                              {"multiplier_difference", Jnum(lo.check.multiplier_difference)},
                              {"closure", Jnum(lo.check.closure)},
                              {"segments", lo.check.segments},
                              {"base_tau", Jnum(lo.check.base_tau)},
                              {"restarts", lo.check.restarts},
                              {"bridges", lo.check.bridges},
                              {"bridged_switching", lo.check.bridged},
                              {"collocation_saltated", lo.check.collocation_saltated},
                              {"multiplier_condition", Jnum(lo.check.multiplier_condition)},
                              {"product_condition", Jnum(lo.check.product_condition)},
                              {"cluster_difference", Jnum(lo.check.cluster_difference)},
                              {"deflated_difference", Jnum(lo.check.deflated_difference)},
                              {"segment_difference", Jnum(lo.check.segment_difference)},
                              {"segment_deflated_difference", Jnum(lo.check.segment_deflated_difference)},
                              {"segment_deflated_multipliers",
                               {{"collocation", Mults(lo.check.segment_deflated_collocation)},
                                {"cvode", Mults(lo.check.segment_deflated_integration)}}},
                              {"cvode_multipliers", Mults(lo.check.integration.multipliers)},
                              {"deflated_multipliers",
                               {{"collocation", Mults(lo.check.deflated_collocation)},
                                {"cvode", Mults(lo.check.deflated_integration)}}},
                              {"largest_cluster", lo.check.largest_cluster},
                              {"cvode_rtol", Jnum(lo.check.cvode_rtol)},
                              {"cvode_change", Jnum(lo.check.cvode_change)},
                              {"limitation", lo.check.limitation},
                              {"message", lo.check.message}};
    // The nearest refined orbits either side of a special point whose own
    // check cannot reach the tolerance (vehicle::LabelledOrbit::neighbours).
    if (!lo.neighbours.empty()) {
      nlohmann::json ns = nlohmann::json::array();
      for (const vehicle::NeighbourCheck& n : lo.neighbours)
        ns.push_back({{"points", n.points},
                      {"Md", Jnum(n.point.param)},
                      {"period", Jnum(n.point.period)},
                      {"ntst", n.point.orbit.ntst()},
                      {"collocation", ToString(n.point.orbit.points)},
                      {"agree", n.check.agree},
                      {"agree_per_segment", n.check.agree_per_segment},
                      {"multipliers", Mults(n.point.multipliers)},
                      {"multipliers_deflated_per_segment", n.check.agree_per_segment},
                      {"n_unstable", n.point.n_unstable},
                      {"cvode_multipliers", Mults(n.check.integration.multipliers)},
                      {"segments", n.check.segments},
                      {"segment_difference", Jnum(n.check.segment_difference)},
                      {"segment_deflated_difference", Jnum(n.check.segment_deflated_difference)},
                      {"segment_deflated_multipliers",
                       {{"collocation", Mults(n.check.segment_deflated_collocation)},
                        {"cvode", Mults(n.check.segment_deflated_integration)}}},
                      {"limitation", n.check.limitation},
                      {"message", n.check.message}});
      j["neighbour_checks"] = ns;
      j["one_sided"] = {{"agree", lo.one_sided.agree},
                        {"difference", Jnum(lo.one_sided.difference)},
                        {"multipliers", Mults(lo.one_sided.limit.multipliers)},
                        {"n_unstable", lo.one_sided.agree ? nlohmann::json(lo.one_sided.limit.n_unstable)
                                                          : nlohmann::json(nullptr)},
                        {"message", lo.one_sided.message}};
    }
    // The labelled orbit's multipliers are the limit of its neighbours'.
    j["multipliers_one_sided_limit"] = lo.one_sided_limit();
    if (lo.point.orbit.profile.cols() > 0) {
      WriteFileAtomic(out + "/" + name + ".csv", OrbitProfileCsv(vf, lo.point.orbit, columns));
      j["profile"] = name + ".csv";
    }
    labelled.push_back(j);
  }
  nlohmann::json run;
  run["vbif_version"] = "0.1.0";
  run["command"] = "orbits";
  run["model"] = model;
  run["inputs"] = {{"gamma_rad", gamma}, {"vary", vary}, {"from", so.from}, {"to", so.to},
                   {"continue_to", std::isnan(so.continue_to) ? so.to : so.continue_to},
                   {"labels", so.labels}};
  const PeriodicOptions& p = so.periodic;
  run["options"] = {{"ntst", p.ntst}, {"ncol", p.ncol}, {"collocation", ToString(p.points)},
                    {"ds", p.ds}, {"ds_min", p.ds_min}, {"ds_max", p.ds_max}, {"max_steps", p.max_steps}, {"adapt_every", p.adapt_every},
                    {"adapt_above", p.adapt_above}, {"quadratic_predictor", p.quadratic_predictor},
                    {"deflate_trivial", p.deflate_trivial},
                    {"tol_stability", p.tol_stability}, {"trivial_tol", p.trivial_tol},
                    {"product_floquet_above", p.product_floquet_above}, {"refine", refine},
                    {"seeds", seeds}, {"monodromy_tol", so.monodromy_tol}, {"threads", p.threads}};
  nlohmann::json params = nlohmann::json::object();
  for (const auto& [name, value] : vehicle::ListParams(vp)) params[name] = value;
  run["parameters"] = params;
  run["branches"] = runs;
  run["labelled"] = labelled;
  run["messages"] = res.messages;
  run["wall_time_s"] = seconds;
  run["phases"] = {{"steady_states", {{"wall_time_s", res.steady_seconds}}},
                   {"orbits", {{"wall_time_s", res.orbit_seconds}}},
                   {"stability_estimates", {{"wall_time_s", res.estimate_seconds}}},
                   {"labelled_orbits", {{"wall_time_s", res.check_seconds}}}};
  WriteFileAtomic(out + "/run.json", run.dump(2) + "\n");

  size_t doubled = 0;
  for (const vehicle::OrbitBranchRun& b : res.branches) doubled += b.parent >= 0;
  Print(os, "%zu orbit branch(es) from the Hopf points in [%g, %g]", res.branches.size() - doubled,
        so.from, so.to);
  if (so.switch_period_doubling) Print(os, " and %zu period-doubled one(s)", doubled);
  Print(os, ", %.1f s -> %s/\n", seconds, out.c_str());
  for (const std::string& m : res.messages) Print(os, "  note: %s\n", m.c_str());
  for (size_t k = 0; k < res.branches.size(); ++k) {
    const vehicle::OrbitBranchRun& b = res.branches[k];
    const auto& pts = b.result.branch.points;
    const char* onset =
        pts.size() > 1 ? (pts[1].stable ? "stable (supercritical)" : "unstable (subcritical)") : "?";
    if (b.parent < 0) {
      Print(os, "branch %zu: HB Md = %.6f (omega %.6f, T %.4f s), onset %s; %zu points, %s\n", k + 1,
            b.hopf.param_value, b.hopf.omega, 2 * M_PI / b.hopf.omega, onset, pts.size(),
            ToString(b.result.status));
    } else {
      const OrbitPoint& born =
          res.branches[b.parent].result.branch.special_points[b.parent_special_point].point;
      Print(os, "branch %zu: period-doubled orbits from the PD of branch %d at Md = %.6f (T %.4f s ->"
                " %.4f s), onset %s; %zu points, %s", k + 1, b.parent + 1, born.param,
            born.period, 2 * born.period, onset, pts.size(), ToString(b.result.status));
      const Rejoin rj = RejoinOf(res, b);
      if (rj.located)
        Print(os, " (back at the PD of branch %d at Md = %.6f)", b.parent + 1, rj.md);
      else if (rj.rejoined)
        Print(os, " (back at the orbit of branch %d at Md = %.6f, T = %.4f s, where that branch"
                  " has no located period doubling: run.json, its unexplained candidates)",
              b.parent + 1, rj.md, rj.period);
      Print(os, "\n");
    }
    for (const OrbitSpecialPoint& sp : b.result.branch.special_points) {
      Print(os, "  %-4s Md = %.8f  T = %.5f  amplitude %.4f  n_unstable %d -> %d", ToString(sp.type),
            sp.point.param, sp.point.period, sp.point.amplitude, sp.n_unstable_before, sp.n_unstable_after);
      if (sp.type == PointType::kNonsmooth || sp.test_name.rfind("estimated_", 0) == 0)
        Print(os, "  (%s)", sp.test_name.c_str());
      if (sp.status == SpecialPointStatus::kGuess) Print(os, "  [guess: %s]", sp.message.c_str());
      Print(os, "\n");
    }
    const ContinuationStatus st = b.result.status;
    if (st != ContinuationStatus::kReachedPMax && st != ContinuationStatus::kReachedPMin &&
        st != ContinuationStatus::kRejoined && !pts.empty()) {
      Print(os, "  stopped at Md = %.8f, short of the range: %s\n", pts.back().param,
            b.result.message.c_str());
      if (st == ContinuationStatus::kStepTooSmall)
        Print(os, "  (where an orbit passes a tire's standstill the passage depends on the path:"
                  " another --ntst or --ds may get through; README, vbif orbits)\n");
    }
    int unreliable = 0, est_stable = 0, est_unstable = 0;
    for (const OrbitPoint& pt : pts) {
      // (A PD, LPC or NS has a multiplier on the circle: listed above.)
      if (pt.multipliers_reliable || IsCycleBifurcation(pt.type)) continue;
      ++unreliable;
      if (pt.n_unstable_estimated == 0) ++est_stable;
      if (pt.n_unstable_estimated > 0) ++est_unstable;
    }
    if (unreliable > 0)
      Print(os, "  %d point(s) with the trivial multiplier lost (multipliers_reliable 0);"
                " estimated on the mesh split 4 times: %d stable, %d unstable, %d not settled"
                " (n_unstable_estimated)\n",
            unreliable, est_stable, est_unstable, unreliable - est_stable - est_unstable);
    const std::vector<EstimatedStabilityChange>& changes = changes_of[k];
    for (size_t c = 0; c < changes.size() && c < 4; ++c) {
      const OrbitPoint& at = pts[static_cast<size_t>(changes[c].at)];
      Print(os, "  estimated stability change: n_unstable %d -> %d at Md = %.8f, T = %.4f%s%s\n",
            changes[c].n_unstable_before, changes[c].n_unstable_after, at.param, at.period,
            changes[c].through.empty() ? "" : ", a multiplier through ",
            changes[c].through.c_str());
    }
    if (changes.size() > 4)
      Print(os, "  ... and %zu more estimated changes (run.json: estimated_stability_changes)\n",
            changes.size() - 4);
    // The located changes are special points above; those not located say why.
    for (const std::string& m : b.estimate_locations)
      if (m.find(": not located") != std::string::npos) Print(os, "  %s\n", m.c_str());
    for (const std::string& bt : b.result.diagnostics.backtracks)
      Print(os, "  backtracked: %s\n", bt.c_str());
    if (!b.result.diagnostics.unexplained.empty())
      Print(os, "  %zu PD/LPC/NS candidate(s) not reported (run.json: unexplained)\n",
            b.result.diagnostics.unexplained.size());
  }
  for (const vehicle::LabelledOrbit& lo : res.labelled) {
    // Where the trivial multiplier is lost the plain stability is not
    // known: said so, with the branch's estimate where settled.
    std::string stability = lo.point.stable ? "stable" : "unstable";
    if (lo.one_sided_limit()) stability += " (the limit of its neighbours' multipliers)";
    if (!lo.point.multipliers_reliable) {
      std::ostringstream st;
      st.precision(3);
      const int est = lo.point.n_unstable_estimated;
      st << (est < 0 ? "stability unknown" : est == 0 ? "estimated stable" : "estimated unstable")
         << " (trivial multiplier off by " << lo.point.trivial_distance << ", plain n_unstable "
         << lo.point.n_unstable << "; "
         << (est < 0 ? "the estimate on the mesh split 4 times is not settled"
                     : "from the linearisation on the mesh split 4 times")
         << ")";
      stability = st.str();
    }
    // A special point's orbit is re-solved at its period on the refined
    // mesh: where that moves its Md in the digits shown, both are given.
    std::string located;
    if (lo.special_point >= 0 && lo.refined) {
      const OrbitPoint& at =
          res.branches[lo.branch].result.branch.special_points[lo.special_point].point;
      if (std::abs(at.param - lo.point.param) >= 5e-7) {
        char buf[160];
        std::snprintf(buf, sizeof buf, " (on %d intervals; the branch located it at Md = %.6f on %d)",
                      lo.point.orbit.ntst(), at.param, at.orbit.ntst());
        located = buf;
      }
    }
    Print(os, "orbit %s (branch %d): Md = %.6f%s  T = %.5f  %s  tires: rear %s, front %s",
          lo.label.c_str(), lo.branch + 1, lo.point.param, located.c_str(), lo.point.period,
          stability.c_str(), lo.rear_saturates ? "saturates" : "inside",
          lo.front_saturates ? "saturates" : "inside");
    // The details each on a line of their own, indented under the orbit's.
    if (!lo.message.empty()) Print(os, "\n    %s", lo.message.c_str());
    if (lo.checked) Print(os, "\n    CVODE: %s", lo.check.message.c_str());
    for (const vehicle::NeighbourCheck& n : lo.neighbours)
      Print(os,
            "\n    the nearest refined orbit %s it (%d point(s) %s on the branch: T = %.5f, %d"
            " intervals), CVODE: %s",
            n.points < 0 ? "before" : "after", std::abs(n.points), n.points < 0 ? "back" : "further",
            n.point.period, n.point.orbit.ntst(), n.check.message.c_str());
    Print(os, "\n");
  }
  // How the labelled orbits' multipliers stand against CVODE's.
  int checked = 0, agreed = 0, limits = 0;
  for (const vehicle::LabelledOrbit& lo : res.labelled) {
    if (!lo.checked) continue;
    ++checked;
    agreed += lo.check.agree;
    limits += !lo.check.agree && lo.one_sided_limit();
  }
  if (checked > 0)
    Print(os,
          "CVODE monodromy check: %d of %d labelled orbit(s) agree; %d report(s) the limit of the"
          " multipliers of neighbours either side that agree; %d neither (run.json:"
          " monodromy_check, one_sided)\n",
          agreed, checked, limits, checked - agreed - limits);
  return 0;
}

}  // namespace vbif::cli
