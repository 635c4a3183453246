// The barriers of a scene, grouped by shape, and the per-call culled subset.
// A shape is a type with value / gradient / hvv / tube_lower_bound /
// admissible / may_matter (shapes/*.hpp); the scene is a tuple of one slot per
// shape type. The shapes the core knows are listed once, in shapes/registry.hpp.
//
// Moving obstacles (issue 25; steer/motion.hpp): a slot's shape i may move by
// motions[motion_of[i]]; its barrier at time t is the t = 0 shape evaluated at
// p - o(t). The scene's `time` is the time of the current state: values,
// gradients and the rows use it. A slot without motions (motion_of empty) runs
// exactly the static arithmetic, in the same order.
#pragma once
#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "steer/linalg.hpp"
#include "steer/motion.hpp"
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
  // Moving shapes: motions[m] moves shape moving[m] (ascending); motion_of[i]
  // is shape i's index into motions or -1, empty while the slot is static.
  std::vector<Motion<D>> motions;
  std::vector<int> moving, motion_of;

  bool has_motion() const { return !moving.empty(); }
  // Shape i's motion, or nullptr for a static one.
  const Motion<D>* motion(int i) const {
    if (moving.empty()) return nullptr;
    const int m = motion_of[static_cast<size_t>(i)];
    return m < 0 ? nullptr : &motions[static_cast<size_t>(m)];
  }
  // Give shape i (an index into `all`, each at most once) its motion.
  void set_motion(int i, Motion<D> m) {
    if (i < 0 || i >= static_cast<int>(all.size()))
      throw std::invalid_argument(std::string("motion of ") + S::name + " " + std::to_string(i) + ": no such shape (" +
                                  std::to_string(all.size()) + " in the slot)");
    if (motion_of.empty()) motion_of.assign(all.size(), -1);
    if (motion_of[static_cast<size_t>(i)] >= 0)
      throw std::invalid_argument(std::string("motion of ") + S::name + " " + std::to_string(i) + " given twice");
    motion_of[static_cast<size_t>(i)] = static_cast<int>(motions.size());
    motions.push_back(std::move(m));
    moving.insert(std::lower_bound(moving.begin(), moving.end(), i), i);
  }
};

// The value of shape s at p and time tau: s at p - o(tau) when it moves (m), else s at p.
template <class S, int D>
double value_at(const S& s, const Motion<D>* m, const typename Motion<D>::Point& p, double tau) {
  return m ? s.value(sub<D>(p, m->offset(tau))) : s.value(p);
}

// The robot's chord (p0, t0) -> (p1, t1) relative to an obstacle moving by m,
// split at m's knots strictly inside (t0, t1) (t0 <= t1): f(a, b, ha, hb, first)
// for each piece a -> b (relative positions; ha, hb the values of s there;
// `first` marks the piece that starts at p0) until f returns false. The chord
// point at a knot is p0 + ((tk - t0) / (t1 - t0)) (p1 - p0). ha of the first
// piece is h0 and hb of the last is h1 (the caller's values at the ends);
// inner values are computed here and must be admissible, else false.
template <class S, int D, class F>
bool relative_pieces(const S& s, const Motion<D>& m, const typename Motion<D>::Point& p0, double t0,
                     const typename Motion<D>::Point& p1, double t1, double h0, double h1, F&& f) {
  Vec<D> a = sub<D>(p0, m.offset(t0));
  double ha = h0;
  bool ok = true, first = true;
  if (t1 > t0) {
    const Vec<D> d = sub<D>(p1, p0);
    const double span = t1 - t0;
    m.knots_between(t0, t1, [&](double tk) {
      if (!ok) return;
      const double lam = (tk - t0) / span;
      Vec<D> c{};
      for (int i = 0; i < D; ++i) c[i] = p0[i] + lam * d[i];
      const Vec<D> b = sub<D>(c, m.offset(tk));
      const double hb = s.value(b);
      if (!s.admissible(hb) || !f(a, b, ha, hb, first)) {
        ok = false;
        return;
      }
      a = b;
      ha = hb;
      first = false;
    });
  }
  return ok && f(a, sub<D>(p1, m.offset(t1)), ha, h1, first);
}

template <int D, template <int> class... Shapes>
struct Scene {
  std::tuple<Slot<Shapes<D>, D>...> slots;
  static constexpr int dim = D;
  // The time of the current state [s] (moving shapes are evaluated there).
  double time = 0.0;

  // Whether any shape moves.
  bool has_motion() const {
    return std::apply([](const auto&... s) { return (s.has_motion() || ...); }, slots);
  }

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
  // keeps the same set. Moving shapes are always kept: the culling argument
  // (a row can be active only near its shape) does not hold for a row with
  // the obstacle's velocity term, and their number is small.
  void cull(const Vec<D>& p0, double reach, bool enabled, double c_h, double c_g, double margin,
            bool brute_force = false) {
    const bool use = enabled && std::isfinite(reach) && reach >= 0.0;
    const double R = reach * (1.0 + 1e-9) + 1e-9;
    each([&](auto& slot) {
      slot.active.clear();
      const bool mv = slot.has_motion();
      const auto keep = [&](int i) {
        if (mv && slot.motion_of[static_cast<size_t>(i)] >= 0) return;  // added below
        if (slot.all[i].may_matter(p0, R, c_h, c_g, margin)) slot.active.push_back(i);
      };
      if (use && !brute_force && slot.grid.visit(p0, R, keep)) {
        if (mv) slot.active.insert(slot.active.end(), slot.moving.begin(), slot.moving.end());
        std::sort(slot.active.begin(), slot.active.end());  // the linear scan's order: the QP's row order
      } else {
        for (int i = 0; i < static_cast<int>(slot.all.size()); ++i)
          if (!use || (mv && slot.motion_of[static_cast<size_t>(i)] >= 0) ||
              slot.all[i].may_matter(p0, R, c_h, c_g, margin))
            slot.active.push_back(i);
      }
      const size_t n = slot.active.size();
      slot.h.resize(n);
      slot.h1.resize(n);
      slot.g.resize(n);
    });
  }
  // Values at p (at `time`) into h; whether p is admissible for every active barrier.
  bool values(const Vec<D>& p) {
    return all_of([&](auto& slot) {
      bool ok = true;
      const bool mv = slot.has_motion();
      for (size_t k = 0; k < slot.active.size(); ++k) {
        const auto& s = slot.all[slot.active[k]];
        slot.h[k] = mv ? value_at(s, slot.motion(slot.active[k]), p, time) : s.value(p);
        ok &= s.admissible(slot.h[k]);
      }
      return ok;
    });
  }
  // Gradients at p (at `time`) into g.
  void gradients(const Vec<D>& p) {
    each([&](auto& slot) {
      const bool mv = slot.has_motion();
      for (size_t k = 0; k < slot.active.size(); ++k) {
        const auto& s = slot.all[slot.active[k]];
        const Motion<D>* m = mv ? slot.motion(slot.active[k]) : nullptr;
        slot.g[k] = m ? s.gradient(sub<D>(p, m->offset(time))) : s.gradient(p);
      }
    });
  }
  void accept() {
    each([&](auto& slot) { slot.h.swap(slot.h1); });
  }

  // Free-space questions over every barrier (no culling): what OMPL's validity
  // checker and motion validator ask, with the arithmetic the steering gate uses.
  // f(shape, motion or nullptr) for every shape until one returns false.
  template <class F>
  bool all_shapes(F&& f) const {
    return std::apply([&](const auto&... s) { return (all_in(s, f) && ...); }, slots);
  }
  // Whether p is admissible for every barrier (NaN never is). Time-less, so
  // refused for a scene with moving shapes (point_free_at).
  bool point_free(const Vec<D>& p) const {
    require_static("point_free", "point_free_at(p, t)");
    return all_shapes([&](const auto& s, const auto*) { return s.admissible(s.value(p)); });
  }
  // Whether the whole straight segment p0 -> p1 is admissible for every barrier:
  // both ends and the exact segment minimum. Refused for moving scenes (segment_free_at).
  bool segment_free(const Vec<D>& p0, const Vec<D>& p1) const {
    require_static("segment_free", "segment_free_at(p0, t0, p1, t1)");
    return all_shapes([&](const auto& s, const auto*) { return static_segment_free(s, p0, p1); });
  }
  // Whether p is admissible at time t for every barrier (moving shapes at p - o(t)).
  bool point_free_at(const Vec<D>& p, double t) const {
    if (std::isnan(t)) return false;
    return all_shapes([&](const auto& s, const Motion<D>* m) { return s.admissible(value_at(s, m, p, t)); });
  }
  // Whether the straight space-time segment (p0, t0) -> (p1, t1) (linear in
  // time) is admissible for every barrier: static shapes as segment_free;
  // moving ones on the relative chord split at their knots, both ends and the
  // exact minimum of every piece. The segment is a set, so t1 < t0 is the
  // same segment walked backwards.
  bool segment_free_at(const Vec<D>& p0, double t0, const Vec<D>& p1, double t1) const {
    if (std::isnan(t0) || std::isnan(t1)) return false;
    if (t1 < t0) return segment_free_at(p1, t1, p0, t0);
    return all_shapes([&](const auto& s, const Motion<D>* m) {
      if (!m) return static_segment_free(s, p0, p1);
      const double h0 = value_at(s, m, p0, t0), h1 = value_at(s, m, p1, t1);
      if (!s.admissible(h0) || !s.admissible(h1)) return false;
      return relative_pieces(s, *m, p0, t0, p1, t1, h0, h1,
                             [&](const Vec<D>& a, const Vec<D>& b, double ha, double hb, bool) {
                               return s.admissible(s.segment_min(a, b, ha, hb));
                             });
    });
  }

 private:
  template <class Sh>
  static bool static_segment_free(const Sh& s, const Vec<D>& p0, const Vec<D>& p1) {
    const double h0 = s.value(p0), h1 = s.value(p1);
    return s.admissible(h0) && s.admissible(h1) && s.admissible(s.segment_min(p0, p1, h0, h1));
  }
  void require_static(const char* what, const char* instead) const {
    if (has_motion())
      throw std::invalid_argument(std::string(what) + ": the scene has moving obstacles; ask " + instead +
                                  " (the time-less question would treat them as standing still)");
  }
  template <class SlotT, class F>
  static bool all_in(const SlotT& slot, F& f) {
    for (int i = 0; i < static_cast<int>(slot.all.size()); ++i)
      if (!f(slot.all[static_cast<size_t>(i)], slot.motion(i))) return false;
    return true;
  }
};

}  // namespace cbf
