// Closed-loop maneuvers and LQR weight tuning (maneuver.h).
#include "vbif/vehicle/maneuver.h"

#include <algorithm>
#include <cmath>
#include <nlopt.hpp>
#include <sstream>
#include <stdexcept>

#include "vbif/core/eigen_instances.h"
#include "vbif/vehicle/control.h"

namespace vbif::vehicle {

namespace {

const Eigen::DiagonalMatrix<double, 2> kSu(-1.0, 1.0);

Eigen::DiagonalMatrix<double, 5> Sx() {
  Eigen::Matrix<double, 5, 1> d;
  d << 1.0, -1.0, -1.0, 1.0, 1.0;
  return Eigen::DiagonalMatrix<double, 5>(d);
}

std::string Fmt(double x) {
  std::ostringstream os;
  os.precision(6);
  os << x;
  return os.str();
}

std::string PhaseName(const ManeuverPhase& p, int index) {
  return "phase " + std::to_string(index) + " '" + p.name + "'";
}

// The scaled error e(t) of the header comment.
double ScaledError(const Vec<double, 5>& x, const Vec<double, 5>& x_star) {
  double e = 0.0;
  for (int i = 0; i < 5; ++i)
    e = std::max(e, std::abs(x[i] - x_star[i]) / std::max(std::abs(x_star[i]), 1.0));
  return e;
}

// The unsaturated law (42).
CarInputs Law(const ResolvedPhase& p, const SimState& s) {
  const Vec<double, 2> u =
      Vec<double, 2>(p.gamma_star, p.md_star) + p.k * (BodyState(s) - p.x_star);
  return CarInputs{u[0], u[1], 0.0};
}

}  // namespace

Gain5 MirrorGain(const Gain5& k) { return kSu * k * Sx(); }

SimState MirrorSimState(const SimState& s) {
  SimState m = s;
  m[kSimY] = -s[kSimY];
  m[kSimPsi] = -s[kSimPsi];
  m[kSimSigma] = -s[kSimSigma];
  m[kSimOmega] = -s[kSimOmega];
  return m;
}

Gain5 PublishedGainC() {
  Gain5 k;
  k << -3.2418, 2.0429, -7.9585, -0.0197, -1.1311,  //
      -0.2272, -0.1002, 0.2201, -0.0315, -0.0023;
  return k;
}

Gain5 PublishedGainD() {
  Gain5 k;
  k << 2.1612, 5.2897, -13.0428, 0.1002, 0.9900,  //
      -0.2204, 0.0926, -0.3553, -0.0235, -0.0023;
  return k;
}

InputLimits PaperInputLimits() {
  InputLimits l;
  l.gamma_min = -30.0 * M_PI / 180.0;
  l.gamma_max = 30.0 * M_PI / 180.0;
  l.md_min = 0.0;
  l.md_max = 900.0;
  return l;
}

const char* ToString(GainSource s) {
  switch (s) {
    case GainSource::kLqr: return "lqr";
    case GainSource::kExplicit: return "explicit";
  }
  return "unknown";
}

const char* ToString(ManeuverStatus s) {
  switch (s) {
    case ManeuverStatus::kOk: return "ok";
    case ManeuverStatus::kTargetNotFound: return "target_not_found";
    case ManeuverStatus::kDesignFailed: return "design_failed";
    case ManeuverStatus::kSimulationFailed: return "simulation_failed";
  }
  return "unknown";
}

bool ManeuverSpec::IsValid(std::string* error) const {
  auto fail = [error](const std::string& why) {
    if (error) *error = why;
    return false;
  };
  if (!s0.allFinite()) return fail("ManeuverSpec::s0 must be finite");
  if (!std::isfinite(t_end) || !(t_end > 0.0)) return fail("ManeuverSpec::t_end must be finite and > 0");
  if (!std::isfinite(dt) || !(dt > 0.0)) return fail("ManeuverSpec::dt must be finite and > 0");
  if (t_end / dt > 1e7) return fail("ManeuverSpec::dt: more than 1e7 output rows");
  if (std::isnan(limits.gamma_min) || std::isnan(limits.gamma_max) ||
      !(limits.gamma_min <= limits.gamma_max))
    return fail("ManeuverSpec::limits: need gamma_min <= gamma_max");
  if (std::isnan(limits.md_min) || std::isnan(limits.md_max) || !(limits.md_min <= limits.md_max))
    return fail("ManeuverSpec::limits: need md_min <= md_max");
  if (!std::isfinite(standstill_eps) || standstill_eps < 0.0)
    return fail("ManeuverSpec::standstill_eps must be finite and >= 0");
  if (!std::isfinite(tolerance) || !(tolerance > 0.0))
    return fail("ManeuverSpec::tolerance must be finite and > 0");
  if (!(rtol > 0.0 && rtol < 1.0)) return fail("ManeuverSpec::rtol must be in (0, 1)");
  if (!std::isfinite(atol) || !(atol > 0.0)) return fail("ManeuverSpec::atol must be finite and > 0");
  if (phases.empty()) return fail("ManeuverSpec::phases: no phase");
  double last_time = 0.0;
  for (std::size_t i = 0; i < phases.size(); ++i) {
    const ManeuverPhase& p = phases[i];
    const std::string where = "ManeuverSpec::phases[" + std::to_string(i) + "] ('" + p.name + "')";
    if (i == 0 && (p.start.at_event || p.start.t != 0.0))
      return fail(where + ".start: the first phase starts at t = 0");
    if (i > 0 && !p.start.at_event) {
      if (!std::isfinite(p.start.t) || !(p.start.t > last_time) || !(p.start.t < t_end))
        return fail(where + ".start: start times must increase inside (0, t_end), got " +
                    Fmt(p.start.t));
      last_time = p.start.t;
    }
    if (p.start.at_event) {
      if (p.start.state < kSimX || p.start.state > kSimOmegaF)
        return fail(where + ".start.state: not a state index");
      if (!std::isfinite(p.start.level)) return fail(where + ".start.level must be finite");
      if (p.start.direction < -1 || p.start.direction > 1)
        return fail(where + ".start.direction must be -1, 0 or 1");
    }
    const ManeuverTarget& t = p.target;
    if (!std::isfinite(t.gamma) || !std::isfinite(t.md)) return fail(where + ".target: gamma and Md must be finite");
    if (t.explicit_state && !t.x.allFinite()) return fail(where + ".target.x must be finite");
    if (!t.explicit_state && t.type == SteadyType::kOther)
      return fail(where + ".target.type: cornering, donut or drifting");
    const ManeuverController& c = p.controller;
    if (c.source == GainSource::kLqr) {
      if (!c.q.allFinite() || !(c.q.minCoeff() > 0.0)) return fail(where + ".controller.q: weights must be finite and > 0");
      if (!c.r.allFinite() || !(c.r.minCoeff() > 0.0)) return fail(where + ".controller.r: weights must be finite and > 0");
    } else if (!c.k.allFinite()) {
      return fail(where + ".controller.k must be finite");
    }
  }
  return true;
}

ManeuverStatus ResolvePhase(const SingleTrack5& car, const ManeuverPhase& phase, int index,
                            ResolvedPhase* out, std::string* message) {
  const ManeuverTarget& t = phase.target;
  ResolvedPhase r;
  r.gamma_star = t.gamma;
  r.md_star = t.md;
  const std::string where = PhaseName(phase, index) + ": ";
  const std::string at = " at gamma = " + Fmt(t.gamma * 180.0 / M_PI) + " deg, Md = " + Fmt(t.md) + " N m";
  if (t.explicit_state) {
    r.x_star = t.x;
    SteadyState d;
    try {
      d = Describe5(car, t.x, t.gamma, t.md);
    } catch (const std::exception& e) {
      *message = where + "the model is undefined at the explicit target state (" + e.what() + ")";
      return ManeuverStatus::kTargetNotFound;
    }
    r.type = d.type;
    r.residual = d.residual;
    r.open_loop_eigenvalues = d.eigenvalues;
  } else {
    const SteadyResult found = FindSteadyStates5(car, t.gamma, t.md);
    std::vector<const SteadyState*> matches;
    for (const SteadyState& s : found.states)
      if (s.type == t.type) matches.push_back(&s);
    if (found.status != SteadyStatus::kOk || matches.size() != 1) {
      std::string list;
      for (const SteadyState& s : found.states) list += std::string(list.empty() ? "" : ", ") + ToString(s.type);
      *message = where + (matches.empty() ? "no " : std::to_string(matches.size()) + " ") +
                 ToString(t.type) + " steady state" + (matches.size() > 1 ? "s" : "") + at +
                 (matches.size() > 1 ? " (ambiguous: give the state explicitly)" : "") +
                 "; found: " + (list.empty() ? "none" : list) +
                 (found.status != SteadyStatus::kOk ? " (" + found.message + ")" : "");
      return ManeuverStatus::kTargetNotFound;
    }
    r.x_star = matches[0]->x;
    r.type = matches[0]->type;
    r.residual = matches[0]->residual;
    r.open_loop_eigenvalues = matches[0]->eigenvalues;
  }
  const ManeuverController& c = phase.controller;
  Linearization5 lin;
  try {
    lin = Linearize5(car, r.x_star, r.gamma_star, r.md_star);
  } catch (const std::exception& e) {
    *message = where + "cannot linearise at the target (" + e.what() + ")";
    return ManeuverStatus::kDesignFailed;
  }
  if (c.source == GainSource::kExplicit) {
    r.k = c.mirror ? MirrorGain(c.k) : c.k;
  } else {
    const Eigen::MatrixXd q = c.q.asDiagonal();
    const Eigen::MatrixXd rr = c.r.asDiagonal();
    // Mirrored: design at the mirror image of the target, map the gain back.
    const Vec<double, 5> xd = c.mirror ? Vec<double, 5>(Sx() * r.x_star) : r.x_star;
    const double gd = c.mirror ? -r.gamma_star : r.gamma_star;
    LqrDesign5 d;
    try {
      d = DesignLqr5(car, xd, gd, r.md_star, q, rr);
    } catch (const std::exception& e) {
      *message = where + "LQR design failed: " + e.what();
      return ManeuverStatus::kDesignFailed;
    }
    if (d.care.status != CareStatus::kOk) {
      *message = where + "LQR design failed" + at + ": " + ToString(d.care.status) + ": " +
                 d.care.message;
      return ManeuverStatus::kDesignFailed;
    }
    const Gain5 kd = d.care.k;
    r.k = c.mirror ? MirrorGain(kd) : kd;
  }
  Eigen::EigenSolver<Eigen::MatrixXd> es(Eigen::MatrixXd(lin.a + lin.b * r.k), false);
  r.closed_loop_eigenvalues = es.eigenvalues();
  r.linearly_stable = es.info() == Eigen::Success && r.closed_loop_eigenvalues.real().maxCoeff() < 0.0;
  *out = r;
  return ManeuverStatus::kOk;
}

std::vector<PhaseSummary> SummarizePhases(const ManeuverSpec& spec,
                                          const std::vector<ResolvedPhase>& phases,
                                          const SimulationResult& sim, int last_phase) {
  const int n = last_phase >= 0 ? std::min<int>(last_phase + 1, static_cast<int>(phases.size()))
                                : static_cast<int>(phases.size());
  std::vector<PhaseSummary> out(static_cast<std::size_t>(n));
  const InputLimits& lim = spec.limits;
  for (int k = 0; k < n; ++k) {
    PhaseSummary& s = out[static_cast<std::size_t>(k)];
    s.index = k;
    s.name = spec.phases[static_cast<std::size_t>(k)].name;
  }
  // The rows of each phase are contiguous (modes only increase); a phase's
  // start is its first row, its end the next phase's start or the run's end.
  std::vector<std::vector<const SimulationRow*>> rows(static_cast<std::size_t>(n));
  for (const SimulationRow& r : sim.rows)
    if (r.mode >= 0 && r.mode < n) rows[static_cast<std::size_t>(r.mode)].push_back(&r);
  for (int k = 0; k < n; ++k) {
    PhaseSummary& s = out[static_cast<std::size_t>(k)];
    const auto& pr = rows[static_cast<std::size_t>(k)];
    if (pr.empty()) continue;
    const ResolvedPhase& p = phases[static_cast<std::size_t>(k)];
    s.started = true;
    // An event-started phase begins at the event row, which carries the old
    // mode: the start is the time of the previous phase's last row then.
    const ManeuverPhase& ph = spec.phases[static_cast<std::size_t>(k)];
    s.t_start = k == 0 ? 0.0 : (ph.start.at_event ? pr.front()->t : ph.start.t);
    if (k > 0 && ph.start.at_event) {
      const auto& prev = rows[static_cast<std::size_t>(k - 1)];
      if (!prev.empty() && prev.back()->event >= 0) s.t_start = prev.back()->t;
    }
    s.t_end = sim.t;
    for (int j = k + 1; j < n; ++j)
      if (!rows[static_cast<std::size_t>(j)].empty()) {
        const ManeuverPhase& next = spec.phases[static_cast<std::size_t>(j)];
        s.t_end = next.start.at_event ? pr.back()->t : next.start.t;
        break;
      }
    // Convergence: the last row at which e >= tol.
    double t_bad = -1.0;
    bool any_bad = false;
    int grid = 0, sat = 0, sat_g = 0, sat_m = 0;
    for (const SimulationRow* r : pr) {
      const double e = ScaledError(BodyState(r->s), p.x_star);
      if (!(e < spec.tolerance)) {
        any_bad = true;
        t_bad = r->t;
      }
      s.peak_steering_deg = std::max(s.peak_steering_deg, std::abs(r->u.gamma) * 180.0 / M_PI);
      if (r->event >= 0) continue;
      ++grid;
      const CarInputs raw = Law(p, r->s);
      const bool g = raw.gamma < lim.gamma_min || raw.gamma > lim.gamma_max;
      const bool m = raw.Md < lim.md_min || raw.Md > lim.md_max;
      sat += g || m;
      sat_g += g;
      sat_m += m;
    }
    const SimulationRow* last = pr.back();
    s.final_state_error = BodyState(last->s) - p.x_star;
    s.final_error = ScaledError(BodyState(last->s), p.x_star);
    s.converged = s.final_error < spec.tolerance;
    if (s.converged && any_bad) {
      // The first row after the last bad one (never bad: 0).
      double t_ok = t_bad;
      for (const SimulationRow* r : pr)
        if (r->t > t_bad) {
          t_ok = r->t;
          break;
        }
      s.t_converge = std::max(0.0, t_ok - s.t_start);
    }
    s.rows = grid;
    if (grid > 0) {
      s.saturated_fraction = static_cast<double>(sat) / grid;
      s.saturated_fraction_gamma = static_cast<double>(sat_g) / grid;
      s.saturated_fraction_md = static_cast<double>(sat_m) / grid;
    }
  }
  return out;
}

ManeuverResult RunManeuver(const SingleTrack5& car, const ManeuverSpec& spec,
                           const ManeuverRunOptions& opts) {
  std::string why;
  if (!spec.IsValid(&why)) throw std::invalid_argument(why);
  const int n_all = static_cast<int>(spec.phases.size());
  if (opts.last_phase < -1 || opts.last_phase >= n_all)
    throw std::invalid_argument("ManeuverRunOptions::last_phase: " + std::to_string(opts.last_phase) +
                                " is not a phase index (0.." + std::to_string(n_all - 1) + ")");
  const int n = opts.last_phase >= 0 ? opts.last_phase + 1 : n_all;
  ManeuverResult res;
  res.phases.resize(static_cast<std::size_t>(n));
  for (int k = 0; k < n; ++k) {
    const ManeuverStatus st =
        ResolvePhase(car, spec.phases[static_cast<std::size_t>(k)], k,
                     &res.phases[static_cast<std::size_t>(k)], &res.message);
    if (st != ManeuverStatus::kOk) {
      res.status = st;
      res.failed_phase = k;
      res.phases.resize(static_cast<std::size_t>(k));
      return res;
    }
  }

  SimulationOptions so;
  so.t0 = 0.0;
  so.t_end = spec.t_end;
  so.dt = spec.dt;
  so.initial_mode = 0;
  so.limits = spec.limits;
  so.standstill_eps = spec.standstill_eps;
  so.cvode.rtol = spec.rtol;
  so.cvode.atol = spec.atol;
  for (int k = 1; k < n_all; ++k) {
    const ManeuverPhase& p = spec.phases[static_cast<std::size_t>(k)];
    const bool beyond = k >= n;  // the phase after the last simulated one ends the run
    if (!p.start.at_event) {
      if (beyond) {
        so.t_end = p.start.t;
        break;
      }
      so.mode_switches.push_back({p.start.t, k});
      continue;
    }
    SimEvent e;
    e.name = "start of " + PhaseName(p, k);
    const SimIndex idx = p.start.state;
    const double level = p.start.level;
    e.g = [idx, level](double, const SimState& s, const CarInputs&) { return s[idx] - level; };
    e.direction = p.start.direction;
    e.active_modes = {k - 1};
    if (beyond) {
      e.terminal = true;
      so.events.push_back(e);
      // Should the event not fire, the next timed phase would end phase N.
      for (int j = k + 1; j < n_all; ++j)
        if (!spec.phases[static_cast<std::size_t>(j)].start.at_event) {
          so.t_end = spec.phases[static_cast<std::size_t>(j)].start.t;
          break;
        }
      break;
    }
    e.next_mode = k;
    so.events.push_back(e);
  }
  const std::vector<ResolvedPhase>& ph = res.phases;
  const InputPolicy policy = [&ph](double, const SimState& s, int mode) {
    return Law(ph[static_cast<std::size_t>(mode)], s);  // (42), saturated by SimulateCar5
  };
  res.simulation = SimulateCar5(car, so, spec.s0, policy);
  res.summaries = SummarizePhases(spec, res.phases, res.simulation, n - 1);
  if (res.simulation.ok()) {
    res.status = ManeuverStatus::kOk;
    res.message = res.simulation.message;
  } else {
    res.status = ManeuverStatus::kSimulationFailed;
    res.message = std::string(ToString(res.simulation.status)) + ": " + res.simulation.message;
  }
  return res;
}

// --- Tuning --------------------------------------------------------------------

bool TuneOptions::IsValid(std::string* error) const {
  auto fail = [error](const std::string& why) {
    if (error) *error = why;
    return false;
  };
  if (max_evals < 1) return fail("TuneOptions::max_evals must be >= 1");
  if (!std::isfinite(log10_min) || !std::isfinite(log10_max) || !(log10_min < log10_max))
    return fail("TuneOptions::log10_min/log10_max: need finite log10_min < log10_max");
  if (!std::isfinite(initial_step) || !(initial_step > 0.0))
    return fail("TuneOptions::initial_step must be finite and > 0");
  if (!std::isfinite(saturation_weight) || saturation_weight < 0.0)
    return fail("TuneOptions::saturation_weight must be finite and >= 0");
  if (!std::isfinite(xtol_rel) || xtol_rel < 0.0) return fail("TuneOptions::xtol_rel must be >= 0");
  return true;
}

double TuneCost(const PhaseSummary& s, double phase_duration, double tolerance,
                const TuneOptions& opts, bool failed) {
  const double d = std::max(phase_duration, 0.0);
  if (failed || !s.started) return 3.0 * d;
  const double sat = opts.saturation_weight * s.saturated_fraction;
  if (s.converged) return s.t_converge + sat;
  const double decades = std::clamp(std::log10(std::max(s.final_error, tolerance) / tolerance), 0.0, 6.0);
  return d * (1.0 + decades / 6.0) + sat;
}

namespace {

struct TuneContext {
  const SingleTrack5* car;
  ManeuverSpec spec;
  int phase;
  double duration_hint;  // the phase's nominal duration, for failures
  const TuneOptions* opts;
  TuneResult* result;
  std::vector<std::vector<double>> zs;  // the log-weights of each history entry
};

double Evaluate(TuneContext& c, const std::vector<double>& z, PhaseSummary* summary_out,
                Gain5* k_out) {
  // A point already simulated (NLopt starts with the initial point, which is
  // evaluated first): its cost, without a simulation.
  if (!summary_out && !k_out)
    for (std::size_t i = 0; i < c.zs.size(); ++i)
      if (c.zs[i] == z) return c.result->history[i].cost;
  ManeuverController& ctl = c.spec.phases[static_cast<std::size_t>(c.phase)].controller;
  for (int i = 0; i < 5; ++i) ctl.q[i] = std::pow(10.0, z[static_cast<std::size_t>(i)]);
  for (int i = 0; i < 2; ++i) ctl.r[i] = std::pow(10.0, z[static_cast<std::size_t>(5 + i)]);
  ManeuverRunOptions ro;
  ro.last_phase = c.phase;
  const ManeuverResult r = RunManeuver(*c.car, c.spec, ro);
  ++c.result->evaluations;
  PhaseSummary s;
  double duration = c.duration_hint;
  const bool have = r.summaries.size() > static_cast<std::size_t>(c.phase);
  if (have) {
    s = r.summaries[static_cast<std::size_t>(c.phase)];
    if (s.started) duration = s.t_end - s.t_start;
  }
  const double cost = TuneCost(s, duration, c.spec.tolerance, *c.opts, !r.ok() || !have);
  TuneEvaluation ev{ctl.q, ctl.r, cost, s.converged && r.ok(), s.converged ? s.t_converge : 0.0};
  c.result->history.push_back(ev);
  c.zs.push_back(z);
  if (summary_out) *summary_out = s;
  if (k_out && r.phases.size() > static_cast<std::size_t>(c.phase))
    *k_out = r.phases[static_cast<std::size_t>(c.phase)].k;
  return cost;
}

}  // namespace

TuneResult TuneLqrWeights(const SingleTrack5& car, const ManeuverSpec& spec_in, int phase,
                          const TuneOptions& opts) {
  std::string why;
  if (!spec_in.IsValid(&why)) throw std::invalid_argument(why);
  if (!opts.IsValid(&why)) throw std::invalid_argument(why);
  if (phase < 0 || phase >= static_cast<int>(spec_in.phases.size()))
    throw std::invalid_argument("TuneLqrWeights: phase " + std::to_string(phase) +
                                " is not a phase index (0.." +
                                std::to_string(spec_in.phases.size() - 1) + ")");
  TuneResult result;
  TuneContext c{&car, spec_in, phase, 0.0, &opts, &result, {}};
  ManeuverPhase& p = c.spec.phases[static_cast<std::size_t>(phase)];
  if (p.controller.source != GainSource::kLqr) {
    p.controller = ManeuverController();  // eq (37)
    p.controller.mirror = false;
  }
  // The targets of phases 0..N are found once (MDBM dominates a short run)
  // and then given explicitly: the same states in every evaluation.
  for (int k = 0; k <= phase; ++k) {
    ManeuverPhase& pk = c.spec.phases[static_cast<std::size_t>(k)];
    if (pk.target.explicit_state) continue;
    ResolvedPhase rp;
    std::string msg;
    if (ResolvePhase(car, pk, k, &rp, &msg) != ManeuverStatus::kOk) throw std::invalid_argument(msg);
    pk.target.explicit_state = true;
    pk.target.x = rp.x_star;
  }
  // Nominal duration: to the next timed start, else to t_end.
  c.duration_hint = c.spec.t_end - (p.start.at_event ? 0.0 : p.start.t);
  for (std::size_t j = static_cast<std::size_t>(phase) + 1; j < c.spec.phases.size(); ++j)
    if (!c.spec.phases[j].start.at_event) {
      c.duration_hint = c.spec.phases[j].start.t - (p.start.at_event ? 0.0 : p.start.t);
      break;
    }

  const std::size_t dim = 7;
  std::vector<double> z(dim);
  for (int i = 0; i < 5; ++i)
    z[static_cast<std::size_t>(i)] = std::clamp(std::log10(p.controller.q[i]), opts.log10_min, opts.log10_max);
  for (int i = 0; i < 2; ++i)
    z[static_cast<std::size_t>(5 + i)] = std::clamp(std::log10(p.controller.r[i]), opts.log10_min, opts.log10_max);

  Evaluate(c, z, nullptr, nullptr);
  result.initial = result.history.front();
  result.best = result.initial;
  std::vector<double> z_best = z;
  if (opts.max_evals > 1) {
    nlopt::opt o(nlopt::LN_SBPLX, static_cast<unsigned>(dim));
    o.set_lower_bounds(std::vector<double>(dim, opts.log10_min));
    o.set_upper_bounds(std::vector<double>(dim, opts.log10_max));
    o.set_initial_step(std::vector<double>(dim, opts.initial_step));
    o.set_maxeval(opts.max_evals - 1);
    o.set_xtol_rel(opts.xtol_rel);
    auto f = [](const std::vector<double>& x, std::vector<double>&, void* data) {
      TuneContext& ctx = *static_cast<TuneContext*>(data);
      const double cost = Evaluate(ctx, x, nullptr, nullptr);
      return cost;
    };
    o.set_min_objective(f, &c);
    double f_opt = 0.0;
    std::vector<double> x = z;
    try {
      const nlopt::result rc = o.optimize(x, f_opt);
      switch (rc) {
        case nlopt::MAXEVAL_REACHED: result.message = "NLopt LN_SBPLX: max-evals reached"; break;
        case nlopt::XTOL_REACHED: result.message = "NLopt LN_SBPLX: converged (xtol_rel)"; break;
        case nlopt::FTOL_REACHED: result.message = "NLopt LN_SBPLX: converged (ftol)"; break;
        default: result.message = "NLopt LN_SBPLX: finished (code " + std::to_string(int(rc)) + ")";
      }
    } catch (const std::exception& e) {
      result.message = std::string("NLopt LN_SBPLX stopped: ") + e.what();
    }
  } else {
    result.message = "max-evals 1: the initial weights only";
  }
  // The best evaluation (the first of equal costs).
  for (std::size_t i = 0; i < result.history.size(); ++i)
    if (result.history[i].cost < result.best.cost) {
      result.best = result.history[i];
      z_best = c.zs[i];
    }
  // Re-run the best weights for the gain and the summary (not counted).
  const int evals = result.evaluations;
  const std::size_t hist = result.history.size();
  Evaluate(c, z_best, &result.summary, &result.k);
  result.evaluations = evals;
  result.history.resize(hist);
  return result;
}

}  // namespace vbif::vehicle
