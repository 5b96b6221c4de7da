r"""Zero dynamics of any square control-affine system along a desired output trajectory.

:func:`zero_dynamics_along` is the general form of the arm's analysis (eq 34 and
Fig. 6): for a :class:`~zerodyn.symbolic.systems.ControlAffineSystem` and desired
outputs y_d(t) it returns, on a time grid,

* the reference internal motion η*(t) — the tracking dynamics
  η' = q(ξ_d(t), η, v(t)) integrated from η0 (``eta_reference="integrated"``), or
  η0 held (``"fixed"``), or given;
* the blocks Z1 … Z4 of η' ≈ Z1 ξ_d + Z2 η + Z3 v + Z4 about (ξ_d(t), η*(t), v(t))
  (exact Jacobians, see :mod:`zerodyn.symbolic.compiled`);
* the frozen-time poles of Z2(t) (:class:`~zerodyn.analysis.poles.FrozenPoles`);
* the transition matrix of δη' = Z2(t) δη and its finite-time Lyapunov exponent
  (:func:`zerodyn.analysis.ltv.transition_growth`);
* with ``sampling_period``, the zero-dynamics poles of the plant under the exact
  input–output-linearising controller held by a zero-order hold: at each time the
  closed loop is linearised about (x*(t), u*(t)), discretised exactly, and the
  eigenvalues λ of the one-sample map are reported as s = ln(λ)/T; the zero-dynamics
  modes are the ones assigned to the frozen poles of Z2 (a minimum-distance
  assignment). In the limit T → 0 they are the continuous closed-loop poles, which
  at an equilibrium are exactly the zero-dynamics poles and the servo poles.

Frozen-time poles do not decide the stability of a time-varying system; the
transition matrix does (see :mod:`zerodyn.analysis.ltv`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from zerodyn.analysis.ltv import TransitionGrowth, transition_growth
from zerodyn.analysis.poles import FrozenPoles, sorted_by_imag
from zerodyn.progress import notify

__all__ = ["ZeroDynamicsAlong", "zero_dynamics_along", "ETA_REFERENCES"]

#: How the internal reference motion η*(t) is obtained.
ETA_REFERENCES = ("integrated", "fixed")


@dataclass(frozen=True)
class ZeroDynamicsAlong:
    """The zero dynamics linearised along a desired output trajectory.

    Attributes
    ----------
    times : ndarray, shape (N,), s
    eta : ndarray, shape (N, k)
        η*(t), the internal motion linearised about.
    xi : ndarray, shape (N, Σr)
        ξ_d(t).
    reference_inputs : ndarray, shape (N, m)
        v(t) = (y_d,i^(r_i)(t)).
    states : ndarray, shape (N, n)
        x*(t) = Φ⁻¹(ξ_d, η*).
    inputs : ndarray, shape (N, m)
        u*(t), the input of exact tracking.
    Z1, Z2, Z3 : ndarray, shapes (N, k, Σr), (N, k, k), (N, k, m)
    Z4 : ndarray, shape (N, k)
    decoupling_margin : ndarray, shape (N,)
        σ_min(A(x*(t))).
    frozen : FrozenPoles
        Eigenvalues of Z2(t), shape (N, k), each row sorted by imaginary part.
    growth : TransitionGrowth or None
        Transition matrix of δη' = Z2(t) δη (None when k = 0).
    sampled : dict of float -> ndarray, shape (N, k), complex
        Per sampling period T: the sampled-data zero-dynamics poles s = ln(λ)/T.
    closed_loop_poles : ndarray, shape (N, n), complex, or None
        Poles of the continuous closed loop (with ``sampling_period`` only).
    all_sampled : dict of float -> ndarray, shape (N, n), complex
        Every pole of the sampled loop.
    servo_poles : ndarray of complex or None
    label : str
    exogenous : ndarray, shape (N, n_w)
        w(t), the exogenous signals held (n_w = 0 without them).
    Zw : ndarray, shape (N, k, n_w)
        ∂q/∂w along the trajectory (Z4 contains Zw w).
    """

    times: np.ndarray
    eta: np.ndarray
    xi: np.ndarray
    reference_inputs: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    Z1: np.ndarray
    Z2: np.ndarray
    Z3: np.ndarray
    Z4: np.ndarray
    decoupling_margin: np.ndarray
    frozen: FrozenPoles
    growth: TransitionGrowth | None
    sampled: dict = field(default_factory=dict)
    closed_loop_poles: np.ndarray | None = None
    all_sampled: dict = field(default_factory=dict)
    servo_poles: np.ndarray | None = None
    label: str = ""
    exogenous: np.ndarray | None = None
    Zw: np.ndarray | None = None

    @property
    def poles(self) -> np.ndarray:
        """Frozen-time poles, shape (N, k)."""
        return self.frozen.poles

    @property
    def ftle(self) -> float:
        """Finite-time Lyapunov exponent of δη' = Z2(t) δη, 1/s (nan when k = 0)."""
        return float("nan") if self.growth is None else self.growth.ftle

    def ss(self, index: int):
        """``control.ss(Z2, Z3, I, 0)`` at grid point ``index``.

        Parameters
        ----------
        index : int
            The grid point, ``0 <= index < N`` (time ``times[index]``).

        Returns
        -------
        control.StateSpace
            The frozen-time linear zero dynamics δη' = Z2 δη + Z3 δv, with the state
            η as the output: k states, m inputs, k outputs.
        """
        import control

        k = self.Z2.shape[1]
        return control.ss(self.Z2[index], self.Z3[index], np.eye(k),
                          np.zeros((k, self.Z3.shape[2])))

    def to_pandas(self):
        """Long table of poles: t, index, case ('frozen' or 'sampled'), period, real, imag.

        Returns
        -------
        pandas.DataFrame
            One row per pole and grid point: ``t`` (s), ``index`` (of the pole in
            its row), ``case``, ``period`` (s; 0 for the frozen poles), ``real`` and
            ``imag`` (1/s and rad/s), the frozen poles first, then each sampling
            period of ``sampled``.
        """
        import pandas as pd

        N, k = self.poles.shape
        frames = [pd.DataFrame({"t": np.repeat(self.times, k), "index": np.tile(np.arange(k), N),
                                "case": "frozen", "period": 0.0,
                                "real": self.poles.real.ravel(),
                                "imag": self.poles.imag.ravel()})]
        for T, P in self.sampled.items():
            frames.append(pd.DataFrame({"t": np.repeat(self.times, k),
                                        "index": np.tile(np.arange(k), N), "case": "sampled",
                                        "period": T, "real": P.real.ravel(),
                                        "imag": P.imag.ravel()}))
        return pd.concat(frames, ignore_index=True)

    def plot(self, axes=None):
        """Pole map, poles against time and transition growth (matplotlib, lazily).

        Parameters
        ----------
        axes : sequence of three Axes, optional
            Where to draw the pole map, the poles against time and the transition growth
            (default: a new pyplot figure).

        Returns
        -------
        sequence of Axes
        """
        from zerodyn.reporting.engine_figures import plot_zero_dynamics_along

        return plot_zero_dynamics_along(self, axes=axes)


def _assign(targets, candidates) -> np.ndarray:
    """The candidates assigned to the targets at least total distance, shape (k,)."""
    from scipy.optimize import linear_sum_assignment

    targets = np.asarray(targets, complex)
    candidates = np.asarray(candidates, complex)
    cost = np.abs(targets[:, None] - candidates[None, :])
    cost = np.where(np.isfinite(cost), cost, 1e300)
    rows, cols = linear_sum_assignment(cost)
    out = np.empty(targets.size, complex)
    out[rows] = candidates[cols]
    return out


def _times(times) -> np.ndarray:
    times = np.asarray(times, float)
    if times.ndim != 1 or times.size < 2 or not np.all(np.isfinite(times)) or np.any(
            np.diff(times) <= 0):
        raise ValueError("times must be an increasing 1-D grid of at least 2 finite values")
    return times


def _periods(sampling_period) -> list:
    if sampling_period is None:
        return []
    values = np.atleast_1d(np.asarray(sampling_period, float)).tolist()
    for T in values:
        if not (np.isfinite(T) and T > 0):
            raise ValueError(f"sampling_period = {T!r} must be a positive number of seconds")
    return values


def zero_dynamics_along(system, trajectory, times, *, sampling_period=None,
                        servo_poles=None, eta0=None, eta_reference="integrated", eta=None,
                        params=None, exogenous=None, substeps: int = 4, label: str = "",
                        progress=None) -> ZeroDynamicsAlong:
    """The zero dynamics linearised along a desired output trajectory.

    Parameters
    ----------
    system : ControlAffineSystem, CompiledZeroDynamics, OutputChain or ChainZeroDynamics
        A system is turned into its zero dynamics with ``eta`` (compiled once, cached);
        a user-given :class:`~zerodyn.symbolic.chain.OutputChain` into its own.
    trajectory : callable
        ``trajectory(t)`` returns, per output i, (y_d,i(t), y_d,i'(t), …) with at least
        r_i + 1 values (a zerodyn ``Trajectory``'s ``derivatives(t, r)`` gives one).
    times : array_like, shape (N,), s
        Increasing grid.
    sampling_period : float or sequence of float, s, optional, keyword-only
        Adds the sampled-data zero-dynamics poles for each period.
    servo_poles : sequence of Σr complex, optional, keyword-only
        Poles of the output-error chains of the controller
        u = A⁻¹(v − b − Σ c_ik (ξ_ik − ξ_d,ik)); the first r_1 belong to output 1.
        Default: no error feedback (the exact linearising law v = y_d^(r) alone).
    eta0 : array_like, shape (k,), optional, keyword-only
        η*(times[0]); default zeros.
    eta_reference : {"integrated", "fixed"} or array_like of shape (N, k), keyword-only
        ``"integrated"``: η*(t) solves the tracking dynamics from ``eta0`` (on the
        compiled vector field, DOP853 at rtol 1e-9); ``"fixed"``: η* = ``eta0`` at every time;
        an array: η*(t) given.
    eta : sequence of sympy expressions, optional, keyword-only
        The complement η(x) when ``system`` is a ControlAffineSystem.
    params : Mapping, optional, keyword-only
        Parameter values.
    exogenous : callable, optional, keyword-only
        ``exogenous(t)`` returns the n_w exogenous signals w(t) of an
        :class:`~zerodyn.symbolic.chain.OutputChain` (e.g. a desired contact force and
        its derivatives), held at their given values along the trajectory.
    substeps : int, keyword-only
        Exponential-midpoint steps per grid interval of the transition matrix.
    label : str, keyword-only
        Names the case in tables and plots.
    progress : callable, optional, keyword-only
        ``progress(done, total, message=None)`` in grid points (:mod:`zerodyn.progress`).

    Returns
    -------
    ZeroDynamicsAlong

    Raises
    ------
    ValueError
        A trajectory without the derivatives the relative degree needs, a bad grid,
        an unknown ``eta_reference``, a singular decoupling matrix on the way.
    """
    from zerodyn.symbolic.chain import ChainZeroDynamics, OutputChain
    from zerodyn.symbolic.compiled import CompiledZeroDynamics

    if isinstance(system, (CompiledZeroDynamics, ChainZeroDynamics)):
        zd = system
    elif isinstance(system, OutputChain):
        zd = system.zero_dynamics()
    else:
        zd = system.zero_dynamics(eta=eta, params=params)
    times = _times(times)
    periods = _periods(sampling_period)
    if not callable(trajectory):
        raise TypeError("trajectory must be a callable t -> per-output derivatives, got "
                        f"{type(trajectory).__name__}")
    p = zd.parameter_array(params)
    k, N = zd.dimension, times.size

    def jet(t):
        return zd.jet(trajectory(float(t)), where=f"trajectory({float(t):.6g})")

    if exogenous is not None and not callable(exogenous):
        raise TypeError("exogenous must be a callable t -> w(t), got "
                        f"{type(exogenous).__name__}")
    if exogenous is None and zd.nexogenous:
        raise ValueError(f"the chain has {zd.nexogenous} exogenous signals: give "
                         "exogenous=callable t -> w(t)")

    def signals(t):
        return zd._exogenous(None if exogenous is None else exogenous(float(t)),
                             where=f"exogenous({float(t):.6g})")

    jets = [jet(t) for t in times]
    ws = [signals(t) for t in times]
    e0 = zd._eta(eta0)
    last = [None]

    if isinstance(eta_reference, str):
        if eta_reference not in ETA_REFERENCES:
            raise ValueError(f"eta_reference = {eta_reference!r} is not one of "
                             f"{', '.join(ETA_REFERENCES)} or an (N, k) array")
        if eta_reference == "fixed" or k == 0:
            etas = np.tile(e0, (N, 1))
        else:
            from scipy.integrate import solve_ivp

            def rhs(t, e):
                xi, v = jet(t)
                rate, last[0] = zd._rate(xi, e, v, p, last[0], signals(t))
                return rate

            sol = solve_ivp(rhs, (times[0], times[-1]), e0, t_eval=times, method="DOP853",
                            rtol=1e-9, atol=1e-12)
            if not sol.success:
                raise ValueError(f"integrating the tracking dynamics failed: {sol.message}; "
                                 "use eta_reference='fixed'")
            etas = sol.y.T
            last[0] = None
    else:
        etas = np.asarray(eta_reference, float).reshape(N, k)

    C_servo = None if servo_poles is None else np.asarray(servo_poles, complex)
    fields = {key: [] for key in ("xi", "v", "x", "u", "Z1", "Z2", "Z3", "Z4", "sv",
                                   "Zw")}
    cl_poles, sampled, all_sampled = [], {T: [] for T in periods}, {T: [] for T in periods}
    for i, t in enumerate(times):
        xi, v = jets[i]
        pt = zd._point(xi, etas[i], v, p, last[0], ws[i])
        last[0] = pt.state
        for key, value in zip(fields, (xi, v, pt.state, pt.input, pt.Z1, pt.Z2, pt.Z3,
                                       pt.Z4, pt.decoupling_margin)):
            fields[key].append(value)
        fields["Zw"].append(pt.Zw)
        if periods:
            loop = zd.closed_loop(pt, None if isinstance(zd, ChainZeroDynamics) else params,
                                  servo_poles=servo_poles)
            cl_poles.append(loop.poles)
            for T in periods:
                s = loop.sampled_poles(T)
                all_sampled[T].append(s)
                sampled[T].append(_assign(pt.poles, s))
        notify(progress, i + 1, N)
    s, m = zd.jet(None)[0].size, zd.system.ninputs
    Z2 = np.array(fields["Z2"]).reshape(N, k, k)
    frozen = FrozenPoles(times, np.array([sorted_by_imag(np.linalg.eigvals(Z))
                                          for Z in Z2]).reshape(N, k), label)
    growth = transition_growth(times, Z2, substeps=substeps) if k else None
    return ZeroDynamicsAlong(
        times=times, eta=etas, xi=np.array(fields["xi"]).reshape(N, s),
        reference_inputs=np.array(fields["v"]), states=np.array(fields["x"]),
        inputs=np.array(fields["u"]), Z1=np.array(fields["Z1"]).reshape(N, k, s), Z2=Z2,
        Z3=np.array(fields["Z3"]).reshape(N, k, m), Z4=np.array(fields["Z4"]).reshape(N, k),
        decoupling_margin=np.array(fields["sv"]), frozen=frozen, growth=growth,
        sampled={T: np.array(v).reshape(N, k) for T, v in sampled.items()},
        closed_loop_poles=np.array(cl_poles) if periods else None,
        all_sampled={T: np.array(v) for T, v in all_sampled.items()},
        servo_poles=C_servo, label=label, exogenous=np.array(ws).reshape(N, zd.nexogenous),
        Zw=np.array(fields["Zw"]).reshape(N, k, zd.nexogenous))
