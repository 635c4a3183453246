// A spatial index over one slot's shapes, so that Scene::cull asks may_matter
// only about the shapes near the query point instead of about all of them.
//
// Contract with the shapes: shape.cull_box(lo, hi) returns false if the
// shape's culling region is unbounded (it is then asked on every call), else a
// box such that may_matter(p0, R) can only be true when the ball B(p0, R)
// meets [lo, hi]. The index only pre-filters: visit() calls f(i) for a
// superset of the shapes may_matter keeps, Scene::cull asks may_matter about
// each and sorts what it keeps, so the kept set and its order are exactly the
// linear scan's.
//
// The index: shapes are grouped into levels by the half-extent e of their box
// (one level per power of two of max_i e_i), and each level is a uniform grid
// (CSR buckets) over the box centres, one cell per shape, so no shape is found
// twice. A query from p0 with reach R visits, per level, the cells of the box
// p0 +- (R + e_max(level)).
//
// Why no kept shape is missed: if B(p0, R) meets the box of centre c and
// half-extents e, then |c_i - p0_i| <= R + e_i <= R + e_max on every axis, so
// c lies in the query box. The cell map x -> clamp(floor((x - origin_i) *
// inv_w), 0, n_i - 1) is monotone in x (IEEE subtraction, multiplication by a
// positive constant, floor and clamp all are), so c's cell lies inside the
// query's cell range. Boxes are padded by 1e-9 of their magnitude and the
// query box by 1e-9 of its own, seven orders of magnitude above the few-ulp
// rounding of may_matter's test and of the centres, extents and box ends.
//
// Cost of a query: the candidates of a level lie in a box of side
// 2 (R + e_max) + w around p0 (w the cell width, about e_max), against the
// ball of radius R + e where the kept ones lie; for equal shapes that is
// (4 / pi) (1 + w / (2 (R + e)))^2 times the kept count in 2-D.
#pragma once
#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <vector>

#include "steer/linalg.hpp"

namespace cbf {

template <int D>
class ShapeGrid {
 public:
  // Index the shapes of `all` (one slot). Called once per culling set-up.
  template <class S>
  void build(const std::vector<S>& all) {
    levels_.clear();
    always_.clear();
    std::map<int, std::vector<Entry>> by_exponent;
    for (int i = 0; i < static_cast<int>(all.size()); ++i) {
      Vec<D> lo{}, hi{};
      Entry en{i, {}, 0.0};
      if (!all[i].cull_box(lo, hi) || !centre_of(lo, hi, en)) {
        always_.push_back(i);
        continue;
      }
      by_exponent[std::ilogb(en.e)].push_back(en);
    }
    for (auto& [exponent, entries] : by_exponent) {
      levels_.emplace_back();
      levels_.back().build(entries);
    }
  }

  // f(i) for every shape i that may_matter could keep for a run from p0
  // within reach R, each once, in no particular order (shapes with an
  // unbounded region included). False, with no call made: the index cannot
  // answer (R or p0 not finite; the caller then scans every shape).
  template <class F>
  bool visit(const Vec<D>& p0, double R, F&& f) const {
    if (!std::isfinite(R) || R < 0.0) return false;
    double mag = R;
    for (int i = 0; i < D; ++i) {
      if (!std::isfinite(p0[i])) return false;
      mag += std::fabs(p0[i]);
    }
    for (const Level& lv : levels_) lv.visit(p0, R, mag, f);
    for (int i : always_) f(i);
    return true;
  }

  // Tests and benchmarks: the grid cells over all levels, and the shapes asked on every call.
  long num_cells() const {
    long n = 0;
    for (const Level& lv : levels_) n += lv.num_cells();
    return n;
  }
  const std::vector<int>& always_checked() const { return always_; }

 private:
  struct Entry {
    int index;
    Vec<D> c;  // box centre
    double e;  // largest half-extent of the box
  };

  // One grid over the centres of shapes of similar size.
  class Level {
   public:
    void build(const std::vector<Entry>& entries) {
      e_max_ = 0.0;
      origin_ = top_ = entries[0].c;
      for (const Entry& en : entries) {
        e_max_ = std::max(e_max_, en.e);
        for (int i = 0; i < D; ++i) {
          origin_[i] = std::min(origin_[i], en.c[i]);
          top_[i] = std::max(top_[i], en.c[i]);
        }
      }
      centre_mag_ = 0.0;
      for (int i = 0; i < D; ++i) centre_mag_ = std::max({centre_mag_, std::fabs(origin_[i]), std::fabs(top_[i])});
      choose_cells(static_cast<double>(entries.size()));
      fill(entries);
    }

    template <class F>
    void visit(const Vec<D>& p0, double R, double mag, F&& f) const {
      const double half = R + e_max_;
      const double pad = 1e-9 * (mag + e_max_ + centre_mag_) + 1e-300;
      std::array<long, D> a{}, b{};
      double cells = 1.0;
      for (int i = 0; i < D; ++i) {
        const double lo = p0[i] - half - pad, hi = p0[i] + half + pad;
        if (hi < origin_[i] || lo > top_[i]) return;  // no centre of this level in the query box
        a[i] = cell(lo, i);
        b[i] = cell(hi, i);
        cells *= static_cast<double>(b[i] - a[i] + 1);
      }
      if (cells > static_cast<double>(items_.size())) {
        for (int k : items_) f(k);  // a box wider than the level: its list is shorter than its cells
        return;
      }
      for_cells(a, b, [&](long c) {
        for (long t = start_[c]; t < start_[c + 1]; ++t) f(items_[t]);
      });
    }

    long num_cells() const { return static_cast<long>(start_.size()) - 1; }

   private:
    double e_max_ = 0.0, centre_mag_ = 0.0, inv_w_ = 1.0;
    Vec<D> origin_{}, top_{};  // the bounding box of the centres
    std::array<long, D> dims_{};
    std::vector<long> start_;  // CSR: the shapes of cell k are items_[start_[k] .. start_[k+1])
    std::vector<int> items_;

    // Cell width e_max (the candidates' box grows by one cell), widened
    // until there are at most 4 cells per shape.
    void choose_cells(double count) {
      double span = 0.0;
      for (int i = 0; i < D; ++i) span = std::max(span, top_[i] - origin_[i]);
      if (!std::isfinite(span)) {  // centres near the largest doubles: one cell (the level is a list)
        inv_w_ = 0.0;
        dims_.fill(1);
        return;
      }
      double w = e_max_;
      if (!(w > 0.0)) w = span > 0.0 ? span : 1.0;
      for (;;) {
        double total = 1.0;
        for (int i = 0; i < D; ++i) total *= std::floor((top_[i] - origin_[i]) / w) + 1.0;
        if (total <= 4.0 * count + 16.0) break;
        w *= 1.5;
      }
      inv_w_ = 1.0 / w;
      for (int i = 0; i < D; ++i) dims_[i] = static_cast<long>(std::floor((top_[i] - origin_[i]) / w)) + 1;
    }

    long cell(double x, int i) const {
      const double t = std::floor((x - origin_[i]) * inv_w_);
      if (!(t > 0.0)) return 0;
      const double last = static_cast<double>(dims_[i] - 1);
      return t < last ? static_cast<long>(t) : dims_[i] - 1;
    }

    long flat(const std::array<long, D>& c) const {
      long k = 0;
      for (int i = 0; i < D; ++i) k = k * dims_[i] + c[i];
      return k;
    }

    long flat_cell(const Vec<D>& p) const {
      std::array<long, D> c{};
      for (int i = 0; i < D; ++i) c[i] = cell(p[i], i);
      return flat(c);
    }

    // f(flat cell index) for every cell of the range [a, b] (inclusive per axis).
    template <class F>
    void for_cells(const std::array<long, D>& a, const std::array<long, D>& b, F&& f) const {
      std::array<long, D> c = a;
      for (;;) {
        f(flat(c));
        int i = D - 1;
        while (i >= 0 && c[i] == b[i]) {
          c[i] = a[i];
          --i;
        }
        if (i < 0) return;
        ++c[i];
      }
    }

    void fill(const std::vector<Entry>& entries) {
      long ncell = 1;
      for (int i = 0; i < D; ++i) ncell *= dims_[i];
      start_.assign(static_cast<size_t>(ncell) + 1, 0);
      for (const Entry& en : entries) ++start_[flat_cell(en.c) + 1];
      for (long c = 0; c < ncell; ++c) start_[c + 1] += start_[c];
      items_.assign(entries.size(), 0);
      std::vector<long> next(start_.begin(), start_.end() - 1);
      for (const Entry& en : entries) items_[next[flat_cell(en.c)]++] = en.index;
    }
  };

  std::vector<Level> levels_;
  std::vector<int> always_;  // ascending

  // Pad [lo, hi] by 1e-9 of its magnitude and take its centre and largest
  // half-extent; false if it is not a finite box.
  static bool centre_of(Vec<D> lo, Vec<D> hi, Entry& en) {
    en.e = 0.0;
    for (int i = 0; i < D; ++i) {
      if (!std::isfinite(lo[i]) || !std::isfinite(hi[i]) || !(lo[i] <= hi[i])) return false;
      const double pad = 1e-9 * std::fabs(lo[i]) + 1e-9 * std::fabs(hi[i]) + 1e-300;  // no overflow
      lo[i] -= pad;
      hi[i] += pad;
      en.c[i] = 0.5 * lo[i] + 0.5 * hi[i];
      const double e = std::max(hi[i] - en.c[i], en.c[i] - lo[i]);
      if (!std::isfinite(en.c[i]) || !(e > 0.0) || !std::isfinite(e)) return false;  // beyond the doubles
      en.e = std::max(en.e, e);
    }
    return true;
  }
};

}  // namespace cbf
