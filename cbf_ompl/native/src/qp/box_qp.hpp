// Closed-form optima of the two steering QPs over a rotated 2-D input box, and
// over the box plus one row (the former cbf_ompl/box_qp.py); in 3-D the
// CBF-QP's projections onto the box and onto the box cut by one row
// (projection3, halfspace_projection3), no CLF-QP closed form:
//   CBF-QP  min |u - u_r|^2,                      a rotation keeps |u - u_r|, so
//           over the box it is a clip per coordinate of z = R u_r;
//   CLF-QP  min |u - u_n|^2 + w delta^2,  L.u - delta <= beta, with
//           delta = max(0, L.u - beta) eliminated: a strictly convex piecewise
//           quadratic, minimised inside the box or on one of its four edges.
// Over the box and one row a.u <= b that the box optimum breaks, the optimum lies
// on the line a.u = b: a convex function of one variable on the segment where the
// line crosses the box. The caller takes an answer only if it meets every row.
#pragma once
#include <algorithm>
#include <cmath>
#include <limits>

#include "robots/robot_common.hpp"
#include "steer/linalg.hpp"

namespace cbf::boxqp {

inline void to_frame(double c, double s, double u0, double u1, double& z0, double& z1) {
  z0 = c * u0 + s * u1;
  z1 = -s * u0 + c * u1;
}
inline Vec<2> from_frame(double c, double s, double z0, double z1) { return {c * z0 - s * z1, s * z0 + c * z1}; }
inline void to_frame(const Frame<2>& f, double u0, double u1, double& z0, double& z1) { to_frame(f.c, f.s, u0, u1, z0, z1); }
inline Vec<2> from_frame(const Frame<2>& f, double z0, double z1) { return from_frame(f.c, f.s, z0, z1); }

inline Vec<2> projection(const Frame<2>& f, const Vec<2>& u) {
  double z0, z1;
  to_frame(f, u[0], u[1], z0, z1);
  return from_frame(f, clip(z0, f.lo[0], f.hi[0]), clip(z1, f.lo[1], f.hi[1]));
}

// The nearest point of a 3-D box rotated about the vertical axis: the frame's
// rotation keeps distances, so it is the clip of each frame coordinate (the
// vertical one is not rotated). Exact; the optimum over the box and rows
// whenever it meets the rows.
inline Vec<3> projection3(const Frame<3>& f, const Vec<3>& u) {
  double z0, z1;
  to_frame(f.c, f.s, u[0], u[1], z0, z1);
  const Vec<2> xy = from_frame(f.c, f.s, clip(z0, f.lo[0], f.hi[0]), clip(z1, f.lo[1], f.hi[1]));
  return {xy[0], xy[1], clip(u[2], f.lo[2], f.hi[2])};
}

// The nearest point to zr in the box lo <= z <= hi cut by the half-space
// al.z <= b (any dimension): by the KKT conditions it is z(l) = clip(zr - l al)
// for the multiplier l >= 0, 0 if clip(zr) meets the row, else the root of
// phi(l) = al.z(l) = b. phi is continuous, non-increasing and piecewise linear
// with its kinks where a coordinate reaches a bound, so the root lies on the
// first piece that ends at or below b and is found by linear interpolation.
// False if phi stays above b (the cut box is empty).
template <int N>
inline bool box_halfspace_projection(const Vec<N>& zr, const Vec<N>& al, double b, const Vec<N>& lo, const Vec<N>& hi,
                                     Vec<N>& z) {
  auto at = [&](double l) {
    double phi = 0.0;
    for (int i = 0; i < N; ++i) {
      z[i] = clip(zr[i] - l * al[i], lo[i], hi[i]);
      phi += al[i] * z[i];
    }
    return phi;
  };
  double prev = 0.0, phi_prev = at(0.0);
  if (phi_prev <= b) return true;
  double kinks[2 * N];
  int n = 0;
  for (int i = 0; i < N; ++i) {
    if (al[i] == 0.0) continue;
    const double t1 = (zr[i] - hi[i]) / al[i], t2 = (zr[i] - lo[i]) / al[i];
    if (t1 > 0.0) kinks[n++] = t1;
    if (t2 > 0.0) kinks[n++] = t2;
  }
  std::sort(kinks, kinks + n);
  for (int k = 0; k < n; ++k) {
    const double phi = at(kinks[k]);
    if (phi <= b) {
      const double l = prev + (phi_prev - b) * ((kinks[k] - prev) / (phi_prev - phi));
      at(std::fmin(std::fmax(l, prev), kinks[k]));
      return true;
    }
    prev = kinks[k];
    phi_prev = phi;
  }
  return false;
}

// box_halfspace_projection in the frame of a 3-D box rotated about the
// vertical axis: the rotation keeps distances and maps the row a.u <= b to
// (R a).z <= b.
inline bool halfspace_projection3(const Frame<3>& f, const Vec<3>& ur, const Vec<3>& a, double b, Vec<3>& out) {
  Vec<3> zr{}, al{}, z{};
  to_frame(f.c, f.s, ur[0], ur[1], zr[0], zr[1]);
  zr[2] = ur[2];
  to_frame(f.c, f.s, a[0], a[1], al[0], al[1]);
  al[2] = a[2];
  if (!box_halfspace_projection<3>(zr, al, b, f.lo, f.hi, z)) return false;
  const Vec<2> xy = from_frame(f.c, f.s, z[0], z[1]);
  out = {xy[0], xy[1], z[2]};
  return true;
}

// Minimise F along an edge where one coordinate is `fixed`; returns F, writes the free coordinate.
inline double edge_minimum(double fixed, double zn_fixed, double zn_free, double l_fixed, double l_free, double beta,
                           double w, double lo, double hi, double& t_out) {
  const double offset = l_fixed * fixed - beta;
  double t;
  if (offset + l_free * zn_free <= 0.0) {
    t = zn_free;
  } else {
    t = (zn_free - w * l_free * offset) / (1.0 + w * l_free * l_free);
    if (offset + l_free * t < 0.0 && l_free != 0.0) t = -offset / l_free;
  }
  t = clip(t, lo, hi);
  const double pen = offset + l_free * t;
  t_out = t;
  return (fixed - zn_fixed) * (fixed - zn_fixed) + (t - zn_free) * (t - zn_free) + (pen > 0.0 ? w * pen * pen : 0.0);
}

inline Vec<2> clf_minimum(const Frame<2>& f, const Vec<2>& un, const Vec<2>& L, double beta, double w) {
  double zn0, zn1, l0, l1;
  to_frame(f, un[0], un[1], zn0, zn1);
  to_frame(f, L[0], L[1], l0, l1);
  const double excess = l0 * zn0 + l1 * zn1 - beta;
  double z0 = zn0, z1 = zn1;
  if (excess > 0.0) {
    const double k = w * excess / (1.0 + w * (l0 * l0 + l1 * l1));
    z0 = zn0 - k * l0;
    z1 = zn1 - k * l1;
  }
  if (!(f.lo[0] <= z0 && z0 <= f.hi[0] && f.lo[1] <= z1 && z1 <= f.hi[1])) {
    double t, best, val;
    best = edge_minimum(f.lo[0], zn0, zn1, l0, l1, beta, w, f.lo[1], f.hi[1], t);
    double b0 = f.lo[0], b1 = t;
    val = edge_minimum(f.hi[0], zn0, zn1, l0, l1, beta, w, f.lo[1], f.hi[1], t);
    if (val < best) best = val, b0 = f.hi[0], b1 = t;
    val = edge_minimum(f.lo[1], zn1, zn0, l1, l0, beta, w, f.lo[0], f.hi[0], t);
    if (val < best) best = val, b0 = t, b1 = f.lo[1];
    val = edge_minimum(f.hi[1], zn1, zn0, l1, l0, beta, w, f.lo[0], f.hi[0], t);
    if (val < best) best = val, b0 = t, b1 = f.hi[1];
    z0 = b0;
    z1 = b1;
  }
  return from_frame(f, z0, z1);
}

// Where the line a.u = b crosses the box: p + t d for t in [t_lo, t_hi] (frame coordinates).
struct Segment {
  double p[2], d[2], t_lo, t_hi;
};

inline bool segment(const Frame<2>& f, const Vec<2>& a, double b, Segment& seg) {
  double al0, al1;
  to_frame(f, a[0], a[1], al0, al1);
  const double n2 = al0 * al0 + al1 * al1;
  if (!(n2 > 0.0)) return false;
  seg.p[0] = al0 * b / n2;
  seg.p[1] = al1 * b / n2;
  seg.d[0] = -al1;
  seg.d[1] = al0;
  const double lo[2] = {f.lo[0], f.lo[1]}, hi[2] = {f.hi[0], f.hi[1]};
  const double tiny = 1e-12 * std::sqrt(n2);
  seg.t_lo = -std::numeric_limits<double>::infinity();
  seg.t_hi = std::numeric_limits<double>::infinity();
  for (int i = 0; i < 2; ++i) {
    if (std::fabs(seg.d[i]) > tiny) {
      const double ta = (lo[i] - seg.p[i]) / seg.d[i], tb = (hi[i] - seg.p[i]) / seg.d[i];
      seg.t_lo = std::fmax(seg.t_lo, std::fmin(ta, tb));
      seg.t_hi = std::fmin(seg.t_hi, std::fmax(ta, tb));
    } else if (!(lo[i] - 1e-12 * (1.0 + std::fabs(lo[i])) <= seg.p[i] &&
                 seg.p[i] <= hi[i] + 1e-12 * (1.0 + std::fabs(hi[i])))) {
      return false;
    }
  }
  return seg.t_lo <= seg.t_hi;
}

inline Vec<2> on_segment(const Frame<2>& f, const Segment& seg, double t) {
  t = clip(t, seg.t_lo, seg.t_hi);
  return from_frame(f, clip(seg.p[0] + t * seg.d[0], f.lo[0], f.hi[0]), clip(seg.p[1] + t * seg.d[1], f.lo[1], f.hi[1]));
}

inline bool line_projection(const Frame<2>& f, const Vec<2>& u, const Vec<2>& a, double b, Vec<2>& out) {
  Segment seg;
  if (!segment(f, a, b, seg)) return false;
  double zr0, zr1;
  to_frame(f, u[0], u[1], zr0, zr1);
  const double t = ((zr0 - seg.p[0]) * seg.d[0] + (zr1 - seg.p[1]) * seg.d[1]) /
                   (seg.d[0] * seg.d[0] + seg.d[1] * seg.d[1]);
  out = on_segment(f, seg, t);
  return true;
}

inline bool line_clf_minimum(const Frame<2>& f, const Vec<2>& un, const Vec<2>& L, double beta, double w,
                             const Vec<2>& a, double b, Vec<2>& out) {
  Segment seg;
  if (!segment(f, a, b, seg)) return false;
  double zn0, zn1, l0, l1;
  to_frame(f, un[0], un[1], zn0, zn1);
  to_frame(f, L[0], L[1], l0, l1);
  const double dd = seg.d[0] * seg.d[0] + seg.d[1] * seg.d[1];
  const double t_free = ((zn0 - seg.p[0]) * seg.d[0] + (zn1 - seg.p[1]) * seg.d[1]) / dd;
  const double offset = l0 * seg.p[0] + l1 * seg.p[1] - beta;
  const double ld = l0 * seg.d[0] + l1 * seg.d[1];
  double t;
  if (offset + ld * t_free <= 0.0) {
    t = t_free;
  } else {
    t = (dd * t_free - w * ld * offset) / (dd + w * ld * ld);
    if (offset + ld * t < 0.0 && ld != 0.0) t = -offset / ld;
  }
  out = on_segment(f, seg, t);
  return true;
}

}  // namespace cbf::boxqp
