"""Tests of :mod:`zerodyn.studies.reproduction` and the analysis tools it uses
(:mod:`zerodyn.analysis.signals`, :mod:`~zerodyn.analysis.quasi_static`,
:mod:`~zerodyn.analysis.loop_poles`).

Fast lane: the servo pole table against ``np.roots``; the signal tools on synthetic
signals with known answers; the study's bookkeeping (records, resume, recorded
errors) with a stand-in for the simulation; and one full run of the paper's task
(about 3 s) against the quasi-static prediction and against a finite-difference
tip acceleration. Slow lane (``-m slow``): the whole study and the sampled-data
growth of the 160 rad/s zero-dynamics mode at three sampling periods.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from zerodyn.analysis import loop_poles, quasi_static, signals
from zerodyn.studies import reproduction as rep
from zerodyn.params import Params


# ------------------------------------------------------------------ servo poles
@pytest.mark.parametrize("gains", [{}, dict(K_Pt=80.0, K_Pa=2.0e3, K_Pv=1.0e4, K_Pp=5.0e5,
                                            K_Fv=50.0, K_Fp=1.0e3)])
def test_servo_pole_table_matches_roots(gains):
    p = Params().replace(**gains)
    tab = rep.servo_pole_table(p)
    assert list(tab.loop) == ["position"] * 4 + ["force"] * 2
    for loop, coeffs in (("position", [1, p.K_Pt, p.K_Pa, p.K_Pv, p.K_Pp]),
                         ("force", [1, p.K_Fv, p.K_Fp])):
        got = (tab[tab.loop == loop].real + 1j * tab[tab.loop == loop].imag).to_numpy()
        want = np.roots(coeffs)
        # each root of np.roots has a partner in the table (eigenvalues of the same
        # companion matrix: agreement to rounding, scaled by the root size)
        for w in want:
            assert np.min(np.abs(got - w)) <= 1e-9 * abs(w)
        # the polynomial rebuilt from the table's poles has the gains as coefficients
        np.testing.assert_allclose(np.real(np.poly(got)), coeffs, rtol=1e-9)
    wn = np.hypot(tab.real, tab.imag)
    np.testing.assert_allclose(tab.natural_frequency_rad_s, wn, rtol=1e-14)
    np.testing.assert_allclose(tab.damping_ratio, -tab.real / wn, rtol=1e-14)


def test_servo_pole_table_paper_gains():
    """With the paper's gains: the force pair is s² + 20 s + 8000 exactly
    (−10 ± j√7900), and the slowest position pair is lightly damped."""
    tab = rep.servo_pole_table(Params())
    force = tab[tab.loop == "force"]
    np.testing.assert_allclose(force.real, -10.0, rtol=1e-12)
    np.testing.assert_allclose(np.abs(force.imag), math.sqrt(7900.0), rtol=1e-12)
    assert tab[tab.loop == "position"].damping_ratio.min() < 0.05


# ---------------------------------------------------------------- signal tools
def _synthetic(T=2e-3, duration=4.0, omega=160.0, sigma=3.0, trend=0.2):
    t = np.arange(0.0, duration + T / 2, T)
    slow = trend * np.sin(np.pi * t / duration) ** 2          # like the error profile
    osc = 1e-4 * np.exp(sigma * t) * np.sin(omega * t + 0.3)
    return t, slow + osc


def test_dominant_oscillation_recovers_a_growing_sinusoid():
    t, x = _synthetic()
    o = signals.dominant_oscillation(t, x)
    assert o.window == pytest.approx((3.0, 4.0), abs=2.5e-3)
    # the zero-padded Hann spectrum locates a clean peak to a small fraction of the
    # bin 2π/1 s; the envelope slope is exact for a pure exponential up to the
    # band-pass edge effects, which the 10 % trimming keeps below a few percent
    assert o.frequency == pytest.approx(160.0, abs=1.0)
    assert o.growth_rate == pytest.approx(3.0, rel=0.05)


def test_exponential_modes_recovers_modes_in_a_short_window():
    t = np.arange(0.0, 0.4, 2e-3)
    x = (1e-3 * np.exp(22.5 * t) * np.sin(75.8 * t) + 5e-3 * np.exp(-4 * t) * np.sin(21 * t)
         + 0.01 * t ** 2)
    modes = signals.exponential_modes(t, x)
    top = modes[0]
    # noiseless sum of exponentials: the pencil is exact up to the cubic detrend,
    # which removes the quadratic exactly and perturbs the modes only slightly
    assert top.frequency == pytest.approx(75.8, rel=1e-3)
    assert top.growth_rate == pytest.approx(22.5, rel=1e-2)


def test_contact_loss_time():
    class R:
        time = np.linspace(0, 1, 11)
        force_desired = np.full(11, 10.0)
        normal_force = np.array([0, 0, 1, 2, 3, 0, 1, 2, 3, 3, 3], float)

    assert signals.contact_loss_time(R) == pytest.approx(0.5)
    R.normal_force = np.array([0, 0, 1, 2, 3, 3, 1, 2, 3, 3, 3], float)
    assert math.isnan(signals.contact_loss_time(R))


# ----------------------------------------------------------------- bookkeeping
def _fake_run(base, reading, store=None):
    controller, sm, elbow, T, fr = reading
    row = rep._nan_row(reading, base.digest())
    if fr == "difference" and T == 1e-3:
        row["error"] = "RuntimeError: boom"
        return row
    row.update(completed=controller == "flexible", t_end_s=4.0 if controller == "flexible"
               else 0.7, max_position_error_m=3e-4, max_force_error_n=0.257,
               diverged_reason=None if controller == "flexible" else "diverged")
    if controller == "flexible":
        row["position_error_ratio"] = 3.0
        row["force_error_ratio"] = 0.257 / 0.03
    return row


def test_study_checkpoint_resume_and_errors(tmp_path, monkeypatch):
    calls = []

    def fake(base, reading, series=None):
        calls.append(reading)
        return _fake_run(base, reading, series)

    monkeypatch.setattr(rep, "_run_reading", fake)
    out = tmp_path / "study"
    kw = dict(stiffness_models=("decoupled",), elbows=("negative",), periods=(2e-3, 1e-3),
              force_rates=("ideal", "difference"), out=out)
    seen = []
    df = rep.reproduction_study(progress=lambda done, total, message=None:
                                seen.append((done, total)), **kw)
    assert len(df) == 6 and len(calls) == 6
    assert list(df.columns[:len(rep.STUDY_COLUMNS)]) == list(rep.STUDY_COLUMNS)
    assert seen[0] == (0, 6) and seen[-1] == (6, 6)
    assert df.error.notna().sum() == 1
    assert (df[df.controller == "rigid"].force_rate == "none").all()
    assert df[df.controller == "rigid"].paper_force_error_n.isna().all()
    assert (df[df.controller == "flexible"].paper_position_error_m == 1e-4).all()
    assert len(list((out / "cases").glob("*.json"))) == 6
    assert len(pd.read_parquet(out / "results.parquet")) == 6
    # resuming reruns only the row that raised
    calls.clear()
    df2 = rep.reproduction_study(**kw)
    assert calls == [("flexible", "decoupled", "negative", 1e-3, "difference")]
    pd.testing.assert_series_equal(df.max_force_error_n, df2.max_force_error_n)
    # a different base is a different study
    calls.clear()
    rep.reproduction_study(base=Params().replace(K_Fp=7000.0), **kw)
    assert len(calls) == 6
    assert len(list((out / "cases").glob("*.json"))) == 12


def test_markdown_table_has_one_row_per_run(monkeypatch):
    monkeypatch.setattr(rep, "_run_reading", _fake_run)
    df = rep.reproduction_study(stiffness_models=("decoupled",), elbows=("negative",),
                                periods=(2e-3,), force_rates=("ideal",))
    md = rep.markdown_table(df)
    lines = md.strip().splitlines()
    assert len(lines) == 2 + len(df)
    assert all(line.count("|") == lines[0].count("|") for line in lines)
    assert "| 3.00e-04 | 1e-04 | 3.0 |" in lines[2]
    assert "diverged at 0.70 s" in lines[3]


# ------------------------------------------------------- one run of the task
@pytest.fixture(scope="module")
def paper_run():
    from zerodyn.model import ArmModel
    from zerodyn.task import simulate_task

    p = Params()
    res = simulate_task(p)
    return res, ArmModel(p)


@pytest.fixture(scope="module")
def paper_qs(paper_run):
    res, arm = paper_run
    return quasi_static.quasi_static_error_prediction(res, arm)


def test_quasi_static_prediction_matches_the_run(paper_run, paper_qs):
    """The tracking errors of the paper's run are the quasi-static response to the
    model errors of approximations 5 and 6.

    Tolerance 5 % of the largest error, over t ≤ 3.5 s (before the sampled-data
    zero-dynamics oscillation, not quasi-static, grows): the neglected terms of the
    derivation (servo lags K_Pv ė_P/K_Pp and K_Fv ė_F/K_Fp, ≈ 2 %; K_Pt ḃ_P, b̈,
    p⁽⁴⁾ together < 1 %; the 160 rad/s oscillation before 3.5 s, < 1 % of max e_F)
    add up to ≈ 3.5 %.
    """
    res, arm = paper_run
    qs = paper_qs
    m = res.time <= 3.5
    for sim, pred in ((res.position_error, qs.position_error),
                      (res.force_error, qs.force_error)):
        scale = np.max(np.abs(sim[m]))
        assert np.max(np.abs(sim[m] - pred[m])) <= 0.05 * scale
    # the parts of c add up to c (an identity of the decomposition: rounding only)
    total = sum(qs.fourth_derivative_parts.values())
    np.testing.assert_allclose(total, qs.fourth_derivative_bias, rtol=0,
                               atol=1e-9 * np.max(np.abs(qs.fourth_derivative_bias)))
    # the summands of e_P add up to e_P; torque_term is a part of acceleration_bias
    t = qs.position_terms
    np.testing.assert_allclose(t["acceleration_bias"] + t["fourth_derivative_bias"]
                               + t["force_coupling"], qs.position_error, rtol=1e-12)


def test_jmd_tau_bias_is_not_the_main_cause(paper_run, paper_qs):
    """J M⁻¹ D τ in r̈2 (eq 10, dropped by approximation 5) explains less than a third
    of max e_P and none of e_F; the error of eq (15) through the contact force,
    −J̃_P (M⁻¹Jᵀ − M0⁻¹J0ᵀ) F, is the largest part of both."""
    res, arm = paper_run
    qs = paper_qs
    k = int(np.argmax(np.abs(res.position_error)))
    assert abs(qs.position_terms["torque_term"][k]) < abs(res.position_error[k]) / 3
    parts = qs.fourth_derivative_parts
    for axis in (0, 1):
        biggest = max(parts, key=lambda n: abs(parts[n][k, axis]))
        assert biggest == "contact"


def test_acceleration_bias_against_finite_differences(paper_run, paper_qs):
    """b = r̈2 − g from eq (7) against the central difference of the recorded tip
    velocity (independent of the model's acceleration).

    Tolerance 5 % of max |b|: the central difference's truncation T²ω²/6 is 1.7 %
    of a component at 160 rad/s (T = 2 ms) and negligible for the slow part; the
    held torque jumps at the samples, and J M⁻¹ D Δτ is a few 1e-4 m/s².
    """
    from zerodyn.control.flexible import hybrid_terms

    res, arm = paper_run
    qs = paper_qs
    T = res.params.sampling_period
    v = res.tip_velocity
    k = np.arange(1, len(res.time) - 1)
    acc = (v[k + 1] - v[k - 1]) / (2 * T)
    g = np.array([hybrid_terms(arm, res.states[i, :6], res.states[i, 6:], res.force[i],
                               np.zeros(2)).r2_ddot for i in k])
    E = np.diag([1.0, -1.0])  # constraint frame of the plane y = −0.3 (s = x, p = y0 − y)
    b_fd = (acc - g) @ E.T
    m = res.time[k] <= 3.5
    b = qs.acceleration_bias[k]
    for axis in (0, 1):
        scale = np.max(np.abs(b[m, axis]))
        assert np.max(np.abs(b_fd[m, axis] - b[m, axis])) <= 0.05 * scale


def test_loop_poles_predict_the_growth_of_the_160_rad_s_mode(paper_run):
    """The frozen-time poles of the whole sampled loop, integrated over 1–3.5 s,
    predict the growth of the 160 rad/s oscillation of the run.

    Measured: ln of the ratio of the φ2 envelope (band 130–195 rad/s, geometric
    mean over ±0.1 s) at 3.5 s and 1.0 s. Predicted: ∫σ(t) dt of the loop pole near
    160 rad/s (trapezoid on a 0.25 s grid). The frozen-time approximation errs by
    O(σ̇/ω²)-terms and the trapezoid on the curvature of σ(t) (≈ 1 %); tolerance
    10 % of the prediction. Also: the slowest pair of the position servo, which the
    contact barely touches, sits near the root of eq (24) (−0.64 ± 26.6j rad/s).
    """
    from scipy.signal import butter, hilbert, sosfiltfilt

    res, _ = paper_run
    T = res.params.sampling_period
    ts = np.arange(1.0, 3.51, 0.25)
    lp = loop_poles.sampled_loop_poles(res, ts)
    sigma = lp.near(160.0).real
    predicted = np.trapezoid(sigma, lp.times)
    nyq = np.pi / T
    env = np.abs(hilbert(sosfiltfilt(butter(2, [130 / nyq, 195 / nyq], btype="band",
                                            output="sos"), res.states[:, 5])))

    def level(t):
        m = np.abs(res.time - t) <= 0.1
        return np.exp(np.mean(np.log(env[m])))

    measured = np.log(level(3.5) / level(1.0))
    assert measured == pytest.approx(predicted, rel=0.10)
    slow = rep.servo_pole_table(res.params)
    slow = slow[slow.loop == "position"].iloc[0]
    pair = lp.near(abs(slow.imag), tolerance=0.1)[0]
    assert abs(pair.imag - abs(slow.imag)) < 1.0 and abs(pair.real - slow.real) < 0.7


def test_quasi_static_prediction_refuses_other_runs(paper_run):
    from zerodyn.model import ArmModel

    res, arm = paper_run
    with pytest.raises(ValueError, match="params"):
        quasi_static.quasi_static_error_prediction(res, ArmModel(Params().replace(K_Fp=7000.0)))


# --------------------------------------------------------------------- slow lane
@pytest.mark.slow
def test_full_study(tmp_path):
    df = rep.reproduction_study(out=tmp_path / "study", workers=2)
    assert len(df) == 2 * 2 * 3 * (3 + 1)
    assert df.error.isna().all()
    flex = df[df.controller == "flexible"]
    paper = flex[(flex.stiffness_model == "decoupled") & (flex.elbow == "negative")]
    assert paper.completed.all()
    # the errors are not a sampling or Ḟ-estimation effect: all nine agree to 1 %
    assert paper.max_force_error_n.max() <= 1.01 * paper.max_force_error_n.min()
    assert paper.max_position_error_m.max() <= 1.01 * paper.max_position_error_m.min()
    done = flex[flex.completed & flex.qs_max_force_error_n.notna()]
    ok = (done.max_force_error_n - done.qs_max_force_error_n).abs() <= 0.05 * done.max_force_error_n
    assert ok.sum() >= 0.8 * len(done)
    rigid = df[(df.controller == "rigid") & (df.elbow == "negative")]
    assert not rigid.completed.any()
    # the rigid controller's divergence: one growing pole near 75 rad/s, seen both in
    # the signal (matrix pencil) and in the linearised loop
    assert rigid.instability_rad_s.between(60, 90).sum() >= 0.5 * len(rigid)
    dn = rigid[rigid.stiffness_model == "decoupled"]
    assert dn.loop_max_real_rad_s.between(70, 80).all()
    assert dn.loop_max_real_per_s.between(15, 30).all()


@pytest.mark.slow
def test_160_rad_s_mode_grows_as_the_sampled_zero_dynamics_predicts():
    """The 160 rad/s oscillation of the paper's run is the sampled-data zero-dynamics
    pair: its growth in φ2 (the tip rotation of link 2, which carries it) over
    1–3.9 s lies between 0.5 and 1.3 times the frozen-time real part of the sampled
    zero-dynamics poles, and it halves with the sampling period like that real part
    (∝ T)."""
    from zerodyn.analysis.stability import zero_dynamics_study
    from zerodyn.task import simulate_task

    periods = (2e-3, 1e-3, 5e-4)
    st = zero_dynamics_study(Params(), periods=periods, sampled_points=11)
    growth = {}
    for T in periods:
        res = simulate_task(Params(sampling_period=T))
        o = signals.dominant_oscillation(res.time, res.states[:, 5], span=(1.0, 3.9))
        assert o.frequency == pytest.approx(160.0, rel=0.02)
        sigma = float(np.mean(st.sampled.sampled[T].real.max(axis=1)))
        assert 0.5 * sigma <= o.growth_rate <= 1.3 * sigma
        growth[T] = o.growth_rate
    assert growth[2e-3] > 1.5 * growth[1e-3] > 1.5 * 1.5 * growth[5e-4]
