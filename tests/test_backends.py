"""Where the jobs of a study run: the backend chosen, outcomes of the serial and
local backends, and the one-time warm-up of a worker (kernels loaded once, neither
sympy nor python-control imported)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from zerodyn.studies import backends
from zerodyn.studies.backends import Job, LokyBackend, SerialBackend, make_backend
from zerodyn.studies.grid import SweepError

REPO = Path(__file__).resolve().parent.parent


def _square(x):
    return x * x


def _worker_state(_):
    """What a job sees in its worker before it imports anything itself."""
    from zerodyn import model

    return (os.getpid(), "sympy" in sys.modules, "control" in sys.modules,
            sorted(model._LIBRARIES))


def test_the_backend_follows_workers_scheduler_and_jobs():
    assert make_backend(1, None, 10).name == "serial"
    assert make_backend(4, None, 1).name == "serial"          # one job: no pool
    assert make_backend(4, None, 3).name == "loky (3 workers)"
    assert make_backend(None, "tcp://127.0.0.1:1", 3).name == "dask tcp://127.0.0.1:1"


@pytest.mark.parametrize("workers, scheduler, match", [
    (0, None, "workers = 0 must be an integer >= 1"),
    (True, None, "workers = True"),
    (2, "tcp://127.0.0.1:1", "workers does not apply with a scheduler"),
    (None, " ", "must be an address like tcp://host:port"),
])
def test_bad_workers_or_scheduler_are_refused(workers, scheduler, match):
    with pytest.raises(SweepError, match=match):
        backends.check_workers(workers, scheduler)


def test_serial_outcomes_come_in_order():
    jobs = [Job(f"j{i}", f"job {i}", (i,)) for i in range(4)]
    with SerialBackend() as backend:
        out = list(backend.run(_square, jobs))
    assert [(o.job.key, o.result, o.lost) for o in out] == [
        ("j0", 0, None), ("j1", 1, None), ("j2", 4, None), ("j3", 9, None)]


def test_a_local_worker_is_warmed_once_and_imports_neither_sympy_nor_control():
    jobs = [Job(f"j{i}", f"job {i}", (i,)) for i in range(6)]
    with LokyBackend(2) as backend:
        out = list(backend.run(_worker_state, jobs))
    assert {o.lost for o in out} == {None} and len(out) == 6
    for pid, sympy, control, libraries in (o.result for o in out):
        assert pid != os.getpid()
        assert not sympy and not control
        assert 2 in libraries                  # loaded by the warm-up, before any job


def test_warm_worker_in_a_fresh_process():
    code = ("import sys\n"
            "from zerodyn.studies.backends import warm_worker\n"
            "from zerodyn import model\n"
            "warm_worker((2,))\n"
            "print('sympy' in sys.modules, 'control' in sys.modules, "
            "'matplotlib' in sys.modules, sorted(model._LIBRARIES))\n")
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, timeout=300, check=True).stdout.strip().split(maxsplit=3)
    assert out == ["False", "False", "False", "[2]"], out
