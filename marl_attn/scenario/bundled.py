"""The scenario files shipped with the package: where they are and their names."""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from importlib.resources.abc import Traversable

BUNDLED_PACKAGE = "marl_attn.scenarios"


def bundled_dir() -> Traversable | Path:
    """The directory of the bundled scenario files.

    The installed package ``marl_attn.scenarios`` (read through :mod:`importlib.resources`, so
    it works from a wheel); in a source tree, where that package is the repository's top-level
    ``scenarios/`` directory (pyproject's package-dir) and cannot be imported, that directory.
    """
    try:
        return resources.files(BUNDLED_PACKAGE)
    except ModuleNotFoundError:
        return Path(__file__).resolve().parents[2] / "scenarios"


def bundled_scenarios() -> list[str]:
    """Names of the scenarios shipped with the package (their file names without ``.yaml``)."""
    root = bundled_dir()
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".yaml"))
