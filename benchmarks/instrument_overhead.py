"""Overhead of instrument_benchmark on 1 s runs: wall time minus run times, plain vs instrumented.

Usage: ``python benchmarks/instrument_overhead.py ROBOT RUNS SIMPLIFY`` (e.g. ``unicycle 3 dynamics``).
"""
import time, sys
from ompl import geometric as og, tools as ot, util as ou
import cbf_ompl
from cbf_ompl.app import bench_instrument as bi
from cbf_ompl.ompl_edge.setups import seed_ompl
ou.setLogLevel(ou.LOG_WARN)
robot_name, runs, simplify = sys.argv[1], int(sys.argv[2]), sys.argv[3]
scene = cbf_ompl.load_scene("paper"); robot = cbf_ompl.make_robot(robot_name)
spent = {"post": 0.0, "apply": 0.0}
def timed(name, f):
    def g(*a, **k):
        t = time.perf_counter()
        try:
            return f(*a, **k)
        finally:
            spent[name] += time.perf_counter() - t
    return g
bi.RunRecorder.post = timed("post", bi.RunRecorder.post)
bi.RunRecorder.apply = timed("apply", bi.RunRecorder.apply)
for instrumented in (False, True):
    seed_ompl(1)
    ss = cbf_ompl.make_geometric_setup(scene, robot); si = ss.getSpaceInformation()
    b = ot.Benchmark(ss, "x")
    b.addPlanner(og.RRTstar(si))
    b.addPlannerAllocator(lambda si_: cbf_ompl.CBFRRTstar(si_, scene, robot))
    if instrumented:
        cbf_ompl.instrument_benchmark(b, ss, simplify=simplify)
    t = time.perf_counter()
    b.benchmark(ot.Request(1.0, 4096.0, runs, 0.05, False, False, True))
    wall = time.perf_counter() - t
    exp = b.getRecordedExperimentData()
    solve = sum(float(r.to_dict()["time REAL"]) for p in exp.planners for r in p.runs)
    print(("instrumented" if instrumented else "plain       "), f"wall {wall:.2f} s for {2*runs} runs, sum of run times {solve:.2f} s, wall - runs {wall - solve:.2f} s")
print(f"recorder: post {spent['post']:.3f} s, apply {spent['apply']:.3f} s, per run {(spent['post'] + spent['apply']) / (2 * runs):.3f} s")
