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


# --------------------------------------------- the docs repeat the README's commands
DOCS = ROOT / "docs"


def _bash_blocks(markdown: str) -> list[list[str]]:
    return [[line.strip() for line in block.splitlines() if line.strip()]
            for block in re.findall(r"```bash\n(.*?)```", markdown, re.DOTALL)]


def _rst_bash_blocks(rst: str) -> list[list[str]]:
    blocks = []
    for body in re.findall(r"\.\. code-block:: bash\n\n((?:   .*\n|\n)+)", rst):
        blocks.append([line.strip() for line in body.splitlines() if line.strip()])
    return blocks


def _readme_block(first_line: str) -> list[str]:
    blocks = _bash_blocks((ROOT / "README.md").read_text())
    return next(b for b in blocks if b[0].startswith(first_line))


def test_docs_give_the_readme_commands_word_for_word():
    """The landing page and getting_started give the README's two commands, and every
    page that says how to build the docs gives the README's two build lines: the
    README is the one source (the docs had lost apt-get update and kept an old
    install line)."""
    two = _readme_block("pip install . && zerodyn report")
    build = _readme_block("apt-get update && apt-get install -y libjs-mathjax")
    for page in ("index.rst", "getting_started.rst"):
        assert two in _rst_bash_blocks((DOCS / page).read_text()), page
    for page in ("getting_started.rst", "development.rst"):
        assert build in _rst_bash_blocks((DOCS / page).read_text()), page
    assert build in _bash_blocks((DOCS / "README.md").read_text())


def test_every_apt_get_install_updates_the_package_lists_first():
    """On a fresh Debian machine `apt-get install` without `apt-get update` finds no
    package: every command the README and the docs give updates first."""
    pages = [ROOT / "README.md", *DOCS.glob("*.rst"), *DOCS.glob("*.md"),
             *DOCS.glob("*/*.rst"), *DOCS.glob("*/*.md"), DOCS / "conf.py"]
    for page in pages:
        for line in page.read_text().splitlines():
            if "apt-get install" in line:
                assert "apt-get update && apt-get install" in line, f"{page.name}: {line}"


def test_the_docs_build_time_is_stated_once():
    """How long the docs build takes is said in the README only (the docs said "about a
    minute", "about two minutes" and "a few minutes" on three pages)."""
    duration = re.compile(r"(about (a|two|half a) minutes?|a few minutes|\d+ (s|min)\b)")
    said = []
    pages = [ROOT / "README.md", DOCS / "README.md", *DOCS.glob("*.rst")]
    for page in pages:
        text = " ".join(page.read_text().split())
        for sentence in re.split(r"(?<=[.:])\s", text):
            if re.search(r"full build|builds? (the|this) (site|documentation)|site builds",
                         sentence) and duration.search(sentence):
                said.append((page.name, sentence))
    assert [name for name, _ in said] == ["README.md"], said


def test_getting_started_names_every_configuration_section():
    """getting_started lists every section a configuration may have (it had left out
    [task])."""
    import dataclasses

    from zerodyn.params import Params

    sections = {f.metadata["section"] for f in dataclasses.fields(Params)}
    text = (DOCS / "getting_started.rst").read_text()
    for section in sections:
        assert f"``[{section}]``" in text, section
