"""Write docs/refusals.md, "What zerodyn refuses and why", from the fault suite's table.

The tables are ``CASES`` of ``tests/test_faults.py`` (the command: every row there is
a test that asserts the exit code, the one-line message and that nothing partial is
left behind) and ``ENGINE_CASES`` of ``tests/test_engine_faults.py`` (the
zero-dynamics engine's Python API: every row asserts the error class and its one-line
message), so the page shows only what is tested. ``--check`` exits 1 if the committed page is
not the one the table gives (a test runs it).

Usage: ``python docs/generate_refusals.py [--check]``
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "refusals.md"

TOPICS = {
    "parameters": "Parameters and configuration files",
    "options": "Command-line options",
    "outputs": "Output paths",
    "sizes": "Sizes",
    "trajectories": "Desired trajectories",
    "paths": "Desired path",
    "constraints": "Constraints",
    "caches": "Caches and records",
    "results": "Results that are not refusals",
    "sweeps": "Sweeps",
    "clusters": "Dask clusters",
}

INTRO = """\
# What zerodyn refuses and why

zerodyn checks what it is given before it runs: a bad parameter, option, task, output
path or size is refused at once, with one line that names the field or the cause, and
nothing is written. A run that fails later keeps what it finished; a run that
diverges is a result, not an error. This page is generated from the fault suite
(`tests/test_faults.py`): every row below is a test that asserts the exit code, the
message and that no partial or corrupt output is left behind.

## Exit codes

| code | meaning |
|---|---|
| 0 | completed: the result was computed and written (an `unstable` verdict or a diverged simulation is a result too) |
| 1 | failure: the computation could not be finished (a failed numerical step, a compiler error, a cluster that died, cases left unfinished); finished work is kept and a re-run of a sweep resumes |
| 2 | bad input: refused before anything ran; nothing was written |
| 3 | diverged, with `--fail-on-divergence`: the result was written, and a simulation diverged or a zero-dynamics verdict is `unstable` |
| 130 | interrupted; finished work is kept |

Errors are classes of `zerodyn.errors` (all under `ZerodynError`), and the exit code
follows the class. A documented fallback (a modal basis replaced by the identity, a
zero-dynamics reference replaced by z = 0, an unreadable sweep record computed again)
is a `ZerodynWarning`: one line on stderr, `zerodyn: warning: ...`.

## Non-finite numbers in JSON

Every JSON document zerodyn writes is strict JSON. A non-finite number (an
overflowing transition-matrix norm, an undefined rate) is written as `null`, and the
document gains `"non_finite"`: the JSON Pointer of each such value mapped to `"inf"`,
`"-inf"` or `"nan"` (with `"non_finite_count"`).

## Up-front checks of a task

* **Force**: the desired normal force must not be negative anywhere on the task; the
  environment can only push.
* **Start pose**: the tip of the start pose must lie on the constraint (p = 0) at the
  constraint's along-surface coordinate s = y_Pd(0), within 1 µm.
* **Path**: the desired tip path is sampled at 4001 times and must stay inside the
  workspace of the chain of links, max(0, 2·max lᵢ − Σ lᵢ) ≤ |r| ≤ Σ lᵢ, by a margin
  of 1 % of Σ lᵢ (the arm is singular on both circles); on a straight line the
  closest point of each segment between samples to the base is checked too.
* **Size**: a run estimated above 30 min or 2 GB needs `--allow-large`; one that needs
  more memory than the machine has is refused.
* **Contact loss** during a run is named with its time in the run's reason, and
  modes above the Nyquist frequency π/T are reported by `poles`, `simulate` and the
  report.
"""


ENGINE_TOPICS = {
    "systems": "Systems",
    "points": "Points and parameters",
    "zero dynamics": "Zero dynamics",
    "trajectories": "Trajectories",
    "chains": "User-given output chains",
    "zeros": "Zeros and sampled zeros",
}

ENGINE_INTRO = """\
## The zero-dynamics engine (Python API)

The engine (`ControlAffineSystem`, `MechanicalSystem`, `OutputChain`, their zero
dynamics, `zero_dynamics_along`, `zeros`, `sampled_zeros`) refuses bad input with a
class of `zerodyn.errors` (`InputError`; `InputTypeError` for a wrong type, also a
`TypeError`; `RelativeDegreeError` where no relative degree exists) and one line that
names the argument and what was expected; no bad input returns a value. Generated from
`tests/test_engine_faults.py`, where every row is a test.
"""


def _load(name: str, table: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "tests" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    sys.path.insert(0, str(ROOT))
    try:
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(ROOT))
    return getattr(module, table)


def load_cases():
    return _load("test_faults", "CASES")


def load_engine_cases():
    return _load("test_engine_faults", "ENGINE_CASES")


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("{tmp}", "…").replace("{port}", "PORT")


def render(cases, engine_cases=()) -> str:
    lines = [INTRO]
    for topic, title in TOPICS.items():
        rows = [c for c in cases if c.topic == topic]
        if not rows:
            continue
        lines += [f"## {title}", "", "| given | exit | message contains | why |",
                  "|---|---|---|---|"]
        for c in rows:
            lines.append(f"| {_cell(c.given)} | {c.code} | `{_cell(c.message)}` | "
                         f"{_cell(c.why) or '—'} |")
        lines.append("")
    if engine_cases:
        lines.append(ENGINE_INTRO)
        for topic, title in ENGINE_TOPICS.items():
            rows = [c for c in engine_cases if c.topic == topic]
            if not rows:
                continue
            lines += [f"### {title}", "", "| given | raises | message contains | why |",
                      "|---|---|---|---|"]
            for c in rows:
                lines.append(f"| {_cell(c.given)} | `{c.error}` | `{_cell(c.message)}` | "
                             f"{_cell(c.why) or '—'} |")
            lines.append("")
    lines.append(f"*{len(cases)} cases of the command and {len(engine_cases)} of the "
                 "engine, generated by `docs/generate_refusals.py`.*")
    return "\n".join(lines) + "\n"


def main(argv) -> int:
    text = render(load_cases(), load_engine_cases())
    if "--check" in argv:
        if not PAGE.exists() or PAGE.read_text() != text:
            print(f"{PAGE} is out of date: run python docs/generate_refusals.py")
            return 1
        return 0
    PAGE.write_text(text)
    print(f"wrote {PAGE}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
