// The planner's search tree (see tree.hpp for the layout).
#include "tree.hpp"

#include <algorithm>
#include <limits>
#include <cmath>
#include <cstring>
#include <numeric>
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
  time_.reserve(kInitialCapacity, 0);
  parent_.reserve(kInitialCapacity, 0);
  goal_.reserve(kInitialCapacity, 0);
}

void Tree::clear() {
  n_ = 0;
  state_.reset();
  cost_.reset();
  arc_.reset();
  time_.reset();
  parent_.reset();
  goal_.reset();
  first_child_.clear();
  next_sibling_.clear();
  prev_sibling_.clear();
  pool_.clear();
  pool_used_ = live_rows_ = live_kept_ = 0;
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
  time_.reserve(n + 1, n);
  parent_.reserve(n + 1, n);
  goal_.reserve(n + 1, n);
  std::copy(q, q + nx_, state_.data() + n * nx_);
  // The time rule (advance_time): the parent's time, then the edge's durations one by one.
  const double t = parent >= 0 ? advance_time(time_.data()[parent], edge.durations, edge.len - 1) : 0.0;
  time_.data()[n] = t;
  cost_.data()[n] = cost_is_time_ ? t : cost;
  arc_.data()[n] = arc;
  parent_.data()[n] = parent;
  goal_.data()[n] = goal;
  first_child_.push_back(-1);
  next_sibling_.push_back(-1);
  prev_sibling_.push_back(-1);
  pool_.add_vertex();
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

void Tree::EdgePool::clear() {
  ctrl_off.clear();
  dur_off.clear();
  kept_off.clear();
  len.clear();
  dur_lead.clear();
  kept_cnt.clear();
  controls.clear();
  durations.clear();
  kept_states.clear();
  kept_idx.clear();
}

void Tree::EdgePool::add_vertex() {
  ctrl_off.push_back(0);
  dur_off.push_back(0);
  kept_off.push_back(0);
  len.push_back(0);
  dur_lead.push_back(0);
  kept_cnt.push_back(0);
}

void Tree::append_edge(EdgePool& pool, std::int64_t i, const double* start, const EdgeView& edge) const {
  const std::int64_t len = edge.len;
  const auto nx = static_cast<std::size_t>(nx_);
  pool.ctrl_off[i] = static_cast<std::int64_t>(pool.controls.size()) / nu_;
  pool.dur_off[i] = static_cast<std::int64_t>(pool.durations.size());
  pool.kept_off[i] = static_cast<std::int64_t>(pool.kept_idx.size());
  pool.len[i] = len;
  pool.controls.insert(pool.controls.end(), edge.controls, edge.controls + (len - 1) * nu_);
  // The leading run of equal durations (bit for bit) is stored once.
  std::int64_t lead = 1;
  while (lead < len - 1 && std::memcmp(edge.durations + lead, edge.durations, sizeof(double)) == 0) ++lead;
  pool.dur_lead[i] = static_cast<std::int32_t>(lead);
  pool.durations.push_back(edge.durations[0]);
  pool.durations.insert(pool.durations.end(), edge.durations + lead, edge.durations + (len - 1));
  // Keep exactly the states re-integration would not reproduce bit for bit
  // (memcmp: -0.0 and 0.0, or NaN payloads, are kept too). The prediction of
  // state k starts from the given state k - 1, which re-integration
  // reproduces by induction.
  // A steerer's own record that it integrated a state with this very function
  // stands for the prediction (it would compare equal: same function, same
  // arguments, IEEE arithmetic without contraction).
  predicted_.resize(nx);
  const bool vouched = integrator_ && edge.integrator_key && std::strcmp(edge.integrator_key, integrator_->key()) == 0;
  std::int32_t kept = 0;
  for (std::int64_t k = 0; k < len; ++k) {
    const double* given = edge.states + k * nx_;
    bool keep = true;
    if (k == 0) {
      keep = std::memcmp(given, start, nx * sizeof(double)) != 0;
    } else if (vouched && k < edge.integrated_until) {
      keep = false;
    } else if (integrator_) {
      integrator_->step(given - nx_, edge.controls + (k - 1) * nu_, edge.durations[k - 1], predicted_.data());
      keep = std::memcmp(given, predicted_.data(), nx * sizeof(double)) != 0;
    }
    if (!keep) continue;
    pool.kept_states.insert(pool.kept_states.end(), given, given + nx);
    pool.kept_idx.push_back(static_cast<std::int32_t>(k));
    ++kept;
  }
  pool.kept_cnt[i] = kept;
}

void Tree::store_edge(std::int64_t i, const EdgeView& edge) {
  if (edge.len > std::numeric_limits<std::int32_t>::max()) throw std::invalid_argument("edge too long");
  // Compact (in place) once the abandoned steps reach half the live ones, or
  // an eighth of them when the pool would otherwise grow: growing a buffer
  // touches the old and the new one, the peak of the resident memory.
  const std::int64_t abandoned = pool_used_ - live_rows_;
  const bool grows = pool_.controls.size() + static_cast<std::size_t>((edge.len - 1) * nu_) > pool_.controls.capacity();
  if (abandoned > 1024 && (2 * abandoned > live_rows_ || (grows && 8 * abandoned > live_rows_))) compact_pool();
  const std::int64_t old_steps = pool_.len[i] > 0 ? pool_.len[i] - 1 : 0, old_kept = pool_.kept_cnt[i];
  append_edge(pool_, i, state_.data() + parent_.data()[i] * nx_, edge);
  pool_used_ += edge.len - 1;
  live_rows_ += edge.len - 1 - old_steps;
  live_kept_ += pool_.kept_cnt[i] - old_kept;
}

// In place (no second pool at the peak): the live edges in the order they
// were appended move down over the abandoned rows.
void Tree::compact_pool() {
  std::vector<std::int64_t> order;
  order.reserve(static_cast<std::size_t>(n_));
  for (std::int64_t v = 0; v < n_; ++v)
    if (pool_.len[v] > 0) order.push_back(v);
  std::sort(order.begin(), order.end(), [&](std::int64_t a, std::int64_t b) { return pool_.ctrl_off[a] < pool_.ctrl_off[b]; });
  std::size_t steps = 0, durs = 0, kept = 0;
  const auto nx = static_cast<std::size_t>(nx_), nu = static_cast<std::size_t>(nu_);
  for (const std::int64_t v : order) {
    const auto so = static_cast<std::size_t>(pool_.ctrl_off[v]), ko = static_cast<std::size_t>(pool_.kept_off[v]);
    const auto dof = static_cast<std::size_t>(pool_.dur_off[v]);
    const auto len = static_cast<std::size_t>(pool_.len[v]) - 1, cnt = static_cast<std::size_t>(pool_.kept_cnt[v]);
    const auto nd = static_cast<std::size_t>(pool_.stored_durations(v));
    // Destinations never pass their sources (offsets ascend), so a forward copy is safe.
    std::copy(pool_.controls.begin() + so * nu, pool_.controls.begin() + (so + len) * nu, pool_.controls.begin() + steps * nu);
    std::copy(pool_.durations.begin() + dof, pool_.durations.begin() + dof + nd, pool_.durations.begin() + durs);
    std::copy(pool_.kept_states.begin() + ko * nx, pool_.kept_states.begin() + (ko + cnt) * nx,
              pool_.kept_states.begin() + kept * nx);
    std::copy(pool_.kept_idx.begin() + ko, pool_.kept_idx.begin() + ko + cnt, pool_.kept_idx.begin() + kept);
    pool_.ctrl_off[v] = static_cast<std::int64_t>(steps);
    pool_.dur_off[v] = static_cast<std::int64_t>(durs);
    pool_.kept_off[v] = static_cast<std::int64_t>(kept);
    steps += len;
    durs += nd;
    kept += cnt;
  }
  pool_.controls.resize(steps * nu);
  pool_.durations.resize(durs);
  pool_.kept_states.resize(kept * nx);
  pool_.kept_idx.resize(kept);
  pool_used_ = live_rows_;
}

std::int64_t Tree::pool_bytes() const {
  const std::size_t per_vertex = 4 * sizeof(std::int64_t) + 2 * sizeof(std::int32_t);
  const std::size_t b = pool_.len.size() * per_vertex +
                        (pool_.controls.size() + pool_.durations.size() + pool_.kept_states.size()) * sizeof(double) +
                        pool_.kept_idx.size() * sizeof(std::int32_t);
  return static_cast<std::int64_t>(b);
}

void Tree::materialize(std::int64_t i, double* states) const {
  const std::int64_t len = pool_.len[i];
  const double* controls = pool_.controls.data() + pool_.ctrl_off[i] * nu_;
  const std::int32_t* idx = pool_.kept_idx.data() + pool_.kept_off[i];
  const double* kept = pool_.kept_states.data() + pool_.kept_off[i] * nx_;
  const std::int32_t cnt = pool_.kept_cnt[i];
  std::int32_t next = 0;
  for (std::int64_t k = 0; k < len; ++k) {
    double* out = states + k * nx_;
    if (next < cnt && idx[next] == k) {
      std::copy(kept + next * nx_, kept + (next + 1) * nx_, out);
      ++next;
    } else if (k == 0) {
      const double* start = state_.data() + parent_.data()[i] * nx_;
      std::copy(start, start + nx_, out);
    } else {
      integrator_->step(out - nx_, controls + (k - 1) * nu_, pool_.duration(i, k - 1), out);
    }
  }
}

void Tree::append_durations(std::int64_t i, std::vector<double>& out) const {
  const std::int64_t steps = pool_.len[i] - 1, lead = pool_.dur_lead[i];
  const double* d = pool_.durations.data() + pool_.dur_off[i];
  out.insert(out.end(), static_cast<std::size_t>(lead), d[0]);
  out.insert(out.end(), d + 1, d + 1 + (steps - lead));
}

void Tree::set_integrator(std::shared_ptr<const EdgeIntegrator> integrator) {
  if (integrator_ && integrator && std::strcmp(integrator_->key(), integrator->key()) == 0) return;
  if (live_rows_ == 0) {
    integrator_ = std::move(integrator);
    return;
  }
  // Re-store every edge: materialized with the old function, kept where the new one differs.
  EdgePool fresh;
  for (std::int64_t v = 0; v < n_; ++v) fresh.add_vertex();
  std::vector<DensePath> edges(static_cast<std::size_t>(n_));
  for (std::int64_t v = 0; v < n_; ++v) edges[v] = edge(v);
  integrator_ = std::move(integrator);
  live_kept_ = 0;
  for (std::int64_t v = 0; v < n_; ++v) {
    const DensePath& e = edges[v];
    if (e.len == 0) continue;
    append_edge(fresh, v, state_.data() + parent_.data()[v] * nx_,
                EdgeView{e.states.data(), e.controls.data(), e.durations.data(), e.len});
    live_kept_ += fresh.kept_cnt[v];
  }
  pool_ = std::move(fresh);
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
  // Every descendant's cost-to-come changes by the same amount; its arrival
  // time is summed again from its parent's (popped before its children).
  double* c = cost_.data();
  double* t = time_.data();
  const double delta = cost - c[j];
  stack_.clear();
  stack_.push_back(j);
  while (!stack_.empty()) {
    const std::int64_t v = stack_.back();
    stack_.pop_back();
    t[v] = retimed(v);
    c[v] = cost_is_time_ ? t[v] : c[v] + delta;
    for (std::int64_t k = first_child_[v]; k >= 0; k = next_sibling_[k]) stack_.push_back(k);
  }
}

double Tree::retimed(std::int64_t v) const {
  double t = time_.data()[parent_.data()[v]];
  const std::int64_t steps = pool_.len[v] - 1;
  for (std::int64_t k = 0; k < steps; ++k) t += pool_.duration(v, k);
  return t;
}

void Tree::set_cost_is_time(bool on) {
  const bool was = cost_is_time_;
  cost_is_time_ = on;
  if (on) {
    for (std::int64_t v = 0; v < n_; ++v) cost_.data()[v] = time_.data()[v];
    return;
  }
  if (!was || n_ == 0) return;
  // Back to lengths: each cost is its parent's plus its edge's arc (parents first).
  double* c = cost_.data();
  c[0] = 0.0;
  stack_.clear();
  stack_.push_back(0);
  while (!stack_.empty()) {
    const std::int64_t v = stack_.back();
    stack_.pop_back();
    for (std::int64_t k = first_child_[v]; k >= 0; k = next_sibling_[k]) {
      c[k] = c[v] + arc_.data()[k];
      stack_.push_back(k);
    }
  }
}

bool Tree::subtree(std::int64_t i, std::int64_t cap, std::vector<std::int64_t>& out) const {
  check_vertex(i, "vertex");
  out.clear();
  out.push_back(i);
  // Breadth first over out itself: every parent precedes its children.
  for (std::size_t head = 0; head < out.size(); ++head) {
    for (std::int64_t k = first_child_[out[head]]; k >= 0; k = next_sibling_[k]) {
      if (static_cast<std::int64_t>(out.size()) >= cap) return false;
      out.push_back(k);
    }
  }
  return true;
}

void Tree::edge_durations(std::int64_t i, std::vector<double>& out) const {
  check_vertex(i, "vertex");
  if (pool_.len[i] > 0) append_durations(i, out);
}

std::vector<std::int64_t> Tree::chain(std::int64_t i) const {
  check_vertex(i, "vertex");
  std::vector<std::int64_t> out;
  for (std::int64_t v = i; v >= 0; v = parent_.data()[v]) out.push_back(v);
  std::reverse(out.begin(), out.end());
  return out;
}

DensePath Tree::edge(std::int64_t i) const {
  check_vertex(i, "vertex");
  DensePath e;
  e.len = pool_.len[i];
  if (e.len == 0) return e;
  const auto len = static_cast<std::size_t>(e.len);
  e.states.resize(len * nx_);
  materialize(i, e.states.data());
  const double* c = pool_.controls.data() + pool_.ctrl_off[i] * nu_;
  e.controls.assign(c, c + (len - 1) * nu_);
  e.durations.reserve(len - 1);
  append_durations(i, e.durations);
  return e;
}

DensePath Tree::dense_path(std::int64_t i) const {
  const std::vector<std::int64_t> ids = chain(i);
  DensePath out;
  std::int64_t len = 1;
  for (std::size_t k = 1; k < ids.size(); ++k) len += pool_.len[ids[k]] - 1;
  out.len = len;
  out.states.resize(static_cast<std::size_t>(len) * nx_);
  out.controls.reserve(static_cast<std::size_t>(len - 1) * nu_);
  out.durations.reserve(static_cast<std::size_t>(len - 1));
  const double* root = state_.data() + ids[0] * nx_;
  std::copy(root, root + nx_, out.states.begin());
  std::vector<double> edge_states;
  std::size_t row = 1;
  for (std::size_t k = 1; k < ids.size(); ++k) {
    const std::int64_t v = ids[k];
    const auto el = static_cast<std::size_t>(pool_.len[v]);
    edge_states.resize(el * nx_);
    materialize(v, edge_states.data());
    std::copy(edge_states.begin() + nx_, edge_states.end(), out.states.begin() + row * nx_);
    row += el - 1;
    const double* c = pool_.controls.data() + pool_.ctrl_off[v] * nu_;
    out.controls.insert(out.controls.end(), c, c + (el - 1) * nu_);
    append_durations(v, out.durations);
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
