"""The reproduction study: the paper's task across the readings the text leaves open.

The paper reports one simulation (section 5, Figs 7–10): with the flexible controller
the maximum position error is "about 1×10⁻⁴ m" and the maximum force error "about
0.03 N"; the rigid controller of ref [2] oscillates and is "not stable". The text
leaves open the stiffness model of eq (4), the elbow of the initial pose and how the
controller obtains Ḟ (ERRATA), and the sampling period is worth varying because the
sampled loop moves the zero dynamics. :func:`reproduction_study` runs every
combination with the full nonlinear plant and tabulates each run against the paper.

These tools explain the numbers:

* :func:`quasi_static_error_prediction` — the tracking errors implied by the model
  errors of approximations 5 and 6, evaluated along a run (the derivation is in its
  docstring);
* :func:`dominant_oscillation` — frequency and exponential growth rate of the
  oscillation in an error signal (FFT and Hilbert envelope);
* :func:`exponential_modes` — the same for the short linear phase before a
  divergence (matrix pencil);
* :func:`sampled_loop_poles` — frozen-time poles of the whole sampled loop (arm,
  contact, controller, Ḟ estimator) along a run;
* :func:`servo_pole_table` and :func:`sampled_zero_dynamics_table` — the poles of the
  servo of eq (24) and the zero-dynamics poles of the sampled closed loop with the
  contact force exogenous.

References
----------
Paper eqs (10)–(24), section 5, Figs 7–10; ERRATA.md.
"""

from __future__ import annotations

import json
import math
import os
import time as _time
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from zerodyn.analysis.sampled import servo_poles
from zerodyn.params import Params
from zerodyn.progress import notify

__all__ = ["PAPER_POSITION_ERROR_M", "PAPER_FORCE_ERROR_N", "STUDY_COLUMNS", "Oscillation",
           "QuasiStaticPrediction", "contact_loss_time", "dominant_oscillation",
           "exponential_modes", "quasi_static_error_prediction", "LoopPoles",
           "sampled_loop_poles",
           "reproduction_study", "servo_pole_table", "sampled_zero_dynamics_table",
           "markdown_table"]

#: Maximum position error of the proposed method, "about 1×10⁻⁴ m" (section 5, Fig. 7).
PAPER_POSITION_ERROR_M = 1e-4
#: Maximum force error of the proposed method, "about 0.03 N" (section 5, Fig. 8).
PAPER_FORCE_ERROR_N = 0.03

#: Columns of :func:`reproduction_study`, in order.
STUDY_COLUMNS = (
    "controller", "stiffness_model", "elbow", "sampling_period_s", "force_rate",
    "completed", "t_end_s", "diverged_reason", "error",
    "max_position_error_m", "max_force_error_n", "rms_position_error_m",
    "rms_force_error_n", "paper_position_error_m", "paper_force_error_n",
    "position_error_ratio", "force_error_ratio",
    "qs_max_position_error_m", "qs_max_force_error_n",
    "position_oscillation_rad_s", "position_growth_per_s",
    "force_oscillation_rad_s", "force_growth_per_s", "force_oscillation_amplitude_n",
    "phi1_oscillation_rad_s", "phi1_growth_per_s", "phi2_oscillation_rad_s",
    "phi2_growth_per_s", "contact_lost_s", "instability_rad_s", "instability_growth_per_s",
    "instability_window_s", "loop_max_real_per_s", "loop_max_real_rad_s", "loop_max_real_t_s",
    "loop_poles", "max_deflection_m", "max_torque_nm", "wall_time_s", "params_digest")


# --------------------------------------------------------------------------- signals
@dataclass(frozen=True)
class Oscillation:
    """The dominant oscillation of a signal in a time window.

    Attributes
    ----------
    frequency : float, rad/s
        Peak of the Hann-windowed spectrum above ``min_frequency`` (NaN if the window
        is too short).
    growth_rate : float, 1/s
        Slope of ln(envelope) of the band-passed signal (positive: growing).
    amplitude : float
        RMS of the detrended signal in the window (signal units).
    window : (float, float), s
        The analysed time span.
    """

    frequency: float
    growth_rate: float
    amplitude: float
    window: tuple


def dominant_oscillation(time, signal, *, window: float = 1.0, span=None,
                         min_frequency: float = 20.0, detrend_degree: int = 9) -> Oscillation:
    """Frequency and growth rate of the dominant oscillation in the last ``window`` s.

    The window is the last ``window`` seconds of the record, i.e. the last second of
    a completed run or the second before a run stopped, or the given ``span``. In it
    the slow (quasi-static) part is removed by a least-squares polynomial of degree
    ``detrend_degree`` (over one second, degree 9 follows the smooth error profiles
    of eqs 31–32 while a 160 rad/s oscillation passes untouched); the frequency is
    the peak of the Hann-windowed spectrum (8× zero padding) above
    ``min_frequency``; the growth rate is the least-squares slope of
    ln|hilbert(x_bp)| over the central 80 % of the window, x_bp being the detrended
    signal band-passed to [ω/1.3, 1.3ω] (2nd-order Butterworth, zero phase).

    Meant for windows of about a second, where the spectrum resolves the peak (the
    Hann main lobe is ±4π/L wide). For the short linear phase before a divergence use
    :func:`exponential_modes`.

    Parameters
    ----------
    time : array_like, shape (N,), s
        Evenly spaced sample times.
    signal : array_like, shape (N,)
    window : float, s
    span : (float, float), optional, s
        Analyse this time span instead of the last ``window`` seconds.
    min_frequency : float, rad/s
    detrend_degree : int

    Returns
    -------
    Oscillation
        NaN fields when the window is too short or the signal is flat.
    """
    from scipy.signal import butter, hilbert, sosfiltfilt

    t, x, span = _window(time, signal, window, span)
    if len(t) < 4 * (detrend_degree + 1):
        return Oscillation(math.nan, math.nan, math.nan, span)
    dt = float(np.median(np.diff(t)))
    nyquist = math.pi / dt
    u = (t - t.mean()) / (t[-1] - t[0])
    x = x - np.polyval(np.polyfit(u, x, detrend_degree), u)
    amplitude = float(np.sqrt(np.mean(x * x)))
    n = 8 * len(x)
    spec = np.abs(np.fft.rfft(x * np.hanning(len(x)), n=n))
    omega = 2 * np.pi * np.fft.rfftfreq(n, dt)
    band = omega >= min_frequency
    if not np.any(band) or amplitude == 0.0:
        return Oscillation(math.nan, math.nan, amplitude, span)
    w = float(omega[band][np.argmax(spec[band])])
    lo, hi = w / 1.3, min(1.3 * w, 0.95 * nyquist)
    growth = math.nan
    if lo < hi:
        sos = butter(2, [lo / nyquist, hi / nyquist], btype="band", output="sos")
        env = np.abs(hilbert(sosfiltfilt(sos, x)))
        k0, k1 = int(0.1 * len(x)), int(0.9 * len(x))
        seg_t, seg_e = t[k0:k1], env[k0:k1]
        ok = seg_e > 0
        if ok.sum() >= 4:
            growth = float(np.polyfit(seg_t[ok], np.log(seg_e[ok]), 1)[0])
    return Oscillation(w, growth, amplitude, span)


def _window(time, signal, window, span):
    t = np.asarray(time, float)
    x = np.asarray(signal, float)
    if t.shape != x.shape or t.ndim != 1:
        raise ValueError(f"time {t.shape} and signal {x.shape} must be 1-D of equal length")
    keep = np.isfinite(x)
    t, x = t[keep], x[keep]
    if len(t) == 0:
        return t, x, (math.nan, math.nan)
    m = (t >= t[-1] - window) if span is None else (t >= span[0]) & (t <= span[1])
    t, x = t[m], x[m]
    return t, x, ((float(t[0]), float(t[-1])) if len(t) else (math.nan, math.nan))


def exponential_modes(time, signal, *, window: float = 1.0, span=None, order: int = 16,
                      min_frequency: float = 20.0, max_period: float = 2e-3) -> list:
    """Damped or growing exponentials fitted to a signal (matrix pencil method).

    The signal in the window (as :func:`dominant_oscillation`), minus a cubic
    least-squares trend and resampled to a period ≤ ``max_period`` (FIR anti-alias,
    zero phase), is fitted by ``order`` complex exponentials Σ aᵢ exp(sᵢ t): the sᵢ
    from the shift invariance of the rank-``order`` truncated SVD of the Hankel
    matrix (pencil parameter N/3), the aᵢ by least squares. This resolves a mode in
    a fraction of a second, where a spectrum cannot: the right tool for the linear
    phase of a divergence.

    Returns
    -------
    list of Oscillation
        Modes with Im s ≥ ``min_frequency``, largest first by their amplitude at the
        end of the window (the one dominating when the window ends);
        ``frequency`` = Im s, ``growth_rate`` = Re s, ``amplitude`` = that end
        amplitude (signal units). Empty when the fit fails.
    """
    from scipy.signal import decimate

    t, x, span = _window(time, signal, window, span)
    if len(t) < 8:
        return []
    dt = float(np.median(np.diff(t)))
    q = max(1, int(round(max_period / dt)))
    if q > 1 and len(t) > 30 * q:
        x = decimate(x, q, ftype="fir", zero_phase=True)
        t = t[::q][:len(x)]
        dt *= q
    u = (t - t.mean()) / (t[-1] - t[0])
    x = x - np.polyval(np.polyfit(u, x, 3), u)
    N = len(x)
    L = N // 3
    if L <= order or not np.any(x):
        return []
    try:
        Y = np.lib.stride_tricks.sliding_window_view(x, L + 1)
        V = np.linalg.svd(Y, full_matrices=False)[2][:order].conj().T
        z = np.linalg.eigvals(np.linalg.pinv(V[:-1]) @ V[1:])
        # a pole growing or decaying by more than e^±50 over the window is a fit
        # artefact (and would overflow the Vandermonde matrix)
        z = z[(np.abs(z) > 0) & (np.abs(np.log(np.abs(z + 0j))) * (N - 1) < 50.0)]
        if len(z) == 0 or not np.all(np.isfinite(z)):
            return []
        Z = np.power.outer(z, np.arange(N)).T
        a = np.linalg.lstsq(Z, x.astype(complex), rcond=None)[0]
        end = np.abs(a) * np.abs(z) ** (N - 1)
    except (np.linalg.LinAlgError, ValueError):
        return []
    s = np.log(z) / dt
    out = [Oscillation(float(si.imag), float(si.real), float(ei), span)
           for si, ei in zip(s, end) if si.imag >= min_frequency and np.isfinite(ei)]
    return sorted(out, key=lambda o: -o.amplitude)


# ------------------------------------------------------------------- quasi-static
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
        """One row per sample, SI units in the column names."""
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

    Derivation
    ----------
    The controller (approximations 5, 6; :mod:`zerodyn.control.flexible`) models the
    tip acceleration by g(x, F) = −J0 M0⁻¹ (J0ᵀF + Kx) (eq 11) and chooses τ so that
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

    Notes
    -----
    F and Ḟ are the plant's true values (:meth:`zerodyn.plant.ArmPlant.measure`
    with the torque of the sample); with the ``difference`` or ``filtered``
    estimators the controller used a lagging Ḟ, an error this prediction does not
    contain. The controller's model is taken without structural damping (the
    default ``damping_in='plant'``).

    References
    ----------
    Paper eqs (7), (10)–(17), (24); ERRATA (J̃_P, eq 24).
    """
    from zerodyn.control.flexible import hybrid_terms
    from zerodyn.plant import ArmPlant
    from zerodyn.trajectories import Constraint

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


# ------------------------------------------------------------- full sampled loop
@dataclass(frozen=True)
class LoopPoles:
    """Poles of the complete sampled loop, linearised at frozen times along a run.

    Attributes
    ----------
    times : ndarray, shape (N,), s
    poles : ndarray, shape (N, n), complex, rad/s
        s = ln(λ)/T of the eigenvalues λ of the one-sample map, each row sorted by
        decreasing real part; n = 12 + 2 + controller states.
    period : float, s
    labels : tuple of str
        Names of the state of the one-sample map.
    vectors : ndarray, shape (N, n, n), complex
        Eigenvectors (columns, matching ``poles``).
    maps : ndarray, shape (N, n, n)
        The Jacobians of the one-sample map w_k → w_{k+1}.
    """

    times: np.ndarray
    poles: np.ndarray
    period: float
    labels: tuple
    vectors: np.ndarray
    maps: np.ndarray

    def near(self, frequency: float, *, tolerance: float = 0.15) -> np.ndarray:
        """Per time, the pole with Im s within ``tolerance``·frequency of
        ``frequency`` and the largest real part (NaN if none), shape (N,), complex."""
        out = np.full(len(self.times), np.nan + 0j)
        for i, row in enumerate(self.poles):
            m = np.abs(row.imag - frequency) <= tolerance * frequency
            if np.any(m):
                out[i] = row[m][np.argmax(row[m].real)]
        return out


def _task_controller(params, controller, force_rate, force_rate_cutoff=None, rigid_gains=None):
    from zerodyn.control.flexible import FlexibleHybridController
    from zerodyn.control.force_rate import ForceRateEstimator
    from zerodyn.control.rigid import RigidHybridController
    from zerodyn.model import ArmModel
    from zerodyn.plant import ArmPlant
    from zerodyn.trajectories import (Constraint, paper_force_trajectory,
                                      paper_position_trajectory)

    arm = ArmModel(params)
    constraint = Constraint.plane_y(params.surface_y)
    plant = ArmPlant(arm, constraint)
    pos, frc = paper_position_trajectory(), paper_force_trajectory()
    if controller == "flexible":
        est = ForceRateEstimator(force_rate, params.sampling_period, force_rate_cutoff)
        ctl = FlexibleHybridController(arm, pos, frc, constraint, force_rate=est)
    else:
        ctl = RigidHybridController(arm, pos, frc, constraint, gains=rigid_gains)
    return plant, ctl


def sampled_loop_poles(result, times, *, force_rate_cutoff: float | None = None,
                       rigid_gains=None, rtol: float = 1e-11,
                       atol: float = 1e-13) -> LoopPoles:
    """Frozen-time poles of the whole sampled loop (plant, contact, controller).

    The one-sample map of :func:`zerodyn.simulation.simulate_sampled` acts on
    w = [X, τ_held, x_c] (arm state, the torque held since the last sample — the
    ``ideal`` Ḟ sensor reads the acceleration under it — and the controller state):

        y = measure(t_k, X, τ_held);  τ, x_c' = step(t_k, x_c, y);
        X' = flow over [t_k, t_k + T] of eq (7) with the contact and τ held.

    Unlike :func:`zerodyn.analysis.sampled.sampled_zero_dynamics_poles` (contact
    force exogenous, state on the precisely tracked trajectory), this linearises
    the actual loop on the actual run: the environment's spring and damper, the
    force servo and the force-rate estimator are inside. The Jacobian of the map is
    taken by central differences of the nonlinear map (steps 1e-7 rad or m, 1e-5
    for rates, 1e-6 N m, 1e-6 for controller states), each flow integrated with
    DOP853 at ``rtol``, ``atol``. At a time when the contact is open the map is not
    smooth and the poles mean little.

    Parameters
    ----------
    result : TaskResult
        The run (its params, controller and force-rate method are reused).
    times : sequence of float, s
        Frozen times; each is rounded to the nearest recorded sample.
    force_rate_cutoff : float, optional
        Cutoff of the ``filtered`` estimator if the run used a non-default one.
    rigid_gains : RigidGains, optional
        Gains of the rigid controller if the run used non-default ones.

    Returns
    -------
    LoopPoles
    """
    from scipy.integrate import solve_ivp

    p = result.params
    T = p.sampling_period
    fr = result.force_rate if result.controller == "flexible" else "ideal"
    plant, ctl = _task_controller(p, result.controller, fr, force_rate_cutoff, rigid_gains)
    nc = int(ctl.nstates)
    labels = (tuple(f"x{i}" for i in range(12)) + ("tau1_held", "tau2_held")
              + tuple(f"xc{i}" for i in range(nc)))
    n = 14 + nc
    steps = np.r_[np.full(6, 1e-7), np.full(6, 1e-5), np.full(2, 1e-6), np.full(nc, 1e-6)]

    def step_map(t, w):
        X, held, xc = w[:12], w[12:14], w[14:]
        y = plant.measure(t, X, held)
        tau, xc_next = ctl.step(t, xc, y)
        sol = solve_ivp(plant.rhs, (t, t + T), X, method="DOP853", rtol=rtol, atol=atol,
                        args=(np.asarray(tau, float),))
        return np.concatenate([sol.y[:, -1], tau, np.asarray(xc_next, float).reshape(-1)])

    out_t, out_p, out_v, out_m = [], [], [], []
    for tq in times:
        k = int(np.clip(round(float(tq) / T), 1, len(result.time) - 1))
        t = float(result.time[k])
        X = result.states[k]
        held = result.torques[k - 1]
        if nc == 0:
            xc = np.zeros(0)
        elif result.controller == "flexible" and fr == "difference":
            xc = result.force[k - 1].copy()
        elif result.controller == "flexible":
            xc = _filter_state(result, k, ctl.force_rate)
        else:
            xc = np.zeros(nc)
        w0 = np.concatenate([X, held, xc])
        Jm = np.empty((n, n))
        for j in range(n):
            e = np.zeros(n)
            e[j] = steps[j]
            Jm[:, j] = (step_map(t, w0 + e) - step_map(t, w0 - e)) / (2 * steps[j])
        lam, vec = np.linalg.eig(Jm)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.log(lam.astype(complex)) / T
        order = np.argsort(-s.real)
        out_t.append(t)
        out_p.append(s[order])
        out_v.append(vec[:, order])
        out_m.append(Jm)
    return LoopPoles(np.array(out_t), np.array(out_p), T, labels, np.array(out_v),
                     np.array(out_m))


def _filter_state(result, k, estimator):
    """State ξ of the ``filtered`` estimator at sample k, replayed from the force."""
    xi = np.array(result.force[0], float)
    alpha = 1.0 - math.exp(-estimator.cutoff * estimator.period)
    for i in range(k):
        xi = xi + alpha * (result.force[i] - xi)
    return xi


# ------------------------------------------------------------------------ poles
def servo_pole_table(params: Params | None = None):
    """Closed-loop poles of the servo of eq (24) on the linearised chains of eq (23).

    Parameters
    ----------
    params : Params, optional
        Supplies K_Pt, K_Pa, K_Pv, K_Pp, K_Fv, K_Fp.

    Returns
    -------
    pandas.DataFrame
        One row per pole: ``loop`` ('position': roots of s⁴ + K_Pt s³ + K_Pa s² +
        K_Pv s + K_Pp; 'force': roots of s² + K_Fv s + K_Fp), ``index``, ``real`` and
        ``imag`` (rad/s), ``natural_frequency_rad_s`` = |p|, ``damping_ratio`` =
        −Re p/|p|, ``time_constant_s`` = −1/Re p, ordered by loop and then by
        increasing natural frequency and imaginary part.

    References
    ----------
    Paper eqs (23), (24); :func:`zerodyn.analysis.sampled.servo_poles`.
    """
    import pandas as pd

    params = params or Params()
    rows = []
    for loop, poles in servo_poles(params).items():
        poles = np.asarray(poles, complex)
        poles = poles[np.lexsort((poles.imag, np.round(np.abs(poles), 9)))]
        for i, s in enumerate(poles):
            wn = float(abs(s))
            rows.append(dict(loop=loop, index=i, real=float(s.real), imag=float(s.imag),
                             natural_frequency_rad_s=wn,
                             damping_ratio=float(-s.real / wn) if wn > 0 else math.nan,
                             time_constant_s=float(-1.0 / s.real) if s.real != 0
                             else math.inf))
    return pd.DataFrame(rows)


def sampled_zero_dynamics_table(base: Params | None = None, *,
                                stiffness_models=("decoupled", "cantilever"),
                                elbows=("negative", "positive"),
                                periods=(2e-3, 1e-3, 5e-4), sampled_points: int = 11,
                                progress=None):
    """Largest real part of the sampled-data zero-dynamics poles per configuration.

    Runs :func:`zerodyn.analysis.stability.zero_dynamics_study` for each stiffness
    model and elbow and reports, per sampling period, the pole pair with the largest
    real part over the task (frozen times).

    Parameters
    ----------
    base : Params, optional
        Everything not varied (default: the paper's values).
    stiffness_models, elbows : sequences of str
        The configurations.
    periods : sequence of float, s
        Sampling periods.
    sampled_points : int
        Frozen times of each study's sampled-data poles.
    progress : callable, optional
        ``progress(done, total, message=None)`` in configurations
        (:mod:`zerodyn.progress`).

    Returns
    -------
    pandas.DataFrame
        Columns ``stiffness_model``, ``elbow``, ``sampling_period_s``,
        ``max_real_part_per_s``, ``frequency_rad_s`` (|Im| of that pole),
        ``pair_max_real`` (dict: the largest real part of each zero-dynamics pair,
        keyed by its rounded frequency), ``continuous_max_real_part_per_s`` and
        ``error`` (the message if the study failed).
    """
    import pandas as pd

    from zerodyn.analysis.stability import zero_dynamics_study

    base = base or Params()
    rows = []
    combos = [(s, e) for s in stiffness_models for e in elbows]
    for n, (sm, elbow) in enumerate(combos):
        p = base.replace(stiffness_model=sm, elbow=elbow)
        try:
            st = zero_dynamics_study(p, periods=periods, sampled_points=sampled_points)
        except Exception as exc:  # a configuration the analysis cannot handle
            for T in periods:
                rows.append(dict(stiffness_model=sm, elbow=elbow, sampling_period_s=T,
                                 max_real_part_per_s=math.nan, frequency_rad_s=math.nan,
                                 pair_max_real={},
                                 continuous_max_real_part_per_s=math.nan,
                                 error=f"{type(exc).__name__}: {exc}"))
            continue
        cont = float(st.sampled.continuous.real.max())
        for T in periods:
            P = st.sampled.sampled[float(T)]
            i, j = np.unravel_index(np.argmax(P.real), P.shape)
            pairs = {}
            for k in range(P.shape[1]):
                key = f"{abs(np.median(P[:, k].imag)):.0f}"
                pairs[key] = max(pairs.get(key, -math.inf), float(P[:, k].real.max()))
            rows.append(dict(stiffness_model=sm, elbow=elbow, sampling_period_s=float(T),
                             max_real_part_per_s=float(P[i, j].real),
                             frequency_rad_s=float(abs(P[i, j].imag)),
                             pair_max_real=pairs, continuous_max_real_part_per_s=cont,
                             error=None))
        notify(progress, n + 1, len(combos))
    return pd.DataFrame(rows)


# ------------------------------------------------------------------------ study
def _readings(stiffness_models, elbows, periods, force_rates, include_rigid):
    out = []
    for sm in stiffness_models:
        for elbow in elbows:
            for T in periods:
                for fr in force_rates:
                    out.append(("flexible", sm, elbow, float(T), fr))
                if include_rigid:
                    out.append(("rigid", sm, elbow, float(T), "none"))
    return out


def _key(reading, digest):
    controller, sm, elbow, T, fr = reading
    return f"{controller}|{sm}|{elbow}|{T:.6g}|{fr}|{digest}"


def _nan_row(reading, digest):
    controller, sm, elbow, T, fr = reading
    row = {c: math.nan for c in STUDY_COLUMNS}
    row.update(controller=controller, stiffness_model=sm, elbow=elbow, sampling_period_s=T,
               force_rate=fr, completed=False, diverged_reason=None, error=None,
               params_digest=digest)
    if controller == "flexible":
        row.update(paper_position_error_m=PAPER_POSITION_ERROR_M,
                   paper_force_error_n=PAPER_FORCE_ERROR_N)
    return row


def contact_loss_time(result) -> float:
    """First sample time at which the contact, once made, is lost (f_F ≤ 0), s.

    NaN if the contact is never lost. "Made" means f_F above 1 % of the largest
    desired force.
    """
    from zerodyn.preflight import contact_loss_time as first_loss

    t = first_loss(result.time, result.normal_force, result.force_desired)
    return math.nan if t is None else t


#: Frozen times of the full-loop poles reported by :func:`reproduction_study`, s.
LOOP_TIMES = (0.4, 1.0, 2.0, 3.0, 3.6)


def _loop_summary(res) -> dict:
    """The most unstable oscillatory full-loop pole at :data:`LOOP_TIMES` (in contact)."""
    T = res.params.sampling_period
    times = [t for t in LOOP_TIMES if t < res.t_end - 0.05
             and res.normal_force[int(round(t / T))] > 0.2]
    out = dict(loop_max_real_per_s=math.nan, loop_max_real_rad_s=math.nan,
               loop_max_real_t_s=math.nan, loop_poles=None)
    if not times:
        return out
    lp = sampled_loop_poles(res, times)
    nyquist = math.pi / T
    best, texts = None, []
    for t, row in zip(lp.times, lp.poles):
        osc = row[(row.imag >= 10.0) & (row.imag < 0.9 * nyquist) & np.isfinite(row)]
        if len(osc) == 0:
            continue
        top = osc[np.argmax(osc.real)]
        texts.append(f"{t:g}: {top.real:+.2f}±{top.imag:.0f}j")
        if best is None or top.real > best[0].real:
            best = (top, t)
    if best is not None:
        out.update(loop_max_real_per_s=float(best[0].real),
                   loop_max_real_rad_s=float(best[0].imag), loop_max_real_t_s=float(best[1]),
                   loop_poles="; ".join(texts))
    return out


def _run_reading(base: Params, reading, store=None) -> dict:
    """One run of the study; never raises (an exception is recorded in ``error``)."""
    from zerodyn.model import ArmModel
    from zerodyn.task import simulate_task

    controller, sm, elbow, T, fr = reading
    digest = base.digest()
    row = _nan_row(reading, digest)
    start = _time.perf_counter()
    try:
        params = base.replace(stiffness_model=sm, elbow=elbow, sampling_period=T)
        res = simulate_task(params, controller=controller,
                            force_rate=fr if controller == "flexible" else "ideal")
        s = res.summary()
        for k in ("completed", "t_end_s", "diverged_reason", "max_position_error_m",
                  "max_force_error_n", "rms_position_error_m", "rms_force_error_n",
                  "max_deflection_m", "max_torque_nm", "wall_time_s"):
            row[k] = s[k] if s[k] is not None or k == "diverged_reason" else math.nan
        if controller == "flexible":
            row["position_error_ratio"] = row["max_position_error_m"] / PAPER_POSITION_ERROR_M
            row["force_error_ratio"] = row["max_force_error_n"] / PAPER_FORCE_ERROR_N
        op = dominant_oscillation(res.time, res.position_error)
        of = dominant_oscillation(res.time, res.force_error)
        row.update(position_oscillation_rad_s=op.frequency, position_growth_per_s=op.growth_rate,
                   force_oscillation_rad_s=of.frequency, force_growth_per_s=of.growth_rate,
                   force_oscillation_amplitude_n=of.amplitude)
        for i, name in ((4, "phi1"), (5, "phi2")):
            oz = dominant_oscillation(res.time, res.states[:, i])
            row[f"{name}_oscillation_rad_s"] = oz.frequency
            row[f"{name}_growth_per_s"] = oz.growth_rate
        t_lost = contact_loss_time(res)
        row["contact_lost_s"] = t_lost
        if not res.completed:
            # the linear phase of the divergence: up to the first loss of contact,
            # after which the one-sided contact makes the loop nonlinear
            t_lin = res.t_end if math.isnan(t_lost) else t_lost
            modes = exponential_modes(res.time, res.force_error,
                                      span=(max(0.0, t_lin - 1.0), t_lin))
            if modes:
                row["instability_rad_s"] = modes[0].frequency
                row["instability_growth_per_s"] = modes[0].growth_rate
                row["instability_window_s"] = f"{modes[0].window[0]:.3f}-{modes[0].window[1]:.3f}"
        row.update(_loop_summary(res))
        if store is not None:
            store.mkdir(parents=True, exist_ok=True)
            np.savez_compressed(store / (_key(reading, digest).replace("|", "_") + ".npz"),
                                time=res.time, states=res.states, torques=res.torques,
                                position_error=res.position_error,
                                force_error=res.force_error, normal_force=res.normal_force,
                                force_desired=res.force_desired)
        if controller == "flexible" and res.completed:
            qs = quasi_static_error_prediction(res, ArmModel(params))
            row["qs_max_position_error_m"] = float(np.max(np.abs(qs.position_error)))
            row["qs_max_force_error_n"] = float(np.max(np.abs(qs.force_error)))
    except Exception as exc:  # keep the study going; the row records what happened
        row["error"] = f"{type(exc).__name__}: {exc}"
        row["traceback"] = traceback.format_exc(limit=6)
    row["analysis_wall_time_s"] = _time.perf_counter() - start
    return row


def _json_safe(row):
    out = {}
    for k, v in row.items():
        if isinstance(v, (np.floating, np.integer)):
            v = v.item()
        if isinstance(v, float) and not math.isfinite(v):
            v = None if math.isnan(v) else ("inf" if v > 0 else "-inf")
        out[k] = v
    return out


def _from_json(row):
    for k, v in list(row.items()):
        if v is None and k not in ("diverged_reason", "error", "traceback", "loop_poles",
                                   "instability_window_s"):
            row[k] = math.nan
        elif v in ("inf", "-inf"):
            row[k] = float(v)
    return row


def reproduction_study(base: Params | None = None, *,
                       stiffness_models=("decoupled", "cantilever"),
                       elbows=("negative", "positive"), periods=(2e-3, 1e-3, 5e-4),
                       force_rates=("ideal", "difference", "filtered"),
                       include_rigid: bool = True, checkpoint: str | os.PathLike | None = None,
                       n_jobs: int = 1, progress=None):
    """Run the paper's task for every reading and compare each with the paper.

    For each stiffness model × elbow × sampling period: the flexible controller with
    each force-rate estimator and, with ``include_rigid``, the rigid controller of
    ref [2] (which needs no Ḟ; its ``force_rate`` is ``'none'``). Every run uses the
    full nonlinear plant over the whole task (:func:`zerodyn.task.simulate_task`);
    a run that diverges is kept with the reason and the time it stopped.

    Parameters
    ----------
    base : Params, optional
        Everything not varied (default: the paper's values).
    stiffness_models, elbows, periods, force_rates : sequences
        The readings (sampling periods in s).
    include_rigid : bool
    checkpoint : path, optional
        A JSON-lines file: each finished run is appended as one line, and on a new
        call the runs already in it (same reading and same ``base``, by
        :meth:`Params.digest`) are read back instead of run again. Rows that ended
        in an exception are run again. The time series of each run (time, states,
        torques, errors, forces) are kept beside it, in ``<stem>_runs/*.npz``.
    n_jobs : int
        Worker processes (1: run in this process).
    progress : callable, optional
        ``progress(done, total, message=None)`` in runs, after each run
        (:mod:`zerodyn.progress`).

    Returns
    -------
    pandas.DataFrame
        One row per run with the columns :data:`STUDY_COLUMNS`: the reading, whether
        it completed and when it stopped (``t_end_s``, ``diverged_reason``), ``error``
        (an exception's message, otherwise None), max and RMS of |e_P| (m) and |e_F|
        (N), the paper's values (flexible rows only: the paper gives no number for the
        rigid controller), the ratios zerodyn/paper, the maxima of
        :func:`quasi_static_error_prediction` (completed flexible runs), the dominant
        oscillation of e_P and e_F in the last second before the run ended
        (:func:`dominant_oscillation`: frequency rad/s, growth rate 1/s, e_F amplitude
        N), the same for the elastic rotations φ1, φ2 (the coordinates z of the
        zero dynamics, eq 33), the first loss of contact (:func:`contact_loss_time`),
        for runs that stopped early the dominant exponential of e_F in the linear
        phase before the divergence (:func:`exponential_modes` over the second before
        the contact was first lost, or before the stop: frequency, growth rate,
        window), the most unstable oscillatory pole of the whole sampled loop
        (:func:`sampled_loop_poles`, 10 rad/s ≤ Im s < 0.9 π/T) at the frozen times
        :data:`LOOP_TIMES` at which the run is in contact (f_F > 0.2 N): its real part,
        frequency and time, and the list per time (``loop_poles``), the largest
        deflection and torque, and the wall time of the simulation.
    """
    import pandas as pd

    base = base or Params()
    digest = base.digest()
    readings = _readings(stiffness_models, elbows, periods, force_rates, include_rigid)
    done: dict[str, dict] = {}
    path = Path(checkpoint) if checkpoint is not None else None
    store = path.with_name(path.stem + "_runs") if path is not None else None
    if path is not None and path.exists():
        for line in path.read_text().splitlines():
            if not line.strip():
                continue
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line cut short by an interrupted write
            if row.get("error"):
                continue
            reading = (row["controller"], row["stiffness_model"], row["elbow"],
                       float(row["sampling_period_s"]), row["force_rate"])
            if row.get("params_digest") == digest:
                done[_key(reading, digest)] = _from_json(row)
    todo = [r for r in readings if _key(r, digest) not in done]
    total = len(readings)
    count = [total - len(todo)]
    notify(progress, count[0], total)

    def record(row, reading):
        done[_key(reading, digest)] = row
        if path is not None:
            with path.open("a") as fh:
                fh.write(json.dumps(_json_safe(row)) + "\n")
        count[0] += 1
        notify(progress, count[0], total)

    if int(n_jobs) <= 1:
        for r in todo:
            record(_run_reading(base, r, store), r)
    else:
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(max_workers=int(n_jobs)) as pool:
            futures = {pool.submit(_run_reading, base, r, store): r for r in todo}
            for fut in as_completed(futures):
                r = futures[fut]
                try:
                    row = fut.result()
                except Exception as exc:  # a worker died
                    row = _nan_row(r, digest)
                    row["error"] = f"{type(exc).__name__}: {exc}"
                record(row, r)
    rows = [done[_key(r, digest)] for r in readings]
    df = pd.DataFrame(rows)
    extra = [c for c in df.columns if c not in STUDY_COLUMNS]
    return df[list(STUDY_COLUMNS) + extra]


# --------------------------------------------------------------------- reporting
def _fmt(v, spec):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return format(v, spec)


def markdown_table(df) -> str:
    """A Markdown table of a :func:`reproduction_study` frame: paper vs zerodyn per run.

    Columns: the reading (controller, stiffness, elbow, T in ms, Ḟ); the outcome
    (completed, or the time it diverged; the first loss of contact); max |e_P| and
    max |e_F| beside the paper's values and their ratios (the paper gives no number
    for the rigid controller, only that its position error is much larger and that it
    oscillates); the quasi-static prediction; the dominant oscillation of e_F —
    for a completed run in its last second (spectrum and envelope), for a diverged
    run in the linear phase before it (matrix pencil, marked "pre"); and the most
    unstable oscillatory pole of the linearised sampled loop with its frozen time.
    """
    head = ("| controller | stiffness | elbow | T (ms) | Ḟ | outcome | max e_P (m) | paper | "
            "ratio | max e_F (N) | paper | ratio | quasi-static e_P / e_F | "
            "e_F oscillation ω (rad/s), σ (1/s) | loop pole σ ± jω (at t) |")
    lines = [head, "|" + "|".join(["---"] * (head.count("|") - 1)) + "|"]
    for _, r in df.iterrows():
        lost = r.get("contact_lost_s", math.nan)
        lost_txt = "" if lost is None or not np.isfinite(lost) else f"; contact lost {lost:.2f} s"
        if isinstance(r.get("error"), str) and r["error"]:
            outcome = f"error: {r['error'][:60]}"
        elif bool(r["completed"]):
            outcome = f"completed{lost_txt}"
        else:
            outcome = f"diverged at {_fmt(r['t_end_s'], '.2f')} s{lost_txt}"
        paper_p = _fmt(r["paper_position_error_m"], ".0e")
        paper_f = _fmt(r["paper_force_error_n"], ".2f")
        if r["controller"] == "rigid":
            paper_p = "≫ flexible"
            paper_f = "oscillates"
        qs = (f"{_fmt(r['qs_max_position_error_m'], '.2e')} / "
              f"{_fmt(r['qs_max_force_error_n'], '.3f')}")
        if qs == "– / –":
            qs = "–"
        if bool(r["completed"]) or not np.isfinite(r.get("instability_rad_s", math.nan)):
            osc = (f"{_fmt(r['force_oscillation_rad_s'], '.0f')}, "
                   f"{_fmt(r['force_growth_per_s'], '+.1f')}")
        else:
            osc = (f"{_fmt(r['instability_rad_s'], '.0f')}, "
                   f"{_fmt(r['instability_growth_per_s'], '+.1f')} (pre)")
        loop = r.get("loop_max_real_per_s", math.nan)
        loop_txt = ("–" if loop is None or not np.isfinite(loop) else
                    f"{loop:+.1f} ± {r['loop_max_real_rad_s']:.0f}j ({r['loop_max_real_t_s']:g} s)")
        lines.append(
            f"| {r['controller']} | {r['stiffness_model']} | {r['elbow']} | "
            f"{r['sampling_period_s'] * 1e3:g} | {r['force_rate']} | {outcome} | "
            f"{_fmt(r['max_position_error_m'], '.2e')} | {paper_p} | "
            f"{_fmt(r['position_error_ratio'], '.1f')} | "
            f"{_fmt(r['max_force_error_n'], '.3g')} | {paper_f} | "
            f"{_fmt(r['force_error_ratio'], '.1f')} | {qs} | {osc} | {loop_txt} |")
    return "\n".join(lines) + "\n"
