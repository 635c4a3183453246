// Python bindings of the search tree (cbf_ompl.native._core.Tree).
//
// Arrays cross the boundary as numpy arrays: inputs are read in place when
// they are C-contiguous float64 (nanobind converts anything else), the
// per-vertex arrays come back as read-only zero-copy views that keep their
// buffer alive, and paths and query results as freshly owned arrays.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/pair.h>

#include <cmath>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "tree.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using cbf::EdgeView;
using cbf::SharedBuffer;
using cbf::Tree;

using In1 = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using In2 = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;

template <class T>
nb::ndarray<nb::numpy, const T> shared_view(const SharedBuffer<T>& buf, std::initializer_list<std::size_t> shape) {
  auto* keep = new std::shared_ptr<T[]>(buf.storage());
  nb::capsule owner(keep, [](void* p) noexcept { delete static_cast<std::shared_ptr<T[]>*>(p); });
  return nb::ndarray<nb::numpy, const T>(keep->get(), shape, owner);
}

template <class T>
nb::ndarray<nb::numpy, T> owned(std::vector<T>&& values, std::initializer_list<std::size_t> shape) {
  auto* heap = new std::vector<T>(std::move(values));
  if (heap->empty()) heap->reserve(1);  // a valid data pointer for empty arrays
  nb::capsule owner(heap, [](void* p) noexcept { delete static_cast<std::vector<T>*>(p); });
  return nb::ndarray<nb::numpy, T>(heap->data(), shape, owner);
}

nb::ndarray<nb::numpy, std::int64_t> owned_ids(std::vector<std::int64_t>&& ids) {
  const std::size_t k = ids.size();
  return owned(std::move(ids), {k});
}

std::string shape_text(std::size_t a, std::size_t b) {
  return "(" + std::to_string(a) + ", " + std::to_string(b) + ")";
}

EdgeView edge_from(const Tree& t, const In2& states, const In2& controls, const In1& durations) {
  const std::size_t len = states.shape(0);
  if (states.shape(1) != static_cast<std::size_t>(t.state_dim()) || len < 2) {
    throw std::invalid_argument("edge states must have shape (L >= 2, " + std::to_string(t.state_dim()) + "), got " +
                                shape_text(states.shape(0), states.shape(1)));
  }
  if (controls.shape(0) != len - 1 || controls.shape(1) != static_cast<std::size_t>(t.control_dim())) {
    throw std::invalid_argument("edge controls must have shape " + shape_text(len - 1, t.control_dim()) + ", got " +
                                shape_text(controls.shape(0), controls.shape(1)));
  }
  if (durations.shape(0) != len - 1) {
    throw std::invalid_argument("edge durations must have shape (" + std::to_string(len - 1) + ",), got (" +
                                std::to_string(durations.shape(0)) + ",)");
  }
  return EdgeView{states.data(), controls.data(), durations.data(), static_cast<std::int64_t>(len)};
}

void check_len(const In1& a, int n, const char* what) {
  if (a.shape(0) != static_cast<std::size_t>(n)) {
    throw std::invalid_argument(std::string(what) + " must have shape (" + std::to_string(n) + ",), got (" +
                                std::to_string(a.shape(0)) + ",)");
  }
}

// Non-finite coordinates would silently match nothing in the index.
void check_finite(const double* p, int n, const char* what) {
  for (int k = 0; k < n; ++k) {
    if (!std::isfinite(p[k])) throw std::invalid_argument(std::string(what) + " has a non-finite coordinate");
  }
}

nb::object edge_tuple(const Tree& t, cbf::DensePath&& e) {
  if (e.len == 0) return nb::none();
  const auto len = static_cast<std::size_t>(e.len);
  return nb::make_tuple(owned(std::move(e.states), {len, static_cast<std::size_t>(t.state_dim())}),
                        owned(std::move(e.controls), {len - 1, static_cast<std::size_t>(t.control_dim())}),
                        owned(std::move(e.durations), {len - 1}));
}

}  // namespace

void bind_tree(nb::module_& m) {
  nb::class_<Tree>(m, "Tree",
                   "Search tree: structure-of-arrays vertices, pooled compact edges (controls and durations, states\n"
                   "re-integrated on request), and nearest/near queries\n"
                   "over the reference point (the first ref_dim state components) on a k-d forest.")
      .def(nb::init<int, int, int>(), "state_dim"_a, "control_dim"_a, "ref_dim"_a)
      .def_prop_ro("state_dim", &Tree::state_dim)
      .def_prop_ro("control_dim", &Tree::control_dim)
      .def_prop_ro("ref_dim", &Tree::ref_dim)
      .def("__len__", &Tree::size)
      .def("clear", &Tree::clear, "Drop every vertex and edge.")
      .def(
          "add_root",
          [](Tree& t, In1 q) {
            check_len(q, t.state_dim(), "q");
            check_finite(q.data(), t.state_dim(), "q");
            return t.add_vertex(q.data(), -1, 0.0, 0.0, false, EdgeView{});
          },
          "q"_a, "Add the root (cost 0, no edge) to an empty tree; returns 0.")
      .def(
          "add_vertex",
          [](Tree& t, In1 q, std::int64_t parent, double cost, double arc, bool goal, In2 states, In2 controls,
             In1 durations) {
            check_len(q, t.state_dim(), "q");
            check_finite(q.data(), t.state_dim(), "q");
            return t.add_vertex(q.data(), parent, cost, arc, goal, edge_from(t, states, controls, durations));
          },
          "q"_a, "parent"_a, "cost"_a, "arc"_a, "goal"_a, "states"_a, "controls"_a, "durations"_a,
          "Append a vertex with its edge from `parent`; returns its id.")
      .def(
          "reparent",
          [](Tree& t, std::int64_t j, std::int64_t parent, double cost, double arc, In2 states, In2 controls,
             In1 durations) { t.reparent(j, parent, cost, arc, edge_from(t, states, controls, durations)); },
          "j"_a, "parent"_a, "cost"_a, "arc"_a, "states"_a, "controls"_a, "durations"_a,
          "Give vertex j a new parent and edge; its descendants' costs shift by its cost change.")
      .def(
          "nearest",
          [](const Tree& t, In1 p) {
            check_len(p, t.ref_dim(), "point");
            check_finite(p.data(), t.ref_dim(), "point");
            return t.nearest(p.data());
          },
          "point"_a, "(id, squared distance) of the nearest non-goal vertex (lowest id on ties); (-1, inf) if none.")
      .def(
          "near",
          [](const Tree& t, In1 p, double r2) {
            check_len(p, t.ref_dim(), "point");
            check_finite(p.data(), t.ref_dim(), "point");
            std::vector<std::int64_t> ids;
            std::vector<double> d2;
            t.near(p.data(), r2, ids, d2);
            const std::size_t k = ids.size();
            return nb::make_tuple(owned(std::move(ids), {k}), owned(std::move(d2), {k}));
          },
          "point"_a, "r2"_a, "(ids, squared distances) of the non-goal vertices within sqrt(r2), ascending ids.")
      .def(
          "chain",
          [](const Tree& t, std::int64_t i) { return owned_ids(t.chain(i)); },
          "i"_a, "Vertex ids from the root to i.")
      .def(
          "dense_path",
          [](const Tree& t, std::int64_t i) {
            cbf::DensePath p = t.dense_path(i);
            const auto len = static_cast<std::size_t>(p.len);
            return nb::make_tuple(owned(std::move(p.states), {len, static_cast<std::size_t>(t.state_dim())}),
                                  owned(std::move(p.controls), {len - 1, static_cast<std::size_t>(t.control_dim())}),
                                  owned(std::move(p.durations), {len - 1}));
          },
          "i"_a, "(states, controls, durations) of the dense trajectory from the root to i (re-integrated).")
      .def(
          "edge", [](const Tree& t, std::int64_t i) { return edge_tuple(t, t.edge(i)); }, "i"_a,
          "(states, controls, durations) of vertex i's edge from its parent (re-integrated); None for the root.")
      .def(
          "children", [](const Tree& t, std::int64_t i) { return owned_ids(t.children(i)); },
          "i"_a, "Children of vertex i, ascending ids.")
      .def(
          "goal_ids",
          [](const Tree& t) { return owned_ids(std::vector<std::int64_t>(t.goals())); },
          "Solution vertices (goal leaves and marked vertices), ascending ids.")
      .def("mark_solution", &Tree::mark_solution, "i"_a,
           "Make vertex i a solution too (it stays in the neighbour index).")
      .def("best_goal", &Tree::best_goal, "The cheapest goal leaf (lowest id on ties); -1 without one.")
      .def(
          "states",
          [](const Tree& t) {
            return shared_view(t.states(),
                               {static_cast<std::size_t>(t.size()), static_cast<std::size_t>(t.state_dim())});
          },
          "Read-only (n, state_dim) view of the vertex states.")
      .def(
          "parents", [](const Tree& t) { return shared_view(t.parents(), {static_cast<std::size_t>(t.size())}); },
          "Read-only (n,) view of the parent ids (-1 for the root).")
      .def(
          "costs", [](const Tree& t) { return shared_view(t.costs(), {static_cast<std::size_t>(t.size())}); },
          "Read-only (n,) view of the costs-to-come.")
      .def(
          "arcs", [](const Tree& t) { return shared_view(t.arcs(), {static_cast<std::size_t>(t.size())}); },
          "Read-only (n,) view of the edge arc lengths (0 for the root).")
      .def(
          "times", [](const Tree& t) { return shared_view(t.times(), {static_cast<std::size_t>(t.size())}); },
          "Read-only (n,) view of the arrival times: the root's 0, a child's its parent's plus its edge's "
          "durations summed one by one (np.cumsum along a path, bit for bit).")
      .def(
          "time",
          [](const Tree& t, std::int64_t i) {
            if (i < 0 || i >= t.size()) throw std::out_of_range("vertex " + std::to_string(i) + " out of range");
            return t.time(i);
          },
          "i"_a, "Vertex i's arrival time.")
      .def_prop_rw("cost_is_time", &Tree::cost_is_time, &Tree::set_cost_is_time,
                   "Whether every cost is the vertex's arrival time (a planner with cost arrival_time sets it).")
      .def(
          "subtree",
          [](const Tree& t, std::int64_t i) {
            std::vector<std::int64_t> ids;
            t.subtree(i, t.size() + 1, ids);
            return owned_ids(std::move(ids));
          },
          "i"_a, "Vertex i's subtree: i first, then parents before children (breadth first).")
      .def(
          "goal_mask", [](const Tree& t) { return shared_view(t.goal_flags(), {static_cast<std::size_t>(t.size())}); },
          "Read-only (n,) view of the goal-leaf flags.")
      .def_prop_ro("pool_rows", &Tree::pool_rows, "Steps (control rows) in the edge pool, abandoned ones included.")
      .def_prop_ro("live_pool_rows", &Tree::live_pool_rows, "Steps (control rows) of the current edges.")
      .def_prop_ro("kept_state_rows", &Tree::kept_state_rows,
                   "States the current edges keep because re-integration would not reproduce them.")
      .def_prop_ro("pool_bytes", &Tree::pool_bytes,
                   "Bytes of the edge pool's elements (abandoned rows included, spare capacity not).")
      .def_prop_ro("has_integrator", [](const Tree& t) { return t.integrator() != nullptr; },
                   "Whether a planner registered its robot's step function (edges are then compact).");
}
