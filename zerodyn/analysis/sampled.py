"""Poles of the linearised closed loop, continuous and sampled with a zero-order hold.

At a frozen time t the arm's state on the precisely tracked task, X*(t), is known
from the normal-form inverse (:mod:`zerodyn.analysis.zero_dynamics`). About it the
closed loop is linearised by central differences, with the contact force held at
its desired value (exogenous, as in eq 25):

* plant  Ẋ ≈ A_p δX + B_p δτ  (eq 7 of the chosen arm, full M, h and damping),
* control law  δτ ≈ K_c δX  (τ* of eq 17 with the servo of eq 24 closed).

The continuous closed loop A_p + B_p K_c has twelve poles. At rest (t = 0, no load)
they are exactly the four zero-dynamics poles of Z2, the four poles of the position
servo along the surface (the roots of s⁴ + K_Pt s³ + K_Pa s² + K_Pv s + K_Pp) and
four at the origin for the normal direction, which with the force exogenous has no
feedback (a test checks this). Under load they are not: the real arm's tip chain
differs from the controller's model chain (approximations 5–6) by terms of the order
of the deflection, so the outputs are no longer held exactly and the closed-loop
zero-dynamics modes move away from Z2's (with the defaults at t = 2 s: real parts
±0.02 1/s against −0.0013 for Z2; the normal chain splits into a real pair near
±1 1/s). The closed-loop poles describe the actual linearised loop; Z2 describes the
zero dynamics of eq (34) under exact tracking. Both are reported. With the controller sampled every T and τ held, the
one-sample map is Φ = A_d + B_d K_c where (A_d, B_d) is the zero-order-hold
discretisation of (A_p, B_p) (``control.c2d``); its eigenvalues λ map to
s = ln(λ)/T. The zero-dynamics modes are identified as the closed-loop poles
nearest to the frozen-time poles of Z2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from zerodyn.analysis.jacobian import central_difference
from zerodyn.progress import notify

__all__ = ["ClosedLoopLinearization", "linearize_closed_loop", "SampledPoles", "zoh",
           "sampled_zero_dynamics_poles", "servo_poles"]


def servo_poles(params) -> dict:
    """Poles of eq (24) on the linearised chains y_P⁽⁴⁾ = u_P and f̈_F = u_F (eq 23).

    Parameters
    ----------
    params : Params
        Supplies the servo gains K_Pt, K_Pa, K_Pv, K_Pp, K_Fv, K_Fp.

    Returns
    -------
    dict
        ``position`` (4,) roots of s⁴ + K_Pt s³ + K_Pa s² + K_Pv s + K_Pp and
        ``force`` (2,) roots of s² + K_Fv s + K_Fp, complex, rad/s.
    """
    return {"position": np.roots([1.0, params.K_Pt, params.K_Pa, params.K_Pv, params.K_Pp]),
            "force": np.roots([1.0, params.K_Fv, params.K_Fp])}


def zoh(A, B, period: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation of ẋ = A x + B u over one sample.

    ``expm(T [[A, B], [0, 0]]) = [[Ad, Bd], [0, I]]`` (the construction of
    ``scipy.signal.cont2discrete(..., method='zoh')``, which python-control's ``c2d``
    calls).

    Parameters
    ----------
    A : ndarray, shape (nx, nx)
        State matrix.
    B : ndarray, shape (nx, nu)
        Input matrix.
    period : float, s
        Sampling period T.

    Returns
    -------
    Ad : ndarray, shape (nx, nx)
    Bd : ndarray, shape (nx, nu)
    """
    from zerodyn.analysis.numerics import expm_batch

    A, B = np.asarray(A, float), np.asarray(B, float)
    nx, nu = B.shape
    em = np.zeros((nx + nu, nx + nu))
    em[:nx, :nx], em[:nx, nx:] = A, B
    ms = expm_batch(period * em)
    return ms[:nx, :nx], ms[:nx, nx:]


@dataclass(frozen=True)
class ClosedLoopLinearization:
    """Linearised plant and control law at one frozen time.

    Attributes
    ----------
    t : float, s
    A, B : ndarray, shape (6n, 6n), (6n, n)
        Plant Jacobians.
    K : ndarray, shape (n, 6n)
        Control-law Jacobian ∂τ*/∂X.
    """

    t: float
    A: np.ndarray
    B: np.ndarray
    K: np.ndarray

    @property
    def continuous_poles(self) -> np.ndarray:
        """Eigenvalues of A + B K, shape (6n,)."""
        return np.linalg.eigvals(self.A + self.B @ self.K)

    def sampled_poles(self, period: float) -> np.ndarray:
        """s = ln(λ)/T for the eigenvalues λ of the ZOH one-sample map, shape (6n,).

        Parameters
        ----------
        period : float, s
            Sampling period T (τ = K X held over each sample).

        Returns
        -------
        ndarray, shape (6n,), complex, 1/s
            ln(λ)/T of each eigenvalue λ of Ad + Bd K (−inf real part for λ = 0).
        """
        Ad, Bd = zoh(self.A, self.B, period)
        lam = np.linalg.eigvals(Ad + Bd @ self.K)
        with np.errstate(divide="ignore"):
            return np.log(lam.astype(complex)) / period


def linearize_closed_loop(zdm, t: float, X) -> ClosedLoopLinearization:
    """Linearise plant and control law of :class:`ZeroDynamicsModel` ``zdm`` at (t, X).

    Steps: 1e-7 for coordinates (rad, m), 1e-5 for rates; B = [0; M⁻¹D] exactly (ẍ
    is affine in τ).

    Parameters
    ----------
    zdm : ZeroDynamicsModel
        Supplies the controller, the reference at t and which model drives the arm
        (``zdm.model``).
    t : float, s
        The frozen time.
    X : array_like, shape (6n,)
        Arm state [x, ẋ] about which to linearise (a reconstructed reference state).

    Returns
    -------
    ClosedLoopLinearization
        A = ∂Ẋ/∂X at τ*(X), B = [0; M⁻¹D] and K = ∂τ*/∂X.
    """
    ref = zdm.reference(t)
    arm, plant_arm, ctl = zdm.arm, zdm.plant_arm, zdm.controller
    F, Fdot = ref.F, ref.Fdot

    N, n = arm.nq, arm.n_links

    def f(Xv, tau):
        if zdm.model == "plant":
            qdd = plant_arm.forward_dynamics(Xv[:N], Xv[N:], tau, F)
        else:
            qdd = zdm.accelerations_for_torque(Xv, tau, F)
        return np.concatenate([Xv[N:], qdd])

    def law(Xv):
        q, qd = np.ascontiguousarray(Xv[:N]), np.ascontiguousarray(Xv[N:])
        d = arm.dynamics_views(arm.raw_dynamics(q, qd))
        y = np.concatenate([Xv, d["tip"], d["J"] @ qd, F, Fdot])
        return ctl.torque(t, y, Fdot)

    X = np.asarray(X, float)
    tau0 = law(X)
    steps = np.r_[np.full(N, 1e-7), np.full(N, 1e-5)]
    A = central_difference(lambda Xv: f(Xv, tau0), X, steps)
    K = central_difference(law, X, steps)
    # ẍ is affine in τ: B = [0; M⁻¹D] (the chosen model's mass matrix) exactly
    q = np.ascontiguousarray(X[:N])
    M = (plant_arm.dynamics(q, np.ascontiguousarray(X[N:])).M if zdm.model == "plant"
         else arm.hybrid_terms(q).M0)
    D = plant_arm.D if zdm.model == "plant" else arm.D
    B = np.vstack([np.zeros((N, n)), np.linalg.solve(M, D)])
    return ClosedLoopLinearization(t, A, B, K)


def _match(targets, candidates):
    """For each target pick the nearest unused candidate; returns (k,) complex."""
    cand = list(np.asarray(candidates, complex))
    out = []
    for p in targets:
        i = int(np.argmin([abs(c - p) for c in cand]))
        out.append(cand.pop(i))
    return np.array(out)


@dataclass(frozen=True)
class SampledPoles:
    """Zero-dynamics poles of the closed loop at frozen times.

    Attributes
    ----------
    times : ndarray, shape (N,), s
    continuous : ndarray, shape (N, 4), complex
        Matched poles of the continuous closed loop A + BK.
    sampled : dict of float -> ndarray, shape (N, 4), complex
        s = ln(λ)/T of the matched poles of the ZOH loop, per sampling period T.
    all_continuous : ndarray, shape (N, 12), complex
    all_sampled : dict of float -> ndarray, shape (N, 12), complex
    """

    times: np.ndarray
    continuous: np.ndarray
    sampled: dict
    all_continuous: np.ndarray
    all_sampled: dict

    def max_real_part(self, period: float) -> float:
        """Largest real part of the matched sampled-data poles for ``period``, 1/s.

        Parameters
        ----------
        period : float, s
            One of the sampling periods of :attr:`sampled`.

        Returns
        -------
        float, 1/s
            The maximum over the frozen times and matched poles.
        """
        return float(self.sampled[period].real.max())

    def to_pandas(self):
        """One row per frozen time, matched pole and case.

        Returns
        -------
        pandas.DataFrame
            Columns ``t``, ``index`` (pole 0 … 3), ``case`` (``'continuous'`` or
            ``'sampled'``), ``period`` (s, 0 for continuous), ``real`` and ``imag``
            (1/s).
        """
        import pandas as pd

        rows = []
        for i, t in enumerate(self.times):
            for k in range(4):
                rows.append(dict(t=t, index=k, case="continuous", period=0.0,
                                 real=self.continuous[i, k].real,
                                 imag=self.continuous[i, k].imag))
                for T, P in self.sampled.items():
                    rows.append(dict(t=t, index=k, case="sampled", period=T,
                                     real=P[i, k].real, imag=P[i, k].imag))
        return pd.DataFrame(rows)


def sampled_zero_dynamics_poles(zdm, lin, frozen, periods, *, indices=None,
                                progress=None) -> SampledPoles:
    """Closed-loop zero-dynamics poles, continuous and sampled, at frozen times.

    Parameters
    ----------
    zdm : ZeroDynamicsModel
        The analysed controller and arm (see :func:`linearize_closed_loop`).
    lin : LinearizedZeroDynamics
        Supplies the reference states X*(t).
    frozen : FrozenPoles
        The Z2 poles used to identify the zero-dynamics modes.
    periods : sequence of float, s
        Sampling periods T.
    indices : sequence of int, optional
        Grid indices to evaluate (default all).
    progress : callable, optional
        ``progress(done, total, message=None)`` in frozen times
        (:mod:`zerodyn.progress`).

    Returns
    -------
    SampledPoles
        At ``lin.times[indices]``: the closed-loop poles nearest the Z2 poles,
        continuous and per period, and all closed-loop poles.
    """
    from zerodyn.analysis.numerics import expm_batch

    idx = np.arange(len(lin.times)) if indices is None else np.asarray(indices)
    periods = [float(T) for T in periods]
    loops = []
    for n, i in enumerate(idx):
        loops.append(linearize_closed_loop(zdm, lin.times[i], lin.states[i]))
        notify(progress, n + 1, len(idx))
    A = np.array([cl.A for cl in loops])
    B = np.array([cl.B for cl in loops])
    K = np.array([cl.K for cl in loops])
    pc = np.linalg.eigvals(A + B @ K).astype(complex)
    nx, nu = B.shape[1:]
    # the zero-order-hold maps of every frozen time and period in one batched call
    em = np.zeros((len(periods), len(idx), nx + nu, nx + nu))
    for k, T in enumerate(periods):
        em[k, :, :nx, :nx], em[k, :, :nx, nx:] = A * T, B * T
    E = expm_batch(em)
    lam = np.linalg.eigvals(E[..., :nx, :nx] + E[..., :nx, nx:] @ K[None]).astype(complex)
    with np.errstate(divide="ignore"):
        ps = {T: np.log(lam[k]) / T for k, T in enumerate(periods)}
    cont = np.array([_match(frozen.poles[i], pc[n]) for n, i in enumerate(idx)])
    samp = {T: np.array([_match(frozen.poles[i], P[n]) for n, i in enumerate(idx)])
            for T, P in ps.items()}
    return SampledPoles(lin.times[idx], cont, samp, pc, ps)
