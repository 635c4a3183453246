// Single integrator p' = u, |u_i| <= v_max (cbf_ompl/robots/single_integrator.py).
#pragma once
#include <cmath>
#include <vector>

#include "robots/robot_common.hpp"

namespace cbf {

struct SingleIntegrator {
  static constexpr int D = 2, NX = 2, NU = 2, relative_degree = 1;
  static constexpr bool tracks_reference = false;
  static constexpr int angle_index = -1;
  using State = Vec<NX>;
  using Input = Vec<NU>;
  struct Local {};

  double v_max = 1.0;

  static SingleIntegrator from_params(const std::vector<double>& p) { return SingleIntegrator{p.at(0)}; }

  static Vec<D> position(const State& q) { return {q[0], q[1]}; }
  Local local(const State&) const { return {}; }

  // HOCBF row of one barrier: -grad(h)^T u <= alpha1 (h - margin).
  template <class Shape>
  Row<NU> cbf_row(const Local&, const State&, double hs, const Vec<D>& g, const Shape&, double al1, double) const {
    return {{-g[0], -g[1]}, al1 * hs};
  }
  void extra_rows(const Local&, const State&, double, std::vector<Row<NU>>&) const {}
  bool box(Input& lo, Input& hi) const {
    lo = {-v_max, -v_max};
    hi = {v_max, v_max};
    return true;
  }
  bool frame(const Local&, const State&, double, Frame& f) const {
    f = {1.0, 0.0, -v_max, v_max, -v_max, v_max};
    return true;
  }
  Input to_input(const Local&, const State&, const Input& u) const { return u; }
  Input to_control(const Local&, const State&, const Input& w) const { return w; }
  Input w_lo() const { return {-v_max, -v_max}; }
  Input w_hi() const { return {v_max, v_max}; }
  State integrate(const State& q, const Input& w, double dt) const { return {q[0] + w[0] * dt, q[1] + w[1] * dt}; }
  double chord_deviation(const State&, const Input&, double) const { return 0.0; }
  bool limits_ok(const State&) const { return true; }

  Plan<NU> open_loop(const State& q0, const State& t, double dt) const {
    const double dx = t[0] - q0[0], dy = t[1] - q0[1];
    // Straight line at the largest speed the box admits (the max-norm distance).
    return constant_velocity_plan(dx, dy, std::fmax(std::fabs(dx), std::fabs(dy)), v_max, dt);
  }
  bool tail_reference(const State& q, const State& t, double dt, Input& u) const {
    u = open_loop(q, t, dt).c0;
    return true;
  }
  ClfTerms<NU> clf(const State& q, const State& t, const State&, const Input&) const {
    const double e0 = q[0] - t[0], e1 = q[1] - t[1];
    return {e0 * e0 + e1 * e1, 0.0, {2.0 * e0, 2.0 * e1}, {0.0, 0.0}};
  }
  double target_error(const State& q, const State& t) const { return norm<2>({q[0] - t[0], q[1] - t[1]}); }
  // A straight step at the largest speed the box admits.
  bool terminal(const State& q, const State& t, double, int slower, std::vector<Piece<NU>>& out) const {
    out.clear();
    const double dx = t[0] - q[0], dy = t[1] - q[1];
    const double dist = std::fmax(std::fabs(dx), std::fabs(dy));
    if (dist == 0.0) return true;
    const double tau = dist / std::ldexp(v_max, -slower);
    out.push_back({{clip(dx / tau, -v_max, v_max), clip(dy / tau, -v_max, v_max)}, tau});
    return true;
  }
  // Culling constants: a row is never active where c_h (h - margin) > c_g |grad h|
  // (p' = u, |p'| <= sqrt(2) v_max); reach_speed bounds |p'| over every admissible input.
  bool cull_constants(double al1, double, double& c_h, double& c_g) const {
    c_h = al1;
    c_g = reach_speed();
    return true;
  }
  double reach_speed() const { return std::sqrt(2.0) * v_max; }
};

}  // namespace cbf
