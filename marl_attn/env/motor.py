"""Who picks a motor step's executed action besides the agents: phase 1's advisor (with its
perturbations: noise and held excursions), and in phases 2 and 3 the advisor's labels and a
corrector's offers (see Phases, Corrections and Labels in :mod:`marl_attn.env.road_env`).

Both functions read and set the env's advisor state (``env._advice``: the advisor's action
of the step, -1 when none) and draw from its noise stream, in the order the env always has.
"""

from __future__ import annotations

import numpy as np

import marl_attn.env.fusion as fz
from marl_attn.env.infos import NO_ACTION


def drive(env, w) -> tuple[int, str]:
    """Phase 1: (motor action, chosen_by): the advisor's, or a perturbation of it."""
    motor = env._advice = fz.advise(env.advisor, w.truth, w.sensing)
    chosen_by = "advisor"
    held = None
    if env.excursions is not None:
        t = w.truth
        held = env.excursions.step(
            env._advice, env._noise_rng, t.nearest_obstacle_gap, t.nearest_obstacle_side,
            lambda action, periods: excursion_danger(env, action, periods),
        )  # fmt: skip
    if held is not None:
        motor = held
        chosen_by = "excursion" if motor != env._advice else "advisor"
    elif env.advisor_noise > 0 and env._noise_rng.random() < env.advisor_noise:
        # A perturbation: the robot leaves the advisor's path and the advisor's labels
        # show how to come back (the learners see infos' advisor_action).
        motor = int(env._noise_rng.integers(fz.N_MOTOR))
        chosen_by = "noise" if motor != env._advice else "advisor"
    return motor, chosen_by


def correct(env, motor: int, chosen_by: str) -> tuple[int, str, bool]:
    """Phases 2 and 3: the label of the state, and the corrector's offer in place of
    ``motor``: (motor action, chosen_by, corrected)."""
    if env.phase == 1:
        return motor, chosen_by, False
    env._advice = NO_ACTION
    w = env.world
    if env.phase in env.advisor_labels:  # DAgger: a label of the state, not a drive
        env._advice = fz.advise(env.advisor, w.truth, w.sensing)
    corrector = env.corrector
    if corrector is None:
        return motor, chosen_by, False
    p = env.correction_probability
    if p <= 0.0 or (p < 1.0 and env._noise_rng.random() >= p):
        return motor, chosen_by, False
    offer = corrector(w.truth, w.sensing, motor)
    if offer is None:
        return motor, chosen_by, False
    name = getattr(corrector, "name", type(corrector).__name__)
    if isinstance(offer, bool) or not isinstance(offer, int | np.integer):
        raise ValueError(f"corrector {name} offered {offer!r}, not a motor action 0..4")
    if not 0 <= int(offer) < fz.N_MOTOR:
        raise ValueError(f"corrector {name} offered {offer!r}, not a motor action 0..4")
    env._advice = int(offer)
    return int(offer), "advisor", True


def excursion_danger(env, action: int, periods: int) -> bool:
    """Whether holding ``action`` for ``periods`` control periods leaves the road or hits a
    robot (the scripted corrector's kinematic check; ``stop_before`` of excursions)."""
    world, made, check = getattr(env, "_excursion_check", (None, None, None))
    if world is not env.world or made != periods:
        from marl_attn.advisors.correctors import ScriptedCorrector

        check = ScriptedCorrector.for_world(env.world, horizon=periods)
        env._excursion_check = (env.world, periods, check)
    return check.danger(env.world.truth, action)
