"""The errors and warnings of zerodyn, and the exit codes of the ``zerodyn`` command.

Every error zerodyn raises on purpose derives from :class:`ZerodynError`; its class
decides the exit code of the command (:func:`exit_code`), never the Python exception it
happens to resemble. The classes also derive from the matching built-in exception
(``ValueError`` for bad input, ``RuntimeError`` for a failed computation,
``ConnectionError`` for a cluster) so that code written against those keeps working.

Exit codes
----------
===== ===================================================================================
code  meaning
===== ===================================================================================
0     completed: the result was computed and written (an ``unstable`` verdict or a
      diverged simulation is a result too, unless ``--fail-on-divergence`` is given)
1     failure: the computation could not be finished (a failed numerical step, a
      compiler error, a cluster that died, cases left unfinished); finished work is
      kept and a re-run resumes where that applies
2     bad input: refused before anything ran (a parameter, an option, a task, an output
      path, a size over its limit); nothing was written
3     diverged, with ``--fail-on-divergence``: the result was computed and written,
      and a simulation diverged or a zero-dynamics verdict is ``unstable``
130   interrupted (Ctrl-C); finished work is kept
===== ===================================================================================

Warnings
--------
:class:`ZerodynWarning` marks a silent fallback made visible: a computation that went
on with a documented substitute (a modal basis replaced by the identity, a reference
motion of the zero dynamics replaced by z = 0). The command prints each one on
stderr as one line.
"""

from __future__ import annotations

__all__ = ["ZerodynError", "InputError", "InputTypeError", "InfeasibleTaskError", "SizeLimitError",
           "OutputPathError", "OutputBusyError", "ComputationError", "ZeroDynamicsError",
           "ClusterError",
           "ZerodynWarning", "exit_code", "EXIT_COMPLETED", "EXIT_FAILURE",
           "EXIT_BAD_INPUT", "EXIT_DIVERGED", "EXIT_INTERRUPTED", "EXIT_CODES"]

EXIT_COMPLETED = 0
EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2
EXIT_DIVERGED = 3
EXIT_INTERRUPTED = 130

#: Exit code -> meaning (the contract documented above and in the README).
EXIT_CODES = {
    EXIT_COMPLETED: "completed",
    EXIT_FAILURE: "failure",
    EXIT_BAD_INPUT: "bad input",
    EXIT_DIVERGED: "diverged (with --fail-on-divergence)",
    EXIT_INTERRUPTED: "interrupted",
}


class ZerodynError(Exception):
    """Base of every error zerodyn raises on purpose; the message is one line that
    names the offending field, value or cause."""

    exit_code = EXIT_FAILURE


class InputError(ZerodynError, ValueError):
    """Bad input, refused before anything runs: a parameter, an option, a grid."""

    exit_code = EXIT_BAD_INPUT


class InputTypeError(InputError, TypeError):
    """Bad input of the wrong type (a string where a sympy expression is expected, a
    value where a callable is); also a ``TypeError``, which such input used to raise."""


class InfeasibleTaskError(InputError):
    """A task that cannot be carried out: a desired force the environment cannot
    exert, a path that leaves the workspace or crosses a singular configuration, a
    constraint that does not pass through the start pose. The message names the time
    and the cause."""


class SizeLimitError(InputError):
    """A run whose size (grid points, cases, samples) exceeds its limit; the message
    gives the estimate of time and memory and the option that allows it."""


class OutputPathError(InputError):
    """An output path that cannot be written (checked before the run starts)."""


class OutputBusyError(InputError):
    """An output folder that another zerodyn run is writing at the same time."""


class ComputationError(ZerodynError, RuntimeError):
    """A numerical step that failed: a singular configuration met while running, an
    inverse that did not converge. The message names the time and the cause."""


class ZeroDynamicsError(ComputationError, ValueError):
    """The zero dynamics cannot be evaluated where asked: the normal-form inverse
    x = Φ⁻¹(ξ, η) did not converge or is singular there, or the decoupling matrix is
    singular there. The message names the time or the point and the cause. Raised by
    the engine (:mod:`zerodyn.symbolic.compiled`, :mod:`zerodyn.symbolic.chain`) and by
    the arm's eq (34) (:mod:`zerodyn.analysis.zero_dynamics`); also a ``ValueError``,
    as a point the caller chose is its cause."""


class ClusterError(ZerodynError, ConnectionError):
    """A Dask scheduler that cannot be reached, has no workers or died."""


class ZerodynWarning(UserWarning):
    """A computation went on with a documented substitute (a fallback made visible)."""


def exit_code(exc: BaseException) -> int:
    """The exit code of the ``zerodyn`` command for an exception, by its class.

    :class:`ZerodynError` subclasses carry their code; ``KeyboardInterrupt`` is 130;
    anything else is a failure (1).

    Parameters
    ----------
    exc : BaseException
        The exception that ended the command.

    Returns
    -------
    int
    """
    if isinstance(exc, ZerodynError):
        return exc.exit_code
    if isinstance(exc, KeyboardInterrupt):
        return EXIT_INTERRUPTED
    return EXIT_FAILURE
