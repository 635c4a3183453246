// nanobind entry point of the native core: only bindings live here.
#include <nanobind/nanobind.h>

namespace nb = nanobind;

void bind_steering(nb::module_& m);
void bind_tree(nb::module_& m);
void bind_planner(nb::module_& m);
void bind_shape_testing(nb::module_& t);
void bind_scene(nb::module_& m);

NB_MODULE(_core, m) {
  m.doc() = "cbf-ompl native planning core";
  m.attr("ABI_VERSION") = 1;
  bind_steering(m);
  bind_tree(m);
  bind_planner(m);
  nb::module_ testing = m.def_submodule("_testing", "Test hooks of the native core (not a public API).");
  bind_shape_testing(testing);
  bind_scene(m);
}
