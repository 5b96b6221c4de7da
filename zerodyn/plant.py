"""The real (full, nonlinear) arm in contact with a spring–damper environment.

The plant integrates eq (7) with no approximation: full M(x), h(x, ẋ), K, the
optional structural damping, and the contact force of a compliant environment
behind a constraint curve p(r) = 0 (:class:`zerodyn.trajectories.Constraint`,
p > 0 inside). The environment can only push::

    f_n = max(0, k p + c ṗ)  while p > 0,   f_n = 0 otherwise,
    F   = f_n ∇p/|∇p|        (force of the end effector on the environment)

so the reaction −F on the arm points out of the environment. The spring acts on p
itself: for a line (and any p that is a signed distance) p is the penetration depth in
m and k is in N/m; for a curve given by a p that is not a distance, k and c multiply
that p, so scale p to a distance (|∇p| = 1 on the surface) for k to keep its unit.

State ``X = [x, ẋ]`` (12,), input τ (2,), N m.
"""

from __future__ import annotations

import numpy as np

from zerodyn.model import ArmModel
from zerodyn.trajectories import Constraint

__all__ = ["ArmPlant", "MEASUREMENT_NAMES"]

#: Layout of the sampled measurement vector handed to controllers.
MEASUREMENT_NAMES = (tuple(f"x[{i}]" for i in range(6)) + tuple(f"xd[{i}]" for i in range(6))
                     + ("r2_x", "r2_y", "r2dot_x", "r2dot_y", "F_x", "F_y", "Fdot_x",
                        "Fdot_y"))


class ArmPlant:
    """Continuous-time plant: the arm and its environment.

    Parameters
    ----------
    arm : ArmModel
    constraint : Constraint, optional
        Default: the plane y = ``arm.params.surface_y``.
    stiffness, damping : float, optional
        Environment spring (N/m) and damper (N s/m); default from ``arm.params``.
    structural_damping : bool
        Use ``arm.damping_matrix`` (zero unless the damping ratio is set).
    """

    nstates = 12
    ninputs = 2

    def __init__(self, arm: ArmModel, constraint: Constraint | None = None, *,
                 stiffness: float | None = None, damping: float | None = None,
                 structural_damping: bool = True):
        self.arm = arm
        self.constraint = constraint or Constraint.plane_y(arm.params.surface_y)
        self.k = float(arm.params.env_stiffness if stiffness is None else stiffness)
        self.c = float(arm.params.env_damping if damping is None else damping)
        self._C = arm.damping_matrix if structural_damping else np.zeros((6, 6))
        self._K = arm.K
        self._p = arm.p
        self._kernel = arm._dyn
        self._env = None
        if self.constraint.is_line:
            # straight line: the native kernel evaluates contact and eq (7) together
            g = self.constraint.E(np.zeros(2))[1]
            self._env = np.concatenate([self._K.ravel(), self._C.ravel(),
                                        [g[0], g[1], self.constraint.p(np.zeros(2)),
                                         self.k, self.c]])
            self._line = arm._plant_line

    def initial_state(self) -> np.ndarray:
        """X0: the arm at rest at ``arm.x0``."""
        return np.concatenate([self.arm.x0, np.zeros(6)])

    # ----------------------------------------------------------------- contact
    def _contact(self, r, v):
        """(f_n, unit normal n, p, ṗ) of the contact at tip position r, velocity v."""
        g = self.constraint.E(r)[1]
        norm = float(np.hypot(g[0], g[1]))
        pen = self.constraint.p(r)
        rate = float(g @ v)
        if pen <= 0.0:
            return 0.0, g / norm, pen, rate
        return max(0.0, self.k * pen + self.c * rate), g / norm, pen, rate

    def contact_force(self, X) -> np.ndarray:
        """F (2,), N: force of the end effector on the environment at state X."""
        return self._accel(X, np.zeros(2))[1]

    # ---------------------------------------------------------------- dynamics
    def _accel(self, X, tau):
        q = np.ascontiguousarray(X[:6])
        qd = np.ascontiguousarray(X[6:])
        if self._env is not None:
            o = self._line(q, qd, np.ascontiguousarray(tau, dtype=float), self._p, self._env)
            g = self._env[72:74]
            return (o[:6].copy(), o[6:8].copy(), float(o[14]), g, float(o[15]),
                    float(g @ o[10:12]), None, o[12:14].copy(), o[8:10].copy(),
                    o[10:12].copy())
        out = self._kernel(q, qd, self._p)
        M = out[:36].reshape(6, 6)
        J = out[42:54].reshape(2, 6)
        r2 = out[54:56].copy()
        v = J @ qd
        fn, n, pen, rate = self._contact(r2, v)
        F = fn * n
        rhs = -out[36:42] - self._K @ q - self._C @ qd - J.T @ F
        rhs[0] += tau[0]
        rhs[1] += tau[1]
        qdd = np.linalg.solve(M, rhs)
        return qdd, F, fn, n, pen, rate, J, out[56:58].copy(), r2, v

    def rhs(self, t, X, tau) -> np.ndarray:
        """Ẋ = [ẋ, ẍ] (12,) for held torque τ."""
        if self._env is not None:
            o = self._line(np.ascontiguousarray(X[:6]), np.ascontiguousarray(X[6:]),
                           tau, self._p, self._env)
            return np.concatenate([X[6:], o[:6]])
        qdd = self._accel(X, tau)[0]
        return np.concatenate([X[6:], qdd])

    def measure(self, t, X, tau) -> np.ndarray:
        """The sampled measurement [x, ẋ, r2, ṙ2, F, Ḟ] (20,), see
        :data:`MEASUREMENT_NAMES`.

        Ḟ is the exact rate of the contact force (the ``ideal`` sensor), computed from
        the acceleration under the torque ``tau`` held at that instant.
        """
        qdd, F, fn, n, pen, rate, J, Jdqd, r2, v = self._accel(X, tau)
        Fdot = np.zeros(2)
        if fn > 0.0:
            if J is None:
                J = self._kernel(np.ascontiguousarray(X[:6]), np.ascontiguousarray(X[6:]),
                                 self._p)[42:54].reshape(2, 6).copy()
            a = J @ qdd + Jdqd
            H = self.constraint.dE_dr(r2)[1]
            g = self.constraint.E(r2)[1]
            norm = float(np.hypot(g[0], g[1]))
            acc = float(g @ a + v @ H @ v)
            fn_dot = self.k * rate + self.c * acc
            n_dot = (np.eye(2) - np.outer(n, n)) @ (H @ v) / norm
            Fdot = fn_dot * n + fn * n_dot
        return np.concatenate([X, r2, v, F, Fdot])

    def outputs(self, X) -> np.ndarray:
        """[tip x, tip y, F_x, F_y] (4,): the outputs of the NonlinearIOSystem."""
        _, F, _, _, _, _, _, _, r2, _ = self._accel(X, np.zeros(2))
        return np.concatenate([r2, F])
