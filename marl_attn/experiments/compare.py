"""Several sweeps side by side: every (scenario, parameter values) group of the given sweep
directories is one variant, drawn as its seeds (small marks; a cross where the seed's ACL
drove under one lap an episode) and its median (a large mark) on two headline numbers
(default: ACL consultations per motor step against collisions per episode), and printed as a
markdown table of the medians. Reads each directory's ``sweep.json`` only (the finished
runs' headline numbers, :data:`marl_attn.analysis.sweep_report.HEADLINE`); the figure is written
atomically. ``marl-attn compare`` runs it."""

from __future__ import annotations

import json
from pathlib import Path

from marl_attn.analysis.sweep_report import HEADLINE, HEADLINE_TITLES, INDEX, by_variant, median_iqr

LAPS = "acl_laps_per_episode"
TABLE = (
    "acl_consultations_per_motor_step",
    "acl_collisions_per_episode",
    LAPS,
    "acl_motor_reward_per_step",
    "full_observer_motor_reward_per_step",
)


def _read_index(directory: Path) -> dict:
    path = Path(directory) / INDEX
    if not path.is_file():
        raise ValueError(
            f"{directory}: not a sweep directory (no {INDEX}; marl-attn sweep writes it)"
        )
    try:
        index = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON ({e.msg}, line {e.lineno})") from None
    if not isinstance(index, dict) or not isinstance(index.get("runs"), list):
        raise ValueError(f"{path}: not a sweep index (no list of runs)")
    return index


def variants(directories, labels=None) -> list[dict]:
    """Every (scenario, parameter values) group of the sweeps with a finished run, in the
    order given and, inside a sweep, in its plan order: its label (``labels`` in that order,
    else the scenario and the parameter values), the sweep directory, the seeds and each
    headline number per seed (None where a run did not report it)."""
    out = []
    for d in directories:
        done = [r for r in _read_index(Path(d))["runs"] if r.get("status") == "done"]
        for runs in by_variant(done):
            params = runs[0]["params"] or {}
            name = ", ".join(f"{k}={v}" for k, v in params.items()) or "the scenario as it is"
            out.append(
                {
                    "label": f"{runs[0].get('scenario')}: {name}",
                    "sweep": str(d),
                    "seeds": [r.get("seed") for r in runs],
                    "values": {k: [r.get("metrics", {}).get(k) for r in runs] for k in HEADLINE},
                }
            )
    if not out:
        raise ValueError("no finished run in " + ", ".join(str(d) for d in directories))
    if labels:
        if len(labels) != len(out):
            raise ValueError(
                f"{len(labels)} --label given for {len(out)} variants (one per scenario and "
                f"parameter values of the sweeps, in order: "
                + "; ".join(v["label"] for v in out) + ")"
            )  # fmt: skip
        for v, label in zip(out, labels, strict=True):
            v["label"] = label
    return out


def _median(values) -> float | None:
    stats = median_iqr(values)
    return None if stats is None else stats["median"]


def table(found: list[dict]) -> str:
    """The medians over seeds of each variant, one markdown row each."""
    head = ["variant", "seeds", *(HEADLINE_TITLES[k] for k in TABLE)]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for v in found:
        cells = []
        for k in TABLE:
            m = _median(v["values"][k])
            cells.append("-" if m is None else f"{m:.3f}" if "reward" in k else f"{m:.2f}")
        lines.append(f"| {v['label']} | {len(v['seeds'])} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def figure(found: list[dict], path, x: str = TABLE[0], y: str = TABLE[1], bar=None) -> Path:
    """Each variant's seeds and median on ``x`` against ``y`` (headline keys); ``bar``
    (x, y) draws the lines of a target (e.g. 2.5 consultations, 0.1 collisions)."""
    from marl_attn.analysis.report import _figure, _save_fig

    for k in (x, y):
        if k not in HEADLINE:
            raise ValueError(f"unknown headline number {k!r}; one of: {', '.join(HEADLINE)}")
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ValueError(f"--out {path}: the figure is a PNG file (name it .png)")
    from matplotlib import colormaps

    # tall enough for the legend beside the axes: a line of 7-point text for each variant
    fig = _figure(11.0, max(5.0, 0.8 + 0.19 * len(found)))
    ax = fig.add_subplot(1, 1, 1)
    tab20 = colormaps["tab20"]
    for i, v in enumerate(found):
        col = f"C{i}" if len(found) <= 10 else tab20(i % 20)
        triples = zip(v["values"][x], v["values"][y], v["values"][LAPS], strict=True)
        pts = [(a, b, lap) for a, b, lap in triples if a is not None and b is not None]
        ok = [(a, b) for a, b, lap in pts if lap is None or lap >= 1.0]
        short = [(a, b) for a, b, lap in pts if lap is not None and lap < 1.0]
        if ok:
            ax.scatter(*zip(*ok, strict=True), s=18, color=col, alpha=0.4)
        if short:
            ax.scatter(*zip(*short, strict=True), s=30, color=col, alpha=0.6, marker="x")
        mx, my, ml = (_median(v["values"][k]) for k in (x, y, LAPS))
        if mx is not None and my is not None:
            laps = "" if ml is None else f": {ml:.2f} laps"
            shape = "osD^v"[i // 20 % 5]  # past 20 variants the colours repeat: a new shape
            ax.scatter([mx], [my], s=120, color=col, edgecolor="k", label=f"{v['label']}{laps}",
                       marker=shape, zorder=3 + len(found) - i)  # the first on top  # fmt: skip
    if bar is not None:
        bx, by = bar
        ax.axvline(bx, color="grey", ls="--", lw=1)
        ax.axhline(by, color="grey", ls="--", lw=1)
        ax.text(bx, by, f" the bar: at most {bx:g}\n and at most {by:g}", ha="left", va="bottom",
                fontsize=8, color="grey")  # fmt: skip
    ax.set_xlabel(HEADLINE_TITLES[x] + " (greedy evaluation)")
    ax.set_ylabel(HEADLINE_TITLES[y])
    ax.set_title("small marks: the seeds (x: under 1 lap), large: the medians over seeds",
                 fontsize=9)  # fmt: skip
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # beside the axes
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    _save_fig(fig, path)
    return path


def parse_bar(text: str | None):
    """``--bar X,Y`` as two numbers (None: no bar)."""
    if text is None:
        return None
    parts = text.split(",")
    try:
        bx, by = (float(p) for p in parts)
    except ValueError:
        raise ValueError(f"--bar {text!r}: expected two numbers X,Y like 2.5,0.1") from None
    return bx, by
