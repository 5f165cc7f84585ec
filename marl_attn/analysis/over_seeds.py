"""Per policy over a variant's seeds: the numbers a sweep keeps of each run, their IQM with
95% stratified-bootstrap intervals (:mod:`marl_attn.analysis.stats`), the failure rate
pooled over seeds with its Wilson interval, and the per-seed table.

A run's numbers (:func:`policy_numbers`, from its ``summary.json``) are per policy: the
motor reward per motor step, the consultations per motor step, laps and collisions per
episode, the failed and played evaluation episodes; and the bar (the best policy that
consults all seven, :func:`marl_attn.analysis.report.bar`) and the probe's agreement.
"""

from __future__ import annotations

from marl_attn.analysis.report import POLICY_NAMES
from marl_attn.analysis.stats import failure_rate, iqm_interval

FIELDS = ("motor_reward_per_step", "consultations_per_motor_step", "laps_per_episode",
          "collisions_per_episode")  # fmt: skip
#: The policies of the per-seed table, in order (a column each, where the runs have it).
SEED_TABLE = ("acl", "full_observer", "full_observer_shared", "all_ldes", "fixed_attention",
              "random_attention", "advisor")  # fmt: skip


def policy_numbers(summary: dict) -> dict:
    """``{policy: {field: value, "failures": k, "episodes": n}, "bar": {...}, "probe":
    {policy: agreement}}`` of one run's summary (policies it did not evaluate left out)."""
    out: dict = {}
    for policy in POLICY_NAMES:
        s = summary.get(policy)
        if not isinstance(s, dict) or "motor_reward_per_step" not in s:
            continue
        row = {f: s.get(f) for f in FIELDS}
        f = s.get("failures") or {}
        row["failures"], row["episodes"] = f.get("failures"), f.get("episodes")
        out[policy] = row
    if summary.get("bar"):
        out["bar"] = dict(summary["bar"])
    probe = summary.get("probe")
    if probe:
        out["probe"] = {p: a["all"] for p, a in probe["agreement"].items()}
        cons = probe.get("acl_consultations")
        if cons:
            out["probe"]["acl_consultations"] = cons["all"]
    return out


def _pooled(rows: list[dict]) -> dict | None:
    counted = [r for r in rows if r.get("failures") is not None and r.get("episodes")]
    if not counted:
        return None
    return failure_rate(sum(r["failures"] for r in counted), sum(r["episodes"] for r in counted))


def policy_stats(runs: list[dict]) -> dict:
    """Over the finished runs of one variant (each with ``policies``): per policy the IQM
    and interval of the motor reward and the consultations, the pooled failure rate and the
    seeds counted; and the bar's motor reward and the ACL's gap to it likewise."""
    done = [r for r in runs if r.get("status") == "done" and r.get("policies")]
    out: dict = {}
    for policy in POLICY_NAMES:
        rows = [r["policies"][policy] for r in done if policy in r["policies"]]
        if not rows:
            continue
        out[policy] = {
            "motor_reward_per_step": iqm_interval(r["motor_reward_per_step"] for r in rows),
            "consultations_per_motor_step": iqm_interval(
                r["consultations_per_motor_step"] for r in rows
            ),
            "failures": _pooled(rows),
            "seeds": len(rows),
        }
    bars = [r["policies"]["bar"] for r in done if "bar" in r["policies"]]
    if bars:
        out["bar"] = {
            "motor_reward_per_step": iqm_interval(b["motor_reward_per_step"] for b in bars),
            "acl_gap": iqm_interval(b.get("acl_gap") for b in bars),
            "policies": sorted({b["policy"] for b in bars}),
            "seeds": len(bars),
        }
    return out


# -- tables --------------------------------------------------------------------------------
def _iqm_cell(st: dict | None, digits: int) -> str:
    if not st:
        return "-"
    lo, hi = st["ci95"]
    return f"{st['iqm']:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def _failure_cell(f: dict | None) -> str:
    if not f:
        return "-"
    lo, hi = f["ci95"]
    rate = 100 * f["rate"]
    return f"{f['failures']}/{f['episodes']} = {rate:.0f}% [{100 * lo:.0f}, {100 * hi:.0f}]"


def iqm_rows(stats: dict) -> list[str]:
    """Markdown rows: per policy the IQM [95% interval] over seeds of the motor reward and
    the consultations, and the failures pooled over seeds [95% Wilson interval, %]."""
    rows = [
        "| policy | seeds | motor reward / step, IQM [95% CI] | consultations / motor step, "
        "IQM [95% CI] | failed episodes, pooled [95% CI, %] |",
        "|" + " --- |" * 5,
    ]
    for policy, name in POLICY_NAMES.items():
        st = stats.get(policy)
        if not st:
            continue
        rows.append(
            f"| {name} | {st['seeds']} | {_iqm_cell(st['motor_reward_per_step'], 3)} | "
            f"{_iqm_cell(st['consultations_per_motor_step'], 2)} | "
            f"{_failure_cell(st['failures'])} |"
        )
    b = stats.get("bar")
    if b:
        who = " or ".join(POLICY_NAMES[p] for p in b["policies"])
        rows.append(f"| the bar (best of those consulting all seven: {who}) | {b['seeds']} | "
                    f"{_iqm_cell(b['motor_reward_per_step'], 3)} | 7.00 | - |")  # fmt: skip
    return rows


def bar_line(stats: dict) -> str | None:
    """The ACL's gap to the bar over seeds, as a sentence."""
    b = stats.get("bar")
    if not b or not b.get("acl_gap"):
        return None
    g = b["acl_gap"]
    lo, hi = g["ci95"]
    return (f"The ACL's motor reward is {100 * g['iqm']:.0f}% below the bar (IQM over "
            f"{g['n']} seeds, 95% CI [{100 * lo:.0f}, {100 * hi:.0f}]%; negative: above it).")


def _seed_cell(row: dict | None) -> str:
    if not row:
        return "-"
    fails = "" if row.get("failures") is None else f" ({row['failures']}/{row['episodes']})"
    return f"{row['motor_reward_per_step']:.3f}{fails}"


def seed_rows(runs: list[dict]) -> list[str]:
    """Markdown rows: per finished seed the motor reward (failed / played episodes) of each
    policy of :data:`SEED_TABLE`, the ACL's consultations, the bar and the probe's
    agreement of the ACL and the seven-LDE product."""
    done = [r for r in runs if r.get("status") == "done" and r.get("policies")]
    cols = [p for p in SEED_TABLE if any(p in r["policies"] for r in done)]
    probed = any("probe" in r["policies"] for r in done)
    head = ["seed", *[POLICY_NAMES[p] for p in cols], "ACL consultations / motor step", "bar"]
    if probed:
        head += ["probe: ACL", "probe: seven-LDE product"]
    rows = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for r in done:
        pol = r["policies"]
        acl = pol.get("acl") or {}
        cons = acl.get("consultations_per_motor_step")
        b = pol.get("bar")
        cells = [str(r["seed"]), *[_seed_cell(pol.get(p)) for p in cols],
                 "-" if cons is None else f"{cons:.2f}",
                 "-" if not b else f"{b['motor_reward_per_step']:.3f} ({b['policy']})"]  # fmt: skip
        if probed:
            pr = pol.get("probe") or {}
            cells += [f"{100 * pr[k]:.0f}%" if k in pr else "-" for k in ("acl", "all_ldes")]
        rows.append("| " + " | ".join(cells) + " |")
    return rows
