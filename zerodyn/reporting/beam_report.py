"""Console text and figures of the studies of an arm of beam links.

The computations are :mod:`zerodyn.analysis.beam_study`'s; this room only words and
draws their ``to_dict()`` (text) or result objects (figures). The figure functions
take an optional ``ax`` and return what they drew (compute, then plot).
"""

from __future__ import annotations

import numpy as np

from zerodyn.reporting.figures import new_figure, save_figure

__all__ = ["model_lines", "redefine_lines", "poles_lines", "plot_zeros_against_alpha",
           "save_redefine_figure"]


def _freqs(values, unit="rad/s") -> str:
    return ", ".join(f"{v:.6g}" for v in values) + f" {unit}"


def model_lines(d: dict) -> list[str]:
    """``zerodyn model`` for a beam arm, from :meth:`BeamModel.to_dict`.

    Parameters
    ----------
    d : dict
        The result's ``to_dict()``.

    Returns
    -------
    list of str
    """
    n = len(d["modes"])
    lines = [f"zerodyn model: {n}-link arm of Euler-Bernoulli beams (assumed modes "
             f"{', '.join(map(str, d['modes']))} per link; De Luca & Siciliano's closed-form "
             "Lagrangian)",
             "  rest pose theta = " + " ".join(f"{v:+.6f}" for v in
                                              d["parameters"]["initial_pose"]) + " rad",
             "  tip position    = ({:.6f}, {:.6f}) m".format(*d["tip_position_m"])]
    for i, f in enumerate(d["link_mode_frequencies_rad_s"], start=1):
        lines.append(f"  link {i} clamped with its tip load : {_freqs(f)} ("
                     + ", ".join(f"{w / (2 * np.pi):.5g}" for w in f) + " Hz)")
    lines.append(f"  whole arm, joints locked (natural) : {_freqs(d['natural_frequencies_rad_s'])}")
    lines.append(f"  whole arm, zero torque (free)      : {_freqs(d['free_frequencies_rad_s'])}")
    lines.append(f"  output {d['output']} (relative degree): "
                 + ", ".join(f"{o} ({r})" for o, r in zip(d["outputs"], d["relative_degrees"])))
    for title, key in (("M(q0)", "mass_matrix"), ("K", "stiffness_matrix")):
        lines.append(f"  {title} [{' '.join(d['coordinates'])}]:")
        lines += ["    " + " ".join(f"{v:11.4e}" for v in row) for row in d[key]]
    lines.append("  links:")
    for i, lk in enumerate(d["parameters"]["links"], start=1):
        lines.append(f"    {i}: " + ", ".join(f"{k} = {v:g}" for k, v in lk.items()
                                              if k != "kind"))
    return lines


def redefine_lines(d: dict) -> list[str]:
    """``zerodyn redefine``, from :meth:`RedefineStudy.to_dict`.

    Parameters
    ----------
    d : dict
        The result's ``to_dict()``.

    Returns
    -------
    list of str
    """
    which = f"link {d['link']}'s output" if d["link"] else "every link's output"
    lo, hi = d["alpha_range"]
    lines = [f"zerodyn redefine: y = theta + alpha w(l)/l ({which}; modes "
             f"{', '.join(map(str, d['modes']))} per link)",
             f"  alpha* = {d['alpha_star']:.6f}: minimum phase for 0 <= alpha <= alpha*",
             f"  above alpha*: {d['mechanism_description']}"]
    if d["colliding_pairs"]:
        a, b = d["colliding_pairs"]
        lines.append(f"  colliding: imaginary zero pairs {a} and {b} (1 = lowest frequency)")
    if d["alpha_infinity"] is not None and d["mechanism"] != "infinity":
        lines.append(f"  a zero pair passes through infinity at alpha = "
                     f"{d['alpha_infinity']:.6g} (C M^-1 D singular)")
    alphas = np.asarray(d["alphas"])
    step = (hi - lo) / max(len(alphas) - 1, 1)
    runs = ", ".join(f"[{a:.4g}, {b:.4g}]" for a, b in d["minimum_phase_intervals"])
    lines.append(f"  scan of [{lo:g}, {hi:g}] (step {step:.3g}): minimum phase for alpha in "
                 + (runs or "none of it"))
    lines.append("  alpha* against the number of modes per link:")
    lines.append(f"    {'modes':>5s}  {'alpha*':>9s}  how it is lost")
    for r in d["alpha_star_by_modes"]:
        lines.append(f"    {str(r['modes']):>5s}  {r['alpha_star']:9.6f}  {r['description']}")
    if d.get("plot"):
        lines.append(f"  plot: {d['plot']}")
    return lines


def poles_lines(d: dict) -> list[str]:
    """``zerodyn poles --output`` for a beam arm, from :meth:`OutputPoles.to_dict`.

    Parameters
    ----------
    d : dict
        The result's ``to_dict()``.

    Returns
    -------
    list of str
    """
    which = f" (link {d['link']} only)" if d["link"] else ""
    poles = sorted(zip(d["poles_at_rest"]["real"], d["poles_at_rest"]["imag"]),
                   key=lambda p: (abs(complex(*p)), p[1]))
    tol = d["error_bound"]
    shown = []
    for re_, im in poles:
        if im < -tol:                           # the conjugate of a pole shown
            continue
        if im > tol:
            shown.append(f"±{im:.6g}j" if abs(re_) <= tol else f"{re_:+.6g}±{im:.6g}j")
            continue
        mirrored = abs(re_) > tol and any(abs(r + re_) <= tol and abs(i) <= tol
                                          for r, i in poles)
        if mirrored and re_ < 0:                # a real pair ±σ is shown once
            continue
        shown.append(f"±{abs(re_):.6g}" if mirrored else f"{re_:+.6g}")
    return [f"zerodyn poles: zero dynamics of the output {d['output']} (alpha = "
            f"{d['alpha']:g}){which} at rest, through the engine (route {d['route']}, "
            f"relative degrees {', '.join(map(str, d['relative_degrees']))})",
            "  poles at rest: " + (", ".join(shown) or "none")
            + " (real parts 1/s, imaginary parts rad/s)",
            f"  largest real part: {d['max_real_part']:+.3g} 1/s (poles within "
            f"{d['error_bound']:.2g} of the imaginary axis count as on it)",
            f"  verdict: {d['verdict']} (threshold ±{d['growth_threshold_per_s']:g} 1/s "
            f"= 1/(10 t_end)); {'minimum' if d['minimum_phase'] else 'non-minimum'} phase",
            "  along the task: needs the closed loop of a beam arm (not built yet)"]


def plot_zeros_against_alpha(study, ax=None):
    """The zeros of ``y_α`` against α: frequencies |Im z| of the zeros (dots), the
    real parts of zeros off the imaginary axis (crosses, right half-plane), α* and
    the α of a zero at infinity.

    Parameters
    ----------
    study : zerodyn.analysis.beam_study.RedefineStudy
        The output-redefinition study.
    ax : sequence of two Axes, optional
        Where to draw (default: a new figure of two panels).

    Returns
    -------
    (Axes, Axes)
        The frequency panel and the real-part panel.
    """
    if ax is None:
        fig = new_figure(figsize=(8, 6.5))
        grid = fig.add_gridspec(2, 1, height_ratios=(2, 1))
        top = fig.add_subplot(grid[0])
        ax = (top, fig.add_subplot(grid[1], sharex=top))
    top, bottom = ax
    z = study.zeros
    a = np.repeat(study.alphas[:, None], z.shape[1], axis=1)
    scale = np.nanmax(np.abs(z))
    on_axis = np.abs(z.real) <= 1e-9 * scale
    upper = z.imag > 0
    sel = on_axis & upper
    top.plot(a[sel], z.imag[sel], ".", ms=2.5, color="C0", label="imaginary pair ±jω")
    off = ~on_axis & (z.real > 0) & (z.imag >= 0)
    top.plot(a[off & (z.imag > 1e-9 * scale)], z.imag[off & (z.imag > 1e-9 * scale)],
             ".", ms=2.5, color="C3", label="|Im| of a complex quartet")
    bottom.plot(a[off], z.real[off], "x", ms=3, color="C3", label="Re z > 0")
    star = study.alpha_star
    for axis in ax:
        axis.axvline(star.alpha_star, color="k", lw=0.8, ls="--")
        if np.isfinite(star.alpha_infinity) and study.alphas[0] <= star.alpha_infinity \
                <= study.alphas[-1]:
            axis.axvline(star.alpha_infinity, color="C2", lw=0.8, ls=":")
        axis.grid(True, alpha=0.3)
    top.set_yscale("log")
    top.set_ylabel("|Im z| [rad/s]")
    top.set_title(f"zeros of y = θ + α w(l)/l; α* = {star.alpha_star:.6f} (dashed)")
    top.legend(loc="upper left", fontsize=8)
    bottom.set_ylabel("Re z [1/s] (right half-plane)")
    bottom.set_xlabel("α")
    return top, bottom


def save_redefine_figure(study, path) -> str:
    """Write :func:`plot_zeros_against_alpha` of ``study`` to ``path``.

    Parameters
    ----------
    study : zerodyn.analysis.beam_study.RedefineStudy
        The output-redefinition study.
    path : str or Path
        .png, .pdf or .svg.

    Returns
    -------
    str
        ``path``.
    """
    top, _ = plot_zeros_against_alpha(study)
    return save_figure(top.figure, path)
