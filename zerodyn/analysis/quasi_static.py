"""The quasi-static tracking errors of the flexible controller, from its model errors.

:func:`quasi_static_error_prediction` evaluates along a run the errors that
approximations 5 and 6 of the paper (the controller's rigid-arm model of the tip
acceleration, eqs 10–17) leave in steady state; the derivation is in its Notes.

References
----------
Paper eqs (10)–(24), section 5, Figs 7–8.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["QuasiStaticPrediction", "quasi_static_error_prediction"]


@dataclass(frozen=True)
class QuasiStaticPrediction:
    """Tracking errors implied by the controller's model errors, along a run.

    Vectors are in the constraint frame: component 0 along the surface (row ∂s/∂r of
    E), component 1 along the normal (row ∂p/∂r). See
    :func:`quasi_static_error_prediction` for the formulas.

    Attributes
    ----------
    time : ndarray, shape (N,), s
    position_error : ndarray, shape (N,), m
        Predicted e_P = y_Pd − y_P.
    force_error : ndarray, shape (N,), N
        Predicted e_F = f_Fd − f_F.
    position_terms : dict of str -> ndarray, shape (N,), m
        The additive parts of ``position_error``: ``acceleration_bias``
        (−K_Pa b_P/K_Pp), ``fourth_derivative_bias`` (−c_P/K_Pp) and
        ``force_coupling`` (Λ_Pn c_n/(Λ_nn K_Pp)); also ``torque_term``, the part of
        ``acceleration_bias`` due to J M⁻¹ D τ alone (not an extra summand).
    acceleration_bias : ndarray, shape (N, 2), m/s²
        b = r̈2 (true) − r̈2 (model of eq 11).
    torque_bias : ndarray, shape (N, 2), m/s²
        J M⁻¹ D τ, the term of eq (10) that approximation 5 sets to zero.
    fourth_derivative_bias : ndarray, shape (N, 2), m/s⁴
        c = J̃_P (ẍ − ẍ_model): the error of the controller's eq (15).
    fourth_derivative_parts : dict of str -> ndarray, shape (N, 2), m/s⁴
        c split by its source: ``torque`` J̃_P (M⁻¹ − M0⁻¹) D τ, ``contact``
        −J̃_P (M⁻¹Jᵀ − M0⁻¹J0ᵀ) F, ``springs`` −J̃_P (M⁻¹ − M0⁻¹) K x, ``coriolis``
        −J̃_P M⁻¹ h, ``damping`` −J̃_P M⁻¹ C_d ẋ (zero without structural damping).
        They sum to ``fourth_derivative_bias``.
    force_gain : ndarray, shape (N, 2, 2), 1/kg
        Λ = E J_F Eᵀ, the controller's force-to-acceleration map in the frame.
    """

    time: np.ndarray
    position_error: np.ndarray
    force_error: np.ndarray
    position_terms: dict
    acceleration_bias: np.ndarray
    torque_bias: np.ndarray
    fourth_derivative_bias: np.ndarray
    fourth_derivative_parts: dict
    force_gain: np.ndarray

    def to_pandas(self):
        """One row per sample, SI units in the column names.

        Returns
        -------
        pandas.DataFrame
            ``t_s``, ``position_error_m``, ``force_error_n``, one
            ``position_<term>_m`` column per entry of ``position_terms``, and per
            constraint axis (``along``, ``normal``) ``b_<axis>_m_s2``,
            ``b_tau_<axis>_m_s2``, ``c_<axis>_m_s4`` and ``c_<part>_<axis>_m_s4``.
        """
        import pandas as pd

        data = {"t_s": self.time, "position_error_m": self.position_error,
                "force_error_n": self.force_error}
        for k, v in self.position_terms.items():
            data[f"position_{k}_m"] = v
        for i, ax in enumerate(("along", "normal")):
            data[f"b_{ax}_m_s2"] = self.acceleration_bias[:, i]
            data[f"b_tau_{ax}_m_s2"] = self.torque_bias[:, i]
            data[f"c_{ax}_m_s4"] = self.fourth_derivative_bias[:, i]
            for k, v in self.fourth_derivative_parts.items():
                data[f"c_{k}_{ax}_m_s4"] = v[:, i]
        return pd.DataFrame(data)


def quasi_static_error_prediction(result, arm, *, constraint=None) -> QuasiStaticPrediction:
    r"""Predict e_P(t) and e_F(t) of a flexible-controller run from its model errors.

    Parameters
    ----------
    result : TaskResult
        A run of the flexible controller (:func:`zerodyn.task.simulate_task`).
    arm : ArmModel
        The model of ``result.params``.
    constraint : Constraint, optional
        A straight-line constraint (default: the plane y = ``surface_y``).

    Returns
    -------
    QuasiStaticPrediction
        The predicted errors e_P (m) and e_F (N) per sample of ``result``, with the
        model errors b, c they are built from.

    Notes
    -----
    F and Ḟ are the plant's true values (:meth:`zerodyn.plant.ArmPlant.measure`
    with the torque of the sample); with the ``difference`` or ``filtered``
    estimators the controller used a lagging Ḟ, an error this prediction does not
    contain. The controller's model is taken without structural damping (the
    default ``damping_in='plant'``).

    **Derivation.** The controller (approximations 5, 6;
    :mod:`zerodyn.control.flexible`) models the tip acceleration by g(x, F) = −J0 M0⁻¹ (J0ᵀF + Kx) (eq 11) and chooses τ so that
    J̃_P ẍ_m + J_F F̈_d + v1 = r2d⁽⁴⁾ with ẍ_m = M0⁻¹(Dτ − J0ᵀF − Kx) (eqs 15–17).
    Two model errors remain on the real arm (eq 7):

    * b = r̈2 − g = J ẍ + J̇ ẋ − g, the error of eq (11); at zero deflection
      J0 M0⁻¹ D = 0, but on the deflected arm eq (10) keeps J M⁻¹ D τ (reported
      separately as ``torque_bias``), and J, M, h differ from J0, M0, 0;
    * c = J̃_P (ẍ − ẍ_m), the error of eq (15): since J̃_P, v1 are the exact
      derivatives of g, g̈ = J̃_P ẍ + J_F F̈ + v1 holds on the real trajectory, so

          g̈ = r2d⁽⁴⁾ + J_F (F̈ − F̈_d) + c.

    In the constraint frame (E constant for a line; ÿ_P = E₀ r̈2, p̈ = E₁ r̈2),
    with F = Eᵀ[0, f] (frictionless contact), Λ = E J_F Eᵀ, and the servo of eq (24)
    fed with the model's ÿ_P = E₀g and y_P⁽³⁾ = E₀ġ but measured y_P, ẏ_P, f, ḟ:

        P_F(s) Λ_nn e_F = c_n + b̈_n − p⁽⁴⁾,
        P_P(s) e_P     = −(s² + K_Pt s + K_Pa) b_P − c_P + Λ_Pn P_F(s) e_F,

    with P_P = s⁴ + K_Pt s³ + K_Pa s² + K_Pv s + K_Pp and P_F = s² + K_Fv s + K_Fp.
    The errors follow the load on a time scale of seconds, far slower than the servo
    poles (the slowest position pair has |λ| ≈ 27 rad/s, the force pair 89 rad/s),
    so each P(s) is replaced by its constant term (quasi-static):

        e_F ≈ c_n / (Λ_nn K_Fp),
        e_P ≈ (−K_Pa b_P − c_P + (Λ_Pn/Λ_nn) c_n) / K_Pp.

    Neglected: b̈_n, K_Pt ḃ_P, b̈_P (b ≈ 0.05 m/s² changes over seconds: < 1 % of
    K_Pa b_P), p⁽⁴⁾ ≈ f_d⁽⁴⁾/k (about 10⁻³ of c_n), and the servo lags K_Pv ė_P/K_Pp,
    K_Fv ė_F/K_Fp (lags of 13 ms and 2.5 ms: ≈ 2 % of the error at the steepest part
    of the force profile). Oscillations faster than the servo poles (the sampled-data
    zero-dynamics mode near the end of a run) are not quasi-static, and the formula
    does not hold for them.

    References
    ----------
    Paper eqs (7), (10)–(17), (24); ERRATA (J̃_P, eq 24).
    """
    from zerodyn.control.terms import hybrid_terms
    from zerodyn.plant import ArmPlant
    from zerodyn.constraints import Constraint

    if result.controller != "flexible":
        raise ValueError(f"the prediction is for the flexible controller, not "
                         f"{result.controller!r}")
    if arm.params.digest() != result.params.digest():
        raise ValueError("arm.params differ from result.params")
    p = arm.params
    constraint = constraint or Constraint.plane_y(p.surface_y)
    if not constraint.is_line:
        raise ValueError("the prediction assumes a straight-line constraint (constant E)")
    plant = ArmPlant(arm, constraint)
    E = constraint.E(result.tip[0])
    n = len(result.time)
    b = np.empty((n, 2))
    bt = np.empty((n, 2))
    c = np.empty((n, 2))
    parts = {k: np.empty((n, 2)) for k in ("torque", "contact", "springs", "coriolis",
                                            "damping")}
    lam = np.empty((n, 2, 2))
    Cd = arm.damping_matrix
    for k in range(n):
        X = result.states[k]
        tau = result.torques[k]
        q, qd = X[:6].copy(), X[6:].copy()
        y = plant.measure(result.time[k], X, tau)
        F, Fdot = y[16:18], y[18:20]
        d = arm.dynamics(q, qd)
        Minv = np.linalg.inv(d.M)
        ht = hybrid_terms(arm, q, qd, F, Fdot)
        M0i, J0 = ht.M0_inv, ht.J0
        Dtau = np.zeros(6)
        Dtau[:2] = tau
        dMi = Minv - M0i
        src = {"torque": dMi @ Dtau,
               "contact": -(Minv @ d.J.T - M0i @ J0.T) @ F,
               "springs": -dMi @ (arm.K @ q),
               "coriolis": -Minv @ d.h,
               "damping": -Minv @ (Cd @ qd)}
        qdd_err = sum(src.values())
        qdd = M0i @ (Dtau - J0.T @ F - arm.K @ q) + qdd_err
        b[k] = E @ (d.J @ qdd + d.Jdot_qd - ht.r2_ddot)
        bt[k] = E @ (d.J @ (Minv @ Dtau))
        c[k] = E @ (ht.J_tilde @ qdd_err)
        for name, v in src.items():
            parts[name][k] = E @ (ht.J_tilde @ v)
        lam[k] = E @ ht.J_F @ E.T
    ratio = lam[:, 0, 1] / lam[:, 1, 1]
    terms = {"acceleration_bias": -p.K_Pa * b[:, 0] / p.K_Pp,
             "fourth_derivative_bias": -c[:, 0] / p.K_Pp,
             "force_coupling": ratio * c[:, 1] / p.K_Pp}
    eP = terms["acceleration_bias"] + terms["fourth_derivative_bias"] + terms["force_coupling"]
    terms["torque_term"] = -p.K_Pa * bt[:, 0] / p.K_Pp
    eF = c[:, 1] / (lam[:, 1, 1] * p.K_Fp)
    return QuasiStaticPrediction(np.asarray(result.time, float), eP, eF, terms, b, bt, c,
                                 parts, lam)
