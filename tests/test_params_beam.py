"""Configurations of arms of beam links: ``kind = "beam"`` in ``[[arm.links]]``."""

import pytest

from zerodyn.params import (BeamArmError, BeamLinkParams, BeamParams, ParamsError, Params,
                            load_beam_params, load_config, load_params, shipped_configs)

BEAM = """
[[arm.links]]
kind = "beam"
l = 0.5
rho = 0.2
EI = 1.0
modes = 2
hub = 0.1
m = 1.0

[[arm.links]]
kind = "beam"
l = 0.5
rho = 0.2
EI = 1.0
modes = MODES
hub = 0.1
m = 0.1
I = 5e-4
"""


def _write(tmp_path, text):
    path = tmp_path / "c.toml"
    path.write_text(text)
    return path


def test_shipped_benchmark_arms():
    assert {"deluca-siciliano", "uniform-beam"} <= set(shipped_configs())
    ds = load_config("deluca-siciliano")
    assert isinstance(ds, BeamParams) and ds.n_links == 2 and ds.modes == (2, 2)
    assert ds.initial_pose == (0.0, 0.0) and ds.output is None
    one, two = ds.links
    assert (one.l, one.rho, one.EI, one.hub, one.m, one.I) == (0.5, 0.2, 1.0, 0.1, 1.0, 0.0)
    assert (two.l, two.rho, two.EI, two.hub, two.m, two.I) == (0.5, 0.2, 1.0, 0.1, 0.1, 5e-4)
    ub = load_beam_params("uniform-beam")
    assert ub.n_links == 1 and ub.modes == (4,)
    assert (ub.links[0].hub, ub.links[0].m, ub.links[0].I) == (0.1, 0.0, 0.0)
    assert (ub.output, ub.motion, ub.amplitude, ub.duration) == (
        "alpha=0.5", "rest-to-rest", (0.5,), 1.0)
    assert ub.sampling_period == 1e-3 and ub.t_end == 2.0


def test_spring_mass_configs_unchanged_and_kind_accepted(tmp_path):
    assert load_config("paper") == load_params("paper") == Params()
    text = shipped_configs()["three-link"].read_text().replace(
        "[[arm.links]]        # link 2: forearm", "[[arm.links]]\nkind = \"spring-mass\"")
    assert load_params(_write(tmp_path, text)) == load_params("three-link")


def test_load_params_refuses_a_beam_arm_by_name():
    with pytest.raises(BeamArmError, match="arm of beam links.*load_beam_params"):
        load_params("uniform-beam")
    with pytest.raises(ParamsError, match="not an arm of beam links"):
        load_beam_params("paper")


@pytest.mark.parametrize("change, message", [
    (("modes = MODES", "modes = 0"), "links.2.modes = 0 must be an integer"),
    (("modes = MODES", "modes = 1.5"), "links.2.modes = 1.5 must be an integer"),
    (("EI = 1.0\nmodes = MODES", "EI = -1.0\nmodes = MODES"), "links.2.EI = -1.0 must be positive"),
    (("I = 5e-4", "I = nan"), "links.2.I = nan must be finite"),
    (("I = 5e-4", "J = 5e-4"), "links.2: unknown key 'J' of a beam link"),
    (("modes = MODES\n", ""), "links.2: missing key 'modes'"),
    (("kind = \"beam\"\nl = 0.5\nrho = 0.2\nEI = 1.0\nmodes = MODES",
      "kind = \"spring\"\nl = 0.5\nrho = 0.2\nEI = 1.0\nmodes = MODES"),
     "links.2.kind = 'spring' is not one of spring-mass, beam"),
    (("kind = \"beam\"\nl = 0.5\nrho = 0.2\nEI = 1.0\nmodes = MODES",
      "kind = \"spring-mass\"\nl = 0.5\nrho = 0.2\nEI = 1.0\nmodes = MODES"),
     "links.2.kind = 'spring-mass' beside beam links"),
])
def test_bad_beam_links_are_named(tmp_path, change, message):
    text = BEAM.replace(*change).replace("MODES", "2")
    with pytest.raises(ParamsError, match=message.replace("(", r"\(").replace(".", r"\.")):
        load_config(_write(tmp_path, text))


@pytest.mark.parametrize("extra, message", [
    ("[task]\ninitial_pose = [0.0]\n", "initial_pose = [0.0] must give 2 joint angles"),
    ("[task]\noutput = \"tipp\"\n", "output = 'tipp' must be 'joint', 'tip' or 'alpha=A'"),
    ("[task]\noutput = \"alpha=inf\"\n", "output = 'alpha=inf' must be"),
    ("[task]\nmotion = \"rest-to-rest\"\n", "[task] motion given without output, amplitude, "
     "duration"),
    ("[task]\noutput = \"tip\"\nmotion = \"bang\"\namplitude = 0.1\nduration = 1.0\n",
     "motion = 'bang' is not one of rest-to-rest"),
    ("[task]\noutput = \"tip\"\nmotion = \"rest-to-rest\"\namplitude = [0.1]\n"
     "duration = 1.0\n", "amplitude = [0.1] must give 2 values"),
    ("[task]\noutput = \"tip\"\nmotion = \"rest-to-rest\"\namplitude = 0.1\n"
     "duration = 0.0\n", "duration = 0.0 must be positive"),
    ("[task]\noutput = \"tip\"\nmotion = \"rest-to-rest\"\namplitude = 0.1\n"
     "duration = 5.0\n[simulation]\nt_end = 2.0\n", "duration = 5.0 must not exceed t_end"),
    ("[environment]\nenv_stiffness = 1.0\n", "[environment] does not apply to an arm of "
     "beam links"),
    ("[task]\nextra_outputs = []\n", "unknown key 'extra_outputs' in [task] of an arm of "
     "beam links"),
])
def test_bad_beam_tasks_are_named(tmp_path, extra, message):
    text = BEAM.replace("MODES", "2") + extra
    with pytest.raises(ParamsError) as info:
        load_config(_write(tmp_path, text))
    assert message in str(info.value)


def test_a_one_link_beam_arm_and_its_task(tmp_path):
    text = ("[[arm.links]]\nkind = \"beam\"\nl = 1.0\nrho = 1.0\nEI = 2.0\nmodes = 3\n"
            "[task]\noutput = \"alpha=-1\"\nmotion = \"rest-to-rest\"\namplitude = -0.2\n"
            "duration = 0.5\n")
    p = load_config(_write(tmp_path, text))
    assert p.n_links == 1 and p.initial_pose == (0.0,) and p.amplitude == (-0.2,)
    assert p.t_end == 1.5 and p.links[0] == BeamLinkParams(1.0, 1.0, 2.0, 3)
    assert p.to_dict()["links"][0]["kind"] == "beam"


def test_beam_arm_refusal_names_the_command_and_what_works():
    exc = BeamArmError("uniform-beam")
    text = exc.refusal("simulate")
    assert "zerodyn simulate needs the closed loop" in text
    assert "zerodyn redefine" in text and "zerodyn poles --output" in text
    assert exc.exit_code == 2 and "\n" not in text


def test_a_motion_of_zero_amplitude_is_a_task_given(tmp_path):
    text = BEAM.replace("MODES", "2") + ("[task]\noutput = \"joint\"\nmotion = "
                                         "\"rest-to-rest\"\namplitude = 0\nduration = 1.0\n")
    p = load_config(_write(tmp_path, text))
    assert p.amplitude == (0.0, 0.0) and p.to_dict()["amplitude"] == [0.0, 0.0]
    assert load_config("deluca-siciliano").amplitude is None


def test_beam_params_from_python_refuse_a_wrong_type():
    link = BeamLinkParams(0.5, 0.2, 1.0, 2)
    with pytest.raises(ParamsError, match="initial_pose = 0.0 must be a list"):
        BeamParams((link,), initial_pose=0.0)
    with pytest.raises(ParamsError, match="amplitude = 'big' must be a number or a list"):
        BeamParams((link,), output="tip", motion="rest-to-rest", amplitude="big",
                   duration=1.0)
    with pytest.raises(ParamsError, match="must be a tuple of at least one BeamLinkParams"):
        BeamParams([link])
