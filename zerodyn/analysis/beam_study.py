"""The studies of a configured arm of beam links: its model at the rest pose, the
output-redefinition study and the zero dynamics of a chosen output at rest.

These take a :class:`~zerodyn.params.BeamParams` (a ``kind = "beam"`` configuration)
and build the arm with :func:`beam_arm`; the physics is that of
:mod:`zerodyn.symbolic.beam` and :mod:`zerodyn.analysis.beam`.

* :func:`beam_model`: the mass and stiffness matrices, positions and the three
  frequency sets (per link, locked joints, zero torque) at the rest pose;
* :func:`redefine_study`: the zeros of ``y_α = θ + α w(l)/l`` for α over an
  interval, the critical α*, its convergence with the number of modes and how the
  minimum phase is lost;
* :func:`output_poles_at_rest`: the zero-dynamics poles of an output at rest,
  answered by the public engine (:class:`~zerodyn.symbolic.mechanical.MechanicalSystem`)
  with the verdict of :func:`zerodyn.analysis.stability.verdict`.

Along a task these need the closed loop of an arm of beam links, which is not
built yet; everything here is at rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from zerodyn.analysis.beam import (AlphaStar, alpha_star_by_modes, critical_alpha,
                                   frequencies, linearise, output_alpha, output_matrix,
                                   output_zeros)
from zerodyn.errors import InputError, InputTypeError
from zerodyn.params import BeamParams
from zerodyn.progress import notify, stage
from zerodyn.symbolic.beam import BeamArm
from zerodyn.symbolic.beam_modes import BeamLink

__all__ = ["beam_links", "beam_arm", "BeamModel", "beam_model", "RedefineStudy",
           "redefine_study", "OutputPoles", "output_poles_at_rest", "mechanism_text"]


def beam_links(params: BeamParams, *, modes: int | None = None) -> tuple[BeamLink, ...]:
    """The links of ``params`` as :class:`~zerodyn.symbolic.beam_modes.BeamLink`.

    Parameters
    ----------
    params : BeamParams
        The configuration.
    modes : int, optional
        Give every link this many modes instead of its own.

    Returns
    -------
    tuple of BeamLink
    """
    if not isinstance(params, BeamParams):
        raise InputTypeError(f"params = {params!r} must be BeamParams (an arm of beam links)")
    return tuple(BeamLink(lk.l, lk.rho, lk.EI, lk.modes if modes is None else modes,
                          hub=lk.hub, m=lk.m, I=lk.I, Im=lk.Im, N=lk.N)
                 for lk in params.links)


def beam_arm(params: BeamParams, *, modes: int | None = None) -> BeamArm:
    """The assumed-mode arm of ``params`` (clamped-with-tip-load shapes).

    Parameters
    ----------
    params : BeamParams
        The configuration.
    modes : int, optional
        See :func:`beam_links`.

    Returns
    -------
    BeamArm
    """
    return BeamArm.from_links(beam_links(params, modes=modes))


def _link(link, n: int):
    if link is not None and (isinstance(link, bool) or link not in range(1, n + 1)):
        raise InputError(f"--link {link!r}: the arm has {n} link{'s' if n > 1 else ''} "
                         f"(choose 1 … {n})")
    return link


@dataclass(frozen=True, eq=False)
class BeamModel:
    """A beam arm at its rest pose.

    Attributes
    ----------
    params : BeamParams
    coordinates : tuple of str
        ``theta1 … thetan, delta1_1 …`` (:func:`zerodyn.symbolic.beam.coordinate_names`).
    q0 : ndarray, shape (N,)
        The rest pose (rad; no deflection).
    mass_matrix : ndarray, shape (N, N)
        ``B(q0)``.
    stiffness_matrix : ndarray, shape (N, N)
    joints_m : ndarray, shape (2, n + 1)
        Joint positions and the end point.
    frequencies : zerodyn.analysis.beam.BeamFrequencies
    outputs : tuple of str
        ``y1 … yn`` of the configured output.
    output : str
        The configured output (``"joint"`` without a task).
    relative_degrees : tuple of int
        2 for each output where ``C B⁻¹ D`` is nonsingular at q0; 0 otherwise (not
        defined).
    """

    params: BeamParams
    coordinates: tuple
    q0: np.ndarray
    mass_matrix: np.ndarray
    stiffness_matrix: np.ndarray
    joints_m: np.ndarray
    frequencies: object
    outputs: tuple
    output: str
    relative_degrees: tuple

    def to_dict(self) -> dict:
        """The JSON of ``zerodyn model`` for a beam arm.

        Returns
        -------
        dict
        """
        n = self.params.n_links
        return {
            "link_kind": "beam",
            "parameters": self.params.to_dict(),
            "assumed_parameters": [],     # a beam arm's every value is its config's
            "modes": list(self.params.modes),
            "coordinates": list(self.coordinates),
            "state_names": list(self.coordinates) + [f"{c}_d" for c in self.coordinates],
            "x0": list(map(float, self.q0)) + [0.0] * len(self.q0),
            "elbow_position_m": (self.joints_m[:, 1].tolist() if n > 1 else None),
            "tip_position_m": self.joints_m[:, -1].tolist(),
            "joint_positions_m": self.joints_m.T.tolist(),
            "mass_matrix": self.mass_matrix.tolist(),
            "stiffness_matrix": self.stiffness_matrix.tolist(),
            **{k: v for k, v in self.frequencies.to_dict().items() if k != "theta"},
            "output": self.output,
            "outputs": list(self.outputs),
            "relative_degrees": list(self.relative_degrees),
        }


def beam_model(params: BeamParams) -> BeamModel:
    """The arm of ``params`` at its rest pose ``params.initial_pose``.

    Parameters
    ----------
    params : BeamParams
        The configuration.

    Returns
    -------
    BeamModel
    """
    arm = beam_arm(params)
    theta = np.asarray(params.initial_pose, float)
    q0 = np.zeros(arm.n_coordinates)
    q0[:arm.n_links] = theta
    output = params.output or "joint"
    lin = linearise(arm, theta)
    gain = output_matrix(arm, output) @ np.linalg.solve(lin.M, lin.D)
    regular = np.linalg.svd(gain, compute_uv=False).min() > 1e-12 * np.abs(gain).max()
    return BeamModel(params, arm.coordinates, q0, lin.M, lin.K,
                     arm.kinematics(q0)["joints"], frequencies(arm, theta),
                     tuple(f"y{i}" for i in range(1, arm.n_links + 1)), output,
                     (2 if regular else 0,) * arm.n_links)


def mechanism_text(star: AlphaStar) -> str:
    """How the minimum phase is lost just above α*, in words.

    Parameters
    ----------
    star : AlphaStar
        The result of :func:`zerodyn.analysis.beam.critical_alpha`.

    Returns
    -------
    str
    """
    above = np.asarray(star.zeros_above)
    if star.mechanism == "none":
        return "no zero enters the right half-plane in the scan"
    if star.mechanism == "infinity":
        return (f"a zero pair through infinity (C M^-1 D singular at alpha = "
                f"{star.alpha_infinity:.6g}), back as a real pair")
    if star.mechanism == "collision":
        w = float(np.abs(above).min()) if above.size else float("nan")
        return f"two imaginary pairs collide near {w:.4g} rad/s and leave the axis"
    return "a zero pair passes through the origin onto the real axis"


@dataclass(frozen=True, eq=False)
class RedefineStudy:
    """The output-redefinition study of a beam arm (:func:`redefine_study`).

    Attributes
    ----------
    alphas : ndarray, shape (p,)
        The scanned α.
    zeros : ndarray of complex, shape (p, z)
        The zeros of ``τ → y_α`` at each α (rad/s), padded with nan where fewer are
        finite (a pair at infinity).
    alpha_star : AlphaStar
        The critical α* of the arm as configured.
    by_modes : tuple of AlphaStar
        α* with 1, 2, …, ``max(modes)`` modes on every link.
    link : int or None
        The redefined link (None: every link's output).
    modes : tuple of int
        Modes per link as configured.
    alpha_range : (float, float)
    colliding_pairs : tuple of int
        For a collision at α*: the ranks (1 = lowest) of the two imaginary zero pairs
        that meet, counted by frequency just below α*; empty otherwise.
    """

    alphas: np.ndarray
    zeros: np.ndarray
    alpha_star: AlphaStar
    by_modes: tuple
    link: int | None
    modes: tuple
    alpha_range: tuple
    colliding_pairs: tuple = ()

    def right_half_plane(self) -> np.ndarray:
        """How many zeros lie in the open right half-plane at each α.

        Returns
        -------
        ndarray of int, shape (p,)
        """
        z = self.zeros
        scale = np.nanmax(np.abs(z)) if np.isfinite(z).any() else 1.0
        return np.sum(np.nan_to_num(z.real, nan=-1.0) > 1e-9 * scale, axis=1)

    def minimum_phase_intervals(self) -> list[tuple[float, float]]:
        """The runs of the scan with no zero in the open right half-plane, as
        ``(first α, last α)`` of each run (to the grid step: α* itself comes from the
        refined search). Above α* minimum phase may return: for De Luca & Siciliano's
        arm with both links redefined the quartet born at α* comes back to the
        imaginary axis near α = 0.81 (``control.zeros`` agrees).

        Returns
        -------
        list of (float, float)
        """
        ok = self.right_half_plane() == 0
        runs, start = [], None
        for a, good in zip(self.alphas, ok):
            if good and start is None:
                start = a
            if good:
                last = a
            elif start is not None:
                runs.append((float(start), float(last)))
                start = None
        if start is not None:
            runs.append((float(start), float(last)))
        return runs

    def to_dict(self) -> dict:
        """Plain values for JSON (zeros as ``real`` and ``imag`` lists, nan as null).

        Returns
        -------
        dict
        """
        star = self.alpha_star

        def row(s):
            return {"modes": s.modes[0] if len(set(s.modes)) == 1 else list(s.modes),
                    "alpha_star": s.alpha_star, "mechanism": s.mechanism,
                    "alpha_infinity": None if math.isnan(s.alpha_infinity)
                    else s.alpha_infinity, "description": mechanism_text(s)}

        def part(a):
            return [[None if math.isnan(v) else float(v) for v in r] for r in a]

        return {
            "modes": list(self.modes),
            "link": self.link,
            "alpha_range": list(self.alpha_range),
            "alpha_star": star.alpha_star,
            "mechanism": star.mechanism,
            "mechanism_description": mechanism_text(star),
            "colliding_pairs": list(self.colliding_pairs),
            "alpha_infinity": None if math.isnan(star.alpha_infinity) else star.alpha_infinity,
            "zeros_above_alpha_star": {"real": [float(z.real) for z in star.zeros_above],
                                       "imag": [float(z.imag) for z in star.zeros_above]},
            "alpha_star_by_modes": [row(s) for s in self.by_modes],
            "alphas": list(map(float, self.alphas)),
            "zeros": {"real": part(self.zeros.real), "imag": part(self.zeros.imag)},
            "right_half_plane_zeros": list(map(int, self.right_half_plane())),
            "minimum_phase_intervals": [list(r) for r in self.minimum_phase_intervals()],
        }


def redefine_study(params: BeamParams, *, link: int | None = None, alpha_min: float = -1.0,
                   alpha_max: float = 1.0, points: int = 201,
                   progress=None) -> RedefineStudy:
    """Zeros of the redefined outputs against α, α* and its convergence with modes.

    Parameters
    ----------
    params : BeamParams
        The arm, at its rest pose ``initial_pose``.
    link : int, optional
        Redefine only this link's output (1-based); default every link's.
    alpha_min, alpha_max : float, optional
        The scanned interval of α (default [−1, 1]).
    points : int, optional
        α values of the scan (≥ 2).
    progress : callable, optional
        ``progress(done, total, message)`` (:mod:`zerodyn.progress`).

    Returns
    -------
    RedefineStudy

    Notes
    -----
    α* itself comes from :func:`zerodyn.analysis.beam.critical_alpha` (a scan of
    [0, 4] refined by bisection to 1e-12), not from this grid; α* is independent of
    the hub inertias.
    """
    if not (math.isfinite(alpha_min) and math.isfinite(alpha_max) and alpha_min < alpha_max):
        raise InputError(f"alpha range [{alpha_min!r}, {alpha_max!r}] must be finite and "
                         "increasing")
    if isinstance(points, bool) or not isinstance(points, int) or points < 2:
        raise InputError(f"points = {points!r} must be an integer ≥ 2")
    link = _link(link, params.n_links)
    theta = np.asarray(params.initial_pose, float)
    total = 1000
    notify(progress, 0, total, "assumed modes")
    arm = beam_arm(params)
    alphas = np.linspace(alpha_min, alpha_max, points)
    rows = []
    for i, a in enumerate(alphas):
        rows.append(output_zeros(arm, float(a), theta=theta, link=link))
        notify(progress, 50 + round(350 * (i + 1) / points), total, "zeros against alpha")
    width = max(len(r) for r in rows)
    zeros = np.full((points, width), np.nan + 1j * np.nan)
    for i, r in enumerate(rows):
        zeros[i, :len(r)] = r
    notify(progress, 400, total, "alpha*")
    star = critical_alpha(arm, link=link, theta=theta)
    kmax = max(params.modes)
    by_modes = []
    for k in range(1, kmax + 1):
        sub = stage(progress, 450 + 550 * (k - 1) // kmax, 450 + 550 * k // kmax, total,
                    f"alpha* with {k} mode{'s' if k > 1 else ''} per link")
        notify(sub, 0, 1)
        same = params.modes == (k,) * params.n_links      # the configured arm itself
        by_modes.append(star if same else critical_alpha(beam_arm(params, modes=k),
                                                         link=link, theta=theta))
        notify(sub, 1, 1)
    return RedefineStudy(alphas, zeros, star, tuple(by_modes), link, params.modes,
                         (float(alpha_min), float(alpha_max)),
                         _colliding_pairs(arm, star, theta, link))


def _colliding_pairs(arm, star: AlphaStar, theta, link) -> tuple:
    """Ranks of the two imaginary pairs nearest the collision, just below α*."""
    if star.mechanism != "collision" or not star.zeros_above.size:
        return ()
    w = float(np.abs(star.zeros_above).min())
    below = output_zeros(arm, star.alpha_star * (1 - 1e-6), theta=theta, link=link)
    freqs = np.sort(below.imag[below.imag > 0])
    nearest = np.argsort(np.abs(freqs - w))[:2]
    return tuple(sorted(int(i) + 1 for i in nearest))


@dataclass(frozen=True, eq=False)
class OutputPoles:
    """Zero-dynamics poles of a beam arm's output at rest, from the engine.

    Attributes
    ----------
    output : str
        The choice (``"joint"``, ``"tip"``, ``"alpha=A"``).
    alpha : float
    link : int or None
    poles : ndarray of complex, shape (2N − 2n,)
        The engine's zeros at the rest pose: the poles of the linearised zero
        dynamics (rad/s and 1/s).
    route : str
        The engine's route (``"zero_dynamics"`` where the relative degree is defined).
    relative_degrees : tuple of int
    max_real_part : float, 1/s
        As computed: on the imaginary axis (an undamped arm's minimum-phase output)
        it is rounding, within ``error_bound``.
    error_bound : float, 1/s
        The largest of the engine's error bounds of the poles and 1e-9 of the
        largest pole: a pole whose real part is within it counts as on the axis.
    threshold : float, 1/s
        ε = 1/(10 t_end) (:func:`zerodyn.analysis.stability.growth_threshold`).
    verdict : str
        ``stable``, ``marginal`` or ``unstable`` (:func:`zerodyn.analysis.stability.verdict`).
    minimum_phase : bool
        No pole in the open right half-plane (beyond the engine's error bounds).
    t_end : float, s
    """

    output: str
    alpha: float
    link: int | None
    poles: np.ndarray
    route: str
    relative_degrees: tuple
    max_real_part: float
    error_bound: float
    threshold: float
    verdict: str
    minimum_phase: bool
    t_end: float

    def to_dict(self) -> dict:
        """Plain values for JSON.

        Returns
        -------
        dict
        """
        return {"output": self.output, "alpha": self.alpha, "link": self.link,
                "where": "at rest (the initial pose); along the task needs the closed loop "
                         "of a beam arm, not built yet",
                "engine": "MechanicalSystem", "route": self.route,
                "relative_degrees": list(self.relative_degrees),
                "poles_at_rest": {"real": [float(p.real) for p in self.poles],
                                  "imag": [float(p.imag) for p in self.poles]},
                "max_real_part": self.max_real_part, "error_bound": self.error_bound,
                "growth_threshold_per_s": self.threshold, "t_end_s": self.t_end,
                "minimum_phase": self.minimum_phase, "verdict": self.verdict}


def output_poles_at_rest(params: BeamParams, output=None, *, link: int | None = None
                         ) -> OutputPoles:
    """The zero-dynamics poles of ``output`` at the rest pose, from the engine.

    The engine (:class:`~zerodyn.symbolic.mechanical.MechanicalSystem`) is given
    ``B(q0) q̈ + K q = D τ`` with ``y = C q``: the arm linearised at its rest pose
    q0. That is exact for the zeros at rest: the Coriolis terms are quadratic in q̇,
    and the pose dependence of B multiplies ``K q − D τ``, which vanishes at rest,
    so neither enters the linearisation there. (The full symbolic model of a two-link
    arm takes minutes to build in the engine; along a task it will be needed.)

    Parameters
    ----------
    params : BeamParams
        The configuration, at its rest pose ``initial_pose``.
    output : str or float, optional
        ``"joint"``, ``"tip"``, ``"alpha=A"`` or α (default: the config's
        ``[task] output``, else ``"joint"``).
    link : int, optional
        Redefine only this link's output.

    Returns
    -------
    OutputPoles
    """
    import sympy as sp

    from zerodyn.analysis.stability import growth_threshold, verdict
    from zerodyn.symbolic.mechanical import MechanicalSystem

    output = output if output is not None else (params.output or "joint")
    alpha = output_alpha(output)
    link = _link(link, params.n_links)
    arm = beam_arm(params)
    lin = linearise(arm, params.initial_pose)
    N = arm.n_coordinates
    q = sp.symbols(list(arm.coordinates), real=True)
    qd = sp.symbols([f"{c}_d" for c in arm.coordinates], real=True)
    C = output_matrix(arm, alpha, link=link)
    qv = sp.Matrix(q)
    y = [sum((sp.Float(C[i, j]) * q[j] for j in range(N) if C[i, j]), sp.Integer(0))
         for i in range(arm.n_links)]
    system = MechanicalSystem(sp.Matrix(lin.M), sp.Matrix(lin.K) * qv, sp.Matrix(lin.D),
                              q, y, velocities=qd, name="beam arm at rest")
    x0 = np.zeros(2 * N)
    x0[:arm.n_links] = params.initial_pose
    pz = system.zeros(x0)
    poles = np.asarray(pz.zeros, complex)
    scale = float(np.abs(poles).max()) if poles.size else 1.0
    bound = max(float(np.max(pz.error_bounds)) if poles.size else 0.0, 1e-9 * scale)
    rate = float(poles.real.max()) if poles.size else -math.inf
    eps = growth_threshold(params.t_end)
    return OutputPoles(str(output), alpha, link, poles, pz.route,
                       tuple(pz.relative_degree.orders), rate, bound, eps, verdict(rate, eps),
                       bool(rate <= bound), params.t_end)
