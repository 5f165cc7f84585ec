"""Count tables of the attention analysis: situation -> LDE (or episode end) -> count."""

from __future__ import annotations


def merge_tables(tables: list[dict]) -> dict:
    """Sum situation -> LDE -> count tables."""
    out: dict = {}
    for t in tables:
        for sit, row in t.items():
            dst = out.setdefault(sit, {})
            for lde, n in row.items():
                dst[lde] = dst.get(lde, 0) + n
    return out
