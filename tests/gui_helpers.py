"""Helpers of the GUI tests: a virtual X display (Xvfb), the PyBullet window on it, keys sent
with xdotool, and a child process whose printed lines are read as they come."""

from __future__ import annotations

import os
import queue
import select
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

#: [s] the most a GUI test waits for its window and its keys: PyBullet's GUI renders in
#: software under Xvfb, many times slower while the other test worker trains beside it
GUI_SECONDS = 180


def need_x_tools() -> None:
    """Skip (fail in CI) without Debian's xvfb and xdotool."""
    if shutil.which("Xvfb") and shutil.which("xdotool"):
        return
    if os.environ.get("CI"):
        pytest.fail("install Debian's xvfb and xdotool")
    pytest.skip("install Debian's xvfb and xdotool")


def start_xvfb(deadline: float) -> tuple[subprocess.Popen, str]:
    """Xvfb on a free display (it picks one and writes its number to a pipe)."""
    r, w = os.pipe()
    xvfb = subprocess.Popen(
        ["Xvfb", "-displayfd", str(w), "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
        pass_fds=(w,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    os.close(w)
    text = b""
    while not text.endswith(b"\n") and time.time() < deadline:
        ready, _, _ = select.select([r], [], [], 0.5)
        if ready:
            chunk = os.read(r, 64)
            if not chunk:
                break
            text += chunk
    os.close(r)
    assert text.strip(), "Xvfb did not report a display number"
    return xvfb, f":{text.decode().strip()}"


def lines_reader(proc: subprocess.Popen, prefix: str, parse=lambda rest: rest) -> queue.Queue:
    """A queue of ``parse(rest)`` for every line ``PREFIX rest`` the child prints."""
    q: queue.Queue = queue.Queue()

    def read():
        for line in proc.stdout:
            if line.startswith(prefix + " "):
                q.put(parse(line[len(prefix) + 1 :].split()))

    threading.Thread(target=read, daemon=True).start()
    return q


def next_items(q: queue.Queue, n: int, deadline: float) -> list:
    out = []
    while len(out) < n:
        out.append(q.get(timeout=max(0.1, deadline - time.time())))
    return out


def window(display: str, deadline: float) -> str:
    """The id of the PyBullet window ("Bullet") once it is on ``display``."""
    while time.time() < deadline:
        found = subprocess.run(
            ["xdotool", "search", "--name", "Bullet"],
            env={**os.environ, "DISPLAY": display}, capture_output=True, text=True,
        )  # fmt: skip
        if found.stdout.split():
            return found.stdout.split()[0]
        time.sleep(0.2)
    raise AssertionError("no PyBullet window ('Bullet') appeared on the virtual display")


REPO = Path(__file__).resolve().parent.parent


def gui_child(display: str, args: list[str], cwd=REPO, stderr=subprocess.DEVNULL):
    """(env, child): ``python ARGS`` on ``display`` with this checkout on its path, its
    printed lines piped as text (``stderr`` too when given ``subprocess.PIPE``)."""
    env = {**os.environ, "DISPLAY": display, "PYTHONPATH": str(REPO)}
    child = subprocess.Popen([sys.executable, *args], cwd=cwd, env=env,
                             stdout=subprocess.PIPE, stderr=stderr, text=True)  # fmt: skip
    return env, child


def xdotool(env: dict, *args: str) -> None:
    subprocess.run(["xdotool", *args], env=env, check=True)


def stop(proc: subprocess.Popen | None) -> None:
    if proc is not None and proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
