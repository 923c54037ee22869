// LQR design at a steady state of the 5-DoF car (Section 5 of the paper):
// the linearisation x~' = A x~ + B u~ about (x*, u*), u = (gamma, Md), and the
// gain K = -R^{-1} B^T P of the Riccati equation (40), so that the controller
// (42) is u = u* + K (x - x*).
//
// A = df/dx and B = df/du are the exact (AD) Jacobians of the model's right
// side, so B carries every path by which the inputs act: gamma through the
// explicit sin(gamma), cos(gamma) of eq (7) and through the front-wheel
// velocities and slips (10)-(13); Md through the rear-wheel equation and the
// normal loads (17). Eq (7) also has the term -C gamma_ddot in the yaw
// equation (the front wheel's steering inertia); it vanishes at a steady
// state, and like the paper we treat gamma as a static input (the car's
// gamma_ddot, a constructor constant, is 0 by default).
#pragma once

#include <Eigen/Core>
#include <string>

#include "vbif/core/lqr.h"
#include "vbif/vehicle/single_track.h"

namespace vbif::vehicle {

struct Linearization5 {
  Eigen::MatrixXd a;  // 5 x 5, states v, sigma, omega, Omega_r, Omega_f
  Eigen::MatrixXd b;  // 5 x 2, inputs gamma [rad], Md [N m]
  Eigen::VectorXd f;  // the residual f(x*, u*) (zero at a steady state)
};

// A, B at (x, gamma, md). Throws std::invalid_argument if x has the wrong
// size or the model is undefined there.
Linearization5 Linearize5(const SingleTrack5& car, const Eigen::VectorXd& x, double gamma,
                          double md);

// The weights of eq (37): Q = I (5 x 5), R = I/2 (2 x 2).
Eigen::MatrixXd DefaultLqrQ();
Eigen::MatrixXd DefaultLqrR();

struct LqrDesign5 {
  Linearization5 lin;
  CareResult care;  // status, P, K (2 x 5, rows gamma, Md), closed-loop eigenvalues
};

// Linearises at (x, gamma, md) and solves the LQR problem (36) with Q, R.
LqrDesign5 DesignLqr5(const SingleTrack5& car, const Eigen::VectorXd& x, double gamma, double md,
                      const Eigen::MatrixXd& q = DefaultLqrQ(),
                      const Eigen::MatrixXd& r = DefaultLqrR(), const CareOptions& options = {});

}  // namespace vbif::vehicle
