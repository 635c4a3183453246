// Box barrier h(p) = d(p) - r: the Euclidean distance to a rotated box (a
// rectangle in 2-D, a cuboid in 3-D) minus the robot radius. An obstacle:
// admissible only strictly above STRICT_FLOOR. The specification, with the
// proofs (contain rule with zero excess, convexity, 1-Lipschitz, the Hessian
// per region, the exact piecewise segment minimum), is the numpy reference
// cbf_ompl/geometry/shapes/box.py; this header follows it step by step.
#pragma once
#include <cmath>
#include <limits>
#include <stdexcept>
#include <utility>

#include "steer/linalg.hpp"
#include "steer/status.hpp"

namespace cbf {

template <int D>
struct Box {
  static constexpr bool strict = true;
  static constexpr const char* name = "box";
  Vec<D> c{}, a{};  // centre, half edge lengths (> 0)
  double R[D][D]{};  // columns: the local axes in the world frame
  double r = 0.0;    // robot radius
  // Distance from the bare box beyond which the row is never active (prepare_cull).
  double cull_grow = std::numeric_limits<double>::infinity();

  // BoxBarrier.native_rows: [c (D), a (D), R (D x D, row-major), r].
  static int row_size() { return 2 * D + D * D + 1; }
  static Box from_row(const double* row) {
    if (D != 2 && D != 3) throw std::invalid_argument("a box needs a 2-D or 3-D workspace");
    Box b;
    for (int i = 0; i < D; ++i) {
      b.c[i] = row[i];
      b.a[i] = row[D + i];
      if (!(b.a[i] > 0.0) || !std::isfinite(b.a[i])) throw std::invalid_argument("box half-sizes must be positive");
    }
    for (int i = 0; i < D; ++i)
      for (int j = 0; j < D; ++j) b.R[i][j] = row[2 * D + i * D + j];
    b.r = row[2 * D + D * D];
    return b;
  }

  static bool admissible(double v) { return v > STRICT_FLOOR; }

  // q = R^T (p - c).
  Vec<D> local(const Vec<D>& p) const {
    Vec<D> q{};
    for (int i = 0; i < D; ++i) {
      double s = 0.0;
      for (int j = 0; j < D; ++j) s += R[j][i] * (p[j] - c[j]);
      q[i] = s;
    }
    return q;
  }
  Vec<D> local_dir(const Vec<D>& v) const {
    Vec<D> q{};
    for (int i = 0; i < D; ++i) {
      double s = 0.0;
      for (int j = 0; j < D; ++j) s += R[j][i] * v[j];
      q[i] = s;
    }
    return q;
  }
  double distance_local(const Vec<D>& q) const {
    double s = 0.0;
    for (int i = 0; i < D; ++i) {
      const double e = std::fmax(std::fabs(q[i]) - a[i], 0.0);
      s += e * e;
    }
    return std::sqrt(s);
  }
  double value(const Vec<D>& p) const { return distance_local(local(p)) - r; }

  // The unit normal from the nearest point outside; the nearest face's outward normal inside.
  Vec<D> gradient(const Vec<D>& p) const {
    const Vec<D> q = local(p);
    Vec<D> e{}, n{};
    double s = 0.0;
    int face = 0;
    for (int i = 0; i < D; ++i) {
      const double gap = std::fabs(q[i]) - a[i];
      if (gap > std::fabs(q[face]) - a[face]) face = i;
      e[i] = std::fmax(gap, 0.0);
      s += e[i] * e[i];
    }
    const double d = std::sqrt(s);
    for (int i = 0; i < D; ++i) {
      const double sign = q[i] < 0.0 ? -1.0 : 1.0;
      n[i] = d > 0.0 ? sign * e[i] / d : (i == face ? sign : 0.0);
    }
    Vec<D> g{};
    for (int i = 0; i < D; ++i) {
      double t = 0.0;
      for (int j = 0; j < D; ++j) t += R[i][j] * n[j];
      g[i] = t;
    }
    return g;
  }

  // v^T Hess(h) v: (|v_A|^2 - (n.v)^2) / d outside (0 on a face region), 0 inside.
  double hvv(const Vec<D>& p, const Vec<D>& v) const {
    const Vec<D> q = local(p), vl = local_dir(v);
    Vec<D> e{};
    double s = 0.0;
    for (int i = 0; i < D; ++i) {
      e[i] = std::fmax(std::fabs(q[i]) - a[i], 0.0);
      s += e[i] * e[i];
    }
    const double d = std::sqrt(s);
    if (!(d > 0.0)) return 0.0;
    double va = 0.0, nv = 0.0;
    for (int i = 0; i < D; ++i) {
      if (!(e[i] > 0.0)) continue;
      va += vl[i] * vl[i];
      nv += (q[i] < 0.0 ? -1.0 : 1.0) * e[i] / d * vl[i];
    }
    return std::fmax(va - nv * nv, 0.0) / d;
  }

  // Exact minimum of h on p0 -> p1: d^2 is a convex piecewise quadratic with
  // breakpoints where a local coordinate crosses +-a_i; each piece's
  // minimiser in closed form (BoxBarrier.segment_minimum).
  double segment_min(const Vec<D>& p0, const Vec<D>& p1, double h0, double h1) const {
    const Vec<D> seg = sub<D>(p1, p0), q0 = local(p0), w = local_dir(seg);
    constexpr int NT = 2 * D + 2;
    double ts[NT];
    ts[0] = 0.0;
    for (int i = 0; i < D; ++i) {
      const double up = (a[i] - q0[i]) / w[i], dn = (-a[i] - q0[i]) / w[i];
      ts[1 + i] = std::isfinite(up) && up > 0.0 && up < 1.0 ? up : 0.0;
      ts[1 + D + i] = std::isfinite(dn) && dn > 0.0 && dn < 1.0 ? dn : 0.0;
    }
    ts[NT - 1] = 1.0;
    for (int i = 1; i < NT; ++i)  // insertion sort: at most 8 entries
      for (int j = i; j > 0 && ts[j - 1] > ts[j]; --j) std::swap(ts[j - 1], ts[j]);
    double m = h0 < h1 ? h0 : h1;
    for (int j = 0; j + 1 < NT; ++j) {
      const double lo = ts[j], hi = ts[j + 1], mid = 0.5 * (lo + hi);
      double ab = 0.0, bb = 0.0;
      for (int i = 0; i < D; ++i) {
        const double qm = q0[i] + mid * w[i];
        if (!(std::fabs(qm) > a[i])) continue;
        const double sigma = qm < 0.0 ? -1.0 : 1.0;
        const double alpha = sigma * q0[i] - a[i], beta = sigma * w[i];
        ab += alpha * beta;
        bb += beta * beta;
      }
      double s = bb > 0.0 ? -ab / bb : lo;
      s = clip(s, lo, hi);
      Vec<D> pt{};
      for (int i = 0; i < D; ++i) pt[i] = p0[i] + s * seg[i];
      const double v = value(pt);
      if (v < m) m = v;
    }
    return m;
  }

  // 1-Lipschitz: over the tube of radius dev, h >= segment minimum - dev.
  double tube_lower_bound(const Vec<D>& p0, const Vec<D>& p1, double h0, double h1, const Vec<D>& g0, double,
                          double dev) const {
    // Convexity (g0 is the gradient wherever h0 > 0, i.e. outside the box):
    // h(p0 + s d) >= h0 + s grad.d >= h0 + min(0, grad.d).
    const double lin_g = dot<D>(g0, sub<D>(p1, p0));
    const double cheap = h0 + (lin_g < 0.0 ? lin_g : 0.0) - dev;
    if (h0 > 0.0 && cheap > PRETEST_BOUND) return cheap;
    return segment_min(p0, p1, h0, h1) - dev;
  }

  // Culling (see Steerer::cull): the row is never active where
  // c_h (h - margin) > c_g |grad h| = c_g. h is 1-Lipschitz, so on B(p0, R)
  // h >= h(p0) - R; may_matter keeps the row unless that bound clears. It
  // keeps it only if d(p0) <= R + r + margin + c_g / c_h (padded), i.e. if
  // B(p0, R) meets the box grown by cull_grow, inside cull_box's box.
  void prepare_cull(double c_h, double c_g, double margin) {
    if (!(c_h > 0.0) || !std::isfinite(c_h) || !std::isfinite(c_g)) {
      cull_grow = std::numeric_limits<double>::infinity();
      return;
    }
    const double grow = r + margin + (c_g * (1.0 + 1e-9) + 1e-12) / c_h;
    cull_grow = grow * (1.0 + 1e-9) + 1e-9;
  }
  bool may_matter(const Vec<D>& p0, double reach, double c_h, double c_g, double margin) const {
    const double h = value(p0);
    const double low = h - reach - 1e-12 * std::fabs(h);
    return !(c_h * (low - margin) > c_g * (1.0 + 1e-9) + 1e-12);
  }
  bool cull_box(Vec<D>& lo, Vec<D>& hi) const {
    if (!std::isfinite(cull_grow)) return false;
    for (int i = 0; i < D; ++i) {
      double e = cull_grow;
      for (int j = 0; j < D; ++j) e += std::fabs(R[i][j]) * a[j];
      lo[i] = c[i] - e;
      hi[i] = c[i] + e;
    }
    return true;
  }
};

}  // namespace cbf
