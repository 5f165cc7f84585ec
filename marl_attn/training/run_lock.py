"""One writer a run: ``RUN_DIR/lock.json`` names the process that writes the run directory.

The training runner (``marl-attn train``, sweeps) and a teleoperated session
(``marl-attn teleop --join``) hold it while they write metrics and checkpoints. A second
writer is refused with one line naming the holder. A lock left by a process that died (its
pid no longer runs on this host) is taken over; a lock from another host is respected.
"""

from __future__ import annotations

import json
import os
import socket
import sys
import time
from pathlib import Path

LOCK = "lock.json"


class RunLockedError(ValueError):
    """The run directory is being written by another live process."""


def _alive(holder: dict) -> bool:
    if holder.get("host") != socket.gethostname():
        return True  # cannot tell: respect it
    pid = holder.get("pid")
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def read_lock(run_dir) -> dict | None:
    """The holder of ``run_dir``'s lock ({pid, host, command, since}), or None if unlocked;
    an unreadable lock file reads as a dead holder (pid 0)."""
    path = Path(run_dir) / LOCK
    try:
        holder = json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except (OSError, ValueError):
        return {"pid": 0, "host": socket.gethostname(), "command": "?", "since": "?"}
    return holder if isinstance(holder, dict) else {"pid": 0, "host": socket.gethostname()}


class RunLock:
    """``with RunLock(run_dir, command):`` holds ``run_dir``'s lock for this process."""

    def __init__(self, run_dir, command: str = ""):
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / LOCK
        self.command = command or " ".join(sys.argv)
        self.held = False

    def acquire(self) -> RunLock:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        for _ in range(3):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                holder = read_lock(self.run_dir)
                if holder is not None and _alive(holder):
                    raise RunLockedError(
                        f"{self.run_dir} is being written by process {holder.get('pid')} on "
                        f"{holder.get('host')} ({holder.get('command')}, since "
                        f"{holder.get('since')}); wait for it to end or stop it (lock file "
                        f"{self.path})"
                    ) from None
                self.path.unlink(missing_ok=True)  # its writer died
                continue
            with os.fdopen(fd, "w") as f:
                json.dump({"pid": os.getpid(), "host": socket.gethostname(),
                           "command": self.command,
                           "since": time.strftime("%Y-%m-%d %H:%M:%S")}, f)  # fmt: skip
            self.held = True
            return self
        raise RunLockedError(f"{self.run_dir}: could not take the lock {self.path}")

    def release(self) -> None:
        if self.held:
            holder = read_lock(self.run_dir)
            if holder is not None and holder.get("pid") == os.getpid():
                self.path.unlink(missing_ok=True)
            self.held = False

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
