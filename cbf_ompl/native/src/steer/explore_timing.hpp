// Exploratory steering of a batch of pairs inside the core, timed: the
// throughput measurement of benchmarks/perf.py (a _testing hook), with no
// Python between the trajectories.
#pragma once
#include <time.h>

#include <chrono>
#include <vector>

#include "steer/steering.hpp"

namespace cbf {

struct ExploreTiming {
  long steps = 0;        // integration steps of all trajectories
  double seconds = 0.0;  // wall time
  double cpu = 0.0;      // the thread's CPU time: on a shared machine wall time counts the waits
};

template <class R>
ExploreTiming time_explore(Steerer<R>& steerer, const std::vector<typename R::State>& starts,
                           const std::vector<typename R::State>& targets, long max_steps) {
  auto never = [] { return false; };
  ExploreTiming out;
  Trajectory tr;
  timespec c0{}, c1{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &c0);
  const auto t0 = std::chrono::steady_clock::now();
  for (size_t i = 0; i < starts.size(); ++i) {
    steerer.explore_into(tr, starts[i], targets.at(i), max_steps, never);
    out.steps += tr.num_states(R::NX) - 1;
  }
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &c1);
  out.cpu = static_cast<double>(c1.tv_sec - c0.tv_sec) + 1e-9 * static_cast<double>(c1.tv_nsec - c0.tv_nsec);
  return out;
}

}  // namespace cbf
