// The rewire rule in time (issue 25): re-verification of a re-timed subtree.
//
// Every vertex carries its arrival time (tree.hpp, the time rule of
// design-25.md). Reparenting a vertex j (a rewire, a shortcut) changes j's
// arrival time and with it the time of every state of every edge below j:
// the states stay (the robot's own motion does not depend on the clock) but
// they now happen at other times. In a scene whose obstacles move, an edge
// that was free at its old times may not be at the new ones. The rule:
//
//   A reparenting of j is accepted only when every edge of j's re-timed
//   subtree (j's descendants' edges, at the times they get from j's new
//   arrival time) passes the exact gate again; j's own new edge was gated at
//   its times by the steering that made it (Steerer::set_time). A subtree of
//   more than `cap` vertices (PlannerConfig::retime_max_subtree) is refused
//   unchecked, which bounds the work of one rewire. A re-timing that leaves
//   j's time unchanged bit for bit needs no check. Static scenes
//   (TimedEdgeGate::moving() false) check nothing: their trees are the ones
//   grown without times, bit for bit.
//
// The gate is asked through TimedEdgeGate, defined here. SteererEdgeGate<R>
// serves it from a Steerer<R> once the steering has the time-aware gate
// (branch mv-core's API, detected at compile time):
//     void set_time(double t);                       the start time of the next call
//     bool gate_at(const State& q, const Input& w, double dt, State& q1);
//                                                    the exact gate of holding w for dt
//                                                    from q at that time (every barrier)
//     scene().has_motion(), scene().segment_free_at(p0, t0, p1, t1)
// Each stored step k (state k at advance_time(t0, durations, k)) is gated
// again with gate_at; where the stored next state is not the integrated one
// bit for bit (the snapped end of a terminal connection), the stored straight
// segment is also checked exactly at its times (segment_free_at), so both the
// robot's motion (the tube around the integrated chord) and the stored
// segment are covered. Without that API the core's scene has no motion, and
// the gate reports a static scene (TIMED_GATE in Python is false).
#pragma once
#include <algorithm>
#include <cstdint>
#include <cstring>
#include <type_traits>
#include <utility>
#include <vector>

#include "steer/steering.hpp"
#include "tree.hpp"

namespace cbf {

// What re-verification asks of the scene.
class TimedEdgeGate {
 public:
  virtual ~TimedEdgeGate() = default;
  // Whether any obstacle moves. False: safety does not depend on times and nothing is re-verified.
  virtual bool moving() const = 0;
  // Whether the stored edge (len states, len - 1 controls and durations), its
  // first state at time t0 and state k at advance_time(t0, durations, k),
  // passes the exact gate against the obstacles at those times.
  virtual bool edge_free(const EdgeView& edge, double t0) = 0;
  // Whether the planner must also ask edge_free of every freshly steered edge
  // (at its start time) before it uses it. A Steerer's own gate: no (its
  // steering gated every step at its time); a gate that is not the
  // steering's (the _testing window gate) says yes.
  virtual bool gates_new_edges() const { return false; }
};

// Whether a Steerer has the time-aware gate of one step (see the header comment).
template <class S, class = void>
struct has_timed_gate : std::false_type {};
template <class S>
struct has_timed_gate<
    S, std::void_t<decltype(std::declval<S&>().gate_at(std::declval<const typename S::State&>(),
                                                       std::declval<const typename S::Input&>(), 0.0,
                                                       std::declval<typename S::State&>())),
                   decltype(std::declval<S&>().scene().has_motion()),
                   decltype(std::declval<S&>().scene().segment_free_at(
                       std::declval<const Vec<S::D>&>(), 0.0, std::declval<const Vec<S::D>&>(), 0.0))>>
    : std::true_type {};

// The TimedEdgeGate of a Steerer<R> (not owned: the planner's exact steerer).
template <class R>
class SteererEdgeGate final : public TimedEdgeGate {
 public:
  using S = Steerer<R>;
  explicit SteererEdgeGate(S& steer) : steer_(steer) {}
  bool moving() const override {
    if constexpr (has_timed_gate<S>::value) return steer_.scene().has_motion();
    else return false;  // this core's scene has no motion: nothing to re-verify
  }
  bool edge_free(const EdgeView& e, double t0) override {
    if constexpr (has_timed_gate<S>::value) return gate_edge(e, t0);
    else return true;  // static: an edge gated once is free at any time
  }

 private:
  S& steer_;

  template <class T = S>
  bool gate_edge(const EdgeView& e, double t0) {
    constexpr int NX = R::NX, NU = R::NU;
    typename T::State q{}, q1{};
    typename T::Input w{};
    double t = t0;
    for (std::int64_t k = 0; k + 1 < e.len; ++k) {
      const double* s0 = e.states + k * NX;
      const double* s1 = s0 + NX;
      std::copy(s0, s0 + NX, q.begin());
      std::copy(e.controls + k * NU, e.controls + (k + 1) * NU, w.begin());
      const double d = e.durations[k];
      steer_.set_time(t);
      if (!steer_.gate_at(q, w, d, q1)) return false;
      // A stored state that is not the integrated one: its straight segment, exactly, at its times.
      if (std::memcmp(q1.data(), s1, NX * sizeof(double)) != 0) {
        typename T::State q_end{};
        std::copy(s1, s1 + NX, q_end.begin());
        if (!steer_.scene().segment_free_at(R::position(q), t, R::position(q_end), t + d)) return false;
      }
      t += d;
    }
    return true;
  }
};

// What re-verification did (the planner's statistics).
struct RetimeStats {
  long checks = 0;        // re-timed subtrees checked (a rewire or shortcut in a moving scene)
  long edges = 0;         // stored edges re-verified
  long refusals = 0;      // reparentings refused: an edge of the re-timed subtree failed the gate
  long cap_refusals = 0;  // reparentings refused: the subtree had more than the cap's vertices
};

// The rule of the header comment, with reused buffers.
class Retimer {
 public:
  // Whether j may get the arrival time t_j (its new edge already gated):
  // every edge below j re-verified at its new times, the subtree at most
  // `cap` vertices. Counts into stats. Touches nothing in the tree.
  bool accept(const Tree& tree, TimedEdgeGate& gate, std::int64_t j, double t_j, long cap, RetimeStats& stats) {
    if (!gate.moving()) return true;
    if (t_j == tree.time(j)) return true;  // the same doubles: every time below j stays
    ++stats.checks;
    if (!tree.subtree(j, cap, ids_)) {
      ++stats.cap_refusals;
      return false;
    }
    if (t_new_.size() < static_cast<std::size_t>(tree.size())) t_new_.resize(static_cast<std::size_t>(tree.size()));
    t_new_[static_cast<std::size_t>(j)] = t_j;
    const std::int64_t* parent = tree.parents().data();
    // ids_ lists parents before children, so each start time is known when needed.
    for (std::size_t k = 1; k < ids_.size(); ++k) {
      const std::int64_t v = ids_[k];
      const double t0 = t_new_[static_cast<std::size_t>(parent[v])];
      const DensePath e = tree.edge(v);
      ++stats.edges;
      if (!gate.edge_free(EdgeView{e.states.data(), e.controls.data(), e.durations.data(), e.len}, t0)) {
        ++stats.refusals;
        return false;
      }
      t_new_[static_cast<std::size_t>(v)] = advance_time(t0, e.durations.data(), e.len - 1);
    }
    return true;
  }

 private:
  std::vector<std::int64_t> ids_;
  std::vector<double> t_new_;
};

}  // namespace cbf
