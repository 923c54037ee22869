#include "vbif/vehicle/params.h"

#include <cmath>
#include <cstdlib>
#include <sstream>
#include <stdexcept>
#include <toml++/toml.h>

namespace vbif::vehicle {
namespace {

double* Slot(VehicleParams* vp, const std::string& name) {
  if (name == "m_v") return &vp->m_v;
  if (name == "m_w") return &vp->m_w;
  if (name == "J_G") return &vp->J_G;
  if (name == "C") return &vp->C;
  if (name == "D") return &vp->D;
  if (name == "d") return &vp->d;
  if (name == "q") return &vp->q;
  if (name == "r") return &vp->r;
  if (name == "g") return &vp->g;
  if (name == "k_x") return &vp->tire.kx;
  if (name == "k_y") return &vp->tire.ky;
  if (name == "a") return &vp->tire.a;
  if (name == "mu0") return &vp->tire.mu0;
  if (name == "mu") return &vp->tire.mu;
  return nullptr;
}

bool IsDerived(const std::string& name) {
  return name == "l" || name == "m" || name == "p" || name == "J";
}

std::string Fmt(double x) {
  std::ostringstream os;
  os.precision(17);
  os << x;
  return os.str();
}

}  // namespace

const std::vector<ParamInfo>& ParameterTable() {
  static const std::vector<ParamInfo> kTable = {
      {"m_v", "kg", "vehicle body mass"},
      {"m_w", "kg", "front and rear wheel mass"},
      {"J_G", "kg m^2", "vehicle mass moment of inertia about the z axis"},
      {"C", "kg m^2", "wheel mass moment of inertia about the z axis"},
      {"D", "kg m^2", "wheel mass moment of inertia about the y1 and y2 axes"},
      {"d", "m", "distance between the center of mass and the rear axle"},
      {"q", "m", "distance between the center of mass and the front axle"},
      {"r", "m", "effective wheel radius"},
      {"k_x", "N/m^2", "tire longitudinal stiffness per unit length"},
      {"k_y", "N/m^2", "tire lateral stiffness per unit length"},
      {"a", "m", "half contact patch length"},
      {"mu0", "-", "static friction coefficient"},
      {"mu", "-", "sliding friction coefficient"},
      {"g", "m/s^2", "gravitational acceleration"},
  };
  return kTable;
}

double GetParam(const VehicleParams& vp, const std::string& name) {
  if (name == "l") return vp.l();
  if (name == "m") return vp.m();
  if (name == "p") return vp.p();
  if (name == "J") return vp.J();
  VehicleParams copy = vp;
  const double* s = Slot(&copy, name);
  if (!s) throw std::invalid_argument("unknown parameter '" + name + "'");
  return *s;
}

void SetParam(VehicleParams* vp, const std::string& name, double value) {
  if (IsDerived(name))
    throw std::invalid_argument("parameter '" + name +
                                "' is derived (eq 8: l = d + q, m, p, J) and cannot be set");
  double* s = Slot(vp, name);
  if (!s) throw std::invalid_argument("unknown parameter '" + name + "'");
  if (!std::isfinite(value))
    throw std::invalid_argument("parameter '" + name + "' must be finite, got " + Fmt(value));
  *s = value;
}

void ApplyAssignment(VehicleParams* vp, const std::string& assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0 || eq + 1 == assignment.size())
    throw std::invalid_argument("--param '" + assignment + "': expected NAME=VALUE");
  const std::string name = assignment.substr(0, eq);
  const std::string text = assignment.substr(eq + 1);
  char* end = nullptr;
  const double value = std::strtod(text.c_str(), &end);
  if (end == text.c_str() || *end != '\0' || !std::isfinite(value))
    throw std::invalid_argument("--param " + name + ": '" + text + "' is not a finite number");
  SetParam(vp, name, value);
}

void LoadParamsToml(VehicleParams* vp, const std::string& path) {
  toml::table tbl;
  try {
    tbl = toml::parse_file(path);
  } catch (const toml::parse_error& e) {
    std::ostringstream os;
    os << path << ":" << e.source().begin.line << ": " << e.description();
    throw std::invalid_argument(os.str());
  }
  const toml::table* body = &tbl;
  if (auto* veh = tbl.get_as<toml::table>("vehicle")) {
    for (auto&& [k, v] : tbl)
      if (k.str() != "vehicle")
        throw std::invalid_argument(path + ":" + std::to_string(k.source().begin.line) +
                                    ": unexpected key '" + std::string(k.str()) +
                                    "' outside [vehicle]");
    body = veh;
  }
  for (auto&& [k, v] : *body) {
    const std::string key(k.str());
    const std::string where = path + ":" + std::to_string(k.source().begin.line);
    std::optional<double> value = v.value<double>();
    if (!v.is_number() || !value)
      throw std::invalid_argument(where + ": parameter '" + key + "' must be a number");
    try {
      SetParam(vp, key, *value);
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument(where + ": " + e.what());
    }
  }
}

void Validate(const VehicleParams& vp, bool need_wheel_inertia) {
  auto fail = [](const char* name, double v, const char* what) {
    throw std::invalid_argument(std::string("parameter '") + name + "' = " + Fmt(v) + " " + what);
  };
  auto positive = [&](const char* name, double v) {
    if (!(v > 0.0)) fail(name, v, "must be positive");
  };
  auto nonneg = [&](const char* name, double v) {
    if (!(v >= 0.0)) fail(name, v, "must not be negative");
  };
  positive("m_v", vp.m_v);
  nonneg("m_w", vp.m_w);
  positive("J_G", vp.J_G);
  nonneg("C", vp.C);
  if (need_wheel_inertia) positive("D", vp.D);
  else nonneg("D", vp.D);
  positive("d", vp.d);
  positive("q", vp.q);
  positive("r", vp.r);
  positive("g", vp.g);
  positive("k_x", vp.tire.kx);
  positive("k_y", vp.tire.ky);
  positive("a", vp.tire.a);
  positive("mu0", vp.tire.mu0);
  positive("mu", vp.tire.mu);
  nonneg("standstill_eps", vp.tire.standstill_eps);
}

std::vector<std::pair<std::string, double>> ListParams(const VehicleParams& vp) {
  std::vector<std::pair<std::string, double>> out;
  for (const auto& p : ParameterTable()) out.emplace_back(p.name, GetParam(vp, p.name));
  for (const char* n : {"l", "m", "p", "J"}) out.emplace_back(n, GetParam(vp, n));
  return out;
}

}  // namespace vbif::vehicle
