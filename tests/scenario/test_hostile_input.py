"""Scenario input that cannot hang or crash the loader: alias bombs, deep nesting, control
characters, huge files and values, extreme physics, each one ScenarioError line in well
under a second; and a fuzz test over mutated scenario files (hypothesis)."""

from __future__ import annotations

import json
import signal
import time
from contextlib import contextmanager
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from marl_attn.cli import main as cli
from marl_attn.scenario import Scenario, ScenarioError, bundled_dir, load_scenario
from marl_attn.scenario.io import load, validate_files
from marl_attn.scenario.models import MIN_TIME_STEP
from marl_attn.scenario.yaml_lines import MAX_BYTES, MAX_DEPTH, MAX_VALUES, parse_value

REPO = Path(__file__).resolve().parents[2]
PAPER = (bundled_dir() / "paper.yaml").read_text()


@contextmanager
def within(seconds: float):
    """Fail (not hang) if the block takes longer than ``seconds``."""

    def expired(*_):
        raise TimeoutError(f"still running after {seconds} s")

    old = signal.signal(signal.SIGALRM, expired)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    t0 = time.perf_counter()
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    assert time.perf_counter() - t0 < seconds


def _problem(path: Path) -> str:
    with pytest.raises(ScenarioError) as err:
        load(path)
    assert len(err.value.problems) == 1, err.value.problems
    return err.value.problems[0]


def _bomb(levels: int = 9, width: int = 9) -> str:
    """Nine levels of ``&a [x, ...]`` and ``[*a, ...]`` (9**9 = 387 million values once
    expanded), then the paper's scenario: about 3.8 KB of YAML before it."""
    lines = ["bomb:", f"  - &a0 [{', '.join(['lol'] * width)}]"]
    for i in range(1, levels):
        lines.append(f"  - &a{i} [{', '.join([f'*a{i - 1}'] * width)}]")
    return "\n".join(lines) + "\n" + PAPER


def test_an_alias_bomb_is_refused_in_well_under_a_second(tmp_path, capsys):
    path = tmp_path / "bomb.yaml"
    path.write_text(_bomb())
    with within(1.0):
        line = _problem(path)
    assert line == (
        f"{path}:1: the aliases (*name) in bomb expand to more than {MAX_VALUES:,} values; a "
        "scenario needs a few hundred: write the repeated sections out, or fewer times"
    )
    with within(1.0):
        assert validate_files([str(path)]) == 2
    assert capsys.readouterr().out == line + "\n"


def test_a_bomb_hidden_in_merge_keys_or_an_override_is_refused(tmp_path):
    merged = _bomb().replace("bomb:\n", "bomb:\n  - {<<: {x: *a8}}\n", 1)
    merged = merged.replace("  - {<<: {x: *a8}}\n", "", 1) + "description: {<<: {x: *a8}}\n"
    path = tmp_path / "merge.yaml"
    path.write_text(merged)
    with within(1.0):
        assert "expand to more than" in _problem(path)
    big = [[list(range(9))] * 9] * 9
    big = [[big] * 9] * 9  # 9**6 values, shared as an alias bomb shares them
    with within(1.0), pytest.raises(ScenarioError) as err:
        load_scenario("paper", **{"track.control_points": big})
    assert err.value.problems == [
        f"override: track.control_points: the value nests deeper than {MAX_DEPTH} levels or "
        f"holds more than {MAX_VALUES:,} values; a field needs a few"
    ]


@pytest.mark.parametrize(
    "text, line",
    [
        ("a: " + "[" * 5000 + "]" * 5000 + "\n", 1),
        ("a: " + "{b: " * 5000 + "1" + "}" * 5000 + "\n", 1),
        ("name: x\n" + "".join("  " * i + "k:\n" for i in range(200)), 65),
        ("a: &a [*a]\n", 1),
        ("a: &a {<<: *a}\n", 1),
    ],
    ids=["5000 lists", "5000 mappings", "200 blocks", "an alias in itself", "a merge in itself"],
)
def test_deep_nesting_is_a_scenario_error_not_a_recursion_error(tmp_path, text, line):
    path = tmp_path / "deep.yaml"
    path.write_text(text)
    with within(1.0):
        problem = _problem(path)
    assert problem.startswith(f"{path}:{line}: ")
    assert f"deeper than {MAX_DEPTH} levels" in problem


def test_a_deep_set_value_is_one_line_and_exit_2(capsys):
    with pytest.raises(ScenarioError, match=f"nested deeper than {MAX_DEPTH} levels"):
        parse_value("[" * 5000)
    rc = cli(["train", "--set", "description=" + "[" * 5000, "--out", "/nonexistent/x"])
    err = capsys.readouterr().err.splitlines()
    assert rc == 2 and err == [
        f"marl-attn train: --set description (its value):1: nested deeper than {MAX_DEPTH} "
        "levels; a scenario needs a few"
    ]


@pytest.mark.parametrize("char, name", [("\x0c", "U+000C"), ("\x00", "U+0000"),
                                        ("\x1b", "U+001B")])  # fmt: skip
def test_a_control_character_even_in_a_comment_is_one_line_with_its_line(
    tmp_path, capsys, char, name
):
    lines = PAPER.splitlines(keepends=True)
    lines[2] = f"# a comment with a {char} in it\n"
    path = tmp_path / "ff.yaml"
    path.write_text("".join(lines))
    expected = (f"{path}:3: control character {name} is not allowed in YAML, even in a comment; "
                "delete it")  # fmt: skip
    assert _problem(path) == expected
    assert validate_files([str(path)]) == 2
    assert capsys.readouterr().out == expected + "\n"
    assert cli(["train", str(path), "--out", str(tmp_path / "run")]) == 2
    assert capsys.readouterr().err == expected + "\n"
    assert not (tmp_path / "run").exists()


def test_a_file_too_large_is_refused_before_it_is_read(tmp_path):
    path = tmp_path / "huge.yaml"
    path.write_text(PAPER + "# " + "x" * MAX_BYTES + "\n")
    with within(0.5):
        assert _problem(path) == (
            f"{path}: {path.stat().st_size:,} bytes, more than a scenario file may hold "
            f"({MAX_BYTES:,}); give a scenario .yaml file"
        )


@pytest.mark.parametrize(
    "value, why",
    [("2024-13-45", "month must be in 1..12"), ("9" * 5000, "Exceeds the limit (4300 digits)")],
)
def test_a_value_yaml_cannot_build_is_one_line(tmp_path, value, why):
    path = tmp_path / "v.yaml"
    path.write_text(PAPER + f"description: {value}\n")
    problem = _problem(path)
    assert problem.startswith(f"{path}: a value YAML cannot build ({why}")
    assert problem.endswith("quote it to make it text, or fix it")


def test_time_steps_that_make_a_step_unbounded_are_refused_and_in_the_schema(tmp_path):
    with pytest.raises(ScenarioError) as err:
        load_scenario("paper", **{"physics.time_step": 1e-7, "physics.drive": "dynamic"})
    assert err.value.problems == [
        f"override: physics.time_step: must be at least {MIN_TIME_STEP:g} s (got 1e-07)"
    ]
    path = tmp_path / "t.yaml"
    path.write_text(PAPER.replace("time_step: 0.004166666666666667", "time_step: 0.0001"))
    assert _problem(path).endswith("physics.time_step: must be at least 0.0005 s (got 0.0001)")
    schema = json.loads((REPO / "scenarios" / "schema.json").read_text())
    assert schema["$defs"]["Physics"]["properties"]["time_step"]["minimum"] == MIN_TIME_STEP
    sc = load_scenario("paper", **{"physics.time_step": MIN_TIME_STEP,
                                   "physics.control_period": 2.0})  # fmt: skip
    assert sc.physics.substeps == 4000, "the most physics steps a motor step can take"


def test_a_ground_raster_too_large_is_refused():
    with pytest.raises(ScenarioError) as err:
        load_scenario("paper", **{
            "track.control_points": [[0, 0], [19.5, 0], [19.5, 19.5], [0, 19.5]],
            "track.resolution": 0.0005, "track.margin": 5.0,
        })  # fmt: skip
    assert len(err.value.problems) == 1
    assert err.value.problems[0].startswith(
        "override: track.resolution: the ground raster would hold 3,533 million cells of "
        "0.0005 m, more than 200 million; raise the resolution"
    )


# -- fuzz --------------------------------------------------------------------------------
TOKENS = [
    "&a ", "*a", "*b", "&b [*a, *a, *a]", "[", "]", "{", "}", ":", ": ", "- ", "\n", "\t", "  ",
    "\x0c", "\x00", "\x85", "\ufeff", "!!python/object/apply:os.system ['true'] ", "!!binary ",
    "!!float ", "<<: *a\n", "? ", "'", '"', "#", "1e308", "-1e308", "-1", "0", ".nan", ".inf",
    "-.inf", "2024-13-45", "9" * 4400, "~", "null", "yes", "0x1F", "0o17", "1_000", "1e-9",
    "%YAML 1.1\n---\n", "---\n", "...\n", "|\n", ">-\n", "\\", "\u2028", "obstacles: ",
    "physics: {time_step: 0}", "track: ", "control_points: [[0, 0]]", "lane: 99",
]


@st.composite
def mutated(draw) -> str:
    """The paper's file with a few random edits: tokens inserted, spans deleted or doubled,
    numbers replaced."""
    text = PAPER
    for _ in range(draw(st.integers(1, 4))):
        at = draw(st.integers(0, len(text)))
        op = draw(st.sampled_from(["insert", "insert", "delete", "double", "number"]))
        if op == "insert":
            text = text[:at] + draw(st.sampled_from(TOKENS)) + text[at:]
        elif op == "delete":
            text = text[:at] + text[at + draw(st.integers(1, 80)) :]
        elif op == "double":
            text = text[:at] + text[at : at + draw(st.integers(1, 200))] + text[at:]
        else:
            number = draw(st.sampled_from(["1e-300", "1e300", "-0.0", "0", "-7", "2.5e-7",
                                           "123456789", "0.0005"]))  # fmt: skip
            end = at
            while end < len(text) and (text[end].isdigit() or text[end] in ".-e"):
                end += 1
            text = text[:at] + number + text[end:]
    return text


@settings(
    max_examples=300, deadline=1000, derandomize=True, database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)  # fmt: skip
@given(text=mutated())
def test_every_mutated_file_is_a_scenario_or_one_scenario_error_within_a_second(tmp_path, text):
    path = tmp_path / "fuzz.yaml"
    path.write_bytes(text.encode("utf-8", "surrogatepass"))
    t0 = time.perf_counter()
    try:
        out = load(path)
    except ScenarioError as err:
        assert err.problems and all(isinstance(p, str) and "\n" not in p for p in err.problems)
        assert all(p.startswith((str(path), "override")) for p in err.problems), err.problems
    else:
        assert isinstance(out, Scenario)
    assert time.perf_counter() - t0 < 1.0
