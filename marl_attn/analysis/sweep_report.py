"""The sweep's report: median and interquartile range over seeds per scenario and parameter
values, ``sweep.json`` (the index), ``sweep.md`` and Fig. 4 with a band across seeds
(``sweep_fig4.png``), every file written atomically; and per variant and policy the IQM over
seeds with its 95% interval, the pooled failure rate and the per-seed table
(:mod:`marl_attn.analysis.over_seeds`). Runs are planned and run in
:mod:`marl_attn.experiments.sweep`."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from marl_attn.analysis.over_seeds import bar_line, iqm_rows, policy_stats, seed_rows

INDEX = "sweep.json"
REPORT = "sweep.md"
FIG4 = "sweep_fig4.png"

# Headline numbers of a run: name -> (policy in summary.json, field), and the table's header.
HEADLINE = {
    "acl_consultations_per_motor_step": ("acl", "consultations_per_motor_step"),
    "acl_motor_reward_per_step": ("acl", "motor_reward_per_step"),
    "full_observer_motor_reward_per_step": ("full_observer", "motor_reward_per_step"),
    "fixed_attention_motor_reward_per_step": ("fixed_attention", "motor_reward_per_step"),
    "acl_laps_per_episode": ("acl", "laps_per_episode"),
    "acl_collisions_per_episode": ("acl", "collisions_per_episode"),
}
HEADLINE_TITLES = {
    "acl_consultations_per_motor_step": "ACL consultations / motor step",
    "acl_motor_reward_per_step": "ACL motor reward / step",
    "full_observer_motor_reward_per_step": "full observer motor reward / step",
    "fixed_attention_motor_reward_per_step": "fixed attention motor reward / step",
    "acl_laps_per_episode": "ACL laps / episode",
    "acl_collisions_per_episode": "ACL collisions / episode",
}


def median_iqr(values) -> dict | None:
    """Median and interquartile range (linear interpolation) of the values, and their count."""
    vals = [v for v in values if v is not None]
    if not vals:
        return None
    q25, med, q75 = np.percentile(np.asarray(vals, dtype=float), [25, 50, 75])
    return {"median": float(med), "q25": float(q25), "q75": float(q75), "n": len(vals)}


def _band(curves: list[list[float]]) -> dict | None:
    """Per episode of training: median and quartiles over the runs that reached it."""
    if not curves:
        return None
    arr = np.full((len(curves), max(len(c) for c in curves)), np.nan)
    for i, c in enumerate(curves):
        arr[i, : len(c)] = c
    q25, med, q75 = np.nanpercentile(arr, [25, 50, 75], axis=0)
    return {
        "median": med.tolist(),
        "q25": q25.tolist(),
        "q75": q75.tolist(),
        "runs": np.sum(~np.isnan(arr), axis=0).tolist(),
    }


def _phase3_start(runs: list[dict]) -> float | None:
    """Median episode index where phase 3 starts, over the runs."""
    starts = [r["phase"].index(3) for r in runs if 3 in (r["phase"] or [])]
    return float(np.median(starts)) if starts else None


def by_variant(runs: list[dict]) -> list[list[dict]]:
    """The runs grouped per scenario and parameter values, in plan order (a variant's seeds)."""
    by: dict[tuple, list[dict]] = {}
    for r in runs:
        by.setdefault((r["scenario"], json.dumps(r["params"], sort_keys=True)), []).append(r)
    return list(by.values())


def groups(runs: list[dict]) -> list[dict]:
    """Per scenario and parameter values (in plan order): headline stats over seeds, Fig. 4."""
    out = []
    for rs in by_variant(runs):
        scenario = rs[0]["scenario"]
        done = [r for r in rs if r["status"] == "done"]
        out.append(
            {
                "scenario": scenario,
                "params": rs[0]["params"],
                "runs": len(rs),
                "done": len(done),
                "failed": sum(r["status"] == "failed" for r in rs),
                "seeds": [r["seed"] for r in done],
                "metrics": {k: median_iqr(r["metrics"].get(k) for r in done) for k in HEADLINE},
                "fig4": _band([r["reward_per_motor_step"] for r in done]),
                "phase3_start": _phase3_start(done),
            }
        )
    return out


def counts(runs: list[dict]) -> dict:
    status = [r["status"] for r in runs]
    return {k: status.count(k) for k in ("done", "failed", "pending")} | {"runs": len(runs)}


def _refresh(index: dict) -> None:
    index["counts"] = counts(index["runs"])
    index["groups"] = groups(index["runs"])


def write_index(out: Path, index: dict) -> Path:
    """``sweep.json`` with the counts and the groups brought up to date (atomically)."""
    from marl_attn.analysis.report import _write_text

    _refresh(index)
    _write_text(out / INDEX, json.dumps(index, indent=2) + "\n")
    return out / INDEX


# -- the report ----------------------------------------------------------------------------
def _params_text(params: dict) -> str:
    return ", ".join(f"{k}={v}" for k, v in params.items()) or "-"


def _cell(stats: dict | None, digits: int = 3) -> str:
    if stats is None:
        return "-"
    return f"{stats['median']:.{digits}f} [{stats['q25']:.{digits}f}, {stats['q75']:.{digits}f}]"


def fig4_band(index: dict, path: Path) -> Path:
    """Fig. 4 across seeds: motor reward per motor step by episode of training, the median
    over seeds with the interquartile range as a band, per scenario and parameter values."""
    from marl_attn.analysis.report import _figure, _save_fig

    fig = _figure(8, 4.5)
    ax = fig.add_subplot(111)
    for i, g in enumerate(x for x in index["groups"] if x["fig4"]):
        band, colour = g["fig4"], f"C{i % 10}"
        x = np.arange(len(band["median"]))
        params = f" {_params_text(g['params'])}" if g["params"] else ""
        label = f"{g['scenario']}{params} ({g['done']} seeds)"
        ax.plot(x, band["median"], "-", color=colour, lw=1.5, label=label)
        ax.fill_between(x, band["q25"], band["q75"], color=colour, alpha=0.25, lw=0)
        if g["phase3_start"] is not None:
            ax.axvline(g["phase3_start"], color=colour, ls=":", lw=1)
    ax.set_xlabel("episode of training (dotted: phase 3 starts, median over seeds)")
    ax.set_ylabel("motor reward per motor step")
    ax.set_title("Fig. 4 across seeds: median and interquartile range")
    ax.grid(alpha=0.3)
    if ax.lines:
        ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    _save_fig(fig, path)
    return path


def _headline_rows(index: dict) -> list[str]:
    head = "| scenario | parameters | seeds done | " + " | ".join(HEADLINE_TITLES.values()) + " |"
    rows = [head, "|" + " --- |" * (len(HEADLINE) + 3)]
    for g in index["groups"]:
        cells = [_cell(g["metrics"][k], 2 if "consult" in k else 3) for k in HEADLINE]
        rows.append(
            f"| {g['scenario']} | {_params_text(g['params'])} | {g['done']}/{g['runs']} "
            f"| " + " | ".join(cells) + " |"
        )
    return rows


def _run_rows(index: dict, out: Path) -> list[str]:
    rows = [
        "| run | status | started | attempts | ACL consultations / motor step "
        "| ACL motor reward / step | report or error |",
        "|" + " --- |" * 7,
    ]
    for r in index["runs"]:
        m = r["metrics"] or {}
        cons, motor = m.get("acl_consultations_per_motor_step"), m.get("acl_motor_reward_per_step")
        if r["status"] == "done":
            where = f"[report]({os.path.relpath(Path(r['run_dir']) / 'report.md', out)})"
        else:
            where = "; ".join((r["error"] or "-").splitlines()).replace("|", "\\|")
        rows.append(
            f"| {r['name']} | {r['status']} | {r['started'] or '-'} | "
            f"{r['attempts'] or '-'} | {'-' if cons is None else f'{cons:.2f}'} | "
            f"{'-' if motor is None else f'{motor:.3f}'} | {where} |"
        )
    return rows


def variant_title(scenario: str, params: dict) -> str:
    return scenario + (f" ({_params_text(params)})" if params else "")


def _policy_sections(index: dict) -> list[str]:
    """Per variant: the IQM table, the ACL's gap to the bar, the per-seed table."""
    lines = []
    variants = by_variant(index["runs"])
    all_stats = index.get("policy_stats") or [{}] * len(variants)
    for rs, stats in zip(variants, all_stats, strict=True):
        if not stats:
            continue
        lines += [f"### {variant_title(rs[0]['scenario'], rs[0]['params'])}", "",
                  *iqm_rows(stats), ""]  # fmt: skip
        gap = bar_line(stats)
        if gap:
            lines += [gap, ""]
        lines += ["Per seed: motor reward / step (failed / evaluation episodes).", "",
                  *seed_rows(rs), ""]  # fmt: skip
    if not lines:
        return []
    return [
        "## Per policy over seeds",
        "",
        "The interquartile mean (IQM) over seeds with its 95% stratified-bootstrap interval "
        "(rliable), and the failed evaluation episodes (off the road or in a collision) "
        "pooled over seeds with their 95% Wilson interval.",
        "",
        *lines,
    ]


def _markdown(index: dict, out: Path) -> str:
    c = index["counts"]
    return "\n".join(
        [
            "# marl_attn sweep",
            "",
            f"Command: `{index['command']}`. {c['runs']} runs: {c['done']} done, {c['failed']} "
            f"failed, {c['pending']} pending{' (--quick schedules)' if index['quick'] else ''}.",
            "",
            "## Headline",
            "",
            "Per scenario and parameter values: the median [25 %, 75 %] over the seeds that "
            "finished, each run's greedy evaluation (its report.md). Rewards are per motor step, "
            "laps and collisions per evaluation episode, of the ACL unless named.",
            "",
            *_headline_rows(index),
            "",
            *_policy_sections(index),
            "## Fig. 4 across seeds",
            "",
            f"![Fig. 4 across seeds]({FIG4})",
            "",
            "## Runs",
            "",
            *_run_rows(index, out),
            "",
        ]
    )


def write_sweep_report(out, index: dict) -> dict:
    """``sweep.json``, ``sweep_fig4.png`` and ``sweep.md`` in ``out``; returns the index."""
    from marl_attn.analysis.report import _write_text

    out = Path(out)
    _refresh(index)
    index["policy_stats"] = [policy_stats(rs) for rs in by_variant(index["runs"])]
    index["figures"] = {"fig4": fig4_band(index, out / FIG4).name}
    write_index(out, index)
    _write_text(out / REPORT, _markdown(index, out))
    return index


# -- the driver ----------------------------------------------------------------------------
