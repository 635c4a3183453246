// Bindings of the scene's free-space checks: NativeScene2D / NativeScene3D, a
// BuiltinScene<D> built from the same rows (and motions) as the steering
// objects (make_scene<D>) answering Scene::point_free / segment_free over every
// barrier, no culling, and for moving obstacles point_free_at / segment_free_at
// (the time-less forms refuse a scene with motions). Arrays in, arrays out,
// plus one-point forms for OMPL's per-state callbacks.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/array.h>

#include <cstddef>
#include <stdexcept>

#include "bind_scene.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using In1 = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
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
      .def(
          "__init__",
          [](S* self, const nb::dict& rows, nb::handle motions) { new (self) S(cbf::make_scene<D>(rows, motions)); },
          "rows"_a, "motions"_a = nb::none())
      .def_prop_ro_static("dim", [](nb::handle) { return D; })
      .def_prop_ro("is_moving", &S::has_motion, "Whether any barrier has a motion (then ask the *_at forms).")
      .def(
          "is_free_at",
          [](const S& self, const In2& points, const In1& times) {
            if (points.shape(1) != D || times.shape(0) != points.shape(0))
              throw std::invalid_argument("points must have shape (N, D) and times (N,)");
            auto out = bool_array(points.shape(0));
            for (std::size_t i = 0; i < points.shape(0); ++i)
              out.data()[i] = self.point_free_at(row<D>(points, i), times(i));
            return out;
          },
          "points"_a, "times"_a, "Whether each point (N, D) is admissible at its time (N,) for every barrier.")
      .def("point_free_at", &S::point_free_at, "p"_a, "t"_a,
           "Whether the point p (D floats) is admissible at time t for every barrier (moving ones at p - o(t)).")
      .def(
          "segments_free_at",
          [](const S& self, const In2& p0, const In1& t0, const In2& p1, const In1& t1) {
            const std::size_t n = p0.shape(0);
            if (p0.shape(1) != D || p1.shape(1) != D || p1.shape(0) != n || t0.shape(0) != n || t1.shape(0) != n)
              throw std::invalid_argument("p0 and p1 must have shape (N, D), t0 and t1 shape (N,)");
            auto out = bool_array(n);
            for (std::size_t i = 0; i < n; ++i)
              out.data()[i] = self.segment_free_at(row<D>(p0, i), t0(i), row<D>(p1, i), t1(i));
            return out;
          },
          "p0"_a, "t0"_a, "p1"_a, "t1"_a, "segment_free_at of N space-time segments.")
      .def("segment_free_at", &S::segment_free_at, "p0"_a, "t0"_a, "p1"_a, "t1"_a,
           "Whether the straight space-time segment (p0, t0) -> (p1, t1), linear in time, is admissible for every "
           "barrier: exact (moving ones on the relative chord, split at their knots).")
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
