"""Demo and corrections files a user can break (cut short, edited entries, a header of the
wrong types) are one line naming the file, never a traceback; ``train --demo`` exits 2."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import marl_attn
from marl_attn.advisors.demos import DemoAdvisor, DemoError, load_demo, record_demo
from marl_attn.advisors.recordings import (
    CorrectionRecorder,
    CorrectionsError,
    ReplayCorrector,
    load_corrections,
)
from marl_attn.cli import main
from marl_attn.scenario import load_scenario


@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> Path:
    env = marl_attn.parallel_env("paper", phase=1)
    try:
        return record_demo(env, tmp_path_factory.mktemp("demo") / "d.npz", episodes=1, seed=1,
                           max_steps=5)  # fmt: skip
    finally:
        env.close()


@pytest.fixture(scope="module")
def corrections(tmp_path_factory) -> Path:
    recorder = CorrectionRecorder(lambda *a: None)
    recorder.scenario = load_scenario("paper")  # as attach() notes it
    recorder.rows = [(0, 1, 0, 2, 0.1, 0.2), (0, 3, 1, 4, 0.3, 0.4)]
    return recorder.save(tmp_path_factory.mktemp("c") / "c.npz", seeds=[1])


def _entries(path: Path) -> tuple[dict, dict]:
    with np.load(path) as z:
        entries = {k: z[k] for k in z.files}
    return entries, json.loads(str(entries.pop("meta")[()]))


def _write(path: Path, entries: dict, meta) -> Path:
    np.savez(path, **entries, meta=np.array(json.dumps(meta)))
    return path


DEMO_CASES = {
    "agents not a list": (lambda e, m: (e, {**m, "agents": 5}),
                          "damaged demo: meta 'agents' is '5', not list"),
    "seeds not integers": (lambda e, m: (e, {**m, "seeds": ["a"]}),
                           "damaged demo: meta 'agents' must be names, 'seeds' integers"),
    "header a list": (lambda e, m: (e, [1]), "not a demo file (format is not 'marl_attn.demo')"),
    "actions 0-d": (lambda e, m: ({**e, "actions": np.array(3)}, m),
                    "damaged demo: 'actions' is not 1-D whole numbers (int64, shape ())"),
    "rewards NaN": (lambda e, m: ({**e, "rewards": e["rewards"] * np.nan}, m),
                    "damaged demo: 'rewards' holds NaN or infinite values"),
    "observations of text": (lambda e, m: ({**e, "obs.lde_mn": np.array([["a"]])}, m),
                             "damaged demo: 'obs.lde_mn' is not 2-D numbers"),
    "xy of one column": (lambda e, m: ({**e, "xy": e["xy"][:, :1]}, m),
                         "damaged demo: 'xy' is not (x, y) rows"),
    "step_starts of 3-D": (lambda e, m: ({**e, "step_starts": np.zeros((2, 2, 2), int)}, m),
                           "damaged demo: 'step_starts' is not 1-D whole numbers"),
    "excursions not settings": (lambda e, m: (e, {**m, "advisor_excursions": {"x": 1}}),
                                "damaged demo: its excursions ("),
}


@pytest.mark.parametrize("case", list(DEMO_CASES))
def test_a_damaged_demo_is_one_line_naming_it(case, demo, tmp_path):
    edit, message = DEMO_CASES[case]
    path = _write(tmp_path / "bad.npz", *edit(*_entries(demo)))
    with pytest.raises(DemoError) as err:
        DemoAdvisor(path).demo.excursions()
    assert str(err.value).startswith(f"{path}: ") and message in str(err.value), str(err.value)
    assert "\n" not in str(err.value)


def test_train_from_a_demo_cut_short_is_one_line_and_exit_2(demo, tmp_path, capsys):
    cut = tmp_path / "cut.npz"
    cut.write_bytes(demo.read_bytes()[:-30])
    rc = main(["train", "--quick", "--demo", str(cut), "--out", str(tmp_path / "run"),
               "--no-progress"])  # fmt: skip
    err = capsys.readouterr().err.splitlines()
    assert rc == 2 and len(err) == 1, err
    assert err[0].startswith(f"marl-attn train: {cut}: not a readable demo file (truncated or "
                             "not an .npz archive")  # fmt: skip
    assert load_demo(demo).episodes == 1


CORRECTION_CASES = {
    "episodes not a number": (lambda e, m: (e, {**m, "episodes": "x"}),
                              "damaged corrections file: meta 'episodes' is 'x', not int"),
    "episodes and seeds disagree": (lambda e, m: (e, {**m, "episodes": 3}),
                                    "meta 'episodes' and 'seeds' disagree"),
    "seeds not a list": (lambda e, m: (e, {**m, "seeds": 5}), "meta 'seeds' is '5', not list"),
    "step of NaN": (lambda e, m: ({**e, "step": e["step"] * np.nan}, m),
                    "'step' is not 1-D whole numbers (float64"),
    "action of text": (lambda e, m: ({**e, "action": np.array(["a", "b"])}, m),
                       "'action' is not 1-D whole numbers"),
    "xy 0-d": (lambda e, m: ({**e, "xy": np.array(1.0)}, m), "'xy' is not 2-D numbers"),
    "episode out of range": (lambda e, m: ({**e, "episode": e["episode"] + 5}, m),
                             "actions or episodes out of range"),
    "no meta": (lambda e, m: (e, None), "not a corrections file (format is not"),
}


@pytest.mark.parametrize("case", list(CORRECTION_CASES))
def test_a_damaged_corrections_file_is_one_line_naming_it(case, corrections, tmp_path):
    edit, message = CORRECTION_CASES[case]
    path = _write(tmp_path / "bad.npz", *edit(*_entries(corrections)))
    for read in (load_corrections, ReplayCorrector):
        with pytest.raises(CorrectionsError) as err:
            read(path)
        assert str(err.value).startswith(f"{path}: ") and message in str(err.value), str(err.value)
        assert "\n" not in str(err.value)
    assert load_corrections(corrections)[0]["episodes"] == 1
