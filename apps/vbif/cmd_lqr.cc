// vbif lqr: the LQR state-feedback gain at a steady state of the 5-DoF car
// (eqs 36-41): the state by MDBM, the exact linearisation A, B, the Riccati
// solution and the closed-loop eigenvalues.
#include <cmath>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cli.h"
#include "json_util.h"
#include "model_options.h"
#include "vbif/vehicle/control.h"
#include "vbif/vehicle/steady_state.h"

namespace po = boost::program_options;

namespace vbif::cli {
namespace {

const char* kUsage =
    "usage: vbif lqr --model 5dof --gamma-deg G --Md M --state drifting|donut|cornering [--json]\n"
    "\n"
    "Finds the steady state of the given type at (gamma, Md) by MDBM (as vbif\n"
    "steady), linearises the car there exactly, x~' = A x~ + B u~ with u = (gamma,\n"
    "Md) (gamma in rad, Md in N m), and solves the LQR problem (36) with the\n"
    "weights Q = diag(--q), R = diag(--r) (defaults eq (37): Q = I, R = I/2) for\n"
    "the gain K = -R^-1 B^T P of the controller u = u* + K (x - x*) (42). K has\n"
    "rows (gamma, Md) and columns (v, sigma, omega, Omega_r, Omega_f). A state whose\n"
    "linearisation is not stabilizable, or a Riccati solve that fails its checks\n"
    "(residual, Hurwitz closed loop), is an error (exit 1), not a gain.";

// Positive diagonal weights "a,b,..." (n of them).
Eigen::MatrixXd Diagonal(const std::string& text, int n, const std::string& flag) {
  const std::vector<double> v = ParseList(text, flag);
  if (static_cast<int>(v.size()) != n)
    throw UsageError(flag + ": expected " + std::to_string(n) + " comma-separated weights, got '" +
                     text + "'");
  Eigen::MatrixXd m = Eigen::MatrixXd::Zero(n, n);
  for (int i = 0; i < n; ++i) {
    if (!(v[i] > 0.0)) throw UsageError(flag + ": weights must be positive, got '" + text + "'");
    m(i, i) = v[i];
  }
  return m;
}

void PrintMatrix(std::ostream& os, const char* name, const Eigen::MatrixXd& m) {
  Print(os, "%s =\n", name);
  for (int i = 0; i < m.rows(); ++i) {
    for (int j = 0; j < m.cols(); ++j) Print(os, " %12.5g", m(i, j));
    Print(os, "\n");
  }
}

}  // namespace

int RunLqr(const std::vector<std::string>& args, std::ostream& os) {
  po::options_description opts("options");
  std::string model, gamma_deg, md, state, q_text, r_text;
  opts.add_options()
      ("model", po::value(&model)->default_value("5dof"), "5dof")
      ("gamma-deg", po::value(&gamma_deg)->required(), "steering angle gamma [deg]")
      ("Md", po::value(&md)->required(), "driving torque M_d [N m]")
      ("state", po::value(&state)->required(), "the steady state: drifting, donut or cornering")
      ("q", po::value(&q_text)->default_value("1,1,1,1,1"), "diagonal of Q (5 weights)")
      ("r", po::value(&r_text)->default_value("0.5,0.5"), "diagonal of R (2 weights)")
      ("json", "print one JSON object");
  AddModelOptions(&opts);
  po::variables_map vm;
  if (!ParseOptions(args, opts, kUsage, &vm)) return 0;
  if (model != "5dof") throw UsageError("--model: lqr supports 5dof (got '" + model + "')");
  const vehicle::VehicleParams vp = ModelParamsFromOptions(vm);
  const double gamma = ParseFinite(gamma_deg, "--gamma-deg") * M_PI / 180.0;
  const double mdv = ParseFinite(md, "--Md");
  vehicle::SteadyType type;
  if (state == "drifting") type = vehicle::SteadyType::kDrifting;
  else if (state == "donut") type = vehicle::SteadyType::kDonut;
  else if (state == "cornering") type = vehicle::SteadyType::kCornering;
  else throw UsageError("--state: '" + state + "' is not drifting, donut or cornering");
  const Eigen::MatrixXd q = Diagonal(q_text, 5, "--q");
  const Eigen::MatrixXd r = Diagonal(r_text, 2, "--r");

  const vehicle::SingleTrack5 car(vp);
  const vehicle::SteadyResult found = vehicle::FindSteadyStates5(car, gamma, mdv);
  if (found.status != vehicle::SteadyStatus::kOk) throw NumericalError(found.message);
  std::vector<const vehicle::SteadyState*> matches;
  for (const auto& s : found.states)
    if (s.type == type) matches.push_back(&s);
  std::ostringstream where;
  where << "at gamma = " << gamma_deg << " deg, Md = " << md << " N m";
  if (matches.empty())
    throw NumericalError("no " + state + " steady state " + where.str() + " (vbif steady lists " +
                         std::to_string(found.states.size()) + " state(s) there)");
  if (matches.size() > 1)
    throw NumericalError(std::to_string(matches.size()) + " " + state + " steady states " +
                         where.str() + ": ambiguous");
  const vehicle::SteadyState& s = *matches[0];
  const vehicle::LqrDesign5 d = vehicle::DesignLqr5(car, s.x, gamma, mdv, q, r);
  if (d.care.status != CareStatus::kOk)
    throw NumericalError("LQR " + std::string(ToString(d.care.status)) + ": " + d.care.message);

  const char* names[] = {"v", "sigma", "omega", "Omega_r", "Omega_f"};
  nlohmann::json st = nlohmann::json::object();
  for (int i = 0; i < 5; ++i) st[names[i]] = s.x[i];
  nlohmann::json out;
  out["model"] = "5dof";
  out["type"] = state;
  out["state"] = st;
  out["inputs"] = {{"gamma", gamma}, {"Md", mdv}};
  out["open_loop_eigenvalues"] = JsonComplexes(s.eigenvalues);
  out["A"] = JsonRows(d.lin.a);
  out["B"] = JsonRows(d.lin.b);
  out["Q"] = JsonRows(q);
  out["R"] = JsonRows(r);
  out["P"] = JsonRows(d.care.p);
  out["K"] = JsonRows(d.care.k);
  out["closed_loop_eigenvalues"] = JsonComplexes(d.care.closed_loop_eigenvalues);
  out["riccati_relative_residual"] = d.care.residual;
  out["controllability_singular_values"] =
      std::vector<double>(d.care.controllability.singular_values.data(),
                          d.care.controllability.singular_values.data() +
                              d.care.controllability.singular_values.size());
  out["controllable"] = d.care.controllability.controllable;
  if (vm.count("json")) {
    os << out.dump(2) << "\n";
    return 0;
  }
  Print(os, "%s steady state at gamma = %s deg, Md = %s N m:\n", state.c_str(), gamma_deg.c_str(),
        md.c_str());
  Print(os, "  v = %.6g m/s, sigma = %.6g m/s, omega = %.6g rad/s, Omega_r = %.6g rad/s, "
        "Omega_f = %.6g rad/s\n", s.x[0], s.x[1], s.x[2], s.x[3], s.x[4]);
  Print(os, "  open-loop eigenvalues:");
  for (int i = 0; i < s.eigenvalues.size(); ++i)
    Print(os, " %.5g%+.5gi", s.eigenvalues[i].real(), s.eigenvalues[i].imag());
  Print(os, "\n");
  PrintMatrix(os, "A (rows and columns v, sigma, omega, Omega_r, Omega_f)", d.lin.a);
  PrintMatrix(os, "B (columns gamma [rad], Md [N m])", d.lin.b);
  PrintMatrix(os, "K (rows gamma, Md)", d.care.k);
  Print(os, "closed-loop eigenvalues:");
  for (int i = 0; i < d.care.closed_loop_eigenvalues.size(); ++i)
    Print(os, " %.5g%+.5gi", d.care.closed_loop_eigenvalues[i].real(),
          d.care.closed_loop_eigenvalues[i].imag());
  Print(os, "\nRiccati relative residual %.2e; controllability matrix rank %d of 5\n",
        d.care.residual, d.care.controllability.rank);
  return 0;
}

}  // namespace vbif::cli
