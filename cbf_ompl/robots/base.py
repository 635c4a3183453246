r"""The robot abstraction: control-affine dynamics seen by the CBF-QP.

A robot has state :math:`q \in \mathbb{R}^n` and dynamics

.. math:: \dot q = f(q) + g(q)\,u,

where :math:`u \in \mathbb{R}^m` is the *QP variable* (for the unicycle the
velocity of its look-ahead point, for the integrators the physical input).
The physical input :math:`w` (what a motor receives and what OMPL's control
space holds) is related by :meth:`Robot.control_to_input` /
:meth:`Robot.input_to_control`; integration holds :math:`w` constant over a
step (zero-order hold), which is how the input would be applied on hardware.

Barriers are functions of the *reference point* :meth:`Robot.position`
(the first :attr:`Robot.workspace_dim` state components for every robot
here: :math:`(x, y)` in 2-D, :math:`(x, y, z)` in 3-D), so the Lie
derivatives are formed through its Jacobian :math:`J_p`.

**The dimension is the robot's.** Every built-in robot takes ``dim`` (2 or
3, the workspace dimension) and has per-instance ``workspace_dim``,
``state_dim`` and ``control_dim``; it owns its state layout: the reference
point of a batch (:meth:`Robot.position`) and of an OMPL state
(:meth:`Robot.position_ompl`), how a start is assembled from the scene's
keys (:meth:`Robot.start_state`) and its OMPL state space
(:meth:`Robot.make_state_space` over ``(D, 2)`` bounds).

Batched everywhere: states are ``(N, n)``, controls ``(N, m)``.
"""

from __future__ import annotations

import inspect
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ..exceptions import ParameterError

if TYPE_CHECKING:
    from ..steering.settings import ClassKGains

__all__ = [
    "OpenLoopPlan",
    "Robot",
    "WORKSPACE_DIMS",
    "check_dim",
    "check_finite",
    "check_positive",
    "check_terminal_connection",
]

FloatArray = NDArray[np.float64]
_FrameEntry = FloatArray | float
#: ``(c, s, lo0, hi0, lo1, hi1[, lo2, hi2])`` of :meth:`Robot.input_frame`, each ``(N,)`` or a float.
InputFrame = tuple[_FrameEntry, ...]

#: Workspace dimensions the built-in robots come in.
WORKSPACE_DIMS = (2, 3)


def check_dim(dim: Any) -> int:
    """Return ``dim`` as an int, or raise :class:`ParameterError` on field ``"dim"`` unless it is 2 or 3."""
    if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or int(dim) not in WORKSPACE_DIMS:
        raise ParameterError("dim", dim, "must be 2 or 3 (the workspace dimension: the number of ranges in the scene's bounds)")
    return int(dim)


def check_finite(field: str, value: Any) -> float:
    """Return ``value`` as a float, or raise :class:`ParameterError` if it is not a finite number."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ParameterError(field, value, "must be a real number")
    out = float(value)
    if not np.isfinite(out):
        raise ParameterError(field, value, "must be finite")
    return out


def check_positive(field: str, value: Any) -> float:
    """Return ``value`` as a float, or raise :class:`ParameterError` unless it is finite and > 0."""
    out = check_finite(field, value)
    if out <= 0.0:
        raise ParameterError(field, value, "must be positive")
    return out


@dataclass(frozen=True)
class OpenLoopPlan:
    r"""Open-loop controls :math:`u_{OL}` for a batch (the paper's Assumption 1).

    The control at step :math:`k` of trajectory :math:`i` is
    :math:`u_{OL,i}(k) = c^0_i + c^1_i\,(k - (K_i - 1)/2)`, affine in the step
    index, which covers the constant look-ahead velocity of the integrator
    and unicycle plans and the linearly varying acceleration of the double
    integrator's exact discrete-time plan.

    Attributes
    ----------
    coef0, coef1
        ``(N, m)`` coefficients.
    steps
        ``(N,)`` horizon :math:`K_i` in steps (``>= 1``).
    """

    coef0: FloatArray
    coef1: FloatArray
    steps: NDArray[np.int64]

    def control(self, k: int | NDArray[np.int64], rows: NDArray[np.int64] | None = None) -> FloatArray:
        """Open-loop control at step ``k`` for ``rows`` of the batch (all if None)."""
        c0 = self.coef0 if rows is None else self.coef0[rows]
        c1 = self.coef1 if rows is None else self.coef1[rows]
        K = self.steps if rows is None else self.steps[rows]
        s = np.asarray(k, dtype=float) - 0.5 * (K - 1)
        return c0 + c1 * np.reshape(s, (-1, 1))


class Robot(ABC):
    """A control-affine robot, batched over many states.

    Subclasses define the attributes and the abstract methods; the
    base class supplies RK4 integration, Lie-derivative helpers and the
    OMPL conversions that are the same for every robot. ``state_dim``,
    ``control_dim`` and ``workspace_dim`` may be class attributes (a robot
    of one layout) or instance attributes (the built-in robots, whose
    layout follows their ``dim``).
    """

    #: Registry name, e.g. ``"unicycle"``.
    name: ClassVar[str]
    #: State dimension :math:`n`.
    state_dim: int
    #: Dimension :math:`m` of the QP variable and of the physical input.
    control_dim: int
    #: Relative degree of the position barriers with respect to :math:`u`.
    relative_degree: ClassVar[int]
    #: Dimension :math:`D` of the workspace the reference point lives in (2 or 3).
    workspace_dim: int = 2
    #: Indices of angular state components (wrapped to :math:`[-\pi, \pi)`).
    angle_indices: ClassVar[tuple[int, ...]] = ()
    #: Whether :math:`f \equiv 0` (lets the filter skip the drift terms).
    driftless: ClassVar[bool] = False
    #: Whether :meth:`clf` uses the open-loop reference state (else it is not computed).
    clf_tracks_reference: ClassVar[bool] = False
    #: The HOCBF class-K gains ``(alpha1, alpha2)`` [1/s] a planner uses for
    #: this robot unless given others (:attr:`default_gains`); the paper's 1, 1 here.
    DEFAULT_GAINS: ClassVar[tuple[float, float]] = (1.0, 1.0)

    @property
    def default_gains(self) -> ClassKGains:
        """The robot's default class-K gains (:attr:`DEFAULT_GAINS` as a :class:`~cbf_ompl.steering.ClassKGains`).

        The planners' ``alpha1``/``alpha2`` start from them
        (:func:`cbf_ompl.planning.parameters.steering_settings`); an explicit
        value wins, and the ``paper`` preset sets the paper's 1, 1.
        """
        # Imported here: cbf_ompl.steering builds on the robots.
        from ..steering.settings import ClassKGains

        return ClassKGains(*self.DEFAULT_GAINS)

    # ------------------------------------------------------------ dynamics
    @abstractmethod
    def f(self, q: FloatArray) -> FloatArray:
        """Drift :math:`f(q)`, shape ``(N, n)``."""

    @abstractmethod
    def g(self, q: FloatArray) -> FloatArray:
        """Input matrix :math:`g(q)` for the QP variable :math:`u`, shape ``(N, n, m)``."""

    def f_jacobian(self, q: FloatArray) -> FloatArray:
        r""":math:`\partial f / \partial q`, shape ``(N, n, n)`` (needed for relative degree 2)."""
        return np.zeros((len(q), self.state_dim, self.state_dim))

    def position(self, q: FloatArray) -> FloatArray:
        """Reference point, the first ``workspace_dim`` state components, shape ``(N, D)``."""
        return q[:, : self.workspace_dim]

    @property
    def input_low(self) -> FloatArray:
        """Lower bounds of the physical input :math:`w`, shape ``(m,)``."""
        return self._input_low

    @property
    def input_high(self) -> FloatArray:
        """Upper bounds of the physical input :math:`w`, shape ``(m,)``."""
        return self._input_high

    _input_low: FloatArray
    _input_high: FloatArray

    def control_to_input(self, q: FloatArray, u: FloatArray) -> FloatArray:
        """Physical input :math:`w` for QP variable :math:`u` (identity by default)."""
        return u

    def input_to_control(self, q: FloatArray, w: FloatArray) -> FloatArray:
        """QP variable :math:`u` for physical input :math:`w` (identity by default)."""
        return w

    @abstractmethod
    def input_constraints(
        self, q: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray | None, FloatArray | None]:
        """The input bounds as constraints on :math:`u`.

        Returns
        -------
        A, b
            Rows :math:`A u \\le b`, shapes ``(N, k, m)`` and ``(N, k)`` (``k`` may be 0).
        lb, ub
            Simple bounds on :math:`u`, shape ``(N, m)``, or None.
        """

    def state_constraints(self, q: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
        """Rows :math:`A u \\le b` that keep internal state limits (e.g. velocity) over one step.

        Default: none. Shapes ``(N, k, m)``, ``(N, k)``.
        """
        n = len(q)
        return np.zeros((n, 0, self.control_dim)), np.zeros((n, 0))

    def state_limits_ok(self, q: FloatArray) -> NDArray[np.bool_]:
        """Whether internal state limits (not the workspace) hold, shape ``(N,)``."""
        return np.ones(len(q), dtype=bool)

    def internal_state_bounds(self, velocity_fraction: float = 1.0) -> tuple[FloatArray, FloatArray]:
        r"""Where uniform samples draw the state components after the reference point: ``(low, high)``.

        Each of shape ``(state_dim - workspace_dim,)``, for components
        ``workspace_dim, ..., state_dim - 1`` (the reference point's own box
        is the scene's bounds). Default: angles (:attr:`angle_indices`) in
        :math:`[-\pi, \pi)`, every other component in :math:`[-1, 1]`; a robot
        with velocities or other internal states of its own range overrides it
        (the double integrator: :math:`[-f v_{max}, f v_{max}]`).
        ``velocity_fraction`` :math:`f` (the planner's ``velocity_sample_fraction``)
        scales the components that are velocities; this default has none and
        ignores it.
        """
        D, n = self.workspace_dim, self.state_dim
        low, high = np.full(n - D, -1.0), np.full(n - D, 1.0)
        for i in self.angle_indices:
            if i >= D:
                low[i - D], high[i - D] = -np.pi, np.pi
        return low, high

    def state_limits_violation(self, q: FloatArray) -> str | None:
        """Why the single state ``q`` breaks the robot's own limits (a start check), or None if it keeps them."""
        if bool(self.state_limits_ok(np.asarray(q, dtype=float).reshape(1, -1))[0]):
            return None
        return f"breaks the state limits of the {self.name} robot"

    def input_frame(self, q: FloatArray, dt: float) -> InputFrame | None:
        r"""The robot's own rows at ``q`` as a rotated box, or None.

        ``(c, s, lo0, hi0, lo1, hi1)`` for two inputs, ``(c, s, lo0, hi0,
        lo1, hi1, lo2, hi2)`` for three, each ``(N,)`` or a float, such that
        :meth:`state_constraints` and :meth:`input_constraints` together say
        exactly :math:`lo_0 \le c u_0 + s u_1 \le hi_0`,
        :math:`lo_1 \le -s u_0 + c u_1 \le hi_1` (:math:`c^2 + s^2 = 1`)
        and, with a third input, :math:`lo_2 \le u_2 \le hi_2` (unrotated).
        The native core's closed-form box optimum (its clip) is this box;
        the numpy reference solves every QP with the backend and uses the
        frame only in tests. None (default): no such description.
        """
        return None

    @abstractmethod
    def integrate(self, q: FloatArray, w: FloatArray, dt: float | FloatArray) -> FloatArray:
        """Exact state after holding physical input ``w`` for ``dt`` (zero-order hold)."""

    def chord_deviation(self, q: FloatArray, w: FloatArray, dt: float | FloatArray) -> FloatArray:
        """Largest distance of the reference point's motion over a step from the chord, ``(N,)``.

        Holding ``w`` for ``dt`` from ``q``, the reference point's path stays
        within this distance of the straight segment between its two ends;
        the safety gate checks that whole tube. Default 0 (straight motion).
        """
        return np.zeros(len(q))

    def timed_chord_deviation(self, q: FloatArray, w: FloatArray, dt: float | FloatArray) -> FloatArray:
        r"""A *time-matched* bound of the motion's distance from the chord over a step, ``(N,)``.

        :math:`|x(\tau) - c(\tau)|` at the same time :math:`\tau`, with
        :math:`c` the chord traversed linearly in time: what the gate needs
        against moving obstacles (:mod:`cbf_ompl.geometry.barriers.timed_set`),
        where the distance of the path from the chord *as a set* is not
        enough. The default is :meth:`chord_deviation`, which every robot
        whose bound is a same-time bound keeps (straight motion, the double
        integrator's :math:`\|a\|\Delta t^2/8`, the 3-D unicycle's); a robot
        whose :meth:`chord_deviation` is only a set distance overrides it.
        """
        return self.chord_deviation(q, w, dt)

    def integrate_rk4(self, q: FloatArray, w: FloatArray, dt: float, substeps: int = 1) -> FloatArray:
        """Classical RK4 with ``w`` held constant, for robots without a closed form.

        The QP variable is recomputed from ``w`` at every stage, since for the
        unicycle a constant physical input is not a constant look-ahead velocity.
        """
        h = dt / substeps
        x = np.array(q, dtype=float)

        def rhs(s: FloatArray) -> FloatArray:
            u = self.input_to_control(s, w)
            return self.f(s) + np.einsum("nij,nj->ni", self.g(s), u)

        for _ in range(substeps):
            k1 = rhs(x)
            k2 = rhs(x + 0.5 * h * k1)
            k3 = rhs(x + 0.5 * h * k2)
            k4 = rhs(x + h * k3)
            x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return self.wrap(x)

    def wrap(self, q: FloatArray) -> FloatArray:
        r"""Wrap angular components to :math:`[-\pi, \pi)`, in place; returns ``q``."""
        for i in self.angle_indices:
            q[:, i] = np.mod(q[:, i] + np.pi, 2.0 * np.pi) - np.pi
        return q

    # ------------------------------------------------------------ planning
    @abstractmethod
    def open_loop(self, q0: FloatArray, target: FloatArray, dt: float) -> OpenLoopPlan:
        """Open-loop controls steering from ``q0`` to ``target`` in free space (Assumption 1)."""

    def tail_reference(self, q: FloatArray, target: FloatArray, dt: float) -> FloatArray | None:
        r"""Reference QP variable once the open-loop plan has ended, ``(N, m)``, or None.

        Used by exact steering with ``reference="plan"``
        (:class:`~cbf_ompl.steering.ExactSteering`), which stays close to
        :math:`u_{OL}` while the plan runs; after :math:`T_{OL}` robots that
        override this return the first control of a fresh open-loop plan
        from ``q`` (the plan recomputed, as ``Comp_uOL`` would), which keeps
        the robot moving at the plan's speed until it arrives. None (the
        default): :math:`u_{ref} = 0` after the plan.
        """
        return None

    @abstractmethod
    def clf(
        self, q: FloatArray, target: FloatArray, q_ref: FloatArray, u_ref: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        r"""CLF terms for exact steering.

        Parameters
        ----------
        q, target
            Current and target states, ``(N, n)``.
        q_ref, u_ref
            State and control of the open-loop reference at this step (robots
            whose CLF has a static equilibrium ignore them).

        Returns
        -------
        V, LfV, LgV, u_nom
            :math:`V(q)` ``(N,)``, :math:`L_f V` ``(N,)``, :math:`L_g V` ``(N, m)`` and the
            nominal control ``(N, m)`` the CLF-CBF-QP stays close to (zero in the paper).
        """

    @abstractmethod
    def target_error(self, q: FloatArray, target: FloatArray) -> FloatArray:
        """Distance to the target used by exact steering's success test, shape ``(N,)``."""

    def terminal_connection(
        self, q: FloatArray, target: FloatArray, dt: float = 0.05, slower: int = 0
    ) -> list[tuple[FloatArray, float]] | None:
        """Inputs that close a small remaining gap to ``target`` *exactly*.

        Used by exact steering once the CLF-CBF-QP is within tolerance, so
        that a rewired vertex keeps its exact state and its children's edges
        stay attached. Returns ``[(w, duration), ...]`` (physical inputs held
        for the durations; empty if already there) or None when the robot
        cannot close this gap within its input bounds. ``q`` and ``target``
        have shape ``(n,)``; ``dt`` is the steering's integration step
        (default 0.05 s, the default step). ``slower`` (0, 1, 2, ...) asks
        for a slower connection (e.g. half the speed per level): exact
        steering retries with it when the CBF-QP rows refuse a connection
        (``filtered_connection``).

        The caller (:class:`~cbf_ompl.steering.ExactSteering`) integrates
        each piece in sub-steps of at most ``dt`` (whole steps, then the
        remainder), each through the safety gate and the CBF-QP's rows. A
        robot with drift must return durations that are whole multiples of
        ``dt``: only for driftless robots is a fractional last step the same
        motion as a full step at a scaled input, which is what an OMPL control
        path needs (:mod:`cbf_ompl.ompl_edge.control_path`).
        """
        return None

    def distance(self, q: FloatArray, target: FloatArray) -> FloatArray:
        """Reference-point distance, shape ``(N,)``."""
        return np.linalg.norm(self.position(q) - self.position(target), axis=1)

    # ------------------------------------------------------------ settings
    @abstractmethod
    def params(self) -> dict[str, float]:
        """The robot's parameters (name -> value, SI units)."""

    def __repr__(self) -> str:
        items = list(self.params().items())
        if self.workspace_dim != 2:
            items.insert(0, ("dim", self.workspace_dim))
        args = ", ".join(f"{k}={v!r}" for k, v in items)
        return f"{type(self).__name__}({args})"

    # ------------------------------------------------------------ OMPL edge
    @abstractmethod
    def make_state_space(self, bounds: FloatArray) -> Any:
        """An OMPL state space whose position bounds are ``bounds``, ``(D, 2)`` rows ``(lo, hi)``."""

    def make_control_space(self, state_space: Any) -> Any:
        """An ``oc.RealVectorControlSpace`` over the physical input box."""
        from ompl import base as ob
        from ompl import control as oc

        cspace = oc.RealVectorControlSpace(state_space, self.control_dim)
        cb = ob.RealVectorBounds(self.control_dim)
        for i in range(self.control_dim):
            cb.setLow(i, float(self.input_low[i]))
            cb.setHigh(i, float(self.input_high[i]))
        cspace.setBounds(cb)
        return cspace

    @abstractmethod
    def state_to_ompl(self, q: FloatArray, state: Any) -> None:
        """Write the state vector ``q`` (shape ``(n,)``) into an OMPL state."""

    @abstractmethod
    def state_from_ompl(self, state: Any) -> FloatArray:
        """Read an OMPL state into a vector of shape ``(n,)``."""

    @abstractmethod
    def position_ompl(self, state: Any) -> tuple[float, ...]:
        """Reference point of an OMPL state, ``workspace_dim`` plain floats (validity-checker fast path)."""

    # Where the scene's start_yaw and start_velocity go in the state
    # (start_state). The defaults describe the older 2-D layouts by state
    # size, (x, y, yaw) and (x, y, vx, vy, ...), so that a user robot of
    # such a layout gets its start as before; the built-in robots override.
    def start_yaw_index(self) -> int | None:
        """Index of the heading [rad] in the state that ``start_yaw`` fills, or None."""
        return 2 if self.workspace_dim == 2 and self.state_dim == 3 else None

    def start_velocity_slice(self) -> slice | None:
        """Where the ``start_velocity`` vector (``workspace_dim`` entries) goes in the state, or None."""
        D = self.workspace_dim
        return slice(D, 2 * D) if D == 2 and self.state_dim >= 2 * D else None

    def start_state(self, scene: Any) -> FloatArray:
        """The robot's start state, assembled from the scene's start keys, shape ``(n,)``.

        See :func:`cbf_ompl.robots.start.assemble_start`: the position from
        ``start``, the heading from ``start_yaw`` [deg], the velocity from
        ``start_velocity``, the rest 0; the 2-D legacy whole-state starts.

        Raises
        ------
        ParameterError
            On field ``"robot"`` if the robot's ``workspace_dim`` is not the scene's ``dim``.
        SceneError
            On field ``"start"`` for another robot's whole state (2-D) or a
            start of the wrong length, on ``"start_velocity"`` for a
            velocity of the wrong length.
        """
        from .start import assemble_start

        return assemble_start(self, scene)

    def check_scene(self, scene: Any) -> None:
        """Refuse a scene of another workspace dimension (a :class:`ParameterError` on ``"robot"``)."""
        from .start import check_scene_dim

        check_scene_dim(self, scene)

    def state_limits_ok_ompl(self, state: Any) -> bool:
        """Internal state limits for one OMPL state (validity-checker fast path)."""
        return True

    def control_to_ompl(self, w: FloatArray, control: Any) -> None:
        """Write a physical input ``w`` (shape ``(m,)``) into an OMPL control."""
        for i in range(self.control_dim):
            control[i] = float(w[i])

    def control_from_ompl(self, control: Any) -> FloatArray:
        """Read an OMPL control into a physical input vector of shape ``(m,)``."""
        return np.array([control[i] for i in range(self.control_dim)], dtype=float)


# The keywords exact steering passes to Robot.terminal_connection.
_CONNECTION_KEYWORDS = ("dt", "slower")


def check_terminal_connection(robot: Robot) -> None:
    """Refuse a robot whose ``terminal_connection`` override does not take the ``dt`` and ``slower`` keywords.

    Exact steering calls ``robot.terminal_connection(q, target, dt=dt,
    slower=k)`` (the integration step, and a slower retry level for
    connections the CBF-QP rows refuse). An override with the older
    ``(q, target)`` signature would fail with a TypeError inside the
    first steering call; this check, run when a planner or an exact
    steering is built, names the signature needed instead. An override
    taking ``**kwargs`` is accepted.

    Raises
    ------
    ParameterError
        On field ``"robot"`` (value: the robot's class name).
    """
    method = getattr(type(robot), "terminal_connection", None)
    if method is None or method is Robot.terminal_connection:
        return
    try:
        params = inspect.signature(robot.terminal_connection).parameters
    except (TypeError, ValueError):  # a builtin or C callable: nothing to inspect
        return
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return
    keyword = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    missing = [k for k in _CONNECTION_KEYWORDS if k not in params or params[k].kind not in keyword]
    if not missing:
        return
    name = type(robot).__name__
    raise ParameterError(
        "robot",
        name,
        f"{name}.terminal_connection{inspect.signature(robot.terminal_connection)} does not take the "
        f"keyword(s) {', '.join(missing)}: exact steering calls terminal_connection(q, target, dt=dt, "
        "slower=k); override it as terminal_connection(self, q, target, dt=0.05, slower=0) (dt: the "
        "steering's integration step; slower: 0, 1, 2, ... asks for a slower connection, e.g. half the "
        "speed per level, or ignore it)",
    )
