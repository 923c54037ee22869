// vbif fold-curve: the fold (LP) curves of the 5-DoF car in the (Md, gamma)
// plane, started from the LP points of an Md-study at the middle of the
// steering range, with their Bogdanov-Takens (BT) and cusp (CP) points,
// exported to a run folder.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cli.h"
#include "model_options.h"
#include "vbif/continuation/fold_curve.h"
#include "vbif/vehicle/branches.h"

namespace po = boost::program_options;

namespace vbif::cli {
namespace {

const char* kUsage =
    "usage: vbif fold-curve --model 5dof --gamma-deg-range LO:HI --out DIR\n"
    "\n"
    "Finds the fold (LP) points of the steady-state branches at the middle of the\n"
    "steering range (an Md-study from 1 to 900 N m, as vbif continue), then\n"
    "continues each in (Md, gamma) by pseudo-arclength on the minimally augmented\n"
    "fold system, in both directions up to the ends of the range (or a stop).\n"
    "Bogdanov-Takens (BT: w^T v = 0) and cusp (CP: the fold coefficient a = 0)\n"
    "points are detected and located on the way. A fold whose curve passes\n"
    "through an LP already followed (through a cusp, both folds are one curve) is\n"
    "not followed again. Writes DIR/fold_curve-<k>.csv (one row per point, ordered\n"
    "along the curve), DIR/special_points.json (BT, CP and EP points) and\n"
    "DIR/run.json.";

constexpr double kDeg = M_PI / 180.0;

// A JSON number, or null if not finite.
nlohmann::json J(double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(nullptr); }

nlohmann::json StateJson(const Eigen::VectorXd& x, const std::vector<VariableInfo>& states) {
  nlohmann::json state = nlohmann::json::object();
  for (size_t i = 0; i < states.size(); ++i) state[states[i].name] = J(x[Eigen::Index(i)]);
  return state;
}

nlohmann::json Pairs(const Eigen::VectorXcd& z) {
  nlohmann::json a = nlohmann::json::array();
  for (Eigen::Index i = 0; i < z.size(); ++i) a.push_back({J(z[i].real()), J(z[i].imag())});
  return a;
}

// One row of a fold-curve table: a continuation point or a located special point.
struct Row {
  int step = 0;
  const char* type = "RG";
  FoldCurvePoint point;
};

// The rows of one run in its order: each accepted point, then the special
// points located after it (in the step to the next point); EP on the last.
std::vector<Row> RowsOf(const FoldCurveResult& r, int sign) {
  std::vector<Row> rows;
  for (size_t i = 0; i < r.points.size(); ++i) {
    Row row;
    row.step = sign * static_cast<int>(i);
    row.type = (i > 0 && i + 1 == r.points.size())
                   ? (r.status == FoldCurveStatus::kEscaped ? "SING" : "EP")
                   : "RG";
    row.point = r.points[i];
    rows.push_back(row);
    for (const auto& sp : r.special_points) {
      if (sp.type == FoldCurveSpecialType::kEndPoint || sp.index != static_cast<int>(i)) continue;
      Row s;
      s.step = row.step;
      s.type = ToString(sp.type);
      s.point = sp.point;
      rows.push_back(s);
    }
  }
  return rows;
}

}  // namespace

int RunFoldCurve(const std::vector<std::string>& args, std::ostream& os) {
  po::options_description opts("options");
  std::string model, range, out;
  opts.add_options()
      ("model", po::value(&model)->default_value("5dof"), "5dof")
      ("gamma-deg-range", po::value(&range)->required(), "steering range LO:HI [deg]")
      ("out", po::value(&out)->required(), "run folder (created if missing)");
  AddModelOptions(&opts);
  po::variables_map vm;
  if (!ParseOptions(args, opts, kUsage, &vm)) return 0;
  if (model != "5dof") throw UsageError("--model: fold-curve supports 5dof (got '" + model + "')");
  const auto [lo, hi] = ParseInterval(range, "--gamma-deg-range");
  const vehicle::VehicleParams vp = ModelParamsFromOptions(vm);
  MakeOutputFolder(out);

  const auto t0 = std::chrono::steady_clock::now();
  const double gamma_mid = 0.5 * (lo + hi) * kDeg;
  const vehicle::SingleTrack5 car(vp);
  const VectorField vf = MakeVectorField(car);
  const vehicle::BranchStudyOptions study_options = vehicle::DefaultStudy5();
  // Md-studies at the middle of the range and at both ends: a fold that
  // exists only near one end (the drifting fold below ~5.3 deg) is also
  // followed. LPs on a curve already followed are skipped below.
  std::vector<vehicle::BranchStudyResult> studies;
  for (double g : {gamma_mid, lo * kDeg, hi * kDeg})
    studies.push_back(vehicle::ContinueSteadyStates5(car, g, study_options));
  std::vector<const SpecialPoint*> lps;
  for (const auto& study : studies)
    for (const auto& run : study.seeded.runs)
      for (const auto& sp : run.result.branch.special_points) {
        if (sp.type != PointType::kFold || sp.status != SpecialPointStatus::kConverged) continue;
        bool dup = false;
        for (const SpecialPoint* q : lps)
          dup = dup || ((q->point.params - sp.point.params).norm() <=
                            1e-6 * (1.0 + sp.point.params.norm()) &&
                        (q->point.x - sp.point.x).norm() <= 1e-6 * (1.0 + sp.point.x.norm()));
        if (!dup) lps.push_back(&sp);
      }
  if (lps.empty()) {
    std::ostringstream msg;
    msg << "no fold (LP) point on the Md-branches at gamma = " << lo << ", " << 0.5 * (lo + hi)
        << ", " << hi << " deg";
    throw NumericalError(msg.str());
  }
  const double t_study =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  FoldCurveOptions o;
  o.pb_min = lo * kDeg;
  o.pb_max = hi * kDeg;
  // Unscaled arclength, dominated by Md [N m] and the wheel speeds [rad/s].
  o.ds = 1.0;
  o.ds_min = 1e-6;
  o.ds_max = 2.0;
  o.max_steps = 4000;
  o.pa_min = 0.0;  // Md >= 0 (the study starts at 1 N m)
  o.pa_max = 5.0 * study_options.to;
  o.escape_limit = study_options.escape_limit;  // as vbif continue: |x|_inf > 2000

  // A fold on an LP already followed: polish each crossing of the LP's gamma
  // by that curve onto the fold system and compare.
  const auto on_curve = [&](const std::vector<FoldCurvePoint>& pts, const SpecialPoint& lp) {
    FoldCurveOptions one = o;
    one.max_steps = 1;
    const double gamma = lp.point.params[vehicle::SingleTrack5::kGamma];
    for (size_t k = 0; k < pts.size(); ++k) {
      const double g0 = pts[k].pb - gamma;
      const double g1 = k + 1 < pts.size() ? pts[k + 1].pb - gamma : g0;
      if (!(g0 == 0.0 || g0 * g1 < 0.0)) continue;
      const size_t k1 = std::min(k + 1, pts.size() - 1);
      const double w = g0 == 0.0 ? 0.0 : g0 / (g0 - g1);
      Eigen::VectorXd p = pts[k].params;
      p[vehicle::SingleTrack5::kGamma] = gamma;
      p[vehicle::SingleTrack5::kMd] = (1 - w) * pts[k].pa + w * pts[k1].pa;
      const Eigen::VectorXd x = (1 - w) * pts[k].x + w * pts[k1].x;
      const FoldCurveResult r =
          ContinueFoldCurve(vf, x, p, vehicle::SingleTrack5::kMd, vehicle::SingleTrack5::kGamma, one);
      if (r.points.empty()) continue;
      if (std::abs(r.points.front().pa - lp.point.param) <= 1e-6 * (1.0 + std::abs(lp.point.param)) &&
          (r.points.front().x - lp.point.x).norm() <= 1e-6 * (1.0 + lp.point.x.norm()))
        return true;
    }
    return false;
  };

  const auto states = car.States();
  nlohmann::json curves = nlohmann::json::array();
  nlohmann::json sps = nlohmann::json::array();
  std::vector<std::vector<FoldCurvePoint>> followed;
  std::vector<FoldCurveSpecialPoint> reported;
  std::vector<int> reported_branch;
  std::vector<nlohmann::json> reported_data;
  int k_curve = 0;
  for (size_t i = 0; i < lps.size(); ++i) {
    const SpecialPoint& lp = *lps[i];
    int same = -1;
    for (size_t c = 0; c < followed.size() && same < 0; ++c)
      if (on_curve(followed[c], lp)) same = static_cast<int>(c) + 1;
    if (same > 0) {
      curves.push_back({{"lp_Md_Nm", lp.point.param},
                        {"lp_gamma_rad", lp.point.params[vehicle::SingleTrack5::kGamma]},
                        {"same_curve_as", same}});
      continue;
    }
    ++k_curve;
    std::vector<Row> rows;
    std::vector<FoldCurvePoint> pts;
    nlohmann::json ends = nlohmann::json::array();
    for (int dir : {-1, 1}) {
      o.direction = dir;
      const FoldCurveResult r = ContinueFoldCurve(vf, lp.point.x, lp.point.params,
                                                  vehicle::SingleTrack5::kMd,
                                                  vehicle::SingleTrack5::kGamma, o);
      ends.push_back({{"direction", dir}, {"status", ToString(r.status)}, {"message", r.message},
                      {"points", r.points.size()}});
      if (r.points.empty()) continue;
      std::vector<Row> rr = RowsOf(r, dir);
      // Ordered along the curve: the backward half reversed, then the forward
      // half without its copy of the start (an ordinary point, RG).
      if (dir < 0) {
        rows.assign(rr.rbegin(), rr.rend());
        pts.assign(r.points.rbegin(), r.points.rend());
      } else {
        const bool have = !rows.empty();
        rows.insert(rows.end(), rr.begin() + (have ? 1 : 0), rr.end());
        pts.insert(pts.end(), r.points.begin() + (have ? 1 : 0), r.points.end());
      }
      // EP: the far end of each half (the start is not an end of the curve,
      // unless this half has no step, e.g. it starts on a bound).
      for (const auto& sp : r.special_points) {
        if (sp.type == FoldCurveSpecialType::kEndPoint && sp.index == 0 && r.points.size() > 1)
          continue;
        reported.push_back(sp);
        reported_branch.push_back(k_curve);
        nlohmann::json extra = nlohmann::json::object();
        if (sp.type == FoldCurveSpecialType::kSingular) {
          extra["asymptote_Md"] = J(r.asymptote_pa);
          extra["asymptote_gamma"] = J(r.asymptote_pb);
        }
        reported_data.push_back(extra);
      }
    }
    // The two ends of the curve are end points, whichever half they came from.
    if (!rows.empty())
      for (Row* end : {&rows.front(), &rows.back()})
        if (std::string(end->type) == "RG") end->type = "EP";
    followed.push_back(pts);
    curves.push_back({{"lp_Md_Nm", lp.point.param},
                      {"lp_gamma_rad", lp.point.params[vehicle::SingleTrack5::kGamma]},
                      {"curve", k_curve}, {"ends", ends}, {"rows", rows.size()}});

    std::ostringstream csv;
    csv.precision(17);
    csv << "step,Md [N m],gamma [rad],gamma_deg [deg]";
    for (const auto& s : states) csv << "," << s.name << " [" << s.unit << "]";
    csv << ",n_unstable,type,bt_test,cusp_test,fold_a\n";
    for (const Row& row : rows) {
      const FoldCurvePoint& p = row.point;
      csv << row.step << "," << p.params[vehicle::SingleTrack5::kMd] << ","
          << p.params[vehicle::SingleTrack5::kGamma] << ","
          << p.params[vehicle::SingleTrack5::kGamma] / kDeg;
      for (Eigen::Index k = 0; k < p.x.size(); ++k) csv << "," << p.x[k];
      csv << "," << p.n_unstable << "," << row.type << "," << p.bt_test << "," << p.cusp_test
          << "," << p.fold_a << "\n";
    }
    WriteFileAtomic(out + "/fold_curve-" + std::to_string(k_curve) + ".csv", csv.str());
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  for (size_t i = 0; i < reported.size(); ++i) {
    const FoldCurveSpecialPoint& sp = reported[i];
    nlohmann::json j;
    j["branch"] = reported_branch[i];
    j["type"] = ToString(sp.type);
    j["params"] = {{"gamma", J(sp.point.params[vehicle::SingleTrack5::kGamma])},
                   {"Md", J(sp.point.params[vehicle::SingleTrack5::kMd])}};
    j["state"] = StateJson(sp.point.x, states);
    j["eigenvalues"] = Pairs(sp.point.eigenvalues);
    nlohmann::json data = {{"bt_test", J(sp.point.bt_test)}, {"cusp_test", J(sp.point.cusp_test)},
                           {"fold_a", J(sp.point.fold_a)}, {"n_unstable", sp.point.n_unstable}};
    data.update(reported_data[i]);
    if (sp.type == FoldCurveSpecialType::kBogdanovTakens) {
      data["polished"] = ToString(sp.bt.status);
      if (sp.bt.status == BogdanovTakensStatus::kConverged) {
        data["polished_gamma"] = J(sp.bt.params[vehicle::SingleTrack5::kGamma]);
        data["polished_Md"] = J(sp.bt.params[vehicle::SingleTrack5::kMd]);
        if (sp.bt.normal_form_ok) {
          data["a"] = J(sp.bt.a);
          data["b"] = J(sp.bt.b);
        }
      }
    }
    j["data"] = data;
    j["bracket"] = {J(sp.point.params[vehicle::SingleTrack5::kGamma]),
                    J(sp.point.params[vehicle::SingleTrack5::kGamma])};
    j["status"] = sp.converged ? "converged" : "guess";
    if (!sp.message.empty()) j["message"] = sp.message;
    sps.push_back(j);
  }
  WriteFileAtomic(out + "/special_points.json", sps.dump(2) + "\n");

  nlohmann::json run;
  run["vbif_version"] = "0.1.0";
  run["command"] = "fold-curve";
  run["model"] = model;
  nlohmann::json starts = nlohmann::json::array();
  for (const SpecialPoint* lp : lps)
    starts.push_back({{"gamma_rad", lp->point.params[vehicle::SingleTrack5::kGamma]},
                      {"Md_Nm", lp->point.param}});
  run["inputs"] = {{"gamma_min_rad", lo * kDeg}, {"gamma_max_rad", hi * kDeg},
                   {"study_gamma_rad", {gamma_mid, lo * kDeg, hi * kDeg}}, {"starts", starts}};
  run["options"] = {{"ds", o.ds}, {"ds_min", o.ds_min}, {"ds_max", o.ds_max},
                    {"max_steps", o.max_steps}, {"pa_min", o.pa_min}, {"pa_max", o.pa_max},
                    {"max_angle", o.max_angle}, {"tol_stability", o.tol_stability},
                    {"test_tol", o.test_tol}, {"bracket_tol", o.bracket_tol},
                    {"escape_limit", o.escape_limit}};
  nlohmann::json params = nlohmann::json::object();
  for (const auto& [name, value] : vehicle::ListParams(vp)) params[name] = value;
  run["parameters"] = params;
  run["curves"] = curves;
  run["timings"] = {{"study_s", t_study}, {"total_s", seconds}};
  run["wall_time_s"] = seconds;
  WriteFileAtomic(out + "/run.json", run.dump(2) + "\n");

  Print(os, "Fold curves: %d from %zu LP points at gamma = %g, %g, %g deg, %.1f ms -> %s/\n",
        k_curve, lps.size(), gamma_mid / kDeg, lo, hi, 1e3 * seconds, out.c_str());
  for (const auto& c : curves) {
    const double g = c["lp_gamma_rad"].get<double>() / kDeg;
    if (c.contains("same_curve_as")) {
      Print(os, "  LP Md = %.6f N m at %g deg: on curve %d\n", c["lp_Md_Nm"].get<double>(), g,
            c["same_curve_as"].get<int>());
      continue;
    }
    Print(os, "  curve %d from LP Md = %.6f N m at %g deg:", c["curve"].get<int>(),
          c["lp_Md_Nm"].get<double>(), g);
    for (const auto& e : c["ends"])
      Print(os, " [%+d] %s", e["direction"].get<int>(), e["status"].get<std::string>().c_str());
    Print(os, "\n");
  }
  for (size_t i = 0; i < reported.size(); ++i) {
    const auto& sp = reported[i];
    if (sp.type == FoldCurveSpecialType::kEndPoint) continue;
    if (sp.type == FoldCurveSpecialType::kSingular) {
      Print(os, "  SING curve %d: escapes to infinity near gamma = %.6f deg, Md = %.6f N m\n",
            reported_branch[i], reported_data[i]["asymptote_gamma"].get<double>() / kDeg,
            reported_data[i]["asymptote_Md"].get<double>());
      continue;
    }
    Print(os, "  %-4s curve %d: gamma = %.8f deg, Md = %.6f N m%s\n", ToString(sp.type),
          reported_branch[i], sp.point.params[vehicle::SingleTrack5::kGamma] / kDeg,
          sp.point.params[vehicle::SingleTrack5::kMd], sp.converged ? "" : "  [not converged]");
  }
  return 0;
}

}  // namespace vbif::cli
