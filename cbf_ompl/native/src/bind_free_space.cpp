// The free-space query of the stock planners' OMPL edge: is a point, or a whole
// straight segment of the reference point, free? The validity checker and the
// exact motion validator ask it millions of times; in numpy one segment across
// every shape costs milliseconds, here microseconds. Generic over the
// registry's shapes (BuiltinScene's slots) and the dimension: a point is free
// when every barrier is admissible there (obstacles h > STRICT_FLOOR, bounds
// h >= 0), a segment when every barrier is admissible at both ends and at its
// exact (or certified lower-bound) segment minimum, the same tests as
// BarrierSet.is_safe / segment_is_safe (cbf_ompl/geometry/barriers/barrier_set.py).
#include <nanobind/nanobind.h>
#include <nanobind/stl/array.h>

#include <array>
#include <string>

#include "bind_scene.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace cbf {

template <int D>
struct FreeSpace {
  BuiltinScene<D> scene;

  explicit FreeSpace(const nb::dict& rows) : scene(make_scene<D>(rows)) {}

  bool point_free(const Vec<D>& p) {
    return scene.all_of([&](auto& slot) {
      for (const auto& s : slot.all)
        if (!s.admissible(s.value(p))) return false;
      return true;
    });
  }

  bool segment_free(const Vec<D>& a, const Vec<D>& b) {
    return scene.all_of([&](auto& slot) {
      for (const auto& s : slot.all) {
        const double h0 = s.value(a), h1 = s.value(b);
        if (!s.admissible(h0) || !s.admissible(h1) || !s.admissible(s.segment_min(a, b, h0, h1))) return false;
      }
      return true;
    });
  }
};

template <int D>
void bind_free_space_dim(nb::module_& m, const char* name) {
  nb::class_<FreeSpace<D>>(m, name,
                           "Point and segment free-space queries over a scene's barrier rows "
                           "({slot name: (K, P) rows}, as the steering takes them).")
      .def(nb::init<const nb::dict&>(), "rows"_a)
      .def("point_free", &FreeSpace<D>::point_free, "p"_a, "Whether the point is free (every barrier admissible).")
      .def("segment_free", &FreeSpace<D>::segment_free, "p0"_a, "p1"_a,
           "Whether the whole straight segment p0 -> p1 is free (ends and segment minimum admissible).");
}

}  // namespace cbf

void bind_free_space(nb::module_& m) {
  cbf::bind_free_space_dim<2>(m, "FreeSpace");
  cbf::bind_free_space_dim<3>(m, "FreeSpace3D");
}
