"""Straight-line numerical programs built from small sympy blocks, with forward-mode
derivatives and numeric array steps.

A :class:`Program` is the ``steps`` of a :class:`~zerodyn.symbolic.codegen.KernelSpec`:
an ordered list of blocks, each naming a few values as expressions of the kernel's
inputs and of earlier blocks. Keeping the blocks small is what makes a derivation
scale: common-subexpression elimination works block by block, and no expression is
ever expanded.

* :meth:`Program.let` names the entries of a matrix expression.
* :meth:`Program.derivative` is forward-mode algorithmic differentiation over the
  blocks: the directional derivative of named values along a direction of the
  inputs, each derivative again a named value defined by the chain rule from the
  derivatives of the symbols its definition uses (zero derivatives are pruned, so the
  sparsity of a kinematic chain is kept). Applied twice it gives second directional
  derivatives (the inputs' rates held constant: ``D²f = (∂(∇f·v)/∂x) v``).
* :meth:`Program.op` appends an :class:`~zerodyn.symbolic.codegen.ArrayOp` (Cholesky
  solve, SPD inverse, matrix product, a call of an earlier kernel): linear algebra on
  an N × N matrix becomes one C routine instead of O(N³) straight-line terms.
* :meth:`Program.substitute` replaces symbols in every block (say, the deflections by
  zero after the derivatives along them are taken).
"""

from __future__ import annotations

import sympy as sp

from zerodyn.symbolic.codegen import ArrayOp

__all__ = ["Program"]


def _plain(value) -> bool:
    return isinstance(value, (sp.Symbol, sp.Number)) or not getattr(value, "free_symbols", 1)


class Program:
    """Blocks of named intermediate values (the ``steps`` of a kernel).

    Attributes
    ----------
    blocks : list
        Each a tuple of (symbol, expression) pairs whose expressions use inputs and
        symbols of earlier blocks only, or an :class:`~zerodyn.symbolic.codegen.ArrayOp`.
    """

    def __init__(self):
        self.blocks = []
        self._names = set()
        self._defs = {}
        self._memo = {}
        self._canon = {}

    def _claim(self, name: str) -> None:
        if name in self._names:
            raise ValueError(f"{name!r} is already defined")
        self._names.add(name)

    def let(self, name: str, value) -> sp.Matrix:
        """Name the entries of ``value`` ``name_i_j``; returns the matrix of their symbols.

        An entry that is already a symbol or a number is passed through unnamed.

        Parameters
        ----------
        name : str
            Prefix of the new symbols; each name is defined once.
        value : sympy.Matrix or matrix-like
            Expressions of the inputs and of earlier blocks (not of this block).

        Returns
        -------
        sympy.Matrix
            In the shape of ``value``: the new symbols, or the plain entries.

        Raises
        ------
        ValueError
            If ``name`` is already defined.
        """
        self._claim(name)
        value = sp.Matrix(value)
        out = sp.zeros(value.rows, value.cols)
        block = []
        for i in range(value.rows):
            for j in range(value.cols):
                e = value[i, j]
                if _plain(e):
                    out[i, j] = e
                    continue
                s = sp.Symbol(f"{name}_{i}_{j}", real=True)
                self._defs[s] = e
                block.append((s, e))
                out[i, j] = s
        if block:
            self.blocks.append(tuple(block))
        return out

    def derivative(self, value, direction: dict, tag: str) -> sp.Matrix:
        """Directional derivative of the entries of ``value`` along ``direction``.

        Parameters
        ----------
        value : sympy.Matrix
            Entries built from inputs and symbols of this program.
        direction : dict of sympy.Symbol -> sympy.Expr
            The rate of each input that varies (others are constant).
        tag : str
            Suffix of the derivative symbols (``x`` gets ``x_tag``); one tag per
            direction, so derivatives along it are shared between calls.

        Returns
        -------
        sympy.Matrix
            The derivatives, in the shape of ``value`` (named where not plain).
        """
        pending = []
        level = {}

        def d_sym(u):
            if u in direction:
                return sp.sympify(direction[u])
            key = (u, tag)
            if key in self._memo:
                return self._memo[key]
            e = self._defs.get(u)
            result = sp.Integer(0) if e is None else d_expr(e)
            if not _plain(result) and result in self._canon:
                result = self._canon[result]      # the same derivative along another
            elif not _plain(result):              # direction (say −sin γ for every θ)
                s = sp.Symbol(f"{u.name}_{tag}", real=True)
                self._canon[result] = s
                self._claim(s.name)
                self._defs[s] = result
                level[s] = 1 + max((level.get(v, 0) for v in result.free_symbols), default=0)
                pending.append((s, result))
                result = s
            self._memo[key] = result
            return result

        def d_expr(e):
            terms = []
            for u in e.free_symbols:
                du = d_sym(u)
                if du != 0:
                    terms.append(e.diff(u) * du)
            return sp.Add(*terms)

        raw = sp.Matrix(value).applyfunc(lambda e: d_expr(sp.sympify(e)))
        # a block may not use its own symbols: the new ones go in blocks by depth
        by_level = {}
        for s, e in pending:
            by_level.setdefault(level[s], []).append((s, e))
        self.blocks += [tuple(by_level[k]) for k in sorted(by_level)]
        if all(_plain(e) for e in raw):
            return raw
        self._count = getattr(self, "_count", 0) + 1
        return self.let(f"D{self._count}_{tag}", raw)

    def op(self, kind: str, name: str, *operands, kernel: str = "",
           shape: tuple | None = None) -> sp.Matrix:
        """Append an array step; returns the symbols of its result.

        Parameters
        ----------
        kind : str
            ``"spd_solve"``, ``"spd_inverse"``, ``"matmul"``, ``"gram"``,
            ``"symgram"`` or ``"call"`` (see
            :class:`~zerodyn.symbolic.codegen.ArrayOp`).
        name : str
            Prefix of the result symbols.
        *operands : sympy.Matrix
            The operands (for ``"call"``: the argument arrays, as column matrices).
        kernel : str
            The called kernel (``"call"``).
        shape : (int, int), optional
            Shape of the returned symbols (``"call"``: required, the callee's size
            as one column unless reshaped).

        Returns
        -------
        sympy.Matrix
            The result symbols ``name_i_j``.
        """
        self._claim(name)
        operands = [sp.Matrix(m) for m in operands]
        if kind == "matmul":
            shape = (operands[0].rows, operands[1].cols)
        elif kind == "spd_solve":
            shape = (operands[1].rows, operands[1].cols)
        elif kind == "spd_inverse":
            shape = (operands[0].rows, operands[0].cols)
        elif kind in ("gram", "symgram"):
            shape = (operands[0].cols, operands[0].cols)
        out = sp.Matrix(shape[0], shape[1],
                        lambda i, j: sp.Symbol(f"{name}_{i}_{j}", real=True))
        ins = tuple((tuple(m), (m.rows, m.cols)) for m in operands)
        self.blocks.append(ArrayOp(kind, tuple(out), ins, kernel))
        return out

    def substitute(self, mapping: dict) -> None:
        """Replace symbols by values in every block defined so far (in place).

        Parameters
        ----------
        mapping : dict of sympy.Symbol -> sympy.Expr
            Each symbol and the expression that replaces it.
        """
        blocks = []
        for block in self.blocks:
            if isinstance(block, ArrayOp):
                ins = tuple((tuple(sp.sympify(e).xreplace(mapping) for e in entries), s)
                            for entries, s in block.ins)
                blocks.append(ArrayOp(block.kind, block.out, ins, block.kernel))
            else:
                blocks.append(tuple((s, e.xreplace(mapping)) for s, e in block))
        self.blocks = blocks
        self._defs = {s: e.xreplace(mapping) for s, e in self._defs.items()}
        self._memo = {}
        self._canon = {}
