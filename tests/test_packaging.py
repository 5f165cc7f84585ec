"""The distribution ships every subpackage (a missing one only breaks a non-editable install)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_subpackage_is_listed_in_pyproject():
    text = (ROOT / "pyproject.toml").read_text()
    listed = set(re.findall(r'"(marl_attn[\w.]*)"', text.split("[tool.setuptools]")[1]))
    found = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for p in (ROOT / "marl_attn").rglob("__init__.py")
    }
    assert found <= listed, f"add to [tool.setuptools] packages: {sorted(found - listed)}"
    assert "marl_attn.scenarios" in listed, "the bundled scenarios are package data"
