// The planner's search tree: vertex storage, edge pool, neighbour queries.
//
// Structure of arrays, indexed by vertex id 0..n-1 (ids are dense and never
// reused; the root is vertex 0 of a fresh tree):
//   state    (n, nx)  vertex state; its first `ref_dim` components are the
//                     reference point the neighbour index works on
//   parent   (n,)     parent id, -1 for the root
//   cost     (n,)     cost-to-come [m] (reference-point arc length), or the
//                     arrival time [s] when cost_is_time (set_cost_is_time)
//   time     (n,)     arrival time [s]: the root's 0, a child's its parent's
//                     time plus its edge's durations summed one by one,
//                     ((t_parent + d_0) + d_1) + ..., so along a path root ->
//                     i it is the sequential sum of the path's durations
//                     (numpy: np.concatenate([[0], np.cumsum(durations)]))
//                     bit for bit (design-25.md's time rule)
//   arc      (n,)     arc length of the edge from the parent (0 for the root)
//   goal     (n,)     goal leaf flag (set once, at insertion)
//   children          intrusive doubly linked sibling lists
//                     (first_child, next_sibling, prev_sibling)
// Each vertex's edge from its parent (the dense trajectory: L states, L-1
// controls and durations, first state = parent's state, last = the vertex's)
// is stored compactly: its controls and durations, and only the states that
// re-integration does not reproduce bit for bit. The planner registers its
// robot's integrator (set_integrator); a state is then re-integrated as
// integrate(previous state, control, duration), the first state is the
// parent's, and every other state (the snapped end of an exact terminal
// connection, any state of an edge given without an integrator) is kept as
// it was given. store_edge decides per state by comparing the prediction
// with the given state (memcmp), so edge(i) returns exactly the states
// given to add_vertex / reparent, whatever the integrator. Durations are
// stored as the edge's first one, shared by its leading run of equal ones
// (the steering's dt), then each other one (a terminal connection's). Memory
// grows with the steps' controls (nu doubles a step), not with the dense
// states. The quantities live in one pooled buffer each, addressed by
// offsets. Rewiring appends the new edge and abandons the old rows; the pool
// is compacted in place when the abandoned steps reach half the live ones
// (an eighth when a buffer would otherwise grow).
//
// Goal leaves are never extended, so they are not in the neighbour index:
// nearest() and near() only see the other vertices.
//
// The arrays the Python views share are reference-counted buffers: a view
// keeps its buffer alive, so growing the tree never leaves a dangling view
// (a view taken before a reallocation shows the values of that moment).
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "tree_index.hpp"

namespace cbf {

// A growable array whose storage can be shared with numpy views.
template <class T>
class SharedBuffer {
 public:
  T* data() { return data_.get(); }
  const T* data() const { return data_.get(); }
  const std::shared_ptr<T[]>& storage() const { return data_; }
  std::size_t capacity() const { return cap_; }
  // Makes room for `needed` elements, keeping the first `used` ones.
  void reserve(std::size_t needed, std::size_t used) {
    if (needed <= cap_) return;
    std::size_t cap = cap_ ? cap_ : 256;
    while (cap < needed) cap *= 2;
    std::shared_ptr<T[]> grown(new T[cap]);
    for (std::size_t i = 0; i < used; ++i) grown[i] = data_[i];
    data_ = std::move(grown);
    cap_ = cap;
  }
  void reset() {
    data_.reset();
    cap_ = 0;
  }

 private:
  std::shared_ptr<T[]> data_;
  std::size_t cap_ = 0;
};

// One step of the robot's motion, q1 = integrate(q, w, dt), the very function
// the steering recorded its states with (Planner<R> registers RobotIntegrator<R>).
class EdgeIntegrator {
 public:
  virtual ~EdgeIntegrator() = default;
  virtual void step(const double* q, const double* w, double dt, double* q1) const = 0;
  // Identifies the function: integrators with the same key integrate alike.
  virtual const char* key() const = 0;
};

// A dense trajectory handed to or returned by the tree (row-major).
struct EdgeView {
  const double* states = nullptr;     // (len, nx)
  const double* controls = nullptr;   // (len - 1, nu)
  const double* durations = nullptr;  // (len - 1,)
  std::int64_t len = 0;               // number of states; 0 for "no edge"
  // Optional, from a steerer that integrated the states itself: states 1 ..
  // integrated_until - 1 are, bit for bit, the integrator with key
  // integrator_key stepped from the state before with the control and
  // duration before; store_edge then takes them as reproduced without
  // stepping again (same key, same function). nullptr: every state is compared.
  const char* integrator_key = nullptr;
  std::int64_t integrated_until = 0;
};

// The time rule: t0 + durations[0] + durations[1] + ... summed in this order
// (sequential double additions, as np.cumsum), the time of an edge's last
// state when its first is at t0.
inline double advance_time(double t0, const double* durations, std::int64_t steps) {
  double t = t0;
  for (std::int64_t k = 0; k < steps; ++k) t += durations[k];
  return t;
}

struct DensePath {
  std::vector<double> states;     // (L, nx)
  std::vector<double> controls;   // (L - 1, nu)
  std::vector<double> durations;  // (L - 1,)
  std::int64_t len = 0;
};

class Tree {
 public:
  Tree(int state_dim, int control_dim, int ref_dim);

  int state_dim() const { return nx_; }
  int control_dim() const { return nu_; }
  int ref_dim() const { return index_.dim(); }
  std::int64_t size() const { return n_; }
  void clear();

  // Appends a vertex; returns its id. `parent` is -1 only for the root (the
  // first vertex); `edge.len` is 0 for the root and >= 2 otherwise.
  std::int64_t add_vertex(const double* q, std::int64_t parent, double cost, double arc, bool goal, EdgeView edge);

  // Gives vertex j a new parent, edge, edge arc length and cost; every
  // descendant's cost shifts by the same change (cost[v] += cost - cost[j]),
  // and every descendant's arrival time is summed again from its new parent's
  // (the time rule, not a shift; with cost_is_time the costs are those times).
  // The edge must end at j's state (exact steering does). Refuses a parent
  // that is j or one of its descendants.
  void reparent(std::int64_t j, std::int64_t new_parent, double cost, double arc, EdgeView edge);

  // Arrival-time costs: from now on every vertex's cost is its arrival time
  // (add_vertex's and reparent's `cost` arguments are then ignored); the
  // costs stored so far are set to the times. False (the default): costs
  // are whatever add_vertex / reparent are given; switching from true to
  // false sets every cost to its parent's plus its edge's arc (the length).
  void set_cost_is_time(bool on);
  bool cost_is_time() const { return cost_is_time_; }
  // Vertex i's arrival time [s] and the time its edge's first state has (its parent's; 0 for the root).
  double time(std::int64_t i) const { return time_.data()[i]; }
  // The vertices of i's subtree (i first, then parents before their children)
  // into `out`; false (out partial) once it would hold more than `cap`.
  bool subtree(std::int64_t i, std::int64_t cap, std::vector<std::int64_t>& out) const;
  // The durations of vertex i's edge, in order, appended to out (none for the root).
  void edge_durations(std::int64_t i, std::vector<double>& out) const;

  // (id, squared distance) of the nearest non-goal vertex to reference point p.
  std::pair<std::int64_t, double> nearest(const double* p) const { return index_.nearest(p); }
  // Non-goal vertices with squared distance <= r2 to p, ascending ids.
  void near(const double* p, double r2, std::vector<std::int64_t>& ids, std::vector<double>& d2) const {
    index_.within(p, r2, ids, d2);
  }

  // Root-first vertex ids from the root to i.
  std::vector<std::int64_t> chain(std::int64_t i) const;
  // The dense trajectory root -> i (the root's state, then every edge
  // without its first state), re-integrated.
  DensePath dense_path(std::int64_t i) const;
  // Vertex i's edge from its parent, re-integrated; len 0 for the root.
  DensePath edge(std::int64_t i) const;

  // The step function of the edges stored from now on (shared with the
  // planner that registers it; null: every state is kept). Registering one
  // with another key first re-stores every edge (exactly) with the new one.
  void set_integrator(std::shared_ptr<const EdgeIntegrator> integrator);
  const EdgeIntegrator* integrator() const { return integrator_.get(); }

  // Solution vertices (goal leaves, and vertices marked by mark_solution),
  // ascending ids; the cheapest one (lowest id on ties), -1 if none.
  const std::vector<std::int64_t>& goals() const { return goals_; }
  std::int64_t best_goal() const;
  // Makes an ordinary vertex a solution too (it stays in the neighbour
  // index and is still extended); a no-op if it already is one.
  void mark_solution(std::int64_t i);
  // Edge-pool use (steps, all and live; kept states, live) and children, for tests and statistics.
  std::int64_t pool_rows() const { return pool_used_; }
  std::int64_t live_pool_rows() const { return live_rows_; }
  std::int64_t kept_state_rows() const { return live_kept_; }
  // Bytes the edge pool's elements take (abandoned rows included, spare capacity not).
  std::int64_t pool_bytes() const;
  std::vector<std::int64_t> children(std::int64_t i) const;

  const SharedBuffer<double>& states() const { return state_; }
  const SharedBuffer<std::int64_t>& parents() const { return parent_; }
  const SharedBuffer<double>& costs() const { return cost_; }
  const SharedBuffer<double>& arcs() const { return arc_; }
  const SharedBuffer<double>& times() const { return time_; }
  const SharedBuffer<bool>& goal_flags() const { return goal_; }

 private:
  static constexpr std::size_t kInitialCapacity = 256;
  void reserve_initial();
  void check_vertex(std::int64_t i, const char* what) const;
  static void check_edge(const EdgeView& edge);
  // The pooled edges: edge v's controls are rows [ctrl_off[v], + len[v] - 1)
  // of controls; its durations start at dur_off[v] in durations as the first
  // duration, which the first dur_lead[v] steps have (the steering's dt), then
  // the others (a terminal connection's) one by one; its kept states are rows
  // [kept_off[v], + kept_cnt[v]) of kept_states, with their indices in the
  // edge in kept_idx (ascending).
  struct EdgePool {
    std::vector<std::int64_t> ctrl_off, dur_off, kept_off, len;
    std::vector<std::int32_t> dur_lead, kept_cnt;
    std::vector<double> controls, durations, kept_states;
    std::vector<std::int32_t> kept_idx;
    void clear();
    void add_vertex();
    double duration(std::int64_t v, std::int64_t step) const {
      const std::int64_t lead = dur_lead[v];
      return durations[dur_off[v] + (step < lead ? 0 : 1 + step - lead)];
    }
    std::int64_t stored_durations(std::int64_t v) const { return len[v] > 0 ? len[v] - dur_lead[v] : 0; }
  };
  void store_edge(std::int64_t i, const EdgeView& edge);
  void append_edge(EdgePool& pool, std::int64_t i, const double* start, const EdgeView& edge) const;
  void materialize(std::int64_t i, double* states) const;
  void append_durations(std::int64_t i, std::vector<double>& out) const;
  void link_child(std::int64_t parent, std::int64_t child);
  void unlink_child(std::int64_t child);
  void compact_pool();
  // Vertex v's time from its parent's and its stored edge's durations (the time rule).
  double retimed(std::int64_t v) const;

  int nx_, nu_;
  std::int64_t n_ = 0;
  SharedBuffer<double> state_, cost_, arc_, time_;
  bool cost_is_time_ = false;
  SharedBuffer<std::int64_t> parent_;
  SharedBuffer<bool> goal_;
  std::vector<std::int64_t> first_child_, next_sibling_, prev_sibling_;
  EdgePool pool_;
  std::shared_ptr<const EdgeIntegrator> integrator_;
  std::int64_t pool_used_ = 0, live_rows_ = 0, live_kept_ = 0;
  mutable std::vector<double> predicted_;  // scratch of append_edge
  std::vector<std::int64_t> goals_;
  std::vector<std::int64_t> stack_;  // scratch for the cost propagation
  KdForest index_;
};

}  // namespace cbf
