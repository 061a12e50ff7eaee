"""The compact plan file (format ``hdc-pin-plan``, version 2): the trajectory arrays as encoded binary, exact.

A plan file's bytes are almost all in ``trajectory``: N samples of
``time`` (N,), ``joints``, ``joint_velocities`` (N, n), ``base_position``,
``end_effector`` (N, 3), ``base_orientation_xyzw`` (N, 4), ``segment`` (N,)
(and ``joint_accelerations`` (N, n) in a timed plan), each number as ~20
characters of JSON text. The compact encoding keeps the JSON document and
replaces each of these arrays by an object::

    {"encoding": "base64", "dtype": "<f8", "shape": [N, n],
     "filter": "delta-shuffle", "compression": "zlib", "data": "eJzt..."}

``data`` is made from the array's values (IEEE 754 float64 ``<f8``, or int64
``<i8`` for ``segment``) in four exact steps:

1. ``delta``: the 64-bit patterns ``b[i, j]`` (little-endian, as unsigned
   integers) column by column, each sample as its difference from the one before,
   ``d[j, 0] = b[0, j]``, ``d[j, i] = b[i, j] - b[i-1, j]  (mod 2^64)``:
   neighbouring samples are close, so most differences have zero (or 0xff) high bytes;
2. ``shuffle``: byte ``k`` of every difference first, then byte ``k + 1``, ...;
3. zlib (level 9);
4. base64.

Decoding undoes each step (a running sum mod 2^64 undoes the differences), so
every number is the very float64 of the default file, bit for bit: ``verify``
gives the same report. Without ``filter`` the data are the plain row-major bytes.

Why inline base64 and not an ``.npz`` sidecar: the plan stays one file (copied,
moved, written atomically and checked as one; no second file to lose or to go
stale), and it is smaller: base64's 4/3 costs less than the delta filter gains
over ``np.savez_compressed`` (docs/formats.md, section 4, measured sizes).

Only version 2 files may hold encoded arrays; the default writer keeps writing
version 1 with plain lists, unchanged.
"""

from __future__ import annotations

import base64
import binascii
import copy
import math
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import PlanFileError

#: The plan format version of a compact file.
COMPACT_VERSION = 2
#: The trajectory keys written encoded (those present), and the dtype of each.
ENCODED_KEYS = {
    "time": "<f8",
    "joints": "<f8",
    "joint_velocities": "<f8",
    "base_position": "<f8",
    "base_orientation_xyzw": "<f8",
    "end_effector": "<f8",
    "segment": "<i8",
    "joint_accelerations": "<f8",
}
#: The dtypes an encoded array may have.
DTYPES = ("<f8", "<i8")
#: The filter of the writer (module docstring); decoding also reads arrays without one.
FILTER = "delta-shuffle"
#: zlib level of the writer (9: the smallest; decoding costs the same).
ZLIB_LEVEL = 9
#: Largest decoded array [bytes] (200000 samples of 64 joints, with room): a corrupt shape cannot exhaust memory.
MAX_DECODED_BYTES = 1 << 30


def shuffle(raw: bytes, width: int) -> bytes:
    """Byte-shuffle ``raw`` (values of ``width`` bytes): byte 0 of every value, then byte 1, ..."""
    return np.frombuffer(raw, dtype=np.uint8).reshape(-1, width).T.tobytes()


def unshuffle(raw: bytes, width: int) -> bytes:
    """The inverse of :func:`shuffle`."""
    return np.frombuffer(raw, dtype=np.uint8).reshape(width, -1).T.tobytes()


def _columns(array: np.ndarray) -> np.ndarray:
    """(m, N) the 64-bit patterns of an (N,) or (N, m) array, one row per column."""
    bits = np.ascontiguousarray(array).view("<u8")
    return np.ascontiguousarray(bits.reshape(array.shape[0], math.prod(array.shape[1:])).T)


def encode_array(values: Any, dtype: str) -> dict:
    """The encoded object of an array (module docstring); exact for float64 and int64 values."""
    array = np.ascontiguousarray(np.asarray(values, dtype=np.dtype(dtype)))
    columns = _columns(array)
    deltas = columns.copy()
    deltas[:, 1:] = columns[:, 1:] - columns[:, :-1]  # uint64: wraps mod 2^64
    packed = zlib.compress(shuffle(deltas.tobytes(), 8), ZLIB_LEVEL)
    return {
        "encoding": "base64",
        "dtype": dtype,
        "shape": list(array.shape),
        "filter": FILTER,
        "compression": "zlib",
        "data": base64.b64encode(packed).decode("ascii"),
    }


def _undo_filter(raw: bytes, shape: list[int], dtype: str) -> np.ndarray:
    """The array of ``delta-shuffle`` data (:func:`encode_array`, steps 1 and 2 undone)."""
    rows = shape[0]
    width = math.prod(shape[1:]) if len(shape) > 1 else 1
    deltas = np.frombuffer(unshuffle(raw, 8), dtype="<u8").reshape(width, rows)
    columns = np.cumsum(deltas, axis=1, dtype="<u8")  # the running sum mod 2^64
    return np.ascontiguousarray(columns.T).view(np.dtype(dtype)).reshape(shape)


def compact_document(doc: dict) -> dict:
    """A copy of a plan document in the compact encoding: version 2, the trajectory arrays encoded."""
    out = {key: value for key, value in doc.items() if key != "trajectory"}
    out = copy.deepcopy(out)
    out["version"] = COMPACT_VERSION
    out["trajectory"] = {
        key: encode_array(value, ENCODED_KEYS[key]) if key in ENCODED_KEYS and isinstance(value, list) else copy.deepcopy(value)
        for key, value in doc["trajectory"].items()
    }
    return out


def is_encoded(node: Any) -> bool:
    """``node`` is an encoded array object (it has ``"encoding"``)."""
    return isinstance(node, dict) and "encoding" in node


def decode_array(node: dict, key: str, path: Path) -> np.ndarray:
    """The array of an encoded object (float64; an int64 array is converted, exactly for |v| < 2^53).

    Raises:
        PlanFileError: ``key``: an unknown encoding, dtype, compression or filter; a bad shape;
            base64 that is truncated or corrupt; compressed data that is corrupt; a byte count
            that does not match the shape.
    """
    if node.get("encoding") != "base64":
        raise PlanFileError(path, f"{key}: unknown array encoding {node.get('encoding')!r} (this hdc-pin reads 'base64')")
    dtype = node.get("dtype")
    if dtype not in DTYPES:
        raise PlanFileError(path, f"{key}: unknown dtype {dtype!r} (one of {', '.join(DTYPES)})")
    shape = node.get("shape")
    if not (isinstance(shape, list) and 1 <= len(shape) <= 2 and all(type(s) is int and s >= 0 for s in shape)):
        raise PlanFileError(path, f"{key}: shape must be a list of 1 or 2 integers >= 0, got {shape!r}")
    width = np.dtype(dtype).itemsize
    size = math.prod(shape) * width
    if size > MAX_DECODED_BYTES:
        raise PlanFileError(path, f"{key}: shape {shape} would decode to {size} bytes, more than a plan file holds")
    data = node.get("data")
    if not isinstance(data, str):
        raise PlanFileError(path, f"{key}: data must be a base64 string")
    try:
        raw = base64.b64decode(data, validate=True)
    except (binascii.Error, ValueError) as e:
        raise PlanFileError(path, f"{key}: the base64 data is truncated or corrupt ({e})") from None
    compression = node.get("compression")
    if compression == "zlib":
        try:
            inflater = zlib.decompressobj()
            raw = inflater.decompress(raw, size + 1)
            complete = inflater.eof and not inflater.unconsumed_tail
        except zlib.error as e:
            raise PlanFileError(path, f"{key}: the compressed data is corrupt ({e})") from None
        if not complete:
            raise PlanFileError(path, f"{key}: the compressed data is truncated, or longer than shape {shape} needs")
    elif compression is not None:
        raise PlanFileError(path, f"{key}: unknown compression {compression!r} (this hdc-pin reads 'zlib' or none)")
    if len(raw) != size:
        raise PlanFileError(path, f"{key}: {len(raw)} bytes of data, shape {shape} of {dtype} needs {size}")
    kind = node.get("filter")
    if kind == FILTER:
        array = _undo_filter(raw, shape, dtype)
    elif kind is None:
        array = np.frombuffer(raw, dtype=np.dtype(dtype)).reshape(shape)
    else:
        raise PlanFileError(path, f"{key}: unknown filter {kind!r} (this hdc-pin reads {FILTER!r} or none)")
    return array.astype(float)
