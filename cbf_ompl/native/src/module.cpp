// nanobind entry point of the native core: only bindings live here.
#include <nanobind/nanobind.h>

namespace nb = nanobind;

void bind_steering(nb::module_& m);
void bind_tree(nb::module_& m);
void bind_planner(nb::module_& m);
void bind_scene(nb::module_& m);

NB_MODULE(_core, m) {
  m.doc() = "cbf-ompl native planning core";
  m.attr("ABI_VERSION") = 1;
  bind_steering(m);
  bind_tree(m);
  bind_planner(m);
  bind_scene(m);
}
