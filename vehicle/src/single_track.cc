#include "vbif/vehicle/single_track.h"

#include <cmath>
#include <stdexcept>

namespace vbif::vehicle {

SingleTrack5::SingleTrack5(const VehicleParams& vp, double gamma_ddot)
    : vp_(vp), gamma_ddot_(gamma_ddot) {
  Validate(vp_, /*need_wheel_inertia=*/true);
  if (!std::isfinite(gamma_ddot)) throw std::invalid_argument("gamma_ddot must be finite");
}

std::vector<VariableInfo> SingleTrack5::States() const {
  return {{"v", "m/s", "longitudinal velocity of G"},
          {"sigma", "m/s", "lateral velocity of G"},
          {"omega", "rad/s", "yaw rate"},
          {"Omega_r", "rad/s", "rear wheel speed"},
          {"Omega_f", "rad/s", "front wheel speed"}};
}

std::vector<VariableInfo> SingleTrack5::Params() const {
  return {{"gamma", "rad", "steering angle"}, {"Md", "N m", "driving torque"}};
}

std::vector<VariableInfo> SingleTrack5::SwitchingNames() const {
  return {{"adhesion_rear", "m^2/s^2 N^2/m^4", "rear adhesion ellipse (>= 0 total sliding)"},
          {"adhesion_front", "m^2/s^2 N^2/m^4", "front adhesion ellipse (>= 0 total sliding)"},
          {"Omega_r", "rad/s", "rear wheel speed"},
          {"Omega_f", "rad/s", "front wheel speed"}};
}

std::vector<Eigen::MatrixXd> SingleTrack5::Standstills(const Vec<double, kNumParams>& p) const {
  const double cg = std::cos(p[kGamma]), sg = std::sin(p[kGamma]);
  Eigen::MatrixXd rear = Eigen::MatrixXd::Zero(3, kDim), front = Eigen::MatrixXd::Zero(3, kDim);
  rear(0, kV) = 1.0;  // v_x,r = v, v_y,r = sigma - d omega (10)
  rear(1, kSigma) = 1.0;
  rear(1, kOmega) = -vp_.d;
  rear(2, kOmegaR) = vp_.r;
  front(0, kV) = cg;  // (12), with lat = sigma + q omega
  front(0, kSigma) = sg;
  front(0, kOmega) = vp_.q * sg;
  front(1, kV) = -sg;
  front(1, kSigma) = cg;
  front(1, kOmega) = vp_.q * cg;
  front(2, kOmegaF) = vp_.r;
  return {rear, front};
}

SingleTrack25::SingleTrack25(const VehicleParams& vp) : vp_(vp) {
  Validate(vp_, /*need_wheel_inertia=*/false);
  const double mg = vp_.m() * vp_.g;
  fz_f_ = mg * vp_.d / vp_.l();  // (3)
  fz_r_ = mg * vp_.q / vp_.l();
}

std::vector<VariableInfo> SingleTrack25::States() const {
  return {{"sigma", "m/s", "lateral velocity of G"}, {"omega", "rad/s", "yaw rate"}};
}

std::vector<VariableInfo> SingleTrack25::Params() const {
  return {{"gamma", "rad", "steering angle"}, {"v", "m/s", "longitudinal velocity (constant)"}};
}

std::vector<VariableInfo> SingleTrack25::SwitchingNames() const {
  return {{"saturation_rear", "-", "|tan alpha_r| - tan alpha_cr,r (>= 0 total sliding)"},
          {"saturation_front", "-", "|tan alpha_f| - tan alpha_cr,f (>= 0 total sliding)"}};
}

static_assert(Model<SingleTrack5>);
static_assert(Model<SingleTrack25>);

}  // namespace vbif::vehicle
