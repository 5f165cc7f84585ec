"""The paper's figures and numbers from a run: Fig. 4, Fig. 5, attention by situation,
``report.md`` and ``summary.json`` (every file written atomically).

- Fig. 4 (``fig4_reward.png``): reward per motor step during learning, episode by episode:
  the ACL's total (motor reward + perceptual costs) and its motor reward in phase 3, against
  the full observer's greedy motor reward and its adjusted total (motor reward + 7 x the
  average punishment unit, the paper's footnote 9). The adjusted accounting flatters any
  ACL, so the motor rewards are drawn side by side too.
- Fig. 5 (``fig5_histogram.png``): the share of decisions with 1 .. 7 consultations in the
  first, middle and last tenths of phase 3.
- Attention: per situation, how often each LDE is consulted and which is the first look
  after the gist, beside the paper's three descriptions.
- The headline: per policy its failure rate (episodes ended off the road or in a collision)
  with its 95% Wilson interval, and the recipe that trained it; the bar the ACL is compared
  with (the best policy that consults all seven); the probe's summary and table
  (:mod:`marl_attn.training.probe`), when the run was probed.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from marl_attn.analysis.probe_tables import summary_line, table, turn_table
from marl_attn.analysis.tables import merge_tables
from marl_attn.env.fusion import HIST_BINS
from marl_attn.env.task import FAILURE_ENDS, LDES, SITUATIONS

PAPER = {
    "acl_consultations_per_motor_step": 2.5,
    "full_observer_consultations_per_motor_step": 7,
    "attention": {
        "free_road": "checks the middle parts (MN, MF)",
        "obstacle_near": "IR first, then the vision region on the obstacle's side",
        "curve": "the vision region on the curve's side, not IR",
    },
}
POLICY_NAMES = {
    "acl": "ACL (learned attention)",
    "full_observer": "full observer (7 consultations)",
    "full_observer_shared": "full observer, the scenario's recipe",
    "fusion": "max-expertness fusion (phase 2)",
    "advisor": "scripted advisor (the ceiling)",
    "random": "random driver",
    "fixed_attention": "fixed consultations",
    "random_attention": "random consultations, ACL's count",
    "all_ldes": "all seven LDEs, product of beliefs",
}


def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _save_fig(fig, path: Path) -> None:
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, path)


def _figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    return fig


def fig4(metrics: list[dict], evaluation: dict, path: Path) -> Path:
    """Reward per motor step during learning (see the module docstring)."""
    interventions = np.array([m.get("interventions", 0) for m in metrics])
    fig = _figure(8, 6 if interventions.any() else 4.5)
    if interventions.any():
        ax, ax2 = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    else:
        ax, ax2 = fig.add_subplot(111), None
    x = np.arange(len(metrics))
    phase = np.array([m["phase"] for m in metrics])
    motor = np.array([m["motor_reward_per_step"] for m in metrics])
    total = np.array([m["total_per_step"] for m in metrics])
    for p, colour, label in ((1, "#999999", "phase 1 (advisor)"), (2, "#bb8844", "phase 2")):
        sel = phase == p
        if sel.any():
            ax.plot(x[sel], motor[sel], "o-", color=colour, ms=3, label=f"{label}: motor")
    sel = phase == 3
    if sel.any():
        ax.plot(x[sel], total[sel], "o-", color="#1f77b4", ms=3, label="ACL: total")
        ax.plot(x[sel], motor[sel], "s--", color="#2ca02c", ms=3, label="ACL: motor")
    cal = np.flatnonzero([m.get("calibration", False) for m in metrics])
    if len(cal):
        ax.axvline(cal[0] - 0.5, color="#555555", ls="--", lw=1,
                   label="calibration: LDEs frozen, the ACL learns after each episode")  # fmt: skip
    fo = evaluation.get("full_observer")
    if fo:
        ax.axhline(
            fo["motor_reward_per_step"], color="#d62728", ls=":", label="full observer: motor"
        )
        ax.axhline(fo["adjusted_total_per_step"], color="#d62728", ls="-.",
                   label="full observer: adjusted total (footnote 9)")  # fmt: skip
    ax.set_ylabel("reward per motor step")
    ax.set_title("Fig. 4: average reward during learning")
    if ax2 is not None:
        ax2.bar(x, interventions, color="#9467bd")
        ax2.set_ylabel("corrections")
        ax2.grid(alpha=0.3)
        ax2.set_xlabel("episode of training")
    else:
        ax.set_xlabel("episode of training")
    ax.legend(fontsize=7, loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    _save_fig(fig, path)
    return path


def histogram_shares(metrics: list[dict]) -> dict[str, list[float]]:
    """Share of decisions by consultation count in the first / middle / last tenth of phase 3."""
    p3 = [m for m in metrics if m["phase"] == 3]
    if not p3:
        return {}
    n = len(p3)
    tenth = max(1, n // 10)
    mid = n // 2
    parts = {
        "first tenth": p3[:tenth],
        "middle tenth": p3[max(0, mid - tenth // 2) : max(0, mid - tenth // 2) + tenth],
        "last tenth": p3[-tenth:],
    }
    out = {}
    for name, eps in parts.items():
        h = np.sum([e["histogram"] for e in eps], axis=0).astype(float)
        out[name] = (h / max(1.0, h.sum())).tolist()
    return out


def fig5(metrics: list[dict], path: Path) -> Path:
    """Histogram of perceptual steps per decision in bins of learning progress."""
    shares = histogram_shares(metrics)
    fig = _figure(8, 4.5)
    ax = fig.add_subplot(111)
    width = 0.27
    counts = np.arange(1, HIST_BINS)
    for i, (name, share) in enumerate(shares.items()):
        ax.bar(counts + (i - 1) * width, np.asarray(share)[1:] * 100, width, label=name)
    ax.set_xticks(counts)
    ax.set_xlabel("consultations (perceptual steps) before a motor action")
    ax.set_ylabel("% of decisions")
    ax.set_title("Fig. 5: perceptual steps per decision as learning progresses")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    _save_fig(fig, path)
    return path


def attention_table(summary: dict) -> list[str]:
    """Markdown rows: per situation, consultations of each LDE per decision, the first look."""
    att, first, sits = (
        summary.get("attention", {}),
        summary.get("first_look", {}),
        summary.get("situations", {}),
    )
    head = (
        "| situation | decisions | "
        + " | ".join(x[4:].upper() for x in LDES)
        + " | first look after the gist |"
    )
    rows = [head, "|" + " --- |" * (len(LDES) + 3)]
    for sit in SITUATIONS:
        n = sits.get(sit, 0)
        if not n:
            continue
        per = [att.get(sit, {}).get(lde, 0) / n for lde in LDES]
        f = first.get(sit, {})
        top = max(f, key=f.get) if f else "-"
        share = f"{top[4:].upper()} ({f[top] / n:.0%})" if f else "none (stops at the gist)"
        rows.append(f"| {sit} | {n} | " + " | ".join(f"{v:.2f}" for v in per) + f" | {share} |")
    return rows


#: The policies that consult all seven LDEs: the candidates of the bar.
SEVEN = ("full_observer", "full_observer_shared", "all_ldes")
#: The paper's own variant of the bundled road: the reference of the departures.
PAPER_VARIANT = "paper-original"


def _previous_probe(run_dir: Path) -> dict | None:
    path = run_dir / "summary.json"
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text()).get("probe")
    except (OSError, json.JSONDecodeError):
        return None


def bar(evaluation: dict) -> dict | None:
    """The best policy that consults all seven LDEs (the full observer at its best: its own
    recipe's or the scenario's, or the seven-LDE product) by motor reward per step, which the
    ACL is compared with: ``{"policy",
    "motor_reward_per_step"}`` and how far the ACL's motor reward is below it as a share of
    the bar's magnitude (``acl_gap``: 0 as good, 0.1 10% lower, negative better; None when
    the bar is 0); None without either policy."""
    seven = [(evaluation[p]["motor_reward_per_step"], p) for p in SEVEN if evaluation.get(p)]
    if not seven:
        return None
    value, policy = max(seven)
    out = {"policy": policy, "motor_reward_per_step": value}
    if evaluation.get("acl"):
        gap = value - evaluation["acl"]["motor_reward_per_step"]
        out["acl_gap"] = gap / abs(value) if value else None
    return out


def write_report(run_dir, metrics: list[dict], evaluation: dict, meta: dict,
                 probe: dict | None = None) -> dict:  # fmt: skip
    """Figures, summary.json and report.md in ``run_dir``; returns the summary. ``probe``:
    the probe's result (None: the one already in the run's summary.json, if any)."""
    run_dir = Path(run_dir)
    if probe is None:
        probe = _previous_probe(run_dir)
    figs = {
        "fig4": str(fig4(metrics, evaluation, run_dir / "fig4_reward.png").name),
        "fig5": str(fig5(metrics, run_dir / "fig5_histogram.png").name),
    }
    if meta.get("gif"):
        figs["drive_gif"] = meta["gif"]
    acl = evaluation.get("acl", {})
    summary = {
        **{k: v for k, v in evaluation.items()},
        "paper": PAPER,
        "learning": {
            "histogram_shares": histogram_shares(metrics),
            "phase3_attention": merge_tables([m["attention"] for m in metrics if m["phase"] == 3]),
        },
        "figures": figs,
        "run": meta,
        "bar": bar(evaluation),
        "probe": probe,
    }
    _write_text(run_dir / "summary.json", json.dumps(summary, indent=2, default=float) + "\n")
    _write_text(run_dir / "report.md", _markdown(summary, acl))
    return summary


def episode_ends(s: dict) -> str:
    """How a policy's evaluation episodes ended, e.g. "3 laps, 2 off_road (obstacle_near_left
    2)": each end with its count and, for a failure, the situations it happened in."""
    parts = []
    for end, n in s.get("ends", {}).items():
        where = s.get("end_situations", {}).get(end, {})
        text = f"{n} {end or 'none'}"
        if end in FAILURE_ENDS and where:
            text += " (" + ", ".join(f"{k} {v}" for k, v in sorted(where.items())) + ")"
        parts.append(text)
    return ", ".join(parts) or "-"


def failures_text(s: dict) -> str:
    """``"3/20 (5-36%)"``: failed episodes and the 95% Wilson interval of the rate."""
    f = s.get("failures")
    if not f:
        return "-"
    lo, hi = f["ci95"]
    return f"{f['failures']}/{f['episodes']} ({100 * lo:.0f}-{100 * hi:.0f}%)"


def _bar_lines(summary: dict) -> list[str]:
    b = summary.get("bar")
    if not b:
        return []
    name = POLICY_NAMES[b["policy"]]
    text = (f"The bar (the best policy that consults all seven): {name} at "
            f"{b['motor_reward_per_step']:.3f} motor reward a step")  # fmt: skip
    if b.get("acl_gap") is not None:
        gap = b["acl_gap"]
        text += (f"; the ACL is {100 * gap:.0f}% below it" if gap > 0 else
                 f"; the ACL is {100 * -gap:.0f}% above it")  # fmt: skip
    return [text + ".", ""]


def _probe_lines(probe: dict | None) -> list[str]:
    if not probe:
        return []
    turns = turn_table(probe) if probe.get("turns") else []
    return [
        "## Probe",
        "",
        summary_line(probe),
        "",
        f"By situation and kind of state (`marl-attn probe RUN_DIR`; {probe['seconds']:.1f} s):",
        "",
        *table(probe),
        "",
        *(["Where the advisor turns (left or right): the share of the states where the policy "
           "does not turn, or turns the other way.", "", *turns, ""] if turns else []),
    ]


def _markdown(summary: dict, acl: dict) -> str:
    meta = summary["run"]
    recipes = meta.get("recipes", {})
    n = meta.get("evaluation_episodes")
    lines = [
        f"# marl_attn run: {meta.get('scenario', '')}, seed {meta.get('seed')}",
        "",
        f"Command: `{meta.get('command', '')}`. Greedy evaluation over {n} "
        f"episode{'' if n == 1 else 's'} per policy on the same seeds.",
        "",
        "## Headline",
        "",
        "| policy | failures (95% CI) | consultations / motor step | motor reward / step "
        "| total / step | laps / episode | collisions / episode | episode ends | trained by |",
        "|" + " --- |" * 9,
    ]
    for key, name in POLICY_NAMES.items():
        s = summary.get(key)
        if not s:
            continue
        total = s.get("adjusted_total_per_step", s["total_per_step"])
        lines.append(
            f"| {name} | {failures_text(s)} | {s['consultations_per_motor_step']:.2f} | "
            f"{s['motor_reward_per_step']:.3f} | {total:.3f} | {s['laps_per_episode']:.2f} | "
            f"{s['collisions_per_episode']:.2f} | {episode_ends(s)} | {recipes.get(key, '-')} |"
        )
    lines += [
        "",
        "A failure is an episode that ended off the road or in a collision; its interval is "
        "the 95% Wilson interval of the rate.",
        "",
        *_bar_lines(summary),
        "The paper: the ACL consults 2.5 LDEs per motor action against the full observer's 7, "
        "at the same level of reward. The full observer's total is adjusted by 7 x the average "
        "punishment unit (footnote 9); that accounting flatters any ACL, so compare the motor "
        "rewards, laps and collisions too.",
        "",
        "## Figures",
        "",
        f"![Fig. 4]({summary['figures']['fig4']})",
        "",
        f"![Fig. 5]({summary['figures']['fig5']})",
        "",
        *(
            [
                "The trained ACL driving (greedy; consulted regions in yellow): "
                f"![drive]({meta['gif']})",
                "",
            ]
            if meta.get("gif")
            else []
        ),
        "## Attention by situation (greedy ACL)",
        "",
        "Consultations of each LDE per decision, the gist included.",
        "",
        *attention_table(acl),
        "",
        "The paper: on a free road it checks the middle parts; with an obstacle close, IR first "
        "and then the vision region on the obstacle's side; when turning, the region on the "
        "curve's side and not IR.",
        "",
        *_probe_lines(summary.get("probe")),
        "## Departures from the paper",
        "",
        f"Measured against the paper's own variant of the road: `marl-attn train "
        f"{PAPER_VARIANT}` (scenarios/{PAPER_VARIANT}.yaml).",
        "",
        *[f"- {d}" for d in meta.get("departures", [])],
        "",
    ]
    return "\n".join(lines)
