"""Numeric model of the flexible arm: compiled eq (7) bound to a parameter set.

The symbolic model (:mod:`zerodyn.symbolic.model`) is compiled once to C and cached
on disk (:mod:`zerodyn.symbolic.codegen`); an :class:`ArmModel` binds the compiled
kernels to one :class:`~zerodyn.params.Params`. Loading from a warm cache imports no
sympy.

Coordinates ``x = [θ1 … θn, δ1 … δn, φ1 … φn]`` (rad, m, rad; for the paper's arm
``[θ1 θ2 δ1 δ2 φ1 φ2]``); the equation of motion is the one stated in
:class:`zerodyn.symbolic.model.SymbolicModel`, with the optional structural damping
``C_d ẋ`` on its left-hand side. One compiled library serves every arm with the same
number of links; it is cached per number of links.
"""

from __future__ import annotations

import functools
import importlib.util
import math
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from zerodyn.errors import InputError
from zerodyn.params import Params, ParamsError

__all__ = ["ArmModel", "Dynamics", "HybridModel", "RigidModel", "load_kernels",
           "state_names", "ModelError"]


def state_names(n_links: int) -> tuple[str, ...]:
    """Names of the generalised coordinates ``[θ1 … θn, δ1 … δn, φ1 … φn]``.

    Parameters
    ----------
    n_links : int
        Number of links n.

    Returns
    -------
    tuple of str, length 3n
        ``theta1 … thetan, delta1 … deltan, phi1 … phin``.
    """
    return tuple(f"{k}{i}" for k in ("theta", "delta", "phi") for i in range(1, n_links + 1))


_LIBRARIES: dict = {}


class ModelError(InputError):
    """A state or configuration the model cannot handle (named in the message)."""


def _stack(v, n: int, name: str) -> np.ndarray:
    a = np.ascontiguousarray(v, dtype=float)
    if a.ndim != 2 or a.shape[1] != n:
        raise ModelError(f"{name} must have shape (count, {n}), got {a.shape}")
    return a


def unpack_batch(spec, out: np.ndarray) -> dict:
    """Named, stacked views (count, *shape) of a batched kernel output (count, size)."""
    count = out.shape[0]
    return {name: out[:, sl].reshape((count, *shape))
            for name, (sl, shape) in spec.offsets().items()}


def _source(module: str) -> str:
    """The source text of ``module``, read without importing it (the derivation's
    modules import sympy, which a warm load does not need)."""
    spec = importlib.util.find_spec(module)
    return Path(spec.origin).read_text(encoding="utf-8")


def load_kernels(progress=None, *, n_links: int = 2):
    """The compiled kernel library of an ``n_links``-link arm, built on first use and
    cached on disk.

    The cache key hashes the description of the kernels (the number of links and the
    source of the modules that derive and generate them) with the versions of Python,
    sympy, numpy and the compiler (see :func:`zerodyn.symbolic.codegen.build_or_load`).

    Parameters
    ----------
    progress : callable, optional
        ``progress(done, total, message=None)`` (:mod:`zerodyn.progress`) over the
        steps of a cold build (derivation, C code, compile, self-check); its first
        message is the expected time and memory of the build
        (:func:`zerodyn.symbolic.kernels.build_cost`).
    n_links : int
        Number of links n (one library per n, kept for the process).

    Returns
    -------
    CompiledLibrary
        The loaded library (:class:`zerodyn.symbolic.codegen.CompiledLibrary`) of
        the kernels of :func:`zerodyn.symbolic.kernels.kernel_specs`.
    """
    lib = _LIBRARIES.get(n_links)
    if lib is None:
        from zerodyn.symbolic import codegen, kernels

        description = f"planar flexible arm, n_links = {n_links}"
        definition = "\n".join([description] + [_source(f"zerodyn.symbolic.{name}")
                                                for name in ("model", "kernels", "program",
                                                             "codegen", "loop", "dop853")])
        seconds, peak = kernels.build_cost(n_links)
        estimate = (f"about {seconds:.0f} s and {peak / 1e6:.0f} MB for {n_links} links "
                    "(measured on a 2-core machine)")
        lib = codegen.build_or_load(f"arm{n_links}", definition,
                                    functools.partial(kernels.kernel_specs,
                                                      n_links=n_links),
                                    progress=progress, estimate=estimate)
        _LIBRARIES[n_links] = lib
    return lib


@dataclass(frozen=True)
class Dynamics:
    """Terms of eq (7) at one state (arrays are fresh copies; N = 3n).

    Attributes
    ----------
    M : ndarray, shape (N, N)
    h : ndarray, shape (N,)
    J : ndarray, shape (2, N)
    tip : ndarray, shape (2,), m
        Position of the end effector rₙ.
    Jdot_qd : ndarray, shape (2,)
        J̇ẋ, m/s².
    """

    M: np.ndarray
    h: np.ndarray
    J: np.ndarray
    tip: np.ndarray
    Jdot_qd: np.ndarray


class HybridModel(NamedTuple):
    """The controller's model at zero deflection (approximation 5); N = 3n.

    Attributes
    ----------
    M0 : ndarray, shape (N, N)
    dM0 : ndarray, shape (n, N, N)
        ∂M0/∂θk.
    ddM0 : ndarray, shape (n, n, N, N)
        ∂²M0/∂θk∂θl.
    J0 : ndarray, shape (2, N)
    dJ0 : ndarray, shape (n, 2, N)
        ∂J0/∂θk (first index k).
    ddJ0 : ndarray, shape (n, n, 2, N)
    """

    M0: np.ndarray
    dM0: np.ndarray
    ddM0: np.ndarray
    J0: np.ndarray
    dJ0: np.ndarray
    ddJ0: np.ndarray


class RigidModel(NamedTuple):
    """The rigid model (θ only, δ = φ = 0).

    Attributes
    ----------
    Mr : ndarray, shape (n, n)
    hr : ndarray, shape (n,)
    Jr : ndarray, shape (2, n)
    Jr_dot_qd : ndarray, shape (2,)
        J̇r θ̇.
    tip : ndarray, shape (2,), m
    """

    Mr: np.ndarray
    hr: np.ndarray
    Jr: np.ndarray
    Jr_dot_qd: np.ndarray
    tip: np.ndarray


class ArmModel:
    """The compiled spring-mass model bound to one parameter set.

    Parameters
    ----------
    params : Params, optional
        Arm and environment parameters (default ``Params()``, the paper's arm).
    progress : callable, optional
        ``progress(done, total, message=None)``, passed to :func:`load_kernels` for a
        cold build.

    Attributes
    ----------
    params : Params
    n_links : int
        n; the model has N = 3n generalised coordinates.
    state_names : tuple of str
        Names of the N coordinates.
    p : ndarray, shape (P,)
        Parameter vector of the compiled kernels.
    K : ndarray, shape (N, N)
        Stiffness matrix of eq (6), N/m, N, N m per coordinate pair.
    D : ndarray, shape (N, n)
        Input matrix of eq (7).
    damping_matrix : ndarray, shape (N, N)
        Structural damping C_d (zero when ``params.damping_ratio`` is 0); see
        :meth:`modal_damping_matrix`.
    kernels : dict of str -> KernelSpec
        Layout of each compiled kernel (named outputs, see
        :meth:`zerodyn.symbolic.codegen.KernelSpec.offsets`).
    """

    def __init__(self, params: Params | None = None, *, progress=None):
        self.params = params if params is not None else Params()
        n = self.n_links = self.params.n_links
        N = self.nq = 3 * n
        self.state_names = state_names(n)
        lib = load_kernels(progress, n_links=n)
        self.kernels = lib.specs
        self._dyn = lib.kernel("dynamics")
        self._energy = lib.kernel("energy")
        self._hybrid = lib.kernel("hybrid")
        self._rigid = lib.kernel("rigid")
        self._hybrid_full = lib.kernel("hybrid_full")
        self._plant_line = lib.kernel("plant_line")
        self._dyn_batch = lib.batch("dynamics")
        self._hybrid_batch = lib.batch("hybrid")
        self._hybrid_full_batch = lib.batch("hybrid_full")
        self.p = np.array(self.params.model_vector(), dtype=float)
        K = np.zeros((N, N))
        for i in range(n):
            kb, ke, kd = self.params.link_stiffness(i + 1)
            i_d, i_p = n + i, 2 * n + i
            K[i_d, i_d], K[i_d, i_p], K[i_p, i_d], K[i_p, i_p] = kb, ke, ke, kd
        self.K = K
        self.K_flat = np.ascontiguousarray(K.ravel())
        self.D = np.zeros((N, n))
        self.D[:n, :n] = np.eye(n)
        self._dyn_views = self.kernels["dynamics"].offsets()
        self.x0 = self.initial_state(self.params.elbow,
                                     joints=self.params.initial_joints or None)
        self.damping_matrix = self.modal_damping_matrix(self.params.damping_ratio)

    # ------------------------------------------------------------- evaluation
    @property
    def coordinates(self) -> dict:
        """Index arrays of the coordinate groups: ``theta``, ``delta``, ``phi``,
        ``elastic`` (δ and φ together)."""
        n = self.n_links
        return {"theta": np.arange(n), "delta": np.arange(n, 2 * n),
                "phi": np.arange(2 * n, 3 * n), "elastic": np.arange(n, 3 * n)}

    def _vec(self, v, name, n=None):
        n = self.nq if n is None else n
        a = np.ascontiguousarray(v, dtype=float)
        if a.shape != (n,):
            raise ModelError(f"{name} must have shape ({n},), got {a.shape}")
        return a

    def dynamics(self, q, qd) -> Dynamics:
        """M, h, J, the tip position and J̇ẋ at (q, q̇).

        Parameters
        ----------
        q : array_like, shape (N,)
            Generalised coordinates x (rad, m).
        qd : array_like, shape (N,)
            Their rates ẋ (rad/s, m/s).

        Returns
        -------
        Dynamics
            The terms of eq (7) at (q, qd).
        """
        out = self._dyn(self._vec(q, "q"), self._vec(qd, "qd"), self.p)
        return Dynamics(**self.kernels["dynamics"].unpack(out))

    def raw_dynamics(self, q, qd) -> np.ndarray:
        """The flat kernel output [M, h, J, tip, J̇ẋ]; :meth:`dynamics_views` names it.

        The buffer is reused by the next call; for hot loops only.

        Parameters
        ----------
        q : ndarray, shape (N,), float, C-contiguous
            Generalised coordinates x (rad, m); not checked.
        qd : ndarray, shape (N,), float, C-contiguous
            Their rates ẋ (rad/s, m/s); not checked.

        Returns
        -------
        ndarray, shape (N² + N + 2N + 2 + 2,)
            The kernel's output buffer (overwritten by the next call).
        """
        return self._dyn(q, qd, self.p)

    def dynamics_views(self, flat) -> dict:
        """Named views (no copies) into a flat ``dynamics`` output: M, h, J, tip, Jdot_qd.

        Parameters
        ----------
        flat : ndarray
            An output of :meth:`raw_dynamics`.

        Returns
        -------
        dict of str -> ndarray
            ``M`` (N, N), ``h`` (N,), ``J`` (2, N), ``tip`` (2,), ``Jdot_qd`` (2,),
            views into ``flat``.
        """
        return {name: flat[sl].reshape(shape) for name, (sl, shape) in self._dyn_views.items()}

    def mass_matrix(self, q) -> np.ndarray:
        """M(x), shape (N, N).

        Parameters
        ----------
        q : array_like, shape (N,)
            Generalised coordinates x (rad, m).

        Returns
        -------
        ndarray, shape (N, N)
            The mass matrix of eq (7).
        """
        return self.dynamics(q, np.zeros(self.nq)).M

    def bias(self, q, qd) -> np.ndarray:
        """h(x, ẋ), shape (N,).

        Parameters
        ----------
        q : array_like, shape (N,)
            Generalised coordinates x (rad, m).
        qd : array_like, shape (N,)
            Their rates ẋ (rad/s, m/s).

        Returns
        -------
        ndarray, shape (N,)
            The Coriolis, centrifugal and gravity terms h of eq (7).
        """
        return self.dynamics(q, qd).h

    def jacobian(self, q) -> np.ndarray:
        """J(x) = ∂rₙ/∂x, shape (2, N).

        Parameters
        ----------
        q : array_like, shape (N,)
            Generalised coordinates x (rad, m).

        Returns
        -------
        ndarray, shape (2, N)
            The end-effector Jacobian.
        """
        return self.dynamics(q, np.zeros(self.nq)).J

    def tip_position(self, q) -> np.ndarray:
        """rₙ(x), eq (2), shape (2,), m.

        Parameters
        ----------
        q : array_like, shape (N,)
            Generalised coordinates x (rad, m).

        Returns
        -------
        ndarray, shape (2,), m
            Position of the end effector.
        """
        return self.dynamics(q, np.zeros(self.nq)).tip

    def energy(self, q, qd) -> tuple[float, float]:
        """(kinetic eq 5, potential eq 6), J.

        Parameters
        ----------
        q : array_like, shape (N,)
            Generalised coordinates x (rad, m).
        qd : array_like, shape (N,)
            Their rates ẋ (rad/s, m/s).

        Returns
        -------
        kinetic : float
            Kinetic energy, eq (5), J.
        potential : float
            Potential energy, eq (6), J.
        """
        out = self._energy(self._vec(q, "q"), self._vec(qd, "qd"), self.p)
        return float(out[0]), float(out[1])

    def forward_dynamics(self, q, qd, tau, F, *, damping: bool = True) -> np.ndarray:
        """ẍ from eq (7): M⁻¹(Dτ − JᵀF − Kx − h − C_d ẋ).

        Parameters
        ----------
        q, qd : array_like, shape (N,)
            Generalised coordinates x (rad, m) and their rates ẋ.
        tau : array_like, shape (n,), N m
            Joint torques.
        F : array_like, shape (2,), N
            Force the end effector exerts on the environment.
        damping : bool
            Include the structural damping matrix.

        Returns
        -------
        ndarray, shape (N,)
            ẍ (rad/s², m/s²).
        """
        q = self._vec(q, "q")
        qd = self._vec(qd, "qd")
        d = self.dynamics_views(self._dyn(q, qd, self.p))
        rhs = -d["h"] - self.K @ q - d["J"].T @ np.asarray(F, float)
        rhs[:self.n_links] += tau
        if damping:
            rhs -= self.damping_matrix @ qd
        return np.linalg.solve(d["M"], rhs)

    def dynamics_batch(self, q, qd) -> dict:
        """M, h, J, tip, J̇ẋ at many states in one kernel call.

        Parameters
        ----------
        q, qd : array_like, shape (count, N)
            Generalised coordinates (rad, m) and their rates, one state a row.

        Returns
        -------
        dict
            ``M`` (count, N, N), ``h`` (count, N), ``J`` (count, 2, N), ``tip``
            (count, 2), ``Jdot_qd`` (count, 2): row i is :meth:`dynamics` at
            (q[i], qd[i]).
        """
        q, qd = _stack(q, self.nq, "q"), _stack(qd, self.nq, "qd")
        return unpack_batch(self.kernels["dynamics"], self._dyn_batch(q, qd, self.p))

    def forward_dynamics_batch(self, q, qd, tau, F, *, damping: bool = True) -> np.ndarray:
        """:meth:`forward_dynamics` at many states: ẍ, shape (count, N).

        Parameters
        ----------
        q, qd : array_like, shape (count, N)
            Generalised coordinates (rad, m) and their rates, one state a row.
        tau : array_like, shape (count, n), N m
            Joint torques.
        F : array_like, shape (count, 2) or (2,), N
            Force the end effector exerts on the environment (one row a state, or
            shared).
        damping : bool
            Include the structural damping matrix.

        Returns
        -------
        ndarray, shape (count, N)
            Row i is :meth:`forward_dynamics` at point i.
        """
        q, qd = _stack(q, self.nq, "q"), _stack(qd, self.nq, "qd")
        d = unpack_batch(self.kernels["dynamics"], self._dyn_batch(q, qd, self.p))
        F = np.broadcast_to(np.asarray(F, float), (q.shape[0], 2))
        rhs = -d["h"] - q @ self.K.T - np.einsum("kij,ki->kj", d["J"], F)
        rhs[:, :self.n_links] += tau
        if damping:
            rhs -= qd @ self.damping_matrix.T
        return np.linalg.solve(d["M"], rhs[..., None])[..., 0]

    def hybrid_terms_batch(self, q) -> HybridModel:
        """:meth:`hybrid_terms` at many configurations.

        Parameters
        ----------
        q : array_like, shape (count, N)
            Generalised coordinates (rad, m), one configuration a row.

        Returns
        -------
        HybridModel
            Each field stacked along a leading axis of length count.
        """
        return self._hybrid_model(_stack(q, self.nq, "q"))

    def hybrid_terms(self, q) -> HybridModel:
        """The controller's model at zero deflection (approximation 5), see
        :class:`HybridModel`.

        Parameters
        ----------
        q : array_like, shape (N,)
            Generalised coordinates x (rad, m).

        Returns
        -------
        HybridModel
            M0, J0 and their θ derivatives at q.
        """
        return HybridModel(*(v[0] for v in self._hybrid_model(self._vec(q, "q")[None])))

    def _hybrid_model(self, q) -> HybridModel:
        """M0, J0 and their first θ derivatives from the ``hybrid`` kernel; the second
        derivatives from the first ones at shifted angles.

        At zero deflection every entry of M0 and J0 is a sum of terms in cos and sin
        of γ_k (for J0) or of γ_k − γ_l (for M0), γ_k = θ1 + … + θk, so along any one
        θj it has the form A + B cos θj + C sin θj, and so have its derivatives. For
        such f, f' = f(θj + π/2) − (f(θj) + f(θj + π))/2 exactly (A is the mean of f
        and its half-turn). Applied to ∂M0/∂θl and ∂J0/∂θl it gives ∂²/∂θj∂θl with
        2n + 1 evaluations of the first-derivative kernel (one batched call) and no
        truncation error: an n-link arm no longer compiles n²·N² second-derivative
        expressions that only this method returns.
        """
        n, k = self.n_links, q.shape[0]
        shifts = [np.zeros(self.nq)]
        for amount in (np.pi / 2, np.pi):
            for j in range(n):
                e = np.zeros(self.nq)
                e[j] = amount
                shifts.append(e)
        points = np.ascontiguousarray((q[None, :, :] + np.array(shifts)[:, None, :])
                                      .reshape(-1, self.nq))
        out = unpack_batch(self.kernels["hybrid"], self._hybrid_batch(points, self.p))
        parts = {name: v.reshape((2 * n + 1, k) + v.shape[1:]) for name, v in out.items()}

        def second(d):                   # d: (2n + 1, k, n, ...) first derivatives
            dd = d[1:n + 1] - (d[0][None] + d[n + 1:]) / 2        # (j, k, l, ...)
            dd = np.moveaxis(dd, 0, 1)                            # (k, j, l, ...)
            return (dd + np.swapaxes(dd, 1, 2)) / 2

        return HybridModel(parts["M0"][0], parts["dM0"][0], second(parts["dM0"]),
                           parts["J0"][0], parts["dJ0"][0], second(parts["dJ0"]))

    def rigid_terms(self, q, qd) -> RigidModel:
        """The rigid model (θ only), see :class:`RigidModel`.

        Parameters
        ----------
        q : array_like, shape (N,)
            Generalised coordinates x (rad, m).
        qd : array_like, shape (N,)
            Their rates ẋ (rad/s, m/s).

        Returns
        -------
        RigidModel
            The rigid terms at the joint angles and rates of (q, qd).
        """
        return RigidModel(*self.kernels["rigid"].unpack(
            self._rigid(self._vec(q, "q"), self._vec(qd, "qd"), self.p)).values())

    # -------------------------------------------------------------- analysis
    def inverse_kinematics(self, tip, elbow: str = "negative", *, joints=None) -> np.ndarray:
        """Joint angles θ that put the undeflected tip at ``tip``.

        Joints 3 … n are held at ``joints``; links 2 … n then form one rigid body seen
        from joint 2, and (θ1, θ2) solve the two-link problem with link 1 and that
        body (for n = 2, the paper's two links).

        Parameters
        ----------
        tip : array_like, shape (2,), m
            Target position of the undeflected end effector.
        elbow : {'negative', 'positive'}
            Sign of the angle between link 1 and the line from joint 2 to the tip.
        joints : array_like, shape (n − 2,), rad, optional
            θ3 … θn (default zeros).

        Returns
        -------
        ndarray, shape (n,), rad

        Raises
        ------
        ModelError
            If the point is out of reach.
        """
        x, y = (float(v) for v in tip)
        n = self.n_links
        rest = np.zeros(n - 2) if joints is None else np.asarray(joints, float)
        if rest.shape != (n - 2,):
            raise ModelError(f"joints must give θ3 … θ{n} (shape ({n - 2},)), got "
                             f"shape {rest.shape}")
        links = self.params.links
        l1 = links[0].l
        angle, px, py = 0.0, 0.0, 0.0          # links 2..n in the frame of link 2
        for i in range(1, n):
            if i >= 2:
                angle += rest[i - 2]
            px += links[i].l * math.cos(angle)
            py += links[i].l * math.sin(angle)
        d, alpha = math.hypot(px, py), math.atan2(py, px)
        c2 = (x * x + y * y - l1 * l1 - d * d) / (2 * l1 * d)
        if not -1.0 < c2 < 1.0:
            lengths = ", ".join(f"l{i + 1} = {link.l} m" for i, link in enumerate(links))
            raise ModelError(f"tip position ({x}, {y}) m is out of reach of links "
                             f"{lengths}")
        if elbow not in ("negative", "positive"):
            raise ParamsError(f"elbow = {elbow!r} is not one of negative, positive")
        th2 = math.acos(c2) * (1.0 if elbow == "positive" else -1.0)
        th1 = math.atan2(y, x) - math.atan2(d * math.sin(th2), l1 + d * math.cos(th2))
        return np.concatenate([[th1, th2 - alpha], rest])

    def initial_state(self, elbow: str = "negative", tip=(1.2, None), *,
                      joints=None) -> np.ndarray:
        """x0: tip at rest on the surface at (1.2, surface_y), zero deflection.

        Parameters
        ----------
        elbow : {'negative', 'positive'}
            Elbow branch, see :meth:`inverse_kinematics`.
        tip : (float, float or None), m
            Tip position; a ``None`` second entry is ``params.surface_y``.
        joints : array_like, shape (n − 2,), rad, optional
            θ3 … θn (default zeros).

        Returns
        -------
        ndarray, shape (N,)
        """
        tip = (tip[0], self.params.surface_y if tip[1] is None else tip[1])
        x0 = np.zeros(self.nq)
        x0[:self.n_links] = self.inverse_kinematics(tip, elbow, joints=joints)
        return x0

    def link_tips(self, q) -> np.ndarray:
        """Tip positions r1 … rn of the links (eqs 1–2), shape (n, 2), m.

        Parameters
        ----------
        q : array_like, shape (N,)
            Generalised coordinates x (rad, m).

        Returns
        -------
        ndarray, shape (n, 2), m
            Row i is the tip of link i + 1.
        """
        n = self.n_links
        q = self._vec(q, "q")
        out = np.zeros((n, 2))
        r, gamma = np.zeros(2), 0.0
        for i, link in enumerate(self.params.links):
            gamma += q[i] + (q[2 * n + i - 1] if i else 0.0)
            c, s = math.cos(gamma), math.sin(gamma)
            r = r + link.l * np.array([c, s]) + q[n + i] * np.array([-s, c])
            out[i] = r
        return out

    def elbow_position(self, q) -> np.ndarray:
        """r1(x), eq (1), shape (2,), m.

        Parameters
        ----------
        q : array_like, shape (N,)
            Generalised coordinates x (rad, m).

        Returns
        -------
        ndarray, shape (2,), m
            Position of the tip of link 1.
        """
        return self.link_tips(q)[0]

    def locked_modes(self, q=None):
        """Natural frequencies and mass-normalised mode shapes with θ held fixed.

        Parameters
        ----------
        q : array_like, shape (N,), optional
            Configuration at which M_ee is evaluated (default x0).

        Returns
        -------
        omega : ndarray, shape (2n,), rad/s, ascending
        shapes : ndarray, shape (2n, 2n)
            Columns are modes of [δ1 … δn φ1 … φn] with Φᵀ M_ee Φ = I.
        """
        n = self.n_links
        q = self.x0 if q is None else self._vec(q, "q")
        Mee = self.mass_matrix(q)[n:, n:]
        Kee = self.K[n:, n:]
        # K Φ = M Φ Ω² as a standard symmetric problem: M = L Lᵀ, A = L⁻¹ K L⁻ᵀ
        Li = np.linalg.inv(np.linalg.cholesky(Mee))
        A = Li @ Kee @ Li.T
        w2, V = np.linalg.eigh(0.5 * (A + A.T))
        return np.sqrt(w2), Li.T @ V

    def modal_damping_matrix(self, ratio: float, q=None) -> np.ndarray:
        """Structural damping giving every locked-joint elastic mode the ratio ``ratio``.

        C_ee = M_ee Φ diag(2ζωᵢ) Φᵀ M_ee on the elastic coordinates, evaluated at ``q``
        (default x0) and held constant; the θ rows and columns are zero (no joint
        friction, assumption 3).

        Parameters
        ----------
        ratio : float
            Damping ratio ζ of every elastic mode (0 gives the zero matrix).
        q : array_like, shape (N,), optional
            Configuration of the modes and of M_ee (default x0).

        Returns
        -------
        ndarray, shape (N, N), symmetric positive semidefinite
        """
        n = self.n_links
        C = np.zeros((self.nq, self.nq))
        if ratio == 0.0:
            return C
        q = self.x0 if q is None else q
        omega, shapes = self.locked_modes(q)
        Mee = self.mass_matrix(q)[n:, n:]
        C[n:, n:] = Mee @ shapes @ np.diag(2 * ratio * omega) @ shapes.T @ Mee
        return C
