"""Figures drawn beside the computation that produces their data.

Drawing a report's figures with matplotlib costs more than the studies they show. A
:class:`FigureQueue` takes figure jobs as soon as their data exists. When the machine
has a second core, a helper process (``python -m zerodyn.reporting.drawing``, started
when the queue is made, so that its start and its import of matplotlib overlap the
caller's computation) draws them one at a time while the caller goes on computing;
otherwise each job is drawn on the spot.

:meth:`FigureQueue.wait` draws in this process the jobs the helper has not started,
the last first, waits for the one it is drawing, and returns the figures drawn and an
error line for each that could not be drawn. A job that failed in the helper, or that
the helper left unfinished because it stopped, is drawn once more in this process
before it counts as failed; a helper that cannot be started leaves every job to this
process. The helper is a plain subprocess fed pickled jobs on its standard input: it
does not run the caller's ``__main__`` again, so scripts need no
``if __name__ == "__main__"`` guard, and it ignores Ctrl-C (the caller, interrupted,
stops it; a helper whose caller is gone sees its input end and stops).

A job is a module-level function and picklable arguments: ``fn(*args)`` returns a
:class:`matplotlib.figure.Figure` that :func:`~zerodyn.reporting.figures.save_figure`
writes.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import threading
from collections import deque
from pathlib import Path

from zerodyn.progress import notify
from zerodyn.studies.backends import available_cores

__all__ = ["FigureQueue", "draw"]

#: The helper's message that it is idle (after its start and after every job).
_READY = "ready"


def draw(path, fn, args) -> str:
    """Draw one job and write it to ``path``.

    Parameters
    ----------
    path : str or Path
        The image file.
    fn : callable
        ``fn(*args) -> Figure``.
    args : tuple
        Its arguments.

    Returns
    -------
    str
        ``path``.
    """
    from zerodyn.reporting.figures import save_figure

    return save_figure(fn(*args), path)


def _send(stream, message) -> None:
    data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(len(data).to_bytes(8, "little") + data)
    stream.flush()


def _receive(stream):
    """The next message, or None at the end of the stream."""
    header = stream.read(8)
    if len(header) < 8:
        return None
    size = int.from_bytes(header, "little")
    data = stream.read(size)
    return None if len(data) < size else pickle.loads(data)


def _serve(jobs, replies) -> None:
    """The helper: warm matplotlib, then draw each job read from ``jobs`` and reply
    ``(key, None)`` or ``(key, error)`` on ``replies``, saying when it is idle."""
    import io

    from zerodyn.reporting.figures import new_figure, save_figure

    fig = new_figure(figsize=(1, 1))                  # the Agg renderer and its fonts
    fig.add_subplot().set_title("warm-up")
    save_figure(fig, io.BytesIO())
    _send(replies, _READY)
    while (message := _receive(jobs)) is not None:
        key, job = message
        try:
            draw(*job)
            reply = (key, None)
        except Exception as exc:  # noqa: BLE001 — the caller draws it once more
            reply = (key, f"{type(exc).__name__}: {exc}")
        _send(replies, reply)
        _send(replies, _READY)


def _main() -> None:
    """The helper process: jobs on standard input, replies on standard output (which
    nothing else may write to: ``sys.stdout`` goes to standard error). Ctrl-C is left
    to the caller, which stops the helper."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    replies, sys.stdout = sys.stdout.buffer, sys.stderr
    _serve(sys.stdin.buffer, replies)


class FigureQueue:
    """Figure jobs drawn by a helper process or on the spot.

    Use it as a context manager: leaving the block stops the helper (at once when the
    block ends by an exception).

    Parameters
    ----------
    background : bool, optional
        Draw in a helper process (default: when this process may use two or more
        cores, :func:`~zerodyn.studies.backends.available_cores`).
    """

    def __init__(self, *, background: bool | None = None):
        if background is None:
            background = available_cores() >= 2
        self._jobs: dict = {}             # key -> job, in submission order
        self._failed: dict = {}           # key -> error text (this process)
        self._cond = threading.Condition()
        self._pending: deque = deque()    # keys the helper has not been given
        self._busy = None                 # key the helper is drawing
        self._idle = False                # the helper waits for a job
        self._helper_errors: dict = {}    # key -> error text from the helper
        self._proc = self._start() if background else None
        self._alive = self._proc is not None

    def _start(self):
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
        try:
            proc = subprocess.Popen(
                [sys.executable, "-c",
                 "from zerodyn.reporting.drawing import _main; _main()"],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env)
        except (OSError, ValueError):     # no interpreter to start: draw here
            return None
        threading.Thread(target=self._listen, args=(proc,), daemon=True).start()
        return proc

    @property
    def background(self) -> bool:
        """A helper process draws the jobs (it started and has not stopped)."""
        return self._alive

    # ---------------------------------------------------------------- helper side
    def _listen(self, proc) -> None:
        """Read the helper's replies; give it the next job whenever it is idle."""
        while (message := _receive(proc.stdout)) is not None:
            with self._cond:
                if message == _READY:
                    self._idle = True
                else:
                    key, error = message
                    self._busy = None
                    if error is not None:
                        self._helper_errors[key] = error
                self._feed()
                self._cond.notify_all()
        with self._cond:                  # the helper stopped: its job comes back here
            if self._busy is not None:
                self._pending.appendleft(self._busy)
                self._busy = None
            self._idle = self._alive = False
            self._cond.notify_all()

    def _feed(self) -> None:
        """Give the idle helper the oldest pending job (the lock is held)."""
        if not (self._idle and self._pending and self._alive):
            return
        key = self._pending.popleft()
        self._busy, self._idle = key, False
        try:
            _send(self._proc.stdin, (key, self._jobs[key]))
        except (OSError, ValueError):     # it stopped meanwhile: _listen takes it back
            pass

    # ---------------------------------------------------------------- caller side
    def _draw_here(self, key) -> None:
        try:
            draw(*self._jobs[key])
        except Exception as exc:  # noqa: BLE001 — reported by wait()
            self._failed[key] = f"{type(exc).__name__}: {exc}"

    def submit(self, key: str, path, fn, *args) -> None:
        """Queue the figure ``key``, to be written to ``path``.

        Parameters
        ----------
        key : str
            The figure's role (its key in the result of :meth:`wait`).
        path : str or Path
            The image file.
        fn : callable
            A module-level function: ``fn(*args) -> Figure``.
        *args
            Its arguments (picklable: they are sent to the helper).
        """
        self._jobs[key] = (Path(path), fn, args)
        with self._cond:
            if self._alive:
                self._pending.append(key)
                self._feed()
                return
        self._draw_here(key)

    def wait(self, progress=None) -> tuple[dict, list]:
        """Wait for every queued figure, drawing here those the helper has not begun.

        Parameters
        ----------
        progress : callable, optional
            ``progress(done, total, message=None)`` (:mod:`zerodyn.progress`), once
            per figure finished.

        Returns
        -------
        drawn : dict of str to str
            The file name of each figure drawn, by key, in submission order.
        errors : list of str
            ``"figure <file>: <error>"`` for each figure that could not be drawn.
        """
        total = len(self._jobs)

        def finished():
            return total - len(self._pending) - (self._busy is not None)

        while True:
            with self._cond:
                if self._pending:
                    key = self._pending.pop()             # the newest: the helper
                elif self._busy is not None:              # takes them oldest first
                    self._cond.wait()
                    notify(progress, finished(), total)
                    continue
                else:
                    break
            self._draw_here(key)
            notify(progress, finished(), total, f"figure {self._jobs[key][0].name}")
        for key, error in self._helper_errors.items():    # once more, here
            if key not in self._failed:
                self._draw_here(key)
        drawn = {key: job[0].name for key, job in self._jobs.items()
                 if key not in self._failed}
        errors = [f"figure {self._jobs[key][0].name}: {error}"
                  for key, error in self._failed.items()]
        self._jobs.clear()
        self._failed.clear()
        self._helper_errors.clear()
        return drawn, errors

    def close(self, *, cancel: bool = False) -> None:
        """Stop the helper process.

        Parameters
        ----------
        cancel : bool
            Stop it at once, without waiting for the job it is drawing.
        """
        with self._cond:
            proc, self._proc = self._proc, None
            self._alive = False
            self._pending.clear()
        if proc is None:
            return
        if cancel:
            proc.kill()
        try:
            proc.stdin.close()
        except OSError:
            pass
        proc.wait()

    def __enter__(self) -> "FigureQueue":
        return self

    def __exit__(self, kind, value, traceback) -> None:
        self.close(cancel=kind is not None)
