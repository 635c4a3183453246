// A stand-in for a moving obstacle, for tests of the rewire rule in time
// (cbf_ompl.native._core._testing.WindowGate): the reference point may not be
// within `radius` of `center` at any time in [t_from, t_to]. It judges the
// states of an edge at their times (the time rule), not the motion between
// them, and it is asked of every fresh edge too (gates_new_edges), so a tree
// grown with it never holds an edge that enters the window at its own times,
// unless a reparenting re-timed it there (plan/retime.hpp forbids exactly
// that). Not a safety gate: the steering's scene still gates every step.
#pragma once
#include <cstdint>
#include <stdexcept>
#include <utility>
#include <vector>

#include "plan/retime.hpp"

namespace cbf {

class WindowGate final : public TimedEdgeGate {
 public:
  WindowGate(int state_dim, std::vector<double> center, double radius, double t_from, double t_to)
      : nx_(state_dim), center_(std::move(center)), r2_(radius * radius), t_from_(t_from), t_to_(t_to) {
    if (center_.empty() || static_cast<int>(center_.size()) > state_dim || !(radius >= 0.0))
      throw std::invalid_argument("WindowGate: the centre needs 1..state_dim entries and the radius must be >= 0");
  }
  bool moving() const override { return true; }
  bool gates_new_edges() const override { return true; }
  bool edge_free(const EdgeView& e, double t0) override {
    ++calls_;
    double t = t0;
    for (std::int64_t k = 0; k < e.len; ++k) {
      if (k > 0) t += e.durations[k - 1];
      if (t >= t_from_ && t <= t_to_ && inside(e.states + k * nx_)) return false;
    }
    return true;
  }
  // Whether a state at time t is in the window.
  bool blocked(const double* q, double t) const { return t >= t_from_ && t <= t_to_ && inside(q); }
  long calls() const { return calls_; }

 private:
  int nx_;
  std::vector<double> center_;
  double r2_, t_from_, t_to_;
  long calls_ = 0;
  bool inside(const double* q) const {
    double d2 = 0.0;
    for (std::size_t i = 0; i < center_.size(); ++i) {
      const double d = q[i] - center_[i];
      d2 += d * d;
    }
    return d2 <= r2_;
  }
};

}  // namespace cbf
