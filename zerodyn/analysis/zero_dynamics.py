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
affine form exact at the reference. The derivatives are central finite differences
of the nonlinear map (step chosen per column; see :func:`zero_dynamics_linearization`).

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

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from zerodyn.analysis.jacobian import central_difference
from zerodyn.control.flexible import FlexibleHybridController, hybrid_terms
from zerodyn.errors import ComputationError, InputError, ZerodynWarning
from zerodyn.model import ArmModel
from zerodyn.progress import notify

__all__ = ["ZeroDynamicsModel", "ReferenceJet", "LinearizedZeroDynamics",
           "FrozenLinearization",
           "ZeroDynamicsError", "MODELS"]

#: Which equation of motion drives the internal coordinates.
MODELS = ("plant", "controller")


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


class ZeroDynamicsError(ComputationError):
    """The normal-form inversion failed (message names time and cause)."""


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
    """

    t: float
    xi: np.ndarray
    r4: np.ndarray
    F: np.ndarray
    Fdot: np.ndarray
    Fddot: np.ndarray
    u: np.ndarray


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

    def at(self, t: float):
        """(Z1, Z2, Z3, Z4) at time t, linear interpolation between grid points."""
        ts = self.times
        i = int(np.clip(np.searchsorted(ts, t) - 1, 0, len(ts) - 2))
        a = (t - ts[i]) / (ts[i + 1] - ts[i])
        return tuple((1 - a) * Z[i] + a * Z[i + 1] for Z in (self.Z1, self.Z2, self.Z3,
                                                            self.Z4))

    def to_pandas(self):
        """One row per time: t, z*, min singular value, τ*."""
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
        steps = [1e-6, 2e-4, 4e-2, 8.0]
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
        """The desired output jet, force and servo inputs at t (exact tracking)."""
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
        return ReferenceJet(t, np.concatenate(xi), r[4], F[0], F[1], F[2], np.array(u))

    # -------------------------------------------------------- normal form inverse
    def reconstruct(self, t, xi, z, F, Fdot, *, guess=None):
        """State [x, ẋ] (6n,) of eq (26)'s inverse for output jet ξ and internal z.

        Returns
        -------
        X : ndarray, shape (6n,)
        sv_min : float
            Smallest singular value of N = [J; J̃_P; extra rows; S].
        """
        arm = self.arm
        N, m, U = self._N, self.nz // 2, self._unknown
        r2, rd, rdd, rddd = xi[0:2], xi[2:4], xi[4:6], xi[6:8]
        ex_pos, ex_vel, k = [], [], 8
        for d in self.extra_degrees:
            jet = xi[k:k + d]
            ex_pos.append(jet[0])
            ex_vel.append(jet[1])
            k += d
        ex4_acc = [xi[8 + sum(self.extra_degrees[:j]) + 2]
                   for j, d in enumerate(self.extra_degrees) if d == 4]
        ex4_jerk = [xi[8 + sum(self.extra_degrees[:j]) + 3]
                    for j, d in enumerate(self.extra_degrees) if d == 4]
        u = self._theta_guess.copy() if guess is None else np.asarray(guess)[U].copy()
        q = np.zeros(N)
        q[list(self.coordinates)] = z[:m]
        zero = np.zeros(N)

        # Newton on the coordinates not in z; the Jacobian is analytic: ∂r2/∂x = J,
        # ∂g/∂x = J̃_P (eq 12), c, −c ∂w/∂x, restricted to the unknown columns
        scale = 1.0 + np.max(np.abs(rdd))
        previous = np.inf
        for _ in range(30):
            q[U] = u
            d = arm.dynamics_views(arm.raw_dynamics(q, zero))
            terms = hybrid_terms(arm, q, zero, F, zero[:2])
            res = [d["tip"] - r2, terms.r2_ddot - rdd]
            jac = [d["J"][:, U], terms.J_tilde[:, U]]
            if len(self.extra):
                res.append(self._C @ q - np.array(ex_pos))
                jac.append(self._C[:, U])
            if len(self._C4):
                res.append(-self._C4 @ terms.w - np.array(ex4_acc))
                jac.append(-(self._C4 @ terms.dw_dx)[:, U])
            res = np.concatenate(res)
            size = np.max(np.abs(res))
            if size < 1e-12 * scale and size > 0.5 * previous:
                break               # at the round-off floor: Newton no longer gains
            previous = size
            step = np.linalg.solve(np.vstack(jac), -res)
            u = u + step
            if np.max(np.abs(step)) < 1e-15 * (1.0 + np.max(np.abs(u))) or (
                    size < 1e-15 * scale):
                break
        else:
            raise ZeroDynamicsError(f"t = {t:.6g} s: the position-level inverse of eq (26) "
                                    "did not converge")
        q[U] = u
        rows, terms = self._rows(q, zero, F, Fdot)
        Nmat = np.vstack([rows, self._S])
        sv = np.linalg.svd(Nmat, compute_uv=False)
        rhs = [rd, rddd - terms.J_F @ Fdot, np.array(ex_vel)]
        if len(self._C4):
            rhs.append(np.array(ex4_jerk) + self._C4 @ terms.M0_inv @ terms.J0.T @ Fdot)
        qd = np.linalg.solve(Nmat, np.concatenate(rhs + [z[m:]]))
        return np.concatenate([q, qd]), float(sv[-1])

    # --------------------------------------------------------------- dynamics
    def accelerations(self, t, X, F, Fdot, u):
        """(ẍ (N,), τ* (n,)) at state X under eq (17) with servo inputs u (n,)."""
        N = self._N
        q, qd = X[:N], X[N:]
        d = self.arm.dynamics_views(self.arm.raw_dynamics(np.ascontiguousarray(q),
                                                          np.ascontiguousarray(qd)))
        y = np.concatenate([X, d["tip"], d["J"] @ qd, F, Fdot])
        tau = self.controller.torque(t, y, Fdot, servo_inputs=tuple(u))
        if self.model == "plant":
            return self.plant_arm.forward_dynamics(q, qd, tau, F), tau
        return self.accelerations_for_torque(X, tau, F), tau

    def accelerations_for_torque(self, X, tau, F):
        """ẍ of the controller's own model (M0, J0, no h, its damping) under τ."""
        N = self._N
        q, qd = X[:N], X[N:]
        M0, _, _, J0, _, _ = self.arm.hybrid_terms(q)
        rhs = -self.arm.K @ q - J0.T @ F
        rhs[:self._n] += tau
        if self.controller.damping_matrix is not None:
            rhs -= self.controller.damping_matrix @ qd
        return np.linalg.solve(M0, rhs)

    def zdot(self, t, xi, z, u, F, Fdot, *, guess=None):
        """ż of eqs (28)–(30) at (t, ξ, z, u); returns (ż, X, τ*, sv_min)."""
        X, sv = self.reconstruct(t, xi, z, F, Fdot, guess=guess)
        qdd, tau = self.accelerations(t, X, F, Fdot, u)
        S = list(self.coordinates)
        return np.concatenate([X[self._N:][S], qdd[S]]), X, tau, sv

    def rhs_on_reference(self, t, z, *, guess=None):
        """ż along the precisely tracked task: ξ, u, F from :meth:`reference`."""
        ref = self.reference(t)
        return self.zdot(t, ref.xi, z, ref.u, ref.F, ref.Fdot, guess=guess)[0]

    # ---------------------------------------------------------- linearisation
    def linearize(self, t, z, *, guess=None, blocks=("Z1", "Z2", "Z3")
                  ) -> FrozenLinearization:
        """Eq (34) at time t about internal state z (:class:`FrozenLinearization`).

        Central differences with steps h = 1e-6 in φ (rad) and scaled by the
        natural ratio between successive derivatives (~200 /s) for the rates and the
        output jet; Newton converges to machine precision, so the relative error of
        the entries is about 1e-8. Blocks not in ``blocks`` are returned as NaN (and
        Z4 then too).
        """
        ref = self.reference(t)
        z = np.asarray(z, float)
        f0, X, tau, sv = self.zdot(t, ref.xi, z, ref.u, ref.F, ref.Fdot, guess=guess)
        g = X[:self._N]
        nz = self.nz
        jac = central_difference
        Z2 = (jac(lambda zz: self.zdot(t, ref.xi, zz, ref.u, ref.F, ref.Fdot, guess=g)[0],
                  z, self._z_steps) if "Z2" in blocks
              else np.full((nz, nz), np.nan))
        Z1 = (jac(lambda xx: self.zdot(t, xx, z, ref.u, ref.F, ref.Fdot, guess=g)[0],
                  ref.xi, self._xi_steps) if "Z1" in blocks
              else np.full((nz, ref.xi.size), np.nan))
        Z3 = (jac(lambda uu: self.zdot(t, ref.xi, z, uu, ref.F, ref.Fdot, guess=g)[0],
                  ref.u, np.full(ref.u.size, 1e-2)) if "Z3" in blocks
              else np.full((nz, ref.u.size), np.nan))
        Z4 = f0 - Z1 @ ref.xi - Z2 @ z - Z3 @ ref.u
        return FrozenLinearization(Z1, Z2, Z3, Z4, X, tau, sv)

    def force_sensitivity(self, t, z, *, guess=None):
        """ZF = ∂ż/∂(F, Ḟ), shape (nz, 4), at time t about z (the force held exogenous
        in eq 34; used to account for the force error of a real run)."""
        ref = self.reference(t)
        base = np.concatenate([ref.F, ref.Fdot])
        return central_difference(
            lambda b: self.zdot(t, ref.xi, z, ref.u, b[:2], b[2:], guess=guess)[0], base,
            np.array([1e-4, 1e-4, 1e-2, 1e-2]))

    def along_task(self, times, *, z_reference: str = "integrated", progress=None,
                   blocks=("Z1", "Z2", "Z3")) -> LinearizedZeroDynamics:
        """Eq (34) on the time grid ``times``.

        Parameters
        ----------
        times : array_like, shape (N,), s, increasing
        z_reference : {'integrated', 'zero'}
            The internal state about which to linearise. ``'integrated'`` follows the
            zero dynamics from z(0) = 0 under exact tracking: a first pass linearises
            about z = 0, the affine system ż = Z2 z + ż|_{z=0} is integrated on the
            grid (cubic interpolation, DOP853) to give z*(t), and the second pass
            linearises about z*(t) — the error against the nonlinear zero dynamics
            is second order in |z*| (a test compares them). ``'zero'`` freezes z = 0.
        progress : callable, optional
            ``progress(done, total, message=None)`` in grid points, over both passes
            (:mod:`zerodyn.progress`).
        blocks : tuple of str
            Which of Z1, Z2, Z3 to compute (Z2 is always needed for 'integrated').
        """
        times = np.asarray(times, float)
        if times.ndim != 1 or times.size < 2 or np.any(np.diff(times) <= 0):
            raise ValueError("times must be an increasing 1-D grid of at least 2 points")
        if z_reference not in ("integrated", "zero"):
            raise ValueError(f"z_reference = {z_reference!r} is not one of integrated, zero")
        passes = 2 if z_reference == "integrated" else 1
        total = passes * times.size
        done = [0]

        def sweep(zs, which):
            out = {k: [] for k in ("Z1", "Z2", "Z3", "Z4", "X", "tau", "sv", "f0")}
            guess = None
            for i, t in enumerate(times):
                Z1, Z2, Z3, Z4, X, tau, sv = self.linearize(t, zs[i], guess=guess,
                                                            blocks=which)
                guess = X
                S = list(self.coordinates)
                f0 = np.concatenate([X[self._N:][S], self.accelerations(
                    t, X, self.reference(t).F, self.reference(t).Fdot,
                    self.reference(t).u)[0][S]]) if passes == 2 and which == ("Z2",) else None
                for k, v in zip(out, (Z1, Z2, Z3, Z4, X, tau, sv, f0)):
                    out[k].append(v)
                done[0] += 1
                notify(progress, done[0], total)
            return out

        zeros = np.zeros((times.size, self.nz))
        zs, used = zeros, "zero"
        if passes == 1:
            out = sweep(zeros, tuple(blocks))
        else:
            first = sweep(zeros, ("Z2",))
            why = None
            try:
                zs = _integrate_affine(times, np.array(first["Z2"]), np.array(first["f0"]))
                # a run-away z*(t) (an unstable case) is no tracked motion of z to
                # linearise about: then the linearisation stays at z = 0
                used = ("integrated" if np.max(np.abs(zs[:, :self.nz // 2])) <= _Z_LIMIT
                        else "zero")
                why = f"an internal coordinate of z* exceeds {_Z_LIMIT} in magnitude"
            except ZeroDynamicsError as exc:
                why = str(exc)
            if used == "zero":
                import warnings

                warnings.warn(f"the zero dynamics runs away from the task ({why}); "
                              "linearised about z = 0 instead of z*(t)", ZerodynWarning,
                              stacklevel=2)
            if used == "integrated":
                out = sweep(zs, tuple(blocks))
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


#: Largest |φ| (rad) of an integrated z*(t) accepted as a tracked motion.
_Z_LIMIT = 0.5


def _integrate_affine(times, A, b):
    """z(t) of ż = A(t) z + b(t), z(t0) = 0, with A, b cubic-interpolated on the grid."""
    from scipy.integrate import solve_ivp
    from scipy.interpolate import CubicSpline

    As = CubicSpline(times, A, axis=0)
    bs = CubicSpline(times, b, axis=0)
    with np.errstate(over="ignore", invalid="ignore"):   # a run-away case is reported
        sol = solve_ivp(lambda t, z: As(t) @ z + bs(t), (times[0], times[-1]),
                        np.zeros(b.shape[1]), method="DOP853", rtol=1e-9, atol=1e-13, t_eval=times)
    if not sol.success:
        raise ZeroDynamicsError(f"integrating the zero dynamics failed: {sol.message}")
    return sol.y.T
