// CSV and JSON formatting shared by export.cc (equilibrium branches) and
// periodic_export.cc (orbit branches) (not installed).
#pragma once

#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>

namespace vbif::internal {

// %.17g, or "nan" for a value that is not finite.
inline std::string CsvNumber(double x) {
  if (!std::isfinite(x)) return "nan";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", x);
  return buf;
}

// "name [unit]", or just the name for a dimensionless quantity ("" or "-").
inline std::string CsvHeader(const std::string& name, const std::string& unit) {
  return unit.empty() || unit == "-" ? name : name + " [" + unit + "]";
}

// A CSV field: quoted when it holds a comma, a quote or a newline.
inline std::string CsvField(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
  return q + "\"";
}

// A JSON number, or null when it is not finite.
inline nlohmann::json JsonNumber(double x) {
  return std::isfinite(x) ? nlohmann::json(x) : nullptr;
}

}  // namespace vbif::internal
