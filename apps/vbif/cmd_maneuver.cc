// vbif maneuver: a closed-loop maneuver of the 5-DoF car (Section 5, Figs
// 14-16) from a TOML file: phases with target steady states and LQR or
// explicit gains, the controller (42) switched at times or state events.
// vbif tune: NLopt search of one phase's LQR weights (maneuver.h).
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <tuple>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cli.h"
#include "json_util.h"
#include "maneuver_file.h"
#include "vbif/vehicle/maneuver.h"

namespace po = boost::program_options;
namespace fs = std::filesystem;

namespace vbif::cli {
namespace {

const char* kManeuverUsage =
    "usage: vbif maneuver FILE.toml --out DIR [--force]\n"
    "\n"
    "Runs the maneuver of FILE.toml (README, \"Maneuvers\"): from its initial state\n"
    "(standstill at the origin by default), each [[phase]] stabilises its target\n"
    "steady state (found by MDBM as vbif steady, by type at (gamma, Md), or given\n"
    "explicitly) with u = sat(u* + K (x - x*)) (42), K the LQR gain of eqs (36)-(40)\n"
    "(weights Q, R; default eq 37) or an explicit gain such as eq (41), optionally\n"
    "mirrored (S_u K S_x). A phase starts at a time or when a state crosses a level.\n"
    "The whole file is checked first (one line FILE:LINE: key 'KEY': ..., exit 2,\n"
    "nothing written); a missing or ambiguous target, a failed LQR design or a\n"
    "failed simulation is exit 1, nothing written. Writes, through a temporary\n"
    "folder renamed into DIR: trajectory.csv (t,x,y,psi,v,sigma,omega,Omega_r,\n"
    "Omega_f,gamma,Md,phase on the output grid; SI, gamma in rad, phase 0-based),\n"
    "summary.json (per phase: target, gain, closed-loop eigenvalues, convergence,\n"
    "peak steering, final error, saturated fraction; the simulation's status and\n"
    "timing) and run.json (the file's text, the effective options, the vehicle\n"
    "parameters). DIR must be missing or empty; --force replaces a previous\n"
    "maneuver output (a folder with summary.json and trajectory.csv).";

const char* kTuneUsage =
    "usage: vbif tune FILE.toml --phase N [--max-evals M] [--out FILE.json]\n"
    "                 [--log10-range LO:HI] [--initial-step S] [--saturation-weight W]\n"
    "\n"
    "Searches the LQR weights of phase N of a maneuver file: NLopt's subplex\n"
    "(LN_SBPLX, derivative-free, deterministic) over log10 of the diagonals of Q\n"
    "(5) and R (2) in [LO, HI] (default -3:3), from the phase's own weights (eq 37\n"
    "when its gain is explicit), with an initial step of S decades (0.5). Each\n"
    "evaluation simulates the maneuver up to the end of phase N. The cost is the\n"
    "phase's convergence time when it converges, else D (1 + min(log10(e/tol), 6)/6)\n"
    "(D the phase's duration, e its final scaled error), 3 D for a failed design,\n"
    "plus W [s] times the fraction of time saturated (default W = 10). Prints the\n"
    "best weights, gain, cost, convergence time and the number of simulations;\n"
    "--out writes them (and every evaluation) as JSON.";

const char* const kBodyNames[] = {"v", "sigma", "omega", "Omega_r", "Omega_f"};

std::string PhaseFile(const ManeuverFile& mf) { return mf.path; }

vehicle::ManeuverResult Run(const ManeuverFile& mf, const vehicle::ManeuverRunOptions& ro = {}) {
  const vehicle::SingleTrack5 car(mf.params);
  vehicle::ManeuverResult r = vehicle::RunManeuver(car, mf.spec, ro);
  if (r.status == vehicle::ManeuverStatus::kTargetNotFound ||
      r.status == vehicle::ManeuverStatus::kDesignFailed) {
    const int line = mf.phase_lines[static_cast<std::size_t>(r.failed_phase)];
    throw NumericalError(mf.path + ":" + std::to_string(line) + ": " + r.message);
  }
  if (!r.ok()) throw NumericalError(r.message);
  return r;
}

std::string TrajectoryCsv(const vehicle::SimulationResult& sim) {
  std::ostringstream os;
  os << "t,x,y,psi,v,sigma,omega,Omega_r,Omega_f,gamma,Md,phase\n";
  for (const vehicle::SimulationRow& row : sim.rows) {
    if (row.event >= 0) continue;
    os << Num(row.t);
    for (int i = 0; i < vehicle::kSimDim; ++i) os << "," << Num(row.s[i]);
    os << "," << Num(row.u.gamma) << "," << Num(row.u.Md) << "," << row.mode << "\n";
  }
  return os.str();
}

void PrintTable(std::ostream& os, const vehicle::ManeuverResult& r) {
  Print(os, "%-3s %-28s %-9s %7s %7s %-9s %9s %9s %10s %6s\n", "#", "phase", "target", "start",
        "end", "converged", "t_conv", "peak_deg", "final_err", "sat");
  for (const vehicle::PhaseSummary& s : r.summaries) {
    const vehicle::ResolvedPhase& p = r.phases[static_cast<std::size_t>(s.index)];
    char tconv[32] = "-";
    if (s.converged) std::snprintf(tconv, sizeof tconv, "%.2f", s.t_converge);
    if (!s.started) {
      Print(os, "%-3d %-28s %-9s %7s %7s %-9s\n", s.index, s.name.c_str(), vehicle::ToString(p.type),
            "-", "-", "not started");
      continue;
    }
    Print(os, "%-3d %-28s %-9s %7.2f %7.2f %-9s %9s %9.2f %10.2e %6.3f\n", s.index, s.name.c_str(),
          vehicle::ToString(p.type), s.t_start, s.t_end, s.converged ? "yes" : "no", tconv,
          s.peak_steering_deg, s.final_error, s.saturated_fraction);
  }
}

// The output folder: missing or empty, or replaced with --force. Checked
// before any work; the results are written to a temporary sibling folder and
// renamed into place at the end.
struct OutputFolder {
  fs::path target, tmp;
  bool replace = false;

  OutputFolder(const std::string& out, bool force) {
    if (out.empty()) throw UsageError("--out: empty path");
    target = fs::path(out).lexically_normal();
    if (target.filename().empty()) target = target.parent_path();
    const std::string leaf = target.filename().string();
    if (leaf.empty() || leaf == "." || leaf == "..")
      throw UsageError("--out: '" + out + "' must name a folder (not ., .. or /)");
    std::error_code ec;
    if (fs::exists(target, ec)) {
      if (!fs::is_directory(target, ec)) throw UsageError("--out: '" + out + "' exists and is not a folder");
      if (!fs::is_empty(target, ec)) {
        if (!force) throw UsageError("--out: folder '" + out + "' is not empty (--force replaces it)");
        // --force replaces only a previous maneuver output, never another folder.
        if (!fs::is_regular_file(target / "summary.json", ec) || !fs::is_regular_file(target / "trajectory.csv", ec))
          throw UsageError("--out: folder '" + out + "' is not a vbif maneuver output (no summary.json and "
                           "trajectory.csv); --force replaces only those");
        replace = true;
      }
    }
    fs::path parent = target.parent_path();
    if (parent.empty()) parent = ".";
    fs::create_directories(parent, ec);
    if (!fs::is_directory(parent, ec)) throw UsageError("--out: cannot create folder '" + out + "'");
    // Built by append: "." + string trips GCC 12's -Wrestrict false positive.
    std::string name = ".";
    name.append(target.filename().string()).append(".tmp.").append(std::to_string(::getpid()));
    tmp = parent / name;
    fs::remove_all(tmp, ec);
    if (!fs::create_directory(tmp, ec)) throw UsageError("--out: cannot create folder '" + out + "'");
  }
  ~OutputFolder() {
    std::error_code ec;
    if (!tmp.empty()) fs::remove_all(tmp, ec);
  }
  OutputFolder(const OutputFolder&) = delete;
  OutputFolder& operator=(const OutputFolder&) = delete;

  void Commit() {
    std::error_code ec;
    if (replace) fs::remove_all(target, ec);
    else if (fs::is_directory(target, ec)) fs::remove(target, ec);  // empty
    fs::rename(tmp, target, ec);
    if (ec) throw UsageError("--out: cannot rename the results into '" + target.string() + "': " + ec.message());
    tmp.clear();
  }
};

}  // namespace

int RunManeuverCommand(const std::vector<std::string>& args, std::ostream& os) {
  po::options_description opts("options");
  std::string file, out;
  opts.add_options()
      ("file", po::value(&file)->required(), "the maneuver file (TOML; also the first positional word)")
      ("out", po::value(&out)->required(), "output folder (missing or empty, or --force)")
      ("force", "replace a non-empty --out folder");
  po::positional_options_description pos;
  pos.add("file", 1);
  po::variables_map vm;
  if (!ParseOptions(args, opts, kManeuverUsage, &vm, &pos)) return 0;
  const ManeuverFile mf = LoadManeuverFile(file);
  OutputFolder folder(out, vm.count("force") > 0);

  const auto wall0 = std::chrono::steady_clock::now();
  const vehicle::ManeuverResult r = Run(mf);
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  const vehicle::SimulationResult& sim = r.simulation;

  nlohmann::json phases = nlohmann::json::array();
  for (const vehicle::PhaseSummary& s : r.summaries)
    phases.push_back(PhaseJson(mf.spec.phases[static_cast<std::size_t>(s.index)],
                               r.phases[static_cast<std::size_t>(s.index)], s));
  const double rtf = sim.wall_time > 0.0 ? sim.t / sim.wall_time : 0.0;
  nlohmann::json summary = {
      {"maneuver", PhaseFile(mf)},
      {"phases", phases},
      {"simulation",
       {{"status", vehicle::ToString(sim.status)},
        {"message", sim.message},
        {"t_end", sim.t},
        {"wall_time_s", sim.wall_time},
        {"real_time_factor", rtf},
        {"steps", sim.num_steps},
        {"rhs_evals", sim.num_rhs_evals},
        {"segments", sim.num_segments},
        {"grid_rows", std::count_if(sim.rows.begin(), sim.rows.end(),
                                    [](const vehicle::SimulationRow& x) { return x.event < 0; })}}},
      {"wall_time_s", wall}};
  nlohmann::json params = nlohmann::json::object();
  for (const auto& [name, value] : vehicle::ListParams(mf.params)) params[name] = value;
  const vehicle::ManeuverSpec& sp = mf.spec;
  nlohmann::json s0 = nlohmann::json::object();
  const char* sim_names[] = {"x", "y", "psi", "v", "sigma", "omega", "Omega_r", "Omega_f"};
  for (int i = 0; i < vehicle::kSimDim; ++i) s0[sim_names[i]] = sp.s0[i];
  nlohmann::json run = {
      {"vbif_version", "0.1.0"},
      {"command", "maneuver"},
      {"model", "5dof"},
      {"maneuver", PhaseFile(mf)},
      {"maneuver_file_text", mf.text},
      {"options",
       {{"t_end", sp.t_end}, {"dt", sp.dt}, {"standstill_eps", sp.standstill_eps},
        {"tolerance", sp.tolerance}, {"rtol", sp.rtol}, {"atol", sp.atol},
        {"limits", {{"gamma_min", sp.limits.gamma_min}, {"gamma_max", sp.limits.gamma_max},
                    {"Md_min", sp.limits.md_min}, {"Md_max", sp.limits.md_max}}},
        {"initial_state", s0}}},
      {"parameters", params},
      {"wall_time_s", wall}};
  WriteFileAtomic((folder.tmp / "trajectory.csv").string(), TrajectoryCsv(sim));
  WriteFileAtomic((folder.tmp / "summary.json").string(), summary.dump(2) + "\n");
  WriteFileAtomic((folder.tmp / "run.json").string(), run.dump(2) + "\n");
  folder.Commit();

  Print(os, "%s: %zu phase(s), %.6g s simulated in %.1f ms (%.0fx real time), %ld steps -> %s/\n",
        mf.path.c_str(), r.summaries.size(), sim.t, 1e3 * sim.wall_time, rtf, sim.num_steps,
        out.c_str());
  PrintTable(os, r);
  return 0;
}

int RunTune(const std::vector<std::string>& args, std::ostream& os) {
  po::options_description opts("options");
  std::string file, out, range = "-3:3", step = "0.5", satw = "10";
  int phase = -1, max_evals = 200;
  opts.add_options()
      ("file", po::value(&file)->required(), "the maneuver file (TOML; also the first positional word)")
      ("phase", po::value(&phase)->required(), "the phase whose LQR weights are tuned (0-based)")
      ("max-evals", po::value(&max_evals)->default_value(200), "cost evaluations at most (>= 1; a repeated point is not re-simulated)")
      ("log10-range", po::value(&range)->default_value("-3:3"), "bounds of log10 of every weight")
      ("initial-step", po::value(&step)->default_value("0.5"), "initial step [decades]")
      ("saturation-weight", po::value(&satw)->default_value("10"), "cost [s] per unit saturated fraction")
      ("out", po::value(&out), "write the result as JSON to this file");
  po::positional_options_description pos;
  pos.add("file", 1);
  po::variables_map vm;
  if (!ParseOptions(args, opts, kTuneUsage, &vm, &pos)) return 0;
  const ManeuverFile mf = LoadManeuverFile(file);
  if (phase < 0 || phase >= static_cast<int>(mf.spec.phases.size()))
    throw UsageError("--phase: " + std::to_string(phase) + " is not a phase of " + file + " (0.." +
                     std::to_string(mf.spec.phases.size() - 1) + ")");
  if (max_evals < 1 || max_evals > 100000) throw UsageError("--max-evals: must be in 1..100000");
  vehicle::TuneOptions to;
  to.max_evals = max_evals;
  std::tie(to.log10_min, to.log10_max) = ParseInterval(range, "--log10-range");
  if (to.log10_min < -12 || to.log10_max > 12) throw UsageError("--log10-range: must lie inside -12:12");
  to.initial_step = ParseFinite(step, "--initial-step");
  if (!(to.initial_step > 0.0)) throw UsageError("--initial-step: must be > 0");
  to.saturation_weight = ParseFinite(satw, "--saturation-weight");
  if (to.saturation_weight < 0.0) throw UsageError("--saturation-weight: must be >= 0");
  if (vm.count("out")) {
    const fs::path p(out);
    const fs::path parent = p.has_parent_path() ? p.parent_path() : fs::path(".");
    std::error_code ec;
    if (!fs::is_directory(parent, ec)) throw UsageError("--out: the folder of '" + out + "' does not exist");
    if (fs::is_directory(p, ec)) throw UsageError("--out: '" + out + "' is a folder");
  }
  // The phase's targets must resolve (and the earlier phases' designs): a
  // failure here is an error, not a cost.
  {
    vehicle::ManeuverRunOptions ro;
    ro.last_phase = phase;
    const vehicle::SingleTrack5 car(mf.params);
    for (int k = 0; k <= phase; ++k) {
      vehicle::ResolvedPhase rp;
      std::string msg;
      vehicle::ManeuverPhase ph = mf.spec.phases[static_cast<std::size_t>(k)];
      if (k == phase && ph.controller.source != vehicle::GainSource::kLqr) ph.controller = {};
      if (vehicle::ResolvePhase(car, ph, k, &rp, &msg) != vehicle::ManeuverStatus::kOk)
        throw NumericalError(mf.path + ":" + std::to_string(mf.phase_lines[static_cast<std::size_t>(k)]) +
                             ": " + msg);
    }
  }
  const auto wall0 = std::chrono::steady_clock::now();
  const vehicle::SingleTrack5 car(mf.params);
  const vehicle::TuneResult tr = vehicle::TuneLqrWeights(car, mf.spec, phase, to);
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();

  auto eval_json = [](const vehicle::TuneEvaluation& e) {
    return nlohmann::json{{"Q", std::vector<double>(e.q.data(), e.q.data() + 5)},
                          {"R", std::vector<double>(e.r.data(), e.r.data() + 2)},
                          {"cost", e.cost},
                          {"converged", e.converged},
                          {"t_converge", e.converged ? nlohmann::json(e.t_converge) : nlohmann::json()}};
  };
  const vehicle::PhaseSummary& s = tr.summary;
  Print(os, "%s phase %d '%s': %d simulation(s), %.1f s; %s\n", mf.path.c_str(), phase,
        mf.spec.phases[static_cast<std::size_t>(phase)].name.c_str(), tr.evaluations, wall,
        tr.message.c_str());
  auto print_eval = [&os](const char* what, const vehicle::TuneEvaluation& e) {
    Print(os, "%-8s Q = diag(%.4g, %.4g, %.4g, %.4g, %.4g), R = diag(%.4g, %.4g): cost %.4f s, %s",
          what, e.q[0], e.q[1], e.q[2], e.q[3], e.q[4], e.r[0], e.r[1], e.cost,
          e.converged ? "converged" : "not converged");
    if (e.converged) Print(os, " in %.2f s", e.t_converge);
    Print(os, "\n");
  };
  print_eval("initial", tr.initial);
  print_eval("best", tr.best);
  Print(os, "K (rows gamma, Md; columns v, sigma, omega, Omega_r, Omega_f) =\n");
  for (int i = 0; i < 2; ++i) {
    for (int j = 0; j < 5; ++j) Print(os, " %12.5g", tr.k(i, j));
    Print(os, "\n");
  }
  Print(os, "phase %d with the best weights: peak steering %.2f deg, final error %.3g, saturated %.3f\n",
        phase, s.peak_steering_deg, s.final_error, s.saturated_fraction);
  if (vm.count("out")) {
    nlohmann::json hist = nlohmann::json::array();
    for (const auto& e : tr.history) hist.push_back(eval_json(e));
    nlohmann::json err = nlohmann::json::object();
    for (int i = 0; i < 5; ++i) err[kBodyNames[i]] = s.final_state_error[i];
    nlohmann::json j = {
        {"maneuver", mf.path},
        {"phase", phase},
        {"name", s.name},
        {"algorithm", "NLopt LN_SBPLX"},
        {"message", tr.message},
        {"log10_bounds", {to.log10_min, to.log10_max}},
        {"initial_step", to.initial_step},
        {"saturation_weight", to.saturation_weight},
        {"max_evals", to.max_evals},
        {"evaluations", tr.evaluations},
        {"initial", eval_json(tr.initial)},
        {"best", eval_json(tr.best)},
        {"K", JsonRows(tr.k)},
        {"summary",
         {{"converged", s.converged},
          {"t_converge", s.converged ? nlohmann::json(s.t_converge) : nlohmann::json()},
          {"t_start", s.t_start},
          {"t_end", s.t_end},
          {"peak_steering_deg", s.peak_steering_deg},
          {"final_error", s.final_error},
          {"final_state_error", err},
          {"saturated_fraction", s.saturated_fraction}}},
        {"history", hist},
        {"wall_time_s", wall}};
    WriteFileAtomic(out, j.dump(2) + "\n");
    Print(os, "-> %s\n", out.c_str());
  }
  return 0;
}

}  // namespace vbif::cli
