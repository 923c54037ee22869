#include "vbif/continuation/export.h"

#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

#include "export_internal.h"

namespace vbif {
namespace {

using internal::CsvField;
using internal::CsvHeader;
using internal::CsvNumber;
using internal::JsonNumber;

std::string Header(const VariableInfo& v) { return internal::CsvHeader(v.name, v.unit); }

}  // namespace

std::string BranchCsv(const Branch& branch, const DerivedColumns& derived) {
  std::ostringstream os;
  os << "step,s";
  for (const auto& p : branch.param_names) os << "," << CsvField(Header(p));
  for (const auto& v : branch.state_names) os << "," << CsvField(Header(v));
  for (const auto& d : derived.names) os << "," << CsvField(Header(d));
  os << ",n_unstable,stable,type,ds,newton_iterations\n";
  for (const BranchPoint& pt : branch.points) {
    if (pt.params.size() != static_cast<Eigen::Index>(branch.param_names.size()) ||
        pt.x.size() != static_cast<Eigen::Index>(branch.state_names.size()))
      throw std::invalid_argument("BranchCsv: a point's sizes do not match the branch's names");
    os << pt.step << "," << CsvNumber(pt.s);
    for (Eigen::Index i = 0; i < pt.params.size(); ++i) os << "," << CsvNumber(pt.params[i]);
    for (Eigen::Index i = 0; i < pt.x.size(); ++i) os << "," << CsvNumber(pt.x[i]);
    if (derived.compute) {
      const std::vector<double> d = derived.compute(pt);
      if (d.size() != derived.names.size())
        throw std::invalid_argument("BranchCsv: derived columns returned " +
                                    std::to_string(d.size()) + " values for " +
                                    std::to_string(derived.names.size()) + " names");
      for (double v : d) os << "," << CsvNumber(v);
    }
    os << "," << pt.n_unstable << "," << (pt.stable ? 1 : 0) << "," << ToString(pt.type) << ","
       << CsvNumber(pt.ds) << "," << pt.newton_iterations << "\n";
  }
  return os.str();
}

std::string SpecialPointsJson(const std::vector<const Branch*>& branches, int first_index) {
  nlohmann::json out = nlohmann::json::array();
  for (size_t k = 0; k < branches.size(); ++k) {
    const Branch& b = *branches[k];
    for (const SpecialPoint& sp : b.special_points) {
      nlohmann::json j;
      j["branch"] = first_index + static_cast<int>(k);
      j["type"] = ToString(sp.type);
      nlohmann::json params = nlohmann::json::object(), state = nlohmann::json::object();
      for (size_t i = 0; i < b.param_names.size() && i < size_t(sp.point.params.size()); ++i)
        params[b.param_names[i].name] = JsonNumber(sp.point.params[Eigen::Index(i)]);
      for (size_t i = 0; i < b.state_names.size() && i < size_t(sp.point.x.size()); ++i)
        state[b.state_names[i].name] = JsonNumber(sp.point.x[Eigen::Index(i)]);
      j["params"] = params;
      j["state"] = state;
      auto pairs = [](const Eigen::VectorXcd& z) {
        nlohmann::json a = nlohmann::json::array();
        for (Eigen::Index i = 0; i < z.size(); ++i)
          a.push_back({JsonNumber(z[i].real()), JsonNumber(z[i].imag())});
        return a;
      };
      j["eigenvalues"] = pairs(sp.point.eigenvalues);
      if (sp.eigenvalues_before.size() > 0) j["eigenvalues_before"] = pairs(sp.eigenvalues_before);
      if (sp.eigenvalues_after.size() > 0) j["eigenvalues_after"] = pairs(sp.eigenvalues_after);
      nlohmann::json data = nlohmann::json::object();
      for (const auto& [key, value] : sp.values) data[key] = JsonNumber(value);
      j["data"] = data;
      j["bracket"] = {JsonNumber(sp.param_lo), JsonNumber(sp.param_hi)};
      j["status"] = ToString(sp.status);
      j["delta_unstable"] = sp.delta_unstable;
      j["test"] = sp.test_name;
      if (!sp.message.empty()) j["message"] = sp.message;
      out.push_back(j);
    }
  }
  return out.dump(2) + "\n";
}

}  // namespace vbif
