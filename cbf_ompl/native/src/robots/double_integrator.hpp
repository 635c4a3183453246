// Double integrator p'' = u, |u_i| <= a_max, |v_i| <= v_max
// (cbf_ompl/robots/double_integrator.py). Position barriers have relative
// degree 2: the HOCBF psi1 = h' + alpha1 h, psi2 = psi1' + alpha2 psi1 >= 0 gives
// -grad(h)^T u <= v^T Hess(h) v + alpha1 grad(h).v + alpha2 psi1. Exact steering
// tracks the exact discrete open-loop plan with the CLF V = z^T P z per axis.
#pragma once
#include <cmath>
#include <vector>

#include "robots/robot_common.hpp"

namespace cbf {

struct DoubleIntegrator {
  static constexpr int D = 2, NX = 4, NU = 2, relative_degree = 2;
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

  static Vec<D> position(const State& q) { return {q[0], q[1]}; }
  Local local(const State&) const { return {}; }

  template <class Shape>
  Row<NU> cbf_row(const Local&, const State& q, double hs, const Vec<D>& g, const Shape& shape, double al1,
                  double al2) const {
    const Vec<D> p = position(q), v = {q[2], q[3]};
    const double lf_h = g[0] * q[2] + g[1] * q[3];
    const double psi1 = lf_h + al1 * hs;
    return {{-g[0], -g[1]}, shape.hvv(p, v) + al1 * lf_h + al2 * psi1};
  }
  // The velocity box kept over one zero-order-hold step: a_i <= (v_max - v_i) / dt, ...
  void extra_rows(const Local&, const State& q, double dt, std::vector<Row<NU>>& rows) const {
    const double vm = v_max, vx = q[2], vy = q[3];
    rows.push_back({{1.0, 0.0}, std::fmax((vm - vx) / dt, 0.0)});
    rows.push_back({{-1.0, 0.0}, std::fmax((vm + vx) / dt, 0.0)});
    rows.push_back({{0.0, 1.0}, std::fmax((vm - vy) / dt, 0.0)});
    rows.push_back({{0.0, -1.0}, std::fmax((vm + vy) / dt, 0.0)});
  }
  bool box(Input& lo, Input& hi) const {
    lo = {-a_max, -a_max};
    hi = {a_max, a_max};
    return true;
  }
  bool frame(const Local&, const State& q, double dt, Frame& f) const {
    const double a = a_max, vm = v_max, vx = q[2], vy = q[3];
    f = {1.0,
         0.0,
         std::fmax(-a, -std::fmax((vm + vx) / dt, 0.0)),
         std::fmin(a, std::fmax((vm - vx) / dt, 0.0)),
         std::fmax(-a, -std::fmax((vm + vy) / dt, 0.0)),
         std::fmin(a, std::fmax((vm - vy) / dt, 0.0))};
    return true;
  }
  Input to_input(const Local&, const State&, const Input& u) const { return u; }
  Input to_control(const Local&, const State&, const Input& w) const { return w; }
  Input w_lo() const { return {-a_max, -a_max}; }
  Input w_hi() const { return {a_max, a_max}; }
  State integrate(const State& q, const Input& w, double dt) const {
    return {q[0] + q[2] * dt + 0.5 * w[0] * dt * dt, q[1] + q[3] * dt + 0.5 * w[1] * dt * dt, q[2] + w[0] * dt,
            q[3] + w[1] * dt};
  }
  // p(t) minus the chord point at the same fraction is a (t^2 - t dt) / 2: at most |a| dt^2 / 8.
  double chord_deviation(const State&, const Input& w, double dt) const { return norm<2>(w) * dt * dt / 8.0; }
  bool limits_ok(const State& q) const {
    return -v_max <= q[2] && q[2] <= v_max && -v_max <= q[3] && q[3] <= v_max;
  }

  // Accelerations a_k = c0 + c1 (k - (K-1)/2) held for dt reach (pf, vf) exactly.
  void plan_coefficients(const State& q0, const State& t, long K, double dt, Plan<NU>& plan) const {
    const double k = static_cast<double>(K);
    for (int a = 0; a < 2; ++a) {
      plan.c0[a] = (t[2 + a] - q0[2 + a]) / (k * dt);
      if (K < 2) {
        plan.c1[a] = 0.0;
        continue;
      }
      const double rhs = (t[a] - q0[a] - k * dt * q0[2 + a]) / (dt * dt);
      plan.c1[a] = (0.5 * k * k * plan.c0[a] - rhs) * 12.0 / (k * (k * k - 1.0));
    }
    plan.steps = K;
  }
  bool plan_ok(const State& q0, const Plan<NU>& plan, double dt) const {
    double v[2] = {q0[2], q0[3]};
    for (long k = 0; k < plan.steps; ++k) {
      const Vec<NU> a = plan.control(k);
      for (int i = 0; i < 2; ++i) {
        if (std::fabs(a[i]) > a_max * (1.0 + 1e-9)) return false;
        v[i] += dt * a[i];
        if (std::fabs(v[i]) > v_max * (1.0 + 1e-9)) return false;
      }
    }
    return true;
  }
  Plan<NU> open_loop(const State& q0, const State& t, double dt) const {
    double t_min = 0.0;
    for (int a = 0; a < 2; ++a) {
      const double dp = std::fabs(t[a] - q0[a]), dv = std::fabs(t[2 + a] - q0[2 + a]);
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
  ClfTerms<NU> clf(const State& q, const State&, const State& q_ref, const Input& u_ref) const {
    ClfTerms<NU> out{0.0, 0.0, {0.0, 0.0}, u_ref};
    for (int a = 0; a < 2; ++a) {
      const double zp = q[a] - q_ref[a], zv = q[2 + a] - q_ref[2 + a];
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
  // Two-step dead-beat: a0 then a1 for tau each, tau grown until both fit the boxes.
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
      for (int a = 0; a < 2; ++a) {
        const double s = (t[2 + a] - q[2 + a]) / tau;
        const double r = (t[a] - q[a] - 2.0 * tau * q[2 + a]) / (tau * tau);
        a0[a] = r - 0.5 * s;
        a1[a] = s - a0[a];
        const double v1 = q[2 + a] + tau * a0[a];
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
  // convex barrier, |u| <= sqrt(2) a_max, |v| <= sqrt(2) v_max: never active where
  // a1 a2 (h - margin) > |grad h| (sqrt(2) a_max + (a1 + a2) sqrt(2) v_max).
  bool cull_constants(double al1, double al2, double& c_h, double& c_g) const {
    c_h = al1 * al2;
    c_g = std::sqrt(2.0) * a_max + (al1 + al2) * reach_speed();
    return al1 > 0.0 && al2 > 0.0;
  }
  double reach_speed() const { return std::sqrt(2.0) * v_max; }
};

}  // namespace cbf
