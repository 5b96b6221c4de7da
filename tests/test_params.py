"""Parameters: defaults from the paper, validation that names the field, TOML loading."""

import math

import pytest

from zerodyn.params import Params, ParamsError, load_params


def test_defaults_are_the_papers_table_1_and_section_5():
    p = Params()
    assert (p.l1, p.l2, p.m1, p.m2) == (0.724, 0.725, 4.10, 1.30)
    assert (p.EI1, p.EI2, p.I1, p.I2) == (288.8, 41.4, 1.73e-2, 2.22e-3)
    assert (p.Im1, p.Im2, p.N1, p.N2) == (1.0e-4, 1.0e-4, 75.0, 75.0)
    assert (p.env_stiffness, p.env_damping, p.surface_y) == (15000.0, 2000.0, -0.3)
    assert (p.K_Pt, p.K_Pa, p.K_Pv, p.K_Pp, p.K_Fv, p.K_Fp) == (50, 5e3, 4e4, 3e6, 20, 8e3)
    assert p.sampling_period == 2e-3 and p.stiffness_model == "decoupled"


@pytest.mark.parametrize("model, expected", [
    ("decoupled", lambda EI, l: (3 * EI / l**3, 0.0, EI / l)),
    ("cantilever", lambda EI, l: (12 * EI / l**3, -6 * EI / l**2, 4 * EI / l)),
])
def test_link_stiffness_models(model, expected):
    p = Params(stiffness_model=model)
    for link, (EI, l) in ((1, (p.EI1, p.l1)), (2, (p.EI2, p.l2))):
        assert p.link_stiffness(link) == pytest.approx(expected(EI, l), rel=1e-15)


def test_cantilever_stiffness_inverts_the_beam_tip_compliance():
    # independent reference: tip compliance of a clamped-free beam (force and moment)
    import numpy as np
    p = Params(stiffness_model="cantilever")
    EI, l = p.EI2, p.l2
    compliance = np.array([[l**3 / 3, l**2 / 2], [l**2 / 2, l]]) / EI
    kb, ke, kd = p.link_stiffness(2)
    assert np.allclose(np.array([[kb, ke], [ke, kd]]) @ compliance, np.eye(2), atol=1e-12)


@pytest.mark.parametrize("field, value, words", [
    ("m2", 0.0, "m2 = 0.0 must be positive"),
    ("l1", -0.5, "l1 = -0.5 must be positive"),
    ("EI2", math.nan, "EI2 = nan must be finite"),
    ("Im1", 0.0, "Im1 = 0.0 must be positive"),
    ("I2", -1e-3, "I2 = -0.001 must be positive"),
    ("sampling_period", 0.0, "sampling_period = 0.0 must be positive"),
    ("m1", "heavy", "m1 = 'heavy' must be a number, not str"),
    ("N2", True, "N2 = True must be a number, not bool"),
    ("stiffness_model", "stiff", "stiffness_model = 'stiff' is not one of"),
    ("damping_ratio", -0.1, "damping_ratio = -0.1 must be >= 0.0"),
])
def test_bad_values_are_refused_naming_field_and_value(field, value, words):
    with pytest.raises(ParamsError, match=words.replace("(", r"\(").replace(")", r"\)")):
        Params(**{field: value})


def test_replace_validates_and_refuses_unknown_names():
    assert Params().replace(EI2=10.0).EI2 == 10.0
    with pytest.raises(ParamsError, match="unknown parameter 'EI3'"):
        Params().replace(EI3=1.0)
    with pytest.raises(ParamsError, match="m2 = -1"):
        Params().replace(m2=-1)


def test_toml_round_trip_and_errors(tmp_path):
    import tomli_w
    p = Params(EI2=20.0, stiffness_model="cantilever", damping_ratio=0.02)
    f = tmp_path / "c.toml"
    f.write_bytes(tomli_w.dumps(p.to_toml_dict()).encode())
    assert load_params(f) == p
    f.write_text("[arm]\nm3 = 1.0\n")
    with pytest.raises(ParamsError, match=r"unknown key 'm3' in \[arm\]"):
        load_params(f)
    f.write_text("[motors]\nIm1 = 1.0\n")
    with pytest.raises(ParamsError, match=r"unknown section \[motors\]"):
        load_params(f)
    f.write_text("[arm]\nm2 = 0\n")
    with pytest.raises(ParamsError, match="m2 = 0 must be positive"):
        load_params(f)
    f.write_text("[arm\n")
    with pytest.raises(ParamsError, match="not valid TOML"):
        load_params(f)
    with pytest.raises(ParamsError, match="cannot read config"):
        load_params(tmp_path / "missing.toml")


def test_digest_changes_with_any_value():
    assert Params().digest() == Params().digest()
    assert Params().digest() != Params(N2=74.0).digest()
