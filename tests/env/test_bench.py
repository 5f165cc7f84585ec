"""``marl-attn bench env`` and the growth benchmarks in numbers: one JSON line with the
world step, the phase-1 step and the phase-3 motor step, every phase on the same drive."""

from __future__ import annotations

import json

from marl_attn.experiments.bench import bench_consultations, bench_env


def test_bench_env_reports_the_three_steps_on_one_drive(capsys):
    result = bench_env(steps=60, repeats=1)  # asserts that phase 3 followed phase 1's drive
    last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert last == result
    for key in ("world_ms_per_step", "phase1_ms_per_step", "phase3_ms_per_motor_step"):
        assert result[key] > 0.0, f"{key}: {result[key]}"
    w = result["world_ms_per_step"]
    ratio = result["phase1_ms_per_step"] / w  # of the rounded times: equal to 0.2 %
    assert abs(result["phase1_over_world"] - ratio) <= 2e-3 * ratio, f"{result}"
    # the scripted advisor drives phase 1 and labels phase 3 (the paper's advisor_labels)
    assert 0.0 < result["phase1_advisor_ms_per_step"] < result["phase1_ms_per_step"]
    assert 0.0 < result["phase3_advisor_ms_per_motor_step"] < result["phase3_ms_per_motor_step"]
    assert result["phase3_consulted"] == ["lde_mn", "lde_ir"], "the paper's gist: MN, IR"


def test_bench_consultations_rise_with_the_looks():
    rows = bench_consultations(steps=40, repeats=1)["motor_step_ms_by_consultations"]
    assert list(rows) == list(range(1, 8))
    assert rows[7] > rows[1], f"7 looks a motor step cost no more than 1: {rows}"
