// Informed sampling for the path-length objective (Gammell, Srinivasa and
// Barfoot, "Informed RRT*", IROS 2014; "Batch Informed Trees", 2015/2018).
//
// The edge cost is the arc length of the reference point p(q) (its leading D
// state components, D = 2 or 3). Let a be the root's reference point, g the
// goal centre, r >= 0 the goal radius the iterations test (a goal state has
// |p - g| <= r) and c the cost of the best solution. A path through a state
// whose reference point is x and ending at a goal state with reference point
// e costs at least
//     |x - a| + |x - e|                 (an arc is no shorter than its chord)
//  >= |x - a| + |x - g| - |e - g|       (triangle inequality)
//  >= |x - a| + |x - g| - r.
// So only points with |x - a| + |x - g| <= c + r can lie on a path cheaper
// than c: the informed set is the prolate hyperspheroid with foci a and g and
// transverse diameter c + r. This is admissible (it contains every point of
// every better path) in any dimension. Subtracting r instead (c - r) would
// not be: a path ending on the near side of the goal ball would be cut off.
// Since every solution has c >= |a - e| >= |a - g| - r, the transverse
// diameter is never below the focal distance (rounding is clamped).
//
// The set is intersected with the sample box by rejection, in whichever
// direction wastes fewer draws: when the hyperspheroid's volume is below the
// box's, draw uniformly in the hyperspheroid and reject points outside the
// box; otherwise draw uniformly in the box and reject points outside the
// hyperspheroid. Either way an accepted point is uniform on the intersection
// (rejection from a uniform law on a superset). After INFORMED_TRIES
// rejections the draw gives up and the caller falls back to a uniform sample.
#pragma once
#include <algorithm>
#include <array>
#include <cmath>

#include "plan/rng.hpp"
#include "steer/linalg.hpp"

namespace cbf {

// Rejection draws before an informed draw gives up (the acceptance rate is at
// least the intersection's share of the smaller of the two sets; a goal in a
// box corner gives about 1/4 and a failure chance of (3/4)^100 ~ 3e-13).
constexpr int INFORMED_TRIES = 100;

// The prolate hyperspheroid {x : |x - f1| + |x - f2| <= transverse}.
template <int D>
struct ProlateHyperspheroid {
  Vec<D> f1{}, f2{}, centre{};
  // Orthonormal frame: frame[0] along f2 - f1, the others completing it.
  std::array<Vec<D>, D> frame{};
  double transverse = 0.0;  // the major axis' length (the cost bound)
  double conjugate = 0.0;   // the minor axes' length, sqrt(transverse^2 - focal distance^2)

  ProlateHyperspheroid(const Vec<D>& a, const Vec<D>& b, double transverse_diameter) : f1(a), f2(b) {
    Vec<D> u = sub<D>(b, a);
    const double dist = norm<D>(u);
    transverse = std::fmax(transverse_diameter, dist);
    conjugate = std::sqrt(std::fmax(0.0, transverse * transverse - dist * dist));
    for (int i = 0; i < D; ++i) centre[i] = 0.5 * (a[i] + b[i]);
    if (dist > 0.0) {
      for (int i = 0; i < D; ++i) u[i] /= dist;
    } else {
      u = Vec<D>{};
      u[0] = 1.0;  // a sphere: any axis will do
    }
    frame[0] = u;
    if constexpr (D == 2) {
      frame[1] = Vec<D>{-u[1], u[0]};
    } else {
      // Gram-Schmidt on the coordinate axis least aligned with u, then the cross product.
      int k = 0;
      for (int i = 1; i < D; ++i)
        if (std::fabs(u[i]) < std::fabs(u[k])) k = i;
      Vec<D> e{};
      e[k] = 1.0;
      const double p = dot<D>(e, u);
      for (int i = 0; i < D; ++i) e[i] -= p * u[i];
      const double n = norm<D>(e);
      for (int i = 0; i < D; ++i) e[i] /= n;
      frame[1] = e;
      frame[2] = Vec<D>{u[1] * e[2] - u[2] * e[1], u[2] * e[0] - u[0] * e[2], u[0] * e[1] - u[1] * e[0]};
    }
  }

  // Whether x is in the set (the defining inequality itself).
  bool contains(const Vec<D>& x) const { return norm<D>(sub<D>(x, f1)) + norm<D>(sub<D>(x, f2)) <= transverse; }

  // Lebesgue measure: the unit ball's times the semi-axes' product.
  double volume() const {
    const double unit = D == 2 ? kPi : 4.0 / 3.0 * kPi;
    return unit * 0.5 * transverse * std::pow(0.5 * conjugate, D - 1);
  }

  // Uniform in the set: a uniform point of the unit ball, scaled by the
  // semi-axes and rotated into the frame (a linear map keeps uniformity).
  Vec<D> draw(Rng& rng) const {
    Vec<D> b{};
    if constexpr (D == 2) {
      // The radius by the square root, then the angle (as the goal disc's draw).
      const double rad = std::sqrt(rng.uniform());
      const double ang = rng.uniform(-kPi, kPi);
      b = Vec<D>{rad * std::cos(ang), rad * std::sin(ang)};
    } else {
      double n2;
      do {  // from the bounding cube (as the goal ball's draw)
        n2 = 0.0;
        for (int i = 0; i < D; ++i) {
          b[i] = rng.uniform(-1.0, 1.0);
          n2 += b[i] * b[i];
        }
      } while (n2 > 1.0);
    }
    Vec<D> x = centre;
    for (int k = 0; k < D; ++k) {
      const double s = (k == 0 ? 0.5 * transverse : 0.5 * conjugate) * b[k];
      for (int i = 0; i < D; ++i) x[i] += s * frame[k][i];
    }
    return x;
  }
};

// A point uniform on the hyperspheroid within the box [low, high) (its
// leading D entries); false after INFORMED_TRIES rejected draws (x is then
// unspecified).
template <int D>
bool informed_point(Rng& rng, const ProlateHyperspheroid<D>& set, const double* low, const double* high, Vec<D>& x) {
  double box = 1.0;
  for (int i = 0; i < D; ++i) box *= std::fmax(0.0, high[i] - low[i]);
  const bool from_set = set.volume() < box;
  for (int t = 0; t < INFORMED_TRIES; ++t) {
    if (from_set) {
      x = set.draw(rng);
      bool inside = true;
      for (int i = 0; i < D; ++i) inside &= x[i] >= low[i] && x[i] < high[i];
      if (inside) return true;
    } else {
      for (int i = 0; i < D; ++i) x[i] = rng.uniform(low[i], high[i]);
      if (set.contains(x)) return true;
    }
  }
  return false;
}

}  // namespace cbf
