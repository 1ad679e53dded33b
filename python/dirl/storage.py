"""Files that must survive crashes and must not run code when loaded.

- `atomic_write(path, write)`: writes to a temporary file beside `path`, fsyncs, renames.
- Checkpoints: `torch.save` of plain tensors, numbers, strings, lists and dicts only, loaded
  with `torch.load(weights_only=True)` (no pickle of arbitrary objects), and a SHA-256 of the
  file in `<path>.sha256` checked on load (`CorruptFileError` when it does not match).
- Datasets: `.npz` (numpy, `allow_pickle=False`) with their metadata as JSON inside.
"""
from __future__ import annotations

import hashlib
import io
import json
import os
from pathlib import Path
from typing import Any, Callable

import numpy as np


class CorruptFileError(RuntimeError):
    """A checkpoint or dataset whose contents do not match its checksum or format."""


def atomic_write(path: str | os.PathLike, write: Callable[[Any], None]) -> Path:
    """Calls `write(fileobj)` on a temporary file, fsyncs it and renames it to `path`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)
    return path


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def save_checked(path: str | os.PathLike, data: bytes) -> Path:
    """Writes `data` atomically with its SHA-256 beside it."""
    path = atomic_write(path, lambda f: f.write(data))
    digest = hashlib.sha256(data).hexdigest()
    atomic_write(str(path) + ".sha256", lambda f: f.write(digest.encode()))
    return path


def verify(path: str | os.PathLike) -> None:
    """Raises CorruptFileError unless `path` matches the checksum saved beside it."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    side = Path(str(path) + ".sha256")
    if not side.is_file():
        raise CorruptFileError(f"{path}: its checksum file {side.name} is missing")
    want = side.read_text().strip()
    got = _sha256(path)
    if got != want:
        raise CorruptFileError(f"{path}: checksum mismatch (file is truncated or corrupt)")


def save_checkpoint(path: str | os.PathLike, state: dict) -> Path:
    """Saves a dict of tensors/numbers/strings/lists/dicts, atomically, with a checksum."""
    import torch

    buf = io.BytesIO()
    torch.save(state, buf)
    return save_checked(path, buf.getvalue())


def load_checkpoint(path: str | os.PathLike, map_location: Any = "cpu") -> dict:
    """Loads a checkpoint saved by `save_checkpoint`: checksum first, then weights only."""
    import torch

    verify(path)
    try:
        return torch.load(path, map_location=map_location, weights_only=True)
    except Exception as e:  # torch raises UnpicklingError for anything but plain data
        raise CorruptFileError(f"{path}: not a dirl checkpoint (refused to load: {e})") from None


def save_dataset(path: str | os.PathLike, arrays: dict[str, np.ndarray], meta: dict) -> Path:
    """Saves arrays and their metadata (JSON) to one .npz, atomically, with a checksum."""
    buf = io.BytesIO()
    meta_bytes = np.frombuffer(json.dumps(meta, sort_keys=True).encode(), dtype=np.uint8)
    np.savez(buf, __meta__=meta_bytes, **arrays)
    return save_checked(path, buf.getvalue())


def load_dataset(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], dict]:
    """Loads a dataset saved by `save_dataset` (no pickle): (arrays, metadata)."""
    verify(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files if k != "__meta__"}
            meta = json.loads(bytes(z["__meta__"]).decode())
    except (ValueError, KeyError, OSError) as e:
        raise CorruptFileError(f"{path}: not a dirl dataset ({e})") from None
    return arrays, meta
