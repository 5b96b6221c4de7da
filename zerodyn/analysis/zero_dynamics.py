"""Zero dynamics of the hybrid-controlled flexible arm along the task (eqs 25–34).

The normal form of eq (26) uses the output jet ξ = (r2, ṙ2, r̈2, r⃛2) and the internal
coordinates z = [φ1 φ2 φ̇1 φ̇2] (eq 33). At a time t and for given (ξ, z) the arm's
state is recovered by inverting eq (26):

* position level, for θ1, θ2, δ1, δ2 (Newton): r2(x) = r2 and g(x, F) = r̈2, where
  g = J_F F + J_P x is the controller's model of the tip acceleration (eq 11) and
  φ = z[:2];
* velocity level, linear: [J; J̃_P; S] ẋ = [ṙ2; r⃛2 − J_F Ḟ; φ̇] with S selecting φ.
  The 6×6 matrix N = [J; J̃_P; S] is the block that makes eq (26) invertible; its
  smallest singular value is reported along the trajectory.

With the input transformation of eq (17) (τ = τ*, servo inputs u = (u_P, u_F)) the
z-dynamics are ż = [φ̇, S ẍ] with ẍ from eq (7) of the chosen model — the real arm
(full M, h, structural damping) by default — which is eqs (28)–(30). The task is
"precisely tracked" when ξ follows the desired jet: the tip moves on the constraint
with s(r2) = y_Pd(t), the contact force equals its desired value f_Fd(t) along the
normal and is treated, as in the paper's eq (25), as an exogenous input, and
u = (y_Pd⁽⁴⁾, f̈_Fd).

Linearising about that motion gives eq (34),

    ż = Z1 ξ + Z2 z + Z3 u + Z4,

with Z1 = ∂ż/∂ξ (4×8: the paper's "r2" stands for the output jet of eq 30),
Z2 = ∂ż/∂z (4×4), Z3 = ∂ż/∂u (4×2), and Z4 the remainder that makes the
affine form exact at the reference. The derivative of the normal-form inverse is exact
(both levels of eq 26 are solved with N); the equation of motion under τ* is
differenced along the resulting directions (see :meth:`ZeroDynamicsModel.linearize`).
τ* is the input transformation of eq (17) written as the top of the controller's
output chain, (r2⁽⁴⁾, e_k⁽ʳᵏ⁾) = a(x, w) + b(x, w) τ with w = (F, Ḟ, F̈)
(:meth:`ZeroDynamicsModel.top`).

For an arm of n ≥ 3 links the jet also holds each extra output e_k = c_k·x up to
its relative degree r_k (:mod:`zerodyn.control.outputs`), the position level adds
c_k·x = e_k (and −c_k·w = ë_k for r_k = 4), the velocity level the rows c_k (and
−c_k ∂w/∂x), and z collects the remaining 3n − 2 − Σ r_k/2 coordinates and their
rates (:attr:`ZeroDynamicsModel.coordinates`, chosen by the code): the zero dynamics
has dimension 2·3n − Σ rᵢ with r = 4 for both tip components.

Only straight-line constraints are supported here (the reference tip path is then
r2d(t) = r_on + E⁻¹[y_Pd(t), 0]).

References
----------
Paper eqs (25)–(34), Fig. 6.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from zerodyn.analysis.numerics import integrate_affine
from zerodyn.control.flexible import (FlexibleHybridController, SingularConfigurationError,
                                      hybrid_terms, hybrid_terms_batch)
from zerodyn.control.outputs import ZERO_ROW_RTOL, extra_rows
from zerodyn.errors import InputError, ZeroDynamicsError, ZerodynWarning
from zerodyn.model import ArmModel
from zerodyn.progress import notify

__all__ = ["ZeroDynamicsModel", "ReferenceJet", "LinearizedZeroDynamics",
           "FrozenLinearization",
           "MODELS", "EVALUATIONS"]

#: Which equation of motion drives the internal coordinates.
MODELS = ("plant", "controller")

#: How :meth:`ZeroDynamicsModel.along_task` evaluates eq (34).
EVALUATIONS = ("eq34", "engine")


class FrozenLinearization(NamedTuple):
    """Eq (34) at one time, from :meth:`ZeroDynamicsModel.linearize`.

    Attributes
    ----------
    Z1, Z2, Z3 : ndarray, shapes (nz, nξ), (nz, nz), (nz, n)
    Z4 : ndarray, shape (nz,)
    state : ndarray, shape (6n,)
        The reconstructed arm state [x, ẋ].
    torque : ndarray, shape (n,), N m
        τ* there.
    transform_min_singular_value : float
        Of N = [J; J̃_P; extra rows; S].
    """

    Z1: np.ndarray
    Z2: np.ndarray
    Z3: np.ndarray
    Z4: np.ndarray
    state: np.ndarray
    torque: np.ndarray
    transform_min_singular_value: float


@dataclass(frozen=True)
class ReferenceJet:
    """Desired output jet and force at one time.

    Attributes
    ----------
    t : float, s
    xi : ndarray, shape (8 + Σ r_k,)
        (r2, ṙ2, r̈2, r⃛2), m, m/s, m/s², m/s³, then each extra output's value and
        derivatives below its relative degree r_k (rad, rad/s, …).
    r4 : ndarray, shape (2,)
        r2⁽⁴⁾, m/s⁴.
    F, Fdot, Fddot : ndarray, shape (2,)
        Contact force of the end effector on the environment and its derivatives.
    u : ndarray, shape (n,)
        Servo inputs (u_P, u_F) = (y_Pd⁽⁴⁾, f̈_Fd) of exact tracking, then e_kd⁽ʳᵏ⁾.
    degrees : tuple of int
        Relative degree r_k of each extra output.
    """

    t: float
    xi: np.ndarray
    r4: np.ndarray
    F: np.ndarray
    Fdot: np.ndarray
    Fddot: np.ndarray
    u: np.ndarray
    degrees: tuple = ()

    @property
    def exogenous(self) -> np.ndarray:
        """w = (F, Ḟ, F̈), shape (6,): the exogenous signals of the output chain."""
        return np.concatenate([self.F, self.Fdot, self.Fddot])

    def per_output(self) -> list:
        """The jet as per-output rows (y, y', …, y⁽ʳ⁾) for the engine
        (:meth:`~zerodyn.symbolic.chain.ChainZeroDynamics.at`): r2x, r2y with
        r = 4, then each extra output with its relative degree (``degrees``).

        Returns
        -------
        list of list of float
            One row per output, its value and derivatives up to its relative degree
            (2 + len(``degrees``) rows).
        """
        rows = [[*(self.xi[2 * lv + i] for lv in range(4)), self.r4[i]] for i in range(2)]
        k = 8
        for j, d in enumerate(self.degrees):
            rows.append([*self.xi[k:k + d], self.u[2 + j]])
            k += d
        return rows


@dataclass(frozen=True)
class LinearizedZeroDynamics:
    """Eq (34) on a time grid.

    Attributes
    ----------
    times : ndarray, shape (N,), s
    Z1 : ndarray, shape (N, nz, nξ)
    Z2 : ndarray, shape (N, nz, nz)
    Z3 : ndarray, shape (N, nz, n)
    Z4 : ndarray, shape (N, nz)
        For the paper's arm nz = 4, nξ = 8, n = 2.
    z : ndarray, shape (N, nz)
        Reference zero-dynamics state z*(t) about which the linearisation is made.
    states : ndarray, shape (N, 6n)
        Reconstructed arm state [x, ẋ] on the reference.
    torques : ndarray, shape (N, n), N m
        τ* on the reference.
    transform_min_singular_value : ndarray, shape (N,)
        Smallest singular value of N = [J; J̃_P; S] (eq 26 invertible iff > 0).
    z_reference : str
        ``'integrated'`` or ``'zero'``: about which z the linearisation was made
        (``'zero'`` also when the zero dynamics runs away, |φ*| > 0.5 rad, or cannot be
        integrated — an unstable case with no tracked motion of z).
    z_names : tuple of str
        Names of the internal coordinates (:attr:`ZeroDynamicsModel.coordinates`) and
        their rates.
    """

    times: np.ndarray
    Z1: np.ndarray
    Z2: np.ndarray
    Z3: np.ndarray
    Z4: np.ndarray
    z: np.ndarray
    states: np.ndarray
    torques: np.ndarray
    transform_min_singular_value: np.ndarray
    z_reference: str = "integrated"
    z_names: tuple = ("phi1", "phi2", "phi1_dot", "phi2_dot")

    def at(self, t):
        """(Z1, Z2, Z3, Z4) at time t, linear interpolation between grid points.

        Parameters
        ----------
        t : float or ndarray, shape (M,), s
            Time or times; outside the grid the first or last interval is
            extrapolated.

        Returns
        -------
        Z1, Z2, Z3, Z4 : ndarray
            Shapes (nz, nξ), (nz, nz), (nz, n), (nz,), each with a leading axis of
            length M for an array of times.
        """
        return tuple(self.interpolate(Z, t) for Z in (self.Z1, self.Z2, self.Z3, self.Z4))

    def interpolate(self, values, t):
        """Values given on :attr:`times`, linearly interpolated at time t.

        Parameters
        ----------
        values : ndarray, shape (N, ...)
            One value per grid time (a block of eq 34, or any quantity on the grid).
        t : float or ndarray, shape (M,), s
            Time or times; outside the grid the first or last interval is
            extrapolated.

        Returns
        -------
        ndarray, shape (...) or (M, ...)
        """
        ts = self.times
        i = np.clip(np.searchsorted(ts, t) - 1, 0, len(ts) - 2)
        a = (t - ts[i]) / (ts[i + 1] - ts[i])
        a = np.reshape(a, np.shape(a) + (1,) * (np.ndim(values) - 1))
        return (1 - a) * values[i] + a * values[i + 1]

    def to_pandas(self):
        """One row per time: t, z*, min singular value, τ*.

        Returns
        -------
        pandas.DataFrame
            Columns ``t``, one per name of ``z_names``, ``tau1`` … ``taun`` (N m) and
            ``transform_min_sv``.
        """
        import pandas as pd

        data = {"t": self.times}
        for i, n in enumerate(self.z_names):
            data[n] = self.z[:, i]
        for i, tau in enumerate(self.torques.T):
            data[f"tau{i + 1}"] = tau
        data["transform_min_sv"] = self.transform_min_singular_value
        return pd.DataFrame(data)


class ZeroDynamicsModel:
    """The map (t, ξ, z, u) ↦ ż for the paper's controller on a given arm.

    Parameters
    ----------
    controller : FlexibleHybridController
        Supplies the arm, the trajectories, the constraint (a straight line), the
        extra outputs of an arm of n ≥ 3 links and τ*.
    model : {'plant', 'controller'}
        Equation of motion for ẍ: ``'plant'`` is the real arm (full M(x), h, the
        structural damping of ``plant_arm``); ``'controller'`` is the controller's
        own model (M0, J0, no h, the controller's damping matrix if any). In both
        the output jet ξ uses the exact tip kinematics r2(x), ṙ2 = J(x)ẋ and the
        model's r̈2, r⃛2 (eqs 11–12), so the z-dynamics of eqs (28)–(30) are those of
        exact tracking of ξ; the real arm under τ* tracks ξ only up to the model
        error of approximations 5–6.
    plant_arm : ArmModel, optional
        The arm whose dynamics drive z under ``model='plant'`` (default: the
        controller's arm, including its damping matrix).

    Attributes
    ----------
    coordinates : tuple of int
        Indices into x of the internal coordinates: z = [x_S, ẋ_S]. The tip-body
        rotations φ come first (the paper's choice, eq 33), completed with the
        deflections δ that make N = [J; J̃_P; extra rows; S] best conditioned at the
        initial pose when the outputs leave more than n internal coordinates.
    nz : int
        Dimension of the zero dynamics, 2·3n − Σ rᵢ (4 for the paper's arm).
    """

    def __init__(self, controller: FlexibleHybridController, *, model: str = "plant",
                 plant_arm: ArmModel | None = None):
        if model not in MODELS:
            raise ValueError(f"model = {model!r} is not one of {', '.join(MODELS)}")
        if not controller.constraint.is_line:
            raise InputError("the zero-dynamics analysis supports straight-line "
                             f"constraints only, not {controller.constraint.description!r}")
        self.controller = controller
        self.arm = controller.arm
        self.plant_arm = plant_arm or controller.arm
        self.model = model
        c = controller.constraint
        E = c.E(np.zeros(2))
        self._E = E
        self._Einv = np.linalg.inv(E)
        r0 = np.zeros(2)
        self._r_on = r0 - self._Einv @ np.array([c.s(r0), c.p(r0)])
        n, N = self.arm.n_links, self.arm.nq
        self._n, self._N = n, N
        self.extra = controller.extra
        self.extra_degrees = controller.extra_degrees
        self._C = np.array([e.c for e in self.extra]).reshape(len(self.extra), N)
        self._C4 = self._C[[k for k, d in enumerate(self.extra_degrees) if d == 4]]
        n_pos = 4 + len(self.extra) + len(self._C4)
        self.nz = 2 * (N - n_pos)
        self._set_coordinates(self._choose_coordinates())
        steps = [1e-4, 2e-4, 4e-4, 8.0]
        self._xi_steps = np.concatenate([np.repeat(steps, 2)] + [
            steps[:d] for d in self.extra_degrees])
        self._z_steps = np.repeat([1e-6, 2e-4], self.nz // 2)

    def _rows(self, q, qd, F, Fdot):
        """Tip and extra-output rows of N at (q, q̇): [J; J̃_P; c; −c ∂w/∂x (degree 4)]."""
        arm = self.arm
        J = arm.dynamics_views(arm.raw_dynamics(np.ascontiguousarray(q), qd))["J"]
        terms = hybrid_terms(arm, q, qd, F, Fdot)
        rows = [J, terms.J_tilde, self._C]
        if len(self._C4):
            rows.append(-self._C4 @ terms.dw_dx)
        return np.vstack(rows), terms

    def _set_coordinates(self, idx) -> None:
        N, m = self._N, self.nz // 2
        self.coordinates = tuple(sorted(idx))
        self._S = np.zeros((m, N))
        self._S[np.arange(m), list(self.coordinates)] = 1.0
        self._unknown = np.array([i for i in range(N) if i not in self.coordinates])
        self._theta_guess = self.arm.x0[self._unknown].copy()

    def _choose_coordinates(self) -> tuple:
        """The internal coordinates: the φ first, completed by deflections δ.

        Among the candidates whose N is invertible at the initial pose (smallest
        singular value above 1e-9 of its largest entry), the one whose normal-form
        inverse at z = 0 follows the task (probed at 9 times) with the smallest
        elastic coordinates: z = 0 is then closest to the tracked motion.
        """
        from itertools import combinations

        n, N, m = self._n, self._N, self.nz // 2
        phi = list(range(2 * n, 3 * n))
        delta = list(range(n, 2 * n))
        ref = self.reference(0.0)
        rows, _ = self._rows(self.arm.x0, np.zeros(N), ref.F, ref.Fdot)
        limit = 1e-9 * np.abs(rows).max()

        def sv(idx):
            S = np.zeros((m, N))
            S[np.arange(m), list(idx)] = 1.0
            return np.linalg.svd(np.vstack([rows, S]), compute_uv=False)[-1]

        if m <= n:
            preferred = list(combinations(phi, m))
        else:
            preferred = [tuple(phi) + d for d in combinations(delta, m - n)]
        preferred = [c for c in preferred if sv(c) > limit]
        if not preferred:
            preferred = [c for c in combinations(phi + delta, m) if sv(c) > limit]
        if not preferred:
            raise ZeroDynamicsError("no choice of internal coordinates makes eq (26) "
                                    "invertible at the initial pose")
        if len(preferred) == 1:
            return preferred[0]
        t_end = self.controller.position.t_end
        scores = []
        for c in preferred:
            self._set_coordinates(c)
            guess, size = None, 0.0
            try:
                for t in np.linspace(0.0, t_end, 9):
                    ref = self.reference(float(t))
                    guess, _ = self.reconstruct(float(t), ref.xi, np.zeros(self.nz), ref.F,
                                                ref.Fdot, guess=guess)
                    size = max(size, float(np.max(np.abs(guess[n:3 * n]))))
            except (ZeroDynamicsError, np.linalg.LinAlgError):
                size = np.inf
            scores.append(size)
        return preferred[int(np.argmin(scores))]

    # ------------------------------------------------------------- reference
    def reference(self, t: float) -> ReferenceJet:
        """The desired output jet, force and servo inputs at t (exact tracking).

        Parameters
        ----------
        t : float, s
            Time along the task.

        Returns
        -------
        ReferenceJet
            The controller's position, force and extra-output references at t.
        """
        yd = self.controller.position.derivatives(t, 4)
        fd = self.controller.force.derivatives(t, 2)
        Ei, E = self._Einv, self._E
        r = [self._r_on + Ei @ np.array([yd[0], 0.0])]
        r += [Ei @ np.array([yd[k], 0.0]) for k in range(1, 5)]
        F = [E.T @ np.array([0.0, fd[k]]) for k in range(3)]
        xi, u = [np.concatenate(r[:4])], [yd[4], fd[2]]
        for tr, d in zip(self.controller.extra_trajectories, self.extra_degrees):
            ed = tr.derivatives(float(t), d)
            xi.append(ed[:d])
            u.append(ed[d])
        return ReferenceJet(t, np.concatenate(xi), r[4], F[0], F[1], F[2], np.array(u),
                            tuple(self.extra_degrees))

    # -------------------------------------------------------- normal form inverse
    def reconstruct(self, t, xi, z, F, Fdot, *, guess=None):
        """State [x, ẋ] (6n,) of eq (26)'s inverse for output jet ξ and internal z.

        Parameters
        ----------
        t : float, s
            Time (named in the error when Newton does not converge).
        xi : ndarray, shape (8 + Σ r_k,)
            Output jet, ordered as :attr:`ReferenceJet.xi`.
        z : ndarray, shape (nz,)
            Internal state [x_S, ẋ_S] (:attr:`coordinates` and their rates).
        F, Fdot : ndarray, shape (2,)
            Contact force (N) and its rate (N/s).
        guess : ndarray, shape (6n,), optional
            Start of the position-level Newton search (default: x0's entries).

        Returns
        -------
        X : ndarray, shape (6n,)
        sv_min : float
            Smallest singular value of N = [J; J̃_P; extra rows; S].
        """
        X, Nmat = self._inverse(t, xi, z, F, Fdot, guess=guess)
        return X, float(np.linalg.svd(Nmat, compute_uv=False)[-1])

    def _inverse(self, t, xi, z, F, Fdot, *, guess=None):
        """(X (6n,), N (3n, 3n)): eq (26)'s inverse and its matrix at the solution.

        Position level: Newton on the coordinates not in z for the targets of
        :meth:`_targets` (r2(x) = r2, g(x, F) = r̈2, c·x = e_k, −c·w = ë_k); its
        Jacobian is analytic, the rows of N (∂r2/∂x = J, ∂g/∂x = J̃_P, c, −c ∂w/∂x)
        restricted to the unknown columns. Velocity level: :meth:`_velocities`.
        """
        arm = self.arm
        N, m, U = self._N, self.nz // 2, self._unknown
        pos, vel = self._targets(xi, z)
        target = pos[:N - m]
        u = self._theta_guess.copy() if guess is None else np.asarray(guess)[U].copy()
        q = np.zeros(N)
        q[list(self.coordinates)] = z[:m]
        zero = np.zeros(N)
        scale = 1.0 + np.max(np.abs(xi[4:6]))
        previous = np.inf
        for _ in range(30):
            q[U] = u
            d = arm.dynamics_views(arm.raw_dynamics(q, zero))
            terms = hybrid_terms(arm, q, zero, F, zero[:2])
            res = [d["tip"], terms.r2_ddot]
            jac = [d["J"], terms.J_tilde]
            if len(self.extra):
                res.append(self._C @ q)
                jac.append(self._C)
            if len(self._C4):
                res.append(-self._C4 @ terms.w)
                jac.append(-(self._C4 @ terms.dw_dx))
            res = np.concatenate(res) - target
            size = np.max(np.abs(res))
            if size < 1e-12 * scale and size > 0.5 * previous:
                break               # at the round-off floor: Newton no longer gains
            previous = size
            step = np.linalg.solve(np.vstack(jac)[:, U], -res)
            u = u + step
            if np.max(np.abs(step)) < 1e-15 * (1.0 + np.max(np.abs(u))) or (
                    size < 1e-15 * scale):
                break
        else:
            raise ZeroDynamicsError(f"t = {t:.6g} s: the position-level inverse of eq (26) "
                                    "did not converge")
        q[U] = u
        qd, Nmat = self._velocities(q, vel, F, Fdot)
        return np.concatenate([q, qd]), Nmat

    def _inverse_batch(self, times, xi, zs, F, Fdot, guesses):
        """:meth:`_inverse` at many points at once, each Newton search started from
        its row of ``guesses`` (G, 6n) and stopped by the same rules; returns
        (X (G, 6n), N (G, 3n, 3n))."""
        arm = self.arm
        N, m, U = self._N, self.nz // 2, self._unknown
        G = times.size
        P, V = self._target_matrices
        jet = np.concatenate([xi, zs], axis=1)
        target = (jet @ P.T)[:, :N - m]
        q = np.zeros((G, N))
        q[:, list(self.coordinates)] = zs[:, :m]
        q[:, U] = guesses[:, U]
        zero = np.zeros((G, N))
        scale = 1.0 + np.max(np.abs(xi[:, 4:6]), axis=1)
        previous = np.full(G, np.inf)
        active = np.ones(G, bool)
        for _ in range(30):
            k = np.flatnonzero(active)
            if not k.size:
                break
            d = arm.dynamics_batch(q[k], zero[k])
            terms = hybrid_terms_batch(arm, q[k], zero[k], F[k], zero[k, :2])
            res = [d["tip"], terms.r2_ddot]
            jac = [d["J"], terms.J_tilde]
            if len(self.extra):
                res.append(q[k] @ self._C.T)
                jac.append(np.broadcast_to(self._C, (k.size, *self._C.shape)))
            if len(self._C4):
                res.append(-terms.w @ self._C4.T)
                jac.append(-np.einsum("ij,kjl->kil", self._C4, terms.dw_dx))
            res = np.concatenate(res, axis=1) - target[k]
            size = np.max(np.abs(res), axis=1)
            floor = (size < 1e-12 * scale[k]) & (size > 0.5 * previous[k])
            active[k[floor]] = False                # at the round-off floor
            go = ~floor
            k, res, size = k[go], res[go], size[go]
            previous[k] = size
            A = np.concatenate(jac, axis=1)[go][:, :, U]
            step = np.linalg.solve(A, -res[..., None])[..., 0]
            u = q[k][:, U] + step
            q[np.ix_(k, U)] = u
            done = (np.max(np.abs(step), axis=1) < 1e-15 * (1.0 + np.max(np.abs(u), axis=1))
                    ) | (size < 1e-15 * scale[k])
            active[k[done]] = False
        if np.any(active):
            t = times[np.flatnonzero(active)[0]]
            raise ZeroDynamicsError(f"t = {t:.6g} s: the position-level inverse of eq (26) "
                                    "did not converge")
        qd, Nmat = self._velocities_batch(q, jet @ V.T, F, Fdot, matrix=True)
        return np.concatenate([q, qd], axis=1), Nmat

    # --------------------------------------------------------------- dynamics
    def top(self, X, w):
        """The top of the controller's output chain: (a (n,), b (n, n)) with
        (r2⁽⁴⁾, e_k⁽ʳᵏ⁾) = a + b τ in the controller's model (eqs 13–17).

        ``w`` = (F, Ḟ, F̈) (6,), the force held exogenous. Rows: the tip (eq 15,
        b = J̃_P M0⁻¹ D), then each extra output (:func:`zerodyn.control.outputs.extra_rows`).

        Parameters
        ----------
        X : ndarray, shape (6n,)
            Arm state [x, ẋ].
        w : ndarray, shape (6,)
            (F, Ḟ, F̈), N, N/s, N/s².

        Returns
        -------
        a : ndarray, shape (n,)
            Drift of the top derivatives.
        b : ndarray, shape (n, n)
            Decoupling matrix.

        Raises
        ------
        ZeroDynamicsError
            If an extra output's relative degree at X is not the controller's.
        """
        N, ctl = self._N, self.controller
        q, qd = X[:N], X[N:]
        terms = hybrid_terms(self.arm, q, qd, w[:2], w[2:4])
        wv = terms.w if ctl.damping_matrix is None else (
            terms.w + terms.M0_inv @ (ctl.damping_matrix @ qd))
        a = [-terms.J_tilde @ wv + terms.J_F @ w[4:6] + terms.v1]
        b = [terms.decoupling]
        if self.extra:
            for k, (degree, row, drift, Frow) in enumerate(
                    extra_rows(self.extra, terms, self._n)):
                if degree != self.extra_degrees[k]:
                    raise ZeroDynamicsError(
                        f"extra output {k + 1} has relative degree {degree} at this state, "
                        f"not {self.extra_degrees[k]}: eq (26) does not hold there")
                a.append([-self._C[k] @ wv if degree == 2 else drift + Frow @ w[4:6]])
                b.append(row[None, :])
        return np.concatenate(a), np.vstack(b)

    def plant(self, X, w):
        """The motion that drives z: (f (6n,), G (6n, n)) with Ẋ = f + G τ, for
        ``model`` ('plant': eq (7) of ``plant_arm``; 'controller': M0, J0, no h).

        Parameters
        ----------
        X : ndarray, shape (6n,)
            Arm state [x, ẋ].
        w : ndarray, shape (6,)
            (F, Ḟ, F̈); only F enters.

        Returns
        -------
        f : ndarray, shape (6n,)
            Ẋ at τ = 0.
        G : ndarray, shape (6n, n)
            Input matrix [0; M⁻¹D].
        """
        N = self._N
        q, qd = X[:N], X[N:]
        if self.model == "plant":
            arm = self.plant_arm
            acc = arm.forward_dynamics(q, qd, np.zeros(self._n), w[:2])
            MinvD = np.linalg.solve(arm.dynamics(q, qd).M, arm.D)
        else:
            acc = self.accelerations_for_torque(X, np.zeros(self._n), w[:2])
            MinvD = np.linalg.solve(self.arm.hybrid_terms(q).M0, self.arm.D)
        return np.concatenate([qd, acc]), np.vstack([np.zeros((N, self._n)), MinvD])

    def output_jet(self, X, w):
        """The output chain's coordinates ξ(x, w), per output: (r2x, ṙ2x, r̈2x, r⃛2x),
        the same for r2y (eqs 11–12, the model's r̈2 = g and r⃛2), then each extra
        output (e, ė) or (e, ė, −c·w, −c·ẇ); shape (8 + Σ r_k,).

        Parameters
        ----------
        X : ndarray, shape (6n,)
            Arm state [x, ẋ].
        w : ndarray, shape (6,)
            (F, Ḟ, F̈); F and Ḟ enter.

        Returns
        -------
        ndarray, shape (8 + Σ r_k,)
            ξ in the engine's per-output order.
        """
        N = self._N
        q, qd = np.ascontiguousarray(X[:N]), np.ascontiguousarray(X[N:])
        d = self.arm.dynamics_views(self.arm.raw_dynamics(q, qd))
        levels = (d["tip"].copy(), d["J"] @ qd)
        terms = hybrid_terms(self.arm, q, qd, w[:2], w[2:4])
        levels += (terms.r2_ddot, terms.r2_dddot)
        out = [lv[i] for i in range(2) for lv in levels]
        for c, degree in zip(self._C, self.extra_degrees):
            out += [c @ q, c @ qd] + ([-c @ terms.w, -c @ terms.w_dot] if degree == 4 else [])
        return np.array(out)

    def output_chain(self):
        """The controller's output chain as an engine
        :class:`~zerodyn.symbolic.chain.OutputChain`.

        State x = [q, q̇] (6n), inputs τ (n), outputs r2 (base frame) and the extra
        outputs, exogenous w = (F, Ḟ, F̈) (6), η = the internal coordinates
        :attr:`coordinates` and their rates; ``coordinates`` is :meth:`output_jet`,
        ``top`` is :meth:`top` and ``plant`` is :meth:`plant`: the same functions
        that :meth:`linearize` evaluates, so the general engine and eq (34) compute
        the zero dynamics of one definition. The engine's blocks convert to eq (34)'s
        with :meth:`from_engine`.

        Returns
        -------
        OutputChain
            Relative degrees (4, 4, r_k …), with the scales and initial guess of the
            arm.
        """
        from zerodyn.symbolic.chain import OutputChain

        N, n = self._N, self._n
        S = list(self.coordinates)
        names = [e.name for e in self.extra] if self.extra else []
        return OutputChain(
            (4, 4, *self.extra_degrees), self.output_jet, self.top, self.plant,
            eta=S + [N + i for i in S], nstates=2 * N, nexogenous=6,
            inputs=[f"tau{i + 1}" for i in range(n)], outputs=["r2x", "r2y", *names],
            exogenous=["Fx", "Fy", "Fx'", "Fy'", "Fx''", "Fy''"],
            scales={"w": [10.0, 10.0, 100.0, 100.0, 1e3, 1e3], "xi": self._chain_xi_scales(),
                    "eta": np.repeat([0.01, 1.0], len(S))},
            guess=np.concatenate([self.arm.x0, np.zeros(N)]), name=f"{n}-link arm")

    def _chain_xi_scales(self):
        """Sizes of the engine's jet variations, per output (y, y', …): 0.01 (m or rad)
        at the value level and 1 above (the engine steps 1e-2 of them; η's are 0.01 for
        the coordinates, 1 for their rates). Along the three-link task ż bends fast
        with the tip position (the arm is near full reach): a 1 cm step leaves the
        region in which Newton solves the chain from its guess, and the extrapolated
        difference at 1 mm still errs by 4e-7 of Z1, at 0.1 mm by ~1e-10 (they then
        converge to eq 34's exact derivative of the normal-form inverse)."""
        return np.concatenate([[0.01, 1.0, 1.0, 1.0]] * 2
                              + [[0.01] + [1.0] * (d - 1) for d in self.extra_degrees])

    def from_engine(self, point, reference: ReferenceJet):
        """Eq (34)'s (Z1, Z3, Z4) from the engine's blocks at the same point.

        The engine holds v = (r2⁽⁴⁾, e_k⁽ʳᵏ⁾) and w = (F, Ḟ, F̈) as separate inputs
        and orders ξ per output; eq (34) has the servo inputs u = (u_P, u_F, …), in
        which r2⁽⁴⁾ = E⁻¹[u_P, 0] and F̈ = Eᵀ[0, u_F], and orders ξ per derivative
        level. Z2 is the same in both.

        Parameters
        ----------
        point : ZeroDynamicsPoint
            From ``output_chain().zero_dynamics().at(z, reference=ref.per_output(),
            exogenous=ref.exogenous)``.
        reference : ReferenceJet
            The reference at the point (its F̈ turns the engine's Z4 into eq 34's).

        Returns
        -------
        Z1 : ndarray, shape (nz, 8 + Σ r_k)
        Z3 : ndarray, shape (nz, n)
        Z4 : ndarray, shape (nz,)
        """
        order = [4 * i + lv for lv in range(4) for i in range(2)]
        order += list(range(8, point.Z1.shape[1]))
        Z1 = point.Z1[:, order]
        Zw = point.Zw
        Z3 = np.column_stack([point.Z3[:, :2] @ self._Einv[:, 0], Zw[:, 4:6] @ self._E[1],
                              point.Z3[:, 2:]])
        Z4 = point.Z4 - Zw[:, 4:6] @ reference.Fddot
        return Z1, Z3, Z4

    def servo_to_output(self, u):
        """v = (r2⁽⁴⁾ (2,), e_k⁽ʳᵏ⁾) and F̈ (2,) of the servo inputs u = (u_P, u_F, …):
        eqs (18)–(19) on a straight line, r2⁽⁴⁾ = E⁻¹[u_P, 0], F̈ = Eᵀ[0, u_F].

        Parameters
        ----------
        u : array_like, shape (n,)
            Servo inputs (u_P, u_F, e_kd⁽ʳᵏ⁾ …).

        Returns
        -------
        v : ndarray, shape (n,)
            (r2⁽⁴⁾, e_k⁽ʳᵏ⁾).
        Fddot : ndarray, shape (2,)
            F̈, N/s².
        """
        u = np.asarray(u, float)
        return (np.concatenate([self._Einv[:, 0] * u[0], u[2:]]), self._E[1] * u[1])

    def accelerations(self, t, X, F, Fdot, u, *, check: bool = True):
        """(ẍ (N,), τ* (n,)) at state X under eq (17) with servo inputs u (n,).

        τ* = b⁻¹(v − a) of the controller's output chain (:meth:`top`, the input
        transformation of eq (17) with the servos of eq (24) replaced by u), ẍ from
        :meth:`plant`. With ``check`` the decoupling matrix b must be better
        conditioned than the controller's limit, as in
        :meth:`~zerodyn.control.flexible.FlexibleHybridController.torque`.

        Parameters
        ----------
        t : float, s
            Time (named in the error).
        X : ndarray, shape (6n,)
            Arm state [x, ẋ].
        F, Fdot : ndarray, shape (2,)
            Contact force (N) and its rate (N/s).
        u : array_like, shape (n,)
            Servo inputs, see :meth:`servo_to_output`.
        check : bool
            Check the condition number of b.

        Returns
        -------
        qdd : ndarray, shape (N,)
            ẍ under τ*.
        tau : ndarray, shape (n,), N m
            τ*.

        Raises
        ------
        SingularConfigurationError
            With ``check``, if b is conditioned worse than the controller's limit.
        """
        N = self._N
        q, qd = X[:N], X[N:]
        v, Fdd = self.servo_to_output(u)
        a, b = self.top(X, np.concatenate([F, Fdot, Fdd]))
        if check:
            scaled = b if not self.extra else b / np.linalg.norm(b, axis=1, keepdims=True)
            cond = float(np.linalg.cond(scaled))
            if not cond <= self.controller.max_condition:
                raise SingularConfigurationError(t, cond, self.controller.max_condition)
        tau = np.linalg.solve(b, v - a)
        if self.model == "plant":
            return self.plant_arm.forward_dynamics(q, qd, tau, F), tau
        return self.accelerations_for_torque(X, tau, F), tau

    def accelerations_for_torque(self, X, tau, F):
        """ẍ of the controller's own model (M0, J0, no h, its damping) under τ.

        Parameters
        ----------
        X : ndarray, shape (6n,)
            Arm state [x, ẋ].
        tau : array_like, shape (n,), N m
            Joint torques.
        F : ndarray, shape (2,), N
            Contact force.

        Returns
        -------
        ndarray, shape (N,)
            ẍ.
        """
        N = self._N
        q, qd = X[:N], X[N:]
        M0, _, _, J0, _, _ = self.arm.hybrid_terms(q)
        rhs = -self.arm.K @ q - J0.T @ F
        rhs[:self._n] += tau
        if self.controller.damping_matrix is not None:
            rhs -= self.controller.damping_matrix @ qd
        return np.linalg.solve(M0, rhs)

    def zdot(self, t, xi, z, u, F, Fdot, *, guess=None):
        """ż of eqs (28)–(30) at (t, ξ, z, u); returns (ż, X, τ*, sv_min).

        Parameters
        ----------
        t : float, s
            Time.
        xi : ndarray, shape (8 + Σ r_k,)
            Output jet (:attr:`ReferenceJet.xi`).
        z : ndarray, shape (nz,)
            Internal state.
        u : array_like, shape (n,)
            Servo inputs.
        F, Fdot : ndarray, shape (2,)
            Contact force (N) and its rate (N/s).
        guess : ndarray, shape (6n,), optional
            Start of the Newton search of :meth:`reconstruct`.

        Returns
        -------
        zdot : ndarray, shape (nz,)
            ż.
        X : ndarray, shape (6n,)
            Reconstructed arm state.
        tau : ndarray, shape (n,), N m
            τ*.
        sv_min : float
            Smallest singular value of N.
        """
        X, sv = self.reconstruct(t, xi, z, F, Fdot, guess=guess)
        qdd, tau = self.accelerations(t, X, F, Fdot, u)
        S = list(self.coordinates)
        return np.concatenate([X[self._N:][S], qdd[S]]), X, tau, sv

    def rhs_on_reference(self, t, z, *, guess=None):
        """ż along the precisely tracked task: ξ, u, F from :meth:`reference`.

        Parameters
        ----------
        t : float, s
            Time.
        z : ndarray, shape (nz,)
            Internal state.
        guess : ndarray, shape (6n,), optional
            Start of the Newton search of :meth:`reconstruct`.

        Returns
        -------
        ndarray, shape (nz,)
            ż.
        """
        ref = self.reference(t)
        return self.zdot(t, ref.xi, z, ref.u, ref.F, ref.Fdot, guess=guess)[0]

    # ---------------------------------------------------------- linearisation
    def _velocities(self, q, v, F, Fdot):
        """ẋ = N(q)⁻¹ (v − c(q)) of the velocity level of eq (26), with N and its σ_min.

        ``v`` (N,) holds the velocity targets in the order of the rows of N
        ([ṙ2; r⃛2; ė_k; e⃛_k (degree 4); ż_S]); c(q) = [0; J_F Ḟ; 0; −c M0⁻¹ J0ᵀ Ḟ; 0]
        collects what the force rate contributes.
        """
        rows, terms = self._rows(q, np.zeros(self._N), F, Fdot)
        Nmat = np.vstack([rows, self._S])
        c = np.zeros(self._N)
        c[2:4] = terms.J_F @ Fdot
        if len(self._C4):
            k = 4 + len(self.extra)
            c[k:k + len(self._C4)] = -self._C4 @ terms.M0_inv @ terms.J0.T @ Fdot
        return np.linalg.solve(Nmat, v - c), Nmat

    def _targets(self, xi, z):
        """The right-hand sides of eq (26)'s two levels for jet ξ and internal z.

        Returns (position targets, velocity targets), each (N,), in the order of the
        rows of N: the position level [r2; r̈2; e_k; ë_k (degree 4); z_pos] (the
        values that r2(x), g(x, F), c·x, −c·w and S x must take) and the velocity
        level of :meth:`_velocities`.
        """
        m = self.nz // 2
        pos = [xi[0:2], xi[4:6]]
        vel = [xi[2:4], xi[6:8]]
        k, acc, jerk = 8, [], []
        for d in self.extra_degrees:
            pos_k, vel_k = xi[k], xi[k + 1]
            pos.append([pos_k])
            vel.append([vel_k])
            if d == 4:
                acc.append(xi[k + 2])
                jerk.append(xi[k + 3])
            k += d
        return (np.concatenate(pos + [acc, z[:m]]), np.concatenate(vel + [jerk, z[m:]]))

    @functools.cached_property
    def _target_matrices(self):
        """The matrices P, V (N × (nξ + nz)) with (position, velocity targets) =
        (P, V) · [ξ; z]: which jet and internal entries feed which row of eq (26)."""
        n_xi = self._xi_steps.size
        cols = n_xi + self.nz
        P, V = np.zeros((self._N, cols)), np.zeros((self._N, cols))
        for j in range(cols):
            e = np.zeros(cols)
            e[j] = 1.0
            P[:, j], V[:, j] = self._targets(e[:n_xi], e[n_xi:])
        return P, V

    def linearize(self, t, z, *, guess=None, blocks=("Z1", "Z2", "Z3"), reference=None
                  ) -> FrozenLinearization:
        """Eq (34) at time t about internal state z (:class:`FrozenLinearization`).

        The derivative of the normal-form inverse X = Φ⁻¹(ξ, z) of eq (26) is exact:
        both levels are solved with the same matrix N = [J; J̃_P; extra rows; S]
        (∂r2/∂x = J, ∂g/∂x = J̃_P at fixed F), so a direction (dξ, dz) moves the
        coordinates by dx = N⁻¹ dp and the rates by dẋ = N⁻¹ dv + ∂ẋ/∂x · dx, where
        dp, dv are the position and velocity targets it changes (:meth:`_targets`)
        and only the last term — how N(x) and J_F(x) Ḟ bend with x — is a central
        difference along dx. ż then moves by [dẋ_S; dẍ_S] with dẍ the central
        difference of the equation of motion under τ* along (dx, dẋ). Steps: 1e-6 in
        the coordinates of z (rad, m), 2e-4 in their rates, and for the jet the
        natural ratio between successive derivatives (~200 /s: 1e-6 m, 2e-4 m/s,
        4e-2 m/s², 8 m/s³); no Newton solve sits inside a difference, so the error is
        the truncation error of the differences (~1e-10 relative; see the tests for
        a comparison with extrapolated differences). Z3 = ∂ż/∂u is a difference of
        the equation of motion alone, in which u enters linearly. Blocks not in
        ``blocks`` are returned as NaN (and Z4 then too).

        Parameters
        ----------
        t : float, s
            Time.
        z : array_like, shape (nz,)
            Internal state about which to linearise.
        guess : ndarray, shape (6n,), optional
            Start of the position-level Newton search (a nearby reconstructed state).
        blocks : tuple of str, keyword-only
            Which of ``'Z1'``, ``'Z2'``, ``'Z3'`` to compute.
        reference : ReferenceJet, optional, keyword-only
            :meth:`reference` at t (computed when not given).

        Returns
        -------
        FrozenLinearization
            Z1 … Z4, the reconstructed state, τ* and σ_min of N there.
        """
        return self._linearize(t, z, guess=guess, blocks=blocks, reference=reference)[0]

    def _linearize(self, t, z, *, guess, blocks, reference):
        """(:class:`FrozenLinearization`, ż at the point)."""
        ref = self.reference(t) if reference is None else reference
        out = self._linearize_grid(np.array([float(t)]), np.asarray(z, float)[None, :],
                                   [ref], guess=guess, blocks=blocks)
        return FrozenLinearization(*(v[0] for v in out[:6]), float(out[6][0])), out[7][0]

    def _linearize_grid(self, times, zs, refs, *, guess=None, guesses=None, blocks,
                        progress=None, done=0, total=None):
        """Eq (34) at the points (times[i], zs[i]) with references ``refs``.

        The normal-form inverse runs point by point (Newton, each started from the
        previous point's state), or for all points at once when ``guesses`` (G, 6n)
        gives each its own start (:meth:`_inverse_batch`); the differences of
        :meth:`linearize` are then
        evaluated for all points and directions together, every state of a difference
        one row of a batched kernel call (:meth:`_accelerations_batch`,
        :meth:`_velocities_batch`).

        Returns
        -------
        tuple
            (Z1 (G, nz, nξ), Z2 (G, nz, nz), Z3 (G, nz, n), Z4 (G, nz), X (G, 6n),
            τ* (G, n), σ_min (G,), ż (G, nz)).
        """
        N, nz, m = self._N, self.nz, self.nz // 2
        S = list(self.coordinates)
        G = times.size
        X = np.empty((G, 2 * N))
        Nmats = np.empty((G, N, N))
        if guesses is not None:
            F, Fdot, _, xi = self._stacked(refs)
            X, Nmats = self._inverse_batch(times, xi, zs, F, Fdot, guesses)
            notify(progress, done + G, total)
        for i, (t, ref) in enumerate(zip(times, refs) if guesses is None else ()):
            try:
                X[i], Nmats[i] = self._inverse(t, ref.xi, zs[i], ref.F, ref.Fdot,
                                               guess=guess)
            except ZeroDynamicsError:
                if i:               # a singular configuration met earlier is reported
                    F, Fdot, u, _ = self._stacked(refs[:i])
                    self._accelerations_batch(times[:i], X[:i], F, Fdot, u, check=True)
                raise
            guess = X[i]
            notify(progress, done + i + 1, total)
        F, Fdot, u, xi = self._stacked(refs)
        sv = np.linalg.svd(Nmats, compute_uv=False)[:, -1]
        q, qd = X[:, :N], X[:, N:]
        qdd, tau = self._accelerations_batch(times, X, F, Fdot, u, check=True)
        f0 = np.concatenate([qd[:, S], qdd[:, S]], axis=1)
        n_xi, nu = xi.shape[1], u.shape[1]
        want = np.flatnonzero([("Z1" in blocks)] * n_xi + [("Z2" in blocks)] * nz)
        steps = np.concatenate([self._xi_steps, self._z_steps])
        P, V = self._target_matrices
        v0 = np.concatenate([xi, zs], axis=1) @ V.T                 # (G, N)
        D = np.full((G, nz, n_xi + nz), np.nan)
        if want.size:
            J = want.size
            Ninv = np.linalg.inv(Nmats)
            dq = np.einsum("gij,jd->gdi", Ninv, P[:, want])           # (G, J, N)
            dqd = np.einsum("gij,jd->gdi", Ninv, V[:, want])
            # a direction that moves the coordinates by more than its own size (N
            # poorly conditioned) gets a proportionally shorter step
            h = steps[want] / np.maximum(1.0, np.max(np.abs(dq), axis=2))   # (G, J)
            bend = np.flatnonzero(np.any(P[:, want] != 0, axis=0))
            if bend.size:
                # how the velocity level's solution bends with x along dq
                hb = h[:, bend, None]
                qb = np.stack([q[:, None, :] + hb * dq[:, bend],
                               q[:, None, :] - hb * dq[:, bend]])      # (2, G, B, N)
                rep = (2, G, bend.size)
                vel = self._velocities_batch(
                    qb.reshape(-1, N), _repeat(v0, rep), _repeat(F, rep),
                    _repeat(Fdot, rep)).reshape(2, G, bend.size, N)
                dqd[:, bend] += (vel[0] - vel[1]) / (2.0 * hb)
            dX = np.concatenate([dq, dqd], axis=2)                   # (G, J, 2N)
            hX = h[..., None] * dX
            states = np.stack([X[:, None, :] + hX, X[:, None, :] - hX])   # (2, G, J, 2N)
            rep = (2, G, J)
            acc = self._accelerations_batch(
                None, states.reshape(-1, 2 * N), _repeat(F, rep), _repeat(Fdot, rep),
                _repeat(u, rep), check=False)[0].reshape(2, G, J, N)
            D[:, :, want] = np.concatenate(
                [dqd[:, :, S], ((acc[0] - acc[1]) / (2.0 * h[..., None]))[:, :, S]],
                axis=2).transpose(0, 2, 1)
        Z1, Z2 = D[:, :, :n_xi], D[:, :, n_xi:]
        if "Z3" in blocks:
            hu = 1e2
            du = hu * np.eye(nu)
            uu = np.stack([u[:, None, :] + du, u[:, None, :] - du])      # (2, G, nu, nu)
            rep = (2, G, nu)
            acc = self._accelerations_batch(
                None, _repeat(X, rep), _repeat(F, rep), _repeat(Fdot, rep),
                uu.reshape(-1, nu), check=False)[0].reshape(2, G, nu, N)
            Z3 = np.concatenate([np.zeros((G, m, nu)),
                                 ((acc[0] - acc[1]) / (2 * hu))[:, :, S].transpose(0, 2, 1)],
                                axis=1)
        else:
            Z3 = np.full((G, nz, nu), np.nan)
        Z4 = (f0 - np.einsum("gij,gj->gi", Z1, xi) - np.einsum("gij,gj->gi", Z2, zs)
              - np.einsum("gij,gj->gi", Z3, u))
        return Z1, Z2, Z3, Z4, X, tau, sv, f0

    @functools.cached_property
    def _engine(self):
        """The engine's zero dynamics of :meth:`output_chain` (built once)."""
        return self.output_chain().zero_dynamics()

    def _engine_grid(self, times, zs, refs, *, guesses=None, blocks, progress=None,
                     done=0, total=None):
        """:meth:`_linearize_grid` through the engine (``evaluation='engine'`` of
        :meth:`along_task`): the same outputs, every block computed."""
        del blocks                                   # the engine computes them all
        N = self._N
        out = [[] for _ in range(8)]
        guess = None
        for i, (t, ref) in enumerate(zip(times, refs)):
            start = guess if guesses is None else guesses[i]
            pt = self._engine.at(zs[i], reference=ref.per_output(), exogenous=ref.exogenous,
                                 guess=start)
            Z1, Z3, Z4 = self.from_engine(pt, ref)
            q = pt.state[:N]
            rows, _ = self._rows(q, np.zeros(N), ref.F, ref.Fdot)
            sv = np.linalg.svd(np.vstack([rows, self._S]), compute_uv=False)[-1]
            for k, v in enumerate((Z1, pt.Z2, Z3, Z4, pt.state, pt.input, sv, pt.rate)):
                out[k].append(v)
            guess = pt.state
            notify(progress, done + i + 1, total)
        return tuple(np.array(v) for v in out)

    @staticmethod
    def _stacked(refs):
        """(F, Ḟ, u, ξ) of a list of :class:`ReferenceJet`, each stacked (G, …)."""
        return tuple(np.array([getattr(r, k) for r in refs]) for k in ("F", "Fdot", "u", "xi"))

    def _top_batch(self, X, W):
        """:meth:`top` at many states: (a (k, n), b (k, n, n)); W = (F, Ḟ, F̈) (k, 6)."""
        N, ctl, n = self._N, self.controller, self._n
        q, qd = X[:, :N], X[:, N:]
        terms = hybrid_terms_batch(self.arm, q, qd, W[:, :2], W[:, 2:4])
        wv = terms.w if ctl.damping_matrix is None else (
            terms.w + np.einsum("kij,kj->ki", terms.M0_inv, qd @ ctl.damping_matrix.T))
        a = [-np.einsum("kij,kj->ki", terms.J_tilde, wv)
             + np.einsum("kij,kj->ki", terms.J_F, W[:, 4:6]) + terms.v1]
        b = [terms.decoupling]
        if self.extra:
            MiD = terms.M0_inv[:, :, :n]
            scale = np.linalg.norm(MiD, axis=(1, 2))
            for k, (e, expected) in enumerate(zip(self.extra, self.extra_degrees)):
                c = self._C[k]
                r2 = c @ MiD                                            # (k, n)
                degree = np.where(np.linalg.norm(r2, axis=1)
                                  > ZERO_ROW_RTOL * np.linalg.norm(c) * scale, 2, 4)
                bad = np.flatnonzero(degree != expected)
                if bad.size:
                    raise ZeroDynamicsError(
                        f"extra output {k + 1} has relative degree {degree[bad[0]]} at this "
                        f"state, not {expected}: eq (26) does not hold there")
                if expected == 2:
                    a.append((-(wv @ c))[:, None])
                    b.append(r2[:, None, :])
                else:
                    dG = -np.einsum("j,kji->ki", c, terms.dw_dx)
                    row = np.einsum("ki,kij->kj", dG, MiD)
                    drift = (-np.einsum("ki,ki->k", dG, terms.w) - terms.w_ddot @ c)
                    Frow = -np.einsum("ki,kji->kj", np.einsum("j,kji->ki", c, terms.M0_inv),
                                      terms.J0)
                    a.append((drift + np.einsum("ki,ki->k", Frow, W[:, 4:6]))[:, None])
                    b.append(row[:, None, :])
        return np.concatenate(a, axis=1), np.concatenate(b, axis=1)

    def _accelerations_batch(self, times, X, F, Fdot, u, *, check: bool):
        """:meth:`accelerations` at many states: (ẍ (k, N), τ* (k, n)); ``times`` (k,)
        names the time of a singular configuration when ``check``."""
        N = self._N
        q, qd = X[:, :N], X[:, N:]
        v = np.concatenate([u[:, :1] * self._Einv[:, 0], u[:, 2:]], axis=1)
        Fdd = u[:, 1:2] * self._E[1]
        a, b = self._top_batch(X, np.concatenate([F, Fdot, Fdd], axis=1))
        if check:
            scaled = b if not self.extra else b / np.linalg.norm(b, axis=2, keepdims=True)
            cond = np.linalg.cond(scaled)
            bad = np.flatnonzero(~(cond <= self.controller.max_condition))
            if bad.size:
                i = bad[0]
                raise SingularConfigurationError(float(times[i]), float(cond[i]),
                                                 self.controller.max_condition)
        tau = np.linalg.solve(b, (v - a)[..., None])[..., 0]
        if self.model == "plant":
            return self.plant_arm.forward_dynamics_batch(q, qd, tau, F), tau
        model = self.arm.hybrid_terms_batch(q)
        M0, J0 = model.M0, model.J0
        rhs = -q @ self.arm.K.T - np.einsum("kij,ki->kj", J0, F)
        rhs[:, :self._n] += tau
        if self.controller.damping_matrix is not None:
            rhs -= qd @ self.controller.damping_matrix.T
        return np.linalg.solve(M0, rhs[..., None])[..., 0], tau

    def _velocities_batch(self, q, v, F, Fdot, *, matrix: bool = False):
        """:meth:`_velocities` at many configurations: ẋ (k, N) (all arguments stacked),
        with N (k, N, N) if ``matrix``."""
        arm, N, k = self.arm, self._N, q.shape[0]
        zero = np.zeros((k, N))
        J = arm.dynamics_batch(q, zero)["J"]
        terms = hybrid_terms_batch(arm, q, zero, F, Fdot)
        rows = [J, terms.J_tilde, np.broadcast_to(self._C, (k, *self._C.shape))]
        if len(self._C4):
            rows.append(-np.einsum("ij,kjl->kil", self._C4, terms.dw_dx))
        Nmat = np.concatenate(rows + [np.broadcast_to(self._S, (k, *self._S.shape))], axis=1)
        c = np.zeros((k, N))
        c[:, 2:4] = np.einsum("kij,kj->ki", terms.J_F, Fdot)
        if len(self._C4):
            j = 4 + len(self.extra)
            MJ = np.einsum("kij,klj->kil", terms.M0_inv, terms.J0)     # M0⁻¹ J0ᵀ
            c[:, j:j + len(self._C4)] = -np.einsum("ij,kjl,kl->ki", self._C4, MJ, Fdot)
        qd = np.linalg.solve(Nmat, (v - c)[..., None])[..., 0]
        return (qd, Nmat) if matrix else qd

    def force_sensitivity(self, t, z, *, guess=None):
        """ZF = ∂ż/∂(F, Ḟ), shape (nz, 4), at time t about z (the force held exogenous
        in eq 34; used to account for the force error of a real run).

        Every point and difference is one row of the batched inverse and dynamics
        (:meth:`_inverse_batch`, :meth:`_accelerations_batch`), so a whole grid costs
        about as much as one point.

        Parameters
        ----------
        t : float or ndarray, shape (G,), s
            Time, or the times of a grid of G points.
        z : ndarray, shape (nz,) or (G, nz)
            Internal state (one row per point for a grid).
        guess : ndarray, shape (6n,) or (G, 6n), optional
            Start of the Newton search of :meth:`reconstruct` (its first 3n entries,
            the positions, are used; default: x0's entries).

        Returns
        -------
        ndarray, shape (nz, 4) or (G, nz, 4)
            Central differences of ż in (Fx, Fy, Ḟx, Ḟy) (steps 1e-4 N, 1e-2 N/s).
        """
        N, S = self._N, list(self.coordinates)
        times = np.atleast_1d(np.asarray(t, dtype=float))
        G = times.size
        zs = np.asarray(z, dtype=float).reshape(G, self.nz)
        if guess is None:
            guesses = np.zeros((G, N))
            guesses[:, self._unknown] = self._theta_guess
        else:
            guesses = np.asarray(guess, dtype=float).reshape(G, -1)[:, :N]
        F, Fdot, u, xi = self._stacked([self.reference(float(s)) for s in times])
        steps = np.array([1e-4, 1e-4, 1e-2, 1e-2])
        shift = np.concatenate([np.diag(steps), -np.diag(steps)])          # (8, 4)
        W = (np.concatenate([F, Fdot], axis=1)[None] + shift[:, None]).reshape(-1, 4)
        rep = (8, G, 1)                    # differences × points, as _repeat lays out
        X, _ = self._inverse_batch(_repeat(times, rep), _repeat(xi, rep), _repeat(zs, rep),
                                   W[:, :2], W[:, 2:], _repeat(guesses, rep))
        qdd, _ = self._accelerations_batch(_repeat(times, rep), X, W[:, :2], W[:, 2:],
                                           _repeat(u, rep), check=True)
        f = np.concatenate([X[:, N:][:, S], qdd[:, S]], axis=1).reshape(2, 4, G, self.nz)
        ZF = ((f[0] - f[1]) / (2.0 * steps[:, None, None])).transpose(1, 2, 0)
        return ZF[0] if np.ndim(t) == 0 else ZF

    def reference_forces(self, times):
        """The desired contact force and its rate at many times (exact tracking).

        Parameters
        ----------
        times : array_like, shape (G,), s
            Times along the task.

        Returns
        -------
        F, Fdot : ndarray, shape (G, 2)
            Force of the end effector on the environment (N) and its rate (N/s), as
            :meth:`reference` gives them one time at a time.
        """
        fd = self.controller.force.evaluate(np.asarray(times, dtype=float), 1)
        normal = self._E[1]
        return fd[0][:, None] * normal, fd[1][:, None] * normal

    def along_task(self, times, *, z_reference: str = "integrated", progress=None,
                   blocks=("Z1", "Z2", "Z3"), evaluation: str = "eq34"
                   ) -> LinearizedZeroDynamics:
        """Eq (34) on the time grid ``times``.

        Parameters
        ----------
        times : array_like, shape (N,), s, increasing
            Time grid (at least 2 points).
        z_reference : {'integrated', 'zero'}
            The internal state about which to linearise. ``'integrated'`` follows the
            zero dynamics from z(0) = 0 under exact tracking: a first pass linearises
            about z = 0, the affine system ż = Z2 z + ż|_{z=0} is integrated on the
            grid (cubic interpolation, exponential steps) to give z*(t), and the second pass
            linearises about z*(t) — the error against the nonlinear zero dynamics
            is second order in |z*| (a test compares them). ``'zero'`` freezes z = 0.
        progress : callable, optional
            ``progress(done, total, message=None)`` in grid points, over both passes
            (:mod:`zerodyn.progress`).
        blocks : tuple of str
            Which of Z1, Z2, Z3 to compute (Z2 is always needed for 'integrated').
        evaluation : {'eq34', 'engine'}, keyword-only
            ``'eq34'``: :meth:`linearize`, batched over the grid. ``'engine'``: the
            general engine's evaluation of the same chain (:meth:`output_chain`,
            :meth:`~zerodyn.symbolic.chain.ChainZeroDynamics.at` point by point,
            Newton on Φ and twice-extrapolated differences, converted with
            :meth:`from_engine`); it computes every block and is some 50× slower — a
            check of eq (34), not a production path. The two agree to 1e-9 (tests).

        Returns
        -------
        LinearizedZeroDynamics
            The blocks on the grid, the reference z* and the reconstructed states and
            torques (``z_reference`` says which z was used).

        Raises
        ------
        ValueError
            If ``evaluation`` or ``z_reference`` is unknown or ``times`` is not an
            increasing grid of at least 2 points.
        """
        if evaluation not in EVALUATIONS:
            raise ValueError(f"evaluation = {evaluation!r} is not one of "
                             f"{', '.join(EVALUATIONS)}")
        times = np.asarray(times, float)
        if times.ndim != 1 or times.size < 2 or np.any(np.diff(times) <= 0):
            raise ValueError("times must be an increasing 1-D grid of at least 2 points")
        if z_reference not in ("integrated", "zero"):
            raise ValueError(f"z_reference = {z_reference!r} is not one of integrated, zero")
        passes = 2 if z_reference == "integrated" else 1
        total = passes * times.size
        done = [0]

        refs = [self.reference(float(t)) for t in times]

        grid = self._linearize_grid if evaluation == "eq34" else self._engine_grid

        def sweep(zs, which, guesses=None):
            out = grid(times, zs, refs, blocks=which, guesses=guesses, progress=progress,
                       done=done[0], total=total)
            done[0] += times.size
            return dict(zip(("Z1", "Z2", "Z3", "Z4", "X", "tau", "sv", "f0"), out))

        zeros = np.zeros((times.size, self.nz))
        zs, used = zeros, "zero"
        if passes == 1:
            out = sweep(zeros, tuple(blocks))
        else:
            first = sweep(zeros, ("Z2",))
            why = None
            try:
                # a run-away z*(t) (an unstable case) is no tracked motion of z to
                # linearise about: then the linearisation stays at z = 0
                zs = integrate_affine(times, np.array(first["Z2"]), np.array(first["f0"]),
                                      bound=_Z_LIMIT, bounded=self.nz // 2)
                used = "integrated"
            except ZeroDynamicsError as exc:
                why = str(exc)
            if used == "zero":
                import warnings

                warnings.warn(f"the zero dynamics runs away from the task ({why}); "
                              "linearised about z = 0 instead of z*(t)", ZerodynWarning,
                              stacklevel=2)
            if used == "integrated":
                # each point's Newton search starts from its first-pass state
                out = sweep(zs, tuple(blocks), guesses=first["X"])
            else:
                zs = zeros
                out = first if tuple(blocks) == ("Z2",) else sweep(zeros, tuple(blocks))
        notify(progress, total, total)
        names = [self.arm.state_names[i] for i in self.coordinates]
        return LinearizedZeroDynamics(times, np.array(out["Z1"]), np.array(out["Z2"]),
                                      np.array(out["Z3"]), np.array(out["Z4"]), zs,
                                      np.array(out["X"]), np.array(out["tau"]),
                                      np.array(out["sv"]), used,
                                      tuple(names + [f"{v}_dot" for v in names]))


def _repeat(a, shape):
    """Rows of ``a`` (G, k) laid out over shape = (2, G, J) (the two signs of a
    difference × the points × its directions), flattened to (2·G·J, k)."""
    two, G, J = shape
    return np.ascontiguousarray(np.broadcast_to(a[None, :, None], (two, G, J, *a.shape[1:]))
                                ).reshape(-1, *a.shape[1:])


#: Largest |φ| (rad) of an integrated z*(t) accepted as a tracked motion.
_Z_LIMIT = 0.5
