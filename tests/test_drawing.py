"""The figure queue: jobs drawn by the helper process equal those drawn here, failures
are named, a helper that stops leaves its jobs to this process, and a script without a
``__main__`` guard is not run again."""

import subprocess
import sys
from pathlib import Path

import pytest

from zerodyn.reporting.drawing import FigureQueue
from zerodyn.reporting.figures import tracking_figure

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def run():
    from zerodyn.task import simulate_task

    return simulate_task(t_end=0.2)


def _draw_all(tmp, background, run, names=("a", "b", "c")):
    with FigureQueue(background=background) as queue:
        assert queue.background is background
        for name in names:
            queue.submit(name, tmp / f"{name}.png", tracking_figure, run)
        return queue.wait()


def test_the_helper_draws_what_this_process_draws(tmp_path, run):
    here, there = tmp_path / "here", tmp_path / "there"
    here.mkdir()
    there.mkdir()
    assert _draw_all(here, False, run) == ({"a": "a.png", "b": "b.png", "c": "c.png"}, [])
    assert _draw_all(there, True, run) == ({"a": "a.png", "b": "b.png", "c": "c.png"}, [])
    for name in "abc":
        assert (there / f"{name}.png").read_bytes() == (here / f"{name}.png").read_bytes()


@pytest.mark.parametrize("background", [False, True])
def test_a_failing_figure_is_named_and_the_others_are_drawn(tmp_path, run, background):
    with FigureQueue(background=background) as queue:
        queue.submit("good", tmp_path / "good.png", tracking_figure, run)
        queue.submit("bad", tmp_path / "bad.png", tracking_figure, None)
        drawn, errors = queue.wait()
    assert drawn == {"good": "good.png"}
    assert len(errors) == 1 and errors[0].startswith("figure bad.png: AttributeError")
    assert (tmp_path / "good.png").stat().st_size > 0
    assert not (tmp_path / "bad.png").exists()


def test_jobs_of_a_helper_that_stopped_are_drawn_here(tmp_path, run):
    with FigureQueue(background=True) as queue:
        queue._proc.kill()
        queue._proc.wait()
        for name in "xy":
            queue.submit(name, tmp_path / f"{name}.png", tracking_figure, run)
        drawn, errors = queue.wait()
    assert (drawn, errors) == ({"x": "x.png", "y": "y.png"}, [])


def test_progress_counts_every_figure(tmp_path, run):
    seen = []
    with FigureQueue(background=True) as queue:
        for name in "pqr":
            queue.submit(name, tmp_path / f"{name}.png", tracking_figure, run)
        queue.wait(lambda done, total, message=None: seen.append((done, total)))
    assert seen and seen[-1] == (3, 3)
    assert all(total == 3 and 0 <= done <= 3 for done, total in seen)


def test_a_script_without_a_main_guard_runs_once(tmp_path):
    script = tmp_path / "unguarded.py"
    script.write_text(
        "print('top level ran')\n"
        "from zerodyn.task import simulate_task\n"
        "from zerodyn.reporting.drawing import FigureQueue\n"
        "from zerodyn.reporting.figures import tracking_figure\n"
        "run = simulate_task(t_end=0.05)\n"
        f"with FigureQueue(background=True) as q:\n"
        f"    q.submit('f', {str(tmp_path / 'f.png')!r}, tracking_figure, run)\n"
        "    print(q.wait())\n")
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         check=True, cwd=REPO,
                         env={**__import__("os").environ, "PYTHONPATH": str(REPO)}).stdout
    assert out.count("top level ran") == 1
    assert "({'f': 'f.png'}, [])" in out


def test_the_report_leaves_matplotlib_to_its_helper_until_it_waits(tmp_path):
    """With a helper drawing, the report's own process imports matplotlib only if it
    draws a figure itself, after its studies (a list of modules, not a timing)."""
    code = ("import sys\n"
            "import zerodyn.reporting.report as R\n"
            "import zerodyn.reporting.drawing as D\n"
            "D.available_cores = lambda: 2\n"
            "seen = []\n"
            "orig = R._collect_figures\n"
            "def collect(run, queue):\n"
            "    seen.append(('matplotlib' in sys.modules, queue.background))\n"
            "    return orig(run, queue)\n"
            "R._collect_figures = collect\n"
            f"result = R.build_report(None, {str(tmp_path / 'r')!r}, points=11)\n"
            "print(seen, len(result.report.figures), result.report.errors)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=REPO).stdout.strip()
    assert out == "[(False, True)] 6 ()", out
