// Stalled extensions: the rule that keeps the tree from filling with vertices
// pressed against walls (issue 24 item 7, narrow passages on maps).
//
// Measured on `office` and `warehouse` (unicycle, CBF-RRT*, benchmarks/maps.py
// diagnose): after 3 s, 91% of the tree's vertices lay within 0.15 m of a
// wall, and an exploratory steering from such a vertex towards a uniform
// sample moved its reference point by a median of 1e-14 m. Such a steering
// still ends with COMPLETED (the CBF-QP holds the robot at the barrier for the
// whole horizon), so the paper's rule added a new vertex on top of its parent,
// which then won the nearest-vertex query of every later sample behind the
// same wall, and paid the choose-parent and rewire rows of a dense cluster.
// Dropping an extension whose reference point moved less than min_extension
// leaves the tree as the paper's would be without those duplicates.
#pragma once
#include "steer/linalg.hpp"

namespace cbf {

// Whether an extension from `from` to `to` (reference points), sent towards
// `aim`, is held and not kept: |to - from| < min_extension and
// |to - from| < |aim - from| / 2. Never true for min_extension <= 0.
// The second condition (session 10): on `paper` the first alone dropped 95%
// of CBF-RRT*'s iterations once the tree was dense (samples within 5 cm of
// their nearest vertex, reached as aimed), halving the vertex rate.
template <int D>
inline bool stalled_extension(const Vec<D>& from, const Vec<D>& to, const Vec<D>& aim, double min_extension) {
  if (!(min_extension > 0.0)) return false;
  double d2 = 0.0, a2 = 0.0;
  for (int i = 0; i < D; ++i) {
    const double d = to[i] - from[i], a = aim[i] - from[i];
    d2 += d * d;
    a2 += a * a;
  }
  // Held: short, and short of half the way it was sent (a steering that went
  // where it was aimed, however near, is an ordinary extension of a dense tree).
  return d2 < min_extension * min_extension && 4.0 * d2 < a2;
}

}  // namespace cbf
