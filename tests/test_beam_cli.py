"""The commands for arms of beam links: ``zerodyn model``, ``zerodyn redefine`` and
``zerodyn poles --output`` on the shipped ``deluca-siciliano`` and ``uniform-beam``.

Each number is checked against a value computed another way: published frequencies
(to their rounding), the cantilever roots of 1 + cos b cosh b = 0 solved here, the
finite-element chain and the beam equation of ``tests/beam_reference_models.py``, and
``control.zeros`` of the linearised arm.
"""

import json
import math
import sys
from pathlib import Path

import control
import numpy as np
import pytest
from scipy.optimize import brentq, linear_sum_assignment

from zerodyn.analysis.beam import linear_system
from zerodyn.analysis.beam_study import beam_arm, beam_links, redefine_study
from zerodyn.cli import main
from zerodyn.params import load_config

sys.path.insert(0, str(Path(__file__).parent))
from beam_reference_models import (beam_equation_alpha_star, beam_equation_tip_zeros,  # noqa: E402
                                   chain_frequencies)

#: the uniform beam: rho = 0.2 kg/m, l = 0.5 m, EI = 1 N m^2
OMEGA0 = math.sqrt(1.0 / (0.2 * 0.5 ** 4))


@pytest.fixture(autouse=True)
def _quiet(monkeypatch):
    monkeypatch.setenv("ZERODYN_PROGRESS", "0")


def run_json(capsys, *argv):
    assert main([*argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def cantilever(count):
    """(βl)² of the clamped-free beam: roots of 1 + cos b cosh b, solved here."""
    f = lambda b: 1 + math.cos(b) * math.cosh(b)  # noqa: E731
    return np.array([brentq(f, (k - 0.5) * math.pi - 0.5, (k - 0.5) * math.pi + 0.5,
                            xtol=1e-15) ** 2
                     for k in range(1, count + 1)])


def matched(a, b):
    a, b = np.asarray(a, complex), np.asarray(b, complex)
    assert a.shape == b.shape, (a, b)
    cost = np.abs(a[:, None] - b[None, :])
    i, j = linear_sum_assignment(cost)
    return cost[i, j], np.abs(b[j])


def test_model_of_deluca_siciliano_reproduces_the_published_frequencies(capsys):
    d = run_json(capsys, "model", "--config", "deluca-siciliano")
    hz = [np.asarray(f) / (2 * math.pi) for f in d["link_mode_frequencies_rad_s"]]
    # De Luca & Siciliano 1991: 0.48, 1.80 (link 1), 2.18, 15.91 Hz (link 2)
    for got, published, digits in ((hz[0], [0.48, 1.80], 2), (hz[1], [2.18, 15.91], 2)):
        assert np.all(np.abs(got - published) <= 0.5 * 10.0 ** -digits), got
    for key in ("parameters", "state_names", "x0", "tip_position_m", "elbow_position_m",
                "mass_matrix", "stiffness_matrix", "natural_frequencies_rad_s",
                "free_frequencies_rad_s", "outputs", "relative_degrees"):
        assert key in d
    assert d["tip_position_m"] == pytest.approx([1.0, 0.0], abs=1e-15)
    assert d["elbow_position_m"] == pytest.approx([0.5, 0.0], abs=1e-15)
    assert d["relative_degrees"] == [2, 2] and len(d["x0"]) == 12
    # the assumed-mode arm is a Ritz model of the straight arm: its frequencies are
    # upper bounds of the finite-element chain's (32 elements per link, converged to
    # 1e-5) and, with two modes per link, within 1e-3 of them
    links = beam_links(load_config("deluca-siciliano"))
    for key, hinged in (("natural_frequencies_rad_s", False), ("free_frequencies_rad_s", True)):
        fe = chain_frequencies(links, 32, hinged=hinged)[:3]
        got = np.asarray(d[key])[:3]
        assert np.all(got >= fe * (1 - 1e-5)) and np.all(got <= fe * (1 + 1e-3)), (got, fe)


def test_model_of_the_uniform_beam_has_the_cantilever_frequencies(capsys):
    d = run_json(capsys, "model", "--config", "uniform-beam")
    want = cantilever(4) * OMEGA0
    # exact clamped shapes: each mode's own frequency, to the root solver's 1e-12
    for key in ("link_mode_frequencies_rad_s", "natural_frequencies_rad_s"):
        got = np.asarray(d[key]).reshape(-1)
        assert np.all(np.abs(got - want) <= 1e-6 * want), got
    # zero torque: above the hinged finite-element beam (Ritz bound), within 1e-5
    fe = chain_frequencies(beam_links(load_config("uniform-beam")), 32, hinged=True)[:1]
    assert fe[0] * (1 - 1e-5) <= d["free_frequencies_rad_s"][0] <= fe[0] * (1 + 1e-5)
    assert d["elbow_position_m"] is None and d["output"] == "alpha=0.5"


def test_model_text_names_the_frequency_sets(capsys):
    assert main(["model", "--config", "deluca-siciliano"]) == 0
    out = capsys.readouterr().out
    assert "link 1 clamped with its tip load : 3.014, 11.2883 rad/s (0.47969, 1.7966 Hz)" in out
    assert "joints locked" in out and "zero torque" in out


@pytest.fixture(scope="module")
def uniform_study():
    return redefine_study(load_config("uniform-beam"), points=41)


def test_redefine_alpha_star_converges_to_the_beam_equation(capsys, tmp_path):
    plot = tmp_path / "zeros.png"
    d = run_json(capsys, "redefine", "--config", "uniform-beam", "--plot", str(plot))
    want, omega = beam_equation_alpha_star(0.5, 0.2, 1.0)          # 0.7583816
    table = d["alpha_star_by_modes"]
    assert [r["modes"] for r in table] == [1, 2, 3, 4]
    stars = [r["alpha_star"] for r in table]
    assert stars[3] == d["alpha_star"]
    # the truncation error at four modes is below the change from three to four
    assert abs(stars[3] - want) < abs(stars[3] - stars[2]) and abs(stars[3] - want) < 1e-4
    assert table[0]["mechanism"] == "infinity" and d["mechanism"] == "collision"
    assert d["colliding_pairs"] == [1, 2]
    # the two pairs meet near the beam equation's collision frequency, 108.98 rad/s
    w = min(abs(complex(r, i)) for r, i in zip(d["zeros_above_alpha_star"]["real"],
                                               d["zeros_above_alpha_star"]["imag"]))
    assert abs(w - omega) < 1e-2 * omega
    assert plot.stat().st_size > 10_000 and d["plot"] == str(plot)
    assert d["alpha_range"] == [-1.0, 1.0] and len(d["alphas"]) == 201


def test_redefine_zeros_against_alpha_are_control_zeros(uniform_study):
    arm = beam_arm(load_config("uniform-beam"))
    for i in (0, 10, 20, 35, 40):              # alpha = -1, -0.5, 0, 0.75, 1
        alpha = uniform_study.alphas[i]
        got = uniform_study.zeros[i]
        got = got[np.isfinite(got)]
        err, size = matched(got, control.zeros(linear_system(arm, float(alpha))))
        # two eigenvalue computations of zeros of condition <= 1e4: 1e-8 of their size
        assert np.all(err <= 1e-8 * np.maximum(size, 1.0)), (alpha, err)
    joint = uniform_study.zeros[20]
    assert uniform_study.alphas[20] == 0.0
    assert np.allclose(np.sort(joint.imag[joint.imag > 0]), cantilever(4) * OMEGA0,
                       rtol=1e-9)
    rhp = uniform_study.right_half_plane()
    assert not rhp[uniform_study.alphas <= uniform_study.alpha_star.alpha_star].any()
    assert rhp[uniform_study.alphas > uniform_study.alpha_star.alpha_star].all()


def test_redefine_reports_progress_to_its_end():
    seen = []
    redefine_study(load_config("uniform-beam"), points=5,
                   progress=lambda d, t, m: seen.append((d, t, m)))
    done = [d for d, _, _ in seen]
    assert done == sorted(done) and done[-1] == seen[-1][1] == 1000
    assert any("4 modes" in (m or "") for _, _, m in seen)


def test_redefine_one_link_of_deluca_siciliano(capsys):
    d = run_json(capsys, "redefine", "--config", "deluca-siciliano", "--link", "2",
                 "--points", "11")
    assert d["link"] == 2 and len(d["alpha_star_by_modes"]) == 2
    # the root of the same sign change found on a grid of its own (control.zeros)
    arm = beam_arm(load_config("deluca-siciliano"))

    def unstable(a):
        z = control.zeros(linear_system(arm, a, link=2))
        return np.max(z.real) > 1e-6 * np.max(np.abs(z))

    lo, hi = 0.5, 1.0
    assert not unstable(lo) and unstable(hi)
    for _ in range(30):
        mid = (lo + hi) / 2
        lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
    assert abs(d["alpha_star"] - lo) < 1e-6


def test_poles_of_the_tip_are_a_real_pair_unstable(capsys):
    d = run_json(capsys, "poles", "--config", "uniform-beam", "--output", "tip")
    assert d["verdict"] == "unstable" and not d["minimum_phase"]
    assert d["engine"] == "MechanicalSystem" and d["route"] == "zero_dynamics"
    poles = np.array(d["poles_at_rest"]["real"]) + 1j * np.array(d["poles_at_rest"]["imag"])
    arm = beam_arm(load_config("uniform-beam"))
    err, size = matched(poles, control.zeros(linear_system(arm, 1.0)))
    assert np.all(err <= 1e-8 * size)
    real = np.sort(poles.real[np.abs(poles.imag) <= 1e-9 * np.abs(poles)])
    lowest = real[real > 0][0]
    # the beam equation's lowest real zero, 100.056 rad/s; four modes are +3.7e-4 off
    ref = beam_equation_tip_zeros(0.5, 0.2, 1.0, 1)[0]
    assert abs(lowest - ref) <= 1e-3 * ref
    assert np.min(np.abs(real + lowest)) <= 1e-8 * lowest          # and its mirror


def test_poles_of_the_joint_are_the_clamped_frequencies(capsys):
    d = run_json(capsys, "poles", "--config", "uniform-beam", "--output", "joint")
    poles = np.array(d["poles_at_rest"]["real"]) + 1j * np.array(d["poles_at_rest"]["imag"])
    want = cantilever(4) * OMEGA0
    err, size = matched(poles, np.concatenate([1j * want, -1j * want]))
    assert np.all(err <= 1e-7 * size)
    assert d["verdict"] == "marginal" and d["minimum_phase"]
    assert d["growth_threshold_per_s"] == pytest.approx(1 / (10 * 2.0))


def test_poles_default_to_the_configs_output_and_redefine_one_link(capsys):
    d = run_json(capsys, "poles", "--config", "uniform-beam")
    assert d["output"] == "alpha=0.5" and d["verdict"] == "marginal"
    d = run_json(capsys, "poles", "--config", "deluca-siciliano", "--output", "alpha=0.5",
                 "--link", "2")
    arm = beam_arm(load_config("deluca-siciliano"))
    poles = np.array(d["poles_at_rest"]["real"]) + 1j * np.array(d["poles_at_rest"]["imag"])
    err, size = matched(poles, control.zeros(linear_system(arm, 0.5, link=2)))
    assert np.all(err <= 1e-8 * size) and d["relative_degrees"] == [2, 2]


def test_poles_fail_on_divergence_for_the_tip(capsys):
    assert main(["poles", "--config", "uniform-beam", "--output", "tip",
                 "--fail-on-divergence"]) == 3
    out = capsys.readouterr().out
    assert "±100.094" in out and "unstable" in out and "along the task" in out


def test_the_engine_at_rest_agrees_with_the_full_nonlinear_model():
    """The shortcut of output_poles_at_rest (the arm linearised at rest handed to the
    engine) against the engine given the full symbolic model of the one-link arm."""
    import sympy as sp

    from zerodyn.analysis.beam import output_matrix
    from zerodyn.analysis.beam_study import output_poles_at_rest
    from zerodyn.symbolic.beam import derive_beam_arm
    from zerodyn.symbolic.mechanical import MechanicalSystem

    params = load_config("uniform-beam")
    arm = beam_arm(params)
    sym = derive_beam_arm(arm.modes)
    values = dict(zip(sym.params, (sp.Float(v) for v in arm.parameter_values)))
    C = output_matrix(arm, 1.0)
    y = [sum(sp.Float(C[0, j]) * sym.q[j] for j in range(arm.n_coordinates))]
    full = MechanicalSystem(sym.B.xreplace(values), (sym.c + sym.K * sym.q).xreplace(values),
                            sp.Matrix(arm.input_matrix), list(sym.q), y,
                            velocities=list(sym.qd)).zeros(np.zeros(2 * arm.n_coordinates))
    err, size = matched(output_poles_at_rest(params, "tip").poles, full.zeros)
    assert np.all(err <= 1e-8 * size)


def test_deluca_siciliano_is_minimum_phase_again_above_alpha_star(capsys):
    """Both links redefined: the quartet born at alpha* = 0.454 returns to the
    imaginary axis near 0.81, and the arm stays minimum phase until a pair passes
    through infinity near 0.997; control.zeros of the arm with 2 and with 3 modes
    per link agrees at alpha = 0.7 (a zero off the axis) and 0.9 (none)."""
    d = run_json(capsys, "redefine", "--config", "deluca-siciliano")
    runs = d["minimum_phase_intervals"]
    assert len(runs) == 2 and runs[0][0] == -1.0
    assert runs[0][1] < d["alpha_star"] < runs[0][1] + 0.01
    assert 0.80 <= runs[1][0] <= 0.83 and runs[1][1] <= d["alpha_infinity"] < 1.0
    for modes in (2, 3):
        arm = beam_arm(load_config("deluca-siciliano"), modes=modes)
        for alpha, off_axis in ((0.7, True), (0.9, False)):
            z = control.zeros(linear_system(arm, alpha))
            assert (np.max(z.real) > 1e-6 * np.max(np.abs(z))) == off_axis, (modes, alpha)


def test_configs_lists_the_link_kind(capsys):
    rows = {r["name"]: r for r in run_json(capsys, "configs")["configs"]}
    assert rows["uniform-beam"]["link_kind"] == "beam" and rows["uniform-beam"]["n_links"] == 1
    assert rows["deluca-siciliano"]["link_kind"] == "beam"
    assert rows["paper"]["link_kind"] == "spring-mass"


def test_the_beam_studies_import_no_matplotlib():
    import subprocess

    code = ("import sys, zerodyn.analysis.beam_study; "
            "print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["False"]


def test_poles_text_shows_pairs_once_and_lone_real_poles_signed():
    from zerodyn.reporting.beam_report import poles_lines

    poles = [(2.0, 0.0), (-2.0, 0.0), (-3.0, 0.0), (0.0, 5.0), (0.0, -5.0), (1.0, 7.0),
             (1.0, -7.0), (-1.0, 7.0), (-1.0, -7.0)]
    d = {"output": "tip", "alpha": 1.0, "link": None, "route": "zero_dynamics",
         "relative_degrees": [2], "poles_at_rest": {"real": [p[0] for p in poles],
                                                    "imag": [p[1] for p in poles]},
         "max_real_part": 2.0, "error_bound": 1e-9, "growth_threshold_per_s": 0.05,
         "verdict": "unstable", "minimum_phase": False}
    line = poles_lines(d)[1]
    assert line.startswith("  poles at rest: ±2, -3, ±5j, ")
    assert "-1±7j" in line and "+1±7j" in line and line.count("7j") == 2


def test_theory_page_shows_what_the_commands_print(tmp_path, monkeypatch, capsys):
    """Every ``zerodyn`` command of docs/theory_beam.rst followed by a text block prints
    those lines (a block ending in ``...`` is the start of the output)."""
    import re
    import shlex

    text = (Path(__file__).resolve().parents[1] / "docs" / "theory_beam.rst").read_text()
    pairs = re.findall(r"\.\. code-block:: bash\n\n   (zerodyn [^\n]+)\n\n"
                       r"\.\. code-block:: text\n\n((?:   .*\n|\n)+)", text)
    assert len(pairs) >= 3
    monkeypatch.chdir(tmp_path)
    for command, block in pairs:
        want = [line[3:] for line in block.rstrip().splitlines()]
        assert main(shlex.split(command)[1:]) == 0
        got = capsys.readouterr().out.splitlines()
        if want[-1].strip() == "...":
            want, got = want[:-1], got[:len(want) - 1]
        assert got == want, command
