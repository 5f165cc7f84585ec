"""Agent files: arrays and a JSON header in one ``.npz``, written atomically, read checked.

The header (``meta``) names the file's ``format`` and ``version`` and whose it is: the
``agent`` id (``lde_mn``, ..., ``acl``; None for a learner saved on its own), its ``kind``
(``vision``, ``ir``, ``full_observer``, ``acl``, ...) and its ``input_size`` (the length of
the observation it reads). :func:`read_agent_file` checks all four against what the loading
agent expects, and that every floating-point array is finite; any problem is one
:class:`~marl_attn.npz_files.RunFileError` line naming the file.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from marl_attn.npz_files import RunFileError, read_npz, write_npz_atomic

OWNER = ("agent", "kind", "input_size")


def save_agent_file(path, meta: dict, arrays: dict[str, np.ndarray]) -> Path:
    """``arrays`` and the JSON ``meta`` (with its ``format``) into ``path``, atomically."""
    path = Path(path)
    meta_bytes = np.frombuffer(json.dumps(meta).encode(), np.uint8)
    write_npz_atomic(path, {**arrays, "meta": meta_bytes}, compress=False)
    return path


def read_agent_file(path, fmt: str, version: int, what: str,
                    expect: dict | None = None) -> tuple[dict[str, np.ndarray], dict]:  # fmt: skip
    """(every array, the meta) of ``what``'s file (say "a learner") at ``path``, of format
    ``fmt`` and ``version``, whose ``agent``, ``kind`` and ``input_size`` equal those in
    ``expect`` (keys left out are not checked); else a :class:`RunFileError`."""
    path = Path(path)
    entries = read_npz(path, f"{what.split(' ', 1)[-1]} file", RunFileError)
    try:
        meta = json.loads(bytes(entries.pop("meta")).decode())
    except (KeyError, ValueError, TypeError):
        raise RunFileError(f"{path}: not {what} file (no readable 'meta' header)") from None
    if not isinstance(meta, dict):
        raise RunFileError(f"{path}: not {what} file (its 'meta' header is not a JSON object)")
    found = meta.get("format")
    if isinstance(found, str) and found.startswith(fmt + "/"):  # the first format: "name/1"
        found, meta["version"] = fmt, found.split("/", 1)[1]
    if found != fmt:
        raise RunFileError(f"{path}: not {what} file (format {found!r}, not {fmt!r})")
    if str(meta.get("version")) != str(version):
        raise RunFileError(
            f"{path}: {what} file of format version {meta.get('version')}, this marl_attn reads "
            f"version {version}; train the run again"
        )
    wrong = [k for k in OWNER if expect is not None and k in expect and meta.get(k) != expect[k]]
    if wrong:
        raise RunFileError(
            f"{path}: the file of {_owner(meta)}, not of {_owner({**meta, **expect})} "
            f"({' and '.join(wrong)} {'differs' if len(wrong) == 1 else 'differ'}); put each "
            "agent's own file back"
        )
    for name, arr in entries.items():
        if arr.dtype.kind in "fc" and not np.isfinite(arr).all():
            raise RunFileError(
                f"{path}: array {name!r} holds NaN or infinite values; the file is damaged"
            )
    return entries, meta


def check_finite(path, meta: dict, keys: tuple[str, ...]) -> None:
    """A :class:`RunFileError` unless each of ``meta``'s ``keys`` is a finite number."""
    for k in keys:
        v = meta.get(k)
        if not isinstance(v, int | float) or isinstance(v, bool) or not math.isfinite(v):
            raise RunFileError(f"{path}: meta {k!r} is {v!r}, not a finite number; the file is "
                               "damaged")  # fmt: skip


def damaged(path, what: str, err: Exception) -> RunFileError:
    """The one line of an agent file whose arrays or header do not fit together."""
    if isinstance(err, RunFileError):
        return err
    text = " ".join(str(err).split())
    return RunFileError(f"{path}: damaged {what} file ({type(err).__name__}: {text})")


def _owner(meta: dict) -> str:
    agent = meta.get("agent")
    who = "no agent" if agent is None else str(agent)
    return f"{who} (kind {meta.get('kind')}, input size {meta.get('input_size')})"
