#include "maneuver_file.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <toml++/toml.h>

#include "json_util.h"
#include "toml_util.h"

namespace vbif::cli {
namespace {

namespace fs = std::filesystem;
using vehicle::SimIndex;

constexpr double kDeg = M_PI / 180.0;

// The names of the simulated state (SimIndex order): CSV columns and keys.
const char* const kSimNames[] = {"x", "y", "psi", "v", "sigma", "omega", "Omega_r", "Omega_f"};
const char* const kBodyNames[] = {"v", "sigma", "omega", "Omega_r", "Omega_f"};

int LineOf(const toml::node& n) { return int(n.source().begin.line); }

// One table of the file: its known keys are read through it, and Finish()
// rejects the keys nobody asked for.
class Reader {
 public:
  Reader(const std::string& path, const toml::table& t, std::string prefix, int line)
      : path_(path), t_(t), prefix_(std::move(prefix)), line_(line) {}

  [[noreturn]] void Fail(int line, const std::string& key, const std::string& what) const {
    throw UsageError(path_ + ":" + std::to_string(line) + ": key '" + prefix_ + key + "': " + what);
  }
  [[noreturn]] void FailHere(const std::string& key, const std::string& what) const {
    Fail(line_, key, what);
  }

  const toml::node* Get(const std::string& key) {
    used_.insert(key);
    return t_.get(key);
  }
  const toml::node& Require(const std::string& key, const std::string& hint) {
    const toml::node* n = Get(key);
    if (!n) FailHere(key, "missing" + (hint.empty() ? "" : " (" + hint + ")"));
    return *n;
  }
  int Line(const toml::node& n) const { return LineOf(n); }

  double Number(const toml::node& n, const std::string& key) const {
    if (const auto* i = n.as_integer()) return double(i->get());
    if (const auto* f = n.as_floating_point()) {
      if (!std::isfinite(f->get())) Fail(LineOf(n), key, "not a finite number");
      return f->get();
    }
    Fail(LineOf(n), key, "expected a number, got " + TomlTypeName(n));
  }
  double Number(const std::string& key, double def) {
    const toml::node* n = Get(key);
    return n ? Number(*n, key) : def;
  }
  double RequireNumber(const std::string& key, const std::string& hint = "") {
    return Number(Require(key, hint), key);
  }
  std::string String(const toml::node& n, const std::string& key) const {
    if (!n.is_string()) Fail(LineOf(n), key, "expected a string, got " + TomlTypeName(n));
    return n.as_string()->get();
  }
  bool Bool(const std::string& key, bool def) {
    const toml::node* n = Get(key);
    if (!n) return def;
    if (!n->is_boolean()) Fail(LineOf(*n), key, "expected true or false, got " + TomlTypeName(*n));
    return n->as_boolean()->get();
  }
  std::vector<double> Numbers(const toml::node& n, const std::string& key, std::size_t count) const {
    const auto* a = n.as_array();
    if (!a) Fail(LineOf(n), key, "expected an array of " + std::to_string(count) + " numbers, got " + TomlTypeName(n));
    if (a->size() != count)
      Fail(LineOf(n), key, "expected " + std::to_string(count) + " numbers, got " + std::to_string(a->size()));
    std::vector<double> v;
    for (const auto& x : *a) v.push_back(Number(x, key));
    return v;
  }
  const toml::table& Table(const toml::node& n, const std::string& key) const {
    if (!n.is_table()) Fail(LineOf(n), key, "expected a table, got " + TomlTypeName(n));
    return *n.as_table();
  }

  void Finish(const std::string& known) const {
    for (auto&& [k, v] : t_) {
      const std::string key(k.str());
      if (!used_.count(key)) Fail(int(k.source().begin.line), key, "unknown key (known: " + known + ")");
    }
  }

  const std::string& prefix() const { return prefix_; }
  int line() const { return line_; }

 private:
  const std::string& path_;
  const toml::table& t_;
  std::string prefix_;
  int line_;
  std::set<std::string> used_;
};

int SimIndexOf(const std::string& name) {
  for (int i = 0; i < vehicle::kSimDim; ++i)
    if (name == kSimNames[i]) return i;
  return -1;
}

}  // namespace

ManeuverFile LoadManeuverFile(const std::string& path) {
  ManeuverFile mf;
  mf.path = path;
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) throw UsageError("cannot read maneuver file '" + path + "'");
  {
    std::ifstream in(path, std::ios::binary);
    std::ostringstream ss;
    ss << in.rdbuf();
    mf.text = ss.str();
  }
  toml::table doc = ParseTomlText(mf.text, path);

  vehicle::ManeuverSpec& spec = mf.spec;
  Reader top(path, doc, "", 1);
  top.Get("description");
  if (const auto* d = doc.get("description"); d && !d->is_string())
    top.Fail(LineOf(*d), "description", "expected a string, got " + TomlTypeName(*d));
  spec.t_end = top.RequireNumber("t_end", "the end time [s]");
  if (!(spec.t_end > 0.0)) top.Fail(LineOf(*doc.get("t_end")), "t_end", "must be > 0");
  spec.dt = top.Number("dt", 0.01);
  if (!(spec.dt > 0.0)) top.Fail(LineOf(*doc.get("dt")), "dt", "must be > 0");
  if (spec.t_end / spec.dt > 1e7) top.Fail(LineOf(*doc.get("dt")), "dt", "more than 1e7 output rows");
  spec.standstill_eps = top.Number("standstill_eps", vehicle::kStandstillEps);
  if (spec.standstill_eps < 0.0) top.Fail(LineOf(*doc.get("standstill_eps")), "standstill_eps", "must be >= 0");
  spec.tolerance = top.Number("tolerance", 1e-3);
  if (!(spec.tolerance > 0.0)) top.Fail(LineOf(*doc.get("tolerance")), "tolerance", "must be > 0");
  spec.rtol = top.Number("rtol", 1e-8);
  if (!(spec.rtol > 0.0 && spec.rtol < 1.0)) top.Fail(LineOf(*doc.get("rtol")), "rtol", "must be in (0, 1)");
  spec.atol = top.Number("atol", 1e-8);
  if (!(spec.atol > 0.0)) top.Fail(LineOf(*doc.get("atol")), "atol", "must be > 0");

  if (const toml::node* n = top.Get("initial_state")) {
    Reader r(path, top.Table(*n, "initial_state"), "initial_state.", LineOf(*n));
    for (int i = 0; i < vehicle::kSimDim; ++i) spec.s0[i] = r.Number(kSimNames[i], 0.0);
    r.Finish("x, y, psi, v, sigma, omega, Omega_r, Omega_f");
  }
  if (const toml::node* n = top.Get("limits")) {
    Reader r(path, top.Table(*n, "limits"), "limits.", LineOf(*n));
    if (const toml::node* g = r.Get("gamma_deg")) {
      const auto v = r.Numbers(*g, "gamma_deg", 2);
      if (!(v[0] <= v[1])) r.Fail(LineOf(*g), "gamma_deg", "need [LO, HI] with LO <= HI");
      spec.limits.gamma_min = v[0] * kDeg;
      spec.limits.gamma_max = v[1] * kDeg;
    }
    if (const toml::node* m = r.Get("Md")) {
      const auto v = r.Numbers(*m, "Md", 2);
      if (!(v[0] <= v[1])) r.Fail(LineOf(*m), "Md", "need [LO, HI] with LO <= HI");
      spec.limits.md_min = v[0];
      spec.limits.md_max = v[1];
    }
    r.Finish("gamma_deg, Md");
  }
  // Vehicle parameters: a file relative to the maneuver file, then [param].
  if (const toml::node* n = top.Get("params")) {
    const std::string file = top.String(*n, "params");
    const fs::path p(file);
    const std::string full = (p.is_absolute() ? p : fs::path(path).parent_path() / p).lexically_normal().string();
    if (!fs::is_regular_file(full, ec)) top.Fail(LineOf(*n), "params", "cannot read parameter file '" + full + "'");
    try {
      vehicle::LoadParamsToml(&mf.params, full);
    } catch (const std::invalid_argument& e) {
      top.Fail(LineOf(*n), "params", e.what());
    }
  }
  if (const toml::node* n = top.Get("param")) {
    const toml::table& t = top.Table(*n, "param");
    for (auto&& [k, v] : t) {
      const std::string key = "param." + std::string(k.str());
      const double x = top.Number(v, key);
      try {
        vehicle::SetParam(&mf.params, std::string(k.str()), x);
      } catch (const std::invalid_argument& e) {
        top.Fail(int(k.source().begin.line), key, e.what());
      }
    }
  }
  try {
    vehicle::Validate(mf.params, /*need_wheel_inertia=*/true);
  } catch (const std::invalid_argument& e) {
    const toml::node* where = doc.get("param") ? doc.get("param") : doc.get("params");
    top.Fail(where ? LineOf(*where) : 1, doc.get("param") ? "param" : "params", e.what());
  }

  const toml::node* phases = top.Get("phase");
  if (!phases) top.FailHere("phase", "missing: the maneuver has no [[phase]]");
  if (!phases->is_array_of_tables() || phases->as_array()->empty())
    top.Fail(LineOf(*phases), "phase", "expected [[phase]] tables, got " + TomlTypeName(*phases));
  top.Finish("description, t_end, dt, standstill_eps, tolerance, rtol, atol, initial_state, limits, params, param, phase");

  double last_start = 0.0;
  int index = 0;
  for (const toml::node& node : *phases->as_array()) {
    const int line = LineOf(node);
    mf.phase_lines.push_back(line);
    Reader ph(path, *node.as_table(), "", line);
    vehicle::ManeuverPhase p;
    const std::string pname = "phase " + std::to_string(index) + ": ";
    p.name = ph.String(ph.Require("name", "every [[phase]] needs a name"), "name");

    // start
    const toml::node* sn = ph.Get("start");
    if (!sn) {
      if (index > 0)
        ph.FailHere("start", "missing (a time [s], or { state = \"omega\", value = W, direction = \"down\" })");
    } else if (sn->is_integer() || sn->is_floating_point()) {
      p.start.t = ph.Number(*sn, "start");
      if (index == 0 && p.start.t != 0.0) ph.Fail(LineOf(*sn), "start", "the first phase starts at 0");
      if (index > 0 && !(p.start.t > last_start))
        ph.Fail(LineOf(*sn), "start", "start times must increase (previous " + std::to_string(last_start) + " s)");
      if (index > 0 && !(p.start.t < spec.t_end))
        ph.Fail(LineOf(*sn), "start", "must be before t_end");
      last_start = p.start.t;
    } else if (sn->is_table()) {
      if (index == 0) ph.Fail(LineOf(*sn), "start", "the first phase starts at 0 (an event needs a previous phase)");
      Reader e(path, *sn->as_table(), "start.", LineOf(*sn));
      p.start.at_event = true;
      const toml::node& st = e.Require("state", "x, y, psi, v, sigma, omega, Omega_r or Omega_f");
      const std::string sname = e.String(st, "state");
      const int si = SimIndexOf(sname);
      if (si < 0) e.Fail(LineOf(st), "state", "'" + sname + "' is not one of x, y, psi, v, sigma, omega, Omega_r, Omega_f");
      p.start.state = static_cast<SimIndex>(si);
      p.start.level = e.RequireNumber("value", "the level crossed [SI]");
      p.start.direction = -1;
      if (const toml::node* d = e.Get("direction")) {
        const std::string dir = e.String(*d, "direction");
        if (dir == "down") p.start.direction = -1;
        else if (dir == "up") p.start.direction = 1;
        else if (dir == "either") p.start.direction = 0;
        else e.Fail(LineOf(*d), "direction", "'" + dir + "' is not up, down or either");
      }
      e.Finish("state, value, direction");
    } else {
      ph.Fail(LineOf(*sn), "start", "expected a time [s] or a table { state, value, direction }, got " + TomlTypeName(*sn));
    }

    // target
    {
      const toml::node& tn = ph.Require("target", "a table { type = \"donut\", gamma_deg = 10, Md = 696.7 }");
      Reader t(path, ph.Table(tn, "target"), "target.", LineOf(tn));
      p.target.gamma = t.RequireNumber("gamma_deg", "the steady-state steering angle [deg]") * kDeg;
      p.target.md = t.RequireNumber("Md", "the steady-state driving torque [N m]");
      const toml::node* type = t.Get("type");
      const toml::node* state = t.Get("state");
      if (!type && !state) t.FailHere("type", "missing (cornering, donut or drifting; or give state = { v = ..., ... })");
      if (type && state) t.Fail(LineOf(*state), "state", "give either type or state, not both");
      if (type) {
        const std::string s = t.String(*type, "type");
        if (s == "donut") p.target.type = vehicle::SteadyType::kDonut;
        else if (s == "drifting") p.target.type = vehicle::SteadyType::kDrifting;
        else if (s == "cornering") p.target.type = vehicle::SteadyType::kCornering;
        else t.Fail(LineOf(*type), "type", "'" + s + "' is not cornering, donut or drifting");
      } else {
        p.target.explicit_state = true;
        Reader x(path, t.Table(*state, "state"), "target.state.", LineOf(*state));
        for (int i = 0; i < 5; ++i) p.target.x[i] = x.RequireNumber(kBodyNames[i], "[SI]");
        x.Finish("v, sigma, omega, Omega_r, Omega_f");
      }
      t.Finish("type, gamma_deg, Md, state");
    }

    // controller
    {
      const toml::node& cn = ph.Require("controller", "{ source = \"lqr\" } for the LQR gain with the weights of eq (37)");
      Reader c(path, ph.Table(cn, "controller"), "controller.", LineOf(cn));
      const toml::node& src = c.Require("source", "lqr or explicit");
      const std::string s = c.String(src, "source");
      p.controller.mirror = c.Bool("mirror", false);
      if (s == "lqr") {
        p.controller.source = vehicle::GainSource::kLqr;
        if (const toml::node* q = c.Get("Q")) {
          const auto v = c.Numbers(*q, "Q", 5);
          for (int i = 0; i < 5; ++i) {
            if (!(v[static_cast<std::size_t>(i)] > 0.0)) c.Fail(LineOf(*q), "Q", "weights must be > 0");
            p.controller.q[i] = v[static_cast<std::size_t>(i)];
          }
        }
        if (const toml::node* r = c.Get("R")) {
          const auto v = c.Numbers(*r, "R", 2);
          for (int i = 0; i < 2; ++i) {
            if (!(v[static_cast<std::size_t>(i)] > 0.0)) c.Fail(LineOf(*r), "R", "weights must be > 0");
            p.controller.r[i] = v[static_cast<std::size_t>(i)];
          }
        }
        if (const toml::node* k = c.Get("K")) c.Fail(LineOf(*k), "K", "an lqr controller computes K (use source = \"explicit\")");
        c.Finish("source, Q, R, mirror");
      } else if (s == "explicit") {
        p.controller.source = vehicle::GainSource::kExplicit;
        const toml::node& k = c.Require("K", "[[5 numbers (gamma row)], [5 numbers (Md row)]]");
        const auto* rows = k.as_array();
        if (!rows || rows->size() != 2)
          c.Fail(LineOf(k), "K", "expected 2 rows of 5 numbers, [[...], [...]]");
        for (int i = 0; i < 2; ++i) {
          const auto v = c.Numbers(*rows->get(static_cast<std::size_t>(i)), "K", 5);
          for (int j = 0; j < 5; ++j) p.controller.k(i, j) = v[static_cast<std::size_t>(j)];
        }
        for (const char* key : {"Q", "R"})
          if (const toml::node* w = c.Get(key)) c.Fail(LineOf(*w), key, "weights belong to source = \"lqr\"");
        c.Finish("source, K, mirror");
      } else {
        c.Fail(LineOf(src), "source", "'" + s + "' is not lqr or explicit");
      }
    }
    ph.Finish("name, start, target, controller");
    spec.phases.push_back(p);
    ++index;
  }
  std::string why;
  if (!spec.IsValid(&why)) top.FailHere("phase", why);
  return mf;
}

nlohmann::json PhaseJson(const vehicle::ManeuverPhase& phase, const vehicle::ResolvedPhase& r,
                         const vehicle::PhaseSummary& s) {
  nlohmann::json state = nlohmann::json::object(), err = nlohmann::json::object();
  for (int i = 0; i < 5; ++i) {
    state[kBodyNames[i]] = r.x_star[i];
    err[kBodyNames[i]] = s.final_state_error[i];
  }
  nlohmann::json target = {{"type", vehicle::ToString(r.type)},
                           {"explicit_state", phase.target.explicit_state},
                           {"gamma", r.gamma_star},
                           {"gamma_deg", r.gamma_star * 180.0 / M_PI},
                           {"Md", r.md_star},
                           {"state", state},
                           {"residual", r.residual},
                           {"open_loop_eigenvalues", JsonComplexes(r.open_loop_eigenvalues)}};
  const vehicle::ManeuverController& c = phase.controller;
  nlohmann::json ctl = {{"source", vehicle::ToString(c.source)},
                        {"mirror", c.mirror},
                        {"K", JsonRows(r.k)},
                        {"closed_loop_eigenvalues", JsonComplexes(r.closed_loop_eigenvalues)},
                        {"linearly_stable", r.linearly_stable}};
  if (c.source == vehicle::GainSource::kLqr) {
    ctl["Q"] = std::vector<double>(c.q.data(), c.q.data() + 5);
    ctl["R"] = std::vector<double>(c.r.data(), c.r.data() + 2);
  }
  nlohmann::json start = nlohmann::json::object();
  if (phase.start.at_event)
    start = {{"event", true}, {"state", kSimNames[phase.start.state]}, {"value", phase.start.level},
             {"direction", phase.start.direction}};
  else
    start = {{"event", false}, {"t", phase.start.t}};
  nlohmann::json j = {{"index", s.index},
                      {"name", s.name},
                      {"start", start},
                      {"started", s.started},
                      {"t_start", s.t_start},
                      {"t_end", s.t_end},
                      {"target", target},
                      {"controller", ctl},
                      {"converged", s.converged},
                      {"t_converge", s.converged ? nlohmann::json(s.t_converge) : nlohmann::json()},
                      {"peak_steering_deg", s.peak_steering_deg},
                      {"final_error", s.final_error},
                      {"final_state_error", err},
                      {"saturated_fraction", s.saturated_fraction},
                      {"saturated_fraction_gamma", s.saturated_fraction_gamma},
                      {"saturated_fraction_Md", s.saturated_fraction_md},
                      {"grid_rows", s.rows}};
  return j;
}

}  // namespace vbif::cli
