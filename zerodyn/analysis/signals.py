"""Signals of a run: its dominant oscillation, exponential modes, loss of contact.

* :func:`dominant_oscillation` — frequency and exponential growth rate of the
  oscillation in an error signal over about a second (FFT and Hilbert envelope);
* :func:`exponential_modes` — the same for the short linear phase before a
  divergence (matrix pencil);
* :func:`contact_loss_time` — when the contact, once made, is first lost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Oscillation", "dominant_oscillation", "exponential_modes", "contact_loss_time"]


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
    signal band-passed to [ω/1.3, 1.3ω] (2nd-order Butterworth, zero phase). The
    filter, its forward-backward pass and the analytic signal follow
    ``scipy.signal``'s ``butter(..., output="sos")``, ``sosfiltfilt`` and ``hilbert``
    step for step, in numpy (importing ``scipy.signal`` costs more than the analysis).

    Meant for windows of about a second, where the spectrum resolves the peak (the
    Hann main lobe is ±4π/L wide). For the short linear phase before a divergence use
    :func:`exponential_modes`.

    Parameters
    ----------
    time : array_like, shape (N,), s
        Evenly spaced sample times.
    signal : array_like, shape (N,)
        The signal (any unit; non-finite samples are dropped).
    window : float, s
        Analyse the last ``window`` seconds of the record.
    span : (float, float), optional, s
        Analyse this time span instead of the last ``window`` seconds.
    min_frequency : float, rad/s
        The spectral peak is sought above this frequency (below it: the trend).
    detrend_degree : int
        Degree of the least-squares polynomial removed first.

    Returns
    -------
    Oscillation
        NaN fields when the window is too short or the signal is flat.
    """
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
        sos = _butter_bandpass(lo / nyquist, hi / nyquist)
        env = np.abs(_analytic(_sosfiltfilt(sos, x)))
        k0, k1 = int(0.1 * len(x)), int(0.9 * len(x))
        seg_t, seg_e = t[k0:k1], env[k0:k1]
        ok = seg_e > 0
        if ok.sum() >= 4:
            growth = float(np.polyfit(seg_t[ok], np.log(seg_e[ok]), 1)[0])
    return Oscillation(w, growth, amplitude, span)


def _butter_bandpass(low: float, high: float) -> np.ndarray:
    """Second-order sections of the 2nd-order digital Butterworth band-pass with band
    edges ``low < high`` (fractions of the Nyquist frequency): the analog prototype,
    pre-warped, shifted to the band and mapped by the bilinear transform, as
    ``scipy.signal.butter(2, [low, high], btype="band", output="sos")`` builds it.

    Returns
    -------
    numpy.ndarray, shape (2, 6)
        Rows ``[b0, b1, b2, 1, a1, a2]``: each section has one pole pair and a
        double zero at z = 1 or z = −1; the gain is in the first.
    """
    prototype = -np.exp(1j * np.pi * np.array([-1.0, 1.0]) / 4)    # buttap(2)
    warped = 4.0 * np.tan(np.pi * np.array([low, high]) / 2)       # fs = 2
    bw, wo = warped[1] - warped[0], math.sqrt(warped[0] * warped[1])
    p = prototype * bw / 2
    root = np.sqrt(p * p - wo * wo)
    p = np.concatenate([p + root, p - root])                       # lp2bp_zpk
    gain = bw**2 * np.real(4.0**2 / np.prod(4.0 - p))             # bilinear_zpk
    pz = (4.0 + p) / (4.0 - p)
    # zpk2sos's "nearest" pairing: the pole pair nearest the unit circle is the last
    # section and takes the double zero (z = 1 or z = -1) nearest to it
    near, far = sorted(pz[np.imag(pz) > 0], key=abs)[::-1]
    zero = 1.0 if near.real > 0 else -1.0
    sos = np.array([[1.0, 2.0 * zero, 1.0, 1.0, -2.0 * far.real, abs(far) ** 2],
                    [1.0, -2.0 * zero, 1.0, 1.0, -2.0 * near.real, abs(near) ** 2]])
    sos[0, :3] *= gain
    return sos


def _sosfilt(sos: np.ndarray, x: np.ndarray, zi: np.ndarray) -> np.ndarray:
    """Cascade of second-order sections in transposed direct form II from the states
    ``zi`` (shape (sections, 2)), as ``scipy.signal.sosfilt``."""
    y = np.array(x, dtype=float)
    for (b0, b1, b2, _, a1, a2), (z0, z1) in zip(sos.tolist(), zi.tolist()):
        out = y.tolist()
        for k, xk in enumerate(out):
            yk = b0 * xk + z0
            z0 = b1 * xk - a1 * yk + z1
            z1 = b2 * xk - a2 * yk
            out[k] = yk
        y = np.array(out)
    return y


def _sosfiltfilt(sos: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Zero-phase forward-backward filtering, as ``scipy.signal.sosfiltfilt`` with its
    defaults: odd extension by 3 × (2 × sections + 1) samples and each pass started
    from the steady state of its first sample (``sosfilt_zi``)."""
    pad = 3 * (2 * len(sos) + 1)
    if len(x) <= pad:
        raise ValueError(f"the signal has {len(x)} samples; the band-pass needs more "
                         f"than {pad}")
    ext = np.concatenate([2 * x[0] - x[pad:0:-1], x, 2 * x[-1] - x[-2:-pad - 2:-1]])
    zi = np.zeros((len(sos), 2))
    scale = 1.0
    for s, (b0, b1, b2, _, a1, a2) in enumerate(sos):              # lfilter_zi
        rhs = np.array([b1 - a1 * b0, b2 - a2 * b0])
        zi[s] = scale * np.linalg.solve(np.array([[1.0 + a1, -1.0], [a2, 1.0]]), rhs)
        scale *= (b0 + b1 + b2) / (1.0 + a1 + a2)
    y = _sosfilt(sos, ext, zi * ext[0])
    y = _sosfilt(sos, y[::-1], zi * y[-1])[::-1]
    return y[pad:-pad]


def _analytic(x: np.ndarray) -> np.ndarray:
    """The analytic signal x + i·H[x] by the FFT, as ``scipy.signal.hilbert``."""
    n = len(x)
    h = np.zeros(n)
    h[0] = 1.0
    h[1:(n + 1) // 2] = 2.0
    if n % 2 == 0:
        h[n // 2] = 1.0
    return np.fft.ifft(np.fft.fft(x) * h)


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

    Parameters
    ----------
    time : array_like, shape (N,), s
        Sample times, ascending.
    signal : array_like, shape (N,)
        The signal (any unit; non-finite samples are dropped).
    window : float, s
        Fit the last ``window`` seconds of the record.
    span : (float, float), optional, s
        Fit this time span instead of the last ``window`` seconds.
    order : int
        Number of complex exponentials (rank of the truncated SVD).
    min_frequency : float, rad/s
        Modes with a smaller Im s (the trend, slow drifts) are dropped.
    max_period : float, s
        The signal is decimated to a sample period at most this long before the fit.

    Returns
    -------
    list of Oscillation
        Modes with Im s ≥ ``min_frequency``, largest first by their amplitude at the
        end of the window (the one dominating when the window ends);
        ``frequency`` = Im s, ``growth_rate`` = Re s, ``amplitude`` = that end
        amplitude (signal units). Empty when the fit fails.
    """
    t, x, span = _window(time, signal, window, span)
    if len(t) < 8:
        return []
    dt = float(np.median(np.diff(t)))
    q = max(1, int(round(max_period / dt)))
    if q > 1 and len(t) > 30 * q:
        from scipy.signal import decimate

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


def contact_loss_time(result) -> float:
    """First sample time at which the contact, once made, is lost (f_F ≤ 0), s.

    NaN if the contact is never lost. "Made" means f_F above 1 % of the largest
    desired force.

    Parameters
    ----------
    result : TaskResult
        A run (its ``time``, ``normal_force`` and ``force_desired``).

    Returns
    -------
    float, s
        The time of the first sample with f_F ≤ 0 after the contact was made, or NaN.
    """
    from zerodyn.preflight import contact_loss_time as first_loss

    t = first_loss(result.time, result.normal_force, result.force_desired)
    return math.nan if t is None else t
