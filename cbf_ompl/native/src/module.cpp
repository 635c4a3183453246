// nanobind entry point of the native core: only bindings live here. Test
// hooks go into the `_testing` submodule (cbf_ompl.native._core._testing),
// never onto the public classes.
#include <nanobind/nanobind.h>

namespace nb = nanobind;

void bind_steering(nb::module_& m, nb::module_& testing);
void bind_tree(nb::module_& m);
void bind_planner(nb::module_& m);
void bind_shape_testing(nb::module_& t);

NB_MODULE(_core, m) {
  m.doc() = "cbf-ompl native planning core";
  m.attr("ABI_VERSION") = 1;
  nb::module_ testing = m.def_submodule("_testing", "Test hooks of the native core (not a public interface).");
  bind_steering(m, testing);
  bind_tree(m);
  bind_planner(m);
  bind_shape_testing(testing);
}
