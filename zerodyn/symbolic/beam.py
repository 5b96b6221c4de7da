"""Closed-form assumed-mode model of a planar arm of Euler–Bernoulli links.

The equation of motion, written once here::

    B(q) q̈ + c(q, q̇) + K q = D τ

with generalised coordinates ``q = [θ1 … θn, δ_1,1 … δ_1,k1, …, δ_n,1 … δ_n,kn]``
(joint angles in rad, then the modal coordinates of link 1, link 2, … in
m kg^1/2, the scale of mass-normalised shapes), joint torques ``τ`` (N m),
``D = [Iₙ; 0]``, ``K = diag(0, K_δ1, …, K_δn)`` with ``K_δi = ∫EI φ_i'' φ_i''ᵀ dx``,
and ``c = Ḃ q̇ − ∂T/∂q`` the Coriolis and centrifugal terms. There is no gravity
(a horizontal arm) and no damping.

Kinematics (De Luca & Siciliano 1991, section II): link i is a beam of length
``l_i`` along the x-axis of its frame, whose origin ``r_i`` is the joint and whose
angle is ``α_i``; a point at abscissa ``x`` is at ``r_i + R(α_i) [x, w_i(x)]ᵀ`` with
``w_i(x) = Σ_j φ_ij(x) δ_ij``. The next frame sits at the deflected tip,
``r_{i+1} = r_i + R(α_i) [l_i, w_i(l_i)]ᵀ``, turned by the tip slope:
``α_{i+1} = α_i + w_i'(l_i) + θ_{i+1}`` (``α_1 = θ_1``). The paper writes the tip
rotation as the linearised matrix ``[[1, −w'], [w', 1]]``; here it is the rotation by
the angle ``w'(l)``, which agrees to first order (the linearisation at rest is the
same) and keeps every frame orthonormal. Bodies: the beam (distributed ``ρ_i``),
the hub i (inertia ``hub_i + N_i² Im_i`` turning with ``α_i``; its mass is the tip
mass of link i − 1) and the tip body of link i (mass ``m_i`` at ``r_{i+1}``,
inertia ``I_i`` turning with ``α_i + w_i'(l_i)``). Axial shortening and geometric
stiffening are not modelled (the usual assumed-mode model of small deflection).

The kinetic energy of a beam is closed form in its modal integrals
(:class:`~zerodyn.symbolic.beam_modes.ModalIntegrals`)::

    ∫ρ|ṗ|² dx = m|ṙ|² + α̇²(J + δᵀ M_δ δ) + δ̇ᵀ M_δ δ̇ + 2α̇ wᵀδ̇
                + 2 ṙᵀ R(α) (α̇ [−vᵀδ, d]ᵀ + [0, vᵀδ̇]ᵀ)

(``m = ∫ρ``, ``d = ∫ρx``, ``J = ∫ρx²``, ``v = ∫ρφ``, ``w = ∫ρxφ``,
``M_δ = ∫ρφφᵀ``), so one symbolic derivation per structure (the number of modes of
each link) serves any beam, any shapes and any loads: every one of these numbers is a
symbol of the parameter vector (:func:`parameter_names`).

References
----------
A. De Luca and B. Siciliano, "Closed-form dynamic model of planar multilink
lightweight robots", IEEE Trans. Systems, Man, and Cybernetics 21(4), 826–839, 1991:
kinematics (section II), Lagrangian and closed-form inertia matrix (section III).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import sympy as sp

from zerodyn.errors import InputError, InputTypeError
from zerodyn.symbolic.beam_modes import BeamLink, ClampedModes, clamped_modes

__all__ = ["LINK_SCALARS", "parameter_names", "coordinate_names", "SymbolicBeamArm",
           "derive_beam_arm", "BeamArm", "tip_loads"]

#: Scalars of one link in the parameter vector: length, beam mass ∫ρ, first moment
#: ∫ρx, inertia ∫ρx² about the hub, hub inertia (with N²Im), tip mass, tip inertia.
LINK_SCALARS = ("l", "mass", "d", "J", "hub", "m", "I")


def _check_structure(modes) -> tuple[int, ...]:
    if isinstance(modes, (str, bytes)) or not hasattr(modes, "__iter__"):
        raise InputTypeError(f"modes = {modes!r} must be a sequence of integers, one per link")
    modes = tuple(modes)
    if not modes:
        raise InputError("modes = () must name at least one link")
    for k in modes:
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
            raise InputError(f"modes = {modes!r}: each link needs an integer number of modes ≥ 1")
    return tuple(int(k) for k in modes)


def parameter_names(modes) -> tuple[str, ...]:
    """Order of the parameter vector of an arm whose link i has ``modes[i-1]`` modes.

    Link by link: the scalars of :data:`LINK_SCALARS` (suffix ``i``), then
    ``v{i}_{j}``, ``w{i}_{j}``, ``phi{i}_{j}`` (φ_ij(l_i)), ``dphi{i}_{j}``
    (φ_ij'(l_i)) for j = 1 … k_i, then the upper triangles, row by row, of
    ``M{i}_{j}{k}`` (∫ρφ_ij φ_ik) and ``K{i}_{j}{k}`` (∫EI φ_ij'' φ_ik'').

    Parameters
    ----------
    modes : sequence of int
        Number of modes of each link (each ≥ 1).

    Returns
    -------
    tuple of str
    """
    names = []
    for i, k in enumerate(_check_structure(modes), start=1):
        names += [f"{s}{i}" for s in LINK_SCALARS]
        for key in ("v", "w", "phi", "dphi"):
            names += [f"{key}{i}_{j}" for j in range(1, k + 1)]
        for key in ("M", "K"):
            names += [f"{key}{i}_{a}{b}" for a in range(1, k + 1) for b in range(a, k + 1)]
    return tuple(names)


def coordinate_names(modes) -> tuple[str, ...]:
    """Names of the generalised coordinates: ``theta1 … thetan``, then
    ``delta{i}_{j}`` link by link.

    Parameters
    ----------
    modes : sequence of int
        Number of modes of each link.

    Returns
    -------
    tuple of str
        ``n + Σ k_i`` names.
    """
    modes = _check_structure(modes)
    names = [f"theta{i}" for i in range(1, len(modes) + 1)]
    for i, k in enumerate(modes, start=1):
        names += [f"delta{i}_{j}" for j in range(1, k + 1)]
    return tuple(names)


def _rot(a):
    return sp.Matrix([[sp.cos(a), -sp.sin(a)], [sp.sin(a), sp.cos(a)]])


@dataclass(frozen=True, eq=False)
class SymbolicBeamArm:
    """The symbolic assumed-mode model (the equation of the module docstring).

    Attributes
    ----------
    modes : tuple of int
        Modes per link.
    q, qd : sympy.Matrix, shape (N, 1)
        Coordinates (:func:`coordinate_names`) and their rates.
    params : tuple of sympy.Symbol
        Parameters in the order of :func:`parameter_names`.
    B : sympy.Matrix, shape (N, N)
        Mass matrix.
    c : sympy.Matrix, shape (N, 1)
        Coriolis and centrifugal terms ``Ḃq̇ − ∂T/∂q``.
    K : sympy.Matrix, shape (N, N)
        Stiffness matrix.
    joints : tuple of sympy.Matrix, shape (2, 1) each
        Positions ``r_1 … r_{n+1}`` of the joints and the end point (m).
    angles : tuple of sympy.Expr
        Frame angles ``α_1 … α_n`` and the angle of the end body
        ``α_n + w_n'(l_n)`` (rad).
    tip_deflections : tuple of sympy.Expr
        ``w_i(l_i)`` of each link (m).
    """

    modes: tuple
    q: sp.Matrix
    qd: sp.Matrix
    params: tuple
    B: sp.Matrix
    c: sp.Matrix
    K: sp.Matrix
    joints: tuple
    angles: tuple
    tip_deflections: tuple


def derive_beam_arm(modes) -> SymbolicBeamArm:
    """Derive the model of an arm whose link i has ``modes[i-1]`` assumed modes.

    Parameters
    ----------
    modes : sequence of int
        Modes per link (each ≥ 1); ``(2, 2)`` is De Luca & Siciliano's arm.

    Returns
    -------
    SymbolicBeamArm
        Cached: one derivation per structure and process.

    Raises
    ------
    zerodyn.errors.InputError
        An empty structure or a link with fewer than one mode.
    zerodyn.errors.InputTypeError
        ``modes`` is not a sequence.
    """
    return _derive(_check_structure(modes))


@functools.lru_cache(maxsize=16)
def _derive(modes: tuple) -> SymbolicBeamArm:
    n, N = len(modes), len(modes) + sum(modes)
    q = sp.Matrix(sp.symbols(list(coordinate_names(modes)), real=True))
    qd = sp.Matrix(sp.symbols([f"{s}_d" for s in coordinate_names(modes)], real=True))
    params = tuple(sp.symbols(list(parameter_names(modes)), real=True))
    P = dict(zip(parameter_names(modes), params))
    starts = np.cumsum((n,) + modes)[:-1]

    def sel(i):            # rows of q that are link i's modal coordinates, as an N-row selector
        E = sp.zeros(modes[i], N)
        for j in range(modes[i]):
            E[j, starts[i] + j] = 1
        return E

    def sym_matrix(key, i):
        k = modes[i]
        M = sp.zeros(k, k)
        for a in range(k):
            for b in range(a, k):
                M[a, b] = M[b, a] = P[f"{key}{i + 1}_{a + 1}{b + 1}"]
        return M

    def vec(key, i):
        return sp.Matrix([P[f"{key}{i + 1}_{j + 1}"] for j in range(modes[i])])

    B = sp.zeros(N, N)
    K = sp.zeros(N, N)
    r = sp.zeros(2, 1)
    alpha = sp.Integer(0)
    joints, angles, deflections = [r], [], []
    for i in range(n):
        s = {key: P[f"{key}{i + 1}"] for key in LINK_SCALARS}
        E = sel(i)
        delta = E * q
        alpha = alpha + q[i]
        Ja = sp.Matrix([alpha]).jacobian(q)                     # 1×N
        Jr = r.jacobian(q)                                       # 2×N
        R = _rot(alpha)
        Md, v, w = sym_matrix("M", i), vec("v", i), vec("w", i)
        vd = (v.T * delta)[0, 0]
        # the beam
        X = R * (sp.Matrix([-vd, s["d"]]) * Ja + sp.Matrix([[0] * N, list(v.T * E)]))
        B += (s["mass"] * Jr.T * Jr + (s["J"] + (delta.T * Md * delta)[0, 0]) * Ja.T * Ja
              + E.T * Md * E + Jr.T * X + X.T * Jr + Ja.T * w.T * E + E.T * w * Ja)
        # the hub (turns with the frame)
        B += s["hub"] * Ja.T * Ja
        # the tip body
        e = (vec("phi", i).T * delta)[0, 0]
        psi = (vec("dphi", i).T * delta)[0, 0]
        r = r + R * sp.Matrix([s["l"], e])
        Jt = r.jacobian(q)
        Jp = sp.Matrix([alpha + psi]).jacobian(q)
        B += s["m"] * Jt.T * Jt + s["I"] * Jp.T * Jp
        K += E.T * sym_matrix("K", i) * E
        joints.append(r)
        angles.append(alpha)
        deflections.append(e)
        alpha = alpha + psi
    angles.append(alpha)
    p = B * qd
    T = (qd.T * p)[0, 0] / 2
    c = p.jacobian(q) * qd - sp.Matrix([T]).jacobian(q).T
    return SymbolicBeamArm(modes, q, qd, params, B, c, K, tuple(joints), tuple(angles),
                           tuple(deflections))


@functools.lru_cache(maxsize=16)
def _compiled(modes: tuple):
    """Numeric functions of the symbolic model (lambdify with common subexpressions)."""
    sym = derive_beam_arm(modes)
    q, qd, p = list(sym.q), list(sym.qd), list(sym.params)
    B = sp.lambdify([q, p], sym.B, modules="numpy", cse=True)
    c = sp.lambdify([q, qd, p], sym.c, modules="numpy", cse=True)
    K = sp.lambdify([p], sym.K, modules="numpy")
    geo = sp.lambdify([q, p], [sp.Matrix.hstack(*sym.joints), sp.Matrix(sym.angles),
                               sp.Matrix(sym.tip_deflections)], modules="numpy", cse=True)
    return B, c, K, geo


def tip_loads(links) -> tuple[tuple[float, float], ...]:
    """The tip load of each link: everything beyond its tip lumped rigidly at the
    straight pose (De Luca & Siciliano 1991).

    For link i: ``m_t = m_i + Σ_{j>i} (ρ_j l_j + m_j)`` and ``J_t = I_i + Σ_{j>i}
    (hub_j + N_j² Im_j + ∫ρ_j (s_j + x)² dx + I_j + m_j (s_j + l_j)²)``, with ``s_j``
    the distance from the tip of link i to joint j along the straight arm. The
    first moment of the load about the tip is not kept (a point mass and a rotary
    inertia about the tip point, as the paper's clamped problem has).

    Parameters
    ----------
    links : sequence of BeamLink
        The links, link 1 first.

    Returns
    -------
    tuple of (float, float)
        ``(m_t, J_t)`` per link, kg and kg m².
    """
    links = tuple(links)
    out = []
    for i, link in enumerate(links):
        m_t, j_t, s = link.m, link.I, 0.0
        for nxt in links[i + 1:]:
            lj, rj = nxt.l, nxt.rho
            m_t += rj * lj + nxt.m
            j_t += (nxt.hub_inertia + rj * (lj ** 3 / 3 + s * lj ** 2 + s ** 2 * lj)
                    + nxt.I + nxt.m * (s + lj) ** 2)
            s += lj
        out.append((m_t, j_t))
    return tuple(out)


class BeamArm:
    """The numeric assumed-mode model of a planar arm of beam links.

    Holds no state: every method takes the coordinates it needs. Built from its
    links by :meth:`from_links` (clamped-with-tip-load shapes, :func:`tip_loads`)
    or from any shapes by :meth:`from_modes`.

    Parameters
    ----------
    links : sequence of BeamLink
        The links, link 1 (at the base) first.
    link_modes : sequence of ClampedModes
        The assumed shapes of each link (``link_modes[i].modes == links[i].modes``).

    Raises
    ------
    zerodyn.errors.InputError
        A number of shapes that does not match a link, or a shape of another beam.
    zerodyn.errors.InputTypeError
        A link that is not a :class:`~zerodyn.symbolic.beam_modes.BeamLink`.
    """

    def __init__(self, links, link_modes):
        links, link_modes = tuple(links), tuple(link_modes)
        if not links:
            raise InputError("links: an arm needs at least one link")
        for i, link in enumerate(links, start=1):
            if not isinstance(link, BeamLink):
                raise InputTypeError(f"links[{i}] = {link!r} must be a BeamLink")
        if len(link_modes) != len(links):
            raise InputError(f"link_modes: {len(link_modes)} shapes for {len(links)} links")
        for i, (link, sh) in enumerate(zip(links, link_modes), start=1):
            if not isinstance(sh, ClampedModes) or sh.modes != link.modes:
                raise InputError(f"link_modes[{i}] must be ClampedModes with {link.modes} modes")
            if not np.allclose([sh.l, sh.rho, sh.EI], [link.l, link.rho, link.EI], rtol=1e-12):
                raise InputError(f"link_modes[{i}] are the shapes of another beam")
        self.links = links
        self.link_modes = link_modes
        self.modes = tuple(link.modes for link in links)
        self.coordinates = coordinate_names(self.modes)
        self.parameter_values = self._parameter_vector()
        self._B, self._c, self._K, self._geo = _compiled(self.modes)
        self._Kmat = np.asarray(self._K(self.parameter_values), float)

    @classmethod
    def from_links(cls, links) -> "BeamArm":
        """The arm with clamped-with-tip-load shapes, each link loaded as
        :func:`tip_loads` lumps it.

        Parameters
        ----------
        links : sequence of BeamLink
            The links, link 1 first.

        Returns
        -------
        BeamArm
        """
        links = tuple(links)
        for i, link in enumerate(links, start=1):
            if not isinstance(link, BeamLink):
                raise InputTypeError(f"links[{i}] = {link!r} must be a BeamLink")
        shapes = [clamped_modes(link.l, link.rho, link.EI, link.modes, tip_mass=m_t,
                                tip_inertia=j_t)
                  for link, (m_t, j_t) in zip(links, tip_loads(links))]
        return cls(links, shapes)

    @classmethod
    def from_modes(cls, links, link_modes) -> "BeamArm":
        """The arm with the given shapes (any clamped admissible shapes).

        Parameters
        ----------
        links : sequence of BeamLink
            The links, link 1 first.
        link_modes : sequence of ClampedModes
            Shapes of each link, with as many modes as the link has.

        Returns
        -------
        BeamArm
        """
        return cls(links, link_modes)

    def _parameter_vector(self) -> np.ndarray:
        values = []
        for link, sh in zip(self.links, self.link_modes):
            g = sh.integrals
            values += [link.l, g.mass, g.first_moment, g.inertia, link.hub_inertia,
                       link.m, link.I]
            for arr in (g.v, g.w, g.tip_values, g.tip_slopes):
                values += list(arr)
            k = link.modes
            for mat in (g.mass_matrix, g.stiffness):
                values += [mat[a, b] for a in range(k) for b in range(a, k)]
        return np.array(values, float)

    @property
    def n_links(self) -> int:
        """Number of links.

        Returns
        -------
        int
        """
        return len(self.links)

    @property
    def n_coordinates(self) -> int:
        """Number of generalised coordinates ``n + Σ k_i``.

        Returns
        -------
        int
        """
        return len(self.coordinates)

    @property
    def link_mode_frequencies_rad_s(self) -> tuple[np.ndarray, ...]:
        """Per link, the frequencies of its clamped modes with its tip load, rad/s.

        Returns
        -------
        tuple of ndarray, shape (k_i,) each
        """
        return tuple(sh.frequencies_rad_s for sh in self.link_modes)

    def _q(self, q, name="q") -> np.ndarray:
        q = np.asarray(q, float)
        if q.shape != (self.n_coordinates,):
            raise InputError(f"{name} has shape {q.shape}; this arm needs "
                             f"({self.n_coordinates},) in the order {self.coordinates}")
        return q

    def mass_matrix(self, q) -> np.ndarray:
        """``B(q)``.

        Parameters
        ----------
        q : array_like, shape (N,)
            Coordinates in the order of :attr:`coordinates`, rad and m kg^1/2.

        Returns
        -------
        ndarray, shape (N, N)
        """
        return np.asarray(self._B(self._q(q), self.parameter_values), float)

    def coriolis(self, q, qd) -> np.ndarray:
        """``c(q, q̇) = Ḃ q̇ − ∂T/∂q``.

        Parameters
        ----------
        q, qd : array_like, shape (N,)
            Coordinates and their rates.

        Returns
        -------
        ndarray, shape (N,)
        """
        return np.asarray(self._c(self._q(q), self._q(qd, "qd"), self.parameter_values),
                          float).reshape(-1)

    @property
    def stiffness(self) -> np.ndarray:
        """``K``, shape (N, N) (zero on the joints).

        Returns
        -------
        ndarray, shape (N, N)
        """
        return self._Kmat.copy()

    @property
    def input_matrix(self) -> np.ndarray:
        """``D = [Iₙ; 0]``, shape (N, n).

        Returns
        -------
        ndarray, shape (N, n)
        """
        D = np.zeros((self.n_coordinates, self.n_links))
        D[:self.n_links] = np.eye(self.n_links)
        return D

    def acceleration(self, q, qd, tau) -> np.ndarray:
        """``q̈ = B⁻¹ (D τ − c − K q)``.

        Parameters
        ----------
        q, qd : array_like, shape (N,)
            Coordinates and rates.
        tau : array_like, shape (n,)
            Joint torques, N m.

        Returns
        -------
        ndarray, shape (N,)
        """
        q, qd = self._q(q), self._q(qd, "qd")
        tau = np.asarray(tau, float)
        if tau.shape != (self.n_links,):
            raise InputError(f"tau has shape {tau.shape}; this arm needs ({self.n_links},)")
        rhs = self.input_matrix @ tau - self.coriolis(q, qd) - self._Kmat @ q
        return np.linalg.solve(self.mass_matrix(q), rhs)

    def energy(self, q, qd) -> float:
        """Total energy ``½ q̇ᵀ B q̇ + ½ qᵀ K q``, J.

        Parameters
        ----------
        q, qd : array_like, shape (N,)
            Coordinates and their rates.

        Returns
        -------
        float
        """
        q, qd = self._q(q), self._q(qd, "qd")
        return float(0.5 * qd @ self.mass_matrix(q) @ qd + 0.5 * q @ self._Kmat @ q)

    def kinematics(self, q) -> dict:
        """Joint and end-point positions, frame angles, tip deflections.

        Parameters
        ----------
        q : array_like, shape (N,)
            Coordinates.

        Returns
        -------
        dict
            ``joints`` ndarray shape (2, n + 1) (m; the last column is the end
            point), ``angles`` shape (n + 1,) (rad; the frames, then the end body),
            ``tip_deflections`` shape (n,) (``w_i(l_i)``, m).
        """
        joints, angles, defl = self._geo(self._q(q), self.parameter_values)
        return {"joints": np.asarray(joints, float),
                "angles": np.asarray(angles, float).reshape(-1),
                "tip_deflections": np.asarray(defl, float).reshape(-1)}
