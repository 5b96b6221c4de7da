"""The numpy band-pass, forward-backward filter and analytic signal of
:mod:`zerodyn.analysis.signals` against ``scipy.signal``, which they follow step by step
(an independent implementation of the same definitions)."""

import numpy as np
import pytest
import scipy.signal as ss

from zerodyn.analysis import signals

#: Band edges (fractions of Nyquist): the report's bands (around 160 and 200 rad/s at
#: 2 ms, i.e. 0.08–0.17) and wide, high and narrow ones.
BANDS = [(0.078, 0.132), (0.1, 0.2), (0.05, 0.4), (0.3, 0.95), (0.5, 0.6), (0.02, 0.9)]


@pytest.mark.parametrize("low,high", BANDS)
def test_bandpass_sections_equal_scipy_butter(low, high):
    ours = signals._butter_bandpass(low, high)
    ref = ss.butter(2, [low, high], btype="band", output="sos")
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-14 * np.abs(ref).max())


@pytest.mark.parametrize("low,high", BANDS)
@pytest.mark.parametrize("n", [16, 501, 2000])
def test_forward_backward_filter_equals_scipy_sosfiltfilt(low, high, n):
    x = np.random.default_rng(n).standard_normal(n) + np.linspace(0, 3, n)
    sos = ss.butter(2, [low, high], btype="band", output="sos")
    ref = ss.sosfiltfilt(sos, x)
    np.testing.assert_allclose(signals._sosfiltfilt(sos, x), ref, rtol=0,
                               atol=1e-12 * np.abs(ref).max())


def test_forward_backward_filter_refuses_a_signal_shorter_than_its_padding():
    sos = signals._butter_bandpass(0.1, 0.2)
    with pytest.raises(ValueError, match="15"):
        signals._sosfiltfilt(sos, np.ones(15))


@pytest.mark.parametrize("n", [1, 2, 7, 8, 500, 501])
def test_analytic_signal_equals_scipy_hilbert(n):
    x = np.random.default_rng(n).standard_normal(n)
    np.testing.assert_allclose(signals._analytic(x), ss.hilbert(x), rtol=0, atol=1e-13)


def test_envelope_of_a_pure_tone_is_its_amplitude():
    """The analytic signal of A cos(ωt) over whole periods has |·| = A (analytic fact)."""
    t = np.arange(1000) / 1000
    x = 2.5 * np.cos(2 * np.pi * 50 * t)
    np.testing.assert_allclose(np.abs(signals._analytic(x)), 2.5, rtol=1e-12)


def test_the_dominant_oscillation_does_not_import_scipy_signal():
    """scipy.signal (with scipy.stats) costs more to import than the analysis; the
    report's measured oscillations run without it (a list of modules, not a timing)."""
    import subprocess
    import sys
    from pathlib import Path

    code = ("import sys, numpy as np\n"
            "from zerodyn.analysis.signals import dominant_oscillation\n"
            "t = np.arange(2000) * 2e-3\n"
            "o = dominant_oscillation(t, np.exp(0.3 * t) * np.sin(160 * t))\n"
            "print(round(o.frequency), 'scipy.signal' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=Path(__file__).resolve().parents[1]).stdout.split()
    assert out == ["160", "False"], out

