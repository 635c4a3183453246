// How a moving obstacle moves: the offset o(t) of its centre from its place at
// t = 0, piecewise linear (cbf_ompl/geometry/motion.py, Motion; the row layout
// is Motion.native_row()). Held before the first knot, tail_velocity after the
// last; o(t) is evaluated as numpy's np.interp evaluates it (slope * (t - t_j)
// + o_j, the knot's own offset at a knot), so the core and the numpy model give
// the same offsets bit for bit. The velocity is right-continuous: the velocity
// of the piece that starts at t (the CBF rows take it at a step's start).
//
// A moving shape's barrier at time t is h(p, t) = h_0(p - o(t)), h_0 the shape
// at its t = 0 place; so dh/dt = -grad h_0 . o'(t). Between two knots the
// obstacle moves on a straight line at constant speed, so a step (p0, t0) ->
// (p1, t1) without a knot strictly inside (t0, t1) has a straight chord
// relative to the obstacle, (p0 - o(t0)) -> (p1 - o(t1)), on which the static
// segment minimum and tube bound apply; steps are split at knots_between.
#pragma once
#include <cmath>
#include <cstddef>
#include <stdexcept>
#include <string>
#include <vector>

#include "steer/linalg.hpp"

namespace cbf {

template <int D>
struct Motion {
  using Point = Vec<D>;    // (a non-deduced spelling of Vec<D> for the helpers of scene.hpp)
  std::vector<double> t;   // knot times, strictly increasing, at least one
  std::vector<Vec<D>> o;   // knot offsets
  Vec<D> v_tail{};         // the velocity after the last knot

  // Entries of a row with M knots: M, t (M), o (M * D), v_tail (D).
  static std::size_t row_size(std::size_t M) { return 1 + M + M * D + D; }

  // Motion.native_row(): [M, t_0..t_{M-1}, o_0 (D) .. o_{M-1} (D), v_tail (D)],
  // `n` entries in all (a longer row is refused too, so a row of the wrong
  // dimension cannot pass).
  static Motion from_row(const double* row, std::size_t n) {
    if (n < 1 || !std::isfinite(row[0]) || row[0] < 1.0 || row[0] != std::floor(row[0]) || row[0] > 1e6)
      throw std::invalid_argument("motion row: the first entry must be the knot count M >= 1");
    const std::size_t M = static_cast<std::size_t>(row[0]);
    if (n != row_size(M))
      throw std::invalid_argument("motion row: " + std::to_string(M) + " knots in " + std::to_string(D) +
                                  "-D need " + std::to_string(row_size(M)) + " entries, got " + std::to_string(n));
    for (std::size_t i = 1; i < n; ++i)
      if (!std::isfinite(row[i])) throw std::invalid_argument("motion row: non-finite knot time, offset or velocity");
    Motion m;
    m.t.assign(row + 1, row + 1 + M);
    for (std::size_t k = 1; k < M; ++k)
      if (!(m.t[k] > m.t[k - 1])) throw std::invalid_argument("motion row: knot times must increase strictly");
    m.o.resize(M);
    for (std::size_t k = 0; k < M; ++k)
      for (int i = 0; i < D; ++i) m.o[k][i] = row[1 + M + k * D + i];
    for (int i = 0; i < D; ++i) m.v_tail[i] = row[1 + M + M * D + i];
    return m;
  }

  // The number of knots <= tau (numpy's searchsorted(..., side="right")).
  std::size_t knots_upto(double tau) const {
    std::size_t lo = 0, hi = t.size();
    while (lo < hi) {
      const std::size_t mid = (lo + hi) / 2;
      if (t[mid] <= tau) lo = mid + 1;
      else hi = mid;
    }
    return lo;
  }

  // o(tau), Motion.offset's arithmetic.
  Vec<D> offset(double tau) const {
    const std::size_t M = t.size();
    const std::size_t j = knots_upto(tau);  // t[j-1] <= tau < t[j]
    if (j == 0) return o[0];
    if (j >= M) {
      if (tau > t[M - 1]) {
        const double s = tau - t[M - 1];
        Vec<D> out{};
        for (int i = 0; i < D; ++i) out[i] = o[M - 1][i] + s * v_tail[i];
        return out;
      }
      return o[M - 1];
    }
    const std::size_t a = j - 1;
    if (t[a] == tau) return o[a];
    const double dt = t[a + 1] - t[a], s = tau - t[a];
    Vec<D> out{};
    for (int i = 0; i < D; ++i) {
      const double slope = (o[a + 1][i] - o[a][i]) / dt;
      out[i] = slope * s + o[a][i];
    }
    return out;
  }

  // The right-continuous o'(tau), Motion.velocity's arithmetic.
  Vec<D> velocity(double tau) const {
    const std::size_t M = t.size();
    const std::size_t j = knots_upto(tau);
    if (j >= M) return v_tail;
    Vec<D> out{};
    if (j == 0) return out;
    const double dt = t[j] - t[j - 1];
    for (int i = 0; i < D; ++i) out[i] = (o[j][i] - o[j - 1][i]) / dt;
    return out;
  }

  // f(knot) for every knot strictly inside (t0, t1), ascending.
  template <class F>
  void knots_between(double t0, double t1, F&& f) const {
    for (std::size_t k = knots_upto(t0); k < t.size() && t[k] < t1; ++k)
      if (t[k] > t0) f(t[k]);
  }
  bool has_knot_between(double t0, double t1) const {
    const std::size_t k = knots_upto(t0);
    return k < t.size() && t[k] < t1;
  }

  // The largest speed of the centre over all time (Motion.max_speed).
  double max_speed() const {
    double m = norm<D>(v_tail);
    for (std::size_t k = 1; k < t.size(); ++k) m = std::fmax(m, norm<D>(sub<D>(o[k], o[k - 1])) / (t[k] - t[k - 1]));
    return m;
  }
};

}  // namespace cbf
