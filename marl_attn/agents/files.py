"""Agent files: arrays and a JSON header in one ``.npz``, written atomically."""

from __future__ import annotations

import json
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from marl_attn.npz_files import write_npz_atomic


def save_agent_file(path, meta: dict, arrays: dict[str, np.ndarray]) -> Path:
    """``arrays`` and the JSON ``meta`` (with its ``format``) into ``path``, atomically."""
    path = Path(path)
    meta_bytes = np.frombuffer(json.dumps(meta).encode(), np.uint8)
    write_npz_atomic(path, {**arrays, "meta": meta_bytes}, compress=False)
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
