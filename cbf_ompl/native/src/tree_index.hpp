// Spatial index over the tree's reference points: nearest and radius queries.
//
// A Bentley-Saxe "logarithmic" forest of static k-d trees. Points enter an
// unindexed buffer of at most kBufferSize points; when it is full, the buffer
// and every occupied level 0..j-1 are merged into level j (the first empty
// one), which then holds kBufferSize * 2^j points in one balanced k-d tree.
// Inserting is amortised O(log^2 n), a query visits O(log n) balanced trees,
// and no query ever scans all points. The workspace dimension is a run-time
// parameter (2 for the planar robots, 3 for the next capability).
//
// Tie-breaking is part of the contract, independent of the trees' shapes:
// nearest() returns the point with the smallest (squared distance, id) pair,
// i.e. the lowest id among the equally near ones (what numpy's argmin over
// the vertices in index order returns), and within() returns its points in
// ascending id order (what np.flatnonzero returns). Squared distances are
// summed left to right over the coordinates of (query - point), the same
// floating-point value numpy's einsum gives for two coordinates.
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

namespace cbf {

class KdForest {
 public:
  explicit KdForest(int dim);

  int dim() const { return dim_; }
  std::size_t size() const { return size_; }
  void clear();

  // Adds point `p` (dim coordinates, copied) under the caller's `id`.
  void insert(std::int64_t id, const double* p);

  // (id, squared distance) of the nearest point; (-1, +inf) when empty.
  std::pair<std::int64_t, double> nearest(const double* q) const;

  // Every point with squared distance <= r2, in ascending id order, with
  // its squared distance (appended to ids and d2 after clearing them).
  void within(const double* q, double r2, std::vector<std::int64_t>& ids, std::vector<double>& d2) const;

  // Number of occupied static levels (for tests of the structure).
  int levels() const;

 private:
  static constexpr int kBufferSize = 32;
  static constexpr int kLeafSize = 8;

  struct Node {
    std::int32_t begin = 0, end = 0;     // point range of the node in its level
    std::int32_t left = -1, right = -1;  // children; -1 for a leaf
  };
  struct Level {
    std::vector<double> pts;       // coordinates, point-major, in k-d order
    std::vector<std::int64_t> ids;
    std::vector<Node> nodes;       // nodes[0] is the root
    std::vector<double> box;       // per node: dim lows then dim highs
    bool empty() const { return ids.empty(); }
  };

  struct Best {
    std::int64_t id = -1;
    double d2 = 0.0;
  };

  double dist2(const double* q, const double* p) const;
  double box_dist2(const double* q, const double* box) const;
  void build(Level& level);
  std::int32_t build_node(Level& level, std::vector<std::int32_t>& order, std::int32_t begin, std::int32_t end,
                          const std::vector<double>& src);
  void nearest_in(const Level& level, std::int32_t node, const double* q, Best& best) const;
  void within_in(const Level& level, std::int32_t node, const double* q, double r2,
                 std::vector<std::pair<std::int64_t, double>>& out) const;

  int dim_;
  std::size_t size_ = 0;
  std::vector<double> buffer_pts_;
  std::vector<std::int64_t> buffer_ids_;
  std::vector<Level> levels_;
};

}  // namespace cbf
