// Ellipse (ellipsoid) barrier h(p) = (p - c)^T E (p - c) - 1, E symmetric positive definite.
// An obstacle: admissible only strictly above STRICT_FLOOR. Convex, so its
// minimum along a segment is closed form, and over the tube of radius r around
// a segment it is at least the segment minimum minus (|grad h(p0)| + 2 lambda_max |d|) r.
#pragma once
#include <cmath>
#include <limits>
#include <stdexcept>

#include "steer/linalg.hpp"
#include "steer/status.hpp"

namespace cbf {

template <int D>
struct Ellipse {
  static constexpr bool strict = true;
  // The key of this shape's rows (EllipseBarrier.native_rows) and its entry in SHAPE_SLOTS.
  static constexpr const char* name = "ellipse";
  Vec<D> c{};
  double E[D][D]{};
  double lambda_min = 0.0, lambda_max = 0.0;
  // Distance from the centre beyond which the barrier's row can never be active
  // (set by prepare_cull; infinite means never culled).
  double cull_radius = std::numeric_limits<double>::infinity();

  static bool admissible(double v) { return v > STRICT_FLOOR; }

  // Row layout: c (D), E row-major (D * D), lambda_min, lambda_max.
  static int row_size() { return D + D * D + 2; }
  static Ellipse from_row(const double* row) {
    Ellipse e;
    for (int i = 0; i < D; ++i) e.c[i] = row[i];
    for (int i = 0; i < D; ++i)
      for (int j = 0; j < D; ++j) e.E[i][j] = row[D + i * D + j];
    e.lambda_min = row[D + D * D];
    e.lambda_max = row[D + D * D + 1];
    if (!(e.lambda_min > 0.0) || !(e.lambda_max >= e.lambda_min) || !std::isfinite(e.lambda_max))
      throw std::invalid_argument("ellipse row: lambda_min, lambda_max must be finite with 0 < lambda_min <= lambda_max");
    return e;
  }

  double quad(const Vec<D>& a, const Vec<D>& b) const {
    // a^T E b with the symmetric off-diagonal terms paired.
    double s = 0.0;
    for (int i = 0; i < D; ++i) {
      s += E[i][i] * a[i] * b[i];
      for (int j = i + 1; j < D; ++j) s += E[i][j] * (a[i] * b[j] + a[j] * b[i]);
    }
    return s;
  }
  double value(const Vec<D>& p) const {
    const Vec<D> d = sub<D>(p, c);
    if constexpr (D == 2) {
      // EllipseBarrier.compute_barrier's expression and order, so the core, the
      // numpy reference and OMPL's validity checker agree on every point bit for bit.
      return E[0][0] * d[0] * d[0] + (2.0 * E[0][1]) * d[0] * d[1] + E[1][1] * d[1] * d[1] - 1.0;
    } else {
      // The same sum in D dimensions: c_ij d_i d_j over i <= j, left to right
      // (c_ii = E_ii, c_ij = 2 E_ij), as EllipseBarrier._quadratic runs it.
      double s = 0.0;
      for (int i = 0; i < D; ++i)
        for (int j = i; j < D; ++j) s += (i == j ? E[i][i] : 2.0 * E[i][j]) * d[i] * d[j];
      return s - 1.0;
    }
  }
  Vec<D> gradient(const Vec<D>& p) const {
    const Vec<D> d = sub<D>(p, c);
    Vec<D> g{};
    for (int i = 0; i < D; ++i) {
      double s = 0.0;
      for (int j = 0; j < D; ++j) s += E[i][j] * d[j];
      g[i] = 2.0 * s;
    }
    return g;
  }
  // v^T Hess(h) v = 2 v^T E v (the HOCBF's L_f^2 h for a double integrator).
  double hvv(const Vec<D>&, const Vec<D>& v) const { return 2.0 * quad(v, v); }

  // Exact minimum of h on the segment p0 -> p1 (h0, h1 its end values).
  double segment_min(const Vec<D>& p0, const Vec<D>& p1, double h0, double h1) const {
    const Vec<D> d = sub<D>(p1, p0), d0 = sub<D>(p0, c);
    const double qd = quad(d, d), lin = quad(d0, d);
    double s = qd > 0.0 ? -lin / qd : 0.0;
    s = clip(s, 0.0, 1.0);
    Vec<D> q{};
    for (int i = 0; i < D; ++i) q[i] = p0[i] + s * d[i];
    double m = value(q);
    if (h0 < m) m = h0;
    if (h1 < m) m = h1;
    return m;
  }

  // A lower bound of h over the tube of radius dev around the segment p0 -> p1.
  double tube_lower_bound(const Vec<D>& p0, const Vec<D>& p1, double h0, double h1, const Vec<D>& g0,
                          double length, double dev) const {
    const double slope = dev > 0.0 ? (norm<D>(g0) + 2.0 * lambda_max * length) * dev : 0.0;
    // Convexity: h(p0 + s d) >= h0 + s grad(h)(p0).d >= h0 + min(0, grad.d).
    const double lin_g = dot<D>(g0, sub<D>(p1, p0));
    const double cheap = h0 + (lin_g < 0.0 ? lin_g : 0.0) - slope;
    if (cheap > PRETEST_BOUND) return cheap;
    return segment_min(p0, p1, h0, h1) - slope;
  }

  // Culling (see Steerer::cull): the row is never active where
  // c_h (h - margin) > c_g |grad h|; with h >= lambda_min r^2 - 1 and
  // |grad h| <= 2 lambda_max r that holds beyond the larger root r*.
  void prepare_cull(double c_h, double c_g, double margin) {
    if (!(lambda_min > 0.0) || !(c_h > 0.0)) {
      cull_radius = std::numeric_limits<double>::infinity();
      return;
    }
    const double b = lambda_max * c_g;
    const double root = (b + std::sqrt(b * b + c_h * c_h * lambda_min * (1.0 + margin))) / (c_h * lambda_min);
    cull_radius = root * (1.0 + 1e-9) + 1e-9;
  }
  bool may_matter(const Vec<D>& p0, double reach, double, double, double) const {
    return !(norm<D>(sub<D>(p0, c)) - reach > cull_radius);
  }
  // The box around the ball B(c, cull_radius): may_matter(p0, R) holds only if
  // |p0 - c| <= R + cull_radius, i.e. only if B(p0, R) meets that ball (ShapeGrid).
  bool cull_box(Vec<D>& lo, Vec<D>& hi) const {
    if (!std::isfinite(cull_radius)) return false;
    for (int i = 0; i < D; ++i) {
      lo[i] = c[i] - cull_radius;
      hi[i] = c[i] + cull_radius;
    }
    return true;
  }
};

}  // namespace cbf
