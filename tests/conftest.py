"""Fixtures shared by the test packages (tests/world, tests/env, ... mirror marl_attn/).

Helpers that tests import by name (``pinned``, ``gui_helpers``, ``world_helpers``) sit beside
this file; pyproject puts this directory on the path.
"""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def quick_run(tmp_path_factory):
    """A quick main job on the paper scenario, seed 0: (run directory, summary)."""
    from marl_attn.training.main_job import train

    out = tmp_path_factory.mktemp("runs") / "quick"
    summary = train("paper", out=out, seed=0, quick=True, progress=False)
    return out, summary
