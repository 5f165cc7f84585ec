"""The command line's basics: --version, help for every argument, one line for a wrong folder,
progress that stays readable in a log."""

from __future__ import annotations

import argparse
import io
import subprocess
import sys

import pytest

import marl_attn
from marl_attn.cli.main import _parser, main
from marl_attn.training.progress import phase_progress


def test_version_prints_the_packages_version():
    out = subprocess.run([sys.executable, "-m", "marl_attn.cli", "--version"],
                         capture_output=True, text=True, timeout=60)  # fmt: skip
    assert out.returncode == 0
    assert out.stdout.strip() == f"marl-attn {marl_attn.__version__}"


def _arguments(parser, name="marl-attn"):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub, sp in action.choices.items():
                yield from _arguments(sp, f"{name} {sub}")
        elif action.dest != "help":
            yield name, action


def test_every_argument_of_every_command_has_help():
    missing = [f"{name} {a.dest}" for name, a in _arguments(_parser()) if not a.help]
    assert not missing, missing
    assert len(list(_arguments(_parser()))) > 40  # the walk saw every subcommand


@pytest.mark.parametrize("command", ["evaluate", "plot"])
def test_a_folder_that_is_not_a_run_is_one_line(command, tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("not a run")
    assert main([command, str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "is not a marl_attn run (no scenario.json)" in err[0]
    assert main([command, str(tmp_path / "missing")]) == 2
    assert "no such directory" in capsys.readouterr().err


class _Stats:
    def __init__(self, reward):
        self.reward = reward

    def per_step(self):
        return {"motor_reward_per_step": self.reward, "consultations_per_motor_step": 2.5}


def test_progress_in_a_log_is_a_line_every_tenth_of_a_phase():
    log = io.StringIO()
    shown, update = phase_progress({1: "phase 1 (advisor drives)", 3: "phase 3 (ACL)"}, log)
    with shown:
        for k in range(1, 31):
            update(1, k, 30, _Stats(-0.25))
        update(3, 1, 2, _Stats(-0.5))
        update(3, 2, 2, _Stats(-0.125))
    lines = log.getvalue().splitlines()
    ones = [line for line in lines if line.startswith("phase 1")]
    assert [line.split(": ")[1].split(" ")[0] for line in ones] == [
        "1/30", "4/30", "7/30", "10/30", "13/30", "16/30", "19/30", "22/30", "25/30", "28/30",
        "30/30"]  # fmt: skip
    assert "motor reward/step -0.250" in ones[0]
    assert lines[-1].startswith("phase 3 (ACL): 2/2 episodes, motor reward/step -0.125, "
                                "consultations/step 2.50, 0:00:0")  # fmt: skip
    assert all("\u2026" not in line for line in lines)  # nothing cut short
