// The one steering loop of the core, templated over the robot model: the
// safety gate, exploratory steering (track u_OL through the CBF-QP), exact
// steering (the CLF-CBF-QP with the progress rules and the terminal connection)
// and the single filtered step of CbfQpPropagator. Its specification is the
// numpy reference, cbf_ompl/steering/ (lockstep.py, exploratory.py, exact.py).
//
// Time (issue 25, moving obstacles): every call starts at the time set by
// set_time (default 0) and each accepted step advances it by its duration with
// one double addition, t_{k+1} = t_k + d_k, so the time of state k of a
// trajectory is ((t0 + d_0) + d_1) + ... (numpy's cumsum from t0). Moving
// shapes are evaluated at those times: the CBF rows at the step's start (with
// the obstacle's velocity there), the gate at the end state's time and over
// the relative chord split at the motion's knots (scene.hpp, relative_pieces),
// with the robot's time-matched chord deviation. Static shapes run exactly the
// static arithmetic.
#pragma once
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <type_traits>
#include <utility>
#include <vector>

#include "qp/cbf_qp.hpp"
#include "robots/robot_common.hpp"
#include "shapes/registry.hpp"
#include "steer/status.hpp"

namespace cbf {

struct Settings {
  double dt = 0.05, alpha1 = 1.0, alpha2 = 1.0, margin = 0.0, clf_rate = 1.0, slack_weight = 1e3;
  int max_backtracks = 4;
};

struct ExactOptions {
  long max_steps = 300;
  double tolerance = 0.02;
  long stall_steps = 40;
  long progress_window = 20;
  bool connect = true, connect_on_stall = true, track_plan = false;
  // The connection must also meet the CBF-QP's rows at every sub-step (control setups).
  bool filtered_connection = false;
};

// Exploratory steering's early end at a wall (issue 24 item 7; the numpy
// reference is ExploratorySteering's hold_steps / hold_progress): a step is
// held when the CBF-QP changed the open-loop input and the robot's target error
// (the reference point's distance to the target's; the unicycle's lookahead
// point's) fell by less than `progress` [m] over the step; after
// `steps` held steps in a row the trajectory ends (STALLED) at that safe state.
// steps = 0: never (the paper's full horizon).
struct ExploreHold {
  long steps = 0;
  double progress = 1e-3;
};

// One steered trajectory: flat states (NX per state, the start first), inputs, durations.
struct Trajectory {
  std::vector<double> states, inputs, durations;
  int status = RUNNING;
  double arc = 0.0;
  long qp_solves = 0;
  long steered = 0;  // exact steering: the steps before the terminal connection
  // The one state not integrated from the state before it (the terminal
  // connection's end, snapped to the target), or -1: every other state is
  // robot.integrate(previous state, input, duration) as recorded.
  long snapped = -1;
  long num_states(int nx) const { return static_cast<long>(states.size()) / nx; }
};

// Steps between polls of the caller's stop condition (a Python call).
constexpr long STOP_POLL_STEPS = 128;

// Robots with a lower bound on the arc left to an exact target tighter than
// the straight distance (the double integrator's, which must turn when its
// velocity points away) declare arc_lower_bound(q, target, dt).
template <class R, class = void>
struct has_arc_lower_bound : std::false_type {};
template <class R>
struct has_arc_lower_bound<R, std::void_t<decltype(std::declval<const R&>().arc_lower_bound(
                                  std::declval<const typename R::State&>(), std::declval<const typename R::State&>(), 0.0))>>
    : std::true_type {};

template <class R>
class Steerer {
 public:
  static constexpr int D = R::D, NX = R::NX, NU = R::NU;
  using State = typename R::State;
  using Input = typename R::Input;

  Steerer(const R& robot, const Settings& settings, const BuiltinScene<D>& scene)
      : robot_(robot), set_(settings), scene_(scene) {
    can_cull_ = set_.margin >= 0.0 && robot_.cull_constants(set_.alpha1, set_.alpha2, c_h_, c_g_);
    if (can_cull_) scene_.prepare_cull(c_h_, c_g_, set_.margin);
  }

  const R& robot() const { return robot_; }
  // The time [s] of the first state of the next steering call (explore_into,
  // exact_into with its terminal connection, safe_step); it stays until set again.
  void set_time(double t) { t0_ = t; }
  double start_time() const { return t0_; }
  // The time of the current state: after a call, of its trajectory's last state
  // (a terminal connection that failed leaves it undefined).
  double time() const { return scene_.time; }
  // Culling, for tests: whether it is on and its constants, and the barriers
  // (per shape, indices) kept for a run from p that stays within reach of it.
  bool can_cull() const { return can_cull_; }
  double cull_c_h() const { return c_h_; }
  double cull_c_g() const { return c_g_; }
  void cull_at(const Vec<D>& p, double r, bool brute_force = false) {
    scene_.cull(p, r, can_cull_, c_h_, c_g_, set_.margin, brute_force);
  }
  const Settings& settings() const { return set_; }
  BuiltinScene<D>& scene() { return scene_; }

  template <class Stop>
  Trajectory explore(const State& q0, const State& target, long max_steps, Stop&& stop,
                     const ExploreHold& hold = ExploreHold{}) {
    Trajectory tr;
    explore_into(tr, q0, target, max_steps, stop, hold);
    return tr;
  }

  // explore() into a caller's trajectory, whose buffers are reused (the planner's hot loop).
  template <class Stop>
  void explore_into(Trajectory& tr, const State& q0, const State& target, long max_steps, Stop&& stop,
                    const ExploreHold& hold = ExploreHold{}) {
    reset(tr);
    push_state(tr, q0);
    const Plan<NU> plan = robot_.open_loop(q0, target, set_.dt);
    const long steps = plan.steps < max_steps ? plan.steps : max_steps;
    reserve(tr, steps);
    scene_.time = t0_;
    cull(q0, reach(static_cast<double>(steps) * set_.dt));
    State q = q0;
    if (!scene_.values(R::position(q))) {
      tr.status = UNSAFE_STEP;  // no step out of an unsafe state passes the gate
      return;
    }
    double gap = robot_.target_error(q, target);
    long held = 0;
    for (long k = 0; k < steps; ++k) {
      if (k % STOP_POLL_STEPS == 0 && stop()) {
        tr.status = INTERRUPTED;
        return;
      }
      const typename R::Local loc = robot_.local(q);
      build_rows(q, loc);
      Input u = plan.control(k);
      const bool filtered = !qp_.feasible(u);
      if (filtered) {
        ++tr.qp_solves;
        const Input ur = u;
        if (!solve_cbf_qp<NU>(qp_, ur, work_, u)) {
          tr.status = INFEASIBLE;
          return;
        }
      }
      if (!advance(tr, q, loc, u, set_.dt)) {
        tr.status = UNSAFE_STEP;
        return;
      }
      if (hold.steps > 0) {
        const double g = robot_.target_error(q, target);
        held = (filtered && gap - g < hold.progress) ? held + 1 : 0;
        gap = g;
        if (held >= hold.steps && k + 1 < steps) {
          tr.status = STALLED;
          return;
        }
      }
    }
    tr.status = COMPLETED;
    return;
  }

  // Exact steering of one pair; arc_limit prunes (PRUNED) as soon as the arc plus
  // the straight distance left reaches it.
  template <class Stop>
  Trajectory exact(const State& q0, const State& target, const ExactOptions& o, double arc_limit, Stop&& stop) {
    Trajectory tr;
    exact_into(tr, q0, target, o, arc_limit, stop);
    return tr;
  }

  // exact() into a caller's trajectory, whose buffers are reused.
  template <class Stop>
  void exact_into(Trajectory& tr, const State& q0, const State& target, const ExactOptions& o, double arc_limit,
                  Stop&& stop) {
    reset(tr);
    push_state(tr, q0);
    scene_.time = t0_;
    run_exact(tr, q0, target, o, arc_limit, stop);
    tr.steered = static_cast<long>(tr.durations.size());
    if (o.connect && (tr.status == REACHED || (o.connect_on_stall && tr.status == STALLED)))
      connect(tr, target, o.filtered_connection);
  }

  // explore() of every pair (starts[i], targets[i]), in order; pair i starts
  // at times[i] (set_time), or at the current start time if times is empty.
  template <class Stop>
  std::vector<Trajectory> explore_batch(const std::vector<State>& starts, const std::vector<State>& targets,
                                        long max_steps, Stop&& stop, const ExploreHold& hold = ExploreHold{},
                                        const std::vector<double>& times = {}) {
    check_times(times, starts.size());
    std::vector<Trajectory> runs(starts.size());
    for (size_t i = 0; i < starts.size(); ++i) {
      if (!times.empty()) t0_ = times[i];
      explore_into(runs[i], starts[i], targets.at(i), max_steps, stop, hold);
    }
    return runs;
  }

  // exact() of every pair (starts[i], targets[i]), in order (ExactSteering.steer):
  // pair i's end costs offsets[i] + its arc and is pruned at bounds[i]; with
  // shared_bound each pair that reaches lowers every bound to its cost, so a
  // later pair must beat the best reached so far (the choose-parent rows).
  template <class Stop>
  std::vector<Trajectory> exact_batch(const std::vector<State>& starts, const std::vector<State>& targets,
                                      const ExactOptions& o, const std::vector<double>& offsets,
                                      std::vector<double> bounds, bool shared_bound, Stop&& stop,
                                      const std::vector<double>& times = {}) {
    const size_t n = starts.size();
    if (targets.size() != n || offsets.size() != n || bounds.size() != n)
      throw std::invalid_argument("exact_batch: starts, targets, cost offsets and bounds need one entry per pair");
    check_times(times, n);
    std::vector<Trajectory> runs(n);
    for (size_t i = 0; i < n; ++i) {
      if (!times.empty()) t0_ = times[i];
      exact_into(runs[i], starts[i], targets[i], o, bounds[i] - offsets[i], stop);
      if (shared_bound && runs[i].status == REACHED) {
        const double total = offsets[i] + runs[i].arc;
        for (double& b : bounds) b = std::min(b, total);
      }
    }
    return runs;
  }

  // One filtered, gated step (ExploratorySteering.safe_step for one state).
  // Tests: the CBF-QP's rows at q at the start time, every barrier kept (no
  // culling), the barriers' rows first (slot order), then the robot's;
  // n_barrier counts the former. False if q is not admissible.
  bool rows_at(const State& q, std::vector<Row<NU>>& rows, size_t& n_barrier) {
    scene_.time = t0_;
    scene_.cull(R::position(q), std::numeric_limits<double>::infinity(), false, c_h_, c_g_, set_.margin);
    const bool ok = scene_.values(R::position(q));
    const typename R::Local loc = robot_.local(q);
    build_rows(q, loc);
    n_barrier = 0;
    scene_.each([&](auto& slot) { n_barrier += slot.active.size(); });
    rows = qp_.rows;
    return ok;
  }
  // Tests: the gate's verdict on holding the physical input w for dt from q at
  // the start time, every barrier kept; q1 the end state.
  bool gate_at(const State& q, const Input& w, double dt, State& q1) {
    scene_.time = t0_;
    scene_.cull(R::position(q), std::numeric_limits<double>::infinity(), false, c_h_, c_g_, set_.margin);
    q1 = robot_.integrate(q, w, dt);
    if (!scene_.values(R::position(q))) return false;
    scene_.gradients(R::position(q));
    return gate(q, q1, w, dt);
  }

  int safe_step(const State& q, const Input& u_ref, double dt, State& q_next, Input& w, long& qp_solves) {
    qp_solves = 0;
    q_next = q;
    w = Input{};
    scene_.time = t0_;
    cull(q, reach(dt));
    if (!scene_.values(R::position(q))) return UNSAFE_STEP;
    const typename R::Local loc = robot_.local(q);
    build_rows(q, loc);
    Input u = u_ref;
    if (!qp_.feasible(u)) {
      ++qp_solves;
      if (!solve_cbf_qp<NU>(qp_, u_ref, work_, u)) return INFEASIBLE;
    }
    Trajectory tr;
    push_state(tr, q);
    State cur = q;
    if (!advance(tr, cur, loc, u, dt)) return UNSAFE_STEP;
    for (int i = 0; i < NX; ++i) q_next[i] = tr.states[NX + i];
    for (int i = 0; i < NU; ++i) w[i] = tr.inputs[i];
    return RUNNING;
  }

 private:
  R robot_;
  Settings set_;
  BuiltinScene<D> scene_;
  QpRows<NU> qp_;
  QpWork<NU> work_;
  bool can_cull_ = false;
  double c_h_ = 0.0, c_g_ = 0.0;
  double t0_ = 0.0;  // the start time of the next call (set_time)

  static void check_times(const std::vector<double>& times, size_t n) {
    if (!times.empty() && times.size() != n)
      throw std::invalid_argument("steering: start times need one entry per pair (or none)");
  }
  std::vector<Piece<NU>> pieces_;
  // Scratch of run_exact (the progress window's errors) and connection (its sub-steps).
  std::vector<double> errs_;
  std::vector<State> conn_states_;
  std::vector<size_t> conn_piece_;
  std::vector<double> conn_taus_;

  double reach(double duration) const {
    return can_cull_ ? duration * robot_.reach_speed() : std::numeric_limits<double>::infinity();
  }
  void cull(const State& q, double r) {
    // The culling argument needs the robot's state limits at the start (e.g. |v| <= v_max).
    scene_.cull(R::position(q), r, can_cull_ && robot_.limits_ok(q), c_h_, c_g_, set_.margin);
  }
  static void reserve(Trajectory& tr, long steps) {
    const size_t n = static_cast<size_t>(steps) + 4;  // + the terminal connection's pieces
    tr.states.reserve(n * NX);
    tr.inputs.reserve(n * NU);
    tr.durations.reserve(n);
  }
  static void reset(Trajectory& tr) {
    tr.states.clear();
    tr.inputs.clear();
    tr.durations.clear();
    tr.status = RUNNING;
    tr.arc = 0.0;
    tr.qp_solves = 0;
    tr.steered = 0;
    tr.snapped = -1;
  }
  static void push_state(Trajectory& tr, const State& q) { tr.states.insert(tr.states.end(), q.begin(), q.end()); }
  State state_at(const Trajectory& tr, long i) const {
    State q{};
    for (int j = 0; j < NX; ++j) q[j] = tr.states[static_cast<size_t>(i) * NX + j];
    return q;
  }

  // HOCBF rows of the active barriers at q (gradients kept for the gate), then the robot's rows.
  void build_rows(const State& q, const typename R::Local& loc) {
    qp_.rows.clear();
    const Vec<D> p = R::position(q);
    const double margin = set_.margin;
    const double t = scene_.time;
    scene_.each([&](auto& slot) {
      const bool mv = slot.has_motion();
      for (size_t k = 0; k < slot.active.size(); ++k) {
        const auto& s = slot.all[slot.active[k]];
        const Motion<D>* m = mv ? slot.motion(slot.active[k]) : nullptr;
        // The HOCBF of max(h - margin, min(h, BARRIER_HOLD)), as cbf_ompl.steering.cbf_qp.barrier_planes.
        const double hs = margin != 0.0 ? std::fmax(slot.h[k] - margin, std::fmin(slot.h[k], BARRIER_HOLD)) : slot.h[k];
        if (!m) {
          slot.g[k] = s.gradient(p);
          qp_.rows.push_back(robot_.cbf_row(loc, q, hs, slot.g[k], s, set_.alpha1, set_.alpha2));
        } else {
          // h(p, t) = h_0(p - o(t)): dh/dt = -grad h_0 . o'(t), o' at the step's start.
          const ObstacleMotion<D> mo{sub<D>(p, m->offset(t)), m->velocity(t)};
          slot.g[k] = s.gradient(mo.rel_position);
          qp_.rows.push_back(robot_.cbf_row(loc, q, hs, slot.g[k], s, set_.alpha1, set_.alpha2, mo));
        }
      }
    });
    robot_.extra_rows(loc, q, set_.dt, qp_.rows);
    qp_.has_box = robot_.box(qp_.lo, qp_.hi);
    qp_.has_frame = robot_.frame(loc, q, set_.dt, qp_.frame);
  }

  // The safety gate: the step q -> q1 (input w held for dt, from the scene's
  // time t0 to t1 = t0 + dt) is admissible iff the robot's limits hold at q1
  // and every active barrier is admissible at q1 (at t1) and over the tube
  // around the chord: for a static barrier the chord p0 -> p1 with the robot's
  // chord_deviation; for a moving one each piece of the relative chord (split
  // at the motion's knots inside (t0, t1)) with the time-matched
  // timed_chord_deviation, each piece's tube bound from the gradient at its
  // start. Writes the values at q1 into h1. Gradients at q must be current.
  bool gate(const State& q, const State& q1, const Input& w, double dt) {
    const double dev = robot_.chord_deviation(q, w, dt);
    if (!robot_.limits_ok(q1)) return false;
    const Vec<D> p0 = R::position(q), p1 = R::position(q1);
    const double t0 = scene_.time, t1 = t0 + dt;
    const bool ok = scene_.all_of([&](auto& slot) {
      const bool mv = slot.has_motion();
      for (size_t k = 0; k < slot.active.size(); ++k) {
        const auto& s = slot.all[slot.active[k]];
        slot.h1[k] = mv ? value_at(s, slot.motion(slot.active[k]), p1, t1) : s.value(p1);
        if (!s.admissible(slot.h1[k])) return false;
      }
      return true;
    });
    if (!ok) return false;
    const double length = dev > 0.0 ? norm<D>(sub<D>(p1, p0)) : 0.0;
    bool timed = false;
    double dev_t = 0.0;
    return scene_.all_of([&](auto& slot) {
      const bool mv = slot.has_motion();
      for (size_t k = 0; k < slot.active.size(); ++k) {
        const auto& s = slot.all[slot.active[k]];
        const Motion<D>* m = mv ? slot.motion(slot.active[k]) : nullptr;
        if (!m) {
          if (!s.admissible(s.tube_lower_bound(p0, p1, slot.h[k], slot.h1[k], slot.g[k], length, dev))) return false;
          continue;
        }
        if (!timed) dev_t = robot_.timed_chord_deviation(q, w, dt), timed = true;
        const Vec<D>& g0 = slot.g[k];
        const bool piece_ok = relative_pieces(
            s, *m, p0, t0, p1, t1, slot.h[k], slot.h1[k],
            [&](const Vec<D>& a, const Vec<D>& b, double ha, double hb, bool first) {
              const Vec<D> ga = first ? g0 : s.gradient(a);
              const double len = dev_t > 0.0 ? norm<D>(sub<D>(b, a)) : 0.0;
              return s.admissible(s.tube_lower_bound(a, b, ha, hb, ga, len, dev_t));
            });
        if (!piece_ok) return false;
      }
      return true;
    });
  }

  // Apply u through the gate, halving the physical input on refusal; record the step.
  bool advance(Trajectory& tr, State& q, const typename R::Local& loc, const Input& u, double dt) {
    Input w = robot_.to_input(loc, q, u);
    const Input lo = robot_.w_lo(), hi = robot_.w_hi();
    for (int i = 0; i < NU; ++i) w[i] = clip(w[i], lo[i], hi[i]);
    for (int attempt = 0; attempt <= set_.max_backtracks; ++attempt) {
      if (attempt)
        for (int i = 0; i < NU; ++i) w[i] *= 0.5;
      const State q1 = robot_.integrate(q, w, dt);
      if (gate(q, q1, w, dt)) {
        push_state(tr, q1);
        tr.inputs.insert(tr.inputs.end(), w.begin(), w.end());
        tr.durations.push_back(dt);
        tr.arc += norm<D>(sub<D>(R::position(q1), R::position(q)));
        scene_.accept();
        scene_.time = scene_.time + dt;
        q = q1;
        return true;
      }
    }
    return false;
  }

  template <class Stop>
  void run_exact(Trajectory& tr, const State& q0, const State& tgt, const ExactOptions& o, double arc_limit,
                 Stop&& stop) {
    const double dt = set_.dt;
    double best = robot_.target_error(q0, tgt);
    if (best <= o.tolerance) {
      tr.status = REACHED;
      return;
    }
    // Every accepted state but a pruned last one has arc < arc_limit, and a step adds at most dt * S.
    double r = reach(static_cast<double>(o.max_steps) * dt);
    r = std::fmax(0.0, std::fmin(r, arc_limit + reach(dt)));
    cull(q0, r);
    State q = q0;
    if (!scene_.values(R::position(q))) {
      tr.status = UNSAFE_STEP;
      return;
    }
    const Vec<D> pt = R::position(tgt);
    // The arc any edge from q can still add: at least the straight line, or the robot's own bound
    // (valid only for edges that end exactly at the target, i.e. with the terminal connection).
    auto arc_left = [&](const State& x) {
      if constexpr (has_arc_lower_bound<R>::value)
        if (o.connect) return robot_.arc_lower_bound(x, tgt, dt);
      return norm<D>(sub<D>(R::position(x), pt));
    };
    if (arc_left(q) >= arc_limit) {
      tr.status = PRUNED;
      return;
    }
    const Plan<NU> plan = robot_.open_loop(q0, tgt, dt);
    reserve(tr, plan.steps < o.max_steps ? plan.steps : o.max_steps);
    State x_ref = q0;  // the plan rolled out in free space (robots whose CLF tracks it)
    const double c3 = set_.clf_rate, inv_w = 1.0 / set_.slack_weight;
    const long W = o.progress_window;
    std::vector<double>& errs = errs_;  // reused across rows
    errs.clear();
    if (W) errs.reserve(static_cast<size_t>(o.max_steps));
    long last_gain = 0;
    for (long k = 0; k < o.max_steps; ++k) {
      if (k % STOP_POLL_STEPS == 0 && stop()) {
        tr.status = INTERRUPTED;
        return;
      }
      const bool live = k < plan.steps;
      const Input ur = live ? plan.control(k) : Input{};
      const State& q_ref = (R::tracks_reference && live) ? x_ref : tgt;
      const ClfTerms<NU> clf = robot_.clf(q, tgt, q_ref, ur);
      Input un = clf.u_nom;
      if (o.track_plan) {
        if (live) {
          un = ur;
        } else if (!robot_.tail_reference(q, tgt, dt, un)) {
          un = Input{};
        }
      }
      // The CLF-QP's unconstrained optimum with the slack: u = un - lam L / 2.
      const double beta = -clf.LfV - c3 * clf.V;
      const double excess = dot<NU>(clf.LgV, un) - beta;
      const double lam = excess > 0.0 ? 2.0 * excess / (dot<NU>(clf.LgV, clf.LgV) + inv_w) : 0.0;
      Input u{};
      for (int i = 0; i < NU; ++i) u[i] = un[i] - 0.5 * lam * clf.LgV[i];
      const typename R::Local loc = robot_.local(q);
      build_rows(q, loc);
      if (!qp_.feasible(u)) {
        ++tr.qp_solves;
        if (!solve_clf_qp<NU>(qp_, un, clf.LgV, beta, set_.slack_weight, work_, u)) {
          tr.status = INFEASIBLE;
          return;
        }
      }
      if (!advance(tr, q, loc, u, dt)) {
        tr.status = UNSAFE_STEP;
        return;
      }
      if (R::tracks_reference && live) {
        const typename R::Local lr = robot_.local(x_ref);
        x_ref = robot_.integrate(x_ref, robot_.to_input(lr, x_ref, ur), dt);
      }
      if (tr.arc + arc_left(q) >= arc_limit) {
        tr.status = PRUNED;
        return;
      }
      const double err = robot_.target_error(q, tgt);
      if (err < best * (1.0 - 1e-3)) last_gain = k;
      if (err < best) best = err;
      if (err <= o.tolerance) {
        tr.status = REACHED;
        return;
      }
      if (k + 1 >= o.max_steps) {
        tr.status = BUDGET_EXHAUSTED;
        return;
      }
      if (!live && k - last_gain >= o.stall_steps) {
        tr.status = STALLED;
        return;
      }
      if (W) {
        errs.push_back(err);
        if (!live && k >= W &&
            (errs[k - W] - err) * static_cast<double>(o.max_steps - 1 - k) < static_cast<double>(W) * (err - o.tolerance)) {
          tr.status = STALLED;
          return;
        }
      }
    }
    tr.status = BUDGET_EXHAUSTED;
  }

  // The robot's exact terminal connection to the target, integrated at the step
  // size (connection_steps); the last state is snapped to the target (within
  // 1e-6) so it is exact.
  void connect(Trajectory& tr, const State& tgt, bool filtered) {
    const long n = tr.num_states(NX);
    State q = state_at(tr, n - 1);
    const bool was_reached = tr.status == REACHED;
    // Filtered, a connection the CBF rows refuse is tried again slower
    // (ExactSteering.SLOWER_CONNECTIONS times; ExactSteering._connection_states).
    const int tries = filtered ? kSlowerConnections : 0;
    const double t_start = scene_.time;  // every try starts at the last state's time
    bool ok = false;
    for (int slower = 0; slower <= tries && !ok; ++slower) {
      scene_.time = t_start;
      ok = robot_.terminal(q, tgt, set_.dt, slower, pieces_) && connection(tr, q, tgt, filtered);
    }
    if (!ok) {
      if (was_reached) tr.status = CONNECTION_FAILED;
      return;
    }
    tr.status = REACHED;
  }
  static constexpr int kSlowerConnections = SLOWER_CONNECTIONS;

  // Sub-steps of a piece held for tau: ceil(tau / dt) steps, all dt but the
  // last, which is the remainder (exactly dt when tau is a whole number of
  // steps up to rounding). ExactSteering._connection_states computes the same.
  static long connection_steps(double tau, double dt, double& last) {
    const double k = std::ceil(tau / dt - 1e-9);
    const long steps = k < 1.0 ? 1 : static_cast<long>(k);
    last = tau - static_cast<double>(steps - 1) * dt;
    if (std::fabs(last - dt) <= 1e-9 * dt) last = dt;
    return steps;
  }

  // Every sub-step goes through the gate. With `filtered` it must also meet the
  // CBF-QP's rows at its start (to FEAS_TOL, as every QP answer): the connection
  // is then a motion of the CBF-QP filter, which returns such an input
  // unchanged, so a control path replays through CbfQpPropagator
  // (cbf_ompl/ompl_edge/control_path.py).
  bool connection(Trajectory& tr, State q, const State& tgt, bool filtered) {
    const double dt = set_.dt;
    double total = 0.0;
    for (const Piece<NU>& pc : pieces_) total += pc.tau;
    cull(q, reach(total));
    scene_.values(R::position(q));
    const Input lo = robot_.w_lo(), hi = robot_.w_hi();
    std::vector<State>& states = conn_states_;  // reused across connections
    std::vector<size_t>& piece_of = conn_piece_;
    std::vector<double>& taus = conn_taus_;
    states.clear();
    piece_of.clear();
    taus.clear();
    for (size_t j = 0; j < pieces_.size(); ++j) {
      const Piece<NU>& pc = pieces_[j];
      for (int i = 0; i < NU; ++i)
        if (!(lo[i] <= pc.w[i] && pc.w[i] <= hi[i])) return false;
      if (!(pc.tau > 0.0)) return false;
      double last = dt;
      const long steps = connection_steps(pc.tau, dt, last);
      for (long k = 0; k < steps; ++k) {
        const double h = k + 1 < steps ? dt : last;
        State q1 = robot_.integrate(q, pc.w, h);
        if (j + 1 == pieces_.size() && k + 1 == steps) {
          for (int i = 0; i < NX; ++i) {
            double d = q1[i] - tgt[i];
            if (i == R::angle_index) d = wrap_angle(d);
            if (std::fabs(d) > 1e-6) return false;
          }
          q1 = tgt;
        }
        if (filtered) {
          const typename R::Local loc = robot_.local(q);
          build_rows(q, loc);  // the gradients at q, for the gate too
          if (!qp_.verified(robot_.to_control(loc, q, pc.w))) return false;
        } else {
          scene_.gradients(R::position(q));
        }
        if (!gate(q, q1, pc.w, h)) return false;
        scene_.accept();
        scene_.time = scene_.time + h;
        states.push_back(q1);
        piece_of.push_back(j);
        taus.push_back(h);
        q = q1;
      }
    }
    State prev = state_at(tr, tr.num_states(NX) - 1);
    tr.snapped = tr.num_states(NX) + static_cast<long>(states.size()) - 1;
    for (size_t j = 0; j < states.size(); ++j) {
      push_state(tr, states[j]);
      const Input& w = pieces_[piece_of[j]].w;
      tr.inputs.insert(tr.inputs.end(), w.begin(), w.end());
      tr.durations.push_back(taus[j]);
      tr.arc += norm<D>(sub<D>(R::position(states[j]), R::position(prev)));
      prev = states[j];
    }
    return true;
  }
};

}  // namespace cbf
