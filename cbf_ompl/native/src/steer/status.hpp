// Steering status codes: the values of cbf_ompl.steering.SteerStatus (a test checks).
#pragma once

namespace cbf {

enum Status : int {
  RUNNING = 0,
  COMPLETED = 1,
  REACHED = 2,
  INFEASIBLE = 3,
  UNSAFE_STEP = 4,
  BUDGET_EXHAUSTED = 5,
  STALLED = 6,
  CONNECTION_FAILED = 7,
  INTERRUPTED = 8,
  PRUNED = 9,
};

// barriers.STRICT_FLOOR: obstacle barriers must stay strictly above it.
constexpr double STRICT_FLOOR = 1e-9;
// Below this the convexity pretest is not trusted and the exact segment
// minimum is computed instead; it only decides which test runs, never safety.
constexpr double PRETEST_BOUND = STRICT_FLOOR + 1e-9;
// Relative feasibility tolerance a QP solution must meet before it is used.
constexpr double FEAS_TOL = 1e-7;

}  // namespace cbf
