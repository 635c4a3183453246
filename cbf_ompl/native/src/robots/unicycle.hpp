// Unicycle controlled through its look-ahead point (the paper's Example 1,
// cbf_ompl/robots/unicycle.py): the QP variable u is the look-ahead point's
// velocity, v = e.u, omega = n.u / d; barriers are evaluated at the reference
// point, whose motion is p' = e e^T u. Exact integration: circular arcs.
#pragma once
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <vector>

#include "robots/robot_common.hpp"

namespace cbf {

struct Unicycle {
  static constexpr int D = 2, NX = 3, NU = 2, relative_degree = 1;
  static constexpr bool tracks_reference = false;
  static constexpr int angle_index = 2;
  using State = Vec<NX>;
  using Input = Vec<NU>;
  struct Local {
    double c, s;
  };

  double v_min = 0.0, v_max = 1.0, om_min = -3.0, om_max = 3.0, d = 0.2;
  bool paper_clf = false;

  static Unicycle from_params(const std::vector<double>& p) {
    Unicycle r;
    r.v_min = p.at(0);
    r.v_max = p.at(1);
    r.om_min = p.at(2);
    r.om_max = p.at(3);
    r.d = p.at(4);
    r.paper_clf = p.at(5) != 0.0;
    return r;
  }

  static Vec<D> position(const State& q) { return {q[0], q[1]}; }
  Local local(const State& q) const { return heading(q[2]); }

  // -grad(h)^T e e^T u <= alpha1 (h - margin).
  template <class Shape>
  Row<NU> cbf_row(const Local& l, const State&, double hs, const Vec<D>& g, const Shape&, double al1,
                  double) const {
    const double cc = l.c * l.c, cs = l.c * l.s, ss = l.s * l.s;
    return {{-(g[0] * cc + g[1] * cs), -(g[0] * cs + g[1] * ss)}, al1 * hs};
  }
  void extra_rows(const Local& l, const State&, double, std::vector<Row<NU>>& rows) const {
    const double c = l.c, s = l.s;
    rows.push_back({{c, s}, v_max});
    rows.push_back({{-c, -s}, -v_min});
    rows.push_back({{-s / d, c / d}, om_max});
    rows.push_back({{s / d, -c / d}, -om_min});
  }
  bool box(Input&, Input&) const { return false; }
  bool frame(const Local& l, const State&, double, Frame& f) const {
    f = {l.c, l.s, v_min, v_max, d * om_min, d * om_max};
    return true;
  }
  Input to_input(const Local& l, const State&, const Input& u) const {
    return {l.c * u[0] + l.s * u[1], (-l.s * u[0] + l.c * u[1]) / d};
  }
  // The QP variable of a physical input: u = M(theta) w (Unicycle.input_to_control).
  Input to_control(const Local& l, const State&, const Input& w) const {
    return {l.c * w[0] - d * l.s * w[1], l.s * w[0] + d * l.c * w[1]};
  }
  Input w_lo() const { return {v_min, om_min}; }
  Input w_hi() const { return {v_max, om_max}; }
  State integrate(const State& q, const Input& w, double dt) const {
    const double half = 0.5 * w[1] * dt;
    const double chord = w[0] * dt * (half != 0.0 ? std::sin(half) / half : 1.0);
    const double mid = q[2] + half;
    return {q[0] + chord * std::cos(mid), q[1] + chord * std::sin(mid), wrap_angle(q[2] + w[1] * dt)};
  }
  // The arc's sagitta |v| dt sin(x/2)^2 / x, x = |omega| dt / 2.
  double chord_deviation(const State&, const Input& w, double dt) const {
    const double x = std::fabs(0.5 * w[1] * dt);
    if (!(x > 0.0)) return 0.0;
    const double sn = std::sin(0.5 * x);
    return std::fabs(w[0]) * dt * (sn * sn) / x;
  }
  bool limits_ok(const State&) const { return true; }

  Vec<D> lookahead_point(const State& q) const {
    const Local l = heading(q[2]);
    return {q[0] + d * l.c, q[1] + d * l.s};
  }
  // The look-ahead point on the straight line between the two look-ahead points, at v_max.
  Plan<NU> open_loop(const State& q0, const State& t, double dt) const {
    const Vec<D> a = lookahead_point(q0), b = lookahead_point(t);
    const double dx = b[0] - a[0], dy = b[1] - a[1];
    return constant_velocity_plan(dx, dy, norm<2>({dx, dy}), v_max, dt);
  }
  bool tail_reference(const State& q, const State& t, double dt, Input& u) const {
    u = open_loop(q, t, dt).c0;
    return true;
  }
  Vec<D> error(const State& q, const State& t) const {
    if (paper_clf) return {q[0] - t[0], q[1] - t[1]};
    const Vec<D> a = lookahead_point(q), b = lookahead_point(t);
    return {a[0] - b[0], a[1] - b[1]};
  }
  ClfTerms<NU> clf(const State& q, const State& t, const State&, const Input&) const {
    const Vec<D> e = error(q, t);
    return {e[0] * e[0] + e[1] * e[1], 0.0, {2.0 * e[0], 2.0 * e[1]}, {0.0, 0.0}};
  }
  double target_error(const State& q, const State& t) const {
    const Vec<D> e = error(q, t);
    return norm<2>(e);
  }
  // Turn on the spot towards the target, drive straight, turn to its heading; the
  // drive at v_max / 2^slower (Unicycle.terminal_connection).
  bool terminal(const State& q, const State& t, double, int slower, std::vector<Piece<NU>>& out) const {
    out.clear();
    double heading = q[2];
    const double dx = t[0] - q[0], dy = t[1] - q[1];
    const double dist = norm<2>({dx, dy});
    auto turn = [&](double to) {
      const double ang = wrap_angle(to - heading);
      if (ang != 0.0) {
        const double rate = ang > 0.0 ? om_max : om_min;
        out.push_back({{0.0, rate}, ang / rate});
      }
      heading = to;
    };
    if (dist > 0.0) {
      turn(std::atan2(dy, dx));
      const double v = std::ldexp(v_max, -slower);
      out.push_back({{v, 0.0}, dist / v});
    }
    turn(t[2]);
    return true;
  }
  bool cull_constants(double al1, double, double& c_h, double& c_g) const {
    c_h = al1;
    c_g = reach_speed();
    return true;
  }
  // p' = e v: the reference point moves at |v| <= max(v_max, -v_min).
  double reach_speed() const { return std::fmax(v_max, -v_min); }

 private:
  // (cos, sin) of the last two headings asked for, keyed by their bits: an
  // exact-steering step asks for its state's heading twice (frame and CLF)
  // and for the same target heading every step. The same values as calling
  // cos and sin each time, computed once.
  struct Trig {
    std::uint64_t key;
    Local cs;
  };
  mutable Trig trig_[2] = {{kNoKey, {0.0, 0.0}}, {kNoKey, {0.0, 0.0}}};
  mutable int trig_next_ = 0;
  // A NaN pattern no heading is ever given as (angles are wrapped).
  static constexpr std::uint64_t kNoKey = 0x7ff8dead0000beefULL;

  Local heading(double theta) const {
    std::uint64_t key;
    std::memcpy(&key, &theta, sizeof key);
    for (const Trig& t : trig_)
      if (t.key == key) return t.cs;
    Trig& slot = trig_[trig_next_];
    trig_next_ ^= 1;
    slot = {key, {std::cos(theta), std::sin(theta)}};
    return slot.cs;
  }
};

}  // namespace cbf
