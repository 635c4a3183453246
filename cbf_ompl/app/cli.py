"""The ``cbf-ompl`` command line.

Every subcommand is a :class:`Command` in the :data:`COMMANDS` registry: a
name, a one-line help, a function that adds its options to its argparse
sub-parser, and a function that runs it and returns the exit code. Adding a
subcommand (``plan``, ``bench``, ``plot``, ...) means writing those two
functions and one :func:`register` call at the bottom of this module; the
parser, the global options and the error handling come for free.

Commands import the heavy parts of the library lazily, inside ``run``, so that
``cbf-ompl --help`` stays fast and works even while a module is missing.

Exit codes: ``0`` success, ``2`` a usage error or a
:class:`~cbf_ompl.exceptions.CbfOmplError` (printed as one
``cbf-ompl: error: ...`` line on stderr), ``3`` a bench that finished but
recorded crashed runs (a worker died), ``130`` interrupted (SIGINT),
``143`` stopped by SIGTERM (``plan`` and ``bench`` save what they have first).
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import signal
import sys
import threading
import traceback
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cbf_ompl._logging import configure_logging
from cbf_ompl.exceptions import CbfOmplError

__all__ = [
    "COMMANDS",
    "Command",
    "EXIT_CRASHED",
    "EXIT_ERROR",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "EXIT_TERMINATED",
    "PROG",
    "build_parser",
    "main",
    "register",
]

_log = logging.getLogger(__name__)

#: Program name used in help, usage and error lines.
PROG = "cbf-ompl"

EXIT_OK = 0
#: Usage errors (argparse) and every :class:`CbfOmplError`.
EXIT_ERROR = 2
#: A bench finished, but a worker died in some runs (recorded as crashed runs).
EXIT_CRASHED = 3
#: Interrupted by Ctrl-C (128 + SIGINT).
EXIT_INTERRUPTED = 130
#: Stopped by SIGTERM (128 + SIGTERM).
EXIT_TERMINATED = 143


@dataclass(frozen=True)
class Command:
    """One subcommand of the CLI.

    Parameters
    ----------
    name
        The word typed after ``cbf-ompl``.
    help
        One line shown in ``cbf-ompl --help``.
    add_arguments
        Adds the subcommand's own options to its sub-parser.
    run
        Runs the subcommand with the parsed arguments and returns the exit
        code. It may raise :class:`CbfOmplError`; :func:`main` reports it.
    description
        Longer text for ``cbf-ompl NAME --help``; defaults to ``help``.
    """

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    description: str | None = None


#: Registered subcommands, in the order they appear in ``--help``.
COMMANDS: dict[str, Command] = {}


def register(command: Command) -> Command:
    """Add a subcommand to :data:`COMMANDS`.

    Parameters
    ----------
    command
        The subcommand; its name must not be registered yet.

    Returns
    -------
    Command
        ``command`` itself.

    Raises
    ------
    ValueError
        If a subcommand of that name is already registered.
    """
    if command.name in COMMANDS:
        raise ValueError(f"subcommand {command.name!r} is already registered")
    COMMANDS[command.name] = command
    return command


def _version() -> str:
    from importlib import metadata

    try:
        return metadata.version("cbf-ompl")
    except metadata.PackageNotFoundError:
        import cbf_ompl

        return str(getattr(cbf_ompl, "__version__", "0+unknown"))


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0.0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {text!r}")
    return value


def _positive_int(text: str) -> int:
    # OMPL ignores seed 0 (it then seeds from the clock), so a seed must be
    # positive for a run to be repeatable.
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return value


def _add_verbosity_options(parser: argparse.ArgumentParser, *, suppress: bool) -> None:
    # The same options are accepted before and after the subcommand. On the
    # sub-parsers the defaults are suppressed, so an option given only before
    # the subcommand is not reset by the sub-parser.
    default_verbose: Any = argparse.SUPPRESS if suppress else 0
    default_quiet: Any = argparse.SUPPRESS if suppress else False
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "-v",
        "--verbose",
        action="count",
        default=default_verbose,
        help="log more: -v for progress (INFO), -vv for debugging (DEBUG, with tracebacks)",
    )
    group.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        default=default_quiet,
        help="log errors only (the command's own output is still printed)",
    )


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser from :data:`COMMANDS`.

    Returns
    -------
    argparse.ArgumentParser
        A parser whose namespace has ``command`` (the subcommand's name),
        ``verbose`` (a count), ``quiet`` and the subcommand's own options.
    """
    parser = argparse.ArgumentParser(
        prog=PROG,
        description=(
            "CBF-RRT* and Adaptive CBF-RRT* motion planning on OMPL: every tree "
            "edge is dynamically feasible and collision-free by construction."
        ),
        epilog=(
            "exit codes: 0 success, 2 usage or input error, 3 bench with crashed runs, "
            "130 interrupted (SIGINT), 143 stopped (SIGTERM)"
        ),
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    _add_verbosity_options(parser, suppress=False)
    subparsers = parser.add_subparsers(
        dest="command",
        metavar="COMMAND",
        required=True,
        title="commands",
    )
    for command in COMMANDS.values():
        sub = subparsers.add_parser(
            command.name,
            help=command.help,
            description=command.description or command.help,
        )
        _add_verbosity_options(sub, suppress=True)
        command.add_arguments(sub)
    return parser


def _exit_code(code: object) -> int:
    """Turn a :class:`SystemExit` code into an int, as the interpreter would."""
    if code is None:
        return EXIT_OK
    if isinstance(code, int):
        return code
    # A string code is printed by the interpreter and means failure.
    print(code, file=sys.stderr)
    return 1


def _error_line(message: str) -> None:
    one_line = " ".join(message.split()) or "unknown error"
    print(f"{PROG}: error: {one_line}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line.

    Parameters
    ----------
    argv
        The arguments after the program name; ``None`` reads ``sys.argv[1:]``.

    Returns
    -------
    int
        The exit code: ``0`` on success, ``2`` for a usage error or a
        :class:`CbfOmplError`, ``130`` when interrupted.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(None if argv is None else list(argv))
    except SystemExit as exc:  # --help, --version and usage errors
        return _exit_code(exc.code)

    verbosity = -1 if args.quiet else int(args.verbose)
    try:
        configure_logging(verbosity)
        _log.debug("running %r with %r", args.command, vars(args))
        return COMMANDS[args.command].run(args)
    except CbfOmplError as exc:
        if verbosity >= 2:
            traceback.print_exc()
        _error_line(str(exc))
        return EXIT_ERROR
    except OSError as exc:
        # An I/O failure the command did not anticipate (disk full, a path
        # that vanished): still one line, never a traceback.
        if verbosity >= 2:
            traceback.print_exc()
        _error_line(f"{type(exc).__name__}: {exc}")
        return EXIT_ERROR
    except KeyboardInterrupt as exc:
        # Ctrl-C, or cbf_ompl.exceptions.Interrupted (SIGINT or SIGTERM)
        # carrying one line on what was saved.
        if verbosity >= 2:
            traceback.print_exc()
        print(f"{PROG}: {getattr(exc, 'message', '') or 'interrupted'}", file=sys.stderr)
        return 128 + int(getattr(exc, "signum", signal.SIGINT))


# ---------------------------------------------------------------------------
# Output helpers
# ---------------------------------------------------------------------------


def _format_value(value: object) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_format_value(v) for v in value) + "]"
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        return _format_value(value.tolist())
    return str(value)


def _summary_lines(summary: Mapping[str, object], indent: str = "") -> list[str]:
    """Format a summary dict as aligned ``key: value`` lines; nested dicts indent."""
    if not summary:
        return []
    width = max(len(str(key)) for key in summary)
    lines: list[str] = []
    for key, value in summary.items():
        if isinstance(value, Mapping):
            lines.append(f"{indent}{key}:")
            lines.extend(_summary_lines(value, indent + "  "))
        else:
            label = f"{key}:"
            lines.append(f"{indent}{label:<{width + 1}} {_format_value(value)}")
    return lines


# ---------------------------------------------------------------------------
# scenes
# ---------------------------------------------------------------------------


def _scenes_arguments(parser: argparse.ArgumentParser) -> None:
    del parser  # no options of its own


def _scenes_run(args: argparse.Namespace) -> int:
    del args
    from cbf_ompl.scene import builtin_scene_names, load_scene

    rows: list[tuple[str, ...]] = []
    for name in builtin_scene_names():
        scene = load_scene(name)
        (x_lo, x_hi), (y_lo, y_hi) = (tuple(float(v) for v in row) for row in scene.bounds)
        count = len(scene.obstacles)
        noun = "obstacle" if count == 1 else "obstacles"
        grid, free = scene.map, scene.map_free_space()
        what = ""
        if grid is not None and free is not None:
            rows_, cols = grid.shape
            what = f"map {cols} x {rows_} cells at {grid.resolution:g} m, {len(free.cover)} cover circles"
        rows.append((name, f"{count:>3} {noun}", f"x [{x_lo:g}, {x_hi:g}]", f"y [{y_lo:g}, {y_hi:g}]", what))
    widths = [max((len(row[i]) for row in rows), default=0) for i in range(4)]
    for row in rows:
        print(("  ".join(cell.ljust(width) for cell, width in zip(row, widths)) + "  " + row[4]).rstrip())
    return EXIT_OK


# ---------------------------------------------------------------------------
# demo
# ---------------------------------------------------------------------------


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
        type=_positive_float,
        default=5.0,
        metavar="SECONDS",
        help="planning time limit in seconds (default: %(default)s)",
    )
    parser.add_argument(
        "--seed",
        type=_positive_int,
        default=1,
        help="random seed, for a repeatable run (default: %(default)s)",
    )
    _add_setting_options(parser)


def _demo_run(args: argparse.Namespace) -> int:
    try:
        from cbf_ompl.demo import run_demo
    except ModuleNotFoundError as exc:
        if exc.name != "cbf_ompl.demo":
            raise
        raise CbfOmplError("the demo is not available in this version of cbf-ompl") from exc

    from cbf_ompl.demo import DEMO_PLANNERS, DEMO_ROBOT, DEMO_SCENE

    # Everything the demo is given fails here, before either planner runs.
    _check_output_file("--out", args.out, _figure_suffixes())
    scene, robot, robot_params = _load_problem(DEMO_SCENE, DEMO_ROBOT, args)
    params = _planner_settings(args, list(DEMO_PLANNERS.values()), scene, robot)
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
    for line in _summary_lines(summary):
        print(line)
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


# ---------------------------------------------------------------------------
# plan, bench, plot
# ---------------------------------------------------------------------------


def _planner_help() -> str:
    from cbf_ompl.planners import planner_names

    return ", ".join(planner_names())


def _plan_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scene", metavar="SCENE", help="a scene file (TOML/JSON) or a built-in scene name")
    parser.add_argument("--robot", required=True, help="unicycle, single-integrator or double-integrator")
    parser.add_argument("--planner", required=True, help=f"one of: {_planner_help()}")
    parser.add_argument("--time", type=_positive_float, required=True, metavar="SECONDS", help="time limit [s]")
    parser.add_argument("--seed", type=_positive_int, default=1, help="OMPL seed, a positive integer (default 1)")
    parser.add_argument("--json", type=Path, metavar="OUT.json", help="write the run record as JSON")
    parser.add_argument(
        "--plot", type=Path, metavar="OUT.png", help="draw the scene, the tree and the path (format from the extension)"
    )
    _add_setting_options(parser)


def _check_output(field: str, path: Path, *, directory: bool = False) -> None:
    """Fail early, with a one-line error, if ``path`` (a file, or a folder) cannot be written.

    Creates the folder (``path`` itself when ``directory``, else its parent)
    and writes and removes a probe file in it.

    Raises
    ------
    ParameterError
        On field ``field`` when the folder cannot be created or written.
    """
    from cbf_ompl.exceptions import ParameterError

    folder = path if directory else path.parent
    if not directory and path.is_dir():
        raise ParameterError(field, str(path), "is a folder; give a file name")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".{PROG}-write-test"
        probe.write_text("", encoding="utf-8")
        probe.unlink()
    except OSError as e:
        raise ParameterError(field, str(path), f"cannot write there: {e.strerror or e}") from e


def _figure_suffixes() -> list[str]:
    """File extensions matplotlib can write (``savefig`` picks the format from them)."""
    from matplotlib.backend_bases import FigureCanvasBase

    return sorted(f".{ext}" for ext in FigureCanvasBase.get_supported_filetypes())


def _check_output_file(field: str, path: Path, suffixes: Sequence[str]) -> None:
    """Fail early if ``path`` has none of ``suffixes`` or its folder cannot be written.

    Raises
    ------
    ParameterError
        On field ``field``.
    """
    from cbf_ompl.exceptions import ParameterError

    if path.suffix.lower() not in suffixes:
        what = f"extension {path.suffix!r}" if path.suffix else "no extension"
        raise ParameterError(field, str(path), f"{what}; the format is chosen by one of {', '.join(suffixes)}")
    _check_output(field, path)


def _coordinates(text: str) -> list[float]:
    """``X,Y[,...]`` as floats (argparse type of ``--start`` and ``--goal``)."""
    items = [t.strip() for t in text.split(",")]
    try:
        return [float(t) for t in items]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers X,Y[,...], got {text!r}") from None


def _add_setting_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--param",
        action="append",
        metavar="NAME=VALUE",
        help="a planner parameter, OMPL's name (range, goal_bias, ...); PLANNER.NAME=VALUE sets it for one "
        "planner only; repeatable",
    )
    parser.add_argument(
        "--robot-param",
        action="append",
        metavar="NAME=VALUE",
        help="a robot parameter (v_max, lookahead, ...); repeatable",
    )
    parser.add_argument(
        "--start", type=_coordinates, metavar="X,Y[,...]", help="replace the scene's start (as its start key)"
    )
    parser.add_argument("--goal", type=_coordinates, metavar="X,Y", help="replace the scene's goal centre")


def _load_problem(scene_arg: str, robot_name: str, args: argparse.Namespace) -> tuple[Any, Any, dict[str, Any]]:
    """Scene (with ``--start``/``--goal``), robot (with ``--robot-param``) and the typed robot parameters."""
    from cbf_ompl.exceptions import ParameterError
    from cbf_ompl.planner_params import parse_assignments, parse_robot_params
    from cbf_ompl.robots import make_robot
    from cbf_ompl.scene import load_scene

    robot_params = parse_robot_params(robot_name, parse_assignments(args.robot_param, "--robot-param"))
    scene = load_scene(scene_arg)
    if args.start is not None or args.goal is not None:
        scene = scene.with_start_goal(args.start, args.goal)
    try:
        robot = make_robot(robot_name, **robot_params)
    except ParameterError as e:
        if e.field not in robot_params:
            raise
        raise ParameterError(f"--robot-param {e.field}", e.value, e.reason) from e
    scene.check_problem(robot.state_dim)
    return scene, robot, robot_params


def _planner_settings(
    args: argparse.Namespace, planners: Sequence[str], scene: Any, robot: Any
) -> dict[str, dict[str, Any]]:
    """``--param`` values per planner, each planner built once with them so that a bad value fails now."""
    from cbf_ompl.exceptions import ParameterError
    from cbf_ompl.planner_params import parse_assignments, resolve_planner_params
    from cbf_ompl.planners import check_planner_params

    params = resolve_planner_params(planners, parse_assignments(args.param, "--param"))
    for name, values in params.items():
        if values:
            try:
                check_planner_params(name, scene, robot, values)
            except ParameterError as e:
                raise ParameterError(f"--param {name}.{e.field}", e.value, e.reason) from e
    return params


def _plan_run(args: argparse.Namespace) -> int:
    import json

    from cbf_ompl.planners import get_spec

    get_spec(args.planner)  # unknown names fail before any scene work
    # Bad or unwritable outputs fail before planning, not after.
    if args.json is not None:
        _check_output_file("--json", args.json, [".json"])
    if args.plot is not None:
        _check_output_file("--plot", args.plot, _figure_suffixes())
    scene, robot, _ = _load_problem(args.scene, args.robot, args)
    params = _planner_settings(args, [args.planner], scene, robot)[args.planner]
    from cbf_ompl.plan import plan_once

    with _signals_stop() as stopped:
        result = plan_once(
            scene,
            robot,
            args.planner,
            args.time,
            args.seed,
            with_tree=args.plot is not None,
            params=params,
            stop=stopped.is_set,
        )
    rec = result.record
    if args.json is not None:
        try:
            args.json.write_text(json.dumps(rec) + "\n", encoding="utf-8")
        except OSError as e:
            from cbf_ompl.exceptions import ParameterError

            raise ParameterError("--json", str(args.json), f"cannot write: {e.strerror or e}") from e
    if args.plot is not None:
        from cbf_ompl.plotting import plot_plan

        plot_plan(scene, rec, result.tree, args.plot)
    cost = "-" if rec["cost"] is None else f"{rec['cost']:.3f}"
    first = "-" if rec["first_solution_time"] is None else f"{rec['first_solution_time']:.3f}s"
    print(
        f"{rec['planner']} {rec['robot']} {rec['scene']} seed={rec['seed']}: {rec['status']}, "
        f"solved={_format_value(rec['solved'])}, cost={cost}, time={rec['time']:.3f}s, "
        f"first={first}, vertices={_format_value(rec['vertices'])}{_metrics_summary(rec)}" + _cem_text(rec.get("cem"))
    )
    if stopped.is_set():
        signum = int(getattr(stopped, "signum", signal.SIGINT))
        saved = f"; record written to {args.json}" if args.json is not None else ""
        found = "best path so far" if rec["cost"] is not None else "no path yet"
        print(f"{PROG}: plan stopped by {signal.Signals(signum).name}: {found}{saved}", file=sys.stderr)
        return 128 + signum
    return EXIT_OK


def _cem_text(cem: dict[str, Any] | None) -> str:
    """``, CEM iterations=4 (stopped at 392 vertices), KL=0.06`` for adaptive runs, else empty."""
    if not cem:
        return ""
    stop = f" (stopped at {cem['density_converged_vertices']} vertices)" if cem["converged"] else ""
    kl = "-" if cem["kl"] is None else f"{cem['kl']:.3g}"
    return f", CEM iterations={cem['iterations']}{stop}, KL={kl}"
@contextlib.contextmanager
def _signals_stop() -> Iterator[threading.Event]:
    """Within the block, SIGINT and SIGTERM set the yielded event (and its ``signum``) instead of ending the process."""
    stopped = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield stopped
        return

    def handler(signum: int, frame: Any) -> None:
        del frame
        stopped.signum = signum  # type: ignore[attr-defined]
        stopped.set()

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stopped
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _metrics_summary(rec: Mapping[str, Any]) -> str:
    """``, smoothness=..., turning=...rad, ...`` for a record with a path (empty without)."""
    if rec.get("smoothness") is None:
        return ""
    clearance = "-" if rec.get("clearance") is None else f"{rec['clearance']:.3f}m"
    return (
        f", smoothness={rec['smoothness']:.3g}, turning={rec['total_turning']:.2f}rad, "
        f"max_curvature={rec['max_curvature']:.3g}/m, clearance={clearance}"
    )


def _csv(text: str) -> list[str]:
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        raise argparse.ArgumentTypeError("expected a comma-separated list")
    return items


def _bench_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenes", nargs="+", metavar="SCENE", help="scene files or built-in scene names")
    parser.add_argument("--robot", required=True, help="unicycle, single-integrator or double-integrator")
    parser.add_argument("--planners", type=_csv, required=True, metavar="P1,P2,...", help=f"of: {_planner_help()}")
    parser.add_argument("--runs", type=_positive_int, required=True, help="runs per planner and scene")
    parser.add_argument("--time", type=_positive_float, required=True, metavar="SECONDS", help="time per run [s]")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory")
    parser.add_argument("--jobs", type=_positive_int, default=1, help="worker processes (default 1)")
    parser.add_argument("--dask", metavar="ADDRESS", help="run the shards on this Dask scheduler")
    parser.add_argument("--seed", type=_positive_int, default=1, help="base OMPL seed (default 1)")
    parser.add_argument(
        "--iterations",
        type=_positive_int,
        default=None,
        metavar="N",
        help=(
            "also stop our planners after N iterations: runs then repeat bit for bit for any --jobs"
            " on the same machine (across machines: up to rounding)"
        ),
    )
    parser.add_argument("--no-plots", action="store_true", help="skip the figures")
    _add_setting_options(parser)


def _bench_run(args: argparse.Namespace) -> int:
    from cbf_ompl.benchmark import run_benchmark
    from cbf_ompl.planners import get_spec

    for name in args.planners:
        get_spec(name)
    _check_output("--out", args.out, directory=True)
    problems = [_load_problem(scene_arg, args.robot, args) for scene_arg in args.scenes]
    params = _planner_settings(args, args.planners, problems[0][0], problems[0][1])
    scenes = list(args.scenes)
    if args.start is not None or args.goal is not None:
        # The workers load scenes by name or path: give them the changed scenes as files.
        folder = args.out / "scenes"
        folder.mkdir(parents=True, exist_ok=True)
        scenes = []
        for scene_arg, (scene, _, _) in zip(args.scenes, problems):
            path = folder / f"{Path(scene_arg).stem}.toml"
            scene.write(path)
            scenes.append(str(path))
    summary = run_benchmark(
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
        robot_params=problems[0][2],
    )
    shown = {k: v for k, v in summary.items() if k not in ("outcome", "logs")}
    shown["logs"] = f"{args.out / 'logs'} ({len(summary['logs'])} files)"
    for line in _summary_lines(shown):
        print(line)
    print(f"{PROG}: {summary['outcome']}", file=sys.stderr)
    return EXIT_CRASHED if summary["crashed"] else EXIT_OK


def _plot_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("db", type=Path, metavar="DB", help="a benchmark.db written by 'cbf-ompl bench'")
    parser.add_argument("--out", type=Path, metavar="DIR", help="where to write the figures (default: beside DB)")


def _plot_run(args: argparse.Namespace) -> int:
    from cbf_ompl.plotting import plot_benchmark

    if args.out is not None:
        _check_output("--out", args.out, directory=True)
    for path in plot_benchmark(args.db, args.out):
        print(path)
    return EXIT_OK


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
