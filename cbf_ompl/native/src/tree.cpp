// The planner's search tree (see tree.hpp for the layout).
#include "tree.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace cbf {

Tree::Tree(int state_dim, int control_dim, int ref_dim) : nx_(state_dim), nu_(control_dim), index_(ref_dim) {
  if (state_dim < 1 || control_dim < 1) throw std::invalid_argument("Tree: state_dim and control_dim must be >= 1");
  if (ref_dim < 1 || ref_dim > state_dim) {
    throw std::invalid_argument("Tree: ref_dim must be in [1, state_dim], got " + std::to_string(ref_dim));
  }
  reserve_initial();
}

void Tree::reserve_initial() {
  // Views of an empty tree need valid (non-null) buffers too.
  state_.reserve(kInitialCapacity * static_cast<std::size_t>(nx_), 0);
  cost_.reserve(kInitialCapacity, 0);
  arc_.reserve(kInitialCapacity, 0);
  parent_.reserve(kInitialCapacity, 0);
  goal_.reserve(kInitialCapacity, 0);
}

void Tree::clear() {
  n_ = 0;
  state_.reset();
  cost_.reset();
  arc_.reset();
  parent_.reset();
  goal_.reset();
  first_child_.clear();
  next_sibling_.clear();
  prev_sibling_.clear();
  edge_state_off_.clear();
  edge_ctrl_off_.clear();
  edge_len_.clear();
  pool_states_.clear();
  pool_controls_.clear();
  pool_durations_.clear();
  pool_used_ = live_rows_ = 0;
  goals_.clear();
  index_.clear();
  reserve_initial();
}

void Tree::check_vertex(std::int64_t i, const char* what) const {
  if (i < 0 || i >= n_) {
    throw std::out_of_range(std::string(what) + " " + std::to_string(i) + " out of range [0, " + std::to_string(n_) +
                            ")");
  }
}

void Tree::check_edge(const EdgeView& edge) {
  if (edge.len < 2) throw std::invalid_argument("edge needs at least 2 states, got " + std::to_string(edge.len));
}

std::int64_t Tree::add_vertex(const double* q, std::int64_t parent, double cost, double arc, bool goal,
                              EdgeView edge) {
  if (n_ == 0) {
    if (parent != -1) throw std::invalid_argument("the first vertex is the root: its parent must be -1");
    if (edge.len != 0) throw std::invalid_argument("the root has no edge");
  } else {
    check_vertex(parent, "parent");
    check_edge(edge);
  }
  const std::int64_t i = n_;
  const auto n = static_cast<std::size_t>(n_);
  state_.reserve((n + 1) * nx_, n * nx_);
  cost_.reserve(n + 1, n);
  arc_.reserve(n + 1, n);
  parent_.reserve(n + 1, n);
  goal_.reserve(n + 1, n);
  std::copy(q, q + nx_, state_.data() + n * nx_);
  cost_.data()[n] = cost;
  arc_.data()[n] = arc;
  parent_.data()[n] = parent;
  goal_.data()[n] = goal;
  first_child_.push_back(-1);
  next_sibling_.push_back(-1);
  prev_sibling_.push_back(-1);
  edge_state_off_.push_back(0);
  edge_ctrl_off_.push_back(0);
  edge_len_.push_back(0);
  n_ = i + 1;
  if (parent >= 0) {
    store_edge(i, edge);
    link_child(parent, i);
  }
  if (goal) {
    goals_.push_back(i);
  } else {
    index_.insert(i, q);
  }
  return i;
}

void Tree::store_edge(std::int64_t i, const EdgeView& edge) {
  const std::int64_t len = edge.len;
  const std::int64_t old = edge_len_[i];
  edge_state_off_[i] = pool_used_;
  edge_ctrl_off_[i] = static_cast<std::int64_t>(pool_durations_.size());
  edge_len_[i] = len;
  pool_states_.insert(pool_states_.end(), edge.states, edge.states + len * nx_);
  pool_controls_.insert(pool_controls_.end(), edge.controls, edge.controls + (len - 1) * nu_);
  pool_durations_.insert(pool_durations_.end(), edge.durations, edge.durations + (len - 1));
  pool_used_ += len;
  live_rows_ += len - old;
  if (pool_used_ > 1024 && pool_used_ > 2 * live_rows_) compact_pool();
}

void Tree::compact_pool() {
  std::vector<double> states, controls, durations;
  states.reserve(static_cast<std::size_t>(live_rows_) * nx_);
  controls.reserve(static_cast<std::size_t>(live_rows_) * nu_);
  durations.reserve(static_cast<std::size_t>(live_rows_));
  for (std::int64_t v = 0; v < n_; ++v) {
    const std::int64_t len = edge_len_[v];
    if (len == 0) continue;
    const auto so = static_cast<std::size_t>(edge_state_off_[v]), co = static_cast<std::size_t>(edge_ctrl_off_[v]);
    edge_state_off_[v] = static_cast<std::int64_t>(states.size()) / nx_;
    edge_ctrl_off_[v] = static_cast<std::int64_t>(durations.size());
    states.insert(states.end(), pool_states_.begin() + so * nx_, pool_states_.begin() + (so + len) * nx_);
    controls.insert(controls.end(), pool_controls_.begin() + co * nu_, pool_controls_.begin() + (co + len - 1) * nu_);
    durations.insert(durations.end(), pool_durations_.begin() + co, pool_durations_.begin() + co + len - 1);
  }
  pool_states_ = std::move(states);
  pool_controls_ = std::move(controls);
  pool_durations_ = std::move(durations);
  pool_used_ = live_rows_;
}

void Tree::link_child(std::int64_t parent, std::int64_t child) {
  const std::int64_t head = first_child_[parent];
  next_sibling_[child] = head;
  prev_sibling_[child] = -1;
  if (head >= 0) prev_sibling_[head] = child;
  first_child_[parent] = child;
}

void Tree::unlink_child(std::int64_t child) {
  const std::int64_t parent = parent_.data()[child];
  const std::int64_t prev = prev_sibling_[child], next = next_sibling_[child];
  if (prev >= 0) {
    next_sibling_[prev] = next;
  } else {
    first_child_[parent] = next;
  }
  if (next >= 0) prev_sibling_[next] = prev;
  next_sibling_[child] = prev_sibling_[child] = -1;
}

void Tree::reparent(std::int64_t j, std::int64_t new_parent, double cost, double arc, EdgeView edge) {
  check_vertex(j, "vertex");
  check_vertex(new_parent, "new parent");
  if (parent_.data()[j] < 0) throw std::invalid_argument("the root cannot be reparented");
  check_edge(edge);
  // No cycles: the new parent must not be j or below it.
  for (std::int64_t v = new_parent; v >= 0; v = parent_.data()[v]) {
    if (v == j) {
      throw std::invalid_argument("new parent " + std::to_string(new_parent) + " is vertex " + std::to_string(j) +
                                  " or one of its descendants");
    }
  }
  unlink_child(j);
  parent_.data()[j] = new_parent;
  link_child(new_parent, j);
  store_edge(j, edge);
  arc_.data()[j] = arc;
  // Every descendant's cost-to-come changes by the same amount.
  double* c = cost_.data();
  const double delta = cost - c[j];
  stack_.clear();
  stack_.push_back(j);
  while (!stack_.empty()) {
    const std::int64_t v = stack_.back();
    stack_.pop_back();
    c[v] += delta;
    for (std::int64_t k = first_child_[v]; k >= 0; k = next_sibling_[k]) stack_.push_back(k);
  }
}

std::vector<std::int64_t> Tree::chain(std::int64_t i) const {
  check_vertex(i, "vertex");
  std::vector<std::int64_t> out;
  for (std::int64_t v = i; v >= 0; v = parent_.data()[v]) out.push_back(v);
  std::reverse(out.begin(), out.end());
  return out;
}

EdgeView Tree::edge(std::int64_t i) const {
  check_vertex(i, "vertex");
  EdgeView e;
  e.len = edge_len_[i];
  if (e.len == 0) return e;
  e.states = pool_states_.data() + edge_state_off_[i] * nx_;
  e.controls = pool_controls_.data() + edge_ctrl_off_[i] * nu_;
  e.durations = pool_durations_.data() + edge_ctrl_off_[i];
  return e;
}

DensePath Tree::dense_path(std::int64_t i) const {
  const std::vector<std::int64_t> ids = chain(i);
  DensePath out;
  std::int64_t len = 1;
  for (std::size_t k = 1; k < ids.size(); ++k) len += edge_len_[ids[k]] - 1;
  out.len = len;
  out.states.reserve(static_cast<std::size_t>(len) * nx_);
  out.controls.reserve(static_cast<std::size_t>(len - 1) * nu_);
  out.durations.reserve(static_cast<std::size_t>(len - 1));
  const double* root = state_.data() + ids[0] * nx_;
  out.states.insert(out.states.end(), root, root + nx_);
  for (std::size_t k = 1; k < ids.size(); ++k) {
    const EdgeView e = edge(ids[k]);
    out.states.insert(out.states.end(), e.states + nx_, e.states + e.len * nx_);
    out.controls.insert(out.controls.end(), e.controls, e.controls + (e.len - 1) * nu_);
    out.durations.insert(out.durations.end(), e.durations, e.durations + (e.len - 1));
  }
  return out;
}

std::int64_t Tree::best_goal() const {
  std::int64_t best = -1;
  const double* c = cost_.data();
  for (const std::int64_t g : goals_) {
    // Strictly cheaper only: goals_ is in ascending id order, so ties keep the lowest id.
    if (best < 0 || c[g] < c[best]) best = g;
  }
  return best;
}

void Tree::mark_solution(std::int64_t i) {
  check_vertex(i, "vertex");
  const auto at = std::lower_bound(goals_.begin(), goals_.end(), i);
  if (at == goals_.end() || *at != i) goals_.insert(at, i);
}

std::vector<std::int64_t> Tree::children(std::int64_t i) const {
  check_vertex(i, "vertex");
  std::vector<std::int64_t> out;
  for (std::int64_t k = first_child_[i]; k >= 0; k = next_sibling_[k]) out.push_back(k);
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace cbf
