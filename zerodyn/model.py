"""Numeric model of the flexible arm: compiled eq (7) bound to a parameter set.

The symbolic model (:mod:`zerodyn.symbolic.model`) is compiled once to C and cached
on disk (:mod:`zerodyn.symbolic.codegen`); an :class:`ArmModel` binds the compiled
kernels to one :class:`~zerodyn.params.Params`. Loading from a warm cache imports no
sympy.

Coordinates ``x = [θ1 θ2 δ1 δ2 φ1 φ2]`` (rad, rad, m, m, rad, rad); the equation of
motion is the one stated in :class:`zerodyn.symbolic.model.SymbolicModel`, with the
optional structural damping ``C_d ẋ`` on its left-hand side.
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass

import numpy as np

from zerodyn.errors import InputError
from zerodyn.params import Params, ParamsError

__all__ = ["ArmModel", "load_kernels", "STATE_NAMES", "ModelError"]

#: Names of the generalised coordinates, in order.
STATE_NAMES = ("theta1", "theta2", "delta1", "delta2", "phi1", "phi2")
_LIBRARY = None


class ModelError(InputError):
    """A state or configuration the model cannot handle (named in the message)."""


def load_kernels(progress=None):
    """The compiled kernel library, built on first use and cached on disk.

    Parameters
    ----------
    progress : callable, optional
        ``progress(message)`` for the steps of a cold build (derivation, C code,
        compile, self-check).
    """
    global _LIBRARY
    if _LIBRARY is None:
        from zerodyn.symbolic import codegen, kernels, model, native

        definition = "\n".join(inspect.getsource(mod)
                               for mod in (model, kernels, codegen, native))
        _LIBRARY = codegen.build_or_load("arm", definition, kernels.kernel_specs,
                                         progress=progress)
    return _LIBRARY


@dataclass(frozen=True)
class Dynamics:
    """Terms of eq (7) at one state (arrays are fresh copies)."""

    M: np.ndarray
    h: np.ndarray
    J: np.ndarray
    r2: np.ndarray
    Jdot_qd: np.ndarray


class ArmModel:
    """The compiled spring-mass model bound to one parameter set.

    Parameters
    ----------
    params : Params
    progress : callable, optional
        Passed to :func:`load_kernels` for a cold build.

    Attributes
    ----------
    params : Params
    p : ndarray, shape (16,)
        Parameter vector of the compiled kernels.
    K : ndarray, shape (6, 6)
        Stiffness matrix of eq (6), N/m, N, N m per coordinate pair.
    D : ndarray, shape (6, 2)
        Input matrix of eq (7).
    damping_matrix : ndarray, shape (6, 6)
        Structural damping C_d (zero when ``params.damping_ratio`` is 0); see
        :meth:`modal_damping_matrix`.
    """

    def __init__(self, params: Params | None = None, *, progress=None):
        self.params = params if params is not None else Params()
        lib = load_kernels(progress)
        self._dyn = lib.kernel("dynamics")
        self._energy = lib.kernel("energy")
        self._hybrid = lib.kernel("hybrid")
        self._rigid = lib.kernel("rigid")
        self._hybrid_full = lib.kernel("hybrid_full")
        self._plant_line = lib.kernel("plant_line")
        self.p = np.array(self.params.model_vector(), dtype=float)
        K = np.zeros((6, 6))
        for link, (i_d, i_p) in ((1, (2, 4)), (2, (3, 5))):
            kb, ke, kd = self.params.link_stiffness(link)
            K[i_d, i_d], K[i_d, i_p], K[i_p, i_d], K[i_p, i_p] = kb, ke, ke, kd
        self.K = K
        self.K_flat = np.ascontiguousarray(K.ravel())
        self.D = np.zeros((6, 2))
        self.D[0, 0] = self.D[1, 1] = 1.0
        self.x0 = self.initial_state(self.params.elbow)
        self.damping_matrix = self.modal_damping_matrix(self.params.damping_ratio)

    # ------------------------------------------------------------- evaluation
    @staticmethod
    def _vec(v, name, n=6):
        a = np.ascontiguousarray(v, dtype=float)
        if a.shape != (n,):
            raise ModelError(f"{name} must have shape ({n},), got {a.shape}")
        return a

    def dynamics(self, q, qd) -> Dynamics:
        """M, h, J, r2 and J̇ẋ at (q, q̇)."""
        out = self._dyn(self._vec(q, "q"), self._vec(qd, "qd"), self.p)
        return Dynamics(out[:36].reshape(6, 6).copy(), out[36:42].copy(),
                        out[42:54].reshape(2, 6).copy(), out[54:56].copy(),
                        out[56:58].copy())

    def raw_dynamics(self, q, qd) -> np.ndarray:
        """The flat kernel output [M (36), h (6), J (12), r2 (2), J̇ẋ (2)].

        The buffer is reused by the next call; for hot loops only.
        """
        return self._dyn(q, qd, self.p)

    def mass_matrix(self, q) -> np.ndarray:
        """M(x), shape (6, 6)."""
        return self.dynamics(q, np.zeros(6)).M

    def bias(self, q, qd) -> np.ndarray:
        """h(x, ẋ), shape (6,)."""
        return self.dynamics(q, qd).h

    def jacobian(self, q) -> np.ndarray:
        """J(x) = ∂r2/∂x, shape (2, 6)."""
        return self.dynamics(q, np.zeros(6)).J

    def tip_position(self, q) -> np.ndarray:
        """r2(x), eq (2), shape (2,), m."""
        return self.dynamics(q, np.zeros(6)).r2

    def energy(self, q, qd) -> tuple[float, float]:
        """(kinetic eq 5, potential eq 6), J."""
        out = self._energy(self._vec(q, "q"), self._vec(qd, "qd"), self.p)
        return float(out[0]), float(out[1])

    def forward_dynamics(self, q, qd, tau, F, *, damping: bool = True) -> np.ndarray:
        """ẍ from eq (7): M⁻¹(Dτ − JᵀF − Kx − h − C_d ẋ).

        Parameters
        ----------
        q, qd : array_like, shape (6,)
        tau : array_like, shape (2,), N m
        F : array_like, shape (2,), N
            Force the end effector exerts on the environment.
        damping : bool
            Include the structural damping matrix.
        """
        q = self._vec(q, "q")
        qd = self._vec(qd, "qd")
        out = self._dyn(q, qd, self.p)
        M = out[:36].reshape(6, 6)
        J = out[42:54].reshape(2, 6)
        rhs = -out[36:42] - self.K @ q - J.T @ np.asarray(F, float)
        rhs[:2] += tau
        if damping:
            rhs -= self.damping_matrix @ qd
        return np.linalg.solve(M, rhs)

    def hybrid_terms(self, q):
        """The controller's model at zero deflection (approximation 5).

        Returns
        -------
        M0 : ndarray, shape (6, 6)
        dM0 : ndarray, shape (2, 6, 6)
            ∂M0/∂θk.
        ddM0 : ndarray, shape (2, 2, 6, 6)
            ∂²M0/∂θk∂θl.
        J0 : ndarray, shape (2, 6)
        dJ0 : ndarray, shape (2, 2, 6)
            ∂J0/∂θk (first index k).
        ddJ0 : ndarray, shape (2, 2, 2, 6)
        """
        out = self._hybrid(self._vec(q, "q"), self.p)
        sizes = (36, 72, 144, 12, 24, 48)
        shapes = ((6, 6), (2, 6, 6), (2, 2, 6, 6), (2, 6), (2, 2, 6), (2, 2, 2, 6))
        parts, i = [], 0
        for n, shape in zip(sizes, shapes):
            parts.append(out[i:i + n].reshape(shape).copy())
            i += n
        return tuple(parts)

    def rigid_terms(self, q, qd):
        """The rigid model (θ only): Mr (2, 2), hr (2,), Jr (2, 2), J̇r θ̇ (2,), r2 (2,)."""
        out = self._rigid(self._vec(q, "q"), self._vec(qd, "qd"), self.p)
        return (out[:4].reshape(2, 2).copy(), out[4:6].copy(), out[6:10].reshape(2, 2).copy(),
                out[10:12].copy(), out[12:14].copy())

    # -------------------------------------------------------------- analysis
    def inverse_kinematics(self, tip, elbow: str = "negative") -> np.ndarray:
        """Joint angles (θ1, θ2) that put the undeflected tip at ``tip``.

        Parameters
        ----------
        tip : array_like, shape (2,), m
        elbow : {'negative', 'positive'}
            Sign of θ2.

        Raises
        ------
        ModelError
            If the point is out of reach.
        """
        x, y = (float(v) for v in tip)
        l1, l2 = self.params.l1, self.params.l2
        c2 = (x * x + y * y - l1 * l1 - l2 * l2) / (2 * l1 * l2)
        if not -1.0 < c2 < 1.0:
            raise ModelError(f"tip position ({x}, {y}) m is out of reach of links "
                             f"l1 = {l1} m, l2 = {l2} m")
        if elbow not in ("negative", "positive"):
            raise ParamsError(f"elbow = {elbow!r} is not one of negative, positive")
        th2 = math.acos(c2) * (1.0 if elbow == "positive" else -1.0)
        th1 = math.atan2(y, x) - math.atan2(l2 * math.sin(th2), l1 + l2 * math.cos(th2))
        return np.array([th1, th2])

    def initial_state(self, elbow: str = "negative", tip=(1.2, None)) -> np.ndarray:
        """x0: tip at rest on the surface at (1.2, surface_y), zero deflection.

        Returns
        -------
        ndarray, shape (6,)
        """
        tip = (tip[0], self.params.surface_y if tip[1] is None else tip[1])
        x0 = np.zeros(6)
        x0[:2] = self.inverse_kinematics(tip, elbow)
        return x0

    def elbow_position(self, q) -> np.ndarray:
        """r1(x), eq (1), shape (2,), m."""
        th1, d1 = q[0], q[2]
        l1 = self.params.l1
        return np.array([l1 * math.cos(th1) - d1 * math.sin(th1),
                         l1 * math.sin(th1) + d1 * math.cos(th1)])

    def locked_modes(self, q=None):
        """Natural frequencies and mass-normalised mode shapes with θ held fixed.

        Returns
        -------
        omega : ndarray, shape (4,), rad/s, ascending
        shapes : ndarray, shape (4, 4)
            Columns are modes of [δ1 δ2 φ1 φ2] with Φᵀ M_ee Φ = I.
        """
        from scipy.linalg import eigh

        q = self.x0 if q is None else self._vec(q, "q")
        Mee = self.mass_matrix(q)[2:, 2:]
        Kee = self.K[2:, 2:]
        w2, shapes = eigh(Kee, Mee)
        return np.sqrt(w2), shapes

    def modal_damping_matrix(self, ratio: float, q=None) -> np.ndarray:
        """Structural damping giving every locked-joint elastic mode the ratio ``ratio``.

        C_ee = M_ee Φ diag(2ζωᵢ) Φᵀ M_ee on the elastic coordinates, evaluated at ``q``
        (default x0) and held constant; the θ rows and columns are zero (no joint
        friction, assumption 3).

        Returns
        -------
        ndarray, shape (6, 6), symmetric positive semidefinite
        """
        C = np.zeros((6, 6))
        if ratio == 0.0:
            return C
        q = self.x0 if q is None else q
        omega, shapes = self.locked_modes(q)
        Mee = self.mass_matrix(q)[2:, 2:]
        C[2:, 2:] = Mee @ shapes @ np.diag(2 * ratio * omega) @ shapes.T @ Mee
        return C
