"""The README's two set-up commands, and CI running exactly the README's test command."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _first_block() -> list[str]:
    text = (ROOT / "README.md").read_text()
    block = re.search(r"```bash\n(.*?)```", text, re.DOTALL).group(1)
    return [line.split("#")[0].strip() for line in block.splitlines() if line.strip()]


def test_first_screen_gives_exactly_two_commands():
    main, tests = _first_block()
    assert "zerodyn report" in main
    assert tests.endswith("python -m pytest")


def test_test_command_updates_package_lists_before_installing():
    _, tests = _first_block()
    steps = [s.strip() for s in tests.split("&&")]
    assert steps[0] == "apt-get update", steps
    assert steps[1].startswith("apt-get install -y "), steps


def test_ci_runs_the_readme_test_command_after_the_system_packages():
    _, tests = _first_block()
    python_part = " && ".join(s.strip() for s in tests.split("&&")
                              if not s.strip().startswith("apt-get"))
    ci = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert python_part in ci, f"{python_part!r} is not a line of .ci/run"


def test_own_system_example_runs(tmp_path):
    """The README's 'Your own system' code runs as written and, run as a script, shows
    its figure (drawn off screen by tests/recording_backend.py, which prints what
    pyplot.show() would show; without the show() call a script ends with nothing on
    screen)."""
    import os
    import subprocess
    import sys

    text = (ROOT / "README.md").read_text()
    code = re.search(r"## Your own system\n\n```python\n(.*?)```", text, re.DOTALL).group(1)
    script = tmp_path / "own.py"
    script.write_text(code + "print(f'FTLE {res.ftle:+.3f}')\n")
    env = dict(os.environ, MPLBACKEND="module://recording_backend",
               PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), str(ROOT / "tests"),
                                                        os.environ.get("PYTHONPATH")])))
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         env=env, cwd=tmp_path, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "relative degree (2,)" in out.stdout and "FTLE" in out.stdout
    assert re.search(r"shown: 1 figure\(s\), [3-9] axes", out.stdout), out.stdout
