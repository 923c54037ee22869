#include "toml_util.h"

#include <fstream>
#include <sstream>

#include "cli.h"

namespace vbif::cli {

toml::table ParseTomlText(const std::string& text, const std::string& path) {
  try {
    return toml::parse(text, path);
  } catch (const toml::parse_error& e) {
    const int line = int(e.source().begin.line);
    std::istringstream in(text);
    std::string row;
    for (int i = 0; i < line && std::getline(in, row); ++i) {
    }
    std::ostringstream os;
    os << path << ":" << line << ": ";
    const size_t eq = row.find('=');
    if (eq != std::string::npos) {
      std::string key = row.substr(0, eq);
      key.erase(0, key.find_first_not_of(" \t"));
      key.erase(key.find_last_not_of(" \t") + 1);
      if (!key.empty()) os << "key '" << key << "': ";
    }
    os << "TOML syntax error: " << e.description();
    throw UsageError(os.str());
  }
}

toml::table ParseTomlFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw UsageError("cannot read '" + path + "'");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ParseTomlText(ss.str(), path);
}

std::string TomlTypeName(const toml::node& v) {
  switch (v.type()) {
    case toml::node_type::table: return "a table";
    case toml::node_type::array: return "an array";
    case toml::node_type::string: return "a string";
    case toml::node_type::integer: return "an integer";
    case toml::node_type::floating_point: return "a number";
    case toml::node_type::boolean: return "a boolean";
    default: return "a date or time";
  }
}

}  // namespace vbif::cli
