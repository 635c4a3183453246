// The one CBF-QP layer of the core. Every step whose unconstrained candidate
// breaks a row solves one of
//   CBF-QP      min |u - u_ref|^2                 s.t. rows, box
//   CLF-CBF-QP  min |u - u_nom|^2 + w delta^2     s.t. rows, box, L.u - delta <= beta
// first in closed form over the robot's rotated input box (and the box plus the
// one row its optimum breaks, qp/box_qp.hpp), otherwise with the dense dual
// active-set solver (qp/dense_qp.hpp; N = 2 or 3, N + 1 with the CLF's slack).
// With three inputs (3-D workspaces) the closed forms are the CBF-QP's: the projection onto
// the box, and onto the box cut by the one row that projection breaks; each
// is the optimum of a relaxation of the QP, so it is the QP's optimum
// whenever it meets every row (checked); every other 3-input QP (the CLF-QP
// always) goes to the dense solver. Nothing is used unverified: an answer
// must meet every row to the relative tolerance FEAS_TOL, else the QP counts as
// infeasible (a status, never a made-up input).
#pragma once
#include <cmath>
#include <vector>

#include "qp/box_qp.hpp"
#include "qp/dense_qp.hpp"
#include "robots/robot_common.hpp"
#include "steer/status.hpp"

namespace cbf {

template <int NU>
struct QpRows {
  std::vector<Row<NU>> rows;  // barrier rows, then the robot's own rows
  bool has_box = false;       // simple bounds lo <= u <= hi
  Vec<NU> lo{}, hi{};
  bool has_frame = false;  // the robot's rows as a rotated box
  Frame<NU> frame{};

  static bool within(double lhs, double b) { return lhs <= b + FEAS_TOL * (1.0 + std::fabs(b)); }

  // Exactly feasible (the test of the unconstrained candidate, no tolerance).
  bool feasible(const Vec<NU>& u) const {
    for (const Row<NU>& r : rows)
      if (dot<NU>(r.a, u) > r.b) return false;
    if (has_box)
      for (int i = 0; i < NU; ++i)
        if (!(lo[i] <= u[i] && u[i] <= hi[i])) return false;
    return true;
  }
  bool verified(const Vec<NU>& u) const {
    for (int i = 0; i < NU; ++i)
      if (!std::isfinite(u[i])) return false;
    for (const Row<NU>& r : rows)
      if (!within(dot<NU>(r.a, u), r.b)) return false;
    if (has_box)
      for (int i = 0; i < NU; ++i)
        if (!(lo[i] - FEAS_TOL * (1.0 + std::fabs(lo[i])) <= u[i] && within(u[i], hi[i]))) return false;
    return true;
  }
  // -1 if every row holds (to the tolerance), the row's index if exactly one breaks, -2 if more.
  int broken_row(const Vec<NU>& u) const {
    int found = -1;
    for (int i = 0; i < static_cast<int>(rows.size()); ++i) {
      if (!within(dot<NU>(rows[i].a, u), rows[i].b)) {
        if (found >= 0) return -2;
        found = i;
      }
    }
    return found;
  }

  template <int N>
  void dense_rows(std::vector<denseqp::Constraint<N>>& out) const {
    out.clear();
    for (const Row<NU>& r : rows) {
      denseqp::Constraint<N> c{};
      for (int i = 0; i < NU; ++i) c.c[i] = r.a[i];
      c.d = r.b;
      out.push_back(c);
    }
    if (has_box) {
      for (int i = 0; i < NU; ++i) {
        denseqp::Constraint<N> up{}, dn{};
        up.c[i] = 1.0;
        up.d = hi[i];
        dn.c[i] = -1.0;
        dn.d = -lo[i];
        out.push_back(up);
        out.push_back(dn);
      }
    }
  }
};

// Scratch space of the dense solver, reused from step to step.
template <int NU>
struct QpWork {
  std::vector<denseqp::Constraint<NU>> cbf;
  std::vector<denseqp::Constraint<NU + 1>> clf;
};

// min |u - ur|^2 over the rows; false if infeasible.
template <int NU>
bool solve_cbf_qp(const QpRows<NU>& q, const Vec<NU>& ur, QpWork<NU>& work, Vec<NU>& u) {
  if constexpr (NU == 2) {
    if (q.has_frame) {
      u = boxqp::projection(q.frame, ur);
      const int broken = q.broken_row(u);
      if (broken == -1) return true;
      Vec<2> line;
      if (broken >= 0 && boxqp::line_projection(q.frame, ur, q.rows[broken].a, q.rows[broken].b, line) &&
          q.verified(line)) {
        u = line;
        return true;
      }
    }
  } else if constexpr (NU == 3) {
    if (q.has_frame) {
      u = boxqp::projection3(q.frame, ur);
      const int broken = q.broken_row(u);
      if (broken == -1 && q.verified(u)) return true;
      Vec<3> cut;
      if (broken >= 0 && boxqp::halfspace_projection3(q.frame, ur, q.rows[broken].a, q.rows[broken].b, cut) &&
          q.verified(cut)) {
        u = cut;
        return true;
      }
    }
  }
  q.template dense_rows<NU>(work.cbf);
  const denseqp::Result r = denseqp::nearest_point<NU>(ur, work.cbf, u);
  return r != denseqp::Result::Infeasible && q.verified(u);
}

// min |u - un|^2 + w delta^2 over the rows and L.u - delta <= beta; false if infeasible.
template <int NU>
bool solve_clf_qp(const QpRows<NU>& q, const Vec<NU>& un, const Vec<NU>& L, double beta, double w,
                  QpWork<NU>& work, Vec<NU>& u) {
  if constexpr (NU == 2) {
    if (q.has_frame) {
      u = boxqp::clf_minimum(q.frame, un, L, beta, w);
      const int broken = q.broken_row(u);
      if (broken == -1) return true;
      Vec<2> line;
      if (broken >= 0 && boxqp::line_clf_minimum(q.frame, un, L, beta, w, q.rows[broken].a, q.rows[broken].b, line) &&
          q.verified(line)) {
        u = line;
        return true;
      }
    }
  }
  // z = (u, sigma), sigma = sqrt(w) delta: the objective becomes |z - (un, 0)|^2.
  const double root_w = std::sqrt(w);
  q.template dense_rows<NU + 1>(work.clf);
  denseqp::Constraint<NU + 1> c{};
  for (int i = 0; i < NU; ++i) c.c[i] = L[i];
  c.c[NU] = -1.0 / root_w;
  c.d = beta;
  work.clf.push_back(c);
  Vec<NU + 1> z0{}, z{};
  for (int i = 0; i < NU; ++i) z0[i] = un[i];
  if (denseqp::nearest_point<NU + 1>(z0, work.clf, z) == denseqp::Result::Infeasible) return false;
  for (int i = 0; i < NU; ++i) u[i] = z[i];
  const double delta = z[NU] / root_w;
  if (!std::isfinite(delta) || !q.verified(u)) return false;
  return QpRows<NU>::within(dot<NU>(L, u) - delta, beta);
}

}  // namespace cbf
