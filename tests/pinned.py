"""Scenario fields the mechanics tests pin, because the bundled scenarios' training recipe
sets them otherwise: a fixed start pose (the bundled scenarios jitter it every episode) and
the paper's gist, MN alone (the bundled scenarios consult MN then IR)."""

from marl_attn.scenario import FIXED_START  # noqa: F401 (the tests import it from here)

PAPER_GIST = {"perception.gist": "lde_mn"}


def env_kw(fields: dict) -> dict:
    """Dotted fields as ``parallel_env`` keyword overrides (``a.b`` -> ``a__b``)."""
    return {k.replace(".", "__"): v for k, v in fields.items()}


START_KW = env_kw(FIXED_START)  # for parallel_env(..., **START_KW)
GIST_KW = env_kw(PAPER_GIST)
