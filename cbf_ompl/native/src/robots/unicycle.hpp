// Unicycle controlled through its look-ahead point (the paper's Example 1,
// cbf_ompl/robots/unicycle.py): the QP variable u is the look-ahead point's
// velocity, v = e.u, omega = n.u / d; barriers are evaluated at the reference
// point, whose motion is p' = e e^T u. Exact integration: circular arcs.
//
// In 3-D (D = 3) it is a unicycle with a climb rate: state (x, y, z, yaw),
// physical input w = (v, omega, vz), x' = v cos yaw, y' = v sin yaw, z' = vz,
// yaw' = omega, |vz| <= vz_max; the look-ahead point (x + d cos yaw,
// y + d sin yaw, z) lies in the horizontal plane, and the QP variable is its
// velocity u = (e^T-part, n^T-part, vz): v = e.u_xy, omega = n.u_xy / d,
// vz = u_z. The reference point moves as p' = (e e^T u_xy, u_z). Exact
// integration: a helix (the planar arc, z linear in time).
#pragma once
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <vector>

#include "robots/robot_common.hpp"

namespace cbf {

template <int Dim>
struct Unicycle {
  static_assert(Dim == 2 || Dim == 3, "a workspace has 2 or 3 dimensions");
  static constexpr int D = Dim, NX = Dim + 1, NU = Dim, relative_degree = 1;
  static constexpr bool tracks_reference = false;
  static constexpr int angle_index = Dim;  // the yaw follows the position
  using State = Vec<NX>;
  using Input = Vec<NU>;
  struct Local {
    double c, s;
  };

  double v_min = 0.0, v_max = 1.0, om_min = -3.0, om_max = 3.0, d = 0.2;
  bool paper_clf = false;
  double vz_max = 1.0;  // the climb-rate bound (3-D only)

  static Unicycle from_params(const std::vector<double>& p) {
    Unicycle r;
    r.v_min = p.at(0);
    r.v_max = p.at(1);
    r.om_min = p.at(2);
    r.om_max = p.at(3);
    r.d = p.at(4);
    r.paper_clf = p.at(5) != 0.0;
    if constexpr (D == 3) r.vz_max = p.at(6);
    return r;
  }

  static Vec<D> position(const State& q) {
    Vec<D> p{};
    for (int i = 0; i < D; ++i) p[i] = q[i];
    return p;
  }
  Local local(const State& q) const { return heading(q[angle_index]); }

  // -grad(h)^T p'(u) <= alpha1 (h - margin), p' = (e e^T u_xy, u_z).
  template <class Shape>
  Row<NU> cbf_row(const Local& l, const State&, double hs, const Vec<D>& g, const Shape&, double al1,
                  double) const {
    const double cc = l.c * l.c, cs = l.c * l.s, ss = l.s * l.s;
    Row<NU> r{};
    r.a[0] = -(g[0] * cc + g[1] * cs);
    r.a[1] = -(g[0] * cs + g[1] * ss);
    if constexpr (D == 3) r.a[2] = -g[2];
    r.b = al1 * hs;
    return r;
  }
  // Against a moving obstacle: h' = grad(h).(p'(u) - o'), so b gains -grad(h).o'.
  template <class Shape>
  Row<NU> cbf_row(const Local& l, const State& q, double hs, const Vec<D>& g, const Shape& s, double al1, double al2,
                  const ObstacleMotion<D>& mo) const {
    Row<NU> r = cbf_row(l, q, hs, g, s, al1, al2);
    r.b -= dot<D>(g, mo.velocity);
    return r;
  }
  void extra_rows(const Local& l, const State&, double, std::vector<Row<NU>>& rows) const {
    const double c = l.c, s = l.s;
    rows.push_back({planar(c, s), v_max});
    rows.push_back({planar(-c, -s), -v_min});
    rows.push_back({planar(-s / d, c / d), om_max});
    rows.push_back({planar(s / d, -c / d), -om_min});
    if constexpr (D == 3) {
      rows.push_back({{0.0, 0.0, 1.0}, vz_max});
      rows.push_back({{0.0, 0.0, -1.0}, vz_max});
    }
  }
  bool box(Input&, Input&) const { return false; }
  bool frame(const Local& l, const State&, double, Frame<NU>& f) const {
    f.c = l.c;
    f.s = l.s;
    f.lo[0] = v_min;
    f.hi[0] = v_max;
    f.lo[1] = d * om_min;
    f.hi[1] = d * om_max;
    if constexpr (D == 3) {
      f.lo[2] = -vz_max;
      f.hi[2] = vz_max;
    }
    return true;
  }
  Input to_input(const Local& l, const State&, const Input& u) const {
    Input w{};
    w[0] = l.c * u[0] + l.s * u[1];
    w[1] = (-l.s * u[0] + l.c * u[1]) / d;
    if constexpr (D == 3) w[2] = u[2];
    return w;
  }
  // The QP variable of a physical input: u = M(theta) w (Unicycle.input_to_control).
  Input to_control(const Local& l, const State&, const Input& w) const {
    Input u{};
    u[0] = l.c * w[0] - d * l.s * w[1];
    u[1] = l.s * w[0] + d * l.c * w[1];
    if constexpr (D == 3) u[2] = w[2];
    return u;
  }
  Input w_lo() const {
    if constexpr (D == 3) return {v_min, om_min, -vz_max};
    else return {v_min, om_min};
  }
  Input w_hi() const {
    if constexpr (D == 3) return {v_max, om_max, vz_max};
    else return {v_max, om_max};
  }
  State integrate(const State& q, const Input& w, double dt) const {
    const double yaw = q[angle_index];
    const double half = 0.5 * w[1] * dt;
    const double chord = w[0] * dt * (half != 0.0 ? std::sin(half) / half : 1.0);
    const double mid = yaw + half;
    State out{};
    out[0] = q[0] + chord * std::cos(mid);
    out[1] = q[1] + chord * std::sin(mid);
    if constexpr (D == 3) out[2] = q[2] + w[2] * dt;
    out[angle_index] = wrap_angle(yaw + w[1] * dt);
    return out;
  }
  // Unicycle.chord_deviation, the same cases. 2-D: the arc's sagitta
  // R (1 - cos x) = |v| dt sin(x/2)^2 / x, x = |omega| dt / 2, the largest
  // distance of the arc from its chord for a turn of at most a full circle
  // (x <= pi); beyond it the sagitta no longer bounds the arc, and the circle's
  // diameter 2 |v| / |omega| does (every point of the circle is within it of the
  // start, which is on the chord).
  // 3-D: min(|v| |omega| dt^2 / 8, 2 |v| / |omega|): the helix minus the chord
  // point at the same time fraction vanishes at both ends and has the second
  // derivative of the planar arc, of norm |v| |omega| (the height is linear in
  // time on both), so it is at most |v| |omega| dt^2 / 8; and both points lie in
  // the circle's disc horizontally, at the same height.
  double chord_deviation(const State&, const Input& w, double dt) const {
    const double speed = std::fabs(w[0]), rate = std::fabs(w[1]);
    const double diameter = rate > 0.0 ? 2.0 * speed / rate : std::numeric_limits<double>::infinity();
    if constexpr (D == 3) {
      return std::fmin(speed * rate * dt * dt / 8.0, diameter);
    } else {
      const double x = std::fabs(0.5 * w[1] * dt);
      if (!(x > 0.0)) return 0.0;
      if (x > kPi) return diameter;
      const double sn = std::sin(0.5 * x);
      return speed * dt * (sn * sn) / x;
    }
  }
  // The bound the gate uses against moving obstacles: |x(s) - c(s)| <= dev at
  // the SAME s in [0, dt], c(s) = x(0) + (s / dt)(x(dt) - x(0)) the chord
  // walked in time (the obstacle is compared with the robot at matching
  // times, so the sagitta, a distance to the chord SET, is not enough).
  // min(|v| |omega| dt^2 / 8, 2 |v| / |omega|), in 2-D and 3-D. Proof:
  // e(s) = x(s) - c(s) vanishes at s = 0 and s = dt and e'' = x'' (c is
  // linear in s); the reference point moves on a circle (a helix in 3-D) at
  // speed |v| turning at |omega|, so |x''| = |v| |omega| horizontally and 0
  // vertically. For a unit u, f = u.e has f(0) = f(dt) = 0 and |f''| <= M =
  // |v||omega|, so phi = f - M s (dt - s) / 2 is convex (phi'' = f'' + M >= 0)
  // with phi(0) = phi(dt) = 0, hence phi <= 0 and f(s) <= M s (dt - s) / 2 <=
  // M dt^2 / 8; take u = e(s) / |e(s)|. And x(s), c(s) both lie in the closed
  // disc of the circle of radius |v| / |omega| horizontally (c(s) on a chord
  // of it, the disc convex), at the same height (z linear in s on both), so
  // |e(s)| <= 2 |v| / |omega|. omega = 0: a straight line at constant speed,
  // e = 0. In 2-D it is >= chord_deviation: with R = |v| / |omega| and
  // x = |omega| dt / 2 <= pi the sagitta R (1 - cos x) <= R x^2 / 2 =
  // |v||omega| dt^2 / 8 and <= 2 R; beyond pi both are 2 R (R x^2 / 2 > 2 R).
  double timed_chord_deviation(const State&, const Input& w, double dt) const {
    const double speed = std::fabs(w[0]), rate = std::fabs(w[1]);
    if (!(rate > 0.0)) return 0.0;
    return std::fmin(speed * rate * dt * dt / 8.0, 2.0 * speed / rate);
  }
  bool limits_ok(const State&) const { return true; }

  Vec<D> lookahead_point(const State& q) const {
    const Local l = heading(q[angle_index]);
    Vec<D> p = position(q);
    p[0] = q[0] + d * l.c;
    p[1] = q[1] + d * l.s;
    return p;
  }
  // The look-ahead point on the straight line between the two look-ahead
  // points, at v_max (in 3-D at v_max horizontally and vz_max vertically,
  // whichever takes more steps).
  Plan<NU> open_loop(const State& q0, const State& t, double dt) const {
    const Vec<D> a = lookahead_point(q0), b = lookahead_point(t);
    const Vec<D> delta = sub<D>(b, a);
    const double flat = norm<2>({delta[0], delta[1]});
    if constexpr (D == 2) {
      return constant_velocity_plan<NU>(delta, flat, v_max, dt);
    } else {
      const double horizontal = std::ceil(flat / (v_max * dt) - 1e-9);
      const double vertical = std::ceil(std::fabs(delta[2]) / (vz_max * dt) - 1e-9);
      const double steps = std::fmax(1.0, std::fmax(horizontal, vertical));
      Plan<NU> plan;
      plan.steps = static_cast<long>(steps);
      const double T = static_cast<double>(plan.steps) * dt;
      for (int i = 0; i < NU; ++i) plan.c0[i] = delta[i] / T;
      return plan;
    }
  }
  bool tail_reference(const State& q, const State& t, double dt, Input& u) const {
    u = open_loop(q, t, dt).c0;
    return true;
  }
  Vec<D> error(const State& q, const State& t) const {
    if (paper_clf) return sub<D>(position(q), position(t));
    return sub<D>(lookahead_point(q), lookahead_point(t));
  }
  ClfTerms<NU> clf(const State& q, const State& t, const State&, const Input&) const {
    const Vec<D> e = error(q, t);
    ClfTerms<NU> out{0.0, 0.0, {}, {}};
    if constexpr (D == 2) out.V = e[0] * e[0] + e[1] * e[1];
    else out.V = dot<D>(e, e);
    for (int i = 0; i < D; ++i) out.LgV[i] = 2.0 * e[i];
    return out;
  }
  double target_error(const State& q, const State& t) const { return norm<D>(error(q, t)); }
  // Turn on the spot towards the target, drive straight, turn to its heading; the
  // drive at v_max / 2^slower (Unicycle.terminal_connection). In 3-D the drive
  // is one straight piece (omega = 0) covering the height too, at v_max / 2^slower
  // horizontally and vz_max / 2^slower vertically, whichever takes longer.
  bool terminal(const State& q, const State& t, double, int slower, std::vector<Piece<NU>>& out) const {
    out.clear();
    double heading = q[angle_index];
    const double dx = t[0] - q[0], dy = t[1] - q[1];
    const double dist = norm<2>({dx, dy});
    auto turn = [&](double to) {
      const double ang = wrap_angle(to - heading);
      if (ang != 0.0) {
        const double rate = ang > 0.0 ? om_max : om_min;
        Input w{};
        w[1] = rate;
        out.push_back({w, ang / rate});
      }
      heading = to;
    };
    if (dist > 0.0) turn(std::atan2(dy, dx));
    const double v_cap = std::ldexp(v_max, -slower);
    const double climb = D == 3 ? t[2] - q[2] : 0.0;
    if (D == 2 || climb == 0.0) {
      if (dist > 0.0) {
        Input w{};
        w[0] = v_cap;
        out.push_back({w, dist / v_cap});
      }
    } else {
      // One straight piece climbing as it drives, v and vz in the ratio of
      // the gaps: at v_max / 2^slower or vz_max / 2^slower, whichever part is slower.
      const double vz_cap = std::ldexp(vz_max, -slower);
      const double t_flat = dist / v_cap, t_climb = std::fabs(climb) / vz_cap;
      double v, vz, tau;
      if (t_flat >= t_climb) {
        v = v_cap, vz = std::fmin(std::fabs(climb) / t_flat, vz_cap), tau = t_flat;
      } else {
        v = std::fmin(dist / t_climb, v_cap), vz = vz_cap, tau = t_climb;
      }
      Input w{};
      w[0] = v;
      w[D - 1] = std::copysign(vz, climb);
      out.push_back({w, tau});
    }
    turn(t[angle_index]);
    return true;
  }
  bool cull_constants(double al1, double, double& c_h, double& c_g) const {
    c_h = al1;
    c_g = reach_speed();
    return true;
  }
  // p' = e v (+ vz along z): the reference point moves at |v| <= max(v_max, -v_min)
  // horizontally (and |vz| <= vz_max vertically).
  double reach_speed() const {
    const double vh = std::fmax(v_max, -v_min);
    if constexpr (D == 2) return vh;
    else return std::sqrt(vh * vh + vz_max * vz_max);
  }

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

  static Vec<NU> planar(double a0, double a1) {
    Vec<NU> a{};
    a[0] = a0;
    a[1] = a1;
    return a;
  }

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
