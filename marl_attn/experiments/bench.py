"""Benchmarks that print numbers: ``marl-attn bench world``, ``bench env``, ``bench learner``;
``python -m marl_attn.experiments.bench consultations`` and ``... bench growth``.

``bench world`` times, in one run and on one core: one raw TinyRenderer frame of the scene
(52 x 39 by default); a full world step with all sensing on the fast path (kinematic drive,
analytic camera); kinematic drive with the PyBullet renderer; dynamic drive with the
PyBullet renderer. The robot is kept on its lane by a small lane keeper on the ground truth,
so the camera sees the road and the obstacles as in training.

``bench env`` times the env against World.step on one drive (phases 1, 2 and 3, the
advisor's share apart); ``consultations`` a phase-3 motor step against the consultations
before it; ``growth`` World.step against the number of other robots and the camera's size.
The env benchmarks count CPU time of the benchmark's thread (the machine may be shared).
The last line printed is one JSON object.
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


def _time_steps(world, steps: int, clock=time.perf_counter) -> float:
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
    t0 = clock()
    for a in actions[20:]:
        world.step(a)
    return (clock() - t0) / steps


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


#: episode fields that let one drive run for every timed step
LONG = {
    "episode.laps": 0,
    "episode.terminate_on_collision": False,
    "episode.max_off_road_steps": 10**9,
    "episode.max_motor_steps": 10**9,
    **FIXED_START,
}


class _TimedAdvisor:
    """An advisor whose calls are timed (CPU time of the thread), for the env benchmark."""

    def __init__(self, advisor):
        self.advisor, self.seconds, self.calls = advisor, 0.0, 0
        self.name = getattr(advisor, "name", type(advisor).__name__)

    def __call__(self, truth, sensing):
        t0 = time.thread_time()
        a = self.advisor(truth, sensing)
        self.seconds += time.thread_time() - t0
        self.calls += 1
        return a

    def reset(self):
        if hasattr(self.advisor, "reset"):
            self.advisor.reset()


def _decision(pref: int, expertness: float):
    import numpy as np

    b = np.full(5, 0.05, dtype=np.float32)
    b[pref] = 0.8
    return {"belief": b, "expertness": np.array([expertness], dtype=np.float32)}


def _timed(env, plan: list, seed: int = 0) -> float:
    """CPU seconds of the thread for ``env.step`` over ``plan`` (a list of action dicts)
    after ``reset(seed)``."""
    env.reset(seed=seed)
    t0 = time.thread_time()
    for acts in plan:
        env.step(acts)
    return time.thread_time() - t0


def _world_seconds(world, motor: list, seed: int = 0) -> float:
    world.reset(seed)
    t0 = time.thread_time()
    for a in motor:
        world.step(a)
    return time.thread_time() - t0


def _acl_plan(env, motor: list, looks: int) -> tuple[list, list]:
    """Phase-3 actions: per motor step the gist's consultations, then others up to
    ``looks`` consultations in all (IR first, then the LDEs in order), then motor action
    7 + ``motor[k]``; the LDEs prefer that action. (the plan, the ACL's actions of one
    decision without the motor action)"""
    from marl_attn.env.task import LDES

    gist = [LDES.index(g) for g in env.scenario.perception.gist_ldes]
    free = [i for i in (6, *range(6)) if i not in gist]
    looks_of = (gist + free)[: max(looks, len(gist))]
    plan = []
    for m in motor:
        lde = {a: _decision(m, 0.5) for a in LDES}
        plan += [{**lde, "acl": i} for i in looks_of] + [{**lde, "acl": 7 + m}]
    return plan, looks_of


def bench_env(scenario: str = "paper", steps: int = 2000, repeats: int = 3) -> dict:
    """Time the env against World.step on one drive, in one run: phase 1 (the scenario's
    advisor drives, every agent given a valid action), phase 2 (max-expertness fusion of 8
    decisions) and phase 3 (a motor step of 3 decision steps: the gist and one more
    consultation, or the gist's two, then the motor action). Every phase drives the same
    motor actions (the advisor's of phase 1, with its noise and excursions), and World.step
    is timed replaying them, so each ratio compares the same road. The advisor's own time
    (its drive in phase 1, its labels in phases listed in ``phases.advisor_labels``) is
    reported apart, measured in a second pass of phases 1 and 3 (the timed pass calls the
    advisor unwrapped). Times are CPU time of the benchmark's thread, the minimum of ``repeats``
    passes. Prints a table and one JSON line; returns the numbers."""
    import marl_attn
    from marl_attn.env.task import LDES

    _one_core()
    env = marl_attn.parallel_env(scenario, phase=1, overrides=LONG)
    try:
        env.reset(seed=0)
        timed = _TimedAdvisor(env.advisor)
        env.advisor = timed
        valid = {a: _decision(0, 0.5) for a in env.agents}
        motor = []
        env.reset(seed=0)
        for _ in range(steps):  # the drive every phase follows
            motor.append(env.step(valid)[4]["lde_mn"]["motor_action"])
        world = env.world
        best: dict = {}

        def keep(name, seconds, n):
            best[name] = min(best.get(name, float("inf")), seconds / n * 1e3)

        plan3, looks = _acl_plan(env, motor, 2)

        def passes(phase, plan, name):
            # the step timed with the advisor as it is, its share in a second pass through
            # the timing wrapper (whose two clock reads a call are not the env's cost)
            env.advisor = timed.advisor
            env.reset(seed=0, options={"phase": phase})
            keep(name, _timed(env, plan), steps)
            end = env.world.truth
            env.advisor = timed
            env.reset(seed=0, options={"phase": phase})
            timed.seconds = 0.0
            _timed(env, plan)
            keep(f"{name}_advisor", timed.seconds, steps)
            same = (end.x, end.y) == (env.world.truth.x, env.world.truth.y)
            assert same, f"the two passes of phase {phase} drove differently"
            return end

        for _ in range(repeats):
            passes(1, [valid] * steps, "phase1")
            keep("world", _world_seconds(world, motor), steps)
            env.reset(seed=0, options={"phase": 2})
            plan2 = [{**{a: _decision(0, 0.1) for a in env.agents}, "lde_mn": _decision(m, 0.9)}
                     for m in motor]  # fmt: skip
            keep("phase2", _timed(env, plan2), steps)
            end3 = passes(3, plan3, "phase3")
            _world_seconds(world, motor)
            same = (end3.x, end3.y) == (world.truth.x, world.truth.y)
            assert same, "phase 3 did not follow the drive of phase 1"
        truth = env.world.truth
    finally:
        env.close()
    w = best["world"]
    result = {
        "scenario": scenario, "steps": steps, "clock": "thread CPU time",
        "laps": round(truth.laps, 3),
        "world_ms_per_step": round(w, 4),
        "phase1_ms_per_step": round(best["phase1"], 4),
        "phase1_advisor_ms_per_step": round(best["phase1_advisor"], 4),
        "phase1_over_world": round(best["phase1"] / w, 3),
        "phase1_env_own_over_world": round((best["phase1"] - best["phase1_advisor"]) / w, 3),
        "phase2_ms_per_step": round(best["phase2"], 4),
        "phase2_over_world": round(best["phase2"] / w, 3),
        "phase3_consultations_per_motor_step": len(looks),
        "phase3_consulted": [LDES[i] for i in looks],
        "phase3_ms_per_motor_step": round(best["phase3"], 4),
        "phase3_advisor_ms_per_motor_step": round(best["phase3_advisor"], 4),
        "phase3_motor_over_world": round(best["phase3"] / w, 3),
        "phase3_env_own_over_world": round((best["phase3"] - best["phase3_advisor"]) / w, 3),
    }  # fmt: skip
    print(f"scenario {scenario}: World.step {w:.3f} ms (CPU time, the drive of phase 1 replayed)")
    rows = (
        ("phase 1 step", best["phase1"], best["phase1_advisor"]),
        ("phase 2 step", best["phase2"], 0.0),
        (f"phase 3 motor step ({len(looks)} looks)", best["phase3"], best["phase3_advisor"]),
    )
    for name, ms, adv in rows:
        line = f"  {name:28s} {ms:7.3f} ms = {ms / w:5.2f} x World.step"
        if adv:
            line += f" (the advisor's {adv:.3f} ms; the env without it {(ms - adv) / w:5.2f} x)"
        print(line)
    print(json.dumps(result))
    return result


def bench_consultations(scenario: str = "paper", steps: int = 500, repeats: int = 3) -> dict:
    """A phase-3 motor step (ms, CPU time) against the consultations made before it, 1..7
    (the gist MN, then IR, then the others in order), on the drive of phase 1; the advisor's
    labels are off, so only the env is timed."""
    import marl_attn

    _one_core()
    fields = {**LONG, "phases.advisor_labels": [], "perception.gist": "lde_mn"}
    env = marl_attn.parallel_env(scenario, phase=1, overrides=fields)
    try:
        env.reset(seed=0)
        valid = {a: _decision(0, 0.5) for a in env.agents}
        motor = [env.step(valid)[4]["lde_mn"]["motor_action"] for _ in range(steps)]
        env.reset(seed=0, options={"phase": 3})
        plans = {k: _acl_plan(env, motor, k)[0] for k in range(1, 8)}
        _timed(env, plans[7])  # warm-up
        best = dict.fromkeys(range(8), float("inf"))  # 0: World.step alone
        for _ in range(repeats):  # round robin, so that a slower spell spreads over all
            best[0] = min(best[0], _world_seconds(env.world, motor))
            for k, plan in plans.items():
                best[k] = min(best[k], _timed(env, plan))
        world = best[0] / steps * 1e3
        rows = {k: round(best[k] / steps * 1e3, 4) for k in plans}
    finally:
        env.close()
    result = {"scenario": scenario, "world_ms_per_step": round(world, 4),
              "motor_step_ms_by_consultations": rows}  # fmt: skip
    print(f"scenario {scenario}: World.step {world:.3f} ms")
    for k, ms in rows.items():
        print(f"  {k} consultations: {ms:.3f} ms a motor step ({ms / world:.2f} x)")
    print(json.dumps(result))
    return result


def bench_growth(scenario: str = "paper", steps: int = 1000) -> dict:
    """World.step (ms, CPU time of the thread, the best of 3 passes) against the number of
    other robots (2, 8, 32, spread evenly along the road, lanes alternating, 0.02 m/s) and
    the camera's size (52 x 39 to 208 x 156, the near/far row scaled), on the fast path,
    the lane keeper driving. Prints a table and one JSON line."""
    from marl_attn.scenario import load_scenario
    from marl_attn.world.world import World

    _one_core()
    base = load_scenario(scenario)
    result: dict = {"scenario": scenario, "obstacles": {}, "camera": {}}

    def world_ms(**fields) -> float:
        world = World(load_scenario(scenario, **fields, **FIXED_START))
        try:
            best = min(_time_steps(world, steps, time.thread_time) for _ in range(3))
            return round(best * 1e3, 4)
        finally:
            world.close()

    world = World(base)
    length = world.track.length
    world.close()
    for n in (2, 8, 32):
        obstacles = [
            {"arc_length": round(length * (k + 0.5) / n, 3), "lane": k % 2, "speed": 0.02}
            for k in range(n)
        ]
        result["obstacles"][n] = world_ms(obstacles=obstacles)
    cam = base.camera
    for scale in (1, 2, 4):
        size = f"{cam.width * scale}x{cam.height * scale}"
        result["camera"][size] = world_ms(**{
            "camera.width": cam.width * scale, "camera.height": cam.height * scale,
            "camera.near_far_row": cam.near_far_row * scale,
        })  # fmt: skip
    print(f"scenario {scenario}: World.step, fast path, lane keeper driving")
    for n, ms in result["obstacles"].items():
        print(f"  {n:3d} other robots: {ms:.3f} ms")
    for size, ms in result["camera"].items():
        print(f"  camera {size:8s}: {ms:.3f} ms")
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
    import sys

    names = {"world": bench_world, "env": bench_env, "learner": bench_learner,
             "consultations": bench_consultations, "growth": bench_growth}  # fmt: skip
    what = sys.argv[1] if len(sys.argv) > 1 else "world"
    if what not in names:
        raise SystemExit(f"usage: python -m marl_attn.experiments.bench [{'|'.join(names)}]")
    names[what]()
