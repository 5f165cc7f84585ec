"""docs/_scripts/results_page.py: the results page written from sweep directories."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "docs" / "_scripts"))

import results_page  # noqa: E402

from marl_attn.analysis.stats import failure_rate, iqm_interval  # noqa: E402


@pytest.fixture(scope="module")
def small_sweep(quick_run, tmp_path_factory):
    """A sweep directory of two finished runs: the quick run (seed 0) and a copy of its
    summary with other numbers (seed 1), and one failed run."""
    run0, _ = quick_run
    out = tmp_path_factory.mktemp("sweep")
    summary = json.loads((run0 / "summary.json").read_text())
    summary["acl"]["motor_reward_per_step"] = -0.25
    summary["acl"]["failures"] = failure_rate(0, 1)
    (out / "paper-seed1").mkdir()
    (out / "paper-seed1" / "summary.json").write_text(json.dumps(summary))
    runs = [
        {"name": "paper-seed0", "scenario": "paper", "seed": 0, "params": {},
         "run_dir": str(run0), "status": "done"},
        {"name": "paper-seed1", "scenario": "paper", "seed": 1, "params": {},
         "run_dir": str(out / "paper-seed1"), "status": "done"},
        {"name": "paper-seed2", "scenario": "paper", "seed": 2, "params": {},
         "run_dir": str(out / "paper-seed2"), "status": "failed"},
    ]  # fmt: skip
    (out / "sweep.json").write_text(json.dumps(
        {"command": "marl-attn sweep paper --seeds 3 --quick", "quick": True, "runs": runs}))
    return out, json.loads((run0 / "summary.json").read_text())


def test_the_page_holds_the_iqm_and_pooled_failures_of_the_runs(small_sweep, tmp_path):
    out, first = small_sweep
    page = tmp_path / "results.md"
    assert results_page.main([str(out), "--out", str(page)]) == 0
    text = page.read_text()
    assert text.startswith("# Results\n") and results_page.BEGIN in text
    assert "From `marl-attn sweep paper --seeds 3 --quick` (--quick schedules): 2 of 3 runs " \
        "finished (seeds 0, 1)." in text
    acl = iqm_interval([first["acl"]["motor_reward_per_step"], -0.25])
    lo, hi = acl["ci95"]
    assert f"| ACL (learned attention) | 2 | {acl['iqm']:.3f} [{lo:.3f}, {hi:.3f}] |" in text
    k = first["acl"]["failures"]["failures"]
    pooled = failure_rate(k, 2)
    assert f"{k}/2 = {100 * pooled['rate']:.0f}% [{100 * pooled['ci95'][0]:.0f}, " \
        f"{100 * pooled['ci95'][1]:.0f}]" in text
    assert "| 1 | -0.250 (0/1) |" in text, "the per-seed row of the second run"


def test_between_its_markers_only_the_numbers_are_replaced(small_sweep, tmp_path):
    out, _ = small_sweep
    page = tmp_path / "results.md"
    page.write_text(f"# Hand-written\n\nProse.\n\n{results_page.BEGIN}\nold\n"
                    f"{results_page.END}\n\nMore prose.\n")  # fmt: skip
    assert results_page.main([str(out), "--out", str(page)]) == 0
    text = page.read_text()
    assert text.startswith("# Hand-written\n\nProse.\n\n" + results_page.BEGIN)
    assert text.endswith(results_page.END + "\n\nMore prose.\n") and "\nold\n" not in text
    assert "| ACL (learned attention) | 2 |" in text


def test_a_directory_without_a_sweep_is_one_line(tmp_path, capsys):
    assert results_page.main([str(tmp_path), "--out", str(tmp_path / "r.md")]) == 2
    err = capsys.readouterr().err
    assert err == f"results_page: {tmp_path}: not a sweep directory (no sweep.json; " \
        "marl-attn sweep writes it)\n"
