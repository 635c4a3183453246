// The CBF-RRT* iteration inside the core (Algorithm 1 of the paper), templated
// over the robot model. Its specification is the Python reference loop,
// cbf_ompl/planning/growth.py, ported step for step: the same sampling rules, the same
// straight-line pruning bound, the same "most promising first" order of the
// choose-parent rows, the same COST_EPS, the same order of the steps. Fed the
// same samples, both grow the same tree (tests/test_native_planner.py).
//
// The planner works on a Tree it does not own (the Python SearchTree's) and on
// its own copies of the two Steerers (exploratory steering with the robot,
// exact steering with the exact-steering robot, e.g. the paper's CLF). It runs
// in slices: run(max_iterations, seconds) returns after whole iterations, so a
// slice boundary never changes the tree (the same seed and iteration count
// give the same tree whatever the deadlines), and the shell can honour OMPL's
// termination condition, record progress and hand solutions on between slices.
#pragma once
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>
#include <typeinfo>
#include <utility>
#include <vector>

#include "plan/informed.hpp"
#include "plan/cross_entropy.hpp"
#include "plan/retime.hpp"
#include "plan/rng.hpp"
#include "plan/row_stats.hpp"
#include "plan/stall.hpp"
#include "plan/shortcut.hpp"
#include "steer/steering.hpp"
#include "tree.hpp"

namespace cbf {

constexpr double PI = kPi;  // math.pi (linalg.hpp)

// Costs closer than this are equal (growth.COST_EPS).
constexpr double COST_EPS = 1e-12;

// RRT*'s shrinking radius r = min(lambda (log n / n)^(1/(d+1)), eta), n >= 2 (tree.near_radius).
inline double near_radius(std::int64_t n, int dimension, double rewire_factor, double max_radius) {
  const double m = static_cast<double>(n < 2 ? 2 : n);
  return std::fmin(rewire_factor * std::pow(std::log(m) / m, 1.0 / (dimension + 1)), max_radius);
}

// What a vertex's cost measures (PlannerConfig::cost).
enum CostKind : int {
  COST_LENGTH = 0,        // the reference point's arc length [m] (the paper's)
  COST_ARRIVAL_TIME = 1,  // the arrival time [s] (tree.hpp's time rule)
};

// Everything an iteration needs besides the tree and the steerers (CBFRRTstar's parameters).
struct PlannerConfig {
  double range = 1.5;                 // eta [m]
  double rewire_factor = 6.0;         // lambda
  double goal_bias = 0.05;            // probability of a goal-disc sample
  double goal_extension_range = 4.0;  // extToGoal only from vertices this close to the goal [m]
  bool rewire = true;                 // false: CBF-RRT
  bool ext_to_goal = true;
  bool goal_any_vertex = false;
  bool queued_samples = false;        // non-goal samples come from push_samples (the adaptive sampler)
  long explore_max_steps = 1000;
  ExactOptions exact;
  std::vector<double> sample_low, sample_high;  // the uniform sample box, one entry per state component
  std::vector<double> goal;                     // goal centre (workspace)
  double goal_radius = 0.0;
  // An extension whose reference point moves less than this [m] adds no vertex
  // (0: every steered state is added, the paper's rule). See plan/stall.hpp.
  double min_extension = 0.0;
  bool compact_edges = true;  // the tree keeps controls and durations and re-integrates the states (RobotIntegrator)
  bool path_shortcut = false;     // shortcut the best path after it improved (plan/shortcut.hpp)
  long shortcut_max_steps = 400;  // the shortcut steering's step budget (exact's other options)
  double informed_fraction = 0.0;  // share of non-goal samples from the informed set once a solution exists
  bool goal_edge_cut = false;      // a goal extension ends at its first state inside the goal
  // Exploratory steerings end after this many held steps in a row (0: never; steer/steering.hpp ExploreHold).
  long explore_hold_steps = 0;
  // The fall of the target error [m] below which a filtered step counts as held (ExploreHold::progress).
  double explore_hold_progress = ExploreHold{}.progress;
  // COST_LENGTH or COST_ARRIVAL_TIME. With arrival time the straight-line
  // bounds become distance / v (v: the robots' reach_speed, a bound on the
  // reference point's speed, so every bound stays admissible) and the
  // informed set's transverse diameter v c_best + goal_radius; path_shortcut
  // is off (its walk compares lengths).
  int cost = COST_LENGTH;
  // The rewire rule in time (plan/retime.hpp): a reparenting whose re-timed
  // subtree has more vertices than this is refused (moving scenes only).
  long retime_max_subtree = 1000;
  // i24-shortcut: the shortcut walks' steering work per unit of steering work of the tree's own
  // iterations (plan/shortcut.hpp, steering_work; infinity: no budget). A walk the budget
  // ended resumes in a later iteration once the share earned since is positive.
  double shortcut_share = std::numeric_limits<double>::infinity();
};

// The robot's step function for the tree's compact edges: the very
// R::integrate the steering records its states with (same binary, same
// arguments, -ffp-contract=off), so re-integration is bit for bit. The
// planner's edges vouch for their states with robot_key() (Planner::view), so
// the tree compares only the states the steerer did not integrate (the
// snapped end of a terminal connection). That needs R::integrate to depend on
// its arguments alone, not on the robot's parameters: the integrator is the
// exploratory steerer's robot, and an edge may come from the exact steerer's
// (e.g. with the paper's CLF). Every built-in robot's integrate is so.
template <class R>
class RobotIntegrator final : public EdgeIntegrator {
 public:
  explicit RobotIntegrator(const R& robot) : robot_(robot) {}
  void step(const double* q, const double* w, double dt, double* q1) const override {
    typename R::State x{};
    typename R::Input u{};
    std::copy(q, q + R::NX, x.begin());
    std::copy(w, w + R::NU, u.begin());
    const typename R::State y = robot_.integrate(x, u, dt);
    std::copy(y.begin(), y.end(), q1);
  }
  const char* key() const override { return robot_key(); }
  static const char* robot_key() { return typeid(R).name(); }

 private:
  R robot_;
};

// Why run() returned.
enum SliceEnd : int { ITERATIONS_DONE = 0, DEADLINE = 1, SOLUTION = 2, NEED_SAMPLES = 3, STOPPED = 4 };

// The caller's termination condition, polled inside iterations (see Planner::run).
using StopPoll = std::function<bool()>;

// Least time between two polls of the caller's stop condition: a poll takes the
// GIL, which another thread may hold for up to its switch interval.
constexpr double STOP_POLL_SECONDS = 0.002;

// A vertex that became a solution (goal leaf or marked vertex) during a slice.
struct SolutionEvent {
  std::int64_t vertex, iteration, tree_size;
};

struct Slice {
  long iterations = 0;
  int end = ITERATIONS_DONE;
  std::vector<SolutionEvent> solutions;
};

// A walk of path_shortcut that reparented `shortcuts` vertices of the path to
// `vertex` (the best goal vertex) during iteration `iteration`: its path changed
// and its cost went down, so the shell records it and reports it. Kept by the
// planner until take_shortcut_events() (not in Slice, whose binding is a
// fixed tuple that callers unpack).
struct ShortcutEvent {
  std::int64_t vertex, iteration, shortcuts;
};

template <class R>
class Planner {
 public:
  static constexpr int D = R::D, NX = R::NX, NU = R::NU;
  using State = typename R::State;

  Planner(Tree& tree, const Steerer<R>& explore, const Steerer<R>& exact, PlannerConfig config, std::uint64_t seed)
      : tree_(tree), explore_(explore), exact_(exact), cfg_(std::move(config)), rng_(seed) {
    if (tree_.state_dim() != NX || tree_.control_dim() != NU || tree_.ref_dim() != D)
      throw std::invalid_argument("the tree's dimensions do not fit the robot");
    if (cfg_.sample_low.size() != NX || cfg_.sample_high.size() != NX)
      throw std::invalid_argument("sample_low and sample_high need one entry per state component");
    if (cfg_.goal.size() != D) throw std::invalid_argument("goal needs one entry per workspace dimension");
    if (!(cfg_.range > 0.0) || !(cfg_.rewire_factor > 0.0) || !(cfg_.goal_radius >= 0.0))
      throw std::invalid_argument("range and rewire_factor must be positive, goal_radius non-negative");
    if (!(cfg_.shortcut_max_steps >= 1)) throw std::invalid_argument("shortcut_max_steps must be at least 1");
    if (cfg_.cost != COST_LENGTH && cfg_.cost != COST_ARRIVAL_TIME)
      throw std::invalid_argument("cost must be COST_LENGTH (0) or COST_ARRIVAL_TIME (1)");
    if (!(cfg_.retime_max_subtree >= 1)) throw std::invalid_argument("retime_max_subtree must be at least 1");
    speed_ = std::fmax(explore_.robot().reach_speed(), exact_.robot().reach_speed());
    if (timed() && !(speed_ > 0.0 && std::isfinite(speed_)))
      throw std::invalid_argument("cost COST_ARRIVAL_TIME needs a robot with a finite positive reach_speed");
    tree_.set_cost_is_time(timed());
    if (!(cfg_.shortcut_share > 0.0)) throw std::invalid_argument("shortcut_share must be positive");
    if (tree_.best_goal() >= 0) best_cost_ = cost(tree_.best_goal());
    if (cfg_.compact_edges) tree_.set_integrator(std::make_shared<RobotIntegrator<R>>(explore_.robot()));
    shortcut_exact_ = cfg_.exact;
    shortcut_exact_.max_steps = cfg_.shortcut_max_steps;
    // Shortcut walks re-time the rest of the path: the same rule as a rewire.
    shortcutter_.set_retime_check([this](const Tree& t, std::int64_t j, std::int64_t i, const Trajectory& e) {
      return fresh_ok(e, t.time(i)) && retime_ok(j, advance_time(t.time(i), e.durations.data(), num_steps(e)));
    });
  }
  // The shortcut hook and the gate refer to this object's members.
  Planner(const Planner&) = delete;
  Planner& operator=(const Planner&) = delete;

  // Replaces the gate that re-verifies re-timed edges (default: the exact
  // steerer's, plan/retime.hpp); the _testing window gate.
  void set_timed_gate(std::shared_ptr<TimedEdgeGate> gate) {
    gate_ = gate ? std::move(gate) : std::make_shared<SteererEdgeGate<R>>(exact_);
  }

  // Grows the tree by at most max_iterations whole iterations; returns early
  // once `seconds` have passed, after an iteration that added a solution or
  // lowered the best cost, or before an iteration that would need a queued
  // sample when none is left. The tree must have its root.
  //
  // `stop` (may be empty) is the caller's termination condition. It is polled
  // inside the iteration (every STOP_POLL_STEPS steering steps and before every
  // choose-parent and rewire row, at most every STOP_POLL_SECONDS), so a long
  // iteration (many near rows of long exact steering, a map scene's many
  // barriers) does not run past it. Once it returns true the iteration ends
  // early but consistently: the steering under way ends where it is
  // (INTERRUPTED, a gated trajectory), the rows left are skipped, the goal
  // extension too, and the slice returns STOPPED. A condition that stays false
  // changes nothing: the tree is the one grown without it.
  Slice run(long max_iterations, double seconds, StopPoll stop = {}) {
    if (tree_.size() == 0) throw std::invalid_argument("the tree has no root");
    using Clock = std::chrono::steady_clock;
    const auto end = Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
    stop_ = std::move(stop);
    stopped_ = false;
    next_poll_ = Clock::now();
    struct Reset {
      StopPoll& s;
      ~Reset() { s = nullptr; }
    } reset{stop_};
    Slice out;
    while (out.iterations < max_iterations) {
      if (cfg_.queued_samples && next_sample_ == queue_.size()) {
        out.end = NEED_SAMPLES;
        return out;
      }
      const bool solved = iterate(out);
      ++out.iterations;
      ++iterations_;
      if (solved) {
        out.end = SOLUTION;
        return out;
      }
      if (stopped_) {
        out.end = STOPPED;
        return out;
      }
      if (Clock::now() >= end) {
        out.end = DEADLINE;
        return out;
      }
    }
    return out;
  }

  // Queued samples (rows of NX values; a row with a non-finite value falls back to uniform).
  void push_samples(const double* rows, std::size_t n) {
    if (next_sample_ == queue_.size()) clear_samples();
    for (std::size_t i = 0; i < n; ++i) {
      State q{};
      for (int j = 0; j < NX; ++j) q[j] = rows[i * NX + j];
      queue_.push_back(q);
    }
  }
  void clear_samples() {
    queue_.clear();
    next_sample_ = 0;
  }
  std::size_t queued() const { return queue_.size() - next_sample_; }

  // The adaptive sampler in the core (plan/cross_entropy.hpp), not owned; nullptr: off.
  // Non-goal samples are drawn from it, and each new goal leaf's path is added to it.
  void set_cross_entropy(CrossEntropy* ce) {
    if (ce != nullptr && ce->dim() != NX) throw std::invalid_argument("the cross-entropy sampler's dimension is not the robot's");
    ce_ = ce;
  }

  long iterations() const { return iterations_; }
  long rewires() const { return rewires_; }
  long qp_solves() const { return qp_solves_; }
  long short_extensions() const { return short_extensions_; }
  long shortcuts() const { return shortcutter_.found(); }
  // The shortcut walks since the last call, in order (after the solutions of their iteration).
  std::vector<ShortcutEvent> take_shortcut_events() { return std::exchange(shortcut_events_, {}); }
  long shortcut_attempts() const { return shortcutter_.attempts(); }
  long shortcut_walks() const { return shortcutter_.walks(); }
  long shortcut_steps() const { return shortcutter_.steps(); }
  double shortcut_work() const { return shortcutter_.work(); }
  double growth_work() const { return growth_work_; }
  long informed_samples() const { return informed_samples_; }
  long held_steerings() const { return held_steerings_; }
  const RetimeStats& retime_stats() const { return retime_stats_; }
  const RowStats& row_stats() const { return row_stats_; }
  const PlannerConfig& config() const { return cfg_; }

 private:
  ExploreHold hold() const { return ExploreHold{cfg_.explore_hold_steps, cfg_.explore_hold_progress}; }

  // A new state reached from the tree, before it is inserted (growth.Extension).
  struct Extension {
    State q{};
    std::int64_t parent = -1;
    double cost = 0.0, arc = 0.0;
    Trajectory edge;
  };

  bool timed() const { return cfg_.cost == COST_ARRIVAL_TIME; }
  static std::int64_t num_steps(const Trajectory& t) { return static_cast<std::int64_t>(t.durations.size()); }
  // The cost at the end of edge `tr` steered from vertex `from` whose cost is `offset`.
  double edge_cost(double offset, std::int64_t from, const Trajectory& tr) const {
    return timed() ? advance_time(tree_.time(from), tr.durations.data(), num_steps(tr)) : offset + tr.arc;
  }
  // Admissible lower bound of the cost of a motion over straight distance `dist`.
  double cost_lower(double dist) const { return timed() ? dist / speed_ : dist; }
  // The arc limit of an exact steering that must cost less than `budget`
  // (arc <= speed * duration, so an arc of speed * budget takes at least budget).
  double arc_limit(double budget) const { return timed() ? budget * speed_ : budget; }
  // Steering from vertex i: its first state is at i's arrival time.
  void start_at(Steerer<R>& s, std::int64_t i) { s.set_time(tree_.time(i)); }
  // A freshly steered edge from a vertex at t0, for a gate that is not the steering's.
  bool fresh_ok(const Trajectory& tr, double t0) {
    return !gate_->gates_new_edges() || tr.num_states(NX) < 2 || gate_->edge_free(view(tr), t0);
  }
  // The rewire rule (plan/retime.hpp) for j getting arrival time t_j.
  bool retime_ok(std::int64_t j, double t_j) {
    return retimer_.accept(tree_, *gate_, j, t_j, cfg_.retime_max_subtree, retime_stats_);
  }

  Tree& tree_;
  Steerer<R> explore_, exact_;
  PlannerConfig cfg_;
  Rng rng_;
  CrossEntropy* ce_ = nullptr;
  std::vector<State> queue_;
  std::size_t next_sample_ = 0;
  long iterations_ = 0, rewires_ = 0, qp_solves_ = 0, informed_samples_ = 0;
  long short_extensions_ = 0;  // extensions dropped by min_extension
  long held_steerings_ = 0;    // exploratory steerings of extend() ended held (explore_hold_steps)
  std::vector<std::int64_t> near_;
  std::vector<double> near_d2_;
  std::vector<std::pair<double, std::int64_t>> rows_;
  Extension ext_;                   // the iteration's new state (its edge buffers are reused)
  Trajectory scratch_, best_edge_;  // reused buffers of the exact-steering rows
  // Cost of the cheapest solution (inf without one), kept current so that a
  // rewire need not scan every goal vertex to learn whether it improved it.
  double best_cost_ = std::numeric_limits<double>::infinity();
  // path_shortcut: the walk, its steering options, and the best cost when the
  // last walk ended (a walk runs again only once the best path has improved
  // since; the failed pairs are remembered).
  PathShortcutter<R> shortcutter_;
  ExactOptions shortcut_exact_;
  double shortcut_cost_ = std::numeric_limits<double>::infinity();
  std::vector<ShortcutEvent> shortcut_events_;
  // The robots' bound on the reference point's speed (arrival-time bounds).
  double speed_ = 0.0;
  // Re-verification of re-timed subtrees (plan/retime.hpp).
  std::shared_ptr<TimedEdgeGate> gate_ = std::make_shared<SteererEdgeGate<R>>(exact_);
  Retimer retimer_;
  RetimeStats retime_stats_;
  RowStats row_stats_;
  // shortcut_share: the steering work of the iterations (walks excluded), the walks' credit
  // the growth work already credited (from -SHORTCUT_HEADSTART: the first walk's head start),
  // and whether the budget ended the last walk.
  double growth_work_ = 0.0, shortcut_credit_ = 0.0, credited_work_ = -SHORTCUT_HEADSTART;
  bool shortcut_pending_ = false;

  // The caller's condition during run(), whether it has fired, and when it may be polled next.
  StopPoll stop_;
  bool stopped_ = false;
  std::chrono::steady_clock::time_point next_poll_{};

  bool stop_requested() {
    if (stopped_) return true;
    if (!stop_) return false;
    const auto now = std::chrono::steady_clock::now();
    if (now < next_poll_) return false;
    next_poll_ = now + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                           std::chrono::duration<double>(STOP_POLL_SECONDS));
    stopped_ = stop_();
    return stopped_;
  }
  // A steering run of an iteration: its QP solves and its work (the shortcut budget's income).
  void tally(const Trajectory& tr, Steerer<R>& steer) {
    qp_solves_ += tr.qp_solves;
    if (cfg_.path_shortcut) growth_work_ += steering_work(tr, steer);
  }
  // The steerers' stop functor (polled every STOP_POLL_STEPS steps).
  struct Poll {
    Planner* self;
    bool operator()() const { return self->stop_requested(); }
  };

  State vertex_state(std::int64_t i) const {
    State q{};
    const double* s = tree_.states().data() + i * NX;
    for (int j = 0; j < NX; ++j) q[j] = s[j];
    return q;
  }
  double cost(std::int64_t i) const { return tree_.costs().data()[i]; }
  static EdgeView view(const Trajectory& t) {
    // The steerer integrated every state but a snapped one with R::integrate (RobotIntegrator<R>).
    const std::int64_t n = t.num_states(NX);
    return {t.states.data(), t.inputs.data(), t.durations.data(), n, RobotIntegrator<R>::robot_key(),
            t.snapped >= 0 ? std::min<std::int64_t>(t.snapped, n) : n};
  }
  bool in_goal(const Vec<D>& p) const {
    double d2 = 0.0;
    for (int i = 0; i < D; ++i) {
      const double d = p[i] - cfg_.goal[i];
      d2 += d * d;
    }
    return d2 <= cfg_.goal_radius * cfg_.goal_radius;
  }

  // ---------------------------------------------------------------- step 1
  State uniform_state() {
    State q{};
    for (int i = 0; i < NX; ++i) q[i] = rng_.uniform(cfg_.sample_low[i], cfg_.sample_high[i]);
    return q;
  }
  State goal_state() {
    State q = uniform_state();
    if constexpr (D == 2) {
      const double rad = cfg_.goal_radius * std::sqrt(rng_.uniform());
      const double ang = rng_.uniform(-PI, PI);
      q[0] = cfg_.goal[0] + rad * std::cos(ang);
      q[1] = cfg_.goal[1] + rad * std::sin(ang);
    } else {
      // Uniform in the goal ball by rejection from its bounding cube.
      Vec<D> u{};
      double n2;
      do {
        n2 = 0.0;
        for (int i = 0; i < D; ++i) {
          u[i] = rng_.uniform(-1.0, 1.0);
          n2 += u[i] * u[i];
        }
      } while (n2 > 1.0);
      for (int i = 0; i < D; ++i) q[i] = cfg_.goal[i] + cfg_.goal_radius * u[i];
    }
    return q;
  }
  // Step 1. The mixture, once a solution of cost c exists and informed_fraction
  // f > 0: with probability goal_bias a goal sample; otherwise with
  // probability f a sample whose reference point is uniform on the informed
  // set (plan/informed.hpp: foci the root's reference point and the goal
  // centre, transverse diameter c + goal_radius) within the sample box, its
  // other components uniform in the box; otherwise the sampler's draw (the
  // queued adaptive sample, else uniform). The density is thus
  // goal_bias * goal + (1 - goal_bias) (f U(informed & box) + (1 - f) p_sampler).
  // Without a solution, or with f = 0, no draw is made for the choice, so the
  // stream (and the tree) is the one grown without informed sampling.
  State sample() {
    if (rng_.uniform() < cfg_.goal_bias) return goal_state();
    if (cfg_.informed_fraction > 0.0 && std::isfinite(best_cost_) && rng_.uniform() < cfg_.informed_fraction) {
      State q = uniform_state();
      // When the box rejected every draw the uniform state stands (not counted).
      if (informed_state(q)) ++informed_samples_;
      return q;
    }
    if (cfg_.queued_samples) {
      const State& q = queue_[next_sample_++];
      bool finite = true;
      for (int i = 0; i < NX; ++i) finite &= std::isfinite(q[i]);
      if (finite) return q;
    }
    if (ce_ != nullptr) {
      State q{};
      ce_->sample(q.data());
      return q;
    }
    return uniform_state();
  }
  // Writes an informed reference point into q; false (q unchanged) when every draw was rejected.
  bool informed_state(State& q) {
    // A path arriving by time c is at most speed * c long: the informed set of that length is admissible.
    const double length = timed() ? speed_ * best_cost_ : best_cost_;
    const ProlateHyperspheroid<D> set(R::position(vertex_state(0)), goal_centre(), length + cfg_.goal_radius);
    Vec<D> x{};
    if (!informed_point<D>(rng_, set, cfg_.sample_low.data(), cfg_.sample_high.data(), x)) return false;
    for (int i = 0; i < D; ++i) q[i] = x[i];
    return true;
  }
  Vec<D> goal_centre() const {
    Vec<D> g{};
    for (int i = 0; i < D; ++i) g[i] = cfg_.goal[i];
    return g;
  }

  // ---------------------------------------------------------------- one iteration
  bool iterate(Slice& out) {
    Extension& ext = ext_;
    if (!extend(sample(), ext)) return false;
    if (cfg_.rewire) choose_parent(ext);
    const std::int64_t i_new = tree_.add_vertex(ext.q.data(), ext.parent, ext.cost, ext.arc, false, view(ext.edge));
    bool solved = false;
    if (cfg_.rewire && !near_.empty()) solved |= rewire(i_new, ext);
    if (cfg_.goal_any_vertex && in_goal(R::position(ext.q))) {
      tree_.mark_solution(i_new);
      best_cost_ = std::fmin(best_cost_, cost(i_new));
      out.solutions.push_back({i_new, iterations_, tree_.size()});
      solved = true;
    }
    if (cfg_.ext_to_goal) {
      const std::int64_t g = extend_to_goal(i_new);
      if (g >= 0) {
        best_cost_ = std::fmin(best_cost_, cost(g));
        if (ce_ != nullptr) {
          // The shell records goal leaves (not marked vertices) in G; so does the core's sampler.
          const DensePath path = tree_.dense_path(g);
          ce_->add(path.states.data(), path.len, cost(g));
        }
        out.solutions.push_back({g, iterations_, tree_.size()});
        solved = true;
      }
    }
    if (cfg_.path_shortcut && !timed() && (solved || shortcut_pending_)) solved |= shortcut_best_path();
    return solved;
  }

  // Step 9 (path_shortcut): once the best path has improved since the last
  // walk, shortcut it (CBFRRTstar._shortcut_best_path, the same trigger), or
  // resume a walk the budget ended. Returns whether it lowered the best cost.
  bool shortcut_best_path() {
    const std::int64_t g = tree_.best_goal();
    if (g < 0 || !(cost(g) < shortcut_cost_ - COST_EPS || shortcut_pending_) || stop_requested()) return false;
    double budget = std::numeric_limits<double>::infinity();
    if (std::isfinite(cfg_.shortcut_share)) {
      shortcut_credit_ += cfg_.shortcut_share * (growth_work_ - credited_work_);
      credited_work_ = growth_work_;
      // The last walk overdrew (by at most its last row): wait; the path stays due.
      if (!(shortcut_credit_ > 0.0)) {
        shortcut_pending_ = true;
        return false;
      }
      budget = shortcut_credit_;
    }
    const ShortcutWalk w = shortcutter_.walk(tree_, exact_, shortcut_exact_, g, COST_EPS, Poll{this}, budget);
    qp_solves_ += w.qp_solves;
    if (std::isfinite(budget)) shortcut_credit_ -= w.work;
    shortcut_pending_ = !w.complete;
    shortcut_cost_ = cost(g);
    best_cost_ = cost(tree_.best_goal());
    if (w.shortcuts > 0) shortcut_events_.push_back({g, iterations_, w.shortcuts});
    return w.shortcuts > 0;
  }

  // Steps 2-4: nearest vertex, target within eta, exploratory steering.
  bool extend(const State& q_s, Extension& ext) {
    near_.clear();
    near_d2_.clear();
    const Vec<D> p_s = R::position(q_s);
    const auto [i_near, d2] = tree_.nearest(p_s.data());
    const State q_near = vertex_state(i_near);
    const double dist = std::sqrt(d2);
    State target = q_s;
    if (dist > 0.0) {
      const double f = std::fmin(cfg_.range, dist) / dist;
      for (int i = 0; i < D; ++i) target[i] = q_near[i] + f * (q_s[i] - q_near[i]);
    }
    Trajectory& tr = ext.edge;
    start_at(explore_, i_near);
    explore_.explore_into(tr, q_near, target, cfg_.explore_max_steps, Poll{this}, hold());
    tally(tr, explore_);
    if (tr.status == STALLED) ++held_steerings_;
    const long n = tr.num_states(NX);
    if (n <= 1 || !fresh_ok(tr, tree_.time(i_near))) return false;
    for (int j = 0; j < NX; ++j) ext.q[j] = tr.states[static_cast<std::size_t>(n - 1) * NX + j];
    if (stalled_extension<D>(R::position(q_near), R::position(ext.q), R::position(target), cfg_.min_extension)) {
      ++short_extensions_;
      return false;
    }
    ext.parent = i_near;
    ext.arc = tr.arc;
    ext.cost = edge_cost(cost(i_near), i_near, tr);
    return true;
  }

  // Steps 5-6: the near set, then the cheapest near parent exact steering reaches.
  void choose_parent(Extension& ext) {
    const double r = near_radius(tree_.size(), NX, cfg_.rewire_factor, cfg_.range);
    tree_.near(R::position(ext.q).data(), r * r, near_, near_d2_);
    rows_.clear();
    for (std::size_t k = 0; k < near_.size(); ++k) {
      const double lower = cost(near_[k]) + cost_lower(std::sqrt(near_d2_[k]));
      if (lower < ext.cost - COST_EPS && near_[k] != ext.parent) rows_.push_back({lower, near_[k]});
    }
    // Most promising first: each reached row tightens the bound of the later ones.
    std::stable_sort(rows_.begin(), rows_.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    double bound = ext.cost - COST_EPS;
    double best = std::numeric_limits<double>::infinity();
    std::int64_t best_row = -1;
    Trajectory& tr = scratch_;
    for (const auto& [lower, j] : rows_) {
      if (stop_requested()) break;
      const double offset = cost(j);
      start_at(exact_, j);
      exact_.exact_into(tr, vertex_state(j), ext.q, cfg_.exact, arc_limit(bound - offset), Poll{this});
      tally(tr, exact_);
      row_stats_.add(ROW_CHOOSE_PARENT, tr);
      if (tr.status != REACHED || !fresh_ok(tr, tree_.time(j))) continue;
      const double c = edge_cost(offset, j, tr);
      bound = std::fmin(bound, c);
      // A row that reaches with no step (the near vertex is q_new) has no edge to insert.
      if (tr.num_states(NX) >= 2 && c < best) {
        best = c;
        best_row = j;
        std::swap(tr, best_edge_);
      }
    }
    if (best_row >= 0 && best < ext.cost - COST_EPS) {
      ext.parent = best_row;
      ext.arc = best_edge_.arc;
      ext.cost = best;
      std::swap(ext.edge, best_edge_);
    }
  }

  // Step 7: reparent the near vertices that i_new reaches more cheaply. Returns
  // whether the best solution cost went down.
  bool rewire(std::int64_t i_new, const Extension& ext) {
    const double cost_new = ext.cost;
    // The bounds of every row first, from the costs before any reparenting, as
    // the reference's one batched steering call has them.
    rows_.clear();
    for (std::size_t k = 0; k < near_.size(); ++k) {
      const std::int64_t j = near_[k];
      if (j != ext.parent && cost_new + cost_lower(std::sqrt(near_d2_[k])) < cost(j) - COST_EPS)
        rows_.push_back({cost(j) - COST_EPS, j});
    }
    if (rows_.empty()) return false;
    long count = 0;
    Trajectory& tr = scratch_;
    for (const auto& [bound, j] : rows_) {
      if (stop_requested()) break;
      start_at(exact_, i_new);
      exact_.exact_into(tr, ext.q, vertex_state(j), cfg_.exact, arc_limit(bound - cost_new), Poll{this});
      tally(tr, exact_);
      row_stats_.add(ROW_REWIRE, tr);
      // q_new's very state is reached with no step: no edge to give it.
      if (tr.status != REACHED || tr.num_states(NX) < 2) continue;
      const double c = edge_cost(cost_new, i_new, tr);
      // The rewire rule in time (plan/retime.hpp): j's subtree re-verified at its new times.
      if (c < cost(j) - COST_EPS && fresh_ok(tr, tree_.time(i_new)) &&
          retime_ok(j, advance_time(tree_.time(i_new), tr.durations.data(), num_steps(tr)))) {
        tree_.reparent(j, i_new, c, tr.arc, view(tr));
        ++count;
      }
    }
    rewires_ += count;
    if (count == 0 || !std::isfinite(best_cost_)) return false;
    const double before = best_cost_;
    best_cost_ = cost(tree_.best_goal());
    return best_cost_ < before - COST_EPS;
  }

  // Step 8: exploratory steering from i_new to the goal centre; the goal leaf or -1.
  // The target is the centre, not the disc's nearest point: a target on the
  // boundary is reached only to the steering's tolerance, so the end may stay
  // outside, while the straight line to the centre crosses the boundary at the
  // nearest point; with goal_edge_cut the edge ends at that first crossing.
  std::int64_t extend_to_goal(std::int64_t i_new) {
    const State q = vertex_state(i_new);
    Vec<D> delta{};
    for (int i = 0; i < D; ++i) delta[i] = cfg_.goal[i] - q[i];
    const double dist = D == 2 ? std::hypot(delta[0], delta[1]) : norm<D>(delta);
    if (dist > cfg_.goal_extension_range || stop_requested()) return -1;
    State target{};
    for (int i = 0; i < D; ++i) target[i] = cfg_.goal[i];
    if constexpr (R::angle_index >= 0) target[R::angle_index] = std::atan2(delta[1], delta[0]);
    Trajectory& tr = scratch_;
    start_at(explore_, i_new);
    explore_.explore_into(tr, q, target, cfg_.explore_max_steps, Poll{this}, hold());
    tally(tr, explore_);
    const long n = tr.num_states(NX);
    if (n <= 1) return -1;
    if (cfg_.goal_edge_cut) cut_at_goal(tr);
    const State end = last_state(tr);
    // The goal is the disc (ball) in space, reached at any time.
    if (!in_goal(R::position(end)) || !fresh_ok(tr, tree_.time(i_new))) return -1;
    return tree_.add_vertex(end.data(), i_new, edge_cost(cost(i_new), i_new, tr), tr.arc, true, view(tr));
  }

  State last_state(const Trajectory& tr) const {
    State q{};
    const std::size_t k = static_cast<std::size_t>(tr.num_states(NX) - 1);
    for (int j = 0; j < NX; ++j) q[j] = tr.states[k * NX + j];
    return q;
  }

  // goal_edge_cut: ends tr at its first state after the start inside the goal
  // (the goal is a region: driving on to its centre only adds cost). Every
  // state kept passed the gate, so the prefix is as safe as the whole; the
  // arc is summed again over the prefix, step by step as the steering sums it.
  void cut_at_goal(Trajectory& tr) const {
    const long n = tr.num_states(NX);
    long k = 1;
    State q{};
    for (; k < n; ++k) {
      for (int j = 0; j < NX; ++j) q[j] = tr.states[static_cast<std::size_t>(k) * NX + j];
      if (in_goal(R::position(q))) break;
    }
    if (k >= n - 1) return;
    tr.states.resize(static_cast<std::size_t>(k + 1) * NX);
    tr.inputs.resize(static_cast<std::size_t>(k) * NU);
    tr.durations.resize(static_cast<std::size_t>(k));
    tr.arc = 0.0;
    State prev{};
    for (int j = 0; j < NX; ++j) prev[j] = tr.states[j];
    for (long i = 1; i <= k; ++i) {
      for (int j = 0; j < NX; ++j) q[j] = tr.states[static_cast<std::size_t>(i) * NX + j];
      tr.arc += norm<D>(sub<D>(R::position(q), R::position(prev)));
      prev = q;
    }
  }
};

}  // namespace cbf
