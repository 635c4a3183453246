"""How long the planner works past OMPL's termination condition on a map scene (issue 22).

The condition fires at a deadline in the solving thread's *CPU* time
(``time.thread_time``), so the machine's load does not decide the figure;
printed is the CPU time spent from that deadline to the end of ``solve``,
on ``office`` (964 barriers) for CBF-RRT* (double integrator, unicycle) and
Adaptive CBF-RRT* with the shortcut (unicycle), seeds 1..N.

``between-slices`` passes ``stop=None`` to the core (the condition is then
polled between slices only, as before issue 22); ``in-core`` is the library
as it is.

Usage::

    python benchmarks/stop_latency.py {between-slices,in-core} SECONDS SEEDS
"""
import sys, time
from ompl import util as ou, base as ob
ou.setLogLevel(ou.LOG_NONE)
from cbf_ompl.app.planners import build
from cbf_ompl import load_scene, make_robot
from cbf_ompl.planning import native_loop as planner_loop
mode = sys.argv[1]
if mode == "between-slices":
    real = planner_loop.NativeLoop.run
    def run(self, max_iterations, seconds, stop=None):
        return real(self, max_iterations, seconds, None)
    planner_loop.NativeLoop.run = run
scene = load_scene("office")
T = float(sys.argv[2]); seeds = int(sys.argv[3])
tails = []
for pl, rn in [("cbf-rrtstar", "double-integrator"), ("cbf-rrtstar", "unicycle"), ("adaptive-cbf-rrtstar-shortcut", "unicycle")]:
    for seed in range(1, seeds + 1):
        ss, p = build(pl, scene, make_robot(rn), seed=seed)
        ss.setup()
        timed = ob.timedPlannerTerminationCondition(T)
        # The deadline in thread CPU time, so that the machine's load does not decide it.
        c_end = time.thread_time() + T
        fired = []
        def cond():
            if fired or time.thread_time() >= c_end:
                if not fired: fired.append(time.thread_time())
                return True
            return False
        ss.solve(ob.PlannerTerminationCondition(cond))
        tails.append((1e3 * (time.thread_time() - c_end), pl, rn, seed, p.iterations))
tails.sort(reverse=True)
print(mode, "CPU past the CPU deadline [ms], worst 5:", [(round(t, 1), pl, rn, s, it) for t, pl, rn, s, it in tails[:5]])
print(mode, "median", round(tails[len(tails)//2][0], 2), "ms over", len(tails), "runs")
