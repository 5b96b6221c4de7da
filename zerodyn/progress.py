"""One progress protocol for every long computation.

A progress callback is any callable ``progress(done, total, message=None)``:

- ``done`` of ``total`` units are finished (integers, ``0 <= done <= total``; the
  unit is the caller's: samples, grid points, cases);
- ``message`` is ``None`` or a short description of what runs now ("compiling C",
  "zero dynamics, undamped").

Library functions take ``progress=None`` (silent) and report through :func:`notify`.
A function made of several stages hands each stage a callback from :func:`stage`,
which maps the stage's own ``done/total`` onto its share of the caller's units, so
that one bar (the command line's) covers the whole run.
"""

from __future__ import annotations

from typing import Callable, Optional

__all__ = ["Progress", "notify", "stage"]

#: The protocol: ``progress(done, total, message=None)``.
Progress = Callable[[int, int, Optional[str]], None]


def notify(progress: Progress | None, done: int, total: int,
           message: str | None = None) -> None:
    """Call ``progress(done, total, message)`` unless ``progress`` is None.

    Parameters
    ----------
    progress : callable or None
        The callback (see the module docstring).
    done, total : int
        Units finished, of ``total``; ``done`` is clipped to ``[0, total]``.
    message : str, optional
        What runs now.
    """
    if progress is not None:
        total = max(int(total), 0)
        progress(min(max(int(done), 0), total), total, message)


def stage(progress: Progress | None, start: int, stop: int, total: int,
          message: str | None = None) -> Progress | None:
    """A callback for one stage that fills units ``start..stop`` of ``total``.

    Parameters
    ----------
    progress : callable or None
        The caller's callback; None gives None (a silent stage).
    start, stop : int
        The stage's share of the caller's units, ``0 <= start <= stop <= total``.
    total : int
        The caller's total.
    message : str, optional
        Shown when the stage reports no message of its own.

    Returns
    -------
    callable or None
        ``sub(done, total, message=None)`` for the stage.

    Examples
    --------
    >>> seen = []
    >>> sub = stage(lambda d, t, m: seen.append((d, t, m)), 100, 300, 1000, "poles")
    >>> sub(1, 2)
    >>> seen
    [(200, 1000, 'poles')]
    """
    if progress is None:
        return None
    if not 0 <= start <= stop <= total:
        raise ValueError(f"stage {start}..{stop} does not lie in 0..{total}")

    def sub(done: int, sub_total: int, sub_message: str | None = None) -> None:
        fraction = min(max(done / sub_total, 0.0), 1.0) if sub_total > 0 else 0.0
        notify(progress, start + round((stop - start) * fraction), total,
               sub_message if sub_message is not None else message)

    return sub
