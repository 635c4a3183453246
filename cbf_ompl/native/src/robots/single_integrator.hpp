// Single integrator p' = u, |u_i| <= v_max, in D = 2 or 3 workspace dimensions
// (cbf_ompl/robots/single_integrator.py). The state is the position.
#pragma once
#include <cmath>
#include <vector>

#include "robots/robot_common.hpp"

namespace cbf {

template <int Dim>
struct SingleIntegrator {
  static_assert(Dim == 2 || Dim == 3, "a workspace has 2 or 3 dimensions");
  static constexpr int D = Dim, NX = Dim, NU = Dim, relative_degree = 1;
  static constexpr bool tracks_reference = false;
  static constexpr int angle_index = -1;
  using State = Vec<NX>;
  using Input = Vec<NU>;
  struct Local {};

  double v_max = 1.0;

  static SingleIntegrator from_params(const std::vector<double>& p) { return SingleIntegrator{p.at(0)}; }

  static Vec<D> position(const State& q) { return q; }
  Local local(const State&) const { return {}; }

  // HOCBF row of one barrier: -grad(h)^T u <= alpha1 (h - margin).
  template <class Shape>
  Row<NU> cbf_row(const Local&, const State&, double hs, const Vec<D>& g, const Shape&, double al1, double) const {
    Row<NU> r{};
    for (int i = 0; i < D; ++i) r.a[i] = -g[i];
    r.b = al1 * hs;
    return r;
  }
  // Against a moving obstacle: h' = grad(h).(u - o'), so b gains -grad(h).o'.
  template <class Shape>
  Row<NU> cbf_row(const Local& l, const State& q, double hs, const Vec<D>& g, const Shape& s, double al1, double al2,
                  const ObstacleMotion<D>& mo) const {
    Row<NU> r = cbf_row(l, q, hs, g, s, al1, al2);
    r.b -= dot<D>(g, mo.velocity);
    return r;
  }
  void extra_rows(const Local&, const State&, double, std::vector<Row<NU>>&) const {}
  bool box(Input& lo, Input& hi) const {
    lo = w_lo();
    hi = w_hi();
    return true;
  }
  bool frame(const Local&, const State&, double, Frame<NU>& f) const {
    f = {1.0, 0.0, w_lo(), w_hi()};  // the box itself, unrotated
    return true;
  }
  Input to_input(const Local&, const State&, const Input& u) const { return u; }
  Input to_control(const Local&, const State&, const Input& w) const { return w; }
  Input w_lo() const {
    Input v{};
    v.fill(-v_max);
    return v;
  }
  Input w_hi() const {
    Input v{};
    v.fill(v_max);
    return v;
  }
  State integrate(const State& q, const Input& w, double dt) const {
    State out{};
    for (int i = 0; i < D; ++i) out[i] = q[i] + w[i] * dt;
    return out;
  }
  double chord_deviation(const State&, const Input&, double) const { return 0.0; }
  // The motion is the chord walked at constant speed: time-matched too.
  double timed_chord_deviation(const State&, const Input&, double) const { return 0.0; }
  bool limits_ok(const State&) const { return true; }

  Plan<NU> open_loop(const State& q0, const State& t, double dt) const {
    const Vec<D> delta = sub<D>(t, q0);
    // Straight line at the largest speed the box admits (the max-norm distance).
    return constant_velocity_plan<NU>(delta, max_abs<D>(delta), v_max, dt);
  }
  bool tail_reference(const State& q, const State& t, double dt, Input& u) const {
    u = open_loop(q, t, dt).c0;
    return true;
  }
  ClfTerms<NU> clf(const State& q, const State& t, const State&, const Input&) const {
    ClfTerms<NU> out{0.0, 0.0, {}, {}};
    for (int i = 0; i < D; ++i) {
      const double e = q[i] - t[i];
      out.V += e * e;
      out.LgV[i] = 2.0 * e;
    }
    return out;
  }
  double target_error(const State& q, const State& t) const { return norm<D>(sub<D>(q, t)); }
  // A straight step at the largest speed the box admits.
  bool terminal(const State& q, const State& t, double, int slower, std::vector<Piece<NU>>& out) const {
    out.clear();
    const Vec<D> delta = sub<D>(t, q);
    const double dist = max_abs<D>(delta);
    if (dist == 0.0) return true;
    const double tau = dist / std::ldexp(v_max, -slower);
    Piece<NU> pc{{}, tau};
    for (int i = 0; i < D; ++i) pc.w[i] = clip(delta[i] / tau, -v_max, v_max);
    out.push_back(pc);
    return true;
  }
  // Culling constants: a row is never active where c_h (h - margin) > c_g |grad h|
  // (p' = u, |p'| <= sqrt(D) v_max); reach_speed bounds |p'| over every admissible input.
  bool cull_constants(double al1, double, double& c_h, double& c_g) const {
    c_h = al1;
    c_g = reach_speed();
    return true;
  }
  double reach_speed() const { return std::sqrt(static_cast<double>(D)) * v_max; }
};

}  // namespace cbf
