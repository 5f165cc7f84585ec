"""Agent files: arrays and a JSON header in one ``.npz``, written atomically."""

from __future__ import annotations

import json
import os
from contextlib import contextmanager
from pathlib import Path

import numpy as np


def save_npz_atomic(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """``np.savez`` to a temporary file beside ``path``, then rename it over ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def save_agent_file(path, meta: dict, arrays: dict[str, np.ndarray]) -> Path:
    """``arrays`` and the JSON ``meta`` (with its ``format``) into ``path``, atomically."""
    path = Path(path)
    save_npz_atomic(path, {**arrays, "meta": np.frombuffer(json.dumps(meta).encode(), np.uint8)})
    return path


@contextmanager
def open_agent_file(path, fmt: str, what: str):
    """Yield (the npz, its meta) of a file whose format is ``fmt``; else a clear error."""
    path = Path(path)
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(bytes(z["meta"]).decode())
        if meta.get("format") != fmt:
            raise ValueError(f"{path}: not {what} file ({meta.get('format')!r})")
        yield z, meta
