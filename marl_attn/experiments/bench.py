"""Benchmarks that print numbers: ``marl-attn bench world``, ``bench env``, ``bench learner``.

Times, in one run and on one core: one raw TinyRenderer frame of the scene (52 x 39 by
default); a full world step with all sensing on the fast path (kinematic drive, analytic
camera); kinematic drive with the PyBullet renderer; dynamic drive with the PyBullet
renderer. The robot is kept on its lane by a small lane keeper on the ground truth, so the
camera sees the road and the obstacles as in training. The last line printed is one JSON
object.
"""

from __future__ import annotations

import json
import os
import time
from functools import partial

# every timed drive starts at the scenario's own pose (FIXED_START): the lane keeper's actions
# are recorded from it and replayed, and a jittered start would differ between the two passes
from marl_attn.scenario import FIXED_START

MODES = {
    "kinematic+analytic": {"physics.drive": "kinematic", "camera.renderer": "analytic"},
    "kinematic+pybullet": {"physics.drive": "kinematic", "camera.renderer": "pybullet"},
    "dynamic+pybullet": {"physics.drive": "dynamic", "camera.renderer": "pybullet"},
}


def _one_core() -> None:
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    if hasattr(os, "sched_setaffinity"):
        cpus = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpus[-1]})


def lane_keeper(world) -> int:
    """A motor action that keeps a lane, moving over for an obstacle ahead (bench only)."""
    truth = world.truth
    lane = world.scenario.robot.start.lane
    ahead = truth.nearest_obstacle_side in ("ahead", "left", "right")
    if truth.nearest_obstacle_gap < 0.35 and ahead:
        blocked = world.obstacles[truth.nearest_obstacle_index]
        lane = 1 if blocked.lateral < 0 else 0
    err = (truth.lateral - world.track.lane_offset(lane)) * 8.0 + truth.heading_error
    if err > 0.25:
        return 2  # right
    if err < -0.25:
        return 1  # left
    return 0  # fast


def _time_steps(world, steps: int) -> float:
    """Seconds a world step: the lane keeper's actions are recorded in a first pass and
    replayed in the timed one (the world is deterministic), so its own cost is not timed."""
    world.reset()
    actions = []
    for _ in range(steps + 20):
        actions.append(lane_keeper(world))
        world.step(actions[-1])
    world.reset()
    for a in actions[:20]:  # warm up
        world.step(a)
    t0 = time.perf_counter()
    for a in actions[20:]:
        world.step(a)
    return (time.perf_counter() - t0) / steps


def _tiny_frame_ms(world, frames: int = 200) -> float:
    from marl_attn.world.camera import PyBulletRenderer

    renderer = PyBulletRenderer(world.camera, world.client)
    tr = world.track
    poses = [tr.pose_at(tr.length * k / frames, tr.lane_offset(0)) for k in range(frames)]
    renderer.frame(*poses[0])
    t0 = time.perf_counter()
    for x, y, yaw in poses:
        renderer.frame(x, y, yaw)
    return (time.perf_counter() - t0) / frames * 1e3


def bench_world(scenario: str = "paper", steps: int = 2000) -> dict:
    """Run the world benchmark, print a table and the JSON line, return the numbers."""
    from marl_attn.scenario import load_scenario
    from marl_attn.world.world import World

    _one_core()
    result: dict = {"scenario": scenario, "steps": steps, "modes": {}}
    for mode, overrides in MODES.items():
        sc = load_scenario(scenario, **overrides, **FIXED_START)
        world = World(sc)
        try:
            if mode == "kinematic+analytic":
                result["tiny_frame_ms"] = round(_tiny_frame_ms(world), 4)
                result["camera"] = f"{sc.camera.width}x{sc.camera.height}"
            n = steps if mode == "kinematic+analytic" else max(50, steps // 10)
            sec = _time_steps(world, n)
            result["modes"][mode] = {
                "ms_per_step": round(sec * 1e3, 4),
                "steps_per_s": round(1.0 / sec, 1),
                "laps": round(world.truth.laps, 3),
            }
        finally:
            world.close()
    fast = result["modes"]["kinematic+analytic"]["ms_per_step"]
    result["fast_step_over_tiny_frame"] = round(fast / result["tiny_frame_ms"], 4)
    print(f"scenario {scenario}: one raw TinyRenderer frame {result['tiny_frame_ms']:.3f} ms")
    for mode, r in result["modes"].items():
        print(f"  {mode:20s} {r['ms_per_step']:8.3f} ms/step {r['steps_per_s']:9.1f} steps/s")
    ratio = result["fast_step_over_tiny_frame"]
    verdict = "meets" if ratio <= 0.1 else "MISSES"
    print(f"  fast step / tiny frame = {ratio:.3f} ({verdict} the 0.1 target)")
    print(json.dumps(result))
    return result


def _fixed_actions(env, rng) -> dict:
    import numpy as np

    out = {}
    for agent in env.agents:
        if agent != "acl":
            b = rng.random(5).astype(np.float32)
            out[agent] = {"belief": b / b.sum(), "expertness": rng.random(1).astype(np.float32)}
    return out


def bench_env(scenario: str = "paper", steps: int = 2000) -> dict:
    """Time the env's own cost over World.step: phase 2 (fusion of 8 decisions) and phase 3
    (ACL decisions: the gist, one more consultation, a motor action), with fixed agent actions
    so that no learner is timed. Prints a table and one JSON line; returns the numbers."""
    import numpy as np

    import marl_attn

    _one_core()
    long = {
        "episode.laps": 0,
        "episode.terminate_on_collision": False,
        "episode.max_off_road_steps": 10**9,
        "episode.max_motor_steps": 10**9,
        **FIXED_START,
    }
    rng = np.random.default_rng(0)
    result: dict = {"scenario": scenario, "steps": steps}
    env = marl_attn.parallel_env(scenario, phase=2, fusion="product", overrides=long)
    try:
        env.reset(seed=0)
        acts = _fixed_actions(env, rng)
        for _ in range(20):
            env.step(acts)
        t0 = time.perf_counter()
        for _ in range(steps):
            env.step(acts)
        phase2 = (time.perf_counter() - t0) / steps
        world = env.world
        world.reset()
        t0 = time.perf_counter()
        for _ in range(steps):
            world.step(0)
        world_step = (time.perf_counter() - t0) / steps
        env.reset(seed=0, options={"phase": 3})
        acts = _fixed_actions(env, rng)
        plan = [0, 6, 7]  # the gist (MN), IR, then fast
        t0 = time.perf_counter()
        for k in range(steps):
            env.step({**acts, "acl": plan[k % 3]})
        phase3 = (time.perf_counter() - t0) / steps
    finally:
        env.close()
    result.update(
        world_ms_per_step=round(world_step * 1e3, 4),
        phase2_ms_per_step=round(phase2 * 1e3, 4),
        phase2_env_overhead_ms=round((phase2 - world_step) * 1e3, 4),
        phase3_ms_per_decision_step=round(phase3 * 1e3, 4),
        phase3_ms_per_motor_step=round(phase3 * 3e3, 4),
        phase3_env_overhead_ms_per_motor_step=round((3 * phase3 - world_step) * 1e3, 4),
    )
    print(f"scenario {scenario}: World.step {result['world_ms_per_step']:.3f} ms")
    print(
        f"  phase 2 env.step {result['phase2_ms_per_step']:.3f} ms "
        f"(env's own {result['phase2_env_overhead_ms']:.3f} ms)"
    )
    print(
        f"  phase 3 env.step {result['phase3_ms_per_decision_step']:.3f} ms a decision step, "
        f"{result['phase3_ms_per_motor_step']:.3f} ms a motor step of 3 decision steps "
        f"(env's own {result['phase3_env_overhead_ms_per_motor_step']:.3f} ms)"
    )
    print(json.dumps(result))
    return result


def _filled_learner(dim: int, k: int, seed: int = 0, **kw):
    import numpy as np

    from marl_attn.agents.learner import BayesianPartitionLearner

    rng = np.random.default_rng(seed)
    lr = BayesianPartitionLearner(dim, 5, seed=seed, k_max=k, sigma0=0.02, **kw)
    while lr.mix.n < k:
        x = rng.random(dim)
        lr.update(x, int(rng.integers(5)), -float(rng.random()), rng.random(dim), False)
    return lr, rng


def _us(fn, n: int) -> float:
    fn()
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def bench_learner(scenario: str = "paper", steps: int = 2000) -> dict:
    """Microseconds per update / belief / expertness at d = 4, 8, 32, 35 with 64 components,
    and the cost of all agents per motor step: ``act`` + ``learn`` of the 7 LDE agents and
    the full observer at their default sizes, filled to capacity, in phase 1 (a demonstration:
    product-aware imitation and the TD update) and after it. Last line: one JSON object."""
    from marl_attn.agents.lde import DEFAULTS

    _one_core()
    result: dict = {}
    for dim in (4, 8, 32, 35):
        lr, rng = _filled_learner(dim, 64)
        x, xn = rng.random(dim), rng.random(dim)
        result[str(dim)] = {
            "update_us": round(_us(partial(lr.update, x, 1, -0.5, xn, False), steps), 1),
            "belief_us": round(_us(partial(lr.belief, x), steps), 1),
            "expertness_us": round(_us(partial(lr.expertness, x), steps), 1),
        }
    import numpy as np

    from marl_attn.agents.lde import LDEAgent

    agents = []
    kinds = [("lde_mn", 4, "vision")] * 6 + [
        ("lde_ir", 8, "ir"),
        ("full_observer", 32, "full_observer"),
    ]
    for i, (agent_id, dim, kind) in enumerate(kinds):
        agent = LDEAgent.for_agent(agent_id, dim, seed=i)
        agent.learner, rng = _filled_learner(dim, DEFAULTS[kind]["k_max"], critic_mode="auto")
        agents.append((agent, rng.random(dim), rng.random(dim)))
    beliefs = np.full((7, 5), 0.2)
    demo = {"motor_step": True, "motor_action": 0, "advisor_action": 0, "chosen_by": "advisor",
            "phase": 1, "lde_beliefs": beliefs}  # fmt: skip
    fused = {**demo, "advisor_action": None, "chosen_by": "lde_mn", "phase": 2}

    def motor_step(info):
        for agent, x, xn in agents:
            agent.learn(x, agent.act(x), -0.1, xn, False, False, info)

    n = max(50, steps // 20)
    result["per_motor_step_ms"] = round(_us(partial(motor_step, demo), n) / 1e3, 3)
    result["per_motor_step_ms_after_phase1"] = round(_us(partial(motor_step, fused), n) / 1e3, 3)
    per_step = result["per_motor_step_ms"]
    print("learner, 64 components:")
    for dim in ("4", "8", "32", "35"):
        r = result[dim]
        print(
            f"  d={dim:>2}: update {r['update_us']:7.1f} us, belief {r['belief_us']:6.1f} us, "
            f"expertness {r['expertness_us']:6.1f} us"
        )
    print(
        f"  all agents (6 vision LDEs, IR, full observer with {DEFAULTS['full_observer']['k_max']}"
        f" components), act + learn: {per_step:.3f} ms a motor step in phase 1 (imitation and"
        f" TD), {result['per_motor_step_ms_after_phase1']:.3f} ms after it"
    )
    print(json.dumps(result))
    return result


if __name__ == "__main__":  # pragma: no cover
    bench_world()
