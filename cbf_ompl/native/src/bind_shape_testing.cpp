// Test hooks of the shape headers (the `_testing` submodule): evaluate a
// shape's rows at given points exactly as the steering gate does, so the tests
// can compare each header with its numpy reference (cbf_ompl/geometry/shapes/).
// Generic over the registry's shapes (BuiltinScene's slots): no shape-specific code.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>

#include <stdexcept>
#include <string>
#include <vector>

#include <type_traits>

#include "shapes/registry.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using In1 = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using In2 = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
using Out = nb::ndarray<nb::numpy, double>;

Out new_array(std::initializer_list<size_t> shape) {
  size_t n = 1;
  for (size_t s : shape) n *= s;
  double* data = new double[n > 0 ? n : 1]();
  nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<double*>(p); });
  std::vector<size_t> dims(shape);
  return Out(data, dims.size(), dims.data(), owner);
}

template <int D>
cbf::Vec<D> point(const In2& a, size_t i) {
  cbf::Vec<D> v{};
  for (int j = 0; j < D; ++j) v[j] = a(i, j);
  return v;
}

// Per row k and point pair i: value and gradient at p0, value at p1,
// hvv(p0, p1 - p0), segment_min and tube_lower_bound (dev[i]), may_matter
// (reach[i] with the given culling constants), and each row's cull box.
template <class S, int D>
nb::dict evaluate(const In2& rows, const In2& p0, const In2& p1, const In1& dev, const In1& reach, double c_h,
                  double c_g, double margin) {
  const size_t K = rows.shape(0), N = p0.shape(0);
  if (static_cast<int>(rows.shape(1)) != S::row_size())
    throw std::invalid_argument("rows have " + std::to_string(rows.shape(1)) + " columns, the shape reads " +
                                std::to_string(S::row_size()));
  if (p0.shape(1) != D || p1.shape(1) != D || p1.shape(0) != N || dev.shape(0) != N || reach.shape(0) != N)
    throw std::invalid_argument("points must be (N, D) pairs with (N,) deviations and reaches");
  auto h0 = new_array({N, K}), h1 = new_array({N, K}), hvv = new_array({N, K}), seg = new_array({N, K});
  auto tube = new_array({N, K}), keep = new_array({N, K}), grad = new_array({N, K, size_t(D)});
  auto boxes = new_array({K, 2, size_t(D)});
  for (size_t k = 0; k < K; ++k) {
    S s = S::from_row(rows.data() + k * rows.shape(1));
    s.prepare_cull(c_h, c_g, margin);
    cbf::Vec<D> lo{}, hi{};
    const bool bounded = s.cull_box(lo, hi);
    for (int j = 0; j < D; ++j) {
      boxes.data()[(k * 2) * D + j] = bounded ? lo[j] : -INFINITY;
      boxes.data()[(k * 2 + 1) * D + j] = bounded ? hi[j] : INFINITY;
    }
    for (size_t i = 0; i < N; ++i) {
      const cbf::Vec<D> a = point<D>(p0, i), b = point<D>(p1, i);
      const double va = s.value(a), vb = s.value(b);
      const cbf::Vec<D> g = s.gradient(a);
      const size_t at = i * K + k;
      h0.data()[at] = va;
      h1.data()[at] = vb;
      for (int j = 0; j < D; ++j) grad.data()[at * D + j] = g[j];
      hvv.data()[at] = s.hvv(a, cbf::sub<D>(b, a));
      seg.data()[at] = s.segment_min(a, b, va, vb);
      tube.data()[at] = s.tube_lower_bound(a, b, va, vb, g, cbf::norm<D>(cbf::sub<D>(b, a)), dev(i));
      keep.data()[at] = s.may_matter(a, reach(i), c_h, c_g, margin) ? 1.0 : 0.0;
    }
  }
  nb::dict out;
  out["value"] = h0;
  out["value1"] = h1;
  out["gradient"] = grad;
  out["hvv"] = hvv;
  out["segment_min"] = seg;
  out["tube"] = tube;
  out["may_matter"] = keep;
  out["cull_box"] = boxes;
  return out;
}

// The registered shape named `name` in D dimensions.
template <int D>
nb::dict dispatch(const std::string& name, const In2& rows, const In2& p0, const In2& p1, const In1& dev,
                  const In1& reach, double c_h, double c_g, double margin) {
  cbf::BuiltinScene<D> scene;
  nb::dict out;
  bool found = false;
  scene.each([&](auto& slot) {
    using S = typename std::decay_t<decltype(slot)>::Shape;
    if (found || name != S::name) return;
    out = evaluate<S, D>(rows, p0, p1, dev, reach, c_h, c_g, margin);
    found = true;
  });
  if (!found) throw std::invalid_argument("no shape slot named '" + name + "'");
  return out;
}

}  // namespace

void bind_shape_testing(nb::module_& t) {
  t.def(
      "shape_eval",
      [](const std::string& name, int dim, const In2& rows, const In2& p0, const In2& p1, const In1& dev,
         const In1& reach, double c_h, double c_g, double margin) {
        if (dim == 2) return dispatch<2>(name, rows, p0, p1, dev, reach, c_h, c_g, margin);
        if (dim == 3) return dispatch<3>(name, rows, p0, p1, dev, reach, c_h, c_g, margin);
        throw std::invalid_argument("dim must be 2 or 3");
      },
      "name"_a, "dim"_a, "rows"_a, "p0"_a, "p1"_a, "deviation"_a, "reach"_a, "c_h"_a = 1.0, "c_g"_a = 1.0,
      "margin"_a = 0.0,
      "Evaluate the shape header `name` in `dim` dimensions on its native rows at point pairs (test hook).");
}
