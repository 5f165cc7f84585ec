"""The scripted advisor's compiled path against its Python and numpy reference path: the same
action, lane, target speed and plan costs, bit for bit, on hundreds of states of every
bundled road (drawn at random, and met on a drive with the advisor's noise and excursions),
and for horizons whose cost sums take numpy's other summation branches."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

import marl_attn
from marl_attn.advisors import ScriptedAdvisor
from marl_attn.scenario import bundled_scenarios, load_scenario
from marl_attn.world.track import Track, TrackSpec


def _pair(scenario: str, **params) -> tuple[ScriptedAdvisor, ScriptedAdvisor, list]:
    """(compiled advisor, reference advisor, the reference's plan costs at each call)."""
    sc = load_scenario(scenario)
    track = Track(TrackSpec.from_model(sc.track))
    args = (track, sc.robot.motor_actions.as_list(), sc.physics.control_period)
    fast, plain = ScriptedAdvisor(*args, **params), ScriptedAdvisor(*args, **params)
    plain.compiled = False
    costs = []
    reference = plain._totals_numpy

    def spy(*a):
        costs.append(reference(*a))
        return costs[-1]

    plain._totals_numpy = spy
    return fast, plain, costs


def _random_states(track: Track, n: int, seed: int) -> list:
    """``n`` (truth, lane) pairs: poses anywhere on the road heading roughly along it, 0 to 6
    other robots within a metre (in either lane, some stopped, some at equal speeds)."""
    rng = np.random.default_rng(seed)
    hw, length = track.half_width, track.length
    out = []
    for _ in range(n):
        s = float(rng.uniform(0, length))
        lateral = float(rng.uniform(-hw, hw))
        x, y, heading = track.pose_at(s, lateral)
        obstacles = []
        for _ in range(int(rng.integers(0, 7))):
            lane = int(rng.integers(2))
            arc = float((s + rng.uniform(-1.0, 1.0)) % length)
            lat = track.lane_offset(lane) + float(rng.normal(0, 0.01))
            speed = float(rng.choice([0.0, 0.02, 0.02, rng.uniform(0, 0.1)]))
            obstacles.append((arc, lat, speed))
        yaw = heading + float(rng.normal(0, 0.3))
        truth = SimpleNamespace(
            x=x, y=y, yaw=yaw, arc_length=s, lateral=lateral, obstacles=tuple(obstacles)
        )
        out.append((truth, int(rng.integers(2))))
    return out


def _compare(fast, plain, costs, states) -> dict:
    """Ask both advisors every state from the same lane; counts of what differed and of
    what the states exercised."""
    n = {"action": 0, "lane": 0, "speed": 0, "costs": 0, "lane_changes": 0}
    actions = set()
    for truth, lane in states:
        fast.lane = plain.lane = lane
        a, b = fast(truth), plain(truth)
        n["action"] += a != b
        n["lane"] += fast.lane != plain.lane
        n["speed"] += fast._speed != plain._speed
        n["costs"] += not np.array_equal(fast._compiled.total, costs[-1])
        n["lane_changes"] += plain.lane != lane
        actions.add(b)
    n["actions"] = len(actions)
    return n


@pytest.mark.parametrize("scenario", bundled_scenarios())
def test_compiled_and_reference_advisor_agree_bit_for_bit_on_random_states(scenario):
    fast, plain, costs = _pair(scenario)
    n = _compare(fast, plain, costs, _random_states(plain.track, 300, seed=1))
    assert (n["action"], n["lane"], n["speed"], n["costs"]) == (0, 0, 0, 0), f"{scenario}: {n}"
    # the states ask for lane changes and for all five actions, not only the easy cases
    assert n["lane_changes"] >= 10 and n["actions"] == 5, f"{scenario}: {n}"


@pytest.mark.parametrize("horizon", [1, 2, 9])
def test_compiled_and_reference_advisor_agree_at_other_horizons(horizon):
    # horizon 9 sums a plan's 9 period costs in numpy's eight-way pairwise branch
    fast, plain, costs = _pair("winding", horizon=horizon)
    n = _compare(fast, plain, costs, _random_states(plain.track, 150, seed=horizon))
    assert (n["action"], n["lane"], n["speed"], n["costs"]) == (0, 0, 0, 0), f"h={horizon}: {n}"
    assert fast._compiled.total.shape == (25 if horizon > 1 else 5,)


@pytest.mark.parametrize("scenario", bundled_scenarios())
def test_compiled_advisor_drives_as_the_reference_on_a_drive(scenario):
    # the env's advisor (compiled) drives with its noise and excursions; at every motor step
    # the reference, in the same lane, is asked the same state
    ends = {"episode.terminate_on_collision": False, "episode.max_off_road_steps": 10**6,
            "episode.max_motor_steps": 400}  # fmt: skip
    env = marl_attn.parallel_env(scenario, phase=1, overrides=ends)
    env.reset(seed=3)
    fast = env.advisor
    assert fast.compiled
    plain = ScriptedAdvisor.for_world(env.world)
    plain.compiled = False
    seen = []

    class Both:
        name = "scripted"

        def __call__(self, truth, sensing):
            plain.lane = fast.lane
            b = plain(truth, sensing)
            a = fast(truth, sensing)
            seen.append((a, b, fast.lane == plain.lane, fast._speed == plain._speed))
            return a

        def reset(self):
            fast.reset()

    env.advisor = Both()
    env.reset(seed=3)
    noop = {"belief": np.full(5, 0.2, np.float32), "expertness": np.zeros(1, np.float32)}
    while env.agents and len(seen) < 400:
        env.step({a: noop for a in env.agents})
    env.close()
    differ = [k for k, (a, b, lane, speed) in enumerate(seen) if a != b or not lane or not speed]
    assert len(seen) == 400 and not differ, f"{scenario}: {len(seen)} steps, differ at {differ[:5]}"
