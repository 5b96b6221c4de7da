"""Comparing eigenvalues, poles and zeros as sets, never by sort order.

Sorting complex numbers by real or imaginary part flips the order of two values whose
keys differ only by rounding (a real pole with imaginary part 0 or 6e-14), so that a
test passes on one processor and fails on another. These helpers pair the two sets by
the assignment of least total distance (scipy's ``linear_sum_assignment``) and compare
paired values.
"""

import numpy as np
from scipy.optimize import linear_sum_assignment


def paired(found, reference):
    """(found, reference) as complex arrays reordered by the least-distance pairing."""
    found = np.asarray(found, complex).reshape(-1)
    reference = np.asarray(reference, complex).reshape(-1)
    assert found.shape == reference.shape, (found, reference)
    rows, cols = linear_sum_assignment(np.abs(found[:, None] - reference[None, :]))
    return found[rows], reference[cols]


def set_distance(found, reference) -> float:
    """The largest distance between paired values (0 for empty sets)."""
    a, b = paired(found, reference)
    return float(np.max(np.abs(a - b), initial=0.0))


def assert_same_set(found, reference, *, rtol=0.0, atol=0.0):
    """Every value of ``found`` is within atol + rtol |r| of its partner r."""
    a, b = paired(found, reference)
    assert np.all(np.abs(a - b) <= atol + rtol * np.abs(b)), (a, b)
