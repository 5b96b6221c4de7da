"""Everything zerodyn writes: strict JSON, atomic files, checked paths, locked folders.

Complete or absent
------------------
Every file zerodyn writes goes through :func:`atomic_file`: written to a temporary
file in the same folder, flushed to disk and moved onto its name, so that a full
disk or an interrupt leaves the earlier file (or none), never a truncated one.

JSON and non-finite numbers
---------------------------
Every JSON document zerodyn writes (``--json`` output, ``summary.json``,
``sweep.json``, a sweep's case records) is strict JSON (RFC 8259): no ``NaN``,
``Infinity`` or ``-Infinity``. The policy, the same everywhere:

* a non-finite number (NaN, +inf, -inf, numpy scalars and array entries included)
  is written as ``null``;
* when the document is an object and at least one number was replaced, it gains a
  top-level key ``"non_finite"``: an object mapping the JSON Pointer (RFC 6901) of
  each replaced value to ``"nan"``, ``"inf"`` or ``"-inf"`` (the first
  :data:`NON_FINITE_LISTED` of them, in document order; ``"non_finite_count"`` gives
  the total), so that an overflow (``inf``) stays distinguishable from an undefined
  value (``nan``).

Output paths
------------
:func:`check_output_file` and :func:`check_output_folder` are called before a run
starts: a path whose folder is missing or not writable, a file name that is an
existing folder (or the reverse) is refused with :class:`OutputPathError`, so that
no computed result is lost to an unwritable place at the end of a run. A folder with
no write permission is refused even for the superuser.

Locked folders
--------------
:class:`OutputFolder` holds an exclusive ``flock`` on an output folder for the length
of a run: a second run into the same folder at the same time is refused at once with
:class:`OutputBusyError` instead of mixing its
files with the first run's. The lock is on the folder itself, so it leaves no file
behind; a folder created for a run that then wrote nothing is removed again.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import stat
import tempfile
from pathlib import Path

import numpy as np

from zerodyn.errors import OutputBusyError, OutputPathError

__all__ = ["json_safe", "dumps", "write_json", "write_text_atomic", "atomic_file", "check_output_file",
           "check_output_folder", "OutputFolder", "NON_FINITE_LISTED"]

#: At most this many replaced values are listed under ``"non_finite"``.
NON_FINITE_LISTED = 100


def _pointer_token(key) -> str:
    return str(key).replace("~", "~0").replace("/", "~1")


def json_safe(value):
    """``value`` as plain JSON types with every non-finite number replaced by None.

    Parameters
    ----------
    value : object
        dicts, lists, tuples, numpy arrays and scalars, floats, ints, str, bool, None.

    Returns
    -------
    (object, list of (str, str))
        The converted value and the (JSON Pointer, ``'nan' | 'inf' | '-inf'``) of each
        replaced number, in document order.

    Raises
    ------
    TypeError
        A complex number or a value of another type, named by its JSON Pointer.
    """
    found = []
    return _convert(value, "", found), found


def _convert(value, path: str, found: list):
    """``value`` as JSON types; appends (pointer, kind) of a replaced number to
    ``found``. ``path`` is the JSON Pointer of ``value``."""
    if isinstance(value, dict):
        out = {str(k): _convert(v, f"{path}/{_pointer_token(k)}", found)
               for k, v in value.items()}
    elif isinstance(value, (list, tuple, np.ndarray)):
        out = [_convert(v, f"{path}/{i}", found)
               for i, v in enumerate(value)]
    elif isinstance(value, (bool, np.bool_)):
        out = bool(value)
    elif isinstance(value, (int, np.integer)):
        out = int(value)
    elif isinstance(value, (float, np.floating)):
        v = float(value)
        if math.isfinite(v):
            out = v
        else:
            found.append((path or "/", "nan" if math.isnan(v) else
                          ("inf" if v > 0 else "-inf")))
            out = None
    elif isinstance(value, (complex, np.complexfloating)):
        raise TypeError(f"{path or '/'}: complex value {value!r}; write real and "
                        "imaginary parts separately")
    elif value is None or isinstance(value, str):
        out = value
    elif isinstance(value, Path):
        out = str(value)
    else:
        raise TypeError(f"{path or '/'}: {type(value).__name__} is not JSON data")
    return out


def dumps(data, *, indent: int | None = 1) -> str:
    """Strict JSON text of ``data`` under the module's non-finite policy.

    Parameters
    ----------
    data : object
        JSON data as :func:`json_safe` takes it.
    indent : int or None
        Indentation of :func:`json.dumps`.

    Returns
    -------
    str
    """
    safe, found = json_safe(data)
    if found and isinstance(safe, dict):
        safe["non_finite"] = dict(found[:NON_FINITE_LISTED])
        safe["non_finite_count"] = len(found)
    return json.dumps(safe, indent=indent, allow_nan=False)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def flush_to_disk(path) -> None:
    """Flush a written file, or every file directly in a folder, to disk (:func:`os.fsync`).

    The step :func:`atomic_file` takes before its rename; a folder that is renamed into
    place as a whole (a compiled-model cache entry) is flushed file by file first.

    Parameters
    ----------
    path : str or Path
        A file, or a folder whose files are flushed.
    """
    path = Path(path)
    files = [f for f in path.iterdir() if f.is_file()] if path.is_dir() else [path]
    for f in files:
        fd = os.open(f, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


@contextlib.contextmanager
def atomic_file(path):
    """A temporary file in ``path``'s folder that becomes ``path`` when the block ends
    without an error: a reader, and a later run, sees the old file or the whole new
    one, never a part.

    The block writes to the yielded path (which keeps ``path``'s suffix, so that a
    writer choosing its format by the suffix, as matplotlib does, still can). When the
    block ends normally the file is flushed to disk (:func:`os.fsync`), given the mode
    an ordinary new file gets (0666 less the umask) and moved onto ``path`` with
    :func:`os.replace`; when it ends by an exception (a full disk, an interrupt) the
    temporary file is removed and an earlier ``path`` is left as it was.

    Parameters
    ----------
    path : str or Path
        The file; its folder must exist.

    Yields
    ------
    Path
        The temporary file to write.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".tmp{path.suffix}",
                               dir=path.parent)
    os.close(fd)
    try:
        try:
            yield Path(tmp)
            flush_to_disk(tmp)
            os.chmod(tmp, 0o666 & ~_umask())
            os.replace(tmp, path)
        except OSError as exc:           # named by the file meant, not the temporary
            if exc.filename not in (None, tmp) or not exc.errno:
                raise
            raise OSError(exc.errno, exc.strerror, str(path)) from exc
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_text_atomic(path, text: str) -> Path:
    """Write ``text`` to ``path`` through :func:`atomic_file`: complete or not at all,
    and an earlier file is replaced only by a complete one.

    Parameters
    ----------
    path : str or Path
        The file; its folder must exist.
    text : str
        The content, written as UTF-8.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    with atomic_file(path) as tmp, open(tmp, "w", encoding="utf-8") as fh:
        fh.write(text)
    return path


def write_json(path, data, *, indent: int | None = 1) -> Path:
    """Strict JSON (see :func:`dumps`) written atomically to ``path``.

    Parameters
    ----------
    path : str or Path
        The file; its folder must exist.
    data : object
        JSON data as :func:`json_safe` takes it.
    indent : int or None
        Indentation of :func:`json.dumps`.

    Returns
    -------
    Path
        ``path``.
    """
    return write_text_atomic(path, dumps(data, indent=indent) + "\n")


# ------------------------------------------------------------------ checked paths
def _short(path, limit: int = 80) -> str:
    """``repr`` of a path for a one-line message, its middle elided past ``limit``."""
    text = str(path)
    if len(text) > limit:
        text = f"{text[:limit // 2]}...{text[-limit // 2:]} ({len(text)} characters)"
    return repr(text)


def _writable_folder(folder: Path, option: str, shown: str) -> None:
    if not os.access(folder, os.W_OK | os.X_OK) or (
            os.geteuid() == 0 and not folder.stat().st_mode
            & (stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH)):
        raise OutputPathError(f"{option} {shown}: folder {str(folder)!r} is not writable")
    try:   # a read-only file system passes the permission test
        fd, probe = tempfile.mkstemp(prefix=".zerodyn-probe-", dir=folder)
    except OSError as exc:
        raise OutputPathError(f"{option} {shown}: cannot write in {str(folder)!r}: "
                              f"{exc.strerror}") from None
    os.close(fd)
    os.unlink(probe)


def check_output_file(path, *, option: str, suffixes: tuple[str, ...] = ()) -> Path:
    """Refuse an output file that cannot be written, before any work is done.

    Parameters
    ----------
    path : str or Path
        The output file to be written.
    option : str
        Name of the option or argument, for the message (e.g. ``'--csv'``).
    suffixes : tuple of str, optional
        Accepted file name endings (lower case, with the dot), e.g. ``('.png',)``.

    Returns
    -------
    Path

    Raises
    ------
    OutputPathError
        The folder is missing or not writable, the path is a folder, an existing file
        is not writable, or the suffix is not accepted.
    """
    try:
        return _check_output_file(path, option=option, suffixes=suffixes)
    except OSError as exc:      # a name too long, a loop of links: the path is at fault
        raise OutputPathError(f"{option} {_short(path)}: {exc.strerror}") from None


def _check_output_file(path, *, option: str, suffixes: tuple[str, ...] = ()) -> Path:
    p = Path(path)
    shown = repr(str(path))
    if str(path).strip() == "":
        raise OutputPathError(f"{option}: an empty file name")
    if p.is_dir():
        raise OutputPathError(f"{option} {shown} is a folder, not a file")
    if suffixes and p.suffix.lower() not in suffixes:
        raise OutputPathError(f"{option} {shown}: the file name must end in "
                              f"{' or '.join(suffixes)}")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.exists():
        raise OutputPathError(f"{option} {shown}: folder {str(parent)!r} does not exist")
    if not parent.is_dir():
        raise OutputPathError(f"{option} {shown}: {str(parent)!r} is not a folder")
    if p.exists() and not os.access(p, os.W_OK):
        raise OutputPathError(f"{option} {shown}: the existing file is not writable")
    _writable_folder(parent, option, shown)
    return p


def check_output_folder(path, *, option: str) -> Path:
    """Refuse an output folder that cannot be created or written, before any work.

    The folder itself may be missing (it is created later); then its nearest
    existing ancestor must be a writable folder.

    Parameters
    ----------
    path : str or Path
        The output folder.
    option : str
        The option or argument that named it, for the message (``"--out"``).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    OutputPathError
    """
    try:
        return _check_output_folder(path, option=option)
    except OSError as exc:
        raise OutputPathError(f"{option} {_short(path)}: {exc.strerror}") from None


def _check_output_folder(path, *, option: str) -> Path:
    p = Path(path)
    shown = repr(str(path))
    if str(path).strip() == "":
        raise OutputPathError(f"{option}: an empty folder name")
    if p.exists() and not p.is_dir():
        raise OutputPathError(f"{option} {shown} exists and is not a folder")
    probe = p
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise OutputPathError(f"{option} {shown}: {str(probe)!r} is a file, not a folder")
    _writable_folder(probe, option, shown)
    return p


class OutputFolder:
    """An output folder held exclusively for one run (a context manager).

    On entry the folder is checked (:func:`check_output_folder`), created if missing
    and locked with ``flock`` (released on exit, and by the system if the process
    dies). On exit, a folder this run created is removed if it is still empty.

    Parameters
    ----------
    path : str or Path
        The output folder (created if missing).
    option : str
        For messages, e.g. ``'--out'``.

    Raises
    ------
    OutputPathError
        The folder cannot be created or written.
    OutputBusyError
        Another run holds the folder.
    """

    def __init__(self, path, *, option: str = "--out"):
        self.path = Path(path)
        self.option = option
        self._fd = None
        self._created: list[Path] = []

    def __enter__(self) -> "OutputFolder":
        import fcntl

        check_output_folder(self.path, option=self.option)
        missing = []
        p = self.path
        while not p.exists():
            missing.append(p)
            p = p.parent
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputPathError(f"{self.option} {str(self.path)!r}: cannot create the "
                                  f"folder: {exc.strerror}") from None
        self._created = missing
        self._fd = os.open(self.path, os.O_RDONLY)
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(self._fd)
            self._fd = None
            raise OutputBusyError(f"{self.option} {str(self.path)!r} is being written by "
                                  "another zerodyn run; wait for it to finish or choose "
                                  "another folder") from None
        return self

    def __exit__(self, *exc) -> None:
        import fcntl

        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None
        for p in self._created:          # innermost first
            try:
                p.rmdir()
            except OSError:
                break
