"""The built-in ``cbf-ompl`` subcommands: ``scenes``, ``demo``, ``plan``, ``bench`` and ``plot``.

Each is a pair of functions, one adding its options to its sub-parser and
one running it, registered as a :class:`~cbf_ompl.app.cli_registry.Command`
at the bottom of this module. Adding a subcommand means writing those two
functions and one :func:`~cbf_ompl.app.cli_registry.register` call; the
parser, the global options and the error handling come from
:mod:`cbf_ompl.app.cli`. Commands import the heavy parts of the library
lazily, inside ``run``, so that ``cbf-ompl --help`` stays fast and works even
while a module is missing.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import signal
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..exceptions import CbfOmplError, ParameterError
from .cli_options import (
    add_setting_options,
    build_planner,
    check_not_an_input,
    check_output_file,
    check_planner_forms,
    check_writable,
    comma_separated,
    figure_suffixes,
    format_value,
    load_problem,
    planner_names_text,
    planner_settings,
    positive_float,
    positive_int,
    stop_on_signals,
    summary_lines,
    time_limit,
)
from .cli_registry import EXIT_CRASHED, EXIT_OK, PROG, Command, register

__all__: list[str] = []

_log = logging.getLogger(__name__)


def _scenes_arguments(parser: argparse.ArgumentParser) -> None:
    del parser  # no options of its own


def _scenes_run(args: argparse.Namespace) -> int:
    del args
    from ..geometry.builtin_scenes import builtin_scene_names, load_scene

    rows: list[tuple[str, ...]] = []
    for name in builtin_scene_names():
        scene = load_scene(name)
        count = len(scene.obstacles)
        noun = "obstacle" if count == 1 else "obstacles"
        grid, free = scene.map, scene.map_free_space()
        what = ""
        if grid is not None and free is not None:
            rows_, cols = grid.shape
            what = f"map {cols} x {rows_} cells at {grid.resolution:g} m, {len(free.cover)} cover circles"
        ranges = [f"{axis} [{float(lo):g}, {float(hi):g}]" for axis, (lo, hi) in zip("xyz", scene.bounds)]
        # One column per axis (z empty in 2-D), so that the columns line up in a mixed list.
        rows.append((name, f"{count:>3} {noun}", *ranges, *[""] * (3 - len(ranges)), what))
    widths = [max((len(row[i]) for row in rows), default=0) for i in range(5)]
    for row in rows:
        print(("  ".join(cell.ljust(width) for cell, width in zip(row, widths) if width) + "  " + row[5]).rstrip())
    return EXIT_OK


def _demo_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("demo.png"),
        metavar="PNG",
        help="where to write the picture of the tree and path (default: %(default)s)",
    )
    parser.add_argument(
        "--time",
        type=time_limit,
        default=5.0,
        metavar="SECONDS",
        help="planning time limit in seconds (default: %(default)s)",
    )
    parser.add_argument(
        "--seed",
        type=positive_int,
        default=1,
        help="random seed, for a repeatable run (default: %(default)s)",
    )
    add_setting_options(parser)


def _demo_run(args: argparse.Namespace) -> int:
    try:
        from .demo import run_demo
    except ModuleNotFoundError as exc:
        if exc.name != "cbf_ompl.app.demo":
            raise
        raise CbfOmplError("the demo is not available in this version of cbf-ompl") from exc

    from .demo import DEMO_PLANNERS, DEMO_ROBOT, DEMO_SCENE

    # Everything the demo is given fails here, before either planner runs.
    check_output_file("--out", args.out, figure_suffixes())
    scene, robot, robot_params = load_problem(DEMO_SCENE, DEMO_ROBOT, args)
    params = planner_settings(args, list(DEMO_PLANNERS.values()), scene, robot)
    _log.info("running the demo for %g s with seed %d", args.time, args.seed)
    summary = run_demo(
        out=args.out,
        time_limit=args.time,
        seed=args.seed,
        params=params,
        robot_params=robot_params,
        start=args.start,
        goal=args.goal,
    )
    for line in summary_lines(summary):
        print(line)
    return EXIT_OK


def _plan_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scene", metavar="SCENE", help="a scene file (TOML/JSON) or a built-in scene name")
    parser.add_argument("--robot", required=True, help="unicycle, single-integrator or double-integrator")
    parser.add_argument("--planner", required=True, help=f"one of: {planner_names_text()}")
    parser.add_argument("--time", type=time_limit, required=True, metavar="SECONDS", help="time limit [s]")
    parser.add_argument("--seed", type=positive_int, default=1, help="OMPL seed, a positive integer (default 1)")
    parser.add_argument("--json", type=Path, metavar="OUT.json", help="write the run record as JSON")
    parser.add_argument(
        "--plot", type=Path, metavar="OUT.png",
        help="draw the scene, the tree and the path (format from the extension; .gif or .mp4 animates it over time)",
    )
    parser.add_argument(
        "--horizon", type=positive_float, metavar="SECONDS",
        help="moving scenes: the last time [s] of the space-time setup (default: twice the time to cross the bounds)",
    )
    add_setting_options(parser)


def _plan_run(args: argparse.Namespace) -> int:
    import json

    from .planners import get_spec

    get_spec(args.planner)  # unknown names fail before any scene work
    # Bad or unwritable outputs fail before planning, not after.
    if args.json is not None:
        check_output_file("--json", args.json, [".json"])
    if args.plot is not None:
        from .animation import check_plot_output

        check_plot_output("--plot", args.plot)
    scene, robot, _ = load_problem(args.scene, args.robot, args)
    for field, out in (("--json", args.json), ("--plot", args.plot)):
        if out is not None:
            check_not_an_input(field, out, _input_files(args.scene, scene))
    # Built once: the --param values fail here, and this is the planner that runs.
    built = build_planner(args, args.planner, scene, robot)
    from .plan import plan_once

    with stop_on_signals() as stopped:
        result = plan_once(
            scene,
            robot,
            args.planner,
            args.time,
            args.seed,
            with_tree=args.plot is not None,
            stop=stopped.is_set,
            built=built,
        )
    rec = result.record
    if args.json is not None:
        try:
            args.json.write_text(json.dumps(rec) + "\n", encoding="utf-8")
        except OSError as e:
            raise ParameterError("--json", str(args.json), f"cannot write: {e.strerror or e}") from e
    if args.plot is not None:
        from .animation import write_plan_picture

        write_plan_picture(scene, robot, result, args.plot, field="--plot")
    cost = "-" if rec["cost"] is None else f"{rec['cost']:.3f}"
    first = "-" if rec["first_solution_time"] is None else f"{rec['first_solution_time']:.3f}s"
    print(
        f"{rec['planner']} {rec['robot']} {rec['scene']} seed={rec['seed']}: {rec['status']}, "
        f"solved={format_value(rec['solved'])}, cost={cost}, time={rec['time']:.3f}s, "
        f"first={first}, vertices={format_value(rec['vertices'])}{_metrics_summary(rec)}" + _cem_text(rec.get("cem"))
    )
    if stopped.is_set():
        signum = int(getattr(stopped, "signum", signal.SIGINT))
        saved = f"; record written to {args.json}" if args.json is not None else ""
        found = "best path so far" if rec["cost"] is not None else "no path yet"
        print(f"{PROG}: plan stopped by {signal.Signals(signum).name}: {found}{saved}", file=sys.stderr)
        return 128 + signum
    return EXIT_OK


def _input_files(scene_arg: str, scene: Any) -> list[str]:
    """The files a loaded scene was read from: the scene file (unless a built-in name) and its map YAML."""
    from ..geometry.builtin_scenes import builtin_scene_names

    files = [] if scene_arg in builtin_scene_names() else [scene_arg]
    if scene.map is not None and scene.map.source:
        files.append(scene.map.source)
    return files


def _cem_text(cem: dict[str, Any] | None) -> str:
    """``, CEM iterations=4 (stopped at 392 vertices), KL estimate=0.06`` for adaptive runs, else empty.

    The value is an estimate of a divergence (Monte-Carlo by default), which
    can come out below 0 although the divergence itself cannot: such a value
    is printed as it is, with what it means, rather than as a divergence.
    """
    if not cem:
        return ""
    stop = f" (stopped at {cem['density_converged_vertices']} vertices)" if cem["converged"] else ""
    kl = cem["kl"]
    if kl is None:
        text = "-"
    elif kl < 0.0:
        text = f"{kl:.3g} (below 0 is estimation noise: the divergence is about 0)"
    else:
        text = f"{kl:.3g}"
    return f", CEM iterations={cem['iterations']}{stop}, KL estimate={text}"


def _metrics_summary(rec: Mapping[str, Any]) -> str:
    """``, smoothness=..., turning=...rad, ...`` for a record with a path (empty without)."""
    if rec.get("smoothness") is None:
        return ""
    clearance = "-" if rec.get("clearance") is None else f"{rec['clearance']:.3f}m"
    return (
        f", smoothness={rec['smoothness']:.3g}, turning={rec['total_turning']:.2f}rad, "
        f"max_curvature={rec['max_curvature']:.3g}/m, clearance={clearance}"
    )


def _bench_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenes", nargs="+", metavar="SCENE", help="scene files or built-in scene names")
    parser.add_argument("--robot", required=True, help="unicycle, single-integrator or double-integrator")
    parser.add_argument(
        "--planners", type=comma_separated, required=True, metavar="P1,P2,...", help=f"of: {planner_names_text()}"
    )
    parser.add_argument("--runs", type=positive_int, required=True, help="runs per planner and scene")
    parser.add_argument("--time", type=time_limit, required=True, metavar="SECONDS", help="time per run [s]")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory")
    parser.add_argument("--jobs", type=positive_int, default=1, help="worker processes (default 1)")
    parser.add_argument("--dask", metavar="ADDRESS", help="run the shards on this Dask scheduler")
    parser.add_argument("--seed", type=positive_int, default=1, help="base OMPL seed (default 1)")
    parser.add_argument(
        "--iterations",
        type=positive_int,
        default=None,
        metavar="N",
        help=(
            "also stop our planners after N iterations: runs then repeat bit for bit for any --jobs"
            " on the same machine (across machines: up to rounding)"
        ),
    )
    parser.add_argument("--no-plots", action="store_true", help="skip the figures")
    parser.add_argument(
        "--horizon", type=positive_float, metavar="SECONDS",
        help="moving scenes: the last time [s] of the space-time setups (default: twice the time to cross the bounds)",
    )
    add_setting_options(parser)


def _bench_run(args: argparse.Namespace) -> int:
    from .benchmark import check_seed_range, group_count
    from .planners import get_spec

    for name in args.planners:
        get_spec(name)
    check_seed_range(args.seed, args.runs, group_count(args.scenes, args.planners))
    out_existed = args.out.exists()
    check_writable("--out", args.out, directory=True)
    try:
        summary = _bench_prepared(args)
    except CbfOmplError:
        if not out_existed:
            with contextlib.suppress(OSError):
                args.out.rmdir()  # only if nothing was written: a bad scene, a dead Dask scheduler
        raise
    shown = {k: v for k, v in summary.items() if k not in ("outcome", "logs")}
    shown["logs"] = f"{args.out / 'logs'} ({len(summary['logs'])} files)"
    for line in summary_lines(shown):
        print(line)
    print(f"{PROG}: {summary['outcome']}", file=sys.stderr)
    return EXIT_CRASHED if summary["crashed"] else EXIT_OK


def _bench_prepared(args: argparse.Namespace) -> dict[str, Any]:
    """Load and check every scene, write the changed ones (``--start``/``--goal``) for the workers, run the bench."""
    problems = [load_problem(scene_arg, args.robot, args) for scene_arg in args.scenes]
    for scene_arg, (scene, _, _) in zip(args.scenes, problems):
        check_planner_forms(args.planners, scene, scene_arg)
    params = planner_settings(args, args.planners, problems[0][0], problems[0][1])
    scenes = list(args.scenes)
    if args.start is not None or args.goal is not None:
        # The workers load scenes by name or path: give them the changed scenes as files.
        folder = args.out / "scenes"
        inputs = [f for scene_arg, (scene, _, _) in zip(args.scenes, problems) for f in _input_files(scene_arg, scene)]
        paths = [folder / f"{Path(scene_arg).stem}.toml" for scene_arg in args.scenes]
        for path in paths:
            check_not_an_input("--out", path, inputs)
        folder.mkdir(parents=True, exist_ok=True)
        for path, (scene, _, _) in zip(paths, problems):
            scene.write(path)
        scenes = [str(p) for p in paths]
    return _run_benchmark(args, scenes, params, problems[0][2])


def _run_benchmark(args: argparse.Namespace, scenes: list[str], params: Any, robot_params: Any) -> dict[str, Any]:
    try:
        return _run_benchmark_with_horizon(args, scenes, params, robot_params)
    except ParameterError as e:
        if e.field == "horizon":
            raise ParameterError("--horizon", e.value, e.reason) from None
        raise


def _run_benchmark_with_horizon(args: argparse.Namespace, scenes: list[str], params: Any, robot_params: Any) -> dict[str, Any]:
    from .benchmark import run_benchmark

    return run_benchmark(
        scenes=scenes,
        robot=args.robot,
        planners=args.planners,
        runs=args.runs,
        time_limit=args.time,
        out_dir=args.out,
        jobs=args.jobs,
        dask_address=args.dask,
        seed=args.seed,
        plots=not args.no_plots,
        progress_bar=not args.quiet,
        max_iterations=args.iterations or 0,
        planner_params=params,
        robot_params=robot_params,
        check_problems=False,  # load_problem checked each scene (naming it as given)
        horizon=args.horizon,
    )


def _plot_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("db", type=Path, metavar="DB", help="a benchmark.db written by 'cbf-ompl bench'")
    parser.add_argument("--out", type=Path, metavar="DIR", help="where to write the figures (default: beside DB)")


def _plot_run(args: argparse.Namespace) -> int:
    from .plotting import plot_benchmark

    if args.out is not None:
        check_writable("--out", args.out, directory=True)
    for path in plot_benchmark(args.db, args.out):
        print(path)
    return EXIT_OK


register(
    Command(
        name="scenes",
        help="list the built-in scenes",
        description="List the built-in scenes: name, obstacle count and bounds, one per line.",
        add_arguments=_scenes_arguments,
        run=_scenes_run,
    )
)
register(
    Command(
        name="demo",
        help="plan on a built-in scene, write a picture and print a summary",
        add_arguments=_demo_arguments,
        run=_demo_run,
    )
)
register(
    Command(
        name="plan",
        help="plan once and print a one-line summary",
        add_arguments=_plan_arguments,
        run=_plan_run,
    )
)
register(
    Command(
        name="bench",
        help="benchmark planners with ompl.tools.Benchmark into one SQLite database",
        add_arguments=_bench_arguments,
        run=_bench_run,
    )
)
register(
    Command(
        name="plot",
        help="redraw the benchmark figures from a benchmark.db",
        add_arguments=_plot_arguments,
        run=_plot_run,
    )
)

