// Logarithmic forest of static k-d trees (see tree_index.hpp for the contract).
#include "tree_index.hpp"

#include <algorithm>
#include <limits>
#include <numeric>
#include <stdexcept>

namespace cbf {

KdForest::KdForest(int dim) : dim_(dim) {
  if (dim < 1) throw std::invalid_argument("KdForest: dim must be >= 1");
  buffer_pts_.reserve(static_cast<std::size_t>(kBufferSize) * dim);
  buffer_ids_.reserve(kBufferSize);
}

void KdForest::clear() {
  size_ = 0;
  buffer_pts_.clear();
  buffer_ids_.clear();
  levels_.clear();
}

int KdForest::levels() const {
  int n = 0;
  for (const Level& l : levels_) n += l.empty() ? 0 : 1;
  return n;
}

double KdForest::dist2(const double* q, const double* p) const {
  // Left to right, as numpy's einsum sums two coordinates.
  double s = 0.0;
  for (int k = 0; k < dim_; ++k) {
    const double t = q[k] - p[k];
    s += t * t;
  }
  return s;
}

double KdForest::box_dist2(const double* q, const double* box) const {
  // A lower bound of dist2 to every point in the box, also in floating
  // point: rounding of a difference is monotone, so |fl(q - x)| >= fl(lo - q)
  // for q < lo <= x, and squares and sums are monotone too.
  double s = 0.0;
  for (int k = 0; k < dim_; ++k) {
    const double lo = box[k], hi = box[dim_ + k];
    double t = 0.0;
    if (q[k] < lo) {
      t = lo - q[k];
    } else if (q[k] > hi) {
      t = q[k] - hi;
    }
    s += t * t;
  }
  return s;
}

void KdForest::insert(std::int64_t id, const double* p) {
  buffer_pts_.insert(buffer_pts_.end(), p, p + dim_);
  buffer_ids_.push_back(id);
  ++size_;
  if (static_cast<int>(buffer_ids_.size()) < kBufferSize) return;
  // Merge the buffer and levels 0..j-1 into the first empty level j.
  std::size_t j = 0;
  while (j < levels_.size() && !levels_[j].empty()) ++j;
  if (j == levels_.size()) levels_.emplace_back();
  Level merged;
  merged.pts = std::move(buffer_pts_);
  merged.ids = std::move(buffer_ids_);
  for (std::size_t k = 0; k < j; ++k) {
    Level& l = levels_[k];
    merged.pts.insert(merged.pts.end(), l.pts.begin(), l.pts.end());
    merged.ids.insert(merged.ids.end(), l.ids.begin(), l.ids.end());
    l = Level();
  }
  build(merged);
  levels_[j] = std::move(merged);
  buffer_pts_.clear();
  buffer_ids_.clear();
  buffer_pts_.reserve(static_cast<std::size_t>(kBufferSize) * dim_);
  buffer_ids_.reserve(kBufferSize);
}

void KdForest::build(Level& level) {
  const auto n = static_cast<std::int32_t>(level.ids.size());
  std::vector<std::int32_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  const std::vector<double> src = level.pts;
  const std::vector<std::int64_t> src_ids = level.ids;
  level.nodes.clear();
  level.box.clear();
  level.nodes.reserve(static_cast<std::size_t>(2 * (n / kLeafSize + 1)));
  build_node(level, order, 0, n, src);
  // Store the points in k-d order so that each leaf is contiguous.
  for (std::int32_t i = 0; i < n; ++i) {
    const std::int32_t s = order[i];
    std::copy(src.begin() + static_cast<std::ptrdiff_t>(s) * dim_,
              src.begin() + static_cast<std::ptrdiff_t>(s + 1) * dim_,
              level.pts.begin() + static_cast<std::ptrdiff_t>(i) * dim_);
    level.ids[i] = src_ids[s];
  }
}

std::int32_t KdForest::build_node(Level& level, std::vector<std::int32_t>& order, std::int32_t begin,
                                  std::int32_t end, const std::vector<double>& src) {
  const auto index = static_cast<std::int32_t>(level.nodes.size());
  level.nodes.push_back(Node{begin, end, -1, -1});
  const std::size_t box_at = level.box.size();
  level.box.resize(box_at + 2 * static_cast<std::size_t>(dim_));
  double* box = level.box.data() + box_at;
  for (int k = 0; k < dim_; ++k) {
    box[k] = std::numeric_limits<double>::infinity();
    box[dim_ + k] = -std::numeric_limits<double>::infinity();
  }
  for (std::int32_t i = begin; i < end; ++i) {
    const double* p = src.data() + static_cast<std::ptrdiff_t>(order[i]) * dim_;
    for (int k = 0; k < dim_; ++k) {
      box[k] = std::min(box[k], p[k]);
      box[dim_ + k] = std::max(box[dim_ + k], p[k]);
    }
  }
  if (end - begin <= kLeafSize) return index;
  int axis = 0;
  double widest = -1.0;
  for (int k = 0; k < dim_; ++k) {
    const double w = box[dim_ + k] - box[k];
    if (w > widest) {
      widest = w;
      axis = k;
    }
  }
  if (widest <= 0.0) return index;  // all points coincide: one (large) leaf
  // Median split by (coordinate, position in src): a strict total order, so
  // the split is the same on every run.
  const std::int32_t mid = begin + (end - begin) / 2;
  std::nth_element(order.begin() + begin, order.begin() + mid, order.begin() + end,
                   [&](std::int32_t a, std::int32_t b) {
                     const double ca = src[static_cast<std::size_t>(a) * dim_ + axis];
                     const double cb = src[static_cast<std::size_t>(b) * dim_ + axis];
                     return ca < cb || (ca == cb && a < b);
                   });
  const std::int32_t left = build_node(level, order, begin, mid, src);
  const std::int32_t right = build_node(level, order, mid, end, src);
  level.nodes[index].left = left;
  level.nodes[index].right = right;
  return index;
}

std::pair<std::int64_t, double> KdForest::nearest(const double* q) const {
  Best best;
  best.d2 = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < buffer_ids_.size(); ++i) {
    const double d = dist2(q, buffer_pts_.data() + i * dim_);
    if (d < best.d2 || (d == best.d2 && buffer_ids_[i] < best.id)) best = Best{buffer_ids_[i], d};
  }
  for (const Level& l : levels_) {
    if (!l.empty()) nearest_in(l, 0, q, best);
  }
  return {best.id, best.d2};
}

void KdForest::nearest_in(const Level& level, std::int32_t node, const double* q, Best& best) const {
  const Node& nd = level.nodes[node];
  if (nd.left < 0) {
    for (std::int32_t i = nd.begin; i < nd.end; ++i) {
      const double d = dist2(q, level.pts.data() + static_cast<std::ptrdiff_t>(i) * dim_);
      const std::int64_t id = level.ids[i];
      if (d < best.d2 || (d == best.d2 && (best.id < 0 || id < best.id))) best = Best{id, d};
    }
    return;
  }
  const double dl = box_dist2(q, level.box.data() + static_cast<std::size_t>(nd.left) * 2 * dim_);
  const double dr = box_dist2(q, level.box.data() + static_cast<std::size_t>(nd.right) * 2 * dim_);
  // Nearer child first; a child is skipped only when it is strictly farther
  // than the best so far (an equally far one may hold a lower id).
  const bool left_first = dl <= dr;
  const std::int32_t first = left_first ? nd.left : nd.right;
  const std::int32_t second = left_first ? nd.right : nd.left;
  const double d_first = left_first ? dl : dr, d_second = left_first ? dr : dl;
  if (!(d_first > best.d2)) nearest_in(level, first, q, best);
  if (!(d_second > best.d2)) nearest_in(level, second, q, best);
}

void KdForest::within(const double* q, double r2, std::vector<std::int64_t>& ids, std::vector<double>& d2) const {
  std::vector<std::pair<std::int64_t, double>> hits;
  for (std::size_t i = 0; i < buffer_ids_.size(); ++i) {
    const double d = dist2(q, buffer_pts_.data() + i * dim_);
    if (d <= r2) hits.emplace_back(buffer_ids_[i], d);
  }
  for (const Level& l : levels_) {
    if (!l.empty()) within_in(l, 0, q, r2, hits);
  }
  std::sort(hits.begin(), hits.end());
  ids.clear();
  d2.clear();
  ids.reserve(hits.size());
  d2.reserve(hits.size());
  for (const auto& h : hits) {
    ids.push_back(h.first);
    d2.push_back(h.second);
  }
}

void KdForest::within_in(const Level& level, std::int32_t node, const double* q, double r2,
                         std::vector<std::pair<std::int64_t, double>>& out) const {
  const Node& nd = level.nodes[node];
  if (box_dist2(q, level.box.data() + static_cast<std::size_t>(node) * 2 * dim_) > r2) return;
  if (nd.left < 0) {
    for (std::int32_t i = nd.begin; i < nd.end; ++i) {
      const double d = dist2(q, level.pts.data() + static_cast<std::ptrdiff_t>(i) * dim_);
      if (d <= r2) out.emplace_back(level.ids[i], d);
    }
    return;
  }
  within_in(level, nd.left, q, r2, out);
  within_in(level, nd.right, q, r2, out);
}

}  // namespace cbf
