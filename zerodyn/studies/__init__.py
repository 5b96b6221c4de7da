"""Batch drivers above the analysis: studies that run it over many configurations.

:mod:`~zerodyn.studies.grid` (the swept parameters and the cases),
:mod:`~zerodyn.studies.case` (one sweep case and its record),
:mod:`~zerodyn.studies.store` (the output folder), :mod:`~zerodyn.studies.backends`
(serial, local process pool, Dask), :mod:`~zerodyn.studies.runner` (the one loop of
resume, dispatch and records), and the studies on it: :mod:`~zerodyn.studies.sweep`
and :mod:`~zerodyn.studies.reproduction`.
"""
