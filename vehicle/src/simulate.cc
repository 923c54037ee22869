// Time simulation of the 5-DoF car with its latent kinematics (simulate.h).
#include "vbif/vehicle/simulate.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>

namespace vbif::vehicle {

SimState MakeSimState(const Eigen::VectorXd& x5, double x, double y, double psi) {
  if (x5.size() != 5) throw std::invalid_argument("MakeSimState: x5 must have 5 components");
  SimState s;
  s << x, y, psi, x5;
  return s;
}

InputPolicy ConstantInputs(double gamma, double md) {
  if (!std::isfinite(gamma) || !std::isfinite(md))
    throw std::invalid_argument("ConstantInputs: gamma and Md must be finite");
  return [gamma, md](double, const SimState&, int) { return CarInputs{gamma, md, 0.0}; };
}

SimEvent YawRateSection(double omega_ref, const std::string& name) {
  SimEvent e;
  e.name = name;
  e.g = [omega_ref](double, const SimState& s, const CarInputs&) {
    return s[kSimOmega] - omega_ref;
  };
  e.direction = 1;
  return e;
}

CvodeOptions SimulationOptions::DefaultCvode() {
  CvodeOptions o;
  o.method = CvodeMethod::kBdf;
  o.rtol = 1e-8;
  o.atol = 1e-8;
  o.max_steps = 50000000;
  o.max_step = 0.1;
  // A Newton matrix at every step: near standstill the tire stiffness grows
  // like 1/|r Omega| and changes fast along the solution; with CVODE's default
  // reuse the corrector stalls there (error test failures at h ~ 1e-7 s on
  // the orbit through the full stop at Md = 696.7 N m).
  o.jacobian_update_interval = 1;
  return o;
}

bool SimulationOptions::IsValid(std::string* error) const {
  auto fail = [error](const std::string& why) {
    if (error) *error = why;
    return false;
  };
  if (!std::isfinite(t0)) return fail("SimulationOptions::t0 must be finite");
  if (!std::isfinite(t_end) || !(t_end > t0)) return fail("SimulationOptions::t_end must be finite and > t0");
  if (!std::isfinite(dt) || !(dt > 0.0)) return fail("SimulationOptions::dt must be finite and > 0");
  if ((t_end - t0) / dt > 1e7) return fail("SimulationOptions::dt: more than 1e7 output rows");
  if (initial_mode < 0) return fail("SimulationOptions::initial_mode must be >= 0");
  double last = t0;
  for (const ModeSwitch& m : mode_switches) {
    if (!std::isfinite(m.t) || !(m.t > last) || !(m.t < t_end))
      return fail("SimulationOptions::mode_switches: times must increase inside (t0, t_end), got " +
                  std::to_string(m.t));
    if (m.mode < 0) return fail("SimulationOptions::mode_switches: mode must be >= 0");
    last = m.t;
  }
  for (const SimEvent& e : events) {
    if (!e.g) return fail("SimulationOptions::events: event '" + e.name + "' has no function");
    if (e.direction < -1 || e.direction > 1)
      return fail("SimulationOptions::events: direction of '" + e.name + "' must be -1, 0 or 1");
  }
  const InputLimits& l = limits;
  if (std::isnan(l.gamma_min) || std::isnan(l.gamma_max) || !(l.gamma_min <= l.gamma_max))
    return fail("SimulationOptions::limits: need gamma_min <= gamma_max");
  if (std::isnan(l.md_min) || std::isnan(l.md_max) || !(l.md_min <= l.md_max))
    return fail("SimulationOptions::limits: need md_min <= md_max");
  if (!std::isfinite(standstill_eps) || standstill_eps < 0.0)
    return fail("SimulationOptions::standstill_eps must be finite and >= 0");
  std::string why;
  if (!cvode.IsValid(&why)) return fail("SimulationOptions::cvode: " + why);
  return true;
}

const char* ToString(SimulationStatus status) {
  switch (status) {
    case SimulationStatus::kSuccess: return "success";
    case SimulationStatus::kStoppedByEvent: return "stopped_by_event";
    case SimulationStatus::kUndefinedStart: return "undefined_start";
    case SimulationStatus::kIntegratorFailure: return "integrator_failure";
  }
  return "unknown";
}

namespace {

// The closed loop: the model, the policy with saturation, the latent kinematics.
struct ClosedLoop {
  const SingleTrack5& car;
  const InputPolicy& policy;
  const InputLimits& limits;
  double C_over_den_sigma, C_over_den_omega;  // sensitivity of (7) to gamma''

  CarInputs Inputs(double t, const SimState& s, int mode) const {
    CarInputs u = policy(t, s, mode);
    u.gamma = std::clamp(u.gamma, limits.gamma_min, limits.gamma_max);
    u.Md = std::clamp(u.Md, limits.md_min, limits.md_max);
    return u;
  }

  EvalStatus Rhs(double t, const SimState& s, int mode, SimState* ds) const {
    const CarInputs u = Inputs(t, s, mode);
    if (!std::isfinite(u.gamma) || !std::isfinite(u.Md) || !std::isfinite(u.gamma_ddot))
      return EvalStatus::kUndefined;
    const Vec<double, 5> x = BodyState(s);
    const Vec<double, 2> p(u.gamma, u.Md);
    Vec<double, 5> dx;
    if (car.Rhs(x, p, &dx) != EvalStatus::kOk) return EvalStatus::kUndefined;
    // The policy's gamma'' on top of the model's own: -C gamma'' enters the
    // yaw moment of (7), so sigma' gains p C gamma''/(Jm - p^2) and omega'
    // loses m C gamma''/(Jm - p^2).
    dx[SingleTrack5::kSigma] += C_over_den_sigma * u.gamma_ddot;
    dx[SingleTrack5::kOmega] -= C_over_den_omega * u.gamma_ddot;
    const Vec<double, 5> lat = LatentRhs5<double>(x, s[kSimPsi]);  // (6)
    *ds << lat[0], lat[1], lat[2], dx;
    return EvalStatus::kOk;
  }
};

struct WatchedEvent {
  int index;  // result event index
  const SimEvent* user;  // null: model switching function index - num user events
  int switch_index;
};

}  // namespace

SimulationResult SimulateCar5(const SingleTrack5& car_in, const SimulationOptions& opts,
                              const SimState& s0, const InputPolicy& policy) {
  std::string why;
  if (!opts.IsValid(&why)) throw std::invalid_argument(why);
  if (!s0.allFinite()) throw std::invalid_argument("SimulateCar5: s0 is not finite");
  if (!policy) throw std::invalid_argument("SimulateCar5: empty policy");
  const auto wall0 = std::chrono::steady_clock::now();

  VehicleParams vp = car_in.params();
  if (opts.standstill_eps > 0.0) vp.tire.standstill_eps = opts.standstill_eps;
  const SingleTrack5 car(vp, car_in.gamma_ddot());
  const double den = vp.J() * vp.m() - vp.p() * vp.p();
  const ClosedLoop loop{car, policy, opts.limits, vp.p() * vp.C / den, vp.m() * vp.C / den};

  SimulationResult res;
  for (const SimEvent& e : opts.events) res.event_names.push_back(e.name);
  if (opts.log_switching)
    for (const VariableInfo& v : car.SwitchingNames()) res.event_names.push_back(v.name);
  const int num_user = static_cast<int>(opts.events.size());

  // The output grid t0, t0 + dt, ..., and t_end.
  std::vector<double> grid;
  const long n_grid = static_cast<long>(std::floor((opts.t_end - opts.t0) / opts.dt * (1.0 + 1e-12)));
  for (long k = 0; k <= n_grid; ++k) grid.push_back(opts.t0 + static_cast<double>(k) * opts.dt);
  if (opts.t_end - grid.back() > 1e-9 * opts.dt) grid.push_back(opts.t_end);
  else grid.back() = opts.t_end;

  double t = opts.t0;
  SimState s = s0;
  int mode = opts.initial_mode;
  auto make_row = [&](double tt, const SimState& ss, int md, int ev, int dir) {
    SimulationRow row;
    row.t = tt;
    row.s = ss;
    row.u = loop.Inputs(tt, ss, md);
    row.mode = md;
    row.event = ev;
    row.direction = dir;
    return row;
  };
  res.t = t;
  res.s = s;
  res.mode = mode;
  {
    SimState ds;
    if (loop.Rhs(t, s, mode, &ds) != EvalStatus::kOk || !ds.allFinite()) {
      res.status = SimulationStatus::kUndefinedStart;
      res.message =
          "the model is undefined at the initial state (a wheel and its centre at rest: set "
          "standstill_eps > 0, e.g. 1e-3 m/s)";
      res.wall_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
      return res;
    }
  }
  res.rows.push_back(make_row(t, s, mode, -1, 0));
  std::size_t next_grid = 1;
  std::size_t next_switch = 0;

  CvodeIntegrator integrator;
  res.status = SimulationStatus::kSuccess;
  res.message = "reached t_end";
  bool stop = false;
  int closert_restarts = 0;
  while (!stop && t < opts.t_end) {
    const double seg_end =
        next_switch < opts.mode_switches.size() ? opts.mode_switches[next_switch].t : opts.t_end;
    // The events watched in this mode.
    std::vector<WatchedEvent> watched;
    bool need_stop = false;
    for (int i = 0; i < num_user; ++i) {
      const SimEvent& e = opts.events[static_cast<std::size_t>(i)];
      if (!e.active_modes.empty() &&
          std::find(e.active_modes.begin(), e.active_modes.end(), mode) == e.active_modes.end())
        continue;
      watched.push_back({i, &e, -1});
      need_stop = need_stop || e.terminal || e.next_mode >= 0;
    }
    if (opts.log_switching)
      for (int k = 0; k < SingleTrack5::kNumSwitching; ++k) watched.push_back({num_user + k, nullptr, k});

    const int seg_mode = mode;
    OdeProblem prob;
    prob.rhs = [&loop, seg_mode](double tt, const Eigen::VectorXd& y, Eigen::VectorXd* dy) {
      SimState ds;
      const EvalStatus st = loop.Rhs(tt, y, seg_mode, &ds);
      if (st == EvalStatus::kOk) *dy = ds;
      return st;
    };
    prob.num_roots = static_cast<int>(watched.size());
    if (prob.num_roots > 0) {
      prob.roots = [&loop, &car, &watched, seg_mode](double tt, const Eigen::VectorXd& y,
                                                     Eigen::VectorXd* g) {
        const SimState ss = y;
        const CarInputs u = loop.Inputs(tt, ss, seg_mode);
        Vec<double, SingleTrack5::kNumSwitching> h;
        bool have_h = false;
        for (std::size_t i = 0; i < watched.size(); ++i) {
          if (watched[i].user) {
            (*g)[static_cast<Eigen::Index>(i)] = watched[i].user->g(tt, ss, u);
          } else {
            if (!have_h) {
              car.Switching<double>(BodyState(ss), Vec<double, 2>(u.gamma, u.Md), &h);
              have_h = true;
            }
            (*g)[static_cast<Eigen::Index>(i)] = h[watched[i].switch_index];
          }
        }
      };
    }
    std::vector<double> outs;
    // A grid time at a mode switch belongs to the next segment (the new mode's
    // inputs apply from the switch on).
    const bool at_switch = seg_end < opts.t_end;
    for (std::size_t k = next_grid;
         k < grid.size() && (grid[k] < seg_end || (!at_switch && grid[k] <= seg_end)); ++k)
      outs.push_back(grid[k]);
    CvodeOptions co = opts.cvode;
    co.stop_at_root = need_stop;
    const double t_start = t;
    const CvodeResult cr = integrator.Integrate(prob, t, s, seg_end, outs, co);
    ++res.num_segments;
    res.num_steps += cr.num_steps;
    res.num_rhs_evals += cr.num_rhs_evals;
    res.cvode_status = cr.status;

    // Merge the grid outputs and the (direction-filtered) roots in time order.
    std::size_t io = 0;
    auto flush_grid_until = [&](double tt) {
      for (; io < cr.output_times.size() && cr.output_times[io] <= tt; ++io) {
        res.rows.push_back(make_row(cr.output_times[io], cr.outputs[io], seg_mode, -1, 0));
        ++next_grid;
      }
    };
    int new_mode = -1;
    for (const OdeRootEvent& r : cr.roots) {
      const WatchedEvent& w = watched[static_cast<std::size_t>(r.index)];
      if (w.user && w.user->direction != 0 && w.user->direction != r.direction) continue;
      flush_grid_until(r.t);
      res.rows.push_back(make_row(r.t, r.x, seg_mode, w.index, r.direction));
      if (w.user && w.user->terminal) {
        stop = true;
        res.status = SimulationStatus::kStoppedByEvent;
        res.message = "stopped by event '" + w.user->name + "' at t = " + std::to_string(r.t);
      }
      if (w.user && w.user->next_mode >= 0) new_mode = w.user->next_mode;
    }
    flush_grid_until(cr.t);
    t = cr.t;
    s = cr.x;
    // CVODE stops with CV_CLOSERT ("root found at and very near t") when a
    // root function is exactly zero at a root and just after it: g = omega -
    // omega_ref is quantised at ulp(omega_ref), so this happens at genuine
    // crossings. A restart from the last state (where CVODE deactivates a
    // root function that is zero at the start) goes past it.
    if (cr.status == CvodeStatus::kOtherFailure && cr.message.find("cvRcheck2") != std::string::npos &&
        cr.t > t_start && ++closert_restarts <= 1000) {
      if (new_mode >= 0) mode = new_mode;
      continue;
    }
    if (!cr.ok()) {
      res.status = SimulationStatus::kIntegratorFailure;
      res.message = std::string("CVODE: ") + cr.message;
      break;
    }
    if (new_mode >= 0) mode = new_mode;
    if (cr.status == CvodeStatus::kSuccess && next_switch < opts.mode_switches.size() &&
        seg_end < opts.t_end) {
      mode = opts.mode_switches[next_switch].mode;
      ++next_switch;
    }
  }
  res.t = t;
  res.s = s;
  res.mode = mode;
  res.wall_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  return res;
}

SimTires EvalSimTires(const SingleTrack5& car, const SimulationRow& row) {
  const Vec<double, 5> x = BodyState(row.s);
  const Vec<double, 2> p(row.u.gamma, row.u.Md);
  const Wheels5<double> w = car.EvalWheels(x, p);
  SimTires out;
  const double inf = std::numeric_limits<double>::infinity();
  auto slip = [inf](double num, double roll) {
    return roll != 0.0 ? num / std::abs(roll) : (num == 0.0 ? 0.0 : std::copysign(inf, num));
  };
  out.Sx_r = slip(w.roll_r - w.vx_r, w.roll_r);  // (9)
  out.Sy_r = slip(-w.vy_r, w.roll_r);
  out.Sx_f = slip(w.roll_f - w.vx_f, w.roll_f);
  out.Sy_f = slip(-w.vy_f, w.roll_f);
  car.Switching<double>(x, p, &out.h);
  out.Fx_r = w.rear.forces.Fx;
  out.Fy_r = w.rear.forces.Fy;
  out.Fx_f = w.front.forces.Fx;
  out.Fy_f = w.front.forces.Fy;
  return out;
}

PoincarePeriod DetectPeriod(const SimulationResult& res, int event_index, double rel_tol,
                            int max_crossings_per_period) {
  PoincarePeriod out;
  std::vector<const SimulationRow*> hits;
  for (const SimulationRow& r : res.rows)
    if (r.event == event_index) hits.push_back(&r);
  if (hits.size() < 2) {
    out.message = "fewer than two section crossings";
    return out;
  }
  // The state's range over the second half of the run (the scale of the error).
  const double t_half = 0.5 * (res.rows.front().t + res.rows.back().t);
  Vec<double, 5> lo = Vec<double, 5>::Constant(std::numeric_limits<double>::infinity());
  Vec<double, 5> hi = -lo;
  for (const SimulationRow& r : res.rows) {
    if (r.t < t_half) continue;
    lo = lo.cwiseMin(BodyState(r.s));
    hi = hi.cwiseMax(BodyState(r.s));
  }
  const Vec<double, 5> range = (hi - lo).cwiseMax(1e-12);
  const std::size_t n = hits.size();
  double best = std::numeric_limits<double>::infinity();
  for (int k = 1; k <= max_crossings_per_period && static_cast<std::size_t>(k) < n; ++k) {
    const SimulationRow& a = *hits[n - 1 - static_cast<std::size_t>(k)];
    const SimulationRow& b = *hits[n - 1];
    const double err =
        ((BodyState(b.s) - BodyState(a.s)).cwiseQuotient(range)).cwiseAbs().maxCoeff();
    best = std::min(best, err);
    if (err <= rel_tol) {
      out.found = true;
      out.crossings_per_period = k;
      out.t_start = a.t;
      out.t_end = b.t;
      out.period = b.t - a.t;
      out.return_error = err;
      out.message = "periodic: returns after " + std::to_string(k) + " crossing(s)";
      return out;
    }
  }
  out.return_error = best;
  out.message = "no return within rel_tol (best " + std::to_string(best) + ")";
  return out;
}

}  // namespace vbif::vehicle
