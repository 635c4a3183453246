// nanobind entry point of the native core: only bindings live here. Test
// hooks go into the `_testing` submodule (cbf_ompl.native._core._testing),
// never onto the public classes.
#include <nanobind/nanobind.h>

#include <cstdint>

#include "plan/planner.hpp"
#include "steer/status.hpp"

namespace nb = nanobind;

void bind_steering(nb::module_& m, nb::module_& testing);
void bind_tree(nb::module_& m);
void bind_planner(nb::module_& m);
void bind_cross_entropy(nb::module_& m, nb::module_& testing);
void bind_shape_testing(nb::module_& t);
void bind_scene(nb::module_& m);

NB_MODULE(_core, m) {
  m.doc() = "cbf-ompl native planning core";
  m.attr("ABI_VERSION") = 1;
  nb::module_ testing = m.def_submodule("_testing", "Test hooks of the native core (not a public interface).");
  bind_steering(m, testing);
  bind_tree(m);
  bind_planner(m);
  bind_cross_entropy(m, testing);
  bind_shape_testing(testing);
  bind_scene(m);
  // The constants and formulas Python shares with the core: Python reads
  // these and never re-defines them (COST_EPS and STRICT_FLOOR are set by
  // bind_planner and bind_steering).
  m.attr("BARRIER_HOLD") = cbf::BARRIER_HOLD;
  m.attr("FEAS_TOL") = cbf::FEAS_TOL;
  m.attr("SLOWER_CONNECTIONS") = cbf::SLOWER_CONNECTIONS;
  m.def("near_radius", &cbf::near_radius, nb::arg("num_vertices"), nb::arg("dimension"), nb::arg("rewire_factor"),
        nb::arg("max_radius"), "RRT*'s shrinking near radius min(lambda (log n / n)^(1/(d+1)), eta), n counted as >= 2.");
}
