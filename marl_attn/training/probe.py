"""The probe: what each learner learned, on a fixed set of states labelled by the advisor.

A fast measurement (seconds, no driving) of whether a learner chooses the scripted advisor's
action (:class:`marl_attn.advisors.scripted.ScriptedAdvisor`) in the states that matter,
before any 20-episode evaluation.

**The states** (:func:`build_states`, seeded: the same set for a scenario every time), a
third of each kind:

- ``on_path``: the advisor's own drive on the scenario (its lanes, its overtaking), every
  third motor step;
- ``off_path``: anywhere along the road, the robot's centre at a lateral offset uniform across
  both lanes and onto the edge (to ``EDGE`` past it), heading within +-0.5 rad of the road's;
- ``near_robot``: as ``off_path``, and one of the scenario's other robots moved to 0.1 to
  0.6 m (body to body) ahead of the robot or beside it, in either lane.

Each state is sensed by the world (camera regions and IR, as the agents observe them:
:mod:`marl_attn.env.spaces`) and labelled with the advisor's action there (its lane memory
reset, so it keeps right unless a robot is in its way) and with its situation
(:data:`marl_attn.env.task.SITUATIONS`).

**The policies** (:func:`probe_agents`): each LDE alone (argmax of its belief), the
seven-LDE product (fused as the ACL fuses, :meth:`marl_attn.agents.acl.ACLAgent.product`),
the full observer (its own recipe's, and the one trained beside the ACL when the run has
both), the greedy ACL (its consultations from the gist on, then its motor action: the
product of the LDEs it consulted), the max-expertness fusion of the LDEs and the full
observer, and a random driver. For each: the share of states where its action is the
advisor's, over all states, per situation and per kind of state; for the ACL also its
consultations per decision. ``marl-attn probe RUN_DIR`` runs it on a run's checkpoint.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from marl_attn.analysis.probe_tables import KINDS, POLICY_NAMES
from marl_attn.env.fusion import Consultations, max_expertness, normalise_belief
from marl_attn.env.spaces import full_observation, lde_observation
from marl_attn.env.task import LDES, SITUATIONS

PROBE_SEED = 2029  # the state set's seed (fixed: every run of a scenario is probed alike)
N_STATES = 600  # states of a probe (a third of each kind)
QUICK_STATES = 90  # with --quick
HEADING = 0.5  # [rad] largest heading off the road's direction
EDGE = 0.01  # [m] how far past the road's edge the robot's centre may be
GAP = (0.1, 0.6)  # [m] body-to-body distance of the robot moved near
MIN_GAP = 0.04  # [m] no state has a body closer to another than this (no collisions)
ON_PATH_STRIDE = 3  # motor steps of the advisor's drive between two on-path states
PROBE_FILE = "probe.json"


@dataclass
class ProbeStates:
    """A probe's states: what the agents observe there and the advisor's label.

    ``regions`` (n, 6, 4) fractions of road, line, obstacle, grass of MN, LN, RN, MF, LF, RF;
    ``ir`` (n, 8) normalised IR readings in 0..1; ``advisor`` (n,) motor actions 0..4;
    ``situation`` and ``kind`` (n,) labels; ``lateral`` [m] and ``heading`` [rad] of the robot
    from the centre line and the road's direction; ``gap`` [m] to the nearest robot."""

    regions: np.ndarray
    ir: np.ndarray
    advisor: np.ndarray
    situation: np.ndarray
    kind: np.ndarray
    lateral: np.ndarray
    heading: np.ndarray
    gap: np.ndarray

    def __len__(self) -> int:
        return len(self.advisor)


# -- the states ----------------------------------------------------------------------------
def _sense_at(world, x: float, y: float, yaw: float):
    """Put the robot at (x, y, yaw) and sense there (one physics step, wheels stopped)."""
    from marl_attn.world import epuck

    world.pose = epuck.Pose(x, y, yaw)
    if world.dynamic:
        epuck.set_pose(world.client, world.robot, world.pose)
    world._proj = world.track.project(x, y)  # the robot jumped: no local search from before
    return world.hold(world.scenario.physics.time_step, (0.0, 0.0))


def _move_obstacle(world, i: int, arc_length: float, lateral: float) -> None:
    from marl_attn.world import scene

    o = world.obstacles[i]
    o.arc_length, o.lateral = arc_length % world.track.length, lateral
    o.place(world.track)
    scene.place_obstacle(world.client, world.obstacle_ids[i], o.x, o.y, o.yaw)


def _clear(world, x: float, y: float) -> bool:
    from marl_attn.world.epuck import BODY_RADIUS

    touch = 2 * BODY_RADIUS
    return all(math.hypot(o.x - x, o.y - y) - touch >= MIN_GAP for o in world.obstacles)


def _random_pose(world, rng) -> tuple[float, float, float]:
    tr = world.track
    s = rng.uniform(0.0, tr.length)
    lat = rng.uniform(-tr.half_width - EDGE, tr.half_width + EDGE)
    x, y, h = tr.pose_at(s, lat)
    yaw = h + rng.uniform(-HEADING, HEADING)
    return x, y, math.atan2(math.sin(yaw), math.cos(yaw))


def _near_robot(world, rng) -> tuple[float, float, float]:
    """A random pose with one other robot moved 0.1 to 0.6 m ahead or beside it."""
    from marl_attn.world.epuck import BODY_RADIUS

    tr, touch = world.track, 2 * BODY_RADIUS
    while True:
        x, y, yaw = _random_pose(world, rng)
        s = tr.project(x, y).arc_length
        i = int(rng.integers(len(world.obstacles)))
        lane = int(rng.integers(tr.spec.lanes))
        ahead = rng.uniform(-touch, GAP[1] + touch)
        _move_obstacle(world, i, s + ahead, tr.lane_offset(lane) + rng.uniform(-0.01, 0.01))
        o = world.obstacles[i]
        gap = math.hypot(o.x - x, o.y - y) - touch
        others = [p for j, p in enumerate(world.obstacles) if j != i]
        if GAP[0] <= gap <= GAP[1] and all(
            math.hypot(p.x - x, p.y - y) - touch >= MIN_GAP
            and math.hypot(p.x - o.x, p.y - o.y) - touch >= MIN_GAP
            for p in others
        ):
            return x, y, yaw


def build_states(scenario, n: int = N_STATES, seed: int = PROBE_SEED) -> ProbeStates:
    """The probe's ``n`` states on ``scenario``'s road (see the module docstring)."""
    from marl_attn.advisors.scripted import ScriptedAdvisor
    from marl_attn.env.task import Task
    from marl_attn.world.world import World

    rng = np.random.default_rng(seed)
    task = Task(scenario)
    rows: list[tuple] = []
    counts = [n - 2 * (n // 3), n // 3, n // 3]
    world = World(scenario, seed=seed)
    try:
        advisor = ScriptedAdvisor.for_world(world)

        def keep(sensing, kind: str, action: int | None = None) -> None:
            t = world.truth
            if action is None:
                advisor.reset()
                action = int(advisor(t, sensing))
            rows.append((sensing.regions, sensing.ir, action, task.situation(t), kind,
                         t.lateral, t.heading_error, t.nearest_obstacle_gap))  # fmt: skip

        # on the advisor's path: its own drive, its lane memory as it drove
        sensing, step = world.reset(seed), 0
        advisor.reset()
        while sum(r[4] == "on_path" for r in rows) < counts[0]:
            action = int(advisor(world.truth, sensing))
            if step % ON_PATH_STRIDE == 0:
                keep(sensing, "on_path", action)
            sensing = world.step(action)
            step += 1
            if world.truth.collision or world.truth.footprint_on_road < 0.5:
                sensing = world.reset(int(rng.integers(2**31)))  # never expected: start again
                advisor.reset()
        # off the path: anywhere across the road, the other robots where they start
        world.reset(seed)
        while sum(r[4] == "off_path" for r in rows) < counts[1]:
            x, y, yaw = _random_pose(world, rng)
            if _clear(world, x, y):
                keep(_sense_at(world, x, y, yaw), "off_path")
        # another robot near: ahead or beside, in either lane
        if world.obstacles:
            while sum(r[4] == "near_robot" for r in rows) < counts[2]:
                keep(_sense_at(world, *_near_robot(world, rng)), "near_robot")
    finally:
        world.close()
    cols = list(zip(*rows, strict=True))
    return ProbeStates(
        regions=np.asarray(cols[0], dtype=np.float32),
        ir=np.asarray(cols[1], dtype=np.float32),
        advisor=np.asarray(cols[2], dtype=np.int64),
        situation=np.asarray(cols[3]),
        kind=np.asarray(cols[4]),
        lateral=np.asarray(cols[5], dtype=float),
        heading=np.asarray(cols[6], dtype=float),
        gap=np.asarray(cols[7], dtype=float),
    )


_CACHE: dict[tuple[str, int, int], ProbeStates] = {}


def states_for(scenario, n: int = N_STATES) -> ProbeStates:
    """:func:`build_states` of ``scenario``, kept for the process (a sweep's or a test's
    runs of one scenario build it once)."""
    key = (scenario.model_dump_json(), n, PROBE_SEED)
    if key not in _CACHE:
        _CACHE.clear()  # one scenario at a time: a few MB
        _CACHE[key] = build_states(scenario, n)
    return _CACHE[key]


# -- the policies --------------------------------------------------------------------------


def _decide(agent, name: str, obs) -> tuple[np.ndarray, float]:
    out = agent.act(obs)
    b = normalise_belief(name, out["belief"]).astype(np.float32)
    return b, float(np.asarray(out["expertness"]).reshape(-1)[0])


def _acl_decision(acl, beliefs: np.ndarray, gist) -> tuple[int, int]:
    """(motor action, consultations) of one greedy ACL decision on these beliefs."""
    c = Consultations(gist)
    while True:
        obs = {"observation": c.beliefs.copy(), "attended": c.attended.copy(),
               "action_mask": c.mask()}  # fmt: skip
        a = int(acl.act(obs))
        if a >= len(LDES):
            return a - len(LDES), c.count
        c.consult(a, beliefs[a])


def probe_actions(scenario, agents: dict, states: ProbeStates, seed: int = 0) -> dict:
    """{policy: (n,) motor actions} on the states, and ``"acl_consultations"`` (n,)."""
    from marl_attn.agents.acl import ACLAgent
    from marl_attn.training.baselines import plain_product

    acl = agents.get("acl")
    fuse = acl.product if isinstance(acl, ACLAgent) else plain_product
    with_ir = scenario.perception.full_observer_ir
    gist = [LDES.index(g) for g in scenario.perception.gist_ldes]
    n = len(states)
    fo_names = [p for p in ("full_observer", "full_observer_shared") if p in agents]
    out = {p: np.zeros(n, dtype=np.int64) for p in (*LDES, "all_ldes", *fo_names, "fusion")}
    if acl is not None:
        out["acl"] = np.zeros(n, dtype=np.int64)
        out["acl_consultations"] = np.zeros(n, dtype=np.int64)
    fusion_fo = "full_observer_shared" if "full_observer_shared" in agents else "full_observer"
    greedy = getattr(acl, "greedy", None)
    if greedy is not None:
        acl.greedy = True
    try:
        for i in range(n):
            regions, ir = states.regions[i], states.ir[i]
            decisions = {a: _decide(agents[a], a, lde_observation(j, regions, ir))
                         for j, a in enumerate(LDES)}  # fmt: skip
            beliefs = np.stack([decisions[a][0] for a in LDES])
            for a in LDES:
                out[a][i] = int(np.argmax(decisions[a][0]))
            out["all_ldes"][i] = int(np.argmax(fuse(beliefs)))
            full = full_observation(regions, ir, with_ir)
            for p in fo_names:
                decisions[p] = _decide(agents[p], p, full)
                out[p][i] = int(np.argmax(decisions[p][0]))
            fusion = {a: decisions[a] for a in (*LDES, fusion_fo) if a in decisions}
            out["fusion"][i] = max_expertness(fusion)[0]
            if acl is not None:
                out["acl"][i], out["acl_consultations"][i] = _acl_decision(acl, beliefs, gist)
    finally:
        if greedy is not None:
            acl.greedy = greedy
    out["random"] = np.random.default_rng(seed).integers(0, 5, n)
    return out


def _shares(hit: np.ndarray, groups: np.ndarray, names) -> dict:
    return {g: float(hit[groups == g].mean()) for g in names if (groups == g).any()}


TURNS = (1, 2)  # the motor actions left and right


def _misses(chosen: np.ndarray, label: np.ndarray, kind: np.ndarray) -> dict:
    """Shares of the states where the advisor turns and the policy does not (``missed_turn``)
    or turns the other way (``opposite_turn``), over all states and per kind of state."""
    turn, turns = np.isin(label, TURNS), np.isin(chosen, TURNS)
    out = {}
    for name, bad in (("missed_turn", turn & ~turns), ("opposite_turn", turn & turns & (
            chosen != label))):  # fmt: skip
        bad = bad.astype(float)
        out[name] = {"all": float(bad.mean()), **_shares(bad, kind, KINDS)}
    return out


def score(states: ProbeStates, actions: dict) -> dict:
    """Agreement with the advisor per policy: over all states (``all``), per situation and
    per kind of state; the ACL's consultations per decision likewise; and per policy the
    disagreements about turning (:func:`_misses`)."""
    agreement, misses = {}, {}
    for p in POLICY_NAMES:
        if p not in actions:
            continue
        hit = (actions[p] == states.advisor).astype(float)
        agreement[p] = {"all": float(hit.mean()), **_shares(hit, states.situation, SITUATIONS),
                        **_shares(hit, states.kind, KINDS)}  # fmt: skip
        misses[p] = _misses(actions[p], states.advisor, states.kind)
    out = {
        "states": len(states),
        "seed": PROBE_SEED,
        "counts": {g: int((col == g).sum()) for col, names in
                   ((states.situation, SITUATIONS), (states.kind, KINDS))
                   for g in names if (col == g).any()},  # fmt: skip
        "agreement": agreement,
        "turns": misses,
    }
    if "acl_consultations" in actions:
        c = actions["acl_consultations"].astype(float)
        out["acl_consultations"] = {"all": float(c.mean()), **_shares(c, states.situation,
                                    SITUATIONS), **_shares(c, states.kind, KINDS)}  # fmt: skip
    return out


def probe_agents(scenario, agents: dict, quick: bool = False, n: int | None = None) -> dict:
    """The probe of ``agents`` (ids as in :data:`POLICY_NAMES`; the LDEs and the full observer
    at least) on ``scenario``'s state set (:data:`N_STATES` states, :data:`QUICK_STATES` with
    ``quick``): :func:`score`'s dict and ``seconds`` [s] it took (states built included)."""
    t0 = time.perf_counter()
    states = states_for(scenario, n or (QUICK_STATES if quick else N_STATES))
    out = score(states, probe_actions(scenario, agents, states))
    out["seconds"] = round(time.perf_counter() - t0, 2)
    return out


def probe_run(run_dir, n: int | None = None) -> dict:
    """Probe a run's checkpoint (and its baselines' own runs): the result, also written to
    ``RUN_DIR/probe.json`` and, when the run has a report, into its summary and report.md."""
    from marl_attn.training.baselines import checkpoint_agents, load_baselines
    from marl_attn.training.checkpoints import checkpoint_state, run_scenario
    from marl_attn.training.run_lock import RunLock

    run_dir = Path(run_dir)
    sc = run_scenario(run_dir)
    with RunLock(run_dir):  # it writes probe.json, summary.json and report.md
        ck, state = checkpoint_state(
            run_dir, f"{run_dir} has no checkpoint to probe (train it first)"
        )
        agents = checkpoint_agents(sc, ck, state["seed"])
        own = load_baselines(sc, run_dir, state["seed"])
        if "full_observer" in own:
            agents["full_observer_shared"] = agents["full_observer"]
            agents["full_observer"] = own["full_observer"]
        result = probe_agents(sc, agents, quick=state["quick"], n=n)
        (run_dir / PROBE_FILE).write_text(json.dumps(result, indent=2) + "\n")
        _into_report(run_dir, result)
    return result


def _into_report(run_dir: Path, result: dict) -> None:
    """The run's summary.json and report.md with this probe (when the run has them)."""
    from marl_attn.analysis.report import POLICY_NAMES as EVALUATED
    from marl_attn.analysis.report import write_report
    from marl_attn.training.runner import read_metrics

    path = run_dir / "summary.json"
    if not path.exists():
        return
    summary = json.loads(path.read_text())
    evaluation = {k: summary[k] for k in EVALUATED if k in summary}
    write_report(run_dir, read_metrics(run_dir), evaluation, summary.get("run", {}),
                 probe=result)  # fmt: skip
