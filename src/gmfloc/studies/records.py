"""The data-only encoding of run results in checkpoint files (no pickle).

:func:`encode` turns a run's result into JSON-able data, :func:`decode` turns it back
into an equal object and accepts nothing that :func:`encode` does not make. JSON values
stay as they are; the rest are tagged objects:

- ``{"__ndarray__": "<f8", "shape": [2, 3], "data": "<base64 of the little-endian
  bytes>"}``: a numpy array of booleans or numbers (``"scalar": true``: a numpy
  scalar); dtypes, NaN payloads, signed zeros and infinities round-trip bit for bit,
  object and structured dtypes are refused;
- ``{"__float__": "nan" | "inf" | "-inf"}``: a non-finite Python float (finite ones
  are JSON numbers, written with ``repr``: exact);
- ``{"__tuple__": [...]}``; ``{"__dict__": [[key, value], ...]}``: a dict whose keys
  are not all plain strings (or look like tags);
- ``{"__dataclass__": "Mixture", "fields": {...}}``: one of the few known dataclasses
  (:class:`gmfloc.filters.Mixture`), built from its fields only.

Decoding builds only these types: a crafted input is at worst a ``ValueError``.
"""

from __future__ import annotations

import base64
import dataclasses
import math
from typing import Any

import numpy as np

__all__ = ["decode", "encode"]


_DTYPES = frozenset(
    np.dtype(t).newbyteorder("<").str
    for t in ("?", "i1", "i2", "i4", "i8", "u1", "u2", "u4", "u8",
              "f2", "f4", "f8", "c8", "c16")
)


def _dataclasses() -> dict[str, type]:
    """The dataclasses a result may hold (imported when first needed)."""
    from gmfloc.filters import Mixture

    return {"Mixture": Mixture}

_TAGS = ("__ndarray__", "__float__", "__tuple__", "__dict__", "__dataclass__")
_NONFINITE = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}


def _encode_array(a: np.ndarray, scalar: bool) -> dict[str, Any]:
    dt = a.dtype.newbyteorder("<") if a.dtype.byteorder == ">" else a.dtype
    if dt.newbyteorder("<").str not in _DTYPES:
        raise TypeError(f"an array of dtype {a.dtype} cannot be saved")
    data = np.ascontiguousarray(a, dtype=dt.newbyteorder("<")).tobytes()
    out = {"__ndarray__": dt.newbyteorder("<").str, "shape": list(a.shape),
           "data": base64.b64encode(data).decode("ascii")}
    if scalar:
        out["scalar"] = True
    return out


def encode(obj: Any) -> Any:
    """``obj`` (a run result: JSON values, numpy arrays and scalars of booleans and
    numbers, tuples, dicts with any such keys, known dataclasses) as JSON-able data that
    :func:`decode` turns back into an equal object; ``TypeError`` for anything else."""
    if obj is None or isinstance(obj, bool | str):
        return obj
    if isinstance(obj, np.generic):
        return _encode_array(np.asarray(obj), scalar=True)
    if isinstance(obj, int):
        return int(obj)
    if isinstance(obj, float):
        if math.isfinite(obj):
            return float(obj)
        return {"__float__": "nan" if math.isnan(obj) else ("inf" if obj > 0 else "-inf")}
    if isinstance(obj, np.ndarray):
        return _encode_array(obj, scalar=False)
    if isinstance(obj, dict):
        if all(isinstance(k, str) and not (k.startswith("__") and k.endswith("__"))
               for k in obj):
            return {k: encode(v) for k, v in obj.items()}
        return {"__dict__": [[encode(k), encode(v)] for k, v in obj.items()]}
    if isinstance(obj, list):
        return [encode(v) for v in obj]
    if isinstance(obj, tuple):
        return {"__tuple__": [encode(v) for v in obj]}
    name = type(obj).__name__
    if dataclasses.is_dataclass(obj) and _dataclasses().get(name) is type(obj):
        fields = {f.name: encode(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
        return {"__dataclass__": name, "fields": fields}
    raise TypeError(f"a {name} cannot be saved")


def _expect(cond: bool, what: str) -> None:
    if not cond:
        raise ValueError(what)


def _decode_array(obj: dict[str, Any]) -> Any:
    _expect(set(obj) in ({"__ndarray__", "shape", "data"},
                         {"__ndarray__", "shape", "data", "scalar"}), "bad array keys")
    dt, shape, data = obj["__ndarray__"], obj["shape"], obj["data"]
    _expect(isinstance(dt, str) and dt in _DTYPES, f"dtype {dt!r} not allowed")
    _expect(isinstance(shape, list) and len(shape) <= 32 and all(
        isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in shape), "bad shape")
    _expect(isinstance(data, str), "bad array data")
    raw = base64.b64decode(data.encode("ascii"), validate=True)
    dtype = np.dtype(dt)
    _expect(math.prod(shape) * dtype.itemsize == len(raw), "array data of the wrong size")
    arr = np.frombuffer(raw, dtype=dtype).reshape(shape).astype(dtype.newbyteorder("="))
    if "scalar" in obj:
        _expect(obj["scalar"] is True and shape == [], "bad scalar")
        return arr[()]
    return arr


def decode(obj: Any) -> Any:
    """The object :func:`encode` made ``obj`` from; ``ValueError`` (or ``TypeError``)
    for anything :func:`encode` does not make."""
    if obj is None or isinstance(obj, bool | str | int):
        return obj
    if isinstance(obj, float):
        _expect(math.isfinite(obj), "a bare non-finite float")
        return obj
    if isinstance(obj, list):
        return [decode(v) for v in obj]
    _expect(isinstance(obj, dict), f"unexpected {type(obj).__name__}")
    tags = [k for k in obj if k.startswith("__") and k.endswith("__")]
    if not tags:
        return {k: decode(v) for k, v in obj.items()}
    _expect(len(tags) == 1 and tags[0] in _TAGS, f"unknown tag {tags[0]!r}")
    tag = tags[0]
    if tag == "__ndarray__":
        return _decode_array(obj)
    _expect(len(obj) == (2 if tag == "__dataclass__" else 1), f"bad {tag} object")
    value = obj[tag]
    if tag == "__float__":
        _expect(isinstance(value, str) and value in _NONFINITE, "bad __float__")
        return _NONFINITE[value]
    if tag == "__tuple__":
        _expect(isinstance(value, list), "bad __tuple__")
        return tuple(decode(v) for v in value)
    if tag == "__dict__":
        _expect(isinstance(value, list) and all(
            isinstance(kv, list) and len(kv) == 2 for kv in value), "bad __dict__")
        return {decode(k): decode(v) for k, v in value}
    cls = _dataclasses().get(value) if isinstance(value, str) else None
    fields = obj.get("fields")
    _expect(cls is not None and isinstance(fields, dict), "unknown dataclass")
    _expect(set(fields) == {f.name for f in dataclasses.fields(cls)}, "bad dataclass fields")
    return cls(**{k: decode(v) for k, v in fields.items()})
