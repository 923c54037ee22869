#include "study.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <optional>
#include <regex>
#include <set>
#include <sstream>
#include <toml++/toml.h>

#include "toml_util.h"

namespace vbif::cli {
namespace {

namespace fs = std::filesystem;

// The subcommands a task may run: each writes a run folder (--out) or, for
// steady and lqr, prints its result (the task's log.txt). Kinds whose command
// is not registered in this build are left out (StudyKinds).
const char* const kKinds[] = {"continue", "hopf-curve", "fold-curve", "orbits", "phase-portrait",
                              "maneuver", "steady",     "lqr"};

// The --out of a dry run: no folder can be created under a character device,
// so a subcommand stops with its "--out: cannot create folder" error, which
// continue and hopf-curve raise after checking every other input and before
// any computation (cmd_continue.cc, cmd_hopf_curve.cc: create_directories
// follows the checks).
const char* const kDryRunOut = "/dev/null/vbif-run-dry-run";

[[noreturn]] void Fail(const std::string& path, int line, const std::string& key,
                       const std::string& what) {
  throw UsageError(path + ":" + std::to_string(line) + ": key '" + key + "': " + what);
}

int LineOf(const toml::source_region& r) { return int(r.begin.line); }

const Command* FindCommand(const std::string& name) {
  for (const auto& c : Commands())
    if (name == c.name) return &c;
  return nullptr;
}

// A subcommand's flags (name -> takes a value), read from its own
// options_description through its --help text, so that every flag it has is
// a study key without a second list here. Boost prints one option per line,
// "  --name arg (=default)   text" or "  -x [ --name ] arg   text"; wrapped
// descriptions are indented further (boost/program_options/options_description.cpp).
std::map<std::string, bool> ReadFlags(const Command& c) {
  std::ostringstream help, report;
  std::streambuf* const saved = std::cout.rdbuf(help.rdbuf());
  try {
    c.run({"--help"}, report);
  } catch (...) {
    std::cout.rdbuf(saved);
    throw;
  }
  std::cout.rdbuf(saved);
  std::map<std::string, bool> flags;
  std::istringstream lines(help.str());
  std::string line;
  while (std::getline(lines, line)) {
    if (line.size() < 4 || line.compare(0, 3, "  -") != 0) continue;
    std::string rest = line.substr(2);
    std::string name;
    if (rest.compare(0, 2, "--") == 0) {
      const size_t end = rest.find(' ');
      name = rest.substr(2, end == std::string::npos ? std::string::npos : end - 2);
      rest = end == std::string::npos ? "" : rest.substr(end);
    } else {
      const size_t open = rest.find("[ --"), close = rest.find(" ]");
      if (open == std::string::npos || close == std::string::npos || close < open) continue;
      name = rest.substr(open + 4, close - open - 4);
      rest = rest.substr(close + 2);
    }
    flags[name] = rest.compare(0, 4, " arg") == 0;
  }
  return flags;
}

std::string Dashed(std::string key) {
  for (char& ch : key)
    if (ch == '_') ch = '-';
  return key;
}

// The text of one flag value for a string, integer or float; floats print
// with 17 significant digits, which parse back to the same double.
std::optional<std::string> ScalarText(const toml::node& v) {
  if (const auto* s = v.as_string()) return s->get();
  if (const auto* i = v.as_integer()) return std::to_string(i->get());
  if (const auto* f = v.as_floating_point()) {
    if (!std::isfinite(f->get())) return std::nullopt;
    return Num(f->get());
  }
  return std::nullopt;
}

nlohmann::json ToJson(const toml::node& v) {
  if (const auto* t = v.as_table()) {
    nlohmann::json j = nlohmann::json::object();
    for (auto&& [k, x] : *t) j[std::string(k.str())] = ToJson(x);
    return j;
  }
  if (const auto* a = v.as_array()) {
    nlohmann::json j = nlohmann::json::array();
    for (const auto& x : *a) j.push_back(ToJson(x));
    return j;
  }
  if (const auto* s = v.as_string()) return s->get();
  if (const auto* i = v.as_integer()) return i->get();
  if (const auto* f = v.as_floating_point()) return f->get();
  if (const auto* b = v.as_boolean()) return b->get();
  return nullptr;
}

// One key of a task, from the task or from [defaults].
struct Entry {
  const toml::node* value = nullptr;
  int line = 0;
};

bool NameOk(const std::string& name) {
  static const std::regex kName("[A-Za-z0-9_.-]+");
  return std::regex_match(name, kName) && name[0] != '.' && name != "study.json";
}

// The key (and its line) that a subcommand's error message is about: the
// first --flag it names that the task sets, else a parameter name in quotes
// from the param table, else the first --flag (a missing required flag, at
// the task's line), else the params file for a parameter-file error.
std::pair<std::string, int> KeyOfMessage(const std::string& msg,
                                         const std::map<std::string, Entry>& entries,
                                         int task_line) {
  static const std::regex kFlag("--([A-Za-z][A-Za-z0-9-]*)");
  std::optional<std::pair<std::string, int>> missing;
  for (auto it = std::sregex_iterator(msg.begin(), msg.end(), kFlag); it != std::sregex_iterator();
       ++it) {
    const std::string flag = (*it)[1];
    if (flag == "out") continue;
    std::string key = flag;
    for (char& ch : key)
      if (ch == '-') ch = '_';
    const auto e = entries.find(key);
    if (e != entries.end()) {
      if (key == "param") {
        // "--param NAME: ..." (vehicle/src/params.cc): name the table entry.
        const size_t at = size_t(it->position(0) + it->length(0)) + 1;
        const std::string rest = at < msg.size() ? msg.substr(at) : "";
        const std::string name = rest.substr(0, rest.find_first_of(":= '"));
        if (const auto* t = e->second.value->as_table())
          if (const auto* x = t->get(name)) return {"param." + name, LineOf(x->source())};
      }
      return {key, e->second.line};
    }
    if (!missing) missing = std::make_pair(key, task_line);
  }
  if (const auto e = entries.find("param"); e != entries.end())
    if (const auto* t = e->second.value->as_table())
      for (auto&& [k, x] : *t)
        if (msg.find("'" + std::string(k.str()) + "'") != std::string::npos)
          return {"param." + std::string(k.str()), LineOf(x.source())};
  if (missing) return *missing;
  if (const auto e = entries.find("params"); e != entries.end()) return {"params", e->second.line};
  if (const auto e = entries.find("param"); e != entries.end()) return {"param", e->second.line};
  return {"kind", task_line};
}

}  // namespace

std::vector<std::string> StudyKinds() {
  std::vector<std::string> kinds;
  for (const char* k : kKinds)
    if (FindCommand(k)) kinds.push_back(k);
  return kinds;
}

Study LoadStudy(const std::string& path) {
  Study study;
  study.path = path;
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) throw UsageError("cannot read study file '" + path + "'");
  const toml::table doc = ParseTomlFile(path);

  const std::vector<std::string> kinds = StudyKinds();
  std::string kind_list;
  for (const auto& k : kinds) kind_list += (kind_list.empty() ? "" : ", ") + k;

  const toml::table* defaults = nullptr;
  const toml::array* tasks = nullptr;
  for (auto&& [k, v] : doc) {
    const std::string key(k.str());
    if (key == "defaults" && v.is_table()) defaults = v.as_table();
    else if (key == "task" && v.is_array_of_tables()) tasks = v.as_array();
    else if (key == "defaults" || key == "task")
      Fail(path, LineOf(k.source()), key,
           key == "defaults" ? "must be a table, [defaults]" : "must be an array of tables, [[task]]");
    else
      Fail(path, LineOf(k.source()), key, "unknown top-level key (a study has [defaults] and [[task]])");
  }
  if (!tasks || tasks->empty()) Fail(path, 1, "task", "the study has no [[task]]");

  // The flags of each kind, from the subcommand itself.
  std::map<std::string, std::map<std::string, bool>> flags_of;
  auto flags = [&](const std::string& kind) -> const std::map<std::string, bool>& {
    auto it = flags_of.find(kind);
    if (it == flags_of.end()) it = flags_of.emplace(kind, ReadFlags(*FindCommand(kind))).first;
    return it->second;
  };

  const fs::path study_dir = fs::path(path).parent_path();
  std::map<std::string, int> names;
  std::set<std::string> used_defaults;
  for (const toml::node& node : *tasks) {
    const toml::table& t = *node.as_table();
    const int task_line = LineOf(t.source());
    StudyTask task;
    task.line = task_line;
    // name and kind.
    const toml::node* name = t.get("name");
    if (!name) Fail(path, task_line, "name", "missing (every [[task]] needs a unique name)");
    if (!name->is_string()) Fail(path, LineOf(name->source()), "name", "expected a string, got " + TomlTypeName(*name));
    task.name = name->as_string()->get();
    if (!NameOk(task.name))
      Fail(path, LineOf(name->source()), "name",
           "'" + task.name + "' is not a folder name of [A-Za-z0-9_.-] (not starting with '.')");
    if (const auto seen = names.find(task.name); seen != names.end())
      Fail(path, LineOf(name->source()), "name",
           "duplicate task name '" + task.name + "' (first at line " + std::to_string(seen->second) + ")");
    names[task.name] = LineOf(name->source());
    const toml::node* kind = t.get("kind");
    if (!kind && defaults) kind = defaults->get("kind");
    if (!kind) Fail(path, task_line, "kind", "missing (one of " + kind_list + ")");
    if (!kind->is_string()) Fail(path, LineOf(kind->source()), "kind", "expected a string, got " + TomlTypeName(*kind));
    task.kind = kind->as_string()->get();
    if (std::find(kinds.begin(), kinds.end(), task.kind) == kinds.end())
      Fail(path, LineOf(kind->source()), "kind", "unknown kind '" + task.kind + "' (one of " + kind_list + ")");
    const auto& fl = flags(task.kind);
    task.writes_folder = fl.count("out") > 0;

    // The task's keys, then the [defaults] that are flags of its kind.
    std::map<std::string, Entry> entries;
    for (auto&& [k, v] : t) {
      const std::string key(k.str());
      if (key == "name" || key == "kind") continue;
      const int line = LineOf(k.source());
      if (key == "out") Fail(path, line, key, "set by vbif run (the task's folder is OUT/<name>)");
      if (key == "help" || !fl.count(Dashed(key)))
        Fail(path, line, key, "not a flag of vbif " + task.kind + " (vbif " + task.kind + " --help lists them)");
      entries[key] = {&v, line};
    }
    if (defaults)
      for (auto&& [k, v] : *defaults) {
        const std::string key(k.str());
        if (key == "kind" || key == "help" || key == "out" || !fl.count(Dashed(key))) continue;
        used_defaults.insert(key);
        entries.try_emplace(key, Entry{&v, LineOf(k.source())});
      }
    if (fl.count("model") && !entries.count("model"))
      Fail(path, task_line, "model", "missing (set model in the task or in [defaults])");

    // Translation to the subcommand's words, with a check of each TOML type.
    nlohmann::json spec_flags = nlohmann::json::object();
    std::string params_text, file_text;
    for (const auto& [key, e] : entries) {
      const toml::node& v = *e.value;
      const std::string flag = "--" + Dashed(key);
      const bool takes_value = fl.at(Dashed(key));
      spec_flags[key] = ToJson(v);
      if (v.is_boolean()) {
        if (takes_value) Fail(path, e.line, key, "expected a value for " + flag + ", got a boolean");
        if (v.as_boolean()->get()) task.args.push_back(flag);
        continue;
      }
      if (!takes_value) Fail(path, e.line, key, flag + " is a switch: expected true or false, got " + TomlTypeName(v));
      if (key == "param") {
        // Vehicle-parameter overrides: a table NAME = VALUE, an array of
        // "NAME=VALUE" strings, or one such string (model_options.cc).
        if (const auto* tab = v.as_table()) {
          for (auto&& [pk, pv] : *tab) {
            const auto text = ScalarText(pv);
            if (!text || pv.is_string())
              Fail(path, LineOf(pk.source()), "param." + std::string(pk.str()),
                   "expected a number, got " + TomlTypeName(pv));
            task.args.push_back(flag);
            task.args.push_back(std::string(pk.str()) + "=" + *text);
          }
        } else if (const auto* arr = v.as_array()) {
          for (const auto& x : *arr) {
            if (!x.is_string()) Fail(path, e.line, key, "expected strings NAME=VALUE, got " + TomlTypeName(x));
            task.args.push_back(flag);
            task.args.push_back(x.as_string()->get());
          }
        } else {
          if (!v.is_string()) Fail(path, e.line, key, "expected a table { NAME = VALUE }, got " + TomlTypeName(v));
          task.args.push_back(flag);
          task.args.push_back(v.as_string()->get());
        }
        continue;
      }
      const auto text = ScalarText(v);
      if (!text) {
        if (v.is_floating_point()) Fail(path, e.line, key, "not a finite number");
        Fail(path, e.line, key, "expected a single value (string or number), got " + TomlTypeName(v));
      }
      std::string value = *text;
      if (key == "params" || key == "file") {
        // A parameter file (or a maneuver's file), relative to the study file.
        if (!v.is_string()) Fail(path, e.line, key, "expected a file name, got " + TomlTypeName(v));
        const fs::path p(value);
        value = (p.is_absolute() ? p : study_dir / p).lexically_normal().string();
        if (value.empty()) value = ".";
        std::ifstream in(value, std::ios::binary);
        if (!fs::is_regular_file(value, ec) || !in)
          Fail(path, e.line, key, std::string("cannot read ") + (key == "params" ? "parameter" : "input") +
                                      " file '" + value + "'");
        std::ostringstream ss;
        ss << in.rdbuf();
        (key == "params" ? params_text : file_text) = ss.str();
      }
      task.args.push_back(flag);
      task.args.push_back(value);
    }
    task.spec = {{"name", task.name}, {"kind", task.kind}, {"flags", spec_flags}};
    if (entries.count("params")) task.spec["params_file_text"] = params_text;
    if (entries.count("file")) task.spec["file_text"] = file_text;

    // A dry run: the subcommand's own checks of every value (numbers,
    // choices, ranges, parameter names), stopped at its --out.
    if (task.writes_folder) {
      std::vector<std::string> dry = task.args;
      dry.push_back("--out");
      dry.push_back(kDryRunOut);
      std::ostringstream report;
      std::string msg;
      try {
        FindCommand(task.kind)->run(dry, report);
      } catch (const UsageError& err) {
        msg = err.what();
      } catch (const std::invalid_argument& err) {
        msg = err.what();
      } catch (const std::exception&) {
        // A numerical failure: the inputs passed; the task will fail when run.
      }
      if (!msg.empty() && msg.find(kDryRunOut) == std::string::npos) {
        const auto [key, line] = KeyOfMessage(msg, entries, task_line);
        Fail(path, line, key, "task '" + task.name + "': " + msg);
      }
    }
    study.tasks.push_back(std::move(task));
  }
  if (defaults)
    for (auto&& [k, v] : *defaults) {
      const std::string key(k.str());
      if (key != "kind" && !used_defaults.count(key))
        Fail(path, LineOf(k.source()), key, "in [defaults] but not a flag of any task's kind");
    }
  return study;
}

}  // namespace vbif::cli
