#include "vbif/continuation/periodic_export.h"

#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

#include "export_internal.h"
#include "periodic_internal.h"

namespace vbif {
namespace {

using internal::CsvField;
using internal::CsvHeader;
using internal::CsvNumber;
using internal::JsonNumber;

// The largest modulus of the non-trivial multipliers of the estimate
// (OrbitPoint::multipliers_estimated: the trivial one first); 0 for n = 1.
double EstimatedMaxAbs(const OrbitPoint& pt) {
  return pt.multipliers_estimated.size() > 1 ? std::abs(pt.multipliers_estimated[1]) : 0.0;
}

// EstimatedStabilityChange::through for a point's estimate ("" without one).
std::string Through(const OrbitPoint& pt) {
  const Eigen::VectorXcd& mu = pt.multipliers_estimated;
  const Eigen::Index best = internal::NearestUnitCircle(mu);
  if (pt.multipliers_reliable || best < 0) return "";
  if (std::abs(mu[best].imag()) > 1e-12 * std::abs(mu[best])) return "complex";
  return mu[best].real() < 0.0 ? "-1" : "+1";
}

}  // namespace

std::string PeriodicBranchCsv(const PeriodicBranch& branch, const std::string& time_unit) {
  const size_t n = branch.state_names.size(), np = branch.param_names.size(),
               ns = branch.switching_names.size();
  std::ostringstream os;
  os << "step,s";
  for (const auto& p : branch.param_names) os << "," << CsvField(CsvHeader(p.name, p.unit));
  os << "," << CsvField(CsvHeader("period", time_unit)) << ",amplitude";
  for (const auto& v : branch.state_names)
    os << "," << CsvField(CsvHeader(v.name + "_min", v.unit)) << "," << CsvField(CsvHeader(v.name + "_max", v.unit));
  for (const auto& h : branch.switching_names)
    os << "," << CsvField(CsvHeader("h_" + h.name + "_min", h.unit)) << ","
       << CsvField(CsvHeader("h_" + h.name + "_max", h.unit));
  for (size_t k = 1; k <= n; ++k) os << ",mu" << k << "_re,mu" << k << "_im,mu" << k << "_abs";
  os << ",trivial_distance,multipliers_reliable,n_unstable,stable,type,ds,newton_iterations"
     << ",n_unstable_estimated,mu_estimated_max_abs\n";
  for (const OrbitPoint& pt : branch.points) {
    if (pt.params.size() != Eigen::Index(np) || pt.x_min.size() != Eigen::Index(n) ||
        pt.x_max.size() != Eigen::Index(n) || pt.multipliers.size() != Eigen::Index(n) ||
        pt.switching_min.size() != Eigen::Index(ns) || pt.switching_max.size() != Eigen::Index(ns))
      throw std::invalid_argument("PeriodicBranchCsv: a point's sizes do not match the branch's names");
    os << pt.step << "," << CsvNumber(pt.s);
    for (Eigen::Index i = 0; i < pt.params.size(); ++i) os << "," << CsvNumber(pt.params[i]);
    os << "," << CsvNumber(pt.period) << "," << CsvNumber(pt.amplitude);
    for (size_t i = 0; i < n; ++i) os << "," << CsvNumber(pt.x_min[i]) << "," << CsvNumber(pt.x_max[i]);
    for (size_t i = 0; i < ns; ++i)
      os << "," << CsvNumber(pt.switching_min[i]) << "," << CsvNumber(pt.switching_max[i]);
    for (size_t i = 0; i < n; ++i)
      os << "," << CsvNumber(pt.multipliers[i].real()) << "," << CsvNumber(pt.multipliers[i].imag()) << ","
         << CsvNumber(std::abs(pt.multipliers[i]));
    os << "," << CsvNumber(pt.trivial_distance) << "," << (pt.multipliers_reliable ? 1 : 0) << ","
       << pt.n_unstable << "," << (pt.stable ? 1 : 0) << "," << ToString(pt.type) << ","
       << CsvNumber(pt.ds) << "," << pt.newton_iterations << ",";
    if (pt.n_unstable_estimated >= 0)
      os << pt.n_unstable_estimated << "," << CsvNumber(EstimatedMaxAbs(pt));
    else
      os << "nan,nan";
    os << "\n";
  }
  return os.str();
}

std::string OrbitSpecialPointsJson(const std::vector<const PeriodicBranch*>& branches,
                                   int first_index) {
  nlohmann::json out = nlohmann::json::array();
  for (size_t k = 0; k < branches.size(); ++k) {
    const PeriodicBranch& b = *branches[k];
    for (const OrbitSpecialPoint& sp : b.special_points) {
      const OrbitPoint& pt = sp.point;
      nlohmann::json j;
      j["branch"] = first_index + static_cast<int>(k);
      j["type"] = ToString(sp.type);
      nlohmann::json params = nlohmann::json::object(), state = nlohmann::json::object(),
                     data = nlohmann::json::object();
      for (size_t i = 0; i < b.param_names.size() && i < size_t(pt.params.size()); ++i)
        params[b.param_names[i].name] = JsonNumber(pt.params[Eigen::Index(i)]);
      const bool has_profile = pt.orbit.profile.cols() > 0;
      for (size_t i = 0; i < b.state_names.size(); ++i) {
        const auto& nm = b.state_names[i].name;
        if (has_profile && Eigen::Index(i) < pt.orbit.profile.rows())
          state[nm] = JsonNumber(pt.orbit.profile(Eigen::Index(i), 0));
        if (Eigen::Index(i) < pt.x_min.size()) data[nm + "_min"] = JsonNumber(pt.x_min[Eigen::Index(i)]);
        if (Eigen::Index(i) < pt.x_max.size()) data[nm + "_max"] = JsonNumber(pt.x_max[Eigen::Index(i)]);
      }
      j["params"] = params;
      j["state"] = state;
      nlohmann::json mu = nlohmann::json::array();
      for (Eigen::Index i = 0; i < pt.multipliers.size(); ++i)
        mu.push_back({JsonNumber(pt.multipliers[i].real()), JsonNumber(pt.multipliers[i].imag())});
      j["multipliers"] = mu;
      j["multipliers_reliable"] = pt.multipliers_reliable;
      if (pt.multipliers_estimated.size() > 0) {
        nlohmann::json est = nlohmann::json::array();
        for (Eigen::Index i = 0; i < pt.multipliers_estimated.size(); ++i)
          est.push_back({JsonNumber(pt.multipliers_estimated[i].real()),
                         JsonNumber(pt.multipliers_estimated[i].imag())});
        j["multipliers_estimated"] = est;
      }
      data["period"] = JsonNumber(pt.period);
      data["amplitude"] = JsonNumber(pt.amplitude);
      data["trivial_distance"] = JsonNumber(pt.trivial_distance);
      if (pt.n_unstable_estimated >= 0) {
        data["n_unstable_estimated"] = pt.n_unstable_estimated;
        data["mu_estimated_max_abs"] = JsonNumber(EstimatedMaxAbs(pt));
      }
      data["test_value"] = JsonNumber(sp.test_value);
      j["data"] = data;
      j["bracket"] = {JsonNumber(sp.param_lo), JsonNumber(sp.param_hi)};
      j["status"] = ToString(sp.status);
      j["delta_unstable"] = sp.delta_unstable;
      j["n_unstable"] = pt.n_unstable;
      j["test"] = sp.test_name;
      if (!sp.message.empty()) j["message"] = sp.message;
      out.push_back(j);
    }
  }
  return out.dump(2) + "\n";
}

std::vector<EstimatedStabilityChange> EstimatedStabilityChanges(const PeriodicBranch& branch) {
  std::vector<EstimatedStabilityChange> out;
  int prev = -1;  // the last point with a known stability
  bool unknown = false;  // points of unknown stability since prev
  for (int i = 0; i < static_cast<int>(branch.points.size()); ++i) {
    const OrbitPoint& pt = branch.points[static_cast<size_t>(i)];
    // A PD, LPC or NS point has a multiplier on the circle: its own count
    // is either side's (the change at it is the special point itself).
    if (IsCycleBifurcation(pt.type)) continue;
    if (!pt.multipliers_reliable && pt.n_unstable_estimated < 0) {
      unknown = true;
      continue;
    }
    if (prev >= 0) {
      const OrbitPoint& a = branch.points[static_cast<size_t>(prev)];
      const int na = a.multipliers_reliable ? a.n_unstable : a.n_unstable_estimated;
      const int nb = pt.multipliers_reliable ? pt.n_unstable : pt.n_unstable_estimated;
      const bool detected = a.multipliers_reliable && pt.multipliers_reliable && !unknown;
      if (na != nb && !detected)
        out.push_back({prev, i, na, nb, Through(pt.multipliers_reliable ? a : pt)});
    }
    prev = i;
    unknown = false;
  }
  return out;
}

std::string OrbitProfileCsv(const VectorField& vf, const PeriodicOrbit& orbit,
                            const ProfileColumns& extra, const std::string& time_unit) {
  try {
    orbit.Validate(vf.dim(), vf.num_params());
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(std::string("orbit.") + e.what());
  }
  std::ostringstream os;
  os << CsvField(CsvHeader("t", time_unit)) << ",tau";
  for (const auto& v : vf.states()) os << "," << CsvField(CsvHeader(v.name, v.unit));
  for (const auto& h : vf.switching_names()) os << "," << CsvField(CsvHeader("h_" + h.name, h.unit));
  for (const auto& d : extra.names) os << "," << CsvField(CsvHeader(d.name, d.unit));
  os << "\n";
  Eigen::VectorXd h(vf.num_switching());
  for (int k = 0; k < orbit.num_nodes(); ++k) {
    const double tau = orbit.NodeTime(k);
    const Eigen::VectorXd x = orbit.profile.col(k);
    os << CsvNumber(tau * orbit.period) << "," << CsvNumber(tau);
    for (Eigen::Index i = 0; i < x.size(); ++i) os << "," << CsvNumber(x[i]);
    if (vf.num_switching() > 0) {
      vf.Switching(x, orbit.params, &h);
      for (Eigen::Index i = 0; i < h.size(); ++i) os << "," << CsvNumber(h[i]);
    }
    if (extra.compute) {
      const std::vector<double> d = extra.compute(x, orbit.params);
      if (d.size() != extra.names.size())
        throw std::invalid_argument("extra: compute returned " + std::to_string(d.size()) +
                                    " values for " + std::to_string(extra.names.size()) + " names");
      for (double v : d) os << "," << CsvNumber(v);
    }
    os << "\n";
  }
  return os.str();
}

}  // namespace vbif
