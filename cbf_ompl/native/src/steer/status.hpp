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
// What the HOCBF rows keep of h at and below the margin (the "hold",
// cbf_ompl.steering.cbf_qp.barrier_planes): h can then drift down by at most
// alpha1 * dt * BARRIER_HOLD per step, so pressed vertices take millions of
// steps to reach STRICT_FLOOR (why not larger: DEVELOPERS.md, "Margin: h
// decays towards 1e-8, not onto the strict floor").
constexpr double BARRIER_HOLD = 1e-13;
// Filtered connections the CBF rows refuse are retried this many times, each
// slower (cbf_ompl.steering.exact.SLOWER_CONNECTIONS; why: docs/performance.md,
// "Measurements behind constants in the code").
constexpr int SLOWER_CONNECTIONS = 3;
// Relative feasibility tolerance a QP solution must meet before it is used.
constexpr double FEAS_TOL = 1e-7;

}  // namespace cbf
