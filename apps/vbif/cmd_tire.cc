// `vbif tire` and `vbif tire-grid`: the brush tire models of Section 3.2 and
// Appendix B at given slips, for Figs 6, 7 and B3 and Table B1.
#include <cmath>
#include <cstdio>
#include <iostream>
#include <limits>
#include <numbers>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "cli.h"
#include "vbif/tire/brush.h"
#include "vbif/tire/exact.h"

namespace po = boost::program_options;

namespace vbif::cli {
namespace {

enum class TireModel { kBrush, kCombined, kExact };

TireModel ParseModel(const std::string& s, bool allow_brush) {
  if (s == "combined") return TireModel::kCombined;
  if (s == "exact") return TireModel::kExact;
  if (s == "brush" && allow_brush) return TireModel::kBrush;
  throw UsageError("--model: '" + s + "' is not one of " +
                   (allow_brush ? "brush, combined, exact" : "combined, exact"));
}

tire::SlideStart ParseSlideStart(const std::string& s) {
  if (s == "relaxation") return tire::SlideStart::kRelaxation;
  if (s == "scaled") return tire::SlideStart::kScaled;
  throw UsageError("--slide-start: '" + s + "' is not one of relaxation, scaled");
}

double ParseFz(const std::string& text) {
  const double fz = ParseFinite(text, "--Fz");
  if (!(fz > 0.0)) throw UsageError("--Fz: must be > 0 (got " + text + ")");
  return fz;
}

struct Evaluation {
  tire::TireForces<double> forces;
  double adhesion_length = 0.0;
  bool total_sliding = false;
};

// One evaluation; numerical failure of the exact model is an error (exit 1),
// a sliding reversal a warning.
Evaluation Evaluate(TireModel model, const tire::TireParams& tp, double fz, double sx, double sy,
                    const tire::ExactOptions& eo, long* reversals) {
  Evaluation e;
  switch (model) {
    case TireModel::kBrush:
      e.forces = tire::BrushLateral(tp, fz, std::atan(sy));
      e.adhesion_length = tire::AdhesionLength(tp, fz, 0.0, sy);
      e.total_sliding = tire::AdhesionSwitch(tp, fz, 0.0, sy) >= 0.0;
      break;
    case TireModel::kCombined:
      e.forces = tire::CombinedSlip(tp, fz, sx, sy);
      e.adhesion_length = tire::AdhesionLength(tp, fz, sx, sy);
      e.total_sliding = tire::AdhesionSwitch(tp, fz, sx, sy) >= 0.0;
      break;
    case TireModel::kExact: {
      const tire::ExactResult r = tire::ExactCombinedSlip(tp, fz, sx, sy, eo);
      if (r.status == tire::ExactStatus::kIntegrationFailure) {
        throw NumericalError("exact tire model at Sx = " + Num(sx) + ", Sy = " + Num(sy) + ": " +
                             r.message);
      }
      if (r.status == tire::ExactStatus::kSlidingReversal && reversals) ++*reversals;
      e.forces = r.forces;
      e.adhesion_length = r.adhesion_length;
      e.total_sliding = r.total_sliding;
      break;
    }
  }
  return e;
}

// "lo:hi:n" (n >= 1 points, lo <= hi; n = 1 needs lo = hi) or a single value.
std::vector<double> ParseRange(const std::string& text, const std::string& flag) {
  std::vector<std::string> parts;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ':')) parts.push_back(item);
  if (parts.size() == 1) return {ParseFinite(parts[0], flag)};
  if (parts.size() != 3) throw UsageError(flag + ": '" + text + "' is not lo:hi:n or a number");
  const double lo = ParseFinite(parts[0], flag), hi = ParseFinite(parts[1], flag);
  const double nd = ParseFinite(parts[2], flag);
  if (!(nd >= 1.0 && nd <= 1e6 && nd == std::floor(nd)))
    throw UsageError(flag + ": the point count in '" + text + "' must be an integer in [1, 1e6]");
  const int n = static_cast<int>(nd);
  if (hi < lo) throw UsageError(flag + ": hi < lo in '" + text + "'");
  if (n == 1 && hi != lo) throw UsageError(flag + ": one point needs lo = hi in '" + text + "'");
  std::vector<double> v(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) v[static_cast<std::size_t>(i)] = n == 1 ? lo : lo + (hi - lo) * i / (n - 1);
  return v;
}

}  // namespace

int RunTire(const std::vector<std::string>& args, std::ostream& os) {
  po::options_description opts("options");
  opts.add_options()
      ("Fz", po::value<std::string>()->required(), "normal force [N], > 0")
      ("Sx", po::value<std::string>()->default_value("0"), "longitudinal slip (9) [-]")
      ("Sy", po::value<std::string>()->default_value("0"),
       "lateral slip (9) [-]; for --model brush, Sy = tan(alpha)")
      ("model", po::value<std::string>()->default_value("combined"),
       "brush (pure lateral, eqs 4-5; needs Sx = 0), combined (eqs 15-20) or exact (App. B, ODE B30)")
      ("slide-start", po::value<std::string>()->default_value("relaxation"),
       "exact model: start of the sliding region after adhesion, relaxation or scaled (tire/EXACT_MODEL.md)")
      ("json", "print one JSON object {Fx, Fy, Mz, adhesion_length, total_sliding}");
  const std::string usage =
      "usage: vbif tire --Fz N --Sx SX --Sy SY [--model brush|combined|exact] [--json]\n"
      "Tire forces Fx, Fy [N], aligning moment Mz [N m] about the contact-patch centre, the\n"
      "adhesion length [m] and whether the tire slides totally (outside the ellipse (18)).\n"
      "Forward rolling; TireParams of Table 1 (kx 4e6, ky 2e6 N/m^2, a 0.1 m, mu0 0.9, mu 0.6).";
  po::variables_map vm;
  if (!ParseOptions(args, opts, usage, &vm)) return 0;

  const double fz = ParseFz(vm["Fz"].as<std::string>());
  const double sx = ParseFinite(vm["Sx"].as<std::string>(), "--Sx");
  const double sy = ParseFinite(vm["Sy"].as<std::string>(), "--Sy");
  const TireModel model = ParseModel(vm["model"].as<std::string>(), true);
  if (model == TireModel::kBrush && sx != 0.0)
    throw UsageError("--Sx: the brush model is pure lateral slip; Sx must be 0 (got " +
                     vm["Sx"].as<std::string>() + ")");
  tire::ExactOptions eo;
  eo.slide_start = ParseSlideStart(vm["slide-start"].as<std::string>());

  const tire::TireParams tp;
  long reversals = 0;
  const Evaluation e = Evaluate(model, tp, fz, sx, sy, eo, &reversals);
  if (reversals > 0)
    std::cerr << "vbif tire: warning: the tip sliding velocity reverses in the sliding region\n";

  if (vm.count("json")) {
    nlohmann::json j;
    j["Fx"] = e.forces.Fx;
    j["Fy"] = e.forces.Fy;
    j["Mz"] = e.forces.Mz;
    j["adhesion_length"] = e.adhesion_length;
    j["total_sliding"] = e.total_sliding;
    os << j.dump() << "\n";
  } else {
    os << "Fx              " << Num(e.forces.Fx) << " N\n"
              << "Fy              " << Num(e.forces.Fy) << " N\n"
              << "Mz              " << Num(e.forces.Mz) << " N m\n"
              << "adhesion_length " << Num(e.adhesion_length) << " m\n"
              << "total_sliding   " << (e.total_sliding ? "true" : "false") << "\n";
  }
  return 0;
}

int RunTireGrid(const std::vector<std::string>& args, std::ostream& os) {
  po::options_description opts("options");
  opts.add_options()
      ("Fz", po::value<std::string>()->required(), "normal force [N], > 0")
      ("Sx", po::value<std::string>()->default_value("-0.5:0.5:101"),
       "longitudinal slips lo:hi:n (n points, ends included) or one value")
      ("Sy", po::value<std::string>()->default_value("-0.5:0.5:101"),
       "lateral slips lo:hi:n or one value")
      ("model", po::value<std::string>()->default_value("combined"), "combined or exact")
      ("slide-start", po::value<std::string>()->default_value("relaxation"),
       "exact model: relaxation or scaled (tire/EXACT_MODEL.md)")
      ("out", po::value<std::string>()->required(), "grid CSV file")
      ("ellipse-out", po::value<std::string>(),
       "also write the adhesion ellipse (18) of Fig 6: CSV phi_rad,Sx,Sy on "
       "kx^2 Sx^2 + ky^2 Sy^2 = (3 mu0 Fz/(2 a^2))^2")
      ("ellipse-points", po::value<std::string>()->default_value("721"),
       "number of ellipse points (closed: the last equals the first)");
  const std::string usage =
      "usage: vbif tire-grid --Fz N [--Sx lo:hi:n] [--Sy lo:hi:n] [--model combined|exact]\n"
      "                      --out FILE.csv [--ellipse-out FILE.csv]\n"
      "Tire forces on the grid Sx x Sy (Sx outer, Sy inner loop), one CSV row per point:\n"
      "  Sx,Sy,Fx_N,Fy_N,Mz_Nm,adhesion_length_m,total_sliding,h\n"
      "total_sliding is 0/1 and h the ellipse switching function (19), kx^2 Sx^2 + ky^2 Sy^2 -\n"
      "(3 mu0 Fz/(2 a^2))^2 [N^2/m^4] (< 0: adhesion region exists). A single value gives a\n"
      "pure-slip curve, e.g. --Sy 0 (Fig 7's red curves). Fig 6: --ellipse-out. Fig B3: run\n"
      "--model combined and --model exact on the same grid and subtract (scripts/plot_tire.py).";
  po::variables_map vm;
  if (!ParseOptions(args, opts, usage, &vm)) return 0;

  const double fz = ParseFz(vm["Fz"].as<std::string>());
  const std::vector<double> sxs = ParseRange(vm["Sx"].as<std::string>(), "--Sx");
  const std::vector<double> sys = ParseRange(vm["Sy"].as<std::string>(), "--Sy");
  if (static_cast<double>(sxs.size()) * static_cast<double>(sys.size()) > 1e7)
    throw UsageError("--Sx/--Sy: more than 1e7 grid points");
  const TireModel model = ParseModel(vm["model"].as<std::string>(), false);
  tire::ExactOptions eo;
  eo.slide_start = ParseSlideStart(vm["slide-start"].as<std::string>());
  const std::string out = vm["out"].as<std::string>();
  int ellipse_points = 0;
  if (vm.count("ellipse-out")) {
    const double np = ParseFinite(vm["ellipse-points"].as<std::string>(), "--ellipse-points");
    if (!(np >= 3.0 && np <= 1e6 && np == std::floor(np)))
      throw UsageError("--ellipse-points: must be an integer in [3, 1e6]");
    ellipse_points = static_cast<int>(np);
  }

  const tire::TireParams tp;
  std::string csv = "Sx,Sy,Fx_N,Fy_N,Mz_Nm,adhesion_length_m,total_sliding,h\n";
  csv.reserve(csv.size() + sxs.size() * sys.size() * 150);
  long reversals = 0;
  for (double sx : sxs) {
    for (double sy : sys) {
      const Evaluation e = Evaluate(model, tp, fz, sx, sy, eo, &reversals);
      const double h = tire::AdhesionSwitch(tp, fz, sx, sy);
      csv += Num(sx) + "," + Num(sy) + "," + Num(e.forces.Fx) + "," + Num(e.forces.Fy) + "," +
             Num(e.forces.Mz) + "," + Num(e.adhesion_length) + "," + (e.total_sliding ? "1" : "0") +
             "," + Num(h) + "\n";
    }
  }
  if (reversals > 0)
    std::cerr << "vbif tire-grid: warning: the tip sliding velocity reverses at " << reversals
              << " grid points\n";

  std::string ellipse;
  if (ellipse_points > 0) {
    // Sx = c cos(phi)/kx, Sy = c sin(phi)/ky with c the radius of (18).
    const double c = tire::EllipseRadius(tp, fz);
    ellipse = "phi_rad,Sx,Sy\n";
    for (int i = 0; i < ellipse_points; ++i) {
      const double phi = 2.0 * std::numbers::pi * i / (ellipse_points - 1);
      const double q = i == ellipse_points - 1 ? 0.0 : phi;  // close the curve exactly
      ellipse += Num(phi) + "," + Num(c * std::cos(q) / tp.kx) + "," + Num(c * std::sin(q) / tp.ky) + "\n";
    }
  }
  // Both files are complete before either is written.
  WriteFileAtomic(out, csv);
  if (ellipse_points > 0) WriteFileAtomic(vm["ellipse-out"].as<std::string>(), ellipse);
  os << "wrote " << sxs.size() * sys.size() << " rows to " << out;
  if (ellipse_points > 0) os << " and " << ellipse_points << " ellipse points to " << vm["ellipse-out"].as<std::string>();
  os << "\n";
  return 0;
}

}  // namespace vbif::cli
