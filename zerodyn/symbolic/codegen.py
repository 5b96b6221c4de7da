"""Compile symbolic expressions to C, with an on-disk cache that is checked before use.

A *kernel* is a named C function ``void name(const double *a0, const double *a1, …,
double *out)`` that writes a flat list of expressions into ``out``. A kernel may first
evaluate *steps*: blocks of named intermediate values, each block an expression of the
inputs and of the earlier blocks (this is how numerical linear algebra, such as a
Cholesky factorisation or a triangular solve, is generated as straight-line code on
top of the model's expressions). Every block, and the outputs, is reduced by
common-subexpression elimination (:func:`sympy.cse`) and compiled with the system C
compiler into one shared library, loaded with :mod:`ctypes`.

The cache lives in ``$ZERODYN_CACHE_DIR`` (default ``~/.cache/zerodyn``), in a folder
named by a key that hashes the model's source text, the text of this module (which
writes the C and the manifest), the versions of Python, sympy and numpy, and the
compiler. A new entry is moved into place only after every kernel
reproduces, at stored random inputs, the values sympy computed; a cache entry is used
only if its manifest parses and is sealed (a hash of its content), its key matches and
the library's SHA-256 matches the manifest; anything else is rebuilt. Building takes a file lock so that parallel workers do not race.

References
----------
Paper eq (7): the kernels of :mod:`zerodyn.model` evaluate its terms.
"""

from __future__ import annotations

import ctypes
import fcntl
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

from zerodyn.errors import ComputationError
from zerodyn.progress import notify

__all__ = ["KernelSpec", "CompiledLibrary", "cache_dir", "build_or_load", "CodegenError"]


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
    steps : tuple of tuple of (sympy.Symbol, sympy.Expr)
        Blocks of intermediate values evaluated in order before ``exprs``; an
        expression may use the inputs and the symbols of earlier blocks, and ``exprs``
        may use all of them.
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
        ``$ZERODYN_CACHE_DIR`` when set, else ``~/.cache/zerodyn``.
    """
    root = os.environ.get("ZERODYN_CACHE_DIR")
    return Path(root) if root else Path.home() / ".cache" / "zerodyn"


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
        tmp = store.with_name(f".versions-{os.getpid()}.json")
        tmp.write_text(json.dumps(known, indent=1))
        os.replace(tmp, store)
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


def _c_source(specs) -> str:
    import sympy as sp
    from sympy.printing.c import C99CodePrinter

    printer = C99CodePrinter()
    lines = ["#include <math.h>", "#include <stdint.h>", ""]
    for spec in specs:
        if spec.native:
            continue
        arg_decl = ", ".join(f"const double *restrict {n}" for n, _ in spec.args)
        lines.append(f"void {spec.name}({arg_decl}, double *restrict out) {{")
        if len(spec.exprs) != spec.size:
            raise CodegenError(f"{spec.name}: {len(spec.exprs)} expressions for "
                               f"{spec.size} outputs")
        subs = {}
        for (name, _), syms in zip(spec.args, spec.symbols):
            for i, s in enumerate(syms):
                subs[s] = sp.Symbol(f"{name}[{i}]")
        for k, block in enumerate(spec.steps):
            exprs = [sp.sympify(e).xreplace(subs) for _, e in block]
            reps, reduced = sp.cse(exprs, symbols=sp.numbered_symbols(f"s{k}_"))
            for sym, expr in reps:
                lines.append(f"  const double {sym} = {printer.doprint(expr)};")
            for (sym, _), expr in zip(block, reduced):
                lines.append(f"  const double {sym} = {printer.doprint(expr)};")
        exprs = [sp.sympify(e).xreplace(subs) for e in spec.exprs]
        reps, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("t_"))
        for sym, expr in reps:
            lines.append(f"  const double {sym} = {printer.doprint(expr)};")
        for i, expr in enumerate(reduced):
            lines.append(f"  out[{i}] = {printer.doprint(expr)};")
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


def _selftest_data(specs, rng):
    import sympy as sp

    data = {}
    for spec in specs:
        if spec.native:
            continue
        inputs = [rng.uniform(0.2, 1.3, k) for _, k in spec.args]
        subs = {s: sp.Float(float(v), 20) for syms, vals in zip(spec.symbols, inputs)
                for s, v in zip(syms, vals)}
        for block in spec.steps:
            subs.update({sym: sp.sympify(e).xreplace(subs).evalf(20) for sym, e in block})
        values = [float(sp.sympify(e).xreplace(subs).evalf(17)) for e in spec.exprs]
        data[spec.name] = dict(inputs=[v.tolist() for v in inputs], outputs=values)
    return data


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
        for spec in specs:
            if spec.native or not selftest:
                continue
            ref = manifest["selftest"][spec.name]
            inputs = [np.array(v) for v in ref["inputs"]]
            got = lib.call(spec.name, *inputs)
            want = np.array(ref["outputs"])
            if got.shape != want.shape or not np.allclose(got, want, rtol=1e-10, atol=1e-12):
                return None
            # the batched entry: the first input shared, the others stacked twice
            stacked = [inputs[0]] + [np.ascontiguousarray(np.vstack([v, v]))
                                     for v in inputs[1:]]
            if not np.allclose(lib.batch(spec.name)(*stacked), np.vstack([got, got]),
                               rtol=1e-14, atol=1e-300):
                return None
        return lib
    except (OSError, ValueError, KeyError, TypeError, AttributeError,
            json.JSONDecodeError):
        return None


def build_or_load(tag: str, definition: str, make_specs, *, progress=None) -> CompiledLibrary:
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
        ``progress(done, total, message=None)`` (:mod:`zerodyn.progress`) over the four
        slow steps of a cold build (derive, generate C, compile, check); a warm load
        reports nothing.

    Returns
    -------
    CompiledLibrary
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
    with open(root / f"{tag}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        lib = _valid(entry, key, layout, selftest=False) if entry.exists() else None
        if lib is not None:
            return lib
        notify(progress, 0, 4, "deriving the symbolic model")
        specs = make_specs(symbolic=True)
        notify(progress, 1, 4, "generating C code")
        source = _c_source(specs)
        tmp = Path(tempfile.mkdtemp(dir=root, prefix=f".{tag}-"))
        (tmp / "kernels.c").write_text(source)
        notify(progress, 2, 4, "compiling")
        import subprocess

        result = subprocess.run([cc, "-O2", "-shared", "-fPIC", "-o", str(tmp / "kernels.so"),
                                 str(tmp / "kernels.c"), "-lm"], capture_output=True,
                                text=True)
        if result.returncode != 0:
            shutil.rmtree(tmp, ignore_errors=True)
            raise CodegenError(f"C compiler failed:\n{result.stderr[-2000:]}")
        notify(progress, 3, 4, "checking the compiled kernels")
        selftest = _selftest_data(specs, np.random.default_rng(20260))
        manifest = dict(key=key, tag=tag,
                        so_sha256=hashlib.sha256((tmp / "kernels.so").read_bytes()).hexdigest(),
                        kernels={s.name: s.docstring() for s in specs},
                        layout=[_layout_record(s) for s in specs], selftest=selftest)
        manifest["seal"] = _seal(manifest)
        (tmp / "manifest.json").write_text(json.dumps(manifest, indent=1))
        if _valid(tmp, key, layout) is None:
            shutil.rmtree(tmp, ignore_errors=True)
            raise CodegenError("compiled kernels disagree with the symbolic expressions")
        if entry.exists():
            shutil.rmtree(entry)
        os.replace(tmp, entry)
        notify(progress, 4, 4)
        return _valid(entry, key, layout, selftest=False)
