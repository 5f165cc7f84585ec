"""The main job: train all three phases on a scenario, evaluate, write the report.

``train(scenario, out, seed, quick, resume)`` is what ``marl-attn train`` runs: the
:class:`~marl_attn.training.runner.Runner` with a progress bar per phase, then the runs of
the baselines with a recipe of their own (the scenario's ``baselines``,
:mod:`marl_attn.training.baselines`), the greedy evaluation of the ACL and the baselines
(:mod:`marl_attn.training.evaluation`), the probe (:mod:`marl_attn.training.probe`), then
``report.md``, ``summary.json`` and the figures (:mod:`marl_attn.analysis.report`).
"""

from __future__ import annotations

import json
import time
from contextlib import nullcontext
from datetime import datetime
from pathlib import Path

from marl_attn.advisors.excursions import Excursions
from marl_attn.agents.acl import CALIBRATION_FAILURE_HORIZON, CALIBRATION_Q
from marl_attn.agents.lde import ENSEMBLE_BOOST
from marl_attn.scenario.recipe import lde_kind
from marl_attn.training.progress import phase_progress

PHASE_NAMES = {1: "phase 1 (advisor drives)", 2: "phase 2 (fusion drives)", 3: "phase 3 (ACL)"}


def _phases(phases) -> str:
    """Phase numbers for a sentence: [3] -> "3", [2, 3] -> "2 and 3"."""
    return " and ".join(str(x) for x in sorted(phases))


def _calibration_costs(acl) -> str:
    """The calibration's own stop costs, when the scenario sets them, for its departure."""
    parts = []
    if acl.calibration_penalty is not None:
        parts.append(f"a wrong stop costs {acl.calibration_penalty:g}")
    if acl.calibration_failure_weight is not None and acl.calibration_failure_weight > 1:
        h = acl.calibration_failure_horizon or CALIBRATION_FAILURE_HORIZON
        # after a calibration penalty: "costs 35, and 10 times as much"; alone: "costs 10
        # times as much"
        subject = "" if parts else "a wrong stop costs "
        parts.append(
            f"{subject}{acl.calibration_failure_weight:g} times as much in the {h} motor steps "
            "before leaving the road or colliding"
        )
    return "; there " + ", and ".join(parts) if parts else ""


def departures(scenario) -> list[str]:
    """How this run differs from the paper, from the scenario's settings."""
    out = []
    p, lrn = scenario.perception, scenario.learner
    if p.gist_ldes != ("lde_mn",):
        gist = " then ".join(p.gist_ldes) or "none"
        out.append(f"the gist (default consultations) is {gist}, not the paper's lde_mn")
    mode = lrn.acl.mode or "hindsight"
    if mode == "hindsight":
        wrong = {
            "miss": "a stop is wrong when its action differs from the product of all seven "
            "beliefs",
            "gap": "a stop whose action differs from that of the product of all seven beliefs "
            "costs the penalty times the product's probability gap between the two actions",
            "either": "a stop is wrong when its action differs from both the product of all "
            "seven beliefs and the advisor's label",
            "fixable": "a stop is wrong when its action differs from the product of all seven "
            "beliefs and the product's action is the advisor's label",
        }[lrn.acl.stop_loss or "miss"]
        out.append(
            "the ACL's consultation values are learned from hindsight targets (every LDE's "
            f"belief is known after each decision; {wrong}), not from returns alone"
        )
    if lrn.acl.max_consultations is not None:
        out.append(
            f"the ACL consults at most {lrn.acl.max_consultations} LDEs a decision, the gist "
            "included (learner.acl.max_consultations; the paper's may consult all seven)"
        )
    if (lrn.acl.motor or "product") == "product":
        out.append(
            "the ACL's motor action is the argmax of the product of the consulted LDEs' "
            "beliefs (decision fusion by product), not a learned motor choice"
        )
    if lrn.acl.prior_power:
        scaling = {
            "count": "; a product of k beliefs to that power x (k - 1) / 6, prior_scaling: count",
            "from_two": "; a single belief not divided, prior_scaling: from_two",
        }.get(lrn.acl.prior_scaling, "")
        out.append(
            f"the ACL's product of the consulted beliefs (and of all seven, its hindsight "
            f"teacher) is divided by the advisor's label frequencies to the power "
            f"{lrn.acl.prior_power:g} (learner.acl.prior_power{scaling}), "
            "and so are the attention baselines' products"
        )
    out.append(
        "the LDEs learn the advisor's actions as demonstrations (u = 1) in phase 1 and at a "
        "much smaller rate from TD-weighted motor rewards afterwards"
    )
    ex = scenario.phases.advisor_excursions
    if Excursions.from_settings(ex).active:
        near = (
            ""
            if ex.near_robot_probability is None
            else f" ({ex.near_robot_probability:g} while another robot is within "
            f"{ex.near_robot_gap:g} m beside or ahead)"
        )
        out.append(
            f"in phase 1 the advisor is also taken off its path: at a motor step, with "
            f"probability {ex.probability:g}{near}, a motor action other than its choice is "
            f"held for {ex.min_steps} to {ex.max_steps} steps (phases.advisor_excursions), the "
            "learners imitating its choices there; the paper's advisor drives unperturbed"
        )
    out.extend(_imitation(lrn))
    out.extend(_per_lde(lrn))
    frozen = [
        kind
        for kind, hyper in (("vision", lrn.vision), ("IR", lrn.ir))
        if hyper.learn_in_phase3 is False
    ]
    if frozen:
        out.append(
            f"the {' and '.join(frozen)} LDEs stop learning in phase 3 (the paper's keep "
            "learning; learner.vision/ir.learn_in_phase3: true)"
        )
    if scenario.phases.phase2_max_episodes == 0:
        out.append(
            "there is no phase 2 (phases.phase2_max_episodes: 0; the paper's trains the LDEs "
            "under the max-expertness fusion between the advisor and the ACL)"
        )
    labels = scenario.phases.advisor_labels
    if labels:
        out.append(
            f"the advisor labels every motor step of phase {_phases(labels)} without driving, "
            "and the learning LDEs imitate its labels at the states the fusion or the ACL reach "
            "(DAgger); the paper's advisor drives in phase 1 only"
        )
    cal = scenario.phases.phase3_calibration_episodes
    if cal:
        q = lrn.acl.calibration_q if lrn.acl.calibration_q is not None else CALIBRATION_Q
        out.append(
            f"phase 3 ends with {cal} calibration episodes: the LDEs no longer learn, the ACL "
            f"learns from each episode after it ends and its values forget slower (process "
            f"noise {q:g}), so that it is calibrated on the policies it is evaluated with"
            + _calibration_costs(lrn.acl)
        )
        if lrn.acl.relearn_passes:
            out.append(
                f"when phase 3 ends the ACL forgets its values and learns them again from "
                f"nothing, {lrn.acl.relearn_passes} passes over the calibration episodes' "
                "recorded motor steps (learner.acl.relearn_passes)"
            )
    after = scenario.phases.learn_after_episode
    if after:
        out.append(
            f"in phase {_phases(after)} the learners learn from each episode's steps after it "
            "ends, so that its drive is made by the policies as they were when it began, as in "
            "evaluation; the paper's learn during the drive"
        )
    if scenario.phases.phase2_fusion != "max_expertness":
        out.append(f"phase 2 fuses by {scenario.phases.phase2_fusion}, not the max rule")
    return out


def _per_lde(lrn) -> list[str]:
    """A line for each LDE given its own hyperparameters (``learner.per_lde``), naming the
    fields that differ from its kind's section (none: no line)."""
    out = []
    for agent, own in lrn.per_lde.items():
        kind = lde_kind(agent)
        shared = getattr(lrn, kind).given()
        # given() holds no None, so an unset field of the kind's section never matches
        given = {k: v for k, v in own.given().items() if shared.get(k) != v}
        if not given:
            continue
        fields = ", ".join(f"{k} {v:g}" if _number(v) else f"{k} {v}" for k, v in given.items())
        others = (
            "over those of learner.ir"  # the one IR LDE: there are no others
            if kind == "ir"
            else "the other vision LDEs with those of learner.vision"
        )
        out.append(
            f"{agent} learns with its own hyperparameters ({fields}; learner.per_lde), "
            f"{others}; the paper's LDEs share one learner"
        )
    return out


def _number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _imitation(lrn) -> list[str]:
    """How the LDEs weigh a lesson against the product of all seven beliefs
    (``ensemble_boost``, :class:`marl_attn.agents.lde.LDEAgent`; its default unless the
    scenario says)."""
    boosts = {
        kind: ENSEMBLE_BOOST if hyper.ensemble_boost is None else float(hyper.ensemble_boost)
        for kind, hyper in (("vision", lrn.vision), ("IR", lrn.ir))
    }
    if not any(boosts.values()):
        return []
    if len(set(boosts.values())) == 1:
        weight = f"weight {boosts['vision']:g}"
    else:
        weight = ", ".join(f"{k} {v:g}" for k, v in boosts.items())
    plain = "" if min(boosts.values()) >= 1.0 else ", the rest of each lesson plain imitation"
    return [
        "the LDEs imitate the advisor as factors of the product of all seven beliefs "
        f"(product-aware imitation, {weight}{plain}: a lesson weighs by how wrong the product "
        "was), not each on its own as the paper's learn"
    ]


def _demo_departure(runner) -> list[str]:
    """The run's phase 1 replayed a recorded drive (noted in its state, so also on resume)."""
    demo = runner.state.get("demo")
    if not demo:
        return []
    return [f"phase 1 replayed the recorded drive {Path(demo['path']).name} in place of the "
            "scripted advisor"]  # fmt: skip


def _gif(runner, run_dir: Path, seed: int, quick: bool) -> str:
    """The trained ACL driving (greedy), as ``acl_drive.gif``; returns the file name."""
    from marl_attn.analysis.movie import drive_gif
    from marl_attn.env.road_env import RoadParallelEnv
    from marl_attn.training.runner import episode_seed

    env = RoadParallelEnv(runner.scenario, phase=3, render_mode="rgb_array", seed=seed)
    try:
        steps = 40 if quick else 300
        seed_k = episode_seed(seed, 9, 0)
        path = drive_gif(env, runner.agents, run_dir / "acl_drive.gif", seed_k, steps)
    finally:
        env.close()
    return path.name


def recipes(scenario) -> dict[str, str]:
    """Which recipe trained each policy's row: the scenario's, a baseline's own
    (``baselines``), or none (the scripted advisor, the random driver)."""
    own = {p: f"its own: {r.name} (baselines.{p})" for p, r in scenario.baselines.items()}
    mine = f"the scenario's ({scenario.name})"
    out = {
        "acl": mine,
        "full_observer": own.get("full_observer", mine + ", phases 1-2"),
        "fusion": mine + ", phases 1-2",
        "advisor": "none (scripted, ground truth)",
        "random": "none",
        "fixed_attention": mine + ", its LDEs",
        "random_attention": mine + ", its LDEs",
        "all_ldes": mine + ", its LDEs",
    }
    if "full_observer" in own:
        out["full_observer_shared"] = mine + ", phases 1-2"
    return out


def _baselines(runner, run_dir: Path, seed: int, quick: bool, progress: bool) -> dict:
    """The scenario's baselines trained in runs of their own (:mod:`.baselines`)."""
    from marl_attn.training.baselines import train_baselines

    if not runner.scenario.baselines:
        return {}
    names = {k: f"full observer's own recipe: {v}" for k, v in PHASE_NAMES.items()}
    if not progress:
        return train_baselines(runner.scenario, run_dir, seed, quick)
    shown, update = phase_progress(names)
    with shown:
        return train_baselines(runner.scenario, run_dir, seed, quick, progress=update)


def _probe(runner, quick: bool, trained: dict) -> dict | None:
    """The probe of the trained policies (:mod:`.probe`) on the scenario's state set."""
    from marl_attn.training.probe import probe_agents

    agents = dict(runner.agents)
    if "full_observer" in trained:
        agents["full_observer_shared"] = agents["full_observer"]
        agents["full_observer"] = trained["full_observer"]["agent"]
    return probe_agents(runner.scenario, agents, quick=quick)


def default_run_dir(scenario_name: str) -> Path:
    return Path("runs") / f"{scenario_name}-{datetime.now().strftime('%Y%m%d-%H%M%S')}"


def train(
    scenario="paper",
    out=None,
    seed: int = 0,
    quick: bool = False,
    resume: bool = False,
    agents: dict | None = None,
    progress: bool = True,
    command: str = "",
    overrides: dict | None = None,
    demo=None,
    pause_at: int | None = None,
) -> dict:
    """Train, evaluate and report; returns the summary (also in ``out/summary.json``).

    ``overrides``: dotted scenario fields (``{"learner.acl.penalty": 30}``), checked like the
    file. ``demo``: a demo file that drives phase 1 in place of the scripted advisor.
    ``pause_at``: stop with a checkpoint when that phase (2 or 3) begins, before any
    evaluation; the summary is then ``{"paused": True, "run": {...}, "state": ...}``.
    The run directory's lock is held from before training to the report's last file."""
    from marl_attn.scenario import load_scenario
    from marl_attn.training.run_lock import RunLock

    sc = load_scenario(scenario, **(overrides or {}))
    run_dir = Path(out) if out is not None else default_run_dir(sc.name)
    with RunLock(run_dir, command):
        return _train(sc, run_dir, scenario, seed, quick, resume, agents, progress, command,
                      demo, pause_at)  # fmt: skip


def _train(sc, run_dir, scenario, seed, quick, resume, agents, progress, command, demo,
           pause_at) -> dict:  # fmt: skip
    """The main job of :func:`train`, under the run's lock."""
    from marl_attn.analysis.report import write_report
    from marl_attn.training.evaluation import evaluate
    from marl_attn.training.runner import Runner, read_metrics

    shown, update = phase_progress(PHASE_NAMES) if progress else (nullcontext(), None)
    runner = Runner(sc, run_dir, seed=seed, agents=agents, quick=quick, progress=update,
                    demo=demo)  # fmt: skip
    t0 = time.perf_counter()
    with shown:
        state = runner.run(resume=resume, pause_at=pause_at)
    train_s = time.perf_counter() - t0
    if not state["done"]:
        runner.env.close()
        return {"paused": True, "run": {"run_dir": str(run_dir)}, "state": state}
    trained = _baselines(runner, run_dir, seed, quick, progress)
    episodes = runner.schedule.evaluation
    evaluation = evaluate(runner.env, runner.agents, seed, episodes,
                          baselines={p: b["agent"] for p, b in trained.items()})  # fmt: skip
    probe = _probe(runner, quick, trained)
    meta = {
        "scenario": sc.name,
        "seed": seed,
        "quick": quick,
        "command": command
        or f"marl-attn train {scenario} --seed {seed}" + (" --quick" if quick else ""),
        "evaluation_episodes": episodes,
        "train_seconds": round(train_s, 1),
        "total_seconds": round(time.perf_counter() - t0, 1),
        "departures": departures(runner.scenario) + _demo_departure(runner),
        "run_dir": str(run_dir),
        "recipes": recipes(runner.scenario),
        "baseline_seconds": {p: b["train_seconds"] for p, b in trained.items()},
    }
    meta["gif"] = _gif(runner, run_dir, seed, quick)
    summary = write_report(run_dir, read_metrics(run_dir), evaluation, meta, probe=probe)
    (run_dir / "DONE").write_text(json.dumps({"summary": "summary.json"}))
    runner.env.close()
    return summary
