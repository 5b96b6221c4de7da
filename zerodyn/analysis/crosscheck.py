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

from zerodyn.control.terms import hybrid_terms_batch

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
    if force_correction and zdm is None:
        raise ValueError("force_correction needs the ZeroDynamicsModel (zdm=...)")
    y, time = result.measurements, result.time
    n = len(time)
    L = controller.layout
    batch = hybrid_terms_batch(controller.arm, y[:, L.x], y[:, L.xd], y[:, L.force],
                               y[:, L.force_rate])
    xi, u = [], []
    for k in range(n):
        terms = batch.row(k)
        sig = controller.servo_signals(time[k], y[k], y[k, L.force_rate], terms)
        extra = controller.extra_signals(time[k], y[k], terms)
        xi.append(np.concatenate([sig["r"], sig["rd"], sig["rdd"], sig["rddd"]]
                                 + [e["e"] for e in extra]))
        u.append([sig["u_P"], sig["u_F"]] + [e["u"] for e in extra])
    xi, u = np.array(xi), np.array(u)
    names = controller.arm.state_names
    coords = [names.index(v) for v in lin.z_names[:len(lin.z_names) // 2]]
    N = controller.arm.nq
    z_sim = result.states[:, coords + [N + i for i in coords]]
    nz = z_sim.shape[1]
    # inputs are piecewise constant over a sample (they are what the sampled
    # controller saw); integrate exactly over each sample with the matrix exponential,
    # all samples' exponentials in one batched call; the blocks are interpolated
    # linearly in time at each sample's midpoint (LinearizedZeroDynamics.at)
    from zerodyn.analysis.numerics import expm_batch

    dt = np.diff(time)
    tm = 0.5 * (time[:-1] + time[1:])
    Z1, Z2, Z3, Z4 = lin.at(tm)
    b = np.einsum("kij,kj->ki", Z1, xi[:-1]) + np.einsum("kij,kj->ki", Z3, u[:-1]) + Z4
    if force_correction:
        ZF = zdm.force_sensitivity(lin.times, lin.z, guess=lin.states[:, :N])
        F, Fdot = zdm.reference_forces(time[:-1])
        dF = np.concatenate([y[:-1, L.force] - F, y[:-1, L.force_rate] - Fdot], axis=1)
        b = b + np.einsum("kij,kj->ki", lin.interpolate(ZF, tm), dF)
    M = np.zeros((n - 1, nz + 1, nz + 1))
    M[:, :nz, :nz] = Z2 * dt[:, None, None]
    M[:, :nz, nz] = b * dt[:, None]
    steps = expm_batch(M)
    z = z_sim[0].copy()
    pred = [z.copy()]
    for k in range(n - 1):
        z = steps[k, :nz, :nz] @ z + steps[k, :nz, nz]
        pred.append(z)
    pred = np.array(pred)
    scale = np.max(np.abs(z_sim[:, :2]), axis=0)
    err = np.max(np.abs(pred[:, :2] - z_sim[:, :2]), axis=0) / np.where(scale > 0, scale, 1)
    return InternalMotionCheck(result.time, z_sim, pred, err, tuple(lin.z_names))
