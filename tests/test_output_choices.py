"""zerodyn outputs: the extra-output choices of an n-link arm."""

import json

import numpy as np
import pytest

from zerodyn.analysis.output_choices import choice_names, output_choices
from zerodyn.params import load_params


@pytest.fixture(scope="module")
def choices():
    return {c.outputs: c for c in output_choices(load_params("three-link"), points=41)}


def test_every_choice_is_listed_once():
    assert choice_names(3) == [(n,) for n in ("theta1", "theta2", "theta3", "body1",
                                              "body2", "body3")]
    assert len(choice_names(4)) == 28                  # 8 names, 2 of them: C(8, 2)


def test_the_shoulder_choice_has_the_per_link_pairs_of_the_closed_form(choices):
    """With θ1 held and the decoupled stiffness model the three per-link pairs
    ω_i² = k_i / I_i* are zero-dynamics poles exactly (docs: the closed form for n
    links); the closed form here is computed from the link data alone."""
    from zerodyn.analysis.closed_form import link_mode_omega_squared

    c = choices[("theta1",)]
    assert c.regular and c.verdict_at_rest == "marginal"
    w = np.array(c.frequencies_at_rest)
    for v in np.sqrt(link_mode_omega_squared(load_params("three-link"))):
        assert np.min(np.abs(w - v)) < 1e-7 * v


def test_refused_and_accepted_choices_agree_with_the_task_itself(choices):
    """A choice listed as refused is refused by Task.from_params with the same reason;
    one listed as regular builds its task."""
    from zerodyn.control.outputs import SingularTaskError
    from zerodyn.task import Task

    p = load_params("three-link")
    for names, c in choices.items():
        if c.regular:
            assert c.sigma_min > 1e-3
            Task.from_params(p.replace(extra_outputs=names))
        else:
            with pytest.raises(SingularTaskError) as e:
                Task.from_params(p.replace(extra_outputs=names))
            assert e.value.reason in c.reason
    ordered = [c for c in output_choices(p, points=41)]
    regular = [c.sigma_min for c in ordered if c.regular]
    assert regular == sorted(regular, reverse=True)
    assert [c.regular for c in ordered] == sorted((c.regular for c in ordered),
                                                  reverse=True)


def test_the_command_prints_json(capsys):
    from zerodyn.cli import main

    assert main(["outputs", "--config", "three-link", "--points", "21", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["n_links"] == 3 and d["configured"] == ["theta2"]
    assert {tuple(c["outputs"]) for c in d["choices"]} == set(choice_names(3))


def test_a_singular_pose_jacobian_is_refused_naming_it(tmp_path):
    """Holding theta1 and body1 (= theta1) gives the pose Jacobian [E J_r; c] two equal
    rows: Newton has no step, and the task's poses are refused with the row-normalised
    smallest singular value (0 up to rounding) instead of numpy's LinAlgError. (A
    configuration refuses this pair when it is read; the poses are asked for it
    directly, on a 4-link arm configured with theta2, theta3.)"""
    from zerodyn.control.outputs import (SingularTaskError, extra_outputs,
                                         extra_trajectories, task_poses)
    from zerodyn.model import ArmModel
    from zerodyn.params import shipped_configs
    from zerodyn.constraints import Constraint
    from zerodyn.trajectories import paper_position_trajectory

    text = shipped_configs()["three-link"].read_text()
    tool = text[text.index("[[arm.links]]        # link 3"):text.index("[simulation]")]
    text = (text.replace(tool, tool + tool.replace("# link 3", "# link 4"))
            .replace('extra_outputs = ["theta2"]', 'extra_outputs = ["theta2", "theta3"]')
            .replace("extra_changes = [0.0]", "extra_changes = [0.0, 0.0]")
            .replace("initial_joints = [0.6]", "initial_joints = [-0.15, 0.6]"))
    path = tmp_path / "four.toml"
    path.write_text(text)
    params = load_params(str(path))
    assert params.n_links == 4
    arm = ArmModel(params)
    outs = extra_outputs(["theta1", "body1"], 4)
    with pytest.raises(SingularTaskError, match="its Jacobian is singular") as info:
        task_poses(arm, outs, paper_position_trajectory(), extra_trajectories(outs, arm.x0),
                   Constraint.plane_y(-0.3), [0.0, 0.1])
    assert "pose Jacobian" in str(info.value)
    assert info.value.t == 0.0 and info.value.sigma_min < 1e-12


def test_a_choice_the_configuration_refuses_is_listed_as_refused(monkeypatch):
    """A choice that Params refuses (on a 4-link arm theta1 with body1, which do not fix
    the undeflected pose; here, to keep to the three-link model, a pair of names on a
    three-link arm, refused for its count) is listed as refused with the reason
    instead of ending the command (the 4-link arm's theta1/body1 was a LinAlgError)."""
    import zerodyn.analysis.output_choices as oc

    monkeypatch.setattr(oc, "choice_names", lambda n: [("theta2",), ("theta1", "body1")])
    out = {c.outputs: c for c in oc.output_choices(load_params("three-link"), points=11)}
    refused = out[("theta1", "body1")]
    assert not refused.regular and refused.sigma_min is None
    assert "needs 1 extra output" in refused.reason
    assert out[("theta2",)].regular


def test_a_singular_newton_step_lists_the_choice_as_refused(monkeypatch):
    """Where the undeflected poses meet a singular Newton matrix (numpy's LinAlgError,
    as theta1 with body1 did before the configuration refused them), the choice is
    listed as refused and the other choices are still checked."""
    import zerodyn.analysis.output_choices as oc
    import zerodyn.control.outputs as co

    real = co.check_task

    def check(arm, extra, *args, **kwargs):
        if extra[0].name == "theta3":
            raise np.linalg.LinAlgError("Singular matrix")
        return real(arm, extra, *args, **kwargs)

    monkeypatch.setattr(co, "check_task", check)
    monkeypatch.setattr(oc, "choice_names", lambda n: [("theta2",), ("theta3",)])
    out = {c.outputs: c for c in oc.output_choices(load_params("three-link"), points=11)}
    assert out[("theta2",)].regular
    assert not out[("theta3",)].regular and "singular Newton step" in out[("theta3",)].reason
