// vbif hopf-curve: the Hopf curve of the 5-DoF car in the (Md, gamma) plane
// (Fig 9(a)), started from the Hopf point of an Md-study, with its
// generalized Hopf (GH) points, exported to a run folder.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cli.h"
#include "model_options.h"
#include "vbif/continuation/hopf_curve.h"
#include "vbif/vehicle/branches.h"

namespace po = boost::program_options;

namespace vbif::cli {
namespace {

const char* kUsage =
    "usage: vbif hopf-curve --model 5dof --gamma-deg-range LO:HI --out DIR\n"
    "\n"
    "Finds the Hopf point of the cornering branch at the middle of the steering\n"
    "range (an Md-study from 1 to 900 N m, as vbif continue), then continues it\n"
    "in (Md, gamma) by pseudo-arclength on the standard Hopf system in both\n"
    "directions up to the ends of the range, with the first Lyapunov coefficient\n"
    "l1 at every point; a sign change of l1 is a generalized Hopf (GH) point,\n"
    "located. Writes DIR/hopf_curve.csv (one row per point, ordered along the curve),\n"
    "DIR/special_points.json (GH, BT and EP points) and DIR/run.json. A curve that\n"
    "reaches a Bogdanov-Takens point (omega -> 0) ends there.";

nlohmann::json Point(const HopfCurvePoint& p, const std::vector<VariableInfo>& states) {
  nlohmann::json state = nlohmann::json::object();
  for (size_t i = 0; i < states.size(); ++i) state[states[i].name] = p.x[Eigen::Index(i)];
  return state;
}

}  // namespace

int RunHopfCurve(const std::vector<std::string>& args, std::ostream& os) {
  po::options_description opts("options");
  std::string model, range, out;
  opts.add_options()
      ("model", po::value(&model)->default_value("5dof"), "5dof (the 2.5-DoF model has no Hopf points in v here)")
      ("gamma-deg-range", po::value(&range)->required(), "steering range LO:HI [deg]")
      ("out", po::value(&out)->required(), "run folder (created if missing)");
  AddModelOptions(&opts);
  po::variables_map vm;
  if (!ParseOptions(args, opts, kUsage, &vm)) return 0;
  if (model != "5dof") throw UsageError("--model: hopf-curve supports 5dof (got '" + model + "')");
  const auto [lo, hi] = ParseInterval(range, "--gamma-deg-range");
  const vehicle::VehicleParams vp = ModelParamsFromOptions(vm);
  MakeOutputFolder(out);

  const auto t0 = std::chrono::steady_clock::now();
  const double deg = M_PI / 180.0;
  const double gamma_mid = 0.5 * (lo + hi) * deg;
  const vehicle::SingleTrack5 car(vp);
  const VectorField vf = MakeVectorField(car);
  const vehicle::BranchStudyResult study =
      vehicle::ContinueSteadyStates5(car, gamma_mid, vehicle::DefaultStudy5());
  const SpecialPoint* hb = nullptr;
  for (const auto& run : study.seeded.runs)
    for (const auto& sp : run.result.branch.special_points)
      if (sp.type == PointType::kHopf && sp.status == SpecialPointStatus::kConverged && !hb) hb = &sp;
  if (!hb) {
    std::ostringstream os;
    os << "no Hopf point on the Md-branches at gamma = " << 0.5 * (lo + hi) << " deg";
    throw NumericalError(os.str());
  }
  const HopfResult start = LocateHopf(vf, hb->point.x, hb->point.params, vehicle::SingleTrack5::kMd);
  if (start.status != HopfStatus::kConverged) throw NumericalError("Hopf start: " + start.message);

  HopfCurveOptions o;
  o.pb_min = lo * deg;
  o.pb_max = hi * deg;
  // Unscaled arclength, dominated by Md [N m] and the wheel speeds [rad/s].
  o.ds = 1.0;
  o.ds_min = 1e-6;
  o.ds_max = 10.0;
  o.max_steps = 2000;
  std::vector<HopfCurvePoint> pts;
  std::vector<HopfCurveSpecialPoint> specials;
  nlohmann::json ends = nlohmann::json::array();
  for (int dir : {-1, 1}) {
    o.direction = dir;
    const HopfCurveResult r = ContinueHopfCurve(vf, start, vehicle::SingleTrack5::kMd,
                                                vehicle::SingleTrack5::kGamma, o);
    ends.push_back({{"direction", dir}, {"status", ToString(r.status)}, {"message", r.message}});
    if (r.points.empty()) continue;
    if (dir < 0) pts.assign(r.points.rbegin(), r.points.rend());
    else pts.insert(pts.end(), r.points.begin() + (pts.empty() ? 0 : 1), r.points.end());
    for (const auto& sp : r.special_points) specials.push_back(sp);
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  const auto states = car.States();
  std::ostringstream csv;
  csv.precision(17);
  csv << "step,gamma [rad],Md [N m]";
  for (const auto& s : states) csv << "," << s.name << " [" << s.unit << "]";
  csv << ",hopf_frequency [rad/s],l1,criticality\n";
  for (size_t i = 0; i < pts.size(); ++i) {
    const HopfCurvePoint& p = pts[i];
    csv << i << "," << p.params[0] << "," << p.params[1];
    for (Eigen::Index k = 0; k < p.x.size(); ++k) csv << "," << p.x[k];
    csv << "," << p.omega << ",";
    if (p.l1_ok) csv << p.l1 << "," << (p.l1 < 0 ? "super" : "sub");
    else csv << "nan,unknown";
    csv << "\n";
  }
  WriteFileAtomic(out + "/hopf_curve.csv", csv.str());

  nlohmann::json sps = nlohmann::json::array();
  for (const auto& sp : specials) {
    nlohmann::json j;
    j["branch"] = 1;
    j["type"] = ToString(sp.type);  // GH, BT or EP
    j["params"] = {{"gamma", sp.point.params[0]}, {"Md", sp.point.params[1]}};
    j["state"] = Point(sp.point, states);
    j["eigenvalues"] = nlohmann::json::array();
    j["data"] = {{"omega", sp.point.omega}};
    if (sp.point.l1_ok) j["data"]["l1"] = sp.point.l1;
    j["bracket"] = {sp.point.params[0], sp.point.params[0]};
    j["status"] = sp.converged || sp.type == HopfCurveSpecialType::kEndPoint ? "converged" : "guess";
    if (!sp.message.empty()) j["message"] = sp.message;
    sps.push_back(j);
  }
  WriteFileAtomic(out + "/special_points.json", sps.dump(2) + "\n");
  nlohmann::json run;
  run["vbif_version"] = "0.1.0";
  run["command"] = "hopf-curve";
  run["model"] = model;
  run["inputs"] = {{"gamma_min_rad", lo * deg}, {"gamma_max_rad", hi * deg},
                   {"start_gamma_rad", gamma_mid}, {"start_Md_Nm", start.param_value}};
  run["options"] = {{"ds", o.ds}, {"ds_min", o.ds_min}, {"ds_max", o.ds_max},
                    {"max_steps", o.max_steps}, {"richardson_l1", o.richardson_l1}};
  nlohmann::json params = nlohmann::json::object();
  for (const auto& [name, value] : vehicle::ListParams(vp)) params[name] = value;
  run["parameters"] = params;
  run["ends"] = ends;
  run["points"] = pts.size();
  run["wall_time_s"] = seconds;
  WriteFileAtomic(out + "/run.json", run.dump(2) + "\n");

  double g_lo = 0.0, g_hi = 0.0;
  for (size_t i = 0; i < pts.size(); ++i) {
    g_lo = i ? std::min(g_lo, pts[i].params[0]) : pts[i].params[0];
    g_hi = i ? std::max(g_hi, pts[i].params[0]) : pts[i].params[0];
  }
  Print(os, "Hopf curve: %zu points, gamma %.3f..%.3f deg, %.1f ms -> %s/\n", pts.size(),
        g_lo / deg, g_hi / deg, 1e3 * seconds, out.c_str());
  for (const auto& sp : specials) {
    if (sp.type == HopfCurveSpecialType::kEndPoint) continue;
    Print(os, "  %-4s gamma = %.6f deg, Md = %.6f N m, omega = %.6f rad/s%s\n", ToString(sp.type),
          sp.point.params[0] / deg, sp.point.params[1], sp.point.omega,
          sp.converged ? "" : "  [not converged]");
  }
  return 0;
}

}  // namespace vbif::cli
