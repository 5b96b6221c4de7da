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

Only straight-line constraints are supported here (the reference tip path is then
r2d(t) = r_on + E⁻¹[y_Pd(t), 0]).

References
----------
Paper eqs (25)–(34), Fig. 6.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from zerodyn.control.flexible import FlexibleHybridController, hybrid_terms
from zerodyn.errors import ComputationError, InputError, ZerodynWarning
from zerodyn.model import ArmModel

__all__ = ["ZeroDynamicsModel", "ReferenceJet", "LinearizedZeroDynamics",
           "ZeroDynamicsError", "MODELS"]

#: Which equation of motion drives the internal coordinates.
MODELS = ("plant", "controller")


class ZeroDynamicsError(ComputationError):
    """The normal-form inversion failed (message names time and cause)."""


@dataclass(frozen=True)
class ReferenceJet:
    """Desired output jet and force at one time.

    Attributes
    ----------
    t : float, s
    xi : ndarray, shape (8,)
        (r2, ṙ2, r̈2, r⃛2), m, m/s, m/s², m/s³.
    r4 : ndarray, shape (2,)
        r2⁽⁴⁾, m/s⁴.
    F, Fdot, Fddot : ndarray, shape (2,)
        Contact force of the end effector on the environment and its derivatives.
    u : ndarray, shape (2,)
        Servo inputs (u_P, u_F) = (y_Pd⁽⁴⁾, f̈_Fd) of exact tracking.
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
    Z1 : ndarray, shape (N, 4, 8)
    Z2 : ndarray, shape (N, 4, 4)
    Z3 : ndarray, shape (N, 4, 2)
    Z4 : ndarray, shape (N, 4)
    z : ndarray, shape (N, 4)
        Reference zero-dynamics state z*(t) about which the linearisation is made.
    states : ndarray, shape (N, 12)
        Reconstructed arm state [x, ẋ] on the reference.
    torques : ndarray, shape (N, 2), N m
        τ* on the reference.
    transform_min_singular_value : ndarray, shape (N,)
        Smallest singular value of N = [J; J̃_P; S] (eq 26 invertible iff > 0).
    z_reference : str
        ``'integrated'`` or ``'zero'``: about which z the linearisation was made
        (``'zero'`` also when the zero dynamics runs away, |φ*| > 0.5 rad, or cannot be
        integrated — an unstable case with no tracked motion of z).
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
        for i, n in enumerate(("phi1", "phi2", "phi1_dot", "phi2_dot")):
            data[n] = self.z[:, i]
        data["tau1"], data["tau2"] = self.torques.T
        data["transform_min_sv"] = self.transform_min_singular_value
        return pd.DataFrame(data)


class ZeroDynamicsModel:
    """The map (t, ξ, z, u) ↦ ż for the paper's controller on a given arm.

    Parameters
    ----------
    controller : FlexibleHybridController
        Supplies the arm, the trajectories, the constraint (a straight line) and τ*.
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
        self._theta_guess = self.arm.x0[:2].copy()

    # ------------------------------------------------------------- reference
    def reference(self, t: float) -> ReferenceJet:
        """The desired output jet, force and servo inputs at t (exact tracking)."""
        yd = self.controller.position.derivatives(t, 4)
        fd = self.controller.force.derivatives(t, 2)
        Ei, E = self._Einv, self._E
        r = [self._r_on + Ei @ np.array([yd[0], 0.0])]
        r += [Ei @ np.array([yd[k], 0.0]) for k in range(1, 5)]
        F = [E.T @ np.array([0.0, fd[k]]) for k in range(3)]
        return ReferenceJet(t, np.concatenate(r[:4]), r[4], F[0], F[1], F[2],
                            np.array([yd[4], fd[2]]))

    # -------------------------------------------------------- normal form inverse
    def reconstruct(self, t, xi, z, F, Fdot, *, guess=None):
        """State [x, ẋ] (12,) of eq (26)'s inverse for output jet ξ and internal z.

        Returns
        -------
        X : ndarray, shape (12,)
        sv_min : float
            Smallest singular value of N = [J; J̃_P; S].
        """
        arm = self.arm
        r2, rd, rdd, rddd = xi[0:2], xi[2:4], xi[4:6], xi[6:8]
        u = np.zeros(4)
        u[:2] = self._theta_guess if guess is None else guess[:2]
        if guess is not None:
            u[2:] = guess[2:4]
        q = np.zeros(6)
        q[4:6] = z[:2]
        zero = np.zeros(6)

        # Newton on (θ1, θ2, δ1, δ2); the Jacobian is analytic: ∂r2/∂x = J and
        # ∂g/∂x = J̃_P (eq 12), both restricted to the unknown columns
        scale = 1.0 + np.max(np.abs(rdd))
        for _ in range(30):
            q[:4] = u
            out = arm.raw_dynamics(q, zero)
            terms = hybrid_terms(arm, q, zero, F, zero[:2])
            res = np.concatenate([out[54:56] - r2, terms.r2_ddot - rdd])
            jac = np.vstack([out[42:54].reshape(2, 6)[:, :4], terms.J_tilde[:, :4]])
            step = np.linalg.solve(jac, -res)
            u = u + step
            if np.max(np.abs(step)) < 1e-15 * (1.0 + np.max(np.abs(u))) or (
                    np.max(np.abs(res)) < 1e-15 * scale):
                break
        else:
            raise ZeroDynamicsError(f"t = {t:.6g} s: the position-level inverse of eq (26) "
                                    "did not converge")
        q[:4] = u
        terms = hybrid_terms(arm, q, zero, F, Fdot)
        J = arm.raw_dynamics(q, zero)[42:54].reshape(2, 6).copy()
        S = np.zeros((2, 6))
        S[0, 4] = S[1, 5] = 1.0
        N = np.vstack([J, terms.J_tilde, S])
        sv = np.linalg.svd(N, compute_uv=False)
        qd = np.linalg.solve(N, np.concatenate([rd, rddd - terms.J_F @ Fdot, z[2:]]))
        return np.concatenate([q, qd]), float(sv[-1])

    # --------------------------------------------------------------- dynamics
    def accelerations(self, t, X, F, Fdot, u):
        """(ẍ (6,), τ* (2,)) at state X under eq (17) with servo inputs u."""
        q, qd = X[:6], X[6:]
        y = np.concatenate([X, self.arm.raw_dynamics(np.ascontiguousarray(q),
                                                     np.ascontiguousarray(qd))[54:56],
                            np.zeros(2), F, Fdot])
        out = self.arm.raw_dynamics(np.ascontiguousarray(q), np.ascontiguousarray(qd))
        y[14:16] = out[42:54].reshape(2, 6) @ qd
        tau = self.controller.torque(t, y, Fdot, servo_inputs=(u[0], u[1]))
        if self.model == "plant":
            return self.plant_arm.forward_dynamics(q, qd, tau, F), tau
        return self.accelerations_for_torque(X, tau, F), tau

    def accelerations_for_torque(self, X, tau, F):
        """ẍ of the controller's own model (M0, J0, no h, its damping) under τ."""
        q, qd = X[:6], X[6:]
        M0, _, _, J0, _, _ = self.arm.hybrid_terms(q)
        rhs = -self.arm.K @ q - J0.T @ F
        rhs[:2] += tau
        if self.controller.damping_matrix is not None:
            rhs -= self.controller.damping_matrix @ qd
        return np.linalg.solve(M0, rhs)

    def zdot(self, t, xi, z, u, F, Fdot, *, guess=None):
        """ż of eqs (28)–(30) at (t, ξ, z, u); returns (ż, X, τ*, sv_min)."""
        X, sv = self.reconstruct(t, xi, z, F, Fdot, guess=guess)
        qdd, tau = self.accelerations(t, X, F, Fdot, u)
        return np.concatenate([X[10:12], qdd[4:6]]), X, tau, sv

    def rhs_on_reference(self, t, z, *, guess=None):
        """ż along the precisely tracked task: ξ, u, F from :meth:`reference`."""
        ref = self.reference(t)
        return self.zdot(t, ref.xi, z, ref.u, ref.F, ref.Fdot, guess=guess)[0]

    # ---------------------------------------------------------- linearisation
    def linearize(self, t, z, *, guess=None, blocks=("Z1", "Z2", "Z3")):
        """(Z1, Z2, Z3, Z4, X, τ*, sv_min) of eq (34) at time t about internal state z.

        Central differences with steps h = 1e-6 in φ (rad) and scaled by the
        natural ratio between successive derivatives (~200 /s) for the rates and the
        output jet; Newton converges to machine precision, so the relative error of
        the entries is about 1e-8. Blocks not in ``blocks`` are returned as NaN (and
        Z4 then too).
        """
        ref = self.reference(t)
        z = np.asarray(z, float)
        f0, X, tau, sv = self.zdot(t, ref.xi, z, ref.u, ref.F, ref.Fdot, guess=guess)
        g = X[:6]

        def jac(fun, base, steps):
            out = np.empty((4, base.size))
            for j in range(base.size):
                bp, bm = base.copy(), base.copy()
                bp[j] += steps[j]
                bm[j] -= steps[j]
                out[:, j] = (fun(bp) - fun(bm)) / (2 * steps[j])
            return out

        nan = np.full
        Z2 = (jac(lambda zz: self.zdot(t, ref.xi, zz, ref.u, ref.F, ref.Fdot, guess=g)[0],
                  z, np.array([1e-6, 1e-6, 2e-4, 2e-4])) if "Z2" in blocks
              else nan((4, 4), np.nan))
        Z1 = (jac(lambda xx: self.zdot(t, xx, z, ref.u, ref.F, ref.Fdot, guess=g)[0],
                  ref.xi, np.repeat([1e-6, 2e-4, 4e-2, 8.0], 2)) if "Z1" in blocks
              else nan((4, 8), np.nan))
        Z3 = (jac(lambda uu: self.zdot(t, ref.xi, z, uu, ref.F, ref.Fdot, guess=g)[0],
                  ref.u, np.array([1e-2, 1e-2])) if "Z3" in blocks
              else nan((4, 2), np.nan))
        Z4 = f0 - Z1 @ ref.xi - Z2 @ z - Z3 @ ref.u
        return Z1, Z2, Z3, Z4, X, tau, sv

    def force_sensitivity(self, t, z, *, guess=None):
        """ZF = ∂ż/∂(F, Ḟ), shape (4, 4), at time t about z (the force held exogenous
        in eq 34; used to account for the force error of a real run)."""
        ref = self.reference(t)
        base = np.concatenate([ref.F, ref.Fdot])
        out = np.empty((4, 4))
        for j, h in enumerate((1e-4, 1e-4, 1e-2, 1e-2)):
            bp, bm = base.copy(), base.copy()
            bp[j] += h
            bm[j] -= h
            fp = self.zdot(t, ref.xi, z, ref.u, bp[:2], bp[2:], guess=guess)[0]
            fm = self.zdot(t, ref.xi, z, ref.u, bm[:2], bm[2:], guess=guess)[0]
            out[:, j] = (fp - fm) / (2 * h)
        return out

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
            ``progress(fraction)``.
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
                f0 = np.concatenate([X[10:12], self.accelerations(
                    t, X, self.reference(t).F, self.reference(t).Fdot,
                    self.reference(t).u)[0][4:6]]) if passes == 2 and which == ("Z2",) else None
                for k, v in zip(out, (Z1, Z2, Z3, Z4, X, tau, sv, f0)):
                    out[k].append(v)
                done[0] += 1
                if progress is not None:
                    progress(done[0] / total)
            return out

        zeros = np.zeros((times.size, 4))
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
                used = "integrated" if np.max(np.abs(zs[:, :2])) <= _Z_LIMIT else "zero"
                why = f"|φ*| exceeds {_Z_LIMIT} rad"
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
        if progress is not None:
            progress(1.0)
        return LinearizedZeroDynamics(times, np.array(out["Z1"]), np.array(out["Z2"]),
                                      np.array(out["Z3"]), np.array(out["Z4"]), zs,
                                      np.array(out["X"]), np.array(out["tau"]),
                                      np.array(out["sv"]), used)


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
                        np.zeros(4), method="DOP853", rtol=1e-9, atol=1e-13, t_eval=times)
    if not sol.success:
        raise ZeroDynamicsError(f"integrating the zero dynamics failed: {sol.message}")
    return sol.y.T
