"""Outputs: strict JSON, atomic writes, checked paths, locked folders."""

import json
import os

import numpy as np
import pytest

from zerodyn.errors import OutputBusyError, OutputPathError
from zerodyn.files import (NON_FINITE_LISTED, OutputFolder, check_output_file,
                             check_output_folder, dumps, write_json, write_text_atomic)


def strict(text):
    def refuse(name):
        raise AssertionError(f"non-standard constant {name}")

    return json.loads(text, parse_constant=refuse)


def test_dumps_policy():
    d = strict(dumps({"a": float("inf"), "b": [1.0, float("nan"), np.float64(-np.inf)],
                      "c": np.arange(3), "d/e": {"f": np.float32(2.5)}, "g": np.bool_(True)}))
    assert d["a"] is None and d["b"] == [1.0, None, None] and d["c"] == [0, 1, 2]
    assert d["non_finite"] == {"/a": "inf", "/b/1": "nan", "/b/2": "-inf"}
    assert d["non_finite_count"] == 3 and d["d/e"] == {"f": 2.5} and d["g"] is True
    assert "non_finite" not in strict(dumps({"a": 1.0}))


def test_dumps_lists_a_bounded_number_of_values():
    d = strict(dumps({"x": [float("nan")] * (NON_FINITE_LISTED + 5)}))
    assert len(d["non_finite"]) == NON_FINITE_LISTED
    assert d["non_finite_count"] == NON_FINITE_LISTED + 5


def test_dumps_refuses_complex():
    with pytest.raises(TypeError, match="/p: complex"):
        dumps({"p": 1 + 2j})


def test_atomic_write_leaves_no_temporary(tmp_path):
    write_json(tmp_path / "a.json", {"x": np.inf})
    write_text_atomic(tmp_path / "a.json", "{}\n")
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]


def test_check_output_file(tmp_path):
    assert check_output_file(tmp_path / "a.csv", option="--csv") == tmp_path / "a.csv"
    assert list(tmp_path.iterdir()) == []                  # the probe is gone
    with pytest.raises(OutputPathError, match="does not exist"):
        check_output_file(tmp_path / "no" / "a.csv", option="--csv")
    with pytest.raises(OutputPathError, match="is a folder"):
        check_output_file(tmp_path, option="--csv")
    with pytest.raises(OutputPathError, match="must end in .png"):
        check_output_file(tmp_path / "a.jpg", option="--plot", suffixes=(".png",))
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputPathError, match="is not a folder"):
        check_output_file(tmp_path / "f" / "a.csv", option="--csv")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        with pytest.raises(OutputPathError, match="is not writable"):
            check_output_file(ro / "a.csv", option="--csv")
    finally:
        ro.chmod(0o755)


def test_check_output_folder(tmp_path):
    check_output_folder(tmp_path / "a" / "b", option="--out")
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputPathError, match="exists and is not a folder"):
        check_output_folder(tmp_path / "f", option="--out")
    with pytest.raises(OutputPathError, match="is a file, not a folder"):
        check_output_folder(tmp_path / "f" / "sub", option="--out")


def test_output_folder_removes_what_it_created_if_empty(tmp_path):
    with OutputFolder(tmp_path / "a" / "b"):
        assert (tmp_path / "a" / "b").is_dir()
    assert not (tmp_path / "a").exists()
    with OutputFolder(tmp_path / "c"):
        (tmp_path / "c" / "kept.txt").write_text("x")
    assert (tmp_path / "c" / "kept.txt").exists()


def test_output_folder_is_exclusive(tmp_path):
    with OutputFolder(tmp_path / "o"):
        with pytest.raises(OutputBusyError, match="another zerodyn run"):
            with OutputFolder(tmp_path / "o"):
                pass
    with OutputFolder(tmp_path / "o"):     # free again
        pass


def test_atomic_file_flushes_before_it_renames(tmp_path, monkeypatch):
    """write, fsync, rename: the data reach the disk before the new name points at them."""
    from zerodyn import files

    calls = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(os, "fsync", lambda fd: (calls.append("fsync"), real_fsync(fd))[1])
    monkeypatch.setattr(os, "replace",
                        lambda a, b: (calls.append("replace"), real_replace(a, b))[1])
    target = tmp_path / "out.json"
    files.write_text_atomic(target, "{}")
    assert calls == ["fsync", "replace"]
    assert target.read_text() == "{}"
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]


def test_model_cache_lives_in_the_platform_cache_folder(tmp_path, monkeypatch):
    """Without ZERODYN_CACHE_DIR the cache is the XDG user cache folder on Linux."""
    import sys

    from zerodyn.symbolic.codegen import cache_dir

    monkeypatch.delenv("ZERODYN_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    if sys.platform.startswith("linux"):
        assert cache_dir() == tmp_path / "zerodyn"
    monkeypatch.setenv("ZERODYN_CACHE_DIR", str(tmp_path / "mine"))
    assert cache_dir() == tmp_path / "mine"
