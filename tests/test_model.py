"""Numeric model: energy conservation, initial state, locked modes, compiled-cache safety."""

import json
import os

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from zerodyn.model import ArmModel, ModelError
from zerodyn.params import Params
from zerodyn.symbolic import codegen


@pytest.fixture(scope="module")
def arm():
    return ArmModel(Params())


@pytest.mark.parametrize("stiffness_model", ["decoupled", "cantilever"])
def test_free_motion_conserves_energy(stiffness_model):
    # τ = 0, F = 0, no damping: eq (5) + eq (6) is a first integral. The energies come
    # from their own kernel (eq 5 written from the kinematics, not from M).
    arm = ArmModel(Params(stiffness_model=stiffness_model))
    rng = np.random.default_rng(7)
    q0 = arm.x0 + np.r_[0.0, 0.0, rng.normal(0, 5e-3, 4)]
    qd0 = rng.normal(0, 0.5, 6)

    def f(t, X):
        return np.r_[X[6:], arm.forward_dynamics(X[:6], X[6:], np.zeros(2), np.zeros(2),
                                                 damping=False)]

    sol = solve_ivp(f, (0, 2.0), np.r_[q0, qd0], method="DOP853", rtol=1e-11, atol=1e-13,
                    t_eval=np.linspace(0, 2, 201))
    assert sol.success
    E = np.array([sum(arm.energy(X[:6], X[6:])) for X in sol.y.T])
    drift = np.max(np.abs(E - E[0])) / E[0]
    assert drift < 1e-6, drift
    # the motion is not trivial: energy is exchanged between kinetic and potential
    T = np.array([arm.energy(X[:6], X[6:])[0] for X in sol.y.T])
    assert T.max() - T.min() > 1e-3 * E[0]


def test_initial_state_puts_tip_on_surface_with_elbow_above(arm):
    x0 = arm.x0
    assert np.allclose(arm.tip_position(x0), [1.2, -0.3], atol=1e-12)
    assert x0[1] < 0 and np.all(x0[2:] == 0)
    assert arm.elbow_position(x0)[1] > -0.3          # negative elbow stays out of the environment
    up = ArmModel(Params(elbow="positive")).x0
    assert up[1] > 0 and ArmModel(Params(elbow="positive")).elbow_position(up)[1] < -0.3


def test_unreachable_tip_is_refused(arm):
    with pytest.raises(ModelError, match="out of reach"):
        arm.inverse_kinematics((2.0, 0.0))


def test_wrong_shape_is_refused(arm):
    with pytest.raises(ModelError, match=r"q must have shape \(6,\)"):
        arm.mass_matrix(np.zeros(5))


def test_locked_modes_match_single_link_limits():
    # Analytic limit: with a huge link-1 stiffness and a tiny link-2 mass the locked
    # arm decouples; link 2's decoupled springs then give ω = sqrt(Kb2/m2) and
    # sqrt(Kd2/I2) exactly (δ2 and φ2 are uncoupled in the decoupled model when the
    # tip body sits on the beam end and link 1 is rigid).
    p = Params(EI1=1e9)
    arm = ArmModel(p)
    omega, _ = arm.locked_modes()
    kb2, _, kd2 = p.link_stiffness(2)
    expected = sorted([np.sqrt(kb2 / p.m2), np.sqrt(kd2 / p.I2)])
    assert omega[:2] == pytest.approx(expected, rel=1e-6)


def test_modal_damping_gives_each_locked_mode_the_ratio():
    arm = ArmModel(Params(damping_ratio=0.03))
    omega, shapes = arm.locked_modes()
    C = arm.damping_matrix[2:, 2:]
    modal = shapes.T @ C @ shapes
    assert np.allclose(np.diag(modal), 2 * 0.03 * omega, rtol=1e-10)
    assert np.allclose(modal - np.diag(np.diag(modal)), 0, atol=1e-9 * omega.max())
    assert np.all(arm.damping_matrix[:2] == 0)


# ---------------------------------------------------------------- compiled cache
def _tiny_specs(symbolic=True):
    import sympy as sp
    x = sp.symbols("x0:2")
    exprs = (x[0] ** 2 + sp.sin(x[1]), x[0] * x[1]) if symbolic else ()
    return [codegen.KernelSpec("tiny", (("x", 2),), (("y", (2,)),),
                               (x,) if symbolic else (), exprs)]


def test_cache_is_reused_and_a_corrupt_or_stale_entry_is_rebuilt(tmp_path, monkeypatch):
    monkeypatch.setenv("ZERODYN_CACHE_DIR", str(tmp_path))
    calls = []

    def specs(symbolic=True):
        if symbolic:
            calls.append(1)
        return _tiny_specs(symbolic)

    lib = codegen.build_or_load("tiny", "v1", specs)
    want = [1.5**2 + np.sin(0.5), 0.75]
    assert np.allclose(lib.call("tiny", [1.5, 0.5]), want)
    assert len(calls) == 1
    codegen.build_or_load("tiny", "v1", specs)
    assert len(calls) == 1                                   # warm: no derivation
    entry = next(p for p in tmp_path.iterdir() if p.is_dir() and p.name.startswith("tiny-"))
    # corrupt the library on disk (a new file: the loaded one stays mapped)
    (entry / "bad.so").write_bytes(b"garbage")
    os.replace(entry / "bad.so", entry / "kernels.so")
    lib = codegen.build_or_load("tiny", "v1", specs)
    assert len(calls) == 2 and np.allclose(lib.call("tiny", [1.5, 0.5]), want)
    manifest = json.loads((entry / "manifest.json").read_text())
    manifest["selftest"]["tiny"]["outputs"][0] += 1.0        # stored values disagree
    (entry / "manifest.json").write_text(json.dumps(manifest))
    codegen.build_or_load("tiny", "v1", specs)
    assert len(calls) == 3
    (entry / "manifest.json").write_text("{not json")       # unreadable manifest
    codegen.build_or_load("tiny", "v1", specs)
    assert len(calls) == 4
    codegen.build_or_load("tiny", "v2", specs)               # new definition: new key
    assert len(calls) == 5


def test_compiler_version_is_asked_once_per_compiler_binary(tmp_path, monkeypatch):
    # the cache key's compiler line comes from `cc --version` once, then from the
    # cache root's record of that binary; a changed binary (size, time) is asked again
    monkeypatch.setenv("ZERODYN_CACHE_DIR", str(tmp_path / "cache"))
    log = tmp_path / "asked"
    cc = tmp_path / "fakecc"
    cc.write_text(f"#!/bin/sh\necho x >> {log}\necho 'fakecc 1.0'\n")
    cc.chmod(0o755)
    assert codegen._compiler_version(str(cc)) == "fakecc 1.0"
    assert codegen._compiler_version(str(cc)) == "fakecc 1.0"
    assert log.read_text().count("x") == 1
    cc.write_text(f"#!/bin/sh\necho x >> {log}\necho 'fakecc 2.0 (new)'\n")
    os.utime(cc, ns=(1, 2_000_000_000))
    assert codegen._compiler_version(str(cc)) == "fakecc 2.0 (new)"
    assert log.read_text().count("x") == 2


def test_sympy_version_is_read_once_per_installation(tmp_path, monkeypatch):
    # the cache key's sympy line is importlib.metadata's answer, remembered under the
    # stat of sympy's __init__.py: a warm load does not look the metadata up again
    import importlib.metadata

    monkeypatch.setenv("ZERODYN_CACHE_DIR", str(tmp_path / "cache"))
    expected = importlib.metadata.version("sympy")
    assert codegen._sympy_version() == expected

    def refuse(name):
        raise AssertionError(f"metadata of {name} looked up again")

    monkeypatch.setattr(importlib.metadata, "version", refuse)
    assert codegen._sympy_version() == expected


def test_kernel_refuses_wrong_argument():
    arm = ArmModel()
    with pytest.raises(ValueError, match="argument 'q' must be a contiguous float64"):
        arm._dyn(np.zeros(5), np.zeros(6), arm.p)


def test_batched_kernels_equal_the_point_by_point_calls():
    # name_batch evaluates the same generated function at stacked points: rows equal
    # the single calls; a shared argument (1-D) is used by every point
    arm = ArmModel()
    rng = np.random.default_rng(11)
    q = arm.x0 + 0.1 * rng.normal(size=(5, 6))
    qd = rng.normal(size=(5, 6))
    tau, F = rng.normal(size=(5, 2)), rng.normal(size=(5, 2)) * 10
    d = arm.dynamics_batch(q, qd)
    acc = arm.forward_dynamics_batch(q, qd, tau, F)
    hm = arm.hybrid_terms_batch(q)
    for k in range(5):
        one = arm.dynamics(q[k], qd[k])
        for name in ("M", "h", "J", "tip", "Jdot_qd"):
            np.testing.assert_allclose(d[name][k], getattr(one, name), rtol=1e-14, atol=0)
        want = arm.forward_dynamics(q[k], qd[k], tau[k], F[k])
        np.testing.assert_allclose(acc[k], want, rtol=0, atol=1e-12 * np.abs(want).max())
        np.testing.assert_allclose(hm.M0[k], arm.hybrid_terms(q[k]).M0, rtol=1e-14, atol=0)
    with pytest.raises(ValueError, match="argument 'qd' has 4 points, another 5"):
        arm._dyn_batch(q, np.ascontiguousarray(qd[:4]), arm.p)
    with pytest.raises(ValueError, match=r"shape \(6,\) or \(count, 6\)"):
        arm._dyn_batch(q, np.zeros((5, 7)), arm.p)
