// Vehicle parameters of the single-track models (Table 1 of the paper), looked
// up by the paper's symbols. l = d + q and m, p, J of eq (8) are derived, never
// set.
#pragma once

#include <string>
#include <vector>

#include "vbif/tire/brush.h"

namespace vbif::vehicle {

struct VehicleParams {
  double m_v = 1200.0;  // vehicle body mass [kg]
  double m_w = 100.0;   // mass of the (merged) front and of the rear wheel [kg]
  double J_G = 2500.0;  // body yaw moment of inertia about G [kg m^2]
  double C = 2.77;      // wheel moment of inertia about the vertical axis [kg m^2]
  double D = 4.5;       // wheel moment of inertia about its spin axis [kg m^2]
  double d = 1.5;       // G to rear axle [m]
  double q = 1.0;       // G to front axle [m]
  double r = 0.3;       // effective wheel radius [m]
  double g = 9.81;      // gravitational acceleration [m/s^2]
  tire::TireParams tire;  // k_x, k_y, a, mu0, mu (the same tire front and rear)

  // Derived quantities, eq (8).
  double l() const { return d + q; }                              // wheelbase [m]
  double m() const { return m_v + 2.0 * m_w; }                    // total mass [kg]
  double p() const { return m_w * (q - d); }                      // [kg m]
  double J() const { return J_G + m_w * (d * d + q * q) + 2.0 * C; }  // [kg m^2]
};

// One settable parameter: its symbol, unit and meaning.
struct ParamInfo {
  const char* name;
  const char* unit;
  const char* description;
};

// The settable parameters, in Table 1 order.
const std::vector<ParamInfo>& ParameterTable();

// The value of the parameter `name` (a settable one or one of the derived
// l, m, p, J). Throws std::invalid_argument for an unknown name.
double GetParam(const VehicleParams& vp, const std::string& name);

// Sets the parameter `name`. Throws std::invalid_argument for an unknown name
// (derived ones included: they cannot be set) or a non-finite value.
void SetParam(VehicleParams* vp, const std::string& name, double value);

// Applies "NAME=VALUE". Throws std::invalid_argument naming the bad part.
void ApplyAssignment(VehicleParams* vp, const std::string& assignment);

// Reads a TOML parameter file of `name = value` lines (units in comments),
// optionally inside a [vehicle] table. Unknown keys, non-numbers and syntax
// errors throw std::invalid_argument naming the file, line and key.
void LoadParamsToml(VehicleParams* vp, const std::string& path);

// Checks physical validity (positive masses and lengths, m_w >= 0, C >= 0,
// 0 < mu, 0 < mu0, ...). Throws std::invalid_argument naming the offending
// parameter and value. `need_wheel_inertia`: the 5-DoF model divides by D.
void Validate(const VehicleParams& vp, bool need_wheel_inertia);

// The parameter set as NAME=VALUE pairs (settable and derived), for run records.
std::vector<std::pair<std::string, double>> ListParams(const VehicleParams& vp);

}  // namespace vbif::vehicle
