// The core's scene from the Python side's rows: {native shape name: (K, P) array},
// one row per barrier in the layout of that shape's from_row, and the motions
// of its moving obstacles: None (all static) or {native shape name: [(k,
// motion row), ...]}, k the barrier's row index in rows[name] and the motion
// row Motion.native_row()'s layout (steer/motion.hpp). Shared by the steering
// bindings of every robot and dimension and by NativeScene2D / 3D
// (cbf_ompl/geometry/native_scene.py builds both from a Scene).
#pragma once
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <cstddef>
#include <cstring>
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

// Give the scene's shapes their motions (the layout above); None: all static.
template <int D>
void add_motions(BuiltinScene<D>& scene, const nb::handle& motions) {
  using Row1 = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
  if (motions.is_none()) return;
  nb::dict d;
  if (!nb::try_cast(motions, d))
    throw std::invalid_argument("motions must be None or a dict {shape slot name: [(row index, motion row), ...]}");
  std::size_t used = 0;
  scene.each([&](auto& slot) {
    using S = typename std::decay_t<decltype(slot)>::Shape;
    if (!d.contains(S::name)) return;
    ++used;
    if (std::strcmp(S::name, "half_plane") == 0)
      throw std::invalid_argument("motions['half_plane']: the bounds do not move");
    const std::string key = std::string("motions['") + S::name + "']";
    for (nb::handle item : nb::iter(d[S::name])) {
      nb::tuple pair;
      if (!nb::try_cast(item, pair) || pair.size() != 2)
        throw std::invalid_argument(key + " must hold (row index, motion row) pairs");
      int index = 0;
      Row1 row;
      if (!nb::try_cast(pair[0], index) || !nb::try_cast(pair[1], row))
        throw std::invalid_argument(key + ": a pair must be (int, C-contiguous float64 1-D array)");
      slot.set_motion(index, Motion<D>::from_row(row.data(), row.shape(0)));
    }
  });
  if (used != d.size()) throw std::invalid_argument("motions has a key that is not a shape slot (see SHAPE_SLOTS)");
}

template <int D>
BuiltinScene<D> make_scene(const nb::dict& rows, const nb::handle& motions) {
  BuiltinScene<D> scene = make_scene<D>(rows);
  add_motions<D>(scene, motions);
  return scene;
}

}  // namespace cbf
