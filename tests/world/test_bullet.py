"""PyBullet's banner and ``argv[0]=`` stay out of the package's output."""

from __future__ import annotations

import subprocess
import sys

CODE = """
from marl_attn.scenario import load_scenario
from marl_attn.world.world import World
w = World(load_scenario("paper"))
w.step(0)
w.close()
print("done")
"""


def test_a_world_prints_nothing_of_pybullets_own():
    out = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True,
                         timeout=120, check=True)  # fmt: skip
    assert out.stdout == "done\n", out.stdout
    assert "pybullet build time" not in out.stderr and "argv[0]" not in out.stderr, out.stderr


def test_a_bare_pybullet_import_does_print_its_banner():
    # the silencing above is needed: PyBullet itself writes its build time to stderr
    out = subprocess.run([sys.executable, "-c", "import pybullet"], capture_output=True,
                         text=True, timeout=60, check=True)  # fmt: skip
    assert "pybullet build time" in out.stderr
