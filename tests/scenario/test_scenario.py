"""Scenario files: loading, the problem lines of bad files, overrides, checks and the schema."""

from __future__ import annotations

import inspect
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from marl_attn.scenario import (
    Scenario,
    ScenarioError,
    bundled_dir,
    bundled_scenarios,
    load_scenario,
)
from marl_attn.scenario.checks import check, tightest_turns, turning_radius
from marl_attn.scenario.io import load, main, parse_path, schema_text, validate_files
from marl_attn.world.epuck import AXLE, BODY_RADIUS
from marl_attn.world.track import Track, TrackSpec

REPO = Path(__file__).resolve().parents[2]
SCHEMA = REPO / "scenarios" / "schema.json"

# A small valid scenario; line 3 holds the control points, added sections start on line 4.
BASE = """\
name: test
track:
  control_points: [[0, 0], [1, 0], [1.4, 0.4], [1.4, 1.2], [1, 1.6], [0, 1.6], [-0.4, 1.2], [-0.4, 0.4]]
"""  # noqa: E501
# Two figure-eights: the road crosses itself where the centre line passes (0, 0).
FIGURE_EIGHT = """\
track:
  control_points:
    - [0.0, 0.0]
    - [1.0, 0.8]
    - [2.0, 0.0]
    - [1.0, -0.8]
    - [-1.0, 0.8]
    - [-2.0, 0.0]
    - [-1.0, -0.8]
"""


def write(tmp_path: Path, text: str, name: str = "s.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def problems(tmp_path: Path, text: str, overrides: dict | None = None) -> tuple[str, list[str]]:
    """(the file's name, the problem lines of loading it) -- loading must fail."""
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load(path, overrides or {})
    assert str(info.value) == "\n".join(info.value.problems)
    return str(path), info.value.problems


def track_of(scenario: Scenario) -> Track:
    return Track(TrackSpec.from_model(scenario.track))


# -- bundled scenarios -------------------------------------------------------------------
def test_bundled_names_include_the_shipped_scenarios():
    names = bundled_scenarios()
    assert {"paper", "winding", "crowded"} <= set(names)
    assert names == sorted(names)
    assert all((bundled_dir() / f"{n}.yaml").is_file() for n in names)


@pytest.mark.parametrize("name", bundled_scenarios())
def test_every_bundled_scenario_loads_and_passes_the_checks(name):
    scenario = load_scenario(name)
    assert isinstance(scenario, Scenario)
    assert scenario.name == name
    assert check(scenario) == []
    text = (bundled_dir() / f"{name}.yaml").read_text(encoding="utf-8")
    assert text.startswith("#"), "every scenario file starts with a comment"


def test_the_default_scenario_is_paper():
    assert inspect.signature(load_scenario).parameters["path_or_name"].default == "paper"
    assert load_scenario() == load_scenario("paper")
    assert load_scenario().name == "paper"


def test_a_bundled_scenario_loads_by_path_too():
    assert load(REPO / "scenarios" / "paper.yaml", {}) == load("paper", {})


def test_winding_is_tight_in_both_directions_with_one_static_obstacle():
    scenario = load_scenario("winding")
    track = track_of(scenario)
    inner = scenario.track.lane_width / 2
    turns = tightest_turns(scenario)
    radius = 1.0 / abs(track.curvature)
    for side, k in ((1, track.curvature > 0), (-1, track.curvature < 0)):
        limit = turns[side][0] + inner
        assert radius[k].min() >= limit
        assert radius[k].min() < 1.15 * limit, "curves close to the limit"
    # many tight curves (centre-line radius under 0.25 m), of both directions
    tight = radius < 0.25
    assert (tight & ~np.roll(tight, 1)).sum() >= 10
    assert (track.curvature[tight] > 0).any() and (track.curvature[tight] < 0).any()
    assert [ob.speed for ob in scenario.obstacles] == [0.0]
    x0, y0, x1, y1 = track.bounds
    assert max(x1 - x0, y1 - y0) < 5.0


def test_crowded_is_longer_with_moving_traffic_in_both_lanes():
    crowded, paper = load_scenario("crowded"), load_scenario("paper")
    assert track_of(crowded).length > track_of(paper).length
    obstacles = crowded.obstacles
    assert len(obstacles) >= 4
    moving = [ob for ob in obstacles if ob.speed > 0]
    assert len(moving) >= 3
    assert {ob.lane for ob in moving} == {0, 1}
    assert len({ob.speed for ob in moving}) >= 2
    # obstacles do not interact, so the ones sharing a lane share a speed
    for lane in (0, 1):
        assert len({ob.speed for ob in obstacles if ob.lane == lane}) == 1
    x0, y0, x1, y1 = track_of(crowded).bounds
    assert max(x1 - x0, y1 - y0) < 7.0


def test_an_unknown_name_lists_the_bundled_ones():
    with pytest.raises(ScenarioError) as info:
        load("papr", {})
    (line,) = info.value.problems
    assert line.startswith("papr: no such file, and no bundled scenario of that name")
    for name in ("paper", "winding", "crowded"):
        assert name in line


def test_a_missing_path_is_one_line():
    with pytest.raises(ScenarioError) as info:
        load("no/such/file.yaml", {})
    assert info.value.problems[0].startswith("no/such/file.yaml: no such file")


# -- bad values: FILE:LINE: field.path: message (got VALUE) ------------------------------
def test_unknown_top_level_key(tmp_path):
    name, lines = problems(tmp_path, BASE + "colour: red\n")
    keys = ", ".join(Scenario.model_fields)
    assert lines == [f"{name}:4: colour: unknown key; the keys here are {keys} (got 'red')"]


def test_unknown_nested_key_suggests_the_right_one(tmp_path):
    name, lines = problems(tmp_path, BASE + "camera:\n  widht: 40\n")
    assert lines == [f"{name}:5: camera.widht: unknown key; did you mean 'width'? (got 40)"]


def test_unknown_key_in_a_list_item(tmp_path):
    text = BASE + "obstacles:\n  - {arc_length: 2.0}\n  - {arc_length: 4.0, sped: 0.1}\n"
    name, lines = problems(tmp_path, text)
    assert lines == [f"{name}:6: obstacles[1].sped: unknown key; did you mean 'speed'? (got 0.1)"]


def test_wrong_type(tmp_path):
    name, lines = problems(tmp_path, BASE + "camera:\n  fov: wide\nseed: 1.5\n")
    assert lines == [
        f"{name}:5: camera.fov: must be a number [rad] (got 'wide')",
        f"{name}:6: seed: must be a whole number, not a fraction (got 1.5)",
    ]


def test_negative_lane_width(tmp_path):
    name, lines = problems(tmp_path, BASE + "  lane_width: -0.1\n")
    assert lines == [f"{name}:4: track.lane_width: must be more than 0 m (got -0.1)"]


def test_road_narrower_than_the_robot(tmp_path):
    name, lines = problems(tmp_path, BASE + "  lane_width: 0.03\n")
    (line,) = lines
    assert line.startswith(f"{name}:4: track.lane_width: ")
    assert "narrower than the robot" in line
    assert f"{2 * BODY_RADIUS:.3f} m" in line
    assert line.endswith("(got 0.03)")


def test_camera_width_zero(tmp_path):
    name, lines = problems(tmp_path, BASE + "camera:\n  height: 39\n  width: 0\n")
    assert lines == [f"{name}:6: camera.width: must be at least 6 px (got 0)"]


def test_a_bound_from_above_names_the_bound_and_unit(tmp_path):
    text = BASE + "robot:\n  motor_actions:\n    left: [9.0, 2.0]\n"
    name, lines = problems(tmp_path, text)
    assert lines == [f"{name}:6: robot.motor_actions.left[0]: must be at most 6.28 rad/s (got 9)"]


def test_control_period_not_a_whole_number_of_steps(tmp_path):
    text = BASE + "physics:\n  time_step: 0.01\n  control_period: 0.205\n"
    name, lines = problems(tmp_path, text)
    (line,) = lines
    assert line.startswith(f"{name}:6: physics.control_period: ")
    assert "not a whole number of physics steps of 0.01 s" in line
    assert "multiple of time_step" in line
    assert line.endswith("(got 0.205)")


def test_wrong_literal_and_missing_field(tmp_path):
    text = "track:\n  lane_width: 0.11\ncamera: {renderer: opengl}\n"
    name, lines = problems(tmp_path, text)
    assert lines == [
        f"{name}:1: track.control_points: missing; this field is required",
        f"{name}:3: camera.renderer: must be one of 'analytic' or 'pybullet' (got 'opengl')",
    ]


def test_too_few_control_points(tmp_path):
    name, lines = problems(tmp_path, "track:\n  control_points: [[0, 0], [1, 0]]\n")
    assert lines == [
        f"{name}:2: track.control_points: needs at least 4 items, not 2 (got [[0, 0], [1, 0]])"
    ]


def test_not_a_number(tmp_path):
    text = BASE.replace("[-0.4, 0.4]]", "[-0.4, .nan]]")
    name, lines = problems(tmp_path, text)
    assert lines == [
        f"{name}:3: track.control_points[7][1]: must be a finite number (not .inf or .nan) "
        "(got nan)"
    ]


def test_a_duplicate_key_is_reported(tmp_path):
    name, lines = problems(tmp_path, BASE + "seed: 1\nseed: 2\n")
    assert lines == [f"{name}:5: seed: duplicate key (also on line 4); keep only one"]


def test_several_problems_give_several_lines_in_file_order(tmp_path):
    text = (
        BASE
        + "  lane_width: -0.1\n"  # 4
        + "camera:\n"  # 5
        + "  width: 0\n"  # 6
        + "  renderer: opengl\n"  # 7
        + "colour: red\n"  # 8
        + "obstacles:\n"  # 9
        + "  - {arc_length: 1.0, speed: 0.5}\n"  # 10
    )
    name, lines = problems(tmp_path, text)
    assert len(lines) == 5
    assert [line.split(": ")[0] for line in lines] == [
        f"{name}:4",
        f"{name}:6",
        f"{name}:7",
        f"{name}:8",
        f"{name}:10",
    ]
    assert lines[-1] == f"{name}:10: obstacles[0].speed: must be at most 0.13 m/s (got 0.5)"


# -- geometric checks --------------------------------------------------------------------
def test_a_figure_eight_crosses_itself(tmp_path):
    name, lines = problems(tmp_path, FIGURE_EIGHT)
    assert lines, "a crossing is a problem"
    assert len(lines) <= 2
    line = lines[0]
    assert line.startswith(f"{name}:3: track.control_points[0]: the road meets another part of")
    assert "near (0.00, 0.00) m" in line
    assert line.endswith("(got [0, 0])")


def test_a_curve_too_tight_for_the_robot(tmp_path):
    # the paper's road (tightest centre-line radius 0.196 m) with gentle turning actions,
    # whose tightest turns are 0.286 m
    paper = (REPO / "scenarios" / "paper.yaml").read_text(encoding="utf-8")
    text = paper.replace(
        "  ir_noise: true\n",
        "  ir_noise: true\n  motor_actions: {left: [5.0, 6.0], right: [6.0, 5.0]}\n",
    )
    name, lines = problems(tmp_path, text)
    r = turning_radius((5.0, 6.0))
    assert r == pytest.approx(AXLE / 2 * 11.0)
    assert lines
    pattern = re.compile(
        re.escape(name) + r":(\d+): track\.control_points\[(\d+)\]: the (left|right) curve "
        r"near \(-?[\d.]+, -?[\d.]+\) m \(arc length [\d.]+ m\) has a radius of ([\d.]+) m at "
        r"the inner lane's centre, tighter than the robot's tightest \3 turn of "
        + re.escape(f"{r:.3f}")
        + r" m \(robot\.motor_actions\.\3\); .* \(got \[.*\]\)"
    )
    for line in lines:
        m = pattern.fullmatch(line)
        assert m, line
        assert int(m.group(1)) == 10 + int(m.group(2)), "the line of that control point"
        assert float(m.group(4)) < r
    assert {pattern.fullmatch(line).group(3) for line in lines} == {"left", "right"}


def test_a_curve_whose_inner_edge_folds(tmp_path):
    text = (
        "track:\n  control_points: [[0, 0], [1.5, 0], [1.5, 0.3], [1.2, 0.3], [1.2, 1], [0, 1]]\n"
    )
    name, lines = problems(tmp_path, text)
    assert any(
        "not more than the road's half width 0.110 m, so its inner edge folds" in line
        for line in lines
    )
    assert all(line.startswith(f"{name}:2: track.control_points[") for line in lines)


def test_an_obstacle_off_the_road(tmp_path):
    text = BASE + "obstacles:\n  - {arc_length: 3.0, lane: 1, offset: 0.06}\n"
    name, lines = problems(tmp_path, text)
    assert lines == [
        f"{name}:5: obstacles[0].offset: puts the obstacle's body 0.042 m beyond the road's edge "
        "(lateral +0.115 m, half width 0.110 m); on lane 1 keep offset between -0.128 and "
        "+0.018 m (got 0.06)"
    ]


def test_an_obstacle_on_a_lane_that_does_not_exist(tmp_path):
    name, lines = problems(tmp_path, BASE + "obstacles:\n  - {arc_length: 3.0, lane: 2}\n")
    assert lines == [
        f"{name}:5: obstacles[0].lane: lane 2 does not exist; the road has lanes 0..1 (got 2)"
    ]


def test_an_obstacle_on_the_robot_and_on_another_obstacle(tmp_path):
    text = BASE + (
        "obstacles:\n"  # 4
        "  - {arc_length: 0.03, lane: 0}\n"  # 5: on the robot's start
        "  - {arc_length: 2.0, lane: 1}\n"  # 6
        "  - {arc_length: 2.05, lane: 1}\n"  # 7: on obstacle 1
        "  - {arc_length: 0.03, lane: 1}\n"  # 8: beside the robot, fine
    )
    name, lines = problems(tmp_path, text)
    assert len(lines) == 2
    assert lines[0].startswith(
        f"{name}:5: obstacles[0].arc_length: the obstacle sits on the robot's start pose"
    )
    assert lines[0].endswith("(got 0.03)")
    assert f"less than {2 * BODY_RADIUS + 0.01:.3f} m" in lines[0]
    assert lines[1].startswith(
        f"{name}:7: obstacles[2].arc_length: the obstacle sits on "
        "obstacles[1]: their centres are 0.047 m apart"
    )


def test_an_arc_length_beyond_the_road_wraps_around(tmp_path):
    scenario = load(write(tmp_path, BASE), {})
    length = track_of(scenario).length
    fine = BASE + f"obstacles:\n  - {{arc_length: {length + 2.0:.4f}, lane: 0}}\n"
    assert check(load(write(tmp_path, fine), {})) == []
    # ... and wraps onto the robot's start pose
    on_robot = BASE + f"obstacles:\n  - {{arc_length: {length + 0.01:.4f}, lane: 0}}\n"
    _, lines = problems(tmp_path, on_robot)
    assert len(lines) == 1 and "sits on the robot's start pose" in lines[0]


def test_turning_radius_formula():
    assert turning_radius((2.5, 5.5)) == pytest.approx(0.026 * 8 / 3)
    assert turning_radius((3.0, -3.0)) == 0.0
    assert math.isinf(turning_radius((4.2, 4.2)))
    turns = tightest_turns(load_scenario("paper"))
    assert turns[1] == (pytest.approx(0.026 * 8 / 3), "left")
    assert turns[-1] == (pytest.approx(0.026 * 8 / 3), "right")


# -- overrides ---------------------------------------------------------------------------
def test_overrides_set_fields_before_validation():
    scenario = load("paper", {"camera.renderer": "pybullet", "physics.drive": "dynamic"})
    assert scenario.camera.renderer == "pybullet"
    assert scenario.physics.drive == "dynamic"
    assert scenario.camera.width == 52, "the rest of the section stays"
    scenario = load_scenario("paper", **{"obstacles[1].speed": 0.05, "seed": 7})
    assert scenario.obstacles[1].speed == 0.05 and scenario.seed == 7
    assert load("paper", {"obstacles.0.lane": 1}).obstacles[0].lane == 1
    assert load("paper", {"camera": {"tilt": 0.4}}).camera.width == 52, "a dict merges"


def test_bad_overrides_are_problem_lines():
    with pytest.raises(ScenarioError) as info:
        load(
            "paper",
            {
                "camera.rendrer": "pybullet",
                "camera.renderer": "opengl",
                "camra.width": 40,
                "obstacles[5].speed": 0.1,
                "a..b": 1,
            },
        )
    lines = info.value.problems
    assert lines == [
        "override: obstacles[5].speed: obstacles[5] does not exist (obstacles has 2 items); "
        "add it to the file first (got 0.1)",
        "override: a..b: not a dotted field path like camera.renderer or obstacles[0].speed "
        "(got 1)",
        "override: camera.renderer: must be one of 'analytic' or 'pybullet' (got 'opengl')",
        "override: camera.rendrer: unknown key; did you mean 'renderer'? (got 'pybullet')",
        "override: camra: unknown key; did you mean 'camera'? (got {width: 40})",
    ]


def test_an_override_that_breaks_the_geometry_is_reported(tmp_path):
    _, lines = problems(tmp_path, BASE, {"obstacles": [{"arc_length": 0.0}]})
    assert len(lines) == 1
    assert lines[0].startswith("override: obstacles[0].arc_length: the obstacle sits on")


def test_parse_path():
    assert parse_path("camera.renderer") == ("camera", "renderer")
    assert parse_path("obstacles[0].speed") == ("obstacles", 0, "speed")
    assert parse_path("obstacles.0.speed") == ("obstacles", 0, "speed")
    assert parse_path("a..b") is None and parse_path("a b") is None


# -- validate_files ----------------------------------------------------------------------
def test_validate_files_ok(tmp_path, capsys):
    path = write(tmp_path, BASE)
    assert validate_files([str(path), "paper"]) == 0
    assert capsys.readouterr().out.splitlines() == [f"ok: {path}", "ok: paper"]


def test_validate_files_prints_every_problem_and_never_raises(tmp_path, capsys):
    good = write(tmp_path, BASE, "good.yaml")
    bad = write(tmp_path, BASE + "colour: red\n  lane_width: 1\n", "syntax.yaml")
    typo = write(tmp_path, BASE + "camera: {width: 0}\nseed: -1\n", "typo.yaml")
    empty = write(tmp_path, "# nothing\n", "empty.yaml")
    top_list = write(tmp_path, "- track\n- robot\n", "list.yaml")
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(b"\xff\xfe\x00bad")
    missing = tmp_path / "missing.yaml"
    paths = [str(p) for p in (good, bad, typo, empty, top_list, binary, missing, tmp_path)]
    assert validate_files(paths) == 2
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"ok: {good}"
    assert out[1].startswith(f"{bad}:5: YAML syntax error: ")
    assert out[2:4] == [
        f"{typo}:4: camera.width: must be at least 6 px (got 0)",
        f"{typo}:5: seed: must be at least 0 (got -1)",
    ]
    assert out[4] == f"{empty}:1: the file is empty; a scenario needs at least track.control_points"
    assert out[5].startswith(f"{top_list}:1: the top level must be a mapping of sections")
    assert out[6].startswith(f"{binary}: not a UTF-8 text file")
    assert out[7].startswith(f"{missing}: no such file")
    assert out[8] == f"{tmp_path}: is a directory; give a scenario .yaml file"
    assert len(out) == 9
    assert all("Traceback" not in line for line in out)


def test_validate_files_without_files(capsys):
    assert validate_files([]) == 2
    assert "no scenario files given" in capsys.readouterr().out


# -- models are frozen -------------------------------------------------------------------
def test_models_are_frozen():
    scenario = load_scenario("paper")
    with pytest.raises(ValidationError):
        scenario.seed = 3
    with pytest.raises(ValidationError):
        scenario.camera.width = 10
    with pytest.raises(ValidationError):
        scenario.obstacles[0].speed = 0.1
    assert load_scenario("paper").seed == 0


# -- the JSON Schema ---------------------------------------------------------------------
def test_the_committed_schema_is_up_to_date():
    assert SCHEMA.is_file(), "regenerate: python -m marl_attn.scenario --schema " + str(SCHEMA)
    assert SCHEMA.read_text(encoding="utf-8") == schema_text(), (
        "scenarios/schema.json is out of date with the models in marl_attn/scenario/models.py; "
        "regenerate it with: python -m marl_attn.scenario --schema scenarios/schema.json"
    )
    schema = json.loads(SCHEMA.read_text(encoding="utf-8"))
    assert schema["additionalProperties"] is False
    assert "track" in schema["required"]


def test_main_writes_the_schema_and_validates(tmp_path, capsys):
    out = tmp_path / "schema.json"
    assert main(["--schema", str(out)]) == 0
    assert out.read_text(encoding="utf-8") == schema_text()
    assert schema_text().endswith("}\n")
    assert main(["paper", "winding"]) == 0
    assert capsys.readouterr().out.splitlines()[-2:] == ["ok: paper", "ok: winding"]


def test_a_gist_of_several_ldes_and_its_errors(tmp_path):
    sc = load(write(tmp_path, BASE + "perception:\n  gist: [lde_mn, lde_ir]\n"), {})
    assert sc.perception.gist_ldes == ("lde_mn", "lde_ir")
    assert load(write(tmp_path, BASE), {}).perception.gist_ldes == ("lde_mn",)
    none = load(write(tmp_path, BASE + "perception:\n  gist: null\n"), {})
    assert none.perception.gist_ldes == ()
    name, lines = problems(tmp_path, BASE + "perception:\n  gist: [lde_mn, lde_ir, lde_mn]\n")
    assert lines == [
        f"{name}:5: perception.gist: lde_mn given more than once "
        "(got ['lde_mn', 'lde_ir', 'lde_mn'])"
    ]
    name, lines = problems(tmp_path, BASE + "perception:\n  gist: []\n")
    assert lines == [
        f"{name}:5: perception.gist: an empty list: give at least one LDE, or null for no gist "
        "(got [])"
    ]
    # a value that fits neither form: one line, from the form it came closest to
    name, lines = problems(tmp_path, BASE + "perception:\n  gist: [lde_mn, lde_xx]\n")
    choices = "'lde_mn', 'lde_ln', 'lde_rn', 'lde_mf', 'lde_lf', 'lde_rf' or 'lde_ir'"
    assert lines == [f"{name}:5: perception.gist[1]: must be one of {choices} (got 'lde_xx')"]
    name, lines = problems(tmp_path, BASE + "perception:\n  gist: 3\n")
    assert lines == [f"{name}:5: perception.gist: must be one of {choices} (got 3)"]


def test_an_obstacle_within_the_start_jitter_is_on_the_robot(tmp_path):
    obstacle = "obstacles:\n  - {arc_length: 0.5, lane: 0}\n"
    jitter = "robot:\n  start: {jitter: {arc_length: %s}}\n"
    assert check(load(write(tmp_path, BASE + obstacle + jitter % 0.4), {})) == []
    name, lines = problems(tmp_path, BASE + obstacle + jitter % 0.45)
    assert len(lines) == 1, lines
    assert lines[0].startswith(
        f"{name}:5: obstacles[0].arc_length: the obstacle sits on the stretch the robot may "
        "start on (robot.start and its jitter): their centres are 0.052 m apart"
    ), lines[0]


def test_the_ldes_product_aware_share_is_a_share():
    with pytest.raises(ScenarioError) as info:
        load("paper", {"learner.vision.ensemble_boost": 1.5, "learner.ir.ensemble_boost": -0.1})
    assert info.value.problems == [
        "override: learner.vision.ensemble_boost: must be at most 1 (got 1.5)",
        "override: learner.ir.ensemble_boost: must be at least 0 (got -0.1)",
    ]
    assert load("paper").learner.vision.ensemble_boost == 0.5, "the bundled recipe's share"


def test_a_bundled_name_is_the_bundled_scenario_beside_a_folder_of_that_name(tmp_path,
                                                                              monkeypatch):
    (tmp_path / "paper").mkdir()  # e.g. a sweep's output folder
    monkeypatch.chdir(tmp_path)
    assert load_scenario("paper").name == "paper"
    with pytest.raises(ScenarioError, match="is a directory"):
        load_scenario("./paper")
