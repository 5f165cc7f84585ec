"""``.npz`` files (agent files, demos, corrections): atomic writes and checked reads, and
:class:`RunFileError`, the one-line error of a file a user can break."""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
import zlib
from pathlib import Path

import numpy as np


class RunFileError(ValueError):
    """A file of a run (an agent file, ``state.json``, ``metrics.jsonl``, a checkpoint) that
    cannot be used: one line naming the file, what is wrong with it and what to do."""


def write_npz_atomic(path, arrays: dict[str, np.ndarray], compress: bool = True) -> Path:
    """Write ``arrays`` as an .npz (compressed unless ``compress`` is false) at ``path`` via
    a temporary file in the same directory and ``os.replace``: readers see the old file or the
    new one, never a part."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            (np.savez_compressed if compress else np.savez)(f, **arrays)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def read_npz(path: Path, kind: str, error: type[Exception]) -> dict[str, np.ndarray]:
    """Every entry of the .npz at ``path`` (no pickles); a missing or unreadable file is an
    ``error`` naming the file and ``kind`` (say, "demo file")."""
    if not path.is_file():
        raise error(f"{path}: no such {kind}")
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError, KeyError) as err:
        raise error(
            f"{path}: not a readable {kind} (truncated or not an .npz archive: {err})"
        ) from None


def meta_of(entries: dict, path: Path, kind: str, error: type[Exception]):
    """The JSON ``meta`` entry, or an ``error`` (no entry, not JSON)."""
    if "meta" not in entries:
        return None
    try:
        return json.loads(str(entries["meta"][()]))
    except (ValueError, TypeError):
        raise error(f"{path}: not a {kind} ('meta' is not JSON)") from None


def check_format(meta, path: Path, kind: str, fmt: str, version: int,
                 error: type[Exception], hint: str = "") -> None:  # fmt: skip
    """An ``error`` unless ``meta`` says format ``fmt``, version ``version`` (``hint``: what to
    do about an old version, e.g. "; record it again")."""
    if not isinstance(meta, dict) or meta.get("format") != fmt:
        raise error(f"{path}: not a {kind} (format is not {fmt!r})")
    if meta.get("version") != version:
        raise error(
            f"{path}: {kind.removesuffix(' file')} format version {meta.get('version')!r}, "
            f"this marl_attn reads version {version}{hint}"
        )


#: array kinds for :func:`check_arrays`: whole numbers, or finite real numbers
WHOLE, REAL = "iu", "iuf"


def check_arrays(entries: dict, spec: dict[str, tuple[str, int]], path: Path, kind: str,
                 error: type[Exception]) -> None:  # fmt: skip
    """An ``error`` unless each entry named in ``spec`` (``{name: (WHOLE or REAL, ndim)}``)
    is an array of that kind and number of dimensions, REAL ones finite."""
    for name, (kinds, ndim) in spec.items():
        arr = entries.get(name)
        if arr is None:
            continue  # the caller names what is missing
        if arr.dtype.kind not in kinds or arr.ndim != ndim:
            what = "whole numbers" if kinds == WHOLE else "numbers"
            raise error(f"{path}: damaged {kind}: {name!r} is not {ndim}-D {what} "
                        f"({arr.dtype}, shape {arr.shape})")  # fmt: skip
        if kinds == REAL and arr.dtype.kind == "f" and not np.isfinite(arr).all():
            raise error(f"{path}: damaged {kind}: {name!r} holds NaN or infinite values")


def check_meta(meta: dict, spec: dict[str, tuple[type, ...]], path: Path, kind: str,
               error: type[Exception]) -> None:  # fmt: skip
    """An ``error`` unless each key of ``spec`` present in ``meta`` holds one of its types
    (``int`` excludes booleans)."""
    for key, types in spec.items():
        if key not in meta:
            continue
        v = meta[key]
        if not isinstance(v, types) or (isinstance(v, bool) and bool not in types):
            names = " or ".join("null" if t is type(None) else t.__name__ for t in types)
            raise error(f"{path}: damaged {kind}: meta {key!r} is {str(v)[:40]!r}, not {names}")
