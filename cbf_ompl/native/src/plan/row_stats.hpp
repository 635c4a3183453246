// Counters of the planner's exact-steering rows (the profile of issue 24,
// target 3): per kind of row (choose-parent, rewire) and per final status,
// how many rows, their steered steps (the CLF-CBF-QP steps, without the
// terminal connection's sub-steps), their connection sub-steps and their QP
// solves; and the rows pruned before their first step. Counting never changes
// what the planner does.
#pragma once
#include <array>

#include "steer/status.hpp"
#include "steer/steering.hpp"

namespace cbf {

enum RowKind : int { ROW_CHOOSE_PARENT = 0, ROW_REWIRE = 1, ROW_KINDS = 2 };
constexpr int ROW_STATUSES = PRUNED + 1;

struct RowStats {
  using Table = std::array<std::array<long, ROW_STATUSES>, ROW_KINDS>;
  Table rows{}, steps{}, connection_steps{}, qp_solves{};
  std::array<long, ROW_KINDS> pruned_at_once{};

  void add(int kind, const Trajectory& tr) {
    const int s = tr.status >= 0 && tr.status < ROW_STATUSES ? tr.status : RUNNING;
    const long n = static_cast<long>(tr.durations.size());
    ++rows[kind][s];
    steps[kind][s] += tr.steered;
    connection_steps[kind][s] += n - tr.steered;
    qp_solves[kind][s] += tr.qp_solves;
    if (s == PRUNED && tr.steered == 0) ++pruned_at_once[kind];
  }
};

}  // namespace cbf
