"""The named parameter vector of a closed loop: blocks of ``"block.name"`` entries and their defaults.

``p`` is one flat vector of the blocks :data:`BLOCKS` (``controller, observer, disturbance,
reference, plant, saturation``), each parameter flattened column-major in the component's
declaration order (:attr:`ParameterVector.param_layout`).
"""
from __future__ import annotations

import numpy as np

from ..errors import WorkbenchError

__all__ = ["ParameterVector", "BLOCKS", "numeric_value"]

BLOCKS = ("controller", "observer", "disturbance", "reference", "plant", "saturation")


class ParameterVector:
    """The named parameter vector of a closed loop: ``param_layout`` of ``"block.name"``
    entries, ``blocks``, defaults ``p0``."""

    @property
    def np(self):
        return sum(s for _, s in self.param_layout)

    @staticmethod
    def _slices(layout):
        out, k = {}, 0
        for name, size in layout:
            out[name] = slice(k, k + size)
            k += size
        return out

    def param_slices(self):
        """``{"block.name": slice}`` of the parameter vector."""
        return self._slices(self.param_layout)

    def check_value(self, key, value):
        """Bounds of parameter ``key`` (``"block.name"``): an error string or None."""
        return None

    def pack_params(self, values=None, base=None, *, where=""):
        """Parameter vector from a nested dict ``{block: {name: value}}`` over ``base`` (default p0).

        Every unknown name, non-numeric value, wrong size and bound violation is collected and
        reported in one :class:`WorkbenchError`. A scalar broadcasts to a parameter's size.
        """
        p = np.array(self.p0 if base is None else base, dtype=float)
        sl = self.param_slices()
        errors = []
        for block, entries in (values or {}).items():
            if block not in self.blocks:
                errors.append(f"unknown parameter block {block!r} (known: {', '.join(self.blocks)})")
                continue
            if not isinstance(entries, dict):
                errors.append(f"parameter block {block!r} must be a table of named values")
                continue
            for name, value in entries.items():
                key = f"{block}.{name}"
                if key not in sl:
                    known = ", ".join(k.split(".", 1)[1] for k in sl if k.startswith(block + ".")) or "(none)"
                    errors.append(f"unknown parameter {key!r} (known in {block}: {known})")
                    continue
                s = sl[key]
                size = s.stop - s.start
                v = numeric_value(value)
                if v is None:
                    errors.append(f"parameter {key} must be numeric, got {value!r}")
                    continue
                v = v.ravel(order="F")
                if v.size == 1 and size > 1:
                    v = np.full(size, float(v[0]))
                if v.size != size:
                    errors.append(f"parameter {key} must have {size} entries, got {v.size}")
                    continue
                bad = self.check_value(key, v)
                if bad:
                    errors.append(bad)
                    continue
                p[s] = v
        if errors:
            raise WorkbenchError((where + ": " if where else "") + "; ".join(errors))
        return p

    def block_vector(self, block, p=None):
        """The entries of ``block`` in declaration order, flattened: the ``p`` input of
        ``controller_fn`` / ``observer_fn`` (and of the bundle's ``controller`` / ``observer``),
        taken from the closed loop's vector ``p`` (default :attr:`p0`)."""
        if block not in self.blocks:
            raise WorkbenchError(f"unknown parameter block {block!r} (known: {', '.join(self.blocks)})")
        p = self.p0 if p is None else np.asarray(p, dtype=float)
        sl = self.param_slices()
        return np.concatenate([p[sl[f"{block}.{k}"]] for k, _ in self.blocks[block]] or [np.zeros(0)])

    def block_values(self, block, p=None):
        """``{name: numpy array}`` of ``block`` in ``p`` (default :attr:`p0`)."""
        if block not in self.blocks:
            raise WorkbenchError(f"unknown parameter block {block!r} (known: {', '.join(self.blocks)})")
        p = self.p0 if p is None else np.asarray(p, dtype=float)
        sl = self.param_slices()
        return {k: p[sl[f"{block}.{k}"]].copy() for k, _ in self.blocks[block]}

    def unpack_params(self, p):
        """Nested dict ``{block: {name: list}}`` of a parameter vector."""
        out = {}
        for key, s in self.param_slices().items():
            block, name = key.split(".", 1)
            out.setdefault(block, {})[name] = [float(v) for v in np.asarray(p, dtype=float)[s]]
        return out

    def theta_true(self, p=None):
        """The true plant's relative body errors ``plant.theta`` of ``p``."""
        p = self.p0 if p is None else np.asarray(p, dtype=float)
        return p[self.param_slices()["plant.theta"]].copy()


def numeric_value(value):
    """``value`` as a float array, or None when it is not numeric (strings and bools are not)."""
    def ok(v):
        if isinstance(v, (list, tuple)):
            return all(ok(u) for u in v)
        if isinstance(v, np.ndarray):
            return v.dtype.kind in "iuf"
        return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))

    if not ok(value):
        return None
    try:
        return np.atleast_1d(np.asarray(value, dtype=float))
    except (TypeError, ValueError):
        return None
