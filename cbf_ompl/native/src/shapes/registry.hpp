// The shapes the core knows, registered once. The order of the list is the
// slot order: the order of the barrier rows in the QP, of SHAPE_SLOTS and of
// the Python registry (cbf_ompl/geometry/shapes/__init__.py). The bounds'
// half-planes stay last.
//
// Adding a shape: its header shapes/<name>.hpp (a `template <int D> struct X`
// with the members of Ellipse<D>, `name`, `row_size()` and `from_row`), its
// include below, and its entry in BuiltinScene (before HalfPlane).
#pragma once
#include "shapes/box.hpp"
#include "shapes/cylinder.hpp"
#include "shapes/ellipse.hpp"
#include "shapes/half_plane.hpp"
#include "steer/scene.hpp"

namespace cbf {

template <int D>
using BuiltinScene = Scene<D, Ellipse, Box, Cylinder, HalfPlane>;

}  // namespace cbf
