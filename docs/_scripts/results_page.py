"""The results page (docs/results.md) from sweep directories: no number on it is typed by hand.

``python docs/_scripts/results_page.py SWEEP_DIR... --out docs/results.md`` reads each
sweep's index (``sweep.json``, written by ``marl-attn sweep``) and each finished run's
``summary.json``, and writes per scenario and parameter values:

- the command and seeds of the sweep;
- per policy the interquartile mean (IQM) over seeds of the motor reward and of the
  consultations per motor step with 95% stratified-bootstrap intervals (rliable), and the
  failed evaluation episodes pooled over seeds with their 95% Wilson interval;
- the bar (the best policy that consults all seven LDEs, per seed) and the ACL's gap to it;
- the per-seed table (each policy's motor reward and failures, the ACL's consultations, the
  probe's agreement with the advisor).

When ``--out`` already holds the markers ``<!-- results: begin -->`` and
``<!-- results: end -->``, only the text between them is replaced (the page's prose stays as
written); else the whole page is written. Needs the ``sweep`` extra (rliable).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

BEGIN, END = "<!-- results: begin -->", "<!-- results: end -->"
NOTE = ("<!-- The text from here to the end marker is written by docs/_scripts/results_page.py "
        "from sweep directories; edit the prose outside the markers. -->")  # fmt: skip


def _index(directory: Path) -> dict:
    path = directory / "sweep.json"
    if not path.is_file():
        raise ValueError(f"{directory}: not a sweep directory (no sweep.json; marl-attn sweep "
                         "writes it)")  # fmt: skip
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON ({e.msg}, line {e.lineno})") from None


def _with_numbers(directory: Path, runs: list[dict]) -> list[dict]:
    """The runs, each finished one with its policies' numbers read again from its summary."""
    from marl_attn.analysis.over_seeds import policy_numbers

    out = []
    for r in runs:
        r = dict(r)
        run_dir = Path(r.get("run_dir") or directory / r["name"])
        if not run_dir.is_absolute() and not run_dir.exists():
            run_dir = directory / run_dir.name
        summary = run_dir / "summary.json"
        if r.get("status") == "done" and summary.is_file():
            r["policies"] = policy_numbers(json.loads(summary.read_text()))
        elif r.get("status") == "done":
            r["status"] = "missing"  # finished, but its directory is not here
        out.append(r)
    return out


def sections(directories) -> list[str]:
    """The generated markdown: a section per scenario and parameter values of the sweeps."""
    from marl_attn.analysis.over_seeds import bar_line, iqm_rows, policy_stats, seed_rows
    from marl_attn.analysis.sweep_report import by_variant, variant_title

    lines: list[str] = []
    for d in map(Path, directories):
        index = _index(d)
        runs = _with_numbers(d, index.get("runs", []))
        for variant in by_variant(runs):
            done = [r for r in variant if r.get("status") == "done"]
            if not done:
                continue
            stats = policy_stats(variant)
            seeds = ", ".join(str(r["seed"]) for r in done)
            quick = " (--quick schedules)" if index.get("quick") else ""
            lines += [
                f"## {variant_title(variant[0]['scenario'], variant[0]['params'])}",
                "",
                f"From `{index.get('command', 'marl-attn sweep')}`{quick}: {len(done)} of "
                f"{len(variant)} runs finished (seeds {seeds}).",
                "",
                *iqm_rows(stats),
                "",
            ]
            gap = bar_line(stats)
            if gap:
                lines += [gap, ""]
            lines += ["Per seed: motor reward / step (failed / evaluation episodes).", "",
                      *seed_rows(variant), ""]  # fmt: skip
    if not lines:
        raise ValueError("no finished run in " + ", ".join(map(str, directories)))
    return lines


def page(directories, current: str | None = None) -> str:
    """The page: ``current`` with the text between the markers replaced, or a new page."""
    body = "\n".join([BEGIN, NOTE, "", *sections(directories), END])
    if current and BEGIN in current and END in current:
        head, rest = current.split(BEGIN, 1)
        return head + body + rest.split(END, 1)[1]
    intro = [
        "# Results",
        "",
        "Each section is one scenario of a sweep (`marl-attn sweep`): per policy the "
        "interquartile mean (IQM) over seeds with its 95% stratified-bootstrap interval, the "
        "failed evaluation episodes (off the road or in a collision) pooled over seeds with "
        "their 95% Wilson interval, and the per-seed table.",
        "",
    ]
    return "\n".join(intro) + body + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweeps", nargs="+", metavar="SWEEP_DIR")
    ap.add_argument("--out", default="docs/results.md", help="the page to write")
    args = ap.parse_args(argv)
    out = Path(args.out)
    try:
        current = out.read_text() if out.is_file() else None
        text = page(args.sweeps, current)
    except (OSError, ValueError) as e:
        print(f"results_page: {e}", file=sys.stderr)
        return 2
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(out)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    sys.exit(main())
