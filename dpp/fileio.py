"""Files written safely and values made JSON-friendly: the one copy of each helper every layer uses.

* :func:`to_plain` turns NumPy scalars and arrays, tuples and non-string keys into plain Python
  (optionally NaN and infinities into ``None``, for strict JSON); :func:`json_text` is the strict
  JSON text the experiment runner and the caches write; :func:`as_read_back` is a value as it comes back
  from a JSON file (tuples become lists), for comparing a setting with the one written down.
* :func:`write_atomic` writes text or bytes, :func:`torch_save_atomic` a ``torch.save`` payload (agents,
  observers), and :func:`atomic_path` hands any other writer a temporary path: the file is flushed to disk
  and renamed over ``path``, so a crash leaves the old file or the new one, never a torn one.
* :func:`arrays_sha256`: a SHA-256 of named arrays by their content (name, dtype, shape and little-endian
  bytes, in sorted name order), the same on every machine and for every way of saving them; the identity
  of a learned observer's weights and data (``torch.save`` bytes are not: they hold file names and
  storage layout).
* :func:`plain_rng_state` / :func:`restore_rng_state`: a NumPy bit generator's state with its 128-bit
  integers as strings (loadable with ``torch.load(weights_only=True)`` and JSON), and back.

Examples
--------
>>> import numpy as np
>>> to_plain({"a": np.float32(0.5), 1: (np.int64(2), np.bool_(True)), "x": np.arange(2)})
{'a': 0.5, '1': [2, True], 'x': [0, 1]}
>>> json_text({"p": float("nan"), "q": [1.0, float("inf")]})
'{\\n "p": null,\\n "q": [\\n  1.0,\\n  null\\n ]\\n}\\n'
>>> arrays_sha256({"w": np.zeros((2, 3), np.float32)}) == arrays_sha256({"w": np.zeros((2, 3), ">f4")})
True
>>> arrays_sha256({"w": np.zeros((2, 3), np.float32)}) == arrays_sha256({"w": np.zeros((3, 2), np.float32)})
False
>>> rng = np.random.default_rng(7)
>>> state = plain_rng_state(rng.bit_generator.state)
>>> isinstance(state["state"]["state"], str)
True
>>> other = np.random.default_rng(0)
>>> other.bit_generator.state = restore_rng_state(state)
>>> bool(other.random() == rng.random())
True
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
from pathlib import Path
from typing import Callable, Iterator, Mapping

import numpy as np

__all__ = ["arrays_sha256", "to_plain", "json_text", "as_read_back", "write_atomic", "torch_save_atomic", "atomic_path",
           "plain_rng_state", "restore_rng_state"]


def to_plain(obj, *, nan_as_none: bool = False, unknown: Callable[[object], object] | None = str):
    """``obj`` as plain Python containers and scalars, recursively.

    Parameters
    ----------
    obj : object
        Dicts (keys become ``str``), lists and tuples (become lists), NumPy arrays (nested lists), NumPy
        scalars (``bool``, ``int``, ``float``), and ``None``, ``bool``, ``int``, ``float``, ``str``.
    nan_as_none : bool
        NaN and infinities become ``None`` (strict JSON has no NaN).
    unknown : callable or None
        Applied to any other object (default ``str``); ``None`` raises ``TypeError`` instead.

    Raises
    ------
    TypeError
        An object of another type with ``unknown=None``.
    """
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, (int, float, np.integer, np.floating, np.bool_)):
        obj = obj.item() if isinstance(obj, np.generic) else obj
        if nan_as_none and isinstance(obj, float) and not math.isfinite(obj):
            return None
        return obj
    if isinstance(obj, dict):
        return {str(k): to_plain(v, nan_as_none=nan_as_none, unknown=unknown) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_plain(v, nan_as_none=nan_as_none, unknown=unknown) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_plain(obj.tolist(), nan_as_none=nan_as_none, unknown=unknown)
    if unknown is None:
        raise TypeError(f"not JSON serialisable: {type(obj).__name__}")
    return unknown(obj)


def json_text(obj, indent: int | None = 1) -> str:
    """Strict JSON text of ``obj`` (NaN and infinities as ``null``, NumPy values as Python), one final newline.

    Raises
    ------
    TypeError
        ``obj`` holds a value JSON cannot represent (not a container, number, string or None).
    """
    return json.dumps(to_plain(obj, nan_as_none=True, unknown=None), indent=indent, allow_nan=False) + "\n"


def as_read_back(obj):
    """``obj`` as it reads back from a JSON file (tuples as lists, keys as strings), to compare a value
    with the one written down."""
    return json.loads(json.dumps(obj))


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path beside ``path`` for a writer; on success it is flushed to disk and renamed over
    ``path`` (on an exception it is removed and ``path`` is untouched).

    The temporary name holds the process id, so two processes writing one file never share it.

    Examples
    --------
    >>> import tempfile
    >>> target = Path(tempfile.mkdtemp()) / "x.txt"
    >>> with atomic_path(target) as tmp:
    ...     _ = tmp.write_text("done")
    >>> target.read_text(), sorted(p.name for p in target.parent.iterdir())
    ('done', ['x.txt'])
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def write_atomic(path: str | os.PathLike, data: str | bytes) -> None:
    """Write ``data`` (text as UTF-8) to ``path`` through :func:`atomic_path`."""
    with atomic_path(path) as tmp:
        if isinstance(data, str):
            tmp.write_text(data, encoding="utf-8")
        else:
            tmp.write_bytes(data)


def torch_save_atomic(obj, path: str | os.PathLike) -> None:
    """``torch.save(obj)`` to ``path`` through :func:`atomic_path` (a crash never leaves a torn file).

    Parameters
    ----------
    obj : object
        What ``torch.save`` accepts (a state dict of tensors and plain containers).
    path : str or os.PathLike
        The file to (over)write.
    """
    import torch  # here, not at the top: importing the core must not load torch

    with atomic_path(path) as tmp:
        torch.save(obj, tmp)


def arrays_sha256(arrays: Mapping[str, object]) -> str:
    """SHA-256 (64 hex digits) of named arrays by content: for each name in sorted order, the name, the
    dtype (kind and size, byte order normalised to little-endian), the shape and the C-contiguous
    little-endian bytes.

    Parameters
    ----------
    arrays : mapping of str to array-like
        E.g. a network's ``state_dict`` as NumPy arrays (a torch tensor converts with ``.numpy()``).

    Returns
    -------
    str
        Equal for equal contents whatever their memory layout, byte order or file format.
    """
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.asarray(arrays[name])
        if a.dtype.byteorder == ">" or (a.dtype.byteorder == "=" and not np.little_endian):
            a = a.astype(a.dtype.newbyteorder("<"))
        a = np.ascontiguousarray(a)
        head = json.dumps([str(name), a.dtype.kind + str(a.dtype.itemsize), list(a.shape)])
        h.update(len(head).to_bytes(8, "little") + head.encode())
        h.update(a.tobytes())
    return h.hexdigest()


def plain_rng_state(state: dict) -> dict:
    """A NumPy bit-generator state (``Generator.bit_generator.state``) with its integers as strings and
    its arrays (Philox, MT19937) as lists."""

    def conv(v):
        if isinstance(v, dict):
            return plain_rng_state(v)
        if isinstance(v, np.ndarray):
            return v.tolist()
        return str(v) if isinstance(v, (int, np.integer)) else v

    return {k: conv(v) for k, v in state.items()}


def restore_rng_state(state: dict) -> dict:
    """Inverse of :func:`plain_rng_state`: a state to assign to ``Generator.bit_generator.state``."""

    def conv(v):
        if isinstance(v, dict):
            return {k: conv(x) for k, x in v.items()}
        return int(v) if isinstance(v, str) and v.lstrip("-").isdigit() else v

    return conv(state)
