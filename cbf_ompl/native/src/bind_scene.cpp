// Bindings of the scene's free-space checks: NativeScene2D / NativeScene3D, a
// BuiltinScene<D> built from the same rows as the steering objects (make_scene<D>)
// answering Scene::point_free / segment_free over every barrier, no culling.
// Arrays in, arrays out, plus one-point forms for OMPL's per-state callbacks.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/array.h>

#include <cstddef>
#include <stdexcept>

#include "bind_scene.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using In2 = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;

nb::ndarray<nb::numpy, bool> bool_array(std::size_t n) {
  bool* data = new bool[n > 0 ? n : 1]();
  nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<bool*>(p); });
  return nb::ndarray<nb::numpy, bool>(data, {n}, owner);
}

template <int D>
cbf::Vec<D> row(const In2& a, std::size_t i) {
  cbf::Vec<D> v{};
  for (int j = 0; j < D; ++j) v[j] = a(i, j);
  return v;
}

template <int D>
void bind_native_scene(nb::module_& m, const char* name) {
  using S = cbf::BuiltinScene<D>;
  nb::class_<S>(m, name)
      .def("__init__", [](S* self, const nb::dict& rows) { new (self) S(cbf::make_scene<D>(rows)); }, "rows"_a)
      .def_prop_ro_static("dim", [](nb::handle) { return D; })
      .def(
          "is_free",
          [](const S& self, const In2& points) {
            if (points.shape(1) != D) throw std::invalid_argument("points must have shape (N, D)");
            auto out = bool_array(points.shape(0));
            for (std::size_t i = 0; i < points.shape(0); ++i) out.data()[i] = self.point_free(row<D>(points, i));
            return out;
          },
          "points"_a, "Whether each point (N, D) is admissible for every barrier.")
      .def(
          "segment_free",
          [](const S& self, const In2& p0, const In2& p1) {
            if (p0.shape(1) != D || p1.shape(1) != D || p0.shape(0) != p1.shape(0))
              throw std::invalid_argument("p0 and p1 must both have shape (N, D)");
            auto out = bool_array(p0.shape(0));
            for (std::size_t i = 0; i < p0.shape(0); ++i)
              out.data()[i] = self.segment_free(row<D>(p0, i), row<D>(p1, i));
            return out;
          },
          "p0"_a, "p1"_a, "Whether each whole segment p0[i] -> p1[i] is admissible for every barrier.")
      .def("point_free", &S::point_free, "p"_a, "is_free of one point (D floats).")
      .def("segment_free_one", &S::segment_free, "p0"_a, "p1"_a, "segment_free of one segment.");
}

}  // namespace

void bind_scene(nb::module_& m) {
  bind_native_scene<2>(m, "NativeScene2D");
  bind_native_scene<3>(m, "NativeScene3D");
}
