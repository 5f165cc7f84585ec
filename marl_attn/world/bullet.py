"""PyBullet without its chatter.

PyBullet's C code prints its build time (to standard error) when it loads and ``argv[0]=``
(to standard output) when a client connects, into every command's output. Here the module
is imported, and each client connected, with the C-level descriptors 1 and 2 sent to the
null device and C's buffers flushed before they come back; nothing else changes. Every
module of the package imports PyBullet from here.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys

_LIBC = ctypes.CDLL(None)


@contextlib.contextmanager
def quiet_c_output():
    """C's writes to file descriptors 1 and 2 go to the null device while the block runs."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (AttributeError, ValueError):  # no such stream, or a closed one
            pass
    saved = []
    try:
        saved = [os.dup(fd) for fd in (1, 2)]
    except OSError:  # a descriptor is missing: nothing to silence
        for fd in saved:
            os.close(fd)
        yield
        return
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        os.dup2(null, 2)
        yield
    finally:
        _LIBC.fflush(None)  # what PyBullet's printf left in C's buffers goes to the null device
        for fd, copy in zip((1, 2), saved, strict=True):
            os.dup2(copy, fd)
            os.close(copy)
        os.close(null)


with quiet_c_output():
    import pybullet
    from pybullet_utils import bullet_client


def connect(gui: bool = False) -> bullet_client.BulletClient:
    """A new BulletClient (DIRECT, or GUI with ``gui``), connected quietly."""
    with quiet_c_output():
        return bullet_client.BulletClient(connection_mode=pybullet.GUI if gui else pybullet.DIRECT)


__all__ = ["bullet_client", "connect", "pybullet", "quiet_c_output"]
