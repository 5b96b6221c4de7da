"""Zero-dynamics modes labelled by their internal coordinate (participation factors)
against systems whose modes are known by construction."""

import numpy as np
import pytest

from zerodyn.analysis.modes import modes_by_coordinate


def _second_order(K):
    """First-order form [q, q̇] of q̈ = −K q."""
    m = K.shape[0]
    return np.block([[np.zeros((m, m)), np.eye(m)], [-K, np.zeros((m, m))]])


def test_modes_by_coordinate_follow_each_coordinate_through_a_crossing():
    # q1 feels q2 but not the other way round (as link 1 carries motor 2's rotor):
    # the q1 mode has ω² = a, the q2 mode ω² = c, and the q2 mode's eigenvector has a
    # q1 part that outweighs its q2 part near the crossing.
    a, b = 4.0e4, -3.0e4
    for c in (1.0e4, 3.9e4, 4.1e4, 9.0e4):
        A = _second_order(np.array([[a, b], [0.0, c]]))
        modes = modes_by_coordinate(A, ("q1", "q2"))
        assert abs(modes["q1"][0].imag) == pytest.approx(np.sqrt(a), rel=1e-12)
        assert abs(modes["q2"][0].imag) == pytest.approx(np.sqrt(c), rel=1e-12)
        assert modes["q1"][1] == pytest.approx(1.0) and modes["q2"][1] == pytest.approx(1.0)
        # the right eigenvector alone would call the q2 mode a q1 mode here
        s, v = np.linalg.eig(A)
        k = np.argmin(np.abs(s.imag - np.sqrt(c)))
        if abs(c - a) < 0.1 * a:
            assert abs(v[0, k]) > abs(v[1, k])
    swapped = modes_by_coordinate(_second_order(np.array([[9.0e4, 0.0], [b, a]])),
                                     ("q2", "q1"))
    assert abs(swapped["q1"][0].imag) == pytest.approx(np.sqrt(a), rel=1e-12)


def test_modes_by_coordinate_refuses_a_bad_matrix():
    with pytest.raises(ValueError, match="3 coordinates need"):
        modes_by_coordinate(np.eye(4), ("a", "b", "c"))
    with pytest.raises(ValueError, match="not finite"):
        modes_by_coordinate(np.full((4, 4), np.nan), ("a", "b"))
