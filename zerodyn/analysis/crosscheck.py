"""Cross-check of the linearised zero dynamics against the nonlinear closed loop.

The simulation of the task records, at every sample, the arm's state and the
measurement. From them the output jet ξ = (r2, ṙ2, r̈2, r⃛2) (r̈2 and r⃛2 as the
controller's model computes them, eqs 11–12) and the servo inputs u = (u_P, u_F) of
eq (24) are recomputed. Driving eq (34),

    ż = Z1(t) ξ(t) + Z2(t) z + Z3(t) u(t) + Z4(t),

with them from the simulated z(0) gives a prediction of φ1, φ2 that is compared with
the simulated φ1, φ2. Eq (34) holds the contact force at its desired value; the
simulated force differs from it by the force error, so the prediction adds
ZF (F − F_d, Ḟ − Ḟ_d) with ZF = ∂ż/∂(F, Ḟ) (set ``force_correction=False`` to
drive eq 34 alone).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from zerodyn.control.flexible import hybrid_terms

__all__ = ["InternalMotionCheck", "predict_internal_motion"]


@dataclass(frozen=True)
class InternalMotionCheck:
    """Simulated versus predicted internal coordinates.

    Attributes
    ----------
    time : ndarray, shape (N,), s
    simulated, predicted : ndarray, shape (N, nz)
        z (the paper's arm: [φ1 φ2 φ̇1 φ̇2]) from the simulation and from eq (34).
    relative_error : ndarray, shape (2,)
        max |z_pred − z_sim| / max |z_sim| for the first two internal coordinates
        (φ1, φ2 for the paper's arm).
    names : tuple of str
        The internal coordinates and their rates.
    """

    time: np.ndarray
    simulated: np.ndarray
    predicted: np.ndarray
    relative_error: np.ndarray
    names: tuple = ("phi1", "phi2", "phi1_dot", "phi2_dot")

    def to_pandas(self):
        """One row per sample of the run.

        Returns
        -------
        pandas.DataFrame
            ``t`` (s) and, per internal coordinate ``<name>`` of :attr:`names`,
            ``<name>_sim`` and ``<name>_pred`` (rad for φ, rad/s for φ̇).
        """
        import pandas as pd

        data = {"t": self.time}
        for i, n in enumerate(self.names):
            data[n + "_sim"] = self.simulated[:, i]
            data[n + "_pred"] = self.predicted[:, i]
        return pd.DataFrame(data)


def predict_internal_motion(lin, result, controller, *, zdm=None,
                            force_correction: bool = True) -> InternalMotionCheck:
    """Drive the linearised zero dynamics with the simulated output jet and servo inputs.

    Parameters
    ----------
    lin : LinearizedZeroDynamics
        With Z1, Z2, Z3, Z4 on a grid covering the run.
    result : zerodyn.task.TaskResult
        A run of the flexible controller (with its measurements).
    controller : FlexibleHybridController
        The controller of that run (to recompute ξ and u from the measurements).
    zdm : ZeroDynamicsModel, optional
        Needed for ``force_correction``.
    force_correction : bool
        Add the first-order effect of the force error (see module docstring).

    Returns
    -------
    InternalMotionCheck
        The simulated internal coordinates and the prediction, integrated sample by
        sample with the inputs held over each sample.

    Raises
    ------
    ValueError
        ``lin`` lacks Z1 or Z3, or ``force_correction`` without ``zdm``.
    """
    if np.isnan(lin.Z1).any() or np.isnan(lin.Z3).any():
        raise ValueError("the linearisation lacks Z1 or Z3: compute it with "
                         "blocks=('Z1', 'Z2', 'Z3')")
    y = result.measurements
    n = len(result.time)
    xi, u = [], []
    L = controller.layout
    for k in range(n):
        Fdot = y[k, L.force_rate]
        terms = hybrid_terms(controller.arm, y[k, L.x], y[k, L.xd], y[k, L.force], Fdot)
        sig = controller.servo_signals(result.time[k], y[k], Fdot, terms)
        extra = controller.extra_signals(result.time[k], y[k], terms)
        xi.append(np.concatenate([sig["r"], sig["rd"], sig["rdd"], sig["rddd"]]
                                 + [e["e"] for e in extra]))
        u.append([sig["u_P"], sig["u_F"]] + [e["u"] for e in extra])
    xi, u = np.array(xi), np.array(u)
    names = controller.arm.state_names
    coords = [names.index(v) for v in lin.z_names[:len(lin.z_names) // 2]]
    N = controller.arm.nq
    z_sim = result.states[:, coords + [N + i for i in coords]]
    nz = z_sim.shape[1]
    z = z_sim[0].copy()
    pred = [z.copy()]
    # inputs are piecewise constant over a sample (they are what the sampled
    # controller saw); integrate exactly over each sample with the matrix exponential,
    # all samples' exponentials in one batched call
    from zerodyn.analysis.ltv import expm_batch

    ZF = None
    if force_correction:
        if zdm is None:
            raise ValueError("force_correction needs the ZeroDynamicsModel (zdm=...)")
        ZF = np.array([zdm.force_sensitivity(t, zz, guess=X[:N])
                       for t, zz, X in zip(lin.times, lin.z, lin.states)])
    M = np.zeros((n - 1, nz + 1, nz + 1))
    for k in range(n - 1):
        t0, t1 = result.time[k], result.time[k + 1]
        tm = 0.5 * (t0 + t1)
        Z1, Z2, Z3, Z4 = lin.at(tm)
        b = Z1 @ xi[k] + Z3 @ u[k] + Z4
        if ZF is not None:
            i = int(np.clip(np.searchsorted(lin.times, tm) - 1, 0, len(lin.times) - 2))
            a = (tm - lin.times[i]) / (lin.times[i + 1] - lin.times[i])
            ref = zdm.reference(result.time[k])
            dF = np.concatenate([y[k, L.force] - ref.F, y[k, L.force_rate] - ref.Fdot])
            b = b + ((1 - a) * ZF[i] + a * ZF[i + 1]) @ dF
        M[k, :nz, :nz] = Z2 * (t1 - t0)
        M[k, :nz, nz] = b * (t1 - t0)
    steps = expm_batch(M)
    for k in range(n - 1):
        z = (steps[k] @ np.r_[z, 1.0])[:nz]
        pred.append(z.copy())
    pred = np.array(pred)
    scale = np.max(np.abs(z_sim[:, :2]), axis=0)
    err = np.max(np.abs(pred[:, :2] - z_sim[:, :2]), axis=0) / np.where(scale > 0, scale, 1)
    return InternalMotionCheck(result.time, z_sim, pred, err, tuple(lin.z_names))
