"""What zerodyn refuses and why: the fault and bad-input suite.

Every row of :data:`CASES` is one bad input or fault. For each, the test asserts the
exit code (the contract of :mod:`zerodyn.errors`), the one-line message (it names the
field or the cause) and that no partial or corrupt output is left behind: the
working folder holds exactly the files the case set up (plus those it is documented
to keep). The docs page ``docs/refusals.md`` is generated from this table by
``docs/generate_refusals.py``; :func:`test_docs_page_is_generated_from_this_table`
keeps them in step.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from zerodyn.cli import main
from zerodyn.errors import exit_code
from zerodyn.reporting.report import REPORT_FILES

ROOT = Path(__file__).resolve().parents[1]
UNSTABLE = "[arm]\nIm2 = 3e-4\n"          # (N2 - 1) Im2 > I1: a real zero-dynamics pair
STIFF = "[arm]\nEI1 = 40000.0\nEI2 = 6000.0\n"   # elastic modes above pi/T at 2 ms
#: two links, the first a beam; KIND and MODES of the second are filled in by a case
BEAM_TWO = ("[[arm.links]]\nkind = \"beam\"\nl = 0.5\nrho = 0.2\nEI = 1.0\nmodes = 2\n"
            "[[arm.links]]\nKIND\nl = 0.5\nrho = 0.2\nEI = 1.0\nMODES\n")


@dataclass(frozen=True)
class Case:
    """One row of the table.

    ``argv`` runs the command (``{tmp}`` is the case's working folder); ``api`` is
    instead a function of the working folder that calls the library. ``files`` are
    created before the run (name -> text; a name ending in ``/`` is a folder, ``ro/``
    a read-only folder). ``keeps`` are the outputs the case is documented to leave.
    ``stream`` is where the message is looked for. ``env`` is set for the run;
    ``prepare(tmp)`` sets up more than files; ``subprocess`` runs the command in a
    fresh interpreter (for the compiled-model cache, loaded once per process). A
    folder named ``cache`` in the working folder is the compiled-model cache, not an
    output, and is left out of the comparison. In a ``subprocess`` case,
    ``stdout_to`` names the file standard output is redirected to (as ``> FILE``
    would), ``file_limit`` is the largest file the command may write, in bytes (as
    ``ulimit -f``), and ``stdout_closed`` runs it with standard output a pipe nobody
    reads (as ``| head`` once head has gone). ``server`` starts a TCP server on
    ``{port}`` for the run that greets every connection with those bytes (``b""``:
    it says nothing, as an HTTP server does).
    """

    id: str
    topic: str
    given: str
    code: int
    message: str
    why: str
    argv: tuple = ()
    api: object = None
    files: dict = field(default_factory=dict)
    keeps: tuple = ()
    stream: str = "err"
    env: dict = field(default_factory=dict)
    prepare: object = None
    subprocess: bool = False
    stdout_to: str | None = None
    file_limit: int | None = None
    stdout_closed: bool = False
    server: bytes | None = None


def _traj(a, b, name):
    from zerodyn.trajectories import PolynomialTrajectory

    shape = np.array([0, 0, 0, 0, 0, 126, -420, 540, -315, 70], dtype=float)
    c = (b - a) * shape
    c[0] += a
    return PolynomialTrajectory(tuple(c), t_end=4.0, t_start=0.0, name=name)


def _negative_force():
    from zerodyn.trajectories import PolynomialTrajectory, paper_force_trajectory

    return PolynomialTrajectory(tuple(-np.array(paper_force_trajectory().coeffs)),
                                t_end=4.0, t_start=0.0, name="pull")


def _cubic():
    from zerodyn.trajectories import PolynomialTrajectory

    return PolynomialTrajectory((1.2, 0.0, -0.45, 0.3), t_end=4.0, t_start=0.0, name="cubic")


def _simulate(**kw):
    from zerodyn.task import simulate_task

    return lambda tmp: simulate_task(**kw)


def _study(**kw):
    from zerodyn.analysis.stability import zero_dynamics_study

    return lambda tmp: zero_dynamics_study(points=5, **kw)


def _curve():
    from zerodyn.constraints import Constraint

    return Constraint.from_expressions("-0.3 - y - 0.1*(x - 1.2)**2", "x",
                                       reference_point=(1.2, -0.3))


def _line(point, angle):
    from zerodyn.constraints import Constraint

    return Constraint.line(point, angle)


TOWARD_BASE = float(np.arctan2(0.3, -1.2))     # from the start tip (1.2, -0.3) m to the base
SHORT = "[simulation]\nt_end = 0.2\n"


def _while_held(argv):
    """Run the command while another run holds its ``--out`` folder ``{tmp}/o``."""
    from zerodyn.files import OutputFolder

    def run(tmp):
        with OutputFolder(tmp / "o"):
            return main([a.format(tmp=tmp) for a in argv])

    return run


def _corrupt_model_cache(tmp: Path) -> None:
    from zerodyn.symbolic.codegen import cache_dir

    shutil.copytree(cache_dir(), tmp / "cache", ignore=shutil.ignore_patterns("*.lock"))
    for so in (tmp / "cache").glob("*/kernels.so"):
        with open(so, "ab") as fh:
            fh.write(b"not a shared object")


def _corrupt_sweep_record(tmp: Path) -> None:
    from zerodyn.params import Params

    cases = tmp / "s" / "cases"
    cases.mkdir(parents=True)
    (cases / f"{Params(t_end=0.2, EI2=30.0).digest()}.json").write_text('{"digest": ')

#: A four-link arm (its links from the shipped three-link arm's, a fourth added);
#: ``EXTRA`` stands for its two extra outputs.
FOUR_LINKS = "[arm]\n" + "".join(
    f"[[arm.links]]\nl = {l}\nm = {m}\nEI = {EI}\nI = {I}\nIm = 1e-4\nN = {N}\n"
    for l, m, EI, I, N in ((0.5, 3.0, 288.8, 1.2e-2, 75), (0.45, 2.0, 150.0, 1e-2, 75),
                           (0.35, 1.2, 80.0, 1e-2, 50), (0.25, 0.8, 41.4, 2.22e-3, 50))
) + ("[simulation]\nelbow = \"negative\"\n[task]\nextra_outputs = [EXTRA]\n"
     "extra_changes = [0.0, 0.0]\ninitial_joints = [0.6, 0.4]\n")

SSH_BANNER = b"SSH-2.0-OpenSSH_9.2p1 Debian-2\r\n"

CASES = [
    # ------------------------------------------------------------- parameters
    Case("negative-stiffness", "parameters", "`[arm] EI2 = -3`", 2,
         "EI2 = -3 must be positive", "a bending rigidity is positive",
         argv=("model", "--config", "{tmp}/c.toml"), files={"c.toml": "[arm]\nEI2 = -3\n"}),
    Case("unknown-key", "parameters", "`[arm] EI3 = 1` (a typo)", 2,
         "unknown key 'EI3' in [arm]", "a misspelt key would silently keep the default",
         argv=("model", "--config", "{tmp}/c.toml"), files={"c.toml": "[arm]\nEI3 = 1\n"}),
    Case("unknown-section", "parameters", "a `[motor]` section", 2,
         "unknown section [motor]", "sections are arm, environment, gains, simulation, "
         "damping", argv=("model", "--config", "{tmp}/c.toml"),
         files={"c.toml": "[motor]\nIm2 = 1\n"}),
    Case("text-number", "parameters", "`[arm] m2 = \"heavy\"`", 2,
         "m2 = 'heavy' must be a number", "parameters are numbers in SI units",
         argv=("model", "--config", "{tmp}/c.toml"), files={"c.toml": "[arm]\nm2 = \"heavy\"\n"}),
    Case("infinite-length", "parameters", "`[arm] l1 = inf`", 2, "l1 = inf must be finite",
         "TOML allows inf and nan; no physical length is", argv=("model", "--config",
                                                                "{tmp}/c.toml"),
         files={"c.toml": "[arm]\nl1 = inf\n"}),
    Case("overdamped", "parameters", "`[damping] damping_ratio = 1.5`", 2,
         "damping_ratio = 1.5 must be below 1", "the modal damping model is for lightly "
         "damped links", argv=("model", "--config", "{tmp}/c.toml"),
         files={"c.toml": "[damping]\ndamping_ratio = 1.5\n"}),
    Case("period-longer-than-task", "parameters", "`sampling_period = 5` with `t_end = 4`",
         2, "sampling_period = 5.0 must be shorter than t_end", "a run needs at least one "
         "sample", argv=("model", "--config", "{tmp}/c.toml"),
         files={"c.toml": "[simulation]\nsampling_period = 5.0\n"}),
    Case("unknown-stiffness-model", "parameters", "`stiffness_model = \"stiff\"`", 2,
         "stiffness_model = 'stiff' is not one of decoupled, cantilever",
         "the two readings of eq (4) are named choices", argv=("model", "--config",
                                                              "{tmp}/c.toml"),
         files={"c.toml": "[arm]\nstiffness_model = \"stiff\"\n"}),
    Case("missing-config", "parameters", "`--config nowhere.toml`", 2,
         "cannot read config", "the file does not exist",
         argv=("model", "--config", "{tmp}/nowhere.toml")),
    Case("latin-1-config", "parameters", "a config with a Latin-1 byte (`# café` "
         "saved as Latin-1)", 2, "is not UTF-8 text (byte 0xe9 at offset 5)",
         "TOML files are UTF-8 (it was an internal UnicodeDecodeError)",
         argv=("model", "--config", "{tmp}/c.toml"), prepare=lambda tmp: (
             tmp / "c.toml").write_bytes("# café\n[arm]\n".encode("latin-1"))),
    Case("config-name-too-long", "parameters", "`--config` with a 300-character name",
         2, "File name too long", "", argv=("model", "--config", "{tmp}/" + "x" * 300
                                              + ".toml")),
    Case("config-local-folder-named-like-shipped", "parameters", "`--config "
         "three-link` beside a folder `three-link/` (a report written with `--out "
         "three-link`)", 0, "zerodyn model: 3-link flexible arm", "a bare name is always "
         "the shipped configuration; a file is named by a path with a folder or a .toml "
         "name (`./three-link`)", argv=("model", "--config", "three-link"),
         files={"three-link/": None}, stream="out"),
    Case("config-unknown-name", "parameters", "`--config parer` (no such shipped name, "
         "no folder or .toml)", 2, "config 'parer' is not a shipped configuration "
         "(shipped: deluca-siciliano, paper, three-link, uniform-beam); a file is named "
         "by a path with a folder or a .toml name, e.g. ./parer", "", argv=("model", "--config", "parer")),
    Case("broken-toml", "parameters", "a config that is not TOML", 2, "is not valid TOML",
         "the parser's position is given", argv=("model", "--config", "{tmp}/c.toml"),
         files={"c.toml": "[arm\nl1 = \n"}),
    Case("start-out-of-reach", "parameters", "`l1 = l2 = 0.3` m", 2, "is out of reach",
         "the start pose puts the tip at (1.2, surface_y), beyond 0.6 m of arm",
         argv=("model", "--config", "{tmp}/c.toml"),
         files={"c.toml": "[arm]\nl1 = 0.3\nl2 = 0.3\n"}),
    Case("soft-link-poles", "parameters", "`[arm] EI1 = 1e-3` in `poles --points 81`",
         2, "link 1 (EI1 = 0.001 N m^2: delta1 = 1.67e+03 l1", "held at the start pose "
         "under the 10 N of the task, link 1 would bend by 1.7·10³ of its length; beyond "
         "the small-deflection range (1/4 of a link, 1/4 rad) of the spring-mass model "
         "the normal-form inverse has distant solutions and the verdict depended on "
         "--points (before: a TypeError at 81 points)",
         argv=("poles", "--points", "81", "--config", "{tmp}/c.toml"),
         files={"c.toml": "[arm]\nEI1 = 1e-3\n"}),
    Case("soft-arm-report", "parameters", "`[arm] EI1 = EI2 = 1e-3` in `report`", 2,
         "arm: too soft for the task's force", "refused before the report folder is "
         "made (it used to leave partial files)",
         argv=("report", "--points", "21", "--config", "{tmp}/c.toml", "--out",
               "{tmp}/r"), files={"c.toml": "[arm]\nEI1 = 1e-3\nEI2 = 1e-3\n"}),
    # ---------------------------------------------------------- arms of beam links
    Case("beam-simulate", "beams", "`simulate --config uniform-beam`", 2,
         "zerodyn simulate needs the closed loop, which takes spring-mass links only",
         "the controllers and the sampled loop are the spring-mass arm's until the closed "
         "loop is rebuilt for any arm (issue 19); the message names what works for a beam "
         "arm (model, redefine, poles --output)",
         argv=("simulate", "--config", "uniform-beam")),
    Case("beam-report", "beams", "`report --config deluca-siciliano`", 2,
         "zerodyn report needs the closed loop", "the report runs the contact task; "
         "refused before its folder is made", argv=("report", "--config",
                                                    "deluca-siciliano", "--out", "{tmp}/r")),
    Case("beam-sweep", "beams", "`sweep --vary links.1.m=0:0.2:3 --config uniform-beam`", 2,
         "zerodyn sweep needs the closed loop", "each case is a study along the task "
         "(and a simulation); alpha* against a parameter is for later",
         argv=("sweep", "--vary", "links.1.m=0:0.2:3", "--config", "uniform-beam", "--out",
               "{tmp}/s")),
    Case("beam-outputs", "beams", "`outputs --config deluca-siciliano`", 2,
         "zerodyn outputs needs the closed loop", "the extra outputs are those of the "
         "spring-mass contact task", argv=("outputs", "--config", "deluca-siciliano")),
    Case("beam-poles-damping", "beams", "`poles --config uniform-beam --output tip "
         "--damping 0.01`", 2,
         "--damping applies along the task, which needs the closed loop of a beam arm",
         "a beam arm's poles are those at rest (no damping model); it would be ignored",
         argv=("poles", "--config", "uniform-beam", "--output", "tip", "--damping", "0.01")),
    Case("beam-poles-bad-output", "beams", "`poles --config uniform-beam --output alpha=x`",
         2, "output = 'alpha=x' must be 'joint', 'tip' or 'alpha=A'", "",
         argv=("poles", "--config", "uniform-beam", "--output", "alpha=x")),
    Case("spring-mass-output", "beams", "`poles --output tip` (the paper's arm)", 2,
         "--output chooses the output of an arm of beam links",
         "the spring-mass arm's outputs are its task's", argv=("poles", "--output", "tip")),
    Case("redefine-spring-mass", "beams", "`redefine --config paper`", 2,
         "redefine: config 'paper' is a spring-mass arm", "theta + alpha w(l)/l is defined "
         "for beam links", argv=("redefine", "--config", "paper")),
    Case("redefine-link-out-of-range", "beams", "`redefine --config deluca-siciliano "
         "--link 3`", 2, "--link 3: the arm has 2 links (choose 1 … 2)", "",
         argv=("redefine", "--config", "deluca-siciliano", "--link", "3",
               "--plot", "{tmp}/z.png")),
    Case("beam-elbow", "beams", "`model --config uniform-beam --elbow positive`", 2,
         "--elbow chooses the spring-mass arm's initial pose", "a beam arm rests at "
         "[task] initial_pose", argv=("model", "--config", "uniform-beam", "--elbow",
                                      "positive")),
    Case("beam-modes-zero", "beams", "`modes = 0` in link 2 of a beam arm", 2,
         "links.2.modes = 0 must be an integer ≥ 1", "a link needs at least one assumed "
         "mode; the field is named", argv=("model", "--config", "{tmp}/c.toml"),
         files={"c.toml": BEAM_TWO.replace("KIND", "kind = \"beam\"").replace(
             "MODES", "modes = 0")}),
    Case("beam-mixed-arm", "beams", "a spring-mass link beside a beam link", 2,
         "links.2.kind = 'spring-mass' beside beam links", "the beam model's rotor turns "
         "with its own link, the paper's with the previous body: a mixed arm needs that "
         "term first", argv=("model", "--config", "{tmp}/c.toml"),
         files={"c.toml": BEAM_TWO.replace("KIND", "kind = \"spring-mass\"").replace(
             "MODES", "modes = 2")}),
    # ---------------------------------------------------------------- options
    Case("negative-period", "options", "`simulate --sampling-period -1`", 2,
         "'-1' must be a positive number", "checked by the argument parser",
         argv=("simulate", "--sampling-period", "-1")),
    Case("nan-duration", "options", "`simulate --t-end nan`", 2,
         "'nan' must be a positive number", "non-finite numbers are refused everywhere",
         argv=("simulate", "--t-end", "nan")),
    Case("poles-period-past-task", "options", "`poles --sampling-period 5` (the task "
         "is 4 s)", 2, "--sampling-period 5: sampling_period = 5.0 must be shorter than "
         "t_end = 4.0", "it answered 'sampled at 5000 ms: marginal' (2 ms is unstable): "
         "ln|lambda|/T of a loop that never samples along the task is no answer",
         argv=("poles", "--sampling-period", "5")),
    Case("poles-period-huge", "options", "`poles --sampling-period 1e6`", 2,
         "--sampling-period 1e+06: sampling_period = 1000000.0 must be shorter",
         "it ended in an internal LinAlgError (the one-sample map overflowed)",
         argv=("poles", "--sampling-period", "1e6")),
    Case("simulate-endless", "sizes", "`simulate --t-end 1e308`", 2,
         "t_end / sampling_period = 1e+308 / 0.002 s = inf samples: more than any run "
         "can hold", "refused before the estimate (an internal OverflowError)",
         argv=("simulate", "--t-end", "1e308")),
    Case("period-short-of-task", "options", "`simulate --sampling-period 0.3 --t-end "
         "0.4`", 2, "t_end = 0.4 holds 1 whole sampling period of 0.3 s: a run ends at "
         "the last sample, 0.3 s, 25 % short of the task", "the run stopped at 0.3 s and "
         "said completed; whole periods must cover the task to 1 % (4 s at 3 ms: "
         "0.025 % short)", argv=("simulate", "--sampling-period", "0.3", "--t-end", "0.4")),
    Case("singular-extra-output", "parameters", "a three-link arm with `[task] "
         "extra_outputs = [\"body3\"]`", 2, "); zerodyn outputs --config {tmp}/c.toml "
         "lists the extra outputs that work", "body3 makes the decoupling matrix singular "
         "at t = 0 s; the refusal ends with the command that lists the choices that work "
         "(`zerodyn outputs --config FILE`)", argv=("poles", "--config", "{tmp}/c.toml"),
         prepare=lambda tmp: (tmp / "c.toml").write_text(
             (ROOT / "zerodyn" / "configs" / "three-link.toml").read_text().replace(
                 'extra_outputs = ["theta2"]', 'extra_outputs = ["body3"]'))),
    Case("unreachable-extra-output", "parameters", "a three-link arm whose elbow is "
         "to turn by 3 rad over the task (`[task] extra_changes = [3.0]`)", 2,
         "the undeflected pose along the task cannot be found (Newton did not converge) "
         "at t = 3.18 s (smallest singular value of the row-normalised pose Jacobian "
         "[E J_r; c]:", "no pose puts the tip on its path with the elbow there (the "
         "pose Jacobian is regular where Newton stops, 0.023: no pose, not a "
         "singularity); the message gave the smallest singular value as nan and did not "
         "point to zerodyn outputs, which it now does", argv=("poles", "--config", "{tmp}/c.toml"),
         prepare=lambda tmp: (tmp / "c.toml").write_text(
             (ROOT / "zerodyn" / "configs" / "three-link.toml").read_text().replace(
                 "extra_changes = [0.0]", "extra_changes = [3.0]"))),
    Case("dependent-extra-outputs", "parameters", "a four-link arm with `[task] "
         "extra_outputs = [\"theta1\", \"body1\"]`", 2, "do not fix a pose: on the "
         "undeflected arm (delta = phi = 0), from which the task starts and along which "
         "it is checked, body1 = theta1; zerodyn outputs --config {tmp}/c.toml lists",
         "body1 = θ1 + φ1 is θ1 where φ = 0, so the undeflected poses have no unique "
         "solution (an internal LinAlgError in `poles` and in `zerodyn outputs`); "
         "refused when the configuration is read", argv=("poles", "--config",
                                                          "{tmp}/c.toml"),
         files={"c.toml": FOUR_LINKS.replace("EXTRA", '"theta1", "body1"')}),
    Case("one-point", "options", "`poles --points 1`", 2, "'1' must be at least 2",
         "a time grid needs two points", argv=("poles", "--points", "1")),
    Case("damping-one", "options", "`poles --damping 1`", 2,
         "'1' must be a damping ratio in [0, 1)", "as for the config's damping_ratio",
         argv=("poles", "--damping", "1")),
    Case("rigid-force-rate", "options", "`simulate --controller rigid --force-rate "
         "difference`", 2, "--force-rate would do nothing for the rigid controller (it "
         "reads rigid_gains)", "an option that would do nothing is refused: each "
         "registered controller says which run options it reads", argv=("simulate", "--controller",
                                                             "rigid", "--force-rate",
                                                             "difference")),
    # ----------------------------------------------------------- output paths
    Case("csv-missing-folder", "outputs", "`simulate --csv missing/s.csv`", 2,
         "folder '{tmp}/missing' does not exist", "checked before the run, so that no "
         "result is lost at its end", argv=("simulate", "--csv", "{tmp}/missing/s.csv")),
    Case("csv-read-only", "outputs", "`simulate --csv ro/s.csv` into a read-only folder",
         2, "folder '{tmp}/ro' is not writable", "refused even for the superuser",
         argv=("simulate", "--csv", "{tmp}/ro/s.csv"), files={"ro/": None}),
    Case("csv-is-folder", "outputs", "`simulate --csv` naming a folder", 2,
         "is a folder, not a file", "", argv=("simulate", "--csv", "{tmp}/d"),
         files={"d/": None}),
    Case("plot-suffix", "outputs", "`simulate --plot errors.txt`", 2,
         "must end in .png or .pdf or .svg", "the image format follows the file name",
         argv=("simulate", "--plot", "{tmp}/errors.txt")),
    Case("poles-plot-missing-folder", "outputs", "`poles --plot missing/p.png`", 2,
         "does not exist", "checked before the study runs",
         argv=("poles", "--plot", "{tmp}/missing/p.png")),
    Case("report-out-is-file", "outputs", "`report --out` naming an existing file", 2,
         "exists and is not a folder", "", argv=("report", "--out", "{tmp}/f"),
         files={"f": "x"}),
    Case("report-out-read-only", "outputs", "`report --out ro/r` under a read-only "
         "folder", 2, "folder '{tmp}/ro' is not writable", "",
         argv=("report", "--out", "{tmp}/ro/r"), files={"ro/": None}),
    Case("sweep-out-is-file", "outputs", "`sweep --out` naming an existing file", 2,
         "exists and is not a folder", "", argv=("sweep", "--vary", "EI2=30:50:2",
                                                 "--out", "{tmp}/f"), files={"f": "x"}),
    Case("report-busy", "outputs", "two `report --out o` at once", 2,
         "is being written by another zerodyn run", "the folder is locked for the length "
         "of a run: the first run's summary keeps matching its files",
         api=_while_held(("report", "--out", "{tmp}/o", "--points", "5"))),
    Case("sweep-busy", "outputs", "two `sweep --out o` at once", 2,
         "is being written by another zerodyn run", "",
         api=_while_held(("sweep", "--vary", "EI2=30:50:2", "--out", "{tmp}/o"))),
    Case("json-file-too-large", "outputs", "`poles --json > poles.json` beyond the file "
         "size limit (`ulimit -f 4`, 4 kB of some 20 kB)", 1,
         "cannot write standard output: File too large; the output is incomplete",
         "Python's buffered writer let the short write pass (exit 0 with 4096 bytes of "
         "JSON); every byte of standard output is now checked", argv=(
             "poles", "--points", "21", "--json"), subprocess=True,
         stdout_to="poles.json", file_limit=4096, keeps=("poles.json",)),
    Case("closed-pipe", "outputs", "`model` into a pipe whose reader has gone "
         "(`zerodyn model | head -1`)", 1, "standard output was closed before the "
         "output was written (broken pipe)", "one line, no traceback",
         argv=("model",), subprocess=True, stdout_closed=True),
    Case("csv-name-too-long", "outputs", "`simulate --csv` with a 300-character file "
         "name", 2, "File name too long", "the system's refusal of the name is bad "
         "input, found before the run", argv=("simulate", "--csv", "{tmp}/" + "x" * 300
                                              + ".csv")),
    Case("proc-file", "outputs", "`simulate --csv /proc/zerodyn.csv`", 2,
         "folder '/proc' is not writable", "a folder that refuses the write of a probe "
         "file (a read-only file system) is refused the same way",
         argv=("simulate", "--csv", "/proc/zerodyn.csv")),
    # ------------------------------------------------------------------ sizes
    Case("poles-huge", "sizes", "`poles --points 100000000`", 2,
         "more than this machine's memory", "the estimate (days, hundreds of GB) is "
         "refused even with --allow-large", argv=("poles", "--points", "100000000")),
    Case("poles-large", "sizes", "`poles --points 3000000`", 2, "pass --allow-large",
         "estimated about 30 min: needs the explicit go-ahead",
         argv=("poles", "--points", "3000000")),
    Case("simulate-long", "sizes", "`simulate --t-end 4000` (two million samples)", 2,
         "simulate with 2000001 samples: would take about 20 s and 2.4 GB", "",
         argv=("simulate", "--t-end", "4000")),
    Case("sweep-million", "sizes", "a sweep grid of a million cases", 2,
         "sweep of 1000000 cases", "refused before the grid is even built",
         argv=("sweep", "--vary", "EI2=10:100:1000", "--vary", "m2=0.5:2:1000",
               "--out", "{tmp}/s")),
    Case("report-large", "sizes", "`report --points 1000000`", 2, "pass --allow-large", "",
         argv=("report", "--points", "1000000", "--out", "{tmp}/r")),
    # --------------------------------------------------- tasks (through the API)
    Case("pulling-force", "trajectories", "a negative desired force on the push-only "
         "wall (`simulate_task(force=...)`)", 2,
         "the desired normal force is negative from t = 0.002 s (f_Fd = -10 N at t = 2 s)",
         "the environment can only push; refused before the run",
         api=_simulate(force=_negative_force())),
    Case("position-not-smooth", "trajectories", "a cubic desired position (one "
         "derivative held at the ends)", 2, "position trajectory 'cubic' supplies 1 "
         "derivatives but the flexible hybrid controller needs 4", "the controller "
         "differentiates y_Pd four times (eq 24)",
         api=_simulate(position=_cubic())),
    Case("pulling-force-study", "trajectories", "the same force in "
         "`zero_dynamics_study`", 2, "the environment can only push",
         "a verdict on an impossible task would be meaningless",
         api=_study(force=_negative_force())),
    Case("path-out-of-reach", "paths", "a desired path from x = 1.2 m to 1.5 m on "
         "y = -0.3 m", 2, "leaves the workspace from t = 2.", "|r| > l1 + l2: "
         "dense sampling with the analytic reach bound", api=_simulate(
             position=_traj(1.2, 1.5, "out"))),
    Case("path-near-straight", "paths", "a path ending at x = 1.41 m (0.995 of the reach)",
         2, "comes within the singular margin", "the arm stretched straight is singular",
         api=_study(position=_traj(1.2, 1.41, "far"))),
    Case("path-through-base", "paths", "a path along a line through the base", 2,
         "it passes 0.0000 m from the base near t = 2.", "below the inner reach "
         "max(0, 2 max l_i - sum l_i); a grid alone could step over it",
         api=_study(constraint=_line((1.2, -0.3), TOWARD_BASE),
                    position=_traj(0.0, 2.0, "through the base"))),
    Case("constraint-origin", "constraints", "`Constraint.line((0.5, -0.3), 0)` with the "
         "paper's y_Pd(0) = 1.2 m", 2, "the constraint's along-surface origin does not "
         "match the start pose", "s(start tip) = 0.7 m, not 1.2 m",
         api=_simulate(controller="rigid", constraint=_line((0.5, -0.3), 0.0))),
    Case("curve-zero-dynamics", "constraints", "a curved constraint in "
         "`zero_dynamics_study`", 2, "the zero-dynamics analysis supports straight-line "
         "constraints only", "the reference path of eq (34) is built for a line; "
         "simulate_task takes curves", api=_study(constraint=_curve())),
    Case("constraint-off-start", "constraints", "a surface at y = -0.2 m with the start "
         "pose on y = -0.3 m", 2, "does not pass through the start pose's tip",
         "the start pose is on y = surface_y", api=_study(constraint=_line((0.0, -0.2),
                                                                          0.0))),
    # ---------------------------------------------------------------- results
    Case("unstable-json", "results", "`poles --json` with `[arm] Im2 = 3e-4`", 0,
         "linearised about z = 0 instead of z*(t)", "strict JSON; the overflowing "
         "norm is null and listed under non_finite; the fallback is a warning",
         argv=("poles", "--points", "11", "--json", "--config", "{tmp}/c.toml"),
         files={"c.toml": UNSTABLE}),
    Case("unstable-fail", "results", "the same with `--fail-on-divergence`", 3,
         "linearised about z = 0", "an unstable verdict fails on request",
         argv=("poles", "--points", "11", "--fail-on-divergence", "--config",
               "{tmp}/c.toml"), files={"c.toml": UNSTABLE}),
    Case("diverged-run", "results", "`simulate --t-end 0.2` of the unstable arm", 0,
         "reason              : contact lost at t = 0.026 s, then diverged",
         "a diverged run is a result: exit 0, the reason names the contact loss",
         argv=("simulate", "--t-end", "0.2", "--csv", "{tmp}/s.csv", "--config",
               "{tmp}/c.toml"), files={"c.toml": UNSTABLE}, keeps=("s.csv",),
         stream="out"),
    Case("diverged-fail", "results", "the same with `--fail-on-divergence`", 3,
         "contact lost at t = 0.026 s", "the results are written, the status says so",
         argv=("simulate", "--t-end", "0.2", "--fail-on-divergence", "--csv",
               "{tmp}/s.csv", "--config", "{tmp}/c.toml"), files={"c.toml": UNSTABLE},
         keeps=("s.csv",), stream="out"),
    Case("unstable-report", "results", "`report` of the unstable arm (`[arm] Im2 = "
         "3e-4`, `t_end = 0.5`)", 0, "flexible controller: completed False (stopped at "
         "0.070 s)", "the summary and the report's verdict give the stop time and reason "
         "(contact lost at 0.026 s, then the state left its bound); the report no "
         "longer measures a 'last second' oscillation of a run that stopped, nor says "
         "the sampled pole is one the continuous analysis does not see when the "
         "continuous zero dynamics is unstable already",
         argv=("report", "--points", "11", "--config", "{tmp}/c.toml", "--out",
               "{tmp}/r"), files={"c.toml": UNSTABLE + "[simulation]\nt_end = 0.5\n"},
         keeps=("r", *(f"r/{name}" for name in REPORT_FILES)), stream="out"),
    Case("n-link-rotors-not-assumed", "results", "`model --config three-link` (its "
         "links give Im = 1e-4, N = 75 as the paper arm's assumptions do)", 0,
         "     Im1              =     0.0001 kg m^2", "a link table gives every key, so "
         "an n-link arm's rotor inertias and ratios are the configuration's and are not "
         "marked * (zerodyn's assumption); they were marked because their values equal "
         "the paper arm's assumed defaults", argv=("model", "--config", "three-link"),
         stream="out"),
    Case("negative-effective-inertia", "results", "`[arm] Im2 = 3e-4` in `model`", 0,
         "warning: negative effective inertia (tip body 1: I1 - (N2 - 1) Im2 = 0.0173 - "
         "(75 - 1) 0.0003 = -0.0049 kg m^2)", "the design pitfall of the n-link closed "
         "form, named before any run (it ran without a hint)",
         argv=("model", "--config", "{tmp}/c.toml"), files={"c.toml": UNSTABLE}),
    Case("stiff-aliasing", "results", "`simulate --t-end 0.1` with stiff links "
         "(EI1 = 40000, EI2 = 6000)", 0, "elastic modes above the Nyquist frequency pi/T",
         "the sampled controller cannot resolve them",
         argv=("simulate", "--t-end", "0.1", "--config", "{tmp}/c.toml"),
         files={"c.toml": STIFF}),
    # ----------------------------------------------------------------- caches
    Case("corrupt-model-cache", "caches", "a compiled-model cache whose kernels.so was "
         "damaged", 0, "zerodyn: deriving the symbolic model", "the cache is checked before "
         "every use (its key, a sealed manifest and the library's hash; the kernel "
         "self-test ran when the entry was built) and rebuilt", argv=("model",),
         env={"ZERODYN_CACHE_DIR": "{tmp}/cache"}, prepare=_corrupt_model_cache,
         subprocess=True),
    Case("cache-under-file", "caches", "`ZERODYN_CACHE_DIR` under a file", 2,
         "ZERODYN_CACHE_DIR '{tmp}/c/cache': '{tmp}/c' is a file, not a folder", "",
         argv=("model",), env={"ZERODYN_CACHE_DIR": "{tmp}/c/cache"}, files={"c": "x"}),
    Case("cache-in-proc", "caches", "`ZERODYN_CACHE_DIR=/proc/zerodyn`", 2,
         "ZERODYN_CACHE_DIR '/proc/zerodyn': folder '/proc' is not writable", "a cache "
         "folder that cannot be made is bad input (it was an internal error)",
         argv=("model",), env={"ZERODYN_CACHE_DIR": "/proc/zerodyn"}),
    Case("cache-is-file", "caches", "`ZERODYN_CACHE_DIR` naming a file", 2,
         "ZERODYN_CACHE_DIR '{tmp}/c' is a file, not a folder", "",
         argv=("model",), env={"ZERODYN_CACHE_DIR": "{tmp}/c"}, files={"c": "x"}),
    Case("corrupt-sweep-record", "caches", "a sweep case record that is not JSON (a "
         "disk filled while writing)", 0, "is not valid JSON; computing the case again",
         "the case is computed again and its record replaced",
         argv=("sweep", "--vary", "EI2=30:30:1", "--points", "5", "--no-simulation",
               "--workers", "1", "--config", "{tmp}/c.toml", "--out", "{tmp}/s"),
         files={"c.toml": SHORT}, prepare=_corrupt_sweep_record,
         keeps=("s/sweep.json", "s/results.parquet", "s/poles.png", "s/verdict.png")),
    # ----------------------------------------------------------------- sweeps
    Case("sweep-bad-axis", "sweeps", "`sweep --vary EI2=30:50`", 2,
         "must be NAME=START:STOP:COUNT", "", argv=("sweep", "--vary", "EI2=30:50",
                                                    "--out", "{tmp}/s")),
    Case("sweep-unknown-name", "sweeps", "`sweep --vary EI9=1:2:2`", 2,
         "unknown parameter 'EI9'", "", argv=("sweep", "--vary", "EI9=1:2:2", "--out",
                                               "{tmp}/s")),
    Case("sweep-bad-case", "sweeps", "`sweep --vary EI2=-10:10:3`", 2,
         "case 1 of 3 (EI2=-10): EI2 = -10.0 must be positive",
         "every case is validated before any runs", argv=("sweep", "--vary",
                                                          "EI2=-10:10:3", "--out",
                                                          "{tmp}/s")),
    Case("sweep-workers-and-scheduler", "sweeps", "`--workers 2 --scheduler ...`", 2,
         "workers does not apply with a scheduler", "",
         argv=("sweep", "--vary", "EI2=30:50:2", "--workers", "2", "--scheduler",
               "tcp://127.0.0.1:1", "--out", "{tmp}/s")),
    Case("sweep-bad-address", "clusters", "`--scheduler localhost`", 2,
         "must be an address like tcp://host:port", "",
         argv=("sweep", "--vary", "EI2=30:50:2", "--scheduler", "localhost", "--out",
               "{tmp}/s")),
    Case("dead-scheduler", "clusters", "`--scheduler tcp://127.0.0.1:<closed port>`", 1,
         "cannot connect to the Dask scheduler at tcp://127.0.0.1:", "fails in well under "
         "a second; no sweep.json or empty table is left",
         argv=("sweep", "--vary", "EI2=30:50:2", "--scheduler", "tcp://127.0.0.1:{port}",
               "--out", "{tmp}/s")),
    Case("scheduler-says-nothing", "clusters", "`--scheduler` naming an HTTP server "
         "(the dashboard port: it waits to be asked)", 2, "does not answer as a Dask "
         "scheduler: no handshake within 5 s", "a Dask listener sends its handshake on "
         "accepting; this hung with no output and left an empty folder",
         argv=("sweep", "--vary", "EI2=30:50:2", "--scheduler", "tcp://127.0.0.1:{port}",
               "--out", "{tmp}/s"), server=b""),
    Case("scheduler-other-service", "clusters", "`--scheduler` naming another service "
         "that greets first (an SSH banner)", 2, "its first message announces "
         f"{int.from_bytes(SSH_BANNER[:8], 'little')} bytes, not a handshake",
         "the banner read as a frame length had the client allocate 3 EiB "
         "(MemoryError)", argv=("sweep", "--vary", "EI2=30:50:2", "--scheduler",
                                "tcp://127.0.0.1:{port}", "--out", "{tmp}/s"),
         server=SSH_BANNER),
]


def _closed_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _snapshot(folder: Path) -> set:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")
            if p.relative_to(folder).parts[0] != "cache"}


def _setup(tmp: Path, files: dict) -> None:
    for name, text in files.items():
        path = tmp / name.rstrip("/")
        if name.endswith("/"):
            path.mkdir()
            if name.startswith("ro"):
                path.chmod(0o555)
        else:
            path.write_text(text)


def _greeting_server(greeting: bytes) -> int:
    """A TCP server on 127.0.0.1 (a daemon thread) that sends ``greeting`` to each
    connection and then holds it open; returns its port."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    held = []

    def serve():
        while True:
            conn, _ = server.accept()
            if greeting:
                conn.sendall(greeting)
            held.append(conn)

    threading.Thread(target=serve, daemon=True).start()
    return server.getsockname()[1]


def _run(case: Case, tmp: Path, capsys):
    port = _closed_port() if case.server is None else _greeting_server(case.server)
    fill = {"tmp": str(tmp), "port": port}
    if case.api is not None:
        try:
            code = case.api(tmp)
        except Exception as exc:
            return exit_code(exc), "", f"zerodyn: {exc}"
        out = capsys.readouterr()            # an api that runs the command gives its code
        return (0 if code is None else code), out.out, out.err
    argv = [a.format(**fill) for a in case.argv]
    if case.subprocess:
        env = {**os.environ, "PYTHONPATH": str(ROOT),
               **{k: v.format(**fill) for k, v in case.env.items()}}
        return _run_process(case, argv, tmp, env)
    try:
        code = main(argv)
    except SystemExit as exc:          # argparse
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


def _run_process(case: Case, argv, tmp: Path, env: dict):
    """The command in a fresh interpreter, its standard output redirected or closed
    and its file size limited as the case says."""
    import resource

    def limit():
        if case.file_limit is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (case.file_limit, case.file_limit))

    cmd = [sys.executable, "-m", "zerodyn.cli", *argv]
    if case.file_limit is not None:
        # the limit is for the command's output: run it once without, so that a cold
        # cache of compiled models (this test run first, or a changed code generator)
        # is not built under it
        subprocess.run(cmd, cwd=tmp, env=env, capture_output=True, timeout=300)
    if case.stdout_to is None and not case.stdout_closed:
        r = subprocess.run(cmd, cwd=tmp, env=env, capture_output=True, text=True,
                           timeout=300, preexec_fn=limit)
        return r.returncode, r.stdout, r.stderr
    if case.stdout_closed:
        read, out = os.pipe()
        os.close(read)                        # the reader went away before any output
    else:
        out = os.open(tmp / case.stdout_to, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    try:
        r = subprocess.run(cmd, cwd=tmp, env=env, stdout=out, stderr=subprocess.PIPE,
                           text=True, timeout=300, preexec_fn=limit)
    finally:
        os.close(out)
    return r.returncode, "", r.stderr


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_fault(case, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("ZERODYN_PROGRESS", "0")
    _setup(tmp_path, case.files)
    if case.prepare is not None:
        case.prepare(tmp_path)
    for k, v in case.env.items():
        monkeypatch.setenv(k, v.format(tmp=str(tmp_path)))
    before = _snapshot(tmp_path)
    start = time.monotonic()
    try:
        code, out, err = _run(case, tmp_path, capsys)
    finally:
        for p in tmp_path.rglob("*"):
            if p.is_dir():
                p.chmod(0o755)
    assert code == case.code, (out, err)
    assert "Traceback" not in err
    expected = case.message.format(tmp=str(tmp_path))
    text = out if case.stream == "out" else err
    if case.code == 2 or case.api is not None:
        lines = [line for line in err.splitlines() if line.strip()]
        assert len(lines) == 1, err                      # one line, nothing else
        assert expected in lines[0]
    else:
        assert expected in text, text
    if "--json" in case.argv and case.stdout_to is None:
        def refuse(name):
            raise AssertionError(f"non-standard JSON constant {name}")

        data = json.loads(out, parse_constant=refuse)
        assert data["non_finite"]["/transition_max_norm"] == "inf"
        assert data["transition_max_norm"] is None and data["verdict"] == "unstable"
    assert _snapshot(tmp_path) == before | set(case.keeps)
    if case.id == "dead-scheduler":
        assert time.monotonic() - start < 5.0
    if case.server is not None:                  # the probe's bound, plus start-up
        from zerodyn.studies.backends import PROBE_TIMEOUT_S

        assert time.monotonic() - start < PROBE_TIMEOUT_S + 5.0


def test_there_are_at_least_forty_cases():
    assert len(CASES) >= 40
    assert len({c.id for c in CASES}) == len(CASES)


def test_docs_page_is_generated_from_this_table():
    gen = subprocess.run([sys.executable, str(ROOT / "docs" / "generate_refusals.py"),
                          "--check"], capture_output=True, text=True, timeout=60)
    assert gen.returncode == 0, gen.stdout + gen.stderr


# ----------------------------------------------------------- folders in use
def test_busy_folder_across_processes(tmp_path):
    out = tmp_path / "s"
    code = ("import sys, time; from zerodyn.files import OutputFolder\n"
            f"with OutputFolder({str(out)!r}):\n"
            "    print('held', flush=True); time.sleep(30)\n")
    holder = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, text=True,
                              stdout=subprocess.PIPE)
    try:
        assert holder.stdout.readline().strip() == "held"
        from zerodyn.files import OutputFolder
        from zerodyn.errors import OutputBusyError

        with pytest.raises(OutputBusyError, match="another zerodyn run"):
            with OutputFolder(out):
                pass
    finally:
        holder.kill()
        holder.wait(timeout=10)
    with OutputFolder(out):            # released when its holder died
        pass


# ------------------------------------------------------------ strict JSON
def test_summary_json_of_an_unstable_report_is_strict(tmp_path, capsys):
    (tmp_path / "c.toml").write_text(UNSTABLE)
    code = main(["report", "--config", str(tmp_path / "c.toml"), "--out",
                 str(tmp_path / "r"), "--points", "11"])
    out = capsys.readouterr().out
    assert code == 0, out
    text = (tmp_path / "r" / "summary.json").read_text()
    assert "Infinity" not in text and "NaN" not in text
    s = json.loads(text)
    assert s["zero_dynamics_no_damping"]["verdict"] == "unstable"
    assert s["closed_form_real_poles_per_s"] and s["closed_form_real_poles_per_s"][0] > 200
    assert "**The zero dynamics is unstable**" in (tmp_path / "r" / "report.md").read_text()
    assert s["flexible"]["contact_lost_s"] is not None


# ---------------------------------------------------------- Dask clusters
def _start(cmd, env, log):
    return subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True, cwd=ROOT)


@pytest.fixture
def cluster(tmp_path):
    """A scheduler and one worker (no nanny) on 127.0.0.1; yields (address, procs,
    add_worker)."""
    pytest.importorskip("distributed")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    sched_file = tmp_path / "scheduler.json"
    log = open(tmp_path / "cluster.log", "w")
    procs = [_start([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host",
                     "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file",
                     str(sched_file)], env, log)]
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists():
            assert time.monotonic() < deadline and procs[0].poll() is None
            time.sleep(0.1)
        time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]

        def add_worker():
            procs.append(_start([sys.executable, "-m", "distributed.cli.dask_worker",
                                 address, "--host", "127.0.0.1", "--nthreads", "1",
                                 "--no-nanny", "--no-dashboard", "--local-directory",
                                 str(tmp_path / "w")], env, log))
            return procs[-1]

        add_worker()
        yield address, procs, add_worker
    finally:
        for p in procs[::-1]:
            if p.poll() is None:
                p.kill()
            p.wait(timeout=15)
        log.close()
        shutil.rmtree(tmp_path / "w", ignore_errors=True)


def _kill_after_first_record(victim, out: Path, timeout: float = 120.0):
    """Kill ``victim`` as soon as the sweep into ``out`` has written a case record (so
    that the fault comes mid-sweep however slow the machine is); returns the thread."""
    def watch():
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if (out / "cases").is_dir() and any((out / "cases").glob("*.json")):
                victim.kill()
                return
            time.sleep(0.05)

    thread = threading.Thread(target=watch, daemon=True)
    thread.start()
    return thread


def _sweep_with_fault(tmp_path, capsys, monkeypatch, address, victim):
    import zerodyn.studies.backends as backends
    from zerodyn.cli import run_sweep_command
    from zerodyn.params import Params
    from zerodyn.studies.grid import parse_vary

    monkeypatch.setattr(backends, "WORKER_TIMEOUT_S", 3.0)
    monkeypatch.setattr(backends, "HEARTBEAT_S", 0.5)
    monkeypatch.setenv("ZERODYN_PROGRESS", "0")     # the error lines, without the bar's
    out = tmp_path / "s"
    _kill_after_first_record(victim, out)
    start = time.monotonic()
    code = run_sweep_command(Params(t_end=0.2), [parse_vary("EI2=20:60:20")],
                             out=str(out), workers=None, scheduler=address,
                             points=11, simulate=True, as_json=True)
    elapsed = time.monotonic() - start
    captured = capsys.readouterr()
    return code, json.loads(captured.out), captured.err, out, elapsed


@pytest.fixture
def watchdog():
    """Bound a cluster test in time: a hang ends the test run with the stacks printed
    instead of waiting forever."""
    import faulthandler

    faulthandler.dump_traceback_later(240, exit=True, file=sys.__stderr__)
    yield
    faulthandler.cancel_dump_traceback_later()


def test_all_workers_dead_marks_the_rest_unfinished(tmp_path, capsys, monkeypatch,
                                                     cluster, watchdog):
    address, procs, add_worker = cluster
    code, d, err, out, elapsed = _sweep_with_fault(tmp_path, capsys, monkeypatch, address,
                                                   procs[1])
    assert code == 1 and elapsed < 90
    assert d["stopped"].startswith(f"the Dask cluster at {address} has had no workers")
    assert d["n_unfinished"] >= 1 and d["n_ok"] + d["n_unfinished"] == 20
    lines = [line for line in err.splitlines() if line.strip()]
    assert lines == [f"zerodyn: sweep stopped: {d['stopped']}; {d['n_unfinished']} cases "
                     "unfinished, re-run the same command to resume"]
    # resumable: the finished cases have records, the unfinished ones have none ...
    assert len(list((out / "cases").glob("*.json"))) == d["n_ok"]
    # ... and with a worker back the same command computes only those
    from zerodyn.cli import run_sweep_command
    from zerodyn.params import Params
    from zerodyn.studies.grid import parse_vary

    add_worker()
    first_ok = d["n_ok"]
    code = run_sweep_command(Params(t_end=0.2), [parse_vary("EI2=20:60:20")],
                             out=str(out), workers=None, scheduler=address, points=11,
                             simulate=True, as_json=True)
    d = json.loads(capsys.readouterr().out)
    assert code == 0 and d["n_ok"] == 20
    assert d["n_skipped"] == first_ok and d["n_computed"] == 20 - first_ok


def test_dead_scheduler_is_one_line(tmp_path, cluster):
    """Through the command in its own process, so that whatever the Dask client
    prints while the process ends is seen too."""
    address, procs, _ = cluster
    (tmp_path / "c.toml").write_text(SHORT)
    _kill_after_first_record(procs[0], tmp_path / "s")
    r = subprocess.run([sys.executable, "-m", "zerodyn.cli", "sweep", "--vary",
                        "EI2=20:60:20", "--points", "11", "--config",
                        str(tmp_path / "c.toml"), "--scheduler", address, "--out",
                        str(tmp_path / "s"), "--json"], cwd=ROOT, capture_output=True,
                       text=True, timeout=180, env={**os.environ, "ZERODYN_PROGRESS": "0"})
    assert r.stdout, r.stderr
    d = json.loads(r.stdout)
    assert r.returncode == 1 and d["n_unfinished"] >= 1
    assert d["stopped"] == f"the Dask scheduler at {address} went away"
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert lines == [f"zerodyn: sweep stopped: {d['stopped']}; {d['n_unfinished']} cases "
                     "unfinished, re-run the same command to resume"], r.stderr
    assert len(list((tmp_path / "s" / "cases").glob("*.json"))) == d["n_ok"]


# ------------------------------------------------- an inverse failing mid-grid
def test_an_inverse_failing_mid_grid_is_reported_not_a_type_error(monkeypatch):
    """The first pass of eq (34) runs Newton point by point; when it fails at a later
    point, the points before it are checked for a singular configuration first (the
    error path that ended in a TypeError). Here it fails at the third point of a grid
    whose earlier points are regular: the inverse's own error comes out."""
    from zerodyn.analysis.zero_dynamics import ZeroDynamicsModel
    from zerodyn.errors import ZeroDynamicsError
    from zerodyn.task import Task

    zdm = ZeroDynamicsModel(Task.from_params().controller("flexible"))
    calls = []
    inverse = zdm._inverse

    def failing(t, *args, **kw):
        calls.append(t)
        if len(calls) == 3:
            raise ZeroDynamicsError(f"t = {t:g} s: injected")
        return inverse(t, *args, **kw)

    monkeypatch.setattr(zdm, "_inverse", failing)
    with pytest.raises(ZeroDynamicsError, match="t = 0.2 s: injected"):
        zdm.along_task(np.linspace(0.0, 0.4, 5), z_reference="zero", blocks=("Z2",))


# ------------------------------------------------ a report that stops early
def _files(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}


def test_a_report_that_stops_early_leaves_the_earlier_one_whole(tmp_path):
    """An earlier report, then a report interrupted by SIGINT once its first step is
    written and one that hits the file-size limit while writing report.html: each
    time the earlier report's files are unchanged byte for byte and nothing is added
    beside them but ``incomplete/``, which holds the stopped run marked incomplete
    and why; a later complete report removes it."""
    import resource
    import signal

    out = tmp_path / "r"
    (tmp_path / "c.toml").write_text("[simulation]\nt_end = 0.5\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "ZERODYN_PROGRESS": "0"}
    cmd = [sys.executable, "-m", "zerodyn.cli", "report", "--points", "11", "--config",
           str(tmp_path / "c.toml"), "--out", str(out)]
    first = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr
    earlier = _files(out)
    assert {"report.html", "summary.json", "pole_map.png"} <= set(earlier)

    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.monotonic() + 120
    while not (out / ".partial" / "summary.json").exists():
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert lines == [f"zerodyn: interrupted; the report so far is in {out}/incomplete "
                     f"(marked incomplete); an earlier report in {out} is unchanged"]
    assert _files(out) == earlier
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == ["incomplete"]
    s = json.loads((out / "incomplete" / "summary.json").read_text())
    assert s["complete"] is False and s["incomplete"] == "interrupted"
    assert "interrupted" in (out / "incomplete" / "report.md").read_text()

    limit = len(earlier["report.html"]) // 2      # the figures fit, the page does not

    def small_files():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    full = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300,
                          preexec_fn=small_files)
    assert full.returncode == 1, full.stderr
    assert "File too large; the report so far is in" in full.stderr
    assert _files(out) == earlier
    s = json.loads((out / "incomplete" / "summary.json").read_text())
    assert s["complete"] is False and "File too large" in s["incomplete"]

    again = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert set(_files(out)) == set(earlier) and not any(p.is_dir() for p in out.iterdir())
    assert json.loads((out / "summary.json").read_text())["complete"] is True


def test_interrupted_local_sweep_is_one_line(tmp_path):
    """SIGINT while two loky workers run: exit 130 and the one line, no traceback of
    loky's manager thread (before: InvalidStateError CANCELLED in 8 of 8 runs, then a
    KeyError in 6 of 8 once the futures were no longer cancelled by hand)."""
    import signal

    out = tmp_path / "s"
    proc = subprocess.Popen([sys.executable, "-m", "zerodyn.cli", "sweep", "--vary",
                             "EI2=20:60:200", "--points", "41", "--workers", "2", "--out",
                             str(out)], env={**os.environ, "PYTHONPATH": str(ROOT),
                                             "ZERODYN_PROGRESS": "0"},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not ((out / "cases").is_dir() and any((out / "cases").glob("*.json"))):
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert lines == [f"zerodyn: interrupted; finished cases are kept in {out}; re-run the "
                     "same command to resume"]
