// vbif steady: every steady state in a box, with stability and type.
#include <cmath>
#include <iomanip>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cli.h"
#include "json_util.h"
#include "model_options.h"
#include "vbif/vehicle/steady_state.h"

namespace po = boost::program_options;

namespace vbif::cli {
namespace {

const char* kUsage =
    "usage: vbif steady --model 5dof --gamma-deg G --Md M [--box SPEC] [--json]\n"
    "       vbif steady --model 2.5dof --gamma-deg G --v V [--box SPEC] [--json]\n"
    "\n"
    "Finds every steady state in the box with the multi-dimensional bisection\n"
    "method (no initial guess), polishes each with Newton, and prints it with its\n"
    "eigenvalues, number of unstable eigenvalues and type (cornering, donut,\n"
    "drifting, other; Section 4.1 of the paper).\n"
    "\n"
    "--box takes NAME=LO:HI pairs separated by commas. 5-DoF names: v [m/s],\n"
    "sigma [m/s], omega [rad/s] and Sx_r (rear longitudinal slip, the fourth\n"
    "search coordinate); defaults v=0.5:40,sigma=-15:15,omega=-4:4 and\n"
    "Sx_r=-0.02:0.99 for Md >= 0 (-10:0.02 for Md < 0). 2.5-DoF names: sigma,\n"
    "omega; defaults sigma=-15:15,omega=-4:4.";

std::vector<vehicle::BoxRange> ParseBox(const std::string& spec) {
  std::vector<vehicle::BoxRange> out;
  std::stringstream ss(spec);
  std::string item;
  while (std::getline(ss, item, ',')) {
    const auto eq = item.find('=');
    const auto colon = item.find(':', eq == std::string::npos ? 0 : eq);
    if (eq == std::string::npos || colon == std::string::npos || eq == 0)
      throw UsageError("--box: '" + item + "' is not NAME=LO:HI");
    vehicle::BoxRange r;
    r.name = item.substr(0, eq);
    r.lower = ParseFinite(item.substr(eq + 1, colon - eq - 1), "--box " + r.name + " lower");
    r.upper = ParseFinite(item.substr(colon + 1), "--box " + r.name + " upper");
    out.push_back(r);
  }
  if (out.empty()) throw UsageError("--box: empty box specification");
  return out;
}

}  // namespace

int RunSteady(const std::vector<std::string>& args, std::ostream& os) {
  po::options_description opts("options");
  std::string model, gamma_deg, md, v, box;
  int grid = 0, depth = 3;
  opts.add_options()
      ("model", po::value(&model)->default_value("5dof"), "5dof or 2.5dof")
      ("gamma-deg", po::value(&gamma_deg)->required(), "steering angle gamma [deg]")
      ("Md", po::value(&md), "driving torque M_d [N m] (5dof)")
      ("v", po::value(&v), "longitudinal speed [m/s] (2.5dof)")
      ("box", po::value(&box), "search box, NAME=LO:HI,... (see above)")
      ("grid", po::value(&grid)->default_value(0), "initial MDBM grid points per dimension (0: default)")
      ("depth", po::value(&depth)->default_value(3), "MDBM refinement depth")
      ("polish", po::value<std::string>()->default_value("native"),
       "Newton polish of the MDBM candidates: native or kinsol")
      ("json", "print one JSON object");
  AddModelOptions(&opts);
  po::variables_map vm;
  if (!ParseOptions(args, opts, kUsage, &vm)) return 0;
  const vehicle::VehicleParams vp = ModelParamsFromOptions(vm);
  const double gamma = ParseFinite(gamma_deg, "--gamma-deg") * M_PI / 180.0;
  vehicle::SteadyOptions so;
  if (vm.count("box")) so.box = ParseBox(box);
  if (grid < 0 || grid == 1 || grid > 200) throw UsageError("--grid: must be 0 or 2..200");
  if (depth < 0 || depth > 12) throw UsageError("--depth: must be in 0..12");
  so.grid = grid;
  so.depth = depth;
  const std::string polish = vm["polish"].as<std::string>();
  if (polish == "kinsol") so.polisher = vehicle::Polisher::kKinsol;
  else if (polish != "native") throw UsageError("--polish: '" + polish + "' is not native or kinsol");
  const bool json = vm.count("json") > 0;

  nlohmann::json out;
  vehicle::SteadyResult res;
  bool five = false;
  if (model == "5dof") {
    if (!vm.count("Md")) throw UsageError("--Md is required for --model 5dof");
    if (vm.count("v")) throw UsageError("--v is a 2.5dof input; the 5dof model takes --Md");
    const double mdv = ParseFinite(md, "--Md");
    const vehicle::SingleTrack5 car(vp);
    res = vehicle::FindSteadyStates5(car, gamma, mdv, so);
    out["model"] = "5dof";
    out["inputs"] = {{"gamma_rad", gamma}, {"Md_Nm", mdv}};
    five = true;
  } else if (model == "2.5dof") {
    if (!vm.count("v")) throw UsageError("--v is required for --model 2.5dof");
    if (vm.count("Md")) throw UsageError("--Md is a 5dof input; the 2.5dof model takes --v");
    const double vv = ParseFinite(v, "--v");
    if (!(vv > 0.0)) throw UsageError("--v: must be positive, got " + v);
    const vehicle::SingleTrack25 car(vp);
    res = vehicle::FindSteadyStates25(car, gamma, vv, so);
    out["model"] = "2.5dof";
    out["inputs"] = {{"gamma_rad", gamma}, {"v_mps", vv}};
  } else {
    throw UsageError("--model: '" + model + "' is not one of 5dof, 2.5dof");
  }
  if (res.status != vehicle::SteadyStatus::kOk) throw NumericalError(res.message);

  nlohmann::json states = nlohmann::json::array();
  for (const auto& s : res.states) {
    nlohmann::json j;
    if (five) {
      j["v"] = s.x[0];
      j["sigma"] = s.x[1];
      j["omega"] = s.x[2];
      j["Omega_r"] = s.x[3];
      j["Omega_f"] = s.x[4];
      j["Sx_r"] = s.Sx_r;
      j["Sy_r"] = s.Sy_r;
      j["Sx_f"] = s.Sx_f;
      j["Sy_f"] = s.Sy_f;
    } else {
      j["sigma"] = s.x[0];
      j["omega"] = s.x[1];
    }
    j["saturated_rear"] = s.saturated_rear;
    j["saturated_front"] = s.saturated_front;
    j["eigenvalues"] = JsonComplexes(s.eigenvalues);
    j["n_unstable"] = s.n_unstable;
    j["type"] = vehicle::ToString(s.type);
    states.push_back(j);
  }
  out["states"] = states;

  if (json) {
    os << out.dump(2) << "\n";
    return 0;
  }
  os << (five ? "5-DoF" : "2.5-DoF") << " steady states at gamma = " << gamma_deg
            << " deg, " << (five ? "Md = " + md + " N m" : "v = " + v + " m/s") << ": "
            << res.states.size() << " found (" << res.evaluations << " MDBM evaluations, "
            << std::fixed << std::setprecision(1) << res.seconds * 1e3 << " ms)\n";
  os << std::setprecision(4);
  for (size_t i = 0; i < res.states.size(); ++i) {
    const auto& s = res.states[i];
    os << "\n[" << i + 1 << "] " << vehicle::ToString(s.type) << ", "
              << (s.n_unstable == 0
                      ? std::string("stable")
                      : "unstable (" + std::to_string(s.n_unstable) + " unstable eigenvalue" +
                            (s.n_unstable > 1 ? "s)" : ")"))
              << "\n    ";
    if (five) {
      os << "v = " << s.x[0] << " m/s, sigma = " << s.x[1] << " m/s, omega = " << s.x[2]
                << " rad/s, Omega_r = " << s.x[3] << " rad/s, Omega_f = " << s.x[4] << " rad/s\n"
                << "    Sx_r = " << s.Sx_r << ", Sy_r = " << s.Sy_r << ", Sx_f = " << s.Sx_f
                << ", Sy_f = " << s.Sy_f;
    } else {
      os << "sigma = " << s.x[0] << " m/s, omega = " << s.x[1] << " rad/s, "
                << "alpha_r = " << std::atan(s.Sy_r) * 180 / M_PI
                << " deg, alpha_f = " << std::atan(s.Sy_f) * 180 / M_PI << " deg";
    }
    os << "\n    rear " << (s.saturated_rear ? "saturated" : "adhering") << ", front "
              << (s.saturated_front ? "saturated" : "adhering") << "\n    eigenvalues:";
    for (int k = 0; k < s.eigenvalues.size(); ++k) {
      const auto z = s.eigenvalues[k];
      os << " " << z.real() << (z.imag() >= 0 ? "+" : "-") << std::abs(z.imag()) << "i";
    }
    os << "\n";
  }
  return 0;
}

}  // namespace vbif::cli
