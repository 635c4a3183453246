"""Options, argument types, early checks and output formatting shared by the ``cbf-ompl`` subcommands.

Everything a command is given is checked here before long work starts:
argument types fail as argparse usage errors, files and folders that cannot
be written and bad scene, robot or planner values fail as one-line
:class:`~cbf_ompl.exceptions.ParameterError` reports. The heavy parts of the
library are imported inside the functions, so that ``cbf-ompl --help`` stays
fast.
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import threading
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from ..exceptions import ParameterError
from .cli_registry import PROG

__all__ = [
    "add_setting_options",
    "build_planner",
    "check_not_an_input",
    "check_output_file",
    "check_planner_forms",
    "check_writable",
    "comma_separated",
    "coordinates",
    "figure_suffixes",
    "format_value",
    "load_problem",
    "planner_names_text",
    "planner_settings",
    "positive_float",
    "positive_int",
    "stop_on_signals",
    "summary_lines",
    "time_limit",
]


# ---------------------------------------------------------------------------
# argument types
# ---------------------------------------------------------------------------


def positive_float(text: str) -> float:
    """Argparse type: a positive finite number.

    Parameters
    ----------
    text
        The option's text.

    Returns
    -------
    float
        The number.

    Raises
    ------
    argparse.ArgumentTypeError
        If ``text`` is no number, or not in ``(0, inf)``.
    """
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0.0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {text!r}")
    return value


def time_limit(text: str) -> float:
    """Argparse type of ``--time``: a positive number of seconds, at most :data:`~cbf_ompl.app.plan.MAX_TIME_LIMIT`.

    Raises
    ------
    argparse.ArgumentTypeError
        If ``text`` is no number, not positive, or above the limit.
    """
    value = positive_float(text)
    from .plan import MAX_TIME_LIMIT

    if value > MAX_TIME_LIMIT:
        raise argparse.ArgumentTypeError(
            f"must be at most {MAX_TIME_LIMIT:g} seconds, got {text!r} (OMPL's timed termination condition"
            " overflows beyond about 7e9 s and would stop the planner at once)"
        )
    return value


def positive_int(text: str) -> int:
    """Argparse type: a positive integer (seeds, run counts, jobs).

    Parameters
    ----------
    text
        The option's text.

    Returns
    -------
    int
        The integer, at least 1.

    Raises
    ------
    argparse.ArgumentTypeError
        If ``text`` is no integer or below 1.
    """
    # OMPL ignores seed 0 (it then seeds from the clock), so a seed must be
    # positive for a run to be repeatable.
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return value


def coordinates(text: str) -> list[float]:
    """``X,Y[,...]`` as floats (argparse type of ``--start`` and ``--goal``)."""
    items = [t.strip() for t in text.split(",")]
    try:
        return [float(t) for t in items]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers X,Y[,...], got {text!r}") from None


def comma_separated(text: str) -> list[str]:
    """Argparse type: a non-empty comma-separated list (``--planners P1,P2``).

    Parameters
    ----------
    text
        The option's text; blank items are dropped.

    Returns
    -------
    list of str
        The stripped items.

    Raises
    ------
    argparse.ArgumentTypeError
        If no item is left.
    """
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        raise argparse.ArgumentTypeError("expected a comma-separated list")
    return items


# ---------------------------------------------------------------------------
# options shared by several commands
# ---------------------------------------------------------------------------


def add_setting_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--param``, ``--robot-param``, ``--start`` and ``--goal`` (shared by ``demo``, ``plan``, ``bench``).

    Parameters
    ----------
    parser
        The subcommand's parser.
    """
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
        "--start", type=coordinates, metavar="X,Y[,...]",
        help="replace the scene's start (as its start key: X,Y or X,Y,Z in 3-D)",
    )
    parser.add_argument(
        "--goal", type=coordinates, metavar="X,Y[,Z]", help="replace the scene's goal centre (one entry per axis)"
    )


def planner_names_text() -> str:
    """The registry's planner names, comma-separated, for option help texts."""
    from .planners import planner_names

    return ", ".join(planner_names())


# ---------------------------------------------------------------------------
# early checks: everything fails before long work starts
# ---------------------------------------------------------------------------


def check_writable(field: str, path: Path, *, directory: bool = False) -> None:
    """Fail early, with a one-line error, if ``path`` (a file, or a folder) cannot be written.

    Creates the folder (``path`` itself when ``directory``, else its parent)
    and writes and removes a probe file in it.

    Raises
    ------
    ParameterError
        On field ``field`` when the folder cannot be created or written.
    """
    folder = path if directory else path.parent
    if not directory and path.is_dir():
        raise ParameterError(field, str(path), "is a folder; give a file name")
    if directory and path.exists() and not path.is_dir():
        raise ParameterError(field, str(path), "is a file, not a folder")
    # mkdir under a file says only "File exists": name the file instead.
    for parent in (folder, *folder.parents):
        if parent.exists():
            if not parent.is_dir():
                raise ParameterError(field, str(path), f"cannot write there: {parent} is a file, not a folder")
            break
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".{PROG}-write-test"
        probe.write_text("", encoding="utf-8")
        probe.unlink()
    except OSError as e:
        raise ParameterError(field, str(path), f"cannot write there: {e.strerror or e}") from e


def check_not_an_input(field: str, path: Path, inputs: Sequence[str | Path | None]) -> None:
    """Refuse an output path that is one of the input files (``--json`` onto the scene would overwrite it).

    Raises
    ------
    ParameterError
        On field ``field`` when ``path`` is (or links to) one of ``inputs``.
    """
    target = path.expanduser()
    for item in inputs:
        if item is None:
            continue
        source = Path(item).expanduser()
        try:
            same = source.exists() and target.exists() and target.samefile(source)
        except OSError:
            same = False
        if same or target.resolve() == source.resolve():
            raise ParameterError(field, str(path), f"is an input ({source}); writing there would overwrite it")


def figure_suffixes() -> list[str]:
    """File extensions matplotlib can write (``savefig`` picks the format from them)."""
    from matplotlib.backend_bases import FigureCanvasBase

    return sorted(f".{ext}" for ext in FigureCanvasBase.get_supported_filetypes())


def check_output_file(field: str, path: Path, suffixes: Sequence[str]) -> None:
    """Fail early if ``path`` has none of ``suffixes`` or its folder cannot be written.

    Raises
    ------
    ParameterError
        On field ``field``.
    """
    if path.suffix.lower() not in suffixes:
        what = f"extension {path.suffix!r}" if path.suffix else "no extension"
        raise ParameterError(field, str(path), f"{what}; the format is chosen by one of {', '.join(suffixes)}")
    check_writable(field, path)


def load_problem(scene_arg: str, robot_name: str, args: argparse.Namespace) -> tuple[Any, Any, dict[str, Any]]:
    """Scene (with ``--start``/``--goal``), robot (with ``--robot-param``) and the typed robot parameters."""
    from .planner_params import parse_assignments, parse_robot_params
    from ..robots import robot_for_scene
    from ..geometry.builtin_scenes import load_scene

    from ..exceptions import SceneError

    robot_params = parse_robot_params(robot_name, parse_assignments(args.robot_param, "--robot-param"))
    scene = load_scene(scene_arg)
    try:
        # The robot in the scene's dimension: --robot single-integrator on a
        # 3-D scene is the 3-D single integrator.
        robot = robot_for_scene(robot_name, scene, **robot_params)
    except ParameterError as e:
        if e.field not in robot_params:
            raise
        raise ParameterError(f"--robot-param {e.field}", e.value, e.reason) from e
    try:
        if args.start is not None or args.goal is not None:
            scene = scene.with_start_goal(args.start, args.goal)
        scene.check_problem(robot.state_dim, robot)
    except SceneError as e:
        if e.source is not None:
            raise
        # Name the scene: with several (bench), a bad --goal fits some only.
        raise SceneError(e.field, e.value, e.reason, source=scene_arg) from None
    return scene, robot, robot_params


def check_planner_forms(planners: Sequence[str], scene: Any, scene_arg: str) -> None:
    """Every planner has a form of the scene's dimension (:meth:`PlannerSpec.check_scene`), before planning."""
    from .planners import get_spec

    for name in planners:
        get_spec(name).check_scene(scene, scene_arg)


def planner_settings(
    args: argparse.Namespace, planners: Sequence[str], scene: Any, robot: Any
) -> dict[str, dict[str, Any]]:
    """``--param`` values per planner, checked as building the planner would check them, so a bad value fails now.

    No setup and no planner is built for it
    (:func:`~cbf_ompl.app.planners.check_param_values`); the runs build each
    planner once, and the problem was checked once (:func:`load_problem`).
    """
    from .planner_params import parse_assignments, resolve_planner_params
    from .planners import check_param_values

    check_planner_forms(planners, scene, scene.name)
    params = resolve_planner_params(planners, parse_assignments(args.param, "--param"))
    for name, values in params.items():
        if values:
            try:
                check_param_values(name, robot, values)
            except ParameterError as e:
                raise ParameterError(f"--param {name}.{e.field}", e.value, e.reason) from e
    return params


def build_planner(args: argparse.Namespace, name: str, scene: Any, robot: Any) -> tuple[Any, Any]:
    """The run's ``(setup, planner)``, built once with the ``--param`` values and seeded with ``--seed``.

    A bad value fails here, before planning; the problem is not checked
    again (:func:`load_problem` has).
    """
    from .planner_params import parse_assignments, resolve_planner_params
    from .planners import build

    values = resolve_planner_params([name], parse_assignments(args.param, "--param"))[name]
    try:
        return build(name, scene, robot, seed=args.seed, params=values, check=False, horizon=_horizon(args, scene))
    except ParameterError as e:
        if e.field == "horizon":
            raise ParameterError("--horizon", e.value, e.reason) from e
        if not values:
            raise
        raise ParameterError(f"--param {name}.{e.field}", e.value, e.reason) from e


def _horizon(args: argparse.Namespace, scene: Any) -> float | None:
    """``--horizon`` where the command has it; refused on a static scene (it would be silently ignored)."""
    horizon = getattr(args, "horizon", None)
    if horizon is not None and not scene.is_moving:
        raise ParameterError("--horizon", horizon, "applies to moving scenes only (this scene's obstacles stand still)")
    return horizon


# ---------------------------------------------------------------------------
# running and output
# ---------------------------------------------------------------------------


@contextlib.contextmanager
def stop_on_signals() -> Iterator[threading.Event]:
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


def format_value(value: object) -> str:
    """One summary value as text: ``-`` for none, ``yes``/``no``, 6 significant digits, lists in brackets.

    Parameters
    ----------
    value
        A summary value (numpy arrays and scalars included).

    Returns
    -------
    str
        Its text.
    """
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        return format_value(value.tolist())
    return str(value)


def summary_lines(summary: Mapping[str, object], indent: str = "") -> list[str]:
    """Format a summary dict as aligned ``key: value`` lines; nested dicts indent."""
    if not summary:
        return []
    width = max(len(str(key)) for key in summary)
    lines: list[str] = []
    for key, value in summary.items():
        if isinstance(value, Mapping):
            lines.append(f"{indent}{key}:")
            lines.extend(summary_lines(value, indent + "  "))
        else:
            label = f"{key}:"
            lines.append(f"{indent}{label:<{width + 1}} {format_value(value)}")
    return lines
