"""A scenario whose start has no jitter makes every greedy episode the same drive: validate
and evaluate say so in one line."""

from __future__ import annotations

from marl_attn.cli import main
from marl_attn.scenario import FIXED_START, load_scenario
from marl_attn.training.evaluation import fixed_start_note


def test_the_note_is_given_only_without_jitter():
    assert fixed_start_note(load_scenario("paper")) is None
    note = fixed_start_note(load_scenario("paper", **FIXED_START))
    assert note.startswith("robot.start.jitter is 0, so every greedy evaluation episode ")
    assert fixed_start_note(load_scenario("paper", **{**FIXED_START,
                                                      "robot.start.jitter.heading": 0.05})) is None


def test_validate_says_it_in_one_line_after_ok(tmp_path, capsys):
    fixed = tmp_path / "fixed.yaml"
    fixed.write_text("name: fixed\ntrack:\n  control_points: [[0, 0], [1, 0], [1, 1], [0, 1]]\n")
    assert main(["validate", str(fixed), "paper"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines == [f"ok: {fixed}", "ok: paper", f"note: {fixed}: robot.start.jitter is 0, so "
                     "every greedy evaluation episode starts at the same pose and drives the "
                     "same way (give robot.start.jitter for different drives)"]  # fmt: skip
