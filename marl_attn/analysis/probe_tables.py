"""What a probe (:mod:`marl_attn.training.probe`) says, for people: its tables and its
summary line, read from the probe's result dict (``RUN_DIR/probe.json``)."""

from __future__ import annotations

from marl_attn.env.task import LDES, SITUATIONS

#: The kinds of probe states: on the advisor's own drive, off its path, with a robot near.
KINDS = ("on_path", "off_path", "near_robot")

#: The probe's rows, in order, and their names in its table.
POLICY_NAMES = {
    **{a: f"{a} alone" for a in LDES},
    "all_ldes": "seven-LDE product",
    "full_observer": "full observer",
    "full_observer_shared": "full observer, the scenario's recipe",
    "acl": "ACL (its consulted product)",
    "fusion": "max-expertness fusion",
    "random": "random driver",
}


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.0f}%"


def table(result: dict) -> list[str]:
    """Markdown rows: per policy its agreement over all states, per situation, per kind."""
    counts = result["counts"]
    cols = ["all", *[g for g in (*SITUATIONS, *KINDS) if g in counts]]
    head = ["policy", f"all ({result['states']})", *[f"{g} ({counts[g]})" for g in cols[1:]]]
    rows = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for p, shares in result["agreement"].items():
        rows.append(f"| {POLICY_NAMES[p]} | " + " | ".join(_pct(shares.get(g)) for g in cols)
                    + " |")  # fmt: skip
    cons = result.get("acl_consultations")
    if cons:
        rows.append("| ACL consultations / decision | "
                    + " | ".join("-" if cons.get(g) is None else f"{cons[g]:.2f}" for g in cols)
                    + " |")  # fmt: skip
    return rows


def turn_table(result: dict) -> list[str]:
    """Markdown rows: per policy the share of states (all; on the path, off it, a robot near)
    where the advisor turns and the policy does not, or turns the other way."""
    counts = result["counts"]
    kinds = [k for k in KINDS if k in counts]
    head = ["policy", *[f"missed turn: {g}" for g in ("all", *kinds)], "opposite turn: all"]
    rows = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for p, t in result.get("turns", {}).items():
        cells = [_pct(t["missed_turn"].get(g)) for g in ("all", *kinds)]
        rows.append(f"| {POLICY_NAMES[p]} | " + " | ".join(cells)
                    + f" | {_pct(t['opposite_turn']['all'])} |")  # fmt: skip
    return rows


def summary_line(result: dict) -> str:
    """One sentence: the agreement of the ACL, the seven-LDE product, the full observer, the
    fusion, the best single LDE and the random driver."""
    ag = result["agreement"]
    parts = []
    if "acl" in ag:
        cons = result.get("acl_consultations", {}).get("all")
        at = f" at {cons:.2f} consultations" if cons is not None else ""
        parts.append(f"ACL {_pct(ag['acl']['all'])}{at}")
    for p in ("all_ldes", "full_observer", "full_observer_shared", "fusion"):
        if p in ag:
            parts.append(f"{POLICY_NAMES[p]} {_pct(ag[p]['all'])}")
    best = max(LDES, key=lambda a: ag[a]["all"])
    parts.append(f"best single LDE {best} {_pct(ag[best]['all'])}")
    parts.append(f"random {_pct(ag['random']['all'])}")
    return (f"Probe ({result['states']} states labelled by the scripted advisor, agreement "
            f"with its action): " + ", ".join(parts) + ".")  # fmt: skip


