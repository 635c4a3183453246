// Bindings of the steering core: one class per built-in robot and workspace
// dimension (SingleIntegratorSteering, UnicycleSteering, DoubleIntegratorSteering
// in 2-D; SingleIntegrator3DSteering, Unicycle3DSteering,
// DoubleIntegrator3DSteering in 3-D), each a Steerer<Robot> chosen once at
// construction, plus the ExactOptions struct and the test hooks of _testing.
// Arrays in, arrays out; no OMPL, and no algorithm here: every loop is the core's.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/array.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <cstdint>
#include <stdexcept>
#include <string>
#include <tuple>
#include <type_traits>
#include <vector>

#include "bind_scene.hpp"
#include "robots/double_integrator.hpp"
#include "robots/single_integrator.hpp"
#include "robots/unicycle.hpp"
#include "steer/explore_timing.hpp"
#include "steer/steering.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using In1 = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using In2 = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using In3 = nb::ndarray<const double, nb::ndim<3>, nb::c_contig, nb::device::cpu>;

template <class T>
nb::ndarray<nb::numpy, T> new_array(std::initializer_list<size_t> shape) {
  size_t n = 1;
  for (size_t s : shape) n *= s;
  T* data = new T[n > 0 ? n : 1]();
  nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<T*>(p); });
  std::vector<size_t> dims(shape);
  return nb::ndarray<nb::numpy, T>(data, dims.size(), dims.data(), owner);
}

// The padded SteeringResult layout of cbf_ompl.steering.
template <int NX, int NU>
nb::tuple pack(const std::vector<cbf::Trajectory>& runs) {
  const size_t N = runs.size();
  size_t L = 1;
  for (const auto& t : runs) L = std::max(L, static_cast<size_t>(t.num_states(NX)));
  auto states = new_array<double>({N, L, static_cast<size_t>(NX)});
  auto inputs = new_array<double>({N, L - 1, static_cast<size_t>(NU)});
  auto durations = new_array<double>({N, L - 1});
  auto count = new_array<int64_t>({N});
  auto status = new_array<int8_t>({N});
  auto arc = new_array<double>({N});
  auto qps = new_array<int64_t>({N});
  double* S = states.data();
  double* I = inputs.data();
  double* T = durations.data();
  for (size_t i = 0; i < N; ++i) {
    const cbf::Trajectory& t = runs[i];
    const size_t n = static_cast<size_t>(t.num_states(NX));
    for (size_t k = 0; k < L; ++k) {
      const size_t src = (k < n ? k : n - 1) * NX;
      for (int j = 0; j < NX; ++j) S[(i * L + k) * NX + j] = t.states[src + j];
    }
    for (size_t k = 0; k + 1 < n; ++k) {
      for (int j = 0; j < NU; ++j) I[(i * (L - 1) + k) * NU + j] = t.inputs[k * NU + j];
      T[i * (L - 1) + k] = t.durations[k];
    }
    count.data()[i] = static_cast<int64_t>(n);
    status.data()[i] = static_cast<int8_t>(t.status);
    arc.data()[i] = t.arc;
    qps.data()[i] = t.qp_solves;
  }
  return nb::make_tuple(states, inputs, durations, count, status, arc, qps);
}

template <int N>
cbf::Vec<N> row(const In2& a, size_t i) {
  cbf::Vec<N> v{};
  for (int j = 0; j < N; ++j) v[j] = a(i, j);
  return v;
}

// The caller's stop condition (None or a callable returning a truth value).
struct PyStop {
  nb::object fn;
  bool operator()() const { return !fn.is_none() && nb::cast<bool>(fn()); }
};

template <int NX>
void check_pairs(const In2& starts, const In2& targets) {
  if (starts.shape(1) != NX || targets.shape(1) != NX || starts.shape(0) != targets.shape(0))
    throw std::invalid_argument("starts and targets must both have shape (N, state_dim)");
}

// The start times of N pairs: one float for all, or an (N,) array (issue 25).
std::vector<double> start_times(nb::handle t0, size_t n) {
  double t = 0.0;
  if (nb::try_cast(t0, t) && !nb::isinstance<nb::ndarray<>>(t0)) return std::vector<double>(n, t);
  In1 a;
  if (!nb::try_cast(t0, a) || a.shape(0) != n)
    throw std::invalid_argument("t0 must be a float or a float64 array with one start time per pair");
  return std::vector<double>(a.data(), a.data() + n);
}

template <int NX>
std::vector<cbf::Vec<NX>> rows_of(const In2& a) {
  std::vector<cbf::Vec<NX>> out(a.shape(0));
  for (size_t i = 0; i < out.size(); ++i) out[i] = row<NX>(a, i);
  return out;
}

template <class R>
void bind_robot(nb::module_& m, nb::module_& testing, const char* name) {
  using St = cbf::Steerer<R>;
  constexpr int D = R::D, NX = R::NX, NU = R::NU;
  nb::class_<St>(m, name)
      .def(
          "__init__",
          [](St* self, const std::vector<double>& params, const nb::dict& rows, double dt, double alpha1,
             double alpha2, double margin, double clf_rate, double slack_weight, int max_backtracks,
             nb::handle motions) {
            cbf::Settings s{dt, alpha1, alpha2, margin, clf_rate, slack_weight, max_backtracks};
            new (self) St(R::from_params(params), s, cbf::make_scene<D>(rows, motions));
          },
          "params"_a, "rows"_a, "dt"_a,
          "alpha1"_a, "alpha2"_a, "margin"_a, "clf_rate"_a, "slack_weight"_a, "max_backtracks"_a,
          "motions"_a = nb::none())
      .def_prop_ro("is_moving", [](St& self) { return self.scene().has_motion(); },
                   "Whether any barrier has a motion (bind_scene.hpp's layout).")
      .def_prop_ro("time", &St::time,
                   "The time of the last state of the last call's (last pair's) trajectory: its start time plus its "
                   "durations, added one at a time.")
      .def_prop_ro_static("workspace_dim", [](nb::handle) { return D; })
      .def_prop_ro_static("state_dim", [](nb::handle) { return NX; })
      .def_prop_ro_static("control_dim", [](nb::handle) { return NU; })
      .def(
          "explore",
          [](St& self, const In2& starts, const In2& targets, long max_steps, nb::object stop, long hold_steps,
             double hold_progress, nb::handle t0) {
            check_pairs<NX>(starts, targets);
            const std::vector<double> times = start_times(t0, starts.shape(0));
            return pack<NX, NU>(self.explore_batch(rows_of<NX>(starts), rows_of<NX>(targets), max_steps, PyStop{stop},
                                                   cbf::ExploreHold{hold_steps, hold_progress}, times));
          },
          "starts"_a, "targets"_a, "max_steps"_a, "stop"_a = nb::none(), "hold_steps"_a = 0,
          "hold_progress"_a = cbf::ExploreHold{}.progress, "t0"_a = 0.0,
          "Exploratory steering of every pair; pair i starts at time t0 (a float, or t0[i]).")
      .def(
          "exact",
          [](St& self, const In2& starts, const In2& targets, const cbf::ExactOptions& options, const In1& offsets,
             const In1& bounds, bool shared_bound, nb::object stop, nb::handle t0) {
            check_pairs<NX>(starts, targets);
            const size_t N = starts.shape(0);
            if (offsets.shape(0) != N || bounds.shape(0) != N)
              throw std::invalid_argument("cost_offsets and cost_bounds must have one entry per pair");
            const std::vector<double> times = start_times(t0, N);
            return pack<NX, NU>(self.exact_batch(rows_of<NX>(starts), rows_of<NX>(targets), options,
                                                 std::vector<double>(offsets.data(), offsets.data() + N),
                                                 std::vector<double>(bounds.data(), bounds.data() + N), shared_bound,
                                                 PyStop{stop}, times));
          },
          "starts"_a, "targets"_a, "options"_a, "cost_offsets"_a, "cost_bounds"_a, "shared_bound"_a,
          "stop"_a = nb::none(), "t0"_a = 0.0,
          "Exact steering of every pair; pair i starts at time t0 (a float, or t0[i]).")
      .def(
          "safe_step",
          [](St& self, const In1& q, const In1& u_ref, double dt, double t) {
            if (q.shape(0) != NX || u_ref.shape(0) != NU) throw std::invalid_argument("q or u_ref has the wrong size");
            self.set_time(t);
            typename R::State s{}, nxt{};
            typename R::Input u{}, w{};
            for (int i = 0; i < NX; ++i) s[i] = q(i);
            for (int i = 0; i < NU; ++i) u[i] = u_ref(i);
            long qps = 0;
            const int status = self.safe_step(s, u, dt, nxt, w, qps);
            auto qa = new_array<double>({static_cast<size_t>(NX)});
            auto wa = new_array<double>({static_cast<size_t>(NU)});
            for (int i = 0; i < NX; ++i) qa.data()[i] = nxt[i];
            for (int i = 0; i < NU; ++i) wa.data()[i] = w[i];
            return nb::make_tuple(qa, wa, status, qps);
          },
          "q"_a, "u_ref"_a, "dt"_a, "t"_a = 0.0, "One filtered, gated step of duration dt from q at time t.")
      .def_prop_ro("cull_constants",
                   [](St& self) { return nb::make_tuple(self.can_cull(), self.cull_c_h(), self.cull_c_g()); });

  // Test hooks, one overload per steering class.
  testing.def(
      "kept_barriers",
      [](St& self, const cbf::Vec<D>& point, double reach, bool brute_force) {
        self.cull_at(point, reach, brute_force);
        nb::dict kept;
        self.scene().each([&](auto& slot) {
          using S = typename std::decay_t<decltype(slot)>::Shape;
          kept[S::name] = slot.active;
        });
        return kept;
      },
      "steering"_a, "point"_a, "reach"_a, "brute_force"_a = false,
      "{shape slot name: the barrier indices of that slot, ascending} that a run from `point` within `reach` "
      "keeps, through the shape grid or (brute_force) by asking every shape.");
  testing.def(
      "cbf_rows",
      [](St& self, const In1& q, double t) {
        if (q.shape(0) != NX) throw std::invalid_argument("q has the wrong size");
        typename R::State s{};
        for (int i = 0; i < NX; ++i) s[i] = q(i);
        std::vector<cbf::Row<NU>> rows;
        size_t nb_rows = 0;
        self.set_time(t);
        const bool ok = self.rows_at(s, rows, nb_rows);
        auto a = new_array<double>({rows.size(), static_cast<size_t>(NU)});
        auto b = new_array<double>({rows.size()});
        for (size_t k = 0; k < rows.size(); ++k) {
          for (int i = 0; i < NU; ++i) a.data()[k * NU + i] = rows[k].a[i];
          b.data()[k] = rows[k].b;
        }
        return nb::make_tuple(ok, a, b, nb_rows);
      },
      "steering"_a, "q"_a, "t"_a,
      "The CBF-QP's rows a u <= b at state q and time t, every barrier kept: (admissible, a, b, number of "
      "barrier rows, which come first in slot order).");
  testing.def(
      "gate",
      [](St& self, const In1& q, const In1& w, double dt, double t) {
        if (q.shape(0) != NX || w.shape(0) != NU) throw std::invalid_argument("q or w has the wrong size");
        typename R::State s{}, q1{};
        typename R::Input u{};
        for (int i = 0; i < NX; ++i) s[i] = q(i);
        for (int i = 0; i < NU; ++i) u[i] = w(i);
        self.set_time(t);
        const bool ok = self.gate_at(s, u, dt, q1);
        auto qa = new_array<double>({static_cast<size_t>(NX)});
        for (int i = 0; i < NX; ++i) qa.data()[i] = q1[i];
        return nb::make_tuple(ok, qa);
      },
      "steering"_a, "q"_a, "w"_a, "dt"_a, "t"_a,
      "The safety gate's verdict on holding the physical input w for dt from q at time t, every barrier kept: "
      "(admitted, end state).");
  testing.def(
      "timed_chord_deviation",
      [](const St& self, const In1& q, const In1& w, double dt) {
        if (q.shape(0) != NX || w.shape(0) != NU) throw std::invalid_argument("q or w has the wrong size");
        typename R::State s{};
        typename R::Input u{};
        for (int i = 0; i < NX; ++i) s[i] = q(i);
        for (int i = 0; i < NU; ++i) u[i] = w(i);
        return self.robot().timed_chord_deviation(s, u, dt);
      },
      "steering"_a, "q"_a, "w"_a, "dt"_a,
      "The core robot's time-matched bound |x(s) - chord(s)| over one step (the gate's, against moving obstacles).");
  testing.def(
      "cull_grid_cells",
      [](St& self) {
        auto& grid = std::get<0>(self.scene().slots).grid;
        return nb::make_tuple(grid.num_cells(), grid.always_checked());
      },
      "steering"_a, "(cells, always-checked shapes) of the first slot's (the ellipses') shape grid.");
  testing.def(
      "chord_deviation",
      [](const St& self, const In1& q, const In1& w, double dt) {
        if (q.shape(0) != NX || w.shape(0) != NU) throw std::invalid_argument("q or w has the wrong size");
        typename R::State s{};
        typename R::Input u{};
        for (int i = 0; i < NX; ++i) s[i] = q(i);
        for (int i = 0; i < NU; ++i) u[i] = w(i);
        return self.robot().chord_deviation(s, u, dt);
      },
      "steering"_a, "q"_a, "w"_a, "dt"_a,
      "The core robot's bound on the distance of one step's motion (state q, physical input w, step dt) from its chord.");
  if constexpr (cbf::has_arc_lower_bound<R>::value)
    testing.def(
        "arc_lower_bound",
        [](const St& self, const In1& q, const In1& t, double dt) {
          if (q.shape(0) != NX || t.shape(0) != NX) throw std::invalid_argument("q or target has the wrong size");
          typename R::State a{}, b{};
          for (int i = 0; i < NX; ++i) a[i] = q(i), b[i] = t(i);
          return self.robot().arc_lower_bound(a, b, dt);
        },
        "steering"_a, "q"_a, "target"_a, "dt"_a,
        "The core robot's lower bound on the arc of an exact edge from q to target (steps at most dt).");
  testing.def(
      "time_explore",
      [](St& self, const In2& starts, const In2& targets, long max_steps) {
        check_pairs<NX>(starts, targets);
        const cbf::ExploreTiming t = cbf::time_explore(self, rows_of<NX>(starts), rows_of<NX>(targets), max_steps);
        return nb::make_tuple(t.steps, t.seconds, t.cpu);
      },
      "steering"_a, "starts"_a, "targets"_a, "max_steps"_a,
      "Exploratory steering of every pair inside the core, no Python between calls: "
      "(integration steps, wall seconds, thread CPU seconds), for benchmarks/perf.py.");
}

// Tests: the dense QP alone, min |z - z0|^2 s.t. C z <= d, for N = 2, 3 or 4.
template <int N>
nb::tuple nearest_point(const In1& z0, const In2& C, const In1& d) {
  std::vector<cbf::denseqp::Constraint<N>> rows;
  for (size_t i = 0; i < C.shape(0); ++i) {
    cbf::denseqp::Constraint<N> c{};
    for (int j = 0; j < N; ++j) c.c[j] = C(i, j);
    c.d = d(i);
    rows.push_back(c);
  }
  cbf::Vec<N> z0v{}, z{};
  for (int j = 0; j < N; ++j) z0v[j] = z0(j);
  const auto r = cbf::denseqp::nearest_point<N>(z0v, rows, z);
  auto out = new_array<double>({static_cast<size_t>(N)});
  for (int j = 0; j < N; ++j) out.data()[j] = z[j];
  return nb::make_tuple(static_cast<int>(r), out);
}

}  // namespace

void bind_steering(nb::module_& m, nb::module_& testing) {
  nb::class_<cbf::ExactOptions>(m, "ExactOptions", "Exact steering's options (ExactSteering's).")
      .def(nb::init<>())
      .def_rw("max_steps", &cbf::ExactOptions::max_steps)
      .def_rw("tolerance", &cbf::ExactOptions::tolerance)
      .def_rw("stall_steps", &cbf::ExactOptions::stall_steps)
      .def_rw("progress_window", &cbf::ExactOptions::progress_window)
      .def_rw("connect", &cbf::ExactOptions::connect)
      .def_rw("connect_on_stall", &cbf::ExactOptions::connect_on_stall)
      .def_rw("track_plan", &cbf::ExactOptions::track_plan)
      .def_rw("filtered_connection", &cbf::ExactOptions::filtered_connection);
  testing.def(
      "nearest_point",
      [](const In1& z0, const In2& C, const In1& d) {
        if (C.shape(0) != d.shape(0) || C.shape(1) != z0.shape(0))
          throw std::invalid_argument("C must be (m, n), d (m,), z0 (n,)");
        if (z0.shape(0) == 2) return nearest_point<2>(z0, C, d);
        if (z0.shape(0) == 3) return nearest_point<3>(z0, C, d);
        if (z0.shape(0) == 4) return nearest_point<4>(z0, C, d);
        throw std::invalid_argument("the dense QP is bound for n = 2, 3 or 4");
      },
      "z0"_a, "C"_a, "d"_a,
      "The core's dense QP, min |z - z0|^2 s.t. C z <= d; (0 solved / 1 infeasible / 2 iteration limit, z).");
  testing.def(
      "box_halfspace_projection",
      [](const cbf::Vec<3>& zr, const cbf::Vec<3>& al, double b, const cbf::Vec<3>& lo, const cbf::Vec<3>& hi) {
        cbf::Vec<3> z{};
        const bool ok = cbf::boxqp::box_halfspace_projection<3>(zr, al, b, lo, hi, z);
        return nb::make_tuple(ok, z);
      },
      "zr"_a, "al"_a, "b"_a, "lo"_a, "hi"_a,
      "The 3-input CBF-QP's closed form: the nearest point to zr in lo <= z <= hi with al.z <= b; (found, z).");
  bind_robot<cbf::SingleIntegrator<2>>(m, testing, "SingleIntegratorSteering");
  bind_robot<cbf::Unicycle<2>>(m, testing, "UnicycleSteering");
  bind_robot<cbf::DoubleIntegrator<2>>(m, testing, "DoubleIntegratorSteering");
  bind_robot<cbf::SingleIntegrator<3>>(m, testing, "SingleIntegrator3DSteering");
  bind_robot<cbf::Unicycle<3>>(m, testing, "Unicycle3DSteering");
  bind_robot<cbf::DoubleIntegrator<3>>(m, testing, "DoubleIntegrator3DSteering");
  m.attr("STRICT_FLOOR") = cbf::STRICT_FLOOR;
  {
    // The shape slots in the core's order (shapes/registry.hpp); the same in every dimension.
    nb::list slots;
    for (const char* name : cbf::BuiltinScene<2>::slot_names()) slots.append(nb::str(name));
    m.attr("SHAPE_SLOTS") = nb::tuple(slots);
  }
  m.attr("STOP_POLL_STEPS") = cbf::STOP_POLL_STEPS;
  nb::dict codes;
  codes["RUNNING"] = static_cast<int>(cbf::RUNNING);
  codes["COMPLETED"] = static_cast<int>(cbf::COMPLETED);
  codes["REACHED"] = static_cast<int>(cbf::REACHED);
  codes["INFEASIBLE"] = static_cast<int>(cbf::INFEASIBLE);
  codes["UNSAFE_STEP"] = static_cast<int>(cbf::UNSAFE_STEP);
  codes["BUDGET_EXHAUSTED"] = static_cast<int>(cbf::BUDGET_EXHAUSTED);
  codes["STALLED"] = static_cast<int>(cbf::STALLED);
  codes["CONNECTION_FAILED"] = static_cast<int>(cbf::CONNECTION_FAILED);
  codes["INTERRUPTED"] = static_cast<int>(cbf::INTERRUPTED);
  codes["PRUNED"] = static_cast<int>(cbf::PRUNED);
  m.attr("STEER_STATUS") = codes;
}
