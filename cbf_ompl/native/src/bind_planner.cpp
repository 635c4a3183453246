// Bindings of the core planner: one class per built-in robot and workspace
// dimension (SingleIntegratorPlanner, UnicyclePlanner, DoubleIntegratorPlanner;
// SingleIntegrator3DPlanner, Unicycle3DPlanner, DoubleIntegrator3DPlanner), each
// a Planner<Robot> over a Tree and copies of two steering objects of the same
// robot, and PlannerConfig field by field. Plain values in and out.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/shared_ptr.h>
#include <nanobind/stl/vector.h>

#include <cmath>
#include <cstdint>
#include <utility>
#include <stdexcept>
#include <vector>

#include "plan/planner.hpp"
#include "plan/window_gate.hpp"
#include "robots/double_integrator.hpp"
#include "robots/single_integrator.hpp"
#include "robots/unicycle.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using In2 = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;

nb::ndarray<nb::numpy, std::int64_t> solutions_array(const std::vector<cbf::SolutionEvent>& events) {
  const std::size_t n = events.size();
  auto* data = new std::int64_t[n > 0 ? 3 * n : 1];
  for (std::size_t i = 0; i < n; ++i) {
    data[3 * i] = events[i].vertex;
    data[3 * i + 1] = events[i].iteration;
    data[3 * i + 2] = events[i].tree_size;
  }
  nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<std::int64_t*>(p); });
  return nb::ndarray<nb::numpy, std::int64_t>(data, {n, 3}, owner);
}

nb::ndarray<nb::numpy, std::int64_t> shortcuts_array(const std::vector<cbf::ShortcutEvent>& events) {
  const std::size_t n = events.size();
  auto* data = new std::int64_t[n > 0 ? 3 * n : 1];
  for (std::size_t i = 0; i < n; ++i) {
    data[3 * i] = events[i].vertex;
    data[3 * i + 1] = events[i].iteration;
    data[3 * i + 2] = events[i].shortcuts;
  }
  nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<std::int64_t*>(p); });
  return nb::ndarray<nb::numpy, std::int64_t>(data, {n, 3}, owner);
}

// The exact rows' counters (plan/row_stats.hpp) as (2, 10, 5): kind (choose-parent,
// rewire), final status (the Status codes), then rows, steered steps,
// connection sub-steps, QP solves and rows pruned before their first step.
nb::ndarray<nb::numpy, std::int64_t> row_stats_array(const cbf::RowStats& st) {
  constexpr std::size_t K = cbf::ROW_KINDS, S = cbf::ROW_STATUSES, F = 5;
  auto* data = new std::int64_t[K * S * F];
  for (std::size_t k = 0; k < K; ++k)
    for (std::size_t s = 0; s < S; ++s) {
      std::int64_t* out = data + (k * S + s) * F;
      out[0] = st.rows[k][s];
      out[1] = st.steps[k][s];
      out[2] = st.connection_steps[k][s];
      out[3] = st.qp_solves[k][s];
      out[4] = s == cbf::PRUNED ? st.pruned_at_once[k] : 0;
    }
  nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<std::int64_t*>(p); });
  return nb::ndarray<nb::numpy, std::int64_t>(data, {K, S, F}, owner);
}

// _testing hook: `walks` shortcut walks (plan/shortcut.hpp) over `tree`'s path
// to `goal`, one walker (its pair memory kept across them), each with the
// steering-step `budget`; per walk (shortcuts, attempts, qp_solves, pairs
// remembered after it, steps, work, work of the last attempt, complete; the
// budget is in steering_work units).
template <class R>
void bind_shortcut_testing(nb::module_& t) {
  t.def(
      "shortcut_walk",
      [](cbf::Tree& tree, cbf::Steerer<R>& steer, const cbf::ExactOptions& o, std::int64_t goal, double cost_eps,
         int walks, double budget) {
        if (tree.state_dim() != R::NX || tree.control_dim() != R::NU || tree.ref_dim() != R::D)
          throw std::invalid_argument("the tree's dimensions do not fit the robot");
        if (goal < 0 || goal >= tree.size()) throw std::invalid_argument("goal is not a vertex of the tree");
        cbf::PathShortcutter<R> walker;
        nb::list out;
        for (int k = 0; k < walks; ++k) {
          const cbf::ShortcutWalk w = walker.walk(tree, steer, o, goal, cost_eps, [] { return false; }, budget);
          out.append(nb::make_tuple(w.shortcuts, w.attempts, w.qp_solves, walker.tried_pairs(), w.steps, w.work,
                                    w.last_work, w.complete));
        }
        return out;
      },
      "tree"_a, "steering"_a, "options"_a, "goal"_a, "cost_eps"_a, "walks"_a = 1,
      "budget"_a = std::numeric_limits<double>::infinity());
  t.def(
      "shortcut_span",
      [](const cbf::Steerer<R>& steer, const cbf::ExactOptions& o) { return cbf::shortcut_span(steer, o); },
      "steering"_a, "options"_a, "How far from v_j a shortcut candidate may be (plan/shortcut.hpp) [m].");
  t.def(
      "set_timed_gate", [](cbf::Planner<R>& p, std::shared_ptr<cbf::WindowGate> g) { p.set_timed_gate(std::move(g)); },
      "planner"_a, "gate"_a.none(),
      "Re-verify the planner's re-timed edges (and its fresh ones) with a WindowGate; None: the steering's gate.");
}

template <class R>
void bind_planner(nb::module_& m, const char* name) {
  using P = cbf::Planner<R>;
  using S = cbf::Steerer<R>;
  nb::class_<P>(m, name)
      .def(nb::init<cbf::Tree&, const S&, const S&, cbf::PlannerConfig, std::uint64_t>(), "tree"_a, "explore"_a,
           "exact"_a, "config"_a, "seed"_a, nb::keep_alive<1, 2>(),
           "A planner growing `tree` with copies of the two steering objects.")
      .def(
          "run",
          [](P& self, long max_iterations, double seconds, nb::object stop) {
            cbf::Slice s;
            // Borrowed: `stop` outlives the call, and the handle is touched with the GIL only.
            PyObject* fn = stop.is_none() ? nullptr : stop.ptr();
            cbf::StopPoll poll;
            if (fn != nullptr)
              poll = [fn]() {
                nb::gil_scoped_acquire held;
                try {
                  return nb::cast<bool>(nb::handle(fn)());
                } catch (nb::python_error& e) {
                  // Ends the slice; the shell evaluates the condition again between
                  // slices, where the error surfaces in Python.
                  e.discard_as_unraisable("cbf_ompl: stop condition polled inside a slice");
                  return true;
                }
              };
            {
              nb::gil_scoped_release released;
              s = self.run(max_iterations, seconds, std::move(poll));
            }
            return nb::make_tuple(s.iterations, s.end, solutions_array(s.solutions));
          },
          "max_iterations"_a, "seconds"_a, "stop"_a = nb::none(),
          "Whole iterations until max_iterations, the deadline, a solution or an empty sample queue: "
          "(iterations, end code, solutions (k, 3): vertex, iteration, tree size). `stop` (a callable or "
          "None) is polled inside iterations, at most every 2 ms; once it returns true the iteration ends "
          "early, consistently, and the slice ends with SLICE_END['STOPPED'].")
      .def(
          "push_samples",
          [](P& self, const In2& rows) {
            if (rows.shape(1) != static_cast<std::size_t>(R::NX))
              throw std::invalid_argument("samples must have shape (k, state_dim)");
            self.push_samples(rows.data(), rows.shape(0));
          },
          "rows"_a)
      .def("clear_samples", &P::clear_samples)
      .def("set_cross_entropy", &P::set_cross_entropy, "sampler"_a.none(), nb::keep_alive<1, 2>(),
           "Draw the non-goal samples from a CrossEntropy (None: uniform) and add each new goal leaf's path to it.")
      .def_prop_ro("queued", &P::queued)
      .def_prop_ro("iterations", &P::iterations)
      .def_prop_ro("rewires", &P::rewires)
      .def_prop_ro("qp_solves", &P::qp_solves)
      .def_prop_ro("short_extensions", &P::short_extensions)
      .def_prop_ro("shortcuts", &P::shortcuts)
      .def(
          "take_shortcut_events",
          [](P& self) { return shortcuts_array(self.take_shortcut_events()); },
          "The path_shortcut walks that changed the best path since the last call, (m, 3): goal vertex, "
          "iteration (the planner's count), vertices reparented.")
      .def_prop_ro("shortcut_attempts", &P::shortcut_attempts)
      .def_prop_ro("shortcut_walks", &P::shortcut_walks)
      .def_prop_ro("shortcut_steps", &P::shortcut_steps)
      .def_prop_ro("shortcut_work", &P::shortcut_work)
      .def_prop_ro("growth_work", &P::growth_work)
      .def_prop_ro("informed_samples", &P::informed_samples)
      .def_prop_ro("held_steerings", &P::held_steerings)
      .def_prop_ro("row_stats", [](const P& p) { return row_stats_array(p.row_stats()); }, nb::rv_policy::move,
                   "The exact rows so far, (2, 10, 5): kind (0 choose-parent, 1 rewire), final status "
                   "(SteerStatus codes), then rows, steered steps, connection sub-steps, QP solves, and "
                   "rows pruned before their first step (in the PRUNED row).")
      .def_prop_ro("retime_checks", [](const P& p) { return p.retime_stats().checks; },
                   "Re-timed subtrees checked by the rewire rule in time (plan/retime.hpp; moving scenes only).")
      .def_prop_ro("retime_edges", [](const P& p) { return p.retime_stats().edges; },
                   "Stored edges re-verified at new times.")
      .def_prop_ro("retime_refusals", [](const P& p) { return p.retime_stats().refusals; },
                   "Rewires and shortcuts refused: an edge of the re-timed subtree failed the gate at its new times.")
      .def_prop_ro("retime_cap_refusals", [](const P& p) { return p.retime_stats().cap_refusals; },
                   "Rewires and shortcuts refused: the re-timed subtree had more than retime_max_subtree vertices.");
  nb::module_ testing = nb::borrow<nb::module_>(m.attr("_testing"));
  bind_shortcut_testing<R>(testing);
}

// Test hook: n informed points (rows; NaN where the draw gave up) of the
// hyperspheroid with foci a, b and transverse diameter c within [low, high).
template <int D>
nb::ndarray<nb::numpy, double> informed_points(const std::vector<double>& a, const std::vector<double>& b, double c,
                                               const std::vector<double>& low, const std::vector<double>& high,
                                               std::size_t n, std::uint64_t seed) {
  if (low.size() != static_cast<std::size_t>(D) || high.size() != static_cast<std::size_t>(D) ||
      b.size() != static_cast<std::size_t>(D))
    throw std::invalid_argument("a, b, low and high need one entry per workspace dimension");
  cbf::Vec<D> fa{}, fb{};
  for (int i = 0; i < D; ++i) fa[i] = a[i], fb[i] = b[i];
  const cbf::ProlateHyperspheroid<D> set(fa, fb, c);
  cbf::Rng rng(seed);
  auto* data = new double[n > 0 ? n * D : 1];
  for (std::size_t k = 0; k < n; ++k) {
    cbf::Vec<D> x{};
    const bool ok = cbf::informed_point<D>(rng, set, low.data(), high.data(), x);
    for (int i = 0; i < D; ++i) data[k * D + i] = ok ? x[i] : std::nan("");
  }
  nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<double*>(p); });
  return nb::ndarray<nb::numpy, double>(data, {n, static_cast<std::size_t>(D)}, owner);
}

nb::ndarray<nb::numpy, double> informed_points_any(const std::vector<double>& a, const std::vector<double>& b,
                                                   double c, const std::vector<double>& low,
                                                   const std::vector<double>& high, std::size_t n,
                                                   std::uint64_t seed) {
  if (a.size() == 2) return informed_points<2>(a, b, c, low, high, n, seed);
  if (a.size() == 3) return informed_points<3>(a, b, c, low, high, n, seed);
  throw std::invalid_argument("informed_points: a must have 2 or 3 entries");
}

}  // namespace

void bind_planner(nb::module_& m) {
  nb::class_<cbf::PlannerConfig>(m, "PlannerConfig", "The core planner's parameters (CBFRRTstar's).")
      .def(nb::init<>())
      .def_rw("range", &cbf::PlannerConfig::range)
      .def_rw("rewire_factor", &cbf::PlannerConfig::rewire_factor)
      .def_rw("goal_bias", &cbf::PlannerConfig::goal_bias)
      .def_rw("goal_extension_range", &cbf::PlannerConfig::goal_extension_range)
      .def_rw("rewire", &cbf::PlannerConfig::rewire)
      .def_rw("ext_to_goal", &cbf::PlannerConfig::ext_to_goal)
      .def_rw("goal_any_vertex", &cbf::PlannerConfig::goal_any_vertex)
      .def_rw("queued_samples", &cbf::PlannerConfig::queued_samples)
      .def_rw("explore_max_steps", &cbf::PlannerConfig::explore_max_steps)
      .def_rw("exact", &cbf::PlannerConfig::exact, "Exact steering's options (an ExactOptions, edited in place).")
      .def_rw("sample_low", &cbf::PlannerConfig::sample_low)
      .def_rw("sample_high", &cbf::PlannerConfig::sample_high)
      .def_rw("goal", &cbf::PlannerConfig::goal)
      .def_rw("goal_radius", &cbf::PlannerConfig::goal_radius)
      .def_rw("min_extension", &cbf::PlannerConfig::min_extension)
      .def_rw("compact_edges", &cbf::PlannerConfig::compact_edges,
              "Store edges as controls and durations and re-integrate their states (exact).")
      .def_rw("path_shortcut", &cbf::PlannerConfig::path_shortcut)
      .def_rw("shortcut_max_steps", &cbf::PlannerConfig::shortcut_max_steps)
      .def_rw("informed_fraction", &cbf::PlannerConfig::informed_fraction)
      .def_rw("goal_edge_cut", &cbf::PlannerConfig::goal_edge_cut)
      .def_rw("explore_hold_steps", &cbf::PlannerConfig::explore_hold_steps)
      .def_rw("explore_hold_progress", &cbf::PlannerConfig::explore_hold_progress)
      .def_rw("cost", &cbf::PlannerConfig::cost, "COST_KIND['length'] (the paper's) or COST_KIND['arrival_time'].")
      .def_rw("retime_max_subtree", &cbf::PlannerConfig::retime_max_subtree,
              "Rewires re-timing a subtree of more vertices are refused (moving scenes; plan/retime.hpp).")
      // i24-shortcut
      .def_rw("shortcut_share", &cbf::PlannerConfig::shortcut_share,
              "Shortcut walks' steering work per unit of the iterations' steering work (inf: no budget).");
  bind_planner<cbf::SingleIntegrator<2>>(m, "SingleIntegratorPlanner");
  bind_planner<cbf::Unicycle<2>>(m, "UnicyclePlanner");
  bind_planner<cbf::DoubleIntegrator<2>>(m, "DoubleIntegratorPlanner");
  bind_planner<cbf::SingleIntegrator<3>>(m, "SingleIntegrator3DPlanner");
  bind_planner<cbf::Unicycle<3>>(m, "Unicycle3DPlanner");
  bind_planner<cbf::DoubleIntegrator<3>>(m, "DoubleIntegrator3DPlanner");
  m.attr("COST_EPS") = cbf::COST_EPS;
  nb::dict kinds;
  kinds["length"] = static_cast<int>(cbf::COST_LENGTH);
  kinds["arrival_time"] = static_cast<int>(cbf::COST_ARRIVAL_TIME);
  m.attr("COST_KIND") = kinds;
  // Whether the steering has the time-aware gate the rewire rule re-verifies with (plan/retime.hpp).
  m.attr("TIMED_GATE") = cbf::has_timed_gate<cbf::Steerer<cbf::SingleIntegrator<2>>>::value;
  m.attr("SHORTCUT_STEP_WORK") = cbf::STEP_WORK;  // i24-shortcut: a step's fixed work in barrier checks
  m.attr("SHORTCUT_HEADSTART") = cbf::SHORTCUT_HEADSTART;  // i24-shortcut: growth work credited at the start
  nb::dict ends;
  ends["ITERATIONS_DONE"] = static_cast<int>(cbf::ITERATIONS_DONE);
  ends["DEADLINE"] = static_cast<int>(cbf::DEADLINE);
  ends["SOLUTION"] = static_cast<int>(cbf::SOLUTION);
  ends["NEED_SAMPLES"] = static_cast<int>(cbf::NEED_SAMPLES);
  ends["STOPPED"] = static_cast<int>(cbf::STOPPED);
  m.attr("SLICE_END") = ends;
  m.attr("INFORMED_TRIES") = cbf::INFORMED_TRIES;
  // module.cpp creates _testing before bind_planner runs.
  nb::module_ testing = nb::borrow<nb::module_>(m.attr("_testing"));
  nb::class_<cbf::WindowGate>(testing, "WindowGate",
                              "A moving-obstacle stand-in for tests of the rewire rule (plan/window_gate.hpp): the "
                              "reference point may not be within radius of center during [t_from, t_to].")
      .def(nb::init<int, std::vector<double>, double, double, double>(), "state_dim"_a, "center"_a, "radius"_a,
           "t_from"_a, "t_to"_a)
      .def(
          "blocked",
          [](const cbf::WindowGate& g, const std::vector<double>& q, double t) { return g.blocked(q.data(), t); },
          "q"_a, "t"_a, "Whether state q at time t is in the window.")
      .def_prop_ro("calls", &cbf::WindowGate::calls);
  testing.def("informed_points", &informed_points_any, "a"_a, "b"_a, "transverse"_a, "low"_a, "high"_a, "n"_a,
              "seed"_a,
              "n points of plan/informed.hpp's informed draw within [low, high) (NaN rows where it gave up).");
}
