"""Named layouts of flat vectors: where each named block of a float64 vector lives.

A :class:`Layout` is written once and read by every side that touches the vector: the
Python that packs it (:meth:`Layout.pack`), the Python that reads it
(:meth:`Layout.unpack`, :meth:`Layout.slice`), the generated C (:meth:`Layout.c_defines`,
offsets as macros) and the symbolic programs of
:mod:`zerodyn.symbolic.sample_program` (one sympy symbol per entry,
:meth:`Layout.symbols`). A block is either an array of a
fixed shape or a nested layout; nested names are joined with a dot
(``"position.coeffs"``).

Nothing here imports sympy at module level: a warm run packs and reads vectors
without it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Layout"]


@dataclass(frozen=True)
class Layout:
    """The layout of a flat float64 vector: named blocks in order, row-major.

    Parameters
    ----------
    name : str
        What the vector is (used in messages and as the prefix of C macros).
    fields : tuple of (str, tuple of int or Layout)
        The blocks in order: a name and either a shape (``()`` is a scalar) or a
        nested :class:`Layout`.

    Attributes
    ----------
    size : int
        Length of the vector.
    """

    name: str
    fields: tuple
    size: int = field(init=False)

    def __post_init__(self):
        fields, names = [], set()
        for entry in self.fields:
            key, shape = entry
            if not isinstance(key, str) or not key.isidentifier():
                raise ValueError(f"layout {self.name!r}: block name {key!r} is not an "
                                 "identifier")
            if key in names:
                raise ValueError(f"layout {self.name!r}: block {key!r} is defined twice")
            names.add(key)
            if not isinstance(shape, Layout):
                shape = tuple(int(d) for d in shape)
                if any(d < 0 for d in shape):
                    raise ValueError(f"layout {self.name!r}: block {key!r} has a negative "
                                     f"dimension {shape}")
            fields.append((key, shape))
        object.__setattr__(self, "fields", tuple(fields))
        object.__setattr__(self, "size", sum(_size(s) for _, s in fields))

    # ----------------------------------------------------------------- where
    @property
    def leaves(self) -> dict:
        """Every array block, nested ones with dotted names: name -> (offset, shape).

        Returns
        -------
        dict of str -> (int, tuple of int)
            In the order of the vector.
        """
        cached = self.__dict__.get("_leaves")
        if cached is None:
            cached, start = {}, 0
            for key, shape in self.fields:
                if isinstance(shape, Layout):
                    for sub, (off, shp) in shape.leaves.items():
                        cached[f"{key}.{sub}"] = (start + off, shp)
                else:
                    cached[key] = (start, shape)
                start += _size(shape)
            self.__dict__["_leaves"] = cached
        return cached

    def offset(self, name: str) -> int:
        """Where block ``name`` (a leaf or a nested layout) starts.

        Parameters
        ----------
        name : str
            A block name, nested names joined by dots.

        Returns
        -------
        int
        """
        return self.slice(name).start

    def slice(self, name: str) -> slice:
        """The slice of block ``name`` (a leaf or a nested layout) in the vector.

        Parameters
        ----------
        name : str
            A block name, nested names joined by dots.

        Returns
        -------
        slice

        Raises
        ------
        KeyError
            Naming a block the layout does not have (the message lists them).
        """
        start, layout = 0, self
        parts = name.split(".")
        for i, part in enumerate(parts):
            for key, shape in layout.fields:
                if key == part:
                    break
                start += _size(shape)
            else:
                raise KeyError(f"layout {self.name!r} has no block {name!r} (blocks: "
                               f"{', '.join(self.leaves)})")
            if i + 1 < len(parts):
                if not isinstance(shape, Layout):
                    raise KeyError(f"layout {self.name!r}: {'.'.join(parts[:i + 1])!r} is "
                                   "an array, not a layout")
                layout = shape
        return slice(start, start + _size(shape))

    def block(self, name: str):
        """The shape (tuple) or nested :class:`Layout` of block ``name``.

        Parameters
        ----------
        name : str
            A block name, nested names joined by dots.

        Returns
        -------
        tuple of int or Layout
        """
        layout = self
        parts = name.split(".")
        for part in parts[:-1]:
            layout = dict(layout.fields)[part]
        return dict(layout.fields)[parts[-1]]

    # ------------------------------------------------------------ pack, read
    def pack(self, values: dict) -> np.ndarray:
        """The vector holding ``values``: every block given, nothing else.

        Parameters
        ----------
        values : dict
            Block name -> array_like of the block's shape (a scalar for ``()``), or for
            a nested layout a dict of its blocks (dotted names are accepted too).

        Returns
        -------
        ndarray, shape (size,), float64, C-contiguous

        Raises
        ------
        ValueError
            A block missing, unknown, or of the wrong shape (named in the message).
        """
        flat = _flatten(values)
        out = np.empty(self.size)
        leaves = self.leaves
        if len(flat) != len(leaves) or not all(k in leaves for k in flat):
            unknown = sorted(set(flat) - set(leaves))
            missing = [k for k in leaves if k not in flat]
            raise ValueError(f"layout {self.name!r}: " + "; ".join(
                filter(None, [unknown and f"unknown blocks {', '.join(unknown)}",
                              missing and f"missing blocks {', '.join(missing)}"])))
        for key, (start, shape) in leaves.items():
            v = flat[key]
            if not shape and isinstance(v, (int, float)):
                out[start] = v
                continue
            v = np.asarray(v, dtype=float)
            if v.shape != shape:
                raise ValueError(f"layout {self.name!r}: block {key!r} must have shape "
                                 f"{shape}, got {v.shape}")
            out[start:start + v.size] = v.ravel()
        return out

    def unpack(self, vector) -> dict:
        """Named views of ``vector``: every leaf block in its shape (dotted names).

        Parameters
        ----------
        vector : ndarray, shape (..., size)
            A vector of this layout, or a stack of them along leading axes.

        Returns
        -------
        dict of str -> ndarray
            Views, each of shape ``(..., *block shape)``.
        """
        v = np.asarray(vector)
        if v.shape[-1:] != (self.size,):
            raise ValueError(f"layout {self.name!r}: a vector of length {self.size} is "
                             f"needed, got shape {v.shape}")
        lead = v.shape[:-1]
        return {key: v[..., start:start + _size(shape)].reshape(lead + shape)
                for key, (start, shape) in self.leaves.items()}

    # ---------------------------------------------------------------- other
    def c_defines(self, prefix: str) -> list[str]:
        """C macros ``PREFIX_BLOCK`` (offset) and ``PREFIX_SIZE`` of every block.

        Parameters
        ----------
        prefix : str
            Macro prefix.

        Returns
        -------
        list of str
            ``#define`` lines; a nested block ``a.b`` is ``PREFIX_A_B``.
        """
        return [f"#define {prefix}_SIZE {self.size}"] + _shifted(self, prefix, 0)

    def symbols(self, prefix: str | None = None) -> dict:
        """One real sympy symbol per entry, as a matrix per leaf (imports sympy).

        Parameters
        ----------
        prefix : str, optional
            Symbol-name prefix (default the layout's name).

        Returns
        -------
        dict of str -> sympy.Matrix
            Per leaf (dotted names), a column for a 1-D or scalar block, the matrix
            of a 2-D block; the entries, in vector order, are :meth:`symbol_list`.
        """
        import sympy as sp

        prefix = self.name if prefix is None else prefix
        flat = sp.symbols(f"{prefix}_0:{self.size}", real=True) if self.size else ()
        out = {}
        for key, (start, shape) in self.leaves.items():
            entries = flat[start:start + _size(shape)]
            if len(shape) == 2:
                out[key] = sp.Matrix(shape[0], shape[1], list(entries))
            elif len(shape) <= 1:
                out[key] = sp.Matrix(len(entries), 1, list(entries))
            else:
                raise ValueError(f"layout {self.name!r}: block {key!r} of shape {shape} "
                                 "has no matrix form")
        return out

    def describe(self) -> str:
        """One line per leaf: ``offset  name  shape`` (the documentation of a vector).

        Returns
        -------
        str
        """
        return "\n".join(f"{start:5d}  {key}  {shape}"
                         for key, (start, shape) in self.leaves.items())


def _size(shape) -> int:
    return shape.size if isinstance(shape, Layout) else int(math.prod(shape))


def _shifted(layout: Layout, prefix: str, start: int) -> list[str]:
    out = []
    off = 0
    for key, shape in layout.fields:
        out.append(f"#define {prefix}_{key.upper()} {start + off}")
        if isinstance(shape, Layout):
            out += _shifted(shape, f"{prefix}_{key.upper()}", start + off)
        off += _size(shape)
    return out


def _flatten(values: dict, prefix: str = "") -> dict:
    out = {}
    for key, v in values.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = v
    return out
