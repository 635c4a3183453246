"""Tests of cbf_ompl.qp: batched problems, the backends and their verification.

What is checked, for every installed backend:

- random feasible QPs of the planner's shapes (n = 2, 3; m = 5..30; box
  bounds; N = 1, 7, 64) are all solved, the solutions satisfy every row and
  bound, carry an independent KKT certificate (multipliers fitted here by
  least squares on the active set, not taken from the solver), and agree
  across backends to 1e-6;
- infeasible problems, alone and mixed into feasible batches, give
  ``found=False``, a NaN row and a non-"solved" status, never an exception;
- rows with ``h = +inf`` are ignored;
- the verification layer rejects a claimed solution that is infeasible or
  suboptimal, so no backend can hand back a wrong ``x``;
- registry and validation errors (unknown backend, missing package, bad
  shapes, bad settings) raise the library's typed exceptions.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

from cbf_ompl.exceptions import BackendError, ParameterError
from cbf_ompl.qp import (
    QPBackend,
    QPProblem,
    QPSolution,
    QPStatus,
    RawBatch,
    available_backends,
    get_backend,
    register_backend,
    solve_qp,
)
from cbf_ompl.qp import backend as backend_module

FloatArray = NDArray[np.float64]

# The backends this suite runs: the two native ones, and one or two that go
# through qpsolvers when their packages are installed.
_WANTED = ("daqp", "proxqp", "quadprog", "qpsolvers:daqp", "piqp", "clarabel")
BACKENDS = [b for b in _WANTED if b in available_backends()]

SHAPES = [(2, 5), (2, 17), (3, 5), (3, 30)]
BATCHES = [1, 7, 64]


def random_problem(
    rng: np.random.Generator,
    N: int,
    n: int,
    m: int,
    *,
    box: bool = True,
    inactive: float = 0.0,
) -> QPProblem:
    """Feasible QPs: a point ``x0`` strictly inside every row and bound.

    The unconstrained minimiser is pushed well away from ``x0`` (large
    ``q``), so typically one to three constraints are active.
    """
    A = rng.standard_normal((N, n, n))
    P = A @ A.transpose(0, 2, 1) + 0.5 * np.eye(n)
    P = 0.5 * (P + P.transpose(0, 2, 1))
    q = 3.0 * rng.standard_normal((N, n))
    G = rng.standard_normal((N, m, n))
    x0 = rng.uniform(-0.5, 0.5, (N, n))
    h = np.einsum("kmn,kn->km", G, x0) + rng.uniform(0.05, 1.0, (N, m))
    if inactive:
        h[rng.random((N, m)) < inactive] = np.inf
    lb = ub = None
    if box:
        lb = x0 - rng.uniform(0.1, 2.0, (N, n))
        ub = x0 + rng.uniform(0.1, 2.0, (N, n))
    return QPProblem(P=P, q=q, G=G, h=h, lb=lb, ub=ub)


def kkt_certificate(problem: QPProblem, x: FloatArray, *, active_tol: float = 1e-7) -> FloatArray:
    """Independent optimality check of ``x``, one residual per problem.

    Builds the active set at ``x`` (rows and bounds within ``active_tol`` of
    their right-hand side), fits multipliers by least squares to
    ``P x + q + A^T lam = 0`` and returns the larger of the relative
    stationarity residual and the most negative multiplier. For the random
    problems here the active constraints are linearly independent with
    probability one, so the least-squares multipliers are the true ones.
    """
    N, n = x.shape
    out = np.empty(N)
    for k in range(N):
        rows = [
            problem.G[k, i]
            for i in range(problem.num_constraints)
            if abs(problem.G[k, i] @ x[k] - problem.h[k, i]) <= active_tol * (1 + abs(problem.h[k, i]))
        ]
        eye = np.eye(n)
        for j in range(n):
            if problem.ub is not None and abs(x[k, j] - problem.ub[k, j]) <= active_tol * (
                1 + abs(problem.ub[k, j])
            ):
                rows.append(eye[j])
            if problem.lb is not None and abs(x[k, j] - problem.lb[k, j]) <= active_tol * (
                1 + abs(problem.lb[k, j])
            ):
                rows.append(-eye[j])
        g = problem.P[k] @ x[k] + problem.q[k]
        scale = 1.0 + np.abs(problem.P[k] @ x[k]).max() + np.abs(problem.q[k]).max()
        if not rows:
            out[k] = np.abs(g).max() / scale
            continue
        At = np.array(rows).T
        lam = np.linalg.lstsq(At, -g, rcond=None)[0]
        out[k] = max(np.abs(At @ lam + g).max() / scale, max(0.0, -lam.min()) / scale)
    return out


def assert_solved_correctly(problem: QPProblem, sol: QPSolution, name: str) -> None:
    assert sol.x.shape == (problem.num_problems, problem.num_variables)
    assert sol.backend == name
    assert sol.found.all(), f"{name}: statuses {sol.status}"
    assert all(s == "solved" for s in sol.status)
    assert np.all(problem.constraint_violation(sol.x) <= 1e-7 * (1 + np.abs(problem.h).max()))
    assert np.all(kkt_certificate(problem, sol.x) <= 1e-6), name


@pytest.fixture(scope="module")
def references() -> dict[tuple[int, int, int], tuple[QPProblem, QPSolution]]:
    """One random batch per (n, m, N), solved by daqp."""
    rng = np.random.default_rng(20240601)
    out = {}
    for n, m in SHAPES:
        for N in BATCHES:
            prob = random_problem(rng, N, n, m)
            out[(n, m, N)] = (prob, get_backend("daqp").solve(prob))
    return out


# --- registry ---------------------------------------------------------------


def test_native_backends_are_registered_and_sorted() -> None:
    names = available_backends()
    assert "daqp" in names and "proxqp" in names
    assert names == sorted(names)
    assert get_backend("daqp").name == "daqp"
    assert isinstance(get_backend("proxqp"), QPBackend)


def test_unknown_backend_lists_available_names() -> None:
    with pytest.raises(BackendError) as err:
        get_backend("no-such-solver")
    for name in available_backends():
        assert name in str(err.value)
    prob = QPProblem.single(np.eye(2), [0.0, 0.0], [[1.0, 0.0]], [1.0])
    with pytest.raises(BackendError):
        solve_qp(prob, backend="no-such-solver")


def test_missing_optional_package_is_named_and_chained(monkeypatch: pytest.MonkeyPatch) -> None:
    cause = ImportError("No module named 'fancyqp'")
    monkeypatch.setitem(backend_module._MISSING, "fancy", ("fancyqp", cause))
    with pytest.raises(BackendError, match="fancyqp") as err:
        get_backend("fancy")
    assert err.value.__cause__ is cause


def test_factory_import_error_becomes_backend_error(monkeypatch: pytest.MonkeyPatch) -> None:
    def factory(**settings: object) -> QPBackend:
        raise ModuleNotFoundError("No module named 'lazyqp'", name="lazyqp")

    monkeypatch.setitem(backend_module._REGISTRY, "lazy", factory)
    with pytest.raises(BackendError, match="lazyqp") as err:
        get_backend("lazy")
    assert isinstance(err.value.__cause__, ImportError)


def test_duplicate_registration_is_refused() -> None:
    with pytest.raises(ParameterError):
        register_backend("daqp", backend_module._REGISTRY["daqp"])


@pytest.mark.parametrize(
    ("name", "settings", "field"),
    [
        ("daqp", {"bogus": 1}, "bogus"),
        ("daqp", {"feasibility_tol": -1.0}, "feasibility_tol"),
        ("daqp", {"check_optimality": "yes"}, "check_optimality"),
        ("proxqp", {"max_iter": 0}, "max_iter"),
        ("proxqp", {"initial_guess": "lukewarm"}, "initial_guess"),
        ("proxqp", {"eps_abs": 0.0}, "eps_abs"),
        ("proxqp", {"eps_rel": 2.0}, "eps_rel"),
    ],
)
def test_bad_settings_raise_parameter_error(name: str, settings: dict[str, object], field: str) -> None:
    with pytest.raises(ParameterError) as err:
        get_backend(name, **settings)
    assert err.value.field == field


def test_solve_qp_caches_instances_by_settings() -> None:
    prob = QPProblem.single(np.eye(2), [-1.0, -1.0], [[1.0, 1.0]], [1.0])
    backend_module._INSTANCES.clear()
    a = solve_qp(prob)
    b = solve_qp(prob, "daqp")
    c = solve_qp(prob, "daqp", primal_tol=1e-9)
    assert a.backend == b.backend == c.backend == "daqp"
    assert len(backend_module._INSTANCES) == 2
    np.testing.assert_allclose(a.x, [[0.5, 0.5]], atol=1e-12)
    np.testing.assert_array_equal(a.x, c.x)


# --- validation ---------------------------------------------------------------


def _base() -> dict[str, FloatArray]:
    return {
        "P": np.tile(np.eye(2), (3, 1, 1)),
        "q": np.zeros((3, 2)),
        "G": np.ones((3, 4, 2)),
        "h": np.ones((3, 4)),
        "lb": -np.ones((3, 2)),
        "ub": np.ones((3, 2)),
    }


def _with(
    field: str, value: FloatArray | None = None, *, at: tuple[int, ...] | None = None, put: float = 0.0
) -> dict[str, FloatArray]:
    data = _base()
    if value is not None:
        data[field] = value
    if at is not None:
        data[field][at] = put
    return data


@pytest.mark.parametrize(
    ("data", "field"),
    [
        (_with("P", np.ones((3, 2, 3))), "P"),
        (_with("P", np.ones((0, 2, 2))), "P"),
        (_with("q", np.zeros((3, 3))), "q"),
        (_with("G", np.ones((3, 4, 3))), "G"),
        (_with("G", np.ones((2, 4, 2))), "G"),
        (_with("h", np.ones((3, 5))), "h"),
        (_with("lb", np.ones((3, 3))), "lb"),
        (_with("ub", np.ones((2, 2))), "ub"),
        (_with("P", at=(1, 0, 0), put=np.nan), "P"),
        (_with("q", at=(2, 1), put=np.inf), "q"),
        (_with("G", at=(0, 3, 1), put=-np.inf), "G"),
        (_with("h", at=(0, 2), put=np.nan), "h"),
        (_with("lb", at=(1, 1), put=np.nan), "lb"),
        (_with("ub", at=(2, 0), put=np.nan), "ub"),
        (_with("P", at=(0, 0, 1), put=0.5), "P"),
    ],
)
def test_bad_problems_raise_parameter_error_naming_the_field(data: dict[str, FloatArray], field: str) -> None:
    prob = QPProblem(**data)
    with pytest.raises(ParameterError) as err:
        prob.validate()
    assert err.value.field == field
    # Solving validates first, for every backend.
    for name in BACKENDS:
        with pytest.raises(ParameterError):
            get_backend(name).solve(prob)


def test_valid_problem_passes_and_reports_its_shape() -> None:
    prob = QPProblem(**_base())
    prob.validate()
    assert (prob.num_problems, prob.num_variables, prob.num_constraints) == (3, 2, 4)
    single = QPProblem.single(np.eye(3), np.zeros(3), np.ones((5, 3)), np.ones(5), lb=-np.ones(3))
    assert (single.num_problems, single.num_variables, single.num_constraints) == (1, 3, 5)
    assert single.ub is None and single.lb is not None and single.lb.shape == (1, 3)
    # Huge but finite data is accepted.
    big = _base()
    big["G"][:] = 1e308
    QPProblem(**big).validate()


def test_constraint_violation_and_objective_values() -> None:
    prob = QPProblem.single(
        2 * np.eye(2), [1.0, 0.0], [[1.0, 0.0], [0.0, 1.0]], [1.0, np.inf], lb=[-1.0, -1.0], ub=[3.0, 2.0]
    )
    np.testing.assert_allclose(prob.constraint_violation([[0.0, 0.0]]), [0.0])
    np.testing.assert_allclose(
        prob.constraint_violation([[1.5, 10.0]]), [8.0]
    )  # x1 <= 2 by 8; h = inf ignored
    np.testing.assert_allclose(prob.constraint_violation([[1.5, 0.0]]), [0.5])
    np.testing.assert_allclose(prob.constraint_violation([[1.5, 0.0]], relative=True), [0.25])
    np.testing.assert_allclose(prob.constraint_violation([[-3.0, 0.0]]), [2.0])
    assert np.isnan(prob.constraint_violation([[np.nan, 0.0]])[0])
    assert prob.is_feasible([[1.0, 2.0]]).tolist() == [True]
    assert prob.is_feasible([[1.0 + 1e-6, 0.0]]).tolist() == [False]
    assert prob.is_feasible([[np.nan, 0.0]]).tolist() == [False]
    np.testing.assert_allclose(prob.objective([[1.0, 2.0]]), [1.0 + 4.0 + 1.0])
    with pytest.raises(ParameterError):
        prob.constraint_violation([[0.0, 0.0, 0.0]])


def test_kkt_residual_accepts_true_multipliers_and_rejects_wrong_ones() -> None:
    # min 1/2|x|^2 - 3 x0 - 3 x1  s.t.  x0 + x1 <= 1, x1 <= 0.2 (inactive), x <= 10
    prob = QPProblem.single(np.eye(2), [-3.0, -3.0], [[1.0, 1.0], [0.0, 1.0]], [1.0, 5.0], ub=[10.0, 10.0])
    x = np.array([[0.5, 0.5]])
    assert prob.kkt_residual(x, [[2.5, 0.0]], [[0.0, 0.0]])[0] < 1e-15
    assert prob.kkt_residual(x, [[2.5, 0.1]], [[0.0, 0.0]])[0] > 1e-3  # inactive row with z > 0
    assert prob.kkt_residual(x, [[2.0, 0.0]], [[0.0, 0.0]])[0] > 1e-3  # stationarity
    assert prob.kkt_residual([[0.2, 0.2]], [[0.0, 0.0]], None)[0] > 1e-3  # suboptimal interior point
    # z < 0 on a row with no lower side is dual infeasible.
    prob2 = QPProblem.single(np.eye(1), [1.0], [[1.0]], [5.0])
    assert prob2.kkt_residual([[0.0]], [[-1.0]])[0] > 0.1
    assert prob2.kkt_residual([[-1.0]], [[0.0]])[0] < 1e-15
    with pytest.raises(ParameterError):
        prob.kkt_residual(x, None)


# --- solving feasible problems --------------------------------------------------


@pytest.mark.parametrize("name", BACKENDS)
@pytest.mark.parametrize(("n", "m"), SHAPES)
@pytest.mark.parametrize("N", BATCHES)
def test_random_feasible_batches_agree_and_are_optimal(
    name: str, n: int, m: int, N: int, references: dict[tuple[int, int, int], tuple[QPProblem, QPSolution]]
) -> None:
    prob, ref = references[(n, m, N)]
    assert_solved_correctly(prob, ref, "daqp")
    sol = solve_qp(prob, name)
    assert_solved_correctly(prob, sol, name)
    np.testing.assert_allclose(sol.x, ref.x, atol=1e-6, rtol=0, err_msg=name)
    np.testing.assert_allclose(prob.objective(sol.x), prob.objective(ref.x), atol=1e-8, rtol=1e-8)


@pytest.mark.parametrize("name", BACKENDS)
def test_multipliers_are_reported_and_certify_optimality(
    name: str, references: dict[tuple[int, int, int], tuple[QPProblem, QPSolution]]
) -> None:
    prob, _ = references[(3, 30, 64)]
    sol = get_backend(name, check_optimality=True).solve(prob)
    assert sol.found.all()
    assert sol.z is not None and sol.z.shape == (64, 30)
    assert sol.z_box is not None and sol.z_box.shape == (64, 3)
    assert np.all(prob.kkt_residual(sol.x, sol.z, sol.z_box) <= 1e-6)
    assert np.all(sol.z >= -1e-8)


def test_proxqp_reuses_workspaces_across_batch_sizes_and_shapes() -> None:
    rng = np.random.default_rng(7)
    backend = get_backend("proxqp")
    daqp = get_backend("daqp")
    for N, n, m in [(7, 2, 5), (64, 2, 5), (1, 2, 5), (7, 3, 30), (7, 2, 5), (3, 2, 5)]:
        prob = random_problem(rng, N, n, m, box=bool(N % 2))
        sol, ref = backend.solve(prob), daqp.solve(prob)
        assert sol.found.all() and ref.found.all()
        np.testing.assert_allclose(sol.x, ref.x, atol=1e-6)
        assert sol.iterations is not None and np.all(sol.iterations > 0)


def test_proxqp_recovers_after_infeasible_problems_and_bad_warm_starts() -> None:
    # A slot that just failed must not poison the next problem on it, and a
    # warm start from an unrelated problem must not lose a feasible one.
    backend = get_backend("proxqp")
    daqp = get_backend("daqp")
    P, q = np.array([[2.0, 0.5], [0.5, 1.0]]), np.array([1.0, -2.0])
    G = np.array([[-1.0, 0.0], [0.0, -1.0], [1.0, 1.0]])
    assert not backend.solve(QPProblem.single(P, q, G, [-1.0, -1.0, 1.0])).found[0]
    sol = backend.solve(QPProblem.single(P, q, G, [np.inf, np.inf, np.inf]))
    assert sol.found[0]
    np.testing.assert_allclose(sol.x[0], -np.linalg.solve(P, q), atol=1e-7)
    rng = np.random.default_rng(5)
    for _ in range(12):
        prob = random_problem(rng, 64, 2, 30)
        sol, ref = backend.solve(prob), daqp.solve(prob)
        assert sol.found.all(), [s for s in sol.status if s != "solved"]
        np.testing.assert_allclose(sol.x, ref.x, atol=1e-6)


@pytest.mark.parametrize("name", BACKENDS)
def test_unbatched_closed_form(name: str) -> None:
    # Projection of (3, 3) onto x0 + x1 <= 1.5 inside the box [-1, 1]^2.
    prob = QPProblem.single(np.eye(2), [-3.0, -3.0], [[1.0, 1.0]], [1.5], lb=[-1.0, -1.0], ub=[1.0, 1.0])
    sol = solve_qp(prob, name)
    np.testing.assert_allclose(sol.x, [[0.75, 0.75]], atol=1e-7)
    # A bound active instead: (3, -3) onto x0 + x1 <= 1.5, box [-1, 1]^2 -> (1, -1).
    prob = QPProblem.single(np.eye(2), [-3.0, 3.0], [[1.0, 1.0]], [1.5], lb=[-1.0, -1.0], ub=[1.0, 1.0])
    sol = solve_qp(prob, name)
    np.testing.assert_allclose(sol.x, [[1.0, -1.0]], atol=1e-7)


# --- inactive rows --------------------------------------------------------------


@pytest.mark.parametrize("name", BACKENDS)
@pytest.mark.parametrize("box", [True, False])
def test_rows_with_infinite_h_are_inactive(name: str, box: bool) -> None:
    rng = np.random.default_rng(3)
    prob = random_problem(rng, 16, 3, 12, box=box, inactive=0.4)
    sol = solve_qp(prob, name)
    assert sol.found.all()
    for k in range(16):
        keep = np.isfinite(prob.h[k])
        reduced = QPProblem.single(
            prob.P[k],
            prob.q[k],
            prob.G[k][keep],
            prob.h[k][keep],
            None if prob.lb is None else prob.lb[k],
            None if prob.ub is None else prob.ub[k],
        )
        np.testing.assert_allclose(sol.x[k], get_backend("daqp").solve(reduced).x[0], atol=1e-6)


@pytest.mark.parametrize("name", BACKENDS)
def test_all_rows_inactive_or_absent_gives_unconstrained_minimiser(name: str) -> None:
    P = np.array([[2.0, 0.5], [0.5, 1.0]])
    q = np.array([1.0, -2.0])
    expected = -np.linalg.solve(P, q)
    for G, h in [(np.ones((3, 2)), np.full(3, np.inf)), (np.zeros((0, 2)), np.zeros(0))]:
        sol = solve_qp(QPProblem.single(P, q, G, h), name)
        np.testing.assert_allclose(sol.x[0], expected, atol=1e-7, err_msg=f"{G.shape}: {sol}")
    # Infinite bounds on some coordinates are inactive too.
    sol = solve_qp(
        QPProblem.single(P, q, np.zeros((0, 2)), np.zeros(0), lb=[-np.inf, -10.0], ub=[np.inf, 10.0]), name
    )
    np.testing.assert_allclose(sol.x[0], expected, atol=1e-7)


# --- infeasible problems ------------------------------------------------------------


def _infeasible_single() -> QPProblem:
    # x0 <= -1 and -x0 <= -1 (x0 >= 1).
    return QPProblem.single(np.eye(2), [0.5, -0.5], [[1.0, 0.0], [-1.0, 0.0]], [-1.0, -1.0])


@pytest.mark.parametrize("name", BACKENDS)
def test_contradictory_rows_are_not_found(name: str) -> None:
    for prob in [
        _infeasible_single(),
        # A row contradicting a bound: x0 <= -1 with x0 >= 0.
        QPProblem.single(np.eye(2), [0.0, 0.0], [[1.0, 0.0]], [-1.0], lb=[0.0, -1.0], ub=[1.0, 1.0]),
        # Three rows that are pairwise compatible but not jointly.
        QPProblem.single(np.eye(2), [0.0, 0.0], [[-1.0, 0.0], [0.0, -1.0], [1.0, 1.0]], [-1.0, -1.0, 1.0]),
    ]:
        sol = solve_qp(prob, name)
        assert not sol.found.any()
        assert np.isnan(sol.x).all()
        assert sol.status[0] != "solved"
        if name == "daqp":
            assert sol.status[0] == "infeasible"


@pytest.mark.parametrize("name", BACKENDS)
def test_trivially_infeasible_data_is_not_sent_to_the_solver(name: str) -> None:
    P = np.tile(np.eye(2), (4, 1, 1))
    q = np.zeros((4, 2))
    G = np.tile(np.array([[1.0, 0.0]]), (4, 1, 1))
    h = np.array([[1.0], [-np.inf], [1.0], [1.0]])
    lb = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [np.inf, 0.0]])
    ub = np.array([[1.0, 1.0], [1.0, 1.0], [0.5, 1.0], [np.inf, 1.0]])
    sol = solve_qp(QPProblem(P, q, G, h, lb, ub), name)
    assert sol.found.tolist() == [True, False, False, False]
    assert sol.status[1:] == ("infeasible",) * 3
    assert np.isnan(sol.x[1:]).all()
    np.testing.assert_allclose(sol.x[0], [0.0, 0.0], atol=1e-8)


@pytest.mark.parametrize("name", BACKENDS)
def test_mixed_batch_of_feasible_and_infeasible(name: str) -> None:
    rng = np.random.default_rng(11)
    prob = random_problem(rng, 9, 2, 6)
    G, h = prob.G.copy(), prob.h.copy()
    bad = [1, 4, 8]
    for k in bad:
        G[k, 0], h[k, 0] = [1.0, 0.0], -5.0  # x0 <= -5 ...
        G[k, 1], h[k, 1] = [-1.0, 0.0], -5.0  # ... and x0 >= 5
    mixed = QPProblem(prob.P, prob.q, G, h, prob.lb, prob.ub)
    ref = get_backend("daqp").solve(mixed)
    sol = solve_qp(mixed, name)
    expected = np.ones(9, dtype=bool)
    expected[bad] = False
    np.testing.assert_array_equal(sol.found, expected)
    np.testing.assert_array_equal(ref.found, expected)
    assert np.isnan(sol.x[bad]).all()
    assert all(sol.status[k] != "solved" for k in bad)
    np.testing.assert_allclose(sol.x[expected], ref.x[expected], atol=1e-6)
    if sol.z is not None:
        assert np.isnan(sol.z[bad]).all()


# --- the verification layer --------------------------------------------------------


class _LyingBackend(QPBackend):
    """Claims success with a fixed answer, to exercise verification."""

    name: ClassVar[str] = "liar"

    def __init__(self, answer: FloatArray, duals: FloatArray | None = None, **settings: object) -> None:
        super().__init__(**settings)  # type: ignore[arg-type]
        self.answer = answer
        self.duals = duals

    def _solve_batch(self, problem: QPProblem, skip: NDArray[np.bool_] | None) -> RawBatch:
        raw = RawBatch.empty(problem)
        raw.x[:] = self.answer
        raw.status[:] = [QPStatus.SOLVED] * problem.num_problems
        if self.duals is not None:
            raw.z = np.tile(self.duals, (problem.num_problems, 1))
        return raw


def test_claimed_but_infeasible_solution_is_rejected() -> None:
    prob = QPProblem.single(np.eye(2), [-3.0, -3.0], [[1.0, 1.0]], [1.0])
    sol = _LyingBackend(np.array([1.0, 1.0])).solve(prob)  # violates x0 + x1 <= 1
    assert sol.status == ("inaccurate",)
    assert not sol.found.any() and np.isnan(sol.x).all()
    # Within the relative tolerance it passes.
    sol = _LyingBackend(np.array([0.5, 0.5 + 1e-8]), np.array([2.5])).solve(prob)
    assert sol.found.all()


def test_claimed_but_suboptimal_solution_is_rejected_with_optimality_check() -> None:
    prob = QPProblem.single(np.eye(2), [-3.0, -3.0], [[1.0, 1.0]], [1.0])
    liar = _LyingBackend(np.array([0.0, 0.0]), np.array([0.0]), check_optimality=True)
    sol = liar.solve(prob)
    assert sol.status == ("inaccurate",) and np.isnan(sol.x).all()
    honest = _LyingBackend(np.array([0.5, 0.5]), np.array([2.5]), check_optimality=True)
    assert honest.solve(prob).found.all()


def test_qpsolvers_backends_never_return_a_wrong_answer() -> None:
    # Whatever qpsolvers' solvers report, a found x must match the reference.
    names = [b for b in available_backends() if b.startswith("qpsolvers:")]
    if not names:
        pytest.skip("qpsolvers is not installed")
    rng = np.random.default_rng(5)
    prob = random_problem(rng, 40, 2, 10, inactive=0.2)
    ref = get_backend("daqp").solve(prob)
    for name in names:
        sol = get_backend(name).solve(prob)
        ok = sol.found
        assert np.all(np.isnan(sol.x[~ok]))
        np.testing.assert_allclose(sol.x[ok], ref.x[ok], atol=1e-4, err_msg=name)


# --- hypothesis -----------------------------------------------------------------


@st.composite
def small_qps(draw: st.DrawFn) -> QPProblem:
    n = draw(st.integers(2, 3))
    m = draw(st.integers(1, 10))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    A = rng.uniform(-1, 1, (n, n))
    P = A @ A.T + draw(st.floats(0.05, 2.0)) * np.eye(n)
    P = 0.5 * (P + P.T)
    q = rng.uniform(-5, 5, n)
    G = rng.uniform(-1, 1, (m, n))
    # h may be negative: some problems are infeasible.
    h = rng.uniform(-1.0, 2.0, m)
    if draw(st.booleans()):
        h[rng.random(m) < 0.3] = np.inf
    lb = ub = None
    if draw(st.booleans()):
        width = draw(st.floats(0.1, 3.0))
        lb, ub = -width * np.ones(n), width * np.ones(n)
    return QPProblem.single(P, q, G, h, lb, ub)


@settings(max_examples=150)
@given(small_qps())
def test_daqp_and_proxqp_agree_when_both_find_a_solution(prob: QPProblem) -> None:
    a = solve_qp(prob, "daqp")
    b = solve_qp(prob, "proxqp")
    for sol in (a, b):
        if sol.found[0]:
            assert prob.constraint_violation(sol.x)[0] <= 1e-6
        else:
            assert np.isnan(sol.x).all()
    if a.found[0] and b.found[0]:
        np.testing.assert_allclose(a.x, b.x, atol=1e-6 * (1 + np.abs(a.x).max()))
    # Both outputs are verified, so a problem DAQP proves infeasible cannot
    # have a verified ProxQP solution.
    if a.status[0] == "infeasible":
        assert not b.found[0]
