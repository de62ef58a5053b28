"""Python values <-> JSON strings and HDF5 datasets and groups, as the run store writes them.

Every dataset and group written from a Python value carries an attribute ``gf_kind`` saying what
it was (array, list or tuple of str, str, Python or numpy scalar, dict, JSON) so that
:func:`_read_value` gives back the same types and values: arrays keep dtype, shape and bytes (NaN
payloads included).  JSON (:class:`RunJSONEncoder`) round-trips numpy values, complex numbers,
tuples, bytes and dicts with non-str keys.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any

import h5py
import numpy as np

from ..errors import StoreError

_KIND = "gf_kind"
_COMPRESSION = {"compression": "gzip", "compression_opts": 4, "shuffle": True}
_CHUNK_BYTES = 256 * 2**10  # target chunk size of the time-chunked arrays
_COMPRESS_MIN_BYTES = 16 * 2**10  # smaller arrays are stored contiguous, uncompressed
_STR = h5py.string_dtype("utf-8")


# ----------------------------------------------------------------------------
# JSON with numpy, complex, tuples and non-str dict keys
# ----------------------------------------------------------------------------
_MARKERS = ("__complex__", "__ndarray__", "__npscalar__", "__tuple__", "__bytes__", "__dict__")


def _to_jsonable(obj: Any) -> Any:
    """Recursively replace what JSON cannot represent by tagged dicts."""
    if obj is None or type(obj) in (bool, str, int, float):
        return obj
    if isinstance(obj, np.generic):
        if obj.dtype.kind not in "biufcUS":
            raise TypeError(f"numpy scalar of dtype {obj.dtype} is not storable as JSON")
        return {"__npscalar__": _to_jsonable(obj.item()), "dtype": obj.dtype.str}
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind not in "biufcUS":
            raise TypeError(f"numpy array of dtype {obj.dtype} is not storable as JSON")
        return {"__ndarray__": _to_jsonable(obj.tolist()), "dtype": obj.dtype.str,
                "shape": list(obj.shape)}
    if isinstance(obj, complex):
        return {"__complex__": [obj.real, obj.imag]}
    if isinstance(obj, bytes):
        return {"__bytes__": obj.hex()}
    if isinstance(obj, bool | str | int | float):  # subclasses (e.g. IntEnum)
        return obj
    if isinstance(obj, dict):
        if all(isinstance(k, str) and k not in _MARKERS for k in obj):
            return {k: _to_jsonable(v) for k, v in obj.items()}
        return {"__dict__": [[_to_jsonable(k), _to_jsonable(v)] for k, v in obj.items()]}
    if isinstance(obj, tuple):
        return {"__tuple__": [_to_jsonable(v) for v in obj]}
    if isinstance(obj, list):
        return [_to_jsonable(v) for v in obj]
    raise TypeError(f"value of type {type(obj).__name__} is not storable as JSON: {obj!r}")


def _json_object_hook(d: dict) -> Any:
    if "__complex__" in d:
        re, im = d["__complex__"]
        return complex(re, im)
    if "__ndarray__" in d:
        return np.array(d["__ndarray__"], dtype=np.dtype(d["dtype"])).reshape(d["shape"])
    if "__npscalar__" in d:
        return np.array(d["__npscalar__"], dtype=np.dtype(d["dtype"]))[()]
    if "__tuple__" in d:
        return tuple(d["__tuple__"])
    if "__bytes__" in d:
        return bytes.fromhex(d["__bytes__"])
    if "__dict__" in d:
        return {(tuple(k) if isinstance(k, list) else k): v for k, v in d["__dict__"]}
    return d


class RunJSONEncoder(json.JSONEncoder):
    """JSON encoder that round-trips numpy values, complex numbers and tuples.

    Complex numbers become ``{"__complex__": [re, im]}``, arrays
    ``{"__ndarray__": [...], "dtype": ..., "shape": [...]}``, numpy scalars
    ``{"__npscalar__": value, "dtype": ...}``, tuples ``{"__tuple__": [...]}``,
    bytes ``{"__bytes__": hex}`` and dicts with non-str keys
    ``{"__dict__": [[key, value], ...]}``.  Decode with :func:`json_loads`.
    """

    def iterencode(self, o: Any, _one_shot: bool = False) -> Iterator[str]:
        return super().iterencode(_to_jsonable(o), _one_shot)


def json_dumps(obj: Any) -> str:
    """Encode ``obj`` with :class:`RunJSONEncoder`."""
    return json.dumps(obj, cls=RunJSONEncoder)


def json_loads(text: str) -> Any:
    """Inverse of :func:`json_dumps`."""
    return json.loads(text, object_hook=_json_object_hook)


# ----------------------------------------------------------------------------
# Python values <-> HDF5 datasets and groups
# ----------------------------------------------------------------------------
def _write_array(g: h5py.Group, name: str, arr: np.ndarray, where: str,
                 time_chunked: bool = False) -> h5py.Dataset:
    if arr.dtype.kind not in "biufcUS":
        raise StoreError(f"{where}: arrays of dtype {arr.dtype} cannot be stored")
    kw: dict[str, Any] = {}
    if arr.size and arr.ndim:
        if time_chunked:
            row_bytes = max(1, arr[0].nbytes)
            rows = int(min(arr.shape[0], max(1, _CHUNK_BYTES // row_bytes)))
            kw = {"chunks": (rows, *arr.shape[1:]), **_COMPRESSION}
        elif arr.nbytes >= _COMPRESS_MIN_BYTES:
            kw = {"chunks": True, **_COMPRESSION}
    if arr.dtype.kind == "U":
        ds = g.create_dataset(name, data=arr.astype(object), dtype=_STR, **kw)
        ds.attrs["numpy_dtype"] = arr.dtype.str
    else:
        ds = g.create_dataset(name, data=arr, **kw)
    ds.attrs[_KIND] = "array"
    return ds


def _write_value(g: h5py.Group, name: str, val: Any, where: str) -> None:
    """Store ``val`` as ``g[name]`` (dataset, or group for a dict of valid names)."""
    if isinstance(val, dict) and all(isinstance(k, str) and k and "/" not in k
                                     and not k.startswith(".") for k in val):
        sub = g.create_group(name, track_order=True)
        sub.attrs[_KIND] = "dict"
        for k, v in val.items():
            _write_value(sub, k, v, f"{where}.{k}")
    elif isinstance(val, np.ndarray):
        _write_array(g, name, val, where)
    elif isinstance(val, list | tuple) and all(isinstance(s, str) for s in val):
        ds = g.create_dataset(name, data=np.array([str(s) for s in val], dtype=object),
                              dtype=_STR)
        ds.attrs[_KIND] = "strlist" if isinstance(val, list) else "strtuple"
    elif type(val) is str:
        ds = g.create_dataset(name, data=val, dtype=_STR)
        ds.attrs[_KIND] = "str"
    elif isinstance(val, np.generic) and val.dtype.kind in "biufc":
        ds = g.create_dataset(name, data=val)
        ds.attrs[_KIND] = "npscalar"
    elif type(val) in (bool, float, complex) or (type(val) is int and -2**63 <= val < 2**63):
        ds = g.create_dataset(name, data=np.asarray(val))
        ds.attrs[_KIND] = "pyscalar"
    else:
        try:
            text = json_dumps(val)
        except (TypeError, ValueError) as exc:
            raise StoreError(f"{where}: {exc}") from None
        ds = g.create_dataset(name, data=text, dtype=_STR)
        ds.attrs[_KIND] = "json"


def _read_value(obj: h5py.Group | h5py.Dataset) -> Any:
    """Inverse of :func:`_write_value`."""
    kind = obj.attrs.get(_KIND, "array" if isinstance(obj, h5py.Dataset) else "dict")
    if isinstance(obj, h5py.Group):
        return {k: _read_value(obj[k]) for k in obj}
    if kind == "array":
        if "numpy_dtype" in obj.attrs:
            return np.array(obj.asstr()[()], dtype=np.dtype(obj.attrs["numpy_dtype"]))
        return np.asarray(obj[()])
    if kind in ("strlist", "strtuple"):
        items = [str(s) for s in obj.asstr()[()].tolist()]
        return items if kind == "strlist" else tuple(items)
    if kind == "str":
        return obj.asstr()[()]
    if kind == "npscalar":
        return obj[()]
    if kind == "pyscalar":
        return obj[()].item()
    if kind == "json":
        return json_loads(obj.asstr()[()])
    raise StoreError(f"{obj.file.filename}: {obj.name} has unknown kind {kind!r}")
