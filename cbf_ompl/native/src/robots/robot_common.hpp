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

// The robot's own rows as a box in a frame rotated about the last axis
// (Robot.input_frame): with z = (c u0 + s u1, -s u0 + c u1, u2, ...),
// lo[i] <= z[i] <= hi[i]. In 2-D the rotation is the whole frame; in 3-D the
// third coordinate (the vertical one) is not rotated.
template <int NU>
struct Frame {
  double c = 1.0, s = 0.0;
  Vec<NU> lo{}, hi{};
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

// The constant-velocity plan of the first-order robots: cover the offset
// delta, whose length in the robot's metric is `dist`, at `speed` in whole
// steps of dt (OpenLoopPlan with c1 = 0).
template <int NU>
inline Plan<NU> constant_velocity_plan(const Vec<NU>& delta, double dist, double speed, double dt) {
  const double steps = std::ceil(dist / (speed * dt) - 1e-9);
  Plan<NU> plan;
  plan.steps = steps < 1.0 ? 1 : static_cast<long>(steps);
  const double T = static_cast<double>(plan.steps) * dt;
  for (int i = 0; i < NU; ++i) plan.c0[i] = delta[i] / T;
  return plan;
}

// max_i |v_i| (the max-norm), left to right as numpy's max.
template <int N>
inline double max_abs(const Vec<N>& v) {
  double m = std::fabs(v[0]);
  for (int i = 1; i < N; ++i) m = std::fmax(m, std::fabs(v[i]));
  return m;
}

// A physical input held for a duration (Robot.terminal_connection).
template <int NU>
struct Piece {
  Vec<NU> w;
  double tau;
};

// A moving obstacle as its CBF row sees it at a step's start (issue 25): the
// robot's reference point relative to the obstacle, p - o(t), where the
// barrier, its gradient and Hessian are evaluated, and the obstacle's
// velocity o'(t) (right-continuous, constant over the piece). The rows with it
// only steer; safety comes from the gate.
template <int D>
struct ObstacleMotion {
  Vec<D> rel_position, velocity;
};

// CLF terms of exact steering (Robot.clf): V, L_f V, L_g V and u_nom.
template <int NU>
struct ClfTerms {
  double V, LfV;
  Vec<NU> LgV, u_nom;
};

}  // namespace cbf
