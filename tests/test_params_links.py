"""Arms as data: ``[[arm.links]]`` tables, the 2-link shorthand, shipped configurations,
and one clear line for each bad description."""

from __future__ import annotations

import json

import numpy as np
import pytest

from zerodyn.cli import main
from zerodyn.params import (Link, Params, ParamsError, load_params, resolve_config,
                            shipped_configs)

PAPER_LINKS = """
[[arm.links]]
l = 0.724
m = 4.10
EI = 288.8
I = 1.73e-2
Im = 1.0e-4
N = 75.0

[[arm.links]]
l = 0.725
m = 1.30
EI = 41.4
I = 2.22e-3
Im = 1.0e-4
N = 75.0
"""

THIRD = """
[[arm.links]]
l = 0.35
m = 0.8
EI = 41.4
I = 2.22e-3
Im = 1.0e-4
N = 50.0
"""


def _load(tmp_path, text):
    path = tmp_path / "arm.toml"
    path.write_text(text)
    return load_params(path)


def test_two_links_as_tables_are_the_paper_defaults(tmp_path):
    p = _load(tmp_path, PAPER_LINKS)
    assert p == Params() and p.digest() == Params().digest()
    assert load_params("paper") == Params()
    assert [link.to_dict() for link in p.links][1] == dict(l=0.725, m=1.30, EI=41.4,
                                                          I=2.22e-3, Im=1.0e-4, N=75.0)


def test_n2_from_tables_reproduces_the_default_model_numbers(tmp_path):
    from zerodyn.model import ArmModel

    a, b = ArmModel(_load(tmp_path, PAPER_LINKS)), ArmModel(Params())
    rng = np.random.default_rng(0)
    q, qd = a.x0 + np.r_[0, 0, rng.normal(0, 1e-2, 4)], rng.normal(0, 1, 6)
    da, db = a.dynamics(q, qd), b.dynamics(q, qd)
    for name in ("M", "h", "J"):
        np.testing.assert_allclose(getattr(da, name), getattr(db, name), rtol=1e-9, atol=0)
    np.testing.assert_array_equal(a.x0, b.x0)


def test_three_links_and_their_task(tmp_path):
    p = _load(tmp_path, PAPER_LINKS + THIRD + '\n[task]\nextra_outputs = ["theta2"]\n')
    assert p.n_links == 3 and p.links[2] == Link(l=0.35, m=0.8, EI=41.4, I=2.22e-3,
                                                 Im=1.0e-4, N=50.0)
    assert len(p.model_vector()) == 3 * 8
    assert p.replace(**{"links.3.EI": 10.0}).links[2].EI == 10.0
    assert p.replace(**{"links.2.EI": 10.0}).EI2 == 10.0


@pytest.mark.parametrize("text, message", [
    ("[arm]\nlinks = []\n", "no links"),
    (PAPER_LINKS.split("[[arm.links]]")[0] + "[[arm.links]]" + PAPER_LINKS.split(
        "[[arm.links]]")[1], "1 link: hybrid position/force control needs at least two"),
    (PAPER_LINKS.replace("EI = 41.4\n", ""), "link 2: missing key 'EI'"),
    (PAPER_LINKS.replace("EI = 41.4", "EJ = 41.4"), "link 2: unknown key 'EJ'"),
    (PAPER_LINKS.replace("EI = 41.4", "EI = -41.4"), "link 2: link key EI = -41.4 must be"),
    ("[arm]\nl1 = 0.7\n" + PAPER_LINKS, "both given"),
    (PAPER_LINKS + THIRD, "an arm of 3 links needs 1 extra output"),
    (PAPER_LINKS + THIRD + '[task]\nextra_outputs = ["theta4"]\n', "'theta4' is not one of"),
    (PAPER_LINKS + '[task]\nextra_outputs = ["theta1"]\n', "a 2-link arm has no extra"),
    (PAPER_LINKS + THIRD + '[task]\nextra_outputs = ["theta2"]\ninitial_joints = [1, 2]\n',
     r"initial_joints = \[1.0, 2.0\] must give 1 value "),
])
def test_bad_descriptions_are_refused_in_one_line(tmp_path, text, message):
    with pytest.raises(ParamsError, match=message) as info:
        _load(tmp_path, text)
    assert "\n" not in str(info.value)


def test_unreachable_pose_is_refused_in_one_line(tmp_path, capsys):
    path = tmp_path / "short.toml"
    path.write_text(PAPER_LINKS.replace("l = 0.725", "l = 0.3"))
    assert main(["model", "--config", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "out of reach" in err and "\n" not in err


def test_shipped_configurations_by_name_and_in_the_cli(capsys):
    assert set(shipped_configs()) >= {"paper", "three-link"}
    assert resolve_config("three-link") == shipped_configs()["three-link"]
    with pytest.raises(ParamsError, match="shipped: .*three-link"):
        resolve_config("four-link")
    assert main(["configs", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["configs"]
    assert {r["name"]: r["n_links"] for r in rows}["three-link"] == 3
    assert main(["model", "--config", "three-link", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["outputs"] == ["tip_tangent", "tip_normal", "theta2"]
    assert d["relative_degrees"] == [4, 4, 2]
    assert len(d["parameters"]["links"]) == 3 and d["parameters"]["links"][2]["N"] == 50.0
    assert len(d["x0"]) == 9 and np.allclose(d["tip_position_m"], [1.2, -0.3])


def test_model_json_keeps_its_keys_for_the_paper(capsys):
    assert main(["model", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    for key in ("parameters", "assumed_parameters", "state_names", "x0", "elbow_position_m",
                "tip_position_m", "mass_matrix", "stiffness_matrix",
                "natural_frequencies_rad_s"):
        assert key in d
    assert d["outputs"] == ["tip_tangent", "tip_normal"] and d["relative_degrees"] == [4, 4]
    assert d["parameters"]["EI2"] == 41.4 and len(d["parameters"]["links"]) == 2


def test_rows_list_every_link_and_the_task_and_mark_only_assumptions_in_force():
    """A 4-link arm: every link's six keys and the [task] lists are rows; no link key
    is marked, not even Im2 and N1 at the paper arm's assumed values (a link table
    gives all six keys, so they are the description's); the paper's own arm keeps
    its marks."""
    from zerodyn.params import LINK_FIELDS, Link, Params

    base = Params()
    links = [Link(l=0.5, m=2.0, EI=300.0, I=0.01, Im=2e-4, N=75.0),
             Link(l=0.5, m=1.5, EI=120.0, I=0.01, Im=1e-4, N=60.0),
             Link(l=0.35, m=0.8, EI=80.0, I=0.002, Im=1e-4, N=50.0),
             Link(l=0.3, m=0.5, EI=60.0, I=0.002, Im=1e-4, N=50.0)]
    p = Params.with_links(links, extra_outputs=("theta2", "theta3"))
    rows = {r["name"]: r for r in p.rows()}
    for i in (3, 4):
        for key in LINK_FIELDS:
            assert rows[f"links.{i}.{key}"]["value"] == getattr(links[i - 1], key)
    assert rows["Im1"]["value"] == 2e-4 and not rows["Im1"]["assumed"]
    assert rows["N2"]["value"] == 60.0 and not rows["N2"]["assumed"]
    assert rows["Im2"]["value"] == base.Im2 and rows["N1"]["value"] == base.N1
    assert not any(r["assumed"] for name, r in rows.items()
                   if name.startswith("links.") or name[:-1] in LINK_FIELDS)
    paper = {r["name"]: r["assumed"] for r in base.rows()}
    assert paper["Im1"] and paper["Im2"] and paper["N1"] and paper["N2"]
    assert rows["extra_outputs"]["value"] == ["theta2", "theta3"]
    assert len([r for r in p.rows() if r["name"].startswith("links.")]) == 12


def test_model_text_names_every_link(capsys):
    from zerodyn.cli import main

    assert main(["model", "--config", "three-link"]) == 0
    text = capsys.readouterr().out
    assert "links.3.EI       =       41.4" in text and "extra_outputs    = ['theta2']" in text


def test_extra_outputs_that_do_not_fix_an_undeflected_pose_are_refused_with_the_relation():
    """Every choice of three extra outputs of a 5-link arm (C(10, 3) = 120): refused
    exactly when the rows of the names over θ1 … θ5 at δ = φ = 0 (numpy's rank of the
    0/1 matrix, exact for it) are dependent, and the relation the message states holds
    on those rows."""
    import itertools
    import re

    from zerodyn.params import ExtraOutputsError

    def row(name):
        i = int(name[-1])
        return np.array([float(j == i) if name.startswith("theta") else float(j <= i)
                         for j in range(1, 6)])

    links = [Link(l=0.3, m=1.0, EI=100.0, I=0.01, Im=1e-4, N=50.0)] * 5
    names = [f"{k}{i}" for k in ("theta", "body") for i in range(1, 6)]
    refused = 0
    for choice in itertools.combinations(names, 3):
        dependent = np.linalg.matrix_rank(np.array([row(n) for n in choice])) < 3
        try:
            Params.with_links(links, extra_outputs=choice, initial_joints=(0.3, 0.2, 0.1))
        except ExtraOutputsError as exc:
            assert dependent, choice
            refused += 1
            lhs, rhs = re.search(r"checked, (\w+) = (.+)$", str(exc)).groups()
            total = np.zeros(5)
            for sign, name in re.findall(r"([+-]?)\s*(\w+)", rhs):
                total += -row(name) if sign == "-" else row(name)
            np.testing.assert_array_equal(total, row(lhs))
        else:
            assert not dependent, choice
    # theta1 with body1 and any third name (8), body_{i-1} body_i theta_i for
    # i = 2 … 5 (4), and theta1 theta2 body2 (body2 = theta1 + theta2): 13
    assert refused == 13
