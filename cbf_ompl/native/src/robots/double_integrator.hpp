// Double integrator p'' = u, |u_i| <= a_max, |v_i| <= v_max, in D = 2 or 3
// workspace dimensions (cbf_ompl/robots/double_integrator.py; in 3-D the
// translational quadrotor model), the 2-D model per axis: the state is
// (p_0..p_{D-1}, v_0..v_{D-1}). Position barriers have relative
// degree 2: the HOCBF psi1 = h' + alpha1 h, psi2 = psi1' + alpha2 psi1 >= 0 gives
// -grad(h)^T u <= v^T Hess(h) v + alpha1 grad(h).v + alpha2 psi1. Exact steering
// tracks the exact discrete open-loop plan with the CLF V = z^T P z per axis.
#pragma once
#include <cmath>
#include <vector>

#include "robots/robot_common.hpp"

namespace cbf {

template <int Dim>
struct DoubleIntegrator {
  static_assert(Dim == 2 || Dim == 3, "a workspace has 2 or 3 dimensions");
  static constexpr int D = Dim, NX = 2 * Dim, NU = Dim, relative_degree = 2;
  static constexpr bool tracks_reference = true;
  static constexpr int angle_index = -1;
  using State = Vec<NX>;
  using Input = Vec<NU>;
  struct Local {};

  double a_max = 1.0, v_max = 1.0;
  double p00 = 0.0, p01 = 0.0, p11 = 0.0;  // the CLF's P (DoubleIntegrator.clf_matrix)

  static DoubleIntegrator from_params(const std::vector<double>& p) {
    return DoubleIntegrator{p.at(0), p.at(1), p.at(2), p.at(3), p.at(4)};
  }

  static Vec<D> position(const State& q) {
    Vec<D> p{};
    for (int i = 0; i < D; ++i) p[i] = q[i];
    return p;
  }
  static Vec<D> velocity(const State& q) {
    Vec<D> v{};
    for (int i = 0; i < D; ++i) v[i] = q[D + i];
    return v;
  }
  Local local(const State&) const { return {}; }

  template <class Shape>
  Row<NU> cbf_row(const Local&, const State& q, double hs, const Vec<D>& g, const Shape& shape, double al1,
                  double al2) const {
    const Vec<D> p = position(q), v = velocity(q);
    const double lf_h = dot<D>(g, v);
    const double psi1 = lf_h + al1 * hs;
    Row<NU> r{};
    for (int i = 0; i < D; ++i) r.a[i] = -g[i];
    r.b = shape.hvv(p, v) + al1 * lf_h + al2 * psi1;
    return r;
  }
  // Against a moving obstacle: h(p - o(t)) with o'' = 0 within a piece, so
  // L_f h and L_f^2 h take the relative velocity v - o' (and the Hessian at
  // the relative position).
  template <class Shape>
  Row<NU> cbf_row(const Local&, const State& q, double hs, const Vec<D>& g, const Shape& shape, double al1, double al2,
                  const ObstacleMotion<D>& mo) const {
    const Vec<D> v = sub<D>(velocity(q), mo.velocity);
    const double lf_h = dot<D>(g, v);
    const double psi1 = lf_h + al1 * hs;
    Row<NU> r{};
    for (int i = 0; i < D; ++i) r.a[i] = -g[i];
    r.b = shape.hvv(mo.rel_position, v) + al1 * lf_h + al2 * psi1;
    return r;
  }
  // The velocity box kept over one zero-order-hold step: a_i <= (v_max - v_i) / dt
  // and -a_i <= (v_max + v_i) / dt, axis by axis.
  void extra_rows(const Local&, const State& q, double dt, std::vector<Row<NU>>& rows) const {
    const double vm = v_max;
    for (int i = 0; i < D; ++i) {
      const double vi = q[D + i];
      Row<NU> up{}, dn{};
      up.a[i] = 1.0;
      up.b = std::fmax((vm - vi) / dt, 0.0);
      dn.a[i] = -1.0;
      dn.b = std::fmax((vm + vi) / dt, 0.0);
      rows.push_back(up);
      rows.push_back(dn);
    }
  }
  bool box(Input& lo, Input& hi) const {
    lo = w_lo();
    hi = w_hi();
    return true;
  }
  // The acceleration box intersected with the velocity rows.
  bool frame(const Local&, const State& q, double dt, Frame<NU>& f) const {
    const double a = a_max, vm = v_max;
    f.c = 1.0;
    f.s = 0.0;
    for (int i = 0; i < D; ++i) {
      const double vi = q[D + i];
      f.lo[i] = std::fmax(-a, -std::fmax((vm + vi) / dt, 0.0));
      f.hi[i] = std::fmin(a, std::fmax((vm - vi) / dt, 0.0));
    }
    return true;
  }
  Input to_input(const Local&, const State&, const Input& u) const { return u; }
  Input to_control(const Local&, const State&, const Input& w) const { return w; }
  Input w_lo() const {
    Input v{};
    v.fill(-a_max);
    return v;
  }
  Input w_hi() const {
    Input v{};
    v.fill(a_max);
    return v;
  }
  State integrate(const State& q, const Input& w, double dt) const {
    State out{};
    for (int i = 0; i < D; ++i) {
      out[i] = q[i] + q[D + i] * dt + 0.5 * w[i] * dt * dt;
      out[D + i] = q[D + i] + w[i] * dt;
    }
    return out;
  }
  // p(t) minus the chord point at the same fraction is a (t^2 - t dt) / 2: at most |a| dt^2 / 8.
  double chord_deviation(const State&, const Input& w, double dt) const { return norm<D>(w) * dt * dt / 8.0; }
  // That bound compares points at the same time: time-matched, as moving obstacles need.
  double timed_chord_deviation(const State& q, const Input& w, double dt) const { return chord_deviation(q, w, dt); }
  bool limits_ok(const State& q) const {
    for (int i = 0; i < D; ++i)
      if (!(-v_max <= q[D + i] && q[D + i] <= v_max)) return false;
    return true;
  }

  // Accelerations a_k = c0 + c1 (k - (K-1)/2) held for dt reach (pf, vf) exactly.
  void plan_coefficients(const State& q0, const State& t, long K, double dt, Plan<NU>& plan) const {
    const double k = static_cast<double>(K);
    for (int a = 0; a < D; ++a) {
      plan.c0[a] = (t[D + a] - q0[D + a]) / (k * dt);
      if (K < 2) {
        plan.c1[a] = 0.0;
        continue;
      }
      const double rhs = (t[a] - q0[a] - k * dt * q0[D + a]) / (dt * dt);
      plan.c1[a] = (0.5 * k * k * plan.c0[a] - rhs) * 12.0 / (k * (k * k - 1.0));
    }
    plan.steps = K;
  }
  bool plan_ok(const State& q0, const Plan<NU>& plan, double dt) const {
    Vec<D> v = velocity(q0);
    for (long k = 0; k < plan.steps; ++k) {
      const Vec<NU> a = plan.control(k);
      for (int i = 0; i < D; ++i) {
        if (std::fabs(a[i]) > a_max * (1.0 + 1e-9)) return false;
        v[i] += dt * a[i];
        if (std::fabs(v[i]) > v_max * (1.0 + 1e-9)) return false;
      }
    }
    return true;
  }
  Plan<NU> open_loop(const State& q0, const State& t, double dt) const {
    double t_min = 0.0;
    for (int a = 0; a < D; ++a) {
      const double dp = std::fabs(t[a] - q0[a]), dv = std::fabs(t[D + a] - q0[D + a]);
      t_min = std::fmax(t_min, std::fmax(2.0 * std::sqrt(dp / a_max), std::fmax(dv / a_max, dp / v_max)));
    }
    long K = static_cast<long>(std::ceil(t_min / dt));
    if (K < 2) K = 2;
    Plan<NU> plan;
    // Grow the horizon until the plan respects both boxes; the QP enforces them anyway.
    for (int i = 0; i < 60; ++i) {
      plan_coefficients(q0, t, K, dt, plan);
      if (plan_ok(q0, plan, dt)) break;
      K = static_cast<long>(std::ceil(static_cast<double>(K) * 1.15)) + 1;
    }
    return plan;
  }
  bool tail_reference(const State&, const State&, double, Input&) const { return false; }
  // A lower bound on the arc (the sum of the chords between the recorded
  // states, dt apart at most) of every trajectory from q that ends exactly at
  // t (DoubleIntegrator.arc_lower_bound, where the proof is): the total
  // variations of its projections on e = (p_t - p_q) / |p_t - p_q| and on n,
  // the unit part of v_q normal to e, combined by Minkowski's inequality. A
  // projection whose velocity points backwards at an end must turn, which the
  // acceleration bound a_max |e|_1 along e makes cost s^2 / A.
  double arc_lower_bound(const State& q, const State& t, double dt) const {
    Vec<D> e = sub<D>(position(t), position(q));
    const double dist = norm<D>(e);
    if (!(dist > 0.0)) return 0.0;
    for (int i = 0; i < D; ++i) e[i] /= dist;
    const Vec<D> v0 = velocity(q), v1 = velocity(t);
    const double s0 = dot<D>(v0, e), s1 = dot<D>(v1, e);
    const double tv_e = dist + turn_excess(std::fmin(s0, 0.0), std::fmin(s1, 0.0), e, dt);
    Vec<D> n{};
    for (int i = 0; i < D; ++i) n[i] = v0[i] - s0 * e[i];
    const double w = norm<D>(n);
    double tv_n = 0.0;
    if (w > 1e-9) {
      for (int i = 0; i < D; ++i) n[i] /= w;
      const double r1 = dot<D>(v1, n);
      // Along n the projection starts and ends at 0: it turns for whichever sign is worse.
      tv_n = std::fmax(turn_excess(0.0, std::fmin(r1, 0.0), n, dt), turn_excess(-w, -std::fmax(r1, 0.0), n, dt));
    }
    return std::fmax(std::sqrt(tv_e * tv_e + tv_n * tv_n) - ARC_BOUND_SLACK, dist);
  }
  // (s0^2 + s1^2) / A less the chords' shortfall at two turning points, A dt^2 / 2; never negative.
  double turn_excess(double s0, double s1, const Vec<D>& dir, double dt) const {
    double l1 = 0.0;
    for (int i = 0; i < D; ++i) l1 += std::fabs(dir[i]);
    const double A = a_max * l1;
    return std::fmax((s0 * s0 + s1 * s1) / A - 0.5 * A * dt * dt, 0.0);
  }
  // The end state is snapped to the target within 1e-6 per component (Steerer::connection).
  static constexpr double ARC_BOUND_SLACK = 1e-5;
  ClfTerms<NU> clf(const State& q, const State&, const State& q_ref, const Input& u_ref) const {
    ClfTerms<NU> out{0.0, 0.0, {}, u_ref};
    for (int a = 0; a < D; ++a) {
      const double zp = q[a] - q_ref[a], zv = q[D + a] - q_ref[D + a];
      out.V += p00 * zp * zp + 2.0 * p01 * zp * zv + p11 * zv * zv;
      const double pz_pos = p00 * zp + p01 * zv, pz_vel = p01 * zp + p11 * zv;
      out.LfV += 2.0 * (pz_pos * zv) - 2.0 * pz_vel * u_ref[a];
      out.LgV[a] = 2.0 * pz_vel;
    }
    return out;
  }
  double target_error(const State& q, const State& t) const {
    double s = 0.0;
    for (int i = 0; i < NX; ++i) s += (q[i] - t[i]) * (q[i] - t[i]);
    return std::sqrt(s);
  }
  // Two-step dead-beat (DoubleIntegrator.terminal_connection): a0 then a1, each
  // held for tau = m dt, a whole number of steps (the robot has drift, so a
  // fractional step is no full step at another input); m grows 2^slower, then by half.
  bool terminal(const State& q, const State& t, double dt, int slower, std::vector<Piece<NU>>& out) const {
    out.clear();
    if (q == t) return true;
    long m = 1L << slower;
    for (int i = 0; i < 12; ++i) {
      const double tau = static_cast<double>(m) * dt;
      Vec<NU> a0{}, a1{};
      bool fits = true;
      for (int a = 0; a < D; ++a) {
        const double s = (t[D + a] - q[D + a]) / tau;
        const double r = (t[a] - q[a] - 2.0 * tau * q[D + a]) / (tau * tau);
        a0[a] = r - 0.5 * s;
        a1[a] = s - a0[a];
        const double v1 = q[D + a] + tau * a0[a];
        if (std::fabs(a0[a]) > a_max || std::fabs(a1[a]) > a_max || std::fabs(v1) > v_max) fits = false;
      }
      if (fits) {
        out.push_back({a0, tau});
        out.push_back({a1, tau});
        return true;
      }
      m += m / 2 > 1 ? m / 2 : 1;
    }
    return false;
  }
  // -grad(h).u <= hvv + (a1 + a2) grad(h).v + a1 a2 (h - margin), hvv >= 0 for a
  // convex barrier, |u| <= sqrt(D) a_max, |v| <= sqrt(D) v_max: never active where
  // a1 a2 (h - margin) > |grad h| (sqrt(D) a_max + (a1 + a2) sqrt(D) v_max).
  bool cull_constants(double al1, double al2, double& c_h, double& c_g) const {
    c_h = al1 * al2;
    c_g = std::sqrt(static_cast<double>(D)) * a_max + (al1 + al2) * reach_speed();
    return al1 > 0.0 && al2 > 0.0;
  }
  double reach_speed() const { return std::sqrt(static_cast<double>(D)) * v_max; }
};

}  // namespace cbf
