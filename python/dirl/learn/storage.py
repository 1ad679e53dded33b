"""Files that must survive crashes and must not run code when loaded.

- `atomic_write(path, write)`: writes to a temporary file beside `path`, fsyncs, renames.
- Checkpoints: `torch.save` of plain tensors, numbers, strings, lists and dicts only, loaded
  with `torch.load(weights_only=True)` (no pickle of arbitrary objects), and a SHA-256 of the
  file in `<path>.sha256` checked on load (`CorruptFileError` when it does not match).
- Datasets: `.npz` (numpy, `allow_pickle=False`) with their metadata as JSON inside.
- Files written by other code (the replay ring's `save(path)`): `save_file_checked`.
- Training checkpoints come in two generations (`save_generation` / `load_generation`): the
  newest and the one before it, each checkpoint naming the SHA-256 of its replay file, so a
  corrupt or torn newest generation falls back to the previous good one.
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


def recorded_digest(path: Path) -> str | None:
    """The SHA-256 saved beside `path` (`<path>.sha256`), or None when there is none."""
    side = Path(str(path) + ".sha256")
    return side.read_text().strip() if side.is_file() else None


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


def save_file_checked(path: str | os.PathLike, write_path: Callable[[str], None]) -> str:
    """`write_path(tmp)` writes a file; it is fsynced, renamed to `path` and given a SHA-256
    sidecar. Returns the digest."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        write_path(str(tmp))
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        digest = _sha256(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    atomic_write(str(path) + ".sha256", lambda f: f.write(digest.encode()))
    return digest


def _rename_checked(src: Path, dst: Path) -> None:
    for suffix in ("", ".sha256"):
        a, b = Path(str(src) + suffix), Path(str(dst) + suffix)
        if a.is_file():
            os.replace(a, b)


def _looks_complete(ck_path: Path, replay_path: Path) -> bool:
    """The checkpoint matches its checksum and names the digest in the replay file's sidecar
    (the replay file itself is not re-hashed here: that is done when resuming)."""
    try:
        ck = load_checkpoint(ck_path)
        return recorded_digest(replay_path) == ck.get("replay_sha256")
    except (CorruptFileError, OSError):
        return False


GENERATIONS = (("latest.pt", "replay.bin"), ("previous.pt", "replay.previous.bin"))
"""(checkpoint, replay file) names of the newest generation and of the one before it."""


def save_generation(folder: str | os.PathLike, state: dict, write_replay: Callable[[str], None]) -> None:
    """Moves the newest generation to `previous`, then writes the replay file and a checkpoint
    of `state` that records the replay file's digest. A crash at any point leaves at least one
    complete generation (a checkpoint whose replay file has the digest it names)."""
    folder = Path(folder)
    (new_ck, new_rb), (old_ck, old_rb) = GENERATIONS
    if _looks_complete(folder / new_ck, folder / new_rb):  # a bad newest never replaces a good previous
        _rename_checked(folder / new_rb, folder / old_rb)
        _rename_checked(folder / new_ck, folder / old_ck)
    digest = save_file_checked(folder / new_rb, write_replay)
    save_checkpoint(folder / new_ck, {**state, "replay_sha256": digest})


def load_generation(folder: str | os.PathLike, log: Callable[[str], None] = print) -> tuple[dict, Path] | None:
    """The newest complete, uncorrupted generation in `folder`: (checkpoint, its replay file),
    or None when there is none. Says (through `log`) what it skipped and why."""
    folder = Path(folder)
    replays = [folder / rb for _, rb in GENERATIONS if (folder / rb).is_file()]
    found_any = False
    for ck_name, _ in GENERATIONS:
        path = folder / ck_name
        if not path.is_file():
            continue
        found_any = True
        try:
            ck = load_checkpoint(path)
        except (CorruptFileError, OSError) as e:
            log(f"[dirl] skipping {path}: {e}")
            continue
        want = ck.get("replay_sha256")
        for rb in replays:
            if recorded_digest(rb) == want and _sha256(rb) == want:
                return ck, rb
        log(f"[dirl] skipping {path}: no replay file with the digest it names (truncated or corrupt)")
    if found_any:
        raise CorruptFileError(f"{folder}: no checkpoint generation is complete and uncorrupted")
    return None


def verify(path: str | os.PathLike) -> None:
    """Raises CorruptFileError unless `path` matches the checksum saved beside it."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    want = recorded_digest(path)
    if want is None:
        raise CorruptFileError(f"{path}: its checksum file {path.name}.sha256 is missing")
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


def load_keyed(path: str | os.PathLike, key: str) -> tuple[dict[str, np.ndarray], dict] | None:
    """`load_dataset` of a file saved with `meta["key"] == key`; None when there is none, it was
    saved with another key or it is damaged (the caller then makes it again)."""
    try:
        arrays, meta = load_dataset(path)
    except (CorruptFileError, OSError):
        return None
    return (arrays, meta) if meta.get("key") == key else None
