// RRT*-Smart style path shortcutting with exact steering, inside the core
// (parameter path_shortcut; not in the paper). Its specification is the Python
// reference, cbf_ompl/planning/shortcut.py (PathShortcutter), ported step for
// step: the same walk from the goal end, the same candidates (every earlier
// path vertex v_i, i < j - 1, not remembered as tried for this v_j), the same
// straight-line lower bound c(v_i) + |p_i - p_j| over the workspace
// components, the same "most promising first" order, the same shared bound
// (each reached row lowers it for the later rows), the same pair memory and
// the same choice (the cheapest reached row, the first on ties, if it beats
// c(v_j) - cost_eps). Fed the same tree and path, both apply the same
// shortcuts (tests/test_native_shortcut.py).
//
// The pair memory (issue 24 target 4): a pair (v_i, v_j) is attempted at most
// once over the tree's life; only an interrupted attempt (the clock) is
// retried. Why nothing is lost: while v_i is an ancestor of v_j, the tree
// path v_i -> v_j only gets cheaper (a rewire or shortcut between them lowers
// c(v_j) - c(v_i), one above v_i shifts both by the same amount), so the arc
// budget c(v_j) - cost_eps - c(v_i) of a later attempt is at most that of
// the first; the steered trajectory does not depend on the budget (it only
// ends a run, PRUNED, sooner), so an attempt that gave no shortcut once
// (failed, pruned, or reached at no less than its budget) gives none again.
// The exception is rounding: shifted costs can differ from the first
// attempt's by an ulp, far below cost_eps. A walk over a path that did not
// change since the last walk therefore attempts no pair, and a walk over a
// path whose first part changed attempts only the pairs with a new vertex.
//
// The budget (PlannerConfig::shortcut_share): walk(..., budget) stops before
// the first attempt once its attempts have done `budget` units of steering
// work (steering_work: steps times the barriers they check, the cost of a
// step; ShortcutWalk::complete is then false and the caller walks again
// later; the pairs not attempted are not remembered). The planner gives each
// walk the work its share of the tree's own steering earned, so the walks do
// at most that share of the core's steering work plus one row. Steps alone
// would not do: a shortcut row spans up to shortcut_max_steps and culls the
// scene over that reach, so on the 5,000-circle field one of its steps
// checked ~50 times the barriers of a growth step (a walk of 612,788 steps
// took 13.7 s of CPU, 862,034 growth steps about 1 s).
//
// The span (issue 24 target 4): a candidate farther from v_j than the
// shortcut steering can go, shortcut_span(), is not attempted: in
// shortcut_max_steps steps the reference point moves at most
// reach_speed * max_steps * dt, and a reached run ends within the tolerance
// of the target's error, whose point for the unicycle's look-ahead CLF is up
// to 2 * look-ahead from its position (SPAN_SLACK, 1 m, covers look-aheads up
// to 0.5 m). On the 5,000-circle field the walk's most promising rows by the
// straight-line bound were the far ancestors, each steered for the whole
// step budget over the hundreds of barriers its reach culls
// (BUDGET_EXHAUSTED); the reference gets the same span (max_span).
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
  long shortcuts = 0;    // vertices reparented
  long attempts = 0;     // exact-steering attempts
  long qp_solves = 0;    // QP solves of those attempts
  long steps = 0;        // steering steps of those attempts
  double work = 0.0;     // their steering_work
  double last_work = 0;  // steering_work of the last attempt
  bool complete = true;  // false: the budget ended the walk before its end
};

// A step's fixed work (CLF, integration, bookkeeping) in barrier checks: per
// step the steering evaluates, differentiates and gates every active barrier,
// so its cost is about (STEP_WORK + active barriers) barrier checks. 16 from
// the 5,000-circle field: ~1 us per growth step over a few barriers, ~22 us
// per shortcut step over a few hundred.
constexpr double STEP_WORK = 16.0;

// The growth work the walks' budget is credited with before the tree's first
// iteration (Planner's first credit is shortcut_share times this): about 1 s
// of steering on the development machine, so that with the default share 0.05
// (a head start of 1e6 units) the walks of a short path (the paper scene's:
// 0.36e6-0.89e6 units over its first 3,000 iterations) run whole and its early
// quality is kept, while a walk over a long path (the 5,000-circle field's
// first: 84e6 units) is cut.
constexpr double SHORTCUT_HEADSTART = 2e7;

// Beyond the shortcut steering's reach: see shortcut_span() and the note at the top.
constexpr double SPAN_SLACK = 1.0;

// How far from v_j a candidate may be [m]: what max_steps steps can cover, plus the tolerance and SPAN_SLACK.
template <class R>
double shortcut_span(const Steerer<R>& steer, const ExactOptions& o) {
  return steer.robot().reach_speed() * static_cast<double>(o.max_steps) * steer.settings().dt + o.tolerance +
         SPAN_SLACK;
}

// The steering work of the run `steer` just made into `tr`, as the shortcut
// budget counts it: its steps (at least one: a run pruned before its first
// step still culled the scene) times STEP_WORK plus the barriers its culling
// kept (the steerer's active set, which the run leaves in place).
template <class R>
double steering_work(const Trajectory& tr, Steerer<R>& steer) {
  const long steps = tr.num_states(R::NX) - 1;
  double active = 0.0;
  steer.scene().each([&](auto& slot) { active += static_cast<double>(slot.active.size()); });
  return static_cast<double>(steps < 1 ? 1 : steps) * (STEP_WORK + active);
}

template <class R>
class PathShortcutter {
 public:
  static constexpr int D = R::D, NX = R::NX;
  using State = typename R::State;

  // Walks the path root -> goal of `tree` once and reparents the vertices it
  // can shortcut. `poll` is the caller's stop condition: checked before every
  // path vertex and passed to every steering run (an interrupted run is not
  // remembered), so the walk ends soon after it fires, leaving a consistent
  // tree (every shortcut applied so far is a whole, gated edge). `budget`:
  // no attempt starts once the walk's attempts did that much steering_work
  // (infinity: no limit); the best row reached so far for the vertex under
  // way is still applied.
  template <class Poll>
  ShortcutWalk walk(Tree& tree, Steerer<R>& steer, const ExactOptions& o, std::int64_t goal, double cost_eps,
                    Poll&& poll, double budget = std::numeric_limits<double>::infinity()) {
    ShortcutWalk out;
    ++walks_;
    const std::vector<std::int64_t> chain = tree.chain(goal);
    const double span = shortcut_span(steer, o);
    signatures(chain);
    if (done_.size() < static_cast<std::size_t>(tree.size())) done_.resize(static_cast<std::size_t>(tree.size()), 0);
    long pos = static_cast<long>(chain.size()) - 1;
    while (pos >= 2 && out.complete && !poll()) {
      const std::int64_t j = chain[static_cast<std::size_t>(pos)];
      // Every pair of v_j with these ancestors was attempted (or bounded out) by an earlier walk.
      if (done_[static_cast<std::size_t>(j)] == sig_[static_cast<std::size_t>(pos)]) {
        --pos;
        continue;
      }
      const State qj = state(tree, j);
      const double bound = cost(tree, j) - cost_eps;
      rows_.clear();
      for (long k = 0; k + 1 < pos; ++k) {
        const std::int64_t i = chain[static_cast<std::size_t>(k)];
        if (tried_.count(key(i, j)) != 0) continue;
        const double d = distance(tree, i, qj);
        const double lower = cost(tree, i) + d;
        if (lower < bound && d <= span) rows_.push_back({lower, k});
      }
      // Most promising first: each reached row tightens the bound of the later ones.
      std::stable_sort(rows_.begin(), rows_.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
      double shared = bound;
      double best = std::numeric_limits<double>::infinity();
      long best_k = -1;
      bool whole = true;  // every row of v_j ran to its end
      for (const auto& [lower, k] : rows_) {
        if (out.work >= budget) {
          out.complete = whole = false;
          break;
        }
        const std::int64_t i = chain[static_cast<std::size_t>(k)];
        const double offset = cost(tree, i);
        steer.set_time(tree.time(i));  // the edge starts at v_i's arrival time
        steer.exact_into(scratch_, state(tree, i), qj, o, shared - offset, poll);
        ++out.attempts;
        out.qp_solves += scratch_.qp_solves;
        out.steps += scratch_.num_states(NX) > 0 ? scratch_.num_states(NX) - 1 : 0;
        out.last_work = steering_work(scratch_, steer);
        out.work += out.last_work;
        if (scratch_.status == INTERRUPTED) {
          whole = false;
          continue;
        }
        tried_.insert(key(i, j));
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
        if (whole) done_[static_cast<std::size_t>(j)] = sig_[static_cast<std::size_t>(pos)];
        --pos;
      }
    }
    attempts_ += out.attempts;
    found_ += out.shortcuts;
    steps_ += out.steps;
    work_ += out.work;
    return out;
  }

  // Whether reparenting j to i along edge e may re-time j's subtree (empty: always).
  using RetimeCheck = std::function<bool(const Tree&, std::int64_t j, std::int64_t i, const Trajectory& e)>;
  void set_retime_check(RetimeCheck check) { retime_ = std::move(check); }

  // Forget the pairs, marks and counters (the tree they refer to is gone).
  void clear() {
    tried_.clear();
    done_.clear();
    attempts_ = found_ = steps_ = walks_ = 0;
    work_ = 0.0;
  }
  long attempts() const { return attempts_; }
  long found() const { return found_; }
  long steps() const { return steps_; }
  long walks() const { return walks_; }
  double work() const { return work_; }
  std::size_t tried_pairs() const { return tried_.size(); }

 private:
  // Pairs attempted to their end, (i << 32) | j (vertex ids are dense and below 2^32).
  std::unordered_set<std::uint64_t> tried_;
  // done_[j]: the signature of v_j's root path when a walk last attempted every pair of v_j on it (0: none).
  std::vector<std::uint64_t> done_;
  std::vector<std::uint64_t> sig_;  // the current chain's prefix signatures
  std::vector<std::pair<double, long>> rows_;
  Trajectory scratch_, best_edge_;
  long attempts_ = 0, found_ = 0, steps_ = 0, walks_ = 0;
  double work_ = 0.0;
  RetimeCheck retime_;

  static std::uint64_t key(std::int64_t i, std::int64_t j) {
    return (static_cast<std::uint64_t>(i) << 32) | static_cast<std::uint64_t>(j);
  }
  // sig_[k] identifies chain[0..k] (splitmix64 of the previous signature and the vertex; never 0 in
  // practice, which marks "none"). Equal signatures mean the same root path, so the same costs and
  // candidates: a collision (probability ~2^-64 per comparison) could only skip a shortcut.
  void signatures(const std::vector<std::int64_t>& chain) {
    sig_.resize(chain.size());
    std::uint64_t h = 0x9e3779b97f4a7c15ULL;
    for (std::size_t k = 0; k < chain.size(); ++k) {
      std::uint64_t z = h ^ (static_cast<std::uint64_t>(chain[k]) + 0x9e3779b97f4a7c15ULL + (h << 6) + (h >> 2));
      z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
      z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
      h = z ^ (z >> 31);
      sig_[k] = h | 1ULL;
    }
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
