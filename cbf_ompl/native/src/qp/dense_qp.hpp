// A small dense QP: the nearest point to z0 in the polyhedron {z : C z <= d},
//     min |z - z0|^2  s.t.  c_i^T z <= d_i,   z in R^N, N <= 4,
// by the dual active-set method of Goldfarb and Idnani (1983) with H = I.
// It starts at the unconstrained minimiser z0 and adds the most violated row;
// the primal step is the projection of the row's normal onto the null space of
// the active normals, and a partial step drops the active row whose multiplier
// reaches zero. It terminates after finitely many changes of the active set
// (never more than N rows active, kept linearly independent) at the exact
// optimum, or proves infeasibility (a violated row whose normal is a
// non-negative combination of the active ones). Every iterate is dual feasible,
// so an iteration cap can only end it early, which is reported as failure.
#pragma once
#include <cmath>
#include <limits>
#include <vector>

#include "steer/linalg.hpp"

namespace cbf::denseqp {

template <int N>
struct Constraint {
  Vec<N> c;
  double d;
};

enum class Result { Solved, Infeasible, IterationLimit };

// Solve the k x k system G x = r in place (k <= N; Gaussian elimination, partial pivoting).
template <int N>
inline bool solve_small(double G[N][N], double r[N], int k) {
  for (int col = 0; col < k; ++col) {
    int piv = col;
    for (int i = col + 1; i < k; ++i)
      if (std::fabs(G[i][col]) > std::fabs(G[piv][col])) piv = i;
    if (!(std::fabs(G[piv][col]) > 0.0)) return false;
    if (piv != col) {
      for (int j = 0; j < k; ++j) std::swap(G[col][j], G[piv][j]);
      std::swap(r[col], r[piv]);
    }
    for (int i = col + 1; i < k; ++i) {
      const double f = G[i][col] / G[col][col];
      for (int j = col; j < k; ++j) G[i][j] -= f * G[col][j];
      r[i] -= f * r[col];
    }
  }
  for (int i = k - 1; i >= 0; --i) {
    double s = r[i];
    for (int j = i + 1; j < k; ++j) s -= G[i][j] * r[j];
    r[i] = s / G[i][i];
  }
  return true;
}

template <int N>
Result nearest_point(const Vec<N>& z0, const std::vector<Constraint<N>>& rows, Vec<N>& z) {
  z = z0;
  int active[N];
  double mult[N];
  int k = 0;
  const int m = static_cast<int>(rows.size());
  const int max_iter = 8 * (m + N) + 16;
  // Scale of the rows' violation test: relative to the row, never absolute only.
  auto violation = [&](int i) {
    const Constraint<N>& r = rows[i];
    return (dot<N>(r.c, z) - r.d) / (1.0 + std::fabs(r.d));
  };
  for (int iter = 0; iter < max_iter; ++iter) {
    int p = -1;
    double worst = 1e-13;
    for (int i = 0; i < m; ++i) {
      bool is_active = false;
      for (int j = 0; j < k; ++j) is_active |= active[j] == i;
      if (is_active) continue;
      const double v = violation(i);
      if (v > worst) worst = v, p = i;
    }
    if (p < 0) return Result::Solved;
    // G-I works with rows n^T z >= b: here n_p = -c_p, slack s_p = d_p - c_p^T z < 0.
    Vec<N> np{};
    for (int i = 0; i < N; ++i) np[i] = -rows[p].c[i];
    double u_p = 0.0;
    for (int inner = 0; inner <= N + 1; ++inner) {
      // r = (N^T N)^{-1} N^T n_p, z_dir = n_p - N r (active normals are -c_j).
      double G[N][N], r[N];
      for (int a = 0; a < k; ++a) {
        for (int b = 0; b < k; ++b) G[a][b] = dot<N>(rows[active[a]].c, rows[active[b]].c);
        r[a] = -dot<N>(rows[active[a]].c, np);
      }
      if (k > 0 && !solve_small<N>(G, r, k)) return Result::IterationLimit;
      Vec<N> dir = np;
      for (int a = 0; a < k; ++a)
        for (int i = 0; i < N; ++i) dir[i] += r[a] * rows[active[a]].c[i];
      // With N rows active there is no null space left. Otherwise the step
      // exists unless the projection cancels to rounding level, measured
      // against the size of the terms that cancel.
      const double dn = dot<N>(dir, np);
      double scale = dot<N>(np, np);
      for (int a = 0; a < k; ++a) scale += r[a] * r[a] * dot<N>(rows[active[a]].c, rows[active[a]].c);
      const bool has_dir = k < N && dn > 1e-12 * scale;
      const double slack = rows[p].d - dot<N>(rows[p].c, z);
      const double t1 = has_dir ? -slack / dn : std::numeric_limits<double>::infinity();
      double t2 = std::numeric_limits<double>::infinity();
      int drop = -1;
      for (int a = 0; a < k; ++a) {
        if (r[a] > 0.0) {
          const double t = mult[a] / r[a];
          if (t < t2) t2 = t, drop = a;
        }
      }
      const double t = t1 < t2 ? t1 : t2;
      if (!std::isfinite(t)) return Result::Infeasible;
      if (has_dir)
        for (int i = 0; i < N; ++i) z[i] += t * dir[i];
      for (int a = 0; a < k; ++a) mult[a] -= t * r[a];
      u_p += t;
      if (t1 <= t2) {  // full step: p becomes active
        active[k] = p;
        mult[k] = u_p;
        ++k;
        break;
      }
      // partial step: drop the blocking row and try again with p
      for (int a = drop; a + 1 < k; ++a) active[a] = active[a + 1], mult[a] = mult[a + 1];
      --k;
    }
    if (k > N) return Result::IterationLimit;
  }
  return Result::IterationLimit;
}

}  // namespace cbf::denseqp
