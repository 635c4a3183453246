// Finite-cylinder barrier h(p) = d(p) - r (3-D): the Euclidean distance to a
// rotated solid cylinder minus the robot radius; strict. The specification,
// with the proofs and the certified cap/rim segment bound, is the numpy
// reference cbf_ompl/geometry/shapes/cylinder.py; this header follows it step
// by step. Local coordinates q = R^T (p - c): the first D - 1 are radial, the
// last is along the axis (only D = 3 is built: from_row refuses the others).
#pragma once
#include <cmath>
#include <limits>
#include <stdexcept>
#include <utility>

#include "steer/linalg.hpp"
#include "steer/status.hpp"

namespace cbf {

template <int D>
struct Cylinder {
  static constexpr bool strict = true;
  static constexpr const char* name = "cylinder";
  // CylinderBarrier.MAX_BRACKET_STEPS and BRACKET_TOL.
  static constexpr int kMaxBracketSteps = 64;
  static constexpr double kBracketTol = 1e-12;
  Vec<D> c{};
  double R[D][D]{};  // columns: the local axes; the last one is the cylinder's axis
  double rho = 0.0, L = 0.0, r = 0.0;  // radius, half length, robot radius
  double cull_grow = std::numeric_limits<double>::infinity();

  // CylinderBarrier.native_rows: [c (D), R (D x D, row-major), rho, L, r].
  static int row_size() {
    if (D != 3) throw std::invalid_argument("a cylinder needs a 3-D workspace");
    return D + D * D + 3;
  }
  static Cylinder from_row(const double* row) {
    if (D != 3) throw std::invalid_argument("a cylinder needs a 3-D workspace");
    Cylinder s;
    for (int i = 0; i < D; ++i) s.c[i] = row[i];
    for (int i = 0; i < D; ++i)
      for (int j = 0; j < D; ++j) s.R[i][j] = row[D + i * D + j];
    s.rho = row[D + D * D];
    s.L = row[D + D * D + 1];
    s.r = row[D + D * D + 2];
    if (!(s.rho > 0.0) || !(s.L > 0.0) || !std::isfinite(s.rho) || !std::isfinite(s.L))
      throw std::invalid_argument("cylinder radius and length must be positive");
    return s;
  }

  static bool admissible(double v) { return v > STRICT_FLOOR; }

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
  double radial(const Vec<D>& q) const {
    double s = 0.0;
    for (int i = 0; i + 1 < D; ++i) s += q[i] * q[i];
    return std::sqrt(s);
  }
  // d of local q, with its radial part rq, d_r and d_z.
  double dist(const Vec<D>& q, double& rq, double& dr, double& dz) const {
    rq = radial(q);
    dr = std::fmax(rq - rho, 0.0);
    dz = std::fmax(std::fabs(q[D - 1]) - L, 0.0);
    return std::sqrt(dr * dr + dz * dz);
  }
  double value(const Vec<D>& p) const {
    double rq, dr, dz;
    return dist(local(p), rq, dr, dz) - r;
  }

  Vec<D> normal_local(const Vec<D>& q) const {
    double rq, dr, dz;
    const double d = dist(q, rq, dr, dz);
    Vec<D> u{};
    for (int i = 0; i + 1 < D; ++i) u[i] = rq > 0.0 ? q[i] / rq : (i == 0 ? 1.0 : 0.0);
    const double sz = q[D - 1] < 0.0 ? -1.0 : 1.0;
    Vec<D> n{};
    if (d > 0.0) {
      for (int i = 0; i + 1 < D; ++i) n[i] = dr * u[i] / d;
      n[D - 1] = sz * dz / d;
    } else if ((rho - rq) < (L - std::fabs(q[D - 1]))) {
      for (int i = 0; i + 1 < D; ++i) n[i] = u[i];
    } else {
      n[D - 1] = sz;
    }
    return n;
  }
  Vec<D> gradient(const Vec<D>& p) const {
    const Vec<D> n = normal_local(local(p));
    Vec<D> g{};
    for (int i = 0; i < D; ++i) {
      double t = 0.0;
      for (int j = 0; j < D; ++j) t += R[i][j] * n[j];
      g[i] = t;
    }
    return g;
  }

  // v^T Hess(h) v per region (CylinderBarrier.compute_hessian): with the
  // radial-plane component v_r of v orthogonal to u (|v_t|^2, the tangential
  // part), side: |v_t|^2 / rq; rim: (|v|^2 - (n.v)^2 - |v_t|^2) / d + d_r |v_t|^2 / (d rq).
  double hvv(const Vec<D>& p, const Vec<D>& v) const {
    const Vec<D> q = local(p), vl = local_dir(v);
    double rq, dr, dz;
    const double d = dist(q, rq, dr, dz);
    if (!(d > 0.0) || !(dr > 0.0)) return 0.0;  // inside, or a cap (plane distance)
    double vr2 = 0.0, vu = 0.0;
    for (int i = 0; i + 1 < D; ++i) {
      vr2 += vl[i] * vl[i];
      vu += vl[i] * q[i] / rq;
    }
    const double vt2 = std::fmax(vr2 - vu * vu, 0.0);
    double out = dr / (d * rq) * vt2;
    if (dz > 0.0) {
      const double sz = q[D - 1] < 0.0 ? -1.0 : 1.0;
      const double nv = (dr * vu + dz * sz * vl[D - 1]) / d;
      const double v2 = vr2 + vl[D - 1] * vl[D - 1];
      out += std::fmax(v2 - nv * nv - vt2, 0.0) / d;
    }
    return out;
  }

  // d and d/ds along the local line q0 + s w (CylinderBarrier._phi).
  void phi(const Vec<D>& q0, const Vec<D>& w, double s, double& f, double& g) const {
    Vec<D> q{};
    for (int i = 0; i < D; ++i) q[i] = q0[i] + s * w[i];
    double rq, dr, dz;
    f = dist(q, rq, dr, dz);
    double drho = 0.0;
    if (rq > 0.0) {
      for (int i = 0; i + 1 < D; ++i) drho += q[i] * w[i];
      drho /= rq;
    }
    const double sz = q[D - 1] < 0.0 ? -1.0 : 1.0;
    g = f > 0.0 ? (dr * drho + dz * sz * w[D - 1]) / f : 0.0;
  }
  static double slack(double fa, double fb, double ga, double gb, double a, double b) {
    return 8.0 * std::numeric_limits<double>::epsilon() * (std::fabs(fa) + std::fabs(fb) +
                                                         (std::fabs(ga) + std::fabs(gb)) * (b - a));
  }
  // Certified lower bound of min d over [a, b], a piece where |z| > L: the
  // bracketing by derivative signs and tangent intersections of _cap_bound.
  double cap_bound(const Vec<D>& q0, const Vec<D>& w, double a, double b) const {
    double fa, ga, fb, gb;
    phi(q0, w, a, fa, ga);
    phi(q0, w, b, fb, gb);
    if (fa == 0.0 || fb == 0.0) return 0.0;
    double best = fa < fb ? fa : fb, lower = -std::numeric_limits<double>::infinity();
    bool done = true;
    if (ga >= 0.0) {  // convex and non-decreasing from a
      lower = fa;
    } else if (gb <= 0.0) {
      lower = fb;
    } else {
      done = false;
    }
    for (int step = 0; step < kMaxBracketSteps && !done; ++step) {
      const double cross = (fb - fa + ga * a - gb * b) / (ga - gb);
      const double bound = fa + ga * (cross - a) - slack(fa, fb, ga, gb, a, b);
      if (best - bound <= kBracketTol * (1.0 + best)) {
        lower = bound;
        done = true;
        break;
      }
      const bool inside = cross > a && cross < b && step % 4 != 3;
      const double sc = inside ? cross : 0.5 * (a + b);
      double fc, gc;
      phi(q0, w, sc, fc, gc);
      best = std::fmin(best, fc);
      if (fc == 0.0 || gc == 0.0) {
        lower = fc;
        done = true;
      } else if (gc < 0.0) {
        a = sc, fa = fc, ga = gc;
      } else if (gc > 0.0) {
        b = sc, fb = fc, gb = gc;
      }
    }
    if (!done) {
      const double cross = (fb - fa + ga * a - gb * b) / (ga - gb);
      lower = fa + ga * (cross - a) - slack(fa, fb, ga, gb, a, b);
    }
    return std::fmin(std::fmax(lower, 0.0), best);
  }

  // min h on p0 -> p1: exact on the side pieces, certified below on cap/rim pieces.
  double segment_min(const Vec<D>& p0, const Vec<D>& p1, double h0, double h1) const {
    const Vec<D> seg = sub<D>(p1, p0), q0 = local(p0), w = local_dir(seg);
    double ts[4];
    const double up = (L - q0[D - 1]) / w[D - 1], dn = (-L - q0[D - 1]) / w[D - 1];
    ts[0] = 0.0;
    ts[1] = std::isfinite(up) && up > 0.0 && up < 1.0 ? up : 0.0;
    ts[2] = std::isfinite(dn) && dn > 0.0 && dn < 1.0 ? dn : 0.0;
    ts[3] = 1.0;
    for (int i = 1; i < 4; ++i)
      for (int j = i; j > 0 && ts[j - 1] > ts[j]; --j) std::swap(ts[j - 1], ts[j]);
    double ww = 0.0, qw = 0.0;
    for (int i = 0; i + 1 < D; ++i) {
      ww += w[i] * w[i];
      qw += q0[i] * w[i];
    }
    double m = h0 < h1 ? h0 : h1;
    for (int j = 0; j < 3; ++j) {
      const double lo = ts[j], hi = ts[j + 1];
      const double zm = q0[D - 1] + 0.5 * (lo + hi) * w[D - 1];
      double piece;
      if (std::fabs(zm) > L) {
        piece = cap_bound(q0, w, lo, hi);
      } else {
        // The radial distance is least at the projection of the axis onto the line.
        const double s = clip(ww > 0.0 ? -qw / ww : lo, lo, hi);
        Vec<D> pt{};
        for (int i = 0; i < D; ++i) pt[i] = p0[i] + s * seg[i];
        double rq, dr, dz;
        piece = dist(local(pt), rq, dr, dz);
      }
      if (piece - r < m) m = piece - r;
    }
    return m;
  }

  double tube_lower_bound(const Vec<D>& p0, const Vec<D>& p1, double h0, double h1, const Vec<D>& g0, double,
                          double dev) const {
    // Convexity, as Box: g0 is the gradient wherever h0 > 0.
    const double lin_g = dot<D>(g0, sub<D>(p1, p0));
    const double cheap = h0 + (lin_g < 0.0 ? lin_g : 0.0) - dev;
    if (h0 > 0.0 && cheap > PRETEST_BOUND) return cheap;
    return segment_min(p0, p1, h0, h1) - dev;
  }

  // Culling exactly as Box (1-Lipschitz, |grad h| = 1); the box is the
  // cylinder's bounding box grown by cull_grow.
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
      const double ax = R[i][D - 1];  // the axis' i-th component
      const double e = L * std::fabs(ax) + rho * std::sqrt(std::fmax(1.0 - ax * ax, 0.0)) * (1.0 + 1e-12) + cull_grow;
      lo[i] = c[i] - e;
      hi[i] = c[i] + e;
    }
    return true;
  }
};

}  // namespace cbf
