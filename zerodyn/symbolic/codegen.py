"""Compile symbolic expressions to C, with an on-disk cache that is checked before use.

A *kernel* is a named C function ``void name(const double *a0, const double *a1, …,
double *out)`` that writes a flat list of expressions into ``out``. A kernel may first
evaluate *steps*: blocks of named intermediate values, each block an expression of the
inputs and of the earlier blocks (this is how numerical linear algebra, such as a
Cholesky factorisation or a triangular solve, is generated as straight-line code on
top of the model's expressions) or an :class:`ArrayOp`, a numeric step on dense arrays
(Cholesky solve, SPD inverse, matrix product, a call of an earlier kernel) done by a
small fixed C routine instead of straight-line code, so that linear algebra on an
N × N matrix costs O(N²) lines of C instead of O(N³). Every block, and the outputs, is
reduced by common-subexpression elimination (:func:`sympy.cse`) and compiled with the
system C compiler into one shared library, loaded with :mod:`ctypes`.

The cache lives in ``$ZERODYN_CACHE_DIR`` (default: the platform's user cache folder, ``~/.cache/zerodyn`` on Linux), in a folder
named by a key that hashes the model's source text, the text of this module (which
writes the C and the manifest), the versions of Python, sympy and numpy, and the
compiler. A new entry is moved into place only after every kernel reproduces, at
stored random inputs, a reference evaluated in 30-digit arithmetic (mpmath) through
the same steps; a cache entry is used only if its manifest parses and is sealed (a
hash of its content), its key matches and the library's SHA-256 matches the manifest;
anything else is rebuilt. Building takes a file lock, so two processes that need the
same entry at once share one build: the second waits and loads what the first built.

Self-check tolerance
--------------------
The tolerance of each output follows from the conditioning of its computation, by
Monte Carlo arithmetic (Parker, Pierce & Eggert 2000): the reference is evaluated
again :data:`SELFTEST_RUNS` times with every named intermediate value (each
common subexpression, block entry and array-op result, which is what the C rounds)
multiplied by ``1 + 4u·r``, ``r`` uniform in [−1, 1] and ``u = 2⁻⁵³``. An output
whose value amplifies rounding (a solve with an ill-conditioned matrix, a
cancellation) spreads accordingly; the tolerance is :data:`SELFTEST_SAFETY` times the
largest spread seen plus the rounding of the output itself (``2u·|value|``). A failed
check names the kernel, the output and its index, the input, the compiled and
reference values and the ratio of the disagreement to its tolerance.

References
----------
Paper eq (7): the kernels of :mod:`zerodyn.model` evaluate its terms.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import json
import os
import platform
import shutil
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import platformdirs
from filelock import FileLock, Timeout

from zerodyn.errors import ComputationError
from zerodyn.files import flush_to_disk, write_text_atomic
from zerodyn.progress import notify, stage

__all__ = ["KernelSpec", "ArrayOp", "ARRAY_OPS", "CompiledLibrary", "cache_dir", "build_or_load",
           "CodegenError", "SELFTEST_RUNS", "SELFTEST_SAFETY"]


class CodegenError(ComputationError):
    """The C compiler is missing or failed."""


@dataclass(frozen=True)
class KernelSpec:
    """One kernel to compile.

    Attributes
    ----------
    name : str
        C function name.
    args : tuple of (str, int)
        Named input arrays and their lengths, in order.
    outputs : tuple of (str, tuple of int)
        Named output blocks and their shapes, filled row-major in order.
    symbols : tuple of tuple of sympy.Symbol
        For each input array, the symbols it holds (empty for a layout-only spec).
    exprs : tuple of sympy.Expr
        Flat expressions filling the outputs (empty for a layout-only spec).
    source : str
        Hand-written C body of a *native* kernel; such a kernel has no expressions and
        is not checked by the cache self-test.
    native : bool
        The kernel is hand-written C (``source``): it has no batched entry point.
    steps : tuple of (tuple of (sympy.Symbol, sympy.Expr) or ArrayOp)
        Blocks of intermediate values evaluated in order before ``exprs``; an
        expression may use the inputs and the symbols of earlier blocks (not of its
        own block), and ``exprs`` may use all of them. An :class:`ArrayOp` block names
        the result of a numeric step.
    """

    name: str
    args: tuple
    outputs: tuple
    symbols: tuple = ()
    exprs: tuple = ()
    source: str = ""
    native: bool = False
    steps: tuple = ()

    @property
    def size(self) -> int:
        return int(sum(np.prod(shape, dtype=int) for _, shape in self.outputs))

    @functools.cached_property
    def _offsets(self) -> tuple:
        out, start = [], 0
        for name, shape in self.outputs:
            size = int(np.prod(shape, dtype=int))
            out.append((name, slice(start, start + size), tuple(shape)))
            start += size
        return tuple(out)

    @functools.cached_property
    def statements(self) -> list:
        """The kernel lowered to one ordered list of statements (:func:`_lower`),
        computed once and shared by the C printer and the self-check's reference."""
        return _lower(self)

    def offsets(self) -> dict:
        """Where each named output lives in the flat output: name -> (slice, shape).

        Returns
        -------
        dict of str -> (slice, tuple of int)
            Per output, in the order of :attr:`outputs`, its slice of the flat output
            and its shape.
        """
        return {name: (sl, shape) for name, sl, shape in self._offsets}

    def unpack(self, flat) -> dict:
        """The named outputs of a flat kernel output (one fresh copy, viewed by name
        in the shapes of :attr:`outputs`).

        Parameters
        ----------
        flat : array_like, shape (size,)
            A flat output of the kernel.

        Returns
        -------
        dict of str -> ndarray
            Each output in its shape, views into one copy of ``flat``.
        """
        flat = np.array(flat)
        return {name: flat[sl].reshape(shape) for name, sl, shape in self._offsets}

    def docstring(self) -> str:
        """A one-line description of the kernel's signature.

        Returns
        -------
        str
            ``name(arg[k], …) -> out (shape), … (row-major, flat)``.
        """
        ins = ", ".join(f"{n}[{k}]" for n, k in self.args)
        outs = ", ".join(f"{n} {tuple(shape)}" for n, shape in self.outputs)
        return f"{self.name}({ins}) -> {outs} (row-major, flat)"


def cache_dir() -> Path:
    """The root of the compiled-model cache.

    Returns
    -------
    pathlib.Path
        ``$ZERODYN_CACHE_DIR`` when set, else the platform's user cache folder
        (:func:`platformdirs.user_cache_dir`: ``~/.cache/zerodyn`` on Linux, or under
        ``$XDG_CACHE_HOME``).
    """
    root = os.environ.get("ZERODYN_CACHE_DIR")
    return Path(root) if root else Path(platformdirs.user_cache_dir("zerodyn"))


def _compiler() -> str:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise CodegenError("no C compiler found (set CC or install gcc); zerodyn compiles "
                           "its model to C")
    return cc


def _remembered(kind: str, path: str | None, ask):
    """``ask()``'s answer about the file ``path``, remembered under its stat.

    Answers are kept in ``versions.json`` in the cache root under ``kind``, the file's
    resolved path, size and modification time, so a warm load costs a ``stat``
    instead of a subprocess or a metadata lookup; a changed or replaced file is asked
    again. Without a path (or when it cannot be read) ``ask()`` is called every time.
    """
    try:
        path = os.path.realpath(path)
        st = os.stat(path)
        ident = f"{kind}|{path}|{st.st_size}|{st.st_mtime_ns}"
    except (OSError, TypeError):
        answer = ask()
        return "unknown" if answer is None else answer
    store = cache_dir() / "versions.json"
    try:
        known = json.loads(store.read_text())
        known = known if isinstance(known, dict) else {}
    except (OSError, ValueError):
        known = {}
    if isinstance(known.get(ident), str):
        return known[ident]
    answer = ask()
    if answer is None:
        return "unknown"
    known[ident] = answer
    try:
        store.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(store, json.dumps(known, indent=1))
    except OSError:
        pass
    return answer


def _compiler_version(cc: str) -> str:
    """The first line of ``cc --version``, remembered per compiler binary
    (:func:`_remembered`)."""

    def ask():
        import subprocess

        try:
            return subprocess.run([cc, "--version"], capture_output=True, text=True,
                                  timeout=30).stdout.splitlines()[0]
        except (OSError, subprocess.SubprocessError, IndexError):
            return None

    return _remembered("cc", shutil.which(cc) or cc, ask)


def _sympy_version() -> str:
    """The installed sympy's version, remembered per installation (the stat of its
    ``__init__.py``, :func:`_remembered`), so that a warm load neither imports sympy
    nor pays for ``importlib.metadata``."""
    import importlib.util

    def ask():
        from importlib.metadata import PackageNotFoundError, version
        try:
            return version("sympy")
        except PackageNotFoundError:
            return None

    spec = importlib.util.find_spec("sympy")
    return _remembered("sympy", spec.origin if spec is not None else None, ask)


@dataclass(frozen=True)
class ArrayOp:
    """A numeric step of a kernel on dense row-major arrays, done by a fixed C routine.

    Attributes
    ----------
    kind : str
        One of :data:`ARRAY_OPS`: ``"spd_solve"`` X = A⁻¹B (Cholesky; A (n, n)
        symmetric positive definite, B (n, m)), ``"spd_inverse"`` A⁻¹ (Cholesky, the
        result exactly symmetric), ``"matmul"`` A B (A (r, k), B (k, c)), ``"call"``
        the flat output of the earlier kernel ``kernel`` at the given inputs. A
        non-positive Cholesky pivot gives NaN results.
    out : tuple of sympy.Symbol
        Symbols naming the result, row-major (later steps and outputs use them).
    ins : tuple of (tuple of sympy.Expr, (int, int))
        The operands: their entries (expressions of inputs and earlier symbols),
        row-major, and their shapes (for ``"call"``: the callee's argument arrays,
        shape (length, 1) each).
    kernel : str
        The called kernel (``"call"`` only).
    """

    kind: str
    out: tuple
    ins: tuple
    kernel: str = ""

    def __post_init__(self):
        if self.kind not in ARRAY_OPS:
            raise ValueError(f"array op {self.kind!r} is not one of {', '.join(ARRAY_OPS)}")
        if self.kind != "call" and len(self.out) != int(np.prod(self.shape)):
            raise ValueError(f"{self.kind}: {len(self.out)} result symbols for shape "
                             f"{self.shape}")

    @property
    def shape(self) -> tuple:
        """Shape of the result."""
        shapes = [s for _, s in self.ins]
        if self.kind == "spd_solve":
            return shapes[1]
        if self.kind == "spd_inverse":
            return shapes[0]
        if self.kind == "matmul":
            return (shapes[0][0], shapes[1][1])
        if self.kind in ("gram", "symgram"):
            return (shapes[0][1], shapes[0][1])
        return (len(self.out), 1)


#: The kinds of :class:`ArrayOp`.
ARRAY_OPS = ("spd_solve", "spd_inverse", "matmul", "gram", "symgram", "call")

_C_HELPERS = r"""
/* dense linear algebra of the array steps (row-major; a non-positive pivot gives NaN) */
__attribute__((noinline)) static void zd_cholesky(int n, const double *A, double *L) {
  for (int j = 0; j < n; ++j) {
    double d = A[j * n + j];
    for (int k = 0; k < j; ++k) d -= L[j * n + k] * L[j * n + k];
    d = d > 0.0 ? sqrt(d) : NAN;
    L[j * n + j] = d;
    for (int i = 0; i < j; ++i) L[i * n + j] = 0.0;
    for (int i = j + 1; i < n; ++i) {
      double s = A[i * n + j];
      for (int k = 0; k < j; ++k) s -= L[i * n + k] * L[j * n + k];
      L[i * n + j] = s / d;
    }
  }
}
__attribute__((noinline)) static void zd_spd_solve(int n, int m, const double *A, const double *B, double *X) {
  double L[n * n];
  zd_cholesky(n, A, L);
  for (int c = 0; c < m; ++c) {
    for (int i = 0; i < n; ++i) {
      double s = B[i * m + c];
      for (int k = 0; k < i; ++k) s -= L[i * n + k] * X[k * m + c];
      X[i * m + c] = s / L[i * n + i];
    }
    for (int i = n - 1; i >= 0; --i) {
      double s = X[i * m + c];
      for (int k = i + 1; k < n; ++k) s -= L[k * n + i] * X[k * m + c];
      X[i * m + c] = s / L[i * n + i];
    }
  }
}
__attribute__((noinline)) static void zd_spd_inverse(int n, const double *A, double *X) {
  double L[n * n], Li[n * n];
  zd_cholesky(n, A, L);
  for (int i = 0; i < n; ++i) {          /* Li = L^-1, lower triangular */
    for (int j = 0; j < n; ++j) Li[i * n + j] = 0.0;
    Li[i * n + i] = 1.0 / L[i * n + i];
    for (int j = 0; j < i; ++j) {
      double s = 0.0;
      for (int k = j; k < i; ++k) s -= L[i * n + k] * Li[k * n + j];
      Li[i * n + j] = s / L[i * n + i];
    }
  }
  for (int i = 0; i < n; ++i)            /* A^-1 = Li^T Li, symmetric by construction */
    for (int j = 0; j <= i; ++j) {
      double s = 0.0;
      for (int k = i; k < n; ++k) s += Li[k * n + i] * Li[k * n + j];
      X[i * n + j] = X[j * n + i] = s;
    }
}
__attribute__((noinline)) static void zd_matmul(int r, int k, int c, const double *A, const double *B, double *C) {
  for (int i = 0; i < r; ++i)
    for (int j = 0; j < c; ++j) {
      double s = 0.0;
      for (int l = 0; l < k; ++l) s += A[i * k + l] * B[l * c + j];
      C[i * c + j] = s;
    }
}
__attribute__((noinline)) static void zd_gram(int r, int c, const double *A, const double *B, const double *w,
                    double *C) {           /* A^T W B + B^T W A, or A^T W A if B is 0 */
  for (int i = 0; i < c; ++i)
    for (int j = 0; j <= i; ++j) {
      double s = 0.0;
      if (B)
        for (int l = 0; l < r; ++l)
          s += w[l] * (A[l * c + i] * B[l * c + j] + B[l * c + i] * A[l * c + j]);
      else
        for (int l = 0; l < r; ++l) s += w[l] * A[l * c + i] * A[l * c + j];
      C[i * c + j] = C[j * c + i] = s;
    }
}
"""


def _lower(spec: KernelSpec) -> list:
    """The kernel as one ordered list of statements, shared by the C printer and the
    reference evaluation: ``("let", symbol, expr)`` (a common subexpression or a named
    block entry), ``("op", index, ArrayOp)`` (operands already substituted) and
    ``("out", i, expr)``. Input symbols are renamed ``arg[i]``."""
    import sympy as sp

    subs = {}
    for (name, _), syms in zip(spec.args, spec.symbols):
        for i, s in enumerate(syms):
            subs[s] = sp.Symbol(f"{name}[{i}]")
    statements = []
    for k, block in enumerate(spec.steps):
        if isinstance(block, ArrayOp):
            ins = tuple((tuple(sp.sympify(e).xreplace(subs) for e in entries), shape)
                        for entries, shape in block.ins)
            statements.append(("op", k, ArrayOp(block.kind, block.out, ins, block.kernel)))
            continue
        exprs = [sp.sympify(e).xreplace(subs) for _, e in block]
        reps, reduced = sp.cse(exprs, symbols=sp.numbered_symbols(f"s{k}_"))
        statements += [("let", sym, expr) for sym, expr in reps]
        statements += [("let", sym, expr) for (sym, _), expr in zip(block, reduced)]
    exprs = [sp.sympify(e).xreplace(subs) for e in spec.exprs]
    reps, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("t_"))
    statements += [("let", sym, expr) for sym, expr in reps]
    statements += [("out", i, expr) for i, expr in enumerate(reduced)]
    return statements


def _printer():
    """A C99 printer that prints the result symbols of array steps as the array
    entries they are (``op3[7]``), so that no copy of a result is written."""
    from sympy.printing.c import C99CodePrinter

    class Printer(C99CodePrinter):
        def __init__(self):
            super().__init__()
            self.alias = {}
            self.gathered = {}

        def _print_Symbol(self, expr):
            where = self.alias.get(expr)
            return f"{where[0]}[{where[1]}]" if where else super()._print_Symbol(expr)

    return Printer()


def _run(entries, printer):
    """``"a + i0"`` if ``entries`` are the consecutive entries ``a[i0] …`` of a kernel
    input or of an earlier array step's result (then the array is passed as it is),
    else None."""
    if not entries or not all(getattr(e, "is_Symbol", False) for e in entries):
        return None
    first = printer.alias.get(entries[0])
    if first is not None:
        base, start = first
        if all(printer.alias.get(e) == (base, start + i) for i, e in enumerate(entries)):
            return f"{base} + {start}" if start else base
        return None
    base = entries[0].name.split("[")[0]
    if all(e.name == f"{base}[{i}]" for i, e in enumerate(entries)):
        return base
    return None


def _c_op(k: int, op: ArrayOp, printer, specs_by_name) -> list[str]:
    lines = []
    names = []
    for j, (entries, shape) in enumerate(op.ins):
        name = f"op{k}_in{j}"
        whole = _run(entries, printer) or printer.gathered.get(entries)
        if whole is not None:           # an array as it is, or gathered before
            names.append(whole)
            continue
        names.append(name)
        printer.gathered[entries] = name
        nonzero = [(i, e) for i, e in enumerate(entries) if e != 0]
        if 2 * len(nonzero) < len(entries):    # mostly zero (a stack of sparse Jacobians)
            lines.append(f"  double {name}[{max(1, len(entries))}] = {{0}};")
            lines += [f"  {name}[{i}] = {printer.doprint(e)};" for i, e in nonzero]
        else:
            lines.append(f"  double {name}[{max(1, len(entries))}] = {{"
                         + ", ".join(printer.doprint(e) for e in entries) + "};")
    res = f"op{k}"
    lines.append(f"  double {res}[{max(1, len(op.out))}];")
    shapes = [s for _, s in op.ins]
    if op.kind == "spd_solve":
        lines.append(f"  zd_spd_solve({shapes[0][0]}, {shapes[1][1]}, {names[0]}, "
                     f"{names[1]}, {res});")
    elif op.kind == "spd_inverse":
        lines.append(f"  zd_spd_inverse({shapes[0][0]}, {names[0]}, {res});")
    elif op.kind == "matmul":
        lines.append(f"  zd_matmul({shapes[0][0]}, {shapes[0][1]}, {shapes[1][1]}, "
                     f"{names[0]}, {names[1]}, {res});")
    elif op.kind == "gram":
        lines.append(f"  zd_gram({shapes[0][0]}, {shapes[0][1]}, {names[0]}, 0, "
                     f"{names[1]}, {res});")
    elif op.kind == "symgram":
        lines.append(f"  zd_gram({shapes[0][0]}, {shapes[0][1]}, {names[0]}, {names[1]}, "
                     f"{names[2]}, {res});")
    else:
        callee = specs_by_name[op.kernel]
        if len(op.out) != callee.size:
            raise CodegenError(f"call of {op.kernel}: {len(op.out)} result symbols for "
                               f"its {callee.size} outputs")
        lines.append(f"  {op.kernel}({', '.join(names)}, {res});")
    for i, s in enumerate(op.out):
        printer.alias[s] = (res, i)
    return lines


def _c_outputs(outs, printer) -> list[str]:
    """``out[i] = …`` lines; a run of outputs that copies consecutive entries of one
    array becomes one loop."""
    lines, i = [], 0
    while i < len(outs):
        where = printer.alias.get(outs[i][1]) if outs[i][1].is_Symbol else None
        j = i + 1
        if where is not None:
            while (j < len(outs) and outs[j][1].is_Symbol
                   and printer.alias.get(outs[j][1]) == (where[0], where[1] + j - i)):
                j += 1
        if j - i >= 4:
            lines.append(f"  for (int i = 0; i < {j - i}; ++i) out[{outs[i][0]} + i] = "
                         f"{where[0]}[{where[1]} + i];")
            i = j
            continue
        lines.append(f"  out[{outs[i][0]}] = {printer.doprint(outs[i][1])};")
        i += 1
    return lines


def _c_source(specs, *, progress=None) -> str:
    by_name = {s.name: s for s in specs}
    lines = ["#include <math.h>", "#include <stdint.h>", _C_HELPERS, ""]
    generated = [s for s in specs if not s.native]
    for done, spec in enumerate(generated):
        notify(progress, done, len(generated), f"generating C code: {spec.name}")
        printer = _printer()
        arg_decl = ", ".join(f"const double *restrict {n}" for n, _ in spec.args)
        lines.append(f"void {spec.name}({arg_decl}, double *restrict out) {{")
        if len(spec.exprs) != spec.size:
            raise CodegenError(f"{spec.name}: {len(spec.exprs)} expressions for "
                               f"{spec.size} outputs")
        outs = []
        for st in spec.statements:
            if st[0] == "let":
                lines.append(f"  const double {st[1]} = {printer.doprint(st[2])};")
            elif st[0] == "op":
                lines += _c_op(st[1], st[2], printer, by_name)
            else:
                outs.append((st[1], st[2]))
        lines += _c_outputs(outs, printer)
        lines.append("}")
        lines.append("")
        lines += _batch_source(spec)
    lines += [spec.source for spec in specs if spec.native]
    return "\n".join(lines)


def _batch_source(spec: KernelSpec) -> list[str]:
    """C of ``name_batch(layout, a0, …, out)``: the kernel at ``layout[0]`` points, the
    k-th input advancing by ``layout[k + 1]`` doubles a point (0: shared by all
    points) and the output by the kernel's size."""
    names = [n for n, _ in spec.args]
    decl = ", ".join(f"const double *restrict {n}" for n in names)
    call = ", ".join(f"{n} + i * layout[{k + 1}]" for k, n in enumerate(names))
    return [f"void {spec.name}_batch(const int64_t *restrict layout, {decl}, "
            "double *restrict out) {",
            "  for (int64_t i = 0; i < layout[0]; ++i)",
            f"    {spec.name}({call}, out + i * {spec.size});",
            "}", ""]


class CompiledLibrary:
    """A loaded shared library of kernels.

    ``lib.call(name, *arrays)`` evaluates kernel ``name`` and returns its flat output
    (a new array); :meth:`kernel` returns a faster bound caller that writes into a
    preallocated buffer, and :meth:`batch` one that evaluates a generated kernel at
    many points in one call.

    Parameters
    ----------
    path : pathlib.Path
        The shared library.
    specs : sequence of KernelSpec
        The kernels it holds (each generated kernel ``name`` also as ``name_batch``).
    """

    def __init__(self, path: Path, specs):
        self.path = path
        self.specs = {s.name: s for s in specs}
        self._lib = ctypes.CDLL(str(path))
        for spec in specs:
            names = [spec.name] if spec.native else [spec.name, f"{spec.name}_batch"]
            for k, name in enumerate(names):
                fn = getattr(self._lib, name)
                fn.restype = None
                fn.argtypes = [ctypes.c_void_p] * (len(spec.args) + 1 + k)

    def batch(self, name: str):
        """A caller ``f(*arrays) -> out`` evaluating generated kernel ``name`` at many
        points in one C call (``name_batch``).

        Parameters
        ----------
        name : str
            A generated (not native) kernel of the library.

        Returns
        -------
        callable
            ``f(*arrays)``: each array is either shape (k,) — one input shared by every
            point — or (count, k), one row per point (C-contiguous float64; k the
            kernel's length for that argument, count the same for all stacked arrays).
            It returns a new array of shape (count, size), row i the kernel's flat
            output at point i.
        """
        spec = self.specs[name]
        if spec.native:
            raise KeyError(f"{name} is a native kernel: it has no batched entry point")
        fn = getattr(self._lib, f"{name}_batch")
        lengths = tuple(k for _, k in spec.args)
        names = tuple(n for n, _ in spec.args)

        def call(*arrays):
            if len(arrays) != len(lengths):
                raise TypeError(f"{name} takes {len(lengths)} arrays ({', '.join(names)})")
            count, strides = None, []
            for arr, n, arg_name in zip(arrays, lengths, names):
                ok = arr.dtype == np.float64 and arr.flags.c_contiguous and (
                    arr.shape == (n,) or (arr.ndim == 2 and arr.shape[1] == n))
                if not ok:
                    raise ValueError(f"{name}: argument {arg_name!r} must be a contiguous "
                                     f"float64 array of shape ({n},) or (count, {n}), got "
                                     f"{arr.dtype} {arr.shape}")
                if arr.ndim == 2:
                    if count is not None and arr.shape[0] != count:
                        raise ValueError(f"{name}: argument {arg_name!r} has "
                                         f"{arr.shape[0]} points, another {count}")
                    count = arr.shape[0]
                strides.append(n if arr.ndim == 2 else 0)
            count = 1 if count is None else count
            layout = np.array([count, *strides], dtype=np.int64)
            out = np.empty((count, spec.size))
            fn(layout.ctypes.data, *[a.ctypes.data for a in arrays], out.ctypes.data)
            return out

        call.__doc__ = f"{spec.docstring()}, batched over stacked points"
        call.__name__ = f"{name}_batch"
        return call

    def kernel(self, name: str):
        """A caller ``f(*arrays) -> out`` for kernel ``name``.

        Each array must be C-contiguous float64 of the length the kernel declares; the
        returned buffer is reused by the next call of the same caller, so copy it if
        it must be kept.

        Parameters
        ----------
        name : str
            A kernel of the library.

        Returns
        -------
        callable
            ``f(*arrays)`` returning the kernel's flat output, shape (size,), in a
            buffer the next call overwrites.
        """
        spec = self.specs[name]
        fn = getattr(self._lib, name)
        out = np.zeros(spec.size)
        out_ptr = out.ctypes.data
        lengths = tuple(k for _, k in spec.args)
        names = tuple(n for n, _ in spec.args)

        def call(*arrays):
            ptrs = []
            for arr, n, arg_name in zip(arrays, lengths, names):
                if arr.dtype != np.float64 or arr.shape != (n,) or not arr.flags.c_contiguous:
                    raise ValueError(f"{name}: argument {arg_name!r} must be a contiguous "
                                     f"float64 array of shape ({n},), got {arr.dtype} "
                                     f"{arr.shape}")
                ptrs.append(arr.ctypes.data)
            if len(ptrs) != len(lengths):
                raise TypeError(f"{name} takes {len(lengths)} arrays ({', '.join(names)})")
            fn(*ptrs, out_ptr)
            return out

        call.__doc__ = spec.docstring()
        call.__name__ = name
        return call

    def function(self, name: str):
        """The raw ctypes function ``name`` (every argument a pointer: pass
        ``array.ctypes.data`` of C-contiguous float64 arrays, as its spec documents).

        Parameters
        ----------
        name : str
            A kernel of the library.

        Returns
        -------
        ctypes function
            Returns None; writes its output through the last pointer.

        Raises
        ------
        KeyError
            If the library has no kernel ``name``.
        """
        if name not in self.specs:
            raise KeyError(f"no kernel {name!r} in {self.path}")
        return getattr(self._lib, name)

    def call(self, name: str, *arrays) -> np.ndarray:
        """Evaluate kernel ``name`` once; returns a new flat array.

        Parameters
        ----------
        name : str
            A kernel of the library.
        *arrays : array_like
            Its inputs, in the order of the spec's ``args`` (converted to contiguous
            float64).

        Returns
        -------
        ndarray, shape (size,)
            The kernel's flat output (a copy).
        """
        arrays = [np.ascontiguousarray(a, dtype=float) for a in arrays]
        return self.kernel(name)(*arrays).copy()


#: Monte Carlo re-evaluations of each kernel's reference (see the module docstring).
SELFTEST_RUNS = 4
#: Factor between the largest Monte Carlo spread and an output's tolerance.
SELFTEST_SAFETY = 8.0
_UNIT_ROUNDOFF = 2.0 ** -53


def _rounding_printer():
    """An mpmath printer that applies ``_zd_p`` (the Monte Carlo rounding) to the
    result of every operation, sums and products taken two operands at a time as the
    C evaluates them: the spread then reflects cancellation inside an expression too."""
    from sympy.printing.pycode import MpmathPrinter

    class Printer(MpmathPrinter):
        def _print_Add(self, expr):
            terms = [self._print(a) for a in expr.args]
            s = terms[0]
            for t in terms[1:]:
                s = f"_zd_p({s} + {t})"
            return s

        def _print_Mul(self, expr):
            coeff, factors = expr.as_coeff_mul()
            s = None
            for f in factors:
                if f.is_Pow and f.exp.is_Integer and f.exp < 0:
                    den = self._print(f.base ** -f.exp)
                    s = f"_zd_p(1 / {den})" if s is None else f"_zd_p({s} / {den})"
                else:
                    t = self._print(f)
                    s = t if s is None else f"_zd_p({s} * {t})"
            s = "1" if s is None else s
            if coeff == -1:
                return f"(-{s})"
            if coeff != 1:
                return f"_zd_p({self._print(coeff)} * {s})"
            return s

        def _print_Pow(self, expr):
            return f"_zd_p({super()._print_Pow(expr)})"

        def _print_Function(self, expr):
            return f"_zd_p({super()._print_Function(expr)})"

    def rounded(method):
        return lambda self, expr: f"_zd_p({method(self, expr)})"

    for name in ("sin", "cos", "tan", "exp", "log", "atan2", "Abs"):
        method = getattr(MpmathPrinter, f"_print_{name}", None)
        if method is not None:
            setattr(Printer, f"_print_{name}", rounded(method))
    return Printer({"fully_qualified_modules": False})


def _reference_function(spec: KernelSpec):
    """``f(arrays, perturb, call) -> list of mpf``: the lowered kernel (:func:`_lower`)
    evaluated in mpmath; ``perturb(value)`` is applied to every named value and
    ``call(kernel, arrays)`` evaluates a called kernel."""
    import mpmath

    printer = _rounding_printer()
    names = [n for n, _ in spec.args]
    body = [f"def _zd_kernel({', '.join(names)}, _zd_p, _zd_op):"]
    for st in spec.statements:
        if st[0] == "let":
            body.append(f"    {st[1]} = _zd_p({printer.doprint(st[2])})")
        elif st[0] == "op":
            k, op = st[1], st[2]
            ins = ", ".join("([" + ", ".join(printer.doprint(e) for e in entries)
                            + f"], {tuple(shape)})" for entries, shape in op.ins)
            body.append(f"    _zd_r{k} = _zd_op({op.kind!r}, {op.kernel!r}, [{ins}])")
            body += [f"    {s} = _zd_p(_zd_r{k}[{i}])" for i, s in enumerate(op.out)]
        else:
            body.append(f"    _zd_out_{st[1]} = {printer.doprint(st[2])}")
    body.append("    return [" + ", ".join(f"_zd_out_{i}" for i in range(len(spec.exprs)))
                + "]")
    namespace = dict(vars(mpmath))
    namespace["max"], namespace["min"] = max, min
    exec(compile("\n".join(body), f"<reference of {spec.name}>", "exec"), namespace)
    return namespace["_zd_kernel"]


def _mp_op(mp, kind, arrays, call):
    if kind == "call":
        return call([[entry for entry in entries] for entries, _ in arrays])
    mats = [mp.matrix([[entries[i * s[1] + j] for j in range(s[1])] for i in range(s[0])])
            for entries, s in arrays]
    if kind == "matmul":
        R = mats[0] * mats[1]
    elif kind == "gram":
        A, w = mats
        W = mp.diag([w[i, 0] for i in range(w.rows)])
        R = A.T * W * A
    elif kind == "symgram":
        A, B, w = mats
        W = mp.diag([w[i, 0] for i in range(w.rows)])
        R = A.T * W * B + B.T * W * A
    elif kind == "spd_inverse":
        R = mp.inverse(mats[0])
    else:
        A, B = mats
        R = mp.matrix(B.rows, B.cols)
        for c in range(B.cols):
            x = mp.lu_solve(A, B.column(c))
            for i in range(B.rows):
                R[i, c] = x[i]
    return [R[i, j] for i in range(R.rows) for j in range(R.cols)]


def _selftest_data(specs, rng, *, progress=None):
    """Random inputs of every generated kernel, its reference outputs in 30-digit
    arithmetic and their tolerances (module docstring, *Self-check tolerance*)."""
    import mpmath

    mp = mpmath.mp
    by_name = {s.name: s for s in specs}
    functions = {}

    def evaluate(name, arrays, perturb):
        if name not in functions:
            functions[name] = _reference_function(by_name[name])

        def op(kind, kernel, operands):
            return _mp_op(mp, kind, operands,
                          lambda arrs: evaluate(kernel, arrs, perturb))

        return functions[name](*arrays, perturb, op)

    data = {}
    generated = [s for s in specs if not s.native]
    with mp.workdps(30):
        for done, spec in enumerate(generated):
            notify(progress, done, len(generated), f"checking the compiled kernels: {spec.name}")
            inputs = [rng.uniform(0.2, 1.3, k) for _, k in spec.args]
            arrays = [[mp.mpf(float(v)) for v in x] for x in inputs]
            exact = evaluate(spec.name, arrays, lambda v: v)
            spread = [mp.mpf(0)] * len(exact)
            for _ in range(SELFTEST_RUNS):
                draws = iter(rng.uniform(-1.0, 1.0, 1 << 22))

                def perturb(v, draws=draws):
                    return v * (1 + 4 * _UNIT_ROUNDOFF * next(draws))

                run = evaluate(spec.name, arrays, perturb)
                spread = [max(s, abs(a - b)) for s, a, b in zip(spread, run, exact)]
            values = [float(v) for v in exact]
            tolerance = [SELFTEST_SAFETY * float(s) + 2 * _UNIT_ROUNDOFF * abs(v)
                         for s, v in zip(spread, values)]
            data[spec.name] = dict(inputs=[v.tolist() for v in inputs], outputs=values,
                                   tolerance=tolerance)
    return data


def _where(spec: KernelSpec, index: int) -> str:
    for name, sl, shape in spec._offsets:
        if sl.start <= index < sl.stop:
            return f"{name}{[int(i) for i in np.unravel_index(index - sl.start, shape)]}"
    return f"out[{index}]"


def _selftest_failure(lib: CompiledLibrary, manifest: dict, specs, entry: Path):
    """None if every generated kernel reproduces its stored reference within its
    tolerance, else one sentence naming the kernel, output, input and disagreement."""
    for spec in specs:
        if spec.native:
            continue
        ref = manifest["selftest"][spec.name]
        inputs = [np.array(v, dtype=float) for v in ref["inputs"]]
        got = lib.call(spec.name, *inputs)
        want = np.array(ref["outputs"], dtype=float)
        tol = np.array(ref["tolerance"], dtype=float)
        if got.shape != want.shape:
            return f"kernel {spec.name!r} wrote {got.size} outputs, its reference has {want.size}"
        err = np.abs(got - want)
        ratio = np.where(np.isnan(got) & np.isnan(want), 0.0,
                         np.where(np.isfinite(err), err / np.maximum(tol, 1e-300), np.inf))
        i = int(np.argmax(ratio))
        if ratio[i] > 1.0:
            shown = ", ".join(f"{n} = [{', '.join(f'{v:.6g}' for v in x[:3])}"
                              f"{', …' if len(x) > 3 else ''}]"
                              for (n, _), x in zip(spec.args, inputs))
            return (f"kernel {spec.name!r}, output {_where(spec, i)}: compiled "
                    f"{got[i]:.17g}, reference {want[i]:.17g}: difference {err[i]:.3g} is "
                    f"{ratio[i]:.3g} times its tolerance {tol[i]:.3g} (from the Monte "
                    f"Carlo spread of its computation); input {shown} (all of it in "
                    f"{entry / 'manifest.json'})")
        # the batched entry: the first input shared, the others stacked twice
        stacked = [inputs[0]] + [np.ascontiguousarray(np.vstack([v, v])) for v in inputs[1:]]
        batch = lib.batch(spec.name)(*stacked)
        if not np.allclose(batch, np.vstack([got, got]), rtol=1e-14, atol=1e-300,
                           equal_nan=True):
            return f"kernel {spec.name!r}: its batched entry differs from the single one"
    return None


def _layout_record(spec: KernelSpec) -> dict:
    return dict(name=spec.name, args=[list(a) for a in spec.args],
                outputs=[[name, list(shape)] for name, shape in spec.outputs],
                native=spec.native)


def _stored_layout(entry: Path, key: str) -> list[KernelSpec] | None:
    """The layout-only specs recorded in the manifest of ``entry`` (None if it has no
    manifest, another key or no layout), so that a warm load needs neither the
    derivation's modules nor sympy; :func:`_valid` still checks the library."""
    try:
        manifest = json.loads((entry / "manifest.json").read_text())
        if manifest.get("key") != key:
            return None
        return [KernelSpec(r["name"], tuple((str(a), int(k)) for a, k in r["args"]),
                           tuple((str(n), tuple(int(d) for d in shape))
                                 for n, shape in r["outputs"]), native=bool(r["native"]))
                for r in manifest["layout"]]
    except (OSError, ValueError, KeyError, TypeError, json.JSONDecodeError):
        return None


def _seal(manifest: dict) -> str:
    """SHA-256 of the manifest's content other than the seal itself: a manifest edited
    after its entry was checked (say its self-test values) no longer matches."""
    body = {k: v for k, v in manifest.items() if k != "seal"}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def _valid(entry: Path, key: str, specs, *, selftest: bool = True
           ) -> CompiledLibrary | None:
    """The library of ``entry`` if it belongs to ``key`` and is intact, else None.

    Always checked: the manifest parses, its key matches, its seal (:func:`_seal`)
    matches its content and the library's SHA-256 equals the manifest's. With ``selftest`` every kernel must also reproduce, at the
    stored random inputs, the values sympy computed. A build runs the self-test
    before it moves the entry into place (a rename), so an entry in the cache has
    passed it once; a warm load checks the key and the hash only.
    """
    try:
        manifest = json.loads((entry / "manifest.json").read_text())
        so = entry / "kernels.so"
        if manifest.get("key") != key:
            return None
        if hashlib.sha256(so.read_bytes()).hexdigest() != manifest["so_sha256"]:
            return None
        if _seal(manifest) != manifest["seal"]:
            return None
        lib = CompiledLibrary(so, specs)
        if selftest and _selftest_failure(lib, manifest, specs, entry) is not None:
            return None
        return lib
    except (OSError, ValueError, KeyError, TypeError, AttributeError,
            json.JSONDecodeError):
        return None


def build_or_load(tag: str, definition: str, make_specs, *, progress=None,
                  estimate: str | None = None) -> CompiledLibrary:
    """Load the cached library for ``definition`` or derive, compile and cache it.

    Parameters
    ----------
    tag : str
        Folder-name prefix of the cache entry.
    definition : str
        Text that defines the kernels (the source of the modules that build them);
        it is part of the cache key.
    make_specs : callable
        ``make_specs(symbolic) -> list[KernelSpec]``. With ``symbolic=False`` it must be
        cheap and return the layout only (names, argument lengths, output shapes);
        with ``symbolic=True`` (only on a cache miss) it derives the expressions. A
        cache entry records its layout in its manifest: a warm load does not call
        ``make_specs`` at all.
    progress : callable, optional
        ``progress(done, total, message=None)`` (:mod:`zerodyn.progress`) over the
        steps of a cold build (derive, generate C kernel by kernel, compile, check
        kernel by kernel; 100 units); a warm load reports nothing.
    estimate : str, optional
        The expected cost of a cold build in words (``"about 20 s and 150 MB"``),
        reported as the first message of a cold build.

    Returns
    -------
    CompiledLibrary

    Raises
    ------
    CodegenError
        No compiler, the compiler failed, or the self-check failed (the message names
        the kernel, the output, the input and the size of the disagreement; the
        failed build is kept beside the cache entries).
    """
    cc = _compiler()
    # this module's own text is part of the key: it writes the C (entry points such
    # as name_batch) and the manifest that every entry is read by
    key_text = "\n".join([definition, Path(__file__).read_text(encoding="utf-8"),
                          sys.version, _sympy_version(), np.__version__,
                          platform.machine(), _compiler_version(cc)])
    key = hashlib.sha256(key_text.encode()).hexdigest()[:20]
    root = cache_dir()
    root.mkdir(parents=True, exist_ok=True)
    entry = root / f"{tag}-{key}"
    layout = _stored_layout(entry, key)
    lib = _valid(entry, key, layout, selftest=False) if layout is not None else None
    if lib is not None:
        return lib
    layout = make_specs(symbolic=False)
    lock = FileLock(root / f"{tag}.lock")
    try:
        lock.acquire(timeout=0)
    except Timeout:
        notify(progress, 0, 100, "waiting for another process that builds the same "
                                 "compiled model")
        lock.acquire()
    try:
        lib = _valid(entry, key, layout, selftest=False) if entry.exists() else None
        if lib is not None:
            return lib
        return _build(tag, key, entry, cc, make_specs, layout, progress, estimate)
    finally:
        lock.release()


def _build(tag, key, entry, cc, make_specs, layout, progress, estimate):
    """The cold build of :func:`build_or_load`, under its lock."""
    import subprocess

    if estimate:
        notify(progress, 0, 100, f"building the compiled model: expected {estimate}")
    notify(progress, 0, 100, "deriving the symbolic model")
    specs = make_specs(symbolic=True)
    generated = [s for s in specs if not s.native]
    notify(progress, 30, 100, "generating C code")
    source = _c_source(specs, progress=stage(progress, 30, 50, 100))
    tmp = Path(tempfile.mkdtemp(dir=entry.parent, prefix=f".{tag}-"))
    (tmp / "kernels.c").write_text(source)
    notify(progress, 50, 100, f"compiling {len(source) // 1000} kB of C")
    result = subprocess.run([cc, "-O2", "-shared", "-fPIC", "-o", str(tmp / "kernels.so"),
                             str(tmp / "kernels.c"), "-lm"], capture_output=True, text=True)
    if result.returncode != 0:
        shutil.rmtree(tmp, ignore_errors=True)
        raise CodegenError(f"C compiler failed:\n{result.stderr[-2000:]}")
    notify(progress, 80, 100, "checking the compiled kernels against a 30-digit reference")
    selftest = _selftest_data(generated, np.random.default_rng(20260),
                              progress=stage(progress, 80, 99, 100))
    manifest = dict(key=key, tag=tag,
                    so_sha256=hashlib.sha256((tmp / "kernels.so").read_bytes()).hexdigest(),
                    kernels={s.name: s.docstring() for s in specs},
                    layout=[_layout_record(s) for s in specs], selftest=selftest)
    manifest["seal"] = _seal(manifest)
    (tmp / "manifest.json").write_text(json.dumps(manifest, indent=1))
    flush_to_disk(tmp)
    failure = _selftest_failure(CompiledLibrary(tmp / "kernels.so", layout), manifest,
                                layout, tmp)
    if failure is not None:
        raise CodegenError(f"compiled kernels disagree with their reference: {failure}")
    if entry.exists():
        shutil.rmtree(entry)
    os.replace(tmp, entry)
    notify(progress, 100, 100)
    return _valid(entry, key, layout, selftest=False)
