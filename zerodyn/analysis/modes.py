"""Zero-dynamics modes labelled by the internal coordinate they live on.

Sorting the poles of a frozen-time Z2 by frequency swaps the labels of two modes
where their frequencies cross (across EI2 = 20…80 the link-2 mode of the paper's arm
passes the link-1 mode). :func:`modes_by_coordinate` names each pole pair by the
coordinate with the largest modal participation in it instead, so that a label
follows one mode through a crossing.
"""

from __future__ import annotations

import numpy as np

__all__ = ["modes_by_coordinate"]


def modes_by_coordinate(A, coordinates) -> dict:
    """The pole pair of each internal coordinate, told apart by participation factors.

    ``A`` is the first-order form of a second-order system with state ``[q, q̇]``
    (the frozen-time Z2 of eq 34, ``q`` the internal coordinates). The participation
    of coordinate j in mode i is ``|w_ij v_ij| + |w_(m+j)i v_(m+j)i|``, right (v) and
    left (w) eigenvectors normalised to ``wᵢᴴ vᵢ = 1`` (the modal participation
    factors of power-system analysis; they sum to 1 over the states and do not depend
    on how the eigenvectors are scaled). Each coordinate is given the two
    eigenvalues of largest total participation (an assignment, so no mode is given
    twice). Unlike the ascending order, this label follows a mode through a crossing
    of frequencies: the link-2 pair of the paper's arm stays ``phi2`` where it
    passes the link-1 pair.

    Parameters
    ----------
    A : array_like, shape (2m, 2m)
        The state matrix of δ[q, q̇]' = A δ[q, q̇].
    coordinates : sequence of m str
        Names of ``q`` (e.g. ``('phi1', 'phi2')``).

    Returns
    -------
    dict
        ``{name: (pole, participation)}``: the pole of the pair with the larger
        imaginary part (complex, rad/s) and the coordinate's participation in it
        (between 0 and 1; near 0.5 or below the mode is shared and the label is
        weak). Eigenvalues that coincide (an exact crossing) have no unique
        eigenvectors; the split between them is then arbitrary.

    Raises
    ------
    ValueError
        If ``A`` is not square of size twice the number of coordinates, or not
        finite.
    """
    import scipy.linalg
    from scipy.optimize import linear_sum_assignment

    A = np.asarray(A, float)
    m = len(coordinates)
    if A.shape != (2 * m, 2 * m):
        raise ValueError(f"A has shape {A.shape}; {m} coordinates need ({2 * m}, {2 * m})")
    if not np.all(np.isfinite(A)):
        raise ValueError("A is not finite")
    s, left, right = scipy.linalg.eig(A, left=True, right=True)
    scale = np.einsum("ki,ki->i", left.conj(), right)
    p = np.abs(left.conj() * right / scale)                      # (2m states, 2m modes)
    per_coordinate = p[:m] + p[m:]                               # (m, 2m)
    per_coordinate /= per_coordinate.sum(axis=0, keepdims=True)
    slots, modes = linear_sum_assignment(-np.repeat(per_coordinate, 2, axis=0))
    out = {}
    for j, name in enumerate(coordinates):
        mine = modes[slots // 2 == j]
        k = mine[np.argmax(s[mine].imag)]
        out[name] = (complex(s[k]), float(per_coordinate[j, mine].mean()))
    return out
