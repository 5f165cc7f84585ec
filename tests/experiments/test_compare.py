"""``marl-attn compare``: several sweeps' variants side by side (a figure and a table of the
medians over seeds), read from the sweeps' ``sweep.json`` as :mod:`marl_attn.analysis.sweep_report`
writes it; every mistake one line and exit 2."""

from __future__ import annotations

import json

import pytest

from marl_attn.analysis.sweep_report import HEADLINE, write_index
from marl_attn.cli import main
from marl_attn.experiments import compare

PNG = b"\x89PNG\r\n\x1a\n"


def _run(seed, params, cons, coll, laps, status="done"):
    metrics = {k: -0.1 for k in HEADLINE}
    metrics |= {
        "acl_consultations_per_motor_step": cons,
        "acl_collisions_per_episode": coll,
        "acl_laps_per_episode": laps,
        "acl_motor_reward_per_step": -0.1 * (seed + 1),
    }
    name = "paper-" + "-".join(f"{k}={v}" for k, v in params.items()) + f"-seed{seed}"
    return {"name": name, "scenario": "paper", "seed": seed, "params": params, "status": status,
            "metrics": metrics if status == "done" else {}, "reward_per_motor_step": [-0.1],
            "phase": [1]}  # fmt: skip


def _sweep(path, runs):
    path.mkdir(parents=True)
    write_index(path, {"format": "marl_attn.sweep/1", "command": "test", "runs": runs})
    return path


@pytest.fixture
def sweeps(tmp_path):
    p50 = {"learner.acl.penalty": 50}
    p30 = {"learner.acl.penalty": 30}
    a = _sweep(tmp_path / "a", [
        _run(0, p50, 3.0, 0.0, 2.0), _run(1, p50, 2.0, 0.2, 0.5), _run(2, p50, 4.0, 0.4, 3.0),
        _run(0, p30, 2.5, 0.6, 1.0), _run(1, p30, 9.0, 9.0, 9.0, status="failed"),
    ])  # fmt: skip
    b = _sweep(tmp_path / "b", [_run(0, {}, 3.5, 0.0, 2.5), _run(1, {}, 3.1, 0.2, 1.5)])
    return a, b


def test_each_variant_of_each_sweep_is_one_row_of_its_medians_over_finished_seeds(sweeps):
    found = compare.variants(sweeps)
    assert [v["label"] for v in found] == [
        "paper: learner.acl.penalty=50", "paper: learner.acl.penalty=30",
        "paper: the scenario as it is",
    ]  # fmt: skip
    assert [v["seeds"] for v in found] == [[0, 1, 2], [0], [0, 1]]  # the failed run left out
    rows = compare.table(found).splitlines()
    assert rows[0].startswith("| variant | seeds | ACL consultations / motor step |")
    assert rows[2] == "| paper: learner.acl.penalty=50 | 3 | 3.00 | 0.20 | 2.00 | -0.200 | -0.100 |"
    assert rows[3] == "| paper: learner.acl.penalty=30 | 1 | 2.50 | 0.60 | 1.00 | -0.100 | -0.100 |"
    assert rows[4] == "| paper: the scenario as it is | 2 | 3.30 | 0.10 | 2.00 | -0.150 | -0.100 |"


def test_the_command_prints_the_table_and_writes_the_figure_with_the_given_labels(
    sweeps, tmp_path, capsys
):  # fmt: skip
    out = tmp_path / "fig" / "frontier.png"
    argv = ["compare", *map(str, sweeps), "--label", "p50", "--label", "p30", "--label",
            "recipe", "--bar", "2.5,0.1", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "| p50 | 3 | 3.00 | 0.20 |" in text and "| recipe | 2 | 3.30 | 0.10 |" in text
    assert text.endswith(f"wrote {out}\n")
    assert out.read_bytes()[:8] == PNG and out.stat().st_size > 10_000
    assert not list(out.parent.glob("*.tmp*")), "written atomically"
    # other axes
    assert main(["compare", str(sweeps[0]), "--x", "acl_motor_reward_per_step", "--y",
                 "acl_laps_per_episode", "--out", str(tmp_path / "r.png")]) == 0  # fmt: skip
    assert (tmp_path / "r.png").read_bytes()[:8] == PNG


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--label", "only one"], "1 --label given for 3 variants (one per scenario and"),
        (["--bar", "2.5"], "--bar '2.5': expected two numbers X,Y like 2.5,0.1"),
        (["--out", "x.svg"], "the figure is a PNG file (name it .png)"),
    ],
)
def test_a_users_mistake_is_one_line_and_exit_2(sweeps, extra, message, capsys, tmp_path):
    argv = ["compare", *map(str, sweeps), *extra]
    if "--out" not in extra:
        argv += ["--out", str(tmp_path / "f.png")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("marl-attn compare: ") and message in err and err.count("\n") == 1, err


def test_a_directory_that_is_no_sweep_or_has_no_finished_run_is_one_line(tmp_path, capsys):
    assert main(["compare", str(tmp_path), "--out", str(tmp_path / "f.png")]) == 2
    err = capsys.readouterr().err
    assert err == f"marl-attn compare: {tmp_path}: not a sweep directory (no sweep.json; " \
        "marl-attn sweep writes it)\n"
    (tmp_path / "sweep.json").write_text("{not json")
    assert main(["compare", str(tmp_path), "--out", str(tmp_path / "f.png")]) == 2
    assert "sweep.json: not valid JSON (" in capsys.readouterr().err
    failed = _sweep(tmp_path / "failed", [_run(0, {}, 1, 1, 1, status="failed")])
    assert main(["compare", str(failed), "--out", str(tmp_path / "f.png")]) == 2
    assert capsys.readouterr().err == f"marl-attn compare: no finished run in {failed}\n"
    assert not (tmp_path / "f.png").exists()
    assert json.loads((failed / "sweep.json").read_text())["counts"]["failed"] == 1


def test_eleven_variants_of_one_sweep_are_drawn_with_the_bar(tmp_path):
    runs = [_run(0, {"learner.acl.penalty": p}, 2.0 + p / 100, 0.0, 1.5) for p in range(11)]
    found = compare.variants([_sweep(tmp_path / "many", runs)])
    assert len(found) == 11
    out = compare.figure(found, tmp_path / "many.png", bar=(2.5, 0.1))
    assert out.read_bytes()[:8] == PNG
