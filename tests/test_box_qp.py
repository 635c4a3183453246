"""The closed-form box optima of cbf_ompl.box_qp against an exact QP solver."""

from __future__ import annotations

import math

import numpy as np
import pytest
import quadprog
from hypothesis import given, settings
from hypothesis import strategies as st

from cbf_ompl import load_scene, make_robot
from cbf_ompl.box_qp import _segment, box_clf_minimum, box_projection, line_clf_minimum, line_projection
from cbf_ompl.scalar_kernel import ScalarKernel

finite = st.floats(-5.0, 5.0, allow_nan=False)


@st.composite
def frames(draw: st.DrawFn) -> tuple[float, float, float, float, float, float]:
    th = draw(st.floats(-math.pi, math.pi))
    lo0 = draw(st.floats(-2.0, 0.0))
    lo1 = draw(st.floats(-2.0, 0.0))
    return (
        math.cos(th),
        math.sin(th),
        lo0,
        lo0 + draw(st.floats(0.01, 3.0)),
        lo1,
        lo1 + draw(st.floats(0.01, 3.0)),
    )


def _box_rows(frame: tuple[float, ...], nvar: int) -> tuple[np.ndarray, np.ndarray]:
    """quadprog's C^T x >= b for lo <= R u <= hi."""
    c, s, lo0, hi0, lo1, hi1 = frame
    pad = [0.0] * (nvar - 2)
    rows = [[c, s, *pad], [-c, -s, *pad], [-s, c, *pad], [s, -c, *pad]]
    return np.array(rows, dtype=float), np.array([lo0, -hi0, lo1, -hi1])


@settings(max_examples=300, deadline=None)
@given(frames(), finite, finite)
def test_box_projection_is_the_qp_optimum(frame: tuple[float, ...], u0: float, u1: float) -> None:
    C, b = _box_rows(frame, 2)
    x = quadprog.solve_qp(2.0 * np.eye(2), 2.0 * np.array([u0, u1]), C.T, b)[0]
    np.testing.assert_allclose(box_projection(frame, u0, u1), x, atol=1e-9)


@settings(max_examples=500, deadline=None)
@given(frames(), finite, finite, finite, finite, finite, st.sampled_from([1.0, 10.0, 1e3, 1e4]))
def test_box_clf_minimum_is_the_qp_optimum(
    frame: tuple[float, ...], un0: float, un1: float, L0: float, L1: float, beta: float, w: float
) -> None:
    # min |u - un|^2 + w d^2  s.t.  L.u - d <= beta, box; variables (u0, u1, d).
    C, b = _box_rows(frame, 3)
    C = np.vstack([C, [-L0, -L1, 1.0]])
    b = np.append(b, -beta)
    G = np.diag([2.0, 2.0, 2.0 * w])
    x = quadprog.solve_qp(G, np.array([2.0 * un0, 2.0 * un1, 0.0]), C.T, b)[0]
    u = box_clf_minimum(frame, un0, un1, L0, L1, beta, w)
    # Compare objective values (exact) and points (the optimum is unique).
    def cost(v: tuple[float, float]) -> float:
        d = max(0.0, L0 * v[0] + L1 * v[1] - beta)
        return (v[0] - un0) ** 2 + (v[1] - un1) ** 2 + w * d * d

    assert cost(u) <= cost((float(x[0]), float(x[1]))) + 1e-9 * (1.0 + cost(u))
    np.testing.assert_allclose(u, x[:2], atol=1e-7)


@pytest.mark.parametrize("robot_name", ["unicycle", "single-integrator", "double-integrator"])
def test_kernel_qps_agree_with_and_without_box_frames(robot_name: str) -> None:
    """The kernel's QP answers are the same whether the box optimum or DAQP gives them."""
    scene = load_scene("clutter")
    robot = make_robot(robot_name)
    kw = dict(dt=0.05, alpha1=1.0, alpha2=1.0, margin=0.0, clf_rate=2.0, slack_weight=1e3, max_backtracks=4)
    with_box = ScalarKernel(robot, scene.barriers(), **kw)
    without = ScalarKernel(robot, scene.barriers(), box_frames=False, **kw)
    rng = np.random.default_rng(3)
    (x0, x1), (y0, y1) = scene.bounds
    compared = 0
    for _ in range(400):
        q = [rng.uniform(x0, x1), rng.uniform(y0, y1)] + list(rng.uniform(-0.8, 0.8, robot.state_dim - 2))
        q = tuple(float(v) for v in q)
        h = with_box.barrier_values(q[0], q[1])
        if not with_box.start_ok(h):
            continue
        rows, _, _ = with_box._rows(q, h)
        ur = tuple(float(v) for v in rng.normal(size=2) * 2.0)
        a = with_box._qp(q, rows, *ur)
        b = without._qp(q, rows, *ur)
        assert (a is None) == (b is None)
        if a is not None:
            np.testing.assert_allclose(a, b, atol=1e-7)
        L = tuple(float(v) for v in rng.normal(size=2))
        beta = float(rng.normal())
        a = with_box._qp_clf(q, rows, ur[0], ur[1], L[0], L[1], beta)
        b = without._qp_clf(q, rows, ur[0], ur[1], L[0], L[1], beta)
        assert (a is None) == (b is None)
        if a is not None:
            np.testing.assert_allclose(a, b, atol=1e-6)
            compared += 1
    assert compared > 100


def _one_row_case(ang: float, off: float) -> tuple[float, float, float]:
    """A barrier row a.u <= b with unit normal at angle ``ang``, offset ``off``."""
    return math.cos(ang), math.sin(ang), off


def _clearly_broken(a0: float, a1: float, b: float, u: tuple[float, float]) -> bool:
    """Broken beyond the kernel's verification tolerance (only then does it use the line case)."""
    return a0 * u[0] + a1 * u[1] > b + 1e-7 * (1.0 + abs(b))


def _well_posed(frame: tuple[float, ...], a0: float, a1: float, b: float) -> bool:
    """The row's line crosses the box along more than a point.

    Where it only touches the box the feasible set is a point, and solutions
    feasible to a solver's tolerance can be far from it (and far cheaper),
    so an exact comparison with quadprog means nothing there.
    """
    seg = _segment(frame, a0, a1, b)  # type: ignore[arg-type]
    if seg is None or math.hypot(seg[2], seg[3]) * (seg[5] - seg[4]) <= 1e-3:
        return False
    # A row nearly parallel to a side of the box leaves a sliver that solvers
    # declare infeasible or cross by their tolerance.
    c, s = frame[0], frame[1]
    al0, al1 = c * a0 + s * a1, -s * a0 + c * a1
    return min(abs(al0), abs(al1)) > 1e-3 * math.hypot(al0, al1)


def _qp(G: np.ndarray, a: np.ndarray, C: np.ndarray, lb: np.ndarray) -> np.ndarray | None:
    try:
        return quadprog.solve_qp(G, a, C.T, lb)[0]
    except ValueError:  # infeasible
        return None


@settings(max_examples=400, deadline=None)
@given(frames(), finite, finite, st.floats(-math.pi, math.pi), st.floats(-2.0, 2.0))
def test_line_projection_is_the_qp_optimum(
    frame: tuple[float, ...], u0: float, u1: float, ang: float, off: float
) -> None:
    a0, a1, b = _one_row_case(ang, off)
    if not _clearly_broken(a0, a1, b, box_projection(frame, u0, u1)) or not _well_posed(frame, a0, a1, b):
        return  # the box optimum is taken (the line case does not arise), or degenerate
    C, lb = _box_rows(frame, 2)
    x = _qp(2.0 * np.eye(2), 2.0 * np.array([u0, u1]), np.vstack([C, [-a0, -a1]]), np.append(lb, -b))
    got = line_projection(frame, u0, u1, a0, a1, b)
    # None sends the problem to DAQP, which is always correct; an answer must be the optimum.
    if got is not None:
        assert x is not None
        np.testing.assert_allclose(got, x, atol=1e-7)


@settings(max_examples=400, deadline=None)
@given(
    frames(), finite, finite, finite, finite, finite, st.sampled_from([1.0, 1e3]),
    st.floats(-math.pi, math.pi), st.floats(-2.0, 2.0),
)
def test_line_clf_minimum_is_the_qp_optimum(
    frame: tuple[float, ...], un0: float, un1: float, L0: float, L1: float, beta: float, w: float,
    ang: float, off: float,
) -> None:
    a0, a1, b = _one_row_case(ang, off)
    if not _clearly_broken(a0, a1, b, box_clf_minimum(frame, un0, un1, L0, L1, beta, w)):
        return
    if not _well_posed(frame, a0, a1, b):
        return
    C, lb = _box_rows(frame, 3)
    C = np.vstack([C, [-L0, -L1, 1.0], [-a0, -a1, 0.0]])
    x = _qp(np.diag([2.0, 2.0, 2.0 * w]), np.array([2.0 * un0, 2.0 * un1, 0.0]), C, np.append(lb, [-beta, -b]))
    got = line_clf_minimum(frame, un0, un1, L0, L1, beta, w, a0, a1, b)
    if got is not None:
        assert x is not None
        np.testing.assert_allclose(got, x[:2], atol=1e-6)


def test_line_cases_answer_almost_every_feasible_problem() -> None:
    """The closed form is not vacuous: it settles the feasible one-row problems (DAQP gets the rest)."""
    rng = np.random.default_rng(8)
    feasible = answered = 0
    for _ in range(3000):
        th = rng.uniform(-math.pi, math.pi)
        frame = (math.cos(th), math.sin(th), 0.0, 1.0, -0.6, 0.6)
        un = rng.normal(size=2)
        L = rng.normal(size=2) * 2.0
        beta = float(rng.normal())
        a0, a1, b = _one_row_case(float(rng.uniform(-math.pi, math.pi)), float(rng.uniform(-0.5, 1.0)))
        if not _clearly_broken(a0, a1, b, box_clf_minimum(frame, *un, *L, beta, 1e3)):
            continue
        C, lb = _box_rows(frame, 3)
        C = np.vstack([C, [-L[0], -L[1], 1.0], [-a0, -a1, 0.0]])
        x = _qp(np.diag([2.0, 2.0, 2e3]), np.array([2.0 * un[0], 2.0 * un[1], 0.0]), C, np.append(lb, [-beta, -b]))
        if x is None:
            continue
        feasible += 1
        got = line_clf_minimum(frame, *un, *L, beta, 1e3, a0, a1, b)
        if got is not None:
            answered += 1
            np.testing.assert_allclose(got, x[:2], atol=1e-6)
    assert feasible > 300
    assert answered >= 0.99 * feasible


@settings(max_examples=400, deadline=None)
@given(
    frames(), finite, finite, finite, finite, finite, st.sampled_from([1.0, 1e3]),
    st.sampled_from([(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)]), st.floats(-2.0, 2.0),
    st.floats(0.1, 5.0),
)
def test_line_clf_minimum_for_rows_along_the_frame(
    frame: tuple[float, ...], un0: float, un1: float, L0: float, L1: float, beta: float, w: float,
    axis: tuple[float, float], off: float, scale: float,
) -> None:
    """The unicycle's barrier rows, -(grad h . e) e . u <= b, are parallel to the frame's first axis."""
    c, s = frame[0], frame[1]
    # a = R^T alpha for alpha along a frame axis.
    al0, al1 = scale * axis[0], scale * axis[1]
    a0, a1, b = c * al0 - s * al1, s * al0 + c * al1, off
    if not _clearly_broken(a0, a1, b, box_clf_minimum(frame, un0, un1, L0, L1, beta, w)):
        return
    seg = _segment(frame, a0, a1, b)  # type: ignore[arg-type]
    if seg is None or math.hypot(seg[2], seg[3]) * (seg[5] - seg[4]) <= 1e-3:
        return
    C, lb = _box_rows(frame, 3)
    C = np.vstack([C, [-L0, -L1, 1.0], [-a0, -a1, 0.0]])
    x = _qp(np.diag([2.0, 2.0, 2.0 * w]), np.array([2.0 * un0, 2.0 * un1, 0.0]), C, np.append(lb, [-beta, -b]))
    got = line_clf_minimum(frame, un0, un1, L0, L1, beta, w, a0, a1, b)
    assert got is not None and x is not None
    np.testing.assert_allclose(got, x[:2], atol=1e-6)
