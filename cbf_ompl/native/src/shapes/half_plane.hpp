// Half-space barrier h(p) = b - n^T p (workspace bounds): admissible at h >= 0
// inclusive. Linear, so its segment minimum is the smaller end value and over a
// tube of radius r it loses at most |n| r.
#pragma once
#include <cmath>
#include <limits>

#include "steer/linalg.hpp"

namespace cbf {

template <int D>
struct HalfPlane {
  static constexpr bool strict = false;
  // The key of this shape's rows (HalfPlaneBarrier.native_rows) and its entry in SHAPE_SLOTS.
  static constexpr const char* name = "half_plane";
  Vec<D> n{};
  double b = 0.0;
  double n_norm = 0.0;

  static bool admissible(double v) { return v >= 0.0; }

  // Row layout: n (D), b.
  static int row_size() { return D + 1; }
  static HalfPlane from_row(const double* row) {
    HalfPlane h;
    for (int i = 0; i < D; ++i) h.n[i] = row[i];
    h.b = row[D];
    h.n_norm = std::sqrt(dot<D>(h.n, h.n));
    return h;
  }
  double value(const Vec<D>& p) const { return b - dot<D>(n, p); }
  Vec<D> gradient(const Vec<D>&) const {
    Vec<D> g{};
    for (int i = 0; i < D; ++i) g[i] = -n[i];
    return g;
  }
  double hvv(const Vec<D>&, const Vec<D>&) const { return 0.0; }
  double segment_min(const Vec<D>&, const Vec<D>&, double h0, double h1) const { return h0 < h1 ? h0 : h1; }
  double tube_lower_bound(const Vec<D>&, const Vec<D>&, double h0, double h1, const Vec<D>&, double,
                          double dev) const {
    const double m = h0 < h1 ? h0 : h1;
    return dev > 0.0 ? m - n_norm * dev : m;
  }
  void prepare_cull(double, double, double) {}
  // Exact: over the disc h >= b - n.p0 - |n| R and |grad h| = |n|.
  bool may_matter(const Vec<D>& p0, double reach, double c_h, double c_g, double margin) const {
    const double low = value(p0) - n_norm * reach;
    return !(c_h * (low - margin) > n_norm * c_g * (1.0 + 1e-9) + 1e-12);
  }
  // A half-plane matters on an unbounded region: never in ShapeGrid's cells, always checked.
  bool cull_box(Vec<D>&, Vec<D>&) const { return false; }
};

}  // namespace cbf
