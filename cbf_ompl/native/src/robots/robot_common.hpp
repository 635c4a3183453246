// Types every robot model shares: a QP row, the input frame of the closed-form
// box QP, the affine open-loop plan and a terminal-connection piece.
#pragma once
#include <cmath>
#include <vector>

#include "steer/linalg.hpp"

namespace cbf {

// One linear constraint a^T u <= b on the QP variable.
template <int NU>
struct Row {
  Vec<NU> a;
  double b;
};

// The robot's own rows as a rotated box (Robot.input_frame_s): with
// z = (c u0 + s u1, -s u0 + c u1), lo0 <= z0 <= hi0 and lo1 <= z1 <= hi1.
struct Frame {
  double c, s, lo0, hi0, lo1, hi1;
};

// u_OL(k) = c0 + c1 (k - (K - 1) / 2), k < K (OpenLoopPlan).
template <int NU>
struct Plan {
  Vec<NU> c0{}, c1{};
  long steps = 1;
  Vec<NU> control(long k) const {
    const double s = static_cast<double>(k) - 0.5 * static_cast<double>(steps - 1);
    Vec<NU> u{};
    for (int i = 0; i < NU; ++i) u[i] = c0[i] + c1[i] * s;
    return u;
  }
};

// The constant-velocity plan of the first-order robots: cover the 2-D offset
// (dx, dy), whose length in the robot's metric is `dist`, at `speed` in whole
// steps of dt (OpenLoopPlan with c1 = 0).
inline Plan<2> constant_velocity_plan(double dx, double dy, double dist, double speed, double dt) {
  const double steps = std::ceil(dist / (speed * dt) - 1e-9);
  Plan<2> plan;
  plan.steps = steps < 1.0 ? 1 : static_cast<long>(steps);
  const double T = static_cast<double>(plan.steps) * dt;
  plan.c0 = {dx / T, dy / T};
  return plan;
}

// A physical input held for a duration (Robot.terminal_connection).
template <int NU>
struct Piece {
  Vec<NU> w;
  double tau;
};

// CLF terms of exact steering (Robot.clf): V, L_f V, L_g V and u_nom.
template <int NU>
struct ClfTerms {
  double V, LfV;
  Vec<NU> LgV, u_nom;
};

}  // namespace cbf
