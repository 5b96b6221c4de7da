"""The real (full, nonlinear) arm in contact with a spring–damper environment.

The plant integrates eq (7) with no approximation: full M(x), h(x, ẋ), K, the
optional structural damping, and the contact force of a compliant environment
behind a constraint curve p(r) = 0 (:class:`zerodyn.constraints.Constraint`,
p > 0 inside). The environment can only push::

    f_n = max(0, k p + c ṗ)  while p > 0,   f_n = 0 otherwise,
    F   = f_n ∇p/|∇p|        (force of the end effector on the environment)

so the reaction −F on the arm points out of the environment. The spring acts on p
itself: for a line (and any p that is a signed distance) p is the penetration depth in
m and k is in N/m; for a curve given by a p that is not a distance, k and c multiply
that p, so scale p to a distance (|∇p| = 1 on the surface) for k to keep its unit.

State ``X = [x, ẋ]`` (6n,), input τ (n,), N m, for an n-link arm (N = 3n coordinates).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from zerodyn.model import ArmModel
from zerodyn.constraints import Constraint

__all__ = ["ArmPlant", "PlantState", "MeasurementLayout", "measurement_layout",
           "measurement_program", "MEASUREMENT_CALLS", "MEASUREMENT_NAMES"]


@dataclass(frozen=True)
class MeasurementLayout:
    """Where each signal lives in the sampled measurement vector of an n-link arm.

    ``y = [x (N), ẋ (N), tip (2), tip velocity (2), F (2), Ḟ (2)]`` with N = 3n; each
    attribute but ``names`` and ``size`` is a slice into ``y``.

    Attributes
    ----------
    n_links : int
    x, xd : slice
        Generalised coordinates and their rates.
    theta, theta_dot : slice
        The joint angles and rates (the first n of ``x`` and of ``xd``).
    state : slice
        [x, ẋ], the plant state.
    tip, tip_velocity : slice
        End-effector position rₙ (m) and velocity (m/s).
    force, force_rate : slice
        Contact force F of the end effector on the environment (N) and its true rate.
    names : tuple of str
        One label per entry.
    size : int
        6n + 8.
    """

    n_links: int
    x: slice
    xd: slice
    theta: slice
    theta_dot: slice
    state: slice
    tip: slice
    tip_velocity: slice
    force: slice
    force_rate: slice
    names: tuple
    size: int

    @property
    def vector(self):
        """The same layout as a named :class:`~zerodyn.symbolic.layout.Layout` (blocks
        ``x``, ``xd``, ``tip``, ``tip_velocity``, ``force``, ``force_rate``)."""
        return _vector_layout(self.n_links)


@functools.lru_cache(maxsize=None)
def _vector_layout(n_links: int):
    from zerodyn.symbolic.layout import Layout

    N = 3 * n_links
    return Layout("y", (("x", (N,)), ("xd", (N,)), ("tip", (2,)),
                        ("tip_velocity", (2,)), ("force", (2,)), ("force_rate", (2,))))


@functools.lru_cache(maxsize=None)
def measurement_layout(n_links: int) -> MeasurementLayout:
    """The :class:`MeasurementLayout` of an ``n_links``-link arm.

    Parameters
    ----------
    n_links : int
        Number of links, at least 2.

    Returns
    -------
    MeasurementLayout
    """
    N = 3 * n_links
    names = (tuple(f"x[{i}]" for i in range(N)) + tuple(f"xd[{i}]" for i in range(N))
             + ("r2_x", "r2_y", "r2dot_x", "r2dot_y", "F_x", "F_y", "Fdot_x", "Fdot_y"))
    b = 2 * N
    return MeasurementLayout(
        n_links=n_links, x=slice(0, N), xd=slice(N, 2 * N), theta=slice(0, n_links),
        theta_dot=slice(N, N + n_links), state=slice(0, 2 * N), tip=slice(b, b + 2),
        tip_velocity=slice(b + 2, b + 4), force=slice(b + 4, b + 6),
        force_rate=slice(b + 6, b + 8), names=names, size=b + 8)


#: The arm's kernels :func:`measurement_program` calls, in the order of its table.
MEASUREMENT_CALLS = ("plant_line", "dynamics")


def measurement_program(n_links: int, n_params: int, kernels: dict):
    """The sampled measurement of the arm against a straight line, written once
    (:class:`~zerodyn.symbolic.sample_program.SampleProgram` ``measure``): what
    :meth:`ArmPlant.measure` returns for a line, and what the compiled loop measures.

    ``y = [X, r (tip), ṙ, F, Ḟ]`` under the held torque: the contact force of the
    ``plant_line`` kernel and, in contact, its exact rate Ḟ = (k ṗ + c p̈) n with
    p̈ = n·(J ẍ + J̇ ẋ) (n constant on a line).

    Parameters
    ----------
    n_links : int
        Number of links n.
    n_params : int
        Length of the model's parameter vector.
    kernels : dict
        The arm library's kernel layouts (it calls ``plant_line`` and ``dynamics``).

    Returns
    -------
    SampleProgram
        Inputs ``X`` (6n), ``u`` (n), ``plant`` (the model's parameters ``p`` and the
        line's environment ``env`` of ``plant_line``).
    """
    import sympy as sp

    from zerodyn.symbolic.layout import Layout
    from zerodyn.symbolic.sample_program import SampleProgram, dot

    n, N = n_links, 3 * n_links
    n_env = dict(kernels["plant_line"][0])["env"]
    prog = SampleProgram("zd_measure", [("X", Layout("X", (("x", (N,)), ("xd", (N,))))),
                                     ("u", Layout("u", (("tau", (n,)),))),
                                     ("plant", Layout("plant", (("p", (n_params,)),
                                                                ("env", (n_env,)))))],
                         measurement_layout(n).vector, kernels, MEASUREMENT_CALLS)
    X, tau, plant = prog.inputs["X"], prog.inputs["u"]["tau"], prog.inputs["plant"]
    x, xd, env = list(X["x"]), list(X["xd"]), list(plant["env"])
    o = prog.call("plant_line", x, xd, tau, plant["p"], env)
    dyn = prog.call("dynamics", x, xd, plant["p"])
    g, kenv, cenv = env[2 * N * N:2 * N * N + 2], env[2 * N * N + 3], env[2 * N * N + 4]
    v, qdd, J = o["tip_velocity"], list(o["qdd"]), dyn["J"]
    with sp.evaluate(False):
        a = [dot(J[r, :], qdd) + o["Jdot_qd"][r] for r in range(2)]
        acc = g[0] * a[0] + g[1] * a[1]
        rate = g[0] * v[0] + g[1] * v[1]
        fn_dot = prog.let("fndot", [kenv * rate + cenv * acc], exact=True)[0]
        contact = o["fn"][0] > 0
        Fdot = [sp.Piecewise((fn_dot * g[i], contact), (sp.Float(0.0), True))
                for i in range(2)]
    prog.output({"x": x, "xd": xd, "tip": o["tip"], "tip_velocity": v, "force": o["F"],
                 "force_rate": Fdot})
    return prog


#: Labels of the sampled measurement vector of the paper's 2-link arm.
MEASUREMENT_NAMES = measurement_layout(2).names


@dataclass(frozen=True)
class PlantState:
    """The arm and its contact evaluated at one state under a held torque.

    Attributes
    ----------
    qdd : ndarray, shape (N,)
        ẍ of eq (7).
    force : ndarray, shape (2,), N
        Force of the end effector on the environment.
    normal_force : float, N
        f_n of the contact law.
    normal : ndarray, shape (2,)
        ∇p (a unit vector for a line).
    penetration, penetration_rate : float
        p and ṗ.
    J : ndarray, shape (2, N) or None
        Tip Jacobian (None when the line kernel evaluated the state).
    Jdot_qd : ndarray, shape (2,)
    tip, tip_velocity : ndarray, shape (2,)
    """

    qdd: np.ndarray
    force: np.ndarray
    normal_force: float
    normal: np.ndarray
    penetration: float
    penetration_rate: float
    J: np.ndarray | None
    Jdot_qd: np.ndarray
    tip: np.ndarray
    tip_velocity: np.ndarray


class ArmPlant:
    """Continuous-time plant: the arm and its environment.

    Parameters
    ----------
    arm : ArmModel
        The arm (its params give the default spring and damper of the environment).
    constraint : Constraint, optional
        Default: the plane y = ``arm.params.surface_y``.
    stiffness, damping : float, optional
        Environment spring (N/m) and damper (N s/m); default from ``arm.params``.
    structural_damping : bool
        Use ``arm.damping_matrix`` (zero unless the damping ratio is set).
    """

    def __init__(self, arm: ArmModel, constraint: Constraint | None = None, *,
                 stiffness: float | None = None, damping: float | None = None,
                 structural_damping: bool = True):
        self.arm = arm
        self.nstates = 2 * arm.nq
        self.ninputs = arm.n_links
        self.layout = measurement_layout(arm.n_links)
        self.constraint = constraint or Constraint.plane_y(arm.params.surface_y)
        self.k = float(arm.params.env_stiffness if stiffness is None else stiffness)
        self.c = float(arm.params.env_damping if damping is None else damping)
        self._C = arm.damping_matrix if structural_damping else np.zeros((arm.nq, arm.nq))
        self._K = arm.K
        self._p = arm.p
        self._kernel = arm._dyn
        self._env = None
        if self.constraint.is_line:
            # straight line: the native kernel evaluates contact and eq (7) together
            normal = self.constraint.E(np.zeros(2))[1]
            self._env = np.concatenate([self._K.ravel(), self._C.ravel(),
                                        [normal[0], normal[1], self.constraint.p(np.zeros(2)),
                                         self.k, self.c]])
            self._line = arm._plant_line
            self._line_views = arm.kernels["plant_line"].offsets()
            self._qdd = self._line_views["qdd"][0]
            self._g = slice(2 * arm.nq ** 2, 2 * arm.nq ** 2 + 2)

    def initial_state(self) -> np.ndarray:
        """X0: the arm at rest at ``arm.x0``.

        Returns
        -------
        ndarray, shape (6n,)
            [``arm.x0``, 0]: the initial pose with zero rates.
        """
        return np.concatenate([self.arm.x0, np.zeros(self.arm.nq)])

    # ----------------------------------------------------------------- contact
    def _contact(self, r, v):
        """(f_n, unit normal n, p, ṗ) of the contact at tip position r, velocity v."""
        normal = self.constraint.E(r)[1]
        norm = float(np.hypot(normal[0], normal[1]))
        pen = self.constraint.p(r)
        rate = float(normal @ v)
        if pen <= 0.0:
            return 0.0, normal / norm, pen, rate
        return max(0.0, self.k * pen + self.c * rate), normal / norm, pen, rate

    def contact_force(self, X) -> np.ndarray:
        """F (2,), N: force of the end effector on the environment at state X.

        Parameters
        ----------
        X : ndarray, shape (6n,)
            Arm state [x, ẋ]: joint and elastic coordinates (rad, m) and their rates.

        Returns
        -------
        ndarray, shape (2,), N
            The contact force (zero while the tip is off the surface).
        """
        return self.evaluate(X, np.zeros(self.ninputs)).force

    # ---------------------------------------------------------------- dynamics
    def evaluate(self, X, tau) -> PlantState:
        """The arm and its contact at state ``X`` (6n,) under the torque ``tau`` (n,).

        Parameters
        ----------
        X : ndarray, shape (6n,)
            Arm state [x, ẋ]: joint and elastic coordinates (rad, m) and their rates.
        tau : ndarray, shape (n,), N m
            Joint torques.

        Returns
        -------
        PlantState
            Accelerations, contact force, penetration and tip kinematics.
        """
        N = self.arm.nq
        q = np.ascontiguousarray(X[:N])
        qd = np.ascontiguousarray(X[N:])
        if self._env is not None:
            o = self._line(q, qd, np.ascontiguousarray(tau, dtype=float), self._p, self._env)
            v = {name: o[sl].copy() for name, (sl, _) in self._line_views.items()}
            normal = self._env[self._g]
            return PlantState(v["qdd"], v["F"], float(v["fn"][0]), normal, float(v["pen"][0]),
                              float(normal @ v["tip_velocity"]), None, v["Jdot_qd"], v["tip"],
                              v["tip_velocity"])
        d = self.arm.dynamics_views(self._kernel(q, qd, self._p))
        J = d["J"].copy()
        tip = d["tip"].copy()
        v = J @ qd
        fn, n, pen, rate = self._contact(tip, v)
        F = fn * n
        rhs = -d["h"] - self._K @ q - self._C @ qd - J.T @ F
        rhs[:self.arm.n_links] += tau
        qdd = np.linalg.solve(d["M"], rhs)
        return PlantState(qdd, F, fn, n, pen, rate, J, d["Jdot_qd"].copy(), tip, v)

    def rhs(self, t, X, tau) -> np.ndarray:
        """Ẋ = [ẋ, ẍ] (6n,) for held torque τ.

        Parameters
        ----------
        t : float, s
            Time (the plant is time-invariant; for ODE solvers).
        X : ndarray, shape (6n,)
            Arm state [x, ẋ]: joint and elastic coordinates (rad, m) and their rates.
        tau : ndarray, shape (n,), N m
            Joint torques.

        Returns
        -------
        ndarray, shape (6n,)
            The state derivative.
        """
        N = self.arm.nq
        if self._env is not None:
            o = self._line(np.ascontiguousarray(X[:N]), np.ascontiguousarray(X[N:]),
                           tau, self._p, self._env)
            return np.concatenate([X[N:], o[self._qdd]])
        return np.concatenate([X[N:], self.evaluate(X, tau).qdd])

    def measure(self, t, X, tau) -> np.ndarray:
        """The sampled measurement [x, ẋ, rₙ, ṙₙ, F, Ḟ] (6n + 8,), see
        :class:`MeasurementLayout`.

        Ḟ is the exact rate of the contact force (the ``ideal`` sensor), computed from
        the acceleration under the torque ``tau`` held at that instant.

        Parameters
        ----------
        t : float, s
            Time of the sample (the plant is time-invariant).
        X : ndarray, shape (6n,)
            Arm state [x, ẋ]: joint and elastic coordinates (rad, m) and their rates.
        tau : ndarray, shape (n,), N m
            The torque held at that instant.

        Returns
        -------
        ndarray, shape (6n + 8,)
            [X, r2 (m), ṙ2 (m/s), F (N), Ḟ (N/s)]; Ḟ is zero without contact.
        """
        e = self.evaluate(X, tau)
        Fdot = np.zeros(2)
        if e.normal_force > 0.0:
            N = self.arm.nq
            J = e.J
            if J is None:
                J = self.arm.dynamics_views(self._kernel(
                    np.ascontiguousarray(X[:N]), np.ascontiguousarray(X[N:]), self._p))["J"]
            v, r2, n, fn = e.tip_velocity, e.tip, e.normal, e.normal_force
            a = J @ e.qdd + e.Jdot_qd
            H = self.constraint.dE_dr(r2)[1]
            normal = self.constraint.E(r2)[1]
            norm = float(np.hypot(normal[0], normal[1]))
            acc = float(normal @ a + v @ H @ v)
            fn_dot = self.k * e.penetration_rate + self.c * acc
            n_dot = (np.eye(2) - np.outer(n, n)) @ (H @ v) / norm
            Fdot = fn_dot * n + fn * n_dot
        return np.concatenate([X, e.tip, e.tip_velocity, e.force, Fdot])

    def outputs(self, X) -> np.ndarray:
        """[tip x, tip y, F_x, F_y] (4,): the outputs of the NonlinearIOSystem.

        Parameters
        ----------
        X : ndarray, shape (6n,)
            Arm state [x, ẋ]: joint and elastic coordinates (rad, m) and their rates.

        Returns
        -------
        ndarray, shape (4,)
            Tip position (m) and contact force (N).
        """
        e = self.evaluate(X, np.zeros(self.ninputs))
        return np.concatenate([e.tip, e.force])
