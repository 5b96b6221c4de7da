"""The compiled kernels of the arm model: which expressions, in which layout.

:func:`kernel_specs` with ``symbolic=False`` returns only the layout (cheap, no
sympy); with ``symbolic=True`` it derives the model of :mod:`zerodyn.symbolic.model`
and fills in the expressions. All kernels take ``q`` (x, shape (6,)) and ``p`` (the
parameter vector of :data:`~zerodyn.symbolic.model.PARAMETER_NAMES`); some take
``qd`` (ẋ).

Kernels
-------
dynamics(q, qd, p)
    M (6, 6), h (6,), J (2, 6), r2 (2,), Jdot_qd (2,) = J̇ẋ — the terms of eq (7).
energy(q, qd, p)
    kinetic (1,) from eq (5) directly, potential (1,) from eq (6).
hybrid(q, p)
    The controller's model under approximation 5 (δ = φ = 0): M0 (6, 6) with its
    derivatives dM0 (2, 6, 6) = ∂M0/∂θk and ddM0 (2, 2, 6, 6) = ∂²M0/∂θk∂θl, and
    J0 (2, 6), dJ0 (2, 2, 6), ddJ0 (2, 2, 2, 6) likewise (eq 11).
rigid(q, qd, p)
    The rigid-arm model (θ only, δ = φ = 0) used by the comparison controller:
    Mr (2, 2), hr (2,), Jr (2, 2), Jr_dot_qd (2,), r2r (2,).
"""

from __future__ import annotations

from zerodyn.symbolic.codegen import KernelSpec
from zerodyn.symbolic.native import NATIVE_LAYOUT, NATIVE_SOURCE

__all__ = ["kernel_specs", "LAYOUT"]

_Q, _QD, _P = ("q", 6), ("qd", 6), ("p", 16)

#: name -> (args, outputs)
LAYOUT = {
    "dynamics": ((_Q, _QD, _P), (("M", (6, 6)), ("h", (6,)), ("J", (2, 6)), ("r2", (2,)),
                                 ("Jdot_qd", (2,)))),
    "energy": ((_Q, _QD, _P), (("kinetic", (1,)), ("potential", (1,)))),
    "hybrid": ((_Q, _P), (("M0", (6, 6)), ("dM0", (2, 6, 6)), ("ddM0", (2, 2, 6, 6)),
                          ("J0", (2, 6)), ("dJ0", (2, 2, 6)), ("ddJ0", (2, 2, 2, 6)))),
    "rigid": ((_Q, _QD, _P), (("Mr", (2, 2)), ("hr", (2,)), ("Jr", (2, 2)),
                              ("Jr_dot_qd", (2,)), ("r2r", (2,)))),
}


def _flat(*blocks):
    """Row-major flattening of matrices and nested lists of matrices."""
    out = []

    def walk(v):
        if hasattr(v, "tolist"):
            v = v.tolist()
        if isinstance(v, (list, tuple)):
            for w in v:
                walk(w)
        else:
            out.append(v)

    walk(list(blocks))
    return tuple(out)


def kernel_specs(symbolic: bool = True) -> list[KernelSpec]:
    """The kernel specifications (layout only unless ``symbolic``), the native
    kernels of :mod:`zerodyn.symbolic.native` last."""
    native = [KernelSpec(name, args, outs, source="", native=True)
              for name, (args, outs) in NATIVE_LAYOUT.items()]
    if native:
        native[0] = KernelSpec(native[0].name, native[0].args, native[0].outputs,
                               source=NATIVE_SOURCE, native=True)
    if not symbolic:
        return [KernelSpec(name, args, outs) for name, (args, outs) in LAYOUT.items()] + native
    import sympy as sp

    from zerodyn.symbolic.model import derive

    m = derive()
    q, qd, p = list(m.q), list(m.qd), list(m.params)
    th = q[:2]
    zero_defl = {v: 0 for v in q[2:]}

    M = m.M
    Jdot_qd = (m.J * m.qd).jacobian(m.q) * m.qd
    dynamics = _flat(M, m.h, m.J, m.r2, Jdot_qd)
    energy = (m.kinetic, m.potential)

    M0 = M.xreplace(zero_defl)
    J0 = m.J.xreplace(zero_defl)
    dM0 = [M0.diff(t) for t in th]
    ddM0 = [[d.diff(t) for t in th] for d in dM0]
    dJ0 = [J0.diff(t) for t in th]
    ddJ0 = [[d.diff(t) for t in th] for d in dJ0]
    hybrid = _flat(M0, dM0, ddM0, J0, dJ0, ddJ0)

    # rigid model: eq (5) with every elastic coordinate and rate held at zero
    rigid_subs = dict(zero_defl)
    rigid_subs.update({v: 0 for v in qd[2:]})
    qth, qdth = sp.Matrix(th), sp.Matrix(qd[:2])
    T_r = m.kinetic.xreplace(rigid_subs)
    Mr = sp.hessian(T_r, qdth).applyfunc(sp.expand)
    hr = ((Mr * qdth).jacobian(qth) * qdth
          - sp.Matrix([T_r.diff(t) for t in th])).applyfunc(sp.expand)
    r2r = m.r2.xreplace(zero_defl)
    Jr = r2r.jacobian(qth)
    Jr_dot_qd = (Jr * qdth).jacobian(qth) * qdth
    rigid = _flat(Mr, hr, Jr, Jr_dot_qd, r2r)

    exprs = dict(dynamics=dynamics, energy=energy, hybrid=hybrid, rigid=rigid)
    symbols = dict(dynamics=(q, qd, p), energy=(q, qd, p), hybrid=(q, p), rigid=(q, qd, p))
    return [KernelSpec(name, args, outs, tuple(tuple(s) for s in symbols[name]),
                       exprs[name]) for name, (args, outs) in LAYOUT.items()] + native
