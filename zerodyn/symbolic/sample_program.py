"""A sample of the closed loop written once as a symbolic program, emitted as C.

A :class:`SampleProgram` is the one definition of a per-sample law (a controller, a
measurement): sympy expressions over the symbols of named input layouts
(:class:`~zerodyn.symbolic.layout.Layout`), in named steps evaluated in order:

``let``
    named intermediate values (straight-line code, reduced by common-subexpression
    elimination);
``call``
    a kernel (``rigid``, ``hybrid_full``, ``plant_line`` of the arm's library, or the
    constraint's ``frame``) on argument expressions, through the program's kernel
    table ``kt``; its outputs, named by the kernel's layout, are symbols of the
    program;
``solve``
    x = A⁻¹ b for an n×n A by LU with partial pivoting, with the 2-norm condition
    number of A (or of A with its rows scaled to unit norm) by one-sided Jacobi: the
    library's numeric helper, the one routine that is not an expression;
``output``
    the entries of the output layout.

:meth:`SampleProgram.c_source` emits it as one C function
``void NAME(const void *const *kt, const double *in0, …, double *out)`` whose
kernels are called through the table ``kt`` of function pointers, so the same
definition runs in the compiled sample loop (the arm's kernels, a line's frame) and,
through ctypes, as the Python step (the same kernels, or a Python callback for the
frame of a curved constraint).
"""

from __future__ import annotations

from zerodyn.symbolic.layout import Layout

__all__ = ["SampleProgram", "HELPERS", "isfinite", "not_le", "dot", "block_entries"]


def isfinite(x):
    """A sympy condition printed as C's ``isfinite(x)`` (true for a finite number).

    Parameters
    ----------
    x : sympy.Expr
        The value tested.

    Returns
    -------
    sympy.Expr
        A boolean-valued function application.
    """
    import sympy as sp

    global _IsFinite
    if _IsFinite is None:
        class IsFinite(sp.Function, sp.logic.boolalg.Boolean):
            is_real = None

            def _ccode(self, printer):
                return f"isfinite({printer._print(self.args[0])})"

        _IsFinite = IsFinite
    return _IsFinite(x)


_IsFinite = None
_NotLe = None


def dot(a, b):
    """Σ aᵢ bᵢ summed left to right, unevaluated (for :meth:`SampleProgram.let` with
    ``exact=True``: the rounding of a loop ``s = 0; s += a[i] * b[i]``).

    Parameters
    ----------
    a, b : sequence of sympy.Expr
        Of equal length, at least 1.

    Returns
    -------
    sympy.Expr
    """
    import sympy as sp

    a, b = list(a), list(b)
    with sp.evaluate(False):
        out = a[0] * b[0]
        for x, y in zip(a[1:], b[1:]):
            out = out + x * y
    return out


def block_entries(symbols: dict, prefix: str) -> list:
    """The symbols of a nested block of an input, in vector order (the argument of a
    kernel that takes the block whole, e.g. a desired motion's ``poly<k>``).

    Parameters
    ----------
    symbols : dict of str -> sympy.Matrix
        An input of a program (:attr:`SampleProgram.inputs`), by dotted leaf name.
    prefix : str
        The nested block's name (``"position"``, ``"extra0.trajectory"``).

    Returns
    -------
    list of sympy.Symbol
    """
    return [s for key, value in symbols.items() if key.startswith(prefix + ".")
            for s in value]


def not_le(a, b):
    """The condition ``!(a <= b)``, printed as such in C (true also when either is
    NaN; sympy would rewrite ``Not(a <= b)`` as ``b < a``, false for NaN).

    Parameters
    ----------
    a, b : sympy.Expr
        The values compared.

    Returns
    -------
    sympy.Expr
        A boolean-valued function application.
    """
    import sympy as sp

    global _NotLe
    if _NotLe is None:
        class NotLe(sp.Function, sp.logic.boolalg.Boolean):
            is_real = None

            def _ccode(self, printer):
                a, b = (printer._print(v) for v in self.args)
                return f"!({a} <= {b})"

        _NotLe = NotLe
    return _NotLe(a, b)


class SampleProgram:
    """One per-sample function of the loop, as a symbolic program.

    Parameters
    ----------
    name : str
        The C function's name.
    inputs : sequence of (str, Layout)
        Its input vectors in order; :attr:`inputs` gives their symbols by block.
    output : Layout
        What it writes.
    kernels : dict of str -> (tuple, tuple)
        The kernels it may call: name -> (args, outputs) as in
        :func:`zerodyn.symbolic.kernels.layout`.
    calls : sequence of str
        The kernels it calls, in the order of its kernel table ``kt`` (declared by its
        definition, so that a caller builds the table without building the program).
    """

    def __init__(self, name: str, inputs, output: Layout, kernels: dict, calls=()):
        import sympy as sp

        self._sp = sp
        self.name = name
        self.output_layout = output
        self.kernels = kernels
        self.input_layouts = tuple(inputs)
        self.inputs = {}
        self._c_names = {}
        for arg, layout in self.input_layouts:
            syms = layout.symbols(f"{name}_{arg}")
            self.inputs[arg] = syms
            for key, (start, shape) in layout.leaves.items():
                for i, s in enumerate(syms[key]):
                    self._c_names[s] = sp.Symbol(f"{arg}[{start + i}]")
        self.steps = []
        self.calls = list(calls)        # kernels in the order of the table kt
        self._count = 0
        self._outputs = None

    # ------------------------------------------------------------ building
    def let(self, name: str, value, *, exact: bool = False):
        """Name the entries of ``value``; returns the matrix of their symbols.

        Parameters
        ----------
        name : str
            Prefix of the C variables.
        value : sympy.Matrix or expression
            What to evaluate here.
        exact : bool, keyword-only
            Evaluate each entry in the order its expression was written (build it
            inside ``with sympy.evaluate(False)``; :func:`dot` sums left to right): no
            common-subexpression elimination, no reordering of sums and products, so
            the rounding is that of the written formula.

        Returns
        -------
        sympy.Matrix
            Symbols standing for the entries (same shape; a scalar gives a 1×1).
        """
        sp = self._sp
        if isinstance(value, sp.MatrixBase):
            entries, rows, cols = list(value), value.rows, value.cols
        elif isinstance(value, sp.Basic):
            entries, rows, cols = [value], 1, 1
        else:
            entries = list(value)
            entries = [e for row in entries for e in row] if entries and isinstance(
                entries[0], (list, tuple)) else entries
            rows, cols = len(entries), 1
        tag = self._tag(name)
        syms = sp.Matrix(rows, cols, [sp.Symbol(f"{tag}_{k}", real=True)
                                      for k in range(rows * cols)])
        self.steps.append(("exact" if exact else "let", tuple(zip(syms, entries))))
        return syms

    def call(self, kernel: str, *args) -> dict:
        """Call kernel ``kernel`` of the arm's library.

        Parameters
        ----------
        kernel : str
            One of :attr:`kernels`.
        *args : sympy.Matrix or sequence
            One expression vector per kernel argument, of its length.

        Returns
        -------
        dict of str -> sympy.Matrix
            The kernel's outputs by name, in their shapes (2-D blocks as matrices,
            others as columns; higher-dimensional blocks flat).
        """
        sp = self._sp
        arg_layout, outputs = self.kernels[kernel]
        if len(args) != len(arg_layout):
            raise ValueError(f"{kernel} takes {len(arg_layout)} arguments, got {len(args)}")
        vectors = []
        for (aname, length), a in zip(arg_layout, args):
            a = list(sp.Matrix(a))
            if len(a) != length:
                raise ValueError(f"{kernel}: argument {aname} needs {length} entries, got "
                                 f"{len(a)}")
            vectors.append(tuple(a))
        tag = self._tag(kernel)
        out, start = {}, 0
        flat = []
        for oname, shape in outputs:
            size = 1
            for d in shape:
                size *= d
            syms = [sp.Symbol(f"{tag}[{start + i}]", real=True) for i in range(size)]
            flat += syms
            out[oname] = (sp.Matrix(shape[0], shape[1], syms) if len(shape) == 2
                          else sp.Matrix(size, 1, syms))
            start += size
        if kernel not in self.calls:
            raise ValueError(f"{self.name} calls {kernel!r}, which its kernel table "
                             f"({', '.join(self.calls)}) does not hold")
        self.steps.append(("call", (kernel, tag, tuple(vectors), start)))
        return out

    def solve(self, name: str, A, b, *, scale_rows: bool = False, exact: bool = False):
        """x = A⁻¹ b (n×n, LU with partial pivoting) and the condition number of A.

        Parameters
        ----------
        name : str
            Prefix of the C variables.
        A : sympy.Matrix, shape (n, n)
            The matrix.
        b : sympy.Matrix, shape (n, 1)
            The right-hand side.
        scale_rows : bool, keyword-only
            The condition number of A with each row scaled to unit 2-norm (rows of
            different units compared by direction) instead of A's own.
        exact : bool, keyword-only
            Evaluate the entries of A and b as written (see :meth:`let`).

        Returns
        -------
        x : sympy.Matrix, shape (n, 1)
        condition : sympy.Symbol
            The 2-norm condition number (inf for an exactly singular or zero-row A, NaN
            for a non-finite one).
        """
        sp = self._sp
        A, b = sp.Matrix(A), sp.Matrix(b)
        n = A.rows
        if A.shape != (n, n) or b.shape != (n, 1):
            raise ValueError(f"solve needs an n x n matrix and an n-vector, got {A.shape}, "
                             f"{b.shape}")
        A, b = self.let(f"{name}A", A, exact=exact), self.let(f"{name}b", b, exact=exact)
        tag = self._tag(name)
        x = sp.Matrix(n, 1, [sp.Symbol(f"{tag}_x[{i}]", real=True) for i in range(n)])
        cond = sp.Symbol(f"{tag}_cond", real=True)
        self.steps.append(("solve", (tag, n, tuple(A), tuple(b), bool(scale_rows))))
        return x, cond

    def output(self, values: dict) -> None:
        """The entries of the output layout (every block, by name).

        Parameters
        ----------
        values : dict
            Block name -> expression (scalar block) or sequence/matrix of
            expressions, as :meth:`Layout.pack` takes arrays.
        """
        sp = self._sp
        flat = [None] * self.output_layout.size
        leaves = self.output_layout.leaves
        missing = [k for k in leaves if k not in values]
        unknown = [k for k in values if k not in leaves]
        if missing or unknown:
            raise ValueError(f"{self.name}: output blocks missing {missing}, unknown "
                             f"{unknown}")
        for key, (start, shape) in leaves.items():
            v = values[key]
            if not shape or (isinstance(v, sp.Basic) and not isinstance(v, sp.MatrixBase)):
                entries = [sp.sympify(v)]
            else:
                entries = list(sp.Matrix(v)) if len(v) else []
            size = self.output_layout.slice(key).stop - start
            if len(entries) != size:
                raise ValueError(f"{self.name}: output {key!r} needs {size} entries, got "
                                 f"{len(entries)}")
            flat[start:start + size] = entries
        self._outputs = tuple(flat)

    def _tag(self, name: str) -> str:
        self._count += 1
        return f"{name}{self._count}"

    # -------------------------------------------------------------- emit
    def c_source(self) -> str:
        """The program as a C function (after :data:`HELPERS`).

        A program that calls kernels takes their table first: ``static void
        NAME(const void *const *kt, const double *restrict <input>, …, double
        *restrict out)`` with ``kt[i]`` the kernel :attr:`calls` ``[i]``; one that calls
        none is an exported kernel itself, ``void NAME(<inputs>, double *out)``.

        Returns
        -------
        str
        """
        sp = self._sp
        from sympy.printing.c import C99CodePrinter

        if self._outputs is None:
            raise ValueError(f"{self.name}: no output defined")
        printer = C99CodePrinter()
        exact_printer = C99CodePrinter({"order": "none"})
        subs = dict(self._c_names)

        def c(expr):
            return printer.doprint(sp.sympify(expr).xreplace(subs))

        decl = ", ".join(f"const double *restrict {arg}" for arg, _ in self.input_layouts)
        table = ", ".join(f"kt[{i}] {k}" for i, k in enumerate(self.calls)) or "none"
        head = "static void" if self.calls else "void"
        lines = [f"/* {self.name}: generated from its SampleProgram "
                 f"(zerodyn.symbolic.sample_program); kernel table: {table} */",
                 f"{head} {self.name}(const void *const *kt, {decl}, double *restrict out) {{"
                 if self.calls else f"{head} {self.name}({decl}, double *restrict out) {{"]
        for k, (kind, body) in enumerate(self.steps):
            if kind == "let":
                exprs = [sp.sympify(e).xreplace(subs) for _, e in body]
                reps, reduced = sp.cse(exprs, symbols=sp.numbered_symbols(f"c{k}_"))
                for sym, expr in reps:
                    lines.append(f"  const double {sym} = {printer.doprint(expr)};")
                for (sym, _), expr in zip(body, reduced):
                    lines.append(f"  const double {sym} = {printer.doprint(expr)};")
            elif kind == "exact":
                for sym, e in body:
                    with sp.evaluate(False):
                        e = sp.sympify(e).xreplace(subs)
                    lines.append(f"  const double {sym} = {exact_printer.doprint(e)};")
            elif kind == "call":
                kernel, tag, vectors, size = body
                names = []
                for j, vec in enumerate(vectors):
                    direct = _pointer(vec, subs)
                    if direct is not None:
                        names.append(direct)
                        continue
                    names.append(f"{tag}_a{j}")
                    lines.append(f"  double {tag}_a{j}[{max(len(vec), 1)}] = "
                                 f"{{{', '.join(c(e) for e in vec) or '0'}}};")
                lines.append(f"  double {tag}[{size}];")
                proto = ", ".join(["const double *"] * len(vectors) + ["double *"])
                lines.append(f"  ((void (*)({proto}))kt[{self.calls.index(kernel)}])"
                             f"({', '.join(names)}, {tag});")
            elif kind == "solve":
                tag, n, A, b, scale = body
                lines.append(f"  double {tag}_A[{n * n}] = {{{', '.join(c(e) for e in A)}}};")
                lines.append(f"  double {tag}_b[{n}] = {{{', '.join(c(e) for e in b)}}};")
                lines.append(f"  double {tag}_x[{n}], {tag}_cond;")
                lines.append(f"  zd_solve({n}, {tag}_A, {tag}_b, {tag}_x, &{tag}_cond, "
                             f"{int(scale)});")
        exprs = [sp.sympify(e).xreplace(subs) for e in self._outputs]
        reps, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("o_"))
        for sym, expr in reps:
            lines.append(f"  const double {sym} = {printer.doprint(expr)};")
        for i, expr in enumerate(reduced):
            lines.append(f"  out[{i}] = {printer.doprint(expr)};")
        lines.append("}")
        return "\n".join(lines)


def _pointer(vec, subs):
    """``arg + offset`` when ``vec`` is a run of consecutive entries of one input."""
    if not vec:
        return None
    names = [str(subs.get(e, "")) for e in vec]
    first = names[0]
    if "[" not in first:
        return None
    arg, idx = first[:-1].split("[")
    start = int(idx)
    if all(nm == f"{arg}[{start + i}]" for i, nm in enumerate(names)):
        return f"{arg} + {start}"
    return None


#: The numeric helper of :meth:`SampleProgram.solve` (C, generic in n).
HELPERS = r"""
/* 2-norm condition number of an n x n matrix (one-sided Jacobi SVD; A destroyed) */
static double zd_cond(int n, double *A) {
  for (int i = 0; i < n * n; i++) if (!isfinite(A[i])) return NAN;
  for (int sweep = 0; sweep < 60; sweep++) {
    int rotated = 0;
    for (int p = 0; p < n - 1; p++)
      for (int q = p + 1; q < n; q++) {
        double al = 0, be = 0, ga = 0;
        for (int i = 0; i < n; i++) {
          al += A[i * n + p] * A[i * n + p]; be += A[i * n + q] * A[i * n + q];
          ga += A[i * n + p] * A[i * n + q];
        }
        if (ga == 0.0 || fabs(ga) <= 1e-17 * sqrt(al * be)) continue;
        rotated = 1;
        double zeta = (be - al) / (2 * ga);
        double tt = (zeta >= 0 ? 1.0 : -1.0) / (fabs(zeta) + sqrt(1 + zeta * zeta));
        double c = 1 / sqrt(1 + tt * tt), s = c * tt;
        for (int i = 0; i < n; i++) {
          double ap = A[i * n + p], aq = A[i * n + q];
          A[i * n + p] = c * ap - s * aq; A[i * n + q] = s * ap + c * aq;
        }
      }
    if (!rotated) break;
  }
  double smax = 0, smin = INFINITY;
  for (int j = 0; j < n; j++) {
    double s = 0;
    for (int i = 0; i < n; i++) s += A[i * n + j] * A[i * n + j];
    s = sqrt(s);
    if (s > smax) smax = s;
    if (s < smin) smin = s;
  }
  return smin == 0.0 ? INFINITY : smax / smin;
}

/* x = A^-1 b by LU with partial pivoting and the condition number of A (of A with
   unit rows if scale_rows); A and b are destroyed */
static void zd_solve(int n, double *A, double *b, double *x, double *cond,
                     int scale_rows) {
  double C[n * n];
  for (int i = 0; i < n; i++) {
    double s = 1.0;
    if (scale_rows) {
      s = 0.0;
      for (int j = 0; j < n; j++) s += A[i * n + j] * A[i * n + j];
      s = sqrt(s);
    }
    for (int j = 0; j < n; j++) C[i * n + j] = scale_rows ? A[i * n + j] / s : A[i * n + j];
  }
  *cond = zd_cond(n, C);
  for (int k = 0; k < n; k++) {
    int piv = k;
    for (int i = k + 1; i < n; i++) if (fabs(A[i * n + k]) > fabs(A[piv * n + k])) piv = i;
    if (piv != k) {
      for (int j = 0; j < n; j++) {
        double tmp = A[k * n + j]; A[k * n + j] = A[piv * n + j]; A[piv * n + j] = tmp;
      }
      double tmp = b[k]; b[k] = b[piv]; b[piv] = tmp;
    }
    for (int i = k + 1; i < n; i++) {
      double m = A[i * n + k] / A[k * n + k];
      for (int j = k; j < n; j++) A[i * n + j] -= m * A[k * n + j];
      b[i] -= m * b[k];
    }
  }
  for (int i = n - 1; i >= 0; i--) {
    double s = b[i];
    for (int j = i + 1; j < n; j++) s -= A[i * n + j] * x[j];
    x[i] = s / A[i * n + i];
  }
}
"""
