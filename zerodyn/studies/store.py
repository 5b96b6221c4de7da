"""The output folder of a study: one record per finished job, a table, a manifest.

With an output folder ``DIR``:

* ``DIR/cases/<key>.json`` — one record per finished job, written by the parent
  process atomically (temporary file and :func:`os.replace`) as soon as the job
  finishes, so an interrupted study loses nothing that had finished;
* ``DIR/results.parquet`` (``results.csv`` when pyarrow is not installed) — the
  study's table, rebuilt from the records while jobs finish (at most once every
  :data:`TABLE_INTERVAL_S`) and at the end;
* ``DIR/<study>.json`` — what the last run was asked to do (the manifest).

A record is read back (the study resumes instead of computing the job again) when it
is valid JSON and the study accepts it (same parameters, same settings, a status it
keeps); a damaged record is computed again, with a warning.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from zerodyn.errors import ZerodynWarning
from zerodyn.files import atomic_file, dumps, write_text_atomic

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["Store", "read_table", "TABLE_INTERVAL_S"]

#: Least time between two rewrites of the results table while jobs finish, s.
TABLE_INTERVAL_S = 1.0


def _table_format() -> str:
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return "csv"
    return "parquet"


def read_table(path) -> pd.DataFrame:
    """Read a study table written by a :class:`Store` (Parquet or CSV).

    Parameters
    ----------
    path : str or Path
        ``results.parquet`` or ``results.csv``; the suffix chooses the reader.

    Returns
    -------
    pandas.DataFrame
        The table; from CSV, the ``completed`` column as pandas' nullable boolean.
    """
    import pandas as pd

    path = Path(path)
    if path.suffix == ".parquet":
        return pd.read_parquet(path)
    df = pd.read_csv(path)
    if "completed" in df:
        df["completed"] = df["completed"].astype("boolean")
    return df


def _atomic_write(path: Path, write) -> None:
    with atomic_file(path) as tmp:
        write(tmp)


class Store:
    """The output folder ``out`` of a study.

    Parameters
    ----------
    out : Path
        The folder (created by :meth:`prepare`).
    manifest_name : str
        File name of the manifest (``"sweep.json"``).

    Attributes
    ----------
    cases : Path
        Folder of the records.
    table_path : Path
        ``results.parquet`` or ``results.csv``.
    """

    def __init__(self, out: Path, *, manifest_name: str = "study.json"):
        self.out = Path(out)
        self.cases = self.out / "cases"
        self.manifest_name = manifest_name
        self.format = _table_format()
        self.table_path = self.out / f"results.{self.format}"

    def load(self, key: str, accept: Callable[[dict], bool]) -> dict | None:
        """The record of job ``key`` if it exists, is valid JSON and ``accept(record)``;
        otherwise None (the job is computed again).

        Parameters
        ----------
        key : str
            The job's key (:attr:`zerodyn.studies.backends.Job.key`).
        accept : callable
            ``accept(record) -> bool``: whether a stored record may be reused.

        Returns
        -------
        dict or None
            The stored record, or None (missing, unreadable, invalid JSON — with a
            warning — or not accepted).
        """
        path = self.cases / f"{key}.json"
        try:
            rec = json.loads(path.read_text())
        except OSError:
            return None
        except ValueError:
            import warnings

            warnings.warn(f"case record {str(path)!r} is not valid JSON; computing the case "
                          "again", ZerodynWarning, stacklevel=2)
            return None
        return rec if isinstance(rec, dict) and accept(rec) else None

    def prepare(self, manifest: dict) -> None:
        """Create the folder and write the manifest.

        Parameters
        ----------
        manifest : dict
            What the study stores about itself (JSON-serialisable; written to
            ``out / manifest_name``).
        """
        self.cases.mkdir(parents=True, exist_ok=True)
        write_text_atomic(self.out / self.manifest_name, dumps(manifest) + "\n")

    def write(self, key: str, rec: dict) -> None:
        """Write the record of job ``key`` (atomically).

        Parameters
        ----------
        key : str
            The job's key; the record goes to ``cases/<key>.json``.
        rec : dict
            The record (JSON-serialisable).
        """
        write_text_atomic(self.cases / f"{key}.json", dumps(rec) + "\n")

    def write_table(self, df: pd.DataFrame) -> Path:
        """Write the table (atomically).

        Parameters
        ----------
        df : pandas.DataFrame
            The study's table.

        Returns
        -------
        Path
            :attr:`table_path` (Parquet when pyarrow is installed, else CSV).
        """
        if self.format == "parquet":
            _atomic_write(self.table_path, lambda p: df.to_parquet(p, index=False))
        else:
            _atomic_write(self.table_path, lambda p: df.to_csv(p, index=False))
        return self.table_path
