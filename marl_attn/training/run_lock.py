"""One writer a run: an OS lock on ``RUN_DIR/lock.json``, which names the process that holds it.

The training runner and the main job (``marl-attn train``, sweeps), ``marl-attn evaluate``
and ``marl-attn plot`` (they rewrite the report and figures) and a teleoperated session
(``marl-attn teleop --join``) hold it while they write the run directory. The lock is an
exclusive ``flock`` on the file: the kernel releases it when its holder ends, however it
ends (a SIGKILL, a crash), so a lock left by a dead process never blocks anyone. The
file's content is JSON naming the holder ``{pid, host, command, since}``, for the one-line
refusal of a second writer; it is emptied on release and is only a label (a dead
holder's label stays until the next holder writes its own). The file itself is never
removed: removing a lock file lets two processes lock two different files of one name.

Within one process the lock is re-entrant (the main job holds it, its runner takes it
again). It is a process's lock, not a thread's. A forked child is not its holder (its own
``RunLock`` locks anew and is refused), but while it lives its copy of the holder's file
keeps the lock from being released.
``flock`` locks a file on a local file system; on NFS, Linux maps it to the server's
byte-range locks.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import socket
import sys
import time
from pathlib import Path

LOCK = "lock.json"

# {real path of a lock file: [fd, depth, pid]}: the locks this process holds
_HELD: dict[str, list[int]] = {}


class RunLockedError(ValueError):
    """The run directory is being written by another live process."""


def _alive(holder: dict) -> bool:
    if holder.get("host") != socket.gethostname():
        return True  # cannot tell: assume it is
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


def _label(path: Path) -> dict | None:
    """The JSON in the lock file, or None (missing, empty, not a JSON object)."""
    try:
        holder = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return holder if isinstance(holder, dict) else None


def read_lock(run_dir) -> dict | None:
    """The holder ``{pid, host, command, since}`` that ``run_dir``'s lock file names, or None
    if it names none or one that no longer runs (for display: whether a run can be written
    is decided by :meth:`RunLock.acquire` alone)."""
    holder = _label(Path(run_dir) / LOCK)
    return holder if holder is not None and _alive(holder) else None


def _command() -> str:
    """This process's command line (``marl-attn ...`` when it is the command line tool)."""
    head = sys.argv[0] if sys.argv else ""
    if head.endswith(("marl-attn", os.path.join("cli", "__main__.py"))):
        return " ".join(["marl-attn", *sys.argv[1:]])
    return " ".join([Path(sys.executable).name, *sys.argv])


def _refusal(run_dir: Path, holder: dict | None) -> str:
    if holder is None:  # locked an instant ago, its label not yet written
        who = "a process that is starting"
    else:
        host = holder.get("host")
        on = "" if host == socket.gethostname() else f" on {host}"
        who = (f"pid {holder.get('pid')}{on}, `{holder.get('command', '?')}`, since "
               f"{holder.get('since', '?')}")  # fmt: skip
    return f"{run_dir}: another process writes this run ({who}); wait for it or use another --out"


class RunLock:
    """``with RunLock(run_dir, command):`` holds ``run_dir``'s lock for this process, or
    raises :class:`RunLockedError` (one line naming the holder) if another process holds it."""

    def __init__(self, run_dir, command: str = ""):
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / LOCK
        self.command = command or _command()
        self.held = False

    def _key(self) -> str:
        return os.path.realpath(self.path)

    def acquire(self) -> RunLock:
        assert not self.held, "RunLock.acquire twice on one RunLock"
        self.run_dir.mkdir(parents=True, exist_ok=True)
        key = self._key()
        mine = _HELD.get(key)
        if mine is not None and mine[2] == os.getpid():
            mine[1] += 1
            self.held = True
            return self
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as err:
            raise RunLockedError(
                f"{self.path}: cannot open the run's lock file ({err.strerror}); it must be a "
                "file this user can write (remove what is there, or use another --out)"
            ) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            os.close(fd)
            if err.errno not in (errno.EWOULDBLOCK, errno.EACCES, errno.EAGAIN):
                raise RunLockedError(
                    f"{self.path}: cannot lock the run ({err.strerror}); use another --out"
                ) from None
            holder = None
            for _ in range(20):  # its holder writes its label right after locking
                holder = _label(self.path)
                if holder is not None and _alive(holder):
                    break
                holder = None
                time.sleep(0.005)
            raise RunLockedError(_refusal(self.run_dir, holder)) from None
        label = {"pid": os.getpid(), "host": socket.gethostname(), "command": self.command,
                 "since": time.strftime("%Y-%m-%d %H:%M:%S")}  # fmt: skip
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(label).encode(), 0)
        _HELD[key] = [fd, 1, os.getpid()]
        self.held = True
        return self

    def release(self) -> None:
        if not self.held:
            return
        self.held = False
        key = self._key()
        mine = _HELD.get(key)
        if mine is None or mine[2] != os.getpid():
            return
        mine[1] -= 1
        if mine[1] > 0:
            return
        del _HELD[key]
        fd = mine[0]
        try:
            os.ftruncate(fd, 0)  # the label goes before the lock does
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
