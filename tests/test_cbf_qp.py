"""Tests of cbf_ompl.steering.cbf_qp: HOCBF rows, the CBF-QP and the CLF-CBF-QP.

- :func:`barrier_constraints` rows are checked against finite-difference
  Lie derivatives of the barrier *values* along the dynamics (relative
  degree 1: :math:`\\dot h + \\alpha_1 h`; relative degree 2:
  :math:`\\dot\\psi_1 + \\alpha_2\\psi_1` with :math:`\\psi_1` itself a finite
  difference).
- :meth:`CbfQpFilter.filter` and :meth:`CbfQpFilter.filter_clf` are checked
  for feasibility, for the exact shortcut (``u_ref`` returned untouched when
  admissible), and for optimality against both a second QP backend and an
  independent brute-force active-set enumeration written here.
- Infeasible problems give ``found=False`` and NaN rows, never an exception.
"""

from __future__ import annotations

from collections.abc import Callable
from itertools import combinations

import numpy as np
import pytest
from numpy.typing import NDArray

from cbf_ompl.geometry.barriers import BarrierSet, HalfPlaneBarrier
from cbf_ompl.geometry.shapes.ellipse import EllipseBarrier
from cbf_ompl.steering import CbfQpFilter, ClassKGains, barrier_constraints
from cbf_ompl.exceptions import BackendError, ParameterError
from cbf_ompl.qp import QPProblem, available_backends, get_backend
from cbf_ompl.robots import DoubleIntegrator, Robot, SingleIntegrator, Unicycle, make_robot

FloatArray = NDArray[np.float64]

ROBOT_NAMES = ["unicycle", "single-integrator", "double-integrator"]
#: Backends the filter is exercised with (those installed).
BACKENDS = [b for b in ("daqp", "proxqp", "quadprog") if b in available_backends()]
DT = 0.05


# --------------------------------------------------------------------------- scenes and states


def make_barriers(rng: np.random.Generator) -> BarrierSet:
    """Four random ellipses inside the box [-5, 5]^2, and the box."""
    centers = rng.uniform(-3.0, 3.0, size=(4, 2))
    semi = rng.uniform(0.3, 1.5, size=(4, 2))
    semi[0, 1] = semi[0, 0]  # one circle
    angles = rng.uniform(-np.pi, np.pi, size=4)
    return BarrierSet([EllipseBarrier(centers, semi, angles), HalfPlaneBarrier.from_box([[-5.0, 5.0], [-5.0, 5.0]])])


def near_obstacle_states(robot: Robot, barriers: BarrierSet, rng: np.random.Generator, n: int) -> FloatArray:
    """``n`` safe states whose smallest barrier value is below 1 (close to something)."""
    out: list[FloatArray] = []
    while len(out) < n:
        p = rng.uniform(-5.0, 5.0, size=(256, 2))
        ok = barriers.is_safe(p) & (barriers.min_value(p) < 1.0)
        out.extend(p[ok])
    q = np.zeros((n, robot.state_dim))
    q[:, :2] = np.array(out[:n])
    if isinstance(robot, Unicycle):
        q[:, 2] = rng.uniform(-np.pi, np.pi, size=n)
    elif isinstance(robot, DoubleIntegrator):
        q[:, 2:] = rng.uniform(-0.5 * robot.v_max, 0.5 * robot.v_max, size=(n, 2))
    return q


def qdot(robot: Robot, q: FloatArray, u: FloatArray) -> FloatArray:
    return robot.f(q) + np.einsum("nij,nj->ni", robot.g(q), u)


def fd_along(fun: Callable[[FloatArray], FloatArray], q: FloatArray, direction: FloatArray, eps: float) -> FloatArray:
    """Central difference of ``fun`` along per-row ``direction``."""
    return (fun(q + eps * direction) - fun(q - eps * direction)) / (2.0 * eps)


# --------------------------------------------------------------------------- independent QP


#: Active sets whose equilibrated KKT matrix (see :func:`brute_force_qp`) has a
#: larger 2-norm condition number are skipped. Over this module's problems the
#: condition numbers fall below 1e10 or above 1e14 (rows parallel up to
#: rounding), and every minimiser's set is below 3e5.
KKT_CONDITION_LIMIT = 1e12


def brute_force_qp(P: FloatArray, c: FloatArray, G: FloatArray, h: FloatArray) -> FloatArray | None:
    """Minimise ``x^T P x / 2 + c^T x`` s.t. ``G x <= h`` by enumerating active sets.

    For a strictly convex QP the minimiser solves the equality-constrained
    problem of some linearly independent set of at most ``n`` active rows,
    so the best feasible KKT point over all such sets is the minimiser.
    Returns None if no candidate is feasible.

    Independence is judged by the condition number of the KKT matrix of the
    equilibrated problem (variables scaled by :math:`D = \\mathrm{diag}(P)^{-1/2}`,
    rows scaled to unit norm), and a set above :data:`KKT_CONDITION_LIMIT` is
    skipped, never solved. ``matrix_rank`` of the rows alone is not enough:
    the unicycle's barrier rows are multiples of its heading ``e`` computed
    with rounding, so two of them can be parallel up to a last-bit error
    that ``matrix_rank`` passes as independent, and ``np.linalg.solve`` then
    meets an exact zero pivot or not depending on the machine (issue 12).
    Skipping such a set loses no minimiser: rows parallel up to rounding
    either meet far outside the feasible set (the candidate would be
    infeasible) or coincide up to rounding (a smaller, independent subset
    has the same minimiser to rounding). The condition number comes from an
    SVD, which never raises on a singular matrix, and a set below the limit
    is far from singular, so ``np.linalg.solve`` cannot meet a zero pivot
    on any machine.
    """
    n, m = len(c), len(h)
    d = 1.0 / np.sqrt(np.diag(P))
    P_eq = P * d[:, None] * d[None, :]
    G_d = G * d[None, :]
    norms = np.linalg.norm(G_d, axis=1)
    # A zero row has no direction: a set that contains it is singular (its
    # KKT matrix has a zero row), whatever it is scaled by.
    scale = np.where(norms > 0.0, norms, 1.0)
    G_eq, h_eq = G_d / scale[:, None], h / scale
    best_x, best_cost = None, np.inf
    for k in range(min(n, m) + 1):
        for S in combinations(range(m), k):
            idx = list(S)
            kkt = np.zeros((n + k, n + k))
            kkt[:n, :n] = P_eq
            kkt[:n, n:] = G_eq[idx].T
            kkt[n:, :n] = G_eq[idx]
            if not np.linalg.cond(kkt) <= KKT_CONDITION_LIMIT:  # also NaN
                continue
            try:
                sol = np.linalg.solve(kkt, np.concatenate([-d * c, h_eq[idx]]))
            except np.linalg.LinAlgError:
                continue  # rows dependent to rounding (rank passed): another active set covers it
            x = d * sol[:n]
            if np.all(G @ x <= h + 1e-9 * (1.0 + np.abs(h))):
                cost = 0.5 * x @ P @ x + c @ x
                if cost < best_cost:
                    best_x, best_cost = x, cost
    return best_x


def rows_with_bounds(
    A: FloatArray, b: FloatArray, lb: FloatArray | None, ub: FloatArray | None, m: int
) -> tuple[FloatArray, FloatArray]:
    """One problem's rows with its finite bounds appended as rows."""
    G, h = [A], [b]
    eye = np.eye(m)
    if ub is not None:
        G.append(eye)
        h.append(ub)
    if lb is not None:
        G.append(-eye)
        h.append(-lb)
    return np.vstack(G), np.concatenate(h)


def max_violation(u: FloatArray, A: FloatArray, b: FloatArray, lb: FloatArray | None, ub: FloatArray | None) -> FloatArray:
    """Largest relative violation of rows and bounds per problem."""
    v = (np.einsum("nkm,nm->nk", A, u) - b) / (1.0 + np.abs(b))
    worst = v.max(axis=1, initial=-np.inf)
    if lb is not None:
        worst = np.maximum(worst, ((lb - u) / (1.0 + np.abs(lb))).max(axis=1))
    if ub is not None:
        worst = np.maximum(worst, ((u - ub) / (1.0 + np.abs(ub))).max(axis=1))
    return worst


def _rows(
    lb: FloatArray | None, ub: FloatArray | None, rows: NDArray[np.bool_]
) -> tuple[FloatArray | None, FloatArray | None]:
    """The bounds restricted to ``rows`` (None stays None)."""
    return (None if lb is None else lb[rows]), (None if ub is None else ub[rows])


#: Issue 12: the rows and right-hand sides of problem 17 of
#: ``test_filter_is_feasible_optimal_and_shortcut_exact[unicycle-*]`` (seed 23),
#: on which the oracle raised ``LinAlgError: Singular matrix`` on an AMD EPYC.
#: Rows 0-7 are barrier rows, multiples of the heading ``e`` up to rounding
#: (rows 4-7, the box, come in exact negative pairs); rows 8-9 are ``e.u <= 1``
#: and ``-e.u <= 0``; rows 10-11 are ``-+n.u / d <= 3``.
ISSUE_12_ROWS = np.array(
    [
        [0.13950986286760692, -0.167242011316726],
        [-0.1134730756930713, 0.13602956105844566],
        [-1.4635283643918027, 1.7544524971129876],
        [2.4251460370258577, -2.9072231355706224],
        [-0.41032711563887914, 0.49189305119137133],
        [0.41032711563887914, -0.49189305119137133],
        [0.49189305119137133, -0.5896728843611209],
        [-0.49189305119137133, 0.5896728843611209],
        [-0.6405678072139429, 0.7679016111202794],
        [0.6405678072139429, -0.7679016111202794],
        [-3.839508055601397, -3.2028390360697143],
        [3.839508055601397, 3.2028390360697143],
    ]
)
ISSUE_12_RHS = np.array(
    [
        0.07041805610548613,
        54.27439078785286,
        2.0726857481737904,
        50.55454750816107,
        6.984376320385089,
        3.0156236796149107,
        6.724211394500347,
        3.2757886054996526,
        1.0,
        -0.0,
        3.0,
        3.0,
    ]
)
ISSUE_12_REFERENCE = np.array([2.4446798167082697, 1.2023628914228743])


def frame_box_projection(G: FloatArray, h: FloatArray, u_ref: FloatArray) -> FloatArray:
    """The projection of ``u_ref`` onto ``G u <= h`` when every row is parallel to ``e`` or ``n``.

    With :math:`e` the unit direction of the last-but-two row and :math:`n` its
    normal, each row is :math:`a_i e + b_i n` with one of :math:`a_i, b_i`
    zero up to rounding, so the feasible set is a box in the frame
    :math:`(v, w) = (e \\cdot u, n \\cdot u)` and the projection clips each
    coordinate: an answer that enumerates no active sets.
    """
    e = G[-3] / np.linalg.norm(G[-3])
    n = np.array([-e[1], e[0]])
    coord = [float(e @ u_ref), float(n @ u_ref)]
    for axis, direction in enumerate((e, n)):
        lo, hi = -np.inf, np.inf
        for row, rhs in zip(G, h):
            a = float(row @ direction)
            if abs(a) > 1e-9 * np.linalg.norm(row):
                lo, hi = (lo, min(hi, rhs / a)) if a > 0 else (max(lo, rhs / a), hi)
        assert lo <= hi
        coord[axis] = min(max(coord[axis], lo), hi)
    return coord[0] * e + coord[1] * n


def _near_negative(row: FloatArray, ulps: int) -> FloatArray:
    """``-row`` with its second entry moved by ``ulps`` units in the last place."""
    out = -row
    out[1] += ulps * np.spacing(out[1])
    return out


def _issue_12_variants() -> list[tuple[str, FloatArray, FloatArray]]:
    """``(name, G, h)``: the issue's rows as they are, and its row pairs as exact and near negatives.

    Each pair ``r, r'`` (``r' = -r`` or nearly) gets right-hand sides
    ``0.8 |r|, 0.1 |r|``, a slab of width 0.9 in ``v = e.u``; the slabs and
    the input box of rows 8-11 leave ``0 <= v <= 0.1``. In the ``zero-width``
    variant the first pair is ``v = 0.05`` exactly.
    """
    # +-(0.410, -0.492), +-(0.492, -0.590), +-(0.641, -0.768)
    pairs = [ISSUE_12_ROWS[4], ISSUE_12_ROWS[6], ISSUE_12_ROWS[8]]
    box_rows, box_rhs = ISSUE_12_ROWS[8:], ISSUE_12_RHS[8:]

    def stacked(partner: Callable[[FloatArray], FloatArray], zero_width: bool = False) -> tuple[FloatArray, FloatArray]:
        G = np.vstack([np.vstack([r, partner(r)]) for r in pairs] + [box_rows])
        slabs = [np.array([0.8, 0.1]) * np.linalg.norm(r) for r in pairs]
        if zero_width:
            slabs[0] = np.array([0.05, -0.05]) * np.linalg.norm(pairs[0])
        return G, np.concatenate(slabs + [box_rhs])

    out = [("issue rows", ISSUE_12_ROWS, ISSUE_12_RHS)]
    out.append(("exact negative pairs", *stacked(np.negative)))
    out.append(("exact negative pairs, zero-width slab", *stacked(np.negative, zero_width=True)))
    for ulps in (1, 16, 64, 256):
        out.append((f"near-negative pairs, {ulps} ulp", *stacked(lambda r, k=ulps: _near_negative(r, k))))
    return out


@pytest.mark.parametrize("name,G,h", _issue_12_variants(), ids=[v[0] for v in _issue_12_variants()])
def test_oracle_skips_degenerate_active_sets(name: str, G: FloatArray, h: FloatArray) -> None:
    """Issue 12: the oracle never raises on (near-)dependent rows and still finds the minimiser."""
    rng = np.random.default_rng(12)
    for u_ref in [ISSUE_12_REFERENCE, np.zeros(2), *rng.normal(scale=3.0, size=(20, 2))]:
        x = brute_force_qp(2.0 * np.eye(2), -2.0 * u_ref, G, h)
        assert x is not None, f"{name}: {u_ref}"
        np.testing.assert_allclose(x, frame_box_projection(G, h, u_ref), atol=1e-9, err_msg=f"{name}: {u_ref}")
    if name.startswith("near-negative") and not name.endswith(" 1 ulp"):
        # The trap the oracle avoids: matrix_rank passes such a pair as independent.
        assert np.linalg.matrix_rank(G[:2]) == 2


@pytest.fixture(params=ROBOT_NAMES)
def robot(request: pytest.FixtureRequest) -> Robot:
    return make_robot(request.param)


# --------------------------------------------------------------------------- rows


@pytest.mark.parametrize("margin", [0.0, 0.05])
def test_barrier_rows_match_finite_difference_lie_derivatives(robot: Robot, margin: float) -> None:
    rng = np.random.default_rng(20)
    for trial in range(10):
        barriers = make_barriers(rng)
        gains = ClassKGains(alpha1=float(rng.uniform(0.5, 5.0)), alpha2=float(rng.uniform(0.5, 5.0)))
        q = near_obstacle_states(robot, barriers, rng, 30)
        q[:10, :2] = rng.uniform(-5.0, 5.0, size=(10, 2))  # also far away and inside obstacles
        u = rng.normal(scale=2.0, size=(30, robot.control_dim))
        A, b = barrier_constraints(robot, barriers, q, gains, margin)
        assert A.shape == (30, barriers.num_barriers, robot.control_dim)
        assert b.shape == (30, barriers.num_barriers)
        got = b - np.einsum("nkm,nm->nk", A, u)  # the HOCBF expression, >= 0 when the row holds

        def h(x: FloatArray) -> FloatArray:
            return barriers.compute_barrier(robot.position(x)) - margin

        # At and below the margin the rows keep min(h, 1e-13) (the HOCBF of
        # max(h - margin, min(h, 1e-13))); the derivatives are h's own.
        h_held = np.maximum(h(q), np.minimum(h(q) + margin, 1e-13)) if margin else h(q)
        if robot.relative_degree == 1:
            expected = fd_along(h, q, qdot(robot, q, u), 1e-5) + gains.alpha1 * h_held
        else:

            def psi1(x: FloatArray) -> FloatArray:
                return fd_along(h, x, robot.f(x), 1e-4) + gains.alpha1 * h(x)

            psi1_held = fd_along(h, q, robot.f(q), 1e-4) + gains.alpha1 * h_held
            expected = fd_along(psi1, q, qdot(robot, q, u), 1e-3) + gains.alpha2 * psi1_held
        scale = 1.0 + np.abs(expected).max()
        np.testing.assert_allclose(got, expected, rtol=1e-6, atol=1e-6 * scale, err_msg=f"trial {trial}")


def test_barrier_rows_reject_unsupported_relative_degree() -> None:
    class Weird(SingleIntegrator):
        relative_degree = 3

    barriers = make_barriers(np.random.default_rng(21))
    with pytest.raises(ParameterError) as info:
        barrier_constraints(Weird(), barriers, np.zeros((1, 2)), ClassKGains())
    assert "relative_degree" in info.value.field


def test_constraints_stack_barrier_state_and_input_rows(robot: Robot) -> None:
    rng = np.random.default_rng(22)
    barriers = make_barriers(rng)
    filt = CbfQpFilter(robot, barriers, dt=DT)
    q = near_obstacle_states(robot, barriers, rng, 7)
    A, b, lb, ub = filt.constraints(q)
    A_cbf, b_cbf = barrier_constraints(robot, barriers, q, filt.gains)
    A_st, b_st = robot.state_constraints(q, DT)
    A_in, b_in, lb_in, ub_in = robot.input_constraints(q)
    np.testing.assert_array_equal(A, np.concatenate([A_cbf, A_st, A_in], axis=1))
    np.testing.assert_array_equal(b, np.concatenate([b_cbf, b_st, b_in], axis=1))
    assert (lb is None) == (lb_in is None) and (ub is None) == (ub_in is None)


# --------------------------------------------------------------------------- CBF-QP


@pytest.mark.parametrize("backend", BACKENDS)
def test_filter_is_feasible_optimal_and_shortcut_exact(robot: Robot, backend: str) -> None:
    rng = np.random.default_rng(23)
    barriers = make_barriers(rng)
    filt = CbfQpFilter(robot, barriers, dt=DT, backend=backend)
    n = 40
    q = near_obstacle_states(robot, barriers, rng, n)
    u_ref = rng.normal(scale=1.5, size=(n, robot.control_dim))
    u_ref[:10] *= 1e-3  # small references: mostly admissible
    A, b, lb, ub = filt.constraints(q)
    ref_ok = max_violation(u_ref, A, b, lb, ub) <= 0.0
    assert 0 < ref_ok.sum() < n  # both branches are exercised

    res = filt.filter(q, u_ref)
    assert res.u.shape == (n, robot.control_dim)
    assert res.qp_solves == int((~ref_ok).sum())
    np.testing.assert_array_equal(res.used_qp, ~ref_ok)
    # Admissible references are returned bit for bit.
    assert np.all(res.found[ref_ok])
    np.testing.assert_array_equal(res.u[ref_ok], u_ref[ref_ok])
    # Every row and bound holds where a solution was found, and the rest is NaN.
    assert np.all(max_violation(res.u[res.found], A[res.found], b[res.found], *_rows(lb, ub, res.found)) <= 1e-7)
    assert np.all(np.isnan(res.u[~res.found]))
    # The QP's minimiser (or its infeasibility), checked independently.
    m = robot.control_dim
    for i in np.flatnonzero(~ref_ok):
        G, h = rows_with_bounds(A[i], b[i], None if lb is None else lb[i], None if ub is None else ub[i], m)
        x = brute_force_qp(2.0 * np.eye(m), -2.0 * u_ref[i], G, h)
        assert res.found[i] == (x is not None), f"problem {i}"
        if x is not None:
            np.testing.assert_allclose(res.u[i], x, atol=1e-6, err_msg=f"problem {i}")
    # Only the double integrator (which can be too fast to stop) may be infeasible.
    if robot.relative_degree == 1:
        assert np.all(res.found)
    else:
        assert res.found.mean() >= 0.5


def test_filter_matches_across_backends(robot: Robot) -> None:
    if len(BACKENDS) < 2:
        pytest.skip("needs two QP backends")
    rng = np.random.default_rng(24)
    barriers = make_barriers(rng)
    q = near_obstacle_states(robot, barriers, rng, 60)
    u_ref = rng.normal(scale=2.0, size=(60, robot.control_dim))
    results = {b: CbfQpFilter(robot, barriers, dt=DT, backend=b).filter(q, u_ref) for b in BACKENDS}
    first = results[BACKENDS[0]]
    assert first.qp_solves > 0
    for name, res in results.items():
        np.testing.assert_array_equal(res.found, first.found, err_msg=name)
        np.testing.assert_allclose(res.u, first.u, atol=1e-6, err_msg=name)


def test_filter_keeps_reference_when_everything_is_far() -> None:
    robot = make_robot("single-integrator")
    barriers = BarrierSet([EllipseBarrier([[0.0, 0.0]], [[0.5, 0.5]], [0.0])])
    filt = CbfQpFilter(robot, barriers, dt=DT)
    q = np.array([[3.0, 0.0], [0.0, -4.0]])
    u_ref = np.array([[0.3, -0.2], [0.9, 0.9]])
    res = filt.filter(q, u_ref)
    assert res.qp_solves == 0
    np.testing.assert_array_equal(res.u, u_ref)


def test_filter_slows_approach_towards_obstacle() -> None:
    """Heading straight at a circle, the filter removes exactly the excess approach speed."""
    robot = make_robot("single-integrator", v_max=10.0)
    barriers = BarrierSet([EllipseBarrier([[0.0, 0.0]], [[1.0, 1.0]], [0.0])])
    filt = CbfQpFilter(robot, barriers, dt=DT, gains=ClassKGains(alpha1=2.0))
    q = np.array([[2.0, 0.0]])  # h = 3, grad = (4, 0)
    res = filt.filter(q, np.array([[-5.0, 1.0]]))
    # Row: 4 u_x >= -2 * 3  ->  u_x >= -1.5; the tangential part is untouched.
    np.testing.assert_allclose(res.u, [[-1.5, 1.0]], atol=1e-9)


# --------------------------------------------------------------------------- CLF-CBF-QP


def full_clf_problem(
    filt: CbfQpFilter, q: FloatArray, u_nom: FloatArray, V: FloatArray, lf_v: FloatArray, lg_v: FloatArray
) -> list[tuple[FloatArray, FloatArray, FloatArray, FloatArray]]:
    """Per problem (P, c, G, h) of the (u, delta) QP built from the paper's eq. (6), bounds as rows."""
    A, b, lb, ub = filt.constraints(q)
    m = filt.robot.control_dim
    out = []
    for i in range(len(q)):
        G_u, h_u = rows_with_bounds(A[i], b[i], None if lb is None else lb[i], None if ub is None else ub[i], m)
        G = np.zeros((len(h_u) + 1, m + 1))
        G[:-1, :m] = G_u
        G[-1, :m] = lg_v[i]
        G[-1, m] = -1.0
        h = np.concatenate([h_u, [-lf_v[i] - filt.clf_rate * V[i]]])
        P = np.diag([2.0] * m + [2.0 * filt.slack_weight])
        c = np.concatenate([-2.0 * u_nom[i], [0.0]])
        out.append((P, c, G, h))
    return out


def clf_inputs(
    robot: Robot, q: FloatArray, rng: np.random.Generator
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """CLF terms towards random nearby targets (references at the targets, at rest)."""
    target = q.copy()
    target[:, :2] += rng.uniform(-1.5, 1.5, size=(len(q), 2))
    if isinstance(robot, DoubleIntegrator):
        target[:, 2:] = 0.0
    u_ref = rng.uniform(-0.5, 0.5, size=(len(q), robot.control_dim))
    return robot.clf(q, target, target, u_ref)


@pytest.mark.parametrize("backend", BACKENDS)
def test_filter_clf_is_feasible_and_optimal(robot: Robot, backend: str) -> None:
    rng = np.random.default_rng(25)
    barriers = make_barriers(rng)
    filt = CbfQpFilter(robot, barriers, dt=DT, backend=backend, clf_rate=float(rng.uniform(0.5, 3.0)))
    n = 30
    q = near_obstacle_states(robot, barriers, rng, n)
    V, lf_v, lg_v, u_nom = clf_inputs(robot, q, rng)
    res = filt.filter_clf(q, u_nom, V, lf_v, lg_v)
    A, b, lb, ub = filt.constraints(q)
    ok = res.found
    assert np.all(max_violation(res.u[ok], A[ok], b[ok], *_rows(lb, ub, ok)) <= 1e-7)
    assert np.all(np.isnan(res.u[~ok]))
    assert 0 < res.qp_solves <= n
    for i, (P, c, G, h) in enumerate(full_clf_problem(filt, q, u_nom, V, lf_v, lg_v)):
        x = brute_force_qp(P, c, G, h)
        assert res.found[i] == (x is not None), f"problem {i}"
        if x is not None:
            np.testing.assert_allclose(res.u[i], x[: robot.control_dim], atol=1e-6, err_msg=f"problem {i}")
    if robot.relative_degree == 1:
        assert np.all(res.found)
    else:
        assert res.found.mean() >= 0.5


def test_filter_clf_matches_second_backend_on_full_problem(robot: Robot) -> None:
    """The filter (default backend, with its closed-form shortcut) equals a second backend on the whole (u, delta) QP."""
    others = [b for b in BACKENDS if b != "daqp"]
    if not others:
        pytest.skip("needs a second QP backend")
    rng = np.random.default_rng(26)
    barriers = make_barriers(rng)
    filt = CbfQpFilter(robot, barriers, dt=DT)
    q = near_obstacle_states(robot, barriers, rng, 50)
    V, lf_v, lg_v, u_nom = clf_inputs(robot, q, rng)
    res = filt.filter_clf(q, u_nom, V, lf_v, lg_v)
    probs = full_clf_problem(filt, q, u_nom, V, lf_v, lg_v)
    prob = QPProblem(
        P=np.array([p[0] for p in probs]),
        q=np.array([p[1] for p in probs]),
        G=np.array([p[2] for p in probs]),
        h=np.array([p[3] for p in probs]),
    )
    for other in others:
        sol = get_backend(other).solve(prob)
        np.testing.assert_array_equal(res.found, sol.found, err_msg=other)
        assert sol.found.mean() >= 0.5
        np.testing.assert_allclose(
            res.u[res.found], sol.x[sol.found, : robot.control_dim], atol=1e-6, err_msg=other
        )


def test_filter_clf_closed_form_when_unconstrained() -> None:
    """Far from everything the CLF-only closed form is the answer and no QP is solved."""
    robot = make_robot("single-integrator", v_max=100.0)
    barriers = BarrierSet([EllipseBarrier([[50.0, 50.0]], [[0.5, 0.5]], [0.0])])
    filt = CbfQpFilter(robot, barriers, dt=DT, clf_rate=1.0, slack_weight=10.0)
    q = np.array([[1.0, 0.0], [0.0, 0.0]])
    target = np.zeros((2, 2))
    V, lf_v, lg_v, u_nom = robot.clf(q, target, target, np.zeros((2, 2)))
    res = filt.filter_clf(q, u_nom, V, lf_v, lg_v)
    assert res.qp_solves == 0
    # q = (1, 0): V = 1, LgV = (2, 0); min |u|^2 + 10 d^2 s.t. 2 u_x + 1 <= d.
    # Stationarity: u_x = -lam, d = lam / 20, with 2 u_x + 1 = d -> lam = 1 / (2 + 1/20).
    lam = 1.0 / (2.0 + 1.0 / 20.0)
    np.testing.assert_allclose(res.u[0], [-lam, 0.0], atol=1e-12)
    # At the target u_nom = 0 already satisfies the CLF row.
    np.testing.assert_array_equal(res.u[1], [0.0, 0.0])


# --------------------------------------------------------------------------- infeasibility


def _contradictory_robot() -> SingleIntegrator:
    class Contradictory(SingleIntegrator):
        """Input rows u_x <= -1 and -u_x <= -1: no admissible input."""

        def input_constraints(self, q: FloatArray):  # type: ignore[override]
            n = len(q)
            A = np.zeros((n, 2, 2))
            A[:, 0, 0], A[:, 1, 0] = 1.0, -1.0
            return A, np.full((n, 2), -1.0), None, None

    return Contradictory()


@pytest.mark.parametrize("backend", BACKENDS)
def test_infeasible_rows_give_not_found_and_nan(backend: str) -> None:
    robot = _contradictory_robot()
    barriers = make_barriers(np.random.default_rng(27))
    filt = CbfQpFilter(robot, barriers, dt=DT, backend=backend)
    q = near_obstacle_states(robot, barriers, np.random.default_rng(28), 5)
    res = filt.filter(q, np.zeros((5, 2)))
    assert not res.found.any()
    assert np.all(np.isnan(res.u))
    V, lf_v, lg_v, u_nom = robot.clf(q, np.zeros_like(q), np.zeros_like(q), np.zeros((5, 2)))
    res = filt.filter_clf(q, u_nom, V, lf_v, lg_v)
    assert not res.found.any()
    assert np.all(np.isnan(res.u))


@pytest.mark.parametrize("backend", BACKENDS)
def test_double_integrator_too_fast_to_stop_is_infeasible(backend: str) -> None:
    """At full speed 1 cm from a circle, the HOCBF needs more deceleration than a_max."""
    robot = make_robot("double-integrator", a_max=0.5, v_max=1.0)
    barriers = BarrierSet([EllipseBarrier([[0.0, 0.0]], [[1.0, 1.0]], [0.0])])
    filt = CbfQpFilter(robot, barriers, dt=DT, backend=backend)
    # Row 0 races at the circle; row 1 is at rest far away (feasible).
    q = np.array([[1.01, 0.0, -1.0, 0.0], [4.0, 0.0, 0.0, 0.0]])
    res = filt.filter(q, np.zeros((2, 2)))
    np.testing.assert_array_equal(res.found, [False, True])
    assert np.all(np.isnan(res.u[0]))
    np.testing.assert_array_equal(res.u[1], [0.0, 0.0])
    target = np.zeros((2, 4))
    target[:, 0] = 3.0
    V, lf_v, lg_v, u_nom = robot.clf(q, target, target, np.zeros((2, 2)))
    res = filt.filter_clf(q, u_nom, V, lf_v, lg_v)
    np.testing.assert_array_equal(res.found, [False, True])
    assert np.all(np.isnan(res.u[0])) and np.all(np.isfinite(res.u[1]))


def test_trivially_infeasible_bounds_give_not_found() -> None:
    class Crossed(SingleIntegrator):
        def input_constraints(self, q: FloatArray):  # type: ignore[override]
            n = len(q)
            return np.zeros((n, 0, 2)), np.zeros((n, 0)), np.full((n, 2), 1.0), np.full((n, 2), -1.0)

    robot = Crossed()
    filt = CbfQpFilter(robot, make_barriers(np.random.default_rng(29)), dt=DT)
    res = filt.filter(np.zeros((3, 2)), np.zeros((3, 2)))
    assert not res.found.any() and np.all(np.isnan(res.u))


# --------------------------------------------------------------------------- parameters


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"dt": 0.0}, "dt"),
        ({"dt": DT, "margin": -0.1}, "margin"),
        ({"dt": DT, "clf_rate": 0.0}, "clf_rate"),
        ({"dt": DT, "slack_weight": -1.0}, "slack_weight"),
    ],
)
def test_filter_parameters_are_validated(kwargs: dict, field: str) -> None:
    robot = make_robot("single-integrator")
    with pytest.raises(ParameterError) as info:
        CbfQpFilter(robot, make_barriers(np.random.default_rng(30)), **kwargs)
    assert info.value.field == field


@pytest.mark.parametrize(("a1", "a2"), [(0.0, 1.0), (1.0, -1.0), (float("nan"), 1.0)])
def test_class_k_gains_are_validated(a1: float, a2: float) -> None:
    with pytest.raises(ParameterError):
        ClassKGains(alpha1=a1, alpha2=a2)


def test_unknown_backend_raises_backend_error() -> None:
    with pytest.raises(BackendError):
        CbfQpFilter(make_robot("single-integrator"), make_barriers(np.random.default_rng(31)), dt=DT, backend="nope")


# --------------------------------------------------------------------------- always-feasible unicycle


_PROXQP_DEGENERATE = (
    "ProxQP (every dense backend and setting tried) fails some feasible unicycle CBF-QPs a hair "
    "outside an obstacle: the CBF row is parallel to the v >= 0 row (b = -0.0) and the optimum lies "
    "on both (4 of 180 here; daqp and quadprog solve them). The numpy filter's closed-form box "
    "optimum used to settle these before the backend; the reference now sends every QP to the "
    "backend (issue 23 item 7), and the steering ends such a row INFEASIBLE (a typed, safe outcome)"
)


def _proxqp_regression_case() -> tuple[Robot, BarrierSet, ClassKGains, FloatArray, FloatArray]:
    """The unicycle CBF-QP on which ProxQP reported infeasibility (found by test_steering_safety)."""
    from cbf_ompl.geometry.shapes.ellipse import Ellipse
    from cbf_ompl.geometry.scene import Scene

    robot = make_robot("unicycle")
    scene = Scene(
        bounds=((0.0, 6.0), (0.0, 6.0)),
        obstacles=(Ellipse.ellipse((1.2864568700634929, 0.5), (1.2864568700634929, 0.5), 151.2907375796404),),
        robot_radius=0.47178906172377044,
        start=(0.0, 0.0),
        goal=(6.0, 6.0),
        goal_radius=0.5,
        # The case was found with the paper's inflation, on whose boundary q lies.
        inflation="paper",
    )
    gains = ClassKGains(alpha1=12.0, alpha2=3.5582805812454206)
    q = np.array([[0.3085646005538766, 1.683567122987427, 2.8039171666646174]])
    u_ref = np.array([[0.570067054108449, 0.7844948385602751]])
    return robot, scene.barriers(), gains, q, u_ref


@pytest.mark.parametrize("backend", BACKENDS)
def test_unicycle_regression_qp_is_solved_by_the_backend(backend: str) -> None:
    """The regression CBF-QP sent to the backend directly.

    ProxQP's PrimalDualLDLT reports it PRIMAL_INFEASIBLE (nearly parallel
    rows, one with b = 2e-5); the backend's PrimalLDLT fallback solves it.
    """
    robot, barriers, gains, q, u_ref = _proxqp_regression_case()
    filt = CbfQpFilter(robot, barriers, dt=DT, gains=gains, backend=backend)
    A, b, lb, ub = filt.constraints(q)
    assert np.all(b >= 0.0)  # u = 0 is feasible
    sol = filt.backend.solve(QPProblem(P=2.0 * np.eye(2)[None], q=-2.0 * u_ref, G=A, h=b, lb=lb, ub=ub))
    assert sol.found[0], "feasible CBF-QP reported infeasible"


@pytest.mark.parametrize(
    "backend",
    [
        pytest.param(b, marks=pytest.mark.xfail(strict=True, reason=_PROXQP_DEGENERATE))
        if b == "proxqp"
        else b
        for b in BACKENDS
    ],
)
def test_unicycle_cbf_qp_is_always_feasible(backend: str) -> None:
    """With v_min <= 0 and omega_min < 0 < omega_max, u = 0 satisfies every row at a safe state.

    So the filter must always find a solution, including at states a hair
    outside an obstacle where the rows pin e^T u to a sliver around 0.
    """
    robot, regression_barriers, gains, q, u_ref = _proxqp_regression_case()
    filt = CbfQpFilter(robot, regression_barriers, dt=DT, gains=gains, backend=backend)
    assert np.all(filt.constraints(q)[1] >= 0.0)  # u = 0 is feasible
    res = filt.filter(q, u_ref)
    assert res.found[0], "feasible CBF-QP reported infeasible"
    # And random states just outside random obstacles, with random references.
    rng = np.random.default_rng(32)
    for _ in range(5):
        barriers = make_barriers(rng)
        ell = barriers.barriers[0]
        k = rng.integers(ell.num_barriers, size=200)
        phi = rng.uniform(-np.pi, np.pi, size=200)
        scale = 1.0 + 10.0 ** rng.uniform(-9.0, -3.0, size=200)
        lx = ell.semi_axes[k, 0] * np.cos(phi) * scale
        ly = ell.semi_axes[k, 1] * np.sin(phi) * scale
        c, s = np.cos(ell.angles[k]), np.sin(ell.angles[k])
        p = ell.centers[k] + np.stack([c * lx - s * ly, s * lx + c * ly], axis=1)
        q = np.column_stack([p, rng.uniform(-np.pi, np.pi, size=200)])
        q = q[barriers.is_safe(p)]
        filt = CbfQpFilter(robot, barriers, dt=DT, gains=ClassKGains(alpha1=float(rng.uniform(1.0, 20.0))), backend=backend)
        res = filt.filter(q, rng.normal(scale=1.5, size=(len(q), 2)))
        assert res.found.all(), f"{int((~res.found).sum())} of {len(q)} feasible CBF-QPs reported infeasible"
