// A uniform bucket grid over the culling boxes of one slot's shapes, so that
// Scene::cull visits only the shapes near the query point instead of all of them.
//
// Contract with the shapes: shape.cull_box(lo, hi) returns false if the
// shape's culling region is unbounded (it then goes into the always-checked
// list), else a box such that may_matter(p0, R) can only be true when the ball
// B(p0, R) meets [lo, hi] (up to rounding, which the padding below absorbs).
// The grid is only a pre-filter: candidates() returns, in ascending index
// order, a superset of the shapes may_matter keeps, and Scene::cull still asks
// may_matter about each one, so the kept set and its order are exactly those
// of the linear scan.
//
// Why no kept shape is missed: if B(p0, R) meets the shape's box in a point q,
// then q lies in the shape's box and in the query box [p0 - R, p0 + R]. The
// cell map x -> clamp(floor((x - origin_i) * inv_w), 0, n_i - 1) is
// monotone in x (IEEE subtraction, multiplication by a positive constant,
// floor and clamp all are), so the cell of q lies inside both cell ranges.
// Both boxes are padded by 1e-9 of their magnitude, seven orders of magnitude
// above the few-ulp rounding of may_matter's own test and of the box ends.
#pragma once
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <iterator>
#include <vector>

#include "steer/linalg.hpp"

namespace cbf {

template <int D>
class ShapeGrid {
 public:
  // Index the shapes of `all` (one slot). Called once per culling set-up.
  template <class S>
  void build(const std::vector<S>& all) {
    *this = ShapeGrid{};
    n_shapes_ = static_cast<int>(all.size());
    stamp_.assign(all.size(), 0);
    std::vector<Vec<D>> lo(all.size()), hi(all.size());
    std::vector<int> boxed;
    for (int i = 0; i < n_shapes_; ++i) {
      if (all[i].cull_box(lo[i], hi[i]) && pad_box(lo[i], hi[i]))
        boxed.push_back(i);
      else
        always_.push_back(i);
    }
    if (boxed.empty()) return;
    choose_cells(lo, hi, boxed);
    fill_cells(lo, hi, boxed);
    built_ = true;
  }

  // Ascending indices of every shape that may_matter could keep for a run from
  // p0 within reach R (always-checked shapes included). False: the grid cannot
  // answer cheaper than the linear scan (not built, p0 or R not finite, or the
  // query box spans more cells than there are boxed shapes); `out` is then unused.
  bool candidates(const Vec<D>& p0, double R, std::vector<int>& out) {
    if (!built_ || !std::isfinite(R) || R < 0.0) return false;
    double mag = R;
    for (int i = 0; i < D; ++i) {
      if (!std::isfinite(p0[i])) return false;
      mag += std::fabs(p0[i]);
    }
    const double pad = 1e-9 * mag + 1e-300;
    Vec<D> qlo{}, qhi{};
    for (int i = 0; i < D; ++i) {
      qlo[i] = p0[i] - R - pad;
      qhi[i] = p0[i] + R + pad;
    }
    std::array<long, D> a{}, b{};
    double cells = 1.0;
    bool empty = false;
    for (int i = 0; i < D; ++i) {
      if (qhi[i] < origin_[i] || qlo[i] > top_[i]) empty = true;
      a[i] = cell(qlo[i], i);
      b[i] = cell(qhi[i], i);
      cells *= static_cast<double>(b[i] - a[i] + 1);
    }
    if (!empty && cells > static_cast<double>(boxed_count_)) return false;
    next_epoch();
    found_.clear();
    if (!empty) visit(a, b);
    std::sort(found_.begin(), found_.end());
    out.clear();
    std::merge(found_.begin(), found_.end(), always_.begin(), always_.end(), std::back_inserter(out));
    return true;
  }

  bool built() const { return built_; }
  long num_cells() const { return built_ ? static_cast<long>(start_.size()) - 1 : 0; }
  const std::vector<int>& always_checked() const { return always_; }

 private:
  // Beyond this many cells a shape is cheaper to check on every call than to index.
  static constexpr long kMaxCellsPerShape = 256;

  bool built_ = false;
  int n_shapes_ = 0;
  long boxed_count_ = 0;
  Vec<D> origin_{}, top_{};
  double inv_w_ = 1.0;
  std::array<long, D> dims_{};
  std::vector<long> start_;  // CSR: the shapes of cell k are items_[start_[k] .. start_[k+1])
  std::vector<int> items_;
  std::vector<int> always_;  // ascending
  std::vector<std::uint32_t> stamp_;  // per shape: the epoch of the query that last found it
  std::uint32_t epoch_ = 0;
  std::vector<int> found_;

  // Pad [lo, hi] by 1e-9 of its magnitude; false if it is not a finite box.
  static bool pad_box(Vec<D>& lo, Vec<D>& hi) {
    for (int i = 0; i < D; ++i) {
      if (!std::isfinite(lo[i]) || !std::isfinite(hi[i]) || !(lo[i] <= hi[i])) return false;
      const double pad = 1e-9 * (std::fabs(lo[i]) + std::fabs(hi[i])) + 1e-300;
      lo[i] -= pad;
      hi[i] += pad;
    }
    return true;
  }

  long cell(double x, int i) const {
    const double t = std::floor((x - origin_[i]) * inv_w_);
    if (!(t > 0.0)) return 0;  // also NaN (not reached: inputs are finite)
    const double last = static_cast<double>(dims_[i] - 1);
    return t < last ? static_cast<long>(t) : dims_[i] - 1;
  }

  // Cell width: the median box extent (a typical shape spans at most 2^D
  // cells), widened until the grid has at most 4 cells per boxed shape.
  void choose_cells(const std::vector<Vec<D>>& lo, const std::vector<Vec<D>>& hi, const std::vector<int>& boxed) {
    origin_ = lo[boxed[0]];
    top_ = hi[boxed[0]];
    std::vector<double> ext;
    ext.reserve(boxed.size());
    for (int k : boxed) {
      double e = 0.0;
      for (int i = 0; i < D; ++i) {
        origin_[i] = std::min(origin_[i], lo[k][i]);
        top_[i] = std::max(top_[i], hi[k][i]);
        e = std::max(e, hi[k][i] - lo[k][i]);
      }
      ext.push_back(e);
    }
    std::nth_element(ext.begin(), ext.begin() + ext.size() / 2, ext.end());
    double span = 0.0;
    for (int i = 0; i < D; ++i) span = std::max(span, top_[i] - origin_[i]);
    double w = ext[ext.size() / 2];
    if (!(w > 0.0) || !std::isfinite(w)) w = span > 0.0 ? span : 1.0;
    const double max_cells = 4.0 * static_cast<double>(boxed.size()) + 16.0;
    for (;;) {
      double total = 1.0;
      for (int i = 0; i < D; ++i) total *= std::floor((top_[i] - origin_[i]) / w) + 1.0;
      if (total <= max_cells) break;
      w *= 1.5;
    }
    inv_w_ = 1.0 / w;
    for (int i = 0; i < D; ++i) dims_[i] = static_cast<long>(std::floor((top_[i] - origin_[i]) / w)) + 1;
  }

  long flat(const std::array<long, D>& c) const {
    long k = 0;
    for (int i = 0; i < D; ++i) k = k * dims_[i] + c[i];
    return k;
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

  void fill_cells(const std::vector<Vec<D>>& lo, const std::vector<Vec<D>>& hi, std::vector<int>& boxed) {
    long ncell = 1;
    for (int i = 0; i < D; ++i) ncell *= dims_[i];
    std::vector<std::array<long, D>> ca(boxed.size()), cb(boxed.size());
    std::vector<int> indexed;
    for (size_t j = 0; j < boxed.size(); ++j) {
      const int k = boxed[j];
      long span = 1;
      for (int i = 0; i < D; ++i) {
        ca[j][i] = cell(lo[k][i], i);
        cb[j][i] = cell(hi[k][i], i);
        span *= cb[j][i] - ca[j][i] + 1;
      }
      if (span > kMaxCellsPerShape) always_.push_back(k);
      else indexed.push_back(static_cast<int>(j));
    }
    std::sort(always_.begin(), always_.end());
    boxed_count_ = static_cast<long>(indexed.size());
    start_.assign(static_cast<size_t>(ncell) + 1, 0);
    for (int j : indexed) for_cells(ca[j], cb[j], [&](long c) { ++start_[c + 1]; });
    for (long c = 0; c < ncell; ++c) start_[c + 1] += start_[c];
    items_.assign(static_cast<size_t>(start_[ncell]), 0);
    std::vector<long> fill(start_.begin(), start_.end() - 1);
    for (int j : indexed) for_cells(ca[j], cb[j], [&](long c) { items_[fill[c]++] = boxed[j]; });
  }

  void next_epoch() {
    if (++epoch_ == 0) {  // wrapped after 2^32 queries: forget every old stamp once
      std::fill(stamp_.begin(), stamp_.end(), 0);
      epoch_ = 1;
    }
  }

  void visit(const std::array<long, D>& a, const std::array<long, D>& b) {
    for_cells(a, b, [&](long c) {
      for (long t = start_[c]; t < start_[c + 1]; ++t) {
        const int k = items_[t];
        if (stamp_[k] != epoch_) {
          stamp_[k] = epoch_;
          found_.push_back(k);
        }
      }
    });
  }
};

}  // namespace cbf
