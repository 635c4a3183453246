// RRT*-Smart style path shortcutting with exact steering, inside the core
// (parameter path_shortcut; not in the paper). Its specification is the Python
// reference, cbf_ompl/planning/shortcut.py (PathShortcutter), ported step for
// step: the same walk from the goal end, the same candidates (every earlier
// path vertex v_i, i < j - 1, not remembered as failed for this v_j), the same
// straight-line lower bound c(v_i) + |p_i - p_j| over the workspace
// components, the same "most promising first" order, the same shared bound
// (each reached row lowers it for the later rows), the same failed-pair
// memory (intrinsic failures only; pruned and interrupted attempts are
// retried later) and the same choice (the cheapest reached row, the first on
// ties, if it beats c(v_j) - cost_eps). Fed the same tree and path, both
// apply the same shortcuts (tests/test_native_shortcut.py).
//
// The reference decides every shortcut of a walk on one snapshot of the costs
// and applies them afterwards; here each is applied as soon as it is found.
// Both give the same tree: reparenting v_j changes only the costs of v_j's
// descendants, and the walk then moves to v_j's new parent v_i, whose
// candidates are v_i's ancestors (costs and states untouched).
//
// Every edge comes from Steerer::exact_into, whose every step passed the
// safety gate and whose terminal connection ends exactly at v_j's state, so a
// reparented vertex keeps its state and its children's edges stay attached.
#pragma once
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <unordered_set>
#include <utility>
#include <vector>

#include "steer/steering.hpp"
#include "tree.hpp"

namespace cbf {

// What one walk did.
struct ShortcutWalk {
  long shortcuts = 0;   // vertices reparented
  long attempts = 0;    // exact-steering attempts
  long qp_solves = 0;   // QP solves of those attempts
};

template <class R>
class PathShortcutter {
 public:
  static constexpr int D = R::D, NX = R::NX;
  using State = typename R::State;

  // Walks the path root -> goal of `tree` once and reparents the vertices it
  // can shortcut. `poll` is the caller's stop condition: checked before every
  // path vertex and passed to every steering run (an interrupted run is not
  // remembered), so the walk ends soon after it fires, leaving a consistent
  // tree (every shortcut applied so far is a whole, gated edge).
  template <class Poll>
  ShortcutWalk walk(Tree& tree, Steerer<R>& steer, const ExactOptions& o, std::int64_t goal, double cost_eps,
                    Poll&& poll) {
    ShortcutWalk out;
    const std::vector<std::int64_t> chain = tree.chain(goal);
    long pos = static_cast<long>(chain.size()) - 1;
    while (pos >= 2 && !poll()) {
      const std::int64_t j = chain[static_cast<std::size_t>(pos)];
      const State qj = state(tree, j);
      const double bound = cost(tree, j) - cost_eps;
      rows_.clear();
      for (long k = 0; k + 1 < pos; ++k) {
        const std::int64_t i = chain[static_cast<std::size_t>(k)];
        if (failed_.count(key(i, j)) != 0) continue;
        const double lower = cost(tree, i) + distance(tree, i, qj);
        if (lower < bound) rows_.push_back({lower, k});
      }
      // Most promising first: each reached row tightens the bound of the later ones.
      std::stable_sort(rows_.begin(), rows_.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
      double shared = bound;
      double best = std::numeric_limits<double>::infinity();
      long best_k = -1;
      for (const auto& [lower, k] : rows_) {
        const std::int64_t i = chain[static_cast<std::size_t>(k)];
        const double offset = cost(tree, i);
        steer.set_time(tree.time(i));  // the edge starts at v_i's arrival time
        steer.exact_into(scratch_, state(tree, i), qj, o, shared - offset, poll);
        ++out.attempts;
        out.qp_solves += scratch_.qp_solves;
        if (intrinsic(scratch_.status)) failed_.insert(key(i, j));
        if (scratch_.status != REACHED) continue;
        const double total = offset + scratch_.arc;
        shared = std::fmin(shared, total);
        // A run with no step has no edge to give (only for a duplicate state).
        if (scratch_.num_states(NX) >= 2 && total < best) {
          best = total;
          best_k = k;
          std::swap(scratch_, best_edge_);
        }
      }
      // The rewire rule in time (plan/retime.hpp, via the planner's hook): the re-timed rest re-verified.
      if (best_k >= 0 && best < bound && (!retime_ || retime_(tree, j, chain[static_cast<std::size_t>(best_k)], best_edge_))) {
        const Trajectory& e = best_edge_;
        tree.reparent(j, chain[static_cast<std::size_t>(best_k)], best, e.arc,
                      {e.states.data(), e.inputs.data(), e.durations.data(), e.num_states(NX)});
        ++out.shortcuts;
        pos = best_k;
      } else {
        --pos;
      }
    }
    attempts_ += out.attempts;
    found_ += out.shortcuts;
    return out;
  }

  // Whether reparenting j to i along edge e may re-time j's subtree (empty: always).
  using RetimeCheck = std::function<bool(const Tree&, std::int64_t j, std::int64_t i, const Trajectory& e)>;
  void set_retime_check(RetimeCheck check) { retime_ = std::move(check); }

  // Forget the failed pairs and counters (the tree they refer to is gone).
  void clear() {
    failed_.clear();
    attempts_ = found_ = 0;
  }
  long attempts() const { return attempts_; }
  long found() const { return found_; }
  std::size_t failed_pairs() const { return failed_.size(); }

 private:
  struct PairHash {
    std::size_t operator()(const std::pair<std::int64_t, std::int64_t>& p) const {
      return std::hash<std::int64_t>()(p.first * 1000003 + p.second);
    }
  };
  std::unordered_set<std::pair<std::int64_t, std::int64_t>, PairHash> failed_;
  std::vector<std::pair<double, long>> rows_;
  Trajectory scratch_, best_edge_;
  long attempts_ = 0, found_ = 0;
  RetimeCheck retime_;

  static std::pair<std::int64_t, std::int64_t> key(std::int64_t i, std::int64_t j) { return {i, j}; }
  // Failures that depend on the two states only, not on a bound or a clock (shortcut._INTRINSIC_FAILURES).
  static bool intrinsic(int status) {
    return status == INFEASIBLE || status == UNSAFE_STEP || status == BUDGET_EXHAUSTED || status == STALLED ||
           status == CONNECTION_FAILED;
  }
  static State state(const Tree& tree, std::int64_t i) {
    State q{};
    const double* s = tree.states().data() + i * NX;
    for (int k = 0; k < NX; ++k) q[k] = s[k];
    return q;
  }
  static double cost(const Tree& tree, std::int64_t i) { return tree.costs().data()[i]; }
  // Straight distance between the reference points (the leading D state components).
  static double distance(const Tree& tree, std::int64_t i, const State& qj) {
    const double* s = tree.states().data() + i * NX;
    double d2 = 0.0;
    for (int k = 0; k < D; ++k) {
      const double d = s[k] - qj[k];
      d2 += d * d;
    }
    return std::sqrt(d2);
  }
};

}  // namespace cbf
