// The core's scene from the Python side's rows: {native shape name: (K, P) array},
// one row per barrier in the layout of that shape's from_row. Shared by the
// steering bindings of every robot and dimension.
#pragma once
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <cstddef>
#include <stdexcept>
#include <string>
#include <type_traits>

#include "shapes/registry.hpp"

namespace cbf {

namespace nb = nanobind;

template <int D>
BuiltinScene<D> make_scene(const nb::dict& rows) {
  using Rows = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
  BuiltinScene<D> scene;
  std::size_t used = 0;
  scene.each([&](auto& slot) {
    using S = typename std::decay_t<decltype(slot)>::Shape;
    if (!rows.contains(S::name)) return;
    ++used;
    Rows a;
    if (!nb::try_cast(rows[S::name], a))
      throw std::invalid_argument(std::string("rows['") + S::name + "'] must be a C-contiguous float64 (K, P) array");
    const std::size_t K = a.shape(0);
    if (K == 0) return;
    const int P = S::row_size();  // throws for a dimension the shape has none of
    if (a.shape(1) != static_cast<std::size_t>(P))
      throw std::invalid_argument(std::string("rows['") + S::name + "'] must have " + std::to_string(P) +
                                  " columns in " + std::to_string(D) + "-D, got " + std::to_string(a.shape(1)));
    slot.all.reserve(K);
    for (std::size_t k = 0; k < K; ++k) slot.all.push_back(S::from_row(a.data() + k * a.shape(1)));
  });
  if (used != rows.size()) throw std::invalid_argument("rows has a key that is not a shape slot (see SHAPE_SLOTS)");
  return scene;
}

}  // namespace cbf
