// The barriers of a scene, grouped by shape, and the per-call culled subset.
// A shape is a type with value / gradient / hvv / tube_lower_bound /
// admissible / may_matter (shapes/*.hpp); the scene is a tuple of one slot per
// shape type. The shapes the core knows are listed once, in shapes/registry.hpp.
#pragma once
#include <algorithm>
#include <array>
#include <cmath>
#include <tuple>
#include <vector>

#include "steer/linalg.hpp"
#include "steer/shape_grid.hpp"

namespace cbf {

template <class S, int D>
struct Slot {
  using Shape = S;
  std::vector<S> all;
  std::vector<int> active;     // indices into `all` that matter for the current call
  std::vector<double> h, h1;   // values at the current and the candidate state (per active)
  std::vector<Vec<D>> g;       // gradients at the current state (per active)
  ShapeGrid<D> grid;           // over `all`, built by Scene::prepare_cull
};

template <int D, template <int> class... Shapes>
struct Scene {
  std::tuple<Slot<Shapes<D>, D>...> slots;
  static constexpr int dim = D;

  // The shapes' names (their rows' keys) in slot order: SHAPE_SLOTS.
  static std::array<const char*, sizeof...(Shapes)> slot_names() { return {Shapes<D>::name...}; }

  template <class F>
  void each(F&& f) {
    std::apply([&](auto&... s) { (f(s), ...); }, slots);
  }
  // f(slot) for every slot until one returns false.
  template <class F>
  bool all_of(F&& f) {
    return std::apply([&](auto&... s) { return (f(s) && ...); }, slots);
  }
  template <class S>
  std::vector<S>& shapes() {
    return std::get<Slot<S, D>>(slots).all;
  }

  void prepare_cull(double c_h, double c_g, double margin) {
    each([&](auto& slot) {
      for (auto& s : slot.all) s.prepare_cull(c_h, c_g, margin);
      slot.grid.build(slot.all);
    });
  }
  // Keep the barriers that may matter within `reach` of p0 (all of them if reach
  // is not finite), in ascending index order. The grid only narrows the shapes
  // asked; may_matter decides, so brute_force (every shape asked; for tests)
  // keeps the same set.
  void cull(const Vec<D>& p0, double reach, bool enabled, double c_h, double c_g, double margin,
            bool brute_force = false) {
    const bool use = enabled && std::isfinite(reach) && reach >= 0.0;
    const double R = reach * (1.0 + 1e-9) + 1e-9;
    each([&](auto& slot) {
      slot.active.clear();
      const auto keep = [&](int i) {
        if (slot.all[i].may_matter(p0, R, c_h, c_g, margin)) slot.active.push_back(i);
      };
      if (use && !brute_force && slot.grid.visit(p0, R, keep)) {
        std::sort(slot.active.begin(), slot.active.end());  // the linear scan's order: the QP's row order
      } else {
        for (int i = 0; i < static_cast<int>(slot.all.size()); ++i)
          if (!use || slot.all[i].may_matter(p0, R, c_h, c_g, margin)) slot.active.push_back(i);
      }
      const size_t n = slot.active.size();
      slot.h.resize(n);
      slot.h1.resize(n);
      slot.g.resize(n);
    });
  }
  // Values at p into h; whether p is admissible for every active barrier.
  bool values(const Vec<D>& p) {
    return all_of([&](auto& slot) {
      bool ok = true;
      for (size_t k = 0; k < slot.active.size(); ++k) {
        slot.h[k] = slot.all[slot.active[k]].value(p);
        ok &= slot.all[slot.active[k]].admissible(slot.h[k]);
      }
      return ok;
    });
  }
  void gradients(const Vec<D>& p) {
    each([&](auto& slot) {
      for (size_t k = 0; k < slot.active.size(); ++k) slot.g[k] = slot.all[slot.active[k]].gradient(p);
    });
  }
  void accept() {
    each([&](auto& slot) { slot.h.swap(slot.h1); });
  }

  // Free-space questions over every barrier (no culling): what OMPL's validity
  // checker and motion validator ask, with the arithmetic the steering gate uses.
  template <class F>
  bool all_shapes(F&& f) const {
    return std::apply([&](const auto&... s) { return (all_in(s.all, f) && ...); }, slots);
  }
  // Whether p is admissible for every barrier (NaN never is).
  bool point_free(const Vec<D>& p) const {
    return all_shapes([&](const auto& s) { return s.admissible(s.value(p)); });
  }
  // Whether the whole straight segment p0 -> p1 is admissible for every barrier:
  // both ends and the exact segment minimum.
  bool segment_free(const Vec<D>& p0, const Vec<D>& p1) const {
    return all_shapes([&](const auto& s) {
      const double h0 = s.value(p0), h1 = s.value(p1);
      return s.admissible(h0) && s.admissible(h1) && s.admissible(s.segment_min(p0, p1, h0, h1));
    });
  }

 private:
  template <class V, class F>
  static bool all_in(const V& shapes, F& f) {
    for (const auto& s : shapes)
      if (!f(s)) return false;
    return true;
  }
};

}  // namespace cbf
