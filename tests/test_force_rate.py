"""Force-rate estimators: one constructor, the default cutoff, checked arguments."""

import math

import numpy as np
import pytest

from zerodyn.control.force_rate import DEFAULT_CUTOFF, ForceRateEstimator


def test_no_cutoff_means_the_default_and_a_given_one_is_kept():
    assert DEFAULT_CUTOFF == pytest.approx(2 * math.pi * 50.0, rel=1e-15)
    assert ForceRateEstimator("filtered", 2e-3).cutoff == DEFAULT_CUTOFF
    assert ForceRateEstimator("filtered", 2e-3, None).cutoff == DEFAULT_CUTOFF
    assert ForceRateEstimator("filtered", 2e-3, 100.0).cutoff == 100.0


def test_filtered_estimate_of_a_ramp_settles_at_its_closed_form():
    # F_k = c k T: e = F − ξ obeys e_{k+1} = cT + e^{−ω_c T} e_k, so e → cT/(1 − e^{−ω_c T})
    # and Ḟ = ω_c e → c · ω_c T/(1 − e^{−ω_c T}) (the slope, biased by the hold)
    T, wc, c = 1e-3, 200.0, np.array([3.0, -1.0])
    est = ForceRateEstimator("filtered", T, wc)
    xe = est.initial_state(np.zeros(2))
    for k in range(1, 400):                     # e^{−ω_c T · 400} = e^{−80}: settled
        Fdot, xe = est.step(xe, c * k * T, None)
    np.testing.assert_allclose(Fdot, c * wc * T / (1.0 - math.exp(-wc * T)), rtol=1e-12)


@pytest.mark.parametrize("args, field", [(("magic", 1e-3), "force_rate"),
                                         (("ideal", 0.0), "sampling period"),
                                         (("filtered", 1e-3, -1.0), "cutoff")])
def test_bad_arguments_name_the_field(args, field):
    with pytest.raises(ValueError, match=field):
        ForceRateEstimator(*args)
