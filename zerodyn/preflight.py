"""Checks made before a run starts: is the task feasible, is the run of a sane size.

A task is refused up front, with :class:`~zerodyn.errors.InfeasibleTaskError` naming
the time and the cause, when

* the desired normal force is negative somewhere: the environment of
  :mod:`zerodyn.plant` can only push (f_F ≥ 0);
* the constraint does not pass through the start pose, or its along-surface origin
  does not match it: the tip of the start pose must satisfy p = 0 and
  s = y_Pd(0) (within :data:`START_TOLERANCE`);
* the desired tip path leaves the workspace or comes within :data:`SINGULAR_MARGIN`
  of its boundary, where the arm is stretched straight or folded back (a singular
  configuration);
* a link is too soft for the task's force: its static deflection under the largest
  desired force leaves the small-deflection range of the spring-mass model
  (:func:`static_deflection`, :data:`SMALL_DEFLECTION`).

Small deflections
-----------------
Eqs (1)–(4) model each link as a linear (Euler–Bernoulli) beam whose tip moves by δ
across the link and turns by φ; they neglect terms of relative size (δ/l)²/2 and
φ²/2. Held at the start pose with the joints locked, the elastic coordinates e = (δ,
φ) carry the largest desired contact force F along the constraint's normal as
K_ee e = J_eᵀ F. A link with |δᵢ| > :data:`SMALL_DEFLECTION` lᵢ or |φᵢ| >
:data:`SMALL_DEFLECTION` rad is refused: the neglected terms exceed 3 % there, and
the normal-form inverse of the zero-dynamics analysis then has solutions far apart
(a link of EI₁ = 1e-3 N m² on the paper's arm needs δ₁ ≈ 1.7 · 10³ l₁, and which
solution the Newton search follows from one grid point to the next depends on the
grid: the verdict changed with ``--points``). The paper's arm is at δ₂ = 0.030 l₂.

Reach bound
-----------
For a planar chain of links of lengths l₁ … lₙ (the links undeflected), the tip
reaches exactly the annulus

    max(0, 2·max lᵢ − Σ lᵢ) ≤ |r| ≤ Σ lᵢ

about the base, and the arm is singular on both circles (all links aligned, or the
longest folded back against the others). The path is checked on a dense grid of
:data:`DENSE_SAMPLES` times; for a straight-line constraint the distance of the
segment between two samples is bounded analytically too (its nearest point to the
base), so a path that crosses the inner circle between samples is still caught.

Sizes
-----
:func:`estimate_run` gives a rough time and memory of a zero-dynamics study, a
simulation, a report or a sweep from costs measured on a two-core machine for the
paper's arm (about 0.15 s per study plus 0.6 ms and 4 kB per grid point, 10 µs and
1.2 kB per controller sample; a study grows as (n/2)², a simulation as (n/2)⁴ with the
number of links n);
:meth:`RunEstimate.check` refuses a run estimated above :data:`TIME_LIMIT_S` or
:data:`MEMORY_LIMIT_BYTES` unless it is explicitly allowed, and any run that needs
more memory than the machine has.

Aliasing
--------
:func:`modes_above_nyquist` lists the oscillation frequencies above π/T, which a
controller sampled every T cannot resolve: then the sampled-data analysis and the
simulation are dominated by aliasing.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from zerodyn.errors import InfeasibleTaskError, SizeLimitError

__all__ = ["reach_bounds", "check_task", "contact_loss_time", "modes_above_nyquist",
           "RunEstimate", "estimate_run", "estimate_build", "static_deflection",
           "DENSE_SAMPLES", "SINGULAR_MARGIN", "SMALL_DEFLECTION", "START_TOLERANCE",
           "TIME_LIMIT_S", "MEMORY_LIMIT_BYTES"]

#: Times at which the desired path and force are checked.
DENSE_SAMPLES = 4001
#: Closest approach (fraction of Σ lᵢ) to the reach boundary that is accepted.
SINGULAR_MARGIN = 0.01
#: Largest static deflection accepted: |δᵢ| / lᵢ and |φᵢ| (rad) (see "Small
#: deflections" above).
SMALL_DEFLECTION = 0.25
#: Largest mismatch between the start pose and the task's start, m.
START_TOLERANCE = 1e-6
#: A run estimated longer than this needs an explicit go-ahead, s.
TIME_LIMIT_S = 1800.0
#: A run estimated to need more memory than this needs an explicit go-ahead, bytes.
MEMORY_LIMIT_BYTES = 2e9

# costs per unit measured on a two-core machine, paper's arm, warm cache, with a
# margin of about 1.5 for a loaded machine (see the module docstring): a study of
# 41 / 201 / 401 points took 0.14 / 0.23 / 0.22 s, the 2001-sample task 0.012 s
_STUDY_S_PER_POINT, _STUDY_BYTES_PER_POINT, _STUDY_FIXED_S = 6e-4, 4e3, 0.15
_SIM_S_PER_SAMPLE, _SIM_BYTES_PER_SAMPLE = 1e-5, 1.2e3
_CASE_RECORD_BYTES = 2e3


# ------------------------------------------------------------------------ reach
def reach_bounds(lengths) -> tuple[float, float]:
    """(inner, outer) radius of the workspace of a planar chain of links, m.

    Parameters
    ----------
    lengths : sequence of float, shape (n,), m
        The link lengths.

    Returns
    -------
    (float, float)
        ``max(0, 2·max lᵢ − Σ lᵢ)`` and ``Σ lᵢ``.
    """
    lengths = [float(v) for v in lengths]
    total = sum(lengths)
    return max(0.0, 2.0 * max(lengths) - total), total


def _link_lengths(params) -> list[float]:
    """The link lengths of ``params`` (:attr:`zerodyn.params.Params.links`), m."""
    return [float(link.l) for link in params.links]


def _fmt_t(t: float) -> str:
    return f"t = {t:.4g} s"


def _on_constraint(constraint, targets, r_start):
    """Tip points r(t) on the constraint with s(r) = target, by Newton from the
    previous point (for a line, one step is exact)."""
    targets = np.asarray(targets, float)
    if constraint.is_line:
        E = constraint.E(r_start)
        r_on = r_start - np.linalg.solve(E, [constraint.s(r_start), constraint.p(r_start)])
        along = np.linalg.solve(E, [1.0, 0.0])
        return r_on + targets[:, None] * along, len(targets)
    points = np.empty((len(targets), 2))
    r = np.asarray(r_start, float).copy()
    for i, target in enumerate(targets):
        for _ in range(20):
            res = np.array([constraint.s(r) - target, constraint.p(r)])
            if np.max(np.abs(res)) < 1e-12 * (1.0 + abs(target)):
                break
            r = r - np.linalg.solve(constraint.E(r), res)
        else:
            return points[:i], i
        points[i] = r
    return points, len(targets)


def static_deflection(arm, force) -> tuple[np.ndarray, np.ndarray]:
    """The elastic coordinates holding a tip force at the start pose, joints locked.

    Parameters
    ----------
    arm : ArmModel
        Supplies K, the Jacobian and the start pose ``arm.x0``.
    force : array_like, shape (2,), N
        The force on the tip.

    Returns
    -------
    delta : ndarray, shape (n,), m
    phi : ndarray, shape (n,), rad
        The solution e = (δ, φ) of K_ee e = J_eᵀ F (see the module docstring).
    """
    e = arm.coordinates["elastic"]
    J = arm.jacobian(arm.x0)
    x = np.linalg.solve(arm.K[np.ix_(e, e)], J[:, e].T @ np.asarray(force, float))
    n = arm.n_links
    return x[:n], x[n:]


def _check_deflection(arm, force_max: float, normal) -> None:
    delta, phi = static_deflection(arm, force_max * np.asarray(normal, float))
    lengths = np.array(_link_lengths(arm.params))
    ratio = np.maximum(np.abs(delta) / lengths, np.abs(phi))
    bad = np.flatnonzero(~(ratio <= SMALL_DEFLECTION))
    if bad.size:
        names = ", ".join(
            f"link {i + 1} (EI{i + 1} = {arm.params.links[i].EI:g} N m^2: delta{i + 1} = "
            f"{abs(delta[i]) / lengths[i]:.3g} l{i + 1}, phi{i + 1} = {abs(phi[i]):.3g} rad)"
            for i in bad)
        raise InfeasibleTaskError(
            f"arm: too soft for the task's force: held at the start pose under the "
            f"largest desired force ({force_max:.4g} N), {names}; the spring-mass model "
            f"is for small deflections (|delta_i| <= {SMALL_DEFLECTION:g} l_i, |phi_i| <= "
            f"{SMALL_DEFLECTION:g} rad): stiffen the link or lower the force")


def check_task(arm, *, position, force, constraint, t_end: float,
               samples: int = DENSE_SAMPLES) -> None:
    """Refuse a task that cannot be carried out (see the module docstring).

    Parameters
    ----------
    arm : ArmModel
        Supplies the link lengths and the start pose ``arm.x0``.
    position, force : Trajectory
        Desired y_Pd(t) along the surface (m) and f_Fd(t) along the normal (N).
    constraint : Constraint
        The surface the tip moves along.
    t_end : float, s
        Duration of the task.
    samples : int
        Times of the dense grid over [0, t_end].

    Raises
    ------
    InfeasibleTaskError
        Naming the time and the cause.
    """
    times = np.linspace(0.0, float(t_end), int(samples))
    f = force.evaluate(times, 0)[0]
    bad = np.flatnonzero(f < -1e-9 * max(1.0, float(np.max(np.abs(f)))))
    if bad.size:
        i = int(np.argmin(f))
        raise InfeasibleTaskError(
            f"force: the desired normal force is negative from {_fmt_t(times[bad[0]])} "
            f"(f_Fd = {f[i]:.4g} N at {_fmt_t(times[i])}); the environment can only "
            "push (f_F >= 0)")
    tip0 = np.asarray(arm.tip_position(arm.x0), float)
    E0 = np.asarray(constraint.E(tip0), float)
    _check_deflection(arm, float(np.max(f)), E0[1] / np.linalg.norm(E0[1]))
    y = position.evaluate(times, 0)[0]
    s0, p0 = constraint.s(tip0), constraint.p(tip0)
    if abs(p0) > START_TOLERANCE:
        raise InfeasibleTaskError(
            f"constraint: {constraint.description} does not pass through the start "
            f"pose's tip ({tip0[0]:.6g}, {tip0[1]:.6g}) m (p = {p0:.4g} m at t = 0; the "
            "start pose puts the tip on y = surface_y)")
    if abs(s0 - y[0]) > START_TOLERANCE:
        raise InfeasibleTaskError(
            f"constraint: the start pose's tip ({tip0[0]:.6g}, {tip0[1]:.6g}) m is at "
            f"s = {s0:.6g} m along {constraint.description}, but the desired position "
            f"starts at y_Pd(0) = {y[0]:.6g} m (mismatch {s0 - y[0]:+.4g} m): the "
            "constraint's along-surface origin does not match the start pose")
    inner, outer = reach_bounds(_link_lengths(arm.params))
    margin = SINGULAR_MARGIN * outer
    points, n_ok = _on_constraint(constraint, y, tip0)
    if n_ok < len(y):
        raise InfeasibleTaskError(
            f"position: the desired position y_Pd = {y[n_ok]:.4g} m at "
            f"{_fmt_t(times[n_ok])} is not a point of {constraint.description}")
    radius = np.hypot(points[:, 0], points[:, 1])
    seg_min = radius.copy()
    if constraint.is_line and len(points) > 1:
        # nearest point of each segment between samples to the base (analytic)
        a, b = points[:-1], points[1:]
        d = b - a
        dd = np.einsum("ij,ij->i", d, d)
        u = np.clip(np.where(dd > 0, -np.einsum("ij,ij->i", a, d) / np.where(dd > 0, dd, 1),
                             0.0), 0.0, 1.0)
        seg_min[:-1] = np.minimum(radius[:-1], np.hypot(*(a + u[:, None] * d).T))
    out = np.flatnonzero(radius > outer - margin)
    inside = np.flatnonzero(seg_min < inner + margin)
    if out.size and (not inside.size or out[0] <= inside[0]):
        k = int(np.argmax(radius))
        what = ("leaves the workspace" if radius[k] > outer else
                "comes within the singular margin of the workspace boundary")
        raise InfeasibleTaskError(
            f"position: the desired tip path {what} from {_fmt_t(times[out[0]])}: it "
            f"reaches {radius[k]:.4f} m from the base at {_fmt_t(times[k])}, the outer "
            f"reach is {outer:.4g} m = sum of the link lengths (the arm stretched "
            f"straight is singular; margin {margin:.3g} m)")
    if inside.size:
        k = int(np.argmin(seg_min))
        what = ("leaves the workspace" if seg_min[k] < inner else
                "comes within the singular margin of the workspace boundary")
        raise InfeasibleTaskError(
            f"position: the desired tip path {what} from {_fmt_t(times[inside[0]])}: "
            f"it passes {seg_min[k]:.4f} m from the base near {_fmt_t(times[k])}, the "
            f"inner reach is {inner:.4g} m = max(0, 2 max l_i - sum l_i) (the arm folded "
            f"back is singular; margin {margin:.3g} m)")


# ---------------------------------------------------------------- after the run
def contact_loss_time(time, normal_force, force_desired) -> float | None:
    """First sample time at which the contact, once made, is lost (f_F ≤ 0), s.

    "Made" means f_F above 1 % of the largest desired force. None if the contact is
    never lost.

    Parameters
    ----------
    time, normal_force, force_desired : ndarray, shape (N,)
        s, N, N.

    Returns
    -------
    float or None
        s.
    """
    fF = np.asarray(normal_force, float)
    level = 0.01 * float(np.max(np.abs(force_desired))) if len(fF) else 0.0
    made = np.flatnonzero(fF > level)
    if len(made) == 0:
        return None
    lost = np.flatnonzero(fF[made[0]:] <= 0.0)
    return float(time[made[0] + lost[0]]) if len(lost) else None


def modes_above_nyquist(frequencies, period: float) -> list[float]:
    """The distinct frequencies (rad/s, ascending; equal within 1e-6 relative counted
    once) above the Nyquist frequency π/T of sampling period T.

    Parameters
    ----------
    frequencies : array_like
        rad/s, any shape; non-finite values are ignored.
    period : float
        The sampling period T, s.

    Returns
    -------
    list of float
        rad/s.
    """
    limit = math.pi / float(period)
    out: list[float] = []
    for w in sorted(float(w) for w in np.ravel(frequencies)
                    if math.isfinite(w) and w > limit):
        if not out or w - out[-1] > 1e-6 * w:
            out.append(w)
    return out


# ------------------------------------------------------------------------ sizes
@dataclass(frozen=True)
class RunEstimate:
    """A rough estimate of a run's cost.

    Attributes
    ----------
    what : str
        The run, e.g. ``'poles --points 100000'``.
    seconds : float, s
    bytes : float
        Peak memory of the results kept.
    """

    what: str
    seconds: float
    bytes: float

    def describe(self) -> str:
        """The estimate in words.

        Returns
        -------
        str
            ``"about 3 min and 40 MB"``.
        """
        s = self.seconds
        t = (f"{s:.0f} s" if s < 120 else f"{s / 60:.0f} min" if s < 7200 else
             f"{s / 3600:.1f} h" if s < 172800 else f"{s / 86400:.0f} days")
        b = self.bytes
        m = f"{b / 1e6:.0f} MB" if b < 1e9 else f"{b / 1e9:.1f} GB"
        return f"about {t} and {m}"

    def check(self, *, allowed: bool, flag: str = "--allow-large") -> None:
        """Refuse the run if it is over the limits and not ``allowed``, or if it needs
        more memory than the machine has.

        Parameters
        ----------
        allowed : bool
            The user allowed a large run (``flag`` was given).
        flag : str
            The option that allows it, for the message.

        Raises
        ------
        SizeLimitError
        """
        total = _physical_memory()
        if total is not None and self.bytes > 0.8 * total:
            raise SizeLimitError(f"{self.what}: would need {self.describe()}, more than "
                                 f"this machine's memory ({total / 1e9:.1f} GB)")
        if allowed:
            return
        if self.seconds > TIME_LIMIT_S or self.bytes > MEMORY_LIMIT_BYTES:
            raise SizeLimitError(
                f"{self.what}: would take {self.describe()} (limits without {flag}: "
                f"{TIME_LIMIT_S / 60:.0f} min, {MEMORY_LIMIT_BYTES / 1e9:.0f} GB); pass "
                f"{flag} to run it anyway")


def _physical_memory() -> float | None:
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return None


def estimate_run(what: str, *, points: int = 0, studies: int = 1, samples: int = 0,
                 simulations: int = 1, cases: int = 1, workers: int = 1,
                 n_links: int = 2) -> RunEstimate:
    """Estimate of a run made of zero-dynamics studies and simulations.

    Parameters
    ----------
    what : str
        For messages.
    points : int
        Grid points of each study (0: no study).
    studies : int
        Studies per case.
    samples : int
        Controller samples of each simulation (0: no simulation).
    simulations : int
        Simulations per case.
    cases : int
        Cases (a sweep), run ``workers`` at a time.
    workers : int
        Cases run at the same time.
    n_links : int
        Links of the arm: the costs are measured on the paper's 2-link arm and grow
        as (n/2)² for a study and (n/2)⁴ for a simulation (the generated kernels grow
        faster than the state).

    Returns
    -------
    RunEstimate
        The estimated wall time (s) and memory (bytes).
    """
    study_scale, sim_scale = (n_links / 2) ** 2, (n_links / 2) ** 4
    per_case_s = (studies * study_scale * (_STUDY_FIXED_S + _STUDY_S_PER_POINT * points)
                  if points else 0.0)
    per_case_s += simulations * sim_scale * _SIM_S_PER_SAMPLE * samples
    per_case_b = max(studies * _STUDY_BYTES_PER_POINT * points,
                     _SIM_BYTES_PER_SAMPLE * samples)
    seconds = per_case_s * math.ceil(cases / max(1, workers))
    memory = per_case_b * min(cases, max(1, workers)) + _CASE_RECORD_BYTES * cases
    return RunEstimate(what, seconds, memory)


def estimate_build(n_links: int) -> RunEstimate:
    """Estimate of the cold build of the compiled model of an n-link arm (derivation,
    C, compiler, self-check), from the cost model of
    :func:`zerodyn.symbolic.kernels.build_cost` (measured on a two-core machine).

    Parameters
    ----------
    n_links : int
        Number of links.

    Returns
    -------
    RunEstimate
        Wall time (s) and peak memory (bytes) of the build.
    """
    from zerodyn.symbolic.kernels import build_cost

    seconds, peak = build_cost(n_links)
    return RunEstimate(f"building the compiled model of a {n_links}-link arm", seconds, peak)
