"""The driving task in numbers: the motor reward's priority order, perceptual costs, situation
labels and episode ends, each pinned with a constructed situation (no world is built).

The paper's defaults (section IV and the ``reward`` / ``perception`` / ``episode`` /
``labels`` sections of the scenario): collision -10, off road -5 x the fraction outside, bad
view -2 below 0.5 of road + line in MN, speed -1 x (v_max - v) / v_max; consulting IR -0.5,
LN, RN, LF, RF -2, MN, MF -1.5.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from marl_attn.env.task import LDES, EpisodeEnd, Task, wheel_speed_to_linear
from marl_attn.scenario import load_scenario
from marl_attn.world.camera import REGIONS
from marl_attn.world.epuck import WHEEL_RADIUS, body_velocity
from marl_attn.world.records import GroundTruth

FAST_WHEELS = (6.28, 6.28)
MEDIUM_WHEELS = (4.2, 4.2)
V_FAST = WHEEL_RADIUS * 6.28  # 0.1256 m/s, v_max by default
V_MEDIUM = WHEEL_RADIUS * 4.2  # 0.084 m/s


def truth(**kw) -> GroundTruth:
    """A ground truth on the road's right lane, driving ``fast``, nothing near (overridable)."""
    v, w = body_velocity(FAST_WHEELS)
    base = dict(
        x=0.0,
        y=0.0,
        yaw=0.0,
        speed=v,
        turn_rate=w,
        wheels=FAST_WHEELS,
        footprint_on_road=1.0,
        collision=False,
        collided_with=-1,
        arc_length=0.5,
        lateral=-0.055,
        lane=0,
        heading_error=0.0,
        curvature=0.0,
        curvature_ahead=0.0,
        laps=0.0,
        nearest_obstacle_gap=math.inf,
        nearest_obstacle_side="none",
        nearest_obstacle_bearing=0.0,
        nearest_obstacle_index=-1,
        obstacles=(),
        steps=1,
        time=0.2,
    )
    base.update(kw)
    return GroundTruth(**base)


def regions(
    road: float = 0.8, line: float = 0.1, obstacle: float = 0.0, **per_region
) -> np.ndarray:
    """(6, 4) region fractions, every region ``road``/``line``/``obstacle``/rest grass; a region
    given by name (``MN=(road, line, obstacle, grass)``) gets its own row."""
    r = np.zeros((6, 4))
    r[:] = (road, line, obstacle, 1.0 - road - line - obstacle)
    for name, row in per_region.items():
        r[REGIONS.index(name)] = row
    return r


GOOD_VIEW = regions()
BAD_VIEW = regions(road=0.0, line=0.0)  # all grass everywhere


@pytest.fixture(scope="module")
def paper():
    return load_scenario("paper")


@pytest.fixture(scope="module")
def task(paper):
    return Task(paper)


# -- the motor reward, by priority -----------------------------------------------------------
def test_collision_beats_everything(task):
    r = task.motor_reward(truth(collision=True, footprint_on_road=0.2, speed=0.0), BAD_VIEW)
    assert r.reason == "collision", f"reason {r.reason!r}, expected collision"
    assert r.value == -10.0, f"collision value {r.value}, expected reward.collision = -10"
    r = task.motor_reward(truth(collision=True), GOOD_VIEW)
    assert (r.value, r.reason) == (-10.0, "collision"), f"collision on a good road gave {r}"


def test_off_road_by_fraction_beats_bad_view_and_speed(task):
    t = truth(footprint_on_road=0.7, speed=V_MEDIUM, wheels=MEDIUM_WHEELS)
    r = task.motor_reward(t, BAD_VIEW)
    assert r.reason == "off_road", f"reason {r.reason!r}, expected off_road"
    assert r.value == pytest.approx(-5.0 * 0.3, abs=1e-12), (
        f"footprint 0.7 gave {r.value}, expected 0.3 x off_road = -1.5"
    )
    r = task.motor_reward(truth(footprint_on_road=0.0), GOOD_VIEW)
    assert r.value == pytest.approx(-5.0), f"wholly off the road gave {r.value}, expected -5"


@pytest.mark.parametrize(
    ("road", "line", "bad"),
    [(0.0, 0.0, True), (0.3, 0.19, True), (0.49, 0.0, True), (0.25, 0.25, False),
     (0.5, 0.0, False), (0.4, 0.3, False), (1.0, 0.0, False)],
)  # fmt: skip
def test_bad_view_below_half_road_and_line_in_mn(task, road, line, bad):
    view = regions(MN=(road, line, 0.0, 1.0 - road - line))
    r = task.motor_reward(truth(speed=V_MEDIUM, wheels=MEDIUM_WHEELS), view)
    if bad:
        assert (r.value, r.reason) == (-2.0, "bad_view"), (
            f"MN road+line {road + line:.2f} < 0.5 gave {r}, expected bad_view -2"
        )
    else:
        assert r.reason == "speed", f"MN road+line {road + line:.2f} >= 0.5 gave {r.reason!r}"


def test_bad_view_beats_speed(task):
    r = task.motor_reward(truth(speed=0.0, wheels=(0.0, 0.0)), BAD_VIEW)
    assert (r.value, r.reason) == (-2.0, "bad_view"), f"standing with a bad view gave {r}"


def test_other_regions_do_not_judge_the_view(task):
    view = regions(road=0.0, line=0.0, MN=(0.9, 0.1, 0.0, 0.0))  # only MN sees road
    r = task.motor_reward(truth(), view)
    assert (r.value, r.reason) == (0.0, "none"), f"MN good, others grass gave {r}"


def test_speed_fast_is_not_punished_medium_is_by_distance(task):
    assert task.max_speed == pytest.approx(V_FAST, rel=1e-12), (
        f"v_max {task.max_speed}, expected the fast action's {V_FAST}"
    )
    assert wheel_speed_to_linear(FAST_WHEELS) == pytest.approx(V_FAST, rel=1e-12)
    r = task.motor_reward(truth(speed=V_FAST), GOOD_VIEW)
    assert (r.value, r.reason) == (0.0, "none"), f"fast on a good road gave {r}"
    r = task.motor_reward(truth(speed=V_MEDIUM, wheels=MEDIUM_WHEELS), GOOD_VIEW)
    want = -1.0 * (V_FAST - V_MEDIUM) / V_FAST  # (6.28 - 4.2) / 6.28 = 0.33121
    assert r.reason == "speed", f"medium gave reason {r.reason!r}"
    assert r.value == pytest.approx(want, rel=1e-12), f"medium gave {r.value}, expected {want}"
    assert r.value == pytest.approx(-(6.28 - 4.2) / 6.28, rel=1e-12)
    r = task.motor_reward(truth(speed=0.0), GOOD_VIEW)
    assert r.value == pytest.approx(-1.0), f"standing still gave {r.value}, expected -1"


def test_speed_above_max_speed_is_punished_by_its_distance():
    t = Task(load_scenario("paper", **{"reward.max_speed": 0.1}))
    assert t.max_speed == 0.1, f"max_speed {t.max_speed}, expected the override 0.1"
    r = t.motor_reward(truth(speed=V_MEDIUM), GOOD_VIEW)
    assert r.value == pytest.approx(-(0.1 - V_MEDIUM) / 0.1, rel=1e-12), f"medium gave {r}"
    r = t.motor_reward(truth(speed=V_FAST), GOOD_VIEW)
    assert r.value == pytest.approx(-(V_FAST - 0.1) / 0.1, rel=1e-12), (
        f"fast above max_speed gave {r}; the reward must stay at most 0"
    )
    assert r.value <= 0.0, f"motor reward {r.value} > 0"


def test_custom_magnitudes_from_overrides(paper):
    t = Task(
        load_scenario(
            "paper",
            **{
                "reward.collision": -7.0,
                "reward.off_road": -3.0,
                "reward.bad_view": -0.25,
                "reward.speed": -4.0,
                "reward.bad_view_min_road": 0.8,
            },
        )
    )
    r = t.motor_reward(truth(collision=True, footprint_on_road=0.0), BAD_VIEW)
    assert r.value == -7.0, f"collision override -7 gave {r.value}"
    r = t.motor_reward(truth(footprint_on_road=0.75), BAD_VIEW)
    assert r.value == pytest.approx(-3.0 * 0.25), f"off_road override -3 x 0.25 gave {r.value}"
    view = regions(MN=(0.6, 0.1, 0.0, 0.3))  # 0.7 < 0.8: bad with the raised threshold
    r = t.motor_reward(truth(), view)
    assert (r.value, r.reason) == (-0.25, "bad_view"), f"bad view override gave {r}"
    r = Task(paper).motor_reward(truth(), view)
    assert r.reason == "none", f"0.7 road+line is a good view by default, gave {r}"
    r = t.motor_reward(truth(speed=V_MEDIUM, wheels=MEDIUM_WHEELS), GOOD_VIEW)
    assert r.value == pytest.approx(-4.0 * (6.28 - 4.2) / 6.28, rel=1e-12), f"speed gave {r}"


@pytest.mark.parametrize("region", REGIONS)
def test_bad_view_region_chooses_the_region(region):
    t = Task(load_scenario("paper", **{"reward.bad_view_region": region}))
    others_bad = regions(road=0.0, line=0.0, **{region: (0.7, 0.1, 0.0, 0.2)})
    r = t.motor_reward(truth(), others_bad)
    assert r.reason == "none", f"{region} sees road, the rest grass: gave {r}"
    only_bad = regions(**{region: (0.2, 0.1, 0.4, 0.3)})
    r = t.motor_reward(truth(), only_bad)
    assert (r.value, r.reason) == (-2.0, "bad_view"), f"{region} sees 0.3 road+line: gave {r}"


# -- perceptual costs ------------------------------------------------------------------------
def test_perceptual_costs_are_the_papers_in_lde_order(task):
    want = {"lde_mn": -1.5, "lde_ln": -2.0, "lde_rn": -2.0, "lde_mf": -1.5,
            "lde_lf": -2.0, "lde_rf": -2.0, "lde_ir": -0.5}  # fmt: skip
    got = {lde: task.perceptual_cost(i) for i, lde in enumerate(LDES)}
    assert got == want, f"costs {got}, expected the paper's {want}"
    assert task.costs == tuple(want.values()), f"costs tuple {task.costs}"


def test_perceptual_costs_are_overridable():
    t = Task(load_scenario("paper", **{"perception.costs.ir": -0.1, "perception.costs.lf": -3.0}))
    assert t.perceptual_cost(LDES.index("lde_ir")) == -0.1, f"IR cost {t.costs[6]}"
    assert t.perceptual_cost(LDES.index("lde_lf")) == -3.0, f"LF cost {t.costs[4]}"
    assert t.perceptual_cost(LDES.index("lde_mn")) == -1.5, f"MN cost {t.costs[0]} changed"


# -- situation labels ------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("gap", "side", "curv", "label"),
    [
        (0.10, "left", 0.0, "obstacle_near_left"),
        (0.20, "ahead", 0.0, "obstacle_near_ahead"),
        (0.24, "right", 0.0, "obstacle_near_right"),
        (0.26, "ahead", 0.0, "free_road"),  # beyond labels.obstacle_near = 0.25
        (0.05, "behind", 0.0, "free_road"),  # behind is not near
        (0.05, "behind", 2.0, "curve_left"),
        (math.inf, "none", 1.6, "curve_left"),  # beyond labels.curve = 1.5
        (math.inf, "none", -1.6, "curve_right"),
        (math.inf, "none", 1.4, "free_road"),
        (math.inf, "none", -1.4, "free_road"),
        (0.10, "right", 3.0, "obstacle_near_right"),  # obstacle beats curve
        (0.10, "left", -3.0, "obstacle_near_left"),
        (1.00, "ahead", -3.0, "curve_right"),
    ],
)
def test_situation_labels(task, gap, side, curv, label):
    t = truth(nearest_obstacle_gap=gap, nearest_obstacle_side=side, curvature_ahead=curv)
    got = task.situation(t)
    assert got == label, f"gap {gap} {side}, curvature ahead {curv}: {got!r}, expected {label!r}"


def test_situation_thresholds_are_scenario_fields():
    t = Task(load_scenario("paper", **{"labels.obstacle_near": 0.5, "labels.curve": 0.5}))
    got = t.situation(truth(nearest_obstacle_gap=0.4, nearest_obstacle_side="ahead"))
    assert got == "obstacle_near_ahead", f"gap 0.4 < 0.5: {got!r}"
    got = t.situation(truth(curvature_ahead=-0.8))
    assert got == "curve_right", f"curvature -0.8 beyond 0.5: {got!r}"


# -- episode ends ----------------------------------------------------------------------------
def episode_end(**kw) -> EpisodeEnd:
    scenario = load_scenario("paper", **{f"episode.{k}": v for k, v in kw.items()})
    return EpisodeEnd(scenario.episode)


def test_collision_terminates():
    ends = episode_end()
    assert ends.update(truth()) == (False, False, ""), "a plain step ended the episode"
    got = ends.update(truth(collision=True))
    assert got == (True, False, "collision"), f"collision gave {got}"


def test_collision_does_not_terminate_when_disabled():
    ends = episode_end(terminate_on_collision=False)
    for i in range(5):
        got = ends.update(truth(collision=True))
        assert got == (False, False, ""), f"collision {i} ended the episode: {got}"


def test_off_road_run_longer_than_max_terminates():
    ends = episode_end(max_off_road_steps=10)
    off = truth(footprint_on_road=0.4)  # below episode.off_road_fraction 0.5
    for i in range(10):
        got = ends.update(off)
        assert got == (False, False, ""), f"off-road step {i + 1} of 10 ended: {got}"
    got = ends.update(off)
    assert got == (True, False, "off_road"), f"the 11th off-road step gave {got}"


def test_a_return_to_the_road_resets_the_off_road_run():
    ends = episode_end(max_off_road_steps=3)
    off, on = truth(footprint_on_road=0.2), truth(footprint_on_road=0.5)  # 0.5: counts on
    for step in [off, off, off, on, off, off, off]:
        got = ends.update(step)
        assert got == (False, False, ""), f"run {ends.off_road_run} ended the episode: {got}"
    assert ends.off_road_run == 3, f"off-road run {ends.off_road_run}, expected 3"
    assert ends.update(off) == (True, False, "off_road"), "a run of 4 > 3 did not terminate"


def test_laps_terminate():
    ends = episode_end(laps=2.0)
    got = ends.update(truth(laps=1.999))
    assert got == (False, False, ""), f"1.999 of 2 laps ended: {got}"
    got = ends.update(truth(laps=2.0))
    assert got == (True, False, "laps"), f"2 laps gave {got}"
    never = episode_end(laps=0.0)
    got = never.update(truth(laps=50.0))
    assert got == (False, False, ""), f"laps 0 (never) ended after 50 laps: {got}"


def test_max_motor_steps_truncates():
    ends = episode_end(max_motor_steps=4)
    for i in range(3):
        got = ends.update(truth())
        assert got == (False, False, ""), f"motor step {i + 1} of 4 ended: {got}"
    got = ends.update(truth())
    assert got == (False, True, "max_motor_steps"), f"motor step 4 gave {got} (a truncation)"
    assert ends.motor_steps == 4, f"motor_steps {ends.motor_steps}"
    ends.reset()
    assert (ends.motor_steps, ends.off_road_run) == (0, 0), "reset did not clear the counters"


def test_termination_beats_truncation_on_the_same_step():
    ends = episode_end(max_motor_steps=1)
    got = ends.update(truth(collision=True))
    assert got == (True, False, "collision"), f"collision at the step limit gave {got}"


def test_truth_helper_is_a_real_ground_truth():
    fields = {f.name for f in dataclasses.fields(GroundTruth)}
    assert fields == set(dataclasses.asdict(truth())), "truth() misses GroundTruth fields"
