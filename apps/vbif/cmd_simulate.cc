// vbif simulate: one trajectory of the 5-DoF car with its latent kinematics;
// vbif phase-portrait: trajectories from a grid of initial conditions in
// (arctan(sigma/v), omega), the steady states, and the periodic attractor
// found by a long simulation (Figs 10-13 of the paper).
#include <chrono>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cli.h"
#include "json_util.h"
#include "model_options.h"
#include "vbif/core/vector_field.h"
#include "vbif/vehicle/simulate.h"
#include "vbif/vehicle/steady_state.h"

#include "vbif/core/eigen_instances.h"

namespace po = boost::program_options;

namespace vbif::cli {
namespace {

const char* kSimulateUsage =
    "usage: vbif simulate --model 5dof --gamma-deg G --Md M\n"
    "                     (--x0 v,sigma,omega,Omega_r,Omega_f | --x0-state TYPE)\n"
    "                     [--perturb E | --perturb dv,dsigma,domega,dOmega_r,dOmega_f]\n"
    "                     --t-end T [--dt DT] --out FILE.csv\n"
    "\n"
    "Integrates the essential dynamics (7) with the latent kinematics (6) of the\n"
    "centre of gravity (x, y, psi start at 0) by CVODE (BDF) at constant inputs.\n"
    "--x0-state starts at the steady state of that type (cornering, donut,\n"
    "drifting; FindSteadyStates5, as vbif steady) or at standstill (x0 = 0, which\n"
    "needs the tire's standstill regularisation: --standstill-eps, default 1e-3\n"
    "m/s for a standstill start and 0 otherwise). --perturb E moves the start by E\n"
    "(2-norm) along the real part of the leading eigenvector of the steady state;\n"
    "five numbers are added to the start state. --section-omega W (or 'steady',\n"
    "the reference steady state's yaw rate) logs the upward crossings of omega = W\n"
    "as events and detects a periodic attractor from them.\n"
    "\n"
    "FILE.csv: one row per output time (t = 0, dt, ..., t_end) and per event\n"
    "(column event: -1 grid row, else the index in FILE.json's event_names):\n"
    "t, event, x, y, psi, the states, gamma, Md, the slips (9), the switching\n"
    "functions and the tire forces. FILE.json (FILE with .json for .csv): inputs,\n"
    "start state, status, events and the detected period. Units SI (rad, N m).";

const char* kPortraitUsage =
    "usage: vbif phase-portrait --model 5dof --gamma-deg G --Md M --grid N\n"
    "                           [--beta-range LO:HI] [--omega-range LO:HI]\n"
    "                           [--speed V] --t-end T [--orbit-t-end T2] --out DIR\n"
    "\n"
    "Fig 10: N x N initial conditions on a grid in (beta, omega), beta =\n"
    "arctan(sigma/v) [rad] and omega [rad/s], at the speed |v_G| = V (default: that\n"
    "of the first steady state) with both wheels rolling freely (S_x = 0), each\n"
    "simulated over [0, T] at constant inputs. With --orbit-t-end T2 > 0 the\n"
    "periodic attractor is found by simulating T2 seconds from an unstable steady\n"
    "state (cornering or donut first, then drifting; the largest Re(lambda)),\n"
    "perturbed along its leading eigenvector, and detecting the period on the\n"
    "Poincare section omega = omega* (its yaw rate, upwards).\n"
    "\n"
    "Writes DIR/trajectories.csv (id, t, beta, states, x, y, psi), DIR/steady_states.json\n"
    "(every steady state with type, stability and eigenvalues), DIR/orbit.csv (the\n"
    "attractor's last --orbit-periods periods, the columns of vbif simulate) and\n"
    "DIR/run.json (inputs, statuses, the period, tire loads and ellipse data).";

// The folder of an output file must exist (checked before any work).
void CheckOutFile(const std::string& out) {
  if (out.empty()) throw UsageError("--out: empty path");
  std::filesystem::path parent = std::filesystem::path(out).parent_path();
  if (parent.empty()) parent = ".";
  if (!std::filesystem::is_directory(parent))
    throw UsageError("--out: the folder of '" + out + "' does not exist");
  if (std::filesystem::is_directory(out)) throw UsageError("--out: '" + out + "' is a folder");
}

nlohmann::json Vector(const Eigen::VectorXd& v) {
  nlohmann::json a = nlohmann::json::array();
  for (int i = 0; i < v.size(); ++i) a.push_back(std::isfinite(v[i]) ? nlohmann::json(v[i]) : nlohmann::json());
  return a;
}

nlohmann::json SteadyJson(const vehicle::SteadyState& s, const vehicle::SingleTrack5& car) {
  (void)car;
  return {{"type", vehicle::ToString(s.type)},
          {"n_unstable", s.n_unstable},
          {"x", Vector(s.x)},
          {"beta", std::atan(s.x[1] / s.x[0])},
          {"Sx_r", s.Sx_r}, {"Sy_r", s.Sy_r}, {"Sx_f", s.Sx_f}, {"Sy_f", s.Sy_f},
          {"saturated_rear", s.saturated_rear},
          {"saturated_front", s.saturated_front},
          {"eigenvalues", JsonComplexes(s.eigenvalues)},
          {"residual", s.residual}};
}

// The CSV of vbif simulate (header and rows).
std::string TrajectoryCsv(const vehicle::SingleTrack5& car, const vehicle::SimulationResult& r,
                          double t_from = -std::numeric_limits<double>::infinity()) {
  std::ostringstream os;
  os << "t [s],event,x [m],y [m],psi [rad],v [m/s],sigma [m/s],omega [rad/s],Omega_r [rad/s],"
        "Omega_f [rad/s],gamma [rad],Md [N m],Sx_r,Sy_r,Sx_f,Sy_f";
  for (const VariableInfo& h : car.SwitchingNames()) os << ",h_" << h.name;
  os << ",Fx_r [N],Fy_r [N],Fx_f [N],Fy_f [N]\n";
  for (const vehicle::SimulationRow& row : r.rows) {
    if (row.t < t_from) continue;
    const vehicle::SimTires tires = vehicle::EvalSimTires(car, row);
    os << Num(row.t) << "," << row.event;
    for (int i = 0; i < vehicle::kSimDim; ++i) os << "," << Num(row.s[i]);
    os << "," << Num(row.u.gamma) << "," << Num(row.u.Md) << "," << Num(tires.Sx_r) << ","
       << Num(tires.Sy_r) << "," << Num(tires.Sx_f) << "," << Num(tires.Sy_f);
    for (int i = 0; i < tires.h.size(); ++i) os << "," << Num(tires.h[i]);
    os << "," << Num(tires.Fx_r) << "," << Num(tires.Fy_r) << "," << Num(tires.Fx_f) << ","
       << Num(tires.Fy_f) << "\n";
  }
  return os.str();
}

nlohmann::json ResultJson(const vehicle::SimulationResult& r) {
  nlohmann::json ev = nlohmann::json::array();
  for (const vehicle::SimulationRow& row : r.rows)
    if (row.event >= 0)
      ev.push_back({{"t", row.t}, {"event", row.event},
                    {"name", r.event_names[static_cast<std::size_t>(row.event)]},
                    {"direction", row.direction}});
  return {{"status", vehicle::ToString(r.status)},
          {"message", r.message},
          {"t_reached", r.t},
          {"state_reached", Vector(r.s)},
          {"rows", r.rows.size()},
          {"events", ev},
          {"event_names", r.event_names},
          {"steps", r.num_steps},
          {"rhs_evals", r.num_rhs_evals},
          {"wall_time_s", r.wall_time}};
}

nlohmann::json PeriodJson(const vehicle::PoincarePeriod& p) {
  return {{"found", p.found}, {"message", p.message},
          {"crossings_per_period", p.crossings_per_period},
          {"period_s", p.period}, {"t_start", p.t_start}, {"t_end", p.t_end},
          {"return_error", p.return_error}};
}

nlohmann::json TireJson(const vehicle::SingleTrack5& car, double md) {
  const vehicle::VehicleParams& vp = car.params();
  const double l = vp.l();
  const double fz_f = vp.m_w * vp.g + (vp.m_v * vp.g * vp.d - md) / l;  // (17)
  const double fz_r = vp.m_w * vp.g + (vp.m_v * vp.g * vp.q + md) / l;
  // The adhesion ellipse (18): kx^2 Sx^2 + ky^2 Sy^2 = (3 mu0 Fz / (2 a^2))^2.
  return {{"Fz_r", fz_r}, {"Fz_f", fz_f}, {"kx", vp.tire.kx}, {"ky", vp.tire.ky},
          {"a", vp.tire.a}, {"mu0", vp.tire.mu0}, {"mu", vp.tire.mu}};
}

// Index of the leading eigenvalue of J_x at a steady state, and the real part
// (or, for a complex pair whose real part vanishes, the imaginary part) of
// its eigenvector, normalised.
Eigen::VectorXd LeadingDirection(const vehicle::SingleTrack5& car, const Eigen::VectorXd& x,
                                 double gamma, double md) {
  const VectorField vf = MakeVectorField(car);
  Eigen::VectorXd f;
  Eigen::MatrixXd jx;
  if (vf.Jacobian(x, Eigen::Vector2d(gamma, md), &f, &jx) != EvalStatus::kOk)
    throw NumericalError("the model is undefined at the steady state");
  Eigen::EigenSolver<Eigen::MatrixXd> es(jx);
  int k = 0;
  for (int i = 1; i < es.eigenvalues().size(); ++i)
    if (es.eigenvalues()[i].real() > es.eigenvalues()[k].real()) k = i;
  Eigen::VectorXd d = es.eigenvectors().col(k).real();
  if (d.norm() < 1e-6) d = es.eigenvectors().col(k).imag();
  return d.normalized();
}

struct CommonInputs {
  std::string model = "5dof", gamma_deg, md;
  std::string rtol = "1e-8", atol = "1e-8";
};

void AddCommon(po::options_description* opts, CommonInputs* c) {
  opts->add_options()
      ("model", po::value(&c->model)->default_value("5dof"), "5dof (the only model simulated)")
      ("gamma-deg", po::value(&c->gamma_deg)->required(), "steering angle gamma [deg]")
      ("Md", po::value(&c->md)->required(), "driving torque M_d [N m]")
      ("rtol", po::value(&c->rtol)->default_value("1e-8"), "CVODE relative tolerance")
      ("atol", po::value(&c->atol)->default_value("1e-8"), "CVODE absolute tolerance (SI units)");
}

void ApplyTolerances(const CommonInputs& c, vehicle::SimulationOptions* so) {
  so->cvode.rtol = ParseFinite(c.rtol, "--rtol");
  so->cvode.atol = ParseFinite(c.atol, "--atol");
  if (!(so->cvode.rtol > 0.0 && so->cvode.rtol < 1.0)) throw UsageError("--rtol: must be in (0, 1)");
  if (!(so->cvode.atol > 0.0)) throw UsageError("--atol: must be positive");
}

vehicle::SteadyType ParseType(const std::string& s) {
  if (s == "cornering") return vehicle::SteadyType::kCornering;
  if (s == "donut") return vehicle::SteadyType::kDonut;
  if (s == "drifting") return vehicle::SteadyType::kDrifting;
  throw UsageError("--x0-state: '" + s + "' is not one of cornering, donut, drifting, standstill");
}

std::string SidecarJson(const std::string& out) {
  const std::string ext = ".csv";
  if (out.size() > ext.size() && out.compare(out.size() - ext.size(), ext.size(), ext) == 0)
    return out.substr(0, out.size() - ext.size()) + ".json";
  return out + ".json";
}

}  // namespace

int RunSimulate(const std::vector<std::string>& args, std::ostream& os) {
  po::options_description opts("options");
  CommonInputs common;
  std::string x0_text, x0_state, perturb, t_end_text, dt_text, out, eps_text, section;
  opts.add_options()
      ("x0", po::value(&x0_text), "start state v,sigma,omega,Omega_r,Omega_f [m/s, rad/s]")
      ("x0-state", po::value(&x0_state), "start at a steady state: cornering, donut, drifting, or standstill")
      ("perturb", po::value(&perturb), "E (along the leading eigenvector) or dv,dsigma,domega,dOmega_r,dOmega_f")
      ("t-end", po::value(&t_end_text)->required(), "end time [s]")
      ("dt", po::value(&dt_text)->default_value("0.01"), "output step [s]")
      ("standstill-eps", po::value(&eps_text), "tire standstill regularisation [m/s] (default: 1e-3 at standstill, else 0)")
      ("section-omega", po::value(&section), "Poincare section omega = W [rad/s] or 'steady'")
      ("out", po::value(&out)->required(), "output CSV (a JSON beside it)");
  AddCommon(&opts, &common);
  AddModelOptions(&opts);
  po::variables_map vm;
  if (!ParseOptions(args, opts, kSimulateUsage, &vm)) return 0;
  const vehicle::VehicleParams vp = ModelParamsFromOptions(vm);
  if (common.model != "5dof") throw UsageError("--model: only 5dof can be simulated, got '" + common.model + "'");
  const double gamma = ParseFinite(common.gamma_deg, "--gamma-deg") * M_PI / 180.0;
  const double md = ParseFinite(common.md, "--Md");
  vehicle::SimulationOptions so;
  so.t_end = ParseFinite(t_end_text, "--t-end");
  so.dt = ParseFinite(dt_text, "--dt");
  if (!(so.t_end > 0.0)) throw UsageError("--t-end: must be positive, got " + t_end_text);
  if (!(so.dt > 0.0)) throw UsageError("--dt: must be positive, got " + dt_text);
  if (so.t_end / so.dt > 1e7) throw UsageError("--dt: more than 1e7 output rows");
  ApplyTolerances(common, &so);
  if (vm.count("x0") == vm.count("x0-state"))
    throw UsageError("--x0 / --x0-state: give exactly one of them");
  const bool standstill = x0_state == "standstill";
  vehicle::SteadyType type = vehicle::SteadyType::kOther;
  Eigen::VectorXd x0(5);
  if (vm.count("x0")) {
    const std::vector<double> v = ParseList(x0_text, "--x0");
    if (v.size() != 5) throw UsageError("--x0: need 5 comma-separated numbers, got '" + x0_text + "'");
    for (int i = 0; i < 5; ++i) x0[i] = v[static_cast<std::size_t>(i)];
  } else if (standstill) {
    x0.setZero();
  } else {
    type = ParseType(x0_state);
  }
  std::vector<double> dpert;
  if (vm.count("perturb")) {
    dpert = ParseList(perturb, "--perturb");
    if (dpert.size() != 1 && dpert.size() != 5)
      throw UsageError("--perturb: need 1 or 5 comma-separated numbers, got '" + perturb + "'");
    if (dpert.size() == 1 && (vm.count("x0") || standstill))
      throw UsageError("--perturb E (along an eigenvector) needs --x0-state cornering|donut|drifting");
  }
  double section_omega = NAN;
  const bool section_steady = section == "steady";
  if (vm.count("section-omega")) {
    if (section_steady) {
      if (vm.count("x0") || standstill)
        throw UsageError("--section-omega steady: needs --x0-state cornering|donut|drifting");
    } else {
      section_omega = ParseFinite(section, "--section-omega");
    }
  }
  if (vm.count("standstill-eps")) {
    so.standstill_eps = ParseFinite(eps_text, "--standstill-eps");
    if (so.standstill_eps < 0.0) throw UsageError("--standstill-eps: must be >= 0");
  } else if (standstill || (vm.count("x0") && x0.isZero())) {
    so.standstill_eps = vehicle::kStandstillEps;
  }
  CheckOutFile(out);
  const vehicle::SingleTrack5 car(vp);

  nlohmann::json run;
  run["vbif_version"] = "0.1.0";
  run["command"] = "simulate";
  run["model"] = "5dof";
  run["inputs"] = {{"gamma_rad", gamma}, {"Md", md}};
  if (type != vehicle::SteadyType::kOther) {
    const vehicle::SteadyResult sr = vehicle::FindSteadyStates5(car, gamma, md);
    const vehicle::SteadyState* found = nullptr;
    for (const vehicle::SteadyState& s : sr.states)
      if (s.type == type) {
        found = &s;
        break;
      }
    if (!found)
      throw UsageError("--x0-state: no " + x0_state + " steady state at gamma = " +
                       common.gamma_deg + " deg, Md = " + common.md + " N m");
    x0 = found->x;
    run["steady_state"] = SteadyJson(*found, car);
    if (section_steady) section_omega = found->x[2];
    if (dpert.size() == 1) x0 += dpert[0] * LeadingDirection(car, found->x, gamma, md);
  }
  if (dpert.size() == 5)
    for (int i = 0; i < 5; ++i) x0[i] += dpert[static_cast<std::size_t>(i)];
  if (std::isfinite(section_omega)) so.events.push_back(vehicle::YawRateSection(section_omega));
  so.log_switching = true;

  const vehicle::SimulationResult r =
      vehicle::SimulateCar5(car, so, vehicle::MakeSimState(x0), vehicle::ConstantInputs(gamma, md));
  if (r.status == vehicle::SimulationStatus::kUndefinedStart)
    throw UsageError("--x0: " + r.message);
  run["x0"] = Vector(x0);
  run["options"] = {{"t_end", so.t_end}, {"dt", so.dt}, {"rtol", so.cvode.rtol},
                    {"atol", so.cvode.atol}, {"standstill_eps", so.standstill_eps}};
  run["result"] = ResultJson(r);
  run["tires"] = TireJson(car, md);
  if (std::isfinite(section_omega)) {
    const vehicle::PoincarePeriod p = vehicle::DetectPeriod(r, 0);
    run["section_omega"] = section_omega;
    run["period"] = PeriodJson(p);
    Print(os, "Poincare section omega = %.6g: %s", section_omega, p.message.c_str());
    if (p.found) Print(os, ", period %.6g s (last in [%.6g, %.6g] s)", p.period, p.t_start, p.t_end);
    Print(os, "\n");
  }
  WriteFileAtomic(out, TrajectoryCsv(car, r));
  WriteFileAtomic(SidecarJson(out), run.dump(2) + "\n");
  Print(os, "%s: t = %.6g s, %zu rows, %ld steps, %.1f ms -> %s\n", vehicle::ToString(r.status),
        r.t, r.rows.size(), r.num_steps, 1e3 * r.wall_time, out.c_str());
  if (!r.ok()) throw NumericalError(r.message + " (partial trajectory written to " + out + ")");
  return 0;
}

int RunPhasePortrait(const std::vector<std::string>& args, std::ostream& os) {
  po::options_description opts("options");
  CommonInputs common;
  std::string beta_range = "-0.6:0.6", omega_range = "-1.5:1.5", speed, t_end_text, dt_text,
              orbit_t_end = "0", orbit_dt = "0.01", out;
  int grid = 5, orbit_periods = 3;
  opts.add_options()
      ("grid", po::value(&grid)->default_value(5), "initial conditions per axis (1..50)")
      ("beta-range", po::value(&beta_range)->default_value("-0.6:0.6"), "arctan(sigma/v) range [rad]")
      ("omega-range", po::value(&omega_range)->default_value("-1.5:1.5"), "yaw-rate range [rad/s]")
      ("speed", po::value(&speed), "speed |v_G| of the initial conditions [m/s] (default: first steady state's)")
      ("t-end", po::value(&t_end_text)->required(), "end time of each trajectory [s]")
      ("dt", po::value(&dt_text)->default_value("0.05"), "output step [s]")
      ("orbit-t-end", po::value(&orbit_t_end)->default_value("0"), "length of the attractor run [s] (0: none)")
      ("orbit-dt", po::value(&orbit_dt)->default_value("0.01"), "output step of the attractor run [s]")
      ("orbit-periods", po::value(&orbit_periods)->default_value(3), "periods of the attractor kept in orbit.csv")
      ("out", po::value(&out)->required(), "run folder (created if missing)");
  AddCommon(&opts, &common);
  AddModelOptions(&opts);
  po::variables_map vm;
  if (!ParseOptions(args, opts, kPortraitUsage, &vm)) return 0;
  const vehicle::VehicleParams vp = ModelParamsFromOptions(vm);
  if (common.model != "5dof") throw UsageError("--model: only 5dof can be simulated, got '" + common.model + "'");
  const double gamma = ParseFinite(common.gamma_deg, "--gamma-deg") * M_PI / 180.0;
  const double md = ParseFinite(common.md, "--Md");
  if (grid < 1 || grid > 50) throw UsageError("--grid: must be in 1..50");
  if (orbit_periods < 1 || orbit_periods > 100) throw UsageError("--orbit-periods: must be in 1..100");
  const auto [b_lo, b_hi] = ParseInterval(beta_range, "--beta-range");
  const auto [w_lo, w_hi] = ParseInterval(omega_range, "--omega-range");
  if (b_lo <= -M_PI_2 || b_hi >= M_PI_2) throw UsageError("--beta-range: must lie inside (-pi/2, pi/2)");
  vehicle::SimulationOptions so;
  so.t_end = ParseFinite(t_end_text, "--t-end");
  so.dt = ParseFinite(dt_text, "--dt");
  if (!(so.t_end > 0.0)) throw UsageError("--t-end: must be positive, got " + t_end_text);
  if (!(so.dt > 0.0)) throw UsageError("--dt: must be positive, got " + dt_text);
  if (so.t_end / so.dt > 1e6) throw UsageError("--dt: more than 1e6 rows per trajectory");
  ApplyTolerances(common, &so);
  double v_speed = NAN;
  if (vm.count("speed")) {
    v_speed = ParseFinite(speed, "--speed");
    if (!(v_speed > 0.0)) throw UsageError("--speed: must be positive, got " + speed);
  }
  const double t_orbit = ParseFinite(orbit_t_end, "--orbit-t-end");
  const double dt_orbit = ParseFinite(orbit_dt, "--orbit-dt");
  if (t_orbit < 0.0) throw UsageError("--orbit-t-end: must be >= 0");
  if (!(dt_orbit > 0.0)) throw UsageError("--orbit-dt: must be positive");
  if (t_orbit / dt_orbit > 1e7) throw UsageError("--orbit-dt: more than 1e7 rows");
  MakeOutputFolder(out);

  const auto wall0 = std::chrono::steady_clock::now();
  const vehicle::SingleTrack5 car(vp);
  const vehicle::SteadyResult sr = vehicle::FindSteadyStates5(car, gamma, md);
  nlohmann::json steady = nlohmann::json::array();
  for (const vehicle::SteadyState& s : sr.states) steady.push_back(SteadyJson(s, car));
  WriteFileAtomic(out + "/steady_states.json",
                  nlohmann::json{{"gamma_rad", gamma}, {"Md", md}, {"status", sr.message},
                                 {"states", steady}}.dump(2) + "\n");
  if (!std::isfinite(v_speed)) {
    if (sr.states.empty()) throw NumericalError("no steady state found: give --speed");
    v_speed = std::hypot(sr.states[0].x[0], sr.states[0].x[1]);
  }

  // The grid: v = V cos(beta), sigma = V sin(beta), wheels rolling freely.
  std::ostringstream csv;
  csv << "id,t [s],beta [rad],v [m/s],sigma [m/s],omega [rad/s],Omega_r [rad/s],Omega_f [rad/s],"
         "x [m],y [m],psi [rad]\n";
  nlohmann::json trajs = nlohmann::json::array();
  const double cg = std::cos(gamma), sg = std::sin(gamma);
  int id = 0;
  for (int i = 0; i < grid; ++i) {
    for (int j = 0; j < grid; ++j, ++id) {
      const double beta = grid == 1 ? 0.5 * (b_lo + b_hi) : b_lo + (b_hi - b_lo) * i / (grid - 1);
      const double omega = grid == 1 ? 0.5 * (w_lo + w_hi) : w_lo + (w_hi - w_lo) * j / (grid - 1);
      Eigen::VectorXd x0(5);
      x0[0] = v_speed * std::cos(beta);
      x0[1] = v_speed * std::sin(beta);
      x0[2] = omega;
      x0[3] = x0[0] / vp.r;                                   // S_x,r = 0 (eq 11)
      x0[4] = (x0[0] * cg + (x0[1] + vp.q * omega) * sg) / vp.r;  // S_x,f = 0 (eq 13)
      const vehicle::SimulationResult r = vehicle::SimulateCar5(
          car, so, vehicle::MakeSimState(x0), vehicle::ConstantInputs(gamma, md));
      for (const vehicle::SimulationRow& row : r.rows) {
        // The paper's coordinate arctan(sigma/v), in (-pi/2, pi/2) also when the car
        // rolls backwards (v < 0); null at v = 0.
        csv << id << "," << Num(row.t) << ","
            << Num(std::atan(row.s[vehicle::kSimSigma] / row.s[vehicle::kSimV]));
        for (int k = 3; k < 8; ++k) csv << "," << Num(row.s[k]);
        for (int k = 0; k < 3; ++k) csv << "," << Num(row.s[k]);
        csv << "\n";
      }
      trajs.push_back({{"id", id}, {"beta0", beta}, {"omega0", omega}, {"x0", Vector(x0)},
                       {"status", vehicle::ToString(r.status)}, {"message", r.message},
                       {"t_reached", r.t}});
    }
  }
  WriteFileAtomic(out + "/trajectories.csv", csv.str());

  nlohmann::json run;
  run["vbif_version"] = "0.1.0";
  run["command"] = "phase-portrait";
  run["model"] = "5dof";
  run["inputs"] = {{"gamma_rad", gamma}, {"Md", md}};
  run["grid"] = {{"n", grid}, {"beta_range", {b_lo, b_hi}}, {"omega_range", {w_lo, w_hi}},
                 {"speed", v_speed}, {"wheels", "free rolling (S_x = 0)"}};
  run["options"] = {{"t_end", so.t_end}, {"dt", so.dt}, {"rtol", so.cvode.rtol}, {"atol", so.cvode.atol}};
  run["trajectories"] = trajs;
  run["tires"] = TireJson(car, md);

  // The attractor: from the most unstable steady state, perturbed.
  if (t_orbit > 0.0) {
    // Prefer a cornering or donut state: the orbits of Figs 9-10 surround it
    // (they are born at its Hopf point), so its yaw rate is a section they
    // cross; the drifting state's (omega < 0) may not be.
    const vehicle::SteadyState* ref = nullptr;
    for (int pass = 0; pass < 2 && !ref; ++pass)
      for (const vehicle::SteadyState& s : sr.states)
        if (s.n_unstable > 0 && (pass == 1 || s.type != vehicle::SteadyType::kDrifting) &&
            (!ref || s.eigenvalues[0].real() > ref->eigenvalues[0].real()))
          ref = &s;
    if (!ref) {
      run["orbit"] = {{"found", false}, {"message", "no unstable steady state to start from"}};
    } else {
      vehicle::SimulationOptions oo = so;
      oo.t_end = t_orbit;
      oo.dt = dt_orbit;
      oo.log_switching = true;
      oo.events = {vehicle::YawRateSection(ref->x[2])};
      const Eigen::VectorXd x0 = ref->x + 1e-3 * ref->x.norm() * LeadingDirection(car, ref->x, gamma, md);
      const vehicle::SimulationResult r = vehicle::SimulateCar5(
          car, oo, vehicle::MakeSimState(x0), vehicle::ConstantInputs(gamma, md));
      const vehicle::PoincarePeriod p = vehicle::DetectPeriod(r, 0);
      nlohmann::json oj = PeriodJson(p);
      oj["start_from"] = SteadyJson(*ref, car);
      oj["section_omega"] = ref->x[2];
      oj["run"] = ResultJson(r);
      oj["run"].erase("events");
      oj["periods_kept"] = orbit_periods;
      const double t_from = p.found ? p.t_end - orbit_periods * p.period : r.t - 0.1 * t_orbit;
      oj["t_from"] = t_from;
      run["orbit"] = oj;
      WriteFileAtomic(out + "/orbit.csv", TrajectoryCsv(car, r, t_from));
      Print(os, "attractor from the %s state: %s", vehicle::ToString(ref->type), p.message.c_str());
      if (p.found) Print(os, ", period %.6g s", p.period);
      Print(os, "\n");
    }
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  run["wall_time_s"] = seconds;
  WriteFileAtomic(out + "/run.json", run.dump(2) + "\n");
  int failed = 0;
  for (const auto& t : trajs) failed += t["status"] != "success";
  Print(os, "%zu steady state(s), %d trajectories (%d not to t_end), %.1f s -> %s/\n",
        sr.states.size(), grid * grid, failed, seconds, out.c_str());
  return 0;
}

}  // namespace vbif::cli
